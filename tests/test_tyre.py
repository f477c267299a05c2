"""Tyre damping (issue 27): the model, the direct input's lag, the Kalman model, the objective,
the configuration keys, and that nothing changes where no tyre damping is mentioned.

Independent truths: an ODE solver (scipy's ``solve_ivp``) for the tyre's lag; the equation of
motion put back into the Kalman observation; the independent full-FE generator
(:mod:`vbisi.synth.independent`, a monolithic HHT simulation with its own tyre dampers and
their convective term) for the objective. The peer comparison with VBI-2D is in
``tests/test_vbi2d_tyre.py``.
"""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest
import scipy.integrate

from _tyre_cases import (
    BEAM,
    CU,
    DAMPED,
    assert_compiled_equals_plain,
    assert_noise_equals_plain,
    exact_measurement,
    identification,
)
from vbisi.cli.commands import main
from vbisi.inverse.kalman import extended_model
from vbisi.inverse.objective import Measurement, Objective
from vbisi.io.config import parse_identification
from vbisi.model.params import TRUCK_VEHICLE, Known, pack
from vbisi.model.vehicle import direct_input, half_car, tyre_lag

# ---------------------------------------------------------------------------------------------
# The model


def test_half_car_matrices_with_tyre_damping():
    """C gains cu on the axle diagonal and Cu maps the input rate; without cu both are as before."""
    plain, damped = half_car(TRUCK_VEHICLE), half_car(DAMPED)
    dC = damped.C - plain.C
    np.testing.assert_array_equal(dC, np.diag([0.0, 0.0, CU, 1.5 * CU]))
    np.testing.assert_array_equal(damped.Cu, np.array([[0, 0], [0, 0], [CU, 0], [0, 1.5 * CU]]))
    np.testing.assert_array_equal(plain.Cu, np.zeros((4, 2)))
    assert damped.has_input_rate and not plain.has_input_rate
    for name in ("M", "K", "Ku", "W", "static"):
        np.testing.assert_array_equal(getattr(damped, name), getattr(plain, name))


def test_tyre_force_is_spring_plus_damper_on_the_deflection_rate():
    """Row 3 of the equation of motion is the axle's balance with cu (z'_u1 - u'_1)."""
    v = DAMPED
    vm = half_car(v)
    rng = np.random.default_rng(3)
    z, zd, u, ud = rng.normal(size=4), rng.normal(size=4), rng.normal(size=2), rng.normal(size=2)
    rhs = vm.Ku @ u + vm.Cu @ ud - vm.C @ zd - vm.K @ z  # = M z''
    axle = -v.cs1 * (zd[2] - zd[0]) - v.ks1 * (z[2] - z[0]) - v.ku1 * (z[2] - u[0]) - v.cu1 * (zd[2] - ud[0])
    assert rhs[2] == pytest.approx(axle, rel=1e-12)


def test_negative_tyre_damping_is_refused():
    with pytest.raises(ValueError, match="cu2"):
        dataclasses.replace(TRUCK_VEHICLE, cu2=-1.0)
    with pytest.raises(ValueError, match="cu1"):
        Known(M=1e4, D=4.0, length=30.0, n_elements=7, cu1=-5.0)


def test_vehicle_dict_is_unchanged_without_tyre_damping():
    """Files written for a vehicle without tyre damping keep their keys (the 12 of before)."""
    keys = {"ms", "d1", "d2", "mu1", "mu2", "cs1", "cs2", "ks1", "ks2", "ku1", "ku2", "inertia"}
    assert set(TRUCK_VEHICLE.to_dict()) == keys
    assert set(DAMPED.to_dict()) == keys | {"cu1", "cu2"}


# ---------------------------------------------------------------------------------------------
# The tyre's lag


