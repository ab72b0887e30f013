"""The scene of a plan: the site, its robots, tasks and paths, and where everything is at time t.

Pure (numpy and the scenario schema of :mod:`app.engine.profiles`; no viser), so it is
unit-tested without a browser; :mod:`app.viewer.draw` turns it into viser nodes, for a
browser tab of the live viewer and for the standalone replay alike.

:func:`build_scene` takes a plan's ``snapshot`` (the scenario document it was computed
from, :attr:`app.models.Plan.snapshot`) and its ``result`` (the plan result document,
:meth:`app.engine.pipeline.PlanResult.to_json`), or ``result=None`` for a site without a
plan (robots at their starts, tasks unassigned).

**World coordinates.** Cell ``[x, y]`` of a ``W × H`` site (x to the right, y down, as the
map is written) has its centre at ``((x + ½)·c, (H − y − ½)·c, 0)`` metres with ``c`` the
site's ``cell_size_m``: +x is east, +y north (row 0 is the far edge), +z up.

**Time.** Time steps ``t = 0 … horizon``, where ``horizon`` is the latest of every path's
last entry and every task's end. A path ``[[x, y, t], …]`` puts its robot on cell
``[x, y]`` from step ``t`` on, until its next entry (a step missing from a path holds the
previous cell; before its first entry a robot is on that entry's cell; after its last it
stays put). Between two steps positions interpolate linearly. A task is ``unassigned``
(no robot), ``waiting`` (t < start, or assigned but not scheduled), ``working``
(start ≤ t < end) or ``done`` (t ≥ end).

**Space-time.** With ``space_time`` a point at step ``t`` is lifted to height
``t · step_height``, ``step_height = 0.75 · max(W, H) · c / max(horizon, 1)``, so the whole
plan is a column three quarters as tall as the site is wide: waiting is a vertical stretch
of a path, and two robots never share a point of space-time.

Cost: building is O(R · horizon + |entries| + |obstacles|) time and O(R · horizon) memory
(the timeline of every robot's cell per step, int32); positions at time t are O(R).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any, Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, ValidationError

from app.engine.profiles import Scenario, field_path, load_scenario
from app.viewer.colours import OFFLINE, RGB, UNASSIGNED, mix, robot_colour

TaskState = Literal["unassigned", "waiting", "working", "done"]
TASK_STATES: tuple[TaskState, ...] = ("unassigned", "waiting", "working", "done")

# Sizes, as fractions of a cell's side.
ROBOT_RADIUS = 0.32
OBSTACLE_HEIGHT = 0.8
PAD_SIDE = 0.74
PAD_HEIGHT: dict[TaskState, float] = {"unassigned": 0.05, "waiting": 0.05, "working": 0.32, "done": 0.03}
PAD_OPACITY: dict[TaskState, float] = {"unassigned": 0.55, "waiting": 0.45, "working": 1.0, "done": 0.85}
DONE_FADE = 0.6  # a done task's colour is its robot's moved this far towards white
LABEL_LIFT = 2.3  # robot labels float this many robot radii above the ground (or the robot)
SPACE_TIME_HEIGHT = 0.75
MANY_TASK_LABELS = 40  # more tasks than this: task labels start hidden (they would cover the site)
MAX_ERRORS = 20
SNAPSHOT_GRID_LIMIT = 1 << 30  # a stored snapshot was checked against the limit when it was taken

_WHITE: RGB = (255, 255, 255)


class SceneError(ValueError):
    """A snapshot or result the viewer cannot draw. ``errors``: ``[{"field", "message"}]``.

    Fields are paths into the two documents: ``snapshot.robots[1].start``,
    ``result.paths.A[3]``, ``result.schedule[0].task``.
    """

    def __init__(self, errors: list[dict[str, str]]):
        self.errors = errors
        super().__init__("; ".join(f"{e['field']}: {e['message']}" for e in errors[:5])
                         + (f" (and {len(errors) - 5} more)" if len(errors) > 5 else ""))


# --------------------------------------------------------------------------- the result's shape


class _Loose(BaseModel):
    model_config = ConfigDict(extra="ignore")


class _ScheduleEntry(_Loose):
    task: str
    robot: str
    round: int | None = Field(None, ge=0)  # None in a continuous schedule (no rounds)
    start: int = Field(ge=0)
    end: int = Field(ge=0)
    location: tuple[int, int]


class _TaskReason(_Loose):
    task: str
    reason: str = ""


class _RobotReason(_Loose):
    robot: str
    reason: str = ""


class _Result(_Loose):
    status: str = "succeeded"
    assignment: dict[str, list[str]] = Field(default_factory=dict)
    unassigned_tasks: list[_TaskReason] = Field(default_factory=list)
    unassigned_robots: list[_RobotReason] = Field(default_factory=list)
    schedule: list[_ScheduleEntry] = Field(default_factory=list)
    paths: dict[str, list[tuple[int, int, int]]] = Field(default_factory=dict)
    suitability: dict[str, Any] | None = None
    metrics: dict[str, Any] = Field(default_factory=dict)
    error: dict[str, Any] | None = None


# --------------------------------------------------------------------------- scene parts


@dataclass(frozen=True)
class SiteView:
    name: str
    width: int
    height: int
    cell_size_m: float
    obstacles: np.ndarray  # (k, 2) int32 cells [x, y]
    description: str = ""


@dataclass(frozen=True)
class RobotView:
    index: int
    name: str
    type: str
    status: str
    start: tuple[int, int]
    colour: RGB
    tasks: tuple[str, ...]
    reason: str | None  # why it has no task, when it has none
    moves: int  # steps on which it changes cell


@dataclass(frozen=True)
class TaskView:
    index: int
    name: str
    type: str
    location: tuple[int, int]
    duration: int
    priority: int
    depends_on: tuple[str, ...]
    robot: str | None
    colour: RGB
    start: int | None
    end: int | None
    round: int | None
    reason: str | None  # why it is unassigned, when it is


@dataclass(frozen=True)
class ViewOptions:
    """What a browser tab (or a replay) shows."""

    paths: bool = True
    labels: bool = True  # robot names
    task_labels: bool = True
    obstacles: bool = True
    space_time: bool = False


def default_options(scene: PlanScene) -> ViewOptions:
    """Everything shown, except task labels on a site with more than :data:`MANY_TASK_LABELS` tasks."""
    return ViewOptions(task_labels=len(scene.tasks) <= MANY_TASK_LABELS)


@dataclass(frozen=True)
class TaskLooks:
    """How the tasks look at one time: aligned with :attr:`PlanScene.tasks`."""

    states: tuple[TaskState, ...]
    colours: np.ndarray  # (N, 3) uint8
    scales: np.ndarray  # (N, 3) float32: the pad's size in metres (x, y, height)
    opacities: np.ndarray  # (N,) float32


@dataclass(frozen=True)
class Selection:
    kind: Literal["robot", "task"]
    name: str


@dataclass
class PlanScene:
    """Everything the viewer draws for one plan (or one site without a plan)."""

    scenario: Scenario
    site: SiteView
    robots: tuple[RobotView, ...]
    tasks: tuple[TaskView, ...]
    horizon: int
    status: str | None  # the plan's status; None: no plan
    result: Mapping[str, Any] | None
    timeline: np.ndarray  # (R, horizon + 1, 2) int32: robot r's cell at step t
    last_entry: np.ndarray  # (R,) int: the step of each robot's last path entry (0 without a path)
    _task_start: np.ndarray = field(repr=False, default_factory=lambda: np.zeros(0))
    _task_end: np.ndarray = field(repr=False, default_factory=lambda: np.zeros(0))

    # ---- geometry

    @property
    def cell(self) -> float:
        return self.site.cell_size_m

    @property
    def step_height(self) -> float:
        """Height per time step in space-time mode (see the module docstring)."""
        return SPACE_TIME_HEIGHT * max(self.site.width, self.site.height) * self.cell / max(self.horizon, 1)

    @property
    def centre(self) -> np.ndarray:
        return np.array([self.site.width * self.cell / 2, self.site.height * self.cell / 2, 0.0])

    def world(self, cells: np.ndarray | Sequence[Sequence[float]], z: float | np.ndarray = 0.0) -> np.ndarray:
        """World coordinates (…, 3) of cell coordinates (…, 2) (fractional cells allowed)."""
        c = np.asarray(cells, dtype=np.float64)
        out = np.empty(c.shape[:-1] + (3,), dtype=np.float64)
        out[..., 0] = (c[..., 0] + 0.5) * self.cell
        out[..., 1] = (self.site.height - c[..., 1] - 0.5) * self.cell
        out[..., 2] = z
        return out

    def camera(self, *, space_time: bool = False) -> tuple[np.ndarray, np.ndarray]:
        """A camera ``(position, look_at)`` that shows the whole site from the south, 45° up;
        with ``space_time`` it looks at the middle of the time column and stands back to fit it."""
        span = max(self.site.width, self.site.height) * self.cell
        look_at = self.centre
        if space_time:
            column = self.step_height * max(self.horizon, 1)
            look_at = look_at + np.array([0.0, 0.0, column / 2])
            span = max(span, column) * 1.25
        return look_at + np.array([0.0, -0.6 * span, 0.6 * span]), look_at

    def cell_of(self, point: Sequence[float]) -> tuple[int, int] | None:
        """The cell under world point ``point`` (x, y), or None outside the site."""
        x = int(np.floor(point[0] / self.cell))
        y = int(np.floor(self.site.height - point[1] / self.cell))
        if 0 <= x < self.site.width and 0 <= y < self.site.height:
            return (x, y)
        return None

    def obstacle_centres(self) -> np.ndarray:
        """(k, 3) ground-level centres of the obstacle cells."""
        return self.world(self.site.obstacles.reshape(-1, 2))

    # ---- time

    def clamp(self, t: float) -> float:
        return float(min(max(t, 0.0), float(self.horizon)))

    def cells_at(self, t: float) -> np.ndarray:
        """(R, 2) fractional cells of every robot at time ``t`` (clamped to 0 … horizon)."""
        t = self.clamp(t)
        k = int(np.floor(t))
        frac = t - k
        a = self.timeline[:, k].astype(np.float64)
        if frac == 0.0 or k >= self.horizon:
            return a
        b = self.timeline[:, k + 1].astype(np.float64)
        return a + (b - a) * frac

    def robot_positions(self, t: float, *, space_time: bool = False) -> np.ndarray:
        """(R, 3) world centres of the robots' spheres at time ``t``."""
        z = ROBOT_RADIUS * self.cell + (self.clamp(t) * self.step_height if space_time else 0.0)
        return self.world(self.cells_at(t), z)

    def robot_label_positions(self, t: float, *, space_time: bool = False) -> np.ndarray:
        pos = self.robot_positions(t, space_time=space_time)
        pos[:, 2] += (LABEL_LIFT - 1) * ROBOT_RADIUS * self.cell
        return pos

    def task_states(self, t: float) -> tuple[TaskState, ...]:
        """Each task's state at time ``t`` (see the module docstring)."""
        out: list[TaskState] = []
        for task, start, end in zip(self.tasks, self._task_start, self._task_end):
            if task.robot is None:
                out.append("unassigned")
            elif task.start is None or t < start:
                out.append("waiting")
            elif t < end:
                out.append("working")
            else:
                out.append("done")
        return tuple(out)

    def task_looks(self, t: float) -> TaskLooks:
        """Colour, size and opacity of every task's pad at time ``t``."""
        states = self.task_states(t)
        n = len(self.tasks)
        colours = np.zeros((n, 3), dtype=np.uint8)
        scales = np.zeros((n, 3), dtype=np.float32)
        opacities = np.zeros(n, dtype=np.float32)
        side = PAD_SIDE * self.cell
        for j, (task, state) in enumerate(zip(self.tasks, states)):
            colours[j] = mix(task.colour, _WHITE, DONE_FADE) if state == "done" else task.colour
            scales[j] = (side, side, PAD_HEIGHT[state] * self.cell)
            opacities[j] = PAD_OPACITY[state]
        return TaskLooks(states, colours, scales, opacities)

    def task_positions(self) -> np.ndarray:
        """(N, 3) ground-level centres of the task pads."""
        if not self.tasks:
            return np.zeros((0, 3))
        return self.world(np.array([t.location for t in self.tasks]))

    def task_label_groups(self) -> list[tuple[tuple[int, int], str, tuple[int, ...]]]:
        """One label per task cell: ``(cell, text, task indices)``. Tasks stacked on one cell
        (storeys) share it: the first task's name and ``+k`` for the others (all are in the
        details), so labels never pile up on a cell."""
        cells: dict[tuple[int, int], list[int]] = {}
        for task in self.tasks:
            cells.setdefault(task.location, []).append(task.index)
        out = []
        for cell, indices in cells.items():
            first = self.tasks[indices[0]].name
            out.append((cell, first if len(indices) == 1 else f"{first} +{len(indices) - 1}", tuple(indices)))
        return out

    def task_label_positions(self) -> np.ndarray:
        """(G, 3) positions of the labels of :meth:`task_label_groups`, above the raised pads."""
        groups = self.task_label_groups()
        if not groups:
            return np.zeros((0, 3))
        return self.world(np.array([cell for cell, _, _ in groups]), (PAD_HEIGHT["working"] + 0.1) * self.cell)

    # ---- paths

    def path_segments(self, *, space_time: bool = False, only: str | None = None) -> tuple[np.ndarray, np.ndarray]:
        """Every robot's path (or robot ``only``'s) as line segments: points (N, 2, 3) and colours (N, 2, 3) uint8.

        A robot's path runs from step 0 to its last path entry. Flat, a wait is no segment
        (only moves are drawn, just above the ground); in space-time every step is one
        segment, a wait being vertical.
        """
        points: list[np.ndarray] = []
        colours: list[np.ndarray] = []
        lift = 0.04 * self.cell
        for robot in self.robots if only is None else (self.robot(only),):
            last = int(self.last_entry[robot.index])
            if last == 0:
                continue
            cells = self.timeline[robot.index, : last + 1]
            steps = np.arange(last + 1, dtype=np.float64)
            z = steps * self.step_height + lift if space_time else np.full(last + 1, lift)
            pts = self.world(cells, z)
            seg = np.stack([pts[:-1], pts[1:]], axis=1)
            if not space_time:
                moved = np.any(cells[:-1] != cells[1:], axis=1)
                seg = seg[moved]
            points.append(seg)
            colours.append(np.broadcast_to(np.array(robot.colour, dtype=np.uint8), seg.shape).copy())
        if not points:
            return np.zeros((0, 2, 3)), np.zeros((0, 2, 3), dtype=np.uint8)
        return np.concatenate(points), np.concatenate(colours)

    def work_segments(self) -> tuple[np.ndarray, np.ndarray]:
        """Space-time only: one vertical segment per scheduled task, at its cell from its start to its end."""
        rows = [(t, t.start, t.end) for t in self.tasks if t.start is not None and t.end is not None and t.end > t.start]
        if not rows:
            return np.zeros((0, 2, 3)), np.zeros((0, 2, 3), dtype=np.uint8)
        cells = np.array([t.location for t, _, _ in rows], dtype=np.float64)
        lo = self.world(cells, np.array([s for _, s, _ in rows]) * self.step_height)
        hi = self.world(cells, np.array([e for _, _, e in rows]) * self.step_height)
        colours = np.array([t.colour for t, _, _ in rows], dtype=np.uint8)
        return np.stack([lo, hi], axis=1), np.stack([colours, colours], axis=1)

    # ---- nodes and picking

    def nodes(self, options: ViewOptions | None = None) -> list[str]:
        """The names of the scene nodes shown with ``options`` (default: everything; see :mod:`app.viewer.draw`)."""
        options = options or ViewOptions()
        names = ["/site/ground"]
        if len(self.site.obstacles) and options.obstacles:
            names.append("/site/obstacles")
        if self.robots:
            names.append("/robots/bodies")
            if options.labels:
                names += [f"/robots/labels/{r.index}" for r in self.robots]
        if self.tasks:
            names.append("/tasks/pads")
            if options.task_labels:
                names += [f"/tasks/labels/{k}" for k in range(len(self.task_label_groups()))]
        if options.paths and options.space_time and self.last_entry.any():
            names.append("/paths/space_time")  # one segment per step, waits included
        if options.paths and not options.space_time and any(r.moves for r in self.robots):
            names.append("/paths/flat")  # moves only
        if options.paths and options.space_time and len(self.work_segments()[0]):
            names.append("/paths/work")
        return names

    def pick(self, origin: Sequence[float], direction: Sequence[float], t: float, *,
             space_time: bool = False) -> Selection | None:
        """What a click along the ray ``origin + s·direction`` (s > 0) selects at time ``t``.

        The nearest robot whose sphere (radius enlarged by half, to be easy to hit) the ray
        meets; otherwise the task, or failing that the robot, on the ground cell the ray
        meets (z = 0). None if nothing is there. O(R + N).
        """
        o = np.asarray(origin, dtype=np.float64)
        d = np.asarray(direction, dtype=np.float64)
        norm = np.linalg.norm(d)
        if norm == 0:
            return None
        d = d / norm
        if self.robots:
            centres = self.robot_positions(t, space_time=space_time)
            s = (centres - o) @ d
            closest = o + np.outer(s, d)
            dist = np.linalg.norm(centres - closest, axis=1)
            hit = (s > 0) & (dist <= 1.5 * ROBOT_RADIUS * self.cell)
            if hit.any():
                i = int(np.argmin(np.where(hit, s, np.inf)))
                return Selection("robot", self.robots[i].name)
        if d[2] >= 0 or o[2] <= 0:
            return None
        ground = o + d * (-o[2] / d[2])
        cell = self.cell_of(ground)
        if cell is None:
            return None
        for task in self.tasks:
            if task.location == cell:
                return Selection("task", task.name)
        cells = np.rint(self.cells_at(t)).astype(int)
        for robot in self.robots:
            if tuple(cells[robot.index]) == cell:
                return Selection("robot", robot.name)
        return None

    def robot(self, name: str) -> RobotView:
        for r in self.robots:
            if r.name == name:
                return r
        raise KeyError(f"no robot '{name}' in this scene")

    def task(self, name: str) -> TaskView:
        for t in self.tasks:
            if t.name == name:
                return t
        raise KeyError(f"no task '{name}' in this scene")


