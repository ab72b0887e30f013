"""File formats of MAPF instances and sites.

MovingAI ``.map`` (Stern et al., "Multi-agent pathfinding: definitions, variants,
and benchmarks", SoCS 2019)::

    type octile
    height H
    width W
    map
    <H lines of W characters>

Row ``y`` is line ``y`` after ``map`` (0 at the top), column ``x`` is the
character index. ``.``, ``G`` and ``S`` are passable; every other character
(``@``, ``O``, ``T``, ``W``…) is blocked.
"""

from __future__ import annotations

from typing import Any, TypedDict

PASSABLE = frozenset(".GS")


class FormatError(ValueError):
    """A malformed instance or map file; the message names the line or field."""


def parse_movingai_map(text: str) -> tuple[int, int, list[tuple[int, int]]]:
    """Parse MovingAI map text into ``(width, height, blocked cells as (x, y))``."""
    lines = text.replace("\r\n", "\n").replace("\r", "\n").split("\n")
    header: dict[str, str] = {}
    i = 0
    while i < len(lines):
        line = lines[i].strip()
        i += 1
        if not line:
            continue
        if line.lower() == "map":
            break
        key, _, value = line.partition(" ")
        header[key.lower()] = value.strip()
    else:
        raise FormatError("map: no 'map' line after the header")
    try:
        height, width = int(header["height"]), int(header["width"])
    except KeyError as exc:
        raise FormatError(f"map: header has no '{exc.args[0]}' line") from None
    except ValueError:
        raise FormatError("map: 'height' and 'width' must be whole numbers") from None
    if width < 1 or height < 1:
        raise FormatError("map: width and height must be at least 1")
    rows = lines[i:i + height]
    if len(rows) < height or any(len(row.rstrip("\n")) < width for row in rows):
        short = next((k for k, row in enumerate(rows) if len(row) < width), len(rows))
        raise FormatError(f"map: row {short} is missing or shorter than width {width}")
    blocked = [(x, y) for y, row in enumerate(rows) for x, ch in enumerate(row[:width]) if ch not in PASSABLE]
    return width, height, blocked


# --------------------------------------------------------------------------- MovingAI .scen

Cell = tuple[int, int]


class ScenAgent(TypedDict):
    """One agent line of a ``.scen`` file (``line``: its line number)."""

    map: str
    width: int
    height: int
    start: Cell
    goal: Cell
    line: int


def parse_movingai_scen(text: str, *, agents: int | None = None) -> list[ScenAgent]:
    """Parse a MovingAI ``.scen`` file into its first ``agents`` agent lines.

    Each line (after ``version 1``) has nine tab-separated fields: ``bucket map
    width height start_x start_y goal_x goal_y optimal_length``; x is the column,
    y the row. Returns ``[{"map", "width", "height", "start": (x, y), "goal": (x, y)}]``.
    ``optimal_length`` is ignored: it is an 8-connected length (see the data README).
    """
    if agents is not None and agents < 1:
        raise FormatError(f"scen: the number of agents must be at least 1, not {agents}")
    lines = text.replace("\r\n", "\n").replace("\r", "\n").split("\n")
    out: list[ScenAgent] = []
    for number, raw in enumerate(lines, start=1):
        line = raw.strip()
        if not line or (number == 1 and line.lower().startswith("version")):
            continue
        fields = line.split("\t") if "\t" in line else line.split()
        if len(fields) < 8:
            raise FormatError(f"scen line {number}: expected 9 tab-separated fields, found {len(fields)}")
        try:
            width, height, sx, sy, gx, gy = (int(f) for f in fields[2:8])
        except ValueError:
            raise FormatError(f"scen line {number}: width, height, start and goal must be whole numbers") from None
        out.append({"map": fields[1], "width": width, "height": height, "start": (sx, sy), "goal": (gx, gy), "line": number})
        if agents is not None and len(out) == agents:
            break
    if not out:
        raise FormatError("scen: no agent lines")
    if agents is not None and len(out) < agents:
        raise FormatError(f"scen: {agents} agents asked for but the file has only {len(out)}")
    return out


# --------------------------------------------------------------------------- libMultiRobotPlanning YAML


def _cell(value: object, where: str) -> Cell:
    if (
        not isinstance(value, (list, tuple))
        or len(value) != 2
        or not all(isinstance(v, int) and not isinstance(v, bool) for v in value)
    ):
        raise FormatError(f"{where}: expected [x, y] with two whole numbers, got {value!r}")
    return int(value[0]), int(value[1])


class LibmrpInstance(TypedDict):
    """A validated libMultiRobotPlanning instance (:func:`parse_libmrp_instance`)."""

    width: int
    height: int
    obstacles: list[Cell]
    names: list[str]
    starts: list[Cell]
    goals: list[Cell]


