"""Bridges on several supports: continuous spans and elastic bearings (issue 27, "Supports").

Every reference number is derived here from Euler-Bernoulli beam theory, or comes from the
independent full-FE generator (vbisi.synth.independent, its own assembly and integrator):

- two equal continuous spans: the first mode is each span's simply supported mode (antisymmetric
  about the middle support), the second the root of ``tan(b s) = tanh(b s)`` (b s = 3.9266, a
  span clamped at the middle support and pinned at its end), so ``f2 / f1 = (3.9266 / pi)^2``;
- a span on two equal elastic end springs ``k``: the frequency equations of its symmetric and
  antisymmetric modes (derived in :func:`_spring_beam_roots`), solved with brentq; the rigid
  limit;
- static deflections: two equal spans under a point load at the middle of the first
  (``23 P s^3 / (1536 EI)`` under the load, ``3 P s^3 / (512 EI)`` upward at the middle of the
  other: the three-moment equation, central support moment ``3 P s / 32``), and a span on
  springs (``P L^3 / (48 EI) + P / (2 k)``);
- vbisi's modal simulator against the independent generator on a 2 x 20 m continuous beam and a
  30 m beam on elastic bearings.
"""

from __future__ import annotations

import dataclasses
import json
import math

import numpy as np
import pytest
import scipy.optimize

from vbisi.cli.commands import main
from vbisi.errors import InputError
from vbisi.inverse.objective import Measurement, Objective
from vbisi.model.bridge import beam_matrices, modal_basis, natural_frequencies, shape_matrix
from vbisi.model.params import GRAVITY, PAPER_VEHICLE, Beam, Known, pack

EI, RHOA = 5.5e10, 1.8e4
C = math.sqrt(EI / RHOA)  # omega = beta^2 C


def _hz(beta: float) -> float:
    return beta**2 * C / (2 * math.pi)


# ---------------------------------------------------------------------------------------------
# The parameters


def test_default_supports_are_the_simply_supported_span():
    plain = Beam(30.0, 7, EI, RHOA)
    assert (
        plain.support_positions == (0.0, 30.0) and plain.supports is None and plain.support_stiffness is None
    )
    assert plain.simply_supported and plain.rigid_nodes == (0, 7) and plain.midspan == 15.0
    # the same beam spelled out, with inf for a rigid support
    same = Beam(30.0, 7, EI, RHOA, supports=[0, 30], support_stiffness=[math.inf, math.inf])
    assert same == plain and same.to_dict() == plain.to_dict()
    assert "supports" not in plain.to_dict()
    # ends follow a changed length; bearings at the ends stay at the ends
    longer = dataclasses.replace(same, length=31.5)
    assert longer.simply_supported and longer.midspan == 15.75
    springs = dataclasses.replace(Beam(30.0, 7, EI, RHOA, support_stiffness=[1e9, 1e9]), length=31.5)
    assert springs.springs == ((0, 1e9), (7, 1e9)) and springs.rigid_nodes == ()


def test_supports_are_checked():
    with pytest.raises(InputError, match=r"on a node.*8 elements put every support on a node") as exc:
        Beam(40.0, 7, EI, RHOA, supports=[0, 20, 40])
    assert exc.value.field == "supports"
    for bad, match in (([0, 20, 20, 40], "increase"), ([0], "at least two"), ([0, 50], r"\[0, length")):
        with pytest.raises(InputError, match=match):
            Beam(40.0, 8, EI, RHOA, supports=bad)
    with pytest.raises(InputError, match="one value per support") as exc:
        Beam(40.0, 8, EI, RHOA, supports=[0, 20, 40], support_stiffness=[1e9, 1e9])
    assert exc.value.field == "support_stiffness"
    with pytest.raises(InputError, match="> 0"):
        Beam(40.0, 8, EI, RHOA, supports=[0, 40], support_stiffness=[1e9, 0.0])


def test_midspan_is_the_middle_of_the_span_nearest_the_middle():
    assert Beam(40.0, 8, EI, RHOA, supports=[0, 20, 40]).midspan == 10.0
    assert Beam(60.0, 6, EI, RHOA, supports=[0, 20, 40, 60]).midspan == 30.0


# ---------------------------------------------------------------------------------------------
# Frequencies and mode shapes against closed forms


