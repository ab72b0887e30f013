"""Database tables and API schemas of the service (SQLModel).

Per entity:

* ``X(SQLModel, table=True)`` — the table: storage only (columns and their sizes);
* ``XCreate`` / ``XUpdate`` — request bodies: *the engine's schema itself*
  (:mod:`app.engine.profiles`). ``RobotCreate`` and ``TaskCreate`` are subclasses of
  ``RobotSpec`` and ``TaskSpec`` (every constraint and validator applies), read
  strictly (:data:`STRICT`); the ``…Update`` bodies have the same fields, each optional
  (:func:`partial_model`), and the merged result is validated by the engine model; a
  site's body has ``SiteSpec``'s fields (:func:`site_body`). Cross-record rules (cells on
  the grid, unique names, dependencies) are profiles' ``check_robots`` / ``check_tasks``
  in :mod:`app.documents`;
* ``XPublic`` — the response schema; ``XsPage`` a page of a list. The plan result
  document is typed (:class:`PlanResult`), open to fields it does not name.

All tables share :data:`NAMING_CONVENTION`, so Alembic migrations name constraints
identically on SQLite and PostgreSQL. JSON documents (profiles, plans) are JSON
columns (JSONB on PostgreSQL); a site's obstacles are a compressed bitmap.
"""

from __future__ import annotations

import copy
from datetime import UTC, datetime
from typing import TYPE_CHECKING, Annotated, Any, Literal, get_args, get_origin

from pydantic import (
    AfterValidator,
    BaseModel,
    ConfigDict,
    Strict,
    computed_field,
    create_model,
)
from pydantic.fields import FieldInfo
from sqlalchemy import (
    JSON,
    DateTime,
    Index,
    LargeBinary,
    String,
    Text,
    UniqueConstraint,
)
from sqlalchemy.dialects.postgresql import JSONB
from sqlmodel import Field, SQLModel

from app.engine import pipeline, profiles, replan
from app.engine.allocation import GENERATORS
from app.engine.assignment import DECISIONS
from app.engine.capabilities import KINDS, AttributeBase, KindForm, KindName
from app.engine.profiles import AttributeSpec, Cell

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
RobotStatus = profiles.RobotStatus
TaskStatus = profiles.TaskStatus
JSONCell = Annotated[Cell, Strict(False)]
"""A cell ``[x, y]`` in a strict body: a JSON array of two integers (not a list of anything)."""
STRICT = ConfigDict(extra="forbid", strict=True)
"""Request bodies are read strictly: an integer is not ``false`` or ``"3"``, a string not a number."""


def utcnow() -> datetime:
    return datetime.now(UTC)


def _as_utc(value: datetime) -> datetime:
    return value if value.tzinfo is not None else value.replace(tzinfo=UTC)


UTCDatetime = Annotated[datetime, AfterValidator(_as_utc)]
"""A timestamp in responses: always with its zone (SQLite hands back naive UTC)."""


def partial_model(name: str, source: type[BaseModel], *, doc: str,
                  extra: dict[str, Any] | None = None) -> type[BaseModel]:
    """A PATCH body: ``source``'s fields, each optional (absent or null: unchanged), with their
    constraints, read strictly. The merged result is validated by ``source`` itself (all its
    validators), so only the types and limits of the fields are checked here."""
    fields: dict[str, Any] = {}
    for field_name, info in source.model_fields.items():
        annotation = _lenient_tuples(info.annotation)
        fields[field_name] = (annotation | None, FieldInfo.merge_field_infos(copy.copy(info), default=None, default_factory=None))
    fields.update(extra or {})
    return create_model(name, __config__=STRICT, __doc__=doc, **fields)


def _lenient_tuples(annotation: Any) -> Any:
    """``annotation`` with every cell read from a JSON array (see :data:`JSONCell`)."""
    if annotation == Cell:
        return JSONCell
    origin = get_origin(annotation)
    if origin is list:
        return list[_lenient_tuples(get_args(annotation)[0])]  # type: ignore[misc]
    return annotation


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


