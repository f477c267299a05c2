"""The fit check's null on data vbisi did not make: field-like noise against the noise draws.

Twelve raw sessions of the independent generator's tyre-damped truck
(:mod:`vbisi.synth.independent`, :func:`vbisi.synth.independent_raw.synthesize_session`: tilted
tri-axial sensors at 200 / 250 / 500 / 500 Hz with white noise at those rates, a 13 Hz engine
line and one at the axle hop, bias, horizontal vibration) are preprocessed as a user's would be.
At the true parameters and the generator's true positions, each crossing's residual is what the
noise (and what preprocessing leaves of the lines) makes of it. ``vbisi identify`` models that as
white noise at the record's rate with the levels ``run.json`` states (``record_rate_value``, read
in the stationary segment), propagated through the same objective. In every octave of wavenumber
where the band-pass leaves noise, the residual's energy pooled over the crossings has to be what
the draws give, within the draws' own scatter of one pooled realisation. A wrong level (the
sensor-rate value without its rate factor: 1.9-2.3x here), noise that preprocessing colours, or
lines left in the record are each far outside it. (10-25 s.)
"""

from __future__ import annotations

import dataclasses

import numpy as np

from _tyre_cases import BEAM, DAMPED, raw_session, true_positions
from vbisi.field.logs import ROLES
from vbisi.inverse.objective import Measurement, Objective
from vbisi.model.params import CHANNELS, Known, pack

BANDS = ((0.25, 0.5), (0.5, 1.0), (1.0, 2.0), (2.0, 4.0))
"""cycles/m: the octaves that hold the noise's degrees of freedom here (above 4 cycles/m a pooled
realisation has about 6, too few to test anything)."""
CROSSINGS = 12
DRAWS = 48
SIGMAS = 3.5
"""How many of the draws' own standard deviations a band may be off (4 bands, one realisation)."""


def _band_energies(r: np.ndarray, step: float) -> np.ndarray:
    k = np.fft.rfftfreq(r.shape[-1], step)
    F = np.abs(np.fft.rfft(r, axis=-1)) ** 2
    return np.stack([F[..., (k > a) & (k <= b)].sum(axis=-1) for a, b in BANDS], axis=-1)


def test_field_like_residual_at_the_truth_is_the_propagated_noise():
    from vbisi.field import preprocess
    from vbisi.io.sessions import run_sidecar

    known, theta = Known.from_truth(DAMPED, BEAM), pack(DAMPED, BEAM)
    data, draws = 0.0, 0.0
    for k in range(CROSSINGS):
        raw, truth = raw_session(28, k)  # (test_engine_line_residue's crossings are series 27)
        pre = preprocess(raw, dataclasses.replace(raw.options, axle_delay=False))
        run = pre.runs[0]
        side = run_sidecar(pre, run)
        rms = np.array([side["noise_rms"][ch]["record_rate_value"] for ch in CHANNELS])
        read = np.array([side["noise_rms"][ch]["value"] for ch in CHANNELS])
        made = np.array([truth["sensors"][role]["noise_rms"] for role in ROLES])
        assert np.all(np.abs(read / made - 1.0) < 0.1), (read, made)  # the stationary segment's reading
        obj = Objective(Measurement(run.t, true_positions(run, truth), run.acc), known,
                        lines_hz=tuple(side["engine_lines_hz"]))  # fmt: skip
        step = obj.grid[1] - obj.grid[0]
        white = np.random.default_rng([29, k]).standard_normal((DRAWS, *run.acc.shape)) * rms
        data = data + _band_energies(obj.residual(theta), step)
        draws = draws + _band_energies(obj.noise_residuals(theta, white), step)
    mean = draws.mean(axis=0)
    ratio, scatter = data / mean, (draws / mean).std(axis=0)
    # measured: 1.12 / 0.93 / 0.96 / 0.94, one pooled draw's scatter 0.08-0.13; with the
    # sensor-rate levels (no rate factor) 2.25 / 1.89 / 2.01 / 1.92
    assert np.all(np.abs(ratio - 1.0) < SIGMAS * scatter), (ratio, scatter)
    assert np.all(scatter < 0.2), scatter  # enough degrees of freedom for the test to mean something
