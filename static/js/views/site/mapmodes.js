// What clicking the site page's map does: inspect, place a robot or a task, draw obstacles.
//
// "Draw obstacles" takes a rectangle (drag, or Enter at two corners): if its first cell is
// an obstacle the rectangle's obstacles are removed, else all its cells become obstacles —
// one `PATCH /v1/sites/ID`, one revision, whatever the rectangle's size. The API is the
// judge: a rectangle over a robot or a task is refused with the names of what stands there
// (said under the map), and nothing changes.

import {patch} from "../../api.js";
import {announce, cellText, h} from "../../dom.js";
import {openRobot} from "./robots.js";
import {openTask} from "./tasks.js";

const MODES = [["inspect", "Inspect"], ["robot", "Place a robot"], ["task", "Place a task"], ["obstacle", "Draw obstacles"]];

/** The cells of the rectangle with corners `from` and `to`. */
export function rectCells(from, to) {
  const cells = [];
  for (let y = Math.min(from[1], to[1]); y <= Math.max(from[1], to[1]); y += 1) {
    for (let x = Math.min(from[0], to[0]); x <= Math.max(from[0], to[0]); x += 1) cells.push([x, y]);
  }
  return cells;
}

/** The obstacles after toggling the rectangle `from`–`to` (see the module comment): `{obstacles, added, removed}`. */
export function toggledObstacles(obstacles, from, to) {
  const key = ([x, y]) => `${x},${y}`;
  const blocked = new Set(obstacles.map(key));
  const cells = rectCells(from, to);
  if (blocked.has(key(from))) {
    const gone = new Set(cells.map(key).filter((k) => blocked.has(k)));
    return {obstacles: obstacles.filter((c) => !gone.has(key(c))), added: 0, removed: gone.size};
  }
  const fresh = cells.filter((c) => !blocked.has(key(c)));
  return {obstacles: [...obstacles, ...fresh], added: fresh.length, removed: 0};
}

export class MapModes {
  constructor(page) {
    this.page = page;
    this.mode = "inspect";
    this.errors = h("div", {class: "map-errors", role: "alert"});
    this.element = h("fieldset", {class: "modes"}, h("legend", {}, "Clicking the map will"),
      MODES.map(([value, label]) => {
        const radio = h("input", {type: "radio", name: "map-mode", value, checked: value === this.mode, id: `mode-${value}`});
        radio.addEventListener("change", () => this.setMode(value));
        return h("span", {class: "mode"}, radio, h("label", {for: `mode-${value}`}, label));
      }));
  }

  setMode(mode) {
    this.mode = mode;
    this.page.map.rectMode = mode === "obstacle";
    this.page.map.help.textContent = mode === "obstacle"
      ? "Drag over the map (or Enter at one corner, move, Enter at the other) to add obstacles; start on an obstacle to remove them."
      : "Click a cell, or focus the map and use the arrow keys and Enter.";
  }

  /** A click (or Enter) on `cell` in the inspect, robot or task mode. */
  onCell(cell) {
    const {page} = this;
    const {editor, state} = page;
    this.errors.replaceChildren();
    const at = ([x, y]) => x === cell[0] && y === cell[1];
    // A form that was typed in keeps what was typed: the click only sets its cell.
    if (editor.isDirty && editor.takeCell(cell)) return;
    editor.openedFromMap = true;
    if (this.mode === "robot") {
      openRobot(page, null, cell);
    } else if (this.mode === "task") {
      openTask(page, null, cell);
    } else {
      const robot = state.robots.find((r) => at(r.start));
      const stack = state.tasks.filter((t) => at(t.location));
      if (robot) {
        openRobot(page, robot, null);
      } else if (stack.length) {
        // Tasks stacked on a cell: each click opens the next one.
        const open = editor.subject && editor.subject.kind === "task" ? stack.findIndex((t) => t.name === editor.subject.name) : -1;
        openTask(page, stack[(open + 1) % stack.length], null);
      } else {
        editor.openedFromMap = false;
        if (!editor.takeCell(cell)) page.select(null);
      }
    }
  }

  /** A rectangle drawn in the obstacle mode. */
  async onRect(from, to) {
    const {page} = this;
    this.errors.replaceChildren();
    const change = toggledObstacles(page.state.site.obstacles, from, to);
    const area = from[0] === to[0] && from[1] === to[1] ? `Cell ${cellText(from)}` : `Cells ${cellText(from)} to ${cellText(to)}`;
    if (!change.added && !change.removed) return;
    try {
      await patch(page.base, {obstacles: change.obstacles});
      const done = `${area}: ${change.added ? `${change.added} obstacles added` : `${change.removed} obstacles removed`}`;
      announce(done);
      await page.reload();
      page.map.readout.textContent = done;
    } catch (error) {
      if (error.status === 401) return;
      const lines = error.errors.length ? error.errors.map((e) => `${e.field}: ${e.message}`) : [error.summary];
      this.errors.replaceChildren(h("p", {class: "form-errors-title"}, `${area} were not changed`),
        h("ul", {}, lines.map((line) => h("li", {}, line))));
    }
  }
}
