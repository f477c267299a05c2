"""The exact modal recurrence (vbisi.model.integration.exact_modal) against closed forms.

Each damped unit-mass mode ``q'' + c q' + w^2 q = f`` is stepped by the exact state transition
for a load linear between samples. For a load that is linear between samples (a step, a ramp,
free vibration) the samples are the closed-form solution to rounding at any ``w dt``; for a
smooth load the only error is the load's linear interpolation, bounded in closed form below.
Average-acceleration Newmark, on the same problems, shows its period error ``(w dt)^2 / 12``.
"""

from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg

from vbisi.inverse import compiled
from vbisi.model.integration import exact_modal, modal_coefficients, modal_response, newmark_modal

# The model's coefficients (scipy's expm of a scaled augmented matrix) and the compiled
# objective's own (a Taylor series with scaling and doubling): two algorithms, one answer.
COEFFICIENTS = pytest.mark.parametrize("coefficients", [modal_coefficients, compiled.modal_coefficients])


def _coefficients_by_expm(w2: float, c: float, dt: float) -> np.ndarray:
    """The eight coefficients from scipy's expm of the unscaled augmented system [q, v, f, f']."""
    E = np.array([[0.0, 1.0, 0.0, 0.0], [-w2, -c, 1.0, 0.0], [0.0, 0.0, 0.0, 1.0], [0.0, 0.0, 0.0, 0.0]])
    e = scipy.linalg.expm(E * dt)
    # s(dt) = Phi s0 + P f0 + Q (f1 - f0) / dt
    P, Q = e[:2, 2], e[:2, 3] / dt
    return np.array([e[0, 0], e[0, 1], e[1, 0], e[1, 1], P[0] - Q[0], Q[0], P[1] - Q[1], Q[1]])


@pytest.mark.parametrize(
    ("w", "zeta"),
    [(2 * np.pi * 18.6, 0.02), (2 * np.pi * 3.05, 0.0), (50.0, 1.0), (300.0, 4.0), (2e4, 0.3), (1e-3, 0.0)],
)
@COEFFICIENTS
def test_coefficients_equal_the_matrix_exponential(w, zeta, coefficients):
    """Under-, un-, critically and over-damped, a stiff mode (w dt = 20) and a near-rigid one."""
    dt = 1e-3
    got = coefficients(np.array([w * w]), np.array([2 * zeta * w]), dt, True)[:, 0]
    ref = _coefficients_by_expm(w * w, 2 * zeta * w, dt)
    scale = np.array([1.0, dt, 1.0 / dt, 1.0, dt * dt, dt * dt, dt, dt])  # each entry's natural size
    np.testing.assert_allclose(got / scale, ref / scale, rtol=0, atol=1e-13)


@COEFFICIENTS
def test_zero_mode_is_a_free_mass(coefficients):
    """w = c = 0 (the compiled path's padding modes): q'' = f, exact for a linear load."""
    dt = 1e-3
    got = coefficients(np.zeros(1), np.zeros(1), dt, True)[:, 0]
    np.testing.assert_allclose(got, [1.0, dt, 0.0, 1.0, dt * dt / 3, dt * dt / 6, dt / 2, dt / 2], rtol=1e-14)


def _step_response(w, zeta, P, t):
    """q'' + 2 zeta w q' + w^2 q = P for t >= 0, from rest (underdamped)."""
    s, wd = zeta * w, w * np.sqrt(1 - zeta**2)
    x = P / w**2 * (1 - np.exp(-s * t) * (np.cos(wd * t) + s / wd * np.sin(wd * t)))
    v = P / w**2 * np.exp(-s * t) * (w**2 / wd) * np.sin(wd * t)
    return x, v


def _ramp_response(w, zeta, r, t):
    """q'' + 2 zeta w q' + w^2 q = r t from rest: particular (r / w^2)(t - c / w^2) + free decay."""
    c, s, wd = 2 * zeta * w, zeta * w, w * np.sqrt(1 - zeta**2)
    A = r * c / w**4
    B = (s * A - r / w**2) / wd
    e = np.exp(-s * t)
    x = r / w**2 * (t - c / w**2) + e * (A * np.cos(wd * t) + B * np.sin(wd * t))
    v = r / w**2 + e * ((-s * A + wd * B) * np.cos(wd * t) + (-s * B - wd * A) * np.sin(wd * t))
    return x, v


