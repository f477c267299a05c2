"""Simulate -> identify round trips, optimizers, MAP estimate and its uncertainty."""

from __future__ import annotations

import numpy as np
import pytest

from vbisi.errors import InputError
from vbisi.experiments.sweep import PRIOR_SIGMA
from vbisi.inverse.identifiability import identifiability
from vbisi.inverse.identify import identify
from vbisi.inverse.objective import Measurement, Objective


@pytest.mark.parametrize("seed", [0, 1])
def test_noise_free_round_trip_recovers_all_19_parameters(paper_case, seed):
    # Issue acceptance: +-0.5 % for every parameter (the paper reached +-6 %), start at
    # truth x U(0.8, 1.2); the road within 1 % RMS and the first frequency within 0.5 %.
    c = paper_case
    obj = Objective(c.measurement, c.known)
    r = identify(obj, c.truth, rng=seed, prior_sigma=None, noise_rms=None)
    assert np.max(np.abs(r.x / c.truth - 1)) < 5e-3
    from vbisi.experiments.validate import true_road_on_grid
    from vbisi.model.bridge import natural_frequencies

    f1 = natural_frequencies(c.crossing.scenario.beam, 1)[0]
    assert abs(r.frequencies_hz[0] / f1 - 1) < 5e-3
    res = c.crossing.result
    r_true = true_road_on_grid(obj, res.x_axles[:, 0], res.r[:, 0])
    assert np.sqrt(np.mean((r.road.R1 - r_true) ** 2)) < 0.01 * np.sqrt(np.mean(r_true**2))
    assert r.success and r.nfev <= 20000
    assert r.params["ms"] == pytest.approx(c.known.M - r.x[5] - r.x[6])


@pytest.mark.slow
def test_noise_free_round_trip_ten_seeds_default_method(paper_case):
    c = paper_case
    obj = Objective(c.measurement, c.known, highpass_hz=2.0, lowpass_per_m=3.0)
    ok = 0
    for seed in range(10):
        r = identify(obj, c.truth, rng=seed, prior_sigma=0.12, noise_rms="auto")
        ok += np.max(np.abs(r.x / c.truth - 1)) < 5e-3
    assert ok >= 9


def test_default_map_estimate_keeps_noise_free_accuracy(paper_case):
    # With the default band and a prior, noise-free data still dominate: the estimate is not
    # pulled towards a prior that is 10 % off.
    c = paper_case
    obj = Objective(c.measurement, c.known, highpass_hz=2.0, lowpass_per_m=3.0)
    prior = c.truth * 1.1
    prior[0] = c.truth[0] * 0.95
    r = identify(obj, prior, rng=3, prior_sigma=0.12, noise_rms="auto")
    assert np.max(np.abs(r.x / c.truth - 1)) < 5e-3


def test_nelder_mead_respects_its_budget_and_improves(paper_case):
    c = paper_case
    obj = Objective(c.measurement, c.known)
    r = identify(obj, c.truth, optimizer="nelder-mead", rng=0, max_evaluations=300,
                 prior_sigma=None, noise_rms=None)  # fmt: skip
    assert r.nfev <= 300 + 1
    assert r.fun < obj(r.start)


def test_multistart_keeps_the_best(paper_case):
    c = paper_case
    obj = Objective(c.measurement, c.known)
    r = identify(obj, c.truth, optimizer="multistart", starts=2, rng=0, max_evaluations=2000,
                 prior_sigma=None, noise_rms=None)  # fmt: skip
    funs = [s["fun"] for s in r.extra["starts"]]
    assert r.fun == pytest.approx(min(funs))
    assert len(funs) == 2


