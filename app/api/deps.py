"""Dependencies of the routes: the settings, the caller, the site, a database session, a page.

Every route meets its caller the same way: :func:`get_head` runs the one head query
(:mod:`app.api.auth`: the key by its hash, joined with the path's site) once per
request; ``CurrentUser`` is the caller of a live key (else 401), ``SiteHeadDep`` the
path's site *as the caller may see it* (a manager sees only the sites it created,
so another manager's site answers 404 exactly like a missing one), ``SiteDep`` that
site's row, and ``SiteWriteDep`` the row locked for the request's change
(:func:`app.documents.lock_site`: writes to one site are serialised, so the site's
rules hold under concurrent requests).

``SessionDep`` is one session per request, committed only after the answer has been
made (and only for methods that may change something): a request that fails in any
way, a 500 included, changes nothing.
"""

from __future__ import annotations

import asyncio
import weakref
from collections.abc import AsyncIterator
from contextlib import asynccontextmanager
from dataclasses import dataclass
from typing import Annotated, Protocol

from fastapi import Depends, Path, Query, Request
from sqlmodel import Session
from starlette.concurrency import run_in_threadpool

from app import documents
from app.api.auth import ANONYMOUS, Head, Principal, SiteHead
from app.api.errors import ProblemError, not_found
from app.config import Settings
from app.models import Robot, Site, Task

__all__ = ["ANONYMOUS", "Principal", "SiteHead"]

MAX_ID = 2_147_483_647  # 32-bit INTEGER primary keys (PostgreSQL)
SiteId = Annotated[int, Path(ge=1, le=MAX_ID, description="Id of the site.")]
RobotId = Annotated[int, Path(ge=1, le=MAX_ID, description="Id of the robot.")]
TaskId = Annotated[int, Path(ge=1, le=MAX_ID, description="Id of the task.")]
KeyId = Annotated[int, Path(ge=1, le=MAX_ID, description="Id of the API key.")]
SAFE_METHODS = frozenset({"GET", "HEAD", "OPTIONS"})

UNAUTHORIZED_HEADERS = {"WWW-Authenticate": "Bearer"}


async def get_settings(request: Request) -> Settings:
    return request.app.state.settings


SettingsDep = Annotated[Settings, Depends(get_settings)]


# --------------------------------------------------------------------------- sessions


@asynccontextmanager
async def request_slot(request: Request) -> AsyncIterator[None]:
    """One of the process's ``HVBTA_DB_POOL_SIZE`` request slots, held while a request uses the database.

    A request holds at most one pooled connection from its first query to its end,
    across several trips through the thread pool. Letting no more requests hold a
    session than there are connections means a thread never waits for a connection
    held by a request that is itself waiting for a thread (a deadlock under load).
    """
    loop = asyncio.get_running_loop()
    table: weakref.WeakKeyDictionary = request.app.state.db_slots
    if loop not in table:
        table[loop] = asyncio.Semaphore(request.app.state.settings.db_pool_size)
    async with table[loop]:
        yield


async def get_db(request: Request) -> AsyncIterator[Session]:
    """A session for the request; committed after the answer is made (a function-scoped
    dependency ends after the response model's serialisation, before anything is sent),
    only for methods that may write; anything raised rolls it back."""
    async with request_slot(request):
        with Session(request.app.state.engine, expire_on_commit=False) as session:
            yield session
            if request.method not in SAFE_METHODS and session.in_transaction():
                await run_in_threadpool(session.commit)


SessionDep = Annotated[Session, Depends(get_db, scope="function")]


# --------------------------------------------------------------------------- the caller


def _path_site_id(request: Request) -> int | None:
    raw = request.path_params.get("site_id")
    if isinstance(raw, str) and raw.isdigit() and raw.isascii() and len(raw) <= 10 and 1 <= int(raw) <= MAX_ID:
        return int(raw)
    return None


HEAD_SCOPE_KEY = "hvbta.head"
"""Where the request's :class:`Head` is kept in its ASGI scope once read, with the site id it was read for."""


async def get_head(request: Request) -> Head:
    """The head query of this request (run once; every dependency below shares it, also those that
    call it directly rather than depend on it). The bearer scheme is declared in the OpenAPI
    document (:mod:`app.api.openapi`)."""
    return await head_for(request, _path_site_id(request))


