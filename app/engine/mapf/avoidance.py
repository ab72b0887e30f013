"""The conflict-avoidance table (CAT) of one search, kept in step with the node expanded.

The low level breaks ties towards paths with fewer conflicts with the other agents'
current paths (CBSH2-RTC's CAT; Sharon et al., AIJ 2015, section 4.3). The table counts
every agent's padded path per ``(cell, time)`` (``t < horizon``, the longest current
path; an agent stays on its goal after its final arrival), its moves (for swaps), and
which cells are somebody's goal (for ``t ≥ horizon``).

*Incremental.* One table serves a whole search. :meth:`AvoidanceTable.sync` moves it
to a node by replacing only the rows whose path differs (paths are immutable tuples
shared between parent and child, so "differs" is an identity test): a child's table
is its parent's minus the re-planned agent's old path plus its new one, O(T) per
changed agent instead of O(n·T + horizon·cells) per expansion. :meth:`avoiding`
lends the table to one agent's search with that agent's own row taken out (and puts
it back afterwards); nothing is copied. When more than a quarter of the rows differ
it is rebuilt with numpy; ``incremental=False`` rebuilds on every sync (the previous
behaviour, kept as the baseline of ``hvbta bench mapf --cat``).

*Representation.* Up to ``DENSE_CAT_LIMIT`` time-cells a flat ``bytearray`` indexed
``t * size + v`` (counts capped by the byte: more than 255 agents on one cell at one
time is not represented), beyond it (or with too few rows to fill it) a
``defaultdict(int)`` of the occupied keys. Moves are counted
in a dict keyed ``(t * size + v) * size + u``: moving ``v → u`` from ``t`` to ``t + 1`` swaps
with an agent that moves ``u → v`` then.
"""

from __future__ import annotations

from collections import defaultdict
from collections.abc import Iterable, Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass, field

import numpy as np
import numpy.typing as npt

DENSE_CAT_LIMIT = 64_000_000  # time steps × cells (bytes) up to which the counts are a flat byte table


def sparse_counts(items: Iterable[tuple[int, int]] = ()) -> defaultdict[int, int]:
    """Counts of the occupied keys. A missing key reads 0 and is inserted (a C-speed lookup from
    then on, where a ``__missing__`` method would run Python code on every miss of the low
    level); :meth:`AvoidanceTable.avoiding` drops the zeros when they pile up."""
    return defaultdict(int, items)


@dataclass(slots=True)
class ConflictAvoidance:
    """What one agent's search reads: the other agents' paths as counts (tie-breaking only).

    ``occ[t * size + v]``: other agents on ``v`` at ``t`` (``t < horizon``); ``final[v]``: 1 where
    another agent stays for ever (read for ``t ≥ horizon``); ``moves``: keys of moves that
    swap with another agent (the agent's own moves left out); ``goal_times``: sorted times
    (with repetition) at which another agent is on this agent's goal.
    """

    horizon: int
    occ: bytes | bytearray | dict[int, int]
    final: bytes | bytearray
    moves: dict[int, int] = field(default_factory=dict)
    goal_times: list[int] = field(default_factory=list)


