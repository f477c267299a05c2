"""The scan over several series (scan_change): its joint covariance, calibration and power.

Synthetic Gaussian estimates with a known truth (no identification): the joint covariance of the
window offsets against a simulation, the adjusted p-value against the single-series exact
(Genz) adjustment, the false-alarm rate at alpha over 2,000 healthy sets (binomial bounds on
both sides: Bonferroni's bound over the correlated statistics would fall below the lower one),
and the power against a planted element signature where the closed-form signal-to-noise says
the element's combination sees it and the uniform index does not.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy import stats

from vbisi.monitor.change import (
    BaselineModel,
    Estimates,
    detect_change,
    element_series,
    scan_change,
    scan_covariance,
    stiffness_projection,
)

K, N_EL = 10, 7
NAMES = ("rhoA", "alpha", "beta", *(f"EI_{j + 1}" for j in range(N_EL)))


def test_joint_covariance_of_two_series_windows_matches_a_simulation():
    # two series on the same crossings, correlated crossing by crossing (rho), with their own
    # stated intervals and scatter, a temperature regression fitted to a small baseline
    rng = np.random.default_rng(0)
    nb, nr, rho = 25, 24, 0.6
    Tb, Tr = rng.uniform(-5, 15, nb), rng.uniform(-5, 15, nr)
    sb, sr = rng.uniform(0.5, 1.5, (2, nb)), rng.uniform(0.5, 1.5, (2, nr))
    kappa, tau2 = np.array([1.0, 0.5]), np.array([0.2, 0.8])
    vb, vr = kappa[:, None] * sb**2 + tau2[:, None], kappa[:, None] * sr**2 + tau2[:, None]
    t_ref = float(Tb.mean())
    Xb = np.column_stack([np.ones(nb), Tb - t_ref])
    models = []
    for q in range(2):
        cov = np.linalg.inv(Xb.T @ (Xb / vb[q][:, None]))
        models.append(BaselineModel(np.zeros(2), cov, float(tau2[q]), float(kappa[q]), t_ref, nb, 1.0))
    base = [Estimates(np.arange(nb), np.zeros(nb), sb[q], Tb) for q in range(2)]
    rec = [Estimates(np.arange(nr) + nb, np.zeros(nr), sr[q], Tr) for q in range(2)]
    masks = [np.arange(nr) >= 16, np.arange(nr) >= 8, np.ones(nr, bool)]
    cov, _ = scan_covariance(models, base, rec, masks, correlation=np.array([[1, rho], [rho, 1]]))
    # simulate: per-crossing correlated errors, the baseline fit by WLS, the window offsets
    n_sim = 20000
    L = np.linalg.cholesky(np.array([[1, rho], [rho, 1]]))
    eb = np.einsum("qr,sri->sqi", L, rng.normal(size=(n_sim, 2, nb))) * np.sqrt(vb)
    er = np.einsum("qr,sri->sqi", L, rng.normal(size=(n_sim, 2, nr))) * np.sqrt(vr)
    Xr = np.column_stack([np.ones(nr), Tr - t_ref])
    D = np.empty((n_sim, 6))
    for q in range(2):
        beta = np.einsum("jk,ik,si->sj", models[q].cov, Xb / vb[q][:, None], eb[:, q])
        r = er[:, q] - beta @ Xr.T
        w = 1.0 / vr[q]
        for a, m in enumerate(masks):
            D[:, q * 3 + a] = (r[:, m] @ w[m]) / w[m].sum()
    emp = np.cov(D.T)
    sd = np.sqrt(np.diag(emp))
    # each entry within ~5 standard errors of a sample covariance (2e4 draws: ~1 % of sd_a sd_b)
    assert np.max(np.abs(cov - emp) / np.outer(sd, sd)) < 0.05
    assert abs(cov[0, 3] / np.sqrt(cov[0, 0] * cov[3, 3]) - emp[0, 3] / (sd[0] * sd[3])) < 0.03


def test_one_series_reproduces_the_exact_window_adjustment():
    rng = np.random.default_rng(1)
    tb = np.sort(rng.uniform(0, 210, 140))
    tr = np.sort(rng.uniform(210, 300, 60))
    nan_b, nan_r = np.full(140, np.nan), np.full(60, np.nan)
    for shift in (0.0, -0.2, -0.35, -0.5):
        base = Estimates(tb, rng.normal(0, 1, 140), nan_b)
        rec = Estimates(tr, rng.normal(shift, 1, 60), nan_r)
        for direction in ("any", "loss"):
            genz = detect_change(base, rec, direction=direction).p_value
            sc = scan_change([base], [rec], direction=direction)
            assert abs(sc.p_value - genz) <= 4 * sc.mc_error + 2e-5


def _correlated_series(rng, n, shift=0.0):
    """Four series of one crossing: two shared factors and their own noise (unequal scales)."""
    F = np.array([[1.0, 0.0], [0.8, 0.3], [0.3, 0.9], [0.0, 1.0]])
    y = rng.normal(size=(n, 2)) @ F.T + rng.normal(size=(n, 4)) * np.array([0.4, 0.5, 0.3, 0.6])
    return y * np.array([0.01, 0.02, 0.015, 0.03]) + shift


@pytest.mark.slow  # 4,000 scans (~2.5 min): in CI's slow stage, off the default run
def test_healthy_scans_keep_the_false_alarm_rate_at_alpha():
    # 2,000 healthy sets: the alarm count of each direction is Binomial(2000, alpha) when the
    # joint adjustment is exact; Bonferroni over the 4 x 3 correlated statistics would give
    # about half of it, below the lower bound. (A baseline of 200: with 60 the scatter's
    # estimate makes every z test a little anti-conservative, 5.8 % for one series at 5 %.)
    rng = np.random.default_rng(2)
    alpha, n_checks = 0.05, 2000
    nb, nr = 200, 30
    alarms = {"any": 0, "loss": 0}
    bonferroni = 0
    for _ in range(n_checks):
        tb, tr = np.sort(rng.uniform(0, 90, nb)), np.sort(rng.uniform(90, 180, nr))
        yb, yr = _correlated_series(rng, nb), _correlated_series(rng, nr)
        base = [Estimates(tb, yb[:, q], np.full(nb, np.nan)) for q in range(4)]
        rec = [Estimates(tr, yr[:, q], np.full(nr, np.nan)) for q in range(4)]
        for direction in alarms:
            sc = scan_change(base, rec, alpha=alpha, direction=direction)
            alarms[direction] += sc.changed
            if direction == "any":
                zmax = np.max(np.abs(sc.z))
                bonferroni += 2 * stats.norm.sf(zmax) * sc.z.size < alpha
    lo, hi = stats.binom.ppf(0.001, n_checks, alpha), stats.binom.ppf(0.999, n_checks, alpha)
    for direction, n in alarms.items():
        assert lo <= n <= hi, (direction, n, lo, hi)
    assert bonferroni < lo  # the test can tell an exact adjustment from a conservative one


def test_a_planted_element_signature_is_found_where_the_index_misses_it():
    # Gaussian bridge estimates z ~ N(mu, S), no prior pull (A = I): element j's combination
    # c_j = S^-1 e_j / (e_j' S^-1 e_j); a shift delta e_j has the per-crossing signal-to-noise
    # NC_j = delta^2 (S^-1)_jj for c_j and (c_u' delta e_j)^2 / (c_u' S c_u) for the index c_u
    rng = np.random.default_rng(3)
    G = rng.normal(size=(K, 3))
    S = (G @ G.T + np.diag(rng.uniform(0.2, 1.0, K))) * 1e-3
    P = np.linalg.inv(S)
    u = np.r_[np.zeros(3), np.ones(N_EL)]
    ratios = []
    for j in range(N_EL):
        e = np.eye(K)[3 + j]
        nc_j = P[3 + j, 3 + j]
        nc_u = (u @ P @ e) ** 2 / (u @ P @ u)
        ratios.append(nc_j / nc_u)
    j = int(np.argmax(ratios))
    assert ratios[j] > 4  # the closed form: element j's combination sees far more
    nb, nr = 120, 20
    n_eff = 1.0 / (1.0 / nr + 1.0 / nb)
    delta = -5.0 / np.sqrt(n_eff * P[3 + j, 3 + j])  # c_j's offset: -5 standard errors (whole period)
    mu_u = abs(delta) * abs(u @ P[:, 3 + j]) / np.sqrt(u @ P @ u) * np.sqrt(n_eff)
    assert mu_u < 2.5  # the index: under 2.5 standard errors
    Ls = np.linalg.cholesky(S)
    found = {"scan": 0, "index": 0}
    n_sets = 150
    for _ in range(n_sets):
        Zb = rng.normal(size=(nb, K)) @ Ls.T
        Zr = rng.normal(size=(nr, K)) @ Ls.T
        Zr[:, 3 + j] += delta
        proj = stiffness_projection(Zb, np.zeros((nb, K, K)), 0.12, NAMES)
        tb, tr = np.sort(rng.uniform(0, 180, nb)), np.sort(rng.uniform(180, 210, nr))
        yb, names = element_series(Zb, proj)
        yr, _ = element_series(Zr, proj)
        base = [Estimates(tb, yb[:, q], np.full(nb, np.nan)) for q in range(1 + N_EL)]
        rec = [Estimates(tr, yr[:, q], np.full(nr, np.nan)) for q in range(1 + N_EL)]
        f = (proj.variance_factor,) * (1 + N_EL)
        sc = scan_change(base, rec, names=names, variance_factors=f)
        found["scan"] += sc.changed
        found["index"] += detect_change(base[0], rec[0], variance_factor=proj.variance_factor).changed
    # closed form: the scan's c_j at 5 standard errors against a critical value of about 3.2
    # (8 series x 2 windows): power ~0.95; the index at < 2.5 against ~2.6: power < 0.5
    assert found["scan"] / n_sets >= 0.8
    assert found["index"] / n_sets <= 0.5
    assert found["scan"] > found["index"]


def test_two_identical_series_cost_no_multiplicity():
    # a series tested twice: the joint adjustment knows they are one (correlation 1) and gives
    # the single series' p-value, where Bonferroni over the two would double it
    rng = np.random.default_rng(4)
    tb, tr = np.sort(rng.uniform(0, 200, 150)), np.sort(rng.uniform(200, 290, 60))
    base = Estimates(tb, rng.normal(0, 1, 150), np.full(150, np.nan))
    y = rng.normal(0, 1, 60)
    rec = Estimates(tr, y - y.mean() - 0.3, np.full(60, np.nan))  # an offset of about 2 se
    one = scan_change([base], [rec])
    two = scan_change([base, base], [rec, rec])
    assert 1e-4 < one.p_value < 0.9
    assert abs(two.p_value - one.p_value) <= 4 * (one.mc_error + two.mc_error) + 1e-6
    np.testing.assert_allclose(two.correlation, 1.0, atol=1e-9)