async def head_for(request: Request, site_id: int | None) -> Head:
    """The caller of ``request`` and site ``site_id``: read once per request (kept in its scope, so the
    answer cache in front of the routes and the routes' dependencies share one query). A request
    without a bearer key, or with an unknown or revoked one, is refused (401)."""
    kept: tuple[int | None, Head] | None = request.scope.get(HEAD_SCOPE_KEY)
    if kept is not None and kept[0] == site_id:
        return kept[1]
    head = await _read_head(request, site_id)
    request.scope[HEAD_SCOPE_KEY] = (site_id, head)
    return head


async def _read_head(request: Request, site_id: int | None) -> Head:
    token = None
    if request.app.state.settings.auth != "off":
        scheme, _, token = (request.headers.get("authorization") or "").partition(" ")
        token = token.strip()
        if scheme.lower() != "bearer" or not token:
            raise ProblemError(401, "send an API key as 'Authorization: Bearer <key>'", headers=UNAUTHORIZED_HEADERS)
    head = await request.app.state.head_reader.read(token, site_id)
    if head.principal is None:
        raise ProblemError(401, "the API key is unknown or revoked", headers=UNAUTHORIZED_HEADERS)
    return head


HeadDep = Annotated[Head, Depends(get_head)]


async def get_current_user(head: HeadDep) -> Principal:
    assert head.principal is not None
    return head.principal


CurrentUser = Annotated[Principal, Depends(get_current_user)]


async def get_admin(user: CurrentUser) -> Principal:
    if not user.is_admin:
        raise ProblemError(403, "this needs an admin key")
    return user


AdminUser = Annotated[Principal, Depends(get_admin)]


class _Owned(Protocol):
    @property
    def owner_id(self) -> int | None: ...


def visible(site: _Owned | None, user: Principal) -> bool:
    """Tenancy rule: admins see every site, managers the sites they created."""
    return site is not None and (user.is_admin or site.owner_id == user.key_id)


# --------------------------------------------------------------------------- the site


def visible_site(head: Head, site_id: int) -> SiteHead | None:
    """Site ``site_id`` of the head query as its caller may see it, or None (no such site, or another
    manager's): the one tenancy rule of every site route, and of the answers kept for them."""
    site = head.site
    if site is None or site.id != site_id or head.principal is None or not visible(site, head.principal):
        return None
    return site


async def get_site_head(site_id: SiteId, request: Request) -> SiteHead:
    """The path's site as the caller may see it. It calls :func:`get_head` itself instead of depending
    on it: one dependency fewer to resolve costs every site request less than the query itself."""
    site = visible_site(await get_head(request), site_id)
    if site is None:
        raise not_found(f"site {site_id}")
    return site


SiteHeadDep = Annotated[SiteHead, Depends(get_site_head)]


def get_site(site: SiteHeadDep, session: SessionDep) -> Site:
    row = session.get(Site, site.id)
    if row is None:  # deleted since the head query
        raise not_found(f"site {site.id}")
    return row


def get_site_for_update(site: SiteHeadDep, session: SessionDep) -> Site:
    row = documents.lock_site(session, site.id)
    if row is None:
        raise not_found(f"site {site.id}")
    return row


SiteDep = Annotated[Site, Depends(get_site)]
SiteWriteDep = Annotated[Site, Depends(get_site_for_update)]


def get_robot(robot_id: RobotId, site: SiteHeadDep, session: SessionDep) -> Robot:
    robot = session.get(Robot, robot_id)
    if robot is None or robot.site_id != site.id:
        raise not_found(f"robot {robot_id} of site {site.id}")
    return robot


def get_task(task_id: TaskId, site: SiteHeadDep, session: SessionDep) -> Task:
    task = session.get(Task, task_id)
    if task is None or task.site_id != site.id:
        raise not_found(f"task {task_id} of site {site.id}")
    return task


RobotDep = Annotated[Robot, Depends(get_robot)]
TaskDep = Annotated[Task, Depends(get_task)]


# --------------------------------------------------------------------------- pages


@dataclass(frozen=True)
class Page:
    limit: int
    offset: int


async def get_page(
    request: Request,
    limit: Annotated[int, Query(ge=1, description="Items per page (at most HVBTA_PAGE_SIZE_MAX).")] = 50,
    offset: Annotated[int, Query(ge=0, le=MAX_ID, description="Items to skip.")] = 0,
) -> Page:
    settings = request.app.state.settings
    if limit > settings.page_size_max:
        raise ProblemError(422, f"query.limit: at most {settings.page_size_max}",
                           errors=[{"field": "query.limit", "message": f"must be at most {settings.page_size_max}"}])
    return Page(limit=limit, offset=offset)


PageDep = Annotated[Page, Depends(get_page)]

