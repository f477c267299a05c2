"""Where a monitoring store lives: a path or a URL, what is there, and whether vbisi may use it.

A location without a scheme is an SQLite file by its literal name (``?``, ``%`` and ``#`` are
part of it); a URL needs its scheme. Before any engine touches a file, :func:`sqlite_file_version`
reads it without writing and refuses a database that is not a vbisi store.
"""

from __future__ import annotations

import os
import re
from pathlib import Path

from vbisi.errors import InputError

__all__ = [
    "PG_LOCK_KEY",
    "SCHEMA_VERSION",
    "SQLITE_BUSY_S",
    "VBISI_TABLES",
    "check_location",
    "check_url",
    "check_writable",
    "first_line",
    "is_url",
    "sqlite_file_version",
    "sqlite_path",
    "sqlite_read",
    "store_url",
    "store_version",
]

SCHEMA_VERSION = 5
"""The schema this vbisi writes; a store of a newer one is refused, an older one migrated by
:class:`vbisi.monitor.store.Store` (reads never migrate)."""


_SCHEME = re.compile(r"^[A-Za-z][A-Za-z0-9+.\-]*://")


VBISI_TABLES = frozenset({"schema_version", "bridges", "vehicles", "sessions", "crossings", "results"})
"""The tables of a vbisi store (every schema version): an SQLite file with any other table is foreign."""


SQLITE_BUSY_S = 60.0
"""Seconds a writer waits for another's transaction on an SQLite store before giving up."""


PG_LOCK_KEY = 0x76626973  # "vbis"
"""The PostgreSQL advisory lock (``pg_advisory_xact_lock``) held while a writer creates or migrates."""


def is_url(location: str | Path) -> bool:
    """Whether a store location is a database URL: only with an explicit scheme (``sqlite:///``,
    ``postgresql://``); anything else is a file path, taken literally (no %-decoding, ``?`` is a
    character of the name)."""
    return isinstance(location, str) and bool(_SCHEME.match(location))


def check_url(text: str):
    """The SQLAlchemy URL of a store location with a scheme (an InputError for an in-memory one)."""
    from sqlalchemy.engine import make_url
    from sqlalchemy.exc import ArgumentError

    if text.startswith("postgresql://"):  # the psycopg (v3) driver unless one is named
        text = "postgresql+psycopg://" + text[len("postgresql://") :]
    try:
        url = make_url(text)
    except ArgumentError as exc:
        raise InputError(f"not a database URL: {exc}", source=text) from None
    memory = url.database in (None, "", ":memory:") or url.query.get("mode") == "memory"
    if url.get_backend_name() == "sqlite" and memory:
        raise InputError(
            "an in-memory SQLite database keeps nothing: give a file path (or sqlite:///FILE)", source=text
        )
    return url


def store_url(location: str | Path):
    """The SQLAlchemy URL of a store: a URL as given (with a scheme), else an SQLite file by its
    literal path (``URL.create``: no %-decoding, no query string)."""
    text = str(location)
    if is_url(location):
        return check_url(text)
    from sqlalchemy.engine import URL

    return URL.create("sqlite", database=str(sqlite_path(text)))


def check_location(location: str | Path) -> None:
    """A store location checked before any work: a URL (not an in-memory one) or a file path
    whose folder exists (InputError otherwise); nothing is opened."""
    if is_url(location):
        check_url(str(location))
    else:
        sqlite_path(str(location))


def sqlite_path(text: str) -> Path:
    """A store file's path (InputError for a folder or a missing parent folder)."""
    path = Path(text)
    if path.is_dir():
        raise InputError("is a folder, not a store file (give a file path or a database URL)", source=text)
    if not path.parent.exists():
        raise InputError("the store's folder does not exist", source=text)
    return path.absolute()


def sqlite_read(path: Path):
    """A read-only ``sqlite3`` connection to an existing file: never creates, never writes.

    A writable file is opened read-write with ``query_only`` (the last connection then removes
    the ``-wal`` and ``-shm`` files a WAL store's read makes: nothing is left beside it);
    otherwise read-only, and on a read-only mount (where SQLite cannot make those files)
    immutable."""
    import sqlite3

    uri = path.absolute().as_uri()  # as_uri quotes '?', '%' and '#': the literal name
    writable = os.access(path, os.W_OK) and os.access(path.parent, os.W_OK)
    try:
        con = sqlite3.connect(uri + ("?mode=rw" if writable else "?mode=ro"), uri=True, isolation_level=None)
        con.execute("PRAGMA query_only = ON")
        con.execute("SELECT count(*) FROM sqlite_master").fetchone()
        return con
    except sqlite3.OperationalError:
        if writable:
            raise
    return sqlite3.connect(uri + "?mode=ro&immutable=1", uri=True, isolation_level=None)


def store_version(tables: set[str], version_of, columns_of, source: str, *, sqlite: bool) -> int:
    """The schema version of a database holding ``tables``: 0 when it has none (a new store);
    an InputError, before anything is written, for one that is not a vbisi store."""
    tables = {t for t in tables if not t.startswith("sqlite_")}
    if not tables:
        return 0
    foreign = sorted(tables - VBISI_TABLES) if sqlite else []
    if "schema_version" not in tables or foreign:
        why = f"it holds table(s) {', '.join(foreign[:5])}" if foreign else "it has no schema_version table"
        if not sqlite and not tables & VBISI_TABLES:
            return 0  # a shared server's database: other applications' tables are not vbisi's business
        raise InputError(f"not a vbisi monitoring store ({why}): left untouched", source=source)
    if set(columns_of("schema_version")) != {"version", "applied"}:
        raise InputError(
            "not a vbisi monitoring store (its schema_version table is not vbisi's): left untouched",
            source=source,
        )
    version = version_of()
    if not isinstance(version, int) or version < 1:
        raise InputError(
            "not a vbisi monitoring store (no schema version recorded): left untouched", source=source
        )
    missing = sorted(VBISI_TABLES - tables)
    if missing:
        raise InputError(
            f"an incomplete vbisi store (no table {', '.join(missing)}): left untouched", source=source
        )
    if version > SCHEMA_VERSION:
        raise InputError(
            f"schema version {version} is newer than this vbisi's ({SCHEMA_VERSION})", source=source
        )
    return version


def sqlite_file_version(path: Path) -> int:
    """The schema version of an SQLite file, read without changing it (:func:`store_version`)."""
    import sqlite3

    try:
        con = sqlite_read(path)
        try:
            tables = {n for (n,) in con.execute("SELECT name FROM sqlite_master WHERE type = 'table'")}
            return store_version(
                tables,
                lambda: con.execute("SELECT max(version) FROM schema_version").fetchone()[0],
                lambda t: [r[1] for r in con.execute(f"PRAGMA table_info({t})")],
                str(path),
                sqlite=True,
            )
        finally:
            con.close()
    except sqlite3.Error as exc:
        raise InputError(f"cannot open the store: {first_line(exc)}", source=str(path)) from None


def first_line(exc: BaseException) -> str:
    text = str(getattr(exc, "orig", None) or exc).strip()
    return text.splitlines()[0] if text else exc.__class__.__name__


def check_writable(path: Path) -> None:
    """An SQLite store (or the folder of a new one) that this process may write, checked up front."""
    what = path if path.exists() else path.parent
    if not os.access(what, os.W_OK) or (path.exists() and not os.access(path.parent, os.W_OK)):
        where = "the file" if what == path and os.access(path.parent, os.W_OK) else "its folder"
        raise InputError(f"is read-only ({where} cannot be written): cannot add to it", source=str(path))
