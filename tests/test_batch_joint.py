"""``vbisi batch --joint`` with field-like runs: per-crossing nuisances and the fit check (issue 11).

Three small simulated crossings, each in its own folder beside a ``run.json`` sidecar as
``vbisi preprocess`` writes one (its noise levels at the record's rate and a GPS position
sigma), so that ``[nuisance] offset = "auto"`` frees an along-track offset per crossing and
``noise_rms = "auto"`` takes each sidecar's levels. The joint result.json must carry one offset
per crossing (value, std, 95 % interval) and ``fit_quality``; joint.json each run's offset; each
crossing's noise model its own sidecar's levels. (Field names only: the accuracy of the joint
offsets is tested against the independent generator in tests/test_joint_offsets.py.)
"""

from __future__ import annotations

import json

import pytest

from conftest import small_scenario_text
from vbisi.cli.commands import main
from vbisi.io.config import load_scenario
from vbisi.io.templates import identification_template

CHANNELS = ("acc_s1", "acc_s2", "acc_u1", "acc_u2")


@pytest.fixture(scope="module")
def field_runs(tmp_path_factory):
    root = tmp_path_factory.mktemp("batchjoint")
    paths, levels = [], []
    for i in range(3):
        d = root / f"crossing_{i:02d}"
        d.mkdir()
        text = small_scenario_text().replace("noise_rms = 0.0", "noise_rms = 0.01")
        (d / "scenario.toml").write_text(text.replace("noise_seed = 0", f"noise_seed = {i + 1}"))
        assert main(["simulate", str(d / "scenario.toml"), "--out", str(d), "--quiet"]) == 0
        path = (d / "run.csv").rename(d / f"c{i}.csv")  # distinct stems; run.json beside each
        lv = [0.01 * (1 + 0.1 * i)] * 4
        sidecar = {
            "record_rate_hz": 500.0,
            "noise_rms": {ch: {"value": v, "sensor_rate_hz": 500.0, "record_rate_value": v}
                          for ch, v in zip(CHANNELS, lv, strict=True)},
            "position_sigma_m": 0.2 + 0.05 * i,
        }  # fmt: skip
        (d / "run.json").write_text(json.dumps(sidecar))
        paths.append(path)
        levels.append(lv)
    sc = load_scenario(root / "crossing_00" / "scenario.toml")
    text = identification_template(sc.vehicle, sc.beam, prior_factor=1.1)
    (root / "id.toml").write_text(text.replace("max_evaluations = 20000", "max_evaluations = 100"))
    return root, paths, levels


@pytest.mark.slow
def test_batch_joint_carries_each_crossings_offset_and_the_fit_check(field_runs):
    root, paths, levels = field_runs
    out = root / "out"
    argv = ["batch", *map(str, paths), "--config", str(root / "id.toml"), "--out", str(out)]
    assert main([*argv, "--joint", "--workers", "1", "--quiet"]) == 0
    doc = json.loads((out / "joint" / "result.json").read_text())
    info = json.loads((out / "joint" / "joint.json").read_text())
    assert set(doc["nuisance"]) == {"offset_m[0]", "offset_m[1]", "offset_m[2]"}
    for i in range(3):
        off = doc["nuisance"][f"offset_m[{i}]"]
        assert off["std"] > 0 and off["ci95"][0] < off["value"] < off["ci95"][1]
        # under its own crossing's prior sigma: the interval is at most the prior's
        assert off["std"] <= (0.2 + 0.05 * i) * (1 + 1e-9)
        assert info["runs"][i]["nuisance"]["offset_m"] == off
    assert doc["fit_quality"] is not None
    assert info["fit_quality"] == doc["fit_quality"]
    assert [r["noise_rms"] for r in doc["noise_model"]["runs"]] == levels
    # each single run's result has its own offset too, as the joint one does per crossing
    single = json.loads((out / "c1" / "result.json").read_text())
    assert set(single["nuisance"]) == {"offset_m"}
    assert set(single) <= set(doc)
