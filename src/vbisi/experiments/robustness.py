"""Robustness benchmark: identification on data from the independent generator (an edge).

A grid of sessions, 4 vehicle classes x 3 bridges x 4 perturbation sets, each made by
:mod:`vbisi.synth.independent` (a monolithic full-FE simulation that is not the identification's
model) and identified the way a user would: the perturbation sets

- ``exact``: the simulated accelerations and axle positions, cut as ``preprocess`` cuts;
- ``noise``: the same with white noise (0.02 m/s^2 body, 0.05 m/s^2 axles);
- ``gps``: a raw session (tilted tri-axial sensors at 200/250/500 Hz, noise, bias; 10 Hz GPS
  with white error, an along-track bias with a random walk and a receiver latency) through
  ``vbisi.field.preprocess``;
- ``all``: as ``gps`` with engine lines (13 Hz and the axle-hop frequency) and a variable
  speed (+10 % on the approach, -20 % across the bridge).

Each session's prior is drawn from the truth (seeded; :data:`PRIOR_DRAWS`, ``prior_draw``):
``"within20"`` (default) the truth times ``U(0.8, 1.2)`` per parameter; ``"off20-30"`` a prior
20-30 % off: every parameter but the stiffnesses times ``1 +- U(0.2, 0.3)`` (random sign), the
element EIs a common factor ``1 +- U(0.2, 0.3)`` times an element scatter ``U(0.95, 1.05)``
(a bridge whose as-built stiffness is off its drawing by tens of percent). ``prior_sigma``
overrides ``[method] prior_sigma`` (e.g. 0.12, the default before 0.4). Per session: the f1
error, the median error of the 19 parameters, whether each 95 % interval covers the truth, the
same for the quantities marked ``determined`` (parameters and derived: f1, zeta1, the vehicle's
ratios), ``fit_quality`` where the result has one, the wall time. Sessions are cached under
``OUT/sessions/`` (a rerun only re-identifies).

Beyond the default grid, :data:`SUPPORT_BRIDGES` (selected by name: ``run(bridges=...)``,
``benchmarks/robustness.py --bridges``) are bridges on other supports (docs/method.md,
"Supports"): two continuous 20 m spans and a 30 m span on elastic end bearings. Their supports
reach the generator through the :class:`~vbisi.model.params.Beam` and identification through
``[known] supports`` / ``support_stiffness``, as a user's file would give them.

Writes ``OUT/robustness.csv`` (one row per session), ``OUT/robustness.json`` (rows and the
summary) and ``OUT/robustness.md`` (the Markdown summary table).
"""

from __future__ import annotations

import json
import math
import subprocess
import time
import tomllib
from collections.abc import Callable
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from vbisi.model.params import PAPER_VEHICLE, Beam, HalfCar, pack, parameter_names

N_ELEMENTS = 7
"""Identification mesh (19 unknowns)."""
SPEED = 8.1
"""Initial speed, m/s."""
LEAD = 10.0
"""Road kept before and after the bridge, m."""


def _rayleigh(f1: float, zeta: float = 0.02) -> tuple[float, float]:
    """Rayleigh alpha, beta for the damping ratio ``zeta`` at f1 and f2 = 4 f1 (simply supported)."""
    w1, w2 = 2 * np.pi * f1, 8 * np.pi * f1
    return 2 * zeta * w1 * w2 / (w1 + w2), 2 * zeta / (w1 + w2)


def _bridge(length: float, EI: float, rhoA: float) -> Beam:
    f1 = np.pi / (2 * length**2) * math.sqrt(EI / rhoA)
    a, b = _rayleigh(f1)
    return Beam(length, N_ELEMENTS, EI, rhoA, a, b)


VEHICLES: dict[str, HalfCar] = {
    # the paper's Table 2 vehicle (soft suspension: body modes ~0.12 Hz)
    "paper": PAPER_VEHICLE,
    # issue 11's stiff truck: axle hop 13 Hz
    "stiff": HalfCar(13060.0, 2.18, 2.67, 320.0, 320.0, 3e4, 3e4, 4e5, 4e5, 1.75e6, 1.75e6),
    # a light van (3 t; body ~1.1 Hz, axle hop ~9.7 Hz), pitch inertia 0.9 ms d1 d2
    "van": HalfCar(2500.0, 1.4, 1.9, 150.0, 150.0, 3e3, 3e3, 6e4, 6e4, 5e5, 5e5,
                   inertia=0.9 * 2500 * 1.4 * 1.9),
    # a heavy truck (24 t; body ~1.7 Hz, axle hop ~12 Hz), pitch inertia 1.2 ms d1 d2
    "heavy": HalfCar(22000.0, 2.5, 3.5, 1000.0, 1000.0, 5e4, 5e4, 1.2e6, 1.2e6, 4.5e6, 4.5e6,
                     inertia=1.2 * 22000 * 2.5 * 3.5),
}  # fmt: skip

