"""The 4-connected grid: cell ids, neighbours and exact BFS distances.

A cell ``(x, y)`` has the integer id ``y * width + x``. Moves are the four
neighbours plus wait; blocked cells and the outside are not entered.
Distances are exact shortest-path lengths (unit moves), computed by breadth-first
search in C through ``scipy.sparse.csgraph``; ``-1`` marks an unreachable cell.

**One search per cell asked.** :meth:`Grid.distances_to` keeps the table of every cell
it was asked for in one bounded memo (least recently used first out when the tables
exceed ``distance_cache_bytes``, 512 MB by default), as read-only ``int32`` arrays; the
grid is undirected, so the table *to* a goal is also the table *from* it. Misses of one
call are searched together in one ``scipy.sparse.csgraph`` call. The assignment's
travel matrix (:meth:`Grid.pairwise_distances`), the path planner's heuristics and the
schedule's parking all read this memo, so a goal cell costs one search per grid.
"""

from __future__ import annotations

from collections import OrderedDict
from collections.abc import Iterable, Sequence
from typing import Protocol, TypeAlias

import numpy as np
import numpy.typing as npt
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import shortest_path

from ..arrays import IntArray

Distances: TypeAlias = npt.NDArray[np.int32]
"""Exact step counts, ``UNREACHABLE`` where none."""
UNREACHABLE = -1
DISTANCE_CACHE_BYTES = 512 * 1024 * 1024
BATCH_BYTES = 160 * 1024 * 1024  # float64 rows of one csgraph call


class SiteLike(Protocol):
    """What :meth:`Grid.from_site` reads (a :class:`~app.engine.profiles.SiteSpec`, for one)."""

    @property
    def width(self) -> int: ...
    @property
    def height(self) -> int: ...
    @property
    def obstacles(self) -> Iterable[Sequence[int]]: ...


