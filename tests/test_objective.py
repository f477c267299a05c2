"""The VBISI objective (Eq. 46): exact at the truth on noise-free data, rising away from it."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from vbisi.errors import InputError
from vbisi.experiments.validate import NOISE_FREE_KALMAN
from vbisi.inverse.objective import KalmanOptions, Measurement, Objective
from vbisi.model.params import Known


def _unit(j, n, factor):
    d = np.ones(n)
    d[j] = factor
    return d


def test_J_at_truth_is_round_off_when_axle_samples_align(paper_case_aligned):
    c = paper_case_aligned
    obj = Objective(c.measurement, c.known)
    J0 = obj(c.truth)
    J1 = obj(c.truth * _unit(15, c.truth.size, 1.01))  # EI_4 + 1 %
    # No interpolation error when the rear axle samples the front axle's positions: the only
    # error left is round-off (and the coupling iteration's 1e-12 tolerance).
    assert J0 < 1e-12 * J1
    assert J0 / np.sum(obj.road(c.truth).R1 ** 2) < 1e-20


def test_J_at_truth_small_with_interpolation(paper_case):
    c = paper_case
    obj = Objective(c.measurement, c.known)
    J0 = obj(c.truth)
    # A 0.1 % change of any parameter raises J above the interpolation floor at the truth: by
    # more than 5x for all but the weakest (alpha, beta and the end elements' EI, which only
    # their combination with the others determines), by 40x for the well-determined ones.
    ratios = np.array([obj(c.truth * _unit(j, c.truth.size, 1.001)) / J0 for j in range(c.truth.size)])
    assert np.all(ratios[[0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 13, 14, 15, 16, 17]] > 40)
    assert np.all(ratios[[11, 12, 18]] > 5) and ratios[10] > 1.2
    assert J0 < 1e-9 * np.sum(obj.road(c.truth).R1 ** 2)


@pytest.mark.parametrize("j", [0, 1, 3, 5, 7, 9, 10, 11, 12, 15, 18])
def test_J_rises_away_from_truth(paper_case, j):
    c = paper_case
    obj = Objective(c.measurement, c.known)
    values = [obj(c.truth * _unit(j, c.truth.size, f)) for f in (1.0, 1.02, 1.05)]
    assert values[0] < values[1] < values[2]
    values = [obj(c.truth * _unit(j, c.truth.size, f)) for f in (1.0, 0.98, 0.95)]
    assert values[0] < values[1] < values[2]


def test_infeasible_theta_is_inf(paper_case):
    c = paper_case
    obj = Objective(c.measurement, c.known)
    bad = []
    t = c.truth.copy()
    t[3] = -1.0  # negative ks1
    bad.append(t)
    t = c.truth.copy()
    t[5] = t[6] = 0.5 * c.known.M  # mu1 + mu2 = M
    bad.append(t)
    t = c.truth.copy()
    t[0] = c.known.D  # d1 = D
    bad.append(t)
    t = c.truth.copy()
    t[12] = np.nan
    bad.append(t)
    bad.append(c.truth[:-1])  # wrong length
    for theta in bad:
        assert obj(theta) == np.inf
        assert np.all(obj.residual(theta) == np.inf)


def test_bridge_and_input_at_truth_reproduce_the_simulation(paper_case):
    c = paper_case
    res = c.crossing.result
    obj = Objective(c.measurement, c.known)
    b = obj.bridge(c.truth)
    # The bridge under the measured contact forces is the coupled simulation's bridge.
    scale = np.abs(res.bridge_profile).max()
    assert np.abs(b.profile - res.bridge_profile).max() < 1e-9 * scale
    assert np.abs(b.y_mid - res.y_mid).max() < 1e-9 * np.abs(res.y_mid).max()
    # The direct input equals the true input up to the unknown integration constant.
    u = obj.input_profile(c.truth)
    d = u - res.u
    assert np.abs(d - d[0]).max() < 1e-10 * np.abs(res.u).max()


def test_residual_is_the_filtered_road_difference(paper_case):
    c = paper_case
    obj = Objective(c.measurement, c.known, highpass_hz=None, lowpass_per_m=None, detrend_degree=1)
    theta = c.truth * 1.03
    road = obj.road(theta)
    r = obj.residual(theta)
    assert np.allclose(r, obj.filter(road.R1 - road.R2), rtol=0, atol=1e-12 * np.abs(r).max())


def test_kalman_input_agrees_with_direct_on_noise_free_data(paper_case):
    c = paper_case
    direct = Objective(c.measurement, c.known)
    kf = Objective(c.measurement, c.known, input="kalman", kalman=NOISE_FREE_KALMAN)
    ud, uk = direct.input_profile(c.truth), kf.input_profile(c.truth)
    after = c.measurement.t > 0.2  # the filter's start-up transient
    d = (uk - ud)[after]
    d = d - d.mean(axis=0)
    assert np.sqrt(np.mean(d**2)) < 1e-4 * np.sqrt(np.mean(ud**2))
    # Its J is small at the truth and rises away from it.
    J0 = kf(c.truth)
    assert J0 < 0.1 * kf(c.truth * _unit(15, c.truth.size, 1.02))
    # The steady-state path (no adaptation) agrees with the exact filter after the transient.
    kf_steady = Objective(c.measurement, c.known, input="kalman",
                          kalman=dataclasses.replace(NOISE_FREE_KALMAN, adaptive=False))  # fmt: skip
    us = kf_steady.input_profile(c.truth)
    assert (
        np.abs((us - ud)[c.measurement.t > 1.0] - (us - ud)[c.measurement.t > 1.0].mean(0)).max()
        < 1e-3 * np.abs(ud).max()
    )
    # Its record-dependent set-up is cached; other Kalman settings on the same objective are
    # honoured (not the cached ones), and the compiled residual equals the plain one.
    assert np.array_equal(kf_steady.input_profile(c.truth), us)
    kf_steady.kalman = dataclasses.replace(kf_steady.kalman, smoother=False)
    assert np.abs(kf_steady.input_profile(c.truth) - us).max() > 1e-9 * np.abs(us).max()
    kf_steady.kalman = dataclasses.replace(kf_steady.kalman, smoother=True)
    assert np.array_equal(kf_steady.input_profile(c.truth), us)
    plain = Objective(c.measurement, c.known, input="kalman", backend="numpy", kalman=kf_steady.kalman)
    theta = c.truth * 1.01
    ref = plain.residual(theta)
    assert np.abs(kf_steady.residual(theta) - ref).max() <= 1e-9 * np.abs(ref).max()


def test_bad_measurements_are_input_errors(paper_case):
    m = paper_case.measurement
    known = paper_case.known
    acc = m.acc.copy()
    acc[10, 2] = np.nan
    with pytest.raises(InputError, match="acc_u1"):
        Measurement(m.t, m.x, acc)
    t = m.t.copy()
    t[5], t[6] = t[6], t[5]
    with pytest.raises(InputError, match="t: time must increase"):
        Measurement(t, m.x, m.acc)
    t = m.t.copy()
    t[100:] += 0.5e-3
    with pytest.raises(InputError, match="uniformly sampled"):
        Measurement(t, m.x, m.acc)
    x = m.x.copy()
    x[50, 0] = x[49, 0]
    with pytest.raises(InputError, match="x1"):
        Measurement(m.t, x, m.acc)
    far = Measurement(m.t, m.x + 1000.0, m.acc)
    with pytest.raises(InputError, match="ever on the bridge"):
        Objective(far, known)
    with pytest.raises(InputError, match=r"method\.input"):
        Objective(m, known, input="magic")
    with pytest.raises(InputError, match=r"kalman\.q"):
        KalmanOptions(q=(1.0,) * 3)


def test_a_common_scale_of_all_masses_and_stiffnesses_is_invisible(paper_case):
    # Paper Sec. 4.5.2: multiplying every mass, damping and stiffness (vehicle and bridge) by
    # one factor leaves R1 - R2 unchanged, which is why the total mass M must be known.
    c = paper_case
    s = 1.3
    scaled = c.truth.copy()
    scaled[[1, 2, 3, 4, 5, 6, 7, 8, 9]] *= s  # cs, ks, mu, ku, rhoA
    scaled[12:] *= s  # EI
    known_s = Known(c.known.M * s, c.known.D, c.known.length, c.known.n_elements)
    r = Objective(c.measurement, c.known).residual(c.truth * _unit(15, c.truth.size, 1.05))
    scaled_off = scaled * _unit(15, c.truth.size, 1.05)
    r_s = Objective(c.measurement, known_s).residual(scaled_off)
    assert np.abs(r_s - r).max() < 1e-9 * np.abs(r).max()


@pytest.mark.parametrize("input_method", ["direct", "kalman"])
def test_compiled_backend_equals_the_plain_path(paper_case, input_method):
    c = paper_case
    rng = np.random.default_rng(4)
    acc = c.measurement.acc + rng.standard_normal(c.measurement.acc.shape) * 0.01
    meas = Measurement(c.measurement.t, c.measurement.x, acc)
    kw = {"input": input_method, "highpass_hz": 2.0, "lowpass_per_m": 3.0}
    if input_method == "kalman":
        kw["kalman"] = dataclasses.replace(KalmanOptions(), adaptive=False)
    fast = Objective(meas, c.known, backend="numba", **kw)
    plain = Objective(meas, c.known, backend="numpy", **kw)
    for theta in (c.truth, c.truth * rng.uniform(0.9, 1.1, c.truth.size)):
        a, b = fast.residual(theta), plain.residual(theta)
        assert np.abs(a - b).max() < 1e-9 * np.abs(b).max()
    bad = c.truth.copy()
    bad[0] = -1
    assert fast(bad) == np.inf and np.all(fast.residual(bad) == np.inf)
    assert np.all(fast.residual(c.truth[:5]) == np.inf)
    batch = fast.residuals(np.stack([c.truth, c.truth * 1.01]))
    assert np.abs(batch[1] - plain.residual(c.truth * 1.01)).max() < 1e-9 * np.abs(batch[1]).max()


def test_with_accelerations_equals_a_new_objective(paper_case):
    c = paper_case
    rng = np.random.default_rng(8)
    acc = c.measurement.acc + rng.standard_normal(c.measurement.acc.shape) * 0.02
    base = Objective(c.measurement, c.known, highpass_hz=2.0, lowpass_per_m=3.0)
    fresh = Objective(Measurement(c.measurement.t, c.measurement.x, acc), c.known, highpass_hz=2.0,
                      lowpass_per_m=3.0, gravity=0.0, backend="numpy")  # fmt: skip
    copied = base.with_accelerations(acc, gravity=0.0)
    theta = c.truth * 1.02
    assert np.array_equal(copied.residual(theta), fresh.residual(theta))
    # The original is untouched.
    assert base.gravity != 0.0 and base.measurement.acc is c.measurement.acc