@pytest.mark.parametrize("w_dt", [0.117, 0.5, 1.5])
def test_step_and_ramp_loads_are_exact_at_any_step(w_dt):
    """A step and a ramp are linear between samples: the samples are the closed form to 1e-10.

    Three modes per call (18.6 Hz at 1 ms is w dt = 0.117); Newmark on the same step misses
    the undamped step response by its phase error, (w dt)^3 / 12 rad per step times the 1000
    steps here (until that reaches the amplitude).
    """
    w, zeta = 2 * np.pi * 18.6, 0.02
    dt = w_dt / w
    n = 1000
    t = np.arange(n) * dt
    f = np.column_stack([np.full(n, 3.0), 2.0 * t, np.full(n, -1.0)])
    zetas = np.array([zeta, 0.1, 0.0])
    r = exact_modal(np.full(3, w * w), 2 * zetas * w, f, dt)
    for j, (x, v) in enumerate(
        [_step_response(w, zeta, 3.0, t), _ramp_response(w, 0.1, 2.0, t), _step_response(w, 0.0, -1.0, t)]
    ):
        xs, vs = np.max(np.abs(x)), np.max(np.abs(v))
        assert np.max(np.abs(r.x[:, j] - x)) <= 1e-10 * xs, j
        assert np.max(np.abs(r.v[:, j] - v)) <= 1e-10 * vs, j
        # the acceleration is the equation of motion at the sample
        a = f[:, j] - 2 * zetas[j] * w * r.v[:, j] - w * w * r.x[:, j]
        assert np.max(np.abs(r.a[:, j] - a)) <= 1e-12 * np.max(np.abs(f[:, j])) + 1e-12 * w * w * xs
    nm = newmark_modal(np.full(3, w * w), 2 * zetas * w, f, dt)
    x, _ = _step_response(w, 0.0, -1.0, t)  # undamped: the phase error is not damped away
    phase = min(n * w_dt**3 / 12, 1.0)  # rad, until the error saturates at the amplitude
    assert np.max(np.abs(nm.x[:, 2] - x)) > 0.1 * phase * np.max(np.abs(x))


def test_undamped_free_vibration_has_no_period_error():
    """x0 = 1: x_k = cos(w k dt) over 1000 periods at w dt = 0.2, where Newmark is off by > 0.5."""
    w, dt = 20.0, 0.01
    n = int(1000 * 2 * np.pi / (w * dt)) + 1
    t = np.arange(n) * dt
    f = np.zeros((n, 1))
    r = exact_modal(np.array([w * w]), np.zeros(1), f, dt, np.array([1.0]), np.array([0.0]))
    np.testing.assert_allclose(r.x[:, 0], np.cos(w * t), rtol=0, atol=1e-10)
    np.testing.assert_allclose(r.v[:, 0], -w * np.sin(w * t), rtol=0, atol=1e-10 * w)
    nm = newmark_modal(np.array([w * w]), np.zeros(1), f, dt, np.array([1.0]), np.array([0.0]))
    assert np.max(np.abs(nm.x[:, 0] - np.cos(w * t))) > 0.5


def _harmonic_response(w, zeta, F, W, t):
    """q'' + 2 zeta w q' + w^2 q = F sin(W t) from rest: steady state plus the free decay."""
    c, s, wd = 2 * zeta * w, zeta * w, w * np.sqrt(1 - zeta**2)
    X = F / (w * w - W * W + 1j * c * W)
    xs = np.imag(X * np.exp(1j * W * t))
    A = -np.imag(X)
    B = (s * A - np.imag(1j * W * X)) / wd
    return xs + np.exp(-s * t) * (A * np.cos(wd * t) + B * np.sin(wd * t))


def test_harmonic_load_within_the_interpolation_bound():
    """A smooth load: the error is the response to the linear interpolation's error.

    ``|f - f_lin| <= F W^2 dt^2 / 8`` in each step, and a damped mode's impulse response
    integrates to at most ``1 / (s wd)`` in absolute value, so ``|x - x_k| <= F W^2 dt^2 /
    (8 s wd)``. Newmark, at the same step, moves the resonance by its period error (0.02 Hz
    of a 0.74 Hz half-power band here): more than ten times that bound.
    """
    w, zeta, dt = 2 * np.pi * 18.6, 0.02, 1e-3
    F, W = 1.0, 2 * np.pi * 18.3  # near resonance
    n = 4000
    t = np.arange(n) * dt
    f = (F * np.sin(W * t))[:, None]
    x = _harmonic_response(w, zeta, F, W, t)
    bound = F * W * W * dt * dt / (8 * zeta * w * w * np.sqrt(1 - zeta**2))
    r = exact_modal(np.array([w * w]), np.array([2 * zeta * w]), f, dt)
    err = np.max(np.abs(r.x[:, 0] - x))
    assert err <= bound
    nm = newmark_modal(np.array([w * w]), np.array([2 * zeta * w]), f, dt)
    assert np.max(np.abs(nm.x[:, 0] - x)) > 10 * bound


