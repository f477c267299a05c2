"""Text that is safe to print: names and messages from input data with their control characters escaped.

A file name, a bridge name or an excerpt of a file can hold terminal escapes (``\x1b[2J``),
a bell or a bidi override; printed raw they act on the user's terminal. Everything vbisi prints
from its inputs goes through :func:`printable`.
"""

from __future__ import annotations

import unicodedata

__all__ = ["has_control_characters", "printable"]


def has_control_characters(text: str) -> bool:
    """Whether ``text`` holds a control or format character (a terminal escape, a bidi override)."""
    return any(unicodedata.category(c) in ("Cc", "Cf") for c in text)


def printable(text: str) -> str:
    """``text`` with its control and format characters escaped (``\\x1b``), safe to print."""
    return "".join(
        c.encode("unicode_escape").decode("ascii") if unicodedata.category(c) in ("Cc", "Cf") else c
        for c in str(text)
    )
