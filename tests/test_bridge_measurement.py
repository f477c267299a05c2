"""``[bridge_measurement]``: a measured first bridge frequency as a likelihood term of identification."""

from __future__ import annotations

import json

import numpy as np
import pytest

from vbisi.errors import InputError
from vbisi.experiments.sweep import PRIOR_SIGMA
from vbisi.inverse.identify import identify
from vbisi.inverse.objective import Measurement, Objective
from vbisi.io.config import parse_identification
from vbisi.model.bridge import natural_frequencies


def _field_like(case, seed):
    """5 % noise on every channel and a prior off by up to 20 % (a field-like crossing)."""
    rng = np.random.default_rng(seed)
    res = case.crossing.result
    std = 0.05 * res.zdd.std(axis=0)
    acc = res.zdd + rng.standard_normal(res.zdd.shape) * std
    prior = case.truth * rng.uniform(0.8, 1.2, case.truth.size)
    return Measurement(res.t, res.x_axles, acc), prior, std, rng


@pytest.mark.parametrize("optimizer", ["least-squares", "nelder-mead"])
def test_measured_frequency_pulls_f1_to_within_half_a_percent(paper_case, optimizer):
    c = paper_case
    f1 = float(natural_frequencies(c.crossing.scenario.beam, 1)[0])
    meas, prior, std, _ = _field_like(c, 21)
    # a prior whose bridge is 15 % too stiff: f1 about 7 % high
    prior = prior.copy()
    prior[12:] = c.truth[12:] * 1.15
    obj = Objective(meas, c.known, highpass_hz=2.0, lowpass_per_m=3.0)
    f_meas = (f1 * 1.001, 0.002 * f1)  # a measurement 0.1 % off, with its 0.2 % standard error
    budget = 4000 if optimizer == "least-squares" else 1500
    kw = dict(optimizer=optimizer, rng=1, prior_sigma=PRIOR_SIGMA, noise_rms=std, max_evaluations=budget)
    with_f = identify(obj, prior, frequency_measurement=f_meas, **kw)
    f_with = with_f.frequencies_hz[0]
    assert f_with == pytest.approx(f1, rel=0.005)
    bm = with_f.extra["bridge_measurement"]
    assert bm["measured_f1_hz"] == f_meas[0] and bm["identified_f1_hz"] == pytest.approx(f_with)
    assert abs(bm["residual"]) < 3
    # result.json and the report show both side by side
    from vbisi.app.workflows import result_document
    from vbisi.present.report import _bridge_measurement

    doc = json.loads(json.dumps(result_document(with_f)))
    side = doc["bridge_measurement"]
    assert side["measured_f1_hz"] == f_meas[0] and side["identified_f1_hz"] == pytest.approx(f_with)
    lo, hi = side["identified_ci95_hz"]
    assert lo < f_with < hi
    html = _bridge_measurement(doc)
    assert "Measured on the bridge" in html and f"{f_meas[0]:.4g}" in html
    if optimizer == "least-squares":
        without = identify(obj, prior, **kw)
        # the measurement can only help: closer to the truth and a narrower f1 interval
        assert abs(f_with / f1 - 1) <= abs(without.frequencies_hz[0] / f1 - 1) + 1e-4
        assert with_f.uncertainty["f1_hz"]["std_log"] < without.uncertainty["f1_hz"]["std_log"]
        assert with_f.uncertainty["f1_hz"]["std_log"] <= f_meas[1] / f_meas[0] * 1.01


def test_measured_frequency_needs_a_noise_level(paper_case):
    c = paper_case
    obj = Objective(c.measurement, c.known)
    with pytest.raises(InputError, match="noise") as e:
        identify(obj, c.truth, noise_rms=None, frequency_measurement=(3.0, 0.01), max_evaluations=10)
    assert e.value.field == "bridge_measurement"
    with pytest.raises(InputError, match="std_hz > 0"):
        identify(obj, c.truth, frequency_measurement=(3.0, 0.0), max_evaluations=10)


