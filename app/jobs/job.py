"""The plan job: claim the row, run the pipeline on its snapshot, write the outcome once.

:func:`run_plan_job` is what a worker does with a plan id from the queue:

1. :func:`~app.jobs.lease.claim` the row (not queued: nothing to do, the id was a
   duplicate or the plan was cancelled);
2. validate the snapshot and the options (``plan-invalid`` if they do not), refuse a
   snapshot without robots or tasks (``plan-empty``);
3. run :func:`~app.engine.pipeline.run_plan` with the hooks of
   :func:`~app.llm.setup.llm_hooks`, while a :class:`Heartbeat` thread writes
   the heartbeat every ``HVBTA_HEARTBEAT_SECONDS`` and the latest progress (stage,
   fraction, detail, seconds per stage) at most every ``HVBTA_PROGRESS_SECONDS``;
4. :func:`~app.jobs.lease.finish` with the result document (``succeeded``, or
   ``failed`` with the pipeline's error as a problem).

The pipeline's ``cancel()`` is :meth:`Heartbeat.should_stop`, true when

* the plan's ``cancel_requested`` flag is set (read back by each heartbeat) →
  ``cancelled``;
* the worker is shutting down and its grace is over (:class:`Shutdown`) → handed back;
* another worker took the plan over (the heartbeat found it no longer held) → the
  job stops and writes nothing;
* the plan runs past ``time_limit_s + HVBTA_PLAN_OVERRUN_SECONDS`` → ``failed``
  (``plan-time-limit``). Should the pipeline not reach a checkpoint within one
  heartbeat timeout more, the heartbeat thread itself fails the row and stops beating.
"""

from __future__ import annotations

import logging
import threading
import time
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

from pydantic import ValidationError
from sqlalchemy import Engine

from app.config import Settings
from app.engine.pipeline import PlanCancelled, PlanOptions, run_plan
from app.engine.profiles import load_scenario
from app.jobs import lease
from app.jobs.problems import pipeline_problem, plan_problem
from app.jobs.queue import PlanQueue, QueueError
from app.llm.setup import LLMSettingsError, llm_hooks

log = logging.getLogger("hvbta.jobs")
UNLIMITED_GRID = 1 << 30


class Shutdown:
    """When the worker process stops: running plans get until :attr:`deadline` to finish.

    :meth:`begin` with a grace (SIGTERM: ``HVBTA_SHUTDOWN_GRACE_SECONDS``) or 0 (SIGINT,
    or a second signal); a later call can only bring the deadline closer.
    """

    def __init__(self) -> None:
        self._deadline: float | None = None
        self._lock = threading.Lock()

    def begin(self, grace: float) -> None:
        with self._lock:
            deadline = time.monotonic() + max(grace, 0.0)
            self._deadline = deadline if self._deadline is None else min(self._deadline, deadline)

    @property
    def requested(self) -> bool:
        return self._deadline is not None

    @property
    def deadline(self) -> float | None:
        """``time.monotonic()`` by which running plans must have let go (None: no stop requested)."""
        return self._deadline

    def due(self) -> bool:
        deadline = self._deadline
        return deadline is not None and time.monotonic() >= deadline


@dataclass
class WorkerContext:
    """What a plan job needs from its worker process."""

    settings: Settings
    engine: Engine
    queue: PlanQueue
    worker_id: str
    shutdown: Shutdown = field(default_factory=Shutdown)


STOP_REASONS = ("cancelled", "shutdown", "lost", "overrun")


