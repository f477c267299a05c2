"""The monitoring store: one database of bridges, vehicles, sessions, crossings and results.

SQLite by default (a file path: embedded, nothing to start), or any SQLAlchemy URL (e.g.
``postgresql+psycopg://user@host/db`` for a shared server a fleet writes to). An edge module:
it talks to the database; result folders become records in :mod:`vbisi.io.ingest`, the
numerics are in :mod:`vbisi.monitor.change`.

Tables (schema version :data:`SCHEMA_VERSION`, see :data:`MIGRATIONS`):

- ``bridges`` (name, length, elements), ``vehicles`` (name, M, D), ``sessions`` (name, bridge),
- ``crossings``: one identified crossing (or one joint identification of several): its bridge,
  vehicle and session, ``time`` (UTC), optional ``temperature`` (deg C), ``direction`` (+1: the
  bridge's x from its entrance, -1: driven the other way), ``kind`` ("single" or "joint"), the
  content hashes ``run_hash`` and ``config_hash`` (unique together: adding a crossing twice is a
  no-op), the vbisi version, the source folder, ``converged``, ``objective``, ``evaluations``
  ``fit_quality`` (JSON text, when the result has it) and ``covariance`` (JSON text, version 3:
  the posterior covariance of the bridge block's log parameters and the prior's width, for
  the stiffness index of :mod:`vbisi.monitor.change`), and (version 5) for a joint estimate
  (``kind`` "joint": one campaign of crossings identified together) ``time_start``, the time
  of its first crossing (``time`` is its last's: when the estimate exists), and ``members``,
  the number of crossings it was fitted to,
- ``results``: one row per crossing and quantity (every parameter and derived quantity) with
  ``value``, the 95 % interval ``lo``..``hi`` and ``std_log`` (the standard deviation of its
  logarithm) when the result has an uncertainty, and (version 4) ``prior_value`` and
  ``prior_std_log``: the prior the estimate was shrunk towards, so that a change check can
  remove it (:func:`vbisi.monitor.change.data_only`), and ``determined`` (the result's verdict
  that the data, not the prior, determined it).

Element stiffnesses are stored in the bridge's frame: a crossing driven in direction -1 has its
``EI_j`` stored as ``EI_(Ne+1-j)``.
"""

from __future__ import annotations

import dataclasses
import datetime as dt
import json
import math
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from vbisi.base.text import printable
from vbisi.errors import InputError
from vbisi.monitor.bounds import check_name, check_time, check_value, utc_now
from vbisi.monitor.location import (
    PG_LOCK_KEY,
    SCHEMA_VERSION,
    SQLITE_BUSY_S,
    check_location,
    check_url,
    check_writable,
    first_line,
    is_url,
    sqlite_file_version,
    sqlite_path,
    sqlite_read,
    store_url,
    store_version,
)

__all__ = [
    "MIGRATIONS",
    "SCHEMA_VERSION",
    "CrossingRecord",
    "Quantity",
    "Store",
    "bridge_block",
    "check_location",
    "check_name",
    "check_time",
    "check_value",
    "is_url",
    "open_store",
    "parse_time",
    "with_time",
]


QUANTITY_PROBE = 200
"""Latest crossings of a bridge whose quantities :meth:`Store.quantities` lists."""


@dataclass(frozen=True)
class Quantity:
    """One estimated quantity of a crossing.

    Attributes
    ----------
    name : str
        ``d1`` ... ``EI_7``, ``ms``, ``d2`` (parameters) or ``f1_hz``, ``zeta1``, ... (derived).
    kind : {"parameter", "derived"}
    value : float
        SI units (Hz for ``*_hz``).
    lo, hi : float
        95 % interval (NaN when the result has no uncertainty).
    std_log : float
        Standard deviation of the quantity's logarithm (NaN when unknown).
    prior_value : float
        The identification's prior value of the quantity (SI units; for a derived quantity its
        value at the prior's parameters), the centre of its log-normal prior; NaN when unknown.
    prior_std_log : float
        The prior's standard deviation of the quantity's logarithm (``uncertainty.*.prior_std_log``
        of ``result.json``: the linearised prior's marginal); NaN when unknown or without a prior.
    determined : bool or None
        ``result.json``'s verdict that the data, not the prior, determined the quantity
        (``uncertainty.*.determined``); None when the result does not say.
    """

    name: str
    kind: str
    value: float
    lo: float = math.nan
    hi: float = math.nan
    std_log: float = math.nan
    prior_value: float = math.nan
    prior_std_log: float = math.nan
    determined: bool | None = None


@dataclass(frozen=True)
class CrossingRecord:
    """What the store keeps of one identified crossing (one row of ``crossings`` and its results)."""

    bridge: str
    time: dt.datetime
    run_hash: str
    config_hash: str
    quantities: tuple[Quantity, ...]
    vehicle: str = ""
    vehicle_M: float = math.nan
    vehicle_D: float = math.nan
    bridge_length: float = math.nan
    bridge_elements: int = 0
    session: str = ""
    temperature: float | None = None
    direction: int = 1
    kind: str = "single"
    vbisi_version: str = ""
    source: str = ""
    converged: bool = True
    objective: float = math.nan
    evaluations: int = 0
    fit_quality: str | None = None
    covariance: str | None = None
    time_start: dt.datetime | None = None
    members: int = 1


