"""A shared-road joint fit by blocks (issue 25's scale): the same fit as the dense one.

From :data:`vbisi.inverse.joint.STRUCTURED_RUNS` crossings the least squares of a joint problem
takes its Jacobian by blocks (:class:`~vbisi.inverse.joint.JointJacobian`, the shared-road block
by runs: :class:`~vbisi.inverse.joint.RoadJacobian`) and steps by scipy's TRF from ``J'J`` and
``J'f`` (:func:`vbisi.inverse._optimizers.trf_blocks`). Checked here:

- the blocks' ``J'J``, ``J'f`` and ``J v`` are the dense Jacobian's (itself checked against
  differences of the residual in tests/test_joint_road.py), to rounding;
- ``trf_blocks`` takes scipy's own TRF steps (the peer): on a bounded curve fit, the same
  iterates, evaluations and minimum as :func:`scipy.optimize.least_squares`;
- (slow) a four-crossing campaign by vbisi's simulator over one road with GPS-biased positions,
  identified both ways: the same estimate, offsets and intervals.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import scipy.optimize

from _paper_campaign import joint_fits, simulated_runs
from vbisi.inverse._optimizers import trf_blocks
from vbisi.inverse.joint import JointObjective, JointProblem, RunNuisance
from vbisi.inverse.nuisance import Nuisance

BIASES = (0.35, -0.28, 0.5, -0.41)
"""m added to the true positions of each crossing (its GPS bias)."""
SPEEDS = (8.1, 10.0, 9.0, 7.4)


@pytest.fixture(scope="module")
def campaign():
    return simulated_runs(BIASES, SPEEDS)[:2]


@pytest.mark.parametrize(("road", "lines"), [("shared", ()), ("own", ()), ("shared", (13.0, 7.4))])
def test_the_blocks_products_are_the_dense_jacobians(campaign, road, lines):
    """(With engine lines, their residue fitted out of each run's residual and of the shared
    road's block: the blocks' products with ``(I - QQ')`` as the dense Jacobian's.)"""
    objs, truth = campaign
    objs = [dataclasses.replace(o, lines_hz=lines) for o in objs]
    joint = JointObjective(objs[:3], road=road)
    road_lines = joint._road is not None and joint._road.stacked_lines(joint.sqrt_weights) is not None
    assert road_lines == bool(lines)
    joint = joint.reweighted([0.7, 1.0, 1.3])  # unequal weights: the road block's c_i differ
    runs = [RunNuisance(o, Nuisance(offset="free", offset_sigma=0.5)) for o in joint.objectives]
    runs[1] = RunNuisance(joint.objectives[1], Nuisance(offset=-0.28))  # one offset fixed
    problem = JointProblem(joint, runs)
    x = np.concatenate([truth * 1.02, np.exp([-0.34, 0.49])])
    prior = x * 0.97
    lo, hi = np.full(x.size, -5.0), np.full(x.size, 5.0)
    extra = lambda p: 3.0 * p[:4]  # noqa: E731 - prior-like rows
    blocks = problem.structured_jac(prior, (lo, hi), scale=2.0, extra=extra)(np.log(x / prior))
    D = blocks.dense()
    assert D.shape == (joint.size + 4, x.size)
    np.testing.assert_array_equal(D, problem.least_squares_jac(prior, (lo, hi), scale=2.0, extra=extra)(
        np.log(x / prior)))  # fmt: skip
    assert (blocks.road is not None) == (road == "shared")
    rng = np.random.default_rng(1)
    f, v = rng.standard_normal(D.shape[0]), rng.standard_normal(D.shape[1])
    G = D.T @ D
    np.testing.assert_allclose(blocks.gram(), G, rtol=0, atol=1e-10 * np.abs(G).max())
    np.testing.assert_allclose(blocks.rmatvec(f), D.T @ f, rtol=0, atol=1e-10 * np.abs(D.T @ f).max())
    np.testing.assert_allclose(blocks.matvec(v), D @ v, rtol=0, atol=1e-10 * np.abs(D @ v).max())


class _Dense:
    """A dense Jacobian as trf_blocks reads one (its Gram and transpose products)."""

    def __init__(self, J):
        self.J = J

    def gram(self):
        return self.J.T @ self.J

    def rmatvec(self, f):
        return self.J.T @ f


def test_trf_blocks_takes_scipys_trf_steps():
    # A bounded, badly scaled curve fit (one bound active at the minimum): y = a exp(-b t) + c sin(w t).
    t = np.linspace(0.0, 4.0, 200)
    y = (
        2.0 * np.exp(-1.3 * t)
        + 0.5 * np.sin(3.1 * t)
        + 0.01 * np.random.default_rng(0).standard_normal(t.size)
    )

    def fun(p):
        a, b, c, w = p
        return a * np.exp(-b * t) + c * np.sin(w * t) - y

    def jac(p):
        a, b, c, w = p
        e = np.exp(-b * t)
        return np.column_stack([e, -a * t * e, np.sin(w * t), c * t * np.cos(w * t)])

    lo, hi = np.array([0.0, 0.0, 0.0, 2.0]), np.array([10.0, 5.0, 0.45, 5.0])
    p0 = np.array([1.0, 0.5, 0.2, 2.8])
    ref = scipy.optimize.least_squares(
        fun, p0, jac=jac, bounds=(lo, hi), method="trf", x_scale=1.0, ftol=1e-15, xtol=1e-15, gtol=1e-15,
        max_nfev=200,
    )  # fmt: skip
    calls = []

    def counted(p):
        calls.append(np.array(p))
        return fun(p)

    x, f, nfev, njev, status, message = trf_blocks(counted, lambda p: _Dense(jac(p)), p0, lo, hi, 1e-15, 200)
    assert ref.x[2] == pytest.approx(0.45, abs=1e-12)  # the bound holds c: a reflective step was taken
    np.testing.assert_allclose(x, ref.x, rtol=1e-9)
    assert (nfev, njev, status, message) == (ref.nfev, ref.njev, ref.status, ref.message)
    np.testing.assert_allclose(f, ref.fun, rtol=0, atol=1e-12)
    budget = trf_blocks(fun, lambda p: _Dense(jac(p)), p0, lo, hi, 1e-15, 3)
    assert budget[2] == 3 and budget[4] == 0  # out of evaluations: status 0


@pytest.mark.slow
def test_a_campaign_fits_the_same_by_blocks_as_dense(campaign, monkeypatch):
    objs, truth = campaign
    prior = truth * np.random.default_rng(5).uniform(0.9, 1.1, truth.size)
    fits = joint_fits(
        objs, prior, monkeypatch, {"dense": {"STRUCTURED_RUNS": 10**6}, "blocks": {"STRUCTURED_RUNS": 2}}
    )
    a, b = fits["dense"], fits["blocks"]
    assert a.success and b.success
    # The two paths take the same TRF steps but for rounding (J'J instead of J's SVD); at
    # xtol = 1e-15 a run ends where the forward-difference Jacobian's own noise stops it. The
    # run from the given start: the same estimate to 1e-3 of each posterior standard deviation
    # (seen: 5e-4) and the same MAP cost (chi-square units) to 1e-4 (seen: 1.4e-6).
    ua, ub = a.uncertainty, b.uncertainty
    sd = np.array([ua["parameters"][k]["std_log"] for k in a.names])
    ga, gb = a.extra["runs"][0], b.extra["runs"][0]
    assert ga["start"] == gb["start"] == "given"
    n = sd.size
    assert np.max(np.abs(np.log(gb["theta"][:n] / ga["theta"][:n])) / sd) < 1e-3
    assert gb["map_cost"] == pytest.approx(ga["map_cost"], abs=1e-4)
    # The fits: the least MAP cost of four starts whose optima lie in a valley flat to 2.2e-3
    # (seen, since the shared road's grid follows the registration), where rounding lets one
    # start's run stop 1e-3 lower on one path than on the other: the estimates agree to 1e-2
    # of each posterior sd (seen: 2.9e-3), far inside any interval, their MAP costs within the
    # valley's spread of the runs on one path.
    assert np.max(np.abs(np.log(b.x / a.x)) / sd) < 1e-2
    oa, ob = np.array(a.run_offsets), np.array(b.run_offsets)
    osd = np.array([a.extra["nuisance"][f"offset_m[{i}]"]["std"] for i in range(len(objs))])
    assert np.max(np.abs(oa - ob) / osd) < 1e-2
    np.testing.assert_allclose(oa, -np.array(BIASES), atol=0.01)  # and both are right
    costs = [min(r["map_cost"] for r in f.extra["runs"]) for f in (a, b)]
    spread = np.ptp([r["map_cost"] for r in a.extra["runs"]])
    assert abs(costs[1] - costs[0]) <= spread
    # The intervals: the same Laplace covariance (the same columns at nearly the same point).
    sdb = np.array([ub["parameters"][k]["std_log"] for k in b.names])
    np.testing.assert_allclose(sdb, sd, rtol=1e-3)
    ca, cb = np.array(ua["covariance_log"]), np.array(ub["covariance_log"])
    np.testing.assert_allclose(cb, ca, rtol=0, atol=1e-3 * np.abs(ca).max())
    for i in range(len(objs)):
        k = f"offset_m[{i}]"
        assert b.extra["nuisance"][k]["std"] == pytest.approx(a.extra["nuisance"][k]["std"], rel=1e-3)
