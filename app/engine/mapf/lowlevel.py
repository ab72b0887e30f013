"""The low level of CBS and ECBS: one agent's path in space-time under constraints.

States are ``(cell, t)`` packed into one int; the open list is a ``heapq`` of ints
whose high bits are the sort key, so no object is made per state.

*Semantics.* Moves are the listed successors of a cell plus waiting. An agent's
path ends at its *final arrival*: it enters its goal at time ``t`` (by a move, or
``t = 0`` when it starts there) and stays for ever. It may end only when
``earliest_finish ≤ t ≤ latest_finish`` (:class:`~.constraints.ConstraintTable`), so an
agent never "finishes" before a later constraint on its goal. A state reached by
waiting on the goal cannot end the path (that arrival happened earlier), it must
leave and come back; such states are kept apart from the others.

*Heuristic.* ``h[v]`` is the exact distance from ``v`` to the goal (reverse BFS,
:meth:`~.grid.Grid.distances_from`), tightened to ``max(t + h[v], earliest_finish)``
and to ``t + 2`` for a wait on the goal; it stays consistent.

*Time collapse.* Past ``tm`` (one after the last constrained time and the end of the
other agents' paths) nothing depends on time, so states ``(v, t ≥ tm)`` share one
closed entry per cell: the search is finite, and an impossible constraint set is
reported (``None``) instead of looping.

*Tie-breaking* (:func:`space_time_astar`): lower ``f``, then fewer conflicts with
the other agents' current paths (the conflict-avoidance table, CAT, :mod:`.avoidance`),
then larger ``g`` (deeper first), then the state id: deterministic. Finishing on the
goal while another agent will later pass over it counts those future conflicts too.

:func:`focal_search` is the ECBS low level (Barer et al., SoCS 2014): among open
states with ``f ≤ w · f_min`` it expands the one with fewest conflicts; it returns
the path and ``f_min``, a lower bound on the agent's optimal cost.

*One routine.* Both are :func:`space_time_search`: A* is the focal search whose
focal list holds exactly the states of the least ``f`` (``w = 1``), so one expansion
loop serves both; only the focal bookkeeping (live entries per ``f``, to know
``f_min``) is skipped for A*. Closed states are marked with the time they were
expanded at: a time-collapsed state reached again earlier is expanded again (focal
search needs it for its bound; A*'s order never produces it).
"""

from __future__ import annotations

import time
from bisect import bisect_right
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from heapq import heapify, heappop, heappush

from .avoidance import ConflictAvoidance
from .constraints import NO_LIMIT, ConstraintTable

CONFLICT_BITS = 20
CONFLICT_CAP = (1 << CONFLICT_BITS) - 1
CHECK_EVERY = 1024


class SearchStopped(Exception):
    """Raised inside a search when the deadline passed or cancellation was asked."""

    def __init__(self, reason: str):
        super().__init__(reason)
        self.reason = reason


@dataclass(slots=True)
class Budget:
    """Cooperative limits polled by every search: a deadline and a cancel callback."""

    deadline: float | None = None
    cancel: Callable[[], bool] | None = None
    node_limit: int | None = None

    def check(self) -> None:
        if self.deadline is not None and time.perf_counter() >= self.deadline:
            raise SearchStopped("time_limit")
        if self.cancel is not None and self.cancel():
            raise SearchStopped("cancel")


def _reconstruct(parent: dict[int, int], s: int, size: int) -> tuple[int, ...]:
    cells = []
    while s != -1:
        cells.append(s % size)
        s = parent[s]
    cells.reverse()
    return tuple(cells)


