"""The details panel: a robot's or a task's profile, assignment and suitability, in Markdown.

Pure functions of a :class:`~app.viewer.scene.PlanScene`. The suitability section quotes
the plan result's ``suitability`` (``scores`` and, when the plan kept them, the per-cell
explanations ``cells``: each requirement's pass/fail text, the reason, and for cells the
LLM scored or the fallback decided their rationale or rule). Lists are cut at
:data:`TOP` entries, best score first (ties: the scenario's order).
"""

from __future__ import annotations

import json
import re
from typing import Any

from app.viewer.scene import PlanScene, RobotView, TaskView

TOP = 5
LEGEND = "\n".join([
    "- **Spheres**: robots, each in its own colour; a **dark** one labelled *(offline)* stands still",
    "- **Pads** on task cells, in the colour of the robot doing the task (grey: nobody):",
    "  faint and flat *waiting* · raised and full *working* · pale and flat *done*",
    "- a label *name +2*: three tasks stacked on one cell (storeys); the details list them",
    "- **Lines**: each robot's moves in its colour; in *Space-time* height is time, a wait is vertical"
    " and a thick vertical bar is a task being worked",
    "- **Yellow**: the selection: the robot's halo, its path, the outline of its tasks",
    "- **Boxes**: obstacles",
])
_SPECIAL = re.compile(r"([\\`*_\[\]<>#|~])")


def md(text: Any) -> str:
    """``text`` with Markdown's special characters escaped."""
    return _SPECIAL.sub(r"\\\1", str(text))


def _value(value: Any) -> str:
    if isinstance(value, (dict, list)):
        return md(json.dumps(value, ensure_ascii=False))
    return md(value)


def _suitability(scene: PlanScene) -> tuple[dict[str, int], dict[str, int], list[list[float]], list[list[Any]] | None] | None:
    suit = (scene.result or {}).get("suitability")
    if not suit:
        return None
    robots = {name: i for i, name in enumerate(suit["robots"])}
    tasks = {name: j for j, name in enumerate(suit["tasks"])}
    return robots, tasks, suit["scores"], suit.get("cells")


def _cell_lines(cell: dict[str, Any]) -> list[str]:
    lines = []
    for req in cell.get("requirements", []):
        mark = "✓" if req.get("passed") else ("✗" if req.get("hard", True) else "○")
        lines.append(f"- {mark} {md(req.get('text', req.get('attribute', '')))}")
    for comp in cell.get("undetermined", []):
        what = comp.get("attribute") or comp.get("kind", "")
        lines.append(f"- ? {md(what)}: {md(comp.get('reason', ''))}")
    for key in ("rationale", "model", "rule", "reason"):
        if cell.get(key):
            lines.append(f"- *{key}*: {md(cell[key])}")
    if "cached" in cell:
        lines.append(f"- *cached*: {md(cell['cached'])}")
    return lines


def _schedule_text(task: TaskView) -> str:
    if task.start is None:
        return "not scheduled"
    where = f"round {task.round}, " if task.round is not None else ""
    return f"{where}works at steps {task.start}–{task.end}"


def robot_details(scene: PlanScene, name: str) -> str:
    """Markdown: the robot's profile, its tasks (in order, with their steps) or why it has none, its best tasks."""
    robot: RobotView = scene.robot(name)
    spec = scene.scenario.robots[robot.index]
    lines = [f"**Robot {md(robot.name)}**" + (f" ({md(robot.type)})" if robot.type else ""),
             "", f"{md(robot.status)} · start {md(list(robot.start))} · {robot.moves} moves"]
    if robot.tasks:
        lines += ["", "**Tasks**"]
        for k, task_name in enumerate(robot.tasks, start=1):
            lines.append(f"{k}. {md(task_name)}: {_schedule_text(scene.task(task_name))}")
    elif scene.status is not None:
        lines += ["", f"**No task**: {md(robot.reason or 'none assigned')}"]
    if spec.capabilities:
        lines += ["", "**Capabilities**"] + [f"- {md(k)}: {_value(v)}" for k, v in spec.capabilities.items()]
    if spec.description:
        lines += ["", md(spec.description)]
    suit = _suitability(scene)
    if suit is not None and robot.name in suit[0]:
        robots, tasks, scores, _ = suit
        row = scores[robots[robot.name]]
        ranked = sorted(tasks.items(), key=lambda kv: (-row[kv[1]], kv[1]))[:TOP]
        lines += ["", f"**Best tasks** (of {len(tasks)})"]
        for task_name, j in ranked:
            mine = " ← assigned" if task_name in robot.tasks else ""
            lines.append(f"- {md(task_name)}: {row[j]:.3f}{mine}")
    return "\n".join(lines)


