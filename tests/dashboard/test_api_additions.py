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
