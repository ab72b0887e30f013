"""Paths round by round: one MAPF instance per assignment round, joined in time.

The assignment (:func:`~app.engine.assignment.assign`) gives each round a set of
``(robot, task)`` pairs, one task per robot and one robot per task cell. This module
turns them into a time-indexed plan (paper, sections III.E and IV.C):

**One MAPF instance per round.** Every moving robot is an agent. An assigned robot's
goal is its task's cell; every other robot's goal is the cell it stands on, so it may
step aside and come back. An idle robot standing on a cell that is a goal of this round
(e.g. the cell of its previous task) gets a *parking goal* instead: the nearest free
cell (exact grid distance) that is nobody's goal, ties to the smaller cell id
(``y * width + x``: the upper row, then the left); idle robots are parked in robot
order, each parking cell taken before the next is chosen. O(cells) per parked robot.

**Rounds follow each other in time.** Round r starts at ``T_r`` (``T_0 = 0``) with
every robot where round r − 1 left it. A robot's task starts at its *final* arrival at
the task cell (``T_r`` + its MAPF cost: a robot that arrives, steps aside and returns
starts when it is back) and ends ``duration`` steps later; MAPF agents stay on their
goal after their final arrival, so nobody crosses a working robot. The round ends at
``T_{r+1} = T_r + max(makespan_r, max over its tasks of arrival + duration)``: when the
last task ends and every robot is at its goal. A task enters a round only after every
task it depends on was assigned in an earlier round, so it starts after they all end.

**Time limit.** One limit for the whole path stage; each round gets what remains. With
``fallback_to_ecbs`` a round that times out is tried again with looser bounds: CBS (planner
``cbs``), then ECBS with weight ``w``, then ECBS with ``w`` × each of :data:`ESCALATION`.
The round's *part* is what remains divided by the rounds left; CBS may use
``cbs_time_share`` of it, each further attempt but the last :data:`ECBS_TIME_SHARE` of what
is left of the part, and the last attempt all the time that remains. So an early hard
round cannot starve the later ones, and a one-round plan gives CBS ``cbs_time_share`` of the
limit as before. Every attempt is recorded, and the round's ``bound`` says what the found
paths guarantee. (Why: on generated sites a round where a few robots must pass a block of
parked ones can keep ECBS(1.2)'s lower bound far below the optimum for many seconds, while
ECBS(1.8) solves it in milliseconds; a plan with a proven bound of 1.8 beats no plan.) A round without a solution stops the planning with a
:class:`PathFailure` naming the round and the planner's message (infeasible: the agent
and the cell). ``cancel()`` is polled before every round and inside the planner.

**Paths.** Per robot one cell per time step from 0 to its last move (a robot that never
moves has one entry); after its last entry a robot stays put.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..mapf.grid import Grid
from ..mapf.instance import MapfInputError
from ..mapf.result import MapfResult
from ..mapf.solver import prepare

Cell = tuple[int, int]
PLANNERS = ("cbs", "ecbs")
ESCALATION = (1.5, 3.0)  # the fallback's further ECBS weights, as multiples of w
ECBS_TIME_SHARE = 0.5  # of what remains, for an ECBS attempt that is not the round's last


@dataclass(frozen=True)
class Job:
    """One assigned pair of a round: robot index, task name, cell and duration (time steps)."""

    robot: int
    task: str
    location: Cell
    duration: int


@dataclass(frozen=True)
class ScheduledTask:
    """A task in time, as carried out on the paths: its robot ``arrival`` on the cell, its
    ``release`` (when its dependencies had all ended), ``start`` and ``end`` (``duration`` steps
    later). ``round`` is the assignment round (None in the continuous schedule); ``type`` the
    task's type."""

    task: str
    robot: str
    round: int | None
    start: int
    end: int
    location: Cell
    arrival: int | None = None
    release: int | None = None
    type: str | None = None

    def to_json(self) -> dict[str, Any]:
        return {"task": self.task, "robot": self.robot, "round": self.round, "start": self.start, "end": self.end,
                "location": list(self.location), "arrival": self.start if self.arrival is None else self.arrival,
                "release": self.release, "type": self.type}


