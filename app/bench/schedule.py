"""``hvbta bench schedule``: plans over time against what a site would do instead.

For every family, size and seed one scenario (``generated``: :func:`app.engine.scenarios.generate`
sites; ``chains``: the same generator's work packages of dependency chains, deliver → lift →
fasten + weld → inspect per module, lifts stacking), planned in the same run by:

* **continuous** — the plan as served (the default pipeline: candidate schedules, the vote,
  collision-free paths; the makespan is the paths' own);
* **rounds** — the paper's synchronous rounds (``schedule: rounds``), for the fit and the
  makespan it gives;
* **dispatcher** — list scheduling written by hand (whenever a robot is free it takes the
  ready task it can finish first; grid distances, no collisions, no cell capacity): its own
  makespan, the baseline;
* **CP-SAT** — on sites with at most ``--cpsat-max-tasks`` tasks, the exact reference
  (:mod:`app.bench.cpsat`, the same quality floor, no collisions).

Printed per plan and per family: ``continuous ÷ dispatcher`` (the makespan target: median
≤ 0.90, never above 1.0), ``continuous ÷ rounds`` for makespan and total suitability (never
trade fit away: ≥ 0.98), ``÷ CP-SAT``, ``÷ lower bound``, utilisation and the wall time. All
ratios come from one run on one machine; the load average is printed beside them. ``--busy N``
runs N processes that spin on the CPU for the whole run (a loaded host, reproducibly): the plans
must still be served, and ``degraded`` says which steps of a plan gave up shortening detours to
stay within its time limit. Writes ``schedule.csv`` and ``schedule.md`` to ``--out``.
"""

from __future__ import annotations

import contextlib
import csv
import os
import statistics
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import click

from app.bench.eval import _command_line, check_out_dir, parse_seeds, parse_size_list

FAMILIES = ("generated", "chains")
QUICK = {"generated": "10x20,20x40", "chains": "10x30,20x60"}
FULL = {"generated": "10x20,20x40,40x80,60x120", "chains": "10x30,20x60,30x90,40x120"}
DEFAULT_OUT = Path("var/evaluation")
COLUMNS = ["family", "size", "seed", "robots", "tasks", "status", "makespan", "estimated", "dispatcher", "rounds_makespan",
           "cpsat_makespan", "cpsat_status", "lower_bound", "vs_dispatcher", "vs_rounds", "vs_cpsat", "vs_bound",
           "suitability", "rounds_suitability", "fit_vs_rounds", "utilisation", "coordination", "fallbacks", "valid",
           "degraded", "seconds", "seconds_schedule", "seconds_paths", "seconds_rounds", "seconds_cpsat", "load"]


def scenario_of(family: str, robots: int, tasks: int, seed: int) -> dict[str, Any]:
    from app.engine.scenarios import generate

    return generate(robots, tasks, seed=seed, work_package="chains" if family == "chains" else "full")


def compare(doc: dict[str, Any], *, time_limit_s: float, rounds: bool, cpsat_max_tasks: int, cpsat_time_s: float,
            family: str = "", seed: int = 0) -> dict[str, Any]:
    """One row: the plan, the rounds, the dispatcher and (small sites) CP-SAT on ``doc``."""
    from app.bench.cpsat import solve_cpsat
    from app.engine.pipeline import PlanOptions, run_plan
    from app.engine.profiles import load_scenario
    from app.engine.schedule.continuous import ContinuousAssignment
    from app.engine.schedule.dispatch import dispatcher_timing

    sc = load_scenario(doc)
    t0 = time.perf_counter()
    plan = run_plan(sc, PlanOptions(explain_cells=False, time_limit_s=time_limit_s))
    seconds = time.perf_counter() - t0
    m = plan.metrics()
    assert isinstance(plan.assignment, ContinuousAssignment)
    problem = plan.assignment.problem
    base = dispatcher_timing(problem)[1].makespan
    row: dict[str, Any] = {"family": family, "size": f"{len(sc.robots)}x{len(sc.tasks)}", "seed": seed,
                           "robots": len(sc.robots), "tasks": len(sc.tasks), "status": plan.status,
                           "makespan": m["makespan"], "estimated": m["estimated_makespan"], "dispatcher": base,
                           "lower_bound": m.get("lower_bound", {}).get("value"),
                           "suitability": round(m["total_suitability"], 4),
                           "utilisation": m.get("utilisation"), "coordination": m["search"].get("mode"),
                           "fallbacks": m["search"].get("fallbacks"),
                           "valid": bool(m["validation"] and m["validation"]["valid"]),
                           "degraded": ",".join(f"{a}-{'end' if b is None else b}"
                                                for a, b in m["search"].get("degraded_steps", [])),
                           "seconds": round(seconds, 2), "seconds_schedule": round(plan.stage_seconds.get("assignment", 0), 2),
                           "seconds_paths": round(plan.stage_seconds.get("paths", 0), 2)}
    if rounds:
        t0 = time.perf_counter()
        other = run_plan(sc, PlanOptions(explain_cells=False, time_limit_s=time_limit_s, schedule="rounds"))
        row["seconds_rounds"] = round(time.perf_counter() - t0, 2)
        om = other.metrics()
        row["rounds_makespan"] = om["makespan"]
        row["rounds_suitability"] = round(om["total_suitability"], 4)
    if problem.m <= cpsat_max_tasks:
        ref = solve_cpsat(problem, floor=plan.assignment.decision.candidates.floor, time_limit_s=cpsat_time_s)
        row.update(cpsat_makespan=ref.makespan, cpsat_status=ref.status, seconds_cpsat=round(ref.seconds, 2))
    mk = row["makespan"]

    def ratio(a: Any, b: Any) -> float | None:
        return round(a / b, 4) if isinstance(a, (int, float)) and isinstance(b, (int, float)) and b else None

    row["vs_dispatcher"] = ratio(mk, base)
    row["vs_rounds"] = ratio(mk, row.get("rounds_makespan"))
    row["vs_cpsat"] = ratio(mk, row.get("cpsat_makespan"))
    row["vs_bound"] = ratio(mk, row["lower_bound"])
    row["fit_vs_rounds"] = ratio(row["suitability"], row.get("rounds_suitability"))
    row["load"] = round(os.getloadavg()[0], 1)  # the machine's, when this site was done
    return row


