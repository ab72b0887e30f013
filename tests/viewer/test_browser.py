"""The viewer and the replay in a real browser: headless Debian chromium with software WebGL.

``hvbta viewer`` runs as a real process on a seeded SQLite database; Playwright drives
chromium (``chromium_path``) with SwiftShader. Checked: the canvas renders something (not
blank), stays still while paused and changes after Play; a second tab has its own clock;
a plan that succeeds while the viewer runs is shown; nothing but the viewer itself is
contacted. The replay HTML, opened from a file with every non-file request refused, does
the same. With ``HVBTA_DOCS_SCREENSHOTS=1``, :func:`test_docs_screenshots` writes the
screenshots of docs/viewer.md (the bundled 30-robot construction site) to ``docs/``.
"""

from __future__ import annotations

import io
import json
import os
import queue
import re
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from playwright.sync_api import expect

from app.apikeys import create_key
from app.db import create_db_engine, session_scope
from app.viewer.replay import replay_html
from app.viewer.store import PlanStore, read_only_engine
from app.viewer.tokens import mint
from tests.conftest import ROOT
from tests.viewer.conftest import add_plan, seed

pytestmark = [pytest.mark.browser, pytest.mark.slow]

CHROMIUM_ARGS = ["--use-angle=swiftshader", "--enable-unsafe-swiftshader", "--no-sandbox",
                 "--disable-background-networking", "--disable-component-update", "--no-first-run"]
VIEWPORT = {"width": 1000, "height": 700}  # small: software rendering costs CPU per pixel
SCENE = (slice(160, 680), slice(0, 640))  # rows, columns of the screenshot left of the GUI panel, below notices
DOCS = ROOT / "docs"


def pixels(png: bytes) -> np.ndarray:
    from PIL import Image

    return np.asarray(Image.open(io.BytesIO(png)).convert("RGB")).astype(np.int16)[SCENE]


