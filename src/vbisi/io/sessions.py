"""Field session folders: read ``session.toml`` and its logs, write sessions and runs (an edge).

The layout (docs/interface.md, "Raw field data -- vbisi preprocess"):

- ``session.toml`` with ``[sensors]`` (file of each role and ``gps``; optional ``bridge`` and
  ``profiler``), ``[vehicle]`` (``M``, ``D``, optional ``gps_offset`` and ``name``),
  ``[bridge]`` (``start``, ``end``, ``length``, optional ``name``), an optional
  ``[preprocess]`` and an optional ``[session]`` (``clock_epoch``, ``name``, ``temperature``:
  what ``vbisi monitor`` stores with each crossing, written to ``crossing_NN/crossing.json``);
- one CSV per accelerometer (``t, ax, ay, az``), ``gps.csv`` (``t, lat, lon``, optional
  ``alt, speed``), optional ``bridge_acc.csv`` (``t, az``) and ``profiler.csv``
  (``x, elevation``). Files named ``bridge_acc.csv`` / ``profiler.csv`` beside the session
  file are used when ``[sensors]`` does not name them.

Every reader raises :class:`~vbisi.errors.InputError` naming the file and the key or column;
every writer writes each file atomically (:mod:`vbisi.io.files`).
"""

from __future__ import annotations

import datetime as dt
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from vbisi.errors import InputError
from vbisi.field import (
    ROLES,
    BridgeLog,
    BridgeSite,
    GpsLog,
    PreprocessOptions,
    PreprocessResult,
    RawSession,
    SensorLog,
    VehicleSpec,
)
from vbisi.io.config import read_toml, sections
from vbisi.io.files import (
    ACC_LIMIT,
    atomic_write_text,
    celsius,
    excerpt,
    read_csv_columns,
    resolve_inside,
    write_csv,
    write_json,
)

__all__ = [
    "PREPROCESS_KEYS",
    "SENSOR_KEYS",
    "SESSION_KEYS",
    "SessionMeta",
    "SessionSpec",
    "crossing_sidecar",
    "load_session_spec",
    "parse_session",
    "read_bridge_acc",
    "read_gps",
    "read_sensor",
    "read_session",
    "session_toml",
    "write_preprocess",
    "write_session",
]

SENSOR_KEYS = (*ROLES, "gps")
SENSOR_OPTIONAL = ("bridge", "profiler")
PREPROCESS_KEYS = (
    "rate",
    "stationary",
    "lead",
    "demean",
    "lowpass_hz",
    "min_speed",
    "accel_psd",
    "gravity",
    "axle_delay",
    "notch_hz",
    "engine_lines",
    "gps_latency",
    "longitudinal",
)
SESSION_KEYS = ("clock_epoch", "name", "temperature")
DEFAULT_FILES = {
    "body_front": "acc_body_front.csv",
    "body_rear": "acc_body_rear.csv",
    "axle_front": "acc_axle_front.csv",
    "axle_rear": "acc_axle_rear.csv",
    "gps": "gps.csv",
    "bridge": "bridge_acc.csv",
    "profiler": "profiler.csv",
}


@dataclass(frozen=True)
class SessionMeta:
    """What ``vbisi monitor`` stores with each crossing of a session (all optional).

    Attributes
    ----------
    clock_epoch : datetime or None
        UTC date-time (naive) of the GPS clock's ``t = 0`` (``[session] clock_epoch``).
    name : str or None
        The session's name (``[session] name``).
    temperature : float or None
        deg C (``[session] temperature``).
    bridge, vehicle : str or None
        ``[bridge] name``, ``[vehicle] name``.
    """

    clock_epoch: dt.datetime | None = None
    name: str | None = None
    temperature: float | None = None
    bridge: str | None = None
    vehicle: str | None = None
    source: str = ""

    def time_at(self, t: float) -> str | None:
        """ISO 8601 UTC of session time ``t`` (s on the GPS clock); None without an epoch."""
        if self.clock_epoch is None:
            return None
        try:
            when = self.clock_epoch + dt.timedelta(seconds=float(t))
        except OverflowError:
            raise InputError(
                f"the GPS clock's t = {t:g} s after {self.clock_epoch.isoformat()} is past the year 9999",
                source=self.source or None,
                field="session.clock_epoch",
            ) from None
        return when.isoformat(timespec="milliseconds") + "Z"


