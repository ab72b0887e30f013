"""The route class of every API route: the input policy on bodies and parameters, large bodies off the loop.

:class:`PolicyRoute` reads a JSON body with :func:`app.engine.json_policy.loads` (the
same policy the scenario loader applies): nesting, non-finite numbers, NUL and lone
surrogates are refused with 422 naming the field (``capabilities.grip``), before any
model sees the body, on SQLite and PostgreSQL alike. A body larger than
:data:`INLINE_PARSE_BYTES` is parsed in a worker thread, so a 10 MB upload never holds
up the event loop. Query and path parameters get the same text rules
(``query.name``). Every router is made with ``route_class=PolicyRoute``
(``tests/api/test_policy.py`` checks that no route is left out).

A request is matched against every route of the app in turn (Starlette's router), so
:meth:`PolicyRoute.matches` first compares the path's shape (:class:`PathShape`: the
number of segments, the literal text before the first parameter and after the last)
and leaves the regular expression to the few routes of that shape. The routes are
the app's own, with their full paths (:func:`app.api.main.mount`).
"""

from __future__ import annotations

from collections.abc import Callable, Coroutine
from dataclasses import dataclass
from typing import Any

from fastapi import HTTPException, Request, Response
from fastapi.routing import APIRoute
from starlette.concurrency import run_in_threadpool
from starlette.routing import Match
from starlette.types import Scope

from app.engine import json_policy
from app.engine.profiles import field_path

INLINE_PARSE_BYTES = 64 * 1024
"""Bodies up to this size are parsed in the event loop (well under a millisecond); larger ones in a thread."""


class RefusedInput(HTTPException):
    """A request that breaks the input policy: 422 with ``errors`` ``[{field, message}]``."""

    def __init__(self, errors: list[dict[str, str]]) -> None:
        self.errors = errors
        detail = "; ".join(f"{e['field']}: {e['message']}" if e["field"] else e["message"] for e in errors[:5])
        super().__init__(status_code=422, detail=detail)


def _refused(error: json_policy.PolicyError) -> RefusedInput:
    return RefusedInput([{"field": field_path(loc) or "body", "message": message} for loc, message in error.problems])


class PolicyRequest(Request):
    async def json(self) -> Any:
        if not hasattr(self, "_json"):
            body = await self.body()
            try:
                if len(body) > INLINE_PARSE_BYTES:
                    self._json = await run_in_threadpool(json_policy.loads, body)
                else:
                    self._json = json_policy.loads(body)
            except json_policy.PolicyError as exc:
                raise _refused(exc) from None
        return self._json


def check_parameters(request: Request) -> None:
    """Refuse query and path parameters whose text breaks the policy (422, ``query.name``).

    A query without percent escapes decodes to the text it is (no NUL), and the path
    parameters are parts of the path: when neither can break the policy nothing is parsed."""
    query = request.scope["query_string"]
    if b"%" not in query and b"\x00" not in query and json_policy.text_problem(request.scope["path"]) is None:
        return
    errors = []
    for where, items in (("query", request.query_params.multi_items()), ("path", list(request.path_params.items()))):
        for name, value in items:
            problem = json_policy.text_problem(name) or (json_policy.text_problem(value) if isinstance(value, str) else None)
            if problem:
                errors.append({"field": f"{where}.{ascii(name)[1:-1]}", "message": problem})
    if errors:
        raise RefusedInput(errors)


@dataclass(frozen=True)
class PathShape:
    """What every path a route template matches has: its number of ``/``, the template's text
    before its first parameter and after its last (a parameter never holds a ``/``)."""

    slashes: int
    prefix: str
    suffix: str

    @classmethod
    def of(cls, template: str) -> PathShape | None:
        """The shape of ``template`` (``/v1/sites/{site_id}/tasks``); None for a ``{name:path}`` parameter."""
        if ":path}" in template:
            return None
        return cls(template.count("/"), template.split("{", 1)[0], template.rsplit("}", 1)[-1])

    def admits(self, path: str) -> bool:
        return path.count("/") == self.slashes and path.startswith(self.prefix) and path.endswith(self.suffix)


def _route_path(scope: Scope) -> str:
    """The path the routes match: the request's without the app's ``root_path`` (as Starlette's routes read it)."""
    path: str = scope["path"]
    root = scope.get("root_path", "")
    return path[len(root):] if root and path.startswith(root + "/") else path


class PolicyRoute(APIRoute):
    def get_route_handler(self) -> Callable[[Request], Coroutine[Any, Any, Response]]:
        handler = super().get_route_handler()

        async def policy_handler(request: Request) -> Response:
            request = PolicyRequest(request.scope, request.receive)
            check_parameters(request)
            return await handler(request)

        return policy_handler

    def matches(self, scope: Scope) -> tuple[Match, Scope]:
        shape = self._shape()
        if shape is not None and scope["type"] == "http" and not shape.admits(_route_path(scope)):
            return Match.NONE, {}
        return super().matches(scope)

    def _shape(self) -> PathShape | None:
        """The shape of the route's current path (a copy of the route may be given a longer one)."""
        cached = self.__dict__.get("_path_shape")
        if cached is None or cached[0] != self.path:
            cached = self.__dict__["_path_shape"] = (self.path, PathShape.of(self.path))
        return cached[1]
