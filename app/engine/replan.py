"""Re-planning: a previous plan, a time step and the changes → the new scenario document.

The paper's *adaptability* (section III, "Applying HVBTA to Multi-agent Construction"):
when the site changes while a plan is being carried out, HVBTA plans again from where
everything stands. :func:`replan_scenario` is that step, pure and deterministic: given
the previous plan's **snapshot** (the scenario document it was computed from), its
**result** (the plan result document of :meth:`~app.engine.pipeline.PlanResult.to_json`,
which must have succeeded), a time step ``at`` of that plan and :class:`Changes`, it
returns the scenario document of the new plan. The rules, in order:

1. **Robots** start where the old plan has them at step ``at``: the last entry
   ``[x, y, t]`` of their path with ``t ≤ at`` (a robot stays put after its last entry;
   a robot without a path stays at its start). The old paths are collision-free, so
   the new starts are distinct.
2. **Tasks**, from the old schedule (``start`` = arrival, ``end`` = ``start + duration``):
   ``end ≤ at`` → ``done``; ``start ≤ at < end`` → ``in_progress`` with ``duration``
   = ``end − at`` (what is left; it is re-assigned like the others, and the robot doing
   it stands on its cell, so it costs that robot nothing to go on); otherwise as it
   was (``pending``, or ``done``/``cancelled`` from the snapshot). Tasks the old plan
   left unassigned stay as they were.
3. **Changes**, applied in this order:

   * ``offline_robots``: those robots go ``offline`` where they stand (the pipeline
     then treats their cells as obstacles);
   * ``remove_tasks``: those tasks leave the document, and with them, transitively,
     every task not yet done that depends on one of them (listed as
     ``removed_dependants``); a task already done cannot be removed;
   * ``add_obstacles``: new blocked cells. A cell where a robot stands, or that holds
     a task still to do, is refused (remove the task first). A *done* task on the cell
     leaves the document (its dependants' edge to it goes too: a done dependency is met);
     a *cancelled* one leaves it like a removed task;
   * ``add_robots`` (their start must be free at step ``at``) and ``add_tasks`` (new
     names; ``depends_on`` may name any task still in the document, or a done one).

4. The result is validated as a whole by :func:`~app.engine.profiles.load_scenario`.

Errors are :class:`ReplanError` with ``errors = [{"field", "message"}]``, fields relative
to a re-plan request (``at``, ``changes.offline_robots[0]``, ``changes.add_tasks[1].location``).
Complexity: O(R log L + T + C) for R robots with paths of length L, T tasks, C changes
(plus the validation of the document).
"""

from __future__ import annotations

import bisect
import copy
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator

from .profiles import DEFAULT_MAX_GRID_SIDE, Cell, Name, RobotSpec, Scenario, TaskSpec, field_path, load_scenario


class Changes(BaseModel):
    """What changed on the site since the previous plan (all lists may be empty)."""

    model_config = ConfigDict(extra="forbid")

    offline_robots: list[Name] = Field(default_factory=list, description="Robots gone offline; they stay where they stand.")
    remove_tasks: list[Name] = Field(default_factory=list, description="Tasks no longer wanted (with the tasks that depend on them).")
    add_obstacles: list[Cell] = Field(default_factory=list, description="Cells blocked from now on.")
    add_robots: list[RobotSpec] = Field(default_factory=list, description="Robots that join the site.")
    add_tasks: list[TaskSpec] = Field(default_factory=list, description="New tasks.")

    @field_validator("offline_robots", "remove_tasks")
    @classmethod
    def _distinct(cls, value: list[str]) -> list[str]:
        if len(set(value)) != len(value):
            raise ValueError("names the same one twice")
        return value


class ReplanError(ValueError):
    """The re-plan cannot be made: ``errors`` is ``[{"field", "message"}]``."""

    def __init__(self, errors: list[dict[str, str]]) -> None:
        self.errors = errors
        super().__init__("; ".join(f"{e['field']}: {e['message']}" if e["field"] else e["message"] for e in errors[:5]))


@dataclass
class Replan:
    """The new scenario (validated), its document and what was taken from the old plan."""

    scenario: Scenario
    document: dict[str, Any]
    summary: dict[str, Any] = field(default_factory=dict)


