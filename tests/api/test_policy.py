"""One input policy on both databases: depth, non-finite numbers, NUL, lone surrogates; a failed request writes nothing."""

from __future__ import annotations

import json
import re

import pytest
from fastapi.routing import APIRoute

from app.api.main import ROUTERS
from app.api.routing import PolicyRoute
from app.engine import json_policy
from app.engine.profiles import read_scenario_file
from tests.api.harness import Api, table1
from tests.api.test_sites import problem


def deep(levels: int) -> object:
    value: object = 1
    for _ in range(levels):
        value = {"a": value}
    return value


ROBOT = '{"name": "R", "start": [4, 4], "capabilities": %s}'
TASK = '{"name": "T", "location": [4, 4], "requirements": %s}'
BAD_BODIES = [
    ("robots", ROBOT % json.dumps({"grip": deep(256)}), "capabilities.grip" + ".a" * 62, "nested deeper than 64"),
    ("robots", ROBOT % json.dumps({"grip": deep(64)}), "capabilities.grip" + ".a" * 62, "nested deeper than 64"),
    ("robots", '{"name": "R\\u0000", "start": [4, 4]}', "name", "NUL"),
    ("robots", '{"name": "R", "start": [4, 4], "description": "a\\u0000b"}', "description", "NUL"),
    ("robots", ROBOT % '{"tools": ["drill\\u0000"]}', "capabilities.tools[0]", "NUL"),
    ("robots", ROBOT % '{"to\\u0000ols": ["drill"]}', "capabilities", "key 'to\\x00ols'"),
    ("robots", ROBOT % '{"payload_kg": NaN}', "capabilities.payload_kg", "not a finite number"),
    ("robots", ROBOT % '{"payload_kg": Infinity}', "capabilities.payload_kg", "not a finite number"),
    ("robots", ROBOT % '{"payload_kg": -Infinity}', "capabilities.payload_kg", "not a finite number"),
    ("robots", ROBOT % '{"payload_kg": 1e999}', "capabilities.payload_kg", "not a finite number"),
    ("robots", ROBOT % '{"payload_kg": 123456789012345678901234567890}', "capabilities.payload_kg", "2^53"),
    ("robots", ROBOT % '{"note": "\\ud800"}', "capabilities.note", "surrogate"),
    ("tasks", TASK % '{"payload_kg": {"min": NaN}}', "requirements.payload_kg.min", "not a finite number"),
    ("tasks", TASK % '{"payload_kg": {"min": Infinity}}', "requirements.payload_kg.min", "not a finite number"),
    ("tasks", '{"name": "T", "location": [4, 4], "description": "\\u0000"}', "description", "NUL"),
]


@pytest.mark.parametrize(("kind", "raw", "field", "needle"), BAD_BODIES)
def test_bad_json_values_are_refused_naming_the_field_and_nothing_is_written(api: Api, kind: str, raw: str,
                                                                             field: str, needle: str):
    site = api.import_table1(api.admin)
    base = f"/v1/sites/{site['id']}"
    before = api.client.get(f"{base}/export", headers=api.admin).json()
    response = api.client.post(f"{base}/{kind}", content=raw.encode(),
                               headers=api.admin | {"content-type": "application/json"})
    errors = problem(response, 422)["errors"]
    assert any(e["field"] == field and needle in e["message"] for e in errors), errors
    assert api.client.get(f"{base}/export", headers=api.admin).json() == before  # and the site still works
    assert api.client.get(f"{base}/{kind}", headers=api.admin).status_code == 200
    assert api.client.post(f"{base}/plans", json={"options": {"llm": False}}, headers=api.admin).status_code == 202


def test_bad_values_in_sites_imports_and_patches_are_refused(api: Api):
    json_header = api.admin | {"content-type": "application/json"}
    problem(api.client.post("/v1/sites", content=b'{"name": "a\\u0000", "width": 3, "height": 3}', headers=json_header), 422)
    problem(api.client.post("/v1/sites", content=b'{"name": "a", "width": 3, "height": 3, "cell_size_m": NaN}',
                            headers=json_header), 422)
    doc = json.dumps(table1()).replace('"payload_kg": 500', '"payload_kg": Infinity')
    assert "Infinity" in doc
    body = problem(api.client.post("/v1/sites/import", content=doc.encode(), headers=json_header), 422)
    assert body["errors"][0]["field"] == "robots[0].capabilities.payload_kg"
    site = api.import_table1(api.admin)
    robot = api.client.get(f"/v1/sites/{site['id']}/robots", headers=api.admin).json()["data"][0]
    patch = f"/v1/sites/{site['id']}/robots/{robot['id']}"
    body = problem(api.client.patch(patch, content=b'{"capabilities": {"x": [[[NaN]]]}}', headers=json_header), 422)
    assert body["errors"][0]["field"] == "capabilities.x[0][0][0]"
    assert api.client.get(patch, headers=api.admin).json()["capabilities"] == robot["capabilities"]
    assert api.client.get("/v1/sites", headers=api.admin).json()["total"] >= 1


def test_a_body_too_deep_for_the_parser_is_refused_not_crashed(api_sqlite: Api):
    raw = b"[" * 100_000 + b"]" * 100_000
    body = problem(api_sqlite.client.post("/v1/sites", content=raw, headers=api_sqlite.admin | {"content-type": "application/json"}), 422)
    assert "nested deeper than 64" in body["detail"]


