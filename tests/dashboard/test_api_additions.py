"""What the API gained for the dashboard: `auth` in GET /v1/health, GET /v1/keys/me (who is calling,
with the role) and GET /v1/sites/{site_id}/attributes (the vocabulary a site's forms offer)."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import pytest

from app.db import create_db_engine, migrate
from app.engine.profiles import DEFAULT_ATTRIBUTES
from tests.api.harness import Api, make_api, table1


@pytest.fixture(scope="module")
def db_url(tmp_path_factory: pytest.TempPathFactory) -> Iterator[str]:
    url = f"sqlite:///{tmp_path_factory.mktemp('additions') / 'hvbta.db'}"
    migrate(url)
    yield url


def harness(db_url: str, tmp_path: Path, **settings) -> Iterator[Api]:
    engine = create_db_engine(db_url)
    try:
        with make_api("sqlite", db_url, engine, tmp_path, **settings) as api:
            yield api
    finally:
        engine.dispose()


@pytest.fixture
def api(db_url: str, tmp_path: Path) -> Iterator[Api]:
    yield from harness(db_url, tmp_path)


def test_health_says_whether_keys_are_needed(api: Api, db_url: str, tmp_path: Path):
    assert api.client.get("/v1/health").json()["auth"] == "on"
    for open_api in harness(db_url, tmp_path, auth="off"):
        body = open_api.client.get("/v1/health").json()
        assert body["auth"] == "off" and body["status"] == "ok"


def test_keys_me_names_the_caller_and_its_role(api: Api):
    manager = api.key("manager", "crew 7")
    me = api.client.get("/v1/keys/me", headers=manager)
    assert me.status_code == 200
    body = me.json()
    assert (body["name"], body["role"], body["auth"]) == ("crew 7", "manager", "on")
    assert isinstance(body["key_id"], int) and set(body) == {"key_id", "name", "role", "auth"}  # never the key
    assert api.client.get("/v1/keys/me", headers=api.admin).json()["role"] == "admin"
    listed = api.client.get("/v1/keys", params={"limit": 1000}, headers=api.admin).json()["data"]
    assert next(k for k in listed if k["id"] == body["key_id"])["name"] == "crew 7"


@pytest.mark.parametrize("headers", [{}, {"Authorization": "Bearer hvbta_nope"}, {"Authorization": "Basic abc"}])
def test_keys_me_without_a_valid_key_is_401(api: Api, headers: dict[str, str]):
    response = api.client.get("/v1/keys/me", headers=headers)
    assert response.status_code == 401
    assert response.headers["content-type"] == "application/problem+json"
    assert response.headers["www-authenticate"] == "Bearer"


def test_keys_me_of_a_revoked_key_is_401(api: Api):
    manager = api.key("manager", "gone")
    key_id = api.client.get("/v1/keys/me", headers=manager).json()["key_id"]
    assert api.client.delete(f"/v1/keys/{key_id}", headers=api.admin).status_code == 204
    assert api.client.get("/v1/keys/me", headers=manager).status_code == 401


def test_keys_me_with_auth_off_is_the_anonymous_admin(db_url: str, tmp_path: Path):
    for api in harness(db_url, tmp_path, auth="off"):
        body = api.client.get("/v1/keys/me").json()
        assert body == {"key_id": None, "name": "anonymous (HVBTA_AUTH=off)", "role": "admin", "auth": "off"}


def test_site_attributes_overlay_the_defaults_with_the_site_declarations(api: Api):
    manager = api.key()
    site = api.import_table1(manager)
    response = api.client.get(f"/v1/sites/{site['id']}/attributes", headers=manager)
    assert response.status_code == 200
    rows = {row["name"]: row for row in response.json()}
    assert set(rows) == set(DEFAULT_ATTRIBUTES) | set(table1()["attributes"])
    terrain = {k: v for k, v in rows["terrain"].items() if k not in ("min", "max", "hint", "form")}  # tests/api/test_quantities.py
    assert terrain == {"name": "terrain", "kind": "ordinal", "description": "", "unit": None,
                       "levels": ["fixed", "flat", "uneven"], "values": None, "declared": True}
    assert rows["payload_kg"]["unit"] == "kg" and rows["payload_kg"]["declared"] is False
    assert rows["tools"]["kind"] == "set" and rows["tools"]["values"] is None
    assert rows["anchoring"]["kind"] == "boolean" and rows["notes"]["kind"] == "text"


def test_site_attributes_of_declared_kinds(api: Api):
    manager = api.key()
    body = {"name": "declared", "width": 3, "height": 3, "attributes": {
        "lift_t": {"kind": "number", "unit": "t"}, "crew": {"kind": "set", "values": ["welder", "rigger"]},
        "permit": {"kind": "boolean", "description": "hot-work permit"}}}
    site = api.client.post("/v1/sites", json=body, headers=manager).json()
    rows = {row["name"]: row for row in api.client.get(f"/v1/sites/{site['id']}/attributes", headers=manager).json()}
    assert rows["lift_t"]["unit"] == "t" and rows["lift_t"]["declared"]
    assert rows["crew"]["values"] == ["welder", "rigger"]
    assert rows["permit"]["description"] == "hot-work permit" and rows["permit"]["kind"] == "boolean"


def test_site_attributes_follow_tenancy_and_reject_bad_ids(api: Api):
    owner = api.key("manager", "owner")
    other = api.key("manager", "other")
    site = api.site(owner)
    assert api.client.get(f"/v1/sites/{site['id']}/attributes", headers=other).status_code == 404
    assert api.client.get(f"/v1/sites/{site['id']}/attributes", headers=api.admin).status_code == 200
    assert api.client.get("/v1/sites/2147483647/attributes", headers=owner).status_code == 404
    for bad in ("0", "abc", "2147483648"):
        response = api.client.get(f"/v1/sites/{bad}/attributes", headers=owner)
        assert response.status_code == 422
        assert response.json()["errors"][0]["field"] == "path.site_id"
    assert api.client.get(f"/v1/sites/{site['id']}/attributes").status_code == 401


def test_the_new_operations_are_in_the_openapi_document(api: Api):
    spec = api.client.get("/v1/openapi.json").json()
    operations = {op["operationId"]: op for path in spec["paths"].values() for op in path.values()}
    assert operations["keys-me"]["responses"]["200"]["content"]["application/json"]["schema"] == {"$ref": "#/components/schemas/Caller"}
    assert "sites-attributes" in operations
    assert "auth" in spec["components"]["schemas"]["Health"]["properties"]


def test_dashboard_choices_are_the_engines_sets(api: Api):
    from app.engine.assignment import DECISIONS
    from app.engine.schedule.rounds import PLANNERS

    assert api.client.get("/v1/dashboard/choices").status_code == 401
    body = api.client.get("/v1/dashboard/choices", headers=api.key("manager", "forms")).json()
    assert [m["value"] for m in body["methods"]] == list(DECISIONS)
    assert body["methods"][0] == {"value": "hybrid", "label": "Hybrid"}
    assert {"value": "majority_judgment", "label": "Majority judgment"} in body["methods"]
    assert body["voting_methods"] == [m for m in DECISIONS if m not in ("hybrid", "optimal")]
    assert [p["value"] for p in body["planners"]] == list(PLANNERS)
    assert [c["value"] for c in body["schedules"]] == ["continuous", "rounds"]  # the default first
    assert body["robot_statuses"] == ["available", "offline"]
    assert body["task_statuses"] == ["pending", "in_progress", "done", "cancelled"]
    assert body["plan_statuses"] == ["queued", "running", "succeeded", "failed", "cancelled"]


def test_dashboard_site_summaries_count_and_keep_tenancy(api: Api):
    north, south = api.key("manager", "north"), api.key("manager", "south")
    doc = table1()
    mine = api.client.post("/v1/sites/import", json=doc, headers=north).json()
    empty = api.client.post("/v1/sites", json={"name": "empty", "width": 3, "height": 3}, headers=north).json()
    theirs = api.client.post("/v1/sites", json={"name": "theirs", "width": 3, "height": 3}, headers=south).json()
    first = api.client.post(f"/v1/sites/{mine['id']}/plans", json={}, headers=north).json()
    latest = api.client.post(f"/v1/sites/{mine['id']}/plans", json={}, headers=north).json()
    page = api.client.get("/v1/dashboard/sites", headers=north).json()
    rows = {row["id"]: row for row in page["data"]}
    assert set(rows) >= {mine["id"], empty["id"]} and theirs["id"] not in rows
    row = rows[mine["id"]]
    assert (row["robots"], row["tasks"], row["obstacles"], row["owner"]) == (3, 2, len(doc["site"]["obstacles"]), "north")
    assert row["last_plan"]["id"] == latest["id"] != first["id"] and row["last_plan"]["status"] in ("queued", "running", "succeeded")
    assert rows[empty["id"]]["last_plan"] is None and rows[empty["id"]]["robots"] == 0
    assert page["total"] == len([r for r in api.client.get("/v1/sites?limit=1000", headers=north).json()["data"]])
    admin = api.client.get("/v1/dashboard/sites?limit=1000", headers=api.admin).json()
    assert {mine["id"], empty["id"], theirs["id"]} <= {r["id"] for r in admin["data"]}
    two = api.client.get("/v1/dashboard/sites?limit=1&offset=1", headers=north).json()
    assert len(two["data"]) == 1 and two["offset"] == 1
    bad = api.client.get("/v1/dashboard/sites?limit=0", headers=north)
    assert bad.status_code == 422 and bad.json()["errors"][0]["field"] == "query.limit"


def test_viewer_token_signs_the_caller_and_a_revoked_key_gets_none(api: Api):
    from app.viewer.tokens import claims

    manager = api.key("manager", "viewer user")
    me = api.client.get("/v1/keys/me", headers=manager).json()
    link = api.client.post("/v1/viewer/token", headers=manager)
    assert link.status_code == 200
    body = link.json()
    assert claims(body["token"]).key_id == me["key_id"]
    assert body["url"] == f"http://127.0.0.1:8080/?token={body['token']}"
    assert api.client.post("/v1/viewer/token").status_code == 401
    api.client.delete(f"/v1/keys/{me['key_id']}", headers=api.admin)
    assert api.client.post("/v1/viewer/token", headers=manager).status_code == 401


def test_viewer_token_with_a_public_url_and_without_keys(db_url: str, tmp_path: Path):
    for public in harness(db_url, tmp_path, viewer_url="https://viewer.example.com/hvbta"):
        body = public.client.post("/v1/viewer/token", headers=public.key("manager", "proxied")).json()
        assert body["url"].startswith("https://viewer.example.com/hvbta/?token=v1.")
    for open_api in harness(db_url, tmp_path, auth="off"):
        assert open_api.client.post("/v1/viewer/token").json() == {"url": "http://127.0.0.1:8080/", "token": None,
                                                                   "expires_at": None}
