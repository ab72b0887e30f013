"""API keys, roles and tenancy: a manager sees only its own sites; another's answers 404."""

from __future__ import annotations

import logging

import pytest

from tests.api.harness import Api, make_api
from tests.api.test_sites import problem


def test_every_route_but_health_needs_a_key(api: Api):
    assert api.client.get("/v1/health").status_code == 200
    spec = api.client.get("/v1/openapi.json").json()
    checked = 0
    for path, operations in spec["paths"].items():
        for method, operation in operations.items():
            if operation["operationId"] == "health-get":
                assert "security" not in operation
                continue
            assert operation["security"] == [{"HTTPBearer": []}], operation["operationId"]
            url = path.replace("{site_id}", "1").replace("{robot_id}", "1").replace("{task_id}", "1").replace("{key_id}", "1")
            for headers in ({}, {"Authorization": "Bearer hvbta_nope"}, {"Authorization": "Basic abc"}):
                response = api.client.request(method, url, headers=headers, json={})
                body = problem(response, 401)
                assert response.headers["www-authenticate"] == "Bearer", operation["operationId"]
                assert body["type"] == "urn:hvbta:problem:unauthorized"
            checked += 1
    assert checked >= 20


def test_revoked_key_stops_working(api: Api):
    created = api.client.post("/v1/keys", json={"name": "crew 7", "role": "manager"}, headers=api.admin)
    assert created.status_code == 201
    key = created.json()
    assert key["key"].startswith("hvbta_") and key["prefix"] == key["key"][:12] and not key["revoked"]
    headers = {"Authorization": f"Bearer {key['key']}"}
    assert api.client.get("/v1/sites", headers=headers).status_code == 200
    listed = api.client.get("/v1/keys", params={"limit": 1000}, headers=api.admin).json()
    mine = next(k for k in listed["data"] if k["id"] == key["id"])
    assert "key" not in mine and "key_hash" not in mine and mine["last_used_at"] is not None
    assert api.client.delete(f"/v1/keys/{key['id']}", headers=api.admin).status_code == 204
    problem(api.client.get("/v1/sites", headers=headers), 401)
    problem(api.client.delete("/v1/keys/999999", headers=api.admin), 404)


@pytest.mark.parametrize("body", [{"name": "x", "role": "owner"}, {"name": "", "role": "admin"}, {"role": "admin"},
                                  {"name": "x", "role": "admin", "key": "mine"}])
def test_bad_key_requests(api: Api, body: dict):
    problem(api.client.post("/v1/keys", json=body, headers=api.admin), 422)


def test_managers_cannot_manage_keys(api: Api):
    manager = api.key("manager")
    for method, url in (("POST", "/v1/keys"), ("GET", "/v1/keys"), ("DELETE", "/v1/keys/1")):
        body = problem(api.client.request(method, url, json={"name": "x", "role": "admin"}, headers=manager), 403)
        assert "admin" in body["detail"]


def test_tenancy(api: Api):
    x, y = api.key("manager", "x"), api.key("manager", "y")
    ys = api.import_table1(y)
    sid = ys["id"]
    robot = api.client.get(f"/v1/sites/{sid}/robots", headers=y).json()["data"][0]
    task = api.client.get(f"/v1/sites/{sid}/tasks", headers=y).json()["data"][0]
    attempts = [
        ("GET", f"/v1/sites/{sid}", None), ("PATCH", f"/v1/sites/{sid}", {"name": "mine"}),
        ("DELETE", f"/v1/sites/{sid}", None), ("GET", f"/v1/sites/{sid}/export", None),
        ("GET", f"/v1/sites/{sid}/robots", None), ("POST", f"/v1/sites/{sid}/robots", {"name": "Z", "start": [2, 2]}),
        ("POST", f"/v1/sites/{sid}/robots/bulk", {"robots": [{"name": "Z", "start": [2, 2]}]}),
        ("GET", f"/v1/sites/{sid}/robots/{robot['id']}", None),
        ("PATCH", f"/v1/sites/{sid}/robots/{robot['id']}", {"status": "offline"}),
        ("DELETE", f"/v1/sites/{sid}/robots/{robot['id']}", None),
        ("GET", f"/v1/sites/{sid}/tasks", None), ("POST", f"/v1/sites/{sid}/tasks", {"name": "Z", "location": [2, 2]}),
        ("POST", f"/v1/sites/{sid}/tasks/bulk", {"tasks": [{"name": "Z", "location": [2, 2]}]}),
        ("GET", f"/v1/sites/{sid}/tasks/{task['id']}", None),
        ("PATCH", f"/v1/sites/{sid}/tasks/{task['id']}", {"priority": 9}),
        ("DELETE", f"/v1/sites/{sid}/tasks/{task['id']}", None),
    ]
    missing = 10**9
    for method, url, body in attempts:
        theirs = api.client.request(method, url, json=body, headers=x)
        absent = api.client.request(method, url.replace(f"/sites/{sid}", f"/sites/{missing}"), json=body, headers=x)
        assert problem(theirs, 404)["detail"] == f"site {sid} not found", (method, url)
        assert problem(absent, 404)["detail"] == f"site {missing} not found"
    assert api.client.get("/v1/sites", headers=x).json() == {"data": [], "total": 0, "limit": 50, "offset": 0}
    assert api.client.get(f"/v1/sites/{sid}/export", headers=y).json()["robots"][0]["status"] == "available"
    assert len(api.client.get(f"/v1/sites/{sid}/tasks", headers=y).json()["data"]) == 2
    admin_view = api.client.get(f"/v1/sites/{sid}", headers=api.admin)
    assert admin_view.status_code == 200 and admin_view.json()["name"] == "table-1"
    assert [s["id"] for s in api.client.get("/v1/sites", headers=y).json()["data"]] == [sid]


