"""Crossings of one road in both directions in a joint fit (``JointObjective(reverse=...)``).

Four crossings of the paper's bridge by vbisi's own simulator over one road, two driven from
x = 0 and two from the far end, with the bridge's element 2 stiffened (so that the bridge is
not its own mirror image) and positions shifted by known GPS biases along each crossing's own
way. A reversed crossing is simulated in its own frame: the bridge mirrored (``EI_j`` the
bridge's ``EI_(Ne+1-j)``) and the road mirrored (``r(L - x)``). The truth is what made the data:

- each run's parameters from ``split`` are its own frame's (a reversed run's EI mirrored):
  its own residual at the truth is its residual at its mirrored truth;
- ``register_runs`` registers the reversed crossings on the mirrored road: every offset comes
  back (without the flags the reversed crossings are compared un-flipped and fail);
- the shared-road block at the true offsets is at the noise's level with the flags and far
  above it without them.
"""

from __future__ import annotations

import dataclasses
import tomllib

import numpy as np
import pytest

import vbisi.cli.commands
from vbisi.app.workflows import build_road, make_objective
from vbisi.inverse.joint import JointObjective, RunNuisance, register_runs
from vbisi.inverse.nuisance import Nuisance
from vbisi.inverse.objective import Measurement
from vbisi.io.config import parse_identification, parse_scenario
from vbisi.io.templates import identification_template
from vbisi.model.params import Known, pack
from vbisi.model.road import RoadProfile
from vbisi.model.simulation import add_noise, constant_speed_path, simulate
from vbisi.model.vehicle import half_car

BIASES = (0.35, -0.28, 0.42, -0.3)
"""m added to each crossing's true positions along its own way (its GPS bias)."""
SPEEDS = (8.1, 10.0, 9.0, 8.6)
REVERSE = (False, False, True, True)


@pytest.fixture(scope="module")
def both_ways():
    scenario = parse_scenario(tomllib.loads(vbisi.cli.commands._preset_text("paper")), "preset:paper")
    beam = scenario.beam
    ei = np.array(beam.EI, dtype=float)
    ei[1] *= 1.5  # element 2 stiffer: the bridge is not symmetric
    beam = dataclasses.replace(beam, EI=tuple(ei))
    mirrored = dataclasses.replace(beam, EI=tuple(ei[::-1]))
    L = beam.length
    road = build_road(scenario.road, -20.0, 50.0)
    x = np.linspace(road.x_min, road.x_max, 14001)
    e = road.elevation_at(x)
    road_rev = RoadProfile(L - x[::-1], e[::-1], "linear")  # r(L - x'): the road seen from the far end
    road_fwd = RoadProfile(x, e, "linear")
    config = parse_identification(tomllib.loads(identification_template(scenario.vehicle, beam)))
    config = dataclasses.replace(config, known=Known.from_truth(scenario.vehicle, beam))
    objs = []
    for k, (b, v, r) in enumerate(zip(BIASES, SPEEDS, REVERSE, strict=True)):
        path = constant_speed_path(v, scenario.run.dt, -8.0, 38.0, scenario.vehicle.wheelbase)
        res = simulate(half_car(scenario.vehicle), mirrored if r else beam, road_rev if r else road_fwd, path)
        acc = add_noise(res.zdd, np.full(4, 0.002), np.random.default_rng(k))
        objs.append(make_objective(Measurement(res.t, res.x_axles + b, acc, source=f"c{k}"), config))
    return objs, pack(scenario.vehicle, beam), pack(scenario.vehicle, mirrored)


def test_a_reversed_runs_parameters_are_its_own_frames(both_ways):
    objs, truth, mirrored = both_ways
    joint = JointObjective(objs, road="own", reverse=REVERSE).with_offsets(-np.array(BIASES))
    parts = joint.split(truth)
    np.testing.assert_array_equal(parts[0], truth)
    np.testing.assert_array_equal(parts[2], mirrored)
    np.testing.assert_array_equal(joint.combine(parts), truth)
    own = joint.run_values(truth)
    plain = JointObjective(objs, road="own").with_offsets(-np.array(BIASES)).run_values(truth)
    # a reversed crossing is fitted with the bridge in its own frame (its residual barely sees
    # one element's stiffness, but the mirrored truth is its minimum, the un-flipped one not)
    assert own[2] == pytest.approx(joint.objectives[2](mirrored), rel=1e-12)
    assert plain[2] == pytest.approx(joint.objectives[2](truth), rel=1e-12)
    assert plain[2] > own[2] and plain[3] > own[3]
    # flags are relative to run 0: all reversed is none
    assert not JointObjective(objs, reverse=[True] * 4).reverse.any()


def test_register_runs_registers_reversed_crossings_on_the_mirrored_road(both_ways):
    objs, truth, _ = both_ways
    runs = [RunNuisance(o, Nuisance()) for o in objs]
    joint = JointObjective(objs, road="shared", reverse=REVERSE)
    _, reg = register_runs(joint, runs, truth)
    assert reg.registered.all() and reg.reversed.tolist() == list(REVERSE)
    true = -np.array(BIASES)  # along each crossing's own way
    fwd = np.where(REVERSE, -1.0, 1.0) * true
    np.testing.assert_allclose(reg.relative, fwd - fwd.mean(), atol=0.01)
    # un-flipped, a reversed crossing's road is not the others' road
    _, blind = register_runs(JointObjective(objs, road="shared"), runs, truth)
    assert not blind.registered[2:].any() or np.max(np.abs(blind.relative - (true - true.mean()))) > 0.05


def test_the_shared_road_block_reads_a_reversed_road_mirrored(both_ways):
    objs, truth, _ = both_ways
    true = -np.array(BIASES)
    flagged = JointObjective(objs, road="shared", reverse=REVERSE).with_offsets(true)
    blind = JointObjective(objs, road="shared").with_offsets(true)
    forward = JointObjective([objs[0], objs[1]], road="shared").with_offsets(true[:2])

    def block(j):
        r = j.residual(truth)[j.size - j._road.size :]
        return float(np.sqrt(np.mean(r**2)))

    assert block(flagged) < 1.5 * block(forward)  # the noise's level, as two forward runs
    assert block(blind) > 5 * block(flagged)
    # an offset moves a reversed run's road the other way: the block's Jacobian in it (analytic)
    # is its central difference
    from vbisi.inverse.joint import JointProblem

    runs = [RunNuisance(o, Nuisance(offset="free", offset_sigma=0.5)) for o in objs]
    problem = JointProblem(JointObjective(objs, road="shared", reverse=REVERSE), runs)
    x = np.concatenate([truth, np.exp(true + 0.01)])
    lo, hi = np.full(x.size, -5.0), np.full(x.size, 5.0)
    J = problem.structured_jac(x, (lo, hi))(np.zeros(x.size)).dense()
    j = problem.joint
    rows = slice(j.size - j._road.size, j.size)
    n = truth.size
    for k in range(n, n + 4):
        up, dn = np.zeros(x.size), np.zeros(x.size)
        up[k], dn[k] = 1e-4, -1e-4
        num = (problem.residual(x * np.exp(up)) - problem.residual(x * np.exp(dn)))[rows] / 2e-4
        assert np.linalg.norm(J[rows, k] - num) < 0.05 * np.linalg.norm(num), k
