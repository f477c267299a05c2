"""A speed scale and a drift per crossing in a shared-road joint fit: positions that drift within
a run (issue 25).

- the shared-road block reads a run's road at its scaled and drifted positions: runs whose
  positions carry a known distance scale error and quadratic drift give a block at the truth far
  below the block with the scale alone, and that far below the block at scale 1; the block's
  scale and drift columns (analytic: the road's slope times the position's derivative) agree with
  central differences of the residual;
- the two axles' roads are registered against each other under a run's scale: at the true scales
  the runs' own residuals (``R1 - R2``) fall to the exact data's, where without the registration
  the wheelbase's stretch (``D (s - 1)``) leaves them as misfit as at scale 1;
- with every scale at 1 and no drift the block and its offset columns are the offsets' own, bit
  for bit; a crossing whose positions axle delays registered (its ``run.json``) gets its scale
  freed with the delays' prior width, one without them with the GPS track's
  (``drift_nuisance``, ``[joint] speed_scale = "auto"``);
- (slow) crossings from the independent generator with known speed scale errors (1 +- 0.5 %):
  the joint fit recovers each scale within its interval (each drift's interval holds 0), and f1
  and the fit's misfit are better than with the scales fixed.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from _generator_campaign import generator_crossings
from _paper_campaign import identification_config, simulated_runs
from vbisi.app.workflows import drift_nuisance, make_objective, result_document
from vbisi.field.track import DELAY_SCALE_SIGMA, DRIFT_SCALE_SIGMA, drift_scale_sigma
from vbisi.inverse.joint import (
    JointObjective,
    JointProblem,
    RunNuisance,
    registered_roads,
    scaled,
    scaled_objective,
)
from vbisi.inverse.nuisance import Nuisance

BIASES = (0.35, -0.28, 0.5)
SPEEDS = (8.1, 10.0, 9.0)
SCALES = (1.005, 0.995, 1.003)
"""True speed scales: the true positions are ``L/2 + s (x - L/2) + d`` of the measured ``x``."""
DRIFTS = (0.015, -0.02, 0.0)
"""m: true drifts (:func:`vbisi.inverse.joint.scaled_objective`)."""


def _measured(obj, s: float, q: float = 0.0):
    """``obj``'s measurement with positions whose distance travelled is off by ``1 / s`` about
    mid-span and that drift by ``-q ((x - L/2) / (L/2))^2`` (m): the true positions are
    ``L/2 + s (x - L/2) + q ((x - L/2) / (L/2))^2`` of the measured ``x`` (to first order in q)."""
    m = obj.measurement
    mid = 0.5 * obj.known.length
    xbar = m.x.mean(axis=1, keepdims=True)
    x = mid + (xbar - mid - q * ((xbar - mid) / mid) ** 2) / s + (m.x - xbar)
    return dataclasses.replace(m, x=x)


@pytest.fixture(scope="module")
def drifting():
    """The paper campaign's crossings with their positions scaled by 1 / SCALES (and biased)."""
    objs, truth, config = simulated_runs(BIASES, SPEEDS)
    out = [make_objective(_measured(o, s, q), config) for o, s, q in zip(objs, SCALES, DRIFTS, strict=True)]
    return out, truth


def _problem(objs, scale_free=True):
    nu = Nuisance(offset="free", speed_scale="free" if scale_free else 1.0, speed_scale_sigma=0.005)
    runs = [scaled(RunNuisance(o, nu)) for o in objs]
    return JointProblem(JointObjective(objs, road="shared"), runs)


def _x(truth, offsets, scales, drifts=(0.0, 0.0, 0.0)):
    """The problem's vector: theta, then each run's (offset, scale, drift) as ``exp(u - u0)``."""
    u = np.column_stack([offsets, np.asarray(scales) - 1.0, drifts]).ravel()
    return np.concatenate([truth, np.exp(u)])


