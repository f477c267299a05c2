"""Newmark-beta time stepping (paper Sec. 4.6.1, Eqs. 47-53), effective matrix factorised once.

Step ``k-1 -> k`` for ``M a + C v + K x = f`` (the correction of Eq. 49, docs/method.md):

    x_p = x_{k-1} + dt v_{k-1} + dt^2 (1/2 - beta) a_{k-1}
    v_p = v_{k-1} + dt (1 - gamma) a_{k-1}
    (M + gamma dt C + beta dt^2 K) a_k = f_k - C v_p - K x_p          (Eqs. 51-53)
    x_k = x_p + beta dt^2 a_k,   v_k = v_p + gamma dt a_k

Two implementations of that one step: :func:`newmark_reference` (plain NumPy, the definition) and
the compiled kernels used by default (dense and modal); tests hold them equal to 1e-12.
"""

from __future__ import annotations

from dataclasses import dataclass

import numba
import numpy as np

from vbisi._compile import ensure_writable_cache

ensure_writable_cache()  # before the kernels: numba needs a writable cache folder

GAMMA = 0.5
BETA = 0.25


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
    _modal_kernel(w2, cm, f, float(dt), float(gamma), float(beta), q, qd, qdd)
    return Response(q, qd, qdd)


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