# --------------------------------------------------------------------------- building


def _err(errors: list[dict[str, str]], loc: Sequence[str | int], message: str) -> None:
    if len(errors) < MAX_ERRORS:
        errors.append({"field": field_path(loc), "message": message})


def _parse(snapshot: Any, result: Any) -> tuple[Scenario, _Result | None]:
    errors: list[dict[str, str]] = []
    scenario = None
    if not isinstance(snapshot, Mapping):
        _err(errors, ("snapshot",), f"expected the scenario document (a mapping), got {type(snapshot).__name__}")
    else:
        try:
            scenario = load_scenario(snapshot, max_grid_side=SNAPSHOT_GRID_LIMIT)
        except ValidationError as exc:
            for e in exc.errors(include_url=False):
                _err(errors, ("snapshot", *e["loc"]), e["msg"].removeprefix("Value error, "))
    parsed = None
    if result is not None:
        if not isinstance(result, Mapping):
            _err(errors, ("result",), f"expected the plan result document (a mapping), got {type(result).__name__}")
        else:
            try:
                parsed = _Result.model_validate(result)
            except ValidationError as exc:
                for e in exc.errors(include_url=False):
                    _err(errors, ("result", *e["loc"]), e["msg"].removeprefix("Value error, "))
    if errors:
        raise SceneError(errors)
    assert scenario is not None
    return scenario, parsed


