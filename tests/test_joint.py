"""Joint identification from several crossings (vbisi.inverse.joint), against independent truth.

- the parameter maps: split/combine round trips, names and layout;
- the stacked residual: J_joint equals the weighted sum of the runs' own objectives, each run
  counting equally whatever its length;
- noise-free crossings (shared vehicle; two different vehicles) recover the truth;
- the shared-road block vanishes at the truth for runs at different speeds, and not elsewhere;
- run_statistics against a hand computation with a tabulated t quantile;
- the core imports no edge (no Dask, tqdm, matplotlib or CLI).

The accuracy of the joint estimate over noisy crossings, on a Dask cluster, is tested in
tests/test_batch.py.
"""

from __future__ import annotations

import dataclasses
import math
import subprocess
import sys
import tomllib

import numpy as np
import pytest

import vbisi.cli.commands
from vbisi.app.workflows import build_road, make_objective
from vbisi.errors import InputError
from vbisi.inverse.identify import identify_joint
from vbisi.inverse.joint import JointObjective, JointResult, run_statistics
from vbisi.inverse.objective import Measurement
from vbisi.io.config import parse_identification, parse_scenario
from vbisi.io.templates import identification_template
from vbisi.model.params import Known, pack, parameter_names
from vbisi.model.simulation import add_noise, constant_speed_path, simulate
from vbisi.model.vehicle import half_car


@pytest.fixture(scope="module")
def paper():
    """The paper's scenario, one fixed road, and an identification file (prior at the truth).

    The road is the preset's ISO 8608 profile generated once over -15..50 m and shared by all
    runs: a scenario's generated road depends on the stretch it is generated for, and runs of
    different lengths or speeds must drive over the same road here.
    """
    scenario = parse_scenario(tomllib.loads(vbisi.cli.commands._preset_text("paper")), "preset:paper")
    config = parse_identification(tomllib.loads(identification_template(scenario.vehicle, scenario.beam)))
    return scenario, config, build_road(scenario.road, -15.0, 50.0)


def _objective(paper, *, speed=8.1, x_end=33.0, vehicle=None, noise=0.0, seed=0):
    scenario, config, road = paper
    vehicle = vehicle or scenario.vehicle
    run = scenario.run
    path = constant_speed_path(speed, run.dt, run.x_start, x_end, vehicle.wheelbase)
    res = simulate(half_car(vehicle), scenario.beam, road, path)
    acc = add_noise(res.zdd, np.full(4, noise), np.random.default_rng(seed))
    m = Measurement(res.t, res.x_axles, acc, source=f"v{speed:g}-s{seed}")
    config = dataclasses.replace(config, known=Known.from_truth(vehicle, scenario.beam))
    return make_objective(m, config), pack(vehicle, scenario.beam)


@pytest.fixture(scope="module")
def two_speeds(paper):
    """Noise-free crossings at 8.1 and 11 m/s (the second over a shorter stretch)."""
    a, truth = _objective(paper)
    b, _ = _objective(paper, speed=11.0, x_end=31.0)
    return [a, b], truth


# ---------------------------------------------------------------------------------------------
# parameter maps
# ---------------------------------------------------------------------------------------------


def test_shared_vehicle_has_the_single_run_layout(two_speeds):
    objs, truth = two_speeds
    joint = JointObjective(objs)
    assert joint.names == parameter_names(7)
    assert joint.n_parameters == 19
    parts = joint.split(truth)
    assert len(parts) == 2 and all(np.array_equal(p, truth) for p in parts)
    assert np.array_equal(joint.combine(truth), truth)
    assert np.array_equal(joint.combine(parts), truth)


def test_per_run_vehicles_layout_and_round_trip(two_speeds):
    objs, truth = two_speeds
    joint = JointObjective(objs, share_vehicle=False)
    assert joint.n_parameters == 9 * 2 + 10
    assert joint.names[:3] == ("d1[0]", "cs1[0]", "cs2[0]")
    assert joint.names[9] == "d1[1]"
    assert joint.names[18:] == parameter_names(7)[9:]
    rng = np.random.default_rng(1)
    a = truth * rng.uniform(0.9, 1.1, truth.size)
    b = np.concatenate([truth[:9] * rng.uniform(0.9, 1.1, 9), a[9:]])
    theta = joint.combine([a, b])
    np.testing.assert_array_equal(theta[:9], a[:9])
    np.testing.assert_array_equal(theta[9:18], b[:9])
    np.testing.assert_array_equal(theta[18:], a[9:])
    back = joint.split(theta)
    np.testing.assert_array_equal(back[0], a)
    np.testing.assert_array_equal(back[1], b)
    np.testing.assert_allclose(joint.combine(back), theta, rtol=1e-15)


