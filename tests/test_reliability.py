"""Reliability through the real command (issue 12): unwritable outputs, huge and non-finite
values, runs that do not cross, one-line argparse errors, and the smaller cases.

Every case calls ``vbisi.cli.commands.main(argv)`` (a few run ``python -m vbisi.cli`` in a subprocess, to
see exactly what reaches a terminal) and checks the contract: exit status 2, one line on
stderr naming the file (and field), no traceback, nothing written. The runs are small (a 10 m,
3-element bridge, ~1,400 rows) so that the file stays fast.
"""

from __future__ import annotations

import contextlib
import errno
import json
import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from conftest import small_scenario_text
from vbisi.cli.commands import main
from vbisi.io.config import load_scenario
from vbisi.io.files import ACC_LIMIT, ACC_LIMIT_G, read_csv_columns
from vbisi.io.templates import identification_template

# --------------------------------------------------------------------------------------------
# fixtures
# --------------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def small(tmp_path_factory):
    """A simulated small run (run.csv, truth.json), its scenario and a fast identification file."""
    d = tmp_path_factory.mktemp("small")
    (d / "scenario.toml").write_text(small_scenario_text())
    assert main(["simulate", str(d / "scenario.toml"), "--out", str(d), "--quiet"]) == 0
    sc = load_scenario(d / "scenario.toml")
    text = identification_template(sc.vehicle, sc.beam)
    (d / "id.toml").write_text(text.replace("max_evaluations = 20000", "max_evaluations = 40"))
    return d


def run_cli(capsys, argv):
    """``main(argv)`` -> (status, stderr lines)."""
    code = main([str(a) for a in argv])
    err = capsys.readouterr().err
    return code, err.splitlines()


def assert_one_line_error(code, lines, *words):
    assert code == 2, lines
    assert len(lines) == 1, lines
    assert lines[0].startswith("vbisi: error: "), lines
    assert "Traceback" not in lines[0]
    for w in words:
        assert str(w) in lines[0], (w, lines[0])


def tree(folder: Path) -> list[str]:
    return sorted(str(p.relative_to(folder)) for p in folder.rglob("*")) if folder.exists() else []


def subprocess_cli(*argv, cwd=None):
    env = {**os.environ, "PYTHONWARNINGS": "default"}  # a RuntimeWarning would be printed
    return subprocess.run(
        [sys.executable, "-m", "vbisi.cli", *map(str, argv)],
        capture_output=True,
        text=True,
        cwd=cwd,
        env=env,
        timeout=600,
    )


def write_run(path: Path, cols: dict[str, np.ndarray]) -> Path:
    names = list(cols)
    data = np.column_stack([cols[n] for n in names])
    with path.open("w") as fh:
        fh.write(",".join(names) + "\n")
        np.savetxt(fh, data, delimiter=",", fmt="%.17g")
    return path


# --------------------------------------------------------------------------------------------
# 1. an existing output folder that cannot be written
# --------------------------------------------------------------------------------------------


@contextlib.contextmanager
def immutable(folder: Path):
    """``chattr +i folder`` for the block (root ignores mode bits); skip where impossible."""
    if shutil.which("chattr") is None or os.geteuid() != 0:
        pytest.skip("needs root and chattr (root ignores chmod)")
    folder.mkdir(parents=True, exist_ok=True)
    r = subprocess.run(["chattr", "+i", str(folder)], capture_output=True, text=True)
    if r.returncode != 0:
        pytest.skip(f"chattr +i not supported here: {r.stderr.strip()}")
    try:
        yield folder
    finally:
        subprocess.run(["chattr", "-i", str(folder)], check=True)


