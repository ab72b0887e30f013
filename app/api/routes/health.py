"""``/v1/health``: is the API up and its database reachable (no key needed)."""

from __future__ import annotations

from typing import Any

from fastapi import APIRouter
from sqlalchemy import text

from app import app_version
from app.api.deps import SessionDep, SettingsDep
from app.api.errors import ProblemError, problem_responses
from app.api.routing import PolicyRoute
from app.models import Health

router = APIRouter(route_class=PolicyRoute, tags=["health"])


@router.get("/health", name="get", response_model=Health, responses=problem_responses(503))
def get(session: SessionDep, settings: SettingsDep) -> Any:
    """Up, database reachable, the version, and whether the other routes need a key (`auth`)."""
    try:
        session.exec(text("SELECT 1"))  # type: ignore[call-overload]
    except Exception as exc:  # noqa: BLE001 - any database failure means unhealthy
        raise ProblemError(503, f"the database is unreachable: {type(exc).__name__}") from None
    return Health(status="ok", database="ok", version=app_version(), auth=settings.auth)
