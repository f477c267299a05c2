"""The simulator's steps at a deck end on bearings, placed between samples (issue 27).

A deck end on an elastic bearing deflects, so the input under a tyre steps where the wheel
enters or leaves the deck, at a time between two samples. The simulator gives the vehicle's
Newmark and the bridge's modal recurrence the exact difference over that interval as a change
of state at the sample after (:mod:`vbisi.model.steps`). References: SciPy's adaptive ODE
solver (the vehicle's exact response to the step against the load linear between samples),
the same crossing at an 8 times finer step, and the identification's own copy of the bridge's
kick (:func:`vbisi.model.steps.joint_kicks`); the comparison with VBI-2D's converged run is
in tests/test_vbi2d_supports.py.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import scipy.integrate

from vbisi.inverse import objective, signals
from vbisi.model import steps
from vbisi.model.bridge import modal_basis
from vbisi.model.integration import ModalIntegrator, NewmarkIntegrator
from vbisi.model.params import Beam, HalfCar
from vbisi.model.road import smooth_road
from vbisi.model.simulation import constant_speed_path, simulate
from vbisi.model.vehicle import half_car

TRUCK = HalfCar(
    ms=10000.0, d1=2.0, d2=2.0, mu1=1000.0, mu2=1000.0, cs1=1e4, cs2=1e4, ks1=1e6, ks2=1e6,
    ku1=1e6, ku2=1e6, inertia=20000.0, cu1=1e4, cu2=1e4,
)  # fmt: skip
"""VBI-2D's shipped two-axle truck with tyre damping (tests/test_vbi2d_supports.py)."""


def _state_matrices(veh):
    n = veh.n_dof
    Minv = np.linalg.inv(veh.M)
    A = np.block([[np.zeros((n, n)), np.eye(n)], [-Minv @ veh.K, -Minv @ veh.C]])
    return A, np.vstack([np.zeros((n, n)), Minv])


def _ode(A, B, load, t0, t1, s0):
    sol = scipy.integrate.solve_ivp(
        lambda t, s: A @ s + B @ load(t), (t0, t1), s0, method="DOP853", rtol=1e-12, atol=1e-16
    )
    return sol.y[:, -1]


@pytest.mark.parametrize("road_rate", ["exact", "backward"])
@pytest.mark.parametrize(
    ("entering", "fraction"), [(True, 0.3), (True, 0.85), (True, 1.0), (False, 0.0), (False, 0.6)]
)
def test_vehicle_step_is_the_exact_response_less_the_load_linear_between_samples(
    road_rate, entering, fraction
):
    """The bridge's part of the rear tyre's input: zero on one side of ``t_e = t_k + fraction dt``,
    a line ``c0 + c1 (t - t_e)`` on the other (and in "backward" its rate an independent line).
    The state change at ``t_{k+1}`` equals the solver's response over ``[t_k, t_{k+1}]`` to the
    true load (``Ku b + Cu b'``, with the impulse ``Cu * step`` at ``t_e`` in "exact") less its
    response to the load the integrator took (``b`` and the sampled rate linear between samples;
    with "exact" the damper's step integral as a constant)."""
    veh = half_car(TRUCK, 9.81)
    A, B = _state_matrices(veh)
    dt, k, n, axle = 1e-3, 5, 12, 1
    t = np.arange(n) * dt
    te = t[k] + fraction * dt
    c0, c1, r0, r1 = -7e-5, 2e-3, 4e-3, -0.5  # m, m/s; the rate's line (m/s, m/s^2)
    side = (t >= te) if entering else (t <= te)
    b = np.where(side, c0 + c1 * (t - te), 0.0)
    bd = np.where(side, r0 + r1 * (t - te), 0.0)
    profile = np.zeros((n, 2))
    rate = np.zeros((n, 2))
    profile[:, axle], rate[:, axle] = b, bd
    crossing = steps.Crossing(axle, k, fraction, entering, 0 if entering else 7)
    got = steps.VehicleSteps(veh.M, veh.C, veh.K, veh.Ku, veh.Cu, (crossing,), dt, road_rate)
    kick = got.kicks(profile, rate if road_rate == "backward" else None)[k + 1]

    Ku, Cu = veh.Ku[:, axle], veh.Cu[:, axle]
    on = (lambda s: s >= te) if entering else (lambda s: s <= te)

    def line(s):
        return c0 + c1 * (s - te)

    true_rate = (lambda s: c1) if road_rate == "exact" else (lambda s: r0 + r1 * (s - te))

    def true_load(s):
        return (Ku * line(s) + Cu * true_rate(s)) if on(s) else np.zeros(veh.n_dof)

    s0 = np.zeros(2 * veh.n_dof)
    if entering:
        mid = _ode(A, B, true_load, t[k], te, s0) if te > t[k] else s0
        if road_rate == "exact":
            mid = mid + B @ (Cu * c0)  # the damper's impulse: the step up by c0
        truth = (
            _ode(A, B, lambda s: Ku * line(s) + Cu * true_rate(s), te, t[k + 1], mid)
            if te < t[k + 1]
            else mid
        )
    else:
        mid = _ode(A, B, lambda s: Ku * line(s) + Cu * true_rate(s), t[k], te, s0) if te > t[k] else s0
        if road_rate == "exact":
            mid = mid - B @ (Cu * c0)  # the step down by c0
        truth = _ode(A, B, lambda s: np.zeros(veh.n_dof), te, t[k + 1], mid)

    def taken(s):  # what the integrator took over the interval
        w = (s - t[k]) / dt
        lin_b = (1 - w) * b[k] + w * b[k + 1]
        if road_rate == "exact":
            return Ku * lin_b + Cu * (b[k + 1] - b[k]) / dt
        return Ku * lin_b + Cu * ((1 - w) * bd[k] + w * bd[k + 1])

    want = truth - _ode(A, B, taken, t[k], t[k + 1], s0)
    n_dof = veh.n_dof
    for part in (slice(None, n_dof), slice(n_dof, None)):  # displacements, velocities
        np.testing.assert_allclose(kick[part], want[part], rtol=1e-7, atol=1e-9 * np.abs(want[part]).max())
    assert np.abs(want[n_dof:]).max() > 0