def test_two_equal_continuous_spans():
    """f1 is one 20 m simply supported span's; f2 / f1 = (b s / pi)^2 with tan(b s) = tanh(b s)."""
    s = 20.0
    beam = Beam(2 * s, 40, EI, RHOA, supports=[0, s, 2 * s])
    f = natural_frequencies(beam, 3)
    bs = scipy.optimize.brentq(lambda z: math.tan(z) - math.tanh(z), 3.5, 4.5)
    assert bs == pytest.approx(3.9266, abs=1e-4)
    np.testing.assert_allclose(f[0], _hz(math.pi / s), rtol=2e-6)
    np.testing.assert_allclose(f[1], _hz(bs / s), rtol=2e-5)
    np.testing.assert_allclose(f[1] / f[0], (bs / math.pi) ** 2, rtol=2e-5)
    np.testing.assert_allclose(f[2], _hz(2 * math.pi / s), rtol=2e-5)  # each span's second mode
    # mode 1: sin(pi x / s) in both spans, zero at the three supports
    modes = modal_basis(beam)
    x = np.linspace(0.0, 2 * s, 81)
    phi = modes.at(x)[:, 0]
    ref = np.sin(np.pi * x / s)
    ref *= np.dot(phi, ref) / np.dot(ref, ref)
    np.testing.assert_allclose(phi, ref, atol=1e-5 * np.abs(ref).max())
    assert np.all(modes.at(np.array([0.0, s, 2 * s])) == 0.0)


def _spring_beam_roots(L: float, k: float, n: int) -> list[float]:
    """Wavenumbers ``b`` of the first ``n`` modes of a span on two equal end springs ``k``.

    With ``xi`` from the middle and ``a = L / 2``, a symmetric mode is
    ``w = A cos(b xi) + B cosh(b xi)``: at the end, no moment (``w'' = 0``: ``B = A cos(b a) /
    cosh(b a)``) and the shear carried by the spring (``EI w''' = k w`` at ``xi = a``: the end
    terms of the energy's variation, ``-EI w''' dw + k w dw``) give
    ``EI b^3 (sin(b a) + cos(b a) tanh(b a)) = 2 k cos(b a)``; an antisymmetric one
    (``sin, sinh``) gives ``EI b^3 (cos(b a) - sin(b a) coth(b a)) = -2 k sin(b a)``. Rigid
    (``k -> inf``): ``cos(b a) = 0`` and ``sin(b a) = 0``, the simply supported span.
    """
    a = L / 2

    def sym(b):
        return EI * b**3 * (math.sin(b * a) + math.cos(b * a) * math.tanh(b * a)) - 2 * k * math.cos(b * a)

    def anti(b):
        return EI * b**3 * (math.cos(b * a) - math.sin(b * a) / math.tanh(b * a)) + 2 * k * math.sin(b * a)

    roots = []
    grid = np.linspace(0.02 / L, (n + 1) * math.pi / L, 4000)
    for fun in (sym, anti):
        vals = np.array([fun(b) for b in grid])
        for i in np.flatnonzero(np.sign(vals[:-1]) != np.sign(vals[1:])):
            roots.append(scipy.optimize.brentq(fun, grid[i], grid[i + 1], xtol=1e-14))
    return sorted(roots)[:n]


@pytest.mark.parametrize("k", [2e8, 1e9, 1e10])
def test_span_on_elastic_end_springs(k):
    L = 30.0
    beam = Beam(L, 40, EI, RHOA, support_stiffness=[k, k])
    got = natural_frequencies(beam, 3)
    want = [_hz(b) for b in _spring_beam_roots(L, k, 3)]
    np.testing.assert_allclose(got, want, rtol=2e-5)
    assert got[0] < _hz(math.pi / L)  # softer than on rigid supports
    # the bearings move in mode 1
    assert np.all(np.abs(modal_basis(beam).at(np.array([0.0, L]))[:, 0]) > 0)


def test_stiff_springs_tend_to_rigid_supports():
    L = 30.0
    rigid = natural_frequencies(Beam(L, 20, EI, RHOA), 4)
    stiff = natural_frequencies(Beam(L, 20, EI, RHOA, support_stiffness=[1e15, 1e15]), 4)
    np.testing.assert_allclose(stiff, rigid, rtol=1e-5)
    np.testing.assert_allclose(rigid, [_hz(j * math.pi / L) for j in range(1, 5)], rtol=2e-4)


# ---------------------------------------------------------------------------------------------
# Static deflections


def _static(beam: Beam, x_load: float, P: float, x_out: np.ndarray) -> np.ndarray:
    """Deflection (m, up positive) at ``x_out`` under a downward point load ``P`` (N) at ``x_load``."""
    mats = beam_matrices(beam)
    f = -P * shape_matrix(np.array([x_load]), beam.length, beam.n_elements, beam.rigid_nodes)[0]
    y = np.linalg.solve(mats.K, f)
    return shape_matrix(x_out, beam.length, beam.n_elements, beam.rigid_nodes) @ y


