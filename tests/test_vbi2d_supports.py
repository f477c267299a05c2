"""vbisi's simulator against VBI-2D on a continuous beam with an elastic middle bearing (issue 27).

Peer data (tests/data/vbi2d_runs/README.md, "Supports"): VBI-2D run unmodified in GNU Octave, a
2 x 25 m continuous beam, rigid end supports and a 5e8 N/m bearing at the middle support, a
tyre-damped two-axle truck at 10 m/s on a smooth road, VBI-2D's 1000 steps/s. Nothing here comes
from vbisi. Acceptance (issue 27): bridge frequencies within 0.01 %, displacements and contact
forces within 0.1 % of peak, accelerations within 1 % RMS.
"""

from __future__ import annotations

import csv
import gzip
from pathlib import Path

import numpy as np
import pytest

from vbisi.model.bridge import modal_basis
from vbisi.model.params import Beam, HalfCar
from vbisi.model.road import smooth_road
from vbisi.model.simulation import Trajectory, simulate
from vbisi.model.vehicle import half_car

DATA = Path(__file__).parent / "data" / "vbi2d_runs"
G = 9.81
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
    plain = Beam(50.0, 40, 4.0e10, 2.0e4, **SUPPORTS)
    w1, w2 = np.sqrt(modal_basis(plain).w2[:2])
    return Beam(50.0, 40, 4.0e10, 2.0e4, 2 * 0.02 * w1 * w2 / (w1 + w2), 2 * 0.02 / (w1 + w2), **SUPPORTS)


@pytest.fixture(scope="module")
def run() -> dict[str, np.ndarray]:
    with gzip.open(DATA / "twospan_smooth_1k.csv.gz", "rt") as fh:
        rows = list(csv.reader(fh))
    data = np.array(rows[1:], dtype=float)
    return {key: data[:, j] for j, key in enumerate(rows[0])}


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
    for i, name in enumerate(("zs1", "zs2", "zu1", "zu2")):
        ref = run[f"{name}_m"]
        assert np.abs(sim.z[:, i] - ref).max() < 1e-4 * np.abs(ref).max(), name
        ref = run[f"{name}_acc_m_s2"]
        assert np.sqrt(np.mean((sim.zdd[:, i] - ref) ** 2) / np.mean(ref**2)) < 1e-2, name
    for i in range(2):
        ref = run[f"F{i + 1}_N"]
        on = np.isfinite(ref)
        assert np.abs(sim.V[on, i] - ref[on]).max() < 1e-5 * np.abs(ref[on]).max()
    assert _beam().midspan == 12.5  # VBI-2D's node 11
    on = run["w_mid_m"] != 0  # zero before the first axle enters
    err = np.abs(sim.y_mid - run["w_mid_m"])[on].max()
    assert err < 1e-4 * np.abs(run["w_mid_m"]).max()
