"""Signal processing for identification: integration, filters, resampling onto a path grid.

Everything here is linear in the signal, so it can be applied to basis signals once and
combined afterwards (which is how :mod:`vbisi.inverse.objective` gets its speed).
"""

from __future__ import annotations

import functools
from dataclasses import dataclass, field

import numpy as np
import scipy.linalg
import scipy.signal
import scipy.sparse

from vbisi.errors import InputError
from vbisi.model.integration import integrate_acceleration
from vbisi.model.steps import Crossing, deck_end_crossings, free_ends  # the simulator's too

__all__ = [
    "Crossing",
    "ResidualFilter",
    "ar_whiten",
    "deck_end_crossings",
    "detrend",
    "detrend_basis",
    "free_ends",
    "highpass",
    "integrate_acceleration",
    "integrate_across_jumps",
    "interpolation_matrix",
    "lag_basis",
    "project_lag_modes",
    "span_basis",
    "trend_basis",
    "uniform_grid",
]


def highpass(x: np.ndarray, cutoff: float, fs: float, order: int = 2, axis: int = 0) -> np.ndarray:
    """Zero-phase Butterworth high-pass (forward-backward, so the order doubles).

    Parameters
    ----------
    x : ndarray
        Signal, sampled along ``axis``.
    cutoff : float
        Cut-off in the units of ``fs`` (Hz for time signals, cycles/m on a path grid).
    fs : float
        Sampling rate.
    order : int
        Order of the one-way filter.
    """
    sos = scipy.signal.butter(order, cutoff, btype="highpass", fs=fs, output="sos")
    return scipy.signal.sosfiltfilt(sos, x, axis=axis)


def uniform_grid(start: float, stop: float, step: float) -> np.ndarray:
    """``start, start + step, ...`` up to ``stop`` (inclusive within 1e-9 step)."""
    n = int(np.floor((stop - start) / step + 1e-9)) + 1
    return start + step * np.arange(n)


def interpolation_matrix(
    xs: np.ndarray, grid: np.ndarray, points: int = 6, reach: float = 0.0
) -> scipy.sparse.csr_matrix:
    """Sparse Lagrange interpolation from samples at ``xs`` onto ``grid``.

    ``f(grid) ~= A @ f(xs)``, using the ``points`` samples around each grid point: exact for
    polynomials of degree ``points - 1``, and exact (a single weight 1) at a grid point that
    coincides with a sample. Six points (quintic) keep the interpolation error of a rough road
    sampled every ~8 mm far below what the identification resolves; four (cubic) do not.

    Parameters
    ----------
    xs : ndarray, shape (n,)
        Strictly increasing sample positions (n >= points).
    grid : ndarray, shape (m,)
        Target positions inside ``[xs[0], xs[-1]]``.
    points : int
        Even number of interpolation points (2: linear, 4: cubic, 6: quintic, ...).
    reach : float
        How far (in the units of ``xs``) a grid point may lie outside ``[xs[0], xs[-1]]``; it is
        extrapolated linearly from the two end samples (keep it within a sample step or two).

    Returns
    -------
    scipy.sparse.csr_matrix, shape (m, n)
    """
    xs = np.asarray(xs, dtype=float)
    grid = np.asarray(grid, dtype=float)
    if points < 2 or points % 2:
        raise ValueError("points must be even and >= 2")
    if xs.size < points:
        raise InputError(f"needs at least {points} samples to interpolate", field="x")
    if np.any(np.diff(xs) <= 0):
        raise InputError("axle positions must increase strictly (the vehicle must move forward)", field="x")
    tol = 1e-9 * max(1.0, abs(xs[-1])) + max(float(reach), 0.0)
    if grid.size and (grid[0] < xs[0] - tol or grid[-1] > xs[-1] + tol):
        raise InputError("grid outside the sampled range", field="x")
    half = points // 2
    j = np.clip(np.searchsorted(xs, grid, side="right") - 1, half - 1, xs.size - half - 1)
    idx = j[:, None] + np.arange(1 - half, half + 1)[None, :]  # (m, points)
    nodes = xs[idx]
    w = np.ones((grid.size, points))
    for a in range(points):
        for b in range(points):
            if a != b:
                w[:, a] *= (grid - nodes[:, b]) / (nodes[:, a] - nodes[:, b])
    for out, ends in ((grid < xs[0], (0, 1)), (grid > xs[-1], (xs.size - 2, xs.size - 1))):
        if out.any():  # (reach: beyond the samples, the line through the two end samples)
            a, b = ends
            t = (grid[out] - xs[a]) / (xs[b] - xs[a])
            idx[out], w[out] = a, 0.0  # (the row's other weights 0 on a valid index)
            idx[out, 1] = b
            w[out, 0], w[out, 1] = 1.0 - t, t
    rows = np.repeat(np.arange(grid.size), points)
    return scipy.sparse.csr_matrix((w.ravel(), (rows, idx.ravel())), shape=(grid.size, xs.size))


