"""Capability Profiles, Task Descriptions and the scenario document.

This module is the one schema of the project: the API, the CLI and the engine all
validate with it.

*Attributes* are typed. A robot's Capability Profile maps attribute names to values,
a task's Task Description maps attribute names to requirements. An attribute's *kind*
(number, ordinal, set, boolean, text: :mod:`app.engine.capabilities`, one module each)
parses both and states their form: a number ``500`` or ``"0.5 t"`` against
``{"min": 400, "max": "1 t"}``, an ordinal level against ``{"min": "flat"}``, a list of
names against ``{"all_of": […], "any_of": […], "none_of": […]}``, a boolean against
``{"equals": true}``; a bare requirement value means ``min`` (numbers, levels),
``all_of`` (sets) or ``equals`` (booleans).

Every requirement may add ``"hard": false`` (a soft preference; hard is the default)
and ``"weight": w`` (w > 0, default 1). A requirement on an attribute that nobody
declared, or on a ``text`` attribute, is kept as an :class:`UndeterminedRequirement`:
the rules cannot judge it and the LLM stage is asked about exactly that component.

Quantities have their physical range: every default number attribute is ≥ 0 (masses,
lengths, speeds, durations, forces, percentages); a declared number attribute has the
range its ``min``/``max`` give, if any (a declaration replaces the default of the same
name entirely). A capability value or a requirement bound outside the range is refused
(``payload_kg: -500 kg is impossible: must be ≥ 0 kg``).

The default vocabulary (:data:`DEFAULT_ATTRIBUTES`) covers common construction-robot
traits; a scenario's ``attributes`` section declares more or redefines one (e.g. its
own terrain levels).

Validation errors are raised as one pydantic ``ValidationError`` whose locations name
the field (``("robots", 1, "capabilities", "payload_kg")``) and whose messages name
the robot or task.
"""

from __future__ import annotations

import os
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Annotated, Any, Literal

from pydantic import (
    BaseModel,
    ConfigDict,
    Field,
    PrivateAttr,
    StringConstraints,
    ValidationError,
    ValidationInfo,
    field_validator,
    model_validator,
)
from pydantic_core import InitErrorDetails, PydanticCustomError

from .capabilities import KINDS, AttributeBase, Requirement
from .capabilities import AttributeSpec as AttributeSpec
from .capabilities.boolean import BooleanAttribute
from .capabilities.boolean import BooleanRequirement as BooleanRequirement
from .capabilities.number import NumberAttribute
from .capabilities.number import NumberRequirement as NumberRequirement
from .capabilities.ordinal import OrdinalAttribute
from .capabilities.ordinal import OrdinalRequirement as OrdinalRequirement
from .capabilities.sets import SetAttribute
from .capabilities.sets import SetRequirement as SetRequirement
from .capabilities.text import TextAttribute, undetermined
from .capabilities.text import UndeterminedRequirement as UndeterminedRequirement
from .mapf.formats import FormatError, parse_movingai_map

DEFAULT_MAX_GRID_SIDE = 2048
Cell = tuple[int, int]
Name = Annotated[str, StringConstraints(strip_whitespace=True, min_length=1, max_length=200)]

# --------------------------------------------------------------------------- attributes

ATTRIBUTE_KINDS = tuple(KINDS)


def _num(unit: str, description: str) -> NumberAttribute:
    """A default quantity: never negative."""
    return NumberAttribute(unit=unit, min=0, description=description)


DEFAULT_TERRAIN = OrdinalAttribute(
    levels=["fixed", "flat", "uneven", "rough"],
    description="Roughest ground the robot works on (fixed: bolted in place).",
)

