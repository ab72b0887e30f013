"""The plan page as a site manager reads it, on the bundled 30-robot × 60-task site (a step is 30 s, one
task stacked on another's cell): the first screen is the site map of the plan (paths, robots at the
chosen step, tasks by state, slider and Play, selection, legend, unique labels, storeys, the selected
task's arrows only); the Gantt chart names its bars, colours them by task type, has a clock axis and a
*now* line; votes show ties as ties with a reason; the timing is request-to-result. Desktop 1440 × 900
and phone 390 × 844."""

from __future__ import annotations

import gzip
import json
import re
from datetime import datetime
from pathlib import Path

import pytest

from tests.dashboard.conftest import DESKTOP, PHONE, Server, Ui
from tests.dashboard.helpers import construction, no_page_overflow, planned, wait_for_status

pytestmark = [pytest.mark.browser, pytest.mark.slow]


@pytest.fixture(scope="module")
def site_plan(server: Server) -> tuple[str, dict, dict]:
    key = server.key("manager", "site lead")
    site, plan = planned(server, key, construction(step_s=30, storey=True), {"explain_cells": False})
    return key, site, server.get(f"/v1/plans/{plan['id']}", key)


def at_step(path: list[list[int]], t: int) -> list[int]:
    cell = path[0][:2]
    for x, y, time in path:
        if time > t:
            break
        cell = [x, y]
    return cell


def first_screen(page, locator, height: int) -> None:
    box = locator.bounding_box()
    assert box is not None and 0 <= box["y"] < height * 0.5, box
    assert min(box["y"] + box["height"], height) - box["y"] >= 0.35 * height, "too little of the map on the first screen"


