"""The vote over candidate schedules, its explanation, and why each robot got its tasks.

**Voters** are the plan's robots and tasks (paper III.D); each rates every candidate in [0, 1]
by what it cares about, so the vote weighs time as well as fit:

* a **task** by its suitability and its finish time: ``½ · s + ½ · (1 + e*) / (1 + e)``,
  ``s`` the suitability of the robot it gets, ``e`` its end time in the candidate and ``e*``
  its earliest end in any candidate;
* a **robot** by its travel, its idle time and its workload: the mean of
  ``(1 + v*) / (1 + v)`` for its travel ``v`` and for its idle time ``makespan − work −
  travel`` (standing: waiting for dependencies or a cell, or nothing left to do; a robot left
  without work is idle the whole plan), ``*`` the least over the candidates, and of
  ``1 − |w − w̄| / max(w, w̄, 1)`` for its work ``w`` against the mean ``w̄`` of the robots
  of its type (a fair share rates 1).

The six methods and the hybrid (:mod:`app.engine.voting`) run on these ballots unchanged. The
final tie-break prefers the shorter makespan, then the larger total suitability, then the lower
id (0, the reference). ``method`` may also be ``optimal`` (the reference, no vote) or one
method; with ``hybrid`` and a close vote (margin < ``adjudication_margin``) an adjudicator may
choose between the top two.

**The explanation** compares the winner with the runner-up (the hybrid's second) in plain
words: makespan, total suitability, travel, waiting ("finishes 34 steps earlier, suitability
−0.7 %"). **Reasons** say, for every assigned task, why its robot has it.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..arrays import FloatArray
from ..assignment import Adjudication, AdjudicationRequest, Adjudicator
from ..voting import HybridResult, MethodResult, VotingParams, hybrid, run_methods
from .candidates import CandidateSet, ScheduleCandidate
from .problem import ScheduleProblem


def ballots(problem: ScheduleProblem, candidates: Sequence[ScheduleCandidate]) -> FloatArray:
    """Ratings ``(robots + tasks, candidates)`` (see the module docstring)."""
    p = problem
    k = len(candidates)
    out = np.zeros((p.n + p.m, k))
    if not k:
        return out
    ends = np.array([c.timing.end for c in candidates], dtype=np.float64).reshape(k, p.m)  # (k, m)
    suit = np.zeros((k, p.m))
    for c, cand in enumerate(candidates):
        rows = cand.timing.robot_of
        if p.m:
            suit[c] = p.score[rows, np.arange(p.m)]
    best_end = ends.min(axis=0) if p.m else np.zeros(0)
    task = 0.5 * suit + 0.5 * (1.0 + best_end[None, :]) / (1.0 + ends)
    travel = np.array([c.timing.travel for c in candidates], dtype=np.float64).reshape(k, p.n)
    work = np.array([c.timing.work for c in candidates], dtype=np.float64).reshape(k, p.n)
    span = np.array([c.makespan for c in candidates], dtype=np.float64).reshape(k, 1)
    idle = np.maximum(span - work - travel, 0.0)
    types = np.unique(np.array(p.robot_types, dtype=object), return_inverse=True)[1].reshape(-1) if p.n else np.zeros(0, int)
    fair = np.zeros_like(work)
    for g in np.unique(types):
        members = types == g
        fair[:, members] = work[:, members].mean(axis=1, keepdims=True)
    balance = 1.0 - np.abs(work - fair) / np.maximum(np.maximum(work, fair), 1.0)
    robot = ((1.0 + travel.min(axis=0)) / (1.0 + travel) + (1.0 + idle.min(axis=0)) / (1.0 + idle) + balance) / 3.0
    out[:p.n] = robot.T
    out[p.n:] = task.T
    return np.clip(out, 0.0, 1.0)


def tiebreak(candidates: Sequence[ScheduleCandidate]) -> FloatArray:
    """Higher is better: the shorter makespan, then the larger total (then the lower id)."""
    order = sorted(range(len(candidates)), key=lambda c: (candidates[c].makespan, -candidates[c].total, c))
    out = np.zeros(len(candidates))
    for rank, c in enumerate(order):
        out[c] = len(candidates) - rank
    return out


@dataclass
class ScheduleDecision:
    """The vote over one plan's candidate schedules and its outcome."""

    problem: ScheduleProblem
    candidates: CandidateSet
    methods: dict[str, MethodResult]
    hybrid: HybridResult
    winner: int
    decided_by: str
    adjudication: dict[str, Any] | None
    explanation: dict[str, Any]

    @property
    def chosen(self) -> ScheduleCandidate:
        return self.candidates.candidates[self.winner]


def _summary(c: ScheduleCandidate) -> str:
    more = f" and {len(c.generators) - 1} more" if len(c.generators) > 1 else ""
    return f"#{c.id} ({c.generators[0]}{more})"


