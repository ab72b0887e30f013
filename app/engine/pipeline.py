"""The whole HVBTA pipeline: scenario → suitability → LLM → assignment in rounds → paths.

``run_plan(scenario, options)`` runs the paper's framework end to end (sections III.B–III.E)
in-process, from plain data, and returns a :class:`PlanResult` whose :meth:`PlanResult.to_json`
is *the* plan result document: ``hvbta plan`` prints it, the worker stores it and
``GET /v1/plans/{id}`` serves it unchanged.

Stages, in order (each timed in ``metrics.stage_seconds``):

``suitability``  :func:`~app.engine.suitability.compute_suitability` (rules; undetermined
                 cells get the flagged keyword fallback).
``llm``          the :class:`LLMStage` hook, if one is given and ``options.llm`` is on: it
                 returns a new matrix (LLM scores for undetermined cells) and a report. It
                 failing keeps the fallback matrix and records the error.
``assignment``   :func:`~app.engine.assignment.assign` in rounds (voting, or the optimum),
                 with the optional adjudicator (also off when ``options.llm`` is off).
``paths``        :func:`~app.engine.schedule.plan_paths`: one MAPF instance per round, joined
                 in time, under one time limit; then the joined paths are checked by the
                 independent validator (:func:`~app.engine.mapf.validate.validate_paths`).

**Offline robots** stand still for the whole plan: they are obstacles for the others
(the assignment sees the same grid, so a task whose cell holds an offline robot, or that
offline robots cut off, is unassigned with the reason). Their paths are one entry.

**Hooks for the worker.** ``progress(event)`` gets ``{"stage", "fraction", "event", …}``
with ``event`` one of ``start``/``end`` (per stage), ``round`` (a round's paths begin:
``round``, ``rounds``), ``search`` (the planner's report inside a round, ``search``) and
``round_end`` (its paths were found; ``end`` is the round's last time step);
``fraction`` is the overall share done, never decreasing, 1.0 at the end (weights
:data:`STAGE_WEIGHTS`). ``cancel()`` is polled before each stage, before each round and
inside the planner; a positive answer raises :class:`PlanCancelled`.

A plan *fails* (``status: "failed"``, ``error`` set, empty ``schedule`` and ``paths``) only
when a round has no paths (infeasible, out of time) or the joined paths fail the validator.
No robots, no tasks, every robot offline, tasks nobody can do or reach: these succeed with
the reasons in ``unassigned_tasks`` / ``unassigned_robots``.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field, replace
from typing import Any, Literal, Protocol, runtime_checkable

from pydantic import Field

from .assignment import (
    Adjudicator,
    AssignmentResult,
    AssignOptions,
    Matcher,
    assign,
    participants,
)
from .mapf.grid import Grid
from .mapf.validate import Validation, validate_paths
from .profiles import Scenario
from .schedule.continuous import (
    ContinuousAssignment,
    ContinuousPaths,
    assign_continuous,
    check_schedule,
    plan_continuous_paths,
)
from .schedule.metrics import plan_metrics
from .schedule.problem import ScheduleProblem
from .schedule.rounds import Job, PathFailure, PathPlan, plan_paths
from .suitability import SuitabilityMatrix, compute_suitability

STAGES = ("suitability", "llm", "assignment", "paths")
STAGE_WEIGHTS: dict[str, float] = {"suitability": 0.05, "llm": 0.10, "assignment": 0.15, "paths": 0.70}
STATUSES = ("succeeded", "failed")


class PlanOptions(AssignOptions):
    """Options of a plan: every :class:`~app.engine.assignment.AssignOptions` field (``method``:
    ``hybrid``, ``optimal`` or one of the six voting methods; ``seed``; the voting knobs) plus
    the path stage's. JSON-friendly; the API accepts exactly this model as a plan request's
    options. Every field is validated and errors name it."""

    schedule: Literal["continuous", "rounds"] = Field(
        "continuous", description="continuous: every robot has its own timeline, a task starts when its robot is on "
        "the cell and its dependencies have ended (candidate schedules, voted on); rounds: the paper's synchronous "
        "assignment rounds, one MAPF instance per round.")
    coordination: Literal["auto", "joint", "prioritized"] = Field(
        "auto", description="Continuous schedule: how robots' paths are coordinated when goals change. joint: every "
        "robot re-planned together by the planner (CBS optimal for the current goals); prioritized: one robot at a "
        "time by SIPP around the others; auto: joint up to joint_max_robots robots.")
    joint_max_robots: int = Field(50, ge=1, le=10_000, strict=True,
                                  description="auto coordination: the most robots planned jointly.")
    schedule_time_limit_s: float = Field(30.0, gt=0, le=86_400, allow_inf_nan=False,
                                         description="Continuous schedule: the candidate schedules' generation and "
                                         "local search stop at this limit (fewer or less improved candidates are then "
                                         "voted on; the result's votes say so).")
    planner: Literal["cbs", "ecbs"] = Field("cbs", description="Path planner per round (rounds) or per joint event "
                                            "(continuous): optimal CBS or bounded-suboptimal ECBS.")
    w: float = Field(1.2, ge=1, le=100, allow_inf_nan=False,
                     description="ECBS suboptimality weight (planner ecbs, and the fallback of cbs).")
    time_limit_s: float = Field(60.0, gt=0, le=86_400, allow_inf_nan=False,
                                description="One time limit (seconds) for the path stage, shared by the rounds: "
                                "each round gets what remains. The CLI and the worker default it to "
                                "HVBTA_PLAN_TIME_LIMIT_SECONDS.")
    fallback_to_ecbs: bool = Field(True, description="A round whose search times out is tried again: CBS with ECBS(w), "
                                   "then ECBS with 1.5·w and 3·w (each but the last gets half of the time that "
                                   "remains); the round's bound says what its paths guarantee.")
    cbs_time_share: float = Field(0.5, gt=0, le=1, allow_inf_nan=False,
                                  description="With the fallback on: the share of the round's part of the remaining "
                                  "time (what remains ÷ the rounds left) its CBS may use before ECBS; continuous, "
                                  "joint coordination: the share of an event's part (what remains ÷ the tasks left) "
                                  "the joint search may use before the prioritized fallback.")
    llm: bool = Field(True, description="Use the LLM stage and the adjudicator when they are configured; "
                      "false: never (undetermined cells keep the flagged fallback).")
    explain_cells: bool = Field(True, description="Include the per-cell explanations in the result's suitability section.")

    def assign_options(self) -> AssignOptions:
        """The assignment stage's options (the AssignOptions fields of this model)."""
        return AssignOptions(**{name: getattr(self, name) for name in AssignOptions.model_fields})