# ---------------------------------------------------------------------------------------------
# schema and migrations
# ---------------------------------------------------------------------------------------------


def _wal(cur) -> None:
    """Put the store in WAL mode (persistent in the file), waiting for other first writers.

    SQLite answers a journal-mode change while another connection holds a lock with "database
    is locked" at once, without its busy handler: many first writers to a new store race here
    (1 of 6 parallel openers failed in 1 of 20 trials), so the change is retried until
    :data:`SQLITE_BUSY_S` has passed. A store already in WAL mode needs no change.
    """
    import sqlite3
    import time

    deadline = time.monotonic() + SQLITE_BUSY_S
    while True:
        try:
            cur.execute("PRAGMA journal_mode=WAL")
            return
        except sqlite3.OperationalError as exc:
            if "locked" not in str(exc) or time.monotonic() > deadline:
                raise
            time.sleep(0.02)


def _tables(version: int):
    """The SQLAlchemy tables of one schema version (a fresh MetaData)."""
    from sqlalchemy import (
        Boolean,
        Column,
        DateTime,
        Float,
        ForeignKey,
        Index,
        Integer,
        MetaData,
        String,
        Table,
        Text,
        UniqueConstraint,
    )

    md = MetaData()
    Table(
        "schema_version",
        md,
        Column("version", Integer, primary_key=True),
        Column("applied", DateTime, nullable=False),
    )
    Table(
        "bridges",
        md,
        Column("id", Integer, primary_key=True),
        Column("name", String(200), nullable=False, unique=True),
        Column("length", Float),
        Column("elements", Integer),
    )
    Table(
        "vehicles",
        md,
        Column("id", Integer, primary_key=True),
        Column("name", String(200), nullable=False, unique=True),
        Column("M", Float),
        Column("D", Float),
    )
    Table(
        "sessions",
        md,
        Column("id", Integer, primary_key=True),
        Column("bridge_id", Integer, ForeignKey("bridges.id"), nullable=False),
        Column("name", String(400), nullable=False),
        UniqueConstraint("bridge_id", "name", name="uq_sessions_bridge_name"),
    )
    cols = [
        Column("id", Integer, primary_key=True),
        Column("bridge_id", Integer, ForeignKey("bridges.id"), nullable=False),
        Column("vehicle_id", Integer, ForeignKey("vehicles.id"), nullable=False),
        Column("session_id", Integer, ForeignKey("sessions.id"), nullable=False),
        Column("time", DateTime, nullable=False),
        Column("temperature", Float),
        Column("run_hash", String(64), nullable=False),
        Column("config_hash", String(64), nullable=False),
        Column("vbisi_version", String(40), nullable=False),
        Column("source", Text, nullable=False),
        Column("converged", Boolean, nullable=False),
        Column("objective", Float),
        Column("evaluations", Integer),
        Column("fit_quality", Text),
    ]
    if version >= 2:
        cols += [
            Column("direction", Integer, nullable=False, server_default="1"),
            Column("kind", String(16), nullable=False, server_default="single"),
        ]
    if version >= 3:
        cols.append(Column("covariance", Text))
    if version >= 5:
        cols += [Column("time_start", DateTime), Column("members", Integer)]
    Table(
        "crossings",
        md,
        *cols,
        UniqueConstraint("run_hash", "config_hash", name="uq_crossings_hashes"),
        Index("ix_crossings_bridge_time", "bridge_id", "time"),
    )
    res = Table(
        "results",
        md,
        Column("id", Integer, primary_key=True),
        Column("crossing_id", Integer, ForeignKey("crossings.id"), nullable=False),
        Column("quantity", String(40), nullable=False),
        Column("kind", String(16), nullable=False),
        Column("value", Float),
        Column("lo", Float),
        Column("hi", Float),
        Column("std_log", Float),
        UniqueConstraint("crossing_id", "quantity", name="uq_results_crossing_quantity"),
    )
    if version >= 2:
        Index("ix_results_quantity_crossing", res.c.quantity, res.c.crossing_id)
    if version >= 4:
        res.append_column(Column("prior_value", Float))
        res.append_column(Column("prior_std_log", Float))
        res.append_column(Column("determined", Boolean))
    return md


def _migrate_1(conn) -> None:
    """Version 1: bridges, vehicles, sessions, crossings, results."""
    _tables(1).create_all(conn)


def _migrate_2(conn) -> None:
    """Version 2: crossings get ``direction`` and ``kind``; results an index by quantity."""
    from sqlalchemy import text

    conn.execute(text("ALTER TABLE crossings ADD COLUMN direction INTEGER NOT NULL DEFAULT 1"))
    conn.execute(text("ALTER TABLE crossings ADD COLUMN kind VARCHAR(16) NOT NULL DEFAULT 'single'"))
    conn.execute(text("CREATE INDEX ix_results_quantity_crossing ON results (quantity, crossing_id)"))


