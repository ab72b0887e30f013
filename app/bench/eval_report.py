"""The outputs of ``hvbta bench eval``: CSV files, the markdown report, PNG plots, the summary.

``write_outputs(out, runs, llm_rows, meta)`` writes ``runs.csv``, ``llm.csv`` (only when
``meta["llm"]``: with the LLM comparison off an existing ``llm.csv`` is left alone),
``README.md`` and ``ratio.png``, ``paths.png``, ``balance.png``, ``stages.png`` into ``out``
(created if missing).

The report leads with the **whole-run** quality (the run's total ÷ the best total of any
compared method on the same scenario, and ÷ the best-robot bound) beside rounds, unassigned
tasks and makespan; the **per-round ratio** (each round's total ÷ that round's own JV optimum)
follows as the measure of each round's decision (definitions: ``app/engine/evaluation.py``).
matplotlib is imported here, lazily, with the Agg backend.
"""

from __future__ import annotations

import csv
import statistics
from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import Any

STAGES = ("suitability", "llm", "assignment", "travel", "candidates", "voting", "paths", "validation", "total")
PLOTS = ("ratio.png", "paths.png", "balance.png", "stages.png")


# --------------------------------------------------------------------------- aggregation


def _mean(values: Iterable[float | None]) -> float | None:
    vals = [float(v) for v in values if v is not None and v != ""]
    return statistics.fmean(vals) if vals else None


def _min(values: Iterable[float | None]) -> float | None:
    vals = [float(v) for v in values if v is not None and v != ""]
    return min(vals) if vals else None


def _by(rows: Iterable[dict[str, Any]], *keys: str) -> dict[tuple[Any, ...], list[dict[str, Any]]]:
    out: dict[tuple[Any, ...], list[dict[str, Any]]] = {}
    for row in rows:
        out.setdefault(tuple(row[k] for k in keys), []).append(row)
    return out


def _relative(runs: Sequence[dict[str, Any]], key: str) -> dict[int, float | None]:
    """Per run (by position): its ``key`` ÷ the hybrid's on the same scenario (LLM off)."""
    ref = {(r["size"], r["seed"]): r[key] for r in runs if r["method"] == "hybrid" and r["llm"] == "off"}
    out: dict[int, float | None] = {}
    for k, r in enumerate(runs):
        base = ref.get((r["size"], r["seed"]))
        out[k] = r[key] / base if r[key] is not None and base else None
    return out


def summary_rows(runs: Sequence[dict[str, Any]]) -> list[dict[str, Any]]:
    """One row per method (LLM off runs; the hybrid with the LLM as ``hybrid+llm``): means over all runs."""
    soc, mk = _relative(runs, "sum_of_costs"), _relative(runs, "makespan")
    indexed = [dict(r, _k=k, _label=r["method"] + ("+llm" if r["llm"] == "on" else "")) for k, r in enumerate(runs)]
    out = []
    for (label,), rows in _by(indexed, "_label").items():
        out.append({
            "method": label, "plans": len(rows), "failed": sum(r["status"] != "succeeded" for r in rows),
            "best_total_mean": _mean(r.get("ratio_to_best_total") for r in rows),
            "best_total_min": _min(r.get("ratio_to_best_total") for r in rows),
            "per_round_mean": _mean(r["per_round_ratio"] for r in rows),
            "per_round_min": min(r["per_round_ratio"] for r in rows),
            "best_bound_mean": _mean(r["ratio_to_best_robot_bound"] for r in rows),
            "infeasible": sum(r["infeasible_pairs"] for r in rows),
            "unassigned": sum(r["unassigned_tasks"] for r in rows),
            "max_tasks_mean": _mean(r["max_tasks"] for r in rows),
            "gini_mean": _mean(r["gini_tasks"] for r in rows),
            "soc_vs_hybrid": _mean(soc[r["_k"]] for r in rows),
            "makespan_vs_hybrid": _mean(mk[r["_k"]] for r in rows),
            "rounds_mean": _mean(r["rounds"] for r in rows),
            "assign_s": _mean(r.get("seconds_assignment") for r in rows),
            "paths_s": _mean(r.get("seconds_paths") for r in rows),
        })
    return out


