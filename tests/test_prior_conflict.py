"""Which prior a misfit is the doing of: the groups whose relaxing would make the fit consistent.

An exact linear-Gaussian MAP problem with the residual's structure (a red noise spectrum, so
that the MAP cost weighs a high-wavenumber band by little while the band's own test sees it),
the structured prior over the 15 names of a 3-element bridge, and one element's stiffness
4 element-widths off its prior. The relaxed fit is then exactly the Gauss-Newton step
:func:`vbisi.inverse._intervals.prior_conflicts` takes, so its prediction can be checked
against the refit itself.
"""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

from vbisi.inverse._intervals import prior_conflicts
from vbisi.inverse.noise import fit_check
from vbisi.inverse.prior import LogPrior, PriorWidths
from vbisi.model.params import parameter_names

M = 1024
NAMES = parameter_names(3)
EI_2 = NAMES.index("EI_2")
K0 = 0.1
"""Cycles per sample: the red noise's corner."""


def _red(rng, k):
    """Noise whose spectrum falls like k^-4 above :data:`K0`."""
    w = np.fft.rfft(rng.standard_normal((k, M)), axis=1)
    f = np.fft.rfftfreq(M)
    return np.fft.irfft(w / (1.0 + (f / K0) ** 2), M, axis=1)


def _problem(dev: float = 4.0, bump: float = 0.0):
    """The linear problem with EI_2 ``dev`` element widths off the prior's pattern and a bump of
    ``bump`` (in units of sqrt(s2 / M)) at 0.31 cycles per sample, which no column follows."""
    rng = np.random.default_rng(3)
    x = np.arange(M)
    lp = LogPrior.structured(NAMES, PriorWidths())
    # every column in the noise's loud band, EI_2's alone at 0.15-0.2 cycles per sample
    J = np.column_stack([np.cos(2 * np.pi * (0.002 + 0.0015 * j) * x + j) for j in range(len(NAMES))])
    J[:, EI_2] = sum(np.cos(2 * np.pi * f * x) for f in np.linspace(0.15, 0.2, 12))
    E = _red(rng, 48)
    s2 = float(np.mean(np.sum(E**2, axis=1))) / 40.0
    J[:, EI_2] *= np.sqrt(s2 / (J[:, EI_2] @ J[:, EI_2]) * 3 / 0.1**2)  # data info 3x the element prior's
    truth = lp.std * rng.standard_normal(len(NAMES)) * 0.5
    truth[EI_2] = dev * 0.1
    y = J @ truth + _red(rng, 1)[0] + bump * np.sqrt(s2 / M) * np.cos(2 * np.pi * 0.31 * x)
    Lam = np.array(lp.precision)
    p = np.linalg.solve(J.T @ J / s2 + Lam, J.T @ y / s2)
    r = y - J @ p
    fit = fit_check(r, E, 1.0, -J, s2, Lam, rng=0)
    return {"J": J, "E": E, "s2": s2, "Lam": Lam, "lp": lp, "y": y, "p": p, "r": r, "fit": fit}


@pytest.fixture(scope="module")
def problem():
    return _problem()


def test_a_misfit_of_the_element_prior_names_it(problem):
    P = problem
    fit = P["fit"]
    assert not fit.consistent and fit.band[0] < 0.15 and 0.2 <= fit.band[1], (
        fit.summary()
    )  # EI_2's band rejects
    jac = -P["J"]  # the residual y - J p's Jacobian
    ones = np.ones(len(NAMES))  # theta = prior * exp(p), the prior's centre 1
    args = (P["r"], jac, jac.T @ jac, P["E"], 1.0, P["s2"], P["Lam"], P["lp"], np.exp(P["p"]), ones)
    out = prior_conflicts(*args, fit, 0)
    assert [c["group"] for c in out] == ["element"], out
    c = out[0]
    assert c["band"] == list(fit.band) and c["band_ratio"] < fit.band_ratio and c["refit"] is False
    # linear: the Gauss-Newton step is the relaxed MAP itself
    lam2 = np.array(P["lp"].relaxed_groups()["element"].precision)
    J, s2 = P["J"], P["s2"]
    p2 = np.linalg.solve(J.T @ J / s2 + lam2, J.T @ P["y"] / s2)
    r2 = P["y"] - J @ p2
    assert c["data_gain"] == pytest.approx((P["r"] @ P["r"] - r2 @ r2) / s2, rel=1e-8)
    refit = fit_check(r2, P["E"], 1.0, jac, s2, lam2, rng=0)
    assert refit.consistent
    band = next(b for b in refit.bands if tuple(b["band"]) == fit.band)
    # (the prior-error draws go through eigh of the prior's information, whose degenerate
    # eigenvectors rounding turns: the same law, not the same numbers)
    assert c["band_ratio"] == pytest.approx(band["ratio"], rel=5e-3)
    # and the result says so
    import dataclasses

    line = dataclasses.replace(fit, conflicts=out).summary()
    assert "prior disagrees with the data: with [method] prior_sigma 'element' 2x wider" in line
    assert dataclasses.replace(fit, conflicts=out).to_json()["prior_conflict"] == list(out)


