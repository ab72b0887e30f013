"""Bad input in every form: the API's own message appears next to the field it names, the control
is marked invalid and focused, and nothing is written. Each message is compared with what the API
answers for the same body."""

from __future__ import annotations

import json
import re
from typing import Any

import pytest

from tests.dashboard.conftest import Server, Ui
from tests.dashboard.helpers import add_profile_row, cell_point, choose_mode, click_cell, wait_for_status


def cell_position(page, x: int, y: int, selector: str = ".plan-map svg.site-map") -> dict[str, float]:
    """Where cell [x, y] is inside the map, for ``locator.click(position=…)``."""
    px, py = cell_point(page, x, y, selector)
    box = page.locator(selector).bounding_box()
    return {"x": px - box["x"], "y": py - box["y"]}

pytestmark = [pytest.mark.browser, pytest.mark.slow]


def plain(page: Any, message: str) -> str:
    """The API's ``message`` as the form words it (forms.js plainMessage: the validator's wording made plain)."""
    return page.evaluate("async (m) => (await import('/js/forms.js')).plainMessage(m)", message)


def api_errors(server: Server, key: str, method: str, path: str, body: Any) -> dict[str, str]:
    """``{field: message}`` of the API's answer to ``body`` (which must be refused)."""
    response = server.api.client.request(method, path, json=body, headers={"Authorization": f"Bearer {key}"})
    assert response.status_code in (409, 422), response.text
    return {e["field"]: e["message"] for e in response.json()["errors"]}


def test_a_robot_on_an_obstacle_shows_the_api_message_next_to_the_start_cell(ui: Ui, server: Server, screenshot):
    key = server.key()
    site = server.post("/v1/sites", key, {"name": "blocked", "width": 6, "height": 4, "obstacles": [[2, 1]]})
    robots = f"/v1/sites/{site['id']}/robots"
    expected = api_errors(server, key, "POST", robots, {"name": "R1", "start": [2, 1]})["start"]
    assert expected == "robot 'R1': start cell [2, 1] is an obstacle"
    ui.sign_in(key, f"#/sites/{site['id']}")
    page = ui.page
    ui.expect(422, robots)
    choose_mode(page, "Place a robot")
    click_cell(page, 2, 1)
    form = page.locator("form[data-form=robot]")
    form.get_by_role("button", name="Add robot").click()
    start = form.locator("fieldset.cell-fields")
    start.locator(".field-error").wait_for()
    assert start.locator(".field-error").inner_text().endswith(plain(page, expected))
    x = start.get_by_label("x")
    assert x.get_attribute("aria-invalid") == "true"
    assert page.evaluate("document.activeElement") == x.evaluate("el => el")  # focus moved to the field
    described = x.get_attribute("aria-describedby").split()
    assert any(page.locator(f"#{i}").inner_text().endswith(plain(page, expected)) for i in described)
    assert "see the field marked below" in form.locator(".form-errors").inner_text()
    assert server.get(robots, key)["total"] == 0  # nothing written
    screenshot(page, "error", full_page=False)

    # Fixed: the message goes, the robot is there.
    x.fill("1")
    form.get_by_role("button", name="Add robot").click()
    page.locator("tr[data-robot=R1]").wait_for()
    assert server.get(robots, key)["data"][0]["start"] == [1, 1]