def test_a_kick_adds_the_free_response_from_its_sample():
    """The integrators' ``kicks`` (a state change at a sample): the kicked response less the
    plain one is, from that sample on, the free response that starts there with the change as
    its initial state (the same recurrence, linear in its inputs)."""
    veh = half_car(TRUCK, 9.81)
    rng = np.random.default_rng(1)
    dt, n = 1e-3, 300
    nm = NewmarkIntegrator(veh.M, veh.C, veh.K, dt)
    f = rng.standard_normal((n, veh.n_dof)) * 1e3 + veh.K @ np.ones(veh.n_dof)
    x0, v0 = rng.standard_normal(veh.n_dof) * 1e-3, np.zeros(veh.n_dof)
    ref = nm(f, x0, v0)
    ds = rng.standard_normal(2 * veh.n_dof) * 1e-3
    kicked = nm(f, x0, v0, {40: ds})
    free = nm(np.zeros((n - 40, veh.n_dof)), ds[: veh.n_dof], ds[veh.n_dof :])
    np.testing.assert_allclose(kicked.x[40:] - ref.x[40:], free.x, atol=1e-10 * np.abs(free.x).max())
    np.testing.assert_array_equal(kicked.x[:40], ref.x[:40])
    modes = modal_basis(Beam(30.0, 10, 5.5e10, 1.8e4, 0.5, 1e-3, support_stiffness=[1e9, 1e9]))
    for method in ("exact", "newmark"):
        mi = ModalIntegrator(modes.w2, modes.cm, dt, method)
        fm = rng.standard_normal((n, modes.w2.size))
        ref = mi(fm)
        dq, dv = rng.standard_normal(modes.w2.size), rng.standard_normal(modes.w2.size)
        kicked = mi(fm, kicks={40: (dq, dv)})
        free = mi(np.zeros((n - 40, modes.w2.size)), dq, dv)
        np.testing.assert_allclose(kicked.x[40:] - ref.x[40:], free.x, atol=1e-10 * np.abs(free.x).max())
        np.testing.assert_array_equal(kicked.x[:40], ref.x[:40])


def test_the_identification_takes_the_models_crossings_and_bridge_kick():
    """The deck-end crossings and the bridge's kick are one definition each (model/, imported by
    inverse/): the simulator's and the identification's steps cannot drift apart."""
    assert signals.deck_end_crossings is steps.deck_end_crossings and signals.Crossing is steps.Crossing
    assert objective.joint_kicks is steps.joint_kicks


def _crossing(beam: Beam, dt: float, road_rate: str):
    path = constant_speed_path(12.0, dt, -6.0, beam.length + 3.0, 4.0)
    return simulate(half_car(TRUCK, 9.81), beam, smooth_road(-20.0, 60.0), path, road_rate=road_rate)


def _rms(a, b):
    return float(np.sqrt(np.mean((a - b) ** 2) / np.mean(b**2)))


@pytest.mark.parametrize("road_rate", ["exact", "backward"])
def test_a_crossing_on_bearings_at_1ms_is_the_converged_one(road_rate):
    """30 m on 1e9 N/m end bearings (10 elements), the tyre-damped truck at 12 m/s: the run at
    1 ms against the same at 0.125 ms (every 8th sample). Measured: accelerations 4.5e-4 ..
    1.6e-3 RMS ("backward") and 1.4e-4 .. 6.1e-4 ("exact"), displacements <= 6.9e-5 of peak,
    contact forces <= 1.6e-6. With the steps put on the samples (the simulator before): body
    5.1e-3 .. 5.9e-3, axles 2.3e-2 .. 3.7e-2 RMS, displacements 6.8e-4, forces 2.6e-4."""
    beam = Beam(30.0, 10, 5.5e10, 1.8e4, 0.5, 1e-3, support_stiffness=[1e9, 1e9])
    coarse, fine = _crossing(beam, 1e-3, road_rate), _crossing(beam, 1.25e-4, road_rate)
    fine = dataclasses.replace(fine, z=fine.z[::8], zdd=fine.zdd[::8], V=fine.V[::8], t=fine.t[::8])
    m = min(coarse.t.size, fine.t.size)
    np.testing.assert_allclose(coarse.t[:m], fine.t[:m], atol=1e-12)
    for j in range(4):
        assert _rms(coarse.zdd[:m, j], fine.zdd[:m, j]) < 3e-3, (j, road_rate)
        peak = np.abs(fine.z[:m, j] - fine.z[0, j]).max()
        assert np.abs(coarse.z[:m, j] - fine.z[:m, j]).max() < 2e-4 * peak, (j, road_rate)
    assert np.abs(coarse.V[:m] - fine.V[:m]).max() < 2e-5 * np.abs(fine.V).max()
