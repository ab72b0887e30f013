"""Task assignment in rounds: the entry point of HVBTA's voting stage (paper, section III.D).

``assign(scenario, matrix, options, adjudicator)`` gives each robot an ordered task list.

**Who takes part.** Robots with status ``available``; tasks with status ``pending`` or
``in_progress``. Offline robots are reported unassigned ("offline"); tasks that are
``done`` or ``cancelled`` are skipped (a ``done`` dependency counts as met).

**Feasible pairs.** A robot can do a task when its suitability is > 0 and the task's cell
is in the robot's connected part of the grid (it can get there). A task no robot can do
is reported with the reason (e.g. ``needs payload_kg ≥ 900 kg; the strongest robot has
500 kg``); a task depending on it, or on a cancelled task, is reported as blocked, and so
on transitively.

**Rounds.** In round r every robot can take at most one task. A task enters a round once
each task it depends on is ``done`` or was assigned in an earlier round. Of the tasks
entering a round that share a location cell only one stays (the highest priority, then the
first in the scenario); the others wait for a later round, because the path planner sends
every assigned robot of a round to its task's cell at once. The round's candidates
(:mod:`app.engine.allocation`) all assign the maximum number of tasks with higher
priorities first, and voting (:mod:`app.engine.voting`) picks one. A robot starts round
r + 1 at the location of its last task (travel distances are grid distances from there).
Rounds continue until no task is left (or ``max_rounds``).

**Ballots.** The voters are the round's robots and tasks. A robot rates a candidate by the
suitability of its pair, or ``idle_rating`` (0.5) if it stays idle (a robot may prefer to
stay free rather than take a poor task); a task rates it by its pair's suitability, or 0
if it is left out. The final tie-break of every method is the candidate's total
suitability, then its id (0 = the optimum).

**Decision.** ``method="hybrid"`` (default) takes the hybrid's winner; when the hybrid's
top two candidates are closer than ``adjudication_margin`` (normalised hybrid score) and
an ``adjudicator`` is given, it is asked to choose between them, and its answer (or
refusal) is recorded. ``method`` may instead name one of the six methods, or
``"optimal"`` (always the optimum: the reference matcher, no voting).

**Matcher** (the evaluation's baselines). ``assign(…, matcher=f)`` keeps every rule above
(participants, feasibility, rounds, dependencies, one task per cell, travel, reasons) but
lets ``f(problem, round_index) -> task_of`` choose each round's assignment instead of the
candidates and the vote: ``task_of[i]`` is the round's task (column of ``problem``) of the
round's robot ``i``, or −1. Each round then holds two candidates at most, the optimum
(id 0, the reference) and the matcher's (merged when equal); ``decided_by`` is the matcher's
name (``f.name``, else ``f.__name__``) and no voting method runs.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, replace
from typing import Any, Protocol

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, field_validator
from scipy.sparse.csgraph import connected_components

from .allocation import GENERATORS, Candidate, CandidateOptions, RoundProblem, generate_candidates
from .arrays import BoolArray, FloatArray, IntArray
from .capabilities import kind_of
from .mapf.grid import Grid
from .profiles import Scenario
from .suitability import SuitabilityMatrix
from .voting import (
    DEFAULT_GRADE_BANDS,
    METHODS,
    HybridResult,
    MethodResult,
    VotingParams,
    hybrid,
    run_methods,
)

DECISIONS = ("hybrid", "optimal", *METHODS)
Matcher = Callable[[RoundProblem, int], IntArray]


class AssignOptions(BaseModel):
    """Options of :func:`assign`; every field is validated (errors name the field)."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    method: str = Field("hybrid", description="hybrid, optimal, or one of the six methods")
    seed: int = Field(0, description="Seed of the perturbed candidates.")
    approval_threshold: float = Field(0.7, ge=0, le=1, description="Approval: approve ratings ≥ this.")
    budget: float = Field(100.0, gt=0, description="Cumulative: each voter's budget.")
    grade_bands: tuple[float, ...] = Field(DEFAULT_GRADE_BANDS, description="Majority Judgment grade bands.")
    idle_rating: float = Field(0.5, ge=0, le=1, description="A robot's rating of a candidate that leaves it idle.")
    quality_floor: float = Field(0.99, gt=0, le=1, description="Candidates keep ≥ this share of the optimum's total.")
    k_best: int = Field(4, ge=0, le=50, description="Next-best candidates (Murty) per round.")
    murty_max_pairs: int = Field(40, ge=0, le=10_000, description="Exact Murty up to this many pairs in the optimum.")
    perturbed: int = Field(2, ge=0, le=20, description="Perturbed candidates per round.")
    perturbation: float = Field(0.1, gt=0, le=1, description="Noise scale of the perturbed candidates.")
    generators: tuple[str, ...] = Field(GENERATORS, description="Candidate generators to use (the optimum always).")
    adjudication_margin: float = Field(0.05, ge=0, le=1, description="Ask the adjudicator below this hybrid margin.")
    max_rounds: int | None = Field(None, ge=1, description="Stop after this many rounds (None: until done).")

    @field_validator("method")
    @classmethod
    def _known_method(cls, value: str) -> str:
        if value not in DECISIONS:
            raise ValueError(f"unknown method {value!r} (expected one of {', '.join(DECISIONS)})")
        return value

    @field_validator("generators")
    @classmethod
    def _known_generators(cls, value: tuple[str, ...]) -> tuple[str, ...]:
        unknown = sorted(set(value) - set(GENERATORS))
        if unknown:
            raise ValueError(f"unknown generator {', '.join(unknown)} (expected some of {', '.join(GENERATORS)})")
        return value

    @field_validator("grade_bands")
    @classmethod
    def _bands(cls, value: tuple[float, ...]) -> tuple[float, ...]:
        VotingParams(grade_bands=value)  # raises ValueError with the rule
        return value

    def voting_params(self) -> VotingParams:
        return VotingParams(self.approval_threshold, self.budget, self.grade_bands)

    def candidate_options(self) -> CandidateOptions:
        return CandidateOptions(self.quality_floor, self.k_best, self.murty_max_pairs, self.perturbed,
                                self.perturbation, self.generators, self.seed)


