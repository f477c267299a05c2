"""``vbisi monitor simulate-life``: a simulated bridge life as run folders; bad input exits 2."""

from __future__ import annotations

import csv
import json

import numpy as np
import pytest

from vbisi.cli.commands import main

LIFE = ["monitor", "simulate-life"]


def _columns(path):
    with open(path, newline="") as f:
        return next(csv.reader(f))


def test_simulate_life_writes_run_folders_with_damage_season_and_temperature(tmp_path, capsys):
    out = tmp_path / "life"
    argv = [*LIFE, str(out), "--preset", "paper", "--damage", "element=4,factor=0.8,month=1",
            "--months", "2", "--per-month", "2", "--temperature", "--seed", "5", "--bridge", "B"]  # fmt: skip
    assert main(argv) == 0
    assert "wrote 4 crossings" in capsys.readouterr().out  # the summary: stdout
    life = json.loads((out / "life.json").read_text())
    assert life["months_healthy"] == 1  # the damage's onset (not the default --healthy-months 2)
    folders = sorted(p.name for p in out.iterdir() if p.is_dir())
    assert folders == [c["folder"] for c in life["crossings"]] and len(folders) == 4
    for c in life["crossings"]:
        meta = json.loads((out / c["folder"] / "crossing.json").read_text())
        assert meta["bridge"] == "B" and meta["direction"] == 1 and "temperature" in meta
        assert "temperature" in _columns(out / c["folder"] / "run.csv")
        month = 0 if meta["time"] < "2024-01-31T10:30" else 1  # a month is 365.25 / 12 days
        ei = np.array(c["EI"])
        # element 4 alone loses 20 % from month 1; every element carries the season's factor
        expected = np.full(7, c["season_EI_factor"] * 5.5e10)
        expected[3] *= 0.8 if month == 1 else 1.0
        np.testing.assert_allclose(ei, expected, rtol=1e-9)
        assert c["damaged"] == (month == 1)
        truth = json.loads((out / c["folder"] / "truth.json").read_text())
        np.testing.assert_allclose(truth["life"]["EI"], ei)
    # January is the cold end of the season: colder is stiffer (f1 up to +3 %: EI x 1.03^2)
    factors = [c["season_EI_factor"] for c in life["crossings"]]
    assert all(1.0 < f <= 1.03**2 + 1e-12 for f in factors)
    assert (out / "identification.toml").is_file()


def test_without_temperature_nothing_is_recorded(tmp_path):
    out = tmp_path / "life"
    argv = [*LIFE, str(out), "--preset", "paper", "--months", "1", "--per-month", "1", "--quiet"]
    assert main(argv) == 0
    (folder,) = [p for p in out.iterdir() if p.is_dir()]
    assert "temperature" not in json.loads((folder / "crossing.json").read_text())
    assert "temperature" not in _columns(folder / "run.csv")


@pytest.mark.parametrize(
    "extra, needle",
    [
        (["--damage", "element=9,factor=0.9"], "--damage"),
        (["--damage", "element=4"], "--damage"),
        (["--damage", "element=4,factor=zero"], "--damage"),
        (["--damage", "element=4,factor=0.9,month=30"], "month"),
        (["--damage", "element=4,factor=0.9,month=30"], "--damage: 'element=4,factor=0.9,month=30': month"),
        # a short life: the default onset min(12, --months) is its end, so the damage needs a month
        (["--months", "6", "--damage", "element=4,factor=0.9"], "--healthy-months 6 (default"),
        (["--damage", "crack=99,depth=0.3"], "--damage"),
        (["--months", "0"], "--months"),
        (["--per-month", "0"], "--per-month"),
        (["--healthy-months", "40"], "--healthy-months"),
        (["--noise", "2"], "--noise"),
        (["--seasonal", "-0.1"], "--seasonal"),
        (["--start", "soon"], "--start"),
        (["--scenario", "{tmp}/missing.toml"], "missing.toml"),
        (["--preset", "papr"], "known: paper"),
    ],
)
def test_bad_input_exits_2_with_one_line(tmp_path, capsys, extra, needle):
    out = tmp_path / "life"
    extra = [a.replace("{tmp}", str(tmp_path)) for a in extra]
    argv = [*LIFE, str(out), *([] if "--scenario" in extra else ["--preset", "paper"]), *extra]
    assert main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and needle in err[0] and "Traceback" not in err[0]
    assert not out.exists()


def test_an_out_that_is_a_file_is_named_as_the_positional(tmp_path, capsys):
    out = tmp_path / "life"
    out.write_text("")
    assert main([*LIFE, str(out), "--preset", "paper"]) == 2
    err = capsys.readouterr().err.strip()
    assert "OUT" in err and "not a folder" in err and "--out" not in err


def test_scenario_and_preset_together_exit_2(tmp_path, capsys):
    assert main([*LIFE, str(tmp_path / "o"), "--preset", "paper", "--scenario", "x.toml"]) == 2
    assert "--scenario" in capsys.readouterr().err
