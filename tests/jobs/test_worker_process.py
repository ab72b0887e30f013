"""``hvbta worker`` as real processes: kill -9 mid-plan, SIGTERM and SIGINT, --concurrency, bad input."""

from __future__ import annotations

import re
import signal
import time
from typing import Any

import pytest
from click.testing import CliRunner

from app.cli import main
from app.config import get_settings
from app.engine.scenarios import generate
from app.jobs import lease
from app.jobs.queue import make_queue
from tests.api.harness import Api
from tests.conftest import WAIT_S, wait_until
from tests.jobs.conftest import process_env, stuck_site, table1
from tests.jobs.test_job import submit

FINAL = ("succeeded", "failed", "cancelled")
LONG_WAIT_S = 4 * WAIT_S
"""The hang guard of a 100 × 300 plan's stages in a worker process (a loaded machine runs it several times slower)."""


def row(api: Api, plan_id: int) -> Any:
    return lease.read(api.engine, plan_id)


def started(proc: Any) -> bool:
    return "taking plans from" in proc.text()


@pytest.mark.slow
def test_a_plan_whose_worker_is_killed_is_completed_once_by_another(jobs_api_sqlite: Api, worker_process):
    api = jobs_api_sqlite
    long_plan = submit(api, generate(100, 300, 1), {"planner": "ecbs", "explain_cells": False})
    others = [submit(api, table1()) for _ in range(2)]
    env = process_env(api)
    first = worker_process(env)
    running = wait_until(lambda: (r := row(api, long_plan))["stage"] in ("assignment", "paths") and r,
                         what="the long plan to be well under way", timeout=LONG_WAIT_S)
    first.signal(signal.SIGKILL)  # the whole process, at once: nothing of it runs any more
    first.wait(10)
    killed_at = row(api, long_plan)
    assert killed_at["status"] == "running" and killed_at["attempts"] == 1, "the plan ended before the kill"
    assert killed_at["worker_id"] == running["worker_id"]
    assert all(row(api, i)["status"] == "queued" for i in others)  # they wait behind the long one

    second = worker_process(env)
    for plan_id in [long_plan, *others]:
        wait_until(lambda plan_id=plan_id: row(api, plan_id)["status"] in FINAL, what=f"plan {plan_id} to end",
                   timeout=LONG_WAIT_S, every=0.1)
    done = row(api, long_plan)
    assert done["status"] == "succeeded" and done["attempts"] == 2
    assert done["worker_id"] != running["worker_id"] and done["result"]["metrics"]["validation"]["valid"]
    assert all(row(api, i)["status"] == "succeeded" and row(api, i)["attempts"] == 1 for i in others)
    first_log, second_log = first.text(), second.text()
    assert f"plan {long_plan}: started, attempt 1" in first_log and f"plan {long_plan}: succeeded" not in first_log
    assert f"plan {long_plan}: worker {running['worker_id']} stopped sending heartbeats" in second_log
    assert len(re.findall(rf"plan {long_plan}: started, attempt 2", second_log)) == 1
    assert len(re.findall(rf"plan {long_plan}: succeeded", second_log)) == 1  # completed exactly once
    queue = make_queue(api.settings)
    assert not set(queue.pending_ids()) & {long_plan, *others}
    queue.close()
    second.signal(signal.SIGTERM)
    assert second.wait(WAIT_S) == 0


@pytest.mark.slow
@pytest.mark.parametrize(("signum", "grace", "time_limit", "outcome"), [
    (signal.SIGINT, 30.0, 30.0, "queued"),     # Ctrl-C: handed back at once, grace or not
    (signal.SIGTERM, 0.5, 30.0, "queued"),     # docker stop: the grace runs out, handed back
    (signal.SIGTERM, 30.0, 1.5, "failed"),     # docker stop with time to spare: the plan ends on its own first
])
def test_a_stopped_worker_hands_its_plan_back_or_finishes_it(jobs_api_sqlite: Api, worker_process, signum: int,
                                                              grace: float, time_limit: float, outcome: str):
    api = jobs_api_sqlite
    plan_id = submit(api, stuck_site(), {"time_limit_s": time_limit, "fallback_to_ecbs": False, "schedule": "rounds"})
    proc = worker_process(process_env(api, HVBTA_SHUTDOWN_GRACE_SECONDS=str(grace)))
    wait_until(lambda: row(api, plan_id)["stage"] == "paths", what="the plan to run")
    sent = time.monotonic()
    proc.signal(signum)
    assert proc.wait(WAIT_S) == 0
    took = time.monotonic() - sent
    done = row(api, plan_id)
    assert done["status"] == outcome, proc.text()  # "queued": handed back before the plan could end on its own
    if outcome == "queued":
        assert done["attempts"] == 0 and done["worker_id"] is None  # a clean hand-back is not an attempt
        if signum == signal.SIGINT:
            assert took < grace  # at once: it did not wait for the grace
        else:
            assert took >= grace  # the grace ran out first
        queue = make_queue(api.settings)
        assert plan_id in queue.pending_ids()  # back on the queue for the next worker
        queue.close()
        assert f"plan {plan_id}: handed back to the queue" in proc.text()
    else:
        assert done["attempts"] == 1 and done["error"]["kind"] == "timeout"


