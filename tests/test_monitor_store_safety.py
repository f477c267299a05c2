"""The monitoring store in a shared deployment (issue 26): a store path is a path, foreign
databases are refused untouched, reads never create or migrate, first writers do not race,
what is stored is plausible and what is printed from a store is escaped.

Every case runs the real command (:func:`vbisi.cli.commands.main`, or a fresh process where
processes race or a mount must be read-only) and checks the files around it before and after.
"""

from __future__ import annotations

import datetime as dt
import hashlib
import json
import os
import shutil
import sqlite3
import subprocess
import sys
from pathlib import Path

import pytest

from test_monitor_store import write_result
from vbisi.cli.commands import main
from vbisi.monitor.store import SCHEMA_VERSION, Store

SRC = str(Path(__file__).resolve().parents[1] / "src")


def tree(root: Path) -> dict[str, tuple[int, int, str]]:
    """Every file under ``root``: (size, mtime_ns, sha256) by relative path."""
    out = {}
    for p in sorted(root.rglob("*")):
        if p.is_file():
            st = p.stat()
            out[str(p.relative_to(root))] = (
                st.st_size,
                st.st_mtime_ns,
                hashlib.sha256(p.read_bytes()).hexdigest(),
            )
    return out


def one_error(capsys, *needles: str) -> str:
    """The command's stderr: exactly one line ``vbisi: error: ...`` holding every needle."""
    err = capsys.readouterr().err
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert lines[0].startswith("vbisi: error: ") and "Traceback" not in err, err
    assert "\x1b" not in err and "\x07" not in err, err  # nothing raw reaches the terminal
    for n in needles:
        assert n in lines[0], lines[0]
    return lines[0]


@pytest.fixture
def result(tmp_path) -> Path:
    return write_result(tmp_path / "res" / "r0", bridge="B")


def reads(store: str, root: Path) -> dict[str, list[str]]:
    """Every command on a store (add of ``root/res/r0``, the read-only ones), by name."""
    (root / "out").mkdir(exist_ok=True)
    return {
        "add": ["monitor", "add", store, str(root / "res" / "r0"), "--quiet"],
        "list": ["monitor", "list", store],
        "trend": ["monitor", "trend", store, "--bridge", "B"],
        "check": ["monitor", "check", store, "--bridge", "B", "--baseline", "2024-01-01..2024-06-01"],
        "page": ["monitor", "page", store, "--bridge", "B", "--out", str(root / "out" / "page.html")],
    }


# -- item 3: a path is a path ---------------------------------------------------------------------

LITERAL_NAMES = [
    "sub%2F..%2F..%2Fescaped.db",
    "q?mode=ro.db",
    "a#frag.db",
    "x%3Fy.db",
    "mode=memory.db",
    "100%.db",
    "file:store.db",
    "sqlite:store.db",
]


@pytest.mark.parametrize("name", LITERAL_NAMES)
def test_a_store_path_is_taken_literally(tmp_path, result, monkeypatch, capsys, name):
    work = tmp_path / "work"
    work.mkdir()
    monkeypatch.chdir(work)
    before = tree(tmp_path)
    assert main(["monitor", "add", name, str(result), "--quiet"]) == 0
    assert sorted(os.listdir(work)) == sorted(
        n for n in os.listdir(work) if n == name or n.startswith(name + "-")
    )  # the file of that very name (and SQLite's -wal/-shm beside it), nothing else
    assert (work / name).is_file()
    after = tree(tmp_path)
    assert {k: v for k, v in after.items() if not k.startswith("work/")} == before  # nothing outside
    capsys.readouterr()
    assert main(["monitor", "list", name, "--json"]) == 0
    (row,) = json.loads(capsys.readouterr().out)
    assert row["bridge"] == "B" and row["crossings"] == 1


def test_a_url_needs_its_scheme(tmp_path, result, capsys):
    path = tmp_path / "u.db"
    assert main(["monitor", "add", f"sqlite:///{path}", str(result), "--quiet"]) == 0
    assert path.is_file()
    assert main(["monitor", "list", str(path), "--json"]) == 0
    assert json.loads(capsys.readouterr().out)[0]["crossings"] == 1


