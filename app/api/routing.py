"""The route class of every API route: the input policy on bodies and parameters, large bodies off the loop.

:class:`PolicyRoute` reads a JSON body with :func:`app.engine.json_policy.loads` (the
same policy the scenario loader applies): nesting, non-finite numbers, NUL and lone
surrogates are refused with 422 naming the field (``capabilities.grip``), before any
model sees the body, on SQLite and PostgreSQL alike. A body larger than
:data:`INLINE_PARSE_BYTES` is parsed in a worker thread, so a 10 MB upload never holds
up the event loop. Query and path parameters get the same text rules
(``query.name``). Every router is made with ``route_class=PolicyRoute``
(``tests/api/test_policy.py`` checks that no route is left out).
"""

from __future__ import annotations

from collections.abc import Callable, Coroutine
from typing import Any

from fastapi import HTTPException, Request, Response
from fastapi.routing import APIRoute
from starlette.concurrency import run_in_threadpool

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
    """Refuse query and path parameters whose text breaks the policy (422, ``query.name``)."""
    errors = []
    for where, items in (("query", request.query_params.multi_items()), ("path", list(request.path_params.items()))):
        for name, value in items:
            problem = json_policy.text_problem(name) or (json_policy.text_problem(value) if isinstance(value, str) else None)
            if problem:
                errors.append({"field": f"{where}.{ascii(name)[1:-1]}", "message": problem})
    if errors:
        raise RefusedInput(errors)


class PolicyRoute(APIRoute):
    def get_route_handler(self) -> Callable[[Request], Coroutine[Any, Any, Response]]:
        handler = super().get_route_handler()

        async def policy_handler(request: Request) -> Response:
            check_parameters(request)
            return await handler(PolicyRequest(request.scope, request.receive))

        return policy_handler