# --------------------------------------------------------------------------- adjudication


@dataclass(frozen=True)
class AdjudicationRequest:
    """What the adjudicator sees: the two closest candidates and where they differ.

    ``candidates`` are two summaries (id, generators, total and minimum suitability,
    travel, hybrid score, the methods that rank it first); ``differences`` lists each
    robot whose task differs: ``{"robot", "first": task or None, "first_suitability",
    "second": …, "second_suitability"}``.
    """

    round: int
    candidates: tuple[dict[str, Any], dict[str, Any]]
    differences: list[dict[str, Any]]
    site: str = ""

    @property
    def ids(self) -> tuple[int, int]:
        return self.candidates[0]["id"], self.candidates[1]["id"]


@dataclass(frozen=True)
class Adjudication:
    """The adjudicator's preference: ``choice`` is one of the two candidate ids."""

    choice: int
    rationale: str = ""
    model: str = ""


class Adjudicator(Protocol):
    """The LLM stage's hook: prefer one of two close candidates, or return None to abstain."""

    def __call__(self, request: AdjudicationRequest) -> Adjudication | None: ...


# --------------------------------------------------------------------------- results


@dataclass
class RoundResult:
    index: int
    robots: list[int]  # scenario robot indices (rows of the round)
    tasks: list[int]  # scenario task indices (columns of the round)
    deferred: list[dict[str, str]]
    candidates: list[Candidate]
    methods: dict[str, MethodResult]
    hybrid: HybridResult
    winner: int
    decided_by: str
    adjudication: dict[str, Any] | None
    pairs: list[tuple[int, int]]  # (scenario robot index, scenario task index)
    optimal_total: float
    total: float
    stats: dict[str, float] = field(default_factory=dict)


