"""Methods of the API's paths as the OpenAPI document declares them: ``405`` with ``Allow``, and ``OPTIONS``.

RFC 9110: a method a resource does not support is answered 405 with an ``Allow``
header listing the ones it does; ``OPTIONS`` answers with that list. The list is
read from the OpenAPI document (the API's own description of itself), so answers
and document agree. A literal path wins over a template that also matches it:
``DELETE /v1/keys/me`` is 405 (``/keys/me`` has only GET), not an attempt to revoke
a key whose id is ``me``; and ``PATCH …/robots/bulk`` is 405, not a robot called ``bulk``.
:class:`Dashboard` keeps the dashboard's static files
away from ``/v1``, so an unknown API path is a 404 problem, never a static page.
"""

from __future__ import annotations

import json
import re
from typing import Any

from starlette.routing import Match, Mount
from starlette.types import ASGIApp, Receive, Scope, Send

from app.api.errors import PROBLEM_JSON, problem_body

API_PREFIX = "/v1"
IMPLICIT = {"GET": ("HEAD",)}


class PathMethods:
    """``path → allowed methods`` for the paths of an OpenAPI document."""

    def __init__(self, document: dict[str, Any]) -> None:
        self.literal: dict[str, list[str]] = {}
        self.templates: dict[int, list[tuple[re.Pattern[str], int, list[str]]]] = {}  # by the number of "/"
        for path, operations in document.get("paths", {}).items():
            methods = sorted(m.upper() for m in operations if m.upper() in
                             {"GET", "POST", "PUT", "PATCH", "DELETE"})
            methods += [extra for m in methods for extra in IMPLICIT.get(m, ())]
            if "{" in path:
                pattern = re.compile("^" + re.sub(r"\\\{[^}]+\\\}", "[^/]+", re.escape(path)) + "$")
                literal = sum(1 for part in path.split("/") if part and "{" not in part)
                self.templates.setdefault(path.count("/"), []).append((pattern, literal, methods))
            else:
                self.literal[path] = methods

    def allowed(self, path: str) -> list[str] | None:
        """The methods of ``path``, or None: a literal path's own; else those of the matching templates
        with the most literal segments (``/sites/{id}/robots/bulk`` over ``/sites/{id}/robots/{robot_id}``)."""
        if path in self.literal:
            return self.literal[path]
        matching = [(literal, methods) for pattern, literal, methods in self.templates.get(path.count("/"), ())
                    if pattern.match(path)]
        if not matching:
            return None
        best = max(literal for literal, _ in matching)
        return sorted({m for literal, methods in matching if literal == best for m in methods})


class AllowedMethods:
    """ASGI middleware answering OPTIONS (204) and undeclared methods (405 problem) of API paths."""

    def __init__(self, app: ASGIApp) -> None:
        self.app = app

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] == "http" and scope["path"].startswith(API_PREFIX + "/"):
            allowed = _table(scope["app"]).allowed(scope["path"])
            method = scope["method"]
            if allowed is not None and (method == "OPTIONS" or method not in allowed):
                await _answer(send, scope["path"], method, allowed)
                return
        await self.app(scope, receive, send)


def _table(app: Any) -> PathMethods:
    table = getattr(app.state, "path_methods", None)
    if table is None:
        table = app.state.path_methods = PathMethods(app.openapi())
    return table


async def _answer(send: Send, path: str, method: str, allowed: list[str]) -> None:
    allow = ", ".join([*allowed, "OPTIONS"]).encode()
    if method == "OPTIONS":
        await send({"type": "http.response.start", "status": 204, "headers": [(b"allow", allow)]})
        await send({"type": "http.response.body", "body": b""})
        return
    body = json.dumps(problem_body(405, f"{method} is not allowed on {path} (allowed: {', '.join(allowed)})",
                                   instance=path)).encode()
    await send({"type": "http.response.start", "status": 405,
                "headers": [(b"content-type", PROBLEM_JSON.encode()), (b"content-length", str(len(body)).encode()),
                            (b"allow", allow)]})
    await send({"type": "http.response.body", "body": body})


class Dashboard(Mount):
    """The static files at ``/``, for every path but the API's."""

    def matches(self, scope: Scope) -> tuple[Match, Scope]:
        path = scope.get("path", "")
        if path == API_PREFIX or path.startswith(API_PREFIX + "/"):
            return Match.NONE, {}
        return super().matches(scope)
