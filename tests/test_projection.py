"""Variable projection (vbisi.inverse.varpro) and the robust default optimizer.

Independent truth: the parameters a crossing was simulated with (vbisi's own simulation, and
VBI-2D's peer run in tests/data/vbi2d_runs/, data vbisi did not make).
"""

from __future__ import annotations

import dataclasses
import gzip
from pathlib import Path

import numpy as np
import pytest

from vbisi.inverse.identify import DEFAULT_OPTIMIZER, identify
from vbisi.inverse.objective import Measurement, Objective
from vbisi.inverse.varpro import VehicleProjection, screen_bridge
from vbisi.model.params import Beam, HalfCar, Known, pack, unpack

DATA = Path(__file__).parent / "data" / "vbi2d_runs"


def _vbi2d(name: str):
    with gzip.open(DATA / name, "rt") as fh:
        d = np.genfromtxt(fh, delimiter=",", names=True)
    sel = d["x1_front_m"] >= -5.0
    t = d["t_s"][sel] - d["t_s"][sel][0]
    x = np.column_stack([d["x1_front_m"][sel], d["x2_rear_m"][sel]])
    acc = np.column_stack(
        [d[c][sel] for c in ("zs1_acc_m_s2", "zs2_acc_m_s2", "zu1_acc_m_s2", "zu2_acc_m_s2")]
    )
    vehicle = HalfCar(ms=10500.0, d1=2.5, d2=2.5, mu1=900.0, mu2=900.0, cs1=1e4, cs2=1e4,
                      ks1=6e6, ks2=6e6, ku1=1.75e6, ku2=1.75e6, inertia=50000.0)  # fmt: skip
    beam = Beam(length=25.0, n_elements=7, EI=4.865e10, rhoA=18358.0, alpha=1.234, beta=4.668e-4)
    return Measurement(t, x, acc), vehicle, beam


def test_projection_recovers_the_vehicle_at_the_true_bridge(paper_case):
    c = paper_case
    obj = Objective(c.measurement, c.known, highpass_hz=2.0, lowpass_per_m=3.0)
    prior = c.truth * 1.2
    proj = VehicleProjection(obj, prior)
    vehicle, J = proj.solve(unpack(c.truth, c.known)[1])
    # The nine vehicle unknowns in closed form from the linear coefficients: exact to the
    # residual's rounding floor, whatever the prior.
    assert np.max(np.abs(vehicle / c.truth[:9] - 1)) < 1e-3
    assert J <= 2 * obj(c.truth)
    # The plain path (modal Newmark in NumPy) gives the same columns as the compiled one.
    plain = dataclasses.replace(obj, backend="numpy")
    beam = unpack(c.truth, c.known)[1]
    a, b = VehicleProjection(plain, prior).bridge_columns(beam), proj.bridge_columns(beam)
    assert np.max(np.abs(a - b)) < 1e-9 * np.max(np.abs(b))


def test_projection_on_peer_data_with_its_own_pitch_inertia():
    # VBI-2D's truck has I = 0.762 ms d1 d2: the projection holds that term at the prior's value
    # and is then approximate, still close to VBI-2D's vehicle at VBI-2D's bridge.
    meas, vehicle, beam = _vbi2d("e01truck_const12_isoA_damp3.csv.gz")
    known = Known.from_truth(vehicle, beam)
    obj = Objective(meas, known, highpass_hz=2.0, lowpass_per_m=3.0, gravity=9.81)
    truth = pack(vehicle, beam)
    veh, _ = VehicleProjection(obj, truth * 1.1).solve(beam)
    assert abs(veh[0] / truth[0] - 1) < 0.02  # d1
    assert np.all(np.abs(veh[[5, 6, 7, 8]] / truth[[5, 6, 7, 8]] - 1) < 0.1)  # mu, ku


def test_columns_fast_equal_plain_and_zero_inertia_column(paper_case):
    """The compiled bridge columns are the plain modal path's; with Eq. 7's inertia (f = 1) the
    pitch-inertia column is zero (skipped, not computed) on both."""
    c = paper_case
    assert c.known.inertia_factor == 1.0
    obj = Objective(c.measurement, c.known, highpass_hz=2.0, lowpass_per_m=3.0)
    plain = dataclasses.replace(obj, backend="numpy")
    beam = unpack(c.truth * 1.05, c.known)[1]
    B = VehicleProjection(obj, c.truth).bridge_columns(beam)
    ref = VehicleProjection(plain, c.truth).bridge_columns(beam)
    assert not np.any(B[:, 4]) and not np.any(ref[:, 4])
    assert np.abs(B - ref).max() <= 1e-9 * np.abs(ref).max()


def test_screen_finds_the_bridge_scale(paper_case):
    c = paper_case
    obj = Objective(c.measurement, c.known, highpass_hz=2.0, lowpass_per_m=3.0)
    prior = c.truth.copy()
    prior[9] *= 1.0 / 1.19  # rhoA
    prior[12:] *= 0.75  # every EI
    theta, info = screen_bridge(
        obj, prior, stiffness=np.geomspace(0.6, 1.6, 9), mass=np.geomspace(0.7, 1.4, 5)
    )
    ks, ms = info["best"]
    # The grid steps by 13 % in stiffness and 19 % in mass; the bridge's frequency is what the
    # data fix best (f1 ~ sqrt(EI / rhoA)): the best point's is the truth's within a grid step.
    assert abs(np.sqrt(ks * 0.75 / (ms / 1.19)) - 1) < 0.07
    assert np.min(info["grid"]) == info["J"] and np.isfinite(info["J"])
    assert obj(theta) < obj(prior)


def test_robust_default_converges_from_25_percent_priors(paper_case):
    assert DEFAULT_OPTIMIZER == "robust"
    c = paper_case
    obj = Objective(c.measurement, c.known, highpass_hz=2.0, lowpass_per_m=3.0)
    f1 = None
    for seed in (0, 1):
        rng = np.random.default_rng(1000 + seed)
        prior = c.truth * rng.uniform(0.75, 1.25, c.truth.size)
        r = identify(obj, prior, rng=seed, prior_sigma=0.12)
        from vbisi.model.bridge import natural_frequencies

        f1 = natural_frequencies(unpack(c.truth, c.known)[1], 1)[0]
        assert abs(r.frequencies_hz[0] / f1 - 1) < 5e-3
        assert np.median(np.abs(r.x / c.truth - 1)) < 1e-2
        assert r.extra["runs"][0]["start"] == "given"


@pytest.mark.slow
def test_peer_run_identifies_f1_from_25_percent_priors():
    meas, vehicle, beam = _vbi2d("e01truck_const12_isoA_damp3.csv.gz")
    obj = Objective(meas, Known.from_truth(vehicle, beam), highpass_hz=2.0, lowpass_per_m=3.0, gravity=9.81)
    truth = pack(vehicle, beam)
    for seed in range(3):
        prior = truth * np.random.default_rng(1000 + seed).uniform(0.75, 1.25, truth.size)
        r = identify(obj, prior, rng=seed, prior_sigma=0.12)
        assert abs(r.frequencies_hz[0] / 4.0915 - 1) < 5e-3
