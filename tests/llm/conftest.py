"""Fixtures of the LLM tests: the local OpenAI-compatible server and the storm scenarios."""

from __future__ import annotations

import copy
from collections.abc import Iterator
from typing import Any

import pytest

from app.llm.config import LLMConfig
from tests.llm.fake_llm import FakeLLMServer

MODEL = "openai/gpt-4o-mini"  # in litellm's local cost map: the cost is known


@pytest.fixture(scope="session")
def llm_server() -> Iterator[FakeLLMServer]:
    server = FakeLLMServer().start()
    try:
        yield server
    finally:
        server.stop()


@pytest.fixture()
def server(llm_server: FakeLLMServer) -> FakeLLMServer:
    """The session's server with no recorded requests and the default behaviour."""
    llm_server.reset()
    return llm_server


def config_for(server: FakeLLMServer, **overrides: Any) -> LLMConfig:
    values: dict[str, Any] = {"model": MODEL, "api_base": server.url, "api_key": "test-key", "timeout_s": 10.0,
                              "max_concurrency": 4, "max_calls_per_plan": 50, "retries": 0}
    values.update(overrides)
    return LLMConfig(**values)


STORM_SITE = {"name": "storm-site", "width": 8, "height": 4, "obstacles": [[4, 1]],
              "description": "Storm warning: gusts to 25 m/s tonight; three modules were set today."}

HEAVY = {"name": "heavy-anchor", "type": "anchoring robot", "start": [0, 0],
         "description": "Tracked rig, 4 t; drives ground screws and tensions hold-down straps.",
         "capabilities": {"payload_kg": 800, "weight_kg": 4000, "anchoring": True, "tools": ["anchor_setter", "bolt_driver"]}}
DRONE = {"name": "survey-drone", "type": "survey drone", "start": [7, 3],
         "description": "Photographs the modules before a storm rolls in.",
         "capabilities": {"payload_kg": 2, "weight_kg": 8, "anchoring": False, "sensors": ["rgb_camera"]}}
WELDER = {"name": "welder", "type": "welding robot", "start": [7, 0],
          "description": "Welds steel joints between modules.",
          "capabilities": {"payload_kg": 60, "weight_kg": 900, "anchoring": False, "tools": ["welder"]}}
ANCHOR_TASK = {"name": "Anchor modules", "type": "fasten_anchor", "location": [3, 2], "duration": 3, "priority": 9,
               "description": "Anchor the modules placed today before tonight's storm; gusts to 25 m/s are forecast."}


def storm_document(**changes: Any) -> dict[str, Any]:
    """The paper's storm example: one task described only in words, three robots.

    The keyword fallback prefers the drone ("modules", "storm" in its description) over the
    heavy anchoring rig ("anchor" only); the canned model prefers the rig.
    """
    doc = {"site": copy.deepcopy(STORM_SITE), "robots": copy.deepcopy([HEAVY, DRONE, WELDER]),
           "tasks": [copy.deepcopy(ANCHOR_TASK)]}
    doc.update(changes)
    return doc


def free_text_tasks(count: int, *, start_x: int = 1) -> list[dict[str, Any]]:
    return [{"name": f"Request {k + 1}", "location": [start_x + k, 3], "duration": 2, "priority": k,
             "description": f"Free-text request number {k + 1}: secure module M{k + 1:03d} against the wind."}
            for k in range(count)]
