"""The scheduling instance of a plan: who can do what, how long it takes, how far it is.

:class:`ScheduleProblem` is built once per plan from the scenario, its suitability matrix and
the grid robots move on (:meth:`ScheduleProblem.build`), and read by every generator, the
local search, the metrics and the vote. Rows are the **available** robots, columns the
**assignable** tasks (open, doable by some robot that can reach them, not blocked:
:func:`~app.engine.assignment.participants` decides, so both schedule modes apply the same
rules and give the same reasons).

Travel is in time steps: one move per step on the 4-connected grid, the exact grid distance
(breadth-first search from every distinct task cell, once). ``start_dist[i, j]`` is robot i's
distance from its start to task j's cell, ``task_dist[j, k]`` the distance between the cells
of tasks j and k. A pair that cannot be done is never scheduled (``capable`` is false), so
the distances of such pairs are not used.

Dependencies point to earlier columns' indices (``deps[j]``); a dependency that is already
``done`` is met and left out. A task ``in_progress`` whose cell an available robot that can
do it stands on (a re-plan from the middle of the work) stays with that robot, as its first
task (``first[i] = j``): nobody hands a half-set module over. ``order`` is a topological order (dependencies first, then the
scenario order), ``succ[j]`` the tasks that wait for j.
"""

from __future__ import annotations

import heapq
from dataclasses import dataclass, field
from functools import cached_property

import numpy as np

from ..arrays import BoolArray, FloatArray, IntArray
from ..assignment import Participants
from ..mapf.grid import Grid
from ..profiles import Scenario

FAR = 1 << 30  # distance of cells in different parts of the grid (never travelled)