@pytest.mark.parametrize("tau", [0.0005, 0.004, 0.025])
def test_tyre_lag_is_exact_for_an_input_linear_between_samples(tau):
    """tau u' + u = s with s piecewise linear through random samples, solved by an ODE solver."""
    dt = 1e-3
    rng = np.random.default_rng(1)
    s = np.cumsum(rng.normal(size=200)) * 1e-3
    t = np.arange(s.size) * dt
    ref = scipy.integrate.solve_ivp(
        lambda tt, u: (np.interp(tt, t, s) - u) / tau, (0, t[-1]), [s[0]], t_eval=t, rtol=1e-11,
        atol=1e-14, max_step=dt / 8,
    ).y[0]  # fmt: skip
    np.testing.assert_allclose(tyre_lag(s, tau, dt), ref, atol=1e-9 * np.abs(s).max())


def test_tyre_lag_inverts_a_damped_tyre_in_steady_state():
    """u = sin(w t) gives s = u + tau u'; the lag returns u once the start's mode has decayed,
    to the interpolation's (w dt)^2 / 12 (a load linear between samples)."""
    dt, tau, w = 1e-3, 0.01, 2 * np.pi * 20
    t = np.arange(0, 1, dt)
    u = np.sin(w * t)
    got = tyre_lag(u + tau * w * np.cos(w * t), tau, dt)
    bound = (w * dt) ** 2 / 12
    assert np.abs(got - u)[t > 10 * tau].max() < 1.1 * bound
    # the start at rest leaves tau u'_0 exp(-t/tau): the free response the objective fits out
    assert got[0] - u[0] == pytest.approx(tau * w, rel=1e-12)


def test_direct_input_of_a_damped_tyre_needs_dt():
    z = np.zeros((10, 4))
    with pytest.raises(ValueError, match="dt"):
        direct_input(DAMPED, z, z, z)
    np.testing.assert_array_equal(direct_input(DAMPED, z, z, z, dt=1e-3), np.zeros((10, 2)))


# ---------------------------------------------------------------------------------------------
# The Kalman model


def test_kalman_observation_is_the_equation_of_motion_with_the_input_rate():
    vm = half_car(DAMPED)
    model = extended_model(vm.M, vm.C, vm.K, vm.Ku, 1e-3, Cu=vm.Cu)
    rng = np.random.default_rng(5)
    z, zd, u, ud = rng.normal(size=4), rng.normal(size=4), rng.normal(size=2), rng.normal(size=2)
    acc = np.linalg.solve(vm.M, vm.Ku @ u + vm.Cu @ ud - vm.C @ zd - vm.K @ z)
    np.testing.assert_allclose(model.H[:4] @ np.r_[z, zd, u, ud], acc, rtol=1e-10)
    plain = extended_model(vm.M, vm.C, vm.K, vm.Ku, 1e-3)
    assert np.all(plain.H[:4, 10:] == 0) and np.any(model.H[:4, 10:] != 0)


# ---------------------------------------------------------------------------------------------
# The objective on the independent generator's data


@pytest.fixture(scope="module")
def independent_run():
    """A tyre-damped truck over a 20 m bridge, made by the independent full-FE generator."""
    return exact_measurement(), BEAM


def test_objective_with_known_tyre_damping_fits_the_independent_generator(independent_run):
    """J at the truth with cu known is far below J with the tyres taken as pure springs (the
    model error issue 27 measured), and below J a 2 % stiffer bridge gives: the residual left is
    the generator's finer mesh and other integrator."""
    meas, beam = independent_run
    known = Known.from_truth(DAMPED, beam)
    truth = pack(DAMPED, beam)
    j_known = Objective(meas, known)(truth)
    j_springs = Objective(meas, dataclasses.replace(known, cu1=0.0, cu2=0.0))(truth)
    stiffer = truth.copy()
    stiffer[12:] *= 1.02
    j_stiffer = Objective(meas, known)(stiffer)
    # measured: 6.2e-11 against 1.3e-5 (an undamped truck on the same road and bridge: 6.1e-11)
    assert j_known < 1e-3 * j_springs, (j_known, j_springs)
    assert j_known < 0.1 * j_stiffer, (j_known, j_stiffer)


