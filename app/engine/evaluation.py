"""Metrics of an assignment, and the comparison methods of the evaluation (``hvbta bench eval``).

Every method runs through the same pipeline (:func:`~app.engine.pipeline.run_plan`): the
same suitability matrix, the same **round rules** of :func:`~app.engine.assignment.assign`
(a robot takes at most one task per round, a task enters a round once its dependencies
were assigned earlier, one task per cell per round) and the same path stage (one CBS
instance per round), so sum of costs and makespan are comparable. Only the choice of each
round's assignment differs:

============================  ==========================================================
``hybrid``                    the engine: strong candidates, six methods, hybrid Borda
``borda`` … ``range``         the engine's candidates, one voting method decides
``priority-optimal``          the engine's reference (``method="optimal"``): one JV
                              solve on the priority-tier weights (most tasks, higher
                              priority first, then total suitability); the hybrid's
                              candidate 0
``optimal``                   Jonker–Volgenant (``linear_sum_assignment``) maximising the
                              round's total suitability, nothing else
``greedy``, ``auction``       :mod:`app.engine.baselines` on the round's scores
``random-voting``             the original authors' scheme: hybrid vote over 20 random
                              complete assignments (:mod:`app.engine.random_voting`)
============================  ==========================================================

**Two quality measures.** Rounds depend on earlier choices (a task waits for its
dependencies or for a robot), so each method faces its own sequence of round problems.

* **Whole-run quality** (the headline): the run's total suitability (``total_suitability``,
  each task counted once, in the round it was assigned) against a reference that is the
  **same for every method** of a scenario: ``best_robot_bound = Σ_tasks max_robots s`` (each
  task done by its best robot: an upper bound for any method that assigns each task once,
  rounds or not; ``ratio_to_best_robot_bound``), and the best whole-run total of any compared
  method on that scenario (:func:`ratio_to_best_total`, computed by the caller over its
  methods; ``ratio_to_best_total``). Read it beside ``rounds``, ``unassigned_tasks`` and the
  makespan: a method can reach the same total by deferring tasks over more rounds.
* **Per-round ratio** (``per_round_ratio``): the quality of each round's decision *given that
  round's problem*. The reference of a round is the **JV optimum of that same round problem**
  (the largest total suitability of any assignment of the round's tasks to the round's robots,
  feasible pairs only, from where the robots stand); ``per_round_ratio = Σ_r total_r /
  Σ_r optimum_r`` over the method's own rounds, ≤ 1 for every method and exactly 1 for
  ``optimal``. It is **not** a whole-run measure: a task left for a later round is counted
  again in every later round's optimum, so a method with more rounds scores lower even when
  its whole-run total is as good (``sum_round_optima`` can exceed ``best_robot_bound``).

**Load balance** over the available robots, idle ones included: ``max_tasks`` per robot
and the Gini coefficient of tasks per robot (:func:`gini`).

Pure engine code (numpy, scipy); no plotting, no I/O.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from scipy.sparse.csgraph import connected_components

from .allocation import RoundProblem, max_weight_matching
from .archetypes import TASK_TYPES, meets_fixed
from .arrays import FloatArray, IntArray
from .assignment import Adjudicator, AssignmentResult, Matcher
from .baselines import auction, greedy
from .pipeline import LLMStage, PlanOptions, PlanResult, path_grid, run_plan
from .profiles import Scenario
from .random_voting import vote_over_random_candidates
from .suitability import SuitabilityMatrix
from .voting import METHODS as VOTING_METHODS

ENGINE_METHODS = ("hybrid", *VOTING_METHODS, "priority-optimal")
BASELINES = ("optimal", "greedy", "auction", "random-voting")
METHODS = (*ENGINE_METHODS, *BASELINES)
RANDOM_CANDIDATES = 20
RANDOM_REDRAWS = 10


# --------------------------------------------------------------------------- metrics


def gini(values: Sequence[float] | FloatArray) -> float:
    """Gini coefficient ``Σ_i Σ_j |x_i − x_j| / (2 n² mean)`` of values ≥ 0.

    0 for equal values (and for no values or all zeros); (n − 1) / n when one holds
    everything. O(n log n) via the sorted form ``Σ_i (2i − n − 1) x_(i) / (n Σ x)``.

    >>> gini([2, 2, 2]), gini([0, 0, 3])
    (0.0, 0.6666666666666666)
    """
    x = np.sort(np.asarray(values, dtype=np.float64).reshape(-1))
    if x.size and (not np.isfinite(x).all() or x[0] < 0):
        raise ValueError("values: must be finite and ≥ 0")
    n, total = x.size, float(x.sum()) if x.size else 0.0
    if n == 0 or total == 0:
        return 0.0
    i = np.arange(1, n + 1)
    return float(((2 * i - n - 1) * x).sum() / (n * total))


def tasks_per_robot(result: AssignmentResult, available: Sequence[str]) -> list[int]:
    """Tasks assigned to each robot of ``available`` (in that order; idle robots 0)."""
    return [len(result.assignment.get(name, [])) for name in available]


def round_optima(scenario: Scenario, matrix: SuitabilityMatrix, result: AssignmentResult) -> list[float]:
    """Per round of ``result``: the largest total suitability of any assignment of that round's
    tasks to its robots, feasible pairs only (score > 0 and the cell reachable on the plan's
    grid, as in :func:`~app.engine.assignment.assign`) — one JV solve per round."""
    grid = path_grid(scenario)
    _, label = connected_components(grid.graph(), directed=False)
    robot_part = np.array([label[grid.cell_id(r.start)] for r in scenario.robots], dtype=np.int64)
    task_part = np.array([label[grid.cell_id(t.location)] for t in scenario.tasks], dtype=np.int64)
    out = []
    for rnd in result.rounds:
        rows, cols = np.array(rnd.robots, dtype=np.int64), np.array(rnd.tasks, dtype=np.int64)
        ok = (robot_part[rows][:, None] == task_part[cols][None, :]) & (matrix.scores[np.ix_(rows, cols)] > 0)
        S = np.where(ok, matrix.scores[np.ix_(rows, cols)], 0.0)
        task_of = max_weight_matching(S)
        used = np.nonzero(task_of >= 0)[0]
        out.append(float(S[used, task_of[used]].sum()))
    return out


def assignment_metrics(scenario: Scenario, matrix: SuitabilityMatrix, result: AssignmentResult, *,
                       dropped_infeasible: int = 0) -> dict[str, Any]:
    """The evaluation's assignment metrics (see the module docstring).

    ``infeasible_pairs`` counts assigned pairs scored 0 plus ``dropped_infeasible``, the
    infeasible pairs a baseline chose and had to drop (random voting).
    """
    scores = matrix.scores
    total = float(sum(scores[i, j] for _, i, j in result.pairs))
    optima = round_optima(scenario, matrix, result)
    optimum = float(sum(optima))
    available = [r.name for r in scenario.robots if r.status == "available"]
    load = tasks_per_robot(result, available)
    best = float(scores.max(axis=0).sum()) if scores.size else 0.0
    return {
        "total_suitability": total,
        "sum_round_optima": optimum,
        "per_round_ratio": total / optimum if optimum > 0 else 1.0,
        "best_robot_bound": best,
        "ratio_to_best_robot_bound": total / best if best > 0 else 1.0,
        "infeasible_pairs": int(sum(scores[i, j] <= 0 for _, i, j in result.pairs)) + int(dropped_infeasible),
        "unassigned_tasks": len(result.unassigned_tasks),
        "pairs": len(result.pairs),
        "rounds": len(result.rounds),
        "max_tasks": max(load, default=0),
        "gini_tasks": gini(load),
    }


def ratio_to_best_total(totals: Mapping[str, float]) -> dict[str, float]:
    """Each method's whole-run total ÷ the best whole-run total among ``totals`` (one scenario,
    the same suitability matrix for all): the common reference of the whole-run comparison.
    1.0 for the best method (and for all when every total is 0).

    >>> ratio_to_best_total({"a": 2.0, "b": 1.5})
    {'a': 1.0, 'b': 0.75}
    """
    best = max(totals.values(), default=0.0)
    return {m: (t / best if best > 0 else 1.0) for m, t in totals.items()}


# --------------------------------------------------------------------------- baseline matchers


def _round_scores(problem: RoundProblem) -> FloatArray:
    return np.where(problem.feasible, problem.scores, 0.0)


def _task_of(n: int, pairs: Sequence[tuple[int, int]]) -> IntArray:
    task_of = np.full(n, -1, dtype=np.int64)
    for i, j in pairs:
        task_of[i] = j
    return task_of


def optimal_matcher(problem: RoundProblem, round_index: int) -> IntArray:
    """Jonker–Volgenant maximising the round's total suitability (feasible pairs only)."""
    return max_weight_matching(_round_scores(problem))


