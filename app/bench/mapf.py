"""``hvbta bench mapf``: how many benchmark instances CBS and ECBS solve within limits.

Per instance set and agent count it runs every instance once with the largest
limit and counts those solved within each limit (5 s and 30 s by default), with the
median run time of the solved ones, next to the two reference C++ solvers'
figures from ``reference.csv`` *as given* (another machine and day: compare counts,
not times). ``--ablation`` re-runs CBS with each improvement switched off on a
subset and reports solved counts and run-time ratios to the all-on run *measured
in the same run*. ``--scale N`` adds ECBS rows with N agents. ``--cat`` runs CBS on the
``--cat-agents`` instances twice, with the incremental conflict-avoidance table and with
the table rebuilt at every node (the former implementation, kept as the baseline),
and prints the CPU ratio measured in the same run. Seeds are explicit.

Sets: ``obst204`` (libMultiRobotPlanning 32×32, 204 obstacles, 5 instances per
count) and ``random`` (MovingAI random-32-32-10, the first N agents of
``random-32-32-10-random-1.scen``), both with reference figures; and, without
reference figures, ``empty`` (empty-32-32) and ``room`` (room-32-32-4) with 5 seeded
random instances per count (seeds 0–4, :func:`random_instance`).
"""

from __future__ import annotations

import csv
import json
import statistics
import sys
import time
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import click
import numpy as np

from app.config import PROJECT_ROOT

SETS = ("obst204", "random", "empty", "room")
OPEN_MAPS = {"empty": "empty-32-32.map", "room": "room-32-32-4.map"}  # 5 seeded instances per count
ABLATIONS: dict[str, dict[str, Any]] = {
    "all on": {},
    "no prioritisation": {"prioritize": False},
    "no bypass": {"bypass": False},
    "heuristic cg": {"heuristic": "cg"},
    "heuristic none": {"heuristic": "none"},
    "no target reasoning": {"target_reasoning": False},
    "no corridor reasoning": {"corridor_reasoning": False},
    "no rectangle reasoning": {"rectangle_reasoning": False},
    "no MDD re-planning": {"mdd_replan": False},
    "no conflict avoidance": {"conflict_avoidance": False},
    "with disjoint splitting": {"disjoint_splitting": True},  # off by default (docs/mapf.md)
}


@dataclass
class Case:
    set: str
    agents: int
    label: str
    ref_key: tuple[str, int] | None
    inst: Any


def default_data_dir() -> Path:
    for candidate in (PROJECT_ROOT.parent / "shared" / "data", Path("/work/shared/data")):
        if (candidate / "mapf" / "reference.csv").exists():
            return candidate
    return PROJECT_ROOT.parent / "shared" / "data"


def read_reference(mapf_dir: Path) -> dict[tuple[str, int], dict[str, dict[str, Any]]]:
    """``{(instance, agents): {solver: {"solved", "sum_of_costs", "runtime_s"}}}`` from reference.csv."""
    out: dict[tuple[str, int], dict[str, dict[str, Any]]] = {}
    with open(mapf_dir / "reference.csv", newline="", encoding="utf-8") as fh:
        for row in csv.DictReader(fh):
            key = (row["instance"], int(row["agents"]))
            out.setdefault(key, {})[row["solver"]] = {
                "solved": row["solved"] == "1",
                "sum_of_costs": int(row["sum_of_costs"]) if row["sum_of_costs"] else None,
                "runtime_s": float(row["runtime_s"]) if row["runtime_s"] else None,
            }
    return out


def cases(mapf_dir: Path, set_name: str, agents: int) -> Iterator[Case]:
    from app.engine.mapf.instance import load_instance

    if set_name == "obst204":
        for ex in range(5):
            rel = f"libmrp-32x32-obst204/map_32by32_obst204_agents{agents}_ex{ex}.yaml"
            path = mapf_dir / rel
            if path.exists():
                yield Case(set_name, agents, f"ex{ex}", (rel, agents), load_instance(path))
    elif set_name == "random":
        rel = "movingai/random-32-32-10-random-1.scen"
        inst = load_instance(mapf_dir / "movingai/random-32-32-10.map", scen=mapf_dir / rel, agents=agents)
        yield Case(set_name, agents, f"first {agents}", (rel, agents), inst)
    else:
        from app.engine.mapf.formats import parse_movingai_map
        from app.engine.mapf.grid import Grid

        width, height, blocked = parse_movingai_map((mapf_dir / "movingai" / OPEN_MAPS[set_name]).read_text())
        grid = Grid(width, height, blocked)
        for seed in range(5):
            yield Case(set_name, agents, f"seed {seed}", None, random_instance(grid, agents, seed))


