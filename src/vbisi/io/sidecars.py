"""The sidecar files beside a run or a result, read in one place.

* ``run.json`` beside a run CSV (``vbisi preprocess``): noise levels, GPS and latency
  uncertainty (:func:`read_run_sidecar`, :func:`sidecar_noise`);
* ``crossing.json`` in a result folder or beside its run (``vbisi monitor add``, ``vbisi batch
  --store``): time, temperature, bridge, vehicle, session, direction (:func:`read_crossing_sidecar`);
* ``summary.json`` of a preprocessed session: its crossings' times
  (:func:`session_crossing_times`, ``vbisi bridge-frequency --session``);
* ``truth.json`` beside a run (``vbisi simulate``) or ``summary.json`` one folder up
  (``vbisi preprocess``): the span they state (:func:`sidecar_span`).

The writers are :mod:`vbisi.io.sessions` (``run.json``, ``crossing.json``) and
:mod:`vbisi.app.workflows` (``truth.json``).
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np

from vbisi.errors import InputError
from vbisi.io.files import read_json
from vbisi.model.params import CHANNELS

__all__ = [
    "SIDECAR",
    "SIDECAR_KEYS",
    "read_crossing_sidecar",
    "read_run_sidecar",
    "session_crossing_times",
    "sidecar_lines",
    "sidecar_noise",
    "sidecar_span",
]


#: The monitoring sidecar's file name.
SIDECAR = "crossing.json"

#: The keys a ``crossing.json`` may hold (docs/interface.md, "Monitoring").
SIDECAR_KEYS = ("time", "temperature", "bridge", "vehicle", "session", "direction")


def read_run_sidecar(measurement) -> dict | None:
    """The ``run.json`` beside a run CSV that ``vbisi preprocess`` wrote (None if there is none).

    Read from the folder of ``measurement.source``; a sidecar that is not valid JSON or has no
    usable ``noise_rms`` is bad input (exit 2 naming it). The document gains ``"_path"``.
    """
    if not getattr(measurement, "source", ""):
        return None
    path = Path(measurement.source).with_name("run.json")
    if not path.is_file():
        return None
    try:
        doc = json.loads(path.read_text())
    except (OSError, ValueError) as exc:
        raise InputError(f"not readable JSON ({exc})", source=str(path)) from None
    if not isinstance(doc, dict):
        raise InputError("must hold a JSON object", source=str(path))
    doc["_path"] = str(path)
    return doc


def sidecar_lines(doc: dict | None) -> tuple[float, ...]:
    """The engine lines' frequencies (Hz) a ``run.json`` lists as subtracted (``engine_lines_hz``;
    none without a sidecar or the key). A value that is not a list of positive numbers is bad
    input naming the file."""
    if not doc or "engine_lines_hz" not in doc:
        return ()
    hz = doc["engine_lines_hz"]
    ok = isinstance(hz, list) and all(
        isinstance(f, (int, float)) and not isinstance(f, bool) and np.isfinite(f) and f > 0 for f in hz
    )
    if not ok:
        raise InputError(
            f"must be a list of frequencies in Hz, got {hz!r}",
            source=doc.get("_path"),
            field="engine_lines_hz",
        )
    return tuple(float(f) for f in hz)


def sidecar_noise(doc: dict) -> np.ndarray | None:
    """The four record-rate noise levels of a ``run.json`` (None unless all four are there)."""
    noise = doc.get("noise_rms")
    if not isinstance(noise, dict):
        return None
    vals = []
    for ch in CHANNELS:
        v = (noise.get(ch) or {}).get("record_rate_value") if isinstance(noise.get(ch), dict) else None
        if not isinstance(v, (int, float)) or not np.isfinite(v) or v <= 0:
            return None
        vals.append(float(v))
    return np.array(vals)


def read_crossing_sidecar(folder: Path, run_path: Path | None) -> dict[str, Any]:
    """The ``crossing.json`` of a result ``folder``, else the one beside its run file ({} if none).

    The document gains ``"_source"`` (the file read).

    Raises
    ------
    InputError
        Not a JSON object, or a key not in :data:`SIDECAR_KEYS`.
    """
    for cand in [folder / SIDECAR] + ([run_path.parent / SIDECAR] if run_path is not None else []):
        if cand.is_file():
            data = read_json(cand)
            unknown = sorted(set(data) - set(SIDECAR_KEYS))
            if unknown:
                raise InputError(f"unknown key(s) {', '.join(unknown)}", source=str(cand), field=unknown[0])
            return {**data, "_source": str(cand)}
    return {}


def sidecar_span(run_path: Path) -> tuple[float, Path] | None:
    """The span a sidecar beside the run states, and the file: ``truth.json`` (``known.length``)
    or a preprocess ``summary.json`` one folder up (``bridge.length``); None when none does.

    An unreadable or odd file is passed over (it states nothing).
    """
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


def session_crossing_times(session_dir: Path) -> list[tuple[float, float]]:
    """The crossings' ``(t_enter, t_exit)`` (s, the session's clock), in time order, from the
    ``summary.json`` that ``vbisi preprocess`` wrote into ``session_dir``.

    Raises
    ------
    InputError
        No ``summary.json``, no crossings listed, or a crossing without a finite
        ``t_enter < t_exit`` (naming ``crossings[i]``).
    """
    p = Path(session_dir) / "summary.json"
    doc = read_json(p)
    crossings = doc.get("crossings") if isinstance(doc, dict) else None
    if not isinstance(crossings, list) or not crossings:
        raise InputError("no crossings listed", source=str(p), field="crossings")
    out = []
    for i, c in enumerate(crossings):
        try:
            te, tx = float(c["t_enter"]), float(c["t_exit"])
        except (KeyError, TypeError, ValueError):
            raise InputError("needs t_enter and t_exit (s)", source=str(p), field=f"crossings[{i}]") from None
        if not (np.isfinite(te) and np.isfinite(tx) and te < tx):
            raise InputError(
                f"t_enter {te} must be before t_exit {tx}", source=str(p), field=f"crossings[{i}]"
            )
        out.append((te, tx))
    return sorted(out)