@pytest.mark.parametrize(("url", "field"), [("/v1/sites?name=a%00b", "query.name"),
                                            ("/v1/sites/{id}/tasks?type=%00", "query.type")])
def test_bad_text_in_parameters_is_refused(api: Api, url: str, field: str):
    site = api.site(api.admin)
    body = problem(api.client.get(url.format(id=site["id"]), headers=api.admin), 422)
    assert body["errors"][0]["field"] == field


def test_an_error_after_the_write_rolls_it_back(api: Api, monkeypatch):
    from app.api.routes import robots

    site = api.import_table1(api.admin)
    real = robots.documents.add_robots

    def add_then_fail(*args, **kwargs):
        rows = real(*args, **kwargs)
        rows[0].capabilities = {"bad": deep(300)}  # the answer cannot be made (as with a value too deep to write out)
        return rows

    monkeypatch.setattr(robots.documents, "add_robots", add_then_fail)
    response = api.client.post(f"/v1/sites/{site['id']}/robots", json={"name": "D", "start": [4, 4]}, headers=api.admin)
    problem(response, 500)
    monkeypatch.undo()
    names = [r["name"] for r in api.client.get(f"/v1/sites/{site['id']}/robots", headers=api.admin).json()["data"]]
    assert names == ["A", "B", "C"]
    assert api.client.get(f"/v1/sites/{site['id']}", headers=api.admin).json()["revision"] == site["revision"]


def test_every_route_applies_the_policy():
    routes = [r for router in ROUTERS for r in router.routes if isinstance(r, APIRoute)]
    assert len(routes) >= 20
    assert [r.path for r in routes if not isinstance(r, PolicyRoute)] == []


def test_every_route_module_is_found_and_no_request_matches_two_modules():
    import pkgutil

    from app.api import routes

    found = {router.tags[0] for router in ROUTERS}
    assert {"sites", "robots", "tasks", "plans", "keys", "health", "dashboard", "viewer"} <= found
    assert len(ROUTERS) == len({info.name for info in pkgutil.iter_modules(routes.__path__)})
    clashes = []
    for i, mine in enumerate(ROUTERS):
        for route in (r for r in mine.routes if isinstance(r, APIRoute)):
            sample = re.sub(r"\{[^}]+\}", "1", route.path)
            for j, other in enumerate(ROUTERS):
                clashes += [(route.path, r.path) for r in other.routes if j != i and isinstance(r, APIRoute)
                            and r.methods & route.methods and r.path_regex.match(sample)]
    assert clashes == []


def test_scenario_files_keep_the_same_policy(tmp_path):
    path = tmp_path / "bad.json"
    path.write_text(json.dumps(table1()).replace('"payload_kg": 500', '"payload_kg": NaN'))
    with pytest.raises(json_policy.PolicyError, match=r"robots\[0\].capabilities.payload_kg: nan is not a finite number"):
        read_scenario_file(path)
    yaml_path = tmp_path / "bad.yaml"
    yaml_path.write_text("site: {name: \"a\\0\", width: 2, height: 2}\n")
    with pytest.raises(json_policy.PolicyError, match="site.name: contains a NUL"):
        read_scenario_file(yaml_path)


def test_the_policy_itself():
    assert json_policy.problems({"a": [1, 2.5, "x", True, None]}) == []
    assert json_policy.problems(deep(64)) == []
    assert json_policy.problems(deep(65)) == [(("a",) * 64, "nested deeper than 64 levels")]
    assert [loc for loc, _ in json_policy.problems({"b": [float("nan"), float("inf")], "c": "\x00"})] == [("b", 0), ("b", 1), ("c",)]
    with pytest.raises(json_policy.PolicyError, match="nested deeper"):
        json_policy.loads("[" * 5000 + "]" * 5000)
    with pytest.raises(json.JSONDecodeError):
        json_policy.loads("{not json")


def test_a_path_of_another_shape_is_never_one_a_route_matches(api: Api):
    """The shape check before a route's regular expression only turns away paths the expression would refuse:
    every route's path with its parameters filled in (and altered: a segment more or fewer, other text
    around it) is matched by the same routes with and without the check."""
    from starlette.routing import Match, Route

    from app.api.routing import PathShape

    routes = [r for r in api.app.routes if isinstance(r, PolicyRoute)]
    paths = set()
    for route in routes:
        for value in ("1", "2147483647", "me", "bulk", "a b", "é"):
            filled = re.sub(r"\{[^}]+\}", value, route.path)
            paths |= {filled, filled + "/", filled + "/x", filled.rsplit("/", 1)[0], "/x" + filled, filled + "x",
                      filled.replace("/v1/", "/v2/"), filled.replace("/", "//", 2)}
    for path in sorted(paths):
        scope = {"type": "http", "path": path, "root_path": "", "method": "GET"}
        with_check = [r.path for r in routes if r.matches(scope)[0] is not Match.NONE]
        without = [r.path for r in routes if Route.matches(r, scope)[0] is not Match.NONE]
        assert with_check == without, path
    assert PathShape.of("/v1/sites/{site_id}/tasks") == PathShape(4, "/v1/sites/", "/tasks")
    assert PathShape.of("/files/{rest:path}") is None
    under = {"type": "http", "path": "/api/v1/health", "root_path": "/api", "method": "GET"}
    assert [r.path for r in routes if r.matches(under)[0] is Match.FULL] == ["/v1/health"]
