"""``vbisi preprocess`` and ``vbisi bridge-frequency``: session files, bad raw data, CLI levels.

docs/interface.md ("Raw field data"): a session folder is read through session.toml with strict
keys; every kind of bad raw data exits 2 with one line naming the file and what is wrong, and
nothing is written. Parsers are fuzzed with hypothesis: garbage gives InputError, never another
exception.
"""

from __future__ import annotations

import argparse
import csv
import json
import re
import shutil
import sys
import tempfile
import tomllib
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from vbisi import field, synth
from vbisi.app.workflows import read_measurement, simulate_scenario
from vbisi.cli.commands import _preset_text
from vbisi.cli.field import add_commands, write_raw
from vbisi.errors import InputError
from vbisi.io.config import parse_scenario
from vbisi.io.files import read_csv_columns
from vbisi.io.sessions import parse_session, read_gps, read_sensor, read_session
from vbisi.model.bridge import natural_frequencies

ROLE_FILES = {
    "body_front": "acc_body_front.csv",
    "body_rear": "acc_body_rear.csv",
    "axle_front": "acc_axle_front.csv",
    "axle_rear": "acc_axle_rear.csv",
}


def _wired() -> bool:
    from vbisi.cli.commands import build_parser

    parser = build_parser()
    sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    return "preprocess" in sub.choices and "bridge-frequency" in sub.choices


def main(argv: list[str]) -> int:
    """``vbisi.cli.commands.main`` once the commands are wired; until then the same error mapping."""
    if _wired():
        from vbisi.cli.commands import main as cli_main

        return cli_main(argv)
    parser = argparse.ArgumentParser(prog="vbisi")
    sub = parser.add_subparsers(dest="command", required=True)
    add_commands(sub)
    try:
        args = parser.parse_args(argv)
    except SystemExit as exc:
        return int(exc.code or 0)
    try:
        return int(args.func(args) or 0)
    except InputError as exc:
        print(f"vbisi: error: {exc}", file=sys.stderr)
        return 2


@pytest.fixture(scope="module")
def crossing():
    return simulate_scenario(parse_scenario(tomllib.loads(_preset_text("paper"))))


@pytest.fixture(scope="module")
def raw_dir(crossing, tmp_path_factory):
    out = tmp_path_factory.mktemp("raw")
    files = write_raw(out, crossing, seed=7)
    assert [f.name for f in files][-1] == "session.toml"
    return out


@pytest.fixture
def session(raw_dir, tmp_path):
    """A fresh copy of the synthesised session folder, to spoil."""
    dst = tmp_path / "session"
    shutil.copytree(raw_dir, dst)
    return dst


def _rows(path: Path) -> list[list[str]]:
    with path.open() as fh:
        return list(csv.reader(fh))


def _write_rows(path: Path, rows: list[list[str]]) -> None:
    with path.open("w", newline="") as fh:
        csv.writer(fh).writerows(rows)


def _fails(capsys, argv, *fragments):
    code = main(argv)
    err = capsys.readouterr().err
    assert code == 2, err
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    for frag in fragments:
        assert frag in lines[0], lines[0]
    assert "Traceback" not in err
    return lines[0]


# ---------------------------------------------------------------------------------------------
# write_raw and preprocess, end to end
# ---------------------------------------------------------------------------------------------


def test_write_raw_layout(raw_dir):
    names = {p.name for p in raw_dir.iterdir()}
    assert {*ROLE_FILES.values(), "gps.csv", "bridge_acc.csv", "profiler.csv"} <= names
    assert {"session.toml", "synthesis.json"} <= names
    assert not [n for n in names if n.endswith(".tmp")]
    for role, name in ROLE_FILES.items():
        assert _rows(raw_dir / name)[0] == ["t", "ax", "ay", "az"], role
    assert _rows(raw_dir / "gps.csv")[0] == ["t", "lat", "lon", "alt", "speed"]
    assert _rows(raw_dir / "bridge_acc.csv")[0] == ["t", "az"]
    assert _rows(raw_dir / "profiler.csv")[0] == ["x", "elevation"]
    data = tomllib.loads((raw_dir / "session.toml").read_text())
    assert set(data) == {"sensors", "vehicle", "bridge", "preprocess"}
    truth = json.loads((raw_dir / "synthesis.json").read_text())
    assert all(2 <= v <= 6 for v in truth["tilt_deg"].values())


