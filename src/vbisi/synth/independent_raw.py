"""Raw field logs from the independent generator (:mod:`vbisi.synth.independent`).

Turns a :class:`~vbisi.synth.independent.CoupledResult` into what a data logger records
(:class:`vbisi.field.RawSession`, written by :func:`vbisi.io.sessions.write_session` and read back
by ``vbisi preprocess``), and records what went in as a plain dictionary (``truth.json``).

What a session contains:

- a **stationary segment** (the vehicle parked, ``stand_s``), a smooth run-up from rest to the
  crossing's initial speed (raised-cosine acceleration) and the simulated crossing;
- per role (:data:`vbisi.field.ROLES`) a **tri-axial accelerometer** tilted by 2-6 degrees
  about a random horizontal axis and turned by a random heading; the 1 kHz truth is low-passed
  (zero-phase Butterworth, order 8, at 0.4 of the sensor's rate) and sampled at the sensor's
  own rate (body 200 / 250 Hz, axles 500 Hz) and start time; constant bias and white noise per
  axis; optional **engine lines** at 13 Hz and at the vehicle's axle-hop frequency (present
  from the first sample, also while idling), and random horizontal vibration while moving;
- a **10 Hz GPS** (antenna ``gps_offset`` ahead of the front axle) with white error per
  horizontal axis, an along-track bias (a constant plus a random walk, a few decimetres), a
  receiver latency (each fix is stamped ``latency`` after the instant it describes) and a speed
  column with its own white error;
- the bridge's mid-span acceleration (300 Hz).

Pure core: arrays in, dataclasses out; no file access.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import scipy.signal

from vbisi.field import (
    ROLES,
    BridgeLog,
    BridgeSite,
    GpsLog,
    PreprocessOptions,
    RawSession,
    SensorLog,
    VehicleSpec,
)
from vbisi.field.geodesy import enu_to_geodetic
from vbisi.model.params import GRAVITY, Beam, HalfCar
from vbisi.synth.independent import CoupledResult, vehicle_frequencies_hz
from vbisi.synth.raw import _lowpass_resample, _random_rotation_with_tilt

BODY_NOISE = 0.02
"""White noise on the body sensors, m/s^2 per axis."""
AXLE_NOISE = 0.05
"""White noise on the axle sensors, m/s^2 per axis."""


def exact_run(
    result: CoupledResult, length: float, *, lead: float = 10.0, noise_rms=None, rng=None
) -> dict[str, np.ndarray]:
    """The crossing cut as ``vbisi preprocess`` cuts it (front axle from ``-lead``, rear axle
    to ``length + lead``), exact positions, exact or noisy accelerations.

    Parameters
    ----------
    result : CoupledResult
    length : float
        Span, m.
    lead : float
        m.
    noise_rms : sequence of 4 float, optional
        White noise per channel (m/s^2), drawn from ``rng``.
    rng : numpy.random.Generator, optional

    Returns
    -------
    dict
        Run columns ``t`` (from 0), ``x1``, ``x2``, ``acc_s1``, ``acc_s2``, ``acc_u1``,
        ``acc_u2``.
    """
    x = result.x_axles
    keep = (x[:, 0] >= -lead) & (x[:, 1] <= length + lead)
    idx = np.flatnonzero(keep)
    acc = result.zdd[idx].copy()
    if noise_rms is not None:
        acc += rng.standard_normal(acc.shape) * np.asarray(noise_rms, dtype=float)
    t = result.t[idx] - result.t[idx[0]]
    cols = {"t": t, "x1": x[idx, 0], "x2": x[idx, 1]}
    for j, name in enumerate(("acc_s1", "acc_s2", "acc_u1", "acc_u2")):
        cols[name] = acc[:, j]
    return cols


def synthesize_session(
    result: CoupledResult,
    vehicle: HalfCar,
    beam: Beam,
    rng: np.random.Generator,
    *,
    gravity: float = GRAVITY,
    stand_s: float = 6.0,
    runup_accel: float = 1.2,
    rates: tuple[float, float, float, float] = (200.0, 250.0, 500.0, 500.0),
    tilt_range_deg: tuple[float, float] = (2.0, 6.0),
    noise_rms: tuple[float, float, float, float] = (BODY_NOISE, BODY_NOISE, AXLE_NOISE, AXLE_NOISE),
    bias_rms: float = 0.02,
    horizontal_rms: float = 0.05,
    engine: bool = True,
    engine_amplitude: tuple[float, float, float, float] = (0.06, 0.05, 0.08, 0.08),
    hop_amplitude: tuple[float, float, float, float] = (0.02, 0.02, 0.06, 0.06),
    gps_rate: float = 10.0,
    gps_sigma: float = 1.5,
    gps_bias: float | None = None,
    gps_walk: float = 0.05,
    latency_s: float | None = None,
    speed_sigma: float = 0.1,
    gps_offset: float = 1.0,
    origin: tuple[float, float] = (36.0800, 140.1000),
    heading_deg: float | None = None,
    altitude: float = 25.0,
    t0: float = 2000.0,
    start_jitter_s: float = 0.5,
    bridge_rate: float = 300.0,
    bridge_noise: float = 2e-4,
    lead: float = 10.0,
) -> tuple[RawSession, dict[str, Any]]:
    """A raw field session of a simulated crossing, and the truth of what went into it.

    Parameters
    ----------
    result : CoupledResult
        From :func:`vbisi.synth.independent.simulate_crossing` (1 kHz, starting at speed on a flat
        road).
    vehicle : HalfCar
        The simulated vehicle (for the engine's axle-hop line and the session's M, D).
    beam : Beam
        The simulated bridge (its span).
    rng : numpy.random.Generator
        Every random draw.
    gps_bias : float, optional
        Constant along-track GPS bias, m (default: ``+-U(0.2, 0.4)``).
    gps_walk : float
        Random-walk intensity of the along-track bias, m/sqrt(s).
    latency_s : float, optional
        GPS receiver latency, s (default: ``U(0.05, 0.2)``).
    heading_deg : float, optional
        Direction of travel (default: uniform).
    engine : bool
        Add the two engine lines.
    Other parameters
        As in :func:`vbisi.synth.synthesize_raw`.

    Returns
    -------
    session : RawSession
        ``truth`` left ``None`` (see the second value).
    truth : dict
        JSON-able: parameters, timeline, sensors, GPS error model.
    """
    g = float(gravity)
    D = float(vehicle.wheelbase)
    L = float(beam.length)
    dt = float(result.t[1] - result.t[0])
    v0 = float(result.v_axles[0, 0])
    x_sim = result.x_axles[:, 0]
    if gps_bias is None:
        gps_bias = float(rng.choice([-1.0, 1.0]) * rng.uniform(0.2, 0.4))
    if latency_s is None:
        latency_s = float(rng.uniform(0.05, 0.2))
    if heading_deg is None:
        heading_deg = float(rng.uniform(0.0, 360.0))

    # timeline: standing, run-up (raised-cosine acceleration), then the simulation
    runup = 2.0 * v0 / runup_accel
    n_pre = round((stand_s + runup) / dt)
    runup = n_pre * dt - stand_s
    t_move = t0 + n_pre * dt
    tau = t0 + dt * np.arange(n_pre + result.t.size)
    x_stop = float(x_sim[0] - 0.5 * v0 * runup)
    u = np.clip((tau[:n_pre] - (t0 + stand_s)) / runup, 0.0, 1.0)
    x1 = np.empty(tau.size)
    v1 = np.empty(tau.size)
    a_long = np.zeros(tau.size)
    x1[:n_pre] = x_stop + v0 * runup * (0.5 * u**2 + (np.cos(2 * np.pi * u) - 1) / (4 * np.pi**2))
    v1[:n_pre] = v0 * (u - np.sin(2 * np.pi * u) / (2 * np.pi))
    a_long[:n_pre] = np.where(u > 0, (v0 / runup) * (1 - np.cos(2 * np.pi * u)), 0.0)
    x1[n_pre:] = x_sim
    v1[n_pre:] = result.v_axles[:, 0]
    a_long[n_pre:] = result.a_long
    a_vert = np.zeros((tau.size, 4))
    a_vert[n_pre:] = result.zdd
    moving = (tau >= t0 + stand_s).astype(float)

    # sensors
    f_hop = float(np.mean(vehicle_frequencies_hz(vehicle)[2:]))
    sos_h = scipy.signal.butter(4, [0.5, 20.0], btype="bandpass", fs=1 / dt, output="sos")
    t_end = float(tau[-1])
    sensors: dict[str, SensorLog] = {}
    sens_truth: dict[str, Any] = {}
    for j, role in enumerate(ROLES):
        tilt = float(rng.uniform(*tilt_range_deg))
        rot = _random_rotation_with_tilt(rng, tilt)
        lines = []
        vert = np.zeros(tau.size)
        if engine:
            for f_line, amp in ((13.0, engine_amplitude[j]), (f_hop, hop_amplitude[j])):
                ph = float(rng.uniform(0, 2 * np.pi))
                vert += amp * np.sin(2 * np.pi * f_line * tau + ph)
                lines.append({"hz": f_line, "amplitude": float(amp), "phase_rad": ph})
        h = scipy.signal.sosfiltfilt(sos_h, rng.standard_normal((tau.size, 2)), axis=0)
        h *= horizontal_rms / max(float(np.std(h)), 1e-300)
        f_world = np.column_stack(
            [a_long + moving * h[:, 0] + 0.3 * vert, moving * h[:, 1] + 0.2 * vert, g + a_vert[:, j] + vert]
        )
        f_sensor = rot.inv().apply(f_world)
        fs = float(rates[j])
        start = t0 + rng.uniform(0, start_jitter_s)
        stop = t_end - rng.uniform(0, 0.4 * start_jitter_s)
        ts = start + np.arange(math.floor((stop - start) * fs) + 1) / fs
        y = _lowpass_resample(tau, f_sensor, fs, ts)
        bias = rng.normal(0.0, bias_rms, size=3)
        y += bias + rng.standard_normal(y.shape) * noise_rms[j]
        sensors[role] = SensorLog(ts, y, source=f"acc_{role}.csv")
        sens_truth[role] = {
            "rate_hz": fs,
            "tilt_deg": tilt,
            "rotation": rot.as_matrix().tolist(),
            "noise_rms": float(noise_rms[j]),
            "bias": bias.tolist(),
            "engine_lines": lines,
        }

    # GPS: antenna track along `heading_deg`, bias along track, latency, white error
    psi = math.radians(heading_deg)
    direction = np.array([math.sin(psi), math.cos(psi)])
    k0 = math.ceil(t0 * gps_rate - 1e-9)
    k1 = math.floor(t_end * gps_rate + 1e-9)
    tg = np.arange(k0, k1 + 1) / gps_rate
    walk = np.cumsum(rng.normal(0.0, gps_walk * math.sqrt(1.0 / gps_rate), tg.size))
    walk -= walk[0]
    bias_t = gps_bias + walk
    t_true = np.clip(tg - latency_s, tau[0], tau[-1])
    xa = np.interp(t_true, tau, x1) + gps_offset + bias_t
    enu = np.zeros((tg.size, 3))
    enu[:, :2] = xa[:, None] * direction[None, :] + rng.normal(0.0, gps_sigma, (tg.size, 2))
    enu[:, 2] = altitude
    lat0, lon0 = origin
    lat, lon, alt = enu_to_geodetic(enu, lat0, lon0, 0.0)
    alt = alt + rng.normal(0.0, 2.0 * gps_sigma, tg.size)
    speed = np.maximum(np.interp(t_true, tau, v1) + rng.normal(0, speed_sigma, tg.size), 0.0)
    gps = GpsLog(tg, lat, lon, alt, speed, source="gps.csv")
    end_enu = np.array([[L * direction[0], L * direction[1], 0.0]])
    lat_e, lon_e, _ = enu_to_geodetic(end_enu, lat0, lon0, 0.0)
    site = BridgeSite((lat0, lon0), (float(lat_e[0]), float(lon_e[0])), L, source="session.toml")

    # bridge sensor (mid-span; at rest before the run)
    kb0 = math.ceil(t0 * bridge_rate - 1e-9)
    kb1 = math.floor(t_end * bridge_rate + 1e-9)
    tb = np.arange(kb0, kb1 + 1) / bridge_rate
    ab_sess = np.concatenate([np.zeros(n_pre), result.a_mid])
    ab = _lowpass_resample(tau, ab_sess, bridge_rate, tb)
    ab = g + ab + rng.standard_normal(tb.size) * bridge_noise
    bridge_log = BridgeLog(tb, ab, source="bridge_acc.csv")

    session = RawSession(
        sensors=sensors,
        gps=gps,
        vehicle=VehicleSpec(float(vehicle.total_mass), D, float(gps_offset)),
        bridge=site,
        options=PreprocessOptions(rate=1000.0, lead=lead, gravity=g),
        bridge_acc=bridge_log,
    )
    truth = dict(result.truth)
    truth.update(
        {
            "vehicle": vehicle.to_dict(),
            "vehicle_frequencies_hz": vehicle_frequencies_hz(vehicle).tolist(),
            "beam": beam.to_dict(),
            "bridge_frequencies_hz": np.asarray(result.bridge_frequencies_hz).tolist(),
            "fine_elements": int(result.n_elements),
            "gravity": g,
            "timeline": {
                "t_stand": [float(t0), float(t0 + stand_s)],
                "t_move": float(t_move),
                "x_stop": x_stop,
                "runup_s": float(runup),
                "v0": v0,
                "speed_min": float(np.min(result.v_axles[:, 0])),
                "speed_max": float(np.max(result.v_axles[:, 0])),
            },
            "sensors": sens_truth,
            "axle_hop_hz": f_hop,
            "horizontal_rms": horizontal_rms,
            "gps": {
                "rate_hz": gps_rate,
                "sigma": gps_sigma,
                "bias": float(gps_bias),
                "walk_m_per_sqrt_s": gps_walk,
                "bias_range": [float(np.min(bias_t)), float(np.max(bias_t))],
                "latency_s": float(latency_s),
                "speed_sigma": speed_sigma,
                "offset": gps_offset,
                "heading_deg": heading_deg,
            },
        }
    )
    return session, truth
