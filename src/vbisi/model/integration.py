"""Newmark-beta time stepping (paper Sec. 4.6.1, Eqs. 47-53), effective matrix factorised once.

Step ``k-1 -> k`` for ``M a + C v + K x = f`` (the correction of Eq. 49, docs/method.md):

    x_p = x_{k-1} + dt v_{k-1} + dt^2 (1/2 - beta) a_{k-1}
    v_p = v_{k-1} + dt (1 - gamma) a_{k-1}
    (M + gamma dt C + beta dt^2 K) a_k = f_k - C v_p - K x_p          (Eqs. 51-53)
    x_k = x_p + beta dt^2 a_k,   v_k = v_p + gamma dt a_k

Two implementations of that one step: :func:`newmark_reference` (plain NumPy, the definition) and
the compiled kernels used by default (dense and modal); tests hold them equal to 1e-12.

Average-acceleration Newmark has no amplitude error but a period error: a mode of circular
frequency ``w`` oscillates at ``(2/dt) arctan(w dt/2)``, ``(w dt)^2/12`` slow (1.1e-3 at
18.6 Hz and 1 ms). :func:`exact_modal` integrates decoupled modes without it: the exact
state transition of each damped modal oscillator over one sample step for a load that is
linear between samples (Nigam and Jennings' recurrence, here from the matrix exponential and
the phi-functions of each mode's 2 x 2 state matrix), so its only error is that of the linear
load between samples. It is the identification model's bridge integration (:func:`modal_response`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numba
import numpy as np

from vbisi.base.numba_cache import ensure_writable_cache

ensure_writable_cache()  # before the kernels: numba needs a writable cache folder

GAMMA = 0.5
BETA = 0.25

MODAL_METHODS = ("exact", "newmark")
"""Modal integrations of :func:`modal_response`: the exact recurrence, or Newmark-beta."""


@dataclass(frozen=True)
class Response:
    """A time history. Each array has shape (n_steps, n_dof), time on axis 0.

    Attributes
    ----------
    x, v, a : ndarray
        Displacement, velocity and acceleration.
    """

    x: np.ndarray
    v: np.ndarray
    a: np.ndarray


def _initial_acceleration(M, C, K, f0, x0, v0):
    return np.linalg.solve(M, f0 - C @ v0 - K @ x0)


def newmark_reference(
    M: np.ndarray,
    C: np.ndarray,
    K: np.ndarray,
    f: np.ndarray,
    dt: float,
    x0: np.ndarray | None = None,
    v0: np.ndarray | None = None,
    gamma: float = GAMMA,
    beta: float = BETA,
) -> Response:
    """Plain NumPy Newmark-beta integration (the reference implementation).

    Parameters
    ----------
    M, C, K : ndarray, shape (n, n)
        Constant system matrices.
    f : ndarray, shape (n_steps, n)
        Load at each time step ``t_k = k dt``.
    dt : float
        Time step, s.
    x0, v0 : ndarray, shape (n,), optional
        Initial displacement and velocity (zero by default); the initial acceleration
        satisfies the equation of motion at ``t = 0``.
    gamma, beta : float
        Newmark parameters (average acceleration by default).

    Returns
    -------
    Response
    """
    f = np.asarray(f, dtype=float)
    n_steps, n = f.shape
    x0 = np.zeros(n) if x0 is None else np.asarray(x0, dtype=float)
    v0 = np.zeros(n) if v0 is None else np.asarray(v0, dtype=float)
    import scipy.linalg

    lu = scipy.linalg.lu_factor(M + gamma * dt * C + beta * dt * dt * K)
    x = np.empty((n_steps, n))
    v = np.empty((n_steps, n))
    a = np.empty((n_steps, n))
    x[0], v[0], a[0] = x0, v0, _initial_acceleration(M, C, K, f[0], x0, v0)
    for k in range(1, n_steps):
        xp = x[k - 1] + dt * v[k - 1] + dt * dt * (0.5 - beta) * a[k - 1]
        vp = v[k - 1] + dt * (1 - gamma) * a[k - 1]
        a[k] = scipy.linalg.lu_solve(lu, f[k] - C @ vp - K @ xp)
        x[k] = xp + beta * dt * dt * a[k]
        v[k] = vp + gamma * dt * a[k]
    return Response(x, v, a)


@numba.njit(cache=True)
def _dense_kernel(Ainv, C, K, f, dt, gamma, beta, x, v, a):  # pragma: no cover - compiled
    n_steps, n = f.shape
    xp = np.empty(n)
    vp = np.empty(n)
    rhs = np.empty(n)
    c1 = dt * dt * (0.5 - beta)
    c2 = dt * (1.0 - gamma)
    c3 = beta * dt * dt
    c4 = gamma * dt
    for k in range(1, n_steps):
        for i in range(n):
            xp[i] = x[k - 1, i] + dt * v[k - 1, i] + c1 * a[k - 1, i]
            vp[i] = v[k - 1, i] + c2 * a[k - 1, i]
        for i in range(n):
            s = f[k, i]
            for j in range(n):
                s -= C[i, j] * vp[j] + K[i, j] * xp[j]
            rhs[i] = s
        for i in range(n):
            s = 0.0
            for j in range(n):
                s += Ainv[i, j] * rhs[j]
            a[k, i] = s
            x[k, i] = xp[i] + c3 * s
            v[k, i] = vp[i] + c4 * s


def newmark(
    M: np.ndarray,
    C: np.ndarray,
    K: np.ndarray,
    f: np.ndarray,
    dt: float,
    x0: np.ndarray | None = None,
    v0: np.ndarray | None = None,
    gamma: float = GAMMA,
    beta: float = BETA,
) -> Response:
    """Newmark-beta integration of a small dense system (compiled; same as the reference).

    Parameters and returns as :func:`newmark_reference`. The effective matrix
    ``M + gamma dt C + beta dt^2 K`` is inverted once: for the few-DOF systems here (vehicles,
    a few dozen bridge DOFs) that is as accurate as a factorisation and lets the loop compile.
    """
    f = np.ascontiguousarray(f, dtype=float)
    n_steps, n = f.shape
    x0 = np.zeros(n) if x0 is None else np.asarray(x0, dtype=float)
    v0 = np.zeros(n) if v0 is None else np.asarray(v0, dtype=float)
    M = np.asarray(M, dtype=float)
    C = np.ascontiguousarray(C, dtype=float)
    K = np.ascontiguousarray(K, dtype=float)
    Ainv = np.ascontiguousarray(np.linalg.inv(M + gamma * dt * C + beta * dt * dt * K))
    x = np.empty((n_steps, n))
    v = np.empty((n_steps, n))
    a = np.empty((n_steps, n))
    x[0], v[0], a[0] = x0, v0, _initial_acceleration(M, C, K, f[0], x0, v0)
    _dense_kernel(Ainv, C, K, f, float(dt), float(gamma), float(beta), x, v, a)
    return Response(x, v, a)


@numba.njit(cache=True)
def _modal_kernel(w2, cm, f, dt, gamma, beta, q, qd, qdd):  # pragma: no cover - compiled
    n_steps, n = f.shape
    c1 = dt * dt * (0.5 - beta)
    c2 = dt * (1.0 - gamma)
    c3 = beta * dt * dt
    c4 = gamma * dt
    for i in range(n):
        inv = 1.0 / (1.0 + c4 * cm[i] + c3 * w2[i])
        x, v, a = q[0, i], qd[0, i], qdd[0, i]
        for k in range(1, n_steps):
            xp = x + dt * v + c1 * a
            vp = v + c2 * a
            a = (f[k, i] - cm[i] * vp - w2[i] * xp) * inv
            x = xp + c3 * a
            v = vp + c4 * a
            q[k, i] = x
            qd[k, i] = v
            qdd[k, i] = a


def _modal_start(w2, cm, f, q0, qd0):
    """Contiguous float inputs and the response arrays with the initial state in row 0."""
    f = np.ascontiguousarray(f, dtype=float)
    n_steps, n = f.shape
    w2 = np.ascontiguousarray(w2, dtype=float)
    cm = np.ascontiguousarray(cm, dtype=float)
    q = np.empty((n_steps, n))
    qd = np.empty((n_steps, n))
    qdd = np.empty((n_steps, n))
    q[0] = 0.0 if q0 is None else q0
    qd[0] = 0.0 if qd0 is None else qd0
    qdd[0] = f[0] - cm * qd[0] - w2 * q[0]
    return f, w2, cm, q, qd, qdd


def newmark_modal(
    w2: np.ndarray,
    cm: np.ndarray,
    f: np.ndarray,
    dt: float,
    q0: np.ndarray | None = None,
    qd0: np.ndarray | None = None,
    gamma: float = GAMMA,
    beta: float = BETA,
) -> Response:
    """Newmark-beta integration of decoupled unit-mass modes ``q'' + cm q' + w2 q = f``.

    With Rayleigh damping a beam's M, C, K diagonalise together, and Newmark commutes with that
    change of basis, so integrating every mode this way equals integrating the full system.

    Parameters
    ----------
    w2 : ndarray, shape (n_modes,)
        Squared circular frequencies, rad^2/s^2.
    cm : ndarray, shape (n_modes,)
        Modal damping ``alpha + beta w2``, 1/s.
    f : ndarray, shape (n_steps, n_modes)
        Modal forces (per unit modal mass).
    dt : float
        Time step, s.
    q0, qd0 : ndarray, shape (n_modes,), optional
        Initial modal displacement and velocity (zero by default).

    Returns
    -------
    Response
    """
    f, w2, cm, q, qd, qdd = _modal_start(w2, cm, f, q0, qd0)
    _modal_kernel(w2, cm, f, float(dt), float(gamma), float(beta), q, qd, qdd)
    return Response(q, qd, qdd)


# ---------------------------------------------------------------------------------------------
# Exact modal recurrence (piecewise-linear load)
# ---------------------------------------------------------------------------------------------

_TAYLOR_ORDER = 12
"""Terms of the Taylor series of phi_2 at a scaled argument of norm <= 1/4 (error < 1e-20)."""


@numba.njit(cache=True, inline="always")
def _mm2(a, b):  # pragma: no cover - compiled
    """The product of 2 x 2 matrices held as tuples ``(m00, m01, m10, m11)``."""
    return (
        a[0] * b[0] + a[1] * b[2],
        a[0] * b[1] + a[1] * b[3],
        a[2] * b[0] + a[3] * b[2],
        a[2] * b[1] + a[3] * b[3],
    )


@numba.njit(cache=True)
def _phi_functions(z):  # pragma: no cover - compiled
    """``exp(Z), phi_1(Z), phi_2(Z)`` of a 2 x 2 matrix ``Z`` (tuple ``(z00, z01, z10, z11)``).

    ``phi_1(Z) = sum Z^k / (k + 1)!`` and ``phi_2(Z) = sum Z^k / (k + 2)!`` (the integrals of
    ``exp(Z (1 - s))`` against 1 and ``s`` over [0, 1]). ``Z`` is scaled by ``2^-j`` to a
    1-norm of at most 1/4, ``phi_2`` summed by Horner's rule, ``phi_1 = I + Z phi_2``,
    ``exp = I + Z phi_1``, then doubled ``j`` times: ``exp(2Z) = exp(Z)^2``,
    ``phi_1(2Z) = (I + exp(Z)) phi_1(Z) / 2``, ``phi_2(2Z) = (phi_1(Z) + (I + exp(Z)) phi_2(Z)) / 4``.
    """
    norm = max(abs(z[0]) + abs(z[2]), abs(z[1]) + abs(z[3]))
    j = 0
    while norm > 0.25:
        norm *= 0.5
        j += 1
    c = 0.5**j
    x = (z[0] * c, z[1] * c, z[2] * c, z[3] * c)
    r = (1.0, 0.0, 0.0, 1.0)
    for k in range(_TAYLOR_ORDER, 0, -1):  # r = I + X r / (k + 2)
        xr = _mm2(x, r)
        d = 1.0 / (k + 2)
        r = (1.0 + xr[0] * d, xr[1] * d, xr[2] * d, 1.0 + xr[3] * d)
    p2 = (0.5 * r[0], 0.5 * r[1], 0.5 * r[2], 0.5 * r[3])
    xp = _mm2(x, p2)
    p1 = (1.0 + xp[0], xp[1], xp[2], 1.0 + xp[3])
    xp = _mm2(x, p1)
    e = (1.0 + xp[0], xp[1], xp[2], 1.0 + xp[3])
    for _ in range(j):
        ie = (1.0 + e[0], e[1], e[2], 1.0 + e[3])
        a = _mm2(ie, p2)
        p2 = (0.25 * (p1[0] + a[0]), 0.25 * (p1[1] + a[1]), 0.25 * (p1[2] + a[2]), 0.25 * (p1[3] + a[3]))
        a = _mm2(ie, p1)
        p1 = (0.5 * a[0], 0.5 * a[1], 0.5 * a[2], 0.5 * a[3])
        e = _mm2(e, e)
    return e, p1, p2


@numba.njit(cache=True)
def _exact_coefficients(w2, cm, dt):  # pragma: no cover - compiled
    """The exact one-step recurrence of ``q'' + cm q' + w2 q = f`` for a load linear in a step.

    Returns ``(8, n)``: per mode ``a11, a12, a21, a22, b10, b11, b20, b21`` of

        q_k  = a11 q_{k-1} + a12 v_{k-1} + b10 f_{k-1} + b11 f_k
        v_k  = a21 q_{k-1} + a22 v_{k-1} + b20 f_{k-1} + b21 f_k

    For the state ``s = [q, v]``, ``s' = A s + e_2 f`` with ``f`` linear in the step,
    ``s_k = exp(A dt) s_{k-1} + dt phi_1(A dt) e_2 f_{k-1} + dt phi_2(A dt) e_2 (f_k - f_{k-1})``
    (variation of constants). The matrix functions are taken of ``Z = D A D^-1 dt`` with
    ``D = diag(s, 1)``, ``s = max(w, 1/dt)``, whose entries are ``w dt`` (or 1 and
    ``(w dt)^2``) and ``cm dt``: well scaled for every mode, a zero mode too.
    """
    n = w2.size
    out = np.empty((8, n))
    for i in range(n):
        s = max(np.sqrt(max(w2[i], 0.0)), 1.0 / dt)
        e, p1, p2 = _phi_functions((0.0, s * dt, -w2[i] * dt / s, -cm[i] * dt))
        out[0, i] = e[0]
        out[1, i] = e[1] / s
        out[2, i] = e[2] * s
        out[3, i] = e[3]
        out[4, i] = dt * (p1[1] - p2[1]) / s
        out[5, i] = dt * p2[1] / s
        out[6, i] = dt * (p1[3] - p2[3])
        out[7, i] = dt * p2[3]
    return out


@numba.njit(cache=True)
def _newmark_coefficients(w2, cm, dt, gamma, beta):  # pragma: no cover - compiled
    """Newmark-beta's step as the same two-state recurrence as :func:`_exact_coefficients`.

    With the acceleration from the equation of motion at every step, ``a = f - cm v - w2 q``,
    one Newmark step is linear in ``(q, v, f_{k-1}, f_k)``: its coefficients are the step
    applied to each unit input.
    """
    n = w2.size
    out = np.empty((8, n))
    for i in range(n):
        inv = 1.0 / (1.0 + gamma * dt * cm[i] + beta * dt * dt * w2[i])
        for j in range(4):
            x = 1.0 if j == 0 else 0.0
            v = 1.0 if j == 1 else 0.0
            f0 = 1.0 if j == 2 else 0.0
            f1 = 1.0 if j == 3 else 0.0
            a = f0 - cm[i] * v - w2[i] * x
            xp = x + dt * v + dt * dt * (0.5 - beta) * a
            vp = v + dt * (1.0 - gamma) * a
            a1 = (f1 - cm[i] * vp - w2[i] * xp) * inv
            row = (0, 1, 4, 5)[j]
            out[row, i] = xp + beta * dt * dt * a1
            out[row + 2, i] = vp + gamma * dt * a1
    return out


@numba.njit(cache=True)
def modal_coefficients(w2, cm, dt, exact):  # pragma: no cover - compiled
    """``(8, n)`` one-step coefficients of the exact recurrence (``exact``) or of Newmark.

    Rows ``a11, a12, a21, a22, b10, b11, b20, b21`` (:func:`_exact_coefficients`); compiled, so
    that the compiled objective (:mod:`vbisi.inverse.compiled`) takes the same numbers.
    """
    if exact:
        return _exact_coefficients(w2, cm, dt)
    return _newmark_coefficients(w2, cm, dt, GAMMA, BETA)


@numba.njit(cache=True)
def _recurrence_kernel(coef, w2, cm, f, q, qd, qdd):  # pragma: no cover - compiled
    n_steps, n = f.shape
    for i in range(n):
        a11, a12, a21, a22 = coef[0, i], coef[1, i], coef[2, i], coef[3, i]
        b10, b11, b20, b21 = coef[4, i], coef[5, i], coef[6, i], coef[7, i]
        x, v, fp = q[0, i], qd[0, i], f[0, i]
        for k in range(1, n_steps):
            fk = f[k, i]
            xn = a11 * x + a12 * v + b10 * fp + b11 * fk
            v = a21 * x + a22 * v + b20 * fp + b21 * fk
            x = xn
            fp = fk
            q[k, i] = x
            qd[k, i] = v
            qdd[k, i] = fk - cm[i] * v - w2[i] * x  # the equation of motion at the sample


def exact_modal(
    w2: np.ndarray,
    cm: np.ndarray,
    f: np.ndarray,
    dt: float,
    q0: np.ndarray | None = None,
    qd0: np.ndarray | None = None,
) -> Response:
    """Decoupled unit-mass modes ``q'' + cm q' + w2 q = f`` by their exact one-step recurrence.

    The load is taken linear between its samples; for such a load the result is the exact
    solution at the samples (no period or amplitude error at any ``w dt``, any damping:
    under-, critically or over-damped). The acceleration is the equation of motion at each
    sample, ``f - cm q' - w2 q``. Same arguments and returns as :func:`newmark_modal`.

    Parameters
    ----------
    w2 : ndarray, shape (n_modes,)
        Squared circular frequencies, rad^2/s^2 (>= 0).
    cm : ndarray, shape (n_modes,)
        Modal damping ``alpha + beta w2``, 1/s.
    f : ndarray, shape (n_steps, n_modes)
        Modal forces (per unit modal mass) at ``t_k = k dt``.
    dt : float
        Time step, s.
    q0, qd0 : ndarray, shape (n_modes,), optional
        Initial modal displacement and velocity (zero by default).

    Returns
    -------
    Response
    """
    f, w2, cm, q, qd, qdd = _modal_start(w2, cm, f, q0, qd0)
    coef = modal_coefficients(w2, cm, float(dt), True)
    _recurrence_kernel(coef, w2, cm, f, q, qd, qdd)
    return Response(q, qd, qdd)


def modal_response(
    w2: np.ndarray,
    cm: np.ndarray,
    f: np.ndarray,
    dt: float,
    method: str = "exact",
    q0: np.ndarray | None = None,
    qd0: np.ndarray | None = None,
) -> Response:
    """Decoupled modes by :func:`exact_modal` (``method="exact"``) or :func:`newmark_modal`."""
    if method == "exact":
        return exact_modal(w2, cm, f, dt, q0, qd0)
    if method == "newmark":
        return newmark_modal(w2, cm, f, dt, q0, qd0)
    raise ValueError(f"method must be one of {MODAL_METHODS}, got {method!r}")


def integrate_acceleration(
    acc: np.ndarray,
    dt: float,
    v0: np.ndarray | float = 0.0,
    x0: np.ndarray | float = 0.0,
    gamma: float = GAMMA,
    beta: float = BETA,
    axis: int = 0,
) -> tuple[np.ndarray, np.ndarray]:
    """Velocity and displacement from a measured acceleration by Newmark's kinematic relations.

    Parameters
    ----------
    acc : ndarray, shape (n_steps, ...)
        Acceleration, time on axis 0 (or ``axis``), m/s^2.
    dt : float
        Time step, s.
    v0, x0 : float or ndarray
        Initial velocity (m/s) and displacement (m), broadcast against ``acc`` without its time
        axis.
    axis : int
        The time axis. Many signals integrate fastest with time on the last axis of a
        C-ordered array (NumPy's running sums are then contiguous); the values are the same.

    Returns
    -------
    vel, disp : ndarray, same shape as ``acc``
    """
    acc = np.asarray(acc, dtype=float)
    axis = axis % acc.ndim

    def at(part):
        idx = [slice(None)] * acc.ndim
        idx[axis] = part
        return tuple(idx)

    def along(value):  # an initial value (shape of acc without its time axis) against a slab
        return np.expand_dims(value, axis) if np.ndim(value) else value

    head, tail, first = at(slice(None, -1)), at(slice(1, None)), at(0)
    dv = dt * ((1 - gamma) * acc[head] + gamma * acc[tail])
    vel = np.empty_like(acc)
    vel[first] = v0
    vel[tail] = along(v0) + np.cumsum(dv, axis=axis)
    dx = dt * vel[head] + dt * dt * ((0.5 - beta) * acc[head] + beta * acc[tail])
    disp = np.empty_like(acc)
    disp[first] = x0
    disp[tail] = along(x0) + np.cumsum(dx, axis=axis)
    return vel, disp
