"""The ``vbisi report`` command (registered into the ``vbisi`` parser by :mod:`vbisi.cli.commands`).

``vbisi report RESULT_DIR [--out FILE.html] [--run RUN.csv] [--truth TRUTH.json]
[--profiler PROFILE.csv] [--quiet]`` writes one self-contained HTML page (default
``RESULT_DIR/report.html``) summarising what ``vbisi identify`` wrote into ``RESULT_DIR``, or
the batch page of a ``vbisi batch`` folder (with the campaign's shared road, compared with
``--profiler`` where given).
"""

from __future__ import annotations

import argparse
from pathlib import Path

__all__ = ["add_commands", "cmd_report"]


def cmd_report(args: argparse.Namespace) -> int:
    """Build and write the report of ``args.result_dir``.

    Parameters
    ----------
    args : argparse.Namespace
        ``result_dir``, ``out`` (None for ``RESULT_DIR/report.html``), ``run``, ``truth``,
        ``profiler`` (Paths or None) and ``quiet``.

    Returns
    -------
    int
        0 on success.

    Raises
    ------
    InputError
        For a missing or malformed input, naming the file (the CLI maps it to exit status 2).
    """
    from vbisi.present.report import write_report

    out = args.out if args.out is not None else Path(args.result_dir) / "report.html"
    path = write_report(
        Path(args.result_dir),
        Path(out),
        run_csv=args.run,
        truth_json=args.truth,
        profiler=args.profiler,
    )
    if not getattr(args, "quiet", False):
        size_kb = path.stat().st_size / 1024.0
        print(f"wrote {path} ({size_kb:.0f} KiB)")
    return 0


def add_commands(subparsers) -> None:
    """Register ``vbisi report`` on the ``vbisi`` command's subparsers.

    Parameters
    ----------
    subparsers : argparse._SubParsersAction
        What ``ArgumentParser.add_subparsers`` returned; the new parser's ``func`` default is
        :func:`cmd_report`.
    """
    p = subparsers.add_parser(
        "report",
        help="write an HTML report of an identification",
        description="Write one self-contained HTML page (figures embedded, no external "
        "resources) summarising an identification folder written by `vbisi identify`: vehicle "
        "accelerations, estimated bridge vibration, road under both axles and its PSD against "
        "ISO 8608, IRI, the parameter table (with identified/true ratios when a truth.json is "
        "found) and natural frequencies. Given a `vbisi batch` folder, the batch page: every run, "
        'the joint estimate and, with [joint] road = "shared", the campaign\'s shared road '
        "(95 % band, ISO 8608 class, IRI per 100 m).",
    )
    p.add_argument("result_dir", type=Path, help="output folder of `vbisi identify` or of `vbisi batch`")
    p.add_argument(
        "--out", type=Path, default=None, help="HTML file to write (default RESULT_DIR/report.html)"
    )
    p.add_argument(
        "--run",
        type=Path,
        default=None,
        help="the run CSV that was identified (default: the `run` path in result.json)",
    )
    p.add_argument(
        "--truth",
        type=Path,
        default=None,
        help="a simulation's truth.json (default: truth.json beside the run CSV, if any)",
    )
    p.add_argument(
        "--profiler",
        type=Path,
        default=None,
        help="a measured road profile (CSV x, elevation in m, x from the bridge entrance) to "
        "compare the estimated (or a batch's shared) road with",
    )
    p.add_argument("--quiet", action="store_true", help="print nothing on success")
    p.set_defaults(func=cmd_report)
