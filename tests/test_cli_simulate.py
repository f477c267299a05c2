"""``vbisi simulate`` and ``vbisi scenario`` at the parser, ``main(argv)`` and subprocess levels.

docs/interface.md: run.csv with every documented column, truth.json with the documented keys; bad
input exits 2 with one line on stderr naming the file and the field, no traceback, and nothing
written.
"""

from __future__ import annotations

import csv
import json
import subprocess
import sys
import tomllib
from importlib import resources
from pathlib import Path

import numpy as np
import pytest

from vbisi.cli.commands import build_parser, main
from vbisi.model.integration import integrate_acceleration
from vbisi.model.params import PAPER_VEHICLE

RUN_COLUMNS = (
    "t",
    "x1",
    "x2",
    "acc_s1",
    "acc_s2",
    "acc_u1",
    "acc_u2",
    "z_s1",
    "z_s2",
    "z_u1",
    "z_u2",
    "u1",
    "u2",
    "r1",
    "r2",
    "V1",
    "V2",
    "y_mid",
)


def read_run(path: Path) -> dict[str, np.ndarray]:
    with open(path, newline="") as fh:
        rows = list(csv.reader(fh))
    header, data = rows[0], np.array(rows[1:], dtype=float)
    return {name: data[:, i] for i, name in enumerate(header)}


def scenario_text(capsys, preset: str = "paper") -> str:
    assert main(["scenario", "--preset", preset]) == 0
    return capsys.readouterr().out


@pytest.fixture(scope="module")
def paper_out(tmp_path_factory):
    out = tmp_path_factory.mktemp("paper") / "out"
    assert main(["simulate", "--preset", "paper", "--out", str(out), "--quiet"]) == 0
    return out


def test_simulate_preset_writes_every_run_column(paper_out):
    cols = read_run(paper_out / "run.csv")
    assert set(RUN_COLUMNS) <= set(cols)
    n = cols["t"].size
    assert n == 5045  # (33 + 4.85 + 3) m / 8.1 m/s at 1 kHz, rear axle at x_end
    np.testing.assert_allclose(np.diff(cols["t"]), 1e-3, rtol=1e-9)
    np.testing.assert_allclose(cols["x1"], -3.0 + 8.1 * cols["t"], atol=1e-12)
    np.testing.assert_allclose(cols["x1"] - cols["x2"], PAPER_VEHICLE.wheelbase, rtol=1e-12)
    for name in RUN_COLUMNS:
        assert np.all(np.isfinite(cols[name])), name


def test_run_csv_is_physically_consistent(paper_out):
    """Full precision and the documented conventions, checked from the file alone."""
    cols = read_run(paper_out / "run.csv")
    v = PAPER_VEHICLE
    acc = np.column_stack([cols[c] for c in ("acc_s1", "acc_s2", "acc_u1", "acc_u2")])
    z = np.column_stack([cols[c] for c in ("z_s1", "z_s2", "z_u1", "z_u2")])
    # noise-free preset: the accelerations integrate (Newmark kinematics) back to z
    _, disp = integrate_acceleration(acc, 1e-3, 0.0, z[0])
    assert np.max(np.abs(disp - z)) < 1e-9 * np.max(np.abs(z))
    # Eq. 25: contact forces from the accelerations, gravity included, downward negative
    D, g = v.wheelbase, 9.80665
    V1 = -(v.d2 * v.ms / D) * (g + acc[:, 0]) - v.mu1 * (g + acc[:, 2])
    np.testing.assert_allclose(cols["V1"], V1, rtol=1e-12)
    assert np.all(cols["V1"] < 0) and np.all(cols["V2"] < 0)
    # u = r + bridge profile; off the bridge they are equal
    off1 = (cols["x1"] < 0) | (cols["x1"] > 30.0)
    np.testing.assert_array_equal(cols["u1"][off1], cols["r1"][off1])
    assert np.max(np.abs(cols["u1"] - cols["r1"])) > 1e-4  # the bridge does deflect
    assert np.all(cols["y_mid"][cols["x1"] < 0] == 0.0)
    assert cols["y_mid"].min() < -5e-4  # mid-span sags (up positive)
    # static equilibrium on the road at t = 0
    np.testing.assert_allclose(z[0], [cols["r1"][0], cols["r2"][0], cols["r1"][0], cols["r2"][0]], atol=1e-15)