@dataclass
class AssignmentResult:
    robots: list[str]
    tasks: list[str]
    method: str
    rounds: list[RoundResult]
    assignment: dict[str, list[str]]
    unassigned_tasks: list[dict[str, str]]
    unassigned_robots: list[dict[str, str]]
    skipped_tasks: list[dict[str, str]]
    scores: FloatArray
    stage_seconds: dict[str, float] = field(default_factory=dict)

    @property
    def pairs(self) -> list[tuple[int, int, int]]:
        """(round, robot index, task index) of every assigned pair."""
        return [(r.index, i, j) for r in self.rounds for i, j in r.pairs]

    @property
    def total_suitability(self) -> float:
        return float(sum(r.total for r in self.rounds))

    @property
    def optimal_total_suitability(self) -> float:
        """Σ over rounds of the round's optimum (given the tasks and positions of that round)."""
        return float(sum(r.optimal_total for r in self.rounds))

    def metrics(self) -> dict[str, Any]:
        opt = self.optimal_total_suitability
        return {
            "total_suitability": round(self.total_suitability, 6),
            "optimal_total_suitability": round(opt, 6),
            "quality": round(self.total_suitability / opt, 6) if opt > 0 else 1.0,
            "rounds": len(self.rounds),
            "pairs": len(self.pairs),
            "stage_seconds": {k: round(v, 4) for k, v in self.stage_seconds.items()},
        }

    def round_json(self, rnd: RoundResult, digits: int = 4) -> dict[str, Any]:
        R, T = self.robots, self.tasks
        ids = [c.id for c in rnd.candidates]
        cands = []
        for c in rnd.candidates:
            cands.append({
                "id": c.id, "generators": c.generators, "total_suitability": round(c.total, digits),
                "quality": round(c.quality, digits), "min_suitability": round(c.min_score, digits),
                "travel": c.travel,
                "pairs": [[R[rnd.robots[i]], T[rnd.tasks[j]]] for i, j in c.pairs()],
            })
        h = rnd.hybrid
        return {
            "round": rnd.index,
            "robots": [R[i] for i in rnd.robots],
            "tasks": [T[j] for j in rnd.tasks],
            "deferred": rnd.deferred,
            "candidates": cands,
            "methods": {name: res.to_json(ids, digits) for name, res in rnd.methods.items()},
            "hybrid": h.to_json(digits, adjudication=rnd.adjudication),
            "winner": rnd.winner,
            "decided_by": rnd.decided_by,
            "pairs": [{"robot": R[i], "task": T[j], "suitability": round(float(self.scores[i, j]), digits)}
                      for i, j in rnd.pairs],
            "total_suitability": round(rnd.total, digits),
            "optimal_total_suitability": round(rnd.optimal_total, digits),
        }

    def to_json(self) -> dict[str, Any]:
        """The plan result's ``votes``, ``assignment``, ``unassigned_tasks``, ``unassigned_robots``
        (plus ``skipped_tasks`` and ``metrics``). ``votes.rounds`` holds every round; the
        top-level ``methods``/``candidates``/``hybrid``/``winner`` repeat round 0's (the
        single-round shape)."""
        rounds = [self.round_json(r) for r in self.rounds]
        votes: dict[str, Any] = {"method": self.method, "rounds": rounds}
        if rounds:
            votes.update({k: rounds[0][k] for k in ("candidates", "methods", "hybrid", "winner")})
        return {
            "votes": votes,
            "assignment": self.assignment,
            "unassigned_tasks": self.unassigned_tasks,
            "unassigned_robots": self.unassigned_robots,
            "skipped_tasks": self.skipped_tasks,
            "metrics": self.metrics(),
        }


# --------------------------------------------------------------------------- ballots


def ballots(candidates: Sequence[Candidate], scores: FloatArray, idle_rating: float) -> FloatArray:
    """Ratings (robots + tasks, candidates) of one round (see the module docstring)."""
    n, m = scores.shape
    out = np.zeros((n + m, len(candidates)))
    for c, cand in enumerate(candidates):
        rows = np.nonzero(cand.task_of >= 0)[0]
        cols = cand.task_of[rows]
        pair = scores[rows, cols]
        robot = np.full(n, idle_rating)
        robot[rows] = pair
        task = np.zeros(m)
        task[cols] = pair
        out[:n, c] = robot
        out[n:, c] = task
    return out


