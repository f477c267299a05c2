"""Speed of the monitoring store: adding a 100-run batch, trend and check over 10,000 crossings.

``python benchmarks/monitor.py [--store URL] [--crossings 10000]`` prints a table (SQLite file
in a temporary folder by default). The 100-run batch is 100 folders, each with a real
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
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from vbisi.monitor.page import Period, check_bridge, trend_rows
from vbisi.monitor.store import Store, records_from_path


def _vbisi(*argv: str) -> str:
    from vbisi.cli import main

    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        if main(list(argv)) != 0:
            raise RuntimeError(f"vbisi {' '.join(argv)} failed")
    return buf.getvalue()


def _command(argv: list[str]) -> None:
    """``vbisi monitor ARGV`` in a fresh interpreter (the console script's own entry point)."""
    code = "import sys; from vbisi.cli import main; sys.exit(main(sys.argv[1:]))"
    subprocess.run([sys.executable, "-c", code, "monitor", *argv], check=True, capture_output=True)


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


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--store", help="SQLAlchemy URL (default: an SQLite file in a temporary folder)")
    ap.add_argument("--crossings", type=int, default=10_000)
    ap.add_argument("--keep", type=Path, help="write the SQLite store here and keep it")
    args = ap.parse_args()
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
        # what a user waits for: the command, interpreter start and imports included
        span = f"{baseline.start.date()}..{baseline.end.date()}"
        for name, argv in (
            ("CLI: vbisi monitor trend --json", ["trend", url, "--bridge", "B", "--json"]),
            (
                "CLI: vbisi monitor check --json",
                ["check", url, "--bridge", "B", "--baseline", span, "--json"],
            ),
        ):
            t_cli, _ = timed(lambda argv=argv: _command(argv))
            rows.append((name, t_cli))
        print(f"store: {'SQLite file' if args.store is None else args.store.split('@')[-1]}")
        print("| operation | seconds |\n|---|---|")
        for name, s in rows:
            print(f"| {name} | {s:.3f} |")
        shutil.rmtree(batch, ignore_errors=True)


if __name__ == "__main__":
    main()
