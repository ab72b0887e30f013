"""Submitting a plan: the snapshot, the options with the service's defaults, the row, the queue.

:func:`new_plan` makes the ``Plan`` row of a request (not yet committed):

* **options**: the request's :class:`~app.engine.pipeline.PlanOptions`; fields it does
  not give take ``time_limit_s = HVBTA_PLAN_TIME_LIMIT_SECONDS``,
  ``adjudication_margin = HVBTA_LLM_ADJUDICATION_MARGIN`` and, on a site of more than
  :data:`EXPLAIN_CELLS_MAX` robot-task pairs, ``explain_cells = false`` (a million cell
  explanations make a huge document); the rest the model's defaults;
* **snapshot**: the site as it is now (:func:`app.documents.site_scenario`), read
  between two reads of the site's ``revision`` that agree (every change of the site,
  its robots or tasks raises it in the same transaction), so it is one consistent
  state, recorded with that revision; or, for a re-plan, the document
  :func:`app.engine.replan.replan_scenario` makes from the previous plan;
* the row is ``queued``, ``enqueued_at`` now.

After the commit, :func:`enqueue` puts the id on the queue. If the queue cannot be
reached the plan stays ``queued`` (the row is the truth) and the workers' recovery
sweep enqueues it once it is older than the heartbeat timeout.
"""

from __future__ import annotations

import logging
from typing import Any

from sqlalchemy import select
from sqlmodel import Session, col

from app import documents
from app.config import Settings
from app.db import row_id
from app.documents import Invalid
from app.engine.pipeline import PlanOptions
from app.engine.replan import ReplanError, replan_scenario
from app.jobs.queue import PlanQueue, QueueError, queue_of_app
from app.models import Plan, PlanCreate, Site, utcnow

log = logging.getLogger("hvbta.jobs")
EXPLAIN_CELLS_MAX = 10_000
SNAPSHOT_TRIES = 5


class SnapshotConflict(RuntimeError):
    """The site kept changing while its snapshot was read."""


def plan_options(given: PlanOptions, settings: Settings, pairs: int) -> PlanOptions:
    """``given`` with the service's defaults for the fields it does not set (module docstring)."""
    defaults: dict[str, Any] = {"time_limit_s": settings.plan_time_limit_seconds,
                                "adjudication_margin": settings.llm_adjudication_margin}
    if pairs > EXPLAIN_CELLS_MAX:
        defaults["explain_cells"] = False
    return PlanOptions.model_validate(defaults | given.model_dump(exclude_unset=True))


def snapshot(session: Session, site: Site) -> tuple[dict[str, Any], int]:
    """The site's scenario document and the revision it is at (consistent; see the module docstring)."""
    for _ in range(SNAPSHOT_TRIES):
        session.refresh(site)
        revision = site.revision
        document = documents.site_scenario(session, site).document()
        if session.execute(select(col(Site.revision)).where(col(Site.id) == site.id)).scalar_one() == revision:
            return document, revision
    raise SnapshotConflict(f"site {site.id} changed {SNAPSHOT_TRIES} times while its snapshot was read; retry")


def new_plan(session: Session, site: Site, owner_id: int | None, body: PlanCreate, settings: Settings) -> Plan:
    """The plan row of a request (added to ``session``, not committed).

    Raises :class:`~app.documents.Invalid` (422, fields relative to the body) for a
    re-plan that cannot be made, 409 when the previous plan has not succeeded.
    """
    replan = body.replan
    summary = None
    if replan is None:
        document, revision = snapshot(session, site)
    else:
        previous = session.get(Plan, replan.plan_id)
        if previous is None or previous.site_id != site.id:
            raise Invalid([{"field": "replan.plan_id", "message": f"site {site.id} has no plan {replan.plan_id}"}])
        if previous.status != "succeeded" or previous.result is None:
            raise Invalid([{"field": "replan.plan_id", "message": f"plan {previous.id} has not succeeded "
                            f"(status {previous.status}): only a succeeded plan has paths to start from"}], status=409)
        try:
            made = replan_scenario(previous.snapshot, previous.result, replan.at, replan.changes,
                                   max_grid_side=documents.UNLIMITED)
        except ReplanError as exc:
            raise Invalid([{"field": f"replan.{e['field']}" if e["field"] else "replan", "message": e["message"]}
                           for e in exc.errors]) from None
        document, revision, summary = made.document, previous.site_revision, made.summary
    pairs = len(document["robots"]) * len(document["tasks"])
    options = plan_options(body.options, settings, pairs)
    now = utcnow()
    plan = Plan(site_id=row_id(site), owner_id=owner_id, site_revision=revision, status="queued", stage="queued",
                options=options.model_dump(mode="json"), snapshot=document,
                replan_of=replan.plan_id if replan else None, replan_at=replan.at if replan else None,
                changes=replan.changes.model_dump(mode="json") if replan else None, replan_summary=summary,
                created_at=now, updated_at=now, enqueued_at=now)
    session.add(plan)
    return plan


def enqueue_plan(state: Any, settings: Settings, plan_id: int) -> bool:
    """:func:`enqueue` on the API process's queue (``app.state``), made on first use."""
    try:
        queue = queue_of_app(state, settings)
    except QueueError as exc:
        log.error("plan %s: %s; it stays queued and a worker's recovery sweep will enqueue it", plan_id, exc,
                  extra={"plan_id": plan_id})
        return False
    return enqueue(queue, plan_id)


def enqueue(queue: PlanQueue, plan_id: int) -> bool:
    """Put a committed plan on the queue; False (logged) if the queue is away: a sweep enqueues it later."""
    try:
        queue.submit(plan_id)
    except QueueError as exc:
        log.error("plan %s: %s; it stays queued and a worker's recovery sweep will enqueue it", plan_id, exc,
                  extra={"plan_id": plan_id})
        return False
    return True


__all__ = ["EXPLAIN_CELLS_MAX", "SnapshotConflict", "enqueue", "enqueue_plan", "new_plan", "plan_options", "snapshot"]