def test_combine_takes_the_geometric_mean_of_shared_entries(two_speeds):
    objs, truth = two_speeds
    joint = JointObjective(objs)
    theta = joint.combine([truth * 2.0, truth * 8.0])
    np.testing.assert_allclose(theta, truth * 4.0, rtol=1e-12)


def test_bad_shapes_are_input_errors(two_speeds):
    objs, truth = two_speeds
    joint = JointObjective(objs)
    with pytest.raises(InputError, match="19 values"):
        joint.split(truth[:5])
    with pytest.raises(InputError, match="> 0"):
        joint.combine(-truth)
    with pytest.raises(InputError, match="at least one run"):
        JointObjective([])


# ---------------------------------------------------------------------------------------------
# the stacked residual
# ---------------------------------------------------------------------------------------------


def test_joint_objective_is_the_equally_weighted_sum_of_the_runs(two_speeds):
    objs, truth = two_speeds
    joint = JointObjective(objs)
    m = np.array([o.grid.size for o in objs])
    assert m[0] != m[1]  # different lengths, so the weights matter
    # Each run counts equally: weight x length is the same for every run, mean weight x mean
    # length in total.
    np.testing.assert_allclose(joint.weights * m, m.mean())
    theta = truth * np.linspace(0.9, 1.1, truth.size)
    expected = sum(w * o(theta) for w, o in zip(joint.weights, objs, strict=True))
    assert joint(theta) == pytest.approx(expected, rel=1e-12)
    assert joint.residual(theta).shape == (joint.size,) == (m.sum(),)
    assert joint.grid.shape == (joint.size,)
    np.testing.assert_allclose(joint.run_values(theta), [o(theta) for o in objs], rtol=1e-12)
    explicit = JointObjective(objs, weights=[1.0, 3.0])
    assert explicit(theta) == pytest.approx(objs[0](theta) + 3.0 * objs[1](theta), rel=1e-12)
    with pytest.raises(InputError, match="one per run"):
        JointObjective(objs, weights=[1.0])


def test_infeasible_parameters_give_inf(two_speeds):
    objs, truth = two_speeds
    joint = JointObjective(objs, share_vehicle=False)
    theta = joint.combine(truth)
    theta[9 + 5] = 1e6  # run 1's mu1 above the total mass
    assert not joint.feasible(theta)
    assert joint(theta) == math.inf
    assert np.all(np.isinf(joint.residual(theta)))
    assert np.all(np.isinf(joint.run_values(theta)))


def test_runs_must_share_the_bridge_and_a_shared_vehicle_its_knowns(paper, two_speeds):
    scenario, config, _ = paper
    objs, _ = two_speeds
    heavy = dataclasses.replace(scenario.vehicle, ms=15000.0)
    other, _ = _objective(paper, vehicle=heavy)
    with pytest.raises(InputError, match=r"known\.M"):
        JointObjective([objs[0], other])
    JointObjective([objs[0], other], share_vehicle=False)  # different trucks are fine
    cfg5 = dataclasses.replace(config, known=dataclasses.replace(config.known, n_elements=5))
    cfg5 = dataclasses.replace(cfg5, prior=np.r_[config.prior[:12], config.prior[12:17]])
    five = make_objective(objs[0].measurement, cfg5)
    with pytest.raises(InputError, match="one bridge"):
        JointObjective([objs[0], five], share_vehicle=False)


def test_shared_road_block_vanishes_at_the_truth_only(two_speeds):
    objs, truth = two_speeds
    plain = JointObjective(objs)
    joint = JointObjective(objs, road="shared")
    assert joint.size > plain.size
    n = plain.size

    def road_block(theta):
        return np.linalg.norm(joint.residual(theta)[n:])

    stiff = truth.copy()
    stiff[12:] *= 1.3  # a 30 % stiffer bridge: the two speeds see different deflections
    # Independent check of the scale: the block at the truth is at the level of the per-run
    # residual (discretisation only), far below the block for the wrong bridge.
    at_truth, wrong = road_block(truth), road_block(stiff)
    print(f"shared-road block: {at_truth:.3e} at the truth, {wrong:.3e} 30 % stiffer")
    assert at_truth < 0.05 * wrong
    assert np.linalg.norm(joint.residual(truth)[:n]) == pytest.approx(
        np.linalg.norm(plain.residual(truth)), rel=1e-12
    )


