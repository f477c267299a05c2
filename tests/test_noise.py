"""Noise level estimation and the propagated-noise model of the residual."""

from __future__ import annotations

import numpy as np
import pytest

from vbisi.errors import InputError
from vbisi.inverse.noise import estimate_noise_rms, propagated_noise
from vbisi.inverse.objective import Measurement, Objective


@pytest.mark.parametrize("level", [0.01, 0.05])
def test_noise_level_recovered_from_the_spectrum(paper_case, level):
    res = paper_case.crossing.result
    rng = np.random.default_rng(2)
    std = level * res.zdd.std(axis=0)
    acc = res.zdd + rng.standard_normal(res.zdd.shape) * std
    est = estimate_noise_rms(acc, 1e-3)
    # Welch's median over ~180 lines: a few per cent scatter (and the median of a chi-square
    # with 2*8 degrees of freedom sits ~4 % below its mean).
    assert np.all(np.abs(est / std - 1) < 0.1)


def test_noise_free_floor_is_tiny(paper_case):
    res = paper_case.crossing.result
    est = estimate_noise_rms(res.zdd, 1e-3)
    assert np.all(est < 1e-3 * res.zdd.std(axis=0))
    with pytest.raises(InputError, match="noise band"):
        estimate_noise_rms(res.zdd, 1e-3, band_hz=(100, 900))


def test_propagated_noise_predicts_J_at_the_truth(paper_case):
    # J at the truth on noisy data is the noise part alone (the residual is linear in the
    # data): its mean over realisations must match the model's expectation.
    c = paper_case
    res = c.crossing.result
    std = 0.05 * res.zdd.std(axis=0)
    base = Objective(c.measurement, c.known, highpass_hz=2.0, lowpass_per_m=3.0)
    model = propagated_noise(base, c.truth, std, np.random.default_rng(0), samples=16)
    rng = np.random.default_rng(9)
    Js = []
    for _ in range(12):
        acc = res.zdd + rng.standard_normal(res.zdd.shape) * std
        obj = Objective(Measurement(res.t, res.x_axles, acc), c.known, highpass_hz=2.0, lowpass_per_m=3.0)
        Js.append(obj(c.truth))
    Js = np.array(Js)
    assert np.mean(Js) == pytest.approx(model.expected_J, rel=0.35)
    # Few effective degrees of freedom (the k^-4 spectrum), far fewer than grid points; and
    # the spread of J across realisations matches a chi-square with n_eff degrees of freedom.
    assert 5 < model.n_eff < 0.1 * base.grid.size
    cv = np.std(Js) / np.mean(Js)
    assert cv == pytest.approx(np.sqrt(2 / model.n_eff), rel=0.6)


def test_zero_noise_model(paper_case):
    c = paper_case
    obj = Objective(c.measurement, c.known)
    m = propagated_noise(obj, c.truth, np.zeros(4), np.random.default_rng(0))
    assert m.n_eff == 0 and m.s2 == 0


@pytest.mark.parametrize("input_method", ["direct", "kalman"])
def test_noise_residuals_are_those_of_noise_only_data(paper_case, input_method):
    """Batched noise propagation = a new objective on each noise realisation (no gravity)."""
    c = paper_case
    kw = dict(highpass_hz=2.0, lowpass_per_m=3.0)
    if input_method == "kalman":
        from vbisi.inverse.objective import KalmanOptions

        kw.update(input="kalman", kalman=KalmanOptions(adaptive=False))
    obj = Objective(c.measurement, c.known, **kw)
    theta = c.truth * 1.03
    noise = np.random.default_rng(4).standard_normal((3, *c.measurement.acc.shape)) * 0.05
    got = obj.noise_residuals(theta, noise)
    plain = Objective(c.measurement, c.known, backend="numpy", **kw)
    for k in range(3):
        ref = plain.with_accelerations(noise[k], gravity=0.0).residual(theta)
        assert np.abs(got[k] - ref).max() <= 1e-9 * np.abs(ref).max()
    with pytest.raises(InputError, match="noise"):
        obj.noise_residuals(theta, noise[0])


def test_one_draw_of_all_realisations_is_one_draw_each():
    """propagated_noise draws all realisations at once: the numbers of one draw each."""
    a = np.random.default_rng(9).standard_normal((4, 50, 4))
    rng = np.random.default_rng(9)
    b = np.array([rng.standard_normal((50, 4)) for _ in range(4)])
    assert np.array_equal(a, b)
