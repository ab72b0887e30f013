// The 2D site map (SVG): obstacles, robots, tasks, paths, the selection; also the editor.
//
// Cell [x, y] is the unit square at (x, y) of the viewBox (x to the right, y down, as in
// the scenario schema). Obstacles are one path, so a 2048 × 2048 site stays one element.
//
// * Labels are unique short forms of the names (labels.js: `agv-01` is `ag1`, `anchor-01`
//   `an1`), sized to their cell and shown once cells are large enough to read them (zoom
//   in with the − / + buttons; the map scrolls in its own box). Every robot and task has a
//   <title> with its full name, the line under the map names what is under the pointer,
//   the cursor or a tap, and the key beside the map lists every label with its full name
//   (a button that selects it).
// * Tasks on one cell (storeys) are drawn as a stack with their number; the stack's top
//   is the first of them not done yet.
// * Dependency arrows are drawn for the selected task only (to it from what it needs,
//   from it to what needs it); a selected robot's path is drawn thick, the others faded.
// * A click, or Enter/Space on the keyboard cursor (arrows move it, Shift: 5 cells, Home:
//   0, 0), calls `onCell([x, y])`. In rectangle mode (`rectMode = true`) a drag from one
//   cell to another — or Enter at one corner and Enter at the other, Escape to cancel —
//   calls `onRect(from, to)` once (a click is a 1 × 1 rectangle).

import {colour, h, newId, s} from "./dom.js";
import {uniqueLabels} from "./labels.js";

const LABEL_MIN_PX = 7;  // a label is shown when its letters are at least this tall on screen
const ZOOMS = [1, 1.5, 2, 3, 4, 6];
export const TASK_STATES = {waiting: "waiting", in_progress: "in progress", done: "done", unassigned: "nobody assigned",
  pending: "to do", cancelled: "cancelled"};

/** The font size (cell units) of a label of `text` inside a box `width` cells wide. */
function fontFor(text, width, max) {
  return Math.min(max, width / (0.62 * Math.max(1, text.length)));
}

const cellKey = ([x, y]) => `${x},${y}`;

export class SiteMap {
  /** `onCell(cell)`, `onRect(from, to)`, `onSelect({kind, name})`; `label`: the map's accessible name. */
  constructor({onCell = null, onRect = null, onSelect = null, label = "Site map", interactive = true} = {}) {
    this.onCell = onCell;
    this.onRect = onRect;
    this.onSelect = onSelect;
    this.interactive = interactive;
    this.rectMode = false;
    this.anchor = null;
    this.drag = null;
    this.cursor = [0, 0];
    this.zoom = 1;
    this.data = {site: {width: 1, height: 1, obstacles: []}, robots: [], tasks: [], paths: null, selected: null};
    this.uid = newId("map");
    this.svg = s("svg", {class: "site-map", role: interactive ? "application" : "img", "aria-label": label,
      "aria-roledescription": "site map", xmlns: "http://www.w3.org/2000/svg"});
    this.readout = h("p", {class: "map-readout", "aria-live": "polite"}, " ");
    this.help = h("p", {class: "hint map-help", id: `${this.uid}-help`},
      interactive ? "Click a cell, or focus the map and use the arrow keys and Enter." : "");
    if (interactive) {
      this.svg.setAttribute("tabindex", "0");
      this.svg.setAttribute("aria-describedby", this.help.id);
      this.svg.addEventListener("keydown", (event) => this.key(event));
      this.svg.addEventListener("focus", () => { this.showCursor(true); this.describe(this.cursor); });
      this.svg.addEventListener("blur", () => this.showCursor(false));
    }
    this.svg.addEventListener("click", (event) => this.click(event));
    this.svg.addEventListener("pointerdown", (event) => this.pointerDown(event));
    this.svg.addEventListener("pointermove", (event) => this.pointerMove(event));
    this.svg.addEventListener("pointerup", (event) => this.pointerUp(event));
    this.svg.addEventListener("pointercancel", () => { this.drag = null; this.showPreview(null); });
    this.zoomOut = h("button", {type: "button", class: "secondary small", "aria-label": "Zoom out", onclick: () => this.setZoom(-1)}, "−");
    this.zoomIn = h("button", {type: "button", class: "secondary small", "aria-label": "Zoom in", onclick: () => this.setZoom(1)}, "+");
    this.zoomText = h("span", {class: "muted zoom-text", "aria-live": "polite"}, "100 %");
    this.scroll = h("div", {class: "map-scroll"}, this.svg);
    this.legend = h("ul", {class: "map-legend", "aria-label": "Legend"});
    this.keyList = h("div", {class: "map-key"});
    this.tools = h("div", {class: "map-tools"}, this.zoomOut, this.zoomText, this.zoomIn);
    this.element = h("figure", {class: "map-figure"}, this.tools,
      this.scroll, h("figcaption", {}, this.readout, this.help, this.legend));
    this.resize = new ResizeObserver(() => this.labelsByScale());
    this.resize.observe(this.svg);
  }

