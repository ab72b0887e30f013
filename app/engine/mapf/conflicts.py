"""Conflicts between agents' paths, found with numpy on a padded occupancy matrix.

``occ[a, t]`` is agent ``a``'s cell at time ``t``, each row padded with its goal to
the common width (agents stay on their goal after arriving). A :class:`Conflict` has
named fields (as CBSH2-RTC's ``Conflict``); its ``kind`` says which of them count:

``VERTEX_CONFLICT`` ``a1 < a2`` both on ``cell`` at ``t`` (neither has finished).
``EDGE_CONFLICT``   ``a1 < a2`` swap: ``a1`` moves ``cell`` → ``cell2`` and ``a2`` ``cell2`` → ``cell``,
                    arriving at ``t``.
``TARGET_CONFLICT`` ``a1`` has finished on its goal ``cell`` (arrival ≤ ``t``) and ``a2`` is on
                    ``cell`` at ``t`` (Li et al., AIJ 2021).
``CORRIDOR_CONFLICT`` (:mod:`.corridor`) ``a1`` must keep off ``cell`` during ``[0, t1]`` or ``a2``
                    off ``cell2`` during ``[0, t2]``; ``t`` is the time of the conflict it replaces.
``RECTANGLE_CONFLICT`` (:mod:`.rectangle`) ``a1`` must not cross ``barrier1`` or ``a2`` not
                    ``barrier2`` (``(cell, t)`` pairs); ``cell``/``t`` are the vertex conflict it
                    replaces, ``cardinality`` its class (2 cardinal, 1 semi-, 0 non-cardinal).

``lengths[a]`` is ``len(path)`` (final arrival + 1). Cost O(n · T) numpy work per agent.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from typing import NamedTuple, TypeAlias

import numpy as np
import numpy.typing as npt

Occupancy: TypeAlias = npt.NDArray[np.int32]
"""Each agent's cell per time step, padded on its last cell: ``(agents, steps)``."""
VERTEX_CONFLICT, EDGE_CONFLICT, TARGET_CONFLICT, CORRIDOR_CONFLICT, RECTANGLE_CONFLICT = 0, 1, 2, 3, 4
CONFLICT_NAMES = {VERTEX_CONFLICT: "vertex", EDGE_CONFLICT: "edge", TARGET_CONFLICT: "target",
                  CORRIDOR_CONFLICT: "corridor", RECTANGLE_CONFLICT: "rectangle"}
Barrier = tuple[tuple[int, int], ...]  # (cell, t) vertex constraints on one agent


class Conflict(NamedTuple):
    """One conflict between agents ``a1`` and ``a2`` (fields by ``kind``: see the module doc)."""

    kind: int
    a1: int
    a2: int
    cell: int
    cell2: int = -1
    t: int = 0
    t1: int = -1
    t2: int = -1
    cardinality: int = -1
    barrier1: Barrier = ()
    barrier2: Barrier = ()

    @property
    def pair(self) -> tuple[int, int]:
        """The two agents, smaller first."""
        return (self.a1, self.a2) if self.a1 < self.a2 else (self.a2, self.a1)

    @property
    def name(self) -> str:
        return CONFLICT_NAMES[self.kind]


def occupancy(paths: Sequence[Sequence[int]], width: int | None = None) -> Occupancy:
    """The padded matrix ``(agents, width)`` of cell ids (int32)."""
    width = max(width or 0, max((len(p) for p in paths), default=1))
    occ = np.empty((len(paths), width), dtype=np.int32)
    for a, p in enumerate(paths):
        n = len(p)
        occ[a, :n] = p
        occ[a, n:] = p[-1]
    return occ


def set_row(occ: Occupancy, a: int, path: Sequence[int]) -> Occupancy:
    """A copy of ``occ`` with row ``a`` replaced by ``path`` (widened if needed)."""
    width = occ.shape[1]
    n = len(path)
    if n > width:
        out = np.empty((occ.shape[0], n), dtype=np.int32)
        out[:, :width] = occ
        out[:, width:] = occ[:, width - 1: width]
    else:
        out = occ.copy()
    out[a, :n] = path
    out[a, n:] = path[-1]
    return out


def conflicts_of(occ: Occupancy, lengths: Sequence[int], a: int, against: Iterable[int] | None = None, *,
                 skip: Sequence[int] = ()) -> list[Conflict]:
    """Every conflict between agent ``a`` and the agents in ``against`` (default: all others but ``skip``)."""
    if against is None:
        keep = np.ones(occ.shape[0], dtype=bool)
        keep[a] = False
        if skip:
            keep[np.asarray(skip, dtype=np.int64)] = False
        rows = np.nonzero(keep)[0]
    else:
        rows = np.fromiter((b for b in against if b != a), dtype=np.int64)
    if rows.size == 0:
        return []
    row = occ[a]
    others = occ[rows]
    out: list[Conflict] = []
    bi, ti = np.nonzero(others == row)
    if bi.size:
        la = lengths[a]
        for b, t in zip(rows[bi].tolist(), ti.tolist()):
            cell = int(row[t])
            if t >= lengths[b] - 1:
                out.append(Conflict(TARGET_CONFLICT, b, a, cell, -1, t))
            elif t >= la - 1:
                out.append(Conflict(TARGET_CONFLICT, a, b, cell, -1, t))
            elif a < b:
                out.append(Conflict(VERTEX_CONFLICT, a, b, cell, -1, t))
            else:
                out.append(Conflict(VERTEX_CONFLICT, b, a, cell, -1, t))
    if occ.shape[1] > 1:
        moving = row[1:] != row[:-1]
        if moving.any():
            swap = (others[:, :-1] == row[1:]) & (others[:, 1:] == row[:-1]) & moving
            bi, ti = np.nonzero(swap)
            for b, t in zip(rows[bi].tolist(), ti.tolist()):
                u, v = int(row[t]), int(row[t + 1])
                if a < b:
                    out.append(Conflict(EDGE_CONFLICT, a, b, u, v, t + 1))
                else:
                    out.append(Conflict(EDGE_CONFLICT, b, a, v, u, t + 1))
    return out


def all_conflicts(occ: Occupancy, lengths: Sequence[int]) -> list[Conflict]:
    """Every conflict among all agents (each pair once)."""
    n = occ.shape[0]
    out: list[Conflict] = []
    for a in range(n - 1):
        out += conflicts_of(occ, lengths, a, range(a + 1, n))
    return out
