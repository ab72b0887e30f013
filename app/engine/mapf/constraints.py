"""CBS constraints and the per-agent constraint table the low level reads.

A :class:`Constraint` is a named tuple ``(kind, agent, cell, cell2, t)``:

``VERTEX``   ``agent`` is not on ``cell`` at time ``t`` (Sharon et al., AIJ 2015).
``EDGE``     ``agent`` does not move ``cell`` → ``cell2`` arriving at ``t``.
``LENGTH_LE`` ``agent``'s final arrival at its goal ``cell`` is at most ``t``; so every
             *other* agent is kept off ``cell`` at every time ≥ ``t`` (target
             reasoning, Li et al., AIJ 2021).
``LENGTH_GT`` ``agent``'s final arrival is later than ``t`` (the other branch of a
             target conflict; weaker than a vertex constraint: passing is allowed).
``RANGE``    ``agent`` is not on ``cell`` at any time in ``[cell2, t]`` (here ``cell2`` holds the
             first time; corridor reasoning, Li et al., ICAPS 2020).
``POSITIVE`` ``agent`` *is* on ``cell`` at ``t`` (``cell2 == -1``), or moves ``cell`` → ``cell2``
             arriving at ``t``; every *other* agent is kept off those cells at those
             times (and off the reverse move): disjoint splitting (Li, Harabor,
             Stuckey, Felner, Ma, Koenig, ICAPS 2019).

Cells are integer ids (``y * width + x``). Tables key vertex constraints by
``t * size + cell`` and edge constraints by ``(t * size + cell) * size + cell2`` so
the low level tests membership of one int in a set.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from typing import NamedTuple

VERTEX, EDGE, LENGTH_LE, LENGTH_GT, RANGE, POSITIVE = 0, 1, 2, 3, 4, 5
KIND_NAMES = {VERTEX: "vertex", EDGE: "edge", LENGTH_LE: "length<=", LENGTH_GT: "length>", RANGE: "range",
              POSITIVE: "positive"}
EVERYONE = (LENGTH_LE, POSITIVE)  # kinds that restrict every agent, not only their own
NO_LIMIT = 1 << 40


class Constraint(NamedTuple):
    """One constraint (see the module doc); ``cell2`` is ``-1`` where a kind has no second cell,
    and the first time of a ``RANGE``."""

    kind: int
    agent: int
    cell: int
    cell2: int
    t: int


@dataclass(slots=True)
class ConstraintTable:
    """What one agent may not do, in the shape the low-level search tests fastest.

    ``earliest_finish``: the agent may end (stay on its goal for ever) only at a time
    ≥ this: one past the last vertex constraint on its goal, one past any
    ``LENGTH_GT``. ``latest_finish``: from ``LENGTH_LE``. ``forbid_from[v] = t0``: cell
    ``v`` is closed at every time ≥ ``t0``. ``horizon``: the largest time any
    constraint names; from ``horizon + 1`` on, the problem no longer depends on time.
    ``must[t] = v``: the agent is on ``v`` at ``t`` (positive constraints, landmarks).
    """

    size: int
    vertex: set[int] = field(default_factory=set)
    edge: set[int] = field(default_factory=set)
    forbid_from: dict[int, int] = field(default_factory=dict)
    earliest_finish: int = 0
    latest_finish: int = NO_LIMIT
    horizon: int = 0
    must: dict[int, int] = field(default_factory=dict)

    def allows(self, v: int, t: int) -> bool:
        """Whether being on ``v`` at ``t`` breaks no vertex, range or positive constraint."""
        if t * self.size + v in self.vertex:
            return False
        m = self.must.get(t) if self.must else None
        if m is not None and m != v:
            return False
        t0 = self.forbid_from.get(v)
        return t0 is None or t < t0

    def allows_move(self, u: int, v: int, t: int) -> bool:
        """Whether moving ``u`` → ``v`` arriving at ``t`` is allowed (vertex ``v`` included)."""
        if u != v and (t * self.size + u) * self.size + v in self.edge:
            return False
        return self.allows(v, t)


def build_table(size: int, agent: int, goal: int, constraints: Iterable[Constraint], *,
                hold: int = 0, start: int = -1) -> ConstraintTable:
    """The table of ``agent`` (whose goal is ``goal``) from any mix of constraints.

    Constraints on other agents are ignored except ``LENGTH_LE``, which closes that
    agent's goal for everyone else, and ``POSITIVE``, which keeps everyone else off its
    cells. ``hold > 0``: the agent is on ``start`` at every ``t ≤ hold`` (landmarks in
    ``must``; its cost is unchanged: it still ends at its final arrival). O(number of
    constraints + hold).
    """
    table = ConstraintTable(size)
    earliest = 0
    horizon = 0
    if hold > 0:
        for t in range(hold + 1):
            table.must[t] = start
        horizon = hold
        if start != goal:
            earliest = hold + 1
    for kind, a, v, u, t in constraints:
        if a == agent:
            if kind == VERTEX:
                table.vertex.add(t * size + v)
                if v == goal and t + 1 > earliest:
                    earliest = t + 1
            elif kind == EDGE:
                table.edge.add((t * size + v) * size + u)
            elif kind == LENGTH_LE:
                if t < table.latest_finish:
                    table.latest_finish = t
            elif kind == LENGTH_GT:
                if t + 1 > earliest:
                    earliest = t + 1
            elif kind == RANGE:
                for k in range(u, t + 1):
                    table.vertex.add(k * size + v)
                if v == goal and t + 1 > earliest:
                    earliest = t + 1
            elif kind == POSITIVE:
                for cell, tc in (((v, t),) if u < 0 else ((v, t - 1), (u, t))):
                    if table.must.get(tc, cell) != cell:
                        cell = -2  # two different landmarks at one time: no path
                    table.must[tc] = cell
                    if cell != goal and tc + 1 > earliest:  # still on the way at tc
                        earliest = tc + 1
            if t > horizon:
                horizon = t
        elif kind == POSITIVE:
            if u < 0:
                table.vertex.add(t * size + v)
                if v == goal and t + 1 > earliest:
                    earliest = t + 1
            else:  # the other agent moves v -> u arriving at t
                table.vertex.add((t - 1) * size + v)
                table.vertex.add(t * size + u)
                table.edge.add((t * size + u) * size + v)
                if goal == v and t > earliest:
                    earliest = t
                if goal == u and t + 1 > earliest:
                    earliest = t + 1
            if t > horizon:
                horizon = t
        elif kind == LENGTH_LE:
            old = table.forbid_from.get(v)
            if old is None or t < old:
                table.forbid_from[v] = t
            if t > horizon:
                horizon = t
    table.earliest_finish = earliest
    table.horizon = max(horizon, earliest)
    return table


def applies_to(constraint: Constraint, agent: int) -> bool:
    """Whether ``constraint`` restricts ``agent`` (``LENGTH_LE`` and ``POSITIVE`` restrict everyone)."""
    return constraint.agent == agent or constraint.kind in EVERYONE


def describe(constraint: Constraint, xy: Callable[[int], tuple[int, int]]) -> str:
    """Human-readable form, ``xy`` mapping a cell id to ``(x, y)``."""
    kind, a, v, u, t = constraint
    if kind == RANGE:
        return f"agent {a} not at {list(xy(v))} during t={u}..{t}"
    if kind == EDGE:
        return f"agent {a} not {list(xy(v))}->{list(xy(u))} at t={t}"
    if kind == VERTEX:
        return f"agent {a} not at {list(xy(v))} at t={t}"
    if kind == POSITIVE:
        if u < 0:
            return f"agent {a} at {list(xy(v))} at t={t}, everyone else not"
        return f"agent {a} moves {list(xy(v))}->{list(xy(u))} at t={t}, everyone else not there"
    return f"agent {a} {KIND_NAMES[kind]} {t}"
