"""The independent truth generator (vbisi.synth.independent) against peer data and closed forms.

- VBI-2D's published verification curves (tests/data/vbi2d_verification: a 1-DOF sprung mass
  on a 25 m beam, analytical and FE solutions);
- two VBI-2D peer runs of a two-axle truck, constant speed and braking
  (tests/data/vbi2d_runs);
- closed forms: beam frequencies, static deflection under a parked vehicle, and the
  moving-force series in the massless-vehicle limit.
None of the reference numbers come from vbisi.
"""

from __future__ import annotations

import gzip
import math
from pathlib import Path

import numpy as np
import pytest

from vbisi.model.params import Beam, HalfCar, SprungMass
from vbisi.model.road import RoadProfile
from vbisi.synth.independent import (
    FlatRoad,
    RampRoad,
    SineRoad,
    SpeedProfile,
    UniformAccelerationPath,
    fine_beam,
    half_car_model,
    simulate_coupled,
    sprung_mass_model,
)

DATA = Path(__file__).parent / "data"

# ---------------------------------------------------------------------------------------------
# VBI-2D verification curves
# ---------------------------------------------------------------------------------------------

VBI_L = 25.0
VBI_BEAM = Beam(VBI_L, 60, 3.5e10 * 1.3901, 18358.0)
VBI_CASES = {  # name: (ramp, damping c (N s/m), acceleration (m/s^2))
    "SprungVeh": (False, 0.0, 0.0),
    "RampOn": (True, 0.0, 0.0),
    "DampOn": (True, 4e5, 0.0),
    "AccOn": (True, 4e5, 10.0),
}
# Observed max |difference| / peak (HHT alpha = -0.05, 4 kHz internal, 60 elements):
#   vs Analytical (100 modes, Newmark 1 ms): SprungVeh 5.4e-4, RampOn 2.1e-3, DampOn 6.7e-3,
#   AccOn 6.7e-3; vs Numerical (VBI-2D FE, Newmark 1 ms): 5.4e-4, 3.6e-4, 5.8e-3.
# The README of the data asks for "well under 1 %" of peak. The damped cases differ most: the
# damper sees the ramp's kinks as a jump of r' v, which this generator applies exactly
# (VBI-2D differences the sampled road).
VBI_TOL = {"SprungVeh": 1e-3, "RampOn": 5e-3, "DampOn": 1e-2, "AccOn": 1e-2}


def _curve(name):
    d = np.loadtxt(DATA / "vbi2d_verification" / f"Verification_{name}.csv", delimiter=",", skiprows=1)
    return d[:, 0], d[:, 1]


@pytest.mark.parametrize("case", list(VBI_CASES))
def test_vbi2d_verification_curves(case):
    ramp, c, acc = VBI_CASES[case]
    t_ana, y_ana = _curve(f"Analytical_{case}")
    vehicle = sprung_mass_model(SprungMass(5750.0, 1595e3, c), gravity=9.81)
    road = RampRoad((VBI_L / 3, VBI_L / 2), (0.0, 0.01)) if ramp else FlatRoad()
    path = UniformAccelerationPath(0.0, 25.0, acc, 0.0, 1e6 if acc else math.inf)
    res = simulate_coupled(vehicle, VBI_BEAM, road, path, t_ana.size, 1e-3)
    np.testing.assert_allclose(res.t, t_ana, atol=1e-9)
    peak = np.max(np.abs(y_ana))
    assert np.max(np.abs(res.y_mid - y_ana)) / peak < VBI_TOL[case]
    if case != "AccOn":  # the numerical AccOn run starts at x0 = -1 m on another grid
        _, y_num = _curve(f"Numerical_{case}")
        assert np.max(np.abs(res.y_mid - y_num)) / peak < VBI_TOL[case]
    assert np.min(res.y_mid) == pytest.approx(np.min(y_ana), rel=VBI_TOL[case])


