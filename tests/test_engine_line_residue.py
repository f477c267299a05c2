"""Field-like crossings: what preprocessing leaves of the engine lines, and what identify removes.

Raw sessions of the independent generator's tyre-damped truck (:mod:`vbisi.synth.independent`,
:func:`vbisi.synth.independent_raw.synthesize_session`: tilted tri-axial sensors at 200 / 250 /
500 / 500 Hz, white noise, a 13 Hz engine line and one at the axle hop while the truck stands
and drives, GPS with its own errors) are preprocessed as a user's would be. At the true
parameters and the generator's true positions, the residual's 1-2 cycles/m band (the lines at
7-10 m/s) is compared with noise draws through the same objective, pooled over the crossings,
three ways: the lines subtracted as preprocessing fits them (the default), their residue then
fitted out by the objective (``lines_hz``, what ``[method] engine_lines = "auto"`` does), and
the synthesis' own lines subtracted (the truth: what no estimate of the lines can beat).
"""

from __future__ import annotations

import dataclasses
import functools

import numpy as np

from _tyre_cases import BEAM, DAMPED, raw_session, true_positions
from vbisi.inverse.objective import Measurement, Objective
from vbisi.model.params import Known, pack

ROLES = ("body_front", "body_rear", "axle_front", "axle_rear")

LINE_BAND = (1.0, 2.0)
"""cycles/m: 7-10 Hz (the axle-hop line, 9.3 Hz here) to 13 Hz (the engine's) at 7-10 m/s."""


@functools.cache
def crossings(n: int = 4):
    """``n`` crossings: per crossing the preprocessed run with the lines subtracted (``on``), the
    run without (``off``), the lines' frequencies found, the synthesis' truth."""
    from vbisi.field import preprocess

    out = []
    for k in range(n):
        raw, truth = raw_session(27, k)
        on = preprocess(raw, dataclasses.replace(raw.options, axle_delay=False))
        off = preprocess(raw, dataclasses.replace(raw.options, axle_delay=False, engine_lines=False))
        hz = tuple(line["hz"] for line in on.engine_lines)
        out.append((on.runs[0], off.runs[0], hz, truth))
    return out


def _true_lines(run, truth) -> np.ndarray:
    """The synthesis' engine lines in each sensor's vertical, on the run's samples, (n, 4)."""
    tau = run.t_start + run.t
    out = np.zeros((run.t.size, 4))
    for j, role in enumerate(ROLES):
        for line in truth["sensors"][role]["engine_lines"]:
            out[:, j] += line["amplitude"] * np.sin(2 * np.pi * line["hz"] * tau + line["phase_rad"])
    return out


def _band_energy(r: np.ndarray, step: float) -> np.ndarray:
    k = np.fft.rfftfreq(r.shape[-1], step)
    sel = (k > LINE_BAND[0]) & (k <= LINE_BAND[1])
    return np.sum(np.abs(np.fft.rfft(r, axis=-1)[..., sel]) ** 2, axis=-1)


def test_identify_removes_what_preprocessing_leaves_of_the_engine_lines():
    known, truth_theta = Known.from_truth(DAMPED, BEAM), pack(DAMPED, BEAM)
    pooled = {"fitted": [0.0, 0.0], "fitted out": [0.0, 0.0], "true lines": [0.0, 0.0]}
    for on, off, hz, truth in crossings():
        assert len(hz) == 2 and min(abs(f - 13.0) for f in hz) < 0.01  # both lines found
        x = true_positions(on, truth)
        sensors = [truth["sensors"][r] for r in ROLES]
        rates = [s["rate_hz"] for s in sensors]
        sigma = [s["noise_rms"] for s in sensors]
        noise_rms = np.asarray(sigma) * np.sqrt(1000.0 / np.asarray(rates))  # white at the record's rate
        draws = np.random.default_rng(1).standard_normal((32, *on.acc.shape)) * noise_rms
        cases = {
            "fitted": (on.acc, ()),
            "fitted out": (on.acc, hz),
            "true lines": (off.acc - _true_lines(off, truth), ()),
        }
        for name, (acc, lines) in cases.items():
            obj = Objective(Measurement(on.t, x, acc), known, lines_hz=lines)
            step = obj.grid[1] - obj.grid[0]
            pooled[name][0] += float(_band_energy(obj.residual(truth_theta), step))
            pooled[name][1] += float(np.mean(_band_energy(obj.noise_residuals(truth_theta, draws), step)))
    ratio = {k: v[0] / v[1] for k, v in pooled.items()}
    # what the lines' estimate leaves is seen (measured here 2.27, the true lines 1.45, fitted
    # out 1.45; on the campaigns' two trucks over 6 crossings each 2.15 and 2.18, 1.14 and 1.02,
    # 1.17 and 0.98; what the true lines leave above 1 is not theirs)
    assert ratio["fitted"] > ratio["true lines"] + 0.3, ratio
    # fitted out, the band is where the true lines leave it
    assert abs(ratio["fitted out"] - ratio["true lines"]) < 0.25 * (ratio["fitted"] - ratio["true lines"]), (
        ratio
    )
