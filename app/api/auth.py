"""Who is calling, and the site they ask for: one indexed query per request, for every route.

The caller behind ``Authorization: Bearer <key>`` and, for the routes under
``/v1/sites/{site_id}``, that site's owner and revision come from one query (the
*head*, :data:`HEAD_SQL`): the key's row by its SHA-256 (only the hash is stored)
joined with the site's row. Nothing about a key is cached, so a key revoked by any
process (``DELETE /v1/keys/{id}``, ``hvbta keys revoke``) is refused from its next
request on. ``last_used_at`` is written at most once a minute per key
(:func:`app.apikeys.touch`), so reads stay reads.

The query runs without a trip to the thread pool (the trip, not the query, was most
of a kept page's cost): on SQLite in the event loop on a connection of its own (a
local read of a few pages; the busy timeout is :data:`INLINE_TIMEOUT_MS`), on
PostgreSQL on psycopg's async pool (:class:`psycopg_pool.AsyncConnectionPool`, in
autocommit with a ``statement_timeout``). If that fails for any reason the same
query runs on the app's engine in a worker thread.

On PostgreSQL the query is most of what the server itself spends on a kept page,
so it is kept lean: the statement is written with psycopg's positional placeholders
once (not converted per request), prepared on the server on first use, its rows read
as plain tuples, on a cursor that each pooled connection keeps (:class:`HeadConnection`),
with the connection taken and given back by :meth:`~psycopg_pool.AsyncConnectionPool.getconn`
and :meth:`~psycopg_pool.AsyncConnectionPool.putconn` (the pool still checks what comes back:
a connection left in a query or broken is closed, not reused).
"""

from __future__ import annotations

import asyncio
import contextlib
import functools
import math
import re
import time
import weakref
from dataclasses import dataclass
from datetime import UTC, datetime
from typing import Any

from sqlalchemy import Connection, DateTime, Engine, text
from starlette.concurrency import run_in_threadpool

from app.apikeys import LAST_USED_RESOLUTION, hash_key, touch
from app.models import utcnow

INLINE_TIMEOUT_MS = 50
"""How long the head query in the event loop may wait (SQLite busy timeout, PostgreSQL
``statement_timeout``) before the request runs it in a worker thread instead."""
POOL_SIZE = 4
"""PostgreSQL connections of the async pool per event loop (each query takes well under a millisecond)."""
POOL_TIMEOUT_S = 1.0


@dataclass(frozen=True)
class Principal:
    """Who is calling: an API key (``key_id``) or, with ``HVBTA_AUTH=off``, nobody in particular."""

    key_id: int | None
    name: str
    role: str

    @property
    def is_admin(self) -> bool:
        return self.role == "admin"


ANONYMOUS = Principal(key_id=None, name="anonymous (HVBTA_AUTH=off)", role="admin")


@dataclass(frozen=True)
class SiteHead:
    """What every site route needs of its site first: the id, the owner and the revision, and
    when it was made (SQLite may give a deleted site's id to the next one: ``created`` tells
    them apart in cache keys)."""

    id: int
    owner_id: int | None
    revision: int
    created: Any


@dataclass(frozen=True)
class Head:
    """The head query's answer: the live key (None: unknown or revoked) and the site (None: no such site)."""

    principal: Principal | None
    site: SiteHead | None


HEAD_SQL = (
    "SELECT k.id AS key_id, k.name, k.role, k.revoked_at, k.last_used_at, "
    "s.id AS site_id, s.owner_id, s.revision, s.created_at "
    "FROM api_keys AS k LEFT JOIN sites AS s ON s.id = :site_id WHERE k.key_hash = :key_hash"
)
SITE_SQL = "SELECT s.id AS site_id, s.owner_id, s.revision, s.created_at FROM sites AS s WHERE s.id = :site_id"
_PG = {sql: re.sub(r":\w+", "%s", sql) for sql in (HEAD_SQL, SITE_SQL)}
"""The queries in psycopg's positional form; the parameters in :data:`_PARAMS` order."""
_PARAMS = {sql: tuple(re.findall(r":(\w+)", sql)) for sql in (HEAD_SQL, SITE_SQL)}
_COLUMNS = {sql: tuple(column.rsplit(" ", 1)[-1].rsplit(".", 1)[-1]
                       for column in sql.removeprefix("SELECT ").split(" FROM ", 1)[0].split(", "))
            for sql in (HEAD_SQL, SITE_SQL)}
"""The names of the columns each query selects (its rows are read as tuples on PostgreSQL)."""
_TYPED = {sql: text(sql).columns(**{name: DateTime(timezone=True) for name in ("revoked_at", "last_used_at", "created_at")
                                    if name in sql}) for sql in (HEAD_SQL, SITE_SQL)}
"""The queries with their timestamp columns typed (SQLite stores them as text)."""


_TIMESTAMPS = frozenset({"revoked_at", "last_used_at", "created_at"})


class _Row:
    """A row of the raw SQLite or psycopg cursor with its column names (read like a named tuple)."""

    def __init__(self, values: dict[str, Any]) -> None:
        self._values = values

    def _asdict(self) -> dict[str, Any]:
        return self._values


def _timestamp(value: Any) -> Any:
    """SQLite's text timestamps as datetimes (as SQLAlchemy's DateTime type reads them)."""
    return datetime.fromisoformat(value) if isinstance(value, str) else value


def _as_utc(value: datetime | None) -> datetime | None:
    return value if value is None or value.tzinfo else value.replace(tzinfo=UTC)


