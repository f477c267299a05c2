"""``vbisi preprocess`` writes each crossing's noise levels and GPS error; ``identify`` uses them.

The raw session is synthesised with known white noise per sensor axis (vbisi.synth.raw, at
200/250/500/500 Hz, an engine line at 13 Hz while standing too): the sidecar must give those
levels at each sensor's own rate (an independent truth: the synthesis' injected noise).
"""

from __future__ import annotations

import json
import math
import tomllib

import numpy as np
import pytest

from vbisi.app.workflows import identify_runs, read_measurement, read_sidecar, simulate_scenario
from vbisi.errors import InputError
from vbisi.field import preprocess
from vbisi.io.config import parse_identification, parse_scenario
from vbisi.io.presets import preset_text
from vbisi.io.sessions import write_preprocess
from vbisi.synth.raw import synthesize_raw

NOISE = (0.02, 0.03, 0.05, 0.06)


@pytest.fixture(scope="module")
def preprocessed(tmp_path_factory):
    crossing = simulate_scenario(parse_scenario(tomllib.loads(preset_text("paper"))))
    session = synthesize_raw(crossing, np.random.default_rng(11), noise_rms=NOISE)
    out = tmp_path_factory.mktemp("pre")
    write_preprocess(out, preprocess(session), session)
    return out, crossing


def test_sidecar_holds_each_sensors_noise_at_its_own_rate(preprocessed):
    out, _ = preprocessed
    doc = json.loads((out / "crossing_01" / "run.json").read_text())
    rates = (200.0, 250.0, 500.0, 500.0)
    for ch, sigma, rate in zip(("acc_s1", "acc_s2", "acc_u1", "acc_u2"), NOISE, rates, strict=True):
        n = doc["noise_rms"][ch]
        assert n["sensor_rate_hz"] == pytest.approx(rate)
        assert n["value"] == pytest.approx(sigma, rel=0.15)
        assert n["record_rate_value"] == pytest.approx(n["value"] * math.sqrt(1000.0 / rate), rel=1e-9)
    assert doc["record_rate_hz"] == pytest.approx(1000.0)
    # 10 Hz fixes with 1.5 m error over a ~6 s cut: the mean's standard error is below the floor.
    assert doc["gps_fix_sigma_m"] == pytest.approx(1.5, rel=0.3)
    assert doc["position_sigma_m"] >= 0.25 and doc["gps_fixes"] > 30
    # the GPS latency preprocessing measured (summary.json) and what is left of it
    lat = json.loads((out / "summary.json").read_text())["gps"]["latency"]
    assert doc["latency_s"] == lat["s"] and doc["latency_applied"] == lat.get("applied", False)
    if lat.get("estimated"):
        expect = lat["sigma_s"] if lat["applied"] else math.hypot(lat["sigma_s"], lat["measured_s"])
        assert doc["latency_sigma_s"] == pytest.approx(max(expect, 0.03))
    assert 1e-3 <= doc["speed_scale_sigma"] < 0.05


def test_identify_auto_takes_the_sidecar_noise(preprocessed):
    out, crossing = preprocessed
    m = read_measurement(out / "crossing_01" / "run.csv")
    side = read_sidecar(m)
    assert side is not None
    sc = crossing.scenario
    from vbisi.io.templates import identification_template

    cfg = parse_identification(tomllib.loads(identification_template(sc.vehicle, sc.beam)))
    cfg.method["max_evaluations"] = 300
    cfg.method["optimizer"] = "least-squares"
    cfg.nuisance["latency"] = "auto"
    r = identify_runs(m, cfg)
    expect = [side["noise_rms"][c]["record_rate_value"] for c in ("acc_s1", "acc_s2", "acc_u1", "acc_u2")]
    assert r.extra["noise"]["noise_rms"] == pytest.approx(expect, rel=1e-12)
    # engine_lines = "auto" (the template's default): the lines preprocessing subtracted
    assert r.extra["noise"]["engine_lines_hz"] == side["engine_lines_hz"] != []
    # offset = "auto" (the template's default): GPS positions, so the offset is estimated.
    off = r.extra["nuisance"]["offset_m"]
    assert not off.get("fixed") and off["std"] > 0
    # latency = "auto": free (with the sidecar's prior) when preprocessing measured it
    if "latency_sigma_s" in side:
        lat = r.extra["nuisance"]["latency_s"]
        assert lat["std"] > 0 and "offset_m" in lat["correlation"]
    else:
        assert "latency_s" not in r.extra["nuisance"]


def test_auto_offset_is_fixed_for_a_run_without_gps_sidecar(preprocessed, tmp_path):
    import shutil

    out, crossing = preprocessed
    shutil.copy(out / "crossing_01" / "run.csv", tmp_path / "run.csv")
    m = read_measurement(tmp_path / "run.csv")
    assert read_sidecar(m) is None
    sc = crossing.scenario
    from vbisi.io.templates import identification_template

    cfg = parse_identification(tomllib.loads(identification_template(sc.vehicle, sc.beam)))
    assert cfg.nuisance["offset"] == "auto"
    cfg.method["max_evaluations"] = 300
    cfg.method["optimizer"] = "least-squares"
    r = identify_runs(m, cfg)
    assert r.extra.get("nuisance") is None  # fixed at 0: nothing to report


def test_sidecar_lists_the_engine_lines_whose_residue_identify_removes(preprocessed, tmp_path):
    """run.json names the lines preprocessing subtracted (summary.json's, the synthesis' 13 Hz
    one among them); ``[method] engine_lines = "auto"`` gives the objective those, false none, a
    list its own; a sidecar whose list is not one of frequencies is bad input naming it."""
    import shutil

    from vbisi.app.workflows import make_objective
    from vbisi.io.templates import identification_template

    out, crossing = preprocessed
    doc = json.loads((out / "crossing_01" / "run.json").read_text())
    lines = json.loads((out / "summary.json").read_text())["engine_lines"]
    assert doc["engine_lines_hz"] == [line["hz"] for line in lines]
    assert any(abs(f - 13.0) < 0.01 for f in doc["engine_lines_hz"])
    m = read_measurement(out / "crossing_01" / "run.csv")
    sc = crossing.scenario
    cfg = parse_identification(tomllib.loads(identification_template(sc.vehicle, sc.beam)))
    assert cfg.method["engine_lines"] == "auto"
    assert make_objective(m, cfg).lines_hz == tuple(doc["engine_lines_hz"])
    cfg.method["engine_lines"] = False
    assert make_objective(m, cfg).lines_hz == ()
    cfg.method["engine_lines"] = [12.5]
    assert make_objective(m, cfg).lines_hz == (12.5,)
    cfg.method["engine_lines"] = "auto"
    shutil.copy(out / "crossing_01" / "run.csv", tmp_path / "run.csv")
    (tmp_path / "run.json").write_text(json.dumps({**doc, "engine_lines_hz": "13 Hz"}))
    with pytest.raises(InputError) as err:
        make_objective(read_measurement(tmp_path / "run.csv"), cfg)
    assert err.value.field == "engine_lines_hz" and "run.json" in str(err.value)
