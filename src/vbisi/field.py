"""Raw field data -> runs: rotation, clocks, GPS -> axle positions (paper Sec. 6.2).

A field session is what a data logger gives: one tri-axial accelerometer per role (vehicle body
above each axle, each axle), each in its own tilted axes, at its own rate and start time, and a
GPS track, all on one shared clock (GPS time). This module turns such a session into runs that
:class:`vbisi.objective.Measurement` accepts (uniform time, axle positions, four vertical
accelerations), and goes the other way for testing: :func:`synthesize_raw` turns a simulated
crossing into raw logs with tilts, gravity, an engine line, noise, clocks and GPS error.

Pure core: NumPy arrays and frozen dataclasses in SI units (s, m, m/s^2; latitude and longitude
in degrees WGS84); no file access, printing or plotting. Files are read and written by
:mod:`vbisi.field_io`.

Processing chain (:func:`preprocess`)
-------------------------------------
1. **Clocks.** Each sensor's time stamps must increase strictly without gaps (a step of more
   than :data:`MAX_GAP_FACTOR` times the median step is a gap). All sensors are resampled onto
   one common clock at ``rate`` (Hz) over the span they all cover, starting at a multiple of
   ``1 / rate``: zero-phase Butterworth anti-alias low-pass (order 8, at ``0.4 rate``) when the
   sensor is faster than ``rate``, then a cubic interpolating spline (:func:`resample`).
2. **GPS -> distance.** Latitude and longitude (WGS84 ellipsoid) are projected onto the local
   east-north-up tangent plane at the bridge entrance (:func:`geodetic_to_enu`, exact
   ellipsoidal ECEF differences rotated into ENU). The along-track distance of the antenna is
   the projection onto the bridge axis (entrance -> exit), the cross-track distance the signed
   offset from it; the approach within the lead distance is assumed straight and collinear
   with the bridge (the cross-track residual is reported). Tangent-plane error at 1 km from
   the entrance: about (d/R)^2 relative, below 1 mm.
3. **Smoothing** (:func:`fit_track`): a penalised least-squares fit of the antenna's
   along-track position on a fine grid (step 0.02 s) to the fixes, to the GPS speed (where
   given, as a derivative observation) and to a white-acceleration prior (penalty
   ``integral a^2 dt / q``: the maximum a posteriori path of a constant-velocity Kalman model,
   i.e. what its RTS smoother gives, solved as one sparse system). The noise levels are
   estimated from the residuals (two passes).
4. **Stationary segment** (:func:`detect_stationary`), unless given: the longest stretch of
   at least 2 s where every sensor's rolling standard deviation of ``|a|`` is low (below
   three times its quietest level and below 0.5 m/s^2) and the smoothed GPS speed, averaged
   over the window, is below 0.3 m/s.
5. **Tilt** (:func:`tilt_rotation`): per sensor the rotation that maps the mean specific force
   in the stationary segment to ``(0, 0, g)`` (minimal rotation,
   :meth:`scipy.spatial.transform.Rotation.align_vectors`). The vertical acceleration is the
   rotated z component minus that mean's magnitude (gravity removal, which also absorbs the
   sensor's z bias); optionally each run's mean is removed as well (the paper's "average
   zeroing", ``demean``; off by default), and narrow lines can be notched out (``notch_hz``;
   none by default: an engine line is real vibration).
6. **Axle delays** (:func:`axle_delays`, ``axle_delay``): in each crossing the rear axle's
   acceleration is the front's delayed by the time the vehicle takes to cover the wheelbase;
   windowed cross-correlation measures that delay to a fraction of a millisecond, and the
   track is fitted again with ``s(t + tau) - s(t) = D`` as observations (the crossings of
   step 7 are found with the GPS-only track first, then again). GPS speed alone
   leaves centimetres of error in the distance covered between the two axles' passages of one
   point, which misaligns the two road estimates that identification compares.
7. **Crossings** (:func:`detect_crossings`): each stretch of continuous motion (speed above
   ``min_speed``) in which the front axle passes the entrance and the rear axle the exit, in
   either direction, cut from the front axle at ``-lead`` to the rear axle at
   ``length + lead`` (clipped to the stretch). Axle positions from the antenna:
   ``x1 = xi - gps_offset`` (antenna ahead of the front axle), ``x2 = x1 - D``, with ``xi`` the
   along-track distance from the entrance in the direction of travel (``length - s`` for a
   crossing from the exit side).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import scipy.signal
import scipy.sparse
import scipy.sparse.linalg
from scipy.interpolate import make_interp_spline
from scipy.spatial.transform import Rotation

from vbisi.errors import InputError
from vbisi.params import GRAVITY

__all__ = [
    "CHANNELS",
    "ROLES",
    "AxleDelays",
    "BridgeFrequency",
    "BridgeLog",
    "BridgeSite",
    "CrossingWindow",
    "FieldRun",
    "GpsLog",
    "PreprocessOptions",
    "PreprocessResult",
    "RawSession",
    "SensorLog",
    "SynthesisTruth",
    "TrackFit",
    "VehicleSpec",
    "axle_delays",
    "bridge_frequency",
    "bridge_midspan_acceleration",
    "check_clock",
    "common_clock",
    "detect_crossings",
    "detect_stationary",
    "ecef_to_geodetic",
    "enu_to_geodetic",
    "fit_track",
    "free_vibration_segment",
    "geodetic_to_ecef",
    "geodetic_to_enu",
    "preprocess",
    "resample",
    "synthesize_raw",
    "tilt_angles",
    "tilt_rotation",
    "truth_on_clock",
]

#: Sensor roles of a session, in the order of the run channels.
ROLES = ("body_front", "body_rear", "axle_front", "axle_rear")
#: Run channels (INTERFACE.md) measured by each role.
CHANNELS = ("acc_s1", "acc_s2", "acc_u1", "acc_u2")

#: A time step larger than this factor times the median step is a gap (sensors).
MAX_GAP_FACTOR = 2.5
#: GPS: a gap is a step larger than this factor times the median step and larger than 1 s.
GPS_GAP_FACTOR = 5.0

WGS84_A = 6378137.0
"""WGS84 semi-major axis, m."""
WGS84_F = 1.0 / 298.257223563
"""WGS84 flattening."""
WGS84_E2 = WGS84_F * (2.0 - WGS84_F)
"""WGS84 first eccentricity squared."""


# ---------------------------------------------------------------------------------------------
# Geodesy (WGS84)
# ---------------------------------------------------------------------------------------------


def geodetic_to_ecef(lat: np.ndarray, lon: np.ndarray, h: np.ndarray | float = 0.0) -> np.ndarray:
    """Earth-centred, Earth-fixed coordinates of geodetic points (WGS84).

    Parameters
    ----------
    lat, lon : ndarray, shape (n,)
        Geodetic latitude and longitude, degrees.
    h : float or ndarray, shape (n,)
        Ellipsoidal height, m.

    Returns
    -------
    ndarray, shape (n, 3)
        ECEF x, y, z, m.
    """
    phi = np.radians(np.asarray(lat, dtype=float))
    lam = np.radians(np.asarray(lon, dtype=float))
    h = np.asarray(h, dtype=float)
    n = WGS84_A / np.sqrt(1.0 - WGS84_E2 * np.sin(phi) ** 2)
    return np.stack(
        [
            (n + h) * np.cos(phi) * np.cos(lam),
            (n + h) * np.cos(phi) * np.sin(lam),
            (n * (1.0 - WGS84_E2) + h) * np.sin(phi),
        ],
        axis=-1,
    )


def ecef_to_geodetic(xyz: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Geodetic latitude, longitude (degrees) and height (m) of ECEF points (WGS84).

    Parameters
    ----------
    xyz : ndarray, shape (n, 3)
        ECEF coordinates, m.

    Returns
    -------
    lat, lon, h : ndarray, shape (n,)

    Notes
    -----
    Fixed-point iteration on the latitude (converges to 1e-12 rad in a few steps away from
    the poles, which is all field data needs).
    """
    xyz = np.atleast_2d(np.asarray(xyz, dtype=float))
    x, y, z = xyz[:, 0], xyz[:, 1], xyz[:, 2]
    p = np.hypot(x, y)
    lam = np.arctan2(y, x)
    phi = np.arctan2(z, p * (1.0 - WGS84_E2))
    for _ in range(10):
        n = WGS84_A / np.sqrt(1.0 - WGS84_E2 * np.sin(phi) ** 2)
        h = p / np.cos(phi) - n
        phi_new = np.arctan2(z, p * (1.0 - WGS84_E2 * n / (n + h)))
        if np.max(np.abs(phi_new - phi)) < 1e-14:
            phi = phi_new
            break
        phi = phi_new
    n = WGS84_A / np.sqrt(1.0 - WGS84_E2 * np.sin(phi) ** 2)
    h = p / np.cos(phi) - n
    return np.degrees(phi), np.degrees(lam), h


def _enu_matrix(lat0: float, lon0: float) -> np.ndarray:
    phi, lam = math.radians(lat0), math.radians(lon0)
    return np.array(
        [
            [-math.sin(lam), math.cos(lam), 0.0],
            [-math.sin(phi) * math.cos(lam), -math.sin(phi) * math.sin(lam), math.cos(phi)],
            [math.cos(phi) * math.cos(lam), math.cos(phi) * math.sin(lam), math.sin(phi)],
        ]
    )