SUMMARY_COLUMNS = [
    ("method", "method", "{}"), ("plans", "plans", "{}"), ("failed", "failed", "{}"),
    ("best_total_mean", "total ÷ best method's (mean)", "{:.4f}"), ("best_total_min", "(min)", "{:.4f}"),
    ("best_bound_mean", "total ÷ best-robot bound", "{:.4f}"), ("unassigned", "unassigned tasks", "{}"),
    ("infeasible", "infeasible pairs", "{}"), ("rounds_mean", "rounds", "{:.1f}"),
    ("makespan_vs_hybrid", "makespan ÷ hybrid", "{:.3f}"), ("soc_vs_hybrid", "SOC ÷ hybrid", "{:.3f}"),
    ("per_round_mean", "per-round ratio (mean)", "{:.4f}"), ("per_round_min", "(min)", "{:.4f}"),
    ("max_tasks_mean", "max tasks/robot", "{:.1f}"), ("gini_mean", "Gini", "{:.3f}"),
    ("assign_s", "assign s", "{:.3f}"), ("paths_s", "paths s", "{:.3f}"),
]


def _fmt(fmt: str, value: Any) -> str:
    return "–" if value is None else fmt.format(value)


def markdown_table(rows: Sequence[dict[str, Any]], columns: Sequence[tuple[str, str, str]]) -> str:
    header = [c[1] for c in columns]
    body = [[_fmt(fmt, row.get(key)) for key, _, fmt in columns] for row in rows]
    widths = [max(len(x) for x in col) for col in zip(header, *body)]
    lines = ["| " + " | ".join(h.ljust(w) for h, w in zip(header, widths)) + " |",
             "|" + "|".join("-" * (w + 2) for w in widths) + "|"]
    lines += ["| " + " | ".join(x.ljust(w) for x, w in zip(r, widths)) + " |" for r in body]
    return "\n".join(lines)


def summary_table(runs: Sequence[dict[str, Any]]) -> str:
    return markdown_table(summary_rows(runs), SUMMARY_COLUMNS)


def per_size_rows(runs: Sequence[dict[str, Any]]) -> list[dict[str, Any]]:
    out = []
    for (size, method, llm), rows in _by(runs, "size", "method", "llm").items():
        out.append({"size": size, "method": method + ("+llm" if llm == "on" else ""),
                    "per_round": _mean(r["per_round_ratio"] for r in rows),
                    "total": _mean(r["total_suitability"] for r in rows),
                    "best_total": _mean(r.get("ratio_to_best_total") for r in rows),
                    "infeasible": sum(r["infeasible_pairs"] for r in rows),
                    "unassigned": sum(r["unassigned_tasks"] for r in rows),
                    "max_tasks": _mean(r["max_tasks"] for r in rows), "gini": _mean(r["gini_tasks"] for r in rows),
                    "soc": _mean(r["sum_of_costs"] for r in rows), "makespan": _mean(r["makespan"] for r in rows),
                    "rounds": _mean(r["rounds"] for r in rows)})
    return out


PER_SIZE_COLUMNS = [
    ("size", "size", "{}"), ("method", "method", "{}"), ("total", "total suitability", "{:.2f}"),
    ("best_total", "÷ best method's", "{:.4f}"), ("unassigned", "unassigned", "{}"), ("infeasible", "infeasible", "{}"),
    ("rounds", "rounds", "{:.1f}"), ("makespan", "makespan", "{:.0f}"), ("soc", "SOC", "{:.0f}"),
    ("per_round", "per-round ratio", "{:.4f}"), ("max_tasks", "max tasks", "{:.1f}"), ("gini", "Gini", "{:.3f}"),
]