class Heartbeat(threading.Thread):
    """The heartbeat and progress writer of one running plan (a daemon thread)."""

    def __init__(self, ctx: WorkerContext, plan_id: int, limit_s: float) -> None:
        super().__init__(name=f"heartbeat-{plan_id}", daemon=True)
        self.ctx, self.plan_id = ctx, plan_id
        s = ctx.settings
        self.period = min(s.progress_seconds, s.heartbeat_seconds)
        self.started = time.monotonic()
        self.deadline = self.started + limit_s + s.plan_overrun_seconds
        self.hard_deadline = self.deadline + s.heartbeat_timeout_seconds
        self._lock = threading.Lock()
        self._halt = threading.Event()
        self.stage, self.fraction = "starting", 0.0
        self.detail: dict[str, Any] | None = None
        self.timings: dict[str, float] = {}
        self._stage_started: dict[str, float] = {}
        self._dirty = False
        self._last_beat = self.started
        self.reason: str | None = None
        self.failed_by_heartbeat = False

    # called from the pipeline's thread
    def on_progress(self, event: Mapping[str, Any]) -> None:
        now = time.monotonic()
        with self._lock:
            stage, kind = str(event.get("stage", self.stage)), event.get("event")
            if kind == "start":
                self._stage_started[stage] = now
            elif kind == "end" and stage in self._stage_started:
                self.timings[stage] = round(now - self._stage_started[stage], 4)
            self.stage = stage
            self.fraction = float(event.get("fraction", self.fraction))
            self.detail = {k: v for k, v in event.items() if k not in ("stage", "fraction")} or None
            self._dirty = True

    def should_stop(self) -> bool:
        """The pipeline's ``cancel()``: see the module docstring. The first reason found sticks."""
        if self.reason is None:
            if self.ctx.shutdown.due():
                self.reason = "shutdown"
            elif time.monotonic() >= self.deadline:
                self.reason = "overrun"
        return self.reason is not None

    def _stop_for(self, reason: str) -> None:
        if self.reason is None:
            self.reason = reason

    # the thread
    def run(self) -> None:
        s = self.ctx.settings
        while not self._halt.wait(self.period):
            now = time.monotonic()
            if now >= self.hard_deadline:
                self._fail_overrun()
                return
            with self._lock:
                due = self._dirty or now - self._last_beat >= s.heartbeat_seconds
                snapshot = (self.stage, self.fraction, self.detail, dict(self.timings))
                self._dirty = False
            if not due:  # nothing to write: still look for a cancel request, so it is seen within a period
                try:
                    if lease.cancel_requested(self.ctx.engine, self.plan_id):
                        self._stop_for("cancelled")
                except Exception:  # noqa: BLE001, S112 - read again next period
                    pass
                continue
            try:
                answer = lease.beat(self.ctx.engine, self.plan_id, self.ctx.worker_id, stage=snapshot[0],
                                    progress=snapshot[1], detail=snapshot[2], timings=snapshot[3])
            except Exception as exc:  # noqa: BLE001 - the database hiccuped: try again next period
                log.warning("plan %s: heartbeat not written: %s", self.plan_id, exc, extra={"plan_id": self.plan_id})
                continue
            self._last_beat = now
            if not answer.owned:
                self._stop_for("lost")
                return
            if answer.cancel_requested:
                self._stop_for("cancelled")

    def _fail_overrun(self) -> None:
        detail = self._overrun_detail()
        self.failed_by_heartbeat = lease.finish(
            self.ctx.engine, self.plan_id, self.ctx.worker_id, status="failed", result=None,
            error=plan_problem("plan-time-limit", detail, plan_id=self.plan_id, stage=self.stage), timings=self.timings)
        self._stop_for("overrun")
        log.error("plan %s: %s (stopped by the heartbeat thread)", self.plan_id, detail, extra={"plan_id": self.plan_id})

    def _overrun_detail(self) -> str:
        limit = self.deadline - self.started - self.ctx.settings.plan_overrun_seconds
        return (f"the plan was still running {time.monotonic() - self.started:.1f} s after it started, past its time "
                f"limit of {limit:g} s plus HVBTA_PLAN_OVERRUN_SECONDS = {self.ctx.settings.plan_overrun_seconds:g} s "
                f"(stage {self.stage})")

    def halt(self) -> None:
        self._halt.set()
        if self.is_alive() and threading.current_thread() is not self:
            self.join(timeout=10)


def _finish(ctx: WorkerContext, plan_id: int, status: str, *, result: Mapping[str, Any] | None = None,
            error: Mapping[str, Any] | None = None, timings: Mapping[str, float] | None = None) -> str:
    if lease.finish(ctx.engine, plan_id, ctx.worker_id, status=status, result=result, error=error, timings=timings or {}):
        log.info("plan %s: %s", plan_id, status, extra={"plan_id": plan_id, "worker_id": ctx.worker_id, "status": status})
        return status
    log.warning("plan %s: %s, but this worker no longer holds it; the outcome is discarded", plan_id, status,
                extra={"plan_id": plan_id})
    return "lost"


def _hand_back(ctx: WorkerContext, plan_id: int) -> str:
    status = lease.hand_back(ctx.engine, plan_id, ctx.worker_id)
    if status == "queued":
        try:
            ctx.queue.submit(plan_id)
        except QueueError as exc:  # the row is queued: a sweep enqueues it later
            log.warning("plan %s: handed back, not enqueued: %s", plan_id, exc, extra={"plan_id": plan_id})
        log.info("plan %s: handed back to the queue (worker stopping)", plan_id, extra={"plan_id": plan_id})
    return f"handed back ({status})" if status else "lost"


