"""The plan job in-process (no queue consumer): progress at a bounded rate, the time limit
(with an LLM stage that keeps the pipeline away from its checkpoints), a lost lease,
shutdown (hand back or finish), bad snapshots and unexpected errors."""

from __future__ import annotations

import json
import threading
import time
from collections.abc import Callable, Iterator
from typing import Any

import pytest
from sqlalchemy import event, update

from app.jobs import job as job_module
from app.jobs import lease
from app.jobs.job import Heartbeat, WorkerContext, run_plan_job
from app.jobs.queue import make_queue
from app.llm.setup import LLMHooks
from tests.api.harness import Api
from tests.conftest import ROOT, WAIT_S, wait_until
from tests.jobs.conftest import stuck_site, table1

CONSTRUCTION = json.loads((ROOT / "app" / "engine" / "data" / "construction-30x60.json").read_text())


class SlowLLM:
    """An LLM stage whose model answers (nothing new) once ``seconds`` have passed since it was
    asked, or, with ``release``, once the test sets that event: the pipeline has no checkpoint
    while it waits, like a real request in flight. ``asked`` is set when the stage starts."""

    def __init__(self, seconds: float = 0.0, release: threading.Event | None = None) -> None:
        self.seconds, self.release = seconds, release
        self.asked = threading.Event()

    def score(self, scenario: Any, matrix: Any) -> tuple[Any, dict[str, Any]]:
        self.asked.set()
        if self.release is not None:
            assert self.release.wait(WAIT_S), "the test never let the model answer"
        else:
            time.sleep(self.seconds)
        return matrix, {"model": "slow", "calls": 1}


@pytest.fixture
def slow_llm(monkeypatch) -> Callable[..., SlowLLM]:
    def install(seconds: float = 0.0, release: threading.Event | None = None) -> SlowLLM:
        model = SlowLLM(seconds, release)
        monkeypatch.setattr(job_module, "llm_hooks", lambda settings, engine=None: LLMHooks(llm=model))
        return model
    return install


@pytest.fixture
def ctx(jobs_api_sqlite: Api) -> Iterator[WorkerContext]:
    queue = make_queue(jobs_api_sqlite.settings)
    yield WorkerContext(jobs_api_sqlite.settings, jobs_api_sqlite.engine, queue, "test-worker")
    queue.close()


def submit(api: Api, document: dict[str, Any], options: dict[str, Any] | None = None) -> int:
    site = api.client.post("/v1/sites/import", json=document, headers=api.admin)
    assert site.status_code == 201, site.text
    plan = api.client.post(f"/v1/sites/{site.json()['id']}/plans", json={"options": options or {}}, headers=api.admin)
    assert plan.status_code == 202, plan.text
    return plan.json()["id"]


def with_settings(ctx: WorkerContext, **values: Any) -> WorkerContext:
    return WorkerContext(ctx.settings.model_copy(update=values), ctx.engine, ctx.queue, ctx.worker_id, ctx.shutdown)


def in_thread(ctx: WorkerContext, plan_id: int) -> tuple[threading.Thread, list[str]]:
    out: list[str] = []
    thread = threading.Thread(target=lambda: out.append(run_plan_job(ctx, plan_id)), daemon=True)
    thread.start()
    return thread, out


def joined(thread: threading.Thread) -> None:
    """Wait for the job's thread to end (the deadline only stops a hang)."""
    thread.join(timeout=WAIT_S)
    assert not thread.is_alive(), f"the job did not end within {WAIT_S:g} s"


