"""`max_evaluations` is one budget for every stage of an identification (issue: a user's cap of
100 took 794 evaluations on a crossing with a free along-track offset)."""

from __future__ import annotations

import json

from vbisi.cli.commands import main

N_PARAMS = 19  # the paper's case (9 vehicle, 10 bridge parameters): a Jacobian costs n + 1


def test_the_cap_holds_across_the_nuisance_fits(tmp_path):
    assert main(["simulate", "--preset", "paper", "--out", str(tmp_path / "sim"), "--quiet"]) == 0
    config = tmp_path / "sim" / "identification.toml"
    text = config.read_text()
    assert "\n[nuisance]" in text and '\noffset = "auto"' in text
    config.write_text(text.replace('\noffset = "auto"', '\noffset = "free"\noffset_sigma = 0.3', 1))
    cap = 100
    out = tmp_path / "id"
    argv = ["identify", str(tmp_path / "sim" / "run.csv"), "--config", str(config), "--out", str(out)]
    assert main([*argv, "--max-evaluations", str(cap), "--quiet"]) == 0
    doc = json.loads((out / "result.json").read_text())
    assert "offset_m" in doc["nuisance"]
    # the strategy's fit and the nuisance stage each overshoot by at most two Jacobians
    assert doc["evaluations"] <= cap + 2 * 2 * (N_PARAMS + 1)
