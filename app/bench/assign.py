"""``hvbta bench assign``: the assignment engine's stage times and quality."""

from __future__ import annotations

import json
import statistics
import sys
import time
from collections.abc import Callable
from typing import Any

import click
import numpy as np

from app.engine.allocation import max_weight_matching
from app.engine.assignment import AssignmentResult, AssignOptions, assign
from app.engine.profiles import load_scenario
from app.engine.random_voting import vote_over_random_candidates
from app.engine.suitability import SuitabilityMatrix, compute_suitability

ROBOT_TYPES: dict[str, dict[str, Any]] = {
    # type: typical capabilities (numbers are scaled by U(0.7, 1.3) per robot)
    "crane": {"payload_kg": 900, "reach_m": 6.0, "lift_height_m": 8.0, "speed_m_s": 0.6, "endurance_h": 10,
              "weight_kg": 6000, "precision_mm": 8, "pushing_force_kn": 5, "max_wind_m_s": 12, "gradeability_pct": 10,
              "terrain": "flat", "tools": ["hook", "gripper"], "sensors": ["lidar", "rgb_camera"],
              "certifications": ["lifting_ops"], "anchoring": True, "outdoor": True},
    "rover": {"payload_kg": 500, "reach_m": 2.5, "lift_height_m": 1.5, "speed_m_s": 1.5, "endurance_h": 8,
              "weight_kg": 1500, "precision_mm": 20, "pushing_force_kn": 8, "max_wind_m_s": 18, "gradeability_pct": 30,
              "terrain": "rough", "tools": ["forks", "gripper"], "sensors": ["lidar", "gnss"],
              "certifications": [], "anchoring": False, "outdoor": True},
    "manipulator": {"payload_kg": 150, "reach_m": 2.0, "lift_height_m": 2.5, "speed_m_s": 0.8, "endurance_h": 6,
                    "weight_kg": 900, "precision_mm": 1, "pushing_force_kn": 2, "max_wind_m_s": 10,
                    "gradeability_pct": 8, "terrain": "flat", "tools": ["gripper", "welder", "bolt_driver"],
                    "sensors": ["rgb_camera", "force_torque"], "certifications": ["hot_work"], "anchoring": True,
                    "outdoor": False},
    "dozer": {"payload_kg": 300, "reach_m": 1.0, "lift_height_m": 0.5, "speed_m_s": 1.0, "endurance_h": 12,
              "weight_kg": 8000, "precision_mm": 50, "pushing_force_kn": 60, "max_wind_m_s": 20, "gradeability_pct": 40,
              "terrain": "rough", "tools": ["pusher_blade"], "sensors": ["gnss", "lidar"], "certifications": [],
              "anchoring": True, "outdoor": True},
    "drone": {"payload_kg": 5, "reach_m": 0.5, "lift_height_m": 40.0, "speed_m_s": 8.0, "endurance_h": 0.7,
              "weight_kg": 10, "precision_mm": 30, "pushing_force_kn": 0.01, "max_wind_m_s": 9, "gradeability_pct": 100,
              "terrain": "uneven", "tools": [], "sensors": ["rgb_camera", "thermal_camera", "gnss"],
              "certifications": [], "anchoring": False, "outdoor": True},
}
_MAX_ATTRS = {"weight_kg", "precision_mm"}
_NUMBER_ATTRS = ["payload_kg", "reach_m", "lift_height_m", "speed_m_s", "endurance_h", "weight_kg", "precision_mm",
                 "pushing_force_kn", "max_wind_m_s", "gradeability_pct"]
_OTHER_ATTRS = ["terrain", "tools", "sensors", "certifications", "anchoring", "outdoor"]
_TERRAIN = ["fixed", "flat", "uneven", "rough"]


def _free_cells(width: int, height: int, blocked: set[tuple[int, int]], count: int, rng: np.random.Generator) -> list[list[int]]:
    free = [(x, y) for y in range(height) for x in range(width) if (x, y) not in blocked]
    pick = rng.choice(len(free), size=count, replace=False)
    return [list(free[k]) for k in pick]