def summary(rows: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """Per family: median and worst ``÷ dispatcher``, median ``÷ rounds``, worst fit ratio, …"""
    out = []
    for family in dict.fromkeys(r["family"] for r in rows):
        mine = [r for r in rows if r["family"] == family]

        def vals(key: str, mine: list[dict[str, Any]] = mine) -> list[float]:
            return [r[key] for r in mine if isinstance(r.get(key), (int, float))]

        vd, vr, fit, vc, vb = vals("vs_dispatcher"), vals("vs_rounds"), vals("fit_vs_rounds"), vals("vs_cpsat"), vals("vs_bound")
        out.append({"family": family, "plans": len(mine), "succeeded": sum(r["status"] == "succeeded" for r in mine),
                    "median_vs_dispatcher": statistics.median(vd) if vd else None, "max_vs_dispatcher": max(vd, default=None),
                    "median_vs_rounds": statistics.median(vr) if vr else None, "min_fit_vs_rounds": min(fit, default=None),
                    "median_vs_cpsat": statistics.median(vc) if vc else None, "median_vs_bound": statistics.median(vb) if vb else None})
    return out


def _fmt(x: Any) -> str:
    if x is None:
        return "–"
    if isinstance(x, float):
        return f"{x:.3f}"
    return str(x)


def table(rows: list[dict[str, Any]], keys: list[str]) -> str:
    cells = [[_fmt(r.get(k)) for k in keys] for r in rows]
    widths = [max(len(k), *(len(c[i]) for c in cells)) if cells else len(k) for i, k in enumerate(keys)]
    lines = ["  ".join(k.ljust(w) for k, w in zip(keys, widths))]
    lines += ["  ".join(c.ljust(w) for c, w in zip(cell, widths)) for cell in cells]
    return "\n".join(lines)


ROW_KEYS = ["family", "size", "seed", "status", "makespan", "dispatcher", "rounds_makespan", "cpsat_makespan",
            "vs_dispatcher", "vs_rounds", "vs_cpsat", "vs_bound", "fit_vs_rounds", "utilisation", "degraded", "seconds",
            "load"]
SUMMARY_KEYS = ["family", "plans", "succeeded", "median_vs_dispatcher", "max_vs_dispatcher", "median_vs_rounds",
                "min_fit_vs_rounds", "median_vs_cpsat", "median_vs_bound"]


def write(out: Path, rows: list[dict[str, Any]], meta: dict[str, Any]) -> None:
    out.mkdir(parents=True, exist_ok=True)
    with open(out / "schedule.csv", "w", newline="", encoding="utf-8") as fh:
        w = csv.DictWriter(fh, fieldnames=COLUMNS, extrasaction="ignore")
        w.writeheader()
        for r in rows:
            w.writerow(r)
    text = [
        "# Plans over time: the continuous schedule against the dispatcher, the rounds and CP-SAT", "",
        f"Command: `{meta['command']}` — {len(rows)} plans, {meta['elapsed_s']:.0f} s on {meta['cpus']} CPUs, "
        f"load average {meta['load_before'][0]:.1f} before and {meta['load_after'][0]:.1f} after"
        + (f", with {meta['busy']} processes spinning on the CPU throughout." if meta.get("busy") else "."), "",
        "Ratios are makespans of the same site in the same run (`vs_dispatcher`: the plan's makespan on its "
        "collision-free paths ÷ the list-scheduling dispatcher's, which has no collisions; `fit_vs_rounds`: total "
        "suitability ÷ the rounds mode's).", "",
        "## Per family", "", "```", table(summary(rows), SUMMARY_KEYS), "```", "",
        "## Per plan", "", "```", table(rows, ROW_KEYS), "```", "",
    ]
    (out / "schedule.md").write_text("\n".join(text), encoding="utf-8")


@contextlib.contextmanager
def busy(n: int) -> Iterator[list[subprocess.Popen[bytes]]]:
    """``n`` processes spinning on the CPU while the block runs (a loaded host)."""
    spinners = [subprocess.Popen([sys.executable, "-c", "while True: pass"]) for _ in range(n)]
    try:
        yield spinners
    finally:
        for p in spinners:
            p.kill()
        for p in spinners:
            p.wait()


@click.command("schedule")
@click.option("--families", default="generated,chains", show_default=True,
              help="Comma-separated: generated (scenario generate sites), chains (work packages of dependency chains).")
@click.option("--sizes", default=None, help="Comma-separated ROBOTSxTASKS for every family [default: per family].")
@click.option("--seeds", default="1,2,3", show_default=True, help="Comma-separated scenario seeds.")
@click.option("--time-limit", type=click.FloatRange(0.1, 3600), default=60.0, show_default=True,
              help="Path stage time limit per plan, seconds.")
@click.option("--rounds/--no-rounds", default=True, show_default=True, help="Also plan every site in the rounds mode.")
@click.option("--cpsat-max-tasks", type=click.IntRange(0, 500), default=30, show_default=True,
              help="CP-SAT reference for sites with at most this many tasks (0: never).")
@click.option("--cpsat-time-limit", type=click.FloatRange(0.1, 3600), default=30.0, show_default=True)
@click.option("--quick", is_flag=True, help="Small sizes (generated 10x20,20x40; chains 10x30,20x60) unless --sizes.")
@click.option("--out", type=click.Path(path_type=Path), default=DEFAULT_OUT, show_default=True,
              help="Directory for schedule.csv and schedule.md (the committed report: --out docs/evaluation).")
@click.option("--busy", "busy_processes", type=click.IntRange(0, 64), default=0, show_default=True,
              help="Processes that spin on the CPU during the run: plans on a loaded host.")
@click.option("--format", "fmt", type=click.Choice(["table", "json"]), default="table", show_default=True)
def command(families: str, sizes: str | None, seeds: str, time_limit: float, rounds: bool, cpsat_max_tasks: int,
            cpsat_time_limit: float, quick: bool, out: Path, busy_processes: int, fmt: str) -> None:
    """The continuous schedule against the dispatcher, the rounds and CP-SAT (makespan and fit)."""
    chosen = [f.strip() for f in families.split(",") if f.strip()]
    unknown = [f for f in chosen if f not in FAMILIES]
    if unknown or not chosen:
        raise click.BadParameter(f"unknown {', '.join(map(repr, unknown)) or 'empty list'} (expected some of "
                                 f"{', '.join(FAMILIES)})", param_hint="--families")
    grid = {f: parse_size_list(sizes if sizes is not None else (QUICK if quick else FULL)[f]) for f in chosen}
    seed_list = parse_seeds(seeds)
    check_out_dir(out)
    from app.cli.progress import Progress

    started, load_before = time.perf_counter(), os.getloadavg()
    rows = []
    todo = [(f, r, t, s) for f in chosen for r, t in grid[f] for s in seed_list]
    with busy(busy_processes), Progress("bench schedule", total=len(todo), unit="sites") as bar:
        for family, r, t, seed in todo:
            bar.note(f"{family} {r}x{t} seed {seed}")
            row = compare(scenario_of(family, r, t, seed), time_limit_s=time_limit, rounds=rounds,
                          cpsat_max_tasks=cpsat_max_tasks, cpsat_time_s=cpsat_time_limit, family=family, seed=seed)
            rows.append(row)
            bar.advance()
    meta: dict[str, Any] = {"command": _command_line(click.get_current_context()),
            "elapsed_s": time.perf_counter() - started, "load_before": load_before, "load_after": os.getloadavg(),
            "cpus": os.cpu_count(), "busy": busy_processes}
    write(out, rows, meta)
    if fmt == "json":
        import json

        click.echo(json.dumps({"meta": meta, "summary": summary(rows), "rows": rows}, indent=1, default=str))
        return
    click.echo(table(rows, ROW_KEYS))
    click.echo("")
    click.echo(table(summary(rows), SUMMARY_KEYS))
    click.echo(f"{len(rows)} plans in {meta['elapsed_s']:.1f} s, load average {load_before[0]:.1f} → "
               f"{meta['load_after'][0]:.1f}; wrote {out}/schedule.csv and schedule.md")