class Site(SQLModel, table=True):
    """A site. ``revision`` rises with every change of the site, its robots or its tasks.

    The obstacles are stored as a bitmap (:mod:`app.engine.obstacle_grid`, zlib-compressed),
    with their count: 512 KiB at most for a 2048 × 2048 site, however many cells are blocked.
    """

    __tablename__ = "sites"

    id: int | None = Field(default=None, primary_key=True)
    name: str = Field(max_length=200)
    width: int
    height: int
    obstacle_count: int = 0
    obstacle_bitmap: bytes = Field(default=b"", sa_type=LargeBinary)
    cell_size_m: float = 1.0
    step_s: float | None = None
    description: str = Field(default="", sa_type=Text)
    attributes: dict[str, Any] = Field(default_factory=dict, sa_type=JSONDocument)
    owner_id: int | None = Field(default=None, foreign_key="api_keys.id", ondelete="SET NULL", index=True)
    revision: int = 1
    created_at: datetime = Field(default_factory=utcnow, sa_type=Timestamp)
    updated_at: datetime = Field(default_factory=utcnow, sa_type=Timestamp)


_MAP = "Text of a MovingAI .map file: width, height and obstacles are read from it."
_BITMAP = ("The obstacles as a bitmap, base64: the width × height cells row by row, eight to a byte, "
           "the first cell in the highest bit, the unused bits of the last byte 0 (cell [x, y] is bit "
           "7 − i mod 8 of byte i div 8, i = y · width + x).")
_OBSTACLES = "Blocked cells [x, y]."
_SITE_DOC = (
    "A site: a grid of width × height cells, [x, y] with x to the right and y down. Give width and "
    "height with `obstacles` (cells) or `obstacle_bitmap`, or give `map`, the text of a MovingAI .map file."
)
def _one_grid(schema: dict[str, Any]) -> None:
    """The JSON Schema of a site: width and height, unless `map` gives them."""
    schema["required"] = [name for name in schema.get("required", []) if name not in ("width", "height")]
    schema["if"] = {"not": {"required": ["map"]}}
    schema["then"] = {"required": ["width", "height"]}


def site_body(name: str, *, doc: str, optional: bool = False, extra: dict[str, Any] | None = None) -> type[BaseModel]:
    """A site's body: :class:`~app.engine.profiles.SiteSpec`'s fields with their constraints, read
    strictly, width and height optional when `map` gives them (``optional``: every field, for
    PATCH), plus the compact forms of the obstacles. :func:`app.documents.site_grid` reads it
    with SiteSpec's own validation of every field."""
    fields: dict[str, Any] = {}
    for field_name, info in profiles.SiteSpec.model_fields.items():
        field = copy.copy(info)
        annotation = _lenient_tuples(info.annotation)
        if optional or field_name in ("width", "height"):
            annotation = annotation | None
            field = FieldInfo.merge_field_infos(field, default=None, default_factory=None)
        fields[field_name] = (annotation, field)
    fields["obstacles"] = (fields["obstacles"][0], FieldInfo.merge_field_infos(fields["obstacles"][1], description=_OBSTACLES))
    fields["obstacle_bitmap"] = (str | None, FieldInfo(default=None, description=_BITMAP))
    fields["map"] = (str | None, FieldInfo(default=None, description=_MAP))
    fields.update(extra or {})
    config = STRICT if optional else ConfigDict(**STRICT, json_schema_extra=_one_grid)
    return create_model(name, __config__=config, __doc__=doc, **fields)


_DECLARED = (dict[str, AttributeSpec], FieldInfo(default_factory=dict, description="Attributes beyond the defaults."))
if TYPE_CHECKING:  # one alias each: mypy takes a chained assignment for variables
    ScenarioSite = profiles.SiteSpec
    SiteCreate = profiles.SiteSpec
    SiteUpdate = profiles.SiteSpec
else:
    ScenarioSite = site_body("ScenarioSite", doc="The site of a scenario document. " + _SITE_DOC)
    SiteCreate = site_body("SiteCreate", doc=_SITE_DOC + " `attributes` declares attributes beyond the defaults.",
                           extra={"attributes": _DECLARED})
    SiteUpdate = site_body(
        "SiteUpdate", optional=True, extra={"attributes": (dict[str, AttributeSpec] | None, FieldInfo(default=None))},
        doc="Fields of a site to change (absent or null: unchanged); its robots and tasks must still fit.")


class SiteFields(BaseModel):
    """What every answer about a site holds."""

    id: int
    name: str
    width: int
    height: int
    obstacle_count: int = Field(description="Blocked cells.")
    cell_size_m: float
    step_s: float | None
    description: str
    attributes: dict[str, AttributeSpec] = Field(description="Attributes the site declares beyond the defaults.")
    owner_id: int | None
    revision: int
    created_at: UTCDatetime
    updated_at: UTCDatetime


class SitePublic(SiteFields):
    """A site with its obstacles: as a bitmap (`obstacle_bitmap`) or, with `?obstacles=cells`, as cells."""

    obstacle_bitmap: str | None = Field(None, description=_BITMAP + " Absent with `?obstacles=cells`.")
    obstacles: list[Cell] | None = Field(None, description=_OBSTACLES + " Only with `?obstacles=cells`.")