BRIDGES: dict[str, Beam] = {
    "L30-3.05Hz": _bridge(30.0, 5.5e10, 1.8e4),  # the paper's bridge
    "L20-6.0Hz": _bridge(20.0, 2.8e10, 1.2e4),
    "L30.9-18.6Hz": _bridge(30.88, 3.19e12, 2.5e4),  # Matsumi Bridge's span and f1
}
"""The default grid's bridges (simply supported, :data:`N_ELEMENTS` elements)."""


def _supported_bridge(
    length: float,
    n_elements: int,
    EI: float,
    rhoA: float,
    supports: tuple[float, ...] | None = None,
    support_stiffness: tuple[float, ...] | None = None,
    zeta: float = 0.02,
) -> Beam:
    """A bridge on ``supports`` / ``support_stiffness`` with Rayleigh damping ``zeta`` on modes 1
    and 2 of the supported beam (their frequencies are not f1 and 4 f1 there)."""
    from vbisi.model.bridge import modal_basis

    kw = {"supports": supports, "support_stiffness": support_stiffness}
    w1, w2 = np.sqrt(modal_basis(Beam(length, n_elements, EI, rhoA, **kw)).w2[:2])
    return Beam(length, n_elements, EI, rhoA, 2 * zeta * w1 * w2 / (w1 + w2), 2 * zeta / (w1 + w2), **kw)


SUPPORT_BRIDGES: dict[str, Beam] = {
    # two continuous 20 m spans of the 20 m bridge's section: f1 = 6.0 Hz (one span's), f2 = 9.4 Hz
    "2x20m": _supported_bridge(40.0, 8, 2.8e10, 1.2e4, supports=(0.0, 20.0, 40.0)),
    # the paper's 30 m span on elastic end bearings (a deck end on several elastomeric bearings)
    "L30-bearings": _supported_bridge(30.0, N_ELEMENTS, 5.5e10, 1.8e4, support_stiffness=(1e10, 1e10)),
    # softer bearings: the deck's ends move by the reaction / 1e9 N/m (docs/method.md, "Supports")
    "L30-bearings1e9": _supported_bridge(30.0, N_ELEMENTS, 5.5e10, 1.8e4, support_stiffness=(1e9, 1e9)),
}
"""Bridges on other supports, not in the default grid (chosen by name; docs/method.md,
"Supports"). 2 x 20 m needs 8 elements (each support on a node)."""


def bridge(name: str) -> Beam:
    """The bridge ``name`` of :data:`BRIDGES` or :data:`SUPPORT_BRIDGES`."""
    if name in BRIDGES:
        return BRIDGES[name]
    if name in SUPPORT_BRIDGES:
        return SUPPORT_BRIDGES[name]
    raise ValueError(f"unknown bridge {name!r}: one of {', '.join([*BRIDGES, *SUPPORT_BRIDGES])}")


def _bridge_index(name: str) -> int:
    """The bridge's place in :data:`BRIDGES` then :data:`SUPPORT_BRIDGES` (its road's seed)."""
    return [*BRIDGES, *SUPPORT_BRIDGES].index(name)


SETS = ("exact", "noise", "gps", "all")
NOISE = (0.02, 0.02, 0.05, 0.05)

QUICK = (("stiff", "L30-3.05Hz", "exact"), ("stiff", "L30-3.05Hz", "all"), ("paper", "L20-6.0Hz", "noise"))

PRIOR_DRAWS = ("within20", "off20-30")
"""How a session's prior is drawn from the truth (this module's docstring)."""


@dataclass(frozen=True)
class GridCell:
    """One cell of the grid: a vehicle, a bridge, a perturbation set and a seed (it makes one session)."""

    vehicle: str
    bridge: str
    set: str
    seed: int

    @property
    def name(self) -> str:
        return f"{self.vehicle}-{self.bridge}-{self.set}"