def _percent(a: float, b: float) -> str:
    """``+5.7 %`` / ``−0.03 %``: the relative change of ``a`` against ``b``, with a real minus sign."""
    x = 100.0 * (a - b) / b if b else 0.0
    text = f"{abs(x):.1f}" if abs(x) >= 0.1 or x == 0 else f"{abs(x):.2f}"
    return ("+" if x > 0 else "−" if x < 0 else "±") + text + " %"


def _join(parts: list[str]) -> str:
    return parts[0] if len(parts) == 1 else ", ".join(parts[:-1]) + " and " + parts[-1]


def explain(problem: ScheduleProblem, winner: ScheduleCandidate, other: ScheduleCandidate | None,
            decided_by: str) -> dict[str, Any]:
    """What the winner wins and loses on against ``other`` (the runner-up), in plain words."""
    if other is None:
        return {"winner": winner.id, "runner_up": None, "wins_on": [], "loses_on": [],
                "summary": f"{_summary(winner)} is the only candidate schedule."}
    wins, loses = [], []
    dm = other.makespan - winner.makespan
    if dm > 0:
        wins.append(f"finishes {dm} steps earlier ({winner.makespan} vs {other.makespan})")
    elif dm < 0:
        loses.append(f"finishes {-dm} steps later ({winner.makespan} vs {other.makespan})")
    ds = winner.total - other.total
    if abs(ds) > 1e-9:
        (wins if ds > 0 else loses).append(f"suitability {_percent(winner.total, other.total)}")
    dt = other.travel - winner.travel
    if dt:
        (wins if dt > 0 else loses).append(f"{abs(dt)} steps {'less' if dt > 0 else 'more'} travel")
    dw = int(other.timing.wait.sum() - winner.timing.wait.sum())
    if dw:
        (wins if dw > 0 else loses).append(f"{abs(dw)} steps {'less' if dw > 0 else 'more'} waiting")
    how = {"hybrid": "the hybrid vote", "optimal": "the optimal matcher (no vote)",
           "adjudicator": "the adjudicator"}.get(decided_by, f"{decided_by} voting")
    if wins and loses:
        text = f"{_join(wins)}; but {_join(loses)}"
    elif wins or loses:
        text = _join(wins or loses)
    else:
        text = "the same makespan, suitability, travel and waiting"
    summary = f"{how[0].upper() + how[1:]} chose {_summary(winner)} over {_summary(other)}: {text}."
    return {"winner": winner.id, "runner_up": other.id, "wins_on": wins, "loses_on": loses, "summary": summary}


def _adjudicate(problem: ScheduleProblem, cs: CandidateSet, results: dict[str, MethodResult], hyb: HybridResult,
                adjudicator: Adjudicator, site: str) -> tuple[int, dict[str, Any]]:
    first, second = cs.candidates[hyb.ranking[0]], cs.candidates[hyb.ranking[1]]

    def summary(c: ScheduleCandidate) -> dict[str, Any]:
        return {"id": c.id, "generators": list(c.generators), "total_suitability": round(c.total, 4),
                "min_suitability": round(c.min_score, 4), "travel": c.travel, "makespan": c.makespan,
                "hybrid_score": round(float(hyb.normalized[c.id]), 4),
                "first_in": [name for name, res in results.items() if res.ranks_first(c.id)]}

    p = problem
    diffs = []
    for i in range(p.n):
        a, b = set(first.seqs[i]), set(second.seqs[i])
        for j in sorted(a - b):
            diffs.append({"robot": p.robot_names[i], "first": p.task_names[j],
                          "first_suitability": round(float(p.score[i, j]), 4), "second": None, "second_suitability": None})
        for j in sorted(b - a):
            diffs.append({"robot": p.robot_names[i], "first": None, "first_suitability": None,
                          "second": p.task_names[j], "second_suitability": round(float(p.score[i, j]), 4)})
    request = AdjudicationRequest(0, (summary(first), summary(second)), diffs, site)
    record: dict[str, Any] = {"asked": True, "candidates": [first.id, second.id], "margin": round(hyb.margin, 4)}
    try:
        answer = adjudicator(request)
    except Exception as exc:  # noqa: BLE001 - the LLM failing must not lose the plan: keep the hybrid's winner
        record["error"] = f"{type(exc).__name__}: {exc}"
        return hyb.winner, record
    if answer is None:
        record["choice"] = None
        return hyb.winner, record
    if not isinstance(answer, Adjudication) or answer.choice not in (first.id, second.id):
        raise ValueError(f"adjudicator: must return None or an Adjudication choosing {first.id} or {second.id}, got {answer!r}")
    record.update({"choice": answer.choice, "rationale": answer.rationale, "model": answer.model})
    return answer.choice, record


