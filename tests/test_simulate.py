"""Coupled vehicle-bridge simulation (vbisi.model.simulation) against independent truth.

- a constant moving force on a simply supported beam vs its modal series (closed form);
- VBI-2D's published verification curves (peer data, tests/data/vbi2d_verification);
- the half-car on a sinusoidal road vs its frequency-response function;
- the equations of motion put back into a simulated history (residuals);
- a monolithic Newmark solver of the coupled equations written here, independently;
- the coupling iteration's convergence (Eq. 54).
"""

from __future__ import annotations

from pathlib import Path as FsPath

import numpy as np
import pytest

from vbisi.errors import ConvergenceError, InputError
from vbisi.model.bridge import beam_matrices, modal_basis, shape_matrix
from vbisi.model.params import PAPER_BEAM, PAPER_VEHICLE, TRUCK_VEHICLE, Beam, SprungMass
from vbisi.model.road import RoadProfile
from vbisi.model.simulation import (
    Trajectory,
    accelerating_path,
    add_noise,
    bridge_modal_response,
    constant_speed_path,
    simulate,
)
from vbisi.model.vehicle import half_car, vehicle_matrices

DATA = FsPath(__file__).parent / "data" / "vbi2d_verification"


def _sine_road(x_min: float, x_max: float, dx: float = 0.02) -> RoadProfile:
    """A deterministic rough road: a few sines of 0.5-10 m wavelength, ~5 mm amplitude."""
    x = np.arange(x_min, x_max + dx, dx)
    e = sum(
        a * np.sin(2 * np.pi * x / lam + ph)
        for a, lam, ph in ((3e-3, 9.7, 0.3), (1.5e-3, 4.1, 1.1), (6e-4, 1.3, 2.0), (2e-4, 0.53, 0.7))
    )
    return RoadProfile(x, e)


def _paper_case():
    vm = half_car(PAPER_VEHICLE)
    D = PAPER_VEHICLE.wheelbase
    path = constant_speed_path(8.1, 1e-3, -3.0, 33.0, D)
    road = _sine_road(-3.0 - D - 1.0, float(path.x[-1]) + 1.0)
    return vm, road, path


# ---------------------------------------------------------------------------------------------
# moving force: modal series
# ---------------------------------------------------------------------------------------------


def moving_force_series(x, t, P, v, length, EI, rhoA, n_terms=400):
    """Undamped simply supported beam under a force P (up positive) moving at speed v from x = 0.

    rhoA y_tt + EI y_xxxx = P delta(x - v t). With y = sum q_n(t) sin(n pi x / L) and
    orthogonality (int sin^2 = L/2): q_n'' + w_n^2 q_n = (2 P / (rhoA L)) sin(W_n t),
    W_n = n pi v / L, w_n = (n pi / L)^2 sqrt(EI / rhoA). From rest:
    q_n = (2 P / (rhoA L)) / (w_n^2 - W_n^2) [sin(W_n t) - (W_n / w_n) sin(w_n t)],
    valid while the force is on the beam (0 <= t <= L / v). The terms fall like n^-4.
    """
    n = np.arange(1, n_terms + 1)[:, None]
    wn = (n * np.pi / length) ** 2 * np.sqrt(EI / rhoA)
    Wn = n * np.pi * v / length
    q = (2 * P / (rhoA * length)) / (wn**2 - Wn**2) * (np.sin(Wn * t) - Wn / wn * np.sin(wn * t))
    return (q * np.sin(n * np.pi * np.asarray(x)[None, ...] / length)).sum(axis=0)