DEFAULT_ATTRIBUTES: dict[str, AttributeBase] = {
    "payload_kg": _num("kg", "Largest load the robot can carry or lift."),
    "reach_m": _num("m", "Horizontal reach of the arm, boom or tool."),
    "lift_height_m": _num("m", "Highest point the robot can place a load."),
    "terrain": DEFAULT_TERRAIN,
    "speed_m_s": _num("m/s", "Travel speed."),
    "endurance_h": _num("h", "Working time on one battery charge or tank."),
    "footprint_m2": _num("m2", "Ground area the robot occupies."),
    "weight_kg": _num("kg", "Operating weight of the robot."),
    "precision_mm": _num("mm", "Placement precision (smaller is more precise; require it with max)."),
    "pushing_force_kn": _num("kN", "Force available for push manipulation (levelling, shaping)."),
    "max_wind_m_s": _num("m/s", "Highest wind speed the robot may work in."),
    "gradeability_pct": _num("%", "Steepest slope the robot can climb."),
    "tools": SetAttribute(description="End effectors and tools (gripper, welder, pusher_blade, bolt_driver…)."),
    "sensors": SetAttribute(description="Sensors (lidar, rgb_camera, thermal_camera, gnss…)."),
    "certifications": SetAttribute(description="Certifications and permits (lifting_ops, hot_work…)."),
    "anchoring": BooleanAttribute(description="Can anchor or fasten itself or loads against wind and loads."),
    "outdoor": BooleanAttribute(description="Rated for outdoor work."),
    "notes": TextAttribute(description="Anything else, in words."),
}


def _quantities() -> str:
    """The default attributes that have a physical range, as the schema's descriptions name them."""
    ranged = []
    for name, spec in DEFAULT_ATTRIBUTES.items():
        kind = KINDS[spec.kind]
        info = kind.info(spec)
        if info.get("min") is not None or info.get("max") is not None:
            ranged.append(f"{name} ({kind.hint(spec)})")
    return "; ".join(ranged)


_CAPABILITIES_DOC = (
    "Capability values by attribute name, typed by the site's vocabulary (`GET /v1/sites/{id}/attributes`); a name it "
    "does not declare is kept for the LLM stage. Values outside an attribute's range are refused; the default "
    "quantities: " + _quantities() + "."
)
_REQUIREMENTS_DOC = (
    "Requirements by attribute name, typed by the site's vocabulary (`GET /v1/sites/{id}/attributes`): e.g. "
    '`{"min": 400}` or `400` for a number, `{"all_of": ["welder"]}` for a set, with optional `hard` and `weight`; a '
    "requirement on a name it does not declare is left to the LLM stage. Bounds outside an attribute's range are "
    "refused; the default quantities: " + _quantities() + "."
)

@dataclass
class Vocabulary:
    """The attributes a site knows: the defaults overlaid with the site's declarations, each
    as its kind binds it (a number without a declared unit takes the unit of its name)."""

    attributes: dict[str, AttributeBase] = field(default_factory=lambda: dict(DEFAULT_ATTRIBUTES))

    def __post_init__(self) -> None:
        self.attributes = {name: KINDS[spec.kind].bind(name, spec) for name, spec in self.attributes.items()}

    @classmethod
    def from_declared(cls, declared: Mapping[str, AttributeBase] | None = None) -> Vocabulary:
        merged = dict(DEFAULT_ATTRIBUTES)
        merged.update(declared or {})
        return cls(merged)

    def capability(self, name: str, value: Any) -> Any:
        """The normalised value of capability ``name``; raises ValueError naming the problem.

        The attribute's kind parses it (numbers come back as floats in the attribute's
        unit, ordinal levels as their index, sets as frozensets of lower-case names). An
        undeclared capability is returned as given (it makes cells undetermined, see
        suitability).
        """
        spec = self.attributes.get(name)
        if spec is None:
            return value
        return KINDS[spec.kind].capability(spec, value)

    def requirement(self, name: str, raw: Any) -> Requirement:
        """Parse requirement ``raw`` on attribute ``name`` with its kind; raises ValueError naming the problem.

        A requirement on an attribute nobody declared is kept undetermined (for the LLM stage).
        """
        spec = self.attributes.get(name)
        if spec is None:
            return undetermined(name, raw, f"attribute '{name}' is not declared")
        req: Requirement = KINDS[spec.kind].requirement(name, spec, raw)
        return req


# --------------------------------------------------------------------------- documents