def test_two_span_beam_under_a_point_load():
    """Three-moment equation: M_B = 3 P s / 32; under the load 23 P s^3 / (1536 EI) down, mid
    second span 3 P s^3 / (512 EI) up (Hermite elements are exact at nodes under nodal loads)."""
    s, P = 20.0, 1e5
    beam = Beam(2 * s, 8, EI, RHOA, supports=[0, s, 2 * s])
    y = _static(beam, s / 2, P, np.array([s / 2, 1.5 * s, s]))
    np.testing.assert_allclose(y[0], -23 * P * s**3 / (1536 * EI), rtol=1e-10)
    np.testing.assert_allclose(y[1], 3 * P * s**3 / (512 * EI), rtol=1e-10)
    assert abs(y[2]) < 1e-15


def test_span_on_springs_under_a_central_load():
    L, P, k = 30.0, 1e5, 5e8
    beam = Beam(L, 6, EI, RHOA, supports=[0, L], support_stiffness=[k, k])
    y = _static(beam, L / 2, P, np.array([L / 2, 0.0]))
    np.testing.assert_allclose(y[0], -(P * L**3 / (48 * EI) + P / (2 * k)), rtol=1e-10)
    np.testing.assert_allclose(y[1], -P / (2 * k), rtol=1e-10)


# ---------------------------------------------------------------------------------------------
# vbisi's simulator against the independent generator


BEAMS = {
    "2x20m": Beam(40.0, 40, EI, RHOA, 0.5, 1e-3, supports=[0, 20, 40]),
    "30m-bearings": Beam(30.0, 40, EI, RHOA, 0.5, 1e-3, support_stiffness=[1e9, 1e9]),
}


@pytest.mark.parametrize("name", list(BEAMS))
def test_simulator_matches_the_independent_generator(name):
    """Same mesh (the generator's own assembly), different integrators (exact modal recurrence
    and coupling iteration, against monolithic HHT-alpha at 4 kHz): displacements, contact forces
    and the mid-span deflection within 0.1 % of peak, frequencies to rounding. Measured: vehicle
    displacements <= 1.3e-4, contact forces <= 4e-6, y_mid <= 1.2e-4 of peak."""
    from vbisi.model.road import smooth_road
    from vbisi.model.simulation import Trajectory, simulate
    from vbisi.model.vehicle import half_car
    from vbisi.synth.independent import simulate_crossing

    beam = BEAMS[name]
    road = smooth_road(-60.0, 120.0)
    ref = simulate_crossing(PAPER_VEHICLE, beam, road, 15.0, x_start=-20.0, x_after=10.0)
    assert ref.n_elements == beam.n_elements
    np.testing.assert_allclose(ref.bridge_frequencies_hz, natural_frequencies(beam, 6), rtol=1e-7)
    path = Trajectory(ref.t, ref.x_axles[:, 0], ref.v_axles[:, 0])
    sim = simulate(half_car(PAPER_VEHICLE, GRAVITY), beam, road, path)
    np.testing.assert_allclose(sim.x_axles, ref.x_axles, atol=1e-9)
    for i in range(4):
        assert np.abs(sim.z[:, i] - ref.z[:, i]).max() < 1e-3 * np.abs(ref.z[:, i]).max()
    for i in range(2):
        V = ref.contact_force[:, i]
        assert np.abs(sim.V[:, i] - V).max() < 1e-3 * np.abs(V).max()
        # the dynamic part too (the static weight dominates the peak)
        assert np.abs(sim.V[:, i] - V).max() < 1e-2 * np.abs(V - V[0]).max()
    assert np.abs(sim.y_mid - ref.y_mid).max() < 1e-3 * np.abs(ref.y_mid).max()


# ---------------------------------------------------------------------------------------------
# The identification model


