"""``/v1/keys`` (admin only): create, list and revoke API keys; ``/v1/keys/me`` (any key): the caller."""

from __future__ import annotations

from typing import Any

from fastapi import APIRouter, Response

from app.api.deps import AdminUser, CurrentUser, KeyId, PageDep, SessionDep, SettingsDep
from app.api.errors import not_found, problem_responses
from app.api.pages import page_of
from app.api.routing import PolicyRoute
from app.apikeys import create_key, revoke_key
from app.models import (
    ApiKey,
    ApiKeyCreate,
    ApiKeyCreated,
    ApiKeyPublic,
    ApiKeysPage,
    Caller,
)

router = APIRouter(route_class=PolicyRoute, prefix="/keys", tags=["keys"], responses=problem_responses(401, 403, 422))
SECRET = "no-store"
"""``Cache-Control`` of an answer that holds a secret: nobody keeps it (nor the idempotency records,
:class:`app.api.middleware.Idempotency`)."""


@router.post("", name="create", status_code=201, response_model=ApiKeyCreated)
def create(body: ApiKeyCreate, session: SessionDep, _: AdminUser, response: Response) -> Any:
    """Create a key; the response holds the key itself, this once (a retry with the same
    `Idempotency-Key` answers 409 naming the key made, never the key)."""
    row, key = create_key(session, body.name, body.role, commit=False)
    response.headers["Cache-Control"] = SECRET
    return ApiKeyCreated(**ApiKeyPublic.model_validate(row).model_dump(exclude={"revoked"}), key=key)


@router.get("", name="list", response_model=ApiKeysPage)
def list_(session: SessionDep, _: AdminUser, page: PageDep) -> Any:
    """The keys, oldest first (never the keys themselves)."""
    return page_of(session, ApiKey, [], page, ApiKeysPage)


@router.get("/me", name="me", response_model=Caller)
async def me(user: CurrentUser, settings: SettingsDep) -> Any:
    """The caller's own key: id, name and role (any role may ask; with HVBTA_AUTH=off, the
    anonymous admin). Dashboards use it to check a key and show the role."""
    return Caller(key_id=user.key_id, name=user.name, role=user.role, auth=settings.auth)


@router.delete("/{key_id}", name="revoke", status_code=204, responses=problem_responses(404))
def revoke(key_id: KeyId, session: SessionDep, _: AdminUser) -> Response:
    """Revoke a key: it stops working at once; its sites stay."""
    if revoke_key(session, key_id) is None:
        raise not_found(f"key {key_id}")
    return Response(status_code=204)