optimal_matcher.name = "optimal"  # type: ignore[attr-defined]


def greedy_matcher(problem: RoundProblem, round_index: int) -> IntArray:
    """:func:`app.engine.baselines.greedy` on the round's scores."""
    return _task_of(problem.shape[0], greedy(_round_scores(problem)))


greedy_matcher.name = "greedy"  # type: ignore[attr-defined]


def auction_matcher(problem: RoundProblem, round_index: int) -> IntArray:
    """:func:`app.engine.baselines.auction` (eps = 10⁻³) on the round's scores."""
    return _task_of(problem.shape[0], auction(_round_scores(problem)))


auction_matcher.name = "auction"  # type: ignore[attr-defined]


@dataclass
class RandomVotingMatcher:
    """The original authors' scheme per round: the hybrid vote over ``candidates`` random complete
    assignments (feasible or not); the winner's infeasible pairs are dropped and counted in
    ``infeasible_pairs``. A winner left with no feasible pair is redrawn (up to ``redraws`` times,
    every draw's infeasible pairs counted) — kinder than the original, which lost the round.
    Seeded by ``(seed, round, draw)``."""

    seed: int
    candidates: int = RANDOM_CANDIDATES
    redraws: int = RANDOM_REDRAWS
    infeasible_pairs: int = 0
    name: str = field(default="random-voting", init=False)

    def __call__(self, problem: RoundProblem, round_index: int) -> IntArray:
        S = _round_scores(problem)
        for draw in range(self.redraws):
            seed = int(np.random.SeedSequence([self.seed, round_index, draw]).generate_state(1)[0])
            out = vote_over_random_candidates(S, method="hybrid", candidates=self.candidates, seed=seed)
            self.infeasible_pairs += out.infeasible_pairs
            if out.pairs:
                return _task_of(problem.shape[0], [(i, j) for _, i, j in out.pairs])
        return np.full(problem.shape[0], -1, dtype=np.int64)