def test_session_round_trip(raw_dir, crossing):
    s = read_session(raw_dir / "session.toml")
    assert s.vehicle.D == pytest.approx(4.85) and s.vehicle.M == pytest.approx(13700.0)
    assert s.bridge.length == 30.0 and s.bridge.chord == pytest.approx(30.0, abs=1e-6)
    assert [s.sensors[r].rate for r in field.ROLES] == pytest.approx([200, 250, 500, 500])
    assert s.gps.rate == pytest.approx(10.0)
    assert s.profiler is not None and s.bridge_acc is not None
    np.testing.assert_allclose(s.profiler[1], crossing.road.elevation_at(s.profiler[0]))


def test_preprocess_cli_writes_runs_identify_accepts(raw_dir, crossing, tmp_path, capsys):
    out = tmp_path / "pre"
    assert main(["preprocess", str(raw_dir / "session.toml"), "--out", str(out)]) == 0
    out_text = capsys.readouterr().out  # the summary goes to stdout
    assert "1 crossing(s)" in out_text
    run_csv = out / "crossing_01" / "run.csv"
    header = _rows(run_csv)[0]
    assert header == ["t", "x1", "x2", "acc_s1", "acc_s2", "acc_u1", "acc_u2", "speed"]
    m = read_measurement(run_csv)
    assert m.dt == pytest.approx(1e-3, rel=1e-9)
    assert m.x[0, 0] < 0 and m.x[-1, 1] > 30.0
    summary = json.loads((out / "summary.json").read_text())
    assert summary["crossings"][0]["run"] == "crossing_01/run.csv"
    assert summary["crossings"][0]["speed_mean"] == pytest.approx(8.1, abs=0.1)
    assert summary["stationary"]["detected"] is True
    for role in field.ROLES:
        assert set(summary["sensors"][role]) >= {"tilt_deg", "roll_deg", "pitch_deg", "rate_hz"}
    assert summary["gps"]["fit_residual_rms_m"] == pytest.approx(1.5, rel=0.3)
    f1 = natural_frequencies(crossing.scenario.beam, 1)[0]
    assert summary["bridge_frequency"]["frequency_hz"] == pytest.approx(f1, rel=0.01)
    # quiet: nothing printed
    assert main(["preprocess", str(raw_dir / "session.toml"), "--out", str(out), "--quiet"]) == 0
    assert capsys.readouterr() == ("", "")


def test_preprocess_help(capsys):
    assert main(["preprocess", "--help"]) == 0
    assert "session" in capsys.readouterr().out.lower()


# ---------------------------------------------------------------------------------------------
# bad raw data: exit 2, one line, nothing written
# ---------------------------------------------------------------------------------------------


def _run_bad(capsys, session: Path, tmp_path: Path, *fragments) -> str:
    out = tmp_path / "out"
    line = _fails(capsys, ["preprocess", str(session / "session.toml"), "--out", str(out)], *fragments)
    assert not out.exists()
    return line


def test_time_gap(session, tmp_path, capsys):
    p = session / ROLE_FILES["axle_front"]
    rows = _rows(p)
    _write_rows(p, rows[:3000] + rows[3050:])
    _run_bad(capsys, session, tmp_path, "acc_axle_front.csv", "t:", "time gap of 0.102 s")


def test_sensor_file_missing(session, tmp_path, capsys):
    (session / ROLE_FILES["body_rear"]).unlink()
    _run_bad(capsys, session, tmp_path, "acc_body_rear.csv", "file not found")


