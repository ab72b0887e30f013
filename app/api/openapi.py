"""Post-processing of the generated OpenAPI document, so generated SDKs and validators read it well.

* error responses (4xx, 5xx) are declared as ``application/problem+json``;
* a tuple of one type (a cell ``[x, y]``) is written ``items`` + ``minItems`` =
  ``maxItems`` instead of ``prefixItems``: the same set of documents, which
  OpenAPI 3.0-era tools (openapi-python-client, schemathesis' validator) understand;
* every ``limit`` query parameter declares its maximum (``HVBTA_PAGE_SIZE_MAX``);
* every POST declares the ``Idempotency-Key`` header (:mod:`app.api.middleware`);
* a Server-Sent Events answer is declared as ``text/event-stream`` with each event
  described by ``itemSchema`` (OpenAPI 3.2), and no ``schema`` of the whole stream, which
  older tools would read as JSON (generated SDKs hand over the stream's bytes);
* every operation but ``health-get`` declares the bearer scheme (the routes read the
  header themselves, :func:`app.api.deps.get_head`).
"""

from __future__ import annotations

import copy
from typing import Any

from app.api.errors import PROBLEM_JSON

IDEMPOTENCY_KEY_PATTERN = r"^[!-~]([ -~]{0,253}[!-~])?$"
"""1 to 255 visible ASCII characters (spaces inside)."""
IDEMPOTENCY_KEY = {
    "name": "Idempotency-Key", "in": "header", "required": False,
    "description": "Makes the POST safe to retry: the same key with the same request answers the first answer "
                   "again (`Idempotent-Replayed: true`) for 24 h; with another request it is 422; while the first is "
                   "still running, or when its answer held a secret (a new API key, shown once), it is 409.",
    "schema": {"type": "string", "minLength": 1, "maxLength": 255, "pattern": IDEMPOTENCY_KEY_PATTERN},
}
EVENT_STREAM = "text/event-stream"
BEARER = {"HTTPBearer": {"type": "http", "scheme": "bearer",
                         "description": "An API key from `hvbta keys create` or `POST /v1/keys`."}}
PUBLIC = {"health-get"}


def problem_media_types(schema: dict[str, Any]) -> dict[str, Any]:
    for path in schema.get("paths", {}).values():
        for operation in path.values():
            for status, response in operation.get("responses", {}).items():
                content = response.get("content", {})
                if str(status)[:1] in "45" and content and PROBLEM_JSON not in content:
                    # the route's own media type (JSON, or HTML for replay.html) never carries errors
                    media = content.pop("application/json", None) or next(iter(content.values()))
                    content.clear()
                    content[PROBLEM_JSON] = media
    return schema


def homogeneous_tuples(node: Any) -> Any:
    """Rewrite ``prefixItems`` whose items are all the same schema as ``items`` (in place)."""
    if isinstance(node, dict):
        prefix = node.get("prefixItems")
        if isinstance(prefix, list) and prefix and all(p == prefix[0] for p in prefix):
            node.pop("prefixItems")
            node["items"] = prefix[0]
            node["minItems"] = node["maxItems"] = len(prefix)
        for value in node.values():
            homogeneous_tuples(value)
    elif isinstance(node, list):
        for value in node:
            homogeneous_tuples(value)
    return node


def idempotency_conflict(responses: dict[str, Any]) -> None:
    """Declare the 409 the idempotency layer may answer on any POST, as a problem document like the
    operation's other errors: the first request with the key is still running, or its answer held
    a secret that is never kept (a new API key)."""
    problem = next((r for status, r in sorted(responses.items()) if status.startswith("4") and r.get("content")), None)
    if "409" in responses or problem is None:
        return
    responses["409"] = {**copy.deepcopy(problem), "description": "Conflict"}


def declared_parameters(schema: dict[str, Any], page_size_max: int) -> dict[str, Any]:
    for path in schema.get("paths", {}).values():
        for method, operation in path.items():
            for parameter in operation.get("parameters", []):
                if parameter["in"] == "query" and parameter["name"] == "limit":
                    parameter["schema"]["maximum"] = page_size_max
            if method == "post":
                operation.setdefault("parameters", []).append(IDEMPOTENCY_KEY)
                idempotency_conflict(operation.setdefault("responses", {}))
            if operation.get("operationId") not in PUBLIC:
                operation["security"] = [{"HTTPBearer": []}]
            ok = operation.get("responses", {}).get("200", {})
            if EVENT_STREAM in ok.get("content", {}):  # `itemSchema` describes each event (OpenAPI 3.2)
                event = ok["content"][EVENT_STREAM].get("schema", {})
                ok["content"] = {EVENT_STREAM: {"itemSchema": event}}
    schema.setdefault("components", {}).setdefault("securitySchemes", {}).update(BEARER)
    return schema


def finish(schema: dict[str, Any], *, page_size_max: int) -> dict[str, Any]:
    return declared_parameters(homogeneous_tuples(problem_media_types(schema)), page_size_max)