def test_compiled_and_plain_objective_agree_with_tyre_damping(independent_run):
    meas, beam = independent_run
    known = Known.from_truth(DAMPED, beam)
    truth = pack(DAMPED, beam)
    plain = Objective(meas, known, backend="numpy")
    fast = Objective(meas, known)
    rng = np.random.default_rng(2)
    thetas = np.stack([truth, truth * 1.01, truth * rng.uniform(0.9, 1.1, truth.size)])
    assert_compiled_equals_plain(plain, fast, thetas)
    # noise propagation: the compiled batch equals the plain path, realisation by realisation
    assert_noise_equals_plain(plain, fast, thetas[1], rng.normal(size=(2, *meas.acc.shape)) * 0.05)


def test_compiled_path_with_identified_tyre_damping_equals_the_plain_one(independent_run):
    """cu1, cu2 in theta (``[prior] cu1, cu2``): the compiled residual, batch and Jacobian equal
    the plain NumPy path's (its Jacobian by forward differences of the plain residual); the cu
    columns are not zero (the data see the tyre damping), and J at the truth is the known-cu J."""
    from vbisi.inverse.identifiability import log_jacobian

    meas, beam = independent_run
    known = Known.from_truth(DAMPED, beam, cu_identified=True)
    truth = pack(DAMPED, beam, tyre_damping=True)
    plain = Objective(meas, known, backend="numpy")
    fast = Objective(meas, known)
    rng = np.random.default_rng(4)
    thetas = np.stack([truth, truth * rng.uniform(0.9, 1.1, truth.size)])
    ref = assert_compiled_equals_plain(plain, fast, thetas)
    assert plain(truth) == pytest.approx(
        Objective(meas, Known.from_truth(DAMPED, beam), backend="numpy")(truth[:-2])
    )
    jac_fast = fast.fast.jacobian(thetas[1])
    jac_plain = log_jacobian(plain, thetas[1])
    assert jac_fast.shape == jac_plain.shape == (ref.shape[1], truth.size)
    np.testing.assert_allclose(jac_fast, jac_plain, atol=1e-4 * np.abs(jac_plain).max())  # forward vs central
    assert np.all(np.linalg.norm(jac_fast[:, -2:], axis=0) > 0.05 * np.linalg.norm(jac_fast, axis=0).max())


def test_kalman_objective_uses_the_tyre_damping(independent_run):
    """The Kalman input with cu known fits the damped truck better than pure springs do (measured
    6.5e-6 against 2.1e-5; the filter's own floor with Table 3's Q and R, an undamped truck on
    the same road, is 1.3e-5)."""
    meas, beam = independent_run
    known = Known.from_truth(DAMPED, beam)
    truth = pack(DAMPED, beam)
    j_known = Objective(meas, known, input="kalman")(truth)
    j_springs = Objective(meas, dataclasses.replace(known, cu1=0.0, cu2=0.0), input="kalman")(truth)
    assert j_known < 0.5 * j_springs, (j_known, j_springs)


# ---------------------------------------------------------------------------------------------
# Configuration and the command line


def test_known_tyre_damping_is_read_and_written_only_when_given():
    cfg = parse_identification(identification("cu1 = 1e4\ncu2 = 8e3"))
    assert (cfg.known.cu1, cfg.known.cu2) == (1e4, 8e3)
    assert cfg.to_dict()["known"]["cu1"] == 1e4
    plain = parse_identification(identification())
    assert (plain.known.cu1, plain.known.cu2) == (0.0, 0.0)
    assert set(plain.to_dict()["known"]) == {"M", "D", "length", "elements"}
    assert len(plain.to_dict()["prior"]) == 19


