"""The runs' common speed scale: a common prior component from the runs' own spread.

:func:`vbisi.inverse.prior.common_update` against the closed-form posterior of a linear-Gaussian
model, and :func:`vbisi.inverse.prior.spread_common_variance` against the coverage that
Student's t promises for a mean no datum sees (docs/robustness.md, "Positions that drift within
a crossing").
"""

from __future__ import annotations

import numpy as np
import pytest

from vbisi.inverse.prior import common_update, spread_common_variance


def _posterior(A, y, mu, P):
    """The posterior of ``y = A x + e``, ``e ~ N(0, I)``, ``x ~ N(mu, P)`` (closed form)."""
    prec = A.T @ A + np.linalg.inv(P)
    cov = np.linalg.inv(prec)
    return cov @ (A.T @ y + np.linalg.solve(P, mu)), cov


def _blind(rng, m, k, idx):
    """A design whose columns ``idx`` see only differences (``A[:, idx] @ 1 = 0``), as a shared
    road sees the runs' scales."""
    A = rng.normal(size=(m, k))
    A[:, idx] -= A[:, idx].mean(axis=1, keepdims=True)
    return A


@pytest.mark.parametrize("blind", [True, False])
def test_common_update_is_the_posterior_under_the_correlated_prior(blind):
    rng = np.random.default_rng(4)
    k, idx = 9, np.arange(2, 8)
    A = _blind(rng, 40, k, idx) if blind else rng.normal(size=(40, k))
    y = rng.normal(size=40)
    sigma = rng.uniform(0.5, 2.0, idx.size)
    mu = np.zeros(k)
    mu[idx] = 1.0
    P = np.diag(rng.uniform(0.5, 3.0, k) ** 2)
    P[idx, idx] = sigma**2
    c = 0.7
    m0, S0 = _posterior(A, y, mu, P)
    P1 = P.copy()
    P1[np.ix_(idx, idx)] += c
    m1, S1 = _posterior(A, y, mu, P1)
    m, S = common_update(m0, S0, idx, sigma, c, center=1.0)
    np.testing.assert_allclose(S, S1, rtol=1e-10, atol=1e-12)
    np.testing.assert_allclose(m, m1, rtol=1e-10, atol=1e-12)


def test_a_blind_mean_takes_its_new_prior_variance():
    # Equal widths: the mean and the differences are independent under either prior, and the
    # data see no mean, so its posterior variance is its prior's: sigma^2 / N + c.
    rng = np.random.default_rng(5)
    n, s, c = 12, 1.5e-3, 0.3e-6
    idx = np.arange(n)
    A = _blind(rng, 50, n, idx) / 1e-4
    m0, S0 = _posterior(A, rng.normal(size=50), np.ones(n), np.eye(n) * s**2)
    _, S = common_update(m0, S0, idx, np.full(n, s), c)
    u = np.full(n, 1 / n)
    assert u @ S0 @ u == pytest.approx(s**2 / n, rel=1e-9)
    assert u @ S @ u == pytest.approx(s**2 / n + c, rel=1e-9)


def test_no_common_variance_leaves_the_posterior_as_it_was():
    m, S = np.arange(3.0), np.eye(3)
    assert common_update(m, S, [0, 1, 2], np.ones(3), 0.0) == (m, S)
    # a spread within the prior's, or too few runs to say: nothing to add
    assert spread_common_variance(1 + 1e-4 * np.arange(12), np.full(12, 1.5e-3)) == 0.0
    assert spread_common_variance([0.99, 1.01], [1e-3, 1e-3]) == 0.0


@pytest.mark.parametrize("spread", [0.8e-3, 1.5e-3, 2.2e-3, 3.5e-3])
def test_runs_intervals_cover_their_unseen_mean(spread):
    """Campaigns of 12 runs whose scales spread by ``spread`` (0.8-2.2e-3 on the independent
    generator's smooth campaigns) under a prior of 1.5e-3 each: the data see the differences
    (to 2.5e-4, as the joint fits) and not the mean. With the common variance of the runs'
    spread, every run's 95 % interval and the mean's hold the truth at least 95 % of the
    campaigns (Student's t with 11 degrees of freedom, less the Monte Carlo's 3 sds); with the
    prior alone they do not once the runs spread more than it says."""
    rng = np.random.default_rng([25, int(spread * 1e5)])
    n, prior, noise, trials = 12, 1.5e-3, 2.5e-4, 3000
    idx = np.arange(n)
    sigma = np.full(n, prior)
    A = (np.eye(n) - 1 / n) / noise  # the differences from the runs' mean, each to `noise`
    lam = A.T @ A + np.eye(n) / prior**2
    S0 = np.linalg.inv(lam)
    mean_old = mean_new = runs_new = 0
    for _ in range(trials):
        s = 1 + spread * rng.normal(size=n)
        y = A @ s + rng.normal(size=n)
        m0 = S0 @ (A.T @ y + 1 / prior**2)
        m, S = common_update(m0, S0, idx, sigma, spread_common_variance(m0, sigma))
        u = np.full(n, 1 / n)
        mean_old += abs(u @ (m0 - s)) <= 1.96 * np.sqrt(u @ S0 @ u)
        mean_new += abs(u @ (m - s)) <= 1.96 * np.sqrt(u @ S @ u)
        runs_new += np.sum(np.abs(m - s) <= 1.96 * np.sqrt(np.diag(S)))
    floor = 0.95 - 3 * np.sqrt(0.05 * 0.95 / trials)
    assert mean_new / trials >= floor
    assert runs_new / (trials * n) >= floor
    if spread > 2 * prior:  # the prior alone: z = 1.96 prior / spread, 73 % at 3.5e-3
        assert mean_old / trials < 0.85