def task_details(scene: PlanScene, name: str) -> str:
    """Markdown: the task's description, requirements, assignment or why it has none, and its suitability."""
    task: TaskView = scene.task(name)
    spec = scene.scenario.tasks[task.index]
    lines = [f"**Task {md(task.name)}**" + (f" ({md(task.type)})" if task.type else ""),
             "", f"cell {md(list(task.location))} · duration {task.duration} · priority {task.priority} · {md(spec.status)}"]
    if task.depends_on:
        lines.append("depends on " + ", ".join(md(d) for d in task.depends_on))
    lines.append("")
    if task.robot is not None:
        lines.append(f"**Assigned** to {md(task.robot)}: {_schedule_text(task)}")
    else:
        lines.append(f"**Unassigned**: {md(task.reason or '')}")
    if spec.requirements:
        lines += ["", "**Requirements**"] + [f"- {md(k)}: {_value(v)}" for k, v in spec.requirements.items()]
    if spec.description:
        lines += ["", md(spec.description)]
    suit = _suitability(scene)
    if suit is not None and task.name in suit[1]:
        robots, tasks, scores, cells = suit
        j = tasks[task.name]
        if task.robot is not None and task.robot in robots:
            i = robots[task.robot]
            lines += ["", f"**Suitability of {md(task.robot)}**: {scores[i][j]:.3f}"
                      + (f" ({md(cells[i][j].get('source', ''))})" if cells else "")]
            if cells:
                lines += _cell_lines(cells[i][j])
            else:
                lines.append("- (the plan kept no per-cell explanations)")
        ranked = sorted(robots.items(), key=lambda kv: (-scores[kv[1]][j], kv[1]))[:TOP]
        lines += ["", f"**Best robots** (of {len(robots)})"]
        for robot_name, i in ranked:
            why = ""
            if cells and scores[i][j] == 0 and cells[i][j].get("reason"):
                why = f": {md(cells[i][j]['reason'])}"
            lines.append(f"- {md(robot_name)}: {scores[i][j]:.3f}{why}")
    return "\n".join(lines)


def plan_summary(scene: PlanScene, title: str = "") -> str:
    """Markdown: the plan's outcome in one short block (status, makespan, cost, suitability, counts)."""
    head = f"**{md(title)}**\n\n" if title else ""
    site = scene.site
    where = f"{md(site.name)}: {site.width} × {site.height} cells of {site.cell_size_m:g} m, {len(site.obstacles)} obstacles"
    if scene.status is None:
        return head + where + f"\n\n{len(scene.robots)} robots, {len(scene.tasks)} tasks · no plan yet"
    m = (scene.result or {}).get("metrics", {})
    parts = [f"status **{md(scene.status)}**", f"makespan {m.get('makespan')}", f"sum of costs {m.get('sum_of_costs')}"]
    if isinstance(m.get("total_suitability"), (int, float)):
        parts.append(f"total suitability {m['total_suitability']:.3f}")
    if isinstance(m.get("quality"), (int, float)):
        parts.append(f"{m['quality']:.3f} × optimal")
    return head + where + "\n\n" + " · ".join(parts) + "\n\n" + task_counts(scene)


def task_counts(scene: PlanScene) -> str:
    """``30 robots (2 offline) · 40 of 40 tasks to do assigned · 20 done before this plan``: tasks the
    snapshot already marks done (a re-plan's) or cancelled are counted apart, never as missing."""
    status = [spec.status for spec in scene.scenario.tasks]
    done = status.count("done")
    cancelled = status.count("cancelled")
    to_do = [t for t, st in zip(scene.tasks, status) if st not in ("done", "cancelled")]
    assigned = sum(1 for t in to_do if t.robot is not None)
    offline = sum(1 for r in scene.robots if r.status == "offline")
    parts = [f"{len(scene.robots)} robots" + (f" ({offline} offline)" if offline else ""),
             f"{assigned} of {len(to_do)} tasks to do assigned"]
    if done:
        parts.append(f"{done} done before this plan")
    if cancelled:
        parts.append(f"{cancelled} cancelled")
    return " · ".join(parts)
