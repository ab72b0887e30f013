"""Sites over HTTP: create (cells or MovingAI map), list, get, update, delete, import, export."""

from __future__ import annotations

import base64

import pytest

from app.engine.profiles import load_scenario
from tests.api.harness import Api, table1

PROBLEM = "application/problem+json"


def problem(response, status: int) -> dict:
    assert response.status_code == status, response.text
    assert response.headers["content-type"] == PROBLEM
    body = response.json()
    assert body["status"] == status and body["title"]
    return body


def fields(body: dict) -> dict[str, str]:
    return {e["field"]: e["message"] for e in body.get("errors", [])}


def test_create_get_list_update_delete(api: Api):
    me = api.key("manager")
    site = api.site(me, name="north yard")
    assert (site["width"], site["height"], site["obstacles"], site["cell_size_m"]) == (10, 10, [[5, 5]], 1.0)
    assert site["created_at"].endswith(("Z", "+00:00"))
    got = api.client.get(f"/v1/sites/{site['id']}", headers=me, params={"obstacles": "cells"}).json()
    assert got == site
    compact = api.client.get(f"/v1/sites/{site['id']}", headers=me).json()  # cell (5, 5): i = 55, byte 6, bit 0
    assert compact["obstacle_count"] == 1 and compact["obstacles"] is None
    assert compact["obstacle_bitmap"] == base64.b64encode(bytes([0] * 6 + [1] + [0] * 6)).decode()
    api.site(me, name="south yard")
    page = api.client.get("/v1/sites", params={"limit": 1, "offset": 1}, headers=me).json()
    assert page["total"] == 2 and [s["name"] for s in page["data"]] == ["south yard"]
    named = api.client.get("/v1/sites", params={"name": "north yard"}, headers=me).json()
    assert named["total"] == 1 and named["data"][0]["id"] == site["id"]
    assert "obstacles" not in page["data"][0] and page["data"][0]["obstacle_count"] == 1
    changed = api.client.patch(f"/v1/sites/{site['id']}", json={"name": "N", "obstacles": [[1, 1]]}, headers=me,
                               params={"obstacles": "cells"})
    assert changed.status_code == 200, changed.text
    assert changed.json()["name"] == "N" and changed.json()["obstacles"] == [[1, 1]]
    assert changed.json()["revision"] == site["revision"] + 1
    assert api.client.delete(f"/v1/sites/{site['id']}", headers=me).status_code == 204
    problem(api.client.get(f"/v1/sites/{site['id']}", headers=me), 404)


def test_create_from_movingai_map(api: Api):
    text = "type octile\nheight 3\nwidth 4\nmap\n..@.\nT...\n....\n"
    site = api.site(api.admin, name="mapped", width=None, height=None, obstacles=[], map=text)
    assert (site["width"], site["height"]) == (4, 3)
    assert sorted(site["obstacles"]) == [[0, 1], [2, 0]]


@pytest.mark.parametrize(
    ("body", "field", "needle"),
    [
        ({"obstacles": [[10, 0]]}, "obstacles[0]", "outside the 10×10 grid"),
        ({"width": 0}, "width", "greater than or equal to 1"),
        ({"width": 3000}, "width", "limit 2048"),
        ({"width": None, "height": None, "obstacles": [], "map": "type octile\nheight 2\nwidth 3\nmap\n...\n"}, "map", "row 1"),
        ({"map": "type octile\nheight 10\nwidth 10\nmap\n" + "..........\n" * 10}, "map", "not obstacles and map"),
        ({"map": "type octile\nheight 1\nwidth 1\nmap\n.\n", "obstacles": []}, "width", "width 10 disagrees with the map's 1"),
        ({"obstacles": [], "obstacle_bitmap": "AAAA"}, "obstacle_bitmap", "has 13 bytes, not 3"),
        ({"obstacles": [], "obstacle_bitmap": "not base64!"}, "obstacle_bitmap", "not base64"),
        ({"width": None, "height": None, "obstacles": []}, "width", "width is required (or give map)"),
        ({"width": True}, "width", "valid integer"),
        ({"obstacles": [[True, 1]]}, "obstacles[0][0]", "valid integer"),
        ({"attributes": {"colour": {"kind": "rainbow"}}}, "attributes.colour", "rainbow"),
        ({"cell_size_m": -1}, "cell_size_m", "greater than 0"),
        ({"colour": "red"}, "colour", "Extra inputs"),
        ({"name": ""}, "name", "at least 1 character"),
        ({"obstacles": "everywhere"}, "obstacles", "valid list"),
    ],
)
def test_bad_sites_are_rejected_naming_the_field(api: Api, body: dict, field: str, needle: str):
    me = api.key("manager")
    base = {"name": "yard", "width": 10, "height": 10, "obstacles": [[5, 5]]}
    response = api.client.post("/v1/sites", json={**base, **body}, headers=me)
    errors = problem(response, 422)["errors"]
    assert any(e["field"] == field and needle in e["message"] for e in errors), errors
    assert api.client.get("/v1/sites", headers=me).json()["total"] == 0