def synthetic_scenario(robots: int, tasks: int, *, requirements: int = 10, seed: int = 0,
                       soft_share: float = 0.2, obstacle_share: float = 0.1) -> dict[str, Any]:
    """A construction-like scenario document for benchmarks (deterministic in ``seed``).

    Robots are drawn from five types (:data:`ROBOT_TYPES`) with numbers scaled by
    U(0.7, 1.3). Each task takes a random robot as its template and states
    ``requirements`` requirements on random attributes that the template meets (mins at
    U(0.5, 1.0) × its value, maxima at U(1.0, 1.5) ×, sets a subset of its items), a share
    ``soft_share`` of them soft with weights 1–3; so every task has a robot that can do it.
    The grid is square with ``obstacle_share`` blocked cells and room for everyone.
    """
    rng = np.random.default_rng(seed)
    side = max(8, int(np.ceil(np.sqrt(4 * (robots + tasks) / (1 - obstacle_share)))))
    blocked = {(int(x), int(y)) for x, y in rng.integers(0, side, size=(int(obstacle_share * side * side), 2))}
    cells = _free_cells(side, side, blocked, robots + tasks, rng)
    type_names = list(ROBOT_TYPES)
    robot_docs, profiles = [], []
    for i in range(robots):
        kind = type_names[int(rng.integers(len(type_names)))]
        base = ROBOT_TYPES[kind]
        caps: dict[str, Any] = {}
        for name in _NUMBER_ATTRS:
            caps[name] = round(float(base[name] * rng.uniform(0.7, 1.3)), 3)
        caps["terrain"] = base["terrain"]
        for name in ("tools", "sensors", "certifications"):
            caps[name] = list(base[name])
        caps["anchoring"], caps["outdoor"] = base["anchoring"], base["outdoor"]
        profiles.append(caps)
        robot_docs.append({"name": f"R{i:04d}", "type": kind, "start": cells[i], "capabilities": caps})
    attrs = _NUMBER_ATTRS + _OTHER_ATTRS
    task_docs = []
    for j in range(tasks):
        template = profiles[int(rng.integers(robots))]
        chosen = rng.choice(len(attrs), size=min(requirements, len(attrs)), replace=False)
        reqs: dict[str, Any] = {}
        for k in sorted(chosen):
            name = attrs[k]
            value = template[name]
            if name in _MAX_ATTRS:
                body: dict[str, Any] = {"max": round(value * float(rng.uniform(1.0, 1.5)), 3)}
            elif name in _NUMBER_ATTRS:
                body = {"min": round(value * float(rng.uniform(0.5, 1.0)), 3)}
            elif name == "terrain":
                body = {"min": _TERRAIN[int(rng.integers(0, _TERRAIN.index(value) + 1))]}
            elif name in ("tools", "sensors", "certifications"):
                items = [x for x in value if rng.random() < 0.5]
                body = {"all_of": items[:1], "any_of": items[1:]} if len(items) > 1 else {"all_of": items}
                if not items:
                    body = {"none_of": ["flamethrower"]}
            else:
                body = {"equals": bool(value)}
            if rng.random() < soft_share:
                body["hard"] = False
                body["weight"] = int(rng.integers(1, 4))
            reqs[name] = body
        task_docs.append({"name": f"T{j:04d}", "location": cells[robots + j], "duration": int(rng.integers(1, 6)),
                          "priority": int(rng.integers(0, 3)), "requirements": reqs})
    return {"site": {"name": f"synthetic-{robots}x{tasks}-{seed}", "width": side, "height": side,
                     "obstacles": [list(c) for c in sorted(blocked)]},
            "robots": robot_docs, "tasks": task_docs}


# --------------------------------------------------------------------------- the benchmark


