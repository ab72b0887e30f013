"""Rectangle reasoning on 4-connected grids (the RM variant, with MDDs).

Li, Harabor, Stuckey, Ma, Koenig, "Symmetry-breaking constraints for grid-based
multi-agent path finding", AAAI 2019; Li et al., "Pairwise symmetry reasoning for
multi-agent path finding search", AIJ 2021.

Two agents whose shortest paths both run monotonically (Manhattan-optimal) through
a common rectangle conflict in every pair of such paths, at many possible cells:
plain CBS splits on each in turn. For a semi- or non-cardinal vertex conflict at
``(cell, t)``, take for each agent a *start* (an MDD singleton before ``t`` from which
the cell is Manhattan-optimal) and a *goal* (one after ``t``); when the two segments
move in the same directions they span a rectangle with corners ``Rs`` (near the
starts) and ``Rg`` (near the goals). The two children put a *barrier* on one exit side
of the rectangle for each agent: vertex constraints on the border cells at the
times an optimal path would cross them, kept only where that agent's MDD has the
cell at that time ("modified barriers"). The best candidate is kept: cardinal (both
agents' costs rise) before semi-cardinal before non-cardinal, then larger area.
Coordinates here are ``(row, col) = (y, x)`` as in the paper's implementation.
"""

from __future__ import annotations

from collections.abc import Sequence

from .conflicts import RECTANGLE_CONFLICT, Barrier, Conflict
from .mdd import Mdd

Coord = tuple[int, int]
VertexList = Barrier  # (cell, t)


def _manhattan(a: Coord, b: Coord) -> int:
    return abs(a[0] - b[0]) + abs(a[1] - b[1])


def _is_rectangle(s1: Coord, s2: Coord, g1: Coord, g2: Coord) -> bool:
    return not (
        s1 == s2 or s1 == g1 or s2 == g2
        or (s1[0] - g1[0]) * (s2[0] - g2[0]) < 0
        or (s1[1] - g1[1]) * (s2[1] - g2[1]) < 0
        or ((s2[0] - s1[0]) * (s1[0] - g1[0]) < 0 and (s2[1] - s1[1]) * (s1[1] - g1[1]) < 0)
        or ((s1[0] - s2[0]) * (s2[0] - g2[0]) < 0 and (s1[1] - s2[1]) * (s2[1] - g2[1]) < 0)
        or (s1[0] == g1[0] and s2[1] == g2[1])
        or (s1[1] == g1[1] and s2[0] == g2[0])
    )


def _classify(s1: Coord, s2: Coord, g1: Coord, g2: Coord, rg: Coord) -> int:
    """2 cardinal, 1 semi-cardinal, 0 non-cardinal."""
    if (s1[0] == s2[0] and (s1[1] - s2[1]) * (s2[1] - rg[1]) >= 0) or (
        s1[0] != s2[0] and (s1[0] - s2[0]) * (s2[0] - rg[0]) < 0
    ):
        return int(rg[0] == g1[0]) + int(rg[1] == g2[1])
    return int(rg[1] == g1[1]) + int(rg[0] == g2[0])


def _corner_s(s1: Coord, s2: Coord, g1: Coord) -> Coord:
    out = []
    for k in (0, 1):
        if s1[k] == g1[k]:
            out.append(s1[k])
        elif s1[k] < g1[k]:
            out.append(max(s1[k], s2[k]))
        else:
            out.append(min(s1[k], s2[k]))
    return out[0], out[1]


def _corner_g(s1: Coord, g1: Coord, g2: Coord) -> Coord:
    out = []
    for k in (0, 1):
        if s1[k] == g1[k]:
            out.append(g1[k])
        elif s1[k] < g1[k]:
            out.append(min(g1[k], g2[k]))
        else:
            out.append(max(g1[k], g2[k]))
    return out[0], out[1]


def _barrier(mdd: Mdd, width: int, fixed: int, r_i: int, r_g: int, rg_t: int, horizontal: bool) -> VertexList:
    """Border cells (row ``fixed`` if horizontal, else column ``fixed``) from ``r_i`` to ``r_g``
    at the times a path reaching ``Rg`` at ``rg_t`` passes them, where the MDD has them."""
    sign = 1 if r_i < r_g else -1
    ri_t = rg_t - abs(r_i - r_g)
    out = []
    for t in range(max(ri_t, 0), min(rg_t, mdd.cost) + 1):
        moving = r_i + (t - ri_t) * sign
        cell = fixed * width + moving if horizontal else moving * width + fixed
        if cell in mdd.levels[t]:
            out.append((cell, t))
    return tuple(out)


