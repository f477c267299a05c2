"""The white-noise level that a one-sided power spectral density stands for.

A sensor's noise floor is read from a Welch PSD where the signal has died out: the median of
the PSD's lines in that band (robust to the odd line of signal) is the level ``P`` of white
noise, whose standard deviation at the record's rate ``fs`` is ``sqrt(P fs / 2)``
(Parseval for a one-sided PSD flat from 0 to the Nyquist frequency). Field preprocessing and the
identification's noise estimate both read floors this way, on their own bands.
"""

from __future__ import annotations

import numpy as np

__all__ = ["white_noise_rms"]


def white_noise_rms(psd: np.ndarray, fs: float) -> float:
    """Standard deviation of the white noise whose one-sided PSD is the median of ``psd``.

    Parameters
    ----------
    psd : ndarray
        One-sided PSD lines of the band that holds only noise, (unit)^2/Hz.
    fs : float
        The record's sampling rate, Hz.

    Returns
    -------
    float
        ``sqrt(median(psd) fs / 2)``, in the signal's unit.
    """
    return float(np.sqrt(np.median(psd) * fs / 2))