def method_plan(method: str, seed: int) -> tuple[dict[str, Any], Matcher | None]:
    """``(PlanOptions fields, matcher or None)`` of a comparison method; ValueError if unknown."""
    if method in ("hybrid", *VOTING_METHODS):
        return {"method": method, "seed": seed}, None
    if method == "priority-optimal":
        return {"method": "optimal", "seed": seed}, None
    matchers: dict[str, Matcher] = {
        "optimal": optimal_matcher, "greedy": greedy_matcher, "auction": auction_matcher}
    if method in matchers:
        return {"seed": seed}, matchers[method]
    if method == "random-voting":
        return {"seed": seed}, RandomVotingMatcher(seed)
    raise ValueError(f"method: unknown {method!r} (expected one of {', '.join(METHODS)})")


# --------------------------------------------------------------------------- one run


@dataclass
class MethodRun:
    """One method on one scenario: the plan and its metrics (``row``)."""

    method: str
    plan: PlanResult
    row: dict[str, Any]


def run_method(scenario: Scenario, method: str, *, seed: int = 0, path_options: dict[str, Any] | None = None,
               llm: LLMStage | None = None, adjudicator: Adjudicator | None = None) -> MethodRun:
    """Plan ``scenario`` with ``method`` (suitability → LLM stage if given → rounds → CBS paths).

    ``path_options`` are :class:`~app.engine.pipeline.PlanOptions` fields of the path stage
    (``planner``, ``w``, ``time_limit_s``…). The row holds :func:`assignment_metrics`,
    ``status``, ``sum_of_costs``, ``makespan`` (None if the paths failed) and the stage
    seconds as ``seconds_<stage>``.
    """
    fields, matcher = method_plan(method, seed)
    options = PlanOptions(**{"explain_cells": False, "schedule": "rounds", **(path_options or {}), **fields})
    plan = run_plan(scenario, options, llm=llm, adjudicator=adjudicator, matcher=matcher)
    dropped = matcher.infeasible_pairs if isinstance(matcher, RandomVotingMatcher) else 0
    row: dict[str, Any] = {"method": method, "status": plan.status}
    row.update(assignment_metrics(scenario, plan.matrix, _rounds_of(plan), dropped_infeasible=dropped))
    row["sum_of_costs"] = plan.paths.sum_of_costs if plan.succeeded else None
    row["makespan"] = plan.paths.makespan if plan.succeeded else None
    for key, value in plan.stage_seconds.items():
        row[f"seconds_{key}"] = value
    return MethodRun(method, plan, row)


