"""Database tables and API schemas of the service (SQLModel).

Per entity, in the style of fastapi/full-stack-fastapi-template:

* ``XBase`` — the stored fields shared by the table and the public schema;
* ``X(XBase, table=True)`` — the table;
* ``XCreate`` / ``XUpdate`` — request bodies. They are *the scenario schema itself*
  (:mod:`app.engine.profiles`): ``RobotCreate`` is ``RobotSpec``, ``TaskCreate`` is
  ``TaskSpec``, and the other bodies are derived from those models field by field
  (:func:`derived_model`), so a constraint exists in one place only. Cross-record
  rules (cells on the grid, unique names, dependencies) are checked by profiles'
  ``check_robots`` / ``check_tasks`` / ``load_scenario`` in :mod:`app.documents`;
* ``XPublic`` — the response schema; ``XsPage`` a page of a list.

All tables share :data:`NAMING_CONVENTION`, so Alembic migrations name constraints
identically on SQLite and PostgreSQL. JSON documents (obstacles, profiles) are JSON
columns (JSONB on PostgreSQL).
"""

from __future__ import annotations

import copy
from datetime import UTC, datetime
from typing import Annotated, Any, Literal

from pydantic import AfterValidator, BaseModel, ConfigDict, computed_field, create_model
from pydantic.fields import FieldInfo
from sqlalchemy import JSON, DateTime, Index, LargeBinary, String, Text, UniqueConstraint
from sqlalchemy.dialects.postgresql import JSONB
from sqlmodel import Field, SQLModel

from app.engine.capabilities import KINDS, AttributeBase, KindForm, KindName
from app.engine.pipeline import PlanOptions
from app.engine.profiles import AttributeSpec, Cell, RobotSpec, SiteSpec, TaskSpec
from app.engine.replan import Changes

NAMING_CONVENTION = {
    "ix": "ix_%(table_name)s_%(column_0_N_name)s",
    "uq": "uq_%(table_name)s_%(column_0_N_name)s",
    "ck": "ck_%(table_name)s_%(constraint_name)s",
    "fk": "fk_%(table_name)s_%(column_0_name)s_%(referred_table_name)s",
    "pk": "pk_%(table_name)s",
}
SQLModel.metadata.naming_convention = NAMING_CONVENTION

JSONDocument = JSON().with_variant(JSONB(), "postgresql")
Timestamp = DateTime(timezone=True)
Role = Literal["admin", "manager"]
RobotStatus = Literal["available", "offline"]
TaskStatus = Literal["pending", "in_progress", "done", "cancelled"]


def utcnow() -> datetime:
    return datetime.now(UTC)


def _as_utc(value: datetime) -> datetime:
    return value if value.tzinfo is not None else value.replace(tzinfo=UTC)


UTCDatetime = Annotated[datetime, AfterValidator(_as_utc)]
"""A timestamp in responses: always with its zone (SQLite hands back naive UTC)."""


def derived_model(
    name: str,
    source: type[BaseModel],
    *,
    optional: tuple[str, ...] = (),
    all_optional: bool = False,
    drop: tuple[str, ...] = (),
    extra: dict[str, Any] | None = None,
    doc: str = "",
) -> type[BaseModel]:
    """A model with ``source``'s fields and constraints (not its validators).

    Fields in ``optional`` (all of them with ``all_optional``) default to None, so a
    PATCH body names only what changes; ``extra`` adds ``{name: (type, FieldInfo)}``.
    Unknown fields are rejected, like in ``source``.
    """
    fields: dict[str, Any] = {}
    for field_name, info in source.model_fields.items():
        if field_name in drop:
            continue
        if all_optional or field_name in optional:
            fields[field_name] = (info.annotation | None, FieldInfo.merge_field_infos(copy.copy(info), default=None, default_factory=None))
        else:
            fields[field_name] = (info.annotation, copy.copy(info))
    fields.update(extra or {})
    model = create_model(name, __config__=ConfigDict(extra="forbid"), __doc__=doc or source.__doc__, **fields)
    return model


# --------------------------------------------------------------------------- API keys


class ApiKeyBase(SQLModel):
    name: str = Field(max_length=200, min_length=1)
    role: Role = Field(sa_type=String(20))


class ApiKeyCreate(ApiKeyBase):
    """Body of ``keys-create``."""

    model_config = ConfigDict(extra="forbid")  # type: ignore[assignment]


