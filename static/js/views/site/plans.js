// The site page's plans: the "Run a plan" form (methods and planners from the API) and the latest plans.

import {get, post} from "../../api.js";
import {announce, h, scroller, when} from "../../dom.js";
import {FieldErrors, field, input, numberOrText, select} from "../../forms.js";

export const PLANS_SHOWN = 20;

/** The latest PLANS_SHOWN plans of the site, newest first, and how many there are. */
export async function latestPlans(base) {
  const first = await get(`${base}/plans?limit=1`);
  const offset = Math.max(0, first.total - PLANS_SHOWN);
  const page = first.total > 1 ? await get(`${base}/plans?limit=${PLANS_SHOWN}&offset=${offset}`) : first;
  return {plans: page.data.slice().reverse(), total: first.total};
}

function planForm(page) {
  const {choices} = page.state;
  const method = select(choices.methods.map((m) => [m.value, m.label]), choices.methods[0].value);
  const planner = select(choices.planners.map((p) => [p.value, p.label]), choices.planners[0].value);
  const schedule = select(choices.schedules.map((c) => [c.value, c.label]), choices.schedules[0].value);
  const w = input({inputmode: "decimal", placeholder: "1.2", size: "5"});
  const limit = input({inputmode: "decimal", placeholder: "server default", size: "8"});
  const seed = input({inputmode: "numeric", placeholder: "0", size: "5"});
  const llm = h("input", {type: "checkbox", checked: true, id: "plan-llm"});
  const f = {schedule: field("Schedule", schedule, {hint: "Continuous: a task starts when its robot is there and its dependencies are done; rounds: all robots move on together, round by round."}),
    method: field("Voting method", method, {hint: "Hybrid: all six methods vote; optimal: the best total suitability, no vote."}),
    planner: field("Path planner", planner), w: field("w (ECBS)", w), time_limit_s: field("Time limit (s)", limit), seed: field("Seed", seed)};
  const llmWrap = h("div", {class: "field check"}, llm, h("label", {for: "plan-llm"}, "Use the LLM stage when one is configured"));
  const form = h("form", {class: "plan-form", "aria-label": "Run a plan", novalidate: true});
  const errors = new FieldErrors(form);
  for (const [path, item] of Object.entries(f)) errors.bind(`options.${path}`, item.wrap, item.control);
  errors.bind("options.llm", llmWrap, llm);
  form.append(h("div", {class: "grid-fields"}, Object.values(f).map((item) => item.wrap)), llmWrap,
    h("button", {type: "submit"}, "Run a plan"));
  form.addEventListener("submit", async (event) => {
    event.preventDefault();
    errors.clear();
    const options = {schedule: schedule.value, method: method.value, planner: planner.value, llm: llm.checked};
    for (const [key, control] of [["w", w], ["time_limit_s", limit], ["seed", seed]]) {
      const value = numberOrText(control.value);
      if (value !== undefined) options[key] = value;
    }
    try {
      const plan = await post(`${page.base}/plans`, {options});
      announce(`Plan ${plan.id} queued`);
      page.ctx.navigate(`#/plans/${plan.id}`);
    } catch (error) {
      if (error.status === 401) return;
      errors.show(error);
    }
  });
  return form;
}

/** The plans card: the form (built once: redrawing the list never moves it or its focus) and the list. */
export function plansCard(page) {
  const list = h("div", {class: "plans-list"});
  const element = h("section", {class: "card", "aria-labelledby": "plans-title"}, h("h2", {id: "plans-title"}, "Plans"),
    planForm(page), list);
  const labels = new Map(page.state.choices.methods.map((m) => [m.value, m.label]));
  return {element, update: () => {
    const {plans, plansTotal} = page.state;
    const rows = plans.map((plan) => h("tr", {"data-plan": plan.id},
      h("th", {scope: "row"}, h("a", {href: `#/plans/${plan.id}`}, `Plan ${plan.id}`)),
      h("td", {}, h("span", {class: `badge status-${plan.status}`}, plan.status)),
      h("td", {}, plan.options && plan.options.method ? labels.get(plan.options.method) || plan.options.method : "—"),
      h("td", {}, plan.replan_of ? h("a", {href: `#/plans/${plan.replan_of}`}, `plan ${plan.replan_of} at step ${plan.replan_at}`) : "—"),
      h("td", {}, when(plan.created_at))));
    list.replaceChildren(rows.length ? scroller("Plans table", h("table", {class: "data"},
      h("caption", {}, plansTotal > rows.length ? `The latest ${rows.length} of ${plansTotal} plans` : "Plans of this site, latest first"),
      h("thead", {}, h("tr", {}, ["Plan", "Status", "Method", "Re-plan of", "Requested"].map((c) => h("th", {scope: "col"}, c)))),
      h("tbody", {}, rows))) : h("p", {class: "muted"}, "No plans yet."));
  }};
}