def test_moving_force_matches_modal_series():
    """40 elements, dt = 1e-4 s: mid-span deflection within 2e-4 of the peak.

    Error budget: FE frequency error of mode 1 ~3e-8 (test_bridge); the exact modal recurrence
    (the default) adds no period error, only the linear interpolation of the modal force
    between samples; the modal series truncated at 400 terms ~1e-9. Observed: 2.4e-6 of peak,
    the same at dt = 1e-3 (Newmark: 2.0e-5 here, 5.8e-4 at dt = 1e-3).
    """
    L, EI, rhoA = 25.0, 3.5e10 * 1.3901, 18358.0
    v, P, dt = 25.0, -1.0e5, 1e-4
    modes = modal_basis(Beam(L, 40, EI, rhoA))
    n = round(L / v / dt) + 1
    t = np.arange(n) * dt
    x_load = (v * t)[:, None]
    q, under_load = bridge_modal_response(modes, x_load, np.full((n, 1), P), dt)
    y_mid = q.x @ modes.at(np.array([L / 2]))[0]
    exact_mid = moving_force_series(L / 2, t, P, v, L, EI, rhoA)
    peak = np.max(np.abs(exact_mid))
    assert peak > abs(P) * L**3 / (48 * EI)  # dynamic amplification: a real dynamic case
    assert np.max(np.abs(y_mid - exact_mid)) < 2e-4 * peak
    exact_under = moving_force_series(x_load[:, 0], t, P, v, L, EI, rhoA)
    assert np.max(np.abs(under_load[:, 0] - exact_under)) < 2e-4 * peak


def test_moving_force_exact_recurrence_does_not_depend_on_dt():
    """The exact recurrence at dt = 1e-3 equals itself at dt = 1e-4 to far below Newmark's error.

    What is left against the series is the FE model's own error (the same at any step), so
    the coarse and the fine step agree to a small fraction of Newmark's 1 ms period error,
    whose deflection error at 1 ms is ~ (w1 dt)^2 / 12 rad of phase on the dynamic part.
    """
    L, EI, rhoA, v, P = 25.0, 3.5e10 * 1.3901, 18358.0, 25.0, -1.0e5
    modes = modal_basis(Beam(L, 40, EI, rhoA))
    mid = modes.at(np.array([L / 2]))[0]
    runs = {}
    for method, dt in (("exact", 1e-3), ("exact", 1e-4), ("newmark", 1e-3)):
        n = round(L / v / dt) + 1
        t = np.arange(n) * dt
        q, _ = bridge_modal_response(modes, (v * t)[:, None], np.full((n, 1), P), dt, method=method)
        runs[method, dt] = (t, q.x @ mid)
    t, coarse = runs["exact", 1e-3]
    fine = runs["exact", 1e-4][1][::10]
    newmark = runs["newmark", 1e-3][1]
    exact = moving_force_series(L / 2, t, P, v, L, EI, rhoA)
    peak = np.max(np.abs(exact))
    assert np.max(np.abs(coarse - exact)) < 2e-4 * peak
    assert np.max(np.abs(coarse - fine)) < 0.01 * np.max(np.abs(newmark - exact))


def test_moving_force_error_shrinks_with_dt():
    """Newmark (2nd order): the comparison at dt = 1e-3 is ~10x worse than at 2e-4."""
    L, EI, rhoA, v, P = 25.0, 3.5e10 * 1.3901, 18358.0, 25.0, -1.0e5
    modes = modal_basis(Beam(L, 20, EI, rhoA))
    errs = []
    for dt in (1e-3, 2e-4):
        n = round(L / v / dt) + 1
        t = np.arange(n) * dt
        q, _ = bridge_modal_response(modes, (v * t)[:, None], np.full((n, 1), P), dt, method="newmark")
        y_mid = q.x @ modes.at(np.array([L / 2]))[0]
        exact = moving_force_series(L / 2, t, P, v, L, EI, rhoA)
        errs.append(np.max(np.abs(y_mid - exact)) / np.max(np.abs(exact)))
    assert errs[0] < 1e-3
    assert errs[0] / errs[1] > 8.0


# ---------------------------------------------------------------------------------------------
# VBI-2D verification curves (peer data)
# ---------------------------------------------------------------------------------------------