def _check_result(scenario: Scenario, res: _Result) -> list[dict[str, str]]:
    """Cross-checks of a result against its snapshot: names, cells, times."""
    errors: list[dict[str, str]] = []
    site = scenario.site
    robots = {r.name for r in scenario.robots}
    tasks = {t.name: t for t in scenario.tasks}
    blocked = np.zeros((site.height, site.width), dtype=bool)
    if site.obstacles:
        obs = np.asarray(site.obstacles, dtype=np.int64)
        blocked[obs[:, 1], obs[:, 0]] = True
    for name, path in res.paths.items():
        if name not in robots:
            _err(errors, ("result", "paths", name), f"robot '{name}' is not in the snapshot")
            continue
        if not path:
            continue
        arr = np.asarray(path, dtype=np.int64)  # vectorised: a long plan has ~10⁵ entries
        x, y, t = arr[:, 0], arr[:, 1], arr[:, 2]
        inside = (x >= 0) & (x < site.width) & (y >= 0) & (y < site.height)
        bad_cell = ~inside
        bad_cell[inside] = blocked[y[inside], x[inside]]
        bad_time = t < 0
        bad_time[1:] |= t[1:] <= t[:-1]
        for k in np.flatnonzero(bad_cell | bad_time)[:MAX_ERRORS]:
            where: tuple[str | int, ...] = ("result", "paths", name, int(k))
            if t[k] < 0:
                _err(errors, where, f"time {t[k]} is negative")
            elif bad_time[k]:
                _err(errors, where, f"time {t[k]} is not after the previous entry's {t[k - 1]}")
            if bad_cell[k]:
                _err(errors, where, site.cell_problem((int(x[k]), int(y[k]))) or "not a free cell")
    for k, entry in enumerate(res.schedule):
        where = ("result", "schedule", k)
        if entry.robot not in robots:
            _err(errors, (*where, "robot"), f"robot '{entry.robot}' is not in the snapshot")
        if entry.task not in tasks:
            _err(errors, (*where, "task"), f"task '{entry.task}' is not in the snapshot")
        elif tuple(entry.location) != tuple(tasks[entry.task].location):
            _err(errors, (*where, "location"),
                 f"{list(entry.location)} is not task '{entry.task}''s location {list(tasks[entry.task].location)}")
        if entry.end < entry.start:
            _err(errors, (*where, "end"), f"end {entry.end} is before start {entry.start}")
    for name, names in res.assignment.items():
        if name not in robots:
            _err(errors, ("result", "assignment", name), f"robot '{name}' is not in the snapshot")
        for k, task in enumerate(names):
            if task not in tasks:
                _err(errors, ("result", "assignment", name, k), f"task '{task}' is not in the snapshot")
    suit = res.suitability
    if suit is not None:
        srob, stask, scores = suit.get("robots"), suit.get("tasks"), suit.get("scores")
        if not (isinstance(srob, list) and isinstance(stask, list) and isinstance(scores, list)
                and len(scores) == len(srob) and all(isinstance(row, list) and len(row) == len(stask) for row in scores)):
            _err(errors, ("result", "suitability"), "expected robots, tasks and a robots × tasks list of scores")
    return errors


