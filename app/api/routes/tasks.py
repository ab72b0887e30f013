"""``/v1/sites/{site_id}/tasks``: post tasks with their Task Descriptions."""

from __future__ import annotations

from typing import Annotated, Any

from fastapi import APIRouter, Query, Request, Response

from app import documents
from app.api.cache import REVISION_BOUND_RESPONSES, IfNoneMatch
from app.api.deps import PageDep, SessionDep, SiteHeadDep, SiteWriteDep, TaskDep
from app.api.errors import problem_responses
from app.api.pages import site_list_page
from app.api.routing import PolicyRoute
from app.models import (
    Task,
    TaskCreate,
    TaskPublic,
    TasksBulkCreate,
    TasksPage,
    TaskStatus,
    TaskUpdate,
)

router = APIRouter(route_class=PolicyRoute, prefix="/sites/{site_id}/tasks", tags=["tasks"], responses=problem_responses(401, 404, 422))
WRITE = problem_responses(409, 413)


@router.post("", name="create", status_code=201, response_model=TaskPublic, responses=WRITE)
def create(site: SiteWriteDep, body: TaskCreate, session: SessionDep) -> Any:
    """Post a task (name unique on the site, location on a free cell, `depends_on` naming tasks of the site)."""
    (row,) = documents.add_tasks(session, site, [body], bulk=False)
    session.flush()
    return row


@router.post("/bulk", name="bulk-create", status_code=201, response_model=list[TaskPublic], responses=WRITE)
def bulk_create(site: SiteWriteDep, body: TasksBulkCreate, session: SessionDep) -> Any:
    """Post many tasks in one transaction: all or none. They may depend on each other."""
    rows = documents.add_tasks(session, site, body.tasks, bulk=True)
    session.flush()
    return rows


@router.get("", name="list", response_model=TasksPage, responses=REVISION_BOUND_RESPONSES)
async def list_(
    request: Request, site: SiteHeadDep, page: PageDep,
    status: Annotated[TaskStatus | None, Query(description="Only tasks with this status.")] = None,
    type: Annotated[str | None, Query(max_length=200, description="Only tasks of this type.")] = None,
    if_none_match: IfNoneMatch = None,
) -> Any:
    """The site's tasks in the order they were posted."""
    return await site_list_page(request, Task, TasksPage, site, page, status, type, if_none_match)


@router.get("/{task_id}", name="get", response_model=TaskPublic)
def get(task: TaskDep) -> Any:
    return task


@router.patch("/{task_id}", name="update", response_model=TaskPublic, responses=WRITE)
def update(site: SiteWriteDep, task: TaskDep, body: TaskUpdate, session: SessionDep) -> Any:
    """Change a task; renaming it renames it in the others' `depends_on`."""
    documents.update_task(session, site, task, body)
    session.flush()
    return task


@router.delete("/{task_id}", name="delete", status_code=204, responses=problem_responses(409))
def delete(
    site: SiteWriteDep, task: TaskDep, session: SessionDep,
    cascade: Annotated[bool, Query(description="Also delete the tasks that depend on this one.")] = False,
) -> Response:
    """Delete a task. One that others depend on is refused (409) unless `cascade=true`."""
    documents.delete_task(session, site, task, cascade=cascade)
    session.flush()
    return Response(status_code=204)