VBI_L = 25.0
VBI_BEAM = Beam(VBI_L, 60, 3.5e10 * 1.3901, 18358.0)
VBI_CASES = {  # name: (ramp, damping c (N s/m), acceleration (m/s^2))
    "SprungVeh": (False, 0.0, 0.0),
    "RampOn": (True, 0.0, 0.0),
    "DampOn": (True, 4e5, 0.0),
    "AccOn": (True, 4e5, 10.0),
}


def _load_curve(name: str):
    data = np.loadtxt(DATA / f"Verification_{name}.csv", delimiter=",", skiprows=1)
    return data[:, 0], data[:, 1]


def _vbi2d_run(case: str, road_rate: str):
    """VBI-2D's cases as VBI-2D integrates them: its numerical and its analytical solutions both
    step the bridge by average-acceleration Newmark at 1 ms, so the bridge here does too (its
    period error is part of the peer data; the exact recurrence is 4e-4 .. 5.8e-4 of peak
    off them, the size of that error)."""
    ramp, c, acc = VBI_CASES[case]
    t_ref, _ = _load_curve(f"Analytical_{case}")
    vehicle = vehicle_matrices(SprungMass(5750.0, 1595e3, c), gravity=9.81)
    if acc:
        path = accelerating_path(25.0, acc, 1e-3, 0.0, t_ref.size)
    else:
        path = constant_speed_path(25.0, 1e-3, 0.0, VBI_L)
        assert path.t.size == 1001
    np.testing.assert_allclose(path.t, t_ref, atol=1e-9)
    if ramp:  # 0 -> 0.01 m between L/3 and L/2, linear
        road = RoadProfile(
            np.array([-1.0, VBI_L / 3, VBI_L / 2, VBI_L + 5]),
            np.array([0.0, 0.0, 0.01, 0.01]),
            interpolation="linear",
        )
    else:
        road = RoadProfile(np.array([-1.0, VBI_L + 5]), np.zeros(2), interpolation="linear")
    return simulate(
        vehicle, VBI_BEAM, road, path, road_rate=road_rate, tol=1e-10, bridge_integration="newmark"
    )


# Observed max |difference| / peak (road_rate="backward"):
#   vs Numerical (VBI-2D FE, 60 Hermite elements, Newmark avg. acc., dt 1 ms):
#       SprungVeh 3.1e-9, RampOn 3.0e-9, DampOn 5.0e-9
#   vs Analytical (100 sine modes, Newmark, dt 1 ms):
#       SprungVeh 6.0e-5, RampOn 1.8e-3, DampOn 1.3e-3, AccOn 1.8e-3
# The FE run discretises exactly as vbisi does (same elements, same integrator, same step,
# coupled to convergence), so only the coupling tolerance and the data's 10 printed digits
# separate the two: 1e-6 of peak leaves a 300x margin and still catches any modelling change
# (a dropped gravity, a different road-rate rule or initial state moves it by > 1e-4). The
# analytical solution differs by its modal truncation and by its handling of the ramp's kinks:
# 3e-3 of peak ("well under 1 %"), 5e-4 for the smooth road.
VBI_NUM_TOL = 1e-6
VBI_ANA_TOL = {"SprungVeh": 5e-4, "RampOn": 3e-3, "DampOn": 3e-3, "AccOn": 3e-3}


@pytest.mark.parametrize("case", list(VBI_CASES))
def test_vbi2d_verification_curves(case):
    res = _vbi2d_run(case, "backward")
    t_ana, y_ana = _load_curve(f"Analytical_{case}")
    peak = np.max(np.abs(y_ana))
    err_ana = np.max(np.abs(res.y_mid - y_ana)) / peak
    assert err_ana < VBI_ANA_TOL[case], err_ana
    if case != "AccOn":  # the numerical AccOn run starts at x0 = -1 m with another time grid
        t_num, y_num = _load_curve(f"Numerical_{case}")
        np.testing.assert_allclose(t_num, t_ana, atol=1e-12)
        err_num = np.max(np.abs(res.y_mid - y_num)) / peak
        assert err_num < VBI_NUM_TOL, err_num
    # the README's analytical peak (time and value)
    assert np.min(res.y_mid) == pytest.approx(np.min(y_ana), rel=VBI_ANA_TOL[case])


