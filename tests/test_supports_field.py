"""A field-like session on a two-span continuous bridge (issue 27, identification on supports).

Independent truth: the robustness grid's generator (:mod:`vbisi.synth.independent`, its own
full-FE assembly on the continuous beam, not vbisi's simulator) makes one raw session of the
``all`` set (tilted tri-axial sensors, noise and bias, 10 Hz GPS with bias, random walk and
latency, engine lines, a variable speed) of the grid's stiff truck on ``2x20m`` (two continuous
20 m spans, f1 = 6.0 Hz = one span's simply supported f1); ``vbisi.field.preprocess`` and the
default identification read it the way a user's session would go, the supports given as
``[known] supports``. The promise checked is the one docs/robustness.md calibrates: the 95 %
interval of f1 holds the truth. It must also exclude the f1 of the same beam taken as one
simply supported 40 m span (1.5 Hz) and the continuous beam's f2 (9.4 Hz): an interval that
held the truth only by being uninformative, or a model that lost the middle support, fails.
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from vbisi.experiments import robustness as R
from vbisi.model.bridge import modal_basis, natural_frequencies
from vbisi.model.params import Beam, pack


def test_support_bridges_stay_out_of_the_default_grid():
    grid = R.sessions()
    assert len(grid) == 48 and {s.bridge for s in grid} == set(R.BRIDGES)
    assert not set(R.SUPPORT_BRIDGES) & set(R.BRIDGES)
    chosen = R.sessions(bridges=["2x20m", "L30-3.05Hz"], vehicles=["van"])
    assert [s.name for s in chosen] == [f"van-{b}-{st}" for b in ("2x20m", "L30-3.05Hz") for st in R.SETS]
    # a default bridge chosen by name keeps its road (seed) of the default grid
    default = {s.name: s.seed for s in grid}
    assert all(default[s.name] == s.seed for s in chosen if s.bridge == "L30-3.05Hz")
    with pytest.raises(ValueError, match="unknown bridge"):
        R.sessions(bridges=["L99"])


@pytest.mark.parametrize("name", list(R.SUPPORT_BRIDGES))
def test_support_bridges_damping_and_f1(name):
    """Rayleigh 2 % on modes 1 and 2 of the supported beam (zeta = alpha / 2w + beta w / 2);
    2 x 20 m: f1 = one 20 m span's simply supported f1 (closed form), f2 / f1 = 1.5625."""
    beam = R.bridge(name)
    w = np.sqrt(modal_basis(beam).w2[:3])
    zeta = beam.alpha / (2 * w) + beam.beta * w / 2
    np.testing.assert_allclose(zeta[:2], 0.02, rtol=1e-12)
    assert zeta[2] > 0.02
    if name == "2x20m":
        f_span = math.pi / (2 * 20.0**2) * math.sqrt(beam.EI[0] / beam.rhoA)
        f = w / (2 * np.pi)
        np.testing.assert_allclose(f[0], f_span, rtol=5e-4)  # 4 elements a span: 2.6e-4
        np.testing.assert_allclose(f[1] / f[0], (3.9266 / math.pi) ** 2, rtol=1e-3)


@pytest.mark.parametrize(
    "beam",
    [
        R.bridge("2x20m"),
        R.bridge("L30-bearings"),
        Beam(
            40.0,
            8,
            2.8e10,
            1.2e4,
            0.9,
            4e-4,
            supports=[0, 20, 40],
            support_stiffness=[math.inf, 5e8, math.inf],
        ),
    ],
    ids=["2x20m", "L30-bearings", "rigid-and-elastic"],
)
def test_grid_config_carries_the_supports_as_knowns(beam):
    """The grid's identification config (TOML text, as a user's file) holds the bridge's
    supports and bearings (``inf``: rigid), so the objective's f1 at the truth is the
    supported beam's."""
    vehicle = R.VEHICLES["stiff"]
    known = R._config(vehicle, beam, pack(vehicle, beam), None).known
    assert known.support_positions == beam.support_positions
    assert known.support_stiffness == beam.support_stiffness
    truth = R.true_quantities(pack(vehicle, beam), [f"p{i}" for i in range(beam.n_elements + 12)], known)
    np.testing.assert_allclose(truth["f1_hz"], natural_frequencies(beam, 1)[0], rtol=1e-9)


def test_calibration_table_pools_rows():
    rows = [
        {"bridge": "2x20m", "set": st, "f1_err": e, "median_param_err": 0.1, "identify_s": 1.0,
         "f1_covered": c, "f1_determined": d, "n_determined": 2, "n_determined_covered": nc,
         "coverage": cov}
        for st, e, c, d, nc, cov in (("gps", 0.02, True, True, 2, 0.9), ("all", -0.04, False, True, 1, 0.8),
                                     ("exact", 0.0, True, True, 2, 1.0))
    ]  # fmt: skip
    table = R.calibration_table(rows)
    assert "| 2x20m | field-like | 2 | 3.00 | 50 | 85 | 4 (75.0) | 2 (50) | 0 |" in table
    assert "| 2x20m | exact | 1 | 0.00 | 100 | 100 | 2 (100.0) | 1 (100) | 0 |" in table
    assert "| 2x20m | all four | 3 | 2.00 | 67 | 90 | 6 (83.3) | 3 (67) | 0 |" in table
    assert "| noise |" not in table


@pytest.mark.slow
def test_field_like_session_on_two_continuous_spans_holds_f1(tmp_path):
    """Measured: f1 true 5.9986 Hz, estimate 6.141 Hz (+2.4 %); f2 9.37 Hz. The robust strategy's
    far upper start (``screen-upper-far``) finds a second optimum at f1 7.98 Hz, 2.52 above the
    best in MAP cost (within ``MODE_COST``), so the 95 % interval joins it: [5.837, 8.400] Hz,
    f1 not determined (prior share 0.26); before that start existed, [5.837, 6.462] Hz
    "determined" (share 0.02), one optimum unseen. The interval must still hold the truth and
    stay between the one-span f1 and the continuous beam's f2. About 30-60 s (generation,
    preprocessing and identification)."""
    cell = next(s for s in R.sessions(bridges=["2x20m"], vehicles=["stiff"]) if s.set == "all")
    row = R.identify_session(cell, tmp_path)
    assert "error" not in row, row.get("error")
    truth = json.loads((tmp_path / cell.name / "truth.json").read_text())
    f1_true = truth["bridge_frequencies_hz"][0]  # the generator's own fine-mesh FE
    beam = R.bridge("2x20m")
    assert beam.supports == (0.0, 20.0, 40.0)
    one_span = Beam(beam.length, beam.n_elements, beam.EI, beam.rhoA)
    f_one_span = natural_frequencies(one_span, 1)[0]
    f2 = truth["bridge_frequencies_hz"][1]
    assert row["f1_true"] == pytest.approx(f1_true)
    lo, hi = row["f1_ci_lo"], row["f1_ci_hi"]
    assert lo <= f1_true <= hi, (lo, f1_true, hi)
    assert hi < f2, "the interval reaches the continuous beam's second mode"
    assert lo > 2 * f_one_span, "the interval reaches the simply supported 40 m span's f1"
