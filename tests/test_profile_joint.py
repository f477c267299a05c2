"""The profile check of f1's interval for a joint fit (:func:`vbisi.inverse.profile.profile_f1`
with ``n_theta``: the vector refitted is the shared theta and each crossing's free nuisance).

A closed form of two "crossings", each one residual row ``a_i (exp(k (u + v_i)) - 1)`` (``k = 0``:
``a_i (u + v_i)``) of ``u = log f1(theta) - log f1*`` and its own nuisance ``v_i`` (log of the
vector's entry, a Gaussian prior of log-sd ``S`` about 0, as a joint problem's nuisance rows).
The MAP cost is ``sum_i [(r_i / sigma)^2 + (v_i / S)^2]``, minimal (zero) at ``u = v = 0``, the
estimate; its profile in f1 is the sum over the crossings of a one-dimensional minimum over
``v_i``, computed here by :func:`scipy.optimize.minimize_scalar` independently of the check.
Linear (``k = 0``) the cost is quadratic and the Laplace interval exact (the check changes
nothing); with ``k = 3`` the valley is flatter below the estimate, where the Laplace interval is
too narrow (the check must find the profile's end there and hold a truth the Laplace interval
missed). Then :func:`vbisi.inverse.identify._joint_result`'s call of the check on a joint fit of
two crossings of the independent generator (slow).
"""

from __future__ import annotations

import copy

import numpy as np
import pytest
import scipy.optimize

from vbisi.inverse._intervals import laplace_uncertainty
from vbisi.inverse.identifiability import derived_log_gradients, log_modal
from vbisi.inverse.noise import NoiseModel
from vbisi.inverse.prior import LogPrior
from vbisi.inverse.profile import PROFILE_LEVEL, PROFILE_TOL, profile_f1
from vbisi.model.params import PAPER_BEAM, PAPER_VEHICLE, Known, pack

KNOWN = Known.from_truth(PAPER_VEHICLE, PAPER_BEAM)
THETA = pack(PAPER_VEHICLE, PAPER_BEAM)
N_THETA = THETA.size
LF0 = log_modal(THETA, KNOWN)[0]
SIGMA = 0.01
"""The rows' noise standard deviation (s2 = SIGMA^2)."""
S = 0.1
"""The nuisances' prior log-sd."""
WIDE = 10.0
"""Theta's prior log-sd, each parameter independent: wide, so that its share of the profile,
``u^2 / (g' Sigma g)`` with ``g`` log f1's gradient (~0.002 at the ends), is far below the
check's tolerance (with none, the pseudo-inverse of the singular theta block would not be the
marginal of the nuisances integrated out)."""
A = (0.02, 0.025)
"""Each crossing's amplitude (1.96 sigma / (a k) near 0.3 at k = 3: a Laplace half-width in u of
about 0.27 once the nuisances are integrated out)."""


def _u(theta) -> float:
    return log_modal(np.asarray(theta, dtype=float)[:N_THETA], KNOWN)[0] - LF0


def _row(a: float, k: float, w: float) -> float:
    return a * np.expm1(k * w) if k else a * w


class TwoCrossings:
    """The joint vector ``[theta, exp(v_1), exp(v_2)]``'s residual, one row per crossing."""

    def __init__(self, k: float):
        self.k = k
        self.known = KNOWN
        self.names = [f"p{i}" for i in range(N_THETA)] + ["v[0]", "v[1]"]
        self.grid = np.arange(2.0)
        self.input = "direct"

    def residual(self, x):
        u, v = _u(x), np.log(np.asarray(x, dtype=float)[N_THETA:])
        return np.array([_row(a, self.k, u + vi) for a, vi in zip(A, v, strict=True)])

    def __call__(self, x) -> float:
        r = self.residual(x)
        return float(r @ r)


class AtNuisances:
    """The residual of theta alone with the nuisances at the estimate's (``v = 0``), as
    :func:`laplace_uncertainty` takes a joint fit's (the nuisances as columns beside it)."""

    def __init__(self, joint: TwoCrossings):
        self.joint, self.known, self.grid, self.input = joint, KNOWN, joint.grid, "direct"
        self.names = joint.names[:N_THETA]

    def residual(self, theta):
        return self.joint.residual(np.concatenate([theta, np.ones(2)]))

    def __call__(self, theta) -> float:
        r = self.residual(theta)
        return float(r @ r)


THETA_PRIOR = LogPrior.independent([f"p{i}" for i in range(N_THETA)], WIDE)
PRIOR_VAR_F1 = WIDE**2 * float(np.sum(derived_log_gradients(THETA, KNOWN)["f1_hz"][1] ** 2))
"""log f1's prior variance, ``g' Sigma g``."""


def _case(k: float):
    """The joint objective, its Laplace intervals (the nuisances' columns ``d r / d v_i = a_i k``,
    ``a_i`` where linear) and the prior of the joint vector (theta's, extended by the
    nuisances' rows as :func:`vbisi.inverse.identify._identify_many` extends it)."""
    joint = TwoCrossings(k)
    cols = [
        (f"v[{i}]", 0.0, np.eye(2)[i] * a * (k if k else 1.0), S) for i, a in enumerate(A)
    ]  # fmt: skip
    noise = NoiseModel(np.zeros(4), 2 * SIGMA**2, 2.0, 0)  # s2 = expected J / n_eff = SIGMA^2
    unc, _ = laplace_uncertainty(AtNuisances(joint), THETA, THETA, THETA_PRIOR, noise, nuisance_cols=cols)
    return joint, unc, THETA_PRIOR.extended(joint.names[N_THETA:], S)


