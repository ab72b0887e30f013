"""One browser tab of the viewer: its own GUI (viser's per-client GUI), its own scene, its own clock.

Every tab chooses its site and plan, plays, pauses and scrubs time, and shows or hides
paths, labels and obstacles without affecting other tabs. The GUI:

* **Plan**: site and plan selectors (the sites the tab's key may see; a site's succeeded
  plans, newest first, a re-plan named with the plan and step it started from, or the site
  as it is now when it has none), "Follow new plans" (off at first: a newer plan of the
  shown site is announced and offered with a *Show plan #N* button; on: the tab switches to
  it), the plan's summary.
* **Time**: the time-step slider, Play/Pause, steps per second, Space-time.
* **Show**: paths, robot labels, task labels (off at first for a site with more than
  :data:`~app.viewer.scene.MANY_TASK_LABELS` tasks), obstacles, and the legend.
* **Details**: robot and task selectors (a click on a robot or a task in the scene selects
  it too: the selected robot gets a halo, its path a thick line and its tasks an outline;
  a selected task gets the outline and its robot the halo) and the selected one's profile,
  requirements, assignment and suitability.

A tab shows only the sites its :class:`~app.viewer.door.Identity` may see (the API's
tenancy rule); a tab without one (or whose key is revoked) shows none.

Thread-safety: viser runs GUI callbacks on its thread pool, the viewer's ticker calls
:meth:`ClientSession.tick` and its poller :meth:`ClientSession.on_catalog`; each takes the
session's lock. Values the code itself assigns to GUI inputs come back as events without
a client and are ignored.
"""

from __future__ import annotations

import logging
import threading
from collections.abc import Callable
from dataclasses import replace
from typing import Any, Literal, Protocol, TypeVar

import viser

from app.viewer.details import LEGEND, md, plan_summary, robot_details, task_details
from app.viewer.door import Identity
from app.viewer.draw import SceneDrawing
from app.viewer.scene import (
    PlanScene,
    SceneError,
    Selection,
    ViewOptions,
    build_scene,
    default_options,
)
from app.viewer.store import Catalog, PlanEntry, StoreUnavailable

log = logging.getLogger("hvbta.viewer")

SPEEDS: tuple[str, ...] = ("1", "2", "5", "10", "20", "50", "100")
DEFAULT_SPEED = "5"
NO_SITES = "(no sites yet)"
NO_PLAN = "(no plan: the site as it is now)"
NOTHING = "—"
HINT = "Click a robot or a task in the scene, or choose one above."
SIGNED_OUT = ("**Not signed in.** This viewer shows each site manager their own sites: open it from the "
              "dashboard (a plan's page, *Open in the 3D viewer*).")

_T = TypeVar("_T")


def set_value(handle: viser.GuiInputHandle[_T], value: _T) -> None:
    """Set a GUI input's value (every client sees it). viser defines the setter apart from the
    getter, so mypy takes ``value`` for a read-only property."""
    handle.value = value  # type: ignore[misc]  # the setter exists (see above)


class Source(Protocol):
    """What a session reads: the viewer's :class:`~app.viewer.store.PlanStore`."""

    def plan(self, plan_id: int) -> tuple[dict[str, Any], dict[str, Any]]: ...
    def site_document(self, site_id: int) -> dict[str, Any]: ...


def _user(handler: Callable[[], None]) -> Callable[[viser.GuiEvent], None]:
    """A GUI callback that runs ``handler`` only for changes a user made (not the code)."""

    def callback(event: viser.GuiEvent) -> None:
        if event.client is not None:
            handler()

    return callback