LLM_COLUMNS = [
    ("size", "size", "{}"), ("seed", "seed", "{}"), ("free_text_tasks", "free-text tasks", "{}"),
    ("llm_cells", "LLM cells", "{}"), ("calls", "calls", "{}"), ("changed_tasks", "tasks changed", "{}"),
    ("changed_share", "share changed", "{:.3f}"), ("free_text_changed", "free-text changed", "{}"),
    ("free_text_capable_fallback", "capable (fallback)", "{}"), ("free_text_capable_llm", "capable (LLM)", "{}"),
    ("adjudications", "adjudications", "{}"), ("overturned", "overturned", "{}"),
    ("total_off", "total off", "{:.2f}"), ("total_on", "total on", "{:.2f}"),
    ("makespan_off", "makespan off", "{}"), ("makespan_on", "makespan on", "{}"), ("seconds_llm", "LLM s", "{:.2f}"),
]


def stage_rows(runs: Sequence[dict[str, Any]]) -> list[dict[str, Any]]:
    """Mean stage seconds of the hybrid per size (LLM off; the llm column from the LLM-on runs)."""
    out = []
    for (size,), rows in _by([r for r in runs if r["method"] == "hybrid"], "size").items():
        off = [r for r in rows if r["llm"] == "off"]
        on = [r for r in rows if r["llm"] == "on"]
        row: dict[str, Any] = {"size": size}
        for s in STAGES:
            row[s] = _mean(r.get(f"seconds_{s}") for r in (on if s == "llm" else off))
        out.append(row)
    return out


STAGE_COLUMNS = [("size", "size", "{}")] + [(s, f"{s} s", "{:.3f}") for s in STAGES]


# --------------------------------------------------------------------------- files


def _csv_value(value: Any) -> Any:
    if isinstance(value, float):
        return round(value, 6)
    return "" if value is None else value


