"""The API key and its role: remembered per browser (every tab) with a visible sign-out; 401 and 404 said
clearly; a server with HVBTA_AUTH=off needs no key."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

from tests.dashboard.conftest import DESKTOP, Server, Ui, make_ui, start_server

pytestmark = [pytest.mark.browser, pytest.mark.slow]


def test_the_key_is_remembered_per_browser_with_a_visible_sign_out(ui: Ui, server: Server, screenshot):
    page = ui.page
    ui.open()
    page.get_by_role("heading", name="Sign in").wait_for()
    assert page.get_by_label("API key").get_attribute("type") == "password"
    assert page.evaluate("document.activeElement.tagName") == "BODY"  # a page load leaves focus at the top
    key = server.key("admin", "site office")
    ui.sign_in(key)
    caller = page.get_by_test_id("caller")
    assert caller.inner_text().split() == ["Signed", "in", "as", "site", "office", "admin"]
    assert page.evaluate("localStorage.getItem('hvbta.apiKey')") == key
    assert page.evaluate("sessionStorage.length") == 0
    page.get_by_role("region", name="Site list").wait_for()  # (a reload would abort the list's request)
    page.reload()
    page.get_by_test_id("caller").wait_for()  # kept across reloads
    second = page.context.new_page()  # a second tab of the browser: signed in without asking
    second.goto(f"{ui.base}/#/")
    second.get_by_test_id("caller").wait_for()
    assert "site office" in second.get_by_test_id("caller").inner_text()
    sign_out = page.get_by_role("button", name="Sign out")
    assert sign_out.is_visible()
    sign_out.click()
    page.get_by_role("heading", name="Sign in").wait_for()
    assert "You are signed out" in page.locator("#key-error").inner_text()
    assert page.get_by_label("API key").get_attribute("aria-invalid") is None  # a sign-out is not an error
    assert page.evaluate("localStorage.getItem('hvbta.apiKey')") is None
    second.get_by_role("heading", name="Sign in").wait_for()  # the other tab follows
    assert "signed out in another tab" in second.locator("#key-error").inner_text()
    screenshot(second, "sign-in", full_page=False)
    second.close()


def test_a_wrong_key_is_refused_with_the_api_message(ui: Ui, server: Server):
    page = ui.page
    ui.expect(401, "/v1/keys/me")
    ui.open()
    page.get_by_label("API key").fill("hvbta_not-a-key")
    page.get_by_role("button", name="Use this key").click()
    message = page.locator("#key-error")
    message.wait_for()
    assert message.inner_text() == "The API refused the key: the API key is unknown or revoked"
    key_input = page.get_by_label("API key")
    assert key_input.get_attribute("aria-invalid") == "true"
    assert "key-error" in key_input.get_attribute("aria-describedby").split()
    assert page.evaluate("localStorage.getItem('hvbta.apiKey')") is None


def test_a_revoked_key_signs_out_on_the_next_request(ui: Ui, server: Server):
    page = ui.page
    key = server.key("manager", "temp")
    site = server.post("/v1/sites", key, {"name": "short-lived", "width": 4, "height": 4})
    ui.sign_in(key)
    page.get_by_role("link", name="short-lived").wait_for()
    key_id = server.get("/v1/keys/me", key)["key_id"]
    revoked = server.api.client.delete(f"/v1/keys/{key_id}", headers=server.api.admin)
    assert revoked.status_code == 204
    ui.expect(401, f"/v1/sites/{site['id']}")
    ui.expect(401, "/v1/dashboard/choices", required=False)  # asked beside the site, it may come too
    page.get_by_role("link", name="short-lived").click()
    page.locator("#key-error").get_by_text("the API key is unknown or revoked").wait_for()
    page.get_by_role("heading", name="Sign in").wait_for()


def test_missing_and_foreign_sites_and_plans_are_404(ui: Ui, server: Server):
    page = ui.page
    other = server.key("manager", "other crew")
    theirs = server.post("/v1/sites", other, {"name": "not yours", "width": 4, "height": 4})
    key = server.key("manager", "me")
    ui.sign_in(key)
    ui.expect(404, f"/v1/sites/{theirs['id']}")
    page.goto(f"{ui.base}/#/sites/{theirs['id']}")
    page.get_by_role("heading", name="Not found").wait_for()
    text = page.locator(".error-page").inner_text()
    assert f"site {theirs['id']} not found" in text and "another manager" in text
    assert "not yours" not in page.content()
    ui.expect(404, "/v1/plans/2147483647")
    page.goto(f"{ui.base}/#/plans/2147483647")
    page.locator(".error-page").get_by_text("plan 2147483647 not found").wait_for()
    page.goto(f"{ui.base}/#/nowhere")
    page.get_by_role("heading", name="Page not found").wait_for()
    page.get_by_role("link", name="Back to the sites").click()
    page.get_by_role("heading", name="Sites", level=1).wait_for()


@pytest.fixture
def open_server(tmp_path: Path) -> Iterator[Server]:
    yield from start_server(tmp_path, auth="off")


def test_auth_off_needs_no_key(browser: Any, open_server: Server):
    for ui in make_ui(browser, open_server, DESKTOP):
        page = ui.page
        ui.open()
        caller = page.get_by_test_id("caller")
        caller.wait_for()
        assert "No key needed (HVBTA_AUTH=off)" in caller.inner_text() and "admin" in caller.inner_text()
        assert page.get_by_role("button", name="Sign out").count() == 0
        page.get_by_role("heading", name="Sites", level=1).wait_for()
        assert page.evaluate("localStorage.length") == 0
