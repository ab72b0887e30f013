"""Sites, robots and tasks between the database and the scenario schema.

Every check is :mod:`app.engine.profiles`' own (``load_scenario``, ``check_robots``,
``check_tasks``); this module only decides what to check a change against and
where the errors point:

* a new robot or task is checked together with the site's existing ones, listed
  first, so an error about a duplicate name or a taken cell falls on the newcomer;
  only errors on the newcomers are reported, located relative to the request body
  (``start`` for one robot, ``robots[3].start`` for a bulk body);
* a changed site is checked as a whole scenario; errors in its existing robots or
  tasks are a conflict (409), located as in the site's export (``robots[2].start``).

Robots and tasks are stored as given (units as written), so an export gives the
imported document back. :func:`site_scenario` is how the worker and the viewer read
a site: the validated :class:`~app.engine.profiles.Scenario`.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
from typing import Any

from pydantic import BaseModel, TypeAdapter, ValidationError
from sqlalchemy import delete
from sqlalchemy.orm import object_session
from sqlmodel import Session, select

from app.db import mark_touched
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
UNLIMITED = 1 << 30


class Invalid(ValueError):
    """A rejected change: ``errors`` is ``[{"field", "message"}]``; ``status`` 422 or 409."""

    def __init__(self, errors: list[dict[str, str]], *, status: int = 422, detail: str = "") -> None:
        self.errors = errors
        self.status = status
        self.detail = detail or "; ".join(f"{e['field']}: {e['message']}" if e["field"] else e["message"] for e in errors[:5])
        super().__init__(self.detail)


def _rebase(errors: Iterable[dict[str, Any]], strip: Sequence[str | int]) -> list[dict[str, str]]:
    """Format ``errors`` (pydantic dicts with ``loc``) with the prefix ``strip`` removed."""
    out = []
    for err in errors:
        loc = tuple(err["loc"])
        if loc[: len(strip)] == tuple(strip):
            loc = loc[len(strip):]
        out.append({"field": field_path(loc), "message": clean_message(err["msg"])})
    return out


def clean_message(message: str) -> str:
    """pydantic's message without its ``Value error, `` prefix."""
    return message.removeprefix("Value error, ")


# --------------------------------------------------------------------------- rows -> specs


def site_spec(site: Site) -> SiteSpec:
    return SiteSpec.model_validate(
        {k: getattr(site, k) for k in SITE_FIELDS}, context={"max_grid_side": UNLIMITED}
    )


_ATTRIBUTES = TypeAdapter(dict[str, AttributeSpec])


def vocabulary(site: Site) -> Vocabulary:
    """The defaults overlaid with the site's declared attributes."""
    return Vocabulary.from_declared(_ATTRIBUTES.validate_python(site.attributes or {}))


def robot_spec(row: Robot, *, trusted: bool = False) -> RobotSpec:
    data = {"name": row.name, "type": row.type, "start": tuple(row.start), "status": row.status,
            "capabilities": row.capabilities, "description": row.description}
    return RobotSpec.model_construct(**data) if trusted else RobotSpec.model_validate(data)


def task_spec(row: Task, *, trusted: bool = False) -> TaskSpec:
    data = {"name": row.name, "type": row.type, "location": tuple(row.location), "duration": row.duration,
            "priority": row.priority, "depends_on": list(row.depends_on), "status": row.status,
            "requirements": row.requirements, "description": row.description}
    return TaskSpec.model_construct(**data) if trusted else TaskSpec.model_validate(data)


def robots_of(session: Session, site_id: int, *, exclude: int | None = None) -> list[Robot]:
    stmt = select(Robot).where(Robot.site_id == site_id).order_by(Robot.id)  # type: ignore[arg-type]
    return [r for r in session.exec(stmt) if r.id != exclude]


