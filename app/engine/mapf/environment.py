"""The environment CBS and ECBS search in (after libMultiRobotPlanning's design).

The high-level searches know nothing about grids: an :class:`Environment` supplies
the agents' starts, goals and holds as vertex ids, single-agent planning under a
constraint table, MDDs, the conflict-avoidance table and conflict detection.

*Holds.* ``holds[a] = h`` keeps agent ``a`` on its start for ``t = 0..h`` (a robot still
working at a task): every table of ``a`` carries it (:func:`~.constraints.build_table`),
so a constraint that would move ``a`` within its hold leaves that branch without a
path, and conflicts with a held agent are resolved by constraining the others.
:class:`GraphEnvironment` implements it for any graph given as successor lists
with a perfect (exact-distance) heuristic per goal; :class:`GridEnvironment` builds
one from a :class:`~.grid.Grid` (cell id ``y * width + x``, BFS distances by scipy).
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from array import array
from collections.abc import Iterable, Sequence
from typing import Unpack

import numpy as np
import numpy.typing as npt

from . import conflicts as _conflicts
from .avoidance import AvoidanceTable, ConflictAvoidance
from .constraints import EVERYONE, NO_LIMIT, Constraint, ConstraintTable, build_table
from .grid import Grid
from .lowlevel import Budget, earliest_arrival, landmark_reach, space_time_search
from .mdd import Mdd, MddConstraint, build_mdd, dependent, replan_in_mdd
from .rectangle import rectangle_conflict

UNREACHABLE_H = 1 << 30


class Environment(ABC):
    """What a conflict-based search needs: agents, single-agent search, conflicts."""

    num_agents: int
    size: int
    starts: list[int]
    goals: list[int]
    holds: list[int]

    @abstractmethod
    def distance(self, agent: int, vertex: int) -> int:
        """Exact distance from ``vertex`` to ``agent``'s goal (``UNREACHABLE_H`` if none)."""

    @abstractmethod
    def table(self, agent: int, constraints: Iterable[Constraint]) -> ConstraintTable:
        """The constraint table of ``agent`` from the constraints on the way to a node."""

    def avoidance(self, *, incremental: bool = True) -> AvoidanceTable:
        """An empty conflict-avoidance table for these agents (:mod:`.avoidance`)."""
        return AvoidanceTable(self.size, self.goals, incremental=incremental)

    @abstractmethod
    def search(self, agent: int, table: ConstraintTable, cat: ConflictAvoidance | None, w: float | None = None, *,
               budget: Budget | None = None, counter: list[int] | None = None) -> tuple[tuple[int, ...], int, int] | None:
        """``agent``'s path under ``table``, its CAT conflicts and a lower bound on its cost:
        optimal (A*) when ``w`` is None, else within ``w`` of optimal (focal search)."""

    @abstractmethod
    def mdd(self, agent: int, table: ConstraintTable, cost: int) -> Mdd:
        """The MDD of ``agent`` for its optimal ``cost`` under ``table``."""

    @abstractmethod
    def dependent(self, m1: Mdd, m2: Mdd) -> bool:
        """Whether no conflict-free pair of paths exists in two MDDs."""

    @abstractmethod
    def replan_in_mdd(self, mdd: Mdd, table: ConstraintTable, cat: ConflictAvoidance | None,
                      **constraint: Unpack[MddConstraint]) -> tuple[tuple[int, ...], int, Mdd] | None:
        """The fewest-conflict path of ``mdd``'s cost obeying one more constraint (:func:`~.mdd.replan_in_mdd`)."""

    @abstractmethod
    def degree(self, vertex: int) -> int:
        """Number of neighbours of ``vertex`` (corridors are chains of degree 2)."""

    @abstractmethod
    def travel_time(self, agent: int, target: int, table: ConstraintTable, *, blocked: tuple[int, int] | None = None,
                    upper: int = NO_LIMIT, budget: Budget | None = None) -> int:
        """Earliest time ``agent`` can be on ``target`` under ``table`` (``NO_LIMIT`` if not by ``upper``)."""

    def rectangle(self, paths: Sequence[Sequence[int]], a1: int, a2: int, cell: int, t: int, m1: Mdd,
                  m2: Mdd) -> _conflicts.Conflict | None:
        """The rectangle conflict behind a vertex conflict (grids only; :mod:`.rectangle`), or None."""
        return None

    def occupancy(self, paths: Sequence[Sequence[int]]) -> _conflicts.Occupancy:
        return _conflicts.occupancy(paths)

    def conflicts_of(self, occ: _conflicts.Occupancy, lengths: Sequence[int], agent: int,
                     against: Iterable[int] | None = None, *, skip: Sequence[int] = ()) -> list[_conflicts.Conflict]:
        return _conflicts.conflicts_of(occ, lengths, agent, against, skip=skip)


