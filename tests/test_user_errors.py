"""Mistakes a new user makes with their own data, and the one-line message that names the
mistake and its fix (exit 2 through the command line; here at the function that checks)."""

from __future__ import annotations

import tomllib

import numpy as np
import pytest

from vbisi.api import load_scenario
from vbisi.errors import InputError
from vbisi.field.geodesy import enu_to_geodetic
from vbisi.field.logs import GpsLog
from vbisi.io.config import parse_identification
from vbisi.io.templates import identification_template


def _track(speed_mps: float = 10.0, noise_m: float = 1.5, seed: int = 0):
    """A 10 Hz GPS track: 5 s standing, then a straight run north-east at ``speed_mps``, fixes
    with ``noise_m`` of white noise; the true speed over ground beside it (m/s)."""
    rng = np.random.default_rng(seed)
    t = np.arange(0.0, 60.0, 0.1)
    v = np.where(t < 5.0, 0.0, speed_mps)
    s = np.concatenate([[0.0], np.cumsum(v[1:] * np.diff(t))])
    enu = np.stack([s / np.sqrt(2), s / np.sqrt(2), np.zeros_like(s)], axis=1)
    enu[:, :2] += noise_m * rng.standard_normal((t.size, 2))
    lat, lon, _ = enu_to_geodetic(enu, 36.08, 140.1)
    return t, lat, lon, v + 0.05 * rng.standard_normal(t.size).clip(-1, 1) * (v > 0)


def test_gps_speed_in_metres_per_second_is_accepted():
    t, lat, lon, v = _track()
    GpsLog(t, lat, lon, speed=np.abs(v), source="gps.csv")


@pytest.mark.parametrize(("factor", "unit"), [(3.6, "km/h"), (2.23694, "mph")])
def test_gps_speed_in_another_unit_is_named(factor, unit):
    t, lat, lon, v = _track()
    with pytest.raises(InputError, match=unit) as err:
        GpsLog(t, lat, lon, speed=np.abs(v) * factor, source="gps.csv")
    message = str(err.value)
    assert "gps.csv" in message and "speed" in message and "m/s" in message and "\n" not in message


def test_slow_or_standing_tracks_are_not_judged():
    # below 2 m/s the track's chord speed is GPS noise: no unit verdict either way
    t, lat, lon, v = _track(speed_mps=1.0)
    GpsLog(t, lat, lon, speed=np.abs(v) * 3.6, source="gps.csv")


def _identification(edit) -> dict:
    scenario = load_scenario(None, preset="paper")
    doc = tomllib.loads(identification_template(scenario.vehicle, scenario.beam))
    edit(doc)
    return doc


def test_total_mass_in_tonnes_says_kg():
    doc = _identification(lambda d: d["known"].update(M=d["known"]["M"] / 1000.0))
    with pytest.raises(InputError, match="kg") as err:
        parse_identification(doc, "id.toml")
    assert "known" in str(err.value) and "tonnes" in str(err.value)


def _stored_history(tmp_path, n=12, recent=0):
    """A store of ``n`` crossings in 2024 with temperatures and the bridge block's covariance
    (what the stiffness index needs), as ``vbisi monitor add`` stores identify's results."""
    import json

    from test_monitor_stiffness import _crossings, _model, _write
    from vbisi.cli.commands import main

    rng = np.random.default_rng(3)
    Z, C = _crossings(rng, _model(rng), n + recent)
    for i in range(n + recent):
        folder = tmp_path / "r" / f"c{i:02d}"
        when = f"2024-{1 + i % 12:02d}-15T08:00:00Z" if i < n else f"2025-01-{1 + i - n:02d}T08:00:00Z"
        _write(folder, Z[i], C[i], when, seed=i)
        meta = json.loads((folder / "crossing.json").read_text())
        (folder / "crossing.json").write_text(json.dumps({**meta, "temperature": 5.0 + i}))
    store = str(tmp_path / "s.sqlite")
    assert main(["monitor", "add", store, str(tmp_path / "r"), "--quiet"]) == 0
    return store


@pytest.mark.parametrize(
    ("command", "quantity"),
    [("check", "auto"), ("check", "stiffness_index"), ("check", "f1_hz"), ("page", "auto")],
)
def test_a_baseline_without_crossings_is_one_line(tmp_path, capsys, command, quantity):
    # a baseline given in the wrong year (no crossing in it, none after it): exit 2 naming
    # --baseline (or, asked for the stiffness index, why there is none), never a traceback
    from vbisi.cli.commands import main

    store = _stored_history(tmp_path)
    capsys.readouterr()
    argv = ["monitor", command, store, "--bridge", "B", "--baseline", "2025-01-01..2025-06-30"]
    if command == "page":
        argv += ["--out", str(tmp_path / "p.html")]
    if quantity != "auto":
        argv += ["--quantity", quantity]
    assert main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "Traceback" not in err[0] and "internal error" not in err[0]
    assert "--baseline" in err[0] or (quantity == "stiffness_index" and "baseline crossings" in err[0])
    assert not (tmp_path / "p.html").exists()