def _median_time(fn: Callable[[], Any], repeat: int) -> tuple[float, Any]:
    """Median wall time of ``repeat`` calls and the value of the median call (its stage times match)."""
    runs = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        value = fn()
        runs.append((time.perf_counter() - t0, value))
    runs.sort(key=lambda r: r[0])
    return runs[(len(runs) - 1) // 2]


def _global_bound(scores: np.ndarray, feasible: np.ndarray, capacity: int) -> float:
    """Upper bound on any schedule of ``capacity`` rounds without dependencies: each robot
    takes up to ``capacity`` tasks (robots replicated), max cardinality then max total."""
    S = np.where(feasible, scores, 0.0)
    rep = np.repeat(S, capacity, axis=0)
    k = min(rep.shape)
    task_of = max_weight_matching(np.where(rep > 0, 2.0 * (k + 1) + rep, 0.0))
    rows = np.nonzero(task_of >= 0)[0]
    return float(rep[rows, task_of[rows]].sum())


def _infeasible(result: AssignmentResult, feasible: np.ndarray) -> int:
    return sum(1 for _, i, j in result.pairs if not feasible[i, j])


def run_size(robots: int, tasks: int, *, requirements: int, seed: int, repeat: int, baseline_candidates: int,
             random_matrix: bool, progress: Callable[[str], None] | None = None) -> dict[str, Any]:
    """One row of the benchmark: stage times and quality for one size."""
    doc = synthetic_scenario(robots, tasks, requirements=0 if random_matrix else requirements, seed=seed)
    t_parse, sc = _median_time(lambda: load_scenario(doc), 1)
    if random_matrix:  # the notes' setting: U[0, 1] suitability, 20 % infeasible pairs
        rng = np.random.default_rng(seed)
        S = rng.random((robots, tasks))
        S[rng.random((robots, tasks)) < 0.2] = 0.0
        S = np.maximum(S, np.where(S > 0, 1e-6, 0.0))
        t_suit, matrix = 0.0, SuitabilityMatrix.from_scores([r.name for r in sc.robots], [t.name for t in sc.tasks], S)
    else:
        t_suit, matrix = _median_time(lambda: compute_suitability(sc), repeat)
    if progress:
        progress(f"{robots}×{tasks}: suitability {t_suit:.3f} s; assigning")
    t_assign, result = _median_time(lambda: assign(sc, matrix, AssignOptions(seed=seed)), repeat)
    reference = assign(sc, matrix, AssignOptions(method="optimal", seed=seed))
    t0 = time.perf_counter()
    max_weight_matching(np.where(matrix.feasible, 2.0 * (min(robots, tasks) + 1) + matrix.scores, 0.0))
    t_lsa = time.perf_counter() - t0
    opt = reference.total_suitability
    bound = _global_bound(matrix.scores, matrix.feasible, max(len(result.rounds), 1))
    if progress:
        progress(f"{robots}×{tasks}: baseline")
    base = vote_over_random_candidates(np.where(matrix.feasible, matrix.scores, 0.0), method="hybrid",
                                       candidates=baseline_candidates, seed=seed, max_rounds=max(len(reference.rounds), 1))
    stages = result.stage_seconds
    return {
        "size": f"{robots}x{tasks}", "robots": robots, "tasks": tasks,
        "matrix": "U[0,1], 20% infeasible" if random_matrix else f"rules, {requirements} req/task",
        "parse_s": t_parse, "suitability_s": t_suit, "assign_s": t_assign,
        "travel_s": stages.get("travel", 0.0), "candidates_s": stages.get("candidates", 0.0),
        "voting_s": stages.get("voting", 0.0), "assign_per_lsa": t_assign / t_lsa if t_lsa > 0 else float("nan"),
        "rounds": len(result.rounds), "pairs": len(result.pairs),
        "candidates_per_round": statistics.mean(len(r.candidates) for r in result.rounds) if result.rounds else 0.0,
        "hybrid_total": result.total_suitability, "optimal_total": opt,
        "hybrid_ratio": result.total_suitability / opt if opt > 0 else 1.0,
        "hybrid_vs_bound": result.total_suitability / bound if bound > 0 else 1.0,
        "hybrid_infeasible": _infeasible(result, matrix.feasible),
        "worst_candidate": min((c.quality for r in result.rounds for c in r.candidates), default=1.0),
        "agreement": statistics.mean(r.hybrid.agreement for r in result.rounds) if result.rounds else 1.0,
        "baseline_ratio": base.total(matrix.scores) / opt if opt > 0 else 1.0,
        "baseline_infeasible": base.infeasible_pairs,
        "baseline_rounds_with_infeasible": base.rounds_with_infeasible, "baseline_rounds": base.rounds,
    }


COLUMNS = [
    ("size", "size", "{}"), ("matrix", "matrix", "{}"), ("suitability_s", "suit s", "{:.3f}"),
    ("assign_s", "assign s", "{:.3f}"), ("travel_s", "travel", "{:.3f}"), ("candidates_s", "cands", "{:.3f}"),
    ("voting_s", "voting", "{:.3f}"), ("assign_per_lsa", "÷LSA", "{:.0f}"), ("rounds", "rounds", "{}"),
    ("candidates_per_round", "c/round", "{:.1f}"), ("hybrid_ratio", "hybrid/opt", "{:.5f}"),
    ("worst_candidate", "worst cand", "{:.4f}"),
    ("hybrid_vs_bound", "hyb/bound", "{:.4f}"), ("hybrid_infeasible", "inf", "{}"), ("agreement", "agree", "{:.2f}"),
    ("baseline_ratio", "random/opt", "{:.3f}"), ("baseline_infeasible", "rand inf", "{}"),
]


def format_table(rows: list[dict[str, Any]]) -> str:
    header = [c[1] for c in COLUMNS]
    body = [[fmt.format(row[key]) for key, _, fmt in COLUMNS] for row in rows]
    widths = [max(len(x) for x in col) for col in zip(header, *body)]
    lines = ["| " + " | ".join(h.ljust(w) for h, w in zip(header, widths)) + " |",
             "|" + "|".join("-" * (w + 2) for w in widths) + "|"]
    lines += ["| " + " | ".join(x.ljust(w) for x, w in zip(r, widths)) + " |" for r in body]
    return "\n".join(lines)


def parse_sizes(text: str) -> list[tuple[int, int]]:
    """``"10x10,200x1000"`` → ``[(10, 10), (200, 1000)]``; raises click.BadParameter."""
    sizes = []
    for part in text.split(","):
        part = part.strip().lower().replace("×", "x")
        try:
            r, t = part.split("x")
            size = (int(r), int(t))
        except ValueError:
            raise click.BadParameter(f"{part!r} is not ROBOTSxTASKS (e.g. 200x1000)", param_hint="--sizes") from None
        if not (1 <= size[0] <= 5000 and 1 <= size[1] <= 5000):
            raise click.BadParameter(f"{part!r}: robots and tasks must be between 1 and 5000", param_hint="--sizes")
        sizes.append(size)
    return sizes


DEFAULT_SIZES = "10x10,50x50,200x200,1000x1000,200x1000"


@click.command("assign")
@click.option("--sizes", default=DEFAULT_SIZES, show_default=True, help="Comma-separated ROBOTSxTASKS.")
@click.option("--requirements", type=click.IntRange(1, 16), default=10, show_default=True, help="Requirements per task.")
@click.option("--seed", type=int, default=0, show_default=True)
@click.option("--repeat", type=click.IntRange(1, 20), default=3, show_default=True, help="Timed runs (median).")
@click.option("--baseline-candidates", type=click.IntRange(1, 1000), default=20, show_default=True,
              help="Random candidates per round of the baseline.")
@click.option("--random-matrix/--no-random-matrix", default=True, show_default=True,
              help="Also run the notes' setting: U[0,1] suitability with 20 % infeasible pairs.")
@click.option("--format", "fmt", type=click.Choice(["table", "json"]), default="table", show_default=True)
def command(sizes: str, requirements: int, seed: int, repeat: int, baseline_candidates: int, random_matrix: bool,
            fmt: str) -> None:
    """Stage times and quality of the assignment engine beside voting over random candidates.

    Per size: the median time of the suitability matrix and of the whole assignment
    (with its travel, candidate and voting stages, and as a multiple of one
    linear_sum_assignment on the same matrix), the hybrid's total suitability as a ratio of
    the optimal matcher under the same round rules (and of a no-rounds upper bound), its
    infeasible pairs, and the same for voting over random candidates.
    """
    size_list = parse_sizes(sizes)
    show = fmt == "table" and sys.stderr.isatty()

    def progress(msg: str) -> None:
        if show:
            click.echo(f"  … {msg}", err=True)

    rows = []
    for random in ([False, True] if random_matrix else [False]):
        for r, t in size_list:
            rows.append(run_size(r, t, requirements=requirements, seed=seed, repeat=repeat,
                                 baseline_candidates=baseline_candidates, random_matrix=random, progress=progress))
    if fmt == "json":
        click.echo(json.dumps(rows, indent=1))
        return
    click.echo(format_table(rows))
    click.echo("suit/assign s: median wall time; travel/cands/voting: stages of one assignment; ÷LSA: assign time over "
               "one linear_sum_assignment on the same matrix (same run); hybrid/opt: total suitability over the optimal "
               "matcher with the same rounds; worst cand: the lowest quality of any candidate offered; "
               "hyb/bound: over robots taking up to `rounds` tasks with no round rules; "
               "inf: infeasible pairs chosen; random/opt: voting over random candidates (hybrid of the six methods).")
