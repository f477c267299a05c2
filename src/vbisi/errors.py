"""Exceptions raised by vbisi.

Only the CLI maps these to exit codes: :class:`InputError` -> 2, anything else -> 1.
"""

from __future__ import annotations


class InputError(ValueError):
    """Bad user input: a file, field or value that is wrong.

    Parameters
    ----------
    message : str
        What is wrong, in one line.
    source : str, optional
        The file (or other origin) the bad input came from.
    field : str, optional
        The key, column or parameter that is wrong.
    """

    def __init__(self, message: str, *, source: str | None = None, field: str | None = None):
        self.source = source
        self.field = field
        self.reason = message
        prefix = ""
        if source:
            prefix += f"{source}: "
        if field:
            prefix += f"{field}: "
        super().__init__(prefix + message)


class ConvergenceError(RuntimeError):
    """An iteration (vehicle-bridge coupling, optimizer) did not converge."""