def build_scene(snapshot: Mapping[str, Any], result: Mapping[str, Any] | None = None) -> PlanScene:
    """The scene of a plan: ``snapshot`` (scenario document) and ``result`` (plan result, or None).

    The snapshot is validated with :func:`app.engine.profiles.load_scenario`; the result's
    sections the viewer uses (``schedule``, ``paths``, ``assignment``, ``unassigned_*``,
    ``suitability``) are checked against it (names exist, path cells inside the grid and
    off obstacles, times increasing, schedule locations the tasks'). Raises
    :class:`SceneError` naming every field at fault (at most 20); nothing is built then.
    """
    scenario, res = _parse(snapshot, result)
    if res is not None:
        errors = _check_result(scenario, res)
        if errors:
            raise SceneError(errors)
    sc = scenario.site
    obstacles = np.array(sorted(set(sc.obstacles)), dtype=np.int32).reshape(-1, 2)
    site = SiteView(sc.name, sc.width, sc.height, float(sc.cell_size_m), obstacles, sc.description)

    assignment = res.assignment if res else {}
    schedule = {e.task: e for e in res.schedule} if res else {}
    robot_of = {task: robot for robot, names in assignment.items() for task in names}
    robot_of.update({task: e.robot for task, e in schedule.items()})
    task_reason = {u.task: u.reason for u in res.unassigned_tasks} if res else {}
    robot_reason = {u.robot: u.reason for u in res.unassigned_robots} if res else {}
    paths = res.paths if res else {}

    horizon = 0
    for steps_of in paths.values():
        if steps_of:
            horizon = max(horizon, steps_of[-1][2])
    for entry in schedule.values():
        horizon = max(horizon, entry.end)

    n = len(scenario.robots)
    timeline = np.zeros((n, horizon + 1, 2), dtype=np.int32)
    last_entry = np.zeros(n, dtype=np.int64)
    steps = np.arange(horizon + 1)
    colours: dict[str, RGB] = {}
    robots: list[RobotView] = []
    for i, spec in enumerate(scenario.robots):
        path = paths.get(spec.name)
        if path:
            arr = np.asarray(path, dtype=np.int64)
            idx = np.clip(np.searchsorted(arr[:, 2], steps, side="right") - 1, 0, None)
            timeline[i] = arr[idx, :2]
            last_entry[i] = arr[-1, 2]
        else:
            timeline[i] = spec.start
        moves = int(np.any(timeline[i, 1:] != timeline[i, :-1], axis=1).sum()) if horizon else 0
        colours[spec.name] = OFFLINE if spec.status == "offline" else robot_colour(i)
        own = tuple(assignment.get(spec.name, ()))
        robots.append(RobotView(i, spec.name, spec.type, spec.status, spec.start, colours[spec.name], own,
                                None if own else robot_reason.get(spec.name), moves))

    tasks: list[TaskView] = []
    for j, task in enumerate(scenario.tasks):
        robot = robot_of.get(task.name)
        e = schedule.get(task.name)
        reason = None
        if robot is None:
            reason = task_reason.get(task.name) or ("no plan yet" if res is None else "not assigned in this plan")
        tasks.append(TaskView(j, task.name, task.type, task.location, task.duration, task.priority,
                              tuple(task.depends_on), robot, colours[robot] if robot else UNASSIGNED,
                              e.start if e else None, e.end if e else None, e.round if e else None, reason))
    start = np.array([t.start if t.start is not None else np.inf for t in tasks], dtype=np.float64)
    end = np.array([t.end if t.end is not None else np.inf for t in tasks], dtype=np.float64)
    return PlanScene(scenario, site, tuple(robots), tuple(tasks), horizon, res.status if res else None,
                     result if res is not None else None, timeline, last_entry, start, end)