def test_the_block_reads_each_road_at_its_scaled_positions(drifting):
    objs, truth = drifting
    problem = _problem(objs)
    n = problem.joint.size - problem.joint._road.size
    mid = 0.5 * objs[0].known.length
    d = -np.array(BIASES)  # mid + s (x - mid) of the scaled positions is the biased ones
    at_one = np.linalg.norm(problem.residual(_x(truth, d, np.ones(3)))[n:])
    scale_only = np.linalg.norm(problem.residual(_x(truth, d, SCALES))[n:])
    at_truth = np.linalg.norm(problem.residual(_x(truth, d, SCALES, DRIFTS))[n:])
    assert at_truth < 0.5 * scale_only and scale_only < 0.5 * at_one
    # the objective the problem builds: the bridge sees the scaled positions, the road stays
    obj = scaled_objective(objs[0], (d[0], 0.0, SCALES[0], DRIFTS[0]))
    xbar = objs[0].measurement.x.mean(axis=1)
    want = mid + SCALES[0] * (xbar - mid) + DRIFTS[0] * ((xbar - mid) / mid) ** 2 + d[0]
    np.testing.assert_allclose(obj.bridge_x.mean(axis=1), want)
    assert np.array_equal(obj.grid, objs[0].grid)
    assert (obj.speed_scale, obj.drift, obj.offset) == (SCALES[0], DRIFTS[0], d[0])


def test_the_axles_roads_are_registered_under_each_runs_scale(drifting):
    """Exact data whose positions are stretched (the wheelbase kept): at the true scale and drift
    each run's own ``R1 - R2`` is the exact positions' (the axles' roads moved by ``D (1/y' - 1)/2``
    each way); at scale 1, or with the road left where the measured positions put it, the
    stretch misregisters the two roads by ``D (s - 1)`` (2.4 cm at 0.5 %)."""
    objs, truth = drifting
    exact, _ = simulated_runs(BIASES, SPEEDS)[:2]
    d = -np.array(BIASES)
    for i, (obj, s, q) in enumerate(zip(objs, SCALES, DRIFTS, strict=True)):
        th = truth  # a shared vehicle: every run's theta is the truth
        floor = np.linalg.norm(exact[i].with_nuisance(d[i]).residual(th))
        at_one = np.linalg.norm(scaled_objective(obj, (d[i], 0.0, 1.0, 0.0)).residual(th))
        moved = scaled_objective(obj, (d[i], 0.0, s, q))
        at_truth = np.linalg.norm(moved.residual(th))
        unregistered = np.linalg.norm(obj.with_bridge_positions(moved.bridge_x).residual(th))
        # (the floor is the exact positions'; the stretched run's own filter and the drift's
        # first-order construction above leave up to 3x it, measured)
        assert at_truth < 4.0 * floor, (i, at_truth, floor, at_one)
        assert min(unregistered, at_one) > 20.0 * at_truth, (i, unregistered, at_one, at_truth)
    # the registration moves each axle by half the wheelbase's stretch, the grid kept
    obj = objs[0]
    half = 0.5 * (obj.measurement.x[:, 0] - obj.measurement.x[:, 1])
    x0, x1 = obj.measurement.x.T
    for s in (1.002, 0.998):  # the front moves back and the rear ahead, then the other way
        roads = registered_roads(obj, s)
        np.testing.assert_allclose(roads.measurement.x[:, 0] - x0, half * (1 / s - 1))
        np.testing.assert_allclose(roads.measurement.x[:, 1] - x1, -half * (1 / s - 1))
        assert np.array_equal(roads.grid, obj.grid)
    # the front moved ahead uncovers the grid's first point (the rear moved back its last):
    # extrapolated from the two end samples, as far as the move
    assert roads.measurement.x[0, 0] > roads.grid[0] and roads.grid_reach >= abs(half[0] * (1 / 0.998 - 1))
    cache: dict = {}
    a = scaled_objective(obj, (0.1, 0.0, 1.002, 0.0), cache)
    b = scaled_objective(obj, (0.2, 0.0, 1.002, 0.0), cache)
    assert len(cache) == 1 and a.interpolation is b.interpolation  # the offset moves only the bridge