@dataclass(frozen=True)
class ResidualFilter:
    """The linear operator applied to ``R1 - R2`` on the path grid before it is squared.

    Removing a polynomial trend and (optionally) a zero-phase high-pass treat both axles'
    roads alike, so integration constants (unknown initial displacement and velocity of each
    channel) cancel exactly instead of biasing the minimum.

    An integration constant adds a polynomial in *time* to an axle's road: ``c0 + v0 t_i(x)``
    (and ``b t_i(x)^2 / 2`` for an acceleration bias), with ``t_i(x)`` the time at which axle
    ``i`` is at ``x``. At constant speed ``t_i`` is linear in ``x`` and polynomials in ``x``
    remove it; at variable speed they do not, so the objective passes ``trend``, the columns
    ``t_i(x)^k`` on the grid, and the trend removed is the projection on the span of the
    polynomials in ``x`` *and* those columns (:func:`trend_basis`). At constant speed the
    columns lie in the polynomial span and the basis is the polynomial one.

    Attributes
    ----------
    step : float
        Grid spacing, m.
    detrend_degree : int or None
        Degree of the least-squares polynomial removed (None: none).
    highpass_per_m : float or None
        High-pass cut-off, cycles/m (None: none).
    lowpass_per_m : float or None
        Low-pass cut-off, cycles/m (None: none), to band-limit the residual.
    trend : ndarray, shape (m, k), optional
        Further trend signals on the grid removed with the polynomials (only when
        ``detrend_degree`` is not None); the filter then applies to signals of length m only.
    lines : ndarray, shape (m, j), optional
        Signals on the grid (narrow lines: :attr:`vbisi.inverse.objective.Objective.lines_hz`)
        whose span, through the trend removal and the band-pass, is fitted out last
        (:attr:`line_basis`). Not before the band-pass: a sinusoid's least-squares fit to the
        unfiltered residual would take its amplitude from the drift below the high-pass.
    """

    step: float
    detrend_degree: int | None = 1
    highpass_per_m: float | None = None
    lowpass_per_m: float | None = None
    trend: np.ndarray | None = field(default=None, compare=False, repr=False)
    lines: np.ndarray | None = field(default=None, compare=False, repr=False)

    def __post_init__(self):
        # Designed once: the filter is applied at every objective evaluation.
        object.__setattr__(self, "_sos", self._design())
        basis = None
        if self.trend is not None and self.detrend_degree is not None:
            trend = np.asarray(self.trend, dtype=float)
            if trend.ndim != 2:
                raise ValueError("trend must have shape (m, k)")
            basis = trend_basis(trend.shape[0], self.detrend_degree, trend)
        object.__setattr__(self, "_basis", basis)
        q = None
        if self.lines is not None and np.asarray(self.lines).shape[1]:
            q = span_basis(self._band(np.asarray(self.lines, dtype=float)), LINE_RTOL)
            q.flags.writeable = False
        object.__setattr__(self, "_line_q", q if q is not None and q.shape[1] else None)

    def trend_basis(self, m: int) -> np.ndarray:
        """Orthonormal columns (m, k) of the trend removed from a signal of length m.

        Empty (m, 0) without trend removal (``detrend_degree`` None).
        """
        if self.detrend_degree is None:
            return np.zeros((m, 0))
        if self._basis is None:
            return detrend_basis(m, self.detrend_degree)
        if m != self._basis.shape[0]:
            raise ValueError(f"this filter's trend is defined on {self._basis.shape[0]} points, got {m}")
        return self._basis

    def _design(self) -> np.ndarray | None:
        fs = 1.0 / self.step
        hp, lp = self.highpass_per_m, self.lowpass_per_m
        if hp is not None and lp is not None:
            return scipy.signal.butter(2, [hp, lp], btype="bandpass", fs=fs, output="sos")
        if hp is not None:
            return scipy.signal.butter(2, hp, btype="highpass", fs=fs, output="sos")
        if lp is not None:
            return scipy.signal.butter(2, lp, btype="lowpass", fs=fs, output="sos")
        return None

    @property
    def sos(self) -> np.ndarray | None:
        """Second-order sections of the zero-phase filter (None: trend removal only)."""
        return self._sos

    @property
    def line_basis(self) -> np.ndarray | None:
        """Orthonormal columns (m, j) of the filtered ``lines``, fitted out last (None: none)."""
        return self._line_q

    def remove_lines(self, r: np.ndarray) -> np.ndarray:
        """``r`` (grid on its last axis) less its fit by :attr:`line_basis`."""
        q = self._line_q
        return r if q is None else r - (r @ q) @ q.T

    def _band(self, r: np.ndarray) -> np.ndarray:
        """The trend removal and the band-pass: the filter before its lines are fitted out."""
        out = np.asarray(r, dtype=float)
        if self.detrend_degree is not None:
            Q = self.trend_basis(out.shape[0])
            out = out - Q @ (Q.T @ out)
        if self._sos is not None:
            out = scipy.signal.sosfiltfilt(self._sos, out, axis=0)
        return out

    def __call__(self, r: np.ndarray) -> np.ndarray:
        """Apply to ``r`` of shape (m,) or (m, k) (grid on axis 0)."""
        out = self._band(r)
        if self._line_q is not None:
            out = self.remove_lines(out.T).T
        return out


