"""``vbisi preprocess`` writes ``crossing_NN/crossing.json``: field data reach the monitoring store.

docs/interface.md ("Raw field data", "Monitoring"): ``direction`` is 1 for a crossing driven from
``[bridge] start`` to ``end`` and -1 the other way; ``time`` is ``[session] clock_epoch`` plus the
crossing's entry on the GPS clock; the names come from ``session.toml``. A crossing of a bridge
whose stiffness varies along it must land in the store in the bridge's frame whichever way the
session file orients the bridge. Truth: the scenario's element stiffnesses and the simulated
run's constant-speed closed form (entry time), never the preprocessing itself.
"""

from __future__ import annotations

import datetime as dt
import json
import re
import shutil
import tomllib
from pathlib import Path

import numpy as np
import pytest

from vbisi.cli.commands import _preset_text, main
from vbisi.io.files import read_csv_columns
from vbisi.io.sidecars import SIDECAR_KEYS
from vbisi.monitor.store import open_store

# soft at the start end, stiff at the far end: a mirrored store would show it reversed
EI_TRUE = [2.75e10, 4.0e10, 5.0e10, 5.5e10, 5.5e10, 6.0e10, 7.0e10]
EPOCH_UTC = dt.datetime(2024, 5, 1, 8, 0, 0)


@pytest.fixture(scope="module")
def raw(tmp_path_factory):
    """A simulated raw session (``vbisi simulate --raw``) of a bridge with EI varying along it."""
    root = tmp_path_factory.mktemp("crossing_json")
    text = _preset_text("paper")
    assert "EI = 5.5e10 " in text
    scenario = root / "scenario.toml"
    scenario.write_text(text.replace("EI = 5.5e10 ", f"EI = {EI_TRUE} ", 1))
    assert main(["simulate", str(scenario), "--raw", "--out", str(root / "raw"), "--quiet"]) == 0
    truth = json.loads((root / "raw" / "truth.json").read_text())
    assert truth["scenario"]["bridge"]["EI"] == pytest.approx(EI_TRUE)
    return root / "raw"


def _session(
    raw: Path, dst: Path, *, swap: bool = False, bridge_name: str | None = None, session: str = ""
) -> Path:
    """A copy of the session; ``swap``: ``[bridge] start`` and ``end`` exchanged."""
    shutil.copytree(raw, dst)
    p = dst / "session.toml"
    text = p.read_text()
    if swap:
        start = re.search(r"^start = (\[[^\]]*\])", text, re.M).group(1)
        end = re.search(r"^end = (\[[^\]]*\])", text, re.M).group(1)
        text = text.replace(f"start = {start}", "start = END", 1).replace(f"end = {end}", f"end = {start}", 1)
        text = text.replace("start = END", f"start = {end}", 1)
    if bridge_name is not None:
        text = text.replace("[bridge]\n", f'[bridge]\nname = "{bridge_name}"\n', 1)
    p.write_text(text + session)
    return p


def _preprocess(capsys, session_toml: Path, out: Path) -> str:
    assert main(["preprocess", str(session_toml), "--out", str(out)]) == 0, capsys.readouterr().err
    return capsys.readouterr().out  # the summary: stdout


def _t_enter_true(raw: Path) -> float:
    """Session time the front axle reaches x = 0: the run starts at x_start at constant speed."""
    run = json.loads((raw / "truth.json").read_text())["scenario"]["run"]
    t_move = json.loads((raw / "synthesis.json").read_text())["t_move"]
    return t_move + (0.0 - run["x_start"]) / run["speed"]


def _x1_error(raw: Path, pre: Path) -> float:
    """Largest difference of a preprocessed run's front-axle position from the simulated one's."""
    run = read_csv_columns(pre / "crossing_01" / "run.csv", ("t", "x1"))
    sim = read_csv_columns(raw / "run.csv", ("t", "x1"))
    t_start = json.loads((pre / "summary.json").read_text())["crossings"][0]["t_start"]
    t_move = json.loads((raw / "synthesis.json").read_text())["t_move"]
    ts = run["t"] + t_start - t_move
    inside = (ts >= sim["t"][0]) & (ts <= sim["t"][-1])
    assert inside.mean() > 0.9
    return float(np.max(np.abs(run["x1"][inside] - np.interp(ts[inside], sim["t"], sim["x1"]))))


