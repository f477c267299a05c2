"""What ``vbisi identify`` wrote into a result folder, read and checked for the report.

:func:`load_inputs` reads ``result.json``, ``road.csv`` and ``bridge.csv`` of one result folder,
the run it identified (when found), the simulation's ``truth.json`` (when found) and optionally a
profiler's road profile into a :class:`ReportInputs`; every value the report uses is checked
here, so that a malformed file is an :class:`~vbisi.errors.InputError` naming it (and the field)
rather than a traceback halfway through the page.

Where the inputs are looked for
-------------------------------
* the run CSV: ``run_csv`` if given, else the ``run`` key of ``result.json`` (as written, i.e.
  relative to the folder ``vbisi identify`` was run from, then relative to the result folder
  and the folders above it); a run that cannot be found is None, with a note saying why;
* ``truth.json``: ``truth_json`` if given, else the file of that name beside the run CSV;
* the profiler: only ``profiler`` (a CSV ``x, elevation`` read by
  :func:`vbisi.io.profiles.read_profile_csv`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from vbisi.errors import InputError
from vbisi.io.files import excerpt

__all__ = ["ReportInputs", "load_inputs"]


@dataclass
class ReportInputs:
    """One result folder and what goes with it, as read by :func:`load_inputs`."""

    result_dir: Path
    result_path: Path
    doc: dict[str, Any]
    road: dict[str, np.ndarray]
    bridge: dict[str, np.ndarray]
    run_path: Path | None
    run: dict[str, np.ndarray] | None
    run_note: str
    truth_path: Path | None
    truth: dict[str, Any] | None
    profiler_path: Path | None
    profiler: Any

    def config(self, *keys: str, default: Any = None) -> Any:
        """``result.json``'s ``config`` entry at ``keys`` (``"method", "seed"``), else ``default``."""
        node: Any = self.doc.get("config")
        for key in keys:
            if not isinstance(node, dict) or key not in node:
                return default
            node = node[key]
        return node

    def bridge_length(self) -> float | None:
        """The span (m): the configuration's known length, else the truth's; None if neither."""
        length = self.config("known", "length")
        if isinstance(length, int | float) and length > 0:
            return float(length)
        if self.truth is not None:
            length = self.truth["scenario"]["bridge"].get("length")
            if isinstance(length, int | float) and length > 0:
                return float(length)
        return None

    def detrend_degree(self) -> int:
        """The trend degree removed from the estimated roads (``objective.Objective.road``)."""
        deg = self.config("method", "detrend_degree", default=1)
        return int(deg) if isinstance(deg, int) and deg > 0 else 0


def _number(value: Any, source: Path, field: str, *, allow_null: bool = True) -> float:
    """A JSON number as float (``null`` -> NaN when allowed); anything else is an InputError."""
    if value is None and allow_null:
        return math.nan
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise InputError(f"expected a number, got {excerpt(repr(value))}", source=str(source), field=field)
    return float(value)


def _numbers(value: Any, source: Path, field: str) -> list[float]:
    if not isinstance(value, list):
        raise InputError("expected a list of numbers", source=str(source), field=field)
    return [_number(v, source, f"{field}[{i}]") for i, v in enumerate(value)]


def _mapping(value: Any, source: Path, field: str) -> dict[str, Any]:
    if not isinstance(value, dict):
        raise InputError("expected a JSON object", source=str(source), field=field)
    return value


def _check_result(doc: dict[str, Any], path: Path) -> None:
    if "parameters" not in doc:
        raise InputError("missing key", source=str(path), field="parameters")
    params = _mapping(doc["parameters"], path, "parameters")
    if not params:
        raise InputError("no parameters", source=str(path), field="parameters")
    for name, value in params.items():
        _number(value, path, f"parameters.{name}")
    for key in ("objective", "wall_s"):
        if key in doc:
            _number(doc[key], path, key)
    if "evaluations" in doc:
        _number(doc["evaluations"], path, "evaluations", allow_null=False)
    for key in ("bridge_frequencies_hz", "vehicle_frequencies_hz"):
        if key in doc:
            _numbers(doc[key], path, key)
    for key in ("start", "config"):
        if key in doc:
            _mapping(doc[key], path, key)
    for name, value in _mapping(doc.get("start", {}), path, "start").items():
        _number(value, path, f"start.{name}")
    if "uncertainty" in doc and doc["uncertainty"] is not None:
        unc = _mapping(doc["uncertainty"], path, "uncertainty")
        unc = _mapping(unc.get("parameters", {}), path, "uncertainty.parameters")
        for name, entry in unc.items():
            entry = _mapping(entry, path, f"uncertainty.parameters.{name}")
            if "rel_std" in entry:
                _number(entry["rel_std"], path, f"uncertainty.parameters.{name}.rel_std")
            if "ci95" in entry and entry["ci95"] is not None:
                ci = _numbers(entry["ci95"], path, f"uncertainty.parameters.{name}.ci95")
                if len(ci) != 2:
                    raise InputError(
                        "expected [low, high]", source=str(path), field=f"uncertainty.parameters.{name}.ci95"
                    )
    run = doc.get("run")
    joint = isinstance(run, list) and run and all(isinstance(r, str) for r in run)
    if run is not None and not isinstance(run, str) and not joint:
        raise InputError(
            "expected a path (string), or a list of paths (a joint estimate)", source=str(path), field="run"
        )


def _check_truth(doc: dict[str, Any], path: Path) -> None:
    scenario = _mapping(doc.get("scenario"), path, "scenario")
    for part in ("vehicle", "bridge"):
        values = _mapping(scenario.get(part), path, f"scenario.{part}")
        for name, value in values.items():
            if name == "EI" and isinstance(value, list):
                _numbers(value, path, "scenario.bridge.EI")
            elif isinstance(value, int | float) or value is None:
                _number(value, path, f"scenario.{part}.{name}")
    for key in ("bridge_frequencies_hz", "vehicle_frequencies_hz"):
        if key in doc:
            _numbers(doc[key], path, key)


