// Editors of a robot's Capability Profile and a task's Task Description.
//
// One row per attribute. The kinds live on the server (app/engine/capabilities): each row of
// the site's vocabulary (`GET /v1/sites/{id}/attributes`) carries its `hint` in words and its
// `form`, the controls of a capability value and of a requirement (key, label, input, options)
// and the key a bare requirement value means. This module knows only the inputs (quantity,
// level, names, boolean, text) and the options every judged requirement has (hard, weight).
// An attribute the vocabulary does not know is sent as typed: the rules cannot judge it, the
// LLM stage is asked about it. Values are not checked here: the API checks them and its
// message appears in the row of the attribute it names.

import {h, newId} from "./dom.js";
import {input, numberOrText, select} from "./forms.js";

const NOT_DECLARED = "not declared: the rules cannot judge it";

function names(text) {
  return String(text).split(",").map((part) => part.trim()).filter(Boolean);
}

function labelled(label, control) {
  control.id = control.id || newId("p");
  return h("span", {class: "mini-field"}, h("label", {for: control.id}, label), control);
}

function rawText(value) {
  if (value === undefined || value === null) return "";
  if (Array.isArray(value)) return value.join(", ");
  if (typeof value === "object") return JSON.stringify(value);
  return String(value);
}

/**
 * The inputs a control of a kind's form may name: `(control, value) -> {element, read(), empty}`.
 * `read()` is the typed value, undefined when left empty; `empty` what a capability sends then.
 */
const INPUTS = {
  quantity(control, value) {
    const element = input({value: rawText(value), inputmode: "decimal", placeholder: control.placeholder || undefined});
    return {element, read: () => numberOrText(element.value), empty: ""};
  },
  level(control, value) {
    const element = select([["", "—"], ...control.options], value ?? "");
    return {element, read: () => element.value || undefined, empty: ""};
  },
  names(control, value) {
    const element = input({value: rawText(value), placeholder: control.placeholder || undefined});
    return {element, read: () => (names(element.value).length ? names(element.value) : undefined), empty: []};
  },
  boolean(control, value) {
    const element = select([["true", "yes"], ["false", "no"]], value === false ? "false" : "true");
    return {element, read: () => element.value === "true", empty: false};
  },
  text(control, value) {
    const element = input({value: rawText(value), placeholder: control.placeholder || undefined});
    return {element, read: () => element.value, empty: ""};
  },
};

function make(control, value) {
  const made = INPUTS[control.input](control, value);
  return {...made, node: labelled(control.label, made.element)};
}

/** Controls for one capability value of attribute `spec` (null: not declared): `{nodes, read()}`. */
function capabilityControls(spec, value) {
  if (!spec) {
    const control = input({value: rawText(value)});
    return {nodes: [labelled("Value", control)], read: () => numberOrText(control.value) ?? ""};
  }
  const made = make(spec.form.value, value);
  return {nodes: [made.node], read: () => made.read() ?? made.empty};
}

