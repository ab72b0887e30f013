"""The grid's memo of exact distances: the same numbers as a plain BFS, one search per cell."""

from __future__ import annotations

from collections import deque

import numpy as np
import pytest

from app.engine.mapf.environment import GridEnvironment
from app.engine.mapf.grid import Grid


def plain_bfs(grid: Grid, source: int) -> list[int]:
    dist = [-1] * grid.size
    dist[source] = 0  # also for a blocked cell, as scipy's search says
    queue = deque([source])
    while queue:
        v = queue.popleft()
        for u in grid.neighbors[v]:
            if dist[u] < 0:
                dist[u] = dist[v] + 1
                queue.append(u)
    return dist


def random_grid(seed: int, width: int = 9, height: int = 7) -> Grid:
    rng = np.random.default_rng(seed)
    blocked = [(x, y) for y in range(height) for x in range(width) if rng.random() < 0.25]
    return Grid(width, height, blocked)


class CountingGrid(Grid):
    """A test double: counts the cells handed to the breadth-first search."""

    def __init__(self, *args, **kw):
        super().__init__(*args, **kw)
        self.searched: list[int] = []
        self.calls = 0

    def _bfs(self, sources):
        self.calls += 1
        self.searched += [int(s) for s in sources]
        return super()._bfs(sources)


@pytest.mark.parametrize("seed", range(8))
def test_distances_equal_a_plain_breadth_first_search(seed):
    grid = random_grid(seed)
    for v in range(grid.size):
        assert grid.distances_to(v).tolist() == plain_bfs(grid, v)
    cells = [(x, y) for y in range(grid.height) for x in range(grid.width)]
    src, dst = cells[::3], cells[1::2]
    expected = [[plain_bfs(grid, grid.cell_id(s))[grid.cell_id(t)] for t in dst] for s in src]
    assert grid.pairwise_distances(src, dst).tolist() == expected
    assert grid.pairwise_distances(dst, src).tolist() == np.array(expected).T.tolist()
    assert grid.distances_from([0, 5]).tolist() == [plain_bfs(grid, 0), plain_bfs(grid, 5)]


def test_a_second_call_does_no_search_and_misses_are_batched():
    grid = CountingGrid(12, 5, [(3, 1), (3, 2), (3, 3)])
    first = grid.distances_to_many([7, 20, 7, 33])
    assert grid.calls == 1 and grid.searched == [7, 20, 33]  # one csgraph call, each cell once
    again = grid.distances_to(20)
    assert grid.calls == 1 and again is first[1]
    assert not again.flags.writeable and again.dtype == np.int32
    with pytest.raises(ValueError):
        again[0] = 5
    # the assignment's matrix, the planner's heuristics and the parking read the same tables
    grid.pairwise_distances([grid.xy(7), grid.xy(20)], [(0, 0), (11, 4), (5, 2)])
    assert grid.calls == 1, "the sources were known, the targets were not: it read the known side"
    env = GridEnvironment(grid, [(0, 0), (11, 4)], [grid.xy(33), grid.xy(7)])
    assert grid.calls == 1 and env.distance(0, 0) == grid.distances_to(33)[0]
    env.distances_to(20)
    grid.distances_from(33)
    assert grid.calls == 1


def test_the_memo_is_bounded_least_recently_used_first_out():
    grid = CountingGrid(10, 10, distance_cache_bytes=3 * 100 * 4)  # room for three tables
    grid.distances_to_many([1, 2, 3])
    grid.distances_to(1)  # 1 is now the most recent
    grid.distances_to(4)  # evicts 2
    calls = grid.calls
    grid.distances_to(1)
    grid.distances_to(3)
    assert grid.calls == calls
    assert grid.distances_to(2).tolist() == plain_bfs(grid, 2)
    assert grid.calls == calls + 1
    tiny = CountingGrid(10, 10, distance_cache_bytes=1)  # nothing kept, still right
    rows = tiny.distances_to_many([0, 99, 0])
    assert [r.tolist() for r in rows] == [plain_bfs(tiny, 0), plain_bfs(tiny, 99), plain_bfs(tiny, 0)]
