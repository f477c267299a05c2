"""The ``vbisi batch`` command: many runs identified in parallel on Dask (see :mod:`vbisi.app.batch`).

Registered on the ``vbisi`` parser by :func:`add_commands`; like every command it loads, calls
the library and writes, and its errors reach :func:`vbisi.cli.commands.main`, which maps an
:class:`~vbisi.errors.InputError` to exit status 2.
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path

from vbisi.errors import InputError

__all__ = ["add_commands", "cmd_batch"]


def cmd_batch(args: argparse.Namespace) -> int:
    """Run ``vbisi batch``; returns the exit status: 0 every run has a result, 3 some failed, 2 none
    has one (bad input before any work: :class:`InputError`, also 2)."""
    from vbisi.app.batch import run_batch

    if args.workers is not None and args.workers < 1:
        raise InputError(f"must be >= 1, got {args.workers}", field="--workers")
    from vbisi.base.text import has_control_characters, printable

    if args.bridge is not None and args.store is None:
        raise InputError("names the bridge in a monitoring store: give --store STORE too", field="--bridge")
    if args.bridge is not None and has_control_characters(args.bridge):
        raise InputError(
            f"holds a control character (a terminal escape?): {printable(args.bridge)!r}", field="--bridge"
        )
    bar = None
    lines = None
    total = len(args.runs) + int(args.joint)
    if not args.quiet and sys.stderr.isatty():
        from tqdm import tqdm

        bar = tqdm(total=total, desc="batch", unit="run", leave=False, file=sys.stderr)
    elif not args.quiet:  # a log file or a pipe: plain lines, not a bar
        lines = ProgressLines(total, sys.stderr)

    if args.store is not None:
        from vbisi.io.ingest import check_store_metadata

        check_store_metadata(args.runs, args.bridge)
    store_cb = None
    if args.store is not None:  # vbisi monitor: each result goes into the store as it lands
        from vbisi.cli.monitor import store_callback

        store_cb = store_callback(args.store, bridge=args.bridge)

    def callback(record, done, total):
        if store_cb is not None:
            store_cb(record, Path(args.out) / record.stem)
        if bar is not None:
            bar.update(1)
            bar.set_postfix_str(f"{printable(record.stem)}: {record.status}", refresh=True)
        if lines is not None:
            lines.update(record, done)

    try:
        summary = run_batch(
            args.runs,
            args.config,
            args.out,
            scheduler=args.scheduler,
            n_workers=args.workers,
            joint=args.joint,
            callback=callback,
        )
    finally:
        if bar is not None:
            bar.close()
    if getattr(args, "json", False):  # one JSON document on stdout: summary.json
        sys.stdout.write((summary.out_dir / "summary.json").read_text("utf-8"))
    if not args.quiet:  # the summary: stdout, or stderr when stdout carries --json
        out = sys.stderr if getattr(args, "json", False) else sys.stdout
        n = len(summary.runs)
        resumed = sum(r.resumed for r in summary.runs)
        print(
            f"vbisi batch: {n} runs in {summary.wall_s:.1f} s ({_counts(summary.runs)}; "
            f"{resumed} from an earlier batch, {summary.stale} stale recomputed); wrote "
            f"{printable(str(summary.out_dir))}/summary.csv, summary.json",
            file=out,
        )
        for r in summary.runs:
            if r.status == "failed":
                print(f"  {printable(r.stem)}: failed: {printable(r.reason)}", file=out)
        if summary.combined is not None:
            print(f"  {_combined_line(summary.combined)}", file=out)
        if summary.joint is not None:
            print(
                f"  joint: {_joint_line(summary.joint, summary.out_dir / 'joint' / 'result.json')}", file=out
            )
        if store_cb is not None:
            c = store_cb.counts
            added, there = c["added"], c["skipped"]
            store = printable(str(args.store))
            print(f"  store: {added} crossings added to {store} ({there} already there)", file=out)
    if summary.exit_status == 2:  # the contract's one line on stderr, --quiet or not
        first = next(
            (r for r in [*summary.runs, summary.joint] if r is not None and r.status == "failed"), None
        )
        why = "" if first is None else f": {printable(first.stem)}: {printable(first.reason)}"
        print(
            f"vbisi: error: no run has a result{why} (every run's reason: "
            f"{printable(str(summary.out_dir))}/summary.csv)",
            file=sys.stderr,
        )
    return summary.exit_status


def _category(record) -> str:
    """A run's word in the counts: its fit's verdict when it has a result (``ok`` only when the
    fit check found neither a misfit nor another optimum), else ``failed``."""
    if record.status == "failed":
        return "failed"
    if record.status == "not_converged":
        return "not converged"
    return record.verdict or "ok"


def _counts(records) -> str:
    """``"1 ok, 2 misfit, 0 not converged, 0 failed"``: ok, every verdict met, not converged, failed."""
    counts = {"ok": 0}
    for r in records:
        key = _category(r)
        counts[key] = counts.get(key, 0) + 1
    counts.setdefault("not converged", 0)
    counts.setdefault("failed", 0)
    order = ["ok", *sorted(k for k in counts if k not in ("ok", "not converged", "failed"))]
    return ", ".join(f"{counts[k]} {k}" for k in [*order, "not converged", "failed"])


def _combined_line(combined: dict) -> str:
    """The runs' combined f1 (:func:`vbisi.app.batch_summary.combined_estimate`), or why there is none."""
    n = combined.get("n_runs", 0)
    head = f"combined ({n} run{'s' * (n != 1)}, one prior counted once): "
    f1 = (combined.get("derived") or {}).get("f1_hz")
    if not f1:
        return head + "no f1"
    value, share = f1["value"], f1["prior_share"]
    if f1.get("ci95") is None:
        return head + f"f1 {value:.4g} Hz is the prior's: no run's data taught anything about it"
    lo, hi = f1["ci95"]
    text = f"f1 {value:.4g} Hz (95 % {lo:.4g}..{hi:.4g}; prior share {share:.2f})"
    cons = f1.get("consistency") or {}
    if (cons.get("widened_by") or 1.0) > 1.0:
        text += (
            f"; the runs disagree on it (chi2 {cons['chi2']:.3g} on {cons['dof']} dof): interval widened "
            f"x{cons['widened_by']:.3g}"
        )
    if not f1.get("determined"):
        text += "; f1 not determined by these runs: measure the bridge or add crossings"
    bad = {k: v for k, v in (combined.get("verdicts") or {}).items() if k != "ok"}
    if bad:
        which = ", ".join(f"{v} {k}" for k, v in sorted(bad.items()))
        text += f"; of the runs combined {which}: the combination is no better than they are"
    return head + text


