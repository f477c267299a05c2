"""Parametric modal estimators on a bridge's free vibration (paper Sec. 6.1; docs/modal.md).

- :func:`ssi_cov`: covariance-driven stochastic subspace identification with a stabilisation
  diagram (:func:`ssi_hankel` its block Hankel matrix of output covariances).
- :func:`free_decay_fit`: least squares of exact damped sinusoids, with standard errors;
  :func:`significant_modes` the modes the record holds.
- :func:`analyse_free_decay`: SSI, then the free-decay fit of the mode it reports.
- :func:`stable_clusters`, :func:`mode_amplitudes`: the diagram's stable modes and their
  strength in the record (the candidates for the first mode, :func:`vbisi.field.modal.first_mode`).
- :func:`spectral_peak`: a spectrum's peak in a band (also the spectral estimator's,
  :mod:`vbisi.field.modal`).

Pure core: arrays in SI units, no I/O.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
import scipy.signal

from vbisi.base.blas import single_threaded
from vbisi.errors import InputError
from vbisi.field.logs import check_clock


def spectral_peak(f: np.ndarray, p: np.ndarray, fmin: float, fmax: float) -> int:
    """Index of a spectrum's peak in ``[fmin, fmax]``: the highest local maximum inside the band.

    Parameters
    ----------
    f, p : ndarray, shape (n,)
        Frequencies, Hz, and the spectrum.
    fmin, fmax : float
        The band, Hz.

    Returns
    -------
    int

    Raises
    ------
    InputError
        Fewer than three lines in the band.
    """
    band = np.flatnonzero((f >= fmin) & (f <= fmax))
    if band.size < 3:
        raise InputError(f"the band {fmin:g}..{fmax:g} Hz holds no spectral lines", field="fmin")
    # the highest local maximum inside the band (not a band edge sloping into it)
    inner = band[1:-1]
    is_max = (p[inner] >= p[inner - 1]) & (p[inner] >= p[inner + 1])
    cand = inner[is_max] if is_max.any() else band
    return int(cand[np.argmax(p[cand])])


# ---------------------------------------------------------------------------------------------
# Parametric estimators: covariance-driven SSI and a free-decay least-squares fit
# ---------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class ModalEstimate:
    """Frequency and damping of one mode from one record (or several, combined).

    Attributes
    ----------
    frequency_hz, frequency_std_hz : float
        Undamped natural frequency and its standard error, Hz.
    damping_ratio, damping_std : float
        Damping ratio (fraction of critical) and its standard error.
    method : str
        ``"ssi-cov"``, ``"free-decay-fit"``, ``"half-power"`` or ``"combined"``.
    segment : tuple of float or None
        Times ``(t0, t1)`` of the segment used, s.
    n_samples : int
        Samples used.
    """

    frequency_hz: float
    frequency_std_hz: float
    damping_ratio: float
    damping_std: float
    method: str
    segment: tuple[float, float] | None = None
    n_samples: int = 0

    def to_dict(self) -> dict[str, Any]:
        """JSON-able form."""
        return {
            "method": self.method,
            "frequency_hz": self.frequency_hz,
            "frequency_std_hz": self.frequency_std_hz,
            "damping_ratio": self.damping_ratio,
            "damping_std": self.damping_std,
            "segment_s": None if self.segment is None else list(self.segment),
            "samples": self.n_samples,
        }


@dataclass(frozen=True)
class StabilisationDiagram:
    """Poles of covariance-driven SSI for increasing model order.

    Attributes
    ----------
    order : ndarray of int, shape (k,)
        Model order of each pole.
    frequency_hz : ndarray, shape (k,)
        Undamped natural frequency of each pole, Hz.
    damping_ratio : ndarray, shape (k,)
    stable : ndarray of bool, shape (k,)
        The pole has a neighbour at the previous order within the frequency and damping
        tolerances.
    """

    order: np.ndarray
    frequency_hz: np.ndarray
    damping_ratio: np.ndarray
    stable: np.ndarray

    def to_dict(self) -> dict[str, Any]:
        """JSON-able form (one list per attribute)."""
        return {
            "order": self.order.tolist(),
            "frequency_hz": self.frequency_hz.tolist(),
            "damping_ratio": self.damping_ratio.tolist(),
            "stable": self.stable.tolist(),
        }


@dataclass(frozen=True)
class SSIResult:
    """Covariance-driven SSI of one record.

    Attributes
    ----------
    estimate : ModalEstimate
        The target mode: median of its stable poles over the orders (``frequency_std_hz`` and
        ``damping_std`` are the scaled median absolute deviations over the orders, a measure
        of order sensitivity, not a sampling error).
    diagram : StabilisationDiagram
    modes : tuple of (float, float)
        ``(f_hz, zeta)`` of every distinct stable mode at the highest order that has them,
        ascending in frequency (the start of :func:`free_decay_fit`).
    block_rows : int
    """

    estimate: ModalEstimate
    diagram: StabilisationDiagram
    modes: tuple[tuple[float, float], ...]
    block_rows: int


def ssi_hankel(y: np.ndarray, block_rows: int) -> np.ndarray:
    """Block Hankel matrix of output covariances (one channel).

    Parameters
    ----------
    y : ndarray, shape (n,)
    block_rows : int
        ``i``: the matrix is ``i x i``.

    Returns
    -------
    ndarray, shape (i, i)
        ``H[r, c] = (1/N) sum_k y[k + i + r] y[k + i - 1 - c]``, ``N = n - 2 i + 1``: the
        future-past product of Peeters and De Roeck (1999), whose entries are the covariances
        at lag ``r + c + 1`` over one common window. For a free decay
        ``y_k = sum_j c_j lambda_j^k`` it factorises exactly as ``O G`` with
        ``O[r] = C A^r``, so the poles are unbiased however fast the record decays.
    """
    y = np.asarray(y, dtype=float)
    i = int(block_rows)
    n_cols = y.size - 2 * i + 1
    if n_cols < i:
        raise InputError(f"need at least {3 * i} samples for {i} block rows, got {y.size}", field="segment")
    win = np.lib.stride_tricks.sliding_window_view(y, n_cols)  # win[s] = y[s : s + n_cols]
    future = win[i : 2 * i]  # rows y[k + i + r]
    past = win[i - 1 :: -1][:i]  # rows y[k + i - 1 - c]
    return future @ past.T / n_cols


def _ssi_poles(H: np.ndarray, order: int, rate: float, svd=None) -> tuple[np.ndarray, np.ndarray]:
    """Natural frequencies (Hz) and damping ratios of the poles at one order (upper half plane)."""
    u, s, _ = svd if svd is not None else np.linalg.svd(H)
    obs = u[:, :order] * np.sqrt(s[:order])
    a = np.linalg.lstsq(obs[:-1], obs[1:], rcond=None)[0]
    lam = np.linalg.eigvals(a)
    lam = lam[(np.abs(lam) > 1e-12) & (lam.imag > 0)]
    mu = np.log(lam) * rate
    fn = np.abs(mu) / (2 * np.pi)
    zeta = -mu.real / np.abs(mu)
    o = np.argsort(fn)
    return fn[o], zeta[o]


def default_block_rows(n: int, rate: float, f_target: float) -> int:
    """Two periods of the target in the lags, at least 20 and at most n / 4 and 200."""
    br = round(2.0 * rate / max(f_target, 1e-3))
    return int(max(4, min(max(br, 20), n // 4, 200)))


@single_threaded
def ssi_cov(
    y: np.ndarray,
    rate: float,
    *,
    fmin: float = 1.0,
    fmax: float | None = None,
    f_target: float | None = None,
    block_rows: int | None = None,
    max_order: int = 40,
    f_tol: float = 0.01,
    zeta_tol: float = 0.05,
    zeta_max: float = 0.3,
) -> SSIResult:
    """Covariance-driven stochastic subspace identification of one channel.

    Parameters
    ----------
    y : ndarray, shape (n,)
        Acceleration, m/s^2 (its mean is removed).
    rate : float
        Sample rate, Hz.
    fmin, fmax : float
        Band of the target mode, Hz (``fmax`` default ``0.45 rate``).
    f_target : float, optional
        The mode sought: the stable cluster nearest to it; default the periodogram's highest
        peak in the band.
    block_rows : int, optional
        Block rows ``i`` of the Hankel matrix (default two periods of the target, 20..200).
    max_order : int
        Highest model order (even orders from 2).
    f_tol, zeta_tol : float
        Stability: a pole is stable if the previous order has one within ``f_tol`` relative in
        frequency and within ``zeta_tol`` relative (or 0.002 absolute) in damping.
    zeta_max : float
        Poles with damping outside ``(-0.02, zeta_max)`` are dropped as spurious.

    Returns
    -------
    SSIResult

    Raises
    ------
    InputError
        If no stable pole lies in the band.

    Notes
    -----
    Hankel matrix by :func:`ssi_hankel`, SVD, observability matrix ``O_n = U_n S_n^(1/2)``,
    ``A = O_up^+ O_down`` (the shift structure), poles ``mu = ln(lambda) rate``,
    ``f = |mu| / 2 pi``, ``zeta = -Re(mu) / |mu|`` (Peeters & De Roeck, 1999).
    """
    x = np.asarray(y, dtype=float)
    x = x - x.mean()
    fmax = 0.45 * rate if fmax is None else fmax
    if f_target is None:
        nfft = 1 << math.ceil(math.log2(max(16 * x.size, 4096)))
        f, p = scipy.signal.periodogram(x, fs=rate, nfft=nfft, window="boxcar", detrend=False)
        f_target = float(f[spectral_peak(f, p, fmin, fmax)])
    br = default_block_rows(x.size, rate, f_target) if block_rows is None else int(block_rows)
    H = ssi_hankel(x, br)
    svd = np.linalg.svd(H)
    max_order = int(min(max_order, br - 1))
    orders, freqs, zetas, stable = [], [], [], []
    prev: tuple[np.ndarray, np.ndarray] | None = None
    per_order = []
    for n in range(2, max_order + 1, 2):
        fn, zn = _ssi_poles(H, n, rate, svd)
        keep = (zn > -0.02) & (zn < zeta_max) & (fn > 0) & (fn < 0.5 * rate)
        fn, zn = fn[keep], zn[keep]
        st = np.zeros(fn.size, dtype=bool)
        if prev is not None and prev[0].size:
            for k in range(fn.size):
                df = np.abs(prev[0] - fn[k]) / fn[k]
                j = int(np.argmin(df))
                dz = abs(prev[1][j] - zn[k])
                st[k] = df[j] < f_tol and (dz < zeta_tol * abs(zn[k]) or dz < 0.002)
        prev = (fn, zn)
        per_order.append((n, fn, zn, st))
        orders.append(np.full(fn.size, n))
        freqs.append(fn)
        zetas.append(zn)
        stable.append(st)
    diagram = StabilisationDiagram(
        np.concatenate(orders).astype(int),
        np.concatenate(freqs),
        np.concatenate(zetas),
        np.concatenate(stable),
    )
    sel = diagram.stable & (diagram.frequency_hz >= fmin) & (diagram.frequency_hz <= fmax)
    if not sel.any():
        raise InputError(f"SSI found no stable pole between {fmin:g} and {fmax:g} Hz", field="fmin")
    fs_, zs_ = diagram.frequency_hz[sel], diagram.damping_ratio[sel]
    # the cluster of stable poles nearest the target (within 2 %)
    centre = fs_[np.argmin(np.abs(fs_ - f_target))]
    near = np.abs(fs_ - centre) < 0.02 * centre
    fc, zc = fs_[near], zs_[near]
    f_med, z_med = float(np.median(fc)), float(np.median(zc))
    estimate = ModalEstimate(
        frequency_hz=f_med,
        frequency_std_hz=float(1.4826 * np.median(np.abs(fc - f_med))),
        damping_ratio=z_med,
        damping_std=float(1.4826 * np.median(np.abs(zc - z_med))),
        method="ssi-cov",
        n_samples=int(x.size),
    )
    modes: list[tuple[float, float]] = []
    for _n, fn, zn, st in reversed(per_order):
        st = st & (zn > -0.005)  # a growing pole is noise, not a mode to fit
        if st.any():
            for fk, zk in zip(fn[st], zn[st], strict=True):
                if all(abs(fk - m[0]) > 0.02 * fk for m in modes):
                    modes.append((float(fk), float(zk)))
            break
    modes.sort()
    return SSIResult(estimate, diagram, tuple(modes), br)


@dataclass(frozen=True)
class ModeCandidate:
    """One stable SSI cluster: a candidate for the bridge's first mode.

    Attributes
    ----------
    frequency_hz, damping_ratio : float
        Medians of the cluster's stable poles.
    orders : int
        Model orders that hold a stable pole of the cluster (of ``orders_total``).
    orders_total : int
    amplitude : float
        RMS of the mode over the free segment (linear least squares of every candidate at
        once), m/s^2.
    snr : float
        ``amplitude`` over its standard error (residual white noise).
    forced : bool or None
        A peak near it in the forced segment's spectrum (None: no forced segment to check).
    """

    frequency_hz: float
    damping_ratio: float
    orders: int
    orders_total: int
    amplitude: float = float("nan")
    snr: float = float("nan")
    forced: bool | None = None

    def to_dict(self) -> dict[str, Any]:
        """JSON-able form."""
        return {
            "frequency_hz": self.frequency_hz,
            "damping_ratio": self.damping_ratio,
            "stable_orders": self.orders,
            "orders": self.orders_total,
            "amplitude": self.amplitude,
            "snr": self.snr,
            "in_forced_segment": self.forced,
        }


def stable_clusters(
    diagram: StabilisationDiagram, fmin: float, fmax: float, *, f_tol: float = 0.02
) -> list[ModeCandidate]:
    """The stabilisation diagram's stable poles in ``[fmin, fmax]`` grouped into modes.

    Parameters
    ----------
    diagram : StabilisationDiagram
    fmin, fmax : float
        Band, Hz.
    f_tol : float
        Poles closer than this (relative) to the previous one in frequency join its cluster.

    Returns
    -------
    list of ModeCandidate
        Ascending in frequency; ``amplitude``/``snr``/``forced`` not yet set.
    """
    sel = diagram.stable & (diagram.frequency_hz >= fmin) & (diagram.frequency_hz <= fmax)
    total = int(np.unique(diagram.order).size)
    if not sel.any():
        return []
    f, z, o = diagram.frequency_hz[sel], diagram.damping_ratio[sel], diagram.order[sel]
    idx = np.argsort(f)
    f, z, o = f[idx], z[idx], o[idx]
    breaks = np.flatnonzero(np.diff(f) > f_tol * f[1:]) + 1
    out = []
    for part in np.split(np.arange(f.size), breaks):
        out.append(
            ModeCandidate(
                frequency_hz=float(np.median(f[part])),
                damping_ratio=float(np.median(z[part])),
                orders=int(np.unique(o[part]).size),
                orders_total=total,
            )
        )
    return out


def mode_amplitudes(t: np.ndarray, y: np.ndarray, modes) -> tuple[np.ndarray, np.ndarray]:
    """RMS amplitude of each ``(f_hz, zeta)`` in a free decay and its signal-to-noise ratio.

    Parameters
    ----------
    t, y : ndarray, shape (n,)
        The free decay (``t[0]`` its start), s and m/s^2.
    modes : sequence of (float, float)

    Returns
    -------
    amplitude, snr : ndarray, shape (k,)
        RMS over the segment (m/s^2) and ``sqrt(a^2/se_a^2 + b^2/se_b^2)`` of the cosine and
        sine amplitudes of one linear least squares of every mode (plus an offset), with the
        residual as white noise.
    """
    tau = np.asarray(t, dtype=float) - float(t[0])
    f0 = np.array([m[0] for m in modes], dtype=float)
    z0 = np.array([m[1] for m in modes], dtype=float)
    k = f0.size
    if k == 0:
        return np.zeros(0), np.zeros(0)
    _, _, e, co, si = _decay_columns(tau, f0, z0)
    basis = np.column_stack([e * co, e * si, np.ones_like(tau)])
    x = np.asarray(y, dtype=float)
    lin, *_ = np.linalg.lstsq(basis, x, rcond=None)
    r = x - basis @ lin
    s2 = float(r @ r) / max(tau.size - basis.shape[1], 1)
    try:
        se = np.sqrt(np.maximum(np.diag(s2 * np.linalg.pinv(basis.T @ basis)), 1e-300))
    except np.linalg.LinAlgError:
        se = np.full(basis.shape[1], np.inf)
    amp = np.hypot(lin[:k], lin[k : 2 * k]) * np.sqrt(np.mean(e * e, axis=0))
    snr = np.hypot(lin[:k] / se[:k], lin[k : 2 * k] / se[k : 2 * k])
    return amp, snr


def _decay_columns(tau: np.ndarray, f: np.ndarray, z: np.ndarray) -> tuple[np.ndarray, ...]:
    wn = 2 * np.pi * f
    wd = wn * np.sqrt(np.maximum(1 - z * z, 1e-12))
    e = np.exp(np.minimum(-np.outer(tau, z * wn), 700.0))
    ph = np.outer(tau, wd)
    return wn, wd, e, np.cos(ph), np.sin(ph)


def _decay_model(theta: np.ndarray, tau: np.ndarray, k: int) -> tuple[np.ndarray, np.ndarray]:
    """Sum of ``k`` damped sinusoids plus an offset and its Jacobian.

    ``theta = [f_1..f_k, zeta_1..zeta_k, a_1..a_k, b_1..b_k, c]``.
    """
    f, z, a, b, c = theta[:k], theta[k : 2 * k], theta[2 * k : 3 * k], theta[3 * k : 4 * k], theta[4 * k]
    wn, _, e, co, si = _decay_columns(tau, f, z)
    y = (e * (a * co + b * si)).sum(axis=1) + c
    dy_dsigma = -tau[:, None] * e * (a * co + b * si)
    dy_dwd = tau[:, None] * e * (-a * si + b * co)
    sq = np.sqrt(np.maximum(1 - z * z, 1e-12))
    jac = np.empty((tau.size, 4 * k + 1))
    jac[:, :k] = dy_dsigma * (2 * np.pi * z) + dy_dwd * (2 * np.pi * sq)
    jac[:, k : 2 * k] = dy_dsigma * wn + dy_dwd * (-wn * z / sq)
    jac[:, 2 * k : 3 * k] = e * co
    jac[:, 3 * k : 4 * k] = e * si
    jac[:, 4 * k] = 1.0
    return y, jac


@single_threaded
def free_decay_fit(
    t: np.ndarray,
    y: np.ndarray,
    modes: list[tuple[float, float]] | tuple[tuple[float, float], ...],
    *,
    target: int = 0,
) -> ModalEstimate:
    """Least-squares fit of a sum of exact damped sinusoids to a free decay.

    Parameters
    ----------
    t : ndarray, shape (n,)
        Time, s (the decay's start is ``t[0]``).
    y : ndarray, shape (n,)
        Acceleration, m/s^2.
    modes : sequence of (float, float)
        Starting ``(f_hz, zeta)`` of every mode in the record (e.g. ``SSIResult.modes``).
    target : int
        Index in ``modes`` of the mode reported.

    Returns
    -------
    ModalEstimate
        ``method = "free-decay-fit"``; standard errors from the Gauss-Newton covariance
        ``s^2 (J^T J)^-1`` with ``s^2`` the residual variance (white noise).

    Notes
    -----
    Model ``y = c + sum_j exp(-zeta_j w_j tau) (a_j cos w_dj tau + b_j sin w_dj tau)``,
    ``w_dj = w_j sqrt(1 - zeta_j^2)``, ``tau = t - t[0]``; ``zeta`` is not bounded, so an
    undamped mode gets ``zeta`` near zero with its error rather than a fit stuck on a bound.
    Amplitudes start from linear least squares at the starting poles;
    :func:`scipy.optimize.least_squares` (Levenberg-Marquardt, analytic Jacobian) refines all.
    """
    from scipy.optimize import least_squares

    t = np.asarray(t, dtype=float)
    x = np.asarray(y, dtype=float)
    tau = t - t[0]
    k = len(modes)
    if k == 0:
        raise InputError("no mode to fit", field="modes")
    f0 = np.array([m[0] for m in modes], dtype=float)
    z0 = np.array([m[1] for m in modes], dtype=float)
    _, _, e, co, si = _decay_columns(tau, f0, z0)
    basis = np.column_stack([e * co, e * si, np.ones_like(tau)])
    lin = np.linalg.lstsq(basis, x, rcond=None)[0]
    theta0 = np.concatenate([f0, z0, lin[:k], lin[k : 2 * k], lin[2 * k :]])
    n_par = theta0.size
    if tau.size <= n_par + 2:
        raise InputError(f"{tau.size} samples are too few for {k} modes", field="segment")

    def res(th):
        return _decay_model(th, tau, k)[0] - x

    def jac(th):
        return _decay_model(th, tau, k)[1]

    sol = least_squares(res, theta0, jac=jac, method="lm", x_scale="jac", max_nfev=200 * n_par)
    r = sol.fun
    s2 = float(r @ r) / (tau.size - n_par)
    J = sol.jac
    try:
        cov = s2 * np.linalg.inv(J.T @ J)
        sd = np.sqrt(np.maximum(np.diag(cov), 0.0))
    except np.linalg.LinAlgError:
        sd = np.full(n_par, np.nan)
    th = sol.x
    return ModalEstimate(
        frequency_hz=float(th[target]),
        frequency_std_hz=float(sd[target]),
        damping_ratio=float(th[k + target]),
        damping_std=float(sd[k + target]),
        method="free-decay-fit",
        segment=(float(t[0]), float(t[-1])),
        n_samples=int(t.size),
    )


@single_threaded
def significant_modes(
    t: np.ndarray, y: np.ndarray, modes, *, keep: float | None = None, rel: float = 0.02, max_modes: int = 6
) -> tuple[tuple[float, float], ...]:
    """The modes of ``modes`` whose amplitude in ``y`` is at least ``rel`` of the largest.

    Parameters
    ----------
    t, y : ndarray, shape (n,)
        The free decay (``t[0]`` its start), s and m/s^2.
    modes : sequence of (float, float)
        ``(f_hz, zeta)`` candidates (e.g. SSI's stable poles).
    keep : float, optional
        Frequency (Hz) of a mode always kept (the target).
    rel : float
        Relative amplitude threshold.
    max_modes : int
        At most this many, the largest (and ``keep``).

    Returns
    -------
    tuple of (float, float)
        Ascending in frequency.
    """
    if not modes:
        return ()
    tau = np.asarray(t, dtype=float) - float(t[0])
    f0 = np.array([m[0] for m in modes], dtype=float)
    z0 = np.array([m[1] for m in modes], dtype=float)
    _, _, e, co, si = _decay_columns(tau, f0, z0)
    k = f0.size
    basis = np.column_stack([e * co, e * si, np.ones_like(tau)])
    lin = np.linalg.lstsq(basis, np.asarray(y, dtype=float), rcond=None)[0]
    # RMS of each mode over the segment (not its start value: a decay's weight is its energy)
    amp = np.hypot(lin[:k], lin[k : 2 * k]) * np.sqrt(np.mean(e * e, axis=0))
    order = np.argsort(-amp)
    chosen = [i for i in order[:max_modes] if amp[i] >= rel * amp[order[0]]]
    if keep is not None:
        i_keep = int(np.argmin(np.abs(f0 - keep)))
        if i_keep not in chosen:
            chosen.append(i_keep)
    return tuple(sorted((float(f0[i]), float(z0[i])) for i in chosen))


def analyse_free_decay(
    t: np.ndarray,
    y: np.ndarray,
    *,
    fmin: float = 1.0,
    fmax: float | None = None,
    f_target: float | None = None,
    block_rows: int | None = None,
    max_order: int = 40,
) -> tuple[SSIResult, ModalEstimate]:
    """SSI of a free decay, then the damped-sinusoid fit started from SSI's stable modes.

    Parameters
    ----------
    t, y : ndarray, shape (n,)
        The free-vibration segment: time (uniform, s) and acceleration (m/s^2).
    fmin, fmax, f_target, block_rows, max_order
        As :func:`ssi_cov`.

    Returns
    -------
    ssi : SSIResult
    fit : ModalEstimate
        :func:`free_decay_fit` of the mode SSI reports, with the other significant modes
        (:func:`significant_modes`) fitted alongside.
    """
    t = np.asarray(t, dtype=float)
    y = np.asarray(y, dtype=float)
    rate = 1.0 / check_clock(t)
    ssi = ssi_cov(
        y, rate, fmin=fmin, fmax=fmax, f_target=f_target, block_rows=block_rows, max_order=max_order
    )
    f_ssi = ssi.estimate.frequency_hz
    modes = significant_modes(t, y, ssi.modes or ((f_ssi, ssi.estimate.damping_ratio),), keep=f_ssi)
    target = int(np.argmin([abs(m[0] - f_ssi) for m in modes]))
    # start the target from SSI's median (more robust than one order's pole)
    modes = tuple((f_ssi, ssi.estimate.damping_ratio) if i == target else m for i, m in enumerate(modes))

    def near(fit):
        return np.isfinite(fit.frequency_hz) and abs(fit.frequency_hz - f_ssi) < 0.05 * f_ssi

    fit = free_decay_fit(t, y, modes, target=target)
    if not near(fit):  # a spurious companion mode can take the fit away: the target alone
        fit = free_decay_fit(t, y, (modes[target],), target=0)
    if not near(fit):
        raise InputError(f"the free-decay fit did not converge near SSI's {f_ssi:.4g} Hz", field="segment")
    return ssi, fit
