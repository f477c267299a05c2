"""The simulator against a converged VBI-2D reference on a class A road (issue 27).

Independent truth: VBI-2D runs (tests/data/vbi2d_runs, README "A tyre-damped truck on the 30 m
beam: converged on the class A road") of VBI-2D's shipped tyre-damped two-axle truck on the
paper's 30 m beam over the class A road of ``tyre30_isoA_1k.csv.gz`` at 10, 20, 40 and 80
solver steps per step of that file's 1 ms grid (about 10,000 to 80,000 steps/s), every 10th ..
80th sample kept (the 1 ms grid exactly), and the road itself (VBI-2D's 1 cm knots, linear
between them). Data vbisi did not make.

VBI-2D's damper sees the road's rate as the backward difference of the heights it samples,
``(r(x_k) - r(x_k - v h)) / h`` at its step ``h``. On 1 cm linear segments that is the exact
rate ``r'(x_k) v`` except at the samples with a knot less than ``v h`` behind the wheel, where
it blends two segments' slopes: an O(1) error there at an O(h) share of the samples, so its
sampled axle accelerations converge only as ``h^(1/2)`` in RMS (1.1 % RMS off at 20,000 steps/s) and
cannot be extrapolated sample by sample. Its accelerations and contact forces at a sample
follow from its equation of motion there, where the road's rate enters only through the
tyre dampers (``c_u`` on the axle rows and in the tyre force): putting that rate on the exact
one (:func:`on_exact_rate`) leaves an error that is smooth in ``h``. The runs then converge
at first order, and the two finest are Richardson-extrapolated (:func:`converged`). The correction and the
extrapolation are checked against the independent generator (monolithic FE, HHT-alpha, exact
``r' v`` in the damper; it shares no code with the simulator) at a fine internal step.

Acceptance (issue 27): displacements and contact forces within 0.1 % of their peak,
accelerations within 1 % RMS of the converged reference, mid-span deflection within 0.1 %.
The simulator runs at its defaults (1 ms, ``road_rate="exact"``) on the same 1 cm
piecewise-linear road. Two kinds of sample are conventions and left out (:func:`compared`):
where an axle stands on a knot the rate jumps and its value there is the left segment's in
VBI-2D, the right one's in the simulator (4 samples here: the 1 ms grid meets a knot every
1021 samples, both axles at once); and the start, where VBI-2D's accelerations are zero by
definition and the simulator's vehicle at rest already feels its dampers at the road's rate.
"""

from __future__ import annotations

import numpy as np
import pytest

from _vbi2d_runs import SPEED, TRUCK, G, beam, load_run
from vbisi.model import simulation
from vbisi.model.bridge import modal_basis
from vbisi.model.road import RoadProfile
from vbisi.model.simulation import Trajectory, simulate
from vbisi.model.vehicle import half_car
from vbisi.synth.independent import SpeedProfile, half_car_model, simulate_coupled

RUNS = {
    10: "tyre30_isoA_10k_every10.csv.gz",
    20: "tyre30_isoA_20k_every20.csv.gz",
    40: "tyre30_isoA_40k_every40.csv.gz",
    80: "tyre30_isoA_80k_every80.csv.gz",
}
"""VBI-2D's runs by solver steps per 1 ms step (README)."""
BODY = ("zs1", "zs2")
AXLES = ("zu1", "zu2")
ON_KNOT = 1e-6
"""An axle this close to a knot (m) stands on it: its rate there is a convention."""


def road() -> RoadProfile:
    """VBI-2D's class A road of these runs: its 1 cm knots, linear between them."""
    p = load_run("tyre30_isoA_profile.csv.gz")
    return RoadProfile(p["x_m"], p["h_m"], "linear")


def left_slope(profile: RoadProfile, x: np.ndarray) -> np.ndarray:
    """dr/dx of the segment ending at or containing ``x`` (the limit from behind)."""
    seg = np.clip(np.searchsorted(profile.x, x, side="left") - 1, 0, profile.x.size - 2)
    return (np.diff(profile.elevation) / np.diff(profile.x))[seg]