def tasks_of(session: Session, site_id: int, *, exclude: int | None = None) -> list[Task]:
    stmt = select(Task).where(Task.site_id == site_id).order_by(Task.id)  # type: ignore[arg-type]
    return [t for t in session.exec(stmt) if t.id != exclude]


def document(site: Site, robots: Sequence[Robot], tasks: Sequence[Task]) -> dict[str, Any]:
    """The scenario document of a site, as stored (not yet validated)."""
    return {
        "site": {k: getattr(site, k) for k in SITE_FIELDS},
        "attributes": site.attributes,
        "robots": [robot_spec(r, trusted=True).model_dump(mode="json") for r in robots],
        "tasks": [task_spec(t, trusted=True).model_dump(mode="json") for t in tasks],
    }


def site_scenario(session: Session, site: Site) -> Scenario:
    """The site with its robots and tasks as a validated Scenario (for the worker and viewer)."""
    doc = document(site, robots_of(session, site.id), tasks_of(session, site.id))  # type: ignore[arg-type]
    return load_scenario(doc, max_grid_side=UNLIMITED)


def export_document(session: Session, site: Site) -> dict[str, Any]:
    """``GET /v1/sites/{id}/export``: the normalised scenario document of the site."""
    return site_scenario(session, site).document()


# --------------------------------------------------------------------------- sites


def _site_fields(scenario: Scenario) -> dict[str, Any]:
    spec = scenario.site
    return {
        "name": spec.name, "width": spec.width, "height": spec.height,
        "obstacles": [list(c) for c in spec.obstacles], "cell_size_m": spec.cell_size_m,
        "step_s": spec.step_s, "description": spec.description,
        "attributes": {k: v.model_dump(mode="json") for k, v in scenario.attributes.items()},
    }


def new_site(body: BaseModel, *, owner_id: int | None, max_grid_side: int) -> Site:
    """A Site row from a ``SiteCreate`` body (obstacles or MovingAI ``map``, attributes)."""
    data = body.model_dump(exclude_unset=True)
    attributes = data.pop("attributes", {}) or {}
    try:
        scenario = load_scenario({"site": data, "attributes": attributes}, max_grid_side=max_grid_side)
    except ValidationError as exc:
        raise Invalid(_rebase(exc.errors(include_url=False), ("site",))) from None
    return Site(owner_id=owner_id, **_site_fields(scenario))


def update_site(session: Session, site: Site, body: BaseModel, *, max_grid_side: int) -> Site:
    """Apply a ``SiteUpdate``; the site's robots and tasks must still fit (else 409)."""
    changes = {k: v for k, v in body.model_dump(exclude_unset=True).items() if v is not None}
    if not changes:
        return site
    robots, tasks = robots_of(session, site.id), tasks_of(session, site.id)  # type: ignore[arg-type]
    doc = document(site, robots, tasks)
    attributes = changes.pop("attributes", None)
    if attributes is not None:
        doc["attributes"] = attributes
    doc["site"].update(changes)
    try:
        scenario = load_scenario(doc, max_grid_side=max_grid_side)
    except ValidationError as exc:
        errors = exc.errors(include_url=False)
        own = [e for e in errors if e["loc"][:1] in (("site",), ("attributes",))]
        if own:
            raise Invalid(_rebase(own, ("site",))) from None
        raise Invalid(
            _rebase(errors, ()),
            status=409,
            detail="the change does not fit the site's robots and tasks (fields as in the site's export)",
        ) from None
    for key, value in _site_fields(scenario).items():
        setattr(site, key, value)
    touch(site)
    session.add(site)
    return site


def import_scenario(session: Session, data: Mapping[str, Any], *, owner_id: int | None, max_grid_side: int) -> Site:
    """Create a site with its robots and tasks from a scenario document, in the session's transaction."""
    try:
        scenario = load_scenario(data, max_grid_side=max_grid_side)
    except ValidationError as exc:
        raise Invalid(_rebase(exc.errors(include_url=False), ())) from None
    site = Site(owner_id=owner_id, **_site_fields(scenario))
    session.add(site)
    session.flush()
    session.add_all([robot_row(site, spec) for spec in scenario.robots])
    session.add_all([task_row(site, spec) for spec in scenario.tasks])
    return site


