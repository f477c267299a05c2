"""benchmarks/crb_joint.py's bound against closed forms on a small linear shared-road problem.

N crossings each see one road ``r`` (m unknown samples, no prior), a parameter ``theta`` through
its own signature ``g_k`` and its offset ``delta_k`` through the road's slope ``s`` (the
linearised shift), in white noise ``sigma``:

    y_k = theta g_k + r + delta_k s + e_k,   delta_k ~ N(0, tau^2) a priori.

The road absorbs what every crossing shares, so (analysis of covariance) ``var(theta) =
sigma^2 / sum_k |g_k - mean(g)|^2`` where the signatures are orthogonal to ``s``, the offsets'
mean keeps its prior ``tau^2 / N`` (no road comparison sees a common shift), and each offset
about the mean has ``(1 - 1/N) / (|s|^2 / sigma^2 + 1 / tau^2)``.
"""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

import numpy as np
import pytest

BENCH = Path(__file__).resolve().parents[1] / "benchmarks"


@pytest.fixture(scope="module")
def crb_joint():
    sys.path.insert(0, str(BENCH))
    try:
        spec = importlib.util.spec_from_file_location("crb_joint_under_test", BENCH / "crb_joint.py")
        mod = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(mod)
    finally:
        sys.path.remove(str(BENCH))
    return mod


def _problem(n: int, m: int = 40, sigma: float = 0.3, tau: float = 0.5, seed: int = 0):
    """Design (theta, offsets | road) of the stacked crossings, and the closed forms."""
    rng = np.random.default_rng(seed)
    i = np.arange(m)
    s = np.sin(2 * np.pi * 3 * i / m)  # the road's slope
    c = np.cos(2 * np.pi * 5 * i / m)  # orthogonal to s
    a = rng.normal(1.0, 0.7, n)  # each crossing's amplitude of its signature
    X = np.zeros((n * m, 1 + n))
    R = np.zeros((n * m, m))
    for k in range(n):
        rows = slice(k * m, (k + 1) * m)
        X[rows, 0] = a[k] * c
        X[rows, 1 + k] = s
        R[rows] = np.eye(m)
    L = np.diag([0.0] + [1 / tau**2] * n)
    var_theta = sigma**2 / (np.sum((a - a.mean()) ** 2) * (c @ c))
    var_mean = tau**2 / n
    var_dev = (1 - 1 / n) / (s @ s / sigma**2 + 1 / tau**2)
    # noise rows whose covariance E'E/K is exactly sigma^2 I
    E = sigma * np.sqrt(n * m) * np.eye(n * m)
    return X, R, L, E, sigma, (var_theta, var_mean, var_dev)


@pytest.mark.parametrize("n", [2, 4, 9])
def test_bound_matches_the_closed_form_with_the_road_profiled(crb_joint, n):
    X, R, L, E, sigma, (vt, vm, vd) = _problem(n)
    q = X.shape[1]
    g = np.zeros((q, 3))
    g[0, 0] = 1.0  # theta
    g[1:, 1] = 1.0 / n  # the offsets' mean
    g[1:, 2] = -1.0 / n  # offset 0 about the mean
    g[1, 2] += 1.0
    D = np.diag([0.0] + [1.0] * n) @ np.linalg.pinv(L)  # the prior's centre drawn from the prior
    out = crb_joint.linear_bound(X, E, sigma**2, L, g, prior_draw=D, road=R)
    expected = np.sqrt([vt, vm, vd])
    np.testing.assert_allclose(out["laplace"], expected, rtol=1e-9)
    # a prior that keeps its promise and noise at the assumed level: the sandwich is the Fisher bound
    np.testing.assert_allclose(out["white"], expected, rtol=1e-9)


def test_profiling_equals_the_road_as_explicit_unknowns(crb_joint):
    n = 5
    X, R, L, E, sigma, _ = _problem(n, seed=3)
    m = R.shape[1]
    g = np.zeros(X.shape[1])
    g[0] = 1.0
    profiled = crb_joint.linear_bound(X, E, sigma**2, L, g, road=R, prior_draw=np.zeros_like(L))
    Lx = np.zeros((X.shape[1] + m,) * 2)
    Lx[: L.shape[0], : L.shape[0]] = L
    gx = np.concatenate([g, np.zeros(m)])
    explicit = crb_joint.linear_bound(np.hstack([X, R]), E, sigma**2, Lx, gx, prior_draw=np.zeros_like(Lx))
    assert explicit["laplace"] == pytest.approx(profiled["laplace"], rel=1e-9)
    assert explicit["white"] == pytest.approx(profiled["white"], rel=1e-9)


def test_noise_above_the_assumed_level_widens_the_sandwich_not_the_laplace(crb_joint):
    """Noise at twice the level the estimator assumes: the estimator's sd doubles (data part),
    the Laplace sd (what it reports before its fit check) does not move."""
    n = 4
    X, R, L, E, sigma, (vt, _, _) = _problem(n, seed=1)
    g = np.zeros(X.shape[1])
    g[0] = 1.0
    out = crb_joint.linear_bound(X, 2 * E, sigma**2, L, g, road=R, prior_draw=np.zeros_like(L))
    assert out["laplace"] == pytest.approx(np.sqrt(vt), rel=1e-9)
    assert out["noise_only"] == pytest.approx(2 * np.sqrt(vt), rel=1e-9)