def random_instance(grid, agents: int, seed: int):
    """``agents`` distinct starts and distinct goals drawn (seeded) from the grid's largest free region."""
    from app.engine.mapf.instance import MapfInstance

    free = np.nonzero(~grid.blocked)[0]
    rng = np.random.default_rng(seed)
    best: np.ndarray | None = None
    seen = np.zeros(grid.size, dtype=bool)
    for v in free:
        if seen[v]:
            continue
        region = np.nonzero(grid.distances_from(int(v)) >= 0)[0]
        seen[region] = True
        if best is None or len(region) > len(best):
            best = region
    assert best is not None and len(best) >= agents
    starts = rng.choice(best, size=agents, replace=False)
    goals = rng.choice(best, size=agents, replace=False)
    return MapfInstance(grid, [grid.xy(int(v)) for v in starts], [grid.xy(int(v)) for v in goals])


def run(inst, algo: str, limit: float, w: float, options: dict | None, *,
        incremental_cat: bool = True) -> dict[str, Any]:
    from app.engine.mapf.solver import prepare
    from app.engine.mapf.validate import validate_paths

    cpu = time.process_time()
    started = time.perf_counter()
    problem = prepare(inst.grid, inst.starts, inst.goals, names=inst.names)
    result = problem.solve(algo=algo, w=w, time_limit_s=limit, options=options, incremental_cat=incremental_cat,
                           started=started)
    cpu = time.process_time() - cpu
    valid = None
    if result.paths is not None:
        valid = validate_paths(inst.grid, inst.starts, inst.goals, result.paths).ok
    return {"status": result.status, "solved": result.solved, "runtime_s": result.runtime_s, "cpu_s": cpu,
            "sum_of_costs": result.sum_of_costs, "lower_bound": result.lower_bound, "valid": valid,
            "expanded": result.stats.get("high_level_expanded")}


def _median(values: list[float]) -> float | None:
    return statistics.median(values) if values else None


def _fmt(value: Any, digits: int = 2) -> str:
    if value is None:
        return "–"
    if isinstance(value, float):
        return f"{value:.{digits}f}"
    return str(value)


def _table(headers: list[str], rows: list[list[Any]]) -> str:
    cells = [[_fmt(v) for v in row] for row in rows]
    numeric = [all(not isinstance(row[i], str) for row in rows) for i in range(len(headers))]
    widths = [max(len(h), *(len(r[i]) for r in cells)) if cells else len(h) for i, h in enumerate(headers)]
    line = "| " + " | ".join(h.ljust(widths[i]) for i, h in enumerate(headers)) + " |"
    sep = "|" + "|".join("-" * (w + 2) for w in widths) + "|"
    body = ["| " + " | ".join(r[i].rjust(widths[i]) if numeric[i] else r[i].ljust(widths[i]) for i in range(len(headers))) + " |"
            for r in cells]
    return "\n".join([line, sep, *body])


def _ints(text: str, what: str) -> list[int]:
    try:
        values = [int(x) for x in text.split(",") if x.strip()]
    except ValueError:
        raise click.BadParameter(f"{text!r}: expected whole numbers separated by commas", param_hint=what) from None
    if not values or any(v < 1 for v in values):
        raise click.BadParameter(f"{text!r}: expected whole numbers ≥ 1", param_hint=what)
    return values


def _floats(text: str, what: str) -> list[float]:
    try:
        values = sorted(float(x) for x in text.split(",") if x.strip())
    except ValueError:
        raise click.BadParameter(f"{text!r}: expected numbers separated by commas", param_hint=what) from None
    if not values or any(v <= 0 for v in values):
        raise click.BadParameter(f"{text!r}: expected positive numbers of seconds", param_hint=what)
    return values


@click.command()
@click.option("--sets", default="obst204,random", show_default=True,
              help="Instance sets: obst204, random (with reference figures), empty, room (seeded, without).")
@click.option("--agents", "agents_text", default="10,20,30,40,50,60", show_default=True, help="Agent counts.")
@click.option("--limits", "limits_text", default="5,30", show_default=True,
              help="Time limits in seconds (counted from one run at the largest).")
@click.option("--algos", default="cbs,ecbs", show_default=True, help="cbs, ecbs.")
@click.option("--w", "w", type=click.FloatRange(min=1.0), default=1.2, show_default=True, help="ECBS weight.")
@click.option("--ablation", is_flag=True, help="Also run CBS with each improvement off on --ablation-agents.")
@click.option("--ablation-agents", default="40,50", show_default=True, help="Agent counts of the ablation.")
@click.option("--ablation-sets", default="", help="Sets of the ablation (default: --sets).")
@click.option("--ablation-limit", type=click.FloatRange(min=0, min_open=True), default=10.0, show_default=True)
@click.option("--scale", "scale_text", default="",
              help="ECBS rows at these agent counts (e.g. 100): random scen + 5 seeded obst204 instances.")