@pytest.fixture(scope="module", params=["2x20m", "30m-bearings-1e10", "30m-bearings-1e9"])
def independent_data(request):
    """A crossing of each bridge (8 resp. 7 elements) by the independent generator, exact data.

    The bearings: 1e10 or 1e9 N/m at each end (a deck end on several elastomeric bearings, or
    on one). The generator switches a wheel's contact at its own internal steps, so on bearings
    the step under the tyre at each deck end comes up to half an internal step late: there it
    runs 16 steps per 1 ms sample (62.5 us), where that timing error costs the fit less than
    the generator's finer mesh (at its default 4 the objective's floor on 1e9 N/m is 4.1e-11
    against 5.1e-12; benchmarks/bench_bearings.py)."""
    from vbisi.model.road import iso8608_profile
    from vbisi.synth.independent import simulate_crossing
    from vbisi.synth.independent_raw import exact_run

    substeps = 4
    if request.param == "2x20m":
        beam = Beam(40.0, 8, EI, RHOA, 0.7024, 0.0052, supports=[0, 20, 40])
    else:
        k = float(request.param.rsplit("-", 1)[1])
        beam = Beam(30.0, 7, EI, RHOA, 0.7024, 0.0052, support_stiffness=[k, k])
        substeps = 16
    road = iso8608_profile("A", -60.0, 120.0, np.random.default_rng(3))
    res = simulate_crossing(PAPER_VEHICLE, beam, road, 10.0, x_start=-25.0, x_after=15.0, substeps=substeps)
    cols = exact_run(res, beam.length, lead=10.0)
    acc = np.column_stack([cols[c] for c in ("acc_s1", "acc_s2", "acc_u1", "acc_u2")])
    meas = Measurement(cols["t"], np.column_stack([cols["x1"], cols["x2"]]), acc)
    return meas, beam


def test_compiled_and_plain_objective_agree_on_supports(independent_data):
    meas, beam = independent_data
    known = Known.from_truth(PAPER_VEHICLE, beam)
    assert known.supports == beam.supports and known.support_stiffness == beam.support_stiffness
    truth = pack(PAPER_VEHICLE, beam)
    plain = Objective(meas, known, backend="numpy")
    fast = Objective(meas, known)
    rng = np.random.default_rng(2)
    thetas = np.stack([truth * 1.01, truth * rng.uniform(0.9, 1.1, truth.size)])
    ref = np.array([plain.residual(t) for t in thetas])
    np.testing.assert_allclose(fast.residuals(thetas), ref, atol=1e-9 * np.abs(ref).max())


def test_objective_knows_the_supports(independent_data):
    """J at the truth is far below J of the same bridge taken as simply supported (all spans
    one), and below J of a 5 % stiffer bridge: the model the generator's data follow. Measured:
    2 x 20 m 3.1e-12 (simply supported 3.1e-7, 2 % stiffer 2.0e-11); bearings 3.9e-12 on 1e10
    N/m, 5.1e-12 on 1e9 N/m (a simply supported span's floor on the same road is 2.6e-12; before
    the deck ends' steps were modelled at their crossing times, 1.0e-11 and 6.7e-10:
    tests/test_bearings.py)."""
    meas, beam = independent_data
    known = Known.from_truth(PAPER_VEHICLE, beam)
    truth = pack(PAPER_VEHICLE, beam)
    j = Objective(meas, known)(truth)
    plain = Known(known.M, known.D, known.length, known.n_elements)
    assert j < 1e-2 * Objective(meas, plain)(truth)
    stiffer = truth.copy()
    stiffer[12:] *= 1.05
    assert j < 0.1 * Objective(meas, known)(stiffer)


def test_identification_on_supports_recovers_the_bridge(independent_data):
    """Acceptance (issue 27): exact data from the independent generator, prior within 15 %:
    f1 within 0.5 % and the median parameter error within 1 %. Measured: 2 x 20 m 0.04 % and
    0.36 %; 30 m on 1e10 N/m bearings 0.013 % and 0.74 %, on 1e9 N/m 0.036 % and 0.50 % (the
    simply supported span on the same road: 0.011 % and 0.63 %; before the deck ends' steps were
    modelled, 1.24 % and 9.9 % on the bearings: benchmarks/bench_bearings.py)."""
    from vbisi.inverse.identify import identify

    meas, beam = independent_data
    known = Known.from_truth(PAPER_VEHICLE, beam)
    truth = pack(PAPER_VEHICLE, beam)
    prior = truth * np.random.default_rng(7).uniform(0.85, 1.15, truth.size)
    r = identify(Objective(meas, known), prior, rng=0, prior_sigma=None, noise_rms=None)
    f1 = natural_frequencies(beam, 1)[0]
    assert abs(r.frequencies_hz[0] / f1 - 1) < 5e-3
    assert np.median(np.abs(r.x / truth - 1)) < 1e-2


# ---------------------------------------------------------------------------------------------
# Files and the command line


def _scenario(tmp_path, bridge_extra: str, elements: int = 8, length: float = 40.0):
    from vbisi.cli.commands import _preset_text

    text = _preset_text("paper")
    text = text.replace("length = 30.0", f"length = {length}", 1).replace(
        "elements = 7", f"elements = {elements}", 1
    )
    text = text.replace("[bridge]", "[bridge]\n" + bridge_extra, 1).replace(
        "x_end = 33.0", f"x_end = {length + 3}"
    )
    path = tmp_path / "scenario.toml"
    path.write_text(text)
    return path


