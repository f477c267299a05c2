"""A batch's output folder: the lock that keeps it to one batch, the names of its run folders,
the hashes that make it resumable, and its own temporaries.

Everything a batch writes lies inside ``--out``: each run's folder is named by :func:`safe_stem`
(:func:`unique_stems` tells runs of one name apart), the folder is held by
:func:`out_dir_lock` while the batch runs, and a result records the SHA-256 of the bytes it was
computed from (:func:`read_hashed`).
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import os
import socket
from collections.abc import Callable
from pathlib import Path
from typing import Any

from vbisi.base.text import has_control_characters, printable
from vbisi.errors import InputError
from vbisi.io.config import IdentificationConfig
from vbisi.io.files import is_own_temporary, jsonable

__all__ = [
    "JOINT_STEM",
    "LOCK_NAME",
    "RUN_OUTPUTS",
    "clean_temporaries",
    "config_hash",
    "file_hash",
    "out_dir_lock",
    "read_hashed",
    "safe_stem",
    "unique_stems",
]

JOINT_STEM = "joint"
"""The folder of the joint result inside ``--out`` (no run may take its name)."""


def file_hash(path: str | Path) -> str | None:
    """SHA-256 (hex) of a file's bytes; None when it cannot be read."""
    h = hashlib.sha256()
    try:
        with open(path, "rb") as fh:
            for block in iter(lambda: fh.read(1 << 20), b""):
                h.update(block)
    except OSError:
        return None
    return h.hexdigest()


def read_hashed(path: Path, read: Callable[[Path], Any]) -> tuple[Any, str]:
    """``read(path)`` and the SHA-256 of the bytes it read.

    The file is hashed before and after it is read (and its size, inode and modification time
    compared): a file replaced or rewritten meanwhile is refused, so the hash a result records
    is that of the data it was computed from.

    Raises
    ------
    InputError
        The file changed while it was read (or cannot be read at all).
    """
    before = _stat_key(path)
    h0 = file_hash(path)
    data = read(path)
    h1 = file_hash(path)
    if h0 is None or h0 != h1 or before != _stat_key(path):
        raise InputError(
            "the file changed while it was read (replaced or rewritten during the batch): "
            "run the batch again when it is complete",
            source=printable(str(path)),
        )
    return data, h0


def _stat_key(path: Path) -> tuple[int, ...] | None:
    try:
        st = os.stat(path)
    except OSError:
        return None
    return (st.st_dev, st.st_ino, st.st_size, st.st_mtime_ns)


def config_hash(config: IdentificationConfig) -> str:
    """SHA-256 (hex) of the resolved identification configuration (canonical JSON)."""
    text = json.dumps(jsonable(config.to_dict()), sort_keys=True, separators=(",", ":"), allow_nan=True)
    return hashlib.sha256(text.encode("utf-8")).hexdigest()


RUN_OUTPUTS = ("result.json", "road.csv", "bridge.csv", "joint.json")
"""The files a batch writes into a run's (or the joint run's) folder."""


LOCK_NAME = ".vbisi.lock"
"""The lock file a batch holds in its output folder (:func:`out_dir_lock`)."""


def clean_temporaries(folder: Path) -> None:
    """Remove the temporary files of an atomic write that a killed process left behind: only
    vbisi's own (``.result.json.XXXXXXXX.tmp`` and the like), never a user's ``.draft.tmp``."""
    if folder.is_dir() and not folder.is_symlink():
        for tmp in folder.glob(".*.tmp"):
            if is_own_temporary(tmp.name, RUN_OUTPUTS) and tmp.is_file() and not tmp.is_symlink():
                with contextlib.suppress(OSError):
                    tmp.unlink()


def _pid_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # alive, another user's
        return True
    except (OSError, OverflowError):
        return False
    return True


def _holder(lock: Path) -> tuple[int, str]:
    """The pid and host written in a lock file (0, "" when unreadable)."""
    try:
        words = lock.read_text("utf-8").split()
        return int(words[0]), (words[1] if len(words) > 1 else "")
    except (OSError, ValueError, IndexError, UnicodeDecodeError):
        return 0, ""


def _busy(out: Path, pid: int, host: str) -> InputError:
    where = f"pid {pid}" + (f" on {host}" if host and host != socket.gethostname() else "")
    return InputError(
        f"another vbisi batch ({where}) is writing into this folder (it holds {LOCK_NAME}): wait "
        "for it to finish, or give another --out",
        source=printable(str(out)),
        field="--out",
    )