class GraphEnvironment(Environment):
    """Agents on an undirected graph: ``neighbors[v]`` are the vertices one move from ``v``.

    ``distances[a]`` (array-like of the graph's size) is the exact distance of every
    vertex to agent ``a``'s goal, negative where unreachable.
    """

    def __init__(self, neighbors: Sequence[Sequence[int]], starts: Sequence[int], goals: Sequence[int],
                 distances: Iterable[npt.ArrayLike], holds: Sequence[int] | None = None):
        self.size = len(neighbors)
        self.num_agents = len(starts)
        self.starts = [int(s) for s in starts]
        self.goals = [int(g) for g in goals]
        self.holds = [int(x) for x in holds] if holds is not None else [0] * self.num_agents
        self.succ: list[tuple[int, ...]] = [tuple(nb) + (v,) for v, nb in enumerate(neighbors)]
        compact = self.size * max(self.num_agents, 1) > 4_000_000
        self.h: list[Sequence[int]] = []
        for row in distances:
            r = np.asarray(row, dtype=np.int64)
            r = np.where(r < 0, UNREACHABLE_H, r)
            self.h.append(array("i", r.astype(np.int32).tobytes()) if compact else r.tolist())

        self._to: dict[tuple[int, tuple[int, int] | None], list[int]] = {}

    def distance(self, agent: int, vertex: int) -> int:
        return int(self.h[agent][vertex])

    def distances_to(self, target: int, blocked: tuple[int, int] | None = None) -> list[int]:
        """Exact distances from every vertex to ``target`` (BFS, cached), optionally without one edge."""
        key = (target, blocked)
        table = self._to.get(key)
        if table is None:
            bu, bv = blocked if blocked is not None else (-1, -1)
            table = [UNREACHABLE_H] * self.size
            table[target] = 0
            frontier = [target]
            d = 0
            while frontier:
                d += 1
                nxt = []
                for v in frontier:
                    for u in self.succ[v][:-1]:
                        if table[u] == UNREACHABLE_H and not ((u == bu and v == bv) or (u == bv and v == bu)):
                            table[u] = d
                            nxt.append(u)
                frontier = nxt
            if len(self._to) > 4096:
                self._to.clear()
            self._to[key] = table
        return table

    def degree(self, vertex: int) -> int:
        return len(self.succ[vertex]) - 1

    def travel_time(self, agent: int, target: int, table: ConstraintTable, *, blocked: tuple[int, int] | None = None,
                    upper: int = NO_LIMIT, budget: Budget | None = None) -> int:
        h_to = self.distances_to(target, blocked)
        start = self.starts[agent]
        if not (table.vertex or table.edge or table.forbid_from or table.must):  # nothing time-dependent: a shortest path
            d = h_to[start]
            return d if d <= upper else NO_LIMIT
        return earliest_arrival(self.succ, h_to, start, target, table, blocked=blocked, upper=upper, budget=budget)

    def table(self, agent: int, constraints: Iterable[Constraint]) -> ConstraintTable:
        return build_table(self.size, agent, self.goals[agent], constraints,
                           hold=self.holds[agent], start=self.starts[agent])

    def search(self, agent: int, table: ConstraintTable, cat: ConflictAvoidance | None, w: float | None = None, *,
               budget: Budget | None = None, counter: list[int] | None = None) -> tuple[tuple[int, ...], int, int] | None:
        """:func:`~.lowlevel.space_time_search` for ``agent``: ``(path, conflicts, lower bound)``; A* when ``w`` is None."""
        landmarks = landmark_reach(table.must, self.distances_to) if table.must else None
        return space_time_search(self.succ, self.h[agent], self.starts[agent], self.goals[agent], table, cat, w,
                                 budget=budget, counter=counter, landmarks=landmarks)

    def mdd(self, agent: int, table: ConstraintTable, cost: int) -> Mdd:
        return build_mdd(self.succ, self.h[agent], self.starts[agent], self.goals[agent], table, cost)

    def dependent(self, m1: Mdd, m2: Mdd) -> bool:
        return dependent(m1, m2, self.succ)

    def replan_in_mdd(self, mdd: Mdd, table: ConstraintTable, cat: ConflictAvoidance | None,
                      **constraint: Unpack[MddConstraint]) -> tuple[tuple[int, ...], int, Mdd] | None:
        return replan_in_mdd(mdd, self.succ, table, cat, **constraint)