def test_gps_never_reaches_the_bridge(session, tmp_path, capsys):
    text = (session / "session.toml").read_text()
    data = tomllib.loads(text)
    (lat0, _), (lat1, _) = data["bridge"]["start"], data["bridge"]["end"]
    text = text.replace(repr(lat0), repr(lat0 + 0.02), 1).replace(repr(lat1), repr(lat1 + 0.02), 1)
    (session / "session.toml").write_text(text)
    _run_bad(capsys, session, tmp_path, "gps.csv", "never reaches the bridge")


def test_latitude_out_of_range(session, tmp_path, capsys):
    p = session / "gps.csv"
    rows = _rows(p)
    rows[5][1] = "95.0"
    _write_rows(p, rows)
    _run_bad(capsys, session, tmp_path, "gps.csv", "lat:", "95.0 at data row 5 is outside")


def test_longitude_out_of_range_in_session(session, tmp_path, capsys):
    text = (session / "session.toml").read_text()
    start = tomllib.loads(text)["bridge"]["start"]
    (session / "session.toml").write_text(text.replace(repr(start[1]), "190.0", 1))
    _run_bad(capsys, session, tmp_path, "session.toml", "bridge.start", "longitude 190.0")


def test_no_stationary_segment(crossing, tmp_path, capsys):
    from vbisi.io.sessions import write_session

    raw = synth.synthesize_raw(crossing, np.random.default_rng(3), stand_s=0.0)
    folder = tmp_path / "moving"
    write_session(folder, raw)
    _run_bad(capsys, folder, tmp_path, "session.toml", "no stationary segment found")


def test_a_stationary_segment_while_driving_is_refused(session, tmp_path, capsys):
    # the levelling would take the driving's accelerations for tilt (a new user's 4.55 deg
    # sensor read 1.93 deg with exit 0)
    t_move = json.loads((session / "synthesis.json").read_text())["t_move"]
    text = (session / "session.toml").read_text()
    assert "[preprocess]" in text
    seg = f"stationary = [{t_move + 1.0}, {t_move + 4.0}]"
    (session / "session.toml").write_text(text.replace("[preprocess]", f"[preprocess]\n{seg}", 1))
    _run_bad(capsys, session, tmp_path, "session.toml", "preprocess.stationary", "the vehicle is moving")


def test_nan_in_a_column(session, tmp_path, capsys):
    p = session / ROLE_FILES["body_front"]
    rows = _rows(p)
    rows[10][2] = "nan"
    _write_rows(p, rows)
    _run_bad(capsys, session, tmp_path, "acc_body_front.csv", "ay:", "row 10: NaN")


def test_non_monotonic_time(session, tmp_path, capsys):
    p = session / "gps.csv"
    rows = _rows(p)
    rows[20], rows[21] = rows[21], rows[20]
    _write_rows(p, rows)
    _run_bad(capsys, session, tmp_path, "gps.csv", "t:", "time does not increase at data row 21")


def test_unknown_key_and_missing_section(session, tmp_path, capsys):
    p = session / "session.toml"
    text = p.read_text()
    p.write_text(text.replace("[preprocess]", "[preprocess]\nspeed_of_light = 1.0", 1))
    _run_bad(capsys, session, tmp_path, "session.toml", "preprocess.speed_of_light", "unknown key")
    p.write_text(text.replace("[vehicle]", "[vehicles]", 1))
    _run_bad(capsys, session, tmp_path, "session.toml", "unknown section [vehicles]")


def test_sensor_in_wrong_units(session, tmp_path, capsys):
    p = session / ROLE_FILES["axle_rear"]
    cols = read_csv_columns(p, ("t", "ax", "ay", "az"))
    from vbisi.io.files import write_csv

    write_csv(p, {"t": cols["t"], **{k: cols[k] / 9.80665 for k in ("ax", "ay", "az")}})
    _run_bad(capsys, session, tmp_path, "acc_axle_rear.csv", "in g rather than m/s^2")


