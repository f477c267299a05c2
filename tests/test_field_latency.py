"""GPS latency against the accelerometers (:func:`vbisi.field.track.gps_latency`).

The truth is a closed-form trajectory: at rest, a raised-cosine run-up from standstill, constant
speed and a smoothstep braking, seen by two sensors turned by their own headings. The GPS
describes it ``TAU`` late. The stationary segment handed to the estimator runs ``overrun``
seconds into the run-up (as ``vbisi preprocess``'s detection does on a gentle start: the
vehicle creeps below its speed threshold); the levelled horizontal accelerations are zero-mean
over that segment, as the levelling makes them, so they carry a constant bias.
"""

from __future__ import annotations

import numpy as np
import pytest

from vbisi.field import GpsLog
from vbisi.field.track import gps_latency

TAU = 0.12
STAND, RUNUP, V0 = 6.0, 14.0, 8.0
BRAKE, BRAKE_S, DV = 26.0, 4.0, -0.2


def _motion(t):
    """Position (m), speed (m/s), acceleration (m/s^2) at ``t`` (s), in closed form."""
    t = np.asarray(t, dtype=float)
    u = np.clip((t - STAND) / RUNUP, 0.0, 1.0)
    x = V0 * RUNUP * (0.5 * u**2 + (np.cos(2 * np.pi * u) - 1) / (4 * np.pi**2))
    v = V0 * (u - np.sin(2 * np.pi * u) / (2 * np.pi))
    a = np.where((u > 0) & (u < 1), (V0 / RUNUP) * (1 - np.cos(2 * np.pi * u)), 0.0)
    after = np.maximum(t - STAND - RUNUP, 0.0)
    x = x + V0 * after
    # braking by DV * V0: v = V0 (1 + DV S(s)), S(s) = 3 s^2 - 2 s^3, s = (t - BRAKE) / BRAKE_S
    s = np.clip((t - BRAKE) / BRAKE_S, 0.0, 1.0)
    v = v + V0 * DV * (3 * s**2 - 2 * s**3)
    a = a + V0 * DV * 6 * s * (1 - s) / BRAKE_S
    x = x + V0 * DV * BRAKE_S * (s**3 - 0.5 * s**4) + V0 * DV * np.maximum(t - BRAKE - BRAKE_S, 0.0)
    return x, v, a


def _case(overrun, speed=True, seed=3):
    rng = np.random.default_rng(seed)
    t = np.arange(0.0, 36.0, 1e-3)
    _, _, a = _motion(t)
    still = (int(0.5 / 1e-3), int((STAND + overrun) / 1e-3))
    cols = []
    for psi in (0.4, 2.5):  # two sensors, each turned by its own heading
        h = np.column_stack([a * np.cos(psi), a * np.sin(psi)])
        h += rng.normal(0.0, 0.02, h.shape)
        cols.append(h - h[still[0] : still[1]].mean(axis=0))  # levelled: zero mean there
    tg = np.arange(0.0, 36.0, 0.1)
    x, v, _ = _motion(tg - TAU)
    n = tg.size
    gps = GpsLog(
        tg,
        np.full(n, 36.0),
        np.full(n, 140.0),
        np.zeros(n),
        np.maximum(v + rng.normal(0.0, 0.02, n), 0.0) if speed else None,
    )
    return t, np.concatenate(cols, axis=1), still, gps, x + 0.3 + rng.normal(0.0, 0.05, n)


@pytest.mark.parametrize("seed", [3, 4])
@pytest.mark.parametrize("speed", [True, False])
def test_latency_with_a_clean_stationary_segment(speed, seed):
    lat = gps_latency(*_case(0.0, speed, seed))
    assert np.isfinite(lat.sigma)
    assert lat.tau == pytest.approx(TAU, abs=max(3 * lat.sigma, 0.004))


@pytest.mark.parametrize("seed", [3, 4])
@pytest.mark.parametrize("speed", [True, False])
def test_latency_unbiased_when_the_stationary_segment_runs_into_the_run_up(speed, seed):
    args = _case(3.0, speed, seed)
    lat = gps_latency(*args)
    assert lat.tau == pytest.approx(TAU, abs=max(3 * lat.sigma, 0.004))
    # without the drift term the levelling's bias moves the latency (the failure mode)
    old = gps_latency(*args, drift=False)
    assert abs(old.tau - TAU) > 5 * max(3 * lat.sigma, 0.004)
