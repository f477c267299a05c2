"""HTML building blocks of vbisi's self-contained pages (the report, the batch and monitoring pages).

Every page is one file: inline CSS (:data:`CSS`), figures embedded as base64 PNG ``data:`` URIs
(:func:`figure`), no scripts and no external resources. The helpers return HTML text; cells,
values and captions passed to them are already HTML (escape plain text with :func:`escape`).
"""

from __future__ import annotations

import html
import math
from collections.abc import Sequence
from typing import Any

from vbisi.base.text import interval_ends

__all__ = [
    "CITATION",
    "CSS",
    "FIGURE_DPI",
    "escape",
    "figure",
    "fmt",
    "interval",
    "kv",
    "note",
    "prior_share_cell",
    "table",
]

#: Resolution (dots per inch) of the embedded figures.
FIGURE_DPI = 100

#: The pages' style sheet (inlined in a ``<style>`` element).
CSS = """
:root { --fg: #1d2330; --muted: #5b6473; --line: #d9dde4; --head: #f3f5f8; --accent: #1f5fa8; }
* { box-sizing: border-box; }
body { margin: 0; background: #fafbfc; color: var(--fg);
  font: 15px/1.5 -apple-system, "Segoe UI", Roboto, "Helvetica Neue", Arial, sans-serif; }
main { max-width: 1080px; margin: 0 auto; padding: 24px 28px 48px; background: #fff;
  border-left: 1px solid var(--line); border-right: 1px solid var(--line); }
h1 { font-size: 26px; margin: 8px 0 4px; }
h2 { font-size: 20px; margin: 36px 0 10px; padding-bottom: 4px;
  border-bottom: 2px solid var(--accent); }
h3 { font-size: 16px; margin: 20px 0 6px; }
p.sub { color: var(--muted); margin: 0 0 16px; }
nav { background: var(--head); border: 1px solid var(--line); border-radius: 6px;
  padding: 8px 14px; margin: 12px 0 8px; }
nav ol { margin: 4px 0; padding-left: 22px; columns: 2; }
a { color: var(--accent); text-decoration: none; }
a:hover { text-decoration: underline; }
table { border-collapse: collapse; margin: 8px 0 14px; font-size: 14px; }
th, td { border: 1px solid var(--line); padding: 4px 10px; text-align: left;
  vertical-align: top; }
th { background: var(--head); font-weight: 600; }
td.num { text-align: right; font-variant-numeric: tabular-nums; white-space: nowrap; }
td.unit { white-space: nowrap; }
table.kv th { width: 230px; }
tr.derived td { color: var(--muted); font-style: italic; }
tr.prior td { color: var(--muted); background: #f2f3f5; }
tr.prior td.ok { background: #e2efe5; }
tr.prior td.off { background: #f6e4e2; }
.meaning { display: block; color: var(--muted); font-size: 12.5px; line-height: 1.3; }
tr.prior .meaning { color: #7b8391; }
.table-wrap { max-width: 100%; overflow-x: auto; }
td.ok { background: #e7f5ea; }
td.off { background: #fdecea; }
figure { margin: 10px 0 18px; }
figure img { display: block; max-width: 100%; height: auto; border: 1px solid var(--line); }
figcaption { color: var(--muted); font-size: 13.5px; margin-top: 6px; }
.note { color: var(--muted); font-size: 14px; background: var(--head);
  border-left: 3px solid var(--line); padding: 6px 10px; margin: 8px 0; }
.badge { display: inline-block; padding: 1px 8px; border-radius: 10px; font-size: 13px;
  font-weight: 600; }
.badge.yes { background: #e7f5ea; color: #1e6b34; }
.badge.no { background: #fdecea; color: #9b1c1c; }
.raw { color: var(--muted); font-size: 13px; }
.tag { font-size: 12px; color: var(--muted); }
footer { color: var(--muted); font-size: 12.5px; margin-top: 40px;
  border-top: 1px solid var(--line); padding-top: 8px; }
"""

#: The paper whose method vbisi implements (also in README.md and CITATION.cff), as HTML.
CITATION = (
    "Shin, Okada and Yamamoto, &ldquo;Discussion on a Vehicle&ndash;Bridge Interaction System "
    "Identification in a Field Test&rdquo;, <i>Sensors</i> 23(1), 539 (2023), "
    "doi:10.3390/s23010539"
)


def escape(text: Any) -> str:
    """``str(text)`` with ``& < > " '`` escaped, for HTML text and attribute values."""
    return html.escape(str(text), quote=True)


