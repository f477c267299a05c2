"""Newmark-beta stepping (vbisi.model.integration): fast paths equal the plain definition, and the plain
definition has the closed-form properties of the average-acceleration (trapezoidal) rule.
"""

from __future__ import annotations

import numpy as np
import pytest

from vbisi.model.bridge import beam_matrices, modal_basis, shape_matrix
from vbisi.model.integration import (
    ModalIntegrator,
    NewmarkIntegrator,
    RecurrencePlan,
    exact_modal,
    integrate_acceleration,
    linear_recurrence,
    newmark,
    newmark_modal,
    newmark_reference,
)
from vbisi.model.params import Beam


def _random_system(rng: np.random.Generator, n: int = 4):
    """A random symmetric positive definite M, K and a damping C (not proportional)."""
    A = rng.standard_normal((n, n))
    M = A @ A.T + n * np.eye(n)
    B = rng.standard_normal((n, n))
    K = 1e3 * (B @ B.T + n * np.eye(n))
    G = rng.standard_normal((n, n))
    C = 5.0 * (G @ G.T + np.eye(n))
    return M, C, K


def _rel(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.max(np.abs(a - b)) / np.max(np.abs(b)))


def _assert_same(r1, r2, rtol):
    for name in ("x", "v", "a"):
        err = _rel(getattr(r1, name), getattr(r2, name))
        assert err <= rtol, (name, err)


# ---------------------------------------------------------------------------------------------
# fast paths == reference
# ---------------------------------------------------------------------------------------------


def test_compiled_equals_reference_on_random_damped_system():
    rng = np.random.default_rng(20230101)
    M, C, K = _random_system(rng)
    n_steps = 2000
    f = rng.standard_normal((n_steps, 4)) * 100.0
    x0, v0 = rng.standard_normal(4) * 1e-2, rng.standard_normal(4) * 1e-1
    ref = newmark_reference(M, C, K, f, 1e-3, x0, v0)
    fast = newmark(M, C, K, f, 1e-3, x0, v0)
    _assert_same(fast, ref, 1e-12)
    assert fast.x.shape == fast.v.shape == fast.a.shape == (n_steps, 4)


def test_compiled_equals_reference_with_other_newmark_parameters():
    """Linear acceleration (gamma 1/2, beta 1/6) and a dissipative gamma = 0.6, beta = 0.3025."""
    rng = np.random.default_rng(5)
    M, C, K = _random_system(rng, 3)
    f = rng.standard_normal((500, 3))
    for gamma, beta in ((0.5, 1 / 6), (0.6, 0.3025)):
        ref = newmark_reference(M, C, K, f, 2e-3, gamma=gamma, beta=beta)
        fast = newmark(M, C, K, f, 2e-3, gamma=gamma, beta=beta)
        _assert_same(fast, ref, 1e-12)


def _beam_problem(n_steps: int = 3000, dt: float = 1e-3):
    beam = Beam(30.0, 7, 5.5e10, 1.8e4, alpha=0.7024, beta=0.0052)
    mats = beam_matrices(beam)
    t = np.arange(n_steps) * dt
    x_load = 10.0 * t - 2.0  # a load crossing at 10 m/s, entering after 0.2 s
    P = -1e5 * (1 + 0.1 * np.sin(2 * np.pi * 3 * t))
    f = shape_matrix(x_load, beam.length, beam.n_elements) * P[:, None]
    return beam, mats, f, dt


def test_compiled_equals_reference_on_a_beam():
    _, mats, f, dt = _beam_problem()
    rng = np.random.default_rng(11)
    x0 = rng.standard_normal(14) * 1e-4
    ref = newmark_reference(mats.M, mats.C, mats.K, f, dt, x0)
    fast = newmark(mats.M, mats.C, mats.K, f, dt, x0)
    _assert_same(fast, ref, 1e-12)


