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
import stat
import tempfile
from collections.abc import Mapping
from pathlib import Path
from typing import IO, Any

import numpy as np

from vbisi.base.text import printable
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


# ---------------------------------------------------------------------------------------------
# Reading input files: regular files only, size limits, paths confined, short quotations
# ---------------------------------------------------------------------------------------------

EXCERPT_CHARS = 80
"""Most characters of file content an error message quotes (:func:`excerpt`)."""
MAX_RUN_ROWS = 500_000
"""Most data rows a run CSV (a file with every column of :data:`RUN_REQUIRED`) may have: 500 s
at 1 kHz, far beyond a crossing, while ``vbisi identify``'s memory grows with the rows (about
11 kB a row: 440 MB at 20,000 rows, 760 MB at 50,000, so about 5.5 GB at the limit; a
2.4-million-row run peaked at 22 GB). Also the most rows ``vbisi simulate`` writes."""
MAX_LOG_ROWS = 20_000_000
"""Most data rows any other CSV (a sensor or GPS log, a profile) may have: 5.5 h at 1 kHz; read,
it takes 8 bytes a value (640 MB for a four-column log at the limit)."""
MAX_COLUMNS = 1000
"""Most columns a CSV header may name."""
MAX_LINE_BYTES = 1 << 20
"""Longest line (bytes) of a CSV file."""
MAX_INPUT_BYTES = 4 << 30
"""Largest input file vbisi reads, bytes (4 GiB)."""
ALLOW_OUTSIDE_ENV = "VBISI_ALLOW_OUTSIDE"
"""Environment variable that, set to ``1``, lets a session or configuration file name files
outside its own folder (:func:`resolve_inside`)."""


def excerpt(text: object, limit: int = EXCERPT_CHARS) -> str:
    """A short, printable quotation of file content for an error message.

    At most ``limit`` characters of ``str(text)``, control and other non-printable characters
    escaped (``\\x1b``, ``\\n``), and ``…`` appended when cut: what a file holds can neither
    flood the terminal nor drive it.
    """
    s = str(text)
    cut = len(s) > limit
    out = "".join(c if c.isprintable() else c.encode("unicode_escape").decode("ascii") for c in s[:limit])
    return out + "…" if cut else out


def open_input(path: str | Path, *, what: str = "a file", max_bytes: int | None = None) -> IO[bytes]:
    """Open an input file for binary reading: a regular file, at most ``max_bytes`` long.

    The file is opened without blocking (a FIFO would wait for a writer) and checked on the
    open descriptor, so what is checked is what is read: a device (``/dev/zero``), FIFO or
    socket is refused at once.

    Raises
    ------
    InputError
        Missing, a folder, not a regular file, unreadable or larger than ``max_bytes``
        (default :data:`MAX_INPUT_BYTES`).
    """
    src = str(path)
    flags = os.O_RDONLY | getattr(os, "O_NONBLOCK", 0) | getattr(os, "O_CLOEXEC", 0)
    try:
        fd = os.open(path, flags)
    except FileNotFoundError:
        raise InputError("file not found", source=src) from None
    except IsADirectoryError:
        raise InputError(f"is a folder, expected {what}", source=src) from None
    except (OSError, ValueError) as exc:
        reason = getattr(exc, "strerror", None) or exc.__class__.__name__
        raise InputError(f"cannot read file ({reason})", source=src) from None
    try:
        st = os.fstat(fd)
        if stat.S_ISDIR(st.st_mode):
            raise InputError(f"is a folder, expected {what}", source=src)
        if not stat.S_ISREG(st.st_mode):
            raise InputError(
                f"not a regular file (a device, FIFO or socket), expected {what}: "
                "vbisi reads regular files only",
                source=src,
            )
        limit = MAX_INPUT_BYTES if max_bytes is None else max_bytes
        if st.st_size > limit:
            raise InputError(f"is {st.st_size} bytes, more than the {limit} bytes vbisi reads", source=src)
        return os.fdopen(fd, "rb")
    except BaseException:
        os.close(fd)
        raise