class SitesPage(SQLModel):
    """A page of sites: each without its obstacles (their count only; `sites-get` has them)."""

    data: list[SiteFields]
    total: int
    limit: int
    offset: int


# --------------------------------------------------------------------------- robots


class Robot(SQLModel, table=True):
    """A robot of a site: its :class:`~app.engine.profiles.RobotSpec` as given (units as written)."""

    __tablename__ = "robots"
    __table_args__ = (UniqueConstraint("site_id", "name"), Index(None, "site_id", "status"))

    id: int | None = Field(default=None, primary_key=True)
    site_id: int = Field(foreign_key="sites.id", ondelete="CASCADE")
    name: str = Field(max_length=200)
    type: str = Field(default="", max_length=200)
    start: list[int] = Field(sa_type=JSONDocument)
    status: str = Field(default="available", sa_type=String(20))
    capabilities: dict[str, Any] = Field(default_factory=dict, sa_type=JSONDocument)
    description: str = Field(default="", sa_type=Text)
    created_at: datetime = Field(default_factory=utcnow, sa_type=Timestamp)
    updated_at: datetime = Field(default_factory=utcnow, sa_type=Timestamp)


class RobotCreate(profiles.RobotSpec):
    """Body of `robots-create`: a robot with its Capability Profile (the engine's RobotSpec)."""

    model_config = STRICT
    start: JSONCell


if TYPE_CHECKING:
    RobotUpdate = RobotCreate
else:
    RobotUpdate = partial_model("RobotUpdate", profiles.RobotSpec, doc="Fields of a robot to change (absent or null: unchanged).")


class RobotsBulkCreate(BaseModel):
    """Body of `robots-bulk-create`: all or none."""

    model_config = STRICT
    robots: list[RobotCreate] = Field(min_length=1)


class RobotPublic(profiles.RobotSpec):
    """A robot of a site."""

    model_config = ConfigDict(extra="ignore", from_attributes=True)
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


class Task(SQLModel, table=True):
    """A task of a site: its :class:`~app.engine.profiles.TaskSpec` as given."""

    __tablename__ = "tasks"
    __table_args__ = (UniqueConstraint("site_id", "name"), Index(None, "site_id", "status"))

    id: int | None = Field(default=None, primary_key=True)
    site_id: int = Field(foreign_key="sites.id", ondelete="CASCADE")
    name: str = Field(max_length=200)
    type: str = Field(default="", max_length=200)
    location: list[int] = Field(sa_type=JSONDocument)
    duration: int = 1
    priority: int = 0
    depends_on: list[str] = Field(default_factory=list, sa_type=JSONDocument)
    status: str = Field(default="pending", sa_type=String(20))
    requirements: dict[str, Any] = Field(default_factory=dict, sa_type=JSONDocument)
    description: str = Field(default="", sa_type=Text)
    created_at: datetime = Field(default_factory=utcnow, sa_type=Timestamp)
    updated_at: datetime = Field(default_factory=utcnow, sa_type=Timestamp)


class TaskCreate(profiles.TaskSpec):
    """Body of `tasks-create`: a task with its Task Description (the engine's TaskSpec)."""

    model_config = STRICT
    location: JSONCell


if TYPE_CHECKING:
    TaskUpdate = TaskCreate
else:
    TaskUpdate = partial_model("TaskUpdate", profiles.TaskSpec, doc="Fields of a task to change (absent or null: unchanged).")


class TasksBulkCreate(BaseModel):
    """Body of `tasks-bulk-create`: all or none; the tasks may depend on each other."""

    model_config = STRICT
    tasks: list[TaskCreate] = Field(min_length=1)


class TaskPublic(profiles.TaskSpec):
    """A task of a site."""

    model_config = ConfigDict(extra="ignore", from_attributes=True)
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


class ScenarioDocument(BaseModel):
    """The scenario document (a site with its attributes, robots and tasks), as in `hvbta plan`."""

    model_config = STRICT
    site: ScenarioSite
    attributes: dict[str, AttributeSpec] = Field(default_factory=dict, description="Attributes beyond the defaults.")
    robots: list[RobotCreate] = Field(default_factory=list)
    tasks: list[TaskCreate] = Field(default_factory=list)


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


_CHANGES = replan.Changes.model_fields