@click.option("--cat", "cat_compare", is_flag=True,
              help="Also compare the incremental conflict-avoidance table with rebuilding it at every node (CBS).")
@click.option("--cat-agents", default="40,50", show_default=True, help="Agent counts of the --cat comparison.")
@click.option("--cat-limit", type=click.FloatRange(min=0, min_open=True), default=10.0, show_default=True)
@click.option("--data", "data_dir", type=click.Path(file_okay=False), default=None, help="The shared data folder (holding mapf/).")
@click.option("--format", "fmt", type=click.Choice(["table", "json"]), default="table", show_default=True)
def command(sets, agents_text, limits_text, algos, w, ablation, ablation_agents, ablation_sets, ablation_limit, scale_text,
            cat_compare, cat_agents, cat_limit, data_dir, fmt) -> None:
    """Solved counts within time limits per agent count, next to the reference C++ solvers."""
    data = Path(data_dir) if data_dir else default_data_dir()
    mapf_dir = data / "mapf"
    if not (mapf_dir / "reference.csv").exists():
        raise click.BadParameter(f"{mapf_dir}/reference.csv not found", param_hint="--data")
    set_names = [s.strip() for s in sets.split(",") if s.strip()]
    abl_sets = [s.strip() for s in ablation_sets.split(",") if s.strip()] or set_names
    for hint, names in (("--sets", set_names), ("--ablation-sets", abl_sets)):
        for s in names:
            if s not in SETS:
                raise click.BadParameter(f"{s!r}: known sets are {', '.join(SETS)}", param_hint=hint)
    algo_names = [a.strip() for a in algos.split(",") if a.strip()]
    for a in algo_names:
        if a not in ("cbs", "ecbs"):
            raise click.BadParameter(f"{a!r}: known algorithms are cbs, ecbs", param_hint="--algos")
    agent_counts = _ints(agents_text, "--agents")
    limits = _floats(limits_text, "--limits")
    scale = _ints(scale_text, "--scale") if scale_text else []
    abl_counts = _ints(ablation_agents, "--ablation-agents") if ablation else []
    cat_counts = _ints(cat_agents, "--cat-agents") if cat_compare else []
    reference = read_reference(mapf_dir)
    show = fmt == "table" and sys.stderr.isatty()
    top = limits[-1]
    report: dict[str, Any] = {"limits_s": limits, "w": w, "rows": [], "ablation": [], "scale": [], "runs": [],
                              "cat": []}
    started = time.perf_counter()

    for set_name in set_names:
        for n in agent_counts:
            group = list(cases(mapf_dir, set_name, n))
            if not group:
                continue
            row: dict[str, Any] = {"set": set_name, "agents": n, "instances": len(group)}
            for algo in algo_names:
                runs = []
                for case in group:
                    if show:
                        click.echo(f"  {set_name} {n} {case.label} {algo} …", err=True)
                    out = run(case.inst, algo, top, w, None)
                    ref = reference.get(case.ref_key, {}).get("cbsh2-rtc", {}) if case.ref_key else {}
                    out.update(set=set_name, agents=n, instance=case.label, algo=algo,
                               reference_cost=ref.get("sum_of_costs"))
                    runs.append(out)
                    report["runs"].append(out)
                for limit in limits:
                    row[f"{algo}_solved_{limit:g}s"] = sum(1 for r in runs if r["solved"] and r["runtime_s"] <= limit)
                row[f"{algo}_median_s"] = _median([r["runtime_s"] for r in runs if r["solved"]])
                row[f"{algo}_invalid"] = sum(1 for r in runs if r["valid"] is False)
                ratios = [r["sum_of_costs"] / r["reference_cost"] for r in runs if r["solved"] and r["reference_cost"]]
                row[f"{algo}_cost_over_ref_max"] = max(ratios) if ratios else None
                if algo == "cbs":
                    row["cbs_wrong_cost"] = sum(
                        1 for r in runs if r["solved"] and r["reference_cost"] and r["sum_of_costs"] != r["reference_cost"]
                    )
            for solver in ("libmrp-cbs", "cbsh2-rtc"):
                refs = [r for c in group
                        if c.ref_key is not None and (r := reference.get(c.ref_key, {}).get(solver)) is not None]
                for limit in limits:
                    row[f"{solver}_solved_{limit:g}s"] = (
                        sum(1 for r in refs if r["solved"] and r["runtime_s"] <= limit) if refs else None)
                row[f"{solver}_solved_60s"] = sum(1 for r in refs if r["solved"]) if refs else None
                row[f"{solver}_median_s"] = _median([r["runtime_s"] for r in refs if r["solved"]])
            report["rows"].append(row)

    for n in scale:
        from app.engine.mapf.instance import load_instance

        scaled = [("random", "first " + str(n), load_instance(mapf_dir / "movingai/random-32-32-10.map",
                   scen=mapf_dir / "movingai/random-32-32-10-random-1.scen", agents=n))]
        obst = load_instance(mapf_dir / "libmrp-32x32-obst204/map_32by32_obst204_agents10_ex0.yaml").grid
        scaled += [("obst204", f"seed {seed}", random_instance(obst, n, seed)) for seed in range(5)]
        for set_name in ("random", "obst204"):
            runs = [run(inst, "ecbs", top, w, None) for s, _, inst in scaled if s == set_name]
            report["scale"].append({
                "set": set_name, "agents": n, "instances": len(runs),
                **{f"ecbs_solved_{limit:g}s": sum(1 for r in runs if r["solved"] and r["runtime_s"] <= limit) for limit in limits},
                "ecbs_median_s": _median([r["runtime_s"] for r in runs if r["solved"]]),
                "bound_max": max((r["sum_of_costs"] / r["lower_bound"] for r in runs if r["solved"]), default=None),
                "invalid": sum(1 for r in runs if r["valid"] is False),
            })

    if abl_counts:
        group = [c for s in abl_sets for n in abl_counts for c in cases(mapf_dir, s, n)]
        runs_by: dict[str, list[dict]] = {}
        for name, opts in ABLATIONS.items():
            runs_by[name] = []
            for case in group:
                if show:
                    click.echo(f"  ablation {name}: {case.set} {case.agents} {case.label} …", err=True)
                runs_by[name].append(run(case.inst, "cbs", ablation_limit, w, opts))
        # compare on the instances every configuration solved, in CPU seconds (robust to other load)
        common = [k for k in range(len(group)) if all(runs_by[name][k]["solved"] for name in ABLATIONS)]
        base = runs_by["all on"]
        base_cpu = sum(base[k]["cpu_s"] for k in common)
        base_nodes = sum(base[k]["expanded"] or 0 for k in common)
        for name, opts in ABLATIONS.items():
            runs = runs_by[name]
            cpu = sum(runs[k]["cpu_s"] for k in common)
            nodes = sum(runs[k]["expanded"] or 0 for k in common)
            report["ablation"].append({
                "configuration": name, "options": opts, "instances": len(runs), "sets": abl_sets,
                "solved": sum(1 for r in runs if r["solved"]), "common": len(common),
                "expanded_common": nodes, "cpu_common_s": cpu,
                "cpu_ratio_to_all_on": cpu / max(base_cpu, 1e-9),
                "expanded_ratio_to_all_on": nodes / max(base_nodes, 1),
            })

    if cat_counts:
        report["cat"] = _compare_cat(mapf_dir, set_names, cat_counts, cat_limit, w, show)

    report["elapsed_s"] = time.perf_counter() - started
    if fmt == "json":
        click.echo(json.dumps(report, indent=2))
        return
    _print_tables(report, limits, algo_names, w, ablation_limit)