def _migrate_3(conn) -> None:
    """Version 3: crossings get ``covariance`` (the bridge block's posterior covariance, JSON)."""
    from sqlalchemy import text

    conn.execute(text("ALTER TABLE crossings ADD COLUMN covariance TEXT"))


def _migrate_4(conn) -> None:
    """Version 4: results get ``prior_value`` and ``prior_std_log`` (the prior each estimate was
    shrunk towards) and ``determined`` (the result's verdict); NULL for results stored before
    it: such crossings give no change size."""
    from sqlalchemy import text

    conn.execute(text("ALTER TABLE results ADD COLUMN prior_value FLOAT"))
    conn.execute(text("ALTER TABLE results ADD COLUMN prior_std_log FLOAT"))
    conn.execute(text("ALTER TABLE results ADD COLUMN determined BOOLEAN"))


def _migrate_5(conn) -> None:
    """Version 5: crossings get ``time_start`` and ``members`` (the time span and the crossing
    count of a joint estimate: a campaign); NULL for crossings stored before it."""
    from sqlalchemy import text

    conn.execute(text("ALTER TABLE crossings ADD COLUMN time_start TIMESTAMP"))
    conn.execute(text("ALTER TABLE crossings ADD COLUMN members INTEGER"))


MIGRATIONS: tuple[tuple[int, Callable[[Any], None]], ...] = (
    (1, _migrate_1),
    (2, _migrate_2),
    (3, _migrate_3),
    (4, _migrate_4),
    (5, _migrate_5),
)
"""Ordered (version, function): each brings the schema from the previous version to its own."""


# ---------------------------------------------------------------------------------------------
# the store
# ---------------------------------------------------------------------------------------------


SQLITE_CACHE = -65536
"""SQLite's page cache (``PRAGMA cache_size``; negative: KiB, allocated as used): a check visits
the results pages for each quantity it reads; the default 2 MiB would read them from the file each time."""

SQLITE_MMAP = 1 << 30
"""Bytes of an SQLite store that a read maps into memory (``PRAGMA mmap_size``; reads only)."""

_BRIDGE_ID = "(SELECT b.id FROM bridges AS b WHERE b.name = :bridge)"

READS: dict[str, str] = {
    "bridges": "SELECT b.name, b.length, b.elements, count(c.id), min(c.time), max(c.time), "
    "count(c.temperature) FROM bridges AS b LEFT OUTER JOIN crossings AS c ON c.bridge_id = b.id "
    "GROUP BY b.id, b.name, b.length, b.elements ORDER BY b.name",
    "sessions": "SELECT b.name, count(s.id) FROM bridges AS b JOIN sessions AS s ON s.bridge_id = b.id "
    "GROUP BY b.name",
    "quantities": "SELECT DISTINCT r.quantity FROM results AS r WHERE r.crossing_id IN (SELECT c.id "
    f"FROM crossings AS c WHERE c.bridge_id = {_BRIDGE_ID} ORDER BY c.time DESC LIMIT :probe)",
}
"""The store's reads: SQL text with ``:name`` parameters, the same for ``sqlite3`` and SQLAlchemy
(and :func:`_columns_sql`'s)."""

COLUMNS_CHUNK = 24
"""Quantities per query of :meth:`Store.columns` (one join each; SQLite joins at most 64 tables)."""


def _columns_sql(
    k: int,
    fields: Sequence[str] | Sequence[Sequence[str]],
    covariance: bool,
    converged_only: bool,
    kind: bool = False,
    spans: bool = False,
) -> str:
    """A bridge's crossings in time order with ``k`` quantities (parameters ``:q0``...) side by side.

    One row per crossing: ``id, time, temperature[, covariance][, time_start, members]``, then
    per quantity whether the crossing has it and its ``fields`` (each quantity a left join on
    the results' unique key). ``kind``: only crossings of kind ``:kind``.
    """
    cols = ["c.id", "c.time", "c.temperature", *(["c.covariance"] if covariance else [])]
    cols += ["c.time_start", "c.members"] if spans else []
    joins = []
    for i in range(k):
        own = fields[i] if fields and not isinstance(fields[0], str) else fields  # per quantity, or one
        cols += [f"r{i}.id IS NOT NULL", *(f"r{i}.{f}" for f in own)]
        joins.append(f"LEFT OUTER JOIN results AS r{i} ON r{i}.crossing_id = c.id AND r{i}.quantity = :q{i}")
    where = " AND c.converged = :converged" if converged_only else ""
    where += " AND c.kind = :kind" if kind else ""
    return (
        f"SELECT {', '.join(cols)} FROM crossings AS c {' '.join(joins)} "
        f"WHERE c.bridge_id = {_BRIDGE_ID}{where} ORDER BY c.time, c.id"
    )


def _transpose(rows: list[tuple], width: int) -> list[tuple]:
    """The columns of query rows (``width`` empty ones without rows)."""
    return list(zip(*rows, strict=True)) if rows else [()] * width


def _datetime(value: Any) -> dt.datetime | None:
    """A stored time as naive UTC: the driver's datetime, or SQLite's text of one."""
    if value is None or isinstance(value, dt.datetime):
        return value
    return dt.datetime.fromisoformat(value)