def ar_whiten(x: np.ndarray, a: np.ndarray | None) -> np.ndarray:
    """The AR prewhitening ``y[t] = x[t] - sum_j a_j x[t - j]`` along the last axis.

    A linear FIR applied to the filtered residual (:class:`ResidualFilter`'s output) so that
    its noise part becomes (nearly) white and the sum of squares a generalised least squares
    (:func:`vbisi.inverse.noise.whitening_filter` fits ``a``). The first ``p = len(a)`` values, which
    lack a full past, are set to 0 (so every signal of one length keeps that length); a
    row (last axis) with a non-finite value is all inf (an infeasible theta stays infeasible).
    ``a`` None or empty: ``x`` itself.

    Parameters
    ----------
    x : ndarray, shape (..., m)
    a : ndarray, shape (p,), or None

    Returns
    -------
    ndarray, shape (..., m)
    """
    x = np.asarray(x, dtype=float)
    if a is None or len(a) == 0:
        return x
    a = np.asarray(a, dtype=float)
    bad = ~np.all(np.isfinite(x), axis=-1)
    y = scipy.signal.lfilter(np.concatenate([[1.0], -a]), [1.0], np.where(np.isfinite(x), x, 0.0), axis=-1)
    y[..., : a.size] = 0.0
    if np.any(bad):
        y[bad] = np.inf
    return y


@functools.lru_cache(maxsize=32)
def detrend_basis(m: int, degree: int) -> np.ndarray:
    """Orthonormal basis (m, degree + 1) of polynomials up to ``degree`` on ``m`` uniform points."""
    s = np.linspace(-1.0, 1.0, m)
    Q, _ = np.linalg.qr(np.polynomial.legendre.legvander(s, degree))
    Q.flags.writeable = False
    return Q


