"""An independent check of a MAPF solution, written apart from the solvers.

A schedule is valid when, for every agent: the path is non-empty, starts at the
agent's start and ends at its goal; every step is a wait or one move to a
4-neighbour; every cell is inside the grid and free. Between agents (each one
staying at its goal after its path ends): no two agents on one cell at one time
(vertex conflict) and no two agents swapping cells in one step (swap conflict).
Cost of an agent = the time of its final arrival at its goal (trailing waits at
the goal do not count); sum of costs and makespan follow. O(agents × makespan).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

from .grid import Grid

Cell = tuple[int, int]


@dataclass
class Validation:
    """The verdict: ``problems`` is empty for a valid schedule."""

    problems: list[str] = field(default_factory=list)
    sum_of_costs: int = 0
    makespan: int = 0
    costs: list[int] = field(default_factory=list)

    @property
    def ok(self) -> bool:
        return not self.problems

    def to_json(self) -> dict[str, Any]:
        return {"valid": self.ok, "problems": self.problems, "sum_of_costs": self.sum_of_costs, "makespan": self.makespan}


def validate_paths(
    grid: Grid,
    starts: Sequence[Sequence[int]],
    goals: Sequence[Sequence[int]],
    paths: Sequence[Sequence[Sequence[int]]],
    names: Sequence[str] | None = None,
    *,
    max_problems: int = 50,
) -> Validation:
    """Check ``paths`` (per agent one ``(x, y)`` per time step) against the rules above."""
    names = list(names) if names is not None else [f"agent{k}" for k in range(len(starts))]
    out = Validation()
    problems = out.problems

    def free(c: Cell) -> bool:
        return 0 <= c[0] < grid.width and 0 <= c[1] < grid.height and not grid.blocked[c[1] * grid.width + c[0]]

    if len(paths) != len(starts):
        problems.append(f"{len(paths)} paths for {len(starts)} agents")
        return out
    clean: list[list[Cell]] = []
    for k, raw in enumerate(paths):
        who = f"agent {names[k]}"
        path = [(int(c[0]), int(c[1])) for c in raw]
        clean.append(path)
        if not path:
            problems.append(f"{who}: empty path")
            continue
        if path[0] != tuple(starts[k]):
            problems.append(f"{who}: starts at {list(path[0])}, not at its start {list(starts[k])}")
        if path[-1] != tuple(goals[k]):
            problems.append(f"{who}: ends at {list(path[-1])}, not at its goal {list(goals[k])}")
        for t, c in enumerate(path):
            if not free(c):
                problems.append(f"{who}: at t={t} on {list(c)}, which is outside the grid or an obstacle")
        for t in range(1, len(path)):
            (x0, y0), (x1, y1) = path[t - 1], path[t]
            if abs(x0 - x1) + abs(y0 - y1) > 1:
                problems.append(f"{who}: jumps from {list(path[t - 1])} to {list(path[t])} between t={t - 1} and t={t}")
    if problems:
        return _finish(out, clean, goals, max_problems)

    horizon = max(len(p) for p in clean)

    def at(k: int, t: int) -> Cell:
        p = clean[k]
        return p[t] if t < len(p) else p[-1]

    for t in range(horizon):
        where: dict[Cell, int] = {}
        for k in range(len(clean)):
            c = at(k, t)
            if c in where:
                problems.append(f"vertex conflict: agents {names[where[c]]} and {names[k]} both on {list(c)} at t={t}")
            else:
                where[c] = k
        if t + 1 < horizon:
            moves: dict[tuple[Cell, Cell], int] = {}
            for k in range(len(clean)):
                a, b = at(k, t), at(k, t + 1)
                if a != b:
                    if (b, a) in moves:
                        j = moves[(b, a)]
                        problems.append(
                            f"swap conflict: agents {names[j]} and {names[k]} swap {list(b)} and {list(a)} between t={t} and t={t + 1}"
                        )
                    moves[(a, b)] = k
        if len(problems) >= max_problems:
            break
    return _finish(out, clean, goals, max_problems)


def _finish(out: Validation, paths: list[list[Cell]], goals: Sequence[Sequence[int]], max_problems: int) -> Validation:
    costs = []
    for k, path in enumerate(paths):
        goal = tuple(goals[k])
        cost = len(path) - 1
        while cost > 0 and path[cost - 1] == goal and path[cost] == goal:
            cost -= 1
        costs.append(max(cost, 0))
    out.costs = costs
    out.sum_of_costs = sum(costs)
    out.makespan = max(costs, default=0)
    del out.problems[max_problems:]
    return out
