"""Sites, robots and tasks between the database and the scenario schema.

Every check is :mod:`app.engine.profiles`' own (``load_scenario``, ``check_robots``,
``check_tasks``); this module only decides what to check a change against and
where the errors point:

* a new robot or task is checked together with the site's existing ones, listed
  first, so an error about a duplicate name or a taken cell falls on the newcomer;
  only errors on the newcomers are reported, located relative to the request body
  (``start`` for one robot, ``robots[3].start`` for a bulk body);
* a changed site is checked with all its robots and tasks; errors in those are a
  conflict (409), located as in the site's export (``robots[2].start``).

Obstacles are stored as a bitmap (:mod:`app.engine.obstacle_grid`) and checked
against it (:class:`GridSite`), so a site with a million blocked cells is as quick
to change, read and export as a small one. Writes to one site are serialised
(:func:`lock_site`).

Robots and tasks are stored as given (units as written), so an export gives the
imported document back. :func:`site_scenario` is how the worker and the viewer read
a site: the validated :class:`~app.engine.profiles.Scenario`.
"""

from __future__ import annotations

import zlib
from collections.abc import Iterable, Mapping, Sequence
from typing import Any

import numpy as np
from pydantic import BaseModel, PrivateAttr, TypeAdapter, ValidationError
from sqlalchemy import delete
from sqlmodel import Session, col, select

from app.db import row_id
from app.engine import obstacle_grid
from app.engine.mapf.formats import FormatError
from app.engine.profiles import (
    AttributeSpec,
    RobotSpec,
    Scenario,
    SiteSpec,
    TaskSpec,
    Vocabulary,
    check_robots,
    check_tasks,
    field_path,
    load_scenario,
)
from app.models import Robot, Site, Task, utcnow

SITE_FIELDS = tuple(SiteSpec.model_fields)
SCALAR_FIELDS = tuple(name for name in SITE_FIELDS if name != "obstacles")
UNLIMITED = 1 << 30
DENSE_EXPORT = 8
"""An export gives the obstacles as `map` text when more than one cell in this many is blocked
(the text is then shorter than the list of cells), else as cells."""


class Invalid(ValueError):
    """A rejected change: ``errors`` is ``[{"field", "message"}]``; ``status`` 422 or 409."""

    def __init__(self, errors: list[dict[str, str]], *, status: int = 422, detail: str = "") -> None:
        self.errors = errors
        self.status = status
        self.detail = detail or "; ".join(f"{e['field']}: {e['message']}" if e["field"] else e["message"] for e in errors[:5])
        super().__init__(self.detail)


def _rebase(errors: Iterable[Mapping[str, Any]], strip: Sequence[str | int], prefix: Sequence[str | int] = ()) -> list[dict[str, str]]:
    """Format ``errors`` (pydantic dicts with ``loc``) with the prefix ``strip`` removed (and ``prefix`` put before)."""
    out = []
    for err in errors:
        loc = tuple(err["loc"])
        if loc[: len(strip)] == tuple(strip):
            loc = loc[len(strip):]
        out.append({"field": field_path((*prefix, *loc)), "message": clean_message(err["msg"])})
    return out


def clean_message(message: str) -> str:
    """pydantic's message without its ``Value error, `` prefix."""
    return message.removeprefix("Value error, ")


def _details(details: list[Any]) -> Sequence[Mapping[str, Any]]:
    return ValidationError.from_exception_data("check", details).errors(include_url=False) if details else []


# --------------------------------------------------------------------------- the grid


class GridSite(SiteSpec):
    """A stored site: the engine's SiteSpec whose obstacles are answered from its bitmap (never a list
    of a million cells); :func:`~app.engine.profiles.check_robots` and ``check_tasks`` take it as it is."""

    _grid: np.ndarray = PrivateAttr()

    @classmethod
    def of(cls, spec: SiteSpec, grid: np.ndarray) -> GridSite:
        site = cls.model_construct(**{k: getattr(spec, k) for k in SCALAR_FIELDS}, obstacles=[])
        site._grid = grid
        return site

    def is_blocked(self, cell: tuple[int, int]) -> bool:
        return bool(self._grid[cell[1], cell[0]])


