"""The plan row's state machine: every transition is one conditional ``UPDATE``.

::

    queued ──claim──▶ running ──finish──▶ succeeded | failed | cancelled
      ▲  │                │
      │  └─cancel─▶ cancelled (at once)
      └──hand back / recover (heartbeat stale, attempts left)

A worker holds a plan while ``status = 'running'`` and ``worker_id`` is its own.
Each transition states the row it expects in its ``WHERE`` clause (compare and set),
so two processes can never both win one: on SQLite writers are serialised, on
PostgreSQL a concurrent ``UPDATE`` of the same row waits and re-checks the
condition on the committed row (read committed). Hence

* a plan is **never run twice at once**: only one :func:`claim` of a queued row
  succeeds, and a running row only goes back to ``queued`` by its own worker
  (:func:`hand_back`) or, once its heartbeat is stale, by exactly one sweeper
  (:func:`app.jobs.recovery.sweep`, which compares the heartbeat it saw);
* the result is **written once**: :func:`finish` only succeeds for the worker that
  still holds the plan. A worker that lost its plan (it was taken over after a
  stall) learns it from :func:`beat` and stops; its late result is discarded.

``attempts`` counts the starts of a plan; a hand-back (the worker stopped cleanly)
gives its start back. Timestamps are the writer's UTC clock: the hosts of a
deployment need synchronised clocks (skew well under ``HVBTA_HEARTBEAT_TIMEOUT_SECONDS``).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from datetime import datetime
from typing import Any

from sqlalchemy import Engine, case, select, update
from sqlalchemy.engine import RowMapping

from app.db import table_of
from app.models import Plan, utcnow

T = table_of(Plan)


@dataclass(frozen=True)
class Beat:
    """What a heartbeat learnt: whether the worker still holds the plan, and whether it was cancelled."""

    owned: bool
    cancel_requested: bool = False


def read(engine: Engine, plan_id: int) -> RowMapping | None:
    with engine.connect() as conn:
        return conn.execute(select(T).where(T.c.id == plan_id)).mappings().first()


def claim(engine: Engine, plan_id: int, worker_id: str, *, now: datetime | None = None) -> RowMapping | None:
    """Take a queued plan: ``running`` for ``worker_id``, one more attempt. None if it is not queued."""
    now = now or utcnow()
    with engine.begin() as conn:
        done = conn.execute(
            update(T).where(T.c.id == plan_id, T.c.status == "queued", T.c.cancel_requested.is_(False))
            .values(status="running", worker_id=worker_id, heartbeat_at=now, attempts=T.c.attempts + 1,
                    started_at=now, finished_at=None, stage="starting", progress=0.0, progress_detail=None,
                    timings={}, result=None, error=None, updated_at=now)
        )
        if done.rowcount != 1:
            return None
        return conn.execute(select(T).where(T.c.id == plan_id)).mappings().one()


def _held(plan_id: int, worker_id: str) -> tuple[Any, ...]:
    return (T.c.id == plan_id, T.c.worker_id == worker_id, T.c.status == "running")


def beat(engine: Engine, plan_id: int, worker_id: str, *, stage: str, progress: float,
         detail: Mapping[str, Any] | None, timings: Mapping[str, float], now: datetime | None = None) -> Beat:
    """Write the heartbeat and the progress of a held plan; tells whether it is still held and cancelled."""
    now = now or utcnow()
    with engine.begin() as conn:
        row = conn.execute(
            update(T).where(*_held(plan_id, worker_id))
            .values(heartbeat_at=now, stage=stage, progress=progress, progress_detail=dict(detail) if detail else None,
                    timings=dict(timings), updated_at=now)
            .returning(T.c.cancel_requested)
        ).first()
    if row is None:
        return Beat(owned=False)
    return Beat(owned=True, cancel_requested=bool(row[0]))


def finish(engine: Engine, plan_id: int, worker_id: str, *, status: str, result: Mapping[str, Any] | None,
           error: Mapping[str, Any] | None, timings: Mapping[str, float], now: datetime | None = None) -> bool:
    """End a held plan as ``succeeded``/``failed``/``cancelled``; False if the worker no longer holds it."""
    now = now or utcnow()
    values: dict[str, Any] = {"status": status, "result": dict(result) if result is not None else None,
                              "error": dict(error) if error is not None else None, "timings": dict(timings),
                              "stage": status, "finished_at": now, "updated_at": now}
    if status == "succeeded":
        values["progress"] = 1.0
    with engine.begin() as conn:
        return conn.execute(update(T).where(*_held(plan_id, worker_id)).values(**values)).rowcount == 1


def hand_back(engine: Engine, plan_id: int, worker_id: str, *, now: datetime | None = None) -> str | None:
    """Give a held plan back: ``queued`` again (its start not counted), or ``cancelled`` if that was asked.

    Returns the new status, or None if the worker did not hold the plan. The caller
    enqueues a ``queued`` plan's id again.
    """
    now = now or utcnow()
    with engine.begin() as conn:
        if conn.execute(update(T).where(*_held(plan_id, worker_id), T.c.cancel_requested.is_(True))
                        .values(status="cancelled", stage="cancelled", finished_at=now, updated_at=now)).rowcount:
            return "cancelled"
        if conn.execute(update(T).where(*_held(plan_id, worker_id))
                        .values(status="queued", stage="queued", worker_id=None, heartbeat_at=None, progress=0.0,
                                progress_detail=None, attempts=case((T.c.attempts > 0, T.c.attempts - 1), else_=0),
                                enqueued_at=now, updated_at=now)).rowcount:
            return "queued"
    return None


def cancel_requested(engine: Engine, plan_id: int) -> bool:
    with engine.connect() as conn:
        return bool(conn.execute(select(T.c.cancel_requested).where(T.c.id == plan_id)).scalar())


def held_by(engine: Engine, worker_id: str) -> list[int]:
    """Ids of the plans ``worker_id`` holds (running and its own)."""
    with engine.connect() as conn:
        return [r[0] for r in conn.execute(select(T.c.id).where(T.c.worker_id == worker_id, T.c.status == "running"))]


def request_cancel(engine: Engine, plan_id: int, *, now: datetime | None = None) -> str | None:
    """Cancel a plan: a queued one at once (``cancelled``), a running one at its next checkpoint
    (the flag its worker reads; answers ``running``); a finished one is left as it is.
    Returns the status after the request, or None if there is no such plan."""
    now = now or utcnow()
    with engine.begin() as conn:
        if conn.execute(update(T).where(T.c.id == plan_id, T.c.status == "queued")
                        .values(status="cancelled", stage="cancelled", cancel_requested=True, finished_at=now,
                                updated_at=now)).rowcount:
            return "cancelled"
        if conn.execute(update(T).where(T.c.id == plan_id, T.c.status == "running")
                        .values(cancel_requested=True, updated_at=now)).rowcount:
            return "running"
        row = conn.execute(select(T.c.status).where(T.c.id == plan_id)).first()
    return None if row is None else str(row[0])


def mark_enqueued(engine: Engine, plan_ids: list[int], *, now: datetime | None = None) -> None:
    if not plan_ids:
        return
    now = now or utcnow()
    with engine.begin() as conn:
        conn.execute(update(T).where(T.c.id.in_(plan_ids), T.c.status == "queued").values(enqueued_at=now))


__all__ = ["Beat", "beat", "cancel_requested", "claim", "finish", "hand_back", "held_by", "mark_enqueued", "read", "request_cancel"]
