"""``/v1/dashboard``: what the dashboard's pages need beyond the resources themselves.

* ``GET /v1/dashboard/choices`` — the closed sets a form offers (voting methods, planners,
  schedules, statuses), read from the engine and the models, so no client keeps a copy of them.
* ``GET /v1/dashboard/sites`` — a page of the caller's sites as summaries: grid, number of
  obstacles, robots and tasks, the latest plan and the owner's key name (five queries per
  page, whatever its length; never the obstacle cells).
"""

from __future__ import annotations

from typing import Any, get_args

from fastapi import APIRouter
from pydantic import BaseModel, Field
from sqlalchemy import func, select
from sqlmodel import col

from app.api.deps import CurrentUser, PageDep, SessionDep
from app.api.errors import problem_responses
from app.api.routing import PolicyRoute
from app.engine.assignment import DECISIONS
from app.engine.pipeline import PlanOptions
from app.engine.profiles import RobotSpec, TaskStatus
from app.engine.schedule.rounds import PLANNERS
from app.models import ApiKey, Plan, PlanStatus, Robot, Site, Task, UTCDatetime

router = APIRouter(route_class=PolicyRoute, prefix="/dashboard", tags=["dashboard"], responses=problem_responses(401, 422))


class Choice(BaseModel):
    value: str
    label: str


class Choices(BaseModel):
    """The closed sets of the API's inputs and outputs, in the order forms offer them."""

    methods: list[Choice] = Field(description="`options.method` of a plan: the hybrid, the optimum, the six voting methods.")
    voting_methods: list[str] = Field(description="The methods whose votes a plan result shows (`votes.rounds[k].methods`).")
    planners: list[Choice] = Field(description="`options.planner` of a plan.")
    schedules: list[Choice] = Field(description="`options.schedule` of a plan: continuous (the default) or rounds.")
    robot_statuses: list[str]
    task_statuses: list[str]
    plan_statuses: list[str]


SCHEDULE_LABELS = {"continuous": "Continuous: each robot on its own timeline", "rounds": "Rounds (the paper's)"}


def _label(value: str) -> str:
    return value.replace("_", " ").capitalize()


@router.get("/choices", name="choices", response_model=Choices)
async def choices(_: CurrentUser) -> Any:
    """The voting methods, planners and statuses the API accepts and answers."""
    voting = [m for m in DECISIONS if m not in ("hybrid", "optimal")]
    return Choices(methods=[Choice(value=m, label=_label(m)) for m in DECISIONS], voting_methods=voting,
                   planners=[Choice(value=p, label=p.upper()) for p in PLANNERS],
                   schedules=[Choice(value=v, label=SCHEDULE_LABELS[v]) for v in get_args(
                       PlanOptions.model_fields["schedule"].annotation)],
                   robot_statuses=list(get_args(RobotSpec.model_fields["status"].annotation)),
                   task_statuses=list(get_args(TaskStatus)), plan_statuses=list(get_args(PlanStatus)))


class PlanBrief(BaseModel):
    id: int
    status: PlanStatus
    created_at: UTCDatetime
    finished_at: UTCDatetime | None


class SiteSummary(BaseModel):
    id: int
    name: str
    width: int
    height: int
    obstacles: int = Field(description="Number of obstacle cells.")
    robots: int
    tasks: int
    revision: int
    updated_at: UTCDatetime
    owner: str | None = Field(description="Name of the key that created the site (null: none, or deleted).")
    last_plan: PlanBrief | None = Field(description="The site's latest plan (highest id).")


class SiteSummariesPage(BaseModel):
    data: list[SiteSummary]
    total: int
    limit: int
    offset: int


def _counts(session: Any, model: Any, ids: list[int]) -> dict[int, int]:
    rows = session.connection().execute(
        select(model.site_id, func.count()).where(model.site_id.in_(ids)).group_by(model.site_id))
    return {int(site_id): int(n) for site_id, n in rows}


@router.get("/sites", name="sites", response_model=SiteSummariesPage)
def sites(session: SessionDep, user: CurrentUser, page: PageDep) -> Any:
    """The sites the caller may see (admins: all; managers: their own), oldest first, as summaries."""
    where = [] if user.is_admin else [col(Site.owner_id) == user.key_id]
    conn = session.connection()
    total = conn.execute(select(func.count()).select_from(Site).where(*where)).scalar_one()
    rows = conn.execute(select(col(Site.id), col(Site.name), col(Site.width), col(Site.height), col(Site.obstacle_count),
                               col(Site.revision), col(Site.updated_at), col(Site.owner_id)).where(*where).order_by(col(Site.id))
                        .offset(page.offset).limit(page.limit)).all()
    ids = [int(r.id) for r in rows]
    robots, tasks = _counts(session, Robot, ids), _counts(session, Task, ids)
    latest = select(func.max(Plan.id)).where(col(Plan.site_id).in_(ids)).group_by(col(Plan.site_id)).scalar_subquery()
    plans = {int(p.site_id): PlanBrief(id=p.id, status=p.status, created_at=p.created_at, finished_at=p.finished_at)
             for p in conn.execute(select(col(Plan.id), col(Plan.site_id), col(Plan.status), col(Plan.created_at),
                                          col(Plan.finished_at)).where(col(Plan.id).in_(latest)))} if ids else {}
    owner_ids = {r.owner_id for r in rows if r.owner_id is not None}
    owners = {i: n for i, n in conn.execute(select(col(ApiKey.id), col(ApiKey.name)).where(col(ApiKey.id).in_(owner_ids)))
              if i is not None} \
        if owner_ids else {}
    data = [SiteSummary(id=r.id, name=r.name, width=r.width, height=r.height, obstacles=r.obstacle_count,
                        robots=robots.get(r.id, 0), tasks=tasks.get(r.id, 0), revision=r.revision,
                        updated_at=r.updated_at, owner=owners.get(r.owner_id), last_plan=plans.get(r.id))
            for r in rows]
    return SiteSummariesPage(data=data, total=total, limit=page.limit, offset=page.offset)