@dataclass
class Attempt:
    """One call of the planner within a round, with the time it was given."""

    result: MapfResult
    time_limit_s: float

    def to_json(self) -> dict[str, Any]:
        r = self.result
        out: dict[str, Any] = {
            "algo": r.algo, "status": r.status, "time_limit_s": round(self.time_limit_s, 6),
            "runtime_s": round(r.runtime_s, 4),
            "nodes_expanded": r.stats.get("high_level_expanded"), "nodes_generated": r.stats.get("high_level_generated"),
            "lower_bound": r.lower_bound, "bound": None if r.bound is None else round(r.bound, 6),
            "sum_of_costs": r.sum_of_costs, "makespan": r.makespan,
            "stopped_by": r.stopped_by, "message": r.message,
        }
        if r.w is not None:
            out["w"] = r.w
        return out


@dataclass
class RoundPaths:
    """What the path planning of one round did."""

    index: int
    start: int
    agents: int
    tasks: int
    parked: list[dict[str, Any]] = field(default_factory=list)
    attempts: list[Attempt] = field(default_factory=list)
    end: int | None = None

    @property
    def result(self) -> MapfResult | None:
        return self.attempts[-1].result if self.attempts else None

    def to_json(self) -> dict[str, Any]:
        """``search`` metrics of the round: the final attempt's figures, every attempt, parked robots."""
        out: dict[str, Any] = {"round": self.index, "start": self.start, "end": self.end, "agents": self.agents,
                               "tasks": self.tasks}
        last = self.attempts[-1].to_json() if self.attempts else {}
        for key in ("algo", "status", "nodes_expanded", "nodes_generated", "lower_bound", "bound", "sum_of_costs",
                    "makespan", "runtime_s"):
            out[key] = last.get(key)
        out["fallback"] = len(self.attempts) > 1
        out["attempts"] = [a.to_json() for a in self.attempts]
        out["parked"] = self.parked
        return out


@dataclass(frozen=True)
class PathFailure:
    """Why path planning stopped: ``kind`` is ``infeasible``, ``timeout``, ``time_limit``
    (nothing left for the round), ``parking``, ``stuck`` (robots waiting for each other's cells),
    ``input`` or ``cancelled``. ``round`` names the round (rounds), ``time`` the time step
    (continuous schedule)."""

    round: int | None
    kind: str
    message: str
    robot: str | None = None
    cell: Cell | None = None
    time: int | None = None

    def to_json(self) -> dict[str, Any]:
        out = {"stage": "paths", "round": self.round, "kind": self.kind, "message": self.message,
               "robot": self.robot, "cell": None if self.cell is None else list(self.cell)}
        if self.time is not None:
            out["time"] = self.time
        return out


@dataclass
class PathPlan:
    """The joined plan: schedule, per-robot timelines, per-round records, or the failure."""

    names: list[str]
    schedule: list[ScheduledTask]
    timelines: list[list[Cell]]  # per robot (all robots, scenario order)
    rounds: list[RoundPaths]
    makespan: int
    sum_of_costs: int
    failure: PathFailure | None = None

    @property
    def ok(self) -> bool:
        return self.failure is None

    def paths_json(self) -> dict[str, list[list[int]]]:
        """``{robot: [[x, y, t], …]}``, one entry per time step up to the robot's last move."""
        return {name: [[x, y, t] for t, (x, y) in enumerate(line)] for name, line in zip(self.names, self.timelines)}


def parking_goals(grid: Grid, position: dict[int, Cell], goal: dict[int, Cell], to_park: Sequence[int]) -> dict[int, Cell | None]:
    """Parking cells for the robots ``to_park`` (see the module docstring for the rule).

    ``goal`` holds every other robot's goal (cells nobody may park on); a parked robot never
    stays on its own cell. Returns, per robot
    in ascending order, its parking cell, or None if no free cell is left in its part of the
    grid. Deterministic; one BFS per parked robot.
    """
    parking = set(to_park)
    used = np.zeros(grid.size, dtype=bool)
    for i, cell in goal.items():
        if i not in parking:
            used[grid.cell_id(cell)] = True
    out: dict[int, Cell | None] = {}
    big = np.iinfo(np.int64).max
    for i in sorted(parking):
        here = grid.cell_id(position[i])
        dist = grid.distances_from(here).astype(np.int64)
        key = np.where((dist >= 0) & ~used & ~grid.blocked, dist, big)
        key[here] = big  # it must leave: its cell is a goal of the round
        best = int(np.argmin(key))  # the first minimum: ties to the smaller cell id
        if key[best] == big:
            out[i] = None
            continue
        used[best] = True
        out[i] = grid.xy(best)
    return out