def _datetimes(values: list[Any]):
    """Stored times as a list of datetime and an array of datetime64[us]."""
    import numpy as np

    times = [_datetime(v) for v in values]
    if values and isinstance(values[0], str):
        try:  # NumPy parses SQLite's text ~30x faster than it converts datetime objects
            t64 = np.array(values, dtype="datetime64[us]")
        except ValueError:
            t64 = None
        if t64 is not None and t64.tolist() == times:
            return times, t64
    return times, np.array(times, dtype="datetime64[us]").reshape(len(times))


FIELDS = ("value", "lo", "hi", "std_log", "prior_value", "prior_std_log", "determined")
"""A stored quantity's columns that :meth:`Store.columns` reads (value, 95 % interval, std of its
log; schema version 4: the prior's value and log-sd and ``determined`` as 1.0/0.0; NaN where
absent and in older stores)."""

PRIOR_FIELDS = ("prior_value", "prior_std_log", "determined")
"""The fields a store of schema version 4 or later has (older stores read them as NaN)."""


class Store:
    """A monitoring store (see the module docstring). Use :func:`open_store`.

    Parameters
    ----------
    location : str or Path
        A file path (SQLite) or an SQLAlchemy URL.
    create : bool
        Create (and migrate) the schema when absent; with False a missing store is an error.
    target_version : int
        Migrate up to this version (tests use 1 to build an old store).

    Notes
    -----
    A location is a URL only with a scheme (:func:`is_url`); anything else is an SQLite file
    by its literal path. Writes, migrations and every URL go through SQLAlchemy. An SQLite file
    is read with the standard library's ``sqlite3``, read-only (immutable on a read-only file
    or mount; the same SQL text, :data:`READS`), so that ``vbisi monitor trend`` and ``check``
    do not import SQLAlchemy (~0.3-0.6 s of a command's start) and a read never creates or
    migrates anything; the engine is made on first use (:attr:`engine`), e.g. by :meth:`add`.
    A database that is not a vbisi store (other tables, no vbisi ``schema_version``) is
    refused untouched by every open; a read of an older schema version reads it as it is.
    """

    def __init__(self, location: str | Path, *, create: bool = True, target_version: int = SCHEMA_VERSION):
        self.location = str(location)
        self._write = create  # writing commands: an engine that locks (BEGIN IMMEDIATE), WAL
        self._engine = None
        self._tables = None
        self._path: Path | None = None  # an SQLite file: read through sqlite3 (None: the engine)
        if is_url(location):
            url = check_url(self.location)  # an in-memory database is refused before any work
            if url.get_backend_name() == "sqlite" and url.database:
                db = Path(url.database)  # a foreign file refused before the engine's pragmas touch it
                if not create and not db.is_file():  # SQLite's own open would create it
                    raise InputError("no such store", source=self.location)
                if db.is_file() and db.stat().st_size:
                    sqlite_file_version(db)
            self.engine  # noqa: B018 - made here: a bad URL or driver is an error of the open
            self.version = self._migrate(target_version) if create else self._url_version()
            return
        path = sqlite_path(self.location)
        self._path = path
        if not create:  # a read: never make or change a file
            if not path.is_file():
                raise InputError("no such store", source=self.location)
            if path.stat().st_size == 0:
                raise InputError(
                    "is an empty file, not a store (a store is made by `vbisi monitor add`)",
                    source=self.location,
                )
            self.version = sqlite_file_version(path)
            if self.version == 0:
                raise InputError(
                    "has no vbisi tables, not a store (a store is made by `vbisi monitor add`)",
                    source=self.location,
                )
            return
        current = sqlite_file_version(path) if path.is_file() and path.stat().st_size else 0
        check_writable(path)
        if current == target_version == SCHEMA_VERSION:
            self.version = current
            return
        self.engine  # noqa: B018
        self.version = self._migrate(target_version)

    @property
    def engine(self):
        """The store's SQLAlchemy engine (made on first use)."""
        if self._engine is None:
            from sqlalchemy import create_engine, event
            from sqlalchemy.exc import ArgumentError, NoSuchModuleError

            url = store_url(self.location)
            kwargs: dict[str, Any] = {}
            if self._path is not None:  # the literal file; created only by a writing command
                import sqlite3

                mode = "rwc" if self._write else "ro"
                uri = f"{self._path.as_uri()}?mode={mode}"
                kwargs["creator"] = lambda: sqlite3.connect(
                    uri, uri=True, timeout=SQLITE_BUSY_S, check_same_thread=False
                )
            try:
                engine = create_engine(url, future=True, **kwargs)
            except (ArgumentError, NoSuchModuleError) as exc:
                raise InputError(f"not a database URL: {exc}", source=self.location) from None
            except ImportError as exc:  # the dialect's driver is not installed
                if url.get_backend_name() == "postgresql":
                    raise InputError(
                        "the PostgreSQL driver is not installed: pip install 'psycopg[binary]' "
                        "(or pip install 'vbisi[postgres]')",
                        source=self.location,
                    ) from None
                raise InputError(
                    f"the database driver is not installed ({exc})", source=self.location
                ) from None
            if engine.dialect.name == "sqlite":
                write = self._write

                @event.listens_for(engine, "connect")
                def _pragmas(dbapi_conn, _record):  # pragma: no cover - trivial
                    dbapi_conn.isolation_level = None  # transactions begun below, DDL included
                    cur = dbapi_conn.cursor()
                    cur.execute(f"PRAGMA busy_timeout={int(SQLITE_BUSY_S * 1000)}")
                    cur.execute("PRAGMA foreign_keys=ON")
                    if write:
                        _wal(cur)
                    cur.execute(f"PRAGMA cache_size={SQLITE_CACHE}")
                    cur.close()

                @event.listens_for(engine, "begin")
                def _begin(conn):  # pragma: no cover - trivial
                    # a writer takes the write lock first: two first writers cannot both see
                    # "no schema" (nor a read then upgrade deadlock)
                    conn.exec_driver_sql("BEGIN IMMEDIATE" if write else "BEGIN")

            self._engine = engine
        return self._engine

    @property
    def tables(self):
        """The SQLAlchemy tables of the store's schema version (for writes)."""
        if self._tables is None:
            self._tables = _tables(self.version).tables
        return self._tables

    def close(self) -> None:
        """Release the database connections."""
        if self._engine is not None:
            self._engine.dispose()

    def __enter__(self) -> Store:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def _read(self, queries: Sequence[tuple[str, dict[str, Any]]]) -> list[list[tuple]]:
        """The rows (plain tuples) of read-only queries, run in one transaction.

        ``queries``: (SQL text with ``:name`` parameters, parameters). Through ``sqlite3`` for an
        SQLite file at the current version, else through the engine (``sqlalchemy.text``).
        Column values are the driver's: an SQLite ``DATETIME`` is its text (:func:`_datetimes`).
        """
        if self._path is not None:
            con = sqlite_read(self._path)
            try:
                con.execute(f"PRAGMA cache_size={SQLITE_CACHE}")
                # read through a memory map: a fresh connection's page cache is empty, and a
                # check reads every crossing's row (~1.5 kB each, their covariance) once
                con.execute(f"PRAGMA mmap_size={SQLITE_MMAP}")
                con.execute("BEGIN")  # one snapshot for every query
                return [con.execute(sql, params).fetchall() for sql, params in queries]
            finally:
                con.close()
        from sqlalchemy import text

        with self.engine.connect() as conn:
            return [[tuple(row) for row in conn.execute(text(sql), params)] for sql, params in queries]

    # -- schema --------------------------------------------------------------------------------

    def _version_on(self, conn) -> int:
        """The schema version seen by a connection (0: no store yet; see :func:`store_version`)."""
        from sqlalchemy import inspect, text

        insp = inspect(conn)
        return store_version(
            set(insp.get_table_names()),
            lambda: conn.execute(text("SELECT max(version) FROM schema_version")).scalar(),
            lambda t: [c["name"] for c in insp.get_columns(t)],
            self.location,
            sqlite=conn.dialect.name == "sqlite",
        )

    def _url_version(self) -> int:
        """A read's open of a URL: the store's version, nothing created or migrated."""
        from sqlalchemy.exc import DBAPIError

        try:
            with self.engine.connect() as conn:
                version = self._version_on(conn)
        except DBAPIError as exc:  # unreachable server, no rights, not a database
            raise InputError(f"cannot open the store: {first_line(exc)}", source=self.location) from None
        if version == 0:
            raise InputError(
                "no vbisi store here (a store is made by `vbisi monitor add`)", source=self.location
            )
        return version

    def _migrate(self, target: int) -> int:
        """Create or migrate the schema up to ``target``, safe for concurrent first writers: SQLite's
        ``BEGIN IMMEDIATE`` (the engine's, :attr:`engine`) or PostgreSQL's advisory lock serialises
        them, and each sees the version under the lock before it creates anything."""
        from sqlalchemy import text
        from sqlalchemy.exc import DBAPIError

        sv = _tables(1).tables["schema_version"]
        try:
            with self.engine.begin() as conn:
                if conn.dialect.name == "postgresql":
                    conn.execute(text("SELECT pg_advisory_xact_lock(:key)"), {"key": PG_LOCK_KEY})
                current = self._version_on(conn)  # a database that is not a store: refused untouched
                if current == 0:
                    sv.create(conn, checkfirst=True)
                for version, step in MIGRATIONS:
                    if current < version <= target:
                        step(conn)
                        conn.execute(sv.insert().values(version=version, applied=utc_now()))
                        current = version
        except DBAPIError as exc:  # not a database, unreachable server, no rights, locked
            raise InputError(f"cannot open the store: {first_line(exc)}", source=self.location) from None
        return current

    # -- writing -------------------------------------------------------------------------------

    def add(self, records: Sequence[CrossingRecord], *, _retry: int = 0) -> tuple[int, int]:
        """Add crossings in one transaction; those already stored (same hashes) are skipped.

        Returns
        -------
        added, skipped : int
        """
        from sqlalchemy import insert, select, tuple_
        from sqlalchemy.exc import IntegrityError, OperationalError

        t = self.tables
        try:
            with self.engine.begin() as conn:
                keys = {(r.run_hash, r.config_hash) for r in records}
                existing: set[tuple[str, str]] = set()
                key_list = sorted(keys)
                for i in range(0, len(key_list), 400):
                    chunk = key_list[i : i + 400]
                    q = select(t["crossings"].c.run_hash, t["crossings"].c.config_hash).where(
                        tuple_(t["crossings"].c.run_hash, t["crossings"].c.config_hash).in_(chunk)
                    )
                    existing.update((a, b) for a, b in conn.execute(q))
                new: list[CrossingRecord] = []
                seen = set(existing)
                for r in records:
                    k = (r.run_hash, r.config_hash)
                    if k not in seen:
                        seen.add(k)
                        new.append(r)
                if not new:
                    return 0, len(records)
                bridge_ids = self._ids(conn, "bridges", {r.bridge: r for r in new}, self._bridge_row)
                vehicle_ids = self._ids(conn, "vehicles", {r.vehicle: r for r in new}, self._vehicle_row)
                session_ids = self._session_ids(conn, new, bridge_ids)
                rows = [self._crossing_row(r, bridge_ids, vehicle_ids, session_ids) for r in new]
                c = t["crossings"]
                ret = conn.execute(insert(c).returning(c.c.id, sort_by_parameter_order=True), rows).scalars()
                ids = list(ret)
                qrows = [
                    {
                        "crossing_id": cid,
                        "quantity": q.name,
                        "kind": q.kind,
                        "value": _nan_to_none(q.value),
                        "lo": _nan_to_none(q.lo),
                        "hi": _nan_to_none(q.hi),
                        "std_log": _nan_to_none(q.std_log),
                        **(
                            {
                                "prior_value": _nan_to_none(q.prior_value),
                                "prior_std_log": _nan_to_none(q.prior_std_log),
                                "determined": q.determined,
                            }
                            if self.version >= 4
                            else {}
                        ),
                    }
                    for cid, r in zip(ids, new, strict=True)
                    for q in r.quantities
                ]
                if qrows:
                    conn.execute(insert(t["results"]), qrows)
        except IntegrityError:
            # another writer may have stored some of these crossings meanwhile: the retry's
            # check sees them; a violation that is not a duplicate fails every time
            if _retry >= 2:
                raise
            return self.add(records, _retry=_retry + 1)
        except OperationalError as exc:  # disk full, read-only, locked past the busy timeout
            raise InputError(
                f"cannot write the store (nothing was added): {first_line(exc)}", source=self.location
            ) from None
        return len(new), len(records) - len(new)

    @staticmethod
    def _bridge_row(r: CrossingRecord) -> dict[str, Any]:
        return {
            "name": r.bridge,
            "length": _nan_to_none(r.bridge_length),
            "elements": r.bridge_elements or None,
        }

    @staticmethod
    def _vehicle_row(r: CrossingRecord) -> dict[str, Any]:
        return {"name": r.vehicle, "M": _nan_to_none(r.vehicle_M), "D": _nan_to_none(r.vehicle_D)}

    def _ids(self, conn, table: str, by_name: dict[str, CrossingRecord], make_row) -> dict[str, int]:
        from sqlalchemy import insert, select

        tab = self.tables[table]
        names = list(by_name)
        found = dict(conn.execute(select(tab.c.name, tab.c.id).where(tab.c.name.in_(names))).all())
        missing = [n for n in names if n not in found]
        for n in missing:
            found[n] = conn.execute(insert(tab).values(**make_row(by_name[n])).returning(tab.c.id)).scalar()
        return found

    def _session_ids(self, conn, records, bridge_ids) -> dict[tuple[int, str], int]:
        from sqlalchemy import insert, select

        tab = self.tables["sessions"]
        want = {(bridge_ids[r.bridge], r.session) for r in records}
        found: dict[tuple[int, str], int] = {}
        for bid, name in want:
            sid = conn.execute(select(tab.c.id).where(tab.c.bridge_id == bid, tab.c.name == name)).scalar()
            if sid is None:
                sid = conn.execute(insert(tab).values(bridge_id=bid, name=name).returning(tab.c.id)).scalar()
            found[(bid, name)] = sid
        return found

    def _crossing_row(self, r: CrossingRecord, bridge_ids, vehicle_ids, session_ids) -> dict[str, Any]:
        bid = bridge_ids[r.bridge]
        row = {
            "bridge_id": bid,
            "vehicle_id": vehicle_ids[r.vehicle],
            "session_id": session_ids[(bid, r.session)],
            "time": r.time,
            "temperature": r.temperature,
            "run_hash": r.run_hash,
            "config_hash": r.config_hash,
            "vbisi_version": r.vbisi_version,
            "source": r.source,
            "converged": bool(r.converged),
            "objective": _nan_to_none(r.objective),
            "evaluations": int(r.evaluations),
            "fit_quality": r.fit_quality,
        }
        if self.version >= 2:
            row.update(direction=int(r.direction), kind=r.kind)
        if self.version >= 3:
            row["covariance"] = r.covariance
        if self.version >= 5:
            row.update(time_start=r.time_start, members=int(r.members))
        return row

    # -- reading -------------------------------------------------------------------------------

    def bridges(self) -> list[dict[str, Any]]:
        """Every bridge with its crossing count, first and last crossing time and sessions."""
        rows, sessions = self._read([(READS["bridges"], {}), (READS["sessions"], {})])
        n_sessions = dict(sessions)
        return [
            {
                "bridge": name,
                "length": length,
                "elements": n_el,
                "crossings": n,
                "first": _datetime(first),
                "last": _datetime(last),
                "with_temperature": n_t,
                "sessions": n_sessions.get(name, 0),
            }
            for name, length, n_el, n, first, last, n_t in rows
        ]

    def bridge(self, name: str) -> dict[str, Any]:
        """One bridge's row (``InputError`` naming ``--bridge`` when it is not in the store)."""
        rows = self.bridges()
        for row in rows:
            if row["bridge"] == name:
                return row
        known = ", ".join(printable(r["bridge"]) for r in rows) or "none"
        raise InputError(
            f"no bridge {printable(repr(name))} in the store (bridges: {known})", field="--bridge"
        )

    def quantities(self, bridge: str) -> list[str]:
        """Names of the quantities stored for a bridge's latest crossings (:data:`QUANTITY_PROBE`)."""
        (rows,) = self._read([(READS["quantities"], {"bridge": bridge, "probe": QUANTITY_PROBE})])
        return sorted(q for (q,) in rows)

    def columns(
        self,
        bridge: str,
        quantities: Iterable[str],
        *,
        converged_only: bool = True,
        covariance: bool = False,
        fields: tuple[str, ...] = FIELDS,
        more_fields: Mapping[str, tuple[str, ...]] | None = None,
        kind: str | None = None,
    ) -> dict[str, Any]:
        """Every crossing of a bridge, ordered by time, with some quantities and where each is present.

        The columnar form behind :meth:`series`: one query (:func:`_columns_sql`, for up to
        :data:`COLUMNS_CHUNK` quantities) that returns each crossing's row with its quantities
        side by side, assembled column by column with NumPy, so that tests over a few quantities
        of 10,000 crossings read them in a fraction of a second.

        Returns
        -------
        dict
            ``time`` (list of datetime), ``time64`` (ndarray of datetime64[us]), ``temperature``
            (ndarray, NaN where absent), ``crossing`` (ndarray of ids); per quantity a dict of
            ndarrays ``value``, ``lo``, ``hi``, ``std_log`` (NaN where absent) and ``have``
            (bool: the crossing has the quantity). With ``covariance``, ``covariance``: per
            crossing the stored JSON text (None where absent), unparsed. ``fields``: which of
            :data:`FIELDS` to read (the others are NaN); fewer columns, a faster read.
        ``more_fields``: fields read for some quantities
            beside ``fields`` (e.g. the prior only where a size is wanted).
        ``kind``: only the crossings of this kind (``"single"`` or ``"joint"``; None: all); with
            ``"joint"`` also ``time_start64`` (datetime64[us]: the first crossing's time of each
            campaign, its ``time`` where the store has none) and ``members`` (ndarray of int).
        """
        import numpy as np

        names = list(quantities)
        more_fields = more_fields or {}
        unknown = set(fields).union(*more_fields.values()) - set(FIELDS)
        if unknown:
            raise ValueError(f"unknown fields {sorted(unknown)}; known: {FIELDS}")

        def read_of(qn: str) -> list[str]:
            want = set(fields) | set(more_fields.get(qn, ()))
            return [f for f in FIELDS if f in want and (self.version >= 4 or f not in PRIOR_FIELDS)]

        if kind not in (None, "single", "joint"):
            raise ValueError(f"kind must be None, 'single' or 'joint', got {kind!r}")
        filter_kind = kind is not None and self.version >= 2  # version 1: single crossings only
        want_cov = covariance and self.version >= 3
        spans = kind == "joint" and self.version >= 5
        chunks = [names[i : i + COLUMNS_CHUNK] for i in range(0, len(names), COLUMNS_CHUNK)] or [[]]
        params: dict[str, Any] = {"bridge": bridge, "converged": True}
        if filter_kind:
            params["kind"] = kind
        results = self._read(
            [
                (
                    _columns_sql(
                        len(chunk),
                        [read_of(qn) for qn in chunk],
                        want_cov and j == 0,
                        converged_only,
                        filter_kind,
                        spans and j == 0,
                    ),
                    {**params, **{f"q{i}": qn for i, qn in enumerate(chunk)}},
                )
                for j, chunk in enumerate(chunks)
            ]
        )
        if kind == "joint" and self.version < 2:
            results = [[] for _ in results]  # no joint estimates before version 2
        n = len(results[0])
        first = _transpose(results[0], 3 + want_cov + 2 * spans)
        times, time64 = _datetimes(list(first[1]))
        out: dict[str, Any] = {
            "time": times,
            "time64": time64,
            "temperature": np.array(first[2], dtype=float).reshape(n),
            "crossing": np.array(first[0], dtype=np.int64).reshape(n),
        }
        if covariance:
            out["covariance"] = list(first[3]) if want_cov else [None] * n
        if kind == "joint":
            starts = list(first[3 + want_cov]) if spans else [None] * n
            members = list(first[4 + want_cov]) if spans else [None] * n
            starts = [a if a is not None else b for a, b in zip(starts, first[1], strict=True)]
            _, start64 = _datetimes(starts)
            out["time_start64"] = start64.reshape(n)
            out["members"] = np.array([m if m is not None else 0 for m in members], dtype=np.int64).reshape(n)
        nan = np.full(n, np.nan)
        for j, (chunk, rows) in enumerate(zip(chunks, results, strict=True)):
            at = 3 + (want_cov + 2 * spans if j == 0 else 0)  # its first quantity's column
            cols = _transpose(rows, at + sum(1 + len(read_of(qn)) for qn in chunk))
            for qn in chunk:
                read = read_of(qn)
                have = np.array(cols[at], dtype=bool).reshape(n)
                got = {f: np.array(cols[at + 1 + m], dtype=float).reshape(n) for m, f in enumerate(read)}
                out[qn] = {**{f: got.get(f, nan.copy()) for f in FIELDS}, "have": have}  # None -> NaN
                at += 1 + len(read)
        return out

    def series(
        self, bridge: str, quantities: Iterable[str], *, converged_only: bool = True, covariance: bool = False
    ) -> dict[str, Any]:
        """The time series of some quantities of one bridge, ordered by time.

        Returns
        -------
        dict
            ``time`` (list of datetime), ``temperature`` (ndarray, NaN where absent),
            ``crossing`` (ndarray of ids), and per quantity a dict of ndarrays ``value``,
            ``lo``, ``hi``, ``std_log`` (NaN where absent), aligned with ``time``. Crossings
            that lack one of the quantities are dropped. With ``covariance``, also
            ``covariance``: per crossing the parsed ``covariance`` document (None where absent).
        """
        names = list(quantities)
        cols = self.columns(bridge, names, converged_only=converged_only, covariance=covariance)
        out = complete_rows(cols, names)
        if covariance:
            out["covariance"] = [json.loads(t) if t else None for t in out["covariance"]]
        return out


