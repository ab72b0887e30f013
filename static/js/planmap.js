// The plan's 2D map: the site at a time step of the plan, read from the plan result.
//
// Robots stand where their paths put them (`paths`: the last entry `[x, y, t]` with t ≤ the
// step; a robot stays put after its last entry), tasks are waiting, in progress or done by
// the schedule (`start`, `end`; a task the snapshot already marks done is done), every
// robot's path is drawn, and a time slider with Play (1–20 steps a second) moves through
// the plan. Selecting a robot (on the map's key, in the Gantt chart or the assignment)
// draws its path thick and marks its tasks; selecting a task draws its dependency arrows.
// Nothing is recomputed: positions and states are looked up in the result.

import {h, newId} from "./dom.js";
import {SiteMap} from "./sitemap.js";

const SPEEDS = [1, 2, 5, 10, 20];

/** Where each robot stands at step `t`: the last path entry with time ≤ t (robots stay put after). */
export function positionsAt(paths, snapshotRobots, t) {
  const out = {};
  for (const robot of snapshotRobots) {
    const path = paths[robot.name] || [];
    let at = robot.start;
    for (const [x, y, time] of path) {
      if (time > t) break;
      at = [x, y];
    }
    out[robot.name] = at;
  }
  return out;
}

/** A task's state at step `t` by its schedule entry: done (end ≤ t), in progress (start ≤ t < end), waiting. */
export function taskStateAt(entry, t) {
  if (!entry) return "unassigned";
  if (entry.end <= t) return "done";
  if (entry.start <= t) return "in_progress";
  return "waiting";
}

/** The last step of the plan: its makespan, else the last path entry or task end. */
export function horizonOf(result) {
  const m = (result.metrics || {}).makespan;
  const ends = (result.schedule || []).map((e) => e.end);
  const lasts = Object.values(result.paths || {}).map((p) => (p.length ? p[p.length - 1][2] : 0));
  return Math.max(0, m || 0, ...ends, ...lasts);
}

export class PlanMap {
  /** `snapshot` and `result` of the plan; `onTime(t)` and `onSelect(selection)` tell the page. */
  constructor({snapshot, result, onTime = () => {}, onSelect = () => {}}) {
    this.snapshot = snapshot;
    this.result = result;
    this.onTime = onTime;
    this.onSelectChange = onSelect;
    this.horizon = horizonOf(result);
    this.schedule = new Map((result.schedule || []).map((e) => [e.task, e]));
    this.t = 0;
    this.selected = null;
    this.timer = 0;
    this.map = new SiteMap({label: "Site map of the plan at the chosen step", interactive: true,
      onCell: (cell) => this.onCell && this.onCell(cell), onSelect: (selection) => this.select(selection, true)});
    const sliderId = newId("plan-step");
    this.slider = h("input", {type: "range", min: "0", max: String(this.horizon), step: "1", value: "0", id: sliderId,
      "aria-valuetext": "step 0"});
    this.slider.addEventListener("input", () => { this.pause(); this.setTime(Number(this.slider.value)); });
    this.stepText = h("output", {for: sliderId, class: "step-text", "aria-live": "off"});
    this.play = h("button", {type: "button", class: "secondary play"}, "Play");
    this.play.addEventListener("click", () => (this.timer ? this.pause() : this.start()));
    this.speed = h("select", {id: newId("speed"), "aria-label": "Steps per second"},
      SPEEDS.map((v) => h("option", {value: String(v), selected: v === 5}, `${v} steps/s`)));
    this.speed.addEventListener("change", () => { if (this.timer) { this.pause(); this.start(); } });
    this.summary = h("p", {class: "map-summary", "aria-live": "polite"});
    this.controls = h("div", {class: "time-controls"}, this.play,
      h("label", {for: sliderId, class: "visually-hidden"}, "Time step"), this.slider, this.stepText);
    this.map.tools.append(this.speed);
    this.element = h("div", {class: "plan-map"}, this.controls, this.map.element, this.summary);
  }

  destroy() {
    this.pause();
    this.map.destroy();
  }

  start() {
    if (this.t >= this.horizon) this.setTime(0);
    const perSecond = Number(this.speed.value);
    this.play.textContent = "Pause";
    this.timer = window.setInterval(() => {
      if (this.t >= this.horizon) { this.pause(); return; }
      this.setTime(this.t + 1);
    }, 1000 / perSecond);
  }

  pause() {
    if (this.timer) window.clearInterval(this.timer);
    this.timer = 0;
    this.play.textContent = "Play";
  }

  /** The tasks with their state at step `t` (the snapshot's done tasks are done). */
  tasksAt(t) {
    return (this.snapshot.tasks || []).map((task) => {
      const entry = this.schedule.get(task.name);
      const state = task.status === "done" ? "done" : taskStateAt(entry, t);
      return {...task, state, robot: entry ? entry.robot : null};
    });
  }

  setTime(t) {
    this.t = Math.max(0, Math.min(this.horizon, t));
    this.slider.value = String(this.t);
    this.slider.setAttribute("aria-valuetext", `step ${this.t} of ${this.horizon}`);
    this.stepText.textContent = `${this.t} / ${this.horizon}`;
    this.draw();
    this.onTime(this.t);
  }

  select(selection, fromMap = false) {
    this.selected = selection;
    this.draw();
    if (fromMap) this.onSelectChange(selection);
  }

  draw() {
    const robots = this.snapshot.robots || [];
    const positions = positionsAt(this.result.paths || {}, robots, this.t);
    const tasks = this.tasksAt(this.t);
    this.map.draw({site: this.snapshot.site, robots: robots.map((r, k) => ({...r, at: positions[r.name], colourIndex: k,
      extra: `${(this.result.assignment || {})[r.name]?.length || 0} tasks`})), tasks, paths: this.result.paths || {},
    selected: this.selected});
    const count = {waiting: 0, in_progress: 0, done: 0, unassigned: 0};
    for (const task of tasks) count[task.state] += 1;
    this.summary.textContent = `At step ${this.t}: ${count.done} done, ${count.in_progress} in progress, ${count.waiting} waiting`
      + (count.unassigned ? `, ${count.unassigned} nobody does` : "") + ".";
  }
}
