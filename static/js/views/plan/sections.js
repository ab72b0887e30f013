// Sections of the plan page's result: metrics, assignment (with each robot's time and the
// reasons), the selection's details, the LLM stage. All read from the plan result document
// (docs/pipeline.md); fields a plan made before they existed lacks are left out.

import {h, newId, num, percent, scroller} from "../../dom.js";
import {facts} from "./status.js";

export function section(title, ...content) {
  const id = newId("sec");
  return h("section", {class: "card result-section", "aria-labelledby": id}, h("h2", {id}, title), ...content);
}

export function metricsSection(result) {
  const m = result.metrics || {};
  const search = m.search || {};
  const sec = m.stage_seconds || {};
  const bound = m.lower_bound && m.lower_bound.value;
  return section("Metrics", facts([
    ["Total suitability", num(m.total_suitability, 4)],
    ["Optimal total suitability", num(m.optimal_total_suitability, 4)],
    ["Quality (total ÷ optimum)", m.quality === undefined ? "—" : percent(m.quality)],
    m.schedule_mode ? ["Schedule", m.schedule_mode] : ["Rounds", String(m.rounds ?? "—")],
    ["Pairs assigned", String(m.pairs ?? "—")],
    ["Sum of costs", String(m.sum_of_costs ?? "—")],
    ["Makespan (steps)", String(m.makespan ?? "—")],
    bound !== undefined && bound !== null && ["Lower bound of the makespan", String(bound)],
    m.makespan_ratio !== undefined && m.makespan_ratio !== null && ["Makespan ÷ lower bound", num(m.makespan_ratio, 3)],
    m.utilisation !== undefined && m.utilisation !== null && ["Robots' utilisation", percent(m.utilisation)],
    ["Path planner", search.planner ? `${search.planner}${search.planner === "ecbs" ? ` (w ${search.w})` : ""}` : "—"],
    ["Paths validated", m.validation ? (m.validation.valid ? "yes" : `no: ${(m.validation.problems || []).length} problems`) : "—"],
    ["Pipeline compute time", sec.total === undefined ? "—" : `${num(sec.total, 3)} s`],
  ]), sec && Object.keys(sec).length ? h("p", {class: "muted"}, "Seconds per stage (the pipeline's own, without the queue): ",
    Object.entries(sec).filter(([k]) => k !== "total").map(([k, v]) => `${k} ${num(v, 4)}`).join(" · ")) : null);
}

/** The reason a pair was chosen (`assignment_reasons`), if the plan has it. */
function reasonOf(result, robot, task) {
  const found = (result.assignment_reasons || []).find((r) => r.robot === robot && r.task === task);
  return found ? found.reason : null;
}

export function suitabilityOf(result, robot, task) {
  const scores = result.suitability || {};
  const i = (scores.robots || []).indexOf(robot);
  const j = (scores.tasks || []).indexOf(task);
  return i >= 0 && j >= 0 ? scores.scores[i][j] : null;
}

function stepsText(entry, clock) {
  if (!entry) return "";
  const arrive = entry.arrival !== undefined && entry.arrival !== entry.start ? `arrives ${entry.arrival}, ` : "";
  return ` — ${arrive}steps ${entry.start}–${entry.end}${clock ? ` (${clock(entry.start)}–${clock(entry.end)})` : ""}`;
}