class SiteSpec(BaseModel):
    """A site: a grid of ``width`` × ``height`` cells, ``[x, y]`` with x to the right, y down.

    Give either ``obstacles`` (blocked cells) or ``map``, the text of a MovingAI
    ``.map`` file, from which width, height and obstacles are read.
    """

    model_config = ConfigDict(extra="forbid")

    name: Name
    width: int = Field(ge=1)
    height: int = Field(ge=1)
    obstacles: list[Cell] = Field(default_factory=list)
    cell_size_m: float = Field(1.0, gt=0, le=1000)
    step_s: float | None = Field(None, gt=0, le=86_400, allow_inf_nan=False,
                                 description="Seconds of one plan time step, if the site gives it (schedules are then "
                                 "also shown in clock time); none: plans count steps only.")
    description: str = Field("", max_length=20000, description="Construction context (weather, phase…), given to the LLM.")

    _blocked: frozenset[Cell] = PrivateAttr(default=frozenset())

    @model_validator(mode="before")
    @classmethod
    def _from_map(cls, data: Any) -> Any:
        if isinstance(data, Mapping) and data.get("map") is not None:
            data = dict(data)
            text = data.pop("map")
            if not isinstance(text, str):
                raise ValueError("map must be the text of a MovingAI .map file")
            try:
                width, height, blocked = parse_movingai_map(text)
            except FormatError as exc:
                raise ValueError(str(exc)) from None
            for key, value in (("width", width), ("height", height)):
                if data.get(key) not in (None, value):
                    raise ValueError(f"{key} {data[key]} disagrees with the map's {value}")
            if data.get("obstacles"):
                raise ValueError("give either map or obstacles, not both")
            data.update(width=width, height=height, obstacles=[list(c) for c in blocked])
        return data

    @model_validator(mode="after")
    def _check_grid(self, info: ValidationInfo) -> SiteSpec:
        limit = (info.context or {}).get("max_grid_side", DEFAULT_MAX_GRID_SIDE)
        errors: list[InitErrorDetails] = []
        for key in ("width", "height"):
            if getattr(self, key) > limit:
                errors.append(_error((key,), f"{key} {getattr(self, key)} is larger than the limit {limit}", getattr(self, key)))
        if not errors:
            seen: set[Cell] = set()
            for k, cell in enumerate(self.obstacles):
                if not self.in_bounds(cell):
                    errors.append(_error(("obstacles", k), f"obstacle {list(cell)} is outside the {self.width}×{self.height} grid",
                                         list(cell)))
                seen.add(cell)
                if len(errors) >= 20:
                    break
            self._blocked = frozenset(seen)
        if errors:
            raise ValidationError.from_exception_data("SiteSpec", errors)
        return self

    def in_bounds(self, cell: Cell) -> bool:
        return 0 <= cell[0] < self.width and 0 <= cell[1] < self.height

    def is_blocked(self, cell: Cell) -> bool:
        return cell in self._blocked

    def cell_problem(self, cell: Cell) -> str | None:
        """Why ``cell`` cannot hold a robot or a task, or None if it can."""
        if not self.in_bounds(cell):
            return f"cell {list(cell)} is outside the {self.width}×{self.height} grid"
        if self.is_blocked(cell):
            return f"cell {list(cell)} is an obstacle"
        return None


RobotStatus = Literal["available", "offline"]


class RobotSpec(BaseModel):
    """A robot with its Capability Profile."""

    model_config = ConfigDict(extra="forbid")

    name: Name
    type: str = Field("", max_length=200)
    start: Cell
    status: RobotStatus = "available"
    capabilities: dict[str, Any] = Field(default_factory=dict, description=_CAPABILITIES_DOC)
    description: str = Field("", max_length=20000)


TaskStatus = Literal["pending", "in_progress", "done", "cancelled"]


class TaskSpec(BaseModel):
    """A task with its Task Description. ``priority``: higher goes first when robots are short."""

    model_config = ConfigDict(extra="forbid")

    name: Name
    type: str = Field("", max_length=200)
    location: Cell
    duration: int = Field(1, ge=0, le=1_000_000, description="Time steps of work at the location.")
    priority: int = Field(0, ge=-1000, le=1000)
    depends_on: list[Name] = Field(default_factory=list)
    status: TaskStatus = "pending"
    requirements: dict[str, Any] = Field(default_factory=dict, description=_REQUIREMENTS_DOC)
    description: str = Field("", max_length=20000)

    @field_validator("depends_on")
    @classmethod
    def _distinct(cls, value: list[str]) -> list[str]:
        if len(set(value)) != len(value):
            raise ValueError("names a task twice")
        return value


def _error(loc: tuple[str | int, ...], message: str, value: Any = None) -> InitErrorDetails:
    return InitErrorDetails(
        type=PydanticCustomError("hvbta_invalid", "{message}", {"message": message}),
        loc=loc,
        input=value,
    )