def _commands(small: Path, out: Path) -> dict[str, list]:
    run, cfg = small / "run.csv", small / "id.toml"
    return {
        "simulate": ["simulate", small / "scenario.toml", "--out", out],
        "identify": ["identify", run, "--config", cfg, "--out", out],
        "validate": ["validate", "--only", "direct-noise-free", "--out", out],
        "demo": ["demo", "--out", out],
        "report": ["report", small, "--out", out / "report.html"],
        "preprocess": ["preprocess", small / "session.toml", "--out", out],
        "bridge-frequency": ["bridge-frequency", small / "run.csv", "--out", out],
        "batch": ["batch", run, "--config", cfg, "--out", out],
    }


@pytest.mark.parametrize(
    "command",
    ["simulate", "identify", "validate", "demo", "report", "preprocess", "bridge-frequency", "batch"],
)
def test_an_immutable_out_folder_fails_before_any_work(small, tmp_path, capsys, command):
    out = tmp_path / "locked"
    with immutable(out):
        t0 = time.perf_counter()
        code, lines = run_cli(capsys, _commands(small, out)[command])
        elapsed = time.perf_counter() - t0
        assert_one_line_error(code, lines, out, "cannot write")
        assert tree(out) == []
    assert elapsed < 10.0  # checked first: no simulation, identification or cluster start


def test_an_immutable_out_folder_in_a_subprocess(small, tmp_path):
    out = tmp_path / "locked"
    with immutable(out):
        r = subprocess_cli("identify", small / "run.csv", "--config", small / "id.toml", "--out", out)
    assert r.returncode == 2
    assert r.stderr.count("\n") == 1 and "cannot write" in r.stderr and "Traceback" not in r.stderr


def test_an_out_folder_below_a_file_or_a_file_as_out(small, tmp_path, capsys):
    blocker = tmp_path / "file"
    blocker.write_text("x")
    code, lines = run_cli(capsys, ["simulate", small / "scenario.toml", "--out", blocker / "sub"])
    assert_one_line_error(code, lines, blocker, "--out")
    code, lines = run_cli(capsys, ["simulate", small / "scenario.toml", "--out", blocker])
    assert_one_line_error(code, lines, "exists and is not a folder")
    code, lines = run_cli(capsys, ["report", small, "--out", tmp_path])
    assert_one_line_error(code, lines, "is a folder")
    assert blocker.read_text() == "x"


def test_an_os_error_while_writing_is_exit_2_and_leaves_nothing(small, tmp_path, capsys, monkeypatch):
    import vbisi.io.files

    def full(path, data):
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(vbisi.io.files, "_atomic_write_bytes", full)
    out = tmp_path / "out"
    code, lines = run_cli(capsys, ["simulate", small / "scenario.toml", "--out", out, "--quiet"])
    assert_one_line_error(code, lines, "run.csv", "No space left on device")
    assert tree(out) == []


# --------------------------------------------------------------------------------------------
# 2. huge and non-finite values
# --------------------------------------------------------------------------------------------

ROW = 101  # 1-based data row of the bad sample (index 100)


@pytest.mark.parametrize("column", ["acc_s1", "acc_u2", "x1"])
@pytest.mark.parametrize("value", [1e300, 1e160, 1e155, 1e100, 1e20, -600.0, np.inf, -np.inf, np.nan])
def test_huge_or_non_finite_sample_is_exit_2_with_file_column_and_row(small, tmp_path, capsys, column, value):
    cols = read_csv_columns(small / "run.csv")
    if column == "x1" and abs(value) < 1e6:
        value = 1e7  # positions are bounded at 1000 km
    cols[column] = cols[column].copy()
    cols[column][ROW - 1] = value
    bad = write_run(tmp_path / "bad.csv", cols)
    out = tmp_path / "out"
    code, lines = run_cli(capsys, ["identify", bad, "--config", small / "id.toml", "--out", out])
    assert_one_line_error(code, lines, bad, f"{column}:", f"row {ROW}:")
    assert tree(out) == []


def test_the_acceleration_limit_is_50_g_and_documented():
    assert ACC_LIMIT_G == 50.0 and ACC_LIMIT == pytest.approx(50 * 9.80665)
    doc = (Path(__file__).parents[1] / "docs" / "guarantees.md").read_text()
    assert "50 g" in doc and "ACC_LIMIT_G" in doc


