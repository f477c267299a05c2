"""vbisi's simulator against VBI-2D on continuous beams and elastic bearings (issue 27).

Peer data (tests/data/vbi2d_runs/README.md, the two "Supports" sections): VBI-2D run unmodified
in GNU Octave, tyre-damped two-axle trucks on a smooth road. Nothing here comes from vbisi.

- a 2 x 25 m continuous beam, rigid end supports and a 5e8 N/m bearing at the middle support,
  10 m/s, VBI-2D's 1000 steps/s;
- a 2 x 20 m continuous beam on rigid supports and a 30 m beam on 1e9 N/m end bearings, 12 m/s,
  each at 1000 steps/s and converged (20,000 steps/s, every 20th sample kept).

Acceptance (issue 27): bridge frequencies within 0.01 %, displacements and contact forces within
0.1 % of peak, accelerations within 1 % RMS of the converged reference. Met on the continuous
beams and, at 1 ms, on the bearings (axle accelerations 0.21-0.24 % RMS: the simulator places
the wheels' steps at the deck's ends between samples, :mod:`vbisi.model.steps`), after two of
VBI-2D's conventions are taken (its Rayleigh rule, no damper impulse at a joint:
:func:`test_elastic_end_bearings_match_vbi2d`).
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from _vbi2d_runs import G, load_run, rayleigh
from vbisi.model.bridge import modal_basis
from vbisi.model.params import Beam, HalfCar
from vbisi.model.road import smooth_road
from vbisi.model.simulation import Trajectory, simulate
from vbisi.model.vehicle import half_car

SPEED = 10.0
# VBI-2D's Vehicle_2 with the README's properties: dj = [-2.2, 2.3], so d1 = 2.2 m, d2 = 2.3 m.
TRUCK = HalfCar(
    ms=11000.0, d1=2.2, d2=2.3, mu1=700.0, mu2=700.0, cs1=2e4, cs2=2e4, ks1=8e5, ks2=8e5,
    ku1=2e6, ku2=2e6, inertia=30000.0, cu1=5e3, cu2=5e3,
)  # fmt: skip
VBI2D_BEAM_HZ = (3.554308, 4.063978, 9.741429)
"""VBI-2D's beam frequencies of this run (its log; 7 digits)."""
SUPPORTS = {"supports": [0.0, 25.0, 50.0], "support_stiffness": [np.inf, 5e8, np.inf]}


def _beam() -> Beam:
    """50 m, 40 elements, Rayleigh damping 2 % on modes 1 and 2 of the supported beam (VBI-2D's rule)."""
    return rayleigh(Beam(50.0, 40, 4.0e10, 2.0e4, **SUPPORTS))


def _peak_error(got: np.ndarray, ref: np.ndarray) -> float:
    return float(np.abs(got - ref).max() / np.abs(ref).max())


def _rms_error(got: np.ndarray, ref: np.ndarray) -> float:
    return float(np.sqrt(np.mean((got - ref) ** 2) / np.mean(ref**2)))


def _errors(sim, run: dict[str, np.ndarray]) -> dict[str, float]:
    """Max |difference| / peak of the vehicle displacements (``zs1_m`` ..), contact forces
    (``F1``, ``F2``, where a wheel is on the beam) and ``y_mid`` (``w_mid``, after the first axle
    enters), RMS difference / RMS of the accelerations (``zs1_acc`` ..); vbisi's ``sim`` on the
    run's time grid."""
    names = ("zs1", "zs2", "zu1", "zu2")
    out = {f"{n}_m": _peak_error(sim.z[:, i], run[f"{n}_m"]) for i, n in enumerate(names)}
    out.update({f"{n}_acc": _rms_error(sim.zdd[:, i], run[f"{n}_acc_m_s2"]) for i, n in enumerate(names)})
    for i in range(2):
        on = np.isfinite(run[f"F{i + 1}_N"])
        out[f"F{i + 1}"] = _peak_error(sim.V[on, i], run[f"F{i + 1}_N"][on])
    on = run["w_mid_m"] != 0  # zero before the first axle enters
    out["w_mid"] = _peak_error(sim.y_mid[on], run["w_mid_m"][on])
    return out


@pytest.fixture(scope="module")
def run() -> dict[str, np.ndarray]:
    return load_run("twospan_smooth_1k.csv.gz")


def test_beam_frequencies_match_vbi2d():
    got = modal_basis(_beam()).frequencies_hz[:3]
    np.testing.assert_allclose(got, VBI2D_BEAM_HZ, rtol=1e-6)  # acceptance: 1e-4


