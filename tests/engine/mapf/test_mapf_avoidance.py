"""The incremental conflict-avoidance table against counts made from scratch."""

from __future__ import annotations

import numpy as np
import pytest

import app.engine.mapf.avoidance as avoidance
from app.engine.mapf.avoidance import AvoidanceTable


def reference(paths, goals, agent, size):
    """What agent ``agent``'s CAT must say, from the padded rows of everyone else."""
    present = [b for b, p in enumerate(paths) if p is not None]
    horizon = max((len(paths[b]) for b in present), default=0)
    counts = np.zeros(horizon * size, dtype=np.int64)
    moves: dict[int, int] = {}
    final = np.zeros(size, dtype=np.int64)
    times = []
    for b in present:
        if b == agent:
            continue
        p = paths[b]
        final[goals[b]] = 1
        for t in range(horizon):
            v = p[min(t, len(p) - 1)]
            counts[t * size + v] += 1
            if v == goals[agent]:
                times.append(t)
        for t in range(len(p) - 1):
            if p[t] != p[t + 1]:
                key = (t * size + p[t + 1]) * size + p[t]
                moves[key] = moves.get(key, 0) + 1
    return horizon, counts, moves, final, sorted(times)


def random_path(rng, size, goal, length):
    cells = [int(c) for c in rng.integers(0, size, size=length - 1)] + [goal]
    return tuple(cells)


def check(table, paths, goals, size):
    for a in range(len(goals)):
        horizon, counts, moves, final, times = reference(paths, goals, a, size)
        with table.avoiding(a) as cat:
            assert cat.horizon == horizon
            assert [cat.occ[k] for k in range(horizon * size)] == counts.tolist()
            assert {k for k, c in cat.moves.items() if c > 0} == set(moves)
            assert [cat.final[v] for v in range(size)] == final.tolist()
            assert cat.goal_times == times
    # lending the table changed nothing
    assert table.paths == list(paths)


@pytest.mark.parametrize("dense_limit", [avoidance.DENSE_CAT_LIMIT, 40])
@pytest.mark.parametrize("seed", range(12))
def test_incremental_updates_equal_counts_from_scratch(monkeypatch, seed, dense_limit):
    monkeypatch.setattr(avoidance, "DENSE_CAT_LIMIT", dense_limit)
    rng = np.random.default_rng(seed)
    size, n = 6, 5
    goals = [int(g) for g in rng.permutation(size)[:n]]
    table = AvoidanceTable(size, goals)
    paths: list = [None] * n
    for _ in range(30):
        if rng.random() < 0.6:  # one row changes (a child re-plans one agent)
            a = int(rng.integers(n))
            paths[a] = None if rng.random() < 0.1 else random_path(rng, size, goals[a], int(rng.integers(1, 9)))
            table.set_row(a, paths[a])
        else:  # jump to another node: several rows differ
            for a in rng.permutation(n)[: int(rng.integers(1, n + 1))]:
                paths[a] = random_path(rng, size, goals[a], int(rng.integers(1, 9)))
            table.sync(list(paths))
        check(table, paths, goals, size)


def test_the_rebuilding_baseline_agrees():
    rng = np.random.default_rng(7)
    size = 5
    goals = [0, 1, 2, 3]
    fast, slow = AvoidanceTable(size, goals), AvoidanceTable(size, goals, incremental=False)
    paths = [random_path(rng, size, g, 4) for g in goals]
    for table in (fast, slow):
        table.sync(paths)
    paths[2] = random_path(rng, size, 2, 7)
    fast.set_row(2, paths[2])
    slow.set_row(2, paths[2])
    check(fast, paths, goals, size)
    check(slow, paths, goals, size)
    assert slow.rebuilds == 2 and fast.rebuilds == 1  # the first sync of four rows rebuilds; one change does not