@pytest.mark.parametrize("case", list(VBI_CASES))
def test_vbi2d_with_exact_road_rate_within_one_percent(case):
    """road_rate="exact" (R'(x) x' instead of backward differences): observed 6e-5 .. 5.5e-3."""
    res = _vbi2d_run(case, "exact")
    _, y_ana = _load_curve(f"Analytical_{case}")
    assert np.max(np.abs(res.y_mid - y_ana)) < 1e-2 * np.max(np.abs(y_ana))


def test_vbi2d_static_deflection_scale():
    """Quasi-static check of the data and the model: m g L^3 / 48 EI = 3.774e-4 m (README)."""
    static = 5750.0 * 9.81 * VBI_L**3 / (48 * 3.5e10 * 1.3901)
    assert static == pytest.approx(3.774e-4, rel=1e-3)
    _, y = _load_curve("Analytical_SprungVeh")
    assert 1.0 < np.max(np.abs(y)) / static < 1.2  # dynamic amplification ~1.11


# ---------------------------------------------------------------------------------------------
# half-car off the bridge
# ---------------------------------------------------------------------------------------------


@pytest.mark.parametrize("vehicle", [PAPER_VEHICLE, TRUCK_VEHICLE])
def test_half_car_on_smooth_rigid_road_stays_at_rest(vehicle):
    vm = half_car(vehicle)
    D = vehicle.wheelbase
    path = constant_speed_path(10.0, 1e-3, -200.0, -150.0, D)  # entirely before the bridge
    road = RoadProfile(np.array([-300.0, -100.0]), np.full(2, 0.05), interpolation="linear")
    res = simulate(vm, PAPER_BEAM, road, path)
    np.testing.assert_allclose(res.z, 0.05, rtol=0, atol=1e-15)
    assert np.max(np.abs(res.zdd)) < 1e-12
    assert np.all(res.q == 0.0) and np.all(res.y_mid == 0.0)
    np.testing.assert_allclose(res.V.sum(axis=1), -vehicle.total_mass * 9.80665, rtol=1e-13)


@pytest.mark.parametrize(
    ("vehicle", "f_hz", "speed", "duration"),
    [
        (PAPER_VEHICLE, 2.0, 10.0, 110.0),  # slowest pole -0.137 1/s: e^-14 after 105 s
        (PAPER_VEHICLE, 5.6, 10.0, 110.0),  # near the axle hop
        (TRUCK_VEHICLE, 1.4, 12.0, 25.0),  # body bounce; slowest decay rate 1.0 1/s
        (TRUCK_VEHICLE, 11.8, 12.0, 25.0),  # axle hop
    ],
)
def test_half_car_steady_state_matches_frequency_response(vehicle, f_hz, speed, duration):
    """Sinusoidal road A sin(2 pi x / lambda) entirely before the bridge, steady state (last 5 s).

    H(w) = (-w^2 M + i w C + K)^-1 Ku [1, e^(-i w D / v)] (the rear axle sees the front's input
    D / v later). Average-acceleration Newmark is the trapezoidal (Tustin) rule, whose
    discrete steady state is H evaluated at the warped frequency w~ = (2/dt) tan(w dt / 2) with
    the same delay term: that closed form is matched to 1e-6 (observed 2e-8, the cubic-spline
    sampling of the road; 3.6e-7 residual transient of the paper vehicle's slow pole). The
    continuous H itself is matched within twice the warping's own effect |H(w~) - H(w)| (up to
    2.2e-3 relative near the truck's axle hop at dt = 1 ms).
    """
    vm = half_car(vehicle)
    dt, A, D = 1e-3, 0.01, vehicle.wheelbase
    lam = speed / f_hz
    w = 2 * np.pi * f_hz
    x_end = -20.0
    x_start = x_end + D - speed * duration
    xr = np.arange(x_start - D - 1.0, x_end + D + 1.0, lam / 100)
    road = RoadProfile(xr, A * np.sin(2 * np.pi * xr / lam))
    path = constant_speed_path(speed, dt, x_start, x_end, D)
    res = simulate(vm, PAPER_BEAM, road, path)
    assert res.iterations == 1  # off the bridge nothing couples

    delay = np.array([1.0, np.exp(-1j * w * D / speed)])

    def frf(omega):
        return np.linalg.solve(-(omega**2) * vm.M + 1j * omega * vm.C + vm.K, vm.Ku @ delay)

    H, H_warped = frf(w), frf(2 / dt * np.tan(w * dt / 2))
    phase0 = 2 * np.pi * x_start / lam  # u1(t) = A sin(w t + phase0)
    steady = res.t > res.t[-1] - 5.0
    carrier = A * np.exp(1j * (w * res.t[steady, None] + phase0))
    z = res.z[steady]
    amp = np.abs(A * H)
    err_warped = np.max(np.abs(z - np.imag(carrier * H_warped)), axis=0) / amp
    assert np.all(err_warped < 1e-6), err_warped
    err = np.max(np.abs(z - np.imag(carrier * H)), axis=0) / amp
    warp = np.abs(H_warped - H) / np.abs(H)
    assert np.all(err < 2 * warp + 1e-6), (err, warp)


