"""``hvbta bench eval``: HVBTA against the baselines on generated construction sites.

The headline (``--schedule``, on by default) is plans over time: every scenario and a work
package of dependency chains per size, planned with the continuous schedule against the
list-scheduling dispatcher, the rounds and (small sites) CP-SAT (:mod:`app.bench.schedule`),
written to ``schedule.csv`` and at the top of the report.

Then the assignment methods, in the paper's rounds: for every size (``ROBOTSxTASKS``) and seed, one scenario from
:func:`app.engine.scenarios.generate` (with a share of free-text tasks), planned whole —
suitability → assignment in rounds → CBS paths — by every method of
:data:`app.engine.evaluation.METHODS` with the LLM stage off (free-text cells keep the keyword
fallback); then the hybrid once more with the LLM stage and the adjudicator against the
tests' local OpenAI-compatible server (``tests/llm/fake_llm.py``, so it needs a checkout),
whose canned model scores a robot 0.75–0.95 when it meets the fixed requirements of the
archetype the free-text task stands for and 0 otherwise. Writes ``runs.csv`` (one row per
plan), ``llm.csv`` (one row per scenario; only with the LLM comparison on), ``schedule.csv``, ``README.md`` (the
report, the exact command and seeds at the top) and PNG plots to ``--out`` (default
``var/evaluation``; the committed report is made with ``--out docs/evaluation``), and prints the summary table. Deterministic
per seed except the timings. Offline: the LLM server is local.
"""

from __future__ import annotations

import os
import shlex
import sys
import tempfile
import time
import zlib
from pathlib import Path
from typing import Any

import click

from app.bench.assign import parse_sizes
from app.bench.llm import _server_module

QUICK_SIZES, QUICK_SEEDS = "10x20,20x40", "1,2"
FULL_SIZES, FULL_SEEDS = "10x20,30x60,60x120,100x200", "1,2,3"
LLM_MODEL = "openai/gpt-4o-mini"
DEFAULT_OUT = Path("var/evaluation")


def parse_size_list(text: str) -> list[tuple[int, int]]:
    """:func:`app.bench.assign.parse_sizes` plus: at least one size, no size twice, at most 1000
    robots and 2000 tasks; raises click.BadParameter."""
    if not text.strip():
        raise click.BadParameter("give at least one size", param_hint="--sizes")
    sizes = parse_sizes(text)
    repeated = sorted({s for s in sizes if sizes.count(s) > 1})
    if repeated:
        raise click.BadParameter(f"{', '.join(f'{r}x{t}' for r, t in repeated)} given more than once "
                                 "(sizes must be distinct)", param_hint="--sizes")
    if any(t > 2000 or r > 1000 for r, t in sizes):
        raise click.BadParameter("at most 1000 robots and 2000 tasks (every method plans CBS paths)", param_hint="--sizes")
    return sizes


def parse_seeds(text: str) -> list[int]:
    """``"1,2,3"`` → ``[1, 2, 3]`` (distinct, ≥ 0, at most 100); raises click.BadParameter."""
    try:
        seeds = [int(x) for x in text.split(",") if x.strip()]
    except ValueError:
        raise click.BadParameter(f"{text!r} is not a comma-separated list of whole numbers", param_hint="--seeds") from None
    if not seeds:
        raise click.BadParameter("give at least one seed", param_hint="--seeds")
    if any(s < 0 for s in seeds):
        raise click.BadParameter("seeds must be ≥ 0", param_hint="--seeds")
    if len(set(seeds)) != len(seeds) or len(seeds) > 100:
        raise click.BadParameter("seeds must be distinct, at most 100 of them", param_hint="--seeds")
    return seeds


def parse_methods(text: str) -> list[str]:
    from app.engine.evaluation import METHODS

    methods = [m.strip() for m in text.split(",") if m.strip()]
    unknown = [m for m in methods if m not in METHODS]
    if unknown or not methods:
        raise click.BadParameter(f"unknown {', '.join(map(repr, unknown)) or 'empty list'} (expected some of "
                                 f"{', '.join(METHODS)})", param_hint="--methods")
    if "hybrid" not in methods:  # the reference of the relative columns and of the LLM comparison
        methods.insert(0, "hybrid")
    return methods


