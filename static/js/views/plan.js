// #/plans/ID — one plan: live status (Server-Sent Events), then the result, led by its map.
//
// The first screen of a finished plan is its site map (planmap.js: paths, robots at the
// chosen step, tasks by state, a time slider and Play) with what is selected beside it;
// then the schedule as a Gantt chart (gantt.js), the assignment, the votes (votes.js), the
// suitability heatmap, the metrics, the LLM stage, the 3D replay and viewer, and "re-plan
// from here". A selection (a robot or a task, on the map's key, in the chart or in the
// assignment) is shown everywhere at once; so is the map's time step. Everything is read
// from the plan result (docs/pipeline.md): nothing of the schedule is computed here.

import {choices, get, post} from "../api.js";
import {FINAL, followPlan} from "../events.js";
import {announce, h, newId} from "../dom.js";
import {Gantt, clockText} from "../gantt.js";
import {Heatmap} from "../heatmap.js";
import {PlanMap} from "../planmap.js";
import {votesView} from "../votes.js";
import {replanSection} from "./plan/replan.js";
import {replaySection} from "./plan/replay.js";
import {assignmentSection, llmSection, metricsSection, section, selectionDetails} from "./plan/sections.js";
import {statusPanel} from "./plan/status.js";

const NOW_EVERY_MS = 15000;

export {positionsAt, taskStateAt} from "../planmap.js";

/** The result's sections, wired together (see the module comment). */
async function resultSections(plan, snapshot, ctx) {
  const result = plan.result;
  const [closed, vocabulary] = await Promise.all([choices(), get(`/sites/${plan.site_id}/attributes`).catch(() => [])]);
  const labels = Object.fromEntries(closed.methods.map((m) => [m.value, m.label]));
  const stepS = snapshot.site && snapshot.site.step_s ? snapshot.site.step_s : null;
  const origin = new Date(plan.created_at);
  const clock = stepS ? (t) => clockText(origin, t * stepS) : null;
  const typeOf = new Map((snapshot.tasks || []).map((t) => [t.name, t.type || ""]));
  const robots = (result.suitability && result.suitability.robots) || (snapshot.robots || []).map((r) => r.name);
  const details = h("div", {class: "selection", "aria-live": "polite"});
  let selected = null;
  let replan = null;

  const planMap = new PlanMap({snapshot, result, onSelect: (selection) => select(selection),
    onTime: (t) => { gantt.setCursor(t); if (replan) replan.setAt(t); showDetails(); }});
  ctx.onCleanup(() => planMap.destroy());
  const titleId = newId("gantt");
  const descId = newId("gantt-desc");
  const gantt = new Gantt({robots, schedule: result.schedule || [], rounds: ((result.metrics || {}).search || {}).rounds || [],
    makespan: (result.metrics || {}).makespan, stepS, origin, typeOf: (task) => typeOf.get(task) || "",
    onSelect: (selection) => select(selection), titleId, descId});
  const nowTimer = window.setInterval(() => gantt.tick(), NOW_EVERY_MS);
  ctx.onCleanup(() => window.clearInterval(nowTimer));

  function showDetails() {
    details.replaceChildren(...selectionDetails(result, snapshot, selected, planMap.t, clock));
  }

  function select(selection) {
    selected = selection;
    planMap.select(selection);
    gantt.select(selection);
    showDetails();
  }

  planMap.onCell = (cell) => {
    if (replan && replan.takeCell(cell)) return;
    const here = ([x, y]) => x === cell[0] && y === cell[1];
    const at = planMap.map.data;
    const robot = at.robots.find((r) => here(r.at || r.start));
    const task = at.tasks.find((t) => here(t.location));
    select(robot ? {kind: "robot", name: robot.name} : task ? {kind: "task", name: task.name} : null);
  };

  const mapCard = h("section", {class: "card plan-map-card", "aria-labelledby": "plan-map-title"},
    h("h2", {id: "plan-map-title"}, "The plan on the site"),
    h("div", {class: "plan-map-layout"}, planMap.element,
      h("aside", {class: "plan-side", "aria-label": "Selection and names"}, details,
        h("details", {class: "key-card", open: window.matchMedia("(min-width: 901px)").matches},
          h("summary", {}, "Names on the map"), planMap.map.keyList))));
  const sections = [mapCard];
  if ((result.schedule || []).length) {
    sections.push(section("Schedule",
      h("p", {class: "visually-hidden", id: descId}, "A Gantt chart: one row per robot, one bar per task from its start to its end. "
        + "The assignment table lists the same."),
      h("p", {class: "visually-hidden", id: titleId}, "Schedule chart"),
      h("div", {class: "scroller", tabindex: "0", role: "region", "aria-label": "Schedule chart"}, gantt.svg), gantt.legend()));
  }
  sections.push(assignmentSection(result, {onSelect: select, clock}));
  if (result.votes) sections.push(section("Votes", ...votesView(result.votes, labels)));
  if (result.suitability && result.suitability.scores) {
    const assigned = new Set((result.schedule || []).map((e) => `${e.robot}\u0000${e.task}`));
    for (const [robot, names] of Object.entries(result.assignment || {})) for (const task of names) assigned.add(`${robot}\u0000${task}`);
    const heatmap = new Heatmap(result.suitability, assigned);
    ctx.onCleanup(() => heatmap.hide());
    sections.push(section("Suitability", h("p", {}, "How well each robot meets each task's requirements (0: it cannot; paper, section III.B)."),
      heatmap.element));
  }
  sections.push(metricsSection(result), llmSection(result.llm));
  if (plan.status === "succeeded") {
    sections.push(replaySection(plan.id));
    replan = replanSection(plan, snapshot, vocabulary, ctx, planMap);
    sections.push(replan.element);
  }
  return {sections: sections.filter(Boolean), start: () => planMap.setTime(0)};
}

