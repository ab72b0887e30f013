"""``/v1/sites/{site_id}/plans`` and ``/v1/plans/{plan_id}``: plans as durable background jobs.

A request makes a ``queued`` plan row (snapshot and validated options, see
:mod:`app.jobs.submit`) and puts its id on the queue; a worker runs it
(:mod:`app.jobs.job`). Tenancy: a plan is visible to whoever may see its site
(another manager's plan answers 404 like a missing one).
"""

from __future__ import annotations

import asyncio
import json
from collections import OrderedDict
from collections.abc import AsyncIterator
from typing import Annotated, Any

from fastapi import APIRouter, Depends, Path, Query, Request, Response
from fastapi.responses import HTMLResponse, JSONResponse, StreamingResponse
from sqlalchemy import Engine, func, select
from sqlmodel import Session
from starlette.concurrency import run_in_threadpool

from app.api.deps import (
    MAX_ID,
    CurrentUser,
    PageDep,
    Principal,
    SessionDep,
    SettingsDep,
    SiteDep,
    visible,
)
from app.api.errors import ProblemError, not_found, problem_responses
from app.api.routing import PolicyRoute
from app.config import Settings
from app.db import row_id, table_of
from app.jobs import lease, submit
from app.models import (
    PLAN_FINAL_STATES,
    ApiKey,
    Plan,
    PlanCellsPage,
    PlanCreate,
    PlanPublic,
    PlansPage,
    PlanStatus,
    PlanSummary,
    ScenarioDocument,
    Site,
)

router = APIRouter(route_class=PolicyRoute, tags=["plans"], responses=problem_responses(401, 404, 422))
PlanId = Annotated[int, Path(ge=1, le=MAX_ID, description="Id of the plan.")]
SUMMARY_FIELDS = tuple(PlanSummary.model_fields)
T = table_of(Plan)
KEEPALIVE_S = 15.0
SSE_EVENT = {
    "type": "object",
    "description": "One Server-Sent Event: `plan` (data: the plan without its result, as in lists), `gone` (the plan "
                   "was deleted with its site) or `revoked` (the stream's key was revoked); a first block sets `retry`.",
    "properties": {
        "event": {"type": "string", "enum": ["plan", "gone", "revoked"]},
        "data": {"type": "string", "contentMediaType": "application/json"},
        "id": {"type": "string"},
        "retry": {"type": "integer"},
    },
}


def plan_url(plan_id: int) -> str:
    return f"/v1/plans/{plan_id}"


def get_plan(plan_id: PlanId, session: SessionDep, user: CurrentUser) -> Plan:
    plan = session.get(Plan, plan_id)
    if plan is None or not visible(session.get(Site, plan.site_id), user):
        raise not_found(f"plan {plan_id}")
    return plan


PlanDep = Annotated[Plan, Depends(get_plan)]


@router.post("/sites/{site_id}/plans", name="create", status_code=202, response_model=PlanPublic,
             responses=problem_responses(409, 413))
def create(site: SiteDep, body: PlanCreate, session: SessionDep, user: CurrentUser, settings: SettingsDep,
           request: Request, response: Response) -> Any:
    """Request a plan of the site as it is now (or, with `replan`, from a step of a previous plan).

    Answers 202 with `Location: /v1/plans/{id}`; follow it, or its `/events`, until the
    status is `succeeded`, `failed` or `cancelled`.
    """
    try:
        plan = submit.new_plan(session, site, user.key_id, body, settings)
    except submit.SnapshotConflict as exc:
        raise ProblemError(409, str(exc)) from None
    session.flush()
    answer = PlanPublic.model_validate(plan, from_attributes=True)  # made before the commit: a failure changes nothing
    session.commit()  # a plan is queued only once it is committed (a worker reads its row)
    submit.enqueue_plan(request.app.state, settings, row_id(plan))
    response.headers["Location"] = plan_url(row_id(plan))
    return answer


@router.get("/sites/{site_id}/plans", name="list", response_model=PlansPage)
def list_(site: SiteDep, session: SessionDep, page: PageDep,
          status: Annotated[PlanStatus | None, Query(description="Only plans with this status.")] = None) -> Any:
    """The site's plans, oldest first, without their results."""
    where = [T.c.site_id == site.id] + ([T.c.status == status] if status is not None else [])
    total = func.count().over().label("_total")
    stmt = (select(*[T.c[name] for name in SUMMARY_FIELDS], total).where(*where).order_by(T.c.id)
            .offset(page.offset).limit(page.limit))
    rows = session.connection().execute(stmt).mappings().all()
    count = rows[0]["_total"] if rows else session.connection().execute(
        select(func.count()).select_from(T).where(*where)).scalar_one()
    return PlansPage.model_validate({"data": [{k: r[k] for k in SUMMARY_FIELDS} for r in rows], "total": count,
                                     "limit": page.limit, "offset": page.offset})


