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


def _current_umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


_UMASK = _current_umask()
RUN_REQUIRED = ("t", "x1", "x2", "acc_s1", "acc_s2", "acc_u1", "acc_u2")


def atomic_write_bytes(path: str | Path, data: bytes) -> None:
    """Write ``data`` to ``path`` atomically (temporary file in the same folder, then rename)."""
    path = Path(path)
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


def _jsonable(obj: Any) -> Any:
    if isinstance(obj, Mapping):
        return {str(k): _jsonable(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [_jsonable(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return _jsonable(obj.tolist())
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
    atomic_write_text(path, json.dumps(_jsonable(data), indent=2, allow_nan=False) + "\n")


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


def read_csv_columns(path: str | Path, required: tuple[str, ...] = ()) -> dict[str, np.ndarray]:
    """Read a numeric CSV file with a header row into named float columns.

    Raises
    ------
    InputError
        Unreadable file, a missing required column, a non-numeric or non-finite value (with
        its line and column), rows of unequal length, or fewer than two rows.
    """
    path = Path(path)
    src = str(path)
    try:
        text = path.read_text(encoding="utf-8-sig")
    except FileNotFoundError:
        raise InputError("file not found", source=src) from None
    except (OSError, UnicodeDecodeError) as exc:
        raise InputError(f"cannot read file ({exc.__class__.__name__})", source=src) from None
    reader = csv.reader(_io.StringIO(text))
    try:
        header = next(reader)
    except StopIteration:
        raise InputError("empty file (expected a header row)", source=src) from None
    header = [h.strip() for h in header]
    if len(set(header)) != len(header):
        raise InputError("duplicate column names in the header", source=src)
    for name in required:
        if name not in header:
            raise InputError(f"missing column (found: {', '.join(header)})", source=src, field=name)
    rows = []
    for lineno, row in enumerate(reader, start=2):
        if not row or all(not c.strip() for c in row):
            continue
        if len(row) != len(header):
            raise InputError(f"line {lineno} has {len(row)} values, the header {len(header)}", source=src)
        try:
            values = [float(c) for c in row]
        except ValueError:
            bad = next(i for i, c in enumerate(row) if not _is_float(c))
            raise InputError(
                f"line {lineno}: not a number: {row[bad]!r}", source=src, field=header[bad]
            ) from None
        rows.append(values)
    if len(rows) < 2:
        raise InputError("needs at least two data rows", source=src)
    data = np.array(rows, dtype=float)
    cols = {name: data[:, i] for i, name in enumerate(header)}
    for name in required:
        bad = ~np.isfinite(cols[name])
        if bad.any():
            line = int(np.argmax(bad)) + 2
            raise InputError(f"line {line}: NaN or infinite value", source=src, field=name)
    return cols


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


def prepare_out_dir(path: str | Path) -> Path:
    """Create the output folder (and parents); an existing file in its place is an InputError."""
    path = Path(path)
    if path.exists() and not path.is_dir():
        raise InputError("exists and is not a folder", source=str(path), field="--out")
    try:
        path.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise InputError(f"cannot create folder ({exc.strerror})", source=str(path), field="--out") from None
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
