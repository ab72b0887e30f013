"""API keys: creation, hashing, lookup and revocation.

A key is ``hvbta_`` followed by 43 URL-safe characters (256 random bits). Only its
SHA-256 is stored: a key this random needs no salt or slow hash, and the lookup is
one indexed equality (:mod:`app.api.auth`). ``last_used_at`` is written at most once a minute per key, so
reads stay reads.
"""

from __future__ import annotations

import hashlib
import secrets
from datetime import timedelta

from sqlalchemy import Engine, or_, update
from sqlmodel import Session, col

from app.models import ApiKey, Role, utcnow

KEY_PREFIX = "hvbta_"
ROLES: tuple[Role, ...] = ("admin", "manager")
LAST_USED_RESOLUTION = timedelta(seconds=60)


def hash_key(key: str) -> str:
    return hashlib.sha256(key.encode("utf-8")).hexdigest()


def new_key() -> str:
    return KEY_PREFIX + secrets.token_urlsafe(32)


def create_key(session: Session, name: str, role: str, *, commit: bool = True) -> tuple[ApiKey, str]:
    """Store a new key and return it with its plain text (shown once, never stored); ``commit=False``
    leaves the commit to the caller's transaction."""
    name = name.strip()
    if not name:
        raise ValueError("name: must not be empty")
    if len(name) > 200:
        raise ValueError("name: at most 200 characters")
    if role not in ROLES:
        raise ValueError(f"role: {role!r} is not one of {', '.join(ROLES)}")
    key = new_key()
    row = ApiKey(name=name, role=role, key_hash=hash_key(key), prefix=key[: len(KEY_PREFIX) + 6])
    session.add(row)
    if commit:
        session.commit()
    else:
        session.flush()
    session.refresh(row)
    return row, key


def touch(engine: Engine, key_id: int) -> None:
    """Record that key ``key_id`` was used now, unless it was within :data:`LAST_USED_RESOLUTION`
    (one conditional ``UPDATE`` in its own transaction, so readers never hold a write)."""
    now = utcnow()
    with Session(engine) as session:
        session.exec(update(ApiKey).where(
            col(ApiKey.id) == key_id,
            or_(col(ApiKey.last_used_at).is_(None), col(ApiKey.last_used_at) < now - LAST_USED_RESOLUTION),
        ).values(last_used_at=now))
        session.commit()


def revoke_key(session: Session, key_id: int) -> ApiKey | None:
    """Revoke key ``key_id`` (idempotent); None if there is no such key."""
    row = session.get(ApiKey, key_id)
    if row is None:
        return None
    if row.revoked_at is None:
        row.revoked_at = utcnow()
        session.add(row)
        session.commit()
        session.refresh(row)
    return row