CELLS_INLINE = 2000
"""A plan of at most this many robot × task pairs has its per-cell explanations in ``plans-get`` by
default; a larger one leaves them out (``suitability.cells_omitted``) unless ``?cells=true``."""


def _pairs(result: dict[str, Any] | None) -> int:
    suitability = (result or {}).get("suitability") or {}
    return len(suitability.get("robots", [])) * len(suitability.get("tasks", []))


@router.get("/plans/{plan_id}", name="get", response_model=PlanPublic)
def get(plan: PlanDep, cells: Annotated[bool | None, Query(
        description=f"Include the per-cell explanations of the suitability matrix (default: only for plans of at "
                    f"most {CELLS_INLINE} robot × task pairs; all of them are paged at `/v1/plans/{{id}}/cells`).")] = None,
        ) -> Any:
    """Status, progress, seconds per stage, attempts; the error (a problem document) when it
    failed; the plan result document when it succeeded."""
    answer = {name: getattr(plan, name) for name in PlanPublic.model_fields}
    result = plan.result
    if result and (result.get("suitability") or {}).get("cells") is not None and not (
            cells if cells is not None else _pairs(result) <= CELLS_INLINE):
        answer["result"] = result | {"suitability": result["suitability"] | {"cells": None, "cells_omitted": True}}
    return answer


