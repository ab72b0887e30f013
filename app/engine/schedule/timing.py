"""The times of a schedule, without collisions: when each robot arrives, starts and ends each task.

A *schedule* gives every robot of a :class:`~.problem.ScheduleProblem` an ordered tuple of
task columns (:data:`Sequences`); every task is in exactly one of them. Its timing
(:func:`evaluate`) follows the continuous rules:

* a robot is free from its ``ready`` time; it leaves for its next task as soon as it is free
  and arrives ``distance`` steps later (one cell per step);
* a task's **release** is the time its last dependency ends (0 without dependencies);
* a task **starts** at ``max(arrival, release)`` once its cell is free: no two robots work on
  one cell at once; a robot whose cell is taken enters one step after the other robot's task
  ends (the same robot goes on at once). Work on a cell is given out in the order of the
  earliest possible starts (ties: the lower robot index);
* it **ends** ``duration`` steps after it starts, and the robot is free.

This is an event simulation: a heap of the robots whose next task could start, keyed by that
time; O(m log n) for m tasks and n robots. A schedule whose waits form a cycle (a robot's next
task depends on a task queued behind it in another robot's sequence) cannot be carried out:
``feasible`` is false and ``makespan`` is :data:`INFEASIBLE`.

``cells=False`` drops the one-robot-per-cell rule (how the list-scheduling baseline is usually
stated: grid distances, no collisions, nothing else).
"""

from __future__ import annotations

import heapq
from dataclasses import dataclass

import numpy as np

from ..arrays import IntArray
from .problem import ScheduleProblem

Sequences = tuple[tuple[int, ...], ...]
INFEASIBLE = 1 << 40


@dataclass(frozen=True)
class Timing:
    """The figures of one schedule (arrays by task column ``(m,)`` or by robot row ``(n,)``)."""

    robot_of: IntArray  # (m,) the robot row doing each task
    arrival: IntArray  # (m,)
    release: IntArray  # (m,)
    start: IntArray  # (m,)
    end: IntArray  # (m,)
    finish: IntArray  # (n,) when the robot's last task ends (its ready time if it has none)
    travel: IntArray  # (n,) steps of travel to its tasks
    wait: IntArray  # (n,) steps between arriving at a task's cell and starting it
    work: IntArray  # (n,) steps of work
    makespan: int
    feasible: bool

    @property
    def flow(self) -> int:
        """Σ of the tasks' end times: a secondary objective (finish everything early)."""
        return int(self.end.sum())


def check(problem: ScheduleProblem, seqs: Sequences) -> None:
    """Raise ValueError unless ``seqs`` gives every task to exactly one robot that can do it."""
    if len(seqs) != problem.n:
        raise ValueError(f"schedule: {len(seqs)} sequences for {problem.n} robots")
    seen = np.zeros(problem.m, dtype=np.int64)
    for i, seq in enumerate(seqs):
        for j in seq:
            if not 0 <= j < problem.m:
                raise ValueError(f"schedule: robot {problem.robot_names[i]!r} has no task column {j}")
            if not problem.capable[i, j]:
                raise ValueError(f"schedule: robot {problem.robot_names[i]!r} cannot do {problem.task_names[j]!r}")
            seen[j] += 1
    if (seen != 1).any():
        j = int(np.nonzero(seen != 1)[0][0])
        raise ValueError(f"schedule: task {problem.task_names[j]!r} is scheduled {int(seen[j])} times")


def legs(problem: ScheduleProblem, seqs: Sequences) -> tuple[list[int], list[int]]:
    """Per task column: the robot row doing it and the distance of the leg that brings the robot
    to it (from its start, or from its previous task's cell); −1 and 0 for a task in no
    sequence. One vectorised gather."""
    m = problem.m
    robot = np.full(m, -1, dtype=np.int64)
    prev = np.full(m, -1, dtype=np.int64)
    for i, seq in enumerate(seqs):
        if seq:
            idx = np.fromiter(seq, dtype=np.int64, count=len(seq))
            robot[idx] = i
            prev[idx[1:]] = idx[:-1]
    dist = np.zeros(m, dtype=np.int64)
    has = robot >= 0
    first = has & (prev < 0)
    dist[first] = problem.start_dist[robot[first], np.nonzero(first)[0]]
    later = prev >= 0
    dist[later] = problem.task_dist[prev[later], np.nonzero(later)[0]]
    return robot.tolist(), dist.tolist()


def evaluate(problem: ScheduleProblem, seqs: Sequences, *, cells: bool = True) -> Timing:
    """The timing of ``seqs`` (see the module docstring). ``seqs`` must be a schedule of
    ``problem`` (:func:`check`); this function does not re-check it."""
    n, m = problem.n, problem.m
    cell, dur, succ, missing0 = problem.lists
    missing = list(missing0)
    robot_of, leg = legs(problem, seqs)
    release = [0] * m
    arrival = [0] * m
    start = [0] * m
    end = [0] * m
    ptr = [0] * n
    free = problem.ready.tolist()
    travel = [0] * n
    wait = [0] * n
    work = [0] * n
    busy_until: dict[int, int] = {}
    busy_robot: dict[int, int] = {}
    heap: list[tuple[int, int]] = []
    push, pop = heapq.heappush, heapq.heappop

    for i in range(n):
        if seqs[i]:
            j = seqs[i][0]
            if missing[j] == 0:
                arrival[j] = a = free[i] + leg[j]
                heap.append((a if a > release[j] else release[j], i))
    heapq.heapify(heap)
    done = 0
    while heap:
        t, i = pop(heap)
        seq = seqs[i]
        j = seq[ptr[i]]
        if cells:
            c = cell[j]
            b = busy_until.get(c, -1)
            if b >= t and busy_robot[c] != i:
                push(heap, (b + 1, i))
                continue
            busy_robot[c] = i
        start[j] = t
        end[j] = e = t + dur[j]
        if cells:
            busy_until[c] = e
        travel[i] += leg[j]
        wait[i] += t - arrival[j]
        work[i] += dur[j]
        free[i] = e
        k = ptr[i] = ptr[i] + 1
        done += 1
        for s in succ[j]:
            missing[s] -= 1
            if e > release[s]:
                release[s] = e
        if k < len(seq):
            nj = seq[k]
            if missing[nj] == 0:
                arrival[nj] = a = e + leg[nj]
                push(heap, (a if a > release[nj] else release[nj], i))
        for s in succ[j]:
            if missing[s] == 0:
                r = robot_of[s]
                if r != i and ptr[r] < len(seqs[r]) and seqs[r][ptr[r]] == s:
                    arrival[s] = a = free[r] + leg[s]
                    push(heap, (a if a > release[s] else release[s], r))
    feasible = done == m
    makespan = (max(end) if m else 0) if feasible else INFEASIBLE
    return Timing(
        robot_of=np.array(robot_of, dtype=np.int64), arrival=np.array(arrival, dtype=np.int64),
        release=np.array(release, dtype=np.int64), start=np.array(start, dtype=np.int64),
        end=np.array(end, dtype=np.int64), finish=np.array(free, dtype=np.int64),
        travel=np.array(travel, dtype=np.int64), wait=np.array(wait, dtype=np.int64),
        work=np.array(work, dtype=np.int64), makespan=int(makespan), feasible=feasible,
    )


def total_suitability(problem: ScheduleProblem, seqs: Sequences) -> float:
    """Σ of the suitability of every (robot, task) pair of the schedule."""
    return float(sum(problem.score[i, j] for i, seq in enumerate(seqs) for j in seq))


__all__ = ["INFEASIBLE", "Sequences", "Timing", "check", "evaluate", "legs", "total_suitability"]
