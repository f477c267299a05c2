"""Orchestration shared by the CLI, ``vbisi demo`` and ``vbisi validate`` (an edge module).

Each workflow loads nothing by itself from the command line: it takes resolved configuration
objects, calls the numerical core and returns results; writers put them into files.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from vbisi.errors import InputError
from vbisi.io.config import RoadSpec, Scenario
from vbisi.io.files import write_csv, write_json
from vbisi.io.sidecars import read_run_sidecar, sidecar_lines, sidecar_noise
from vbisi.model.params import CHANNELS

if TYPE_CHECKING:
    from vbisi.model.simulation import SimulationResult

# The numerical modules (numba, SciPy) are imported inside the functions that use them, so
# that the command line reads and checks its inputs (and fails on bad ones) without them.

DOF_NAMES = ("z_s1", "z_s2", "z_u1", "z_u2")
ROAD_MARGIN = 1.0  # m of road generated beyond the axles' reach


def build_road(spec: RoadSpec, x_min: float, x_max: float):
    """The road profile of a scenario covering ``[x_min, x_max]`` (m)."""
    from vbisi.model import road as road_mod

    if spec.kind == "smooth":
        return road_mod.smooth_road(x_min - ROAD_MARGIN, x_max + ROAD_MARGIN)
    if spec.kind == "iso8608":
        rng = np.random.default_rng(spec.seed)
        return road_mod.iso8608_profile(
            spec.road_class, x_min - ROAD_MARGIN, x_max + ROAD_MARGIN, rng, **spec.options
        )
    from vbisi.io.profiles import read_profile_csv

    if not Path(spec.path).is_file():
        raise InputError("road file not found", source=str(spec.path), field="road.path")
    profile = read_profile_csv(spec.path)
    if profile.x_min > x_min + 1e-9 or profile.x_max < x_max - 1e-9:
        raise InputError(
            f"the road profile covers {profile.x_min:g}..{profile.x_max:g} m but the run needs "
            f"{x_min:g}..{x_max:g} m (both axles, from x_start - D to x_end + D)",
            source=str(spec.path),
            field="road.path",
        )
    return profile


@dataclass(frozen=True)
class Crossing:
    """A simulated crossing with its measured (noisy) accelerations.

    Attributes
    ----------
    scenario : Scenario
    result : SimulationResult
    acc : ndarray, shape (n_steps, 4)
        Measured accelerations (noise included), m/s^2.
    road : RoadProfile
    """

    scenario: Scenario
    result: SimulationResult
    acc: np.ndarray
    road: Any

    def columns(self) -> dict[str, np.ndarray]:
        """The run.csv columns (docs/interface.md)."""
        res = self.result
        cols: dict[str, np.ndarray] = {"t": res.t, "x1": res.x_axles[:, 0], "x2": res.x_axles[:, 1]}
        cols.update({name: self.acc[:, i] for i, name in enumerate(CHANNELS)})
        cols.update({name: res.z[:, i] for i, name in enumerate(DOF_NAMES)})
        cols.update({"u1": res.u[:, 0], "u2": res.u[:, 1], "r1": res.r[:, 0], "r2": res.r[:, 1]})
        cols.update({"V1": res.V[:, 0], "V2": res.V[:, 1], "y_mid": res.y_mid})
        return cols

    def measurement(self):
        """What :func:`vbisi.identify` takes: time, axle positions and measured accelerations."""
        from vbisi.inverse.objective import Measurement

        res = self.result
        return Measurement(res.t, res.x_axles, self.acc, source="<simulated crossing>")

    def truth(self) -> dict[str, Any]:
        """The truth.json document."""
        from vbisi.model.bridge import natural_frequencies
        from vbisi.model.vehicle import half_car

        res = self.result
        return {
            "scenario": self.scenario.to_dict(),
            "known": {
                "M": self.scenario.vehicle.total_mass,
                "D": self.scenario.vehicle.wheelbase,
                "length": self.scenario.beam.length,
                "elements": self.scenario.beam.n_elements,
            },
            "bridge_frequencies_hz": natural_frequencies(self.scenario.beam, 5).tolist(),
            "vehicle_frequencies_hz": half_car(self.scenario.vehicle).natural_frequencies().tolist(),
            "coupling_iterations": res.iterations,
            "coupling_residuals": list(res.residuals),
            "n_steps": int(res.t.size),
            "wall_s": res.wall_s,
        }


def simulate_scenario(scenario: Scenario, callback=None) -> Crossing:
    """Simulate a scenario file's crossing and add its measurement noise."""
    from vbisi.io.config import check_scenario_values
    from vbisi.io.files import ACC_LIMIT, ACC_LIMIT_G
    from vbisi.model.simulation import add_noise, simulate
    from vbisi.model.vehicle import half_car

    check_scenario_values(scenario)  # a Scenario built in Python skips parse_scenario
    run, vehicle = scenario.run, scenario.vehicle
    D = vehicle.wheelbase
    path = run.path(D)
    road = build_road(scenario.road, run.x_start - D, float(path.x[-1]))
    matrices = half_car(vehicle, run.gravity)
    result = simulate(
        matrices,
        scenario.beam,
        road,
        path,
        tol=run.coupling_tol,
        max_iter=run.max_iterations,
        callback=callback,
    )
    rng = np.random.default_rng(run.noise_seed)
    acc = add_noise(result.zdd, np.asarray(run.noise_rms), rng)
    peak = float(np.max(np.abs(acc))) if acc.size else 0.0
    if not peak <= ACC_LIMIT:  # a run identify would refuse: say so before writing it
        raise InputError(
            f"the simulated accelerations reach {peak:.4g} m/s^2, beyond the {ACC_LIMIT_G:g} g run limit "
            "that identify refuses (lower run.noise_rms or run.speed, or check the units)",
            source=scenario.source or None,
            field="run.noise_rms" if np.any(np.asarray(run.noise_rms) > 0) else "run.speed",
        )
    return Crossing(scenario, result, acc, road)