def read_input_bytes(path: str | Path, *, what: str = "a file", max_bytes: int | None = None) -> bytes:
    """The bytes of a regular input file (see :func:`open_input`), errors as :class:`InputError`."""
    with open_input(path, what=what, max_bytes=max_bytes) as fh:
        try:
            return fh.read()
        except OSError as exc:
            raise InputError(
                f"cannot read file ({exc.strerror or exc.__class__.__name__})", source=str(path)
            ) from None


def outside_allowed() -> bool:
    """Whether the user allowed files outside a session's or configuration's folder."""
    return os.environ.get(ALLOW_OUTSIDE_ENV, "").strip().lower() in ("1", "true", "yes")


def resolve_inside(name: str, base: str | Path, *, source: str | None, field: str) -> Path:
    """A file named inside a session or configuration file, confined to that file's folder.

    Parameters
    ----------
    name : str
        The name as written (relative to ``base``).
    base : str or Path
        The folder of the file that names it.
    source, field : str
        The naming file and key, for the message.

    Returns
    -------
    Path
        ``base / name``.

    Raises
    ------
    InputError
        An empty name, a NUL, or a name that resolves (absolute, ``..``, symbolic links
        followed) outside ``base`` -- unless the environment variable :data:`ALLOW_OUTSIDE_ENV`
        is ``1``, the user's explicit permission.
    """
    if not name.strip() or "\x00" in name:
        raise InputError(f"not a usable file name: '{excerpt(name)}'", source=source, field=field)
    p = Path(name)
    full = p if p.is_absolute() else Path(base) / p
    if outside_allowed():
        return full
    how = f"set {ALLOW_OUTSIDE_ENV}=1 to allow files outside it"
    try:
        root = Path(base).resolve()
        target = full.resolve()
    except (OSError, RuntimeError) as exc:  # a symlink loop
        raise InputError(
            f"cannot resolve '{excerpt(name)}' ({exc.__class__.__name__})", source=source, field=field
        ) from None
    if not target.is_relative_to(root):
        why = "an absolute path" if p.is_absolute() else ".. or a symbolic link"
        raise InputError(
            f"'{excerpt(name)}' is outside this file's folder ({why}; {how})",
            source=source,
            field=field,
        )
    return full


def read_csv_columns(
    path: str | Path,
    required: tuple[str, ...] = (),
    bounds: Mapping[str, float] | None = None,
    *,
    max_rows: int | None = None,
) -> dict[str, np.ndarray]:
    """Read a numeric CSV file with a header row into named float columns.

    Rows are numbered as everywhere in vbisi's messages: "row N" is the N-th data row after
    the header, counted from 1 (blank lines not counted; file line N + 1 when there are none).
    The file is read as a stream (a block of rows at a time into float arrays), so memory is
    about 8 bytes a value, and a file beyond the limits is refused when the reader reaches
    them.

    Parameters
    ----------
    path : str or Path
        A regular file (:func:`open_input`).
    required : tuple of str, optional
        Columns that must be present, with finite values.
    bounds : mapping, optional
        Column name -> largest allowed magnitude (same units as the file).
    max_rows : int, optional
        Most data rows; default :data:`MAX_RUN_ROWS` for a run (``required`` holds every
        column of :data:`RUN_REQUIRED`), else :data:`MAX_LOG_ROWS`.

    Raises
    ------
    InputError
        Unreadable, binary or non-regular file, a missing required column, a non-numeric or
        non-finite value or one beyond its bound (naming its row and column), rows of unequal
        length, fewer than two rows, or more than ``max_rows`` rows, :data:`MAX_COLUMNS`
        columns or :data:`MAX_LINE_BYTES` bytes in a line. File content is quoted only as a
        short :func:`excerpt`.
    """
    path = Path(path)
    src = str(path)
    if max_rows is None:
        max_rows = MAX_RUN_ROWS if set(RUN_REQUIRED) <= set(required) else MAX_LOG_ROWS
    with open_input(path, what="a CSV file") as fh:
        header, data = _read_csv_stream(fh, src, required, max_rows)
    cols = {name: data[:, i] for i, name in enumerate(header)}
    for name in required:
        bad = ~np.isfinite(cols[name])
        if bad.any():
            k = int(np.argmax(bad))
            raise InputError(f"row {k + 1}: NaN or infinite value", source=src, field=name)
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
            raise InputError(f"row {k + 1}: {what}", source=src, field=name)
    return cols