# ---------------------------------------------------------------------------------------------
# VBI-2D peer runs: two-axle truck, ISO A road, constant speed and braking
# ---------------------------------------------------------------------------------------------

E01_TRUCK = HalfCar(
    ms=10500.0, d1=2.5, d2=2.5, mu1=900.0, mu2=900.0, cs1=1e4, cs2=1e4,
    ks1=6e6, ks2=6e6, ku1=1.75e6, ku2=1.75e6, inertia=50000.0,
)  # fmt: skip
E01_BEAM = Beam(25.0, 40, 3.5e10 * 1.3901, 18358.0, 1.234, 4.668e-4)
PEER = {
    "const12": UniformAccelerationPath(-15.0, 12.0),
    "braking": UniformAccelerationPath(-15.0, 12.0, -0.8, 0.0, 30.0),
}
# Observed max |difference| / max |peer| (4 kHz internal): displacements <= 7.1e-4,
# accelerations <= 6.7e-3 (axles; bodies <= 3.5e-3), contact forces <= 2.6e-4, mid-span
# deflection 1.6e-4, mid-span acceleration 1.2e-2. With one internal step per VBI-2D step
# (the same 1 ms grid) they shrink to <= 1.4e-4, 2.8e-3, 1.7e-4, 3.3e-5 and 4.4e-3: what is
# left at 4 kHz is mostly VBI-2D's own 1 ms discretisation error.
PEER_TOL = {"disp": 2e-3, "acc": 2e-2, "force": 1e-3, "w_mid": 1e-3, "a_mid": 3e-2}


def _peer(name):
    path = DATA / "vbi2d_runs" / f"e01truck_{name}_isoA_damp3.csv.gz"
    with gzip.open(path, "rt") as fh:
        return np.genfromtxt(fh, delimiter=",", names=True)


def _peer_road(d) -> RoadProfile:
    """The road from the heights under both wheels (rear wheel first, where the front never was)."""
    early = d["x2_rear_m"] < d["x1_front_m"][0]
    x = np.r_[d["x2_rear_m"][early], d["x1_front_m"]]
    h = np.r_[d["h2_m"][early], d["h1_m"]]
    return RoadProfile(x, h, interpolation="linear")


def _rel(a, b):
    return float(np.max(np.abs(a - b)) / np.max(np.abs(b)))


@pytest.mark.parametrize("name", list(PEER))
def test_vbi2d_peer_runs(name):
    d = _peer(name)
    t = d["t_s"]
    dt = float(t[1] - t[0])
    res = simulate_coupled(half_car_model(E01_TRUCK, 9.81), E01_BEAM, _peer_road(d), PEER[name], t.size, dt)
    np.testing.assert_allclose(res.t, t, atol=1e-6)
    np.testing.assert_allclose(res.x_axles[:, 0], d["x1_front_m"], atol=1e-6)
    np.testing.assert_allclose(res.x_axles[:, 1], d["x2_rear_m"], atol=1e-6)
    for j, c in enumerate(("zs1", "zs2", "zu1", "zu2")):
        assert _rel(res.z[:, j], d[f"{c}_m"]) < PEER_TOL["disp"], c
        assert _rel(res.zdd[:, j], d[f"{c}_acc_m_s2"]) < PEER_TOL["acc"], c
    x = res.x_axles
    np.testing.assert_array_equal(res.on_bridge, (x >= 0) & (x <= 25.0))
    for i, c in enumerate(("F1_N", "F2_N")):  # VBI-2D: finite while any axle is on the beam
        on = np.isfinite(d[c])
        assert _rel(res.contact_force[on, i], d[c][on]) < PEER_TOL["force"], c
    assert _rel(res.y_mid, d["w_mid_m"]) < PEER_TOL["w_mid"]
    assert _rel(res.a_mid, d["a_mid_m_s2"]) < PEER_TOL["a_mid"]
    # the README's bridge frequencies
    np.testing.assert_allclose(res.bridge_frequencies_hz[:3], [4.0915, 16.366, 36.824], rtol=2e-4)


