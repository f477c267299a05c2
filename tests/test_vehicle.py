"""Vehicle models (vbisi.model.vehicle) against the paper's matrices, closed-form frequencies and the
momentum balance of the free vehicle.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from vbisi.model.integration import newmark_reference
from vbisi.model.params import GRAVITY, PAPER_VEHICLE, TRUCK_VEHICLE, HalfCar, QuarterCar, SprungMass
from vbisi.model.vehicle import direct_input, half_car, quarter_car, sprung_mass, vehicle_matrices

# A vehicle with every parameter distinct, so that a swapped index shows.
ODD = HalfCar(
    ms=9000.0,
    d1=1.9,
    d2=3.1,
    mu1=410.0,
    mu2=530.0,
    cs1=1.1e4,
    cs2=1.7e4,
    ks1=3.3e5,
    ks2=4.4e5,
    ku1=1.9e6,
    ku2=2.3e6,
)


def paper_matrices(v: HalfCar, inertia: float):
    """Eqs. 4-6 of the paper, entry by entry (D = d1 + d2)."""
    D = v.d1 + v.d2
    M = np.array(
        [
            [v.d2 * v.ms / D, v.d1 * v.ms / D, 0, 0],
            [inertia / D, -inertia / D, 0, 0],
            [0, 0, v.mu1, 0],
            [0, 0, 0, v.mu2],
        ]
    )
    C = np.array(
        [
            [v.cs1, v.cs2, -v.cs1, -v.cs2],
            [v.d1 * v.cs1, -v.d2 * v.cs2, -v.d1 * v.cs1, v.d2 * v.cs2],
            [-v.cs1, 0, v.cs1, 0],
            [0, -v.cs2, 0, v.cs2],
        ]
    )
    K = np.array(
        [
            [v.ks1, v.ks2, -v.ks1, -v.ks2],
            [v.d1 * v.ks1, -v.d2 * v.ks2, -v.d1 * v.ks1, v.d2 * v.ks2],
            [-v.ks1, 0, v.ks1 + v.ku1, 0],
            [0, -v.ks2, 0, v.ks2 + v.ku2],
        ]
    )
    return M, C, K


@pytest.mark.parametrize("vehicle", [PAPER_VEHICLE, TRUCK_VEHICLE, ODD])
def test_half_car_matrices_are_eqs_4_to_6(vehicle):
    vm = half_car(vehicle)
    I = vehicle.ms * vehicle.d1 * vehicle.d2  # Eq. 7
    M, C, K = paper_matrices(vehicle, I)
    np.testing.assert_allclose(vm.M, M, rtol=1e-14)
    np.testing.assert_allclose(vm.C, C, rtol=1e-14)
    np.testing.assert_allclose(vm.K, K, rtol=1e-14)
    Ku = np.zeros((4, 2))
    Ku[2, 0], Ku[3, 1] = vehicle.ku1, vehicle.ku2  # Eq. 3: F = [0, 0, ku1 u1, ku2 u2]
    np.testing.assert_array_equal(vm.Ku, Ku)
    np.testing.assert_array_equal(vm.Cu, 0.0)
    assert vm.dof_names == ("z_s1", "z_s2", "z_u1", "z_u2")
    np.testing.assert_allclose(vm.axle_offsets, [0.0, vehicle.d1 + vehicle.d2])


def test_half_car_with_given_inertia_uses_it_in_row_2():
    v = replace(ODD, inertia=2.5e4)
    M, _, _ = paper_matrices(v, 2.5e4)
    np.testing.assert_allclose(half_car(v).M, M, rtol=1e-14)
    assert v.pitch_inertia == 2.5e4
    assert ODD.pitch_inertia == pytest.approx(ODD.ms * ODD.d1 * ODD.d2)


@pytest.mark.parametrize("g", [GRAVITY, 9.81])
def test_contact_forces_are_eq_25_with_default_inertia(g):
    """V1 = -(d2 ms/D)(g + z''_s1) - mu1 (g + z''_u1), V2 likewise (Eq. 25)."""
    v = ODD
    D = v.d1 + v.d2
    vm = half_car(v, gravity=g)
    rng = np.random.default_rng(1)
    acc = rng.standard_normal((50, 4))
    V = vm.contact_forces(acc)
    V1 = -(v.d2 * v.ms / D) * (g + acc[:, 0]) - v.mu1 * (g + acc[:, 2])
    V2 = -(v.d1 * v.ms / D) * (g + acc[:, 1]) - v.mu2 * (g + acc[:, 3])
    np.testing.assert_allclose(V, np.column_stack([V1, V2]), rtol=1e-13)
    # at rest the axles carry the weight: V1 + V2 = -M g
    assert vm.contact_forces(np.zeros((1, 4))).sum() == pytest.approx(-v.total_mass * g, rel=1e-14)


def _simulate_vehicle(vm, n=4000, dt=1e-3, seed=0):
    """Vehicle on a smooth random input (a few Hz), from static equilibrium on u(0)."""
    t = np.arange(n) * dt
    rng = np.random.default_rng(seed)
    u = np.zeros((n, vm.n_axles))
    for i in range(vm.n_axles):
        for f in (0.7, 2.3, 5.1, 11.0):
            u[:, i] += 2e-3 * rng.uniform(0.5, 1) * np.sin(2 * np.pi * f * t + rng.uniform(0, 2 * np.pi))
    ud = np.gradient(u, dt, axis=0)
    load = u @ vm.Ku.T + ud @ vm.Cu.T
    z0 = vm.static_displacement(u[0])
    r = newmark_reference(vm.M, vm.C, vm.K, load, dt, z0, np.zeros(vm.n_dof))
    return u, ud, r


@pytest.mark.parametrize("inertia", [None, 1.3e4, 6.0e4])
def test_contact_force_equals_tyre_force_along_a_history(inertia):
    """Momentum balance: W z'' (from accelerations only) = ku (u - z_u), any pitch inertia.

    The dynamic tyre force on axle i is ku_i (u_i - z_ui) (up positive); the contact force on the
    bridge is its reaction, V = -(static + ku (u - z_u)). The vehicle is integrated by the plain
    Newmark reference, which enforces the equation of motion at every step, so the identity holds
    to round-off of the force scale.
    """
    v = replace(ODD, inertia=inertia)
    vm = half_car(v)
    u, _, r = _simulate_vehicle(vm)
    tyre = np.column_stack([v.ku1 * (u[:, 0] - r.x[:, 2]), v.ku2 * (u[:, 1] - r.x[:, 3])])
    V = vm.contact_forces(r.a)
    scale = np.max(np.abs(tyre))
    assert scale > 100.0  # a real dynamic load, not zero = zero
    np.testing.assert_allclose(V, -(vm.static + tyre), rtol=0, atol=1e-9 * scale)


def test_sprung_mass_and_quarter_car_contact_forces_along_a_history():
    for vm, tyre in (
        (
            sprung_mass(SprungMass(5750.0, 1595e3, 4e5)),
            lambda u, ud, x, xd: 1595e3 * (u[:, 0] - x[:, 0]) + 4e5 * (ud[:, 0] - xd[:, 0]),
        ),
        (
            quarter_car(QuarterCar(4000.0, 400.0, 2e5, 8e3, 1.6e6, 500.0)),
            lambda u, ud, x, xd: 1.6e6 * (u[:, 0] - x[:, 1]) + 500.0 * (ud[:, 0] - xd[:, 1]),
        ),
    ):
        u, ud, r = _simulate_vehicle(vm)
        F = tyre(u, ud, r.x, r.v)
        np.testing.assert_allclose(
            vm.contact_forces(r.a)[:, 0], -(vm.static[0] + F), rtol=0, atol=1e-9 * np.max(np.abs(F))
        )


def test_direct_input_recovers_u_exactly():
    """Rows 3-4 of Eq. 1 solved for u give back the input of a simulated history (round-off)."""
    for v in (PAPER_VEHICLE, ODD):
        vm = half_car(v)
        u, _, r = _simulate_vehicle(vm, seed=3)
        u_hat = direct_input(v, r.x, r.v, r.a)
        np.testing.assert_allclose(u_hat, u, rtol=0, atol=1e-12 * np.max(np.abs(u)) + 1e-15)


def test_static_displacement_on_a_level_input_is_rigid():
    """On level input u0 = [h, h] the static state is z = h everywhere (springs unstretched)."""
    vm = half_car(ODD)
    np.testing.assert_allclose(vm.static_displacement(np.array([0.02, 0.02])), 0.02, rtol=1e-12)
    # on a slope the body follows the axles
    z = vm.static_displacement(np.array([0.03, -0.01]))
    np.testing.assert_allclose(z, [0.03, -0.01, 0.03, -0.01], atol=1e-15)


# ---------------------------------------------------------------------------------------------
# natural frequencies
# ---------------------------------------------------------------------------------------------


def _quarter_car_frequencies(ms, mu, ks, ku):
    """Roots of ms mu w^4 - (ms (ks + ku) + mu ks) w^2 + ks ku = 0, Hz."""
    a, b, c = ms * mu, -(ms * (ks + ku) + mu * ks), ks * ku
    disc = np.sqrt(b * b - 4 * a * c)
    w2 = np.array([(-b - disc) / (2 * a), (-b + disc) / (2 * a)])
    return np.sqrt(w2) / (2 * np.pi)


def test_sprung_mass_frequency():
    vm = vehicle_matrices(SprungMass(5750.0, 1595e3))
    f = np.sqrt(1595e3 / 5750.0) / (2 * np.pi)
    np.testing.assert_allclose(vm.natural_frequencies(), [f], rtol=1e-12)
    assert f == pytest.approx(2.65, abs=0.01)  # VBI-2D's README


def test_quarter_car_frequencies_closed_form():
    q = QuarterCar(ms=4000.0, mu=400.0, ks=2.0e5, cs=8e3, ku=1.6e6)
    np.testing.assert_allclose(
        vehicle_matrices(q).natural_frequencies(),
        _quarter_car_frequencies(4000.0, 400.0, 2.0e5, 1.6e6),
        rtol=1e-12,
    )


@pytest.mark.parametrize("vehicle", [PAPER_VEHICLE, TRUCK_VEHICLE, ODD])
def test_half_car_with_eq7_inertia_is_two_quarter_cars(vehicle):
    """With I = ms d1 d2 the body is two point masses d2 ms/D and d1 ms/D over the axles, so the
    half-car's frequencies are those of two independent quarter cars (closed form)."""
    v = vehicle
    D = v.d1 + v.d2
    expected = np.sort(
        np.r_[
            _quarter_car_frequencies(v.d2 * v.ms / D, v.mu1, v.ks1, v.ku1),
            _quarter_car_frequencies(v.d1 * v.ms / D, v.mu2, v.ks2, v.ku2),
        ]
    )
    np.testing.assert_allclose(half_car(v).natural_frequencies(), expected, rtol=1e-10)