  destroy() {
    this.resize.disconnect();
  }

  setZoom(direction) {
    const k = Math.max(0, Math.min(ZOOMS.length - 1, ZOOMS.indexOf(this.zoom) + direction));
    this.zoom = ZOOMS[k];
    this.svg.style.width = `${this.zoom * 100}%`;
    this.zoomText.textContent = `${Math.round(this.zoom * 100)} %`;
    this.zoomOut.disabled = k === 0;
    this.zoomIn.disabled = k === ZOOMS.length - 1;
    this.labelsByScale();
  }

  /** Draw `site` with `robots` (`name`, `start` or `at`, `status`), `tasks` (`name`, `location`,
   *  `depends_on`, `state`), optional `paths` {robot: [[x, y, t]]} and `selected` {kind, name}. */
  draw({site, robots = [], tasks = [], paths = null, selected = null}) {
    this.data = {site, robots, tasks, paths, selected};
    const {width: W, height: H} = site;
    this.svg.setAttribute("viewBox", `0 0 ${W} ${H}`);
    this.svg.style.aspectRatio = `${W} / ${H}`;
    this.svg.dataset.width = W;
    this.svg.dataset.height = H;
    this.blocked = new Set((site.obstacles || []).map(([x, y]) => y * W + x));
    const labels = uniqueLabels([...robots.map((r) => r.name), ...tasks.map((t) => t.name)]);
    this.robotLabel = new Map(robots.map((r, k) => [r.name, labels[k]]));
    this.taskLabel = new Map(tasks.map((t, k) => [t.name, labels[robots.length + k]]));
    this.stacks = new Map();
    for (const task of tasks) {
      const key = cellKey(task.location);
      if (!this.stacks.has(key)) this.stacks.set(key, []);
      this.stacks.get(key).push(task);
    }
    const sel = selected || {};
    const parts = [
      s("defs", {},
        s("pattern", {id: `${this.uid}-grid`, width: 1, height: 1, patternUnits: "userSpaceOnUse"},
          s("path", {d: "M1 0H0V1", fill: "none", stroke: "#c9ced6", "stroke-width": 0.04})),
        s("marker", {id: `${this.uid}-arrow`, viewBox: "0 0 10 10", refX: 9, refY: 5, markerWidth: 5, markerHeight: 5,
          orient: "auto-start-reverse"}, s("path", {d: "M0 0L10 5L0 10z", class: "arrow-head"}))),
      s("rect", {x: 0, y: 0, width: W, height: H, class: "ground"}),
    ];
    if (Math.max(W, H) <= 120) parts.push(s("rect", {x: 0, y: 0, width: W, height: H, fill: `url(#${this.uid}-grid)`}));
    let d = "";
    for (const [x, y] of site.obstacles || []) d += `M${x} ${y}h1v1h-1z`;
    if (d) parts.push(s("path", {d, class: "obstacles"}, s("title", {}, `${site.obstacles.length} obstacle cells`)));
    if (paths) parts.push(this.pathLayer(robots, paths, sel));
    parts.push(this.taskLayer(sel), this.dependencyLayer(tasks, sel), this.robotLayer(robots, sel));
    this.cursorRect = s("rect", {class: "cursor", width: 1, height: 1, x: this.cursor[0], y: this.cursor[1], visibility: "hidden"});
    this.preview = s("rect", {class: "rect-preview", visibility: "hidden"});
    parts.push(this.cursorRect, this.preview);
    this.svg.replaceChildren(...parts);
    this.clampCursor();
    this.labelsByScale();
    this.drawLegend();
    this.drawKey();
  }

  pathLayer(robots, paths, sel) {
    const layer = s("g", {class: "paths"});
    robots.forEach((robot, index) => {
      const path = paths[robot.name];
      if (!path || path.length < 2) return;
      const mine = sel.kind === "robot" && sel.name === robot.name;
      const cls = ["path", mine && "selected", sel.kind === "robot" && !mine && "faded"].filter(Boolean).join(" ");
      layer.append(s("polyline", {points: path.map(([x, y]) => `${x + 0.5},${y + 0.5}`).join(" "), class: cls,
        stroke: colour(robot.colourIndex ?? index), "data-path": robot.name}, s("title", {}, `path of ${robot.name}`)));
    });
    return layer;
  }