def _truth_result(folder: Path, run_csv: Path) -> Path:
    """A result whose element stiffnesses are the truth in the run's own frame (x from where the
    vehicle drove onto the bridge), as a perfect identification of that run would give."""
    folder.mkdir(parents=True)
    params = {"d1": 2.18, "rhoA": 1.8e4, **{f"EI_{j + 1}": v for j, v in enumerate(EI_TRUE)}}
    doc = {
        "parameters": params,
        "objective": 0.0,
        "evaluations": 1,
        "converged": True,
        "bridge_frequencies_hz": [3.0],
        "config": {"known": {"M": 13700.0, "D": 4.85, "length": 30.0, "elements": len(EI_TRUE)}},
        "run": str(run_csv),
    }
    (folder / "result.json").write_text(json.dumps(doc))
    return folder


def _stored_ei(store: str, bridge: str) -> tuple[list[float], list[int]]:
    names = [f"EI_{j + 1}" for j in range(len(EI_TRUE))]
    with open_store(store) as st:
        cols = st.columns(bridge, names, converged_only=False)
        c = st.tables["crossings"]
        with st.engine.connect() as conn:
            directions = [row[0] for row in conn.execute(c.select().with_only_columns(c.c.direction))]
    assert len(cols["time"]) == 1
    return [float(cols[q]["value"][0]) for q in names], directions


EPOCH_TABLE = '\n[session]\nclock_epoch = "2024-05-01T10:00:00+02:00"\nname = "morning"\ntemperature = 12.5\n'


def test_forward_crossing_json_has_time_names_and_direction(raw, tmp_path, capsys):
    toml = _session(raw, tmp_path / "fwd", bridge_name="Matsumi", session=EPOCH_TABLE)
    out = tmp_path / "pre"
    err = _preprocess(capsys, toml, out)
    assert "entrance->exit (direction 1)" in err
    doc = json.loads((out / "crossing_01" / "crossing.json").read_text())
    assert set(doc) <= set(SIDECAR_KEYS)
    assert doc["direction"] == 1 and doc["bridge"] == "Matsumi"
    assert doc["session"] == "morning" and doc["temperature"] == 12.5
    assert doc["time"].endswith("Z")
    when = dt.datetime.fromisoformat(doc["time"]).replace(tzinfo=None)  # +02:00 converted to UTC
    t_enter = (when - EPOCH_UTC).total_seconds()
    assert t_enter == pytest.approx(_t_enter_true(raw), abs=0.05)
    assert doc["time"][:16] in err  # the printed summary gives the entry time
    summary = json.loads((out / "summary.json").read_text())
    assert summary["crossings"][0]["time"] == doc["time"]
    assert summary["crossings"][0]["direction"] == "entrance->exit"


def test_reverse_crossing_lands_in_the_bridge_frame(raw, tmp_path, capsys):
    # The same drive, once with the session file's bridge oriented as driven and once with
    # start and end exchanged: the second is a crossing from the exit (direction -1). Each
    # result holds the truth in its run's frame; the store must hold each in its session's
    # bridge frame, which for the exchanged file is the physical one reversed.
    stored = {}
    for name, swap in (("fwd", False), ("rev", True)):
        toml = _session(raw, tmp_path / name, swap=swap, bridge_name="Matsumi", session=EPOCH_TABLE)
        pre = tmp_path / f"pre_{name}"
        err = _preprocess(capsys, toml, pre)
        way = "exit->entrance (direction -1)" if swap else "entrance->exit (direction 1)"
        assert way in err
        summary = json.loads((pre / "summary.json").read_text())
        assert summary["crossings"][0]["direction"] == way.split()[0]
        # the run's x is the physical one (from where the vehicle drove on) either way
        assert _x1_error(raw, pre) < 0.75
        result = _truth_result(tmp_path / f"result_{name}", pre / "crossing_01" / "run.csv")
        store = str(tmp_path / f"{name}.sqlite")
        assert main(["monitor", "add", store, str(result)]) == 0, capsys.readouterr().err
        capsys.readouterr()
        stored[name] = _stored_ei(store, "Matsumi")
    ei_fwd, dir_fwd = stored["fwd"]
    ei_rev, dir_rev = stored["rev"]
    assert dir_fwd == [1] and dir_rev == [-1]
    np.testing.assert_allclose(ei_fwd, EI_TRUE, rtol=1e-12)
    np.testing.assert_allclose(ei_rev, EI_TRUE[::-1], rtol=1e-12)  # its bridge starts at the far end
    np.testing.assert_allclose(ei_rev[::-1], ei_fwd, rtol=1e-12)  # one physical bridge


