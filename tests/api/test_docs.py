"""The API documentation (Swagger UI) renders with no network but the API's own address."""

from __future__ import annotations

from typing import Any
from urllib.parse import urlsplit

import pytest

from tests.api.harness import Api, serve_in_thread

CHROMIUM_ARGS = ["--no-sandbox", "--disable-gpu", "--disable-background-networking", "--no-first-run"]


def test_the_pages_load_only_local_assets(api_sqlite: Api):
    page = api_sqlite.client.get("/v1/docs")
    assert page.status_code == 200 and "cdn" not in page.text.lower() and "googleapis" not in page.text
    for asset in ("swagger-ui-bundle.js", "swagger-ui.css"):
        assert f"/v1/docs/assets/{asset}" in page.text
        assert api_sqlite.client.get(f"/v1/docs/assets/{asset}").status_code == 200


@pytest.mark.browser
def test_the_docs_render_offline(api_sqlite: Api, playwright: Any, chromium_path: str):
    with serve_in_thread(api_sqlite.app) as base:
        browser = playwright.chromium.launch(executable_path=chromium_path, headless=True, args=CHROMIUM_ARGS)
        try:
            page = browser.new_page()
            elsewhere: list[str] = []

            def only_local(route: Any) -> None:
                if urlsplit(route.request.url).netloc == urlsplit(base).netloc:
                    route.continue_()
                else:
                    elsewhere.append(route.request.url)
                    route.abort()

            page.route("**/*", only_local)
            page.goto(base + "/v1/docs")
            page.wait_for_selector(".swagger-ui .opblock-tag", timeout=30_000)
            assert page.locator("text=sites").first.is_visible()
            assert elsewhere == []
        finally:
            browser.close()