def test_modal_equals_full_reference_on_a_beam():
    """With Rayleigh damping the modal transform is exact: Phi q (modal Newmark) == full Newmark.

    Newmark's update is linear and commutes with the change of basis y = Phi q, so the only
    difference is round-off in the eigen-decomposition (asserted to 1e-9 relative).
    """
    beam, mats, f, dt = _beam_problem()
    modes = modal_basis(beam)
    Phi = modes.Phi
    rng = np.random.default_rng(12)
    y0, v0 = rng.standard_normal(14) * 1e-4, rng.standard_normal(14) * 1e-3
    ref = newmark_reference(mats.M, mats.C, mats.K, f, dt, y0, v0)
    # modal initial conditions: q = Phi^T M y (mass-normalised modes)
    q = newmark_modal(modes.w2, modes.cm, f @ Phi, dt, Phi.T @ mats.M @ y0, Phi.T @ mats.M @ v0)
    for name in ("x", "v", "a"):
        err = _rel(getattr(q, name) @ Phi.T, getattr(ref, name))
        assert err <= 1e-9, (name, err)


def test_modal_kernel_equals_reference_per_mode():
    """Each decoupled mode q'' + cm q' + w2 q = f against the plain reference on a 1x1 system."""
    rng = np.random.default_rng(13)
    w2 = np.array([4.0, 400.0, 4e4, 4e6])
    cm = np.array([0.1, 1.0, 5.0, 50.0])
    f = rng.standard_normal((1500, 4))
    q0, qd0 = rng.standard_normal(4), rng.standard_normal(4)
    modal = newmark_modal(w2, cm, f, 1e-3, q0, qd0)
    for i in range(4):
        ref = newmark_reference(
            np.eye(1),
            cm[i : i + 1, None],
            w2[i : i + 1, None],
            f[:, i : i + 1],
            1e-3,
            q0[i : i + 1],
            qd0[i : i + 1],
        )
        for name in ("x", "v", "a"):
            err = _rel(getattr(modal, name)[:, i], getattr(ref, name)[:, 0])
            assert err <= 1e-12, (i, name, err)


# ---------------------------------------------------------------------------------------------
# the reference against closed forms
# ---------------------------------------------------------------------------------------------


def test_integrators_reused_for_other_loads_equal_a_fresh_integration():
    """simulate builds the vehicle's and the bridge's integrators once and calls them each
    coupling iteration: a call must not depend on the calls before it (no state carried over),
    and must be the plain Newmark loop's result."""
    rng = np.random.default_rng(8)
    M, C, K = _random_system(rng, 3)
    dt = 2e-3
    nm = NewmarkIntegrator(M, C, K, dt)
    w2, cm = rng.uniform(10.0, 1e4, 5), rng.uniform(0.0, 3.0, 5)
    modal = {m: ModalIntegrator(w2, cm, dt, m) for m in ("exact", "newmark")}
    for n_steps in (700, 333, 700):  # another length in between: its own plan
        f = rng.standard_normal((n_steps, 3)) * 1e3
        x0, v0 = rng.standard_normal(3) * 1e-3, rng.standard_normal(3) * 1e-2
        _assert_same(nm(f, x0, v0), newmark(M, C, K, f, dt, x0, v0), 0.0)
        _assert_same(nm(f, x0, v0), newmark_reference(M, C, K, f, dt, x0, v0), 1e-12)
        fm = rng.standard_normal((n_steps, 5))
        _assert_same(modal["newmark"](fm), newmark_modal(w2, cm, fm, dt), 0.0)
        plain = newmark_reference(np.eye(5), np.diag(cm), np.diag(w2), fm, dt)
        _assert_same(modal["newmark"](fm), plain, 1e-12)
        _assert_same(modal["exact"](fm), exact_modal(w2, cm, fm, dt), 0.0)