def site_grid(site: Site) -> np.ndarray:
    """The stored site's obstacles as a grid."""
    if not site.obstacle_bitmap:
        return obstacle_grid.empty(site.width, site.height)
    return obstacle_grid.from_bytes(site.width, site.height, zlib.decompress(site.obstacle_bitmap))


def _store_grid(site: Site, grid: np.ndarray) -> None:
    site.obstacle_bitmap = zlib.compress(obstacle_grid.to_bytes(grid), 6)
    site.obstacle_count = int(grid.sum())


def site_spec(site: Site) -> GridSite:
    spec = SiteSpec.model_validate({k: getattr(site, k) for k in SCALAR_FIELDS}, context={"max_grid_side": UNLIMITED})
    return GridSite.of(spec, site_grid(site))


_ATTRIBUTES = TypeAdapter(dict[str, AttributeSpec])


def vocabulary(site: Site) -> Vocabulary:
    """The defaults overlaid with the site's declared attributes."""
    return Vocabulary.from_declared(_ATTRIBUTES.validate_python(site.attributes or {}))


def read_site(data: Mapping[str, Any], attributes: Mapping[str, Any] | None, *, max_grid_side: int,
              prefix: Sequence[str | int] = ()) -> tuple[Scenario, np.ndarray]:
    """A site body (``obstacles``, ``obstacle_bitmap`` or ``map``; the other fields of SiteSpec) with the
    site's declared attributes, validated by the engine: the scenario of the bare site and its grid.

    Cells are checked by SiteSpec itself; a bitmap has exactly the grid's size; map text is read
    like the engine reads it. Errors name the body's fields (after ``prefix``)."""
    data = {k: v for k, v in data.items() if v is not None}
    text, bitmap, cells = data.pop("map", None), data.pop("obstacle_bitmap", None), data.get("obstacles") or []
    given = [name for name, value in (("obstacles", cells), ("obstacle_bitmap", bitmap), ("map", text)) if value]
    if len(given) > 1:
        raise Invalid([{"field": field_path((*prefix, given[1])),
                        "message": f"give one of obstacles, obstacle_bitmap and map, not {' and '.join(given)}"}])
    grid = None
    if text is not None:
        try:
            width, height, grid = obstacle_grid.from_map_text(text)
        except FormatError as exc:
            raise Invalid([{"field": field_path((*prefix, "map")), "message": str(exc)}]) from None
        for key, value in (("width", width), ("height", height)):
            if data.get(key, value) != value:
                raise Invalid([{"field": field_path((*prefix, key)), "message": f"{key} {data[key]} disagrees with the map's {value}"}])
        data.update(width=width, height=height)
    for key in ("width", "height"):
        if key not in data:
            raise Invalid([{"field": field_path((*prefix, key)), "message": f"{key} is required (or give map)"}])
    site = {**data, "obstacles": cells}
    try:
        scenario = load_scenario({"site": site, "attributes": attributes or {}}, max_grid_side=max_grid_side)
    except ValidationError as exc:
        errors = exc.errors(include_url=False)
        raise Invalid(_rebase([e for e in errors if e["loc"][:1] == ("site",)], ("site",), prefix)
                      + _rebase([e for e in errors if e["loc"][:1] != ("site",)], (), prefix[:-1])) from None
    width, height = scenario.site.width, scenario.site.height
    if bitmap is not None:
        try:
            grid = obstacle_grid.from_base64(width, height, bitmap)
        except obstacle_grid.GridError as exc:
            raise Invalid([{"field": field_path((*prefix, "obstacle_bitmap")), "message": str(exc)}]) from None
    elif grid is None:
        grid = obstacle_grid.from_cells(width, height, scenario.site.obstacles)
    return scenario, grid


# --------------------------------------------------------------------------- rows -> specs


