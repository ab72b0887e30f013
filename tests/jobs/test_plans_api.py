"""Plans over the API, on SQLite and PostgreSQL, with a worker thread on the same database and queue.

Submission (202, Location, snapshot, options with defaults), every rejection, tenancy,
idempotent retries, events, cancellation (queued at once, running at the next
checkpoint), a site edited after submission, empty sites, concurrent requests, lists
and re-planning.
"""

from __future__ import annotations

import json
import threading
from typing import Any

import pytest

from app.engine.pipeline import PlanOptions
from app.jobs.submit import EXPLAIN_CELLS_MAX
from tests.api.harness import Api
from tests.api.test_sites import fields, problem
from tests.conftest import wait_until
from tests.jobs.conftest import stuck_site, table1


def post_plan(api: Api, site_id: int, body: dict[str, Any] | None = None, headers: dict[str, str] | None = None,
              **extra: Any) -> Any:
    return api.client.post(f"/v1/sites/{site_id}/plans", json={} if body is None else body,
                           headers=headers or api.admin, **extra)


def plan_of(api: Api, plan_id: int, headers: dict[str, str] | None = None) -> dict[str, Any]:
    response = api.client.get(f"/v1/plans/{plan_id}", headers=headers or api.admin)
    assert response.status_code == 200, response.text
    return response.json()


def until_final(api: Api, plan_id: int, timeout: float = 60) -> dict[str, Any]:
    def final() -> dict[str, Any] | None:
        plan = plan_of(api, plan_id)
        return plan if plan["status"] in ("succeeded", "failed", "cancelled") else None
    return wait_until(final, what=f"plan {plan_id} to finish", timeout=timeout, every=0.05)


def import_site(api: Api, document: dict[str, Any], headers: dict[str, str] | None = None) -> dict[str, Any]:
    response = api.client.post("/v1/sites/import", json=document, headers=headers or api.admin)
    assert response.status_code == 201, response.text
    return response.json()


def events(api: Api, plan_id: int, headers: dict[str, str] | None = None) -> list[dict[str, Any]]:
    out = []
    with api.client.stream("GET", f"/v1/plans/{plan_id}/events", headers=headers or api.admin) as stream:
        assert stream.status_code == 200
        assert stream.headers["content-type"].startswith("text/event-stream")
        name = None
        for line in stream.iter_lines():
            if line.startswith("event:"):
                name = line[6:].strip()
            elif line.startswith("data:"):
                out.append({"event": name, **json.loads(line[5:])})
    return out


def test_a_plan_is_accepted_run_and_followed(jobs_api: Api, start_worker):
    api = jobs_api
    site = import_site(api, table1())
    response = post_plan(api, site["id"], {"options": {"seed": 4, "planner": "ecbs", "w": 1.5}})
    assert response.status_code == 202, response.text
    plan = response.json()
    assert response.headers["location"] == f"/v1/plans/{plan['id']}"
    assert plan["status"] == "queued" and plan["attempts"] == 0 and plan["result"] is None
    assert plan["site_revision"] == site["revision"]
    assert plan["options"] == PlanOptions(seed=4, planner="ecbs", w=1.5,
                                          time_limit_s=api.settings.plan_time_limit_seconds).model_dump(mode="json")
    start_worker(api)
    seen = events(api, plan["id"])
    assert seen[0]["event"] == "plan" and seen[-1]["status"] == "succeeded"
    assert all("result" not in e for e in seen)
    assert [e["progress"] for e in seen] == sorted(e["progress"] for e in seen)  # never backwards
    done = plan_of(api, plan["id"])
    assert done["status"] == "succeeded" and done["attempts"] == 1 and done["error"] is None
    assert done["result"]["assignment"] == {"A": ["Place Wall Panel"], "C": ["Transport Module"]}
    assert done["result"]["options"]["planner"] == "ecbs"
    assert set(done["timings"]) >= {"suitability", "llm", "assignment", "paths", "total"}
    assert done["progress"] == 1.0 and done["stage"] == "succeeded"
    assert done["started_at"] >= done["created_at"] and done["finished_at"] >= done["started_at"]
    snapshot = api.client.get(f"/v1/plans/{plan['id']}/snapshot", headers=api.admin).json()
    assert snapshot == api.client.get(f"/v1/sites/{site['id']}/export", headers=api.admin).json()
    listed = api.client.get(f"/v1/sites/{site['id']}/plans", headers=api.admin).json()
    assert listed["total"] == 1 and listed["data"][0]["id"] == plan["id"] and "result" not in listed["data"][0]
    assert api.client.get(f"/v1/sites/{site['id']}/plans", params={"status": "queued"},
                          headers=api.admin).json()["total"] == 0


