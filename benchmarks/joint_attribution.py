"""Attribution of the joint f1 error of benchmarks/joint_robustness.py (issue 11, joint part).

For a bridge-vehicle pair whose crossings joint_robustness.py cached (``--sessions``, its
``OUT/sessions``), the generator's truth of each crossing is recomputed
(:func:`vbisi.synth.independent.simulate_crossing` with the crossing's stored speed profile; cached
as ``.npz`` under ``--out``) and put on the run's clock as benchmarks/pipeline_accuracy.py does.
The joint fit (:func:`vbisi.app.workflows.identify_runs`, the benchmark's prior) is then
run on variants of the 8 crossings:

- ``pre``: as preprocessed (the benchmark's number);
- ``exact_x``: each crossing's exact axle positions substituted;
- ``jitter_only``: the preprocessed positions less their mean error (each crossing's constant
  offset exact, the within-crossing error kept); ``offset_only``: the exact positions plus that
  mean error (the constant offset kept, nothing else);
- ``exact_acc``: the exact accelerations substituted;
- ``wide<s>``: the prior's width ``prior_sigma = s`` (default 0.12) on the same prior centre;
- ``mirror``: the prior's errors reversed (``truth^2 / prior``);
- ``speed``: a free speed scale per crossing; ``lat``: a free latency (sigma 0.03 s);
  ``osig<s>``: the offset prior's width ``s`` m instead of the sidecar's;
- ``diag``: no fit; each crossing's position error (mean, within-crossing scatter) and
  acceleration error against the truth.

    nice -n 10 python benchmarks/joint_attribution.py --sessions /tmp/jrb/sessions \\
        --out /tmp/joint-attr stiff:L30-3.05Hz:pre stiff:L30-3.05Hz:exact_x ...

One line per job; each fit's row (f1 error, interval, every parameter's estimate and interval,
the offsets) in ``OUT/<vehicle>-<bridge>-<variant>.json`` (a rerun reads it back).
docs/robustness.md quotes a run.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import shutil
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

import joint_robustness as JR
from vbisi.experiments import robustness as R
from vbisi.model.params import pack, parameter_names

CROSSINGS = 8
SUBSTITUTIONS = {
    "exact_x": "x",
    "exact_acc": "acc",
    "exact_both": "x acc",
    "offset_only": "offset_only",
    "jitter_only": "jitter_only",
}


def truth_motion(sessions: Path, out: Path, vehicle: str, bridge: str, k: int):
    """The generator's truth (t, x_axles, v_axles, zdd) of crossing ``k``, cached as npz."""
    from vbisi.synth.independent import simulate_crossing

    f = out / "truth" / f"{vehicle}-{bridge}-c{k}.npz"
    if not f.exists():
        f.parent.mkdir(parents=True, exist_ok=True)
        s = json.loads((sessions / f"{vehicle}-{bridge}-c{k}" / "truth.json").read_text())["session"]
        res = simulate_crossing(
            R.VEHICLES[vehicle],
            R.BRIDGES[bridge],
            JR._road(bridge),
            s["v0"],
            changes=tuple(tuple(c) for c in s["changes"]),
            x_start=-40.0,
            x_after=R.LEAD + 15.0,
        )
        np.savez(f, t=res.t, x_axles=res.x_axles, v_axles=res.v_axles, zdd=res.zdd)
    return np.load(f)


def substituted(sessions: Path, out: Path, vehicle: str, bridge: str, k: int, what: str, folder: Path):
    """Crossing ``k``'s run with exact positions and/or accelerations (``what``); (run.csv, info)."""
    from scipy.interpolate import make_interp_spline

    from vbisi.app.workflows import read_measurement
    from vbisi.io.files import write_csv

    src = sessions / f"{vehicle}-{bridge}-c{k}" / "pre" / "crossing_01"
    run = read_measurement(src / "run.csv")
    truth = json.loads((sessions / f"{vehicle}-{bridge}-c{k}" / "truth.json").read_text())
    res = truth_motion(sessions, out, vehicle, bridge, k)
    t_start = float(json.loads((src.parent / "summary.json").read_text())["crossings"][0]["t_start"])
    ts = t_start + run.t - truth["timeline"]["t_move"]
    x = np.column_stack([np.interp(ts, res["t"], res["x_axles"][:, i]) for i in range(2)])
    acc = make_interp_spline(res["t"], res["zdd"], k=3, axis=0)(ts)
    e = run.x[:, 0] - x[:, 0]
    lin = np.polyfit(x[:, 0], e, 1)
    info = {
        "x_err_mean": float(e.mean()),
        "x_err_detrended_std": float(np.std(e - np.polyval(lin, x[:, 0]))),
        "x_err_slope_mm_per_m": float(1000 * lin[0]),
        "gps_bias": truth["gps"]["bias"],
        "latency_s": truth["gps"]["latency_s"],
        "acc_err_rms": np.sqrt(np.mean((run.acc - acc) ** 2, axis=0)).tolist(),
    }
    cols = {"t": run.t, "x1": run.x[:, 0], "x2": run.x[:, 1]}
    cols |= {f"acc_{c}": run.acc[:, j] for j, c in enumerate(("s1", "s2", "u1", "u2"))}
    if "x" in what.split():
        cols["x1"], cols["x2"] = x[:, 0], x[:, 1]
    if what == "offset_only":
        cols["x1"], cols["x2"] = x[:, 0] + e.mean(), x[:, 1] + e.mean()
    if what == "jitter_only":
        cols["x1"], cols["x2"] = run.x[:, 0] - e.mean(), run.x[:, 1] - e.mean()
    if "acc" in what.split():
        cols |= {f"acc_{c}": acc[:, j] for j, c in enumerate(("s1", "s2", "u1", "u2"))}
    folder.mkdir(parents=True, exist_ok=True)
    write_csv(folder / "run.csv", cols)
    shutil.copy(src / "run.json", folder / "run.json")  # the crossing's noise levels and GPS sigma
    return folder / "run.csv", info