@runtime_checkable
class LLMStage(Protocol):
    """The LLM stage's hook (paper III.C): score the cells the rules cannot judge.

    ``score`` receives the scenario and the rules' matrix and returns the new matrix
    (typically ``matrix.with_llm_scores(answers)``: same robots and tasks) and a JSON-ready
    report (model, calls, cache hits, errors…), stored under the result's ``llm.report``.
    A stage may also have ``final_report() -> dict``: called after the assignment stage
    (so it can count the adjudicator's calls too), its answer replaces ``llm.report``.
    """

    def score(self, scenario: Scenario, matrix: SuitabilityMatrix) -> tuple[SuitabilityMatrix, dict[str, Any]]: ...


class PlanCancelled(Exception):
    """The plan was cancelled (``cancel()`` returned true); ``stage`` and ``round`` say where."""

    def __init__(self, stage: str, round: int | None = None):
        self.stage = stage
        self.round = round
        where = f"{stage}, round {round}" if round is not None else stage
        super().__init__(f"plan cancelled during {where}")


# --------------------------------------------------------------------------- the result


@dataclass
class PlanResult:
    """A finished plan (succeeded or failed); :meth:`to_json` is the plan result document."""

    status: str
    options: PlanOptions
    matrix: SuitabilityMatrix
    llm: dict[str, Any]
    assignment: AssignmentResult | ContinuousAssignment
    unassigned_tasks: list[dict[str, str]]
    paths: PathPlan | ContinuousPaths
    validation: Validation | None
    error: dict[str, Any] | None
    stage_seconds: dict[str, float] = field(default_factory=dict)
    times: dict[str, Any] = field(default_factory=dict)

    @property
    def succeeded(self) -> bool:
        return self.status == "succeeded"

    def metrics(self) -> dict[str, Any]:
        """Suitability totals, sum of costs, makespan, stage timings, per-round search figures."""
        m = self.assignment.metrics()
        p = self.paths
        o = self.options
        m["stage_seconds"] = {k: round(v, 4) for k, v in self.stage_seconds.items()}
        m["schedule_mode"] = o.schedule
        m["sum_of_costs"] = p.sum_of_costs if self.succeeded else None
        m["makespan"] = p.makespan if self.succeeded else None
        m.update(self.times if self.succeeded else {})
        search: dict[str, Any] = {"planner": o.planner, "w": o.w, "time_limit_s": o.time_limit_s,
                                  "fallback_to_ecbs": o.fallback_to_ecbs}
        if isinstance(p, ContinuousPaths):
            search.update(p.search_json())
            search["rounds"] = []
        else:
            search["rounds"] = [r.to_json() for r in p.rounds]
        m["search"] = search
        m["validation"] = self.validation.to_json() if self.validation is not None else None
        return m

    def to_json(self) -> dict[str, Any]:
        """The plan result document, JSON-ready.

        ``status``, ``error``, ``options``, ``suitability``, ``llm``, ``votes``, ``assignment``,
        ``unassigned_tasks``, ``unassigned_robots``, ``skipped_tasks``, ``schedule``
        (``[{task, robot, round, start, end, location}]``), ``paths`` (``{robot: [[x, y, t], …]}``
        for every robot) and ``metrics``. A failed plan has an empty schedule and no paths.
        """
        body = self.assignment.to_json()
        ok = self.succeeded
        return {
            "status": self.status,
            "error": self.error,
            "options": self.options.model_dump(mode="json"),
            "suitability": self.matrix.to_json(cells=self.options.explain_cells),
            "llm": self.llm,
            "votes": body["votes"],
            "assignment": body["assignment"],
            "unassigned_tasks": self.unassigned_tasks,
            "assignment_reasons": body.get("assignment_reasons", []),
            "unassigned_robots": body["unassigned_robots"],
            "skipped_tasks": body["skipped_tasks"],
            "schedule": [s.to_json() for s in self.paths.schedule] if ok else [],
            "paths": self.paths.paths_json() if ok else {},
            "metrics": self.metrics(),
        }


