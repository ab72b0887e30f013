"""A plan's answer: typed, its per-cell explanations left out of a large plan (and paged), large answers gzipped."""

from __future__ import annotations

import pytest
from sqlmodel import Session

from app.engine.pipeline import PlanOptions, run_plan
from app.engine.profiles import load_scenario
from app.models import Plan, utcnow
from tests.api.harness import Api, table1
from tests.api.test_sites import problem

N = 50  # 2,500 pairs: more than CELLS_INLINE


@pytest.fixture(scope="module")
def big_result() -> dict:
    """A real plan result of Table I with its suitability section widened to N × N."""
    result = run_plan(load_scenario(table1()), PlanOptions(time_limit_s=10)).to_json()
    robots, tasks = [f"R{i}" for i in range(N)], [f"T{j}" for j in range(N)]
    cell = {"score": 0.5, "source": "rules", "requirements": [{"attribute": "payload_kg", "passed": True, "text": "x" * 40}]}
    result["suitability"] = {"robots": robots, "tasks": tasks, "scores": [[0.5] * N for _ in robots], "undetermined": [],
                             "cells": [[dict(cell, score=i + j / 100) for j in range(N)] for i in range(N)]}
    return result


def stored_plan(api: Api, result: dict) -> int:
    site = api.import_table1(api.admin)
    with Session(api.engine) as session:
        plan = Plan(site_id=site["id"], owner_id=None, site_revision=site["revision"], status="succeeded",
                    stage="succeeded", progress=1.0, result=result, snapshot=table1(), finished_at=utcnow())
        session.add(plan)
        session.commit()
        return plan.id  # type: ignore[return-value]


def test_a_large_plan_leaves_its_cells_out_unless_asked(api: Api, big_result: dict):
    plan_id = stored_plan(api, big_result)
    default = api.client.get(f"/v1/plans/{plan_id}", headers=api.admin).json()
    assert default["result"]["suitability"]["cells"] is None and default["result"]["suitability"]["cells_omitted"]
    assert default["result"]["schedule"][0]["robot"] and default["result"]["votes"]["rounds"][0]["hybrid"]["ranking"]
    full = api.client.get(f"/v1/plans/{plan_id}", params={"cells": "true"}, headers=api.admin).json()
    assert full["result"]["suitability"]["cells"][3][7]["score"] == 3.07
    page = api.client.get(f"/v1/plans/{plan_id}/cells", params={"offset": N * 3 + 5, "limit": 4}, headers=api.admin).json()
    assert page["total"] == N * N and [(c["robot"], c["task"]) for c in page["data"]] == [("R3", f"T{j}") for j in range(5, 9)]
    assert page["data"][2]["score"] == 3.07 and page["data"][0]["requirements"][0]["passed"] is True
    problem(api.client.get(f"/v1/plans/{plan_id}/cells", params={"limit": 5000}, headers=api.admin), 422)


def test_large_answers_are_gzipped(api: Api, big_result: dict):
    plan_id = stored_plan(api, big_result)
    plain = api.client.get(f"/v1/plans/{plan_id}", params={"cells": "true"}, headers=api.admin | {"Accept-Encoding": "identity"})
    packed = api.client.get(f"/v1/plans/{plan_id}", params={"cells": "true"}, headers=api.admin | {"Accept-Encoding": "gzip"})
    assert "content-encoding" not in plain.headers and packed.headers["content-encoding"] == "gzip"
    assert packed.json() == plain.json()
    assert int(packed.headers["content-length"]) * 5 < len(plain.content)
    small = api.client.get("/v1/health", headers={"Accept-Encoding": "gzip"})
    assert "content-encoding" not in small.headers
