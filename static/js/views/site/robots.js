// The site page's robots: the form (new or existing) and the table (filter, sort, pages).

import {cellText, h, profileText} from "../../dom.js";
import {FieldErrors, cellValue, field, input, select} from "../../forms.js";
import {ProfileEditor} from "../../profile.js";
import {entityCard} from "./cards.js";
import {cellFields, formButtons, nextName} from "./editor.js";

/** Open the form of `robot` (null: a new one, at `cell` if given) in the page's editor. */
export function openRobot(page, robot, cell) {
  const {state} = page;
  const isNew = !robot;
  const name = input({value: robot ? robot.name : nextName("R", state.robots.map((r) => r.name)), required: true});
  const type = input({value: robot ? robot.type : "", placeholder: "crane, mobile manipulator…"});
  const start = cellFields("Start cell", cell || (robot && robot.start));
  const status = select(state.choices.robot_statuses, robot ? robot.status : state.choices.robot_statuses[0]);
  const capabilities = new ProfileEditor({key: "capabilities", vocabulary: state.vocabulary, value: robot ? robot.capabilities : {},
    title: "Capabilities"});
  const description = h("textarea", {rows: "2"}, robot ? robot.description : "");
  const f = {name: field("Name", name), type: field("Type", type), status: field("Status", status),
    description: field("Description", description, {wide: true})};
  const form = h("form", {class: "entity-form", "aria-labelledby": "robot-form-title", novalidate: true, "data-form": "robot"});
  const errors = new FieldErrors(form);
  errors.bind("name", f.name.wrap, name).bind("type", f.type.wrap, type).bind("start", start.box, start.x)
    .bind("status", f.status.wrap, status).bind("description", f.description.wrap, description)
    .resolve(capabilities.resolver);
  form.append(h("h2", {id: "robot-form-title"}, isNew ? "New robot" : `Robot ${robot.name}`),
    h("div", {class: "grid-fields"}, f.name.wrap, f.type.wrap, start.box, f.status.wrap),
    capabilities.element, f.description.wrap,
    formButtons(isNew ? "Add robot" : "Save robot", () => page.editor.close()));
  page.editor.open(form, {errors, focus: name, kind: "Robot", id: isNew ? null : robot.id, cell: start,
    subject: robot && {kind: "robot", name: robot.name},
    body: () => ({name: name.value, type: type.value, start: cellValue(start.x, start.y), status: status.value,
      capabilities: capabilities.value(), description: description.value})});
  if (robot) page.select({kind: "robot", name: robot.name});
}

/** The robots card: a heading and the table; `update()` redraws it from the page's state. */
export function robotsCard(page) {
  return entityCard(page, {kind: "robot", title: "Robots", items: () => page.state.robots,
    onEdit: (r) => openRobot(page, r, null),
    deleting: () => ({text: "Plans made before keep their own copy of the site.", label: "Delete robot", query: ""}),
    columns: [
      {key: "name", label: "Name", value: (r) => r.name},
      {key: "type", label: "Type", value: (r) => r.type || "", cell: (r) => r.type || "—"},
      {key: "start", label: "Start", value: (r) => r.start[1] * 1e6 + r.start[0], cell: (r) => cellText(r.start)},
      {key: "status", label: "Status", value: (r) => r.status},
      {key: "capabilities", label: "Capabilities", value: (r) => profileText(r.capabilities), className: "profile-text"},
    ]});
}