def test_recurrence_plan_equals_stepping_and_checks_its_inputs():
    rng = np.random.default_rng(9)
    A = 0.4 * rng.standard_normal((3, 2, 2))
    plan = RecurrencePlan(A, 100, block=8)
    for _ in range(2):
        w = rng.standard_normal((3, 100, 2))
        s, want = plan(w), np.empty_like(w)
        state = np.zeros((3, 2))
        for k in range(100):  # the definition: s_k = A s_{k-1} + w_k
            state = np.einsum("bij,bj->bi", A, state) + w[:, k]
            want[:, k] = state
        np.testing.assert_allclose(s, want, rtol=0, atol=1e-12 * np.abs(want).max())
        np.testing.assert_array_equal(s, linear_recurrence(A, w, block=8))
    with pytest.raises(ValueError, match="100 steps"):
        plan(np.zeros((3, 99, 2)))


def test_equation_of_motion_holds_at_every_step():
    """Newmark enforces M a_k + C v_k + K x_k = f_k at every step (including k = 0)."""
    rng = np.random.default_rng(14)
    M, C, K = _random_system(rng)
    f = rng.standard_normal((800, 4)) * 10
    for impl in (newmark_reference, newmark):
        r = impl(M, C, K, f, 1e-3, rng.standard_normal(4), rng.standard_normal(4))
        resid = r.a @ M.T + r.v @ C.T + r.x @ K.T - f
        scale = np.max(np.abs(r.x @ K.T))
        assert np.max(np.abs(resid)) <= 1e-11 * scale


def test_undamped_sdof_conserves_energy_exactly():
    """Average acceleration on m x'' + k x = 0 conserves E = (m v^2 + k x^2)/2 to round-off."""
    m, k = 2.0, 800.0  # omega = 20 rad/s
    dt = 0.01  # omega dt = 0.2: a coarse step, where a wrong scheme would drift visibly
    n = 20000  # ~ 640 periods
    for impl in (newmark_reference, newmark):
        r = impl(
            np.array([[m]]),
            np.zeros((1, 1)),
            np.array([[k]]),
            np.zeros((n, 1)),
            dt,
            np.array([0.01]),
            np.array([0.3]),
        )
        E = 0.5 * m * r.v[:, 0] ** 2 + 0.5 * k * r.x[:, 0] ** 2
        assert np.max(np.abs(E / E[0] - 1)) < 1e-12


def test_undamped_sdof_period_elongation_closed_form():
    """Trapezoidal rule: x_k = cos(k theta) exactly for x0 = 1, v0 = 0, tan(theta/2) = w dt/2.

    (The amplification matrix has eigenvalues (1 + i w dt/2)/(1 - i w dt/2), of modulus one and
    argument theta = 2 atan(w dt / 2) < w dt.) Checked over 1000 periods; the exact oscillator
    cos(w t) is far off after that many cycles, so the test distinguishes the two.
    """
    w, dt = 2 * np.pi * 5.0, 2e-3
    periods = 1000
    n = int(periods / 5.0 / dt) + 1
    r = newmark_reference(
        np.eye(1),
        np.zeros((1, 1)),
        np.array([[w * w]]),
        np.zeros((n, 1)),
        dt,
        np.array([1.0]),
        np.array([0.0]),
    )
    theta = 2 * np.arctan(w * dt / 2)
    k = np.arange(n)
    np.testing.assert_allclose(r.x[:, 0], np.cos(k * theta), atol=1e-10)
    np.testing.assert_allclose(r.v[:, 0], -(2 / dt) * np.tan(theta / 2) * np.sin(k * theta), atol=1e-8 * w)
    # the period elongation itself: T_num / T = w dt / theta ~ 1 + (w dt)^2 / 12
    assert (w * dt) / theta - 1 == pytest.approx((w * dt) ** 2 / 12, rel=0.01)
    assert np.max(np.abs(r.x[:, 0] - np.cos(w * k * dt))) > 0.5  # phase error accumulated
    fast = newmark(np.eye(1), np.zeros((1, 1)), np.array([[w * w]]), np.zeros((n, 1)), dt, np.array([1.0]))
    np.testing.assert_allclose(fast.x[:, 0], np.cos(k * theta), atol=1e-10)


