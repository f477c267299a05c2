"""Compiled fast path of the direct-input objective residual (paper Eq. 46; docs/method.md).

:class:`FastResidual` evaluates ``Objective.residual`` for ``input="direct"`` with every
theta-dependent step inside one numba kernel:

1. unpack theta (``ms = M - mu1 - mu2``, ``d2 = D - d1``, ``I = inertia_factor ms d1 d2``) and
   check feasibility (Sec. 4.5.3; an infeasible theta gives a residual of ``inf``);
2. the contact forces ``V = -(static + W z'')`` (Eq. 25);
3. assembly of the Hermite beam (Eqs. 17-18) and its modes from ``K phi = w^2 M phi`` solved
   as ``M = L L^T``, ``eigh(L^-1 K L^-T)``, ``Phi = L^-T Y`` (mass-normalised) by LAPACK's
   ``dsygvd``, the routine and library :func:`scipy.linalg.eigh` uses, so that the modes are
   those of :func:`vbisi.model.bridge.modal_basis` bit for bit;
4. modal forces from the shape-function values at the axles (Eq. 26) and the modal
   recursion of the objective's bridge integration (:func:`vbisi.model.integration.exact_modal` by
   default, :func:`vbisi.model.integration.newmark_modal` with ``bridge_integration="newmark"``: the
   same one-step coefficients, :func:`vbisi.model.integration.modal_coefficients`), fused per time
   step with the bridge profile under each axle ``N(x_i) . y`` (Eq. 24);
5. the profile interpolated onto the common grid (the objective's sparse 6-point Lagrange
   weights), the polynomial trend removed and the zero-phase Butterworth filter of
   :func:`scipy.signal.sosfiltfilt` applied (odd padding of its default length, the initial
   conditions of :func:`scipy.signal.sosfilt_zi`; each section in direct form I, the same
   filter to rounding);
6. the vehicle part ``F(U1) - F(U2)`` as a combination of the objective's pre-filtered basis
   signals.

The vehicle never enters the bridge's recursion before its front axle reaches the bridge, so
the bridge is at rest there and the recursion starts one step before; after both axles have
left, the profile under them is zero. Both shortcuts are exact. Where a deck end stands on a
bearing, an axle's load switches on or off between two samples: the modal state changes by
:func:`vbisi.model.steps.joint_kicks` at the sample after (:func:`_joint_kicks`,
:func:`_joint_profile_steps`; a specialisation of its own, the loop without crossings unchanged).

``residuals`` evaluates several theta per call in parallel (threads running the compiled code),
``jacobian`` and :meth:`FastResidual.least_squares_jac` build a forward-difference Jacobian in
log-parameters from one such call. The plain path, :class:`vbisi.inverse.objective.Objective`, is the
definition; tests/test_fast.py holds the two equal to 1e-9 of the residual's magnitude (of the
magnitude of its two cancelling parts at a noise-free truth, where the residual itself is at
the rounding floor of the plain path).
"""

from __future__ import annotations

import itertools
import math
import os
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from typing import Any

import llvmlite.binding
import numba
import numpy as np
from numba import types
from numba.extending import get_cython_function_address

import vbisi.base.stack as _stack
import vbisi.inverse.signals as _signals
import vbisi.model.bridge as _bridge
from vbisi.base.blas import single_threaded
from vbisi.base.numba_cache import drop_stale_kernels, ensure_writable_cache
from vbisi.base.stack import stack_empty
from vbisi.errors import InputError
from vbisi.inverse.signals import ar_whiten, lag_basis
from vbisi.model.bridge import free_dofs, shape_values
from vbisi.model.integration import BETA, GAMMA

ensure_writable_cache()  # before the kernels: numba needs a writable cache folder
# The kernels below call compiled functions of these modules: numba's cache would not notice an
# edit to them alone.
drop_stale_kernels(__file__, [_stack.__file__, _bridge.__file__, _signals.__file__])

__all__ = ["FastResidual", "axle_profiles", "modal_coefficients"]

_FM = {"contract"}
"""numba fastmath flags of the time loops: fused multiply-adds (rounding-level changes only)."""

_EPS_2POINT = float(np.finfo(float).eps ** 0.5)
"""scipy's default relative step of a 2-point difference (where the requested one is zero)."""

# LAPACK's dsygvd, the routine behind scipy.linalg.eigh(K, M), from scipy's own LAPACK. Bound by
# symbol name (not by address) so that numba can cache the kernels that call it.
llvmlite.binding.add_symbol(
    "vbisi_fast_dsygvd", get_cython_function_address("scipy.linalg.cython_lapack", "dsygvd")
)
_dsygvd = types.ExternalFunction("vbisi_fast_dsygvd", types.void(*([types.voidptr] * 14)))


def _element_patterns(l: float) -> tuple[np.ndarray, np.ndarray]:
    """The arrays of :func:`vbisi.model.bridge.element_matrices` before their scalar factors.

    ``ke = (EI / l**3) * ke_pat`` and ``me = (rhoA * l / 420) * me_pat``, the same expressions
    term by term (tests/test_fast.py holds the products equal bit for bit).
    """
    ke_pat = np.array(
        [
            [12.0, 6 * l, -12.0, 6 * l],
            [6 * l, 4 * l * l, -6 * l, 2 * l * l],
            [-12.0, -6 * l, 12.0, -6 * l],
            [6 * l, 2 * l * l, -6 * l, 4 * l * l],
        ]
    )
    me_pat = np.array(
        [
            [156.0, 22 * l, 54.0, -13 * l],
            [22 * l, 4 * l * l, 13 * l, -3 * l * l],
            [54.0, 13 * l, 156.0, -22 * l],
            [-13 * l, -3 * l * l, -22 * l, 4 * l * l],
        ]
    )
    return ke_pat, me_pat


# ----------------------------------------------------------------------------------- kernels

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
    """:func:`vbisi.model.integration.modal_coefficients`, compiled, for the kernels here.

    The same ``(8, n)`` rows by another algorithm (a Taylor series of the phi-functions with
    scaling and doubling, where the model's takes scipy's ``expm`` of an augmented matrix), so
    that the compiled kernels need no call into Python; tests hold the two equal to rounding.
    """
    if exact:
        return _exact_coefficients(w2, cm, dt)
    return _newmark_coefficients(w2, cm, dt, GAMMA, BETA)


@numba.njit(cache=True, fastmath=False)
def _feasible(theta, total_mass, wheelbase):  # pragma: no cover - compiled
    """:func:`vbisi.model.params.is_feasible` for a theta of the right length."""
    for j in range(theta.size):
        v = theta[j]
        if not np.isfinite(v) or v < 0.0:
            return False
    for j in (0, 3, 4, 5, 6, 7, 8, 9):
        if theta[j] <= 0.0:
            return False
    for j in range(12, theta.size):
        if theta[j] <= 0.0:
            return False
    return theta[5] + theta[6] < total_mass and theta[0] < wheelbase


@numba.njit(cache=True, fastmath=False)
def _modes(theta, n_elements, n_pad, dof_map, l3, ml, ke_pat, me_pat, k_diag):  # pragma: no cover - compiled
    """Mass-normalised modes of the beam in theta (:func:`vbisi.model.bridge.modal_basis`).

    ``K`` and ``M`` are assembled with the arithmetic of :func:`vbisi.model.bridge.beam_matrices`
    and handed to the LAPACK routine ``scipy.linalg.eigh(K, M)`` calls (``dsygvd``: Cholesky
    ``M = L L^T``, ``eigh(L^-1 K L^-T)``, ``Phi = L^-T Y``), so the modes are the same bits.
    ``dof_map`` takes each global DOF to its free index (``n`` for a rigid support's deflection);
    ``k_diag`` (n,) holds the elastic bearings' stiffness on the free DOFs' diagonal (zero
    elsewhere; adding a zero changes no bit), and its size is the number of free DOFs ``n``.

    Returns ``w2`` (n_pad,), ``cm`` (n_pad,), ``phi_ext`` (n + 1, n_pad) with
    ``phi_ext[d, m] = Phi[d, m]``, a zero last row (the support DOFs) and zero modes ``m >= n``
    (``w2 = cm = 0``: no force, no response), and LAPACK's ``info`` (0: success).
    """
    n = k_diag.size
    rhoA, alpha, beta = theta[9], theta[10], theta[11]
    # Column-major for LAPACK; symmetric, so the C-order buffer is the same matrix.
    K = np.zeros((n, n))
    Mm = np.zeros((n, n))
    cmass = rhoA * ml / 420.0
    for e in range(n_elements):
        ck = theta[12 + e] / l3
        for a in range(4):
            ga = dof_map[2 * e + a]
            if ga >= n:  # a support DOF
                continue
            for b in range(4):
                gb = dof_map[2 * e + b]
                if gb >= n:
                    continue
                K[ga, gb] += ck * ke_pat[a, b]
                Mm[ga, gb] += cmass * me_pat[a, b]
    for d in range(n):  # elastic bearings: springs to ground (as beam_matrices adds them)
        K[d, d] += k_diag[d]
    ints = np.empty(7, dtype=np.int32)
    ints[0] = 1  # itype: K x = lambda M x
    ints[1] = n  # n = lda = ldb
    ints[2] = 1 + 6 * n + 2 * n * n  # lwork: the default of scipy's dsygvd wrapper
    ints[3] = 5 * n + 3  # liwork
    ints[4] = 0  # info
    chars = np.empty(2, dtype=np.uint8)
    chars[0] = 86  # jobz "V"
    chars[1] = 76  # uplo "L" (scipy's lower=True)
    w2 = np.zeros(n_pad)
    work = np.empty(ints[2])
    iwork = np.empty(ints[3], dtype=np.int32)
    _dsygvd(
        ints[0:].ctypes,
        chars[0:].ctypes,
        chars[1:].ctypes,
        ints[1:].ctypes,
        K.ctypes,
        ints[1:].ctypes,
        Mm.ctypes,
        ints[1:].ctypes,
        w2.ctypes,
        work.ctypes,
        ints[2:].ctypes,
        iwork.ctypes,
        ints[3:].ctypes,
        ints[4:].ctypes,
    )
    # K now holds the eigenvectors column-major: K[m, d] = Phi[d, m].
    phi_ext = np.zeros((n + 1, n_pad))
    for m in range(n):
        for d in range(n):
            phi_ext[d, m] = K[m, d]
    return w2, _damping(alpha, beta, w2, n), phi_ext, ints[4]


