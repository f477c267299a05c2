"""Monitor input that cannot be used is refused with one line (exit 2): periods that cannot be
compared, temperatures that are not deg C, a crossing.json without a time."""

from __future__ import annotations

import datetime as dt
import json

import pytest

from vbisi.cli.commands import main


@pytest.fixture(scope="module")
def store(tmp_path_factory):
    """Eight crossings, one every ten days from 2024-01-01, f1 alike (a result document each)."""
    root = tmp_path_factory.mktemp("periods")
    for i in range(8):
        f = root / "r" / f"c{i}"
        f.mkdir(parents=True)
        f1 = 3.0 * (1 + 0.01 * ((-1) ** i) * (i % 3))
        doc = {
            "parameters": {"d1": 2.18},
            "converged": True,
            "bridge_frequencies_hz": [f1],
            "config": {"known": {"M": 13700.0, "D": 4.85, "length": 30.0, "elements": 7}, "seed": i},
            "uncertainty": {
                "derived": {"f1_hz": {"value": f1, "std_log": 0.01, "ci95": [f1 * 0.98, f1 * 1.02]}}
            },
        }
        (f / "result.json").write_text(json.dumps(doc))
        when = (dt.datetime(2024, 1, 1) + dt.timedelta(days=10 * i)).isoformat() + "Z"
        (f / "crossing.json").write_text(json.dumps({"time": when, "bridge": "B"}))
    path = str(root / "s.sqlite")
    assert main(["monitor", "add", path, str(root / "r"), "--quiet"]) == 0
    return path


def _err(capsys) -> str:
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1, err
    return err


def test_a_baseline_past_the_last_crossing_says_so(store, capsys):
    argv = ["monitor", "check", store, "--bridge", "B", "--baseline", "2024-01-01..2024-12-31"]
    assert main(argv) == 2
    err = _err(capsys)
    assert "--baseline" in err and "no crossings after it" in err


def test_a_recent_period_overlapping_the_baseline_is_refused(store, capsys):
    argv = ["monitor", "check", store, "--bridge", "B", "--baseline", "2024-01-01..2024-02-01"]
    assert main([*argv, "--recent", "2024-01-20..2024-04-01"]) == 2
    assert "--recent" in (err := _err(capsys)) and "overlaps the baseline" in err
    assert main([*argv, "--recent", "2024-02-02..2024-04-01"]) == 0  # adjacent (the end day is in): fine


def _one_result(folder, meta):
    folder.mkdir(parents=True)
    doc = {
        "parameters": {"d1": 2.18},
        "converged": True,
        "bridge_frequencies_hz": [3.0],
        "config": {"known": {"M": 13700.0, "D": 4.85, "length": 30.0, "elements": 7}, "seed": 0},
        "uncertainty": {"derived": {"f1_hz": {"value": 3.0, "std_log": 0.01, "ci95": [2.94, 3.06]}}},
    }
    (folder / "result.json").write_text(json.dumps(doc))
    if meta is not None:
        (folder / "crossing.json").write_text(json.dumps(meta))
    return folder


def test_a_temperature_in_kelvin_is_refused(tmp_path, capsys):
    res = _one_result(tmp_path / "r", {"time": "2024-01-01T00:00:00Z", "bridge": "B"})
    store = str(tmp_path / "s.sqlite")
    assert main(["monitor", "add", store, str(res), "--temperature", "293.15"]) == 2
    assert "--temperature" in (err := _err(capsys)) and "kelvin" in err
    (res / "crossing.json").write_text(json.dumps({"time": "2024-01-01T00:00:00Z", "temperature": 293.15}))
    assert main(["monitor", "add", store, str(res), "--bridge", "B"]) == 2
    assert "crossing.json" in (err := _err(capsys)) and "temperature" in err and "kelvin" in err


def test_a_crossing_json_without_a_time_says_how_to_give_one(tmp_path, capsys):
    res = _one_result(tmp_path / "r", {"direction": 1})  # what preprocess writes without an epoch
    assert main(["monitor", "add", str(tmp_path / "s.sqlite"), str(res), "--bridge", "B"]) == 2
    err = _err(capsys)
    assert "crossing.json" in err and "clock_epoch" in err and "--time" in err


def test_reading_commands_neither_make_nor_change_a_store(tmp_path, capsys):
    folder = tmp_path / "storedir"
    folder.mkdir()
    assert main(["monitor", "list", str(folder)]) == 2
    assert "is a folder" in _err(capsys)
    empty = tmp_path / "empty.sqlite"
    empty.write_bytes(b"")
    for argv in (["list", str(empty)], ["trend", str(empty), "--bridge", "B"]):
        assert main(["monitor", *argv]) == 2
        assert "empty file" in _err(capsys)
    assert empty.stat().st_size == 0  # before: list wrote the schema into it
