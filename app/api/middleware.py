"""ASGI middleware: unhandled errors, the request body size limit and ``Idempotency-Key`` on POSTs.

All are plain ASGI (not ``BaseHTTPMiddleware``), so streamed responses such as
Server-Sent Events pass through untouched.

**Unhandled errors** (:class:`CatchErrors`) are answered as a 500 problem document and
the connection stays usable (Starlette's own handler re-raises, and the server then
drops a keep-alive connection without ``Connection: close``). An error after the
answer has started can only end the connection.

**Body limit.** A request whose ``Content-Length`` exceeds ``HVBTA_MAX_BODY_BYTES``,
or whose streamed body grows past it, is answered 413 before a route sees it.

**Idempotency.** A ``POST`` with ``Idempotency-Key: K`` is first authenticated like
every request (:mod:`app.api.auth`): an unknown or revoked key goes on to the route,
which refuses it (401), and nothing is replayed to it. The answer is then recorded
per key (the SHA-256 of the bearer key, so a record answers only the key that made
it) and ``K``. A retry with the same key and the same method, path, query and body
gets the first answer again (status and body, with ``Idempotent-Replayed: true``);
the same key with another request is 422; while the first is still running a retry
is 409 (a first attempt silent for :data:`ABANDONED_AFTER` is taken as dead and the
retry runs). Answers of 5xx, 401 and 413 are not recorded (the request may be
retried for real). An answer marked ``Cache-Control: no-store`` holds a secret (a
new API key): it is never stored; a retry gets 409 naming what the first request
made. Records are forgotten after ``HVBTA_IDEMPOTENCY_TTL_HOURS``.
"""

from __future__ import annotations

import hashlib
import json
import logging
import re
from datetime import UTC, timedelta
from typing import Any

from sqlalchemy.exc import IntegrityError
from sqlmodel import Session, col, delete, select
from starlette.concurrency import run_in_threadpool
from starlette.types import ASGIApp, Message, Receive, Scope, Send

from app.api.errors import PROBLEM_JSON, problem_body
from app.api.openapi import IDEMPOTENCY_KEY_PATTERN
from app.models import IdempotencyRecord, utcnow

log = logging.getLogger("hvbta.api")
MAX_KEY_LENGTH = 255
IN_PROGRESS = 0
ABANDONED_AFTER = timedelta(seconds=120)  # an in-progress record this old: its process died
NOT_RECORDED = {401, 413}


async def send_problem(send: Send, status: int, detail: str, *, path: str, errors: list[dict[str, str]] | None = None) -> None:
    body = json.dumps(problem_body(status, detail, errors=errors, instance=path)).encode()
    await send({"type": "http.response.start", "status": status,
                "headers": [(b"content-type", PROBLEM_JSON.encode()), (b"content-length", str(len(body)).encode())]})
    await send({"type": "http.response.body", "body": body})


class CatchErrors:
    def __init__(self, app: ASGIApp) -> None:
        self.app = app

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        started = False

        async def watch(message: Message) -> None:
            nonlocal started
            if message["type"] == "http.response.start":
                started = True
            await send(message)

        try:
            await self.app(scope, receive, watch)
        except Exception:
            log.exception("unhandled error on %s %s", scope.get("method"), scope.get("path"))
            if started:
                raise
            await send_problem(send, 500, "an internal error occurred; it was logged", path=scope["path"])


class BodySizeLimit:
    def __init__(self, app: ASGIApp, max_bytes: int) -> None:
        self.app, self.max_bytes = app, max_bytes

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        detail = f"the request body is larger than {self.max_bytes} bytes (HVBTA_MAX_BODY_BYTES)"
        for name, value in scope["headers"]:
            if name == b"content-length":
                try:
                    too_big = int(value) > self.max_bytes
                except ValueError:
                    too_big = False
                if too_big:
                    await send_problem(send, 413, detail, path=scope["path"])
                    return
        chunks: list[bytes] = []
        seen = 0
        while True:  # buffer the body (a JSON route reads it whole anyway), refusing it past the limit
            message = await receive()
            if message["type"] != "http.request":
                await self.app(scope, _replay(message, receive), send)
                return
            chunk = message.get("body", b"")
            seen += len(chunk)
            if seen > self.max_bytes:
                await send_problem(send, 413, detail, path=scope["path"])
                return
            chunks.append(chunk)
            if not message.get("more_body", False):
                break
        body = {"type": "http.request", "body": b"".join(chunks), "more_body": False}
        await self.app(scope, _replay(body, receive), send)


def _replay(first: Message, receive: Receive) -> Receive:
    """A ``receive`` that gives ``first`` once, then defers to ``receive``."""
    given = False

    async def replay() -> Message:
        nonlocal given
        if not given:
            given = True
            return first
        return await receive()

    return replay


def _header(scope: Scope, name: bytes) -> str | None:
    for key, value in scope["headers"]:
        if key == name:
            return value.decode("latin-1")
    return None


def caller_scope(scope: Scope) -> str:
    """The SHA-256 of the bearer key (which is also how keys are stored), or ``anonymous``."""
    auth = _header(scope, b"authorization") or ""
    scheme, _, token = auth.partition(" ")
    if scheme.lower() == "bearer" and token.strip():
        return hashlib.sha256(token.strip().encode()).hexdigest()
    return "anonymous"