/** A requirement typed in words (or as JSON) on an attribute the vocabulary does not know. */
function undeclaredRequirement(raw) {
  const control = input({value: rawText(raw), placeholder: "what is needed, in words"});
  return {nodes: [labelled("Requirement", control)], read: () => {
    const text = control.value.trim();
    if (/^[[{]/.test(text)) {
      try { return JSON.parse(text); } catch { return text; }
    }
    return numberOrText(text) ?? "";
  }};
}

/** Controls for one requirement on attribute `spec` (null: not declared): `{nodes, read()}`. */
function requirementControls(spec, raw) {
  if (!spec) return undeclaredRequirement(raw);
  const form = spec.form;
  if (!form.judged) {  // the whole requirement is one value, for the LLM stage
    const made = make(form.requirement[0], raw);
    return {nodes: [made.node], read: () => String(made.read() ?? "").trim()};
  }
  const body = raw !== null && typeof raw === "object" && !Array.isArray(raw) ? {...raw} : {[form.bare_key]: raw};
  const parts = form.requirement.map((control) => [control.key, make(control, body[control.key])]);
  const nodes = parts.map(([, made]) => made.node);
  const hard = h("input", {type: "checkbox", checked: body.hard !== false});
  hard.id = newId("hard");
  nodes.push(h("span", {class: "mini-field check"}, hard, h("label", {for: hard.id}, "Hard (must)")));
  const weight = input({value: rawText(body.weight), inputmode: "decimal", placeholder: "1", size: "4"});
  nodes.push(labelled("Weight", weight));
  return {nodes, read: () => {
    const out = {};
    for (const [key, made] of parts) {
      const value = made.read();
      if (value !== undefined) out[key] = value;
    }
    if (!hard.checked) out.hard = false;
    const w = numberOrText(weight.value);
    if (w !== undefined) out.weight = w;
    return out;
  }};
}

/**
 * `new ProfileEditor({key: "capabilities" | "requirements", vocabulary, value})`:
 * `element`, `value()` (the object to send; throws an Error with `errors` for an
 * attribute named twice), `resolver` for FieldErrors.
 */
export class ProfileEditor {
  constructor({key, vocabulary, value = {}, title}) {
    this.key = key;
    this.vocabulary = new Map(vocabulary.map((spec) => [spec.name, spec]));
    this.rows = [];
    const listId = newId("attributes");
    this.listId = listId;
    this.list = h("datalist", {id: listId},
      vocabulary.map((spec) => h("option", {value: spec.name, label: spec.description || spec.kind})));
    this.body = h("div", {class: "profile-rows"});
    this.empty = h("p", {class: "muted empty-rows"}, key === "capabilities" ? "No capabilities yet." : "No requirements yet: any robot can do it.");
    const addLabel = key === "capabilities" ? "Add a capability" : "Add a requirement";
    this.element = h("fieldset", {class: "profile"},
      h("legend", {}, title),
      this.list, this.empty, this.body,
      h("button", {type: "button", class: "secondary small", onclick: () => this.addRow("", undefined, true)}, addLabel));
    this.container = this.element;
    for (const [name, raw] of Object.entries(value || {})) this.addRow(name, raw, false);
    this.refreshEmpty();
    this.resolver = (path) => this.locate(path);
  }

  refreshEmpty() {
    this.empty.hidden = this.rows.length > 0;
  }

  addRow(name, raw, focus) {
    const row = {name};
    const legend = h("legend", {}, name || "New attribute");
    const attribute = input({value: name, list: this.listId, placeholder: "payload_kg", spellcheck: "false"});
    const kindNote = h("span", {class: "kind-note"});
    const controls = h("span", {class: "row-controls"});
    const remove = h("button", {type: "button", class: "link danger small"}, "Remove");
    const node = h("fieldset", {class: "profile-row"}, legend,
      h("span", {class: "row-head"}, labelled("Attribute", attribute), kindNote, remove), controls);
    const render = (value) => {
      const spec = this.vocabulary.get(attribute.value.trim()) || null;
      kindNote.textContent = attribute.value.trim() ? (spec ? spec.hint : NOT_DECLARED) : "";
      const made = this.key === "capabilities" ? capabilityControls(spec, value) : requirementControls(spec, value);
      controls.replaceChildren(...made.nodes);
      row.read = made.read;
    };
    attribute.addEventListener("change", () => {
      const label = attribute.value.trim();
      legend.textContent = label || "New attribute";
      remove.setAttribute("aria-label", `Remove ${label || "this attribute"}`);
      render(undefined);
    });
    remove.setAttribute("aria-label", `Remove ${name || "this attribute"}`);
    remove.addEventListener("click", () => {
      node.remove();
      this.rows = this.rows.filter((r) => r !== row);
      this.refreshEmpty();
      this.element.querySelector("button.secondary").focus();
    });
    row.node = node;
    row.attribute = attribute;
    render(raw);
    this.rows.push(row);
    this.body.append(node);
    this.refreshEmpty();
    if (focus) attribute.focus();
    return row;
  }

  value() {
    const out = {};
    const errors = [];
    for (const row of this.rows) {
      const name = row.attribute.value.trim();
      if (!name) continue;
      if (Object.hasOwn(out, name)) errors.push({field: `${this.key}.${name}`, message: `${name} is listed twice: keep one row`});
      out[name] = row.read();
    }
    if (errors.length) throw Object.assign(new Error("an attribute is listed twice"), {errors});
    return out;
  }

  locate(path) {
    if (path === this.key) return {container: this.element, control: null};
    if (!path.startsWith(`${this.key}.`)) return null;
    const rest = path.slice(this.key.length + 1);
    const row = this.rows.find((r) => rest === r.attribute.value.trim() || rest.startsWith(`${r.attribute.value.trim()}.`)
      || rest.startsWith(`${r.attribute.value.trim()}[`));
    return row ? {container: row.node, control: row.node.querySelector(".row-controls input, .row-controls select") || row.attribute}
      : {container: this.element, control: null};
  }
}