def check_out_dir(path: Path) -> None:
    """Raise click.BadParameter unless ``path`` is (or can be created as) a writable directory.

    Probes by creating and removing a temporary file in ``path`` or its nearest existing
    ancestor, so nothing is left behind."""
    probe_dir = path
    while not probe_dir.exists():
        if probe_dir.parent == probe_dir:
            break
        probe_dir = probe_dir.parent
    if not probe_dir.is_dir():
        raise click.BadParameter(f"{str(path)!r}: {str(probe_dir)!r} is not a directory", param_hint="--out")
    try:
        with tempfile.NamedTemporaryFile(dir=probe_dir, prefix=".hvbta-probe-"):
            pass
    except OSError as exc:
        raise click.BadParameter(f"{str(path)!r} is not writable: {exc.strerror or exc}", param_hint="--out") from None


def free_text_count(tasks: int, share: float) -> int:
    return 0 if share <= 0 or tasks < 2 else min(tasks - 1, max(1, round(share * tasks)))


def canned_model(fake_llm: Any) -> Any:
    """The local server's behaviour: the archetype-aware canned model (see the module docstring)."""
    from app.engine.archetypes import TASK_TYPES, meets_fixed

    def fn(task: dict[str, Any], robot: dict[str, Any]) -> tuple[float, str, float]:
        kind = TASK_TYPES.get(task.get("type") or "")
        if kind is None or not meets_fixed(robot.get("capabilities", {}), kind.fixed):
            return 0.0, f"{robot['name']} lacks what {task.get('type')} needs", 0.8
        jitter = zlib.crc32(f"{task['name']}|{robot['name']}".encode()) % 1000 / 1000  # deterministic per pair
        return round(0.75 + 0.2 * jitter, 3), f"{robot['name']} is equipped for {task['type']}", 0.8

    return fake_llm.scores(fn)


def _command_line(ctx: click.Context) -> str:
    """The command as given: every option set on the command line, in declaration order."""
    words = ["hvbta", *ctx.command_path.split()[1:]]  # the program name as installed
    for param in ctx.command.params:
        if not isinstance(param, click.Option) or param.name is None:
            continue
        if ctx.get_parameter_source(param.name) != click.core.ParameterSource.COMMANDLINE:
            continue
        value = ctx.params[param.name]
        if param.is_flag and param.secondary_opts:
            words.append(param.opts[0] if value else param.secondary_opts[0])
        elif param.is_flag:
            words.append(param.opts[0])
        else:
            words += [param.opts[0], str(value)]
    return " ".join(shlex.quote(w) for w in words)


@click.command("eval")
@click.option("--sizes", default=None, help=f"Comma-separated ROBOTSxTASKS [default: {FULL_SIZES}; --quick: {QUICK_SIZES}].")
@click.option("--seeds", default=None, help=f"Comma-separated scenario seeds [default: {FULL_SEEDS}; --quick: {QUICK_SEEDS}].")
@click.option("--layout", type=click.Choice(["block", "campus", "infill"]), default="block", show_default=True)
@click.option("--free-text-share", type=click.FloatRange(0, 0.5), default=0.05, show_default=True,
              help="Share of each scenario's tasks described only in words (at least one when > 0).")
@click.option("--methods", "methods_text", default=None, help="Comma-separated methods [default: all].")
@click.option("--planner", type=click.Choice(["cbs", "ecbs"]), default="cbs", show_default=True)
@click.option("--time-limit", type=click.FloatRange(0.1, 3600), default=60.0, show_default=True,
              help="Path stage time limit per plan, seconds (a round that times out tries ECBS(1.2), 1.8, 3.6: docs/pipeline.md).")
@click.option("--llm/--no-llm", default=True, show_default=True, help="Run the LLM comparison (local fake server).")
@click.option("--out", "out", type=click.Path(path_type=Path), default=DEFAULT_OUT, show_default=True,
              help="Directory for runs.csv, llm.csv, README.md and the PNG plots "
                   "(the committed report: --out docs/evaluation).")