def complete_rows(cols: dict[str, Any], names: Iterable[str]) -> dict[str, Any]:
    """The crossings of :meth:`Store.columns` that have every one of ``names`` with a finite value.

    The same layout, without ``have``; ``covariance`` (when present) stays the stored text.
    """
    import numpy as np

    names = list(names)
    keep = np.ones(len(cols["time"]), bool)
    for qn in names:
        keep &= cols[qn]["have"] & np.isfinite(cols[qn]["value"])
    idx = np.flatnonzero(keep)
    out: dict[str, Any] = {
        "time": [cols["time"][i] for i in idx],
        "time64": cols["time64"][idx],
        "temperature": cols["temperature"][idx],
        "crossing": cols["crossing"][idx],
    }
    if "covariance" in cols:
        out["covariance"] = [cols["covariance"][i] for i in idx]
    for key in ("time_start64", "members"):
        if key in cols:
            out[key] = cols[key][idx]
    for qn in names:
        out[qn] = {k: v[idx] for k, v in cols[qn].items() if k != "have"}
    return out


def open_store(location: str | Path, *, create: bool = True) -> Store:
    """Open (creating and migrating as needed) the store at a file path or SQLAlchemy URL."""
    return Store(location, create=create)


def _nan_to_none(v: float | None) -> float | None:
    if v is None:
        return None
    v = float(v)
    return None if math.isnan(v) or math.isinf(v) else v