@pytest.mark.parametrize(
    "url", ["sqlite://", "sqlite:///:memory:", "sqlite+pysqlite://", "sqlite:///m?mode=memory"]
)
@pytest.mark.parametrize("command", ["add", "list"])
def test_an_in_memory_store_is_refused(tmp_path, result, capsys, url, command):
    argv = reads(url, tmp_path)[command]
    before = tree(tmp_path)
    assert main(argv) == 2
    one_error(capsys, "in-memory")
    assert tree(tmp_path) == before


# -- item 4: foreign databases are refused untouched ----------------------------------------------


def _foreign(path: Path, kind: str) -> None:
    con = sqlite3.connect(path)
    if kind == "notes":
        con.execute("CREATE TABLE notes (id INTEGER PRIMARY KEY, text TEXT)")
        con.execute("INSERT INTO notes (text) VALUES ('my notes')")
    elif kind == "bridges":  # a table of vbisi's name, not vbisi's
        con.execute("CREATE TABLE bridges (name TEXT, owner TEXT)")
        con.execute("INSERT INTO bridges VALUES ('Old Mill', 'county')")
    elif kind == "schema_version":  # another tool's version table
        con.execute("CREATE TABLE schema_version (major INTEGER, minor INTEGER)")
        con.execute("INSERT INTO schema_version VALUES (7, 1)")
    elif kind == "store+notes":  # a vbisi store someone added a table to
        con.close()
        with Store(path) as st:
            assert st.version == SCHEMA_VERSION
        con = sqlite3.connect(path)
        con.execute("PRAGMA journal_mode=DELETE")
        con.execute("CREATE TABLE notes (x)")
    con.commit()
    con.close()


@pytest.mark.parametrize("kind", ["notes", "bridges", "schema_version", "store+notes"])
@pytest.mark.parametrize("command", ["add", "list", "trend", "check", "page"])
def test_a_foreign_database_is_refused_untouched(tmp_path, result, capsys, kind, command):
    db = tmp_path / "other.db"
    _foreign(db, kind)
    argv = reads(str(db), tmp_path)[command]
    before = tree(tmp_path)
    assert main(argv) == 2
    one_error(capsys, str(db), "not a vbisi monitoring store", "untouched")
    assert tree(tmp_path) == before  # its bytes and mtime, and no journal, -wal or -shm beside it


@pytest.mark.parametrize("command", ["add", "list"])
def test_a_foreign_database_behind_a_sqlite_url_is_refused_untouched(tmp_path, result, capsys, command):
    db = tmp_path / "other.db"
    _foreign(db, "notes")
    argv = reads(f"sqlite:///{db}", tmp_path)[command]
    before = tree(tmp_path)
    assert main(argv) == 2
    one_error(capsys, "not a vbisi monitoring store")
    assert tree(tmp_path) == before


@pytest.mark.parametrize("command", ["list", "trend", "check"])
def test_a_read_of_a_missing_sqlite_url_creates_nothing(tmp_path, capsys, command):
    db = tmp_path / "missing.db"
    argv = reads(f"sqlite:///{db}", tmp_path)[command]
    before = tree(tmp_path)
    assert main(argv) == 2
    one_error(capsys, "no such store")
    assert tree(tmp_path) == before and not db.exists()


@pytest.mark.parametrize("name", ["EI_\x1b[2J", "f1_hz\n", "q" * 41])
def test_a_bad_quantity_name_is_refused(tmp_path, result, capsys, name):
    doc = json.loads((result / "result.json").read_text())
    doc["parameters"][name] = 1.0
    (result / "result.json").write_text(json.dumps(doc))
    assert main(["monitor", "add", str(tmp_path / "s.db"), str(result)]) == 2
    one_error(capsys, "result.json")
    assert not (tmp_path / "s.db").exists()


@pytest.mark.parametrize("command", ["list", "trend", "check"])
def test_reads_never_migrate_an_older_store(tmp_path, capsys, command):
    batch = tmp_path / "res"
    for i in range(3):
        write_result(batch / f"r{i}", time=f"2024-0{i + 1}-01", seed=i, bridge="B")
    db = tmp_path / "old.db"
    from vbisi.io.ingest import records_from_path

    with Store(db, target_version=1) as st:
        st.add(records_from_path(batch))
    st.close()
    argv = reads(str(db), tmp_path)[command]
    before = tree(tmp_path)
    rc = main(argv)
    assert rc in (0, 2)  # check: two baseline crossings may be too few; never a migration
    assert tree(tmp_path) == before
    con = sqlite3.connect(db)
    assert con.execute("SELECT max(version) FROM schema_version").fetchone() == (1,)
    con.close()
    if command == "list":
        assert "B " in capsys.readouterr().out