def _profile(u: float, k: float) -> float:
    """The profile of the MAP cost at ``u``: each crossing's minimum over its ``v`` (exact),
    and theta's prior at the least-norm theta of that f1 (linearised; ~0.002 at the ends)."""
    total = u**2 / PRIOR_VAR_F1
    for a in A:
        res = scipy.optimize.minimize_scalar(
            lambda v, a=a: (_row(a, k, u + v) / SIGMA) ** 2 + (v / S) ** 2,
            bounds=(-1.0, 1.0), method="bounded", options={"xatol": 1e-10},
        )  # fmt: skip
        total += res.fun
    return total


def _check(joint, unc, log_prior):
    x = np.concatenate([THETA, np.ones(2)])
    prior_x = np.concatenate([THETA, np.ones(2)])
    return profile_f1(unc, joint, x, prior_x, log_prior, SIGMA**2, n_theta=N_THETA)


def test_laplace_width_is_the_quadratic_profile_with_the_nuisances_integrated():
    # Linear rows: the profile is u^2 sum_i 1 / (sigma^2 / a_i^2 + S^2) (each v_i minimised
    # out), so the Laplace 95 % half-width in u is 1.96 / sqrt(that sum).
    _, unc, _ = _case(0.0)
    half = 1.96 / np.sqrt(sum(1.0 / (SIGMA**2 / a**2 + S**2) for a in A) + 1.0 / PRIOR_VAR_F1)
    lo, hi = unc["f1_hz"]["ci95"]
    assert np.log(hi) - LF0 == pytest.approx(half, rel=1e-3)
    assert np.log(lo) - LF0 == pytest.approx(-half, rel=1e-3)
    assert _profile(half, 0.0) == pytest.approx(1.96**2, rel=1e-6)


def test_a_quadratic_joint_valley_changes_nothing():
    joint, unc, log_prior = _case(0.0)
    before = copy.deepcopy(unc)
    _check(joint, unc, log_prior)
    info = unc.pop("profile")
    assert not info["widened"]
    for end in info["ends"].values():
        assert end["laplace_rise"] == pytest.approx(1.96**2, abs=PROFILE_TOL)
    assert unc == before  # bit for bit, but the record


def test_a_joint_valley_flatter_below_is_widened_to_the_profile_end():
    k = 3.0
    joint, unc, log_prior = _case(k)
    lo0, hi0 = unc["f1_hz"]["ci95"]
    u_lo0 = np.log(lo0) - LF0
    # the exact profile's lower end (where it reaches the level) and a truth between it and
    # Laplace's: the interval before the check misses it
    u_exact = scipy.optimize.brentq(lambda u: _profile(u, k) - PROFILE_LEVEL, -1.0, 0.0)
    assert u_exact < u_lo0 and _profile(u_lo0, k) < PROFILE_LEVEL - PROFILE_TOL
    truth = float(np.exp(LF0 + 0.5 * (u_exact + u_lo0)))
    assert not lo0 <= truth <= hi0
    upper_before = hi0
    _check(joint, unc, log_prior)
    info = unc["profile"]
    assert info["widened"] and info["ends"]["lower"]["moved"] and not info["ends"]["upper"]["moved"]
    assert info["ends"]["lower"]["laplace_rise"] == pytest.approx(_profile(u_lo0, k), abs=0.05)
    lo, hi = unc["f1_hz"]["ci95"]
    assert abs(_profile(np.log(lo) - LF0, k) - PROFILE_LEVEL) <= PROFILE_TOL
    assert np.log(lo) - LF0 == pytest.approx(u_exact, abs=0.02 * abs(u_exact))
    assert hi == upper_before and lo <= truth <= hi
    assert unc["f1_hz"]["determined"]  # re-marked: the data still carry most of f1


@pytest.mark.slow
def test_a_joint_fit_is_profiled_after_its_modes(monkeypatch):
    # The call's wiring (vbisi's own simulator here makes a campaign for the mechanics, not a
    # truth): the same joint fit with and without the check. The record's Laplace ends are the
    # unchecked fit's interval, and the check only widens: where it moved no end, every other
    # entry is the unchecked one's bit for bit; where it moved one, every interval holds the
    # unchecked one's.
    import vbisi.inverse.identify as identify_module
    from _paper_campaign import simulated_runs
    from vbisi.inverse.joint import JointObjective
    from vbisi.inverse.nuisance import Nuisance

    objs, truth, _ = simulated_runs((0.35, -0.28), (8.1, 10.0))
    prior = truth * np.random.default_rng(5).uniform(0.85, 1.15, truth.size)
    fits = {}
    for on in (False, True):
        monkeypatch.setattr(identify_module, "JOINT_PROFILE", on)
        fits[on] = identify_module.identify(
            JointObjective(objs, road="shared"), prior, rng=0, noise_rms=np.full(4, 0.002),
            nuisance=Nuisance(offset="free", offset_sigma=0.5),
        )  # fmt: skip
    before, after = fits[False].uncertainty, copy.deepcopy(fits[True].uncertainty)
    np.testing.assert_array_equal(fits[False].x, fits[True].x)
    assert "profile" not in before and before["f1_hz"]["determined"]
    info = after.pop("profile")
    assert [e["laplace_f1_hz"] for e in info["ends"].values()] == before["f1_hz"]["ci95"]
    assert info["nfev"] > 0 and info["refits"] >= 2
    if not info["widened"]:
        assert after == before
    else:
        for group in ("parameters", "derived"):
            for name, entry in before[group].items():
                lo, hi = after[group][name]["ci95"]
                assert lo <= entry["ci95"][0] and entry["ci95"][1] <= hi