class ApiKey(ApiKeyBase, table=True):
    """An API key: only the SHA-256 of the key is stored, never the key."""

    __tablename__ = "api_keys"

    id: int | None = Field(default=None, primary_key=True)
    key_hash: str = Field(sa_type=String(64), unique=True)
    prefix: str = Field(sa_type=String(16), description="The first characters of the key, to recognise it.")
    created_at: datetime = Field(default_factory=utcnow, sa_type=Timestamp)
    last_used_at: datetime | None = Field(default=None, sa_type=Timestamp)
    revoked_at: datetime | None = Field(default=None, sa_type=Timestamp)


class ApiKeyPublic(ApiKeyBase):
    id: int
    prefix: str
    created_at: UTCDatetime
    last_used_at: UTCDatetime | None
    revoked_at: UTCDatetime | None

    @computed_field  # type: ignore[prop-decorator]
    @property
    def revoked(self) -> bool:
        return self.revoked_at is not None


class ApiKeyCreated(ApiKeyPublic):
    """A new key: ``key`` is shown this once and cannot be recovered."""

    key: str


class ApiKeysPage(SQLModel):
    data: list[ApiKeyPublic]
    total: int
    limit: int
    offset: int


# --------------------------------------------------------------------------- sites


class SiteBase(SQLModel):
    name: str = Field(max_length=200)
    width: int
    height: int
    obstacles: list[Cell] = Field(default_factory=list, sa_type=JSONDocument)
    cell_size_m: float = 1.0
    step_s: float | None = None
    description: str = Field(default="", sa_type=Text)
    attributes: dict[str, AttributeSpec] = Field(
        default_factory=dict, sa_type=JSONDocument, description="Attributes the site declares beyond the defaults."
    )


class Site(SiteBase, table=True):
    """A site. ``revision`` rises with every change of the site, its robots or its tasks."""

    __tablename__ = "sites"

    id: int | None = Field(default=None, primary_key=True)
    owner_id: int | None = Field(default=None, foreign_key="api_keys.id", ondelete="SET NULL", index=True)
    revision: int = 1
    created_at: datetime = Field(default_factory=utcnow, sa_type=Timestamp)
    updated_at: datetime = Field(default_factory=utcnow, sa_type=Timestamp)


_SITE_DOC = (
    "A site: a grid of width × height cells, [x, y] with x to the right and y down. Give either "
    "`obstacles` (with width and height) or `map`, the text of a MovingAI .map file."
)
_ATTRIBUTES_FIELD = (dict[str, AttributeSpec], FieldInfo(default_factory=dict, description="Attributes beyond the defaults."))
_MAP_FIELD = (str | None, FieldInfo(default=None, description="Text of a MovingAI .map file."))

SiteDocument = derived_model(
    "SiteDocument", SiteSpec, optional=("width", "height"), extra={"map": _MAP_FIELD}, doc=_SITE_DOC
)
SiteCreate = derived_model(
    "SiteCreate",
    SiteSpec,
    optional=("width", "height"),
    extra={"map": _MAP_FIELD, "attributes": _ATTRIBUTES_FIELD},
    doc=_SITE_DOC + " `attributes` declares attributes beyond the defaults.",
)
SiteUpdate = derived_model(
    "SiteUpdate",
    SiteSpec,
    all_optional=True,
    extra={"attributes": (dict[str, AttributeSpec] | None, FieldInfo(default=None))},
    doc="Fields of a site to change; the site's robots and tasks must still fit.",
)


class SitePublic(SiteBase):
    id: int
    owner_id: int | None
    revision: int
    created_at: UTCDatetime
    updated_at: UTCDatetime


class SitesPage(SQLModel):
    data: list[SitePublic]
    total: int
    limit: int
    offset: int


# --------------------------------------------------------------------------- robots


class RobotBase(SQLModel):
    name: str = Field(max_length=200)
    type: str = Field(default="", max_length=200)
    start: Cell = Field(sa_type=JSONDocument)
    status: RobotStatus = Field(default="available", sa_type=String(20))
    capabilities: dict[str, Any] = Field(default_factory=dict, sa_type=JSONDocument)
    description: str = Field(default="", sa_type=Text)


class Robot(RobotBase, table=True):
    __tablename__ = "robots"
    __table_args__ = (UniqueConstraint("site_id", "name"), Index(None, "site_id", "status"))

    id: int | None = Field(default=None, primary_key=True)
    site_id: int = Field(foreign_key="sites.id", ondelete="CASCADE")
    created_at: datetime = Field(default_factory=utcnow, sa_type=Timestamp)
    updated_at: datetime = Field(default_factory=utcnow, sa_type=Timestamp)