# ---------------------------------------------------------------------------------------------
# the paper case: equations of motion along the simulated history
# ---------------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def paper_run():
    vm, road, path = _paper_case()
    return vm, road, path, simulate(vm, PAPER_BEAM, road, path, tol=1e-12)


def test_paper_case_vehicle_equation_residual(paper_run):
    """M z'' + C z' + K z - Ku u = 0 with u = r + bridge profile (Eqs. 1, 21), at round-off."""
    vm, _, _, res = paper_run
    resid = res.zdd @ vm.M.T + res.zd @ vm.C.T + res.z @ vm.K.T - res.u @ vm.Ku.T
    scale = np.max(np.abs(res.u @ vm.Ku.T))
    assert np.max(np.abs(resid)) < 1e-10 * scale


def test_paper_case_bridge_equation_residual(paper_run):
    """M_b y'' + C_b y' + K_b y = sum_i N(x_i)^T V_i (Eqs. 20, 26) in the full FE space.

    y = Phi q from the result; velocities and accelerations from a modal Newmark run of the
    result's contact forces (whose displacement must be the result's q exactly).
    """
    _, _, path, res = paper_run
    beam = PAPER_BEAM
    mats = beam_matrices(beam)
    q, _ = bridge_modal_response(res.modes, res.x_axles, res.V, path.dt)
    np.testing.assert_array_equal(q.x, res.q)
    Phi = res.modes.Phi
    y, yd, ydd = res.nodal_displacements(), q.v @ Phi.T, q.a @ Phi.T
    N1 = shape_matrix(res.x_axles[:, 0], beam.length, beam.n_elements)
    N2 = shape_matrix(res.x_axles[:, 1], beam.length, beam.n_elements)
    F = N1 * res.V[:, [0]] + N2 * res.V[:, [1]]
    resid = ydd @ mats.M.T + yd @ mats.C.T + y @ mats.K.T - F
    assert np.max(np.abs(F)) > 5e4  # the vehicle's weight is on the bridge
    assert np.max(np.abs(resid)) < 1e-10 * np.max(np.abs(F))


