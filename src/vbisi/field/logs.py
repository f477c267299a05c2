"""Data containers of a field session: sensor, GPS and bridge logs, the bridge site, the vehicle
specification, preprocessing options, and the synthesis truth.

Frozen dataclasses in SI units (s, m, m/s^2; latitude and longitude in degrees WGS84) that check
their own arrays on construction.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from vbisi.errors import InputError
from vbisi.field.geodesy import geodetic_to_enu
from vbisi.model.params import GRAVITY

#: Sensor roles of a session, in the order of the run channels.
ROLES = ("body_front", "body_rear", "axle_front", "axle_rear")
#: Run channels (docs/interface.md) measured by each role.

#: A time step larger than this factor times the median step is a gap (sensors).
MAX_GAP_FACTOR = 2.5
#: GPS: a gap is a step larger than this factor times the median step and larger than 1 s.
GPS_GAP_FACTOR = 5.0
# ---------------------------------------------------------------------------------------------
# Data containers
# ---------------------------------------------------------------------------------------------


def check_clock(
    t: np.ndarray,
    *,
    source: str | None = None,
    field: str = "t",
    gap_factor: float = MAX_GAP_FACTOR,
    min_gap_s: float = 0.0,
) -> float:
    """Validate a time stamp column and return its median step.

    Parameters
    ----------
    t : ndarray, shape (n,)
        Time, s.
    source, field : str
        Where the column came from (for the error message).
    gap_factor : float
        A step larger than ``gap_factor`` times the median step (and than ``min_gap_s``) is a
        gap.
    min_gap_s : float
        Steps up to this length (s) are never gaps.

    Returns
    -------
    float
        Median time step, s.

    Raises
    ------
    InputError
        Fewer than 2 samples, non-finite values, time not strictly increasing, or a gap (the
        message gives the time and the data row, 1 = first row after the header).
    """
    t = np.asarray(t, dtype=float)
    if t.ndim != 1 or t.size < 2:
        raise InputError("needs at least two samples", source=source, field=field)
    bad = ~np.isfinite(t)
    if bad.any():
        raise InputError(
            f"NaN or infinite time at data row {int(np.argmax(bad)) + 1}",
            source=source,
            field=field,
        )
    dt = np.diff(t)
    if np.any(dt <= 0):
        k = int(np.argmax(dt <= 0))
        raise InputError(
            f"time does not increase at data row {k + 2} (t = {t[k + 1]:.6f} s after {t[k]:.6f} s)",
            source=source,
            field=field,
        )
    step = float(np.median(dt))
    limit = max(gap_factor * step, min_gap_s)
    if np.any(dt > limit):
        k = int(np.argmax(dt > limit))
        raise InputError(
            f"time gap of {dt[k]:.4g} s (the usual step is {step:.4g} s) after t = {t[k]:.6f} s "
            f"(data row {k + 1})",
            source=source,
            field=field,
        )
    return step


MIN_SENSOR_RATE_HZ = 100.0
"""Slowest vehicle accelerometer a session may have, Hz. The vehicle's axle-hop modes lie at
about 10-20 Hz, the axle-delay filters use 1-40 Hz and the identification low-passes its
signals well above the body and bridge frequencies: a sensor must resolve that band with room
below its Nyquist frequency (at 100 Hz, 50 Hz); a slower one, interpolated onto the common
clock, would invent the band instead of measuring it."""
MIN_BRIDGE_RATE_HZ = 50.0
"""Slowest bridge accelerometer, Hz: a first bridge frequency up to ~20 Hz with room below its
25 Hz Nyquist frequency."""
GPS_RATE_HZ = (0.5, 100.0)
"""Fix rates a GPS log may have, Hz: a receiver gives 1-20 fixes a second (RTK up to 100); one
fix in more than 2 s leaves a crossing of a short span with one fix or none."""
_TIME_UNITS = ((1e3, "milliseconds"), (1e6, "microseconds"))
MIN_PLAUSIBLE_SPAN_S = 10.0
"""A log shorter than this (s) read in another unit is no evidence of that unit."""


def check_rate(
    t: np.ndarray, lo: float, hi: float | None = None, *, what: str, source: str | None = None
) -> float:
    """Check that a log's sampling rate (from its median interval) is within ``[lo, hi]`` Hz.

    A rate outside that would be inside it were ``t`` in milliseconds or microseconds (and the
    log then at least :data:`MIN_PLAUSIBLE_SPAN_S` long) is named as that unit slip.

    Parameters
    ----------
    t : ndarray
        Time stamps (already checked by :func:`check_clock`).
    lo, hi : float
        Slowest and fastest rate accepted, Hz (``hi`` None: no upper bound).
    what : str
        What the log is ("accelerometer", "GPS"), for the message.
    source : str, optional

    Returns
    -------
    float
        The rate, Hz.

    Raises
    ------
    InputError
        The rate is outside the bounds (``field`` ``t``).
    """
    t = np.asarray(t, dtype=float)
    step = float(np.median(np.diff(t)))
    rate = 1.0 / step
    if lo <= rate and (hi is None or rate <= hi):
        return rate
    span = float(t[-1] - t[0])
    bounds = f"at least {lo:g} Hz" if hi is None else f"{lo:g}..{hi:g} Hz"
    for factor, unit in _TIME_UNITS:
        r = rate * factor
        if lo <= r and (hi is None or r <= hi) and span / factor >= MIN_PLAUSIBLE_SPAN_S:
            raise InputError(
                f"t looks like {unit}: the median interval {step:.6g} is {rate:.3g} Hz in seconds, "
                f"{r:.6g} Hz in {unit} (a {what} needs {bounds}); give t in seconds "
                f"(divide by {factor:g})",
                source=source,
                field="t",
            )
    side = "below" if rate < lo else "above"
    raise InputError(
        f"sampling rate {rate:.4g} Hz (median interval {step:.4g} s) is {side} the {bounds} a {what} "
        'needs (docs/interface.md, "Sampling rates")',
        source=source,
        field="t",
    )


def _finite_columns(columns: dict[str, np.ndarray], source: str | None, n: int) -> None:
    for name, arr in columns.items():
        if arr.shape[0] != n:
            raise InputError(f"has {arr.shape[0]} rows, t has {n}", source=source, field=name)
        bad = ~np.isfinite(arr)
        if bad.any():
            row = int(np.argmax(bad.reshape(n, -1).any(axis=1))) + 1
            raise InputError(f"NaN or infinite value at data row {row}", source=source, field=name)


#: Window (s) of the straight-line speed a GPS ``speed`` column is compared with, and the
#: ratios (column / track) read as another unit: km/h (3.6) and mph (2.237).
SPEED_CHECK_WINDOW_S = 5.0
_SPEED_UNITS = (("km/h", 3.6, (3.0, 4.5)), ("mph", 2.237, (2.0, 2.6)))


def _check_speed_unit(t, lat, lon, speed, source: str | None) -> None:
    """Reject a GPS speed column in km/h or mph: compared with the chord speed of the track
    over ``SPEED_CHECK_WINDOW_S`` windows (at most the true speed, and within a few per cent
    of it for metre-level fixes on a road), its median ratio is 1 in m/s, 3.6 in km/h."""
    if t.size < 3:
        return
    en = geodetic_to_enu(lat, lon, float(lat[0]), float(lon[0]))[:, :2]
    j = np.searchsorted(t, t + SPEED_CHECK_WINDOW_S)
    i = np.flatnonzero(j < t.size)
    if i.size == 0:
        return
    j = j[i]
    chord = np.hypot(*(en[j] - en[i]).T) / (t[j] - t[i])
    csum = np.concatenate([[0.0], np.cumsum(0.5 * (speed[1:] + speed[:-1]) * np.diff(t))])
    mean = (csum[j] - csum[i]) / (t[j] - t[i])
    moving = chord > 2.0
    if moving.sum() < 3:
        return
    ratio = float(np.median(mean[moving] / chord[moving]))
    for unit, factor, (lo, hi) in _SPEED_UNITS:
        if lo < ratio < hi:
            raise InputError(
                f"reads {ratio:.2f} x the speed of the lat/lon track: it looks like {unit}; "
                f"give it in m/s (divide by {factor:g}) or leave the column out",
                source=source,
                field="speed",
            )


@dataclass(frozen=True)
class SensorLog:
    """One tri-axial accelerometer log, in the sensor's own axes.

    Attributes
    ----------
    t : ndarray, shape (n,)
        Time on the session's shared clock, s, strictly increasing without gaps.
    acc : ndarray, shape (n, 3)
        Specific force ``(ax, ay, az)``, m/s^2 (an upright sensor at rest reads ``az = +g``).
    source : str
        File name, for messages.
    """

    t: np.ndarray
    acc: np.ndarray
    source: str = ""

    def __post_init__(self):
        src = self.source or None
        t = np.asarray(self.t, dtype=float)
        acc = np.asarray(self.acc, dtype=float)
        if acc.ndim != 2 or acc.shape[1] != 3:
            raise InputError(f"needs three axes, got shape {acc.shape}", source=src, field="ax")
        check_clock(t, source=src)
        names = ("ax", "ay", "az")
        _finite_columns({names[i]: acc[:, i] for i in range(3)}, src, t.size)
        object.__setattr__(self, "t", t)
        object.__setattr__(self, "acc", acc)

    @property
    def rate(self) -> float:
        """Sample rate (from the median step), Hz."""
        return 1.0 / float(np.median(np.diff(self.t)))


@dataclass(frozen=True)
class GpsLog:
    """A GPS track.

    Attributes
    ----------
    t : ndarray, shape (n,)
        Time, s.
    lat, lon : ndarray, shape (n,)
        Degrees, WGS84 (latitude in [-90, 90], longitude in [-180, 180]).
    alt : ndarray, shape (n,) or None
        Height, m.
    speed : ndarray, shape (n,) or None
        Speed over ground, m/s (>= 0).
    source : str
    """

    t: np.ndarray
    lat: np.ndarray
    lon: np.ndarray
    alt: np.ndarray | None = None
    speed: np.ndarray | None = None
    source: str = ""

    def __post_init__(self):
        src = self.source or None
        t = np.asarray(self.t, dtype=float)
        check_clock(t, source=src, gap_factor=GPS_GAP_FACTOR, min_gap_s=1.0)
        cols = {"lat": self.lat, "lon": self.lon, "alt": self.alt, "speed": self.speed}
        arrays = {k: np.asarray(v, dtype=float) for k, v in cols.items() if v is not None}
        _finite_columns(arrays, src, t.size)
        for name, limit in (("lat", 90.0), ("lon", 180.0)):
            bad = np.abs(arrays[name]) > limit
            if bad.any():
                k = int(np.argmax(bad))
                raise InputError(
                    f"{float(arrays[name][k])!r} at data row {k + 1} is outside "
                    f"[-{limit:g}, {limit:g}] degrees",
                    source=src,
                    field=name,
                )
        if "speed" in arrays and np.any(arrays["speed"] < 0):
            k = int(np.argmax(arrays["speed"] < 0))
            raise InputError(f"negative speed at data row {k + 1}", source=src, field="speed")
        if "speed" in arrays:
            _check_speed_unit(t, arrays["lat"], arrays["lon"], arrays["speed"], src)
        object.__setattr__(self, "t", t)
        for k, v in arrays.items():
            object.__setattr__(self, k, v)

    @property
    def rate(self) -> float:
        """Fix rate, Hz."""
        return 1.0 / float(np.median(np.diff(self.t)))


@dataclass(frozen=True)
class BridgeLog:
    """Vertical acceleration measured on the bridge.

    Attributes
    ----------
    t : ndarray, shape (n,)
        Time, s, uniformly sampled (within :data:`MAX_GAP_FACTOR`).
    az : ndarray, shape (n,)
        Vertical acceleration (or specific force: a constant is removed), m/s^2.
    source : str
    """

    t: np.ndarray
    az: np.ndarray
    source: str = ""

    def __post_init__(self):
        src = self.source or None
        t = np.asarray(self.t, dtype=float)
        az = np.asarray(self.az, dtype=float).ravel()
        check_clock(t, source=src)
        _finite_columns({"az": az}, src, t.size)
        object.__setattr__(self, "t", t)
        object.__setattr__(self, "az", az)

    @property
    def rate(self) -> float:
        """Sample rate, Hz."""
        return 1.0 / float(np.median(np.diff(self.t)))


def _check_latlon(value: tuple[float, float], field_name: str, source: str | None):
    lat, lon = (float(v) for v in value)
    if not (math.isfinite(lat) and math.isfinite(lon)):
        raise InputError("must be finite", source=source, field=field_name)
    if abs(lat) > 90:
        raise InputError(f"latitude {lat!r} outside [-90, 90]", source=source, field=field_name)
    if abs(lon) > 180:
        raise InputError(f"longitude {lon!r} outside [-180, 180]", source=source, field=field_name)
    return lat, lon


@dataclass(frozen=True)
class BridgeSite:
    """Where the bridge is.

    Attributes
    ----------
    start, end : tuple of float
        ``(lat, lon)`` of the entrance (x = 0) and of the exit (x = length), degrees WGS84.
    length : float
        Span, m.
    source : str
    """

    start: tuple[float, float]
    end: tuple[float, float]
    length: float
    source: str = ""

    def __post_init__(self):
        src = self.source or None
        start = _check_latlon(self.start, "bridge.start", src)
        end = _check_latlon(self.end, "bridge.end", src)
        if not (math.isfinite(self.length) and self.length > 0):
            raise InputError(f"must be > 0, got {self.length!r}", source=src, field="bridge.length")
        object.__setattr__(self, "start", start)
        object.__setattr__(self, "end", end)
        d = self.chord
        if d < 1.0:
            raise InputError(f"entrance and exit are only {d:.3g} m apart", source=src, field="bridge.end")
        if abs(d - self.length) > 0.25 * self.length:
            raise InputError(
                f"the entrance and exit coordinates are {d:.4g} m apart but the length is {self.length:g} m",
                source=src,
                field="bridge.length",
            )

    @property
    def chord(self) -> float:
        """Horizontal distance between the entrance and exit coordinates, m."""
        return float(np.linalg.norm(self.axis_enu()))

    def axis_enu(self) -> np.ndarray:
        """East-north vector from the entrance to the exit, m, shape (2,)."""
        lat0, lon0 = self.start
        e = geodetic_to_enu(np.array([self.end[0]]), np.array([self.end[1]]), lat0, lon0)
        return e[0, :2]


@dataclass(frozen=True)
class VehicleSpec:
    """What a session says about the vehicle.

    Attributes
    ----------
    M : float
        Total mass, kg.
    D : float
        Wheelbase, m.
    gps_offset : float
        Antenna ahead (+) of the front axle, m.
    """

    M: float
    D: float
    gps_offset: float = 0.0

    def __post_init__(self):
        for name in ("M", "D"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                raise InputError(f"must be > 0, got {v!r}", field=f"vehicle.{name}")
        if self.M < 100.0:  # the unit mistakes a session's numbers invite
            raise InputError(f"the total mass in kg, got {self.M:g} (in tonnes?)", field="vehicle.M")
        if self.D > 30.0:
            raise InputError(f"the wheelbase in m, got {self.D:g} (in mm?)", field="vehicle.D")
        if not math.isfinite(self.gps_offset):
            raise InputError("must be finite", field="vehicle.gps_offset")


MIN_RATE_HZ = 20.0
"""Slowest common clock ``[preprocess] rate`` may ask for, Hz: the vehicle's and the bridge's
vibrations reach tens of Hz, and the track's filters (axle delays 1-40 Hz) need the room."""