def sessions(
    quick: bool = False,
    seed: int = 0,
    bridges: tuple[str, ...] | list[str] | None = None,
    vehicles: tuple[str, ...] | list[str] | None = None,
) -> list[GridCell]:
    """The grid (48 sessions), or the :data:`QUICK` handful; ``bridges`` / ``vehicles`` (names
    of :data:`BRIDGES` or :data:`SUPPORT_BRIDGES`, of :data:`VEHICLES`) replace the grid's, every
    set for each pair (a session's seed, hence its road, depends on its names only)."""
    if quick and (bridges is not None or vehicles is not None):
        raise ValueError("quick is its own handful of sessions: give it no bridges or vehicles")
    for b in bridges or ():
        bridge(b)  # an unknown name is an error here, not in a worker
    for v in vehicles or ():
        if v not in VEHICLES:
            raise ValueError(f"unknown vehicle {v!r}: one of {', '.join(VEHICLES)}")
    vs, bs = list(vehicles or VEHICLES), list(bridges or BRIDGES)
    cells = QUICK if quick else [(v, b, s) for v in vs for b in bs for s in SETS]
    out = []
    for v, b, s in cells:
        iv, ib = list(VEHICLES).index(v), _bridge_index(b)
        out.append(GridCell(v, b, s, 1000 * seed + 10 * iv + ib))  # one road per vehicle x bridge
    return out


# ---------------------------------------------------------------------------------------------
# Generation (cached)
# ---------------------------------------------------------------------------------------------


def _crossing(vehicle: HalfCar, beam: Beam, seed: int, variable: bool):
    from vbisi.model.road import iso8608_profile
    from vbisi.synth.independent import simulate_crossing

    road = iso8608_profile("A", -60.0, beam.length + vehicle.wheelbase + 60.0, np.random.default_rng(seed))
    changes = ((-35.0, -15.0, 0.1), (0.0, beam.length, -0.2)) if variable else ()
    return simulate_crossing(vehicle, beam, road, SPEED, changes=changes, x_start=-40.0, x_after=LEAD + 15.0)


def generate(s: GridCell, root: Path) -> Path:
    """Make (or find) the session's folder; returns the run CSV identification reads."""
    from vbisi.field import preprocess
    from vbisi.io.files import write_csv, write_json
    from vbisi.io.sessions import read_session, write_preprocess, write_session
    from vbisi.synth.independent_raw import exact_run, synthesize_session

    folder = root / s.name
    run = folder / ("run.csv" if s.set in ("exact", "noise") else "pre/crossing_01/run.csv")
    if (folder / "truth.json").exists() and run.exists():
        return run
    folder.mkdir(parents=True, exist_ok=True)
    vehicle, beam = VEHICLES[s.vehicle], bridge(s.bridge)
    res = _crossing(vehicle, beam, s.seed, variable=s.set == "all")
    rng = np.random.default_rng(s.seed + 500_000 + SETS.index(s.set))
    if s.set in ("exact", "noise"):
        cols = exact_run(res, beam.length, lead=LEAD, noise_rms=NOISE if s.set == "noise" else None, rng=rng)
        write_csv(run, cols)
        truth = dict(res.truth)
        truth["noise_rms"] = list(NOISE) if s.set == "noise" else [0.0] * 4
    else:
        # the raw layout `vbisi preprocess` reads, truth.json beside session.toml
        session, truth = synthesize_session(res, vehicle, beam, rng, engine=s.set == "all")
        write_session(folder, session)
        result = preprocess(read_session(folder / "session.toml"))
        write_preprocess(folder / "pre", result, session)
    truth["session"] = {"name": s.name, "set": s.set, "seed": s.seed}
    write_json(folder / "truth.json", truth)  # last: marks a complete session
    return run


# ---------------------------------------------------------------------------------------------
# Identification and scoring
# ---------------------------------------------------------------------------------------------


def draw_prior(
    truth: np.ndarray, n_elements: int, how: str, rng: np.random.Generator, known=None
) -> np.ndarray:
    """A prior drawn around ``truth`` (order of :func:`vbisi.model.params.parameter_names`) as
    :data:`PRIOR_DRAWS` ``how`` says; redrawn until feasible under ``known`` when given."""
    from vbisi.model.params import is_feasible

    if how not in PRIOR_DRAWS:
        raise ValueError(f"prior_draw must be one of {', '.join(PRIOR_DRAWS)}, got {how!r}")
    truth = np.asarray(truth, dtype=float)
    n_other = truth.size - n_elements
    for _ in range(1000):
        if how == "within20":
            factor = rng.uniform(0.8, 1.2, truth.size)
        else:
            off = rng.uniform(0.2, 0.3, n_other + 1) * rng.choice([-1.0, 1.0], n_other + 1)
            scatter = rng.uniform(0.95, 1.05, n_elements)
            factor = np.concatenate([1.0 + off[:n_other], (1.0 + off[n_other]) * scatter])
        prior = truth * factor
        if known is None or is_feasible(prior, known):
            return prior
    raise ValueError("no feasible prior drawn")  # pragma: no cover - the grid's vehicles are far from it