def test_simulator_matches_vbi2d_on_two_spans_with_an_elastic_bearing(run):
    """On VBI-2D's time grid and axle positions. Measured: displacements <= 2.0e-5 of the peak,
    contact forces <= 5.4e-7 of the peak (9e-4 of their dynamic part), mid-span (12.5 m, node 11)
    deflection 2.4e-5; accelerations 5.4e-4 .. 3.0e-3 RMS (VBI-2D's own 1 ms Newmark error is of
    that size: tests/test_vbi2d_tyre.py)."""
    t = run["t_s"] - run["t_s"][0]
    path = Trajectory(t, run["x1_front_m"], np.full(t.size, SPEED))
    sim = simulate(half_car(TRUCK, G), _beam(), smooth_road(-30.0, 70.0), path)
    np.testing.assert_allclose(sim.x_axles[:, 1], run["x2_rear_m"], atol=1e-8)
    err = _errors(sim, run)
    for name in ("zs1", "zs2", "zu1", "zu2"):
        assert err[f"{name}_m"] < 1e-4, (name, err)
        assert err[f"{name}_acc"] < 1e-2, (name, err)
    assert max(err["F1"], err["F2"]) < 1e-5, err
    assert _beam().midspan == 12.5  # VBI-2D's node 11
    assert err["w_mid"] < 1e-4, err


# ---------------------------------------------------------------------------------------------
# A 2 x 20 m continuous beam on rigid supports and a 30 m beam on elastic end bearings, each at
# VBI-2D's 1 ms and converged (20,000 steps/s, every 20th sample kept)

TYRE_TRUCK = HalfCar(
    ms=10000.0, d1=2.0, d2=2.0, mu1=1000.0, mu2=1000.0, cs1=1e4, cs2=1e4, ks1=1e6, ks2=1e6,
    ku1=1e6, ku2=1e6, inertia=20000.0, cu1=1e4, cu2=1e4,
)  # fmt: skip
"""VBI-2D's shipped Vehicle_2 (``dj = [-2, 2]``), the truck of tests/test_vbi2d_tyre.py."""
TYRE_SPEED = 12.0
CASES = {
    "twospan20": {"length": 40.0, "supports": [0.0, 20.0, 40.0], "hz": (6.864441, 10.72357, 27.45794)},
    "bearings30": {"length": 30.0, "support_stiffness": [1e9, 1e9], "hz": (2.933183, 10.38842, 19.14259)},
}
"""The two runs (README "Supports: two continuous spans and elastic end bearings"); ``hz``: VBI-2D's
beam frequencies (its log, 7 digits)."""


def _case_beam(case: str, damping_modes: tuple[int, int] | None = None) -> Beam:
    """The case's beam: paper section, 40 elements, Rayleigh 2 % on two modes of the supported beam.

    ``damping_modes`` (0-based) default to VBI-2D's rule (``B24_Beam_Damping.m``): modes
    ``(0, 1) + num_rigid_modes`` with ``num_rigid_modes = max(0, 2 - rigid supports)``
    (``B02_BeamBoundaryConditions.m``), so modes 3 and 4 where no support is rigid: VBI-2D takes
    a beam on two elastic bearings to have two rigid-body modes, though its springs hold it."""
    spec = CASES[case]
    kw = {k: spec[k] for k in ("supports", "support_stiffness") if k in spec}
    plain = Beam(spec["length"], 40, 5.5e10, 1.8e4, **kw)
    if damping_modes is None:
        stiff = spec.get("support_stiffness", [np.inf] * len(spec.get("supports", [0, 1])))
        n_rigid = max(0, 2 - sum(1 for k in stiff if np.isinf(k)))
        damping_modes = (n_rigid, n_rigid + 1)
    return rayleigh(plain, damping_modes)


@pytest.fixture(scope="module")
def runs() -> dict[tuple[str, str], dict[str, np.ndarray]]:
    return {
        (case, step): load_run(f"{case}_smooth_{step}.csv.gz")
        for case in CASES
        for step in ("1k", "20k_every20")
    }


def _simulate(case: str, run: dict[str, np.ndarray], beam: Beam | None = None, **kw):
    t = run["t_s"] - run["t_s"][0]
    path = Trajectory(t, run["x1_front_m"], np.full(t.size, TYRE_SPEED))
    beam = _case_beam(case) if beam is None else beam
    sim = simulate(half_car(TYRE_TRUCK, G), beam, smooth_road(-30.0, 80.0), path, **kw)
    np.testing.assert_allclose(sim.x_axles[:, 1], run["x2_rear_m"], atol=1e-8)
    return sim