@pytest.mark.parametrize("command", ["list", "trend", "check", "page"])
def test_reads_of_an_empty_database_create_nothing(tmp_path, capsys, command):
    db = tmp_path / "empty.db"
    con = sqlite3.connect(db)
    con.execute("PRAGMA user_version = 1")  # a database file with no table
    con.close()
    argv = reads(str(db), tmp_path)[command]
    before = tree(tmp_path)
    assert main(argv) == 2
    one_error(capsys, "no vbisi tables")
    assert tree(tmp_path) == before


# -- item 6: concurrent first writers -------------------------------------------------------------


def _parallel_adds(tmp_path: Path, n: int) -> None:
    results = [
        write_result(tmp_path / "res" / f"r{i}", seed=i, time=f"2024-05-{i + 1:02d}T08:00:00Z", bridge="B")
        for i in range(n)
    ]
    db = tmp_path / "new.db"
    env = {**os.environ, "PYTHONPATH": SRC}
    procs = [
        subprocess.Popen(
            [sys.executable, "-m", "vbisi", "monitor", "add", str(db), str(r), "--quiet"],
            env=env,
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
        )
        for r in results
    ]
    outs = [(p.wait(timeout=300), p.stderr.read()) for p in procs]
    for p in procs:
        p.stdout.close()
        p.stderr.close()
    assert [rc for rc, _ in outs] == [0] * n, [e for _, e in outs]
    with Store(db, create=False) as st:
        assert st.bridge("B")["crossings"] == n
        assert st.version == SCHEMA_VERSION
    con = sqlite3.connect(db)
    assert con.execute("SELECT version FROM schema_version ORDER BY version").fetchall() == [
        (v,) for v in range(1, SCHEMA_VERSION + 1)
    ]
    con.close()


def test_parallel_first_writers_all_store(tmp_path):
    _parallel_adds(tmp_path, 6)


@pytest.mark.slow
@pytest.mark.parametrize("trial", range(20))
def test_parallel_first_writers_all_store_repeatedly(tmp_path, trial):
    _parallel_adds(tmp_path, 10)


def test_parallel_batch_store_openers_migrate_once(tmp_path):
    # `vbisi batch --store` opens the store (store_callback) before its runs: many at once
    _parallel_openers(tmp_path)


@pytest.mark.slow
@pytest.mark.parametrize("trial", range(20))
def test_parallel_batch_store_openers_migrate_once_repeatedly(tmp_path, trial):
    _parallel_openers(tmp_path)


def _parallel_openers(tmp_path: Path) -> None:
    db = tmp_path / "new.db"
    code = (
        "import sys; from vbisi.cli.monitor import store_callback; "
        "cb = store_callback(sys.argv[1]); print(cb.store.version)"
    )
    env = {**os.environ, "PYTHONPATH": SRC}
    procs = [
        subprocess.Popen([sys.executable, "-c", code, str(db)], env=env, stdout=subprocess.PIPE, text=True)
        for _ in range(6)
    ]
    outs = [(p.wait(timeout=300), p.stdout.read().strip()) for p in procs]
    for p in procs:
        p.stdout.close()
    assert outs == [(0, str(SCHEMA_VERSION))] * 6


# -- items 9 and 15: names --------------------------------------------------------------------------

BAD_NAMES = [
    "\x1b[31mred\x1b[0m",
    "two\nlines",
    "tab\there",
    "bell\x07",
    "\u202eevil",
    "nul\x00",
    "del\x7f",
    "csi\x9b2J",
    "zero\u200bwidth",
    "",
    "   ",
    "\u3000",
]


@pytest.mark.parametrize("name", BAD_NAMES, ids=[repr(n) for n in BAD_NAMES])
def test_a_bad_bridge_option_is_refused(tmp_path, result, capsys, name):
    before = tree(tmp_path)
    db = tmp_path / "s.db"
    assert main(["monitor", "add", str(db), str(result), "--bridge", name]) == 2
    one_error(capsys, "--bridge")
    assert tree(tmp_path) == before and not db.exists()


