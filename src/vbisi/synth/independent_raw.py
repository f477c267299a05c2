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

from typing import Any

import numpy as np

from vbisi.field import (
    ROLES,
    PreprocessOptions,
    RawSession,
    VehicleSpec,
)
from vbisi.model.params import CHANNELS, GRAVITY, Beam, HalfCar
from vbisi.model.simulation import add_noise
from vbisi.synth.independent import CoupledResult, vehicle_frequencies_hz
from vbisi.synth.session import (
    GpsErrors,
    SensorSpec,
    bridge_site,
    runup_timeline,
    synthesize_bridge_acc,
    synthesize_gps,
    synthesize_sensors,
)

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
    acc = result.zdd[idx] if noise_rms is None else add_noise(result.zdd[idx], noise_rms, rng)
    t = result.t[idx] - result.t[idx[0]]
    cols = {"t": t, "x1": x[idx, 0], "x2": x[idx, 1]}
    for j, name in enumerate(CHANNELS):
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
        As in :func:`vbisi.synth.synthesize_raw` (the steps: :mod:`vbisi.synth.session`).

    Returns
    -------
    session : RawSession
        ``truth`` left ``None`` (see the second value).
    truth : dict
        JSON-able: parameters, timeline, sensors, GPS error model.
    """
    g = float(gravity)
    L = float(beam.length)
    dt = float(result.t[1] - result.t[0])
    v0 = float(result.v_axles[0, 0])
    if gps_bias is None:
        gps_bias = float(rng.choice([-1.0, 1.0]) * rng.uniform(0.2, 0.4))
    if latency_s is None:
        latency_s = float(rng.uniform(0.05, 0.2))
    if heading_deg is None:
        heading_deg = float(rng.uniform(0.0, 360.0))
    tl = runup_timeline(
        result.x_axles[:, 0],
        result.v_axles[:, 0],
        result.a_long,
        dt,
        t0=t0,
        stand_s=stand_s,
        runup_accel=runup_accel,
        v0=v0,
        speed="exact",
        moving="time",
    )
    f_hop = float(np.mean(vehicle_frequencies_hz(vehicle)[2:]))
    specs = [
        SensorSpec(
            f"acc_{r}.csv",
            rates[j],
            noise_rms[j],
            bias_rms,
            ((13.0, engine_amplitude[j]), (f_hop, hop_amplitude[j])) if engine else (),
            coherent_lines=True,
        )
        for j, r in enumerate(ROLES)
    ]
    sensors, st = synthesize_sensors(
        rng,
        tl,
        tl.vertical(result.zdd),
        g,
        specs,
        tilt_range_deg=tilt_range_deg,
        horizontal_rms=horizontal_rms,
        start_jitter_s=start_jitter_s,
    )
    sens_truth = {
        r: {**st[r], "rotation": st[r]["rotation"].tolist(), "bias": st[r]["bias"].tolist()} for r in ROLES
    }
    errors = GpsErrors(bias=gps_bias, walk=gps_walk, latency_s=latency_s)
    gps, bias_t = synthesize_gps(
        rng,
        tl,
        rate=gps_rate,
        sigma=gps_sigma,
        speed_sigma=speed_sigma,
        offset=gps_offset,
        origin=origin,
        heading_deg=heading_deg,
        altitude=altitude,
        errors=errors,
    )
    ab_sess = np.concatenate([np.zeros(tl.n_pre), result.a_mid])  # at rest before the run
    bridge_log = synthesize_bridge_acc(
        rng, tl.tau, ab_sess, t0=t0, t_last=tl.t_end, rate=bridge_rate, gravity=g, noise=bridge_noise
    )
    session = RawSession(
        sensors=sensors,
        gps=gps,
        vehicle=VehicleSpec(float(vehicle.total_mass), float(vehicle.wheelbase), float(gps_offset)),
        bridge=bridge_site(origin, heading_deg, L),
        options=PreprocessOptions(rate=1000.0, lead=lead, gravity=g),
        bridge_acc=bridge_log,
    )
    truth = _truth(result, vehicle, beam, tl, g, f_hop, sens_truth, horizontal_rms)
    truth["gps"] = {
        "rate_hz": gps_rate,
        "sigma": gps_sigma,
        "bias": float(gps_bias),
        "walk_m_per_sqrt_s": gps_walk,
        "bias_range": [float(np.min(bias_t)), float(np.max(bias_t))],
        "latency_s": float(latency_s),
        "speed_sigma": speed_sigma,
        "offset": gps_offset,
        "heading_deg": heading_deg,
    }
    return session, truth


def _truth(result, vehicle, beam, tl, g, f_hop, sens_truth, horizontal_rms) -> dict[str, Any]:
    """The session's truth (JSON-able) but its GPS error model."""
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
                "t_stand": [tl.t0, float(tl.t0 + tl.stand_s)],
                "t_move": float(tl.t_move),
                "x_stop": tl.x_stop,
                "runup_s": tl.runup_s,
                "v0": float(result.v_axles[0, 0]),
                "speed_min": float(np.min(result.v_axles[:, 0])),
                "speed_max": float(np.max(result.v_axles[:, 0])),
            },
            "sensors": sens_truth,
            "axle_hop_hz": f_hop,
            "horizontal_rms": horizontal_rms,
        }
    )
    return truth
