"""Runs that share one prior, combined (:func:`vbisi.inverse.statistics.combine_posteriors`).

Against a linear-Gaussian toy whose joint posterior has a closed form: runs ``y_i = A_i x + e_i``
(``e_i ~ N(0, s^2 I)``) under one prior ``N(m0, C0)``. Each run's own posterior is
``P_i = P0 + A_i' A_i / s^2``, ``m_i = P_i^-1 (P0 m0 + A_i' y_i / s^2)``; the posterior of all the
data at once (stacking every ``A_i`` and ``y_i``) is ``P = P0 + sum A_i' A_i / s^2``,
``m = P^-1 (P0 m0 + sum A_i' y_i / s^2)``. The combination of the per-run posteriors must be it.
"""

from __future__ import annotations

import numpy as np
import pytest

from vbisi.inverse.statistics import combine_posteriors, run_statistics

N = 4
S = 0.3


def _prior(rng):
    L = rng.normal(size=(N, N)) * 0.3 + np.eye(N)
    C0 = L @ L.T  # correlated, as a structured prior (a common factor) would be
    return rng.normal(size=N), np.linalg.inv(C0), C0


def _toy(rng, designs, m0, P0, x):
    """Per-run posteriors and the stacked closed form."""
    means, covs, info, score = [], [], np.zeros((N, N)), np.zeros(N)
    for A in designs:
        y = A @ x + S * rng.normal(size=A.shape[0])
        Pi = P0 + A.T @ A / S**2
        means.append(np.linalg.solve(Pi, P0 @ m0 + A.T @ y / S**2))
        covs.append(np.linalg.inv(Pi))
        info += A.T @ A / S**2
        score += A.T @ y / S**2
    P = P0 + info
    return np.array(means), np.array(covs), np.linalg.solve(P, P0 @ m0 + score), np.linalg.inv(P)


def test_the_combination_is_the_posterior_of_all_the_data():
    rng = np.random.default_rng(1)
    m0, P0, _ = _prior(rng)
    x = rng.normal(size=N)
    designs = [rng.normal(size=(6, N)) for _ in range(5)]
    means, covs, m, C = _toy(rng, designs, m0, P0, x)
    c = combine_posteriors(means, covs, m0, P0)
    np.testing.assert_allclose(c.mean, m, rtol=0, atol=1e-10)
    np.testing.assert_allclose(c.covariance, C, rtol=1e-9, atol=1e-12)
    # the prior counts once: combining N copies of one run is not that run's posterior N times
    naive = np.linalg.inv(sum(np.linalg.inv(ci) for ci in covs))
    assert np.all(np.diag(naive) < np.diag(c.covariance))


def test_runs_that_see_part_of_the_parameters_or_nothing():
    rng = np.random.default_rng(2)
    m0, P0, C0 = _prior(rng)
    x = rng.normal(size=N)
    only_first = np.zeros((3, N))
    only_first[:, 0] = rng.normal(size=3)  # sees x[0] alone
    blind = np.zeros((2, N))  # taught nothing at all
    designs = [only_first, rng.normal(size=(2, N)) @ np.diag([1, 1, 0, 0]), blind]
    means, covs, m, C = _toy(rng, designs, m0, P0, x)
    c = combine_posteriors(means, covs, m0, P0)
    np.testing.assert_allclose(c.mean, m, atol=1e-10)
    np.testing.assert_allclose(c.covariance, C, rtol=1e-9, atol=1e-12)
    e = np.eye(N)
    q0 = c.quantity(e[0])
    assert q0["runs_informative"] == 2
    assert q0["std_log"] == pytest.approx(np.sqrt(C[0, 0]))
    assert q0["prior_std_log"] == pytest.approx(np.sqrt(C0[0, 0]))
    assert q0["prior_share"] == pytest.approx(C[0, 0] / C0[0, 0])
    # x[3] is correlated with x[0] and x[1] through the prior: the runs that saw those taught
    # it something; with an independent prior nothing would
    c_ind = combine_posteriors(*_toy(rng, designs, m0, np.diag(np.diag(P0)), x)[:2], m0, np.diag(np.diag(P0)))
    q3 = c_ind.quantity(e[3])
    assert q3["runs_informative"] == 0 and q3["determined"] is False
    assert q3["prior_share"] == pytest.approx(1.0)
    assert c_ind.mean[3] == pytest.approx(m0[3])


def test_a_run_wider_than_the_prior_teaches_nothing():
    """An interval widened beyond the prior (a misfit, another optimum) adds no information."""
    rng = np.random.default_rng(3)
    m0, P0, C0 = _prior(rng)
    x = rng.normal(size=N)
    means, covs, m, C = _toy(rng, [rng.normal(size=(5, N)) for _ in range(3)], m0, P0, x)
    wide_mean = m0 + 5.0  # far away, but wider than the prior everywhere
    c = combine_posteriors(np.vstack([means, wide_mean]), np.concatenate([covs, [2.0 * C0]]), m0, P0)
    np.testing.assert_allclose(c.mean, m, atol=1e-9)
    np.testing.assert_allclose(c.covariance, C, rtol=1e-8, atol=1e-12)
    assert np.allclose(c.data_precision[-1], 0.0)
    assert c.quantity(np.eye(N)[1])["runs_informative"] == 3


