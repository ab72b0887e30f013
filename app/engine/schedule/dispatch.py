"""Schedules from well-known rules: the candidates of the vote, and the baseline they must beat.

Every generator returns :data:`~.timing.Sequences` for a :class:`~.problem.ScheduleProblem`
(each robot's tasks in order) and is deterministic. The robot a task goes to is chosen by
its **cost** ``finish + fit · (1 − s / s*) · d̄`` (``finish``: when that robot would end the
task, appended to its sequence; ``s``: its suitability, ``s*`` the task's best; ``d̄`` the
mean duration), so ``fit = 0`` is pure earliest-finish and a larger ``fit`` trades time for
suitability. Ties: the lower robot index.

``dispatcher`` — **list scheduling, robot-driven** (Graham 1969; the baseline a site would
write by hand): whenever a robot is free, it takes the *ready* task (every dependency ended)
it can finish first, travelling only once it has it; no look-ahead. Among several free robots
the pair that finishes first goes first (ties: robot, then task index). Its own timing
(:func:`dispatcher_timing`) is the baseline of the benchmarks; the same sequences carried out
by the continuous rules (robots travel on as soon as they are free) are the candidate
``earliest-finish``.

``list_schedule(rule)`` — **list scheduling, task-driven** (HEFT, Topcuoglu, Hariri & Wu,
IEEE TPDS 13(3), 2002, without insertion): tasks are taken one by one among those whose
dependencies are all scheduled, by the rule, and each goes to the robot of least cost at the
end of its sequence (robots travel ahead and wait, so travel hides behind the dependencies):

* ``critical-path``: the longest chain of durations to the end first (upward rank), ties the
  earliest finish;
* ``priority``: the highest task priority first, then the critical path;
* ``earliest-finish``: the task that can end first (min-min).

``regret`` — **regret insertion** (Potvin & Rousseau, EJOR 66(3), 1993): the task whose best
robot beats its second best by the most goes first, to its best robot.

``epoch_matcher`` — **the optimal matcher applied epoch by epoch**: the paper's rounds without
their barriers. Epoch e holds the tasks whose dependencies were given out in earlier epochs
(one per cell, the highest priority first); every robot is matched by the round optimum of
:func:`~app.engine.allocation.optimum` (most tasks, higher priorities first, then the
largest total suitability), and each appends its task. Its total suitability is the rounds
mode's optimum: the reference of the schedules' quality floor.

Cost: the task-driven rules are O(m · (ready · n)) numpy work, the dispatcher O(events · free ·
ready), the epoch matcher one weighted matching per epoch.
"""

from __future__ import annotations

import time
from collections.abc import Callable

import numpy as np

from ..allocation import RoundProblem, optimum
from ..arrays import FloatArray, IntArray
from .problem import FAR, ScheduleProblem
from .timing import Sequences, Timing

RULES = ("critical-path", "priority", "earliest-finish", "regret")
INF = float("inf")


def _as_sequences(lists: list[list[int]]) -> Sequences:
    return tuple(tuple(seq) for seq in lists)


class OutOfTime(Exception):
    """A list schedule passed its deadline (the caller offers fewer candidates)."""


