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

import pytest

from vbisi.experiments import robustness as R
from vbisi.model.bridge import natural_frequencies
from vbisi.model.params import Beam


@pytest.mark.slow
def test_field_like_session_on_two_continuous_spans_holds_f1(tmp_path):
    """Measured: f1 true 5.9986 Hz, estimate 6.141 Hz (+2.4 %), 95 % interval [5.837, 6.462]
    Hz, determined (prior share 0.02); f2 9.37 Hz. About 30-60 s (generation, preprocessing and
    identification)."""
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
    assert hi < 0.5 * (f1_true + f2), "the interval reaches the continuous beam's second mode"
    assert lo > 2 * f_one_span, "the interval reaches the simply supported 40 m span's f1"
