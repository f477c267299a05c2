"""The shared-road block on the compiled path (issue 25's scale): the same numbers as the plain one.

Three crossings of the paper's bridge by vbisi's own simulator over one road, at 8.1, 10 and
9 m/s with positions shifted by known GPS biases (the fixture of tests/test_joint_road.py, made
here again so that this file stands alone). Every quantity the joint fit takes from the road
is computed twice, once with each run's road from :meth:`Objective.road` (the plain NumPy path,
the definition) and once from :func:`vbisi.inverse.joint.road_rows`' compiled bridge profiles:

- each run's road, the block and the noise draws' block agree to 1e-10 of the road's size;
- the block's Jacobian (forward differences in every parameter, the offsets analytic) agrees
  to the size of a forward difference of rounding-level differences, and both agree with
  central differences of the block itself;
- ``interp_columns`` is :func:`numpy.interp` column by column, ends included.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from _paper_campaign import simulated_runs
from vbisi.inverse.compiled import axle_profiles
from vbisi.inverse.joint import JointObjective, JointProblem, RunNuisance, interp_columns, road_rows
from vbisi.inverse.nuisance import Nuisance

BIASES = (0.35, -0.28, 0.5)
SPEEDS = (8.1, 10.0, 9.0)


@pytest.fixture(scope="module")
def runs():
    return simulated_runs(BIASES, SPEEDS)[:2]


def _both(joint):
    """The same joint objective with the block's roads from the plain and the compiled path."""
    plain = joint.like(joint.objectives)
    plain._road.compiled = False
    assert joint._road.compiled
    return plain, joint


def test_each_runs_road_is_the_plain_paths(runs):
    objs, truth = runs
    rng = np.random.default_rng(3)
    thetas = truth * rng.uniform(0.8, 1.25, (6, truth.size))
    thetas[2, 5] = 1.1 * objs[0].known.M  # mu1 + mu2 > M: infeasible
    thetas[4] = thetas[0]
    thetas[4, 3] = 0.5 * thetas[0, 3]  # a cs, ks step: the bridge profile of row 0 ...
    thetas[5] = thetas[0]
    thetas[5, 7] = -1.0  # ... and an infeasible ku with that same bridge
    for obj in (objs[0], objs[1].with_offset(-0.28)):
        fast = road_rows(obj, thetas)
        plain = road_rows(obj, thetas, compiled=False)
        for bad in (2, 5):
            assert np.all(np.isnan(fast[:, bad])) and np.all(np.isnan(plain[:, bad]))
        ok = [0, 1, 3, 4]
        est = obj.road(thetas[0])
        np.testing.assert_array_equal(plain[:, 0], 0.5 * (est.R1 + est.R2))
        size = np.abs(plain[:, ok]).max()
        assert size > 1e-4  # a road of mm, not a vanishing one
        np.testing.assert_allclose(fast[:, ok], plain[:, ok], rtol=0, atol=1e-10 * size)
        # noise-only accelerations: the road of Objective.with_accelerations(noise, gravity=0)
        noise = rng.standard_normal(obj.measurement.acc.shape) * 0.01
        est = obj.with_accelerations(noise, gravity=0.0).road(thetas[1])
        nz = road_rows(obj, thetas[1], noise)[:, 0]
        ref = 0.5 * (est.R1 + est.R2)
        np.testing.assert_allclose(nz, ref, rtol=0, atol=1e-10 * np.abs(ref).max())
    profiles, ok = axle_profiles(objs[0].fast, thetas)
    assert ok.tolist() == [True, True, False, True, True, False]
    assert np.all(profiles[2] == 0.0) and np.abs(profiles[0]).max() > 0


def test_the_block_and_its_noise_draws_are_the_plain_paths(runs):
    objs, truth = runs
    plain, fast = _both(JointObjective(objs, road="shared").with_offsets(-np.array(BIASES) + 0.01))
    n = fast.size - fast._road.size
    theta = truth * 1.03
    a, b = plain.residual(theta)[n:], fast.residual(theta)[n:]
    assert np.linalg.norm(a) > 0
    np.testing.assert_allclose(b, a, rtol=0, atol=1e-10 * np.abs(a).max())
    for j in (plain, fast):
        j.noise_rms = np.full((3, 4), 0.01)
    Ea, Eb = plain.noise_samples(theta, 3, 7), fast.noise_samples(theta, 3, 7)
    np.testing.assert_allclose(Eb, Ea, rtol=0, atol=1e-10 * np.abs(Ea).max())
    ra, rb = plain.shared_road(theta), fast.shared_road(theta)
    np.testing.assert_allclose(rb.r, ra.r, rtol=0, atol=1e-10 * np.abs(ra.r).max())