def _id_doc(**extra):
    doc = {
        "known": {"M": 13700.0, "D": 4.85, "length": 30.0, "elements": 2},
        "prior": {
            **dict.fromkeys(("cs1", "cs2", "ks1", "ks2", "ku1", "ku2"), 1e5),
            "d1": 2.0,
            "mu1": 300.0,
            "mu2": 300.0,
            "rhoA": 18000.0,
            "alpha": 0.1,
            "beta": 1e-4,
            "EI": 3e10,
        },
    }
    doc.update(extra)
    return doc


def test_config_table_values_and_file(tmp_path):
    cfg = parse_identification(_id_doc(bridge_measurement={"f1_hz": 3.05, "std_hz": 0.01}), "id.toml")
    assert cfg.bridge_measurement == {"f1_hz": 3.05, "std_hz": 0.01, "file": None}
    assert cfg.to_dict()["bridge_measurement"]["f1_hz"] == 3.05
    (tmp_path / "bridge_frequency.json").write_text(json.dumps({"f1_hz": 18.6, "std_hz": 0.02}))
    src = str(tmp_path / "id.toml")
    cfg = parse_identification(_id_doc(bridge_measurement={"file": "bridge_frequency.json"}), src)
    assert cfg.bridge_measurement["f1_hz"] == 18.6 and cfg.bridge_measurement["std_hz"] == 0.02
    assert parse_identification(_id_doc(), "id.toml").bridge_measurement is None
    # a preprocessed session's summary.json holds it under bridge_frequency
    (tmp_path / "summary.json").write_text(json.dumps({"bridge_frequency": {"f1_hz": 3.1, "std_hz": 0.003}}))
    cfg = parse_identification(_id_doc(bridge_measurement={"file": "summary.json"}), src)
    assert cfg.bridge_measurement["f1_hz"] == 3.1


@pytest.mark.parametrize(
    ("table", "fragment"),
    [
        ({"f1_hz": 3.0}, "needs f1_hz and std_hz"),
        ({"f1_hz": 3.0, "std_hz": -1.0}, "std_hz"),
        ({"f1_hz": 3.0, "std_hz": 0.1, "extra": 1}, "extra"),
        ({"file": "missing.json"}, "file not found"),
        ({"file": "bad.json"}, "f1_hz"),
        ({"file": "bad.json", "f1_hz": 3.0}, "either file"),
    ],
)
def test_config_table_bad_input(tmp_path, table, fragment):
    (tmp_path / "bad.json").write_text(json.dumps({"f1_hz": None, "std_hz": 0.1}))
    with pytest.raises(InputError) as e:
        parse_identification(_id_doc(bridge_measurement=table), str(tmp_path / "id.toml"))
    assert fragment in str(e.value)


def test_identification_file_wires_the_measurement(paper_case, tmp_path):
    """identification file -> identify_runs -> result.json, as `vbisi identify` does."""
    import tomllib

    from vbisi.app.workflows import identify_runs, write_identification
    from vbisi.io.templates import identification_template

    c = paper_case
    sc = c.crossing.scenario
    f1 = float(natural_frequencies(sc.beam, 1)[0])
    (tmp_path / "bf.json").write_text(json.dumps({"f1_hz": f1, "std_hz": 0.002 * f1}))
    text = identification_template(sc.vehicle, sc.beam, prior_factor=1.1)
    text += '\n[bridge_measurement]\nfile = "bf.json"\n'
    data = tomllib.loads(text)
    data["method"]["max_evaluations"] = 400
    data["method"]["noise_rms"] = [1e-3] * 4
    cfg = parse_identification(data, str(tmp_path / "id.toml"))
    meas, *_ = _field_like(c, 3)
    result = identify_runs(meas, cfg)
    assert result.extra["bridge_measurement"]["measured_f1_hz"] == pytest.approx(f1)
    write_identification(tmp_path, result, cfg, "run.csv")
    doc = json.loads((tmp_path / "result.json").read_text())
    assert doc["bridge_measurement"]["identified_f1_hz"] == pytest.approx(result.frequencies_hz[0])
    assert doc["config"]["bridge_measurement"]["file"].endswith("bf.json")
