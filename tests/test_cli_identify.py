"""`vbisi identify`, `validate`, `demo` and `report` through the real command."""

from __future__ import annotations

import json
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from vbisi.cli.commands import main
from vbisi.io.files import read_csv_columns
from vbisi.io.templates import identification_template
from vbisi.model.params import PAPER_BEAM, PAPER_VEHICLE

RESULT_KEYS = {"parameters", "objective", "evaluations", "wall_s", "bridge_frequencies_hz", "converged"}
PARAM_NAMES = (
    {"d1", "cs1", "cs2", "ks1", "ks2", "mu1", "mu2", "ku1", "ku2", "rhoA", "alpha", "beta"}
    | {f"EI_{j}" for j in range(1, 8)}
    | {"ms", "d2"}
)


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory):
    d = tmp_path_factory.mktemp("sim")
    assert main(["simulate", "--preset", "paper", "--out", str(d), "--quiet"]) == 0
    (d / "id.toml").write_text(identification_template(PAPER_VEHICLE, PAPER_BEAM))
    return d


def test_identify_writes_what_interface_md_promises(run_dir, tmp_path, capsys):
    out = tmp_path / "id"
    code = main(["identify", str(run_dir / "run.csv"), "--config", str(run_dir / "id.toml"),
                 "--out", str(out), "--diagnose"])  # fmt: skip
    assert code == 0
    doc = json.loads((out / "result.json").read_text())
    assert RESULT_KEYS <= set(doc)
    assert set(doc["parameters"]) == PARAM_NAMES
    assert doc["converged"] is True
    truth = {"d1": 2.18, "rhoA": 1.8e4, "EI_4": 5.5e10, "ku1": 4e5}
    for k, v in truth.items():
        assert doc["parameters"][k] == pytest.approx(v, rel=5e-3)
    assert "uncertainty" in doc and "f1_hz" in doc["uncertainty"]
    road = read_csv_columns(out / "road.csv", ("x", "R1", "R2"))
    assert np.all(np.diff(road["x"]) > 0)
    bridge = read_csv_columns(out / "bridge.csv", ("t", "y_mid", "y1", "y2"))
    assert bridge["t"].size == read_csv_columns(run_dir / "run.csv", ("t",))["t"].size
    printed = capsys.readouterr().out
    assert "singular values" in printed and "weakest" in printed


def _bad_run(tmp_path, run_dir, how):
    cols = (run_dir / "run.csv").read_text().splitlines()
    header, rows = cols[0], cols[1:]
    if how == "nan":
        parts = rows[100].split(",")
        parts[3] = "nan"
        rows[100] = ",".join(parts)
    elif how == "missing_column":
        names = header.split(",")
        i = names.index("acc_u2")
        header = ",".join(n for j, n in enumerate(names) if j != i)
        rows = [",".join(v for j, v in enumerate(r.split(",")) if j != i) for r in rows]
    elif how == "non_monotonic_t":
        rows[50], rows[51] = rows[51], rows[50]
    elif how == "never_on_bridge":
        names = header.split(",")
        i1, i2 = names.index("x1"), names.index("x2")
        new = []
        for r in rows:
            p = r.split(",")
            p[i1] = repr(float(p[i1]) + 500.0)
            p[i2] = repr(float(p[i2]) + 500.0)
            new.append(",".join(p))
        rows = new
    p = tmp_path / f"{how}.csv"
    p.write_text("\n".join([header, *rows]) + "\n")
    return p


@pytest.mark.parametrize(
    ("how", "expect"),
    [
        ("nan", "acc_s1"),
        ("missing_column", "acc_u2: missing column"),
        ("non_monotonic_t", "t: time must increase"),
        ("never_on_bridge", "both axles must cross the whole span"),
    ],
)
def test_identify_bad_runs_exit_2_and_write_nothing(run_dir, tmp_path, capsys, how, expect):
    bad = _bad_run(tmp_path, run_dir, how)
    out = tmp_path / "out"
    code = main(["identify", str(bad), "--config", str(run_dir / "id.toml"), "--out", str(out), "--quiet"])
    err = capsys.readouterr().err
    assert code == 2
    assert expect in err and str(bad) in err
    assert len(err.strip().splitlines()) == 1 and "Traceback" not in err
    assert not out.exists()