def robot_spec(row: Robot, *, trusted: bool = False) -> RobotSpec:
    data: dict[str, Any] = {"name": row.name, "type": row.type, "start": tuple(row.start), "status": row.status,
            "capabilities": row.capabilities, "description": row.description}
    return RobotSpec.model_construct(**data) if trusted else RobotSpec.model_validate(data)


def task_spec(row: Task, *, trusted: bool = False) -> TaskSpec:
    data: dict[str, Any] = {"name": row.name, "type": row.type, "location": tuple(row.location), "duration": row.duration,
            "priority": row.priority, "depends_on": list(row.depends_on), "status": row.status,
            "requirements": row.requirements, "description": row.description}
    return TaskSpec.model_construct(**data) if trusted else TaskSpec.model_validate(data)


def robots_of(session: Session, site_id: int, *, exclude: int | None = None) -> list[Robot]:
    stmt = select(Robot).where(col(Robot.site_id) == site_id).order_by(col(Robot.id))
    return [r for r in session.exec(stmt) if r.id != exclude]


def tasks_of(session: Session, site_id: int, *, exclude: int | None = None) -> list[Task]:
    stmt = select(Task).where(col(Task.site_id) == site_id).order_by(col(Task.id))
    return [t for t in session.exec(stmt) if t.id != exclude]


def _site_document(site: Site, *, compact: bool) -> dict[str, Any]:
    grid = site_grid(site)
    fields: dict[str, Any] = {k: getattr(site, k) for k in SITE_FIELDS if k != "obstacles"}
    if compact and site.obstacle_count * DENSE_EXPORT > site.width * site.height:
        obstacles: dict[str, Any] = {"map": obstacle_grid.to_map_text(grid)}
    else:
        obstacles = {"obstacles": obstacle_grid.cells(grid)}
    return {k: fields[k] for k in ("name", "width", "height")} | obstacles | {
        k: fields[k] for k in SCALAR_FIELDS if k not in ("name", "width", "height")}


def document(site: Site, robots: Sequence[Robot], tasks: Sequence[Task]) -> dict[str, Any]:
    """The scenario document of a site, as stored (obstacles as cells), for the engine's loader."""
    return _document(site, robots, tasks, compact=False)


def _document(site: Site, robots: Sequence[Robot], tasks: Sequence[Task], *, compact: bool) -> dict[str, Any]:
    return {
        "site": _site_document(site, compact=compact),
        "attributes": site.attributes,
        "robots": [robot_spec(r, trusted=True).model_dump(mode="json") for r in robots],
        "tasks": [task_spec(t, trusted=True).model_dump(mode="json") for t in tasks],
    }


def site_scenario(session: Session, site: Site) -> Scenario:
    """The site with its robots and tasks as a validated Scenario (for the worker and viewer)."""
    doc = document(site, robots_of(session, row_id(site)), tasks_of(session, row_id(site)))
    return load_scenario(doc, max_grid_side=UNLIMITED)


def export_document(session: Session, site: Site) -> dict[str, Any]:
    """``GET /v1/sites/{id}/export``: the site as a scenario document, the input of an import.

    Every row was validated when it was written (writes to a site are serialised, so the
    site's rules held when each committed), so the export is made from the rows as they
    are, without validating a large site again; the obstacles of a dense site are `map` text.
    """
    return _document(site, robots_of(session, row_id(site)), tasks_of(session, row_id(site)), compact=True)


def site_public(site: Site, *, cells: bool) -> dict[str, Any]:
    """The answer about one site: its fields with the obstacles as a bitmap, or as cells."""
    out = {k: getattr(site, k) for k in ("id", "name", "width", "height", "obstacle_count", "cell_size_m", "step_s",
                                         "description", "attributes", "owner_id", "revision", "created_at", "updated_at")}
    grid = site_grid(site)
    return out | ({"obstacles": obstacle_grid.cells(grid)} if cells else {"obstacle_bitmap": obstacle_grid.to_base64(grid)})


# --------------------------------------------------------------------------- sites


