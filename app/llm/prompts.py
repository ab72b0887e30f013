"""The prompts: the scoring and adjudication templates and the JSON documents they carry.

A prompt is a system message and a user message holding the instructions and one JSON document —
the site's construction context, the task (name, type, description, duration, requirements and the
*components in question*, :meth:`~app.engine.suitability.SuitabilityMatrix.components`) and the
candidate robots (name, type, description, capabilities, their own components in question). The
templates are versioned (:data:`SCORE_PROMPT_VERSION`, :data:`ADJUDICATION_PROMPT_VERSION`): a change
of wording must change the version, which is part of the cache key (:func:`pair_key`). Where the
provider supports structured output the reply's JSON schema is sent too (:func:`score_schema`,
:data:`ADJUDICATION_SCHEMA`). No network, no litellm.
"""

from __future__ import annotations

import json
from collections.abc import Mapping, Sequence
from typing import Any

from app.engine.assignment import AdjudicationRequest
from app.engine.profiles import Scenario, UndeterminedRequirement
from app.engine.suitability import Component, SuitabilityMatrix

from .cache import content_key

SCORE_PROMPT_VERSION = "hvbta-score-v1"
ADJUDICATION_PROMPT_VERSION = "hvbta-adjudicate-v1"
MAX_REPLY_ECHO = 4000  # characters of a bad reply sent back with the correction


# --------------------------------------------------------------------------- scoring

SCORE_SYSTEM = (
    "You assess construction robots for tasks on a modular-construction site, for a task-assignment "
    "system. Rule-based scoring already judged everything it could; you judge only the components it "
    "could not, using construction knowledge and the site's context. Answer with one JSON object and "
    "nothing else."
)

SCORE_INSTRUCTIONS = """\
Task {task!r} on site {site!r}. The rules could not judge the components listed under "in_question" \
(the task's own, and each robot's own). For each robot under "robots" give:
- "score": from 0 to 1, how well this robot can do what those components ask (1 = fully suited, \
0.5 = unclear or partly suited, 0 = cannot do it). Judge each robot on its own merits, not relative to the others.
- "rationale": one or two sentences naming the capabilities that decide it.
- "confidence": from 0 to 1, how sure you are.
Reply with exactly this JSON shape, one entry per robot, names exactly as given:
{{"scores": [{{"robot": "<name>", "score": <number>, "rationale": "<text>", "confidence": <number>}}]}}
Robots: {robots}.
```json
{payload}
```"""

CORRECTION = """\
Your reply could not be used: {problems}.
Reply again with only the JSON object {shape}{who}. Scores and confidences are numbers from 0 to 1."""


def _component_json(scenario: Scenario, j: int, c: Component) -> dict[str, Any]:
    out: dict[str, Any] = {"kind": c.kind, "reason": c.reason, "hard": c.hard}
    if c.attribute is not None:
        out["attribute"] = c.attribute
        spec = scenario.vocabulary.attributes.get(c.attribute)
        if spec is not None and spec.description:
            out["attribute_description"] = spec.description
    if c.kind == "requirement" and c.attribute is not None:
        req = scenario.requirements[j].get(c.attribute)
        if isinstance(req, UndeterminedRequirement):
            out["requirement"] = req.raw
    if c.weight != 1.0:
        out["weight"] = c.weight
    return out


def task_section(scenario: Scenario, matrix: SuitabilityMatrix, j: int, i: int) -> dict[str, Any]:
    """What the prompt says about task ``j``: its content and its components in question
    (taken from cell ``(i, j)``; they are the same for every robot)."""
    t = scenario.tasks[j]
    comps = [c for c in matrix.components(i, j) if c.kind != "robot_capability"]
    return {
        "name": t.name, "type": t.type, "description": t.description, "duration_steps": t.duration,
        "requirements": t.requirements,
        "in_question": [_component_json(scenario, j, c) for c in comps],
    }


def robot_section(scenario: Scenario, matrix: SuitabilityMatrix, i: int, j: int) -> dict[str, Any]:
    """What the prompt says about robot ``i``: its profile and its own components in question."""
    r = scenario.robots[i]
    comps = [c for c in matrix.components(i, j) if c.kind == "robot_capability"]
    out: dict[str, Any] = {"name": r.name, "type": r.type, "description": r.description, "capabilities": r.capabilities}
    if comps:
        out["in_question"] = [{"kind": c.kind, "attribute": c.attribute, "reason": c.reason,
                               "value": r.capabilities.get(c.attribute or "")} for c in comps]
    return out


def site_section(scenario: Scenario) -> dict[str, Any]:
    return {"name": scenario.site.name, "context": scenario.site.description}


def pair_key(model: str, site: Mapping[str, Any], task: Mapping[str, Any], robot: Mapping[str, Any]) -> str:
    """The cache key of one robot–task answer (what it covers: :mod:`app.llm.cache`)."""
    return content_key("score", model, SCORE_PROMPT_VERSION, site.get("context", ""), task, robot)


