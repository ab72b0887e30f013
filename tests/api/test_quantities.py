"""Physical quantities over HTTP: impossible values refused naming the field and writing nothing, declared
ranges, the range in the OpenAPI document, and the attributes route describing each attribute by its kind."""

from __future__ import annotations

import pytest

from tests.api.harness import Api, table1
from tests.api.test_sites import fields, problem


@pytest.fixture
def site(api: Api) -> dict:
    return api.import_table1(api.admin)


def counts(api: Api, site: dict) -> tuple[int, int, int]:
    url = f"/v1/sites/{site['id']}"
    robots = api.client.get(f"{url}/robots", headers=api.admin).json()["total"]
    tasks = api.client.get(f"{url}/tasks", headers=api.admin).json()["total"]
    return robots, tasks, api.client.get(url, headers=api.admin).json()["revision"]


@pytest.mark.parametrize(
    ("path", "body", "field", "needle"),
    [
        ("robots", {"name": "D", "start": [1, 1], "capabilities": {"payload_kg": -500}}, "capabilities.payload_kg",
         "robot 'D': payload_kg: -500 kg is impossible: must be ≥ 0 kg"),
        ("robots", {"name": "D", "start": [1, 1], "capabilities": {"reach_m": "-3 m"}}, "capabilities.reach_m", "must be ≥ 0 m"),
        ("robots/bulk", {"robots": [{"name": "D", "start": [1, 1], "capabilities": {"speed_m_s": -1}}]},
         "robots[0].capabilities.speed_m_s", "-1 m/s is impossible: must be ≥ 0 m/s"),
        ("tasks", {"name": "T", "location": [1, 1], "requirements": {"payload_kg": {"min": -100}}}, "requirements.payload_kg",
         "task 'T': payload_kg: min -100 kg is impossible: must be ≥ 0 kg"),
        ("tasks/bulk", {"tasks": [{"name": "T", "location": [1, 1], "requirements": {"endurance_h": {"max": "-30 min"}}}]},
         "tasks[0].requirements.endurance_h", "max -0.5 h is impossible: must be ≥ 0 h"),
    ],
)
def test_impossible_quantities_are_422_naming_the_field_and_nothing_is_written(api: Api, site: dict, path, body, field, needle):
    before = counts(api, site)
    errors = fields(problem(api.client.post(f"/v1/sites/{site['id']}/{path}", json=body, headers=api.admin), 422))
    assert needle in errors[field], errors
    assert counts(api, site) == before


def test_a_patch_to_an_impossible_value_changes_nothing(api: Api, site: dict):
    url = f"/v1/sites/{site['id']}/robots"
    robot = api.client.get(url, headers=api.admin).json()["data"][0]
    body = {"capabilities": {**robot["capabilities"], "payload_kg": "-2 t"}}
    errors = fields(problem(api.client.patch(f"{url}/{robot['id']}", json=body, headers=api.admin), 422))
    assert "-2000 kg is impossible" in errors["capabilities.payload_kg"]
    assert api.client.get(f"{url}/{robot['id']}", headers=api.admin).json() == robot


def test_an_imported_scenario_with_an_impossible_value_is_refused_whole(api: Api):
    doc = table1()
    doc["robots"][1]["capabilities"]["payload_kg"] = -500
    doc["tasks"][0]["requirements"]["reach_m"] = {"min": -3}
    before = api.client.get("/v1/sites", headers=api.admin).json()["total"]
    errors = fields(problem(api.client.post("/v1/sites/import", json=doc, headers=api.admin), 422))
    assert "must be ≥ 0 kg" in errors["robots[1].capabilities.payload_kg"]
    assert "min -3 m is impossible" in errors["tasks[0].requirements.reach_m"]
    assert api.client.get("/v1/sites", headers=api.admin).json()["total"] == before