class Idempotency:
    def __init__(self, app: ASGIApp) -> None:
        self.app = app

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        key = _header(scope, b"idempotency-key") if scope["type"] == "http" and scope["method"] == "POST" else None
        if key is None:
            await self.app(scope, receive, send)
            return
        path = scope["path"]
        if not re.fullmatch(IDEMPOTENCY_KEY_PATTERN, key):
            reason = f"must be 1 to {MAX_KEY_LENGTH} visible ASCII characters (spaces only inside)"
            await send_problem(send, 422, f"header.idempotency-key: {reason}", path=path,
                               errors=[{"field": "header.idempotency-key", "message": reason}])
            return
        if not await _authenticated(scope):
            await self.app(scope, receive, send)  # the route refuses it (401); nothing is replayed or recorded
            return
        chunks = []
        while True:
            message = await receive()
            if message["type"] == "http.disconnect":
                return
            chunks.append(message.get("body", b""))
            if not message.get("more_body", False):
                break
        body = b"".join(chunks)
        digest = hashlib.sha256(b"\n".join([b"POST", path.encode(), scope.get("query_string", b""), body])).hexdigest()
        who = caller_scope(scope)
        engine = scope["app"].state.engine
        ttl = timedelta(hours=scope["app"].state.settings.idempotency_ttl_hours)
        record = await run_in_threadpool(_claim, engine, who, key, digest, ttl)
        if record is not None:
            if record.request_hash != digest:
                await send_problem(send, 422, "this Idempotency-Key was used with another request", path=path,
                                   errors=[{"field": "header.idempotency-key", "message": "already used with another request"}])
            elif record.status_code == IN_PROGRESS:
                await send_problem(send, 409, "a request with this Idempotency-Key is still being processed; retry later", path=path)
            else:
                headers = [(b"content-type", record.content_type.encode()),
                           (b"content-length", str(len(record.body)).encode()),
                           (b"idempotent-replayed", b"true")]
                if record.location:
                    headers.append((b"location", record.location.encode("latin-1")))
                await send({"type": "http.response.start", "status": record.status_code, "headers": headers})
                await send({"type": "http.response.body", "body": record.body})
            return

        replay_receive = _replay({"type": "http.request", "body": body, "more_body": False}, receive)
        status, content_type, location, secret, out = 500, "application/json", None, False, []

        async def capture_send(message: Message) -> None:
            nonlocal status, content_type, location, secret
            if message["type"] == "http.response.start":
                status = message["status"]
                for name, value in message.get("headers", []):
                    if name.lower() == b"content-type":
                        content_type = value.decode("latin-1")
                    elif name.lower() == b"location":
                        location = value.decode("latin-1")
                    elif name.lower() == b"cache-control" and b"no-store" in value.lower():
                        secret = True
            elif message["type"] == "http.response.body":
                out.append(message.get("body", b""))
            await send(message)

        try:
            await self.app(scope, replay_receive, capture_send)
        finally:
            keep = status < 500 and status not in NOT_RECORDED
            answer = b"".join(out)
            if keep and secret:
                status, content_type, location, answer = 409, PROBLEM_JSON, None, _withheld(answer, path)
            await run_in_threadpool(_finish, engine, who, key, status, content_type, location, answer, keep)


async def _authenticated(scope: Scope) -> bool:
    """Whether the request's key is live (or keys are off): the same head query as every route's."""
    app = scope["app"]
    if app.state.settings.auth == "off":
        return True
    scheme, _, token = (_header(scope, b"authorization") or "").partition(" ")
    if scheme.lower() != "bearer" or not token.strip():
        return False
    return (await app.state.head_reader.read(token.strip(), None)).principal is not None


def _withheld(answer: bytes, path: str) -> bytes:
    """What a retry gets instead of an answer that held a secret: a 409 naming what was made."""
    try:
        made = json.loads(answer).get("id")
    except (ValueError, AttributeError):
        made = None
    what = f" (id {made})" if made is not None else ""
    detail = (f"the first request with this Idempotency-Key succeeded{what}; its answer held a secret that is "
              "shown only once and is not kept")
    return json.dumps(problem_body(409, detail, instance=path)).encode()


def _claim(engine: Any, who: str, key: str, digest: str, ttl: timedelta) -> IdempotencyRecord | None:
    """Insert an in-progress record for (who, key); or return the existing one. Forgets expired records."""
    with Session(engine, expire_on_commit=False) as session:
        session.exec(delete(IdempotencyRecord).where(col(IdempotencyRecord.created_at) < utcnow() - ttl))
        existing = session.exec(select(IdempotencyRecord).where(IdempotencyRecord.scope == who, IdempotencyRecord.key == key)).first()
        if existing is not None and existing.status_code == IN_PROGRESS and _age(existing) > ABANDONED_AFTER:
            session.delete(existing)
            session.flush()
        elif existing is not None:
            return existing
        session.add(IdempotencyRecord(scope=who, key=key, request_hash=digest, status_code=IN_PROGRESS,
                                      content_type="", body=b""))
        try:
            session.commit()
        except IntegrityError:  # a concurrent request claimed it first
            session.rollback()
            return session.exec(select(IdempotencyRecord).where(IdempotencyRecord.scope == who, IdempotencyRecord.key == key)).first()
    return None


def _age(record: IdempotencyRecord) -> timedelta:
    created = record.created_at if record.created_at.tzinfo else record.created_at.replace(tzinfo=UTC)
    return utcnow() - created


def _finish(engine: Any, who: str, key: str, status: int, content_type: str, location: str | None, body: bytes,
            keep: bool) -> None:
    with Session(engine) as session:
        match = (col(IdempotencyRecord.scope) == who, col(IdempotencyRecord.key) == key)
        if not keep:
            session.exec(delete(IdempotencyRecord).where(*match))
        else:
            record = session.exec(select(IdempotencyRecord).where(*match)).first()
            if record is not None:
                record.status_code, record.content_type, record.body = status, content_type, body
                record.location = location
                session.add(record)
        session.commit()
