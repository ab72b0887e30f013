"""What the viewer reads from the database: sites, succeeded plans, a plan's documents. Read-only.

The viewer's engine (:func:`read_only_engine`) refuses writes at the database itself:
SQLite connections run ``PRAGMA query_only = ON``, PostgreSQL sessions
``SET default_transaction_read_only = on``; so the viewer never changes data, beside any
number of API and worker processes.

:meth:`PlanStore.catalog` is one query for the sites and one for the ids of the succeeded
plans (never their documents) and one for the live API keys; the viewer polls it every ``HVBTA_VIEWER_POLL_SECONDS``
and compares. :meth:`PlanStore.plan` loads one plan's snapshot and result, kept in a small
LRU cache (a succeeded plan's documents never change).
"""

from __future__ import annotations

import threading
from collections import OrderedDict
from collections.abc import Mapping
from dataclasses import dataclass, field
from datetime import datetime
from pathlib import Path
from typing import Any

from sqlalchemy import Engine, event
from sqlalchemy.exc import DBAPIError, SQLAlchemyError
from sqlmodel import Session, col, select

from app.config import Settings
from app.db import create_db_engine, primary_key
from app.documents import document, robots_of, tasks_of
from app.models import ApiKey, Plan, Site
from app.viewer.door import Identity, KeyRow

PLAN_CACHE_SIZE = 16


class StoreUnavailable(RuntimeError):
    """The database cannot be read (down, or not migrated): the message says which."""


@dataclass(frozen=True)
class SiteEntry:
    id: int
    name: str
    revision: int
    owner_id: int | None = None

    @property
    def label(self) -> str:
        return f"#{self.id} {self.name}"


@dataclass(frozen=True)
class PlanEntry:
    id: int
    site_id: int
    finished_at: datetime | None
    replan_of: int | None = None
    replan_at: int | None = None

    @property
    def label(self) -> str:
        """``plan #7 · re-plan of #2 at step 40 · 2025-05-01 10:00:00``."""
        replan = f" · re-plan of #{self.replan_of} at step {self.replan_at}" if self.replan_of is not None else ""
        when = f" · {self.finished_at:%Y-%m-%d %H:%M:%S}" if self.finished_at else ""
        return f"plan #{self.id}{replan}{when}"


@dataclass(frozen=True)
class Catalog:
    """The sites (by id) and each site's succeeded plans, newest (highest id) first."""

    sites: tuple[SiteEntry, ...] = ()
    plans: Mapping[int, tuple[PlanEntry, ...]] = field(default_factory=dict)
    keys: frozenset[int] = frozenset()  # the live (not revoked) API keys

    def visible_to(self, identity: Identity | None) -> Catalog:
        """The part of the catalog ``identity`` may see (None: nothing)."""
        if identity is None:
            return Catalog(keys=self.keys)
        sites = tuple(s for s in self.sites if identity.sees(s.owner_id))
        ids = {s.id for s in sites}
        return Catalog(sites, {k: v for k, v in self.plans.items() if k in ids}, self.keys)

    def site(self, site_id: int) -> SiteEntry | None:
        return next((s for s in self.sites if s.id == site_id), None)

    def plan_ids(self) -> set[int]:
        return {p.id for entries in self.plans.values() for p in entries}

    def latest_plan(self) -> PlanEntry | None:
        """The succeeded plan with the highest id, of any site."""
        best = None
        for entries in self.plans.values():
            if entries and (best is None or entries[0].id > best.id):
                best = entries[0]
        return best


def _read_only_sqlite(dbapi_connection: Any, _record: Any) -> None:
    cursor = dbapi_connection.cursor()
    cursor.execute("PRAGMA query_only = ON")
    cursor.close()


def _read_only_postgres(dbapi_connection: Any, _record: Any) -> None:
    autocommit = dbapi_connection.autocommit
    dbapi_connection.autocommit = True
    cursor = dbapi_connection.cursor()
    cursor.execute("SET SESSION default_transaction_read_only = on")
    cursor.close()
    dbapi_connection.autocommit = autocommit


def read_only_engine(url: str, *, pool_size: int = 2) -> Engine:
    """An engine on ``url`` whose connections cannot write (see the module docstring)."""
    engine = create_db_engine(url, pool_size=pool_size)
    hook = _read_only_sqlite if engine.dialect.name == "sqlite" else _read_only_postgres
    event.listen(engine, "connect", hook)
    return engine


def engine_for(settings: Settings) -> Engine:
    return read_only_engine(settings.effective_database_url)