def test_without_a_prior_the_runs_simply_add():
    rng = np.random.default_rng(4)
    x = rng.normal(size=N)
    zero = np.zeros((N, N))
    means, covs, m, C = _toy(rng, [rng.normal(size=(6, N)) for _ in range(3)], np.zeros(N), zero, x)
    c = combine_posteriors(means, covs, np.zeros(N), zero)
    np.testing.assert_allclose(c.mean, m, atol=1e-10)
    np.testing.assert_allclose(c.covariance, C, rtol=1e-9, atol=1e-12)
    q = c.quantity(np.eye(N)[2])
    assert q["prior_std_log"] is None and q["prior_share"] == 0.0 and q["determined"] is True


def test_the_t_interval_of_the_mean_is_not_this():
    """Runs that learnt nothing agree on the prior: their t interval collapses onto it."""
    rng = np.random.default_rng(5)
    m0, P0, C0 = _prior(rng)
    P0, C0 = np.diag(np.diag(P0)), np.diag(1 / np.diag(P0))
    blind = [np.zeros((1, N))] * 4
    means, covs, _, _ = _toy(rng, blind, m0, P0, rng.normal(size=N))
    stats = run_statistics([{"q": float(v)} for v in means[:, 0] + 1e-12 * np.arange(4)])["q"]
    assert stats["ci_high"] - stats["ci_low"] < 1e-9  # "known exactly"
    q = combine_posteriors(means, covs, m0, P0).quantity(np.eye(N)[0])
    assert q["std_log"] == pytest.approx(np.sqrt(C0[0, 0]))  # the prior's width, honestly
    assert q["runs_informative"] == 0 and q["determined"] is False


def test_bad_shapes_are_input_errors():
    from vbisi.errors import InputError

    with pytest.raises(InputError, match="prior"):
        combine_posteriors(np.zeros((2, 3)), np.tile(np.eye(3), (2, 1, 1)), np.zeros(2), np.eye(3))
    with pytest.raises(InputError, match="finite"):
        combine_posteriors(np.full((1, 2), np.nan), np.eye(2)[None], np.zeros(2), np.eye(2))


def _scalar_runs(y, s):
    """One quantity, prior N(0, 1), run i observed y_i with noise s: posterior N(m_i, v)."""
    v = s**2 / (1 + s**2)
    y = np.asarray(y, float)
    return (y * v / s**2)[:, None], np.full((y.size, 1, 1), v)


def test_runs_that_disagree_are_found_and_widen_the_interval():
    """chi2 of the runs' data-only estimates (here the y_i themselves) about their mean."""
    s = 0.1
    y = np.array([0.1, 0.2, 3.0])  # the third run in another optimum
    c = combine_posteriors(*_scalar_runs(y, s), np.zeros(1), np.eye(1))
    cons = c.consistency(np.ones(1))
    chi2 = float(np.sum((y - y.mean()) ** 2) / s**2)
    assert cons["chi2"] == pytest.approx(chi2, rel=1e-9) and cons["dof"] == 2
    q = c.quantity(np.ones(1))
    R = chi2 / 2
    var_w = 1 / (1 + (y.size / s**2) / R)  # the data's precision divided by the Birge ratio
    assert q["std_log"] == pytest.approx(np.sqrt(var_w), rel=1e-9)
    assert q["consistency"]["widened_by"] == pytest.approx(np.sqrt(var_w / c.covariance[0, 0]), rel=1e-9)
    # agreeing runs: no widening, the closed form's width
    ok = combine_posteriors(*_scalar_runs([0.1, 0.2, 0.15], s), np.zeros(1), np.eye(1)).quantity(np.ones(1))
    assert ok["consistency"]["widened_by"] == 1.0
    assert ok["std_log"] == pytest.approx(np.sqrt(1 / (1 + 3 / s**2)), rel=1e-9)


def test_the_consistency_test_keeps_its_level_on_agreeing_runs():
    """One quantity, runs of one model: the 1 % test rejects about 1 % of batches (exact here)."""
    rng = np.random.default_rng(7)
    s, rejected = 0.2, 0
    for _ in range(2000):
        x = rng.normal()
        y = x + s * rng.normal(size=6)
        rejected += (
            combine_posteriors(*_scalar_runs(y, s), np.zeros(1), np.eye(1)).consistency(np.ones(1))["p_value"]
            < 0.01
        )
    assert 8 <= rejected <= 35  # 20 expected; outside this band with probability < 0.002


def test_the_consistency_test_in_many_dimensions_errs_on_the_wide_side():
    """Per quantity the runs' data-only estimates are correlated through the parameters they
    share (the prior's other directions): the test then rejects agreeing runs somewhat more often
    than 1 % (measured 1.5-2.7 % over 1,000 batches of this toy), which widens, never narrows."""
    rng = np.random.default_rng(8)
    rejected = 0
    for _ in range(300):
        m0, P0, C0 = _prior(rng)
        x = rng.multivariate_normal(m0, C0)
        means, covs, _, _ = _toy(rng, [rng.normal(size=(3, N)) for _ in range(6)], m0, P0, x)
        rejected += combine_posteriors(means, covs, m0, P0).consistency(rng.normal(size=N))["p_value"] < 0.01
    assert rejected <= 18  # <= 6 %: a few times the level at most