def test_simulate_a_tyre_damped_vehicle_and_its_identification_file(tmp_path, capsys):
    """`vbisi scenario` text plus cu in [vehicle]: the run differs from the undamped one, and the
    identification file written beside it states the tyre damping as known."""
    from vbisi.cli.commands import _preset_text

    base = _preset_text("truck")
    damped = base.replace("[vehicle]", "[vehicle]\ncu1 = 1e4\ncu2 = 1e4", 1)
    runs = {}
    for name, text in (("plain", base), ("damped", damped)):
        path = tmp_path / f"{name}.toml"
        path.write_text(text)
        out = tmp_path / name
        assert main(["simulate", str(path), "--out", str(out), "--quiet"]) == 0
        runs[name] = np.genfromtxt(out / "run.csv", delimiter=",", names=True)
        truth = json.loads((out / "truth.json").read_text())
        assert ("cu1" in truth["scenario"]["vehicle"]) == (name == "damped")
    acc_p, acc_d = runs["plain"]["acc_u1"], runs["damped"]["acc_u1"]
    assert np.sqrt(np.mean((acc_d - acc_p) ** 2)) > 0.05 * np.sqrt(np.mean(acc_p**2))
    ident = (tmp_path / "damped" / "identification.toml").read_text()
    assert "cu1 = 10000" in ident and "cu2 = 10000" in ident
    assert "cu1" not in (tmp_path / "plain" / "identification.toml").read_text()


def test_negative_tyre_damping_message_names_the_key(tmp_path, capsys):
    from vbisi.cli.commands import _preset_text

    path = tmp_path / "bad.toml"
    path.write_text(_preset_text("truck").replace("[vehicle]", "[vehicle]\ncu1 = -10", 1))
    assert main(["simulate", str(path), "--out", str(tmp_path / "o"), "--quiet"]) != 0
    err = capsys.readouterr().err
    assert "vehicle.cu1" in err and ">= 0" in err


def test_round_trip_through_vbisi_simulator():
    """vbisi's own simulator -> objective: with cu known, J at the truth is far below J with the
    tyres as pure springs and below J of a 1 % change of every parameter (measured: 4.3e-11,
    5.6e-5 and 7.3e-10). Not at the rounding floor: the simulator integrates the tyre damper's
    impulse exactly per step, the identification integrates the sampled accelerations by
    Newmark's kinematics (as it must for measured data)."""
    from vbisi.app.workflows import simulate_scenario
    from vbisi.experiments.validate import paper_scenario

    sc = paper_scenario(False)
    sc = dataclasses.replace(sc, vehicle=dataclasses.replace(sc.vehicle, cu1=1e4, cu2=1.2e4))
    cr = simulate_scenario(sc)
    meas = Measurement(cr.result.t, cr.result.x_axles, cr.acc)
    obj = Objective(meas, Known.from_truth(sc.vehicle, sc.beam))
    truth = pack(sc.vehicle, sc.beam)
    springs = Objective(meas, dataclasses.replace(obj.known, cu1=0.0, cu2=0.0))
    assert obj(truth) < 1e-4 * springs(truth)
    assert obj(truth) < 0.2 * obj(truth * 1.01)


@pytest.mark.slow
def test_simulate_then_identify_a_tyre_damped_truck_through_the_command(tmp_path):
    """`vbisi simulate` of the truck with tyre damping, then `vbisi identify` with the file
    written beside the run (cu in [known], prior drawn within 20 %): result.json keeps its
    parameters (the 19 unknowns, ms and d2), states the known tyre damping, and the noise-free fit
    finds f1 within 0.5 %."""
    from vbisi.cli.commands import _preset_text

    scenario = tmp_path / "truck.toml"
    scenario.write_text(_preset_text("truck").replace("[vehicle]", "[vehicle]\ncu1 = 1e4\ncu2 = 1e4", 1))
    out = tmp_path / "sim"
    assert main(["simulate", str(scenario), "--out", str(out), "--quiet"]) == 0
    res = tmp_path / "res"
    assert main(["identify", str(out / "run.csv"), "--config", str(out / "identification.toml"),
                 "--out", str(res), "--quiet"]) == 0  # fmt: skip
    doc = json.loads((res / "result.json").read_text())
    truth = json.loads((out / "truth.json").read_text())
    assert len(doc["parameters"]) == 21 and "cu1" not in doc["parameters"]
    assert doc["config"]["known"]["cu1"] == 1e4
    assert abs(doc["bridge_frequencies_hz"][0] / truth["bridge_frequencies_hz"][0] - 1) < 5e-3
