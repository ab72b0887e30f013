"""The standalone replay: one self-contained HTML file that animates a plan, offline.

:func:`replay_html` draws the plan's scene (:mod:`app.viewer.draw`) on a short-lived viser
server bound to ``127.0.0.1`` on a free port, records it with viser's scene serializer
(``ViserServer.get_scene_serializer``: the scene's messages with their times) and returns
``StateSerializer.as_html()``: the built viser client (which the viser wheel ships, one
file) with the recording embedded as base64. The file loads nothing from the network; it
opens from disk, from ``GET /v1/plans/{plan_id}/replay.html``, or in an ``<iframe>`` of the
dashboard. It plays on open and loops; its bar has play/pause, a time slider and the
speed (0.5×–8×). The page is titled and headed with the site and the plan
(``plan="plan #7, re-plan of #2 at step 40"``), the plan's length in steps and, when the
site gives it, the step's length in seconds.

Timing: frame ``k`` shows time step ``t_k = k · horizon / frames`` with
``frames = min(horizon · frames_per_step, max_frames)``, ``seconds_per_step · horizon / frames``
seconds apart, so the replay lasts ``seconds_per_step · horizon`` seconds (plus
``hold_s`` on the final state) whatever the cap; a long plan just gets coarser frames.
With the default ``seconds_per_step = 1`` the bar's clock **counts plan steps** (at 1×;
the speed menu plays up to 8 steps a second).
Each frame records one message for the robot bodies, one per robot label that moved, and
three for the tasks when one changed state. A plan with nothing to animate
(horizon 0) is a still scene.
"""

from __future__ import annotations

import html as html_text
import math
from collections.abc import Mapping
from typing import Any

from app.viewer.client import quiet_server, stop_quietly
from app.viewer.draw import SceneDrawing
from app.viewer.scene import (
    PlanScene,
    SceneError,
    ViewOptions,
    build_scene,
    default_options,
)

DEFAULT_SECONDS_PER_STEP = 1.0
DEFAULT_FRAMES_PER_STEP = 2
DEFAULT_MAX_FRAMES = 1200
DEFAULT_HOLD_S = 1.5


def _check(name: str, value: Any, lo: float, hi: float, *, integer: bool = False) -> None:
    ok = isinstance(value, int) if integer else isinstance(value, (int, float))
    if isinstance(value, bool) or not ok or not math.isfinite(value) or not lo <= value <= hi:
        kind = "an integer" if integer else "a number"
        raise ValueError(f"{name}: expected {kind} from {lo:g} to {hi:g}, got {value!r}")


def frame_times(horizon: int, frames_per_step: int, max_frames: int) -> list[float]:
    """The time steps of the frames: ``0, horizon/frames, …, horizon`` (just ``[0]`` for horizon 0)."""
    if horizon <= 0:
        return [0.0]
    frames = max(1, min(horizon * frames_per_step, max_frames))
    return [k * horizon / frames for k in range(frames + 1)]


def heading(scene: PlanScene, plan: str | None, seconds_per_step: float) -> tuple[str, str]:
    """The page's ``(title, header line)``: site, plan, length in steps, what the bar's clock counts."""
    site = scene.site.name
    title = f"{site} · {plan}" if plan else site
    step_s = scene.scenario.site.step_s
    length = f"{scene.horizon} steps" + (f" of {step_s:g} s" if step_s else "")
    clock = "the time bar counts plan steps" if seconds_per_step == 1 else f"1 plan step = {seconds_per_step:g} s of the bar"
    return f"Replay · {title}", f"{title} — {length}; {clock}"


