"""Editing a site as a manager does it: obstacles drawn as rectangles (one revision each, by mouse and by
keyboard), forms that keep what was typed when the map is clicked, errors that go when the field is fixed,
robot and task tables with filter, sorting and pages, unique labels with the full names beside the map,
storeys and the selected task's arrows; the sites list with counts, the latest plan and the owner.
Desktop 1440 × 900 and phone 390 × 844."""

from __future__ import annotations

import pytest

from tests.dashboard.conftest import PHONE, Server, Ui
from tests.dashboard.helpers import cell_point, choose_mode, click_cell, construction, no_page_overflow, planned

pytestmark = [pytest.mark.browser, pytest.mark.slow]


def drag(page, start: tuple[int, int], end: tuple[int, int]) -> None:
    page.mouse.move(*cell_point(page, *start))
    page.mouse.down()
    page.mouse.move(*cell_point(page, *end), steps=4)
    page.mouse.up()


def test_obstacles_are_drawn_as_rectangles_one_revision_each(ui: Ui, server: Server, screenshot):
    key = server.key("manager", "yard crew")
    site = server.post("/v1/sites/import", key, {"site": {"name": "yard", "width": 12, "height": 8},
                                                 "robots": [{"name": "R1", "start": [0, 0]}]})
    base = f"/v1/sites/{site['id']}"
    page = ui.page
    patches: list[str] = []
    page.on("request", lambda r: patches.append(r.url) if r.method == "PATCH" else None)
    ui.sign_in(key, f"#/sites/{site['id']}")
    page.locator("tr[data-robot=R1]").wait_for()
    choose_mode(page, "Draw obstacles")
    drag(page, (3, 2), (6, 4))  # 4 × 3 cells
    page.locator(".meta", has_text="· 12 obstacles ·").wait_for()
    after = server.get(base + "?obstacles=cells", key)
    assert sorted(map(tuple, after["obstacles"])) == [(x, y) for x in range(3, 7) for y in range(2, 5)]
    assert after["revision"] == site["revision"] + 1 and len(patches) == 1
    assert "Cells 3, 2 to 6, 4: 12 obstacles added" in page.locator(".map-readout").inner_text()
    screenshot(page, "obstacles", full_page=False)

    drag(page, (4, 3), (8, 3))  # starts on an obstacle: removes the obstacles it covers
    page.locator(".meta", has_text="· 9 obstacles ·").wait_for()
    assert server.get(base, key)["revision"] == site["revision"] + 2 and len(patches) == 2

    # By keyboard: Enter at one corner, move, Enter at the other.
    page.locator("svg.site-map").focus()
    page.keyboard.press("Home")
    for _ in range(9):
        page.keyboard.press("ArrowRight")
    page.keyboard.press("Enter")
    page.keyboard.press("ArrowRight")
    page.keyboard.press("ArrowDown")
    page.keyboard.press("Enter")
    page.locator(".meta", has_text="· 13 obstacles ·").wait_for()
    assert {(9, 0), (10, 0), (9, 1), (10, 1)} <= set(map(tuple, server.get(base + "?obstacles=cells", key)["obstacles"]))

    # Over the robot: the API refuses, says why under the map, nothing changes.
    ui.expect(409, base)
    drag(page, (0, 0), (1, 1))
    page.locator(".map-errors").get_by_text("robot 'R1': start cell [0, 0] is an obstacle").wait_for()
    assert server.get(base, key)["obstacle_count"] == 13


