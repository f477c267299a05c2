"""The ``exact`` sessions of the robustness grid only: f1 error, f1 interval and misses per session.

The 12 noise-free sessions of :mod:`vbisi.experiments.robustness` (4 vehicles x 3 bridges), identified one
after another the way the full grid does (generated sessions are cached under OUT/sessions).
Per session: the f1 error, the f1 interval's width (% of f1) and whether it covers the truth,
the 19 parameters' interval coverage, the sessions' misses by more than two widths and whether
those came with a ``fit_quality`` flag.

    nice -n 10 python benchmarks/robustness_exact.py --out /tmp/rb_exact [--bridge L30.9-18.6Hz]

Prints a Markdown table and writes OUT/robustness_exact.json. docs/robustness.md quotes a run.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

from vbisi.experiments import robustness as R

HEAD = (
    "| session | f1 err % | f1 CI width % | f1 covered | f1 miss > 2 widths | params covered % "
    "| params missed > 2 widths | fit_quality |\n|---|---|---|---|---|---|---|---|"
)


def _row_md(r: dict) -> str:
    if "f1_err" not in r:
        return f"| {r['session']} | failed: {r.get('error', '')} | | | | | | |"
    lo, hi = r.get("f1_ci_lo"), r.get("f1_ci_hi")
    width = "" if lo is None else f"{100 * (hi - lo) / r['f1_true']:.3f}"
    cover = "" if lo is None else ("yes" if r["f1_covered"] else "no")
    f1_far = "" if lo is None else ("**yes**" if r["f1_far_miss"] else "no")
    far = r.get("n_far_misses", "")
    flag = r.get("fit_quality", "")
    cov = "" if "coverage" not in r else f"{100 * r['coverage']:.0f}"
    return (
        f"| {r['session']} | {100 * r['f1_err']:+.3f} | {width} | {cover} | {f1_far} | {cov} | {far} "
        f"| {flag} |"
    )


def table(rows: list[dict]) -> str:
    """The Markdown table of the rows, and a line of totals."""
    ok = [r for r in rows if "f1_err" in r]
    misses = [r for r in ok if r.get("f1_far_miss") or r.get("n_far_misses")]
    flagged = [r for r in misses if r.get("fit_flag")]
    worst = max((abs(r["f1_err"]) for r in ok), default=float("nan"))
    total = (
        f"\n\n{len(ok)} sessions: max |f1 err| {100 * worst:.3f} %, f1 covered "
        f"{sum(bool(r.get('f1_covered')) for r in ok)}, sessions with a miss > 2 widths "
        f"{len(misses)} ({len(flagged)} flagged)"
    )
    return "\n".join([HEAD, *(_row_md(r) for r in rows)]) + total


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--out", type=Path, default=Path("robustness-exact-out"))
    p.add_argument("--bridge", action="append", help="only this bridge (repeatable)")
    p.add_argument("--table", type=Path, help="only print the table of an earlier run's JSON")
    args = p.parse_args(argv)
    if args.table is not None:
        print(table(json.loads(args.table.read_text())["rows"]))
        return 0
    root = args.out / "sessions"
    root.mkdir(parents=True, exist_ok=True)
    grid = [s for s in R.sessions() if s.set == "exact" and (not args.bridge or s.bridge in args.bridge)]
    rows = []
    t0 = time.perf_counter()
    for s in grid:
        row = R.identify_session(s, root)
        rows.append(row)
        print(_row_md(row), file=sys.stderr, flush=True)
    md = table(rows)
    print(md)
    doc = {"commit": R._commit(), "wall_s": time.perf_counter() - t0, "rows": rows, "markdown": md}
    (args.out / "robustness_exact.json").write_text(json.dumps(doc, indent=1, default=str))
    print(f"{len(rows)} sessions, {doc['wall_s']:.0f} s, commit {doc['commit']}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
