"""The app factory: :func:`create_app` builds the whole API from one Settings object.

Everything under ``/v1`` (routers in :mod:`app.api.routes`), errors as
problem+json, the body limit and idempotency middleware, operation ids
``f"{tag}-{name}"`` (``sites-create``, ``robots-list``…), and the dashboard's static
files at ``/``. A new resource is a module in :mod:`app.api.routes` with a ``router``
(found by :func:`routers`, so nothing else names it); the engine lives
in ``app.state.engine``, the settings in ``app.state.settings``.
"""

from __future__ import annotations

import copy
import gc
import importlib
import logging
import pkgutil
import weakref
from collections.abc import AsyncIterator
from contextlib import asynccontextmanager
from typing import Any

from fastapi import FastAPI
from fastapi.middleware.cors import CORSMiddleware
from fastapi.middleware.gzip import GZipMiddleware
from fastapi.routing import APIRoute, APIRouter
from fastapi.staticfiles import StaticFiles
from sqlalchemy import Engine
from starlette.routing import compile_path

from app import app_version
from app.api import docs, errors, routes
from app.api import openapi as openapi_document
from app.api.auth import HeadReader
from app.api.cache import AnswerCache, Answers
from app.api.methods import AllowedMethods, Dashboard
from app.api.middleware import BodySizeLimit, CatchErrors, Idempotency
from app.config import Settings, get_settings
from app.db import engine_from_settings

API_PREFIX = "/v1"
GZIP_MIN_BYTES = 4096
"""Answers from this size on are gzip-compressed for clients that accept it (never an event stream)."""


def routers() -> tuple[APIRouter, ...]:
    """The ``router`` of every module in :mod:`app.api.routes`, in the modules' name order.

    Included under ``/v1`` before the static files, which are mounted last at ``/``. No request
    matches paths of two modules (each module owns its paths), so the order only decides the
    order of the OpenAPI document's operations.
    """
    found = []
    for info in sorted(pkgutil.iter_modules(routes.__path__), key=lambda m: m.name):
        module = importlib.import_module(f"{routes.__name__}.{info.name}")
        router = getattr(module, "router", None)
        if isinstance(router, APIRouter):
            found.append(router)
    return tuple(found)


ROUTERS = routers()
"""Every resource's router (:func:`routers`)."""
log = logging.getLogger("hvbta.api")


def mount(app: FastAPI, router: APIRouter) -> None:
    """Add ``router``'s routes under :data:`API_PREFIX` to the app's own route list.

    ``include_router`` keeps the router as one lazily matched branch, which costs every
    request a second walk through its routes; here each route is the app's own (a copy
    with the prefixed path), as FastAPI's ``include_router`` did before its lazy branches.
    """
    for route in router.routes:
        if isinstance(route, APIRoute):
            route = copy.copy(route)
            route.path = API_PREFIX + route.path
            route.path_regex, route.path_format, route.param_convertors = compile_path(route.path)
            route.unique_id = route.operation_id = operation_id(route)
        app.router.routes.append(route)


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
        version=app_version(),
        generate_unique_id_function=operation_id,
        openapi_url=f"{API_PREFIX}/openapi.json",
        docs_url=None,
        redoc_url=None,
        swagger_ui_oauth2_redirect_url=None,
    )
    app.state.settings = settings
    app.state.engine = engine if engine is not None else engine_from_settings(settings)
    app.state.db_slots = weakref.WeakKeyDictionary()
    app.state.head_reader = HeadReader(app.state.engine)
    app.state.answers = Answers(settings.page_cache_bytes)
    errors.install(app)
    for router in ROUTERS:
        mount(app, router)
    docs.install(app, API_PREFIX)

    def openapi() -> dict[str, Any]:
        if app.openapi_schema is None:
            app.openapi_schema = openapi_document.finish(FastAPI.openapi(app), page_size_max=settings.page_size_max)
        return app.openapi_schema

    app.openapi = openapi  # type: ignore[method-assign]
    app.add_middleware(CatchErrors)  # innermost: inside CORS, the body limit and idempotency
    app.add_middleware(Idempotency)  # records answers before they are compressed
    app.add_middleware(GZipMiddleware, minimum_size=GZIP_MIN_BYTES)
    app.add_middleware(BodySizeLimit, max_bytes=settings.max_body_bytes)
    app.add_middleware(AllowedMethods)
    app.add_middleware(AnswerCache, answers=app.state.answers)  # answers as sent (gzipped or not), by GET routes
    if settings.cors_origins:
        app.add_middleware(CORSMiddleware, allow_origins=settings.cors_origins, allow_methods=["*"],
                           allow_headers=["*"], expose_headers=["Idempotent-Replayed"])
    if settings.auth == "off":
        log.warning("!!! HVBTA_AUTH=off: every request is treated as an admin; API keys are NOT checked. "
                    "Use this for local demos only. !!!")
    if settings.static_dir.is_dir():
        app.router.routes.append(Dashboard("/", app=StaticFiles(directory=settings.static_dir, html=True), name="static"))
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