def _compare_cat(mapf_dir: Path, set_names: list[str], counts: list[int], limit: float, w: float,
                 show: bool) -> list[dict[str, Any]]:
    """Per set and agent count: CBS with the incremental CAT and with the rebuilt one, alternating
    per instance, CPU seconds summed over the instances both solved (and node counts)."""
    rows = []
    for set_name in set_names:
        for n in counts:
            group = list(cases(mapf_dir, set_name, n))
            if not group:
                continue
            pairs = []
            for k, case in enumerate(group):
                if show:
                    click.echo(f"  cat {set_name} {n} {case.label} …", err=True)
                order = (True, False) if k % 2 == 0 else (False, True)
                out = {inc: run(case.inst, "cbs", limit, w, None, incremental_cat=inc) for inc in order}
                pairs.append(out)
            both = [p for p in pairs if p[True]["solved"] and p[False]["solved"]]
            fast = sum(p[True]["cpu_s"] for p in both)
            slow = sum(p[False]["cpu_s"] for p in both)
            rows.append({
                "set": set_name, "agents": n, "instances": len(group),
                "solved_incremental": sum(p[True]["solved"] for p in pairs),
                "solved_rebuilt": sum(p[False]["solved"] for p in pairs), "common": len(both),
                "expanded_incremental": sum(p[True]["expanded"] or 0 for p in both),
                "expanded_rebuilt": sum(p[False]["expanded"] or 0 for p in both),
                "cpu_incremental_s": fast, "cpu_rebuilt_s": slow,
                "speedup": slow / fast if fast > 0 else None,
                "same_costs": all(p[True]["sum_of_costs"] == p[False]["sum_of_costs"] for p in both),
            })
    return rows


