"""A joint fit of many crossings runs the ``"robust"`` starts on a subset of them (issue 25, scale).

Above :data:`vbisi.inverse.joint.START_SUBSET_ABOVE` crossings,
:func:`vbisi.inverse._optimizers.robust_by_subset` runs every start of ``"robust"`` on
:data:`~vbisi.inverse.joint.START_SUBSET` of them (:meth:`JointProblem.start_subset`), then the
full problem from the subset's best. Checked here, on a four-crossing campaign with the
thresholds lowered:

- the subset's problem is the full problem's part: with each crossing's own road its residual is
  the full residual's rows of those crossings at the embedded point, and its prior the full
  prior's marginal (the same cost where the other crossings' nuisances sit at their means);
- (slow) the fit by subset reaches the full ``"robust"`` fit's estimate, offsets and intervals,
  and its ``extra["runs"]`` are full-problem points as the modes check reads them.
"""

from __future__ import annotations

import numpy as np
import pytest

import vbisi.inverse.joint as joint_module
from _paper_campaign import joint_fits, simulated_runs
from vbisi.inverse.compiled import _axle_shapes
from vbisi.inverse.joint import JointObjective, JointProblem, RunNuisance
from vbisi.inverse.nuisance import Nuisance
from vbisi.inverse.prior import LogPrior
from vbisi.model.bridge import shape_values

BIASES = (0.35, -0.28, 0.5, -0.41)
"""m added to the true positions of each crossing (its GPS bias)."""
SPEEDS = (8.1, 10.0, 9.0, 7.4)


@pytest.fixture(scope="module")
def campaign():
    return simulated_runs(BIASES, SPEEDS)[:2]


def _problem(objs, road):
    joint = JointObjective(objs, road=road).reweighted([0.7, 1.0, 1.3, 0.9])
    runs = [RunNuisance(o, Nuisance(offset="free", offset_sigma=0.5)) for o in joint.objectives]
    runs[1] = RunNuisance(joint.objectives[1], Nuisance(offset=-0.28))  # one offset fixed
    return JointProblem(joint, runs)


def test_no_subset_at_or_below_the_threshold(campaign):
    objs, truth = campaign
    problem = _problem(objs, "shared")
    x = np.concatenate([truth, np.ones(problem.n_nuisance)])
    assert joint_module.START_SUBSET_ABOVE >= len(objs)
    assert problem.start_subset(x, x, None) is None


def test_the_subset_is_the_full_problems_part(campaign, monkeypatch):
    objs, truth = campaign
    monkeypatch.setattr(joint_module, "START_SUBSET_ABOVE", 3)
    monkeypatch.setattr(joint_module, "START_SUBSET", 2)
    problem = _problem(objs, "own")
    names = problem.names
    sigma = np.r_[np.full(problem.n_theta, 0.3), np.full(problem.n_nuisance, 0.5)]
    log_prior = LogPrior.independent(names, sigma)
    prior = np.concatenate([truth, np.ones(problem.n_nuisance)])
    start = prior * 1.01
    sub, sub_prior, sub_start, sub_log_prior, embed, info = problem.start_subset(prior, start, log_prior)
    assert info == {"runs": [0, 3], "of": 4}
    assert sub.joint.n_runs == 2 and sub.n_nuisance == 2  # crossings 0 and 3, both offsets free
    np.testing.assert_array_equal(sub_prior, np.r_[truth, 1.0, 1.0])
    np.testing.assert_array_equal(sub_start, np.r_[truth * 1.01, 1.01, 1.01])
    # A point of the subset: its crossings' offsets moved, the theta moved.
    x_sub = np.r_[truth * 1.02, np.exp([-0.3, 0.4])]
    x = embed(x_sub)
    np.testing.assert_array_equal(x, np.r_[truth * 1.02, np.exp(-0.3), 1.0, np.exp(0.4)])
    base = np.r_[truth, 1.1, 1.2, 1.3]  # the other crossing's nuisances from a full vector
    np.testing.assert_array_equal(embed(x_sub, base), np.r_[x_sub[:-2], np.exp(-0.3), 1.2, np.exp(0.4)])
    # Each crossing's own road: the subset's residual is the full one's rows of its crossings.
    full = problem.residual(x)
    slices = problem.joint.run_slices()
    np.testing.assert_array_equal(sub.residual(x_sub), np.concatenate([full[slices[0]], full[slices[3]]]))
    # The marginal prior: the same cost where the other crossings' nuisances are at their means.
    p_sub, p = np.log(x_sub / sub_prior), np.log(x / prior)
    assert sub_log_prior.names == tuple(names[k] for k in (*range(problem.n_theta), -3, -1))
    assert sub_log_prior.cost(p_sub) == pytest.approx(log_prior.cost(p), rel=1e-14)