def _config(
    vehicle: HalfCar,
    beam: Beam,
    prior: np.ndarray,
    max_evaluations: int | None,
    weighting: str | None = None,
    prior_sigma: float | None = None,
):
    from vbisi.io.config import parse_identification

    names = parameter_names(beam.n_elements)
    p = dict(zip(names, prior.tolist(), strict=True))
    known: dict[str, Any] = {
        "M": vehicle.total_mass,
        "D": vehicle.wheelbase,
        "length": beam.length,
        "elements": beam.n_elements,
    }
    if not beam.simply_supported:
        known["supports"] = list(beam.support_positions)
    if beam.support_stiffness is not None:
        known["support_stiffness"] = list(beam.support_stiffness)
    factor = vehicle.pitch_inertia / (vehicle.ms * vehicle.d1 * vehicle.d2)
    if abs(factor - 1.0) > 1e-12:
        known["inertia_factor"] = factor
    prior_tab = {k: v for k, v in p.items() if not k.startswith("EI_")}
    prior_tab["EI"] = [p[f"EI_{j + 1}"] for j in range(beam.n_elements)]
    data: dict[str, Any] = {"known": known, "prior": prior_tab}
    method: dict[str, Any] = {}
    if max_evaluations is not None:
        method["max_evaluations"] = int(max_evaluations)
    if weighting is not None:
        method["weighting"] = str(weighting)
    if prior_sigma is not None:
        method["prior_sigma"] = float(prior_sigma)
    if method:
        data["method"] = method
    # through TOML text, as a user's file would go
    lines = []
    for sec, tab in data.items():
        lines.append(f"[{sec}]")
        for k, v in tab.items():
            lines.append(f"{k} = {_toml_value(v)}")
    return parse_identification(tomllib.loads("\n".join(lines)), "<robustness>")


def _toml_value(v: Any) -> str:
    """``v`` as TOML text (JSON but for an infinite float: TOML's ``inf``, a rigid support)."""
    if isinstance(v, list):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    if isinstance(v, float) and math.isinf(v):
        return "inf" if v > 0 else "-inf"
    return json.dumps(v)


def _far_miss(lo: float, hi: float, value: float) -> bool:
    """Whether ``[lo, hi]`` misses ``value`` by more than two of its widths."""
    return max(lo - value, value - hi, 0.0) > 2 * max(hi - lo, 1e-300)


def interval_scores(unc: dict[str, Any], names, truth_theta, f1_true: float) -> dict[str, Any]:
    """How a result document's 95 % intervals (``uncertainty``) fare against the truth.

    Returns ``covered`` (parameters whose interval holds the truth), ``n_far_misses``
    (parameters missed by more than two widths), ``f1_ci95``, ``f1_covered``, ``f1_far_miss``.
    """
    covered, far = 0, 0
    for name, value in zip(names, truth_theta, strict=True):
        lo, hi = unc["parameters"][name]["ci95"]
        covered += lo <= value <= hi
        far += _far_miss(lo, hi, value)
    lo, hi = unc["f1_hz"]["ci95"]
    return {
        "covered": int(covered),
        "n_far_misses": int(far),
        "f1_ci95": [float(lo), float(hi)],
        "f1_covered": bool(lo <= f1_true <= hi),
        "f1_far_miss": bool(_far_miss(lo, hi, f1_true)),
        "f1_determined": bool(unc["f1_hz"].get("determined", True)),
        "f1_prior_share": unc["f1_hz"].get("prior_share"),
        "f1_std_log": float(unc["f1_hz"]["std_log"]),
    }


def determined_scores(unc: dict[str, Any], truth: dict[str, float]) -> tuple[int, int, int]:
    """``(determined, of them covered, of them missed by more than two widths)`` over the
    parameters and derived quantities of ``uncertainty`` whose true value ``truth`` holds."""
    n = cov = far = 0
    for group in ("parameters", "derived"):
        for name, entry in (unc.get(group) or {}).items():
            if name not in truth or not entry.get("determined"):
                continue
            lo, hi = entry["ci95"]
            n += 1
            cov += lo <= truth[name] <= hi
            far += _far_miss(lo, hi, truth[name])
    return n, cov, far


