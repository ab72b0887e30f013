"""Answers that hold as long as their site's revision: an ETag from the revision, ``304``, and a cache of answers.

A route whose answer is a function of its site's state alone, the same for every
caller who may see the site (the robot and task pages), calls :func:`revision_bound`:
the answer gets ``ETag`` from the site's revision (:func:`revision_etag`) and
``Cache-Control: private, no-cache`` (a client may keep it and asks again with
``If-None-Match``; a shared proxy keeps nothing), and a request whose
``If-None-Match`` names that ETag is answered ``304`` with no body.

Every write of a site, its robots or its tasks raises the revision in its own
transaction (:func:`app.documents.touch`), and the rows are read after the revision
(in the same transaction on SQLite, a later statement on PostgreSQL): an answer is
never staler than its ETag.

:class:`AnswerCache` keeps, per process (:class:`Answers`), the answers the routes
made this way as they were sent (status, headers, body; gzipped for a client that
accepts gzip), under the request's path, query and whether it accepts gzip. In front
of the routes it checks a kept answer as HTTP revalidates one: it runs the routes'
own head query for the request (:func:`app.api.deps.head_for`: the caller's key and
the site) and sends the answer again, or ``304``, only to a caller with a live key
who may see the site (:func:`app.api.deps.visible_site`, the site routes' tenancy
rule) while the site is still at the revision the answer was made from. Anything
else (no key, a revoked key, another manager's site, a changed or deleted site, a
request it has never seen) goes on to the routes, which answer it; the head query
read on the way stays in the request's scope, so it is not run twice. The cache never
makes an answer of its own: authentication, tenancy, limits and validation are the
routes'.
"""

from __future__ import annotations

import hashlib
import threading
from collections import OrderedDict
from collections.abc import Hashable
from dataclasses import dataclass
from typing import Annotated, Any

from fastapi import Header
from starlette.requests import Request
from starlette.types import ASGIApp, Message, Receive, Scope, Send

from app import app_version
from app.api.auth import SiteHead
from app.api.deps import head_for, visible_site
from app.api.errors import ProblemError

CACHE_CONTROL = "private, no-cache"
REVISION_SCOPE_KEY = "hvbta.revision_bound"
"""Where a route leaves the site and ETag its answer is bound to (:func:`revision_bound`)."""


IfNoneMatch = Annotated[str | None, Header(description=(
    "The `ETag` of a copy the client keeps: `304` with no body while the site has not changed since."))]
"""The ``If-None-Match`` header of a route whose answer is bound to the site's revision."""
_ETAG_HEADER = {"description": "Changes with every change of the site, its robots or its tasks.", "schema": {"type": "string"}}
_CACHE_CONTROL_HEADER = {"description": f"`{CACHE_CONTROL}`: keep it, ask again with `If-None-Match`.",
                         "schema": {"type": "string"}}
REVISION_BOUND_RESPONSES: dict[int | str, dict[str, Any]] = {
    200: {"headers": {"ETag": _ETAG_HEADER, "Cache-Control": _CACHE_CONTROL_HEADER}},
    304: {"description": "Not Modified: the copy named by `If-None-Match` is still the answer (no body).",
          "headers": {"ETag": _ETAG_HEADER, "Cache-Control": _CACHE_CONTROL_HEADER}},
}
"""The OpenAPI responses of a route whose answer is bound to the site's revision."""


def revision_etag(site: SiteHead) -> str:
    """The weak ETag of an answer made from ``site`` at its revision (the app's version in it too, so a new
    release never answers ``304`` to a body the old one made)."""
    digest = hashlib.blake2b(f"{app_version()}|{site.id}|{site.created}|{site.revision}".encode(), digest_size=9).hexdigest()
    return f'W/"{digest}"'


def etag_matches(if_none_match: str | None, etag: str) -> bool:
    """Whether ``If-None-Match`` names ``etag`` (RFC 9110 §13.1.2: weak comparison, a list, or ``*``)."""
    if not if_none_match:
        return False
    opaque = etag.removeprefix("W/")
    return any(tag.strip() == "*" or tag.strip().removeprefix("W/") == opaque for tag in if_none_match.split(","))


def revision_bound(request: Request, site: SiteHead, if_none_match: str | None) -> tuple[dict[str, str], bool]:
    """Declare the route's answer a function of ``site`` at its revision, the same for every caller who may see
    the site: the headers to send with it, and whether the request's ``If-None-Match`` already holds it
    (answer ``304`` with those headers). The answer may then be kept and sent again (:class:`AnswerCache`)."""
    etag = revision_etag(site)
    request.scope[REVISION_SCOPE_KEY] = (site, etag)
    return {"ETag": etag, "Cache-Control": CACHE_CONTROL}, etag_matches(if_none_match, etag)


