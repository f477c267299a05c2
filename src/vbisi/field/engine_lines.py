"""Engine lines: narrow-band sinusoids measured where the vehicle stands still, and removed.

A running engine puts narrow lines into every sensor (at the firing frequency, and a vehicle
whose engine mount resonates near the axle hop puts one there). While driving, a line at the
axle-hop frequency cannot be told from the axle's own response, and a notch removes the
signal with it. At standstill the engine idles and the lines are alone with the sensor noise:
there their frequencies, amplitudes and phases are measured to a small fraction of a bin
(least squares, frequencies refined jointly by variable projection), and the sinusoids are
extrapolated over the record and subtracted.

This assumes the lines stay coherent (same frequency, amplitude and phase drift-free) from
the stationary segment through the crossing, as for an engine held at a constant speed (an
idling engine with a governor, a generator set); a line whose frequency follows the engine
speed while driving is not removed by this and should be notched (``notch_hz``) or left in.
The extrapolation error of the phase grows as ``2 pi df (t - t_stationary)``; the frequency
error ``df`` is reported (its Cramer-Rao bound from the fit).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.optimize
import scipy.signal


@dataclass(frozen=True)
class Lines:
    """Sinusoids fitted in a segment.

    Attributes
    ----------
    hz : ndarray, shape (k,)
        Frequencies, Hz.
    hz_sigma : ndarray, shape (k,)
        Standard error of each frequency from the fit, Hz.
    coef : ndarray, shape (k, n_series, 2)
        ``a, b`` of ``a cos(w (t - t_ref)) + b sin(w (t - t_ref))`` per series.
    t_ref : float
        Reference time, s (the segment's centre).
    noise : ndarray, shape (n_series,)
        RMS of each series' residual in the segment.
    """

    hz: np.ndarray
    hz_sigma: np.ndarray
    coef: np.ndarray
    t_ref: float
    noise: np.ndarray

    def amplitude(self) -> np.ndarray:
        """Amplitude per line and series, shape (k, n_series)."""
        return np.hypot(self.coef[..., 0], self.coef[..., 1])

    def evaluate(self, t: np.ndarray) -> np.ndarray:
        """The lines' sum at times ``t`` (s) for every series, shape (n, n_series)."""
        tc = np.asarray(t, dtype=float) - self.t_ref
        out = np.zeros((tc.size, self.coef.shape[1]))
        for k, f in enumerate(self.hz):
            w = 2 * np.pi * f * tc
            out += np.outer(np.cos(w), self.coef[k, :, 0]) + np.outer(np.sin(w), self.coef[k, :, 1])
        return out


def _basis(t: np.ndarray, hz: np.ndarray) -> np.ndarray:
    w = 2 * np.pi * np.asarray(hz)[None, :] * t[:, None]
    return np.concatenate([np.cos(w), np.sin(w)], axis=1)


def _project(t, y, hz):
    """Least-squares coefficients and residual of ``y`` (n, m) on the lines ``hz``."""
    A = _basis(t, hz)
    c, *_ = np.linalg.lstsq(A, y, rcond=None)
    return c, y - A @ c


def fit_lines(
    t: np.ndarray,
    y: np.ndarray,
    *,
    band: tuple[float, float],
    max_lines: int = 4,
    threshold: float = 10.0,
) -> Lines:
    """Find and fit the narrow lines common to the series of a quiet segment.

    Parameters
    ----------
    t : ndarray, shape (n,)
        Uniform sample times, s.
    y : ndarray, shape (n, m)
        The series (e.g. the three level-frame axes of every sensor), m/s^2.
    band : (float, float)
        Search band, Hz (keep it inside every series' own band: a resampled channel has no
        noise floor above its anti-alias cut-off).
    max_lines : int
    threshold : float
        A peak counts when its power, summed over the series each in units of its median
        periodogram level, exceeds ``threshold`` times that sum's noise mean (``m / ln 2``).

    Returns
    -------
    Lines
        Possibly with no line.
    """
    t = np.asarray(t, dtype=float)
    y = np.asarray(y, dtype=float)
    y = y - y.mean(axis=0)
    n, m = y.shape
    t_ref = float(0.5 * (t[0] + t[-1]))
    tc = t - t_ref
    fs = 1.0 / float(t[1] - t[0])
    pad = 8 * int(2 ** np.ceil(np.log2(n)))
    f = np.fft.rfftfreq(pad, 1 / fs)
    inband = (f >= band[0]) & (f <= band[1])
    win = np.hanning(n)[:, None]
    hz: list[float] = []
    resid = y
    while len(hz) < max_lines:
        p = np.abs(np.fft.rfft(resid * win, n=pad, axis=0)) ** 2
        level = np.median(p[inband], axis=0)
        stat = np.sum(p / np.maximum(level, 1e-300), axis=1) * np.log(2) / m
        stat[~inband] = 0.0
        k = int(np.argmax(stat))
        if stat[k] < threshold:
            break
        hz.append(float(f[k]))
        hz = list(_refine(tc, y, np.array(hz), fs / n))
        _, resid = _project(tc, y, np.array(hz))
    hz_arr = np.array(hz, dtype=float)
    if hz_arr.size == 0:
        return Lines(hz_arr, hz_arr.copy(), np.zeros((0, m, 2)), t_ref, np.std(y, axis=0))
    c, resid = _project(tc, y, hz_arr)
    k = hz_arr.size
    coef = np.stack([c[:k].T, c[k:].T], axis=-1)  # (m, k, 2) -> below (k, m, 2)
    coef = np.transpose(coef, (1, 0, 2))
    noise = np.sqrt(np.mean(resid**2, axis=0))
    T = float(t[-1] - t[0])
    amp2 = np.hypot(coef[..., 0], coef[..., 1]) ** 2  # (k, m)
    # Cramer-Rao bound of a real sinusoid's angular frequency in white noise of one-sided
    # density N0: var(w) = 12 N0 / (A^2 T^3) per series (24 sigma^2 / (A^2 n T^2) with sigma^2
    # = N0 fs / 2 per sample), combined over the series. N0 is read at the line from the
    # residual's spectrum, not from its variance: a series resampled from a slower sensor has
    # its noise in a narrower band, denser there than its variance over n samples says.
    density = _density_at(resid, fs, hz_arr)  # (k, m)
    info = np.sum(amp2 / np.maximum(density, 1e-300), axis=1) * T**3 / 12.0
    sigma = 1.0 / (2 * np.pi * np.sqrt(np.maximum(info, 1e-300)))
    return Lines(hz_arr, sigma, coef, t_ref, noise)


DENSITY_BAND_HZ = 2.0
"""Half-width of the band about a line in which :func:`fit_lines` reads the noise density."""


def _density_at(resid: np.ndarray, fs: float, hz: np.ndarray) -> np.ndarray:
    """One-sided noise density (units^2 / Hz) of each series of ``resid`` about each line,
    shape (len(hz), m): the mean Welch level within :data:`DENSITY_BAND_HZ` of the line, the
    line's own bins (a Hann window's main lobe) left out."""
    n = resid.shape[0]
    nperseg = int(min(n, max(256, 2 ** int(np.floor(np.log2(n / 4))))))
    f, P = scipy.signal.welch(resid, fs=fs, nperseg=nperseg, axis=0)
    width = 2.0 * fs / nperseg  # a Hann window's main lobe, either side
    out = np.empty((hz.size, resid.shape[1]))
    for k, f0 in enumerate(hz):
        sel = (np.abs(f - f0) <= DENSITY_BAND_HZ) & (np.abs(f - f0) > width)
        if sel.sum() < 3:  # pragma: no cover - a segment shorter than a few windows
            sel = np.abs(f - f0) <= max(DENSITY_BAND_HZ, 4 * width)
        out[k] = np.mean(P[sel], axis=0)
    return out


def _refine(tc, y, hz, bin_hz):
    """Joint least-squares refinement of the frequencies (variable projection)."""

    def res(h):
        return _project(tc, y, h)[1].ravel()

    lo, hi = hz - 1.5 * bin_hz, hz + 1.5 * bin_hz
    sol = scipy.optimize.least_squares(res, hz, bounds=(lo, hi), x_scale=bin_hz, xtol=1e-12, ftol=1e-12)
    return np.sort(sol.x)
