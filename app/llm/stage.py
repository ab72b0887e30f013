"""The pipeline's two LLM hooks: the scoring stage and the adjudicator, sharing one client.

The paper's hybrid step (sections III.C and IV.B): when the rules cannot judge a robot–task
pair (a task described only in words, a requirement on an attribute nobody declared, a robot
capability nobody declared), a pre-trained LLM scores it from an automatically generated
prompt that focuses on exactly the components in question (:mod:`app.llm.prompts`); and when
the hybrid vote's top two candidates are close, the LLM states which is better and why (the
"preference score" that decides the tie).

**Hooks.** :func:`make_hooks` returns the pipeline's two hooks, sharing one
:class:`~app.llm.client.LLMClient` (the per-plan call budget, the usage counters, the cache):
:class:`LLMScorer` (an :class:`~app.engine.pipeline.LLMStage`) and :class:`LLMAdjudicator`
(an :class:`~app.engine.assignment.Adjudicator`). The engine knows only those two interfaces;
the callers (``hvbta plan``, the worker's plan job, the benchmarks) pass the hooks to
:func:`~app.engine.pipeline.run_plan`. ``LLMScorer.score`` starts a plan: it resets the budget
and the counters, so one pair of hooks serves consecutive plans (never two plans at once).
``LLMScorer.final_report`` is the plan's ``llm.report`` (the pipeline calls it after the
assignment, so adjudication calls are counted).

**Which cells are asked.** Undetermined cells of *available* robots and *open* (pending or
in-progress) tasks; the others keep the rules' keyword fallback, flagged ``not_asked``.

**Batching**: one prompt per task over its candidate robots, at most ``max_robots_per_prompt``
robots each (more robots: several prompts), tasks of higher priority first. Requests run
concurrently, at most ``max_concurrency`` at once (a thread pool: ``run_plan`` is synchronous).
Structured output is requested where the provider supports it (``response_format``: a JSON
schema if litellm says the model supports one, else JSON mode; ``drop_params`` drops it
elsewhere).

**Replies are parsed strictly** (:mod:`app.llm.parse`). A reply with any problem is sent back
once with the problems listed (the *correction*); a robot whose entry is still wrong (the
corrected reply's entry is used if valid, else the first reply's) falls back.

**Budget.** First requests are reserved in prompt order before any is sent, so which prompts
are asked is deterministic; corrections and adjudications take what is left.

**Fallbacks never fail the plan.** A cell the LLM did not score keeps the rules' keyword
fallback score; its explanation gets ``llm_fallback = {kind, reason, value_used}`` and the
report lists it. Kinds (:data:`~app.llm.client.FALLBACK_KINDS`): ``timeout``,
``rate_limited``, ``provider_error`` (HTTP errors, connection, authentication),
``invalid_reply`` (still invalid after the correction), ``budget`` (the plan's calls are used
up), ``not_asked`` (offline robot or closed task). A failing cache is only reported
(``cache_errors``), never a cell's kind.
"""

from __future__ import annotations

import json
import logging
import time
from collections.abc import Mapping
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from typing import Any, NoReturn

from app.engine.assignment import Adjudication, AdjudicationRequest
from app.engine.profiles import Scenario
from app.engine.suitability import SuitabilityMatrix

from .cache import AnswerCache, CachedAnswer, content_key
from .client import LLMClient, LLMError, Reply
from .config import LLMConfig
from .parse import Score, field_problems, parse_adjudication, parse_scores
from .prompts import (
    ADJUDICATION_PROMPT_VERSION,
    ADJUDICATION_SCHEMA,
    ADJUDICATION_SHAPE,
    CORRECTION,
    MAX_REPLY_ECHO,
    SCORE_PROMPT_VERSION,
    adjudication_messages,
    adjudication_payload,
    pair_key,
    robot_section,
    score_messages,
    score_schema,
    site_section,
    task_section,
)

log = logging.getLogger("hvbta.llm")

