"""Errors as RFC 9457 ``application/problem+json`` documents.

Every error the API answers is a :class:`app.models.Problem`: ``type`` (a URN per
kind of problem), ``title``, ``status``, ``detail``, ``instance`` (the request path)
and, for bad input, ``errors: [{field, message}]``. Fields of a request body are
relative to the body (``robots[1].start``); query, path and header parameters are
prefixed with where they came from (``query.limit``, ``header.idempotency-key``).
"""

from __future__ import annotations

import logging
from typing import Any

from fastapi import FastAPI, Request
from fastapi.exceptions import RequestValidationError
from fastapi.responses import JSONResponse
from sqlalchemy.exc import IntegrityError
from starlette.exceptions import HTTPException as StarletteHTTPException

from app.api.routing import RefusedInput
from app.documents import Invalid, clean_message
from app.engine.profiles import field_path
from app.models import Problem

log = logging.getLogger("hvbta.api")
PROBLEM_JSON = "application/problem+json"
TITLES = {
    400: "Bad request", 401: "Unauthorized", 403: "Forbidden", 404: "Not found", 405: "Method not allowed",
    409: "Conflict", 413: "Request body too large", 415: "Unsupported media type", 422: "Invalid request",
    500: "Internal server error", 503: "Service unavailable",
}
TYPES = {
    401: "urn:hvbta:problem:unauthorized", 403: "urn:hvbta:problem:forbidden", 404: "urn:hvbta:problem:not-found",
    405: "urn:hvbta:problem:method-not-allowed", 409: "urn:hvbta:problem:conflict", 413: "urn:hvbta:problem:body-too-large",
    422: "urn:hvbta:problem:invalid",
    500: "urn:hvbta:problem:internal", 503: "urn:hvbta:problem:unavailable",
}


class ProblemError(Exception):
    """Raise to answer a problem document."""

    def __init__(self, status: int, detail: str = "", *, errors: list[dict[str, str]] | None = None,
                 title: str | None = None, type: str | None = None, headers: dict[str, str] | None = None) -> None:
        super().__init__(detail)
        self.status, self.detail, self.errors = status, detail, errors
        self.title, self.type, self.headers = title, type, headers


def problem_body(status: int, detail: str = "", *, errors: list[dict[str, str]] | None = None,
                 title: str | None = None, type: str | None = None, instance: str | None = None) -> dict[str, Any]:
    problem = Problem(
        type=type or TYPES.get(status, "about:blank"), title=title or TITLES.get(status, "Error"), status=status,
        detail=detail, instance=instance, errors=errors,
    )
    return problem.model_dump(mode="json", exclude_none=True)


def problem_response(status: int, detail: str = "", *, instance: str | None = None,
                     headers: dict[str, str] | None = None, **kwargs: Any) -> JSONResponse:
    return JSONResponse(problem_body(status, detail, instance=instance, **kwargs), status_code=status,
                        media_type=PROBLEM_JSON, headers=headers)


def not_found(what: str) -> ProblemError:
    return ProblemError(404, f"{what} not found")


def request_field(loc: tuple[Any, ...]) -> str:
    """``("body", "robots", 1, "start")`` -> ``robots[1].start``; ``("query", "limit")`` -> ``query.limit``."""
    if not loc:
        return ""
    where, rest = loc[0], tuple(loc[1:])
    if where == "body":
        return field_path(rest) if rest else "body"
    return f"{where}.{field_path(rest)}" if rest else str(where)


def _kind(value: Any) -> str:
    if isinstance(value, (bytes, str)):
        return "text, not JSON" if value else "empty"
    names = {list: "an array", int: "a number", float: "a number", bool: "a boolean", type(None): "null"}
    return f"JSON {names.get(type(value), type(value).__name__)}, not an object"


def validation_errors(exc: RequestValidationError) -> list[dict[str, str]]:
    out = []
    for err in exc.errors():
        loc = tuple(err.get("loc", ()))
        message = clean_message(err.get("msg", "invalid"))
        if err.get("type") == "json_invalid":
            loc, message = ("body",), f"the body is not valid JSON: {err.get('ctx', {}).get('error', message)}"
        elif err.get("type") == "missing" and loc == ("body",):
            message = "a JSON body is required"
        elif loc == ("body",) and err.get("type") in ("model_attributes_type", "dict_type", "model_type"):
            message = (f"{message}: send a JSON object with 'Content-Type: application/json' "
                       f"(the body was {_kind(err.get('input'))})")
        out.append({"field": request_field(loc), "message": message})
    return out


def install(app: FastAPI) -> None:
    """Register the handlers that turn every error into problem+json."""

    @app.exception_handler(ProblemError)
    async def _problem(request: Request, exc: ProblemError) -> JSONResponse:
        return problem_response(exc.status, exc.detail, errors=exc.errors, title=exc.title, type=exc.type,
                                instance=request.url.path, headers=exc.headers)

    @app.exception_handler(RefusedInput)
    async def _refused(request: Request, exc: RefusedInput) -> JSONResponse:
        return problem_response(422, exc.detail, errors=exc.errors, instance=request.url.path)

    @app.exception_handler(Invalid)
    async def _invalid(request: Request, exc: Invalid) -> JSONResponse:
        return problem_response(exc.status, exc.detail, errors=exc.errors, instance=request.url.path)

    @app.exception_handler(RequestValidationError)
    async def _validation(request: Request, exc: RequestValidationError) -> JSONResponse:
        errors = validation_errors(exc)
        detail = "; ".join(f"{e['field']}: {e['message']}" if e["field"] else e["message"] for e in errors[:5])
        return problem_response(422, detail, errors=errors, instance=request.url.path)

    @app.exception_handler(StarletteHTTPException)
    async def _http(request: Request, exc: StarletteHTTPException) -> JSONResponse:
        detail = exc.detail if isinstance(exc.detail, str) else ""
        if exc.status_code == 404 and detail == "Not Found":
            detail = f"no route {request.method} {request.url.path}"
        if exc.status_code == 400 and detail == "There was an error parsing the body":  # e.g. not UTF-8
            message = "the body could not be read as JSON (is it UTF-8?)"
            return problem_response(422, message, errors=[{"field": "", "message": message}], instance=request.url.path)
        return problem_response(exc.status_code, detail, instance=request.url.path, headers=getattr(exc, "headers", None))

    @app.exception_handler(IntegrityError)
    async def _integrity(request: Request, exc: IntegrityError) -> JSONResponse:
        log.info("integrity error on %s: %s", request.url.path, exc.orig)
        return problem_response(409, "the change conflicts with a concurrent one (a name already taken?); retry",
                                instance=request.url.path)


def problem_responses(*statuses: int) -> dict[int | str, dict[str, Any]]:
    """OpenAPI ``responses`` declaring problem documents for ``statuses``."""
    return {status: {"model": Problem, "description": TITLES.get(status, "Error")} for status in statuses}