@pytest.mark.parametrize(
    ("body", "field", "needle"),
    [
        ({"options": {"w": 0.5}}, "options.w", "greater than or equal to 1"),
        ({"options": {"planner": "astar"}}, "options.planner", "'cbs' or 'ecbs'"),
        ({"options": {"method": "dictator"}}, "options.method", "hybrid"),
        ({"options": {"time_limit_s": 0}}, "options.time_limit_s", "greater than 0"),
        ({"options": {"time_limit_s": "soon"}}, "options.time_limit_s", "valid number"),
        ({"options": {"seed": "x"}}, "options.seed", "valid integer"),
        ({"options": {"llm": "perhaps"}}, "options.llm", "valid boolean"),
        ({"options": {"colour": "red"}}, "options.colour", "Extra inputs"),
        ({"urgent": True}, "urgent", "Extra inputs"),
        ({"replan": {"plan_id": 0, "at": 1}}, "replan.plan_id", "greater than or equal to 1"),
        ({"replan": {"plan_id": 1, "at": -3}}, "replan.at", "greater than or equal to 0"),
        ({"replan": {"at": 3}}, "replan.plan_id", "Field required"),
        ({"replan": {"plan_id": 1, "at": 0, "changes": {"offline_robots": "A"}}}, "replan.changes.offline_robots",
         "valid list"),
        ({"replan": {"plan_id": 1, "at": 0, "changes": {"add_obstacles": [[1]]}}}, "replan.changes.add_obstacles[0][1]",
         "Field required"),
    ],
)
def test_bad_requests_are_422_naming_the_field_and_change_nothing(jobs_api: Api, body: dict, field: str, needle: str):
    api = jobs_api
    site = import_site(api, table1())
    body_422 = problem(post_plan(api, site["id"], body), 422)
    assert needle in fields(body_422).get(field, ""), body_422
    assert api.client.get(f"/v1/sites/{site['id']}/plans", headers=api.admin).json()["total"] == 0


def test_bad_paths_and_queries_are_named(jobs_api: Api):
    api = jobs_api
    site = import_site(api, table1())
    assert "path.plan_id" in fields(problem(api.client.get("/v1/plans/0", headers=api.admin), 422))
    assert "path.plan_id" in fields(problem(api.client.get("/v1/plans/x/events", headers=api.admin), 422))
    assert "query.status" in fields(problem(api.client.get(f"/v1/sites/{site['id']}/plans", params={"status": "done"},
                                                           headers=api.admin), 422))
    assert "query.limit" in fields(problem(api.client.get(f"/v1/sites/{site['id']}/plans", params={"limit": 0},
                                                          headers=api.admin), 422))
    problem(api.client.get("/v1/plans/999999", headers=api.admin), 404)
    problem(api.client.post("/v1/plans/999999/cancel", headers=api.admin), 404)
    problem(api.client.get("/v1/plans/999999/events", headers=api.admin), 404)
    problem(post_plan(api, 999999), 404)
    problem(api.client.get("/v1/plans/1"), 401)
    problem(api.client.get("/v1/plans/1/events"), 401)


def test_another_managers_plan_is_404(jobs_api: Api):
    api = jobs_api
    alice, bob = api.key("manager", "alice"), api.key("manager", "bob")
    site = import_site(api, table1(), alice)
    plan = post_plan(api, site["id"], headers=alice).json()
    assert plan_of(api, plan["id"], alice)["id"] == plan["id"]
    for method, path in (("GET", f"/v1/plans/{plan['id']}"), ("GET", f"/v1/plans/{plan['id']}/snapshot"),
                         ("GET", f"/v1/plans/{plan['id']}/events"), ("POST", f"/v1/plans/{plan['id']}/cancel"),
                         ("GET", f"/v1/plans/{plan['id']}/replay.html"),
                         ("GET", f"/v1/sites/{site['id']}/plans"), ("POST", f"/v1/sites/{site['id']}/plans")):
        problem(api.client.request(method, path, headers=bob, json={} if method == "POST" else None), 404)
    assert plan_of(api, plan["id"], api.admin)["status"] == "queued"  # admins see every plan; bob cancelled nothing