/** Per robot: its tasks in order with steps, suitability and reason; its time (metrics.robots); who has none, and why. */
export function assignmentSection(result, {onSelect, clock = null}) {
  const schedule = result.schedule || [];
  const byRobot = new Map();
  for (const entry of schedule) byRobot.set(entry.robot, [...(byRobot.get(entry.robot) || []), entry]);
  const times = (result.metrics || {}).robots || null;
  const rows = Object.entries(result.assignment || {}).map(([robot, tasks]) => {
    const timed = byRobot.get(robot) || [];
    const t = times && times[robot];
    return h("tr", {"data-robot": robot},
      h("th", {scope: "row"}, h("button", {type: "button", class: "link", onclick: () => onSelect({kind: "robot", name: robot})}, robot)),
      h("td", {}, h("ol", {class: "task-order"}, tasks.map((task) => {
        const entry = timed.find((e) => e.task === task);
        const score = suitabilityOf(result, robot, task);
        const why = reasonOf(result, robot, task);
        return h("li", {"data-task": task}, h("strong", {}, task), stepsText(entry, clock),
          score !== null ? ` · suitability ${num(score, 2)}` : "", why ? h("span", {class: "why"}, ` — ${why}`) : "");
      }))),
      times ? h("td", {class: "num"}, t ? `${t.work ?? "—"} / ${t.travel ?? "—"} / ${t.wait ?? "—"} / ${t.idle ?? "—"}` : "—") : null,
      times ? h("td", {class: "num"}, t && t.finish !== undefined ? String(t.finish) : "—") : null);
  });
  const parts = [rows.length ? scroller("Assignment table", h("table", {class: "data assignment"},
    h("caption", {}, "Tasks per robot, in order, with their time steps" + (times ? " and each robot's time in steps" : "")),
    h("thead", {}, h("tr", {}, h("th", {scope: "col"}, "Robot"), h("th", {scope: "col"}, "Tasks in order"),
      times ? h("th", {scope: "col"}, "Work / travel / wait / idle") : null, times ? h("th", {scope: "col"}, "Done at step") : null)),
    h("tbody", {}, rows))) : h("p", {}, "No robot was assigned a task.")];
  const lists = [["Robots without a task", result.unassigned_robots, "robot"], ["Tasks nobody does", result.unassigned_tasks, "task"],
    ["Tasks left out", result.skipped_tasks, "task"]];
  for (const [title, items, kind] of lists) {
    if (!items || !items.length) continue;
    parts.push(h("h3", {}, title), h("ul", {class: "reasons"}, items.map((item) => h("li", {[`data-${kind}`]: item[kind] || item.name},
      h("strong", {}, item[kind] || item.name || "?"), `: ${item.reason || item.status || ""}`))));
  }
  return section("Assignment", ...parts);
}

/** What the selection is and does in this plan (beside the plan map). */
export function selectionDetails(result, snapshot, selection, t, clock = null) {
  if (!selection) {
    return [h("p", {class: "muted"}, "Choose a robot or a task in the list below the map, in the chart or in the assignment: "
      + "its path, its tasks and its dependencies are drawn.")];
  }
  const schedule = result.schedule || [];
  if (selection.kind === "robot") {
    const robot = (snapshot.robots || []).find((r) => r.name === selection.name) || {name: selection.name};
    const tasks = (result.assignment || {})[robot.name] || [];
    const none = (result.unassigned_robots || []).find((u) => u.robot === robot.name);
    const times = ((result.metrics || {}).robots || {})[robot.name];
    return [h("h3", {}, `Robot ${robot.name}`), h("p", {class: "muted"}, [robot.type, robot.status].filter(Boolean).join(" · ")),
      tasks.length ? h("ol", {class: "task-order"}, tasks.map((task) => h("li", {}, task,
        stepsText(schedule.find((e) => e.task === task && e.robot === robot.name), clock)))) : h("p", {}, `No task: ${none ? none.reason : "none assigned"}`),
      times ? h("p", {class: "muted"}, `work ${times.work} · travel ${times.travel} · wait ${times.wait} · idle ${times.idle} steps`) : null];
  }
  const task = (snapshot.tasks || []).find((x) => x.name === selection.name) || {name: selection.name, depends_on: []};
  const entry = schedule.find((e) => e.task === task.name);
  const none = (result.unassigned_tasks || []).find((u) => u.task === task.name);
  const state = task.status === "done" ? "done before this plan" : !entry ? "nobody does it" : entry.end <= t ? "done"
    : entry.start <= t ? "in progress" : "waiting";
  return [h("h3", {}, `Task ${task.name}`), h("p", {class: "muted"}, [task.type, `at step ${t}: ${state}`].filter(Boolean).join(" · ")),
    entry ? h("p", {}, `${entry.robot}${stepsText(entry, clock)}`) : h("p", {}, none ? none.reason : ""),
    entry && reasonOf(result, entry.robot, task.name) ? h("p", {class: "why"}, reasonOf(result, entry.robot, task.name)) : null,
    (task.depends_on || []).length ? h("p", {}, `Depends on ${task.depends_on.join(", ")}`) : null];
}

export function llmSection(llm) {
  if (!llm) return null;
  const report = llm.report || {};
  return section("LLM stage", facts([
    ["Enabled", llm.enabled ? "yes" : "no"],
    ["Used", llm.used ? "yes" : "no"],
    ["Undetermined cells", String(llm.undetermined_cells ?? 0)],
    ["Adjudicator", llm.adjudicator ? "yes" : "no"],
    report.model && ["Model", report.model],
    llm.llm_cells !== undefined && ["Cells scored by the LLM", String(llm.llm_cells)],
  ]), llm.reason ? h("p", {}, llm.reason) : null, llm.error ? h("p", {class: "field-error"}, `Error: ${llm.error}`) : null);
}