def lock_site(session: Session, site_id: int) -> Site | None:
    """Site ``site_id``, locked until the session's transaction ends: writes to one site are
    serialised, so each checks the site's rules against what the previous one committed.

    PostgreSQL: ``SELECT … FOR UPDATE`` of the site's row. SQLite: the database's write lock,
    taken before anything is read (``BEGIN IMMEDIATE``; SQLite has one writer at a time anyway).
    """
    conn = session.connection()
    if conn.dialect.name == "sqlite" and not conn.connection.dbapi_connection.in_transaction:  # type: ignore[union-attr]
        conn.exec_driver_sql("BEGIN IMMEDIATE")
    return session.get(Site, site_id, with_for_update=True, populate_existing=True)


def _set_site(site: Site, scenario: Scenario, grid: np.ndarray) -> None:
    spec = scenario.site
    for key in SCALAR_FIELDS:
        setattr(site, key, getattr(spec, key))
    site.attributes = {k: v.model_dump(mode="json") for k, v in scenario.attributes.items()}
    _store_grid(site, grid)


def new_site(body: BaseModel, *, owner_id: int | None, max_grid_side: int) -> Site:
    """A Site row from a ``SiteCreate`` body (obstacles, a bitmap or MovingAI ``map``; attributes)."""
    data = body.model_dump(exclude_unset=True)
    attributes = data.pop("attributes", {}) or {}
    scenario, grid = read_site(data, attributes, max_grid_side=max_grid_side)
    site = Site(owner_id=owner_id, name="", width=1, height=1)
    _set_site(site, scenario, grid)
    return site


def _fit(site: GridSite, vocab: Vocabulary, robots: Sequence[RobotSpec], tasks: Sequence[TaskSpec]) -> Sequence[Mapping[str, Any]]:
    """The errors of robots and tasks on ``site`` (as :class:`~app.engine.profiles.Scenario` checks them)."""
    return _details(check_robots(site, vocab, robots) + check_tasks(site, vocab, tasks))


def update_site(session: Session, site: Site, body: BaseModel, *, max_grid_side: int) -> Site:
    """Apply a ``SiteUpdate``; the site's robots and tasks must still fit (else 409)."""
    changes = {k: v for k, v in body.model_dump(exclude_unset=True).items() if v is not None}
    if not changes:
        return site
    attributes = changes.pop("attributes", None)
    data = {k: getattr(site, k) for k in SCALAR_FIELDS} | changes
    regrid = {"obstacles", "obstacle_bitmap", "map"} & set(changes)
    if not regrid:
        if "width" in changes or "height" in changes:  # the obstacles must fit the new size
            data["obstacles"] = obstacle_grid.cells(site_grid(site))
        else:
            data["obstacle_bitmap"] = obstacle_grid.to_base64(site_grid(site))
    elif "map" in changes:  # the map gives the size, unless the change names it too
        data = {k: v for k, v in data.items() if k not in ("width", "height") or k in changes}
    scenario, grid = read_site(data, site.attributes if attributes is None else attributes, max_grid_side=max_grid_side)
    robots, tasks = robots_of(session, row_id(site)), tasks_of(session, row_id(site))
    errors = _fit(GridSite.of(scenario.site, grid), scenario.vocabulary,
                  [robot_spec(r, trusted=True) for r in robots], [task_spec(t, trusted=True) for t in tasks])
    if errors:
        raise Invalid(_rebase(errors, ()), status=409,
                      detail="the change does not fit the site's robots and tasks (fields as in the site's export)")
    _set_site(site, scenario, grid)
    touch(site)
    session.add(site)
    return site


def import_scenario(session: Session, data: Mapping[str, Any], *, owner_id: int | None, max_grid_side: int) -> Site:
    """Create a site with its robots and tasks from a scenario document, in the session's transaction."""
    scenario, grid = read_site(dict(data["site"]), data.get("attributes"), max_grid_side=max_grid_side, prefix=("site",))
    robots = [RobotSpec.model_validate(r) for r in data.get("robots", [])]
    tasks = [TaskSpec.model_validate(t) for t in data.get("tasks", [])]
    errors = _fit(GridSite.of(scenario.site, grid), scenario.vocabulary, robots, tasks)
    if errors:
        raise Invalid(_rebase(errors, ()))
    site = Site(owner_id=owner_id, name="", width=1, height=1)
    _set_site(site, scenario, grid)
    session.add(site)
    session.flush()
    session.add_all([robot_row(site, spec) for spec in robots])
    session.add_all([task_row(site, spec) for spec in tasks])
    return site


