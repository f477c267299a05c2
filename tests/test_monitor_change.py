"""Change detection: calibration of the false-alarm rate, power, temperature and season (synthetic truth)."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import stats

from vbisi.monitor.change import Estimates, detect_change, ewma_chart, fit_baseline, offset_test

LOG3 = float(np.log(3.0))


def _series(rng, n, t0, days, *, mu=LOG3, s=0.02, tau=0.01, shift=0.0, temp=None, slope=0.0):
    t = np.sort(rng.uniform(t0, t0 + days, n))
    si = s * rng.uniform(0.7, 1.3, n)
    T = None if temp is None else temp(t) + rng.normal(0, 0.5, n)
    y = mu + shift + rng.normal(0, tau, n) + rng.normal(0, 1, n) * si
    if T is not None:
        y = y + slope * (T - 10.0)
    return Estimates(t, y, si, T)


def test_random_effects_recovers_the_scatter():
    # kappa and tau^2 by maximum likelihood against the known truth (n = 4000): the stated
    # intervals vary 4x, so the two parts of the variance are told apart
    rng = np.random.default_rng(1)
    t = np.sort(rng.uniform(0, 365, 4000))
    si = 0.02 * rng.uniform(0.5, 2.0, 4000)
    est = Estimates(t, LOG3 + rng.normal(0, 0.015, 4000) + rng.normal(0, 1, 4000) * si, si)
    m = fit_baseline(est)
    assert m.kappa == pytest.approx(1.0, abs=0.2)
    assert np.sqrt(m.tau2) == pytest.approx(0.015, rel=0.15)
    assert m.beta[0] == pytest.approx(np.log(3.0), abs=4 * np.sqrt(m.cov[0, 0]))


def test_overstated_intervals_are_rescaled_to_the_scatter():
    rng = np.random.default_rng(2)
    t = np.arange(500.0)
    y = np.log(3.0) + rng.normal(0, 0.005, 500)
    m = fit_baseline(Estimates(t, y, np.full(500, 0.05)))  # stated 10x the real scatter
    assert np.sqrt(m.variances(np.array([0.05]))[0]) == pytest.approx(0.005, rel=0.1)


def test_intervals_that_do_not_predict_the_error_lose_their_weight():
    # stated s varies 4x but the actual error does not: weighting by 1/s^2 would understate the
    # weighted mean's variance; the fit gives the stated part little of the variance
    rng = np.random.default_rng(8)
    si = 0.02 * rng.uniform(0.5, 2.0, 3000)
    y = LOG3 + rng.normal(0, 0.025, 3000)
    m = fit_baseline(Estimates(np.arange(3000.0), y, si))
    v = m.variances(si)
    assert v.max() / v.min() < 1.5


def test_false_alarm_rate_is_at_most_alpha():
    # 2000 healthy checks: the alarm count is binomial; reject calibration when it exceeds the
    # 99.9 % quantile of Binomial(2000, alpha)
    rng = np.random.default_rng(3)
    alpha, n_checks, alarms = 0.01, 2000, 0
    for _ in range(n_checks):
        base = _series(rng, 120, 0, 180)
        rec = _series(rng, 60, 181, 90)
        alarms += detect_change(base, rec, alpha=alpha).changed
    assert alarms <= stats.binom.ppf(0.999, n_checks, alpha)


def test_a_shift_of_four_standard_errors_is_found_with_its_size():
    rng = np.random.default_rng(4)
    found, ratios = 0, []
    for _ in range(200):
        base = _series(rng, 240, 0, 365)
        rec = _series(rng, 20, 366, 29, shift=-0.02)  # se of a 20-crossing mean ~0.005
        r = detect_change(base, rec)
        found += r.changed
        ratios.append(r.ratio)
        assert r.lo < r.ratio < r.hi
    assert found >= 150  # power of a 4-sigma shift at alpha/3 two-sided is ~0.93
    assert np.median(ratios) == pytest.approx(np.exp(-0.02), abs=0.002)


def test_the_deciding_window_is_the_one_after_the_change():
    rng = np.random.default_rng(5)
    base = _series(rng, 240, 0, 365)
    before = _series(rng, 60, 366, 89)
    after = _series(rng, 30, 456, 30, shift=-0.03)
    rec = Estimates(np.r_[before.t, after.t], np.r_[before.y, after.y], np.r_[before.s, after.s])
    r = detect_change(base, rec)
    assert r.changed and r.window_days == 30.0 and r.n_recent == 30


def test_temperature_regression_removes_a_seasonal_swing():
    rng = np.random.default_rng(6)

    def season(t):
        return 10.0 + 12.0 * np.sin(2 * np.pi * t / 365.25)

    slope = -0.0025  # log f1 per deg C: +-3 % over +-12 deg C
    alarms_t = alarms_no = confounded = 0
    for _ in range(100):
        base = _series(rng, 240, 0, 365, temp=season, slope=slope)
        rec = _series(rng, 20, 365 + 60, 30, temp=season, slope=slope)  # a warm month
        with_t = detect_change(base, rec)
        assert with_t.baseline.uses_temperature
        assert with_t.baseline.beta[1] == pytest.approx(slope, abs=6 * np.sqrt(with_t.baseline.cov[1, 1]))
        alarms_t += with_t.changed
        blind = detect_change(Estimates(base.t, base.y, base.s), Estimates(rec.t, rec.y, rec.s))
        alarms_no += blind.changed
        confounded += blind.confounded
        assert not with_t.confounded
    assert alarms_t <= 5
    assert alarms_no >= 50  # the swing alone raises alarms without temperature ...
    assert confounded >= 95  # ... and the result says the season is confounded


def test_elements_are_ranked_by_their_change():
    rng = np.random.default_rng(7)
    n_el, base_n, rec_n = 7, 240, 20
    tb = np.sort(rng.uniform(0, 365, base_n))
    tr = np.sort(rng.uniform(366, 395, rec_n))
    eb, er = [], []
    for j in range(n_el):
        shift = -0.01 if j == 3 else 0.0
        eb.append(Estimates(tb, rng.normal(0, 0.004, base_n), np.full(base_n, 0.1)))
        er.append(Estimates(tr, shift + rng.normal(0, 0.004, rec_n), np.full(rec_n, 0.1)))
    base = Estimates(tb, rng.normal(0, 0.01, base_n), np.full(base_n, 0.01))
    rec = Estimates(tr, -0.02 + rng.normal(0, 0.01, rec_n), np.full(rec_n, 0.01))
    r = detect_change(base, rec, elements_baseline=eb, elements_recent=er)
    assert r.changed and r.likely_elements[0] == 4
    e4 = r.elements[0]
    assert e4.lo < np.exp(-0.01) < e4.hi


def test_offset_and_ewma_against_closed_forms():
    # equal variances, no temperature: delta is the plain mean difference and its se the
    # textbook sqrt(v/n_r + v/n_b); the EWMA limit tends to z * sqrt(lam / (2 - lam))
    t = np.arange(10.0)
    yb = np.array([0.0, 1, 2, 3, 4, 5, 6, 7, 8, 9]) * 0.001
    m = fit_baseline(Estimates(t, yb, np.full(10, 1.0)))
    v = m.variances(np.array([1.0]))[0]
    assert v == pytest.approx(np.var(yb, ddof=1))
    yr = np.array([0.01, 0.02, 0.03])
    d, se, _ = offset_test(m, Estimates(np.arange(3.0), yr, np.ones(3)))
    assert d == pytest.approx(yr.mean() - yb.mean())
    assert se == pytest.approx(np.sqrt(v / 3 + v / 10))
    _, _, lim = ewma_chart(m, Estimates(np.arange(200.0), np.zeros(200), np.ones(200)), lam=0.2, alpha=0.01)
    assert lim[-1] == pytest.approx(stats.norm.isf(0.005) * np.sqrt(0.2 / 1.8))


def test_the_numerics_import_no_plotting_database_or_cli():
    import subprocess
    import sys

    code = (
        "import sys, vbisi.monitor.change, vbisi.model.damage, vbisi.app.life; "
        "bad = [m for m in ('matplotlib', 'sqlalchemy', 'vbisi.cli.commands') if m in sys.modules]; "
        "print(bad); sys.exit(1 if bad else 0)"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert out.returncode == 0, out.stdout + out.stderr


def _bivariate_max_abs_sf(c, rho):
    """P(max(|Z1|, |Z2|) >= c) for a standard bivariate normal with correlation rho (1-D quadrature)."""
    from scipy import integrate

    s = np.sqrt(1.0 - rho**2)

    def inside(x):
        return stats.norm.pdf(x) * (stats.norm.cdf((c - rho * x) / s) - stats.norm.cdf((-c - rho * x) / s))

    return 1.0 - integrate.quad(inside, -c, c, epsabs=1e-12, epsrel=1e-10)[0]


def test_the_exact_window_p_value_against_a_bivariate_quadrature():
    # two windows (the last 30 days inside the whole 90): the adjusted p-value is
    # P(max |Z| >= max |z|) under their joint normal law; against a quadrature of that law it
    # must be within its stated standard error
    from vbisi.monitor.change import window_correlation

    rng = np.random.default_rng(11)
    alpha = 0.01
    for shift in (-0.004, -0.006, -0.008, -0.011):
        base = _series(rng, 240, 0, 365)
        rec = _series(rng, 60, 366, 90, shift=shift)
        r = detect_change(base, rec, alpha=alpha, windows_days=(30.0,))
        assert len(r.windows) == 2
        z = np.array([d / s for _, d, s, _ in r.windows])
        t_end = rec.t.max()
        masks = [rec.t > t_end - 30.0, np.ones(rec.t.size, bool)]
        rho = window_correlation(r.baseline, rec, masks)[0, 1]
        ref = _bivariate_max_abs_sf(float(np.max(np.abs(z))), rho)
        # the adjustment's Monte Carlo standard error is alpha / 100 near alpha
        assert abs(r.p_value - ref) <= 4 * max(alpha / 100, abs(ref - alpha) / 50)


def test_a_yearly_swing_in_a_year_of_crossings_is_called_confounded():
    # the benchmark's seasonal year as synthetic truth: a +-2.5 % sinusoid in log f1 under a
    # 2.75 % per-crossing scatter. 240 crossings (20 a month) show it; without a swing the
    # F test's false "confounded" rate is at most its 1 % level
    from vbisi.monitor.change import seasonal_test

    rng = np.random.default_rng(12)

    def year(n, amp):
        t = np.sort(rng.uniform(0, 365.25, n))
        y = LOG3 + amp * np.cos(2 * np.pi * t / 365.25) + rng.normal(0, 0.0275, n)
        return Estimates(t, y, np.full(n, np.nan))

    said = sum(seasonal_test(fit_baseline(e), e) < 0.01 for e in (year(240, 0.025) for _ in range(100)))
    assert said >= 99
    n_null = 1000
    false = sum(seasonal_test(fit_baseline(e), e) < 0.01 for e in (year(240, 0.0) for _ in range(n_null)))
    assert false <= stats.binom.ppf(0.999, n_null, 0.01)


def test_distribution_functions_against_scipy():
    from vbisi.monitor.change import _chi_cdf, f2_sf, norm_isf, norm_sf

    for x in (-6.0, -1.3, 0.0, 0.7, 2.9, 8.0, 30.0):
        assert norm_sf(x) == pytest.approx(stats.norm.sf(x), rel=1e-12, abs=1e-300)
    for q in (1e-12, 1e-6, 0.005, 0.3, 0.5, 0.9, 1 - 1e-9):
        assert norm_isf(q) == pytest.approx(stats.norm.isf(q), rel=1e-9, abs=1e-12)
    for f, df2 in ((0.0, 5), (0.4, 3), (2.5, 17), (11.0, 236), (40.0, 8)):
        assert f2_sf(f, df2) == pytest.approx(stats.f.sf(f, 2, df2), rel=1e-10)
    r = np.array([0.0, 0.3, 1.1, 2.7, 5.0, 9.0, np.inf])
    for k in range(1, 8):
        np.testing.assert_allclose(_chi_cdf(r, k), stats.chi.cdf(r, k), rtol=1e-12, atol=1e-15)


@pytest.mark.parametrize("k", [1, 2, 3, 4, 6])
def test_the_window_adjustments_box_probability_against_genz(k):
    # Deak's spherical-radial Monte Carlo against scipy's Genz quadrature (to 1e-5) on random
    # correlation matrices (one of them singular), two-sided and one-sided boxes, inside and
    # outside the origin; within 4 of its standard errors
    from vbisi.monitor.change import mvn_inside

    rng = np.random.default_rng(k)
    A = rng.normal(size=(k, k + 1))
    if k >= 3:
        A[-1] = A[0] + 1e-13 * A[1]  # two identical windows
    C = A @ A.T
    d = np.sqrt(np.diag(C))
    R = C / np.outer(d, d)
    boxes = [(-2.9, 2.9), (-1.2, 1.2), (-2.5, np.inf), (-np.inf, 2.2), (0.4, np.inf), (-np.inf, -0.3)]
    for lo, hi in boxes:
        L, H = np.full(k, lo), np.full(k, hi)
        mvn = stats.multivariate_normal(np.zeros(k), R, allow_singular=True, seed=0, abseps=1e-5, releps=1e-5)
        ref = float(mvn.cdf(H, lower_limit=L)) if k > 1 else stats.norm.cdf(hi) - stats.norm.cdf(lo)
        p, se = mvn_inside(R, L, H, target=0.01, tol=1e-4)
        assert abs(p - ref) <= 4 * se + 1e-12, (lo, hi, p, ref, se)


def test_a_temperature_model_used_outside_the_baselines_temperatures_is_confounded():
    # Six winter weeks of baseline (-2..4 degC), recent crossings in spring (8..15 degC): the
    # regression would be extrapolated by 4-11 degC, where a line fitted over 6 degC can take a
    # damage for the season. A baseline over the same temperatures is not flagged.
    from vbisi.app.monitoring import check_text

    rng = np.random.default_rng(4)
    slope = -0.002  # log f1 per degC

    def est(t, temp):
        return Estimates(t, slope * temp + rng.normal(0, 0.01, t.size), np.full(t.size, 0.01), temp)

    recent = est(np.linspace(100, 130, 20), rng.uniform(8, 15, 20))
    winter = est(np.linspace(0, 42, 40), rng.uniform(-2, 4, 40))
    r = detect_change(winter, recent)
    assert r.baseline.uses_temperature and r.extrapolated and r.confounded
    assert r.temperature_range[1] < r.recent_temperature
    assert any(line.startswith("CONFOUNDED: the deciding window") for line in check_text(r, _info()))
    year = est(np.linspace(0, 90, 40), rng.uniform(-2, 16, 40))
    r = detect_change(year, recent)
    assert r.baseline.uses_temperature and not r.extrapolated and not r.confounded


def _info():
    return {
        "quantity": "f1_hz",
        "bridge": "B",
        "baseline": "b",
        "n_baseline": 40,
        "recent": "r",
        "n_recent_total": 20,
    }