def dependency_cycle(depends_on: Mapping[str, Sequence[str]]) -> list[str] | None:
    """A cycle in the dependency graph as ``[a, b, …, a]``, or None. O(V + E)."""
    WHITE, GREY, BLACK = 0, 1, 2
    color = {name: WHITE for name in depends_on}
    for root in depends_on:
        if color[root] != WHITE:
            continue
        stack: list[tuple[str, int]] = [(root, 0)]
        color[root] = GREY
        path = [root]
        while stack:
            node, k = stack[-1]
            deps = depends_on.get(node, ())
            if k < len(deps):
                stack[-1] = (node, k + 1)
                nxt = deps[k]
                if nxt not in color:
                    continue
                if color[nxt] == GREY:
                    return path[path.index(nxt):] + [nxt]
                if color[nxt] == WHITE:
                    color[nxt] = GREY
                    stack.append((nxt, 0))
                    path.append(nxt)
            else:
                color[node] = BLACK
                stack.pop()
                path.pop()
    return None


class Scenario(BaseModel):
    """The scenario document: a site, declared attributes, robots and tasks.

    Validated as a whole: names unique, cells inside the grid and off obstacles, no
    two robots on one start cell, capabilities and requirements typed against the
    vocabulary, ``depends_on`` naming existing tasks without a cycle. After
    validation :attr:`capabilities` and :attr:`requirements` hold the normalised
    profiles, index-aligned with ``robots`` and ``tasks``.
    """

    model_config = ConfigDict(extra="forbid")

    site: SiteSpec
    attributes: dict[str, AttributeSpec] = Field(default_factory=dict)
    robots: list[RobotSpec] = Field(default_factory=list)
    tasks: list[TaskSpec] = Field(default_factory=list)

    _vocabulary: Vocabulary = PrivateAttr(default_factory=Vocabulary)
    _capabilities: list[dict[str, Any]] = PrivateAttr(default_factory=list)
    _requirements: list[dict[str, Requirement]] = PrivateAttr(default_factory=list)

    @field_validator("attributes", mode="before")
    @classmethod
    def _known_kinds(cls, value: Any) -> Any:
        if isinstance(value, Mapping):
            for name, spec in value.items():
                kind = spec.get("kind") if isinstance(spec, Mapping) else None
                if kind not in ATTRIBUTE_KINDS:
                    raise PydanticCustomError(
                        "hvbta_invalid",
                        "{message}",
                        {"message": f"attribute '{name}': unknown kind {kind!r} (expected one of {', '.join(ATTRIBUTE_KINDS)})"},
                    )
        return value

    @model_validator(mode="after")
    def _check(self) -> Scenario:
        errors: list[InitErrorDetails] = []
        vocab = Vocabulary.from_declared(self.attributes)
        self._vocabulary = vocab
        errors += check_robots(self.site, vocab, self.robots)
        errors += check_tasks(self.site, vocab, self.tasks)
        if errors:
            raise ValidationError.from_exception_data("Scenario", errors[:50])
        self._capabilities = [capabilities_of(vocab, r) for r in self.robots]
        self._requirements = [requirements_of(vocab, t) for t in self.tasks]
        return self

    @property
    def vocabulary(self) -> Vocabulary:
        return self._vocabulary

    @property
    def capabilities(self) -> list[dict[str, Any]]:
        """Normalised Capability Profiles, aligned with :attr:`robots`."""
        return self._capabilities

    @property
    def requirements(self) -> list[dict[str, Requirement]]:
        """Parsed Task Descriptions, aligned with :attr:`tasks`."""
        return self._requirements

    def document(self) -> dict[str, Any]:
        """The scenario as a JSON-ready document (the export format)."""
        return self.model_dump(mode="json", exclude_defaults=False)


def capabilities_of(vocab: Vocabulary, robot: RobotSpec) -> dict[str, Any]:
    return {name: vocab.capability(name, value) for name, value in robot.capabilities.items()}


def requirements_of(vocab: Vocabulary, task: TaskSpec) -> dict[str, Requirement]:
    return {name: vocab.requirement(name, raw) for name, raw in task.requirements.items()}


