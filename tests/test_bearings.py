"""A deck's ends on elastic bearings: the step under the tyre at its crossing time (issue 27).

Where a deck end stands on a bearing it deflects under the traffic, so the road under a tyre
steps by the end's deflection as the axle passes the joint. The objective models the step at
its exact (sub-sample) crossing time: the axle's acceleration jumps there
(:func:`vbisi.inverse.signals.integrate_across_jumps`) and the bridge's load switches there
(:func:`vbisi.model.steps.joint_kicks`). Reference values come from closed forms (the
exact integrals of a jump, crossing times of axles at constant speed), from SciPy's adaptive
ODE solver (a mode under a load switched between samples) and from the independent generator
(:mod:`vbisi.synth.independent`), whose rigid-support floor on the same road bounds the one on
bearings.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
import scipy.integrate

from vbisi.inverse.objective import Measurement, Objective
from vbisi.inverse.signals import deck_end_crossings, free_ends, integrate_across_jumps
from vbisi.model.integration import integrate_acceleration, modal_coefficients
from vbisi.model.params import PAPER_VEHICLE, Beam, Known, pack
from vbisi.model.steps import joint_kicks

EI, RHOA, ALPHA, BETA = 5.5e10, 1.8e4, 0.7024, 0.0052


# ---------------------------------------------------------------------------------------------
# The crossings and the integration across a jump


def test_crossings_of_the_deck_ends_at_constant_speed():
    """Axles at 10 m/s from x1 = -1.0037 m, wheelbase 4.85 m, 1 ms samples, a 30 m deck: the
    front axle is at 0 at t = 0.10037 s (step 100, fraction 0.37), at 30 m at 3.10037 s; the
    rear one 0.485 s later. Only the ends asked for (those on bearings) are reported."""
    dt, v, x0, D, L = 1e-3, 10.0, -1.0037, 4.85, 30.0
    t = np.arange(4000) * dt
    x = np.column_stack([x0 + v * t, x0 - D + v * t])
    got = deck_end_crossings(x, L, 7, (0, 7))
    want = []
    for axle, start in ((0, x0), (1, x0 - D)):
        for node, end in ((0, 0.0), (7, L)):
            tc = (end - start) / v / dt  # in samples
            want.append((axle, math.floor(tc), tc - math.floor(tc), node == 0, node))
    want.sort(key=lambda c: (c[1], c[0]))
    assert [(c.axle, c.step, c.entering, c.node) for c in got] == [w[:2] + w[3:] for w in want]
    np.testing.assert_allclose([c.fraction for c in got], [w[2] for w in want], atol=1e-9)
    assert [c.node for c in deck_end_crossings(x, L, 7, (7,))] == [7, 7]
    assert deck_end_crossings(x, L, 7, ()) == ()
    assert free_ends(7, (0, 7)) == () and free_ends(7, ()) == (0, 7) and free_ends(8, (0, 4)) == (8,)


def test_integration_across_a_jump_is_exact_for_a_jump_on_a_linear_signal():
    """a(t) = 0.4 + 3 t + J H(t - t_c), t_c between samples: what the jump adds to the
    integrals is exactly J (t - t_c) and J (t - t_c)^2 / 2 (the extrapolations of a linear
    signal are exact), whatever the fraction; without jumps the result is
    integrate_acceleration's, bit for bit."""
    dt, n = 1e-3, 300
    t = np.arange(n) * dt
    smooth = 0.4 + 3.0 * t
    v0, x0 = integrate_acceleration(smooth, dt)
    for k, frac, J in ((57, 0.3, 0.09), (120, 0.0, -0.2), (200, 0.999, 1.5)):
        tc = (k + frac) * dt
        acc = (smooth + J * (np.arange(n) > k))[:, None]
        vel, disp = integrate_across_jumps(acc, dt, ((0, k, frac),))
        after = np.maximum(t - tc, 0.0)
        np.testing.assert_allclose(vel[:, 0] - v0, J * after, rtol=0, atol=1e-14)
        np.testing.assert_allclose(disp[:, 0] - x0, 0.5 * J * after**2, rtol=0, atol=1e-14)
    acc = np.random.default_rng(0).normal(size=(n, 4))
    for a, b in zip(integrate_across_jumps(acc, dt), integrate_acceleration(acc, dt), strict=True):
        assert np.array_equal(a, b)