_BLOCK_ROWS = 65536  # rows parsed into Python floats before they go into an array


def _text_lines(fh: IO[bytes], src: str):
    """The file's lines as text (UTF-8, a BOM dropped), each checked for NUL and length."""
    first = True
    while True:
        try:
            raw = fh.readline(MAX_LINE_BYTES + 1)
        except OSError as exc:
            raise InputError(
                f"cannot read file ({exc.strerror or exc.__class__.__name__})", source=src
            ) from None
        if not raw:
            return
        if b"\x00" in raw:
            raise InputError("not a text CSV file (binary data)", source=src)
        if len(raw) > MAX_LINE_BYTES:
            raise InputError(
                f"a line is longer than {MAX_LINE_BYTES} bytes: not a CSV file of numbers", source=src
            )
        try:
            line = raw.decode("utf-8-sig" if first else "utf-8")
        except UnicodeDecodeError:
            raise InputError("not a UTF-8 text file", source=src) from None
        first = False
        yield line


def _read_csv_stream(
    fh: IO[bytes], src: str, required: tuple[str, ...], max_rows: int
) -> tuple[list[str], np.ndarray]:
    """The header and the data (rows x columns) of an open CSV file (see :func:`read_csv_columns`)."""
    reader = csv.reader(_text_lines(fh, src))
    try:
        header = next(reader)
    except StopIteration:
        raise InputError("empty file (expected a header row)", source=src) from None
    except csv.Error as exc:
        raise InputError(f"not a CSV file ({exc})", source=src) from None
    header = [h.strip() for h in header]
    if len(header) > MAX_COLUMNS:
        raise InputError(f"the header has {len(header)} columns, more than {MAX_COLUMNS}", source=src)
    if len(set(header)) != len(header):
        raise InputError("duplicate column names in the header", source=src)
    for name in required:
        if name not in header:
            raise InputError(f"missing column (found: {excerpt(', '.join(header))})", source=src, field=name)
    blocks: list[np.ndarray] = []
    rows: list[list[float]] = []
    n = 0
    try:
        for row in reader:
            if not row or all(not c.strip() for c in row):
                continue
            n += 1
            if n > max_rows:
                raise InputError(
                    f"more than {max_rows} data rows, the most vbisi reads from this kind of file "
                    '(docs/interface.md, "Input files")',
                    source=src,
                )
            if len(row) != len(header):
                raise InputError(f"row {n} has {len(row)} values, the header {len(header)}", source=src)
            try:
                rows.append([float(c) for c in row])
            except ValueError:
                bad = next(i for i, c in enumerate(row) if not _is_float(c))
                raise InputError(
                    f"row {n}: not a number: '{excerpt(row[bad], 40)}'", source=src, field=header[bad]
                ) from None
            if len(rows) == _BLOCK_ROWS:
                blocks.append(np.array(rows, dtype=float))
                rows = []
    except csv.Error as exc:
        raise InputError(f"not a CSV file ({excerpt(exc, 160)})", source=src) from None
    if n < 2:
        raise InputError("needs at least two data rows", source=src)
    if rows:
        blocks.append(np.array(rows, dtype=float))
    del rows
    data = blocks[0] if len(blocks) == 1 else np.concatenate(blocks)
    return header, data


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
    raw = read_input_bytes(path, what="a JSON file")
    try:
        data = json.loads(raw.decode("utf-8-sig"))
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise InputError(f"cannot read JSON ({excerpt(exc, 160)})", source=str(path)) from None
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