def test_every_form_shows_the_api_messages_where_they_belong(ui: Ui, server: Server):
    key = server.key()
    page = ui.page
    ui.sign_in(key)

    # The site form: two fields wrong at once, then an obstacle outside the grid.
    ui.expect(422, "/v1/sites")
    form = page.locator("form", has=page.get_by_role("heading", name="New site"))
    form.get_by_label("Name").fill("")
    form.get_by_label("Width (cells)").fill("abc")
    form.get_by_label("Height (cells)").fill("0")
    form.get_by_label("Cell size (m)").fill("-1")
    form.get_by_role("button", name="Create site").click()
    want = api_errors(server, key, "POST", "/v1/sites", {"name": "", "width": "abc", "height": 0, "obstacles": [],
                                                         "cell_size_m": -1, "description": ""})
    assert set(want) == {"name", "width", "height", "cell_size_m"}
    form.locator(".field-error").nth(3).wait_for()
    for label, path in (("Name", "name"), ("Width (cells)", "width"), ("Height (cells)", "height"),
                        ("Cell size (m)", "cell_size_m")):
        box = form.locator(".field", has=page.get_by_label(label, exact=True))
        assert box.locator(".field-error").inner_text().endswith(plain(page, want[path]))
        assert box.get_by_label(label, exact=True).get_attribute("aria-invalid") == "true"
    name_box = form.locator(".field", has=page.get_by_label("Name", exact=True))
    assert want["name"] == "String should have at least 1 character"
    assert name_box.locator(".field-error").inner_text().endswith("must not be empty")  # plain words, not the validator's
    form.get_by_label("Name").fill("wrong")
    form.get_by_label("Width (cells)").fill("5")
    form.get_by_label("Height (cells)").fill("3")
    form.get_by_label("Cell size (m)").fill("1")
    form.get_by_label("Obstacle cells").fill("9,9")
    form.get_by_role("button", name="Create site").click()
    obstacles = form.locator(".field", has=page.get_by_label("Obstacle cells"))
    obstacles.locator(".field-error").wait_for()
    assert obstacles.locator(".field-error").inner_text().endswith("obstacle [9, 9] is outside the 5×3 grid")
    assert form.locator(".field-error").count() == 1  # the earlier messages are gone
    assert server.get("/v1/sites", key)["total"] == 0

    # A site to work on (made by the API), with one robot.
    site = server.post("/v1/sites", key, {"name": "checks", "width": 6, "height": 4})
    base = f"/v1/sites/{site['id']}"
    server.post(f"{base}/robots", key, {"name": "A", "start": [0, 0], "capabilities": {"payload_kg": 300}})
    page.goto(f"{ui.base}/#/sites/{site['id']}")
    page.locator("tr[data-robot=A]").wait_for()

    # A capability the API cannot read: the message is in that attribute's row.
    ui.expect(422, f"{base}/robots")
    choose_mode(page, "Place a robot")
    click_cell(page, 3, 3)
    robot = page.locator("form[data-form=robot]")
    row = add_profile_row(robot, "Add a capability", "payload_kg", {"Value (kg)": "lots"})
    robot.get_by_role("button", name="Add robot").click()
    row.locator(".field-error").wait_for()
    want = api_errors(server, key, "POST", f"{base}/robots", {"name": "R1", "start": [3, 3], "capabilities": {"payload_kg": "lots"}})
    assert row.locator(".field-error").inner_text().endswith(plain(page, want["capabilities.payload_kg"]))
    # The same attribute twice cannot even be sent: said in the row, no request.
    add_profile_row(robot, "Add a capability", "payload_kg", {"Value (kg)": "10"})
    requests: list[str] = []
    page.on("request", lambda r: requests.append(r.url) if "/robots" in r.url else None)
    robot.get_by_role("button", name="Add robot").click()
    robot.get_by_text("payload_kg is listed twice: keep one row").first.wait_for()
    assert requests == []
    robot.get_by_role("button", name="Cancel").click()

    # A task with a negative duration, then a requirement the API cannot read.
    ui.expect(422, f"{base}/tasks")
    choose_mode(page, "Place a task")
    click_cell(page, 4, 1)
    task = page.locator("form[data-form=task]")
    task.get_by_label("Duration (steps)").fill("-1")
    task.get_by_role("button", name="Add task").click()
    duration = task.locator(".field", has=page.get_by_label("Duration (steps)"))
    duration.locator(".field-error").wait_for()
    assert duration.locator(".field-error").inner_text().endswith(plain(page, "Input should be greater than or equal to 0"))
    task.get_by_label("Duration (steps)").fill("2")
    row = add_profile_row(task, "Add a requirement", "terrain", {"At least": "flat", "At most": "fixed"})
    task.get_by_role("button", name="Add task").click()
    row.locator(".field-error").wait_for()
    want = api_errors(server, key, "POST", f"{base}/tasks", {"name": "T1", "location": [4, 1], "duration": 2,
                                                             "requirements": {"terrain": {"min": "flat", "max": "fixed"}}})
    assert row.locator(".field-error").inner_text().endswith(plain(page, want["requirements.terrain"]))
    assert server.get(f"{base}/tasks", key)["total"] == 0

    # Two tasks, then a dependency cycle by editing the first: the message is at "Depends on".
    row.get_by_label("At most", exact=True).select_option("")
    task.get_by_role("button", name="Add task").click()
    page.locator("tr[data-task=T1]").wait_for()
    choose_mode(page, "Place a task")
    click_cell(page, 5, 1)
    task.locator("fieldset.depends").get_by_label("T1", exact=True).check()
    task.get_by_role("button", name="Add task").click()
    page.locator("tr[data-task=T2]").wait_for()
    page.get_by_role("button", name="Edit task T1").click()
    task.locator("fieldset.depends").get_by_label("T2", exact=True).check()
    t1 = server.get(f"{base}/tasks", key)["data"][0]
    ui.expect(422, f"{base}/tasks/{t1['id']}")
    task.get_by_role("button", name="Save task").click()
    task.locator("fieldset.depends .field-error").wait_for()
    assert task.locator("fieldset.depends .field-error").inner_text().endswith("dependency cycle: T2 → T1 → T2")
    task.get_by_role("button", name="Cancel").click()

    # An obstacle under a robot: refused (409), said under the map, the site unchanged.
    ui.expect(409, base)
    choose_mode(page, "Draw obstacles")
    click_cell(page, 0, 0)
    errors = page.locator(".map-errors")
    errors.get_by_text("robots[0].start: robot 'A': start cell [0, 0] is an obstacle").wait_for()
    assert server.get(base + "?obstacles=cells", key)["obstacles"] == []
    click_cell(page, 2, 2)  # a free cell toggles
    page.locator(".meta", has_text="· 1 obstacles ·").wait_for()
    assert server.get(base + "?obstacles=cells", key)["obstacles"] == [[2, 2]]

    # The plan form: w below 1.
    ui.expect(422, f"{base}/plans")
    plan_form = page.locator("form.plan-form")
    plan_form.get_by_label("w (ECBS)").fill("0.5")
    plan_form.get_by_role("button", name="Run a plan").click()
    w_box = plan_form.locator(".field", has=page.get_by_label("w (ECBS)"))
    w_box.locator(".field-error").wait_for()
    assert w_box.locator(".field-error").inner_text().endswith(plain(page, "Input should be greater than or equal to 1"))
    assert server.get(f"{base}/plans", key)["total"] == 0

    # The re-plan form: a new task outside the grid (at its own location field), an obstacle on a robot.
    plan_form.get_by_label("w (ECBS)").fill("")
    plan_form.get_by_role("button", name="Run a plan").click()
    wait_for_status(page, "succeeded")
    plan_id = int(page.url.rsplit("/", 1)[1])
    replan = page.locator("form.replan-form")
    ui.expect(422, f"{base}/plans")
    replan.get_by_role("button", name="Add a task").click()
    new_task = replan.locator("fieldset[data-new=task]")
    new_task.locator("fieldset.cell-fields").get_by_label("x").fill("9")
    new_task.locator("fieldset.cell-fields").get_by_label("y").fill("1")
    replan.get_by_role("button", name="Re-plan from this step").click()
    cell_error = new_task.locator("fieldset.cell-fields .field-error")
    cell_error.wait_for()
    body = {"replan": {"plan_id": plan_id, "at": 0, "changes": {"add_tasks": [{"name": "T3", "location": [9, 1]}]}}}
    (path, message), = api_errors(server, key, "POST", f"{base}/plans", body).items()
    assert path == "replan.changes.add_tasks[0].location" and cell_error.inner_text().endswith(plain(page, message))
    new_task.get_by_role("button", name="Remove this task").click()
    replan.get_by_label("New obstacle cells").fill("0,0")
    replan.get_by_role("button", name="Re-plan from this step").click()
    obstacle_box = replan.locator(".field", has=page.get_by_label("New obstacle cells"))
    obstacle_box.locator(".field-error").wait_for()
    body = {"replan": {"plan_id": plan_id, "at": 0, "changes": {"add_obstacles": [[0, 0]]}}}
    want = api_errors(server, key, "POST", f"{base}/plans", body)
    (path, message), = want.items()
    assert path.startswith("replan.changes.add_obstacles")
    assert obstacle_box.locator(".field-error").inner_text().endswith(plain(page, message))
    assert server.get(f"{base}/plans", key)["total"] == 1


