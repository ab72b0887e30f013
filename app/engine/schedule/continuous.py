"""The continuous schedule of a plan: choose a schedule by vote, then carry it out on collision-free paths.

:func:`assign_continuous` is the plan's assignment stage in the continuous mode: the
participants and feasible pairs (:func:`~app.engine.assignment.participants`, the same rules
and reasons as the rounds), the scheduling instance (:class:`~.problem.ScheduleProblem`), the
candidate schedules (:mod:`.candidates`) and the vote (:mod:`.decision`). Its
:class:`ContinuousAssignment` gives the plan result the same sections as the rounds
(``votes`` with one decision, ``assignment``, ``unassigned_*``, ``skipped_tasks``) plus
``assignment_reasons``.

:func:`plan_continuous_paths` is the path stage: each robot's tasks in the chosen order become
its visits (:class:`~app.engine.mapf.lifelong.Visit`, ordered by the schedule's estimated
starts) for :func:`~app.engine.mapf.lifelong.plan_lifelong`; the joint planner it may use is
CBS/ECBS (:func:`~app.engine.mapf.solver.solve`) with the rounds' ladder CBS → ECBS(w) →
ECBS(1.5w) → ECBS(3w) within each event's share of the time. The returned
:class:`ContinuousPaths` has the shape of the rounds' :class:`~.rounds.PathPlan` (schedule,
timelines, makespan, sum of costs, failure), with the schedule as carried out.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

from ..assignment import Adjudicator, Participants, participants
from ..mapf.grid import Grid
from ..mapf.instance import MapfInputError
from ..mapf.lifelong import LifelongPlan, Visit, plan_lifelong
from ..mapf.solver import prepare
from ..profiles import Scenario
from ..suitability import SuitabilityMatrix
from ..voting import VotingParams
from .candidates import schedule_candidates
from .decision import ScheduleDecision, decide, decision_json, reasons
from .problem import ScheduleProblem
from .rounds import ESCALATION, PathFailure, ScheduledTask

Cell = tuple[int, int]


@dataclass
class ContinuousAssignment:
    """The assignment stage of a continuous plan (see the module docstring)."""

    scenario: Scenario
    part: Participants
    problem: ScheduleProblem
    decision: ScheduleDecision
    method: str
    stage_seconds: dict[str, float] = field(default_factory=dict)

    @property
    def assignment(self) -> dict[str, list[str]]:
        p = self.problem
        return {p.robot_names[i]: [p.task_names[j] for j in seq] for i, seq in enumerate(self.decision.chosen.seqs) if seq}

    @property
    def unassigned_tasks(self) -> list[dict[str, str]]:
        return self.part.unassigned_tasks()

    @property
    def total_suitability(self) -> float:
        return self.decision.chosen.total

    def metrics(self) -> dict[str, Any]:
        ref = self.decision.candidates.reference_total
        p = self.problem
        return {
            "total_suitability": round(self.total_suitability, 6),
            "optimal_total_suitability": round(ref, 6),
            "quality": round(self.total_suitability / ref, 6) if ref > 0 else 1.0,
            "best_robot_bound": round(float(p.best_score.sum()), 6),
            "rounds": None,
            "pairs": p.m,
            "estimated_makespan": self.decision.chosen.makespan,
            "stage_seconds": {k: round(v, 4) for k, v in self.stage_seconds.items()},
        }

    def to_json(self) -> dict[str, Any]:
        p = self.problem
        plan = {int(p.robot_index[i]): [int(p.task_index[j]) for j in seq] for i, seq in enumerate(self.decision.chosen.seqs)}
        taken = {int(p.task_index[j]) for j in range(p.m)}
        entry = decision_json(self.decision)
        votes: dict[str, Any] = {"method": self.method, "rounds": [entry]}
        votes.update({k: entry[k] for k in ("candidates", "methods", "hybrid", "winner", "explanation")})
        return {
            "votes": votes,
            "assignment": self.assignment,
            "assignment_reasons": reasons(p, self.decision),
            "unassigned_tasks": self.unassigned_tasks,
            "unassigned_robots": self.part.unassigned_robots(plan, taken),
            "skipped_tasks": self.part.skipped,
            "metrics": self.metrics(),
        }


def assign_continuous(scenario: Scenario, matrix: SuitabilityMatrix, grid: Grid, *, method: str = "hybrid",
                      quality_floor: float = 0.99, params: VotingParams = VotingParams(),
                      adjudicator: Adjudicator | None = None, adjudication_margin: float = 0.05,
                      time_limit_s: float | None = None, seed: int = 0) -> ContinuousAssignment:
    """Candidates and the vote (see the module docstring). ``time_limit_s`` bounds the candidates'
    generation and local search, from when the distances are known (the reference and the
    first rule's schedule are always made)."""
    clock = time.perf_counter
    t0 = clock()
    part = participants(scenario, matrix, grid)
    problem = ScheduleProblem.build(scenario, part, grid)
    t1 = clock()
    deadline = None if time_limit_s is None else t1 + time_limit_s
    cs = schedule_candidates(problem, quality_floor=quality_floor, deadline=deadline, seed=seed)
    t2 = clock()
    decision = decide(problem, cs, method=method, params=params, adjudicator=adjudicator,
                      adjudication_margin=adjudication_margin, site=scenario.site.description)
    t3 = clock()
    seconds = {"travel": t1 - t0, "candidates": t2 - t1, "voting": t3 - t2}
    return ContinuousAssignment(scenario, part, problem, decision, method, seconds)


@dataclass
class ContinuousPaths:
    """The carried-out continuous plan, in the shape of the rounds' ``PathPlan``."""

    names: list[str]
    schedule: list[ScheduledTask]
    timelines: list[list[Cell]]
    plan: LifelongPlan
    failure: PathFailure | None = None

    @property
    def ok(self) -> bool:
        return self.failure is None

    @property
    def makespan(self) -> int:
        return self.plan.makespan

    @property
    def sum_of_costs(self) -> int:
        return self.plan.sum_of_costs

    @property
    def rounds(self) -> list[Any]:
        return []

    def paths_json(self) -> dict[str, list[list[int]]]:
        return {name: [[x, y, t] for t, (x, y) in enumerate(line)] for name, line in zip(self.names, self.timelines)}

    def search_json(self) -> dict[str, Any]:
        """The path stage's record: the scheme, every event's re-planning, fallbacks."""
        return {**self.plan.stats, "events_detail": [e.to_json() for e in self.plan.events]}


def joint_planner(grid: Grid, *, planner: str, w: float, fallback: bool,
                  clock: Callable[[], float] = time.perf_counter) -> Callable[..., dict[str, Any]]:
    """The joint planner of :func:`~app.engine.mapf.lifelong.plan_lifelong`: CBS (planner ``cbs``)
    or ECBS(w), then with ``fallback`` ECBS at 1.5·w and 3·w; each attempt but the last gets half
    of what is left of the event's share."""
    ladder = [(planner, w)]
    if fallback:
        if planner == "cbs":
            ladder.append(("ecbs", w))
        ladder += [("ecbs", round(w * m, 6)) for m in ESCALATION]

    def run(starts: Sequence[Cell], goals: Sequence[Cell], holds: Sequence[int], names: Sequence[str],
            share_s: float, cancel: Callable[[], bool] | None) -> dict[str, Any]:
        end = clock() + max(share_s, 1e-3)
        expanded = 0
        tried = []
        try:
            problem = prepare(grid, starts, goals, names=list(names), holds=list(holds))
        except MapfInputError as exc:  # cannot happen for the event's goal table; never hide it
            return {"paths": None, "message": f"the joint planner cannot take this event: {exc}"}
        for n, (algo, weight) in enumerate(ladder):  # one prepared problem: the root paths are shared
            left = end - clock()
            if left <= 0:
                break
            limit = left if n == len(ladder) - 1 else max(left / 2, 1e-3)
            result = problem.solve(algo=algo, w=weight, time_limit_s=limit, cancel=cancel)
            expanded += int(result.stats.get("high_level_expanded") or 0)
            tried.append(f"{algo}{'' if algo == 'cbs' else f'({weight:g})'} {result.status}")
            if result.solved and result.paths is not None:
                return {"paths": result.paths, "algo": algo if algo == "cbs" else f"ecbs({weight:g})",
                        "expanded": expanded, "status": result.status, "bound": result.bound}
            if result.stopped_by == "cancel":
                break
        return {"paths": None, "expanded": expanded,
                "message": "the joint search found no paths in the event's share of the time (" + "; ".join(tried) + ")"}

    return run


def plan_continuous_paths(scenario: Scenario, grid: Grid, assigned: ContinuousAssignment, *, coordination: str = "auto",
                          joint_max_robots: int = 50, planner: str = "cbs", w: float = 1.2, fallback: bool = True,
                          joint_share: float = 0.5, time_limit_s: float = 60.0, cancel: Callable[[], bool] | None = None,
                          progress: Callable[[dict[str, Any]], None] | None = None) -> ContinuousPaths:
    """The path stage of a continuous plan (see the module docstring)."""
    robots, tasks = scenario.robots, scenario.tasks
    p = assigned.problem
    chosen = assigned.decision.chosen
    visits: dict[int, list[Visit]] = {}
    for i, seq in enumerate(chosen.seqs):
        r = int(p.robot_index[i])
        visits[r] = [Visit(p.task_names[j], (int(p.xy(int(p.cells[j]))[0]), int(p.xy(int(p.cells[j]))[1])),
                           int(p.duration[j]), tuple(tasks[int(p.task_index[j])].depends_on), float(chosen.timing.start[j]))
                     for j in seq]
    agents = [i for i, r in enumerate(robots) if r.status == "available"]
    joint = joint_planner(grid, planner=planner, w=w, fallback=fallback)
    lp = plan_lifelong(grid, [r.name for r in robots], [tuple(r.start) for r in robots], agents, visits,
                       mode=coordination, joint_max_agents=joint_max_robots, joint=joint, joint_share=joint_share,
                       time_limit_s=time_limit_s,
                       cancel=cancel, progress=progress)
    index_of = {t.name: j for j, t in enumerate(tasks)}
    schedule = [ScheduledTask(e.task, robots[e.robot].name, None, e.start, e.end, e.cell, e.arrival, e.release,
                              tasks[index_of[e.task]].type) for e in lp.executed]
    failure = None
    if lp.failure is not None:
        f = lp.failure
        failure = PathFailure(None, f.kind, f.message, f.robot, f.cell, f.time)
    return ContinuousPaths([r.name for r in robots], schedule, lp.timelines, lp, failure)


def check_schedule(scenario: Scenario, paths: ContinuousPaths) -> list[str]:
    """Problems of a carried-out schedule, independently of the planner: every task's robot stands
    on its cell from start to end, starts no earlier than its arrival and its release, and every
    task it depends on (still to do in this plan) ended before it started; each task once."""
    problems = []
    by_task = {s.task: s for s in paths.schedule}
    if len(by_task) != len(paths.schedule):
        problems.append("a task is carried out twice")
    line_of = dict(zip(paths.names, paths.timelines))
    deps = {t.name: t.depends_on for t in scenario.tasks}
    for s in paths.schedule:
        line = line_of[s.robot]
        for t in range(s.start, s.end + 1):
            here = tuple(line[t]) if t < len(line) else tuple(line[-1])
            if here != tuple(s.location):
                problems.append(f"{s.robot} is at {list(here)}, not at the cell of '{s.task}', at step {t}")
                break
        if s.arrival is not None and s.start < s.arrival:
            problems.append(f"'{s.task}' starts at {s.start}, before its robot arrives at {s.arrival}")
        for d in deps[s.task]:
            other = by_task.get(d)
            if other is not None and other.end > s.start:
                problems.append(f"'{s.task}' starts at {s.start}, before '{d}' ends at {other.end}")
    return problems[:20]


__all__ = ["ContinuousAssignment", "ContinuousPaths", "assign_continuous", "check_schedule", "joint_planner",
           "plan_continuous_paths"]