def _moving_force_series(L, EI, rhoA, zeta, P, v, t, x, n_modes):
    """Deflection at ``x`` of a simply supported beam under a constant force P moving at v.

    The modal series (Fryba): mode n, ``sin(n pi x / L)``, ``w_n = (n pi / L)^2 sqrt(EI / rhoA)``,
    load ``(2 P / (rhoA L)) sin(n pi v t / L)`` while on the span (0 <= t <= L / v), free
    vibration after; each mode in closed form (:func:`_harmonic_response`, then free decay).
    """
    T = L / v
    y = np.zeros_like(t)
    for k in range(1, n_modes + 1):
        w = (k * np.pi / L) ** 2 * np.sqrt(EI / rhoA)
        W = k * np.pi * v / L
        F = 2 * P / (rhoA * L)
        s, wd = zeta * w, w * np.sqrt(1 - zeta**2)
        on = t <= T
        q = np.empty_like(t)
        q[on] = _harmonic_response(w, zeta, F, W, t[on])
        # state at T from the closed form (derivative by the same formula's parts)
        c = 2 * zeta * w
        X = F / (w * w - W * W + 1j * c * W)
        A = -np.imag(X)
        B = (s * A - np.imag(1j * W * X)) / wd
        e = np.exp(-s * T)
        xT = np.imag(X * np.exp(1j * W * T)) + e * (A * np.cos(wd * T) + B * np.sin(wd * T))
        vT = np.imag(1j * W * X * np.exp(1j * W * T)) + e * (
            (-s * A + wd * B) * np.cos(wd * T) + (-s * B - wd * A) * np.sin(wd * T)
        )
        tau = t[~on] - T
        q[~on] = np.exp(-s * tau) * (xT * np.cos(wd * tau) + (vT + s * xT) / wd * np.sin(wd * tau))
        y += q * np.sin(k * np.pi * x / L)
    return y


def test_moving_force_on_the_stiff_bridge_has_no_phase_drift():
    """The 18.6 Hz bridge (30.88 m, EI 3.19e12, rhoA 2.5e4) under a 100 kN force at 8.125 m/s.

    Modal forces of the series, sampled at 1 ms (the identification's step). The exact
    recurrence's error is bounded by the load interpolation (sum over modes of the bound in
    :func:`test_harmonic_load_within_the_interpolation_bound`, loads zero at the entry and exit
    samples); Newmark's error is far larger, and its free vibration after the crossing runs
    ``(w dt)^2 / 12`` = 1.1e-3 slow where the exact recurrence's has the beam's frequency.
    """
    L, EI, rhoA, zeta, P = 30.88, 3.19e12, 2.5e4, 0.02, -1e5
    dt, steps_on = 1e-3, 3800
    v = L / (steps_on * dt)  # entry and exit on samples
    n = steps_on + 2000
    t = np.arange(n) * dt
    n_modes = 3
    ks = np.arange(1, n_modes + 1)
    w = (ks * np.pi / L) ** 2 * np.sqrt(EI / rhoA)
    assert w[0] / (2 * np.pi) == pytest.approx(18.6, rel=2e-3)
    W = ks * np.pi * v / L
    F = 2 * P / (rhoA * L)
    f = F * np.sin(np.outer(t, W))
    f[t > steps_on * dt] = 0.0
    f[steps_on] = 0.0  # sin(n pi) is zero; exactly
    shape = np.sin(ks * np.pi / 2)
    y = _moving_force_series(L, EI, rhoA, zeta, P, v, t, L / 2, n_modes)
    bound = float(np.sum(np.abs(F) * W**2 * dt**2 / (8 * zeta * w**2 * np.sqrt(1 - zeta**2))))
    for method in ("exact", "newmark"):
        q = modal_response(w**2, 2 * zeta * w, f, dt, method)
        err = np.max(np.abs(q.x @ shape - y))
        if method == "exact":
            assert err <= bound
        else:
            assert err > 10 * bound
    # The free vibration after the force has left: its frequency, from the two-term
    # recurrence x_{k+1} = a x_k + b x_{k-1} that a sampled damped sinusoid obeys exactly
    # (a = 2 exp(-s dt) cos(wd dt), b = -exp(-2 s dt)), fitted to mode 1 by least squares.
    after = np.flatnonzero(t > steps_on * dt)
    wd = w[0] * np.sqrt(1 - zeta**2)
    for method, expected in (("exact", 0.0), ("newmark", (w[0] * dt) ** 2 / 12)):
        x = modal_response(w**2, 2 * zeta * w, f, dt, method).x[after, 0]
        (a, b), *_ = np.linalg.lstsq(np.column_stack([x[1:-1], x[:-2]]), x[2:], rcond=None)
        freq = np.arccos(a / (2 * np.sqrt(-b))) / dt
        elongation = wd / freq - 1  # period error of the free vibration
        if method == "exact":
            assert abs(elongation) < 1e-7
        else:
            assert elongation == pytest.approx(expected, rel=0.05)