def test_truth_json_has_the_documented_keys(paper_out):
    truth = json.loads((paper_out / "truth.json").read_text())
    for key in ("scenario", "bridge_frequencies_hz", "coupling_iterations", "wall_s"):
        assert key in truth, key
    s = truth["scenario"]
    assert set(s) == {"vehicle", "bridge", "road", "run"}
    assert s["vehicle"]["inertia"] == pytest.approx(13060.0 * 2.18 * 2.67)  # default resolved
    assert s["run"]["gravity"] == 9.80665 and s["run"]["noise_rms"] == [0.0] * 4
    assert {"coupling_tol", "max_iterations", "noise_seed"} <= set(s["run"])
    assert s["bridge"]["EI"] == [5.5e10] * 7
    # first frequency vs the closed form (pi/L)^2 sqrt(EI/rhoA)/2pi = 3.0509 Hz, FE error 2.8e-5
    f1 = (np.pi / 30.0) ** 2 * np.sqrt(5.5e10 / 1.8e4) / (2 * np.pi)
    assert truth["bridge_frequencies_hz"][0] == pytest.approx(f1, rel=1e-4)
    assert np.all(np.diff(truth["bridge_frequencies_hz"]) > 0)
    assert isinstance(truth["coupling_iterations"], int) and truth["coupling_iterations"] >= 2
    assert truth["wall_s"] > 0


def test_scenario_template_round_trips_through_simulate(tmp_path, capsys, paper_out):
    text = scenario_text(capsys)
    data = tomllib.loads(text)  # valid TOML
    assert set(data) == {"vehicle", "bridge", "road", "run"}
    path = tmp_path / "paper.toml"
    path.write_text(text)
    out = tmp_path / "from_file"
    assert main(["simulate", str(path), "--out", str(out), "--quiet"]) == 0
    assert (out / "run.csv").read_bytes() == (paper_out / "run.csv").read_bytes()
    a = json.loads((out / "truth.json").read_text())
    b = json.loads((paper_out / "truth.json").read_text())
    a.pop("wall_s"), b.pop("wall_s")
    assert a == b


def test_truck_template_is_a_valid_scenario(tmp_path, capsys):
    path = tmp_path / "truck.toml"
    path.write_text(scenario_text(capsys, "truck"))
    from vbisi.io.config import load_scenario
    from vbisi.model.params import TRUCK_VEHICLE

    assert load_scenario(path).vehicle == TRUCK_VEHICLE


def test_noise_is_added_to_the_accelerations_only(tmp_path, capsys, paper_out):
    text = scenario_text(capsys).replace("noise_rms = 0.0", "noise_rms = [0.01, 0.02, 0.05, 0.1]")
    path = tmp_path / "noisy.toml"
    path.write_text(text)
    out = tmp_path / "noisy"
    assert main(["simulate", str(path), "--out", str(out), "--quiet"]) == 0
    noisy, clean = read_run(out / "run.csv"), read_run(paper_out / "run.csv")
    for i, name in enumerate(("acc_s1", "acc_s2", "acc_u1", "acc_u2")):
        # sample std of ~5000 Gaussians: relative standard error 1 %, allow 5 sigma
        assert np.std(noisy[name] - clean[name]) == pytest.approx([0.01, 0.02, 0.05, 0.1][i], rel=0.05)
    for name in ("z_s1", "u1", "V1", "y_mid"):
        np.testing.assert_array_equal(noisy[name], clean[name])


# ---------------------------------------------------------------------------------------------
# bad input: exit 2, one line naming file and field, nothing written
# ---------------------------------------------------------------------------------------------


def _edit(text: str, old: str, new: str) -> str:
    assert old in text, old
    return text.replace(old, new, 1)