def true_quantities(truth_theta: np.ndarray, names, known) -> dict[str, float]:
    """The true value of every parameter and derived quantity (f1, zeta1, the vehicle's ratios)."""
    from vbisi.inverse.identifiability import derived_log_gradients

    out = dict(zip(names, np.asarray(truth_theta, float).tolist(), strict=True))
    out.update(
        {k: float(v[0]) for k, v in derived_log_gradients(np.asarray(truth_theta, float), known).items()}
    )
    return out


def identify_session(
    s: GridCell,
    root: Path,
    max_evaluations: int | None = None,
    weighting: str | None = None,
    prior_draw: str = "within20",
    prior_sigma: float | None = None,
) -> dict[str, Any]:
    """Generate (cached) and identify one session; the row of the results table
    (``weighting``: ``[method] weighting``, default the method's; ``prior_draw``: one of
    :data:`PRIOR_DRAWS`; ``prior_sigma``: ``[method] prior_sigma``, default the method's)."""
    from vbisi.app.workflows import identify_runs, read_measurement, result_document

    row: dict[str, Any] = {"session": s.name, "vehicle": s.vehicle, "bridge": s.bridge, "set": s.set}
    t0 = time.perf_counter()
    try:
        run = generate(s, root)
    except Exception as exc:  # a session that cannot be made is a result too
        row.update(error=f"generate: {type(exc).__name__}: {exc}", identify_s=0.0)
        return row
    t_gen = time.perf_counter() - t0
    vehicle, beam = VEHICLES[s.vehicle], bridge(s.bridge)
    truth_theta = pack(vehicle, beam)
    names = parameter_names(beam.n_elements)
    from vbisi.model.params import Known

    known = Known(
        vehicle.total_mass,
        vehicle.wheelbase,
        beam.length,
        beam.n_elements,
        supports=beam.supports,
        support_stiffness=beam.support_stiffness,
    )
    rng = np.random.default_rng(s.seed + 900_000 + SETS.index(s.set) + 7_000 * PRIOR_DRAWS.index(prior_draw))
    prior = draw_prior(truth_theta, beam.n_elements, prior_draw, rng, known)
    config = _config(vehicle, beam, prior, max_evaluations, weighting, prior_sigma)
    truth = json.loads((root / s.name / "truth.json").read_text())
    f1_true = float(truth["bridge_frequencies_hz"][0])
    t1 = time.perf_counter()
    try:
        result = identify_runs(read_measurement(run), config)
    except Exception as exc:
        row.update(
            error=f"{type(exc).__name__}: {exc}", generate_s=t_gen, identify_s=time.perf_counter() - t1
        )
        return row
    doc = result_document(result, config, str(run))
    theta = np.asarray(result.x, dtype=float)
    rel = np.abs(theta - truth_theta) / np.abs(truth_theta)
    f1 = float(result.frequencies_hz[0])
    row.update(
        f1_true=f1_true,
        f1=f1,
        f1_err=(f1 - f1_true) / f1_true,
        median_param_err=float(np.median(rel)),
        max_param_err=float(np.max(rel)),
        objective=float(result.fun),
        nfev=int(result.nfev),
        converged=bool(result.success),
        identify_s=float(time.perf_counter() - t1),
        generate_s=t_gen,
    )
    unc = doc.get("uncertainty")
    if unc:
        sc = interval_scores(unc, names, truth_theta, f1_true)
        row.update(
            coverage=sc["covered"] / len(names),
            n_far_misses=sc["n_far_misses"],
            f1_ci_lo=sc["f1_ci95"][0],
            f1_ci_hi=sc["f1_ci95"][1],
            f1_covered=sc["f1_covered"],
            f1_far_miss=sc["f1_far_miss"],
            f1_determined=sc["f1_determined"],
            f1_prior_share=sc["f1_prior_share"],
            f1_std_log=sc["f1_std_log"],
        )
        n_det, n_cov, n_far = determined_scores(unc, true_quantities(truth_theta, names, config.known))
        row.update(n_determined=n_det, n_determined_covered=n_cov, n_determined_far=n_far)
    if doc.get("nuisance"):  # the estimated position offset, latency, speed scale
        row["nuisance"] = json.dumps(doc["nuisance"])
    fq = doc.get("fit_quality", getattr(result, "fit_quality", None))
    if fq is not None:  # "consistent", or {"status": "misfit", "ratio": ..., ...}
        row["fit_flag"] = fq != "consistent"
        if isinstance(fq, dict):
            ratio = fq.get("ratio")
            label = str(fq.get("status", "flagged"))
            row["fit_quality"] = label if ratio is None else f"{label} {float(ratio):.3g}x"
            groups = [c["group"] for c in fq.get("prior_conflict") or []]
            if groups:  # the prior groups whose relaxing makes it fit (fit_quality.prior_conflict)
                row["prior_conflict"] = groups
                row["fit_quality"] += f" (prior: {', '.join(groups)})"
        else:
            row["fit_quality"] = str(fq)
    for k in ("gps", "timeline"):
        if k in truth:
            row[f"truth_{k}"] = json.dumps(truth[k], default=str)
    return row