def write_crossing(out: Path, crossing: Crossing) -> list[Path]:
    """Write ``run.csv`` and ``truth.json`` into ``out`` (atomically, each whole or absent)."""
    run_csv, truth_json = out / "run.csv", out / "truth.json"
    write_csv(run_csv, crossing.columns())
    write_json(truth_json, crossing.truth())
    return [run_csv, truth_json]


# ---------------------------------------------------------------------------------------------
# Identification
# ---------------------------------------------------------------------------------------------


def read_measurement(path: str | Path):
    """A run CSV (docs/interface.md: ``t, x1, x2, acc_s1..acc_u2``; other columns ignored)."""
    from vbisi.io.files import RUN_BOUNDS, RUN_REQUIRED, read_csv_columns

    cols = read_csv_columns(path, RUN_REQUIRED, RUN_BOUNDS)
    from vbisi.inverse.objective import Measurement  # after the read: a bad file fails fast

    acc = np.column_stack([cols[c] for c in CHANNELS])
    x = np.column_stack([cols["x1"], cols["x2"]])
    return Measurement(cols["t"], x, acc, source=str(path))


def crossing_gaps(x1: tuple[float, float], x2: tuple[float, float], length: float) -> list[str]:
    """What a run misses of a whole crossing: both axles must cover ``[0, length]``.

    Parameters
    ----------
    x1, x2 : tuple of float
        First and last position of the front (``x1``) and rear (``x2``) axle, m.
    length : float
        Bridge span, m (entrance at 0).

    Returns
    -------
    list of str
        One phrase per gap, e.g. ``"x2 starts at 3.2 m, after the bridge entrance (0 m)"``;
        empty for a whole crossing.
    """
    gaps = []
    for name, (first, last) in (("x1", x1), ("x2", x2)):
        if first > 0.0:
            gaps.append(f"{name} starts at {first:.6g} m, after the bridge entrance (0 m)")
        if last < length:
            gaps.append(f"{name} ends at {last:.6g} m, before the bridge exit ({length:g} m)")
    return gaps


def scenario_gaps(scenario: Scenario) -> list[str]:
    """:func:`crossing_gaps` of the run a scenario would simulate (before simulating it)."""
    run, D = scenario.run, scenario.vehicle.wheelbase
    return crossing_gaps((run.x_start, run.x_end + D), (run.x_start - D, run.x_end), scenario.beam.length)


def check_crossing(measurement, length: float) -> None:
    """Raise an :class:`InputError` unless both axles of a run cross the whole span.

    A run that never reaches the bridge, or is cut while an axle is on it, carries too
    little of the bridge's response to identify it: the message says exactly what is missing.
    """
    x = np.asarray(measurement.x, dtype=float)
    gaps = crossing_gaps((x[0, 0], x[-1, 0]), (x[0, 1], x[-1, 1]), length)
    if gaps:
        field = gaps[0].split(" ", 1)[0]
        raise InputError(
            f"both axles must cross the whole span (x1 and x2 both cover 0..{length:g} m): {'; '.join(gaps)}",
            source=getattr(measurement, "source", "") or None,
            field=field,
        )