def run_plan_job(ctx: WorkerContext, plan_id: int) -> str:
    """Run plan ``plan_id`` if it can be claimed; returns what became of it (for logs and tests)."""
    if ctx.shutdown.requested:  # dequeued just as the worker began to stop: leave it on the queue
        _resubmit(ctx, plan_id)
        return "left on the queue (worker stopping)"
    row = lease.claim(ctx.engine, plan_id, ctx.worker_id)
    if row is None:
        current = lease.read(ctx.engine, plan_id)
        log.info("plan %s: not claimed (%s)", plan_id, "no such plan" if current is None else f"status {current['status']}",
                 extra={"plan_id": plan_id})
        return "skipped"
    log.info("plan %s: started, attempt %s, on %s", plan_id, row["attempts"], ctx.worker_id,
             extra={"plan_id": plan_id, "attempt": row["attempts"], "worker_id": ctx.worker_id})
    try:
        scenario = load_scenario(row["snapshot"], max_grid_side=UNLIMITED_GRID)
        options = PlanOptions.model_validate(row["options"])
    except ValidationError as exc:
        first = exc.errors(include_url=False)[0]
        detail = f"the plan's snapshot or options do not validate: {first['msg']} (at {first['loc']})"
        return _finish(ctx, plan_id, "failed", error=plan_problem("plan-invalid", detail, plan_id=plan_id))
    missing = [what for what, items in (("robots", scenario.robots), ("tasks", scenario.tasks)) if not items]
    if missing:
        detail = (f"the site had no {' and no '.join(missing)} when the plan was requested (revision "
                  f"{row['site_revision']}): add {' and '.join(missing)} and request a plan again")
        return _finish(ctx, plan_id, "failed", error=plan_problem("plan-empty", detail, plan_id=plan_id, missing=missing))

    try:
        hooks = llm_hooks(ctx.settings, ctx.engine)
    except LLMSettingsError as exc:
        return _finish(ctx, plan_id, "failed", error=plan_problem("plan-llm-settings", str(exc), plan_id=plan_id))
    beat = Heartbeat(ctx, plan_id, options.time_limit_s)
    beat.start()
    try:
        result = run_plan(scenario, options, llm=hooks.llm, adjudicator=hooks.adjudicator,
                          progress=beat.on_progress, cancel=beat.should_stop)
    except PlanCancelled as exc:
        beat.halt()
        return _stopped(ctx, plan_id, beat, exc)
    except Exception as exc:  # noqa: BLE001 - a bug must fail the plan, not the worker
        beat.halt()
        log.exception("plan %s: the pipeline raised", plan_id, extra={"plan_id": plan_id})
        problem = plan_problem("internal", f"the worker hit an unexpected error: {type(exc).__name__}: {exc}",
                               plan_id=plan_id, stage=beat.stage)
        return _finish(ctx, plan_id, "failed", error=problem, timings=beat.timings)
    beat.halt()
    if beat.reason == "lost":
        log.warning("plan %s: finished, but another worker had taken it over; discarded", plan_id, extra={"plan_id": plan_id})
        return "lost"
    doc = result.to_json()
    timings = dict(doc["metrics"].get("stage_seconds") or beat.timings)
    error = pipeline_problem(doc["error"], plan_id=plan_id) if doc["error"] else None
    return _finish(ctx, plan_id, doc["status"], result=doc, error=error, timings=timings)


def _stopped(ctx: WorkerContext, plan_id: int, beat: Heartbeat, exc: PlanCancelled) -> str:
    reason = beat.reason or "cancelled"
    if reason == "lost" or beat.failed_by_heartbeat:
        log.warning("plan %s: stopped (%s)", plan_id, reason, extra={"plan_id": plan_id})
        return "lost"
    if reason == "shutdown":
        return _hand_back(ctx, plan_id)
    if reason == "overrun":
        problem = plan_problem("plan-time-limit", beat._overrun_detail(), plan_id=plan_id, stage=exc.stage, round=exc.round)
        return _finish(ctx, plan_id, "failed", error=problem, timings=beat.timings)
    return _finish(ctx, plan_id, "cancelled", error=None, timings=beat.timings)


def _resubmit(ctx: WorkerContext, plan_id: int) -> None:
    try:
        ctx.queue.submit(plan_id)
    except QueueError as exc:
        log.warning("plan %s: not put back on the queue: %s", plan_id, exc, extra={"plan_id": plan_id})


__all__ = ["Heartbeat", "Shutdown", "WorkerContext", "run_plan_job"]