def test_idempotent_retries_make_one_plan(jobs_api: Api):
    api = jobs_api
    site = import_site(api, table1())
    key = {"Idempotency-Key": "plan-once", **api.admin}
    first = post_plan(api, site["id"], {"options": {"seed": 1}}, headers=key)
    again = post_plan(api, site["id"], {"options": {"seed": 1}}, headers=key)
    assert first.status_code == again.status_code == 202
    assert again.headers.get("idempotent-replayed") == "true" and again.json()["id"] == first.json()["id"]
    assert again.headers["location"] == first.headers["location"] == f"/v1/plans/{first.json()['id']}"
    other = post_plan(api, site["id"], {"options": {"seed": 2}}, headers=key)
    assert "header.idempotency-key" in fields(problem(other, 422))
    assert api.client.get(f"/v1/sites/{site['id']}/plans", headers=api.admin).json()["total"] == 1


def test_defaults_come_from_settings_and_big_sites_skip_cell_explanations(jobs_api: Api):
    api = jobs_api
    site = import_site(api, table1())
    plan = post_plan(api, site["id"], {"options": {"explain_cells": True}}).json()
    assert plan["options"]["time_limit_s"] == api.settings.plan_time_limit_seconds
    assert plan["options"]["adjudication_margin"] == api.settings.llm_adjudication_margin
    assert plan["options"]["explain_cells"] is True
    big = {"site": {"name": "big", "width": 120, "height": 120},
           "robots": [{"name": f"r{i}", "start": [i, 0]} for i in range(101)],
           "tasks": [{"name": f"t{j}", "location": [j % 120, 1 + j // 120]} for j in range(101)]}
    assert 101 * 101 > EXPLAIN_CELLS_MAX
    big_site = import_site(api, big)
    assert post_plan(api, big_site["id"]).json()["options"]["explain_cells"] is False
    asked = post_plan(api, big_site["id"], {"options": {"explain_cells": True, "time_limit_s": 5}}).json()
    assert asked["options"]["explain_cells"] is True and asked["options"]["time_limit_s"] == 5


def test_a_queued_plan_cancels_at_once(jobs_api: Api, start_worker):
    api = jobs_api
    site = import_site(api, table1())
    plan = post_plan(api, site["id"]).json()
    response = api.client.post(f"/v1/plans/{plan['id']}/cancel", headers=api.admin)
    assert response.status_code == 200 and response.json()["status"] == "cancelled"
    assert api.client.post(f"/v1/plans/{plan['id']}/cancel", headers=api.admin).status_code == 200  # again: no-op
    worker = start_worker(api)  # its id is still on the queue: the worker must not run it
    wait_until(lambda: (plan["id"], "skipped") in worker.outcomes, what="the worker to skip the cancelled plan")
    done = plan_of(api, plan["id"])
    assert done["status"] == "cancelled" and done["attempts"] == 0 and done["result"] is None


def test_a_running_plan_cancels_at_its_next_checkpoint(jobs_api: Api, start_worker):
    api = jobs_api
    site = import_site(api, stuck_site())
    plan = post_plan(api, site["id"], {"options": {"time_limit_s": 30, "schedule": "rounds"}}).json()
    start_worker(api)
    wait_until(lambda: plan_of(api, plan["id"])["stage"] == "paths", what="the plan to reach its paths")
    response = api.client.post(f"/v1/plans/{plan['id']}/cancel", headers=api.admin)
    assert response.status_code == 202 and response.json()["cancel_requested"] is True
    done = until_final(api, plan["id"], timeout=10)  # far less than the 30 s the plan would take
    assert done["status"] == "cancelled" and done["result"] is None and done["attempts"] == 1
    finished = post_plan(api, import_site(api, table1())["id"]).json()
    until_final(api, finished["id"])
    body = problem(api.client.post(f"/v1/plans/{finished['id']}/cancel", headers=api.admin), 409)
    assert "already succeeded" in body["detail"]


def test_the_snapshot_holds_when_the_site_changes_after_submission(jobs_api: Api, start_worker):
    api = jobs_api
    site = import_site(api, table1())
    plan = post_plan(api, site["id"]).json()
    robots = api.client.get(f"/v1/sites/{site['id']}/robots", headers=api.admin).json()["data"]
    a = next(r for r in robots if r["name"] == "A")
    assert api.client.delete(f"/v1/sites/{site['id']}/robots/{a['id']}", headers=api.admin).status_code == 204
    assert api.client.post(f"/v1/sites/{site['id']}/robots", json={"name": "Z", "start": [1, 1]},
                           headers=api.admin).status_code == 201
    start_worker(api)
    done = until_final(api, plan["id"])
    assert done["status"] == "succeeded" and done["site_revision"] == site["revision"]
    assert done["result"]["assignment"]["A"] == ["Place Wall Panel"]  # A was deleted after the request
    assert "Z" not in done["result"]["paths"]
    later = until_final(api, post_plan(api, site["id"]).json()["id"])
    assert "A" not in later["result"]["paths"] and "Z" in later["result"]["paths"]
    assert later["site_revision"] > done["site_revision"]


@pytest.mark.parametrize("missing", ["robots", "tasks"])
def test_a_site_without_robots_or_tasks_gives_a_clear_failed_plan(jobs_api: Api, start_worker, missing: str):
    api = jobs_api
    document = table1()
    document[missing] = []
    site = import_site(api, document)
    plan = post_plan(api, site["id"]).json()
    start_worker(api)
    done = until_final(api, plan["id"])
    assert done["status"] == "failed" and done["result"] is None
    error = done["error"]
    assert error["type"] == "urn:hvbta:problem:plan-empty" and error["status"] == 422
    assert f"no {missing}" in error["detail"] and error["instance"] == f"/v1/plans/{plan['id']}"


def test_concurrent_requests_on_one_site_each_make_a_plan_run_once(jobs_api: Api, start_worker):
    api = jobs_api
    site = import_site(api, table1())
    out: list[Any] = []
    lock = threading.Lock()

    def ask(seed: int) -> None:
        response = post_plan(api, site["id"], {"options": {"seed": seed}})
        with lock:
            out.append(response)

    threads = [threading.Thread(target=ask, args=(seed,)) for seed in range(8)]
    for t in threads:
        t.start()
    for t in threads:
        t.join(timeout=60)
    assert sorted(r.status_code for r in out) == [202] * 8
    ids = sorted(r.json()["id"] for r in out)
    assert len(set(ids)) == 8
    start_worker(api)
    start_worker(api)  # two workers on one queue: each plan still runs exactly once
    for plan_id in ids:
        done = until_final(api, plan_id)
        assert done["status"] == "succeeded" and done["attempts"] == 1
    seeds = sorted(plan_of(api, i)["options"]["seed"] for i in ids)
    assert seeds == list(range(8))


def test_replan_from_a_step_of_a_previous_plan(jobs_api: Api, start_worker):
    api = jobs_api
    site = import_site(api, table1())
    start_worker(api)
    first = until_final(api, post_plan(api, site["id"]).json()["id"])
    at = 5  # A and C are on their way; C breaks down, a new robot D joins, a new task comes in
    body = {"replan": {"plan_id": first["id"], "at": at,
                       "changes": {"offline_robots": ["C"], "add_tasks": [{"name": "Sweep", "location": [1, 1]}],
                                   "add_robots": [{"name": "D", "start": [2, 2],
                                                   "capabilities": {"payload_kg": 450, "terrain": "uneven", "reach_m": 2.8}}]}}}
    response = post_plan(api, site["id"], body)
    assert response.status_code == 202, response.text
    replan = response.json()
    assert replan["replan_of"] == first["id"] and replan["replan_at"] == at
    assert replan["changes"]["offline_robots"] == ["C"] and replan["replan_summary"]["added_robots"] == ["D"]
    snapshot = api.client.get(f"/v1/plans/{replan['id']}/snapshot", headers=api.admin).json()
    robots = {r["name"]: r for r in snapshot["robots"]}
    path_a = first["result"]["paths"]["A"]
    assert robots["A"]["start"] == path_a[at][:2] and robots["A"]["start"] != [0, 0]
    assert robots["C"]["status"] == "offline" and robots["C"]["start"] == first["result"]["paths"]["C"][at][:2]
    done = until_final(api, replan["id"])
    assert done["status"] == "succeeded", done["error"]
    assignment = done["result"]["assignment"]
    assert assignment["A"] == ["Place Wall Panel"] and assignment["D"] == ["Transport Module"]
    assert "Sweep" in sum(assignment.values(), [])
    assert done["result"]["paths"]["C"] == [[*robots["C"]["start"], 0]]  # offline: it stays put


def test_replan_rejections(jobs_api: Api, start_worker):
    api = jobs_api
    site = import_site(api, table1())
    other = import_site(api, table1())
    queued = post_plan(api, site["id"]).json()
    body = problem(post_plan(api, site["id"], {"replan": {"plan_id": queued["id"], "at": 0}}), 409)
    assert "has not succeeded" in fields(body)["replan.plan_id"]
    start_worker(api)
    until_final(api, queued["id"])
    wrong_site = problem(post_plan(api, other["id"], {"replan": {"plan_id": queued["id"], "at": 0}}), 422)
    assert f"has no plan {queued['id']}" in fields(wrong_site)["replan.plan_id"]
    cases = [({"offline_robots": ["Q"]}, "replan.changes.offline_robots[0]", "no robot 'Q'"),
             ({"remove_tasks": ["Nope"]}, "replan.changes.remove_tasks[0]", "no task 'Nope'"),
             ({"add_obstacles": [[0, 0]]}, "replan.changes.add_obstacles[0]", "robot 'A' stands"),
             ({"add_robots": [{"name": "E", "start": [5, 3]}]}, "replan.changes.add_robots[0].start", "obstacle"),
             ({"add_tasks": [{"name": "Transport Module", "location": [1, 1]}]}, "replan.changes.add_tasks[0].name",
              "already a task")]
    for changes, field, needle in cases:
        body = problem(post_plan(api, site["id"], {"replan": {"plan_id": queued["id"], "at": 0, "changes": changes}}), 422)
        assert needle in fields(body).get(field, ""), (changes, body)


def test_a_plan_is_accepted_while_the_queue_is_away_and_enqueued_later(jobs_api_sqlite: Api, start_worker):
    from datetime import timedelta

    from fastapi.testclient import TestClient
    from sqlalchemy import update

    from app.api import create_app
    from app.jobs.lease import T
    from app.models import utcnow

    api = jobs_api_sqlite
    away = api.settings.model_copy(update={"queue_url": "redis://127.0.0.1:1/0"})  # nothing listens there
    with TestClient(create_app(away, engine=api.engine)) as client:
        site = client.post("/v1/sites/import", json=table1(), headers=api.admin).json()
        response = client.post(f"/v1/sites/{site['id']}/plans", json={}, headers=api.admin)
    assert response.status_code == 202 and response.json()["status"] == "queued"  # the row is the truth
    plan_id = response.json()["id"]
    with api.engine.begin() as conn:  # as if the heartbeat timeout had passed since
        conn.execute(update(T).where(T.c.id == plan_id).values(enqueued_at=utcnow() - timedelta(seconds=60)))
    start_worker(api)  # its recovery sweep finds the plan missing from the queue and enqueues it
    assert until_final(api, plan_id)["status"] == "succeeded"


def test_the_replay_of_a_succeeded_plan_is_one_offline_html_page(jobs_api: Api, start_worker):
    api = jobs_api
    site = import_site(api, table1())
    plan = post_plan(api, site["id"]).json()
    problem(api.client.get(f"/v1/plans/{plan['id']}/replay.html", headers=api.admin), 409)  # still queued
    start_worker(api)
    assert until_final(api, plan["id"])["status"] == "succeeded"
    page = api.client.get(f"/v1/plans/{plan['id']}/replay.html", headers=api.admin)
    assert page.status_code == 200 and page.headers["content-type"].startswith("text/html")
    html = page.text
    assert html.lstrip().lower().startswith("<!doctype html") and "</html>" in html.lower()
    assert "http://" not in html.replace("http://www.w3.org", "") and "https://" not in html.replace("https://www.w3.org", "")
    assert api.client.get(f"/v1/plans/{plan['id']}/replay.html", headers=api.admin).text == html  # cached, same page
    problem(api.client.get(f"/v1/plans/{plan['id']}/replay.html"), 401)


def test_a_stream_ends_when_its_key_is_revoked(jobs_api: Api):
    """The key is checked on every poll: a revoked key gets one `revoked` event and no more of the plan."""
    api = jobs_api
    crew = api.key("manager", "crew")
    site = import_site(api, table1(), headers=crew)
    plan = post_plan(api, site["id"], {}, headers=crew).json()  # no worker: it stays queued
    key_id = api.client.get("/v1/keys/me", headers=crew).json()["key_id"]
    seen: list[tuple[str | None, dict[str, Any]]] = []
    with api.client.stream("GET", f"/v1/plans/{plan['id']}/events", headers=crew) as stream:
        assert stream.status_code == 200
        name = None
        for line in stream.iter_lines():
            if line.startswith("event:"):
                name = line[6:].strip()
            elif line.startswith("data:"):
                seen.append((name, json.loads(line[5:])))
                if len(seen) == 1:
                    assert api.client.delete(f"/v1/keys/{key_id}", headers=api.admin).status_code == 204
    assert [n for n, _ in seen] == ["plan", "revoked"]
    assert "revoked" in seen[1][1]["detail"]
    problem(api.client.get(f"/v1/plans/{plan['id']}/events", headers=crew), 401)