  /** The task on top of a stack: the first not done (the storey being built), else the last. */
  static top(stack) {
    return stack.find((t) => t.state !== "done") || stack[stack.length - 1];
  }

  taskLayer(sel) {
    const layer = s("g", {class: "tasks"});
    for (const stack of this.stacks.values()) {
      const [x, y] = stack[0].location;
      const top = SiteMap.top(stack);
      const chosen = sel.kind === "task" && stack.some((t) => t.name === sel.name);
      const robotsTask = sel.kind === "robot" && stack.some((t) => t.robot === sel.name);
      const shown = chosen ? stack.find((t) => t.name === sel.name) : top;
      const label = this.taskLabel.get(shown.name);
      const g = s("g", {class: ["task", shown.state && `task-${shown.state}`, (chosen || robotsTask) && "selected",
        stack.length > 1 && "stacked"].filter(Boolean).join(" "), "data-task": shown.name, "data-cell": cellKey([x, y])});
      for (let k = Math.min(stack.length, 3) - 1; k >= 1; k -= 1) {
        g.append(s("rect", {x: x + 0.14 + 0.07 * k, y: y + 0.14 - 0.07 * k, width: 0.72, height: 0.72, rx: 0.08, class: "storey"}));
      }
      const fs = fontFor(label, 0.66, 0.34);
      g.append(s("rect", {x: x + 0.14, y: y + 0.14, width: 0.72, height: 0.72, rx: 0.08}),
        s("text", {x: x + 0.5, y: y + 0.5, class: "label task-label", "font-size": fs, "data-fs": fs}, label));
      if (stack.length > 1) {
        g.append(s("circle", {cx: x + 0.86, cy: y + 0.16, r: 0.17, class: "stack-badge"}),
          s("text", {x: x + 0.86, y: y + 0.16, class: "label stack-count", "font-size": 0.22, "data-fs": 0.22}, String(stack.length)));
      }
      g.append(s("title", {}, stack.map((t) => `task ${t.name} at ${x}, ${y}${t.state ? ` (${TASK_STATES[t.state] || t.state})` : ""}`)
        .join("\n") + (stack.length > 1 ? `\n${stack.length} tasks on this cell (storeys)` : "")));
      layer.append(g);
    }
    return layer;
  }

  dependencyLayer(tasks, sel) {
    const layer = s("g", {class: "dependencies"});
    if (sel.kind !== "task") return layer;
    const byName = new Map(tasks.map((t) => [t.name, t]));
    const selected = byName.get(sel.name);
    if (!selected) return layer;
    const edges = [...(selected.depends_on || []).map((dep) => [dep, selected.name]),
      ...tasks.filter((t) => (t.depends_on || []).includes(selected.name)).map((t) => [selected.name, t.name])];
    for (const [fromName, toName] of edges) {
      const from = byName.get(fromName);
      const to = byName.get(toName);
      if (!from || !to) continue;
      const [x1, y1] = [from.location[0] + 0.5, from.location[1] + 0.5];
      const [x2, y2] = [to.location[0] + 0.5, to.location[1] + 0.5];
      const len = Math.hypot(x2 - x1, y2 - y1) || 1;
      const shorten = Math.min(0.45, len / 3);
      layer.append(s("line", {x1, y1, x2: x2 - (x2 - x1) / len * shorten, y2: y2 - (y2 - y1) / len * shorten,
        class: "dependency", "marker-end": `url(#${this.uid}-arrow)`}, s("title", {}, `${toName} depends on ${fromName}`)));
    }
    return layer;
  }

  robotLayer(robots, sel) {
    const layer = s("g", {class: "robots"});
    robots.forEach((robot, index) => {
      const [x, y] = robot.at || robot.start;
      const label = this.robotLabel.get(robot.name);
      const offline = robot.status === "offline";
      const fs = fontFor(label, 0.62, 0.34);
      layer.append(s("g", {class: ["robot", offline && "offline", sel.name === robot.name && sel.kind === "robot" && "selected"]
        .filter(Boolean).join(" "), "data-robot": robot.name},
        s("circle", {cx: x + 0.5, cy: y + 0.5, r: 0.36, fill: offline ? null : colour(robot.colourIndex ?? index)}),
        s("text", {x: x + 0.5, y: y + 0.5, class: "label inside", "font-size": fs, "data-fs": fs}, label),
        s("title", {}, `robot ${robot.name} at ${x}, ${y}${offline ? " (offline)" : ""}`)));
    });
    return layer;
  }