def _joint_line(record, result_json) -> str:
    """``misfit, ambiguous (f1 2.616 Hz; misfit 3.1x the noise; another optimum at f1 2.943 Hz;
    f1 not determined by the data (prior share 0.91))``: the joint fit's verdict first."""
    from vbisi.base.text import printable

    if record.status == "failed":
        return f"failed ({printable(record.reason)})"
    import json

    from vbisi.app.batch_summary import verdict

    try:
        doc = json.loads(result_json.read_text("utf-8"))
    except (OSError, ValueError):
        doc = None
    word, parts = verdict(doc) if doc else (_category(record), [])
    return f"{word} ({'; '.join([f'f1 {record.f1_hz:.4g} Hz', *parts])})"


PROGRESS_EVERY_S = 10.0
"""Without a terminal, a progress line at least this often (s) while runs finish."""
PROGRESS_LINES = 20
"""... and one every ``total / PROGRESS_LINES`` runs (so about this many lines for a batch)."""


class ProgressLines:
    """A batch's progress as plain lines on stderr, for a log file or a pipe (no terminal).

    One line when a run finishes and :data:`PROGRESS_EVERY_S` seconds have passed since the
    last line, or every ``ceil(total / PROGRESS_LINES)`` runs, and one for the last run:
    ``vbisi batch: 12/480 runs done (9 ok, 1 misfit, 1 not converged, 1 failed), 35 s`` (a run
    counts as ``ok`` only when its fit check found neither a misfit nor another optimum).
    """

    def __init__(self, total: int, stream) -> None:
        self.total, self.stream = total, stream
        self.step = max(1, math.ceil(total / PROGRESS_LINES))
        self.t0 = self.last = time.monotonic()
        self.records: list = []

    def update(self, record, done: int) -> None:
        """Count ``record`` (the ``done``-th of ``total``) and print a line when one is due."""
        self.records.append(record)
        now = time.monotonic()
        if done < self.total and done % self.step and now - self.last < PROGRESS_EVERY_S:
            return
        self.last = now
        print(
            f"vbisi batch: {done}/{self.total} runs done ({_counts(self.records)}), {now - self.t0:.0f} s",
            file=self.stream,
            flush=True,
        )