def _worker(job):
    s, root, max_evaluations, weighting, prior_draw, prior_sigma = job
    return identify_session(s, Path(root), max_evaluations, weighting, prior_draw, prior_sigma)


def run(
    out: Path,
    *,
    quick: bool = False,
    workers: int = 1,
    max_evaluations: int | None = None,
    seed: int = 0,
    callback: Callable[[dict[str, Any]], None] | None = None,
    weighting: str | None = None,
    prior_draw: str = "within20",
    prior_sigma: float | None = None,
    bridges: tuple[str, ...] | list[str] | None = None,
    vehicles: tuple[str, ...] | list[str] | None = None,
) -> dict[str, Any]:
    """Run the grid; write ``robustness.csv``, ``robustness.json``, ``robustness.md`` in ``out``.

    ``prior_draw``: how each session's prior is drawn (:data:`PRIOR_DRAWS`); ``prior_sigma``:
    ``[method] prior_sigma`` for every session (default the method's); ``bridges``,
    ``vehicles``: the grid's instead of the default (:func:`sessions`).
    Returns the JSON document (``rows``, ``summary``, ``markdown``, ``commit``)."""
    if prior_draw not in PRIOR_DRAWS:
        raise ValueError(f"prior_draw must be one of {', '.join(PRIOR_DRAWS)}, got {prior_draw!r}")
    from vbisi.io.files import atomic_write_text, write_json, write_rows

    out = Path(out)
    root = out / "sessions"
    root.mkdir(parents=True, exist_ok=True)
    grid = sessions(quick, seed, bridges, vehicles)
    t0 = time.perf_counter()
    rows: list[dict[str, Any]] = []
    jobs = [(s, str(root), max_evaluations, weighting, prior_draw, prior_sigma) for s in grid]
    if workers > 1:
        with ProcessPoolExecutor(max_workers=workers) as pool:
            for row in pool.map(_worker, jobs):
                rows.append(row)
                if callback is not None:
                    callback(row)
    else:
        for job in jobs:
            row = _worker(job)
            rows.append(row)
            if callback is not None:
                callback(row)
    summary = summarize(rows)
    md = markdown(summary, rows)
    doc = {
        "commit": _commit(),
        "sessions": len(rows),
        "wall_s": time.perf_counter() - t0,
        "workers": workers,
        "max_evaluations": max_evaluations,
        "weighting": weighting,
        "prior_draw": prior_draw,
        "prior_sigma": prior_sigma,
        "bridges": bridges,
        "vehicles": vehicles,
        "summary": summary,
        "rows": rows,
        "markdown": md,
    }
    keys: list[str] = []
    for r in rows:
        keys += [k for k in r if k not in keys]
    write_rows(out / "robustness.csv", [{k: r.get(k, "") for k in keys} for r in rows])
    atomic_write_text(out / "robustness.md", md)
    write_json(out / "robustness.json", doc)
    return doc


def _commit() -> str:
    try:
        here = Path(__file__).resolve().parent
        r = subprocess.run(
            ["git", "rev-parse", "--short", "HEAD"], cwd=here, capture_output=True, text=True, timeout=10
        )
        return r.stdout.strip() or "unknown"
    except (OSError, subprocess.SubprocessError):
        return "unknown"