def touch(site: Site) -> None:
    """Record a change of the site, its robots or its tasks, in the same transaction.

    Every write of a robot or a task goes through this module and calls it; list pages are
    cached by the revision. The increment is done by the database (``revision = revision + 1``),
    so two concurrent changes never end at the same revision.
    """
    site.revision = Site.revision + 1
    site.updated_at = utcnow()


def delete_site(session: Session, site: Site) -> None:
    session.exec(delete(Task).where(col(Task.site_id) == row_id(site)))
    session.exec(delete(Robot).where(col(Robot.site_id) == row_id(site)))
    session.delete(site)


# --------------------------------------------------------------------------- robots


def robot_values(spec: RobotSpec) -> dict[str, Any]:
    """The stored columns of a robot (its profile as given)."""
    return {"name": spec.name, "type": spec.type, "start": list(spec.start), "status": spec.status,
            "capabilities": spec.capabilities, "description": spec.description}


def robot_row(site: Site, spec: RobotSpec) -> Robot:
    return Robot(site_id=row_id(site), **robot_values(spec))


def _check_new_robots(session: Session, site: Site, new: Sequence[RobotSpec], *, exclude: int | None = None) -> list[Mapping[str, Any]]:
    existing = [robot_spec(r, trusted=True) for r in robots_of(session, row_id(site), exclude=exclude)]
    errors = _details(check_robots(site_spec(site), vocabulary(site), existing + list(new), offset=-len(existing)))
    return [e for e in errors if e["loc"][1] >= 0]


def add_robots(session: Session, site: Site, specs: Sequence[RobotSpec], *, bulk: bool) -> list[Robot]:
    """Add robots to ``site``; raises :class:`Invalid` (fields relative to the body) and writes nothing."""
    errors = _check_new_robots(session, site, specs)
    if errors:
        raise Invalid(_rebase(errors, () if bulk else ("robots", 0)))
    rows = [robot_row(site, spec) for spec in specs]
    session.add_all(rows)
    touch(site)
    session.add(site)
    return rows


def update_robot(session: Session, site: Site, robot: Robot, body: BaseModel) -> Robot:
    changes = body.model_dump(exclude_unset=True)
    merged = robot_spec(robot).model_dump() | {k: v for k, v in changes.items() if v is not None}
    try:
        spec = RobotSpec.model_validate(merged)
    except ValidationError as exc:
        raise Invalid(_rebase(exc.errors(include_url=False), ())) from None
    errors = _check_new_robots(session, site, [spec], exclude=robot.id)
    if errors:
        raise Invalid(_rebase(errors, ("robots", 0)))
    values = robot_values(spec)
    if all(getattr(robot, k) == v for k, v in values.items()):
        return robot  # nothing changes: no new revision (it would empty caches and alarm open pages)
    for key, value in values.items():
        setattr(robot, key, value)
    robot.updated_at = utcnow()
    touch(site)
    session.add_all([robot, site])
    return robot


def delete_robot(session: Session, site: Site, robot: Robot) -> None:
    session.delete(robot)
    touch(site)
    session.add(site)


# --------------------------------------------------------------------------- tasks


def task_values(spec: TaskSpec) -> dict[str, Any]:
    """The stored columns of a task (its description as given)."""
    return {"name": spec.name, "type": spec.type, "location": list(spec.location), "duration": spec.duration,
            "priority": spec.priority, "depends_on": list(spec.depends_on), "status": spec.status,
            "requirements": spec.requirements, "description": spec.description}


