"""The LLM stage and the adjudicator through run_plan, against the local OpenAI-compatible server
(litellm's openai/ provider with api_base: real HTTP requests)."""

from __future__ import annotations

import json
from typing import Any

import pytest

from app.engine.pipeline import PlanOptions, run_plan
from app.engine.profiles import load_scenario
from app.engine.scenarios import generate
from app.llm.stage import make_hooks
from tests.engine.test_pipeline import check_plan
from tests.llm import fake_llm
from tests.llm.conftest import MODEL, config_for, free_text_tasks, storm_document
from tests.llm.fake_llm import (
    FakeLLMServer,
    anchoring_scores,
    is_correction,
    prompt_document,
)


def plan(server: FakeLLMServer, doc: dict[str, Any], options: PlanOptions | None = None, **config: Any) -> dict[str, Any]:
    sc = load_scenario(doc)
    stage, adjudicator = make_hooks(config_for(server, **config))
    out = run_plan(sc, options, llm=stage, adjudicator=adjudicator).to_json()
    check_plan(out, sc)  # a completed plan whose joined paths pass the validator
    return json.loads(json.dumps(out))  # the document as served


def scoring(server: FakeLLMServer) -> list[dict[str, Any]]:
    """The JSON documents of the scoring prompts sent (not the adjudications)."""
    return [d for d in server.documents() if d["question"] == "suitability"]


def cell(doc: dict[str, Any], robot: str, task: str) -> dict[str, Any]:
    s = doc["suitability"]
    return s["cells"][s["robots"].index(robot)][s["tasks"].index(task)]


def test_the_storm_task_goes_to_the_heavy_anchoring_robot(server):
    sc = load_scenario(storm_document())
    # without an LLM the keyword fallback prefers the drone ("modules", "storm" in its description)
    before = run_plan(sc).to_json()
    assert before["assignment"] == {"survey-drone": ["Anchor modules"]}
    assert before["suitability"]["cells"][1][0]["source"] == "fallback"

    server.reset(fake_llm.scores(anchoring_scores))
    doc = plan(server, storm_document())
    assert doc["assignment"] == {"heavy-anchor": ["Anchor modules"]}
    # one prompt for the task over its three candidate robots, through the openai provider
    assert len(server.requests) == 1
    req = server.requests[0]
    assert req["path"] == "/v1/chat/completions" and req["headers"]["authorization"] == "Bearer test-key"
    body = req["body"]
    assert body["model"] == MODEL.split("/", 1)[1] and body["temperature"] == 0
    assert body["response_format"]["type"] == "json_schema"
    assert body["response_format"]["json_schema"]["schema"]["properties"]["scores"]["items"]["properties"]["robot"]["enum"] \
        == ["heavy-anchor", "survey-drone", "welder"]
    asked = prompt_document(body)
    assert [r["name"] for r in asked["robots"]] == ["heavy-anchor", "survey-drone", "welder"]
    assert asked["task"]["in_question"][0]["kind"] == "description"
    assert asked["site"]["context"].startswith("Storm warning")
    # the scores land in the matrix, each carrying model, rationale, confidence and cached
    heavy = cell(doc, "heavy-anchor", "Anchor modules")
    assert heavy["source"] == "llm" and heavy["score"] == 0.88 and heavy["llm_fit"] == 0.88
    assert (heavy["model"], heavy["confidence"], heavy["cached"]) == (MODEL, 0.9, False)
    assert heavy["rationale"] == "heavy-anchor has anchoring equipment and weighs 4000 kg"
    assert cell(doc, "survey-drone", "Anchor modules")["score"] == 0.1
    # the plan's llm section: calls, cache hits, tokens and cost (gpt-4o-mini is in litellm's local cost map)
    llm = doc["llm"]
    assert llm["used"] and llm["llm_cells"] == 3
    rep = llm["report"]
    assert (rep["asked_cells"], rep["llm_cells"], rep["cached_cells"], rep["fallback_cells"], rep["prompts"]) == (3, 3, 0, 0, 1)
    u = rep["usage"]
    assert (u["calls"], u["failed_calls"], u["corrections"], u["cache_hits"]) == (1, 0, 0, 0)
    assert u["prompt_tokens"] > 100 and u["completion_tokens"] > 10 and u["cost_known"] and u["cost_usd"] > 0
    assert rep["budget"] == {"max_calls_per_plan": 50, "calls_used": 1, "refused": 0}
    # the LLM's judgement, reversed, reverses the assignment: the scores decide
    server.reset(fake_llm.scores(lambda task, robot: (0.95 if robot["name"] == "welder" else 0.2, "canned", 0.6)))
    assert plan(server, storm_document())["assignment"] == {"welder": ["Anchor modules"]}


