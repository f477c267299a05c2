"""Measurement noise: its level, and how it propagates into the road residual R1 - R2.

The residual is linear in the measured accelerations for fixed parameters, so the part of it
caused by white acceleration noise ``n`` is exactly ``residual(theta)`` of an objective built
on ``n`` alone with gravity off (:func:`propagated_noise`). That part is far from white: it is
dominated by the double-integrated axle noise, whose spectrum falls like k^-4, so a sum of
squares of ~4,000 grid values carries only a few dozen effective degrees of freedom. Treating it
as white overweights the data by two to three orders of magnitude (docs/method.md, "What is known
about noise"); :class:`NoiseModel` carries the scale that makes ``J / s2`` behave like a
chi-square with ``n_eff`` degrees of freedom.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.signal

from vbisi._blas import single_threaded
from vbisi.errors import InputError


def estimate_noise_rms(acc: np.ndarray, dt: float, band_hz: tuple[float, float] | None = None) -> np.ndarray:
    """White-noise standard deviation of each channel from its high-frequency spectrum.

    A vehicle's response has almost no energy far above its axle-hop and the road's
    wavenumbers times speed, so the Welch PSD level there is the sensor noise floor; white
    noise of standard deviation sigma has a one-sided PSD of ``2 sigma^2 dt``.

    Parameters
    ----------
    acc : ndarray, shape (n_steps, n_channels)
        Accelerations, m/s^2.
    dt : float
        Sample interval, s.
    band_hz : (float, float), optional
        Frequency band of the estimate; default 30-90 % of the Nyquist frequency.

    Returns
    -------
    ndarray, shape (n_channels,)
        Noise standard deviation, m/s^2 (an upper bound where the band holds real signal).
    """
    acc = np.asarray(acc, dtype=float)
    fs = 1.0 / dt
    lo, hi = (0.3 * fs / 2, 0.9 * fs / 2) if band_hz is None else band_hz
    if not 0 < lo < hi <= fs / 2:
        raise InputError(f"noise band must lie in (0, {fs / 2:g}] Hz, got {lo:g}-{hi:g}", field="noise_band")
    f, P = scipy.signal.welch(acc, fs=fs, nperseg=min(1024, acc.shape[0]), axis=0)
    sel = (f >= lo) & (f <= hi)
    if sel.sum() < 2:
        raise InputError("too few spectral lines in the noise band", field="noise_band")
    return np.sqrt(np.median(P[sel], axis=0) * fs / 2)


@dataclass(frozen=True)
class NoiseModel:
    """The propagated noise in the filtered residual.

    Attributes
    ----------
    noise_rms : ndarray, shape (4,)
        Acceleration noise standard deviations used, m/s^2.
    expected_J : float
        Expected sum of squares of the noise part of the residual, E[e'e] = tr(Sigma).
    n_eff : float
        Effective degrees of freedom, tr(Sigma)^2 / tr(Sigma^2) (from the averaged
        periodogram of the samples: a stationary approximation).
    samples : int
        Monte-Carlo samples used.
    """

    noise_rms: np.ndarray
    expected_J: float
    n_eff: float
    samples: int

    @property
    def s2(self) -> float:
        """Variance scale: ``J / s2`` has expectation ``n_eff`` at the truth."""
        return self.expected_J / self.n_eff if self.n_eff > 0 else 0.0


@single_threaded
def propagated_noise(
    objective, theta: np.ndarray, noise_rms: np.ndarray, rng: np.random.Generator, samples: int = 16
) -> NoiseModel:
    """Monte-Carlo propagation of white acceleration noise into ``objective``'s residual.

    Parameters
    ----------
    objective : Objective
        The objective of the measured crossing.
    theta : ndarray
        Parameters at which to propagate (the prior, or the current estimate).
    noise_rms : ndarray, shape (4,)
        Acceleration noise standard deviations, m/s^2.
    rng : numpy.random.Generator
    samples : int
        Number of noise realisations.
    """
    noise_rms = np.broadcast_to(np.asarray(noise_rms, dtype=float), (4,)).copy()
    if np.all(noise_rms == 0):
        return NoiseModel(noise_rms, 0.0, 0.0, 0)
    m = objective.measurement
    # One draw of all realisations: the same numbers as one draw per realisation.
    E = objective.noise_residuals(theta, rng.standard_normal((samples, *m.acc.shape)) * noise_rms)
    expected = float(np.mean(np.sum(E**2, axis=1)))
    S = np.mean(np.abs(np.fft.rfft(E, axis=1)) ** 2, axis=0)
    n_eff = float(S.sum() ** 2 / np.sum(S**2))
    return NoiseModel(noise_rms, expected, n_eff, samples)
