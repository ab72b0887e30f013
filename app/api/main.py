"""The app factory: :func:`create_app` builds the whole API from one Settings object.

Everything under ``/v1`` (routers in :mod:`app.api.routes`), errors as
problem+json, the body limit and idempotency middleware, operation ids
``f"{tag}-{name}"`` (``sites-create``, ``robots-list``…), and the dashboard's static
files at ``/``. Later issues add their routers (plans) to :data:`ROUTERS`; the
engine lives in ``app.state.engine``, the settings in ``app.state.settings``.
"""

from __future__ import annotations

import gc
import logging
import weakref
from collections.abc import AsyncIterator
from contextlib import asynccontextmanager
from typing import Any

from fastapi import FastAPI
from fastapi.middleware.cors import CORSMiddleware
from fastapi.routing import APIRoute
from fastapi.staticfiles import StaticFiles
from sqlalchemy import Engine

from app.api import errors
from app.api import openapi as openapi_document
from app.api.cache import PageCache
from app.api.fastread import FastPages, HeadReader, KeyCache
from app.api.middleware import BodySizeLimit, Idempotency
from app.api.routes import dashboard, health, keys, plans, robots, sites, tasks, viewer
from app.config import Settings, get_settings
from app.db import engine_from_settings

API_PREFIX = "/v1"
ROUTERS = (health.router, sites.router, robots.router, tasks.router, plans.router, keys.router, dashboard.router, viewer.router)
"""Included under ``/v1`` in this order; a new resource adds its router here (before the
static files, which are mounted last at ``/`` and would shadow a router added later)."""
log = logging.getLogger("hvbta.api")


def operation_id(route: APIRoute) -> str:
    """``sites-create``: the route's first tag and its name."""
    return f"{route.tags[0]}-{route.name}"


@asynccontextmanager
async def lifespan(app: FastAPI) -> AsyncIterator[None]:
    yield
    await app.state.head_reader.close()


def create_app(settings: Settings | None = None, *, engine: Engine | None = None) -> FastAPI:
    """The API for ``settings`` (default: the environment's), on ``engine`` or a new one."""
    settings = settings or get_settings()
    app = FastAPI(
        lifespan=lifespan,
        title="HVBTA",
        summary="Hybrid Voting-Based Task Assignment for robotic modular construction.",
        version=health._version(),
        generate_unique_id_function=operation_id,
        openapi_url=f"{API_PREFIX}/openapi.json",
        docs_url=f"{API_PREFIX}/docs",
        redoc_url=None,
    )
    app.state.settings = settings
    app.state.engine = engine if engine is not None else engine_from_settings(settings)
    app.state.db_slots = weakref.WeakKeyDictionary()
    app.state.page_cache = PageCache(settings.page_cache_bytes)
    app.state.key_cache = KeyCache()
    app.state.head_reader = HeadReader(app.state.engine)
    errors.install(app)
    for router in ROUTERS:
        app.include_router(router, prefix=API_PREFIX)

    def openapi() -> dict[str, Any]:
        if app.openapi_schema is None:
            app.openapi_schema = openapi_document.finish(FastAPI.openapi(app))
        return app.openapi_schema

    app.openapi = openapi  # type: ignore[method-assign]
    app.add_middleware(FastPages)  # innermost: inside CORS, the body limit and idempotency
    app.add_middleware(Idempotency)
    app.add_middleware(BodySizeLimit, max_bytes=settings.max_body_bytes)
    if settings.cors_origins:
        app.add_middleware(CORSMiddleware, allow_origins=settings.cors_origins, allow_methods=["*"],
                           allow_headers=["*"], expose_headers=["Idempotent-Replayed"])
    if settings.auth == "off":
        log.warning("!!! HVBTA_AUTH=off: every request is treated as an admin; API keys are NOT checked. "
                    "Use this for local demos only. !!!")
    if settings.static_dir.is_dir():
        app.mount("/", StaticFiles(directory=settings.static_dir, html=True), name="static")
    return app


def app_from_environment() -> FastAPI:
    """Factory for ``uvicorn --factory app.api.main:app_from_environment`` (several workers)."""
    from app.logs import configure_logging

    settings = get_settings()
    configure_logging(settings)
    app = create_app(settings)
    # The ~200,000 objects of the imports and the app live as long as the process: move
    # them out of the collector's sight, or each full collection stops the loop for
    # ~150 ms on this machine (a p99 of its own under load). Not in create_app: tests
    # make many apps in one process and drop them.
    gc.collect()
    gc.freeze()
    return app
