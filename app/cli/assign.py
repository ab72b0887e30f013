"""``hvbta assign SCENARIO``: suitability, votes and the assignment of a scenario, offline."""

from __future__ import annotations

import json
import sys
import time
from typing import Any

import click

from app.cli.inputs import options_from, scenario_from_file
from app.cli.paths import OutputFile
from app.engine.assignment import DECISIONS, AssignmentResult, AssignOptions
from app.engine.assignment import assign as run_assign
from app.engine.suitability import SuitabilityMatrix, compute_suitability
from app.engine.voting import ranking_text

_OPTION_FLAGS = {
    "method": "--method", "seed": "--seed", "approval_threshold": "--approval-threshold",
    "quality_floor": "--quality-floor", "idle_rating": "--idle-rating", "max_rounds": "--max-rounds",
    "adjudication_margin": "HVBTA_LLM_ADJUDICATION_MARGIN",
}


def plan_result(matrix: SuitabilityMatrix, result: AssignmentResult, *, cells: bool = True,
                suitability_seconds: float = 0.0) -> dict[str, Any]:
    """The plan result document of an assignment (as `hvbta plan` prints it, without the paths)."""
    body = result.to_json()
    body["metrics"]["stage_seconds"]["suitability"] = round(suitability_seconds, 4)
    return {"status": "succeeded", "suitability": matrix.to_json(cells=cells), **body}


def _table(matrix: SuitabilityMatrix, result: AssignmentResult) -> str:
    lines: list[str] = []
    n_r, n_t = matrix.shape
    if n_r <= 40 and n_t <= 10:
        lines.append("Suitability (– infeasible, * fallback for undetermined, ~ LLM)")
        width = max([len(r) for r in matrix.robots] + [5])
        cols = [max(len(t), 6) for t in matrix.tasks]
        lines.append(" " * width + "  " + "  ".join(t.ljust(w) for t, w in zip(matrix.tasks, cols)))
        for i, robot in enumerate(matrix.robots):
            cells = []
            for j, w in enumerate(cols):
                s = matrix.scores[i, j]
                mark = {"fallback": "*", "llm": "~"}.get(matrix.SOURCES[int(matrix.source[i, j])], "")
                cells.append(("–" if s == 0 else f"{s:.2f}{mark}").ljust(w))
            lines.append(robot.ljust(width) + "  " + "  ".join(cells))
    else:
        lines.append(f"Suitability: {n_r} robots × {n_t} tasks, {int(matrix.feasible.sum())} feasible pairs "
                     f"(matrix not shown; use --format json)")
    for rnd in result.rounds:
        h = rnd.hybrid
        lines.append("")
        lines.append(f"Round {rnd.index}: {len(rnd.tasks)} tasks, {len(rnd.candidates)} candidates; winner {rnd.winner} "
                     f"({rnd.decided_by}; agreement {h.agreement:.2f}, Kendall W {h.kendall_w:.2f}, margin {h.margin:.3f})")
        names = list(rnd.methods)
        header = ["cand", "total", "quality", "min", *[n[:10] for n in names], "hybrid", "generators"]
        rows = []
        position = {name: _places(res.tiers) for name, res in rnd.methods.items()}
        hyb_pos = _places(h.tiers)
        for c in rnd.candidates:
            rows.append([str(c.id), f"{c.total:.3f}", f"{c.quality:.4f}", f"{c.min_score:.2f}",
                         *[str(position[n][c.id]) for n in names], str(hyb_pos[c.id]), ",".join(c.generators)])
        widths = [max(len(x) for x in col) for col in zip(header, *rows)]
        lines.append("  " + "  ".join(x.ljust(w) for x, w in zip(header, widths)))
        for row in rows:
            lines.append("  " + "  ".join(x.ljust(w) for x, w in zip(row, widths)))
        for name, res in rnd.methods.items():
            lines.append(f"  {name}: {ranking_text(res.tiers)}")
        lines.append(f"  hybrid: {ranking_text(h.tiers)}")
        if rnd.adjudication:
            lines.append(f"  adjudication: {json.dumps(rnd.adjudication, ensure_ascii=False)}")
        for d in rnd.deferred:
            lines.append(f"  deferred {d['task']}: {d['reason']}")
    lines.append("")
    lines.append("Assignment")
    for robot, tasks in result.assignment.items():
        lines.append(f"  {robot}: {' → '.join(tasks)}")
    if result.unassigned_tasks:
        lines.append("Unassigned tasks")
        lines += [f"  {u['task']}: {u['reason']}" for u in result.unassigned_tasks]
    if result.unassigned_robots:
        lines.append("Unassigned robots")
        lines += [f"  {u['robot']}: {u['reason']}" for u in result.unassigned_robots]
    m = result.metrics()
    lines.append(f"Total suitability {m['total_suitability']:.4f} = {m['quality']:.4f} × the rounds' optima "
                 f"({m['optimal_total_suitability']:.4f}), {m['rounds']} round(s)")
    return "\n".join(lines)