def make_objective(measurement, config):
    """The :class:`~vbisi.inverse.objective.Objective` an identification file asks for.

    Raises
    ------
    InputError
        The run does not fit the identification file, e.g. it is not a whole crossing of
        the span of ``[known]`` (:func:`check_crossing`), its content cannot be a crossing
        (a dead, saturated or non-finite channel, accelerations in g:
        :func:`vbisi.model.plausibility.check_run_content`) or its sampling is too slow for
        the ``[method]`` band (:func:`vbisi.model.plausibility.check_filter_band`).

    Notes
    -----
    ``[method] engine_lines = "auto"`` (default) takes the engine lines that ``vbisi preprocess``
    subtracted from the crossing (its ``run.json``'s ``engine_lines_hz``; none without one) and
    fits what is left of them out of the residual after its band-pass
    (:attr:`vbisi.inverse.objective.Objective.lines_hz`); a list of Hz names them; false: none.
    """
    from vbisi.inverse.objective import Objective
    from vbisi.model.plausibility import check_filter_band, check_run_content

    source = getattr(measurement, "source", "") or None
    check_run_content(measurement.t, measurement.x, measurement.acc, source=source)
    check_crossing(measurement, config.known.length)
    m = config.method
    x1 = np.asarray(measurement.x, dtype=float)[:, 0]
    speed = float((x1[-1] - x1[0]) / (measurement.t[-1] - measurement.t[0]))
    check_filter_band(measurement.dt, speed, m["highpass_hz"], m["lowpass_per_m"], source=source)
    return Objective(
        measurement,
        config.known,
        input=m["input"],
        kalman=config.kalman,
        highpass_hz=m["highpass_hz"],
        lowpass_per_m=m["lowpass_per_m"],
        detrend_degree=m["detrend_degree"],
        gravity=config.gravity,
        lines_hz=engine_lines(measurement, config),
    )


def engine_lines(measurement, config) -> tuple[float, ...]:
    """The line frequencies (Hz) whose residue an identification file's ``[method] engine_lines``
    removes from a crossing (:func:`make_objective`)."""
    value = config.method.get("engine_lines", "auto")
    if value == "auto":
        return sidecar_lines(read_sidecar(measurement))
    return tuple(float(f) for f in value) if value else ()


# The run.json reader lives in vbisi.io.sidecars; these names stay for make_objective's
# neighbours (crossing_settings, resolve_nuisance) and the benchmarks.
read_sidecar = read_run_sidecar


def _positive(doc: dict | None, key: str) -> float | None:
    v = None if doc is None else doc.get(key)
    ok = isinstance(v, (int, float)) and not isinstance(v, bool) and np.isfinite(v) and v > 0
    return float(v) if ok else None


def resolve_nuisance(nu: dict[str, Any], side: dict | None) -> dict[str, Any]:
    """``[nuisance]`` settings with "auto" and the unset prior widths resolved against a crossing's
    ``run.json`` sidecar (None: none), as :class:`vbisi.inverse.identify.Nuisance` keywords.

    ``offset = "auto"``: free when the sidecar states ``position_sigma_m`` (GPS positions), else
    0. ``latency = "auto"``: free when it states ``latency_sigma_s`` (preprocessing measured the
    receiver latency), else 0. Unset widths: ``position_sigma_m`` (else 0.5 m),
    ``latency_sigma_s`` (else 0.2 s), ``speed_scale_sigma`` (else 0.02). Per crossing: a joint
    fit calls it with each crossing's sidecar. An empty ``nu`` stays empty (no nuisances).
    """
    nu = dict(nu)
    if not nu:
        return nu
    ps, ls, ss = (
        _positive(side, "position_sigma_m"),
        _positive(side, "latency_sigma_s"),
        _positive(side, "speed_scale_sigma"),
    )
    if nu.get("offset") == "auto":
        # GPS positions carry a bias the estimator must absorb; simulated positions are exact.
        nu["offset"] = "free" if ps is not None else 0.0
    if nu.get("latency") == "auto":
        nu["latency"] = "free" if ls is not None else 0.0
    defaults = {"offset_sigma": (ps, 0.5), "latency_sigma": (ls, 0.2), "speed_scale_sigma": (ss, 0.02)}
    for key, (from_side, fallback) in defaults.items():
        if nu.get(key) is None:
            nu[key] = from_side if from_side is not None else fallback
    return nu


