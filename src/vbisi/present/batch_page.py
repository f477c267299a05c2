"""One self-contained HTML page for a ``vbisi batch`` folder (``vbisi report BATCH_DIR``).

:func:`build_batch_report` reads ``summary.json`` and each run's ``DIR/<stem>/result.json`` (and
``DIR/joint/result.json`` when there is one) and returns the page: a table of every run with its
key estimates and their 95 % intervals, the joint estimate, a figure of f1 per run, the
statistics across runs and the failures with their reasons. :func:`is_batch_dir` tells a batch
folder from a result folder (:func:`vbisi.present.report.write_report` writes either).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from vbisi.errors import InputError
from vbisi.present.html import CITATION, CSS, escape, figure, fmt, note, table

__all__ = ["BATCH_QUANTITIES", "build_batch_report", "is_batch_dir"]

#: Quantities of the batch table: (key in result.json, label, unit); derived ones from
#: ``uncertainty.derived``, parameters from ``uncertainty.parameters``.
BATCH_QUANTITIES: tuple[tuple[str, str, str], ...] = (
    ("f1_hz", "f1", "Hz"),
    ("d1", "d1", "m"),
    ("rhoA", "ρA", "kg/m"),
    ("cs1/ku1", "c_s1/k_u1", "s"),
    ("mu1/ku1", "m_u1/k_u1", "s²"),
)


def is_batch_dir(path: Path) -> bool:
    """Whether ``path`` is a ``vbisi batch`` output folder (summary.json with runs, no result.json)."""
    path = Path(path)
    return (path / "summary.json").is_file() and not (path / "result.json").is_file()


def _estimate(doc: Mapping[str, Any] | None, key: str) -> tuple[float, list[float] | None]:
    """A quantity's value and 95 % interval from a result.json document."""
    if not doc:
        return math.nan, None
    unc = doc.get("uncertainty") or {}
    entry = (unc.get("derived") or {}).get(key) or (unc.get("parameters") or {}).get(key)
    value = math.nan
    if entry and isinstance(entry.get("value"), int | float):
        value = float(entry["value"])
    elif key == "f1_hz" and doc.get("bridge_frequencies_hz"):
        value = float(doc["bridge_frequencies_hz"][0])
    elif isinstance((doc.get("parameters") or {}).get(key), int | float):
        value = float(doc["parameters"][key])
    ci = entry.get("ci95") if entry else None
    return value, (list(ci) if ci and None not in ci else None)


def _cell(value: float, ci: list[float] | None) -> str:
    if not math.isfinite(value):
        return "–"
    text = fmt(value)
    if ci:
        text += f' <span class="ci">[{fmt(ci[0])} … {fmt(ci[1])}]</span>'
    return text


def _read_batch(batch_dir: Path):
    """``summary.json``, its runs, each run's result.json (None where absent) and the joint one."""
    from vbisi.io.files import read_json

    summary_path = batch_dir / "summary.json"
    summary = read_json(summary_path)
    runs = summary.get("runs") if isinstance(summary, dict) else None
    if not isinstance(runs, list):
        raise InputError("expected a list of runs", source=str(summary_path), field="runs")
    docs: dict[str, dict[str, Any] | None] = {}
    for r in runs:
        stem = str(r.get("stem", ""))
        path = batch_dir / stem / "result.json"
        docs[stem] = read_json(path) if stem and path.is_file() else None
    joint_doc = (
        read_json(batch_dir / "joint" / "result.json")
        if (batch_dir / "joint" / "result.json").is_file()
        else None
    )
    return summary, runs, docs, joint_doc


def _runs(runs: list, docs: Mapping[str, Any], joint_doc: Mapping[str, Any] | None) -> list[str]:
    """The table of runs (and the joint estimate), its note and the figure of f1 per run."""
    from vbisi.present.plots import figure_run_estimates

    header = [
        "Run",
        "Status",
        *[f"{label} ({unit})" for _, label, unit in BATCH_QUANTITIES],
        "J",
        "Evaluations",
    ]
    rows, classes = [], []
    f1, f1_ci, labels = [], [], []
    for r in runs:
        stem = str(r.get("stem", ""))
        doc = docs.get(stem)
        status = str(r.get("status", "–"))
        row: list[Any] = [f"<code>{escape(stem)}</code>", escape(status.replace("_", " "))]
        for key, _, _ in BATCH_QUANTITIES:
            value, ci = _estimate(doc, key)
            row.append((_cell(value, ci), "num"))
            if key == "f1_hz" and math.isfinite(value):
                labels.append(stem)
                f1.append(value)
                f1_ci.append(ci or [math.nan, math.nan])
        row += [(fmt(r.get("objective")), "num"), (escape(r.get("evaluations", "–")), "num")]
        rows.append(row)
        classes.append("failed" if status == "failed" else "")
    joint_value, joint_ci = math.nan, None
    if joint_doc is not None:
        n = len(joint_doc.get("run") or []) if isinstance(joint_doc.get("run"), list) else "?"
        row = [
            f"<strong>joint estimate</strong> ({n} runs)",
            escape("converged" if joint_doc.get("converged") else "not converged"),
        ]
        for key, _, _ in BATCH_QUANTITIES:
            value, ci = _estimate(joint_doc, key)
            row.append((_cell(value, ci), "num"))
            if key == "f1_hz":
                joint_value, joint_ci = value, ci
        row += [(fmt(joint_doc.get("objective")), "num"), (escape(joint_doc.get("evaluations", "–")), "num")]
        rows.append(row)
        classes.append("joint")
    parts = [table(header, rows, row_classes=classes)]
    parts.append(
        note(
            "Each cell: the estimate and, in brackets, its 95 % interval (Laplace approximation, "
            "result.json key <code>uncertainty</code>); – where a run gives none. The joint estimate "
            "identifies the shared vehicle and bridge from all runs together."
        )
    )
    if f1:
        fig = figure_run_estimates(
            labels,
            np.array(f1),
            np.array(f1_ci, dtype=float),
            joint=(joint_value, joint_ci),
            ylabel="first bridge frequency f1 (Hz)",
        )
        parts.append(
            figure(
                fig,
                "f1 per run",
                escape(
                    "First bridge frequency of each run with its 95 % interval; the joint estimate and "
                    "its interval as a line and band."
                ),
            )
        )
    return parts


