"""A reservation table: which agent occupies which cell over which time steps.

The single-agent search of prioritized planning (:mod:`.sipp`) plans around the paths already
committed by the other agents; this table holds them. Per cell, the reserved intervals
``[start, end]`` (inclusive time steps, ``end`` = :data:`FOREVER` for an agent that rests there
from ``start`` on) are kept sorted and disjoint (the committed paths are collision-free), with
the agent of each. The *safe intervals* of a cell are the gaps between them (Phillips &
Likhachev, "SIPP: Safe interval path planning for dynamic environments", ICRA 2011).

Each agent's entries are also kept per agent, so a re-planned agent's future can be released
from a time step on (:meth:`Reservations.release_from`). Operations cost O(log k + k) for k
intervals on the cell (a list insert).
"""

from __future__ import annotations

from bisect import bisect_left, bisect_right
from collections.abc import Sequence

FOREVER = 1 << 40


class Reservations:
    """Reserved intervals per cell (see the module docstring)."""

    def __init__(self) -> None:
        self.starts: dict[int, list[int]] = {}
        self.ends: dict[int, list[int]] = {}
        self.agents: dict[int, list[int]] = {}
        self.of_agent: dict[int, list[tuple[int, int, int]]] = {}  # agent → (cell, start, end)

    # ------------------------------------------------------------------ queries

    def occupant(self, cell: int, t: int) -> int | None:
        """The agent on ``cell`` at time ``t``, or None."""
        starts = self.starts.get(cell)
        if not starts:
            return None
        k = bisect_right(starts, t) - 1
        if k >= 0 and self.ends[cell][k] >= t:
            return self.agents[cell][k]
        return None

    def rests(self, cell: int) -> int | None:
        """The agent that rests on ``cell`` for ever (its last interval there ends at FOREVER), or None."""
        ends = self.ends.get(cell)
        if ends and ends[-1] >= FOREVER:
            return self.agents[cell][-1]
        return None

    def intervals(self, cell: int) -> tuple[list[int], list[int], list[int]]:
        """``(starts, ends, agents)`` of the cell's reserved intervals, sorted (shared lists: do not modify)."""
        return self.starts.get(cell, _EMPTY), self.ends.get(cell, _EMPTY), self.agents.get(cell, _EMPTY)

    # ------------------------------------------------------------------ changes

    def _insert(self, agent: int, cell: int, start: int, end: int) -> None:
        starts = self.starts.setdefault(cell, [])
        ends = self.ends.setdefault(cell, [])
        agents = self.agents.setdefault(cell, [])
        k = bisect_left(starts, start)
        if (k > 0 and ends[k - 1] >= start) or (k < len(starts) and starts[k] <= end):
            other = agents[k - 1] if k > 0 and ends[k - 1] >= start else agents[k]
            raise ValueError(f"reservation of agent {agent} on cell {cell} at [{start}, {end}] collides with agent {other}")
        starts.insert(k, start)
        ends.insert(k, end)
        agents.insert(k, agent)
        self.of_agent.setdefault(agent, []).append((cell, start, end))

    def _remove(self, cell: int, start: int) -> None:
        starts = self.starts[cell]
        k = bisect_left(starts, start)
        del starts[k]
        del self.ends[cell][k]
        del self.agents[cell][k]

    def add_path(self, agent: int, cells: Sequence[int], t0: int, *, rest: bool = True) -> None:
        """Reserve ``cells[k]`` at time ``t0 + k`` for ``agent`` (runs of one cell become one
        interval); with ``rest`` the last cell stays reserved for ever."""
        if not cells:
            return
        run_cell, run_start = cells[0], t0
        for k in range(1, len(cells)):
            if cells[k] != run_cell:
                self._insert(agent, run_cell, run_start, t0 + k - 1)
                run_cell, run_start = cells[k], t0 + k
        self._insert(agent, run_cell, run_start, FOREVER if rest else t0 + len(cells) - 1)

    def release_from(self, agent: int, t: int) -> list[tuple[int, int, int]]:
        """Drop ``agent``'s reservations at times ≥ ``t`` (intervals that began before ``t`` end at
        ``t − 1``); returns the entries as they were, for :meth:`restore`."""
        keep, dropped = [], []
        for cell, start, end in self.of_agent.get(agent, []):
            if end < t:
                keep.append((cell, start, end))
                continue
            dropped.append((cell, start, end))
            self._remove(cell, start)
            if start < t:
                self._insert_raw(agent, cell, start, t - 1)
                keep.append((cell, start, t - 1))
        self.of_agent[agent] = keep
        return dropped

    def restore(self, agent: int, t: int, dropped: list[tuple[int, int, int]]) -> None:
        """Undo :meth:`release_from` ``(agent, t)``: whatever the agent reserved since is dropped
        and its entries ``dropped`` come back as they were."""
        self.release_from(agent, t)
        keep = self.of_agent.get(agent, [])
        for cell, start, end in dropped:
            if start < t:
                self._remove(cell, start)
                keep.remove((cell, start, t - 1))
            self._insert(agent, cell, start, end)

    def _insert_raw(self, agent: int, cell: int, start: int, end: int) -> None:
        starts = self.starts.setdefault(cell, [])
        k = bisect_left(starts, start)
        starts.insert(k, start)
        self.ends.setdefault(cell, []).insert(k, end)
        self.agents.setdefault(cell, []).insert(k, agent)


_EMPTY: list[int] = []

__all__ = ["FOREVER", "Reservations"]