def test_the_scale_columns_match_differences_of_the_residual(drifting):
    objs, truth = drifting
    problem = _problem(objs)
    j = problem.joint
    d = -np.array(BIASES)
    x = _x(truth, d + 0.01, np.array(SCALES) + 0.001, np.array(DRIFTS) + 0.005)  # 1 cm, 0.1 %, 5 mm off
    prior = x.copy()
    lo, hi = np.full(x.size, -5.0), np.full(x.size, 5.0)
    parts = problem.structured_jac(prior, (lo, hi))(np.zeros(x.size))
    jac = parts.dense()
    f = np.random.default_rng(0).standard_normal(jac.shape[0])
    np.testing.assert_allclose(parts.gram(), jac.T @ jac, rtol=1e-9, atol=1e-12 * np.abs(jac.T @ jac).max())
    np.testing.assert_allclose(parts.rmatvec(f), jac.T @ f, rtol=1e-9, atol=1e-12 * np.abs(jac.T @ f).max())
    rows = slice(j.size - j._road.size, j.size)
    n0 = truth.size
    for k in range(n0, x.size):  # each offset, scale and drift
        h = 1e-4
        up, dn = np.zeros(x.size), np.zeros(x.size)
        up[k], dn[k] = h, -h
        num = (problem.residual(prior * np.exp(up)) - problem.residual(prior * np.exp(dn))) / (2 * h)
        for sl in (rows, slice(0, rows.start)):  # the road block; the runs' own residuals
            scale = np.linalg.norm(num[sl])
            assert scale > 0
            # (a drift's road-block column: 5 %, measured; its analytic slope term leaves out
            # what the axles' registration itself moves in a run's road)
            tol = 0.08 if sl is rows and problem.names[k].startswith("drift_m") else 0.05
            assert np.linalg.norm(jac[sl, k] - num[sl]) < tol * scale, (problem.names[k], sl)
    cols = problem.columns(truth, problem.split(x)[1])
    for c, k in zip(cols, range(n0, x.size), strict=True):
        np.testing.assert_allclose(
            c[2][rows], jac[rows, k], rtol=1e-6, atol=1e-9 * np.abs(jac[rows, k]).max()
        )


def test_at_scale_one_the_block_is_the_offsets_own(drifting):
    """A free scale at 1 reads every road where the offsets alone read it, bit for bit: crossings
    whose scales stay fixed get the fit they had before scales existed."""
    objs, truth = drifting
    free, fixed = _problem(objs, True), _problem(objs, False)
    off = np.array([0.1, -0.2, 0.05])
    x_free = _x(truth, off, np.ones(3))
    x_fixed = np.concatenate([truth, np.exp(off)])
    np.testing.assert_array_equal(free.residual(x_free), fixed.residual(x_fixed))
    lo = np.full(x_free.size, -5.0)
    jf = free.structured_jac(x_free, (lo, -lo))(np.zeros(x_free.size)).dense()
    lo = np.full(x_fixed.size, -5.0)
    jx = fixed.structured_jac(x_fixed, (lo, -lo))(np.zeros(x_fixed.size)).dense()
    keep = [k for k, name in enumerate(free.names) if not name.startswith(("speed_scale", "drift_m"))]
    np.testing.assert_array_equal(jf[:, keep], jx)
    # a fixed scale builds the runs as before (scaled() leaves them)
    run = RunNuisance(objs[0], Nuisance(offset="free"))
    assert scaled(run) is run