@numba.njit(cache=True, fastmath=False)
def _damping(alpha, beta, w2, n):  # pragma: no cover - compiled
    """Rayleigh modal damping ``alpha + beta w2`` of the first ``n`` modes (zero beyond)."""
    cm = np.zeros(w2.size)
    for m in range(n):
        cm[m] = alpha + beta * w2[m]
    return cm


@numba.njit(cache=True, fastmath=_FM)
def _sosfilt_inplace(sos, gain, scale, x):  # pragma: no cover - compiled
    """``scipy.signal.sosfilt(sos, x, zi=sosfilt_zi(sos) * scale)`` in place, in direct form I.

    scipy runs each section in transposed direct form II, whose state update puts two
    dependent multiply-adds per sample on the critical path; direct form I
    (``y_k = b0 x_k + b1 x_k-1 + b2 x_k-2 - a2 y_k-2 - a1 y_k-1``) puts one there, so the
    recursion runs about twice as fast. The same filter to rounding (tests/test_fast.py:
    1e-12 of the signal). scipy's initial state is the steady state of a constant input
    ``scale``; here that is the past inputs and outputs of section ``s`` at ``gain[s] * scale``
    and ``gain[s + 1] * scale`` (``gain`` of :func:`_section_dc_gains`).
    """
    ns = sos.shape[0]
    if ns == 2:  # the residual filter: both sections in one pass, their recursions overlap
        b00, b01, b02, a01, a02 = sos[0, 0], sos[0, 1], sos[0, 2], sos[0, 4], sos[0, 5]
        b10, b11, b12, a11, a12 = sos[1, 0], sos[1, 1], sos[1, 2], sos[1, 4], sos[1, 5]
        u1 = u2 = gain[0] * scale
        v1 = v2 = gain[1] * scale
        y1 = y2 = gain[2] * scale
        for k in range(x.size):
            u = x[k]
            v = (b00 * u + b01 * u1 + b02 * u2 - a02 * v2) - a01 * v1
            y = (b10 * v + b11 * v1 + b12 * v2 - a12 * y2) - a11 * y1
            u2 = u1
            u1 = u
            v2 = v1
            v1 = v
            y2 = y1
            y1 = y
            x[k] = y
        return
    for s in range(ns):
        b0, b1, b2, a1, a2 = sos[s, 0], sos[s, 1], sos[s, 2], sos[s, 4], sos[s, 5]
        u1 = u2 = gain[s] * scale
        y1 = y2 = gain[s + 1] * scale
        for k in range(x.size):
            u = x[k]
            y = (b0 * u + b1 * u1 + b2 * u2 - a2 * y2) - a1 * y1
            u2 = u1
            u1 = u
            y2 = y1
            y1 = y
            x[k] = y


def _section_dc_gains(sos: np.ndarray) -> np.ndarray:
    """DC gain of the first ``s`` sections of ``sos``, ``s = 0 ... n_sections`` (``gain[0] = 1``).

    For a constant input ``c`` section ``s`` sees ``gain[s] * c`` and puts out
    ``gain[s + 1] * c``: the state :func:`scipy.signal.sosfilt_zi` starts ``sosfiltfilt`` from.
    """
    g = np.ones(sos.shape[0] + 1)
    for s, (b0, b1, b2, _, a1, a2) in enumerate(sos):
        g[s + 1] = g[s] * (b0 + b1 + b2) / (1.0 + a1 + a2)
    return g


@numba.njit(cache=True, fastmath=_FM)
def _sosfiltfilt(sos, gain, edge, x, out):  # pragma: no cover - compiled
    """``scipy.signal.sosfiltfilt(sos, x, padtype="odd", padlen=edge)`` into ``out``."""
    m = x.size
    ext = np.empty(m + 2 * edge)
    x0, xl = x[0], x[m - 1]
    for j in range(edge):
        ext[j] = 2.0 * x0 - x[edge - j]
        ext[edge + m + j] = 2.0 * xl - x[m - 2 - j]
    for j in range(m):
        ext[edge + j] = x[j]
    _sosfilt_inplace(sos, gain, ext[0], ext)
    n = ext.size
    rev = np.empty(n)
    for j in range(n):
        rev[j] = ext[n - 1 - j]
    _sosfilt_inplace(sos, gain, rev[0], rev)
    for j in range(m):
        out[j] = rev[n - 1 - edge - j]


@numba.njit(fastmath=_FM, inline="always")
def _element_shapes(phi, dof_table, e, n, R0, R1, R2, R3):  # pragma: no cover - compiled
    """The mode shapes at the four DOFs of element ``e`` into ``R0 ... R3`` (n modes)."""
    d0, d1, d2, d3 = dof_table[e, 0], dof_table[e, 1], dof_table[e, 2], dof_table[e, 3]
    for i in range(n):
        R0[i] = phi[d0, i]
        R1[i] = phi[d1, i]
        R2[i] = phi[d2, i]
        R3[i] = phi[d3, i]


# fmt: off
@numba.njit(fastmath=_FM, inline="always")
def _time_steps(
    phi, acc, veh, axles, k_first, ka, kb, n, p0, p1,
    K, X, V, F, R00, R01, R02, R03, R10, R11, R12, R13, T0, T1,
):  # pragma: no cover - compiled
    """Steps ``ka <= k < kb`` of :func:`_profile_steps` from the modal state in ``X, V, F``
    (``k_first``: the first step, where only the modal force is formed)."""
    # fmt: on
    elem0, N0, elem1, N1, dof_table = axles
    w00, w01, w10, w11, st0, st1, mu1, mu2 = veh
    K0, K1, K2, K3, K4, K5, K6, K7 = K
    last0 = -1
    last1 = -1
    for k in range(ka, kb):
        V0 = -(st0 + (acc[k, 0] * w00 + acc[k, 1] * w01 + acc[k, 2] * mu1))
        V1 = -(st1 + (acc[k, 0] * w10 + acc[k, 1] * w11 + acc[k, 3] * mu2))
        if elem0[k] != last0:
            last0 = elem0[k]
            _element_shapes(phi, dof_table, last0, n, R00, R01, R02, R03)
        if elem1[k] != last1:
            last1 = elem1[k]
            _element_shapes(phi, dof_table, last1, n, R10, R11, R12, R13)
        m0, m1, m2, m3 = N0[k, 0], N0[k, 1], N0[k, 2], N0[k, 3]
        q0, q1, q2, q3 = N1[k, 0], N1[k, 1], N1[k, 2], N1[k, 3]
        if k == k_first:
            # At rest before: only the modal force of this step is needed.
            for i in range(n):
                A0 = m0 * R00[i] + m1 * R01[i] + m2 * R02[i] + m3 * R03[i]
                A1 = q0 * R10[i] + q1 * R11[i] + q2 * R12[i] + q3 * R13[i]
                F[i] = A0 * V0 + A1 * V1
            continue
        for i in range(n):
            A0 = m0 * R00[i] + m1 * R01[i] + m2 * R02[i] + m3 * R03[i]
            A1 = q0 * R10[i] + q1 * R11[i] + q2 * R12[i] + q3 * R13[i]
            f = A0 * V0 + A1 * V1
            xo = X[i]
            vo = V[i]
            fo = F[i]
            xi = K0[i] * xo + K1[i] * vo + K4[i] * fo + K5[i] * f
            V[i] = K2[i] * xo + K3[i] * vo + K6[i] * fo + K7[i] * f
            X[i] = xi
            F[i] = f
            T0[i] = A0 * xi
            T1[i] = A1 * xi
        s0 = 0.0
        s1 = 0.0
        for i in range(n):
            s0 += T0[i]
            s1 += T1[i]
        p0[k] = s0
        p1[k] = s1


# fmt: off
@numba.njit(fastmath=_FM, inline="always")
def _profile_steps(
    phi, acc, veh, axles, k_start, k_stop, n, p0, p1,
    K, X, V, F, R00, R01, R02, R03, R10, R11, R12, R13, T0, T1,
):  # pragma: no cover - compiled
    """The time loop of :func:`_bridge_profile` on caller-provided work vectors of length n.

    ``axles = (elem0, N0, elem1, N1, dof_table)``; ``K``: the eight per-mode coefficient
    vectors of the one-step recurrence (:func:`vbisi.model.integration.modal_coefficients`), ``X, V``:
    modal state, ``F``: the previous step's modal force, ``R0j, R1j``: mode shapes at DOF j
    of the element under axle 0 and 1, ``T0, T1``: per-mode terms of the profile. (At most 30
    arguments: numba inlines no more.)
    """
    # fmt: on
    for i in range(n):
        X[i] = 0.0
        V[i] = 0.0
        F[i] = 0.0
    _time_steps(
        phi, acc, veh, axles, k_start, k_start, k_stop, n, p0, p1,
        K, X, V, F, R00, R01, R02, R03, R10, R11, R12, R13, T0, T1,
    )  # fmt: skip