def test_paper_case_interface_quantities(paper_run):
    """Eq. 24: bridge profile = N(x_i) y; Eq. 21: u = r + profile; Eq. 25: V from z''; Eq. 22."""
    _, road, path, res = paper_run
    v, beam = PAPER_VEHICLE, PAPER_BEAM
    y = res.nodal_displacements()
    for i in range(2):
        N = shape_matrix(res.x_axles[:, i], beam.length, beam.n_elements)
        np.testing.assert_allclose(res.bridge_profile[:, i], (N * y).sum(axis=1), rtol=0, atol=1e-15)
    np.testing.assert_allclose(res.u, res.r + res.bridge_profile, rtol=0, atol=1e-16)
    np.testing.assert_allclose(res.r, road.elevation_at(res.x_axles), rtol=0, atol=0)
    np.testing.assert_allclose(res.x_axles[:, 0] - res.x_axles[:, 1], v.wheelbase, rtol=1e-14)
    np.testing.assert_allclose(res.x_axles[:, 0], path.x)
    D, g = v.wheelbase, 9.80665
    V1 = -(v.d2 * v.ms / D) * (g + res.zdd[:, 0]) - v.mu1 * (g + res.zdd[:, 2])
    V2 = -(v.d1 * v.ms / D) * (g + res.zdd[:, 1]) - v.mu2 * (g + res.zdd[:, 3])
    np.testing.assert_allclose(res.V, np.column_stack([V1, V2]), rtol=1e-12)
    mid = shape_matrix(np.array([beam.length / 2]), beam.length, beam.n_elements)[0]
    np.testing.assert_allclose(res.y_mid, y @ mid, rtol=0, atol=1e-15)
    # off the bridge the profile is zero; the bridge is at rest until the front axle enters
    off = (res.x_axles < 0) | (res.x_axles > beam.length)
    assert np.all(res.bridge_profile[off] == 0.0)
    assert np.all(res.y_mid[path.x < 0] == 0.0)
    # static equilibrium on the road at t = 0 (docs/interface.md)
    np.testing.assert_allclose(res.z[0], [res.r[0, 0], res.r[0, 1], res.r[0, 0], res.r[0, 1]], atol=1e-15)
    np.testing.assert_array_equal(res.zd[0], 0.0)
    # the bridge sags under the truck: ~ -M g L^3 / 48 EI at most, and downward
    static = v.total_mass * g * beam.length**3 / (48 * beam.EI[0])
    assert -1.5 * static < res.y_mid.min() < -0.5 * static


def _monolithic(vm, beam: Beam, road: RoadProfile, path: Trajectory, gamma=0.5, beta=0.25):
    """Newmark on the coupled vehicle + bridge equations, solved together at each step.

    Unknowns at step k: z''_k (vehicle) and y''_k (bridge free DOFs), with
        M z'' + C z' + K z = Ku (r + N y)                 (Eqs. 1, 21, 24)
        M_b y'' + C_b y' + K_b y = N^T (-static - W z'')   (Eqs. 20, 25, 26)
    and the Newmark predictors; a half-car (no damper to the road) only.
    """
    mats = beam_matrices(beam)
    dt = path.dt
    x_axles = path.x[:, None] - vm.axle_offsets[None, :]
    r = road.elevation_at(x_axles)
    n, nv, nb = path.t.size, vm.n_dof, mats.M.shape[0]
    N = np.stack(
        [shape_matrix(x_axles[:, i], beam.length, beam.n_elements) for i in range(vm.n_axles)], axis=1
    )
    z, zd, zdd = np.zeros((n, nv)), np.zeros((n, nv)), np.zeros((n, nv))
    y, yd, ydd = np.zeros((n, nb)), np.zeros((n, nb)), np.zeros((n, nb))
    z[0] = np.linalg.solve(vm.K, vm.Ku @ r[0])
    zdd[0] = np.linalg.solve(vm.M, vm.Ku @ r[0] - vm.K @ z[0])
    ydd[0] = np.linalg.solve(mats.M, N[0].T @ (-vm.static - vm.W @ zdd[0]))
    Av = vm.M + gamma * dt * vm.C + beta * dt * dt * vm.K
    Ab = mats.M + gamma * dt * mats.C + beta * dt * dt * mats.K
    for k in range(1, n):
        zp = z[k - 1] + dt * zd[k - 1] + dt * dt * (0.5 - beta) * zdd[k - 1]
        zdp = zd[k - 1] + dt * (1 - gamma) * zdd[k - 1]
        yp = y[k - 1] + dt * yd[k - 1] + dt * dt * (0.5 - beta) * ydd[k - 1]
        ydp = yd[k - 1] + dt * (1 - gamma) * ydd[k - 1]
        Nk = N[k]
        A = np.block([[Av, -beta * dt * dt * vm.Ku @ Nk], [Nk.T @ vm.W, Ab]])
        b = np.r_[
            vm.Ku @ (r[k] + Nk @ yp) - vm.C @ zdp - vm.K @ zp, -Nk.T @ vm.static - mats.C @ ydp - mats.K @ yp
        ]
        acc = np.linalg.solve(A, b)
        zdd[k], ydd[k] = acc[:nv], acc[nv:]
        z[k], zd[k] = zp + beta * dt * dt * zdd[k], zdp + gamma * dt * zdd[k]
        y[k], yd[k] = yp + beta * dt * dt * ydd[k], ydp + gamma * dt * ydd[k]
    return z, zdd, y