class Grid:
    """A ``width`` × ``height`` grid with blocked cells."""

    def __init__(self, width: int, height: int, blocked: Iterable[Sequence[int]] = (), *,
                 distance_cache_bytes: int = DISTANCE_CACHE_BYTES):
        self.width = int(width)
        self.height = int(height)
        self.blocked = np.zeros(self.width * self.height, dtype=bool)
        for x, y in blocked:
            self.blocked[y * self.width + x] = True
        self._graph: csr_matrix | None = None
        self._neighbors: list[tuple[int, ...]] | None = None
        self.distance_cache_bytes = int(distance_cache_bytes)
        self._tables: OrderedDict[int, Distances] = OrderedDict()
        self._table_bytes = 0

    @classmethod
    def from_site(cls, site: SiteLike) -> Grid:
        """From anything with ``width``, ``height`` and ``obstacles`` (e.g. a SiteSpec)."""
        return cls(site.width, site.height, site.obstacles)

    @property
    def size(self) -> int:
        return self.width * self.height

    def cell_id(self, cell: Sequence[int]) -> int:
        return int(cell[1]) * self.width + int(cell[0])

    def xy(self, cell_id: int) -> tuple[int, int]:
        return cell_id % self.width, cell_id // self.width

    def in_bounds(self, cell: Sequence[int]) -> bool:
        return 0 <= cell[0] < self.width and 0 <= cell[1] < self.height

    def is_free(self, cell: Sequence[int]) -> bool:
        return self.in_bounds(cell) and not self.blocked[self.cell_id(cell)]

    @property
    def neighbors(self) -> list[tuple[int, ...]]:
        """``neighbors[v]``: the free cells one move from free cell ``v`` (no wait)."""
        if self._neighbors is None:
            w, h, blocked = self.width, self.height, self.blocked
            table: list[tuple[int, ...]] = []
            for v in range(self.size):
                if blocked[v]:
                    table.append(())
                    continue
                x, y = v % w, v // w
                out = []
                if x > 0 and not blocked[v - 1]:
                    out.append(v - 1)
                if x + 1 < w and not blocked[v + 1]:
                    out.append(v + 1)
                if y > 0 and not blocked[v - w]:
                    out.append(v - w)
                if y + 1 < h and not blocked[v + w]:
                    out.append(v + w)
                table.append(tuple(out))
            self._neighbors = table
        return self._neighbors

    def graph(self) -> csr_matrix:
        """The adjacency matrix of free cells (unit edges), built once with numpy."""
        if self._graph is None:
            w, h = self.width, self.height
            ids = np.arange(self.size).reshape(h, w)
            free = ~self.blocked.reshape(h, w)
            rows, cols = [], []
            for a, b, ok in (
                (ids[:, :-1], ids[:, 1:], free[:, :-1] & free[:, 1:]),
                (ids[:-1, :], ids[1:, :], free[:-1, :] & free[1:, :]),
            ):
                rows += [a[ok], b[ok]]
                cols += [b[ok], a[ok]]
            r = np.concatenate(rows) if rows else np.zeros(0, dtype=np.int64)
            c = np.concatenate(cols) if cols else np.zeros(0, dtype=np.int64)
            self._graph = csr_matrix((np.ones(len(r), dtype=np.int8), (r, c)), shape=(self.size, self.size))
        return self._graph

    def _bfs(self, sources: IntArray) -> Distances:
        """Exact distances ``(len(sources), size)`` (int32, ``-1`` unreachable): one csgraph call."""
        dist = shortest_path(self.graph(), method="D", unweighted=True, directed=False, indices=sources)
        return np.where(np.isfinite(dist), dist, UNREACHABLE).astype(np.int32)

    def distances_to(self, cell_id: int) -> Distances:
        """Exact distances (int32, read-only, ``-1`` unreachable) from every cell to ``cell_id``.

        Memoised (see the module doc): a second call for the same cell does no search.
        Equal to the distances *from* ``cell_id`` (the grid is undirected), so this is
        also the perfect low-level heuristic of an agent whose goal is ``cell_id``.
        """
        return self.distances_to_many([cell_id])[0]

    def distances_to_many(self, cell_ids: Iterable[int]) -> list[Distances]:
        """:meth:`distances_to` for each cell id, the misses searched together (in batches of bounded memory)."""
        ids = [int(c) for c in cell_ids]
        tables = self._tables
        missing = list(dict.fromkeys(c for c in ids if c not in tables))
        found: dict[int, Distances] = {}
        batch = max(1, BATCH_BYTES // max(8 * self.size, 1))
        for k in range(0, len(missing), batch):
            chunk = missing[k:k + batch]
            rows = self._bfs(np.asarray(chunk, dtype=np.int64))
            for c, row in zip(chunk, rows):
                row = row.copy()
                row.flags.writeable = False
                found[c] = row
                self._remember(c, row)
        out = []
        for c in ids:
            row = found.get(c)
            if row is None:
                row = tables.get(c)
                if row is None:  # evicted within this call (a tiny memo): searched again, not kept
                    row = self._bfs(np.asarray([c], dtype=np.int64))[0]
                    row.flags.writeable = False
                else:
                    tables.move_to_end(c)
            out.append(row)
        return out

    def _remember(self, cell_id: int, row: Distances) -> None:
        self._tables[cell_id] = row
        self._table_bytes += row.nbytes
        while self._table_bytes > self.distance_cache_bytes and self._tables:
            _, old = self._tables.popitem(last=False)
            self._table_bytes -= old.nbytes

    def distances_from(self, sources: Sequence[int] | int) -> Distances:
        """Exact distances (int32, ``-1`` unreachable) from each source cell id to every cell.

        One source gives shape ``(size,)`` (the memoised, read-only table of
        :meth:`distances_to`), a sequence a new array ``(len(sources), size)``.
        """
        if np.isscalar(sources):
            return self.distances_to(int(sources))  # type: ignore[arg-type]  # np.isscalar does not narrow
        ids = np.atleast_1d(np.asarray(sources, dtype=np.int64)).tolist()
        if not ids:
            return np.zeros((0, self.size), dtype=np.int32)
        return np.stack(self.distances_to_many(ids))

    def pairwise_distances(self, sources: Sequence[Sequence[int]], targets: Sequence[Sequence[int]]) -> Distances:
        """Distances ``(len(sources), len(targets))`` between ``(x, y)`` cells, ``-1`` unreachable.

        Reads the memo of :meth:`distances_to`, from the side (sources or targets) that
        needs fewer new searches (ties: the sources); distances are symmetric.
        """
        src = [self.cell_id(c) for c in sources]
        dst = [self.cell_id(c) for c in targets]
        out = np.full((len(src), len(dst)), UNREACHABLE, dtype=np.int32)
        if not src or not dst:
            return out
        flip = self._misses(dst) < self._misses(src)
        rows_of, cols_of = (dst, src) if flip else (src, dst)
        uniq = list(dict.fromkeys(rows_of))
        cols = np.asarray(cols_of, dtype=np.int64)
        index = {c: k for k, c in enumerate(uniq)}
        block = np.empty((len(uniq), len(cols)), dtype=np.int32)
        batch = max(1, BATCH_BYTES // max(8 * self.size, 1))
        for k in range(0, len(uniq), batch):
            for j, row in enumerate(self.distances_to_many(uniq[k:k + batch])):
                block[k + j] = row[cols]
        picked = block[np.asarray([index[c] for c in rows_of], dtype=np.int64)]
        return picked.T.copy() if flip else picked

    def _misses(self, cell_ids: Sequence[int]) -> int:
        return sum(1 for c in set(cell_ids) if c not in self._tables)
