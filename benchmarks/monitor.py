"""Speed of the monitoring store: adding a 100-run batch, trend and check over 10,000 crossings.

``python benchmarks/monitor.py [--store URL] [--crossings 10000] [--keep DIR]`` prints a table
(SQLite file in a temporary folder by default); ``--cli-only STORE`` times only the two commands
on a store this benchmark made (``--keep``). The 100-run batch is 100 folders, each with a real
``result.json`` (from one ``vbisi identify`` of a simulated crossing, made here) and its own
run file (hashed); the 10,000 crossings are added in batches of 500 through the same code.
"""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import datetime as dt
import io
import json
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from vbisi.app.monitoring import Period, check_bridge, trend_rows
from vbisi.io.ingest import records_from_path
from vbisi.monitor.store import Store


def _vbisi(*argv: str) -> str:
    from vbisi.cli.commands import main

    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        if main(list(argv)) not in (0, 4, 5):  # monitor check: 4 CHANGE, 5 CONFOUNDED
            raise RuntimeError(f"vbisi {' '.join(argv)} failed")
    return buf.getvalue()


def _command(argv: list[str], pycache: Path) -> None:
    """``vbisi monitor ARGV`` in a fresh interpreter (the console script's own entry point).

    Compiled modules are kept under ``pycache`` (``PYTHONPYCACHEPREFIX``) as an installed
    package keeps them, also where ``PYTHONDONTWRITEBYTECODE`` is set: the first run compiles.
    """
    # monitor check's 4 (CHANGE) and 5 (CONFOUNDED) are verdicts, not failures
    code = (
        "import sys; from vbisi.cli.commands import main; rc = main(sys.argv[1:]); "
        "sys.exit(0 if rc in (4, 5) else rc)"
    )
    env = {k: v for k, v in os.environ.items() if k != "PYTHONDONTWRITEBYTECODE"}
    env["PYTHONPYCACHEPREFIX"] = str(pycache)
    subprocess.run([sys.executable, "-c", code, "monitor", *argv], check=True, capture_output=True, env=env)


def make_result(work: Path) -> Path:
    """One real result folder (simulate + identify the paper's case with noise)."""
    sc = work / "paper.toml"
    text = _vbisi("scenario", "--preset", "paper")
    sc.write_text(text.replace("noise_rms = 0.0", "noise_rms = [0.01, 0.01, 0.05, 0.05]"))
    (work / "id.toml").write_text(_vbisi("scenario", "--preset", "paper", "--identification"))
    _vbisi("simulate", str(sc), "--out", str(work / "sim"), "--quiet")
    _vbisi(
        "identify",
        str(work / "sim" / "run.csv"),
        "--config",
        str(work / "id.toml"),
        "--out",
        str(work / "res"),
        "--quiet",
    )
    return work / "res"


def timed(fn, repeats=3):
    best, out = np.inf, None
    for _ in range(repeats):
        t0 = time.perf_counter()
        out = fn()
        best = min(best, time.perf_counter() - t0)
    return best, out


def cli_rows(url: str, span: str, pycache: Path) -> list[tuple[str, str]]:
    """What a user waits for: each command, interpreter start and imports included (min and
    median of 5, after one run that compiles the modules)."""
    rows = []
    for name, argv in (
        ("CLI: vbisi monitor trend --json", ["trend", url, "--bridge", "B", "--json"]),
        ("CLI: vbisi monitor check --json", ["check", url, "--bridge", "B", "--baseline", span, "--json"]),
    ):
        _command(argv, pycache)
        runs = [timed(lambda argv=argv: _command(argv, pycache), repeats=1)[0] for _ in range(5)]
        rows.append((f"{name} (min; median of 5)", f"{min(runs):.3f}; {statistics.median(runs):.3f}"))
    return rows


