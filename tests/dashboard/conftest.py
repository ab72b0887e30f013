"""Fixtures of the dashboard tests: a real server with a worker, chromium, and a strict page.

* ``server`` (per module) — the whole API on a SQLite database of its own, served by uvicorn on
  a free port (:func:`tests.api.harness.serve_in_thread`) with the dashboard at ``/``, and a
  plan worker thread on the same database and queue (quick polling, see :data:`WORKER`).
* ``browser`` (per session) — Debian chromium, headless, driven by Playwright.
* ``ui`` — a fresh browser context (1280 × 900) and page that **fails the test** on any console
  error, uncaught exception, failed request or HTTP error answer the test did not declare with
  :meth:`Ui.expect` (the API's own answers to bad input are declared: Chrome logs each as
  "Failed to load resource"). ``phone_ui`` is the same at 390 × 844 with touch.
"""

from __future__ import annotations

import os
import re
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import pytest

from app.db import create_db_engine, migrate
from app.jobs.worker import PlanWorker, run_in_thread
from tests.api.harness import Api, make_api, serve_in_thread
from tests.conftest import ROOT

# Quick queue and events, as in tests/jobs, but a heartbeat timeout that survives a busy machine
# (the worker shares its process with the server and the browser driver).
WORKER = {"heartbeat_seconds": 0.5, "heartbeat_timeout_seconds": 15.0, "progress_seconds": 0.1,
          "queue_poll_seconds": 0.02, "events_poll_seconds": 0.05, "shutdown_grace_seconds": 2.0}

CHROMIUM_ARGS = ["--no-sandbox", "--disable-gpu", "--disable-background-networking", "--disable-component-update",
                 "--no-first-run"]
DESKTOP = {"width": 1440, "height": 900}
PHONE = {"width": 390, "height": 844}
WAIT_MS = 60_000
DOCS = ROOT / "docs"
WRITE_DOCS = os.environ.get("HVBTA_DOCS_SCREENSHOTS") in ("1", "yes", "true")
FAILED_LOAD = re.compile(r"Failed to load resource: the server responded with a status of (\d{3})")


@dataclass
class Server:
    api: Api
    url: str
    worker: PlanWorker

    def key(self, role: str = "manager", name: str = "crew") -> str:
        """A new API key of ``role`` (the key itself, not the header)."""
        return self.api.key(role, name)["Authorization"].removeprefix("Bearer ")

    def get(self, path: str, key: str) -> Any:
        response = self.api.client.get(path, headers={"Authorization": f"Bearer {key}"})
        assert response.status_code == 200, response.text
        return response.json()

    def post(self, path: str, key: str, body: Any) -> Any:
        response = self.api.client.post(path, json=body, headers={"Authorization": f"Bearer {key}"})
        assert response.status_code in (200, 201, 202), response.text
        return response.json()


def start_server(tmp: Path, **settings: Any) -> Iterator[Server]:
    url = f"sqlite:///{tmp / 'hvbta.db'}"
    migrate(url)
    engine = create_db_engine(url)
    try:
        with make_api("sqlite", url, engine, tmp, **(WORKER | settings)) as api, serve_in_thread(api.app) as base:
            worker = PlanWorker(api.settings, engine=engine)
            run_in_thread(worker)
            try:
                yield Server(api, base, worker)
            finally:
                worker.stop()
    finally:
        engine.dispose()


@pytest.fixture(scope="module")
def server(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Server]:
    yield from start_server(tmp_path_factory.mktemp("dashboard"))


@pytest.fixture(scope="session")
def browser(playwright: Any, chromium_path: str) -> Iterator[Any]:
    chromium = playwright.chromium.launch(executable_path=chromium_path, headless=True, args=CHROMIUM_ARGS)
    yield chromium
    chromium.close()


@dataclass
class Ui:
    """A page of the dashboard with a strict watch on errors."""

    page: Any
    base: str
    expected: list[tuple[int, str]] = field(default_factory=list)
    allowed: list[tuple[int, str]] = field(default_factory=list)
    problems: list[str] = field(default_factory=list)
    http_errors: list[tuple[int, str]] = field(default_factory=list)
    console_errors: list[tuple[str, str]] = field(default_factory=list)

    def expect(self, status: int, path: str, *, required: bool = True) -> None:
        """An error answer ``status`` from a URL containing ``path`` is part of the test (once or more;
        ``required=False``: it may come, as a request racing the one that signs out)."""
        (self.expected if required else self.allowed).append((status, path))

    def _expected(self, status: int, url: str) -> bool:
        return any(status == s and p in url for s, p in self.expected + self.allowed)

    def open(self, hash_: str = "#/") -> None:
        self.page.goto(f"{self.base}/{hash_}")

    def sign_in(self, key: str, hash_: str = "#/") -> None:
        self.open(hash_)
        self.page.get_by_label("API key").fill(key)
        self.page.get_by_role("button", name="Use this key").click()
        self.page.get_by_test_id("caller").wait_for()

    def check(self) -> None:
        failures = list(self.problems)
        for status, url in self.http_errors:
            if not self._expected(status, url):
                failures.append(f"unexpected HTTP {status} from {url}")
        for text, url in self.console_errors:
            match = FAILED_LOAD.search(text)
            if not (match and self._expected(int(match.group(1)), url)):
                failures.append(f"console error: {text} ({url})")
        for status, path in self.expected:
            if not any(s == status and path in u for s, u in self.http_errors):
                failures.append(f"the test expected HTTP {status} from …{path}, which never came")
        assert not failures, "\n".join(failures)


def make_ui(browser: Any, server: Server, viewport: dict[str, int], **context: Any) -> Iterator[Ui]:
    ctx = browser.new_context(viewport=viewport, **context)
    ctx.set_default_timeout(WAIT_MS)  # every action and wait: generous, it only stops a hang
    page = ctx.new_page()
    ui = Ui(page, server.url)
    page.on("console", lambda msg: ui.console_errors.append((msg.text, msg.location.get("url", "")))
            if msg.type in ("error", "assert") else None)
    page.on("pageerror", lambda exc: ui.problems.append(f"uncaught exception: {exc}"))
    page.on("requestfailed", lambda req: ui.problems.append(f"request failed: {req.method} {req.url}: {req.failure}"))
    page.on("response", lambda res: ui.http_errors.append((res.status, res.url)) if res.status >= 400 else None)
    try:
        yield ui
        ui.check()
    finally:
        ctx.close()


@pytest.fixture
def ui(browser: Any, server: Server) -> Iterator[Ui]:
    yield from make_ui(browser, server, DESKTOP)


@pytest.fixture
def phone_ui(browser: Any, server: Server) -> Iterator[Ui]:
    yield from make_ui(browser, server, PHONE, is_mobile=True, has_touch=True)


@pytest.fixture
def screenshot() -> Callable[[Any, str], None]:
    """``screenshot(page or locator, name)`` writes docs/dashboard-<name>.png when HVBTA_DOCS_SCREENSHOTS=1
    (a locator: that element only; a page: the whole page, or the first screen with ``full_page=False``)."""

    def take(target: Any, name: str, full_page: bool = True) -> None:
        if not WRITE_DOCS:
            return
        path = str(DOCS / f"dashboard-{name}.png")
        if hasattr(target, "goto"):
            target.screenshot(path=path, full_page=full_page)
        else:
            target.screenshot(path=path)

    return take