class _Builder:
    """Append-only schedule state shared by the task-driven rules.

    ``F[i, j]`` is when robot i would end task j appended to its sequence, kept for the ready
    tasks only (inf elsewhere) and updated incrementally: placing task j on robot i changes row
    i, the columns of the tasks on j's cell, and adds the columns of the tasks j made ready.
    """

    def __init__(self, problem: ScheduleProblem, fit: float):
        p = self.p = problem
        self.avail = p.ready.astype(np.float64).copy()
        self.last = np.full(p.n, -1, dtype=np.int64)
        self.end = np.zeros(p.m, dtype=np.float64)
        self.release = np.zeros(p.m, dtype=np.float64)  # set when the task becomes ready
        self.scheduled = np.zeros(p.m, dtype=bool)
        self.is_ready = np.zeros(p.m, dtype=bool)
        self.missing = np.array([len(d) for d in p.deps], dtype=np.int64)
        cells, self.cell_of = np.unique(p.cells, return_inverse=True)
        self.cell_of = self.cell_of.reshape(-1)
        self.cell_end = np.full(len(cells), -np.inf)  # when the last task given out on the cell ends
        self.cell_robot = np.full(len(cells), -1, dtype=np.int64)
        self.seqs: list[list[int]] = [[] for _ in range(p.n)]
        mean_d = float(p.duration.mean()) if p.m else 1.0
        best = np.where(p.best_score > 0, p.best_score, 1.0)
        self.penalty = fit * max(mean_d, 1.0) * (1.0 - p.score / best[None, :])  # (n, m)
        self.F = np.full((p.n, p.m), INF)
        self.by_cell: list[list[int]] = [[] for _ in range(len(cells))]
        for j, c in enumerate(self.cell_of.tolist()):
            self.by_cell[c].append(j)
        self._ready_list: list[int] = []
        for j in np.nonzero(self.missing == 0)[0].tolist():
            self._make_ready(j)

    def _make_ready(self, j: int) -> None:
        deps = self.p.deps[j]
        self.release[j] = max((self.end[d] for d in deps), default=0.0)
        self.is_ready[j] = True
        self._ready_list.append(j)
        self._column(j)

    def ready(self) -> list[int]:
        self._ready_list = [j for j in self._ready_list if not self.scheduled[j]]
        return self._ready_list

    def _begin(self, robots: IntArray, cols: IntArray, legs: IntArray) -> FloatArray:
        """(robots, cols): the earliest start of each task for each robot, appended to its sequence:
        after its arrival, the task's release and, on a cell given out before, one step after that
        task ends (at once for the robot that did it)."""
        begin = np.maximum(self.avail[robots][:, None] + legs, self.release[cols][None, :])
        c = self.cell_of[cols]
        gate = self.cell_end[c][None, :] + (robots[:, None] != self.cell_robot[c][None, :])
        out: FloatArray = np.maximum(begin, gate)
        return out

    def _column(self, j: int) -> None:
        p = self.p
        leg = np.where(self.last >= 0, p.task_dist[np.maximum(self.last, 0), j], p.start_dist[:, j])
        begin = self._begin(np.arange(p.n), np.array([j]), leg[:, None])[:, 0]
        self.F[:, j] = np.where(p.capable[:, j] & (leg < FAR), begin + p.duration[j], INF)

    def _row(self, i: int, cols: list[int]) -> None:
        if not cols:
            return
        p = self.p
        c = np.array(cols, dtype=np.int64)
        leg = p.task_dist[self.last[i], c] if self.last[i] >= 0 else p.start_dist[i, c]
        begin = self._begin(np.array([i]), c, leg[None, :])[0]
        self.F[i, c] = np.where(p.capable[i, c] & (leg < FAR), begin + p.duration[c], INF)

    def costs(self, j: int) -> tuple[FloatArray, FloatArray]:
        f = self.F[:, j]
        return f, f + self.penalty[:, j]

    def place(self, i: int, j: int, finish: float) -> None:
        p = self.p
        self.seqs[i].append(j)
        self.avail[i] = finish
        self.last[i] = j
        self.end[j] = finish
        self.scheduled[j] = True
        self.F[:, j] = INF
        c = int(self.cell_of[j])
        self.cell_end[c] = finish
        self.cell_robot[c] = i
        ready = self.ready()
        self._row(i, ready)
        for k in self.by_cell[c]:
            if self.is_ready[k] and not self.scheduled[k]:
                self._column(k)
        for s in p.succ[j]:
            self.missing[s] -= 1
            if self.missing[s] == 0:
                self._make_ready(s)