OPEN_TASK_STATUSES = ("pending", "in_progress")
MAX_LISTED_FALLBACKS = 500  # fallback cells listed in the report (all are flagged in their cells)


# --------------------------------------------------------------------------- scoring


@dataclass
class _Batch:
    """One scoring prompt: task ``j`` over robots ``rows``."""

    j: int
    rows: list[int]
    names: list[str]
    task: dict[str, Any]
    messages: list[dict[str, str]]
    ticket: bool = False
    answers: dict[int, Score] = field(default_factory=dict)
    failures: dict[int, tuple[str, str]] = field(default_factory=dict)
    replies: list[Reply] = field(default_factory=list)
    error: dict[str, Any] | None = None


class LLMScorer:
    """The pipeline's LLM stage (:class:`~app.engine.pipeline.LLMStage`), see the module docstring."""

    def __init__(self, client: LLMClient):
        self.client = client
        self._report: dict[str, Any] = {}

    def score(self, scenario: Scenario, matrix: SuitabilityMatrix) -> tuple[SuitabilityMatrix, dict[str, Any]]:
        """Score the undetermined cells of available robots × open tasks; the rest keep the fallback."""
        client, cfg = self.client, self.client.config
        t_start = time.perf_counter()
        client.new_plan(scenario)
        robots, tasks = scenario.robots, scenario.tasks
        notes: dict[tuple[int, int], dict[str, Any]] = {}
        ask: dict[int, list[int]] = {}
        for i, j in matrix.undetermined_cells():
            if robots[i].status != "available":
                notes[(i, j)] = {"kind": "not_asked", "reason": f"robot '{robots[i].name}' is {robots[i].status}"}
            elif tasks[j].status not in OPEN_TASK_STATUSES:
                notes[(i, j)] = {"kind": "not_asked", "reason": f"task '{tasks[j].name}' is {tasks[j].status}"}
            else:
                ask.setdefault(j, []).append(i)

        site = site_section(scenario)
        task_secs = {j: task_section(scenario, matrix, j, rows[0]) for j, rows in ask.items()}
        robot_secs = {(i, j): robot_section(scenario, matrix, i, j) for j, rows in ask.items() for i in rows}
        keys = {(i, j): pair_key(cfg.model, site, task_secs[j], robot_secs[(i, j)]) for (i, j) in robot_secs}
        cached = client.cache_get(sorted(set(keys.values())))

        answers: dict[tuple[int, int], tuple[float, dict[str, Any]]] = {}
        for cell, key in keys.items():
            hit = cached.get(key)
            entry = _cached_score(hit)
            if entry is not None and hit is not None:
                answers[cell] = (entry.score, self._explanation(entry, cached=True))
                client.count("score", cache_hits=1, cost_saved_usd=hit.cost_usd or 0.0)

        # one prompt per task over its uncached robots, high priority first; budget reserved in order
        batches: list[_Batch] = []
        for j in sorted(ask, key=lambda j: (-tasks[j].priority, j)):
            rows = [i for i in ask[j] if (i, j) not in answers]
            for start in range(0, len(rows), cfg.max_robots_per_prompt):
                chunk = rows[start:start + cfg.max_robots_per_prompt]
                rsecs = [robot_secs[(i, j)] for i in chunk]
                batches.append(_Batch(j, chunk, [robots[i].name for i in chunk], task_secs[j],
                                      score_messages(site, task_secs[j], rsecs)))
        for b in batches:
            b.ticket = client.take_call()
        asked = [b for b in batches if b.ticket]
        if asked:
            workers = min(cfg.max_concurrency, len(asked))
            if workers == 1:
                for b in asked:
                    self._run(b)
            else:
                with ThreadPoolExecutor(max_workers=workers, thread_name_prefix="hvbta-llm") as pool:
                    list(pool.map(self._run, asked))

        failures: list[dict[str, Any]] = []
        new_entries: dict[str, CachedAnswer] = {}
        for b in batches:
            if not b.ticket:
                for i in b.rows:
                    notes[(i, b.j)] = {"kind": "budget", "reason": f"the plan's budget of {cfg.max_calls_per_plan} "
                                       "LLM calls was used up before this prompt"}
                failures.append({"task": tasks[b.j].name, "robots": b.names, "kind": "budget",
                                 "message": "not asked: the plan's LLM call budget was used up"})
                continue
            if b.error is not None:
                failures.append(b.error)
            pt = sum(r.prompt_tokens for r in b.replies)
            ct = sum(r.completion_tokens for r in b.replies)
            costs = [r.cost_usd for r in b.replies]
            cost = None if any(c is None for c in costs) else sum(c for c in costs if c is not None)
            share = max(len(b.answers), 1)
            for i in b.rows:
                if i in b.answers:
                    s = b.answers[i]
                    answers[(i, b.j)] = (s.score, self._explanation(s, cached=False))
                    new_entries[keys[(i, b.j)]] = CachedAnswer(
                        cfg.model, SCORE_PROMPT_VERSION,
                        {"site": site, "task": b.task, "robot": robot_secs[(i, b.j)]},
                        {"score": s.score, "rationale": s.rationale, "confidence": s.confidence},
                        pt // share, ct // share, None if cost is None else cost / share)
                else:
                    kind, reason = b.failures[i]
                    notes[(i, b.j)] = {"kind": kind, "reason": reason}
        client.cache_put(new_entries)

        out = matrix.with_llm_scores(answers)
        for cell, note in notes.items():
            note["value_used"] = round(float(matrix.scores[cell]), 4)
            note["rule"] = "keyword-match"
        out = out.with_llm_fallbacks(notes)
        fallback_list = [{"robot": robots[i].name, "task": tasks[j].name, **notes[(i, j)]} for i, j in sorted(notes)]
        by_kind: dict[str, int] = {}
        for note in notes.values():
            by_kind[note["kind"]] = by_kind.get(note["kind"], 0) + 1
        self._report = {
            "model": cfg.model,
            "prompt_versions": {"score": SCORE_PROMPT_VERSION, "adjudication": ADJUDICATION_PROMPT_VERSION},
            "cache": getattr(client.cache, "kind", type(client.cache).__name__),
            "undetermined_cells": len(matrix.undetermined_cells()),
            "asked_cells": len(keys),
            "llm_cells": len(answers),
            "cached_cells": sum(1 for _, e in answers.values() if e["cached"]),
            "fallback_cells": len(notes),
            "fallback_cells_by_kind": by_kind,
            "prompts": len(batches),
            "failures": failures,
            "fallbacks": fallback_list[:MAX_LISTED_FALLBACKS],
            "fallbacks_listed": min(len(fallback_list), MAX_LISTED_FALLBACKS),
            "score_seconds": round(time.perf_counter() - t_start, 4),
        }
        log.info("LLM stage: %d cells scored (%d cached), %d fell back, %d prompts", len(answers),
                 self._report["cached_cells"], len(notes), len(batches))
        return out, self.final_report()

    def final_report(self) -> dict[str, Any]:
        """The plan's LLM report: the scoring report plus the budget, usage and adjudications so far."""
        client = self.client
        with client._lock:
            budget = {"max_calls_per_plan": client.config.max_calls_per_plan,
                      "calls_used": client.config.max_calls_per_plan - client.calls_left,
                      "refused": client.budget_refusals}
            adjudications = [dict(a) for a in client.adjudications]
            cache_errors = list(client.cache_errors)
        out = {**self._report, "budget": budget, **client.usage_json(), "adjudications": adjudications}
        if cache_errors:
            out["cache_errors"] = cache_errors[:20]
        return out

    def _explanation(self, s: Score, *, cached: bool) -> dict[str, Any]:
        return {"model": self.client.config.model, "rationale": s.rationale, "confidence": round(s.confidence, 4),
                "cached": cached, "prompt_version": SCORE_PROMPT_VERSION}

    def _run(self, b: _Batch) -> None:
        """Ask one prompt (its first request is already paid for), correct once, record per robot."""
        client = self.client
        task_name = b.task["name"]
        schema = score_schema(b.names)
        try:
            reply = client.complete(b.messages, schema, "score")
        except LLMError as exc:
            for i in b.rows:
                b.failures[i] = (exc.kind, str(exc))
            b.error = {"task": task_name, "robots": b.names, "kind": exc.kind, "message": str(exc)}
            return
        b.replies.append(reply)
        by_name = dict(zip(b.names, b.rows))
        valid, problems = parse_scores(reply.text, b.names)
        first = dict(valid)
        reason = ""
        if problems:
            first_problems = "; ".join(problems)
            if client.take_call():
                client.count("score", corrections=1)
                messages = b.messages + [
                    {"role": "assistant", "content": reply.text[:MAX_REPLY_ECHO]},
                    {"role": "user", "content": CORRECTION.format(
                        problems=first_problems, shape='{"scores": [...]}',
                        who=", one entry for each of " + ", ".join(json.dumps(n, ensure_ascii=False) for n in b.names))},
                ]
                try:
                    second = client.complete(messages, schema, "score")
                    b.replies.append(second)
                    valid2, problems2 = parse_scores(second.text, b.names)
                    valid = {**first, **valid2}
                    reason = (f"invalid reply ({first_problems}); still invalid after one correction "
                              f"({'; '.join(problems2)})")
                except LLMError as exc:
                    reason = f"invalid reply ({first_problems}); the correction request failed ({exc})"
            else:
                reason = f"invalid reply ({first_problems}); no budget left for a correction"
            log.warning("LLM reply for task %r: %s", task_name, reason)
        for name, i in by_name.items():
            if name in valid:
                b.answers[i] = valid[name]
            else:
                b.failures[i] = ("invalid_reply", reason[:1000])
        if len(b.answers) < len(b.rows):
            b.error = {"task": task_name, "robots": [n for n in b.names if n not in valid], "kind": "invalid_reply",
                       "message": reason[:1000]}


def _cached_score(hit: CachedAnswer | None) -> Score | None:
    """A cached entry's score, if it is a valid one (a corrupt entry is asked again)."""
    if hit is None or hit.prompt_version != SCORE_PROMPT_VERSION:
        return None
    r = hit.response
    if not isinstance(r, Mapping) or field_problems(r, "cached"):
        return None
    return Score(float(r["score"]), str(r["rationale"]), float(r["confidence"]))


# --------------------------------------------------------------------------- adjudication


class LLMAdjudicator:
    """The assignment's adjudicator (:class:`~app.engine.assignment.Adjudicator`).

    One prompt per close round describes the two candidates and their differing pairs; the
    answer's choice decides the round. Failures raise :class:`LLMError` (the assignment then
    records the error and the hybrid's winner stands); every answer, cached or not, and every
    failure is listed in the plan's report under ``adjudications``.
    """

    def __init__(self, client: LLMClient):
        self.client = client

    def __call__(self, request: AdjudicationRequest) -> Adjudication | None:
        client, cfg = self.client, self.client.config
        payload = adjudication_payload(request, client.scenario)
        messages = adjudication_messages(payload)
        key = content_key("adjudication", cfg.model, ADJUDICATION_PROMPT_VERSION, payload)
        ids = {"A": request.candidates[0]["id"], "B": request.candidates[1]["id"]}
        record: dict[str, Any] = {"round": request.round, "candidates": [ids["A"], ids["B"]], "model": cfg.model}
        hit = client.cache_get([key]).get(key)
        if hit is not None and hit.prompt_version == ADJUDICATION_PROMPT_VERSION:
            parsed, _ = parse_adjudication(json.dumps(hit.response))
            if parsed is not None:
                client.count("adjudication", cache_hits=1, cost_saved_usd=hit.cost_usd or 0.0)
                return self._decided(record, parsed, ids, cached=True)
        if not client.take_call():
            self._failed(record, "budget", f"the plan's budget of {cfg.max_calls_per_plan} LLM calls is used up")
        try:
            reply = client.complete(messages, ADJUDICATION_SCHEMA, "adjudication")
        except LLMError as exc:
            self._failed(record, exc.kind, str(exc))
        replies = [reply]
        parsed, problems = parse_adjudication(reply.text)
        if parsed is None:
            first = "; ".join(problems)
            if not client.take_call():
                self._failed(record, "invalid_reply", f"invalid reply ({first}); no budget left for a correction")
            client.count("adjudication", corrections=1)
            retry = messages + [{"role": "assistant", "content": reply.text[:MAX_REPLY_ECHO]},
                                {"role": "user", "content": CORRECTION.format(problems=first, shape=ADJUDICATION_SHAPE,
                                                                              who="")}]
            try:
                second = client.complete(retry, ADJUDICATION_SCHEMA, "adjudication")
            except LLMError as exc:
                self._failed(record, "invalid_reply", f"invalid reply ({first}); the correction request failed ({exc})")
            replies.append(second)
            parsed, problems = parse_adjudication(second.text)
            if parsed is None:
                self._failed(record, "invalid_reply",
                             f"invalid reply ({first}); still invalid after one correction ({'; '.join(problems)})")
        assert parsed is not None
        costs = [r.cost_usd for r in replies]
        client.cache_put({key: CachedAnswer(
            cfg.model, ADJUDICATION_PROMPT_VERSION, payload,
            {"choice": parsed[0], "rationale": parsed[1], "confidence": parsed[2]},
            sum(r.prompt_tokens for r in replies), sum(r.completion_tokens for r in replies),
            None if any(c is None for c in costs) else sum(c for c in costs if c is not None))})
        return self._decided(record, parsed, ids, cached=False)

    def _decided(self, record: dict[str, Any], parsed: tuple[str, str, float], ids: Mapping[str, int], *,
                 cached: bool) -> Adjudication:
        label, rationale, confidence = parsed
        record.update({"choice": ids[label], "label": label, "rationale": rationale,
                       "confidence": round(confidence, 4), "cached": cached})
        with self.client._lock:
            self.client.adjudications.append(record)
        return Adjudication(choice=ids[label], rationale=rationale, model=self.client.config.model)

    def _failed(self, record: dict[str, Any], kind: str, message: str) -> NoReturn:
        record.update({"choice": None, "error": {"kind": kind, "message": message[:1000]}})
        with self.client._lock:
            self.client.adjudications.append(record)
        raise LLMError(kind, message)


def make_hooks(config: LLMConfig, cache: AnswerCache | None = None) -> tuple[LLMScorer, LLMAdjudicator]:
    """The pipeline's LLM stage and adjudicator for ``config``, sharing one :class:`LLMClient`
    (``cache`` defaults to a :class:`MemoryAnswerCache`)."""
    client = LLMClient(config, cache)
    return LLMScorer(client), LLMAdjudicator(client)


def report_summary(report: Mapping[str, Any]) -> str:
    """One line about a plan's LLM report: calls, cache hits, tokens, cost, fallbacks."""
    u = report.get("usage", {})
    cost = f"${u.get('cost_usd', 0):.6f}" + ("" if u.get("cost_known", True) else " (some calls' cost unknown)")
    text = (f"{report.get('model')}: {report.get('llm_cells', 0)} cells scored ({report.get('cached_cells', 0)} from the "
            f"cache), {u.get('calls', 0)} calls ({u.get('failed_calls', 0)} failed, {u.get('corrections', 0)} corrections), "
            f"{u.get('total_tokens', 0)} tokens, {cost}")
    kinds = report.get("fallback_cells_by_kind") or {}
    if kinds:
        text += "; fell back: " + ", ".join(f"{n} {k}" for k, n in sorted(kinds.items()))
    adj = report.get("adjudications") or []
    if adj:
        text += f"; {len(adj)} adjudication(s)"
    return text


__all__ = ["LLMAdjudicator", "LLMScorer", "make_hooks", "report_summary"]