def test_the_plan_page_leads_with_the_map(ui: Ui, server: Server, site_plan, screenshot):
    key, site, plan = site_plan
    result = plan["result"]
    page = ui.page
    ui.sign_in(key, f"#/plans/{plan['id']}")
    wait_for_status(page, "succeeded")
    svg = page.locator(".plan-map svg.site-map")
    first_screen(page, svg, DESKTOP["height"])
    screenshot(page, "plan", full_page=False)

    moving = [robot for robot, path in result["paths"].items() if len(path) > 1]
    assert svg.locator("polyline.path").count() == len(moving)
    legend = page.locator(".plan-map .map-legend").inner_text()
    for words in ("robot", "task waiting", "obstacle", "path of a robot", "stacked on one cell"):
        assert words in legend, legend

    # Robots where the result's paths have them, tasks in their state at that step.
    schedule = {e["task"]: e for e in result["schedule"]}
    t = sorted(e["start"] for e in result["schedule"])[len(schedule) // 2] + 1
    page.locator(".plan-map input[type=range]").fill(str(t))
    assert page.locator(".plan-map .step-text").inner_text() == f"{t} / {result['metrics']['makespan']}"
    for robot, path in result["paths"].items():
        x, y = at_step(path, t)
        circle = svg.locator(f'g.robot[data-robot="{robot}"] circle')
        assert (float(circle.get_attribute("cx")), float(circle.get_attribute("cy"))) == (x + 0.5, y + 0.5), robot
    cells: dict[tuple[int, int], list[dict]] = {}
    for entry in result["schedule"]:
        cells.setdefault(tuple(entry["location"]), []).append(entry)
    for entries in cells.values():
        if len(entries) > 1:
            continue  # a stack shows its top task
        e = entries[0]
        state = "done" if e["end"] <= t else "in_progress" if e["start"] <= t else "waiting"
        assert f"task-{state}" in svg.locator(f'g.task[data-task="{e["task"]}"]').get_attribute("class"), e["task"]
    summary = page.locator(".plan-map .map-summary").inner_text()
    assert summary.startswith(f"At step {t}: ")

    # Play moves the step on; Pause stops it.
    page.get_by_role("button", name="Play", exact=True).click()
    page.wait_for_function(f"Number(document.querySelector('.plan-map input[type=range]').value) > {t}")
    page.get_by_role("button", name="Pause", exact=True).click()
    page.get_by_role("button", name="Play", exact=True).wait_for()

    # Unique labels, full names beside them; one storey stack.
    labels = page.locator(".plan-side .map-key .key-label").all_inner_texts()
    assert len(labels) == 30 + 61 and len({x.lower() for x in labels}) == len(labels)
    assert labels[:4] == ["c1", "m1", "ag1", "do1"]  # crane-01, manip-01, agv-01, dozer-01 (agv ≠ anchor, dozer ≠ drone)
    stacked = svg.locator("g.task.stacked")
    assert stacked.count() == 1 and stacked.locator("text.stack-count").text_content() == "2"

    # Selecting a robot: its path thick, the others faded, its row in the chart, its tasks beside the map.
    robot = max(result["assignment"], key=lambda r: len(result["assignment"][r]))
    page.locator(f'.plan-side .map-key button[data-robot="{robot}"]').click()
    assert "selected" in svg.locator(f'polyline[data-path="{robot}"]').get_attribute("class")
    others = svg.locator("polyline.path.faded").count()
    assert others == len([r for r in moving if r != robot])
    assert "selected" in page.locator(f'svg.gantt g.row[data-robot="{robot}"]').get_attribute("class")
    details = page.locator(".plan-side .selection").inner_text()
    assert f"Robot {robot}" in details and all(task in details for task in result["assignment"][robot])
    assert svg.locator("g.task.selected").count() >= 1

    # Selecting a task draws its dependency arrows only.
    task = next(x for x in construction()["tasks"] if x["name"] == "Fasten M001")
    dependants = [x for x in construction(storey=True)["tasks"] if task["name"] in x.get("depends_on", [])]
    page.locator(f'svg.gantt g.bar[data-task="{task["name"]}"] rect').click()
    assert svg.locator("line.dependency").count() == len(task["depends_on"]) + len(dependants)
    assert f"Task {task['name']}" in page.locator(".plan-side .selection").inner_text()


def test_the_gantt_chart_names_its_bars_with_types_a_clock_and_now(ui: Ui, server: Server, site_plan, screenshot):
    key, site, plan = site_plan
    result = plan["result"]
    types = {t["name"]: t["type"] for t in construction(storey=True)["tasks"]}
    page = ui.page
    ui.sign_in(key, f"#/plans/{plan['id']}")
    wait_for_status(page, "succeeded")
    gantt = page.locator("svg.gantt")
    bars = gantt.locator("g.bar")
    assert bars.count() == len(result["schedule"])
    named = gantt.locator("g.bar text.bar-label").count()
    # a dense continuous schedule leaves less room beside the bars: most, not all, carry a name
    assert named >= 0.7 * len(result["schedule"]), f"only {named} of {len(result['schedule'])} bars are named"
    fills: dict[str, set[str]] = {}
    for k in range(bars.count()):
        bar = bars.nth(k)
        fills.setdefault(types[bar.get_attribute("data-task")], set()).add(bar.locator("rect").first.get_attribute("fill"))
    assert all(len(f) == 1 for f in fills.values())  # one colour per type
    assert len({next(iter(f)) for f in fills.values()}) == len(fills)  # and a different one for each type
    legend = page.locator(".result-section", has=page.get_by_role("heading", name="Schedule")).locator(".legend").inner_text()
    assert all(t in legend for t in fills)
    ticks = gantt.locator("text.tick-label").evaluate_all("els => els.map((e) => e.textContent)")
    assert ticks and all(re.fullmatch(r"\d{1,2}:\d{2}( [AP]M)?", x) for x in ticks), ticks  # clock time: a step is 30 s
    assert gantt.locator("g.now").get_attribute("visibility") == "visible"  # made just now: step 0 is its request
    assert ticks[0] == page.evaluate("(iso) => new Date(iso).toLocaleTimeString([], {hour: '2-digit', minute: '2-digit'})",
                                     plan["created_at"]), ticks[0]
    page.locator(".plan-map input[type=range]").fill("100")
    line = gantt.locator("g.cursor-line line")
    x100 = float(line.get_attribute("x1"))
    page.locator(".plan-map input[type=range]").fill("200")
    assert float(line.get_attribute("x1")) > x100  # the map's step, in the chart
    screenshot(page.locator(".result-section", has=page.get_by_role("heading", name="Schedule")), "gantt")


def test_votes_show_ties_as_ties_with_a_reason(ui: Ui, server: Server, site_plan):
    key, site, plan = site_plan
    round0 = plan["result"]["votes"]["rounds"][0]
    page = ui.page
    ui.sign_in(key, f"#/plans/{plan['id']}")
    wait_for_status(page, "succeeded")
    votes = page.locator(".result-section", has=page.get_by_role("heading", name="Votes"))
    rows = votes.locator("table.methods tbody tr")
    assert rows.count() == len(round0["methods"])
    for name, method in round0["methods"].items():
        row = votes.locator(f'tr[data-method="{name}"]')
        cells = row.locator("td").all_inner_texts()
        first = method["tiers"][0]
        assert cells[0].startswith(" = ".join(f"#{c}" for c in first))
        tied_first = round0["winner"] in first
        assert cells[1] == ("no" if not tied_first else "yes (tied first)" if len(first) > 1 else "yes")
        assert cells[3] == method["ranking_text"] or cells[3].endswith("…")
    agreeing = round0["hybrid"]["agreeing"]
    text = votes.inner_text()
    assert f"{len(agreeing)} of {len(round0['methods'])} methods rank it first or tied first" in text
    assert "›" in text and " = " in text
    reason = votes.get_by_test_id("vote-reason").inner_text()
    if round0.get("explanation"):  # the continuous plan explains itself: what the winner wins on
        assert reason.startswith(f"Why: {round0['explanation']['summary']}")
    else:
        assert reason.startswith(f"Why: Candidate #{round0['winner']} was chosen")
    assert f"{len(agreeing)} of 6 methods rank it first" in reason


def test_the_timing_is_from_request_to_result(ui: Ui, server: Server, site_plan):
    key, site, plan = site_plan
    page = ui.page
    ui.sign_in(key, f"#/plans/{plan['id']}")
    wait_for_status(page, "succeeded")
    text = page.get_by_test_id("plan-timing").inner_text()
    waited = (datetime.fromisoformat(plan["finished_at"]) - datetime.fromisoformat(plan["created_at"])).total_seconds()
    took = float(re.match(r"took ([\d.]+) s from request to result", text).group(1))
    assert abs(took - waited) < 0.05 + 0.01 * waited, text
    page.get_by_text("Stages and times").click()
    split = page.locator(".status-more .detail").inner_text()
    assert "in the queue" in split and "with a worker" in split and "the pipeline computed" in split


def test_the_plan_page_on_a_phone(phone_ui: Ui, server: Server, site_plan, screenshot):
    key, site, plan = site_plan
    page = phone_ui.page
    phone_ui.sign_in(key, f"#/plans/{plan['id']}")
    wait_for_status(page, "succeeded")
    no_page_overflow(page, PHONE["width"])
    svg = page.locator(".plan-map svg.site-map")
    screenshot(page, "phone-plan", full_page=False)
    first_screen(page, svg, PHONE["height"])
    shown = svg.locator("text.label:not(.too-small)").count()
    page.get_by_role("button", name="Zoom in").tap()
    page.get_by_role("button", name="Zoom in").tap()
    page.wait_for_function(f"document.querySelectorAll('.plan-map svg text.label:not(.too-small)').length > {shown}")
    no_page_overflow(page, PHONE["width"])  # the map scrolls in its own box
    page.get_by_text("Names on the map").tap()
    robot = next(iter(plan["result"]["assignment"]))
    page.locator(f'.plan-side .map-key button[data-robot="{robot}"]').tap()
    assert f"Robot {robot}" in page.locator(".plan-side .selection").inner_text()
    no_page_overflow(page, PHONE["width"])


CONTINUOUS = Path(__file__).parent / "data" / "construction-continuous.json.gz"
"""The plan result of the bundled site in a continuous schedule (no rounds: every entry has `arrival`,
`release`, `type`, `round: null`; metrics with `schedule_mode`, the makespan's lower bound and ratio,
utilisation and per-robot times; a vote `explanation`; `assignment_reasons`), as `hvbta plan
app/engine/data/construction-30x60.json --no-cells` writes it. The page must read it as it is."""


def stored_plan(server: Server, key: str, result: dict) -> dict:
    """A succeeded plan of a new site holding ``result``, stored as the worker stores one."""
    from app.db import session_scope
    from app.models import Plan, utcnow

    doc = construction()
    site = server.post("/v1/sites/import", key, doc)
    with session_scope(server.api.engine) as session:
        plan = Plan(site_id=site["id"], owner_id=server.get("/v1/keys/me", key)["key_id"], site_revision=site["revision"],
                    status="succeeded", stage="succeeded", progress=1.0, snapshot=server.get(f"/v1/sites/{site['id']}/export", key),
                    result=result, started_at=utcnow(), finished_at=utcnow())
        session.add(plan)
        session.flush()
        plan_id = int(plan.id)
    return server.get(f"/v1/plans/{plan_id}", key)


def test_a_continuous_schedule_is_read_as_it_is(ui: Ui, server: Server):
    result = json.loads(gzip.open(CONTINUOUS, "rt").read())
    key = server.key("manager", "continuous")
    plan = stored_plan(server, key, result)
    page = ui.page
    ui.sign_in(key, f"#/plans/{plan['id']}")
    wait_for_status(page, "succeeded")
    gantt = page.locator("svg.gantt")
    waits = [e for e in result["schedule"] if e["start"] > e["arrival"]]
    assert waits and gantt.locator("rect.wait").count() == len(waits)
    assert gantt.locator("line.round-line").count() == 0  # no rounds
    travels = [e for e in result["schedule"] if e["arrival"] > 0]
    assert gantt.locator("rect.travel").count() <= len(travels)
    votes = page.locator(".result-section", has=page.get_by_role("heading", name="Votes"))
    assert votes.get_by_test_id("vote-reason").inner_text().startswith(
        f"Why: {result['votes']['rounds'][0]['explanation']['summary']}")
    metrics = page.locator(".result-section", has=page.get_by_role("heading", name="Metrics")).inner_text().replace("\n", " ")
    m = result["metrics"]
    assert f"Schedule {m['schedule_mode']}" in metrics and f"Makespan ÷ lower bound {m['makespan_ratio']}" in metrics
    assert f"Lower bound of the makespan {m['lower_bound']['value']}" in metrics
    assert f"Robots' utilisation {round(m['utilisation'] * 100)} %" in metrics
    reason = result["assignment_reasons"][0]
    item = page.locator(f'table.assignment tr[data-robot="{reason["robot"]}"] li[data-task="{reason["task"]}"]')
    assert reason["reason"] in item.inner_text()
    robot, times = next((r, t) for r, t in m["robots"].items() if t["tasks"])
    row = page.locator(f'table.assignment tr[data-robot="{robot}"]').inner_text()
    assert f"{times['work']} / {times['travel']} / {times['wait']} / {times['idle']}" in row
    page.locator(f'.plan-side .map-key button[data-robot="{robot}"]').click()
    details = page.locator(".plan-side .selection").inner_text()
    assert f"work {times['work']} · travel {times['travel']} · wait {times['wait']} · idle {times['idle']} steps" in details
