// Form helpers: labelled inputs, and the API's validation messages shown next to the field.
//
// The API answers a rejected body with 422 and `errors: [{field, message}]`, `field` a path
// into the body (`start`, `capabilities.payload_kg`, `robots[1].start`, `options.w`).
// FieldErrors maps each path to the form control it belongs to: the bound path equal to
// it, else the longest bound path it starts with (`start[0]` -> `start`); a message no
// control claims goes to the form's summary. A message goes away as soon as its field is
// changed (the next submit asks the API again). Nothing is validated here: the API is the
// one validator, the form only shows what it says.

import {h, newId} from "./dom.js";

/** A labelled control: `{wrap, control, id}`; `hint` becomes its description. */
export function field(label, control, {hint, wide = false} = {}) {
  const id = control.id || newId("f");
  control.id = id;
  const parts = [h("label", {for: id}, label), control];
  if (hint) {
    const hintId = `${id}-hint`;
    parts.push(h("p", {class: "hint", id: hintId}, hint));
    control.setAttribute("aria-describedby", hintId);
  }
  return {wrap: h("div", {class: ["field", wide && "wide"]}, parts), control, id};
}

export function input(attrs = {}) {
  return h("input", {type: "text", autocomplete: "off", ...attrs});
}

export function select(options, value, attrs = {}) {
  const control = h("select", attrs);
  for (const option of options) {
    const [optValue, label] = Array.isArray(option) ? option : [option, option];
    control.append(h("option", {value: optValue, selected: String(optValue) === String(value)}, label));
  }
  return control;
}

/** `"12"` -> 12, `"0.5 t"` -> "0.5 t", `""` -> undefined: numbers stay numbers. */
export function numberOrText(text) {
  const trimmed = String(text).trim();
  if (trimmed === "") return undefined;
  return /^[-+]?(\d+\.?\d*|\.\d+)([eE][-+]?\d+)?$/.test(trimmed) ? Number(trimmed) : trimmed;
}

/** A cell from two inputs: `[x, y]` of numbers where they are integers, else the text (the API says why). */
export function cellValue(xInput, yInput) {
  return [numberOrText(xInput.value) ?? null, numberOrText(yInput.value) ?? null];
}

/** Cells from text such as `"3,4; 5,6"` or one `x,y` per line; a part that is not `x,y` is sent as given. */
export function cellsFromText(text) {
  return String(text).split(/[;\n]+/).map((part) => part.trim()).filter(Boolean).map((part) => {
    const match = part.match(/^\[?\s*(-?\d+)\s*[, ]\s*(-?\d+)\s*\]?$/);
    return match ? [Number(match[1]), Number(match[2])] : part;
  });
}

export function cellsToText(cells) {
  return (cells || []).map(([x, y]) => `${x},${y}`).join("; ");
}

/** The validator's wording in plain words (the API's message otherwise): `String should have at
 *  least 1 character` → `must not be empty`, `Input should be greater than or equal to 1` →
 *  `must be at least 1`. What is wrong is the API's to say; this only says it in the form's words. */