def _places(tiers: tuple[tuple[int, ...], ...]) -> dict[int, str]:
    """Each candidate's place in a weak order: ``2=`` when it shares the place (ties as ties)."""
    return {c: f"{k + 1}=" if len(tier) > 1 else str(k + 1) for k, tier in enumerate(tiers) for c in tier}


@click.command("assign")
@click.argument("scenario", type=click.Path(exists=True, dir_okay=False))
@click.option("--method", type=click.Choice(DECISIONS), default="hybrid", show_default=True,
              help="Decide by the hybrid, one method, or always the optimum.")
@click.option("--seed", type=int, default=0, show_default=True, help="Seed of the perturbed candidates.")
@click.option("--approval-threshold", type=float, default=0.7, show_default=True, help="Approval: approve ratings ≥ this.")
@click.option("--quality-floor", type=float, default=0.99, show_default=True,
              help="Every candidate keeps at least this share of the optimum's total suitability.")
@click.option("--idle-rating", type=float, default=0.5, show_default=True, help="A robot's rating of staying idle.")
@click.option("--max-rounds", type=int, default=None, help="Stop after this many rounds.")
@click.option("--format", "fmt", type=click.Choice(["json", "table"]), default="json", show_default=True)
@click.option("--no-cells", is_flag=True, help="Leave the per-cell explanations out of the JSON.")
@click.option("--out", type=OutputFile(), default=None, help="Write to this file.")
def assign(scenario: str, method: str, seed: int, approval_threshold: float, quality_floor: float,
           idle_rating: float, max_rounds: int | None, fmt: str, no_cells: bool, out: str | None) -> None:
    """Assign the tasks of SCENARIO (.json, .yaml) to its robots and explain why.

    Prints the suitability matrix with explanations, every method's ranking and winner,
    the hybrid decision, the assignment and the unassigned tasks and robots with reasons.
    No LLM is used: undetermined cells get the documented fallback.
    """
    from app.config import get_settings

    settings = get_settings()
    values = {"method": method, "seed": seed, "approval_threshold": approval_threshold, "quality_floor": quality_floor,
              "idle_rating": idle_rating, "max_rounds": max_rounds,
              "adjudication_margin": settings.llm_adjudication_margin}
    options = options_from(AssignOptions, values, _OPTION_FLAGS)
    sc = scenario_from_file(scenario, max_grid_side=settings.max_grid_cells_per_side)
    t0 = time.perf_counter()
    matrix = compute_suitability(sc)
    t_suit = time.perf_counter() - t0
    result = run_assign(sc, matrix, options)
    if fmt == "json":
        text = json.dumps(plan_result(matrix, result, cells=not no_cells, suitability_seconds=t_suit),
                          ensure_ascii=False, indent=1)
    else:
        text = _table(matrix, result)
    if out:
        with open(out, "w", encoding="utf-8") as fh:
            fh.write(text + "\n")
    else:
        sys.stdout.write(text + "\n")