class _Linear:
    """The linear problem as an objective over theta = exp(p) (the refit's path)."""

    def __init__(self, J, y):
        self.J, self.y = J, y
        self.grid = np.arange(y.size, dtype=float)
        self.known = SimpleNamespace(D=10.0, M=1e3)  # (log_bounds: far from these)

    def residual(self, theta):
        return self.y - self.J @ np.log(theta)


def test_the_refit_of_a_screened_group_finds_the_relaxed_map(problem):
    P = problem
    J, s2, ones = P["J"], P["s2"], np.ones(len(NAMES))
    args = (P["r"], -J, J.T @ J, P["E"], 1.0, s2, P["Lam"], P["lp"], np.exp(P["p"]), ones)
    out = prior_conflicts(*args, P["fit"], 0, objective=_Linear(J, P["y"]))
    assert [c["group"] for c in out] == ["element"] and out[0]["refit"] is True
    lam2 = np.array(P["lp"].relaxed_groups()["element"].precision)
    r2 = P["y"] - J @ np.linalg.solve(J.T @ J / s2 + lam2, J.T @ P["y"] / s2)
    assert out[0]["data_gain"] == pytest.approx((P["r"] @ P["r"] - r2 @ r2) / s2, rel=1e-6)


def test_a_misfit_no_prior_explains_names_none(problem):
    # The same data with the prior's pattern right and a bump no column can follow (a model
    # error): rejected, and no group's relaxing helps.
    P = problem
    J, s2, Lam = P["J"], P["s2"], P["Lam"]
    x = np.arange(M)
    y = P["y"] - J[:, EI_2] * 0.4 + 40 * np.sqrt(s2 / M) * np.cos(2 * np.pi * 0.31 * x)
    p = np.linalg.solve(J.T @ J / s2 + Lam, J.T @ y / s2)
    r = y - J @ p
    fit = fit_check(r, P["E"], 1.0, J, s2, Lam, rng=0)
    assert not fit.consistent and fit.band[0] < 0.31 <= fit.band[1], fit.summary()
    ones = np.ones(len(NAMES))
    assert prior_conflicts(r, -J, J.T @ J, P["E"], 1.0, s2, Lam, P["lp"], np.exp(p), ones, fit, 0) == ()


def test_a_conflict_relaxing_explains_less_than_half_of_is_not_named(monkeypatch):
    # 3 element widths off: rejected (0.125-0.25 at 1.41x); with the element widths doubled the
    # fit is consistent but that band keeps 1.22x, more than half the excess: not named (the
    # rule that keeps a misfit at its threshold, nudged under it, from being called the
    # prior's). Without the rule it would be.
    import vbisi.inverse._intervals as I

    P = _problem(dev=3.0)
    fit, J = P["fit"], P["J"]
    assert not fit.consistent and fit.band == (0.125, 0.25), fit.summary()
    args = (P["r"], -J, J.T @ J, P["E"], 1.0, P["s2"], P["Lam"], P["lp"], np.exp(P["p"]), np.ones(len(NAMES)))
    assert prior_conflicts(*args, fit, 0) == ()
    monkeypatch.setattr(I, "CONFLICT_EXPLAINED", 1.0)
    (c,) = prior_conflicts(*args, fit, 0)
    assert c["group"] == "element" and 0.5 * (fit.band_ratio - 1) < c["band_ratio"] - 1 < fit.band_ratio - 1