class ReplanChanges(replan.Changes):
    """What changed on the site since the previous plan (all lists may be empty)."""

    model_config = STRICT
    add_obstacles: list[JSONCell] = Field(default_factory=list, description=_CHANGES["add_obstacles"].description)
    # the strict body models of the engine's fields (list is invariant: mypy cannot see the narrowing is safe here)
    add_robots: list[RobotCreate] = Field(  # type: ignore[assignment]
        default_factory=list, description=_CHANGES["add_robots"].description)
    add_tasks: list[TaskCreate] = Field(  # type: ignore[assignment]
        default_factory=list, description=_CHANGES["add_tasks"].description)


class ReplanRequest(BaseModel):
    """Plan again from step ``at`` of a previous plan of the same site, with ``changes``
    (rules: :mod:`app.engine.replan`)."""

    model_config = STRICT

    plan_id: int = Field(ge=1, le=2_147_483_647, description="The previous plan (it must have succeeded).")
    at: int = Field(ge=0, le=1_000_000_000, description="Time step of the previous plan to start from.")
    changes: ReplanChanges = Field(default_factory=ReplanChanges, description="What changed on the site since.")


if TYPE_CHECKING:  # mypy reads no Literal built at run time; pydantic reads the one below
    Method = str
    Generator = str
else:
    Method = Literal[tuple(DECISIONS)]
    """The decision of a plan: ``hybrid``, ``optimal`` or one of the six voting methods."""
    Generator = Literal[tuple(GENERATORS)]
_OPTIONS = pipeline.PlanOptions.model_fields


class PlanOptions(pipeline.PlanOptions):
    """Options of a plan (the engine's :class:`~app.engine.pipeline.PlanOptions`, read strictly)."""

    model_config = ConfigDict(**STRICT, frozen=True)
    method: Method = Field("hybrid", description=_OPTIONS["method"].description)
    grade_bands: Annotated[tuple[float, ...], Strict(False)] = Field(
        _OPTIONS["grade_bands"].default, description=_OPTIONS["grade_bands"].description)
    generators: Annotated[tuple[Generator, ...], Strict(False)] = Field(
        _OPTIONS["generators"].default, description=_OPTIONS["generators"].description)


class PlanCreate(BaseModel):
    """Body of ``plans-create``. ``options`` are the pipeline's :class:`~app.engine.pipeline.PlanOptions`
    (omitted fields take their defaults; ``time_limit_s`` defaults to HVBTA_PLAN_TIME_LIMIT_SECONDS);
    ``replan`` starts from a previous plan instead of the site as it is now."""

    model_config = STRICT

    options: PlanOptions = Field(default_factory=PlanOptions, description="Voting method, planner, w, time limit, LLM, seed…")
    replan: ReplanRequest | None = Field(default=None, description="Re-plan from a previous plan (omit: plan the site as it is).")


# The plan result document (docs/pipeline.md), typed for clients. Every model allows fields
# it does not name, so a newer result (or a field added later) never breaks a client.
OPEN = ConfigDict(extra="allow")


class RankingResult(BaseModel):
    """One voting method's (or the hybrid's) ranking of the round's candidates."""

    model_config = OPEN
    ranking: list[int] = Field(description="Candidate ids, best first.")
    winner: int | None = None
    scores: list[float | None] = Field(default_factory=list)
    tiers: list[list[int]] = Field(default_factory=list, description="Candidates tied with each other, best tier first.")
    tied_first: list[int] | None = Field(None, description="Candidates tied for first place.")
    ranking_text: str | None = Field(None, description="The ranking in words (`#0 > #2 = #1`).")


class HybridResult(RankingResult):
    agreement: float | None = None
    agreeing: list[str] = Field(default_factory=list, description="Methods whose winner (or a tie for first) is the hybrid's.")
    kendall_w: float | None = None
    margin: float | None = None
    adjudication: dict[str, Any] | None = None


class Candidate(BaseModel):
    model_config = OPEN
    id: int
    generators: list[str] = Field(default_factory=list)
    total_suitability: float | None = None
    quality: float | None = None
    min_suitability: float | None = None
    travel: float | None = None
    makespan: int | None = Field(None, description="Estimated makespan of the candidate.")
    pairs: list[list[str]] = Field(default_factory=list, description="[robot, task] pairs.")


class RoundExplanation(BaseModel):
    model_config = OPEN
    summary: str
    runner_up: int | None = None


class Pair(BaseModel):
    model_config = OPEN
    robot: str
    task: str
    suitability: float | None = None