def test_batch_store_takes_preprocessed_reverse_runs(raw, tmp_path, capsys):
    # the whole path a user types: preprocess, then batch with --store (a short identification)
    toml = _session(raw, tmp_path / "rev", swap=True, bridge_name="Matsumi", session=EPOCH_TABLE)
    pre = tmp_path / "pre"
    _preprocess(capsys, toml, pre)
    cfg = (raw / "identification.toml").read_text()
    assert "max_evaluations = 20000" in cfg
    cfg = cfg.replace("max_evaluations = 20000", "max_evaluations = 40", 1)
    cfg = re.sub(r'^optimizer = "[a-z-]+"', 'optimizer = "least-squares"', cfg, count=1, flags=re.M)
    (tmp_path / "id.toml").write_text(cfg)
    store = str(tmp_path / "m.sqlite")
    argv = ["batch", str(pre / "crossing_01" / "run.csv"), "--config", str(tmp_path / "id.toml")]
    argv += ["--out", str(tmp_path / "batch"), "--store", store, "--workers", "1"]
    code = main(argv)
    out = capsys.readouterr().out
    assert code == 0, out
    assert "store: 1 crossings added" in out
    (folder,) = [p.parent for p in (tmp_path / "batch").glob("*/result.json")]
    params = json.loads((folder / "result.json").read_text())["parameters"]
    ei, directions = _stored_ei(store, "Matsumi")
    assert directions == [-1]
    n = len(EI_TRUE)
    assert ei == pytest.approx([params[f"EI_{n - k}"] for k in range(n)], rel=1e-12)
    with open_store(store) as st:
        (when,) = st.columns("Matsumi", [], converged_only=False)["time"]
    cj = json.loads((pre / "crossing_01" / "crossing.json").read_text())
    assert when == dt.datetime.fromisoformat(cj["time"]).replace(tzinfo=None)


def test_without_an_epoch_the_store_says_what_is_missing(raw, tmp_path, capsys):
    toml = _session(raw, tmp_path / "plain")
    pre = tmp_path / "pre"
    err = _preprocess(capsys, toml, pre)
    assert "clock_epoch" in err
    assert json.loads((pre / "crossing_01" / "crossing.json").read_text()) == {"direction": 1}
    run = pre / "crossing_01" / "run.csv"
    argv = ["batch", str(run), "--config", str(raw / "identification.toml"), "--out", str(tmp_path / "b")]
    assert main([*argv, "--store", str(tmp_path / "m.sqlite"), "--bridge", "Matsumi"]) == 2
    lines = capsys.readouterr().err.strip().splitlines()
    assert len(lines) == 1, lines
    for frag in ("crossing.json has no 'time'", "[session] clock_epoch", "--time"):
        assert frag in lines[0], lines[0]
    assert not (tmp_path / "b").exists()
    result = _truth_result(tmp_path / "result", run)
    store = str(tmp_path / "a.sqlite")
    assert main(["monitor", "add", store, str(result), "--bridge", "Matsumi"]) == 2
    line = capsys.readouterr().err.strip()
    assert "time" in line and "--time" in line and "\n" not in line
    assert main(["monitor", "add", store, str(result), "--bridge", "Matsumi", "--time", "2024-05-01"]) == 0


@pytest.mark.parametrize(
    ("table", "needle"),
    [
        ('[session]\nclock_epoch = "yesterday"\n', "session.clock_epoch: not an ISO 8601 date-time"),
        ("[session]\nclock_epoch = 08:00:00\n", "session.clock_epoch: must be a date-time"),
        ("[session]\nclock_epoch = 1.7e9\n", "session.clock_epoch: must be a date-time"),
        ("[session]\nepoch = 2024-05-01T08:00:00Z\n", "session.epoch: unknown key"),
        ('[session]\nname = " "\n', "session.name: must be a non-empty name"),
        ("[session]\ntemperature = 290.0\n", "session.temperature: deg C between -90 and 90"),
        ("[session]\nclock_epoch = 9999-12-31T23:59:00Z\n", "session.clock_epoch: the GPS clock's t ="),
    ],
)
def test_bad_session_table_is_named(raw, tmp_path, capsys, table, needle):
    toml = _session(raw, tmp_path / "s", session="\n" + table)
    out = tmp_path / "out"
    assert main(["preprocess", str(toml), "--out", str(out)]) == 2
    lines = capsys.readouterr().err.strip().splitlines()
    assert len(lines) == 1 and "session.toml" in lines[0] and needle in lines[0], lines
    assert not out.exists()


