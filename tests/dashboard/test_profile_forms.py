"""The profile editor draws each attribute's controls from the API (its kind's `form` and `hint`),
so a site's own declarations show their unit, levels and range; an impossible quantity is refused
in the row of the attribute."""

from __future__ import annotations

import pytest

from tests.dashboard.conftest import Server, Ui
from tests.dashboard.helpers import add_profile_row, choose_mode, click_cell

pytestmark = [pytest.mark.browser, pytest.mark.slow]


def test_rows_follow_the_site_vocabulary_and_show_the_range_message(ui: Ui, server: Server):
    key = server.key()
    site = server.post("/v1/sites", key, {"name": "forms", "width": 6, "height": 4, "attributes": {
        "lift_t": {"kind": "number", "unit": "t", "min": 0, "max": 40},
        "hook": {"kind": "ordinal", "levels": ["single", "twin", "quad"]}}})
    base = f"/v1/sites/{site['id']}"
    rows = {row["name"]: row for row in server.get(f"{base}/attributes", key)}
    ui.sign_in(key, f"#/sites/{site['id']}")
    page = ui.page

    choose_mode(page, "Place a robot")
    click_cell(page, 1, 1)
    robot = page.locator("form[data-form=robot]")
    add_profile_row(robot, "Add a capability", "lift_t", {"Value (t)": "-5"})
    lift = robot.locator("fieldset.profile-row").first  # (the helper's row is the last one, whichever that is)
    assert lift.locator(".kind-note").inner_text() == rows["lift_t"]["hint"] == "number, in t, 0 … 40"
    hook = add_profile_row(robot, "Add a capability", "hook", {"Level": "twin"})
    assert hook.locator(".kind-note").inner_text() == "level: single < twin < quad"
    options = hook.get_by_label("Level", exact=True).evaluate("el => [...el.options].map((o) => o.textContent)")
    assert options == ["—", "single", "twin", "quad"]
    ui.expect(422, f"{base}/robots")
    robot.get_by_role("button", name="Add robot").click()
    lift.locator(".field-error").wait_for()
    assert lift.locator(".field-error").inner_text().endswith("robot 'R1': lift_t: -5 t is impossible: must be ≥ 0 t")
    assert server.get(f"{base}/robots", key)["total"] == 0
    lift.get_by_label("Value (t)", exact=True).fill("12")
    robot.get_by_role("button", name="Add robot").click()
    page.locator("tr[data-robot=R1]").wait_for()
    assert server.get(f"{base}/robots", key)["data"][0]["capabilities"] == {"lift_t": 12, "hook": "twin"}

    choose_mode(page, "Place a task")
    click_cell(page, 4, 2)
    task = page.locator("form[data-form=task]")
    add_profile_row(task, "Add a requirement", "lift_t", {"At least (t)": "10", "At most (t)": "20"})
    add_profile_row(task, "Add a requirement", "hook", {"Exactly": "twin"})
    add_profile_row(task, "Add a requirement", "notes", {"Requirement": "  only at night  "})
    task.get_by_role("button", name="Add task").click()
    page.locator("tr[data-task=T1]").wait_for()
    assert server.get(f"{base}/tasks", key)["data"][0]["requirements"] == {
        "lift_t": {"min": 10, "max": 20}, "hook": {"equals": "twin"}, "notes": "only at night"}