def test_the_generated_storm_request_goes_to_a_heavy_anchoring_robot(server):
    doc = generate(14, 24, seed=3, free_text_tasks=1)
    storm = [t for t in doc["tasks"] if not t["requirements"]]
    assert len(storm) == 1 and "storm" in storm[0]["description"]
    name = storm[0]["name"]
    anchoring = {r["name"] for r in doc["robots"] if r["capabilities"].get("anchoring") is True}
    assert anchoring and len(anchoring) < len(doc["robots"])
    server.reset(fake_llm.scores(anchoring_scores))
    out = plan(server, doc, PlanOptions(time_limit_s=30))
    winner = [r for r, tasks in out["assignment"].items() if name in tasks]
    assert len(winner) == 1 and winner[0] in anchoring
    c = cell(out, winner[0], name)
    assert c["source"] == "llm" and c["score"] >= 0.8 and "anchoring equipment" in c["rationale"]
    assert out["llm"]["report"]["fallback_cells"] == 0


def test_one_prompt_per_task_split_by_the_robot_limit_and_only_available_robots_asked(server):
    doc = storm_document(tasks=free_text_tasks(3))
    doc["robots"][2]["status"] = "offline"
    doc["tasks"][2]["status"] = "done"
    server.reset(fake_llm.constant(0.7))
    out = plan(server, doc)
    docs = scoring(server)
    # two open tasks, the two available robots each: one prompt per task
    assert sorted(d["task"]["name"] for d in docs) == ["Request 1", "Request 2"]
    assert all([r["name"] for r in d["robots"]] == ["heavy-anchor", "survey-drone"] for d in docs)
    rep = out["llm"]["report"]
    assert (rep["asked_cells"], rep["llm_cells"], rep["fallback_cells"]) == (4, 4, 5)
    assert rep["fallback_cells_by_kind"] == {"not_asked": 5}
    offline = cell(out, "welder", "Request 1")
    assert offline["source"] == "fallback"
    assert offline["llm_fallback"] == {"kind": "not_asked", "reason": "robot 'welder' is offline",
                                       "value_used": offline["score"], "rule": "keyword-match"}
    assert cell(out, "heavy-anchor", "Request 3")["llm_fallback"]["reason"] == "task 'Request 3' is done"
    # at most one robot per prompt: one prompt per pair
    server.reset(fake_llm.constant(0.7))
    plan(server, doc, max_robots_per_prompt=1)
    assert sorted((d["task"]["name"], d["robots"][0]["name"]) for d in scoring(server)) == [
        ("Request 1", "heavy-anchor"), ("Request 1", "survey-drone"),
        ("Request 2", "heavy-anchor"), ("Request 2", "survey-drone")]


@pytest.mark.parametrize("limit", [1, 3])
def test_requests_run_concurrently_within_the_limit(server, limit):
    doc = storm_document(tasks=free_text_tasks(4))
    good = fake_llm.constant(0.6)

    def slow(body: dict[str, Any]) -> fake_llm.Reply:
        reply = good(body)
        reply.delay_s = 0.5  # long enough for every worker to be waiting at once
        return reply

    server.reset(slow)
    out = plan(server, doc, PlanOptions(adjudication_margin=0), max_concurrency=limit)  # margin 0: never adjudicate
    assert len(server.requests) == 4 and out["llm"]["report"]["llm_cells"] == 12
    assert server.max_in_flight == limit


FAILURES = {
    # mode: (behaviour, config overrides, fallback kind, text in the reason, requests made)
    "timeout": (fake_llm.timeout(3.0), {"timeout_s": 0.5}, "timeout", "Timeout", 1),
    "http 500": (fake_llm.http_error(500, "the model crashed"), {}, "provider_error", "the model crashed", 1),
    "rate limit": (fake_llm.http_error(429, "slow down"), {}, "rate_limited", "slow down", 1),
    "garbage": (fake_llm.garbage, {}, "invalid_reply", "not valid JSON", 2),
    "score of 7": (fake_llm.out_of_range, {}, "invalid_reply", "'score' must be a number from 0 to 1, got 7", 2),
    "wrong robot": (fake_llm.wrong_robot, {}, "invalid_reply", "which was not asked about", 2),
}


