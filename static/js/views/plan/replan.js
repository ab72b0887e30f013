// "Re-plan from here": a time step of this plan, what changed since, and the rest planned again.
//
// The step is the plan map's (moving either moves both); the map shows the site then. The
// changes are a form: robots gone offline, tasks no longer wanted, new obstacle cells, and
// new tasks and robots, each with its own fields (a click on the plan map puts the cell
// into the new task or robot last worked on). Sent as the plan request's `replan` with the
// previous plan's method, planner, w, seed, LLM and time limit; the API's refusal goes next
// to the field it names (`replan.changes.add_tasks[1].location`), and nothing is sent twice.

import {post} from "../../api.js";
import {announce, h, newId} from "../../dom.js";
import {FieldErrors, cellValue, cellsFromText, field, input, numberOrText} from "../../forms.js";
import {ProfileEditor} from "../../profile.js";
import {cellFields, nextName} from "../site/editor.js";
import {taskFields} from "../site/tasks.js";
import {section} from "./sections.js";

const CARRIED_OPTIONS = ["method", "planner", "w", "seed", "llm", "time_limit_s"];

function checks(legend, names, attr) {
  return h("fieldset", {class: "checks"}, h("legend", {}, legend),
    names.length ? names.map((name) => {
      const id = newId("chk");
      return h("span", {class: "check", [attr]: name}, h("input", {type: "checkbox", value: name, id}), h("label", {for: id}, name));
    }) : h("p", {class: "muted"}, "None."));
}

/** A new robot's fields: `{element, start, body(), bind(errors, prefix)}`. */
function robotFields(vocabulary, names, onRemove) {
  const name = input({value: nextName("R", names), required: true});
  const type = input({placeholder: "crane, mobile manipulator…"});
  const start = cellFields("Start cell", null);
  const capabilities = new ProfileEditor({key: "capabilities", vocabulary, value: {}, title: "Capabilities"});
  const f = {name: field("Name", name), type: field("Type", type)};
  const element = h("fieldset", {class: "new-item", "data-new": "robot"}, h("legend", {}, "New robot"),
    h("div", {class: "grid-fields"}, f.name.wrap, f.type.wrap, start.box), capabilities.element,
    h("button", {type: "button", class: "link danger", onclick: onRemove}, "Remove this robot"));
  return {element, start, nameInput: name, body: () => ({name: name.value, type: type.value, start: cellValue(start.x, start.y),
    capabilities: capabilities.value()}),
  bind: (errors, prefix) => errors.bind(`${prefix}name`, f.name.wrap, name).bind(`${prefix}type`, f.type.wrap, type)
    .bind(`${prefix}start`, start.box, start.x)
    .resolve((path) => (path.startsWith(`${prefix}capabilities`) ? capabilities.resolver(path.slice(prefix.length)) : null))};
}