# --------------------------------------------------------------------------- progress


class _Progress:
    """Overall fraction from the stage weights; never decreasing."""

    def __init__(self, sink: Callable[[dict[str, Any]], None] | None):
        self.sink = sink
        self.base = {s: sum(STAGE_WEIGHTS[t] for t in STAGES[:k]) for k, s in enumerate(STAGES)}
        self.last = 0.0

    def emit(self, stage: str, event: str, within: float = 0.0, **extra: Any) -> None:
        if self.sink is None:
            return
        frac = min(1.0, self.base[stage] + STAGE_WEIGHTS[stage] * min(max(within, 0.0), 1.0))
        self.last = max(self.last, frac)
        self.sink({"stage": stage, "fraction": round(self.last, 4), "event": event, **extra})


def _poll(cancel: Callable[[], bool] | None, stage: str, round: int | None = None) -> None:
    if cancel is not None and cancel():
        raise PlanCancelled(stage, round)


# --------------------------------------------------------------------------- stages


def path_grid(scenario: Scenario) -> Grid:
    """The grid robots move on: the site with every offline robot's cell blocked."""
    offline = [tuple(r.start) for r in scenario.robots if r.status != "available"]
    return Grid(scenario.site.width, scenario.site.height, [*scenario.site.obstacles, *offline])


def _llm_stage(scenario: Scenario, matrix: SuitabilityMatrix, stage: LLMStage | None, enabled: bool,
               adjudicator: Adjudicator | None) -> tuple[SuitabilityMatrix, dict[str, Any]]:
    undetermined = int(matrix.undetermined.sum())
    info: dict[str, Any] = {"enabled": enabled, "used": False, "undetermined_cells": undetermined,
                            "adjudicator": bool(enabled and adjudicator is not None)}
    if not enabled:
        info["reason"] = "turned off (options.llm = false): undetermined cells keep the rules' flagged fallback"
        return matrix, info
    if stage is None:
        info["reason"] = "no LLM stage configured: undetermined cells keep the rules' flagged fallback"
        return matrix, info
    try:
        out = stage.score(scenario, matrix)
    except PlanCancelled:
        raise
    except Exception as exc:  # noqa: BLE001 - the LLM failing must not lose the plan: keep the fallback
        info["error"] = f"{type(exc).__name__}: {exc}"
        info["reason"] = "the LLM stage failed: undetermined cells keep the rules' flagged fallback"
        return matrix, info
    if not (isinstance(out, tuple) and len(out) == 2 and isinstance(out[0], SuitabilityMatrix)
            and isinstance(out[1], Mapping)):
        raise TypeError(f"llm stage: score() must return (SuitabilityMatrix, dict), got {type(out).__name__}")
    new, report = out
    if new.robots != matrix.robots or new.tasks != matrix.tasks:
        raise ValueError("llm stage: the returned matrix has other robots or tasks than the scenario's")
    info["used"] = True
    info["report"] = dict(report)
    info["llm_cells"] = int((new.source == SuitabilityMatrix.SOURCES.index("llm")).sum())
    return new, info