def test_uploads_that_the_api_refuses(ui: Ui, server: Server, tmp_path):
    key = server.key()
    page = ui.page
    ui.sign_in(key)
    form = page.locator("form", has=page.get_by_role("heading", name="Upload a site"))
    file_box = form.locator(".field", has=page.locator("input[type=file]"))

    def upload(name: str, text: str) -> str:
        path = tmp_path / name
        path.write_text(text)
        form.locator("input[type=file]").set_input_files(str(path))
        form.get_by_role("button", name="Upload").click()
        file_box.locator(".field-error").first.wait_for()
        return file_box.locator(".field-error").all_inner_texts()

    assert "bad.json is not JSON" in upload("bad.json", "{site:")[0]
    assert "tabs.yaml is not YAML: tab characters" in upload("tabs.yaml", "site:\n\tname: x\n")[0]
    assert "(line 2, column 1)" in file_box.locator(".field-error").first.inner_text()
    ui.expect(422, "/v1/sites/import")
    doc = {"site": {"name": "outside", "width": 3, "height": 3}, "robots": [{"name": "A", "start": [5, 5]}]}
    assert upload("outside.json", json.dumps(doc))[0].endswith("robot 'A': start cell [5, 5] is outside the 3×3 grid")
    ui.expect(422, "/v1/sites")
    assert upload("short.map", "type octile\nheight 2\nwidth 2\nmap\n..\n")[0].endswith("map: row 1 is missing or shorter than width 2")
    assert server.get("/v1/sites", key)["total"] == 0