BAD_SCENARIOS = {
    "unknown key": (("ms = 13060.0", "ms = 13060.0\nmass = 1.0"), "vehicle.mass"),
    "missing key": (("ku2 = 4.0e5", ""), "vehicle.ku2"),
    "negative value": (("rhoA = 1.8e4", "rhoA = -1.8e4"), "bridge.rhoA"),
    "nan value": (("ks1 = 4.0e3", "ks1 = nan"), "vehicle.ks1"),
    "wrong type": (("speed = 8.1", 'speed = "fast"'), "run.speed"),
    "EI list length": (("EI = 5.5e10", "EI = [5.5e10, 5.5e10]"), "bridge.EI"),
}


def _assert_input_error(capsys, argv, out: Path, *words: str):
    code = main(argv)
    captured = capsys.readouterr()
    assert code == 2, captured.err
    lines = captured.err.strip().splitlines()
    assert len(lines) == 1, captured.err
    assert "Traceback" not in captured.err
    for word in words:
        assert word in lines[0], (word, lines[0])
    assert not out.exists()


@pytest.mark.parametrize("case", list(BAD_SCENARIOS))
def test_bad_scenario_exits_2_naming_file_and_field(tmp_path, capsys, case):
    (old, new), field = BAD_SCENARIOS[case]
    path = tmp_path / "bad.toml"
    path.write_text(_edit(scenario_text(capsys), old, new))
    out = tmp_path / "out"
    _assert_input_error(capsys, ["simulate", str(path), "--out", str(out)], out, str(path), field)


def test_invalid_toml_exits_2(tmp_path, capsys):
    path = tmp_path / "broken.toml"
    path.write_text("[vehicle\nms = 1\n")
    out = tmp_path / "out"
    _assert_input_error(capsys, ["simulate", str(path), "--out", str(out)], out, str(path), "TOML")


def test_missing_and_unreadable_scenario_exit_2(tmp_path, capsys):
    out = tmp_path / "out"
    missing = tmp_path / "nope.toml"
    _assert_input_error(capsys, ["simulate", str(missing), "--out", str(out)], out, str(missing), "not found")
    folder = tmp_path / "a_folder.toml"
    folder.mkdir()
    _assert_input_error(capsys, ["simulate", str(folder), "--out", str(out)], out, str(folder), "cannot read")
    binary = tmp_path / "binary.toml"
    binary.write_bytes(b"\xff\xfe\xfa\x00")
    _assert_input_error(capsys, ["simulate", str(binary), "--out", str(out)], out, str(binary))


def _file_road_scenario(capsys, tmp_path: Path, rows: list[tuple[float, float]]) -> Path:
    road = tmp_path / "road.csv"
    road.write_text("x,elevation\n" + "".join(f"{x},{e}\n" for x, e in rows))
    text = scenario_text(capsys)
    text = _edit(
        text, 'kind = "iso8608"\nclass = "A"          # A..H\nseed = 1', 'kind = "file"\npath = "road.csv"'
    )
    path = tmp_path / "file_road.toml"
    path.write_text(text)
    return path


def test_road_file_scenario_simulates(tmp_path, capsys):
    """A measured profile covering the run, given relative to the scenario's folder."""
    x = np.arange(-10.0, 40.01, 0.5)
    path = _file_road_scenario(capsys, tmp_path, [(xi, 1e-3 * np.sin(xi)) for xi in x])
    out = tmp_path / "out"
    assert main(["simulate", str(path), "--out", str(out), "--quiet"]) == 0
    cols = read_run(out / "run.csv")
    np.testing.assert_allclose(cols["r1"], np.interp(cols["x1"], x, 1e-3 * np.sin(x)), atol=1e-15)


def test_non_monotonic_road_file_exits_2(tmp_path, capsys):
    rows = [(-10.0, 0.0), (0.0, 0.0), (5.0, 0.001), (4.0, 0.0), (45.0, 0.0)]
    path = _file_road_scenario(capsys, tmp_path, rows)
    out = tmp_path / "out"
    _assert_input_error(
        capsys, ["simulate", str(path), "--out", str(out)], out, str(tmp_path / "road.csv"), "x", "increasing"
    )


