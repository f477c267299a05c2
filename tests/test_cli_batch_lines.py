"""What ``vbisi batch`` says on its lines: a batch with no result, and the joint fit's verdict."""

from __future__ import annotations

import json

from vbisi.cli.batch import _joint_fit_text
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


def test_the_joint_line_carries_the_fit_check_the_other_optimum_and_what_was_not_determined(tmp_path):
    doc = {
        "fit_quality": {"status": "misfit", "ratio": 3.1, "modes": [{"f1_hz": 2.943, "start": "s"}]},
        "uncertainty": {"derived": {"f1_hz": {"determined": False, "prior_share": 0.91}}},
    }
    (tmp_path / "result.json").write_text(json.dumps(doc))
    text = _joint_fit_text(tmp_path / "result.json")
    assert "misfit 3.1x" in text and "another optimum at f1 2.943 Hz" in text
    assert "f1 not determined by these runs (prior share 0.91)" in text
    (tmp_path / "result.json").write_text(json.dumps({"fit_quality": "consistent"}))
    assert _joint_fit_text(tmp_path / "result.json") == "; fit consistent with the noise"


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
