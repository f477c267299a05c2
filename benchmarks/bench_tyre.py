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

``all`` is the grid's ``all`` set: as ``gps`` with engine lines (13 Hz and the axle hop) and a
variable speed (+10 % on the approach, -20 % across the bridge); ``gps`` has no engine lines
(as the grid's). ``truck0`` and ``vbi2d0`` are the same trucks with undamped tyres
(``cu = 0``), identified with pure-spring tyres (the right model for them): on the same roads,
noise and prior factors they give the grid's usual accuracy beside the damped trucks'.

Run: ``PYTHONPATH=src python benchmarks/bench_tyre.py [--quick] [--out DIR] [--modes ...]``.
Prints a Markdown table: fit quality, f1 error, median error of the 19 parameters, whether the
f1 interval covers the truth, each identified ``cu``'s error, its interval's half width
(``rel_std``), whether it covers the truth and whether it is ``determined``, the wall time.
``--speed``: the compiled residual's and Jacobian's per-call time with and without tyre damping.

The acceptance over many sessions (issue 27)::

    nice -n 5 python benchmarks/bench_tyre.py --out DIR --seeds 4 --sets noise gps all \
        --vehicles truck vbi2d --modes identified
    nice -n 5 python benchmarks/bench_tyre.py --out DIR --seeds 4 --sets noise gps all \
        --vehicles truck0 vbi2d0 --modes before
    python benchmarks/bench_tyre.py --out DIR --summary

Each identification's row is appended to ``DIR/rows.jsonl`` (a rerun skips the rows there;
sessions are cached under ``DIR``); ``--summary`` prints the rates per vehicle and set from it:
the share ``consistent`` (and the other verdicts), the median |f1 error|, the f1 interval's
coverage, and for ``cu``: how often ``determined``, of those how many within 10 % and covered.
Session ``k`` of a cell (``--seeds``) has the seed ``1000 k + 10 i_vehicle + i_bridge`` (the
undamped twin the damped truck's), so ``k = 0`` is the one-session table's road and noise.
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
VEHICLES.update({f"{k}0": dataclasses.replace(v, cu1=0.0, cu2=0.0) for k, v in list(VEHICLES.items())})
"""The damped trucks and their undamped twins (``truck0``, ``vbi2d0``: ``cu = 0``)."""
SETS = ("exact", "noise", "gps")
"""The one-session table's sets (the default)."""
ALL_SETS = ("exact", "noise", "gps", "all")
QUICK = (("truck", "L30-3.05Hz", "noise"), ("truck", "L30-3.05Hz", "gps"))


def session_seed(vehicle: str, bridge: str, k: int = 0) -> int:
    """The seed of session ``k`` of a vehicle and bridge (its road, noise and GPS; an undamped
    twin ``truck0`` shares the damped truck's)."""
    base = vehicle[:-1] if vehicle.endswith("0") else vehicle
    return 1000 * k + 10 * list(VEHICLES).index(base) + list(BRIDGES).index(bridge)


def _session(vehicle: HalfCar, bridge: str, kind: str, seed: int, folder: Path) -> tuple[Path, float]:
    """The session's run CSV and the bridge's first frequency (the generator's fine mesh), Hz
    (made once: a folder with its ``truth.json`` is read back)."""
    from vbisi.field import preprocess
    from vbisi.io.files import write_csv, write_json
    from vbisi.io.sessions import read_session, write_preprocess, write_session
    from vbisi.model.road import iso8608_profile
    from vbisi.synth.independent import simulate_crossing
    from vbisi.synth.independent_raw import exact_run, synthesize_session

    run = folder / ("run.csv" if kind in ("exact", "noise") else "pre/crossing_01/run.csv")
    if (folder / "truth.json").exists() and run.exists():
        truth = json.loads((folder / "truth.json").read_text())
        return run, float(truth["bridge_frequencies_hz"][0])
    beam = BRIDGES[bridge]
    road = iso8608_profile("A", -60.0, beam.length + vehicle.wheelbase + 60.0, np.random.default_rng(seed))
    # the grid's variable speed for ``all`` (vbisi.experiments.robustness)
    changes = ((-35.0, -15.0, 0.1), (0.0, beam.length, -0.2)) if kind == "all" else ()
    res = simulate_crossing(vehicle, beam, road, SPEED, changes=changes, x_start=-40.0, x_after=LEAD + 15.0)
    rng = np.random.default_rng(seed + 500_000)
    folder.mkdir(parents=True, exist_ok=True)
    if kind in ("exact", "noise"):
        noise = NOISE if kind == "noise" else None
        write_csv(run, exact_run(res, beam.length, lead=LEAD, noise_rms=noise, rng=rng))
        truth = dict(res.truth)
    else:
        session, truth = synthesize_session(res, vehicle, beam, rng, engine=kind == "all")
        write_session(folder, session)
        write_preprocess(folder / "pre", preprocess(read_session(folder / "session.toml")), session)
    write_json(folder / "truth.json", truth)  # last: marks a complete session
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
    run: Path,
    vehicle: HalfCar,
    beam,
    f1_true: float,
    seed: int,
    mode: str,
    cu_prior: float | None = None,
    prior: np.ndarray | None = None,
) -> dict:
    """Identify one run (``mode``: :data:`MODES`) and score it against the truth; ``prior`` (21
    values) replaces the seeded one (``benchmarks/tyre_campaigns.py``: a campaign's)."""
    from vbisi.app.workflows import identify_runs, read_measurement, result_document

    truth = pack(vehicle, beam, tyre_damping=True)
    if prior is None:
        # The first 19 draws are those of the 19-value prior (the same seed gives the same prior).
        prior = truth * np.random.default_rng(seed + 900_000).uniform(0.8, 1.2, truth.size)
    prior = np.array(prior, dtype=float)
    if cu_prior is not None:  # the tyre damping's prior this factor off the truth
        prior[-2:] = truth[-2:] * cu_prior
    config = _config(vehicle, beam, prior, mode)
    t0, c0 = time.perf_counter(), time.process_time()
    result = identify_runs(read_measurement(run), config)
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    doc = result_document(result, config, str(run))
    return {**scores(doc, vehicle, beam, f1_true, prior, mode), "wall_s": wall, "cpu_s": cpu}


