"""The simulator against VBI-2D with a tyre-damped truck on the 30 m beam (issue 27).

Independent truth: two VBI-2D runs (tests/data/vbi2d_runs, README there) of VBI-2D's shipped
two-axle truck (tyre damping 1e4 N s/m per axle) on the paper's 30 m beam, data vbisi did not
make. Acceptance (issue 27): displacements and contact forces within 0.1 % of their peak,
accelerations within 1 % RMS of the converged reference, bridge frequencies within 0.01 %.

- Smooth road, VBI-2D converged (20,000 steps/s, every 20th sample): vbisi at its default
  (1 ms, exact road rate, exact modal bridge). Here the tyre dampers act only on the bridge's
  deflection rate under the wheels, ``N(x) . y' + x' N'(x) . y``: without the convective term
  (the second) the axle accelerations are 120 % RMS off.
- ISO class A road, VBI-2D's 1 ms run: vbisi with VBI-2D's own convention
  (``road_rate="backward"``). On VBI-2D's profile of 1 cm linear segments the road's rate jumps
  at every knot and VBI-2D's backward difference is itself 1.4 % RMS off the exact rate in the
  axle accelerations even at 20,000 steps/s, so its converged run is no reference for the exact
  rate there; at VBI-2D's convention the two simulators must agree as closely as on the
  smooth road. (This file's road is rebuilt from the heights VBI-2D sampled under the wheels,
  which at 1 ms are all the backward rate sees; the exact rate needs VBI-2D's own 1 cm profile,
  and the converged reference for vbisi's default on that road is tests/test_vbi2d_road.py's.)
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from _vbi2d_runs import SPEED, TRUCK, G, beam, load_run
from vbisi.model.bridge import modal_basis
from vbisi.model.params import HalfCar
from vbisi.model.road import RoadProfile, smooth_road
from vbisi.model.simulation import Trajectory, simulate
from vbisi.model.vehicle import half_car

VBI2D_BEAM_HZ = (3.050861, 12.20345, 27.45781)
"""VBI-2D's beam frequencies of these runs (its log; 7 digits)."""


def _errors(run: dict[str, np.ndarray], road, road_rate: str, truck: HalfCar = TRUCK) -> dict[str, float]:
    """vbisi on VBI-2D's time grid and axle positions; max error / peak of displacements and
    contact forces, RMS error / RMS of accelerations."""
    t = run["t_s"] - run["t_s"][0]
    path = Trajectory(t, run["x1_front_m"], np.full(t.size, SPEED))
    sim = simulate(half_car(truck, G), beam(), road, path, road_rate=road_rate)
    np.testing.assert_allclose(sim.x_axles[:, 1], run["x2_rear_m"], atol=1e-8)
    err = {}
    for i, name in enumerate(("zs1", "zs2", "zu1", "zu2")):
        ref = run[f"{name}_m"]
        err[f"{name} disp"] = np.abs(sim.z[:, i] - ref).max() / np.abs(ref).max()
        ref = run[f"{name}_acc_m_s2"]
        err[f"{name} acc"] = np.sqrt(np.mean((sim.zdd[:, i] - ref) ** 2) / np.mean(ref**2))
    for i in range(2):
        ref = run[f"F{i + 1}_N"]
        on = np.isfinite(ref)
        err[f"V{i + 1}"] = np.abs(sim.V[on, i] - ref[on]).max() / np.abs(ref[on]).max()
    err["w_mid"] = np.abs(sim.y_mid - run["w_mid_m"]).max() / np.abs(run["w_mid_m"]).max()
    return err


def test_beam_frequencies_match_vbi2d():
    got = np.sqrt(modal_basis(beam()).w2[:3]) / (2 * np.pi)
    np.testing.assert_allclose(got, VBI2D_BEAM_HZ, rtol=1e-4)  # acceptance: 0.01 %


def test_smooth_road_matches_converged_vbi2d():
    """Measured: accelerations 5.1e-5 .. 1.9e-4 RMS, displacements <= 4.8e-6 of the peak,
    contact forces <= 1.3e-7, mid-span deflection 1.5e-6 (VBI-2D's own 1 ms run: accelerations
    4.3e-4 .. 2.9e-3 RMS off its converged run)."""
    run = load_run("tyre30_smooth_20k_every20.csv.gz")
    err = _errors(run, smooth_road(-30.0, 40.0), "exact")
    for key, value in err.items():
        limit = 1e-3 if key.endswith("acc") else 1e-4  # acceptance: 1e-2 and 1e-3
        assert value < limit, (key, err)


@pytest.fixture(scope="module")
def rough():
    run = load_run("tyre30_isoA_1k.csv.gz")
    # The road VBI-2D put under the wheels, both axles' samples together (its 1 cm linear profile).
    x = np.r_[run["x1_front_m"], run["x2_rear_m"]]
    h = np.r_[run["h1_m"], run["h2_m"]]
    order = np.argsort(x)
    x, h = x[order], h[order]
    keep = np.r_[True, np.diff(x) > 1e-9]
    x, h = np.r_[x[keep], x[keep][-1] + 0.05], np.r_[h[keep], h[keep][-1]]
    return run, RoadProfile(x, h, "linear")


def test_rough_road_matches_vbi2d_at_its_convention(rough):
    """Measured: accelerations 9.2e-6 .. 7.1e-5 RMS, displacements <= 5.7e-6 of the peak,
    contact forces 3.8e-6."""
    run, road = rough
    err = _errors(run, road, "backward")
    for key, value in err.items():
        limit = 1e-3 if key.endswith("acc") else 1e-4
        assert value < limit, (key, err)


def test_tyre_damping_is_what_makes_the_match(rough):
    """The same truck with pure-spring tyres is 20-60 % off: the comparison can fail."""
    run, road = rough
    err = _errors(run, road, "backward", dataclasses.replace(TRUCK, cu1=0.0, cu2=0.0))
    assert min(err[f"{n} acc"] for n in ("zs1", "zs2", "zu1", "zu2")) > 0.1, err