def test_gps_positions_get_a_free_scale_of_their_own_width():
    side = {"positions_from": "GPS, longitudinal axis", "speed_scale_sigma": 0.0012}
    assert drift_scale_sigma(side) == DRIFT_SCALE_SIGMA
    assert drift_scale_sigma({**side, "speed_scale_sigma": 0.01}) == 0.01
    delays = {**side, "positions_from": "GPS, longitudinal axis, axle delays", "speed_scale_sigma": 0.01}
    assert drift_scale_sigma(delays) == DELAY_SCALE_SIGMA  # the delays' stretch, not the GPS speed's
    assert drift_scale_sigma({"positions_from": "simulated"}) is None
    assert drift_scale_sigma(None) is None and drift_scale_sigma({}) is None
    nu = Nuisance(offset="free", offset_sigma=0.3)
    out = drift_nuisance(nu, side)
    assert out.speed_scale == "free" and out.speed_scale_sigma == DRIFT_SCALE_SIGMA
    assert out.offset == "free" and out.offset_sigma == 0.3
    out = drift_nuisance(nu, delays)
    assert out.speed_scale == "free" and out.speed_scale_sigma == DELAY_SCALE_SIGMA
    assert drift_nuisance(nu, None) is nu  # no sidecar (a simulated run): exact positions
    user = Nuisance(offset="free", speed_scale=1.01)
    assert drift_nuisance(user, side) is user  # [nuisance] set it
    lat = Nuisance(offset="free", latency="free")
    assert drift_nuisance(lat, side) is lat


@pytest.mark.slow
def test_a_campaign_with_speed_errors_recovers_its_scales():
    """Four crossings of the 20 m bridge (vbisi.synth.independent, not vbisi's simulator), each
    with positions off by a known speed scale and GPS bias: the joint fit with the scales free
    holds every true scale in its interval and gets f1 and the fit's misfit better than with the
    scales fixed at 1."""
    from vbisi.experiments import robustness as R
    from vbisi.inverse.identify import identify

    biases, speeds, scales = (0.42, -0.31, 0.22, -0.55), (8.1, 9.6, 7.4, 8.8), (1.005, 0.995, 1.004, 0.996)
    noise = 0.5 * np.array(R.NOISE)
    measured, truth, f1, known = generator_crossings(
        biases, speeds, noise, road_seed=11, noise_seed=40, band=(0.01, 1.0)
    )
    config = identification_config(known)
    objs = [
        make_objective(_measured(make_objective(m, config), s), config)
        for m, s in zip(measured, scales, strict=True)
    ]
    prior = truth * np.random.default_rng(3).uniform(0.8, 1.2, truth.size)
    fits = {}
    for free in (True, False):
        nu = Nuisance(
            offset="free", offset_sigma=0.5, speed_scale="free" if free else 1.0, speed_scale_sigma=0.005
        )
        fits[free] = identify(JointObjective(objs, road="shared"), prior, rng=0, noise_rms=noise, nuisance=nu)
    out = fits[True]
    for i, s in enumerate(scales):
        est = out.extra["nuisance"][f"speed_scale[{i}]"]
        assert est["ci95"][0] < s < est["ci95"][1], (i, est)
        assert abs(est["value"] - s) < 0.5 * abs(s - 1), (i, est)
        drift = out.extra["nuisance"][f"drift_m[{i}]"]  # none made: its interval holds 0
        assert drift["ci95"][0] < 0.0 < drift["ci95"][1], (i, drift)
    err = {k: abs(float(v.frequencies_hz[0]) / f1 - 1) for k, v in fits.items()}
    assert err[True] < err[False], err
    ratio = {k: v.extra["fit"].ratio for k, v in fits.items()}  # (free: now "consistent")
    assert ratio[True] < ratio[False], ratio
    lo, hi = out.uncertainty["f1_hz"]["ci95"]
    assert lo < f1 < hi
    # result.json's joint entries: each run's speed scale and drift beside its offset
    doc = result_document(out, source=[f"c{k}.csv" for k in range(4)])
    for i, entry in enumerate(doc["joint"]["runs"]):
        for name in ("offset_m", "speed_scale", "drift_m"):
            assert set(entry["nuisance"][name]) >= {"value", "std", "ci95"}, (i, name)
        assert (
            entry["nuisance"]["speed_scale"]["value"] == out.extra["nuisance"][f"speed_scale[{i}]"]["value"]
        )