@dataclass(frozen=True)
class SessionSpec:
    """A validated ``session.toml``.

    Attributes
    ----------
    files : dict
        Key of ``[sensors]`` -> resolved path (``bridge`` and ``profiler`` only when given or
        present beside the file).
    vehicle : VehicleSpec
    bridge : BridgeSite
    options : PreprocessOptions
    source : str
    meta : SessionMeta
        ``[session]`` and the bridge's and vehicle's names.
    """

    files: dict[str, Path]
    vehicle: VehicleSpec
    bridge: BridgeSite
    options: PreprocessOptions
    source: str
    meta: SessionMeta = field(default_factory=SessionMeta)


def _path(sec, key: str, base: Path) -> Path:
    """A file named in ``[sensors]``, inside the session's folder (:func:`resolve_inside`)."""
    return resolve_inside(sec.string(key), base, source=sec.source, field=sec.field(key))


def _with_source(source: str, build):
    """Call ``build()``; an InputError without a file gets ``source``."""
    try:
        return build()
    except InputError as exc:
        if exc.source:
            raise
        raise InputError(exc.reason, source=source, field=exc.field) from None


EPOCH_EXAMPLE = "2024-05-01T08:00:00Z"


def _name(sec, key: str) -> str | None:
    if key not in sec.data:
        return None
    value = sec.string(key).strip()
    if not value or "\x00" in value:
        raise InputError(
            f"must be a non-empty name, got '{excerpt(sec.data[key])}'",
            source=sec.source,
            field=sec.field(key),
        )
    return value


def _epoch(sec, key: str) -> dt.datetime:
    """A TOML date-time, a date (its midnight) or an ISO 8601 string, as naive UTC."""
    value = sec.data[key]
    where = {"source": sec.source, "field": sec.field(key)}
    if isinstance(value, str):
        try:
            value = dt.datetime.fromisoformat(value.strip())
        except ValueError:
            raise InputError(
                f"not an ISO 8601 date-time (the UTC time of the GPS clock's t = 0, e.g. "
                f"{EPOCH_EXAMPLE}): '{excerpt(sec.data[key])}'",
                **where,
            ) from None
    elif isinstance(value, dt.date) and not isinstance(value, dt.datetime):
        value = dt.datetime(value.year, value.month, value.day)
    if not isinstance(value, dt.datetime):
        raise InputError(
            f"must be a date-time (the UTC time of the GPS clock's t = 0, e.g. {EPOCH_EXAMPLE}), "
            f"got {excerpt(repr(value))}",
            **where,
        )
    if value.tzinfo is not None:
        value = value.astimezone(dt.UTC).replace(tzinfo=None)
    return value