def write_csv(path: Path, rows: Sequence[dict[str, Any]]) -> None:
    fields: list[str] = []
    for row in rows:
        fields += [k for k in row if k not in fields]
    with path.open("w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=fields, restval="", lineterminator="\n")
        writer.writeheader()
        for row in rows:
            writer.writerow({k: _csv_value(v) for k, v in row.items()})


def _sizes_in_order(runs: Sequence[dict[str, Any]]) -> list[str]:
    return sorted({r["size"] for r in runs}, key=lambda s: tuple(int(x) for x in s.split("x")))


def write_plots(out: Path, runs: Sequence[dict[str, Any]]) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    sizes = _sizes_in_order(runs)
    per = {(r["size"], r["method"]): r for r in per_size_rows(runs)}
    methods = list(dict.fromkeys(r["method"] + ("+llm" if r["llm"] == "on" else "") for r in runs))
    x = list(range(len(sizes)))
    soc, mk = _relative(runs, "sum_of_costs"), _relative(runs, "makespan")
    rel: dict[tuple[Any, str], list[tuple[float | None, float | None]]] = {}
    for k, r in enumerate(runs):
        rel.setdefault((r["size"], r["method"] + ("+llm" if r["llm"] == "on" else "")), []).append((soc[k], mk[k]))

    def lines(ax: Any, value: Any, title: str, ylabel: str, skip: Sequence[str] = ()) -> None:
        cmap = plt.get_cmap("tab20")
        for k, m in enumerate(methods):
            if m in skip:
                continue
            ys = [value(s, m) for s in sizes]
            style = "-o" if m in ("hybrid", "optimal", "greedy", "auction", "random-voting", "hybrid+llm") else ":."
            color = "black" if m == "hybrid" else cmap(k % 20)
            ax.plot(x, [float("nan") if y is None else y for y in ys], style, label=m, color=color,
                    linewidth=2.0 if m == "hybrid" else 1.2, markersize=4)
        ax.set_xticks(x, sizes)
        ax.set_xlabel("robots x tasks")
        ax.set_title(title, fontsize=10)
        ax.set_ylabel(ylabel)
        ax.grid(alpha=0.3)

    def col(key: str) -> Any:
        return lambda s, m: (per.get((s, m)) or {}).get(key)

    fig, axes = plt.subplots(2, 2, figsize=(11, 8.4))
    lines(axes[0][0], col("best_total"), "whole run: total suitability ÷ best method's total", "ratio")
    lines(axes[0][1], col("rounds"), "rounds", "rounds")
    lines(axes[1][0], col("per_round"), "per round: each round's total ÷ its own JV optimum", "ratio")
    lines(axes[1][1], col("per_round"), "per round, zoom (without random voting)", "ratio", skip=("random-voting",))
    axes[0][1].legend(fontsize=7, loc="upper left", ncol=2)
    fig.tight_layout()
    fig.savefig(out / "ratio.png", dpi=80)
    plt.close(fig)

    def rel_mean(idx: int) -> Any:
        return lambda s, m: _mean(v[idx] for v in rel.get((s, m), []))

    fig, axes = plt.subplots(1, 2, figsize=(11, 4.2))
    lines(axes[0], rel_mean(0), "sum of costs after CBS ÷ hybrid's", "ratio")
    lines(axes[1], rel_mean(1), "makespan after CBS ÷ hybrid's", "ratio")
    axes[1].legend(fontsize=7, loc="upper left", ncol=2)
    fig.tight_layout()
    fig.savefig(out / "paths.png", dpi=80)
    plt.close(fig)

    fig, axes = plt.subplots(1, 2, figsize=(11, 4.2))
    lines(axes[0], col("gini"), "Gini of tasks per robot", "Gini")
    lines(axes[1], col("max_tasks"), "max tasks of one robot", "tasks")
    axes[1].legend(fontsize=7, loc="upper left", ncol=2)
    fig.tight_layout()
    fig.savefig(out / "balance.png", dpi=80)
    plt.close(fig)

    stages = {r["size"]: r for r in stage_rows(runs)}
    fig, ax = plt.subplots(figsize=(7, 4))
    bottom = [0.0] * len(sizes)
    for s in ("suitability", "llm", "assignment", "paths", "validation"):
        vals = [(stages.get(z) or {}).get(s) or 0.0 for z in sizes]
        ax.bar(x, vals, bottom=bottom, label=s)
        bottom = [b + v for b, v in zip(bottom, vals)]
    ax.set_xticks(x, sizes)
    ax.set_xlabel("robots x tasks")
    ax.set_ylabel("seconds (mean over seeds)")
    ax.set_title("hybrid: wall time per stage (llm: with the local LLM server)", fontsize=10)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(out / "stages.png", dpi=80)
    plt.close(fig)


def observations(runs: Sequence[dict[str, Any]], llm_rows: Sequence[dict[str, Any]]) -> list[str]:
    """Facts computed from this run (the hand-written interpretation is in discussion.md)."""
    summ = {r["method"]: r for r in summary_rows(runs)}
    total_vs_hybrid = _relative(runs, "total_suitability")
    off = [(k, r) for k, r in enumerate(runs) if r["llm"] == "off"]
    out = []
    h = summ.get("hybrid")
    if h:
        out.append(f"hybrid: whole-run total {_fmt('{:.4f}', h['best_total_mean'])} of the best compared method's on "
                   f"average ({_fmt('{:.4f}', h['best_total_min'])} at worst), {h['best_bound_mean']:.4f} of the "
                   f"best-robot bound, {h['rounds_mean']:.1f} rounds; {h['infeasible']} infeasible pairs, "
                   f"{h['unassigned']} unassigned tasks, {h['failed']} failed plans. Per-round ratio (each round ÷ its "
                   f"own JV optimum) {h['per_round_mean']:.4f} on average, {h['per_round_min']:.4f} at worst.")
    for name in ("priority-optimal", "optimal", "greedy", "auction", "random-voting"):
        m = summ.get(name)
        if not (m and h):
            continue
        rel = _mean(total_vs_hybrid[k] for k, r in off if r["method"] == name)
        out.append(f"{name}: whole-run total {_fmt('{:.4f}', m['best_total_mean'])} of the best method's (worst "
                   f"{_fmt('{:.4f}', m['best_total_min'])}; {_fmt('{:+.1%}', None if rel is None else rel - 1)} vs the "
                   f"hybrid's), {m['rounds_mean']:.1f} rounds, makespan {_fmt('{:.3f}', m['makespan_vs_hybrid'])} and "
                   f"SOC {_fmt('{:.3f}', m['soc_vs_hybrid'])} × the hybrid's, {m['infeasible']} infeasible pairs, "
                   f"{m['unassigned']} unassigned tasks; per-round ratio {m['per_round_mean']:.4f} (worst "
                   f"{m['per_round_min']:.4f}).")
    over = [r for _, r in off if r["sum_round_optima"] > r["best_robot_bound"] + 1e-9]
    if off:
        out.append(f"Σ of the round optima exceeds the best-robot bound (a deferred task counted in several rounds' "
                   f"optima) in {len(over)} of {len(off)} plans"
                   + (f" ({', '.join(sorted({r['method'] for r in over}))})" if over else "") + ".")
    if llm_rows:
        changed = sum(r["changed_tasks"] for r in llm_rows)
        tasks = sum(r["tasks"] for r in llm_rows)
        free = sum(r["free_text_tasks"] for r in llm_rows)
        out.append(f"LLM stage: changed the robot of {changed} of {tasks} tasks ({changed / tasks:.1%}) over "
                   f"{len(llm_rows)} scenarios; {sum(1 for r in llm_rows if r['changed_tasks'])} of {len(llm_rows)} "
                   f"scenarios changed; free-text tasks given a capable robot: "
                   f"{sum(r['free_text_capable_fallback'] for r in llm_rows)}/{free} with the keyword fallback, "
                   f"{sum(r['free_text_capable_llm'] for r in llm_rows)}/{free} with the LLM; adjudications asked "
                   f"{sum(r['adjudications'] for r in llm_rows)}, overturned {sum(r['overturned'] for r in llm_rows)}.")
    return out


def report(runs: Sequence[dict[str, Any]], llm_rows: Sequence[dict[str, Any]], meta: dict[str, Any]) -> str:
    load = ", ".join(f"{v:.2f}" for v in meta["load_before"])
    load_after = ", ".join(f"{v:.2f}" for v in meta["load_after"])
    parts = [
        "# HVBTA evaluation",
        "",
        "Generated by `hvbta bench eval` (`app/bench/eval.py`, metrics in `app/engine/evaluation.py`). Command:",
        "",
        f"```bash\n{meta['command']}\n```",
        "",
        (f"- sizes (robots x tasks): {', '.join(meta['sizes'])}; scenario seeds: {', '.join(map(str, meta['seeds']))} "
        f"(the same seed seeds the perturbed candidates and random voting); layout `{meta['layout']}`; "
        f"free-text share {meta['free_text_share']:g}"),
        f"- path stage: `{meta['planner']}`, {meta['time_limit_s']:g} s per plan (shared by the rounds; "
        "a round that times out tries ECBS(1.2), then 1.8 and 3.6: docs/pipeline.md)",
        (f"- machine: {meta['cpus']} CPUs, Python {meta['python']} on {meta['platform']}, load average {load} before and "
        f"{load_after} after; wall time {meta['elapsed_s']:.0f} s"),
        "- files: [`runs.csv`](runs.csv) (every plan), "
        + ("[`llm.csv`](llm.csv) (the LLM comparison per scenario), " if meta.get("llm", True) else "")
        + "plots "
        + ", ".join(f"[`{p}`]({p})" for p in PLOTS) + "; interpretation: [`discussion.md`](discussion.md)",
        "",
        "Every number except the seconds is deterministic for these seeds.",
        "",
        "## Definitions",
        "",
        ("- **total ÷ best method's** (the whole-run measure, the headline): the run's total suitability (each task "
        "counted once) ÷ the largest whole-run total of any compared method on the same scenario — one reference per "
        "scenario, the same for every method; 1 for the best. Not given for `hybrid+llm`, whose matrix holds the "
        "LLM's scores. Read it with rounds, unassigned tasks and makespan: a method can reach a high total by "
        "deferring tasks to later rounds."),
        ("- **total ÷ best-robot bound**: the whole run's total ÷ Σ over tasks of the best robot's score (an upper "
        "bound for any method, rounds or not)."),
        ("- **per-round ratio**: each round's total ÷ that round's own JV optimum (the largest total suitability of "
        "any assignment of that round's tasks to its robots), summed over the method's rounds (Σ totals ÷ Σ optima). "
        "It measures each round's decision given that round's problem, ≤ 1 for every method and 1 for `optimal`. It "
        "is *not* a whole-run measure: a task deferred to a later round is counted again in every later round's "
        "optimum, so methods with more rounds score lower even when their whole-run total is as good (Σ of the round "
        "optima can exceed the best-robot bound). `priority-optimal` is the engine's reference (most tasks, higher "
        "priority first, then total)."),
        "- **infeasible pairs**: pairs scored 0 that a method chose (random voting's are dropped and counted).",
        "- **Gini**, **max tasks**: tasks per available robot, idle robots included.",
        "- **SOC**, **makespan**: after CBS, rounds joined in time (`docs/pipeline.md`); ÷ hybrid = per scenario, then mean.",
        "",
        "## Observations (computed)",
        "",
        *[f"- {o}" for o in observations(runs, llm_rows)],
        "",
        "## Summary over all runs",
        "",
        markdown_table(summary_rows(runs), SUMMARY_COLUMNS),
        "",
        "![ratio](ratio.png)",
        "",
        "![paths](paths.png)",
        "",
        "![balance](balance.png)",
        "",
        "## Per size (means over seeds)",
        "",
        markdown_table(per_size_rows(runs), PER_SIZE_COLUMNS),
        "",
        "## Run time per stage (hybrid)",
        "",
        markdown_table(stage_rows(runs), STAGE_COLUMNS),
        "",
        "![stages](stages.png)",
        "",
    ]
    if llm_rows:
        parts += [
            "## The LLM stage",
            "",
            ("The hybrid planned twice per scenario: without the LLM stage (free-text cells keep the keyword fallback) "
            "and with the LLM stage and the adjudicator against the local fake server (`tests/llm/fake_llm.py`) whose "
            "canned model scores a robot 0.75–0.95 when it meets the fixed requirements of the archetype the free-text "
            "task stands for, else 0. *Capable* = the assigned robot meets those requirements."),
            "",
            markdown_table(llm_rows, LLM_COLUMNS),
            "",
        ]
    return "\n".join(parts)


def schedule_section(rows: Sequence[dict[str, Any]]) -> list[str]:
    """The report's headline: the continuous plans' makespan against the dispatcher, the rounds
    and CP-SAT, and their fit against the rounds' (``app/bench/schedule.py``)."""
    from app.bench.schedule import ROW_KEYS, SUMMARY_KEYS, summary, table

    return [
        "## Plans over time (the headline)",
        "",
        ("Every scenario above, and a work package of dependency chains per size (deliver → lift → fasten + weld → "
         "inspect per module, lifts stacking; 1.5 × the tasks), planned with the default continuous schedule "
         "(collision-free paths), the rounds, the hand-written list-scheduling dispatcher (no collisions) and, up to "
         "30 tasks, CP-SAT. `vs_dispatcher` = the plan's makespan ÷ the dispatcher's; `fit_vs_rounds` = total "
         "suitability ÷ the rounds'; rows in [`schedule.csv`](schedule.csv)."),
        "",
        "```", table(summary(list(rows)), SUMMARY_KEYS), "```", "",
        "<details><summary>per plan</summary>", "", "```", table(list(rows), ROW_KEYS), "```", "", "</details>", "",
    ]


def write_outputs(out: Path, runs: Sequence[dict[str, Any]], llm_rows: Sequence[dict[str, Any]],
                  meta: dict[str, Any], schedule_rows: Sequence[dict[str, Any]] = ()) -> None:
    out.mkdir(parents=True, exist_ok=True)
    write_csv(out / "runs.csv", runs)
    if meta.get("llm", True):  # with the LLM comparison off, an earlier llm.csv is left as it was
        write_csv(out / "llm.csv", llm_rows)
    if schedule_rows:
        write_csv(out / "schedule.csv", schedule_rows)
    write_plots(out, runs)
    text = report(runs, llm_rows, meta)
    if schedule_rows:  # the headline goes first, after the command
        head, sep, rest = text.partition("## Definitions")
        text = head + "\n".join(schedule_section(schedule_rows)) + "\n" + sep + rest
    (out / "README.md").write_text(text + "\n")