def test_a_batch_of_run_files_that_do_not_exist_stops_before_any_work(tmp_path, capsys):
    # `vbisi batch runs/*/run.csv` where the pattern matched nothing: the shell passes it as is
    from vbisi.cli.commands import main

    config = tmp_path / "id.toml"
    scenario = load_scenario(None, preset="paper")
    config.write_text(identification_template(scenario.vehicle, scenario.beam))
    out = tmp_path / "batch"
    argv = ["batch", str(tmp_path / "runs" / "*" / "run.csv"), "--config", str(config), "--out", str(out)]
    assert main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "run.csv: file not found" in err[0] and "pattern" in err[0]
    assert not out.exists()


def test_batch_bridge_without_a_store_is_named(tmp_path, capsys):
    # --bridge names the bridge in a monitoring store; without --store it would do nothing
    from vbisi.cli.commands import main

    argv = [
        "batch",
        str(tmp_path / "run.csv"),
        "--config",
        str(tmp_path / "id.toml"),
        "--out",
        str(tmp_path / "b"),
    ]
    assert main([*argv, "--bridge", "Matsumi"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--bridge" in err[0] and "--store" in err[0]
    assert not (tmp_path / "b").exists()


def test_report_from_another_folder_finds_the_run(tmp_path, monkeypatch, capsys):
    # identify from the project folder (result.json records the run as given, relative), then
    # report from anywhere: the run (and its truth.json) are still found for the figures
    from conftest import small_scenario_text
    from vbisi.cli.commands import main

    project, elsewhere = tmp_path / "project", tmp_path / "elsewhere"
    (project / "sim").mkdir(parents=True)
    elsewhere.mkdir()
    (project / "scenario.toml").write_text(small_scenario_text())
    monkeypatch.chdir(project)
    assert main(["simulate", "scenario.toml", "--out", "sim", "--quiet"]) == 0
    argv = ["identify", "sim/run.csv", "--config", "sim/identification.toml", "--out", "sim/id"]
    assert main([*argv, "--max-evaluations", "40", "--quiet"]) == 0
    monkeypatch.chdir(elsewhere)
    assert main(["report", str(project / "sim" / "id"), "--quiet"]) == 0
    html = (project / "sim" / "id" / "report.html").read_text()
    assert "was not found" not in html and "simulated run (truth available)" in html


@pytest.mark.parametrize(
    ("sidecar", "needle"),
    [(None, "needs each crossing's time"), ({"time": "2024-05-01T08:00:00Z"}, "--bridge NAME")],
)
def test_batch_store_without_crossing_metadata_stops_before_any_work(tmp_path, capsys, sidecar, needle):
    # `vbisi batch ... --store S` on runs with no crossing.json: said before identifying
    # anything (it used to stop after the first results, with no summary)
    import json

    from vbisi.cli.commands import main

    scenario = load_scenario(None, preset="paper")
    (tmp_path / "id.toml").write_text(identification_template(scenario.vehicle, scenario.beam))
    run = tmp_path / "c1" / "run.csv"
    run.parent.mkdir()
    run.write_text("t,x1,x2,acc_s1,acc_s2,acc_u1,acc_u2\n0,0,-4.85,0,0,0,0\n")
    if sidecar is not None:
        (run.parent / "crossing.json").write_text(json.dumps(sidecar))
    out, store = tmp_path / "batch", tmp_path / "s.sqlite"
    argv = [
        "batch",
        str(run),
        "--config",
        str(tmp_path / "id.toml"),
        "--out",
        str(out),
        "--store",
        str(store),
    ]
    assert main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and str(run) in err[0] and needle in err[0] and "--store" in err[0]
    assert not out.exists() and not store.exists()


def test_the_default_check_says_why_it_did_not_test_the_stiffness_index(tmp_path, capsys):
    # --quantity auto falls back to f1 on a short baseline (the index needs 4 x (elements + 3)
    # crossings): the text and the JSON say so instead of leaving it silent
    import json

    from vbisi.cli.commands import main

    store = _stored_history(tmp_path, recent=4)
    capsys.readouterr()
    argv = ["monitor", "check", store, "--bridge", "B", "--baseline", "2024-01-01..2024-12-31"]
    assert main(argv) == 5  # confounded (no temperature, a seasonal swing): said by the exit status
    text = capsys.readouterr().out
    assert "not tested: stiffness index" in text and "at least 40 baseline crossings, got 12" in text
    assert main([*argv, "--json"]) == 5
    doc = json.loads(capsys.readouterr().out)
    assert set(doc["tested"]) == {"f1_hz"} and "40" in doc["not_tested"]["stiffness_index"]