def add_commands(subparsers) -> None:
    """Register ``vbisi batch`` on the ``vbisi`` parser's subparsers.

    Parameters
    ----------
    subparsers : argparse._SubParsersAction
        What ``parser.add_subparsers()`` returned in :func:`vbisi.cli.commands.build_parser`.
    """
    p = subparsers.add_parser(
        "batch",
        help="identify many runs in parallel (Dask), resumable",
        description="Identify each run CSV with one identification TOML, one Dask task per run, "
        "on a local cluster of worker processes (default) or on a running scheduler. Writes "
        "DIR/<run stem>/{result.json, road.csv, bridge.csv} as each run finishes, then "
        "DIR/summary.csv and DIR/summary.json (statistics across runs, and the runs combined under "
        "their one shared prior, counted once); with --joint also DIR/joint/ (one identification "
        "of the shared vehicle and bridge from all runs, [bridge_measurement] included). The "
        "summary counts a run as ok only when its fit check found neither a misfit nor another "
        "optimum, and leads the joint line with the joint fit's verdict. A rerun "
        "skips runs whose DIR/<stem>/result.json exists, so an interrupted batch is finished by "
        "running it again; a result is reused only when the SHA-256 of its run file and of the resolved "
        "identification file match those recorded in its result.json (else it is stale and "
        "recomputed). A run that fails is reported with its reason (summary.csv, column reason); "
        "the others go on. Exit status: 0 every run (and the joint run) has a result, 3 some "
        "failed, 2 none has a result or bad input.",
    )
    p.add_argument("runs", nargs="+", type=Path, metavar="RUN.csv", help="run CSV files")
    p.add_argument("--config", required=True, type=Path, help="identification TOML file")
    p.add_argument("--out", required=True, type=Path, help="output folder (created if needed)")
    p.add_argument(
        "--scheduler",
        metavar="ADDRESS",
        help="address of a running Dask scheduler (e.g. tcp://host:8786); default: start a "
        "local cluster on 127.0.0.1",
    )
    p.add_argument(
        "--workers",
        type=int,
        metavar="N",
        help="local worker processes (default: one per core); with --scheduler, the workers to wait for",
    )
    p.add_argument(
        "--joint",
        action="store_true",
        help=(
            "also identify the shared vehicle and bridge from all runs together "
            '(with [joint] road = "shared" in the identification file: one road under every run, '
            "the runs registered on it)"
        ),
    )
    p.add_argument(
        "--store",
        metavar="STORE",
        help="also add each result to this monitoring store as it lands (vbisi monitor add)",
    )
    p.add_argument(
        "--bridge", metavar="NAME", help="with --store: the bridge's name (default: crossing.json)"
    )
    p.add_argument("--json", action="store_true", help="print summary.json's document on stdout")
    p.add_argument(
        "--quiet",
        action="store_true",
        help="no progress (a bar on a terminal, else a line on stderr every 10 s or 1/20 of the runs) "
        "and no summary",
    )
    p.set_defaults(func=cmd_batch)