def test_no_runtime_warning_reaches_the_terminal(small, tmp_path):
    cols = read_csv_columns(small / "run.csv")
    cols["acc_s2"] = cols["acc_s2"].copy()
    cols["acc_s2"][ROW - 1] = 1e155
    bad = write_run(tmp_path / "huge.csv", cols)
    r = subprocess_cli("identify", bad, "--config", small / "id.toml", "--out", tmp_path / "out", "--quiet")
    assert r.returncode == 2 and r.stderr.count("\n") == 1, r.stderr
    assert "Warning" not in r.stderr and f"row {ROW}" in r.stderr
    # a large value within the limit is accepted and identified without a warning
    cols["acc_s2"][ROW - 1] = 0.9 * ACC_LIMIT
    ok = write_run(tmp_path / "large.csv", cols)
    r = subprocess_cli("identify", ok, "--config", small / "id.toml", "--out", tmp_path / "ok", "--quiet")
    assert r.returncode == 0, r.stderr
    assert "Warning" not in r.stderr, r.stderr


def test_messages_count_rows_from_1_after_the_header(tmp_path, capsys, small):
    lines = (small / "run.csv").read_text().splitlines()
    lines[3] = lines[3].replace(",", ",oops,", 1)  # data row 3: one value too many
    bad = tmp_path / "ragged.csv"
    bad.write_text("\n".join(lines) + "\n")
    code, err = run_cli(capsys, ["identify", bad, "--config", small / "id.toml", "--out", tmp_path / "o"])
    assert_one_line_error(code, err, "row 3 has")
    src = Path(__file__).parents[1] / "src" / "vbisi"
    offenders = [
        f"{p.name}:{i}"
        for p in src.rglob("*.py")
        for i, text in enumerate(p.read_text().splitlines(), 1)
        if 'f"line {' in text or "(line {" in text
    ]
    assert offenders == []


# --------------------------------------------------------------------------------------------
# 3. runs that do not cross the whole bridge
# --------------------------------------------------------------------------------------------


def test_a_scenario_that_never_crosses_warns_and_its_run_is_rejected(tmp_path, capsys, small):
    scenario = tmp_path / "short.toml"
    scenario.write_text(small_scenario_text(**{"x_end = 33.0": "x_end = 5.0"}))
    out = tmp_path / "sim"
    code, lines = run_cli(capsys, ["simulate", scenario, "--out", out, "--quiet"])
    assert code == 0
    assert len(lines) == 1 and lines[0].startswith("vbisi: warning: ") and "x2 ends at 5 m" in lines[0]
    code, lines = run_cli(
        capsys, ["identify", out / "run.csv", "--config", small / "id.toml", "--out", tmp_path / "i"]
    )
    assert_one_line_error(
        code, lines, out / "run.csv", "both axles must cross the whole span", "x2 ends at 5.0"
    )
    assert not (tmp_path / "i").exists()
    # a whole crossing gives no warning
    code, lines = run_cli(
        capsys, ["simulate", small / "scenario.toml", "--out", tmp_path / "whole", "--quiet"]
    )
    assert code == 0 and lines == []


@pytest.mark.parametrize(
    ("keep", "words"),
    [
        (lambda x1, x2: x1 <= 8.0, ["x1 ends at", "x2 ends at", "before the bridge exit (10 m)"]),
        (lambda x1, x2: x2 >= 2.0, ["x1 starts at", "x2 starts at", "after the bridge entrance (0 m)"]),
        (lambda x1, x2: (x2 >= 1.0) & (x1 <= 9.0), ["x2 starts at", "x1 ends at"]),
    ],
    ids=["cut-on-the-bridge", "starts-on-the-bridge", "both"],
)
def test_a_run_cut_while_on_the_bridge_is_rejected(small, tmp_path, capsys, keep, words):
    cols = read_csv_columns(small / "run.csv")
    rows = keep(cols["x1"], cols["x2"])
    part = {k: v[rows] for k, v in cols.items()}
    part["t"] = part["t"] - part["t"][0]
    bad = write_run(tmp_path / "cut.csv", part)
    code, lines = run_cli(capsys, ["identify", bad, "--config", small / "id.toml", "--out", tmp_path / "o"])
    assert_one_line_error(
        code, lines, bad, "both axles must cross the whole span (x1 and x2 both cover 0..10 m)", *words
    )