def task_row(site: Site, spec: TaskSpec) -> Task:
    return Task(site_id=row_id(site), **task_values(spec))


def _is_cycle(err: Mapping[str, Any]) -> bool:
    loc = tuple(err["loc"])
    return len(loc) == 3 and loc[0] == "tasks" and loc[2] == "depends_on"


def _check_new_tasks(session: Session, site: Site, new: Sequence[TaskSpec], *, exclude: int | None = None) -> list[Mapping[str, Any]]:
    existing = [task_spec(t, trusted=True).model_copy(update={"requirements": {}})
                for t in tasks_of(session, row_id(site), exclude=exclude)]
    errors = _details(check_tasks(site_spec(site), vocabulary(site), existing + list(new), offset=-len(existing)))
    return [e for e in errors if e["loc"][1] >= 0 or _is_cycle(e)]


def _single(errors: list[Mapping[str, Any]]) -> list[dict[str, str]]:
    out = []
    for err in errors:
        if _is_cycle(err):
            out.append({"field": "depends_on", "message": err["msg"]})
        else:
            out += _rebase([err], ("tasks", 0))
    return out


def add_tasks(session: Session, site: Site, specs: Sequence[TaskSpec], *, bulk: bool) -> list[Task]:
    """Add tasks to ``site``; raises :class:`Invalid` (fields relative to the body) and writes nothing."""
    errors = _check_new_tasks(session, site, specs)
    if errors:
        raise Invalid(_rebase(errors, ()) if bulk else _single(errors))
    rows = [task_row(site, spec) for spec in specs]
    session.add_all(rows)
    touch(site)
    session.add(site)
    return rows


def update_task(session: Session, site: Site, task: Task, body: BaseModel) -> Task:
    """Apply a ``TaskUpdate``. Renaming a task renames it in the ``depends_on`` of the others."""
    changes = body.model_dump(exclude_unset=True)
    merged = task_spec(task).model_dump() | {k: v for k, v in changes.items() if v is not None}
    try:
        spec = TaskSpec.model_validate(merged)
    except ValidationError as exc:
        raise Invalid(_rebase(exc.errors(include_url=False), ())) from None
    errors = _check_new_tasks(session, site, [spec], exclude=task.id)
    if errors:
        raise Invalid(_single(errors))
    old_name = task.name
    values = task_values(spec)
    if all(getattr(task, k) == v for k, v in values.items()):
        return task  # nothing changes: no new revision
    for key, value in values.items():
        setattr(task, key, value)
    task.updated_at = utcnow()
    if spec.name != old_name:
        for other in tasks_of(session, row_id(site), exclude=task.id):
            if old_name in other.depends_on:
                other.depends_on = [spec.name if d == old_name else d for d in other.depends_on]
                other.updated_at = utcnow()
                session.add(other)
    touch(site)
    session.add_all([task, site])
    return task


def dependents(session: Session, site: Site, name: str) -> list[Task]:
    """Tasks of ``site`` that depend on task ``name``, directly or through others (BFS order)."""
    tasks = tasks_of(session, row_id(site))
    found: list[Task] = []
    frontier, seen = [name], {name}
    while frontier:
        current = frontier.pop(0)
        for t in tasks:
            if current in t.depends_on and t.name not in seen:
                seen.add(t.name)
                found.append(t)
                frontier.append(t.name)
    return found


def delete_task(session: Session, site: Site, task: Task, *, cascade: bool) -> list[str]:
    """Delete ``task``; with ``cascade`` also the tasks depending on it. Returns the deleted names.

    Without ``cascade`` a task others depend on is refused (409, naming them).
    """
    deps = dependents(session, site, task.name)
    if deps and not cascade:
        names = ", ".join(f"'{t.name}'" for t in deps)
        raise Invalid(
            [{"field": "cascade", "message": f"task '{task.name}' is depended on by {names}; delete with cascade=true to delete them too"}],
            status=409,
        )
    for row in [task, *deps]:
        session.delete(row)
    touch(site)
    session.add(site)
    return [task.name] + [t.name for t in deps]