class AvoidanceTable:
    """Counts of the agents' current paths on a graph of ``size`` vertices (see the module doc).

    ``goals[a]`` is agent ``a``'s goal. Rows start absent; :meth:`set_row` and :meth:`sync`
    put paths in (``None`` takes a row out).
    """

    def __init__(self, size: int, goals: Sequence[int], *, incremental: bool = True):
        self.size = size
        self.goals = [int(g) for g in goals]
        self.n = len(self.goals)
        self.incremental = incremental
        self.paths: list[tuple[int, ...] | None] = [None] * self.n
        self.lengths = [0] * self.n
        self.length_count: dict[int, int] = {}  # how many present rows have each length
        self.move_keys: list[list[int]] = [[] for _ in range(self.n)]  # each present row's move keys
        self.horizon = 0
        self.capacity = 0  # time steps the dense buffer holds
        self.dense = self._wants_dense(0, 0)
        # a bytearray exactly when ``dense``: the branches test the type, which is the same test
        self.counts: bytearray | defaultdict[int, int] = bytearray() if self.dense else sparse_counts()
        self.final = bytearray(size)
        self.moves: dict[int, int] = {}
        self.rebuilds = 0

    # ------------------------------------------------------------------ rows

    def sync(self, paths: Sequence[tuple[int, ...] | None]) -> None:
        """Make the table count exactly ``paths`` (by identity: unchanged rows cost nothing)."""
        cur = self.paths
        changed = [a for a in range(self.n) if cur[a] is not paths[a]]
        if not changed:
            return
        if not self.incremental or 4 * len(changed) > self.n:
            self._rebuild(paths)
            return
        for a in changed:
            self._remove(a)
        self._fit_horizon(max(self.length_count, default=0), changed, paths)
        for a in changed:
            self._add(a, paths[a])

    def set_row(self, agent: int, path: tuple[int, ...] | None) -> None:
        """Count ``path`` as ``agent``'s row (``None``: no row)."""
        if self.paths[agent] is path:
            return
        paths = list(self.paths)
        paths[agent] = path
        if not self.incremental:
            self._rebuild(paths)
            return
        self._remove(agent)
        self._fit_horizon(max(self.length_count, default=0), [agent], paths)
        self._add(agent, path)

    @contextmanager
    def avoiding(self, agent: int) -> Iterator[ConflictAvoidance]:
        """The CAT of ``agent``: the table without its own row, lent for the duration of the block."""
        path = self.paths[agent]
        goal = self.goals[agent]
        if path is not None:
            self._count_row(path, self.horizon, -1)
            self._count_moves(self.move_keys[agent], -1)
        was_final = self.final[goal]
        self.final[goal] = 0
        try:
            yield ConflictAvoidance(self.horizon, self.counts, self.final, self.moves, self._goal_times(goal))
        finally:
            self.final[goal] = was_final
            if path is not None:
                self._count_row(path, self.horizon, 1)
                self._count_moves(self.move_keys[agent], 1)
            counts = self.counts
            if not isinstance(counts, bytearray) and len(counts) > 4 * sum(self.length_count.values()) * self.horizon + 65536:
                self.counts = sparse_counts((k, v) for k, v in counts.items() if v)

    # ------------------------------------------------------------------ internals

    def _goal_times(self, goal: int) -> list[int]:
        h, size = self.horizon, self.size
        if h == 0:
            return []
        counts = self.counts
        if isinstance(counts, bytearray):
            col = np.frombuffer(counts, dtype=np.uint8)[goal: h * size: size]
            times: list[int] = np.repeat(np.arange(h), col).tolist()
            return times
        return [t for t in range(h) for _ in range(counts[t * size + goal])]

    def _padded(self, path: tuple[int, ...], horizon: int) -> npt.NDArray[np.int64]:
        n = len(path)
        row = np.empty(horizon, dtype=np.int64)
        row[:min(n, horizon)] = path[:horizon]
        row[n:] = path[-1]
        return row + np.arange(horizon, dtype=np.int64) * self.size

    def _count_row(self, path: tuple[int, ...], horizon: int, sign: int) -> None:
        if horizon == 0:
            return
        counts = self.counts
        if isinstance(counts, bytearray):
            view = np.frombuffer(counts, dtype=np.uint8)
            keys = self._padded(path, horizon)
            if sign > 0:
                view[keys] += 1
            else:
                view[keys] -= 1
            return
        size = self.size
        last = len(path) - 1
        for t in range(horizon):
            key = t * size + path[t if t < last else last]
            value = counts[key] + sign
            if value:
                counts[key] = value
            else:
                del counts[key]

    def _move_keys(self, path: tuple[int, ...]) -> list[int]:
        """Keys ``(t * size + b) * size + a`` of the path's moves ``a → b`` from ``t`` (what a swap would be)."""
        size = self.size
        return [(t * size + b) * size + a for t, (a, b) in enumerate(zip(path, path[1:])) if a != b]

    def _count_moves(self, keys: list[int], sign: int) -> None:
        moves = self.moves
        for key in keys:
            value = moves.get(key, 0) + sign
            if value:
                moves[key] = value
            else:
                del moves[key]

    def _remove(self, agent: int) -> None:
        path = self.paths[agent]
        if path is None:
            return
        self._count_row(path, self.horizon, -1)
        self._count_moves(self.move_keys[agent], -1)
        self.final[self.goals[agent]] = 0
        self.paths[agent] = None
        n = self.lengths[agent]
        left = self.length_count[n] - 1
        if left:
            self.length_count[n] = left
        else:
            del self.length_count[n]
        self.lengths[agent] = 0
        self.move_keys[agent] = []

    def _add(self, agent: int, path: tuple[int, ...] | None) -> None:
        if path is None:
            return
        self.paths[agent] = path
        n = self.lengths[agent] = len(path)
        self.length_count[n] = self.length_count.get(n, 0) + 1
        self._count_row(path, self.horizon, 1)
        keys = self.move_keys[agent] = self._move_keys(path)
        self._count_moves(keys, 1)
        self.final[self.goals[agent]] = 1

    def _fit_horizon(self, others: int, incoming: Sequence[int], paths: Sequence[tuple[int, ...] | None]) -> None:
        """Set the horizon to the longest of the present rows (max length ``others``) and the
        incoming ones, padding or un-padding the present rows on their goals."""
        lengths = [len(p) for a in incoming if (p := paths[a]) is not None]
        new = max([others, *lengths])
        old = self.horizon
        rows = sum(self.length_count.values()) + len(lengths)
        if self.dense != self._wants_dense(new, rows):  # switch the representation
            self._rebuild_rows([b for b in range(self.n) if self.paths[b] is not None], new, rows)
            return
        if new == old:
            return
        present = [b for b in range(self.n) if self.paths[b] is not None]
        counts = self.counts
        if new > self.capacity and isinstance(counts, bytearray):
            cap = max(new, 2 * self.capacity, 8)
            if cap * self.size > DENSE_CAT_LIMIT:
                cap = new
            counts.extend(bytes((cap - self.capacity) * self.size))
            self.capacity = cap
        lo, hi, sign = (old, new, 1) if new > old else (new, old, -1)
        if present and hi > lo:
            goals = np.asarray([self.goals[b] for b in present], dtype=np.int64)
            keys = (goals[:, None] + (np.arange(lo, hi, dtype=np.int64) * self.size)[None, :]).ravel()
            if isinstance(counts, bytearray):
                view = np.frombuffer(counts, dtype=np.uint8)
                if sign > 0:
                    view[keys] += 1
                else:
                    view[keys] -= 1
            else:
                for key in keys.tolist():
                    value = counts[key] + sign
                    if value:
                        counts[key] = value
                    else:
                        del counts[key]
        self.horizon = new

    def _wants_dense(self, horizon: int, rows: int) -> bool:
        """Dense when the table fits and the rows fill it enough (two agents on a big map: sparse)."""
        return horizon * self.size <= DENSE_CAT_LIMIT and self.size <= 64 * max(rows, 1)

    def _rebuild_rows(self, present: Sequence[int], horizon: int, rows: int) -> None:
        keep = set(present)
        self._rebuild([self.paths[b] if b in keep else None for b in range(self.n)], horizon, rows)

    def _rebuild(self, paths: Sequence[tuple[int, ...] | None], horizon: int | None = None,
                 rows: int | None = None) -> None:
        """Count ``paths`` from scratch with numpy (O(n·T + horizon·cells) dense)."""
        self.rebuilds += 1
        size = self.size
        present = [a for a in range(self.n) if paths[a] is not None]
        self.paths = [None] * self.n
        self.lengths = [0] * self.n
        self.length_count = {}
        self.move_keys = [[] for _ in range(self.n)]
        for a in present:
            p = paths[a]
            assert p is not None
            self.paths[a] = p
            n = self.lengths[a] = len(p)
            self.length_count[n] = self.length_count.get(n, 0) + 1
            self.move_keys[a] = self._move_keys(p)
        h = horizon if horizon is not None else max((self.lengths[a] for a in present), default=0)
        self.horizon = h
        self.final = bytearray(size)
        for a in present:
            self.final[self.goals[a]] = 1
        self.moves = {}
        for a in present:
            self._count_moves(self.move_keys[a], 1)
        self.dense = self._wants_dense(h, len(present) if rows is None else rows)
        if not present or h == 0:
            self.counts, self.capacity = (bytearray(), 0) if self.dense else (sparse_counts(), 0)
            return
        occ = np.empty((len(present), h), dtype=np.int64)
        for k, a in enumerate(present):
            p = paths[a]
            assert p is not None
            n = len(p)
            occ[k, :min(n, h)] = p[:h]
            occ[k, n:] = p[-1]
        keys = (occ + (np.arange(h, dtype=np.int64) * size)[None, :]).ravel()
        if self.dense:
            cap = h
            self.counts = bytearray(np.minimum(np.bincount(keys, minlength=cap * size), 255).astype(np.uint8).tobytes())
            self.capacity = cap
        else:
            values, counts = np.unique(keys, return_counts=True)
            self.counts = sparse_counts(zip(values.tolist(), counts.tolist()))
            self.capacity = 0
