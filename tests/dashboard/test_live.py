"""Live plan status: the page follows the plan's events (fetch with the key: EventSource cannot send
it) from queued through running to the end, shows a failure's problem, and cancels a running plan."""

from __future__ import annotations

import pytest

from tests.dashboard.conftest import Server, Ui
from tests.dashboard.helpers import wait_for_status
from tests.jobs.conftest import stuck_site

pytestmark = [pytest.mark.browser, pytest.mark.slow]


def run_plan(page, time_limit: str, schedule: str = "rounds") -> None:
    """Run a plan from the site page; the stuck corridor in the rounds runs until its time limit."""
    form = page.locator("form.plan-form")
    form.get_by_label("Schedule").select_option(schedule)
    form.get_by_label("Time limit (s)").fill(time_limit)
    form.get_by_role("button", name="Run a plan").click()


def test_status_follows_the_events_until_the_plan_fails(ui: Ui, server: Server):
    key = server.key()
    site = server.post("/v1/sites/import", key, stuck_site())
    page = ui.page
    events: list[dict] = []
    page.on("request", lambda r: events.append({"url": r.url, **r.headers}) if r.url.endswith("/events") else None)
    ui.sign_in(key, f"#/sites/{site['id']}")
    page.locator("tr[data-robot=B]").wait_for()
    run_plan(page, "3")
    wait_for_status(page, "running")
    progress = page.locator("#plan-progress")
    assert 0 <= float(progress.get_attribute("value") or 0) < 1
    assert page.get_by_role("button", name="Cancel the plan").is_visible()
    wait_for_status(page, "failed")
    error = page.locator(".plan-error")
    text = error.inner_text()
    plan = server.get(f"/v1/plans/{page.url.rsplit('/', 1)[1]}", key)
    assert plan["error"]["title"] in text and "timeout" in text and "paths" in text
    assert page.get_by_role("button", name="Cancel the plan").is_hidden()
    assert events and all(e["authorization"] == f"Bearer {key}" and key not in e["url"] for e in events)
    assert page.locator(".stages li[aria-current]").count() == 0


def test_a_running_plan_is_cancelled_from_its_page(ui: Ui, server: Server):
    key = server.key()
    site = server.post("/v1/sites/import", key, stuck_site())
    page = ui.page
    ui.sign_in(key, f"#/sites/{site['id']}")
    page.locator("tr[data-robot=B]").wait_for()
    run_plan(page, "60")
    wait_for_status(page, "running")
    page.get_by_role("button", name="Cancel the plan").click()
    wait_for_status(page, "cancelled")
    assert "cancelled before it had a result" in page.locator(".results").inner_text()
    plan = server.get(f"/v1/plans/{page.url.rsplit('/', 1)[1]}", key)
    assert plan["status"] == "cancelled" and plan["cancel_requested"]


def test_the_site_page_shows_changes_made_elsewhere(ui: Ui, server: Server):
    """A robot added and a plan started through the API appear on an open site page by themselves;
    with a form open the page keeps what was typed and says the site changed."""
    key = server.key()
    site = server.post("/v1/sites", key, {"name": "shared", "width": 6, "height": 4})
    base = f"/v1/sites/{site['id']}"
    page = ui.page
    ui.sign_in(key, f"#/sites/{site['id']}")
    page.get_by_role("heading", name="shared", level=1).wait_for()
    server.post(f"{base}/robots", key, {"name": "far-away", "start": [5, 3]})
    page.locator("tr[data-robot=far-away]").wait_for(timeout=20_000)
    assert page.locator('svg.site-map g.robot[data-robot="far-away"]').count() == 1
    assert "version 2" in page.locator(".meta").inner_text()

    page.get_by_role("button", name="Add a robot").click()
    form = page.locator("form[data-form=robot]")
    form.get_by_label("Name", exact=True).fill("typed-here")
    server.post(f"{base}/tasks", key, {"name": "T-elsewhere", "location": [2, 2]})
    page.locator("#notice").get_by_text("This site was changed elsewhere (version 3)").wait_for(timeout=20_000)
    assert form.get_by_label("Name", exact=True).input_value() == "typed-here"
    assert page.locator("tr[data-task=T-elsewhere]").count() == 0  # not redrawn under the open form
    form.get_by_role("button", name="Cancel").click()
    page.locator("tr[data-task=T-elsewhere]").wait_for(timeout=20_000)

    # a plan started elsewhere is listed, and its status follows it to the end
    plan = server.post(f"{base}/plans", key, {})
    row = page.locator(f'tr[data-plan="{plan["id"]}"]')
    row.wait_for(timeout=20_000)
    row.locator(".badge.status-succeeded").wait_for(timeout=30_000)
    assert server.get(f"/v1/plans/{plan['id']}", key)["status"] == "succeeded"