def _barriers(s1: Coord, s2: Coord, rs: Coord, rg: Coord, rg_t: int, m1: Mdd, m2: Mdd,
              width: int) -> tuple[VertexList, VertexList]:
    def vertical(m: Mdd) -> VertexList:  # fixed column rg[1], rows rs[0] -> rg[0]
        return _barrier(m, width, rg[1], rs[0], rg[0], rg_t, horizontal=False)

    def horizontal(m: Mdd) -> VertexList:  # fixed row rg[0], columns rs[1] -> rg[1]
        return _barrier(m, width, rg[0], rs[1], rg[1], rg_t, horizontal=True)

    if s1[0] == s2[0]:
        if (s1[1] - s2[1]) * (s2[1] - rg[1]) >= 0:
            return vertical(m1), horizontal(m2)
        return horizontal(m1), vertical(m2)
    if (s1[0] - s2[0]) * (s2[0] - rg[0]) >= 0:
        return horizontal(m1), vertical(m2)
    return vertical(m1), horizontal(m2)


def _blocks(path: Sequence[int], vertices: VertexList) -> bool:
    last = len(path) - 1
    return any(path[t if t <= last else last] == cell for cell, t in vertices)


def rectangle_conflict(
    width: int,
    paths: Sequence[Sequence[int]],
    a1: int,
    a2: int,
    cell: int,
    t: int,
    m1: Mdd,
    m2: Mdd,
) -> Conflict | None:
    """The best rectangle conflict behind the vertex conflict of ``a1``, ``a2`` on ``cell`` at ``t``.

    Returns a ``RECTANGLE_CONFLICT`` with ``cardinality`` 2/1/0 (cardinal/semi/non) and
    each barrier a tuple of ``(cell, t)`` vertex constraints on that agent, or None.
    """
    p1, p2 = paths[a1], paths[a2]
    if t >= len(p1) - 1 or t >= len(p2) - 1:
        return None

    def coord(v: int) -> Coord:
        return v // width, v % width

    loc = coord(cell)

    def starts(p: Sequence[int], m: Mdd) -> list[int]:
        return [k for k in range(0, t + 1) if m.singles[k] == p[k] and _manhattan(coord(p[k]), loc) == t - k]

    def goals(p: Sequence[int], m: Mdd) -> list[int]:
        return [k for k in range(len(p) - 1, t - 1, -1)
                if m.single_at(k) == p[k] and _manhattan(coord(p[k]), loc) == k - t]

    s1s, g1s, s2s, g2s = starts(p1, m1), goals(p1, m1), starts(p2, m2), goals(p2, m2)
    best: Conflict | None = None
    best_type, best_area = -1, 0
    for t1s in s1s:
        s1 = coord(p1[t1s])
        for t1e in g1s:
            g1 = coord(p1[t1e])
            if _manhattan(s1, g1) != t1e - t1s:
                continue
            for t2s in s2s:
                s2 = coord(p2[t2s])
                for t2e in g2s:
                    g2 = coord(p2[t2e])
                    if _manhattan(s2, g2) != t2e - t2s or not _is_rectangle(s1, s2, g1, g2):
                        continue
                    rg = _corner_g(s1, g1, g2)
                    rs = _corner_s(s1, s2, g1)
                    area = (abs(rs[0] - rg[0]) + 1) * (abs(rs[1] - rg[1]) + 1)
                    kind = _classify(s1, s2, g1, g2, rg)
                    if kind < best_type or (kind == best_type and area <= best_area):
                        continue
                    rg_t = t + _manhattan(rg, loc)
                    b1, b2 = _barriers(s1, s2, rs, rg, rg_t, m1, m2, width)
                    if b1 and b2 and _blocks(p1, b1) and _blocks(p2, b2):
                        best_type, best_area = kind, area
                        best = Conflict(RECTANGLE_CONFLICT, a1, a2, cell, t=t, cardinality=kind, barrier1=b1,
                                        barrier2=b2)
                        if kind == 2:
                            return best
    return best
