"""Readers for road-profile files: CSV / two-column text and UMTRI ERD.

This is an edge module: it reads files and returns :class:`vbisi.model.road.RoadProfile` objects in
SI units (m). Every problem with a file is reported as :class:`vbisi.errors.InputError` naming
the file (``source``), and where possible the line and the column or header keyword (``field``).
"""

from __future__ import annotations

import math
import os
import re
from pathlib import Path
from types import MappingProxyType

import numpy as np

from vbisi.errors import InputError
from vbisi.io.files import excerpt, read_input_bytes
from vbisi.model.road import RoadProfile

__all__ = ["LENGTH_UNITS", "MAX_PROFILE_BYTES", "read_erd", "read_profile_csv"]

MAX_PROFILE_BYTES = 256 << 20
"""Largest road-profile file read, bytes (256 MiB: 10 million points; read whole, a point
takes a few hundred bytes while it is parsed)."""

#: Length units understood in ERD headers (and ``x_unit`` / ``elevation_unit``): metres per unit.
LENGTH_UNITS = MappingProxyType(
    {
        "m": 1.0,
        "meter": 1.0,
        "meters": 1.0,
        "metre": 1.0,
        "metres": 1.0,
        "km": 1000.0,
        "cm": 0.01,
        "mm": 0.001,
        "um": 1e-6,
        "micron": 1e-6,
        "microns": 1e-6,
        "in": 0.0254,
        "inch": 0.0254,
        "inches": 0.0254,
        "ft": 0.3048,
        "feet": 0.3048,
        "foot": 0.3048,
        "mi": 1609.344,
        "mile": 1609.344,
        "miles": 1609.344,
        "mil": 2.54e-5,
        "mils": 2.54e-5,
    }
)

# A plain decimal number: no hex, no underscores, no nan/inf words.
_NUMBER = re.compile(r"[+-]?(?:\d+\.?\d*|\.\d+)(?:[eE][+-]?\d+)?")
_NONFINITE = re.compile(r"[+-]?(?:nan|inf|infinity)", re.IGNORECASE)


def _read_text(path) -> tuple[str, str]:
    """Return ``(source, text)`` of a UTF-8 text file, or raise InputError naming it."""
    try:
        source = os.fsdecode(path)
    except TypeError:
        raise InputError(f"not a file path: {excerpt(repr(path))}") from None
    raw = read_input_bytes(source, what="a road profile file", max_bytes=MAX_PROFILE_BYTES)
    try:
        text = raw.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        raise InputError(
            f"not a UTF-8 text file (byte {exc.start} is {raw[exc.start]:#04x})", source=source
        ) from None
    if "\x00" in text:
        raise InputError("not a text file (contains NUL bytes)", source=source)
    return source, text


def _number(token: str, *, source: str, line: int, field: str) -> float:
    """Parse one decimal number; reject NaN, infinities and non-numbers."""
    t = token.strip()
    if _NONFINITE.fullmatch(t):
        raise InputError(f"row {line}: non-finite value '{excerpt(t)}'", source=source, field=field)
    if not _NUMBER.fullmatch(t):
        raise InputError(f"row {line}: '{excerpt(t)}' is not a number", source=source, field=field)
    value = float(t)
    if not math.isfinite(value):
        raise InputError(f"row {line}: '{excerpt(t)}' overflows a float", source=source, field=field)
    return value


def _split(line: str) -> list[str]:
    """Split on commas if the line has any, else on whitespace."""
    if "," in line:
        return [t.strip() for t in line.split(",")]
    return line.split()


def _check_increasing(x: np.ndarray, lines: list[int], *, source: str) -> None:
    bad = np.flatnonzero(~(np.diff(x) > 0))
    if bad.size:
        i = bad[0] + 1
        raise InputError(
            f"row {lines[i]}: x = {float(x[i])!r} is not greater than the previous "
            f"x = {float(x[i - 1])!r} "
            f"(row {lines[i - 1]}); x must be strictly increasing",
            source=source,
            field="x",
        )