def test_road_file_not_covering_the_path_exits_2(tmp_path, capsys):
    rows = [(-10.0, 0.0), (0.0, 0.0), (20.0, 0.0)]  # the run needs up to x_end + D = 37.85 m
    path = _file_road_scenario(capsys, tmp_path, rows)
    out = tmp_path / "out"
    _assert_input_error(
        capsys,
        ["simulate", str(path), "--out", str(out)],
        out,
        str(tmp_path / "road.csv"),
        "road.path",
        "covers",
    )


def test_missing_road_file_exits_2(tmp_path, capsys):
    path = _file_road_scenario(capsys, tmp_path, [(-10.0, 0.0), (45.0, 0.0)])
    (tmp_path / "road.csv").unlink()
    out = tmp_path / "out"
    _assert_input_error(capsys, ["simulate", str(path), "--out", str(out)], out, str(tmp_path / "road.csv"))


def test_out_is_an_existing_file_exits_2(tmp_path, capsys):
    out = tmp_path / "taken"
    out.write_text("not a folder")
    assert main(["simulate", "--preset", "paper", "--out", str(out), "--quiet"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and str(out) in err[0] and "--out" in err[0]
    assert out.read_text() == "not a folder"


def test_scenario_and_preset_together_or_neither_exit_2(tmp_path, capsys):
    out = tmp_path / "out"
    _assert_input_error(capsys, ["simulate", "--out", str(out)], out, "scenario")
    path = tmp_path / "p.toml"
    path.write_text(scenario_text(capsys))
    _assert_input_error(
        capsys, ["simulate", str(path), "--preset", "paper", "--out", str(out)], out, "scenario"
    )


# ---------------------------------------------------------------------------------------------
# parser level
# ---------------------------------------------------------------------------------------------


def _commands() -> list[str]:
    parser = build_parser()
    sub = next(a for a in parser._actions if a.dest == "command")
    return sorted(sub.choices)


@pytest.mark.parametrize("argv", [["--help"]] + [[c, "--help"] for c in _commands()])
def test_help_exits_0(capsys, argv):
    assert main(argv) == 0
    assert "usage: vbisi" in capsys.readouterr().out


def test_parser_usage_errors_exit_2(capsys):
    assert main([]) == 2
    assert main(["simulate"]) == 2  # --out is required
    assert main(["scenario", "--preset", "bus"]) == 2
    assert "Traceback" not in capsys.readouterr().err


def test_parser_arguments():
    args = build_parser().parse_args(["simulate", "s.toml", "--out", "d", "--quiet"])
    assert args.scenario == Path("s.toml") and args.out == Path("d") and args.quiet
    assert build_parser().parse_args(["scenario"]).preset == "paper"


# ---------------------------------------------------------------------------------------------
# a real process
# ---------------------------------------------------------------------------------------------


def test_subprocess_simulate_and_bad_input(tmp_path):
    out = tmp_path / "out"
    run = subprocess.run(
        [sys.executable, "-m", "vbisi.cli", "simulate", "--preset", "paper", "--out", str(out)],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert run.returncode == 0, run.stderr
    assert "coupling iterations" in run.stdout  # the one-line summary (docs/interface.md: stdout)
    assert "coupling iterations" not in run.stderr
    assert set(RUN_COLUMNS) <= set(read_run(out / "run.csv"))
    assert "wall_s" in json.loads((out / "truth.json").read_text())

    bad = tmp_path / "bad.toml"
    template = resources.files("vbisi").joinpath("presets", "paper.toml").read_text("utf-8")
    bad.write_text(_edit(template, "ms = 13060.0", "ms = -1.0"))
    out2 = tmp_path / "out2"
    run = subprocess.run(
        [sys.executable, "-m", "vbisi.cli", "simulate", str(bad), "--out", str(out2)],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert run.returncode == 2
    assert len(run.stderr.strip().splitlines()) == 1 and str(bad) in run.stderr
    assert "vehicle.ms" in run.stderr
    assert "Traceback" not in run.stderr and not out2.exists()
