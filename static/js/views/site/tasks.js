// The site page's tasks: the form (new or existing), deleting with dependants, and the table.

import {cellText, h, newId, profileText} from "../../dom.js";
import {FieldErrors, cellValue, field, input, numberOrText, select} from "../../forms.js";
import {ProfileEditor} from "../../profile.js";
import {entityCard} from "./cards.js";
import {cellFields, formButtons, nextName} from "./editor.js";

/** The fields of a task, for the site's task form and the re-plan's new tasks: `{controls, body(), bind(errors, prefix)}`. */
export function taskFields({task = null, cell = null, others = [], vocabulary, statuses = null, names = []}) {
  const name = input({value: task ? task.name : nextName("T", names), required: true});
  const type = input({value: task ? task.type : "", placeholder: "lifting, welding…"});
  const location = cellFields("Location", cell || (task && task.location));
  const duration = input({inputmode: "numeric", value: String(task ? task.duration : 1), size: "5"});
  const priority = input({inputmode: "numeric", value: String(task ? task.priority : 0), size: "5"});
  const status = statuses ? select(statuses, task ? task.status : statuses[0]) : null;
  const chosen = new Set(task ? task.depends_on : []);
  const depends = h("fieldset", {class: "depends"}, h("legend", {}, "Depends on"),
    others.length ? others.map((other) => {
      const id = newId("dep");
      const box = h("input", {type: "checkbox", value: other, checked: chosen.has(other), id});
      return h("span", {class: "check"}, box, h("label", {for: id}, other));
    }) : h("p", {class: "muted"}, "No other tasks."));
  const requirements = new ProfileEditor({key: "requirements", vocabulary, value: task ? task.requirements : {}, title: "Requirements"});
  const description = h("textarea", {rows: "2"}, task ? task.description : "");
  const f = {name: field("Name", name), type: field("Type", type), duration: field("Duration (steps)", duration),
    priority: field("Priority", priority), status: status ? field("Status", status) : null,
    description: field("Description", description, {wide: true, hint: "A task described only in words is judged by the LLM stage."})};
  const bind = (errors, prefix = "") => {
    errors.bind(`${prefix}name`, f.name.wrap, name).bind(`${prefix}type`, f.type.wrap, type)
      .bind(`${prefix}location`, location.box, location.x).bind(`${prefix}duration`, f.duration.wrap, duration)
      .bind(`${prefix}priority`, f.priority.wrap, priority).bind(`${prefix}depends_on`, depends, depends.querySelector("input"))
      .bind(`${prefix}description`, f.description.wrap, description);
    if (status) errors.bind(`${prefix}status`, f.status.wrap, status);
    if (!prefix) errors.resolve(requirements.resolver);
    else errors.resolve((path) => (path.startsWith(`${prefix}requirements`) ? requirements.resolver(path.slice(prefix.length)) : null));
    return errors;
  };
  const body = () => {
    const out = {name: name.value, type: type.value, location: cellValue(location.x, location.y),
      duration: numberOrText(duration.value) ?? null, priority: numberOrText(priority.value) ?? null,
      depends_on: [...depends.querySelectorAll("input:checked")].map((box) => box.value),
      requirements: requirements.value(), description: description.value};
    if (status) out.status = status.value;
    return out;
  };
  const grid = h("div", {class: "grid-fields"}, f.name.wrap, f.type.wrap, location.box, f.duration.wrap, f.priority.wrap,
    f.status ? f.status.wrap : null);
  return {name, location, grid, depends, requirements, description: f.description.wrap, body, bind};
}

/** Open the form of `task` (null: a new one, at `cell` if given) in the page's editor. */
export function openTask(page, task, cell) {
  const {state} = page;
  const isNew = !task;
  const fields = taskFields({task, cell, vocabulary: state.vocabulary, statuses: state.choices.task_statuses,
    names: state.tasks.map((t) => t.name), others: state.tasks.filter((t) => !task || t.id !== task.id).map((t) => t.name)});
  const form = h("form", {class: "entity-form", "aria-labelledby": "task-form-title", novalidate: true, "data-form": "task"});
  const errors = fields.bind(new FieldErrors(form));
  form.append(h("h2", {id: "task-form-title"}, isNew ? "New task" : `Task ${task.name}`), fields.grid, fields.depends,
    fields.requirements.element, fields.description, formButtons(isNew ? "Add task" : "Save task", () => page.editor.close()));
  page.editor.open(form, {errors, focus: fields.name, kind: "Task", id: isNew ? null : task.id, cell: fields.location,
    subject: task && {kind: "task", name: task.name},
    body: fields.body});
  if (task) page.select({kind: "task", name: task.name});
}

/** The tasks that depend on `name`, transitively. */
export function dependants(tasks, name) {
  const found = new Set();
  let frontier = [name];
  while (frontier.length) {
    const next = tasks.filter((t) => !found.has(t.name) && t.depends_on.some((d) => frontier.includes(d))).map((t) => t.name);
    next.forEach((n) => found.add(n));
    frontier = next;
  }
  return [...found];
}

/** What deleting `task` asks and sends: its dependants go with it (`?cascade=true`). */
function deleting(page, task) {
  const deps = dependants(page.state.tasks, task.name);
  return deps.length
    ? {text: `${deps.join(", ")} depend${deps.length === 1 ? "s" : ""} on it and will be deleted too.`, label: "Delete all",
      query: "?cascade=true"}
    : {text: "Plans made before keep their own copy of the site.", label: "Delete task", query: ""};
}

/** The tasks card: a heading and the table; `update()` redraws it from the page's state. */
export function tasksCard(page) {
  return entityCard(page, {kind: "task", title: "Tasks", items: () => page.state.tasks,
    onEdit: (t) => openTask(page, t, null), deleting: (t) => deleting(page, t),
    columns: [
      {key: "name", label: "Name", value: (t) => t.name},
      {key: "type", label: "Type", value: (t) => t.type || "", cell: (t) => t.type || "—"},
      {key: "location", label: "Location", value: (t) => t.location[1] * 1e6 + t.location[0], cell: (t) => cellText(t.location)},
      {key: "duration", label: "Duration", value: (t) => t.duration, num: true},
      {key: "priority", label: "Priority", value: (t) => t.priority, num: true},
      {key: "depends", label: "Depends on", value: (t) => t.depends_on.join(", "), cell: (t) => t.depends_on.join(", ") || "—"},
      {key: "status", label: "Status", value: (t) => t.status, cell: (t) => t.status.replace("_", " ")},
      {key: "requirements", label: "Requirements", value: (t) => profileText(t.requirements), className: "profile-text"},
    ]});
}
