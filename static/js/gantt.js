// The schedule as a Gantt chart (SVG), read from the plan result (never recomputed).
//
// One row per robot, one bar per task (`schedule[]`: `start`–`end`) coloured by the task's
// type (`type`, else the site's task list), with the task's name inside the bar when it
// fits, else its short label (labels.js), beside the bar when there is room; the full name
// is the bar's <title> and in the assignment table. Before a bar, a hatched bar for the
// travel (from the robot's previous task's end — in a schedule in rounds, no earlier than
// its round's start — to its `arrival`) and a pale one for the wait at the task
// (`arrival`–`start`: for its dependencies, which end at `release`, or for other robots). Dashed lines
// where rounds begin (a schedule in rounds). The axis is clock time when the site gives
// the length of a step (`step_s`; step 0 is when the plan was requested), else steps;
// a red line marks *now* (with a clock), a blue one the step the plan map shows.

import {h, s} from "./dom.js";
import {uniqueLabels} from "./labels.js";

const LEFT = 132;
const RIGHT = 24;
const ROW = 34;
const TOP = 30;
const CHAR_PX = 6.9;  // 12 px bold system font, a little generous
/** Colours for task types: dark enough for white text (WCAG AA) and far apart. */
export const TYPE_PALETTE = ["#1f5fa8", "#b2432f", "#2d7a3c", "#7d4ab0", "#9a5b00", "#0f6f75", "#9c2f6b", "#4d5b16",
  "#5b4636", "#3440a0", "#7a3a12", "#1d6b52"];
const NICE_SECONDS = [1, 2, 5, 10, 15, 30, 60, 120, 300, 600, 900, 1800, 3600, 7200, 10800, 21600, 43200, 86400, 172800, 604800];

/** Round tick step: 1, 2 or 5 × 10^k giving at most ~10 ticks over `span`. */
export function tickStep(span) {
  const raw = Math.max(1, span / 10);
  const power = 10 ** Math.floor(Math.log10(raw));
  for (const m of [1, 2, 5, 10]) if (m * power >= raw) return m * power;
  return 10 * power;
}

/** A tick step in steps whose length in seconds is a round duration, ~10 ticks over `span` steps. */
export function clockTickStep(span, stepS) {
  const raw = Math.max(stepS, (span * stepS) / 10);
  const seconds = NICE_SECONDS.find((n) => n >= raw) || Math.ceil(raw / 604800) * 604800;
  return Math.max(1, Math.round(seconds / stepS));
}

/** `origin` + `seconds` as a clock ("14:05"; with the day when the chart spans days, "Tue 09:00"). */
export function clockText(origin, seconds, withDay = false) {
  const at = new Date(origin.getTime() + seconds * 1000);
  const time = at.toLocaleTimeString([], {hour: "2-digit", minute: "2-digit"});
  return withDay ? `${at.toLocaleDateString([], {weekday: "short"})} ${time}` : time;
}

/** A colour per task type, in the order of `types` (sorted, distinct). */
export function typeColours(types) {
  const distinct = [...new Set(types.map((t) => t || ""))].sort();
  return new Map(distinct.map((t, k) => [t, TYPE_PALETTE[k % TYPE_PALETTE.length]]));
}

export class Gantt {
  /**
   * `robots` (names, in order), `schedule` (plan result), `rounds` (metrics.search.rounds),
   * `makespan`, `stepS` (seconds per step or null), `origin` (Date of step 0 or null),
   * `typeOf(task)` (a task's type when the entry has none), `onSelect({kind, name})`.
   */
  constructor({robots, schedule, rounds = [], makespan = null, stepS = null, origin = null, typeOf = () => "",
    onSelect = null, titleId, descId}) {
    this.robots = robots;
    this.schedule = schedule;
    this.onSelect = onSelect;
    this.stepS = stepS;
    this.origin = origin;
    this.end = Math.max(1, makespan || 0, ...schedule.map((e) => e.end));
    this.plot = Math.max(720, Math.min(2400, this.end * 4));
    this.width = LEFT + this.plot + RIGHT;
    this.height = TOP + robots.length * ROW + 10;
    this.type = (entry) => entry.type ?? typeOf(entry.task) ?? "";
    this.colours = typeColours(schedule.map((e) => this.type(e)));
    const labels = uniqueLabels(schedule.map((e) => e.task));
    this.short = new Map(schedule.map((e, k) => [e.task, labels[k]]));
    this.svg = s("svg", {class: "gantt", viewBox: `0 0 ${this.width} ${this.height}`, width: this.width, role: "img",
      "aria-labelledby": titleId, "aria-describedby": descId, preserveAspectRatio: "xMinYMin meet"});
    this.draw(rounds);
  }