def test_truck_preset_frequency_bands():
    """Body bounce/pitch 1-2 Hz, axle hop 10-15 Hz (Cebon 1999; Harris et al. 2007)."""
    f = half_car(TRUCK_VEHICLE).natural_frequencies()
    assert np.all((f[:2] > 1.0) & (f[:2] < 2.0)), f
    assert np.all((f[2:] > 10.0) & (f[2:] < 15.0)), f


def test_paper_preset_is_soft_as_printed():
    """ks = 4e3 N/m (Table 2 as printed): body modes ~0.12-0.13 Hz, axle ~5.7 Hz."""
    f = half_car(PAPER_VEHICLE).natural_frequencies()
    assert np.all(f[:2] < 0.2) and np.all((f[2:] > 5) & (f[2:] < 6.5)), f


def test_vehicle_matrices_dispatch_and_reject_unknown():
    assert vehicle_matrices(PAPER_VEHICLE).n_dof == 4
    assert vehicle_matrices(SprungMass(1.0, 1.0)).n_dof == 1
    assert vehicle_matrices(QuarterCar(1.0, 1.0, 1.0, 0.0, 1.0)).n_dof == 2
    assert vehicle_matrices(SprungMass(1.0, 1.0, 1.0)).has_input_rate
    assert not vehicle_matrices(PAPER_VEHICLE).has_input_rate
    with pytest.raises(TypeError):
        vehicle_matrices("truck")  # type: ignore[arg-type]