@router.get("/plans/{plan_id}/cells", name="cells", response_model=PlanCellsPage, responses=problem_responses(409))
def cells_(plan: PlanDep, page: PageDep) -> Any:
    """The per-cell explanations of the plan's suitability matrix, a page at a time: one item per
    robot and task (robot by robot, tasks in the matrix's order). A plan without them is 409."""
    suitability = (plan.result or {}).get("suitability") or {}
    matrix = suitability.get("cells")
    if matrix is None:
        raise ProblemError(409, f"plan {plan.id} has no per-cell explanations (not finished, or explain_cells was off)")
    robots, tasks = suitability["robots"], suitability["tasks"]
    total = len(robots) * len(tasks)
    data = [{"robot": robots[k // len(tasks)], "task": tasks[k % len(tasks)], **(matrix[k // len(tasks)][k % len(tasks)] or {})}
            for k in range(page.offset, min(total, page.offset + page.limit))]
    return {"data": data, "total": total, "limit": page.limit, "offset": page.offset}


@router.get("/plans/{plan_id}/snapshot", name="snapshot", response_model=ScenarioDocument)
def snapshot(plan: PlanDep) -> Any:
    """The scenario document the plan is computed from (taken when it was requested)."""
    return JSONResponse(plan.snapshot)


REPLAYS_KEPT = 16
"""Replay pages kept per API process (about 1 MB each); a succeeded plan never changes."""


@router.get("/plans/{plan_id}/replay.html", name="replay", response_class=HTMLResponse,
            responses={200: {"content": {"text/html": {}}, "description": "The replay page."}, **problem_responses(409)})
def replay(plan: PlanDep, request: Request) -> Any:
    """A self-contained, animated HTML replay of a succeeded plan: the site, the robots moving
    along their paths and the tasks, drawn by the viewer. It opens offline and embeds in the
    dashboard. Other plans answer 409."""
    from app.viewer.replay import replay_html
    from app.viewer.scene import SceneError

    if plan.status != "succeeded" or plan.result is None:
        raise ProblemError(409, f"plan {plan.id} is {plan.status}: only a succeeded plan has a replay")
    cache: OrderedDict[tuple[int, str], str] = request.app.state.__dict__.setdefault("replays", OrderedDict())
    key = (row_id(plan), str(plan.created_at))  # SQLite may give a deleted plan's id to a new one
    html = cache.get(key)
    if html is None:
        try:
            html = replay_html(plan.snapshot, plan.result, plan=f"plan #{plan.id}" + (
                f", re-plan of #{plan.replan_of} at step {plan.replan_at}" if plan.replan_of else ""))
        except SceneError as exc:
            raise ProblemError(500, f"plan {plan.id}: its stored documents cannot be drawn", errors=exc.errors) from None
        cache[key] = html
        while len(cache) > REPLAYS_KEPT:
            cache.popitem(last=False)
    cache.move_to_end(key)
    return HTMLResponse(html, headers={"Cache-Control": "private, max-age=86400"})


@router.post("/plans/{plan_id}/cancel", name="cancel", response_model=PlanPublic,
             responses={202: {"model": PlanPublic, "description": "Cancellation requested (the plan is running)"},
                        **problem_responses(409)})
def cancel(plan: PlanDep, session: SessionDep, request: Request, response: Response) -> Any:
    """Cancel a plan: a queued one at once (200, `cancelled`), a running one at its next
    checkpoint (202, `cancel_requested`; follow the plan). A finished plan cannot be cancelled
    (409); cancelling a cancelled plan again is 200."""
    plan_id = row_id(plan)
    session.rollback()  # end the read transaction: the change is made in its own
    status = lease.request_cancel(request.app.state.engine, plan_id)
    if status in ("succeeded", "failed"):
        raise ProblemError(409, f"plan {plan_id} already {status}: there is nothing to cancel")
    session.refresh(plan)
    response.status_code = 202 if status == "running" else 200
    return plan


# --------------------------------------------------------------------------- events


REVOKED = "revoked"


def _summary(engine: Engine, plan_id: int, user: Principal | None = None) -> dict[str, Any] | str | None:
    """The plan's summary as ``user`` may see it; None if there is none such; :data:`REVOKED` if
    ``user``'s key has been revoked since (a stream checks the key on every poll)."""
    with Session(engine) as session:
        if user is not None and user.key_id is not None:
            key = session.get(ApiKey, user.key_id)
            if key is None or key.revoked_at is not None:
                return REVOKED
        plan = session.get(Plan, plan_id)
        if plan is None or (user is not None and not visible(session.get(Site, plan.site_id), user)):
            return None
        return PlanSummary.model_validate(plan, from_attributes=True).model_dump(mode="json")


def _event(name: str, data: dict[str, Any], event_id: str | None = None) -> bytes:
    head = f"id: {event_id}\n" if event_id else ""
    return f"{head}event: {name}\ndata: {json.dumps(data, separators=(',', ':'))}\n\n".encode()


async def _stream(request: Request, engine: Engine, settings: Settings, plan_id: int,
                  first: dict[str, Any], user: Principal) -> AsyncIterator[bytes]:
    yield b"retry: 2000\n\n"
    last = first
    seq = 1
    yield _event("plan", first, str(seq))
    idle = 0.0
    while last["status"] not in PLAN_FINAL_STATES:
        await asyncio.sleep(settings.events_poll_seconds)
        if await request.is_disconnected():
            return
        current = await run_in_threadpool(_summary, engine, plan_id, user)
        if current == REVOKED:
            yield _event("revoked", {"id": plan_id, "detail": "the API key of this stream was revoked"})
            return
        if current is None:  # deleted with its site
            yield _event("gone", {"id": plan_id, "detail": f"plan {plan_id} was deleted"})
            return
        assert isinstance(current, dict)
        if current != last:
            seq += 1
            last = current
            idle = 0.0
            yield _event("plan", current, str(seq))
            if current["status"] in PLAN_FINAL_STATES:
                return
        else:
            idle += settings.events_poll_seconds
            if idle >= KEEPALIVE_S:
                idle = 0.0
                yield b": keep-alive\n\n"


@router.get("/plans/{plan_id}/events", name="events", response_class=StreamingResponse,
            responses={200: {"content": {"text/event-stream": {"schema": SSE_EVENT}},
                             "description": "Server-Sent Events: `event: plan` with the plan (no result) on "
                                            "every change, ending after the final status"}})
async def events(plan_id: PlanId, request: Request, user: CurrentUser) -> StreamingResponse:
    """Follow a plan: one `plan` event now and one per change of status or progress; the stream
    ends after the event with the final status (`succeeded`, `failed`, `cancelled`)."""
    engine = request.app.state.engine
    first = await run_in_threadpool(_summary, engine, plan_id, user)
    if not isinstance(first, dict):  # None, or revoked between the key check and now
        raise not_found(f"plan {plan_id}")
    return StreamingResponse(_stream(request, engine, request.app.state.settings, plan_id, first, user),
                             media_type="text/event-stream",
                             headers={"Cache-Control": "no-cache", "X-Accel-Buffering": "no"})