@pytest.mark.parametrize("case", list(CASES))
def test_supported_beams_frequencies_match_vbi2d(case):
    got = modal_basis(_case_beam(case)).frequencies_hz[:3]
    np.testing.assert_allclose(got, CASES[case]["hz"], rtol=1e-6)  # acceptance: 1e-4


def test_two_continuous_spans_match_vbi2d(runs):
    """2 x 20 m, rigid supports at 0, 20, 40 m, on VBI-2D's grid and axle positions, vbisi at its
    defaults. Acceptance: displacements and contact forces within 0.1 % of peak, accelerations
    within 1 % RMS of the converged run. Measured against the converged run: displacements
    <= 9.1e-6 of the peak, forces <= 1.3e-7, y_mid (10 m, node 11) 6.3e-6, accelerations
    0.8e-4 .. 4.0e-4 RMS; against the 1 ms run: displacements <= 5.9e-5, accelerations
    0.8e-3 .. 4.7e-3 RMS, which is VBI-2D's own 1 ms Newmark error (its 1 ms run against its
    full 20,000 steps/s record, interpolated: 0.8e-3 .. 5.0e-3 RMS)."""
    fine, coarse = runs["twospan20", "20k_every20"], runs["twospan20", "1k"]
    assert _case_beam("twospan20").midspan == 10.0  # VBI-2D's node 11
    err = _errors(_simulate("twospan20", fine), fine)
    for name in ("zs1", "zs2", "zu1", "zu2"):
        assert err[f"{name}_m"] < 1e-4, (name, err)
        assert err[f"{name}_acc"] < 2e-3, (name, err)
    assert max(err["F1"], err["F2"], err["w_mid"]) < 1e-4, err
    err1 = _errors(_simulate("twospan20", coarse), coarse)
    for name in ("zs1", "zs2", "zu1", "zu2"):
        assert err1[f"{name}_m"] < 2e-4, (name, err1)
        assert err1[f"{name}_acc"] < 1e-2, (name, err1)
    assert max(err1["F1"], err1["F2"], err1["w_mid"]) < 2e-4, err1


def test_elastic_end_bearings_match_vbi2d(runs):
    """30 m on 1e9 N/m bearings at both ends, on VBI-2D's grid and axle positions, with VBI-2D's
    two conventions (docs/method.md, "Supports"):

    - its Rayleigh damping on modes 3 and 4 (:func:`_case_beam`): with vbisi's usual modes 1
      and 2 the mid-span deflection is 4 % of peak off (mode 1 is damped 8 %, not 2 %);
    - no damper impulse at the joints: the deck's ends sit on the bearings (about 0.1 mm under
      the truck), so the road steps where a wheel enters or leaves the deck. VBI-2D's tyre damper
      sees only ``N(x) . y' + x' N'(x) . y`` (its ``B49_Coup_solver.m``), as does vbisi's
      ``road_rate="backward"`` on a smooth road; vbisi's default ``"exact"`` adds the step's
      impulse ``cu * step`` (a different model: against the converged run displacements 1.4 %
      of peak, body accelerations 13-14 % and axles 18-31 % RMS off).

    Measured against the converged run at 1 ms: displacements <= 6.3e-5 of peak, forces
    <= 8.3e-6, y_mid 3.6e-5, body accelerations 0.062-0.072 % and axles 0.21-0.24 % RMS: met (with
    the wheels' steps at the joints put on the samples, as the simulator did before: 6.8e-4,
    2.3e-4, 8.6e-4, 0.59-0.75 % and 3.2-4.3 %). What is left is mostly the reference's own: at
    its 50 us step VBI-2D too switches a wheel at a sample (:func:`test_elastic_end_bearings_at_vbi2d_step`).
    Against VBI-2D's 1 ms run, which is itself 4.1e-4 of peak (displacements), 0.4-0.7 % (body)
    and 4.1-5.2 % RMS (axles) off its converged run: displacements <= 4.6e-4, forces <= 1.9e-4,
    y_mid 8.9e-4, body accelerations 0.48-0.80 %, axles 4.1-5.3 %."""
    fine, coarse = runs["bearings30", "20k_every20"], runs["bearings30", "1k"]
    err = _errors(_simulate("bearings30", fine, road_rate="backward"), fine)
    for name in ("zs1", "zs2", "zu1", "zu2"):
        assert err[f"{name}_m"] < 2e-4, (name, err)
    assert max(err["zs1_acc"], err["zs2_acc"]) < 2e-3, err
    assert max(err["zu1_acc"], err["zu2_acc"]) < 5e-3, err  # acceptance: 1e-2
    assert max(err["F1"], err["F2"], err["w_mid"]) < 1e-4, err
    # the 1 ms run: within its own error (above) of vbisi's
    err1 = _errors(_simulate("bearings30", coarse, road_rate="backward"), coarse)
    for name in ("zs1", "zs2", "zu1", "zu2"):
        assert err1[f"{name}_m"] < 1e-3, (name, err1)
    assert max(err1["zs1_acc"], err1["zs2_acc"]) < 1.5e-2, err1
    assert max(err1["zu1_acc"], err1["zu2_acc"]) < 8e-2, err1
    assert max(err1["F1"], err1["F2"], err1["w_mid"]) < 2e-3, err1
    # the reference's damping is modes 3 and 4's, not modes 1 and 2's
    usual = _errors(
        _simulate("bearings30", coarse, _case_beam("bearings30", (0, 1)), road_rate="backward"), coarse
    )
    assert usual["w_mid"] > 10 * err1["w_mid"], (usual, err1)