@pytest.mark.parametrize("mode", list(FAILURES))
def test_failures_end_in_a_completed_plan_with_the_fallback_flagged(server, mode):
    behaviour, overrides, kind, text, requests = FAILURES[mode]
    server.reset(behaviour)
    out = plan(server, storm_document(), **overrides)
    assert out["status"] == "succeeded" and out["assignment"] == {"survey-drone": ["Anchor modules"]}  # the fallback's
    assert len(server.requests) == requests
    if requests == 2:  # one correction, naming the problem, then the failure
        retry = server.requests[1]["body"]["messages"]
        assert is_correction(server.requests[1]["body"]) and retry[2]["role"] == "assistant"
        assert retry[3]["content"].startswith("Your reply could not be used: ") and text in retry[3]["content"]
    rep = out["llm"]["report"]
    assert rep["llm_cells"] == 0 and rep["fallback_cells"] == 3 and rep["fallback_cells_by_kind"] == {kind: 3}
    for robot in ("heavy-anchor", "survey-drone", "welder"):
        c = cell(out, robot, "Anchor modules")
        assert c["source"] == "fallback" and c["rule"] == "keyword-match"
        note = c["llm_fallback"]
        assert note["kind"] == kind and text in note["reason"] and note["value_used"] == c["score"]
    assert [(f["robot"], f["kind"], f["value_used"]) for f in rep["fallbacks"]] == [
        ("heavy-anchor", kind, 0.65), ("survey-drone", kind, 0.8), ("welder", kind, 0.65)]
    assert rep["failures"][0]["kind"] == kind and rep["failures"][0]["task"] == "Anchor modules"
    u = rep["usage"]
    assert u["calls"] == requests and u["corrections"] == requests - 1
    assert u["failed_calls"] == (1 if requests == 1 else 0)


def test_the_correction_is_used_when_it_is_valid(server):
    server.reset(fake_llm.garbage_then(fake_llm.scores(anchoring_scores)))
    out = plan(server, storm_document())
    assert out["assignment"] == {"heavy-anchor": ["Anchor modules"]}
    assert len(server.requests) == 2 and out["llm"]["report"]["usage"]["corrections"] == 1
    assert out["llm"]["report"]["fallback_cells"] == 0


def test_a_partly_wrong_reply_falls_back_only_for_the_wrong_robot(server):
    good = fake_llm.scores(anchoring_scores)

    def drops_the_welder(body: dict[str, Any]) -> fake_llm.Reply:
        reply = good(body)
        entries = json.loads(reply.content or "")["scores"]
        return fake_llm.Reply(json.dumps({"scores": [e for e in entries if e["robot"] != "welder"]}))

    server.reset(drops_the_welder)
    out = plan(server, storm_document())
    assert len(server.requests) == 2  # corrected once, still without the welder
    rep = out["llm"]["report"]
    assert (rep["llm_cells"], rep["fallback_cells"]) == (2, 1)
    assert cell(out, "welder", "Anchor modules")["llm_fallback"]["reason"].count("no entry for robot 'welder'") == 2
    assert out["assignment"] == {"heavy-anchor": ["Anchor modules"]}


def test_the_call_budget_asks_the_highest_priority_tasks_first(server):
    doc = storm_document(tasks=free_text_tasks(3))  # priorities 0, 1, 2
    server.reset(fake_llm.constant(0.7))
    out = plan(server, doc, max_calls_per_plan=1)
    assert [d["task"]["name"] for d in scoring(server)] == ["Request 3"] and len(server.requests) == 1
    rep = out["llm"]["report"]
    # refused: the two other prompts, and the close rounds' adjudications (recorded as budget errors)
    assert all(a["error"]["kind"] == "budget" for a in rep["adjudications"])
    assert rep["budget"] == {"max_calls_per_plan": 1, "calls_used": 1, "refused": 2 + len(rep["adjudications"])}
    assert rep["fallback_cells_by_kind"] == {"budget": 6}
    assert cell(out, "welder", "Request 1")["llm_fallback"]["kind"] == "budget"
    assert cell(out, "welder", "Request 3")["source"] == "llm"
    # budget 0: answers only from the cache, no request at all
    server.reset(fake_llm.constant(0.7))
    out = plan(server, doc, max_calls_per_plan=0)
    assert server.requests == [] and out["llm"]["report"]["fallback_cells_by_kind"] == {"budget": 9}
    # a garbage reply with no budget left for the correction
    server.reset(fake_llm.garbage)
    out = plan(server, storm_document(), max_calls_per_plan=1)
    assert len(server.requests) == 1
    assert "no budget left for a correction" in cell(out, "welder", "Anchor modules")["llm_fallback"]["reason"]


def test_a_model_missing_from_the_cost_map_has_unknown_cost(server):
    server.reset(fake_llm.constant(0.7))
    out = plan(server, storm_document(), PlanOptions(adjudication_margin=0), model="openai/hvbta-local-model")
    u = out["llm"]["report"]["usage"]
    assert server.requests[0]["body"]["response_format"] == {"type": "json_object"}  # no schema support known: JSON mode
    assert u["calls"] == 1 and u["cost_known"] is False and u["cost_usd"] == 0