# ---------------------------------------------------------------------------------------------
# Closed forms
# ---------------------------------------------------------------------------------------------


def test_fine_mesh_frequencies_match_euler_bernoulli():
    beam = Beam(30.0, 7, 5.5e10, 1.8e4)
    fb = fine_beam(beam)
    assert fb.n_elements == 42
    n = np.arange(1, 5)
    exact = n**2 * np.pi / (2 * 30.0**2) * math.sqrt(5.5e10 / 1.8e4)
    np.testing.assert_allclose(fb.frequencies_hz(4), exact, rtol=1e-5)  # h^4 FE error


def _point_load_deflection(x, a, P, L, EI):
    """Deflection at x of a simply supported beam under a downward load P at a (up positive)."""
    b = L - a
    x = np.asarray(x, dtype=float)
    left = P * b * x * (L**2 - b**2 - x**2) / (6 * L * EI)
    xr = L - x
    right = P * a * xr * (L**2 - a**2 - xr**2) / (6 * L * EI)
    return -np.where(x <= a, left, right)


def test_static_deflection_under_a_parked_half_car():
    """A half-car parked on a heavily damped beam settles on the two-point-load deflection."""
    L, EI, rhoA = 30.0, 5.5e10, 1.8e4
    car = HalfCar(13000.0, 2.0, 3.0, 500.0, 700.0, 4e4, 4e4, 6e5, 5e5, 3e6, 3e6, inertia=4e4)
    beam = Beam(L, 40, EI, rhoA, alpha=12.0, beta=0.0)
    x1 = 17.0
    res = simulate_coupled(
        half_car_model(car),
        beam,
        FlatRoad(),
        UniformAccelerationPath(x1, 0.0, x_on=x1),
        2001,
        2e-3,
        substeps=1,
    )
    g = 9.80665
    P = g * np.array([car.mu1 + car.ms * car.d2 / 5.0, car.mu2 + car.ms * car.d1 / 5.0])
    xa = np.array([x1, x1 - 5.0])
    y_mid = sum(_point_load_deflection(L / 2, a, p, L, EI) for a, p in zip(xa, P, strict=True))
    y_axle = [sum(_point_load_deflection(xi, a, p, L, EI) for a, p in zip(xa, P, strict=True)) for xi in xa]
    assert res.y_mid[-1] == pytest.approx(y_mid, rel=1e-5)  # 4 s of decay leave ~1e-6
    np.testing.assert_allclose(res.contact_force[-1], -P, rtol=1e-5)
    # every vehicle DOF sinks with the beam under its axle (static equilibrium from a flat road)
    np.testing.assert_allclose(res.z[-1, 2:], y_axle, rtol=1e-4)
    np.testing.assert_allclose(res.z[-1, :2], res.z[-1, 2:], rtol=1e-4)
    assert np.all(np.abs(res.zdd[-1]) < 1e-4)  # at rest (the body modes decay slowest)


def _moving_force_series(x, t, P, v, L, EI, rhoA, n_modes=60):
    """Undamped simply supported beam under a constant downward force P moving at v."""
    y = np.zeros_like(t)
    for n in range(1, n_modes + 1):
        w = (n * np.pi / L) ** 2 * math.sqrt(EI / rhoA)
        W = n * np.pi * v / L
        y += np.sin(n * np.pi * x / L) / (w**2 - W**2) * (np.sin(W * t) - W / w * np.sin(w * t))
    return -2 * P / (rhoA * L) * y


