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
heuristic, bounded below by the step the goal's last safe interval opens (no arrival is
earlier: a robot that must wait for its goal walks there and waits instead of the search
reaching every cell it could wait on); ties to the smaller distance, then the insertion order:
deterministic. The later safe intervals of a neighbour are pushed lazily, one at a time, so a
cell many robots cross costs only the intervals the search needs. Complexity: O(S log S) for
S (cell, interval) states reached, each expanded again only when reached strictly earlier.

The search runs compiled (``_sipp.c``: the same states, keys, tie-breaks and pruning, so the
same path; about 5× faster, measured on the 1,000-robot plans of ``docs/schedule.md``) where the
install had a C compiler, and as the Python below otherwise; the tests hold the two to the same
paths and both to a breadth-first search over every cell and step. A change to the search is
made in both, and ``pip install -e .`` (``bash scripts/test`` does it) rebuilds the extension.

:func:`sipp` returns the cells of the path, one per time step from ``t0`` (the start cell at
``t0``) to the final arrival, or None when the goal cannot be reached with the others' paths
as they are (a goal someone rests on for ever, or one walled in by resting agents).
"""

from __future__ import annotations

import heapq
import time
from bisect import bisect_left
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np
import numpy.typing as npt

from .reservations import FOREVER, Reservations

try:  # the same search compiled (_sipp.c, built with the package where there is a C compiler)
    from . import _sipp

    COMPILED = True
except ImportError:  # pragma: no cover - a build without a compiler: the Python search below
    COMPILED = False
"""Whether :func:`sipp` runs the compiled search (it returns the same paths as the Python one)."""
_KEYS: dict[int, list[int]] = {}  # the cells 0 … size − 1 as objects, for the compiled search's dict lookups


class SippStopped(Exception):
    """The search passed its deadline or was cancelled (``reason``: ``time_limit`` or ``cancel``)."""

    def __init__(self, reason: str):
        super().__init__(reason)
        self.reason = reason


def sipp(neighbors: Sequence[Sequence[int]], table: Reservations, start: int, t0: int, goal: int,
         h: npt.NDArray[np.integer[Any]] | Sequence[int], *, deadline: float | None = None,
         cancel: Callable[[], bool] | None = None, stats: dict[str, int] | None = None,
         clock: Callable[[], float] = time.perf_counter, compiled: bool | None = None) -> list[int] | None:
    """The path of one agent from ``start`` at time ``t0`` to ``goal`` (see the module docstring).

    ``neighbors[v]``: the free cells one move from v; ``table``: the other agents' reservations
    (the agent's own future must already be released); ``h[v]``: the exact distance from v to
    the goal (negative: unreachable). ``start`` must be free at ``t0``. Raises
    :class:`SippStopped` at the deadline or on cancel (polled at the first expansion and every 2048 after).
    ``compiled``: run the compiled search (None: where it was built, :data:`COMPILED`) or the Python one.
    """
    res_starts, res_ends, agents = table.starts, table.ends, table.agents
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
    size = len(neighbors)
    ready = ge[-1] + 1 if ge else 0
    if compiled or (compiled is None and COMPILED):
        if not COMPILED:
            raise RuntimeError("sipp: the compiled search was not built (a C compiler is needed at install)")
        keys = _KEYS.get(size)
        if keys is None:
            keys = _KEYS[size] = list(range(size))
        dist: npt.NDArray[np.int32] = np.ascontiguousarray(h, dtype=np.int32)  # (no copy of the grid's own)
        cells, n, stopped = _sipp.search(neighbors if isinstance(neighbors, list) else list(neighbors), res_starts,
                                         res_ends, agents, keys, start, t0, goal, dist, ready, k0, deadline, clock, cancel)
        if stats is not None:
            stats["expanded"] = stats.get("expanded", 0) + n
        if stopped:
            raise SippStopped("time_limit" if stopped == 1 else "cancel")
        return cells
    hl = h.tolist() if isinstance(h, np.ndarray) else list(h)
    # No path ends before the goal's last safe interval opens (``ready``), so a state's key is
    # max(t + h, ready): still a lower bound of the arrival, and consistent; ties go to the
    # smaller h. Without the bound (t + h ≥ ready) this is A* deeper first; with it, the search
    # goes straight to the goal to wait there instead of reaching every state that could also
    # wait. In such a tie a state can be reached late before it is reached early, so a state is
    # expanded again when it is reached earlier, and paths are read from immutable nodes
    # (cell, time, parent node), never from a state's latest parent.
    best: dict[int, int] = {start + size * k0: t0}  # a state (cell v, safe interval k) is v + size·k
    node_cell, node_time, node_parent = [start], [t0], [-1]
    heap: list[tuple[int, ...]] = [(max(t0 + h0, ready), h0, -t0, 0, start, k0, 0, -1, 0, 0, 0, 0)]
    counter = 0
    expanded = 0
    push, pop = heapq.heappush, heapq.heappop

    def move(u_node: int, g: int, latest: int, next_u: int, next_u_agent: int, v: int, k: int, hv: int) -> None:
        """Arrive on v in its safe interval k or, failing that, in a later one; the intervals
        after the first that works are pushed as one lazy continuation (so a move out of an
        interval that never ends does not push every later interval of v). ``u_node``: the node
        the agent leaves, reached at ``g``; ``latest``: the last step the move may arrive (u's
        interval ends one before); ``next_u``/``next_u_agent``: who enters u after its interval,
        and when (a swap with it is refused)."""
        nonlocal counter
        vs, ve = res_starts.get(v, empty), res_ends.get(v, empty)
        n = len(vs)
        g1 = g + 1
        while k <= n:
            lo = ve[k - 1] + 1 if k > 0 else 0
            if lo > latest:
                return
            hi = vs[k] - 1 if k < n else FOREVER
            t = g1 if g1 > lo else lo
            if t <= hi and t <= latest and not (t == next_u and k > 0 and lo == t
                                                and agents[v][k - 1] == next_u_agent):  # a swap
                key = v + size * k
                if t < best.get(key, FOREVER):
                    best[key] = t
                    node_cell.append(v)
                    node_time.append(t)
                    node_parent.append(u_node)
                    counter += 1
                    f = t + hv
                    push(heap, (f if f > ready else ready, hv, -t, counter, v, k, len(node_cell) - 1, -1, 0, 0, 0, 0))
                if k < n:
                    lo2 = ve[k] + 1
                    if lo2 <= latest:
                        t2 = g1 if g1 > lo2 else lo2
                        counter += 1
                        f = t2 + hv
                        push(heap, (f if f > ready else ready, hv, -t2, counter, v, k + 1, -1, u_node, g, latest, next_u,
                                    next_u_agent))
                return
            k += 1

    while heap:
        _, _, ng, _, u, ku, node, cu, cg, clatest, cnext, cagent = pop(heap)
        if cu >= 0:  # a lazy continuation: u's interval ku and later ones, from node cu at cg
            move(cu, cg, clatest, cnext, cagent, u, ku, hl[u])
            continue
        g = -ng
        if best.get(u + size * ku, FOREVER) < g:
            continue  # reached earlier since: that node is (or was) expanded
        expanded += 1
        if expanded & 2047 == 1:
            if deadline is not None and clock() >= deadline:
                raise SippStopped("time_limit")
            if cancel is not None and cancel():
                raise SippStopped("cancel")
        us = res_starts.get(u, empty)
        if ku < len(us):
            next_u, next_u_agent = us[ku], agents[u][ku]
            latest = next_u  # u is free until next_u − 1: the move may arrive at next_u
        else:
            if u == goal:
                if stats is not None:
                    stats["expanded"] = stats.get("expanded", 0) + expanded
                return _path(node, node_cell, node_time, node_parent, t0)
            next_u, next_u_agent, latest = FOREVER, -1, FOREVER
        g2 = g + 2
        for v in neighbors[u]:
            hv = hl[v]
            if hv >= 0:
                move(node, g, latest, next_u, next_u_agent, v, bisect_left(res_starts.get(v, empty), g2), hv)
    if stats is not None:
        stats["expanded"] = stats.get("expanded", 0) + expanded
    return None


def _path(end: int, cells_of: list[int], times: list[int], parents: list[int], t0: int) -> list[int]:
    """Cells per time step from ``t0`` to the arrival of node ``end``, along its parents (waits filled in)."""
    hops: list[tuple[int, int]] = []  # (cell, arrival time), last first
    node = end
    while node >= 0:
        hops.append((cells_of[node], times[node]))
        node = parents[node]
    hops.reverse()
    cells = [hops[0][0]]
    for cell, arrive in hops[1:]:
        while t0 + len(cells) < arrive:
            cells.append(cells[-1])
        cells.append(cell)
    return cells


__all__ = ["COMPILED", "SippStopped", "sipp"]
