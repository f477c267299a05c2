"""Kalman filtering of the extended vehicle state: discretisation, filter, Robbins–Monro, RTS.

The vehicle model ``M z̈ + C ż + K z = Fu u`` (``n`` DOF, ``m`` inputs) is extended with the
input profile ``u`` and its rate ``u̇`` into the state ``Z = [z, ż, u, u̇]`` (``2n + 2m``) and
observed through ``s = [z̈, z]`` (``2n``), paper Sec. 4.5.1 (Eqs. 27–45). Functions:

- :func:`extended_model` -- continuous and discrete (matrix exponential) extended model.
- :func:`kalman_filter` -- covariance-form filter, Joseph update, optional Robbins–Monro
  adaptation of ``Q`` and ``R``, Gaussian innovation log-likelihood.
- :func:`rts_smoother` -- Rauch–Tung–Striebel fixed-interval smoother.
- :func:`steady_state_gain` -- gain and predicted covariance from the discrete Riccati equation.
- :func:`estimate_input` -- the vbisi use: input profile ``u(t)`` from measured ``z̈`` and ``z``.

Conventions
-----------
SI units; time on axis 0 (``(n_steps, n_channels)``); ``F`` maps the state at step ``k`` to step
``k + 1``. ``x0, P0`` are the *prior* (predicted) mean and covariance of the state at step 0,
before ``s[0]`` is used, so ``x_pred[0] == x0`` and ``P_pred[0] == P0``.

Every algorithm exists once per backend: ``backend="numpy"`` is the plain reference,
``backend="numba"`` (default) a compiled transcription of the same steps, tested equal.

Cost (half car, 12 states, 5,000 steps, one 2-core Xeon): the exact time-varying filter and
smoother carry a 12×12 covariance per step, ~50 ms per :func:`estimate_input` call with numba
(~0.4 s with NumPy). ``gain="steady"`` (fixed ``Q``, ``R``) propagates means only, ~1.5 ms.
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Callable
from dataclasses import dataclass
from typing import Literal

import numba
import numpy as np
import scipy.linalg

import vbisi.base.stack as _stack
from vbisi.base.numba_cache import drop_stale_kernels, ensure_writable_cache
from vbisi.base.stack import stack_empty
from vbisi.errors import ConvergenceError, InputError

ensure_writable_cache()  # before the kernels: numba needs a writable cache folder
drop_stale_kernels(__file__, [_stack.__file__])  # its kernels call _stack's: see vbisi.base.numba_cache

__all__ = [
    "P0_INPUT_RATE_VAR",
    "P0_INPUT_VAR",
    "P0_VELOCITY_VAR",
    "RM_K0",
    "TABLE3_Q",
    "TABLE3_R",
    "ExtendedModel",
    "InputEstimate",
    "KalmanResult",
    "SteadyInput",
    "estimate_input",
    "extended_model",
    "kalman_filter",
    "robbins_monro_steps",
    "rts_smoother",
    "steady_state_gain",
]

#: Paper Table 3: initial diagonal of Q for the half car, state order
#: ``[z_s1, z_s2, z_u1, z_u2, ż_s1, ż_s2, ż_u1, ż_u2, u1, u2, u̇1, u̇2]`` (m², (m/s)²).
TABLE3_Q = np.array(
    [1.35e-4, 1.47e-4, 1.84e-4, 1.85e-4, 5.11e-4, 5.73e-4, 1.2e-3, 1.2e-3, 1e-9, 1e-9, 1.0, 1.0]
)
TABLE3_Q.setflags(write=False)
#: Paper Table 3: initial diagonal of R for the half car, observation order
#: ``[z̈_s1, z̈_s2, z̈_u1, z̈_u2, z_s1, z_s2, z_u1, z_u2]`` ((m/s²)², m²).
TABLE3_R = np.array([4.5e-3, 5.2e-3, 3.34e-3, 3.34e-3, 1.25e-4, 1.37e-4, 1.74e-4, 1.75e-4])
TABLE3_R.setflags(write=False)

#: Offset ``k0`` of the default Robbins–Monro step sizes ``alpha_k = 1 / (k + k0)``: the initial
#: ``Q``, ``R`` count as ``k0`` samples, so after ``k`` steps the estimate is the average of the
#: initial guess (weight ``k0``) and the ``k`` per-step estimates.
RM_K0 = 100.0

#: Default prior variance of the initial velocities in :func:`estimate_input` ((m/s)²).
P0_VELOCITY_VAR = 1e-2
#: Default prior variance of the initial input profile in :func:`estimate_input` (m²).
P0_INPUT_VAR = 1e-4
#: Default prior variance of the initial input-profile rate in :func:`estimate_input` ((m/s)²).
P0_INPUT_RATE_VAR = 1e-2

Backend = Literal["numba", "numpy"]
StepSize = float | Callable[[int], float] | None


# --------------------------------------------------------------------------------------------
# Result and model objects
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class ExtendedModel:
    """Extended state-space model of a vehicle with unknown input profile.

    Attributes
    ----------
    F : ndarray, shape (2n + 2m, 2n + 2m)
        Discrete transition ``Z_{k+1} = F Z_k`` over one step ``dt`` (dimensionless blocks mixed
        with s and 1/s, the state being ``[z (m), ż (m/s), u (m), u̇ (m/s)]``).
    H : ndarray, shape (2n, 2n + 2m)
        Observation ``s_k = H Z_k`` with ``s = [z̈ (m/s²), z (m)]``.
    Ac : ndarray, shape (2n + 2m, 2n + 2m)
        Continuous system matrix ``dZ/dt = Ac Z`` (1/s blocks).
    dt : float
        Time step (s).
    """

    F: np.ndarray
    H: np.ndarray
    Ac: np.ndarray
    dt: float

    @property
    def n_dof(self) -> int:
        """Number of vehicle DOF ``n``."""
        return self.H.shape[0] // 2

    @property
    def n_input(self) -> int:
        """Number of inputs ``m``."""
        return (self.F.shape[0] - 2 * self.n_dof) // 2

    @property
    def n_state(self) -> int:
        """State size ``2n + 2m``."""
        return self.F.shape[0]


@dataclass(frozen=True)
class KalmanResult:
    """Output of :func:`kalman_filter`; ``n`` states, ``m`` observations, time on axis 0.

    Attributes
    ----------
    x_filt : ndarray, shape (n_steps, n)
        Filtered means ``E[x_k | s_0..s_k]``.
    P_filt : ndarray, shape (n_steps, n, n)
        Filtered covariances.
    x_pred : ndarray, shape (n_steps, n)
        Predicted means ``E[x_k | s_0..s_{k-1}]`` (``x_pred[0] = x0``).
    P_pred : ndarray, shape (n_steps, n, n)
        Predicted covariances (``P_pred[0] = P0``).
    innovations : ndarray, shape (n_steps, m)
        ``s_k - H x_pred[k]``.
    S : ndarray, shape (n_steps, m, m)
        Innovation covariances ``H P_pred[k] H^T + R_k``.
    Q : ndarray, shape (n, n)
        Process-noise covariance at the end (the input ``Q`` unless adaptive).
    R : ndarray, shape (m, m)
        Measurement-noise covariance at the end (the input ``R`` unless adaptive).
    loglik : float
        Gaussian innovation log-likelihood ``sum_k log N(innovations[k]; 0, S[k])``.
    """

    x_filt: np.ndarray
    P_filt: np.ndarray
    x_pred: np.ndarray
    P_pred: np.ndarray
    innovations: np.ndarray
    S: np.ndarray
    Q: np.ndarray
    R: np.ndarray
    loglik: float


@dataclass(frozen=True)
class InputEstimate:
    """Output of :func:`estimate_input`; ``n`` vehicle DOF, ``m`` inputs, time on axis 0.

    Attributes
    ----------
    u : ndarray, shape (n_steps, m)
        Estimated input profile under each axle (m).
    u_dot : ndarray, shape (n_steps, m)
        Its time derivative (m/s).
    x : ndarray, shape (n_steps, 2n + 2m)
        Full estimated state ``[z, ż, u, u̇]`` (smoothed when ``smoothed``).
    Q : ndarray, shape (2n + 2m, 2n + 2m)
        Final process-noise covariance.
    R : ndarray, shape (2n, 2n)
        Final measurement-noise covariance.
    loglik : float
        Gaussian innovation log-likelihood of the forward pass.
    smoothed : bool
        Whether the RTS smoother was applied.
    """

    u: np.ndarray
    u_dot: np.ndarray
    x: np.ndarray
    Q: np.ndarray
    R: np.ndarray
    loglik: float
    smoothed: bool


# --------------------------------------------------------------------------------------------
# Validation helpers
# --------------------------------------------------------------------------------------------


def _as_matrix(a: object, name: str, shape: tuple[int | None, int | None]) -> np.ndarray:
    arr = np.ascontiguousarray(a, dtype=np.float64)
    if not arr.flags.writeable:  # read-only arrays would compile a second kernel variant
        arr = arr.copy()
    if arr.ndim != len(shape) or any(
        want is not None and got != want for got, want in zip(arr.shape, shape, strict=True)
    ):
        want_txt = "(" + ", ".join("*" if w is None else str(w) for w in shape) + ")"
        raise InputError(f"expected shape {want_txt}, got {arr.shape}", field=name)
    if not np.all(np.isfinite(arr)):
        raise InputError("contains NaN or inf", field=name)
    return arr


def _check_symmetric(a: np.ndarray, name: str) -> np.ndarray:
    scale = max(float(np.max(np.abs(a))), np.finfo(float).tiny)
    if np.max(np.abs(a - a.T)) > 1e-10 * scale:
        raise InputError("must be symmetric", field=name)
    return np.ascontiguousarray(0.5 * (a + a.T))


def _check_backend(backend: str) -> None:
    if backend not in ("numba", "numpy"):
        raise InputError(f"unknown backend {backend!r}; use 'numba' or 'numpy'", field="backend")


def robbins_monro_steps(alpha: StepSize, n_steps: int, *, name: str = "alpha") -> np.ndarray:
    """Robbins–Monro step sizes ``alpha_k`` for the updates ``k = 1, ..., n_steps``.

    Parameters
    ----------
    alpha : float, callable or None
        A constant in ``[0, 1]``; a callable ``k -> alpha_k`` called with the 1-based update
        count ``k``; or ``None`` for the default decaying schedule ``alpha_k = 1 / (k + RM_K0)``,
        which satisfies the Robbins–Monro conditions ``sum alpha_k = inf``,
        ``sum alpha_k² < inf``.
    n_steps : int
        Number of updates.
    name : str, optional
        Parameter name used in error messages.

    Returns
    -------
    ndarray, shape (n_steps,)
        Step sizes, each in ``[0, 1]``; ``alpha_k = 0`` leaves the covariance unchanged.

    Examples
    --------
    >>> robbins_monro_steps(None, 3)
    array([0.00990099, 0.00980392, 0.00970874])
    """
    k = np.arange(1, n_steps + 1, dtype=np.float64)
    if alpha is None:
        steps = 1.0 / (k + RM_K0)
    elif callable(alpha):
        steps = np.array([float(alpha(int(i))) for i in range(1, n_steps + 1)], dtype=np.float64)
    else:
        steps = np.full(n_steps, float(alpha))
    if steps.size and not (np.all(np.isfinite(steps)) and steps.min() >= 0 and steps.max() <= 1):
        raise InputError("step sizes must lie in [0, 1]", field=name)
    return steps


# --------------------------------------------------------------------------------------------
# Extended model
# --------------------------------------------------------------------------------------------


def extended_model(
    M: np.ndarray, C: np.ndarray, K: np.ndarray, Fu: np.ndarray, dt: float, Cu: np.ndarray | None = None
) -> ExtendedModel:
    """Extended state-space model ``Z = [z, ż, u, u̇]``, ``s = [z̈, z]`` of a linear vehicle.

    Parameters
    ----------
    M, C, K : ndarray, shape (n, n)
        Mass (kg, kg m), damping (N s/m) and stiffness (N/m) matrices of
        ``M z̈ + C ż + K z = Fu u``; ``M`` need not be symmetric (the half car's is not).
    Fu : ndarray, shape (n, m)
        Input matrix (N/m): force on each DOF per metre of each input profile, e.g. ``k_u1``
        and ``k_u2`` on the unsprung rows of the half car.
    dt : float
        Time step (s), > 0.
    Cu : ndarray, shape (n, m), optional
        Input-rate matrix (N s/m) of ``M z̈ + C ż + K z = Fu u + Cu u̇``: tyre damping ``c_u1``,
        ``c_u2`` on the unsprung rows (default: none, the paper's model).

    Returns
    -------
    ExtendedModel
        ``F = expm(Ac dt)``, ``H`` and ``Ac`` as below, and ``dt``.

    Notes
    -----
    Paper Eqs. 27–34 with the correction of Eq. 32 (docs/method.md): the input rows read
    ``du/dt = u̇`` and ``du̇/dt = 0`` (``u̇`` is a random walk driven by process noise), so ::

        Ac = [[ 0,      I,      0,       0    ],
              [-M⁻¹K, -M⁻¹C,  M⁻¹Fu,  M⁻¹Cu ],
              [ 0,      0,      0,       I ],
              [ 0,      0,      0,       0 ]]

    ``F`` is the matrix exponential of Eq. 31, computed by :func:`scipy.linalg.expm` (Padé with
    scaling and squaring) rather than by the eigendecomposition of Eq. 31, which fails for the
    defective eigenvalue 0 of the input block; the input rows of ``F`` are set to their exact
    values ``[0, 0, I, dt I]`` and ``[0, 0, 0, I]``. ``H`` (missing from the paper as Eq. 34) stacks
    the acceleration rows ``[-M⁻¹K, -M⁻¹C, M⁻¹Fu, M⁻¹Cu]`` and the displacement rows
    ``[I, 0, 0, 0]``. Tyre damping needs nothing more: ``u̇`` is a state already.

    Examples
    --------
    >>> m = extended_model([[1.0]], [[0.0]], [[4.0]], [[4.0]], 0.01)
    >>> m.F.shape, m.H.shape
    ((4, 4), (2, 4))
    """
    M = _as_matrix(M, "M", (None, None))
    n = M.shape[0]
    if M.shape != (n, n) or n == 0:
        raise InputError(f"expected a square matrix, got {M.shape}", field="M")
    C = _as_matrix(C, "C", (n, n))
    K = _as_matrix(K, "K", (n, n))
    Fu = _as_matrix(Fu, "Fu", (n, None))
    m = Fu.shape[1]
    if m == 0:
        raise InputError("needs at least one input column", field="Fu")
    if not (np.isfinite(dt) and dt > 0):
        raise InputError(f"must be a positive finite time step, got {dt}", field="dt")
    if Cu is not None:
        Cu = _as_matrix(Cu, "Cu", (n, m))
    return _extended_model(M, C, K, Fu, float(dt), Cu)


def _extended_model(M, C, K, Fu, dt: float, Cu=None) -> ExtendedModel:
    """:func:`extended_model` on checked float arrays (the objective's hot path)."""
    n, m = Fu.shape
    with warnings.catch_warnings():  # a singular M warns here; it is reported just below
        warnings.simplefilter("ignore", scipy.linalg.LinAlgWarning)
        lu = scipy.linalg.lu_factor(M, check_finite=False)
    if np.min(np.abs(np.diag(lu[0]))) <= 1e-14 * np.max(np.abs(M)):
        raise InputError("mass matrix is singular", field="M")
    MiKCF = scipy.linalg.lu_solve(lu, np.hstack([K, C, Fu]), check_finite=False)
    N = 2 * n + 2 * m
    Ac = np.zeros((N, N))
    Ac[:n, n : 2 * n] = np.eye(n)
    Ac[n : 2 * n, :n] = -MiKCF[:, :n]
    Ac[n : 2 * n, n : 2 * n] = -MiKCF[:, n : 2 * n]
    Ac[n : 2 * n, 2 * n : 2 * n + m] = MiKCF[:, 2 * n :]
    Ac[2 * n : 2 * n + m, 2 * n + m :] = np.eye(m)
    if Cu is not None and np.any(Cu != 0):
        Ac[n : 2 * n, 2 * n + m :] = scipy.linalg.lu_solve(lu, Cu, check_finite=False)
    H = np.zeros((2 * n, N))
    H[:n] = Ac[n : 2 * n]
    H[n:, :n] = np.eye(n)
    F = np.ascontiguousarray(scipy.linalg.expm(Ac * dt))
    # The input rows are autonomous (Ac is block upper triangular), so their exponential is
    # exactly [0, 0, I, dt I; 0, 0, 0, I]; write it so, removing Padé round-off from the zeros.
    F[2 * n :, :] = 0.0
    rows = np.arange(2 * n, N)
    F[rows, rows] = 1.0
    F[rows[:m], rows[m:]] = dt
    for a in (F, H, Ac):
        a.setflags(write=False)
    return ExtendedModel(F=F, H=H, Ac=Ac, dt=dt)


# --------------------------------------------------------------------------------------------
# Plain NumPy reference kernels
# --------------------------------------------------------------------------------------------

_LOG_2PI = math.log(2.0 * math.pi)


def _kf_numpy(F, H, Q, R, s, x0, P0, alpha_q, alpha_r, adaptive):
    n_steps, m = s.shape
    n = F.shape[0]
    Q = Q.copy()
    R = R.copy()
    I = np.eye(n)
    x_filt = np.empty((n_steps, n))
    P_filt = np.empty((n_steps, n, n))
    x_pred = np.empty((n_steps, n))
    P_pred = np.empty((n_steps, n, n))
    innov = np.empty((n_steps, m))
    S_all = np.empty((n_steps, m, m))
    loglik = 0.0
    x, P = x0.copy(), P0.copy()
    for k in range(n_steps):
        if k > 0:  # predict (Eqs. 37-38)
            x = F @ x_filt[k - 1]
            P = F @ P_filt[k - 1] @ F.T + Q
            P = 0.5 * (P + P.T)
        x_pred[k], P_pred[k] = x, P
        PHt = P @ H.T
        S = H @ PHt + R
        S = 0.5 * (S + S.T)
        try:
            cS = scipy.linalg.cho_factor(S, lower=True, check_finite=False)
        except np.linalg.LinAlgError:
            return None, k
        d = s[k] - H @ x
        G = scipy.linalg.cho_solve(cS, PHt.T, check_finite=False).T  # gain (Eq. 42)
        xf = x + G @ d  # Eq. 41
        L = I - G @ H
        Pf = L @ P @ L.T + G @ R @ G.T  # Joseph form of Eq. 43
        Pf = 0.5 * (Pf + Pf.T)
        x_filt[k], P_filt[k], innov[k], S_all[k] = xf, Pf, d, S
        w = scipy.linalg.cho_solve(cS, d, check_finite=False)
        logdet = 2.0 * np.sum(np.log(np.diag(cS[0])))
        loglik -= 0.5 * (m * _LOG_2PI + logdet + d @ w)
        if adaptive:  # Robbins-Monro, Eqs. 44-45 (see kalman_filter Notes)
            Gd = G @ d
            Q = (1.0 - alpha_q[k]) * Q + alpha_q[k] * np.outer(Gd, Gd)
            e = s[k] - H @ xf
            HPH = H @ Pf @ H.T
            R = (1.0 - alpha_r[k]) * R + alpha_r[k] * (np.outer(e, e) + 0.5 * (HPH + HPH.T))
            # symmetric by construction, not by the rounding of one machine's arithmetic
            Q = 0.5 * (Q + Q.T)
            R = 0.5 * (R + R.T)
    return (x_filt, P_filt, x_pred, P_pred, innov, S_all, Q, R, loglik), -1


def _rts_numpy(F, x_filt, P_filt, x_pred, P_pred, want_cov):
    n_steps, n = x_filt.shape
    xs = np.empty_like(x_filt)
    Ps = np.empty((n_steps if want_cov else 0, n, n))
    xs[-1] = x_filt[-1]
    if want_cov:
        Ps[-1] = P_filt[-1]
    for k in range(n_steps - 2, -1, -1):
        A = F @ P_filt[k]  # = (P_filt F^T)^T
        try:
            cP = scipy.linalg.cho_factor(P_pred[k + 1], lower=True, check_finite=False)
        except np.linalg.LinAlgError:
            return None, k + 1
        J = scipy.linalg.cho_solve(cP, A, check_finite=False).T  # P_filt F^T P_pred^-1
        xs[k] = x_filt[k] + J @ (xs[k + 1] - x_pred[k + 1])
        if not want_cov:
            continue
        P = P_filt[k] + J @ (Ps[k + 1] - P_pred[k + 1]) @ J.T
        Ps[k] = 0.5 * (P + P.T)
    return (xs, Ps), -1


def _steady_numpy(F, H, G, J, s, x0, smooth):
    n_steps = s.shape[0]
    n = F.shape[0]
    x_filt = np.empty((n_steps, n))
    x_pred = np.empty((n_steps, n))
    innov = np.empty_like(s)
    x = x0.copy()
    for k in range(n_steps):
        if k > 0:
            x = F @ x_filt[k - 1]
        x_pred[k] = x
        innov[k] = s[k] - H @ x
        x_filt[k] = x + G @ innov[k]
    xs = np.empty_like(x_filt) if smooth else np.empty((0, n))
    if smooth:
        xs[-1] = x_filt[-1]
        for k in range(n_steps - 2, -1, -1):
            xs[k] = x_filt[k] + J @ (xs[k + 1] - x_pred[k + 1])
    return x_filt, x_pred, innov, xs


# --------------------------------------------------------------------------------------------
# Numba kernels: transcriptions of the NumPy reference with explicit loops
# --------------------------------------------------------------------------------------------


@numba.njit(cache=True)
def _chol(A, L):  # lower Cholesky factor of A into L; False if not positive definite
    n = A.shape[0]
    for j in range(n):
        acc = A[j, j]
        for p in range(j):
            acc -= L[j, p] * L[j, p]
        if not acc > 0.0:
            return False
        d = math.sqrt(acc)
        L[j, j] = d
        for i in range(j + 1, n):
            acc = A[i, j]
            for p in range(j):
                acc -= L[i, p] * L[j, p]
            L[i, j] = acc / d
        for i in range(j):
            L[i, j] = 0.0
    return True


@numba.njit(cache=True)
def _chol_solve_rows(L, B):  # B (r, n) <- B A^-1 with A = L L^T, i.e. solve A X^T = B^T
    n = L.shape[0]
    for r in range(B.shape[0]):
        for i in range(n):  # forward: L y = b
            acc = B[r, i]
            for p in range(i):
                acc -= L[i, p] * B[r, p]
            B[r, i] = acc / L[i, i]
        for i in range(n - 1, -1, -1):  # backward: L^T x = y
            acc = B[r, i]
            for p in range(i + 1, n):
                acc -= L[p, i] * B[r, p]
            B[r, i] = acc / L[i, i]


@numba.njit(cache=True)
def _matmul(A, B, out):  # out = A @ B, skipping the zeros of A (F and H are sparse)
    for i in range(A.shape[0]):
        for j in range(B.shape[1]):
            out[i, j] = 0.0
        for p in range(A.shape[1]):
            a = A[i, p]
            if a == 0.0:
                continue
            for j in range(B.shape[1]):
                out[i, j] += a * B[p, j]


@numba.njit(cache=True)
def _matmul_bt_sym(A, B, out):  # out = A @ B^T assumed symmetric: upper triangle, mirrored
    for i in range(A.shape[0]):
        for j in range(i, B.shape[0]):
            acc = 0.0
            for p in range(A.shape[1]):
                acc += A[i, p] * B[j, p]
            out[i, j] = acc
    for i in range(A.shape[0]):
        for j in range(i):
            out[i, j] = out[j, i]


@numba.njit(cache=True)
def _symmetrize(A):
    for i in range(A.shape[0]):
        for j in range(i):
            v = 0.5 * (A[i, j] + A[j, i])
            A[i, j] = v
            A[j, i] = v


@numba.njit(cache=True)
def _kf_numba(F, H, Q0, R0, s, x0, P0, alpha_q, alpha_r, adaptive):
    n_steps, m = s.shape
    n = F.shape[0]
    Q = Q0.copy()
    R = R0.copy()
    x_filt = np.empty((n_steps, n))
    P_filt = np.empty((n_steps, n, n))
    x_pred = np.empty((n_steps, n))
    P_pred = np.empty((n_steps, n, n))
    innov = np.empty((n_steps, m))
    S_all = np.empty((n_steps, m, m))
    FP = np.empty((n, n))
    P = np.empty((n, n))
    S = np.empty((m, m))
    LS = np.empty((m, m))
    G = np.empty((n, m))
    IGH = np.empty((n, n))
    T = np.empty((n, n))
    GR = np.empty((n, m))
    Pf = np.empty((n, n))
    HP = np.empty((m, n))
    x = np.empty(n)
    d = np.empty(m)
    w = np.empty((1, m))
    Gd = np.empty(n)
    e = np.empty(m)
    loglik = 0.0
    for k in range(n_steps):
        # predict (Eqs. 37-38)
        if k == 0:
            x[:] = x0
            P[:, :] = P0
        else:
            for i in range(n):
                acc = 0.0
                for j in range(n):
                    acc += F[i, j] * x_filt[k - 1, j]
                x[i] = acc
            _matmul(F, P_filt[k - 1], FP)
            _matmul_bt_sym(FP, F, P)
            for i in range(n):
                for j in range(n):
                    P[i, j] += 0.5 * (Q[i, j] + Q[j, i])
        x_pred[k] = x
        P_pred[k] = P
        # innovation and its covariance
        _matmul(H, P, HP)
        _matmul_bt_sym(HP, H, S)
        for i in range(m):
            for j in range(m):
                S[i, j] += R[i, j]
        _symmetrize(S)
        S_all[k] = S
        if not _chol(S, LS):
            return x_filt, P_filt, x_pred, P_pred, innov, S_all, Q, R, loglik, k
        for i in range(m):
            acc = s[k, i]
            for j in range(n):
                acc -= H[i, j] * x[j]
            d[i] = acc
        innov[k] = d
        # gain G = P H^T S^-1 (Eq. 42)
        for i in range(n):
            for j in range(m):
                G[i, j] = HP[j, i]
        _chol_solve_rows(LS, G)
        # update (Eq. 41)
        for i in range(n):
            acc = 0.0
            for j in range(m):
                acc += G[i, j] * d[j]
            Gd[i] = acc
            x_filt[k, i] = x[i] + acc
        # Joseph form of Eq. 43: (I - G H) P (I - G H)^T + G R G^T
        for i in range(n):
            for j in range(n):
                acc = 1.0 if i == j else 0.0
                for p in range(m):
                    acc -= G[i, p] * H[p, j]
                IGH[i, j] = acc
        _matmul(IGH, P, T)
        _matmul_bt_sym(T, IGH, Pf)
        for i in range(n):
            for j in range(m):
                acc = 0.0
                for p in range(m):
                    acc += G[i, p] * R[p, j]
                GR[i, j] = acc
        for i in range(n):
            for j in range(i, n):
                acc = 0.0
                for p in range(m):
                    acc += GR[i, p] * G[j, p]
                Pf[i, j] += acc
                if j > i:
                    Pf[j, i] = Pf[i, j]
        _symmetrize(Pf)
        P_filt[k] = Pf
        # log-likelihood
        for i in range(m):
            w[0, i] = d[i]
        _chol_solve_rows(LS, w)
        quad = 0.0
        logdet = 0.0
        for i in range(m):
            quad += d[i] * w[0, i]
            logdet += 2.0 * math.log(LS[i, i])
        loglik -= 0.5 * (m * math.log(2.0 * math.pi) + logdet + quad)
        if adaptive:  # Robbins-Monro, Eqs. 44-45
            aq = alpha_q[k]
            ar = alpha_r[k]
            for i in range(n):
                for j in range(n):
                    Q[i, j] = (1.0 - aq) * Q[i, j] + aq * Gd[i] * Gd[j]
            for i in range(m):
                acc = s[k, i]
                for j in range(n):
                    acc -= H[i, j] * x_filt[k, j]
                e[i] = acc
            _matmul(H, Pf, HP)
            for i in range(m):
                for j in range(m):
                    acc = 0.0
                    for p in range(n):
                        acc += HP[i, p] * H[j, p]
                    S[i, j] = acc
            for i in range(m):
                for j in range(m):
                    hph = 0.5 * (S[i, j] + S[j, i])
                    R[i, j] = (1.0 - ar) * R[i, j] + ar * (e[i] * e[j] + hph)
            # symmetric by construction (aq * Gd[i] * Gd[j] rounds differently from
            # aq * Gd[j] * Gd[i], and a compiler may contract either into an FMA)
            _symmetrize(Q)
            _symmetrize(R)
    return x_filt, P_filt, x_pred, P_pred, innov, S_all, Q, R, loglik, -1


@numba.njit(cache=True)
def _rts_numba(F, x_filt, P_filt, x_pred, P_pred, want_cov):
    n_steps, n = x_filt.shape
    xs = np.empty_like(x_filt)
    Ps = np.empty((n_steps if want_cov else 0, n, n))
    xs[n_steps - 1] = x_filt[n_steps - 1]
    if want_cov:
        Ps[n_steps - 1] = P_filt[n_steps - 1]
    Jt = np.empty((n, n))
    J = np.empty((n, n))
    LP = np.empty((n, n))
    D = np.empty((n, n))
    T = np.empty((n, n))
    P = np.empty((n, n))
    dx = np.empty(n)
    for k in range(n_steps - 2, -1, -1):
        if not _chol(P_pred[k + 1], LP):
            return xs, Ps, k + 1
        _matmul(F, P_filt[k], Jt)  # F P_filt, the transpose of P_filt F^T
        for i in range(n):
            for j in range(n):
                J[i, j] = Jt[j, i]
        _chol_solve_rows(LP, J)  # J = P_filt F^T P_pred^-1
        for i in range(n):
            dx[i] = xs[k + 1, i] - x_pred[k + 1, i]
        for i in range(n):
            acc = x_filt[k, i]
            for j in range(n):
                acc += J[i, j] * dx[j]
            xs[k, i] = acc
        if not want_cov:
            continue
        for i in range(n):
            for j in range(n):
                D[i, j] = Ps[k + 1, i, j] - P_pred[k + 1, i, j]
        _matmul(J, D, T)
        _matmul_bt_sym(T, J, P)
        for i in range(n):
            for j in range(n):
                P[i, j] += P_filt[k, i, j]
        _symmetrize(P)
        Ps[k] = P
    return xs, Ps, -1


@numba.njit(fastmath={"contract"}, inline="always")
def _affine_steps(At, b, y, prev, cur, reverse, n):  # pragma: no cover - compiled
    """The loop of :func:`_affine_recursion` on caller-provided work vectors (``prev = y0``);
    ``n``, the state size, a compile-time constant where the caller has one."""
    n_steps = b.shape[0]
    for t in range(n_steps):
        k = n_steps - 1 - t if reverse else t
        for i in range(n):
            cur[i] = b[k, i]
        for j in range(n):
            pj = prev[j]
            for i in range(n):
                cur[i] += At[j, i] * pj
        for i in range(n):
            prev[i] = cur[i]
            y[k, i] = cur[i]


@numba.njit(cache=True, fastmath={"contract"})
def _affine_recursion(At, b, y0, reverse, width):  # pragma: no cover - compiled
    """``y_k = A y_(k-1) + b_k`` from ``y_(-1) = y0`` (``reverse``: from the last row back).

    ``At`` is ``A`` transposed, so the inner loop is a contiguous axpy. ``width`` is a tuple of
    length n: the state size as a compile-time constant, so that the work vectors live on the
    stack (:func:`_affine_recursion_any` takes any n).
    """
    y = np.empty(b.shape)
    prev = stack_empty(len(width), np.float64)
    cur = stack_empty(len(width), np.float64)
    for i in range(len(width)):
        prev[i] = y0[i]
    _affine_steps(At, b, y, prev, cur, reverse, len(width))
    return y


@numba.njit(cache=True, fastmath={"contract"})
def _affine_recursion_any(At, b, y0, reverse):  # pragma: no cover - compiled
    """:func:`_affine_recursion` for a state size not known at compile time."""
    y = np.empty(b.shape)
    _affine_steps(At, b, y, y0.copy(), np.empty(b.shape[1]), reverse, b.shape[1])
    return y


_WIDTHS = {n: (0,) * n for n in (4, 6, 12)}
"""Extended-state sizes ``2 n_dof + 2 n_input`` compiled with stack work vectors: sprung mass
(4), quarter car (6), half car (12)."""


def _recursion(At: np.ndarray, b: np.ndarray, y0: np.ndarray, reverse: bool) -> np.ndarray:
    width = _WIDTHS.get(b.shape[1])
    if width is None:
        return _affine_recursion_any(At, b, y0, reverse)
    return _affine_recursion(At, b, y0, reverse, width)


def _steady_closed_loop(F, H, G, J, s, x0, smooth, innovations=True):
    """:func:`_steady_numpy` in closed-loop form: two compiled recursions and BLAS products.

    ``x_filt[k] = (I - G H) F x_filt[k-1] + G s_k`` needs one n x n product per step instead
    of the three of predict / innovation / update, and the smoother
    ``xs[k] = J xs[k+1] + (I - J F) x_filt[k]`` one instead of two; ``G s_k``, ``x_pred``, the
    innovations and ``(I - J F) x_filt`` are whole-record matrix products. The same values to
    rounding (tests/test_kalman.py holds it to the plain loop). ``innovations=False`` returns
    empty ``x_pred`` and ``innov``.
    """
    n = F.shape[0]
    eye = np.eye(n)
    L = eye - G @ H
    ct = np.ascontiguousarray
    b = s @ G.T
    b[0] += L @ x0  # x_filt[0] = x0 + G (s_0 - H x0)
    x_filt = _recursion(ct((L @ F).T), b, np.zeros(n), False)
    if innovations:
        x_pred = np.empty_like(x_filt)
        x_pred[0] = x0
        x_pred[1:] = x_filt[:-1] @ F.T
        innov = s - x_pred @ H.T
    else:  # not wanted (the objective's hot path): skip two whole-record products
        x_pred = innov = np.empty((0, n))
    if not smooth:
        return x_filt, x_pred, innov, np.empty((0, n))
    c = x_filt @ (eye - J @ F).T
    c[-1] = x_filt[-1]
    xs = _recursion(ct(J.T), c, np.zeros(n), True)
    return x_filt, x_pred, innov, xs


@numba.njit(cache=True)
def _dare_doubling(F, H, Q, R, maxiter, tol):
    # Structure-preserving doubling (Chu, Fan & Lin 2005) for the filter Riccati equation
    # P = F P F^T - F P H^T (H P H^T + R)^-1 H P F^T + Q, i.e. the control DARE with
    # A = F^T, B = H^T. Converges quadratically when a stabilising solution exists.
    n = F.shape[0]
    A = np.ascontiguousarray(F.T)
    G = H.T @ np.linalg.solve(R, H)
    G = 0.5 * (G + G.T)
    X = Q.copy()
    I = np.eye(n)
    for it in range(maxiter):
        W = I + G @ X
        WA = np.linalg.solve(W, A)
        WG = np.linalg.solve(W, G)
        Xn = X + A.T @ X @ WA
        Xn = 0.5 * (Xn + Xn.T)
        G = G + A @ WG @ A.T
        G = 0.5 * (G + G.T)
        A = A @ WA
        change = np.max(np.abs(Xn - X))
        scale = np.max(np.abs(Xn))
        X = Xn
        if not np.isfinite(scale):
            return X, -1
        if change <= tol * scale:
            return X, it + 1
    return X, -1


@numba.njit(cache=True)
def _dare_residual(F, H, Q, R, P):  # pragma: no cover - compiled
    """Relative residual of the filter Riccati equation at ``P`` (max-norm)."""
    PHt = P @ np.ascontiguousarray(H.T)
    FPHt = F @ PHt
    gain_term = FPHt @ np.linalg.solve(H @ PHt + R, np.ascontiguousarray(FPHt.T))
    res = F @ P @ np.ascontiguousarray(F.T) - gain_term + Q - P
    return np.max(np.abs(res)) / max(np.max(np.abs(P)), np.finfo(np.float64).tiny)


# --------------------------------------------------------------------------------------------
# Public API
# --------------------------------------------------------------------------------------------


def kalman_filter(
    F: np.ndarray,
    H: np.ndarray,
    Q: np.ndarray,
    R: np.ndarray,
    s: np.ndarray,
    x0: np.ndarray,
    P0: np.ndarray,
    *,
    adaptive: bool = False,
    alpha_q: StepSize = None,
    alpha_r: StepSize = None,
    backend: Backend = "numba",
) -> KalmanResult:
    """Linear Kalman filter in covariance form with Joseph update and optional adaptation.

    Model ``x_{k+1} = F x_k + w_k``, ``s_k = H x_k + e_k``, ``w ~ N(0, Q)``, ``e ~ N(0, R)``.

    Parameters
    ----------
    F : ndarray, shape (n, n)
        Transition from step ``k`` to ``k + 1``.
    H : ndarray, shape (m, n)
        Observation matrix.
    Q : ndarray, shape (n, n)
        Process-noise covariance (initial value when ``adaptive``), symmetric PSD, in the
        squared units of the state.
    R : ndarray, shape (m, m)
        Measurement-noise covariance (initial value when ``adaptive``), symmetric PSD, in the
        squared units of the observations.
    s : ndarray, shape (n_steps, m)
        Observations, time on axis 0.
    x0 : ndarray, shape (n,)
        Prior mean of the state at step 0 (before ``s[0]``).
    P0 : ndarray, shape (n, n)
        Prior covariance of the state at step 0, symmetric PSD.
    adaptive : bool, optional
        Adapt ``Q`` and ``R`` with Robbins–Monro updates (paper Eqs. 44–45) after each step.
    alpha_q, alpha_r : float, callable or None, optional
        Robbins–Monro step sizes for ``Q`` and ``R`` (see :func:`robbins_monro_steps`); default
        ``1 / (k + RM_K0)``. ``0.0`` keeps that covariance fixed. Ignored unless ``adaptive``.
    backend : {"numba", "numpy"}, optional
        Compiled kernel (default) or the plain NumPy reference.

    Returns
    -------
    KalmanResult
        Filtered and predicted means and covariances, innovations, their covariances, final
        ``Q`` and ``R``, and the innovation log-likelihood.

    Raises
    ------
    InputError
        On wrong shapes, non-finite values or non-symmetric covariances.
    ConvergenceError
        If an innovation covariance is not numerically positive definite.

    Notes
    -----
    Prediction, gain and update are paper Eqs. 37–43 (Eq. 41's information-form fusion is
    evaluated as the equivalent gain form). The covariance update uses the Joseph form
    ``P = (I - G H) P⁻ (I - G H)^T + G R G^T``, which stays symmetric PSD under round-off.

    The Robbins–Monro step (Eqs. 44–45) after step ``k`` with innovation
    ``d_k = s_k - H x⁻_k`` and post-fit residual ``ε_k = s_k - H x_k`` is ::

        Q_k = (1 - α_Q,k) Q_{k-1} + α_Q,k (G_k d_k)(G_k d_k)^T
        R_k = (1 - α_R,k) R_{k-1} + α_R,k (ε_k ε_k^T + H P_k H^T)

    The paper writes both with ``s_k - H Ẑ_k`` and leaves open which estimate ``Ẑ_k`` is.
    We read Eq. 44 with the prior (``G d`` is the state correction, as in Akhlaghi et al. 2017)
    and add to Eq. 45 the term ``H P_k H^T``, without which the update converges to
    ``R - H P H^T`` instead of ``R`` (with it the true ``R`` is a fixed point in expectation).
    Both updates are convex combinations of PSD matrices, so ``Q`` and ``R`` stay symmetric
    PSD. The ``Q`` update estimates ``P⁻_k - P_k``, which equals ``Q`` only approximately; use
    ``alpha_q=0.0`` to adapt ``R`` alone. The updated ``Q_k``, ``R_k`` are used from step
    ``k + 1`` on.
    """
    _check_backend(backend)
    F = _as_matrix(F, "F", (None, None))
    n = F.shape[0]
    if F.shape != (n, n):
        raise InputError(f"expected a square matrix, got {F.shape}", field="F")
    H = _as_matrix(H, "H", (None, n))
    m = H.shape[0]
    Q = _check_symmetric(_as_matrix(Q, "Q", (n, n)), "Q")
    R = _check_symmetric(_as_matrix(R, "R", (m, m)), "R")
    s = _as_matrix(s, "s", (None, m))
    if s.shape[0] == 0:
        raise InputError("needs at least one time step", field="s")
    x0 = _as_matrix(x0, "x0", (n,))
    P0 = _check_symmetric(_as_matrix(P0, "P0", (n, n)), "P0")
    n_steps = s.shape[0]
    if adaptive:
        aq = robbins_monro_steps(alpha_q, n_steps, name="alpha_q")
        ar = robbins_monro_steps(alpha_r, n_steps, name="alpha_r")
    else:
        aq = ar = np.zeros(n_steps)
    if backend == "numba":
        *out, fail = _kf_numba(F, H, Q, R, s, x0, P0, aq, ar, bool(adaptive))
    else:
        res, fail = _kf_numpy(F, H, Q, R, s, x0, P0, aq, ar, bool(adaptive))
        out = res
    if fail >= 0:
        raise ConvergenceError(
            f"innovation covariance S is not positive definite at step {fail}; "
            "check that R (or H P H^T) is positive definite"
        )
    x_filt, P_filt, x_pred, P_pred, innov, S_all, Q_end, R_end, loglik = out
    return KalmanResult(
        x_filt=x_filt,
        P_filt=P_filt,
        x_pred=x_pred,
        P_pred=P_pred,
        innovations=innov,
        S=S_all,
        Q=Q_end,
        R=R_end,
        loglik=float(loglik),
    )


def rts_smoother(
    F: np.ndarray,
    x_filt: np.ndarray,
    P_filt: np.ndarray,
    x_pred: np.ndarray | None = None,
    P_pred: np.ndarray | None = None,
    Q: np.ndarray | None = None,
    *,
    backend: Backend = "numba",
) -> tuple[np.ndarray, np.ndarray]:
    """Rauch–Tung–Striebel fixed-interval smoother.

    Parameters
    ----------
    F : ndarray, shape (n, n)
        Transition from step ``k`` to ``k + 1``.
    x_filt : ndarray, shape (n_steps, n)
        Filtered means (``KalmanResult.x_filt``).
    P_filt : ndarray, shape (n_steps, n, n)
        Filtered covariances.
    x_pred : ndarray, shape (n_steps, n), optional
        Predicted means (``KalmanResult.x_pred``); ``x_pred[k + 1]`` must equal
        ``F x_filt[k]``. Recomputed from ``F`` when omitted.
    P_pred : ndarray, shape (n_steps, n, n), optional
        Predicted covariances; recomputed as ``F P_filt[k] F^T + Q`` when omitted (then ``Q``
        is required). Pass the filter's own ``P_pred`` after adaptive filtering, where ``Q``
        changed from step to step.
    Q : ndarray, shape (n, n), optional
        Process-noise covariance, used only when ``P_pred`` is omitted.
    backend : {"numba", "numpy"}, optional
        Compiled kernel (default) or the plain NumPy reference.

    Returns
    -------
    x_smooth : ndarray, shape (n_steps, n)
        Smoothed means ``E[x_k | s_0..s_{N-1}]``.
    P_smooth : ndarray, shape (n_steps, n, n)
        Smoothed covariances.

    Raises
    ------
    InputError
        On inconsistent shapes, or when ``P_pred`` and ``Q`` are both missing.
    ConvergenceError
        If a predicted covariance is not numerically positive definite.

    Notes
    -----
    With ``J_k = P_k F^T (P⁻_{k+1})⁻¹`` (Rauch, Tung & Striebel 1965; paper Sec. 4.5.1 after
    Xue et al.): ``x^s_k = x_k + J_k (x^s_{k+1} - x⁻_{k+1})``,
    ``P^s_k = P_k + J_k (P^s_{k+1} - P⁻_{k+1}) J_k^T``. ``P⁻`` is factorised by Cholesky,
    so ``Q`` (or the filter's ``P_pred``) must be positive definite.
    """
    _check_backend(backend)
    F = _as_matrix(F, "F", (None, None))
    n = F.shape[0]
    if F.shape != (n, n):
        raise InputError(f"expected a square matrix, got {F.shape}", field="F")
    x_filt = _as_matrix(x_filt, "x_filt", (None, n))
    n_steps = x_filt.shape[0]
    if n_steps == 0:
        raise InputError("needs at least one time step", field="x_filt")
    P_filt = _as_matrix(P_filt, "P_filt", (n_steps, n, n))
    if x_pred is None:
        x_pred = np.empty_like(x_filt)
        x_pred[0] = x_filt[0]
        x_pred[1:] = x_filt[:-1] @ F.T
    else:
        x_pred = _as_matrix(x_pred, "x_pred", (n_steps, n))
    if P_pred is None:
        if Q is None:
            raise InputError("give P_pred, or Q to recompute it", field="Q")
        Q = _check_symmetric(_as_matrix(Q, "Q", (n, n)), "Q")
        P_pred = np.empty_like(P_filt)
        P_pred[0] = P_filt[0]
        P_pred[1:] = F @ P_filt[:-1] @ F.T + Q
        P_pred = np.ascontiguousarray(0.5 * (P_pred + np.swapaxes(P_pred, 1, 2)))
    else:
        P_pred = _as_matrix(P_pred, "P_pred", (n_steps, n, n))
    return _rts(F, x_filt, P_filt, x_pred, P_pred, True, backend)


def _rts(F, x_filt, P_filt, x_pred, P_pred, want_cov, backend):
    if backend == "numba":
        xs, Ps, fail = _rts_numba(F, x_filt, P_filt, x_pred, P_pred, want_cov)
    else:
        res, fail = _rts_numpy(F, x_filt, P_filt, x_pred, P_pred, want_cov)
        if res is not None:
            xs, Ps = res
    if fail >= 0:
        raise ConvergenceError(f"predicted covariance P_pred is not positive definite at step {fail}")
    return xs, Ps


def steady_state_gain(
    F: np.ndarray,
    H: np.ndarray,
    Q: np.ndarray,
    R: np.ndarray,
    *,
    method: Literal["scipy", "doubling"] = "scipy",
) -> tuple[np.ndarray, np.ndarray]:
    """Steady-state Kalman gain and predicted covariance.

    Parameters
    ----------
    F : ndarray, shape (n, n)
        Transition from step ``k`` to ``k + 1``.
    H : ndarray, shape (m, n)
        Observation matrix.
    Q : ndarray, shape (n, n)
        Process-noise covariance, symmetric PSD.
    R : ndarray, shape (m, m)
        Measurement-noise covariance, symmetric positive definite.
    method : {"scipy", "doubling"}, optional
        ``"scipy"`` (default): :func:`scipy.linalg.solve_discrete_are` on the dual problem.
        ``"doubling"``: compiled structure-preserving doubling, about 5× faster for ``n = 12``;
        its result is accepted when the relative Riccati residual is below ``1e-10``, otherwise
        the SciPy solver is used.

    Returns
    -------
    K_gain : ndarray, shape (n, m)
        ``P H^T (H P H^T + R)⁻¹``, the limit of the filter's gain.
    P_pred_ss : ndarray, shape (n, n)
        ``P``, the stabilising solution of the discrete algebraic Riccati equation
        ``P = F P F^T - F P H^T (H P H^T + R)⁻¹ H P F^T + Q``, the limit of ``P_pred``.

    Raises
    ------
    InputError
        On wrong shapes or an unknown method.
    ConvergenceError
        If the Riccati equation has no stabilising solution (``(F, H)`` not detectable or
        ``(F, Q^½)`` not stabilisable on the unit circle).

    Notes
    -----
    The filter Riccati equation is the dual of the control one: ``(F^T, H^T, Q, R)``. The
    doubling iteration is that of Chu, Fan & Lin (2005, SDA-1) with ``A_0 = F^T``,
    ``G_0 = H^T R⁻¹ H``, ``H_0 = Q``.
    """
    if method not in ("scipy", "doubling"):
        raise InputError(f"unknown method {method!r}; use 'scipy' or 'doubling'", field="method")
    F = _as_matrix(F, "F", (None, None))
    n = F.shape[0]
    H = _as_matrix(H, "H", (None, n))
    m = H.shape[0]
    Q = _check_symmetric(_as_matrix(Q, "Q", (n, n)), "Q")
    R = _check_symmetric(_as_matrix(R, "R", (m, m)), "R")
    return _steady_state_gain(F, H, Q, R, method)


def _steady_state_gain(F, H, Q, R, method):
    """:func:`steady_state_gain` on checked float arrays."""
    P = None
    if method == "doubling":
        try:
            P_try, nit = _dare_doubling(F, H, Q, R, 64, 1e-15)
        except np.linalg.LinAlgError:  # singular R or W: fall back
            nit = -1
        if nit > 0 and _dare_residual(F, H, Q, R, P_try) <= 1e-10:
            P = P_try
    if P is None:
        try:
            P = scipy.linalg.solve_discrete_are(F.T, H.T, Q, R)
        except (np.linalg.LinAlgError, ValueError) as exc:
            raise ConvergenceError(f"discrete Riccati equation not solvable: {exc}") from exc
    P = 0.5 * (P + P.T)
    PHt = P @ H.T
    S = H @ PHt + R
    G = np.linalg.solve(S, PHt.T).T  # S is SPD and small: LU costs less call overhead here
    return G, P


def _steady_gains(F, H, Q, R):
    """Steady filter gain ``G``, predicted covariance ``P`` and RTS smoother gain ``J``."""
    G, P = _steady_state_gain(F, H, Q, R, "doubling")
    L = np.eye(F.shape[0]) - G @ H
    Pf = L @ P @ L.T + G @ R @ G.T  # steady filtered covariance (Joseph form)
    J = np.linalg.solve(P, F @ Pf).T  # steady smoother gain
    return G, P, J


def _steady_filter_smoother(F, H, Q, R, s, x0, smooth, backend):
    """Constant-gain filter (+ smoother); returns x_filt, x_pred, innov, x_smooth, loglik."""
    G, P, J = _steady_gains(F, H, Q, R)
    n_steps, m = s.shape
    if backend == "numba":
        x_filt, x_pred, innov, xs = _steady_closed_loop(F, H, G, J, s, x0, smooth)
    else:
        x_filt, x_pred, innov, xs = _steady_numpy(F, H, G, J, s, x0, smooth)
    # sum_k d_k^T S^-1 d_k = <S^-1, sum_k d_k d_k^T>
    S = H @ P @ H.T + R
    cS = scipy.linalg.cho_factor(0.5 * (S + S.T), lower=True)
    quad = float(np.sum(scipy.linalg.cho_solve(cS, np.eye(m)) * (innov.T @ innov)))
    logdet = 2.0 * np.sum(np.log(np.diag(cS[0])))
    loglik = -0.5 * (n_steps * (m * _LOG_2PI + logdet) + quad)
    return x_filt, x_pred, innov, xs, float(loglik)


def _initial_state(disp: np.ndarray, tyre_rows: np.ndarray) -> np.ndarray:
    """Prior mean of the extended state at step 0 (:func:`estimate_input`'s Notes):
    ``z_0 = disp[0]``, ``ż_0 = 0``, ``u_0`` the displacement of each input's DOF, ``u̇_0 = 0``."""
    n, m = disp.shape[1], len(tyre_rows)
    x0 = np.zeros(2 * n + 2 * m)
    x0[:n] = disp[0]
    x0[2 * n : 2 * n + m] = disp[0, tyre_rows]
    return x0


class SteadyInput:
    """The steady-gain smoothed input of :func:`estimate_input` for many vehicles, one record.

    ``estimate_input(M, C, K, Fu, acc, disp, dt, q, r, adaptive=False, gain="steady").u`` with
    the record-dependent work (observation vector, initial state, ``Q``, ``R``, checks) done once
    at construction, for an objective that calls it with thousands of parameter sets. The same
    values to rounding (tests/test_kalman.py).

    Parameters
    ----------
    acc, disp : ndarray, shape (n_steps, n)
        Measured accelerations (m/s²) and integrated displacements (m), as for
        :func:`estimate_input`.
    dt : float
        Time step (s).
    q, r : ndarray
        Diagonals of ``Q`` (2n + 2m,) and ``R`` (2n,); fixed (no adaptation).
    tyre_rows : sequence of int
        Per input, the DOF it acts on (its initial value is that DOF's displacement).
    smoother : bool
        Apply the steady RTS smoother (default, as :func:`estimate_input`).
    """

    def __init__(self, acc, disp, dt, q, r, tyre_rows, smoother=True):
        acc = _as_matrix(acc, "acc", (None, None))
        n = acc.shape[1]
        disp = _as_matrix(disp, "disp", acc.shape)
        tyre_rows = np.asarray(tyre_rows, dtype=int)
        m = tyre_rows.size
        q = _as_matrix(q, "q", (2 * n + 2 * m,))
        r = _as_matrix(r, "r", (2 * n,))
        if np.any(q < 0) or np.any(r < 0):
            raise InputError("variances must be >= 0", field="q" if np.any(q < 0) else "r")
        self.n, self.m, self.dt, self.smoother = n, m, float(dt), bool(smoother)
        self.Q, self.R = np.diag(q), np.diag(r)
        self.s = np.ascontiguousarray(np.hstack([acc, disp]))
        self.x0 = _initial_state(disp, tyre_rows)

    def __call__(self, M, C, K, Fu, Cu=None) -> np.ndarray:
        """Input profile ``u`` (n_steps, m), m, for the vehicle matrices ``M, C, K, Fu`` (and
        the input-rate matrix ``Cu`` of damped tyres)."""
        model = _extended_model(M, C, K, Fu, self.dt, Cu)
        F = model.F.copy()
        G, _, J = _steady_gains(F, model.H, self.Q, self.R)
        x_filt, _, _, xs = _steady_closed_loop(F, model.H, G, J, self.s, self.x0, self.smoother, False)
        x = xs if self.smoother else x_filt
        return x[:, 2 * self.n : 2 * self.n + self.m]


def estimate_input(
    M: np.ndarray,
    C: np.ndarray,
    K: np.ndarray,
    Fu: np.ndarray,
    acc: np.ndarray,
    disp: np.ndarray,
    dt: float,
    q: np.ndarray | None = None,
    r: np.ndarray | None = None,
    *,
    adaptive: bool = True,
    smoother: bool = True,
    gain: Literal["exact", "steady"] = "exact",
    P0: np.ndarray | None = None,
    alpha_q: StepSize = None,
    alpha_r: StepSize = None,
    backend: Backend = "numba",
    Cu: np.ndarray | None = None,
) -> InputEstimate:
    """Estimate the input profile ``u(t)`` under the axles from measured vehicle responses.

    Parameters
    ----------
    M, C, K : ndarray, shape (n, n)
        Vehicle mass, damping and stiffness matrices (SI), e.g. the half car's.
    Fu : ndarray, shape (n, m)
        Input matrix (N/m), e.g. ``k_u1``, ``k_u2`` on the unsprung rows.
    acc : ndarray, shape (n_steps, n)
        Measured accelerations ``z̈`` (m/s²), DOF order ``[z_s1, z_s2, z_u1, z_u2]`` for the
        half car.
    disp : ndarray, shape (n_steps, n)
        Displacements ``z`` (m) integrated from ``acc`` (Newmark and high-pass, Sec. 5.1).
    dt : float
        Time step (s).
    q : ndarray, shape (2n + 2m,), optional
        Diagonal of ``Q`` (squared state units). Default: paper Table 3 (half car only).
    r : ndarray, shape (2n,), optional
        Diagonal of ``R`` (squared observation units). Default: paper Table 3 (half car only).
    adaptive : bool, optional
        Robbins–Monro adaptation of ``Q`` and ``R`` (default, as in the paper).
    smoother : bool, optional
        Apply the RTS smoother (default, as in the paper); otherwise return filtered states.
    gain : {"exact", "steady"}, optional
        ``"exact"`` (default): the time-varying filter. ``"steady"``: the constant steady-state
        gain from :func:`steady_state_gain` at every step, i.e. the exact filter started from
        ``P0 = P_pred_ss``; about 25x faster, needs ``adaptive=False`` and no ``P0``.
    P0 : ndarray, shape (2n + 2m, 2n + 2m), optional
        Prior covariance of the initial state; default below.
    alpha_q, alpha_r : float, callable or None, optional
        Robbins–Monro step sizes (see :func:`robbins_monro_steps`).
    backend : {"numba", "numpy"}, optional
        Compiled kernels (default) or the plain NumPy reference.
    Cu : ndarray, shape (n, m), optional
        Input-rate matrix (N s/m) of damped tyres (:func:`extended_model`); default none.

    Returns
    -------
    InputEstimate
        ``u`` (m), ``u_dot`` (m/s), full state, final ``Q`` and ``R``, log-likelihood.

    Raises
    ------
    InputError
        On wrong shapes or values, missing ``q``/``r`` for a vehicle other than the half car,
        or ``gain="steady"`` with ``adaptive=True``.
    ConvergenceError
        If a covariance loses positive definiteness or the Riccati equation is not solvable.

    Notes
    -----
    The observations are ``s_k = [z̈_k, z_k]`` (Eq. 28) and the model is
    :func:`extended_model` (Eqs. 27–34, with the correction of Eq. 32 (docs/method.md)); filter,
    Robbins–Monro and smoother as in :func:`kalman_filter` and :func:`rts_smoother`
    (Eqs. 37–45). ``Q = diag(q)``, ``R = diag(r)`` (off-diagonals zero, Sec. 5).

    Initial state (prior at step 0): ``z_0 = disp[0]``, ``ż_0 = 0``, ``u_0`` = the
    displacement of the DOF each input acts on (the row of largest ``|Fu[:, j]|``, the
    unsprung mass for the half car: zero tyre deflection), ``u̇_0 = 0``. Default ``P0`` is
    diagonal with ``r[n:]`` (the displacement noise) for ``z``, ``P0_VELOCITY_VAR`` for ``ż``,
    ``P0_INPUT_VAR`` for ``u`` and ``P0_INPUT_RATE_VAR`` for ``u̇``.
    """
    model = extended_model(M, C, K, Fu, dt, Cu)
    n, m, N = model.n_dof, model.n_input, model.n_state
    acc = _as_matrix(acc, "acc", (None, n))
    disp = _as_matrix(disp, "disp", (acc.shape[0], n))
    if q is None or r is None:
        if (n, m) != (4, 2):
            raise InputError("default Q/R (paper Table 3) exist only for the half car; give q, r")
    q = TABLE3_Q.copy() if q is None else _as_matrix(q, "q", (N,))
    r = TABLE3_R.copy() if r is None else _as_matrix(r, "r", (2 * n,))
    if np.any(q < 0):
        raise InputError("variances must be >= 0", field="q")
    if np.any(r < 0):
        raise InputError("variances must be >= 0", field="r")
    if gain not in ("exact", "steady"):
        raise InputError(f"unknown gain {gain!r}; use 'exact' or 'steady'", field="gain")
    if gain == "steady" and adaptive:
        raise InputError("a steady-state gain needs fixed Q, R: pass adaptive=False", field="gain")
    if gain == "steady" and P0 is not None:
        raise InputError("gain='steady' starts from P_pred_ss; P0 is not used", field="P0")
    Q = np.diag(q)
    R = np.diag(r)
    s = np.ascontiguousarray(np.hstack([acc, disp]))
    F = model.F.copy()  # writeable: the kernels are compiled for writeable arrays
    x0 = _initial_state(disp, np.argmax(np.abs(np.asarray(Fu, dtype=float)), axis=0))
    if gain == "steady":
        _check_backend(backend)
        x_filt, _, _, xs, loglik = _steady_filter_smoother(F, model.H, Q, R, s, x0, smoother, backend)
        x = xs if smoother else x_filt
        Q_end, R_end = Q, R
    else:
        if P0 is None:
            P0 = np.diag(
                np.concatenate(
                    [
                        r[n:],
                        np.full(n, P0_VELOCITY_VAR),
                        np.full(m, P0_INPUT_VAR),
                        np.full(m, P0_INPUT_RATE_VAR),
                    ]
                )
            )
        res = kalman_filter(
            F,
            model.H,
            Q,
            R,
            s,
            x0,
            P0,
            adaptive=adaptive,
            alpha_q=alpha_q,
            alpha_r=alpha_r,
            backend=backend,
        )
        if smoother:
            x, _ = _rts(F, res.x_filt, res.P_filt, res.x_pred, res.P_pred, False, backend)
        else:
            x = res.x_filt
        Q_end, R_end, loglik = res.Q, res.R, res.loglik
    return InputEstimate(
        u=x[:, 2 * n : 2 * n + m],
        u_dot=x[:, 2 * n + m :],
        x=x,
        Q=Q_end,
        R=R_end,
        loglik=loglik,
        smoothed=bool(smoother),
    )