def crossing_settings(measurement, config):
    """A crossing's noise levels and nuisances under an identification file's settings.

    ``noise_rms = "auto"`` takes the noise levels of the crossing's ``run.json`` sidecar when
    ``vbisi preprocess`` wrote one (measured at each sensor's own rate in the stationary
    segment), else stays "auto" (estimated from the record); ``[nuisance]`` is resolved against
    the sidecar by :func:`resolve_nuisance`.

    Returns
    -------
    (noise_rms, nuisance)
        What :func:`vbisi.inverse.identify.identify` takes: "auto", four levels or None; a
        :class:`~vbisi.inverse.identify.Nuisance` or None.
    """
    from vbisi.inverse.nuisance import Nuisance

    m = config.method
    nu = dict(getattr(config, "nuisance", None) or {})
    wants = any(nu.get(k) in ("free", "auto") for k in ("offset", "latency", "speed_scale"))
    side = read_sidecar(measurement) if (m["noise_rms"] == "auto" or wants) else None
    noise_auto = "auto"
    if side is not None and m["noise_rms"] == "auto":
        lv = sidecar_noise(side)
        noise_auto = "auto" if lv is None else lv
    nu = resolve_nuisance(nu, side)
    if m["noise_rms"] is None:
        noise = None
    else:
        noise = noise_auto if m["noise_rms"] == "auto" else np.asarray(m["noise_rms"], dtype=float)
    return noise, (Nuisance(**nu) if nu else None)


def identify_runs(
    runs,
    config,
    callback=None,
    *,
    start=None,
    optimizer=None,
    share_vehicle=True,
    directions=None,
    executor=None,
):
    """Identify one run, or several runs of one bridge together, with an identification file's settings.

    Parameters
    ----------
    runs : Measurement or sequence of Measurement
        One run (its vehicle, bridge and road), or a campaign's runs: a sequence is identified
        jointly (:class:`vbisi.inverse.joint.JointObjective`), even a sequence of one.
    config : IdentificationConfig
        ``[known]``, ``[prior]``, ``[method]``, ``[nuisance]``, ``[bridge_measurement]``.
    callback : callable(evaluations, best_J), optional
        Progress.
    start : ndarray, optional
        One run only: the first start of the optimizer (default drawn from ``[method]``).
    optimizer : str, optional
        Several runs only: overrides ``[method] optimizer``.
    share_vehicle : bool
        Several runs only: one vehicle for all runs (else one per run; the bridge is shared).
    directions : sequence of int, optional
        Several runs only: each run's direction (``crossing.json``'s ``direction``, 1 or -1;
        default all 1). Runs driven the other way than the first are fitted in the first's frame
        of the bridge (their ``EI_j`` and road mirrored: ``JointObjective`` ``reverse``).
    executor : optional
        Several runs only: where the per-crossing Jacobian work runs
        (:class:`vbisi.app.cluster.RunMap` of a Dask client; default here).

    Returns
    -------
    IdentificationResult or JointResult

    Notes
    -----
    ``noise_rms = "auto"`` takes each run's noise levels from its ``run.json`` sidecar when
    ``vbisi preprocess`` wrote one (measured at each sensor's own rate in the stationary
    segment), else estimates them from the record; ``[nuisance]`` is resolved against the
    sidecar by :func:`resolve_nuisance` (a free position offset without ``offset_sigma`` takes
    its ``position_sigma_m``, a latency ``"auto"`` is free when it states ``latency_sigma_s``).
    In a joint fit each run keeps what it would be given alone (its own noise levels and its
    own free along-track offset); the bridge, and with ``share_vehicle`` the vehicle, are shared.
    """
    if isinstance(runs, list | tuple):
        return _identify_campaign(
            runs,
            config,
            callback,
            optimizer=optimizer,
            share_vehicle=share_vehicle,
            directions=directions,
            executor=executor,
        )
    return _identify_one(runs, config, callback, start=start)