@pytest.mark.parametrize(
    ("edit", "expect"),
    [
        (lambda t: t.replace("[method]", "[method]\nmagic = 1"), "method.magic: unknown key"),
        (lambda t: t.replace("d1 = 2.18", "d1 = -2.18"), "prior.d1: must be > 0"),
        (
            lambda t: t.replace("cs2 = 30000", "").replace("cs2 = 3e+04", ""),
            "prior.cs2: missing required key",
        ),
        (lambda t: t.replace("[known]", "[known]\nspeed = 3"), "known.speed: unknown key"),
        (lambda t: t.replace('optimizer = "robust"', 'optimizer = "magic"'), "method.optimizer"),
        (lambda t: t.replace('weighting = "none"', 'weighting = "gls"'), "method.weighting"),
        (lambda t: t + "\n[extra]\n", "unknown section [extra]"),
    ],
)
def test_identify_bad_config_exit_2_and_write_nothing(run_dir, tmp_path, capsys, edit, expect):
    text = edit((run_dir / "id.toml").read_text())
    cfg = tmp_path / "bad.toml"
    cfg.write_text(text)
    out = tmp_path / "out"
    code = main(["identify", str(run_dir / "run.csv"), "--config", str(cfg), "--out", str(out), "--quiet"])
    err = capsys.readouterr().err
    assert code == 2, err
    assert expect in err and str(cfg) in err
    assert len(err.strip().splitlines()) == 1
    assert not out.exists()


def test_validate_one_case_writes_table4_and_figures(tmp_path):
    out = tmp_path / "val"
    assert main(["validate", "--out", str(out), "--only", "direct-noise-free", "--quiet"]) == 0
    text = (out / "table4.csv").read_text().splitlines()
    header = text[0].split(",")
    rows = [dict(zip(header, line.split(","), strict=True)) for line in text[1:]]
    mine = next(r for r in rows if r["source"] == "vbisi")
    paper = next(r for r in rows if r["source"] == "paper")
    ratios = np.array([float(mine[n]) for n in sorted(PARAM_NAMES - {"ms", "d2"})])
    assert np.all(np.abs(ratios - 1) < 5e-3)
    assert float(paper["EI_4"]) == 0.94 and paper["EI_2"] == ""
    assert (out / "road_direct-noise-free.png").stat().st_size > 10_000
    assert (out / "table4.png").exists()


def test_noise_sweep_small(tmp_path, capsys):
    out = tmp_path / "sweep"
    code = main(["validate", "--noise-sweep", "--out", str(out), "--levels", "5%", "--seeds", "1",
                 "--estimators", "map-direct", "prior"])  # fmt: skip
    assert code == 0
    table = (out / "noise_sweep.md").read_text()
    assert "map-direct" in table and "prior" in table
    lines = (out / "noise_sweep_summary.csv").read_text().splitlines()
    assert len(lines) == 3
    assert main(["validate", "--noise-sweep", "--out", str(out), "--levels", "loud", "--quiet"]) == 2


def test_demo_then_report(tmp_path):
    out = tmp_path / "demo"
    assert main(["demo", "--out", str(out), "--quiet"]) == 0
    for name in ("run.csv", "truth.json", "identification.toml", "result.json", "road.csv", "bridge.csv",
                 "report.html"):  # fmt: skip
        assert (out / name).exists(), name
    html = (out / "report.html").read_text()
    assert html.count("<img") >= 4
    assert not re.search(r"""(src|href)\s*=\s*["']https?:""", html)  # self-contained
    again = tmp_path / "again.html"
    assert main(["report", str(out), "--out", str(again), "--quiet"]) == 0
    assert again.stat().st_size > 10_000


def test_every_help_text_reads_as_printed():
    # argparse formats help strings with %, not descriptions: a '%%' in a description is
    # printed as it is; every positional argument says what it is
    import argparse

    from vbisi.cli.commands import build_parser

    def walk(parser):
        yield parser
        for action in parser._actions:
            if isinstance(action, argparse._SubParsersAction):
                for sub in action.choices.values():
                    yield from walk(sub)

    for parser in walk(build_parser()):
        text = parser.format_help()
        assert "%%" not in text and "%(" not in text, parser.prog
        for action in parser._actions:
            if not action.option_strings and not isinstance(action, argparse._SubParsersAction):
                assert action.help, f"{parser.prog} {action.metavar or action.dest}: no help"


def test_subprocess_help_of_every_command():
    for cmd in ("identify", "validate", "demo", "report"):
        p = subprocess.run([sys.executable, "-m", "vbisi.cli", cmd, "--help"], capture_output=True, text=True,
                           check=False)  # fmt: skip
        assert p.returncode == 0 and "usage: vbisi" in p.stdout


def test_identify_through_a_real_subprocess(run_dir, tmp_path):
    out = tmp_path / "sp"
    p = subprocess.run(
        [sys.executable, "-m", "vbisi.cli", "identify", str(run_dir / "run.csv"), "--config",
         str(run_dir / "id.toml"), "--out", str(out), "--quiet", "--max-evaluations", "200"],
        capture_output=True, text=True, check=False,
    )  # fmt: skip
    assert p.returncode == 0, p.stderr
    assert json.loads((out / "result.json").read_text())["evaluations"] <= 200 + 60
    assert Path(out / "road.csv").exists()