# ---------------------------------------------------------------------------------------------
# records
# ---------------------------------------------------------------------------------------------


def parse_time(text: Any, *, source: str | None = None, field: str = "time") -> dt.datetime:
    """An ISO 8601 date or date-time as naive UTC (a zone is converted; none means UTC)."""
    if isinstance(text, dt.datetime):
        value = text
    else:
        try:
            value = dt.datetime.fromisoformat(str(text).strip())
        except ValueError:
            raise InputError(
                f"not an ISO 8601 date or time (e.g. 2024-05-01T08:30:00Z): {text!r}",
                source=source,
                field=field,
            ) from None
    if value.tzinfo is not None:
        value = value.astimezone(dt.UTC).replace(tzinfo=None)
    return value


BRIDGE_BLOCK = ("rhoA", "alpha", "beta")
"""The bridge's parameters besides its element stiffnesses, in the ``covariance`` block."""


def bridge_block(n_el: int) -> list[str]:
    """The ``covariance`` block's names in the bridge's frame: :data:`BRIDGE_BLOCK`, ``EI_1..EI_n``."""
    return [*BRIDGE_BLOCK, *(f"EI_{j + 1}" for j in range(n_el))]


def with_time(record: CrossingRecord, time: dt.datetime) -> CrossingRecord:
    """A copy of a record at another time (used by tests and the life generator)."""
    return dataclasses.replace(record, time=time)


# ---------------------------------------------------------------------------------------------
# what may be stored (docs/interface.md, "Monitoring")
# ---------------------------------------------------------------------------------------------