def detrend(r: np.ndarray, degree: int) -> np.ndarray:
    """``r`` (uniformly sampled along axis 0) less its least-squares polynomial of ``degree``."""
    Q = detrend_basis(r.shape[0], degree)
    return r - Q @ (Q.T @ r)


def trend_basis(m: int, degree: int, extra: np.ndarray | None = None, rtol: float = 1e-8) -> np.ndarray:
    """Orthonormal basis of the polynomials up to ``degree`` on m uniform points and ``extra``.

    The polynomial columns are those of :func:`detrend_basis` (the same array when ``extra``
    adds nothing); each column of ``extra`` is scaled to unit norm, its projection on them
    removed (twice, for orthogonality to rounding), and the directions of what is left whose
    singular value exceeds ``rtol`` appended. Columns inside the polynomial span (a time that
    is linear in position, at constant speed) add nothing.

    Parameters
    ----------
    m : int
        Number of points.
    degree : int
        Polynomial degree (>= 0).
    extra : ndarray, shape (m, k), optional
        Further signals to include in the span.
    rtol : float
        Relative size below which a direction of ``extra`` counts as inside the span.

    Returns
    -------
    ndarray, shape (m, degree + 1 + j)
        Orthonormal columns, j <= k.
    """
    Q = detrend_basis(m, degree)
    if extra is None or extra.shape[1] == 0:
        return Q
    E = np.asarray(extra, dtype=float)
    if E.shape[0] != m:
        raise ValueError(f"extra must have {m} rows, got {E.shape[0]}")
    norms = np.linalg.norm(E, axis=0)
    E = E[:, norms > 0] / norms[norms > 0]
    for _ in range(2):
        E = E - Q @ (Q.T @ E)
    if E.shape[1] == 0:
        return Q
    U, sv, _ = np.linalg.svd(E, full_matrices=False)
    keep = sv > rtol
    if not keep.any():
        return Q
    U = U[:, keep]
    U = U - Q @ (Q.T @ U)
    U, _ = np.linalg.qr(U)
    out = np.column_stack([Q, U])
    out.flags.writeable = False
    return out


LINE_RTOL = 1e-8
"""A line column whose filtered part independent of the others is below this fraction of the
largest one's norm is not fitted out (:class:`ResidualFilter`'s ``lines``)."""


LAG_MODE_RTOL = 1e-8
"""A lag mode whose part independent of the larger ones is below this fraction of the largest
mode's norm is not fitted out (:func:`lag_basis`)."""


def lag_basis(modes: np.ndarray) -> np.ndarray:
    """Orthonormal columns spanning the lag modes that are there, shape (m, r), r <= 2.

    A rear tyre's lag has decayed by ``exp(-D / (v tau))`` (``e^-50`` for a 4 m wheelbase at 8
    m/s and ``tau = 0.01 s``) before the rear axle reaches the grid the road is compared on: its
    mode there is ~1e-18 of the front's and, filtered, nearly parallel to it. Orthonormalised it
    would still be a unit column, a direction of rounding-level differences between the two that
    turns with every change of ``tau`` and took its own, erratic part of the residual away
    (a Jacobian's tyre columns' information 10^3-10^4 times too large, the finite differences
    growing as the step shrinks). So the modes are orthonormalised largest first (QR with column pivoting)
    and a column kept only where its independent part ``|R_kk|`` is at least
    :data:`LAG_MODE_RTOL` of the largest mode's norm.

    Parameters
    ----------
    modes : ndarray, shape (m, k)
        The filtered lag modes (zero columns: none there).
    """
    return span_basis(modes, LAG_MODE_RTOL)


def span_basis(columns: np.ndarray, rtol: float) -> np.ndarray:
    """Orthonormal columns (m, r) spanning ``columns`` (m, k), largest first (QR with column
    pivoting), a column kept only where its independent part is at least ``rtol`` of the
    largest column's norm; (m, 0) for none or all zero."""
    columns = np.asarray(columns, dtype=float)
    if columns.size == 0 or not np.any(columns):
        return np.zeros((columns.shape[0], 0))
    Q, R, _ = scipy.linalg.qr(columns, mode="economic", pivoting=True)
    d = np.abs(np.diag(R))
    return Q[:, d >= rtol * d[0]]