def test_auth_off_is_loud_and_open(api_sqlite: Api, tmp_path, caplog):
    with caplog.at_level(logging.WARNING, logger="hvbta.api"):
        with make_api("sqlite", api_sqlite.url, api_sqlite.engine, tmp_path, auth="off") as open_api:
            assert open_api.client.get("/v1/sites").status_code == 200
            assert open_api.client.post("/v1/sites", json={"name": "demo", "width": 3, "height": 3}).status_code == 201
    assert any("HVBTA_AUTH=off" in r.getMessage() for r in caplog.records)


def test_a_cached_page_checks_its_key_and_outlives_the_head_querys_connections(api: Api):
    """A list page served from the page cache still checks its key on every request (revoked: its
    next request is 401). On PostgreSQL the head query's pooled connections may be ended by the
    server at any time: the request in flight is answered all the same (the thread path) and the
    pool replaces them."""
    from sqlalchemy import text

    key = api.client.post("/v1/keys", json={"name": "crew 8", "role": "manager"}, headers=api.admin).json()
    headers = {"Authorization": f"Bearer {key['key']}"}
    site = api.site(headers)
    url = f"/v1/sites/{site['id']}/tasks"
    first = api.client.get(url, headers=headers)
    assert first.status_code == 200
    if api.backend == "postgres":
        for _ in range(2):
            with api.engine.connect() as conn:
                ended = conn.execute(text("SELECT count(pg_terminate_backend(pid)) FROM pg_stat_activity "
                                          "WHERE datname = current_database() AND pid <> pg_backend_pid()")).scalar_one()
            assert ended >= 1
            for _ in range(3):
                again = api.client.get(url, headers=headers)
                assert again.status_code == 200 and again.content == first.content
    problem(api.client.get(url, headers={"Authorization": "Bearer hvbta_nope"}), 401)
    assert api.client.delete(f"/v1/keys/{key['id']}", headers=api.admin).status_code == 204
    problem(api.client.get(url, headers=headers), 401)


@pytest.mark.postgres
def test_a_head_query_held_up_past_its_timeout_is_answered_by_the_thread_path(api_postgres: Api):
    """The head query in the loop gives up after its ``statement_timeout`` (a table locked by another
    transaction); the same query then waits in a worker thread, the request is answered once the lock
    is gone, and the pooled connection that timed out serves the next requests."""
    api = api_postgres
    import threading
    import time

    from sqlalchemy import text

    site = api.site(api.admin)
    url = f"/v1/sites/{site['id']}/tasks"
    assert api.client.get(url, headers=api.admin).status_code == 200
    locked, release = threading.Event(), threading.Event()

    def hold() -> None:
        with api.engine.connect() as conn, conn.begin():
            conn.execute(text("LOCK TABLE api_keys IN ACCESS EXCLUSIVE MODE"))
            locked.set()
            release.wait(10)
            time.sleep(0.3)  # past the head query's 50 ms

    holder = threading.Thread(target=hold)
    holder.start()
    assert locked.wait(10)
    release.set()
    started = time.monotonic()
    held_up = api.client.get(url, headers=api.admin)
    holder.join()
    assert held_up.status_code == 200 and time.monotonic() - started >= 0.2
    for _ in range(3):
        assert api.client.get(url, headers=api.admin).status_code == 200