def list_schedule(problem: ScheduleProblem, rule: str = "critical-path", fit: float = 0.0,
                  deadline: float | None = None) -> Sequences:
    """Task-driven list scheduling by ``rule`` (see the module docstring). Raises
    :class:`OutOfTime` past ``deadline`` (a ``time.perf_counter()`` value, read every 64 tasks)."""
    if rule not in RULES:
        raise ValueError(f"rule: must be one of {', '.join(RULES)}, not {rule!r}")
    b = _Builder(problem, fit)
    p = problem
    tail = p.tail
    for n in range(p.m):
        if deadline is not None and n & 63 == 63 and time.perf_counter() > deadline:
            raise OutOfTime(rule)
        ready = b.ready()
        if not ready:  # cannot happen: the dependencies are acyclic
            raise ValueError("no task is ready: the dependencies have a cycle")
        cols = np.array(ready, dtype=np.int64)
        if rule in ("critical-path", "priority"):
            top: IntArray | FloatArray  # the rule's key of each ready task (the tail, or priority first)
            if rule == "critical-path":
                keys = np.lexsort((cols, -tail[cols]))
                top = -tail[cols]
            else:
                keys = np.lexsort((cols, -tail[cols], -p.priority[cols]))
                top = -p.priority[cols] * 1e12 - tail[cols]
            ties = cols[top == top[keys[0]]]
            C = b.F[:, ties] + b.penalty[:, ties]
            rows = np.argmin(C, axis=0)  # the best robot of each tied task
            fins = b.F[rows, ties]
            k = int(np.lexsort((ties, fins))[0])  # ties of the rule: the one that can end first
            i, j = int(rows[k]), int(ties[k])
        else:
            C = b.F[:, cols] + b.penalty[:, cols]
            if rule == "earliest-finish":
                best = np.argmin(C, axis=0)
                cb = C[best, np.arange(len(cols))]
                k = int(np.lexsort((cols, -tail[cols], cb))[0])
            else:  # regret: the largest gap to the second-best robot first
                if C.shape[0] > 1:
                    two = np.partition(C, 1, axis=0)[:2]
                    gap = np.where(np.isfinite(two[1]), two[1] - two[0], 1e9)
                else:
                    gap = np.full(len(cols), 1e9)
                best = np.argmin(C, axis=0)
                k = int(np.lexsort((cols, -tail[cols], -gap))[0])
            i, j = int(best[k]), int(cols[k])
        b.place(i, j, float(b.F[i, j]))
    return _as_sequences(b.seqs)


def dispatcher_timing(problem: ScheduleProblem) -> tuple[Sequences, Timing]:
    """The robot-driven list-scheduling dispatcher (see the module docstring) and its own
    timing: a robot leaves for a task only once it has it, tasks start on arrival (no other
    rule: grid distances, no collisions, no cell capacity)."""
    p = problem
    n, m = p.n, p.m
    free = p.ready.astype(np.int64).copy()
    last = np.full(n, -1, dtype=np.int64)
    end = np.zeros(m, dtype=np.int64)
    start = np.zeros(m, dtype=np.int64)
    arrival = np.zeros(m, dtype=np.int64)
    release = np.zeros(m, dtype=np.int64)
    robot_of = np.full(m, -1, dtype=np.int64)
    taken = np.zeros(m, dtype=bool)
    travel = np.zeros(n, dtype=np.int64)
    seqs: list[list[int]] = [[] for _ in range(n)]
    deps = [np.array(d, dtype=np.int64) for d in p.deps]
    left = m
    t = int(free.min()) if n else 0
    while left and n:
        ended = taken.copy()
        ended[taken] = end[taken] <= t
        ready = np.array([j for j in range(m) if not taken[j] and ended[deps[j]].all()], dtype=np.int64)
        idle = np.nonzero(free <= t)[0]
        placed = False
        if len(ready) and len(idle):
            leg = np.where(last[idle, None] >= 0, p.task_dist[np.maximum(last[idle], 0)][:, ready],
                           p.start_dist[np.ix_(idle, ready)])
            fin = np.where(p.capable[np.ix_(idle, ready)] & (leg < FAR), t + leg + p.duration[ready][None, :], np.iinfo(np.int64).max)
            while True:
                k = int(np.argmin(fin))  # row-major: ties to the lower robot, then the lower task
                a, b = divmod(k, fin.shape[1])
                if fin[a, b] == np.iinfo(np.int64).max:
                    break
                i, j = int(idle[a]), int(ready[b])
                seqs[i].append(j)
                robot_of[j] = i
                taken[j] = True
                release[j] = max((int(end[d]) for d in p.deps[j]), default=0)
                arrival[j] = start[j] = t + int(leg[a, b])
                end[j] = fin[a, b]
                travel[i] += int(leg[a, b])
                free[i] = end[j]
                last[i] = j
                left -= 1
                placed = True
                fin[a, :] = np.iinfo(np.int64).max
                fin[:, b] = np.iinfo(np.int64).max
        if placed:
            continue  # a task of zero duration may have made others ready at this very step
        later = free[free > t]
        pending_ends = end[taken & (end > t)]
        nxt = min([*later.tolist(), *pending_ends.tolist()], default=None)
        if nxt is None:
            break  # nothing will change: the rest cannot be done (not for assignable tasks)
        t = int(nxt)
    work = np.zeros(n, dtype=np.int64)
    for i, seq in enumerate(seqs):
        work[i] = int(p.duration[list(seq)].sum()) if seq else 0
    feasible = left == 0
    makespan = int(end.max()) if m and feasible else (0 if not m else 1 << 40)
    timing = Timing(robot_of=robot_of, arrival=arrival, release=release, start=start, end=end,
                    finish=np.array([end[s[-1]] if s else p.ready[i] for i, s in enumerate(seqs)], dtype=np.int64),
                    travel=travel, wait=np.zeros(n, dtype=np.int64), work=work, makespan=makespan, feasible=feasible)
    return _as_sequences(seqs), timing