def test_sensor_in_milli_g_names_the_unit(session, tmp_path, capsys):
    # milli-g (or mm/s^2): gravity alone reads ~1000, beyond any accelerometer's range in m/s^2
    p = session / ROLE_FILES["axle_rear"]
    cols = read_csv_columns(p, ("t", "ax", "ay", "az"))
    from vbisi.io.files import write_csv

    write_csv(p, {"t": cols["t"], **{k: cols[k] / 9.80665 * 1000 for k in ("ax", "ay", "az")}})
    _run_bad(capsys, session, tmp_path, "acc_axle_rear.csv", "m/s^2", "milli-g")


def test_gps_times_in_milliseconds_are_named(session, tmp_path, capsys):
    # the GPS logged in ms while the accelerometers log in s: no fix on the sensors' clock
    p = session / "gps.csv"
    rows = _rows(p)
    _write_rows(p, [rows[0], *([repr(float(r[0]) * 1000), *r[1:]] for r in rows[1:])])
    _run_bad(capsys, session, tmp_path, "gps.csv", "t:", "do not overlap", "in ms")


def test_gps_ending_before_the_rear_axle_leaves_is_named(session, crossing, tmp_path, capsys):
    # a 1 Hz GPS (every tenth fix kept): its last fix comes before the rear axle leaves the
    # bridge, which is what stops the crossing (not the vehicle stopping)
    p = session / "gps.csv"
    rows = _rows(p)
    kept = [rows[0], *rows[1::10]]
    _write_rows(p, kept)
    last = float(kept[-1][0])
    truth = json.loads((session / "synthesis.json").read_text())
    run = crossing.scenario.run
    leaves = truth["t_move"] + (30.0 + 4.85 - run.x_start) / run.speed  # x2 = L at constant speed
    assert last < leaves
    line = _run_bad(
        capsys, session, tmp_path, "gps.csv", "t:", f"the last GPS fix (t = {last:.2f} s)",
        "before the rear axle leaves the bridge",
    )  # fmt: skip
    assert "stopping" not in line
    said = float(re.search(r"leave at about t = ([0-9.]+) s", line).group(1))
    assert said == pytest.approx(leaves, abs=0.25)


@pytest.fixture(scope="module")
def sim_run(tmp_path_factory):
    """``vbisi simulate --preset paper``: a run.csv in SI units and its identification.toml."""
    out = tmp_path_factory.mktemp("sim")
    assert main(["simulate", "--preset", "paper", "--out", str(out), "--quiet"]) == 0
    return out


@pytest.mark.parametrize(
    ("columns", "fragments"),
    [
        (("x1", "x2"), ("run.csv", "x1:", "positions look like mm", "1000 times the wheelbase")),
        (("t",), ("run.csv", "t:", "are the times in ms?", "read as ms, the speed is 8.1 m/s")),
    ],
    ids=["positions-in-mm", "times-in-ms"],
)
def test_run_in_mm_or_ms_is_named(sim_run, tmp_path, capsys, columns, fragments):
    # a run.csv written in mm or ms: the message names the run file and the unit, not the
    # identification file's wheelbase nor a vehicle that slows down
    rows = _rows(sim_run / "run.csv")
    idx = [rows[0].index(c) for c in columns]
    for r in rows[1:]:
        for i in idx:
            r[i] = repr(float(r[i]) * 1000.0)
    run = tmp_path / "run.csv"
    _write_rows(run, rows)
    argv = [
        "identify",
        str(run),
        "--config",
        str(sim_run / "identification.toml"),
        "--out",
        str(tmp_path / "id"),
    ]
    line = _fails(capsys, argv, *fragments)
    assert "known.D" not in line and "slows down" not in line
    assert not (tmp_path / "id").exists()


@pytest.mark.parametrize(
    ("old", "new", "needle"),
    [
        ("M = 13700.0", "M = 13.7", "vehicle.M: the total mass in kg, got 13.7 (in tonnes?)"),
        ("D = 4.85", "D = 4850.0", "vehicle.D: the wheelbase in m, got 4850 (in mm?)"),
        ("rate = 1000.0", "rate = 1.0", "preprocess.rate: must be >= 20 Hz"),
    ],
)
def test_session_numbers_in_another_unit_are_named(session, tmp_path, capsys, old, new, needle):
    # a session.toml written in tonnes, mm, or a 1 Hz clock: one line naming the key
    p = session / "session.toml"
    text = p.read_text()
    assert old in text
    p.write_text(text.replace(old, new, 1))
    _run_bad(capsys, session, tmp_path, "session.toml", needle)