def test_declared_ranges_hold_and_a_narrower_range_conflicts_with_existing_robots(api: Api, site: dict):
    url = f"/v1/sites/{site['id']}"
    attrs = {**table1()["attributes"], "lift_t": {"kind": "number", "unit": "t", "min": 0, "max": 40}}
    assert api.client.patch(url, json={"attributes": attrs}, headers=api.admin).status_code == 200
    ok = api.client.post(f"{url}/robots", json={"name": "D", "start": [1, 1], "capabilities": {"lift_t": "12000 kg"}}, headers=api.admin)
    assert ok.status_code == 201, ok.text
    heavy = {"name": "E", "start": [2, 1], "capabilities": {"lift_t": 41}}
    refused = fields(problem(api.client.post(f"{url}/robots", json=heavy, headers=api.admin), 422))
    assert "41 t is impossible: must be ≤ 40 t" in refused["capabilities.lift_t"]
    before = counts(api, site)
    narrow = {**attrs, "lift_t": {"kind": "number", "unit": "t", "max": 10}}
    clash = fields(problem(api.client.patch(url, json={"attributes": narrow}, headers=api.admin), 409))
    assert "12 t is impossible: must be ≤ 10 t" in clash["robots[3].capabilities.lift_t"]
    assert counts(api, site) == before
    reversed_range = {**attrs, "lift_t": {"kind": "number", "min": 5, "max": 1}}
    bad = fields(problem(api.client.patch(url, json={"attributes": reversed_range}, headers=api.admin), 422))
    assert any("min 5 is greater than max 1" in message for message in bad.values()), bad
    rows = {row["name"]: row for row in api.client.get(f"{url}/attributes", headers=api.admin).json()}
    assert (rows["lift_t"]["min"], rows["lift_t"]["max"], rows["lift_t"]["hint"]) == (0, 40, "number, in t, 0 … 40")


def test_the_openapi_document_states_the_ranges(api: Api):
    schemas = api.client.get("/v1/openapi.json").json()["components"]["schemas"]
    number = schemas["NumberAttribute"]["properties"]
    assert {"min", "max"} <= set(number) and {"type": "number"} in number["min"]["anyOf"]
    for model, prop in (("RobotCreate", "capabilities"), ("TaskCreate", "requirements")):
        description = schemas[model]["properties"][prop]["description"]
        assert "payload_kg (number, in kg, ≥ 0)" in description and "speed_m_s (number, in m/s, ≥ 0)" in description
    info = schemas["AttributeInfo"]["properties"]
    assert info["kind"]["enum"] == ["boolean", "number", "ordinal", "set", "text"]
    assert {"min", "max", "hint", "form"} <= set(info)


def test_the_attributes_route_describes_each_attribute_by_its_kind(api: Api, site: dict):
    rows = {row["name"]: row for row in api.client.get(f"/v1/sites/{site['id']}/attributes", headers=api.admin).json()}
    payload = rows["payload_kg"]
    assert (payload["unit"], payload["min"], payload["max"], payload["hint"]) == ("kg", 0, None, "number, in kg, ≥ 0")
    assert payload["form"]["bare_key"] == "min" and payload["form"]["value"]["label"] == "Value (kg)"
    assert [(c["key"], c["label"], c["input"]) for c in payload["form"]["requirement"]] == [
        ("min", "At least (kg)", "quantity"), ("max", "At most (kg)", "quantity")]
    terrain = rows["terrain"]
    assert terrain["hint"] == "level: fixed < flat < uneven" and terrain["form"]["value"]["options"] == ["fixed", "flat", "uneven"]
    assert [c["key"] for c in terrain["form"]["requirement"]] == ["min", "max", "equals"]
    assert rows["tools"]["form"]["bare_key"] == "all_of" and rows["anchoring"]["form"]["requirement"][0]["input"] == "boolean"
    notes = rows["notes"]["form"]
    assert notes["judged"] is False and notes["bare_key"] is None and notes["requirement"][0]["key"] is None
