"""The per-bridge monitoring page and its figures (``vbisi monitor page``, ``monitor trend --out``).

Draws what :mod:`vbisi.app.monitoring` computes from the store, with matplotlib (no pyplot), in
the style of ``vbisi report`` (the HTML building blocks of :mod:`vbisi.present.html` and the
figure style of :mod:`vbisi.present.plots`).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from vbisi.app.monitoring import (
    STIFFNESS,
    Period,
    check_bridge,
    check_text,
    days_since,
    estimates_of,
    stiffness_series,
    trend_rows,
)
from vbisi.monitor.change import Estimates, ewma_chart
from vbisi.monitor.store import Store, bridge_block, complete_rows, parse_time

__all__ = ["UNITS", "build_page", "change_onset", "figure_trend", "quantity_label"]

UNITS = {
    "rhoA": "kg/m", "alpha": "1/s", "beta": "s", "ms": "kg", "mu1": "kg", "mu2": "kg", "d1": "m",
    "d2": "m", "ks1": "N/m", "ks2": "N/m", "ku1": "N/m", "ku2": "N/m", "cs1": "N s/m", "cs2": "N s/m",
    "zeta1": "-", "stiffness_index": "-", "cs1/ku1": "s", "cs2/ku2": "s", "mu1/ku1": "s^2",
    "mu2/ku2": "s^2",
}  # fmt: skip
"""Units of the stored quantities (``*_hz``: Hz, ``EI_j``: N m^2), for axis labels."""


def quantity_label(quantity: str) -> str:
    """``quantity (unit)`` for an axis."""
    if quantity.endswith("_hz"):
        unit = "Hz"
    elif quantity.startswith("EI_"):
        unit = "N m$^2$"
    else:
        unit = UNITS.get(quantity)
    return f"{quantity} ({unit})" if unit else quantity


def change_onset(check, rows: list[dict[str, Any]], baseline: Period):
    """The start of the window that decided a change (datetime64), or None without a change.

    The deciding window ends at the last crossing after the baseline and spans
    ``check.window_days``: its first day is the earliest the change can have begun by the check.
    """
    if check is None or not check.changed:
        return None
    t = np.array([parse_time(r["time"]) for r in rows], dtype="datetime64[us]")
    after = t[t >= np.datetime64(baseline.end)]
    if not after.size:
        return None
    start = after.max() - np.timedelta64(round(check.window_days * 86_400), "s")
    return max(start, after.min())


# ---------------------------------------------------------------------------------------------
# figures
# ---------------------------------------------------------------------------------------------


def figure_trend(
    rows: list[dict[str, Any]],
    quantity: str,
    *,
    baseline: Period | None = None,
    check=None,
    bridge: str | None = None,
    onset=None,
):
    """Value and 95 % interval of each crossing over time (and the baseline's band).

    Titled with the bridge and quantity, the axis in the quantity's unit; ``onset``
    (datetime64, e.g. :func:`change_onset`) marks where the deciding window of a change begins.
    """
    from vbisi.present.plots import new_figure, style_axes

    fig = new_figure(8.0, 3.8)
    ax = fig.add_subplot(1, 1, 1)
    t = np.array([parse_time(r["time"]) for r in rows], dtype="datetime64[us]")
    v = np.array([r["value"] for r in rows])
    lo = np.array([np.nan if r["lo"] is None else r["lo"] for r in rows])
    hi = np.array([np.nan if r["hi"] is None else r["hi"] for r in rows])
    ok = np.isfinite(lo) & np.isfinite(hi)
    if ok.any():
        ax.vlines(t[ok], lo[ok], hi[ok], color="#9db7d8", linewidth=0.8, label="95 % interval")
    prior = np.array([r.get("determined") is False for r in rows], bool)
    ax.plot(t[~prior], v[~prior], "o", ms=2.5, color="#1f5fa8", label="crossing")
    if prior.any():  # the result says its prior, not its data, determined the quantity
        ax.plot(t[prior], v[prior], "o", ms=3, mfc="none", color="#8a8f98", label="crossing (the prior's)")
    if baseline is not None:
        ax.axvspan(
            np.datetime64(baseline.start), np.datetime64(baseline.end), color="#e7f5ea", label="baseline"
        )
    if baseline is not None and (check is None or not check.baseline.uses_temperature):
        # this quantity's own baseline (the check may have decided on another: the index)
        inb = (t >= np.datetime64(baseline.start)) & (t < np.datetime64(baseline.end)) & (v > 0)
        if inb.any():
            ax.axhline(
                math.exp(np.mean(np.log(v[inb]))), color="#1e6b34", linewidth=1.0, label="baseline mean"
            )
    if onset is not None:
        ax.axvline(
            onset, color="#9b1c1c", linestyle="--", linewidth=1.2, label="change: deciding window from"
        )
    ax.set_ylabel(quantity_label(quantity))
    ax.set_xlabel("time (UTC)")
    title = f"{quantity} of each crossing" + (f", bridge {bridge}" if bridge else "")
    if check is not None:
        title += " — CHANGE" if check.changed else " — no change found"
        title += " (confounded with the season)" if check.confounded else ""
    ax.set_title(title, fontsize=10)
    style_axes(ax)
    ax.legend(fontsize=8, loc="best")
    fig.autofmt_xdate()
    return fig


def _figure_ewma(
    store: Store, bridge: str, baseline: Period, check, quantity: str, n_el: int = 0, by: str = "crossing"
):
    """The EWMA chart of the check's estimates (``by``: the crossings', or the campaigns')."""
    from vbisi.present.plots import new_figure, style_axes

    model = check.baseline
    kind = "joint" if by == "campaign" else "single"
    if quantity == STIFFNESS:
        s, _, _, _ = stiffness_series(store, bridge, baseline, bridge_block(n_el), kind=kind)
        t = days_since(s["time64"], s["time"][0])
        est = Estimates(t, s["index"], np.full(t.size, np.nan), s["temperature"])
    else:
        s = complete_rows(store.columns(bridge, [quantity], kind=kind), [quantity])
        est = estimates_of(s, quantity, days_since(s["time64"], s["time"][0]), np.ones(len(s["time"]), bool))
    tarr = s["time64"]
    if model.uses_temperature and not est.has_temperature:
        return None
    z, e, lim = ewma_chart(model, est, alpha=check.alpha)
    fig = new_figure(8.0, 3.0)
    ax = fig.add_subplot(1, 1, 1)
    ax.axvspan(np.datetime64(baseline.start), np.datetime64(baseline.end), color="#e7f5ea", label="baseline")
    ax.plot(tarr, z, ".", ms=2, color="#9db7d8", label="standardised residual")
    ax.plot(tarr, e, color="#1f5fa8", linewidth=1.2, label="EWMA (lambda 0.2)")
    ax.plot(tarr, lim, "--", color="#9b1c1c", linewidth=0.8, label=f"limits (alpha {check.alpha:g} a point)")
    ax.plot(tarr, -lim, "--", color="#9b1c1c", linewidth=0.8)
    ax.set_ylim(-4, 4)
    ax.set_ylabel("residual / sd")
    style_axes(ax)
    ax.legend(fontsize=8, loc="lower left")
    fig.autofmt_xdate()
    return fig


def _size_cell(z):
    from vbisi.present.html import fmt

    if z is None or not z.determined:
        return '<span style="color:#8a8f98">not determined</span>'
    return (fmt(z.ratio), "num")


def _figure_elements(check):
    from vbisi.present.plots import new_figure, style_axes

    el = sorted(check.elements, key=lambda e: e.element)
    fig = new_figure(6.0, 3.2)
    ax = fig.add_subplot(1, 1, 1)
    for e in el:
        z = e.size
        data = z is not None and z.determined
        r, lo, hi = (z.ratio, z.lo, z.hi) if data else (e.ratio, e.lo, e.hi)
        ax.errorbar(
            [e.element], [r], yerr=[[r - lo], [hi - r]], fmt="o", capsize=3,
            color="#1f5fa8" if data else "#b9bec7",
        )  # fmt: skip
    x = np.array([e.element for e in el])
    ax.set_title("element EI, recent / baseline (grey: size not determined; shrunk estimates)", fontsize=9)
    ax.axhline(1.0, color="#5b6473", linewidth=0.8)
    ax.set_xticks(x)
    ax.set_xlabel("element (from the bridge entrance)")
    ax.set_ylabel("EI recent / baseline")
    style_axes(ax)
    return fig


# ---------------------------------------------------------------------------------------------
# the page
# ---------------------------------------------------------------------------------------------


def build_page(
    store: Store,
    bridge: str,
    *,
    baseline: Period | None = None,
    alpha: float = 0.01,
    quantity: str = "f1_hz",
    check_quantity: str | None = None,
) -> str:
    """The per-bridge HTML page: history, trend figure, and the change check when a baseline is given.

    ``quantity`` is shown; ``check_quantity`` tested (default: ``"auto"`` when ``quantity`` is
    f1, the stiffness index where the store allows it; else ``quantity``)."""
    from vbisi import __version__
    from vbisi.present.html import CSS, escape, figure, fmt, kv, note, table

    row = store.bridge(bridge)
    rows = trend_rows(store, bridge, quantity)
    check = info = None
    if baseline is not None:
        if check_quantity is None:
            check_quantity = "auto" if quantity == "f1_hz" else quantity
        check, info = check_bridge(store, bridge, baseline, alpha=alpha, quantity=check_quantity)
    parts = []
    parts.append(
        "<section id='history'><h2>History</h2>"
        + kv(
            [
                ("crossings", escape(row["crossings"])),
                ("first / last", escape(f"{row['first']:%Y-%m-%d} / {row['last']:%Y-%m-%d}")),
                ("sessions", escape(row["sessions"])),
                ("with temperature", escape(row["with_temperature"])),
                ("span, elements", f"{fmt(row['length'])} m, {escape(row['elements'])}"),
            ]
        )
        + "</section>"
    )
    onset = change_onset(check, rows, baseline) if baseline is not None else None
    fig = figure_trend(rows, quantity, baseline=baseline, check=check, bridge=bridge, onset=onset)
    trend = figure(
        fig, f"{quantity} over time", f"{escape(quantity)} of each converged crossing with its 95 % interval."
    )
    parts.append(f"<section id='trend'><h2>Trend of {escape(quantity)}</h2>{trend}</section>")
    if check is not None:
        lines = check_text(check, info)
        badge = (
            '<span class="badge no">change</span>'
            if check.changed
            else '<span class="badge yes">no change</span>'
        )
        body = f"<p>{badge} " + "<br>".join(escape(x) for x in lines) + "</p>"
        if check.extrapolated:
            body += note(
                "The change is <strong>confounded</strong> with the season: the recent crossings' "
                "temperatures lie outside the baseline's, so the temperature model is extrapolated. "
                "Take a baseline that spans the temperatures of the recent crossings (a whole year)."
            )
        elif check.confounded:
            body += note(
                "The change is <strong>confounded</strong> with the season: no temperature was recorded "
                "and the tested quantity swings over the baseline year. Record a temperature with each "
                "crossing "
                "(crossing.json or a temperature column) so that it can be regressed on temperature."
            )
        elif not check.baseline.uses_temperature:
            body += note(
                "No temperature recorded: a seasonal swing of f1 cannot be separated from a change; "
                "the baseline shows none at the 1 % level."
            )
        ew = _figure_ewma(
            store,
            bridge,
            baseline,
            check,
            info["quantity"],
            int(row["elements"] or 0),
            info.get("by", "crossing"),
        )
        if ew is not None:
            body += figure(
                ew,
                "EWMA chart",
                "Residuals from the baseline model over standard deviation, their exponentially weighted "
                "moving average and its control limits.",
            )
        if check.elements:
            body += figure(
                _figure_elements(check),
                "element stiffness ratios",
                "Each element's estimated EI over the deciding window relative to the baseline, with "
                "simultaneous (Sidak) 95 % intervals: the sizes from the crossings' data (each "
                "crossing's prior removed) where determined, else the shift of the estimates as "
                "stored (shrunk towards their priors, greyed).",
            )
            body += table(
                ["element", "EI size (data)", "joint 95 % interval", "estimates as stored", "z"],
                [
                    [
                        escape(e.element),
                        _size_cell(e.size),
                        escape(
                            f"{e.size.lo:.3f} .. {e.size.hi:.3f}"
                            if e.size is not None and e.size.determined
                            else "not determined"
                        ),
                        escape(f"{e.ratio:.4f} [{e.lo:.4f} .. {e.hi:.4f}]"),
                        (f"{e.z:+.2f}", "num"),
                    ]
                    for e in check.elements
                ],
            )
        parts.append(f"<section id='check'><h2>Change check</h2>{body}</section>")
    return (
        "<!DOCTYPE html>\n"
        '<html lang="en"><head><meta charset="utf-8">'
        '<meta name="viewport" content="width=device-width, initial-scale=1">'
        f'<meta name="generator" content="vbisi {escape(__version__)}">'
        f"<title>vbisi monitoring: {escape(bridge)}</title>"
        f"<style>{CSS}</style></head>\n<body><main>"
        f"<h1>Bridge monitoring: {escape(bridge)}</h1>"
        f'<p class="sub">{len(rows)} crossings · generated by vbisi {escape(__version__)}</p>'
        + "\n".join(parts)
        + "<footer>Drive-by monitoring with vbisi: each crossing identified from the vehicle's "
        "accelerations; change test and model in docs/monitoring.md.</footer>"
        "</main></body></html>\n"
    )