# ---------------------------------------------------------------------------------------------
# identification
# ---------------------------------------------------------------------------------------------


def test_noise_free_crossings_recover_the_truth(two_speeds):
    objs, truth = two_speeds
    joint = JointObjective(objs)
    start = truth * np.where(np.arange(truth.size) % 2, 1.08, 0.93)
    res = identify_joint(joint, truth, start=start, max_evaluations=1200)
    assert isinstance(res, JointResult)
    # Noise-free: the fit recovers every parameter (docs/method.md: ~1e-4 for one crossing).
    np.testing.assert_allclose(res.x, truth, rtol=2e-3)
    assert res.names == parameter_names(7)
    assert res.road.x.size == objs[0].grid.size  # the first run's estimates
    assert len(res.run_x) == 2 and len(res.run_fun) == 2
    assert res.fun == pytest.approx(joint(res.theta_joint), rel=1e-9)
    assert res.params["ms"] == pytest.approx(joint.known.M - res.x[5] - res.x[6])
    assert res.runs == ("v8.1-s0", "v11-s0")


@pytest.mark.slow
def test_two_vehicles_recover_both_and_the_bridge(paper, two_speeds):
    scenario = paper[0]
    objs, truth = two_speeds
    truck = dataclasses.replace(scenario.vehicle, mu1=420.0, mu2=380.0, ku1=5.0e5, cs2=2.5e4)
    other, truth_b = _objective(paper, vehicle=truck, speed=9.5)
    joint = JointObjective([objs[0], other], share_vehicle=False)
    true_joint = joint.combine([truth, truth_b])
    start = true_joint * np.where(np.arange(true_joint.size) % 2, 1.04, 0.97)
    res = identify_joint(joint, true_joint, start=start, max_evaluations=3000)
    # ks enters the input only as (ks / ku)(z_u - z_s) with ks / ku ~ 0.01: the weakest of the
    # unknowns, recovered to 2 %; every other value to 0.5 %.
    weak = np.array(["ks" in n for n in joint.names])
    np.testing.assert_allclose(res.theta_joint[~weak], true_joint[~weak], rtol=5e-3)
    np.testing.assert_allclose(res.theta_joint[weak], true_joint[weak], rtol=2e-2)


def test_identify_joint_rejects_what_it_cannot_do(two_speeds):
    objs, truth = two_speeds
    joint = JointObjective(objs)
    with pytest.raises(InputError, match=r"method\.optimizer"):
        identify_joint(joint, truth, optimizer="simplex")
    with pytest.raises(InputError, match=r"method\.weighting"):
        identify_joint(joint, truth, weighting="prewhiten")
    with pytest.raises(InputError, match="prior"):
        identify_joint(joint, truth[:4])
    with pytest.raises(InputError, match="max_evaluations"):
        identify_joint(joint, truth, max_evaluations=0)


# ---------------------------------------------------------------------------------------------
# statistics across runs
# ---------------------------------------------------------------------------------------------


def test_run_statistics_against_a_hand_computation():
    rows = [{"EI_1": 1.0, "d1": 2.0}, {"EI_1": 2.0, "d1": 2.0}, {"EI_1": 3.0, "d1": 2.0}]
    s = run_statistics(rows)
    # Student t quantile with 2 degrees of freedom in closed form: (2p - 1) / sqrt(2 p (1 - p)).
    p = 0.975
    t_975_2 = (2 * p - 1) / math.sqrt(2 * p * (1 - p))
    e = s["EI_1"]
    assert e["n"] == 3 and e["mean"] == 2.0 and e["median"] == 2.0
    assert e["std"] == pytest.approx(1.0)
    assert e["ci_low"] == pytest.approx(2.0 - t_975_2 / math.sqrt(3), rel=1e-12)
    assert e["ci_high"] == pytest.approx(2.0 + t_975_2 / math.sqrt(3), rel=1e-12)
    assert s["d1"]["std"] == 0.0 and s["d1"]["ci_low"] == s["d1"]["ci_high"] == 2.0
    assert list(s) == ["EI_1", "d1"]


def test_run_statistics_with_one_run_missing_values_and_results(two_speeds):
    s = run_statistics([{"a": 1.0}, {"a": math.nan, "b": 5.0}])
    assert s["a"]["n"] == 1 and s["a"]["mean"] == 1.0 and math.isnan(s["a"]["std"])
    assert math.isnan(s["b"]["ci_low"])
    objs, truth = two_speeds
    res = identify_joint(JointObjective(objs), truth, start=truth, max_evaluations=25)
    stats = run_statistics([res, res])
    assert stats["EI_3"]["mean"] == pytest.approx(res.x[14])
    assert stats["f1_hz"]["mean"] == pytest.approx(res.frequencies_hz[0])
    assert "ms" in stats and "d2" in stats
    with pytest.raises(InputError):
        run_statistics([{"a": 1.0}], confidence=1.5)


