"""``hvbta plan SCENARIO``: the whole pipeline offline — suitability, votes, assignment, paths.

Prints the plan result document (``--format json``, the same document the API serves) or
a readable summary (``--format table``); a progress bar on stderr when it is a terminal
(whatever the format, and with ``--out``). Exit codes: 0 the
plan succeeded, 1 it failed (no paths for a round: the document is still written, the
reason goes to stderr), 2 bad input (the message names the option, the field or the
``HVBTA_*`` variable).

With ``HVBTA_LLM_MODEL`` set (and no ``--no-llm``) the LLM stage and the adjudicator come
from :func:`app.llm.setup.llm_hooks`; answers are cached in the settings' database when it
exists and is migrated (otherwise a note on stderr says why they are not).
"""

from __future__ import annotations

import json
import sys
from typing import Any

import click
from pydantic import ValidationError

from app.cli.inputs import options_from, scenario_from_file
from app.cli.paths import OutputFile
from app.cli.progress import Progress, pipeline_text
from app.engine.assignment import DECISIONS
from app.engine.pipeline import PlanOptions, PlanResult, run_plan
from app.engine.schedule.rounds import PLANNERS
from app.llm.stage import report_summary

EXIT_FAILED = 1

_OPTION_FLAGS = {
    "method": "--method", "planner": "--planner", "w": "--w", "time_limit_s": "--time-limit", "seed": "--seed",
    "adjudication_margin": "HVBTA_LLM_ADJUDICATION_MARGIN", "schedule": "--schedule", "coordination": "--coordination",
    "schedule_time_limit_s": "--schedule-time-limit",
}


def _rows(header: list[str], rows: list[list[str]], indent: str = "  ") -> list[str]:
    widths = [max(len(x) for x in col) for col in zip(header, *rows)]
    return [indent + "  ".join(x.ljust(w) for x, w in zip(r, widths)).rstrip() for r in [header, *rows]]


def table(result: PlanResult) -> str:
    """A readable summary of a plan: outcome, assignment schedule, per-round search, what was left out."""
    doc = result.to_json()
    m = doc["metrics"]
    lines: list[str] = []
    if result.succeeded and m["schedule_mode"] == "continuous":
        lb = m["lower_bound"]
        lines.append(f"Plan succeeded: continuous schedule, makespan {m['makespan']} (lower bound {lb['value']}, "
                     f"× {m['makespan_ratio'] or 1:.3f}), utilisation {m['utilisation']:.1%}; total suitability "
                     f"{m['total_suitability']:.4f} = {m['quality']:.4f} × the rounds' optimum")
    elif result.succeeded:
        lines.append(f"Plan succeeded: {m['rounds']} round(s), makespan {m['makespan']}, sum of costs {m['sum_of_costs']}; "
                     f"total suitability {m['total_suitability']:.4f} = {m['quality']:.4f} × the rounds' optima")
    else:
        lines.append(f"Plan FAILED: {doc['error']['message']}")
    st = m["stage_seconds"]
    lines.append("Stages: " + ", ".join(f"{k} {st[k]:.3f} s" for k in ("suitability", "llm", "assignment", "paths") if k in st))
    llm = doc["llm"]
    if llm["used"]:
        lines.append("LLM: " + report_summary(llm.get("report", {})))
    else:
        lines.append(f"LLM: {llm.get('reason', 'not used')}" + (f" ({llm['error']})" if llm.get("error") else ""))
    if m["schedule_mode"] == "continuous" and doc["votes"]["rounds"]:
        lines += ["", *_vote_lines(doc["votes"]["rounds"][0])]
    if doc["schedule"] and m["schedule_mode"] == "continuous":
        lines += ["", "Schedule (as carried out on the paths)"]
        lines += _rows(["arrives", "start", "end", "robot", "task", "cell"],
                       [[str(s["arrival"]), str(s["start"]), str(s["end"]), s["robot"], s["task"], str(s["location"])]
                        for s in doc["schedule"]])
    elif doc["schedule"]:
        lines += ["", "Schedule"]
        lines += _rows(["round", "start", "end", "robot", "task", "cell"],
                       [[str(s["round"]), str(s["start"]), str(s["end"]), s["robot"], s["task"], str(s["location"])]
                        for s in doc["schedule"]])
    elif doc["assignment"]:
        lines += ["", "Assignment (no schedule: the plan failed)"]
        lines += [f"  {robot}: {' → '.join(tasks)}" for robot, tasks in doc["assignment"].items()]
    search = m["search"]
    if m["schedule_mode"] == "continuous" and "events" in search:
        lines += ["", f"Paths: {search['mode']} coordination, {search['events']} re-planning events, "
                  f"{search['fallbacks']} fallbacks, {search['parked']} robots parked, {search['runtime_s']:.3f} s"]
    rounds = search["rounds"]
    if rounds:
        lines += ["", f"Paths per round (planner {m['search']['planner']}, time limit {m['search']['time_limit_s']:g} s)"]

        def fmt(x: Any) -> str:
            return "–" if x is None else str(x)

        lines += _rows(["round", "start", "end", "agents", "tasks", "algo", "status", "nodes", "lower", "bound",
                        "seconds", "fallback", "parked"],
                       [[str(r["round"]), fmt(r["start"]), fmt(r["end"]), str(r["agents"]), str(r["tasks"]), fmt(r["algo"]),
                         fmt(r["status"]), fmt(r["nodes_expanded"]), fmt(r["lower_bound"]), fmt(r["bound"]),
                         fmt(r["runtime_s"]), "yes" if r["fallback"] else "", str(len(r["parked"])) if r["parked"] else ""]
                        for r in rounds])
    if doc["unassigned_tasks"]:
        lines += ["", "Unassigned tasks"] + [f"  {u['task']}: {u['reason']}" for u in doc["unassigned_tasks"]]
    if doc["unassigned_robots"]:
        lines += ["", "Unassigned robots"] + [f"  {u['robot']}: {u['reason']}" for u in doc["unassigned_robots"]]
    return "\n".join(lines)