def test_grid_limit_and_body_limit_are_configurable(api: Api, tmp_path):
    from tests.api.harness import make_api

    with make_api(api.backend, api.url, api.engine, tmp_path, max_grid_cells_per_side=64, max_body_bytes=2000) as small:
        errors = problem(small.client.post("/v1/sites", json={"name": "x", "width": 65, "height": 2}, headers=small.admin), 422)["errors"]
        assert fields({"errors": errors})["width"] == "width 65 is larger than the limit 64"
        doc = {"site": {"name": "x", "width": 2, "height": 100}}
        imported = fields(problem(small.client.post("/v1/sites/import", json=doc, headers=small.admin), 422))
        assert imported == {"site.height": "height 100 is larger than the limit 64"}
        big = {"name": "x", "width": 60, "height": 60, "obstacles": [[i % 60, i // 60] for i in range(400)]}
        body = problem(small.client.post("/v1/sites", json=big, headers=small.admin), 413)
        assert "2000 bytes" in body["detail"]
        def chunks():
            yield b'{"name": "x", "width": 60, "height": 60, "obstacles": ['
            yield b"[1, 1]," * 400
            yield b"[2, 2]]}"
        streamed = small.client.post("/v1/sites", content=chunks(), headers=small.admin | {"content-type": "application/json"})
        problem(streamed, 413)
    assert api.client.get("/v1/sites", params={"name": "x"}, headers=api.admin).json()["total"] == 0


def test_import_export_round_trip(api: Api):
    me = api.key("manager")
    site = api.import_table1(me)
    assert site["attributes"]["terrain"]["levels"] == ["fixed", "flat", "uneven"]
    exported = api.client.get(f"/v1/sites/{site['id']}/export", headers=me)
    assert exported.status_code == 200
    assert exported.json() == load_scenario(table1()).document()
    robots = api.client.get(f"/v1/sites/{site['id']}/robots", headers=me).json()
    assert [r["name"] for r in robots["data"]] == ["A", "B", "C"]
    again = api.client.post("/v1/sites/import", json=exported.json(), headers=me)
    assert again.status_code == 201
    assert api.client.get(f"/v1/sites/{again.json()['id']}/export", headers=me).json() == exported.json()


def test_import_is_all_or_nothing(api: Api):
    me = api.key("manager")
    doc = table1()
    doc["tasks"][1]["location"] = [5, 4]
    doc["robots"][2]["capabilities"]["reach_m"] = "3 parsecs"
    doc["robots"][1]["start"] = [0, 0]
    errors = fields(problem(api.client.post("/v1/sites/import", json=doc, headers=me), 422))
    assert "obstacle" in errors["tasks[1].location"]
    assert "parsecs" in errors["robots[2].capabilities.reach_m"]
    assert errors["robots[1].start"] == "robot 'B': start [0, 0] is taken by robot 'A'"
    doc = table1()
    doc["attributes"]["colour"] = {"kind": "rainbow"}
    errors = fields(problem(api.client.post("/v1/sites/import", json=doc, headers=me), 422))
    assert "rainbow" in errors["attributes.colour"]
    assert api.client.get("/v1/sites", headers=me).json()["total"] == 0


def test_update_that_strands_a_robot_is_a_conflict(api: Api):
    me = api.key("manager")
    site = api.import_table1(me)
    response = api.client.patch(f"/v1/sites/{site['id']}", json={"obstacles": [[0, 0]]}, headers=me)
    body = problem(response, 409)
    assert fields(body) == {"robots[0].start": "robot 'A': start cell [0, 0] is an obstacle"}
    shrink = problem(api.client.patch(f"/v1/sites/{site['id']}", json={"width": 11}, headers=me), 409)
    assert "robots[2].start" in fields(shrink)
    bad = problem(api.client.patch(f"/v1/sites/{site['id']}", json={"width": 0}, headers=me), 422)
    assert "width" in fields(bad)
    attrs = {"terrain": {"kind": "ordinal", "levels": ["low", "high"]}}
    clash = problem(api.client.patch(f"/v1/sites/{site['id']}", json={"attributes": attrs}, headers=me), 409)
    assert "robots[0].capabilities.terrain" in fields(clash)
    assert api.client.get(f"/v1/sites/{site['id']}/export", headers=me).json() == load_scenario(table1()).document()


def test_delete_site_deletes_its_robots_and_tasks(api: Api):
    from sqlmodel import Session, select

    from app.models import Robot, Task

    site = api.import_table1(api.admin)
    assert api.client.delete(f"/v1/sites/{site['id']}", headers=api.admin).status_code == 204
    with Session(api.engine) as session:
        assert session.exec(select(Robot).where(Robot.site_id == site["id"])).all() == []
        assert session.exec(select(Task).where(Task.site_id == site["id"])).all() == []


def test_revision_rises_once_per_change_even_from_stale_copies(api: Api):
    from sqlmodel import Session

    from app import documents
    from app.models import Site

    site_id = api.site(api.admin)["id"]
    with Session(api.engine, expire_on_commit=False) as a, Session(api.engine, expire_on_commit=False) as b:
        site_a, site_b = a.get(Site, site_id), b.get(Site, site_id)
        a.commit()
        b.commit()
        assert site_a.revision == site_b.revision == 1
        for session, site in ((a, site_a), (b, site_b)):  # b's copy still says 1
            documents.touch(site)
            session.add(site)
            session.commit()
        assert site_b.revision == 3
    assert api.client.get(f"/v1/sites/{site_id}", headers=api.admin).json()["revision"] == 3