def _print_tables(report: dict, limits: list[float], algos: list[str], w: float, ablation_limit: float) -> None:
    lim = [f"{limit:g}s" for limit in limits]
    headers = ["set", "agents", "n"]
    for algo in algos:
        name = "CBS" if algo == "cbs" else f"ECBS({w:g})"
        headers += [f"{name} ≤{x}" for x in lim] + [f"{name} med s"]
    headers += [f"libMRP ≤{x}" for x in lim] + ["libMRP 60s", "libMRP med s"]
    headers += [f"CBSH2 ≤{x}" for x in lim] + ["CBSH2 60s", "CBSH2 med s"]
    rows = []
    for r in report["rows"]:
        row = [r["set"], r["agents"], r["instances"]]
        for algo in algos:
            row += [r[f"{algo}_solved_{x}"] for x in lim] + [r[f"{algo}_median_s"]]
        for solver in ("libmrp-cbs", "cbsh2-rtc"):
            row += [r[f"{solver}_solved_{x}"] for x in lim] + [r[f"{solver}_solved_60s"], r[f"{solver}_median_s"]]
        rows.append(row)
    click.echo("Solved instances within each limit (ours: this run; reference C++ solvers: reference.csv as given)")
    click.echo(_table(headers, rows))
    checks = []
    for r in report["rows"]:
        if r.get("cbs_wrong_cost"):
            checks.append(f"{r['set']} {r['agents']}: CBS cost differs from the reference on {r['cbs_wrong_cost']} instance(s)")
        for algo in algos:
            if r.get(f"{algo}_invalid"):
                checks.append(f"{r['set']} {r['agents']}: {r[f'{algo}_invalid']} invalid {algo} schedule(s)")
    ecbs_ratios = [r["ecbs_cost_over_ref_max"] for r in report["rows"] if r.get("ecbs_cost_over_ref_max")]
    click.echo("checks: " + ("; ".join(checks) if checks
                             else "every CBS cost equals the reference where there is one; every schedule valid")
               + (f"; ECBS cost / optimal ≤ {max(ecbs_ratios):.3f}" if ecbs_ratios else ""))
    if report["scale"]:
        click.echo("")
        click.echo(f"ECBS(w={w:g}) at scale")
        headers = ["set", "agents", "n", *[f"≤{x}" for x in lim], "median s", "max cost/LB"]
        click.echo(_table(headers, [[s["set"], s["agents"], s["instances"], *[s[f"ecbs_solved_{x}"] for x in lim],
                                     s["ecbs_median_s"], s["bound_max"]] for s in report["scale"]]))
    if report["ablation"]:
        click.echo("")
        first = report["ablation"][0]
        click.echo(f"CBS ablation on {', '.join(first['sets'])} (limit {ablation_limit:g} s): solved counts, then nodes and "
                   f"CPU seconds on the {first['common']} instances every configuration solved (ratios from this run)")
        headers = ["configuration", "solved", "of", "HL expanded", "node ratio", "CPU s", "CPU ratio"]
        click.echo(_table(headers, [[a["configuration"], a["solved"], a["instances"], a["expanded_common"],
                                     a["expanded_ratio_to_all_on"], a["cpu_common_s"], a["cpu_ratio_to_all_on"]]
                                    for a in report["ablation"]]))
    if report["cat"]:
        click.echo("")
        click.echo("Conflict-avoidance table: incremental against rebuilt at every node (CBS, this run; CPU seconds "
                   "on the instances both solved)")
        headers = ["set", "agents", "n", "solved inc", "solved rebuilt", "both", "HL inc", "HL rebuilt", "CPU s inc",
                   "CPU s rebuilt", "rebuilt / inc", "same costs"]
        click.echo(_table(headers, [[c["set"], c["agents"], c["instances"], c["solved_incremental"], c["solved_rebuilt"],
                                     c["common"], c["expanded_incremental"], c["expanded_rebuilt"], c["cpu_incremental_s"],
                                     c["cpu_rebuilt_s"], c["speedup"], "yes" if c["same_costs"] else "NO"]
                                    for c in report["cat"]]))
    click.echo(f"(bench took {report['elapsed_s']:.0f} s)")