@pytest.mark.parametrize("key", ["bridge", "vehicle", "session"])
@pytest.mark.parametrize("name", ["\x1b]0;pwned\x07", "  "], ids=["osc", "blank"])
def test_a_bad_name_in_crossing_json_is_refused(tmp_path, result, capsys, key, name):
    meta = json.loads((result / "crossing.json").read_text())
    (result / "crossing.json").write_text(json.dumps({**meta, key: name}))
    before = tree(tmp_path)
    assert main(["monitor", "add", str(tmp_path / "s.db"), str(result)]) == 2
    one_error(capsys, "crossing.json", key)
    assert tree(tmp_path) == before


@pytest.mark.parametrize("option", ["--vehicle", "--session"])
def test_a_bad_vehicle_or_session_option_is_refused(tmp_path, result, capsys, option):
    assert main(["monitor", "add", str(tmp_path / "s.db"), str(result), option, "x\x1b[2J"]) == 2
    one_error(capsys, option)
    assert not (tmp_path / "s.db").exists()


def test_names_stored_by_another_writer_are_printed_escaped(tmp_path, capsys):
    # the Store API (or an older vbisi) may hold a raw escape: list and the errors escape it
    from vbisi.io.ingest import records_from_path

    db = tmp_path / "s.db"
    rec = records_from_path(write_result(tmp_path / "r", bridge="B"))[0]
    import dataclasses

    with Store(db) as st:
        st.add([dataclasses.replace(rec, bridge="\x1b[31mB\x1b[0m")])
    assert main(["monitor", "list", str(db)]) == 0
    out = capsys.readouterr().out
    assert "\x1b" not in out and "\\x1b[31mB\\x1b[0m" in out
    assert main(["monitor", "trend", str(db), "--bridge", "nope\x1b[0m"]) == 2
    one_error(capsys, "\\x1b[31mB")


# -- item 11: plausibility bounds ------------------------------------------------------------------


def _set(doc: dict, path: str, value) -> None:
    *head, last = path.split(".")
    for key in head:
        doc = doc[key]
    doc[last] = value


IMPLAUSIBLE = [
    ("uncertainty.derived.f1_hz.value", -3.0),
    ("uncertainty.derived.f1_hz.value", 0.0),
    ("uncertainty.derived.f1_hz.value", 1e30),
    ("uncertainty.derived.f1_hz.value", float("nan")),
    ("uncertainty.derived.f1_hz.value", float("inf")),
    ("parameters.EI_1", 0.0),
    ("parameters.EI_1", -5.5e10),
    ("parameters.EI_1", 1e30),
    ("parameters.rhoA", 0.0),
    ("parameters.rhoA", 1e30),
    ("parameters.d1", -2.0),
    ("parameters.d1", float("nan")),
    ("config.known.M", 0.0),
    ("config.known.M", -13700.0),
    ("config.known.M", 1e30),
    ("config.known.D", 0.0),
    ("config.known.length", -30.0),
    ("config.known.elements", 0),
]


@pytest.mark.parametrize(("key", "value"), IMPLAUSIBLE, ids=[f"{k}={v}" for k, v in IMPLAUSIBLE])
def test_implausible_values_are_refused(tmp_path, result, capsys, key, value):
    doc = json.loads((result / "result.json").read_text())
    _set(doc, key, value)
    (result / "result.json").write_text(json.dumps(doc))
    before = tree(tmp_path)
    assert main(["monitor", "add", str(tmp_path / "s.db"), str(result)]) == 2
    one_error(capsys, "result.json", key)
    assert tree(tmp_path) == before


def test_a_first_bridge_frequency_out_of_range_is_refused(tmp_path, result, capsys):
    doc = json.loads((result / "result.json").read_text())
    del doc["uncertainty"]["derived"]["f1_hz"]
    doc["bridge_frequencies_hz"] = [-3.0, 12.0]
    (result / "result.json").write_text(json.dumps(doc))
    assert main(["monitor", "add", str(tmp_path / "s.db"), str(result)]) == 2
    one_error(capsys, "bridge_frequencies_hz[0]", "plausible range")


# -- item 17: strings inside the uncertainty block -------------------------------------------------