  drawLegend() {
    const {robots, tasks, paths, selected} = this.data;
    const states = [...new Set(tasks.map((t) => t.state).filter(Boolean))];
    const item = (swatch, text) => h("li", {}, h("span", {class: `legend-swatch ${swatch}`, "aria-hidden": "true"}), text);
    const items = [];
    if (robots.length) items.push(item("robot", "robot (label inside)"));
    if (robots.some((r) => r.status === "offline")) items.push(item("robot-offline", "robot offline"));
    if (states.length) for (const state of ["waiting", "pending", "in_progress", "done", "unassigned", "cancelled"]) {
      if (states.includes(state)) items.push(item(`task-${state}`, `task ${TASK_STATES[state]}`));
    } else if (tasks.length) items.push(item("task", "task"));
    if ([...this.stacks.values()].some((stack) => stack.length > 1)) items.push(item("stacked", "tasks stacked on one cell (storeys)"));
    if ((this.data.site.obstacles || []).length) items.push(item("obstacle", "obstacle"));
    if (paths) items.push(item("path", "path of a robot"));
    if (selected) items.push(item("selected", `selected ${selected.kind}`));
    if (selected && selected.kind === "task") items.push(item("dependency", "depends on (arrow to the dependant)"));
    this.legend.replaceChildren(...items);
  }

  drawKey() {
    const {robots, tasks, selected} = this.data;
    const entry = (kind, name, label, extra, swatch) => {
      const pressed = Boolean(selected && selected.kind === kind && selected.name === name);
      return h("li", {}, h("button", {type: "button", class: "key-item", "aria-pressed": String(pressed),
        [`data-${kind}`]: name, onclick: () => this.onSelect && this.onSelect(pressed ? null : {kind, name})},
        h("span", {class: `key-label ${swatch}`}, label), h("span", {class: "key-name"}, name),
        extra ? h("span", {class: "key-extra muted"}, extra) : null));
    };
    this.keyList.replaceChildren(
      robots.length ? h("div", {}, h("h3", {}, `Robots (${robots.length})`), h("ul", {class: "key-list"},
        robots.map((r) => entry("robot", r.name, this.robotLabel.get(r.name), r.status === "offline" ? "offline" : r.extra || "",
          r.status === "offline" ? "offline" : "robot")))) : null,
      tasks.length ? h("div", {}, h("h3", {}, `Tasks (${tasks.length})`), h("ul", {class: "key-list"},
        tasks.map((t) => entry("task", t.name, this.taskLabel.get(t.name),
          [t.state && (TASK_STATES[t.state] || t.state), (this.stacks.get(cellKey(t.location)) || []).length > 1 && "stacked"]
            .filter(Boolean).join(" · "), `task-${t.state || "plain"}`)))) : null);
    for (const robot of robots) {
      const swatch = this.keyList.querySelector(`button[data-robot="${CSS.escape(robot.name)}"] .key-label`);
      if (swatch && robot.status !== "offline") swatch.style.background = colour(robot.colourIndex ?? robots.indexOf(robot));
    }
  }

  labelsByScale() {
    const px = this.svg.clientWidth / this.data.site.width;
    for (const text of this.svg.querySelectorAll("text[data-fs]")) {
      text.classList.toggle("too-small", Number(text.dataset.fs) * px < LABEL_MIN_PX);
    }
  }

  cellAt(event) {
    const matrix = this.svg.getScreenCTM();
    if (!matrix) return null;
    const point = new DOMPoint(event.clientX, event.clientY).matrixTransform(matrix.inverse());
    const x = Math.floor(point.x);
    const y = Math.floor(point.y);
    const {width, height} = this.data.site;
    return x >= 0 && y >= 0 && x < width && y < height ? [x, y] : null;
  }

  /** What stands on `cell`, in words (full names). */
  whatIs([x, y]) {
    const {site, robots} = this.data;
    const things = [];
    if (this.blocked && this.blocked.has(y * site.width + x)) things.push("obstacle");
    for (const robot of robots) {
      const [rx, ry] = robot.at || robot.start;
      if (rx === x && ry === y) things.push(`robot ${robot.name}${robot.status === "offline" ? " (offline)" : ""}`);
    }
    const stack = (this.stacks && this.stacks.get(cellKey([x, y]))) || [];
    for (const task of stack) things.push(`task ${task.name}${task.state ? ` (${TASK_STATES[task.state] || task.state})` : ""}`);
    if (stack.length > 1) things.push(`${stack.length} tasks stacked`);
    return things.length ? things.join(", ") : "free";
  }