# --------------------------------------------------------------------------- participants


@dataclass
class Participants:
    """Who takes part in a plan and which pairs are feasible (the rules of the module docstring).

    ``active``: the available robots (scenario indices; ``rows`` the same as an array);
    ``open_tasks``: the pending and in-progress tasks; ``feasible[k, j]``: robot ``active[k]``
    can do task j (suitability > 0) and reach its cell; ``unassigned``: task → why it cannot be
    assigned (nobody can do or reach it, or it depends on such a task or a cancelled one,
    transitively); ``skipped``: the done and cancelled tasks. Shared by the rounds and the
    continuous schedule, so both apply the same rules and give the same reasons.
    """

    scenario: Scenario
    matrix: SuitabilityMatrix
    names: list[str]
    index_of: dict[str, int]
    active: list[int]
    rows: IntArray
    open_tasks: list[int]
    feasible: BoolArray
    unassigned: dict[int, str]
    skipped: list[dict[str, str]]

    @property
    def assignable(self) -> list[int]:
        """The open tasks that can be assigned, in scenario order."""
        return [j for j in self.open_tasks if j not in self.unassigned]

    def unassigned_tasks(self) -> list[dict[str, str]]:
        return [{"task": self.names[j], "reason": self.unassigned[j]} for j in self.open_tasks if j in self.unassigned]

    def unassigned_robots(self, plan: dict[int, list[int]], taken: set[int]) -> list[dict[str, str]]:
        """``[{robot, reason}]`` for the offline robots and the available ones without a task in
        ``plan`` (robot index → task indices); ``taken``: the tasks that went to some robot."""
        out = []
        row_of = {i: k for k, i in enumerate(self.active)}
        for i, robot in enumerate(self.scenario.robots):
            if robot.status != "available":
                out.append({"robot": robot.name, "reason": "offline"})
            elif not plan.get(i):
                out.append({"robot": robot.name, "reason": _robot_reason(
                    self.scenario, self.matrix, i, self.open_tasks, self.feasible[row_of[i]], taken)})
        return out


def participants(scenario: Scenario, matrix: SuitabilityMatrix, grid: Grid) -> Participants:
    """The participants and feasible pairs of ``scenario`` on ``grid`` (see :class:`Participants`).
    O(robots · tasks) plus one connected-components pass over the grid."""
    robots, tasks = scenario.robots, scenario.tasks
    names = [t.name for t in tasks]
    index_of = {name: j for j, name in enumerate(names)}
    active = [i for i, r in enumerate(robots) if r.status == "available"]
    skipped = [{"task": t.name, "status": t.status} for t in tasks if t.status in ("done", "cancelled")]
    open_tasks = [j for j, t in enumerate(tasks) if t.status in ("pending", "in_progress")]

    _, label = connected_components(grid.graph(), directed=False)
    robot_part = np.array([label[grid.cell_id(robots[i].start)] for i in active], dtype=np.int64)
    task_part = np.array([label[grid.cell_id(t.location)] for t in tasks], dtype=np.int64)
    A = np.array(active, dtype=np.int64)
    feasible = matrix.feasible[A] & (robot_part[:, None] == task_part[None, :]) if len(A) else np.zeros((0, len(tasks)), bool)

    unassigned: dict[int, str] = {}
    for j in open_tasks:
        if not feasible[:, j].any():
            unassigned[j] = task_reason(scenario, matrix, j, active)
    changed = True  # blocked, transitively
    while changed:
        changed = False
        for j in open_tasks:
            if j in unassigned:
                continue
            for dep in tasks[j].depends_on:
                k = index_of[dep]
                if tasks[k].status == "cancelled":
                    unassigned[j] = f"blocked: depends on '{dep}', which is cancelled"
                elif k in unassigned:
                    unassigned[j] = f"blocked: depends on '{dep}', which cannot be assigned"
                else:
                    continue
                changed = True
                break
    return Participants(scenario, matrix, names, index_of, active, A, open_tasks, feasible, unassigned, skipped)