def check_robots(site: SiteSpec, vocab: Vocabulary, robots: Sequence[RobotSpec], offset: int = 0) -> list[InitErrorDetails]:
    """Errors of ``robots`` on ``site`` (locations ``("robots", offset + i, …)``)."""
    errors: list[InitErrorDetails] = []
    names: dict[str, int] = {}
    starts: dict[Cell, str] = {}
    for i, robot in enumerate(robots):
        at = ("robots", offset + i)
        if robot.name in names:
            errors.append(_error(at + ("name",), f"robot name '{robot.name}' is used twice", robot.name))
        names.setdefault(robot.name, i)
        problem = site.cell_problem(robot.start)
        if problem:
            errors.append(_error(at + ("start",), f"robot '{robot.name}': start {problem}", list(robot.start)))
        elif robot.start in starts:
            errors.append(_error(at + ("start",), f"robot '{robot.name}': start {list(robot.start)} is taken by robot "
                                 f"'{starts[robot.start]}'", list(robot.start)))
        else:
            starts[robot.start] = robot.name
        for attr, value in robot.capabilities.items():
            try:
                vocab.capability(attr, value)
            except ValueError as exc:
                errors.append(_error(at + ("capabilities", attr), f"robot '{robot.name}': {attr}: {exc}", value))
    return errors


def check_tasks(site: SiteSpec, vocab: Vocabulary, tasks: Sequence[TaskSpec], offset: int = 0,
                known: Iterable[str] = ()) -> list[InitErrorDetails]:
    """Errors of ``tasks`` on ``site``; ``known`` names further tasks ``depends_on`` may use."""
    errors: list[InitErrorDetails] = []
    names: dict[str, int] = {}
    for i, task in enumerate(tasks):
        at = ("tasks", offset + i)
        if task.name in names:
            errors.append(_error(at + ("name",), f"task name '{task.name}' is used twice", task.name))
        names.setdefault(task.name, i)
        problem = site.cell_problem(task.location)
        if problem:
            errors.append(_error(at + ("location",), f"task '{task.name}': location {problem}", list(task.location)))
        for attr, raw in task.requirements.items():
            try:
                vocab.requirement(attr, raw)
            except ValueError as exc:
                errors.append(_error(at + ("requirements", attr), f"task '{task.name}': {attr}: {exc}", raw))
    all_names = set(names) | set(known)
    graph: dict[str, list[str]] = {}
    for i, task in enumerate(tasks):
        for k, dep in enumerate(task.depends_on):
            if dep == task.name:
                errors.append(_error(("tasks", offset + i, "depends_on", k), f"task '{task.name}' depends on itself", dep))
            elif dep not in all_names:
                errors.append(_error(("tasks", offset + i, "depends_on", k),
                                     f"task '{task.name}' depends on '{dep}', which is not a task of this site", dep))
        graph[task.name] = list(task.depends_on)
    cycle = dependency_cycle(graph)
    if cycle:
        first = names[cycle[0]]
        errors.append(_error(("tasks", offset + first, "depends_on"), "dependency cycle: " + " → ".join(cycle), cycle))
    return errors


def load_scenario(data: Mapping[str, Any], *, max_grid_side: int = DEFAULT_MAX_GRID_SIDE) -> Scenario:
    """Validate a scenario document (already parsed from JSON or YAML)."""
    return Scenario.model_validate(data, context={"max_grid_side": max_grid_side})


def read_scenario_file(path: str | os.PathLike[str], *, max_grid_side: int = DEFAULT_MAX_GRID_SIDE) -> Scenario:
    """Read a scenario from a ``.json``, ``.yaml`` or ``.yml`` file (a ``str`` or a path object)."""
    import json

    path = os.fspath(path)
    with open(path, encoding="utf-8") as fh:
        text = fh.read()
    if path.lower().endswith((".yaml", ".yml")):
        from app.engine import yaml12

        data = yaml12.load(text)  # YAML 1.2 core schema, as the dashboard reads it
    else:
        data = json.loads(text)
    if not isinstance(data, Mapping):
        raise ValueError(f"{path}: a scenario is a mapping with site, robots and tasks")
    from .json_policy import check

    return load_scenario(check(data), max_grid_side=max_grid_side)


def format_errors(exc: ValidationError) -> list[dict[str, str]]:
    """``[{"field": "robots[1].start", "message": …}]`` for a validation error."""
    out = []
    for err in exc.errors(include_url=False):
        out.append({"field": field_path(err["loc"]), "message": err["msg"]})
    return out


def field_path(loc: Sequence[str | int]) -> str:
    """``("robots", 1, "start")`` -> ``robots[1].start``."""
    text = ""
    for part in loc:
        if isinstance(part, int):
            text += f"[{part}]"
        else:
            text += ("." if text else "") + str(part)
    return text
