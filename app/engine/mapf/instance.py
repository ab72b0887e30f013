"""A MAPF instance (grid, agents' starts and goals) and how to load one.

Sources: a libMultiRobotPlanning YAML/JSON file, or a MovingAI ``.map`` with the
first N agents of a ``.scen`` (Stern et al., SoCS 2019). :func:`check_agents` is
the one place where starts and goals are validated: every cell inside the grid and
free, starts pairwise distinct, goals pairwise distinct (two agents cannot both
stay on one cell forever, so a shared goal is an error, not a hard instance).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, cast

from .formats import Cell, FormatError, load_structured, parse_libmrp_instance, parse_movingai_map, parse_movingai_scen
from .grid import Grid


class MapfInputError(ValueError):
    """Invalid agents for a grid; the message names the field (``goals[3]``) and the problem."""


@dataclass
class MapfInstance:
    """A grid with one start and one goal per agent (cells as ``(x, y)``)."""

    grid: Grid
    starts: list[Cell]
    goals: list[Cell]
    names: list[str] = field(default_factory=list)
    source: str = ""

    def __post_init__(self) -> None:
        if not self.names:
            self.names = [f"agent{k}" for k in range(len(self.starts))]
        check_agents(self.grid, self.starts, self.goals, self.names)


def _as_cell(value: object, where: str) -> Cell:
    try:
        x, y = cast("tuple[Any, Any]", value)  # any value: the unpacking and the checks reject the rest
        if isinstance(x, bool) or isinstance(y, bool) or int(x) != x or int(y) != y:
            raise TypeError
        return int(x), int(y)
    except (TypeError, ValueError):
        raise MapfInputError(f"{where}: expected a cell [x, y] of two whole numbers, got {value!r}") from None


def check_agents(
    grid: Grid,
    starts: Sequence[Sequence[int]],
    goals: Sequence[Sequence[int]],
    names: Sequence[str] | None = None,
) -> tuple[list[Cell], list[Cell]]:
    """Validate starts and goals on ``grid``; return them as ``(x, y)`` tuples.

    Raises :class:`MapfInputError` naming the first bad field: a count mismatch,
    a cell outside the grid or on an obstacle, two agents with the same start or
    the same goal.
    """
    if len(starts) != len(goals):
        raise MapfInputError(f"goals: {len(goals)} goals for {len(starts)} starts (one each)")
    if names is not None and len(names) != len(starts):
        raise MapfInputError(f"names: {len(names)} names for {len(starts)} agents")

    def label(k: int) -> str:
        return f" ({names[k]})" if names else ""

    out: dict[str, list[Cell]] = {"starts": [], "goals": []}
    for key, cells in (("starts", starts), ("goals", goals)):
        seen: dict[Cell, int] = {}
        for k, raw in enumerate(cells):
            cell = _as_cell(raw, f"{key}[{k}]")
            if not grid.in_bounds(cell):
                raise MapfInputError(f"{key}[{k}]{label(k)}: cell {list(cell)} is outside the {grid.width}×{grid.height} grid")
            if grid.blocked[grid.cell_id(cell)]:
                raise MapfInputError(f"{key}[{k}]{label(k)}: cell {list(cell)} is an obstacle")
            if cell in seen:
                j = seen[cell]
                what = "start on" if key == "starts" else "have the same goal"
                raise MapfInputError(
                    f"{key}[{k}]{label(k)}: agents {j} and {k} both {what} {list(cell)}; "
                    + ("two agents cannot share a start" if key == "starts"
                       else "two agents cannot share a goal (both would have to stay there)")
                )
            seen[cell] = k
            out[key].append(cell)
    return out["starts"], out["goals"]


def instance_from_libmrp(text: str, source: str = "") -> MapfInstance:
    """A libMultiRobotPlanning YAML (or JSON) instance."""
    data = parse_libmrp_instance(load_structured(text, source or "instance"))
    for k, cell in enumerate(data["obstacles"]):
        if not (0 <= cell[0] < data["width"] and 0 <= cell[1] < data["height"]):
            raise FormatError(f"map.obstacles[{k}]: {list(cell)} is outside the {data['width']}×{data['height']} grid")
    grid = Grid(data["width"], data["height"], data["obstacles"])
    try:
        return MapfInstance(grid, data["starts"], data["goals"], data["names"], source)
    except MapfInputError as exc:
        raise FormatError(str(exc).replace("starts[", "agents[").replace("goals[", "agents[")) from None


def instance_from_movingai(map_text: str, scen_text: str, agents: int | None = None, source: str = "") -> MapfInstance:
    """A MovingAI map with the first ``agents`` agents of a scenario."""
    width, height, blocked = parse_movingai_map(map_text)
    rows = parse_movingai_scen(scen_text, agents=agents)
    for row in rows:
        if (row["width"], row["height"]) != (width, height):
            raise FormatError(
                f"scen line {row['line']}: map size {row['width']}×{row['height']} differs from the map's {width}×{height}"
            )
    grid = Grid(width, height, blocked)
    starts = [r["start"] for r in rows]
    goals = [r["goal"] for r in rows]
    try:
        return MapfInstance(grid, starts, goals, [f"agent{k}" for k in range(len(rows))], source)
    except MapfInputError as exc:
        raise FormatError(f"scen: {exc}") from None


def load_instance(path: str | Path, *, scen: str | Path | None = None, agents: int | None = None) -> MapfInstance:
    """Load ``path``: a libMultiRobotPlanning ``.yaml``/``.json``, or a MovingAI ``.map`` with ``scen``.

    ``agents`` takes the first N agents (of the scenario, or of the YAML list).
    """
    path = Path(path)
    if agents is not None and agents < 1:
        raise FormatError(f"agents: must be at least 1, not {agents}")
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as exc:
        raise FormatError(f"{path}: cannot be read ({exc.strerror})") from None
    if path.suffix == ".scen":
        raise FormatError(f"{path}: a .scen file goes with --scen; give the .map file first")
    if path.suffix == ".map":
        if scen is None:
            raise FormatError(f"{path}: a MovingAI map needs a scenario (--scen FILE)")
        try:
            scen_text = Path(scen).read_text(encoding="utf-8")
        except OSError as exc:
            raise FormatError(f"{scen}: cannot be read ({exc.strerror})") from None
        return instance_from_movingai(text, scen_text, agents, source=str(path))
    if scen is not None:
        raise FormatError(f"{path}: --scen goes with a MovingAI .map file, not a {path.suffix or 'plain'} file")
    inst = instance_from_libmrp(text, source=str(path))
    if agents is not None:
        if agents > len(inst.starts):
            raise FormatError(f"agents: {agents} asked for but {path} has only {len(inst.starts)}")
        inst = MapfInstance(inst.grid, inst.starts[:agents], inst.goals[:agents], inst.names[:agents], inst.source)
    return inst
