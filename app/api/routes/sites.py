"""``/v1/sites``: create, list, get, update, delete, import and export sites."""

from __future__ import annotations

from typing import Annotated, Any, Literal

from fastapi import APIRouter, Query, Response
from fastapi.responses import JSONResponse
from sqlmodel import col

from app import documents
from app.api.deps import (
    CurrentUser,
    PageDep,
    SessionDep,
    SettingsDep,
    SiteDep,
    SiteWriteDep,
)
from app.api.errors import problem_responses
from app.api.pages import page_of
from app.api.routing import PolicyRoute
from app.models import (
    AttributeInfo,
    ScenarioDocument,
    Site,
    SiteCreate,
    SiteFields,
    SitePublic,
    SitesPage,
    SiteUpdate,
)

router = APIRouter(route_class=PolicyRoute, prefix="/sites", tags=["sites"], responses=problem_responses(401, 422))
ONE = problem_responses(404)
Obstacles = Annotated[Literal["bitmap", "cells"], Query(
    description="How the answer gives the obstacles: `bitmap` (`obstacle_bitmap`, compact) or `cells` (`obstacles`).")]


def _public(site: Site, obstacles: str) -> dict[str, Any]:
    return documents.site_public(site, cells=obstacles == "cells")


@router.post("", name="create", status_code=201, response_model=SitePublic, responses=problem_responses(409, 413))
def create(body: SiteCreate, session: SessionDep, user: CurrentUser, settings: SettingsDep,
           obstacles: Obstacles = "bitmap") -> Any:
    """Create a site from width, height and obstacles (cells or a bitmap), or from a MovingAI `.map` text."""
    site = documents.new_site(body, owner_id=user.key_id, max_grid_side=settings.max_grid_cells_per_side)
    session.add(site)
    session.flush()
    return _public(site, obstacles)


@router.get("", name="list", response_model=SitesPage)
def list_(
    session: SessionDep, user: CurrentUser, page: PageDep,
    name: Annotated[str | None, Query(max_length=200, description="Only sites with this name.")] = None,
) -> Any:
    """The sites the caller may see, oldest first; each with its obstacles' count, not the cells."""
    where = [] if user.is_admin else [col(Site.owner_id) == user.key_id]
    if name is not None:
        where.append(col(Site.name) == name)
    return page_of(session, Site, where, page, SitesPage, columns=tuple(SiteFields.model_fields))


@router.post("/import", name="import", status_code=201, response_model=SitePublic, responses=problem_responses(409, 413))
def import_(body: ScenarioDocument, session: SessionDep, user: CurrentUser, settings: SettingsDep,
            obstacles: Obstacles = "bitmap") -> Any:
    """Create a site with its robots and tasks from one scenario document, in one transaction."""
    data = body.model_dump(exclude_unset=True)
    site = documents.import_scenario(session, data, owner_id=user.key_id, max_grid_side=settings.max_grid_cells_per_side)
    session.flush()
    return _public(site, obstacles)


@router.get("/{site_id}", name="get", response_model=SitePublic, responses=ONE)
def get(site: SiteDep, obstacles: Obstacles = "bitmap") -> Any:
    """The site with its obstacles (a bitmap, or with `?obstacles=cells` the cells)."""
    return _public(site, obstacles)


@router.patch("/{site_id}", name="update", response_model=SitePublic, responses=problem_responses(404, 409, 413))
def update(site: SiteWriteDep, body: SiteUpdate, session: SessionDep, settings: SettingsDep,
           obstacles: Obstacles = "bitmap") -> Any:
    """Change a site; its robots and tasks must still fit (else 409 naming them)."""
    documents.update_site(session, site, body, max_grid_side=settings.max_grid_cells_per_side)
    session.flush()
    return _public(site, obstacles)


@router.delete("/{site_id}", name="delete", status_code=204, responses=ONE)
def delete(site: SiteWriteDep, session: SessionDep) -> Response:
    """Delete a site with its robots and tasks."""
    documents.delete_site(session, site)
    session.flush()
    return Response(status_code=204)


@router.get("/{site_id}/export", name="export", response_model=ScenarioDocument, responses=ONE)
def export(site: SiteDep, session: SessionDep) -> Any:
    """The site with its robots and tasks as one scenario document (the input of `sites-import`);
    a site with many obstacles gives them as `map` text."""
    return JSONResponse(documents.export_document(session, site))


@router.get("/{site_id}/attributes", name="attributes", response_model=list[AttributeInfo], responses=ONE)
def attributes(site: SiteDep) -> Any:
    """The attributes robots' capabilities and tasks' requirements may name on this site: the
    defaults overlaid with the site's own declarations (`declared: true`), each described by its
    kind: a number's unit and physical range, an ordinal's levels, a closed set's values, a hint
    in words and the controls a form uses (`form`). A requirement on an attribute not listed here
    is left to the LLM stage."""
    declared = set(site.attributes or {})
    return [AttributeInfo.of(name, spec, declared=name in declared) for name, spec in documents.vocabulary(site).attributes.items()]
