"""What ``vbisi batch`` says on its lines: a batch with no result, the runs' and the joint fit's verdicts."""

from __future__ import annotations

import json

import pytest

from vbisi.cli.commands import main


def test_a_batch_with_no_result_says_why_in_one_stderr_line(tmp_path, capsys):
    from conftest import small_scenario_text

    scenario = tmp_path / "s.toml"
    scenario.write_text(small_scenario_text())
    sim = tmp_path / "sim"
    assert main(["simulate", str(scenario), "--out", str(sim), "--quiet"]) == 0
    rows = (sim / "run.csv").read_text().splitlines()
    bad = tmp_path / "short.csv"
    bad.write_text("\n".join(rows[:4]) + "\n")  # 3 samples: no run at all
    capsys.readouterr()
    rc = main(["batch", str(bad), "--config", str(sim / "identification.toml"), "--out",
               str(tmp_path / "out"), "--quiet"])  # fmt: skip
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2
    assert len(err) == 1 and err[0].startswith("vbisi: error: no run has a result: short: "), err
    assert "summary.csv" in err[0]


@pytest.fixture(scope="module")
def small_batch(tmp_path_factory):
    """Two small simulated crossings identified by ``vbisi batch --joint`` (a short budget)."""
    from conftest import small_scenario_text

    root = tmp_path_factory.mktemp("batch_lines")
    runs = []
    for i in range(2):
        scenario = root / f"s{i}.toml"
        text = small_scenario_text().replace("noise_rms = 0.0", "noise_rms = 0.01")
        scenario.write_text(text.replace("noise_seed = 0", f"noise_seed = {i + 1}"))
        assert main(["simulate", str(scenario), "--out", str(root / f"sim{i}"), "--quiet"]) == 0
        runs.append(str((root / f"sim{i}" / "run.csv").rename(root / f"sim{i}" / f"c{i}.csv")))
    config = root / "id.toml"
    text = (root / "sim0" / "identification.toml").read_text()
    config.write_text(text.replace("max_evaluations = 20000", "max_evaluations = 3000"))
    argv = ["batch", *runs, "--config", str(config), "--out", str(root / "out"), "--joint", "--workers", "1"]
    assert main([*argv, "--quiet"]) == 0
    return root, argv


def _summary(capsys, argv):
    capsys.readouterr()
    assert main(argv) == 0
    out = capsys.readouterr().out.splitlines()
    return out, next(line for line in out if line.startswith("  joint: "))


def test_the_joint_line_carries_the_fit_check_the_other_optimum_and_what_was_not_determined(
    small_batch, capsys
):
    """No "ok" where the joint result says misfit or ambiguous (issue 24 item 4), through the CLI.

    The rerun resumes the finished batch (the hashes match) and reads its results again: the
    joint result.json's fit check is edited to the misfit and other optimum that examples/
    batch_joint.py met, and the line must say what the file says.
    """
    root, argv = small_batch
    joint_json = root / "out" / "joint" / "result.json"
    doc = json.loads(joint_json.read_text())
    out, line = _summary(capsys, argv)
    fq = doc["fit_quality"]
    status = fq if isinstance(fq, str) else fq["status"]
    if status == "consistent":
        assert line.startswith("  joint: ok (f1 ") and "fit consistent with the noise" in line, line
    else:
        assert not line.startswith("  joint: ok"), line
    f1 = doc["uncertainty"]["derived"]["f1_hz"]
    doc["fit_quality"] = {"status": "misfit", "ratio": 3.1, "band": [0.1, 1.0], "modes": [
        {"start": "screen", "map_cost_above_best": 1.0, "f1_hz": 2.943}]}  # fmt: skip
    doc["uncertainty"]["derived"]["f1_hz"] = {**f1, "determined": False, "prior_share": 0.91}
    joint_json.write_text(json.dumps(doc))
    out, line = _summary(capsys, argv)
    assert line.startswith("  joint: misfit, ambiguous (f1 "), line
    assert "misfit 3.1x the noise" in line and "another optimum at f1 2.943 Hz" in line
    assert "f1 not determined by the data (prior share 0.91)" in line
    # the combined line of the runs: one prior counted once, with its prior share
    combined = next(line for line in out if line.startswith("  combined (2 runs, one prior counted once): "))
    summary = json.loads((root / "out" / "summary.json").read_text())
    share = summary["combined"]["derived"]["f1_hz"]["prior_share"]
    assert f"prior share {share:.2f}" in combined or "taught anything" in combined, combined


def test_the_counts_say_misfit_not_ok(small_batch, capsys):
    """A run whose fit check says misfit is counted as such, not as ok (the summary line)."""
    root, argv = small_batch
    run_json = root / "out" / "c0" / "result.json"
    doc = json.loads(run_json.read_text())
    doc["fit_quality"] = {"status": "misfit", "ratio": 2.0, "band": [0.1, 1.0]}
    run_json.write_text(json.dumps(doc))
    out, _ = _summary(capsys, argv)
    head = next(line for line in out if line.startswith("vbisi batch: 2 runs in "))
    others = json.loads((root / "out" / "c1" / "result.json").read_text())["fit_quality"]
    assert "1 misfit" in head or "2 misfit" in head, head
    if others == "consistent":
        assert "(1 ok, 1 misfit, 0 not converged, 0 failed;" in head, head
    summary = json.loads((root / "out" / "summary.json").read_text())
    assert summary["runs"][0]["verdict"] == "misfit"


def test_error_lines_never_carry_raw_control_characters(tmp_path, capsys):
    """A path with a terminal escape, named on the command line or inside a config: escaped."""
    evil = str(tmp_path / "\x1b[2J\x07bad.toml")
    cases = [
        ["identify", str(tmp_path / "run.csv"), "--config", evil, "--out", str(tmp_path / "o1")],
        ["simulate", evil, "--out", str(tmp_path / "o2")],
        ["batch", str(tmp_path / "\x1b]0;title\x07.csv"), "--config", evil, "--out", str(tmp_path / "o3")],
        ["report", evil],
    ]
    for argv in cases:
        capsys.readouterr()
        assert main(argv) == 2, argv
        err = capsys.readouterr().err
        assert err.startswith("vbisi: error: ") and len(err.strip().splitlines()) == 1, err
        assert "\x1b" not in err and "\x07" not in err, err