def _statistics(summary: Mapping[str, Any]) -> list[str]:
    """The statistics across runs (``summary.json``'s ``statistics``), if any."""
    parts: list[str] = []
    stats = summary.get("statistics") or {}
    if stats:
        srows = []
        for key, label, unit in BATCH_QUANTITIES:
            s = stats.get(key)
            if not s:
                continue
            ci = s.get("mean_ci95") or [s.get("ci_low"), s.get("ci_high")]
            srows.append([
                escape(f"{label} ({unit})"), (escape(s.get("n_runs", s.get("n", "–"))), "num"),
                (fmt(s.get("mean")), "num"), (fmt(s.get("median")), "num"),
                (fmt(s.get("std_between_runs", s.get("std"))), "num"),
                (f"{fmt(ci[0])} … {fmt(ci[1])}", "num"),
            ])  # fmt: skip
        if srows:
            parts.append("<h3>Across runs (each identified alone)</h3>")
            parts.append(table(["Quantity", "Runs", "Mean", "Median", "Std between runs",
                                 "95 % interval of the mean"], srows))  # fmt: skip
            stats_note = summary.get("statistics_note")
            if stats_note:
                parts.append(note(escape(stats_note)))
    return parts


def _failures(runs: list) -> list[str]:
    """The failed runs with their reasons (or a note that none failed)."""
    failed = [r for r in runs if r.get("status") == "failed"]
    parts = ["<h3>Failures</h3>"]
    if failed:
        frows = [
            [
                f"<code>{escape(r.get('stem'))}</code>",
                f"<code>{escape(r.get('path'))}</code>",
                escape(r.get("reason")),
            ]
            for r in failed
        ]
        parts.append(table(["Run", "File", "Reason"], frows))
    else:
        parts.append(note("No run failed."))
    return parts


def build_batch_report(batch_dir: Path) -> str:
    """One self-contained HTML page for a ``vbisi batch`` folder.

    Every run's status, first bridge frequency and key parameters (:data:`BATCH_QUANTITIES`)
    with their 95 % intervals (from each ``DIR/<stem>/result.json``), the joint estimate
    (``DIR/joint/``) when there is one, the statistics across runs (``summary.json``) and the
    failures with their reasons; a figure of f1 per run.

    Raises
    ------
    InputError
        A missing or malformed ``summary.json``.
    """
    from vbisi import __version__

    batch_dir = Path(batch_dir)
    summary, runs, docs, joint_doc = _read_batch(batch_dir)
    parts = [*_runs(runs, docs, joint_doc), *_statistics(summary), *_failures(runs)]
    counts = summary.get("counts") or {}
    sub = ", ".join(f"{v} {k.replace('_', ' ')}" for k, v in counts.items())
    body = "".join(parts)
    return (
        "<!DOCTYPE html>\n"
        '<html lang="en"><head><meta charset="utf-8">'
        '<meta name="viewport" content="width=device-width, initial-scale=1">'
        f'<meta name="generator" content="vbisi {escape(__version__)}">'
        f"<title>vbisi batch report: {escape(batch_dir.resolve().name)}</title>"
        f"<style>{CSS} .ci {{ color: #666; font-size: 90%; }} tr.joint td {{ background: #eef4fb; }}"
        " tr.failed td { color: #a33; }</style></head>\n<body><main>"
        "<h1>VBISI batch report</h1>"
        f'<p class="sub">{escape(batch_dir.resolve().name)} · {escape(sub)} · generated by vbisi '
        f"{escape(__version__)}</p>"
        f'<section id="runs"><h2>Runs</h2>{body}</section>'
        "<footer>Each run identified with the same identification file; per-run reports: "
        "<code>vbisi report DIR/&lt;run&gt;</code>, the joint one: <code>vbisi report DIR/joint</code>. "
        f"Method: {CITATION}.</footer>"
        "</main></body></html>\n"
    )