def _rounds_of(plan: PlanResult) -> AssignmentResult:
    """The rounds assignment of ``plan``: what the metrics compare (a ``path_options`` of
    ``schedule="continuous"`` has no rounds to measure)."""
    if not isinstance(plan.assignment, AssignmentResult):
        raise ValueError("the evaluation measures rounds plans: path_options must not set schedule='continuous'")
    return plan.assignment


# --------------------------------------------------------------------------- the LLM stage's effect


def llm_effect(scenario: Scenario, without: PlanResult, with_llm: PlanResult) -> dict[str, Any]:
    """How the LLM stage changed a plan: the same scenario and options planned without it
    (``without``: undetermined cells keep the keyword fallback) and with it.

    ``changed_tasks``: tasks whose robot differs (or that became assigned / unassigned);
    ``free_text_changed``: the same among the tasks with only a description;
    ``free_text_capable_*``: free-text tasks given a robot that meets the fixed requirements
    of the archetype the task stands for (its ``type``; :func:`~app.engine.archetypes.meets_fixed`);
    ``adjudications`` asked and ``overturned`` (decided by the adjudicator).
    """
    def robot_of(plan: PlanResult) -> dict[str, str]:
        return {task: robot for robot, tasks in plan.assignment.assignment.items() for task in tasks}

    before, after = robot_of(without), robot_of(with_llm)
    caps = {r.name: r.capabilities for r in scenario.robots}
    free = [t for t in scenario.tasks if not t.requirements and t.description and t.type in TASK_TYPES]

    def capable(assigned: dict[str, str]) -> int:
        return sum(1 for t in free if t.name in assigned and meets_fixed(caps[assigned[t.name]], TASK_TYPES[t.type].fixed))

    names = [t.name for t in scenario.tasks]
    changed = [n for n in names if before.get(n) != after.get(n)]
    rounds = _rounds_of(with_llm).rounds
    asked = sum(1 for r in rounds if r.adjudication and r.adjudication.get("asked"))
    return {
        "tasks": len(names),
        "free_text_tasks": len(free),
        "llm_cells": int(with_llm.llm.get("llm_cells", 0)),
        "changed_tasks": len(changed),
        "changed_share": len(changed) / len(names) if names else 0.0,
        "free_text_changed": sum(1 for t in free if before.get(t.name) != after.get(t.name)),
        "free_text_capable_fallback": capable(before),
        "free_text_capable_llm": capable(after),
        "adjudications": asked,
        "overturned": sum(1 for r in rounds if r.decided_by == "adjudicator"),
    }


__all__ = [
    "BASELINES", "ENGINE_METHODS", "METHODS", "MethodRun", "RandomVotingMatcher", "assignment_metrics",
    "auction_matcher", "gini", "greedy_matcher", "llm_effect", "method_plan", "optimal_matcher", "ratio_to_best_total",
    "round_optima", "run_method", "tasks_per_robot",
]