def test_fixed_point_is_the_monolithic_newmark_solution():
    """With a Newmark bridge the converged iteration equals an independent monolithic solver."""
    vm, road, path = _paper_case()
    res = simulate(vm, PAPER_BEAM, road, path, tol=1e-12, bridge_integration="newmark")
    z, zdd, y = _monolithic(vm, PAPER_BEAM, road, path)
    for name, mine, ref in (("z", res.z, z), ("zdd", res.zdd, zdd), ("y", res.nodal_displacements(), y)):
        err = np.max(np.abs(mine - ref)) / np.max(np.abs(ref))
        assert err < 1e-9, (name, err)


def test_truck_with_inertia_and_varying_EI_matches_monolithic():
    """Another vehicle (pitch inertia not ms d1 d2, stiff suspension) on a non-uniform beam."""
    from dataclasses import replace

    vehicle = replace(TRUCK_VEHICLE, inertia=1.4 * TRUCK_VEHICLE.ms * TRUCK_VEHICLE.d1 * TRUCK_VEHICLE.d2)
    beam = Beam(20.0, 6, (4e10, 5e10, 6e10, 6e10, 5e10, 3e10), 1.2e4, alpha=0.3, beta=0.002)
    vm = half_car(vehicle)
    path = constant_speed_path(15.0, 1e-3, -1.0, 22.0, vehicle.wheelbase)
    road = _sine_road(-1.0 - vehicle.wheelbase - 1.0, float(path.x[-1]) + 1.0)
    res = simulate(vm, beam, road, path, tol=1e-12, bridge_integration="newmark")
    z, zdd, y = _monolithic(vm, beam, road, path)
    assert np.max(np.abs(res.z - z)) / np.max(np.abs(z)) < 1e-9
    assert np.max(np.abs(res.zdd - zdd)) / np.max(np.abs(zdd)) < 1e-9
    assert np.max(np.abs(res.nodal_displacements() - y)) / np.max(np.abs(y)) < 1e-9


# ---------------------------------------------------------------------------------------------
# the coupling iteration (Eq. 54)
# ---------------------------------------------------------------------------------------------


def test_converged_result_does_not_move_with_a_tighter_tolerance(paper_run):
    vm, road, path, res12 = paper_run
    res13 = simulate(vm, PAPER_BEAM, road, path, tol=1e-13)
    assert res13.iterations >= res12.iterations
    for name in ("z", "zdd", "V", "q", "y_mid"):
        a, b = getattr(res12, name), getattr(res13, name)
        assert np.max(np.abs(a - b)) <= 1e-9 * np.max(np.abs(b)), name


def test_residuals_reported_and_decreasing(paper_run):
    _, _, _, res = paper_run
    eps = np.array(res.residuals)
    assert res.iterations == eps.size >= 2
    assert eps[-1] <= 1e-12
    assert np.all(np.diff(eps) < 0)  # a contraction: each change smaller than the last
    assert res.wall_s > 0