# --------------------------------------------------------------------------- assign


def assign(scenario: Scenario, matrix: SuitabilityMatrix, options: AssignOptions | None = None,
           adjudicator: Adjudicator | None = None, *, grid: Grid | None = None,
           matcher: Matcher | None = None) -> AssignmentResult:
    """Assign the scenario's tasks to its robots in rounds (see the module docstring).

    ``matrix`` must be the scenario's (same robot and task names, in order). ``grid`` is
    the grid robots move on, for reachability and travel (default: the site's); the plan
    pipeline passes one with offline robots' cells blocked. ``matcher`` replaces the
    candidates and the vote of every round (see *Matcher* above; ``options.method`` and
    ``adjudicator`` are then unused). Deterministic for the same input and
    ``options.seed`` (and a deterministic matcher); raises ValueError if the matrix or the
    grid does not fit, or a matcher's answer is not a matching of feasible pairs.
    """
    options = options or AssignOptions()
    if matcher is not None and not callable(matcher):
        raise TypeError(f"matcher: must be callable, got {type(matcher).__name__}")
    matcher_name = (getattr(matcher, "name", None) or getattr(matcher, "__name__", "matcher")) if matcher else None
    robots, tasks = scenario.robots, scenario.tasks
    if matrix.robots != [r.name for r in robots] or matrix.tasks != [t.name for t in tasks]:
        raise ValueError("matrix: its robots and tasks are not the scenario's (names and order must match)")
    if grid is None:
        grid = Grid.from_site(scenario.site)
    elif (grid.width, grid.height) != (scenario.site.width, scenario.site.height):
        raise ValueError(f"grid: {grid.width}×{grid.height} is not the site's {scenario.site.width}×{scenario.site.height}")
    else:
        for robot in robots:
            if robot.status == "available" and grid.blocked[grid.cell_id(robot.start)]:
                raise ValueError(f"grid: the start {list(robot.start)} of available robot '{robot.name}' is blocked")
    t_start = time.perf_counter()
    seconds = {"candidates": 0.0, "voting": 0.0, "travel": 0.0}
    part = participants(scenario, matrix, grid)
    names, index_of, active, skipped = part.names, part.index_of, part.active, part.skipped
    open_tasks, feasible, unassigned, A = part.open_tasks, part.feasible, part.unassigned, part.rows

    remaining = [j for j in open_tasks if j not in unassigned]
    round_of: dict[int, int] = {}
    position = {i: tuple(robots[i].start) for i in active}
    load = np.zeros(len(active))
    group_names = sorted({robots[i].type for i in active})
    group = np.array([group_names.index(robots[i].type) for i in active], dtype=np.int64)
    rounds: list[RoundResult] = []
    plan: dict[int, list[int]] = {i: [] for i in active}
    params = options.voting_params()
    cand_options = options.candidate_options()

    while remaining and len(active):
        r = len(rounds)
        if options.max_rounds is not None and r >= options.max_rounds:
            for j in remaining:
                unassigned[j] = f"not reached within max_rounds = {options.max_rounds}"
            break
        eligible = [j for j in remaining if all(
            tasks[index_of[d]].status == "done" or round_of.get(index_of[d], r) < r for d in tasks[j].depends_on)]
        pool, deferred = _one_per_location(tasks, eligible)
        if not pool:  # cannot happen: dependencies are acyclic and unassignable ones were removed
            for j in remaining:
                unassigned[j] = "no progress possible (dependencies never met)"
            break
        cols = np.array(pool, dtype=np.int64)
        t0 = time.perf_counter()
        robot_cells, task_cells = [position[i] for i in active], [tasks[j].location for j in pool]
        if len(set(task_cells)) < len(set(robot_cells)):  # one search per distinct source: search from the fewer
            travel = grid.pairwise_distances(task_cells, robot_cells).T
        else:
            travel = grid.pairwise_distances(robot_cells, task_cells)
        seconds["travel"] += time.perf_counter() - t0
        problem = RoundProblem(
            scores=matrix.scores[np.ix_(A, cols)], feasible=feasible[:, cols],
            priority=np.array([tasks[j].priority for j in pool], dtype=np.float64),
            travel=travel, robot_group=group, robot_load=load.copy(),
        )
        t0 = time.perf_counter()
        if matcher is None:
            candidates, stats = generate_candidates(problem, cand_options, round_index=r)
            t1 = time.perf_counter()
            totals = np.array([c.total for c in candidates])
            ratings = ballots(candidates, problem.scores * problem.feasible, options.idle_rating)
            results = run_methods(ratings, totals, params)
            hyb = hybrid(results, totals)
            decided_by, winner, adjudication = _decide(options, results, hyb, candidates, adjudicator, r, scenario, A,
                                                       cols, problem)
        else:
            task_of = matcher(problem, r)
            candidates, stats = generate_candidates(problem, replace(cand_options, generators=("optimal",)),
                                                    round_index=r, extra=[(str(matcher_name), task_of)])
            t1 = time.perf_counter()
            key = np.asarray(task_of, dtype=np.int64).tobytes()
            decided_by, winner, adjudication = str(matcher_name), next(c.id for c in candidates if c.key == key), None
            results, hyb = {}, _no_vote(len(candidates), winner)
        seconds["candidates"] += t1 - t0
        seconds["voting"] += time.perf_counter() - t1
        chosen = candidates[winner]
        pairs = [(int(A[i]), int(cols[j])) for i, j in chosen.pairs()]
        for i_local, j_local in chosen.pairs():
            i, j = int(A[i_local]), int(cols[j_local])
            plan[i].append(j)
            round_of[j] = r
            position[i] = tuple(tasks[j].location)
            load[i_local] += tasks[j].duration
        assigned = {j for _, j in pairs}
        remaining = [j for j in remaining if j not in assigned]
        rounds.append(RoundResult(
            index=r, robots=[int(i) for i in A], tasks=pool, deferred=deferred, candidates=candidates,
            methods=results, hybrid=hyb, winner=winner, decided_by=decided_by, adjudication=adjudication,
            pairs=pairs, optimal_total=candidates[0].total, total=chosen.total, stats=stats,
        ))
        if not pairs:  # cannot happen: every remaining eligible task has a feasible robot
            for j in remaining:
                unassigned[j] = "no progress possible"
            break
    for j in remaining:
        unassigned.setdefault(j, "no robot is available" if not len(active) else "not assigned")

    assignment = {robots[i].name: [names[j] for j in plan[i]] for i in active if plan[i]}
    unassigned_tasks = part.unassigned_tasks()
    unassigned_robots = part.unassigned_robots(plan, set(round_of))
    seconds["assign"] = time.perf_counter() - t_start
    return AssignmentResult(
        robots=[r.name for r in robots], tasks=names, method=matcher_name or options.method, rounds=rounds,
        assignment=assignment, unassigned_tasks=unassigned_tasks, unassigned_robots=unassigned_robots,
        skipped_tasks=skipped, scores=matrix.scores, stage_seconds=seconds,
    )