class PlanStore:
    """Reads sites and plans through a read-only engine. Thread-safe."""

    def __init__(self, engine: Engine, *, cache_size: int = PLAN_CACHE_SIZE):
        self.engine = engine
        self._cache: OrderedDict[int, tuple[str, tuple[dict[str, Any], dict[str, Any]]]] = OrderedDict()  # id → (finished_at, docs)
        self._cache_size = cache_size
        self._lock = threading.Lock()

    def _session(self) -> Session:
        return Session(self.engine, expire_on_commit=False)

    def _unavailable(self, exc: SQLAlchemyError) -> StoreUnavailable:
        text = str(exc.orig if isinstance(exc, DBAPIError) else exc).strip().splitlines()[0]
        if "no such table" in text or "does not exist" in text:
            return StoreUnavailable(f"the database has no HVBTA tables yet ({text}): run `hvbta migrate`")
        return StoreUnavailable(f"cannot read the database: {text}")

    def _check_file(self) -> None:
        """A SQLite file that does not exist yet is reported, never created by the viewer."""
        url = self.engine.url
        if url.get_backend_name() == "sqlite" and url.database not in (None, "", ":memory:") \
                and not Path(url.database).exists():
            raise StoreUnavailable(f"there is no database file {url.database} yet: start `hvbta serve` or run `hvbta migrate`")

    def catalog(self) -> Catalog:
        """Every site and the ids of every succeeded plan. Raises :class:`StoreUnavailable`."""
        self._check_file()
        try:
            with self._session() as session:
                sites = tuple(SiteEntry(primary_key(i), n, int(r), o) for i, n, r, o in
                              session.exec(select(col(Site.id), col(Site.name), col(Site.revision), col(Site.owner_id))
                                           .order_by(col(Site.id))))
                rows = session.exec(select(  # type: ignore[call-overload]  # sqlmodel types select() up to 4 columns
                    col(Plan.id), col(Plan.site_id), col(Plan.finished_at), col(Plan.replan_of), col(Plan.replan_at))
                                    .where(col(Plan.status) == "succeeded").order_by(col(Plan.id).desc()))
                plans: dict[int, list[PlanEntry]] = {}
                for pid, sid, finished, of, at in rows:
                    plans.setdefault(int(sid), []).append(PlanEntry(primary_key(pid), int(sid), finished, of, at))
                keys = frozenset(primary_key(k) for k in session.exec(select(col(ApiKey.id)).where(
                    col(ApiKey.revoked_at).is_(None))))
        except SQLAlchemyError as exc:
            raise self._unavailable(exc) from None
        # SQLite may give a deleted plan's id to a new one: forget cached documents whose plan is
        # gone or is another plan now (another finish time).
        current = {e.id: str(e.finished_at) for entries in plans.values() for e in entries}
        with self._lock:
            for pid in [p for p, (finished, _) in self._cache.items() if current.get(p) != finished]:
                del self._cache[pid]
        return Catalog(sites, {k: tuple(v) for k, v in plans.items()}, keys)

    def key(self, key_id: int) -> KeyRow | None:
        """The live API key ``key_id`` (hash, name, role), or None if it is unknown or revoked."""
        self._check_file()
        try:
            with self._session() as session:
                row = session.get(ApiKey, key_id)
        except SQLAlchemyError as exc:
            raise self._unavailable(exc) from None
        if row is None or row.revoked_at is not None:
            return None
        return KeyRow(row.key_hash, row.name, row.role)

    def plan(self, plan_id: int) -> tuple[dict[str, Any], dict[str, Any]]:
        """``(snapshot, result)`` of succeeded plan ``plan_id``; KeyError if there is none such."""
        with self._lock:
            if plan_id in self._cache:
                self._cache.move_to_end(plan_id)
                return self._cache[plan_id][1]
        self._check_file()
        try:
            with self._session() as session:
                row = session.get(Plan, plan_id)
                if row is None or row.status != "succeeded" or row.result is None:
                    raise KeyError(f"plan {plan_id} is not a succeeded plan")
                docs = (row.snapshot, row.result)
                finished = str(row.finished_at)
        except SQLAlchemyError as exc:
            raise self._unavailable(exc) from None
        with self._lock:
            self._cache[plan_id] = (finished, docs)
            while len(self._cache) > self._cache_size:
                self._cache.popitem(last=False)
        return docs

    def site_document(self, site_id: int) -> dict[str, Any]:
        """The site's scenario document as it is now (for a site without a plan); KeyError if none."""
        self._check_file()
        try:
            with self._session() as session:
                site = session.get(Site, site_id)
                if site is None:
                    raise KeyError(f"site {site_id} does not exist")
                return document(site, robots_of(session, site_id), tasks_of(session, site_id))
        except SQLAlchemyError as exc:
            raise self._unavailable(exc) from None