def test_the_core_imports_no_edge():
    code = (
        "import sys, vbisi.inverse.joint; "
        "bad = [m for m in ('dask', 'distributed', 'tqdm', 'matplotlib', 'vbisi.cli.commands', "
        "'vbisi.app.batch') if m in sys.modules]; print(','.join(bad))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == ""


# ---------------------------------------------------------------------------------------------
# identify() takes a joint objective (issue 11: one path for single and joint)
# ---------------------------------------------------------------------------------------------


def test_identify_of_a_joint_objective_is_identify_joint(two_speeds):
    from vbisi.inverse.identify import identify

    objs, truth = two_speeds
    start = truth * np.where(np.arange(truth.size) % 2, 1.04, 0.97)
    noise = np.array([1e-4, 1e-4, 1e-3, 1e-3])
    kw = {"start": start, "max_evaluations": 400, "noise_rms": noise, "rng": 3, "optimizer": "least-squares"}
    a = identify(JointObjective(objs), truth, **kw)
    b = identify_joint(JointObjective(objs), truth, **kw)
    assert isinstance(a, JointResult)
    np.testing.assert_array_equal(a.theta_joint, b.theta_joint)
    assert a.uncertainty["f1_hz"] == b.uncertainty["f1_hz"]
    assert a.extra["fit_quality"] == b.extra["fit_quality"] and a.extra["fit_quality"] is not None
    # each crossing's noise level propagated on its own (the runs' weights are 1 / s2_i)
    runs = a.extra["noise"]["runs"]
    assert [r["noise_rms"] for r in runs] == [noise.tolist()] * 2
    s2 = np.array([r["s2"] for r in runs])
    np.testing.assert_allclose(np.array(a.weights) * s2, a.extra["noise"]["s2"], rtol=1e-12)


@pytest.mark.slow
def test_a_joint_objective_takes_every_strategy(two_speeds):
    from vbisi.inverse.identify import OPTIMIZERS, identify
    from vbisi.inverse.options import JOINT_OPTIMIZERS

    objs, truth = two_speeds
    joint = JointObjective(objs)
    noise = np.array([1e-4, 1e-4, 1e-3, 1e-3])
    for opt in OPTIMIZERS:
        r = identify(joint, truth, optimizer=opt, start=truth, max_evaluations=120, starts=2,
                     noise_rms=noise, uncertainty=False, rng=0)  # fmt: skip
        assert np.all(np.isfinite(r.x))
        if opt in JOINT_OPTIMIZERS:
            assert r.optimizer == opt and "optimizer_requested" not in r.extra
        else:  # the joint optimizer rule (IdentifyOptions.for_joint): least squares, said so
            assert r.optimizer == "least-squares" and r.extra["optimizer_requested"] == opt
            assert r.message.endswith(f"{opt} is not available for a joint fit: least-squares ran")


def test_a_joint_objective_takes_per_run_nuisances(two_speeds):
    from vbisi.inverse.identify import Nuisance, identify

    objs, truth = two_speeds
    joint = JointObjective(objs)
    noise = np.array([1e-4, 1e-4, 1e-3, 1e-3])
    # a fixed offset on run 1 only, a free one on run 0: per-run entries in extra["nuisance"]
    nu = [Nuisance(offset="free", offset_sigma=0.3), Nuisance(offset=0.2)]
    r = identify(joint, truth, optimizer="least-squares", start=truth, max_evaluations=150, noise_rms=noise,
                 nuisance=nu, rng=0)  # fmt: skip
    assert set(r.extra["nuisance"]) == {"offset_m[0]", "offset_m[1]"}
    assert r.extra["nuisance"]["offset_m[1]"] == {"value": 0.2, "std": 0.0, "fixed": True}
    free = r.extra["nuisance"]["offset_m[0]"]
    assert free["std"] > 0 and free["ci95"][0] < free["value"] < free["ci95"][1]
    assert r.run_offsets[1] == 0.2 and r.run_offsets[0] == free["value"]
    with pytest.raises(InputError, match="nuisance"):
        identify(joint, truth, nuisance=[Nuisance()], max_evaluations=10)
    with pytest.raises(InputError, match="noise_rms"):
        identify(joint, truth, noise_rms=["auto"], max_evaluations=10)
