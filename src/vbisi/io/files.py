"""Files: run CSVs, JSON results, atomic writes. Edge module (the core never imports it).

Every writer writes to a temporary file in the destination folder and renames it into place
(``os.replace``), so an output file is either whole or absent.
"""

from __future__ import annotations

import contextlib
import csv
import io as _io
import json
import math
import os
import tempfile
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from vbisi.errors import InputError
from vbisi.model.params import CHANNELS


def celsius(value: float, *, source: str | None = None, field: str = "temperature") -> float:
    """A temperature in deg C within -90..90 (a value in kelvin or Fahrenheit is refused)."""
    if not -90.0 <= value <= 90.0:
        hint = " (in kelvin?)" if 180.0 <= value <= 370.0 else ""
        raise InputError(f"deg C between -90 and 90, got {value:g}{hint}", source=source, field=field)
    return value


def _current_umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


_UMASK = _current_umask()
RUN_REQUIRED = ("t", "x1", "x2", *CHANNELS)

STANDARD_GRAVITY = 9.80665  # m/s^2
ACC_LIMIT_G = 50.0
"""Largest acceleration magnitude a run may hold, in g: beyond the range of a vehicle's
accelerometers (typically +-2 to +-16 g), so a larger value is a corrupt sample (docs/guarantees.md)."""
ACC_LIMIT = ACC_LIMIT_G * STANDARD_GRAVITY
""":data:`ACC_LIMIT_G` in m/s^2."""
POSITION_LIMIT_M = 1.0e6
"""Largest axle position magnitude a run may hold, m (1000 km from the bridge entrance)."""
RUN_BOUNDS = {
    "x1": POSITION_LIMIT_M,
    "x2": POSITION_LIMIT_M,
    **{name: ACC_LIMIT for name in CHANNELS},
}
"""Magnitude bounds of the run CSV's columns (see :func:`read_csv_columns`)."""


def atomic_write_bytes(path: str | Path, data: bytes) -> None:
    """Write ``data`` to ``path`` atomically (temporary file in the same folder, then rename).

    Raises
    ------
    InputError
        The folder cannot be written (permissions, immutable, read-only, full): the
        destination is then left as it was.
    """
    path = Path(path)
    try:
        _atomic_write_bytes(path, data)
    except OSError as exc:
        raise InputError(
            f"cannot write ({exc.strerror or exc.__class__.__name__})", source=str(path)
        ) from None


def _atomic_write_bytes(path: Path, data: bytes) -> None:
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        os.chmod(tmp, 0o666 & ~_UMASK)  # mkstemp makes 0600; give the file ordinary permissions
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
        raise


def atomic_write_text(path: str | Path, text: str) -> None:
    """Write UTF-8 text atomically."""
    atomic_write_bytes(path, text.encode("utf-8"))


