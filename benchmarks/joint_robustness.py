"""Joint identification over field-like crossings from the independent generator (issue 11).

For each bridge and vehicle of :mod:`vbisi.experiments.robustness`, ``--crossings`` (default 8) crossings of
set ``all``: raw sessions (tilted tri-axial sensors, 10 Hz GPS with its own along-track bias,
random walk and latency, engine lines, a variable speed) through ``vbisi.field.preprocess``.
The road is the bridge's own (one ISO 8608 class A profile per bridge, the same for every vehicle
and crossing); each crossing has its own seed for the speed profile, the sensor noise and tilts,
the GPS errors and the engine-line phases. Each crossing is identified alone (``vbisi identify``'s
``identify_runs``) and all of a bridge-vehicle pair's crossings together
(:func:`vbisi.app.workflows.identify_runs`: one bridge, one vehicle, each crossing with its
own sidecar noise levels and its own free along-track offset), from one prior, the truth x
U(0.8, 1.2) per parameter (seeded).

    nice -n 10 python benchmarks/joint_robustness.py --out /tmp/joint-rb [--bridges L30-3.05Hz ...]

Prints the Markdown table; writes OUT/joint_robustness.json and .md. Sessions are cached under
OUT/sessions/ (a rerun only re-identifies). docs/robustness.md quotes a run.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

from vbisi.experiments import robustness as R
from vbisi.model.params import pack, parameter_names

VEHICLES = ("stiff", "van")
BRIDGES = ("L30-3.05Hz", "L20-6.0Hz")
SEED = 7_000_000
"""Offset of this benchmark's seeds (none coincides with :func:`vbisi.experiments.robustness.sessions`')."""


def _group_seed(vehicle: str, bridge: str) -> int:
    return SEED + 10 * list(R.VEHICLES).index(vehicle) + list(R.BRIDGES).index(bridge)


def _road(bridge: str):
    """The bridge's own road: one profile per bridge over a fixed stretch (every vehicle)."""
    from vbisi.model.road import iso8608_profile

    beam = R.BRIDGES[bridge]
    seed = list(R.BRIDGES).index(bridge)  # the robustness grid's road of the paper vehicle
    return iso8608_profile("A", -60.0, beam.length + 80.0, np.random.default_rng(seed))


def generate(vehicle: str, bridge: str, k: int, root: Path) -> Path:
    """Crossing ``k`` of a bridge-vehicle pair (cached); returns its preprocessed run CSV."""
    from vbisi.field import preprocess
    from vbisi.io.files import write_json
    from vbisi.io.sessions import read_session, write_preprocess, write_session
    from vbisi.synth.independent import simulate_crossing
    from vbisi.synth.independent_raw import synthesize_session

    folder = root / f"{vehicle}-{bridge}-c{k}"
    run = folder / "pre" / "crossing_01" / "run.csv"
    if (folder / "truth.json").exists() and run.exists():
        return run
    folder.mkdir(parents=True, exist_ok=True)
    veh, beam = R.VEHICLES[vehicle], R.BRIDGES[bridge]
    rng = np.random.default_rng([_group_seed(vehicle, bridge), k])
    v0 = R.SPEED * float(rng.uniform(0.9, 1.1))
    changes = (
        (-35.0, -15.0, float(rng.uniform(0.05, 0.15))),
        (0.0, beam.length, -float(rng.uniform(0.1, 0.25))),
    )
    res = simulate_crossing(
        veh, beam, _road(bridge), v0, changes=changes, x_start=-40.0, x_after=R.LEAD + 15.0
    )
    session, truth = synthesize_session(res, veh, beam, rng, engine=True)
    write_session(folder, session)
    write_preprocess(folder / "pre", preprocess(read_session(folder / "session.toml")), session)
    truth["session"] = {"vehicle": vehicle, "bridge": bridge, "crossing": k, "v0": v0, "changes": changes}
    write_json(folder / "truth.json", truth)  # last: marks a complete session
    return run


def _score(result, truth_theta, f1_true, names) -> dict[str, Any]:
    from vbisi.app.workflows import result_document

    doc = result_document(result)
    theta = np.asarray(result.x, dtype=float)
    rel = np.abs(theta - truth_theta) / np.abs(truth_theta)
    f1 = float(result.frequencies_hz[0])
    row: dict[str, Any] = {
        "f1": f1,
        "f1_err": (f1 - f1_true) / f1_true,
        "median_param_err": float(np.median(rel)),
        "max_param_err": float(np.max(rel)),
        "nfev": int(result.nfev),
    }
    unc = doc.get("uncertainty")
    if unc:
        row.update(R.interval_scores(unc, names, truth_theta, f1_true), n_params=len(names))
    fq = doc.get("fit_quality")
    row["fit_flag"] = None if fq is None else fq != "consistent"
    row["fit_quality"] = fq if fq is None or isinstance(fq, str) else f"misfit {fq['ratio']:.3g}x"
    if doc.get("nuisance"):
        row["nuisance"] = doc["nuisance"]
    return row