def test_a_folder_given_for_the_session_file(session, tmp_path, capsys):
    # `vbisi preprocess FOLDER`: the message names the TOML files inside it
    line = _fails(
        capsys, ["preprocess", str(session), "--out", str(tmp_path / "out")], "cannot read a folder"
    )
    assert "session.toml" in line and not (tmp_path / "out").exists()


# ---------------------------------------------------------------------------------------------
# bridge-frequency
# ---------------------------------------------------------------------------------------------


def test_bridge_frequency_cli(raw_dir, crossing, tmp_path, capsys):
    out = tmp_path / "bf"
    assert main(["bridge-frequency", str(raw_dir / "bridge_acc.csv"), "--out", str(out)]) == 0
    table = capsys.readouterr().out
    assert "free vibration" in table and "damping" in table
    doc = json.loads((out / "bridge_frequency.json").read_text())
    f1 = natural_frequencies(crossing.scenario.beam, 1)[0]
    assert doc["frequency_hz"] == pytest.approx(f1, rel=0.01)
    assert doc["damping_ratio"] == pytest.approx(crossing.result.modes.damping_ratios[0], rel=0.2)
    png = (out / "bridge_spectrum.png").read_bytes()
    assert png[:8] == b"\x89PNG\r\n\x1a\n"
    assert main(["bridge-frequency", str(raw_dir / "bridge_acc.csv"), "--json"]) == 0
    printed = json.loads(capsys.readouterr().out)
    assert printed["frequency_hz"] == pytest.approx(doc["frequency_hz"])