def test_forms_keep_what_was_typed_and_errors_go_when_fixed(ui: Ui, server: Server):
    key = server.key()
    site = server.post("/v1/sites", key, {"name": "forms", "width": 8, "height": 6, "obstacles": [[5, 5]]})
    page = ui.page
    ui.sign_in(key, f"#/sites/{site['id']}")
    page.get_by_role("heading", name="forms", level=1).wait_for()
    choose_mode(page, "Place a task")
    click_cell(page, 1, 1)
    form = page.locator("form[data-form=task]")
    form.get_by_label("Name", exact=True).fill("Pour slab")
    form.get_by_label("Duration (steps)").fill("7")
    click_cell(page, 4, 2)  # a typed form is not thrown away: the click moves its location
    assert form.get_by_label("Name", exact=True).input_value() == "Pour slab"
    assert form.get_by_label("Duration (steps)").input_value() == "7"
    cell = form.locator("fieldset.cell-fields")
    assert (cell.get_by_label("x").input_value(), cell.get_by_label("y").input_value()) == ("4", "2")
    choose_mode(page, "Inspect")
    click_cell(page, 5, 5)  # in Inspect mode too
    assert cell.get_by_label("x").input_value() == "5" and form.get_by_label("Name", exact=True).input_value() == "Pour slab"

    ui.expect(422, f"/v1/sites/{site['id']}/tasks")
    form.get_by_role("button", name="Add task").click()
    error = cell.locator(".field-error")
    error.wait_for()
    assert "is an obstacle" in error.inner_text()
    assert cell.get_by_label("x").get_attribute("aria-invalid") == "true"
    click_cell(page, 6, 5)  # the map fixes the field: the message goes at once
    error.wait_for(state="detached")
    assert cell.get_by_label("x").get_attribute("aria-invalid") is None
    assert form.locator(".form-errors").is_hidden()
    form.get_by_role("button", name="Add task").click()
    page.locator("tr[data-task='Pour slab']").wait_for()
    assert server.get(f"/v1/sites/{site['id']}/tasks", key)["data"][0]["location"] == [6, 5]


def test_robot_and_task_tables_filter_sort_and_page(ui: Ui, server: Server, screenshot):
    key = server.key()
    site = server.post("/v1/sites/import", key, construction(storey=True))
    page = ui.page
    ui.sign_in(key, f"#/sites/{site['id']}")
    tasks = page.locator("section", has=page.locator("#tasks-title"))
    tasks.locator("tbody tr").first.wait_for()
    assert tasks.locator("tbody tr").count() == 25
    assert tasks.locator("caption").inner_text() == "61 tasks, 1–25"
    tasks.get_by_role("button", name="Next").click()
    assert tasks.locator("caption").inner_text() == "61 tasks, 26–50"
    tasks.get_by_label("Filter tasks").fill("Weld joint")
    doc = construction(storey=True)["tasks"]
    matching = [t for t in doc if "Weld joint" in t["name"] or any("Weld joint" in d for d in t.get("depends_on", []))]
    assert tasks.locator("caption").inner_text() == f"{len(matching)} of 61 tasks match “weld joint”, 1–{len(matching)}"
    assert tasks.locator("tbody th").all_inner_texts() == [t["name"] for t in matching]
    tasks.get_by_label("Filter tasks").fill("")
    tasks.get_by_role("button", name="Duration").click()
    durations = [int(x) for x in tasks.locator("tbody tr td.num").all_inner_texts()[::2]]
    assert durations == sorted(durations)
    assert tasks.locator("th[aria-sort=ascending]").inner_text().startswith("Duration")
    tasks.get_by_role("button", name="Duration").click()
    assert tasks.locator("th[aria-sort=descending]").count() == 1
    robots = page.locator("section", has=page.locator("#robots-title"))
    robots.get_by_label("Filter robots").fill("crane")
    assert robots.locator("tbody th").all_inner_texts() == ["crane-01", "crane-02", "crane-03"]
    height = page.evaluate("document.documentElement.scrollHeight")
    assert height < 5000, f"the site page is {height} px tall"

    # Labels: unique, the full names beside the map; one storey stack; arrows for the selected task only.
    page.get_by_text("Names on the map").click()
    labels = page.locator(".map-key .key-label").all_inner_texts()
    assert len({x.lower() for x in labels}) == len(labels) == 30 + 61
    svg = page.locator("svg.site-map")
    assert svg.locator("g.task.stacked").count() == 1 and svg.locator("line.dependency").count() == 0
    page.locator(".map-key button[data-task='Fasten M001']").click()
    fasten = next(t for t in construction()["tasks"] if t["name"] == "Fasten M001")
    dependants = [t for t in construction()["tasks"] if "Fasten M001" in t.get("depends_on", [])]
    assert svg.locator("line.dependency").count() == len(fasten["depends_on"]) + len(dependants)
    assert page.locator("form[data-form=task] h2").inner_text() == "Task Fasten M001"
    page.locator("svg.site-map").scroll_into_view_if_needed()
    screenshot(page, "site", full_page=False)
    page.get_by_role("button", name="Zoom in").click()
    page.get_by_role("button", name="Zoom in").click()
    assert svg.locator("text.label:not(.too-small)").count() > 0.9 * (30 + 60)  # labels readable when zoomed