def test_more_wrong_inputs(ui: Ui, server: Server):
    """A taken name, a long type, a cell outside the grid, priority, time limit, seed, the re-plan step
    and a new robot on an obstacle: each message where its field is, nothing written."""
    key = server.key()
    site = server.post("/v1/sites/import", key, {"site": {"name": "more", "width": 5, "height": 4, "obstacles": [[4, 3]]},
                                                 "robots": [{"name": "A", "start": [0, 0], "capabilities": {"payload_kg": 100}}],
                                                 "tasks": [{"name": "T1", "location": [2, 2]}]})
    base = f"/v1/sites/{site['id']}"
    page = ui.page
    ui.sign_in(key, f"#/sites/{site['id']}")
    page.locator("tr[data-robot=A]").wait_for()

    def message(form, label: str) -> str:
        box = form.locator(".field", has=page.get_by_label(label, exact=True))
        box.locator(".field-error").wait_for()
        return box.locator(".field-error").inner_text()

    ui.expect(422, f"{base}/robots")
    page.get_by_role("button", name="Add a robot").click()
    robot = page.locator("form[data-form=robot]")
    robot.get_by_label("Name", exact=True).fill("A")
    robot.locator("fieldset.cell-fields").get_by_label("x").fill("1")
    robot.locator("fieldset.cell-fields").get_by_label("y").fill("1")
    robot.get_by_label("Type").fill("t" * 201)
    robot.get_by_role("button", name="Add robot").click()
    want = api_errors(server, key, "POST", f"{base}/robots", {"name": "A", "start": [1, 1], "type": "t" * 201})
    assert message(robot, "Type").endswith(plain(page, want["type"]))
    robot.get_by_label("Type").fill("")
    robot.get_by_role("button", name="Add robot").click()
    want = api_errors(server, key, "POST", f"{base}/robots", {"name": "A", "start": [1, 1]})
    assert message(robot, "Name").endswith(plain(page, want["name"]))  # the name is taken
    robot.get_by_role("button", name="Cancel").click()

    ui.expect(422, f"{base}/tasks")
    page.get_by_role("button", name="Add a task").click()
    task = page.locator("form[data-form=task]")
    task.locator("fieldset.cell-fields").get_by_label("x").fill("9")
    task.locator("fieldset.cell-fields").get_by_label("y").fill("1")
    task.get_by_role("button", name="Add task").click()
    cell = task.locator("fieldset.cell-fields .field-error")
    cell.wait_for()
    assert cell.inner_text().endswith("task 'T2': location cell [9, 1] is outside the 5×4 grid")
    task.locator("fieldset.cell-fields").get_by_label("x").fill("1")
    task.get_by_label("Priority").fill("5000")
    task.get_by_role("button", name="Add task").click()
    assert message(task, "Priority").endswith(plain(page, "Input should be less than or equal to 1000"))
    task.get_by_role("button", name="Cancel").click()
    assert server.get(f"{base}/robots", key)["total"] == 1 and server.get(f"{base}/tasks", key)["total"] == 1

    ui.expect(422, f"{base}/plans")
    plan_form = page.locator("form.plan-form")
    plan_form.get_by_label("Time limit (s)").fill("0")
    plan_form.get_by_label("Seed").fill("x")
    plan_form.get_by_role("button", name="Run a plan").click()
    want = api_errors(server, key, "POST", f"{base}/plans", {"options": {"time_limit_s": 0, "seed": "x"}})
    assert message(plan_form, "Time limit (s)").endswith(plain(page, want["options.time_limit_s"]))
    assert message(plan_form, "Seed").endswith(plain(page, want["options.seed"]))
    plan_form.get_by_label("Time limit (s)").fill("")
    plan_form.get_by_label("Seed").fill("")
    plan_form.get_by_role("button", name="Run a plan").click()
    wait_for_status(page, "succeeded")
    plan_id = int(page.url.rsplit("/", 1)[1])

    replan = page.locator("form.replan-form")
    step = replan.get_by_label(re.compile(r"Time step \(0–"))
    step.fill("-1")
    replan.get_by_role("button", name="Re-plan from this step").click()
    at_box = replan.locator(".field", has=page.get_by_label(re.compile(r"Time step \(0–")))
    at_box.locator(".field-error").wait_for()
    want = api_errors(server, key, "POST", f"{base}/plans", {"replan": {"plan_id": plan_id, "at": -1}})
    assert at_box.locator(".field-error").inner_text().endswith(plain(page, want["replan.at"]))
    step.fill("0")
    assert at_box.locator(".field-error").count() == 0  # fixed: its message is gone before the next try
    replan.get_by_role("button", name="Add a robot").click()
    new_robot = replan.locator("fieldset[data-new=robot]")
    assert new_robot.get_by_label("Name", exact=True).input_value() == "R1"
    new_robot.get_by_label("Name", exact=True).fill("D")
    page.locator(".plan-map svg.site-map").click(position=cell_position(page, 4, 3))  # the map fills its start cell
    assert new_robot.locator("fieldset.cell-fields").get_by_label("x").input_value() == "4"
    replan.get_by_role("button", name="Re-plan from this step").click()
    robot_error = new_robot.locator("fieldset.cell-fields .field-error")
    robot_error.wait_for()
    want = api_errors(server, key, "POST", f"{base}/plans",
                      {"replan": {"plan_id": plan_id, "at": 0, "changes": {"add_robots": [{"name": "D", "start": [4, 3]}]}}})
    (path, text), = want.items()
    assert path == "replan.changes.add_robots[0].start" and robot_error.inner_text().endswith(plain(page, text))
    assert server.get(f"{base}/plans", key)["total"] == 1
