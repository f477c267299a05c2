"""Per-crossing position offsets in a joint identification, on the independent generator (issue 11).

Three short crossings of the 20 m bridge by the stiff truck of :mod:`vbisi.experiments.robustness`, made
by :mod:`vbisi.synth.independent` (a monolithic full-FE model that is not the identification's), at
three speeds over one road, each with its own white acceleration noise and its own along-track
position error: the positions handed to identification are the true ones shifted by +0.30,
-0.25 and +0.15 m (a GPS bias per crossing), so that the true offsets (axles further along
than the positions say) are -0.30, +0.25 and -0.15 m. The joint fit (one bridge, one vehicle,
a free offset per crossing under N(0, 0.5^2)) must find every offset within its 95 % interval,
with an interval that the data, not the prior, made (std below half the prior's), and f1
better than the worst of the three crossings identified alone with their own free offset.
"""

from __future__ import annotations

import numpy as np
import pytest

from _generator_campaign import generator_crossings
from vbisi.experiments import robustness as R
from vbisi.inverse.identify import Nuisance, identify
from vbisi.inverse.joint import JointObjective
from vbisi.inverse.objective import Objective

SHIFTS = (0.30, -0.25, 0.15)
"""m added to the true axle positions of each crossing (its GPS bias)."""
SPEEDS = (8.1, 9.0, 7.4)
NOISE = 0.2 * np.array(R.NOISE)
SIGMA = 0.5


@pytest.fixture(scope="module")
def crossings():
    measured, truth, f1, known = generator_crossings(
        SHIFTS, SPEEDS, NOISE, road_seed=7, noise_seed=100, source="crossing"
    )
    objs = [Objective(m, known) for m in measured]
    prior = truth * np.random.default_rng(5).uniform(0.8, 1.2, truth.size)
    return objs, prior, f1


@pytest.mark.slow
def test_joint_fit_recovers_each_crossings_offset_and_beats_the_worst_single(crossings):
    objs, prior, f1 = crossings
    nu = Nuisance(offset="free", offset_sigma=SIGMA)
    singles = [identify(o, prior, rng=0, noise_rms=NOISE, nuisance=nu) for o in objs]
    worst = max(abs(s.frequencies_hz[0] / f1 - 1) for s in singles)
    joint = identify(JointObjective(objs), prior, rng=0, noise_rms=NOISE, nuisance=nu)
    for i, shift in enumerate(SHIFTS):
        off = joint.extra["nuisance"][f"offset_m[{i}]"]
        lo, hi = off["ci95"]
        assert lo < -shift < hi, (i, off)
        assert 0 < off["std"] < 0.5 * SIGMA, (i, off)
        assert joint.run_offsets[i] == off["value"]
    assert abs(joint.frequencies_hz[0] / f1 - 1) < worst
    lo, hi = joint.uncertainty["f1_hz"]["ci95"]
    assert lo < f1 < hi
    assert joint.extra["fit_quality"] is not None