MALFORMED = [
    ("uncertainty.derived.f1_hz.ci95", ["a", 3.2]),
    ("uncertainty.derived.f1_hz.ci95", "wide"),
    ("uncertainty.derived.f1_hz.ci95", [3.0]),
    ("uncertainty.derived.f1_hz.ci95", [3.2, 2.9]),
    ("uncertainty.derived.f1_hz.std_log", "0.1"),
    ("uncertainty.derived.f1_hz.std_log", -0.1),
    ("uncertainty.derived.f1_hz.value", "3.05"),
    ("uncertainty.parameters.EI_1.ci95", [None, 1e11]),
    ("uncertainty.parameters.EI_1", "large"),
    ("uncertainty.parameters", ["EI_1"]),
    ("uncertainty", "none"),
    ("parameters.EI_1", "5.5e10"),
    ("parameters.EI_1", True),
    ("config.known.M", "13.7 t"),
]


@pytest.mark.parametrize(("key", "value"), MALFORMED, ids=[f"{k}={v!r}" for k, v in MALFORMED])
def test_a_malformed_number_names_its_key(tmp_path, result, capsys, key, value):
    doc = json.loads((result / "result.json").read_text())
    _set(doc, key, value)
    (result / "result.json").write_text(json.dumps(doc))
    assert main(["monitor", "add", str(tmp_path / "s.db"), str(result)]) == 2
    one_error(capsys, "result.json", key)
    assert not (tmp_path / "s.db").exists()


# -- item 15: times -----------------------------------------------------------------------------------

_SOON = (dt.datetime.now(dt.UTC) + dt.timedelta(hours=12)).strftime("%Y-%m-%dT%H:%M:%SZ")
_LATE = (dt.datetime.now(dt.UTC) + dt.timedelta(days=3)).strftime("%Y-%m-%dT%H:%M:%SZ")


@pytest.mark.parametrize(
    "time",
    ["2099-01-01T00:00:00Z", _LATE, "1970-01-01T00:00:00Z", "1980-01-06"],
    ids=["2099", "now+3days", "unix-epoch", "gps-epoch"],  # fixed ids: xdist's workers compare them
)
@pytest.mark.parametrize("where", ["crossing.json", "--time"])
def test_a_crossing_time_outside_its_range_is_refused(tmp_path, result, capsys, time, where):
    argv = ["monitor", "add", str(tmp_path / "s.db"), str(result)]
    if where == "--time":
        argv += ["--time", time]
    else:
        (result / "crossing.json").write_text(json.dumps({"time": time, "bridge": "B"}))
    assert main(argv) == 2
    one_error(capsys, where)
    assert not (tmp_path / "s.db").exists()


def test_a_clock_a_little_ahead_is_tolerated(tmp_path, result, capsys):
    (result / "crossing.json").write_text(json.dumps({"time": _SOON, "bridge": "B"}))
    assert main(["monitor", "add", str(tmp_path / "s.db"), str(result), "--quiet"]) == 0


@pytest.mark.parametrize("store", ["sqlite://", "foreign.db", "missing/s.db"])
def test_batch_store_refuses_a_bad_store_before_any_work(tmp_path, capsys, monkeypatch, store):
    monkeypatch.chdir(tmp_path)
    _foreign(tmp_path / "foreign.db", "notes")
    run = tmp_path / "runs" / "r1.csv"
    run.parent.mkdir()
    run.write_text("t,x\n0,0\n")
    (run.parent / "crossing.json").write_text(json.dumps({"time": "2024-05-01T00:00:00Z", "bridge": "B"}))
    before = tree(tmp_path)
    assert main(["batch", str(run), "--config", "c.toml", "--out", "out", "--store", store]) == 2
    one_error(capsys, store.split("/")[0])
    assert tree(tmp_path) == before and not (tmp_path / "out").exists()


def test_batch_store_checks_names_and_times_before_any_work(tmp_path, capsys):
    run = tmp_path / "runs" / "r1.csv"
    run.parent.mkdir()
    run.write_text("t,x\n0,0\n")
    (run.parent / "crossing.json").write_text(json.dumps({"time": "2099-05-01T00:00:00Z", "bridge": "B"}))
    out = tmp_path / "out"
    argv = ["batch", str(run), "--config", str(tmp_path / "none.toml"), "--out", str(out), "--store"]
    assert main([*argv, str(tmp_path / "s.db")]) == 2
    one_error(capsys, "in the future")
    (run.parent / "crossing.json").write_text(json.dumps({"time": "2024-05-01T00:00:00Z"}))
    assert main([*argv, str(tmp_path / "s.db"), "--bridge", "\x1b[2J"]) == 2
    one_error(capsys, "--bridge", "control character")
    assert not out.exists() and not (tmp_path / "s.db").exists()


