"""The constraint tree shared by CBS and ECBS: nodes, their constraints, branching.

A node stores only the constraints it added (``new``) and a link to its parent, so
an agent's constraints are gathered by walking to the root (persistent, no copies).
Paths are immutable tuples shared between parent and child; a child re-plans only
the agents its constraint touches and copies the rest by reference.

Branching on a :class:`~.conflicts.Conflict` with cells ``u = cell``, ``v = cell2`` (:func:`branches`):

- vertex: ``a1`` not on ``u`` at ``t`` | ``a2`` not on ``u`` at ``t`` (Sharon et al., AIJ 2015);
- edge: ``a1`` not ``u → v`` at ``t`` | ``a2`` not ``v → u`` at ``t``;
- target, with target reasoning (Li et al., AIJ 2021): ``a1`` (finished on its goal
  ``u``) arrives after ``t`` | ``a1`` arrives by ``t`` and everyone else stays off ``u``
  from ``t`` on. Without it, a target conflict is split as a vertex conflict.
- corridor (:mod:`.corridor`): ``a1`` off ``u`` during ``[0, t1]`` | ``a2`` off ``v`` during ``[0, t2]``.
- rectangle (:mod:`.rectangle`): a barrier of vertex constraints for ``a1`` | one for ``a2``.
- disjoint splitting of a vertex or edge conflict (Li, Harabor, Stuckey, Felner, Ma,
  Koenig, ICAPS 2019), on agent ``p`` (one of the two): ``p`` is on ``u`` at ``t`` (or makes
  its move) and every other agent is not | ``p`` is not. The two children's solution
  sets are disjoint; the first child costs what "the other agent not there" costs.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import numpy as np

from .conflicts import (
    CORRIDOR_CONFLICT,
    EDGE_CONFLICT,
    RECTANGLE_CONFLICT,
    TARGET_CONFLICT,
    VERTEX_CONFLICT,
    Conflict,
    Occupancy,
)
from .constraints import EDGE, EVERYONE, LENGTH_GT, LENGTH_LE, POSITIVE, RANGE, VERTEX, Constraint
from .mdd import Mdd

CARDINAL, SEMI_CARDINAL, NON_CARDINAL = 0, 1, 2
PRIORITY_NAMES = {CARDINAL: "cardinal", SEMI_CARDINAL: "semi-cardinal", NON_CARDINAL: "non-cardinal"}


class Node:
    """A constraint-tree node."""

    __slots__ = (
        "parent", "new", "paths", "occ", "g", "h", "h_done", "lbs", "conflicts", "prio",
        "npairs", "mdds", "pair_w", "depth", "serial",
    )

    def __init__(self, parent: Node | None, new: tuple[Constraint, ...], paths: list[tuple[int, ...]], occ: Occupancy,
                 g: int | None = None, lbs: list[int] | None = None):
        self.parent = parent
        self.new = new
        self.paths = paths
        self.occ = occ
        self.g = sum(len(p) - 1 for p in paths) if g is None else g
        self.h = 0
        self.h_done = False
        # lower bounds on each agent's cost (ECBS); the costs in CBS
        self.lbs = [len(p) - 1 for p in paths] if lbs is None else lbs
        self.conflicts: list[Conflict] = []
        self.prio: dict[Conflict, int] = {}
        self.npairs = 0
        self.mdds: dict[int, Mdd] = {}
        self.pair_w: dict[tuple[int, int], int] = {}
        self.depth: int = 0 if parent is None else parent.depth + 1
        self.serial = 0

    def set_conflicts(self, conflicts: list[Conflict]) -> None:
        self.conflicts = conflicts
        self.npairs = len({c.pair for c in conflicts})


def constraints_for(node: Node | None, agent: int) -> list[Constraint]:
    """Every constraint on the way from ``node`` to the root that restricts ``agent``."""
    out: list[Constraint] = []
    while node is not None:
        for c in node.new:
            if c.agent == agent or c.kind in EVERYONE:
                out.append(c)
        node = node.parent
    return out


def branches(conflict: Conflict, target_reasoning: bool, positive: int | None = None) -> list[tuple[Constraint, ...]]:
    """The constraints of the two children that resolve ``conflict`` (see the module doc).

    ``positive``: split a vertex or edge conflict disjointly on this agent (``a1`` or ``a2``).
    """
    kind, a1, a2, u, v, t = conflict.kind, conflict.a1, conflict.a2, conflict.cell, conflict.cell2, conflict.t
    C = Constraint
    if positive is not None and kind == VERTEX_CONFLICT:
        return [(C(POSITIVE, positive, u, -1, t),), (C(VERTEX, positive, u, -1, t),)]
    if positive is not None and kind == EDGE_CONFLICT:
        frm, to = (u, v) if positive == a1 else (v, u)
        return [(C(POSITIVE, positive, frm, to, t),), (C(EDGE, positive, frm, to, t),)]
    if kind == CORRIDOR_CONFLICT:
        return [(C(RANGE, a1, u, 0, conflict.t1),), (C(RANGE, a2, v, 0, conflict.t2),)]
    if kind == RECTANGLE_CONFLICT:
        return [tuple(C(VERTEX, a1, c, -1, tc) for c, tc in conflict.barrier1),
                tuple(C(VERTEX, a2, c, -1, tc) for c, tc in conflict.barrier2)]
    if kind == EDGE_CONFLICT:
        return [(C(EDGE, a1, u, v, t),), (C(EDGE, a2, v, u, t),)]
    if kind == TARGET_CONFLICT and target_reasoning:
        return [(C(LENGTH_GT, a1, u, -1, t),), (C(LENGTH_LE, a1, u, -1, t),)]
    return [(C(VERTEX, a1, u, -1, t),), (C(VERTEX, a2, u, -1, t),)]


def agents_to_replan(constraint: Constraint, occ: Occupancy) -> list[int]:
    """The agents whose current path breaks ``constraint`` (``LENGTH_LE``: anyone on the cell at ≥ t;
    ``POSITIVE``: anyone else on its cells, or making the reverse move)."""
    kind, agent, cell, cell2, t = constraint
    if kind == POSITIVE:
        width = occ.shape[1]
        col = occ[:, min(t, width - 1)]
        if cell2 < 0:
            hit = col == cell
        else:
            before = occ[:, min(t - 1, width - 1)]
            hit = (before == cell) | (col == cell2) | ((before == cell2) & (col == cell))
        return [b for b in np.nonzero(hit)[0].tolist() if b != agent]
    if kind != LENGTH_LE:
        return [agent]
    width = occ.shape[1]
    window = occ[:, min(t, width - 1):]
    hit = np.nonzero((window == cell).any(axis=1))[0].tolist()
    return [b for b in hit if b != agent]


def changed_agents(constraint: Constraint, num_agents: int) -> Sequence[int]:
    """The agents whose constraint set grows with ``constraint``."""
    if constraint.kind in EVERYONE:
        return range(num_agents)
    return (constraint.agent,)


def classify(conflict: Conflict, mdd_of: Callable[[int], Mdd]) -> int:
    """Cardinal / semi-cardinal / non-cardinal from the agents' MDD singletons.

    A side is cardinal when every cost-optimal path of that agent is where the
    constraint forbids it (MDD singleton at ``t``; for an edge, at ``t − 1`` and ``t``).
    The finished agent of a target conflict is always cardinal: it must arrive later.
    ``mdd_of(agent)`` returns the agent's MDD (built on demand).
    """
    c1, c2 = cardinal_sides(conflict, mdd_of)
    if c1 and c2:
        return CARDINAL
    return SEMI_CARDINAL if c1 or c2 else NON_CARDINAL


def cardinal_sides(conflict: Conflict, mdd_of: Callable[[int], Mdd]) -> tuple[bool, bool]:
    """Whether the constraint on ``a1`` (resp. ``a2``) of a vertex, edge or target conflict raises its cost."""
    kind, a1, a2, u, v, t = conflict.kind, conflict.a1, conflict.a2, conflict.cell, conflict.cell2, conflict.t
    if kind == EDGE_CONFLICT:
        m1, m2 = mdd_of(a1), mdd_of(a2)
        c1 = m1.single_at(t - 1) == u and m1.single_at(t) == v
        c2 = m2.single_at(t - 1) == v and m2.single_at(t) == u
    elif kind == TARGET_CONFLICT:
        c1 = True
        c2 = mdd_of(a2).single_at(t) == u
    else:
        c1 = mdd_of(a1).single_at(t) == u
        c2 = mdd_of(a2).single_at(t) == u
    return c1, c2