def test_damped_sdof_free_decay_matches_the_discrete_closed_form():
    """Damped free vibration: the trapezoidal rule maps each pole s to z = (1 + s dt/2)/(1 - s dt/2).

    x_k is then Re(A z^k) with the continuous poles s = -zeta w +- i w sqrt(1 - zeta^2);
    the amplitude A follows from x0 and x1.
    """
    w, zeta, dt = 2 * np.pi * 3.0, 0.05, 1e-3
    n = 4000
    r = newmark_reference(
        np.eye(1),
        np.array([[2 * zeta * w]]),
        np.array([[w * w]]),
        np.zeros((n, 1)),
        dt,
        np.array([1.0]),
        np.array([0.0]),
    )
    s = -zeta * w + 1j * w * np.sqrt(1 - zeta**2)
    z = (1 + s * dt / 2) / (1 - s * dt / 2)
    # x_k = Re(A z^k) = c1 Re(z^k) + c2 Im(z^k) (real data: conjugate poles)
    k = np.arange(n)
    basis = np.stack([np.real(z**k), np.imag(z**k)], axis=1)
    c = np.linalg.solve(basis[:2], r.x[:2, 0])
    np.testing.assert_allclose(r.x[:, 0], basis @ c, atol=1e-11)


# ---------------------------------------------------------------------------------------------
# integrate_acceleration
# ---------------------------------------------------------------------------------------------


def test_integrate_constant_acceleration_exactly():
    """a = const -> v = v0 + a t, x = x0 + v0 t + a t^2 / 2 (quadratic displacement: exact)."""
    dt, n = 1e-3, 5001
    t = np.arange(n) * dt
    a = np.full((n, 2), [2.5, -9.81])
    vel, disp = integrate_acceleration(a, dt, v0=np.array([1.0, 0.0]), x0=np.array([0.0, 3.0]))
    np.testing.assert_allclose(vel, [1.0, 0.0] + a * t[:, None], atol=1e-12)
    np.testing.assert_allclose(
        disp, [0.0, 3.0] + [1.0, 0.0] * t[:, None] + 0.5 * a * t[:, None] ** 2, atol=1e-11
    )


def test_integrate_linear_acceleration():
    """a = a0 + a1 t: the trapezoidal velocity is exact; the average-acceleration displacement
    gains exactly a1 dt^2 / 12 per unit time (dt^3 a1 (1/4 - 1/6) per step), a closed form.
    """
    dt, n = 2e-3, 3001
    t = np.arange(n) * dt
    a0, a1, v0, x0 = 0.4, -1.7, 0.2, -0.05
    acc = a0 + a1 * t
    vel, disp = integrate_acceleration(acc, dt, v0, x0)
    np.testing.assert_allclose(vel, v0 + a0 * t + a1 * t**2 / 2, atol=1e-12)
    exact = x0 + v0 * t + a0 * t**2 / 2 + a1 * t**3 / 6
    np.testing.assert_allclose(disp, exact + a1 * t * dt**2 / 12, atol=1e-12)
    assert np.max(np.abs(disp - exact)) > 1e-7  # the closed-form error is really there


def test_integrate_acceleration_reproduces_newmark_kinematics():
    """The measured-acceleration integrator uses the same kinematic update as the stepper."""
    rng = np.random.default_rng(21)
    M, C, K = _random_system(rng)
    f = rng.standard_normal((1000, 4))
    x0, v0 = rng.standard_normal(4) * 1e-3, rng.standard_normal(4) * 1e-2
    r = newmark_reference(M, C, K, f, 1e-3, x0, v0)
    vel, disp = integrate_acceleration(r.a, 1e-3, v0, x0)
    assert _rel(vel, r.v) < 1e-10
    assert _rel(disp, r.x) < 1e-10