def fit(sessions: Path, out: Path, vehicle: str, bridge: str, variant: str) -> dict:
    """The joint fit of one variant (cached in ``out``); its row."""
    from vbisi.app.workflows import identify_runs, read_measurement, result_document

    path = out / f"{vehicle}-{bridge}-{variant}.json"
    if path.exists():
        return json.loads(path.read_text())
    veh, beam = R.VEHICLES[vehicle], R.BRIDGES[bridge]
    truth_theta = pack(veh, beam)
    names = parameter_names(beam.n_elements)
    rng = np.random.default_rng(JR._group_seed(vehicle, bridge) + 900_000)
    prior = truth_theta * rng.uniform(0.8, 1.2, truth_theta.size)  # the benchmark's prior
    if variant == "mirror":
        prior = truth_theta**2 / prior
    config = R._config(veh, beam, prior, None)
    if variant.startswith("wide"):
        config = dataclasses.replace(
            config, method={**config.method, "prior_sigma": float(variant[4:] or 0.5)}
        )
    if variant.startswith("osig"):
        config = dataclasses.replace(config, nuisance={**config.nuisance, "offset_sigma": float(variant[4:])})
    if variant == "lat":
        config = dataclasses.replace(
            config, nuisance={**config.nuisance, "latency": "free", "latency_sigma": 0.03}
        )
    if variant == "speed":
        config = dataclasses.replace(config, nuisance={**config.nuisance, "speed_scale": "free"})
    runs, infos = [], []
    for k in range(CROSSINGS):
        if variant in SUBSTITUTIONS:
            folder = out / "runs" / f"{vehicle}-{bridge}-{variant}" / f"c{k}"
            p, info = substituted(sessions, out, vehicle, bridge, k, SUBSTITUTIONS[variant], folder)
            infos.append(info)
        else:
            p = sessions / f"{vehicle}-{bridge}-c{k}" / "pre" / "crossing_01" / "run.csv"
        runs.append(p)
    truth0 = json.loads((sessions / f"{vehicle}-{bridge}-c0" / "truth.json").read_text())
    f1_true = float(truth0["bridge_frequencies_hz"][0])
    t0 = time.perf_counter()
    result = identify_runs([read_measurement(r) for r in runs], config)
    wall = time.perf_counter() - t0
    doc = result_document(result)
    row = JR._score(result, truth_theta, f1_true, names)
    unc = doc.get("uncertainty") or {}
    params = {}
    for n, tv, v in zip(names, truth_theta, result.x, strict=True):
        lo, hi = unc.get("parameters", {}).get(n, {}).get("ci95", (None, None))
        params[n] = {
            "truth": float(tv),
            "est": float(v),
            "err": float(v / tv - 1),
            "ci95": [lo, hi],
            "covered": None if lo is None else bool(lo <= tv <= hi),
        }
    row |= {
        "variant": variant,
        "identify_s": wall,
        "params": params,
        "f1_true": f1_true,
        "positions": infos,
        "message": result.message,
        "fun": float(result.fun),
        "fit_quality_doc": doc.get("fit_quality"),
        "commit": R._commit(),
    }
    out.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(row, indent=1, default=str))
    return row


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--sessions", type=Path, required=True, help="joint_robustness.py's OUT/sessions")
    p.add_argument("--out", type=Path, default=Path("joint-attribution-out"))
    p.add_argument("jobs", nargs="+", help="vehicle:bridge:variant")
    args = p.parse_args(argv)
    for job in args.jobs:
        vehicle, bridge, variant = job.split(":")
        t0 = time.perf_counter()
        if variant == "diag":
            for k in range(CROSSINGS):
                folder = args.out / "runs" / "diag" / f"{vehicle}-{bridge}-c{k}"
                _, info = substituted(args.sessions, args.out, vehicle, bridge, k, "", folder)
                print(
                    f"{vehicle}-{bridge}-c{k} "
                    + " ".join(f"{a}={np.round(b, 3).tolist()}" for a, b in info.items())
                )
            continue
        r = fit(args.sessions, args.out, vehicle, bridge, variant)
        miss = [n for n, q in r["params"].items() if q["covered"] is False]
        print(
            f"{vehicle}-{bridge} {variant}: f1 {100 * r['f1_err']:+.2f} % ci95 {r.get('f1_ci95')} "
            f"covered {r.get('covered')}/{len(r['params'])} {r['fit_quality']} misses {miss} "
            f"({time.perf_counter() - t0:.0f} s)",
            flush=True,
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