def run_pair(vehicle: str, bridge: str, n: int, root: Path, single: bool = True) -> dict[str, Any]:
    """Generate (cached), identify each crossing alone and all together; the pair's row."""
    from vbisi.app.workflows import identify_runs, read_measurement

    veh, beam = R.VEHICLES[vehicle], R.BRIDGES[bridge]
    truth_theta = pack(veh, beam)
    names = parameter_names(beam.n_elements)
    prior = truth_theta * np.random.default_rng(_group_seed(vehicle, bridge) + 900_000).uniform(
        0.8, 1.2, truth_theta.size
    )
    config = R._config(veh, beam, prior, None)
    t0 = time.perf_counter()
    runs = [generate(vehicle, bridge, k, root) for k in range(n)]
    gen_s = time.perf_counter() - t0
    truths = [json.loads((r.parents[2] / "truth.json").read_text()) for r in runs]
    f1_true = float(truths[0]["bridge_frequencies_hz"][0])
    measurements = [read_measurement(r) for r in runs]
    row: dict[str, Any] = {
        "vehicle": vehicle,
        "bridge": bridge,
        "n": n,
        "f1_true": f1_true,
        "generate_s": gen_s,
    }
    row["gps"] = [t.get("gps") for t in truths]
    if single:
        singles = []
        for m in measurements:
            t1 = time.perf_counter()
            s = _score(identify_runs(m, config), truth_theta, f1_true, names)
            s["identify_s"] = time.perf_counter() - t1
            singles.append(s)
        row["single"] = singles
    t1 = time.perf_counter()
    result = identify_runs(measurements, config)
    joint = _score(result, truth_theta, f1_true, names)
    joint["identify_s"] = time.perf_counter() - t1
    joint["message"] = result.message
    row["joint"] = joint
    return row


def _pct(v, d=2):
    return "–" if v is None else f"{100 * v:.{d}f}"


def markdown(rows: list[dict[str, Any]]) -> str:
    head = (
        "| bridge | vehicle | crossings | joint f1 err % | joint median param err % | coverage params "
        "| f1 covered | misses > 2 widths (flagged) | fit_quality | joint s | single f1 err % "
        "| single median abs f1 err % |\n|---|---|---|---|---|---|---|---|---|---|---|---|\n"
    )
    lines = [head]
    for r in rows:
        j = r["joint"]
        far = int(j.get("n_far_misses", 0)) + int(bool(j.get("f1_far_miss")))
        flagged = far if j.get("fit_flag") else 0
        singles = r.get("single") or []
        sf = [s["f1_err"] for s in singles]
        lines.append(
            f"| {r['bridge']} | {r['vehicle']} | {r['n']} | {100 * j['f1_err']:+.2f} "
            f"| {_pct(j['median_param_err'], 1)} | {j.get('covered', '–')}/{j.get('n_params', '–')} "
            f"| {'yes' if j.get('f1_covered') else 'no'} | {far} ({flagged}) | {j['fit_quality']} "
            f"| {j['identify_s']:.0f} | {', '.join(f'{100 * v:+.1f}' for v in sf) or '–'} "
            f"| {_pct(float(np.median(np.abs(sf))) if sf else None, 2)} |\n"
        )
    cov = [r["joint"]["covered"] for r in rows if "covered" in r["joint"]]
    tot = [r["joint"]["n_params"] for r in rows if "covered" in r["joint"]]
    f1c = [r["joint"]["f1_covered"] for r in rows if "f1_covered" in r["joint"]]
    if tot:
        lines.append(
            f"\nAll {len(rows)} joint fits: 95 % intervals cover {sum(cov)}/{sum(tot)} "
            f"({100 * sum(cov) / sum(tot):.0f} %) of the (parameter, pair) values and "
            f"{sum(f1c)}/{len(f1c)} of the f1 values.\n"
        )
    return "".join(lines)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--out", type=Path, default=Path("joint-robustness-out"))
    p.add_argument("--crossings", type=int, default=8)
    p.add_argument("--bridges", nargs="+", default=list(BRIDGES), choices=list(R.BRIDGES))
    p.add_argument("--vehicles", nargs="+", default=list(VEHICLES), choices=list(R.VEHICLES))
    p.add_argument("--no-single", action="store_true", help="skip the single-crossing fits")
    args = p.parse_args(argv)
    root = args.out / "sessions"
    root.mkdir(parents=True, exist_ok=True)
    rows = []
    t0 = time.perf_counter()
    for bridge in args.bridges:
        for vehicle in args.vehicles:
            row = run_pair(vehicle, bridge, args.crossings, root, single=not args.no_single)
            rows.append(row)
            j = row["joint"]
            print(
                f"{vehicle}-{bridge}: joint f1 {100 * j['f1_err']:+.2f} % ({j['identify_s']:.0f} s), "
                f"single {[round(100 * s['f1_err'], 2) for s in row.get('single', [])]}",
                file=sys.stderr,
                flush=True,
            )
    md = markdown(rows)
    doc = {"commit": R._commit(), "wall_s": time.perf_counter() - t0, "rows": rows, "markdown": md}
    (args.out / "joint_robustness.json").write_text(json.dumps(doc, indent=1, default=str))
    (args.out / "joint_robustness.md").write_text(md)
    print(md)
    return 0


if __name__ == "__main__":
    sys.exit(main())
