"""`vbisi batch` reliability (issue 12): content hashes against stale results, exit codes, and a
worker killed in the middle of a batch.

Small runs (the paper's vehicle on a 10 m, 3-element bridge, ~1,400 rows) and a short
identification budget keep each batch to a few seconds, most of it the local cluster's start.
"""

from __future__ import annotations

import hashlib
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from conftest import small_scenario_text
from vbisi.app.batch import config_hash, file_hash
from vbisi.cli.commands import main
from vbisi.io.config import load_identification, load_scenario
from vbisi.io.templates import identification_template


def _scenario(noise_seed: int) -> str:
    return (
        small_scenario_text()
        .replace("noise_rms = 0.0", "noise_rms = 0.01")
        .replace("noise_seed = 0", f"noise_seed = {noise_seed}")
    )


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    root = tmp_path_factory.mktemp("batchrel")
    paths = []
    for i in range(6):
        d = root / f"sim{i}"
        d.mkdir()
        (d / "scenario.toml").write_text(_scenario(i + 1))
        assert main(["simulate", str(d / "scenario.toml"), "--out", str(d), "--quiet"]) == 0
        paths.append((d / "run.csv").rename(root / f"run{i}.csv"))
    sc = load_scenario(root / "sim0" / "scenario.toml")
    text = identification_template(sc.vehicle, sc.beam, prior_factor=1.1)
    (root / "id.toml").write_text(text.replace("max_evaluations = 20000", "max_evaluations = 40"))
    (root / "slow.toml").write_text(text.replace("max_evaluations = 20000", "max_evaluations = 400"))
    corrupt = root / "corrupt.csv"
    corrupt.write_text("t,x1,x2,acc_s1,acc_s2,acc_u1,acc_u2\n0,0,-4.85,0,0,0,0\n0.002,oops,0,0,0,0,0\n")
    return {
        "root": root,
        "runs": paths,
        "config": root / "id.toml",
        "slow": root / "slow.toml",
        "bad": corrupt,
    }


def batch(capsys, *argv):
    """``vbisi batch ARGV`` -> (status, what it printed: the summary on stdout, errors on stderr)."""
    code = main(["batch", *map(str, argv), "--workers", "1"])
    cap = capsys.readouterr()
    return code, cap.out + cap.err


def doc(out: Path, stem: str) -> dict:
    return json.loads((out / stem / "result.json").read_text())


def test_results_record_hashes_and_stale_results_are_recomputed(runs, tmp_path, capsys):
    out = tmp_path / "out"
    r0, r1 = tmp_path / "a.csv", tmp_path / "b.csv"
    r0.write_bytes(runs["runs"][0].read_bytes())
    r1.write_bytes(runs["runs"][1].read_bytes())
    cfg = tmp_path / "id.toml"
    cfg.write_text(runs["config"].read_text())
    code, err = batch(capsys, r0, r1, "--config", cfg, "--out", out, "--joint")
    assert code == 0, err
    want_cfg = config_hash(load_identification(cfg))
    for stem, path in (("a", r0), ("b", r1)):
        h = doc(out, stem)["hashes"]
        assert h == {"run": hashlib.sha256(path.read_bytes()).hexdigest(), "config": want_cfg}
    assert doc(out, "joint")["hashes"]["runs"] == {"a": file_hash(r0), "b": file_hash(r1)}
    mtime = {s: (out / s / "result.json").stat().st_mtime_ns for s in ("a", "b", "joint")}

    # the same inputs: everything reused, nothing stale
    code, err = batch(capsys, r0, r1, "--config", cfg, "--out", out, "--joint")
    assert code == 0 and "2 from an earlier batch, 0 stale recomputed" in err, err
    assert {s: (out / s / "result.json").stat().st_mtime_ns for s in mtime} == mtime

    # another run under the same name: that run and the joint result are stale
    r1.write_bytes(runs["runs"][2].read_bytes())
    code, err = batch(capsys, r0, r1, "--config", cfg, "--out", out, "--joint")
    assert code == 0 and "1 from an earlier batch, 2 stale recomputed" in err, err
    assert (out / "a" / "result.json").stat().st_mtime_ns == mtime["a"]
    assert doc(out, "b")["hashes"]["run"] == file_hash(runs["runs"][2])
    assert doc(out, "joint")["hashes"]["runs"]["b"] == file_hash(runs["runs"][2])
    summary = json.loads((out / "summary.json").read_text())
    assert summary["counts"]["stale"] == 2 and summary["counts"]["resumed"] == 1
    assert [r["resumed"] for r in summary["runs"]] == [True, False]

    # another configuration, and a result without hashes (an older vbisi): all stale
    cfg.write_text(cfg.read_text().replace("max_evaluations = 40", "max_evaluations = 41"))
    d = doc(out, "a")
    del d["hashes"]
    (out / "a" / "result.json").write_text(json.dumps(d))
    code, err = batch(capsys, r0, r1, "--config", cfg, "--out", out)
    assert code == 0 and "0 from an earlier batch, 2 stale recomputed" in err, err
    for stem in ("a", "b"):
        d = doc(out, stem)
        assert d["config"]["method"]["max_evaluations"] == 41  # the settings asked for now
        assert d["hashes"]["config"] == config_hash(load_identification(cfg))