@contextlib.contextmanager
def out_dir_lock(out: Path):
    """Hold ``OUT/.vbisi.lock`` for a batch: a second batch on the same folder is refused.

    The lock is an advisory ``flock`` on the file, which the system releases when its holder
    dies, so a lock left by a killed batch is taken over at once; the file records the
    holder's pid and host for the message. Where ``fcntl`` is missing the file itself is the
    lock (created with ``O_CREAT | O_EXCL``), taken over when its pid is no longer alive.

    Raises
    ------
    InputError
        Another live batch holds the lock (field ``--out``, naming its pid).
    """
    lock = out / LOCK_NAME
    stamp = f"{os.getpid()} {socket.gethostname()}\n".encode()
    try:
        import fcntl
    except ImportError:  # pragma: no cover - not on POSIX
        fcntl = None
    if fcntl is None:  # pragma: no cover - not on POSIX
        for _ in range(2):
            try:
                fd = os.open(lock, os.O_CREAT | os.O_EXCL | os.O_WRONLY, 0o644)
                break
            except FileExistsError:
                pid, host = _holder(lock)
                if pid and _pid_alive(pid):
                    raise _busy(out, pid, host) from None
                with contextlib.suppress(OSError):
                    lock.unlink()  # a dead holder's
        else:
            raise _busy(out, *_holder(lock))
        try:
            os.write(fd, stamp)
            os.close(fd)
            yield lock
        finally:
            with contextlib.suppress(OSError):
                lock.unlink()
        return
    while True:
        try:
            fd = os.open(lock, os.O_RDWR | os.O_CREAT | getattr(os, "O_NOFOLLOW", 0), 0o644)
        except OSError as exc:
            raise InputError(
                f"cannot create the lock {LOCK_NAME} ({exc.strerror or exc.__class__.__name__})",
                source=printable(str(out)),
                field="--out",
            ) from None
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            os.close(fd)
            raise _busy(out, *_holder(lock)) from None
        try:  # the file may have been removed by its last holder between our open and flock
            same = os.path.samestat(os.fstat(fd), os.stat(lock))
        except OSError:
            same = False
        if same:
            break
        os.close(fd)
    try:
        os.ftruncate(fd, 0)
        os.write(fd, stamp)
        yield lock
    finally:
        with contextlib.suppress(OSError):
            lock.unlink()  # before the unlock: whoever opens the path next makes a new file
        os.close(fd)


def safe_stem(stem: str) -> str:
    """A run's result folder name made from its file's stem, confined to ``--out``.

    Leading dots are dropped (``...csv``'s stem ``..`` would name ``--out``'s parent, ``..csv``'s
    ``.`` the folder itself, and ``.x`` a hidden folder), path separators become ``_``; a stem
    left empty is ``run``. So ``DIR/<name>/`` is always a child of ``DIR``.
    """
    name = stem.replace("/", "_").replace("\\", "_").replace("\0", "_").lstrip(".")
    return name or "run"


def _safe_part(part: str) -> str:
    """A parent folder's name as a qualifier of a repeated stem ("" for the root)."""
    return part.replace("/", "_").replace("\\", "_").lstrip(".")


def unique_stems(paths: list[Path]) -> list[str]:
    """Result folder names: the file's stem, qualified by as many parent folders as it takes.

    ``vbisi simulate`` and ``vbisi preprocess`` name every run ``run.csv`` in its own folder
    (``crossing_01/run.csv``, ...), and sessions repeat the crossing folders
    (``session_1/crossing_01/run.csv``, ``session_2/crossing_01/run.csv``): a repeated stem is
    prefixed by its parent folders, nearest first, until the names differ
    (``crossing_01-run``, or ``session_1-crossing_01-run``). Only the same file named twice is
    an error.
    """
    for p in paths:
        if has_control_characters(str(p)):
            raise InputError(
                "the run file's path holds a control character (a terminal escape?): rename it",
                source=printable(str(p)),
                field="RUN",
            )
    resolved = [p.resolve() for p in paths]
    first: dict[Path, Path] = {}
    for p, r in zip(paths, resolved, strict=True):
        if r in first:
            raise InputError(
                f"two runs would share the result folder DIR/{r.stem}/ ({first[r]} and {p} are the "
                "same file): give each run once",
                source=str(p),
                field="RUN",
            )
        first[r] = p
    groups: dict[str, list[int]] = {}
    for i, p in enumerate(resolved):
        groups.setdefault(safe_stem(p.stem), []).append(i)
    names = [safe_stem(p.stem) for p in resolved]
    for members in groups.values():
        if len(members) < 2:
            continue
        depth = 1
        deepest = max(len(resolved[i].parent.parts) for i in members)
        while True:
            cand = {
                i: "-".join(
                    [*(_safe_part(q) for q in resolved[i].parent.parts[-depth:]), safe_stem(resolved[i].stem)]
                ).strip("-")
                for i in members
            }
            if len(set(cand.values())) == len(members) or depth >= deepest:
                break
            depth += 1
        for i, name in cand.items():
            names[i] = safe_stem(name)
    seen: dict[str, Path] = {}
    for p, stem in zip(paths, names, strict=True):
        if stem in seen:
            raise InputError(
                f"two runs would share the result folder DIR/{stem}/ ({seen[stem]} and {p}): rename one",
                source=str(p),
                field="RUN",
            )
        if stem == JOINT_STEM:
            raise InputError(
                f"a run may not be named {JOINT_STEM!r} (DIR/{JOINT_STEM}/ holds the joint "
                "result): rename it",
                source=str(p),
                field="RUN",
            )
        seen[stem] = p
    return list(seen)
