"""What the monitoring store accepts: plausible quantities, crossing times and names.

A value outside :data:`QUANTITY_BOUNDS` is a unit slip, a diverged fit or a corrupted file; a
time outside :data:`TIME_RANGE` a clock at its epoch or in the future; a name with control
characters a terminal escape waiting to be printed. :mod:`vbisi.io.ingest` checks every record
with these before :class:`vbisi.monitor.store.Store` adds it.
"""

from __future__ import annotations

import datetime as dt
import math
import re
from typing import Any

from vbisi.base.text import first_control_character, printable
from vbisi.errors import InputError

__all__ = [
    "NAME_MAX",
    "QUANTITY_BOUNDS",
    "TIME_RANGE",
    "check_name",
    "check_time",
    "check_value",
    "utc_now",
]


def utc_now() -> dt.datetime:
    """Now, as the store keeps times: naive UTC."""
    return dt.datetime.now(dt.UTC).replace(tzinfo=None)


NAME_MAX = 200
"""Characters of a bridge, vehicle or session name."""

TIME_RANGE = (dt.datetime(1990, 1, 1), dt.timedelta(days=1))
"""A crossing's time: from this date (earlier is a clock at its epoch: 1970, GPS 1980) to now
plus this tolerance (clocks a little ahead); later is the future, which a check would take as
the most recent data."""

QUANTITY_BOUNDS: dict[str, tuple[float, float, str]] = {
    "f1_hz": (0.05, 500.0, "Hz"),
    "*_hz": (1e-3, 1e4, "Hz"),
    "EI_*": (10.0, 1e14, "N m^2"),
    "rhoA": (0.1, 1e6, "kg/m"),
    "ms": (0.1, 1e6, "kg"),
    "mu*": (0.1, 1e6, "kg"),
    "M": (0.1, 1e6, "kg"),
    "D": (0.01, 100.0, "m"),
    "length": (0.1, 1e4, "m"),
}
"""Plausible ranges (inclusive, SI) of stored quantities and the knowns (``M``, ``D``,
``length``), by name or a ``*`` pattern (the first match): from a laboratory beam (EI ~ 1e3
N m^2, f1 ~ 20 Hz) to the stiffest long-span girder; outside, the value is a unit slip, a
diverged fit or a corrupted file. Every other parameter must be > 0 (they are identified on
the log scale), every derived quantity finite."""


def _bounds(name: str) -> tuple[float, float, str] | None:
    """The first :data:`QUANTITY_BOUNDS` entry whose name or pattern (``*``: letters and digits,
    so ``mu*`` is ``mu1`` but not the ratio ``mu1/ku1``) is the whole of ``name``."""
    for pattern, bounds in QUANTITY_BOUNDS.items():
        rx = "[A-Za-z0-9]+".join(re.escape(part) for part in pattern.split("*"))
        if re.fullmatch(rx, name):
            return bounds
    return None


def check_value(name: str, value: float, *, kind: str, source: str | None, field: str) -> float:
    """A stored quantity's value within :data:`QUANTITY_BOUNDS` (parameters > 0); InputError else."""
    if not math.isfinite(value):
        raise InputError(f"must be a finite number, got {value}", source=source, field=field)
    bounds = _bounds(name)
    if bounds is not None:
        lo, hi, unit = bounds
        if not lo <= value <= hi:
            raise InputError(
                f"{value:g} is outside the plausible range {lo:g} .. {hi:g} {unit} of {name}",
                source=source,
                field=field,
            )
    elif kind == "parameter" and value <= 0:
        raise InputError(
            f"must be > 0 (a parameter identified on the log scale), got {value:g}",
            source=source,
            field=field,
        )
    return value


def check_time(value: dt.datetime, *, source: str | None, field: str = "time") -> dt.datetime:
    """A crossing time (naive UTC) within :data:`TIME_RANGE`; InputError else."""
    first, ahead = TIME_RANGE
    latest = utc_now() + ahead
    if not first <= value <= latest:
        when = "before " + first.date().isoformat() if value < first else "in the future"
        raise InputError(
            f"{value.isoformat()}Z is {when} (a crossing's time must be from {first.date().isoformat()} to "
            f"now + {ahead.days} day)",
            source=source,
            field=field,
        )
    return value


def check_name(value: Any, *, source: str | None, field: str) -> str:
    """A bridge, vehicle or session name: a non-blank string of at most :data:`NAME_MAX`
    characters without control characters (terminal escapes, bidirectional overrides)."""
    if not isinstance(value, str):
        raise InputError(f"must be a string, got {printable(repr(value))[:40]}", source=source, field=field)
    if not value.strip():
        raise InputError("must not be empty or blank", source=source, field=field)
    bad = first_control_character(value)
    if bad is not None:
        raise InputError(
            f"must not hold control characters (found {bad!r} in {printable(value)[:60]!r})",
            source=source,
            field=field,
        )
    if len(value) > NAME_MAX:
        raise InputError(f"longer than {NAME_MAX} characters ({len(value)})", source=source, field=field)
    return value