def _final_llm_report(stage: LLMStage | None, info: dict[str, Any]) -> None:
    """Replace ``info["report"]`` by the stage's ``final_report()`` if it has one (and was used)."""
    final = getattr(stage, "final_report", None)
    if not info.get("used") or not callable(final):
        return
    try:
        report = final()
    except Exception as exc:  # noqa: BLE001 - the report failing must not lose the plan
        info["report_error"] = f"{type(exc).__name__}: {exc}"
        return
    if isinstance(report, Mapping):
        info["report"] = dict(report)


def _unassigned_tasks(scenario: Scenario, result: AssignmentResult | ContinuousAssignment) -> list[dict[str, str]]:
    """The assignment's unassigned tasks, with the offline robot named where one holds the task's cell."""
    offline = {tuple(r.start): r.name for r in scenario.robots if r.status != "available"}
    where = {t.name: tuple(t.location) for t in scenario.tasks}
    out = []
    for entry in result.unassigned_tasks:
        holder = offline.get(where[entry["task"]])
        if holder is not None:
            entry = {**entry, "reason": f"{entry['reason']}; its cell {list(where[entry['task']])} is occupied "
                     f"by offline robot '{holder}'"}
        out.append(entry)
    return out


def run_plan(
    scenario: Scenario,
    options: PlanOptions | None = None,
    *,
    llm: LLMStage | None = None,
    adjudicator: Adjudicator | None = None,
    progress: Callable[[dict[str, Any]], None] | None = None,
    cancel: Callable[[], bool] | None = None,
    matcher: Matcher | None = None,
) -> PlanResult:
    """Run the whole pipeline on a validated ``scenario`` (see the module docstring).

    ``matcher`` (for the evaluation's baselines) is passed to
    :func:`~app.engine.assignment.assign`: it chooses each round's assignment instead of the
    candidates and the vote, under the same round rules, and the path stage plans those rounds.

    Deterministic for the same scenario and options (``seed``) except the timings, and
    except which rounds time out when the time limit is tight. Raises
    :class:`PlanCancelled` when ``cancel()`` says so, TypeError for arguments of the wrong
    kind; every other outcome is a :class:`PlanResult`.
    """
    if not isinstance(scenario, Scenario):
        raise TypeError(f"scenario: expected a validated Scenario (profiles.load_scenario), got {type(scenario).__name__}")
    options = PlanOptions() if options is None else options
    if not isinstance(options, PlanOptions):
        raise TypeError(f"options: expected PlanOptions, got {type(options).__name__}")
    for name, fn in (("progress", progress), ("cancel", cancel), ("adjudicator", adjudicator), ("matcher", matcher)):
        if fn is not None and not callable(fn):
            raise TypeError(f"{name}: must be callable, got {type(fn).__name__}")
    if llm is not None and not isinstance(llm, LLMStage):
        raise TypeError(f"llm: must have a score(scenario, matrix) method, got {type(llm).__name__}")
    clock = time.perf_counter
    started = clock()
    seconds: dict[str, float] = {}
    bar = _Progress(progress)

    _poll(cancel, "suitability")
    bar.emit("suitability", "start")
    t0 = clock()
    matrix = compute_suitability(scenario)
    seconds["suitability"] = clock() - t0
    bar.emit("suitability", "end", 1.0)

    _poll(cancel, "llm")
    bar.emit("llm", "start")
    t0 = clock()
    matrix, llm_info = _llm_stage(scenario, matrix, llm, options.llm, adjudicator)
    seconds["llm"] = clock() - t0
    bar.emit("llm", "end", 1.0)

    _poll(cancel, "assignment")
    bar.emit("assignment", "start")
    t0 = clock()
    grid = path_grid(scenario)
    result: AssignmentResult | ContinuousAssignment
    if options.schedule == "rounds" or matcher is not None:
        result = assign(scenario, matrix, options.assign_options(), adjudicator if options.llm else None, grid=grid,
                        matcher=matcher)
    else:
        result = assign_continuous(
            scenario, matrix, grid, method=options.method, quality_floor=options.quality_floor,
            params=options.voting_params(), adjudicator=adjudicator if options.llm else None,
            adjudication_margin=options.adjudication_margin, time_limit_s=options.schedule_time_limit_s,
            seed=options.seed)
    seconds["assignment"] = clock() - t0
    for key in ("travel", "candidates", "voting"):
        seconds[key] = result.stage_seconds.get(key, 0.0)
    _final_llm_report(llm, llm_info)
    bar.emit("assignment", "end", 1.0)

    _poll(cancel, "paths")
    bar.emit("paths", "start")
    t0 = clock()
    robots = scenario.robots
    plan: PathPlan | ContinuousPaths
    if isinstance(result, ContinuousAssignment):
        total_tasks = max(result.problem.m, 1)

        def on_events(event: dict[str, Any]) -> None:
            info = dict(event)
            kind = info.pop("event")
            bar.emit("paths", kind, info.get("done", 0) / total_tasks, **info)

        plan = plan_continuous_paths(
            scenario, grid, result, coordination=options.coordination, joint_max_robots=options.joint_max_robots,
            planner=options.planner, w=options.w, fallback=options.fallback_to_ecbs, joint_share=options.cbs_time_share,
            time_limit_s=options.time_limit_s,
            cancel=cancel, progress=on_events if progress is not None else None)
        problem = result.problem
    else:
        plan = _round_paths(scenario, grid, result, options, cancel, bar if progress is not None else None)
        problem = None
    seconds["paths"] = clock() - t0
    failure: PathFailure | None = plan.failure
    if failure is not None and failure.kind == "cancelled":
        raise PlanCancelled("paths", failure.round)
    error = failure.to_json() if failure is not None else None
    validation = None
    times: dict[str, Any] = {}
    if failure is None:
        t0 = clock()
        site_grid = Grid.from_site(scenario.site)
        validation = (validate_paths(site_grid, [r.start for r in robots], [line[-1] for line in plan.timelines],
                                     plan.timelines, [r.name for r in robots]) if robots else Validation())
        if isinstance(plan, ContinuousPaths):
            validation.problems.extend(check_schedule(scenario, plan))
        seconds["validation"] = clock() - t0
        if not validation.ok:  # never serve paths that collide
            error = {"stage": "paths", "round": None, "kind": "invalid",
                     "message": "the joined paths fail the independent validator: " + "; ".join(validation.problems[:5]),
                     "robot": None, "cell": None}
        else:
            if problem is None:
                problem = ScheduleProblem.build(scenario, participants(scenario, matrix, grid), grid)
            times = plan_metrics(problem, [r.name for r in robots], plan.timelines,
                                 [s.to_json() for s in plan.schedule], plan.makespan)
    seconds["total"] = clock() - started
    bar.emit("paths", "end", 1.0)
    return PlanResult(
        status="failed" if error else "succeeded", options=options, matrix=matrix, llm=llm_info, assignment=result,
        unassigned_tasks=_unassigned_tasks(scenario, result), paths=plan, validation=validation, error=error,
        stage_seconds=seconds, times=times,
    )