RobotCreate = RobotSpec
RobotUpdate = derived_model("RobotUpdate", RobotSpec, all_optional=True, doc="Fields of a robot to change.")
RobotsBulkCreate = create_model(
    "RobotsBulkCreate", __config__=ConfigDict(extra="forbid"), robots=(list[RobotSpec], FieldInfo(min_length=1))
)


class RobotPublic(RobotBase):
    id: int
    site_id: int
    created_at: UTCDatetime
    updated_at: UTCDatetime


class RobotsPage(SQLModel):
    data: list[RobotPublic]
    total: int
    limit: int
    offset: int


# --------------------------------------------------------------------------- tasks


class TaskBase(SQLModel):
    name: str = Field(max_length=200)
    type: str = Field(default="", max_length=200)
    location: Cell = Field(sa_type=JSONDocument)
    duration: int = 1
    priority: int = 0
    depends_on: list[str] = Field(default_factory=list, sa_type=JSONDocument)
    status: TaskStatus = Field(default="pending", sa_type=String(20))
    requirements: dict[str, Any] = Field(default_factory=dict, sa_type=JSONDocument)
    description: str = Field(default="", sa_type=Text)


class Task(TaskBase, table=True):
    __tablename__ = "tasks"
    __table_args__ = (UniqueConstraint("site_id", "name"), Index(None, "site_id", "status"))

    id: int | None = Field(default=None, primary_key=True)
    site_id: int = Field(foreign_key="sites.id", ondelete="CASCADE")
    created_at: datetime = Field(default_factory=utcnow, sa_type=Timestamp)
    updated_at: datetime = Field(default_factory=utcnow, sa_type=Timestamp)


TaskCreate = TaskSpec
TaskUpdate = derived_model("TaskUpdate", TaskSpec, all_optional=True, doc="Fields of a task to change.")
TasksBulkCreate = create_model(
    "TasksBulkCreate", __config__=ConfigDict(extra="forbid"), tasks=(list[TaskSpec], FieldInfo(min_length=1))
)


class TaskPublic(TaskBase):
    id: int
    site_id: int
    created_at: UTCDatetime
    updated_at: UTCDatetime


class TasksPage(SQLModel):
    data: list[TaskPublic]
    total: int
    limit: int
    offset: int


# --------------------------------------------------------------------------- documents

ScenarioDocument = create_model(
    "ScenarioDocument",
    __config__=ConfigDict(extra="forbid"),
    __doc__="The scenario document (a site with its attributes, robots and tasks), as in `hvbta plan`.",
    site=(SiteDocument, ...),
    attributes=_ATTRIBUTES_FIELD,
    robots=(list[RobotSpec], FieldInfo(default_factory=list)),
    tasks=(list[TaskSpec], FieldInfo(default_factory=list)),
)

# --------------------------------------------------------------------------- idempotency


class IdempotencyRecord(SQLModel, table=True):
    """The first answer to a POST with an ``Idempotency-Key``, replayed to retries.

    ``scope`` is the SHA-256 of the caller's API key (``anonymous`` without auth), so
    two callers never share keys; ``request_hash`` covers method, path and body.
    """

    __tablename__ = "idempotency_records"
    __table_args__ = (UniqueConstraint("scope", "key"),)

    id: int | None = Field(default=None, primary_key=True)
    scope: str = Field(sa_type=String(64))
    key: str = Field(sa_type=String(255))
    request_hash: str = Field(sa_type=String(64))
    status_code: int
    content_type: str = Field(sa_type=String(100))
    location: str | None = Field(default=None, sa_type=String(2000))  # the first answer's Location header
    body: bytes = Field(sa_type=LargeBinary)
    created_at: datetime = Field(default_factory=utcnow, sa_type=Timestamp, index=True)


# --------------------------------------------------------------------------- plans

PlanStatus = Literal["queued", "running", "succeeded", "failed", "cancelled"]
PLAN_FINAL_STATES: tuple[str, ...] = ("succeeded", "failed", "cancelled")