def _with_heading(page: str, title: str, line: str) -> str:
    """viser's page with our ``<title>`` and a header line over the scene (it takes no pointer events)."""
    page = page.replace("<title>Viser</title>", f"<title>{html_text.escape(title)}</title>", 1)
    header = ('<div id="hvbta-replay-title" role="heading" aria-level="1" style="position:fixed;top:8px;left:50%;'
              'transform:translateX(-50%);z-index:1000;pointer-events:none;background:rgba(255,255,255,.92);'
              'color:#1c2430;font:600 14px/1.3 system-ui,sans-serif;padding:4px 10px;border-radius:6px;'
              f'box-shadow:0 1px 4px rgba(0,0,0,.2);max-width:90vw;text-align:center">{html_text.escape(line)}</div>')
    at = page.index("<body")
    at = page.index(">", at) + 1
    return page[:at] + header + page[at:]


def record_scene(scene: PlanScene, *, options: ViewOptions | None = None, seconds_per_step: float = DEFAULT_SECONDS_PER_STEP,
                 frames_per_step: int = DEFAULT_FRAMES_PER_STEP, max_frames: int = DEFAULT_MAX_FRAMES,
                 hold_s: float = DEFAULT_HOLD_S, dark_mode: bool = False, plan: str | None = None) -> str:
    """The replay HTML of an already built scene (see :func:`replay_html`)."""
    _check("seconds_per_step", seconds_per_step, 0.001, 60)
    _check("frames_per_step", frames_per_step, 1, 60, integer=True)
    _check("max_frames", max_frames, 1, 100_000, integer=True)
    _check("hold_s", hold_s, 0, 600)
    server = quiet_server("127.0.0.1", 0)
    try:
        position, look_at = scene.camera()
        server.initial_camera.position = tuple(position)
        server.initial_camera.look_at = tuple(look_at)
        server.initial_camera.up = (0.0, 0.0, 1.0)
        with server.atomic():  # nobody listens: do not wake the server's event loop per message
            drawing = SceneDrawing(server.scene, scene, options or default_options(scene), t=0.0)
            serializer = server.get_scene_serializer()
            times = frame_times(scene.horizon, frames_per_step, max_frames)
            if len(times) > 1:
                gap = seconds_per_step * scene.horizon / (len(times) - 1)
                for t in times[1:]:
                    serializer.insert_sleep(gap)
                    drawing.set_time(t)
                serializer.insert_sleep(hold_s)
        return _with_heading(serializer.as_html(dark_mode=dark_mode), *heading(scene, plan, seconds_per_step))
    finally:
        stop_quietly(server)


def replay_html(snapshot: Mapping[str, Any], result: Mapping[str, Any], *, options: ViewOptions | None = None,
                seconds_per_step: float = DEFAULT_SECONDS_PER_STEP, frames_per_step: int = DEFAULT_FRAMES_PER_STEP,
                max_frames: int = DEFAULT_MAX_FRAMES, hold_s: float = DEFAULT_HOLD_S, dark_mode: bool = False,
                plan: str | None = None) -> str:
    """A self-contained, animated HTML replay of a plan.

    ``snapshot`` is the plan's scenario document (``Plan.snapshot``), ``result`` its plan
    result document (``Plan.result``). ``options`` chooses what is shown (paths, robot and
    task labels, obstacles; ``space_time`` lifts paths and robots by time; default
    :func:`~app.viewer.scene.default_options`: all but the task labels of a site with
    more than 40 tasks). ``plan`` names the plan in the title and header (``"plan #7"``). Raises
    :class:`~app.viewer.scene.SceneError` (``errors`` names each field) for documents the
    viewer cannot draw, ValueError naming the argument for a bad timing argument; nothing
    is started then. Takes a few tenths of a second for a 100-robot plan (``hvbta bench
    viewer``); the result is about 0.8 MB (the client) plus the compressed recording.
    """
    if result is None:
        raise SceneError([{"field": "result", "message": "a replay needs the plan result document"}])
    scene = build_scene(snapshot, result)
    return record_scene(scene, options=options, seconds_per_step=seconds_per_step, frames_per_step=frames_per_step,
                        max_frames=max_frames, hold_s=hold_s, dark_mode=dark_mode, plan=plan)