def scores(doc: dict, vehicle: HalfCar, beam, f1_true: float, prior: np.ndarray, mode: str) -> dict:
    """A result document's scores against the truth: fit quality, f1 (error, interval), the 19
    unknowns' median error and, where ``mode`` is ``identified``, each ``cu``'s error, interval
    half width, coverage and ``determined`` (a single run's or a joint fit's shared vehicle)."""
    truth = pack(vehicle, beam, tyre_damping=True)
    names = parameter_names(beam.n_elements, tyre_damping=True)
    f1 = float(doc["bridge_frequencies_hz"][0])
    n19 = 12 + beam.n_elements
    x = np.array([doc["parameters"][k] for k in names[:n19]], dtype=float)
    rel = np.abs(x - truth[:n19]) / truth[:n19]
    fq = doc.get("fit_quality")
    label = fq if isinstance(fq, str) else str(fq.get("status"))
    if isinstance(fq, dict) and fq.get("ratio") is not None:
        label += f" {float(fq['ratio']):.3g}x"
    unc = doc["uncertainty"]
    lo, hi = unc["f1_hz"]["ci95"]
    out = {
        "fit": label,
        "status": fq if isinstance(fq, str) else str(fq.get("status")),
        "f1": f1,
        "f1_true": f1_true,
        "f1_err": (f1 - f1_true) / f1_true,
        "median": float(np.median(rel)),
        "f1_covered": bool(lo <= f1_true <= hi),
        "f1_ci95": [float(lo), float(hi)],
        "f1_determined": bool(unc["f1_hz"].get("determined")),
        "f1_prior_share": float(unc["f1_hz"].get("prior_share", np.nan)),
        "modes": unc.get("modes", []),
        "x": x.tolist(),
        "cu": {},
    }
    if mode == "identified":
        for i, key in enumerate(("cu1", "cu2")):
            e = unc["parameters"][key]
            true = truth[n19 + i]
            out["cu"][key] = {
                "err": float(doc["parameters"][key] / true - 1.0),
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


def summary(rows: list[dict]) -> str:
    """The acceptance's rates of the rows :func:`main` wrote (Markdown): per vehicle, per bridge
    and over both, per set and over the field-like sets (``gps``, ``all``)."""
    lines = [
        "| vehicle | bridge | sets | n | consistent | others | median abs f1 err % | f1 covered "
        "| f1 determined (covered) | cu determined | of them within 10 % | of them covered "
        "| cu covered (all) |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    groups = []
    for v in dict.fromkeys(r["vehicle"] for r in rows):
        bridges = list(dict.fromkeys(r["bridge"] for r in rows if r["vehicle"] == v))
        sets = list(dict.fromkeys(r["set"] for r in rows if r["vehicle"] == v))
        set_groups = [(st,) for st in sets]
        if {"gps", "all"} <= set(sets):
            set_groups.append(("gps", "all"))
        for b in [*bridges, None] if len(bridges) > 1 else bridges:
            groups += [(v, b, sg) for sg in set_groups]
    for v, b, sets in groups:
        g = [r for r in rows if r["vehicle"] == v and r["set"] in sets and b in (None, r["bridge"])]
        n = len(g)
        verdicts: dict[str, int] = {}
        for r in g:
            verdicts[r["status"]] = verdicts.get(r["status"], 0) + 1
        cons = verdicts.pop("consistent", 0)
        others = ", ".join(f"{k} {c}" for k, c in sorted(verdicts.items())) or "—"
        f1 = np.median([abs(r["f1_err"]) for r in g])
        cov = sum(r["f1_covered"] for r in g)
        f1_det = [r for r in g if r["f1_determined"]]
        cus = [c for r in g for c in r["cu"].values()]
        if cus:
            det = [c for c in cus if c["determined"]]
            within = sum(abs(c["err"]) <= 0.1 for c in det)
            dcov = sum(c["covered"] for c in det)
            cu_text = (
                f"{len(det)}/{len(cus)} | {within}/{len(det)} | {dcov}/{len(det)} | "
                f"{sum(c['covered'] for c in cus)}/{len(cus)}"
            )
        else:
            cu_text = "— | — | — | —"
        lines.append(
            f"| {v} | {b or 'both'} | {' + '.join(sets)} | {n} | {cons}/{n} | {others} | {100 * f1:.2f} "
            f"| {cov}/{n} | {len(f1_det)} ({sum(r['f1_covered'] for r in f1_det)}) | {cu_text} |"
        )
    return "\n".join(lines)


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
    ap.add_argument("--seeds", type=int, default=1, help="sessions per cell (seeds 0 .. N-1)")
    ap.add_argument("--sets", nargs="+", choices=ALL_SETS, default=list(SETS), help="the sets")
    ap.add_argument("--vehicles", nargs="+", choices=list(VEHICLES), default=["truck", "vbi2d"])
    ap.add_argument("--bridges", nargs="+", choices=list(BRIDGES), default=["L30-3.05Hz", "L20-6.0Hz"])
    ap.add_argument("--summary", action="store_true", help="only print the rates of OUT/rows.jsonl")
    args = ap.parse_args(argv)
    if args.speed:
        speed()
        return 0
    if args.summary:
        if args.out is None:
            ap.error("--summary reads OUT/rows.jsonl: give --out")
        text = (args.out / "rows.jsonl").read_text().splitlines()
        print(summary([json.loads(line) for line in text if line.strip()]))
        return 0
    cells = (
        QUICK if args.quick else [(v, b, s) for v in args.vehicles for b in args.bridges for s in args.sets]
    )
    if args.cells:
        cells = [tuple(c.split(":")) for c in args.cells]
    root = args.out or Path(tempfile.mkdtemp(prefix="bench_tyre_"))
    root.mkdir(parents=True, exist_ok=True)
    log = root / "rows.jsonl"
    done = set()
    if log.exists():
        for line in log.read_text().splitlines():
            if line.strip():
                r = json.loads(line)
                done.add((r["vehicle"], r["bridge"], r["set"], r["k"], r["mode"], r.get("cu_prior_factor")))
    print(
        "| vehicle | bridge | set | k | tyres in the model | fit | f1 error | median err (19) | f1 in CI95 "
        "| cu1 | cu2 | s (CPU s) |"
    )
    print("|---|---|---|---|---|---|---|---|---|---|---|---|")
    for k in range(args.seeds):
        for v, b, s in cells:
            vehicle, beam = VEHICLES[v], BRIDGES[b]
            seed = session_seed(v, b, k)
            name = f"{v}-{b}-{s}" if k == 0 else f"{v}-{b}-{s}-k{k}"
            run, f1_true = _session(vehicle, b, s, seed, root / name)
            for mode in args.modes:
                if mode != "before" and not vehicle.tyre_damped:
                    continue  # an undamped twin has no cu to state
                if (v, b, s, k, mode, args.cu_prior) in done:
                    continue
                # the prior's factors: one draw per session and set (the twin's the damped truck's)
                r = _identify(run, vehicle, beam, f1_true, seed + 7 * ALL_SETS.index(s), mode, args.cu_prior)
                model = {
                    "identified": f"cu = {vehicle.cu1:g} identified",
                    "known": f"cu = {vehicle.cu1:g} known",
                    "before": "cu = 0 (before)" if vehicle.tyre_damped else "cu = 0 (undamped truck)",
                }[mode]
                print(
                    f"| {v} | {b} | {s} | {k} | {model} | {r['fit']} | {100 * r['f1_err']:+.2f} % | "
                    f"{100 * r['median']:.1f} % | {'yes' if r['f1_covered'] else 'no'} | "
                    f"{_cu_cell(r, 'cu1')} | {_cu_cell(r, 'cu2')} | {r['wall_s']:.0f} ({r['cpu_s']:.0f}) |",
                    flush=True,
                )
                row = {"vehicle": v, "bridge": b, "set": s, "k": k, "mode": mode, "seed": seed}
                row.update(r, cu_prior_factor=args.cu_prior)
                with log.open("a") as fh:
                    fh.write(json.dumps(row) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