@pytest.mark.parametrize("exact", [True, False])
def test_compiled_coefficients_equal_the_models_for_a_beams_modes(exact):
    """All modes of a 40-element beam at once (w dt 0.02 to 90), exact and Newmark.

    Rayleigh's beta makes the high modes heavily overdamped (cm dt up to 4e4): there the
    compiled Taylor series' doublings lose digits (a11 off by 2e-13 to 7e-13 from a 40-digit
    mpmath expm at cm dt 500-2,000, the model's by 1e-15 to 1e-14), hence 1e-10 here.
    """
    from vbisi.model.bridge import modal_basis
    from vbisi.model.params import Beam

    modes = modal_basis(Beam(30.0, 40, 5.5e10, 1.8e4, alpha=0.7024, beta=0.0052))
    dt = 1e-3
    got = compiled.modal_coefficients(modes.w2, modes.cm, dt, exact)
    ref = modal_coefficients(modes.w2, modes.cm, dt, exact)
    scale = np.array([1.0, dt, 1.0 / dt, 1.0, dt * dt, dt * dt, dt, dt])[:, None]
    np.testing.assert_allclose(got / scale, ref / scale, rtol=0, atol=1e-10)


def test_modal_response_names_its_methods():
    f = np.zeros((10, 1))
    with pytest.raises(ValueError, match="exact"):
        modal_response(np.ones(1), np.zeros(1), f, 1e-3, "rk4")


def test_identification_model_on_independent_data_has_no_stiffness_bias():
    """Exact data of the independent generator (HHT-alpha at 4 kHz, 42 elements), 18.6 Hz bridge.

    J along a common scale of every EI_j, all else at the truth: with Newmark's bridge its
    minimum sits where the model's f1 is raised by Newmark's period error, i.e. the EI scale is
    ``1 + 2 (w1 dt)^2 / 12`` (f1 ~ sqrt(EI)), 2.3e-3 at 1 ms; with the exact recurrence it sits
    at the truth to within a quarter of that (the rest is the 7- vs 42-element model).
    """
    from vbisi.experiments.robustness import BRIDGES, VEHICLES
    from vbisi.inverse.objective import Measurement, Objective
    from vbisi.model.params import Known, pack
    from vbisi.model.road import iso8608_profile
    from vbisi.synth.independent import simulate_crossing
    from vbisi.synth.independent_raw import exact_run

    vehicle, beam = VEHICLES["stiff"], BRIDGES["L30.9-18.6Hz"]
    road = iso8608_profile("A", -60.0, beam.length + vehicle.wheelbase + 60.0, np.random.default_rng(3))
    cols = exact_run(simulate_crossing(vehicle, beam, road, 8.1, x_start=-20.0, x_after=15.0), beam.length)
    acc = np.column_stack([cols[k] for k in ("acc_s1", "acc_s2", "acc_u1", "acc_u2")])
    meas = Measurement(cols["t"], np.column_stack([cols["x1"], cols["x2"]]), acc)
    known, truth = Known.from_truth(vehicle, beam), pack(vehicle, beam)
    w1 = 2 * np.pi * 18.6
    bias = 2 * (w1 * meas.dt) ** 2 / 12
    scales = np.geomspace(0.994, 1.006, 13)
    found = {}
    for method in ("exact", "newmark"):
        obj = Objective(meas, known, bridge_integration=method)
        J = []
        for s in scales:
            theta = truth.copy()
            theta[12:] *= s
            J.append(obj(theta))
        c = np.polyfit(np.log(scales), J, 2)  # a parabola in log EI around the minimum
        assert c[0] > 0
        found[method] = np.exp(-c[1] / (2 * c[0])) - 1
    assert abs(found["exact"]) < 0.25 * bias
    assert found["newmark"] == pytest.approx(bias, rel=0.2)
