"""The bridge screen's vehicle projection with damped tyres (issue 27).

The screen (:func:`vbisi.inverse.varpro.screen_bridge`) projects the vehicle out of the residual
for each bridge scale. With damped tyres the direct input goes through each tyre's lag: the
projection must lag its basis as the residual does, and hold time constants the data accept.
Truths: the independent full-FE generator's crossing of a tyre-damped truck
(:mod:`vbisi.synth.independent`, its own tyre dampers; ``tests/_tyre_cases.py``), its vehicle
and bridge as simulated.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from _tyre_cases import BEAM, DAMPED, LEAD, independent_crossing
from vbisi.inverse.objective import Measurement, Objective
from vbisi.inverse.varpro import LAG_RATIOS, VehicleProjection, screen_bridge, screen_lags
from vbisi.model.params import Known, pack, unpack


@pytest.fixture(scope="module")
def measurement():
    from vbisi.synth.independent_raw import exact_run

    cols = exact_run(independent_crossing(), BEAM.length, lead=LEAD)
    acc = np.column_stack([cols[c] for c in ("acc_s1", "acc_s2", "acc_u1", "acc_u2")])
    return Measurement(cols["t"], np.column_stack([cols["x1"], cols["x2"]]), acc)


@pytest.mark.parametrize("identified", [False, True])
@pytest.mark.parametrize("backend", ["numba", "numpy"])
def test_projection_through_the_tyre_lag_recovers_the_vehicle(measurement, identified, backend):
    """At the true bridge and time constants the projected vehicle is the simulated one and the
    projected J is no more than J at the truth (the 9 free coefficients include the truth's).
    Without the lag (the screen before) the projection's J was 4.3e-6 on the vbi2d truck's
    30 m exact session against 6.6e-12 at the truth, its vehicle 40-180 % off."""
    known = Known.from_truth(DAMPED, BEAM, cu_identified=identified)
    truth = pack(DAMPED, BEAM, tyre_damping=identified)
    obj = Objective(measurement, known, backend=backend)
    proj = VehicleProjection(obj, truth)
    assert proj.damped
    vehicle, J = proj.solve(BEAM)
    np.testing.assert_allclose(vehicle, truth[:9], rtol=0.01)
    j_truth = obj(truth)
    assert J <= j_truth * (1 + 1e-6), (J, j_truth)
    # the projected vehicle's own J is the objective's there (the lag at the truth's cu/ku)
    at = truth.copy()
    at[:9] = vehicle
    assert obj(at) < 100 * j_truth + 1e-14


def test_projection_of_a_prewhitened_objective_fits_the_lags_out_before_the_whitening(measurement):
    """A prewhitened objective's projection (the plain path's bridge columns, the lags' free
    responses fitted out, then whitened) recovers the vehicle as the unwhitened one does."""
    known = Known.from_truth(DAMPED, BEAM)
    truth = pack(DAMPED, BEAM)
    obj = Objective(measurement, known).with_whitening(np.array([0.6, -0.2]))
    vehicle, J = VehicleProjection(obj, truth).solve(BEAM)
    np.testing.assert_allclose(vehicle, truth[:9], rtol=0.01)
    assert J <= obj(truth) * (1 + 1e-6)


def test_screen_finds_the_tyres_time_constants_where_the_prior_is_off(measurement):
    """The prior's cu1 20 % low and cu2 10 % high: their ratio 27 % off the truth's. The screen's
    lag search finds the ratio within one of its steps, its J there far below the J at the
    prior's time constants, and an identified cu starts at the screen's time constants."""
    known = Known.from_truth(DAMPED, BEAM, cu_identified=True)
    truth = pack(DAMPED, BEAM, tyre_damping=True)
    prior = truth.copy()
    prior[-2:] *= (0.8, 1.1)
    obj = Objective(measurement, known)
    proj = VehicleProjection(obj, prior)
    _, j_prior = proj.solve(BEAM)
    f = screen_lags(proj, prior)
    _, j_found = proj.solve(BEAM)
    want = (1 / 0.8) / (1 / 1.1)  # the truth's ratio tau1 / tau2 over the prior's
    step = LAG_RATIOS[1] / LAG_RATIOS[0]
    assert abs(np.log(f[0] / f[1] / want)) < np.log(step), f
    assert j_found < 0.05 * j_prior, (j_found, j_prior)
    start, info = screen_bridge(obj, prior)
    assert info["lag"] == pytest.approx(list(f))
    vehicle, _ = unpack(start, known)
    ratio = (vehicle.cu1 / vehicle.ku1) / (vehicle.cu2 / vehicle.ku2)
    assert abs(np.log(ratio / (DAMPED.cu1 / DAMPED.ku1 * DAMPED.ku2 / DAMPED.cu2))) < np.log(step)


def test_undamped_projection_is_unchanged(measurement):
    """Undamped tyres: no lag, the objective's own pre-filtered basis (the screen of before)."""
    undamped = dataclasses.replace(DAMPED, cu1=0.0, cu2=0.0)
    known = Known.from_truth(undamped, BEAM)
    obj = Objective(measurement, known)
    proj = VehicleProjection(obj, pack(undamped, BEAM))
    assert not proj.damped
    _, info = screen_bridge(obj, pack(undamped, BEAM))
    assert "lag" not in info


@pytest.mark.slow
def test_vbi2d_truck_noisy_30m_session_says_f1_is_not_determined(tmp_path):
    """The session ``benchmarks/bench_tyre.py`` found f1 -27 % off with a "determined" f1 whose
    interval missed the truth (VBI-2D's truck, 30 m bridge, white noise; the independent
    generator's data). Its MAP cost has optima at f1 -27 %, -13 %, -4 % and +7 % within 2.1
    of each other (the data's: at the truth J / s2 = 20.2, at the -27 % optimum 12.1, the
    expected 22.3). With the screen through the tyre lags the side starts run, the far one
    reaches the +7 % optimum, and the joined interval holds the truth: f1 is reported
    ``ambiguous`` and not determined (before: ``ambiguous``, the interval [2.07, 2.85] Hz
    against the truth's 3.05 Hz, prior share 0.20, "determined")."""
    import tomllib

    from _tyre_cases import vbi2d_identification, vbi2d_noisy_session
    from vbisi.app.workflows import identify_runs, read_measurement, result_document
    from vbisi.io.config import parse_identification

    run, truth = vbi2d_noisy_session(tmp_path)
    config = parse_identification(tomllib.loads(vbi2d_identification()), "<test>")
    result = identify_runs(read_measurement(run), config)
    doc = result_document(result, config, str(run))
    f1_true = float(truth["bridge_frequencies_hz"][0])
    f1 = doc["uncertainty"]["f1_hz"]
    assert doc["fit_quality"]["status"] == "ambiguous"
    assert any(m["f1_hz"] > f1_true for m in doc["fit_quality"]["modes"])  # an optimum above the truth
    assert f1["ci95"][0] <= f1_true <= f1["ci95"][1], (f1["ci95"], f1_true)
    assert not f1["determined"], f1["prior_share"]
