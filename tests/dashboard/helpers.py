"""Steps shared by the dashboard's browser tests (the way a user does them)."""

from __future__ import annotations

import json
from typing import Any

from tests.conftest import ROOT, wait_until

WAIT_MS = 60_000


def cell_point(page: Any, x: int, y: int, selector: str = "svg.site-map") -> tuple[float, float]:
    """Screen coordinates of the centre of cell [x, y] of the (first) map matching ``selector``."""
    px, py = page.eval_on_selector(
        selector,
        "(svg, [x, y]) => { const p = new DOMPoint(x + 0.5, y + 0.5).matrixTransform(svg.getScreenCTM());"
        " return [p.x, p.y]; }",
        [x, y],
    )
    return px, py


def click_cell(page: Any, x: int, y: int) -> None:
    page.mouse.click(*cell_point(page, x, y))


def choose_mode(page: Any, label: str) -> None:
    page.get_by_role("radio", name=label).check()


def add_profile_row(form: Any, button: str, attribute: str, values: dict[str, str]) -> Any:
    """Add a capability or requirement row: the attribute, then its kind's controls by label."""
    form.get_by_role("button", name=button).click()
    row = form.locator("fieldset.profile-row").last
    name = row.get_by_label("Attribute", exact=True)
    name.fill(attribute)
    name.press("Tab")  # the row's controls follow the attribute's kind
    for label, value in values.items():
        control = row.get_by_label(label, exact=True)
        if control.evaluate("el => el.tagName") == "SELECT":
            control.select_option(value)
        else:
            control.fill(value)
    return row


def place_robot(page: Any, cell: tuple[int, int], capabilities: dict[str, dict[str, str]], name: str | None = None) -> None:
    choose_mode(page, "Place a robot")
    click_cell(page, *cell)
    form = page.locator("form[data-form=robot]")
    if name:
        form.get_by_label("Name", exact=True).fill(name)
    for attribute, values in capabilities.items():
        add_profile_row(form, "Add a capability", attribute, values)
    form.get_by_role("button", name="Add robot").click()


def place_task(page: Any, cell: tuple[int, int], requirements: dict[str, dict[str, str]], *, name: str | None = None,
               duration: str | None = None, depends_on: tuple[str, ...] = ()) -> None:
    choose_mode(page, "Place a task")
    click_cell(page, *cell)
    form = page.locator("form[data-form=task]")
    if name:
        form.get_by_label("Name", exact=True).fill(name)
    if duration is not None:
        form.get_by_label("Duration (steps)").fill(duration)
    for dep in depends_on:
        form.locator("fieldset.depends").get_by_label(dep, exact=True).check()
    for attribute, values in requirements.items():
        add_profile_row(form, "Add a requirement", attribute, values)
    form.get_by_role("button", name="Add task").click()


def wait_for_status(page: Any, status: str, timeout: float = WAIT_MS) -> None:
    """The plan page shows ``status`` and has drawn what comes with it (the result, once final)."""
    page.locator(f'[data-testid="plan-status"] .badge.status-{status}').wait_for(timeout=timeout)
    if status in ("succeeded", "failed", "cancelled"):
        page.locator(f'.results[data-ready="{status}"]').wait_for(timeout=timeout, state="attached")


def plan_site(server: Any, key: str, site_id: int, options: dict | None = None) -> dict:
    """Plan site ``site_id`` through the API; returns the plan once it has ended (succeeded or failed)."""
    plan = server.post(f"/v1/sites/{site_id}/plans", key, {"options": options or {}})
    return wait_until(lambda: (p := server.get(f"/v1/plans/{plan['id']}", key))["status"] in ("succeeded", "failed") and p,
                      what=f"plan {plan['id']} to end", every=0.05)


def planned(server: Any, key: str, doc: dict, options: dict | None = None) -> tuple[dict, dict]:
    """Import ``doc`` as a site of ``key`` and plan it through the API; the plan must succeed."""
    site = server.post("/v1/sites/import", key, doc)
    plan = plan_site(server, key, site["id"], options)
    assert plan["status"] == "succeeded", plan["error"]
    return site, plan


def construction(*, step_s: float | None = None, storey: bool = False) -> dict:
    """The bundled 30-robot × 60-task site; ``step_s`` sets the step length; ``storey`` stacks a task on another's cell."""
    doc = json.loads((ROOT / "app" / "engine" / "data" / "construction-30x60.json").read_text())
    if step_s is not None:
        doc["site"]["step_s"] = step_s
    if storey:
        below = next(t for t in doc["tasks"] if t["name"] == "Place roof cassette M001")
        doc["tasks"].append({**below, "name": "Place roof cassette M001 storey 2", "depends_on": [below["name"]]})
    return doc


def no_page_overflow(page: Any, width: int) -> None:
    """Nothing on the page is wider than the screen (tables and charts scroll in their own boxes)."""
    scroll = page.evaluate("document.documentElement.scrollWidth")
    assert scroll <= width, f"the page is {scroll} px wide on a {width} px screen"