@dataclass(frozen=True, eq=False)
class ScheduleProblem:
    """One plan's scheduling data: ``n`` robots × ``m`` tasks (see the module docstring)."""

    robot_names: list[str]
    robot_index: IntArray  # (n,) scenario robot indices
    robot_types: list[str]
    starts: IntArray  # (n,) start cell ids
    ready: IntArray  # (n,) time step from which each robot is free
    task_names: list[str]
    task_index: IntArray  # (m,) scenario task indices
    task_types: list[str | None]
    cells: IntArray  # (m,) task cell ids
    duration: IntArray  # (m,) time steps of work
    priority: FloatArray  # (m,)
    deps: list[tuple[int, ...]]
    capable: BoolArray  # (n, m) bool
    score: FloatArray  # (n, m) suitability, 0 where not capable
    start_dist: IntArray  # (n, m) int64
    task_dist: IntArray  # (m, m) int64
    width: int = 0
    first: dict[int, int] = field(default_factory=dict)  # robot row → its in-progress task, done first
    succ: list[list[int]] = field(default_factory=list)
    order: IntArray = field(default_factory=lambda: np.zeros(0, dtype=np.int64))

    def __post_init__(self) -> None:
        m = len(self.task_names)
        succ: list[list[int]] = [[] for _ in range(m)]
        indeg = np.zeros(m, dtype=np.int64)
        for j, ds in enumerate(self.deps):
            for d in ds:
                if not 0 <= d < m or d == j:
                    raise ValueError(f"deps[{j}]: {d} is not another task of the problem")
                succ[d].append(j)
                indeg[j] += 1
        order, ready = [], [j for j in range(m) if indeg[j] == 0]
        heapq.heapify(ready)
        while ready:
            j = heapq.heappop(ready)
            order.append(j)
            for s in succ[j]:
                indeg[s] -= 1
                if indeg[s] == 0:
                    heapq.heappush(ready, s)
        if len(order) != m:
            raise ValueError("deps: the dependencies have a cycle")
        object.__setattr__(self, "succ", succ)
        object.__setattr__(self, "order", np.array(order, dtype=np.int64))

    # ------------------------------------------------------------------ shape

    @property
    def n(self) -> int:
        return len(self.robot_names)

    @property
    def m(self) -> int:
        return len(self.task_names)

    def xy(self, cell: int) -> tuple[int, int]:
        return int(cell % self.width), int(cell // self.width)

    def pinned(self, seqs: tuple[tuple[int, ...], ...]) -> tuple[tuple[int, ...], ...]:
        """``seqs`` with every robot's in-progress task (:attr:`first`) moved to the front."""
        if not self.first:
            return seqs
        out = list(seqs)
        for i, j in self.first.items():
            if out[i][:1] != (j,) and j in out[i]:
                out[i] = (j, *[x for x in out[i] if x != j])
        return tuple(out)

    def keeps_first(self, seqs: tuple[tuple[int, ...], ...]) -> bool:
        return all(seqs[i][:1] == (j,) for i, j in self.first.items())

    # ------------------------------------------------------------------ derived figures

    @cached_property
    def lists(self) -> tuple[list[int], list[int], list[list[int]], list[int]]:
        """Cells, durations, successors and dependency counts as Python lists (the event loops'
        hot data)."""
        return self.cells.tolist(), self.duration.tolist(), self.succ, [len(d) for d in self.deps]

    @cached_property
    def best_score(self) -> FloatArray:
        """(m,) the best suitability of any capable robot for each task."""
        return self.score.max(axis=0) if self.n else np.zeros(self.m)

    @cached_property
    def nearest_trip(self) -> IntArray:
        """(m,) the earliest time any capable robot can be on each task's cell (from its start)."""
        big = np.where(self.capable, self.start_dist + self.ready[:, None], FAR)
        return big.min(axis=0) if self.n else np.full(self.m, FAR)

    @cached_property
    def tail(self) -> IntArray:
        """(m,) the longest chain of durations from each task to the end of the plan, itself
        included (the "upward rank" of HEFT without travel): a critical-path priority."""
        out = self.duration.astype(np.int64).copy()
        for j in self.order[::-1]:
            if self.succ[j]:
                out[j] = self.duration[j] + max(out[s] for s in self.succ[j])
        return out

    # ------------------------------------------------------------------ building

    @classmethod
    def build(cls, scenario: Scenario, part: Participants, grid: Grid,
              ready: dict[int, int] | None = None) -> ScheduleProblem:
        """From a scenario, its :class:`~app.engine.assignment.Participants` and the grid robots
        move on. ``ready`` (scenario robot index → time step) delays robots that are busy at
        first (default: every robot is free at step 0). O(distinct task cells × grid) for the
        distances."""
        robots, tasks = scenario.robots, scenario.tasks
        cols = part.assignable
        col_of = {j: k for k, j in enumerate(cols)}
        rows = list(part.active)
        m = len(cols)
        task_cells = np.array([grid.cell_id(tasks[j].location) for j in cols], dtype=np.int64)
        start_cells = np.array([grid.cell_id(robots[i].start) for i in rows], dtype=np.int64)
        start_dist, task_dist = travel(grid, start_cells, task_cells)
        feasible = part.feasible[:, cols] if m else np.zeros((len(rows), 0), dtype=bool)
        score = np.where(feasible, part.matrix.scores[np.ix_(np.array(rows, dtype=np.int64), np.array(cols, dtype=np.int64))]
                         if rows and m else np.zeros((len(rows), m)), 0.0)
        capable = feasible & (score > 0)
        first: dict[int, int] = {}
        on_cell = {tuple(robots[i].start): k for k, i in enumerate(rows)}
        for k, j in enumerate(cols):
            i = on_cell.get(tuple(tasks[j].location))
            if tasks[j].status == "in_progress" and i is not None and capable[i, k] and i not in first:
                first[i] = k
                capable[:, k] = False
                capable[i, k] = True
        deps = [tuple(col_of[part.index_of[d]] for d in tasks[j].depends_on if part.index_of[d] in col_of) for j in cols]
        ready_arr = np.array([(ready or {}).get(i, 0) for i in rows], dtype=np.int64)
        return cls(
            robot_names=[robots[i].name for i in rows], robot_index=np.array(rows, dtype=np.int64),
            robot_types=[robots[i].type for i in rows], starts=start_cells, ready=ready_arr,
            task_names=[tasks[j].name for j in cols], task_index=np.array(cols, dtype=np.int64),
            task_types=[tasks[j].type for j in cols], cells=task_cells,
            duration=np.array([tasks[j].duration for j in cols], dtype=np.int64),
            priority=np.array([tasks[j].priority for j in cols], dtype=np.float64), deps=deps,
            capable=capable, score=np.where(capable, score, 0.0), start_dist=start_dist, task_dist=task_dist,
            width=grid.width, first=first,
        )


def travel(grid: Grid, starts: IntArray, task_cells: IntArray) -> tuple[IntArray, IntArray]:
    """``(start_dist (n, m), task_dist (m, m))``: exact grid distances, :data:`FAR` where a
    cell cannot be reached. One breadth-first search per distinct task cell (the grid is
    undirected, so the search from a task cell gives the distance from every start to it)."""
    n, m = len(starts), len(task_cells)
    if m == 0:
        return np.zeros((n, 0), dtype=np.int64), np.zeros((0, 0), dtype=np.int64)
    xy = [grid.xy(int(c)) for c in task_cells]
    targets = [grid.xy(int(c)) for c in np.concatenate([starts, task_cells])]
    table = grid.pairwise_distances(xy, targets).astype(np.int64).T  # (n + m, m)
    table[table < 0] = FAR
    return table[:n].copy(), table[n:].copy()


__all__ = ["FAR", "ScheduleProblem", "travel"]