def test_the_blocks_jacobian_is_the_plain_paths(runs):
    objs, truth = runs
    x = np.concatenate([truth, np.exp(-np.array(BIASES) + 0.01)])
    lo, hi = np.full(x.size, -5.0), np.full(x.size, 5.0)
    p = np.random.default_rng(1).normal(0.0, 0.02, x.size)
    jacs, problems = [], []
    for joint in _both(JointObjective(objs, road="shared")):
        nu = [RunNuisance(o, Nuisance(offset="free", offset_sigma=0.5)) for o in objs]
        problem = JointProblem(joint, nu)
        jacs.append(problem.least_squares_jac(x, (lo, hi))(p))
        problems.append(problem)
    rows = slice(problems[0].size - problems[0].joint._road.size, problems[0].size)
    a, b = jacs[0][rows], jacs[1][rows]
    # forward differences (step 1e-6) of roads that agree to ~1e-12 relative: ~1e-6 relative
    for k in range(x.size):
        scale = np.abs(a[:, k]).max()
        assert np.abs(b[:, k] - a[:, k]).max() <= 1e-4 * scale + 1e-12, k
    np.testing.assert_array_equal(jacs[1][: rows.start], jacs[0][: rows.start])  # the runs' own blocks
    # and both are the derivative of the block: central differences of the compiled residual
    problem = problems[1]
    xp = x * np.exp(p)
    for k in (12, 9, 5, 19, 21):  # EI_1, rhoA, mu1, two offsets
        h = 1e-4 if k >= 19 else 1e-5
        up, dn = xp.copy(), xp.copy()
        up[k] *= np.exp(h)
        dn[k] *= np.exp(-h)
        num = (problem.residual(up) - problem.residual(dn))[rows] / (2 * h)
        assert np.linalg.norm(b[:, k] - num) < 0.05 * np.linalg.norm(num), k


def test_interp_columns_is_numpys_interp():
    rng = np.random.default_rng(0)
    xp = np.sort(rng.uniform(0.0, 10.0, 40))
    fp = rng.standard_normal((40, 3))
    x = np.concatenate([[-1.0, xp[0]], rng.uniform(-0.5, 10.5, 50), [xp[-1], 11.0]])
    out = interp_columns(x, xp, fp)
    for k in range(3):
        np.testing.assert_allclose(out[:, k], np.interp(x, xp, fp[:, k]), rtol=0, atol=1e-14)


def test_a_crossing_at_another_offset_builds_no_new_compiled_residual(runs, monkeypatch):
    """JointProblem builds each crossing's compiled residual once; a trial offset moves it (only
    the axles' shape functions are rebuilt), with the residual of a fresh build."""
    import vbisi.inverse.compiled as compiled

    objs, truth = runs
    fresh = [dataclasses.replace(o) for o in objs]  # no compiled residual built yet
    nu = [RunNuisance(o, Nuisance(offset="free", offset_sigma=0.5)) for o in fresh]
    problem = JointProblem(JointObjective(fresh, road="shared"), nu)
    built = []
    init = compiled.FastResidual.__init__
    monkeypatch.setattr(compiled.FastResidual, "__init__", lambda self, o: built.append(1) or init(self, o))
    x = np.concatenate([truth, np.exp(-np.array(BIASES) + 0.02)])
    r = problem.residual(x)
    assert not built
    monkeypatch.undo()
    ref = [o.with_offset(v).residual(truth) for o, v in zip(objs, -np.array(BIASES) + 0.02, strict=True)]
    n = sum(o.grid.size for o in objs)
    w = problem.joint.sqrt_weights
    want = np.concatenate([s * q for s, q in zip(w, ref, strict=True)])
    np.testing.assert_allclose(r[:n], want, rtol=0, atol=1e-9 * np.abs(want).max())