  x(t) {
    return LEFT + (t / this.end) * this.plot;
  }

  draw(rounds) {
    const {svg, height} = this;
    const axis = s("g", {class: "axis"});
    const clock = Boolean(this.stepS);
    const step = clock ? clockTickStep(this.end, this.stepS) : tickStep(this.end);
    const withDay = clock && this.origin && this.end * this.stepS > 86400;
    for (let t = 0; t <= this.end; t += step) {
      let text = String(t);
      if (clock) {
        text = this.origin ? clockText(this.origin, t * this.stepS, withDay) : elapsed(t * this.stepS);
      }
      axis.append(s("line", {x1: this.x(t), x2: this.x(t), y1: TOP - 4, y2: height - 8, class: "tick"}),
        s("text", {x: this.x(t), y: TOP - 12, class: "tick-label"}, text));
    }
    svg.append(axis);
    const roundStart = new Map();
    for (const r of rounds) {
      if (r.round === null || r.round === undefined) continue;
      roundStart.set(r.round, r.start);
      if (!r.start) continue;
      svg.append(s("line", {x1: this.x(r.start), x2: this.x(r.start), y1: TOP - 4, y2: height - 8, class: "round-line"},
        s("title", {}, `round ${r.round} starts at step ${r.start}`)));
    }
    this.robots.forEach((robot, index) => {
      const y = TOP + index * ROW;
      const row = s("g", {class: "row", "data-robot": robot});
      const name = robot.length > 17 ? `${robot.slice(0, 16)}…` : robot;
      row.append(s("text", {x: LEFT - 8, y: y + ROW / 2 + 4, class: "row-label",
        onclick: () => this.onSelect && this.onSelect({kind: "robot", name: robot})}, name, s("title", {}, robot)),
      s("line", {x1: LEFT, x2: this.width - RIGHT, y1: y + ROW, y2: y + ROW, class: "row-line"}));
      const entries = this.schedule.filter((e) => e.robot === robot).sort((a, b) => a.start - b.start);
      const from = entries.map((entry, k) => {
        const before = k > 0 ? entries[k - 1].end : 0;
        return roundStart.has(entry.round) ? Math.max(before, roundStart.get(entry.round)) : before;
      });
      entries.forEach((entry, k) => {
        const arrival = entry.arrival ?? entry.start;
        if (arrival > from[k]) {
          row.append(s("rect", {x: this.x(from[k]), y: y + 10, width: this.x(arrival) - this.x(from[k]), height: ROW - 20,
            class: "travel"}, s("title", {}, `${robot}: travel to ${entry.task}, steps ${from[k]}–${arrival}`)));
        }
        if (entry.start > arrival) {
          const why = entry.release !== undefined && entry.release > arrival ? ` (its dependencies end at step ${entry.release})` : "";
          row.append(s("rect", {x: this.x(arrival), y: y + 10, width: this.x(entry.start) - this.x(arrival), height: ROW - 20,
            class: "wait"}, s("title", {}, `${robot}: waits at ${entry.task}, steps ${arrival}–${entry.start}${why}`)));
        }
      });
      // Bars after the travel and waits, so a label beside a bar is never covered; it may use the
      // room up to the next task's travel.
      entries.forEach((entry, k) => {
        const limit = k + 1 < entries.length ? this.x(Math.min(from[k + 1], entries[k + 1].arrival ?? entries[k + 1].start))
          : this.width - RIGHT;
        row.append(this.bar(robot, entry, y, limit));
      });
      svg.append(row);
    });
    this.nowLine = s("g", {class: "now", visibility: "hidden"},
      s("line", {y1: TOP - 6, y2: height - 8}), s("text", {y: TOP - 22, class: "now-label"}, "now"));
    this.cursorLine = s("g", {class: "cursor-line", visibility: "hidden"}, s("line", {y1: TOP - 4, y2: height - 8}));
    svg.append(this.nowLine, this.cursorLine);
    this.tick();
  }

