"""Axle delays under braking (vbisi.field.track.axle_delays).

Truth: a sine-sum road seen by two rigid wheels a wheelbase apart, moved by the independent
generator's speed profile (:class:`vbisi.synth.independent.SpeedProfile`, a smooth 20 % braking over
20 m); the axles' accelerations are the road's second time derivative in closed form
(``r''(x) v^2 + r'(x) a``) and the exact delay is the time the front axle takes to cover the
wheelbase, ``t(x1 + D) - t1``.
"""

from __future__ import annotations

import numpy as np
import pytest

from vbisi.field import axle_delays
from vbisi.synth.independent import SpeedProfile

D = 3.3
RATE = 1000.0


def _road(seed: int):
    """Elevation and its first two derivatives of a sum of sines, 0.15-8 m wavelengths."""
    rng = np.random.default_rng(seed)
    lam = np.geomspace(0.15, 8.0, 60)
    amp = 2e-4 * lam  # ~ uneven road: longer waves higher
    k = 2 * np.pi / lam
    ph = rng.uniform(0, 2 * np.pi, lam.size)

    def deriv(x, n):
        arg = np.outer(x, k) + ph
        if n == 1:
            return np.cos(arg) @ (amp * k)
        return -np.sin(arg) @ (amp * k**2)

    return deriv


def _crossing(seed=3, v0=9.5, braking=-0.2):
    prof = SpeedProfile(-20.0, v0, ((0.0, 20.0, braking),), x_end=80.0)
    t = np.arange(0.0, prof.time_at(40.0), 1.0 / RATE)
    x1, v, a = prof.kinematics(t)
    d = _road(seed)

    def acc(x):  # d^2/dt^2 r(x(t)) for a wheel at x(t) = x1(t) - offset
        return d(x, 2) * v**2 + d(x, 1) * a

    return prof, t, x1, v, acc(x1), acc(x1 - D)


def _errors_mm(prof, x1_of, d):
    """Delay error, converted to distance (mm), of each window."""
    x_front = np.interp(d.t, x1_of[0], x1_of[1])
    exact = np.array([prof.time_at(x + D) for x in x_front]) - d.t
    v = np.interp(d.t, x1_of[0], x1_of[2])
    return 1000 * (d.tau - exact) * v, x_front


@pytest.mark.parametrize("braking", [-0.2, 0.15])
def test_axle_delays_exact_under_a_speed_change(braking):
    """A smooth 20 % braking (15 % acceleration) inside the windows: the delays stay exact.
    (The time-domain correlation with a linear stretch was off by up to 2-3 cm there.)"""
    prof, t, x1, v, af, ar = _crossing(braking=braking)
    d = axle_delays(t, af, ar, v, D)
    e, x = _errors_mm(prof, (t, x1, v), d)
    assert d.t.size > 30
    on = (x > -2) & (x < 22)  # where the speed changes
    assert on.sum() > 10
    assert np.sqrt(np.mean(e**2)) < 0.5, e
    assert np.max(np.abs(e)) < 1.5, e


def test_axle_delays_tolerate_an_approximate_speed():
    """The speed given (GPS) 1 % off and wobbling by 0.04 m/s at 1.5 Hz: the correlation runs
    along the distance that speed covers, whose error shifts both axles alike; what remains is
    the lag's curvature over a window (``W^2 L'' / 24``, W = 0.25 s: about 2 mm here for a lag
    error ``L`` of 8 mm amplitude at 1.5 Hz), which preprocessing's second pass along the
    refitted track takes out."""
    prof, t, x1, v, af, ar = _crossing()
    v_gps = 1.01 * v + 0.04 * np.sin(2 * np.pi * 1.5 * t + 0.3)
    d = axle_delays(t, af, ar, v_gps, D)
    e, _ = _errors_mm(prof, (t, x1, v), d)
    assert d.t.size > 30
    assert np.sqrt(np.mean(e**2)) < 2.5, e
    assert np.max(np.abs(e)) < 5.0, e


def test_axle_delay_sigma_follows_the_noise():
    """With white noise on both axles each window's standard deviation (``sigma=0``: no floor)
    comes from its correlation peak: it grows with the noise and describes the scatter."""
    prof, t, x1, v, af, ar = _crossing()
    rng = np.random.default_rng(5)
    scale = np.std(af)
    out = {}
    for level in (0.1, 0.3):
        d = axle_delays(
            t,
            af + level * scale * rng.standard_normal(t.size),
            ar + level * scale * rng.standard_normal(t.size),
            v,
            D,
            sigma=0.0,
            step_s=0.25,  # windows apart: independent errors
        )
        e, _ = _errors_mm(prof, (t, x1, v), d)
        z = e / (1000 * d.sigma)
        out[level] = float(np.median(d.sigma))
        assert 0.4 < np.sqrt(np.mean(z**2)) < 2.5, (level, z)
    assert out[0.3] > 2 * out[0.1]