def test_progress_is_written_at_a_bounded_rate(jobs_api_sqlite: Api, ctx: WorkerContext, monkeypatch):
    ctx = with_settings(ctx, progress_seconds=0.2, heartbeat_seconds=1.0, heartbeat_timeout_seconds=5.0)
    plan_id = submit(jobs_api_sqlite, CONSTRUCTION, {"explain_cells": False})
    writes: list[float] = []
    events: list[dict[str, Any]] = []

    def count(_conn: Any, _cursor: Any, statement: str, params: Any, *_: Any) -> None:
        if statement.startswith("UPDATE plans SET heartbeat_at"):
            writes.append(time.monotonic())

    original = Heartbeat.on_progress
    monkeypatch.setattr(Heartbeat, "on_progress", lambda self, e: (events.append(dict(e)), original(self, e)))
    event.listen(ctx.engine, "before_cursor_execute", count)
    try:
        started = time.monotonic()
        assert run_plan_job(ctx, plan_id) == "succeeded"
        elapsed = time.monotonic() - started
    finally:
        event.remove(ctx.engine, "before_cursor_execute", count)
    assert len(events) > 20  # the stages' start and end, and a window event per re-planning event
    assert len(writes) <= elapsed / 0.2 + 2, (len(writes), elapsed)
    row = lease.read(ctx.engine, plan_id)
    assert row["status"] == "succeeded" and row["attempts"] == 1
    assert set(row["timings"]) >= {"suitability", "assignment", "paths", "total"}
    assert row["result"]["metrics"]["stage_seconds"] == row["timings"]


def test_a_plan_past_its_time_limit_fails(jobs_api_sqlite: Api, ctx: WorkerContext, slow_llm):
    # The deadline is 0.05 + 1 s after the job starts; the model answers 1.1 s after it is
    # asked, so later than that whatever the load, and the next checkpoint (assignment) stops
    # the plan. The heartbeat's own deadline is 30 s later: it does not come into it.
    slow_llm(1.1)
    ctx = with_settings(ctx, plan_overrun_seconds=1.0, heartbeat_timeout_seconds=30.0)
    plan_id = submit(jobs_api_sqlite, table1(), {"time_limit_s": 0.05})
    assert run_plan_job(ctx, plan_id) == "failed"  # stopped at the first checkpoint after the deadline
    row = lease.read(ctx.engine, plan_id)
    assert row["status"] == "failed" and row["result"] is None
    assert row["error"]["type"] == "urn:hvbta:problem:plan-time-limit" and row["error"]["status"] == 504
    assert "time limit of 0.05 s" in row["error"]["detail"] and row["error"]["stage"] == "assignment"


def test_a_pipeline_that_misses_its_checkpoints_is_failed_by_the_heartbeat(jobs_api_sqlite: Api, ctx: WorkerContext,
                                                                          slow_llm):
    # Short heartbeats, but no race: the model answers only after the test has seen the
    # heartbeat thread fail the row, however late the heartbeat comes on a loaded machine.
    release = threading.Event()
    model = slow_llm(release=release)
    ctx = with_settings(ctx, plan_overrun_seconds=1.0, heartbeat_seconds=0.1, heartbeat_timeout_seconds=0.3)
    plan_id = submit(jobs_api_sqlite, table1(), {"time_limit_s": 0.05})
    thread, out = in_thread(ctx, plan_id)
    try:
        wait_until(model.asked.is_set, what="the pipeline to ask the model")
        row = wait_until(lambda: (r := lease.read(ctx.engine, plan_id))["status"] == "failed" and r,
                         what="the heartbeat to fail the plan")
    finally:
        release.set()
    assert row["error"]["type"] == "urn:hvbta:problem:plan-time-limit"
    assert row["error"]["stage"] == "llm"  # failed while the model was still being waited for
    joined(thread)
    assert out == ["lost"]  # when the pipeline came back, the job learnt its plan was over and wrote nothing
    assert lease.read(ctx.engine, plan_id)["error"] == row["error"]


