"""``hvbta bench viewer``: the viewer's start-up and the cost of drawing a big plan.

The plan: ``--robots`` robots (default 100) and as many tasks of the generated
modular-construction fleet and work package (:func:`app.engine.scenarios.generate`), put on
random free cells of a ``--side`` × ``--side`` site (default 64 × 64) with a share
``--obstacles`` of random obstacle cells (the largest connected free area is used), planned
by the real pipeline (``--planner``, ECBS by default). Measured, medians of ``--repeat`` runs:

* **start-up**: ``hvbta viewer --port 0`` as a new process on a SQLite database holding
  that plan, until its first ``GET /`` answers 200 (imports, database, viser, the page);
  the target (``TARGET_STARTUP_S``) is 3 s;
* **scene**: :func:`~app.viewer.scene.build_scene` from the stored documents (validation
  included), and drawing it into a viser scene (:class:`~app.viewer.draw.SceneDrawing`:
  every node and its messages);
* **frame**: one :meth:`SceneDrawing.set_time` while playing, averaged over the frames of
  the whole plan at 4 frames per step (what the ticker does 20 times a second: the
  budget of a frame is 50 ms);
* **replay**: :func:`~app.viewer.replay.replay_html` of the plan, time and size;
* the same scene and drawing on a ``--big-side`` site (default 256 × 256, a share
  ``--big-obstacles`` of obstacles: thousands of boxes in one batched mesh).

Ratios are of figures measured in this run (or of the run against the targets).
"""

from __future__ import annotations

import http.client
import json
import os
import re
import statistics
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import click
import numpy as np

from app.config import PROJECT_ROOT

TARGET_STARTUP_S = 3.0
FRAME_BUDGET_MS = 50.0
FRAMES_PER_STEP = 4