@dataclass(frozen=True)
class Answer:
    """An answer as a route sent it, and the site (at its revision) it was made from."""

    site: SiteHead
    etag: str
    headers: tuple[tuple[bytes, bytes], ...]
    body: bytes


class Answers:
    """The kept answers of one process (LRU, bounded in bytes: ``HVBTA_PAGE_CACHE_BYTES``, ``0`` keeps
    nothing; one answer never takes more than an eighth). ``hits``: answers sent again."""

    def __init__(self, max_bytes: int) -> None:
        self.max_bytes = max_bytes
        self._items: OrderedDict[Hashable, Answer] = OrderedDict()
        self._bytes = 0
        self._lock = threading.Lock()
        self.hits = 0

    def get(self, key: Hashable) -> Answer | None:
        with self._lock:
            answer = self._items.get(key)
            if answer is not None:
                self._items.move_to_end(key)
            return answer

    def put(self, key: Hashable, answer: Answer) -> None:
        size = len(answer.body)
        if size * 8 > self.max_bytes:
            return
        with self._lock:
            old = self._items.pop(key, None)
            if old is not None:
                self._bytes -= len(old.body)
            self._items[key] = answer
            self._bytes += size
            while self._bytes > self.max_bytes:
                _, dropped = self._items.popitem(last=False)
                self._bytes -= len(dropped.body)

    def counted_hit(self) -> None:
        with self._lock:
            self.hits += 1


class AnswerCache:
    """ASGI middleware in front of the routes: kept answers (:class:`Answers`) sent again while they hold
    (see the module)."""

    def __init__(self, app: ASGIApp, answers: Answers) -> None:
        self.app = app
        self.answers = answers

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http" or scope["method"] != "GET" or self.answers.max_bytes == 0:
            await self.app(scope, receive, send)
            return
        key = _key(scope)
        answer = self.answers.get(key)
        if answer is not None and await self._holds(answer, scope, receive):
            self.answers.counted_hit()
            await _send_again(answer, scope, send)
            return
        await self._answer_and_keep(key, scope, receive, send)

    async def _holds(self, answer: Answer, scope: Scope, receive: Receive) -> bool:
        """Whether ``answer`` is still the one the routes would make for this request."""
        try:
            head = await head_for(Request(scope, receive), answer.site.id)
        except ProblemError:  # no key, an unknown or revoked one: the routes answer it
            return False
        except Exception:  # noqa: BLE001 - the database unreachable, say: the routes answer it (a 500 problem)
            return False
        return visible_site(head, answer.site.id) == answer.site

    async def _answer_and_keep(self, key: Hashable, scope: Scope, receive: Receive, send: Send) -> None:
        start: Message | None = None
        parts: list[bytes] | None = []
        limit = self.answers.max_bytes // 8

        async def keep(message: Message) -> None:
            nonlocal start, parts
            if message["type"] == "http.response.start":
                start = message
                if REVISION_SCOPE_KEY not in scope:
                    parts = None  # not bound to a revision (an event stream, say): nothing is gathered
            elif message["type"] == "http.response.body" and parts is not None:
                parts.append(message.get("body", b""))
                if sum(map(len, parts)) > limit:
                    parts = None  # too large to keep: nothing more is gathered
            await send(message)

        await self.app(scope, receive, keep)
        bound = scope.get(REVISION_SCOPE_KEY)
        if start is None or start["status"] != 200 or parts is None or bound is None:
            return
        site, etag = bound
        self.answers.put(key, Answer(site, etag, tuple(start.get("headers", ())), b"".join(parts)))


def _key(scope: Scope) -> Hashable:
    """The request as far as a kept answer may depend on it: the path and query, and whether it takes gzip
    (who asks is checked against the site each time: :meth:`AnswerCache._holds`)."""
    accept_encoding = b""
    for name, value in scope["headers"]:
        if name == b"accept-encoding":
            accept_encoding = value
    return scope["path"], scope["query_string"], b"gzip" in accept_encoding


async def _send_again(answer: Answer, scope: Scope, send: Send) -> None:
    if_none_match = None
    for name, value in scope["headers"]:
        if name == b"if-none-match":
            if_none_match = value.decode("latin-1")
    if etag_matches(if_none_match, answer.etag):
        headers = [(b"etag", answer.etag.encode()), (b"cache-control", CACHE_CONTROL.encode())]
        headers += [(name, value) for name, value in answer.headers if name == b"vary"]
        await send({"type": "http.response.start", "status": 304, "headers": headers})
        await send({"type": "http.response.body", "body": b""})
        return
    await send({"type": "http.response.start", "status": 200, "headers": list(answer.headers)})
    await send({"type": "http.response.body", "body": answer.body})
