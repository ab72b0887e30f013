"""Fuzz every operation of the OpenAPI document (schemathesis): no 5xx, every 4xx is problem+json.

Bounded: a few examples per operation and mode (positive and negative data), on
SQLite. Path parameters ``site_id`` are pointed at a live site most of the time so
robot and task bodies reach the real validation, not just the 404.
"""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import pytest
import schemathesis
from hypothesis import HealthCheck, Phase, given, settings
from hypothesis.errors import Unsatisfiable
from schemathesis.generation import GenerationMode

from tests.api.harness import Api, make_api

MAX_EXAMPLES = 15
PROBLEM = "application/problem+json"
STATUSES: dict[tuple[str, int], int] = {}


@pytest.fixture(scope="module")
def fuzzed(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Api]:
    """The API on a SQLite database of its own (so the outcome does not depend on other tests)."""
    from app.db import create_db_engine, migrate

    sqlite_url = f"sqlite:///{tmp_path_factory.mktemp('fuzzdb') / 'fuzz.db'}"
    migrate(sqlite_url)
    engine = create_db_engine(sqlite_url)
    with make_api("sqlite", sqlite_url, engine, Path(tmp_path_factory.mktemp("fuzz"))) as harness:
        yield harness
    engine.dispose()


def live_site(api: Api) -> dict[str, int]:
    """Ids of the site ``fuzz`` and of a robot and a task on it (made again after a fuzzed DELETE)."""
    sites = api.client.get("/v1/sites", params={"name": "fuzz"}, headers=api.admin).json()["data"]
    if sites:
        site_id = sites[0]["id"]
    else:
        doc = {"site": {"name": "fuzz", "width": 12, "height": 8}, "robots": [{"name": "A", "start": [0, 0]}],
               "tasks": [{"name": "T", "location": [3, 3]}]}
        site_id = api.client.post("/v1/sites/import", json=doc, headers=api.admin).json()["id"]
    ids = {"site_id": site_id}
    for kind, start in (("robots", {"name": "A", "start": [0, 0]}), ("tasks", {"name": "T", "location": [3, 3]})):
        rows = api.client.get(f"/v1/sites/{site_id}/{kind}", headers=api.admin).json()["data"]
        if not rows:
            rows = [api.client.post(f"/v1/sites/{site_id}/{kind}", json=start, headers=api.admin).json()]
        ids[kind[:-1] + "_id"] = rows[0]["id"]
    return ids


def check(api: Api, case) -> None:
    params = case.path_parameters or {}
    if "site_id" in params and len(repr(case.body)) % 4 != 0:  # mostly a live site, sometimes the generated id
        live = live_site(api)
        for name in ("site_id", "robot_id", "task_id"):
            if name in params and (name == "site_id" or isinstance(params[name], int) and params[name] % 2 == 0):
                params[name] = live[name]
    if isinstance((case.path_parameters or {}).get("key_id"), int):  # never revoke the key the fuzz runs with
        throwaway = api.client.post("/v1/keys", json={"name": "fuzz", "role": "manager"}, headers=api.admin).json()
        case.path_parameters["key_id"] = throwaway["id"] if case.path_parameters["key_id"] % 2 else 2_147_483_647
    response = case.call(headers={**(case.headers or {}), **api.admin})
    where = (case.method, case.formatted_path, case.query, case.body)
    STATUSES[(case.operation.label, response.status_code)] = STATUSES.get((case.operation.label, response.status_code), 0) + 1
    assert response.status_code < 500, (where, response.text)
    if 400 <= response.status_code < 500:
        content_type = response.headers.get("content-type")
        content_type = content_type[0] if isinstance(content_type, list) else content_type
        assert content_type == PROBLEM, (where, response.text)
        body = response.json()
        assert body["status"] == response.status_code and body["title"], body
    case.validate_response(response, checks=[schemathesis.checks.not_a_server_error,
                                             schemathesis.checks.status_code_conformance,
                                             schemathesis.checks.content_type_conformance,
                                             schemathesis.checks.response_schema_conformance])


def test_every_operation_survives_generated_requests(fuzzed: Api):
    """Positive and negative examples for every operation (schemathesis strategies, Hypothesis)."""
    schema = schemathesis.openapi.from_asgi("/v1/openapi.json", fuzzed.app)
    schema.config.generation.update(with_security_parameters=False)
    operations = [result.ok() for result in schema.get_all_operations()]
    assert len(operations) >= 20
    nothing_negative = []
    for operation in operations:
        for mode in (GenerationMode.POSITIVE, GenerationMode.NEGATIVE):
            strategy = operation.as_strategy(generation_mode=mode)

            @given(case=strategy)
            @settings(max_examples=MAX_EXAMPLES, deadline=None, suppress_health_check=list(HealthCheck),
                      derandomize=True, database=None, phases=[Phase.explicit, Phase.generate])
            def run(case) -> None:
                check(fuzzed, case)

            try:
                run()
            except Unsatisfiable:  # no way to make bad data for it (e.g. GET /v1/health takes nothing)
                assert mode == GenerationMode.NEGATIVE, operation.label
                nothing_negative.append(operation.label)
    succeeded = {label for (label, status) in STATUSES if status < 300}
    assert len(succeeded) >= 15, sorted(STATUSES.items())  # the fuzz got past 404s into the real routes
    assert set(nothing_negative) <= {"GET /v1/health", "GET /v1/keys", "GET /v1/keys/me", "GET /v1/sites",
                                     "GET /v1/dashboard/choices", "POST /v1/viewer/token"}, nothing_negative