class VoteRound(BaseModel):
    """The vote of one assignment round."""

    model_config = OPEN
    round: int
    robots: list[str] = Field(default_factory=list)
    tasks: list[str] = Field(default_factory=list)
    deferred: list[Any] = Field(default_factory=list)
    candidates: list[Candidate] = Field(default_factory=list)
    methods: dict[str, RankingResult] = Field(default_factory=dict)
    hybrid: HybridResult | None = None
    winner: int | None = None
    decided_by: str | None = None
    pairs: list[Pair] = Field(default_factory=list)
    total_suitability: float | None = None
    optimal_total_suitability: float | None = None
    explanation: RoundExplanation | None = None


class Votes(BaseModel):
    model_config = OPEN
    method: str
    rounds: list[VoteRound] = Field(default_factory=list)
    candidates: list[Candidate] = Field(default_factory=list)
    methods: dict[str, RankingResult] = Field(default_factory=dict)
    hybrid: HybridResult | None = None
    winner: int | None = None


class Suitability(BaseModel):
    """The Suitability Matrix: ``scores[i][j]`` of robot ``robots[i]`` for task ``tasks[j]``."""

    model_config = OPEN
    robots: list[str]
    tasks: list[str]
    scores: list[list[float | None]]
    undetermined: list[Any] = Field(default_factory=list)
    cells: list[list[dict[str, Any] | None]] | None = Field(
        None, description="Per-cell explanations, `cells[i][j]` (left out of a large plan unless `?cells=true`; "
        "paged at `/v1/plans/{id}/cells`).")
    cells_omitted: bool = Field(False, description="The explanations exist but were left out of this answer.")


class ScheduleEntry(BaseModel):
    model_config = OPEN
    task: str
    robot: str
    round: int | None = None
    start: int
    end: int
    location: list[int]
    arrival: int | None = None
    release: int | None = None
    type: str | None = None


class LowerBound(BaseModel):
    model_config = OPEN
    value: float | None = None
    critical_path: float | None = None
    workload: float | None = None


class RobotMetrics(BaseModel):
    model_config = OPEN
    tasks: int | None = None
    work: float | None = None
    travel: float | None = None
    wait: float | None = None
    idle: float | None = None
    finish: float | None = None


class PlanMetrics(BaseModel):
    model_config = OPEN
    total_suitability: float | None = None
    optimal_total_suitability: float | None = None
    quality: float | None = None
    rounds: int | None = None
    pairs: int | None = None
    stage_seconds: dict[str, float] = Field(default_factory=dict)
    sum_of_costs: int | None = None
    makespan: int | None = None
    search: dict[str, Any] | None = None
    validation: dict[str, Any] | None = None
    schedule_mode: Literal["continuous", "rounds"] | None = None
    lower_bound: LowerBound | None = None
    makespan_ratio: float | None = None
    utilisation: float | None = None
    robots: dict[str, RobotMetrics] | None = None
    estimated_makespan: int | None = None


class AssignmentReason(BaseModel):
    model_config = OPEN
    robot: str
    task: str
    reason: str


class PlanResult(BaseModel):
    """The plan result document (docs/pipeline.md): who does what, why, and the paths."""

    model_config = OPEN
    status: Literal["succeeded", "failed"]
    error: dict[str, Any] | None = None
    options: dict[str, Any] = Field(default_factory=dict)
    suitability: Suitability | None = None
    llm: dict[str, Any] = Field(default_factory=dict)
    votes: Votes | None = None
    assignment: dict[str, list[str]] = Field(default_factory=dict, description="Tasks of each robot, in order.")
    unassigned_tasks: list[dict[str, Any]] = Field(default_factory=list)
    unassigned_robots: list[dict[str, Any]] = Field(default_factory=list)
    skipped_tasks: list[dict[str, Any]] = Field(default_factory=list)
    schedule: list[ScheduleEntry] = Field(default_factory=list)
    paths: dict[str, list[list[int]]] = Field(default_factory=dict, description="[x, y, t] steps of every robot.")
    metrics: PlanMetrics = Field(default_factory=PlanMetrics)
    assignment_reasons: list[AssignmentReason] | None = None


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
    result: PlanResult | None


class PlanCell(BaseModel):
    """The explanation of one cell of the Suitability Matrix: a robot's score for a task and why."""

    model_config = OPEN
    robot: str
    task: str
    score: float | None = None
    source: str | None = Field(None, description="`rules`, `llm` or the fallback the cell came from.")
    requirements: list[dict[str, Any]] = Field(default_factory=list, description="Per requirement: pass or fail, the margin, the text.")


class PlanCellsPage(BaseModel):
    data: list[PlanCell]
    total: int
    limit: int
    offset: int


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