def _no_vote(count: int, winner: int) -> HybridResult:
    """The hybrid section of a matcher's round: no method voted; the matcher's choice first."""
    ranking = (winner, *[c for c in range(count) if c != winner])
    return HybridResult(np.zeros(count), np.zeros(count), ranking, 0.0, 1.0, 0.0)


def _one_per_location(tasks: Sequence[Any], eligible: list[int]) -> tuple[list[int], list[dict[str, str]]]:
    """Keep one task per location cell: the highest priority, then the first in the scenario."""
    keep: dict[tuple[int, int], int] = {}
    for j in sorted(eligible, key=lambda j: (-tasks[j].priority, j)):
        keep.setdefault(tuple(tasks[j].location), j)
    pool = sorted(keep.values())
    deferred = []
    for j in eligible:
        k = keep[tuple(tasks[j].location)]
        if k != j:
            deferred.append({"task": tasks[j].name,
                             "reason": f"shares location {list(tasks[j].location)} with '{tasks[k].name}' in this round"})
    return pool, deferred


def _decide(options: AssignOptions, results: dict[str, MethodResult], hyb: HybridResult, candidates: list[Candidate],
            adjudicator: Adjudicator | None, r: int, scenario: Scenario, A: IntArray, cols: IntArray,
            problem: RoundProblem) -> tuple[str, int, dict[str, Any] | None]:
    if options.method == "optimal":
        return "optimal", 0, None
    if options.method != "hybrid":
        return options.method, results[options.method].winner, None
    winner = hyb.winner
    if adjudicator is None or len(candidates) < 2 or hyb.margin >= options.adjudication_margin:
        return "hybrid", winner, None
    first, second = candidates[hyb.ranking[0]], candidates[hyb.ranking[1]]
    request = _request(r, first, second, results, hyb, scenario, A, cols, problem)
    record: dict[str, Any] = {"asked": True, "candidates": [first.id, second.id], "margin": round(hyb.margin, 4)}
    try:
        answer = adjudicator(request)
    except Exception as exc:  # the LLM stage failing must not lose the plan: keep the hybrid's winner
        record["error"] = f"{type(exc).__name__}: {exc}"
        return "hybrid", winner, record
    if answer is None:
        record["choice"] = None
        return "hybrid", winner, record
    if not isinstance(answer, Adjudication) or answer.choice not in (first.id, second.id):
        raise ValueError(f"adjudicator: must return None or an Adjudication choosing {first.id} or {second.id}, got {answer!r}")
    record.update({"choice": answer.choice, "rationale": answer.rationale, "model": answer.model})
    return ("adjudicator" if answer.choice != winner else "hybrid"), answer.choice, record


