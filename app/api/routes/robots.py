"""``/v1/sites/{site_id}/robots``: register robots with their Capability Profiles."""

from __future__ import annotations

from typing import Annotated, Any

from fastapi import APIRouter, Query, Request, Response

from app import documents
from app.api.cache import REVISION_BOUND_RESPONSES, IfNoneMatch
from app.api.deps import PageDep, RobotDep, SessionDep, SiteHeadDep, SiteWriteDep
from app.api.errors import problem_responses
from app.api.pages import site_list_page
from app.api.routing import PolicyRoute
from app.models import (
    Robot,
    RobotCreate,
    RobotPublic,
    RobotsBulkCreate,
    RobotsPage,
    RobotStatus,
    RobotUpdate,
)

router = APIRouter(route_class=PolicyRoute, prefix="/sites/{site_id}/robots", tags=["robots"], responses=problem_responses(401, 404, 422))
WRITE = problem_responses(409, 413)


@router.post("", name="create", status_code=201, response_model=RobotPublic, responses=WRITE)
def create(site: SiteWriteDep, body: RobotCreate, session: SessionDep) -> Any:
    """Register a robot on the site (name unique on the site, start on a free cell nobody else starts on)."""
    (row,) = documents.add_robots(session, site, [body], bulk=False)
    session.flush()
    return row


@router.post("/bulk", name="bulk-create", status_code=201, response_model=list[RobotPublic], responses=WRITE)
def bulk_create(site: SiteWriteDep, body: RobotsBulkCreate, session: SessionDep) -> Any:
    """Register many robots in one transaction: all or none."""
    rows = documents.add_robots(session, site, body.robots, bulk=True)
    session.flush()
    return rows


@router.get("", name="list", response_model=RobotsPage, responses=REVISION_BOUND_RESPONSES)
async def list_(
    request: Request, site: SiteHeadDep, page: PageDep,
    status: Annotated[RobotStatus | None, Query(description="Only robots with this status.")] = None,
    type: Annotated[str | None, Query(max_length=200, description="Only robots of this type.")] = None,
    if_none_match: IfNoneMatch = None,
) -> Any:
    """The site's robots in the order they were registered."""
    return await site_list_page(request, Robot, RobotsPage, site, page, status, type, if_none_match)


@router.get("/{robot_id}", name="get", response_model=RobotPublic)
def get(robot: RobotDep) -> Any:
    return robot


@router.patch("/{robot_id}", name="update", response_model=RobotPublic, responses=WRITE)
def update(site: SiteWriteDep, robot: RobotDep, body: RobotUpdate, session: SessionDep) -> Any:
    """Change a robot; the result is checked like a new robot."""
    documents.update_robot(session, site, robot, body)
    session.flush()
    return robot


@router.delete("/{robot_id}", name="delete", status_code=204)
def delete(site: SiteWriteDep, robot: RobotDep, session: SessionDep) -> Response:
    documents.delete_robot(session, site, robot)
    session.flush()
    return Response(status_code=204)