def test_exit_codes_none_some_all(runs, tmp_path, capsys):
    bad, off = runs["bad"], tmp_path / "never.csv"
    lines = runs["runs"][0].read_text().splitlines()
    off.write_text("\n".join(lines[:200]) + "\n")  # cut before the bridge: never crosses
    code, err = batch(capsys, bad, off, "--config", runs["config"], "--out", tmp_path / "none")
    assert code == 2, err
    rows = (tmp_path / "none" / "summary.csv").read_text()
    assert "oops" in rows and "both axles must cross the whole span" in rows  # reasons kept
    code, err = batch(capsys, runs["runs"][0], bad, "--config", runs["config"], "--out", tmp_path / "some")
    assert code == 3, err
    assert "corrupt: failed:" in err
    summary = json.loads((tmp_path / "some" / "summary.json").read_text())
    assert summary["exit_status"] == 3 and summary["counts"]["failed"] == 1
    assert (
        summary["runs"][0]["status"] in ("ok", "not_converged") and summary["runs"][1]["status"] == "failed"
    )
    # bad input before any work is 2 as well
    code, err = batch(capsys, runs["runs"][0], "--config", tmp_path / "missing.toml", "--out", tmp_path / "x")
    assert code == 2 and err.count("\n") == 1 and not (tmp_path / "x").exists()


def test_batch_help_documents_the_exit_codes(capsys):
    assert main(["batch", "--help"]) == 0
    text = " ".join(capsys.readouterr().out.split())
    assert "Exit status: 0 every run" in text and "3 some failed" in text and "2 none has a result" in text


# --------------------------------------------------------------------------------------------
# a worker killed in the middle of a batch
# --------------------------------------------------------------------------------------------


def _children(pid: int) -> list[int]:
    """Child processes of ``pid``, whichever of its threads started them."""
    found = []
    for task in Path(f"/proc/{pid}/task").glob("*"):
        try:
            found += [int(c) for c in (task / "children").read_text().split()]
        except OSError:
            continue
    return found


def _workers(pid: int) -> list[int]:
    """Dask worker processes under a client process (multiprocessing spawn children)."""
    found, todo = [], _children(pid)
    while todo:
        c = todo.pop()
        try:
            cmd = Path(f"/proc/{c}/cmdline").read_bytes().replace(b"\0", b" ")
        except OSError:
            continue
        if b"spawn_main" in cmd or b"forkserver" in cmd:
            found.append(c)
        todo.extend(_children(c))
    return found


@pytest.mark.slow  # ~25 s: two local clusters of two workers and six identifications
@pytest.mark.skipif(not Path("/proc/self/task").is_dir(), reason="needs Linux /proc")
def test_a_worker_killed_mid_batch_leaves_whole_results_and_a_rerun_completes(runs, tmp_path):
    out = tmp_path / "out"
    argv = [sys.executable, "-m", "vbisi.cli", "batch", *map(str, runs["runs"])]
    argv += ["--config", str(runs["slow"]), "--out", str(out), "--workers", "2", "--quiet"]
    proc = subprocess.Popen(argv, stderr=subprocess.PIPE, text=True)
    killed = None
    try:
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline and proc.poll() is None:
            if list(out.glob("*/result.json")):  # the workers are busy with the next runs
                workers = _workers(proc.pid)
                if workers:
                    killed = workers[0]
                    os.kill(killed, signal.SIGKILL)
                    break
            time.sleep(0.05)
        _, err = proc.communicate(timeout=180)
    finally:
        if proc.poll() is None:
            proc.kill()
    if killed is None:
        pytest.skip("the batch finished before a worker could be killed")
    assert proc.returncode in (0, 3), err  # the killed worker's task is retried or reported
    assert "Traceback" not in err
    stems = [p.stem for p in runs["runs"]]
    by_stem = {p.stem: p for p in runs["runs"]}

    def whole() -> set[str]:
        done = set()
        for stem in stems:
            folder = out / stem
            if folder.exists():
                assert not list(folder.glob(".*")), list(folder.glob(".*"))  # no temporary left
            if (folder / "result.json").exists():
                d = doc(out, stem)  # parses: written whole
                assert d["hashes"]["run"] == file_hash(by_stem[stem])
                assert sorted(p.name for p in folder.iterdir()) == ["bridge.csv", "result.json", "road.csv"]
                done.add(stem)
        return done

    first = whole()
    code = main(
        ["batch", *map(str, runs["runs"]), "--config", str(runs["slow"]), "--out", str(out), "--quiet"]
    )
    assert code == 0
    assert whole() == set(stems)
    summary = json.loads((out / "summary.json").read_text())
    assert [r["stem"] for r in summary["runs"]] == stems  # every result once
    resumed = {r["stem"] for r in summary["runs"] if r["resumed"]}
    assert resumed == first  # what the first batch finished is reused, the rest recomputed
