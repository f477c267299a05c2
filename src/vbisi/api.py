"""The Python API with the ``vbisi`` command's defaults: simulate, identify, report.

Each function does what the command of the same name does, with the same defaults (they share
:mod:`vbisi.app.workflows` and :data:`vbisi.io.config.METHOD_DEFAULTS`), and writes files only when
asked (``out=``)::

    import vbisi

    crossing = vbisi.simulate("scenario.toml", out="run1")   # run.csv, truth.json,
                                                             # identification.toml
    result = vbisi.identify("run1/run.csv", "run1/identification.toml", out="run1/id")
    vbisi.write_report("run1/id")

The walk-through is docs/python-api.md; the files are described in docs/interface.md.
"""

from __future__ import annotations

import json
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

from vbisi.errors import InputError

__all__ = [
    "PRIOR_SPREAD",
    "check_run_fits_known",
    "draw_prior",
    "identification_text",
    "identify",
    "load_identification",
    "load_scenario",
    "read_measurement",
    "simulate",
    "write_report",
]

#: Half-width of the prior drawn around the truth for simulated runs (uniform, relative).
PRIOR_SPREAD = 0.2

#: Tolerances of :func:`check_run_fits_known`: wheelbase in m and relative, span relative.
WHEELBASE_TOL_M = 0.01
WHEELBASE_TOL_REL = 0.005
SPAN_TOL_REL = 0.005


# ---------------------------------------------------------------------------------------------
# loading
# ---------------------------------------------------------------------------------------------


def load_scenario(scenario: Any, *, preset: str | None = None):
    """A :class:`vbisi.io.config.Scenario` from a Scenario, a dict (a parsed TOML) or a TOML path.

    Parameters
    ----------
    scenario : Scenario, dict, str or Path, or None
        The scenario; None with ``preset``.
    preset : {"paper", "truck"}, optional
        A built-in scenario instead (``vbisi scenario --preset NAME``).

    Raises
    ------
    InputError
        A missing or malformed file or table, naming the file and the field.
    """
    from vbisi.io.config import Scenario, parse_scenario
    from vbisi.io.config import load_scenario as _load

    if preset is not None:
        if scenario is not None:
            raise InputError("give a scenario or a preset, not both", field="preset")
        import tomllib

        from vbisi.cli.commands import PRESETS, _preset_text

        if preset not in PRESETS:
            raise InputError(f"unknown preset {preset!r} (presets: {', '.join(PRESETS)})", field="preset")
        return parse_scenario(tomllib.loads(_preset_text(preset)), f"preset:{preset}")
    if isinstance(scenario, Scenario):
        return scenario
    if isinstance(scenario, Mapping):
        return parse_scenario(_plain(scenario), "<scenario dict>")
    if isinstance(scenario, str | Path):
        return _load(scenario)
    raise InputError(
        f"expected a Scenario, a dict or a TOML path, got {type(scenario).__name__}", field="scenario"
    )


def load_identification(config: Any):
    """A :class:`vbisi.io.config.IdentificationConfig` from a config, a dict or a TOML path."""
    from vbisi.io.config import IdentificationConfig, parse_identification
    from vbisi.io.config import load_identification as _load

    if isinstance(config, IdentificationConfig):
        return config
    if isinstance(config, Mapping):
        return parse_identification(_plain(config), "<identification dict>")
    if isinstance(config, str | Path):
        return _load(config)
    raise InputError(
        f"expected an IdentificationConfig, a dict or a TOML path, got {type(config).__name__}",
        field="config",
    )


def read_measurement(run: Any):
    """A :class:`vbisi.inverse.objective.Measurement` from a Measurement, a Crossing or a run.csv path."""
    from vbisi.app.workflows import Crossing
    from vbisi.app.workflows import read_measurement as _read
    from vbisi.inverse.objective import Measurement

    if isinstance(run, Measurement):
        return run
    if isinstance(run, Crossing):
        return run.measurement()
    if isinstance(run, str | Path):
        return _read(run)
    raise InputError(
        f"expected a Measurement, a Crossing or a run.csv path, got {type(run).__name__}", field="run"
    )


def _plain(mapping: Mapping) -> dict:
    return {k: _plain(v) if isinstance(v, Mapping) else v for k, v in mapping.items()}


# ---------------------------------------------------------------------------------------------
# the prior of a simulated run
# ---------------------------------------------------------------------------------------------


def draw_prior(truth, seed: int = 0, spread: float = PRIOR_SPREAD):
    """A prior drawn uniformly in ``truth * (1 +- spread)`` (seeded).

    Parameters
    ----------
    truth : ndarray, shape (12 + Ne,)
        The true theta (:func:`vbisi.model.params.pack`).
    seed : int
        Seed of the draw.
    spread : float
        Relative half-width, in [0, 1).

    Returns
    -------
    ndarray, shape (12 + Ne,)
    """
    import numpy as np

    truth = np.asarray(truth, dtype=float)
    rng = np.random.default_rng(seed)
    return truth * rng.uniform(1.0 - spread, 1.0 + spread, truth.size)


