"""Keyboard and assistive-technology basics: every control has a name, no positive tabindex, a
visible focus ring, the skip link, one tab stop into the heatmap, the dialog's focus handling."""

from __future__ import annotations

import json

import pytest

from tests.conftest import TABLE_1
from tests.dashboard.conftest import Server, Ui
from tests.dashboard.helpers import wait_for_status

pytestmark = [pytest.mark.browser, pytest.mark.slow]

UNNAMED = """() => [...document.querySelectorAll('input, select, textarea, button, a[href], [tabindex="0"]')]
  .filter((el) => el.offsetParent !== null || el.tagName === 'svg')
  .filter((el) => {
    const named = (el.labels && el.labels.length) || el.getAttribute('aria-label') || el.getAttribute('aria-labelledby')
      || (['BUTTON', 'A', 'TD', 'TH'].includes(el.tagName) && el.textContent.trim());
    return !named;
  }).map((el) => el.outerHTML.slice(0, 120))"""
POSITIVE_TABINDEX = "() => [...document.querySelectorAll('[tabindex]')].filter((el) => el.tabIndex > 0).length"


def test_keyboard_and_names(ui: Ui, server: Server):
    key = server.key()
    site = server.post("/v1/sites/import", key, json.loads(TABLE_1.read_text()))
    page = ui.page
    ui.sign_in(key)

    # After a page load the skip link comes first; it moves focus to the content.
    page.get_by_role("link", name="table-1").wait_for()  # (a reload would abort the list's request)
    page.reload()
    page.get_by_role("heading", name="Sites", level=1).wait_for()
    page.keyboard.press("Tab")
    assert page.evaluate("document.activeElement.textContent") == "Skip to the content"
    page.keyboard.press("Enter")
    assert page.evaluate("document.activeElement.id") == "main"

    # Sites page: names, tab order, visible focus.
    assert page.evaluate(UNNAMED) == []
    assert page.evaluate(POSITIVE_TABINDEX) == 0
    page.keyboard.press("Tab")
    outline = page.evaluate("getComputedStyle(document.activeElement).outlineStyle")
    assert outline not in ("none", ""), outline

    # The delete dialog: focus goes in, Escape cancels, focus comes back.
    delete = page.get_by_role("button", name="Delete site table-1")
    delete.focus()
    page.keyboard.press("Enter")
    dialog = page.get_by_role("dialog", name="Delete site “table-1”?")
    dialog.wait_for()
    assert page.evaluate("document.activeElement.textContent") == "Cancel"
    page.keyboard.press("Escape")
    assert dialog.count() == 0
    assert page.evaluate("document.activeElement.getAttribute('aria-label')") == "Delete site table-1"
    assert server.get(f"/v1/sites/{site['id']}", key)["name"] == "table-1"

    # Site page: the map is one tab stop; every control named.
    page.get_by_role("link", name="table-1").press("Enter")
    page.locator("tr[data-robot=A]").wait_for()
    assert page.evaluate("document.activeElement.tagName") == "H1"
    assert page.evaluate(UNNAMED) == []
    assert page.evaluate(POSITIVE_TABINDEX) == 0
    page.get_by_role("button", name="Edit robot A").press("Enter")
    assert page.evaluate("document.activeElement.value") == "A"  # focus lands in the form
    assert page.evaluate(UNNAMED) == []
    page.get_by_role("button", name="Cancel").press("Enter")
    page.locator("form.plan-form").get_by_role("button", name="Run a plan").press("Enter")
    wait_for_status(page, "succeeded")

    # Plan page: one tab stop into the heatmap; its cells are described by the tooltip.
    assert page.evaluate(UNNAMED) == []
    assert page.evaluate(POSITIVE_TABINDEX) == 0
    assert page.locator('table.heatmap-table td[tabindex="0"]').count() == 1
    page.get_by_role("region", name="Schedule chart").focus()
    for _ in range(40):
        page.keyboard.press("Tab")
        if page.evaluate("document.activeElement.classList.contains('score')"):
            break
    else:
        pytest.fail("Tab never reached the heatmap")
    assert page.locator(".tooltip").is_visible()
    page.keyboard.press("Tab")
    assert not page.evaluate("document.activeElement.classList.contains('score')")  # one stop only
    assert page.locator(".tooltip").is_hidden()
    assert page.get_by_role("progressbar").count() == 0  # hidden once the plan is done: the badge says it
    assert page.locator("#plan-progress").evaluate("el => el.labels[0].textContent") == "Progress"
