"""The API on SQLite and on the real PostgreSQL: the ``api`` fixture.

``api`` is parametrised over both backends (``[sqlite]`` and ``[postgres]`` in test
ids). Each backend's database is made once per test run (SQLite in a temp dir,
PostgreSQL through ``postgres_url``: a fresh database dropped at the end), migrated
with the real Alembic chain, and shared by the tests; every test gets a new app
(:func:`app.api.create_app`), a ``TestClient`` and a fresh admin key, so tests stay
apart by creating their own keys and sites. See :class:`tests.api.harness.Api`.

Later API tests (plans, …) put themselves under ``tests/api/`` and take ``api``;
``api_sqlite`` is the SQLite-only variant for tests that need no second backend.
"""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import pytest
from sqlalchemy import Engine

from app.db import create_db_engine, migrate
from tests.api.harness import Api, make_api

BACKENDS = ["sqlite", pytest.param("postgres", marks=pytest.mark.postgres)]


@pytest.fixture(scope="session")
def sqlite_url(tmp_path_factory: pytest.TempPathFactory) -> str:
    """A migrated SQLite database file for this test run."""
    url = f"sqlite:///{tmp_path_factory.mktemp('sqlite') / 'hvbta.db'}"
    migrate(url)
    return url


@pytest.fixture(scope="session")
def migrated_postgres_url(postgres_url: str) -> str:
    """This run's fresh PostgreSQL database, migrated."""
    migrate(postgres_url)
    return postgres_url


@pytest.fixture(scope="session", params=BACKENDS)
def backend(request: pytest.FixtureRequest) -> tuple[str, str]:
    """``(name, database URL)`` of one backend, migrated."""
    name = request.param
    url = request.getfixturevalue("sqlite_url" if name == "sqlite" else "migrated_postgres_url")
    return name, url


@pytest.fixture(scope="session")
def engines() -> Iterator[dict[str, Engine]]:
    cache: dict[str, Engine] = {}
    yield cache
    for engine in cache.values():
        engine.dispose()


def _engine(engines: dict[str, Engine], url: str) -> Engine:
    if url not in engines:
        engines[url] = create_db_engine(url)
    return engines[url]


@pytest.fixture
def api(backend: tuple[str, str], engines: dict[str, Engine], tmp_path: Path) -> Iterator[Api]:
    """The whole API over HTTP (TestClient) on one backend, with an admin key."""
    name, url = backend
    with make_api(name, url, _engine(engines, url), tmp_path) as harness:
        yield harness


@pytest.fixture
def api_sqlite(sqlite_url: str, engines: dict[str, Engine], tmp_path: Path) -> Iterator[Api]:
    """Like ``api``, on SQLite only."""
    with make_api("sqlite", sqlite_url, _engine(engines, sqlite_url), tmp_path) as harness:
        yield harness


@pytest.fixture
def api_postgres(migrated_postgres_url: str, engines: dict[str, Engine], tmp_path: Path) -> Iterator[Api]:
    """Like ``api``, on PostgreSQL only (for what only it has, such as its statement timeout)."""
    with make_api("postgres", migrated_postgres_url, _engine(engines, migrated_postgres_url), tmp_path) as harness:
        yield harness