export async function renderPlan(container, ctx) {
  const [planId] = ctx.params;
  let plan = await get(`/plans/${planId}`);
  if (!ctx.alive()) return;
  const site = await get(`/sites/${plan.site_id}`);
  if (!ctx.alive()) return;

  const status = statusPanel();
  const results = h("div", {class: "results"});
  const heading = h("h1", {tabindex: "-1"}, `Plan ${plan.id}`);
  const sub = h("p", {class: "meta"}, "Site ", h("a", {href: `#/sites/${site.id}`}, site.name),
    ` · version ${plan.site_revision} · method ${(plan.options || {}).method || "hybrid"}`,
    plan.replan_of ? [" · re-planned from ", h("a", {href: `#/plans/${plan.replan_of}`}, `plan ${plan.replan_of}`), ` at step ${plan.replan_at}`] : "");
  container.replaceChildren(
    h("nav", {class: "crumbs", "aria-label": "Breadcrumb"}, h("a", {href: "#/"}, "Sites"), " / ",
      h("a", {href: `#/sites/${site.id}`}, site.name), " / ", h("span", {"aria-current": "page"}, `Plan ${plan.id}`)),
    h("div", {class: "plan-head"}, heading, sub), status.element, results);
  document.title = `Plan ${plan.id} · ${site.name} · HVBTA`;
  status.update(plan);

  status.cancel.addEventListener("click", async () => {
    status.cancel.disabled = true;
    try {
      const answer = await post(`/plans/${planId}/cancel`, undefined);
      status.update(answer);
      announce(answer.status === "cancelled" ? "The plan is cancelled" : "Cancellation requested");
    } catch (error) {
      ctx.notice(`The plan could not be cancelled: ${error.summary}`);
    } finally {
      status.cancel.disabled = false;
    }
  });

  async function showResult() {
    plan = await get(`/plans/${planId}`);
    if (!ctx.alive()) return;
    status.update(plan);
    if (!plan.result) {
      results.replaceChildren(h("p", {class: "muted"}, plan.status === "cancelled" ? "The plan was cancelled before it had a result."
        : "The plan failed before it had a result: the status above says why."));
      results.dataset.ready = plan.status;
      return;
    }
    const snapshot = await get(`/plans/${planId}/snapshot`);
    if (!ctx.alive()) return;
    const {sections, start} = await resultSections(plan, snapshot, ctx);
    if (!ctx.alive()) return;
    results.replaceChildren(...sections);
    start();  // drawn once in the document (the map sizes its labels by its width)
    results.dataset.ready = plan.status;
    announce(`Plan ${plan.id} ${plan.status}`);
  }

  if (FINAL.has(plan.status)) {
    await showResult();
    return;
  }
  results.replaceChildren(h("p", {class: "muted"}, "The result appears here when the plan is done. The status above follows the worker live."));
  const ticking = window.setInterval(() => status.update(plan), 1000);  // "running for …"
  ctx.onCleanup(() => window.clearInterval(ticking));
  const stop = followPlan(planId, {
    onPlan: (summary) => {
      if (!ctx.alive()) return;
      plan = {...plan, ...summary};
      status.update(plan);
      if (FINAL.has(summary.status)) {
        window.clearInterval(ticking);
        showResult().catch((error) => ctx.notice(`The result could not be loaded: ${error.summary || error}`));
      }
    },
    onGone: () => {
      if (ctx.alive()) results.replaceChildren(h("p", {class: "field-error"}, "The plan was deleted with its site."));
    },
    onError: (error) => {
      if (ctx.alive() && error.status !== 401) ctx.notice(`Live status stopped: ${error.summary || error.message || error}`);
    },
  });
  ctx.onCleanup(stop);
}