def test_default_tolerance_is_eq_54_and_callback_sees_each_iteration():
    vm, road, path = _paper_case()
    seen = []
    res = simulate(vm, PAPER_BEAM, road, path, callback=lambda it, eps: seen.append((it, eps)))
    assert [it for it, _ in seen] == list(range(1, res.iterations + 1))
    assert seen[-1][1] <= 1e-6 < seen[-2][1]
    assert tuple(e for _, e in seen) == res.residuals


def test_non_converging_coupling_raises():
    vm, road, path = _paper_case()
    with pytest.raises(ConvergenceError, match="did not converge in 1 iteration"):
        simulate(vm, PAPER_BEAM, road, path, max_iter=1)
    assert issubclass(ConvergenceError, RuntimeError)


def test_bad_arguments_raise_input_error():
    vm, road, path = _paper_case()
    with pytest.raises(InputError, match="road_rate"):
        simulate(vm, PAPER_BEAM, road, path, road_rate="forward")
    with pytest.raises(InputError, match="tol"):
        simulate(vm, PAPER_BEAM, road, path, tol=0.0)
    short = RoadProfile(np.array([0.0, 10.0]), np.zeros(2), interpolation="linear")
    with pytest.raises(InputError, match="road"):
        simulate(vm, PAPER_BEAM, short, path)


# ---------------------------------------------------------------------------------------------
# paths and noise
# ---------------------------------------------------------------------------------------------


def test_constant_speed_path_ends_when_the_rear_axle_reaches_x_end():
    p = constant_speed_path(8.1, 1e-3, -3.0, 33.0, 4.85)
    assert p.t[0] == 0.0 and p.x[0] == -3.0
    np.testing.assert_allclose(np.diff(p.t), 1e-3, rtol=1e-9)
    np.testing.assert_allclose(np.diff(p.x), 8.1e-3, rtol=1e-9)
    rear = p.x - 4.85
    assert rear[-1] >= 33.0 - 1e-9 and rear[-2] < 33.0
    assert p.dt == pytest.approx(1e-3)
    for bad in ({"speed": 0.0}, {"speed": -1.0}, {"dt": 0.0}):
        kwargs = {"speed": 8.1, "dt": 1e-3, "x_start": -3.0, "x_end": 33.0} | bad
        with pytest.raises(InputError):
            constant_speed_path(**kwargs)
    with pytest.raises(InputError, match="x_end"):
        constant_speed_path(8.1, 1e-3, 0.0, -10.0, 4.85)


def test_accelerating_path_kinematics():
    p = accelerating_path(25.0, 10.0, 1e-3, 0.0, 855)
    np.testing.assert_allclose(p.x, 25.0 * p.t + 5.0 * p.t**2, rtol=1e-14)
    np.testing.assert_allclose(p.speed, 25.0 + 10.0 * p.t, rtol=1e-14)


def test_add_noise_statistics_and_seed():
    acc = np.zeros((200_000, 4))
    rms = np.array([0.01, 0.02, 0.05, 0.1])
    noisy = add_noise(acc, rms, np.random.default_rng(42))
    # sample std of 2e5 Gaussians: relative standard error 1/sqrt(2 n) = 1.6e-3; allow 5 sigma
    np.testing.assert_allclose(noisy.std(axis=0), rms, rtol=8e-3)
    np.testing.assert_array_equal(noisy, add_noise(acc, rms, np.random.default_rng(42)))
    np.testing.assert_array_equal(add_noise(acc[:10], 0.0, np.random.default_rng(1)), 0.0)


def test_simulation_result_arrays_have_time_on_axis_0(paper_run):
    _, _, path, res = paper_run
    n = path.t.size
    assert res.z.shape == res.zd.shape == res.zdd.shape == (n, 4)
    assert (
        res.u.shape == res.r.shape == res.V.shape == res.bridge_profile.shape == res.x_axles.shape == (n, 2)
    )
    assert res.q.shape == (n, 14) and res.y_mid.shape == (n,)
    assert res.nodal_displacements().shape == (n, 14)