def touch(site: Site) -> None:
    """Record a change of the site, its robots or its tasks, in the same transaction.

    The increment is done by the database (``revision = revision + 1``), so two
    concurrent changes never end at the same revision.
    """
    site.revision = Site.revision + 1  # type: ignore[assignment, operator]
    site.updated_at = utcnow()
    mark_touched(object_session(site), site.id)


def delete_site(session: Session, site: Site) -> None:
    session.exec(delete(Task).where(Task.site_id == site.id))  # type: ignore[call-overload, arg-type]
    session.exec(delete(Robot).where(Robot.site_id == site.id))  # type: ignore[call-overload, arg-type]
    session.delete(site)


# --------------------------------------------------------------------------- robots


def robot_values(spec: RobotSpec) -> dict[str, Any]:
    """The stored columns of a robot (its profile as given)."""
    return {"name": spec.name, "type": spec.type, "start": list(spec.start), "status": spec.status,
            "capabilities": spec.capabilities, "description": spec.description}


def robot_row(site: Site, spec: RobotSpec) -> Robot:
    return Robot(site_id=site.id, **robot_values(spec))


def _check_new_robots(session: Session, site: Site, new: Sequence[RobotSpec], *, exclude: int | None = None) -> list[dict[str, Any]]:
    existing = [robot_spec(r, trusted=True) for r in robots_of(session, site.id, exclude=exclude)]  # type: ignore[arg-type]
    details = check_robots(site_spec(site), vocabulary(site), existing + list(new), offset=-len(existing))
    if not details:
        return []
    errors = ValidationError.from_exception_data("check", details).errors(include_url=False)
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


# --------------------------------------------------------------------------- tasks


def task_values(spec: TaskSpec) -> dict[str, Any]:
    """The stored columns of a task (its description as given)."""
    return {"name": spec.name, "type": spec.type, "location": list(spec.location), "duration": spec.duration,
            "priority": spec.priority, "depends_on": list(spec.depends_on), "status": spec.status,
            "requirements": spec.requirements, "description": spec.description}


def task_row(site: Site, spec: TaskSpec) -> Task:
    return Task(site_id=site.id, **task_values(spec))


def _is_cycle(err: Mapping[str, Any]) -> bool:
    loc = tuple(err["loc"])
    return len(loc) == 3 and loc[0] == "tasks" and loc[2] == "depends_on"


def _check_new_tasks(session: Session, site: Site, new: Sequence[TaskSpec], *, exclude: int | None = None) -> list[dict[str, Any]]:
    existing = [task_spec(t, trusted=True).model_copy(update={"requirements": {}})
                for t in tasks_of(session, site.id, exclude=exclude)]  # type: ignore[arg-type]
    details = check_tasks(site_spec(site), vocabulary(site), existing + list(new), offset=-len(existing))
    if not details:
        return []
    errors = ValidationError.from_exception_data("check", details).errors(include_url=False)
    return [e for e in errors if e["loc"][1] >= 0 or _is_cycle(e)]


def _single(errors: list[dict[str, Any]]) -> list[dict[str, str]]:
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
        for other in tasks_of(session, site.id, exclude=task.id):  # type: ignore[arg-type]
            if old_name in other.depends_on:
                other.depends_on = [spec.name if d == old_name else d for d in other.depends_on]
                other.updated_at = utcnow()
                session.add(other)
    touch(site)
    session.add_all([task, site])
    return task


def dependents(session: Session, site: Site, name: str) -> list[Task]:
    """Tasks of ``site`` that depend on task ``name``, directly or through others (BFS order)."""
    tasks = tasks_of(session, site.id)  # type: ignore[arg-type]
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