@pytest.mark.slow
def test_elastic_end_bearings_at_vbi2d_step(runs, monkeypatch):
    """vbisi at VBI-2D's own step (50 us, 81,668 steps) against its converged run, every 20th
    sample (about 5 s of CPU a run, 25 s on a loaded machine).

    - With the wheels switched onto and off the deck at a sample, as VBI-2D does (the
      simulator's plain path): the same model to rounding. Measured: displacements <= 4.1e-7
      of peak, forces 2.9e-7, y_mid 1.3e-6, accelerations 0.5e-5 .. 1.0e-4 RMS.
    - With the steps at their crossing times (the simulator's default): VBI-2D's own placement
      of the steps on its 50 us samples is what differs (axle accelerations 0.19-0.20 % RMS,
      displacements <= 3.5e-5), while vbisi's 1 ms run is within 0.06-0.10 % RMS (axles) and
      4.3e-5 of peak (displacements) of its 50 us run."""
    from vbisi.model import simulation

    fine = runs["bearings30", "20k_every20"]
    n = fine["t_s"].size
    dt = (fine["t_s"][-1] - fine["t_s"][0]) / (20 * (n - 1))
    t = np.arange(20 * (n - 1) + 1) * dt
    x1 = fine["x1_front_m"][0] + TYRE_SPEED * t
    np.testing.assert_allclose(x1[::20], fine["x1_front_m"], atol=1e-6)
    path = Trajectory(t, x1, np.full(t.size, TYRE_SPEED))

    def every_20th():
        sim = simulate(half_car(TYRE_TRUCK, G), _case_beam("bearings30"), smooth_road(-30.0, 80.0), path,
                       road_rate="backward")  # fmt: skip
        return dataclasses.replace(
            sim, z=sim.z[::20], zdd=sim.zdd[::20], V=sim.V[::20], y_mid=sim.y_mid[::20]
        )

    placed = every_20th()
    err = _errors(placed, fine)
    for name in ("zs1", "zs2", "zu1", "zu2"):
        assert err[f"{name}_m"] < 1e-4, (name, err)
        assert err[f"{name}_acc"] < 5e-3, (name, err)
    assert max(err["F1"], err["F2"], err["w_mid"]) < 1e-4, err
    # vbisi's 1 ms run against its 50 us run, in the columns of a run file
    ref = {"t_s": fine["t_s"], "w_mid_m": np.where(fine["w_mid_m"] != 0, placed.y_mid, 0.0)}
    for i, name in enumerate(("zs1", "zs2", "zu1", "zu2")):
        ref[f"{name}_m"], ref[f"{name}_acc_m_s2"] = placed.z[:, i], placed.zdd[:, i]
    for i in range(2):
        ref[f"F{i + 1}_N"] = np.where(np.isfinite(fine[f"F{i + 1}_N"]), placed.V[:, i], np.nan)
    own = _errors(_simulate("bearings30", fine, road_rate="backward"), ref)
    for name in ("zs1", "zs2", "zu1", "zu2"):
        assert own[f"{name}_m"] < 1e-4, (name, own)
        assert own[f"{name}_acc"] < 2e-3, (name, own)
    assert max(own["F1"], own["F2"], own["w_mid"]) < 1e-5, own
    # VBI-2D's scheme: the wheel switched at a sample
    monkeypatch.setattr(simulation._Joints, "at", classmethod(lambda cls, *args: None))
    err = _errors(every_20th(), fine)
    for name in ("zs1", "zs2", "zu1", "zu2"):
        assert err[f"{name}_m"] < 1e-5, (name, err)
        assert err[f"{name}_acc"] < 1e-3, (name, err)
    assert max(err["F1"], err["F2"], err["w_mid"]) < 1e-5, err