@pytest.mark.slow
def test_a_fit_by_subset_reaches_the_full_fit(campaign, monkeypatch):
    objs, truth = campaign
    prior = truth * np.random.default_rng(5).uniform(0.9, 1.1, truth.size)
    fits = joint_fits(
        objs,
        prior,
        monkeypatch,
        {
            "full": {"START_SUBSET_ABOVE": 10**6, "START_SUBSET": 2},
            "subset": {"START_SUBSET_ABOVE": 3, "START_SUBSET": 2},
        },
    )
    a, b = fits["full"], fits["subset"]
    assert a.success and b.success
    assert "start_subset" not in a.extra
    assert {k: b.extra["start_subset"][k] for k in ("runs", "of")} == {"runs": [0, 3], "of": 4}
    assert 0 < b.extra["start_subset"]["nfev"] < b.nfev
    # Both reach the one optimum: the estimate and the offsets within 0.1 posterior sd (the
    # TRF stops where the forward differences' noise stops it, from another start).
    ua, ub = a.uncertainty, b.uncertainty
    sd = np.array([ua["parameters"][k]["std_log"] for k in a.names])
    assert np.max(np.abs(np.log(b.x / a.x)) / sd) < 0.1
    osd = np.array([a.extra["nuisance"][f"offset_m[{i}]"]["std"] for i in range(len(objs))])
    assert np.max(np.abs(np.array(a.run_offsets) - np.array(b.run_offsets)) / osd) < 0.1
    sdb = np.array([ub["parameters"][k]["std_log"] for k in b.names])
    np.testing.assert_allclose(sdb, sd, rtol=0.02)
    # The runs: full-problem points, the refitted one the best, its MAP cost the full fit's.
    size = a.theta_joint.size + len(objs)
    runs = b.extra["runs"]
    assert all(np.asarray(r["theta"]).shape == (size,) for r in runs)
    assert runs[0]["refit"] and runs[0]["map_cost"] == min(r["map_cost"] for r in runs)
    best = [min(r["map_cost"] for r in f.extra["runs"]) for f in (a, b)]
    assert best[1] == pytest.approx(best[0], abs=0.05)
    assert all(np.isfinite(r["map_cost"]) and np.isfinite(r["subset_map_cost"]) for r in runs)


def test_the_shape_functions_interpolate_a_cubic_and_its_slope():
    # Hermite shape functions reproduce any cubic on an element from its nodal values and slopes.
    length, ne = 20.0, 7
    l = length / ne
    x = np.r_[np.linspace(-1.0, 21.0, 301), 0.0, length, 3 * l]
    dofs, N, dN = shape_values(x, length, ne, rigid_nodes=())  # no support: every DOF free
    assert dofs.min() >= 0
    c = np.array([0.3, -1.2, 0.45, -0.02])
    y = np.polynomial.polynomial.polyval(np.arange(ne + 1) * l, c)
    dy = np.polynomial.polynomial.polyval(np.arange(ne + 1) * l, np.polynomial.polynomial.polyder(c))
    nodal = np.column_stack([y, dy]).ravel()
    on = (x >= 0) & (x <= length)
    P = np.polynomial.polynomial
    np.testing.assert_allclose(np.sum(N * nodal[dofs], axis=1)[on], P.polyval(x[on], c), rtol=0, atol=1e-12)
    np.testing.assert_allclose(np.sum(dN * nodal[dofs], axis=1)[on],
                               np.polynomial.polynomial.polyval(x[on], np.polynomial.polynomial.polyder(c)),
                               rtol=0, atol=1e-12)  # fmt: skip
    assert np.all(N[~on] == 0.0) and np.all(dN[~on] == 0.0)
    d2, N2, none = shape_values(x, length, ne, rigid_nodes=(), derivatives=False)
    assert none is None
    np.testing.assert_array_equal(d2, dofs)
    np.testing.assert_array_equal(N2, N)


def test_the_axles_shapes_are_each_axles_shape_values(campaign):
    # Both axles in one call: each axle's elements and values as shape_values gives them alone.
    objs, _ = campaign
    known = objs[0].known
    x = objs[0].measurement.x + 0.123
    shapes, k_start, k_stop = _axle_shapes(x, known, objs[0].fast._consts[17])
    for i in range(2):
        dofs, N, _ = shape_values(x[:, i], known.length, known.n_elements, known.rigid_nodes)
        np.testing.assert_array_equal(shapes[2 * i + 1], N)
        e = shapes[2 * i]
        ref = shape_values((e + 0.5) * known.length / known.n_elements, known.length, known.n_elements,
                           known.rigid_nodes)[0]  # fmt: skip
        np.testing.assert_array_equal(ref, dofs)  # the same element
    on = np.flatnonzero(np.any(shapes[1] != 0, axis=1) | np.any(shapes[3] != 0, axis=1))
    assert (k_start, k_stop) == (on[0] - 1, on[-1] + 1)