def test_relaxed_groups_scale_one_group_each():
    lp = LogPrior.structured(NAMES, PriorWidths(vehicle=0.25, stiffness=0.3, element=0.1))
    groups = lp.relaxed_groups(2.0)
    assert list(groups) == ["vehicle", "mass", "damping", "stiffness", "element"]  # no cu here
    ei = [NAMES.index(f"EI_{j}") for j in (1, 2, 3)]
    el = groups["element"].covariance[np.ix_(ei, ei)]
    np.testing.assert_allclose(el, 0.3**2 + 0.2**2 * np.eye(3))
    st = groups["stiffness"].covariance[np.ix_(ei, ei)]
    np.testing.assert_allclose(st, 0.6**2 + 0.1**2 * np.eye(3))
    v = groups["vehicle"].std
    assert v[NAMES.index("ks1")] == pytest.approx(0.5) and v[NAMES.index("rhoA")] == pytest.approx(0.2)
    # an unstructured stiffness block is one group, scaled as a whole
    cov = np.array(lp.covariance)
    cov[ei[0], ei[1]] = cov[ei[1], ei[0]] = 0.092
    other = LogPrior(NAMES, cov).relaxed_groups()
    assert "element" not in other
    np.testing.assert_allclose(other["stiffness"].covariance[np.ix_(ei, ei)], 4 * cov[np.ix_(ei, ei)])
    with pytest.raises(Exception, match="> 1"):
        lp.relaxed_groups(1.0)


def test_a_rejected_identification_asks_and_reports_it(paper_case, monkeypatch):
    # The wiring: a misfit through identify() calls prior_conflicts with the fit's own residual,
    # Jacobian, prior and objective, and what it returns reaches FitQuality, result.json and the
    # line. (Positions 0.36 m off: a model error, for which the real diagnostic names none.)
    import dataclasses

    import vbisi.inverse._intervals as I
    from vbisi.app.workflows import result_document
    from vbisi.inverse.identify import identify
    from vbisi.inverse.objective import Measurement, Objective

    c = paper_case
    rng = np.random.default_rng(7)
    std = 0.05 * c.measurement.acc.std(axis=0)
    acc = c.measurement.acc + rng.standard_normal(c.measurement.acc.shape) * std
    prior = c.truth * np.random.default_rng(3).uniform(0.9, 1.1, c.truth.size)
    m = dataclasses.replace(c.measurement, acc=acc)
    obj = Objective(Measurement(m.t, m.x + 0.36, acc), c.known, highpass_hz=2.0, lowpass_per_m=3.0)
    real, seen = I.prior_conflicts, []

    def spy(res, jac, data_info, E, step, s2, prior_info, log_prior, theta, prior_c, fit, seed, **kw):
        out = real(res, jac, data_info, E, step, s2, prior_info, log_prior, theta, prior_c, fit, seed, **kw)
        seen.append((res.size, jac.shape, theta.size, prior_c.size, log_prior.n, kw["objective"], out))
        entry = {"group": "element", "factor": 2.0, "band": list(fit.band), "band_ratio": 1.1,
                 "band_p_value": 0.2, "data_gain": 3.0, "refit": True}  # fmt: skip
        return (entry,)

    monkeypatch.setattr(I, "prior_conflicts", spy)
    r = identify(obj, prior, rng=0, prior_sigma=0.12, noise_rms=std * 0.05)
    fit = r.extra["fit"]
    assert not fit.consistent and len(seen) == 1
    m_rows, shape, n_theta, n_prior, n_log, objective, out = seen[0]
    assert shape[0] == m_rows and n_theta == n_prior == n_log == c.truth.size and objective is not None
    assert out == ()  # the real diagnostic: a model error is nobody's prior
    assert fit.conflicts[0]["group"] == "element"
    assert result_document(r)["fit_quality"]["prior_conflict"] == list(fit.conflicts)
    assert "with [method] prior_sigma 'element' 2x wider the fit would be consistent" in fit.summary()