def test_massless_vehicle_limit_is_the_moving_force_series():
    """A 1 kg sprung mass (no inertia against a 540 t beam) loads the beam with m g."""
    L, EI, rhoA, v = 30.0, 5.5e10, 1.8e4, 20.0
    veh = sprung_mass_model(SprungMass(1.0, 1e5))
    n = round(L / v / 1e-3) + 1
    res = simulate_coupled(veh, Beam(L, 40, EI, rhoA), FlatRoad(), UniformAccelerationPath(0.0, v), n)
    exact = _moving_force_series(L / 2, res.t, 9.80665, v, L, EI, rhoA)
    assert np.max(np.abs(res.y_mid - exact)) / np.max(np.abs(exact)) < 5e-4  # observed 4.9e-5


def test_speed_profile_kinematics_are_consistent():
    """x(t) integrates v(t), v integrates a(t); speeds change by the requested fractions."""
    p = SpeedProfile(-40.0, 10.0, ((-30.0, -10.0, 0.1), (5.0, 25.0, -0.2)), x_end=80.0)
    t = np.linspace(0.0, p.time_at(70.0), 20001)
    x, v, a = p.kinematics(t)
    np.testing.assert_allclose(np.gradient(x, t), v, rtol=1e-5)
    np.testing.assert_allclose(np.gradient(v, t)[1:-1], a[1:-1], atol=2e-3)
    assert v[0] == pytest.approx(10.0)
    assert p.kinematics(p.time_at(0.0))[1] == pytest.approx(11.0)
    assert v[-1] == pytest.approx(9.0)
    assert p.time_at(0.0) == pytest.approx(np.interp(0.0, x, t), abs=1e-6)


def test_sine_road_slope_is_the_derivative():
    road = SineRoad.random(np.random.default_rng(3), rms=0.004)
    x = np.linspace(-20, 50, 7001)
    np.testing.assert_allclose(np.gradient(road.elevation_at(x), x)[1:-1], road.slope_at(x)[1:-1], atol=2e-4)
    assert np.std(road.elevation_at(np.linspace(-500, 500, 200001))) == pytest.approx(0.004, rel=0.3)


def test_variable_speed_smooth_road_energy_free_limit():
    """On a smooth road with the bridge infinitely far (approach only), the vehicle stays at rest
    whatever the speed profile: nothing excites it (the generator adds no spurious forcing)."""
    car = HalfCar(12000.0, 2.2, 2.6, 600.0, 600.0, 2e4, 2e4, 5e5, 5e5, 2e6, 2e6)
    p = SpeedProfile(-200.0, 10.0, ((-190.0, -170.0, 0.1), (-160.0, -150.0, -0.2)), x_end=0.0)
    res = simulate_coupled(half_car_model(car), Beam(30.0, 40, 5.5e10, 1.8e4), FlatRoad(), p, 3001)
    assert np.max(np.abs(res.zdd)) < 1e-12
    assert np.max(np.abs(res.y_mid)) == 0.0


# ---------------------------------------------------------------------------------------------
# A raw field session from the generator, through `vbisi preprocess`
# ---------------------------------------------------------------------------------------------