class Plan(SQLModel, table=True):
    """A plan request and, once a worker has run it, its result. The row is the truth.

    ``snapshot`` is the scenario document the plan is computed from (taken when it was
    requested, so later edits of the site never change it); ``options`` the validated
    :class:`~app.engine.pipeline.PlanOptions`; ``result`` the plan result document of
    :meth:`~app.engine.pipeline.PlanResult.to_json` once it succeeded (or the planner's
    partial result when it failed); ``error`` a problem document when it failed.
    A running plan belongs to ``worker_id`` while its ``heartbeat_at`` is fresh.
    """

    __tablename__ = "plans"
    __table_args__ = (Index(None, "site_id", "status"), Index(None, "status", "heartbeat_at"))

    id: int | None = Field(default=None, primary_key=True)
    site_id: int = Field(foreign_key="sites.id", ondelete="CASCADE")
    owner_id: int | None = Field(default=None, foreign_key="api_keys.id", ondelete="SET NULL", index=True)
    site_revision: int = Field(description="The site's revision the snapshot was taken at.")
    status: str = Field(default="queued", sa_type=String(20))
    options: dict[str, Any] = Field(default_factory=dict, sa_type=JSONDocument)
    snapshot: dict[str, Any] = Field(default_factory=dict, sa_type=JSONDocument)
    replan_of: int | None = Field(default=None, foreign_key="plans.id", ondelete="SET NULL")
    replan_at: int | None = Field(default=None, description="Time step of the previous plan the new one starts from.")
    changes: dict[str, Any] | None = Field(default=None, sa_type=JSONDocument)
    stage: str = Field(default="queued", sa_type=String(40))
    progress: float = 0.0
    attempts: int = 0
    worker_id: str | None = Field(default=None, sa_type=String(200))
    heartbeat_at: datetime | None = Field(default=None, sa_type=Timestamp)
    cancel_requested: bool = False
    result: dict[str, Any] | None = Field(default=None, sa_type=JSONDocument)
    error: dict[str, Any] | None = Field(default=None, sa_type=JSONDocument)
    created_at: datetime = Field(default_factory=utcnow, sa_type=Timestamp)
    started_at: datetime | None = Field(default=None, sa_type=Timestamp)
    finished_at: datetime | None = Field(default=None, sa_type=Timestamp)
    updated_at: datetime = Field(default_factory=utcnow, sa_type=Timestamp)
    # migration 0003
    progress_detail: dict[str, Any] | None = Field(
        default=None, sa_type=JSONDocument,
        description="The pipeline's latest progress event beyond stage and fraction (round, rounds, search figures).",
    )
    timings: dict[str, float] = Field(
        default_factory=dict, sa_type=JSONDocument,
        description="Seconds per stage of the current (or last) attempt, as the worker measured them.",
    )
    enqueued_at: datetime | None = Field(default=None, sa_type=Timestamp, description="When the id was last put on the queue.")
    replan_summary: dict[str, Any] | None = Field(
        default=None, sa_type=JSONDocument, description="What the re-plan took from the previous plan (app.engine.replan)."
    )


class ReplanRequest(BaseModel):
    """Plan again from step ``at`` of a previous plan of the same site, with ``changes``
    (rules: :mod:`app.engine.replan`)."""

    model_config = ConfigDict(extra="forbid")

    plan_id: int = Field(ge=1, le=2_147_483_647, description="The previous plan (it must have succeeded).")
    at: int = Field(ge=0, le=1_000_000_000, description="Time step of the previous plan to start from.")
    changes: Changes = Field(default_factory=Changes, description="What changed on the site since.")


class PlanCreate(BaseModel):
    """Body of ``plans-create``. ``options`` are the pipeline's :class:`~app.engine.pipeline.PlanOptions`
    (omitted fields take their defaults; ``time_limit_s`` defaults to HVBTA_PLAN_TIME_LIMIT_SECONDS);
    ``replan`` starts from a previous plan instead of the site as it is now."""

    model_config = ConfigDict(extra="forbid")

    options: PlanOptions = Field(default_factory=PlanOptions, description="Voting method, planner, w, time limit, LLM, seed…")
    replan: ReplanRequest | None = Field(default=None, description="Re-plan from a previous plan (omit: plan the site as it is).")