ADJUDICATION_SCENARIO = {
    "site": {"name": "two", "width": 6, "height": 3, "description": "Two robots, two lifts."},
    "robots": [{"name": "p", "start": [0, 0], "capabilities": {"payload_kg": 500}},
               {"name": "q", "start": [5, 2], "capabilities": {"payload_kg": 450}}],
    "tasks": [{"name": "t1", "location": [2, 1], "requirements": {"payload_kg": {"min": 400}}},
              {"name": "t2", "location": [4, 1], "requirements": {"payload_kg": {"min": 300}}}],
}
# the rounds: each round is a vote the adjudicator may be asked to decide; always ask; the swap is a candidate
CLOSE = PlanOptions(schedule="rounds", adjudication_margin=1.0, quality_floor=0.5)


def test_the_adjudicator_decides_a_close_round_and_records_why(server):
    server.reset(fake_llm.scores(anchoring_scores, adjudicate="B"))
    out = plan(server, ADJUDICATION_SCENARIO, CLOSE)
    assert len(server.requests) == 1
    asked = prompt_document(server.requests[0]["body"])
    assert asked["question"] == "adjudication" and asked["site"]["context"] == "Two robots, two lifts."
    assert {d["robot"] for d in asked["differences"]} == {"p", "q"}
    assert [r["name"] for r in asked["robots"]] == ["p", "q"] and [t["name"] for t in asked["tasks"]] == ["t1", "t2"]
    rnd = out["votes"]["rounds"][0]
    adj = rnd["hybrid"]["adjudication"]
    assert rnd["decided_by"] == "adjudicator" and adj["choice"] == adj["candidates"][1] and adj["model"] == MODEL
    assert out["assignment"] == {"p": ["t2"], "q": ["t1"]}
    rep = out["llm"]["report"]
    assert rep["adjudications"] == [{"round": 0, "candidates": adj["candidates"], "model": MODEL, "choice": adj["choice"],
                                     "label": "B", "rationale": "B keeps the anchoring rig on the storm work",
                                     "confidence": 0.8, "cached": False}]
    assert rep["usage_by_purpose"]["adjudication"]["calls"] == 1 and rep["usage"]["calls"] == 1
    # "A": the hybrid's winner stands
    server.reset(fake_llm.scores(anchoring_scores, adjudicate="A"))
    out = plan(server, ADJUDICATION_SCENARIO, CLOSE)
    assert out["votes"]["rounds"][0]["decided_by"] == "hybrid" and out["assignment"] == {"p": ["t1"], "q": ["t2"]}


@pytest.mark.parametrize(("behaviour", "kind", "requests"), [
    (fake_llm.garbage, "invalid_reply", 2), (fake_llm.http_error(500, "down"), "provider_error", 1)])
def test_a_failed_adjudication_keeps_the_hybrids_winner(server, behaviour, kind, requests):
    server.reset(behaviour)
    out = plan(server, ADJUDICATION_SCENARIO, CLOSE)
    assert len(server.requests) == requests
    rnd = out["votes"]["rounds"][0]
    assert rnd["decided_by"] == "hybrid" and rnd["hybrid"]["adjudication"]["error"].startswith("LLMError: ")
    assert out["assignment"] == {"p": ["t1"], "q": ["t2"]}
    rec = out["llm"]["report"]["adjudications"][0]
    assert rec["choice"] is None and rec["error"]["kind"] == kind


def test_no_requests_with_the_llm_option_off(server):
    out = plan(server, storm_document(), PlanOptions(llm=False))
    assert server.requests == [] and out["llm"]["enabled"] is False
    assert out["assignment"] == {"survey-drone": ["Anchor modules"]}


def test_the_pipeline_takes_the_stages_final_report_after_the_assignment():
    sc = load_scenario(storm_document())
    order: list[str] = []

    class Stage:
        def score(self, scenario, matrix):
            order.append("score")
            return matrix, {"when": "score"}

        def final_report(self):
            order.append("final")
            return {"when": "final"}

    def adjudicator(request):
        order.append("adjudicate")
        return None

    doc = run_plan(sc, PlanOptions(adjudication_margin=1.0), llm=Stage(), adjudicator=adjudicator).to_json()
    assert doc["llm"]["report"] == {"when": "final"} and order[0] == "score" and order[-1] == "final"

    class Broken(Stage):
        def final_report(self):
            raise RuntimeError("no report")

    doc = run_plan(sc, llm=Broken()).to_json()
    assert doc["llm"]["report"] == {"when": "score"} and doc["llm"]["report_error"] == "RuntimeError: no report"
    doc = run_plan(sc, PlanOptions(llm=False), llm=Stage()).to_json()  # not used: not asked for a report
    assert "report" not in doc["llm"]