def space_time_search(
    succ: Sequence[Sequence[int]],
    h: Sequence[int],
    start: int,
    goal: int,
    table: ConstraintTable,
    cat: ConflictAvoidance | None = None,
    w: float | None = None,
    *,
    f_limit: int = NO_LIMIT,
    budget: Budget | None = None,
    counter: list[int] | None = None,
    landmarks: dict[int, tuple[int, Sequence[int]]] | None = None,
) -> tuple[tuple[int, ...], int, int] | None:
    """A path (cell ids, one per time step until final arrival), its CAT conflicts and a lower bound.

    ``w is None``: A*, the path is optimal and the bound is its cost. ``w ≥ 1``: focal
    search, cost ≤ ``w`` × optimal, the bound is ``f_min`` (see the module doc).
    ``succ[v]``: the cells one step from ``v``, including ``v`` itself (waiting). Returns
    ``None`` when no path satisfies ``table`` with cost ≤ ``f_limit``. ``counter[0]`` is
    increased by the number of expansions. ``table.must`` (positive constraints, holds)
    is obeyed; ``landmarks[t] = (t_l, dist)`` (the next landmark at or after ``t`` and exact
    distances to its cell, :func:`landmark_reach`) prunes states that cannot reach it in time.
    """
    size = len(succ)
    vertex, edge, forbid = table.vertex, table.edge, table.forbid_from
    must = table.must
    if must and must.get(0, start) != start:
        return None
    earliest = table.earliest_finish
    latest = min(table.latest_finish, f_limit)
    ctime = table.horizon
    if cat is not None:
        occ, chor, final, moves, gtimes = cat.occ, cat.horizon, cat.final, cat.moves, cat.goal_times
    else:
        occ, chor, final, moves, gtimes = b"", 0, b"", {}, []
    use_cat = cat is not None
    focal = w is not None
    wf = 1.0 if w is None else w  # the focal weight (read only when focal)
    tm = max(ctime, chor) + 1
    span = (tm + 1) * size
    wait_goal = span  # offset of "on the goal by waiting" states
    terminal = 2 * span  # offset of "finish here" entries
    tmax = tm + 2 * size + 4
    SB = (3 * span).bit_length()
    TB = tmax.bit_length()
    FB = (tmax + 2 * size + 8).bit_length() if focal else 0
    SHT, SHF = SB, SB + TB
    SHC = SHF + FB
    smask, tmask, fmask = (1 << SB) - 1, (1 << TB) - 1, (1 << FB) - 1
    f0 = h[start]
    if f0 < earliest:
        f0 = earliest
    if f0 > latest or earliest > latest:
        return None
    # OPEN: `heap` holds the entries with f ≤ bound (keys: conflicts, [f,] larger t, state),
    # `later[f]` the others. A*: bound = the current f. Focal: bound = w · f_min, and
    # fcount[f] counts the live entries per f (f_min is its least key).
    bound = int(wf * f0 + 1e-9) if focal else f0
    heap = [((f0 << SHF) if focal else 0) | (tmax << SHT) | start]
    later: dict[int, list[int]] = {}
    fcount: dict[int, int] = {f0: 1}
    f_min = f0
    parent = {start: -1}
    # best[s]: (t << CONFLICT_BITS | conflicts) of the best entry pushed for s; ~t once expanded at t
    best = {start: 0}
    get = best.get
    expansions = 0
    old: int | None  # a state's entry in best (None: a successor not pushed yet)
    try:
        while True:
            if focal:
                # f_min is refreshed only here, after the last expansion's successors are
                # counted: a popped state's children may share its f.
                if f_min not in fcount and fcount:
                    f_min = min(fcount)
                    new_bound = int(wf * f_min + 1e-9)
                    if new_bound > bound:
                        for fv in [fv for fv in later if fv <= new_bound]:
                            for entry in later.pop(fv):
                                heappush(heap, entry)
                        bound = new_bound
                if not heap:
                    return None
            elif not heap:
                if not later:
                    return None
                bound = min(later)
                if bound > latest:
                    return None
                heap = later.pop(bound)
                heapify(heap)
            key = heappop(heap)
            s = key & smask
            t = tmax - ((key >> SHT) & tmask)
            c = key >> SHC
            if focal:
                fk = (key >> SHF) & fmask
                left = fcount[fk] - 1
                if left:
                    fcount[fk] = left
                else:
                    del fcount[fk]
            old = best[s]
            if old < 0:
                if ~old <= t:
                    continue  # expanded already, at this time or earlier
            elif focal and old != ((t << CONFLICT_BITS) | (c if c < CONFLICT_CAP else CONFLICT_CAP)):
                continue  # superseded (focal only: in A* an entry popped before a better one is
                # expanded once more than needed, and the better one, earlier, re-opens the state)
            best[s] = ~t
            if s >= terminal:
                return _reconstruct(parent, s - terminal, size), c, _bound(focal, t, fcount)
            expansions += 1
            if budget is not None and not expansions & (CHECK_EVERY - 1):
                budget.check()
            v = s % size
            if v == goal and s < wait_goal and earliest <= t <= latest:
                extra = len(gtimes) - bisect_right(gtimes, t) if gtimes else 0
                if extra == 0:
                    return _reconstruct(parent, s, size), c, _bound(focal, t, fcount)
                ts = s + terminal
                nc = c + extra
                parent[ts] = s
                best[ts] = (t << CONFLICT_BITS) | (nc if nc < CONFLICT_CAP else CONFLICT_CAP)
                entry = (nc << SHC) | ((tmax - t) << SHT) | ts
                if focal:
                    entry |= t << SHF
                    fcount[t] = fcount.get(t, 0) + 1
                if t <= bound:
                    heappush(heap, entry)
                else:
                    later.setdefault(t, []).append(entry)
            nt = t + 1
            if nt > latest:
                continue
            base = (nt if nt < tm else tm) * size
            constrained = nt <= ctime
            nbase = nt * size
            counted = nt < chor
            tkey = (tmax - nt) << SHT
            mkey = (t * size + v) * size if moves else -1
            for u in succ[v]:
                if u == v and v == goal:
                    f = nt + 2
                    ns = base + u + wait_goal
                else:
                    f = nt + h[u]
                    ns = base + u
                if f < earliest:
                    f = earliest
                if f > latest:
                    continue
                if constrained:
                    if nbase + u in vertex:
                        continue
                    if edge and u != v and (nbase + v) * size + u in edge:
                        continue
                    if must:
                        m = must.get(nt)
                        if m is not None and m != u:
                            continue
                        if landmarks is not None:
                            lm = landmarks.get(nt)
                            if lm is not None and lm[1][u] > lm[0] - nt:
                                continue
                if forbid:
                    t0 = forbid.get(u)
                    if t0 is not None and nt >= t0:
                        continue
                old = get(ns)
                if old is not None and old < 0 and ~old <= nt:
                    continue
                if use_cat:
                    if counted:
                        nc = c + occ[nbase + u]
                        if mkey >= 0 and u != v and mkey + u in moves:
                            nc += 1
                    else:
                        nc = c + final[u]
                else:
                    nc = 0
                rank = (nt << CONFLICT_BITS) | (nc if nc < CONFLICT_CAP else CONFLICT_CAP)
                if old is not None and 0 <= old <= rank:
                    continue
                best[ns] = rank
                parent[ns] = s
                entry = (nc << SHC) | tkey | ns
                if focal:
                    entry |= f << SHF
                    fcount[f] = fcount.get(f, 0) + 1
                if f <= bound:
                    heappush(heap, entry)
                else:
                    bucket = later.get(f)
                    if bucket is None:
                        later[f] = [entry]
                    else:
                        bucket.append(entry)
    finally:
        if counter is not None:
            counter[0] += expansions