@pytest.mark.slow
def test_concurrency_runs_several_worker_processes(jobs_api_sqlite: Api, worker_process):
    api = jobs_api_sqlite
    proc = worker_process(process_env(api), "--concurrency", "2")
    wait_until(lambda: proc.text().count("taking plans from") == 2, what="both workers to start")
    plans = [submit(api, stuck_site(), {"time_limit_s": 1.0, "fallback_to_ecbs": False, "schedule": "rounds"}) for _ in range(2)]
    for plan_id in plans:
        wait_until(lambda plan_id=plan_id: row(api, plan_id)["status"] in FINAL, what=f"plan {plan_id} to end")
    assert len({row(api, i)["worker_id"] for i in plans}) == 2  # one plan each, at the same time
    proc.signal(signal.SIGTERM)
    assert proc.wait(WAIT_S) == 0
    assert proc.text().count("stopped") >= 2


@pytest.fixture
def cli_env(tmp_path, monkeypatch):
    monkeypatch.setenv("HVBTA_DATA_DIR", str(tmp_path / "var"))
    monkeypatch.delenv("HVBTA_DATABASE_URL", raising=False)
    monkeypatch.delenv("HVBTA_QUEUE_URL", raising=False)
    get_settings.cache_clear()
    yield tmp_path
    get_settings.cache_clear()


@pytest.mark.parametrize(("env", "args", "needle"), [
    ({}, ["--concurrency", "0"], "--concurrency"),
    ({}, ["--concurrency", "many"], "--concurrency"),
    ({"HVBTA_QUEUE_URL": "ftp://queue"}, [], "HVBTA_QUEUE_URL: must be empty"),
    ({"HVBTA_QUEUE_NAME": "a b"}, [], "HVBTA_QUEUE_NAME: must be 1 to 100 letters"),
    ({"HVBTA_HEARTBEAT_SECONDS": "0"}, [], "HVBTA_HEARTBEAT_SECONDS: Input should be greater than 0"),
    ({"HVBTA_HEARTBEAT_SECONDS": "5", "HVBTA_HEARTBEAT_TIMEOUT_SECONDS": "6"}, [], "more than twice heartbeat_seconds"),
    ({"HVBTA_MAX_ATTEMPTS": "0"}, [], "HVBTA_MAX_ATTEMPTS"),
    ({"HVBTA_QUEUE_POLL_SECONDS": "-1"}, [], "HVBTA_QUEUE_POLL_SECONDS"),
    ({"HVBTA_SHUTDOWN_GRACE_SECONDS": "soon"}, [], "HVBTA_SHUTDOWN_GRACE_SECONDS"),
    ({"HVBTA_WORKER_CONCURRENCY": "-2"}, [], "HVBTA_WORKER_CONCURRENCY"),
])
def test_bad_worker_input_is_named(cli_env, monkeypatch, env: dict[str, str], args: list[str], needle: str):
    for key, value in env.items():
        monkeypatch.setenv(key, value)
    get_settings.cache_clear()
    result = CliRunner().invoke(main, ["worker", *args])
    assert result.exit_code == 2 and needle in result.output, result.output


def test_a_worker_without_its_database_or_queue_says_which(cli_env, monkeypatch):
    result = CliRunner().invoke(main, ["worker"])  # nothing migrated in the fresh data directory
    assert result.exit_code == 1 and "run `hvbta migrate`" in result.output, result.output
    assert CliRunner().invoke(main, ["migrate"]).exit_code == 0
    monkeypatch.setenv("HVBTA_QUEUE_URL", "redis://127.0.0.1:1/0")
    get_settings.cache_clear()
    result = CliRunner().invoke(main, ["worker"])
    assert result.exit_code == 1 and "does not answer" in result.output and "127.0.0.1:1" in result.output, result.output
