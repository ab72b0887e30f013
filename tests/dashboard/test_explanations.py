"""Heatmap explanations beyond the rules: a task described only in words keeps the flagged fallback
(no LLM configured) and says why; a plan without cell explanations says so; editing and deleting."""

from __future__ import annotations

import pytest

from tests.dashboard.conftest import Server, Ui
from tests.dashboard.helpers import plan_site, wait_for_status

pytestmark = [pytest.mark.browser, pytest.mark.slow]

WORDS = {"site": {"name": "storm", "width": 6, "height": 4},
         "robots": [{"name": "A", "start": [0, 0], "capabilities": {"payload_kg": 500}, "description": "anchoring robot"},
                    {"name": "B", "start": [5, 3], "capabilities": {"payload_kg": 50}}],
         "tasks": [{"name": "Anchor", "location": [3, 2], "description": "anchor the modules placed today before the storm"},
                   {"name": "Lift", "location": [1, 3], "requirements": {"payload_kg": {"min": 200}}}]}


def test_fallback_cells_and_plans_without_explanations(ui: Ui, server: Server):
    key = server.key()
    site = server.post("/v1/sites/import", key, WORDS)
    with_cells = plan_site(server, key, site["id"])["id"]
    without = plan_site(server, key, site["id"], {"explain_cells": False})["id"]
    result = server.get(f"/v1/plans/{with_cells}", key)["result"]
    assert result["suitability"]["cells"][0][0]["source"] == "fallback"
    page = ui.page
    ui.sign_in(key, f"#/plans/{with_cells}")
    wait_for_status(page, "succeeded")
    cell = page.locator('td.score[data-i="0"][data-j="0"]')
    assert cell.locator(".mark").inner_text() == "≈" and "fallback" in cell.get_attribute("aria-label")
    cell.focus()
    tip = page.locator(".tooltip").inner_text()
    assert "the rules' flagged fallback" in tip and "Undetermined — description" in tip
    assert "the rules cannot judge" in tip and "shared keywords: anchor" in tip
    llm = page.locator("section", has=page.get_by_role("heading", name="LLM stage"))
    assert result["llm"]["reason"] in llm.inner_text()
    page.goto(f"{ui.base}/#/plans/{without}")
    wait_for_status(page, "succeeded")
    page.locator('td.score[data-i="1"][data-j="1"]').focus()
    assert "no per-cell explanations (explain_cells was off)" in page.locator(".tooltip").inner_text()


def test_edit_and_delete(ui: Ui, server: Server):
    key = server.key()
    site = server.post("/v1/sites/import", key, WORDS | {"tasks": WORDS["tasks"] + [
        {"name": "Check", "location": [2, 0], "depends_on": ["Lift"]}]})
    base = f"/v1/sites/{site['id']}"
    page = ui.page
    ui.sign_in(key, f"#/sites/{site['id']}")
    page.locator("tr[data-robot=B]").wait_for()

    # Edit B's payload and status: PATCH, shown in the table and on the map.
    page.get_by_role("button", name="Edit robot B").click()
    form = page.locator("form[data-form=robot]")
    form.get_by_role("group", name="payload_kg", exact=True).get_by_label("Value (kg)").fill("0.3 t")
    form.get_by_label("Status").select_option("offline")
    form.get_by_role("button", name="Save robot").click()
    page.locator("tr[data-robot=B]", has_text="offline").wait_for()
    robot = next(r for r in server.get(f"{base}/robots", key)["data"] if r["name"] == "B")
    assert robot["capabilities"] == {"payload_kg": "0.3 t"} and robot["status"] == "offline"
    assert "offline" in page.locator("svg.site-map g.robot[data-robot=B]").get_attribute("class")

    # Deleting a task others depend on: the dialog names them, and deletes them too.
    page.get_by_role("button", name="Delete task Lift").click()
    dialog = page.get_by_role("dialog")
    assert "Check depends on it and will be deleted too." in dialog.inner_text()
    dialog.get_by_role("button", name="Delete all").click()
    page.locator("tr[data-task=Lift]").wait_for(state="detached")
    assert [t["name"] for t in server.get(f"{base}/tasks", key)["data"]] == ["Anchor"]
    assert page.locator("tr[data-task=Check]").count() == 0

    # A robot, then the whole site from the list.
    page.get_by_role("button", name="Delete robot A").click()
    page.get_by_role("dialog").get_by_role("button", name="Delete robot").click()
    page.locator("tr[data-robot=A]").wait_for(state="detached")
    assert [r["name"] for r in server.get(f"{base}/robots", key)["data"]] == ["B"]
    page.get_by_role("link", name="Sites").first.click()
    page.get_by_role("button", name="Delete site storm").click()
    page.get_by_role("dialog").get_by_role("button", name="Delete site").click()
    page.get_by_text("No sites yet").wait_for()
    assert server.get("/v1/sites", key)["total"] == 0