def not_blank(img: np.ndarray) -> bool:
    colours = np.unique(img.reshape(-1, 3) // 8, axis=0)
    return len(colours) > 40 and float(img.std()) > 8


def changed_share(a: np.ndarray, b: np.ndarray) -> float:
    return float((np.abs(a - b).sum(axis=2) > 30).mean())


WAIT_S = 120.0  # software WebGL on a loaded machine: conditions come late, but they come
WAIT_MS = int(WAIT_S * 1000)  # the deadline of every Playwright action, wait and expectation (it only stops a hang)
SETTLE_FRAMES = 10  # a picture is settled when it is the same after the browser has drawn this many frames


def new_context(browser, **options: Any):
    """A browser context whose every action, navigation and wait has the generous deadline."""
    context = browser.new_context(**options)
    context.set_default_timeout(WAIT_MS)
    context.set_default_navigation_timeout(WAIT_MS)
    return context


def frames(page, n: int) -> None:
    """Return once the browser has drawn ``n`` more animation frames (its own pace: slower under load)."""
    page.evaluate("() => { window.__hvbtaFrames = 0; }")
    page.wait_for_function(f"() => ++window.__hvbtaFrames >= {n}", polling="raf")


def settled(page, *, timeout: float = WAIT_S) -> np.ndarray:
    """A screenshot once the canvas shows something and stays the same over ``SETTLE_FRAMES``
    frames of the browser (labels render late)."""
    deadline = time.monotonic() + timeout
    last = pixels(page.screenshot())
    while time.monotonic() < deadline:
        frames(page, SETTLE_FRAMES)
        now = pixels(page.screenshot())
        if not_blank(now) and changed_share(last, now) < 0.0005:
            return now
        last = now
    raise AssertionError("the canvas never settled into a rendered picture")


def changed_from(page, before: np.ndarray, *, share: float = 0.002, timeout: float = WAIT_S) -> np.ndarray:
    """A screenshot once the canvas differs from ``before`` in more than ``share`` of its pixels."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        now = pixels(page.screenshot())
        if not_blank(now) and changed_share(before, now) > share:
            return now
        frames(page, 2)
    raise AssertionError("the picture did not change")


def close_notices(page) -> None:
    buttons = page.locator(".mantine-Notification-root button")
    for k in range(buttons.count()):
        buttons.nth(k).click()


def time_step(page):
    """The number box beside the time-step slider (the panel's only text input)."""
    return page.locator("input[type=text]").first


WRITE_DOCS = os.environ.get("HVBTA_DOCS_SCREENSHOTS") in ("1", "yes", "true")


@pytest.fixture(scope="module")
def browser(playwright: Any, chromium_path: str) -> Iterator[object]:
    chromium = playwright.chromium.launch(executable_path=chromium_path, headless=True, args=CHROMIUM_ARGS)
    yield chromium
    chromium.close()


class ViewerProcess:
    """``hvbta viewer --port 0`` as a child process; :attr:`url` once it serves."""

    def __init__(self, database_url: str):
        env = dict(os.environ, HVBTA_DATABASE_URL=database_url, HVBTA_VIEWER_POLL_SECONDS="0.5", HVBTA_LOG_FORMAT="text")
        self.proc = subprocess.Popen([sys.executable, "-m", "app.cli", "viewer", "--port", "0"], cwd=ROOT, env=env,
                                     stderr=subprocess.PIPE, stdout=subprocess.DEVNULL, text=True)
        self.lines: queue.Queue[str] = queue.Queue()
        self.log: list[str] = []
        threading.Thread(target=self._read, daemon=True).start()
        deadline = time.monotonic() + WAIT_S
        self.url = ""
        while not self.url:
            try:
                line = self.lines.get(timeout=max(0.1, deadline - time.monotonic()))
            except queue.Empty:
                self.stop()
                raise AssertionError("hvbta viewer did not start:\n" + "".join(self.log)) from None
            match = re.search(r"hvbta viewer: serving (http://\S+)", line)
            if match:
                self.url = match.group(1)

    def _read(self) -> None:
        assert self.proc.stderr is not None
        for line in self.proc.stderr:
            self.log.append(line)
            self.lines.put(line)

    def stop(self) -> int:
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGTERM)
            try:
                self.proc.wait(timeout=15)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()
        return self.proc.returncode


def viewer_link(database_url: str, viewer_url: str, role: str = "admin") -> str:
    """The viewer link the dashboard hands over (``POST /v1/viewer/token``) for a new key of ``role``."""
    engine = create_db_engine(database_url)
    try:
        with session_scope(engine) as session:
            row, _ = create_key(session, f"viewer {role}", role)
            token, _ = mint(int(row.id), row.key_hash)
    finally:
        engine.dispose()
    return f"{viewer_url}?token={token}"


def test_the_viewer_renders_plays_offers_new_plans_and_keeps_tabs_apart(browser, seeded_db, table1):
    viewer = ViewerProcess(seeded_db.url)
    context = new_context(browser, viewport=VIEWPORT)
    try:
        host = viewer.url.rstrip("/").split("//")[1]
        foreign: list[str] = []
        context.on("request", lambda r: None if r.url.startswith(("data:", "blob:")) or host in r.url else foreign.append(r.url))
        page = context.new_page()
        page.goto(viewer.url)  # not from the dashboard: no sites, a sign-in page
        page.get_by_role("heading", name="Open the viewer from the dashboard").wait_for()
        page.goto(viewer_link(seeded_db.url, viewer.url))
        expect(page).to_have_url(viewer.url, timeout=WAIT_MS)  # the token left the address bar
        page.wait_for_selector("canvas")
        page.get_by_text(f"plan #{seeded_db.plan_id}", exact=False).first.wait_for()
        close_notices(page)
        still = settled(page)

        page.get_by_role("button", name="Play").click()
        page.get_by_role("button", name="Pause").wait_for()
        changed_from(page, still)  # the robots move

        page.get_by_role("button", name="Play").wait_for()  # played to the end, stopped there
        expect(time_step(page)).to_have_value("17", timeout=WAIT_MS)  # Table I's plan: the last task ends at step 17
        other = context.new_page()  # a second tab of the same browser (signed in): its own GUI and clock
        other.goto(viewer.url)
        other.get_by_role("button", name="Play").wait_for()
        expect(time_step(other)).to_have_value("0", timeout=WAIT_MS)
        expect(time_step(page)).to_have_value("17", timeout=WAIT_MS)
        other.close()  # software rendering of two tabs halves the CPU of each

        ended = settled(page)
        page.get_by_label("Robot", exact=True).click()
        page.get_by_role("option", name="A", exact=True).click()
        page.get_by_text("Robot A", exact=False).first.wait_for()
        selected = changed_from(page, ended)  # the halo, A's path thick and its task outlined

        page.locator("label", has_text="Space-time").click()
        page.get_by_role("button", name="Play").click()  # from the end: starts again at 0
        changed_from(page, selected, share=0.01)  # paths and robots rose, the camera stood back
        page.get_by_role("button", name="Play").wait_for()  # at the end again

        new_plan = add_plan(seeded_db.url, seeded_db.site_id, result=table1[1])
        offer = page.get_by_role("button", name=f"Show plan #{new_plan}")
        offer.wait_for()  # offered, not jumped to: "Follow new plans" is off
        offer.click()
        page.get_by_text(f"plan #{new_plan}", exact=False).first.wait_for()
        offer.wait_for(state="hidden")
        page.locator("label", has_text="Follow new plans").click()  # on: the next plan is shown at once
        broken = json.loads(json.dumps(table1[1]))
        broken["paths"]["ghost"] = [[0, 0, 0]]  # a stored result that does not fit its snapshot
        add_plan(seeded_db.url, seeded_db.site_id, result=broken)
        page.get_by_text("result.paths.ghost: robot 'ghost' is not in the snapshot").wait_for()
        expect(page.get_by_role("button", name="Play")).to_have_count(1, timeout=WAIT_MS)  # the last good plan stays drawn
        assert foreign == [], foreign
    finally:
        context.close()
        code = viewer.stop()
    assert code == 0, "".join(viewer.log)
    assert "Traceback" not in "".join(viewer.log), "".join(viewer.log)


def test_the_replay_opens_offline_from_a_file_and_animates(browser, table1, tmp_path: Path):
    path = tmp_path / "replay.html"
    path.write_text(replay_html(*table1, plan="plan #1"), encoding="utf-8")
    context = new_context(browser, viewport=VIEWPORT)
    refused: list[str] = []

    def only_files(route) -> None:
        url = route.request.url
        if url.startswith(("file:", "data:", "blob:")):
            route.continue_()
        else:
            refused.append(url)
            route.abort()

    try:
        context.route("**/*", only_files)
        page = context.new_page()
        page.goto(path.as_uri())
        expect(page).to_have_title("Replay · table-1 · plan #1", timeout=WAIT_MS)
        page.get_by_role("heading", name="table-1 · plan #1 — 17 steps").wait_for()
        page.wait_for_selector("canvas")
        close_notices(page)
        pause, play = page.locator("svg.tabler-icon-player-pause-filled"), page.locator("svg.tabler-icon-player-play-filled")
        pause.click()  # it plays on open (and loops): pause it
        play.wait_for()  # paused: the bar offers Play
        paused = settled(page)
        play.click()
        pause.wait_for()  # playing again
        changed_from(page, paused)  # it animates
        assert refused == [], refused
    finally:
        context.close()


@pytest.mark.skipif(not WRITE_DOCS, reason="writes docs/viewer*.png only with HVBTA_DOCS_SCREENSHOTS=1")
def test_docs_screenshots(browser, tmp_path: Path):
    scenario = json.loads((ROOT / "app" / "engine" / "data" / "construction-30x60.json").read_text())
    db = seed(tmp_path / "hvbta.db", scenario)
    viewer = ViewerProcess(db.url)
    context = new_context(browser, viewport={"width": 1400, "height": 860})
    try:
        page = context.new_page()
        page.goto(viewer_link(db.url, viewer.url))
        page.get_by_text(f"plan #{db.plan_id}", exact=False).first.wait_for()
        page.get_by_role("textbox").first.fill("150")  # the time step
        page.get_by_role("textbox").first.press("Enter")
        page.get_by_label("Robot", exact=True).click()
        page.get_by_role("option", name="crane-01", exact=True).click()
        page.get_by_text("Robot crane-01", exact=False).first.wait_for()
        page.get_by_text("Legend").click()
        close_notices(page)
        settled(page)
        page.screenshot(path=str(DOCS / "viewer.png"))
        page.locator("label", has_text="Space-time").click()
        close_notices(page)
        settled(page)
        page.screenshot(path=str(DOCS / "viewer-space-time.png"))
    finally:
        context.close()
        viewer.stop()
    engine = read_only_engine(db.url)
    snapshot, result = PlanStore(engine).plan(db.plan_id)
    engine.dispose()
    path = tmp_path / "replay.html"
    path.write_text(replay_html(snapshot, result, plan=f"plan #{db.plan_id}"), encoding="utf-8")
    context = new_context(browser, viewport={"width": 1400, "height": 860})
    try:
        page = context.new_page()
        page.goto(path.as_uri())
        page.wait_for_selector("canvas")
        page.locator("svg.tabler-icon-player-pause-filled").click()
        page.locator("input").first.fill("150")  # the bar's clock counts plan steps
        close_notices(page)
        settled(page)
        page.screenshot(path=str(DOCS / "viewer-replay.png"))
    finally:
        context.close()