class ClientSession:
    """The state and GUI of one connected browser tab."""

    def __init__(self, client: viser.ClientHandle, source: Source, catalog: Catalog, *,
                 identity: Identity | None = None, problem: str | None = None):
        self.client = client
        self.source = source
        self.identity = identity
        self.catalog = catalog.visible_to(identity)
        self.newer: PlanEntry | None = None
        self.lock = threading.RLock()
        self.site_id: int | None = None
        self.plan_id: int | None = None
        self.scene: PlanScene | None = None
        self.drawing: SceneDrawing | None = None
        self.t = 0.0
        self.playing = False
        self.options = ViewOptions()
        self.problem = problem
        with self.lock:
            self._build_gui()
            self._fill_sites()
            self._choose_initial()

    # ---- GUI

    def _build_gui(self) -> None:
        gui = self.client.gui
        with gui.add_folder("Plan"):
            self.site_dd = gui.add_dropdown("Site", (NO_SITES,))
            self.plan_dd = gui.add_dropdown("Plan", (NO_PLAN,))
            self.follow_cb = gui.add_checkbox("Follow new plans", False,
                                              hint="On: when a newer plan of this site succeeds, show it at once. "
                                                   "Off: it is announced and offered below.")
            self.newer_btn = gui.add_button("Show the newer plan", visible=False)
            self.summary_md = gui.add_markdown("")
        with gui.add_folder("Time"):
            self.time_slider = gui.add_slider("Time step", min=0, max=0, step=1, initial_value=0)
            self.play_btn = gui.add_button("Play", icon=viser.Icon.PLAYER_PLAY)
            self.speed_dd = gui.add_dropdown("Steps per second", SPEEDS, initial_value=DEFAULT_SPEED)
            self.space_time_cb = gui.add_checkbox("Space-time", False, hint="Lift every path by time: height is the time step.")
        with gui.add_folder("Show"):
            self.paths_cb = gui.add_checkbox("Paths", True)
            self.labels_cb = gui.add_checkbox("Robot labels", True)
            self.task_labels_cb = gui.add_checkbox("Task labels", True)
            self.obstacles_cb = gui.add_checkbox("Obstacles", True)
            with gui.add_folder("Legend", expand_by_default=False):
                gui.add_markdown(LEGEND)
        with gui.add_folder("Details"):
            self.robot_dd = gui.add_dropdown("Robot", (NOTHING,))
            self.task_dd = gui.add_dropdown("Task", (NOTHING,))
            self.details_md = gui.add_markdown(HINT)

        self.site_dd.on_update(_user(self._on_site))
        self.plan_dd.on_update(_user(self._on_plan))
        self.time_slider.on_update(_user(self._on_slider))
        self.play_btn.on_click(lambda _e: self.toggle_play())
        self.newer_btn.on_click(lambda _e: self.show_newer())
        self.space_time_cb.on_update(_user(lambda: self.set_options(space_time=self.space_time_cb.value)))
        self.paths_cb.on_update(_user(lambda: self.set_options(paths=self.paths_cb.value)))
        self.labels_cb.on_update(_user(lambda: self.set_options(labels=self.labels_cb.value)))
        self.task_labels_cb.on_update(_user(lambda: self.set_options(task_labels=self.task_labels_cb.value)))
        self.obstacles_cb.on_update(_user(lambda: self.set_options(obstacles=self.obstacles_cb.value)))
        self.robot_dd.on_update(_user(lambda: self.select("robot", self.robot_dd.value)))
        self.task_dd.on_update(_user(lambda: self.select("task", self.task_dd.value)))
        self.client.scene.on_click()(self._on_scene_click)

    @property
    def speed(self) -> float:
        return float(self.speed_dd.value)

    def _site_label(self, site_id: int) -> str:
        entry = self.catalog.site(site_id)
        return entry.label if entry else f"#{site_id}"

    def _fill_sites(self) -> None:
        labels = tuple(s.label for s in self.catalog.sites) or (NO_SITES,)
        self.site_dd.options = labels
        if self.site_id is not None and self.catalog.site(self.site_id):
            set_value(self.site_dd, self._site_label(self.site_id))

    def _plans_of(self, site_id: int) -> tuple[PlanEntry, ...]:
        return tuple(self.catalog.plans.get(site_id, ()))

    def _fill_plans(self) -> None:
        plans = self._plans_of(self.site_id) if self.site_id is not None else ()
        self.plan_dd.options = tuple(p.label for p in plans) or (NO_PLAN,)
        if self.plan_id is not None:
            label = next((p.label for p in plans if p.id == self.plan_id), None)
            if label:
                set_value(self.plan_dd, label)

    def _choose_initial(self) -> None:
        latest = self.catalog.latest_plan()
        if latest is not None:
            self.show(latest.site_id, latest.id, reframe=True)
        elif self.catalog.sites:
            self.show(self.catalog.sites[0].id, None, reframe=True)
        else:
            self.summary_md.content = self.problem or (SIGNED_OUT if self.identity is None else
                                                       "No sites yet: import one through the API (`POST /v1/sites/import`).")

    # ---- showing a plan

    def show(self, site_id: int, plan_id: int | None, *, reframe: bool = False) -> bool:
        """Show ``plan_id`` of ``site_id`` (None: the site as it is now). False, with the reason shown, if it cannot."""
        with self.lock:
            if self.catalog.site(site_id) is None:  # not a site this tab may see
                return False
            title = f"{self._site_label(site_id)}, " + (f"plan #{plan_id}" if plan_id is not None else "no plan yet")
            try:
                if plan_id is not None:
                    snapshot, result = self.source.plan(plan_id)
                    scene = build_scene(snapshot, result)
                else:
                    scene = build_scene(self.source.site_document(site_id), None)
            except (SceneError, StoreUnavailable, KeyError) as exc:
                log.warning("viewer: cannot show %s: %s", title, exc, extra={"plan_id": plan_id, "site_id": site_id})
                self.summary_md.content = f"**Cannot show {md(title)}**: {md(exc)}"
                self._fill_sites()  # the selectors go back to what is shown
                self._fill_plans()
                return False
            if self.scene is None:  # the first scene of this tab
                self.options = default_options(scene)
                set_value(self.task_labels_cb, self.options.task_labels)
            self.site_id, self.plan_id, self.scene = site_id, plan_id, scene
            self.playing, self.t = False, 0.0
            if self.newer is not None and (self.newer.site_id != site_id or (plan_id or 0) >= self.newer.id):
                self._offer_newer(None)
            with self.client.atomic():
                if self.drawing is not None:
                    self.drawing.remove()
                self.drawing = SceneDrawing(self.client.scene, scene, self.options, t=0.0)
            self._fill_sites()
            self._fill_plans()
            set_value(self.time_slider, 0)
            self.time_slider.max = max(scene.horizon, 0)
            self._show_play()
            self.summary_md.content = plan_summary(scene, title)
            self.robot_dd.options = (NOTHING, *(r.name for r in scene.robots))
            self.task_dd.options = (NOTHING, *(t.name for t in scene.tasks))
            set_value(self.robot_dd, NOTHING)
            set_value(self.task_dd, NOTHING)
            self.details_md.content = HINT
            if reframe:
                self._frame()
            return True

    def _frame(self) -> None:
        """Point the camera at the whole scene (the space-time column too when it is shown)."""
        assert self.scene is not None
        position, look_at = self.scene.camera(space_time=self.options.space_time)
        camera = self.client.camera
        camera.up_direction = (0.0, 0.0, 1.0)
        camera.position = tuple(position)  # moves look_at along: set it after
        camera.look_at = tuple(look_at)

    def _offer_newer(self, entry: PlanEntry | None) -> None:
        self.newer = entry
        if entry is not None:
            self.newer_btn.label = f"Show plan #{entry.id}"
        self.newer_btn.visible = entry is not None

    def show_newer(self) -> None:
        """Show the newer plan offered by the button."""
        with self.lock:
            if self.newer is not None:
                self.show(self.newer.site_id, self.newer.id)

    def _on_site(self) -> None:
        with self.lock:
            entry = next((s for s in self.catalog.sites if s.label == self.site_dd.value), None)
            if entry is None:
                return
            plans = self._plans_of(entry.id)
            self.show(entry.id, plans[0].id if plans else None, reframe=True)

    def _on_plan(self) -> None:
        with self.lock:
            if self.site_id is None:
                return
            entry = next((p for p in self._plans_of(self.site_id) if p.label == self.plan_dd.value), None)
            if entry is not None and entry.id != self.plan_id:
                self.show(self.site_id, entry.id)

    # ---- time

    def _show_play(self) -> None:
        self.play_btn.label = "Pause" if self.playing else "Play"
        self.play_btn.icon = viser.Icon.PLAYER_PAUSE if self.playing else viser.Icon.PLAYER_PLAY

    def toggle_play(self) -> None:
        """Play from the current step (from 0 when at the end), or pause."""
        with self.lock:
            if self.scene is None:
                return
            self.playing = not self.playing
            if self.playing and self.t >= self.scene.horizon:
                self.set_time(0.0)
            self._show_play()

    def set_time(self, t: float) -> None:
        with self.lock:
            if self.scene is None or self.drawing is None:
                return
            self.t = self.scene.clamp(t)
            with self.client.atomic():
                self.drawing.set_time(self.t)
            step = int(self.t)
            if self.time_slider.value != step:
                set_value(self.time_slider, step)

    def _on_slider(self) -> None:
        with self.lock:
            self.playing = False
            self._show_play()
            self.set_time(float(self.time_slider.value))

    def tick(self, dt: float) -> None:
        """Advance a playing clock by ``dt`` seconds × the speed; stop at the plan's end."""
        with self.lock:
            if not self.playing or self.scene is None:
                return
            t = self.t + dt * self.speed
            if t >= self.scene.horizon:
                t = float(self.scene.horizon)
                self.playing = False
                self._show_play()
            self.set_time(t)

    # ---- options and selection

    def set_options(self, **changes: bool) -> None:
        with self.lock:
            old, self.options = self.options, replace(self.options, **changes)
            if self.drawing is not None:
                with self.client.atomic():
                    self.drawing.set_options(self.options)
                if old.space_time != self.options.space_time:
                    self._frame()  # the column is taller than the site is wide

    def select(self, kind: Literal["robot", "task"], name: str) -> None:
        """Show the details of robot or task ``name`` (``—``: nothing)."""
        with self.lock:
            if self.scene is None:
                return
            other = self.task_dd if kind == "robot" else self.robot_dd
            if name == NOTHING:
                self.details_md.content = HINT
                if self.drawing is not None:
                    self.drawing.select(None)
                return
            set_value(other, NOTHING)
            mine = self.robot_dd if kind == "robot" else self.task_dd
            if mine.value != name:
                set_value(mine, name)
            try:
                text = robot_details(self.scene, name) if kind == "robot" else task_details(self.scene, name)
            except KeyError as exc:
                text = md(exc)
            self.details_md.content = text
            if self.drawing is not None:
                with self.client.atomic():
                    self.drawing.select(Selection(kind, name))

    def _sign_out(self) -> None:
        """The tab's key was revoked: it shows nothing from now on."""
        log.info("viewer: tab %s signed out (key %s revoked)", self.client.client_id, self.identity.key_id if self.identity else None)
        self.identity = None
        if self.drawing is not None:
            self.drawing.remove()
            self.drawing = None
        self.scene, self.site_id, self.plan_id, self.playing = None, None, None, False

    def _on_scene_click(self, event: Any) -> None:
        with self.lock:
            if self.scene is None:
                return
            picked = self.scene.pick(event.ray_origin, event.ray_direction, self.t, space_time=self.options.space_time)
            log.debug("viewer: tab %s clicked %s", self.client.client_id, picked)
            if picked is not None:
                self.select(picked.kind, picked.name)

    # ---- new data

    def on_catalog(self, catalog: Catalog, new_plan_ids: set[int], *, problem: str | None = None) -> None:
        """New sites or plans: refresh the selectors; offer (or follow) a newer plan of the shown site."""
        with self.lock:
            if self.identity is not None and self.identity.key_id is not None and self.identity.key_id not in catalog.keys:
                self._sign_out()
            self.catalog, self.problem = catalog.visible_to(self.identity), problem
            new_plan_ids = new_plan_ids & self.catalog.plan_ids()
            self._fill_sites()
            if self.site_id is None or self.catalog.site(self.site_id) is None:
                self.site_id = self.plan_id = None
                self._choose_initial()
                return
            self._fill_plans()
            plans = self._plans_of(self.site_id)
            newest = plans[0] if plans else None
            if newest is not None and newest.id in new_plan_ids and (self.plan_id is None or newest.id > self.plan_id):
                if self.follow_cb.value:
                    self.show(self.site_id, newest.id)
                else:
                    self._offer_newer(newest)
                    self.client.add_notification("New plan", f"{newest.label} of {self._site_label(self.site_id)} "
                                                 "succeeded: “Show plan” in the Plan panel opens it.",
                                                 auto_close_seconds=8.0)
            for pid in sorted(new_plan_ids):
                entry = next((p for e in self.catalog.plans.values() for p in e if p.id == pid), None)
                if entry is not None and entry.site_id != self.site_id:
                    self.client.add_notification("New plan", f"{entry.label} of {self._site_label(entry.site_id)} succeeded.",
                                                 auto_close_seconds=8.0)