def decide(problem: ScheduleProblem, cs: CandidateSet, *, method: str = "hybrid", params: VotingParams = VotingParams(),
           adjudicator: Adjudicator | None = None, adjudication_margin: float = 0.05, site: str = "") -> ScheduleDecision:
    """Vote over the candidates of ``cs`` (see the module docstring)."""
    cands = cs.candidates
    ratings = ballots(problem, cands)
    tb = tiebreak(cands)
    results = run_methods(ratings, tb, params)
    hyb = hybrid(results, tb)
    adjudication = None
    if method == "optimal":
        decided_by, winner = "optimal", 0
    elif method != "hybrid":
        decided_by, winner = method, results[method].winner
    else:
        decided_by, winner = "hybrid", hyb.winner
        if adjudicator is not None and len(cands) > 1 and hyb.margin < adjudication_margin:
            winner, adjudication = _adjudicate(problem, cs, results, hyb, adjudicator, site)
            if winner != hyb.winner:
                decided_by = "adjudicator"
    runner = next((c for c in hyb.ranking if c != winner), None)
    explanation = explain(problem, cands[winner], cands[runner] if runner is not None else None, decided_by)
    return ScheduleDecision(problem, cs, results, hyb, winner, decided_by, adjudication, explanation)


def reasons(problem: ScheduleProblem, decision: ScheduleDecision) -> list[dict[str, str]]:
    """``[{robot, task, reason}]`` for every task of the chosen schedule: how its robot compares
    with the other robots that can do it, and when it starts (and what it waits for)."""
    p = problem
    c = decision.chosen
    tm = c.timing
    out = []
    for i, seq in enumerate(c.seqs):
        for j in seq:
            able = np.nonzero(p.capable[:, j])[0]
            s = float(p.score[i, j])
            rank = 1 + int((p.score[able, j] > s + 1e-12).sum())
            if len(able) == 1:
                fit = "the only robot that can do it"
            elif rank == 1:
                second = max((float(p.score[r, j]) for r in able if r != i), default=0.0)
                fit = f"the best suited of the {len(able)} robots that can do it ({s:.2f}; next {second:.2f})"
            else:
                top = int(able[np.argmax(p.score[able, j])])
                fit = (f"suitability {s:.2f}, #{rank} of the {len(able)} robots that can do it "
                       f"(best suited: {p.robot_names[top]}, {float(p.score[top, j]):.2f})")
            start, arr, rel = int(tm.start[j]), int(tm.arrival[j]), int(tm.release[j])
            if start > arr and rel >= start:
                when = f"starts at step {start}, when its dependencies end ({start - arr} steps after it arrives)"
            elif start > arr:
                when = f"starts at step {start}, when its cell is free"
            else:
                when = f"starts at step {start}, on arrival"
            out.append({"robot": p.robot_names[i], "task": p.task_names[j], "reason": f"{fit}; {when}"})
    return out


def decision_json(decision: ScheduleDecision, digits: int = 4) -> dict[str, Any]:
    """The ``votes.rounds[0]`` entry of a continuous plan: the candidate schedules, every method's
    ranking (ties as tiers), the hybrid, the winner and the explanation."""
    p = decision.problem
    cs = decision.candidates
    ids = [c.id for c in cs.candidates]
    cands = []
    for c in cs.candidates:
        cands.append({
            "id": c.id, "generators": c.generators, "total_suitability": round(c.total, digits),
            "quality": round(c.quality, digits), "min_suitability": round(c.min_score, digits),
            "travel": c.travel, "makespan": c.makespan, "mean_end": round(float(c.timing.end.mean()) if p.m else 0.0, 2),
            "wait": int(c.timing.wait.sum()), "fit_weight": c.fit,
            "pairs": [[p.robot_names[i], p.task_names[j]] for i, seq in enumerate(c.seqs) for j in seq],
        })
    h = decision.hybrid
    chosen = decision.chosen
    return {
        "round": 0,
        "robots": list(p.robot_names),
        "tasks": list(p.task_names),
        "deferred": [],
        "candidates": cands,
        "methods": {name: res.to_json(ids, digits) for name, res in decision.methods.items()},
        "hybrid": h.to_json(digits, adjudication=decision.adjudication),
        "winner": decision.winner,
        "decided_by": decision.decided_by,
        "explanation": decision.explanation,
        "pairs": [{"robot": p.robot_names[i], "task": p.task_names[j], "suitability": round(float(p.score[i, j]), digits)}
                  for i, seq in enumerate(chosen.seqs) for j in seq],
        "total_suitability": round(chosen.total, digits),
        "optimal_total_suitability": round(cs.reference_total, digits),
        "floor": round(cs.floor, digits),
        "stats": cs.stats,
    }


__all__ = ["ScheduleDecision", "ballots", "decide", "decision_json", "explain", "reasons", "tiebreak"]