def score_messages(site: Mapping[str, Any], task: Mapping[str, Any], robots: Sequence[Mapping[str, Any]]) -> list[dict[str, str]]:
    """The messages of one scoring prompt (template :data:`SCORE_PROMPT_VERSION`)."""
    payload = {"question": "suitability", "prompt_version": SCORE_PROMPT_VERSION, "site": dict(site),
               "task": dict(task), "robots": [dict(r) for r in robots]}
    user = SCORE_INSTRUCTIONS.format(task=task["name"], site=site["name"],
                                     robots=", ".join(json.dumps(r["name"], ensure_ascii=False) for r in robots),
                                     payload=json.dumps(payload, ensure_ascii=False, default=str))
    return [{"role": "system", "content": SCORE_SYSTEM}, {"role": "user", "content": user}]


def score_schema(robots: Sequence[str]) -> dict[str, Any]:
    """The JSON schema of a scoring reply (structured output)."""
    entry = {"type": "object", "additionalProperties": False, "required": ["robot", "score", "rationale", "confidence"],
             "properties": {"robot": {"type": "string", "enum": list(robots)}, "score": {"type": "number"},
                            "rationale": {"type": "string"}, "confidence": {"type": "number"}}}
    return {"name": "suitability_scores", "strict": True,
            "schema": {"type": "object", "additionalProperties": False, "required": ["scores"],
                       "properties": {"scores": {"type": "array", "items": entry}}}}


# --------------------------------------------------------------------------- adjudication

ADJUDICATION_SYSTEM = (
    "You review task assignments for construction robots on a modular-construction site. Two candidate "
    "assignments scored almost equally in a vote; you decide which is better for the site and why. "
    "Answer with one JSON object and nothing else."
)

ADJUDICATION_INSTRUCTIONS = """\
Round {round} of the plan for site {site!r}. Candidates "A" and "B" assign the same tasks except for the pairs \
listed under "differences" (robot: its task under A and under B, with the rule-based suitability from 0 to 1). \
Which assignment is better for the site? Weigh suitability, the construction context, the work's urgency and \
safety, and travel.
Reply with exactly: {{"choice": "A" or "B", "rationale": "<one or two sentences>", "confidence": <number from 0 to 1>}}
```json
{payload}
```"""

ADJUDICATION_SHAPE = '{"choice": "A" or "B", "rationale": "...", "confidence": 0..1}'


def adjudication_payload(request: AdjudicationRequest, scenario: Scenario | None) -> dict[str, Any]:
    """The JSON document of an adjudication prompt: the two candidates as A and B, where they
    differ, and the profiles of the robots and tasks involved (when the scenario is known)."""
    labels = {request.candidates[0]["id"]: "A", request.candidates[1]["id"]: "B"}
    cands = {}
    for c in request.candidates:
        cands[labels[c["id"]]] = {k: v for k, v in c.items() if k != "id"}
    diffs = []
    for d in request.differences:
        diffs.append({"robot": d["robot"],
                      "A": {"task": d["first"], "suitability": d["first_suitability"]},
                      "B": {"task": d["second"], "suitability": d["second_suitability"]}})
    out: dict[str, Any] = {"question": "adjudication", "prompt_version": ADJUDICATION_PROMPT_VERSION,
                           "site": {"context": request.site}, "round": request.round, "candidates": cands,
                           "differences": diffs}
    if scenario is not None:
        out["site"] = site_section(scenario)
        robots = {d["robot"] for d in request.differences}
        tasks = {d[k] for d in request.differences for k in ("first", "second") if d[k] is not None}
        out["robots"] = [{"name": r.name, "type": r.type, "description": r.description, "capabilities": r.capabilities}
                         for r in scenario.robots if r.name in robots]
        out["tasks"] = [{"name": t.name, "type": t.type, "description": t.description, "priority": t.priority,
                         "duration_steps": t.duration, "requirements": t.requirements}
                        for t in scenario.tasks if t.name in tasks]
    return out


def adjudication_messages(payload: Mapping[str, Any]) -> list[dict[str, str]]:
    user = ADJUDICATION_INSTRUCTIONS.format(round=payload["round"], site=payload["site"].get("name", ""),
                                            payload=json.dumps(payload, ensure_ascii=False, default=str))
    return [{"role": "system", "content": ADJUDICATION_SYSTEM}, {"role": "user", "content": user}]


ADJUDICATION_SCHEMA = {
    "name": "adjudication", "strict": True,
    "schema": {"type": "object", "additionalProperties": False, "required": ["choice", "rationale", "confidence"],
               "properties": {"choice": {"type": "string", "enum": ["A", "B"]}, "rationale": {"type": "string"},
                              "confidence": {"type": "number"}}},
}


__all__ = [
    "ADJUDICATION_PROMPT_VERSION",
    "ADJUDICATION_SCHEMA",
    "ADJUDICATION_SHAPE",
    "CORRECTION",
    "MAX_REPLY_ECHO",
    "SCORE_PROMPT_VERSION",
    "adjudication_messages",
    "adjudication_payload",
    "pair_key",
    "robot_section",
    "score_messages",
    "score_schema",
    "site_section",
    "task_section",
]