def dispatcher(problem: ScheduleProblem) -> Sequences:
    """The dispatcher's sequences (to be carried out by the continuous rules)."""
    return dispatcher_timing(problem)[0]


def epoch_matcher(problem: ScheduleProblem) -> Sequences:
    """The optimal matcher applied epoch by epoch (see the module docstring)."""
    p = problem
    seqs: list[list[int]] = [[] for _ in range(p.n)]
    epoch_of = np.full(p.m, -1, dtype=np.int64)
    remaining = list(range(p.m))
    e = 0
    while remaining and p.n:
        eligible = [j for j in remaining if all(0 <= epoch_of[d] < e for d in p.deps[j])]
        keep: dict[int, int] = {}
        for j in sorted(eligible, key=lambda j: (-p.priority[j], j)):
            keep.setdefault(int(p.cells[j]), j)
        pool = np.array(sorted(keep.values()), dtype=np.int64)
        if not len(pool):
            raise ValueError("no task can enter an epoch: the dependencies have a cycle")
        rp = RoundProblem(scores=p.score[:, pool], feasible=p.capable[:, pool], priority=p.priority[pool])
        task_of = optimum(rp)
        placed = set()
        for i, k in enumerate(task_of.tolist()):
            if k >= 0:
                j = int(pool[k])
                seqs[i].append(j)
                epoch_of[j] = e
                placed.add(j)
        if not placed:  # cannot happen: every assignable task has a capable robot
            raise ValueError("an epoch placed no task")
        remaining = [j for j in remaining if j not in placed]
        e += 1
    return _as_sequences(seqs)


GENERATORS: dict[str, Callable[[ScheduleProblem], Sequences]] = {
    "epoch-optimal": epoch_matcher,
    "earliest-finish": dispatcher,
    "critical-path": lambda p: list_schedule(p, "critical-path"),
    "priority": lambda p: list_schedule(p, "priority"),
    "min-min": lambda p: list_schedule(p, "earliest-finish"),
    "regret": lambda p: list_schedule(p, "regret"),
    "critical-path-fit": lambda p: list_schedule(p, "critical-path", fit=1.0),
    "regret-fit": lambda p: list_schedule(p, "regret", fit=1.0),
}


__all__ = ["GENERATORS", "RULES", "OutOfTime", "dispatcher", "dispatcher_timing", "epoch_matcher", "list_schedule"]
