// The site page's editor panel: one robot or task form at a time, and what a map click does to it.
//
// A form opened here POSTs (new) or PATCHes (existing) its body on submit; the API's refusal
// goes next to its fields (FieldErrors) and nothing is lost. While a form is open a click
// on the map puts that cell into the form (a robot's start, a task's location) once
// the form was typed in, so what was typed is never thrown away; an untouched form may be
// replaced by the one the click opens.

import {patch, post} from "../../api.js";
import {announce, h} from "../../dom.js";
import {field, input, watchDirty} from "../../forms.js";

/** Two inputs for a cell, in a fieldset: `{box, x, y, set(cell)}`. */
export function cellFields(legend, cell) {
  const x = input({inputmode: "numeric", size: "4", value: cell ? String(cell[0]) : ""});
  const y = input({inputmode: "numeric", size: "4", value: cell ? String(cell[1]) : ""});
  const box = h("fieldset", {class: "cell-fields"}, h("legend", {}, legend), field("x", x).wrap, field("y", y).wrap);
  const set = ([cx, cy]) => {
    x.value = String(cx);
    y.value = String(cy);
    x.dispatchEvent(new Event("input", {bubbles: true}));  // a field fixed by the map loses its error too
  };
  return {box, x, y, set};
}

export function formButtons(saveLabel, onCancel) {
  return h("div", {class: "actions"}, h("button", {type: "submit"}, saveLabel),
    h("button", {type: "button", class: "secondary", onclick: onCancel}, "Cancel"));
}

/** `R1`, `R2`…: the first `prefix + k` not taken. */
export function nextName(prefix, taken) {
  const names = new Set(taken);
  for (let k = 1; ; k += 1) if (!names.has(`${prefix}${k}`)) return `${prefix}${k}`;
}

export class Editor {
  /** `page`: the site page (`base`, `reload()`, `map`, `select(selection)`). */
  constructor(page) {
    this.page = page;
    this.element = h("section", {class: "editor card", "aria-label": "Editor"});
    this.form = null;
    this.cell = null;
    this.openedFromMap = false;
  }

  get isOpen() {
    return Boolean(this.form);
  }

  get isDirty() {
    return Boolean(this.form && this.form.dataset.dirty === "true");
  }

  showIdle(buttons) {
    this.form = null;
    this.cell = null;
    this.subject = null;
    this.element.replaceChildren(h("h2", {}, "Edit the site"),
      h("p", {class: "muted"}, "Choose “Place a robot” or “Place a task” and click on the map (or focus the map, move with "
        + "the arrow keys and press Enter), or use the buttons below. “Draw obstacles”: drag a rectangle over the map."),
      h("div", {class: "actions"}, buttons));
  }

  close() {
    this.page.showIdle();
    this.page.select(null);
    if (this.openedFromMap) this.page.map.svg.focus();
    this.openedFromMap = false;
  }

  /**
   * Show `form` (its FieldErrors `errors`, the control to focus, its `cell` fields, the `subject`
   * {kind, name} it edits): on submit
   * POST (`id` null) or PATCH `body()` to the site's `kind`s, announce, reload and close.
   */
  open(form, {errors, focus, kind, id, body, cell, subject = null}) {
    const path = `${this.page.base}/${kind.toLowerCase()}s`;
    watchDirty(form);
    form.addEventListener("submit", async (event) => {
      event.preventDefault();
      errors.clear();
      try {
        const saved = id === null ? await post(path, body()) : await patch(`${path}/${id}`, body());
        announce(`${kind} ${saved.name} ${id === null ? "added" : "saved"}`);
        await this.page.reload();
        this.close();
      } catch (error) {
        if (error.status === 401) return;
        errors.show(error);
      }
    });
    this.form = form;
    this.cell = cell;
    this.subject = subject;
    this.element.replaceChildren(form);
    focus.focus();
    if (focus.select) focus.select();
  }

  /** A map click while a form is open: put `where` into the form's cell. False if no form takes it. */
  takeCell(where) {
    if (!this.form || !this.cell) return false;
    this.cell.set(where);
    announce(`${this.form.dataset.form === "robot" ? "Start" : "Location"} set to ${where[0]}, ${where[1]}`);
    return true;
  }
}