def test_a_worker_that_lost_its_plan_stops_and_writes_nothing(jobs_api_sqlite: Api, ctx: WorkerContext):
    plan_id = submit(jobs_api_sqlite, stuck_site(), {"time_limit_s": 30, "schedule": "rounds"})
    thread, out = in_thread(ctx, plan_id)
    wait_until(lambda: lease.read(ctx.engine, plan_id)["stage"] == "paths", what="the plan to run")
    with ctx.engine.begin() as conn:  # as if a sweep had given it to another worker after a stall
        conn.execute(update(lease.T).where(lease.T.c.id == plan_id).values(worker_id="other-worker"))
    joined(thread)
    assert out == ["lost"]
    row = lease.read(ctx.engine, plan_id)
    assert row["status"] == "running" and row["worker_id"] == "other-worker" and row["result"] is None


def test_shutdown_hands_the_plan_back_or_lets_it_finish(jobs_api_sqlite: Api, ctx: WorkerContext):
    stuck = submit(jobs_api_sqlite, stuck_site(), {"time_limit_s": 30, "schedule": "rounds"})
    before = ctx.queue.pending_ids()
    thread, out = in_thread(ctx, stuck)
    wait_until(lambda: lease.read(ctx.engine, stuck)["stage"] == "paths", what="the plan to run")
    ctx.shutdown.begin(0.0)
    joined(thread)
    assert out == ["handed back (queued)"]
    row = lease.read(ctx.engine, stuck)
    assert row["status"] == "queued" and row["attempts"] == 0 and row["worker_id"] is None
    assert ctx.queue.pending_ids().count(stuck) == before.count(stuck) + 1
    assert run_plan_job(ctx, stuck) == "left on the queue (worker stopping)"  # a stopping worker starts nothing

    calm = with_settings(ctx, shutdown_grace_seconds=30)
    calm.shutdown = job_module.Shutdown()
    short = submit(jobs_api_sqlite, stuck_site(), {"time_limit_s": 1.0, "fallback_to_ecbs": False, "schedule": "rounds"})
    thread, out = in_thread(calm, short)
    wait_until(lambda: lease.read(ctx.engine, short)["stage"] == "paths", what="the plan to run")
    calm.shutdown.begin(WAIT_S)  # a graceful stop with time to spare: the plan ends on its own (at its time limit)
    joined(thread)
    assert out == ["failed"]
    row = lease.read(ctx.engine, short)
    assert row["status"] == "failed" and row["error"]["kind"] == "timeout" and row["attempts"] == 1


def test_a_snapshot_that_does_not_validate_fails_clearly(jobs_api_sqlite: Api, ctx: WorkerContext):
    plan_id = submit(jobs_api_sqlite, table1())
    with ctx.engine.begin() as conn:
        conn.execute(update(lease.T).where(lease.T.c.id == plan_id).values(options={"w": 0.1}))
    assert run_plan_job(ctx, plan_id) == "failed"
    error = lease.read(ctx.engine, plan_id)["error"]
    assert error["type"] == "urn:hvbta:problem:plan-invalid" and "greater than or equal to 1" in error["detail"]


def test_an_unexpected_error_fails_the_plan_not_the_worker(jobs_api_sqlite: Api, ctx: WorkerContext, monkeypatch):
    def broken(*_: Any, **__: Any) -> None:
        raise ZeroDivisionError("a bug in a stage")

    monkeypatch.setattr(job_module, "run_plan", broken)
    plan_id = submit(jobs_api_sqlite, table1())
    assert run_plan_job(ctx, plan_id) == "failed"
    error = lease.read(ctx.engine, plan_id)["error"]
    assert error["type"] == "urn:hvbta:problem:internal" and "ZeroDivisionError: a bug in a stage" in error["detail"]


def test_a_duplicate_id_or_a_missing_plan_is_skipped(ctx: WorkerContext, jobs_api_sqlite: Api):
    plan_id = submit(jobs_api_sqlite, table1())
    assert run_plan_job(ctx, plan_id) == "succeeded"
    assert run_plan_job(ctx, plan_id) == "skipped"
    assert run_plan_job(ctx, 10**9) == "skipped"
    assert lease.read(ctx.engine, plan_id)["attempts"] == 1