# fmt: off
@numba.njit(fastmath=_FM, inline="always")
def _joint_profile_steps(
    phi, acc, veh, axles, k_start, k_stop, n, p0, p1,
    K, X, V, F, R00, R01, R02, R03, R10, R11, R12, R13, T0, T1, joints,
):  # pragma: no cover - compiled
    """:func:`_profile_steps` across deck ends on bearings: ``joints = (ev, GX, GV)``, the
    deck-end crossings (:func:`_joint_kicks`), whose state change per newton is added at the
    sample after each; the steps run in segments that end there (each step as without them)."""
    # fmt: on
    N0, N1 = axles[1], axles[3]
    w00, w01, w10, w11, st0, st1, mu1, mu2 = veh
    ev, GX, GV = joints
    n_ev = ev.shape[0]
    for i in range(n):
        X[i] = 0.0
        V[i] = 0.0
        F[i] = 0.0
    e = 0
    ka = k_start
    while True:
        while e < n_ev and ev[e, 0] + 1 <= ka:  # a state change at a step already taken
            e += 1
        kb = min(ev[e, 0] + 2, k_stop) if e < n_ev else k_stop  # up to the next one's step
        _time_steps(
            phi, acc, veh, axles, k_start, ka, kb, n, p0, p1,
            K, X, V, F, R00, R01, R02, R03, R10, R11, R12, R13, T0, T1,
        )  # fmt: skip
        j = kb - 1
        if e >= n_ev or ev[e, 0] + 1 != j:
            return
        while e < n_ev and ev[e, 0] + 1 == j:
            s = ev[e, 0] + 1 if ev[e, 2] else ev[e, 0]  # the sample with the axle on the deck
            if ev[e, 1] == 0:
                Vs = -(st0 + (acc[s, 0] * w00 + acc[s, 1] * w01 + acc[s, 2] * mu1))
            else:
                Vs = -(st1 + (acc[s, 0] * w10 + acc[s, 1] * w11 + acc[s, 3] * mu2))
            for i in range(n):
                X[i] += GX[e, i] * Vs
                V[i] += GV[e, i] * Vs
            e += 1
        # the profile at step j from the changed state (R0j, R1j: the elements under the axles at j)
        m0, m1, m2, m3 = N0[j, 0], N0[j, 1], N0[j, 2], N0[j, 3]
        q0, q1, q2, q3 = N1[j, 0], N1[j, 1], N1[j, 2], N1[j, 3]
        s0 = 0.0
        s1 = 0.0
        for i in range(n):
            s0 += (m0 * R00[i] + m1 * R01[i] + m2 * R02[i] + m3 * R03[i]) * X[i]
            s1 += (q0 * R10[i] + q1 * R11[i] + q2 * R12[i] + q3 * R13[i]) * X[i]
        p0[j] = s0
        p1[j] = s1
        ka = kb


@numba.njit(cache=True, fastmath=_FM)
def _bridge_profile(
    phi, coef, acc, veh, elem0, N0, elem1, N1, dof_table, k_start, k_stop, width, joints
):  # pragma: no cover - compiled
    """The modal bridge response under the measured axle forces; the profile under each axle.

    ``phi`` (n_dof + 1, n) holds the mode shapes per free DOF (last row zero), padded with
    zero modes to a vector-friendly ``n``; ``coef`` (8, n) the one-step recurrence of each
    mode (:func:`vbisi.model.integration.modal_coefficients`, the arithmetic of
    :func:`vbisi.model.integration.exact_modal` or, with Newmark's coefficients, of
    :func:`vbisi.model.integration.newmark_modal` to rounding); ``veh`` holds the contact coefficients.
    ``width`` is a tuple of length ``n``: a compile-time mode count, so that the per-step mode
    loops compile to straight vector code and the work vectors live on the stack, where LLVM
    knows they alias nothing (~11 % faster than on the heap); :func:`_bridge_profile_any`
    takes any n. ``joints``: None, or the deck ends' crossings (:func:`_joint_profile_steps`);
    numba compiles each case on its own (a None argument prunes the other branch), so the loop
    without crossings is the same code as before they were modelled.
    """
    n = len(width)
    n_steps = acc.shape[0]
    p0 = np.zeros(n_steps)
    p1 = np.zeros(n_steps)
    if k_stop <= k_start:
        return p0, p1
    w, f8 = len(width), np.float64
    K0, K1, K2, K3 = stack_empty(w, f8), stack_empty(w, f8), stack_empty(w, f8), stack_empty(w, f8)
    K4, K5, K6, K7 = stack_empty(w, f8), stack_empty(w, f8), stack_empty(w, f8), stack_empty(w, f8)
    for i in range(n):
        K0[i], K1[i], K2[i], K3[i] = coef[0, i], coef[1, i], coef[2, i], coef[3, i]
        K4[i], K5[i], K6[i], K7[i] = coef[4, i], coef[5, i], coef[6, i], coef[7, i]
    X, V, F = stack_empty(w, f8), stack_empty(w, f8), stack_empty(w, f8)
    R00, R01, R02, R03 = stack_empty(w, f8), stack_empty(w, f8), stack_empty(w, f8), stack_empty(w, f8)
    R10, R11, R12, R13 = stack_empty(w, f8), stack_empty(w, f8), stack_empty(w, f8), stack_empty(w, f8)
    T0, T1 = stack_empty(w, f8), stack_empty(w, f8)
    axles = (elem0, N0, elem1, N1, dof_table)
    K = (K0, K1, K2, K3, K4, K5, K6, K7)
    if joints is None:
        _profile_steps(
            phi, acc, veh, axles, k_start, k_stop, n, p0, p1,
            K, X, V, F, R00, R01, R02, R03, R10, R11, R12, R13, T0, T1,
        )  # fmt: skip
    else:
        _joint_profile_steps(
            phi, acc, veh, axles, k_start, k_stop, n, p0, p1,
            K, X, V, F, R00, R01, R02, R03, R10, R11, R12, R13, T0, T1, joints,
        )  # fmt: skip
    return p0, p1


@numba.njit(cache=True, fastmath=_FM)
def _bridge_profile_any(
    phi, coef, acc, veh, elem0, N0, elem1, N1, dof_table, k_start, k_stop, joints
):  # pragma: no cover - compiled
    """:func:`_bridge_profile` for a mode count known only at run time (heap work vectors)."""
    n = coef.shape[1]
    n_steps = acc.shape[0]
    p0 = np.zeros(n_steps)
    p1 = np.zeros(n_steps)
    if k_stop <= k_start:
        return p0, p1
    # Rows of a few 2-D blocks: fewer base pointers for the loop vectoriser's alias checks.
    C = np.empty((8, n))
    C[:, :] = coef
    S, T = np.empty((3, n)), np.empty((2, n))
    R0, R1 = np.empty((4, n)), np.empty((4, n))
    K = (C[0], C[1], C[2], C[3], C[4], C[5], C[6], C[7])
    axles = (elem0, N0, elem1, N1, dof_table)
    if joints is not None:
        _joint_profile_steps(
            phi, acc, veh, axles, k_start, k_stop, n, p0, p1, K, S[0], S[1], S[2],
            R0[0], R0[1], R0[2], R0[3], R1[0], R1[1], R1[2], R1[3], T[0], T[1], joints,
        )  # fmt: skip
    else:
        _profile_steps(
            phi, acc, veh, axles, k_start, k_stop, n, p0, p1, K, S[0], S[1], S[2],
            R0[0], R0[1], R0[2], R0[3], R1[0], R1[1], R1[2], R1[3], T[0], T[1],
        )  # fmt: skip
    return p0, p1


@numba.njit(cache=True, fastmath=False)
def _sub_coefficients(w2, cm, h, exact):  # pragma: no cover - compiled
    """:func:`modal_coefficients` over a sub-step ``h`` (s); ``h <= 0``: no change of state."""
    if h > 0.0:
        return modal_coefficients(w2, cm, h, exact)
    out = np.zeros((8, w2.size))
    out[0, :] = 1.0
    out[3, :] = 1.0
    return out


@numba.njit(cache=True, fastmath=False)
def _joint_kicks(phi, w2, cm, dt, exact, coef, ev, frac, elem0, N0, elem1, N1, dof_table):  # pragma: no cover
    """Per newton of contact force, each deck-end crossing's modal state change (GX, GV), (n_ev, n).

    :func:`vbisi.model.steps.joint_kicks` for every row of ``ev`` (``step, axle, entering,
    end_dof``) with its ``frac``: the mode shapes under the axle at the sample it is on the deck
    and at the end's free deflection DOF, the sub-steps' coefficients from :func:`modal_coefficients`.
    """
    n_ev = ev.shape[0]
    n = w2.size
    GX = np.zeros((n_ev, n))
    GV = np.zeros((n_ev, n))
    for e in range(n_ev):
        entering = ev[e, 2] != 0
        s = ev[e, 0] + 1 if entering else ev[e, 0]
        el = elem0[s] if ev[e, 1] == 0 else elem1[s]
        N = N0[s] if ev[e, 1] == 0 else N1[s]
        after = _sub_coefficients(w2, cm, (1.0 - frac[e]) * dt, exact)
        before = after if entering else _sub_coefficients(w2, cm, frac[e] * dt, exact)
        end = ev[e, 3]
        for i in range(n):
            pa = (N[0] * phi[dof_table[el, 0], i] + N[1] * phi[dof_table[el, 1], i]
                  + N[2] * phi[dof_table[el, 2], i] + N[3] * phi[dof_table[el, 3], i])  # fmt: skip
            pe = phi[end, i]
            if entering:
                GX[e, i] = after[4, i] * pe + (after[5, i] - coef[5, i]) * pa
                GV[e, i] = after[6, i] * pe + (after[7, i] - coef[7, i]) * pa
            else:
                qc = before[4, i] * pa + before[5, i] * pe
                vc = before[6, i] * pa + before[7, i] * pe
                GX[e, i] = after[0, i] * qc + after[1, i] * vc - coef[4, i] * pa
                GV[e, i] = after[2, i] * qc + after[3, i] * vc - coef[6, i] * pa
    return GX, GV


