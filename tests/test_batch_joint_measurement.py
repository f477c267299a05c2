"""``[bridge_measurement]`` in a joint fit (``vbisi batch --joint``; issue 24 item 6).

Three crossings of the 20 m / 6 Hz bridge by the stiff truck of
:mod:`vbisi.experiments.robustness`, made by :mod:`vbisi.synth.independent` (a monolithic full-FE
model that is not the identification's), each with its own white acceleration noise; a prior
whose bridge is 20 % too soft (f1 about 10 % low). The measurement is the generator's own first
frequency, 0.3 % off (as a real measurement is) with a 0.1 % standard error: the joint f1 must come
within 0.5 % of it (the acceptance of issue 24), and the joint result must differ from the fit
without it (the measurement used, not ignored).
"""

from __future__ import annotations

import json

import numpy as np
import pytest

from vbisi.cli.commands import main
from vbisi.experiments import robustness as R

SPEEDS = (8.1, 9.0, 7.4)
NOISE = 0.5 * np.array(R.NOISE)


@pytest.fixture(scope="module")
def campaign(tmp_path_factory):
    from vbisi.io.files import write_csv
    from vbisi.io.templates import identification_template
    from vbisi.model.params import pack
    from vbisi.model.road import iso8608_profile
    from vbisi.synth.independent import simulate_crossing
    from vbisi.synth.independent_raw import exact_run

    root = tmp_path_factory.mktemp("joint_measurement")
    veh, beam = R.VEHICLES["stiff"], R.BRIDGES["L20-6.0Hz"]
    road = iso8608_profile("A", -40.0, beam.length + 60.0, np.random.default_rng(7))
    paths = []
    for k, v in enumerate(SPEEDS):
        res = simulate_crossing(veh, beam, road, v, x_start=-20.0, x_after=12.0)
        cols = exact_run(res, beam.length, lead=8.0, noise_rms=NOISE, rng=np.random.default_rng(100 + k))
        write_csv(root / f"c{k}.csv", cols)
        paths.append(str(root / f"c{k}.csv"))
    truth = pack(veh, beam)
    prior = truth * np.random.default_rng(5).uniform(0.85, 1.15, truth.size)
    prior[12:] = truth[12:] * 0.8  # the bridge 20 % too soft
    text = identification_template(veh, beam, prior=prior)
    (root / "id.toml").write_text(text)
    f1 = float(res.truth["bridge_frequencies_hz"][0])  # the generator's own (its fine FE model)
    f_meas, std = 1.003 * f1, 0.001 * f1
    measured = f"\n[bridge_measurement]\nf1_hz = {f_meas!r}\nstd_hz = {std!r}\n"
    (root / "id_measured.toml").write_text(text + measured)
    return root, paths, (f_meas, std)


def _joint(root, paths, config, out):
    argv = ["batch", *paths, "--config", str(root / config), "--out", str(root / out), "--joint"]
    assert main([*argv, "--workers", "1", "--quiet"]) == 0
    return json.loads((root / out / "joint" / "result.json").read_text())


@pytest.mark.slow
def test_batch_joint_uses_the_bridge_measurement(campaign):
    root, paths, (f_meas, std) = campaign
    doc = _joint(root, paths, "id_measured.toml", "with")
    f_joint = doc["bridge_frequencies_hz"][0]
    assert abs(f_joint / f_meas - 1) < 0.005
    bm = doc["bridge_measurement"]  # as a single run's result.json carries it
    assert bm["measured_f1_hz"] == f_meas and bm["measured_std_hz"] == std
    assert bm["identified_f1_hz"] == pytest.approx(f_joint)
    lo, hi = bm["identified_ci95_hz"]
    assert lo < f_joint < hi
    assert bm["difference_sigma"] == pytest.approx((f_joint - f_meas) / std)
    # the joint interval is at most the measurement's own width: the row is in the intervals too
    assert doc["uncertainty"]["f1_hz"]["std_log"] <= 1.01 * std / f_meas
    assert doc["config"]["bridge_measurement"]["f1_hz"] == f_meas
    # each run identified alone uses it as well
    single = json.loads((root / "with" / "c0" / "result.json").read_text())
    assert single["bridge_measurement"]["measured_f1_hz"] == f_meas

    without = _joint(root, paths, "id.toml", "without")
    assert "bridge_measurement" not in without
    f_without = without["bridge_frequencies_hz"][0]
    assert f_without != f_joint and without["parameters"] != doc["parameters"]
    assert without["uncertainty"]["f1_hz"]["std_log"] > doc["uncertainty"]["f1_hz"]["std_log"]
    # the measurement moved the joint f1 towards itself
    assert abs(f_joint - f_meas) < abs(f_without - f_meas)
