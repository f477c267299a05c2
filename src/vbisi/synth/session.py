"""The one raw-session synthesiser: a simulated crossing's truth -> what a data logger records.

Both entry points are thin: :func:`vbisi.synth.raw.synthesize_raw` (vbisi's own simulator's
crossings) and :func:`vbisi.synth.independent_raw.synthesize_session` (the independent
generator's) build the session from these steps, in this order of random draws:

1. :func:`runup_timeline`: the session's time line at the simulation step: standing
   (``stand_s``), a smooth run-up from rest (raised-cosine acceleration, zero at both ends) to
   the simulation's initial speed, then the simulation.
2. :func:`synthesize_sensor` per role (:data:`vbisi.field.ROLES`): specific force in world
   axes (x forward, z up) ``(a_long + h_x + e_x, h_y + e_y, g + a_z + e_z)`` with ``h`` random
   horizontal vibration while moving (:func:`horizontal_vibration`) and ``e`` the engine lines
   (:func:`engine_vibration`), turned into the sensor's tilted axes
   (:func:`random_rotation_with_tilt`), low-passed and sampled at the sensor's own rate and
   start time (:func:`lowpass_resample`), a constant bias and white noise per axis added
   (:func:`add_bias_and_noise`).
3. :func:`synthesize_gps`: fixes of the antenna on a straight path through the entrance, white
   position error, optionally an along-track bias (a constant plus a random walk) and a
   receiver latency, and a speed column; :func:`bridge_site` the bridge's two ends.
4. :func:`synthesize_bridge_acc`: the bridge's mid-span acceleration, gravity and white noise.

Where the two entry points differ (how the run's speed and the moving mask are taken, how the
engine's horizontal components are phased, the GPS error model), each behaviour is an explicit
option here, so that both give the same bytes as their former copies for the same seeds.

Pure core: arrays in, dataclasses out; no file access.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import scipy.signal
from scipy.interpolate import make_interp_spline
from scipy.spatial.transform import Rotation

from vbisi.field.geodesy import enu_to_geodetic
from vbisi.field.logs import ROLES, BridgeLog, BridgeSite, GpsLog, SensorLog

# ---------------------------------------------------------------------------------------------
# Small steps: rotation, resampling, bias and noise
# ---------------------------------------------------------------------------------------------


def random_rotation_with_tilt(rng: np.random.Generator, tilt_deg: float) -> Rotation:
    """A sensor's orientation: a random heading, then a tilt about a random horizontal axis.

    Parameters
    ----------
    rng : numpy.random.Generator
        Draws the tilt axis's azimuth, then the heading (two uniform draws).
    tilt_deg : float
        Tilt angle, degrees.

    Returns
    -------
    scipy.spatial.transform.Rotation
        Sensor -> world (``tilt * yaw``).
    """
    az = rng.uniform(0, 2 * np.pi)
    axis = np.array([np.cos(az), np.sin(az), 0.0])
    tilt = Rotation.from_rotvec(np.radians(tilt_deg) * axis)
    yaw = Rotation.from_rotvec([0.0, 0.0, rng.uniform(-np.pi, np.pi)])
    return tilt * yaw


def lowpass_resample(t_src: np.ndarray, x: np.ndarray, fs_out: float, t_out: np.ndarray) -> np.ndarray:
    """Sample a finely stepped signal at another rate, as an ideal anti-aliased logger would.

    Parameters
    ----------
    t_src : ndarray, shape (n,)
        Uniform source times, s.
    x : ndarray, shape (n, ...)
        Source samples (along axis 0).
    fs_out : float
        The logger's rate, Hz.
    t_out : ndarray, shape (m,)
        The logger's sample times, s, inside ``t_src``.

    Returns
    -------
    ndarray, shape (m, ...)
        Zero-phase Butterworth low-pass (order 8, at ``0.4 fs_out``; skipped when that is above
        the source's Nyquist frequency), then a cubic interpolating spline at ``t_out``.
    """
    fs = 1.0 / (t_src[1] - t_src[0])
    if 0.4 * fs_out < 0.5 * fs:
        sos = scipy.signal.butter(8, 0.4 * fs_out, fs=fs, output="sos")
        x = scipy.signal.sosfiltfilt(sos, x, axis=0)
    return make_interp_spline(t_src, x, k=3, axis=0)(t_out)


def add_bias_and_noise(
    rng: np.random.Generator, y: np.ndarray, bias_rms: float, noise_rms: float
) -> np.ndarray:
    """Add a constant bias per axis and white noise to a tri-axial record, in place.

    Parameters
    ----------
    rng : numpy.random.Generator
        Draws the bias (3 normal), then the noise (standard normal, ``y``'s shape).
    y : ndarray, shape (n, 3)
        Modified in place.
    bias_rms, noise_rms : float
        Standard deviations of the bias and of the noise, m/s^2.

    Returns
    -------
    ndarray, shape (3,)
        The bias drawn.
    """
    bias = rng.normal(0.0, bias_rms, size=3)
    y += bias + rng.standard_normal(y.shape) * noise_rms
    return bias


def uniform_times(t_first: float, t_last: float, rate: float) -> np.ndarray:
    """The multiples of ``1 / rate`` in ``[t_first, t_last]`` (1e-9 tolerance at both ends), s."""
    k0 = math.ceil(t_first * rate - 1e-9)
    k1 = math.floor(t_last * rate + 1e-9)
    return np.arange(k0, k1 + 1) / rate


# ---------------------------------------------------------------------------------------------
# Time line: standing, run-up, simulation
# ---------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Timeline:
    """The session's time line at the simulation step.

    Attributes
    ----------
    tau : ndarray, shape (n,)
        Session times, s (from ``t0``).
    x1 : ndarray, shape (n,)
        Front-axle position, m (the simulation's from ``n_pre`` on).
    v1 : ndarray, shape (n,)
        Front-axle speed, m/s.
    a_long : ndarray, shape (n,)
        Longitudinal acceleration, m/s^2.
    moving : ndarray, shape (n,)
        1.0 once the run-up has begun, else 0.0.
    n_pre : int
        Samples before the simulation (standing and run-up).
    dt : float
        The simulation's step, s.
    t0, stand_s, runup_s, t_move, x_stop : float
        First sample, standing time, run-up duration, session time of the simulation's
        ``t = 0``, s; the standing position, m.
    """

    tau: np.ndarray
    x1: np.ndarray
    v1: np.ndarray
    a_long: np.ndarray
    moving: np.ndarray
    n_pre: int
    dt: float
    t0: float
    stand_s: float
    runup_s: float
    t_move: float
    x_stop: float

    @property
    def t_end(self) -> float:
        """The last sample's session time, s."""
        return float(self.tau[-1])

    def vertical(self, zdd: np.ndarray) -> np.ndarray:
        """The simulated vertical accelerations on the session's time line (zero before), m/s^2."""
        a_vert = np.zeros((self.tau.size, zdd.shape[1]))
        a_vert[self.n_pre :] = zdd
        return a_vert


def runup_timeline(
    x_sim: np.ndarray,
    v_sim: np.ndarray,
    a_sim: np.ndarray,
    dt: float,
    *,
    t0: float,
    stand_s: float,
    runup_accel: float,
    v0: float,
    speed: str = "exact",
    moving: str = "time",
) -> Timeline:
    """Standing, a smooth run-up from rest to ``v0``, then the simulated run.

    Parameters
    ----------
    x_sim, v_sim, a_sim : ndarray, shape (n_sim,)
        The simulation's front-axle position, m, speed, m/s, and longitudinal acceleration,
        m/s^2, at step ``dt``, s.
    t0 : float
        Session time of the first sample, s.
    stand_s : float
        Standing time, s.
    runup_accel : float
        Peak acceleration of the run-up (raised-cosine acceleration), m/s^2; the run-up's
        duration is rounded to the step.
    v0 : float
        The simulation's initial speed, m/s.
    speed : {"exact", "gradient"}
        The run-up's speed: the raised cosine's closed form, or ``numpy.gradient`` of the
        positions (the simulation's own speed from ``n_pre`` on either way).
    moving : {"time", "samples"}
        Moving from the sample at or after ``t0 + stand_s`` (``tau >= t0 + stand_s``), or from
        sample ``round(stand_s / dt)``.

    Returns
    -------
    Timeline
    """
    runup = 2.0 * v0 / runup_accel
    n_pre = round((stand_s + runup) / dt)
    runup = n_pre * dt - stand_s
    t_move = t0 + n_pre * dt
    tau = t0 + dt * np.arange(n_pre + x_sim.size)
    x_stop = float(x_sim[0] - 0.5 * v0 * runup)
    u = np.clip((tau[:n_pre] - (t0 + stand_s)) / runup, 0.0, 1.0)
    x1 = np.empty(tau.size)
    a_long = np.zeros(tau.size)
    x1[:n_pre] = x_stop + v0 * runup * (0.5 * u**2 + (np.cos(2 * np.pi * u) - 1) / (4 * np.pi**2))
    a_long[:n_pre] = np.where(u > 0, (v0 / runup) * (1 - np.cos(2 * np.pi * u)), 0.0)
    x1[n_pre:] = x_sim
    a_long[n_pre:] = a_sim
    if speed == "exact":
        v1 = np.empty(tau.size)
        v1[:n_pre] = v0 * (u - np.sin(2 * np.pi * u) / (2 * np.pi))
    elif speed == "gradient":
        v1 = np.gradient(x1, dt)
    else:
        raise ValueError(f"speed: 'exact' or 'gradient', got {speed!r}")
    v1[n_pre:] = v_sim
    if moving == "time":
        mov = (tau >= t0 + stand_s).astype(float)
    elif moving == "samples":
        mov = np.r_[np.zeros(round(stand_s / dt)), np.ones(tau.size - round(stand_s / dt))]
    else:
        raise ValueError(f"moving: 'time' or 'samples', got {moving!r}")
    return Timeline(
        tau, x1, v1, a_long, mov, n_pre, dt, float(t0), float(stand_s), float(runup), t_move, x_stop
    )


# ---------------------------------------------------------------------------------------------
# Accelerometers
# ---------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class SensorSpec:
    """One accelerometer's settings (see :func:`synthesize_sensor`).

    Attributes
    ----------
    source : str
        The log's file name.
    rate : float
        Sample rate, Hz.
    noise_rms, bias_rms : float
        White noise and constant bias per axis, m/s^2.
    lines : tuple of (float, float)
        Engine lines ``(hz, vertical amplitude)``; horizontal 30 % and 20 % of it.
    coherent_lines : bool
        The horizontal components in phase with the vertical one (one phase per line), or each
        with its own random phase (three per line).
    """

    source: str
    rate: float
    noise_rms: float
    bias_rms: float
    lines: tuple[tuple[float, float], ...] = ()
    coherent_lines: bool = True


def engine_vibration(
    rng: np.random.Generator, tau: np.ndarray, lines: Sequence[tuple[float, float]], *, coherent: bool
) -> tuple[np.ndarray, np.ndarray, np.ndarray, list[dict[str, float]]]:
    """Engine lines in world axes (present from the first sample, idling too).

    Parameters
    ----------
    rng : numpy.random.Generator
        Per line one uniform phase (``coherent``) or three (vertical, then x and y).
    tau : ndarray, shape (n,)
        Session times, s.
    lines : sequence of (float, float)
        ``(hz, vertical amplitude m/s^2)`` per line.
    coherent : bool
        Horizontal components ``0.3`` and ``0.2`` times the vertical (same phase), or each line's
        horizontal components with phases of their own.

    Returns
    -------
    ex, ey, ez : ndarray, shape (n,)
        Forward, lateral and vertical components, m/s^2.
    truth : list of dict
        ``hz``, ``amplitude`` and ``phase_rad`` (the vertical one) per line.
    """
    ex, ey, ez = np.zeros(tau.size), np.zeros(tau.size), np.zeros(tau.size)
    truth = []
    for f_line, amp in lines:
        ph = float(rng.uniform(0, 2 * np.pi))
        if coherent:
            ez += amp * np.sin(2 * np.pi * f_line * tau + ph)
        else:
            ph_x, ph_y = rng.uniform(0, 2 * np.pi, size=2)
            w = 2 * np.pi * f_line
            ex += 0.3 * amp * np.sin(w * tau + ph_x)
            ey += 0.2 * amp * np.sin(w * tau + ph_y)
            ez += amp * np.sin(w * tau + ph)
        truth.append({"hz": f_line, "amplitude": float(amp), "phase_rad": ph})
    if coherent:
        ex, ey = 0.3 * ez, 0.2 * ez
    return ex, ey, ez, truth


def horizontal_vibration(rng: np.random.Generator, n: int, sos: np.ndarray, rms: float) -> np.ndarray:
    """Random horizontal vibration: band-passed white noise scaled to ``rms``.

    Parameters
    ----------
    rng : numpy.random.Generator
        Draws ``(n, 2)`` standard normal values.
    n : int
        Samples.
    sos : ndarray
        The band-pass (second-order sections) at the simulation step.
    rms : float
        Standard deviation of the result (both axes together), m/s^2.

    Returns
    -------
    ndarray, shape (n, 2)
        Forward and lateral components, m/s^2.
    """
    h = scipy.signal.sosfiltfilt(sos, rng.standard_normal((n, 2)), axis=0)
    h *= rms / max(float(np.std(h)), 1e-300)
    return h


def horizontal_filter(dt: float) -> np.ndarray:
    """The 0.5-20 Hz band-pass (Butterworth order 4, sections) of :func:`horizontal_vibration`."""
    return scipy.signal.butter(4, [0.5, 20.0], btype="bandpass", fs=1 / dt, output="sos")


def synthesize_sensor(
    rng: np.random.Generator,
    timeline: Timeline,
    a_vert: np.ndarray,
    gravity: float,
    spec: SensorSpec,
    *,
    tilt_range_deg: tuple[float, float],
    horizontal_sos: np.ndarray,
    horizontal_rms: float,
    start_jitter_s: float,
) -> tuple[SensorLog, dict[str, Any]]:
    """One tri-axial accelerometer's log.

    Parameters
    ----------
    rng : numpy.random.Generator
        Draws, in order: the tilt, the rotation, the engine phases, the horizontal vibration,
        the start and stop times, the bias and the noise.
    timeline : Timeline
    a_vert : ndarray, shape (n,)
        The sensor's simulated vertical acceleration on the time line, m/s^2.
    gravity : float
        m/s^2.
    spec : SensorSpec
    tilt_range_deg : tuple of float
        The tilt is uniform in this range, degrees.
    horizontal_sos : ndarray
        From :func:`horizontal_filter`.
    horizontal_rms : float
        Horizontal vibration while moving, m/s^2.
    start_jitter_s : float
        The log starts up to this long after ``t0`` and ends up to 40 % of it before the end, s.

    Returns
    -------
    log : SensorLog
    truth : dict
        ``rate_hz``, ``tilt_deg``, ``rotation`` (ndarray, sensor -> world), ``noise_rms``,
        ``bias`` (ndarray) and ``engine_lines`` (see :func:`engine_vibration`).
    """
    tau = timeline.tau
    tilt = float(rng.uniform(*tilt_range_deg))
    rot = random_rotation_with_tilt(rng, tilt)
    ex, ey, ez, lines = engine_vibration(rng, tau, spec.lines, coherent=spec.coherent_lines)
    h = horizontal_vibration(rng, tau.size, horizontal_sos, horizontal_rms)
    mov = timeline.moving
    f_world = np.column_stack(
        [timeline.a_long + mov * h[:, 0] + ex, mov * h[:, 1] + ey, gravity + a_vert + ez]
    )
    f_sensor = rot.inv().apply(f_world)
    fs = float(spec.rate)
    start = timeline.t0 + rng.uniform(0, start_jitter_s)
    stop = timeline.t_end - rng.uniform(0, 0.4 * start_jitter_s)
    ts = start + np.arange(math.floor((stop - start) * fs) + 1) / fs
    y = lowpass_resample(tau, f_sensor, fs, ts)
    bias = add_bias_and_noise(rng, y, spec.bias_rms, spec.noise_rms)
    truth = {
        "rate_hz": fs,
        "tilt_deg": tilt,
        "rotation": rot.as_matrix(),
        "noise_rms": float(spec.noise_rms),
        "bias": bias,
        "engine_lines": lines,
    }
    return SensorLog(ts, y, source=spec.source), truth


def synthesize_sensors(
    rng: np.random.Generator,
    timeline: Timeline,
    a_vert: np.ndarray,
    gravity: float,
    specs: Sequence[SensorSpec],
    *,
    tilt_range_deg: tuple[float, float],
    horizontal_rms: float,
    start_jitter_s: float,
) -> tuple[dict[str, SensorLog], dict[str, dict[str, Any]]]:
    """Every role's accelerometer (:func:`synthesize_sensor`, in :data:`vbisi.field.ROLES` order).

    Parameters
    ----------
    a_vert : ndarray, shape (n, 4)
        The simulated vertical accelerations on the time line (:meth:`Timeline.vertical`).
    specs : sequence of 4 SensorSpec
        One per role.
    Other parameters
        As in :func:`synthesize_sensor`; the horizontal band-pass is :func:`horizontal_filter`
        at the time line's step.

    Returns
    -------
    logs : dict
        Role -> SensorLog.
    truth : dict
        Role -> what :func:`synthesize_sensor` drew.
    """
    sos_h = horizontal_filter(timeline.dt)
    logs, truth = {}, {}
    for j, (role, spec) in enumerate(zip(ROLES, specs, strict=True)):
        logs[role], truth[role] = synthesize_sensor(
            rng,
            timeline,
            a_vert[:, j],
            gravity,
            spec,
            tilt_range_deg=tilt_range_deg,
            horizontal_sos=sos_h,
            horizontal_rms=horizontal_rms,
            start_jitter_s=start_jitter_s,
        )
    return logs, truth


# ---------------------------------------------------------------------------------------------
# GPS and the bridge
# ---------------------------------------------------------------------------------------------


def heading_vector(heading_deg: float) -> np.ndarray:
    """Unit vector (east, north) of a heading, degrees clockwise from north."""
    psi = math.radians(heading_deg)
    return np.array([math.sin(psi), math.cos(psi)])


def bridge_site(origin: tuple[float, float], heading_deg: float, length: float) -> BridgeSite:
    """The bridge's entrance at ``origin`` (lat, lon degrees), its exit ``length`` m along the heading."""
    lat0, lon0 = origin
    direction = heading_vector(heading_deg)
    end_enu = np.array([[length * direction[0], length * direction[1], 0.0]])
    lat_e, lon_e, _ = enu_to_geodetic(end_enu, lat0, lon0, 0.0)
    return BridgeSite((lat0, lon0), (float(lat_e[0]), float(lon_e[0])), length, source="session.toml")


@dataclass(frozen=True)
class GpsErrors:
    """The GPS's along-track error: a constant bias plus a random walk, and a receiver latency.

    Attributes
    ----------
    bias : float
        Constant along-track bias, m.
    walk : float
        Random-walk intensity, m/sqrt(s).
    latency_s : float
        Each fix is stamped this long after the instant it describes, s.
    """

    bias: float
    walk: float
    latency_s: float


def synthesize_gps(
    rng: np.random.Generator,
    timeline: Timeline,
    *,
    rate: float,
    sigma: float,
    speed_sigma: float | None,
    offset: float,
    origin: tuple[float, float],
    heading_deg: float,
    altitude: float,
    errors: GpsErrors | None = None,
) -> tuple[GpsLog, np.ndarray | None]:
    """Fixes of the antenna (``offset`` ahead of the front axle) on a straight path.

    Parameters
    ----------
    rng : numpy.random.Generator
        Draws, in order: the random walk (with ``errors``), the horizontal error ``(n, 2)``, the
        altitude error, the speed error.
    timeline : Timeline
    rate : float
        Fixes per second (at multiples of ``1 / rate`` from ``t0``).
    sigma : float
        White position error per horizontal axis (east, north), m; ``2 sigma`` vertically.
    speed_sigma : float or None
        Speed error, m/s; None: no speed column.
    offset : float
        Antenna ahead of the front axle, m.
    origin : tuple of float
        ``(lat, lon)`` of the bridge entrance, degrees.
    heading_deg : float
        Direction of travel, degrees clockwise from north.
    altitude : float
        Ellipsoidal height of the road, m.
    errors : GpsErrors, optional
        Along-track bias and latency (none by default).

    Returns
    -------
    gps : GpsLog
    along_bias : ndarray or None
        The along-track bias at each fix, m (with ``errors``).
    """
    tau = timeline.tau
    direction = heading_vector(heading_deg)
    tg = uniform_times(timeline.t0, timeline.t_end, rate)
    bias_t = None
    if errors is None:
        t_true = tg
        xa = np.interp(t_true, tau, timeline.x1) + offset
    else:
        walk = np.cumsum(rng.normal(0.0, errors.walk * math.sqrt(1.0 / rate), tg.size))
        walk -= walk[0]
        bias_t = errors.bias + walk
        t_true = np.clip(tg - errors.latency_s, tau[0], tau[-1])
        xa = np.interp(t_true, tau, timeline.x1) + offset + bias_t
    enu = np.zeros((tg.size, 3))
    enu[:, :2] = xa[:, None] * direction[None, :] + rng.normal(0.0, sigma, (tg.size, 2))
    enu[:, 2] = altitude
    lat, lon, alt = enu_to_geodetic(enu, origin[0], origin[1], 0.0)
    alt = alt + rng.normal(0.0, 2.0 * sigma, tg.size)
    speed = None
    if speed_sigma is not None:
        speed = np.maximum(np.interp(t_true, tau, timeline.v1) + rng.normal(0, speed_sigma, tg.size), 0.0)
    return GpsLog(tg, lat, lon, alt, speed, source="gps.csv"), bias_t


def synthesize_bridge_acc(
    rng: np.random.Generator,
    t_src: np.ndarray,
    a_src: np.ndarray,
    *,
    t0: float,
    t_last: float,
    rate: float,
    gravity: float,
    noise: float,
) -> BridgeLog:
    """The bridge's mid-span accelerometer (vertical axis, gravity included).

    Parameters
    ----------
    rng : numpy.random.Generator
        Draws the white noise.
    t_src, a_src : ndarray, shape (n,)
        Uniform session times, s, and the mid-span acceleration, m/s^2 (zero at rest).
    t0, t_last : float
        The log covers the multiples of ``1 / rate`` in ``[t0, t_last]``, s.
    rate : float
        Hz.
    gravity : float
        m/s^2.
    noise : float
        White noise, m/s^2.

    Returns
    -------
    BridgeLog
    """
    tb = uniform_times(t0, t_last, rate)
    ab = lowpass_resample(t_src, a_src, rate, tb)
    ab = gravity + ab + rng.standard_normal(tb.size) * noise
    return BridgeLog(tb, ab, source="bridge_acc.csv")
