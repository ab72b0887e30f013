"""The database: engine, sessions and migrations, for SQLite and PostgreSQL.

One engine per process, made from :class:`app.config.Settings`. SQLite files get
WAL journaling, foreign keys and a busy timeout, so the API, the worker and the
viewer can share the embedded default. The schema is only ever created by the
Alembic migrations in ``migrations/`` (:func:`migrate`), never by
``create_all``, so the database and :mod:`app.models` cannot drift apart
unnoticed (``tests/api/test_migrations.py`` compares them).
"""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import TYPE_CHECKING, Any, Protocol

from sqlalchemy import Engine, Table, event
from sqlalchemy.engine import make_url
from sqlmodel import Session, SQLModel, create_engine

from app.config import PROJECT_ROOT, Settings

if TYPE_CHECKING:
    from alembic.config import Config

MIGRATIONS_DIR = PROJECT_ROOT / "migrations"


def _sqlite_pragmas(dbapi_connection: Any, _record: Any) -> None:
    cursor = dbapi_connection.cursor()
    cursor.execute("PRAGMA foreign_keys=ON")
    cursor.execute("PRAGMA journal_mode=WAL")
    cursor.execute("PRAGMA synchronous=NORMAL")
    cursor.execute("PRAGMA busy_timeout=10000")
    cursor.close()


POOL_HEADROOM = 10


def create_db_engine(url: str, *, pool_size: int = 20, echo: bool = False) -> Engine:
    """An engine for ``url``; a SQLite file's directory is created if missing.

    The pool holds ``pool_size`` connections plus :data:`POOL_HEADROOM` for work
    outside a request's own session (the idempotency records).
    """
    parsed = make_url(url)
    if parsed.get_backend_name() == "sqlite":
        if parsed.database and parsed.database != ":memory:":
            Path(parsed.database).parent.mkdir(parents=True, exist_ok=True)
        engine = create_engine(
            url, echo=echo, connect_args={"check_same_thread": False, "timeout": 10},
            pool_size=pool_size, max_overflow=POOL_HEADROOM,
        )
        event.listen(engine, "connect", _sqlite_pragmas)
        return engine
    return create_engine(url, echo=echo, pool_pre_ping=True, pool_size=pool_size, max_overflow=POOL_HEADROOM)


def engine_from_settings(settings: Settings) -> Engine:
    return create_db_engine(settings.effective_database_url, pool_size=settings.db_pool_size)


class _Row(Protocol):
    id: int | None


def primary_key(value: int | None) -> int:
    """A stored row's id: SQLModel types the ``id`` columns ``int | None``, None only before the first flush."""
    if value is None:
        raise ValueError("a row without its id: it was never flushed to the database")
    return int(value)


def row_id(row: _Row) -> int:
    """:func:`primary_key` of ``row``."""
    return primary_key(row.id)


def table_of(model: type[SQLModel]) -> Table:
    """The table of a ``table=True`` model (SQLModel sets ``__table__`` on those only, so its type does not declare it)."""
    table: Table = model.__table__  # type: ignore[attr-defined]  # see above
    return table


@contextmanager
def session_scope(engine: Engine) -> Iterator[Session]:
    """A session that commits on success and rolls back on error."""
    with Session(engine, expire_on_commit=False) as session:
        try:
            yield session
            session.commit()
        except BaseException:
            session.rollback()
            raise


def alembic_config(url: str) -> Config:  # alembic is imported lazily: the CLI stays fast
    """The Alembic configuration of ``migrations/`` for database ``url``."""
    from alembic.config import Config

    config = Config(str(PROJECT_ROOT / "alembic.ini"))
    config.set_main_option("script_location", str(MIGRATIONS_DIR))
    config.attributes["database_url"] = url
    config.attributes["configure_logging"] = False  # the caller's logging stays as it is
    return config


def migrate(url: str, revision: str = "head") -> None:
    """Upgrade the database at ``url`` to ``revision`` (Alembic ``upgrade``)."""
    from alembic import command

    command.upgrade(alembic_config(url), revision)


def downgrade(url: str, revision: str) -> None:
    from alembic import command

    command.downgrade(alembic_config(url), revision)


def head_revision() -> str | None:
    """The newest revision of ``migrations/``."""
    from alembic.script import ScriptDirectory

    return ScriptDirectory.from_config(alembic_config("")).get_current_head()


def current_revision(engine: Engine) -> str | None:
    """The revision the database is at (None: never migrated)."""
    from alembic.runtime.migration import MigrationContext

    with engine.connect() as conn:
        return MigrationContext.configure(conn).get_current_revision()
