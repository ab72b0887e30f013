"""The phone layout (390 × 844, touch): nothing wider than the screen but the tables and the chart,
which scroll in their own boxes; the map is tappable; the explanation tooltip stays on screen."""

from __future__ import annotations

import json

import pytest

from tests.conftest import TABLE_1
from tests.dashboard.conftest import PHONE, Server, Ui
from tests.dashboard.helpers import cell_point, choose_mode, planned, wait_for_status

pytestmark = [pytest.mark.browser, pytest.mark.slow]


def no_page_overflow(page) -> None:
    width = page.evaluate("document.documentElement.scrollWidth")
    assert width <= PHONE["width"], f"the page is {width} px wide on a {PHONE['width']} px screen"


def test_phone_layout(phone_ui: Ui, server: Server):
    ui = phone_ui
    page = ui.page
    key = server.key("manager", "phone")
    _, plan = planned(server, key, json.loads(TABLE_1.read_text()))
    ui.sign_in(key)
    page.get_by_role("link", name="table-1").wait_for()
    no_page_overflow(page)

    page.get_by_role("link", name="table-1").click()
    page.locator("tr[data-robot=A]").wait_for()
    no_page_overflow(page)
    box = page.locator("svg.site-map").bounding_box()
    assert 300 < box["width"] <= PHONE["width"] and box["x"] >= 0
    robots_box = page.get_by_role("region", name="Robots table")
    assert robots_box.evaluate("el => getComputedStyle(el).overflowX") == "auto"
    choose_mode(page, "Place a robot")
    page.touchscreen.tap(*cell_point(page, 6, 2))
    form = page.locator("form[data-form=robot]")
    assert form.locator("fieldset.cell-fields").get_by_label("x").input_value() == "6"
    assert form.locator("fieldset.cell-fields").get_by_label("y").input_value() == "2"

    page.goto(f"{ui.base}/#/plans/{plan['id']}")
    wait_for_status(page, "succeeded")
    no_page_overflow(page)
    gantt = page.get_by_role("region", name="Schedule chart")
    assert gantt.evaluate("el => el.scrollWidth > el.clientWidth")  # the chart scrolls in its box
    cell = page.locator('td.score[data-i="2"][data-j="1"]')
    cell.scroll_into_view_if_needed()
    cell.tap()
    tip = page.locator(".tooltip")
    tip.wait_for()
    tip_box = tip.bounding_box()
    assert tip_box["x"] >= 0 and tip_box["x"] + tip_box["width"] <= PHONE["width"]
    assert "C for Transport Module" in tip.inner_text()
