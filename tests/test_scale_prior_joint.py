"""(slow) The runs' common speed scale in a shared-road joint fit of the independent generator:
the scales' intervals hold a mean that no datum sees (vbisi.inverse._intervals' common component,
docs/robustness.md "Positions that drift within a crossing")."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import scipy.stats

from _generator_campaign import generator_crossings
from _paper_campaign import identification_config
from vbisi.app.workflows import make_objective

SCALES = 1 + 1e-3 * np.array([-5.77, -1.41, 1.73, -4.71])
"""True speed scales: L30 smooth c2's first four runs' (joint_acceptance.py --drift-shape's
linear parts), whose mean (-2.5e-3) is 3.4 of the independent priors' sd for it (0.75e-3)."""
SIGMA = 1.5e-3
"""Each scale's prior sd (vbisi.field.track.DRIFT_SCALE_SIGMA)."""


def _measured(obj, s: float):
    """Positions whose distance travelled about mid-span is off by ``1 / s``."""
    m = obj.measurement
    mid = 0.5 * obj.known.length
    xbar = m.x.mean(axis=1, keepdims=True)
    return dataclasses.replace(m, x=mid + (xbar - mid) / s + (m.x - xbar))


@pytest.mark.slow
def test_the_scales_intervals_hold_their_unseen_mean():
    from vbisi.experiments import robustness as R
    from vbisi.inverse.identify import identify
    from vbisi.inverse.joint import JointObjective
    from vbisi.inverse.nuisance import Nuisance

    noise = 0.5 * np.array(R.NOISE)
    measured, truth, f1, known = generator_crossings(
        (0.42, -0.31, 0.22, -0.55), (8.1, 9.6, 7.4, 8.8), noise, road_seed=11, noise_seed=40, band=(0.01, 1.0)
    )
    config = identification_config(known)
    objs = [
        make_objective(_measured(make_objective(m, config), s), config)
        for m, s in zip(measured, SCALES, strict=True)
    ]
    prior = truth * np.random.default_rng(3).uniform(0.8, 1.2, truth.size)
    nu = Nuisance(offset="free", offset_sigma=0.5, speed_scale="free", speed_scale_sigma=SIGMA)
    out = identify(JointObjective(objs, road="shared"), prior, rng=0, noise_rms=noise, nuisance=nu)
    est = [out.extra["nuisance"][f"speed_scale[{i}]"] for i in range(SCALES.size)]
    values = np.array([e["value"] for e in est])
    # the case: the fit sees the differences, not the mean, which the priors alone put 3 sds off
    n = SCALES.size
    err = values.mean() - SCALES.mean()
    assert abs(err) > 1.96 * SIGMA / np.sqrt(n)
    # the runs' spread says how far the mean can be: every interval holds its scale, and their
    # mean's sd is Student-t's (3 degrees of freedom) over sqrt(N), the spread's
    for i, (e, s) in enumerate(zip(est, SCALES, strict=True)):
        assert e["ci95"][0] < s < e["ci95"][1], (i, e, s)
    sd = np.array([e["std"] for e in est])
    corr = np.eye(n)
    for i in range(n):
        for j in range(n):
            if i != j:
                corr[i, j] = est[i]["correlation"][f"speed_scale[{j}]"]
    mean_sd = np.sqrt((corr * np.outer(sd, sd)).sum()) / n
    tau = scipy.stats.t.ppf(0.975, n - 1) / scipy.stats.norm.ppf(0.975)
    assert mean_sd == pytest.approx(tau * np.std(values, ddof=1) / np.sqrt(n), rel=0.05)
    lo, hi = out.uncertainty["f1_hz"]["ci95"]
    assert lo < f1 < hi