@dataclass(frozen=True)
class PreprocessOptions:
    """The ``[preprocess]`` table (docs/interface.md; all optional).

    Attributes
    ----------
    rate : float
        Common clock, Hz.
    stationary : tuple of float or None
        ``(t0, t1)`` on the session clock (s) of a segment standing still; detected if None.
    lead : float
        Road kept before and after the bridge, m.
    demean : bool
        Also remove each run's mean acceleration (the paper's "average zeroing"). Off by
        default: gravity and the sensor's bias are already removed with the stationary
        segment's reading, and removing the run's true mean acceleration as well biases the
        integrated displacements (on the paper's noise-free case it moved the identified first
        bridge frequency by 1.7 %).
    lowpass_hz : float or None
        Extra zero-phase low-pass of every sensor before resampling, Hz (None: anti-alias only).
    min_speed : float
        A crossing is a stretch of motion faster than this, m/s.
    accel_psd : float
        Spectral density of the white-acceleration prior of the GPS smoother, m^2/s^3.
    gravity : float
        Nominal gravity, m/s^2 (the sensors' readings at rest are checked against it).
    axle_delay : bool
        Refine the GPS track with the delay between the front and rear axle accelerations
        (:func:`axle_delays`).
    notch_hz : tuple of float
        Narrow lines (e.g. the engine's) removed from the vertical accelerations by zero-phase
        notch filters (quality factor 30), Hz. None by default: an engine line is real
        vibration of the vehicle.
    engine_lines : bool
        Measure the narrow lines present while standing still (the idling engine's) and
        subtract them, extrapolated as coherent sinusoids, from the whole record
        (:func:`vbisi.field.engine_lines.fit_lines`). Unlike a notch this keeps the vehicle's own
        response at the line's frequency (an engine line at the axle-hop frequency); it assumes
        the line keeps its frequency and phase while driving.
    gps_latency : float or None
        The GPS receiver's latency, s (a fix stamped ``t`` describes ``t - latency``), taken
        out of the fixes' times. None: measured against the accelerometers' speed changes
        (:func:`vbisi.field.track.gps_latency`) and taken out where it exceeds twice its
        standard error; 0 leaves the times as they are.
    longitudinal : bool
        Let the accelerometers' levelled horizontal axes carry the track's speed between the GPS
        fixes (:func:`vbisi.field.track.longitudinal_acceleration`): the GPS speed's error is
        smoothed over seconds instead of a fraction of one.
    """

    rate: float = 1000.0
    stationary: tuple[float, float] | None = None
    lead: float = 10.0
    demean: bool = False
    lowpass_hz: float | None = None
    min_speed: float = 1.0
    accel_psd: float = 0.05
    gravity: float = GRAVITY
    axle_delay: bool = True
    notch_hz: tuple[float, ...] = ()
    engine_lines: bool = True
    gps_latency: float | None = None
    longitudinal: bool = True

    def __post_init__(self):
        for name in ("rate", "min_speed", "accel_psd", "gravity"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                raise InputError(f"must be > 0, got {v!r}", field=f"preprocess.{name}")
        if self.rate < MIN_RATE_HZ:  # the crossing's vibrations and the GPS filters need it
            raise InputError(
                f"must be >= {MIN_RATE_HZ:g} Hz (the common clock, usually the fastest sensor's rate, "
                f"e.g. 1000), got {self.rate:g}",
                field="preprocess.rate",
            )
        if not (math.isfinite(self.lead) and self.lead >= 0):
            raise InputError(f"must be >= 0, got {self.lead!r}", field="preprocess.lead")
        if self.lowpass_hz is not None and not (math.isfinite(self.lowpass_hz) and self.lowpass_hz > 0):
            raise InputError("must be > 0", field="preprocess.lowpass_hz")
        notch = tuple(float(f) for f in self.notch_hz)
        if any(not (math.isfinite(f) and 0 < f < 0.5 * self.rate) for f in notch):
            raise InputError(
                f"every value must be in (0, {0.5 * self.rate:g}) Hz (half the rate)",
                field="preprocess.notch_hz",
            )
        object.__setattr__(self, "notch_hz", notch)
        if self.gps_latency is not None and not (
            math.isfinite(self.gps_latency) and abs(self.gps_latency) <= 5.0
        ):
            raise InputError(
                f"must be a latency in [-5, 5] s, got {self.gps_latency!r}", field="preprocess.gps_latency"
            )
        if self.stationary is not None:
            t0, t1 = (float(v) for v in self.stationary)
            if not (math.isfinite(t0) and math.isfinite(t1) and t0 < t1):
                raise InputError("must be [t0, t1] with t0 < t1 (s)", field="preprocess.stationary")
            object.__setattr__(self, "stationary", (t0, t1))

    def to_dict(self) -> dict[str, Any]:
        """The resolved options."""
        return {
            "rate": self.rate,
            "stationary": None if self.stationary is None else list(self.stationary),
            "lead": self.lead,
            "demean": self.demean,
            "lowpass_hz": self.lowpass_hz,
            "min_speed": self.min_speed,
            "accel_psd": self.accel_psd,
            "gravity": self.gravity,
            "axle_delay": self.axle_delay,
            "notch_hz": list(self.notch_hz),
            "engine_lines": self.engine_lines,
            "gps_latency": self.gps_latency,
            "longitudinal": self.longitudinal,
        }


@dataclass(frozen=True)
class SynthesisTruth:
    """What :func:`synthesize_raw` put into a session (for checking a preprocessing).

    Attributes
    ----------
    t_move : float
        Session time of the simulation's ``t = 0``, s (the vehicle reaches ``x_start`` at
        full speed then).
    t_stand : tuple of float
        Session times the vehicle stands still, s.
    x_stop : float
        Front axle position while standing, m.
    runup_s : float
        Duration of the smooth acceleration from rest to the run's speed, s.
    tilt_deg : dict
        Role -> angle between the sensor's z axis and the vertical, degrees.
    rotation : dict
        Role -> sensor-to-world rotation matrix, shape (3, 3).
    engine_hz : float
    engine : dict
        Role -> ``(amplitude m/s^2, phase rad)`` of the vertical engine line
        ``A sin(2 pi f t + phase)`` (t the session time).
    noise_rms : dict
        Role -> sensor noise standard deviation per axis, m/s^2.
    gps_sigma : float
        GPS position error per horizontal axis, m.
    speed_sigma : float or None
    timeline : dict
        ``t`` (session time, s), ``x1`` (front axle, m) on the synthesis grid.
    """

    t_move: float
    t_stand: tuple[float, float]
    x_stop: float
    runup_s: float
    tilt_deg: dict[str, float]
    rotation: dict[str, np.ndarray]
    engine_hz: float
    engine: dict[str, tuple[float, float]]
    noise_rms: dict[str, float]
    gps_sigma: float
    speed_sigma: float | None
    timeline: dict[str, np.ndarray] = field(repr=False)

    def to_dict(self) -> dict[str, Any]:
        """JSON-able summary (without the timeline)."""
        return {
            "t_move": self.t_move,
            "t_stand": list(self.t_stand),
            "x_stop": self.x_stop,
            "runup_s": self.runup_s,
            "tilt_deg": dict(self.tilt_deg),
            "rotation": {k: np.asarray(v).tolist() for k, v in self.rotation.items()},
            "engine_hz": self.engine_hz,
            "engine": {k: {"amplitude": a, "phase_rad": p} for k, (a, p) in self.engine.items()},
            "noise_rms": dict(self.noise_rms),
            "gps_sigma": self.gps_sigma,
            "speed_sigma": self.speed_sigma,
        }


@dataclass(frozen=True)
class RawSession:
    """A field session in memory.

    Attributes
    ----------
    sensors : dict
        Role (:data:`ROLES`) -> :class:`SensorLog`.
    gps : GpsLog
    vehicle : VehicleSpec
    bridge : BridgeSite
    options : PreprocessOptions
    bridge_acc : BridgeLog or None
    profiler : tuple of ndarray or None
        ``(x, elevation)``, m, a measured road profile (x from the bridge entrance).
    truth : SynthesisTruth or None
        Set by :func:`synthesize_raw`.
    source : str
        The session file.
    """

    sensors: dict[str, SensorLog]
    gps: GpsLog
    vehicle: VehicleSpec
    bridge: BridgeSite
    options: PreprocessOptions = field(default_factory=PreprocessOptions)
    bridge_acc: BridgeLog | None = None
    profiler: tuple[np.ndarray, np.ndarray] | None = None
    truth: SynthesisTruth | None = None
    source: str = ""

    def __post_init__(self):
        for role in ROLES:
            if role not in self.sensors:
                raise InputError("missing sensor", source=self.source or None, field=f"sensors.{role}")
