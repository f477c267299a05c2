"""Text that is safe to print: names and messages from input data with their control characters escaped;
and intervals written with the digits that make their two ends differ.

A file name, a bridge name or an excerpt of a file can hold terminal escapes (``\x1b[2J``),
a bell or a bidi override; printed raw they act on the user's terminal. Everything vbisi prints
from its inputs goes through :func:`printable`.
"""

from __future__ import annotations

import math
import unicodedata
from collections.abc import Callable

__all__ = [
    "distinct_ends",
    "first_control_character",
    "has_control_characters",
    "interval_ends",
    "interval_text",
    "printable",
    "significant",
]

UNSAFE_CATEGORIES = ("Cc", "Cf", "Zl", "Zp")
"""Unicode categories that act on a terminal or a line: controls (escapes, bell, CR/LF, tab),
format characters (bidirectional overrides, zero-width spaces, a BOM) and the line and paragraph
separators."""


def _unsafe(c: str) -> bool:
    return unicodedata.category(c) in UNSAFE_CATEGORIES


def first_control_character(text: str) -> str | None:
    """The first character of ``text`` in :data:`UNSAFE_CATEGORIES`, or None."""
    return next((c for c in text if _unsafe(c)), None)


def has_control_characters(text: str) -> bool:
    """Whether ``text`` holds a control or format character (a terminal escape, a bidi override)."""
    return first_control_character(text) is not None


def printable(text: str) -> str:
    """``text`` with its control and format characters escaped (``\\x1b``), safe to print."""
    return "".join(c.encode("unicode_escape").decode("ascii") if _unsafe(c) else c for c in str(text))


def distinct_ends(
    lo: float, hi: float, render: Callable[[float, int], str], digits: int, most: int = 12
) -> tuple[str, str]:
    """The two ends of an interval written with the least precision that tells them apart.

    Parameters
    ----------
    lo, hi : float
        The ends.
    render : callable
        ``render(value, precision) -> str`` (decimals, significant digits, HTML: the caller's).
    digits : int
        The least precision used.
    most : int, default 12
        The most precision tried; equal ends (or ends closer than it) are written with it.

    Returns
    -------
    (str, str)
        ``render(lo, p), render(hi, p)`` for the smallest ``p >= digits`` at which they differ.
    """
    for p in range(digits, most):
        a, b = render(lo, p), render(hi, p)
        if a != b:
            return a, b
    return render(lo, most), render(hi, most)


def interval_text(lo: float, hi: float, digits: int = 3) -> str:
    """``lo..hi`` with the decimals (at least ``digits``) that make the two ends differ.

    >>> interval_text(3.0511, 3.0514)
    '3.0511..3.0514'
    """
    a, b = distinct_ends(float(lo), float(hi), lambda v, d: f"{v:.{d}f}", digits, most=9)
    return f"{a}..{b}"


def significant(value: float, digits: int, scale: float | None = None) -> str:
    """``value`` with ``digits`` significant digits at the magnitude of ``scale`` (default itself).

    Plain decimals where ``scale`` lies in [1e-3, 10**digits) (as the report's numbers), else
    exponent notation (``5.470e+10``); trailing zeros are kept, so that two numbers written at
    one ``scale`` line up.

    >>> significant(3.0510, 5), significant(0.003054, 4), significant(5.47e10, 4)
    ('3.0510', '0.003054', '5.470e+10')
    """
    ref = abs(value if scale is None else scale)
    mag = math.floor(math.log10(ref)) if ref > 0 and math.isfinite(ref) else 0
    if -3 <= mag < digits:
        return f"{value:.{max(0, digits - 1 - mag)}f}"
    return f"{value:.{max(0, digits - 1)}e}"


def interval_ends(lo: float, hi: float, digits: int = 4) -> tuple[str, str]:
    """An interval's ends with at least ``digits`` significant digits and as many more as make
    them differ, both at the larger end's magnitude (:func:`significant`).

    >>> interval_ends(3.05094, 3.05100)
    ('3.0509', '3.0510')
    """
    scale = max(abs(lo), abs(hi))
    return distinct_ends(float(lo), float(hi), lambda v, d: significant(v, d, scale), digits)
