"""The engine lines' frequency and its standard error (vbisi.field.engine_lines).

The standard error ``hz_sigma`` is the Cramer-Rao bound of a real sinusoid's frequency in white
noise, ``var(w) = 12 N0 / (A^2 T^3)`` with ``N0`` the one-sided noise density at the line. Held
here against the errors themselves: a 13 Hz line in white noise sampled at a sensor's rate and
resampled onto a 1 kHz clock as preprocessing does (:func:`vbisi.field.clock.resample`); over
60 draws per rate the errors over their ``hz_sigma`` have an RMS near 1. (With the bound read
from the residual's variance over its n samples and 12 for 24, the RMS was 1.7 at 1 kHz, 2.0 at
500 Hz and 3.2 at 200 Hz: a 200 Hz sensor's noise on a 1 kHz record is five times as dense at
the line as its variance over the record's samples says.)
"""

from __future__ import annotations

import numpy as np
import pytest

from vbisi.field.clock import resample
from vbisi.field.engine_lines import fit_lines


@pytest.mark.parametrize("rate", [1000.0, 500.0, 200.0])
def test_a_lines_frequency_error_is_its_standard_error(rate):
    rng = np.random.default_rng(int(rate))
    t = np.arange(0.01, 7.19, 1e-3)
    z = []
    for _ in range(60):
        ts = np.arange(0.0, 7.2, 1.0 / rate) + rng.uniform(0.0, 1.0 / rate)
        f0 = 13.0 + rng.uniform(-0.3, 0.3)
        line = 0.06 * np.sin(2 * np.pi * f0 * ts + rng.uniform(0.0, 2 * np.pi))
        y = line + 0.05 * rng.standard_normal(ts.size)
        yr = np.asarray(resample(ts, y[:, None], t, rate=1000.0)).reshape(t.size, -1)
        lines = fit_lines(t, yr, band=(1.0, 0.4 * rate))
        assert lines.hz.size >= 1
        j = int(np.argmin(np.abs(lines.hz - f0)))
        z.append((lines.hz[j] - f0) / lines.hz_sigma[j])
    rms = float(np.sqrt(np.mean(np.square(z))))
    assert 0.75 < rms < 1.3, rms  # 60 draws: the RMS's own sd is ~0.09