def _vote_lines(entry: dict[str, Any]) -> list[str]:
    """The continuous plan's vote: every candidate schedule, each method's ranking (ties as ties), the decision."""
    out = ["Candidate schedules"]
    out += _rows(["id", "makespan", "suitability", "travel", "generators"],
                 [[f"#{c['id']}", str(c["makespan"]), f"{c['total_suitability']:.3f}", str(c["travel"]),
                   ", ".join(c["generators"])] for c in entry["candidates"]])
    out += ["", "Votes"]
    out += _rows(["method", "ranking"], [[name, res["ranking_text"]] for name, res in entry["methods"].items()]
                 + [["hybrid", entry["hybrid"]["ranking_text"]]])
    h = entry["hybrid"]
    out.append(f"  agreement {h['agreement']:.0%} ({len(h['agreeing'])} of {len(entry['methods'])} methods rank the "
               f"winner first or tied first)")
    out += ["", entry["explanation"]["summary"]]
    return out


def _llm_hooks(settings: Any, *, enabled: bool) -> tuple[Any, Any, Any]:
    """The LLM stage, the adjudicator and the cache's database engine (all None without a model)."""
    if not enabled or not settings.llm_enabled:
        return None, None, None
    from app.llm.database import cache_engine
    from app.llm.setup import LLMSettingsError, llm_hooks

    engine, why_not = cache_engine(settings)
    if why_not:
        click.echo(f"note: LLM answers are not cached between plans: {why_not}", err=True)
    try:
        stage, adjudicator = llm_hooks(settings, engine)
    except LLMSettingsError as exc:
        if engine is not None:
            engine.dispose()
        raise click.UsageError(str(exc)) from None
    return stage, adjudicator, engine


@click.command("plan")
@click.argument("scenario", type=click.Path(exists=True, dir_okay=False))
@click.option("--method", type=click.Choice(DECISIONS), default="hybrid", show_default=True,
              help="Decide each round by the hybrid vote, one of the six methods, or the optimum.")
@click.option("--schedule", "schedule_mode", type=click.Choice(["continuous", "rounds"]), default="continuous",
              show_default=True, help="continuous: each robot on its own timeline (candidate schedules, voted on); "
              "rounds: the paper's synchronous assignment rounds.")
