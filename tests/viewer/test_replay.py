"""The standalone replay: its embedded recording (decoded here), its timing and its rejections."""

from __future__ import annotations

import base64
import copy
import re
import threading
from collections import Counter
from typing import Any

import msgspec
import pytest
import zstandard

from app.viewer.replay import frame_times, replay_html
from app.viewer.scene import SceneError, ViewOptions, build_scene


def decode(html: str) -> dict[str, Any]:
    """The recording viser's ``StateSerializer.as_html`` embeds: base64 of [inner size][zstd([msgpack size][msgpack]…)]."""
    match = re.search(r'window\.__VISER_EMBED_DATA__="([^"]+)"', html)
    assert match, "no embedded recording"
    raw = base64.b64decode(match.group(1))
    inner = zstandard.ZstdDecompressor().decompress(raw[8:], max_output_size=int.from_bytes(raw[:8], "little"))
    size = int.from_bytes(inner[:8], "little")
    return msgspec.msgpack.decode(inner[8 : 8 + size])


def body_updates(recording: dict[str, Any]) -> list[float]:
    return [t for t, m in recording["messages"]
            if m["type"] == "SceneNodeUpdateMessage" and m["name"] == "/robots/bodies" and "batched_positions" in m["updates"]]


def test_the_replay_is_one_html_file_that_animates_the_whole_plan(table1):
    snapshot, result = table1
    html = replay_html(snapshot, result, seconds_per_step=0.1, frames_per_step=2, hold_s=1.0)
    assert html.lstrip().lower().startswith("<!doctype html>")
    assert "<script" in html and 'src="http' not in html and "href=\"http" not in html  # nothing to fetch
    recording = decode(html)
    scene = build_scene(snapshot, result)
    assert recording["durationSeconds"] == pytest.approx(0.1 * scene.horizon + 1.0)
    created = {m["name"] for t, m in recording["messages"] if t == 0 and m["type"].endswith("Message") and "props" in m}
    assert set(scene.nodes()) <= created
    updates = body_updates(recording)
    assert updates == sorted(updates) and len(updates) <= 2 * scene.horizon
    assert updates[-1] <= 0.1 * scene.horizon + 1e-9
    # robots move until the last one arrives (step 14 of 17), then only the tasks change
    assert max(updates) == pytest.approx(0.1 * 14, abs=0.051)
    pads = [t for t, m in recording["messages"] if m.get("name") == "/tasks/pads" and m["type"] == "SceneNodeUpdateMessage"]
    assert pads and max(pads) == pytest.approx(0.1 * 17, abs=0.051)  # both tasks done at 17


def test_the_replay_names_site_and_plan_and_its_clock_counts_steps(table1):
    snapshot, result = table1
    page = replay_html(snapshot, {**result}, plan="plan #7, re-plan of #2 at step 4")
    assert "<title>Replay · table-1 · plan #7, re-plan of #2 at step 4</title>" in page
    assert "table-1 · plan #7, re-plan of #2 at step 4 — 17 steps; the time bar counts plan steps" in page
    recording = decode(page)
    assert recording["durationSeconds"] == pytest.approx(17 + 1.5)  # 1 s per step, then the hold
    timed = copy.deepcopy(snapshot)
    timed["site"]["step_s"] = 30
    assert "17 steps of 30 s; 1 plan step = 0.5 s of the bar" in replay_html(timed, result, seconds_per_step=0.5)
    lit = decode(page)["messages"]
    assert any(m["type"] == "EnvironmentMapMessage" and m["hdri_data"] is None for _, m in lit)  # no HDRI to wait for


def test_long_plans_get_coarser_frames_not_a_longer_replay():
    assert frame_times(0, 2, 100) == [0.0]
    assert frame_times(3, 2, 100) == [0, 0.5, 1.0, 1.5, 2.0, 2.5, 3.0]
    capped = frame_times(1000, 2, 100)
    assert len(capped) == 101 and capped[0] == 0 and capped[-1] == 1000


def test_the_replay_honours_the_view_options(table1):
    recording = decode(replay_html(*table1, options=ViewOptions(labels=False, task_labels=False, space_time=True)))
    names = Counter(m["name"] for _, m in recording["messages"] if "name" in m)
    assert "/paths/space_time" in names and "/paths/work" in names
    hidden = {m["name"] for _, m in recording["messages"] if m["type"] == "SetSceneNodeVisibilityMessage" and not m["visible"]}
    assert {"/robots/labels/0", "/tasks/labels/0", "/paths/flat"} <= hidden


def test_a_still_plan_is_a_still_scene():
    snapshot = {"site": {"name": "s", "width": 3, "height": 3}, "robots": [{"name": "r", "start": [1, 1]}], "tasks": []}
    result = {"status": "succeeded", "paths": {"r": [[1, 1, 0]]}, "schedule": [], "assignment": {}}
    recording = decode(replay_html(snapshot, result))
    assert recording["durationSeconds"] == 0.0 and body_updates(recording) == []


@pytest.mark.parametrize(
    ("kwargs", "name"),
    [({"seconds_per_step": 0}, "seconds_per_step"), ({"seconds_per_step": float("nan")}, "seconds_per_step"),
     ({"frames_per_step": 1.5}, "frames_per_step"), ({"frames_per_step": 0}, "frames_per_step"),
     ({"max_frames": 0}, "max_frames"), ({"max_frames": True}, "max_frames"), ({"hold_s": -1}, "hold_s")],
)
def test_bad_timing_arguments_are_named_and_start_nothing(table1, kwargs, name):
    threads = threading.active_count()
    with pytest.raises(ValueError, match=f"^{name}: expected"):
        replay_html(*table1, **kwargs)
    assert threading.active_count() == threads


def test_bad_documents_are_scene_errors(table1):
    snapshot, result = table1
    with pytest.raises(SceneError, match="result: a replay needs the plan result document"):
        replay_html(snapshot, None)  # type: ignore[arg-type]
    broken = copy.deepcopy(result)
    broken["paths"]["A"][1] = [99, 0, 1]
    with pytest.raises(SceneError) as info:
        replay_html(snapshot, broken)
    assert info.value.errors[0]["field"] == "result.paths.A[1]"