def project_lag_modes(residual: np.ndarray, modes: np.ndarray) -> np.ndarray:
    """``residual`` less its least-squares fit by the lag modes there (:func:`lag_basis`).

    The unknown initial states of the damped tyres' lags
    (:meth:`vbisi.inverse.objective.Objective.lag_modes`, filtered like the residual) are fitted
    out, as the integration constants are by the trend removal.

    Parameters
    ----------
    residual : ndarray, shape (m,) or (k, m)
    modes : ndarray, shape (m, 2)
    """
    Q = lag_basis(modes)
    if Q.shape[1] == 0:
        return residual
    return residual - (residual @ Q) @ Q.T


def integrate_across_jumps(
    acc: np.ndarray,
    dt: float,
    jumps: tuple[tuple[int, int, float], ...] = (),
    axis: int = 0,
    channel_axis: int = -1,
) -> tuple[np.ndarray, np.ndarray]:
    """:func:`integrate_acceleration` of accelerations that jump between samples at known times.

    A tyre that rolls over a step in the road (the deck's end on an elastic bearing, which the
    deck's deflection lifts or lowers) changes its force at once, so its axle's acceleration
    jumps at the crossing time ``t_c``, between two samples. Newmark's average acceleration
    takes the acceleration linear between samples: on the step's interval it integrates the
    jump ``J`` as if it rose linearly, and the velocity after it is off by
    ``J dt (1/2 - fraction)`` for the rest of the record (the displacement by a ramp). Here the
    signal is taken as smooth plus ``J H(t - t_c)``: ``J`` is the difference of the two sides
    extrapolated linearly to ``t_c`` (from samples ``k - 1, k`` and ``k + 1, k + 2``), and the
    step's exact integrals ``J (t - t_c)``, ``J (t - t_c)^2 / 2`` replace Newmark's integrals of
    the sampled step. Linear in ``acc``; without jumps exactly :func:`integrate_acceleration`.

    Parameters
    ----------
    acc : ndarray
        Accelerations, m/s^2, time on ``axis`` and channels on ``channel_axis``.
    dt : float
        s.
    jumps : tuple of (int, int, float)
        ``(channel, k, fraction)``: channel ``channel`` jumps at ``t_k + fraction dt``.
    axis, channel_axis : int
        The time and channel axes of ``acc``.

    Returns
    -------
    vel, disp : ndarray, same shape as ``acc``
        From zero initial velocity and displacement.
    """
    acc = np.asarray(acc, dtype=float)
    vel, disp = integrate_acceleration(acc, dt, axis=axis)
    if not jumps:
        return vel, disp
    axes = (axis % acc.ndim, channel_axis % acc.ndim)
    a = np.moveaxis(acc, axes, (-1, -2))  # views: (..., channel, time)
    v = np.moveaxis(vel, axes, (-1, -2))
    d = np.moveaxis(disp, axes, (-1, -2))
    n = a.shape[-1]
    for channel, k, frac in jumps:
        if not 0 <= k < n - 1:
            continue
        s = a[..., channel, :]
        left = s[..., k] + (frac * (s[..., k] - s[..., k - 1]) if k >= 1 else 0.0)
        right = s[..., k + 1] - ((1.0 - frac) * (s[..., k + 2] - s[..., k + 1]) if k + 2 < n else 0.0)
        jump = right - left
        # The unit step at t_c integrated exactly, less Newmark's integrals of its samples.
        unit = np.zeros(n - k)
        unit[1:] = 1.0
        vh, xh = integrate_acceleration(unit, dt)
        since = dt * (np.arange(1, n - k) - frac)  # t - t_c at samples k + 1, ...
        v[..., channel, k + 1 :] += jump[..., None] * (since - vh[1:])
        d[..., channel, k + 1 :] += jump[..., None] * (0.5 * since * since - xh[1:])
    return vel, disp