# -- item 17: write failures, read-only stores, a missing driver ------------------------------------


def test_a_full_disk_at_commit_is_one_line_and_the_store_stays(tmp_path, capsys, monkeypatch):
    db = tmp_path / "s.db"
    assert main(["monitor", "add", str(db), str(write_result(tmp_path / "a", bridge="B")), "--quiet"]) == 0
    big = write_result(tmp_path / "b", bridge="B", seed=1, ei=[5.5e10 + j for j in range(7)])
    doc = json.loads((big / "result.json").read_text())
    doc["fit_quality"] = {"note": "x" * 200_000}  # more pages than the disk has left
    (big / "result.json").write_text(json.dumps(doc))
    connect = sqlite3.connect

    def full(*args, **kwargs):  # SQLite's own SQLITE_FULL: no page may be added to the file
        con = connect(*args, **kwargs)
        (pages,) = con.execute("PRAGMA page_count").fetchone()
        con.execute(f"PRAGMA max_page_count = {pages + 1}")
        return con

    monkeypatch.setattr(sqlite3, "connect", full)
    assert main(["monitor", "add", str(db), str(big)]) == 2
    one_error(capsys, str(db), "cannot write the store", "full")
    monkeypatch.setattr(sqlite3, "connect", connect)
    assert main(["monitor", "list", str(db), "--json"]) == 0
    assert json.loads(capsys.readouterr().out)[0]["crossings"] == 1  # intact, the first crossing kept


def _read_only_mount_works() -> bool:
    if shutil.which("unshare") is None:
        return False
    probe = subprocess.run(
        ["unshare", "-m", "sh", "-c", "mount --bind / /mnt 2>/dev/null && echo ok"],
        capture_output=True,
        text=True,
        check=False,
    )
    return probe.stdout.strip() == "ok"


def _on_read_only_mount(folder: Path, *argv: str) -> subprocess.CompletedProcess:
    """``vbisi ARGV`` in a fresh process that sees ``folder`` mounted read-only."""
    cmd = " ".join(map(shlex_quote, [sys.executable, "-m", "vbisi", *argv]))
    d = shlex_quote(str(folder))
    script = f"mount --bind {d} {d} && mount -o remount,bind,ro {d} && {cmd}"
    env = {**os.environ, "PYTHONPATH": SRC}
    return subprocess.run(
        ["unshare", "-m", "sh", "-c", script], capture_output=True, text=True, env=env, check=False
    )


def shlex_quote(s: str) -> str:
    import shlex

    return shlex.quote(s)


read_only_mount = pytest.mark.skipif(
    not _read_only_mount_works(), reason="needs unshare -m (mount namespaces)"
)


@pytest.fixture
def stored(tmp_path) -> Path:
    """A folder with a store of two crossings (WAL mode, as vbisi writes it)."""
    folder = tmp_path / "ro"
    folder.mkdir()
    for i in range(4):
        write_result(tmp_path / "res" / f"r{i}", seed=i, time=f"2024-0{i + 1}-01T08:00:00Z", bridge="B")
    assert main(["monitor", "add", str(folder / "s.db"), str(tmp_path / "res"), "--quiet"]) == 0
    return folder


@read_only_mount
@pytest.mark.parametrize("command", ["list", "trend", "check"])
def test_reads_work_on_a_read_only_mount(tmp_path, stored, command):
    argv = reads(str(stored / "s.db"), tmp_path)[command]
    before = tree(tmp_path)
    p = _on_read_only_mount(stored, *argv)
    assert p.returncode in ((0, 2) if command == "check" else (0,)), p.stderr
    assert "Traceback" not in p.stderr and "unable to open" not in p.stderr
    if command != "check":
        assert ("B " if command == "list" else "2024-04-01T08:00:00") in p.stdout
    assert tree(tmp_path) == before


@read_only_mount
def test_add_to_a_store_on_a_read_only_mount_is_refused_up_front(tmp_path, stored):
    new = write_result(tmp_path / "res2" / "n", seed=9, bridge="B")
    before = tree(tmp_path)
    p = _on_read_only_mount(stored, "monitor", "add", str(stored / "s.db"), str(new))
    assert p.returncode == 2 and p.stderr.count("\n") == 1 and "read-only" in p.stderr, p.stderr
    assert tree(tmp_path) == before