def test_the_sites_list_has_counts_the_latest_plan_and_the_owner(ui: Ui, server: Server, screenshot):
    key = server.key("manager", "north crew")
    site, plan = planned(server, key, construction())
    server.post("/v1/sites", key, {"name": "empty lot", "width": 5, "height": 5})
    page = ui.page
    ui.sign_in(key)
    row = page.locator(f"tr[data-site='{site['id']}']")
    row.wait_for()
    cells = row.locator("td").all_inner_texts()
    assert cells[:4] == ["26 × 23", "30", "60", str(site["obstacle_count"])]
    assert cells[4].startswith(f"Plan {plan['id']} succeeded") and cells[5] == "north crew"
    assert "none yet" in page.locator("tr", has=page.get_by_role("link", name="empty lot")).inner_text()
    assert "Revision" not in page.locator("table.sites thead").inner_text()
    row.get_by_role("link", name=f"Plan {plan['id']}").click()
    page.wait_for_url(f"**/#/plans/{plan['id']}")
    page.go_back()
    page.locator("table.sites").wait_for()
    screenshot(page, "sites", full_page=False)


def test_site_editing_on_a_phone(phone_ui: Ui, server: Server, screenshot):
    key = server.key()
    site = server.post("/v1/sites/import", key, construction())
    page = phone_ui.page
    phone_ui.sign_in(key)
    page.locator("table.sites").wait_for()
    no_page_overflow(page, PHONE["width"])
    screenshot(page, "phone-sites", full_page=False)
    page.get_by_role("link", name=site["name"]).tap()
    page.locator("section", has=page.locator("#tasks-title")).locator("tbody tr").first.wait_for()
    no_page_overflow(page, PHONE["width"])
    svg = page.locator("svg.site-map")
    shown = svg.locator("text.label:not(.too-small)").count()
    for _ in range(3):
        page.get_by_role("button", name="Zoom in").tap()
    assert svg.locator("text.label:not(.too-small)").count() > shown  # labels on the phone once zoomed in
    no_page_overflow(page, PHONE["width"])  # the zoomed map scrolls in its own box
    page.locator(".map-scroll").evaluate("el => { el.scrollLeft = el.scrollWidth * 0.45; el.scrollTop = el.scrollHeight * 0.3; }")
    page.locator(".map-tools").scroll_into_view_if_needed()
    screenshot(page, "phone-site", full_page=False)
    page.get_by_role("button", name="Zoom out").tap()
    page.get_by_role("button", name="Zoom out").tap()
    page.get_by_role("button", name="Zoom out").tap()
    choose_mode(page, "Place a robot")
    page.touchscreen.tap(*cell_point(page, 2, 2))
    form = page.locator("form[data-form=robot]")
    assert form.locator("fieldset.cell-fields").get_by_label("x").input_value() == "2"
    page.get_by_text("Names on the map").tap()
    assert page.locator(".map-key .key-label").count() == 90
    no_page_overflow(page, PHONE["width"])