def parse_libmrp_instance(data: object) -> LibmrpInstance:
    """Validate a libMultiRobotPlanning instance (already parsed from YAML or JSON).

    Shape: ``{"map": {"dimensions": [W, H], "obstacles": [[x, y], …]},
    "agents": [{"name", "start": [x, y], "goal": [x, y]}, …]}``. Returns
    ``{"width", "height", "obstacles", "names", "starts", "goals"}``; bounds and
    obstacles are checked by the instance (:mod:`app.engine.mapf.instance`).
    """
    if not isinstance(data, dict):
        raise FormatError("instance: expected a mapping with 'map' and 'agents'")
    m = data.get("map")
    if not isinstance(m, dict):
        raise FormatError("map: missing, or not a mapping with 'dimensions' and 'obstacles'")
    dims = m.get("dimensions")
    if (
        not isinstance(dims, (list, tuple))
        or len(dims) != 2
        or not all(isinstance(v, int) and not isinstance(v, bool) and v >= 1 for v in dims)
    ):
        raise FormatError(f"map.dimensions: expected [width, height] with whole numbers ≥ 1, got {dims!r}")
    obstacles_raw = m.get("obstacles") or []
    if not isinstance(obstacles_raw, (list, tuple)):
        raise FormatError("map.obstacles: expected a list of [x, y] cells")
    obstacles = [_cell(c, f"map.obstacles[{k}]") for k, c in enumerate(obstacles_raw)]
    agents_raw = data.get("agents")
    if not isinstance(agents_raw, (list, tuple)) or not agents_raw:
        raise FormatError("agents: expected a non-empty list of {name, start, goal}")
    names: list[str] = []
    starts: list[Cell] = []
    goals: list[Cell] = []
    for k, agent in enumerate(agents_raw):
        if not isinstance(agent, dict):
            raise FormatError(f"agents[{k}]: expected a mapping with name, start and goal")
        for key in ("start", "goal"):
            if key not in agent:
                raise FormatError(f"agents[{k}].{key}: missing")
        name = agent.get("name", f"agent{k}")
        if not isinstance(name, (str, int)) or isinstance(name, bool) or str(name).strip() == "":
            raise FormatError(f"agents[{k}].name: expected a non-empty name, got {name!r}")
        names.append(str(name))
        starts.append(_cell(agent["start"], f"agents[{k}].start"))
        goals.append(_cell(agent["goal"], f"agents[{k}].goal"))
    seen: dict[str, int] = {}
    for k, name in enumerate(names):
        if name in seen:
            raise FormatError(f"agents[{k}].name: '{name}' is also the name of agents[{seen[name]}]")
        seen[name] = k
    return {"width": int(dims[0]), "height": int(dims[1]), "obstacles": obstacles, "names": names, "starts": starts, "goals": goals}


def load_structured(text: str, what: str) -> object:
    """Parse YAML (a superset of JSON; YAML 1.2 core schema, :mod:`app.engine.yaml12`) text, naming ``what`` in the error."""
    from app.engine import yaml12

    try:
        return yaml12.load(text)
    except yaml12.YAMLError as exc:
        raise FormatError(f"{what}: not valid YAML or JSON ({str(exc).splitlines()[0]})") from None


# --------------------------------------------------------------------------- schedules


def schedule_document(
    names: list[str],
    paths: list[list[Cell]],
    *,
    statistics: dict[str, Any] | None = None,
) -> dict[str, Any]:
    """The libMultiRobotPlanning output shape.

    ``{"statistics": {"cost", "makespan", …}, "schedule": {name: [{"x", "y", "t"}, …]}}``
    with one entry per time step from 0 to the agent's final arrival.
    """
    stats: dict[str, Any] = {"cost": 0, "makespan": 0}
    costs = [len(p) - 1 for p in paths]
    if costs:
        stats = {"cost": sum(costs), "makespan": max(costs)}
    stats.update(statistics or {})
    schedule = {
        name: [{"x": int(x), "y": int(y), "t": t} for t, (x, y) in enumerate(path)]
        for name, path in zip(names, paths)
    }
    return {"statistics": stats, "schedule": schedule}


def parse_schedule(data: object) -> dict[str, list[Cell]]:
    """Read a schedule (libMultiRobotPlanning shape) into ``{name: [(x, y) per t]}``.

    Entries must have whole-number ``x``, ``y``, ``t`` with ``t`` = 0, 1, 2, … in order.
    """
    if not isinstance(data, dict) or not isinstance(data.get("schedule"), dict):
        raise FormatError("schedule: expected a mapping with a 'schedule' mapping of agent name to steps")
    out: dict[str, list[Cell]] = {}
    for name, steps in data["schedule"].items():
        where = f"schedule.{name}"
        if not isinstance(steps, list) or not steps:
            raise FormatError(f"{where}: expected a non-empty list of {{x, y, t}}")
        path: list[Cell] = []
        for k, step in enumerate(steps):
            if not isinstance(step, dict) or not all(
                isinstance(step.get(f), int) and not isinstance(step.get(f), bool) for f in ("x", "y", "t")
            ):
                raise FormatError(f"{where}[{k}]: expected whole numbers x, y and t, got {step!r}")
            if step["t"] != k:
                raise FormatError(f"{where}[{k}]: t is {step['t']}, expected {k} (one entry per time step from 0)")
            path.append((step["x"], step["y"]))
        out[str(name)] = path
    return out