@numba.njit(fastmath=False, inline="always")
def _profiles(theta, c, width, w2, cm, phi):  # pragma: no cover - compiled
    """The bridge's deflection under each axle at every sample, ``(p0, p1)``, for a feasible
    theta with its beam's modes (the time loop of :func:`_bridge_profile` with its joints)."""
    veh = _contact(theta, c[0], c[1], c[2], c[3])
    coef = modal_coefficients(w2, cm, c[4], c[30])
    e0, n0, e1, n1, dofs, k0, k1 = c[13], c[14], c[15], c[16], c[17], c[18], c[19]
    if c[32].shape[0] == 0:  # no deck end on a bearing
        if len(width):
            return _bridge_profile(phi, coef, c[12], veh, e0, n0, e1, n1, dofs, k0, k1, width, None)
        return _bridge_profile_any(phi, coef, c[12], veh, e0, n0, e1, n1, dofs, k0, k1, None)
    GX, GV = _joint_kicks(phi, w2, cm, c[4], c[30], coef, c[32], c[33], e0, n0, e1, n1, dofs)
    joints = (c[32], GX, GV)
    if len(width):
        return _bridge_profile(phi, coef, c[12], veh, e0, n0, e1, n1, dofs, k0, k1, width, joints)
    return _bridge_profile_any(phi, coef, c[12], veh, e0, n0, e1, n1, dofs, k0, k1, joints)


@numba.njit(cache=True, fastmath=_FM)
def _interp_diff(start0, W0, p0, start1, W1, p1, out):  # pragma: no cover - compiled
    """``out = A0 @ p0 - A1 @ p1`` for banded interpolation operators (row g: weights
    ``W[g, :]`` on samples ``start[g], start[g] + 1, ...``)."""
    m = out.size
    w = W0.shape[1]
    if w == 6 and W1.shape[1] == 6:
        for g in range(m):
            j0 = start0[g]
            j1 = start1[g]
            s0 = W0[g, 0] * p0[j0]
            s0 += W0[g, 1] * p0[j0 + 1]
            s0 += W0[g, 2] * p0[j0 + 2]
            s0 += W0[g, 3] * p0[j0 + 3]
            s0 += W0[g, 4] * p0[j0 + 4]
            s0 += W0[g, 5] * p0[j0 + 5]
            s1 = W1[g, 0] * p1[j1]
            s1 += W1[g, 1] * p1[j1 + 1]
            s1 += W1[g, 2] * p1[j1 + 2]
            s1 += W1[g, 3] * p1[j1 + 3]
            s1 += W1[g, 4] * p1[j1 + 4]
            s1 += W1[g, 5] * p1[j1 + 5]
            out[g] = s0 - s1
        return
    for g in range(m):
        s0 = 0.0
        for j in range(W0.shape[1]):
            s0 += W0[g, j] * p0[start0[g] + j]
        s1 = 0.0
        for j in range(W1.shape[1]):
            s1 += W1[g, j] * p1[start1[g] + j]
        out[g] = s0 - s1


@numba.njit(cache=True, fastmath=_FM)
def _detrend_inplace(QT, r):  # pragma: no cover - compiled
    """``r - Q (Q^T r)`` for orthonormal columns ``Q = QT.T`` (four partial sums per dot)."""
    nq, m = QT.shape
    if nq == 0:
        return
    c = np.empty(nq)
    m4 = m - m % 4
    for j in range(nq):
        q = QT[j]
        a0 = 0.0
        a1 = 0.0
        a2 = 0.0
        a3 = 0.0
        for g in range(0, m4, 4):
            a0 += q[g] * r[g]
            a1 += q[g + 1] * r[g + 1]
            a2 += q[g + 2] * r[g + 2]
            a3 += q[g + 3] * r[g + 3]
        s = (a0 + a1) + (a2 + a3)
        for g in range(m4, m):
            s += q[g] * r[g]
        c[j] = s
    t = np.empty(m)
    q = QT[0]
    c0 = c[0]
    for g in range(m):
        t[g] = q[g] * c0
    for j in range(1, nq):
        q = QT[j]
        cj = c[j]
        for g in range(m):
            t[g] += q[g] * cj
    for g in range(m):
        r[g] -= t[g]


@numba.njit(cache=True, fastmath=False)
def _contact(theta, total_mass, wheelbase, inertia_factor, gravity):  # pragma: no cover
    """Contact matrix entries and static loads of :func:`vbisi.model.vehicle.half_car` (Eq. 25)."""
    d1, mu1, mu2 = theta[0], theta[5], theta[6]
    ms = total_mass - mu1 - mu2
    D = wheelbase
    d2 = D - d1
    inertia = inertia_factor * ms * d1 * d2
    w00 = (d2 * d2 * ms / D + inertia / D) / D
    w01 = (d2 * d1 * ms / D - inertia / D) / D
    w10 = (d1 * d2 * ms / D - inertia / D) / D
    w11 = (d1 * d1 * ms / D + inertia / D) / D
    st0 = gravity * (d2 * ms / D + mu1)
    st1 = gravity * (d1 * ms / D + mu2)
    return (w00, w01, w10, w11, st0, st1, mu1, mu2)


@numba.njit(cache=True, fastmath=False)
def _bridge_part_into(theta, c, out, width):  # pragma: no cover - compiled
    """``F(A0 @ p0 - A1 @ p1)`` into ``out`` (m,); False (and ``out`` untouched) if infeasible."""
    if not _feasible(theta, c[0], c[1]):
        return False
    w2, cm, phi, info = _modes(theta, c[5], c[6], c[7], c[8], c[9], c[10], c[11], c[31])
    if info != 0:  # M not positive definite in floating point (e.g. a subnormal rhoA)
        return False
    return _bridge_part_modes(theta, c, out, width, w2, cm, phi)


@numba.njit(cache=True, fastmath=False)
def _bridge_part_modes(theta, c, out, width, w2, cm, phi):  # pragma: no cover - compiled
    """:func:`_bridge_part_into` of a feasible theta with its beam's modes given (:func:`_modes`)."""
    start0, W0, start1, W1, QT, sos, gain, edge = c[20], c[21], c[22], c[23], c[26], c[27], c[28], c[29]
    p0, p1 = _profiles(theta, c, width, w2, cm, phi)
    _interp_diff(start0, W0, p0, start1, W1, p1, out)
    _detrend_inplace(QT, out)
    if sos.shape[0]:
        _sosfiltfilt(sos, gain, edge, out, out)
    return True


def _input_part(u: np.ndarray, c: tuple, m: int) -> np.ndarray:
    """``F(A0 @ u[:, 0] - A1 @ u[:, 1])``: the filtered input-profile part on the grid.

    Plain Python over the bridge part's own compiled stages (same kernels, same types): one
    kernel fewer to compile on a first run (a kernel of its own took ~1 s to compile).
    """
    start0, W0, start1, W1, QT, sos, gain, edge = c[20], c[21], c[22], c[23], c[26], c[27], c[28], c[29]
    out = np.empty(m)
    u0 = np.ascontiguousarray(u[:, 0])
    u1 = np.ascontiguousarray(u[:, 1])
    _interp_diff(start0, W0, u0, start1, W1, u1, out)
    _detrend_inplace(QT, out)
    if sos.shape[0]:
        _sosfiltfilt(sos, gain, edge, out, out)
    return out


_NO_KEEP = np.empty(0)
"""``keep`` of :func:`_residual_one` when the bridge part is not kept."""

_W16 = (0,) * 16
_W32 = (0,) * 32


def _width(n_pad: int) -> tuple:
    """The compile-time mode count handed to the kernels: 16 or 32 zeros, else ``()`` (any n).

    A Python-level choice, so that a run compiles only the one specialisation of
    :func:`_bridge_part_into` its beam needs (each costs seconds of compilation).
    """
    return {16: _W16, 32: _W32}.get(int(n_pad), ())


@numba.njit(cache=True, fastmath=_FM)
def _vehicle_into(theta, c, bridge, out):  # pragma: no cover - compiled
    """``out = F(U1) - F(U2) - bridge`` from the pre-filtered basis signals (Eq. 1 rows 3-4)."""
    UT0, UT1 = c[24], c[25]
    mu1, mu2, ku1, ku2 = theta[5], theta[6], theta[7], theta[8]
    a1, b1, e1 = mu1 / ku1, theta[1] / ku1, theta[3] / ku1
    a2, b2, e2 = mu2 / ku2, theta[2] / ku2, theta[4] / ku2
    for g in range(out.size):
        u1 = UT0[0, g] + UT0[1, g] * a1 + UT0[2, g] * b1 + UT0[3, g] * e1
        u2 = UT1[0, g] + UT1[1, g] * a2 + UT1[2, g] * b2 + UT1[3, g] * e2
        out[g] = (u1 - u2) - bridge[g]


