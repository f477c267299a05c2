"""Clocks and resampling: the common clock of a session's sensors, anti-aliased spline
resampling onto it, and small helpers on sampled series (rolling standard deviation, runs).
"""

from __future__ import annotations

import math

import numpy as np
import scipy.signal
import scipy.sparse
import scipy.sparse.linalg
from scipy.interpolate import make_interp_spline

from vbisi.errors import InputError
from vbisi.field.logs import SensorLog

MAX_RECORD_SAMPLES = 20_000_000
"""Most samples of a session's common clock (5.5 h at 1 kHz): its twelve resampled channels
take 8 bytes a sample each (1.9 GB at the limit), and the smoothing steps several times that."""

# ---------------------------------------------------------------------------------------------
# Clocks and resampling
# ---------------------------------------------------------------------------------------------


def common_clock(logs: list[SensorLog], rate: float) -> np.ndarray:
    """The common clock over the span every sensor covers.

    Parameters
    ----------
    logs : list of SensorLog
    rate : float
        Hz.

    Returns
    -------
    ndarray, shape (m,)
        ``k / rate`` for every integer ``k`` inside the common span, s.
    """
    lo = max(float(log.t[0]) for log in logs)
    hi = min(float(log.t[-1]) for log in logs)
    if hi - lo < 10.0 / rate:
        spans = ", ".join(f"{log.source or '?'} {log.t[0]:.3f}..{log.t[-1]:.3f} s" for log in logs)
        raise InputError(f"the sensors' records do not overlap in time ({spans})", field="t")
    k0, k1 = math.ceil(lo * rate - 1e-9), math.floor(hi * rate + 1e-9)
    if k1 - k0 + 1 > MAX_RECORD_SAMPLES:
        raise InputError(
            f"the sensors' common record ({lo:.3f}..{hi:.3f} s) would be {k1 - k0 + 1:.3g} samples at "
            f"{rate:g} Hz, more than {MAX_RECORD_SAMPLES:.3g}: cut the session or lower [preprocess] rate",
            field="t",
        )
    return np.arange(k0, k1 + 1) / rate


def resample(
    t: np.ndarray,
    values: np.ndarray,
    t_new: np.ndarray,
    *,
    rate: float | None = None,
    lowpass_hz: float | None = None,
) -> np.ndarray:
    """Anti-alias filter and resample a signal onto another clock.

    Parameters
    ----------
    t : ndarray, shape (n,)
        Sample times, s (strictly increasing, about uniform).
    values : ndarray, shape (n, ...)
        Signal, time on axis 0.
    t_new : ndarray, shape (m,)
        New sample times, s, inside ``[t[0], t[-1]]``.
    rate : float, optional
        Sample rate of ``t_new``, Hz; when it is below the source's, a zero-phase Butterworth
        low-pass (order 8, forward-backward) at ``0.4 rate`` is applied first.
    lowpass_hz : float, optional
        Extra low-pass cut-off, Hz.

    Returns
    -------
    ndarray, shape (m, ...)

    Notes
    -----
    Interpolation is by a cubic interpolating spline (error ~ (2 pi f / fs)^4 / 384 of the
    amplitude at frequency f: 1e-4 for 13 Hz sampled at 200 Hz).
    """
    t = np.asarray(t, dtype=float)
    x = np.asarray(values, dtype=float)
    fs = 1.0 / float(np.median(np.diff(t)))
    cutoffs = []
    if rate is not None and rate < fs:
        cutoffs.append(0.4 * rate)
    if lowpass_hz is not None and lowpass_hz < 0.5 * fs:
        cutoffs.append(lowpass_hz)
    if cutoffs:
        sos = scipy.signal.butter(8, min(cutoffs), fs=fs, output="sos")
        x = scipy.signal.sosfiltfilt(sos, x, axis=0)
    spline = make_interp_spline(t, x, k=3, axis=0)
    return np.asarray(spline(np.clip(t_new, t[0], t[-1])))


def rolling_std(x: np.ndarray, n: int) -> np.ndarray:
    """Centred rolling standard deviation over ``n`` samples (shorter at the ends).

    Parameters
    ----------
    x : ndarray, shape (m,)
        Samples (their median is removed first, for the cumulative sums' precision).
    n : int
        Window length, samples; the window of sample ``i`` starts at ``i - n // 2``, clipped to
        the record.

    Returns
    -------
    ndarray, shape (m,)
        The population standard deviation of each window.
    """
    x = np.asarray(x, dtype=float)
    x = x - np.median(x)
    m = x.size
    c1 = np.concatenate([[0.0], np.cumsum(x)])
    c2 = np.concatenate([[0.0], np.cumsum(x * x)])
    i = np.arange(m)
    lo = np.clip(i - n // 2, 0, m)
    hi = np.clip(lo + n, 0, m)
    cnt = np.maximum(hi - lo, 1)
    mean = (c1[hi] - c1[lo]) / cnt
    var = (c2[hi] - c2[lo]) / cnt - mean * mean
    return np.sqrt(np.maximum(var, 0.0))


def mask_runs(mask: np.ndarray) -> list[tuple[int, int]]:
    """Half-open index ranges ``[a, b)`` where ``mask`` is true.

    Parameters
    ----------
    mask : array_like of bool, shape (m,)

    Returns
    -------
    list of (int, int)
        Each maximal stretch of true samples as ``(first, one past last)``, in order.
    """
    m = np.concatenate([[False], np.asarray(mask, dtype=bool), [False]])
    d = np.diff(m.astype(np.int8))
    return list(zip(np.flatnonzero(d == 1).tolist(), np.flatnonzero(d == -1).tolist(), strict=True))
