"""Outputs stay outputs (issue 26, items 1, 2, 7, 8, 9, 10, 18 and batch progress).

Every name from input data is confined to ``--out``; an output never replaces an input; a
batch records the hash of the bytes its worker parsed; two batches on one ``--out`` are
refused by a lock; control characters in names are refused; only vbisi's own temporaries are
cleaned; ``monitor page`` refreshes its page and refuses a folder up front; a batch without a
terminal prints progress lines. Each case goes through ``vbisi.cli.commands.main`` (or a fresh
``vbisi`` process where concurrency matters) and checks that nothing outside ``--out`` changed.

Small runs (the paper's vehicle on a 10 m, 3-element bridge) and a 40-evaluation budget keep a
batch to a few seconds, most of it the local cluster's start; a batch whose runs are all
resumed starts no cluster and takes well under a second.
"""

from __future__ import annotations

import datetime as dt
import hashlib
import json
import os
import random
import shutil
import subprocess
import sys
import time
from pathlib import Path

import pytest

import vbisi.app.batch
from conftest import small_scenario_text
from test_monitor_store import write_result
from vbisi.app.batch_out import out_dir_lock, read_hashed, safe_stem
from vbisi.app.batch_out import unique_stems as _unique_stems
from vbisi.base.text import printable
from vbisi.cli.commands import main
from vbisi.errors import InputError
from vbisi.io.config import load_scenario
from vbisi.io.files import is_own_temporary
from vbisi.io.templates import identification_template

SRC = str(Path(vbisi.app.batch.__file__).resolve().parents[2])


# ---------------------------------------------------------------------------------------------
# Fixtures and helpers
# ---------------------------------------------------------------------------------------------


def _scenario(noise_seed: int, x_end: str = "12.0") -> str:
    return (
        small_scenario_text()
        .replace("noise_rms = 0.0", "noise_rms = 0.01")
        .replace("noise_seed = 0", f"noise_seed = {noise_seed}")
        .replace("x_end = 12.0", f"x_end = {x_end}")
    )


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    """Two small runs of different length (rows), an identification file, a finished batch."""
    root = tmp_path_factory.mktemp("secout")
    paths = []
    for i, x_end in enumerate(("12.0", "13.0")):
        d = root / f"sim{i}"
        d.mkdir()
        (d / "scenario.toml").write_text(_scenario(i + 1, x_end))
        assert main(["simulate", str(d / "scenario.toml"), "--out", str(d), "--quiet"]) == 0
        paths.append((d / "run.csv").rename(root / f"run{i}.csv"))
    sc = load_scenario(root / "sim0" / "scenario.toml")
    text = identification_template(sc.vehicle, sc.beam, prior_factor=1.1)
    (root / "id.toml").write_text(text.replace("max_evaluations = 20000", "max_evaluations = 40"))
    (root / "id2.toml").write_text(text.replace("max_evaluations = 20000", "max_evaluations = 41"))
    (root / "slow.toml").write_text(text.replace("max_evaluations = 20000", "max_evaluations = 400"))
    finished = root / "finished"
    argv = ["batch", *map(str, paths), "--config", str(root / "id.toml"), "--out", str(finished)]
    assert main([*argv, "--workers", "1", "--quiet"]) == 0
    names = {"config": "id.toml", "config2": "id2.toml", "slow": "slow.toml"}
    return {"root": root, "runs": paths, "finished": finished, **{k: root / v for k, v in names.items()}}


def tree(root: Path, skip: Path | None = None) -> dict[str, str]:
    """Every file and folder under ``root`` (but ``skip``) -> its SHA-256 (or "dir", "link")."""
    out = {}
    for p in sorted(root.rglob("*")):
        if skip is not None and (p == skip or skip in p.parents):
            continue
        rel = str(p.relative_to(root))
        if p.is_symlink():
            out[rel] = "link:" + os.readlink(p)
        elif p.is_dir():
            out[rel] = "dir"
        else:
            out[rel] = hashlib.sha256(p.read_bytes()).hexdigest()
    return out