@read_only_mount
def test_batch_store_on_a_read_only_mount_stops_before_any_work(tmp_path, stored):
    run = tmp_path / "runs" / "r1.csv"
    run.parent.mkdir()
    run.write_text("t,x\n0,0\n")
    (run.parent / "crossing.json").write_text(json.dumps({"time": "2024-05-01T00:00:00Z", "bridge": "B"}))
    out = tmp_path / "out"
    p = _on_read_only_mount(
        stored,
        "batch",
        str(run),
        "--config",
        str(tmp_path / "c.toml"),
        "--out",
        str(out),
        "--store",
        str(stored / "s.db"),
    )
    assert p.returncode == 2 and "read-only" in p.stderr and p.stderr.count("\n") == 1, p.stderr
    assert not out.exists()


def test_add_to_a_read_only_file_is_refused(tmp_path, result, capsys, monkeypatch):
    db = tmp_path / "s.db"
    assert main(["monitor", "add", str(db), str(result), "--quiet"]) == 0
    real = os.access
    monkeypatch.setattr(
        os, "access", lambda p, mode: False if Path(p) == db and mode == os.W_OK else real(p, mode)
    )
    before = tree(tmp_path)
    assert main(["monitor", "add", str(db), str(write_result(tmp_path / "n", seed=3, bridge="B"))]) == 2
    one_error(capsys, "read-only")
    after = tree(tmp_path)  # a read-only WAL file's read may leave -wal/-shm: the store unchanged
    assert after["s.db"] == before["s.db"]
    assert {k for k in after if not k.startswith(("n/", "s.db"))} == {
        k for k in before if not k.startswith("s.db")
    }


@pytest.mark.parametrize("command", ["add", "list"])
def test_postgresql_without_its_driver_says_what_to_install(tmp_path, result, capsys, monkeypatch, command):
    monkeypatch.setitem(sys.modules, "psycopg", None)  # import psycopg: ImportError
    monkeypatch.setitem(sys.modules, "psycopg2", None)
    assert main(reads("postgresql://u@127.0.0.1:1/db", tmp_path)[command]) == 2
    one_error(capsys, "pip install", "psycopg[binary]")


# -- usability: a batch made in another folder -------------------------------------------------------


@pytest.mark.parametrize("decoy", [False, True])
def test_a_batch_made_elsewhere_finds_its_runs(tmp_path, capsys, monkeypatch, decoy):
    proj = tmp_path / "proj"
    run = proj / "data" / "r1.csv"
    run.parent.mkdir(parents=True)
    run.write_text("t,x1\n0,1\n")
    (run.parent / "crossing.json").write_text(
        json.dumps({"time": "2024-03-01T10:00:00Z", "bridge": "Mill", "temperature": 4.5})
    )
    res = write_result(proj / "results" / "b1" / "r1", with_run=False)
    (res / "crossing.json").unlink()
    doc = json.loads((res / "result.json").read_text())
    doc["run"] = "data/r1.csv"  # as `vbisi batch data/r1.csv --out results/b1` in proj records it
    doc["hashes"] = {"run": hashlib.sha256(run.read_bytes()).hexdigest(), "config": "c" * 64}
    (res / "result.json").write_text(json.dumps(doc))
    if decoy:  # a file of that name nearer the batch, with other bytes: not the run
        (proj / "results" / "data").mkdir()
        (proj / "results" / "data" / "r1.csv").write_text("t,x1\n0,2\n")
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    monkeypatch.chdir(elsewhere)
    assert main(["monitor", "add", "s.db", str(proj / "results" / "b1"), "--quiet"]) == 0
    assert main(["monitor", "list", "s.db", "--json"]) == 0
    (row,) = json.loads(capsys.readouterr().out)
    assert row["bridge"] == "Mill" and row["with_temperature"] == 1


# -- the same on PostgreSQL (skipped unless VBISI_TEST_POSTGRES_URL: .ci/postgres.sh) ---------------


@pytest.fixture
def pg_url(tmp_path):
    from test_monitor_store import make_store_url

    yield from make_store_url("postgresql", tmp_path)


def _pg_tables(url: str) -> set[str]:
    from sqlalchemy import create_engine, inspect

    eng = create_engine(url.replace("postgresql://", "postgresql+psycopg://", 1))
    try:
        return set(inspect(eng).get_table_names())
    finally:
        eng.dispose()


