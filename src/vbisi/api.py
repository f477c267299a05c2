"""The Python API with the ``vbisi`` command's defaults: simulate, identify, report.

A thin facade over the application layer :mod:`vbisi.app` (``workflows``, ``checks``,
``simulated``): each function does what the command of the same name does, with the same
defaults (:data:`vbisi.io.config.METHOD_DEFAULTS`), takes a file path or the object it names,
and writes files only when asked (``out=``)::

    import vbisi

    crossing = vbisi.simulate("scenario.toml", out="run1")   # run.csv, truth.json,
                                                             # identification.toml
    result = vbisi.identify("run1/run.csv", "run1/identification.toml", out="run1/id")
    vbisi.write_report("run1/id")

The walk-through is docs/python-api.md; the files are described in docs/interface.md.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

from vbisi.app.checks import check_run_fits_known
from vbisi.app.simulated import PRIOR_SPREAD, draw_prior, identification_text, write_simulation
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
    "write_simulation",
]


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
        from vbisi.io.presets import PRESETS, preset_scenario

        if preset not in PRESETS:
            raise InputError(f"unknown preset {preset!r} (presets: {', '.join(PRESETS)})", field="preset")
        return preset_scenario(preset)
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
    from vbisi.app.checks import check_run
    from vbisi.app.workflows import identify_runs, write_identification

    cfg = load_identification(config)
    measurement = read_measurement(run)
    run_path = Path(run) if isinstance(run, str | Path) else None
    check_run(measurement, cfg, run_path, check_known=check_known)  # before any work
    result = identify_runs(measurement, cfg, callback=callback)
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