def test_bridge_frequency_of_a_written_decay(tmp_path, capsys):
    from vbisi.io.files import write_csv

    fs, f0, zeta = 300.0, 18.6, 0.015
    t = np.arange(0, 15, 1 / fs)
    wn = 2 * np.pi * f0
    x = np.where(t < 4, np.sin(2 * np.pi * 18.3 * t) * (t > 1), 0.0)
    tf = np.maximum(t - 4, 0)
    x += (t >= 4) * 0.4 * np.exp(-zeta * wn * tf) * np.sin(wn * np.sqrt(1 - zeta**2) * tf)
    x += 1e-3 * np.random.default_rng(2).standard_normal(t.size) + 9.81
    write_csv(tmp_path / "b.csv", {"t": 5000 + t, "az": x})
    assert main(["bridge-frequency", str(tmp_path / "b.csv"), "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["natural_frequency_hz"] == pytest.approx(f0, rel=0.005)
    assert doc["damping_ratio"] == pytest.approx(zeta, rel=0.2)


def test_bridge_frequency_bad_input(tmp_path, capsys):
    _fails(capsys, ["bridge-frequency", str(tmp_path / "none.csv")], "none.csv", "file not found")
    p = tmp_path / "b.csv"
    p.write_text("t,ax\n0,1\n1,2\n")
    _fails(capsys, ["bridge-frequency", str(p)], "b.csv", "az", "missing column")
    p.write_text("t,az\n" + "".join(f"{k * 0.01},{np.sin(k)}\n" for k in range(200)))
    _fails(capsys, ["bridge-frequency", str(p), "--fmin", "80"], "b.csv", "--fmin")
    _fails(capsys, ["bridge-frequency", str(p), "--window", "-1"], "--window", "must be > 0")
    out = tmp_path / "never"
    _fails(capsys, ["bridge-frequency", str(p), "--segment", "50", "60", "--out", str(out)], "--segment")
    assert not out.exists()


# ---------------------------------------------------------------------------------------------
# hypothesis: garbage gives InputError, never another exception
# ---------------------------------------------------------------------------------------------

_scalars = st.one_of(
    st.none(),
    st.booleans(),
    st.integers(-(10**6), 10**6),
    st.floats(allow_nan=True, allow_infinity=True),
    st.text(max_size=12),
)
_values = st.recursive(
    _scalars.filter(lambda v: v is not None),
    lambda inner: st.one_of(
        st.lists(inner, max_size=3), st.dictionaries(st.text(max_size=8), inner, max_size=3)
    ),
    max_leaves=6,
)
_GOOD = {
    "sensors": {**{r: f"{r}.csv" for r in field.ROLES}, "gps": "gps.csv"},
    "vehicle": {"M": 13700.0, "D": 4.85, "gps_offset": 0.0},
    "bridge": {"start": [36.08, 140.1], "end": [36.0802, 140.1002], "length": 28.6},
    "preprocess": {"rate": 1000.0, "stationary": [0.0, 5.0], "lead": 10.0},
}


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    section=st.sampled_from(sorted(_GOOD)),
    key=st.one_of(
        st.sampled_from(["M", "D", "start", "end", "length", "rate", "stationary", "gps", "lead", "demean"]),
        st.text(max_size=6),
    ),
    value=_values,
    drop=st.booleans(),
)
def test_parse_session_garbage_gives_input_error(section, key, value, drop):
    data = json.loads(json.dumps(_GOOD))
    if drop:
        data[section].pop(key, None)
    else:
        data[section][key] = value
    try:
        spec = parse_session(data, "s.toml", Path(tempfile.gettempdir()))
    except InputError as exc:
        assert str(exc).startswith("s.toml")
    else:
        assert spec.bridge.length > 0 and spec.options.rate > 0


@settings(max_examples=100, deadline=None)
@given(st.dictionaries(st.text(max_size=10), _values, max_size=5))
def test_parse_session_random_tables(data):
    with pytest.raises(InputError):
        parse_session(data, "s.toml")


@settings(max_examples=120, deadline=None)
@given(st.text(max_size=300))
def test_read_session_garbage_toml(text):
    with tempfile.TemporaryDirectory() as d:
        p = Path(d) / "session.toml"
        p.write_text(text, encoding="utf-8")
        with pytest.raises(InputError):
            read_session(p)


_cells = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True).map(repr),
    st.integers(-5, 5).map(str),
    st.sampled_from(["", "x", "1e400", "nan", "-0", "1_0", "0x1"]),
)


@settings(max_examples=150, deadline=None)
@given(
    header=st.sampled_from(
        [["t", "ax", "ay", "az"], ["t", "lat", "lon"], ["t", "lat", "lon", "speed"], ["t", "az"], ["a"]]
    ),
    rows=st.lists(st.lists(_cells, min_size=1, max_size=5), max_size=8),
    monotone=st.booleans(),
)
def test_csv_readers_garbage_gives_input_error(header, rows, monotone):
    from vbisi.io.sessions import read_bridge_acc

    if monotone:  # mostly-valid numbers, to reach the log checks behind the CSV parser
        rows = [[str(0.1 * i), *r[1:]] for i, r in enumerate(rows)]
    text = ",".join(header) + "\n" + "".join(",".join(r) + "\n" for r in rows)
    with tempfile.TemporaryDirectory() as d:
        p = Path(d) / "log.csv"
        p.write_text(text, encoding="utf-8")
        for reader in (read_sensor, read_gps, read_bridge_acc):
            try:
                reader(p)
            except InputError as exc:
                assert str(exc).startswith(str(p))


@settings(max_examples=100, deadline=None)
@given(
    t=st.lists(st.one_of(st.floats(-1e6, 1e6), st.just(float("nan"))), max_size=12),
    lat=st.one_of(st.floats(-200, 200), st.just(float("nan"))),
)
def test_logs_garbage_arrays_give_input_error(t, lat):
    t = np.asarray(t, dtype=float)
    try:
        field.GpsLog(t, np.full(t.size, lat), np.full(t.size, 10.0), source="g.csv")
    except InputError:
        pass
    try:
        field.SensorLog(t, np.ones((t.size, 3)), source="a.csv")
    except InputError:
        pass