@click.option("--coordination", type=click.Choice(["auto", "joint", "prioritized"]), default="auto", show_default=True,
              help="Continuous schedule: re-plan every robot together (joint, CBS/ECBS) or one at a time around the "
              "others (prioritized, SIPP) when goals change; auto: joint up to 50 robots.")
@click.option("--schedule-time-limit", type=float, default=30.0, show_default=True,
              help="Continuous schedule: seconds for the candidate schedules and their local search.")
@click.option("--planner", type=click.Choice(PLANNERS), default="cbs", show_default=True,
              help="Path planner per round, or per joint re-planning: optimal CBS or bounded-suboptimal ECBS.")
@click.option("--w", type=float, default=1.2, show_default=True, help="ECBS suboptimality weight (≥ 1).")
@click.option("--time-limit", type=float, default=None,
              help="Seconds for the whole path stage, shared by the rounds [default: HVBTA_PLAN_TIME_LIMIT_SECONDS, 60].")
@click.option("--seed", type=int, default=0, show_default=True, help="Seed of the perturbed candidates.")
@click.option("--no-ecbs-fallback", is_flag=True, help="With --planner cbs: fail a round whose CBS times out.")
@click.option("--no-llm", is_flag=True, help="Never use the LLM stage (undetermined cells keep the fallback).")
@click.option("--no-cells", is_flag=True, help="Leave the per-cell explanations out of the suitability section.")
@click.option("--format", "fmt", type=click.Choice(["json", "table"]), default="json", show_default=True)
@click.option("--out", type=OutputFile(), default=None, help="Write to this file.")
def plan(scenario: str, schedule_mode: str, coordination: str, schedule_time_limit: float, method: str, planner: str,
         w: float, time_limit: float | None, seed: int, no_ecbs_fallback: bool, no_llm: bool, no_cells: bool, fmt: str,
         out: str | None) -> None:
    """Plan SCENARIO (.json, .yaml): who does which task, when, and every robot's collision-free path.

    Runs the pipeline in-process: suitability matrix, the LLM stage (when HVBTA_LLM_MODEL
    is set; otherwise undetermined cells get the documented, flagged fallback), the vote over
    candidate schedules, and every robot's path through its tasks (or, with --schedule
    rounds, voting in rounds and one MAPF instance per round). The JSON is the plan result
    the API serves.
    """
    from app.config import get_settings

    try:
        settings = get_settings()
    except ValidationError as exc:
        raise click.UsageError("; ".join(f"HVBTA_{str(e['loc'][0]).upper()}: {e['msg']}"
                                         for e in exc.errors(include_url=False))) from None
    values = {"schedule": schedule_mode, "coordination": coordination, "schedule_time_limit_s": schedule_time_limit,
              "method": method, "planner": planner, "w": w, "seed": seed,
              "time_limit_s": settings.plan_time_limit_seconds if time_limit is None else time_limit,
              "fallback_to_ecbs": not no_ecbs_fallback, "llm": not no_llm, "explain_cells": not no_cells,
              "adjudication_margin": settings.llm_adjudication_margin}
    options = options_from(PlanOptions, values, _OPTION_FLAGS)
    sc = scenario_from_file(scenario, max_grid_side=settings.max_grid_cells_per_side)
    stage, adjudicator, engine = _llm_hooks(settings, enabled=not no_llm)
    try:
        with Progress("plan", total=None) as bar:  # on a terminal's stderr, whatever --format and --out
            result = run_plan(sc, options, llm=stage, adjudicator=adjudicator,
                              progress=(lambda event: bar.fraction(event["fraction"], pipeline_text(event))) if bar.enabled else None)
    finally:
        if engine is not None:
            engine.dispose()
    text = json.dumps(result.to_json(), ensure_ascii=False) if fmt == "json" else table(result)
    if out:
        with open(out, "w", encoding="utf-8") as fh:
            fh.write(text + "\n")
    else:
        sys.stdout.write(text + "\n")
    if not result.succeeded:
        click.echo(f"plan failed: {result.error['message'] if result.error else 'unknown'}", err=True)
        sys.exit(EXIT_FAILED)
