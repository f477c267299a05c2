"""A joint fit's per-crossing Jacobian blocks on a Dask cluster (``JointObjective.executor``).

Three crossings of the paper's bridge by vbisi's own simulator over one road with GPS-biased
positions, their offsets free: the Jacobian by blocks computed on a two-worker cluster
(:class:`vbisi.app.cluster.RunMap`) is the one computed here, number for number, and a
crossing's work survives the trip to another process (pickled, it computes the same blocks).
"""

from __future__ import annotations

import cloudpickle
import numpy as np
import pytest

from _paper_campaign import simulated_runs
from vbisi.app.cluster import RunMap
from vbisi.inverse.joint import JointObjective, JointProblem, RunNuisance
from vbisi.inverse.nuisance import Nuisance

distributed = pytest.importorskip("dask.distributed")

BIASES = (0.35, -0.28, 0.5)
SPEEDS = (8.1, 10.0, 9.0)


@pytest.fixture(scope="module")
def problem():
    objs, truth, _ = simulated_runs(BIASES, SPEEDS)
    joint = JointObjective(objs, road="shared").reweighted([0.8, 1.0, 1.2])
    runs = [RunNuisance(o, Nuisance(offset="free", offset_sigma=0.5)) for o in objs]
    return joint, runs, np.concatenate([truth * 1.03, np.exp(-np.array(BIASES) + 0.01)])


def _blocks(joint, runs, x):
    problem = JointProblem(joint, runs)
    lo, hi = np.full(x.size, -5.0), np.full(x.size, 5.0)
    return problem, problem.structured_jac(x * 0.98, (lo, hi), scale=2.0)(np.log(1 / 0.98) * np.ones(x.size))


def test_the_blocks_on_a_cluster_are_the_blocks_here(problem):
    joint, runs, x = problem
    _, here = _blocks(joint, runs, x)
    with (
        distributed.LocalCluster(
            n_workers=2, threads_per_worker=1, processes=False, dashboard_address=None
        ) as c,
        distributed.Client(c) as client,
    ):
        there_joint = joint.like(joint.objectives)
        there_joint.executor = RunMap(client)
        _, there = _blocks(there_joint, runs, x)
        assert len(client.scheduler_info()["workers"]) == 2
    np.testing.assert_array_equal(there.dense(), here.dense())
    assert np.abs(here.dense()).max() > 0


def test_a_crossings_work_computes_the_same_blocks_after_pickling(problem):
    joint, runs, x = problem
    p, _ = _blocks(joint, runs, x)
    work = p._work[1]
    copy = cloudpickle.loads(cloudpickle.dumps(work))
    theta, values = p.split(x)
    t = joint.split(theta)[1]
    lo, hi = np.full(t.size, -5.0), np.full(t.size, 5.0)
    task = (1, values[1], t, t * 0.97, lo, hi, 1e-5, 1.5, None, np.inf, 0.07, True)
    a, b = work.jacobian(*task), copy.jacobian(*task)
    for u, v in zip(a, b, strict=True):
        np.testing.assert_array_equal(u, v)
    assert copy.road is not None and copy.road._objectives == ()  # not every crossing's data