def _identify_campaign(
    measurements, config, callback, *, optimizer, share_vehicle, directions=None, executor=None
):
    from vbisi.inverse.identify import identify
    from vbisi.inverse.joint import JointObjective
    from vbisi.inverse.nuisance import Nuisance

    m = config.method
    dirs = _directions(directions, len(measurements))
    joint = JointObjective(
        [make_objective(x, config) for x in measurements],
        share_vehicle=share_vehicle,
        road=config.joint["road"],
        reverse=[d != dirs[0] for d in dirs] if len(set(dirs)) > 1 else None,
    )
    joint.executor = executor
    settings = [crossing_settings(x, config) for x in measurements]
    noise = None if m["noise_rms"] is None else [s[0] for s in settings]
    nuisance = [Nuisance() if s[1] is None else s[1] for s in settings]
    if config.joint["road"] == "shared" and config.joint.get("speed_scale", "auto") == "auto":
        nuisance = [drift_nuisance(n, read_sidecar(x)) for n, x in zip(nuisance, measurements, strict=True)]
    kw = _method_keywords(m, **({"optimizer": optimizer} if optimizer else {}))
    # (a joint fit refuses weighting = "prewhiten" or "residual": bad input; "multistart" and
    # "differential-evolution" run as "least-squares", IdentifyOptions.for_joint)
    result = identify(
        joint,
        config.prior,
        noise_rms=noise,
        callback=callback,
        nuisance=nuisance,
        frequency_measurement=_frequency_measurement(config),  # on the shared bridge
        **kw,
    )
    if directions is not None:  # result.json's joint.runs[i].direction: the frame is run 0's
        result.extra["directions"] = list(dirs)
    return result


def drift_nuisance(nuisance, side: dict | None):
    """A crossing's :class:`~vbisi.inverse.nuisance.Nuisance` with its speed scale freed where its
    positions can drift within the run (:func:`vbisi.field.track.drift_scale_sigma` of its
    ``run.json``, ``side``), for a shared-road joint fit (``[joint] speed_scale = "auto"``);
    unchanged where they cannot, or where ``[nuisance]`` frees or moves the speed scale or the
    latency."""
    import dataclasses

    from vbisi.field.track import drift_scale_sigma

    sigma = drift_scale_sigma(side)
    if sigma is None or isinstance(nuisance.speed_scale, str) or isinstance(nuisance.latency, str):
        return nuisance
    if nuisance.speed_scale != 1.0 or nuisance.latency != 0.0:
        return nuisance
    return dataclasses.replace(nuisance, speed_scale="free", speed_scale_sigma=sigma)


def _directions(directions, n: int) -> list[int]:
    """Each run's direction (1 or -1), checked; all 1 when not given."""
    if directions is None:
        return [1] * n
    dirs = list(directions)
    if len(dirs) != n or any(d not in (1, -1) or isinstance(d, bool) for d in dirs):
        raise InputError(f"needs {n} directions, each 1 or -1 (got {dirs!r})", field="direction")
    return [int(d) for d in dirs]


def _frequency_measurement(config) -> tuple[float, float] | None:
    """``[bridge_measurement]`` as identify()'s ``frequency_measurement`` (None: none)."""
    bm = getattr(config, "bridge_measurement", None)
    return None if bm is None else (bm["f1_hz"], bm["std_hz"])


def _identify_one(measurement, config, callback, *, start):
    import time

    from vbisi.inverse.identify import identify

    objective = make_objective(measurement, config)
    m = config.method
    noise, nuisance = crossing_settings(measurement, config)
    # One evaluation at the prior first: it compiles (first run) or loads the numba kernels,
    # so that the result's wall_s is the identification's own time; warmup_s is kept apart.
    t0 = time.perf_counter()
    try:
        objective.residual(config.prior)
        if hasattr(objective, "residuals"):
            objective.residuals(np.asarray(config.prior)[None, :])
    except InputError:
        pass  # an infeasible prior: identify() says so
    objective.nfev = 0
    warmup_s = time.perf_counter() - t0
    result = identify(
        objective,
        config.prior,
        start=start,
        noise_rms=noise,
        callback=callback,
        nuisance=nuisance,  # (InputError on a bad value)
        frequency_measurement=_frequency_measurement(config),
        **_method_keywords(m),
    )
    result.extra["warmup_s"] = warmup_s
    return result


def _method_keywords(m, **overrides) -> dict:
    """identify()'s ``options`` (:class:`vbisi.inverse.options.IdentifyOptions`, checked once)
    and ``rng`` from the ``[method]`` table (noise, nuisances and start aside); ``overrides``
    replace options (e.g. ``optimizer``)."""
    from vbisi.inverse.options import IdentifyOptions

    return {"options": IdentifyOptions.from_method(m, **overrides), "rng": np.random.default_rng(m["seed"])}