def parse_session(data: dict[str, Any], source: str = "<session>", base: Path | None = None) -> SessionSpec:
    """Validate a parsed ``session.toml`` (unknown and missing keys are errors).

    Parameters
    ----------
    data : dict
        The parsed TOML.
    source : str
        The file, for messages.
    base : Path, optional
        Folder that relative file names are relative to.

    Returns
    -------
    SessionSpec
    """
    base = Path(".") if base is None else base
    s = sections(data, source, ("sensors", "vehicle", "bridge"), ("preprocess", "session"))
    sen = s["sensors"]
    sen.check_keys(SENSOR_KEYS, SENSOR_OPTIONAL)
    files: dict[str, Path] = {}
    for key in (*SENSOR_KEYS, *SENSOR_OPTIONAL):
        if key in sen.data:
            files[key] = _path(sen, key, base)
        elif key in SENSOR_OPTIONAL and (base / DEFAULT_FILES[key]).is_file():
            # a default name too must stay inside (a symbolic link out of the folder)
            files[key] = resolve_inside(DEFAULT_FILES[key], base, source=source, field=f"sensors.{key}")
    seen: dict[Path, str] = {}
    for key, p in files.items():
        if p in seen:
            raise InputError(f"the same file as sensors.{seen[p]}", source=source, field=f"sensors.{key}")
        seen[p] = key

    v = s["vehicle"]
    v.check_keys(("M", "D"), ("gps_offset", "name"))
    vehicle = _with_source(
        source,
        lambda: VehicleSpec(
            M=v.number("M", positive=True),
            D=v.number("D", positive=True),
            gps_offset=v.number("gps_offset", default=0.0),
        ),
    )

    b = s["bridge"]
    b.check_keys(("start", "end", "length"), ("name",))
    start = b.numbers("start", 2, allow_scalar=False)
    end = b.numbers("end", 2, allow_scalar=False)
    bridge = BridgeSite(start, end, b.number("length", positive=True), source=source)

    kwargs: dict[str, Any] = {}
    if "preprocess" in s:
        p = s["preprocess"]
        p.check_keys((), PREPROCESS_KEYS)
        for key in ("rate", "min_speed", "accel_psd", "gravity", "lowpass_hz"):
            if key in p.data:
                kwargs[key] = p.number(key, positive=True)
        if "lead" in p.data:
            kwargs["lead"] = p.number("lead", nonnegative=True)
        for key in ("demean", "axle_delay", "engine_lines", "longitudinal"):
            if key in p.data:
                kwargs[key] = p.boolean(key, True)
        if "gps_latency" in p.data:
            kwargs["gps_latency"] = p.number("gps_latency")
        if "notch_hz" in p.data:
            kwargs["notch_hz"] = p.numbers("notch_hz", positive=True)
        if "stationary" in p.data:
            a, bb = p.numbers("stationary", 2, allow_scalar=False)
            if not a < bb:
                raise InputError(
                    f"must be [t0, t1] with t0 < t1, got [{a:g}, {bb:g}]",
                    source=source,
                    field="preprocess.stationary",
                )
            kwargs["stationary"] = (a, bb)
        if "rate" in kwargs and kwargs["rate"] > 1e5:
            raise InputError(
                f"must be <= 100000 Hz, got {kwargs['rate']:g}", source=source, field="preprocess.rate"
            )
    options = _with_source(source, lambda: PreprocessOptions(**kwargs))

    meta: dict[str, Any] = {"bridge": _name(b, "name"), "vehicle": _name(v, "name")}
    if "session" in s:
        m = s["session"]
        m.check_keys((), SESSION_KEYS)
        if "clock_epoch" in m.data:
            meta["clock_epoch"] = _epoch(m, "clock_epoch")
        meta["name"] = _name(m, "name")
        if "temperature" in m.data:
            meta["temperature"] = celsius(m.number("temperature"), source=source, field="session.temperature")
    return SessionSpec(files, vehicle, bridge, options, source, SessionMeta(**meta, source=source))


def load_session_spec(path: str | Path) -> SessionSpec:
    """Read and validate a ``session.toml`` (without reading its logs)."""
    path = Path(path)
    return parse_session(read_toml(path), str(path), path.parent)


def read_sensor(path: str | Path) -> SensorLog:
    """Read one accelerometer CSV (``t, ax, ay, az``; s, m/s^2)."""
    cols = read_csv_columns(path, ("t", "ax", "ay", "az"), dict.fromkeys(("ax", "ay", "az"), ACC_LIMIT))
    acc = np.column_stack([cols["ax"], cols["ay"], cols["az"]])
    return SensorLog(cols["t"], acc, source=str(path))


def read_gps(path: str | Path) -> GpsLog:
    """Read ``gps.csv`` (``t, lat, lon``, optional ``alt, speed``; s, degrees, m, m/s)."""
    cols = read_csv_columns(path, ("t", "lat", "lon"))
    return GpsLog(cols["t"], cols["lat"], cols["lon"], cols.get("alt"), cols.get("speed"), source=str(path))


def read_bridge_acc(path: str | Path) -> BridgeLog:
    """Read ``bridge_acc.csv`` (``t, az``; s, m/s^2)."""
    cols = read_csv_columns(path, ("t", "az"), {"az": ACC_LIMIT})
    return BridgeLog(cols["t"], cols["az"], source=str(path))


def read_session(path: str | Path | SessionSpec) -> RawSession:
    """Read a session folder through its ``session.toml`` (or its :class:`SessionSpec`).

    Raises
    ------
    InputError
        Any problem with the session file or a log (missing file, missing column, NaN, time
        not increasing, a time gap, latitude or longitude out of range), naming the file.
    """
    spec = path if isinstance(path, SessionSpec) else load_session_spec(path)
    sensors = {role: read_sensor(spec.files[role]) for role in ROLES}
    gps = read_gps(spec.files["gps"])
    bridge_acc = read_bridge_acc(spec.files["bridge"]) if "bridge" in spec.files else None
    profiler = None
    if "profiler" in spec.files:
        from vbisi.io.profiles import read_profile_csv

        prof = read_profile_csv(spec.files["profiler"])
        profiler = (np.asarray(prof.x), np.asarray(prof.elevation))
    return RawSession(
        sensors=sensors,
        gps=gps,
        vehicle=spec.vehicle,
        bridge=spec.bridge,
        options=spec.options,
        bridge_acc=bridge_acc,
        profiler=profiler,
        source=spec.source,
    )