def test_integration_across_jumps_on_stacked_signals():
    """Time last and channels on axis 1 (noise realisations): the same as one by one."""
    dt = 1e-3
    acc = np.random.default_rng(1).normal(size=(3, 4, 500))
    jumps = ((2, 100, 0.25), (3, 340, 0.8))
    vel, disp = integrate_across_jumps(acc, dt, jumps, axis=-1, channel_axis=1)
    for j in range(3):
        v1, d1 = integrate_across_jumps(acc[j].T, dt, jumps)
        np.testing.assert_allclose(vel[j], v1.T, rtol=1e-13, atol=1e-15)
        np.testing.assert_allclose(disp[j], d1.T, rtol=1e-13, atol=1e-15)


# ---------------------------------------------------------------------------------------------
# The bridge's load switched between samples


def _mode_state(w2, cm, load, t0, t1, state):
    """q'' + cm q' + w2 q = load(t) on [t0, t1] from ``state`` by SciPy's adaptive solver."""
    sol = scipy.integrate.solve_ivp(
        lambda t, s: [s[1], load(t) - cm * s[1] - w2 * s[0]], (t0, t1), state,
        method="DOP853", rtol=1e-12, atol=1e-16,
    )  # fmt: skip
    return sol.y[:, -1]


@pytest.mark.parametrize("hz", [3.4, 300.0])
@pytest.mark.parametrize("fraction", [0.0, 0.3, 0.85])
def test_joint_kicks_give_the_exact_response_to_a_load_switched_between_samples(hz, fraction):
    """One mode (3.4 Hz lightly damped; 300 Hz overdamped by the paper's beta), dt = 1 ms, the
    load's shape ``pe`` at the end and ``pa`` under the axle at its on-deck sample. Entering at
    t_c: zero before, linear from pe to pa after; leaving: linear from pa to pe until t_c, zero
    after. The recurrence's own step (the load ramped between samples) plus the kick is the
    solution of the ODE at t_{k+1} (SciPy's DOP853 from rest at t_k)."""
    w2 = (2 * math.pi * hz) ** 2
    cm = ALPHA + BETA * w2
    dt, pe, pa = 1e-3, 0.8, 1.3
    tc = fraction * dt
    c = modal_coefficients(np.array([w2]), np.array([cm]), dt, True)[:, 0]
    for entering in (True, False):
        gx, gv = joint_kicks(np.array([w2]), np.array([cm]), dt, True, fraction, entering,
                             np.array([pa]), np.array([pe]))  # fmt: skip
        if entering:
            ramp = np.array([c[5] * pa, c[7] * pa])  # fo = 0, f = pa
            want = (_mode_state(w2, cm, lambda t: pe + (pa - pe) * (t - tc) / (dt - tc), tc, dt, [0.0, 0.0])
                    if tc < dt else np.zeros(2))  # fmt: skip
        else:
            ramp = np.array([c[4] * pa, c[6] * pa])  # fo = pa, f = 0
            mid = (_mode_state(w2, cm, lambda t: pa + (pe - pa) * t / tc, 0.0, tc, [0.0, 0.0])
                   if tc > 0 else np.zeros(2))  # fmt: skip
            want = _mode_state(w2, cm, lambda t: 0.0, tc, dt, mid)
        got = ramp + np.array([gx[0], gv[0]])
        scale = np.abs(ramp).max()
        np.testing.assert_allclose(got, want, rtol=0, atol=1e-8 * scale)


# ---------------------------------------------------------------------------------------------
# On the independent generator's data


