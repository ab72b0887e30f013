"""Prompts, cache keys and strict reply parsing of app.llm (no server, no litellm)."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from pydantic import ValidationError

from app.engine.assignment import AdjudicationRequest
from app.engine.profiles import load_scenario
from app.engine.suitability import compute_suitability
from app.llm.cache import CachedAnswer, MemoryAnswerCache
from app.llm.config import LLMConfig
from app.llm.parse import parse_adjudication, parse_json_object, parse_scores
from app.llm.prompts import (
    ADJUDICATION_PROMPT_VERSION,
    SCORE_PROMPT_VERSION,
    adjudication_messages,
    adjudication_payload,
    pair_key,
    robot_section,
    score_messages,
    site_section,
    task_section,
)
from tests.llm.conftest import storm_document
from tests.llm.fake_llm import prompt_document

NOVEL = {
    "site": {"name": "novel", "width": 6, "height": 3, "description": "Night shift; the crane is down for repairs."},
    "robots": [{"name": "magnet", "start": [0, 0], "description": "lifts steel plates",
                "capabilities": {"payload_kg": 300, "magnet_lift_kg": 250}},
               {"name": "plain", "start": [5, 2], "capabilities": {"payload_kg": 300}}],
    "tasks": [{"name": "Lift plates", "location": [3, 1],
               "requirements": {"payload_kg": {"min": 200}, "wind_rating": {"min": "class 2", "hard": False}}}],
}


def test_the_prompt_names_exactly_the_components_in_question():
    sc = load_scenario(NOVEL)
    m = compute_suitability(sc)
    assert m.undetermined[:, 0].all()
    site = site_section(sc)
    task = task_section(sc, m, 0, 0)
    robots = [robot_section(sc, m, i, 0) for i in (0, 1)]
    messages = score_messages(site, task, robots)
    assert [x["role"] for x in messages] == ["system", "user"]
    doc = prompt_document({"messages": messages})
    assert doc["prompt_version"] == SCORE_PROMPT_VERSION and doc["question"] == "suitability"
    assert doc["site"] == {"name": "novel", "context": "Night shift; the crane is down for repairs."}
    # the task's component: the requirement on the undeclared attribute, with its raw value and softness
    assert doc["task"]["in_question"] == [{"kind": "requirement", "reason": "task 'Lift plates': attribute 'wind_rating' is "
                                           "not declared", "hard": False, "attribute": "wind_rating",
                                           "requirement": {"min": "class 2", "hard": False}}]
    # the robot's own component: its undeclared capability and value; the plain robot has none
    assert doc["robots"][0]["in_question"] == [{"kind": "robot_capability", "attribute": "magnet_lift_kg",
                                                "reason": "robot 'magnet': capability 'magnet_lift_kg' is not declared",
                                                "value": 250}]
    assert "in_question" not in doc["robots"][1]
    user = messages[1]["content"]
    assert '"magnet", "plain"' in user and '{"scores": [{"robot": "<name>"' in user
    # a task described only in words: its description is the component
    sc2 = load_scenario(storm_document())
    m2 = compute_suitability(sc2)
    t2 = task_section(sc2, m2, 0, 0)
    assert t2["in_question"] == [{"kind": "description", "reason": "task 'Anchor modules' is described only in words",
                                  "hard": True}]
    assert "before tonight's storm" in t2["description"]


def test_pair_keys_follow_content_not_position_or_status():
    base = storm_document()
    sc = load_scenario(base)
    m = compute_suitability(sc)

    def key(doc: dict, model: str = "openai/gpt-4o-mini") -> str:
        s = load_scenario(doc)
        mm = compute_suitability(s)
        return pair_key(model, site_section(s), task_section(s, mm, 0, 0), robot_section(s, mm, 0, 0))

    k0 = pair_key("openai/gpt-4o-mini", site_section(sc), task_section(sc, m, 0, 0), robot_section(sc, m, 0, 0))
    assert key(base) == k0 and len(k0) == 64
    moved = storm_document()
    moved["robots"][0]["start"] = [1, 0]
    moved["tasks"][0]["location"] = [2, 2]
    moved["tasks"][0]["status"] = "in_progress"
    assert key(moved) == k0  # re-planning after robots moved asks nothing again
    for change in ("robot", "task", "site", "model"):
        doc = storm_document()
        if change == "robot":
            doc["robots"][0]["capabilities"]["weight_kg"] = 4100
        elif change == "task":
            doc["tasks"][0]["description"] += " Hurry."
        elif change == "site":
            doc["site"]["description"] = "Calm weather."
        assert (key(doc, "openai/gpt-4.1-mini") if change == "model" else key(doc)) != k0, change


GOOD = {"scores": [{"robot": "a", "score": 0.9, "rationale": "anchors", "confidence": 0.8},
                   {"robot": "b", "score": 0, "rationale": "cannot", "confidence": 1}]}


def test_a_valid_reply_parses_and_a_fence_is_tolerated():
    valid, problems = parse_scores(json.dumps(GOOD), ["a", "b"])
    assert problems == [] and valid["a"].score == 0.9 and valid["b"].score == 0.0 and valid["b"].confidence == 1.0
    valid, problems = parse_scores("```json\n" + json.dumps(GOOD) + "\n```", ["a", "b"])
    assert problems == [] and set(valid) == {"a", "b"}


def _entry(**changes):
    e = {"robot": "a", "score": 0.5, "rationale": "ok", "confidence": 0.5}
    e.update(changes)
    return {k: v for k, v in e.items() if v is not ...}


@pytest.mark.parametrize(("text", "problem"), [
    ("", "the reply is empty"),
    ("Sure! About 0.9.", "the reply is not valid JSON"),
    ('{"scores": [{"robot": "a", "score": NaN, "rationale": "x", "confidence": 1}]}', "NaN is not a number"),
    ("[1, 2]", "the reply is a JSON list, not an object"),
    ('{"score": 0.5}', "'scores' is missing"),
    ('{"scores": {"a": 0.5}}', "'scores' must be a list"),
    (json.dumps({"scores": [_entry(score=7)]}), "robot 'a': 'score' must be a number from 0 to 1, got 7"),
    (json.dumps({"scores": [_entry(score=-0.1)]}), "'score' must be a number from 0 to 1, got -0.1"),
    (json.dumps({"scores": [_entry(score=True)]}), "'score' must be a number from 0 to 1, got true"),
    (json.dumps({"scores": [_entry(score="0.5")]}), "'score' must be a number from 0 to 1, got \"0.5\""),
    (json.dumps({"scores": [_entry(confidence=1.5)]}), "'confidence' must be a number from 0 to 1"),
    (json.dumps({"scores": [_entry(confidence=...)]}), "robot 'a': 'confidence' is missing"),
    (json.dumps({"scores": [_entry(rationale=...)]}), "robot 'a': 'rationale' is missing"),
    (json.dumps({"scores": [_entry(rationale="  ")]}), "'rationale' must be a non-empty string"),
    (json.dumps({"scores": [_entry(robot="z")]}), "scores[0] is for robot 'z', which was not asked about"),
    (json.dumps({"scores": [_entry(robot=...)]}), "scores[0]: 'robot' is missing"),
    (json.dumps({"scores": [_entry(), _entry()]}), "robot 'a' has 2 entries"),
    (json.dumps({"scores": ["a"]}), "scores[0] is not an object"),
])
def test_every_wrong_reply_is_a_named_problem(text, problem):
    valid, problems = parse_scores(text, ["a"])
    assert "a" not in valid
    assert any(problem in p for p in problems), problems


def test_a_partly_wrong_reply_keeps_the_valid_entries_and_names_the_missing():
    text = json.dumps({"scores": [GOOD["scores"][0], _entry(robot="c")]})
    valid, problems = parse_scores(text, ["a", "b"])
    assert set(valid) == {"a"}
    assert problems == ["scores[1] is for robot 'c', which was not asked about", "no entry for robot 'b'"]


def test_parse_json_object_rejects_infinity_and_text_around_json():
    assert parse_json_object('{"x": Infinity}')[0] is None
    assert parse_json_object('Here: {"x": 1}')[0] is None
    assert parse_json_object('```\n{"x": 1}\n```') == ({"x": 1}, None)


def test_adjudication_prompt_and_reply():
    sc = load_scenario(storm_document())
    req = AdjudicationRequest(
        round=0,
        candidates=({"id": 0, "generators": ["optimal"], "total_suitability": 0.9, "min_suitability": 0.9, "travel": 4,
                     "hybrid_score": 0.51, "first_in": ["range"]},
                    {"id": 3, "generators": ["travel"], "total_suitability": 0.88, "min_suitability": 0.88, "travel": 2,
                     "hybrid_score": 0.49, "first_in": ["borda"]}),
        differences=[{"robot": "heavy-anchor", "first": "Anchor modules", "first_suitability": 0.9, "second": None,
                      "second_suitability": None},
                     {"robot": "welder", "first": None, "first_suitability": None, "second": "Anchor modules",
                      "second_suitability": 0.88}],
        site=sc.site.description)
    payload = adjudication_payload(req, sc)
    assert payload["prompt_version"] == ADJUDICATION_PROMPT_VERSION
    assert set(payload["candidates"]) == {"A", "B"} and "id" not in payload["candidates"]["A"]
    assert payload["differences"][1] == {"robot": "welder", "A": {"task": None, "suitability": None},
                                         "B": {"task": "Anchor modules", "suitability": 0.88}}
    assert [r["name"] for r in payload["robots"]] == ["heavy-anchor", "welder"]
    assert [t["name"] for t in payload["tasks"]] == ["Anchor modules"]
    doc = prompt_document({"messages": adjudication_messages(payload)})
    assert doc == json.loads(json.dumps(payload))
    without = adjudication_payload(req, None)  # the scenario unknown: names and numbers only
    assert "robots" not in without and without["site"] == {"context": sc.site.description}

    assert parse_adjudication('{"choice": "B", "rationale": "closer", "confidence": 0.7}') == (("B", "closer", 0.7), [])
    for text, problem in [('{"choice": 3, "rationale": "x", "confidence": 0.5}', "'choice' must be \"A\" or \"B\""),
                          ('{"choice": "A", "confidence": 0.5}', "'rationale' is missing"),
                          ('{"choice": "A", "rationale": "x", "confidence": 2}', "'confidence' must be a number"),
                          ("A is better", "not valid JSON")]:
        parsed, problems = parse_adjudication(text)
        assert parsed is None and any(problem in p for p in problems), (text, problems)


@pytest.mark.parametrize(("field", "value"), [
    ("model", ""), ("timeout_s", 0), ("timeout_s", math.inf), ("max_concurrency", 0), ("max_calls_per_plan", -1),
    ("max_robots_per_prompt", 0), ("temperature", 3), ("colour", "red"),
])
def test_wrong_llm_config_values_are_named(field, value):
    with pytest.raises(ValidationError) as info:
        LLMConfig(**{"model": "openai/x", field: value})
    assert info.value.errors()[0]["loc"] == (field,)


def test_the_api_key_is_not_in_the_config_repr():
    assert "sekrit" not in repr(LLMConfig(model="openai/x", api_key="sekrit"))


def test_memory_cache_keeps_the_first_answer():
    cache = MemoryAnswerCache()
    a = CachedAnswer("m", SCORE_PROMPT_VERSION, {}, {"score": 0.1, "rationale": "x", "confidence": 1})
    b = CachedAnswer("m", SCORE_PROMPT_VERSION, {}, {"score": 0.9, "rationale": "y", "confidence": 1})
    cache.put_many({"k": a})
    cache.put_many({"k": b})
    assert cache.get_many(["k", "other"]) == {"k": a} and len(cache) == 1


def test_fallback_notes_go_only_on_fallback_cells():
    sc = load_scenario(storm_document())
    m = compute_suitability(sc)
    note = {"kind": "timeout", "reason": "slow", "value_used": 0.65}
    m2 = m.with_llm_fallbacks({(0, 0): note})
    assert m2.cell(0, 0)["llm_fallback"] == note and "llm_fallback" not in m.cell(0, 0)
    assert np.array_equal(m2.scores, m.scores)
    m3 = m2.with_llm_scores({(0, 0): (0.9, {"model": "x", "rationale": "y"})})
    assert "llm_fallback" not in m3.cell(0, 0)  # an LLM score replaces the note
    with pytest.raises(ValueError, match=r"notes\[\(0, 0\)\] \(robot 'heavy-anchor', task 'Anchor modules'\): the cell does not hold"):
        m3.with_llm_fallbacks({(0, 0): note})
    with pytest.raises(ValueError, match="outside"):
        m.with_llm_fallbacks({(5, 0): note})
    with pytest.raises(ValueError, match="is not a cell"):
        m.with_llm_fallbacks({"a": note})  # type: ignore[dict-item]
    with pytest.raises(ValueError, match="must be a mapping"):
        m.with_llm_fallbacks({(0, 0): "slow"})  # type: ignore[dict-item]
