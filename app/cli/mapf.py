"""``hvbta mapf``: solve a MAPF instance, or check a schedule independently.

Exit codes of ``solve``: 0 solved (optimal or bounded), 3 timeout, 4 infeasible,
2 bad input (the message names the option or the field). ``check``: 0 valid,
1 invalid, 2 bad input.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import Any

import click

from app.cli import SuggestingGroup
from app.cli.paths import OutputFile
from app.cli.progress import Progress

EXIT_TIMEOUT, EXIT_INFEASIBLE = 3, 4


def _scenario_document(file: str) -> bool:
    """Whether ``file`` is an HVBTA scenario document (a site with robots and tasks), not a MAPF instance."""
    from app.engine.mapf.formats import load_structured

    try:
        data = load_structured(Path(file).read_text(encoding="utf-8"), file)
    except Exception:  # noqa: BLE001 - not readable as JSON or YAML: not a scenario either
        return False
    return isinstance(data, dict) and isinstance(data.get("site"), dict) and ("robots" in data or "tasks" in data)


def _load(file: str, scen: str | None, agents: int | None):
    from app.engine.mapf.formats import FormatError
    from app.engine.mapf.instance import load_instance

    try:
        return load_instance(file, scen=scen, agents=agents)
    except FormatError as exc:
        if _scenario_document(file):
            raise click.BadParameter(f"{file} is a scenario document (a site with robots and tasks), not a MAPF instance: "
                                     f"plan it with `hvbta plan {file}` (assignment and paths), or give a "
                                     "libMultiRobotPlanning YAML or a MovingAI .map with --scen", param_hint="FILE") from None
        raise click.BadParameter(str(exc), param_hint="FILE / --scen / --agents") from None


def _option_value(text: str) -> Any:
    low = text.strip().lower()
    if low in ("true", "yes", "on"):
        return True
    if low in ("false", "no", "off"):
        return False
    try:
        return int(text)
    except ValueError:
        return text.strip()


def _parse_options(pairs: tuple[str, ...]) -> dict[str, Any] | None:
    if not pairs:
        return None
    out: dict[str, Any] = {}
    for pair in pairs:
        key, sep, value = pair.partition("=")
        if not sep or not key.strip():
            raise click.BadParameter(f"{pair!r}: expected NAME=VALUE, e.g. heuristic=cg or bypass=false", param_hint="--option")
        out[key.strip()] = _option_value(value)
    return out


def _write(path: str, data: dict) -> None:
    text = json.dumps(data, indent=2) if path.endswith(".json") else _yaml(data)
    Path(path).write_text(text, encoding="utf-8")


def _yaml(data: dict) -> str:
    from app.engine import yaml12

    return yaml12.dump(data, sort_keys=False, default_flow_style=None, width=120)


@click.group(cls=SuggestingGroup)
def mapf() -> None:
    """Multi-agent path finding: optimal CBS, bounded-suboptimal ECBS, and an independent checker."""


@mapf.command()
@click.argument("file", type=click.Path(dir_okay=False))
@click.option("--scen", type=click.Path(dir_okay=False), help="MovingAI .scen for a .map FILE.")
@click.option("--agents", type=click.IntRange(min=1), help="Use the first N agents.")
@click.option("--algo", type=click.Choice(["cbs", "ecbs"]), default="cbs", show_default=True)
@click.option("--w", "w", type=click.FloatRange(min=1.0), default=1.2, show_default=True, help="ECBS suboptimality weight.")
@click.option("--time-limit", type=click.FloatRange(min=0, min_open=True), default=None,
              help="Seconds (default: HVBTA_PLAN_TIME_LIMIT_SECONDS, 60).")
@click.option("--node-limit", type=click.IntRange(min=1), default=None, help="High-level node expansions.")
@click.option("--option", "option_pairs", multiple=True, metavar="NAME=VALUE",
              help="Switch an improvement, e.g. --option heuristic=cg --option bypass=false (repeatable).")
@click.option("--format", "fmt", type=click.Choice(["json", "yaml"]), default="json", show_default=True)
@click.option("--schedule", "schedule_file", type=OutputFile(),
              help="Also write the libMultiRobotPlanning schedule here (.yaml or .json).")
@click.option("--quiet", is_flag=True, help="No progress bar on the terminal.")
def solve(file, scen, agents, algo, w, time_limit, node_limit, option_pairs, fmt, schedule_file, quiet) -> None:
    """Solve FILE (libMultiRobotPlanning YAML, or a MovingAI .map with --scen) and print the result."""
    from app.config import get_settings
    from app.engine.mapf.instance import MapfInputError
    from app.engine.mapf.solver import solve as run

    inst = _load(file, scen, agents)
    options = _parse_options(option_pairs)
    limit = time_limit if time_limit is not None else get_settings().plan_time_limit_seconds

    def progress(info: dict) -> None:
        bar.fraction(info["elapsed_s"] / limit, f"{info['nodes_expanded']:,} nodes expanded · {info['open']:,} open · "
                                                f"lower bound {info['lower_bound']}")

    try:
        with Progress(f"{algo} (time limit {limit:g} s)", total=None, enabled=False if quiet else None) as bar:
            result = run(inst.grid, inst.starts, inst.goals, algo=algo, w=w, time_limit_s=limit, node_limit=node_limit,
                         options=options, names=inst.names, progress=progress if bar.enabled else None)
    except MapfInputError as exc:
        raise click.BadParameter(str(exc), param_hint="--option" if str(exc).startswith("options") else "FILE") from None
    click.echo(result.dumps(fmt))
    if schedule_file and result.paths is not None:
        _write(schedule_file, result.to_schedule())
    if result.status == "timeout":
        sys.exit(EXIT_TIMEOUT)
    if result.status == "infeasible":
        sys.exit(EXIT_INFEASIBLE)


@mapf.command()
@click.argument("instance", type=click.Path(dir_okay=False))
@click.argument("schedule", type=click.Path(dir_okay=False))
@click.option("--scen", type=click.Path(dir_okay=False), help="MovingAI .scen for a .map INSTANCE.")
@click.option("--agents", type=click.IntRange(min=1), help="Use the first N agents.")
@click.option("--format", "fmt", type=click.Choice(["text", "json"]), default="text", show_default=True)
def check(instance, schedule, scen, agents, fmt) -> None:
    """Check SCHEDULE (libMultiRobotPlanning shape) against INSTANCE, independently of the solvers.

    Verifies start and goal, unit moves, obstacles, vertex and swap conflicts, with
    agents staying on their goals; prints the sum of costs and the makespan.
    """
    from app.engine.mapf.formats import FormatError, load_structured, parse_schedule
    from app.engine.mapf.validate import Validation, validate_paths

    inst = _load(instance, scen, agents)
    try:
        text = Path(schedule).read_text(encoding="utf-8")
    except OSError as exc:
        raise click.BadParameter(f"{schedule}: cannot be read ({exc.strerror})", param_hint="SCHEDULE") from None
    try:
        steps = parse_schedule(load_structured(text, schedule))
    except FormatError as exc:
        raise click.BadParameter(str(exc), param_hint="SCHEDULE") from None
    missing = [n for n in inst.names if n not in steps]
    extra = [n for n in steps if n not in set(inst.names)]
    if missing or extra:
        report = Validation(problems=[f"schedule has no path for agent {n}" for n in missing]
                            + [f"schedule has a path for {n}, which is not an agent of the instance" for n in extra])
    else:
        report = validate_paths(inst.grid, inst.starts, inst.goals, [steps[n] for n in inst.names], inst.names)
    if fmt == "json":
        click.echo(json.dumps(report.to_json(), indent=2))
    elif report.ok:
        click.echo(f"valid: {len(inst.names)} agents, sum of costs {report.sum_of_costs}, makespan {report.makespan}")
    else:
        click.echo(f"invalid: {len(report.problems)} problem(s)")
        for problem in report.problems:
            click.echo(f"  - {problem}")
    if not report.ok:
        sys.exit(1)