def on_exact_rate(run: dict[str, np.ndarray], profile: RoadProfile, nsub: int) -> dict[str, np.ndarray]:
    """A VBI-2D run with its sampled road rate put on the exact one.

    VBI-2D's tyre force at a sample has ``c_u (r(x) - r(x - v h)) / h`` (its step ``h = dt /
    nsub``) where the exact rate is ``c_u r'(x) v``; the difference ``delta`` enters that
    sample's axle acceleration as ``delta / m_u`` and its contact force (negative in compression)
    as ``-delta``, and the state only through the step's integration (smooth in ``h``).
    """
    out = dict(run)
    h = (run["t_s"][1] - run["t_s"][0]) / nsub
    for i, (xname, cu, mu) in enumerate(
        (("x1_front_m", TRUCK.cu1, TRUCK.mu1), ("x2_rear_m", TRUCK.cu2, TRUCK.mu2)), start=1
    ):
        x = run[xname]
        sampled = (profile.elevation_at(x) - profile.elevation_at(x - SPEED * h)) / h
        delta = cu * (left_slope(profile, x) * SPEED - sampled)
        out[f"zu{i}_acc_m_s2"] = run[f"zu{i}_acc_m_s2"] + delta / mu
        out[f"F{i}_N"] = run[f"F{i}_N"] - delta
    return out


CHANNELS = (
    *(f"{n}_m" for n in BODY + AXLES),
    *(f"{n}_acc_m_s2" for n in BODY + AXLES),
    "F1_N",
    "F2_N",
    "w_mid_m",
)


def observed_orders(runs: dict[int, dict[str, np.ndarray]]) -> dict[str, float]:
    """Per channel, ``log2`` of the ratio of three successive runs' RMS differences (finite
    samples); ``runs`` holds three runs, each with twice the steps of the one before."""
    a, b, c = (runs[n] for n in sorted(runs))
    out = {}
    for key in CHANNELS:
        d1, d2 = b[key] - a[key], c[key] - b[key]
        ok = np.isfinite(d1) & np.isfinite(d2)
        out[key] = float(np.log2(np.sqrt(np.mean(d1[ok] ** 2) / np.mean(d2[ok] ** 2))))
    return out


def converged(profile: RoadProfile) -> tuple[dict[str, np.ndarray], dict[str, float]]:
    """The first-order Richardson extrapolation of the two finest runs on the exact rate, and
    its estimated error per channel (``|extrapolated - finest|``, the measure of each channel's
    acceptance)."""
    runs = {n: on_exact_rate(load_run(name), profile, n) for n, name in RUNS.items()}
    fine, finer = (runs[n] for n in sorted(runs)[-2:])
    ref = dict(finer)
    for key in CHANNELS:
        ref[key] = 2.0 * finer[key] - fine[key]
    return ref, measure(finer, ref, np.ones(ref["t_s"].size, dtype=bool))


def measure(got: dict[str, np.ndarray], ref: dict[str, np.ndarray], keep: np.ndarray) -> dict[str, float]:
    """Max error / peak of displacements and contact forces, RMS error / RMS of accelerations."""
    err = {}
    for key in CHANNELS:
        r, g = ref[key][keep], got[key][keep]
        on = np.isfinite(r)
        d = g[on] - r[on]
        if "_acc_" in key:
            err[key] = float(np.sqrt(np.mean(d**2) / np.mean(r[on] ** 2)))
        else:
            err[key] = float(np.abs(d).max() / np.abs(r[on]).max())
    return err


def compared(ref: dict[str, np.ndarray], profile: RoadProfile) -> np.ndarray:
    """The samples compared: after the start, and no axle on a knot."""
    keep = np.ones(ref["t_s"].size, dtype=bool)
    # At t = 0 VBI-2D sets the accelerations to zero; the simulator's vehicle at rest already
    # feels its tyre dampers at the road's rate (1.1 m/s^2 on the rear axle here).
    keep[0] = False
    for xname in ("x1_front_m", "x2_rear_m"):
        x = ref[xname]
        j = np.clip(np.searchsorted(profile.x, x), 1, profile.x.size - 1)
        gap = np.minimum(np.abs(x - profile.x[j - 1]), np.abs(profile.x[j] - x))
        keep &= gap > ON_KNOT
    return keep