def _pg_exec(url: str, sql: str) -> None:
    from sqlalchemy import create_engine, text

    eng = create_engine(url.replace("postgresql://", "postgresql+psycopg://", 1))
    with eng.begin() as conn:
        conn.execute(text(sql))
    eng.dispose()


def test_postgresql_parallel_first_writers_all_store(tmp_path, pg_url):
    results = [
        write_result(tmp_path / "res" / f"r{i}", seed=i, time=f"2024-05-{i + 1:02d}T08:00:00Z", bridge="B")
        for i in range(6)
    ]
    env = {**os.environ, "PYTHONPATH": SRC}
    procs = [
        subprocess.Popen(
            [sys.executable, "-m", "vbisi", "monitor", "add", pg_url, str(r), "--quiet"],
            env=env,
            stderr=subprocess.PIPE,
            text=True,
        )
        for r in results
    ]
    outs = [(p.wait(timeout=300), p.stderr.read()) for p in procs]
    for p in procs:
        p.stderr.close()
    assert [rc for rc, _ in outs] == [0] * 6, [e for _, e in outs]
    with Store(pg_url, create=False) as st:
        assert st.bridge("B")["crossings"] == 6 and st.version == SCHEMA_VERSION


@pytest.mark.parametrize("command", ["list", "trend", "check", "page"])
def test_postgresql_reads_create_nothing(tmp_path, pg_url, capsys, command):
    assert main(reads(pg_url, tmp_path)[command]) == 2
    one_error(capsys, "no vbisi store here")
    assert _pg_tables(pg_url) == set()


@pytest.mark.parametrize("command", ["add", "list"])
def test_postgresql_a_table_of_vbisis_name_that_is_not_vbisis_is_refused(
    tmp_path, result, pg_url, capsys, command
):
    _pg_exec(pg_url, "CREATE TABLE bridges (name TEXT, owner TEXT)")
    assert main(reads(pg_url, tmp_path)[command]) == 2
    one_error(capsys, "not a vbisi monitoring store", "untouched")
    assert _pg_tables(pg_url) == {"bridges"}


def test_postgresql_other_applications_tables_are_left_alone(tmp_path, result, pg_url, capsys):
    _pg_exec(pg_url, "CREATE TABLE invoices (id INTEGER)")
    assert main(reads(pg_url, tmp_path)["add"]) == 0
    assert _pg_tables(pg_url) == {"invoices"} | {
        "schema_version",
        "bridges",
        "vehicles",
        "sessions",
        "crossings",
        "results",
    }


@pytest.mark.parametrize(("name", "value"), [("mu1/ku1", 8.4e-4), ("cs1/ku1", 2e-3), ("zeta1", 0.012)])
def test_a_derived_ratio_is_not_held_to_its_parts_bounds(tmp_path, result, capsys, name, value):
    # "mu*" bounds a mass mu1, not the ratio mu1/ku1 (a time squared) that a result derives
    doc = json.loads((result / "result.json").read_text())
    doc["uncertainty"]["derived"][name] = {"value": value, "std_log": 0.1, "ci95": [value * 0.8, value * 1.2]}
    (result / "result.json").write_text(json.dumps(doc))
    assert main(["monitor", "add", str(tmp_path / "s.db"), str(result), "--quiet"]) == 0


def test_an_immutable_store_is_read_and_refused_for_writing(tmp_path, stored, capsys):
    # chattr +i: root's permission checks pass, its writes fail (EPERM); os.access says so
    db = stored / "s.db"
    if shutil.which("chattr") is None or subprocess.run(["chattr", "+i", str(db)], check=False).returncode:
        pytest.skip("chattr +i is not supported here")
    try:
        new = write_result(tmp_path / "res2" / "n", seed=9, bridge="B")
        before = tree(tmp_path)
        assert main(["monitor", "add", str(db), str(new)]) == 2
        one_error(capsys, str(db), "read-only")
        assert main(["monitor", "list", str(db), "--json"]) == 0
        assert json.loads(capsys.readouterr().out)[0]["crossings"] == 4
        after = tree(tmp_path)  # the store's bytes unchanged (a read may leave -wal/-shm beside it)
        assert after["ro/s.db"] == before["ro/s.db"]
    finally:
        subprocess.run(["chattr", "-i", str(db)], check=False)