def fmt(value: Any, digits: int = 4) -> str:
    """A number as HTML: ``5.5e+10`` -> ``5.5 × 10<sup>10</sup>``; NaN/None -> an en dash.

    Parameters
    ----------
    value : float, int or None
        The number.
    digits : int, default 4
        Significant digits; exponents from -3 to ``digits - 1`` are written out plainly.

    Returns
    -------
    str
        HTML, minus signs as U+2212.
    """
    if value is None:
        return "–"
    v = float(value)
    if not math.isfinite(v):
        return "–"
    if v == 0:
        return "0"
    mant, exp = f"{v:.{digits - 1}e}".split("e")
    e = int(exp)
    if -3 <= e < digits:
        return escape(f"{v:.{digits}g}").replace("-", "−")
    mant = mant.rstrip("0").rstrip(".") if "." in mant else mant
    return f"{escape(mant)} × 10<sup>{e}</sup>".replace("-", "−")


def interval(ci: Any, digits: int = 4) -> str:
    """A 95 % interval as HTML, ``lo … hi``, with the digits that make its ends differ.

    Parameters
    ----------
    ci : sequence of two numbers, or None
        The ends (result.json's ``ci95``); None, or an end that is None or not finite, gives an
        en dash.
    digits : int, default 4
        The least number of significant digits (:func:`fmt`); more where the ends would read alike.
    """
    if not ci or len(ci) != 2 or any(not isinstance(c, int | float) or not math.isfinite(c) for c in ci):
        return "–"
    lo, hi = interval_ends(float(ci[0]), float(ci[1]), digits)
    return f"{_number_html(lo)} … {_number_html(hi)}"


def _number_html(text: str) -> str:
    """A number written by :func:`vbisi.base.text.significant` as HTML (``5.47 × 10<sup>10</sup>``)."""
    mant, e, exp = text.partition("e")
    out = escape(mant) if not e else f"{escape(mant)} × 10<sup>{int(exp)}</sup>"
    return out.replace("-", "−")


def table(header: Sequence[str], rows: Sequence[Sequence[Any]], *, row_classes=None, cls="") -> str:
    """An HTML table from already-escaped cells.

    Parameters
    ----------
    header : sequence of str
        The column headings (HTML).
    rows : sequence of sequences
        The cells (HTML); a cell ``(html, css_class)`` sets its ``<td>``'s class.
    row_classes : sequence of str, optional
        One class per row ("" for none).
    cls : str, optional
        The table's class.
    """
    out = ['<div class="table-wrap">', f'<table class="{cls}">' if cls else "<table>", "<thead><tr>"]
    out += [f"<th>{h}</th>" for h in header]
    out.append("</tr></thead><tbody>")
    for i, row in enumerate(rows):
        rc = row_classes[i] if row_classes else ""
        out.append(f'<tr class="{rc}">' if rc else "<tr>")
        for cell in row:
            if isinstance(cell, tuple):
                out.append(f'<td class="{cell[1]}">{cell[0]}</td>')
            else:
                out.append(f"<td>{cell}</td>")
        out.append("</tr>")
    out.append("</tbody></table></div>")
    return "".join(out)


def kv(rows: Sequence[tuple[str, str]]) -> str:
    """A key-value table (class ``kv``): one ``<th>`` key and one ``<td>`` value (HTML) a row."""
    body = "".join(f"<tr><th>{k}</th><td>{v}</td></tr>" for k, v in rows)
    return f'<table class="kv"><tbody>{body}</tbody></table>'


def note(text: str) -> str:
    """A muted note paragraph (class ``note``) around ``text`` (HTML)."""
    return f'<p class="note">{text}</p>'


def figure(fig, alt: str, caption: str) -> str:
    """A matplotlib figure embedded as a base64 PNG (:data:`FIGURE_DPI`) with its caption.

    Parameters
    ----------
    fig : matplotlib.figure.Figure
        The figure (:mod:`vbisi.present.plots` builds them).
    alt : str
        Plain text for the image's ``alt`` attribute (escaped here).
    caption : str
        The caption (HTML).
    """
    from vbisi.present.plots import figure_png_base64

    data = figure_png_base64(fig, dpi=FIGURE_DPI)
    return (
        f'<figure><img src="data:image/png;base64,{data}" alt="{escape(alt)}">'
        f"<figcaption>{caption}</figcaption></figure>"
    )


def prior_share_cell(entry) -> tuple[str, str]:
    """The cell of a quantity's ``prior_share`` (result.json ``uncertainty``): how much of its
    uncertainty is the prior's, and "not determined" where the data taught too little."""
    share = entry.get("prior_share") if entry else None
    if share is None:
        return ("–", "num")
    text = escape(f"{share:.2f}")
    if not entry.get("determined", True):
        text += ' <span class="tag">prior&#8217;s</span>'
    return (text, "num")