def _crossing(stiffness, substeps=16):
    from vbisi.model.road import iso8608_profile
    from vbisi.synth.independent import simulate_crossing

    springs = None if stiffness is None else [stiffness, stiffness]
    beam = Beam(30.0, 7, EI, RHOA, ALPHA, BETA, support_stiffness=springs)
    road = iso8608_profile("A", -60.0, 120.0, np.random.default_rng(3))
    res = simulate_crossing(PAPER_VEHICLE, beam, road, 10.0, x_start=-25.0, x_after=15.0, substeps=substeps)
    x = res.x_axles
    keep = np.flatnonzero((x[:, 0] >= -10.0) & (x[:, 1] <= 40.0))
    meas = Measurement(res.t[keep] - res.t[keep[0]], x[keep], res.zdd[keep])
    return meas, Known.from_truth(PAPER_VEHICLE, beam), pack(PAPER_VEHICLE, beam)


@pytest.fixture(scope="module")
def rigid_floor():
    meas, known, truth = _crossing(None)
    return Objective(meas, known)(truth)


@pytest.mark.parametrize("stiffness", [1e10, 1e9])
def test_the_floor_on_bearings_is_the_rigid_spans(stiffness, rigid_floor):
    """The generator's exact data of the 30 m span on bearings (16 internal steps per sample,
    so that its own contact switch is 62.5 us late at most) leave the objective at the truth
    within 2.5x the simply supported span's floor on the same road (the generator's finer mesh):
    the joints add almost nothing. Measured: 3.9e-12 (1e10 N/m) and 5.1e-12 (1e9 N/m) against
    2.6e-12; with the steps sampled at 1 ms as before, 1.0e-11 and 6.7e-10."""
    meas, known, truth = _crossing(stiffness)
    obj = Objective(meas, known)
    assert len(obj.crossings) == 4  # both axles over both ends
    assert obj(truth) < 2.5 * rigid_floor


def test_moved_positions_move_the_joints_alike_on_both_paths():
    """An offset (and noise-only accelerations) on bearings: the crossings move with the
    positions, and the compiled path, the plain one and the noise residuals agree."""
    meas, known, truth = _crossing(1e9, substeps=4)
    plain, fast = Objective(meas, known, backend="numpy"), Objective(meas, known)
    theta = truth * np.random.default_rng(4).uniform(0.95, 1.05, truth.size)
    for off in (0.0, 0.0137, -0.2):
        p, f = plain.with_offset(off), fast.with_offset(off)
        assert p.crossings == f.crossings
        c0, c = plain.crossings[0], p.crossings[0]
        assert (c.step + c.fraction - c0.step - c0.fraction) * 1e-3 == pytest.approx(-off / 10.0, abs=1e-9)
        ref = p.residual(theta)
        np.testing.assert_allclose(f.residual(theta), ref, rtol=0, atol=1e-9 * np.abs(ref).max())
    noise = np.random.default_rng(5).normal(0.0, 0.03, (2, *meas.acc.shape))
    ref = np.array([plain.with_accelerations(n, gravity=0.0).residual(truth) for n in noise])
    np.testing.assert_allclose(fast.noise_residuals(truth, noise), ref, rtol=0, atol=1e-9 * np.abs(ref).max())
    # the compiled profiles under the axles (joint fits take them) are the plain path's
    from vbisi.inverse.compiled import axle_profiles

    # rows 1 and 2 share row 0's beam (only alpha, beta differ, as a Jacobian's steps do) and
    # take its modes: their damping must cover every free DOF's mode (2 Ne + 2 on bearings)
    rows = np.stack([theta, theta, theta])
    rows[1, 10] *= 1.3
    rows[2, 11] *= 1.3
    prof, ok = axle_profiles(fast.fast, rows)
    assert ok.all()
    for r in range(3):
        ref = plain.bridge(rows[r]).profile
        np.testing.assert_allclose(prof[r].T, ref, rtol=0, atol=1e-12 * np.abs(ref).max())