def test_raw_session_preprocesses(tmp_path):
    import json

    from vbisi.cli.commands import main
    from vbisi.io.files import write_json
    from vbisi.io.sessions import write_session
    from vbisi.model.road import iso8608_profile
    from vbisi.synth.independent import simulate_crossing, vehicle_frequencies_hz
    from vbisi.synth.independent_raw import synthesize_session

    truck = HalfCar(13060.0, 2.18, 2.67, 320.0, 320.0, 3e4, 3e4, 4e5, 4e5, 1.75e6, 1.75e6)
    beam = Beam(30.0, 7, 5.5e10, 1.8e4, 0.6, 2e-4)
    rng = np.random.default_rng(5)
    road = iso8608_profile("A", -60.0, 100.0, rng)
    res = simulate_crossing(truck, beam, road, 8.1, changes=((-35.0, -15.0, 0.1), (0.0, 30.0, -0.2)))
    assert res.v_axles[0, 0] == pytest.approx(8.1)
    assert res.v_axles[-1, 0] == pytest.approx(8.1 * 0.9)
    assert np.max(res.v_axles) == pytest.approx(8.1 * 1.1)
    session, truth = synthesize_session(res, truck, beam, rng)
    raw = tmp_path / "raw"
    write_session(raw, session)
    write_json(raw / "truth.json", truth)
    assert main(["preprocess", str(raw / "session.toml"), "--out", str(tmp_path / "pre")]) == 0
    summary = json.loads((tmp_path / "pre" / "summary.json").read_text())
    assert len(summary["crossings"]) == 1
    for role, st in truth["sensors"].items():  # tilts recovered from the stationary segment
        assert summary["sensors"][role]["tilt_deg"] == pytest.approx(st["tilt_deg"], abs=0.3)
        assert summary["sensors"][role]["rate_hz"] == pytest.approx(st["rate_hz"], rel=1e-6)
    # the preprocessed positions carry the injected GPS bias and what is left of the latency
    # (nothing else big)
    c = summary["crossings"][0]
    run = np.genfromtxt(tmp_path / "pre" / "crossing_01" / "run.csv", delimiter=",", names=True)
    t_sim = c["t_start"] + run["t"] - truth["timeline"]["t_move"]
    x_true = np.interp(t_sim, res.t, res.x_axles[:, 0])
    v_true = np.interp(t_sim, res.t, res.v_axles[:, 0])
    g = truth["gps"]
    # (preprocess measures the latency against the accelerometers and takes it out)
    lat = summary["gps"]["latency"]
    assert lat["measured_s"] == pytest.approx(g["latency_s"], abs=0.06)
    expected = np.mean(g["bias_range"]) - np.mean(v_true) * (g["latency_s"] - lat["s"])
    err = run["x1"] - x_true
    assert abs(np.mean(err) - expected) < 0.6, (np.mean(err), expected)
    assert np.std(err) < 0.5
    # the vertical accelerations are the simulated ones (axle channel, engine lines included)
    acc_true = np.interp(t_sim, res.t, res.zdd[:, 2])
    resid = run["acc_u1"] - acc_true
    assert np.std(resid) < 0.3 * np.std(acc_true)
    hop = vehicle_frequencies_hz(truck)[2:]
    assert truth["axle_hop_hz"] == pytest.approx(np.mean(hop))
    assert [ln["hz"] for ln in truth["sensors"]["axle_front"]["engine_lines"]] == [13.0, truth["axle_hop_hz"]]


def test_robustness_grid_is_48_distinct_sessions():
    from vbisi.experiments.robustness import BRIDGES, sessions

    grid = sessions()
    assert len(grid) == 48 and len({s.name for s in grid}) == 48
    f1 = [np.pi / (2 * b.length**2) * np.sqrt(b.EI[0] / b.rhoA) for b in BRIDGES.values()]
    np.testing.assert_allclose(f1, [3.05, 6.0, 18.6], rtol=2e-3)


@pytest.mark.slow
def test_validate_robustness_quick(tmp_path, capsys):
    """`vbisi validate --robustness --quick` runs 3 sessions and writes its tables; a rerun
    reuses the cached sessions."""
    import json

    from vbisi.cli.commands import main

    out = tmp_path / "rb"
    assert main(["validate", "--robustness", "--quick", "--out", str(out), "--quiet"]) == 0
    doc = json.loads((out / "robustness.json").read_text())
    assert doc["sessions"] == 3 and all("f1_err" in r for r in doc["rows"])
    exact = next(r for r in doc["rows"] if r["set"] == "exact")
    assert abs(exact["f1_err"]) < 5e-3  # exact data from a +-20 % prior
    assert (out / "robustness.csv").exists() and (out / "robustness.md").exists()
    stamp = (out / "sessions" / exact["session"] / "truth.json").stat().st_mtime_ns
    assert main(["validate", "--robustness", "--quick", "--out", str(out), "--quiet"]) == 0
    assert (out / "sessions" / exact["session"] / "truth.json").stat().st_mtime_ns == stamp


