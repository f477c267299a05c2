"""`vbisi monitor check` periods that cannot be compared are refused with one line (exit 2)."""

from __future__ import annotations

import datetime as dt
import json

import pytest

from vbisi.cli import main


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