  describe(cell) {
    this.readout.textContent = `Cell ${cell[0]}, ${cell[1]}: ${this.whatIs(cell)}`;
  }

  // ---- pointer and keyboard

  click(event) {
    if (this.rectMode) return;  // the pointer handlers made the rectangle
    const cell = this.cellAt(event);
    if (!cell) return;
    this.cursor = cell;
    this.moveCursor();
    this.describe(cell);
    if (this.onCell) this.onCell(cell);
  }

  pointerDown(event) {
    const cell = this.cellAt(event);
    if (!cell || !this.rectMode || event.button > 0) return;
    event.preventDefault();
    this.drag = {from: cell, to: cell};
    this.svg.setPointerCapture?.(event.pointerId);
    this.showPreview(this.drag);
  }

  pointerMove(event) {
    const cell = this.cellAt(event);
    if (!cell) return;
    this.describe(cell);
    if (this.drag) {
      this.drag.to = cell;
      this.showPreview(this.drag);
    }
  }

  pointerUp(event) {
    if (!this.drag) return;
    const {from} = this.drag;
    const to = this.cellAt(event) || this.drag.to;
    this.drag = null;
    this.showPreview(null);
    this.cursor = to;
    this.moveCursor();
    if (this.onRect) this.onRect(from, to);
  }

  showPreview(rect) {
    if (!this.preview) return;
    if (!rect) {
      this.preview.setAttribute("visibility", "hidden");
      return;
    }
    const [x0, x1] = [Math.min(rect.from[0], rect.to[0]), Math.max(rect.from[0], rect.to[0])];
    const [y0, y1] = [Math.min(rect.from[1], rect.to[1]), Math.max(rect.from[1], rect.to[1])];
    for (const [k, v] of Object.entries({x: x0, y: y0, width: x1 - x0 + 1, height: y1 - y0 + 1})) this.preview.setAttribute(k, v);
    this.preview.setAttribute("visibility", "visible");
    this.readout.textContent = `Cells ${x0}, ${y0} to ${x1}, ${y1}: ${(x1 - x0 + 1) * (y1 - y0 + 1)} cells`;
  }

  key(event) {
    const moves = {ArrowLeft: [-1, 0], ArrowRight: [1, 0], ArrowUp: [0, -1], ArrowDown: [0, 1]};
    if (moves[event.key]) {
      const step = event.shiftKey ? 5 : 1;
      this.cursor = [this.cursor[0] + moves[event.key][0] * step, this.cursor[1] + moves[event.key][1] * step];
    } else if (event.key === "Home") {
      this.cursor = [0, 0];
    } else if (event.key === "Escape" && this.anchor) {
      this.anchor = null;
      this.showPreview(null);
    } else if (event.key === "Enter" || event.key === " ") {
      if (this.rectMode) {
        if (!this.anchor) {
          this.anchor = [...this.cursor];
          this.showPreview({from: this.anchor, to: this.cursor});
          event.preventDefault();
          return;
        }
        const from = this.anchor;
        this.anchor = null;
        this.showPreview(null);
        if (this.onRect) this.onRect(from, [...this.cursor]);
      } else if (this.onCell) {
        this.onCell([...this.cursor]);
      }
      event.preventDefault();
      return;
    } else {
      return;
    }
    event.preventDefault();
    this.clampCursor();
    this.moveCursor();
    if (this.anchor) this.showPreview({from: this.anchor, to: this.cursor});
    else this.describe(this.cursor);
  }

  clampCursor() {
    const {width, height} = this.data.site;
    this.cursor = [Math.max(0, Math.min(width - 1, this.cursor[0])), Math.max(0, Math.min(height - 1, this.cursor[1]))];
  }

  moveCursor() {
    if (!this.cursorRect) return;
    this.cursorRect.setAttribute("x", this.cursor[0]);
    this.cursorRect.setAttribute("y", this.cursor[1]);
  }

  showCursor(visible) {
    if (this.cursorRect) this.cursorRect.setAttribute("visibility", visible ? "visible" : "hidden");
  }

  setCursor(cell) {
    this.cursor = [...cell];
    this.clampCursor();
    this.moveCursor();
  }
}