# --------------------------------------------------------------------------------------------
# 6. argparse errors: one line, exit 2, for every subcommand
# --------------------------------------------------------------------------------------------

SUBCOMMANDS = {
    "simulate": ["simulate", "--preset", "paper", "--out", "o"],
    "scenario": ["scenario"],
    "identify": ["identify", "r.csv", "--config", "c.toml", "--out", "o"],
    "report": ["report", "d"],
    "preprocess": ["preprocess", "s.toml", "--out", "o"],
    "bridge-frequency": ["bridge-frequency", "b.csv"],
    "batch": ["batch", "r.csv", "--config", "c.toml", "--out", "o"],
    "validate": ["validate", "--out", "o"],
    "demo": ["demo"],
    "bench": ["bench"],
}


@pytest.mark.parametrize("command", list(SUBCOMMANDS))
def test_unknown_option_is_one_line_for_every_subcommand(tmp_path, capsys, command):
    code, lines = run_cli(capsys, [*SUBCOMMANDS[command], "--no-such-option"])
    assert_one_line_error(code, lines, f"vbisi {command}:", "--no-such-option")
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize(
    ("argv", "words"),
    [
        (
            ["identify", "r.csv", "--config", "c", "--out", "o", "--optimizer", "foo"],
            ["--optimizer", "'foo'"],
        ),
        (["identify", "r.csv", "--config", "c", "--out", "o", "--max-evaluations", "abc"], ["'abc'"]),
        (["identify", "r.csv", "--out", "o"], ["--config"]),
        (["batch", "r.csv", "--config", "c", "--out", "o", "--workers", "two"], ["--workers"]),
        (["validate", "--out", "o", "--seeds", "1.5"], ["--seeds"]),
        (["simulate", "--preset", "bus", "--out", "o"], ["--preset", "'bus'"]),
        (["bridge-frequency", "b.csv", "--segment", "1"], ["--segment"]),
        (["bridge-frequency", "b.csv", "--fmin", "low"], ["--fmin"]),
        (["scenario", "--preset"], ["--preset"]),
        (["frobnicate"], ["'frobnicate'"]),
        ([], ["COMMAND"]),
    ],
)
def test_bad_command_line_values_are_one_line(capsys, argv, words):
    code, lines = run_cli(capsys, argv)
    assert_one_line_error(code, lines, *words)


def test_argparse_error_in_a_subprocess_is_one_line():
    r = subprocess_cli("identify", "r.csv", "--config", "c", "--out", "o", "--optimizer", "foo")
    assert r.returncode == 2 and r.stdout == ""
    assert r.stderr.count("\n") == 1 and "usage:" not in r.stderr


def test_help_and_version_still_exit_0(capsys):
    assert main(["identify", "--help"]) == 0
    assert main(["--version"]) == 0
    capsys.readouterr()


# --------------------------------------------------------------------------------------------
# 7. smaller cases
# --------------------------------------------------------------------------------------------


@pytest.mark.parametrize("speed", ["1e6", "600.0"])
def test_a_speed_that_outruns_the_sampling_is_rejected(tmp_path, capsys, speed):
    scenario = tmp_path / "fast.toml"
    scenario.write_text(small_scenario_text(**{"speed = 8.1": f"speed = {speed}"}))
    code, lines = run_cli(capsys, ["simulate", scenario, "--out", tmp_path / "o"])
    assert_one_line_error(code, lines, scenario, "run.speed", "outruns the sampling")
    assert not (tmp_path / "o").exists()