def result_document(
    result, config=None, source: str | list[str] | None = None, hashes: dict[str, Any] | None = None
) -> dict[str, Any]:
    """The result.json document (docs/interface.md), with vbisi's extra keys.

    ``source`` is the run identified, or the list of runs of a joint estimate (then ``run`` is
    that list and ``joint`` says how many). ``hashes`` (content hashes of the inputs,
    :mod:`vbisi.app.batch`) is recorded as it is.
    """
    from vbisi.inverse.messages import in_words
    from vbisi.model.vehicle import half_car

    vm = half_car(result.vehicle)
    doc: dict[str, Any] = {
        "parameters": result.params,
        "objective": result.fun,
        "evaluations": result.nfev,
        "wall_s": result.wall_s,
        "bridge_frequencies_hz": np.asarray(result.frequencies_hz).tolist(),
        "converged": bool(result.success),
        "message": in_words(result.message),  # SciPy's reason in words (vbisi.inverse.messages)
        "message_raw": result.message,  # the optimizer's own message
        "iterations": result.nit,
        "optimizer": result.optimizer,
        "input": result.input,
        "start": dict(zip(result.names, np.asarray(result.start).tolist(), strict=True)),
        "vehicle_frequencies_hz": vm.natural_frequencies().tolist(),
    }
    extra = getattr(result, "extra", None) or {}
    doc["noise_model"] = extra.get("noise")  # the noise level used ("auto": the one found)
    doc["warmup_s"] = extra.get("warmup_s")  # compilation / cache loading before wall_s
    if getattr(result, "uncertainty", None) is not None:
        doc["uncertainty"] = result.uncertainty
    doc["fit_quality"] = result.extra.get("fit_quality") if hasattr(result, "extra") else None
    if hasattr(result, "extra") and result.extra.get("nuisance") is not None:
        doc["nuisance"] = result.extra["nuisance"]
    bm = (getattr(result, "extra", None) or {}).get("bridge_measurement")
    if bm is not None:  # measured and identified f1 side by side
        ident = (doc.get("uncertainty") or {}).get("f1_hz") or {}
        doc["bridge_measurement"] = {
            **bm,
            "identified_ci95_hz": ident.get("ci95"),
            "difference_sigma": (bm["identified_f1_hz"] - bm["measured_f1_hz"]) / bm["measured_std_hz"],
        }
    if source is not None:
        doc["run"] = source if isinstance(source, str) else [str(s) for s in source]
        if not isinstance(source, str):
            doc["joint"] = {"n_runs": len(source), **_joint_entries(result, source)}
    if config is not None:
        doc["config"] = config.to_dict()
    if hashes is not None:
        doc["hashes"] = dict(hashes)
    return doc


def _joint_entries(result, source) -> dict[str, Any]:
    """result.json's ``joint`` entries: each run's ``nuisance`` (``offset_m``: value, std, ci95) and,
    with a shared road, the registration and the road (``road``, docs/interface.md)."""
    extra = getattr(result, "extra", None) or {}
    doc = extra.get("nuisance") or {}
    runs = []
    directions = extra.get("directions")
    for i, src in enumerate(source):
        nu = {name[: -len(f"[{i}]")]: v for name, v in doc.items() if name.endswith(f"[{i}]")}
        entry = {"run": str(src), "nuisance": nu or None}
        if directions is not None:
            entry["direction"] = int(directions[i])
        runs.append(entry)
    out: dict[str, Any] = {"runs": runs, "road": "shared" if getattr(result, "share_road", False) else "own"}
    if extra.get("registration") is not None:
        out["registration"] = extra["registration"]
    return out


def write_identification(
    out: Path,
    result,
    config=None,
    source: str | list[str] | None = None,
    hashes: dict[str, Any] | None = None,
) -> list[Path]:
    """Write result.json, road.csv and bridge.csv into ``out`` (each atomically, result.json last)."""
    files = [out / "road.csv", out / "bridge.csv", out / "result.json"]
    write_csv(files[0], {"x": result.road.x, "R1": result.road.R1, "R2": result.road.R2})
    shared = (getattr(result, "extra", None) or {}).get("shared_road")
    if shared is not None:  # the road under every crossing of a joint fit ([joint] road = "shared")
        files.insert(2, out / "shared_road.csv")
        write_csv(files[2], {"x": shared.x, "r": shared.r, "std": shared.std})
    b = result.bridge
    write_csv(
        files[1],
        {
            "t": b.t,
            "y_mid": b.y_mid,
            "y1": b.profile[:, 0],
            "y2": b.profile[:, 1],
            "acc_mid": b.acc_mid,
        },
    )
    # result.json last: its presence marks a finished identification (used by batches to resume).
    write_json(files[-1], result_document(result, config, source, hashes))
    return files