def named(y_mid, z, zdd, forces) -> dict[str, np.ndarray]:
    """A simulation's mid-span deflection, vehicle displacements and accelerations (body front,
    rear, axle front, rear) and contact forces, under VBI-2D's column names."""
    got = {"w_mid_m": y_mid}
    for i, name in enumerate(BODY + AXLES):
        got[f"{name}_m"] = z[:, i]
        got[f"{name}_acc_m_s2"] = zdd[:, i]
    for i in range(2):
        got[f"F{i + 1}_N"] = forces[:, i]
    return got


def simulator(
    ref: dict[str, np.ndarray], profile: RoadProfile, road_rate: str = "exact"
) -> dict[str, np.ndarray]:
    """vbisi on VBI-2D's time grid and axle positions, its columns named as VBI-2D's."""
    t = ref["t_s"] - ref["t_s"][0]
    path = Trajectory(t, ref["x1_front_m"], np.full(t.size, SPEED))
    sim = simulate(half_car(TRUCK, G), beam(), profile, path, road_rate=road_rate)
    np.testing.assert_allclose(sim.x_axles[:, 1], ref["x2_rear_m"], atol=1e-8)
    return named(sim.y_mid, sim.z, sim.zdd, sim.V)


def independent(ref: dict[str, np.ndarray], profile, substeps: int) -> dict[str, np.ndarray]:
    """The independent generator on the reference's time grid, its columns named as VBI-2D's."""
    n = ref["t_s"].size
    dt = (ref["t_s"][-1] - ref["t_s"][0]) / (n - 1)
    path = SpeedProfile(float(ref["x1_front_m"][0]), SPEED, (), x_end=40.0)
    res = simulate_coupled(half_car_model(TRUCK, G), beam(), profile, path, n, dt, substeps=substeps)
    return named(res.y_mid, res.z, res.zdd, res.contact_force)


def within_acceptance(err: dict[str, float]) -> bool:
    """Issue 27's thresholds: 1 % RMS for accelerations, 0.1 % of peak otherwise."""
    return all(v < (1e-2 if "_acc_" in k else 1e-3) for k, v in err.items())


def within_tenth(err: dict[str, float]) -> bool:
    """A tenth of issue 27's thresholds for the accelerations, the contact forces and the
    mid-span deflection (1e-3 RMS, 1e-4 of peak); the vehicle's displacements at the issue's."""
    return all(
        v < (1e-3 if "_acc_" in k else 1e-4 if k in ("F1_N", "F2_N", "w_mid_m") else 1e-3)
        for k, v in err.items()
    )


@pytest.fixture(scope="module")
def reference():
    profile = road()
    ref, estimate = converged(profile)
    return profile, ref, estimate


def test_fine_runs_converge_at_first_order_on_the_exact_rate():
    """On the exact rate every channel converges at first order (measured: orders 0.99-1.03
    over 10k-20k-40k and 20k-40k-80k); as VBI-2D wrote them the axle accelerations converge at
    order 1/2 (0.44-0.74)."""
    profile = road()
    raw = {n: load_run(name) for n, name in RUNS.items()}
    exact = {n: on_exact_rate(run, profile, n) for n, run in raw.items()}
    ns = sorted(RUNS)
    for triple in (ns[:3], ns[1:]):
        p_exact = observed_orders({n: exact[n] for n in triple})
        p_raw = observed_orders({n: raw[n] for n in triple})
        for key in CHANNELS:
            assert 0.9 < p_exact[key] < 1.1, (triple, key, p_exact)
        for name in AXLES:
            assert p_raw[f"{name}_acc_m_s2"] < 0.8, (triple, p_raw)