@click.option("--schedule/--no-schedule", "with_schedule", default=True, show_default=True,
              help="Also compare the continuous plans' makespan with the dispatcher, the rounds and CP-SAT, on the "
                   "scenarios and on work packages of dependency chains (the report's headline).")
@click.option("--quick", is_flag=True, help=f"Small grid ({QUICK_SIZES}, seeds {QUICK_SEEDS}) unless given.")
@click.option("--format", "fmt", type=click.Choice(["table", "json"]), default="table", show_default=True)
def command(sizes: str | None, seeds: str | None, layout: str, free_text_share: float, methods_text: str | None,
            planner: str, time_limit: float, llm: bool, out: Path, with_schedule: bool, quick: bool, fmt: str) -> None:
    """Compare HVBTA with the optimal matcher, greedy, auction and random-candidate voting."""
    from app.engine.evaluation import METHODS

    # an empty --sizes / --seeds is an error, not the defaults
    size_list = parse_size_list(sizes if sizes is not None else (QUICK_SIZES if quick else FULL_SIZES))
    seed_list = parse_seeds(seeds if seeds is not None else (QUICK_SEEDS if quick else FULL_SEEDS))
    methods = parse_methods(methods_text) if methods_text is not None else list(METHODS)
    check_out_dir(out)
    fake_llm = _server_module() if llm else None

    from app.bench.eval_report import summary_rows, summary_table, write_outputs
    from app.cli.progress import Progress

    started = time.perf_counter()
    load_before = os.getloadavg()
    plans = len(size_list) * len(seed_list) * (len(methods) + (1 if fake_llm is not None else 0) + (2 if with_schedule else 0))
    with Progress("bench eval", total=plans, unit="plans") as show:  # one bar on a terminal's stderr
        runs, llm_rows = _run_grid(size_list, seed_list, layout, free_text_share, methods, planner, time_limit,
                                   fake_llm, show)
        schedule_rows = _schedule_grid(size_list, seed_list, time_limit, show) if with_schedule else []
    elapsed = time.perf_counter() - started
    meta = {"command": _command_line(click.get_current_context()), "sizes": [f"{r}x{t}" for r, t in size_list], "seeds": seed_list,
            "layout": layout, "free_text_share": free_text_share, "planner": planner, "time_limit_s": time_limit,
            "methods": methods, "llm": llm, "elapsed_s": elapsed, "load_before": load_before,
            "load_after": os.getloadavg(), "cpus": os.cpu_count(), "python": sys.version.split()[0],
            "platform": sys.platform}
    write_outputs(out, runs, llm_rows, meta, schedule_rows)
    if fmt == "json":
        import json

        from app.bench.schedule import summary as schedule_summary

        click.echo(json.dumps({"meta": meta, "summary": summary_rows(runs), "schedule": schedule_summary(schedule_rows)},
                              indent=1, default=str))
        return
    if schedule_rows:
        from app.bench.schedule import SUMMARY_KEYS, summary, table

        click.echo(table(summary(schedule_rows), SUMMARY_KEYS))
        click.echo("")
    click.echo(summary_table(runs))
    click.echo(f"{len(runs)} plans, {len(size_list)} sizes × {len(seed_list)} seeds, {elapsed:.1f} s; wrote {out}/")