def plan_paths(
    grid: Grid,
    names: Sequence[str],
    starts: Sequence[Sequence[int]],
    agents: Sequence[int],
    rounds: Sequence[Sequence[Job]],
    *,
    planner: str = "cbs",
    w: float = 1.2,
    time_limit_s: float = 60.0,
    fallback_to_ecbs: bool = True,
    cbs_time_share: float = 0.5,
    cancel: Callable[[], bool] | None = None,
    progress: Callable[[dict[str, Any]], None] | None = None,
    clock: Callable[[], float] = time.perf_counter,
) -> PathPlan:
    """Plan the rounds one after the other (see the module docstring).

    ``names``/``starts`` cover every robot; ``agents`` are the indices of the robots that
    move (the others stand still on cells the caller blocked in ``grid``). ``rounds[r]``
    lists the jobs of round r, at most one per robot and one per cell. ``progress`` gets
    ``{"event": "round", "round", "rounds"}`` when a round starts, ``{"event": "search", …,
    "search"}`` with the planner's own reports and ``{"event": "round_end", …, "end"}`` when
    its paths are found. Never raises for a round without paths: the returned
    plan carries a :class:`PathFailure` (its schedule and timelines cover the rounds
    before it).
    """
    if planner not in PLANNERS:
        raise ValueError(f"planner: must be one of {', '.join(PLANNERS)}, not {planner!r}")
    deadline = clock() + time_limit_s
    agents = list(agents)
    position: dict[int, Cell] = {i: (int(starts[i][0]), int(starts[i][1])) for i in agents}
    timelines: list[list[Cell]] = [[(int(c[0]), int(c[1]))] for c in starts]
    schedule: list[ScheduledTask] = []
    records: list[RoundPaths] = []
    now_t, total_cost = 0, 0

    def finish(failure: PathFailure | None = None) -> PathPlan:
        schedule.sort(key=lambda s: (s.round, s.start, s.robot))
        for line in timelines:
            while len(line) > 1 and line[-1] == line[-2]:
                line.pop()
        return PathPlan(list(names), schedule, timelines, records, now_t, total_cost, failure)

    for k, jobs in enumerate(rounds):
        if cancel is not None and cancel():
            return finish(PathFailure(k, "cancelled", f"round {k}: cancelled"))
        if progress is not None:
            progress({"event": "round", "round": k, "rounds": len(rounds)})
        goal = dict(position)
        for job in jobs:
            goal[job.robot] = job.location
        busy = {job.robot for job in jobs}
        task_at = {job.location: job.task for job in jobs}
        to_park = [i for i in agents if i not in busy and position[i] in task_at]
        record = RoundPaths(k, now_t, len(agents), len(jobs))
        records.append(record)
        for i, cell in parking_goals(grid, position, goal, to_park).items():
            here = position[i]
            if cell is None:
                return finish(PathFailure(
                    k, "parking", f"round {k}: robot '{names[i]}' stands on {list(here)}, the cell of task "
                    f"'{task_at[here]}' in this round, and every free cell it can reach is another robot's goal",
                    names[i], here))
            goal[i] = cell
            record.parked.append({"robot": names[i], "from": list(here), "to": list(cell), "for": task_at[here]})

        starts_k = [position[i] for i in agents]
        goals_k = [goal[i] for i in agents]
        agent_names = [names[i] for i in agents]

        def report(info: dict[str, Any], k: int = k) -> None:
            if progress is not None:
                progress({"event": "search", "round": k, "rounds": len(rounds), "search": info})

        failure = _search_round(record, grid, starts_k, goals_k, agent_names, planner=planner, w=w, deadline=deadline,
                                rounds_left=len(rounds) - k,
                                time_limit_s=time_limit_s, fallback=fallback_to_ecbs, share=cbs_time_share,
                                cancel=cancel, report=report, clock=clock)
        if failure is not None:
            return finish(failure)
        result = record.result
        assert result is not None and result.paths is not None
        arrival: dict[int, int] = {}
        for a, i in enumerate(agents):
            seg = result.paths[a]
            timelines[i].extend(seg[1:])
            arrival[i] = len(seg) - 1
        end = now_t + (result.makespan or 0)
        for job in jobs:
            start = now_t + arrival[job.robot]
            schedule.append(ScheduledTask(job.task, names[job.robot], k, start, start + job.duration, job.location))
            end = max(end, start + job.duration)
        for i in agents:
            line = timelines[i]
            line.extend([line[-1]] * (end + 1 - len(line)))
            position[i] = goal[i]
        record.end = end
        total_cost += result.sum_of_costs or 0
        now_t = end
        if progress is not None:
            progress({"event": "round_end", "round": k, "rounds": len(rounds), "end": end})
    return finish()


