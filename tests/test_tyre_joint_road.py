"""The shared road of a joint fit that identifies the tyre damping (issue 27's campaigns).

With ``[prior] cu1, cu2`` a run's theta has 14 + Ne values, ``cu1, cu2`` last. The shared-road
block computes each run's road on the compiled path (:func:`vbisi.inverse.joint.road_rows`); it
must take each row's own tyre damping and agree with :meth:`Objective.road` (the plain path, the
definition), as it does for a run without tyre damping (tests/test_joint_road_speed.py). Data:
two crossings of a tyre-damped truck by the independent generator (:mod:`vbisi.synth.independent`,
not vbisi's simulator; tests/_tyre_cases.py): one crossing twice, the second copy's positions
0.3 m off.
"""

from __future__ import annotations

import numpy as np
import pytest

from _tyre_cases import BEAM, DAMPED, LEAD, independent_crossing
from vbisi.inverse.joint import JointObjective, road_rows
from vbisi.inverse.objective import Measurement, Objective
from vbisi.model.params import Known, pack
from vbisi.synth.independent_raw import exact_run

BIAS = 0.3
"""The second run's position error, m."""


@pytest.fixture(scope="module")
def runs():
    cols = exact_run(independent_crossing(), BEAM.length, lead=LEAD)
    x = np.column_stack([cols["x1"], cols["x2"]])
    acc = np.column_stack([cols[c] for c in ("acc_s1", "acc_s2", "acc_u1", "acc_u2")])
    known = Known.from_truth(DAMPED, BEAM, cu_identified=True)
    objs = [Objective(Measurement(cols["t"], x + b, acc), known) for b in (0.0, BIAS)]
    return objs, pack(DAMPED, BEAM, tyre_damping=True)


def test_each_runs_road_takes_its_rows_tyre_damping(runs):
    objs, truth = runs
    obj = objs[0]
    assert obj.backend == "numba" and obj.input == "direct" and obj.known.cu_identified
    thetas = np.tile(truth, (5, 1))
    thetas[1, -2:] *= (0.5, 2.0)  # the truth's bridge, other tyre dampings: one bridge profile
    thetas[2] *= np.random.default_rng(4).uniform(0.8, 1.25, truth.size)
    thetas[3, -1] = 0.0  # an identified tyre damping must be positive: infeasible
    thetas[4, 5] = 1.1 * obj.known.M  # mu1 + mu2 > M: infeasible
    fast = road_rows(obj, thetas)
    plain = road_rows(obj, thetas, compiled=False)
    for bad in (3, 4):
        assert np.all(np.isnan(fast[:, bad])) and np.all(np.isnan(plain[:, bad]))
    ok = [0, 1, 2]
    est = obj.road(thetas[1])
    np.testing.assert_array_equal(plain[:, 1], 0.5 * (est.R1 + est.R2))
    size = np.abs(plain[:, ok]).max()
    assert size > 1e-4  # a road of mm
    # the tyre damping changes the road (the lag of the direct input), so rows 0 and 1 differ
    assert np.abs(plain[:, 1] - plain[:, 0]).max() > 1e-3 * size
    np.testing.assert_allclose(fast[:, ok], plain[:, ok], rtol=0, atol=1e-10 * size)


def test_the_shared_road_block_with_identified_tyre_damping_is_the_plain_paths(runs):
    objs, truth = runs
    # the offsets 5 cm off the truth: the two runs' roads differ where the block compares them
    fast = JointObjective(objs, road="shared").with_offsets(np.array([0.0, -BIAS + 0.05]))
    plain = fast.like(fast.objectives)
    plain._road.compiled = False
    assert fast._road.compiled and fast.names[-2:] == ("cu1", "cu2")
    n = fast.size - fast._road.size
    theta = truth * 1.03
    a, b = plain.residual(theta)[n:], fast.residual(theta)[n:]
    assert np.all(np.isfinite(b)) and np.linalg.norm(a) > 0
    np.testing.assert_allclose(b, a, rtol=0, atol=1e-10 * np.abs(a).max())
    # a step in cu alone moves the block (the road is read through each run's tyre lag)
    theta2 = theta.copy()
    theta2[-2:] *= 2.0
    c = fast.residual(theta2)[n:]
    assert np.abs(c - b).max() > 1e-6 * np.abs(b).max()
    np.testing.assert_allclose(c, plain.residual(theta2)[n:], rtol=0, atol=1e-10 * np.abs(c).max())