def _run_grid(size_list: list[tuple[int, int]], seed_list: list[int], layout: str, free_text_share: float,
              methods: list[str], planner: str, time_limit: float, fake_llm: Any, show: Any
              ) -> tuple[list[dict[str, Any]], list[dict[str, Any]]]:
    from app.engine.evaluation import llm_effect, ratio_to_best_total, run_method
    from app.engine.profiles import load_scenario
    from app.engine.scenarios import generate

    path_options = {"planner": planner, "time_limit_s": time_limit}
    runs: list[dict[str, Any]] = []
    llm_rows: list[dict[str, Any]] = []
    server = fake_llm.FakeLLMServer().start() if fake_llm is not None else None
    try:
        if server is not None:
            server.reset(canned_model(fake_llm))
        for r, t in size_list:
            for seed in seed_list:
                free = free_text_count(t, free_text_share)
                scenario = load_scenario(generate(r, t, seed=seed, layout=layout, free_text_tasks=free))
                base = {"size": f"{r}x{t}", "robots": r, "tasks": t, "seed": seed, "free_text_tasks": free}
                plans: dict[str, Any] = {}
                rows: dict[str, dict[str, Any]] = {}
                for method in methods:
                    show.note(f"{r}x{t} seed {seed}: {method}")
                    run = run_method(scenario, method, seed=seed, path_options=path_options)
                    plans[method], rows[method] = run.plan, run.row
                    show.advance()
                # the whole run's common reference: the best total of the compared methods (same matrix)
                best = ratio_to_best_total({m: row["total_suitability"] for m, row in rows.items()})
                for method, row in rows.items():
                    runs.append({**base, "llm": "off", **_with_best(row, best[method])})
                if server is None:
                    continue
                show.note(f"{r}x{t} seed {seed}: hybrid with the LLM stage")
                stage, adjudicator = _hooks(server)
                run = run_method(scenario, "hybrid", seed=seed, path_options=path_options, llm=stage,
                                 adjudicator=adjudicator)
                show.advance()
                # its matrix holds the LLM's scores: not comparable with the LLM-off methods' best total
                runs.append({**base, "llm": "on", **_with_best(run.row, None)})
                effect = llm_effect(scenario, plans["hybrid"], run.plan)
                report = run.plan.llm.get("report") or {}
                llm_rows.append({**base, **effect, "llm_error": run.plan.llm.get("error", ""),
                                 "calls": (report.get("usage") or {}).get("calls", 0),
                                 "seconds_llm": run.plan.stage_seconds.get("llm", 0.0),
                                 "soc_off": rows["hybrid"]["sum_of_costs"], "soc_on": run.row["sum_of_costs"],
                                 "makespan_off": rows["hybrid"]["makespan"], "makespan_on": run.row["makespan"],
                                 "total_off": rows["hybrid"]["total_suitability"],
                                 "total_on": run.row["total_suitability"]})
    finally:
        if server is not None:
            server.stop()
    return runs, llm_rows


def _schedule_grid(size_list: list[tuple[int, int]], seed_list: list[int], time_limit: float,
                   show: Any) -> list[dict[str, Any]]:
    """The plans-over-time comparison (:mod:`app.bench.schedule`): every size and seed as a
    generated site, and as a work package of chains with 1.5 × the tasks."""
    from app.bench.schedule import compare, scenario_of

    rows = []
    for family in ("generated", "chains"):
        for r, t in size_list:
            tasks = t if family == "generated" else (3 * t + 1) // 2
            for seed in seed_list:
                show.note(f"{family} {r}x{tasks} seed {seed}: continuous, rounds, dispatcher, CP-SAT")
                rows.append(compare(scenario_of(family, r, tasks, seed), time_limit_s=time_limit, rounds=True,
                                    cpsat_max_tasks=30, cpsat_time_s=30.0, family=family, seed=seed))
                show.advance()
    return rows


def _with_best(row: dict[str, Any], ratio: float | None) -> dict[str, Any]:
    """``row`` with ``ratio_to_best_total`` right after ``total_suitability``."""
    out: dict[str, Any] = {}
    for key, value in row.items():
        out[key] = value
        if key == "total_suitability":
            out["ratio_to_best_total"] = ratio
    return out


def _hooks(server: Any) -> tuple[Any, Any]:
    """A fresh LLM stage and adjudicator on the local server (a fresh in-memory answer cache)."""
    from app.llm.config import LLMConfig
    from app.llm.stage import make_hooks

    config = LLMConfig(model=LLM_MODEL, api_base=server.url, api_key="bench", max_concurrency=4,
                       max_calls_per_plan=100_000, timeout_s=60)
    return make_hooks(config)
