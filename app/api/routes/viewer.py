"""``/v1/viewer``: the link that opens the 3D viewer signed in as the caller.

``POST /v1/viewer/token`` answers the viewer's URL with a short-lived token
(:mod:`app.viewer.tokens`) for the caller's key: the viewer then shows that browser the
sites the key may see, by the API's tenancy rule. With ``HVBTA_AUTH=off`` there is no
token (the viewer shows every site, as the API does).
"""

from __future__ import annotations

from datetime import UTC, datetime
from typing import Any
from urllib.parse import quote

from fastapi import APIRouter
from pydantic import BaseModel, Field

from app.api.deps import CurrentUser, SessionDep, SettingsDep
from app.api.errors import ProblemError, problem_responses
from app.api.routing import PolicyRoute
from app.models import ApiKey, UTCDatetime
from app.viewer.tokens import TOKEN_SECONDS, mint

router = APIRouter(route_class=PolicyRoute, prefix="/viewer", tags=["viewer"], responses=problem_responses(401, 422))


class ViewerLink(BaseModel):
    url: str | None = Field(description="The viewer's address with the token (null: the viewer's address is not known, "
                                        "e.g. HVBTA_VIEWER_PORT=0 without HVBTA_VIEWER_URL).")
    token: str | None = Field(description="The token (null with HVBTA_AUTH=off).")
    expires_at: UTCDatetime | None = Field(description=f"The link opens the viewer until then ({TOKEN_SECONDS} s).")


@router.post("/token", name="token", response_model=ViewerLink)
def token(session: SessionDep, user: CurrentUser, settings: SettingsDep) -> Any:
    """A link that opens the viewer as the caller (within a few minutes; the tab then stays signed in)."""
    base = settings.effective_viewer_url
    if user.key_id is None:
        return ViewerLink(url=base, token=None, expires_at=None)
    row = session.get(ApiKey, user.key_id)
    if row is None or row.revoked_at is not None:  # revoked between authentication and here
        raise ProblemError(401, "the API key is unknown or revoked")
    value, expires = mint(user.key_id, row.key_hash)
    return ViewerLink(url=f"{base}?token={quote(value)}" if base else None, token=value,
                      expires_at=datetime.fromtimestamp(expires, UTC))