def position_at(path: Sequence[Sequence[int]], at: int, start: Sequence[int]) -> Cell:
    """Where a robot with ``path`` (``[[x, y, t], …]``, t increasing) is at step ``at``.

    The last entry with ``t ≤ at``; before the first entry, or without a path, ``start``.
    O(log len(path)).
    """
    if not path:
        return (int(start[0]), int(start[1]))
    times = [int(p[2]) for p in path]
    k = bisect.bisect_right(times, at) - 1
    if k < 0:
        return (int(start[0]), int(start[1]))
    return (int(path[k][0]), int(path[k][1]))


def _fail(field_name: str, message: str) -> ReplanError:
    return ReplanError([{"field": field_name, "message": message}])


def _cascade(tasks: dict[str, dict[str, Any]], roots: set[str]) -> list[str]:
    """Tasks not done that depend, transitively, on one of ``roots`` (in document order)."""
    gone = set(roots)
    changed = True
    while changed:
        changed = False
        for name, task in tasks.items():
            if name not in gone and task["status"] != "done" and any(d in gone for d in task["depends_on"]):
                gone.add(name)
                changed = True
    return [n for n in tasks if n in gone and n not in roots]


def replan_scenario(
    snapshot: Mapping[str, Any],
    result: Mapping[str, Any],
    at: int,
    changes: Changes | None = None,
    *,
    max_grid_side: int = DEFAULT_MAX_GRID_SIDE,
) -> Replan:
    """The new scenario for a re-plan from step ``at`` of a succeeded plan (rules: module docstring)."""
    changes = Changes() if changes is None else changes
    if isinstance(at, bool) or not isinstance(at, int) or at < 0:
        raise _fail("at", f"must be a time step ≥ 0, got {at!r}")
    if result.get("status") != "succeeded":
        raise _fail("plan_id", f"the previous plan did not succeed (status {result.get('status')!r}): it has no paths to start from")
    try:
        old = load_scenario(snapshot, max_grid_side=max_grid_side)
    except ValidationError as exc:
        raise _fail("plan_id", f"the previous plan's snapshot is not a valid scenario: {exc.errors()[0]['msg']}") from None
    doc = copy.deepcopy(old.document())
    paths: Mapping[str, Any] = result.get("paths") or {}
    schedule = {s["task"]: s for s in result.get("schedule") or []}

    # 1. robots where they stand at `at`
    robots: dict[str, dict[str, Any]] = {r["name"]: r for r in doc["robots"]}
    positions: dict[str, Cell] = {}
    for name, robot in robots.items():
        cell = position_at(paths.get(name) or [], at, robot["start"])
        robot["start"] = list(cell)
        positions[name] = cell

    # 2. tasks by the old schedule
    tasks: dict[str, dict[str, Any]] = {t["name"]: t for t in doc["tasks"]}
    done_now: list[str] = []
    in_progress: list[dict[str, Any]] = []
    for name, task in tasks.items():
        slot = schedule.get(name)
        if slot is None or task["status"] in ("done", "cancelled"):
            continue
        if int(slot["end"]) <= at:
            task["status"] = "done"
            done_now.append(name)
        elif int(slot["start"]) <= at:
            task["status"] = "in_progress"
            task["duration"] = int(slot["end"]) - at
            in_progress.append({"task": name, "robot": slot["robot"], "remaining": task["duration"]})

    # 3a. robots gone offline
    for k, name in enumerate(changes.offline_robots):
        if name not in robots:
            raise _fail(f"changes.offline_robots[{k}]", f"no robot '{name}' in the previous plan")
        robots[name]["status"] = "offline"

    # 3b. removed tasks (checked here, applied with the obstacles)
    for k, name in enumerate(changes.remove_tasks):
        if name not in tasks:
            raise _fail(f"changes.remove_tasks[{k}]", f"no task '{name}' in the previous plan")
        if tasks[name]["status"] == "done":
            raise _fail(f"changes.remove_tasks[{k}]", f"task '{name}' is already done at step {at}")

    # 3c. obstacles
    site = doc["site"]
    width, height = site["width"], site["height"]
    blocked = {tuple(c) for c in site["obstacles"]}
    robot_at = {cell: name for name, cell in positions.items()}
    new_cells: dict[Cell, int] = {}
    for k, cell in enumerate(changes.add_obstacles):
        where = f"changes.add_obstacles[{k}]"
        if not (0 <= cell[0] < width and 0 <= cell[1] < height):
            raise _fail(where, f"cell {list(cell)} is outside the {width}×{height} grid")
        if cell in robot_at:
            raise _fail(where, f"cell {list(cell)} is where robot '{robot_at[cell]}' stands at step {at}")
        if cell not in blocked:
            new_cells.setdefault(cell, k)
    under = [n for n, t in tasks.items() if tuple(t["location"]) in new_cells]
    dropped_cancelled = [n for n in under if tasks[n]["status"] == "cancelled" and n not in changes.remove_tasks]
    roots = set(changes.remove_tasks) | set(dropped_cancelled)
    removed_dependants = _cascade(tasks, roots)
    dropped_done = []
    for name in under:
        if name in roots or name in removed_dependants:
            continue
        if tasks[name]["status"] != "done":
            cell = tuple(tasks[name]["location"])
            raise _fail(f"changes.add_obstacles[{new_cells[cell]}]",
                        f"cell {list(cell)} holds task '{name}' ({tasks[name]['status']}): remove it with "
                        "changes.remove_tasks first")
        dropped_done.append(name)
    gone = roots | set(removed_dependants) | set(dropped_done)
    site["obstacles"] = [*site["obstacles"], *[list(c) for c in new_cells]]
    kept = [t for t in doc["tasks"] if t["name"] not in gone]
    for task in kept:
        task["depends_on"] = [d for d in task["depends_on"] if d not in gone]

    # 3d. newcomers
    n_robots, n_tasks = len(doc["robots"]), len(kept)
    clash = [k for k, t in enumerate(changes.add_tasks) if t.name in tasks]
    if clash:
        k = clash[0]
        raise _fail(f"changes.add_tasks[{k}].name", f"task name '{changes.add_tasks[k].name}' is already a task of the previous plan")
    doc["robots"] = [*doc["robots"], *[r.model_dump(mode="json") for r in changes.add_robots]]
    added = [t.model_dump(mode="json") for t in changes.add_tasks]
    for task in added:  # a done task that left the document is met for newcomers too
        task["depends_on"] = [d for d in task["depends_on"] if d not in dropped_done]
    doc["tasks"] = [*kept, *added]

    # 4. the whole document
    try:
        scenario = load_scenario(doc, max_grid_side=max_grid_side)
    except ValidationError as exc:
        raise ReplanError([_locate(err, n_robots, n_tasks) for err in exc.errors(include_url=False)]) from None
    summary = {
        "at": at,
        "positions": {name: list(cell) for name, cell in positions.items()},
        "done": [t["name"] for t in doc["tasks"] if t["status"] == "done"],
        "done_by_step": done_now,
        "in_progress": in_progress,
        "offline_robots": list(changes.offline_robots),
        "removed_tasks": list(changes.remove_tasks),
        "removed_dependants": removed_dependants,
        "dropped_done_tasks": dropped_done,
        "dropped_cancelled_tasks": dropped_cancelled,
        "added_obstacles": [list(c) for c in new_cells],
        "added_robots": [r.name for r in changes.add_robots],
        "added_tasks": [t.name for t in changes.add_tasks],
    }
    return Replan(scenario=scenario, document=scenario.document(), summary=summary)


def _locate(err: Mapping[str, Any], n_robots: int, n_tasks: int) -> dict[str, str]:
    """An error of the combined document, located in the request (newcomers) or plainly."""
    loc = tuple(err.get("loc", ()))
    message = str(err.get("msg", "invalid")).removeprefix("Value error, ")
    if len(loc) >= 2 and loc[0] == "robots" and isinstance(loc[1], int) and loc[1] >= n_robots:
        return {"field": field_path(("changes", "add_robots", loc[1] - n_robots, *loc[2:])), "message": message}
    if len(loc) >= 2 and loc[0] == "tasks" and isinstance(loc[1], int) and loc[1] >= n_tasks:
        return {"field": field_path(("changes", "add_tasks", loc[1] - n_tasks, *loc[2:])), "message": message}
    return {"field": "changes", "message": message}


__all__ = ["Changes", "Replan", "ReplanError", "position_at", "replan_scenario"]