def _search_round(record: RoundPaths, grid: Grid, starts: list[Cell], goals: list[Cell], names: list[str], *,
                  planner: str, w: float, deadline: float, rounds_left: int, time_limit_s: float, fallback: bool,
                  share: float,
                  cancel: Callable[[], bool] | None, report: Callable[[dict[str, Any]], None],
                  clock: Callable[[], float]) -> PathFailure | None:
    """Solve one round into ``record.attempts``; the failure, or None when solved."""
    k = record.index
    plan = [(planner, w)]
    if fallback:
        if planner == "cbs":
            plan.append(("ecbs", w))
        plan += [("ecbs", round(w * m, 6)) for m in ESCALATION]
    part_end = clock() + max(deadline - clock(), 0.0) / max(rounds_left, 1)
    problem = None
    for n, (algo, weight) in enumerate(plan):
        remaining = deadline - clock()
        if remaining <= 0:
            if n == 0:
                return PathFailure(k, "time_limit", f"round {k}: the path stage's time limit of {time_limit_s:g} s "
                                   f"was used up by the earlier rounds")
            break
        if n == len(plan) - 1:
            limit = remaining
        else:
            part = max(part_end - clock(), 0.0)
            limit = max(part * (share if n == 0 else ECBS_TIME_SHARE), 1e-3)
        try:
            if problem is None:  # built once: every attempt shares the environment, distances and root paths
                problem = prepare(grid, starts, goals, names=names)
            result = problem.solve(algo=algo, w=weight, time_limit_s=limit, cancel=cancel, progress=report)
        except MapfInputError as exc:  # cannot happen for checked rounds; never hide it
            return PathFailure(k, "input", f"round {k}: the planner rejected the round: {exc}")
        record.attempts.append(Attempt(result, limit))
        if result.solved:
            return None
        if result.stopped_by == "cancel":
            return PathFailure(k, "cancelled", f"round {k}: cancelled")
        if result.status == "infeasible":
            robot = names[result.agent] if result.agent is not None else None
            return PathFailure(k, "infeasible", f"round {k}: no collision-free paths ({algo}): {result.message}",
                               robot, result.cell)
    tried = "; ".join(f"{a.result.algo} stopped by {_limit_text(a)}, best lower bound {a.result.lower_bound}"
                      for a in record.attempts)
    return PathFailure(k, "timeout", f"round {k}: no collision-free paths within the path stage's time limit of "
                       f"{time_limit_s:g} s: {tried}")


def _limit_text(attempt: Attempt) -> str:
    if attempt.result.stopped_by == "time_limit":
        return f"its time limit of {attempt.time_limit_s:.3g} s"
    return attempt.result.stopped_by or "a limit"


__all__ = [
    "ECBS_TIME_SHARE",
    "ESCALATION",
    "PLANNERS",
    "Attempt",
    "Job",
    "PathFailure",
    "PathPlan",
    "RoundPaths",
    "ScheduledTask",
    "parking_goals",
    "plan_paths",
]
