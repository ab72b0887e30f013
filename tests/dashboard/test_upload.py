"""Uploads: the paper's Table I as a scenario document (planned: A → Place Wall Panel, C →
Transport Module, B without a task, as in the paper), and a MovingAI .map."""

from __future__ import annotations

import json
import re

import pytest

from tests.conftest import TABLE_1
from tests.dashboard.conftest import Server, Ui
from tests.dashboard.helpers import wait_for_status

pytestmark = [pytest.mark.browser, pytest.mark.slow]


def upload(page, path) -> None:
    form = page.locator("form", has=page.get_by_role("heading", name="Upload a site"))
    form.locator("input[type=file]").set_input_files(str(path))
    form.get_by_role("button", name="Upload").click()


def test_table_1_upload_and_plan(ui: Ui, server: Server, screenshot):
    key = server.key()
    page = ui.page
    ui.sign_in(key)
    upload(page, TABLE_1)
    doc = json.loads(TABLE_1.read_text())
    page.get_by_role("heading", name=doc["site"]["name"], level=1).wait_for()
    site_id = int(re.search(r"#/sites/(\d+)", page.url).group(1))
    assert server.get(f"/v1/sites/{site_id}/export", key)["robots"] == [
        dict(r, type=r.get("type", ""), status="available", description="") for r in doc["robots"]]
    for robot in doc["robots"]:
        assert page.locator(f'tr[data-robot="{robot["name"]}"]').is_visible()
        assert page.locator(f'svg.site-map g.robot[data-robot="{robot["name"]}"]').count() == 1
    for task in doc["tasks"]:
        assert page.locator(f'tr[data-task="{task["name"]}"]').is_visible()
    # The site's own terrain levels drive the requirement editor.
    page.get_by_role("button", name="Edit task Place Wall Panel").click()
    form = page.locator("form[data-form=task]")
    terrain = form.get_by_role("group", name="terrain", exact=True)
    levels = terrain.get_by_label("At least", exact=True).evaluate("el => [...el.options].map((o) => o.textContent)")
    assert levels == ["—", *doc["attributes"]["terrain"]["levels"]]
    assert terrain.get_by_label("At least", exact=True).input_value() == "flat"
    assert form.get_by_role("group", name="payload_kg", exact=True).get_by_label("At least (kg)").input_value() == "400"
    form.get_by_role("button", name="Cancel").click()

    page.get_by_role("button", name="Run a plan").click()
    wait_for_status(page, "succeeded")
    assignment = page.locator("table.assignment")
    assert "Place Wall Panel" in assignment.locator("tr[data-robot=A]").inner_text()
    assert "Transport Module" in assignment.locator("tr[data-robot=C]").inner_text()
    assert assignment.locator("tr[data-robot=B]").count() == 0
    b = page.locator("ul.reasons li[data-robot=B]")
    assert "meets no task's requirements" in b.inner_text()
    # B's heatmap cells are 0 and say why.
    page.locator("table.heatmap-table").scroll_into_view_if_needed()
    page.locator('td.score[data-i="1"][data-j="0"]').hover()
    assert "fails payload_kg 100 kg, needs ≥ 400 kg" in page.locator(".tooltip").inner_text()
    screenshot(page, "heatmap", full_page=False)


def test_movingai_map_upload(ui: Ui, server: Server, tmp_path):
    key = server.key()
    page = ui.page
    ui.sign_in(key)
    path = tmp_path / "room.map"
    path.write_text("type octile\nheight 3\nwidth 4\nmap\n....\n.@@.\n....\n")
    upload(page, path)
    page.get_by_role("heading", name="room", level=1).wait_for()
    site_id = re.search(r"#/sites/(\d+)", page.url).group(1)
    site = server.get(f"/v1/sites/{site_id}?obstacles=cells", key)
    assert (site["width"], site["height"], sorted(site["obstacles"])) == (4, 3, [[1, 1], [2, 1]])
    assert page.locator("svg.site-map path.obstacles").get_attribute("d") == "M1 1h1v1h-1zM2 1h1v1h-1z"
    assert "4 × 3 cells" in page.locator(".meta").inner_text()


def test_yaml_upload_makes_the_same_site_as_json(ui: Ui, server: Server, tmp_path):
    """A YAML scenario document (as ``hvbta scenario generate --out site.yaml`` writes it) is read in
    the page and imported; the export equals the JSON original, so nothing was lost in translation."""
    import yaml

    key = server.key()
    page = ui.page
    ui.sign_in(key)
    doc = json.loads(TABLE_1.read_text())
    doc["site"]["name"] = "Table I from YAML"
    path = tmp_path / "table-1.yaml"
    path.write_text(yaml.safe_dump(doc, sort_keys=False, allow_unicode=True))
    upload(page, path)
    page.get_by_role("heading", name="Table I from YAML", level=1).wait_for()
    site_id = int(re.search(r"#/sites/(\d+)", page.url).group(1))
    from_yaml = server.get(f"/v1/sites/{site_id}/export", key)
    twin = server.post("/v1/sites/import", key, dict(doc, site=dict(doc["site"], name="Table I from JSON")))
    from_json = server.get(f"/v1/sites/{twin['id']}/export", key)
    assert from_yaml["site"].pop("name") == "Table I from YAML" and from_json["site"].pop("name") == "Table I from JSON"
    assert from_yaml == from_json
    assert [r["name"] for r in from_yaml["robots"]] == [r["name"] for r in doc["robots"]]
