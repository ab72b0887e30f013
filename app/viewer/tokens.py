"""Viewer tokens: a short-lived, signed proof that the holder has a live API key.

The dashboard asks the API for one (``POST /v1/viewer/token``) and opens the viewer with
it in the link (``http://viewer/?token=…``); the viewer checks it and shows that tab only
the sites the key may see (admins: all; managers: their own), by the API's tenancy rule.

A token is ``v1.<key id>.<expiry>.<signature>``: the expiry in Unix seconds, the signature
``HMAC-SHA256(key_hash, "hvbta-viewer|<key id>|<expiry>")`` in URL-safe base64, where
``key_hash`` is the SHA-256 of the API key that the database stores (``api_keys.key_hash``).
So the API and the viewer need no shared secret beyond the database they both read; a token
names no secret; and a revoked (or deleted) key's tokens stop working at once, because the
viewer reads the key's row when it checks one. Nothing about a token is stored.
"""

from __future__ import annotations

import base64
import hashlib
import hmac
import re
import time
from dataclasses import dataclass

TOKEN_SECONDS = 300
"""How long a token opens the viewer (the tab stays signed in after that)."""
_FORMAT = re.compile(r"v1\.([1-9][0-9]{0,9})\.([0-9]{1,12})\.([A-Za-z0-9_-]{43})")


class TokenError(ValueError):
    """A token the viewer refuses; the message says why (malformed, expired, bad signature, revoked)."""


@dataclass(frozen=True)
class TokenClaims:
    key_id: int
    expires: int


def _signature(key_hash: str, key_id: int, expires: int) -> str:
    mac = hmac.new(key_hash.encode("ascii"), f"hvbta-viewer|{key_id}|{expires}".encode("ascii"), hashlib.sha256)
    return base64.urlsafe_b64encode(mac.digest()).decode("ascii").rstrip("=")


def mint(key_id: int, key_hash: str, *, now: float | None = None, seconds: int = TOKEN_SECONDS) -> tuple[str, int]:
    """A token for key ``key_id`` (its stored ``key_hash``) and its expiry (Unix seconds)."""
    expires = int(time.time() if now is None else now) + seconds
    return f"v1.{key_id}.{expires}.{_signature(key_hash, key_id, expires)}", expires


def claims(token: str) -> TokenClaims:
    """The key id and expiry a token names, unchecked. Raises :class:`TokenError` if malformed."""
    match = _FORMAT.fullmatch(token or "")
    if match is None:
        raise TokenError("the viewer link's token is malformed")
    return TokenClaims(int(match.group(1)), int(match.group(2)))


def verify(token: str, key_hash: str | None, *, now: float | None = None) -> TokenClaims:
    """The claims of ``token`` if it is well formed, unexpired and signed with ``key_hash``
    (None: the key does not exist or is revoked). Raises :class:`TokenError` otherwise."""
    found = claims(token)
    if found.expires < (time.time() if now is None else now):
        raise TokenError("the viewer link has expired: open the viewer again from the dashboard")
    if key_hash is None:
        raise TokenError("the viewer link's API key is unknown or revoked")
    expected = _signature(key_hash, found.key_id, found.expires)
    if not hmac.compare_digest(expected, token.rsplit(".", 1)[1]):
        raise TokenError("the viewer link's token is not valid")
    return found