def geodetic_to_enu(
    lat: np.ndarray,
    lon: np.ndarray,
    lat0: float,
    lon0: float,
    h: np.ndarray | float = 0.0,
    h0: float = 0.0,
) -> np.ndarray:
    """East, north, up coordinates (m) in the tangent plane at ``(lat0, lon0, h0)``.

    Parameters
    ----------
    lat, lon : ndarray, shape (n,)
        Degrees, WGS84.
    lat0, lon0 : float
        Origin, degrees.
    h, h0 : float or ndarray
        Ellipsoidal heights of the points and of the origin, m.

    Returns
    -------
    ndarray, shape (n, 3)

    Examples
    --------
    >>> enu = geodetic_to_enu(np.array([36.0]), np.array([140.001]), 36.0, 140.0)
    >>> round(float(enu[0, 0]), 2), round(float(enu[0, 1]), 2)
    (90.16, 0.0)
    """
    d = geodetic_to_ecef(lat, lon, h) - geodetic_to_ecef(np.array(lat0), np.array(lon0), h0)
    return d @ _enu_matrix(lat0, lon0).T


def enu_to_geodetic(
    enu: np.ndarray, lat0: float, lon0: float, h0: float = 0.0
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Inverse of :func:`geodetic_to_enu`: degrees latitude, longitude and height (m).

    Parameters
    ----------
    enu : ndarray, shape (n, 3)
        East, north, up, m.
    lat0, lon0, h0 : float
        Tangent-plane origin (degrees, degrees, m).
    """
    enu = np.atleast_2d(np.asarray(enu, dtype=float))
    origin = geodetic_to_ecef(np.array(lat0), np.array(lon0), h0)
    return ecef_to_geodetic(origin + enu @ _enu_matrix(lat0, lon0))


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


def _finite_columns(columns: dict[str, np.ndarray], source: str | None, n: int) -> None:
    for name, arr in columns.items():
        if arr.shape[0] != n:
            raise InputError(f"has {arr.shape[0]} rows, t has {n}", source=source, field=name)
        bad = ~np.isfinite(arr)
        if bad.any():
            row = int(np.argmax(bad.reshape(n, -1).any(axis=1))) + 1
            raise InputError(f"NaN or infinite value at data row {row}", source=source, field=name)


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
        if not math.isfinite(self.gps_offset):
            raise InputError("must be finite", field="vehicle.gps_offset")


@dataclass(frozen=True)
class PreprocessOptions:
    """The ``[preprocess]`` table (INTERFACE.md; all optional).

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

    def __post_init__(self):
        for name in ("rate", "min_speed", "accel_psd", "gravity"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                raise InputError(f"must be > 0, got {v!r}", field=f"preprocess.{name}")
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


# ---------------------------------------------------------------------------------------------
# Clocks and resampling
# ---------------------------------------------------------------------------------------------


def common_clock(logs: list[SensorLog], rate: float) -> np.ndarray:
    """The common clock over the span every sensor covers.

    Parameters
    ----------
    logs : list of SensorLog
    rate : float
        Hz.

    Returns
    -------
    ndarray, shape (m,)
        ``k / rate`` for every integer ``k`` inside the common span, s.
    """
    lo = max(float(log.t[0]) for log in logs)
    hi = min(float(log.t[-1]) for log in logs)
    if hi - lo < 10.0 / rate:
        spans = ", ".join(f"{log.source or '?'} {log.t[0]:.3f}..{log.t[-1]:.3f} s" for log in logs)
        raise InputError(f"the sensors' records do not overlap in time ({spans})", field="t")
    k0, k1 = math.ceil(lo * rate - 1e-9), math.floor(hi * rate + 1e-9)
    return np.arange(k0, k1 + 1) / rate


def resample(
    t: np.ndarray,
    values: np.ndarray,
    t_new: np.ndarray,
    *,
    rate: float | None = None,
    lowpass_hz: float | None = None,
) -> np.ndarray:
    """Anti-alias filter and resample a signal onto another clock.

    Parameters
    ----------
    t : ndarray, shape (n,)
        Sample times, s (strictly increasing, about uniform).
    values : ndarray, shape (n, ...)
        Signal, time on axis 0.
    t_new : ndarray, shape (m,)
        New sample times, s, inside ``[t[0], t[-1]]``.
    rate : float, optional
        Sample rate of ``t_new``, Hz; when it is below the source's, a zero-phase Butterworth
        low-pass (order 8, forward-backward) at ``0.4 rate`` is applied first.
    lowpass_hz : float, optional
        Extra low-pass cut-off, Hz.

    Returns
    -------
    ndarray, shape (m, ...)

    Notes
    -----
    Interpolation is by a cubic interpolating spline (error ~ (2 pi f / fs)^4 / 384 of the
    amplitude at frequency f: 1e-4 for 13 Hz sampled at 200 Hz).
    """
    t = np.asarray(t, dtype=float)
    x = np.asarray(values, dtype=float)
    fs = 1.0 / float(np.median(np.diff(t)))
    cutoffs = []
    if rate is not None and rate < fs:
        cutoffs.append(0.4 * rate)
    if lowpass_hz is not None and lowpass_hz < 0.5 * fs:
        cutoffs.append(lowpass_hz)
    if cutoffs:
        sos = scipy.signal.butter(8, min(cutoffs), fs=fs, output="sos")
        x = scipy.signal.sosfiltfilt(sos, x, axis=0)
    spline = make_interp_spline(t, x, k=3, axis=0)
    return np.asarray(spline(np.clip(t_new, t[0], t[-1])))


def _rolling_std(x: np.ndarray, n: int) -> np.ndarray:
    """Centred rolling standard deviation over ``n`` samples (shorter at the ends)."""
    x = np.asarray(x, dtype=float)
    x = x - np.median(x)
    m = x.size
    c1 = np.concatenate([[0.0], np.cumsum(x)])
    c2 = np.concatenate([[0.0], np.cumsum(x * x)])
    i = np.arange(m)
    lo = np.clip(i - n // 2, 0, m)
    hi = np.clip(lo + n, 0, m)
    cnt = np.maximum(hi - lo, 1)
    mean = (c1[hi] - c1[lo]) / cnt
    var = (c2[hi] - c2[lo]) / cnt - mean * mean
    return np.sqrt(np.maximum(var, 0.0))


def _runs(mask: np.ndarray) -> list[tuple[int, int]]:
    """Half-open index ranges ``[a, b)`` where ``mask`` is true."""
    m = np.concatenate([[False], np.asarray(mask, dtype=bool), [False]])
    d = np.diff(m.astype(np.int8))
    return list(zip(np.flatnonzero(d == 1).tolist(), np.flatnonzero(d == -1).tolist(), strict=True))


# ---------------------------------------------------------------------------------------------
# Stationary segment and tilt
# ---------------------------------------------------------------------------------------------


def detect_stationary(
    t: np.ndarray,
    norms: np.ndarray,
    speed: np.ndarray | None = None,
    *,
    window_s: float = 1.0,
    min_duration_s: float = 2.0,
    max_speed: float = 0.3,
    max_std: float = 0.5,
    factor: float = 3.0,
) -> tuple[int, int]:
    """The longest stretch where the vehicle stands still.

    Parameters
    ----------
    t : ndarray, shape (m,)
        Common clock, s (uniform).
    norms : ndarray, shape (m, n_sensors)
        ``|a|`` of each sensor, m/s^2.
    speed : ndarray, shape (m,), optional
        Smoothed GPS speed, m/s, averaged over the window (NaN where unknown: there only the
        accelerations decide).
    window_s : float
        Rolling window of the standard deviation, s.
    min_duration_s : float
        Shortest acceptable segment, s.
    max_speed : float
        m/s.
    max_std : float
        Absolute cap on the rolling standard deviation of ``|a|``, m/s^2.
    factor : float
        A sensor is quiet below ``factor`` times its quietest level (its 2nd percentile).

    Returns
    -------
    (i0, i1) : tuple of int
        Half-open index range into ``t``.

    Raises
    ------
    InputError
        If no such stretch exists.
    """
    t = np.asarray(t, dtype=float)
    norms = np.atleast_2d(np.asarray(norms, dtype=float).T).T
    dt = float(t[1] - t[0])
    n = max(3, round(window_s / dt))
    quiet = np.ones(t.size, dtype=bool)
    for j in range(norms.shape[1]):
        s = _rolling_std(norms[:, j], n)
        level = float(np.percentile(s, 2.0))
        quiet &= s <= min(max(factor * level, 0.005), max_std)
    if speed is not None:
        sp = np.asarray(speed, dtype=float)
        unknown = ~np.isfinite(sp)
        c = np.concatenate([[0.0], np.cumsum(np.where(unknown, 0.0, sp))])
        i = np.arange(sp.size)
        lo = np.clip(i - n // 2, 0, sp.size)
        hi = np.clip(lo + n, 0, sp.size)
        mean = (c[hi] - c[lo]) / np.maximum(hi - lo, 1)
        quiet &= unknown | (np.abs(mean) <= max_speed)
    best = (0, 0)
    for a, b in _runs(quiet):
        a2, b2 = a + n // 2, b - n // 2  # keep clear of the window's reach
        if b2 - a2 > best[1] - best[0]:
            best = (a2, b2)
    if (best[1] - best[0]) * dt < min_duration_s:
        raise InputError(
            f"no stationary segment found: the vehicle never stands still for {min_duration_s:g} s "
            "with low vibration and GPS speed (give [preprocess] stationary = [t0, t1])",
            field="preprocess.stationary",
        )
    return best


def tilt_rotation(f_mean: np.ndarray) -> Rotation:
    """The minimal rotation mapping a sensor's mean specific force at rest to the vertical.

    Parameters
    ----------
    f_mean : ndarray, shape (3,)
        Mean specific force in the sensor's axes while standing still, m/s^2.

    Returns
    -------
    scipy.spatial.transform.Rotation
        Sensor -> level axes: ``R.apply(f_mean)`` is ``(0, 0, |f_mean|)``. The heading about
        the vertical is not observable from gravity and left as the sensor's.

    Examples
    --------
    >>> r = tilt_rotation(np.array([0.0, np.sin(0.05), np.cos(0.05)]) * 9.81)
    >>> (np.round(r.apply([0.0, np.sin(0.05), np.cos(0.05)]), 12) + 0.0).tolist()
    [0.0, 0.0, 1.0]
    """
    f = np.asarray(f_mean, dtype=float)
    rot, _ = Rotation.align_vectors(np.array([[0.0, 0.0, 1.0]]), f[None, :] / np.linalg.norm(f))
    return rot


def tilt_angles(f_mean: np.ndarray) -> dict[str, float]:
    """Tilt of a sensor from its mean specific force at rest, degrees.

    Returns
    -------
    dict
        ``tilt_deg`` (angle between the sensor's z axis and the vertical), ``roll_deg``
        (about the sensor's x axis), ``pitch_deg`` (about its y axis).
    """
    fx, fy, fz = (float(v) for v in f_mean)
    g = math.sqrt(fx * fx + fy * fy + fz * fz)
    return {
        "tilt_deg": math.degrees(math.acos(max(-1.0, min(1.0, fz / g)))),
        "roll_deg": math.degrees(math.atan2(fy, fz)),
        "pitch_deg": math.degrees(math.atan2(-fx, math.hypot(fy, fz))),
    }


# ---------------------------------------------------------------------------------------------
# GPS track
# ---------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class TrackFit:
    """The smoothed along-track motion of the GPS antenna.

    Attributes
    ----------
    t : ndarray, shape (N,)
        Fine grid, s.
    s : ndarray, shape (N,)
        Along-track position of the antenna from the bridge entrance, m.
    along : ndarray, shape (n_fix,)
        Raw along-track position of each fix, m.
    cross : ndarray, shape (n_fix,)
        Signed cross-track offset of each fix from the bridge axis (left +), m.
    residual : ndarray, shape (n_fix,)
        ``along`` minus the fit at the fix times, m.
    sigma_position : float
        Estimated along-track error of a fix (robust standard deviation), m.
    sigma_speed : float or None
        Estimated speed error, m/s (None without speed).
    """

    t: np.ndarray
    s: np.ndarray
    along: np.ndarray
    cross: np.ndarray
    residual: np.ndarray
    sigma_position: float
    sigma_speed: float | None

    def _spline(self):
        return make_interp_spline(self.t, self.s, k=3)

    def position_at(self, t: np.ndarray) -> np.ndarray:
        """Along-track position at times ``t`` (s), m; NaN outside the GPS record."""
        t = np.asarray(t, dtype=float)
        out = np.asarray(self._spline()(t))
        return np.where((t >= self.t[0]) & (t <= self.t[-1]), out, np.nan)

    def speed_at(self, t: np.ndarray) -> np.ndarray:
        """Along-track velocity at times ``t`` (s), m/s; NaN outside the GPS record."""
        t = np.asarray(t, dtype=float)
        out = np.asarray(self._spline().derivative()(t))
        return np.where((t >= self.t[0]) & (t <= self.t[-1]), out, np.nan)


def _robust_sigma(r: np.ndarray) -> float:
    r = np.asarray(r, dtype=float)
    return float(1.4826 * np.median(np.abs(r - np.median(r))))


def _interp_weights(tg, h, t):
    n = tg.size
    j = np.clip(np.floor((t - tg[0]) / h).astype(int), 0, n - 2)
    return j, (t - tg[j]) / h


def _solve_track(tg, h, t, s, v, w_s, w_v, accel_psd, delays=None):
    """Penalised least squares: fixes, (signed) speeds, axle delays, white-acceleration prior."""
    n = tg.size
    rows, cols, vals, rhs = [], [], [], []
    r = 0
    # position fixes: linear interpolation between grid nodes
    j = np.clip(np.floor((t - tg[0]) / h).astype(int), 0, n - 2)
    w = (t - tg[j]) / h
    k = np.arange(t.size)
    rows += [k, k]
    cols += [j, j + 1]
    vals += [(1 - w) * w_s, w * w_s]
    rhs.append(s * w_s)
    r = t.size
    if v is not None:
        # node velocities by central differences, interpolated linearly
        jj = np.clip(j, 1, n - 3)
        ww = np.clip((t - tg[jj]) / h, 0.0, 1.0)
        kk = r + np.arange(t.size)
        c = w_v / (2 * h)
        rows += [kk, kk, kk, kk]
        cols += [jj - 1, jj + 1, jj, jj + 2]
        vals += [-(1 - ww) * c, (1 - ww) * c, -ww * c, ww * c]
        rhs.append(v * w_v)
        r += t.size
    if delays is not None and delays.t.size:
        # s(t + tau) - s(t) = distance (the wheelbase, signed by the travel direction)
        ja, wa = _interp_weights(tg, h, delays.t)
        jb, wb = _interp_weights(tg, h, delays.t + delays.tau)
        kk = r + np.arange(delays.t.size)
        c = 1.0 / delays.sigma
        rows += [kk, kk, kk, kk]
        cols += [jb, jb + 1, ja, ja + 1]
        vals += [(1 - wb) * c, wb * c, -(1 - wa) * c, -wa * c]
        rhs.append(delays.distance * c)
        r += delays.t.size
    # prior: (x_{j+1} - 2 x_j + x_{j-1}) / h^2 * sqrt(h / q)
    m = np.arange(1, n - 1)
    kp = r + np.arange(m.size)
    c = math.sqrt(h / accel_psd) / h**2
    rows += [kp, kp, kp]
    cols += [m - 1, m, m + 1]
    vals += [np.full(m.size, c), np.full(m.size, -2 * c), np.full(m.size, c)]
    rhs.append(np.zeros(m.size))
    r += m.size
    A = scipy.sparse.csr_matrix(
        (np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))), shape=(r, n)
    )
    b = np.concatenate(rhs)
    # Pin the free constant weakly (the fixes already do; this keeps the system regular).
    N = (A.T @ A + 1e-12 * scipy.sparse.identity(n)).tocsc()
    return scipy.sparse.linalg.spsolve(N, A.T @ b)


def fit_track(
    gps: GpsLog,
    bridge: BridgeSite,
    *,
    step: float = 0.02,
    accel_psd: float = 0.05,
    delays: AxleDelays | None = None,
) -> TrackFit:
    """Along-track antenna motion from the GPS fixes (and speed, where given).

    Parameters
    ----------
    gps : GpsLog
    bridge : BridgeSite
        Its entrance is the origin, its axis (entrance -> exit) the direction of ``s``.
    step : float
        Grid step of the fit, s.
    accel_psd : float
        White-acceleration spectral density ``q`` of the prior, m^2/s^3.
    delays : AxleDelays, optional
        Axle-delay observations (:func:`axle_delays`): ``s(t + tau) - s(t) = distance``.

    Returns
    -------
    TrackFit

    Notes
    -----
    Minimises ``sum ((s_i - s(t_i)) / sigma_s)^2 + sum ((v_i - s'(t_i)) / sigma_v)^2
    + integral s''(t)^2 dt / q`` over ``s`` on the grid (linear interpolation for the fixes,
    central differences for the speed): the MAP estimate of a constant-velocity Kalman model,
    i.e. its RTS-smoothed mean, solved as one sparse banded system. GPS speed is a magnitude:
    its sign is taken from a position-only fit where that moves faster than 0.5 m/s; slower
    epochs enter as an along-track speed of 0 with standard deviation ``hypot(sigma_v, speed)``.
    ``sigma_s`` and ``sigma_v`` are the residuals' robust standard deviations of a first fit.

    Axle delays, where given, tie the distance travelled in each delay to the wheelbase: GPS
    speed alone leaves the distance between the times the two axles pass one point uncertain by
    centimetres, which misaligns the two road estimates of identification.
    """
    lat0, lon0 = bridge.start
    enu = geodetic_to_enu(gps.lat, gps.lon, lat0, lon0)[:, :2]
    axis = bridge.axis_enu()
    axis = axis / np.linalg.norm(axis)
    along = enu @ axis
    cross = axis[0] * enu[:, 1] - axis[1] * enu[:, 0]
    t = gps.t
    n = math.ceil((t[-1] - t[0]) / step - 1e-9) + 1
    n = max(n, 4)
    tg = t[0] + step * np.arange(n)
    tg[-1] = max(tg[-1], t[-1])
    sig_s, sig_v = 3.0, 0.3
    x = _solve_track(tg, step, t, along, None, np.full(t.size, 1 / sig_s), None, accel_psd)
    sigma_speed = None
    if gps.speed is not None:
        v_pos = np.interp(t, tg[1:-1], (x[2:] - x[:-2]) / (2 * step))
        sign = np.where(np.abs(v_pos) >= 0.5, np.sign(v_pos), 0.0)
        v_obs = sign * gps.speed
        for _ in range(2):
            sd = np.where(sign != 0, sig_v, np.hypot(sig_v, gps.speed))
            x = _solve_track(tg, step, t, along, v_obs, np.full(t.size, 1 / sig_s), 1 / sd, accel_psd, delays)
            res = along - np.interp(t, tg, x)
            vfit = np.interp(t, tg[1:-1], (x[2:] - x[:-2]) / (2 * step))
            sig_s = max(_robust_sigma(res), 0.05)
            moving = sign != 0
            sig_v = max(_robust_sigma((v_obs - vfit)[moving]) if moving.sum() > 5 else 0.1, 0.005)
        sigma_speed = sig_v
    else:
        for _ in range(2):
            res = along - np.interp(t, tg, x)
            sig_s = max(_robust_sigma(res), 0.05)
            x = _solve_track(tg, step, t, along, None, np.full(t.size, 1 / sig_s), None, accel_psd, delays)
    res = along - np.interp(t, tg, x)
    return TrackFit(tg, x, along, cross, res, _robust_sigma(res), sigma_speed)


@dataclass(frozen=True)
class AxleDelays:
    """Times for the rear axle to reach where the front axle was.

    Attributes
    ----------
    t : ndarray, shape (k,)
        Session time of the front axle's passage (window centre), s.
    tau : ndarray, shape (k,)
        Delay, s.
    distance : ndarray, shape (k,)
        Signed along-track distance the antenna covers in ``tau`` (``+-D``), m.
    sigma : ndarray, shape (k,)
        Standard deviation given to each observation, m.
    corr : ndarray, shape (k,)
        Peak normalised cross-correlation.
    """

    t: np.ndarray
    tau: np.ndarray
    distance: np.ndarray
    sigma: np.ndarray
    corr: np.ndarray

    @staticmethod
    def concatenate(parts: list[AxleDelays]) -> AxleDelays:
        """One set from several."""
        if not parts:
            e = np.zeros(0)
            return AxleDelays(e, e, e, e, e)
        return AxleDelays(
            *(
                np.concatenate([getattr(p, k) for p in parts])
                for k in ("t", "tau", "distance", "sigma", "corr")
            )
        )


def axle_delays(
    t: np.ndarray,
    a_front: np.ndarray,
    a_rear: np.ndarray,
    speed: np.ndarray,
    wheelbase: float,
    *,
    direction: int = 1,
    window_s: float = 1.0,
    step_s: float = 0.1,
    band: tuple[float, float] = (1.0, 40.0),
    search: float = 0.15,
    min_corr: float = 0.6,
    sigma: float = 0.01,
    min_speed: float = 1.0,
) -> AxleDelays:
    """Axle delays by windowed cross-correlation of the two axle accelerations.

    The rear axle rolls over the road the front axle rolled over ``tau = D / v`` earlier, so
    its acceleration is the front's, delayed (exactly so for equal axles on a rigid road;
    nearly so otherwise).

    Parameters
    ----------
    t : ndarray, shape (m,)
        Uniform clock, s.
    a_front, a_rear : ndarray, shape (m,)
        Vertical accelerations of the front and rear axle, m/s^2.
    speed : ndarray, shape (m,)
        Approximate speed (GPS), m/s: the search is ``D / |v| (1 +- search)``.
    wheelbase : float
        m.
    direction : {1, -1}
        Sign of the antenna's along-track motion.
    window_s, step_s : float
        Correlation window of the front axle's signal and the step between windows, s.
    band : tuple of float
        Zero-phase band-pass applied first, Hz.
    search : float
        Relative half-width of the delay search.
    min_corr : float
        Windows whose peak normalised correlation is lower are dropped.
    sigma : float
        Standard deviation of each observation, m (the windows overlap, so it is kept
        above the scatter of single delays).
    min_speed : float
        m/s.

    Returns
    -------
    AxleDelays
        Sub-sample delays (parabolic interpolation of the correlation peak).
    """
    t = np.asarray(t, dtype=float)
    dt = float(t[1] - t[0])
    fs = 1.0 / dt
    sos = scipy.signal.butter(4, [band[0], min(band[1], 0.45 * fs)], "bandpass", fs=fs, output="sos")
    f = scipy.signal.sosfiltfilt(sos, np.asarray(a_front, dtype=float))
    r = scipy.signal.sosfiltfilt(sos, np.asarray(a_rear, dtype=float))
    nw = max(8, round(window_s * fs))
    out_t, out_tau, out_c = [], [], []
    for c in range(nw // 2, t.size - nw // 2, max(1, round(step_s * fs))):
        v = abs(float(speed[c]))
        if not (np.isfinite(v) and v >= min_speed):
            continue
        lag0 = wheelbase / v * fs
        lo, hi = math.floor((1 - search) * lag0), math.ceil((1 + search) * lag0)
        i0, i1 = c - nw // 2, c - nw // 2 + nw
        if i1 + hi + 1 > t.size:
            break
        seg = f[i0:i1]
        win = np.lib.stride_tricks.sliding_window_view(r[i0 + lo : i1 + hi + 1], nw)
        den = np.linalg.norm(seg) * np.linalg.norm(win, axis=1)
        cc = (win @ seg) / np.maximum(den, 1e-300)
        k = int(np.argmax(cc))
        if not 0 < k < cc.size - 1 or cc[k] < min_corr:
            continue
        y0, y1, y2 = cc[k - 1 : k + 2]
        d = y0 - 2 * y1 + y2
        frac = 0.5 * (y0 - y2) / d if d < 0 else 0.0
        out_t.append(t[i0] + 0.5 * (nw - 1) * dt)
        out_tau.append((lo + k + frac) * dt)
        out_c.append(cc[k])
    n = len(out_t)
    return AxleDelays(
        np.asarray(out_t),
        np.asarray(out_tau),
        np.full(n, direction * wheelbase),
        np.full(n, sigma),
        np.asarray(out_c),
    )


# ---------------------------------------------------------------------------------------------
# Crossings
# ---------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class CrossingWindow:
    """Where one crossing lies on the common clock.

    Attributes
    ----------
    i0, i1 : int
        Half-open cut ``[i0, i1)``.
    i_enter : int
        First sample with the front axle on the bridge.
    i_exit : int
        First sample with the rear axle past the exit.
    direction : int
        +1 entrance -> exit, -1 exit -> entrance.
    """

    i0: int
    i1: int
    i_enter: int
    i_exit: int
    direction: int


def axle_positions(
    s: np.ndarray, *, direction: int, length: float, gps_offset: float, wheelbase: float
) -> np.ndarray:
    """Front and rear axle positions from the antenna's along-track position.

    Parameters
    ----------
    s : ndarray, shape (n,)
        Antenna along-track position from the entrance, m.
    direction : {1, -1}
        Travel direction (-1: from the exit, so x runs from the exit).
    length, gps_offset, wheelbase : float
        m.

    Returns
    -------
    ndarray, shape (n, 2)
        ``x1, x2`` in m, from the bridge end the vehicle enters by.
    """
    xi = s if direction > 0 else length - s
    x1 = xi - gps_offset
    return np.column_stack([x1, x1 - wheelbase])


def detect_crossings(
    s: np.ndarray,
    v: np.ndarray,
    *,
    length: float,
    wheelbase: float,
    gps_offset: float = 0.0,
    lead: float = 10.0,
    min_speed: float = 1.0,
) -> list[CrossingWindow]:
    """Complete crossings in a smoothed track.

    Parameters
    ----------
    s, v : ndarray, shape (m,)
        Antenna along-track position (m) and velocity (m/s) on the common clock (NaN where
        the GPS does not cover).
    length, wheelbase, gps_offset, lead : float
        m.
    min_speed : float
        m/s.

    Returns
    -------
    list of CrossingWindow
        In time order.
    """
    out = []
    for d in (1, -1):
        x = axle_positions(s, direction=d, length=length, gps_offset=gps_offset, wheelbase=wheelbase)
        moving = np.nan_to_num(d * v, nan=0.0) > min_speed
        for a, b in _runs(moving):
            x1, x2 = x[a:b, 0], x[a:b, 1]
            if not (x1[0] < 0 and x2[-1] >= length):
                continue
            i_enter = a + int(np.argmax(x1 >= 0))
            i_exit = a + int(np.argmax(x2 >= length))
            i0 = a + int(np.argmax(x1 >= -lead)) if x1[0] < -lead else a
            i1 = a + int(np.argmax(x2 > length + lead)) if x2[-1] > length + lead else b
            out.append(CrossingWindow(i0, i1, i_enter, i_exit, d))
    return sorted(out, key=lambda w: w.i0)


# ---------------------------------------------------------------------------------------------
# Preprocessing
# ---------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class FieldRun:
    """One crossing, preprocessed: the columns of a run.csv.

    Attributes
    ----------
    t : ndarray, shape (n,)
        Time from the start of the cut, s (uniform at the common rate).
    x : ndarray, shape (n, 2)
        Front and rear axle positions, m (bridge entrance of this direction at 0).
    acc : ndarray, shape (n, 4)
        Vertical accelerations ``acc_s1, acc_s2, acc_u1, acc_u2``, m/s^2, gravity removed.
    speed : ndarray, shape (n,)
        Smoothed speed, m/s.
    t_start : float
        Session time of ``t = 0``, s.
    t_enter, t_exit : float
        Session times of the front axle entering and the rear axle leaving, s.
    direction : int
        +1 entrance -> exit, -1 exit -> entrance.
    cross_track_rms : float
        RMS cross-track offset of the fixes in the cut, m.
    """

    t: np.ndarray
    x: np.ndarray
    acc: np.ndarray
    speed: np.ndarray
    t_start: float
    t_enter: float
    t_exit: float
    direction: int
    cross_track_rms: float

    def columns(self) -> dict[str, np.ndarray]:
        """The run.csv columns (INTERFACE.md, without truth), plus ``speed``."""
        cols = {"t": self.t, "x1": self.x[:, 0], "x2": self.x[:, 1]}
        cols.update({name: self.acc[:, i] for i, name in enumerate(CHANNELS)})
        cols["speed"] = self.speed
        return cols

    def summary(self) -> dict[str, Any]:
        """What summary.json says about this crossing."""
        return {
            "direction": "entrance->exit" if self.direction > 0 else "exit->entrance",
            "t_start": self.t_start,
            "t_end": self.t_start + float(self.t[-1]),
            "t_enter": self.t_enter,
            "t_exit": self.t_exit,
            "duration_s": float(self.t[-1]),
            "samples": int(self.t.size),
            "x1_range": [float(self.x[0, 0]), float(self.x[-1, 0])],
            "x2_range": [float(self.x[0, 1]), float(self.x[-1, 1])],
            "speed_mean": float(np.mean(self.speed)),
            "speed_min": float(np.min(self.speed)),
            "speed_max": float(np.max(self.speed)),
            "cross_track_rms_m": self.cross_track_rms,
        }


@dataclass(frozen=True)
class PreprocessResult:
    """Outcome of :func:`preprocess`.

    Attributes
    ----------
    runs : list of FieldRun
    stationary : tuple of float
        Session times of the stationary segment used, s.
    stationary_detected : bool
    sensors : dict
        Role -> rate (Hz), samples, span, tilt angles, measured gravity (m/s^2), rotation
        vector (deg).
    gps : dict
        Fixes, rate, speed given, fit residuals.
    track : TrackFit
    t_clock : tuple of float
        First and last time of the common clock, s.
    rate : float
        Hz.
    """

    runs: list[FieldRun]
    stationary: tuple[float, float]
    stationary_detected: bool
    sensors: dict[str, dict[str, Any]]
    gps: dict[str, Any]
    track: TrackFit
    t_clock: tuple[float, float]
    rate: float

    def summary(self) -> dict[str, Any]:
        """The summary.json document (without file names)."""
        return {
            "rate_hz": self.rate,
            "clock": list(self.t_clock),
            "stationary": {"t": list(self.stationary), "detected": self.stationary_detected},
            "sensors": self.sensors,
            "gps": self.gps,
            "crossings": [run.summary() for run in self.runs],
        }


def _never_reaches(track: TrackFit, length: float, source: str | None) -> InputError:
    a, c = track.along, track.cross
    near = (a >= -length) & (a <= 2 * length)
    lo, hi = float(a.min()), float(a.max())
    if hi < 0 or lo > length or not near.any():
        gap = -hi if hi < 0 else lo - length
        return InputError(
            f"the GPS track never reaches the bridge: along the bridge axis it covers "
            f"{lo:.1f}..{hi:.1f} m (bridge 0..{length:g} m), {gap:.1f} m short",
            source=source,
            field="lat",
        )
    off = float(np.median(np.abs(c[near])))
    if off > 25.0:
        return InputError(
            f"the GPS track never reaches the bridge: it passes {off:.0f} m beside it",
            source=source,
            field="lat",
        )
    return InputError(
        "no complete crossing: the vehicle never drives over the whole bridge without "
        "stopping (front axle before the entrance to rear axle past the exit)",
        source=source,
        field="speed",
    )


def preprocess(session: RawSession, options: PreprocessOptions | None = None) -> PreprocessResult:
    """Turn a raw session into runs (see the module notes for every step).

    Parameters
    ----------
    session : RawSession
    options : PreprocessOptions, optional
        Default: ``session.options``.

    Returns
    -------
    PreprocessResult

    Raises
    ------
    InputError
        Sensors that do not overlap, a sensor that does not read about ``g`` at rest, no
        stationary segment, a GPS track that never reaches the bridge, no complete crossing.
    """
    opts = session.options if options is None else options
    src = session.source or None
    logs = [session.sensors[r] for r in ROLES]
    try:
        t = common_clock(logs, opts.rate)
    except InputError as exc:
        raise InputError(exc.reason, source=src, field="sensors") from None
    acc = {
        r: resample(log.t, log.acc, t, rate=opts.rate, lowpass_hz=opts.lowpass_hz)
        for r, log in zip(ROLES, logs, strict=True)
    }
    track = fit_track(session.gps, session.bridge, accel_psd=opts.accel_psd)
    s, v = track.position_at(t), track.speed_at(t)

    if opts.stationary is None:
        norms = np.column_stack([np.linalg.norm(acc[r], axis=1) for r in ROLES])
        try:
            i0, i1 = detect_stationary(t, norms, v)
        except InputError as exc:
            raise InputError(exc.reason, source=src, field=exc.field) from None
        detected = True
    else:
        a, b = opts.stationary
        i0, i1 = int(np.searchsorted(t, a)), int(np.searchsorted(t, b, side="right"))
        if i1 - i0 < 10:
            raise InputError(
                f"[{a:g}, {b:g}] s lies outside the sensors' common record ({t[0]:.3f}..{t[-1]:.3f} s)",
                source=src,
                field="preprocess.stationary",
            )
        detected = False

    vertical = np.empty((t.size, 4))
    sensors: dict[str, dict[str, Any]] = {}
    for j, (r, log) in enumerate(zip(ROLES, logs, strict=True)):
        f_mean = acc[r][i0:i1].mean(axis=0)
        g_read = float(np.linalg.norm(f_mean))
        if not 0.8 * opts.gravity <= g_read <= 1.2 * opts.gravity:
            hint = " (are the values in g rather than m/s^2?)" if 0.8 <= g_read <= 1.2 else ""
            raise InputError(
                f"reads |a| = {g_read:.4g} m/s^2 while standing still "
                f"(t = {t[i0]:.2f}..{t[i1 - 1]:.2f} s), expected about g = {opts.gravity:g}{hint}",
                source=log.source or None,
                field="az",
            )
        rot = tilt_rotation(f_mean)
        vertical[:, j] = rot.apply(acc[r])[:, 2] - g_read
        sensors[r] = {
            "file": log.source,
            "rate_hz": log.rate,
            "samples": int(log.t.size),
            "t_first": float(log.t[0]),
            "t_last": float(log.t[-1]),
            "gravity_read": g_read,
            **tilt_angles(f_mean),
            "rotation_vector_deg": np.degrees(rot.as_rotvec()).tolist(),
        }

    for f0 in opts.notch_hz:
        b, a = scipy.signal.iirnotch(f0, 30.0, fs=opts.rate)
        vertical = scipy.signal.filtfilt(b, a, vertical, axis=0)
    veh, br = session.vehicle, session.bridge
    windows = detect_crossings(
        s,
        v,
        length=br.length,
        wheelbase=veh.D,
        gps_offset=veh.gps_offset,
        lead=opts.lead,
        min_speed=opts.min_speed,
    )
    if not windows:
        raise _never_reaches(track, br.length, session.gps.source or None)
    delays = AxleDelays.concatenate([])
    if opts.axle_delay:
        delays = AxleDelays.concatenate(
            [
                axle_delays(
                    t[w.i0 : w.i1],
                    vertical[w.i0 : w.i1, 2],
                    vertical[w.i0 : w.i1, 3],
                    v[w.i0 : w.i1],
                    veh.D,
                    direction=w.direction,
                    min_speed=opts.min_speed,
                )
                for w in windows
            ]
        )
        if delays.t.size >= 3:
            track = fit_track(session.gps, br, accel_psd=opts.accel_psd, delays=delays)
            s, v = track.position_at(t), track.speed_at(t)
            windows = detect_crossings(
                s,
                v,
                length=br.length,
                wheelbase=veh.D,
                gps_offset=veh.gps_offset,
                lead=opts.lead,
                min_speed=opts.min_speed,
            )
    runs = []
    for w in windows:
        sl = slice(w.i0, w.i1)
        x = axle_positions(
            s[sl],
            direction=w.direction,
            length=br.length,
            gps_offset=veh.gps_offset,
            wheelbase=veh.D,
        )
        a = vertical[sl].copy()
        if opts.demean:
            a -= a.mean(axis=0)
        in_cut = (session.gps.t >= t[w.i0]) & (session.gps.t <= t[w.i1 - 1])
        cross = track.cross[in_cut]
        runs.append(
            FieldRun(
                t=t[sl] - t[w.i0],
                x=x,
                acc=a,
                speed=np.abs(v[sl]),
                t_start=float(t[w.i0]),
                t_enter=float(t[w.i_enter]),
                t_exit=float(t[w.i_exit]),
                direction=w.direction,
                cross_track_rms=float(np.sqrt(np.mean(cross**2))) if cross.size else float("nan"),
            )
        )
    gps = session.gps
    gps_doc = {
        "file": gps.source,
        "fixes": int(gps.t.size),
        "rate_hz": gps.rate,
        "speed_given": gps.speed is not None,
        "fit_residual_rms_m": float(np.sqrt(np.mean(track.residual**2))),
        "sigma_position_m": track.sigma_position,
        "sigma_speed_mps": track.sigma_speed,
        "cross_track_rms_m": float(np.sqrt(np.mean(track.cross**2))),
        "bridge_chord_m": br.chord,
        "axle_delays": int(delays.t.size),
    }
    if delays.t.size:
        miss = track.position_at(delays.t + delays.tau) - track.position_at(delays.t)
        gps_doc["axle_delay_residual_rms_m"] = float(np.sqrt(np.nanmean((miss - delays.distance) ** 2)))
        gps_doc["axle_delay_correlation_median"] = float(np.median(delays.corr))
    return PreprocessResult(
        runs=runs,
        stationary=(float(t[i0]), float(t[i1 - 1])),
        stationary_detected=detected,
        sensors=sensors,
        gps=gps_doc,
        track=track,
        t_clock=(float(t[0]), float(t[-1])),
        rate=opts.rate,
    )


# ---------------------------------------------------------------------------------------------
# Bridge frequency from accelerations measured on the bridge (paper Sec. 6.1)
# ---------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class BridgeFrequency:
    """First bridge frequency from a free-vibration tail.

    Attributes
    ----------
    frequency_hz : float
        Peak of the free vibration's spectrum, Hz.
    natural_frequency_hz : float
        Undamped natural frequency ``frequency_hz / sqrt(1 - 2 zeta^2)`` (the spectrum of a
        free decay peaks there), Hz.
    half_power_width_hz : float
        Width of the peak at half its height, Hz.
    damping_ratio : float
        ``half_power_width_hz / (2 natural_frequency_hz)``.
    segment : tuple of float
        Times of the free-vibration segment used, s.
    f, psd : ndarray, shape (k,)
        Its spectrum: frequencies (Hz) and one-sided PSD ((m/s^2)^2/Hz).
    forced_frequency_hz : float or None
        Highest peak in the band of the forced part (before the segment), Hz.
    forced_segment : tuple of float or None
    f_forced, psd_forced : ndarray or None
    rate : float
        Sample rate, Hz.
    """

    frequency_hz: float
    natural_frequency_hz: float
    half_power_width_hz: float
    damping_ratio: float
    segment: tuple[float, float]
    f: np.ndarray
    psd: np.ndarray
    forced_frequency_hz: float | None
    forced_segment: tuple[float, float] | None
    f_forced: np.ndarray | None
    psd_forced: np.ndarray | None
    rate: float

    def to_dict(self) -> dict[str, Any]:
        """JSON-able summary (spectra left out)."""
        return {
            "frequency_hz": self.frequency_hz,
            "natural_frequency_hz": self.natural_frequency_hz,
            "half_power_width_hz": self.half_power_width_hz,
            "damping_ratio": self.damping_ratio,
            "free_segment_s": list(self.segment),
            "forced_frequency_hz": self.forced_frequency_hz,
            "forced_segment_s": None if self.forced_segment is None else list(self.forced_segment),
            "rate_hz": self.rate,
        }


def _envelope(x: np.ndarray, n: int) -> np.ndarray:
    """Centred moving RMS over ``n`` samples."""
    c = np.concatenate([[0.0], np.cumsum(x * x)])
    m = x.size
    i = np.arange(m)
    lo = np.clip(i - n // 2, 0, m)
    hi = np.clip(lo + n, 0, m)
    return np.sqrt(np.maximum((c[hi] - c[lo]) / np.maximum(hi - lo, 1), 0.0))


def free_vibration_segment(az: np.ndarray, rate: float, *, window_s: float = 0.5) -> tuple[int, int, int]:
    """The decaying tail after the largest-amplitude (forced) part.

    Parameters
    ----------
    az : ndarray, shape (n,)
        Acceleration, m/s^2 (its mean is removed).
    rate : float
        Hz.
    window_s : float
        Moving-RMS window of the envelope, s (at least a period of the mode).

    Returns
    -------
    (i_forced, i0, i1) : tuple of int
        Start of the forced part (envelope first above three times the noise floor) and the
        half-open free-vibration segment ``[i0, i1)``.

    Raises
    ------
    InputError
        If no decaying tail of at least ``2 window_s`` follows the maximum.

    Notes
    -----
    The envelope is the centred moving RMS and the noise floor its 10th percentile. After the
    envelope's maximum the tail runs until the envelope first falls below 1.5 times the floor
    (or the record ends). A free decay is a straight line in ``log(envelope)``; the segment is
    the longest stretch ending where the envelope reaches three times the floor over which a
    straight line fits ``log(envelope)`` within 0.1 (RMS over the stretch and mean absolute
    over its first window), walking its start back from the end in quarter windows. It starts
    half a window after that start, clear of the forcing.
    """
    x = np.asarray(az, dtype=float)
    x = x - np.mean(x)
    n = max(3, round(window_s * rate))
    env = _envelope(x, n)
    floor = max(float(np.percentile(env, 10.0)), 1e-300)
    k_max = int(np.argmax(env))
    after = np.flatnonzero(env[k_max:] < 1.5 * floor)
    k_end = k_max + int(after[0]) if after.size else x.size
    fit_end = np.flatnonzero(env[k_max:k_end] < 3.0 * floor)
    k_fit = k_max + int(fit_end[0]) if fit_end.size else k_end
    y = np.log(np.maximum(env, floor))
    k = np.arange(x.size, dtype=float)
    c = [np.concatenate([[0.0], np.cumsum(v)]) for v in (np.ones_like(k), k, y, k * k, k * y, y * y)]
    tol = 0.1
    k_start = None
    ks = k_fit - 2 * n
    while ks >= k_max:
        m, sk, sy, skk, sky, syy = (ci[k_fit] - ci[ks] for ci in c)
        den = m * skk - sk * sk
        slope = (m * sky - sk * sy) / den if den > 0 else 0.0
        icpt = (sy - slope * sk) / m
        sse = syy - 2 * slope * sky - 2 * icpt * sy + slope**2 * skk + 2 * slope * icpt * sk
        sse += m * icpt**2
        head = np.abs(y[ks : ks + n] - (icpt + slope * k[ks : ks + n]))
        if slope >= 0 or math.sqrt(max(sse, 0.0) / m) > tol or float(head.mean()) > tol:
            break
        k_start = ks
        ks -= max(1, n // 4)
    if k_start is None:
        raise InputError(
            f"no free-vibration tail found: after the largest response (t = {k_max / rate:.2f} s "
            "from the start) the record does not decay exponentially for "
            f"{2 * window_s:g} s",
            field="az",
        )
    i0 = min(k_start + n, x.size)
    # Carry on into the noise until the fitted decay has fallen by another factor of 20 (a
    # truncated decay widens the peak: cut at 5 % of its start, the half-power width is ~20 %
    # too wide), unless the next event comes first.
    m, sk, sy, skk, sky, _ = (ci[k_fit] - ci[k_start] for ci in c)
    decay = -(m * sky - sk * sy) / max(m * skk - sk * sk, 1e-300)  # 1/sample
    extra = round(math.log(20.0) / decay) if decay > 0 else 0
    nxt = np.flatnonzero(env[k_end:] > 3.0 * floor)
    stop = k_end + int(nxt[0]) if nxt.size else x.size
    i1 = int(min(k_end + extra, stop, x.size))
    above = np.flatnonzero(env > 3.0 * floor)
    i_forced = int(above[0]) if above.size else 0
    return i_forced, i0, i1


def _peak(f: np.ndarray, p: np.ndarray, fmin: float, fmax: float) -> int:
    band = np.flatnonzero((f >= fmin) & (f <= fmax))
    if band.size < 3:
        raise InputError(f"the band {fmin:g}..{fmax:g} Hz holds no spectral lines", field="fmin")
    # the highest local maximum inside the band (not a band edge sloping into it)
    inner = band[1:-1]
    is_max = (p[inner] >= p[inner - 1]) & (p[inner] >= p[inner + 1])
    cand = inner[is_max] if is_max.any() else band
    return int(cand[np.argmax(p[cand])])


def _half_power(f: np.ndarray, p: np.ndarray, k: int) -> tuple[float, float, float]:
    """Interpolated peak frequency and the half-power crossings either side."""
    if 0 < k < f.size - 1:
        y0, y1, y2 = np.log(p[k - 1 : k + 2])
        den = y0 - 2 * y1 + y2
        delta = 0.5 * (y0 - y2) / den if den < 0 else 0.0
        fp = f[k] + delta * (f[1] - f[0])
        pk = math.exp(y1 - 0.25 * (y0 - y2) * delta)
    else:
        fp, pk = f[k], p[k]
    half = 0.5 * pk
    lo = k
    while lo > 0 and p[lo] > half:
        lo -= 1
    hi = k
    while hi < f.size - 1 and p[hi] > half:
        hi += 1
    f_lo = np.interp(half, [p[lo], p[lo + 1]], [f[lo], f[lo + 1]]) if p[lo] <= half else f[lo]
    f_hi = np.interp(half, [p[hi], p[hi - 1]], [f[hi], f[hi - 1]]) if p[hi] <= half else f[hi]
    return float(fp), float(f_lo), float(f_hi)


def bridge_frequency(
    t: np.ndarray,
    az: np.ndarray,
    *,
    fmin: float = 1.0,
    fmax: float | None = None,
    segment: tuple[float, float] | None = None,
    window_s: float = 0.5,
) -> BridgeFrequency:
    """First natural frequency and damping of a bridge from its free vibration.

    Parameters
    ----------
    t : ndarray, shape (n,)
        Time, s (uniform).
    az : ndarray, shape (n,)
        Vertical acceleration on the bridge, m/s^2.
    fmin, fmax : float
        Band searched for the peak, Hz (``fmax`` default: 0.45 of the sample rate).
    segment : tuple of float, optional
        Free-vibration segment ``(t0, t1)`` in s; detected by :func:`free_vibration_segment`
        when omitted.
    window_s : float
        Envelope window of the detection, s (halved up to twice when no tail is found, for
        fast decays).

    Returns
    -------
    BridgeFrequency

    Notes
    -----
    The free vibration's spectrum is Welch's with one rectangular segment spanning the whole
    tail, zero-padded to at least 16 times its length (resolution under 0.01 Hz for a 6 s
    tail): a free decay is its own window, and a taper would widen the peak and overstate
    the damping. For a decay ``exp(-zeta w t) sin(w_d t)`` the periodogram is the
    single-degree-of-freedom ``|H|^2``, whose half-power width is ``2 zeta f_n`` and whose peak
    lies at ``f_n sqrt(1 - 2 zeta^2)``. The forced part gets an ordinary Welch spectrum (Hann,
    2 s segments, 50 % overlap).
    """
    t = np.asarray(t, dtype=float)
    x = np.asarray(az, dtype=float)
    step = check_clock(t)
    rate = 1.0 / step
    fmax = 0.45 * rate if fmax is None else fmax
    if not (0 <= fmin < fmax <= 0.5 * rate):
        raise InputError(
            f"need 0 <= fmin < fmax <= {0.5 * rate:g} Hz (half the sample rate), got {fmin:g}..{fmax:g}",
            field="fmin",
        )
    if segment is None:
        for k, w in enumerate((window_s, window_s / 2, window_s / 4)):
            try:
                i_forced, i0, i1 = free_vibration_segment(x, rate, window_s=w)
                break
            except InputError:
                if k == 2:
                    raise
    else:
        a, b = segment
        i0, i1 = int(np.searchsorted(t, a)), int(np.searchsorted(t, b, side="right"))
        if i1 - i0 < 16:
            raise InputError(
                f"[{a:g}, {b:g}] s holds fewer than 16 samples of the record ({t[0]:.3f}..{t[-1]:.3f} s)",
                field="segment",
            )
        i_forced = 0
    seg = x[i0:i1] - np.mean(x[i0:i1])
    nfft = 1 << math.ceil(math.log2(max(16 * seg.size, 4096)))
    f, p = scipy.signal.welch(
        seg, fs=rate, window="boxcar", nperseg=seg.size, noverlap=0, nfft=nfft, detrend=False
    )
    k = _peak(f, p, fmin, fmax)
    fp, f_lo, f_hi = _half_power(f, p, k)
    width = f_hi - f_lo
    zeta = width / (2 * fp)
    fn = fp / math.sqrt(max(1 - 2 * zeta * zeta, 1e-6))
    zeta = width / (2 * fn)
    forced_f = forced_seg = f_forced = p_forced = None
    forced = x[i_forced:i0]
    if forced.size >= max(32, round(0.5 * rate)):
        nper = min(forced.size, round(2 * rate))
        f_forced, p_forced = scipy.signal.welch(
            forced - forced.mean(),
            fs=rate,
            window="hann",
            nperseg=nper,
            nfft=max(nper, 1 << math.ceil(math.log2(8 * nper))),
        )
        try:
            forced_f = float(f_forced[_peak(f_forced, p_forced, fmin, fmax)])
        except InputError:
            forced_f = None
        forced_seg = (float(t[i_forced]), float(t[i0 - 1]))
    return BridgeFrequency(
        frequency_hz=fp,
        natural_frequency_hz=float(fn),
        half_power_width_hz=float(width),
        damping_ratio=float(zeta),
        segment=(float(t[i0]), float(t[i1 - 1])),
        f=f,
        psd=p,
        forced_frequency_hz=forced_f,
        forced_segment=forced_seg,
        f_forced=f_forced,
        psd_forced=p_forced,
        rate=rate,
    )


# ---------------------------------------------------------------------------------------------
# Synthesis: a simulated crossing -> raw logs
# ---------------------------------------------------------------------------------------------


def bridge_midspan_acceleration(result, tail_s: float = 5.0) -> tuple[np.ndarray, np.ndarray]:
    """Mid-span bridge acceleration of a simulated crossing, with a free-vibration tail.

    Parameters
    ----------
    result : SimulationResult
    tail_s : float
        Seconds of free vibration appended after the run (zero force), s.

    Returns
    -------
    t : ndarray, shape (n_steps + n_tail,)
        Simulation time, s.
    acc : ndarray, shape (n_steps + n_tail,)
        Mid-span acceleration, m/s^2, up positive.

    Notes
    -----
    Re-runs the modal Newmark recursion (:func:`vbisi.simulate.bridge_modal_response`) on the
    simulation's contact forces, continued with zero force and the axles moved on past the
    bridge: the same recursion as the simulation, so its displacements equal
    ``result.q`` and its accelerations are Newmark-consistent.
    """
    from vbisi.simulate import bridge_modal_response

    t = np.asarray(result.t, dtype=float)
    dt = float(t[1] - t[0])
    n_tail = max(0, round(tail_s / dt))
    x = np.asarray(result.x_axles, dtype=float)
    V = np.asarray(result.V, dtype=float)
    if n_tail:
        speed = (x[-1] - x[-2]) / dt
        k = np.arange(1, n_tail + 1)[:, None]
        x_tail = x[-1] + np.maximum(speed, 1.0) * dt * k
        x_tail = np.maximum(x_tail, result.modes.length + 1.0)  # off the bridge: no load
        x = np.vstack([x, x_tail])
        V = np.vstack([V, np.zeros((n_tail, V.shape[1]))])
    q, _ = bridge_modal_response(result.modes, x, V, dt)
    phi_mid = result.modes.at(np.array([result.modes.length / 2]))[0]
    t_all = t[0] + dt * np.arange(x.shape[0])
    return t_all, q.a @ phi_mid


def _random_rotation_with_tilt(rng: np.random.Generator, tilt_deg: float) -> Rotation:
    """Sensor -> world: yaw about the vertical, then a tilt about a random horizontal axis."""
    az = rng.uniform(0, 2 * np.pi)
    axis = np.array([np.cos(az), np.sin(az), 0.0])
    tilt = Rotation.from_rotvec(np.radians(tilt_deg) * axis)
    yaw = Rotation.from_rotvec([0.0, 0.0, rng.uniform(-np.pi, np.pi)])
    return tilt * yaw


def _lowpass_resample(t_src, x, fs_out, t_out):
    fs = 1.0 / (t_src[1] - t_src[0])
    if 0.4 * fs_out < 0.5 * fs:
        sos = scipy.signal.butter(8, 0.4 * fs_out, fs=fs, output="sos")
        x = scipy.signal.sosfiltfilt(sos, x, axis=0)
    return make_interp_spline(t_src, x, k=3, axis=0)(t_out)


def synthesize_raw(
    crossing,
    rng: np.random.Generator,
    *,
    stand_s: float = 5.0,
    runup_accel: float = 1.5,
    rates: tuple[float, float, float, float] = (200.0, 250.0, 500.0, 500.0),
    tilt_range_deg: tuple[float, float] = (2.0, 6.0),
    noise_rms: float | tuple[float, ...] | None = None,
    bias_rms: float = 0.01,
    horizontal_rms: float = 0.05,
    engine_hz: float = 13.0,
    engine_amplitude: tuple[float, float, float, float] = (0.08, 0.04, 0.05, 0.05),
    gps_rate: float = 10.0,
    gps_sigma: float = 1.5,
    speed_sigma: float | None = 0.1,
    gps_offset: float = 1.0,
    origin: tuple[float, float] = (36.0800, 140.1000),
    heading_deg: float = 40.0,
    altitude: float = 25.0,
    t0: float = 1000.0,
    start_jitter_s: float = 0.5,
    bridge_rate: float = 300.0,
    bridge_noise: float = 2e-4,
    tail_s: float = 5.0,
    profiler_dx: float | None = 0.05,
    lead: float | None = None,
    rate: float = 1000.0,
) -> RawSession:
    """Raw sensor logs of a simulated crossing, as a field logger would record them.

    Parameters
    ----------
    crossing : vbisi.workflows.Crossing
        A simulated crossing (``.result``, ``.scenario``, ``.road``).
    rng : numpy.random.Generator
        Every random choice (tilts, phases, noise, start times).
    stand_s : float
        The vehicle stands still at the start for this long, s.
    runup_accel : float
        Peak acceleration of the smooth run-up from rest to the run's speed (raised-cosine
        acceleration, zero at both ends), m/s^2; the run-up ends at ``x_start`` when the
        simulation's ``t = 0`` begins.
    rates : tuple of float
        Sample rate of each role (:data:`ROLES` order), Hz.
    tilt_range_deg : tuple of float
        Each sensor is tilted by a uniform random angle in this range about a random
        horizontal axis (and turned by a random heading), degrees.
    noise_rms : float or tuple of float, optional
        White noise per axis of each sensor, m/s^2 (default: the scenario's ``noise_rms``
        where non-zero, else 0.02).
    bias_rms : float
        Standard deviation of a constant bias per axis, m/s^2.
    horizontal_rms : float
        Random horizontal vibration while driving (0.5-20 Hz), m/s^2.
    engine_hz : float
        Engine line, Hz; present from the first sample (idling too).
    engine_amplitude : tuple of float
        Vertical amplitude of the engine line at each role, m/s^2 (horizontal: 30 % and 20 %).
    gps_rate : float
        Fixes per second.
    gps_sigma : float
        White position error per horizontal axis (east, north), m.
    speed_sigma : float or None
        Speed error, m/s; None: no speed column.
    gps_offset : float
        Antenna ahead of the front axle, m.
    origin : tuple of float
        ``(lat, lon)`` of the bridge entrance, degrees.
    heading_deg : float
        Direction of travel, degrees clockwise from north.
    altitude : float
        Ellipsoidal height of the road, m.
    t0 : float
        Session time of the first sample of the synthesis, s.
    start_jitter_s : float
        Each sensor starts up to this long after ``t0`` and ends up to 40 % of it before the
        end, s.
    bridge_rate : float
        Sample rate of ``bridge_acc``, Hz.
    bridge_noise : float
        White noise on the bridge acceleration, m/s^2.
    tail_s : float
        Free vibration of the bridge recorded after the run, s.
    profiler_dx : float or None
        Spacing of the profiler's road profile, m (None: no profile).
    lead : float, optional
        ``[preprocess] lead`` to suggest, m (default: 10 m, or less so that the cut stays
        inside the simulated run).
    rate : float
        ``[preprocess] rate`` to suggest, Hz.

    Returns
    -------
    RawSession
        With ``truth`` set.

    Notes
    -----
    Specific force in world axes (x forward, z up) is ``(a_long + h_x, h_y, g + a_z + e)``
    with ``a_z`` the simulated (noise-free) acceleration of the sensor's DOF (zero before the
    run: standing, then the run-up on a smooth road), ``e`` the engine line and ``h`` random
    horizontal vibration; it is turned into each sensor's axes, low-passed at 0.4 of the
    sensor's rate (an ideal zero-phase anti-alias filter), sampled, and bias and noise added.
    Body pitch and lateral sway are not modelled.
    """
    res, sc = crossing.result, crossing.scenario
    g = float(sc.run.gravity)
    D = float(sc.vehicle.wheelbase)
    L = float(sc.beam.length)
    dt = float(res.t[1] - res.t[0])
    x_sim = np.asarray(res.x_axles[:, 0], dtype=float)
    v0 = float((x_sim[1] - x_sim[0]) / dt)
    if noise_rms is None:
        scen = np.asarray(sc.run.noise_rms, dtype=float)
        noise = scen if np.any(scen > 0) else np.full(4, 0.02)
    else:
        noise = np.broadcast_to(np.asarray(noise_rms, dtype=float), (4,)).copy()

    # --- timeline (session time) at the simulation step
    runup = 2.0 * v0 / runup_accel
    n_pre = round((stand_s + runup) / dt)
    runup = n_pre * dt - stand_s
    t_move = t0 + n_pre * dt
    tau = t0 + dt * np.arange(n_pre + res.t.size)
    d_runup = 0.5 * v0 * runup
    x_stop = float(x_sim[0] - d_runup)
    x1 = np.empty(tau.size)
    a_long = np.zeros(tau.size)
    u = np.clip((tau[:n_pre] - (t0 + stand_s)) / runup, 0.0, 1.0)
    x1[:n_pre] = x_stop + v0 * runup * (0.5 * u**2 + (np.cos(2 * np.pi * u) - 1) / (4 * np.pi**2))
    a_long[:n_pre] = np.where(u > 0, (v0 / runup) * (1 - np.cos(2 * np.pi * u)), 0.0)
    x1[n_pre:] = x_sim
    a_long[n_pre:] = np.gradient(np.gradient(x_sim, dt), dt)
    a_vert = np.zeros((tau.size, 4))
    a_vert[n_pre:] = res.zdd
    moving = np.r_[np.zeros(round(stand_s / dt)), np.ones(tau.size - round(stand_s / dt))]

    # --- sensors
    sos_h = scipy.signal.butter(4, [0.5, 20.0], btype="bandpass", fs=1 / dt, output="sos")
    t_end = float(tau[-1])
    sensors, tilts, rotations, engine = {}, {}, {}, {}
    for j, role in enumerate(ROLES):
        tilt = float(rng.uniform(*tilt_range_deg))
        rot = _random_rotation_with_tilt(rng, tilt)
        amp, phase = float(engine_amplitude[j]), float(rng.uniform(0, 2 * np.pi))
        ph_x, ph_y = rng.uniform(0, 2 * np.pi, size=2)
        w = 2 * np.pi * engine_hz
        h = scipy.signal.sosfiltfilt(sos_h, rng.standard_normal((tau.size, 2)), axis=0)
        h *= horizontal_rms / max(float(np.std(h)), 1e-300)
        f_world = np.column_stack(
            [
                a_long + moving * h[:, 0] + 0.3 * amp * np.sin(w * tau + ph_x),
                moving * h[:, 1] + 0.2 * amp * np.sin(w * tau + ph_y),
                g + a_vert[:, j] + amp * np.sin(w * tau + phase),
            ]
        )
        f_sensor = rot.inv().apply(f_world)
        fs = float(rates[j])
        start = t0 + rng.uniform(0, start_jitter_s)
        stop = t_end - rng.uniform(0, 0.4 * start_jitter_s)
        ts = start + np.arange(math.floor((stop - start) * fs) + 1) / fs
        y = _lowpass_resample(tau, f_sensor, fs, ts)
        y += rng.normal(0.0, bias_rms, size=3) + rng.standard_normal(y.shape) * noise[j]
        sensors[role] = SensorLog(ts, y, source=f"acc_{role}.csv")
        tilts[role], rotations[role], engine[role] = tilt, rot.as_matrix(), (amp, phase)

    # --- GPS: straight path at `heading_deg` through the entrance, WGS84
    lat0, lon0 = origin
    psi = math.radians(heading_deg)
    direction = np.array([math.sin(psi), math.cos(psi)])
    k0 = math.ceil(t0 * gps_rate - 1e-9)
    k1 = math.floor(t_end * gps_rate + 1e-9)
    tg = np.arange(k0, k1 + 1) / gps_rate
    xa = np.interp(tg, tau, x1) + gps_offset
    enu = np.zeros((tg.size, 3))
    enu[:, :2] = xa[:, None] * direction[None, :] + rng.normal(0.0, gps_sigma, (tg.size, 2))
    enu[:, 2] = altitude
    lat, lon, alt = enu_to_geodetic(enu, lat0, lon0, 0.0)
    alt = alt + rng.normal(0.0, 2.0 * gps_sigma, tg.size)
    speed = None
    if speed_sigma is not None:
        v_true = np.gradient(x1, dt)
        speed = np.maximum(np.interp(tg, tau, v_true) + rng.normal(0, speed_sigma, tg.size), 0.0)
    gps = GpsLog(tg, lat, lon, alt, speed, source="gps.csv")
    end_enu = np.array([[L * direction[0], L * direction[1], 0.0]])
    lat_e, lon_e, _ = enu_to_geodetic(end_enu, lat0, lon0, 0.0)
    bridge = BridgeSite((lat0, lon0), (float(lat_e[0]), float(lon_e[0])), L, source="session.toml")

    # --- bridge sensor and profiler
    tb_sim, ab_sim = bridge_midspan_acceleration(res, tail_s)
    tb_sess = np.concatenate([tau[:n_pre], t_move + tb_sim])
    ab_sess = np.concatenate([np.zeros(n_pre), ab_sim])
    kb0 = math.ceil(t0 * bridge_rate - 1e-9)
    kb1 = math.floor(float(tb_sess[-1]) * bridge_rate + 1e-9)
    tb = np.arange(kb0, kb1 + 1) / bridge_rate
    ab = _lowpass_resample(tb_sess, ab_sess, bridge_rate, tb)
    ab = g + ab + rng.standard_normal(tb.size) * bridge_noise
    bridge_log = BridgeLog(tb, ab, source="bridge_acc.csv")
    profiler = None
    if profiler_dx is not None:
        road = crossing.road
        xp = np.arange(math.ceil(road.x_min / profiler_dx), math.floor(road.x_max / profiler_dx) + 1)
        xp = xp * profiler_dx
        profiler = (xp, np.asarray(road.elevation_at(xp)))

    if lead is None:
        room = min(-float(x_sim[0]), float(res.x_axles[-1, 1]) - L)
        lead = float(min(10.0, max(0.0, room - 0.5)))
    truth = SynthesisTruth(
        t_move=float(t_move),
        t_stand=(float(t0), float(t0 + stand_s)),
        x_stop=x_stop,
        runup_s=float(runup),
        tilt_deg=tilts,
        rotation=rotations,
        engine_hz=float(engine_hz),
        engine=engine,
        noise_rms={r: float(noise[j]) for j, r in enumerate(ROLES)},
        gps_sigma=float(gps_sigma),
        speed_sigma=None if speed_sigma is None else float(speed_sigma),
        timeline={"t": tau, "x1": x1},
    )
    return RawSession(
        sensors=sensors,
        gps=gps,
        vehicle=VehicleSpec(float(sc.vehicle.total_mass), D, float(gps_offset)),
        bridge=bridge,
        options=PreprocessOptions(rate=rate, lead=lead, gravity=g),
        bridge_acc=bridge_log,
        profiler=profiler,
        truth=truth,
    )


def truth_on_clock(crossing, truth: SynthesisTruth, t: np.ndarray) -> dict[str, np.ndarray]:
    """What a perfect preprocessing would give at session times ``t``.

    Parameters
    ----------
    crossing : vbisi.workflows.Crossing
        The crossing that was synthesised.
    truth : SynthesisTruth
    t : ndarray, shape (n,)
        Session times, s, inside the simulated run.

    Returns
    -------
    dict
        ``x`` (n, 2) axle positions, m; ``acc`` (n, 4) vertical accelerations, m/s^2;
        ``engine`` (n, 4) the engine line of each channel, m/s^2.
    """
    res = crossing.result
    ts = np.asarray(t, dtype=float) - truth.t_move
    x = np.column_stack([np.interp(ts, res.t, res.x_axles[:, i]) for i in range(2)])
    acc = make_interp_spline(res.t, res.zdd, k=3, axis=0)(ts)
    w = 2 * np.pi * truth.engine_hz
    eng = np.column_stack(
        [truth.engine[r][0] * np.sin(w * np.asarray(t) + truth.engine[r][1]) for r in ROLES]
    )
    return {"x": x, "acc": acc, "engine": eng}
