"""Synthesis: a simulated crossing -> raw logs (tilts, gravity, engine line, noise, clocks, GPS
error), and the synthesis truth on a run's clock.
"""

from __future__ import annotations

import math

import numpy as np
import scipy.signal
import scipy.sparse
import scipy.sparse.linalg
from scipy.interpolate import make_interp_spline
from scipy.spatial.transform import Rotation

from vbisi.field.geodesy import enu_to_geodetic
from vbisi.field.logs import (
    ROLES,
    BridgeLog,
    BridgeSite,
    GpsLog,
    PreprocessOptions,
    RawSession,
    SensorLog,
    SynthesisTruth,
    VehicleSpec,
)
from vbisi.field.modal import bridge_midspan_acceleration

# ---------------------------------------------------------------------------------------------
# Synthesis: a simulated crossing -> raw logs
# ---------------------------------------------------------------------------------------------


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
    crossing : vbisi.app.workflows.Crossing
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
    # The path's own speed where the simulation has it (a speed profile: braking, accelerating).
    v_sim = np.gradient(x_sim, dt) if res.speed is None else np.asarray(res.speed, dtype=float)
    v0 = float((x_sim[1] - x_sim[0]) / dt) if res.speed is None else float(v_sim[0])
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
    a_long[n_pre:] = np.gradient(v_sim, dt)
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
        v_true[n_pre:] = v_sim  # the profile's speed on the run (braking, accelerating)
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
    crossing : vbisi.app.workflows.Crossing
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
