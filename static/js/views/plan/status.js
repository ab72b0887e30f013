// The plan page's status panel: badge, stage, progress, how long it took, the error, Cancel.
//
// Durations come from the plan row's times: *from request to result* is `finished_at −
// created_at` (what the manager waited), split into the time in the queue (`started_at −
// created_at`) and with a worker (`finished_at − started_at`), of which the pipeline's
// own compute time is `timings.total`. A running plan shows how long it has run.

import {FINAL} from "../../events.js";
import {cellText, h, num, percent, when} from "../../dom.js";

const STAGES = ["queued", "starting", "suitability", "llm", "assignment", "paths"];

export function facts(pairs) {
  return h("dl", {class: "facts"}, pairs.filter(Boolean).map(([k, v]) => h("div", {}, h("dt", {}, k), h("dd", {}, v))));
}

/** Seconds between two ISO times (null if either is missing). */
export function secondsBetween(from, to) {
  if (!from || !to) return null;
  const s = (new Date(to).getTime() - new Date(from).getTime()) / 1000;
  return Number.isFinite(s) ? s : null;
}

function duration(seconds) {
  if (seconds === null) return "—";
  if (seconds < 60) return `${num(seconds, seconds < 10 ? 2 : 1)} s`;
  const m = Math.floor(seconds / 60);
  return `${m} min ${Math.round(seconds - 60 * m)} s`;
}

/** The timing line of a plan (see the module comment). */
export function timingText(plan, now = new Date()) {
  if (plan.finished_at) return `took ${duration(secondsBetween(plan.created_at, plan.finished_at))} from request to result`;
  if (plan.started_at) return `running for ${duration(secondsBetween(plan.started_at, now.toISOString()))}`;
  return `queued for ${duration(secondsBetween(plan.created_at, now.toISOString()))}`;
}

/** Where a finished plan's time went: the queue, the worker, the pipeline's own compute time. */
export function timingSplit(plan) {
  const queued = secondsBetween(plan.created_at, plan.started_at);
  const worked = secondsBetween(plan.started_at, plan.finished_at);
  const total = plan.timings && plan.timings.total;
  if (queued === null || worked === null) return null;
  return `${duration(queued)} in the queue, ${duration(worked)} with a worker`
    + (total !== undefined ? `, of which the pipeline computed ${duration(total)}` : "");
}

export function statusPanel() {
  const badge = h("span", {class: "badge"});
  const stage = h("span", {class: "stage"});
  const bar = h("progress", {max: "1", value: "0", id: "plan-progress"});
  const barText = h("span", {class: "progress-text"});
  const timing = h("span", {class: "timing", "data-testid": "plan-timing"});
  const detail = h("p", {class: "muted detail"});
  const error = h("div", {class: "plan-error", hidden: true});
  const cancel = h("button", {type: "button", class: "secondary small", hidden: true}, "Cancel the plan");
  const stages = h("ol", {class: "stages", "aria-label": "Stages"}, STAGES.map((name) => h("li", {"data-stage": name}, name)));
  const more = h("details", {class: "status-more"}, h("summary", {}, "Stages and times"), stages, detail);
  const progressRow = h("div", {class: "progress-row"}, h("label", {for: "plan-progress"}, "Progress"), bar, barText);
  const element = h("section", {class: "card status-panel", "aria-labelledby": "status-title"},
    h("div", {class: "status-row"},
      h("h2", {id: "status-title", class: "visually-hidden"}, "Status"),
      h("p", {class: "status-line", "aria-live": "polite", "data-testid": "plan-status"}, badge, " ", stage),
      progressRow, timing, cancel),
    error, more);

  function update(plan) {
    badge.className = `badge status-${plan.status}`;
    badge.textContent = plan.status;
    stage.textContent = FINAL.has(plan.status) ? "" : `stage: ${plan.stage}`;
    bar.value = plan.status === "succeeded" ? 1 : plan.progress || 0;
    barText.textContent = percent(bar.value);
    progressRow.hidden = FINAL.has(plan.status);
    timing.textContent = timingText(plan);
    const reached = STAGES.indexOf(plan.stage);
    for (const li of stages.children) {
      const k = STAGES.indexOf(li.dataset.stage);
      li.className = FINAL.has(plan.status) ? (plan.status === "succeeded" ? "done" : "") : k < reached ? "done" : k === reached ? "current" : "";
      if (k === reached && !FINAL.has(plan.status)) li.setAttribute("aria-current", "step");
      else li.removeAttribute("aria-current");
    }
    more.open = !FINAL.has(plan.status) || more.open;
    const d = plan.progress_detail || {};
    const bits = [`attempts ${plan.attempts}`, `requested ${when(plan.created_at)}`];
    if (plan.finished_at && timingSplit(plan)) bits.push(timingSplit(plan));
    if (plan.started_at) bits.push(`started ${when(plan.started_at)}`);
    if (plan.finished_at) bits.push(`finished ${when(plan.finished_at)}`);
    if (!FINAL.has(plan.status) && d.round !== undefined && d.round !== null && d.rounds) bits.push(`round ${d.round + 1} of ${d.rounds}`);
    if (!FINAL.has(plan.status) && d.tasks) bits.push(`${d.done ?? 0} of ${d.tasks} tasks planned, paths up to step ${d.time ?? 0}`);
    if (!FINAL.has(plan.status) && d.search && d.search.nodes_expanded !== undefined) bits.push(`${d.search.nodes_expanded} nodes expanded`);
    if (plan.cancel_requested && !FINAL.has(plan.status)) bits.push("cancellation requested");
    detail.textContent = bits.join(" · ");
    cancel.hidden = FINAL.has(plan.status) || plan.cancel_requested;
    if (plan.error) {
      const e = plan.error;
      error.hidden = false;
      error.replaceChildren(h("p", {}, h("strong", {}, e.title || "The plan failed"), e.detail ? `: ${e.detail}` : ""),
        facts([e.stage && ["Stage", e.stage], e.kind && ["Kind", e.kind], e.round !== undefined && e.round !== null && ["Round", String(e.round)],
          e.robot && ["Robot", e.robot], e.cell && ["Cell", cellText(e.cell)]]));
    } else {
      error.hidden = true;
    }
  }
  return {element, update, cancel};
}
