"""vbisi's own simulator's crossings as raw logs (tilts, gravity, engine line, noise, clocks, GPS
error), and the synthesis truth on a run's clock.

- :func:`synthesize_raw`: a simulated crossing -> a :class:`~vbisi.field.RawSession`, through the
  one raw-session synthesiser (:mod:`vbisi.synth.session`).
- :func:`bridge_midspan_acceleration`: the crossing's mid-span bridge acceleration with a
  free-vibration tail (the session's ``bridge_acc``).
- :func:`truth_on_clock`: what a perfect preprocessing would give on a run's clock.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.interpolate import make_interp_spline

from vbisi.field.logs import (
    ROLES,
    PreprocessOptions,
    RawSession,
    SynthesisTruth,
    VehicleSpec,
)
from vbisi.synth.session import (
    SensorSpec,
    Timeline,
    bridge_site,
    runup_timeline,
    synthesize_bridge_acc,
    synthesize_gps,
    synthesize_sensors,
)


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
    L = float(sc.beam.length)
    noise = _sensor_noise(sc, noise_rms)
    tl = _timeline(res, t0=t0, stand_s=stand_s, runup_accel=runup_accel)
    amps = [float(a) for a in engine_amplitude]
    lines = [((engine_hz, amp),) for amp in amps]
    specs = [
        SensorSpec(f"acc_{r}.csv", rates[j], noise[j], bias_rms, lines[j], False) for j, r in enumerate(ROLES)
    ]
    sensors, st = synthesize_sensors(
        rng, tl, tl.vertical(res.zdd), g, specs, tilt_range_deg=tilt_range_deg, horizontal_rms=horizontal_rms,
        start_jitter_s=start_jitter_s,
    )  # fmt: skip
    gps, _ = synthesize_gps(
        rng, tl, rate=gps_rate, sigma=gps_sigma, speed_sigma=speed_sigma, offset=gps_offset, origin=origin,
        heading_deg=heading_deg, altitude=altitude,
    )  # fmt: skip
    # the bridge: at rest before the run, then the simulation with its free-vibration tail
    tb_sim, ab_sim = bridge_midspan_acceleration(res, tail_s)
    tb_sess = np.concatenate([tl.tau[: tl.n_pre], tl.t_move + tb_sim])
    ab_sess = np.concatenate([np.zeros(tl.n_pre), ab_sim])
    bridge_log = synthesize_bridge_acc(
        rng,
        tb_sess,
        ab_sess,
        t0=t0,
        t_last=float(tb_sess[-1]),
        rate=bridge_rate,
        gravity=g,
        noise=bridge_noise,
    )
    if lead is None:
        room = min(-float(res.x_axles[0, 0]), float(res.x_axles[-1, 1]) - L)
        lead = float(min(10.0, max(0.0, room - 0.5)))
    truth = SynthesisTruth(
        t_move=float(tl.t_move),
        t_stand=(float(t0), float(t0 + stand_s)),
        x_stop=tl.x_stop,
        runup_s=tl.runup_s,
        tilt_deg={r: st[r]["tilt_deg"] for r in ROLES},
        rotation={r: st[r]["rotation"] for r in ROLES},
        engine_hz=float(engine_hz),
        engine={r: (amps[j], st[r]["engine_lines"][0]["phase_rad"]) for j, r in enumerate(ROLES)},
        noise_rms={r: float(noise[j]) for j, r in enumerate(ROLES)},
        gps_sigma=float(gps_sigma),
        speed_sigma=None if speed_sigma is None else float(speed_sigma),
        timeline={"t": tl.tau, "x1": tl.x1},
    )
    return RawSession(
        sensors=sensors,
        gps=gps,
        vehicle=VehicleSpec(float(sc.vehicle.total_mass), float(sc.vehicle.wheelbase), float(gps_offset)),
        bridge=bridge_site(origin, heading_deg, L),
        options=PreprocessOptions(rate=rate, lead=lead, gravity=g),
        bridge_acc=bridge_log,
        profiler=_profile(crossing.road, profiler_dx),
        truth=truth,
    )


def _timeline(res, *, t0: float, stand_s: float, runup_accel: float) -> Timeline:
    """The session's time line of a simulated run: its speed (and the run-up's) from the path."""
    dt = float(res.t[1] - res.t[0])
    x_sim = np.asarray(res.x_axles[:, 0], dtype=float)
    # The path's own speed where the simulation has it (a speed profile: braking, accelerating).
    v_sim = np.gradient(x_sim, dt) if res.speed is None else np.asarray(res.speed, dtype=float)
    v0 = float((x_sim[1] - x_sim[0]) / dt) if res.speed is None else float(v_sim[0])
    return runup_timeline(
        x_sim, v_sim, np.gradient(v_sim, dt), dt, t0=t0, stand_s=stand_s, runup_accel=runup_accel, v0=v0,
        speed="gradient", moving="samples",
    )  # fmt: skip


def _sensor_noise(scenario, noise_rms) -> np.ndarray:
    """White noise per role: ``noise_rms`` (broadcast), else the scenario's where non-zero, else 0.02."""
    if noise_rms is None:
        scen = np.asarray(scenario.run.noise_rms, dtype=float)
        return scen if np.any(scen > 0) else np.full(4, 0.02)
    return np.broadcast_to(np.asarray(noise_rms, dtype=float), (4,)).copy()


def _profile(road, dx: float | None) -> tuple[np.ndarray, np.ndarray] | None:
    """The profiler's road profile at spacing ``dx`` over the road, or None."""
    if dx is None:
        return None
    xp = np.arange(math.ceil(road.x_min / dx), math.floor(road.x_max / dx) + 1)
    xp = xp * dx
    return xp, np.asarray(road.elevation_at(xp))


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
    Re-runs the modal Newmark recursion (:func:`vbisi.model.simulation.bridge_modal_response`) on the
    simulation's contact forces, continued with zero force and the axles moved on past the
    bridge: the same recursion as the simulation, so its displacements equal
    ``result.q`` and its accelerations are Newmark-consistent.
    """
    from vbisi.model.simulation import bridge_modal_response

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
    phi_mid = result.modes.at(np.array([result.modes.midspan]))[0]
    t_all = t[0] + dt * np.arange(x.shape[0])
    return t_all, q.a @ phi_mid
