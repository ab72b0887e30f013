"""Multi-valued decision diagrams: every cost-optimal path of one agent, by level.

The MDD of an agent with cost ``c`` under its constraints (Sharon et al., AIJ 2013;
used for conflict classification by Boyarski et al., IJCAI 2015) has level ``t``
= the cells the agent can be on at time ``t`` on *some* valid path whose final
arrival is exactly ``c``. Level ``c`` is ``{goal}``; level ``c - 1`` never holds the goal
(the path must *enter* the goal at ``c``). A level with one cell is a *singleton*:
every optimal path is there at that time, so a constraint on it raises the
agent's cost — the test behind cardinal conflicts.

Built by a forward sweep bounded by the exact distance heuristic
(``t + h[v] ≤ c``) and a backward sweep that keeps cells with a child:
O(Σ level widths × degree).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import TypedDict

from .avoidance import ConflictAvoidance
from .constraints import ConstraintTable


@dataclass(slots=True)
class Mdd:
    """``levels[t]``: frozenset of cells; ``singles[t]``: the cell if the level is a singleton, else -1."""

    cost: int
    levels: list[frozenset[int]]
    singles: list[int]
    table: ConstraintTable

    def single_at(self, t: int) -> int:
        """The singleton cell at ``t`` (the goal for every ``t ≥ cost``), or -1."""
        return self.singles[t if t < self.cost else self.cost]

    def cells_at(self, t: int) -> frozenset[int]:
        return self.levels[t] if t <= self.cost else self.levels[-1]

    @property
    def width(self) -> int:
        return sum(len(level) for level in self.levels)


def build_mdd(
    succ: Sequence[Sequence[int]],
    h: Sequence[int],
    start: int,
    goal: int,
    table: ConstraintTable,
    cost: int,
) -> Mdd:
    """The MDD of the agent going ``start`` → ``goal`` with final arrival exactly ``cost``.

    ``cost`` must be the agent's optimal cost under ``table`` (then no level is empty).
    """
    size = len(succ)
    vertex, edge, forbid, must = table.vertex, table.edge, table.forbid_from, table.must
    ctime = table.horizon
    forward: list[set[int]] = [{start}]
    cur = forward[0]
    for t in range(1, cost + 1):
        rem = cost - t
        nxt: set[int] = set()
        constrained = t <= ctime
        base = t * size
        only = must.get(t, -1) if must else -1
        for v in cur:
            for u in succ[v]:
                if u in nxt or h[u] > rem:
                    continue
                if constrained:
                    if only != -1 and u != only:
                        continue
                    if base + u in vertex:
                        continue
                    if edge and u != v and (base + v) * size + u in edge:
                        continue
                if forbid:
                    t0 = forbid.get(u)
                    if t0 is not None and t >= t0:
                        continue
                nxt.add(u)
        if t == cost - 1:
            nxt.discard(goal)
        forward.append(nxt)
        cur = nxt
    levels: list[frozenset[int]] = [frozenset()] * (cost + 1)
    levels[cost] = frozenset(forward[cost] & {goal})
    for t in range(cost - 1, -1, -1):
        below = levels[t + 1]
        base = (t + 1) * size
        check_edges = bool(edge) and t + 1 <= ctime
        keep = set()
        for v in forward[t]:
            for u in succ[v]:
                if u in below and not (check_edges and u != v and (base + v) * size + u in edge):
                    keep.add(v)
                    break
        levels[t] = frozenset(keep)
    singles = [next(iter(level)) if len(level) == 1 else -1 for level in levels]
    return Mdd(cost, levels, singles, table)


DEPENDENCY_PAIR_LIMIT = 4096  # pairs of cells to start from, and states per meeting level, before giving up


def dependent(m1: Mdd, m2: Mdd, succ: Sequence[Sequence[int]]) -> bool:
    """Whether two agents cannot both follow cost-optimal paths without a conflict.

    Searches the merged MDD (pairs of cells, no vertex conflict, no swap, each agent
    staying on its goal after its own cost); the agents are *dependent* (Li et al.,
    IJCAI 2019, DG) when no pair gets through. Only the levels where the two MDDs can
    meet are searched: before the first level that shares a cell (or allows a swap)
    every pair of cells is reachable without a conflict (each MDD cell lies on an
    optimal path), after the last one every surviving pair goes on to the goals. The
    search is depth-first, so an independent pair (the usual answer) is settled by
    one pair of paths. More than ``DEPENDENCY_PAIR_LIMIT`` starting pairs, or states
    per meeting level, answers "independent": an under-estimate, so the DG/WDG
    heuristic stays admissible (wide MDDs of long paths on open maps are rarely
    dependent anyway).
    """
    size = len(succ)
    depth = max(m1.cost, m2.cost)
    meet = [t for t in range(depth + 1) if not m1.cells_at(t).isdisjoint(m2.cells_at(t))
            or (t > 0 and not m1.cells_at(t - 1).isdisjoint(m2.cells_at(t))
                and not m2.cells_at(t - 1).isdisjoint(m1.cells_at(t)))]
    if not meet:
        return False
    first, last = meet[0], meet[-1]
    if first == 0:
        return True  # both start on one cell: cannot happen for distinct starts
    before1, before2 = m1.cells_at(first - 1), m2.cells_at(first - 1)
    if len(before1) * len(before2) > DEPENDENCY_PAIR_LIMIT:
        return False
    e1, e2 = m1.table.edge, m2.table.edge
    moves1: dict[tuple[int, int], list[int]] = {}
    moves2: dict[tuple[int, int], list[int]] = {}

    def step(m: Mdd, edges: set[int], cache: dict[tuple[int, int], list[int]], v: int, t: int) -> list[int]:
        out = cache.get((v, t))
        if out is None:
            here, base = m.cells_at(t), t * size
            out = cache[(v, t)] = [u for u in succ[v] if u in here and not (edges and u != v and (base + v) * size + u in edges)]
        return out

    budget = DEPENDENCY_PAIR_LIMIT * (last - first + 1)
    seen: set[tuple[int, int, int]] = set()
    stack = [(first - 1, a, b) for a in before1 for b in before2]
    while stack:
        t, a, b = stack.pop()
        if t == last:
            return False  # a conflict-free pair of paths through every meeting level
        nt = t + 1
        for u in step(m1, e1, moves1, a, nt):
            for v in step(m2, e2, moves2, b, nt):
                if u != v and not (u == b and v == a) and (nt, u, v) not in seen:
                    seen.add((nt, u, v))
                    stack.append((nt, u, v))
        if len(seen) > budget:
            return False
    return True


class MddConstraint(TypedDict, total=False):
    """The one more constraint of :func:`replan_in_mdd` (its keyword arguments)."""

    vertex: tuple[int, int] | None
    vertices: Sequence[tuple[int, int]]
    edge: tuple[int, int, int] | None
    closed_from: tuple[int, int] | None
    closed_range: tuple[int, int, int] | None


def replan_in_mdd(
    mdd: Mdd,
    succ: Sequence[Sequence[int]],
    table: ConstraintTable,
    cat: ConflictAvoidance | None,
    *,
    vertex: tuple[int, int] | None = None,
    vertices: Sequence[tuple[int, int]] = (),
    edge: tuple[int, int, int] | None = None,
    closed_from: tuple[int, int] | None = None,
    closed_range: tuple[int, int, int] | None = None,
) -> tuple[tuple[int, ...], int, Mdd] | None:
    """The fewest-conflict path of the MDD's cost that obeys one more constraint, or None.

    The cost-``c`` paths under the old constraints plus one more are exactly the
    MDD's paths that avoid it (``vertex=(cell, t)``, ``edge=(from, to, t)`` or
    ``closed_from=(cell, t0)``, another agent's goal, or ``closed_range=(cell, t1, t2)``). A dynamic program over the
    levels picks the one with fewest CAT conflicts (the objective of the A*
    tie-breaking, finishing conflicts included) and returns it with the pruned MDD
    (whose ``table`` is ``table``). None means the cost must rise. O(Σ |level| · degree).
    """
    cost = mdd.cost
    size = len(succ)
    singles = mdd.singles
    levels = mdd.levels
    drop_at: dict[int, set[int]] = {}  # level -> cells removed there
    for v, t in ([vertex] if vertex is not None else []) + list(vertices):
        if t > cost:
            if v == singles[cost]:
                return None  # the goal is taken after arrival: the agent must arrive later
            continue
        if singles[t] == v:
            return None  # on every optimal path: the cost must rise
        if v in levels[t]:
            drop_at.setdefault(t, set()).add(v)
    if closed_from is not None:
        closed_range = (closed_from[0], closed_from[1], cost)
    closed_cell, closed_t, closed_until = closed_range if closed_range is not None else (-1, cost + 1, -1)
    if closed_range is not None and any(singles[t] == closed_cell for t in range(closed_t, min(closed_until, cost) + 1)):
        return None
    bad_move = None
    if edge is not None:
        u, v, t = edge
        if t <= cost:
            if singles[t - 1] == u and singles[t] == v:
                return None
            bad_move = (t, u, v)
    old_edges = mdd.table.edge
    if cat is not None:
        occ, chor, final, moves = cat.occ, cat.horizon, cat.final, cat.moves
    # forward: best[cell] = (conflicts, parent cell) per level
    best: list[dict[int, tuple[int, int]]] = [{} for _ in range(cost + 1)]
    for s in levels[0]:
        best[0][s] = (0, -1)
    for t in range(1, cost + 1):
        here = levels[t]
        dropped = drop_at.get(t, ())
        closed = closed_cell if closed_t <= t <= closed_until else -1
        bmu, bmv = (bad_move[1], bad_move[2]) if bad_move is not None and bad_move[0] == t else (-1, -1)
        prev = best[t - 1]
        cur = best[t]
        base = t * size
        for u, (cu, _) in prev.items():
            for v in succ[u]:
                if v not in here or v in dropped or v == closed:
                    continue
                if u != v and old_edges and (base + u) * size + v in old_edges:
                    continue
                if u == bmu and v == bmv:
                    continue
                c = cu
                if cat is not None:
                    if t < chor:
                        c += occ[base + v]
                        if u != v and moves:
                            mk = ((t - 1) * size + u) * size + v
                            if mk in moves:
                                c += 1
                    else:
                        c += final[v]
                old = cur.get(v)
                if old is None or c < old[0] or (c == old[0] and u < old[1]):
                    cur[v] = (c, u)
        if not cur:
            return None
    goal = next(iter(mdd.levels[cost]))
    if goal not in best[cost]:
        return None
    conflicts = best[cost][goal][0]
    if cat is not None and cat.goal_times:
        from bisect import bisect_right

        conflicts += len(cat.goal_times) - bisect_right(cat.goal_times, cost)
    path = [goal]
    for t in range(cost, 0, -1):
        path.append(best[t][path[-1]][1])
    path.reverse()
    # the child's MDD: cells reachable forward (best) and backward
    new_levels: list[frozenset[int]] = [frozenset()] * (cost + 1)
    new_levels[cost] = frozenset((goal,))
    for t in range(cost - 1, -1, -1):
        below = new_levels[t + 1]
        base = (t + 1) * size
        bmu, bmv = (bad_move[1], bad_move[2]) if bad_move is not None and bad_move[0] == t + 1 else (-1, -1)
        keep = set()
        for u in best[t]:
            for v in succ[u]:
                if v in below and not (u != v and old_edges and (base + u) * size + v in old_edges) \
                        and not (u == bmu and v == bmv):
                    keep.add(u)
                    break
        new_levels[t] = frozenset(keep)
    singles = [next(iter(level)) if len(level) == 1 else -1 for level in new_levels]
    return tuple(path), conflicts, Mdd(cost, new_levels, singles, table)
