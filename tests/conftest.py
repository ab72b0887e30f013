"""Shared fixtures: the real PostgreSQL and Redis servers, repository paths; waiting for a condition.

PostgreSQL and Redis are used for real. Each test run creates its own database
(``hvbta_test_<random>``, dropped at the end) and its own Redis key prefix.
Where a server is not reachable the tests that need it skip with the reason, or
fail when ``HVBTA_REQUIRE_SERVICES=1`` (set by ``.ci/run``).

Tests wait for conditions, never for a fixed time: :func:`wait_until` polls a predicate
until it holds. Its deadline only stops a hang, so it is generous (:data:`WAIT_S`): the
suite runs on a loaded 2-core machine, where a second can pass between two looks.
"""

from __future__ import annotations

import os
import secrets
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import pytest

ROOT = Path(__file__).resolve().parent.parent


def _find_shared_data() -> Path:
    """``HVBTA_SHARED_DATA``, else ``../shared/data`` beside the checkout, else ``/work/shared/data``."""
    if os.environ.get("HVBTA_SHARED_DATA"):
        return Path(os.environ["HVBTA_SHARED_DATA"])
    for candidate in (ROOT.parent / "shared" / "data", Path("/work/shared/data")):
        if (candidate / "mapf").is_dir():
            return candidate
    return ROOT.parent / "shared" / "data"


SHARED_DATA = _find_shared_data()
TABLE_1 = ROOT / "app" / "engine" / "data" / "table-1.json"

POSTGRES_ADMIN_URL = os.environ.get("HVBTA_TEST_POSTGRES_URL", "postgresql://postgres@127.0.0.1:5432/postgres")
REDIS_URL = os.environ.get("HVBTA_TEST_REDIS_URL", "redis://127.0.0.1:6379/0")
REQUIRE_SERVICES = os.environ.get("HVBTA_REQUIRE_SERVICES", "") not in ("", "0", "false", "no")
RUN_ID = secrets.token_hex(4)
WAIT_S = 60.0  # how long a condition may take to come true before a test fails (a hang, not slowness)


def wait_until(predicate: Callable[[], Any], *, what: str, timeout: float = WAIT_S, every: float = 0.02) -> Any:
    """Poll ``predicate`` every ``every`` seconds until it returns something truthy, and return
    that; fail the test, naming ``what`` was awaited, once ``timeout`` seconds have passed."""
    deadline = time.monotonic() + timeout
    while True:
        value = predicate()
        if value:
            return value
        if time.monotonic() > deadline:
            pytest.fail(f"timed out after {timeout:g} s waiting for {what}", pytrace=False)
        time.sleep(every)


def service_missing(what: str, why: str) -> None:
    """Skip (on a user's machine) or fail (in CI) because ``what`` is not available."""
    message = f"{what} is not available: {why}"
    if REQUIRE_SERVICES:
        pytest.fail(message + " (HVBTA_REQUIRE_SERVICES=1)", pytrace=False)
    pytest.skip(message)


def _with_database(url: str, name: str) -> str:
    base, _, _ = url.rpartition("/")
    return f"{base}/{name}"


@pytest.fixture(scope="session")
def postgres_url() -> Iterator[str]:
    """A fresh, empty PostgreSQL database for this test run (SQLAlchemy URL, psycopg driver)."""
    try:
        import psycopg
    except ImportError as exc:  # pragma: no cover
        service_missing("PostgreSQL", f"psycopg is not installed ({exc})")
    name = f"hvbta_test_{RUN_ID}"
    try:
        with psycopg.connect(POSTGRES_ADMIN_URL, autocommit=True, connect_timeout=5) as conn:
            conn.execute(f'CREATE DATABASE "{name}"')
    except psycopg.OperationalError as exc:
        service_missing("PostgreSQL", f"cannot connect to {POSTGRES_ADMIN_URL}: {exc}".strip())
    url = _with_database(POSTGRES_ADMIN_URL, name).replace("postgresql://", "postgresql+psycopg://", 1)
    try:
        yield url
    finally:
        with psycopg.connect(POSTGRES_ADMIN_URL, autocommit=True, connect_timeout=5) as conn:
            conn.execute(f'DROP DATABASE IF EXISTS "{name}" WITH (FORCE)')


@pytest.fixture(scope="session")
def redis_url() -> str:
    """The Redis server's URL; every test run uses its own key prefix (:func:`redis_prefix`)."""
    try:
        import redis
    except ImportError as exc:  # pragma: no cover
        service_missing("Redis", f"the redis package is not installed ({exc})")
    client = redis.Redis.from_url(REDIS_URL, socket_connect_timeout=3)
    try:
        client.ping()
    except redis.RedisError as exc:
        service_missing("Redis", f"cannot connect to {REDIS_URL}: {exc}")
    return REDIS_URL


@pytest.fixture(scope="session")
def redis_prefix(redis_url: str) -> Iterator[str]:
    """A key prefix unique to this test run; its keys are deleted at the end."""
    import redis

    prefix = f"hvbta-test-{RUN_ID}"
    yield prefix
    client = redis.Redis.from_url(redis_url)
    keys = list(client.scan_iter(match=f"*{prefix}*", count=1000))
    if keys:
        client.delete(*keys)


@pytest.fixture(scope="session")
def chromium_path() -> str:
    """Debian's chromium, driven by Playwright in the browser tests."""
    path = os.environ.get("HVBTA_CHROMIUM", "/usr/bin/chromium")
    if not os.path.exists(path):
        service_missing("chromium", f"{path} does not exist (apt-get install chromium)")
    return path


@pytest.fixture(scope="session")
def playwright(chromium_path: str) -> Iterator[Any]:
    """One Playwright for the whole run: a second ``sync_playwright()`` while one is open fails
    ("using Playwright Sync API inside the asyncio loop"). Each test package launches its own
    chromium from it (the viewer needs WebGL, the dashboard does not)."""
    from playwright.sync_api import sync_playwright

    with sync_playwright() as pw:
        yield pw


@pytest.fixture(scope="session")
def shared_data() -> Path:
    """``../shared/data``: MAPF instances and reference costs."""
    if not (SHARED_DATA / "mapf" / "reference.csv").exists():
        service_missing("the shared MAPF data", f"{SHARED_DATA}/mapf/reference.csv not found (set HVBTA_SHARED_DATA)")
    return SHARED_DATA