# ---------------------------------------------------------------------------------------------
# Writers
# ---------------------------------------------------------------------------------------------


def _toml_value(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, str):
        return '"' + v.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(v, list | tuple):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    return repr(float(v)) if math.isfinite(float(v)) else "nan"


def session_toml(session: RawSession, files: dict[str, str]) -> str:
    """The ``session.toml`` text of a session whose logs are in ``files`` (key -> name)."""
    o = session.options
    lines = [
        "# vbisi field session (see `vbisi preprocess --help`). SI units; times on the GPS clock.",
        "[sensors]                    # file of each role; sensors may run at different rates",
    ]
    lines += [f"{k} = {_toml_value(v)}" for k, v in files.items()]
    lines += [
        "",
        "[vehicle]",
        f"M = {_toml_value(session.vehicle.M)}          # kg, total mass",
        f"D = {_toml_value(session.vehicle.D)}          # m, wheelbase",
        f"gps_offset = {_toml_value(session.vehicle.gps_offset)}   # m, antenna ahead (+) of the front axle",
        "",
        "[bridge]",
        f"start = {_toml_value(session.bridge.start)}   # lat, lon of the entrance (x = 0)",
        f"end = {_toml_value(session.bridge.end)}     # lat, lon of the exit (x = length)",
        f"length = {_toml_value(session.bridge.length)}   # m",
        "",
        "[preprocess]                 # all optional",
        f"rate = {_toml_value(o.rate)}   # Hz, the common clock",
    ]
    if o.stationary is not None:
        lines.append(f"stationary = {_toml_value(o.stationary)}   # s, standing still")
    lines += [
        f"lead = {_toml_value(o.lead)}   # m of road kept before and after the bridge",
        f"demean = {_toml_value(o.demean)}   # also remove each run's mean (paper Sec. 6.2)",
        f"axle_delay = {_toml_value(o.axle_delay)}   # refine positions with the axle delay",
        f"engine_lines = {_toml_value(o.engine_lines)}   # subtract the lines measured at standstill",
        f"min_speed = {_toml_value(o.min_speed)}   # m/s",
        f"accel_psd = {_toml_value(o.accel_psd)}   # m^2/s^3, GPS smoother's acceleration prior",
        f"gravity = {_toml_value(o.gravity)}   # m/s^2",
    ]
    if o.lowpass_hz is not None:
        lines.append(f"lowpass_hz = {_toml_value(o.lowpass_hz)}")
    if o.gps_latency is not None:
        lines.append(f"gps_latency = {_toml_value(o.gps_latency)}   # s, the GPS receiver's latency")
    if o.notch_hz:
        lines.append(f"notch_hz = {_toml_value(list(o.notch_hz))}   # Hz, lines removed")
    if not o.longitudinal:
        lines.append("longitudinal = false   # the track's speed from the GPS alone")
    lines += [
        "",
        '# [session]                  # optional, for `vbisi monitor` (and [bridge] name = "...")',
        f"# clock_epoch = {EPOCH_EXAMPLE}   # UTC date-time of the GPS clock's t = 0",
    ]
    return "\n".join(lines) + "\n"


def write_session(out: str | Path, session: RawSession) -> list[Path]:
    """Write a session folder (the raw layout), each file atomically.

    Parameters
    ----------
    out : Path
        Folder (created if needed).
    session : RawSession

    Returns
    -------
    list of Path
        The files written; ``session.toml`` last (its presence marks a whole session), and
        ``synthesis.json`` (what :func:`vbisi.synth.synthesize_raw` put in) when the session
        carries a truth.
    """
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    written: list[Path] = []
    names: dict[str, str] = {}
    for role in ROLES:
        log = session.sensors[role]
        p = out / DEFAULT_FILES[role]
        write_csv(p, {"t": log.t, "ax": log.acc[:, 0], "ay": log.acc[:, 1], "az": log.acc[:, 2]})
        names[role] = p.name
        written.append(p)
    g = session.gps
    cols = {"t": g.t, "lat": g.lat, "lon": g.lon}
    if g.alt is not None:
        cols["alt"] = g.alt
    if g.speed is not None:
        cols["speed"] = g.speed
    p = out / DEFAULT_FILES["gps"]
    write_csv(p, cols)
    names["gps"] = p.name
    written.append(p)
    if session.bridge_acc is not None:
        p = out / DEFAULT_FILES["bridge"]
        write_csv(p, {"t": session.bridge_acc.t, "az": session.bridge_acc.az})
        names["bridge"] = p.name
        written.append(p)
    if session.profiler is not None:
        p = out / DEFAULT_FILES["profiler"]
        write_csv(p, {"x": session.profiler[0], "elevation": session.profiler[1]})
        names["profiler"] = p.name
        written.append(p)
    if session.truth is not None:
        p = out / "synthesis.json"
        write_json(p, session.truth.to_dict())
        written.append(p)
    p = out / "session.toml"
    atomic_write_text(p, session_toml(session, names))
    written.append(p)
    return written


