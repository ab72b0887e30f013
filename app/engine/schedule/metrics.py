"""Figures of a plan over time: the makespan's lower bound, per-robot travel, wait and idle, utilisation.

**Lower bound** (:func:`lower_bound`) on the makespan of any schedule of a
:class:`~.problem.ScheduleProblem`, collisions or not; the plan reports
``makespan ÷ lower bound``:

* *critical path*: a task cannot start before its nearest capable robot can be on its cell
  (that robot's first trip: ``min_i ready_i + distance(start_i, cell)``) nor before every task it
  depends on has ended: ``est_j = max(trip_j, max_{d ∈ deps(j)} est_d + duration_d)``;
  the bound is ``max_j est_j + duration_j``;
* *workload*: the tasks of one type can only be shared among the robots that can do some task
  of that type, so ``⌈Σ duration ÷ those robots⌉`` (the first trip to the nearest of them
  added: no robot works before it arrives).

The bound is the larger of the two; both are exact lower bounds (relaxations: unlimited robots,
or no travel between tasks and no precedence).

**Per robot** (:func:`robot_figures`), over ``[0, makespan]`` of the carried-out plan:
``work`` (steps at its tasks), ``travel`` (steps that move it), ``wait`` (steps standing still
while a task of its is still to come: for a dependency, for a cell, or for other robots to
pass) and ``idle`` (the rest: nothing left to do, or nothing to do at all). ``finish`` is when its
last task ends. ``utilisation`` = Σ work ÷ (robots that can do some task × makespan).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np

from .problem import FAR, ScheduleProblem


def lower_bound(problem: ScheduleProblem) -> dict[str, int]:
    """``{"value", "critical_path", "workload"}`` (see the module docstring)."""
    p = problem
    if not p.m:
        return {"value": 0, "critical_path": 0, "workload": 0}
    trip = np.minimum(p.nearest_trip, FAR)
    est = trip.astype(np.int64).copy()
    for j in p.order:
        if p.deps[j]:
            est[j] = max(int(est[j]), max(int(est[d] + p.duration[d]) for d in p.deps[j]))
    cp = int((est + p.duration).max())
    work = 0
    types: dict[str | None, list[int]] = {}
    for j, ty in enumerate(p.task_types):
        types.setdefault(ty, []).append(j)
    for cols in types.values():
        robots = p.capable[:, cols].any(axis=1)
        k = int(robots.sum())
        if not k:
            continue
        first = int(min(trip[j] for j in cols))
        work = max(work, first + math.ceil(int(p.duration[cols].sum()) / k))
    return {"value": max(cp, work), "critical_path": cp, "workload": work}


def robot_figures(names: Sequence[str], timelines: Sequence[Sequence[tuple[int, int]]],
                  schedule: Sequence[dict[str, Any]], makespan: int) -> dict[str, dict[str, int]]:
    """``{robot: {tasks, work, travel, wait, idle, finish}}`` from the carried-out paths and schedule
    (entries with ``robot``, ``start``, ``end``; see the module docstring)."""
    by_robot: dict[str, list[tuple[int, int]]] = {}
    for s in schedule:
        by_robot.setdefault(s["robot"], []).append((int(s["start"]), int(s["end"])))
    out = {}
    for name, line in zip(names, timelines):
        spans = sorted(by_robot.get(name, []))
        finish = spans[-1][1] if spans else 0
        working = np.zeros(max(makespan, 0), dtype=bool)
        for a, b in spans:
            working[a:min(b, makespan)] = True
        moving = np.zeros(max(makespan, 0), dtype=bool)
        cells = [tuple(c) for c in line]
        for t in range(min(len(cells) - 1, makespan)):
            if cells[t + 1] != cells[t]:
                moving[t] = True
        before_last = np.zeros(max(makespan, 0), dtype=bool)
        last_end = spans[-1][1] if spans else 0
        before_last[:min(last_end, makespan)] = True
        work = int(working.sum())
        travel = int((moving & ~working).sum())
        wait = int((before_last & ~working & ~moving).sum())
        idle = int(makespan - work - travel - wait)
        out[name] = {"tasks": len(spans), "work": work, "travel": travel, "wait": wait, "idle": idle, "finish": finish}
    return out


def utilisation(problem: ScheduleProblem, figures: dict[str, dict[str, int]], makespan: int) -> float:
    """Σ work ÷ (robots that can do some task × makespan); 0 without work."""
    capable = int(problem.capable.any(axis=1).sum()) if problem.m else 0
    if not capable or makespan <= 0:
        return 0.0
    return sum(f["work"] for f in figures.values()) / (capable * makespan)


def plan_metrics(problem: ScheduleProblem, names: Sequence[str], timelines: Sequence[Sequence[tuple[int, int]]],
                 schedule: Sequence[dict[str, Any]], makespan: int) -> dict[str, Any]:
    """The time figures of a plan result's ``metrics``: ``lower_bound``, ``makespan_ratio``,
    ``utilisation``, ``robots`` and their totals (``travel``, ``wait``, ``idle``)."""
    lb = lower_bound(problem)
    figures = robot_figures(names, timelines, schedule, makespan)
    return {
        "lower_bound": lb,
        "makespan_ratio": round(makespan / lb["value"], 4) if lb["value"] else None,
        "utilisation": round(utilisation(problem, figures, makespan), 4),
        "travel": sum(f["travel"] for f in figures.values()),
        "wait": sum(f["wait"] for f in figures.values()),
        "idle": sum(f["idle"] for f in figures.values()),
        "robots": figures,
    }


__all__ = ["lower_bound", "plan_metrics", "robot_figures", "utilisation"]