def test_a_missing_road_file_is_named_with_its_field(tmp_path, capsys):
    text = small_scenario_text().replace('kind = "iso8608"', 'kind = "file"\npath = "nowhere.csv"')
    text = text.replace('class = "A"', "").replace("seed = 1\n", "", 1)
    scenario = tmp_path / "road.toml"
    scenario.write_text(text)
    code, lines = run_cli(capsys, ["simulate", scenario, "--out", tmp_path / "o"])
    assert_one_line_error(code, lines, tmp_path / "nowhere.csv", "road.path", "not found")
    assert not (tmp_path / "o").exists()


def test_an_inverted_segment_says_start_must_be_before_end(small, tmp_path, capsys):
    bridge = tmp_path / "bridge_acc.csv"
    t = np.arange(0, 30, 0.01)
    write_run(bridge, {"t": t, "az": np.sin(2 * np.pi * 3 * t) * np.exp(-0.1 * t)})
    code, lines = run_cli(capsys, ["bridge-frequency", bridge, "--segment", "20", "10"])
    assert_one_line_error(code, lines, "--segment", "start must be before end")


@pytest.fixture(scope="module")
def identified(small, tmp_path_factory):
    out = tmp_path_factory.mktemp("identified")
    argv = ["identify", small / "run.csv", "--config", small / "id.toml", "--out", out, "--quiet"]
    assert main([str(a) for a in argv]) == 0
    doc = json.loads((out / "result.json").read_text())
    assert doc["run"] == str(small / "run.csv")
    return out


def test_report_on_a_cut_bridge_csv_is_exit_2(identified, tmp_path, capsys):
    folder = tmp_path / "result"
    shutil.copytree(identified, folder)
    lines = (folder / "bridge.csv").read_text().splitlines()
    n_rows = len(lines) - 1
    (folder / "bridge.csv").write_text("\n".join(lines[:120]) + "\n")  # 119 data rows
    code, err = run_cli(capsys, ["report", folder])
    assert_one_line_error(code, err, folder / "bridge.csv", "has 119 rows", f"has {n_rows}")
    assert not (folder / "report.html").exists()


def test_a_vehicle_in_tonnes_is_warned_about(tmp_path, capsys):
    # ms = 13.06 and mu = 0.32 (tonnes) simulate fine but describe a 13.7 kg vehicle
    text = small_scenario_text(
        **{"ms = 13060.0": "ms = 13.06", "mu1 = 320.0": "mu1 = 0.32", "mu2 = 320.0": "mu2 = 0.32"}
    )
    scenario = tmp_path / "tonnes.toml"
    scenario.write_text(text)
    code, lines = run_cli(capsys, ["simulate", scenario, "--out", tmp_path / "sim", "--quiet"])
    assert code == 0
    assert len(lines) == 1 and lines[0].startswith("vbisi: warning: vehicle.ms") and "tonnes" in lines[0]


def test_a_closed_pipe_ends_quietly():
    # `vbisi scenario --preset paper | head -0`: the reader is gone before the first write
    import os
    import subprocess

    r, w = os.pipe()
    os.close(r)
    proc = subprocess.run(
        [sys.executable, "-m", "vbisi", "scenario", "--preset", "paper"], stdout=w, stderr=subprocess.PIPE
    )
    os.close(w)
    assert proc.returncode == 141 and proc.stderr == b"", proc.stderr.decode()


def test_the_command_line_parser_loads_no_numerical_module():
    # `vbisi --help` and every command's start pay only for what the command uses
    import subprocess

    code = (
        "import sys; from vbisi.cli.commands import build_parser; build_parser(); "
        "print(sorted(m for m in ('numpy', 'scipy', 'matplotlib', 'numba') if m in sys.modules))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "[]", out