class PlanSummary(BaseModel):
    """A plan without its result (lists, events). ``error`` is a problem document when it failed."""

    id: int
    site_id: int
    owner_id: int | None
    site_revision: int
    status: PlanStatus
    stage: str = Field(description="Pipeline stage (suitability, llm, assignment, paths) or the status.")
    progress: float = Field(description="Share done, 0 to 1, never decreasing within an attempt.")
    progress_detail: dict[str, Any] | None = Field(description="The latest progress event: round, rounds, search figures.")
    timings: dict[str, float] = Field(description="Seconds per stage of the current or last attempt.")
    attempts: int = Field(description="Starts of the plan by a worker (a clean hand-back does not count).")
    cancel_requested: bool
    options: dict[str, Any]
    replan_of: int | None
    replan_at: int | None
    error: dict[str, Any] | None
    worker_id: str | None
    heartbeat_at: UTCDatetime | None
    created_at: UTCDatetime
    started_at: UTCDatetime | None
    finished_at: UTCDatetime | None
    updated_at: UTCDatetime


class PlanPublic(PlanSummary):
    """A plan with its result: the plan result document once it succeeded (or the failed
    pipeline's partial one), and for a re-plan the changes and what was taken over."""

    changes: dict[str, Any] | None
    replan_summary: dict[str, Any] | None
    result: dict[str, Any] | None


class PlansPage(SQLModel):
    data: list[PlanSummary]
    total: int
    limit: int
    offset: int


# --------------------------------------------------------------------------- LLM answers


class LLMAnswer(SQLModel, table=True):
    """A cached LLM answer. ``key`` is the SHA-256 of the model, the prompt version and the
    exact prompt content (profiles and descriptions), so an identical question is never
    paid for twice."""

    __tablename__ = "llm_answers"

    id: int | None = Field(default=None, primary_key=True)
    key: str = Field(sa_type=String(64), unique=True)
    model: str = Field(sa_type=String(200))
    prompt_version: str = Field(sa_type=String(40))
    request: dict[str, Any] = Field(default_factory=dict, sa_type=JSONDocument)
    response: dict[str, Any] = Field(default_factory=dict, sa_type=JSONDocument)
    prompt_tokens: int = 0
    completion_tokens: int = 0
    cost_usd: float | None = None
    created_at: datetime = Field(default_factory=utcnow, sa_type=Timestamp)


# --------------------------------------------------------------------------- problems


class FieldError(BaseModel):
    field: str
    message: str


class Problem(BaseModel):
    """An RFC 9457 problem document (``application/problem+json``)."""

    type: str = "about:blank"
    title: str
    status: int
    detail: str = ""
    instance: str | None = None
    errors: list[FieldError] | None = None


class Health(BaseModel):
    status: Literal["ok"]
    database: Literal["ok"]
    version: str
    auth: Literal["on", "off"] = Field(
        "on", description="`on`: every other route needs `Authorization: Bearer <key>`; `off`: no keys (HVBTA_AUTH=off)."
    )


class Caller(BaseModel):
    """Who is calling (``keys-me``): the key's id, name and role; never the key itself."""

    key_id: int | None = Field(description="Id of the caller's key; null when HVBTA_AUTH=off.")
    name: str
    role: Role
    auth: Literal["on", "off"]


class AttributeInfo(BaseModel):
    """One attribute a site knows (a default or one the site declares), as the rules read it:
    its kind's parameters, the physical range of a number, a hint in words and the controls
    the dashboard's forms use for it (all from the kind, :mod:`app.engine.capabilities`)."""

    name: str
    kind: KindName
    description: str
    unit: str | None = Field(description="number: the unit values are converted to (declared, or from the name).")
    levels: list[str] | None = Field(description="ordinal: the levels, lowest first.")
    values: list[str] | None = Field(description="set: the closed list of allowed names, if declared.")
    min: float | None = Field(description="number: the smallest possible value (in `unit`); values and bounds below it are refused.")
    max: float | None = Field(description="number: the largest possible value (in `unit`), if any.")
    hint: str = Field(description="What a value looks like, in words (`number, in kg, ≥ 0`).")
    form: KindForm = Field(description="The controls of a capability value and of a requirement on this attribute.")
    declared: bool = Field(description="Declared by the site (true) or one of the defaults (false).")

    @classmethod
    def of(cls, name: str, spec: AttributeBase, *, declared: bool) -> AttributeInfo:
        """The description of attribute ``name`` (as the site's vocabulary holds it) by its kind."""
        kind = KINDS[spec.kind]
        params: dict[str, Any] = {"unit": None, "levels": None, "values": None, "min": None, "max": None}
        params.update(kind.info(spec))
        return cls(name=name, kind=spec.kind, description=spec.description, hint=kind.hint(spec), form=kind.form(spec),
                   declared=declared, **params)