export function replanSection(plan, snapshot, vocabulary, ctx, planMap) {
  const result = plan.result;
  const horizon = planMap.horizon;
  const robots = snapshot.robots || [];
  const tasks = snapshot.tasks || [];
  const at = input({inputmode: "numeric", value: "0", size: "6"});
  const atField = field(`Time step (0–${horizon})`, at,
    {hint: "The plan map above shows this step. Robots start where their paths are then; tasks done by then are dropped."});
  const summary = h("p", {class: "replan-summary", "aria-live": "polite"});
  const offline = checks("Robots gone offline", robots.map((r) => r.name), "data-robot");
  const remove = checks("Tasks no longer wanted", tasks.map((t) => t.name), "data-task");
  const obstacles = input({placeholder: "4,4; 4,5"});
  const obstaclesField = field("New obstacle cells", obstacles, {hint: "x,y pairs separated by ;"});
  const newTasks = h("div", {class: "new-items"});
  const newRobots = h("div", {class: "new-items"});
  const added = {tasks: [], robots: []};
  let active = null;  // the new task or robot a map click fills

  function show(t) {
    const states = planMap.tasksAt(t);
    const groups = {done: [], in_progress: [], waiting: [], unassigned: []};
    for (const task of states) groups[task.state].push(task.name);
    summary.textContent = `At step ${t}: done ${groups.done.join(", ") || "none"}; in progress ${groups.in_progress.join(", ") || "none"}; `
      + `waiting ${[...groups.waiting, ...groups.unassigned].join(", ") || "none"}.`;
    for (const span of remove.querySelectorAll("[data-task]")) {
      span.classList.toggle("is-done", states.find((s) => s.name === span.dataset.task)?.state === "done");
    }
  }
  at.addEventListener("input", () => {
    const t = Number(at.value);
    if (Number.isInteger(t) && t >= 0 && t <= horizon) planMap.setTime(t);
  });

  const form = h("form", {class: "replan-form", novalidate: true, "aria-label": "Re-plan from a time step"});
  const errors = new FieldErrors(form);

  function rebind() {
    errors.forget().bind("replan.at", atField.wrap, at).bind("replan.changes.offline_robots", offline, offline.querySelector("input"))
      .bind("replan.changes.remove_tasks", remove, remove.querySelector("input"))
      .bind("replan.changes.add_obstacles", obstaclesField.wrap, obstacles)
      .bind("replan.changes.add_tasks", newTasks, null).bind("replan.changes.add_robots", newRobots, null);
    added.tasks.forEach((item, k) => item.bind(errors, `replan.changes.add_tasks[${k}].`));
    added.robots.forEach((item, k) => item.bind(errors, `replan.changes.add_robots[${k}].`));
  }

  /** Show a new task's or robot's fields in `holder`, fill map clicks into it, focus `focus`. */
  function attach(list, holder, item, focus) {
    item.element.addEventListener("focusin", () => { active = item; });
    list.push(item);
    holder.append(item.element);
    active = item;
    rebind();
    focus.focus();
  }

  function detach(list, item) {
    list.splice(list.indexOf(item), 1);
    item.element.remove();
    if (active === item) active = null;
    rebind();
  }

  function addTask() {
    const names = [...tasks.map((t) => t.name), ...added.tasks.map((x) => x.name.value)];
    const fields = taskFields({vocabulary, names, others: names});
    const item = {...fields, cell: fields.location, element: null};
    item.element = h("fieldset", {class: "new-item", "data-new": "task"}, h("legend", {}, "New task"), fields.grid, fields.depends,
      fields.requirements.element,
      h("button", {type: "button", class: "link danger", onclick: () => detach(added.tasks, item)}, "Remove this task"));
    attach(added.tasks, newTasks, item, fields.name);
  }

  function addRobot() {
    const names = [...robots.map((r) => r.name), ...added.robots.map((x) => x.nameInput.value)];
    const item = robotFields(vocabulary, names, () => detach(added.robots, item));
    item.cell = item.start;
    attach(added.robots, newRobots, item, item.nameInput);
  }

  rebind();
  form.append(h("div", {class: "replan-time"}, atField.wrap), summary,
    h("div", {class: "replan-layout"}, offline, remove), obstaclesField.wrap,
    h("h3", {}, "New tasks"), newTasks, h("button", {type: "button", class: "secondary small", onclick: addTask}, "Add a task"),
    h("h3", {}, "New robots"), newRobots, h("button", {type: "button", class: "secondary small", onclick: addRobot}, "Add a robot"),
    h("div", {class: "actions"}, h("button", {type: "submit"}, "Re-plan from this step")));

  form.addEventListener("submit", async (event) => {
    event.preventDefault();
    errors.clear();
    try {
      const changes = {
        offline_robots: [...offline.querySelectorAll("input:checked")].map((b) => b.value),
        remove_tasks: [...remove.querySelectorAll("input:checked")].map((b) => b.value),
        add_obstacles: cellsFromText(obstacles.value),
        add_tasks: added.tasks.map((item) => item.body()),
        add_robots: added.robots.map((item) => item.body()),
      };
      const options = {};
      for (const key of CARRIED_OPTIONS) if (plan.options && plan.options[key] !== undefined) options[key] = plan.options[key];
      const atValue = numberOrText(at.value) ?? at.value;  // a number when it is one: bodies are read strictly
      const next = await post(`/sites/${plan.site_id}/plans`, {options, replan: {plan_id: plan.id, at: atValue, changes}});
      announce(`Plan ${next.id} queued`);
      ctx.navigate(`#/plans/${next.id}`);
    } catch (error) {
      if (error.status === 401) return;
      errors.show(error);
    }
  });
  const element = section("Re-plan from here",
    h("p", {}, "Pick a step of this plan (on the map or here), say what changed, and plan the rest again "
      + "(the new plan's time starts at 0 at that step)."), form);
  return {
    element,
    /** The plan map moved to step `t`. */
    setAt(t) {
      if (document.activeElement !== at) at.value = String(t);
      show(t);
    },
    /** A click on the plan map: the cell of the new task or robot last worked on. */
    takeCell(cell) {
      if (!active) return false;
      active.cell.set(cell);
      announce(`Cell ${cell[0]}, ${cell[1]} set for the new ${active.element.dataset.new}`);
      return true;
    },
  };
}
