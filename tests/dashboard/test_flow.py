"""A new site manager, in the browser only: a site, two robots and two tasks placed on the map,
a plan run by the worker, its assignment, heatmap, votes, Gantt chart, replay and a re-plan."""

from __future__ import annotations

import re

import pytest

from tests.dashboard.conftest import Server, Ui
from tests.dashboard.helpers import WAIT_MS, click_cell, place_robot, place_task, wait_for_status

pytestmark = [pytest.mark.browser, pytest.mark.slow]


def test_new_user_builds_a_site_and_plans_it(ui: Ui, server: Server):
    page = ui.page
    key = server.key("manager", "crew 7")
    ui.sign_in(key)
    caller = page.get_by_test_id("caller")
    assert "crew 7" in caller.inner_text() and "manager" in caller.inner_text()
    page.get_by_text("No sites yet").wait_for()

    # A site by the form.
    form = page.locator("form", has=page.get_by_role("heading", name="New site"))
    form.get_by_label("Name").fill("yard")
    form.get_by_label("Width (cells)").fill("8")
    form.get_by_label("Height (cells)").fill("6")
    form.get_by_label("Obstacle cells").fill("3,2; 3,3")
    form.get_by_role("button", name="Create site").click()
    page.get_by_role("heading", name="yard", level=1).wait_for()
    site_id = int(re.search(r"#/sites/(\d+)", page.url).group(1))

    # Two robots: one by a click, one by the keyboard (focus the map, arrows, Enter).
    place_robot(page, (0, 0), {"payload_kg": {"Value (kg)": "500"}})
    page.locator("tr[data-robot=R1]").wait_for()
    page.get_by_role("radio", name="Place a robot").check()
    page.locator("svg.site-map").focus()
    for _ in range(7):
        page.keyboard.press("ArrowRight")
    for _ in range(5):
        page.keyboard.press("ArrowDown")
    assert "Cell 7, 5: free" in page.locator(".map-readout").inner_text()
    page.keyboard.press("Enter")
    robot_form = page.locator("form[data-form=robot]")
    assert robot_form.locator("fieldset.cell-fields").get_by_label("x").input_value() == "7"
    assert robot_form.locator("fieldset.cell-fields").get_by_label("y").input_value() == "5"
    robot_form.get_by_role("button", name="Add a capability").click()
    row = robot_form.locator("fieldset.profile-row").last
    row.get_by_label("Attribute", exact=True).fill("payload_kg")
    row.get_by_label("Attribute", exact=True).press("Tab")
    row.get_by_label("Value (kg)").fill("100")
    robot_form.get_by_role("button", name="Add robot").click()
    page.locator("tr[data-robot=R2]").wait_for()

    # Two tasks; T2 depends on T1 (an arrow on the map).
    place_task(page, (5, 1), {"payload_kg": {"At least (kg)": "400"}}, duration="3")
    page.locator("tr[data-task=T1]").wait_for()
    place_task(page, (1, 4), {"payload_kg": {"At least (kg)": "50"}}, duration="2", depends_on=("T1",))
    page.locator("tr[data-task=T2]").wait_for()
    assert page.locator("svg.site-map g.robot").count() == 2
    assert page.locator("svg.site-map g.task").count() == 2
    assert page.locator("svg.site-map line.dependency").count() == 0  # arrows only for the selected task
    page.get_by_text("Names on the map").click()
    page.locator(".map-key button[data-task=T2]").click()  # selects T2 and opens it
    assert page.locator("svg.site-map line.dependency").count() == 1
    assert page.locator("form[data-form=task] h2").inner_text() == "Task T2"
    page.locator("form[data-form=task]").get_by_role("button", name="Cancel").click()
    robots = server.get(f"/v1/sites/{site_id}/robots", key)["data"]
    assert [(r["name"], r["start"], r["capabilities"]) for r in robots] == [
        ("R1", [0, 0], {"payload_kg": 500}), ("R2", [7, 5], {"payload_kg": 100})]
    tasks = server.get(f"/v1/sites/{site_id}/tasks", key)["data"]
    assert [(t["name"], t["location"], t["duration"], t["depends_on"], t["requirements"]) for t in tasks] == [
        ("T1", [5, 1], 3, [], {"payload_kg": {"min": 400}}), ("T2", [1, 4], 2, ["T1"], {"payload_kg": {"min": 50}})]

    # A plan: the worker thread runs it; the page follows its events.
    page.get_by_role("button", name="Run a plan").click()
    page.wait_for_url(re.compile(r"#/plans/\d+$"))
    plan_id = int(page.url.rsplit("/", 1)[1])
    wait_for_status(page, "succeeded")
    plan = server.get(f"/v1/plans/{plan_id}", key)
    result = plan["result"]
    assert result["assignment"]["R1"][0] == "T1"  # only R1 carries 400 kg

    # The assignment per robot with the order and time steps of the schedule.
    for entry in result["schedule"]:
        item = page.locator(f'table.assignment tr[data-robot="{entry["robot"]}"] li[data-task="{entry["task"]}"]')
        assert f"steps {entry['start']}–{entry['end']}" in item.inner_text()
    assert page.locator("svg.gantt g.bar").count() == len(result["schedule"])

    # The heatmap: one cell per robot and task with the API's scores; R2 cannot do T1.
    cells = page.locator("table.heatmap-table td.score")
    assert cells.count() == 4
    scores = result["suitability"]["scores"]
    shown = [[float(cells.nth(2 * i + j).inner_text().rstrip("✦≈·")) for j in range(2)] for i in range(2)]
    assert shown == [[round(s, 2) for s in row] for row in scores]
    r2_t1 = page.locator('td.score[data-i="1"][data-j="0"]')
    r2_t1.hover()
    tip = page.locator(".tooltip")
    tip.wait_for()
    text = tip.inner_text()
    assert "R2 for T1" in text and "payload_kg" in text and "✗ fail" in text and "needs ≥ 400 kg" in text

    # ... and by keyboard: focus a cell, arrows move, the explanation follows; Escape hides it.
    page.locator('td.score[data-i="0"][data-j="0"]').focus()
    assert "R1 for T1" in tip.inner_text()
    page.keyboard.press("ArrowRight")
    assert page.evaluate("document.activeElement.dataset.j") == "1"
    assert "R1 for T2" in tip.inner_text() and "✓ pass" in tip.inner_text()
    assert page.evaluate("document.activeElement.getAttribute('aria-describedby')") == tip.get_attribute("id")
    page.keyboard.press("Escape")
    assert tip.is_hidden()

    # The six methods' winners and the hybrid's agreement.
    methods = page.locator("table.methods tbody tr")
    assert methods.count() == 6
    hybrid = result["votes"]["rounds"][0]["hybrid"]
    agree = len(hybrid["agreeing"])
    assert f"({agree} of 6 methods rank it first or tied first)" in page.locator("section", has_text="Hybrid agreement").last.inner_text()
    metrics = page.locator("section", has=page.get_by_role("heading", name="Metrics"))
    assert f"Makespan (steps){result['metrics']['makespan']}" in metrics.inner_text().replace("\n", "")

    # The replay, fetched with the key and shown in a sandboxed frame.
    page.get_by_role("button", name="Show the replay").click()
    frame = page.locator("iframe.replay")
    frame.wait_for()
    assert frame.get_attribute("sandbox") == "allow-scripts"
    assert frame.get_attribute("title") == f"Replay of plan {plan_id}"
    assert frame.evaluate("f => f.srcdoc.length") > 10_000
    page.frame_locator("iframe.replay").locator("canvas").first.wait_for(timeout=WAIT_MS)

    # Re-plan from the step T1 ends: T1 is done, the rest is planned again.
    t1 = next(e for e in result["schedule"] if e["task"] == "T1")
    replan = page.locator("form.replan-form")
    replan.get_by_label(re.compile(r"Time step \(0–")).fill(str(t1["end"]))
    assert "done T1" in replan.locator(".replan-summary").inner_text()
    plan_map = page.locator(".plan-map svg.site-map")  # the plan map shows that step
    assert "task-done" in plan_map.locator("g.task[data-task=T1]").get_attribute("class")
    t2 = next(e for e in result["schedule"] if e["task"] == "T2")  # it may start the very step T1 ends
    state = "task-in_progress" if t2["start"] <= t1["end"] < t2["end"] else "task-waiting"
    assert state in plan_map.locator("g.task[data-task=T2]").get_attribute("class")
    assert page.locator(".plan-map input[type=range]").input_value() == str(t1["end"])
    replan.get_by_role("button", name="Re-plan from this step").click()
    page.wait_for_url(re.compile(rf"#/plans/(?!{plan_id}$)\d+$"))
    wait_for_status(page, "succeeded")
    second = server.get(f"/v1/plans/{int(page.url.rsplit('/', 1)[1])}", key)
    assert second["replan_of"] == plan_id and second["replan_at"] == t1["end"]
    assert page.get_by_role("link", name=f"plan {plan_id}").first.is_visible()
    assert "T1" not in [e["task"] for e in second["result"]["schedule"]]
    assert page.locator("table.assignment li[data-task=T2]").count() == 1

    # The site lists both plans, latest first.
    page.get_by_role("link", name="yard").first.click()
    plans = page.locator("tr[data-plan]")
    plans.first.wait_for()
    assert plans.count() == 2 and plans.first.get_attribute("data-plan") == str(second["id"])
    click_cell(page, 5, 1)  # inspect mode: the task on that cell opens
    assert page.locator("form[data-form=task] h2").inner_text() == "Task T1"
