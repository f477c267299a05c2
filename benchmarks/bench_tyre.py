"""Identification of tyre-damped trucks on sessions from the independent generator (issue 27).

Each session is made by :mod:`vbisi.synth.independent` (a monolithic full-FE simulation with
the tyre dampers' convective term, not the identification's model) as the robustness grid
makes its sessions (:mod:`vbisi.experiments.robustness`): ``exact`` (the simulated run cut as
``preprocess`` cuts it), ``noise`` (the same, white noise 0.02 / 0.05 m/s^2 on body / axles) and
``gps`` (a raw
field-like session: tilted tri-axial sensors, noise, 10 Hz GPS with bias, random walk and
latency, through ``vbisi.field.preprocess``). The prior is the truth times U(0.8, 1.2) per
parameter (seeded), as in the grid. Each session is identified three times: with the tyre
damping identified (``[prior] cu1, cu2``, its prior the truth times U(0.8, 1.2) like every
other's, the default prior width ``tyre_damping = 0.7``), given in ``[known]`` (``cu1``,
``cu2``), and as before it existed (the tyres taken as pure springs), so the table shows what
the model error cost, what knowing ``cu`` gives back, and what the data say of ``cu``.

Run: ``PYTHONPATH=src python benchmarks/bench_tyre.py [--quick] [--out DIR] [--modes ...]``.
Prints a Markdown table: fit quality, f1 error, median error of the 19 parameters, whether the
f1 interval covers the truth, each identified ``cu``'s error, its interval's half width
(``rel_std``), whether it covers the truth and whether it is ``determined``, the wall time.
``--speed``: the compiled residual's and Jacobian's per-call time with and without tyre damping.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import tempfile
import time
import tomllib
from pathlib import Path

import numpy as np

from vbisi.experiments.robustness import BRIDGES, LEAD, NOISE, SPEED
from vbisi.model.params import TRUCK_VEHICLE, HalfCar, pack, parameter_names

CU = 1.0e4
"""Tyre damping per axle, N s/m (VBI-2D's shipped two-axle truck's)."""

VEHICLES = {
    # the realistic 13.7 t truck (body ~1.4 Hz, axle hop ~12 Hz; tyre damping ratio ~3 %)
    "truck": dataclasses.replace(TRUCK_VEHICLE, cu1=CU, cu2=CU),
    # VBI-2D's shipped two-axle truck (A01_VBI_input_and_run.m, Vehicle_2)
    "vbi2d": HalfCar(10000.0, 2.0, 2.0, 1000.0, 1000.0, 1e4, 1e4, 1e6, 1e6, 1e6, 1e6,
                     inertia=20000.0, cu1=CU, cu2=CU),
}  # fmt: skip
SETS = ("exact", "noise", "gps")
QUICK = (("truck", "L30-3.05Hz", "noise"), ("truck", "L30-3.05Hz", "gps"))


def _session(vehicle: HalfCar, bridge: str, kind: str, seed: int, folder: Path) -> tuple[Path, float]:
    """The session's run CSV and the bridge's first frequency (the generator's fine mesh), Hz."""
    from vbisi.field import preprocess
    from vbisi.io.files import write_csv, write_json
    from vbisi.io.sessions import read_session, write_preprocess, write_session
    from vbisi.model.road import iso8608_profile
    from vbisi.synth.independent import simulate_crossing
    from vbisi.synth.independent_raw import exact_run, synthesize_session

    beam = BRIDGES[bridge]
    road = iso8608_profile("A", -60.0, beam.length + vehicle.wheelbase + 60.0, np.random.default_rng(seed))
    res = simulate_crossing(vehicle, beam, road, SPEED, x_start=-40.0, x_after=LEAD + 15.0)
    rng = np.random.default_rng(seed + 500_000)
    folder.mkdir(parents=True, exist_ok=True)
    if kind in ("exact", "noise"):
        run = folder / "run.csv"
        noise = NOISE if kind == "noise" else None
        write_csv(run, exact_run(res, beam.length, lead=LEAD, noise_rms=noise, rng=rng))
        truth = dict(res.truth)
    else:
        session, truth = synthesize_session(res, vehicle, beam, rng)
        write_session(folder, session)
        write_preprocess(folder / "pre", preprocess(read_session(folder / "session.toml")), session)
        run = folder / "pre" / "crossing_01" / "run.csv"
    write_json(folder / "truth.json", truth)
    return run, float(truth["bridge_frequencies_hz"][0])


MODES = ("identified", "known", "before")
"""How the identification file states the tyre damping: ``[prior] cu1, cu2`` (identified),
``[known] cu1, cu2`` (known) or not at all (before: the tyres as pure springs)."""


def _config(vehicle: HalfCar, beam, prior: np.ndarray, mode: str):
    """The identification file of ``mode`` (:data:`MODES`); ``prior`` holds the 19 unknowns and
    the tyre damping's prior (21 values: the last two are used where it is identified)."""
    from vbisi.io.config import parse_identification

    names = parameter_names(beam.n_elements, tyre_damping=True)
    p = dict(zip(names, prior.tolist(), strict=True))
    if mode != "identified":
        del p["cu1"], p["cu2"]
    known = {
        "M": vehicle.total_mass,
        "D": vehicle.wheelbase,
        "length": beam.length,
        "elements": beam.n_elements,
    }
    factor = vehicle.pitch_inertia / (vehicle.ms * vehicle.d1 * vehicle.d2)
    if abs(factor - 1.0) > 1e-12:
        known["inertia_factor"] = factor
    if mode == "known":
        known["cu1"], known["cu2"] = vehicle.cu1, vehicle.cu2
    tab = {k: v for k, v in p.items() if not k.startswith("EI_")}
    tab["EI"] = [p[f"EI_{j + 1}"] for j in range(beam.n_elements)]
    text = "\n".join(
        [
            f"[{sec}]\n" + "\n".join(f"{k} = {json.dumps(v)}" for k, v in d.items())
            for sec, d in (("known", known), ("prior", tab))
        ]
    )
    return parse_identification(tomllib.loads(text), "<bench_tyre>")


def _identify(
    run: Path, vehicle: HalfCar, beam, f1_true: float, seed: int, mode: str, cu_prior: float | None = None
) -> dict:
    from vbisi.app.workflows import identify_runs, read_measurement, result_document

    truth = pack(vehicle, beam, tyre_damping=True)
    # The first 19 draws are those of the 19-value prior (the same seed gives the same prior).
    prior = truth * np.random.default_rng(seed + 900_000).uniform(0.8, 1.2, truth.size)
    if cu_prior is not None:  # the tyre damping's prior this factor off the truth
        prior[-2:] = truth[-2:] * cu_prior
    config = _config(vehicle, beam, prior, mode)
    t0 = time.perf_counter()
    result = identify_runs(read_measurement(run), config)
    wall = time.perf_counter() - t0
    doc = result_document(result, config, str(run))
    f1 = float(result.frequencies_hz[0])
    n19 = 12 + beam.n_elements
    x = np.asarray(result.x)
    rel = np.abs(x[:n19] - truth[:n19]) / truth[:n19]
    fq = doc.get("fit_quality")
    label = fq if isinstance(fq, str) else f"{fq.get('status')} {float(fq.get('ratio', np.nan)):.3g}x"
    unc = doc["uncertainty"]
    lo, hi = unc["f1_hz"]["ci95"]
    out = {
        "fit": label,
        "f1_err": (f1 - f1_true) / f1_true,
        "median": float(np.median(rel)),
        "f1_covered": bool(lo <= f1_true <= hi),
        "wall_s": wall,
        "cu": {},
    }
    if mode == "identified":
        for i, key in enumerate(("cu1", "cu2")):
            e = unc["parameters"][key]
            true = truth[n19 + i]
            out["cu"][key] = {
                "err": float(x[n19 + i] / true - 1.0),
                "prior_err": float(prior[n19 + i] / true - 1.0),
                "rel_std": float(e["rel_std"]),
                "covered": bool(e["ci95"][0] <= true <= e["ci95"][1]),
                "determined": bool(e["determined"]),
                "prior_share": float(e["prior_share"]),
            }
    return out


def _cu_cell(r: dict, key: str) -> str:
    c = r["cu"].get(key)
    if c is None:
        return "—"
    det = "determined" if c["determined"] else "not determined"
    cover = "covers" if c["covered"] else "misses"
    return (
        f"{100 * c['err']:+.1f} % (prior {100 * c['prior_err']:+.0f} %), ±{100 * c['rel_std']:.0f} % "
        f"{cover}, share {c['prior_share']:.2f} {det}"
    )


def speed(repeats: int = 20) -> None:
    """Per-call time of the compiled residual and its Jacobian, tyres undamped and damped (the
    paper's crossing, 7 elements, 1 ms)."""
    from vbisi.app.workflows import simulate_scenario
    from vbisi.experiments.validate import paper_scenario
    from vbisi.inverse.objective import Measurement, Objective
    from vbisi.model.params import Known

    print("| tyres | residual, ms | Jacobian (20 residuals), ms |")
    print("|---|---|---|")
    for cu in (0.0, CU):
        sc = paper_scenario(True)
        sc = dataclasses.replace(sc, vehicle=dataclasses.replace(sc.vehicle, cu1=cu, cu2=cu))
        cr = simulate_scenario(sc)
        obj = Objective(
            Measurement(cr.result.t, cr.result.x_axles, cr.acc), Known.from_truth(sc.vehicle, sc.beam)
        )
        theta = pack(sc.vehicle, sc.beam)
        fast = obj.fast
        fast.residual(theta * 1.01)
        fast.jacobian(theta)  # compiled and warm
        times = {}
        for name, call in (("r", fast.residual), ("j", fast.jacobian)):
            best = np.inf
            for k in range(repeats):  # a new theta each time (no part of it seen before)
                arg = theta * (1.0 + 1e-3 * (k + 1))
                t0 = time.perf_counter()
                call(arg)
                best = min(best, time.perf_counter() - t0)
            times[name] = 1e3 * best
        label = "undamped" if cu == 0 else f"cu = {cu:g} N s/m known"
        print(f"| {label} | {times['r']:.2f} | {times['j']:.1f} |", flush=True)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--speed", action="store_true", help="only the residual's per-call time (best of 20)")
    ap.add_argument("--quick", action="store_true", help="two sessions (the truck on the 30 m bridge)")
    ap.add_argument(
        "--out", type=Path, default=None, help="keep the sessions here (default: a temporary folder)"
    )
    ap.add_argument(
        "--modes", nargs="+", choices=MODES, default=list(MODES), help="how the tyre damping is stated"
    )
    ap.add_argument(
        "--cu-prior",
        type=float,
        default=None,
        help="cu's prior as this factor times the truth (default U(0.8, 1.2))",
    )
    ap.add_argument("--cells", nargs="+", default=None, help="VEHICLE:BRIDGE:SET cells (default: all)")
    args = ap.parse_args(argv)
    if args.speed:
        speed()
        return 0
    cells = (
        QUICK
        if args.quick
        else [(v, b, s) for v in VEHICLES for b in ("L30-3.05Hz", "L20-6.0Hz") for s in SETS]
    )
    if args.cells:
        cells = [tuple(c.split(":")) for c in args.cells]
    root = args.out or Path(tempfile.mkdtemp(prefix="bench_tyre_"))
    print(
        "| vehicle | bridge | set | tyres in the model | fit | f1 error | median err (19) | f1 in CI95 "
        "| cu1 | cu2 | s |"
    )
    print("|---|---|---|---|---|---|---|---|---|---|---|")
    for i, (v, b, s) in enumerate(cells):
        vehicle, beam = VEHICLES[v], BRIDGES[b]
        seed = 10 * list(VEHICLES).index(v) + list(BRIDGES).index(b)
        run, f1_true = _session(vehicle, b, s, seed, root / f"{v}-{b}-{s}")
        for mode in args.modes:
            r = _identify(run, vehicle, beam, f1_true, seed + i, mode, args.cu_prior)
            model = {
                "identified": f"cu = {vehicle.cu1:g} identified",
                "known": f"cu = {vehicle.cu1:g} known",
                "before": "cu = 0 (before)",
            }[mode]
            print(
                f"| {v} | {b} | {s} | {model} | {r['fit']} | {100 * r['f1_err']:+.2f} % | "
                f"{100 * r['median']:.1f} % | {'yes' if r['f1_covered'] else 'no'} | "
                f"{_cu_cell(r, 'cu1')} | {_cu_cell(r, 'cu2')} | {r['wall_s']:.0f} |",
                flush=True,
            )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
