"""Corridor reasoning: one split for two agents meeting head-on in a corridor.

Li, Gange, Harabor, Stuckey, Ma, Koenig, "New techniques for pairwise symmetry
breaking in multi-agent path finding", ICAPS 2020 (also AIJ 2021, "Pairwise
symmetry reasoning for multi-agent path finding search").

A *corridor* is a chain of cells of degree 2. When agents ``a0`` and ``a1`` conflict
inside one while going opposite ways, plain CBS splits once per time step the
meeting can be moved (the same cost rises over and over). With ``e0``/``e1`` the
cells where ``a0``/``a1`` enter the corridor (the last cell of degree ≠ 2 before it,
or an agent's start, or the other agent's goal), ``k`` its length, ``t3``/``t4`` the
earliest times ``a0`` reaches ``e1`` and ``a1`` reaches ``e0``, and ``t3'``/``t4'`` the same
with the corridor blocked (going round it), in every solution ``a0`` is not on ``e1``
during ``[0, min(t3' − 1, t4 + k)]`` or ``a1`` is not on ``e0`` during
``[0, min(t4' − 1, t3 + k)]``: the two branches are these range constraints. The
conflict is kept only when ``|t3 − t4| ≤ k``, ``t3' > t3``, ``t4' > t4`` and both current
paths break their constraint (the conditions of the paper).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

from .conflicts import CORRIDOR_CONFLICT, EDGE_CONFLICT, VERTEX_CONFLICT, Conflict
from .constraints import NO_LIMIT, ConstraintTable


def _entering_time(path: Sequence[int], other: Sequence[int], t: int, degree: Callable[[int], int]) -> int:
    t = min(t, len(path) - 1)
    loc = path[t]
    while t > 0 and loc != path[0] and loc != other[-1] and degree(loc) == 2:
        t -= 1
        loc = path[t]
    return t


def _corridor_length(path: Sequence[int], t_start: int, end: int) -> tuple[int, tuple[int, int] | None]:
    """Net forward moves along ``path`` from ``t_start`` until it reaches ``end``, and the first forward edge."""
    curr = path[t_start]
    prev = -1
    length = 0
    forward = True
    edge = None
    t = t_start
    while curr != end:
        t += 1
        if t >= len(path):
            return 0, None
        nxt = path[t]
        if nxt == curr:
            continue
        if nxt == prev:
            forward = not forward
        if forward:
            if edge is None:
                edge = (curr, nxt)
            length += 1
        else:
            length -= 1
        prev, curr = curr, nxt
    return length, edge


def _blocks(path: Sequence[int], cell: int, t_to: int) -> bool:
    last = len(path) - 1
    return any(path[min(t, last)] == cell for t in range(0, t_to + 1))


def corridor_conflict(
    conflict: Conflict,
    paths: Sequence[Sequence[int]],
    degree: Callable[[int], int],
    table_of: Callable[[int], ConstraintTable],
    travel_time: Callable[..., int],
) -> Conflict | None:
    """The corridor conflict behind a vertex or edge conflict, or None.

    Returns a ``CORRIDOR_CONFLICT`` with ``a1 = a0``, ``a2 = a1``, ``cell = e1``, ``cell2 = e0``:
    branch one keeps ``a0`` off ``e1`` during ``[0, t1]``, branch two keeps ``a1`` off ``e0``
    during ``[0, t2]``; ``t`` is the original conflict's time (for ordering). ``travel_time(agent, target, table,
    blocked=None, upper=NO_LIMIT)`` is the earliest arrival.
    """
    kind, c1, c2, u, v, t = conflict.kind, conflict.a1, conflict.a2, conflict.cell, conflict.cell2, conflict.t
    if kind == VERTEX_CONFLICT:
        if degree(u) != 2:
            return None
        timestep = t
    elif kind == EDGE_CONFLICT:
        if degree(u) == 2:
            timestep = t - 1  # c1 is on u at t - 1
        elif degree(v) == 2:
            timestep = t
        else:
            return None
    else:
        return None
    agents = [c1, c2]
    enter = [_entering_time(paths[a], paths[b], timestep, degree) for a, b in ((c1, c2), (c2, c1))]
    if enter[0] > enter[1]:
        enter.reverse()
        agents.reverse()
    a0, a1 = agents
    e0, e1 = paths[a0][enter[0]], paths[a1][enter[1]]
    if e0 == e1:
        return None
    for i, (a, target) in enumerate(((a0, e1), (a1, e0))):
        if target not in paths[a][enter[i]:]:
            return None
    k, edge = _corridor_length(paths[a0], enter[0], e1)
    if k < 2 or edge is None:
        return None
    table0, table1 = table_of(a0), table_of(a1)
    t3 = travel_time(a0, e1, table0)
    t4 = travel_time(a1, e0, table1)
    if t3 >= NO_LIMIT or t4 >= NO_LIMIT or abs(t3 - t4) > k:
        return None
    t3b = travel_time(a0, e1, table0, blocked=edge, upper=t3 + 2 * k + 1)
    t4b = travel_time(a1, e0, table1, blocked=edge, upper=t3 + k + 1)
    if t3b <= t3 or t4b <= t4:
        return None
    t1 = min(t3b - 1, t4 + k)
    t2 = min(t4b - 1, t3 + k)
    if not (_blocks(paths[a0], e1, t1) and _blocks(paths[a1], e0, t2)):
        return None
    return Conflict(CORRIDOR_CONFLICT, a0, a1, e1, e0, t, t1=t1, t2=t2)