def _request(r: int, first: Candidate, second: Candidate, results: dict[str, MethodResult], hyb: HybridResult,
             scenario: Scenario, A: IntArray, cols: IntArray, problem: RoundProblem) -> AdjudicationRequest:
    robots, tasks = scenario.robots, scenario.tasks

    def summary(c: Candidate) -> dict[str, Any]:
        return {"id": c.id, "generators": list(c.generators), "total_suitability": round(c.total, 4),
                "min_suitability": round(c.min_score, 4), "travel": c.travel,
                "hybrid_score": round(float(hyb.normalized[c.id]), 4),
                "first_in": [name for name, res in results.items() if res.winner == c.id]}

    diffs = []
    for i in np.nonzero(first.task_of != second.task_of)[0]:
        a, b = int(first.task_of[i]), int(second.task_of[i])
        diffs.append({
            "robot": robots[int(A[i])].name,
            "first": tasks[int(cols[a])].name if a >= 0 else None,
            "first_suitability": round(float(problem.scores[i, a]), 4) if a >= 0 else None,
            "second": tasks[int(cols[b])].name if b >= 0 else None,
            "second_suitability": round(float(problem.scores[i, b]), 4) if b >= 0 else None,
        })
    return AdjudicationRequest(r, (summary(first), summary(second)), diffs, scenario.site.description)


# --------------------------------------------------------------------------- reasons