def _bound(focal: bool, t: int, fcount: dict[int, int]) -> int:
    """The lower bound returned with a path of cost ``t``: ``t`` for A*, else ``min(t, f_min)``."""
    return min(t, min(fcount, default=t)) if focal else t


def space_time_astar(
    succ: Sequence[Sequence[int]],
    h: Sequence[int],
    start: int,
    goal: int,
    table: ConstraintTable,
    cat: ConflictAvoidance | None = None,
    *,
    f_limit: int = NO_LIMIT,
    budget: Budget | None = None,
    counter: list[int] | None = None,
    landmarks: dict[int, tuple[int, Sequence[int]]] | None = None,
) -> tuple[tuple[int, ...], int] | None:
    """An optimal path and its CAT conflicts (:func:`space_time_search` with A*), or ``None``."""
    out = space_time_search(succ, h, start, goal, table, cat, None, f_limit=f_limit, budget=budget, counter=counter,
                            landmarks=landmarks)
    return None if out is None else (out[0], out[1])


def focal_search(
    succ: Sequence[Sequence[int]],
    h: Sequence[int],
    start: int,
    goal: int,
    table: ConstraintTable,
    cat: ConflictAvoidance | None,
    w: float,
    *,
    budget: Budget | None = None,
    counter: list[int] | None = None,
    landmarks: dict[int, tuple[int, Sequence[int]]] | None = None,
) -> tuple[tuple[int, ...], int, int] | None:
    """A path of cost ≤ ``w`` × optimal, with few conflicts: ``(path, conflicts, f_min)``.

    Focal search (Pearl & Kim 1982, as the ECBS low level): OPEN is every generated,
    unexpanded state; FOCAL holds those with ``f ≤ w · f_min`` and is ordered by
    conflicts, then ``f``, then larger ``g``. ``f_min`` (the least ``f`` in OPEN when the
    path is returned) is a lower bound on the agent's cost under ``table``. Same
    semantics, heuristic and time collapse as :func:`space_time_astar`.
    """
    return space_time_search(succ, h, start, goal, table, cat, float(w), budget=budget, counter=counter,
                             landmarks=landmarks)