def read_profile_csv(path) -> RoadProfile:
    """Read a road profile from a CSV or a two-column text file.

    Parameters
    ----------
    path : str or os.PathLike
        The file. Two layouts are accepted:

        * CSV with a header row naming the columns ``x`` and ``elevation`` (case-insensitive,
          in any order; other columns are ignored), comma-separated, values in metres;
        * no header: two numeric columns ``x  elevation`` in metres, separated by whitespace or
          by one comma (like the Šorel–Šroubek profiles).

        Blank lines and lines starting with ``#`` are skipped anywhere.

    Returns
    -------
    RoadProfile
        ``x`` and ``elevation`` in m, ``interpolation="linear"`` (a measured profile),
        ``name`` the file's stem.

    Raises
    ------
    InputError
        With ``source`` the file, if it cannot be read or is not UTF-8 text; if the header lacks
        a column (``field`` the column) or repeats one; if a row has the wrong number of fields,
        a value that is not a finite decimal number (NaN, inf, text; ``field`` the column and the
        line number in the message); if there are fewer than two rows; or if ``x`` is not
        strictly increasing.
    """
    source, text = _read_text(path)
    rows: list[tuple[int, list[str]]] = []
    for number, raw in enumerate(text.splitlines(), start=1):
        line = raw.strip()
        if line and not line.startswith("#"):
            rows.append((number, _split(line)))
    if not rows:
        raise InputError("no data rows", source=source)

    _, first = rows[0]
    is_header = not all(_NUMBER.fullmatch(t) or _NONFINITE.fullmatch(t) for t in first)
    if is_header:
        names = [t.strip().strip('"').strip("'").lower() for t in first]
        for col in ("x", "elevation"):
            if col not in names:
                raise InputError(
                    f"the header '{excerpt(', '.join(first))}' has no column {col!r}",
                    source=source,
                    field=col,
                )
            if names.count(col) > 1:
                raise InputError(
                    f"the header names column {col!r} twice",
                    source=source,
                    field=col,
                )
        n_fields = len(names)
        ix, ie = names.index("x"), names.index("elevation")
        data = rows[1:]
    else:
        n_fields, ix, ie = 2, 0, 1
        data = rows

    x = np.empty(len(data))
    e = np.empty(len(data))
    lines = []
    # "row N": the N-th data row (after the header, blank and comment lines not counted)
    for k, (_, fields) in enumerate(data):
        number = k + 1
        if len(fields) != n_fields:
            raise InputError(
                f"row {number}: expected {n_fields} fields, found {len(fields)}",
                source=source,
                field="elevation" if len(fields) < n_fields else None,
            )
        x[k] = _number(fields[ix], source=source, line=number, field="x")
        e[k] = _number(fields[ie], source=source, line=number, field="elevation")
        lines.append(number)
    if x.size < 2:
        raise InputError(f"needs at least 2 data rows, found {x.size}", source=source, field="x")
    _check_increasing(x, lines, source=source)
    try:
        return RoadProfile(x, e, interpolation="linear", name=Path(source).stem)
    except InputError as exc:  # pragma: no cover - the checks above cover RoadProfile's
        raise InputError(exc.reason, source=source, field=exc.field) from None


def _unit_factor(name: str, *, source: str, field: str) -> float:
    key = name.strip().lower().rstrip(".")
    if key not in LENGTH_UNITS:
        raise InputError(
            f"unknown length unit '{excerpt(name)}'; known: {', '.join(sorted(LENGTH_UNITS))}",
            source=source,
            field=field,
        )
    return LENGTH_UNITS[key]


_KEYWORDS = ("UNITSNAME", "UNITSNAM", "SHORTNAME", "SHORTNAM", "XUNITS", "TITLE")


