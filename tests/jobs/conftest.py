"""Fixtures of the plan-job tests: fast heartbeats, in-process workers, worker processes, scenarios.

* ``jobs_api`` — the API (``tests.api.harness``) on SQLite *and* on the real PostgreSQL
  (``[sqlite]``/``[postgres]``), each test on a database of its own module (so a
  worker's recovery sweep never meets another module's leftovers), huey on SQLite in
  the test's temp directory, heartbeats every 0.1 s with a 10 s timeout (``FAST``).
* ``start_worker(api)`` — a :class:`~app.jobs.worker.PlanWorker` on that API's database
  and queue, run in a thread; stopped at the end of the test.
* ``worker_process(env)`` — ``python -m app.cli worker`` as a real process (own session,
  output in a file); killed at the end if still alive.
* ``stuck_site()`` — a one-cell-wide corridor where the assigned robot must pass an idle
  one: CBS cannot prove it impossible, so the plan runs until its time limit (a plan
  that is reliably *long*, used to cancel or interrupt one mid-run).
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import pytest
from sqlalchemy import Engine

from app.db import create_db_engine, migrate
from app.jobs.worker import PlanWorker, run_in_thread
from tests.api.harness import Api, make_api
from tests.conftest import ROOT, TABLE_1

FAST = {
    "heartbeat_seconds": 0.1,
    # A beat every 0.1 s, but a plan is taken over only after 10 s without one: on a loaded
    # machine a busy worker's heartbeat thread can wait seconds for its turn, and a takeover
    # then would be a wrong second attempt. Tests of a dead worker wait for the 10 s.
    "heartbeat_timeout_seconds": 10.0,
    "progress_seconds": 0.1,
    "queue_poll_seconds": 0.02,
    "events_poll_seconds": 0.05,
    "shutdown_grace_seconds": 2.0,
}
FAST_ENV = {f"HVBTA_{k.upper()}": str(v) for k, v in FAST.items()}


def table1() -> dict[str, Any]:
    return json.loads(TABLE_1.read_text())


def stuck_site() -> dict[str, Any]:
    """A corridor 1 cell wide: A must reach [6, 0] past B, who has nowhere to step aside. The
    rounds' CBS cannot prove it and searches until its time limit (the tests plan it with
    ``schedule: rounds``); the continuous schedule sees it at once (``kind: stuck``)."""
    return {"site": {"name": "corridor", "width": 7, "height": 1},
            "robots": [{"name": "A", "start": [0, 0], "capabilities": {"payload_kg": 500}},
                       {"name": "B", "start": [3, 0], "capabilities": {"payload_kg": 10}}],
            "tasks": [{"name": "far end", "location": [6, 0], "requirements": {"payload_kg": {"min": 100}}}]}


@pytest.fixture(scope="module")
def module_sqlite_url(tmp_path_factory: pytest.TempPathFactory) -> str:
    url = f"sqlite:///{tmp_path_factory.mktemp('jobs-sqlite') / 'hvbta.db'}"
    migrate(url)
    return url


@pytest.fixture(scope="module")
def module_postgres_url(postgres_url: str, request: pytest.FixtureRequest) -> Iterator[str]:
    """A fresh PostgreSQL database for this module (on the run's server), migrated."""
    import psycopg

    from tests.conftest import POSTGRES_ADMIN_URL

    name = postgres_url.rsplit("/", 1)[1] + "_" + request.module.__name__.rsplit(".", 1)[-1].replace("test_", "")
    with psycopg.connect(POSTGRES_ADMIN_URL, autocommit=True) as conn:
        conn.execute(f'DROP DATABASE IF EXISTS "{name}"')
        conn.execute(f'CREATE DATABASE "{name}"')
    url = postgres_url.rsplit("/", 1)[0] + "/" + name
    migrate(url)
    yield url
    with psycopg.connect(POSTGRES_ADMIN_URL, autocommit=True) as conn:
        conn.execute(f'DROP DATABASE IF EXISTS "{name}" WITH (FORCE)')


@pytest.fixture(scope="module")
def module_engines() -> Iterator[dict[str, Engine]]:
    cache: dict[str, Engine] = {}
    yield cache
    for engine in cache.values():
        engine.dispose()


def _engine(cache: dict[str, Engine], url: str) -> Engine:
    if url not in cache:
        cache[url] = create_db_engine(url)
    return cache[url]


@pytest.fixture(params=["sqlite", pytest.param("postgres", marks=pytest.mark.postgres)])
def jobs_api(request: pytest.FixtureRequest, module_engines: dict[str, Engine], tmp_path: Path) -> Iterator[Api]:
    """The API on one backend, fast heartbeats, huey on SQLite in ``tmp_path``."""
    name = request.param
    url = request.getfixturevalue("module_sqlite_url" if name == "sqlite" else "module_postgres_url")
    with make_api(name, url, _engine(module_engines, url), tmp_path, **FAST) as harness:
        yield harness
        end_leftovers(harness.engine)


@pytest.fixture
def jobs_api_sqlite(module_sqlite_url: str, module_engines: dict[str, Engine], tmp_path: Path) -> Iterator[Api]:
    with make_api("sqlite", module_sqlite_url, _engine(module_engines, module_sqlite_url), tmp_path, **FAST) as harness:
        yield harness
        end_leftovers(harness.engine)


def end_leftovers(engine: Engine) -> None:
    """Cancel the plans a test left queued or running (its workers are gone by now), so the
    recovery sweep of a later test's worker on the same database does not pick them up."""
    from sqlalchemy import update

    from app.jobs.lease import T

    with engine.begin() as conn:
        conn.execute(update(T).where(T.c.status.in_(("queued", "running"))).values(status="cancelled", stage="cancelled"))


@pytest.fixture
def start_worker() -> Iterator[Callable[..., PlanWorker]]:
    """``start_worker(api, **settings)``: a worker thread on ``api``'s database and queue."""
    started: list[PlanWorker] = []

    def start(api: Api, **overrides: Any) -> PlanWorker:
        settings = api.settings.model_copy(update=overrides) if overrides else api.settings
        worker = PlanWorker(settings, engine=api.engine)
        run_in_thread(worker)
        started.append(worker)
        return worker

    yield start
    for worker in started:
        worker.stop()


class WorkerProcess:
    """``python -m app.cli worker`` in its own session; its output goes to ``log``."""

    def __init__(self, env: dict[str, str], log: Path, *args: str) -> None:
        self.log = log
        self._out = log.open("w")
        self.process = subprocess.Popen([sys.executable, "-m", "app.cli", "worker", *args], env=env, cwd=ROOT,
                                        stdout=self._out, stderr=subprocess.STDOUT, start_new_session=True)

    def text(self) -> str:
        self._out.flush()
        return self.log.read_text()

    def signal(self, signum: int) -> None:
        os.killpg(self.process.pid, signum)

    def wait(self, timeout: float = 30) -> int:
        return self.process.wait(timeout=timeout)

    def close(self) -> None:
        if self.process.poll() is None:
            os.killpg(self.process.pid, signal.SIGKILL)
            self.process.wait(timeout=10)
        self._out.close()


@pytest.fixture
def worker_process(tmp_path: Path) -> Iterator[Callable[..., WorkerProcess]]:
    made: list[WorkerProcess] = []

    def start(env: dict[str, str], *args: str) -> WorkerProcess:
        proc = WorkerProcess(env, tmp_path / f"worker-{len(made) + 1}.log", *args)
        made.append(proc)
        return proc

    yield start
    for proc in made:
        proc.close()


def process_env(api: Api, **extra: str) -> dict[str, str]:
    """The environment of a worker process on ``api``'s database and queue, fast heartbeats."""
    env = dict(os.environ) | FAST_ENV | {"HVBTA_DATABASE_URL": api.url, "HVBTA_DATA_DIR": str(api.settings.data_dir),
                                         "HVBTA_QUEUE_URL": api.settings.queue_url, "HVBTA_QUEUE_NAME": api.settings.queue_name,
                                         "HVBTA_LOG_LEVEL": "INFO", "PYTHONPATH": str(ROOT)}
    return env | extra
