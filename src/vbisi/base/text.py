"""Text that is safe to print: names and messages from input data with their control characters escaped.

A file name, a bridge name or an excerpt of a file can hold terminal escapes (``\x1b[2J``),
a bell or a bidi override; printed raw they act on the user's terminal. Everything vbisi prints
from its inputs goes through :func:`printable`.
"""

from __future__ import annotations

import unicodedata

__all__ = ["first_control_character", "has_control_characters", "printable"]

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
