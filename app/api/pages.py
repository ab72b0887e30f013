"""Pages of a list: ``{data, total, limit, offset}`` in one query; robot and task pages bound to the site's revision.

Rows are read as plain mappings (no ORM objects) and validated into the public
model in one pydantic call; ``total`` comes from ``count(*) OVER ()`` in the same
query (a second query only for a page past the end). Order: by id, oldest first.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any, TypeVar

from fastapi import Request, Response
from pydantic import BaseModel
from sqlalchemy import ColumnElement, func, select
from sqlmodel import Session, SQLModel
from starlette.concurrency import run_in_threadpool

from app.api.auth import SiteHead
from app.api.cache import revision_bound
from app.api.deps import Page, request_slot
from app.db import table_of

P = TypeVar("P", bound=BaseModel)


def page_of(session: Session, model: type[SQLModel], where: Sequence[ColumnElement[bool]], page: Page,
            page_model: type[P], columns: Sequence[str] | None = None) -> P:
    """A page of ``model``'s rows matching ``where`` (only ``columns``, if given) as ``page_model``."""
    table = table_of(model)
    total = func.count().over().label("_total")
    selected = [table.c[name] for name in columns] if columns else [table]
    stmt = select(*selected, total).where(*where).order_by(table.c.id).offset(page.offset).limit(page.limit)
    rows = session.connection().execute(stmt).mappings().all()
    if rows:
        count = rows[0]["_total"]
    elif page.offset == 0:
        count = 0
    else:
        count = session.connection().execute(select(func.count()).select_from(table).where(*where)).scalar_one()
    data: list[dict[str, Any]] = [{k: v for k, v in row.items() if k != "_total"} for row in rows]
    return page_model.model_validate({"data": data, "total": count, "limit": page.limit, "offset": page.offset})


async def site_list_page(request: Request, model: type[SQLModel], page_model: type[P], site: SiteHead, page: Page,
                         status: str | None, type_: str | None, if_none_match: str | None) -> Response:
    """A page of the site's robots or tasks (``model``), filtered by status and type.

    The answer is bound to the site's revision (:func:`app.api.cache.revision_bound`): it
    carries the revision's ETag, a request that names it is answered ``304``, and the
    answer cache in front of the routes sends it again while the revision holds. The
    page is read in one trip to the thread pool, holding a request slot.
    """
    headers, not_modified = revision_bound(request, site, if_none_match)
    if not_modified:
        return Response(status_code=304, headers=headers)

    def make() -> bytes:
        table = table_of(model)
        where = [table.c.site_id == site.id]
        if status is not None:
            where.append(table.c.status == status)
        if type_ is not None:
            where.append(table.c.type == type_)
        with Session(request.app.state.engine) as session:
            return page_of(session, model, where, page, page_model).model_dump_json().encode()

    async with request_slot(request):
        body = await run_in_threadpool(make)
    return Response(body, media_type="application/json", headers=headers)