def _stats(group: list[dict[str, Any]]) -> dict[str, Any]:
    ok = [r for r in group if "f1_err" in r]
    f1 = np.array([abs(r["f1_err"]) for r in ok])
    med = np.array([r["median_param_err"] for r in ok])
    cov = [r["coverage"] for r in ok if "coverage" in r]
    f1c = [r["f1_covered"] for r in ok if "f1_covered" in r]
    far = [r for r in ok if r.get("f1_far_miss") or r.get("n_far_misses", 0) > 0]
    flagged_far = [r for r in far if r.get("fit_flag")]
    n_det = sum(r.get("n_determined", 0) for r in ok)
    f1_det = [r for r in ok if r.get("f1_determined")]
    return {
        "n": len(group),
        "failed": len(group) - len(ok),
        "f1_abs_err_median": float(np.median(f1)) if f1.size else None,
        "f1_abs_err_max": float(np.max(f1)) if f1.size else None,
        "f1_within_0.5pct": float(np.mean(f1 < 0.005)) if f1.size else None,
        "f1_within_3pct": float(np.mean(f1 < 0.03)) if f1.size else None,
        "median_param_err": float(np.median(med)) if med.size else None,
        "param_within_1pct": float(np.mean(med < 0.01)) if med.size else None,
        "coverage_params": float(np.mean(cov)) if cov else None,
        "coverage_f1": float(np.mean(f1c)) if f1c else None,
        "far_misses": len(far),
        "far_misses_flagged": len(flagged_far),
        "fit_quality_flags": sum(1 for r in ok if r.get("fit_flag")),
        "determined": n_det,
        "coverage_determined": (sum(r.get("n_determined_covered", 0) for r in ok) / n_det) if n_det else None,
        "determined_far_misses": sum(r.get("n_determined_far", 0) for r in ok),
        "f1_determined": len(f1_det),
        "coverage_f1_determined": float(np.mean([r["f1_covered"] for r in f1_det])) if f1_det else None,
        "f1_determined_far_misses": sum(1 for r in f1_det if r.get("f1_far_miss")),
        "f1_std_log_median": float(np.median([r["f1_std_log"] for r in ok if "f1_std_log" in r]))
        if any("f1_std_log" in r for r in ok)
        else None,
        "identify_s_median": float(np.median([r["identify_s"] for r in group])) if group else None,
    }


def _bridges_of(rows: list[dict[str, Any]]) -> list[str]:
    """The bridges the rows hold, in the order of :data:`BRIDGES` then :data:`SUPPORT_BRIDGES`."""
    present = {r["bridge"] for r in rows}
    return [b for b in (*BRIDGES, *SUPPORT_BRIDGES) if b in present]


def summarize(rows: list[dict[str, Any]]) -> dict[str, Any]:
    """Statistics per set, per set x bridge and per set x vehicle, and overall."""
    out: dict[str, Any] = {"overall": _stats(rows)}
    for st in SETS:
        g = [r for r in rows if r["set"] == st]
        if not g:
            continue
        out[st] = _stats(g)
        for b in _bridges_of(rows):
            gb = [r for r in g if r["bridge"] == b]
            if gb:
                out[f"{st}/{b}"] = _stats(gb)
        for v in VEHICLES:
            gv = [r for r in g if r["vehicle"] == v]
            if gv:
                out[f"{st}/{v}"] = _stats(gv)
    return out


CALIBRATION_GROUPS = (
    ("exact", ("exact",)),
    ("noise", ("noise",)),
    ("field-like", ("gps", "all")),
    ("all four", SETS),
)
"""The set groups of :func:`calibration_table` (field-like: ``gps`` and ``all``)."""


def calibration_table(rows: list[dict[str, Any]]) -> str:
    """Per bridge and set group (:data:`CALIBRATION_GROUPS`): the median |f1 error|, the share
    of f1 intervals and of (parameter, session) pairs holding the truth, the determined
    quantities and the share covered, the determined f1 and the share covered, the determined
    quantities missed by more than two widths (Markdown; rows of any number of runs pooled)."""
    lines = [
        "| bridge | sets | sessions | median abs f1 err % | f1 covered % | pairs covered % "
        "| determined (covered %) | f1 determined (covered %) | misses > 2 widths |\n"
        "|---|---|---|---|---|---|---|---|---|\n"
    ]
    for name in _bridges_of(rows):
        for label, sets in CALIBRATION_GROUPS:
            st = _stats([r for r in rows if r["bridge"] == name and r["set"] in sets])
            if not st["n"]:
                continue
            failed = f" ({st['failed']} failed)" if st["failed"] else ""
            lines.append(
                f"| {name} | {label} | {st['n']}{failed} | {_pct(st['f1_abs_err_median'], 2)} "
                f"| {_pct(st['coverage_f1'], 0)} | {_pct(st['coverage_params'], 0)} "
                f"| {st['determined']} ({_pct(st['coverage_determined'], 1)}) "
                f"| {st['f1_determined']} ({_pct(st['coverage_f1_determined'], 0)}) "
                f"| {st['determined_far_misses']} |\n"
            )
    return "".join(lines)