def _head(row: Any, token: str | None) -> tuple[Head, bool]:
    """The :class:`Head` of a row (None: no row), and whether the key's ``last_used_at`` is due."""
    if row is None:
        return Head(None if token is not None else ANONYMOUS, None), False
    m = row._mapping if hasattr(row, "_mapping") else row._asdict()
    site = None if m["site_id"] is None else SiteHead(m["site_id"], m["owner_id"], m["revision"], m["created_at"])
    if token is None:
        return Head(ANONYMOUS, site), False
    if m["revoked_at"] is not None:
        return Head(None, site), False
    last = _as_utc(m["last_used_at"])
    due = last is None or utcnow() - last > LAST_USED_RESOLUTION
    return Head(Principal(m["key_id"], m["name"], m["role"]), site), due


@functools.cache
def _head_connection() -> type:
    """:class:`psycopg.AsyncConnection` with the cursor of its head queries (psycopg is imported on first use)."""
    import psycopg

    class HeadConnection(psycopg.AsyncConnection[Any]):
        """A pooled connection of the head query, keeping its cursor (a new cursor per query costs
        as much as the pool's checkout and return together)."""

        head_cursor: psycopg.AsyncCursor[Any] | None = None

    return HeadConnection


class HeadReader:
    """Runs the head query for an app, off the thread pool (see the module)."""

    def __init__(self, engine: Engine) -> None:
        self.engine = engine
        self.postgres = engine.dialect.name == "postgresql"
        self._inline: Engine | None = None  # SQLite: an engine of its own, one connection per loop
        self._conns: weakref.WeakKeyDictionary[asyncio.AbstractEventLoop, Any] = weakref.WeakKeyDictionary()
        self._touched: dict[int, float] = {}  # key id -> when this process last wrote its last_used_at

    async def read(self, token: str | None, site_id: int | None) -> Head:
        """The caller of ``token`` (None: ``HVBTA_AUTH=off``) and site ``site_id`` (None: no site)."""
        sql = SITE_SQL if token is None else HEAD_SQL
        params = {"site_id": site_id or 0, "key_hash": hash_key(token) if token is not None else None}
        try:
            row = await (self._pg(sql, params) if self.postgres else self._sqlite(sql, params))
        except Exception:  # noqa: BLE001 - a busy file, a lost connection: the thread path answers
            self._drop()
            row = await run_in_threadpool(self._threaded, sql, params)
        head, due = _head(row, token)
        if due and head.principal is not None and head.principal.key_id is not None:
            key_id, now = head.principal.key_id, time.monotonic()
            if now - self._touched.get(key_id, -math.inf) > LAST_USED_RESOLUTION.total_seconds():
                self._touched[key_id] = now  # one write a minute per key and process, not one per request in flight
                await run_in_threadpool(touch, self.engine, key_id)
        return head

    def _threaded(self, sql: str, params: dict[str, Any]) -> Any:
        with self.engine.connect() as conn:
            return conn.execute(_TYPED[sql], params).first()

    async def _sqlite(self, sql: str, params: dict[str, Any]) -> Any:
        loop = asyncio.get_running_loop()
        conn: Connection | None = self._conns.get(loop)
        if conn is None:
            if self._inline is None:
                from app.db import create_db_engine

                self._inline = create_db_engine(self.engine.url.render_as_string(hide_password=False), pool_size=1)
            conn = self._inline.connect().execution_options(isolation_level="AUTOCOMMIT")
            conn.exec_driver_sql(f"PRAGMA busy_timeout={INLINE_TIMEOUT_MS}")
            self._conns[loop] = conn
        cursor = conn.connection.driver_connection.execute(sql, params)  # type: ignore[union-attr]
        row = cursor.fetchone()
        if row is None:
            return None
        values = dict(zip([c[0] for c in cursor.description], row, strict=True))
        return _Row({k: _timestamp(v) if k in _TIMESTAMPS else v for k, v in values.items()})

    async def _pg(self, sql: str, params: dict[str, Any]) -> Any:
        loop = asyncio.get_running_loop()
        pool = self._conns.get(loop)
        if pool is None:
            pool = self._conns[loop] = self._pg_pool()
            await pool.open(wait=False)
        conn = await pool.getconn()
        try:
            cursor = conn.head_cursor
            if cursor is None:
                cursor = conn.head_cursor = conn.cursor()
            await cursor.execute(_PG[sql], tuple(params[name] for name in _PARAMS[sql]), prepare=True)
            row = await cursor.fetchone()
        finally:
            await pool.putconn(conn)
        return None if row is None else _Row(dict(zip(_COLUMNS[sql], row, strict=True)))

    def _pg_pool(self) -> Any:
        from psycopg.rows import tuple_row
        from psycopg_pool import AsyncConnectionPool

        conninfo = self.engine.url.set(drivername="postgresql").render_as_string(hide_password=False)
        return AsyncConnectionPool(
            conninfo, min_size=1, max_size=POOL_SIZE, timeout=POOL_TIMEOUT_S, open=False, connection_class=_head_connection(),
            kwargs={"autocommit": True, "row_factory": tuple_row, "connect_timeout": 2,
                    "options": f"-c statement_timeout={INLINE_TIMEOUT_MS}"})

    def _drop(self) -> None:
        """Forget this loop's SQLite connection after a failure (a PostgreSQL pool heals itself)."""
        if not self.postgres:
            with contextlib.suppress(RuntimeError):
                conn = self._conns.pop(asyncio.get_running_loop(), None)
                if conn is not None:
                    with contextlib.suppress(Exception):
                        conn.invalidate()

    async def close(self) -> None:
        """Close the connections (at shutdown): this loop's pool; the others are dropped."""
        loop = asyncio.get_running_loop()
        for owner, item in list(self._conns.items()):
            with contextlib.suppress(Exception):
                if isinstance(item, Connection):
                    item.close()
                elif owner is loop:
                    await item.close()
        self._conns.clear()
        if self._inline is not None:
            self._inline.dispose()
            self._inline = None