def landmark_reach(must: dict[int, int], distances_to: Callable[[int], Sequence[int]]) -> dict[int, tuple[int, Sequence[int]]]:
    """For every time up to the last positive constraint, the next landmark ``(t_l, dist)``
    at or after it, ``dist`` being exact distances to the landmark's cell."""
    out: dict[int, tuple[int, Sequence[int]]] = {}
    prev = 0
    for t_l in sorted(must):
        cell = must[t_l]
        if cell < 0:
            continue
        dist = distances_to(cell)
        for t in range(prev, t_l + 1):
            out[t] = (t_l, dist)
        prev = t_l + 1
    return out


def earliest_arrival(
    succ: Sequence[Sequence[int]],
    h_to: Sequence[int],
    start: int,
    target: int,
    table: ConstraintTable,
    *,
    blocked: tuple[int, int] | None = None,
    upper: int = NO_LIMIT,
    budget: Budget | None = None,
) -> int:
    """The earliest time the agent can be on ``target`` under ``table`` (it need not stay).

    ``h_to``: exact distances to ``target``; ``blocked``: an edge closed in both
    directions at all times. Returns ``NO_LIMIT`` if no arrival at or before ``upper``.
    Space-time A* with the same time collapse as :func:`space_time_astar`.
    """
    size = len(succ)
    vertex, edge, forbid = table.vertex, table.edge, table.forbid_from
    must = table.must
    if vertex and start in vertex:  # t = 0
        return NO_LIMIT
    if must and must.get(0, start) != start:
        return NO_LIMIT
    tm = table.horizon + 1
    bu, bv = blocked if blocked is not None else (-1, -1)
    f0 = h_to[start]
    if f0 > upper:
        return NO_LIMIT
    heap = [(f0, 0, start)]
    best = {start: 0}  # collapsed state -> earliest time pushed; -1 once expanded
    expansions = 0
    while heap:
        f, t, v = heappop(heap)
        if v == target:
            return t
        key = (t if t < tm else tm) * size + v
        if best.get(key) == -1:
            continue
        best[key] = -1
        expansions += 1
        if budget is not None and not expansions & (CHECK_EVERY - 1):
            budget.check()
        nt = t + 1
        tc = nt if nt < tm else tm
        for u in succ[v]:
            f = nt + h_to[u]
            if f > upper:
                continue
            if (v == bu and u == bv) or (v == bv and u == bu):
                continue
            if nt <= table.horizon:
                if nt * size + u in vertex:
                    continue
                if edge and u != v and (nt * size + v) * size + u in edge:
                    continue
                if must:
                    m = must.get(nt)
                    if m is not None and m != u:
                        continue
            if forbid:
                t0 = forbid.get(u)
                if t0 is not None and nt >= t0:
                    continue
            key = tc * size + u
            old = best.get(key)
            if old is not None and (old == -1 or old <= nt):
                continue
            best[key] = nt
            heappush(heap, (f, nt, u))
    return NO_LIMIT