POSITION_SIGMA_FLOOR = 0.25
"""m: least position uncertainty of a crossing written to run.json (a GPS bias wanders by a few
decimetres; the fixes' scatter over a crossing says nothing about it)."""


LATENCY_SIGMA_FLOOR = 0.03
"""s: least latency uncertainty written to run.json. On the robustness grid's 24 GPS sessions the
measured latency missed the truth by an RMS 0.033 s, about twice its stated standard error."""

SPEED_SCALE_SIGMA_FLOOR = 1e-3
"""Least speed-scale uncertainty written to run.json."""


def run_sidecar(result: PreprocessResult, run) -> dict[str, Any]:
    """The ``crossing_NN/run.json`` document (docs/interface.md): noise levels and GPS error.

    ``noise_rms`` per channel: the level at the sensor's own rate from the stationary segment
    (``value``, m/s^2, with ``sensor_rate_hz``) and the equivalent white noise at the record's
    rate, ``value * sqrt(rate / sensor_rate)`` (``record_rate_value``: the same PSD, what
    ``vbisi identify`` propagates). ``position_sigma_m``: the standard error of the crossing's
    mean GPS position, ``sigma_fix / sqrt(fixes)``, at least :data:`POSITION_SIGMA_FLOOR`.
    ``latency_s`` / ``latency_applied``: the GPS latency preprocessing took out of the fix times
    (and whether it did); ``latency_sigma_s``, when the latency was measured, the standard
    error of what is left: its measurement's (when applied) or the measured value and that
    combined (when not), at least :data:`LATENCY_SIGMA_FLOOR`. ``speed_scale_sigma``, when the
    GPS speed was fitted: ``sigma_speed / (mean speed sqrt(fixes))``, at least
    :data:`SPEED_SCALE_SIGMA_FLOOR`. ``engine_lines_hz``: the frequencies of the engine lines
    subtracted (``[preprocess] engine_lines``; empty when none), whose residue ``vbisi identify``
    fits out of the crossing's residual (``[method] engine_lines``). ``latency_z``: the measured
    latency over its standard error. ``positions_from``
    (:func:`vbisi.field.crossings.position_checks`), ``axle_delay_test`` (the crossing's
    significance test of its axle delays, :class:`vbisi.field.track.DelayTest`, None with
    ``axle_delay = false``); ``longitudinal_used``: whether the accelerometers' longitudinal
    axis carried the track's speed between the fixes.
    """
    from vbisi.field.logs import ROLES
    from vbisi.model.params import CHANNELS

    noise = {}
    for role, ch in zip(ROLES, CHANNELS, strict=True):
        sen = result.sensors[role]
        value = sen.get("noise_rms")
        rate = float(sen["rate_hz"])
        noise[ch] = {
            "value": value,
            "sensor_rate_hz": rate,
            "record_rate_value": None if value is None else float(value * math.sqrt(result.rate / rate)),
        }
    fix = float(result.gps["sigma_position_m"])
    n = max(int(getattr(run, "gps_fixes", 0)), 1)
    doc: dict[str, Any] = {
        "record_rate_hz": float(result.rate),
        "noise_rms": noise,
        "gps_fix_sigma_m": fix,
        "gps_fixes": n,
        "position_sigma_m": max(fix / math.sqrt(n), POSITION_SIGMA_FLOOR),
        "stationary": list(result.stationary),
        "engine_lines_hz": [float(line["hz"]) for line in result.engine_lines],
    }
    lat = result.gps.get("latency") or {}
    doc["latency_s"] = float(lat.get("s", 0.0))
    doc["latency_applied"] = bool(lat.get("applied", lat.get("s", 0.0) != 0.0))
    sig = lat.get("sigma_s")
    if lat.get("estimated") and isinstance(sig, (int, float)) and math.isfinite(sig):
        left = (
            float(sig)
            if doc["latency_applied"]
            else math.hypot(float(sig), float(lat.get("measured_s", 0.0)))
        )
        doc["latency_sigma_s"] = max(left, LATENCY_SIGMA_FLOOR)
    if isinstance(lat.get("z"), (int, float)):
        doc["latency_z"] = float(lat["z"])
    checks = getattr(run, "checks", None) or {}
    if "positions_from" in checks:
        doc["positions_from"] = checks["positions_from"]
        doc["axle_delay_test"] = checks.get("axle_delay_test")
    doc["longitudinal_used"] = bool((result.gps.get("longitudinal") or {}).get("used", False))
    sv = result.gps.get("sigma_speed_mps")
    speed = float(np.mean(run.speed)) if hasattr(run, "speed") and np.size(run.speed) else 0.0
    if isinstance(sv, (int, float)) and math.isfinite(sv) and speed > 0:
        doc["speed_scale_sigma"] = max(float(sv) / (speed * math.sqrt(n)), SPEED_SCALE_SIGMA_FLOOR)
    return doc