def test_extrapolation_predicts_the_finest_run():
    """Held out: extrapolated from the 20k and 40k runs alone, the reference puts the 80k run
    at half the 40k run's distance, as a first-order error must be (measured: equal to two
    digits in every channel, e.g. axle accelerations 1.3e-4 RMS)."""
    profile = road()
    runs = {n: on_exact_rate(load_run(RUNS[n]), profile, n) for n in (20, 40, 80)}
    ref = {**runs[40], **{k: 2.0 * runs[40][k] - runs[20][k] for k in CHANNELS}}
    every = np.ones(ref["t_s"].size, dtype=bool)
    far, near = measure(runs[40], ref, every), measure(runs[80], ref, every)
    for key in CHANNELS:
        assert near[key] == pytest.approx(far[key] / 2, rel=0.1), (key, near, far)


def test_reference_is_converged(reference):
    """The finest run's first-order error estimate (its distance to the extrapolation) is a
    tenth of the acceptance or less (measured: accelerations 0.5e-4 .. 1.3e-4 RMS, the rest
    <= 1.7e-5 of peak); the extrapolation's remainder is far smaller (the extrapolations from
    20k-40k and 40k-80k differ by <= 2.6e-6 RMS; the slow test below)."""
    _, _, estimate = reference
    for key, value in estimate.items():
        assert value < (1e-3 if "_acc_" in key else 1e-4), (key, estimate)


def test_simulator_matches_converged_vbi2d_on_class_a_road(reference):
    """Measured at 1 ms: accelerations 2.0e-4 .. 4.9e-4 RMS (axles 4.6e-4, 4.9e-4), vehicle
    displacements <= 1.0e-4 of peak, contact forces 1.6e-5, mid-span deflection 3.3e-5."""
    profile, ref, _ = reference
    err = measure(simulator(ref, profile), ref, compared(ref, profile))
    assert within_acceptance(err), err
    assert within_tenth(err), err


class _NoConvective:
    """A modal basis with ``N'(x)`` zeroed: the tyre dampers then see ``N(x) . y'`` only."""

    def __init__(self, modes):
        self._modes = modes

    def __getattr__(self, name):
        return getattr(self._modes, name)

    def at(self, x, derivative=False):
        if not derivative:
            return self._modes.at(x)
        phi, dphi = self._modes.at(x, derivative=True)
        return phi, np.zeros_like(dphi)


def test_wrong_rate_models_fail(reference, monkeypatch):
    """VBI-2D's own convention (backward difference at 1 ms) fails the acceptance (measured:
    axle accelerations 5.6 % and 5.4 % RMS, contact forces 5.7e-3 of peak). A damper without
    the bridge's convective term ``v N'(x) . y`` is inside it on this road, where the road's
    rate dominates (axles 0.37 % RMS, contact forces 1.7e-4, mid-span 1.1e-4; on the smooth
    road 120 %, tests/test_vbi2d_tyre.py), and fails the tenth the simulator meets."""
    profile, ref, _ = reference
    keep = compared(ref, profile)
    assert not within_acceptance(measure(simulator(ref, profile, "backward"), ref, keep))
    monkeypatch.setattr(simulation, "modal_basis", lambda beam: _NoConvective(modal_basis(beam)))
    err = measure(simulator(ref, profile), ref, keep)
    assert not within_tenth(err), err
    assert min(err[f"{n}_acc_m_s2"] for n in AXLES) > 2e-3, err


@pytest.mark.slow
def test_reference_agrees_with_the_independent_generator(reference):
    """The second route: the independent generator (no code shared with VBI-2D or the
    simulator) at 640 internal steps per 1 ms step, whose own step error is below 2e-6 (against
    1280). Measured: accelerations 1.6e-6 .. 2.9e-6 RMS, displacements <= 1.1e-6 of peak,
    contact forces 2.2e-7, mid-span deflection 9.7e-8."""
    profile, ref, _ = reference
    err = measure(independent(ref, profile, 640), ref, compared(ref, profile))
    for key, value in err.items():
        assert value < (1e-4 if "_acc_" in key else 1e-5), (key, err)