@numba.njit(cache=True, fastmath=False)
def _residual_one(theta, c, m, width, vehicle, keep):  # pragma: no cover - compiled
    """The residual of one theta (``vehicle``) or its bridge part alone; all inf if infeasible.

    One kernel for both (a run-time flag) so that a run compiles the bridge part's tree once.
    ``keep`` (m,) receives a copy of the bridge part when it has m entries (else (0,): not
    kept); returns ``(out, kept)``, ``kept`` False where theta is infeasible.
    """
    out = np.empty(m)
    if not _bridge_part_into(theta, c, out, width):
        out[:] = np.inf
        return out, False
    if keep.size == m:
        keep[:] = out
    if vehicle:
        _vehicle_into(theta, c, out, out)
    return out, keep.size == m


@numba.njit(cache=True, inline="always")
def _same_beam(theta, other):  # pragma: no cover - compiled
    """Whether two rows share the beam's mass and stiffnesses (``theta[9]``, ``theta[12:]``),
    so share its modes."""
    if theta[9] != other[9]:
        return False
    for j in range(12, theta.size):
        if theta[j] != other[j]:
            return False
    return True


@numba.njit(cache=True, fastmath=False)
def _row_modes(thetas, r, last, c, w2, phi, info):  # pragma: no cover - compiled
    """The modes of row ``thetas[r]``: the eigenproblem's, or, where its beam equals the row
    ``last`` that solved it (:func:`_same_beam`), that row's modes with this row's damping.

    The damping covers every free DOF's mode (``c[31].size``, the supports' constraints and
    bearings included). Returns ``w2, cm, phi, info`` and the row whose eigenproblem they are.
    """
    theta = thetas[r]
    if last >= 0 and _same_beam(theta, thetas[last]):
        return w2, _damping(theta[10], theta[11], w2, c[31].size), phi, info, last
    w2, cm, phi, info = _modes(theta, c[5], c[6], c[7], c[8], c[9], c[10], c[11], c[31])
    return w2, cm, phi, info, r


@numba.njit(cache=True, fastmath=False)
def _bridge_groups(thetas, columns, total_mass, wheelbase):  # pragma: no cover - compiled
    """Feasible rows with equal bridge-relevant columns share one bridge part.

    Returns the representative row of each group and each row's group (-1: infeasible).
    """
    k = thetas.shape[0]
    rep = np.empty(k, dtype=np.int64)
    group = np.empty(k, dtype=np.int64)
    n_rep = 0
    for r in range(k):
        if not _feasible(thetas[r], total_mass, wheelbase):
            group[r] = -1
            continue
        found = -1
        for u in range(n_rep):
            q = rep[u]
            same = True
            for j in columns:
                if thetas[r, j] != thetas[q, j]:
                    same = False
                    break
            if same:
                found = u
                break
        if found < 0:
            rep[n_rep] = r
            found = n_rep
            n_rep += 1
        group[r] = found
        if n_rep >= 64:  # bound the quadratic search; later rows are grouped only if found
            for r2 in range(r + 1, k):
                group[r2] = -2
            break
    for r in range(k):
        if group[r] == -2:  # beyond the search bound: a group of its own
            rep[n_rep] = r
            group[r] = n_rep
            n_rep += 1
    return rep[:n_rep], group


@numba.njit(cache=True, fastmath=False, nogil=True)
def _bridge_rows(thetas, rows, c, bridge, ok, lo, hi, width):  # pragma: no cover - compiled
    """Bridge parts of ``thetas[rows[i]]`` into ``bridge[i]`` for ``lo <= i < hi`` (no GIL).

    A row whose beam stiffness and mass (``rhoA``, ``EI_j``) equal the previous row's takes
    that row's eigenproblem (the modes do not depend on ``alpha, beta`` nor on the vehicle):
    the same bits, one LAPACK call fewer per such row (the ``d1, mu1, mu2, alpha, beta``
    columns of a Jacobian share the base row's).
    """
    w2 = np.zeros(c[6])
    phi = np.zeros((c[31].size + 1, c[6]))
    info = -1  # no modes yet
    last = -1
    for i in range(lo, hi):
        theta = thetas[rows[i]]
        if not _feasible(theta, c[0], c[1]):
            ok[i] = False
            continue
        w2, cm, phi, info, last = _row_modes(thetas, rows[i], last, c, w2, phi, info)
        if info != 0:  # M not positive definite in floating point (e.g. a subnormal rhoA)
            ok[i] = False
            continue
        ok[i] = _bridge_part_modes(theta, c, bridge[i], width, w2, cm, phi)


@numba.njit(cache=True, fastmath=False, nogil=True)
def _combine_rows(thetas, group, ok, c, bridge, out):  # pragma: no cover - compiled
    """Each row's residual from its group's bridge part (a row of inf where infeasible)."""
    for r in range(thetas.shape[0]):
        q = group[r]
        if q >= 0 and ok[q]:
            _vehicle_into(thetas[r], c, bridge[q], out[r])
        else:
            out[r, :] = np.inf


_pool: ThreadPoolExecutor | None = None
_pool_key: tuple[int, int] = (0, 0)


def _thread_pool(n: int) -> ThreadPoolExecutor:
    """A process-wide pool of ``n`` threads (made anew after a fork or for another size)."""
    global _pool, _pool_key
    key = (os.getpid(), n)
    if _pool is None or _pool_key != key:
        if _pool is not None and _pool_key[0] == key[0]:
            _pool.shutdown(wait=False)
        _pool = ThreadPoolExecutor(max_workers=n, thread_name_prefix="vbisi-fast")
        _pool_key = key
    return _pool


# ----------------------------------------------------------------------------------- class


def _banded(A, n_cols: int) -> tuple[np.ndarray, np.ndarray]:
    """A sparse interpolation operator as ``(start, W)``: row g is ``W[g] @ p[start[g]:][:w]``.

    Entries keep the CSR order (ascending column), so the sums run in the same order; gaps in a
    row's band hold zero weights.
    """
    A = A.tocsr(copy=True)  # the objective's operator stays as it is
    A.sort_indices()
    m = A.shape[0]
    counts = np.diff(A.indptr)
    if m == 0 or counts.min() < 1:
        raise InputError("every grid point needs interpolation weights", field="x")
    rows = np.repeat(np.arange(m), counts)
    first = A.indices[A.indptr[:-1]]
    last = A.indices[A.indptr[1:] - 1]
    w = int((last - first).max()) + 1
    start = np.minimum(first, n_cols - w)  # keep the band inside the samples
    W = np.zeros((m, w))
    W[rows, A.indices - start[rows]] = A.data
    return np.ascontiguousarray(start, dtype=np.int64), W


