// #/sites/ID — one site: the map (also the editor), robots, tasks, plans.
//
// The page is one object (`page`: the site's state, `reload()`, `select()`, the map and the
// editor) shared by the modules of views/site/: the editor panel (editor.js), the map's
// modes and obstacle rectangles (mapmodes.js), robots (robots.js), tasks (tasks.js), plans
// (plans.js) and following changes made elsewhere (live.js). Every change goes to the
// API, which validates it; its messages appear next to the field they name, and nothing
// is changed on a refusal.

import {all, choices, del, get} from "../api.js";
import {announce, download, h} from "../dom.js";
import {SiteMap} from "../sitemap.js";
import {confirmDialog} from "./dialog.js";
import {Editor} from "./site/editor.js";
import {watch} from "./site/live.js";
import {MapModes} from "./site/mapmodes.js";
import {latestPlans, plansCard} from "./site/plans.js";
import {openRobot, robotsCard} from "./site/robots.js";
import {openTask, tasksCard} from "./site/tasks.js";

/** A task's status on the site, as the map's states name it (pending: to do). */
const MAP_STATE = {pending: "pending", in_progress: "in_progress", done: "done", cancelled: "cancelled"};

export async function renderSite(container, ctx) {
  const [siteId] = ctx.params;
  const base = `/sites/${siteId}`;
  const state = {site: null, robots: [], tasks: [], vocabulary: [], plans: [], plansTotal: 0, choices: null, selected: null};
  const page = {ctx, base, state};

  async function load() {
    const [site, robots, tasks, vocabulary, closed, plans] = await Promise.all([
      get(`${base}?obstacles=cells`), all(`${base}/robots`), all(`${base}/tasks`), get(`${base}/attributes`), choices(), latestPlans(base)]);
    Object.assign(state, {site, robots, tasks, vocabulary, choices: closed, plans: plans.plans, plansTotal: plans.total});
  }

  await load();
  if (!ctx.alive()) return;

  const heading = h("h1", {tabindex: "-1"});
  const crumb = h("span", {"aria-current": "page"});
  const meta = h("p", {class: "meta"});
  page.map = new SiteMap({label: "Site map", onCell: (cell) => modes.onCell(cell), onRect: (a, b) => modes.onRect(a, b),
    onSelect: (selection) => select(selection, true)});
  ctx.onCleanup(() => page.map.destroy());
  page.editor = new Editor(page);
  const modes = new MapModes(page);
  const robots = robotsCard(page);
  const tasks = tasksCard(page);
  const plans = plansCard(page);

  function drawHeader() {
    const {site} = state;
    heading.textContent = site.name;
    meta.replaceChildren(`${site.width} × ${site.height} cells of ${site.cell_size_m} m${site.step_s ? `, a step is ${site.step_s} s` : ""}`
      + ` · ${site.obstacles.length} obstacles · `,
    `${state.robots.length} robots · ${state.tasks.length} tasks · version ${site.revision}`,
    site.description ? h("span", {class: "description"}, ` — ${site.description}`) : "");
    crumb.textContent = site.name;
    document.title = `${site.name} · HVBTA`;
  }

  function drawMap() {
    page.map.draw({site: state.site, robots: state.robots,
      tasks: state.tasks.map((t) => ({...t, state: MAP_STATE[t.status] || t.status})), selected: state.selected});
  }

  /** Select a robot or a task on the map (`fromKey`: chosen in the key list, which also opens it). */
  function select(selection, fromKey = false) {
    state.selected = selection;
    drawMap();
    if (!fromKey || !selection) return;
    if (selection.kind === "robot") openRobot(page, state.robots.find((r) => r.name === selection.name), null);
    else openTask(page, state.tasks.find((t) => t.name === selection.name), null);
  }
  page.select = select;

  function redraw() {
    const names = new Set([...state.robots.map((r) => `robot ${r.name}`), ...state.tasks.map((t) => `task ${t.name}`)]);
    if (state.selected && !names.has(`${state.selected.kind} ${state.selected.name}`)) state.selected = null;
    drawHeader();
    drawMap();
    robots.update();
    tasks.update();
    plans.update();
  }

  page.reload = async () => {
    await load();
    state.loadedAt = Date.now();
    if (ctx.alive()) redraw();
  };
  page.reloadPlans = async () => {
    const latest = await latestPlans(base);
    Object.assign(state, {plans: latest.plans, plansTotal: latest.total});
    if (ctx.alive()) plans.update();
  };
  page.showIdle = () => page.editor.showIdle([
    h("button", {type: "button", class: "secondary", onclick: () => openRobot(page, null, null)}, "Add a robot"),
    h("button", {type: "button", class: "secondary", onclick: () => openTask(page, null, null)}, "Add a task")]);

  async function exportSite() {
    try {
      const doc = await get(`${base}/export`);
      download(`${state.site.name.replace(/[^\w.-]+/g, "_")}.json`, JSON.stringify(doc, null, 2));
    } catch (error) {
      ctx.notice(`The site could not be exported: ${error.summary}`);
    }
  }

  async function deleteSite() {
    if (!await confirmDialog(`Delete site “${state.site.name}”?`, "Its robots, tasks and plans are deleted with it.", "Delete site")) return;
    try {
      await del(base);
      announce(`Site ${state.site.name} deleted`);
      ctx.navigate("#/");
    } catch (error) {
      ctx.notice(`The site could not be deleted: ${error.summary}`);
    }
  }

  container.replaceChildren(
    h("nav", {class: "crumbs", "aria-label": "Breadcrumb"}, h("a", {href: "#/"}, "Sites"), " / ", crumb),
    h("div", {class: "page-head"}, h("div", {}, heading, meta),
      h("div", {class: "actions"},
        h("button", {type: "button", class: "secondary", onclick: exportSite}, "Export JSON"),
        h("button", {type: "button", class: "danger", onclick: deleteSite}, "Delete site"))),
    h("div", {class: "site-layout"},
      h("section", {class: "map-panel card", "aria-label": "Map"}, modes.element, page.map.element, modes.errors),
      h("div", {class: "side"}, page.editor.element,
        h("details", {class: "card key-card"}, h("summary", {}, "Names on the map"), page.map.keyList), plans.element)),
    robots.element, tasks.element);
  page.showIdle();
  redraw();
  watch(page);
}
