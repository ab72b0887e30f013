"""Helpers for the MAPF tests: tiny grids and an independent brute-force optimum.

:func:`brute_force_cost` runs Dijkstra over *joint* states (every agent's cell plus
which agents have committed to stay on their goal for ever, and the time while a
hold lasts). Each time step costs one per uncommitted agent, so an agent's cost is
its final arrival time; vertex and swap conflicts are checked on every joint move;
an agent with ``holds[a] = h`` stays on its start for ``t = 0..h``. It shares no code
with the solvers.
"""

from __future__ import annotations

import heapq
import itertools
from types import SimpleNamespace

import numpy as np
import pytest

from app.engine.mapf.grid import Grid

MOVES = ((0, 0), (1, 0), (-1, 0), (0, 1), (0, -1))


def grid_from_rows(rows: list[str]) -> Grid:
    """``#`` blocked, anything else free; row ``y`` is ``rows[y]``."""
    blocked = [(x, y) for y, row in enumerate(rows) for x, ch in enumerate(row) if ch == "#"]
    return Grid(len(rows[0]), len(rows), blocked)


def brute_force_cost(grid: Grid, starts, goals, *, max_cost: int = 60, holds=None) -> int | None:
    """The optimal sum of costs, or None if none ≤ ``max_cost``."""
    n = len(starts)
    starts = tuple(tuple(s) for s in starts)
    goals = tuple(tuple(g) for g in goals)
    holds = tuple(holds) if holds is not None else (0,) * n
    last_hold = max(holds, default=0)

    def free(c):
        return 0 <= c[0] < grid.width and 0 <= c[1] < grid.height and not grid.blocked[c[1] * grid.width + c[0]]

    start = (starts, (False,) * n, 0)
    dist = {start: 0}
    heap = [(0, start)]
    while heap:
        d, state = heapq.heappop(heap)
        if d > dist.get(state, 1 << 60) or d > max_cost:
            continue
        pos, done, t = state
        if all(done):
            return d
        # commit: an agent on its goal may stop for ever (no cost)
        for a in range(n):
            if not done[a] and pos[a] == goals[a]:
                nxt = (pos, done[:a] + (True,) + done[a + 1:], t)
                if d < dist.get(nxt, 1 << 60):
                    dist[nxt] = d
                    heapq.heappush(heap, (d, nxt))
        active = [a for a in range(n) if not done[a]]
        step = len(active)
        nt = min(t + 1, last_hold + 1)  # after the last hold the time no longer matters
        for choice in itertools.product(MOVES, repeat=step):
            new = list(pos)
            ok = True
            for a, (dx, dy) in zip(active, choice):
                if (dx, dy) != (0, 0) and t + 1 <= holds[a]:
                    ok = False  # still held on its start
                    break
                c = (pos[a][0] + dx, pos[a][1] + dy)
                if not free(c):
                    ok = False
                    break
                new[a] = c
            if not ok or len(set(new)) < n:
                continue
            if any(new[a] == pos[b] and new[b] == pos[a] and a != b for a in range(n) for b in range(a + 1, n)):
                continue
            nxt = (tuple(new), done, nt)
            nd = d + step
            if nd < dist.get(nxt, 1 << 60):
                dist[nxt] = nd
                heapq.heappush(heap, (nd, nxt))
    return None


def random_tiny_instance(seed: int, width: int = 4, height: int = 4, agents: int = 3, obstacles: int = 3):
    """A seeded random instance whose agents can all reach their goals."""
    rng = np.random.default_rng(seed)
    while True:
        cells = [(x, y) for y in range(height) for x in range(width)]
        picks = rng.permutation(len(cells))
        blocked = [cells[i] for i in picks[:obstacles]]
        grid = Grid(width, height, blocked)
        free = [cells[i] for i in picks[obstacles:]]
        starts = [free[i] for i in rng.permutation(len(free))[:agents]]
        goals = [free[i] for i in rng.permutation(len(free))[:agents]]
        ok = True
        for s, g in zip(starts, goals):
            if grid.distances_from(grid.cell_id(g))[grid.cell_id(s)] < 0:
                ok = False
        if ok:
            return grid, starts, goals


@pytest.fixture
def tiny() -> SimpleNamespace:
    """``tiny.grid(rows)``, ``tiny.random(seed, …)`` and ``tiny.optimum(grid, starts, goals)``."""
    return SimpleNamespace(grid=grid_from_rows, random=random_tiny_instance, optimum=brute_force_cost)
