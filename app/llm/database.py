"""The service's answer cache: the ``llm_answers`` table, and finding it for the CLI."""

from __future__ import annotations

from collections.abc import Mapping, Sequence

from sqlalchemy import Engine, inspect
from sqlalchemy.dialects.postgresql import insert as pg_insert
from sqlalchemy.dialects.sqlite import insert as sqlite_insert
from sqlalchemy.engine import make_url
from sqlmodel import Session, col, select

from app.config import Settings
from app.db import table_of
from app.models import LLMAnswer, utcnow

from .cache import CachedAnswer

_CHUNK = 500  # keys per query


class DatabaseAnswerCache:
    """:class:`~app.llm.cache.AnswerCache` on the ``llm_answers`` table (SQLite or PostgreSQL).

    ``put_many`` inserts with ``ON CONFLICT (key) DO NOTHING``, so two plans answering the
    same question at once keep the first answer and neither fails.
    """

    kind = "database"

    def __init__(self, engine: Engine):
        self.engine = engine

    def get_many(self, keys: Sequence[str]) -> dict[str, CachedAnswer]:
        out: dict[str, CachedAnswer] = {}
        keys = list(dict.fromkeys(keys))
        with Session(self.engine) as session:
            for start in range(0, len(keys), _CHUNK):
                rows = session.exec(select(LLMAnswer).where(col(LLMAnswer.key).in_(keys[start:start + _CHUNK]))).all()
                for row in rows:
                    out[row.key] = CachedAnswer(row.model, row.prompt_version, dict(row.request), dict(row.response),
                                                row.prompt_tokens, row.completion_tokens, row.cost_usd)
        return out

    def put_many(self, entries: Mapping[str, CachedAnswer]) -> None:
        if not entries:
            return
        now = utcnow()
        rows = [{"key": key, "model": e.model, "prompt_version": e.prompt_version, "request": e.request,
                 "response": e.response, "prompt_tokens": e.prompt_tokens, "completion_tokens": e.completion_tokens,
                 "cost_usd": e.cost_usd, "created_at": now} for key, e in entries.items()]
        insert = pg_insert if self.engine.dialect.name == "postgresql" else sqlite_insert
        table = table_of(LLMAnswer)
        with self.engine.begin() as conn:  # one executemany
            conn.execute(insert(table).on_conflict_do_nothing(index_elements=["key"]), rows)


def cache_engine(settings: Settings) -> tuple[Engine | None, str | None]:
    """The settings' database for the answer cache, if it exists and has the ``llm_answers`` table.

    For the CLI: a SQLite file that does not exist is not created. Returns ``(engine, None)``
    or ``(None, why not)``.
    """
    from app.db import engine_from_settings

    url = settings.effective_database_url
    parsed = make_url(url)
    if parsed.get_backend_name() == "sqlite" and parsed.database not in (None, "", ":memory:"):
        from pathlib import Path

        if not Path(parsed.database).exists():
            return None, f"no database at {parsed.database} (run `hvbta migrate` to cache LLM answers between plans)"
    engine = engine_from_settings(settings)
    try:
        with engine.connect() as conn:
            has = inspect(conn).has_table(LLMAnswer.__tablename__)
    except Exception as exc:  # noqa: BLE001 - the CLI plans without a cache rather than fail
        engine.dispose()
        return None, f"the database is not reachable ({type(exc).__name__}: {' '.join(str(exc).split())[:200]})"
    if not has:
        engine.dispose()
        return None, "the database has no llm_answers table (run `hvbta migrate`)"
    return engine, None


__all__ = ["DatabaseAnswerCache", "cache_engine"]