def sha(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def run(capsys, *argv) -> tuple[int, str, str]:
    code = main([*map(str, argv)])
    cap = capsys.readouterr()
    return code, cap.out, cap.err


def one_error_line(err: str) -> str:
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("vbisi: error: "), err
    assert "\x1b" not in err and "\x07" not in err
    return lines[0]


def finished_copy(runs, tmp_path: Path) -> Path:
    """A copy of the finished batch: a batch of the same runs resumes every run (no cluster)."""
    out = tmp_path / "out"
    shutil.copytree(runs["finished"], out)
    return out


# ---------------------------------------------------------------------------------------------
# Item 1: result folders confined to --out
# ---------------------------------------------------------------------------------------------


def test_dot_named_runs_write_only_inside_out(runs, tmp_path, capsys):
    # `...csv` (stem ".."), `..csv` (stem "."), `.hidden.csv`: before, the first removed
    # OUT/../result.json as stale and wrote beside --out, the second into --out's root
    work = tmp_path / "w"
    for sub, name in (("a", "...csv"), ("b", "..csv"), ("c", ".hidden.csv")):
        (work / sub).mkdir(parents=True)
        shutil.copy(runs["runs"][0], work / sub / name)
    decoy = {"converged": True, "hashes": {"run": "0", "config": "0"}}
    (work / "result.json").write_text(json.dumps(decoy))  # OUT/../result.json
    out = work / "out"
    before = tree(tmp_path, skip=out)
    argv = [work / "a" / "...csv", work / "b" / "..csv", work / "c" / ".hidden.csv"]
    code, _, err = run(capsys, "batch", *argv, "--config", runs["config"], "--out", out, "--workers", 1,
                       "--quiet")  # fmt: skip
    assert code == 0, err
    assert tree(tmp_path, skip=out) == before  # the decoy is untouched, nothing written beside out
    assert sorted(p.name for p in out.iterdir()) == [
        "a-run",
        "b-run",
        "hidden",
        "summary.csv",
        "summary.json",
    ]
    for stem in ("a-run", "b-run", "hidden"):
        assert sorted(p.name for p in (out / stem).iterdir()) == ["bridge.csv", "result.json", "road.csv"]


STEM_CASES = ["..", ".", "...", "....", ".hidden", "..x", "a/b", "a\\b", "", ". .", ".-", "run"]


@pytest.mark.parametrize("stem", STEM_CASES)
def test_a_safe_stem_is_a_child_of_out(stem, tmp_path):
    name = safe_stem(stem)
    assert name and not name.startswith(".") and "/" not in name and "\\" not in name
    assert (tmp_path / name).resolve().parent == tmp_path.resolve()


@pytest.mark.parametrize(
    "names",
    [
        ["x/...csv", "y/...csv"],
        ["x/..csv", "x/...csv"],  # both "run" in one folder: one of them is refused as a repeat
        [".a/..csv", ".b/..csv"],
        ["x/.run.csv", "x/run.csv"],
    ],
)
def test_repeated_safe_stems_are_qualified_or_refused(names, tmp_path):
    paths = []
    for n in names:
        p = tmp_path / n
        p.parent.mkdir(parents=True, exist_ok=True)
        p.write_text("t\n")
        paths.append(p)
    try:
        stems = _unique_stems(paths)
    except InputError as exc:
        assert "share the result folder" in str(exc)
        return
    assert len(set(stems)) == len(stems)
    for s in stems:
        assert not s.startswith(".") and "/" not in s
        assert (tmp_path / s).resolve().parent == tmp_path.resolve()


def test_a_run_folder_that_is_a_symlink_out_of_out_is_refused(runs, tmp_path, capsys):
    out = tmp_path / "out"
    out.mkdir()
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    (elsewhere / "result.json").write_text("{}")
    (out / "run0").symlink_to(elsewhere)
    before = tree(tmp_path)
    code, _, err = run(capsys, "batch", runs["runs"][0], "--config", runs["config"], "--out", out)
    assert code == 2
    assert "symbolic link" in one_error_line(err)
    assert tree(tmp_path) == before


# ---------------------------------------------------------------------------------------------
# Item 9: control characters in names
# ---------------------------------------------------------------------------------------------

CONTROL = ["\x1b[31mred", "bell\x07", "cr\rx", "nl\nx", "rtl\u202etxt", "del\x7fx", "tab\tx"]


@pytest.mark.parametrize("bad", CONTROL)
def test_a_run_name_with_control_characters_is_refused(bad, runs, tmp_path, capsys):
    path = tmp_path / f"{bad}.csv"
    shutil.copy(runs["runs"][0], path)
    out = tmp_path / "out"
    before = tree(tmp_path)
    code, _, err = run(capsys, "batch", path, "--config", runs["config"], "--out", out)
    assert code == 2
    line = one_error_line(err)
    assert "control character" in line and bad not in line
    assert tree(tmp_path, skip=out) == before and not any(out.rglob("*"))


@pytest.mark.parametrize("bad", CONTROL[:3])
def test_a_missing_run_with_control_characters_is_named_escaped(bad, runs, tmp_path, capsys):
    code, _, err = run(
        capsys, "batch", tmp_path / f"{bad}.csv", "--config", runs["config"], "--out", tmp_path / "o"
    )
    assert code == 2
    line = one_error_line(err)
    assert "file not found" in line and bad not in line and printable(bad) in line


@pytest.mark.parametrize("bad", CONTROL)
def test_batch_store_bridge_with_control_characters_is_refused(bad, runs, tmp_path, capsys):
    out, store = tmp_path / "out", tmp_path / "s.sqlite"
    code, _, err = run(capsys, "batch", runs["runs"][0], "--config", runs["config"], "--out", out,
                       "--store", store, "--bridge", bad)  # fmt: skip
    assert code == 2
    line = one_error_line(err)
    assert "--bridge" in line and "control character" in line and bad not in line
    assert not store.exists()


@pytest.mark.parametrize("text", ["plain", "\x1b[2J", "a\x00b", "\u200bzero", "ok é ü"])
def test_printable_escapes_control_characters(text):
    shown = printable(text)
    assert all(c.isprintable() or c == " " for c in shown)
    if text.isprintable():
        assert shown == text


# ---------------------------------------------------------------------------------------------
# Item 2: outputs never overwrite inputs
# ---------------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def result_dir(runs):
    """`vbisi identify` of run0, with truth.json beside the run and a profiler file."""
    root = runs["root"] / "ident"
    root.mkdir()
    run_csv = root / "run.csv"
    shutil.copy(runs["runs"][0], run_csv)
    shutil.copy(runs["root"] / "sim0" / "truth.json", root / "truth.json")
    (root / "prof.csv").write_text("x,elevation\n0,0\n1,0.001\n2,0\n")
    res = root / "R"
    assert (
        main(["identify", str(run_csv), "--config", str(runs["config"]), "--out", str(res), "--quiet"]) == 0
    )
    return root


REPORT_CASES = {
    "result.json": lambda r: ([], r / "R" / "result.json"),
    "road.csv": lambda r: ([], r / "R" / "road.csv"),
    "bridge.csv": lambda r: ([], r / "R" / "bridge.csv"),
    "--run": lambda r: (["--run", r / "run.csv"], r / "run.csv"),
    "run from result.json": lambda r: ([], r / "run.csv"),
    "truth beside the run": lambda r: ([], r / "truth.json"),
    "--truth": lambda r: (["--truth", r / "truth.json"], r / "truth.json"),
    "--profiler": lambda r: (["--profiler", r / "prof.csv"], r / "prof.csv"),
    "symlink to result.json": lambda r: ([], r / "link.html"),
    "hard link to the run": lambda r: ([], r / "hard.html"),
}


@pytest.mark.parametrize("case", list(REPORT_CASES))
def test_report_refuses_to_overwrite_an_input(case, result_dir, tmp_path, capsys):
    work = tmp_path / "ident"
    shutil.copytree(result_dir, work, symlinks=True)
    doc = json.loads((work / "R" / "result.json").read_text())
    doc["run"] = str(work / "run.csv")  # the copy's run
    (work / "R" / "result.json").write_text(json.dumps(doc))
    (work / "link.html").symlink_to(work / "R" / "result.json")
    os.link(work / "run.csv", work / "hard.html")
    extra, out = REPORT_CASES[case](work)
    before = tree(tmp_path)
    code, _, err = run(capsys, "report", work / "R", "--out", out, *extra)
    assert code == 2, err
    assert "would overwrite the input" in one_error_line(err)
    assert tree(tmp_path) == before


def test_report_refreshes_its_own_page(result_dir, tmp_path, capsys):
    work = tmp_path / "ident"
    shutil.copytree(result_dir, work)
    for _ in range(2):
        code, _, err = run(capsys, "report", work / "R", "--quiet")
        assert code == 0, err
    assert (work / "R" / "report.html").stat().st_size > 1000


@pytest.mark.parametrize("where", ["summary.csv", "summary.json", "run1/result.json"])
def test_batch_refuses_a_run_or_config_it_would_overwrite(where, runs, tmp_path, capsys):
    out = tmp_path / "out"
    (out / "run1").mkdir(parents=True)
    target = out / where
    if where == "summary.json":  # the identification file at OUT/summary.json
        shutil.copy(runs["config"], target)
        argv = [runs["runs"][0], "--config", target]
    elif where == "summary.csv":  # a run named OUT/summary.csv
        shutil.copy(runs["runs"][0], target)
        argv = [target, "--config", runs["config"]]
    else:  # --config at OUT/run1/result.json, beside the run run1
        shutil.copy(runs["config"], target)
        argv = [runs["runs"][1], "--config", target]
    before = tree(tmp_path)
    code, _, err = run(capsys, "batch", *argv, "--out", out)
    assert code == 2
    assert "would overwrite the input" in one_error_line(err)
    assert tree(tmp_path) == before


@pytest.fixture(scope="module")
def store(tmp_path_factory):
    """A store of twelve crossings of bridge S over 2024."""
    root = tmp_path_factory.mktemp("secstore")
    for i in range(12):
        when = (dt.datetime(2024, 1, 15) + dt.timedelta(days=30 * i)).isoformat() + "Z"
        write_result(root / "b" / f"c{i:02d}", f1=3.05 + 0.001 * i, time=when, seed=i, bridge="S")
    path = root / "s.sqlite"
    assert main(["monitor", "add", str(path), str(root / "b"), "--quiet"]) == 0
    return path


@pytest.mark.parametrize("name", ["trend.json", "trend.png"])
def test_monitor_trend_out_refuses_to_overwrite_the_store(name, store, tmp_path, capsys):
    out = tmp_path / "d"
    out.mkdir()
    shutil.copy(store, out / name)
    before = tree(tmp_path)
    code, _, err = run(capsys, "monitor", "trend", out / name, "--bridge", "S", "--out", out)
    assert code == 2
    assert "would overwrite the input" in one_error_line(err)
    assert tree(tmp_path) == before


@pytest.mark.parametrize("url", [False, True])
def test_monitor_page_out_refuses_to_overwrite_the_store(url, store, tmp_path, capsys):
    page = tmp_path / "page.html"
    shutil.copy(store, page)
    location = f"sqlite:///{page}" if url else str(page)
    before = tree(tmp_path)
    code, _, err = run(capsys, "monitor", "page", location, "--bridge", "S", "--out", page)
    assert code == 2
    assert "would overwrite the input" in one_error_line(err)
    assert tree(tmp_path) == before


def test_monitor_trend_out_writes_beside_a_store_elsewhere(store, tmp_path, capsys):
    code, _, err = run(capsys, "monitor", "trend", store, "--bridge", "S", "--out", tmp_path / "d", "--json")
    assert code == 0, err
    assert sorted(p.name for p in (tmp_path / "d").iterdir()) == ["trend.json", "trend.png"]


# ---------------------------------------------------------------------------------------------
# Item 18: monitor page refreshes its page, refuses a folder up front
# ---------------------------------------------------------------------------------------------


def test_monitor_page_refreshes_an_existing_page(store, tmp_path, capsys):
    page = tmp_path / "page.html"
    for _ in range(2):
        code, _, err = run(capsys, "monitor", "page", store, "--bridge", "S", "--out", page, "--quiet")
        assert code == 0, err
    assert "<html" in page.read_text().lower()


@pytest.mark.parametrize("kind", ["folder", "missing folder"])
def test_monitor_page_refuses_a_wrong_out_before_any_work(kind, tmp_path, capsys):
    # the store does not exist: a check made up front names --out, not the store
    out = tmp_path / "page.html"
    if kind == "folder":
        out.mkdir()
    else:
        out = tmp_path / "nope" / "page.html"
    before = tree(tmp_path)
    code, _, err = run(capsys, "monitor", "page", tmp_path / "none.sqlite", "--bridge", "S", "--out", out)
    assert code == 2
    line = one_error_line(err)
    assert "--out" in line and "none.sqlite" not in line
    assert tree(tmp_path) == before


# ---------------------------------------------------------------------------------------------
# Item 10: only vbisi's own temporaries are cleaned
# ---------------------------------------------------------------------------------------------


def test_batch_cleans_its_own_temporaries_only(runs, tmp_path, capsys):
    out = tmp_path / "out"
    folder = out / "run0"
    folder.mkdir(parents=True)
    mine = [".result.json.abcd_123.tmp", ".road.csv.zz9yx8wv.tmp", ".bridge.csv.0a1b2c3d.tmp"]
    users = [
        ".draft.tmp",
        ".notes.tmp",
        ".result.json.tmp",
        ".result.json.toolongname.tmp",
        ".x.abcdefgh.tmp",
    ]
    for name in mine + users:
        (folder / name).write_text("x")
    code, _, err = run(capsys, "batch", runs["runs"][0], "--config", runs["config"], "--out", out,
                       "--workers", 1, "--quiet")  # fmt: skip
    assert code == 0, err
    left = sorted(p.name for p in folder.iterdir())
    assert left == sorted([*users, "bridge.csv", "result.json", "road.csv"])


@pytest.mark.parametrize(
    ("name", "own"),
    [
        (".result.json.abcd1234.tmp", True),
        (".road.csv.a_b_c_d_.tmp", True),
        (".joint.json.00000000.tmp", True),
        (".draft.tmp", False),
        (".result.json.ABCD1234.tmp", False),
        (".result.json.abc.tmp", False),
        (".result.json.abcd12345.tmp", False),
        ("result.json.abcd1234.tmp", False),
        (".summary.csv.abcd1234.tmp", False),
        (".result.jsonXabcd1234.tmp", False),
        (".result.json.abcd1234.tmp.bak", False),
    ],
)
def test_own_temporaries_are_the_atomic_writers_pattern(name, own):
    assert is_own_temporary(name, ("result.json", "road.csv", "bridge.csv", "joint.json")) is own


# ---------------------------------------------------------------------------------------------
# Item 7: the hash recorded is that of the bytes the worker parsed
# ---------------------------------------------------------------------------------------------


def _rows(path: Path) -> int:
    return sum(1 for line in path.read_text().splitlines()[1:] if line.strip())


def test_a_run_replaced_after_the_clients_look_records_the_parsed_files_hash(
    runs, tmp_path, capsys, monkeypatch
):
    # The file is replaced right after the client hashed it, before a worker reads it: the
    # result must record the replacement's hash (it is the replacement's result), so that
    # restoring the original makes it stale
    a, b = runs["runs"]
    path = tmp_path / "crossing.csv"
    shutil.copy(a, path)
    real = vbisi.app.batch.file_hash
    swapped = []

    def hash_then_swap(p):
        h = real(p)
        if Path(p) == path and not swapped:
            swapped.append(True)
            shutil.copy(b, path)
        return h

    monkeypatch.setattr(vbisi.app.batch, "file_hash", hash_then_swap)
    out = tmp_path / "out"
    code, _, err = run(
        capsys, "batch", path, "--config", runs["config"], "--out", out, "--workers", 1, "--quiet"
    )
    assert code == 0, err
    doc = json.loads((out / "crossing" / "result.json").read_text())
    assert doc["hashes"]["run"] == sha(b)
    assert _rows(out / "crossing" / "bridge.csv") == _rows(b) != _rows(a)
    monkeypatch.setattr(vbisi.app.batch, "file_hash", real)
    shutil.copy(a, path)  # restored: the result is stale and recomputed from the original
    code, outp, err = run(capsys, "batch", path, "--config", runs["config"], "--out", out, "--workers", 1)
    assert code == 0, err
    assert "1 stale recomputed" in outp
    doc = json.loads((out / "crossing" / "result.json").read_text())
    assert doc["hashes"]["run"] == sha(a) and _rows(out / "crossing" / "bridge.csv") == _rows(a)


@pytest.mark.parametrize("how", ["rewrite", "replace", "append", "truncate"])
def test_a_file_that_changes_while_it_is_read_is_refused(how, runs, tmp_path):
    path = tmp_path / "r.csv"
    shutil.copy(runs["runs"][0], path)

    def read(p):
        data = p.read_bytes()
        if how == "rewrite":
            p.write_bytes(data.replace(b"0", b"1", 1))
        elif how == "replace":
            tmp = tmp_path / "new.csv"
            shutil.copy(runs["runs"][1], tmp)
            os.replace(tmp, p)
        elif how == "append":
            with p.open("ab") as fh:
                fh.write(b"\n")
        else:
            p.write_bytes(data[: len(data) // 2])
        return data

    with pytest.raises(InputError, match="changed while it was read"):
        read_hashed(path, read)


def test_read_hashed_hashes_what_it_read(runs):
    data, h = read_hashed(runs["runs"][0], lambda p: p.read_bytes())
    assert h == hashlib.sha256(data).hexdigest()


# ---------------------------------------------------------------------------------------------
# Item 8: one batch at a time on one --out
# ---------------------------------------------------------------------------------------------


def test_a_second_batch_on_a_locked_out_is_refused_at_once(runs, tmp_path, capsys):
    out = finished_copy(runs, tmp_path)
    before = tree(tmp_path)
    with out_dir_lock(out):
        t0 = time.perf_counter()
        code, _, err = run(capsys, "batch", *runs["runs"], "--config", runs["config2"], "--out", out)
        assert time.perf_counter() - t0 < 5
    assert code == 2
    line = one_error_line(err)
    assert "another vbisi batch" in line and f"pid {os.getpid()}" in line
    assert tree(tmp_path, skip=out / ".vbisi.lock") == before
    assert not (out / ".vbisi.lock").exists()  # released


@pytest.mark.parametrize("content", ["999999999 somehost\n", "", "garbage", f"{2**22 + 12345} x\n"])
def test_a_stale_lock_is_taken_over(content, runs, tmp_path, capsys):
    out = finished_copy(runs, tmp_path)
    (out / ".vbisi.lock").write_text(content)  # left by a killed batch: no process holds it
    code, outp, err = run(capsys, "batch", *runs["runs"], "--config", runs["config"], "--out", out)
    assert code == 0, err
    assert "2 from an earlier batch" in outp
    assert not (out / ".vbisi.lock").exists()


def _vbisi(*argv) -> subprocess.Popen:
    env = {**os.environ, "PYTHONPATH": SRC + os.pathsep + os.environ.get("PYTHONPATH", "")}
    return subprocess.Popen(
        [sys.executable, "-m", "vbisi", *map(str, argv)],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env=env,
    )


def _two_batches(runs, tmp_path: Path) -> None:
    """A batch into --out, and while it runs a second with another configuration: the second is
    refused at once (exit 2, naming the first's pid) and the first's results are all there, of
    its own configuration (before, both ran and the first's results vanished)."""
    out = tmp_path / "out"
    first = _vbisi("batch", *runs["runs"], "--config", runs["slow"], "--out", out, "--workers", 1, "--quiet")
    deadline = time.monotonic() + 120
    lock = out / ".vbisi.lock"
    # the first holds its lock: the file has its pid, written once its flock is taken (waiting
    # for OUT alone let a loaded machine start the second between OUT and the lock)
    while not (lock.exists() and lock.read_bytes().startswith(f"{first.pid} ".encode())):
        assert first.poll() is None and time.monotonic() < deadline, first.stderr.read()
        time.sleep(0.02)
    second = _vbisi(
        "batch", *runs["runs"], "--config", runs["config2"], "--out", out, "--workers", 1, "--quiet"
    )
    code2, err2 = second.wait(timeout=300), second.stderr.read()
    code1, err1 = first.wait(timeout=300), first.stderr.read()
    for p in (first, second):
        p.stdout.close()
        p.stderr.close()
    assert (code1, code2) == (0, 2), (err1, err2)
    assert f"another vbisi batch (pid {first.pid})" in err2 and len(err2.strip().splitlines()) == 1, err2
    from vbisi.app.batch import config_hash
    from vbisi.io.config import load_identification

    want = config_hash(load_identification(runs["slow"]))
    summary = json.loads((out / "summary.json").read_text())
    assert summary["counts"]["total"] == 2 and summary["counts"]["failed"] == 0
    for stem in ("run0", "run1"):
        assert json.loads((out / stem / "result.json").read_text())["hashes"]["config"] == want
    assert not (out / ".vbisi.lock").exists()


def test_two_batches_on_one_out_quick(runs, tmp_path):
    _two_batches(runs, tmp_path)


@pytest.mark.slow
@pytest.mark.parametrize("rep", range(20))
def test_two_batches_on_one_out_repeated(rep, runs, tmp_path):
    _two_batches(runs, tmp_path)


@pytest.mark.slow
@pytest.mark.parametrize("rep", range(20))
def test_a_run_replaced_during_a_batch_repeated(rep, runs, tmp_path):
    # The file is swapped at a random moment of a batch in another process: the result (if
    # any) is that of the bytes whose hash it records, and a rerun after restoring the first
    # file keeps no result of the other
    a, b = runs["runs"]
    path = tmp_path / "crossing.csv"
    shutil.copy(a, path)
    out = tmp_path / "out"
    proc = _vbisi("batch", path, "--config", runs["config"], "--out", out, "--workers", 1, "--quiet")
    time.sleep(random.Random(rep).uniform(0.0, 4.0))
    tmp = tmp_path / "new.csv"
    shutil.copy(b, tmp)
    os.replace(tmp, path)
    code = proc.wait(timeout=300)
    err = proc.stderr.read()
    proc.stdout.close()
    proc.stderr.close()
    assert code in (0, 2), err
    rows = {sha(a): _rows(a), sha(b): _rows(b)}
    marker = out / "crossing" / "result.json"
    if marker.exists():
        doc = json.loads(marker.read_text())
        assert _rows(out / "crossing" / "bridge.csv") == rows[doc["hashes"]["run"]]
    shutil.copy(a, path)
    assert main(["batch", str(path), "--config", str(runs["config"]), "--out", str(out), "--workers", "1",
                 "--quiet"]) == 0  # fmt: skip
    doc = json.loads(marker.read_text())
    assert doc["hashes"]["run"] == sha(a) and _rows(out / "crossing" / "bridge.csv") == _rows(a)


# ---------------------------------------------------------------------------------------------
# Progress without a terminal
# ---------------------------------------------------------------------------------------------


def test_a_batch_without_a_terminal_prints_progress_lines(runs, tmp_path, capsys):
    out = finished_copy(runs, tmp_path)
    code, outp, err = run(capsys, "batch", *runs["runs"], "--config", runs["config"], "--out", out)
    assert code == 0
    lines = err.strip().splitlines()
    assert (
        lines == [line for line in lines if line.startswith("vbisi batch: ") and "runs done" in line]
        and len(lines) == 2
    ), err
    assert lines[-1].startswith("vbisi batch: 2/2 runs done (") and "0 failed)" in lines[-1]
    assert "vbisi batch: 2 runs" in outp  # the summary still on stdout


def test_quiet_silences_the_progress_lines(runs, tmp_path, capsys):
    out = finished_copy(runs, tmp_path)
    code, outp, err = run(capsys, "batch", *runs["runs"], "--config", runs["config"], "--out", out, "--quiet")
    assert code == 0 and outp == "" and err == ""


@pytest.mark.parametrize(("total", "expect"), [(1, 1), (5, 5), (40, 20), (50, 17), (480, 20), (1000, 20)])
def test_progress_lines_every_nth_run(total, expect):
    import io

    from vbisi.app.batch import RunRecord
    from vbisi.cli.batch import ProgressLines

    buf = io.StringIO()
    lines = ProgressLines(total, buf)
    for done in range(1, total + 1):
        lines.update(RunRecord(f"r{done}", "", "ok"), done)
    text = buf.getvalue().splitlines()
    assert len(text) == expect and text[-1].startswith(f"vbisi batch: {total}/{total} runs done")