def test_bad_priors_and_options(paper_case):
    c = paper_case
    obj = Objective(c.measurement, c.known)
    bad = c.truth.copy()
    bad[0] = -1
    with pytest.raises(InputError, match="prior"):
        identify(obj, bad)
    with pytest.raises(InputError, match="optimizer"):
        identify(obj, c.truth, optimizer="simplex")
    with pytest.raises(InputError, match="prior_sigma"):
        identify(obj, c.truth, prior_sigma=-0.1)
    with pytest.raises(InputError, match="start_spread"):
        identify(obj, c.truth, start_spread=1.5)


def test_identifiability_names_the_weak_directions(paper_case):
    # docs/method.md: alpha vs beta (only the damping of the first mode matters) and the per-axle
    # scale are the weakest directions of the noise-free problem.
    c = paper_case
    d = identifiability(Objective(c.measurement, c.known), c.truth)
    weakest = d.directions[-1]
    assert set(np.argsort(-np.abs(weakest))[:2]) == {10, 11}  # alpha, beta
    assert d.singular_values[-1] / d.singular_values[0] < 1e-3
    assert "alpha" in d.describe(d.singular_values.size - 1)


def _noisy(case, level, seed):
    rng = np.random.default_rng(seed)
    res = case.crossing.result
    std = level * res.zdd.std(axis=0)
    acc = res.zdd + rng.standard_normal(res.zdd.shape) * std
    prior = case.truth * rng.uniform(0.8, 1.2, case.truth.size)
    return Measurement(res.t, res.x_axles, acc), prior, std, rng


def test_map_beats_the_prior_and_plain_least_squares_at_5_percent_noise(paper_case):
    c = paper_case
    meas, prior, std, rng = _noisy(c, 0.05, 11)
    obj = Objective(meas, c.known, highpass_hz=2.0, lowpass_per_m=3.0)
    r = identify(obj, prior, rng=rng, prior_sigma=PRIOR_SIGMA, noise_rms=std)
    err = np.median(np.abs(r.x / c.truth - 1))
    err_prior = np.median(np.abs(prior / c.truth - 1))
    assert err < err_prior
    assert err < 0.30  # the paper's best noisy row
    plain = identify(Objective(meas, c.known), prior, rng=0, prior_sigma=None, noise_rms=None,
                     max_evaluations=3000)  # fmt: skip
    assert np.median(np.abs(plain.x / c.truth - 1)) > err


@pytest.mark.slow
def test_uncertainty_is_calibrated_across_seeds(paper_case):
    # 95 % intervals should cover the truth about 95 % of the time. With 10 seeds x 19
    # parameters (correlated within a seed) we accept 85-100 %.
    c = paper_case
    inside = []
    for seed in range(10):
        meas, prior, std, rng = _noisy(c, 0.05, 100 + seed)
        obj = Objective(meas, c.known, highpass_hz=2.0, lowpass_per_m=3.0)
        r = identify(obj, prior, rng=rng, prior_sigma=PRIOR_SIGMA, noise_rms=std)
        for name, t in zip(r.names, c.truth, strict=True):
            lo, hi = r.uncertainty["parameters"][name]["ci95"]
            inside.append(lo <= t <= hi)
    assert 0.85 <= np.mean(inside) <= 1.0


def test_uncertainty_reported_and_sane(paper_case):
    c = paper_case
    meas, prior, std, rng = _noisy(c, 0.05, 5)
    obj = Objective(meas, c.known, highpass_hz=2.0, lowpass_per_m=3.0)
    r = identify(obj, prior, rng=rng, prior_sigma=PRIOR_SIGMA, noise_rms=std)
    u = r.uncertainty["parameters"]
    for name, v in zip(r.names, r.x, strict=True):
        lo, hi = u[name]["ci95"]
        assert lo < v < hi
        # Never wider than the prior alone, never absurdly narrow at 5 % noise.
        assert 1e-4 < u[name]["std_log"] <= PRIOR_SIGMA * 1.0001
    # The first frequency is among the best-determined quantities.
    assert r.uncertainty["f1_hz"]["std_log"] < 0.5 * PRIOR_SIGMA
