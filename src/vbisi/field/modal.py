"""The bridge's modal analysis from accelerations measured on it (paper Sec. 6.1).

- :func:`bridge_frequency`: spectral peak and half-power damping of a free-vibration segment
  (:func:`free_vibration_segment` detects one from the envelope).
- :func:`ssi_cov`: covariance-driven stochastic subspace identification with a stabilisation
  diagram; :func:`free_decay_fit`: least squares of exact damped sinusoids, with standard
  errors; :func:`analyse_free_decay` chains them.
- :func:`analyse_bridge_record`: the free and forced segments of one crossing from its entry
  and exit times (or detected), every estimator on them.
- :func:`combine_estimates`, :func:`combine_records`: several records -> one estimate with its
  interval (random-effects mean).

Operational modal analysis only: the bridge's frequencies with a vehicle parked on it (forced
versus free) are :mod:`vbisi.model.coupled_modes`.

Pure core: arrays in SI units, no I/O. Method and accuracy: docs/modal.md.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
import scipy.signal
import scipy.sparse
import scipy.sparse.linalg

from vbisi.base.blas import single_threaded
from vbisi.errors import InputError
from vbisi.field.logs import check_clock

# ---------------------------------------------------------------------------------------------
# Bridge frequency from accelerations measured on the bridge (paper Sec. 6.1)
# ---------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class BridgeFrequency:
    """First bridge frequency from a free-vibration tail.

    Attributes
    ----------
    frequency_hz : float
        Peak of the free vibration's spectrum, Hz.
    natural_frequency_hz : float
        Undamped natural frequency ``frequency_hz / sqrt(1 - 2 zeta^2)`` (the spectrum of a
        free decay peaks there), Hz.
    half_power_width_hz : float
        Width of the peak at half its height, Hz.
    damping_ratio : float
        ``half_power_width_hz / (2 natural_frequency_hz)``.
    segment : tuple of float
        Times of the free-vibration segment used, s.
    f, psd : ndarray, shape (k,)
        Its spectrum: frequencies (Hz) and one-sided PSD ((m/s^2)^2/Hz).
    forced_frequency_hz : float or None
        Highest peak in the band of the forced part (before the segment), Hz.
    forced_segment : tuple of float or None
    f_forced, psd_forced : ndarray or None
    rate : float
        Sample rate, Hz.
    """

    frequency_hz: float
    natural_frequency_hz: float
    half_power_width_hz: float
    damping_ratio: float
    segment: tuple[float, float]
    f: np.ndarray
    psd: np.ndarray
    forced_frequency_hz: float | None
    forced_segment: tuple[float, float] | None
    f_forced: np.ndarray | None
    psd_forced: np.ndarray | None
    rate: float

    def to_dict(self) -> dict[str, Any]:
        """JSON-able summary (spectra left out)."""
        return {
            "frequency_hz": self.frequency_hz,
            "natural_frequency_hz": self.natural_frequency_hz,
            "half_power_width_hz": self.half_power_width_hz,
            "damping_ratio": self.damping_ratio,
            "free_segment_s": list(self.segment),
            "forced_frequency_hz": self.forced_frequency_hz,
            "forced_segment_s": None if self.forced_segment is None else list(self.forced_segment),
            "rate_hz": self.rate,
        }


def _envelope(x: np.ndarray, n: int) -> np.ndarray:
    """Centred moving RMS over ``n`` samples."""
    c = np.concatenate([[0.0], np.cumsum(x * x)])
    m = x.size
    i = np.arange(m)
    lo = np.clip(i - n // 2, 0, m)
    hi = np.clip(lo + n, 0, m)
    return np.sqrt(np.maximum((c[hi] - c[lo]) / np.maximum(hi - lo, 1), 0.0))


def free_vibration_segment(az: np.ndarray, rate: float, *, window_s: float = 0.5) -> tuple[int, int, int]:
    """The decaying tail after the largest-amplitude (forced) part.

    Parameters
    ----------
    az : ndarray, shape (n,)
        Acceleration, m/s^2 (its mean is removed).
    rate : float
        Hz.
    window_s : float
        Moving-RMS window of the envelope, s (at least a period of the mode).

    Returns
    -------
    (i_forced, i0, i1) : tuple of int
        Start of the forced part (envelope first above three times the noise floor) and the
        half-open free-vibration segment ``[i0, i1)``.

    Raises
    ------
    InputError
        If no decaying tail of at least ``2 window_s`` follows the maximum.

    Notes
    -----
    The envelope is the centred moving RMS and the noise floor its 10th percentile. After the
    envelope's maximum the tail runs until the envelope first falls below 1.5 times the floor
    (or the record ends). A free decay is a straight line in ``log(envelope)``; the segment is
    the longest stretch ending where the envelope reaches three times the floor over which a
    straight line fits ``log(envelope)`` within 0.1 (RMS over the stretch and mean absolute
    over its first window), walking its start back from the end in quarter windows. It starts
    half a window after that start, clear of the forcing.
    """
    x = np.asarray(az, dtype=float)
    x = x - np.mean(x)
    n = max(3, round(window_s * rate))
    env = _envelope(x, n)
    floor = max(float(np.percentile(env, 10.0)), 1e-300)
    k_max = int(np.argmax(env))
    after = np.flatnonzero(env[k_max:] < 1.5 * floor)
    k_end = k_max + int(after[0]) if after.size else x.size
    fit_end = np.flatnonzero(env[k_max:k_end] < 3.0 * floor)
    k_fit = k_max + int(fit_end[0]) if fit_end.size else k_end
    y = np.log(np.maximum(env, floor))
    k = np.arange(x.size, dtype=float)
    c = [np.concatenate([[0.0], np.cumsum(v)]) for v in (np.ones_like(k), k, y, k * k, k * y, y * y)]
    tol = 0.1
    k_start = None
    ks = k_fit - 2 * n
    while ks >= k_max:
        m, sk, sy, skk, sky, syy = (ci[k_fit] - ci[ks] for ci in c)
        den = m * skk - sk * sk
        slope = (m * sky - sk * sy) / den if den > 0 else 0.0
        icpt = (sy - slope * sk) / m
        sse = syy - 2 * slope * sky - 2 * icpt * sy + slope**2 * skk + 2 * slope * icpt * sk
        sse += m * icpt**2
        head = np.abs(y[ks : ks + n] - (icpt + slope * k[ks : ks + n]))
        if slope >= 0 or math.sqrt(max(sse, 0.0) / m) > tol or float(head.mean()) > tol:
            break
        k_start = ks
        ks -= max(1, n // 4)
    if k_start is None:
        raise InputError(
            f"no free-vibration tail found: after the largest response (t = {k_max / rate:.2f} s "
            "from the start) the record does not decay exponentially for "
            f"{2 * window_s:g} s",
            field="az",
        )
    i0 = min(k_start + n, x.size)
    # Carry on into the noise until the fitted decay has fallen by another factor of 20 (a
    # truncated decay widens the peak: cut at 5 % of its start, the half-power width is ~20 %
    # too wide), unless the next event comes first.
    m, sk, sy, skk, sky, _ = (ci[k_fit] - ci[k_start] for ci in c)
    decay = -(m * sky - sk * sy) / max(m * skk - sk * sk, 1e-300)  # 1/sample
    extra = round(math.log(20.0) / decay) if decay > 0 else 0
    nxt = np.flatnonzero(env[k_end:] > 3.0 * floor)
    stop = k_end + int(nxt[0]) if nxt.size else x.size
    i1 = int(min(k_end + extra, stop, x.size))
    above = np.flatnonzero(env > 3.0 * floor)
    i_forced = int(above[0]) if above.size else 0
    return i_forced, i0, i1


def _peak(f: np.ndarray, p: np.ndarray, fmin: float, fmax: float) -> int:
    band = np.flatnonzero((f >= fmin) & (f <= fmax))
    if band.size < 3:
        raise InputError(f"the band {fmin:g}..{fmax:g} Hz holds no spectral lines", field="fmin")
    # the highest local maximum inside the band (not a band edge sloping into it)
    inner = band[1:-1]
    is_max = (p[inner] >= p[inner - 1]) & (p[inner] >= p[inner + 1])
    cand = inner[is_max] if is_max.any() else band
    return int(cand[np.argmax(p[cand])])


def _half_power(f: np.ndarray, p: np.ndarray, k: int) -> tuple[float, float, float]:
    """Interpolated peak frequency and the half-power crossings either side."""
    if 0 < k < f.size - 1:
        y0, y1, y2 = np.log(p[k - 1 : k + 2])
        den = y0 - 2 * y1 + y2
        delta = 0.5 * (y0 - y2) / den if den < 0 else 0.0
        fp = f[k] + delta * (f[1] - f[0])
        pk = math.exp(y1 - 0.25 * (y0 - y2) * delta)
    else:
        fp, pk = f[k], p[k]
    half = 0.5 * pk
    lo = k
    while lo > 0 and p[lo] > half:
        lo -= 1
    hi = k
    while hi < f.size - 1 and p[hi] > half:
        hi += 1
    f_lo = np.interp(half, [p[lo], p[lo + 1]], [f[lo], f[lo + 1]]) if p[lo] <= half else f[lo]
    f_hi = np.interp(half, [p[hi], p[hi - 1]], [f[hi], f[hi - 1]]) if p[hi] <= half else f[hi]
    return float(fp), float(f_lo), float(f_hi)


def bridge_frequency(
    t: np.ndarray,
    az: np.ndarray,
    *,
    fmin: float = 1.0,
    fmax: float | None = None,
    segment: tuple[float, float] | None = None,
    window_s: float = 0.5,
) -> BridgeFrequency:
    """First natural frequency and damping of a bridge from its free vibration.

    Parameters
    ----------
    t : ndarray, shape (n,)
        Time, s (uniform).
    az : ndarray, shape (n,)
        Vertical acceleration on the bridge, m/s^2.
    fmin, fmax : float
        Band searched for the peak, Hz (``fmax`` default: 0.45 of the sample rate).
    segment : tuple of float, optional
        Free-vibration segment ``(t0, t1)`` in s; detected by :func:`free_vibration_segment`
        when omitted.
    window_s : float
        Envelope window of the detection, s (halved up to twice when no tail is found, for
        fast decays).

    Returns
    -------
    BridgeFrequency

    Notes
    -----
    The free vibration's spectrum is Welch's with one rectangular segment spanning the whole
    tail, zero-padded to at least 16 times its length (resolution under 0.01 Hz for a 6 s
    tail): a free decay is its own window, and a taper would widen the peak and overstate
    the damping. For a decay ``exp(-zeta w t) sin(w_d t)`` the periodogram is the
    single-degree-of-freedom ``|H|^2``, whose half-power width is ``2 zeta f_n`` and whose peak
    lies at ``f_n sqrt(1 - 2 zeta^2)``. The forced part gets an ordinary Welch spectrum (Hann,
    2 s segments, 50 % overlap).
    """
    t = np.asarray(t, dtype=float)
    x = np.asarray(az, dtype=float)
    step = check_clock(t)
    rate = 1.0 / step
    fmax = 0.45 * rate if fmax is None else fmax
    if not (0 <= fmin < fmax <= 0.5 * rate):
        raise InputError(
            f"need 0 <= fmin < fmax <= {0.5 * rate:g} Hz (half the sample rate), got {fmin:g}..{fmax:g}",
            field="fmin",
        )
    if segment is None:
        for k, w in enumerate((window_s, window_s / 2, window_s / 4)):
            try:
                i_forced, i0, i1 = free_vibration_segment(x, rate, window_s=w)
                break
            except InputError:
                if k == 2:
                    raise
    else:
        a, b = segment
        i0, i1 = int(np.searchsorted(t, a)), int(np.searchsorted(t, b, side="right"))
        if i1 - i0 < 16:
            raise InputError(
                f"[{a:g}, {b:g}] s holds fewer than 16 samples of the record ({t[0]:.3f}..{t[-1]:.3f} s)",
                field="segment",
            )
        i_forced = 0
    seg = x[i0:i1] - np.mean(x[i0:i1])
    nfft = 1 << math.ceil(math.log2(max(16 * seg.size, 4096)))
    f, p = scipy.signal.welch(
        seg, fs=rate, window="boxcar", nperseg=seg.size, noverlap=0, nfft=nfft, detrend=False
    )
    k = _peak(f, p, fmin, fmax)
    fp, f_lo, f_hi = _half_power(f, p, k)
    width = f_hi - f_lo
    zeta = width / (2 * fp)
    fn = fp / math.sqrt(max(1 - 2 * zeta * zeta, 1e-6))
    zeta = width / (2 * fn)
    forced_f = forced_seg = f_forced = p_forced = None
    spectrum = _forced_spectrum(x[i_forced:i0], rate, fmin, fmax)
    if spectrum is not None:
        f_forced, p_forced, forced_f = spectrum
        forced_seg = (float(t[i_forced]), float(t[i0 - 1]))
    return BridgeFrequency(
        frequency_hz=fp,
        natural_frequency_hz=float(fn),
        half_power_width_hz=float(width),
        damping_ratio=float(zeta),
        segment=(float(t[i0]), float(t[i1 - 1])),
        f=f,
        psd=p,
        forced_frequency_hz=forced_f,
        forced_segment=forced_seg,
        f_forced=f_forced,
        psd_forced=p_forced,
        rate=rate,
    )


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


def _default_block_rows(n: int, rate: float, f_target: float) -> int:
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
        f_target = float(f[_peak(f, p, fmin, fmax)])
    br = _default_block_rows(x.size, rate, f_target) if block_rows is None else int(block_rows)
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


# ---------------------------------------------------------------------------------------------
# Several records -> one estimate
# ---------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class CombinedEstimate:
    """One value from several records' estimates and their standard errors.

    Attributes
    ----------
    mean, std : float
        Random-effects (DerSimonian-Laird) mean and its standard error; equal to the
        inverse-variance mean when the records agree within their errors (``tau = 0``).
    tau : float
        Between-record standard deviation beyond the records' own errors.
    n : int
        Records combined.
    z95 : float
        Half-width factor of the 95 % interval (Student t with ``n - 1`` degrees of freedom for
        ``n >= 2``).
    """

    mean: float
    std: float
    tau: float
    n: int
    z95: float

    @property
    def interval(self) -> tuple[float, float]:
        """95 % interval."""
        return (self.mean - self.z95 * self.std, self.mean + self.z95 * self.std)

    def to_dict(self) -> dict[str, Any]:
        """JSON-able form."""
        return {
            "mean": self.mean,
            "std": self.std,
            "tau": self.tau,
            "records": self.n,
            "interval_95": list(self.interval),
        }


def combine_estimates(values, stds) -> CombinedEstimate:
    """Random-effects mean of several estimates (DerSimonian & Laird, 1986).

    Parameters
    ----------
    values, stds : array_like, shape (m,)
        Estimates and their standard errors (positive).

    Returns
    -------
    CombinedEstimate

    Notes
    -----
    Weights ``w = 1 / s^2``; Cochran's ``Q = sum w (v - v_w)^2``;
    ``tau^2 = max(0, (Q - (m - 1)) / (sum w - sum w^2 / sum w))``; the mean uses
    ``1 / (s^2 + tau^2)`` and its standard error is ``(sum 1 / (s^2 + tau^2))^(-1/2)``. With
    ``m`` equal errors and no spread this is the inverse-variance mean, ``s / sqrt(m)``.
    """
    from scipy.stats import t as student_t

    v = np.asarray(values, dtype=float).ravel()
    s = np.asarray(stds, dtype=float).ravel()
    ok = v.size > 0 and v.size == s.size and np.all(np.isfinite(v)) and np.all(np.isfinite(s))
    if not (ok and np.all(s > 0)):
        raise InputError("need matching finite estimates and positive standard errors", field="records")
    m = v.size
    w = 1.0 / s**2
    mw = float((w * v).sum() / w.sum())
    q = float((w * (v - mw) ** 2).sum())
    denom = float(w.sum() - (w**2).sum() / w.sum())
    tau2 = max(0.0, (q - (m - 1)) / denom) if m > 1 and denom > 0 else 0.0
    wr = 1.0 / (s**2 + tau2)
    mean = float((wr * v).sum() / wr.sum())
    std = float(1.0 / math.sqrt(wr.sum()))
    z95 = float(student_t.ppf(0.975, m - 1)) if m > 1 else 1.959963984540054
    return CombinedEstimate(mean, std, math.sqrt(tau2), m, z95)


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


# ---------------------------------------------------------------------------------------------
# One bridge record: segments from the crossing times (or detected), every estimator
# ---------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class BridgeRecordAnalysis:
    """Modal analysis of one crossing's bridge acceleration.

    Attributes
    ----------
    free_segment : tuple of float
        ``(t0, t1)`` of the free vibration, s (``t0`` at or after the rear axle's exit when
        the crossing times are given).
    forced_segment : tuple of float or None
        ``(t_enter, t_exit)`` when given, else the detected forced part.
    segment_source : str
        ``"crossing times"`` or ``"detected"`` (or ``"assumed"`` when detection found no decay
        and the segment after the largest response was taken).
    ssi : SSIResult or None
    fit : ModalEstimate or None
        The free-decay fit (the estimate combined across records).
    peak : BridgeFrequency
        The spectral peak and half-power damping of the same free segment.
    forced_frequency_hz : float or None
        Spectral peak of the forced segment, Hz.
    notes : tuple of str
        What was assumed or failed (e.g. ``"no crossing times: segments detected"``).
    """

    free_segment: tuple[float, float]
    forced_segment: tuple[float, float] | None
    segment_source: str
    ssi: SSIResult | None
    fit: ModalEstimate | None
    peak: BridgeFrequency
    forced_frequency_hz: float | None
    notes: tuple[str, ...] = ()

    def to_dict(self, diagram: bool = True) -> dict[str, Any]:
        """JSON-able summary (spectra left out; the stabilisation diagram when ``diagram``)."""
        doc: dict[str, Any] = {
            "segment_source": self.segment_source,
            "free_segment_s": list(self.free_segment),
            "forced_segment_s": None if self.forced_segment is None else list(self.forced_segment),
            "free_decay_fit": None if self.fit is None else self.fit.to_dict(),
            "ssi": None,
            "half_power": self.peak.to_dict(),
            "forced_frequency_hz": self.forced_frequency_hz,
            "notes": list(self.notes),
        }
        if self.ssi is not None:
            doc["ssi"] = {**self.ssi.estimate.to_dict(), "block_rows": self.ssi.block_rows}
            doc["ssi"]["stable_modes"] = [list(m) for m in self.ssi.modes]
            if diagram:
                doc["ssi"]["stabilisation_diagram"] = self.ssi.diagram.to_dict()
        return doc


def _forced_spectrum(x: np.ndarray, rate: float, fmin: float, fmax: float):
    """Welch PSD of a forced segment and its peak in ``[fmin, fmax]`` (None: too short).

    Returns ``(f, psd, f_peak)``; ``f_peak`` is None when the band holds no peak.
    """
    if x.size < max(32, round(0.5 * rate)):
        return None
    nper = min(x.size, round(2 * rate))
    f, p = scipy.signal.welch(
        x - x.mean(),
        fs=rate,
        window="hann",
        nperseg=nper,
        nfft=max(nper, 1 << math.ceil(math.log2(8 * nper))),
    )
    try:
        return f, p, float(f[_peak(f, p, fmin, fmax)])
    except InputError:
        return f, p, None


def _forced_peak(x: np.ndarray, rate: float, fmin: float, fmax: float) -> float | None:
    spectrum = _forced_spectrum(x, rate, fmin, fmax)
    return None if spectrum is None else spectrum[2]


@single_threaded
def analyse_bridge_record(
    t: np.ndarray,
    az: np.ndarray,
    *,
    t_enter: float | None = None,
    t_exit: float | None = None,
    t_end: float | None = None,
    fmin: float = 1.0,
    fmax: float | None = None,
    window_s: float = 0.5,
    block_rows: int | None = None,
    max_order: int = 40,
) -> BridgeRecordAnalysis:
    """Free and forced segments of one crossing, and every estimator on them.

    Parameters
    ----------
    t : ndarray, shape (n,)
        Time, s (uniform; the clock of ``t_enter``/``t_exit``).
    az : ndarray, shape (n,)
        Vertical acceleration on the bridge, m/s^2.
    t_enter, t_exit : float, optional
        Front axle entering and rear axle leaving the bridge, s. With ``t_exit`` the free
        segment starts at the first sample at or after it (never with an axle on the bridge)
        and the forced one is ``[t_enter, t_exit)``; without, both are detected
        (:func:`free_vibration_segment`) and a note says so.
    t_end : float, optional
        End of the free segment (e.g. the next crossing's entry), s; default the record's end.
    fmin, fmax : float
        Band of the first mode, Hz (``fmax`` default ``0.45 rate``).
    window_s : float
        Envelope window of the detection, s.
    block_rows, max_order
        SSI settings (:func:`ssi_cov`).

    Returns
    -------
    BridgeRecordAnalysis

    Raises
    ------
    InputError
        If a time is outside the record, the free segment is shorter than 0.5 s, or no
        estimator gives a frequency.
    """
    t = np.asarray(t, dtype=float)
    x = np.asarray(az, dtype=float)
    rate = 1.0 / check_clock(t)
    fmax = 0.45 * rate if fmax is None else fmax
    if not (0 <= fmin < fmax <= 0.5 * rate):
        raise InputError(
            f"need 0 <= fmin < fmax <= {0.5 * rate:g} Hz (half the sample rate), got {fmin:g}..{fmax:g}",
            field="fmin",
        )
    notes: list[str] = []
    forced_seg: tuple[float, float] | None = None
    if t_exit is not None:
        if not (t[0] <= t_exit < t[-1]):
            raise InputError(
                f"exit time {t_exit:.3f} s is outside the record ({t[0]:.3f}..{t[-1]:.3f} s)",
                field="exit_time",
            )
        i0 = int(np.searchsorted(t, t_exit, side="left"))
        i1 = t.size if t_end is None else int(np.searchsorted(t, t_end, side="left"))
        source = "crossing times"
        if t_enter is not None:
            if not (t_enter < t_exit):
                raise InputError(
                    f"entry time {t_enter:g} s is not before the exit time {t_exit:g} s", field="enter_time"
                )
            ie = int(np.searchsorted(t, t_enter, side="left"))
            forced_seg = (float(t[ie]), float(t[i0 - 1])) if i0 - ie >= 2 else None
            i_forced = ie
        else:
            i_forced = None
    else:
        notes.append("no crossing times: free and forced segments detected from the signal")
        source = "detected"
        xs = x - x.mean()
        try:
            i_forced, i0, i1 = None, 0, 0
            for k, w in enumerate((window_s, window_s / 2, window_s / 4)):
                try:
                    i_forced, i0, i1 = free_vibration_segment(xs, rate, window_s=w)
                    break
                except InputError:
                    if k == 2:
                        raise
        except InputError:
            n = max(3, round(window_s * rate))
            env = _envelope(xs, n)
            tail = float(np.median(env[-max(n, x.size // 5) :]))
            loud = np.flatnonzero(env > 1.5 * tail)
            i0 = min((int(loud[-1]) if loud.size else int(np.argmax(env))) + n, x.size - 1)
            i1 = x.size
            i_forced = None
            source = "assumed"
            notes.append(
                f"no decaying tail detected: the record from {t[i0]:.3f} s (a window after the response "
                "last exceeded 1.5 times its final level) is assumed free; give the crossing times "
                "to be sure"
            )
        if i_forced is not None and i0 - i_forced >= 2:
            forced_seg = (float(t[i_forced]), float(t[i0 - 1]))
    if i1 - i0 < max(16, round(0.5 * rate)):
        raise InputError(
            f"the free segment from {t[min(i0, t.size - 1)]:.3f} s holds {max(i1 - i0, 0)} samples "
            "(at least 0.5 s needed)",
            field="exit_time" if t_exit is not None else "segment",
        )
    seg_t, seg_x = t[i0:i1], x[i0:i1]
    peak = bridge_frequency(t, x, fmin=fmin, fmax=fmax, segment=(float(seg_t[0]), float(seg_t[-1])))
    ssi = fit = None
    try:
        ssi, fit = analyse_free_decay(
            seg_t,
            seg_x,
            fmin=fmin,
            fmax=fmax,
            f_target=peak.frequency_hz,
            block_rows=block_rows,
            max_order=max_order,
        )
    except InputError as exc:
        notes.append(f"parametric estimators failed: {exc.reason}")
    forced_f = None
    if forced_seg is not None:
        ia = int(np.searchsorted(t, forced_seg[0]))
        forced_f = _forced_peak(x[ia:i0], rate, fmin, fmax)
    return BridgeRecordAnalysis(
        free_segment=(float(seg_t[0]), float(seg_t[-1])),
        forced_segment=forced_seg,
        segment_source=source,
        ssi=ssi,
        fit=fit,
        peak=peak,
        forced_frequency_hz=forced_f,
        notes=tuple(notes),
    )


@dataclass(frozen=True)
class BridgeModalSummary:
    """Several records (files or crossings) analysed and combined.

    Attributes
    ----------
    records : tuple of BridgeRecordAnalysis
    labels : tuple of str
        Where each record came from (file, crossing).
    frequency, damping : CombinedEstimate or None
        Random-effects combination of the records' free-decay fits (None if no fit).
    forced_frequency_hz : float or None
        Mean of the records' forced-segment peaks, Hz.
    forced_frequency_std_hz : float or None
        Its standard error (spread of the records / sqrt(n); None for one record).
    """

    records: tuple[BridgeRecordAnalysis, ...]
    labels: tuple[str, ...]
    frequency: CombinedEstimate | None
    damping: CombinedEstimate | None
    forced_frequency_hz: float | None
    forced_frequency_std_hz: float | None

    def to_dict(self, diagram: bool = True) -> dict[str, Any]:
        """JSON-able form: ``f1_hz`` and ``std_hz`` are the combined free frequency."""
        return {
            "f1_hz": None if self.frequency is None else self.frequency.mean,
            "std_hz": None if self.frequency is None else self.frequency.std,
            "damping": None if self.damping is None else self.damping.mean,
            "damping_std": None if self.damping is None else self.damping.std,
            "combined_frequency": None if self.frequency is None else self.frequency.to_dict(),
            "combined_damping": None if self.damping is None else self.damping.to_dict(),
            "forced_frequency_hz": self.forced_frequency_hz,
            "forced_frequency_std_hz": self.forced_frequency_std_hz,
            "records": [
                {"record": lab, **rec.to_dict(diagram)}
                for lab, rec in zip(self.labels, self.records, strict=True)
            ],
        }


def combine_records(records, labels=None) -> BridgeModalSummary:
    """Combine records' free-decay fits (:func:`combine_estimates`) and forced peaks.

    Parameters
    ----------
    records : sequence of BridgeRecordAnalysis
    labels : sequence of str, optional

    Returns
    -------
    BridgeModalSummary
    """
    records = tuple(records)
    labels = tuple(labels) if labels is not None else tuple(f"record {i + 1}" for i in range(len(records)))
    fits = [r.fit for r in records if r.fit is not None and r.fit.frequency_std_hz > 0]
    freq = damp = None
    if fits:
        freq = combine_estimates([f.frequency_hz for f in fits], [f.frequency_std_hz for f in fits])
        zs = [f.damping_std for f in fits]
        if all(np.isfinite(zs)) and all(z > 0 for z in zs):
            damp = combine_estimates([f.damping_ratio for f in fits], zs)
    forced = [r.forced_frequency_hz for r in records if r.forced_frequency_hz is not None]
    f_forced = float(np.mean(forced)) if forced else None
    f_forced_std = float(np.std(forced, ddof=1) / math.sqrt(len(forced))) if len(forced) > 1 else None
    return BridgeModalSummary(records, labels, freq, damp, f_forced, f_forced_std)
