"""The bridge's modal analysis from accelerations measured on it (paper Sec. 6.1).

- :func:`bridge_frequency`: spectral peak and half-power damping of a free-vibration segment
  (:func:`free_vibration_segment` detects one from the envelope).
- :mod:`vbisi.field.estimators`: the parametric estimators (:func:`~vbisi.field.estimators.ssi_cov`,
  :func:`~vbisi.field.estimators.free_decay_fit`, chained by
  :func:`~vbisi.field.estimators.analyse_free_decay`).
- :func:`analyse_bridge_record`: the free and forced segments of one crossing from its entry
  and exit times (or detected), every estimator on them.
- :func:`combine_estimates`, :func:`combine_records`: several records -> one estimate with its
  interval (random-effects mean).

Operational modal analysis only: the bridge's frequencies with a vehicle parked on it (forced
versus free) are :mod:`vbisi.model.coupled_modes`.

Pure core: arrays in SI units, no I/O. Method and accuracy: docs/modal.md.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any

import numpy as np
import scipy.signal

from vbisi.base.blas import single_threaded
from vbisi.errors import InputError
from vbisi.field.estimators import (
    ModalEstimate,
    ModeCandidate,
    SSIResult,
    analyse_free_decay,
    default_block_rows,
    mode_amplitudes,
    spectral_peak,
    ssi_cov,
    stable_clusters,
)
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
    k = spectral_peak(f, p, fmin, fmax)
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
    candidates : tuple of ModeCandidate
        Every stable SSI mode of the free segment, the candidates of :func:`first_mode`.
    """

    free_segment: tuple[float, float]
    forced_segment: tuple[float, float] | None
    segment_source: str
    ssi: SSIResult | None
    fit: ModalEstimate | None
    peak: BridgeFrequency
    forced_frequency_hz: float | None
    notes: tuple[str, ...] = ()
    candidates: tuple[ModeCandidate, ...] = ()

    def to_dict(self, diagram: bool = True) -> dict[str, Any]:
        """JSON-able summary (spectra left out; the stabilisation diagram when ``diagram``)."""
        doc: dict[str, Any] = {
            "f1_hz": None if self.fit is None else self.fit.frequency_hz,
            "damping": None if self.fit is None else self.fit.damping_ratio,
            "left_out": left_out_reason(self),
            "segment_source": self.segment_source,
            "free_segment_s": list(self.free_segment),
            "forced_segment_s": None if self.forced_segment is None else list(self.forced_segment),
            "free_decay_fit": None if self.fit is None else self.fit.to_dict(),
            "ssi": None,
            "half_power": self.peak.to_dict(),
            "forced_frequency_hz": self.forced_frequency_hz,
            "mode_candidates": [c.to_dict() for c in self.candidates],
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
        return f, p, float(f[spectral_peak(f, p, fmin, fmax)])
    except InputError:
        return f, p, None


# The rule for f1 (docs/modal.md, "Which mode is f1"): the lowest physical mode, not the loudest.
MIN_STABLE_SHARE = 0.25  # of the model orders: a mode seen at a quarter of them is not noise
MIN_SNR = 10.0  # amplitude over its standard error in the free segment
FORCED_TOL = 0.05  # the vehicle shifts the mode by a few per cent in the forced segment
FORCED_PEAK = 10.0  # a forced-segment peak stands this far above the band's median PSD
SCENARIO_FACTOR = 1.6  # f1 within this factor of the scenario's (mode 2 of a beam is 4 f1)
ZETA_MAX = 0.08  # more damped than this is a transient (a vehicle line cut by the segment), not f1


def _in_forced(f: np.ndarray, p: np.ndarray, f0: float) -> bool:
    """A peak of the forced spectrum ``(f, p)`` within ``FORCED_TOL`` (or two lines) of ``f0``."""
    df = float(f[1] - f[0])
    near = np.flatnonzero(np.abs(f - f0) <= max(FORCED_TOL * f0, 2 * df))
    if near.size == 0:
        return False
    band = p[(f >= 0.25 * f0) & (f <= 4.0 * f0)]
    floor = float(np.median(band)) if band.size else float(np.median(p))
    return bool(p[near].max() >= FORCED_PEAK * max(floor, 1e-300))


def first_mode(
    candidates, *, f_expected: float | None = None
) -> tuple[ModeCandidate | None, tuple[str, ...]]:
    """The bridge's first mode among SSI's stable clusters: the lowest physical one.

    Parameters
    ----------
    candidates : sequence of ModeCandidate
        With ``amplitude``, ``snr`` and ``forced`` set (:func:`analyse_bridge_record`).
    f_expected : float, optional
        The first frequency a stated bridge (scenario: ``EI``, ``rhoA``, span) gives, Hz.

    Returns
    -------
    mode : ModeCandidate or None
        None when no candidate is physical.
    notes : tuple of str
        Where the rule had to fall back.

    Notes
    -----
    Physical: stable at ``MIN_STABLE_SHARE`` (a quarter) of the model orders or at least
    three; damping in ``(-0.005, ZETA_MAX)`` (0.08: bridges' first modes are damped a few per
    cent at most, a more damped pole is a transient such as a vehicle line cut off by a
    detected segment); amplitude at least ``MIN_SNR`` (10) standard errors in the free
    segment. Of those, the ones within a factor ``SCENARIO_FACTOR`` (1.6) of ``f_expected``
    when it is given (else all, with a note), then the ones with a peak within 5 % in the
    forced segment when there is one (else all, with a note); the lowest of what remains, or,
    where several lie within 5 % of the lowest (the mode and its twin shifted by the vehicle,
    when a detected segment holds part of the crossing), the strongest of those. The loudest
    mode is not preferred: an undamped high mode can hold most of a free vibration's energy.
    """
    notes: list[str] = []
    phys = [
        c
        for c in candidates
        if c.orders >= max(3, math.ceil(MIN_STABLE_SHARE * c.orders_total))
        and -0.005 < c.damping_ratio < ZETA_MAX
        and c.snr >= MIN_SNR
    ]
    if not phys:
        return None, ()
    pool = phys
    if f_expected is not None:
        near = [c for c in pool if 1 / SCENARIO_FACTOR <= c.frequency_hz / f_expected <= SCENARIO_FACTOR]
        if near:
            pool = near
        else:
            notes.append(
                f"no stable mode within a factor {SCENARIO_FACTOR:g} of the scenario's f1 "
                f"{f_expected:.4g} Hz: the lowest stable mode is reported"
            )
    checked = [c for c in pool if c.forced is not None]
    if checked:
        seen = [c for c in pool if c.forced is not False]
        if seen:
            pool = seen
        else:
            notes.append("no stable mode shows in the forced segment: the lowest stable mode is reported")
    # a mode and its vehicle-shifted twin (a segment that holds part of the crossing) are one
    # mode: of the stable modes within 5 % of the lowest, the strongest
    low = min(c.frequency_hz for c in pool)
    group = [c for c in pool if c.frequency_hz <= (1 + FORCED_TOL) * low]
    return max(group, key=lambda c: c.amplitude), tuple(notes)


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
    f_expected: float | None = None,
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
        SSI settings (:func:`ssi_cov`; by default the survey of every mode uses two periods
        of ``fmin`` (20..200), so that the lowest mode searched fits in the lags whatever mode
        is loudest, and the estimate of the chosen mode two periods of it).
    f_expected : float, optional
        The stated bridge's first frequency, Hz (:func:`first_mode`).

    Returns
    -------
    BridgeRecordAnalysis
        ``fit`` and ``ssi.estimate`` are the first mode by :func:`first_mode`.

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
    forced_spec = None
    if forced_seg is not None:
        ia = int(np.searchsorted(t, forced_seg[0]))
        forced_spec = _forced_spectrum(x[ia:i0], rate, fmin, fmax)
    ssi = fit = chosen = None
    candidates: tuple[ModeCandidate, ...] = ()
    br = default_block_rows(seg_x.size, rate, max(fmin, 1e-3)) if block_rows is None else block_rows
    try:
        # every stable mode of the free segment, then the lowest physical one (first_mode)
        survey = ssi_cov(
            seg_x, rate, fmin=fmin, fmax=fmax, f_target=peak.frequency_hz, block_rows=br, max_order=max_order
        )
        ssi = survey  # the diagram stays in the output whatever the rule finds
        cl = stable_clusters(survey.diagram, fmin, fmax)
        amp, snr = mode_amplitudes(seg_t, seg_x, [(c.frequency_hz, c.damping_ratio) for c in cl])
        candidates = tuple(
            dataclasses.replace(
                c,
                amplitude=float(a),
                snr=float(r),
                forced=None if forced_spec is None else _in_forced(*forced_spec[:2], c.frequency_hz),
            )
            for c, a, r in zip(cl, amp, snr, strict=True)
        )
        chosen, rule_notes = first_mode(candidates, f_expected=f_expected)
        notes.extend(rule_notes)
        if chosen is None:  # a noise pole is no f1: the record is left out, with this reason
            raise InputError(
                f"no mode between {fmin:g} and {fmax:g} Hz is stable at a quarter of the SSI orders, "
                f"damped under {ZETA_MAX:g} and {MIN_SNR:g} standard errors strong in the free vibration",
                field="segment",
            )
        ssi, fit = analyse_free_decay(
            seg_t,
            seg_x,
            fmin=fmin,
            fmax=fmax,
            f_target=chosen.frequency_hz,
            block_rows=block_rows,  # the estimate's lags: two periods of f1 itself
            max_order=max_order,
        )
    except InputError as exc:
        notes.append(f"parametric estimators failed: {exc.reason}")
    forced_f = None
    if forced_spec is not None:
        forced_f = forced_spec[2]
        f_ref = chosen.frequency_hz if chosen is not None else None
        if f_ref is not None:  # the forced peak of the same mode, not the forced segment's loudest
            fq, pq = forced_spec[0], forced_spec[1]
            near = np.flatnonzero(np.abs(fq - f_ref) <= max(0.1 * f_ref, 2 * (fq[1] - fq[0])))
            if near.size:
                forced_f = float(fq[near[np.argmax(pq[near])]])
    return BridgeRecordAnalysis(
        free_segment=(float(seg_t[0]), float(seg_t[-1])),
        forced_segment=forced_seg,
        segment_source=source,
        ssi=ssi,
        fit=fit,
        peak=peak,
        forced_frequency_hz=forced_f,
        notes=tuple(notes),
        candidates=candidates,
    )


def left_out_reason(record: BridgeRecordAnalysis) -> str | None:
    """Why a record's free-decay fit cannot be combined (None: it can).

    Parameters
    ----------
    record : BridgeRecordAnalysis

    Returns
    -------
    str or None
        The estimators' failure (from the record's notes), or the fit's missing standard error.
    """
    fit = record.fit
    if fit is None:
        failed = [n for n in record.notes if n.startswith("parametric estimators failed")]
        return failed[0] if failed else "no free-decay fit"
    if not (
        math.isfinite(fit.frequency_hz) and math.isfinite(fit.frequency_std_hz) and fit.frequency_std_hz > 0
    ):
        return f"the free-decay fit at {fit.frequency_hz:.4g} Hz has no standard error (singular Jacobian)"
    return None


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
    left_out : tuple of (str, str)
        ``(label, reason)`` of every record whose fit is not in ``frequency`` and ``damping``.
    """

    records: tuple[BridgeRecordAnalysis, ...]
    labels: tuple[str, ...]
    frequency: CombinedEstimate | None
    damping: CombinedEstimate | None
    forced_frequency_hz: float | None
    forced_frequency_std_hz: float | None
    left_out: tuple[tuple[str, str], ...] = ()

    def to_dict(self, diagram: bool = True) -> dict[str, Any]:
        """JSON-able form: ``f1_hz``, ``std_hz``, ``damping`` are the combined first mode."""
        return {
            "f1_hz": None if self.frequency is None else self.frequency.mean,
            "std_hz": None if self.frequency is None else self.frequency.std,
            "interval_95_hz": None if self.frequency is None else list(self.frequency.interval),
            "damping": None if self.damping is None else self.damping.mean,
            "damping_std": None if self.damping is None else self.damping.std,
            "records_total": len(self.records),
            "records_combined": len(self.records) - len(self.left_out),
            "left_out": [{"record": lab, "reason": why} for lab, why in self.left_out],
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
        Every record whose fit cannot be combined is in ``left_out`` with its reason
        (:func:`left_out_reason`), never dropped silently.
    """
    records = tuple(records)
    labels = tuple(labels) if labels is not None else tuple(f"record {i + 1}" for i in range(len(records)))
    reasons = [left_out_reason(r) for r in records]
    left_out = tuple((lab, why) for lab, why in zip(labels, reasons, strict=True) if why is not None)
    fits = [r.fit for r, why in zip(records, reasons, strict=True) if why is None]
    freq = damp = None
    if fits:
        freq = combine_estimates([f.frequency_hz for f in fits], [f.frequency_std_hz for f in fits])
        zs = [f.damping_std for f in fits]
        if all(np.isfinite(zs)) and all(z > 0 for z in zs):
            damp = combine_estimates([f.damping_ratio for f in fits], zs)
    forced = [r.forced_frequency_hz for r in records if r.forced_frequency_hz is not None]
    f_forced = float(np.mean(forced)) if forced else None
    f_forced_std = float(np.std(forced, ddof=1) / math.sqrt(len(forced))) if len(forced) > 1 else None
    return BridgeModalSummary(records, labels, freq, damp, f_forced, f_forced_std, left_out)