def identification_text(scenario, *, prior_seed: int = 0, prior_at_truth: bool = False) -> str:
    """The identification TOML for a scenario: ``[known]`` exact, the prior drawn ±20 %.

    Parameters
    ----------
    scenario : Scenario
    prior_seed : int
        Seed of the prior draw (:func:`draw_prior`).
    prior_at_truth : bool
        The prior at the truth instead (the paper's Table 4 setting; optimistic).
    """
    from vbisi.io.config import identification_template
    from vbisi.model.params import pack

    truth = pack(scenario.vehicle, scenario.beam)
    if prior_at_truth:
        note = (
            "# The prior is the TRUTH (the paper's Table 4 setting): ratios near 1 overstate what\n"
            "# a real prior (a blueprint, an inspection certificate) gives.\n"
        )
        return note + identification_template(scenario.vehicle, scenario.beam)
    prior = draw_prior(truth, prior_seed)
    note = (
        f"# The prior is drawn uniformly within +-{100 * PRIOR_SPREAD:.0f} % of the scenario's true values\n"
        f"# (seed {prior_seed}; --prior-at-truth for the paper's Table 4 setting); [known] is exact.\n"
    )
    return note + identification_template(scenario.vehicle, scenario.beam, prior=prior)


# ---------------------------------------------------------------------------------------------
# checks
# ---------------------------------------------------------------------------------------------


def _sidecar_span(run_path: Path) -> tuple[float, Path] | None:
    """The span a sidecar beside the run states: truth.json, or a preprocess summary.json."""
    for path in (run_path.parent / "truth.json", run_path.parent.parent / "summary.json"):
        if not path.is_file():
            continue
        try:
            doc = json.loads(path.read_text("utf-8"))
        except (OSError, ValueError):
            continue
        if not isinstance(doc, dict):
            continue
        for keys in (("known", "length"), ("bridge", "length")):
            value = doc.get(keys[0])
            if isinstance(value, dict) and isinstance(value.get(keys[1]), int | float):
                return float(value[keys[1]]), path
    return None


def check_run_fits_known(measurement, config, run_path: str | Path | None = None) -> None:
    """Stop (InputError) when a run does not fit the identification's ``[known]`` table.

    Checks the wheelbase (the median of ``x1 - x2`` against ``known.D``, within
    ``max(1 cm, 0.5 %)``) and, when a sidecar beside the run states it (``truth.json``'s
    ``known.length``, or a ``summary.json`` one folder up with ``bridge.length``), the span
    (within 0.5 %).

    Raises
    ------
    InputError
        Naming the identification file and the key (``known.D``, ``known.length``).
    """
    import numpy as np

    known = config.known
    source = getattr(config, "source", None) or None
    gap = float(np.median(measurement.x[:, 0] - measurement.x[:, 1]))
    if abs(gap - known.D) > max(WHEELBASE_TOL_M, WHEELBASE_TOL_REL * known.D):
        for factor, unit in ((1000.0, "mm"), (100.0, "cm")):
            if abs(gap / factor - known.D) <= max(WHEELBASE_TOL_M, WHEELBASE_TOL_REL * known.D):
                raise InputError(
                    f"the run's positions look like {unit}: its axles are {gap:.4g} apart (x1 - x2), "
                    f"{factor:g} times the wheelbase D = {known.D:.4g} m of {source or '[known]'} "
                    "(x1 and x2 must be in m)",
                    source=str(run_path) if run_path is not None else measurement.source or None,
                    field="x1",
                )
        raise InputError(
            f"the run's axles are {gap:.4g} m apart (x1 - x2) but the wheelbase D is {known.D:.4g} m",
            source=source,
            field="known.D",
        )
    if run_path is not None:
        stated = _sidecar_span(Path(run_path))
        if stated is not None and abs(stated[0] - known.length) > SPAN_TOL_REL * stated[0]:
            raise InputError(
                f"the bridge span is {known.length:g} m but {stated[1]} says {stated[0]:g} m",
                source=source,
                field="known.length",
            )


# ---------------------------------------------------------------------------------------------
# workflows
# ---------------------------------------------------------------------------------------------