class GridEnvironment(GraphEnvironment):
    """Agents on a 4-connected :class:`~.grid.Grid`; starts and goals as ``(x, y)``."""

    def __init__(self, grid: Grid, starts: Sequence[Sequence[int]], goals: Sequence[Sequence[int]],
                 holds: Sequence[int] | None = None):
        self.grid = grid
        start_ids = [grid.cell_id(c) for c in starts]
        goal_ids = [grid.cell_id(c) for c in goals]
        super().__init__(grid.neighbors, start_ids, goal_ids, grid.distances_to_many(goal_ids), holds)

    def distances_to(self, target: int, blocked: tuple[int, int] | None = None) -> list[int]:
        """As :meth:`GraphEnvironment.distances_to`; without a blocked edge, from the grid's memo."""
        if blocked is not None:
            return super().distances_to(target, blocked)
        key = (target, None)
        table = self._to.get(key)
        if table is None:
            row = self.grid.distances_to(target)
            table = np.where(row < 0, UNREACHABLE_H, row).tolist()
            if len(self._to) > 4096:
                self._to.clear()
            self._to[key] = table
        return table

    def rectangle(self, paths: Sequence[Sequence[int]], a1: int, a2: int, cell: int, t: int, m1: Mdd,
                  m2: Mdd) -> _conflicts.Conflict | None:
        return rectangle_conflict(self.grid.width, paths, a1, a2, cell, t, m1, m2)

    def xy_path(self, path: Sequence[int]) -> list[tuple[int, int]]:
        w = self.grid.width
        return [(v % w, v // w) for v in path]


class SubEnvironment(Environment):
    """Some agents of another environment, with constraints they already carry.

    Used for the two-agent searches of the WDG heuristic: agent ``i`` here is
    ``agents[i]`` there, and ``base`` (constraints in the parent's numbering) is added
    to every table. A ``LENGTH_LE`` on an agent outside the subset closes its goal
    for every agent inside; a ``POSITIVE`` one keeps them off its cells.
    """

    def __init__(self, parent: Environment, agents: Sequence[int], base: Iterable[Constraint]):
        self.parent = parent
        self.agents = list(agents)
        self.num_agents = len(self.agents)
        self.size = parent.size
        self.starts = [parent.starts[a] for a in self.agents]
        self.goals = [parent.goals[a] for a in self.agents]
        self.holds = [parent.holds[a] for a in self.agents]
        local = {a: i for i, a in enumerate(self.agents)}
        self.base: list[Constraint] = []
        for c in base:
            if c.agent in local:
                self.base.append(c._replace(agent=local[c.agent]))
            elif c.kind in EVERYONE:
                self.base.append(c._replace(agent=-1))

    def distance(self, agent: int, vertex: int) -> int:
        return self.parent.distance(self.agents[agent], vertex)

    def degree(self, vertex: int) -> int:
        return self.parent.degree(vertex)

    def travel_time(self, agent: int, target: int, table: ConstraintTable, *, blocked: tuple[int, int] | None = None,
                    upper: int = NO_LIMIT, budget: Budget | None = None) -> int:
        return self.parent.travel_time(self.agents[agent], target, table, blocked=blocked, upper=upper, budget=budget)

    def table(self, agent: int, constraints: Iterable[Constraint]) -> ConstraintTable:
        return build_table(self.size, agent, self.goals[agent], [*self.base, *constraints],
                           hold=self.holds[agent], start=self.starts[agent])

    def search(self, agent: int, table: ConstraintTable, cat: ConflictAvoidance | None, w: float | None = None, *,
               budget: Budget | None = None, counter: list[int] | None = None) -> tuple[tuple[int, ...], int, int] | None:
        return self.parent.search(self.agents[agent], table, cat, w, budget=budget, counter=counter)

    def mdd(self, agent: int, table: ConstraintTable, cost: int) -> Mdd:
        return self.parent.mdd(self.agents[agent], table, cost)

    def dependent(self, m1: Mdd, m2: Mdd) -> bool:
        return self.parent.dependent(m1, m2)

    def replan_in_mdd(self, mdd: Mdd, table: ConstraintTable, cat: ConflictAvoidance | None,
                      **constraint: Unpack[MddConstraint]) -> tuple[tuple[int, ...], int, Mdd] | None:
        return self.parent.replan_in_mdd(mdd, table, cat, **constraint)

    def rectangle(self, paths: Sequence[Sequence[int]], a1: int, a2: int, cell: int, t: int, m1: Mdd,
                  m2: Mdd) -> _conflicts.Conflict | None:
        return self.parent.rectangle(paths, a1, a2, cell, t, m1, m2)