const PLAIN = [
  [/^String should have at least 1 character$/, () => "must not be empty"],
  [/^String should have at least (\d+) characters$/, (n) => `needs at least ${n} characters`],
  [/^String should have at most (\d+) characters?$/, (n) => `may have at most ${n} characters`],
  [/^Input should be greater than or equal to (.+)$/, (n) => `must be at least ${n}`],
  [/^Input should be less than or equal to (.+)$/, (n) => `must be at most ${n}`],
  [/^Input should be greater than (.+)$/, (n) => `must be more than ${n}`],
  [/^Input should be less than (.+)$/, (n) => `must be less than ${n}`],
  [/^Input should be a valid integer.*$/, () => "must be a whole number"],
  [/^Input should be a finite number$/, () => "must be a number (not infinite)"],
  [/^Input should be a valid number.*$/, () => "must be a number"],
  [/^Input should be a valid boolean.*$/, () => "must be yes or no"],
  [/^Field required$/, () => "is required"],
  [/^Extra inputs are not permitted$/, () => "is not a field this form can send"],
  [/^Input should be ((?:'[^']*'(?:, | or )?)+)$/, (list) => `must be one of ${list.replace(/'/g, "").replace(/ or /g, ", ")}`],
];

export function plainMessage(message) {
  const text = String(message ?? "");
  for (const [pattern, say] of PLAIN) {
    const match = text.match(pattern);
    if (match) return say(...match.slice(1));
  }
  return text;
}

function unmark(control) {
  control.removeAttribute("aria-invalid");
  const ids = (control.getAttribute("aria-describedby") || "").split(" ").filter((id) => id && !id.endsWith("-error"));
  if (ids.length) control.setAttribute("aria-describedby", ids.join(" "));
  else control.removeAttribute("aria-describedby");
}

/** Whether a form was typed in since `watch(form)`: `form.dataset.dirty` ("true" after any input or change). */
export function watchDirty(form) {
  const mark = () => { form.dataset.dirty = "true"; };
  form.addEventListener("input", mark);
  form.addEventListener("change", mark);
  return form;
}

export class FieldErrors {
  /** `form`: the form; its summary (role=alert) is put first in it. */
  constructor(form) {
    this.form = form;
    this.bindings = new Map();
    this.resolvers = [];
    this.shown = [];
    this.listening = [];
    this.summary = h("div", {class: "form-errors", role: "alert", hidden: true, tabindex: "-1"});
    form.prepend(this.summary);
  }

  /** Messages for `path` (and paths under it) go after `container`'s content; `control` is marked invalid. */
  bind(path, container, control = null) {
    this.bindings.set(path, {container, control});
    return this;
  }

  /** Forget every binding and resolver (a form whose parts come and go binds them again). */
  forget() {
    this.bindings.clear();
    this.resolvers = [];
    return this;
  }

  /** `resolver(field)` returns `{container, control}` or null: for controls made on the fly (profile rows). */
  resolve(resolver) {
    this.resolvers.push(resolver);
    return this;
  }

  locate(path) {
    for (const resolver of this.resolvers) {
      const found = resolver(path);
      if (found) return found;
    }
    if (this.bindings.has(path)) return this.bindings.get(path);
    let best = null;
    let bestLength = -1;
    for (const [bound, target] of this.bindings) {
      if ((path.startsWith(`${bound}.`) || path.startsWith(`${bound}[`)) && bound.length > bestLength) {
        best = target;
        bestLength = bound.length;
      }
    }
    return best;
  }

  clear() {
    for (const stop of this.listening.splice(0)) stop();
    for (const node of this.shown) node.remove();
    this.shown = [];
    for (const control of this.form.querySelectorAll("[aria-invalid]")) unmark(control);
    this.summary.hidden = true;
    this.summary.replaceChildren();
  }

  /** The field of `control` was changed: its messages go; the summary goes with the last one. */
  fixed(control, notes) {
    for (const note of notes) note.remove();
    this.shown = this.shown.filter((node) => !notes.includes(node));
    unmark(control);
    if (!this.shown.length && !this.summary.querySelector("li")) {
      this.summary.hidden = true;
      this.summary.replaceChildren();
    }
  }

  /** Show `error` (an ApiError, or any Error): field messages in place, the rest in the summary. */
  show(error) {
    this.clear();
    const unplaced = [];
    const notes = new Map();  // control -> its messages
    let first = null;
    for (const {field: path, message} of error.errors || []) {
      const target = this.locate(path || "");
      if (!target) {
        unplaced.push(path ? `${path}: ${plainMessage(message)}` : plainMessage(message));
        continue;
      }
      const id = newId("e") + "-error";
      const note = h("p", {class: "field-error", id}, h("span", {class: "visually-hidden"}, "Error: "), plainMessage(message));
      target.container.append(note);
      this.shown.push(note);
      if (target.control) {
        target.control.setAttribute("aria-invalid", "true");
        const described = target.control.getAttribute("aria-describedby");
        target.control.setAttribute("aria-describedby", described ? `${described} ${id}` : id);
        first = first || target.control;
        notes.set(target.control, [...(notes.get(target.control) || []), note]);
      }
    }
    for (const [control, mine] of notes) {
      // The container holds the field's other controls (a cell's x and y, a profile row's value):
      // a change to any of them fixes the field.
      const container = mine[0].parentNode;
      const stop = () => {
        container.removeEventListener("input", onChange);
        container.removeEventListener("change", onChange);
      };
      const onChange = () => {
        stop();
        this.fixed(control, mine);
      };
      container.addEventListener("input", onChange);
      container.addEventListener("change", onChange);
      this.listening.push(stop);
    }
    const title = error.name === "ApiError" ? (error.problem.title || "The request was refused") : "Something went wrong";
    const placed = (error.errors || []).length - unplaced.length;
    const lines = [...unplaced];
    if (!(error.errors || []).length && error.message) lines.push(error.message);
    this.summary.append(h("p", {class: "form-errors-title"}, title + (placed ? ` — see the ${placed === 1 ? "field" : `${placed} fields`} marked below` : "")));
    if (lines.length) this.summary.append(h("ul", {}, lines.map((line) => h("li", {}, line))));
    this.summary.hidden = false;
    (first || this.summary).focus();
  }
}