def simulate(
    scenario: Any = None,
    *,
    preset: str | None = None,
    out: str | Path | None = None,
    prior_seed: int = 0,
    prior_at_truth: bool = False,
    callback: Callable[[int, float], None] | None = None,
):
    """Simulate a scenario's crossing (``vbisi simulate``).

    Parameters
    ----------
    scenario : Scenario, dict or TOML path
        The scenario (docs/interface.md, "Scenario file"); or None with ``preset``.
    preset : {"paper", "truck"}, optional
        A built-in scenario.
    out : str or Path, optional
        A folder to write ``run.csv``, ``truth.json`` and ``identification.toml`` into (created
        if needed), as ``vbisi simulate --out`` does.
    prior_seed, prior_at_truth
        The prior of the written ``identification.toml`` (:func:`identification_text`).
    callback : callable(iteration, change), optional
        Called after each coupling iteration.

    Returns
    -------
    vbisi.app.workflows.Crossing
        ``scenario``, ``result`` (:class:`vbisi.model.simulation.SimulationResult`), ``acc`` (the
        measured accelerations, shape (n_steps, 4), m/s^2, noise included), ``road``;
        ``measurement()`` gives what :func:`identify` takes, ``columns()`` the run.csv columns.
    """
    from vbisi.app.workflows import simulate_scenario

    sc = load_scenario(scenario, preset=preset)
    crossing = simulate_scenario(sc, callback=callback)
    if out is not None:
        write_simulation(Path(out), crossing, prior_seed=prior_seed, prior_at_truth=prior_at_truth)
    return crossing


def write_simulation(out: Path, crossing, *, prior_seed: int = 0, prior_at_truth: bool = False) -> list[Path]:
    """Write run.csv, truth.json and identification.toml into ``out`` (created if needed)."""
    from vbisi.app.workflows import write_crossing
    from vbisi.io.files import atomic_write_text, prepare_out_dir

    out = prepare_out_dir(out)
    files = write_crossing(out, crossing)
    id_path = out / "identification.toml"
    text = identification_text(crossing.scenario, prior_seed=prior_seed, prior_at_truth=prior_at_truth)
    atomic_write_text(id_path, text)
    return [*files, id_path]


def identify(
    run: Any,
    config: Any,
    *,
    out: str | Path | None = None,
    callback: Callable[[int, float], None] | None = None,
    check_known: bool = True,
):
    """Identify vehicle, bridge and road from one crossing (``vbisi identify``).

    Parameters
    ----------
    run : Measurement, Crossing, or str or Path of a run.csv
        The crossing (docs/interface.md, "run.csv").
    config : IdentificationConfig, dict or TOML path
        The identification file (``[known]``, ``[prior]``, optional ``[method]``, ``[kalman]``);
        every ``[method]`` key left out takes the command line's default
        (:data:`vbisi.io.config.METHOD_DEFAULTS`).
    out : str or Path, optional
        A folder to write ``result.json``, ``road.csv`` and ``bridge.csv`` into.
    callback : callable(evaluations, best_J), optional
        Progress.
    check_known : bool
        Stop when the run does not fit ``[known]`` (:func:`check_run_fits_known`), as the
        command does.

    Returns
    -------
    scipy.optimize.OptimizeResult
        ``x`` (theta, order of ``names``), ``fun``, ``nfev``, ``nit``, ``success``,
        ``message``, and vbisi's ``names``, ``params`` (name -> value, plus ``ms`` and
        ``d2``), ``vehicle``, ``beam``, ``road``, ``bridge``, ``frequencies_hz``,
        ``uncertainty`` (intervals, or None), ``wall_s``, ``optimizer``, ``input``, ``start``,
        ``extra``, and ``identification`` (the :class:`vbisi.inverse.identify.IdentificationResult`).
    """
    from vbisi.app.workflows import make_objective, run_identification, write_identification

    cfg = load_identification(config)
    measurement = read_measurement(run)
    run_path = Path(run) if isinstance(run, str | Path) else None
    if check_known:
        check_run_fits_known(measurement, cfg, run_path)
    make_objective(measurement, cfg)  # validates the run against the knowns before any work
    result = run_identification(measurement, cfg, callback=callback)
    if out is not None:
        from vbisi.io.files import prepare_out_dir

        write_identification(prepare_out_dir(Path(out)), result, cfg, None if run_path is None else str(run))
    return as_optimize_result(result)


def as_optimize_result(result):
    """An :class:`vbisi.inverse.identify.IdentificationResult` as a ``scipy.optimize.OptimizeResult``."""
    from dataclasses import fields

    from scipy.optimize import OptimizeResult

    doc = {f.name: getattr(result, f.name) for f in fields(result)}
    doc["params"] = result.params
    doc["identification"] = result
    return OptimizeResult(doc)


def write_report(result_dir: str | Path, out: str | Path | None = None, **kw: Any) -> Path:
    """Write the HTML report of an identification folder (``vbisi report``).

    Parameters
    ----------
    result_dir : str or Path
        What :func:`identify` (``out=``) or ``vbisi identify`` wrote.
    out : str or Path, optional
        The HTML file; default ``result_dir/report.html``.
    **kw
        ``run_csv``, ``truth_json``, ``profiler`` (see :func:`vbisi.present.report.build_report`).

    Returns
    -------
    Path
        The file written.
    """
    from vbisi.present.report import write_report as _write

    result_dir = Path(result_dir)
    return _write(result_dir, Path(out) if out is not None else result_dir / "report.html", **kw)