def _print(rows) -> None:
    print("| operation | seconds |\n|---|---|")
    for name, s in rows:
        print(f"| {name} | {s if isinstance(s, str) else f'{s:.3f}'} |")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--store", help="SQLAlchemy URL (default: an SQLite file in a temporary folder)")
    ap.add_argument("--crossings", type=int, default=10_000)
    ap.add_argument("--keep", type=Path, help="write the SQLite store here and keep it")
    ap.add_argument("--cli-only", metavar="STORE", help="only time the commands on this benchmark store")
    args = ap.parse_args()
    if args.cli_only is not None:
        with Store(args.cli_only, create=False) as st:
            row = st.bridge("B")
        # the benchmark's baseline: the first half of [first crossing, last + one interval]
        last = row["last"] + dt.timedelta(minutes=30)
        mid = row["first"] + (last - row["first"]) / 2
        with tempfile.TemporaryDirectory() as tmp:
            _print(cli_rows(args.cli_only, f"{row['first'].date()}..{mid.date()}", Path(tmp)))
        return
    with tempfile.TemporaryDirectory() as tmp:
        work = Path(tmp)
        res = make_result(work)
        doc = json.loads((res / "result.json").read_text())
        run_bytes = (work / "sim" / "run.csv").read_bytes()
        batch = work / "batch"
        t0 = dt.datetime(2024, 1, 1)
        for i in range(100):
            f = batch / f"run{i:03d}"
            f.mkdir(parents=True)
            (f / "run.csv").write_bytes(run_bytes + f"# {i}\n".encode())
            (f / "result.json").write_text(json.dumps({**doc, "run": str(f / "run.csv")}))
            (f / "crossing.json").write_text(
                json.dumps(
                    {
                        "time": (t0 + dt.timedelta(hours=i)).isoformat(),
                        "temperature": 10.0 + 8 * np.sin(i / 16),
                    }
                )
            )
        if args.keep is not None:
            args.keep.mkdir(parents=True, exist_ok=True)
        url = args.store or str((args.keep or work) / "store.sqlite")
        rows = []
        with Store(url) as st:
            t_batch, recs = timed(lambda: records_from_path(batch, bridge="B"), repeats=1)
            t_add, added = timed(lambda: st.add(recs), repeats=1)
            rows.append(("add a 100-run batch: read + hash 100 results", t_batch))
            rows.append((f"add a 100-run batch: write ({added[0]} added)", t_add))
            rows.append(("add a 100-run batch: total", t_batch + t_add))
            t_again, again = timed(lambda: st.add(recs), repeats=1)
            rows.append((f"the same batch again ({again[1]} skipped)", t_again))
            # 10,000 crossings: the real record with its f1 and EI values perturbed
            rng = np.random.default_rng(0)
            base = recs[0]
            n = args.crossings - 100
            t_fill = 0.0
            for start in range(0, n, 500):
                chunk = []
                for i in range(start, min(n, start + 500)):
                    f = float(np.exp(rng.normal(0, 0.02)))
                    q = tuple(
                        dataclasses.replace(x, value=x.value * f)
                        if x.name in ("f1_hz",) or x.name.startswith("EI_")
                        else x
                        for x in base.quantities
                    )
                    chunk.append(
                        dataclasses.replace(
                            base,
                            run_hash=f"{i:064x}",
                            time=t0 + dt.timedelta(days=100, minutes=30 * i),
                            quantities=q,
                            temperature=10.0 + 8 * np.sin(i / 160),
                        )
                    )
                t1 = time.perf_counter()
                st.add(chunk)
                t_fill += time.perf_counter() - t1
            total = st.bridge("B")["crossings"]
            n_q = len(base.quantities)
            rows.append((f"fill to {total} crossings ({n_q} quantities each), batches of 500", t_fill))
        # reads as the commands make them: a store opened anew (an SQLite file: through sqlite3)
        with Store(url, create=False) as st:
            t_trend, tr = timed(lambda: trend_rows(st, "B", "f1_hz"))
            rows.append((f"trend f1_hz ({len(tr)} crossings)", t_trend))
            last = t0 + dt.timedelta(days=100, minutes=30 * n)
            baseline = Period(t0, t0 + (last - t0) / 2)
            t_check, (res_c, info_c) = timed(lambda: check_bridge(st, "B", baseline))
            rows.append(
                (
                    f"check ({info_c['quantity']} + {len(res_c.elements)} elements, "
                    f"{res_c.n_baseline} baseline)",
                    t_check,
                )
            )
            t_f1, (res_f, _) = timed(lambda: check_bridge(st, "B", baseline, quantity="f1_hz"))
            rows.append((f"check (f1_hz + {len(res_f.elements)} elements)", t_f1))
        rows += cli_rows(url, f"{baseline.start.date()}..{baseline.end.date()}", work / "pycache")
        print(f"store: {'SQLite file' if args.store is None else args.store.split('@')[-1]}")
        _print(rows)
        shutil.rmtree(batch, ignore_errors=True)


if __name__ == "__main__":
    main()
