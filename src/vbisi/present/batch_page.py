"""One self-contained HTML page for a ``vbisi batch`` folder (``vbisi report BATCH_DIR``).

:func:`build_batch_report` reads ``summary.json`` and each run's ``DIR/<stem>/result.json`` (and
``DIR/joint/result.json`` when there is one) and returns the page: a table of every run with its
key estimates and their 95 % intervals, the joint estimate, a figure of f1 per run, the
statistics across runs, the campaign's shared road (``DIR/joint/shared_road.csv``, with its band,
ISO 8608 class and IRI, against a profiler where given) and the failures with their reasons.
:func:`is_batch_dir` tells a batch folder from a result folder
(:func:`vbisi.present.report.write_report` writes either).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from vbisi.errors import InputError
from vbisi.present.html import CITATION, CSS, escape, figure, fmt, note, table

__all__ = ["BATCH_QUANTITIES", "PAGE_CSS", "build_batch_report", "is_batch_dir"]

#: Quantities of the batch table: (key in result.json, label, unit); derived ones from
#: ``uncertainty.derived``, parameters from ``uncertainty.parameters``.
BATCH_QUANTITIES: tuple[tuple[str, str, str], ...] = (
    ("f1_hz", "f1", "Hz"),
    ("d1", "d1", "m"),
    ("rhoA", "ρA", "kg/m"),
    ("cs1/ku1", "c_s1/k_u1", "s"),
    ("mu1/ku1", "m_u1/k_u1", "s²"),
)


#: The batch page's own style, after :data:`vbisi.present.html.CSS`: the runs table fits the
#: page's 1080 px card in a 1280 px window (an interval under its value, long run names wrapped),
#: greyed what the prior supplied, the fit's verdict marked where it is not ok.
PAGE_CSS = """
.ci { color: #666; font-size: 90%; }
table.runs { width: 100%; }
table.runs td.num { white-space: normal; }
table.runs td.num .ci { white-space: nowrap; }
td code { overflow-wrap: anywhere; }
table.runs td:first-child { min-width: 9em; }
table.runs td.verdict { max-width: 190px; }
table.runs td.verdict.bad strong { color: #9b1c1c; }
td.prior, td.prior .ci, .prior-key { color: #9aa1ab; }
td.prior { background: #f6f7f9; }
tr.joint td { background: #eef4fb; }
tr.combined td { background: #f3f8f1; }
tr.failed td { color: #a33; }
details { margin: 8px 0 14px; }
details summary { cursor: pointer; color: var(--muted); }
table.details td:last-child { max-width: 420px; overflow-wrap: anywhere; }
"""


def is_batch_dir(path: Path) -> bool:
    """Whether ``path`` is a ``vbisi batch`` output folder (summary.json with runs, no result.json)."""
    path = Path(path)
    return (path / "summary.json").is_file() and not (path / "result.json").is_file()


def _entry(doc: Mapping[str, Any] | None, key: str) -> Mapping[str, Any] | None:
    """A quantity's entry of a result.json's ``uncertainty`` (derived ones, then parameters)."""
    unc = (doc or {}).get("uncertainty") or {}
    entry = (unc.get("derived") or {}).get(key) or (unc.get("parameters") or {}).get(key)
    return entry if isinstance(entry, Mapping) else None


def _estimate(doc: Mapping[str, Any] | None, key: str) -> tuple[float, list[float] | None]:
    """A quantity's value and 95 % interval from a result.json document."""
    if not doc:
        return math.nan, None
    entry = _entry(doc, key)
    value = math.nan
    if entry and isinstance(entry.get("value"), int | float):
        value = float(entry["value"])
    elif key == "f1_hz" and doc.get("bridge_frequencies_hz"):
        value = float(doc["bridge_frequencies_hz"][0])
    elif isinstance((doc.get("parameters") or {}).get(key), int | float):
        value = float(doc["parameters"][key])
    ci = entry.get("ci95") if entry else None
    return value, (list(ci) if ci and None not in ci else None)


def _cell(value: float, ci: list[float] | None, entry: Mapping[str, Any] | None = None) -> tuple[str, str]:
    """A table cell: the value, its 95 % interval on a second line, greyed (class ``prior``) where
    the data did not determine it (``determined: false``), with its prior share as a tooltip."""
    if not math.isfinite(value):
        return "–", "num"
    text = fmt(value)
    if ci:
        text += f'<br><span class="ci">{fmt(ci[0])} … {fmt(ci[1])}</span>'
    elif entry is not None and entry.get("note"):
        text += f'<br><span class="ci">{escape(entry["note"].split(":")[0])}</span>'
    cls = "num"
    share = entry.get("prior_share") if entry else None
    if entry is not None and entry.get("determined") is False:
        cls += " prior"
        share_text = f"prior share {share:.2f}: " if isinstance(share, int | float) else ""
        text = f'<span title="{escape(share_text)}not determined by the data">{text}</span>'
    return text, cls


def _share_cell(entry: Mapping[str, Any] | None) -> tuple[str, str]:
    """A quantity's prior share, and "not determined" (greyed) where the data taught too little."""
    share = entry.get("prior_share") if entry else None
    if not isinstance(share, int | float):
        return "–", "num"
    if entry.get("determined") is False:
        return f'{share:.2f}<br><span class="ci">not determined</span>', "num prior"
    return f"{share:.2f}", "num"


def _verdict_cell(doc: Mapping[str, Any] | None, status: str) -> tuple[str, str]:
    """The fit's verdict (:func:`vbisi.app.batch_summary.verdict`): never "ok" for a misfit."""
    from vbisi.app.batch_summary import verdict

    if status == "failed" or not doc:
        return escape(status.replace("_", " ")), "verdict"
    word, parts = verdict(doc)
    detail = [p for p in parts if not p.startswith(("fit consistent", "f1 not determined"))]
    text = f"<strong>{escape(word)}</strong>" if word != "ok" else escape(word)
    if detail:
        text += f'<br><span class="ci">{escape("; ".join(detail))}</span>'
    return text, "verdict" + ("" if word == "ok" else " bad")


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


def _quantity_cells(doc: Mapping[str, Any] | None) -> list[tuple[str, str]]:
    cells = []
    for key, _, _ in BATCH_QUANTITIES:
        value, ci = _estimate(doc, key)
        cells.append(_cell(value, ci, _entry(doc, key)))
        if key == "f1_hz":
            cells.append(_share_cell(_entry(doc, key)))
    return cells


def _runs(
    runs: list, docs: Mapping[str, Any], joint_doc: Mapping[str, Any] | None, combined: Mapping | None
) -> list[str]:
    """The table of runs, the runs combined and the joint estimate, its note, the figure of f1."""
    from vbisi.present.plots import figure_run_estimates

    header = ["Run", "Fit"]
    for key, label, unit in BATCH_QUANTITIES:
        header.append(f"{label} ({unit})")
        if key == "f1_hz":
            header.append("f1 prior share")
    rows, classes = [], []
    f1, f1_ci, labels = [], [], []
    for r in runs:
        stem = str(r.get("stem", ""))
        doc = docs.get(stem)
        status = str(r.get("status", "–"))
        rows.append([f"<code>{escape(stem)}</code>", _verdict_cell(doc, status), *_quantity_cells(doc)])
        classes.append("failed" if status == "failed" else "")
        value, ci = _estimate(doc, "f1_hz")
        if math.isfinite(value):
            labels.append(stem)
            f1.append(value)
            f1_ci.append(ci or [math.nan, math.nan])
    if combined:
        n = combined.get("n_runs", "?")
        doc = {"uncertainty": combined}
        bad = {k: v for k, v in (combined.get("verdicts") or {}).items() if k != "ok"}
        fit = (
            ("all ok", "verdict")
            if not bad
            else (
                "<br>".join(f"<strong>{v} {escape(k)}</strong>" for k, v in sorted(bad.items())),
                "verdict bad",
            )
        )
        cons = ((combined.get("derived") or {}).get("f1_hz") or {}).get("consistency") or {}
        if (cons.get("widened_by") or 1.0) > 1.0:
            why = f'<br><span class="ci">runs disagree on f1: interval ×{cons["widened_by"]:.3g}</span>'
            fit = (fit[0] + why, "verdict bad")
        rows.append([
            f"<strong>runs combined</strong> ({n} runs, one prior counted once)", fit, *_quantity_cells(doc),
        ])  # fmt: skip
        classes.append("combined")
    joint_value, joint_ci = math.nan, None
    if joint_doc is not None:
        n = len(joint_doc.get("run") or []) if isinstance(joint_doc.get("run"), list) else "?"
        verdict = _verdict_cell(joint_doc, "ok" if joint_doc.get("converged") else "not_converged")
        rows.append([f"<strong>joint estimate</strong> ({n} runs)", verdict, *_quantity_cells(joint_doc)])
        classes.append("joint")
        joint_value, joint_ci = _estimate(joint_doc, "f1_hz")
    parts = [table(header, rows, row_classes=classes, cls="runs")]
    parts.append(
        note(
            "Each cell: the estimate and, below it, its 95 % interval (Laplace approximation, "
            "result.json key <code>uncertainty</code>); – where a run gives none. "
            '<span class="prior-key">Grey</span>: not determined by the data (its prior share, '
            "the posterior over the prior variance, is above one half: the estimate is mostly the "
            "prior's). Fit: the fit check (<b>misfit</b>: the residual is not noise; "
            "<b>ambiguous</b>: another optimum as probable). The runs combined: the runs' "
            "estimates under their one shared prior, counted once (summary.json "
            "<code>combined</code>). The joint estimate identifies the shared vehicle and bridge "
            "from all runs together."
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
    parts += _optimizer_details(runs, joint_doc)
    return parts


_OPTIMIZER_STATUS = {"ok": "converged", "not_converged": "not converged"}


def _optimizer_details(runs: list, joint_doc: Mapping[str, Any] | None) -> list[str]:
    """Each run's optimizer status, J and evaluations, folded (what the optimizer did, not
    whether the answer is good: that is the fit column)."""
    rows = [
        [
            f"<code>{escape(r.get('stem', ''))}</code>",
            escape(_OPTIMIZER_STATUS.get(str(r.get("status")), str(r.get("status", "–")))),
            (fmt(r.get("objective")), "num"),
            (escape(r.get("evaluations", "–")), "num"),
            escape(r.get("reason") or ""),
        ]
        for r in runs
    ]
    if joint_doc is not None:
        rows.append([
            "joint estimate", escape("converged" if joint_doc.get("converged") else "not converged"),
            (fmt(joint_doc.get("objective")), "num"), (escape(joint_doc.get("evaluations", "–")), "num"),
            escape(joint_doc.get("message") or ""),
        ])  # fmt: skip
    body = table(["Run", "Optimizer", "J", "Evaluations", "Message"], rows, cls="details")
    return [f"<details><summary>Optimizer details (status, J, evaluations)</summary>{body}</details>"]


def _statistics(summary: Mapping[str, Any]) -> list[str]:
    """The runs' spread (``statistics``) beside their combination under one prior (``combined``)."""
    parts: list[str] = []
    stats = summary.get("statistics") or {}
    combined = summary.get("combined") or {}
    if stats:
        srows = []
        for key, label, unit in BATCH_QUANTITIES:
            s = stats.get(key)
            if not s:
                continue
            c = _entry({"uncertainty": combined}, key) if combined else None
            value, ci = (c.get("value"), c.get("ci95")) if c else (None, None)
            srows.append([
                escape(f"{label} ({unit})"), (escape(s.get("n_runs", s.get("n", "–"))), "num"),
                (fmt(s.get("mean")), "num"), (fmt(s.get("median")), "num"),
                (fmt(s.get("std_between_runs", s.get("std"))), "num"),
                _cell(float(value) if isinstance(value, int | float) else math.nan, ci, c),
                _share_cell(c), (escape(c.get("runs_informative", "–")) if c else "–", "num"),
            ])  # fmt: skip
        if srows:
            parts.append("<h3>Across runs</h3>")
            parts.append(table(["Quantity", "Runs", "Mean", "Median", "Std between runs",
                                "Combined (one prior), 95 %", "Prior share", "Runs that taught it"],
                               srows))  # fmt: skip
            parts.append(
                note(
                    "Mean, median and std between runs: of the runs' estimates, each identified "
                    "alone. Combined: the runs' posteriors under the one prior they share, counted "
                    "once (precision P = P0 + &Sigma;(P<sub>i</sub> &minus; P0) in the linearised "
                    "log space; summary.json <code>combined</code>); a Student-t interval of the "
                    "runs' mean would count the shared prior once per run, and shrink around it "
                    "where the data taught nothing. Runs that taught it: those whose own interval "
                    "is narrower than the prior's; where none did, no interval (the value is the "
                    "prior's)."
                )
            )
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


def _counts(summary: Mapping[str, Any], runs: list) -> str:
    """The page's subtitle: the runs by their fit's verdict (``ok`` only where the fit check
    found neither a misfit nor another optimum), then the counts of summary.json beyond those."""
    counts = dict(summary.get("counts") or {})
    if not all(isinstance(r, Mapping) and "verdict" in r for r in runs):  # an older summary.json
        return ", ".join(f"{v} {k.replace('_', ' ')}" for k, v in counts.items())
    by: dict[str, int] = {"ok": 0}
    for r in runs:
        status = str(r.get("status"))
        key = (
            status.replace("_", " ") if status in ("failed", "not_converged") else (r.get("verdict") or "ok")
        )
        by[key] = by.get(key, 0) + 1
    rest = {k: v for k, v in counts.items() if k not in ("ok", "not_converged", "failed")}
    tail = {"not converged": by.pop("not converged", 0), "failed": by.pop("failed", 0)}
    ordered = {"ok": by.pop("ok"), **dict(sorted(by.items())), **tail, **rest}
    return ", ".join(f"{v} {k}" for k, v in ordered.items())


def _shared_road(batch_dir: Path, joint_doc: Mapping[str, Any] | None, profiler: Path | None) -> list[str]:
    """The campaign's shared road (``joint/shared_road.csv``), or a note of why there is none."""
    from vbisi.present.report_road import read_shared_road, shared_road_html

    path = batch_dir / "joint" / "shared_road.csv"
    if not path.is_file():
        if profiler is None:
            return []
        why = (
            "no joint fit (run `vbisi batch --joint`)"
            if joint_doc is None
            else 'the joint fit has no shared road (set [joint] road = "shared")'
        )
        return ['<section id="road"><h2>Shared road</h2>', note(f"No shared road: {escape(why)}; "
                "the profiler is not compared."), "</section>"]  # fmt: skip
    prof = _read_profiler(profiler) if profiler is not None else None
    cfg = (joint_doc or {}).get("config") or {}
    method, known = cfg.get("method") or {}, cfg.get("known") or {}
    lowpass = method.get("lowpass_per_m")
    deg = method.get("detrend_degree", 1)
    length = known.get("length")
    body = shared_road_html(
        read_shared_road(path),
        profiler=prof,
        bridge_length=float(length) if isinstance(length, int | float) and length > 0 else None,
        lowpass_per_m=float(lowpass) if isinstance(lowpass, int | float) and lowpass > 0 else None,
        detrend_degree=int(deg) if isinstance(deg, int) and deg > 0 else 0,
    )
    return ['<section id="road"><h2>Shared road</h2>', body, "</section>"]


def _read_profiler(profiler: Path):
    """The profiler's road profile (``--profiler``), refused with the file named when unreadable."""
    from vbisi.io.profiles import read_profile_csv

    if not Path(profiler).is_file():
        raise InputError("no such file (expected a profiler CSV: x, elevation in m)", source=str(profiler),
                         field="--profiler")  # fmt: skip
    return read_profile_csv(profiler)


def build_batch_report(batch_dir: Path, *, profiler: Path | None = None) -> str:
    """One self-contained HTML page for a ``vbisi batch`` folder.

    Every run's status, first bridge frequency and key parameters (:data:`BATCH_QUANTITIES`)
    with their 95 % intervals (from each ``DIR/<stem>/result.json``), the joint estimate
    (``DIR/joint/``) when there is one, the statistics across runs (``summary.json``), the
    campaign's shared road when the joint fit has one (``DIR/joint/shared_road.csv``:
    :func:`vbisi.present.report_road.shared_road_html`) and the failures with their reasons;
    a figure of f1 per run.

    Parameters
    ----------
    batch_dir : Path
        The output folder of ``vbisi batch``.
    profiler : Path, optional
        A measured road profile (CSV ``x, elevation``, m, x from the bridge entrance) compared
        with the shared road.

    Raises
    ------
    InputError
        A missing or malformed ``summary.json``, ``shared_road.csv`` or profiler file.
    """
    from vbisi import __version__

    batch_dir = Path(batch_dir)
    summary, runs, docs, joint_doc = _read_batch(batch_dir)
    combined = summary.get("combined") if isinstance(summary.get("combined"), Mapping) else None
    parts = [*_runs(runs, docs, joint_doc, combined), *_statistics(summary), *_failures(runs)]
    road = _shared_road(batch_dir, joint_doc, profiler)
    sub = _counts(summary, runs)
    body = "".join(parts)
    return (
        "<!DOCTYPE html>\n"
        '<html lang="en"><head><meta charset="utf-8">'
        '<meta name="viewport" content="width=device-width, initial-scale=1">'
        f'<meta name="generator" content="vbisi {escape(__version__)}">'
        f"<title>vbisi batch report: {escape(batch_dir.resolve().name)}</title>"
        f"<style>{CSS}{PAGE_CSS}</style></head>\n<body><main>"
        "<h1>VBISI batch report</h1>"
        f'<p class="sub">{escape(batch_dir.resolve().name)} · {escape(sub)} · generated by vbisi '
        f"{escape(__version__)}</p>"
        f'<section id="runs"><h2>Runs</h2>{body}</section>'
        f"{''.join(road)}"
        "<footer>Each run identified with the same identification file; per-run reports: "
        "<code>vbisi report DIR/&lt;run&gt;</code>, the joint one: <code>vbisi report DIR/joint</code>. "
        f"Method: {CITATION}.</footer>"
        "</main></body></html>\n"
    )