def bench_scenario(robots: int, side: int, obstacles: float, seed: int) -> dict[str, Any]:
    """The generated fleet and ``robots`` tasks, re-placed on a random ``side`` × ``side`` site. Deterministic."""
    from app.engine.mapf.grid import Grid
    from app.engine.scenarios import generate

    doc = generate(robots, robots, seed)
    rng = np.random.default_rng(seed)
    blocked = rng.random((side, side)) < obstacles  # [y, x]
    cells = [(x, y) for y in range(side) for x in range(side) if blocked[y, x]]
    grid = Grid(side, side, cells)
    free = np.flatnonzero(~grid.blocked)
    # the largest connected free area: BFS from free cells until one reaches most of them
    best: np.ndarray | None = None
    for start in rng.choice(free, size=min(8, len(free)), replace=False):
        reach = np.flatnonzero(grid.distances_from(int(start)) >= 0)
        if best is None or len(reach) > len(best):
            best = reach
    assert best is not None
    need = len(doc["robots"]) + len(doc["tasks"])
    if len(best) < need:
        raise click.BadParameter(f"{side}×{side} with {obstacles:g} obstacles has room for {len(best)} of {need} robots and tasks",
                                 param_hint="--side")
    spots = rng.choice(best, size=need, replace=False)
    xy = [[int(c % side), int(c // side)] for c in spots]
    doc["site"] = {**doc["site"], "name": f"bench-{side}x{side}-{robots}", "width": side, "height": side,
                   "obstacles": [list(c) for c in cells]}
    for k, robot in enumerate(doc["robots"]):
        robot["start"] = xy[k]
    for k, task in enumerate(doc["tasks"]):
        task["location"] = xy[len(doc["robots"]) + k]
    return doc


def seed_database(path: Path, snapshot: dict[str, Any], result: dict[str, Any]) -> str:
    """A migrated SQLite file holding the site of ``snapshot`` and its succeeded plan; its URL."""
    from app.db import create_db_engine, migrate, row_id, session_scope
    from app.documents import import_scenario
    from app.models import Plan, utcnow

    url = f"sqlite:///{path}"
    migrate(url)
    engine = create_db_engine(url)
    try:
        with session_scope(engine) as session:
            site = import_scenario(session, snapshot, owner_id=None, max_grid_side=1 << 30)
            session.flush()
            session.add(Plan(site_id=row_id(site), site_revision=1, status="succeeded", snapshot=snapshot, result=result,
                             finished_at=utcnow()))
    finally:
        engine.dispose()
    return url


def startup_seconds(database_url: str, timeout: float = 60.0) -> float:
    """Seconds from starting ``hvbta viewer --port 0`` to its first ``GET /`` answered 200."""
    env = dict(os.environ, HVBTA_DATABASE_URL=database_url, HVBTA_LOG_FORMAT="text")
    start = time.perf_counter()
    proc = subprocess.Popen([sys.executable, "-m", "app.cli", "viewer", "--port", "0"], cwd=PROJECT_ROOT, env=env,
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    try:
        assert proc.stderr is not None
        port = None
        for line in proc.stderr:
            match = re.search(r"hvbta viewer: serving http://[^:/]+:(\d+)/", line)
            if match:
                port = int(match.group(1))
                break
            if time.perf_counter() - start > timeout:
                break
        if port is None:
            raise click.ClickException("hvbta viewer did not start")
        while True:
            conn = http.client.HTTPConnection("127.0.0.1", port, timeout=5)
            try:
                conn.request("GET", "/")
                response = conn.getresponse()
                response.read()
                if response.status in (200, 401):  # 401: the door's sign-in page (no viewer link): it serves
                    return time.perf_counter() - start
            except OSError:
                pass
            finally:
                conn.close()
            if time.perf_counter() - start > timeout:
                raise click.ClickException("hvbta viewer never answered GET /")
            time.sleep(0.01)
    finally:
        proc.terminate()
        try:
            proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()


def _median_s(fn: Callable[[], Any], repeat: int) -> tuple[float, Any]:
    times, out = [], None
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times), out


def measure(robots: int, side: int, obstacles: float, big_side: int, big_obstacles: float, seed: int, repeat: int,
            planner: str, progress: Callable[[str], None]) -> dict[str, Any]:
    from app.engine.pipeline import PlanOptions, run_plan
    from app.engine.profiles import load_scenario
    from app.viewer.client import quiet_server, stop_quietly
    from app.viewer.draw import SceneDrawing
    from app.viewer.replay import replay_html
    from app.viewer.scene import build_scene, default_options

    progress(f"planning {robots} robots on {side}×{side} ({planner})")
    snapshot = bench_scenario(robots, side, obstacles, seed)
    t0 = time.perf_counter()
    result = run_plan(load_scenario(snapshot), PlanOptions(planner=planner, explain_cells=False, seed=seed)).to_json()
    plan_s = time.perf_counter() - t0
    if result["status"] != "succeeded":
        raise click.ClickException(f"the benchmark plan failed: {result['error']['message']}")
    result = json.loads(json.dumps(result))  # as stored and read back
    rows: list[dict[str, Any]] = []
    notes: list[str] = []

    with tempfile.TemporaryDirectory(prefix="hvbta-bench-viewer-") as tmp:
        url = seed_database(Path(tmp) / "hvbta.db", snapshot, result)
        progress("viewer start-up")
        startup_seconds(url)  # warm the file cache once
        startups = []
        for _ in range(repeat):
            startups.append(startup_seconds(url))
    startup = statistics.median(startups)
    rows.append({"what": "start-up: hvbta viewer to first page", "site": "-", "median_ms": startup * 1000,
                 "detail": f"min {min(startups) * 1000:.0f} ms of {repeat}", "ratio": startup / TARGET_STARTUP_S,
                 "ratio_of": "of the 3 s target"})

    server = quiet_server("127.0.0.1", 0)
    try:
        def scene_rows(doc: dict[str, Any], res: dict[str, Any] | None, label: str) -> float:
            """Rows for building and drawing the scene of ``doc``; the drawing's median seconds."""
            build_s, scene = _median_s(lambda: build_scene(doc, res), repeat)

            draws = []
            for _ in range(repeat):
                t1 = time.perf_counter()
                with server.atomic():  # as a tab does it (ClientSession.show)
                    drawing = SceneDrawing(server.scene, scene, default_options(scene))
                draws.append(time.perf_counter() - t1)
                drawing.remove()
            draw_s = statistics.median(draws)
            what = f"{len(scene.robots)} robots, {len(scene.tasks)} tasks, {len(scene.site.obstacles)} obstacles, horizon {scene.horizon}"
            rows.append({"what": "build_scene (validate + timeline)", "site": label, "median_ms": build_s * 1000,
                         "detail": what, "ratio": None, "ratio_of": ""})
            rows.append({"what": "draw the scene into viser", "site": label, "median_ms": draw_s * 1000,
                         "detail": f"{len(scene.nodes(default_options(scene)))} nodes shown", "ratio": None, "ratio_of": ""})
            return draw_s

        progress("scene")
        draw_s = scene_rows(snapshot, result, f"{side}×{side}")
        scene = build_scene(snapshot, result)
        drawing = SceneDrawing(server.scene, scene, default_options(scene))
        times = np.arange(0, scene.horizon * FRAMES_PER_STEP + 1) / FRAMES_PER_STEP
        t1 = time.perf_counter()
        for t in times:
            with server.atomic():  # as a tab does it (ClientSession.set_time)
                drawing.set_time(float(t))
        frame_ms = (time.perf_counter() - t1) * 1000 / len(times)
        drawing.remove()
        rows.append({"what": "one frame while playing (set_time)", "site": f"{side}×{side}", "median_ms": frame_ms,
                     "detail": f"mean of {len(times)} frames", "ratio": frame_ms / FRAME_BUDGET_MS,
                     "ratio_of": "of a 50 ms frame (20 fps)"})
        progress("replay")
        replay_s, html = _median_s(lambda: replay_html(snapshot, result), max(1, min(repeat, 3)))
        rows.append({"what": "replay_html", "site": f"{side}×{side}", "median_ms": replay_s * 1000,
                     "detail": f"{len(html) / 1e6:.2f} MB", "ratio": None, "ratio_of": ""})
        if big_side:
            progress(f"{big_side}×{big_side} site")
            rng = np.random.default_rng(seed)
            blocked = rng.random((big_side, big_side)) < big_obstacles
            blocked[0, :] = False
            big = {"site": {"name": "big", "width": big_side, "height": big_side,
                            "obstacles": [[int(x), int(y)] for y, x in zip(*np.nonzero(blocked))]},
                   "robots": [{"name": f"r{k}", "start": [k, 0]} for k in range(min(20, big_side))], "tasks": []}
            big_draw = scene_rows(big, None, f"{big_side}×{big_side}")
            rows[-1]["ratio"] = big_draw / draw_s
            rows[-1]["ratio_of"] = f"of drawing {side}×{side}"
    finally:
        stop_quietly(server)
    notes.append(f"plan: {robots} robots × {len(snapshot['tasks'])} tasks on {side}×{side}, {planner}: "
                 f"{plan_s:.2f} s, makespan {result['metrics']['makespan']}, {result['metrics']['rounds']} rounds")
    notes.append("frame: server side only (computing positions, the messages to the tab); the browser draws the "
                 "batched meshes in one call each")
    return {"rows": rows, "notes": notes}


def format_table(report: dict[str, Any]) -> str:
    header = ["what", "site", "ms", "detail", "ratio"]
    body = [[r["what"], r["site"], f"{r['median_ms']:.1f}", r["detail"],
             "" if r["ratio"] is None else f"{r['ratio']:.3f} {r['ratio_of']}"] for r in report["rows"]]
    widths = [max(len(x) for x in col) for col in zip(header, *body)]
    lines = ["| " + " | ".join(h.ljust(w) for h, w in zip(header, widths)) + " |",
             "|" + "|".join("-" * (w + 2) for w in widths) + "|"]
    lines += ["| " + " | ".join(x.ljust(w) for x, w in zip(r, widths)) + " |" for r in body]
    return "\n".join(lines + [""] + report["notes"])


@click.command("viewer")
@click.option("--robots", type=click.IntRange(1, 1000), default=100, show_default=True, help="Robots (and tasks) of the plan.")
@click.option("--side", type=click.IntRange(8, 1024), default=64, show_default=True, help="Side of the plan's site, in cells.")
@click.option("--obstacles", type=click.FloatRange(0, 0.5), default=0.12, show_default=True, help="Share of obstacle cells.")
@click.option("--big-side", type=click.IntRange(0, 2048), default=256, show_default=True, help="Side of the big site (0: skip it).")
@click.option("--big-obstacles", type=click.FloatRange(0, 0.9), default=0.2, show_default=True, help="Its share of obstacle cells.")
@click.option("--planner", type=click.Choice(["ecbs", "cbs"]), default="ecbs", show_default=True)
@click.option("--seed", type=click.IntRange(0), default=1, show_default=True)
@click.option("--repeat", type=click.IntRange(1, 20), default=3, show_default=True, help="Timed runs (median).")
@click.option("--format", "fmt", type=click.Choice(["table", "json"]), default="table", show_default=True)
def command(robots: int, side: int, obstacles: float, big_side: int, big_obstacles: float, planner: str, seed: int,
            repeat: int, fmt: str) -> None:
    """Viewer start-up, and building, drawing, playing and replaying a big plan."""
    if big_side and big_side < 20:
        raise click.BadParameter("must be 0 (skip) or at least 20", param_hint="--big-side")
    show = fmt == "table" and sys.stderr.isatty()

    def progress(msg: str) -> None:
        if show:
            click.echo(f"  … {msg}", err=True)

    report = measure(robots, side, obstacles, big_side, big_obstacles, seed, repeat, planner, progress)
    click.echo(json.dumps(report, indent=1) if fmt == "json" else format_table(report))