def read_erd(path, *, x_unit: str | None = None, elevation_unit: str | None = None) -> list[RoadProfile]:
    """Read the profiles of a UMTRI/ProVAL ERD file (text data).

    Parameters
    ----------
    path : str or os.PathLike
        The ERD file.
    x_unit, elevation_unit : str, optional
        Units of the sample interval and of the elevations (``"m"``, ``"mm"``, ``"ft"``,
        ``"in"``, ... see :data:`LENGTH_UNITS`). They override the header's ``XUNITS`` and
        ``UNITSNAM`` lines, and are required when those lines are missing.

    Returns
    -------
    list of RoadProfile
        One profile per channel, in file order: ``x = i * dx`` (m) for ``i = 0 .. NPTS-1``,
        elevation in m, ``interpolation="linear"``, ``name`` the channel's ``SHORTNAM`` (or
        ``"<stem>[<i>]"``).

    Raises
    ------
    InputError
        With ``source`` the file and ``field`` the header item or line, for anything that does
        not fit the layout below.

    Notes
    -----
    Supported layout (UMTRI ERD format, version 2, text data):

    1. first line starting with ``ERDFILEV2`` (or ``ERD-FILE``);
    2. the second line, comma- (or whitespace-) separated numbers; of these, the 1st is the
       number of channels NCHAN, the 2nd the number of samples per channel NPTS and the 6th
       the sample interval dx (in ``XUNITS``); e.g.
       ``3, 6295, -1, 1, 5, 0.0250, -1,`` (an LTPP file). The other numbers (storage format
       flags, and in some writers start and scale values) are **not** interpreted;
    3. keyword lines until a line ``END``: ``XUNITS`` (unit of dx), ``UNITSNAM`` (the unit of
       each channel, one per channel or one for all), ``SHORTNAM`` (channel names); other
       lines (``TITLE``, ``DATE``, comments) are ignored;
    4. after ``END``, NCHAN x NPTS numbers separated by whitespace or commas, sample by sample
       (each row holds one sample of every channel).

    Not supported: binary data (a separate ``.bin`` file), a start position other than 0
    (shift ``x`` yourself), and the ERD scale-factor fields (the units come from the
    ``XUNITS`` / ``UNITSNAM`` names). Elevations are converted to m by the unit's factor.
    """
    source, text = _read_text(path)
    lines = text.splitlines()
    if not lines or not re.match(r"\s*(ERDFILEV2|ERD-FILE)", lines[0], re.IGNORECASE):
        raise InputError(
            "line 1: not an ERD file (expected 'ERDFILEV2.00' or 'ERD-FILE')",
            source=source,
            field="ERDFILE",
        )
    if len(lines) < 2:
        raise InputError("line 2: missing the header numbers", source=source, field="header")
    tokens = [t for t in re.split(r"[,\s]+", lines[1].strip()) if t]
    if len(tokens) < 6:
        raise InputError(
            f"line 2: expected at least 6 header numbers, found {len(tokens)}",
            source=source,
            field="header",
        )
    head = [_number(t, source=source, line=2, field="header") for t in tokens[:6]]
    nchan, npts, dx_raw = head[0], head[1], head[5]
    if nchan != int(nchan) or nchan < 1:
        raise InputError(
            f"line 2: NCHAN must be a positive integer, got '{excerpt(tokens[0])}'",
            source=source,
            field="NCHAN",
        )
    if npts != int(npts) or npts < 2:
        raise InputError(
            f"line 2: NPTS must be an integer >= 2, got '{excerpt(tokens[1])}'", source=source, field="NPTS"
        )
    if not dx_raw > 0:
        raise InputError(
            f"line 2: the sample interval must be > 0, got '{excerpt(tokens[5])}'", source=source, field="DX"
        )
    nchan, npts = int(nchan), int(npts)

    keys: dict[str, str] = {}
    end_line = None
    for number in range(3, len(lines) + 1):
        line = lines[number - 1]
        if line.strip().upper() == "END":
            end_line = number
            break
        upper = line.upper()
        for kw in _KEYWORDS:
            if upper.startswith(kw):
                keys[kw[:8]] = line[len(kw) :]
                break
    if end_line is None:
        raise InputError("no 'END' line closing the header", source=source, field="END")

    values = []
    for number in range(end_line + 1, len(lines) + 1):
        for token in re.split(r"[,\s]+", lines[number - 1].strip()):
            if token:
                values.append(_number(token, source=source, line=number, field="data"))
    expected = nchan * npts
    if len(values) != expected:
        hint = " (binary ERD data are not supported)" if not values else ""
        raise InputError(
            f"expected {expected} data values after END ({nchan} channels x {npts} samples), "
            f"found {len(values)}{hint}",
            source=source,
            field="data",
        )

    if x_unit is not None:
        fx = _unit_factor(x_unit, source=source, field="x_unit")
    elif "XUNITS" in keys and keys["XUNITS"].split():
        fx = _unit_factor(keys["XUNITS"].split()[0], source=source, field="XUNITS")
    else:
        raise InputError("no XUNITS line; pass x_unit=...", source=source, field="XUNITS")
    if elevation_unit is not None:
        fe = np.full(nchan, _unit_factor(elevation_unit, source=source, field="elevation_unit"))
    elif "UNITSNAM" in keys and keys["UNITSNAM"].split():
        units = keys["UNITSNAM"].split()
        if len(units) == 1:
            units = units * nchan
        if len(units) != nchan:
            raise InputError(f"{len(units)} units for {nchan} channels", source=source, field="UNITSNAM")
        fe = np.array([_unit_factor(u, source=source, field="UNITSNAM") for u in units])
    else:
        raise InputError("no UNITSNAM line; pass elevation_unit=...", source=source, field="UNITSNAM")
    names = keys.get("SHORTNAM", "").split()
    if len(names) != nchan:
        names = [f"{Path(source).stem}[{i}]" for i in range(nchan)]

    data = np.asarray(values).reshape(npts, nchan) * fe
    x = dx_raw * fx * np.arange(npts)
    try:
        return [
            RoadProfile(x.copy(), data[:, i].copy(), interpolation="linear", name=names[i])
            for i in range(nchan)
        ]
    except InputError as exc:
        raise InputError(exc.reason, source=source, field=exc.field) from None
