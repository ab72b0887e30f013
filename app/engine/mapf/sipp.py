"""Safe Interval Path Planning: one agent's fastest path around the others' reserved paths.

Phillips & Likhachev, "SIPP: Safe interval path planning for dynamic environments", ICRA 2011.
A state is a cell and one of its **safe intervals** (a maximal run of time steps in which no
other agent is on the cell, :class:`~.reservations.Reservations`); its value is the earliest
time the agent can be there. Moving from cell u (safe until ``b_u``) to a neighbour v arrives at
the earliest ``t ≥ g + 1`` inside a safe interval of v with ``t − 1 ≤ b_u`` (the agent waits on
u until it can go); so waiting is never a state of its own and the search is finite. A move
that would swap places with another agent (it comes from v to u at the same step) is refused.

The path ends when the agent reaches its goal in the goal's **last** safe interval (one that
never ends): it then rests there for ever, as every agent of a lifelong plan does until its
next goal. A* with the exact distance to the goal as the
heuristic (consistent), ties to the larger time (deeper first), then the insertion order:
deterministic. The later safe intervals of a neighbour are pushed lazily, one at a time, so a
cell many robots cross costs only the intervals the search needs. Complexity: O(S log S) for
S (cell, interval) states reached.

:func:`sipp` returns the cells of the path, one per time step from ``t0`` (the start cell at
``t0``) to the final arrival, or None when the goal cannot be reached with the others' paths
as they are (a goal someone rests on for ever, or one walled in by resting agents).
"""

from __future__ import annotations

import heapq
import time
from bisect import bisect_left
from collections.abc import Callable, Sequence

import numpy as np

from .reservations import FOREVER, Reservations


class SippStopped(Exception):
    """The search passed its deadline or was cancelled (``reason``: ``time_limit`` or ``cancel``)."""

    def __init__(self, reason: str):
        super().__init__(reason)
        self.reason = reason


def _gap(starts: list[int], ends: list[int], k: int) -> tuple[int, int]:
    """The k-th safe interval of a cell whose reserved intervals are ``starts``/``ends``."""
    lo = ends[k - 1] + 1 if k > 0 else 0
    hi = starts[k] - 1 if k < len(starts) else FOREVER
    return lo, hi


def sipp(neighbors: Sequence[Sequence[int]], table: Reservations, start: int, t0: int, goal: int,
         h: np.ndarray | Sequence[int], *, deadline: float | None = None,
         cancel: Callable[[], bool] | None = None, stats: dict[str, int] | None = None) -> list[int] | None:
    """The path of one agent from ``start`` at time ``t0`` to ``goal`` (see the module docstring).

    ``neighbors[v]``: the free cells one move from v; ``table``: the other agents' reservations
    (the agent's own future must already be released); ``h[v]``: the exact distance from v to
    the goal (negative: unreachable). ``start`` must be free at ``t0``. Raises
    :class:`SippStopped` at the deadline or on cancel (polled at the first expansion and every 2048 after).
    """
    res_starts, res_ends = table.starts, table.ends
    empty: list[int] = []
    gs, ge = res_starts.get(goal, empty), res_ends.get(goal, empty)
    if gs and ge[-1] >= FOREVER:
        return None  # someone rests on the goal for ever
    h0 = int(h[start])
    if h0 < 0:
        return None
    ss, se = res_starts.get(start, empty), res_ends.get(start, empty)
    k0 = bisect_left(se, t0)  # the first reserved interval ending at or after t0
    if k0 < len(ss) and ss[k0] <= t0:
        raise ValueError(f"sipp: the start cell {start} is taken at time {t0}")
    best: dict[tuple[int, int], int] = {(start, k0): t0}
    parent: dict[tuple[int, int], tuple[int, int, int]] = {}
    heap: list[tuple[int, ...]] = [(t0 + h0, -t0, 0, start, k0, -1, 0, 0)]
    counter = 0
    expanded = 0
    push, pop = heapq.heappush, heapq.heappop
    agents = table.agents

    def move(u: int, ku: int, g: int, v: int, k: int, hv: int) -> None:
        """Arrive on v in its safe interval k or, failing that, in a later one; the intervals
        after the first that works are pushed as one lazy continuation (so a move out of an
        interval that never ends does not push every later interval of v)."""
        nonlocal counter
        us = res_starts.get(u, empty)
        bu = _gap(us, res_ends.get(u, empty), ku)[1]
        latest = bu + 1 if bu < FOREVER else FOREVER  # the last time step the move may arrive
        next_u_start = us[ku] if ku < len(us) else FOREVER  # when someone enters u after this gap
        vs, ve = res_starts.get(v, empty), res_ends.get(v, empty)
        while k <= len(vs):
            lo, hi = _gap(vs, ve, k)
            if lo > latest:
                return
            t = g + 1 if g + 1 > lo else lo
            if t <= hi and t <= latest and not (t == next_u_start and k > 0 and ve[k - 1] == t - 1
                                                and agents[v][k - 1] == agents[u][ku]):  # a swap
                key = (v, k)
                if t < best.get(key, FOREVER):
                    best[key] = t
                    parent[key] = (u, ku, g)
                    counter += 1
                    push(heap, (t + hv, -t, counter, v, k, -1, 0, 0))
                if k < len(vs):
                    lo2 = _gap(vs, ve, k + 1)[0]
                    if lo2 <= latest:
                        counter += 1
                        push(heap, (max(g + 1, lo2) + hv, -max(g + 1, lo2), counter, v, k + 1, u, ku, g))
                return
            k += 1

    while heap:
        f, ng, _, v0, k0_, cu, cku, cg = pop(heap)
        if cu >= 0:  # a lazy continuation: v0's interval k0_ and later ones, from (cu, cku) at cg
            move(cu, cku, cg, v0, k0_, int(h[v0]))
            continue
        u, ku, g = v0, k0_, -ng
        if best.get((u, ku), FOREVER) < g:
            continue
        expanded += 1
        if expanded & 2047 == 1:
            if deadline is not None and time.perf_counter() >= deadline:
                raise SippStopped("time_limit")
            if cancel is not None and cancel():
                raise SippStopped("cancel")
        if u == goal and _gap(res_starts.get(u, empty), res_ends.get(u, empty), ku)[1] >= FOREVER:
            if stats is not None:
                stats["expanded"] = stats.get("expanded", 0) + expanded
            return _path((u, ku), g, parent, start, t0)
        for v in neighbors[u]:
            hv = int(h[v])
            if hv >= 0:
                move(u, ku, g, v, bisect_left(res_starts.get(v, empty), g + 2), hv)
    if stats is not None:
        stats["expanded"] = stats.get("expanded", 0) + expanded
    return None


def _path(end: tuple[int, int], t_end: int, parent: dict[tuple[int, int], tuple[int, int, int]],
          start: int, t0: int) -> list[int]:
    """Cells per time step from ``t0`` to ``t_end`` along the parent links (waits filled in)."""
    hops: list[tuple[int, int]] = []  # (cell, arrival time), last first
    key, t = end, t_end
    while True:
        hops.append((key[0], t))
        if key not in parent:
            break
        u, ku, g = parent[key]
        key, t = (u, ku), g
    hops.reverse()
    cells: list[int] = []
    for cell, arrive in hops:
        if not cells:
            cells.append(cell)
            continue
        while t0 + len(cells) < arrive:
            cells.append(cells[-1])
        cells.append(cell)
    if cells[0] != start:  # cannot happen: the first hop is the start state
        raise AssertionError("sipp: the path does not begin at the start")
    return cells


__all__ = ["SippStopped", "sipp"]