def crossing_sidecar(meta: SessionMeta, run) -> dict[str, Any]:
    """The ``crossing_NN/crossing.json`` document (docs/interface.md, "Monitoring").

    ``direction``: +1 for a crossing driven from ``[bridge] start`` (the entrance) to ``end``,
    -1 the other way. A run's ``x`` runs from where the vehicle drove onto the bridge, so in a
    -1 crossing its element ``j`` is the bridge's element ``Ne + 1 - j``: the frame
    ``vbisi monitor`` maps its element stiffnesses back with. ``time`` (ISO 8601 UTC: the epoch
    plus the front axle's entry on the GPS clock) only with ``[session] clock_epoch``;
    ``temperature``, ``bridge``, ``vehicle``, ``session`` only when the session file names them.
    """
    doc: dict[str, Any] = {}
    time = meta.time_at(run.t_enter)
    if time is not None:
        doc["time"] = time
    if meta.temperature is not None:
        doc["temperature"] = meta.temperature
    for key in ("bridge", "vehicle"):
        if getattr(meta, key) is not None:
            doc[key] = getattr(meta, key)
    if meta.name is not None:
        doc["session"] = meta.name
    doc["direction"] = 1 if run.direction > 0 else -1
    return doc


def write_preprocess(
    out: str | Path,
    result: PreprocessResult,
    session: RawSession,
    extra: dict[str, Any] | None = None,
    meta: SessionMeta | None = None,
) -> list[Path]:
    """Write per crossing ``crossing_NN/run.csv``, its ``run.json`` and ``crossing.json`` sidecars,
    and ``summary.json`` (last).

    Parameters
    ----------
    out : Path
        An existing folder.
    result : PreprocessResult
    session : RawSession
        For the summary's file names.
    extra : dict, optional
        More keys for ``summary.json`` (e.g. the bridge frequency).
    meta : SessionMeta, optional
        The session's clock epoch and names, for ``crossing.json`` (:func:`crossing_sidecar`);
        without it ``crossing.json`` holds the direction alone.

    Returns
    -------
    list of Path
    """
    out = Path(out)
    meta = SessionMeta() if meta is None else meta
    files: list[Path] = []
    doc = result.summary()
    for i, run in enumerate(result.runs, start=1):
        folder = out / f"crossing_{i:02d}"
        folder.mkdir(parents=True, exist_ok=True)
        p = folder / "run.csv"
        write_csv(p, run.columns())
        files.append(p)
        sidecar = folder / "run.json"
        write_json(sidecar, run_sidecar(result, run))
        files.append(sidecar)
        crossing = crossing_sidecar(meta, run)
        cj = folder / "crossing.json"
        write_json(cj, crossing)
        files.append(cj)
        doc["crossings"][i - 1]["run"] = str(p.relative_to(out))
        if "time" in crossing:
            doc["crossings"][i - 1]["time"] = crossing["time"]
    doc = {
        "session": session.source,
        "vehicle": {"M": session.vehicle.M, "D": session.vehicle.D, "gps_offset": session.vehicle.gps_offset},
        "bridge": {
            "start": list(session.bridge.start),
            "end": list(session.bridge.end),
            "length": session.bridge.length,
        },
        "options": session.options.to_dict(),
        **doc,
        **(extra or {}),
    }
    p = out / "summary.json"
    write_json(p, doc)
    files.append(p)
    return files