def test_bridge_and_vehicle_names_are_checked(raw, tmp_path, capsys):
    toml = _session(raw, tmp_path / "s", bridge_name="")
    assert main(["preprocess", str(toml), "--out", str(tmp_path / "o")]) == 2
    assert "bridge.name: must be a non-empty name" in capsys.readouterr().err
    text = toml.read_text().replace('name = ""\n', "", 1).replace("[vehicle]\n", "[vehicle]\nname = 7\n", 1)
    toml.write_text(text)
    assert main(["preprocess", str(toml), "--out", str(tmp_path / "o")]) == 2
    assert "vehicle.name: must be a string" in capsys.readouterr().err


def test_a_date_alone_is_its_midnight_and_names_reach_crossing_json(raw, tmp_path, capsys):
    toml = _session(raw, tmp_path / "s", session="\n[session]\nclock_epoch = 2024-05-01\n")
    toml.write_text(toml.read_text().replace("[vehicle]\n", '[vehicle]\nname = "truck 3"\n', 1))
    out = tmp_path / "pre"
    _preprocess(capsys, toml, out)
    doc = json.loads((out / "crossing_01" / "crossing.json").read_text())
    assert doc["vehicle"] == "truck 3" and "bridge" not in doc and "session" not in doc
    when = dt.datetime.fromisoformat(doc["time"]).replace(tzinfo=None)
    assert (when - dt.datetime(2024, 5, 1)).total_seconds() == pytest.approx(_t_enter_true(raw), abs=0.05)
    assert tomllib.loads(toml.read_text())["session"]["clock_epoch"] == dt.date(2024, 5, 1)


# ---------------------------------------------------------------------------------------------
# why no crossing is complete (the stop's message), on tracks made by hand
# ---------------------------------------------------------------------------------------------


def _explain(t, s, v, gps_span):
    from vbisi.errors import InputError
    from vbisi.field.no_crossing import explain_no_crossing

    fallback = InputError("no complete crossing", source="gps.csv", field="speed")
    return explain_no_crossing(
        fallback, t, s, v, gps_span=gps_span, length=30.0, wheelbase=5.0, gps_offset=0.0, min_speed=1.0,
        sensors_source="session.toml",
    )  # fmt: skip


def test_explain_no_crossing_names_each_cause():
    # antenna = front axle, 10 m/s, at x = 0 when t = 10 s; a whole crossing needs x1 from < 0
    # to >= 35 m (t = 13.5 s)
    t = np.arange(0.0, 20.0, 0.01)
    s, v = 10.0 * (t - 10.0), np.full(t.size, 10.0)
    late = t < 11.0  # the GPS starts at 11 s, front axle at 10 m
    e = _explain(t, np.where(late, np.nan, s), np.where(late, np.nan, v), (11.0, 20.0))
    assert (e.source, e.field) == ("gps.csv", "t") and "first GPS fix (t = 11.00 s)" in e.reason
    early = t > 12.0  # the GPS ends at 12 s, rear axle at 15 m: it would leave at 13.5 s
    e = _explain(t, np.where(early, np.nan, s), np.where(early, np.nan, v), (0.0, 12.0))
    assert (e.source, e.field) == ("gps.csv", "t") and "last GPS fix (t = 12.00 s)" in e.reason
    assert "rear axle is at 15.0 m" in e.reason and "leave at about t = 13.50 s" in e.reason
    cut = t <= 12.0  # the accelerometers stop at 12 s
    e = _explain(t[cut], s[cut], v[cut], (0.0, 20.0))
    assert (e.source, e.field) == ("session.toml", "sensors") and "record ends at t = 12.00 s" in e.reason
    stop = np.where(t > 12.5, 0.0, v)  # the truck stops on the bridge at 12.5 s
    e = _explain(t, np.minimum(s, 25.0), stop, (0.0, 20.0))
    assert e.field == "speed" and "falls below min_speed = 1 m/s at t = 12.51 s" in e.reason
    # nothing gets onto the bridge: the caller's message stays
    e = _explain(t, s - 100.0, v, (0.0, 20.0))
    assert e.reason == "no complete crossing"