@pytest.mark.parametrize(
    ("extra", "message"),
    [
        (["--bridges", "L99"], "unknown bridge 'L99': one of L30-3.05Hz, L20-6.0Hz, L30.9-18.6Hz, 2x20m"),
        (["--bridges", "2x20m", "--quick"], "quick is its own handful"),
        (["--grid-seed", "-1"], "--grid-seed: must be >= 0"),
    ],
)
def test_validate_robustness_refuses_bad_grid_choices(tmp_path, capsys, extra, message):
    """An unknown bridge, a bridge with --quick, or a negative seed: exit 2, one line, no folder."""
    from vbisi.cli.commands import main

    out = tmp_path / "rb"
    assert main(["validate", "--robustness", "--out", str(out), "--quiet", *extra]) == 2
    err = capsys.readouterr().err
    assert message in err and err.count("\n") == 1
    assert not out.exists()


def test_validate_robustness_grid_of_support_bridges_and_another_seed():
    """The command's grid is the module's for the bridges and seed given: 4 vehicles x 4 sets on
    each named bridge, its supports carried (the sessions' seeds those of the module's draw)."""
    from vbisi.experiments import robustness as R

    grid = R.sessions(False, 2, ["2x20m", "L30-bearings"])
    assert len(grid) == 32 and {s.bridge for s in grid} == {"2x20m", "L30-bearings"}
    assert all(s.seed >= 2000 for s in grid)
    assert R.bridge("2x20m").supports == (0.0, 20.0, 40.0)


@pytest.mark.parametrize("alpha", [0.0, -0.05])
def test_energy_of_a_parked_vehicle_on_an_undamped_beam(alpha):
    """A half-car parked on an undamped beam, gravity applied at t = 0: the mechanical energy
    (kinetic + strain - work of the constant loads), built here from the FE matrices, is
    conserved by the trapezoidal rule (alpha = 0) and only lost with HHT."""
    car = HalfCar(12000.0, 2.0, 3.0, 600.0, 700.0, 0.0, 0.0, 6e5, 5e5, 3e6, 3e6, inertia=3e4)
    beam = Beam(30.0, 40, 5.5e10, 1.8e4)
    x1 = 19.0
    vm = half_car_model(car)
    res = simulate_coupled(
        vm,
        beam,
        FlatRoad(),
        UniformAccelerationPath(x1, 0.0, x_on=x1),
        1501,
        1e-3,
        alpha=alpha,
        keep_state=True,
    )
    fb = fine_beam(beam)
    nb = fb.n_dof
    n = nb + 4
    M = np.zeros((n, n))
    K = np.zeros((n, n))
    f = np.zeros(n)
    M[:nb, :nb], K[:nb, :nb] = fb.M, fb.K
    M[nb:, nb:], K[nb:, nb:] = vm.M, vm.K
    for i, xa in enumerate((x1, x1 - car.wheelbase)):
        idx, N, _ = fb.shape(xa)
        u = np.zeros(n)
        u[idx] = N
        u[nb + vm.contact_dof[i]] = -1.0
        K += vm.contact_k[i] * np.outer(u, u)  # tyre spring on (w - z_u)
        f[idx] -= N * vm.static_load[i]  # the axle's weight on the beam
    X, V = res.state
    E = 0.5 * np.einsum("ki,ij,kj->k", V, M, V) + 0.5 * np.einsum("ki,ij,kj->k", X, K, X) - X @ f
    scale = np.max(np.abs(X @ f))
    assert np.max(np.abs(X[:, :nb])) > 1e-4  # it does oscillate (mm)
    if alpha == 0.0:
        assert np.max(np.abs(E - E[0])) < 1e-9 * scale
    else:
        # HHT damps the high modes the sudden load excites: a small loss, never a gain
        assert np.max(E - E[0]) < 1e-9 * scale
        assert 0 < E[0] - E[-1] < 1e-3 * scale