def jsonable(obj: Any) -> Any:
    """``obj`` with NumPy values as plain Python ones, ready for :func:`json.dumps`.

    Mappings get string keys, tuples and arrays become lists, NumPy scalars Python numbers, a
    non-finite float None (JSON's null) and a Path its string; anything else is returned as is.
    """
    if isinstance(obj, Mapping):
        return {str(k): jsonable(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [jsonable(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return jsonable(obj.tolist())
    if isinstance(obj, np.floating | float):
        v = float(obj)
        return v if math.isfinite(v) else None
    if isinstance(obj, np.integer):
        return int(obj)
    if isinstance(obj, np.bool_):
        return bool(obj)
    if isinstance(obj, Path):
        return str(obj)
    return obj


def write_json(path: str | Path, data: Mapping[str, Any]) -> None:
    """Write a JSON document atomically (NumPy values converted, non-finite floats as null)."""
    atomic_write_text(path, json.dumps(jsonable(data), indent=2, allow_nan=False) + "\n")


def write_csv(path: str | Path, columns: Mapping[str, np.ndarray]) -> None:
    """Write equal-length columns with a header row, atomically, at full float precision."""
    names = list(columns)
    arrays = [np.asarray(columns[n], dtype=float).ravel() for n in names]
    n = {a.size for a in arrays}
    if len(n) != 1:
        raise ValueError(f"columns have different lengths: {sorted(n)}")
    buf = _io.StringIO()
    buf.write(",".join(names) + "\n")
    np.savetxt(buf, np.column_stack(arrays), delimiter=",", fmt="%.17g")
    atomic_write_text(path, buf.getvalue())


def read_csv_columns(
    path: str | Path,
    required: tuple[str, ...] = (),
    bounds: Mapping[str, float] | None = None,
) -> dict[str, np.ndarray]:
    """Read a numeric CSV file with a header row into named float columns.

    Rows are numbered as everywhere in vbisi's messages: "row N" is the N-th data row after
    the header, counted from 1 (blank lines not counted; file line N + 1 when there are none).

    Parameters
    ----------
    path : str or Path
    required : tuple of str, optional
        Columns that must be present, with finite values.
    bounds : mapping, optional
        Column name -> largest allowed magnitude (same units as the file).

    Raises
    ------
    InputError
        Unreadable or binary file, a missing required column, a non-numeric or non-finite
        value or one beyond its bound (naming its row and column), rows of unequal length, or
        fewer than two rows.
    """
    path = Path(path)
    src = str(path)
    try:
        raw = path.read_bytes()
    except FileNotFoundError:
        raise InputError("file not found", source=src) from None
    except IsADirectoryError:
        raise InputError("is a folder, expected a CSV file", source=src) from None
    except OSError as exc:
        raise InputError(f"cannot read file ({exc.strerror or exc.__class__.__name__})", source=src) from None
    if b"\x00" in raw:
        raise InputError("not a text CSV file (binary data)", source=src)
    try:
        text = raw.decode("utf-8-sig")
    except UnicodeDecodeError:
        raise InputError("not a UTF-8 text file", source=src) from None
    reader = csv.reader(_io.StringIO(text))
    try:
        header = next(reader)
    except StopIteration:
        raise InputError("empty file (expected a header row)", source=src) from None
    except csv.Error as exc:
        raise InputError(f"not a CSV file ({exc})", source=src) from None
    header = [h.strip() for h in header]
    if len(set(header)) != len(header):
        raise InputError("duplicate column names in the header", source=src)
    for name in required:
        if name not in header:
            raise InputError(f"missing column (found: {', '.join(header)})", source=src, field=name)
    rows = []
    numbers = []
    try:
        for row in reader:
            if not row or all(not c.strip() for c in row):
                continue
            rowno = len(rows) + 1
            if len(row) != len(header):
                raise InputError(f"row {rowno} has {len(row)} values, the header {len(header)}", source=src)
            try:
                values = [float(c) for c in row]
            except ValueError:
                bad = next(i for i, c in enumerate(row) if not _is_float(c))
                raise InputError(
                    f"row {rowno}: not a number: {row[bad][:40]!r}", source=src, field=header[bad]
                ) from None
            rows.append(values)
            numbers.append(rowno)
    except csv.Error as exc:
        raise InputError(f"not a CSV file ({exc})", source=src) from None
    if len(rows) < 2:
        raise InputError("needs at least two data rows", source=src)
    data = np.array(rows, dtype=float)
    cols = {name: data[:, i] for i, name in enumerate(header)}
    for name in required:
        bad = ~np.isfinite(cols[name])
        if bad.any():
            k = int(np.argmax(bad))
            raise InputError(f"row {numbers[k]}: NaN or infinite value", source=src, field=name)
    for name, limit in (bounds or {}).items():
        if name not in cols:
            continue
        with np.errstate(invalid="ignore"):
            bad = ~(np.abs(cols[name]) <= limit)
        if bad.any():
            k = int(np.argmax(bad))
            v = cols[name][k]
            what = (
                "NaN or infinite value"
                if not np.isfinite(v)
                else f"|{v:.6g}| exceeds {limit:.6g}{_unit_hint(limit)}"
            )
            raise InputError(f"row {numbers[k]}: {what}", source=src, field=name)
    return cols


def _unit_hint(limit: float) -> str:
    """What a bound of :data:`RUN_BOUNDS` means, and the unit mistake that usually breaks it."""
    if limit == ACC_LIMIT:
        beyond = f"{ACC_LIMIT_G:g} g, beyond any vehicle accelerometer"
        return f" m/s^2 ({beyond}: are the values in mm/s^2 or milli-g?)"
    if limit == POSITION_LIMIT_M:
        return " m (1000 km from the bridge entrance: are the positions in mm?)"
    return ""


def _is_float(s: str) -> bool:
    try:
        float(s)
    except ValueError:
        return False
    return True


def read_json(path: str | Path) -> dict[str, Any]:
    """Read a JSON object, errors as :class:`InputError`."""
    path = Path(path)
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise InputError("file not found", source=str(path)) from None
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise InputError(f"cannot read JSON ({exc})", source=str(path)) from None
    if not isinstance(data, dict):
        raise InputError("expected a JSON object", source=str(path))
    return data


def check_writable(path: str | Path, *, is_file: bool = False, field: str = "--out") -> None:
    """Check, before any work, that an output folder (or file) can be written; write nothing.

    The nearest existing folder on the way to ``path`` (``path`` itself when it exists) must
    be a folder in which a file can be created: a probe file is created there with
    :func:`tempfile.mkstemp` and deleted at once, which catches what a permission check would
    miss (read-only mounts, ``chattr +i``, root's ignoring of mode bits).

    Parameters
    ----------
    path : str or Path
        The output folder (``is_file=False``) or output file (``is_file=True``).
    is_file : bool, optional
        Whether ``path`` names a file to write rather than a folder.
    field : str, optional
        The option named in the error message.

    Raises
    ------
    InputError
        ``path`` (or a parent) is a file where a folder is needed, ``path`` is a folder where a
        file is needed, or the folder cannot be written.
    """
    path = Path(path)
    src = str(path)
    if is_file:
        if path.is_dir():
            raise InputError("is a folder (expected a file name)", source=src, field=field)
        folder = path.parent
    else:
        if path.exists() and not path.is_dir():
            raise InputError("exists and is not a folder", source=src, field=field)
        folder = path
    folder = Path(os.path.abspath(folder))
    while not folder.exists():
        folder = folder.parent
    if not folder.is_dir():
        raise InputError(f"cannot create the folder: {folder} is not a folder", source=src, field=field)
    try:
        fd, probe = tempfile.mkstemp(prefix=".vbisi-probe-", dir=folder)
    except OSError as exc:
        raise InputError(
            f"cannot write into {folder} ({exc.strerror or exc.__class__.__name__})", source=src, field=field
        ) from None
    os.close(fd)
    with contextlib.suppress(OSError):
        os.unlink(probe)


def prepare_out_dir(path: str | Path) -> Path:
    """Create the output folder (and parents) and check that it can be written.

    Raises
    ------
    InputError
        A file in its place, or a folder that cannot be created or written.
    """
    path = Path(path)
    if path.exists() and not path.is_dir():
        raise InputError("exists and is not a folder", source=str(path), field="--out")
    try:
        path.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise InputError(f"cannot create folder ({exc.strerror})", source=str(path), field="--out") from None
    check_writable(path)
    return path


def write_rows(path: str | Path, rows: list[Mapping[str, Any]]) -> None:
    """Write dict rows (mixed text and numbers) as CSV with a header, atomically.

    The header is the union of the rows' keys in first-seen order; floats at full precision;
    NaN as an empty cell.
    """
    names: list[str] = []
    for row in rows:
        for key in row:
            if key not in names:
                names.append(key)
    buf = _io.StringIO()
    writer = csv.writer(buf, lineterminator="\n")
    writer.writerow(names)
    for row in rows:
        out = []
        for key in names:
            v = row.get(key, "")
            if isinstance(v, float | np.floating):
                out.append("" if not math.isfinite(v) else repr(float(v)))
            else:
                out.append(v)
        writer.writerow(out)
    atomic_write_text(path, buf.getvalue())


# ---------------------------------------------------------------------------------------------
# Outputs that stay outputs: never an input, never outside their folder (docs/guarantees.md)
# ---------------------------------------------------------------------------------------------

_TMP_RANDOM = r"[a-z0-9_]{8}"
"""The random part :func:`tempfile.mkstemp` puts in the names of :func:`atomic_write_bytes`'s
temporaries (8 characters of ``tempfile._RandomNameSequence``)."""


def is_own_temporary(name: str, targets: tuple[str, ...] | list[str]) -> bool:
    """Whether ``name`` is a temporary that :func:`atomic_write_bytes` made for one of ``targets``.

    The writer names it ``.TARGET.XXXXXXXX.tmp`` (``XXXXXXXX``: 8 of ``a-z0-9_``); anything else
    (a user's ``.draft.tmp``) is not vbisi's and is left alone.
    """
    import re

    return any(re.fullmatch(rf"\.{re.escape(t)}\.{_TMP_RANDOM}\.tmp", name) for t in targets)


def has_control_characters(text: str) -> bool:
    """Whether ``text`` holds a control or format character (a terminal escape, a bidi override)."""
    import unicodedata

    return any(unicodedata.category(c) in ("Cc", "Cf") for c in text)


def printable(text: str) -> str:
    """``text`` with its control and format characters escaped (``\\x1b``), safe to print."""
    import unicodedata

    return "".join(
        c.encode("unicode_escape").decode("ascii") if unicodedata.category(c) in ("Cc", "Cf") else c
        for c in str(text)
    )


def same_file(a: str | Path, b: str | Path) -> bool:
    """Whether two paths name the same file (one inode, or one resolved path if either is absent)."""
    try:
        if os.path.samefile(a, b):
            return True
    except OSError:
        pass
    return os.path.realpath(a) == os.path.realpath(b)


def refuse_overwriting_inputs(
    outputs: list[str | Path] | tuple[str | Path, ...],
    inputs: list[tuple[str | Path | None, str]],
    *,
    field: str = "--out",
) -> None:
    """Refuse, before any work, an output that would replace one of the command's inputs.

    Parameters
    ----------
    outputs : list of path
        The files the command would write.
    inputs : list of (path or None, str)
        The files it reads, each with what it is (``"--run"``, ``"the result"``); None is skipped.
    field : str, optional
        The option named in the error.

    Raises
    ------
    InputError
        An output is the same file as an input (compared by inode and by resolved path, so a
        symbolic or hard link to an input is caught too); the message names both.
    """
    for out in outputs:
        for path, what in inputs:
            if path is not None and same_file(out, path):
                raise InputError(
                    f"would overwrite the input {printable(str(path))} ({what}): write the output elsewhere",
                    source=printable(str(out)),
                    field=field,
                )