def _padded_modes(n: int) -> int:
    """Mode count padded with zero modes so that the per-step mode loop runs as vector code.

    16 or 32 (the widths :func:`_width` hands the kernels as constants), else a multiple of 8.
    """
    if n <= 16:
        return 16
    if n <= 32:
        return 32
    return -(-n // 8) * 8


def _joint_events(crossings, dof_map: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The deck-end crossings (:attr:`vbisi.inverse.objective.Objective.crossings`) as the kernels
    take them: rows ``step, axle, entering, end_dof`` (int64, (n_ev, 4)) and their fractions."""
    ev = np.array(
        [[c.step, c.axle, int(c.entering), dof_map[2 * c.node]] for c in crossings], dtype=np.int64
    ).reshape(-1, 4)
    return ev, np.array([c.fraction for c in crossings], dtype=float)


def _axle_shapes(x: np.ndarray, known, dof_table: np.ndarray) -> tuple[list, int, int]:
    """Element index and shape-function values of each axle, and the on-bridge step window.

    ``x`` (n_steps, 2) are the axle positions the bridge sees, m. Returns
    ``([elem1, N1, elem2, N2], k_start, k_stop)``.
    """
    ne = known.n_elements
    # Both axles in one call (a moved crossing rebuilds them at every offset a joint fit tries).
    _, N, _ = shape_values(x, known.length, ne, known.rigid_nodes, derivatives=False)
    # Element index as shape_values locates it (equal elements); zero N off-span. The element
    # table checked once, at each element's middle (shape_values' DOFs depend on the element).
    l = known.length / ne
    elem = np.clip(np.floor(x / l), 0, ne - 1).astype(np.int64)
    mid = shape_values((np.arange(ne) + 0.5) * l, known.length, ne, known.rigid_nodes, False)[0]
    if np.any((dof_table != mid) & (mid >= 0)):  # pragma: no cover - a bug guard
        raise AssertionError("shape-function DOFs disagree with the element table")
    shapes = []
    for i in range(2):
        shapes += [np.ascontiguousarray(elem[:, i]), np.ascontiguousarray(N[:, i], dtype=float)]
    on_any = np.any(N != 0.0, axis=(1, 2))
    on_idx = np.flatnonzero(on_any)
    if on_idx.size:
        # The bridge is at rest until the first axle arrives (zero force, zero state): start
        # one step before it; once both have left, the profile under them is zero.
        return shapes, max(int(on_idx[0]) - 1, 0), int(on_idx[-1]) + 1
    return shapes, 0, 0


class FastResidual:
    """Compiled ``Objective.residual`` for ``input="direct"``, one or many theta per call.

    Parameters
    ----------
    objective : Objective
        A direct-input objective; its precomputed, theta-independent arrays are taken over
        (pre-filtered vehicle basis signals, interpolation weights, residual filter, axle
        positions and accelerations). It is not modified.

    Attributes
    ----------
    objective : Objective
    size : int
        Length m of the residual (grid points).
    n_params : int
        Length of theta, ``12 + n_elements`` (``14 + n_elements`` with the tyre damping
        identified: ``cu1, cu2`` last).
    nfev : int
        Residual vectors evaluated so far (every row of :meth:`residuals` counts).

    Notes
    -----
    Equal to :meth:`vbisi.inverse.objective.Objective.residual` to rounding (tests/test_fast.py: 1e-9
    of the residual's magnitude). A theta of the wrong length raises :class:`InputError`
    (the plain objective returns inf). The modal time loop costs O(n_steps * n_elements) (all
    ``2 Ne`` modes, padded with zero modes to 16, 32 or a multiple of 8 for vector code); the
    eigenproblem O(n_elements^3): on the paper's 5,000 steps it is below the loop up to ~40
    elements and dominates beyond (docs/speed.md). The kernels are compiled on first use and
    cached on disk (numba ``cache=True``).

    Examples
    --------
    >>> fast = FastResidual(objective)  # doctest: +SKIP
    >>> r = fast.residual(theta)  # same as objective.residual(theta)  # doctest: +SKIP
    >>> R = fast.residuals(np.stack([theta, 1.01 * theta]))  # (2, m), in parallel  # doctest: +SKIP
    """

    def __init__(self, objective: Any):
        if objective.input != "direct":
            raise InputError(
                f"the fast residual implements input='direct' only, got {objective.input!r}",
                field="method.input",
            )
        self.objective = objective
        known = objective.known
        ne = known.n_elements
        meas = objective.measurement
        self.size = int(objective.grid.size)
        self.n_params = int(known.n_unknowns)  # 12 + Ne (+ cu1, cu2 where identified)
        self.nfev = 0
        free = free_dofs(ne, known.rigid_nodes)
        n_dof = free.size  # 2 ne for the simply supported span
        # Free DOF of each element's four DOFs; the support DOFs point at the zero row n_dof.
        dof_map = np.full(2 * (ne + 1), n_dof, dtype=np.int64)
        dof_map[free] = np.arange(n_dof)
        # Elastic bearings: their stiffness on the free deflection DOF of their node.
        k_diag = np.zeros(n_dof)
        nodes = [round(x * ne / known.length) for x in known.support_positions]
        for j, k in zip(nodes, known.support_stiffness or (), strict=False):
            if math.isfinite(k):
                k_diag[dof_map[2 * j]] += k
        dof_table = np.ascontiguousarray(
            dof_map[2 * np.arange(ne)[:, None] + np.arange(4)[None, :]], dtype=np.int64
        )
        shapes, k_start, k_stop = _axle_shapes(meas.x, known, dof_table)
        l = known.length / ne
        ke_pat, me_pat = _element_patterns(l)
        n_pad = _padded_modes(n_dof)
        interp = []
        for A in objective.interpolation:
            interp += list(_banded(A, meas.n_steps))
        filt = objective.filter
        Q = filt.trend_basis(self.size)  # polynomials in x and in each axle's time
        sos = filt.sos
        if sos is None:
            sos, gain, edge = np.zeros((0, 6)), np.ones(1), 0
        else:
            # scipy.signal.sosfiltfilt's defaults: odd extension of 3 * ntaps samples.
            ntaps = 2 * sos.shape[0] + 1 - min(int((sos[:, 2] == 0).sum()), int((sos[:, 5] == 0).sum()))
            edge = 3 * ntaps
            if self.size <= edge:
                raise InputError(
                    f"the residual grid has {self.size} points; its filter needs more than {edge}",
                    field="x",
                )
            gain = _section_dc_gains(sos)
        self._consts = (
            float(known.M),
            float(known.D),
            float(known.inertia_factor),
            float(objective.gravity),
            float(objective.dt),
            int(ne),
            int(n_pad),
            dof_map,
            float(l**3),
            float(l),
            ke_pat,
            me_pat,
            np.ascontiguousarray(objective.accelerations, dtype=float),
            shapes[0],
            shapes[1],
            shapes[2],
            shapes[3],
            dof_table,
            int(k_start),
            int(k_stop),
            *interp,
            np.ascontiguousarray(objective.filtered_input_basis[0].T, dtype=float),
            np.ascontiguousarray(objective.filtered_input_basis[1].T, dtype=float),
            np.ascontiguousarray(Q.T, dtype=float),
            np.ascontiguousarray(sos, dtype=float),
            np.ascontiguousarray(gain, dtype=float),
            int(edge),
            bool(objective.bridge_integration == "exact"),  # the bridge's integration
            k_diag,  # 31: the bearings' springs on the free DOFs (its size: their number)
            *_joint_events(objective.crossings, dof_map),  # 32, 33: the deck-end crossings
        )
        if self._consts[31] is not k_diag:  # pragma: no cover - a layout guard
            raise AssertionError("the compiled constants' layout changed: k_diag must be c[31]")
        self._dof_map = dof_map
        # Columns a bridge part depends on: d1, mu1, mu2 (contact forces) and the beam (not an
        # identified cu: the tyre damper changes the input, not the contact forces).
        self._bridge_columns = np.array([0, 5, 6, *range(9, 12 + ne)], dtype=np.int64)
        # LAPACK's BLAS may start threads for the eigenproblem of a larger beam; keep it on one.
        self._width = _width(n_pad)
        self._one = single_threaded(_residual_one) if n_dof > 32 else _residual_one
        # The objective's AR prewhitening, applied to every output (a linear last stage).
        self._white = None if objective.whitening is None else np.asarray(objective.whitening, dtype=float)
        self._last: tuple[bytes, np.ndarray] | None = None  # (theta, bridge part) of the last residual
        # Damped tyres (a known or identified cu): the direct input is a lag whose time constant
        # cu/ku depends on theta, so the vehicle part is not a combination of pre-filtered signals; it is
        # formed at the samples and filtered with the bridge part's own compiled stages.
        self._damped = bool(known.tyre_damped)
        self._parts: dict[tuple, np.ndarray] = {}  # per-axle filtered parts (_damped_residual)
        self._t = np.asarray(meas.t - meas.t[0], dtype=float)

    # ------------------------------------------------------------------ evaluation

    def _check(self, thetas: np.ndarray) -> np.ndarray:
        thetas = np.ascontiguousarray(thetas, dtype=float)
        if thetas.ndim != 2 or thetas.shape[1] != self.n_params:
            raise InputError(
                f"theta must have {self.n_params} values (the unknowns), got shape {thetas.shape}",
                field="theta",
            )
        return thetas

    def with_bridge_positions(self, x: np.ndarray, objective=None) -> FastResidual:
        """The same residual with the bridge seeing the axles at ``x`` (grid and road unchanged).

        Only the shape functions at the axles and the on-bridge window are rebuilt (O(n_steps));
        used for a common along-track position offset (:meth:`vbisi.inverse.objective.Objective.with_offset`).
        On a deck whose ends are on bearings the crossings of the ends move with the axles, and
        with them the jumps of the axles' accelerations: ``objective``, the moved objective
        (:meth:`vbisi.inverse.objective.Objective.with_bridge_positions`), then gives the
        crossings and its vehicle part (integrated across the jumps at their new times).

        Parameters
        ----------
        x : ndarray, shape (n_steps, 2)
            Front and rear axle positions the bridge sees, m.
        objective : Objective, optional
            The objective of positions ``x`` (default: this one's crossings and vehicle part).
        """
        import copy

        c = list(self._consts)
        shapes, k_start, k_stop = _axle_shapes(np.asarray(x, dtype=float), self.objective.known, c[17])
        c[13:17] = shapes
        c[18], c[19] = int(k_start), int(k_stop)
        new = copy.copy(self)
        if objective is None:
            known = self.objective.known
            ends = _signals.free_ends(known.n_elements, known.rigid_nodes)
            moved = _signals.deck_end_crossings(x, known.length, known.n_elements, ends)
            if moved != self.objective.crossings:
                raise ValueError("the axles cross a bearing's deck end elsewhere: pass the moved objective")
        elif objective.crossings != self.objective.crossings:
            c[24] = np.ascontiguousarray(objective.filtered_input_basis[0].T, dtype=float)
            c[25] = np.ascontiguousarray(objective.filtered_input_basis[1].T, dtype=float)
            c[32], c[33] = _joint_events(objective.crossings, self._dof_map)
            new.objective = objective  # its vehicle part (the damped tyres' input)
            new._parts = {}
        new._consts = tuple(c)
        new.nfev = 0
        new._last = None  # another bridge part
        return new

    def with_whitening(self, a: np.ndarray | None) -> FastResidual:
        """The same residual with the AR prewhitening ``a`` (None: off) as its last stage."""
        import copy

        new = copy.copy(self)
        new._white = None if a is None else np.asarray(a, dtype=float).copy()
        new.nfev = 0
        return new

    def _w(self, r: np.ndarray) -> np.ndarray:
        """The last stages of every output: the filter's lines fitted out (grid on the last
        axis; :meth:`vbisi.inverse.signals.ResidualFilter.remove_lines`), then the whitening."""
        r = self.objective.filter.remove_lines(r)
        return r if self._white is None else ar_whiten(r, self._white)

    def residual(self, theta: np.ndarray) -> np.ndarray:
        """The filtered residual ``F(R1 - R2)`` on the grid, shape (m,); all inf if infeasible.

        Parameters
        ----------
        theta : ndarray, shape (12 + Ne,)
            The unknowns, order of :func:`vbisi.model.params.parameter_names`, SI units.

        Returns
        -------
        ndarray, shape (m,)
            Same as :meth:`vbisi.inverse.objective.Objective.residual` (m), on one thread.
        """
        theta = self._check(np.reshape(theta, (1, -1)))[0]
        self.nfev += 1
        keep = np.empty(self.size)
        out, kept = self._one(theta, self._consts, self.size, self._width, not self._damped, keep)
        if self._damped and kept:
            out = self._damped_residual(theta, out)
        # The bridge part of the last theta: a Jacobian at this theta (least squares asks for
        # one at each point it accepts, right after the residual there) reuses it as its base
        # row's (:meth:`residuals`; the same bits as computing it again).
        self._last = (theta.tobytes(), keep) if kept else None
        return self._w(out)

    def bridge_part(self, theta: np.ndarray) -> np.ndarray:
        """The filtered bridge part of the residual, ``F(N(x1) . y - N(x2) . y)`` on the grid.

        ``residual(theta) = F(U1 - U2) - bridge_part(theta)`` with ``U_i`` the direct input
        profiles; the bridge part does not depend on how the input is estimated, so an
        objective with another input estimate can subtract it from its own ``F(U1 - U2)``.

        Parameters
        ----------
        theta : ndarray, shape (12 + Ne,)

        Returns
        -------
        ndarray, shape (m,)
            m; all inf if theta is infeasible.
        """
        theta = self._check(np.reshape(theta, (1, -1)))[0]
        return self._w(self._one(theta, self._consts, self.size, self._width, False, _NO_KEEP)[0])

    @single_threaded
    def residuals(self, thetas: np.ndarray, workers: int | None = None) -> np.ndarray:
        """Residuals of several theta in one call, rows in parallel.

        Parameters
        ----------
        thetas : ndarray, shape (k, 12 + Ne)
            One theta per row.
        workers : int, optional
            Threads; default :func:`numba.get_num_threads` (so ``numba.set_num_threads(1)``
            makes it serial).

        Returns
        -------
        ndarray, shape (k, m)
            Row ``r`` is ``residual(thetas[r])``, bit for bit (a row of inf where infeasible).

        Notes
        -----
        Rows whose contact-force and bridge parameters (``d1, mu1, mu2, rhoA, alpha, beta, EI``)
        equal an earlier row's share its bridge part, e.g. the ``cs, ks, ku`` columns of a
        forward-difference Jacobian; rows that also share ``rhoA`` and ``EI`` (its ``d1, mu1,
        mu2, alpha, beta`` columns) share the eigenproblem (:func:`_bridge_rows`), and a first
        row equal to the last :meth:`residual`'s theta takes that call's bridge part (least
        squares asks for the Jacobian right after the residual at each point it accepts). The
        same bits either way. The bridge parts run on Python threads executing compiled
        code without the GIL, in contiguous blocks of rows. (Not numba's ``prange``: with its
        OpenMP layer on a 2-core machine where another job held one core, its spinning
        barriers made a 20-row batch 2-4x slower than one thread; plain threads then cost
        nothing.)
        """
        thetas = self._check(thetas)
        k = thetas.shape[0]
        self.nfev += k
        c = self._consts
        rep, group = _bridge_groups(thetas, self._bridge_columns, c[0], c[1])
        u = rep.size
        bridge = np.empty((u, self.size))
        ok = np.zeros(u, dtype=np.bool_)
        first = 0  # rows from which on bridge parts are computed
        last = self._last
        if last is not None and u and thetas[rep[0]].tobytes() == last[0]:
            bridge[0], ok[0], first = last[1], True, 1  # the last residual's (see residual)
        n = max(1, min(u - first, numba.get_num_threads() if workers is None else int(workers)))
        if n == 1:
            _bridge_rows(thetas, rep, c, bridge, ok, first, u, self._width)
        else:
            edges = [int(e) for e in np.linspace(first, u, n + 1).round()]
            pool = _thread_pool(n - 1)
            jobs = [
                pool.submit(_bridge_rows, thetas, rep, c, bridge, ok, lo, hi, self._width)
                for lo, hi in itertools.pairwise(edges[:-1])
            ]
            _bridge_rows(thetas, rep, c, bridge, ok, edges[-2], edges[-1], self._width)  # this thread's share
            for job in jobs:
                job.result()
        out = np.empty((k, self.size))
        if self._damped:
            for r in range(k):
                q = group[r]
                out[r] = self._damped_residual(thetas[r], bridge[q]) if q >= 0 and ok[q] else np.inf
        else:
            _combine_rows(thetas, group, ok, c, bridge, out)
        return self._w(out)

    def _damped_residual(self, theta: np.ndarray, bridge: np.ndarray) -> np.ndarray:
        """The residual of a feasible theta with damped tyres from its bridge part: ``F(U1 -
        U2) - bridge`` with the direct input through the tyres' lag, less its fit by the lags'
        free responses (as :func:`vbisi.inverse.signals.project_lag_modes`).

        Each axle's filtered input depends on that axle's ``mu, cs, ks, ku, cu`` only and its
        lag's free response on ``cu/ku`` only: both are kept for the parameters last seen, so that
        the columns of a Jacobian that leave an axle unchanged reuse its parts (the same bits).
        The tyre damping is the known one, or ``theta``'s last two values where identified.
        """
        known = self.objective.known
        ne = known.n_elements
        cu = (float(theta[12 + ne]), float(theta[13 + ne])) if known.cu_identified else (known.cu1, known.cu2)
        r = -bridge
        for i in range(2):
            mu, cs, ks, ku = (float(theta[j + i]) for j in (5, 1, 3, 7))
            key = ("u", mu, cs, ks, ku, cu[i])
            part = self._axle_part(i, key, self.objective.axle_input, i, mu, cs, ks, ku, cu[i])
            r = r + part if i == 0 else r - part
        Q = self._lag_basis(float(theta[7]), float(theta[8]), cu)
        return r - (r @ Q) @ Q.T

    def _lag_basis(self, ku1: float, ku2: float, cu: tuple[float, float]) -> np.ndarray:
        """Orthonormal columns spanning the filtered lag modes of the damped tyres (cached)."""
        key = ("Q", ku1, ku2, *cu)
        if key not in self._parts:
            modes = np.zeros((self.size, 2))
            for i, ku in enumerate((ku1, ku2)):
                if cu[i]:
                    modes[:, i] = self._axle_part(i, ("h", ku, cu[i]), self._lag_mode, cu[i] / ku)
            # (filtered as the plain path's, its lines fitted out: the lag basis is then
            # orthogonal to them, and the two projections are the one of their union's span)
            self._parts[key] = lag_basis(self.objective.filter.remove_lines(modes.T).T)
        return self._parts[key]

    def _lag_mode(self, tau: float) -> np.ndarray:
        """A lag's free response ``exp(-t/tau)`` at the record's samples."""
        return np.exp(-self._t / tau)

    def _axle_part(self, axle: int, key: tuple, signal: Callable[..., np.ndarray], *args) -> np.ndarray:
        """``F(A_axle @ signal(*args))`` on the grid (the first axle's sign), cached by ``key``."""
        key = (axle, *key)
        cache = self._parts
        if key not in cache:
            if len(cache) >= 64:
                cache.clear()
            u = np.zeros((self.objective.measurement.n_steps, 2))
            u[:, axle] = signal(*args)
            part = _input_part(u, self._consts, self.size)
            cache[key] = part if axle == 0 else -part
        return cache[key]

    def bridge_part_on(self, theta: np.ndarray, acc: np.ndarray, gravity: float) -> np.ndarray:
        """:meth:`bridge_part` under other measured accelerations (same axle positions).

        Parameters
        ----------
        theta : ndarray, shape (12 + Ne,)
        acc : ndarray, shape (n_steps, 4)
            Accelerations ``[z_s1, z_s2, z_u1, z_u2]``, m/s^2, whose contact forces load the
            bridge.
        gravity : float
            m/s^2; 0 for noise-only accelerations (no static axle loads).

        Returns
        -------
        ndarray, shape (m,)
            m; all inf if theta is infeasible.
        """
        theta = self._check(np.reshape(theta, (1, -1)))[0]
        acc = np.ascontiguousarray(acc, dtype=float)
        if acc.shape != self._consts[12].shape:
            raise InputError(f"acc must have shape {self._consts[12].shape}, got {acc.shape}", field="acc")
        c = list(self._consts)
        c[3] = float(gravity)
        c[12] = acc
        return self._w(self._one(theta, tuple(c), self.size, self._width, False, _NO_KEEP)[0])

    def __call__(self, theta: np.ndarray) -> float:
        """J(theta), the sum of squares of :meth:`residual` (Eq. 46); inf if infeasible."""
        r = self.residual(theta)
        if not np.isfinite(r[0]):
            return np.inf
        return float(r @ r)

    def input_part(self, u: np.ndarray) -> np.ndarray:
        """The filtered input-profile part of the residual, ``F(U1 - U2)`` on the grid.

        With :meth:`bridge_part` this gives the residual of any input estimate:
        ``input_part(u) - bridge_part(theta)`` is ``Objective.residual`` for an objective whose
        input profile under the axles is ``u`` (e.g. ``input="kalman"``), to rounding.

        Parameters
        ----------
        u : ndarray, shape (n_steps, 2)
            Input profile under the front and rear axle, m, at the measurement's samples.

        Returns
        -------
        ndarray, shape (m,)
            m.
        """
        u = np.asarray(u, dtype=float)
        if u.shape != (self.objective.measurement.n_steps, 2):
            raise InputError(
                f"u must have shape ({self.objective.measurement.n_steps}, 2), got {u.shape}", field="u"
            )
        return self._w(_input_part(u, self._consts, self.size))

    # ------------------------------------------------------------------ Jacobians

    def _difference(
        self, p0: np.ndarray, h: np.ndarray, prior: np.ndarray, scale=1.0, fill=None, extra=None
    ) -> np.ndarray:
        """Columns ``(f(p0 + dx_j e_j) - f(p0)) / dx_j`` with ``f(p) = r(prior exp(p))``.

        ``f`` optionally as identify's least-squares function: rows with a non-finite residual
        replaced by ``fill``, times ``scale``, with ``extra(p)`` appended. The p + 1 residuals
        come from one parallel call.
        """
        n = self.n_params
        P = np.repeat(p0[None, :], n + 1, axis=0)
        diag = np.arange(n)
        P[1 + diag, diag] += h
        dx = P[1 + diag, diag] - p0  # the step actually taken
        R = self.residuals(prior * np.exp(P))
        if fill is not None:
            bad = ~np.all(np.isfinite(R), axis=1)
            if bad.any():
                R[bad] = fill
        if scale != 1.0:
            R *= scale
        E = None if extra is None else np.vstack([np.asarray(extra(P[i]), dtype=float) for i in range(n + 1)])
        m = R.shape[1]
        # Column-major like scipy's approx_derivative (J_transposed.T): the trust-region SVD of
        # least_squares then sees the same bits. The differences are written in place (the
        # same operations as ``(R[1:] - R[0]) / dx``, without the temporaries).
        D = np.empty((n, m + (0 if E is None else E.shape[1])))
        np.subtract(R[1:], R[0], out=D[:, :m])
        D[:, :m] /= dx[:, None]
        if E is not None:
            D[:, m:] = (E[1:] - E[0]) / dx[:, None]
        return D.T

    def jacobian(self, theta: np.ndarray, rel_step: float = 1e-5) -> np.ndarray:
        """Forward-difference Jacobian of the residual with respect to ``log(theta)``.

        Column ``j`` is ``(r(theta_j exp(rel_step)) - r(theta)) / rel_step`` (only parameter
        ``j`` changed); all ``n_params + 1`` residuals are evaluated in one parallel call, and
        the columns of ``cs1, cs2, ks1, ks2, ku1, ku2`` (which leave the contact forces and the
        bridge unchanged) reuse the bridge part of ``theta``. An infeasible theta gives
        non-finite columns.

        Parameters
        ----------
        theta : ndarray, shape (12 + Ne,)
        rel_step : float
            Step in ``log(theta)`` (about a relative step in theta).

        Returns
        -------
        ndarray, shape (m, 12 + Ne)
            ``d r / d log(theta)``, m.
        """
        theta = self._check(np.reshape(theta, (1, -1)))[0]
        h = np.full(self.n_params, float(rel_step))
        return self._difference(np.zeros(self.n_params), h, theta)

    def least_squares_jac(
        self,
        prior: np.ndarray,
        bounds: tuple[np.ndarray, np.ndarray] | None = None,
        diff_step: float = 1e-5,
        *,
        scale: float = 1.0,
        fill: float | None = None,
        extra: Callable[[np.ndarray], np.ndarray] | None = None,
    ) -> Callable[..., np.ndarray]:
        """A ``jac=`` callable for :func:`scipy.optimize.least_squares` in ``p = log(theta/prior)``.

        For ``fun(p) = residual(prior * exp(p))`` it returns what ``least_squares`` computes by
        itself with ``jac="2-point", diff_step=diff_step, bounds=bounds``: the same steps
        (``diff_step * sign(p) * |p|``, ``sqrt(eps) * max(1, |p|)`` where that is zero, reversed
        or shortened to stay inside the bounds, as ``scipy.optimize._numdiff`` does) and the
        same forward differences, with all ``n + 1`` residuals in one parallel call; so
        ``least_squares`` takes the very steps it takes with ``"2-point"``.

        Parameters
        ----------
        prior : ndarray, shape (12 + Ne,)
            The reference theta of the log-parameters.
        bounds : (lo, hi), optional
            Bounds on ``p`` passed to ``least_squares`` (arrays of shape (12 + Ne,)).
        diff_step : float
            ``least_squares``' ``diff_step``.
        scale, fill, extra : optional
            For ``fun(p) = [scale * r, extra(p)]`` with a non-finite ``r`` replaced by ``fill``
            (e.g. :func:`vbisi.inverse.identify.identify`'s MAP residual: ``scale = 1 / sqrt(s2)``,
            ``fill = big / scale``, ``extra = lambda p: p / prior_sigma``).

        Returns
        -------
        callable
            ``jac(p, *args, **kwargs) -> ndarray, shape (m + len(extra(p)), 12 + Ne)``.
        """
        prior = self._check(np.reshape(prior, (1, -1)))[0].copy()
        n = self.n_params
        if bounds is None:
            lo, hi = np.full(n, -np.inf), np.full(n, np.inf)
        else:
            lo = np.broadcast_to(np.asarray(bounds[0], dtype=float), (n,))
            hi = np.broadcast_to(np.asarray(bounds[1], dtype=float), (n,))
        rel = float(diff_step)

        def jac(p: np.ndarray, *args, **kwargs) -> np.ndarray:
            p = np.asarray(p, dtype=float)
            h = _scipy_2point_step(p, rel, lo, hi)
            return self._difference(p, h, prior, scale, fill, extra)

        return jac


def _scipy_2point_step(x0: np.ndarray, rel_step: float, lb: np.ndarray, ub: np.ndarray) -> np.ndarray:
    """The steps of ``scipy.optimize._numdiff.approx_derivative(method="2-point")`` at ``x0``."""
    sign_x0 = (x0 >= 0).astype(float) * 2 - 1
    h = rel_step * sign_x0 * np.abs(x0)
    dx = (x0 + h) - x0
    h = np.where(dx == 0, _EPS_2POINT * sign_x0 * np.maximum(1.0, np.abs(x0)), h)
    if np.all((lb == -np.inf) & (ub == np.inf)):
        return h
    lower_dist = x0 - lb
    upper_dist = ub - x0
    x = x0 + h
    violated = (x < lb) | (x > ub)
    fitting = np.abs(h) <= np.maximum(lower_dist, upper_dist)
    h_adj = h.copy()
    h_adj[violated & fitting] *= -1
    forward = (upper_dist >= lower_dist) & ~fitting
    h_adj[forward] = upper_dist[forward]
    backward = (upper_dist < lower_dist) & ~fitting
    h_adj[backward] = -lower_dist[backward]
    return h_adj


# ------------------------------------------------------------------------------ the road (issue 25)


@numba.njit(cache=True, fastmath=False, nogil=True)
def _profile_rows(thetas, c, width, out, ok):  # pragma: no cover - compiled
    """The bridge's deflection under each axle at the record's samples for every row of
    ``thetas`` into ``out[r, 0]`` and ``out[r, 1]`` (the ``p0, p1`` of :func:`_bridge_profile`);
    ``ok[r]`` False (``out[r]`` untouched) where the row is infeasible.

    A row whose beam stiffness and mass equal the last row that solved the eigenproblem takes
    its modes (the same bits, as :func:`_bridge_rows`).
    """
    w2 = np.zeros(c[6])
    phi = np.zeros((c[31].size + 1, c[6]))
    info = -1
    last = -1
    for r in range(thetas.shape[0]):
        theta = thetas[r]
        if not _feasible(theta, c[0], c[1]):
            ok[r] = False
            continue
        w2, cm, phi, info, last = _row_modes(thetas, r, last, c, w2, phi, info)
        if info != 0:
            ok[r] = False
            continue
        p0, p1 = _profiles(theta, c, width, w2, cm, phi)
        out[r, 0, :] = p0
        out[r, 1, :] = p1
        ok[r] = True


def axle_profiles(
    fast: FastResidual, thetas: np.ndarray, acc: np.ndarray | None = None, gravity: float | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """The bridge's deflection under each axle at the record's samples, for several theta.

    The bridge part of each axle's road (:meth:`vbisi.inverse.objective.Objective.road` is the
    input profile minus it, interpolated and detrended): the profile of the plain path's
    ``_bridge`` to rounding, from the compiled time loop of :class:`FastResidual`.

    Parameters
    ----------
    fast : FastResidual
        The objective's compiled residual (its axle positions as the bridge sees them).
    thetas : ndarray, shape (k, 12 + Ne)
    acc : ndarray, shape (n_steps, 4), optional
        Other accelerations whose contact forces load the bridge (default the record's).
    gravity : float, optional
        m/s^2 (default the objective's); 0 for noise-only accelerations.

    Returns
    -------
    profiles : ndarray, shape (k, 2, n_steps)
        m (rows where ``ok`` is False are zero).
    ok : ndarray of bool, shape (k,)
        False where the row is infeasible.
    """
    thetas = fast._check(np.atleast_2d(thetas))
    c = fast._consts
    if acc is not None or gravity is not None:
        c = list(c)
        if acc is not None:
            acc = np.ascontiguousarray(acc, dtype=float)
            if acc.shape != c[12].shape:
                raise InputError(f"acc must have shape {c[12].shape}, got {acc.shape}", field="acc")
            c[12] = acc
        if gravity is not None:
            c[3] = float(gravity)
        c = tuple(c)
    out = np.zeros((thetas.shape[0], 2, c[12].shape[0]))
    ok = np.zeros(thetas.shape[0], dtype=np.bool_)
    _profile_rows(thetas, c, fast._width, out, ok)
    return out, ok