def _pct(v, digits=1):
    return "–" if v is None else f"{100 * v:.{digits}f}"


def markdown(summary: dict[str, Any], rows: list[dict[str, Any]]) -> str:
    """The summary table (per set x bridge) and the per-session f1 errors."""
    head = (
        "| set | bridge | n | median abs f1 err % | max abs f1 err % | f1 within 0.5 % | f1 within 3 % "
        "| median param err % | param median within 1 % | coverage params % | coverage f1 % "
        "| misses > 2 widths (flagged) | median identify s |\n"
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|\n"
    )
    lines = [head]
    for set_ in SETS:
        for name in (*_bridges_of(rows), None):
            key = set_ if name is None else f"{set_}/{name}"
            if key not in summary:
                continue
            st = summary[key]
            failed = f" ({st['failed']} failed)" if st["failed"] else ""
            lines.append(
                f"| {set_} | {name or '**all**'} | {st['n']}{failed} "
                f"| {_pct(st['f1_abs_err_median'], 2)} | {_pct(st['f1_abs_err_max'], 1)} "
                f"| {_pct(st['f1_within_0.5pct'], 0)} % | {_pct(st['f1_within_3pct'], 0)} % "
                f"| {_pct(st['median_param_err'], 1)} | {_pct(st['param_within_1pct'], 0)} % "
                f"| {_pct(st['coverage_params'], 0)} | {_pct(st['coverage_f1'], 0)} "
                f"| {st['far_misses']} ({st['far_misses_flagged']}) "
                f"| {st['identify_s_median']:.1f} |\n"
            )
    a = summary["overall"]
    lines.append(
        f"\nAll {a['n']} sessions: median |f1 error| {_pct(a['f1_abs_err_median'], 2)} %, "
        f"coverage {_pct(a['coverage_params'], 0)} % of (parameter, session) pairs and "
        f"{_pct(a['coverage_f1'], 0)} % of the f1 intervals.\n"
    )
    lines.append(
        "\nWhat the data determined (`determined`: prior share <= 0.25), over the parameters and the "
        "derived quantities (f1, zeta1, cs/ku, mu/ku):\n\n"
        "| set | bridge | determined | covered % | misses > 2 widths | f1 determined | f1 covered % "
        "| f1 misses > 2 widths | median f1 log-sd % |\n|---|---|---|---|---|---|---|---|---|\n"
    )
    for set_ in SETS:
        for name in (*_bridges_of(rows), None):
            key = set_ if name is None else f"{set_}/{name}"
            if key not in summary:
                continue
            st = summary[key]
            lines.append(
                f"| {set_} | {name or '**all**'} | {st['determined']} "
                f"| {_pct(st['coverage_determined'], 0)} | {st['determined_far_misses']} "
                f"| {st['f1_determined']}/{st['n'] - st['failed']} "
                f"| {_pct(st['coverage_f1_determined'], 0)} | {st['f1_determined_far_misses']} "
                f"| {_pct(st['f1_std_log_median'], 1)} |\n"
            )
    lines.append(
        f"\nAll {a['n']} sessions: {a['determined']} determined quantities, "
        f"{_pct(a['coverage_determined'], 1)} % covered, {a['determined_far_misses']} missed by more than "
        f"two widths; f1 determined in {a['f1_determined']}, "
        f"covered {_pct(a['coverage_f1_determined'], 0)} %, "
        f"{a['f1_determined_far_misses']} missed by more than two widths.\n"
    )
    lines.append(
        "\n| session | f1 true Hz | f1 Hz | f1 err % | f1 prior share | median param err % | coverage % "
        "| fit_quality | s |\n"
    )
    lines.append("|---|---|---|---|---|---|---|---|---|\n")
    for r in rows:
        if "f1_err" not in r:
            lines.append(f"| {r['session']} | – | – | – | – | – | – | {r.get('error', '')} | – |\n")
            continue
        share = r.get("f1_prior_share")
        share_text = (
            "–" if share is None else f"{share:.2f}" + ("" if r.get("f1_determined") else " (not det.)")
        )
        lines.append(
            f"| {r['session']} | {r['f1_true']:.3f} | {r['f1']:.3f} | {100 * r['f1_err']:+.2f} "
            f"| {share_text} | {100 * r['median_param_err']:.1f} | {_pct(r.get('coverage'), 0)} "
            f"| {r.get('fit_quality', '–')} | {r['identify_s']:.1f} |\n"
        )
    return "".join(lines)
