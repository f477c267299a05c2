"""Bridge frequency from accelerations measured on the bridge (paper Sec. 6.1)."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
import scipy.signal
import scipy.sparse
import scipy.sparse.linalg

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
    forced = x[i_forced:i0]
    if forced.size >= max(32, round(0.5 * rate)):
        nper = min(forced.size, round(2 * rate))
        f_forced, p_forced = scipy.signal.welch(
            forced - forced.mean(),
            fs=rate,
            window="hann",
            nperseg=nper,
            nfft=max(nper, 1 << math.ceil(math.log2(8 * nper))),
        )
        try:
            forced_f = float(f_forced[_peak(f_forced, p_forced, fmin, fmax)])
        except InputError:
            forced_f = None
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


def bridge_midspan_acceleration(result, tail_s: float = 5.0) -> tuple[np.ndarray, np.ndarray]:
    """Mid-span bridge acceleration of a simulated crossing, with a free-vibration tail.

    Parameters
    ----------
    result : SimulationResult
    tail_s : float
        Seconds of free vibration appended after the run (zero force), s.

    Returns
    -------
    t : ndarray, shape (n_steps + n_tail,)
        Simulation time, s.
    acc : ndarray, shape (n_steps + n_tail,)
        Mid-span acceleration, m/s^2, up positive.

    Notes
    -----
    Re-runs the modal Newmark recursion (:func:`vbisi.simulate.bridge_modal_response`) on the
    simulation's contact forces, continued with zero force and the axles moved on past the
    bridge: the same recursion as the simulation, so its displacements equal
    ``result.q`` and its accelerations are Newmark-consistent.
    """
    from vbisi.simulate import bridge_modal_response

    t = np.asarray(result.t, dtype=float)
    dt = float(t[1] - t[0])
    n_tail = max(0, round(tail_s / dt))
    x = np.asarray(result.x_axles, dtype=float)
    V = np.asarray(result.V, dtype=float)
    if n_tail:
        speed = (x[-1] - x[-2]) / dt
        k = np.arange(1, n_tail + 1)[:, None]
        x_tail = x[-1] + np.maximum(speed, 1.0) * dt * k
        x_tail = np.maximum(x_tail, result.modes.length + 1.0)  # off the bridge: no load
        x = np.vstack([x, x_tail])
        V = np.vstack([V, np.zeros((n_tail, V.shape[1]))])
    q, _ = bridge_modal_response(result.modes, x, V, dt)
    phi_mid = result.modes.at(np.array([result.modes.length / 2]))[0]
    t_all = t[0] + dt * np.arange(x.shape[0])
    return t_all, q.a @ phi_mid