  bar(robot, entry, y, limit) {
    const x0 = this.x(entry.start);
    const w = Math.max(3, this.x(entry.end) - x0);
    const colour = this.colours.get(this.type(entry)) || TYPE_PALETTE[0];
    const clock = this.stepS && this.origin
      ? ` (${clockText(this.origin, entry.start * this.stepS)}–${clockText(this.origin, entry.end * this.stepS)})` : "";
    const where = entry.round === null || entry.round === undefined ? "" : `, round ${entry.round}`;
    const g = s("g", {class: "bar", "data-task": entry.task, "data-robot": robot,
      onclick: () => this.onSelect && this.onSelect({kind: "task", name: entry.task})},
    s("rect", {x: x0, y: y + 4, width: w, height: ROW - 8, rx: 3, fill: colour}),
    s("title", {}, `${robot}: ${entry.task}${this.type(entry) ? ` (${this.type(entry)})` : ""}, steps ${entry.start}–${entry.end}${clock}${where}`));
    const room = limit - (x0 + w) - 6;
    const fits = (text) => text.length * CHAR_PX + 8 <= w;
    let text = null;
    let inside = true;
    if (fits(entry.task)) text = entry.task;
    else if (fits(this.short.get(entry.task))) text = this.short.get(entry.task);
    else if (this.short.get(entry.task).length * CHAR_PX <= room) { text = this.short.get(entry.task); inside = false; }
    if (text) {
      g.append(s("text", {x: inside ? x0 + 4 : x0 + w + 4, y: y + ROW / 2 + 4, class: inside ? "bar-label" : "bar-label beside"}, text));
    }
    return g;
  }

  /** Show the step the plan map is at. */
  setCursor(t) {
    const line = this.cursorLine.querySelector("line");
    line.setAttribute("x1", this.x(t));
    line.setAttribute("x2", this.x(t));
    this.cursorLine.setAttribute("visibility", "visible");
  }

  /** Move the *now* line (with a clock and step 0's time; hidden when now is outside the plan). */
  tick(now = Date.now()) {
    if (!this.stepS || !this.origin) return null;
    const step = (now - this.origin.getTime()) / 1000 / this.stepS;
    const shown = step >= 0 && step <= this.end;
    this.nowLine.setAttribute("visibility", shown ? "visible" : "hidden");
    if (shown) {
      for (const node of this.nowLine.children) {
        node.setAttribute(node.tagName === "line" ? "x1" : "x", this.x(step));
        if (node.tagName === "line") node.setAttribute("x2", this.x(step));
      }
    }
    return shown ? step : null;
  }

  /** Highlight a robot's row or a task's bar (`null`: nothing). */
  select(selected) {
    for (const node of this.svg.querySelectorAll(".selected")) node.classList.remove("selected");
    if (!selected) return;
    const attr = selected.kind === "robot" ? "data-robot" : "data-task";
    for (const node of this.svg.querySelectorAll(`[${attr}="${CSS.escape(selected.name)}"]`)) node.classList.add("selected");
  }

  /** The chart's legend: the task types' colours, travel, wait, rounds, now and the map's step. */
  legend() {
    const item = (swatch, text, style = "") => h("span", {class: "legend-item"},
      h("span", {class: `swatch ${swatch}`, style, "aria-hidden": "true"}), text);
    return h("p", {class: "legend"},
      [...this.colours].map(([type, colour]) => item("type", type || "(no type)", `background:${colour}`)),
      item("travel", "travel"), item("wait", "waiting at the task"),
      this.svg.querySelector(".round-line") ? item("round", "a round begins") : null,
      this.stepS && this.origin ? item("now", "now") : null, item("cursor", "the step the map shows"));
  }
}

function elapsed(seconds) {
  const hours = Math.floor(seconds / 3600);
  const minutes = Math.floor((seconds % 3600) / 60);
  return `${hours}:${String(minutes).padStart(2, "0")}`;
}