def _round_paths(scenario: Scenario, grid: Grid, result: AssignmentResult, options: PlanOptions,
                 cancel: Callable[[], bool] | None, bar: _Progress | None) -> PathPlan:
    """The rounds' path stage: one MAPF instance per round, joined in time."""
    robots, tasks = scenario.robots, scenario.tasks
    rounds = [[Job(i, tasks[j].name, (int(tasks[j].location[0]), int(tasks[j].location[1])), tasks[j].duration)
               for i, j in rnd.pairs] for rnd in result.rounds]
    n_rounds = max(len(rounds), 1)

    def on_paths(event: dict[str, Any]) -> None:
        assert bar is not None
        info = dict(event)
        kind = info.pop("event")
        done = info["round"] + (1 if kind == "round_end" else 0)
        bar.emit("paths", kind, done / n_rounds, **info)

    plan = plan_paths(
        grid, [r.name for r in robots], [tuple(r.start) for r in robots],
        [i for i, r in enumerate(robots) if r.status == "available"], rounds,
        planner=options.planner, w=options.w, time_limit_s=options.time_limit_s,
        fallback_to_ecbs=options.fallback_to_ecbs, cbs_time_share=options.cbs_time_share,
        cancel=cancel, progress=on_paths if bar is not None else None,
    )
    types = {t.name: t.type for t in tasks}
    deps = {t.name: t.depends_on for t in tasks}
    ends = {s.task: s.end for s in plan.schedule}
    plan.schedule = [replace(s, type=types[s.task], release=max((ends[d] for d in deps[s.task] if d in ends), default=0))
                     for s in plan.schedule]
    return plan


__all__ = [
    "STAGES",
    "STAGE_WEIGHTS",
    "STATUSES",
    "LLMStage",
    "PlanCancelled",
    "PlanOptions",
    "PlanResult",
    "path_grid",
    "run_plan",
]