def closest(matrix: SuitabilityMatrix, rows: Sequence[int] | IntArray, cols: Sequence[int] | IntArray) -> list[tuple[int, int]]:
    """The cells of ``rows`` × ``cols`` from the closest to passing: fewest failed hard requirements
    first, then the smallest normalised shortfall (:meth:`SuitabilityMatrix.shortfall`: how far the
    failed ones miss, by their kinds' margins), then the order of ``rows``, then of ``cols``."""
    r = np.asarray(rows, dtype=np.int64)
    c = np.asarray(cols, dtype=np.int64)
    fails = matrix.hard_failures[np.ix_(r, c)].ravel()
    short = matrix.shortfall(r, c).ravel()
    order = np.lexsort((np.arange(len(fails)), short, fails))
    return [(int(r[k // len(c)]), int(c[k % len(c)])) for k in order]


def task_reason(scenario: Scenario, matrix: SuitabilityMatrix, j: int, active: Sequence[int]) -> str:
    """Why no available robot can do task ``j``: no robot available; none that could reaches it;
    each hard requirement no robot meets, with what the best robot has; else the three
    :func:`closest` robots and what each fails. Offline robots that could do it are named."""
    robots = scenario.robots
    task = scenario.tasks[j]
    offline = [r.name for i, r in enumerate(robots) if r.status != "available" and matrix.feasible[i, j]]
    suffix = f" (offline robots that could: {', '.join(offline)})" if offline else ""
    rows = np.array(active, dtype=np.int64)
    if not len(rows):
        return "no robot is available" + suffix
    if matrix.feasible[rows, j].any():
        able = [robots[i].name for i in rows if matrix.feasible[i, j]]
        return f"no robot that can do it can reach its location {list(task.location)} (can do it: {', '.join(able[:5])})" + suffix
    if matrix.scenario is None:
        return "no robot can do it (all scores are 0)" + suffix
    passes = matrix.requirement_passes(j, rows)
    lone = []
    for name, ok in passes.items():
        req = scenario.requirements[j][name]
        if req.hard and not ok.any():
            kind = kind_of(req)
            values = [scenario.capabilities[i].get(name) for i in rows]
            lone.append(f"needs {name} {kind.describe(req)}; {kind.best(req, values)}")
    if lone:
        return "; ".join(lone) + suffix
    nearest = [i for i, _ in closest(matrix, rows, [j])[:3]]
    texts = [f"'{robots[i].name}' {_why_not(matrix.cell(i, j))}" for i in nearest]
    return "no robot meets all its hard requirements: " + "; ".join(texts) + suffix


def _why_not(cell: dict[str, Any]) -> str:
    """Why an infeasible cell is infeasible: its failed hard requirements, or the LLM's verdict."""
    failed = [r["text"] for r in cell.get("requirements", []) if r["hard"] and not r["passed"]]
    if failed:
        return "fails " + "; ".join(failed)
    if cell.get("source") == "llm":
        return f"was judged unsuitable by the LLM ({cell.get('rationale') or 'no rationale'})"
    return "scores 0"


def _robot_reason(scenario: Scenario, matrix: SuitabilityMatrix, i: int, open_tasks: list[int], feasible_row: BoolArray,
                  taken: set[int] | dict[int, int]) -> str:
    """Why available robot ``i`` got no task: none open; it cannot reach any it could do; it meets no
    task's requirements (naming the :func:`closest` task and what it fails there); or every task it
    can do went to another robot (``taken``: the tasks given to some robot)."""
    tasks = scenario.tasks
    if not open_tasks:
        return "no tasks to do"
    can = [j for j in open_tasks if feasible_row[j]]
    if not can:
        if matrix.feasible[i, open_tasks].any():
            return "cannot reach any task it could do"
        if matrix.scenario is None:
            return "meets no task's requirements"
        _, j = closest(matrix, [i], open_tasks)[0]
        return f"meets no task's requirements (closest: '{tasks[j].name}': {_why_not(matrix.cell(i, j))})"
    done_by_others = [tasks[j].name for j in can if j in taken]
    if done_by_others:
        more = f" and {len(done_by_others) - 3} more" if len(done_by_others) > 3 else ""
        return f"every task it can do went to another robot ({', '.join(done_by_others[:3])}{more})"
    return "the tasks it can do were not assigned"


__all__ = [
    "AssignOptions", "Adjudication", "AdjudicationRequest", "Adjudicator", "AssignmentResult", "RoundResult",
    "Participants", "assign", "ballots", "participants", "task_reason", "DECISIONS", "Matcher",
]