def _existing_file(path: Path, what: str) -> Path:
    if not path.is_file():
        reason = "file not found" if not path.exists() else "not a file"
        raise InputError(f"{reason} ({what})", source=str(path))
    return path


def _find_run(result_dir: Path, doc: dict[str, Any], run_csv: Path | None):
    if run_csv is not None:
        return _existing_file(Path(run_csv), "run CSV"), ""
    ref = doc.get("run")
    if not ref:
        return None, "result.json names no run CSV (pass one with --run)."
    if isinstance(ref, list):  # a joint estimate: the first run that is found stands for all
        for item in ref:
            found, _ = _find_run(result_dir, {"run": item}, None)
            if found is not None:
                return found, ""
        return None, f"none of the {len(ref)} runs named in result.json was found; pass --run."
    given = Path(str(ref))
    # relative: to where vbisi identify ran, which is often a folder above the result's (the
    # report may be written from anywhere); a wrong match is caught by the row count below
    above = [] if given.is_absolute() else [p / given for p in Path(result_dir).absolute().parents]
    candidates = [given] if given.is_absolute() else [given, result_dir / given, *above]
    for cand in candidates:
        if cand.is_file():
            return cand, ""
    looked = ", ".join(excerpt(c, 200) for c in candidates[:2]) + (" and the folders above" if above else "")
    return None, f"the run CSV named in result.json was not found (looked at {looked}); pass --run."


def load_inputs(result_dir, run_csv=None, truth_json=None, profiler=None) -> ReportInputs:
    """Read and check one result folder and the files that go with it.

    Parameters
    ----------
    result_dir : Path
        The output folder of ``vbisi identify`` (``result.json``, ``road.csv``, ``bridge.csv``).
    run_csv, truth_json, profiler : Path, optional
        The run CSV identified, a simulation's ``truth.json`` and a profiler's road profile
        (see the module's docstring for the defaults).

    Returns
    -------
    ReportInputs

    Raises
    ------
    InputError
        Naming the file (and field): a result folder or file that is missing, unreadable or
        malformed; a road or bridge file cut short or from another run than the run CSV; a
        ``run_csv``, ``truth_json`` or ``profiler`` that is given but missing or malformed.
    """
    from vbisi.io.files import RUN_REQUIRED, read_csv_columns, read_json

    result_dir = Path(result_dir)
    if not result_dir.is_dir():
        raise InputError("not a folder (expected the output of `vbisi identify`)", source=str(result_dir))
    result_path = result_dir / "result.json"
    doc = read_json(result_path)
    _check_result(doc, result_path)
    road = read_csv_columns(result_dir / "road.csv", ("x", "R1", "R2"))
    if np.any(np.diff(road["x"]) <= 0):
        raise InputError("must increase strictly", source=str(result_dir / "road.csv"), field="x")
    bridge = read_csv_columns(result_dir / "bridge.csv", ("t", "y_mid"))
    if "acc_mid" in bridge and not np.all(np.isfinite(bridge["acc_mid"])):
        raise InputError("NaN or infinite value", source=str(result_dir / "bridge.csv"), field="acc_mid")
    if np.any(np.diff(bridge["t"]) <= 0):
        raise InputError("must increase strictly", source=str(result_dir / "bridge.csv"), field="t")

    run_path, run_note = _find_run(result_dir, doc, run_csv)
    run = read_csv_columns(run_path, RUN_REQUIRED) if run_path is not None else None
    if run is not None:
        # the road grid spans the road both axles covered (vbisi.inverse.objective.uniform_grid)
        lo = max(run["x1"][0], run["x2"][0])
        hi = min(run["x1"][-1], run["x2"][-1])
        step = float(np.median(np.diff(run["x1"]))) if run["x1"].size > 1 else 0.0
        if road["x"][0] > lo + 2 * step + 1e-9 or road["x"][-1] < hi - 2 * step - 1e-9:
            raise InputError(
                f"covers {road['x'][0]:.6g}..{road['x'][-1]:.6g} m but the run {run_path} covers "
                f"{lo:.6g}..{hi:.6g} m under both axles: cut short or from another run (rerun "
                "`vbisi identify`)",
                source=str(result_dir / "road.csv"),
                field="x",
            )
    if run is not None and bridge["t"].size != run["t"].size:
        # `vbisi identify` writes one bridge.csv row per run row: a cut or foreign file
        raise InputError(
            f"has {bridge['t'].size} rows but the run {run_path} has {run['t'].size}: cut short "
            "or from another run (rerun `vbisi identify`)",
            source=str(result_dir / "bridge.csv"),
            field="t",
        )

    truth = None
    truth_path = None
    if truth_json is not None:
        truth_path = _existing_file(Path(truth_json), "truth.json")
    elif run_path is not None and (run_path.parent / "truth.json").is_file():
        truth_path = run_path.parent / "truth.json"
    if truth_path is not None:
        truth = read_json(truth_path)
        _check_truth(truth, truth_path)

    prof = None
    profiler_path = None
    if profiler is not None:
        from vbisi.io.profiles import read_profile_csv

        profiler_path = _existing_file(Path(profiler), "profiler CSV")
        prof = read_profile_csv(profiler_path)
    return ReportInputs(
        result_dir,
        result_path,
        doc,
        road,
        bridge,
        run_path,
        run,
        run_note,
        truth_path,
        truth,
        profiler_path,
        prof,
    )
