"""Every script in examples/ runs end to end (small cases) and writes what it says it writes.

The examples are the documented workflows (docs/python-api.md): simulate -> identify ->
report; a field session (simulate --raw -> preprocess -> identify); a batch with a joint
estimate and the batch report. Each is imported from its file and its ``main`` run into a
temporary folder.
"""

from __future__ import annotations

import importlib.util
import json
from pathlib import Path

import numpy as np
import pytest

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"


def _load(name: str):
    spec = importlib.util.spec_from_file_location(f"example_{name}", EXAMPLES / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_every_example_is_tested():
    tested = {"simulate_identify_report", "field_session", "batch_joint"}
    assert {p.stem for p in EXAMPLES.glob("*.py")} == tested


def test_simulate_identify_report(tmp_path):
    out = _load("simulate_identify_report").main(tmp_path)
    assert out["success"]
    truth = json.loads((tmp_path / "run" / "truth.json").read_text())
    assert out["f1_true"] == truth["bridge_frequencies_hz"][0]
    lo, hi = out["f1_ci95"]
    assert lo < out["f1_hz"] < hi and np.isfinite([lo, hi]).all()
    # one crossing at the paper's noise from a +-20 % prior: within a few tens of per cent
    assert abs(out["f1_hz"] / out["f1_true"] - 1) < 0.3
    html = (tmp_path / "id" / "report.html").read_text()
    assert "Shin, Okada and Yamamoto" in html and "within ±20 % of the truth" in html


def test_field_session(tmp_path):
    out = _load("field_session").main(tmp_path)
    assert out["crossings"] == 1 and out["success"]
    assert (tmp_path / "id" / "result.json").is_file()
    assert 1.5 < out["f1_hz"] < 4.5  # the true f1 is 3.05 Hz; field-like logs, one crossing


def test_batch_joint(tmp_path, capsys):
    out = _load("batch_joint").main(tmp_path, 2)
    summary, joint = out["summary"], out["joint"]
    printed = capsys.readouterr().out
    # never "ok" where the joint result says misfit or ambiguous (issue 24: it once printed
    # "joint: ok (f1 2.616 Hz)" beside a misfit and another optimum at 2.943 Hz)
    fq = joint["fit_quality"]
    line = next(x for x in printed.splitlines() if x.startswith("  joint: "))
    if fq == "consistent":
        assert line.startswith("  joint: ok (") and "joint f1 = " in printed
    else:
        assert not line.startswith("  joint: ok") and ": ok (" not in printed.splitlines()[-2], printed
    assert "combined (2 runs, one prior counted once)" in printed
    assert summary["combined"]["n_runs"] == 2 and "f1_hz" in summary["combined"]["derived"]
    assert summary["counts"]["ok"] + summary["counts"]["not_converged"] == 2
    assert isinstance(joint["run"], list) and len(joint["run"]) == 2
    assert joint["joint"]["n_runs"] == 2 and joint["joint"]["road"] == "own"
    assert [r["run"] for r in joint["joint"]["runs"]] == joint["run"]
    assert "mean_ci95" in summary["statistics"]["f1_hz"]
    page = (tmp_path / "batch" / "report.html").read_text()
    assert "VBISI batch report" in page and "joint estimate" in page
    assert page.count("crossing_0") >= 2 and "No run failed." in page
    assert "joint estimate of 2 runs" in (tmp_path / "batch" / "joint" / "report.html").read_text()


@pytest.mark.parametrize("name", ["simulate_identify_report", "field_session", "batch_joint"])
def test_example_has_a_docstring_with_its_command(name):
    doc = _load(name).__doc__
    assert f"python examples/{name}.py" in doc


def test_field_session_on_user_files_stops_with_one_line(tmp_path):
    # the user's own session and identification file; a bad identification file is found
    # before any work (the session need not even exist yet) and reported like vbisi does
    import subprocess
    import sys
    import tomllib

    from vbisi.api import load_scenario
    from vbisi.io.templates import identification_template

    scenario = load_scenario(None, preset="paper")
    text = identification_template(scenario.vehicle, scenario.beam)
    mass = tomllib.loads(text)["known"]["M"]
    bad = tmp_path / "id.toml"
    bad.write_text(text.replace(f"M = {mass:g}", f"M = {mass / 1000:g}", 1))
    script = EXAMPLES / "field_session.py"
    done = subprocess.run(
        [sys.executable, str(script), str(tmp_path / "out"), str(tmp_path / "session.toml"), str(bad)],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert done.returncode == 2
    lines = done.stderr.strip().splitlines()
    assert len(lines) == 1 and "id.toml" in lines[0] and "tonnes" in lines[0]
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize("argv", [["out", "three"], ["out", "0"], ["out", "2", "extra"]])
def test_batch_joint_with_a_bad_count_prints_its_usage(tmp_path, argv):
    import subprocess
    import sys

    done = subprocess.run(
        [sys.executable, str(EXAMPLES / "batch_joint.py"), *argv],
        capture_output=True,
        text=True,
        cwd=tmp_path,
    )
    assert done.returncode == 2 and done.stderr.startswith("usage: examples/batch_joint.py")
    assert "Traceback" not in done.stderr and not (tmp_path / "out").exists()