def test_simulate_a_continuous_bridge_through_the_command(tmp_path):
    """`vbisi simulate` with supports: truth.json and the identification file beside the run
    state them, and that file reads back into the same knowns."""
    from vbisi.io.config import load_identification

    path = _scenario(tmp_path, "supports = [0.0, 20.0, 40.0]\nsupport_stiffness = [inf, 5e9, inf]")
    out = tmp_path / "sim"
    assert main(["simulate", str(path), "--out", str(out), "--quiet"]) == 0
    truth = json.loads((out / "truth.json").read_text())
    bridge = truth["scenario"]["bridge"]
    assert bridge["supports"] == [0.0, 20.0, 40.0]
    assert bridge["support_stiffness"] == [None, 5e9, None]  # JSON has no inf: null is rigid
    beam = Beam(40.0, 8, EI, RHOA, supports=bridge["supports"], support_stiffness=bridge["support_stiffness"])
    assert beam.rigid_nodes == (0, 8) and beam.springs == ((4, 5e9),)
    ident = load_identification(out / "identification.toml")
    assert ident.known.support_positions == (0.0, 20.0, 40.0)
    assert ident.known.support_stiffness == (math.inf, 5e9, math.inf)
    assert ident.to_dict()["known"]["supports"] == [0.0, 20.0, 40.0]


def test_a_support_off_the_mesh_is_an_error_of_the_command(tmp_path, capsys):
    path = _scenario(tmp_path, "supports = [0.0, 20.0, 40.0]", elements=7)
    assert main(["simulate", str(path), "--out", str(tmp_path / "o"), "--quiet"]) != 0
    err = capsys.readouterr().err
    assert "bridge.supports" in err and "8 elements" in err
    path = _scenario(tmp_path, "support_stiffness = [1e9, 1e9]")
    assert main(["simulate", str(path), "--out", str(tmp_path / "o2"), "--quiet"]) != 0
    assert "needs supports" in capsys.readouterr().err


# ---------------------------------------------------------------------------------------------
# The coupled frequencies (bridge-frequency)


def test_coupled_frequencies_with_a_mass_on_a_rigid_support():
    """A sprung mass parked on the middle support of two spans does not couple (the support
    does not move): the coupled frequencies are the bridge's. Parked mid-span of the first span
    it lowers the first frequency (its mass rides with the mode)."""
    from vbisi.model.coupled_modes import coupled_frequencies
    from vbisi.model.params import SprungMass

    beam = Beam(40.0, 16, EI, RHOA, supports=[0, 20, 40])
    mass = SprungMass(m=2e4, k=4e7)
    on_support, alone = coupled_frequencies(beam, mass, 20.0, n=3)
    np.testing.assert_allclose(alone, natural_frequencies(beam, 3), rtol=1e-12)
    np.testing.assert_allclose(on_support, alone, rtol=1e-9)
    in_span, _ = coupled_frequencies(beam, mass, 10.0, n=3)
    assert in_span[0] < alone[0]


@pytest.mark.slow
def test_simulate_then_identify_a_continuous_bridge_through_the_command(tmp_path, capsys):
    """`vbisi simulate` of the paper's truck over 2 x 20 m, then `vbisi identify` with the file
    written beside the run: f1 within 0.5 % of the truth, the supports in result.json's config,
    and no warning that f1 is far off the prior's (that estimate takes the longest span); the
    report states the supports among the knowns."""
    path = _scenario(tmp_path, "supports = [0.0, 20.0, 40.0]")
    out, res = tmp_path / "sim", tmp_path / "res"
    assert main(["simulate", str(path), "--out", str(out), "--quiet"]) == 0
    capsys.readouterr()
    assert main(["identify", str(out / "run.csv"), "--config", str(out / "identification.toml"),
                 "--out", str(res), "--quiet"]) == 0  # fmt: skip
    assert "times the prior" not in capsys.readouterr().err
    doc = json.loads((res / "result.json").read_text())
    truth = json.loads((out / "truth.json").read_text())
    assert doc["config"]["known"]["supports"] == [0.0, 20.0, 40.0]
    assert abs(doc["bridge_frequencies_hz"][0] / truth["bridge_frequencies_hz"][0] - 1) < 5e-3
    assert main(["report", str(res), "--quiet"]) == 0
    assert "supports = [0, 20, 40] m" in (res / "report.html").read_text()
