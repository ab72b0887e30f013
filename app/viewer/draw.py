"""Drawing a :class:`~app.viewer.scene.PlanScene` into a viser scene, and keeping it at time t.

One :class:`SceneDrawing` per browser tab (on the tab's own ``client.scene``) or per replay
(on a recording server's ``server.scene``). The nodes are those of
:meth:`PlanScene.nodes <app.viewer.scene.PlanScene.nodes>`:

==========================  ====================================================================
``/site/ground``            grid at the site's cell size, one line per cell
``/site/obstacles``         every obstacle cell as one box of one batched mesh (instanced: one
                            draw call whatever the count)
``/robots/bodies``          one sphere per robot, one batched mesh, coloured per robot
``/robots/labels/{i}``      robot ``i``'s name (``… (offline)`` for an offline robot, drawn dark)
``/tasks/pads``             one pad per task, one batched mesh; colour, height and opacity say
                            its state (:meth:`PlanScene.task_looks`)
``/tasks/labels/{k}``       the label of task cell ``k`` (:meth:`PlanScene.task_label_groups`:
                            one per cell, ``name +2`` for tasks stacked on it)
``/paths/flat``             every robot's moves as line segments in its colour
``/paths/space_time``       the same lifted by time (created when first shown)
``/paths/work``             space-time: each task's working interval, vertical (created with it)
``/lights/sky``             a hemisphere light (kept apart from the scene's nodes)
``/selection/…``            the selection (:meth:`SceneDrawing.select`): the robot's ``halo``,
                            its ``path`` thick in yellow, the ``outline`` of its task cells
==========================  ====================================================================

Hidden nodes are kept (``visible = False``), so toggles cost one message each. Moving to
time t sends one message for all robot bodies, one per robot label that moved, and three
for the task pads only when some task changed state.
"""

from __future__ import annotations

from dataclasses import replace
from typing import Any

import numpy as np
import viser

from app.viewer.colours import GROUND, OBSTACLE, SELECTED
from app.viewer.scene import OBSTACLE_HEIGHT, PAD_SIDE, ROBOT_RADIUS, PlanScene, Selection, ViewOptions

PATH_THICKNESS_PX = 2.5
WORK_THICKNESS_PX = 6.0
SELECTED_THICKNESS_PX = 7.0
HALO = 1.7  # the selected robot's halo, in robot radii
LABEL_MAX_CHARS = 40


def box_mesh() -> tuple[np.ndarray, np.ndarray]:
    """A unit box ``[-½, ½]² × [0, 1]`` (bottom on the ground): 8 vertices, 12 outward triangles."""
    v = np.array([[x, y, z] for z in (0.0, 1.0) for y in (-0.5, 0.5) for x in (-0.5, 0.5)], dtype=np.float32)
    f = np.array([[0, 2, 1], [1, 2, 3],  # bottom (z = 0), facing down
                  [4, 5, 6], [5, 7, 6],  # top
                  [0, 1, 4], [1, 5, 4],  # y = -½
                  [2, 6, 3], [3, 6, 7],  # y = +½
                  [0, 4, 2], [2, 4, 6],  # x = -½
                  [1, 3, 5], [3, 7, 5]], dtype=np.uint32)  # x = +½
    return v, f


def sphere_mesh(radius: float, rings: int = 8, segments: int = 14) -> tuple[np.ndarray, np.ndarray]:
    """A UV sphere centred on the origin: ``rings`` bands of latitude, ``segments`` of longitude."""
    verts = [[0.0, 0.0, radius]]
    for i in range(1, rings):
        theta = np.pi * i / rings
        for j in range(segments):
            phi = 2 * np.pi * j / segments
            verts.append([radius * np.sin(theta) * np.cos(phi), radius * np.sin(theta) * np.sin(phi), radius * np.cos(theta)])
    verts.append([0.0, 0.0, -radius])
    faces: list[list[int]] = []
    bottom = len(verts) - 1

    def ring(i: int, j: int) -> int:
        return 1 + (i - 1) * segments + j % segments

    for j in range(segments):
        faces.append([0, ring(1, j), ring(1, j + 1)])
        faces.append([bottom, ring(rings - 1, j + 1), ring(rings - 1, j)])
    for i in range(1, rings - 1):
        for j in range(segments):
            a, b, c, d = ring(i, j), ring(i, j + 1), ring(i + 1, j), ring(i + 1, j + 1)
            faces += [[a, c, b], [b, c, d]]
    return np.array(verts, dtype=np.float32), np.array(faces, dtype=np.uint32)


def _identity(n: int) -> np.ndarray:
    q = np.zeros((n, 4), dtype=np.float32)
    q[:, 0] = 1.0
    return q


def _short(text: str) -> str:
    return text if len(text) <= LABEL_MAX_CHARS else text[: LABEL_MAX_CHARS - 1] + "…"


class SceneDrawing:
    """The nodes of one plan scene in one viser scene; :meth:`set_time` and :meth:`set_options` update them."""

    def __init__(self, api: viser.SceneApi, scene: PlanScene, options: ViewOptions | None = None, t: float = 0.0):
        self.api = api
        self.scene = scene
        self.options = options or ViewOptions()
        self.t = scene.clamp(t)
        self.handles: dict[str, Any] = {}
        self._bodies_at: np.ndarray | None = None
        self._labels_at: np.ndarray | None = None
        self._states: tuple[str, ...] | None = None
        self._space_time_drawn = False
        self.selection: Selection | None = None
        self._draw()

    # ---- building

    def _draw(self) -> None:
        sc, api, opt = self.scene, self.api, self.options
        c = sc.cell
        # Lights of our own and no environment map: the preset HDRI is decoded late in the
        # browser (seconds with software WebGL), and until then the scene looked washed out.
        api.configure_environment_map(hdri=None)
        api.configure_default_lights(enabled=True, cast_shadow=False)
        self.light: viser.HemisphereLightHandle | None = api.add_light_hemisphere(
            "/lights/sky", sky_color=(255, 255, 255), ground_color=(170, 165, 155), intensity=1.6)
        w, h = sc.site.width * c, sc.site.height * c
        self.handles["/site/ground"] = api.add_grid(
            "/site/ground", width=w, height=h, plane="xy", cell_size=c, section_size=10 * c,
            cell_color=(205, 205, 200), section_color=(160, 160, 155), plane_color=GROUND, plane_opacity=1.0,
            position=(w / 2, h / 2, 0.0), fade_distance=max(w, h) * 6,
        )
        if len(sc.site.obstacles):
            v, f = box_mesh()
            v = v * np.array([c, c, OBSTACLE_HEIGHT * c], dtype=np.float32)
            pos = sc.obstacle_centres().astype(np.float32)
            self.handles["/site/obstacles"] = api.add_batched_meshes_simple(
                "/site/obstacles", v, f, batched_wxyzs=_identity(len(pos)), batched_positions=pos,
                batched_colors=OBSTACLE, lod="off", flat_shading=True, visible=opt.obstacles,
            )
        if sc.tasks:
            v, f = box_mesh()
            looks = sc.task_looks(self.t)
            self._states = looks.states
            self.handles["/tasks/pads"] = api.add_batched_meshes_simple(
                "/tasks/pads", v, f, batched_wxyzs=_identity(len(sc.tasks)),
                batched_positions=sc.task_positions().astype(np.float32), batched_scales=looks.scales,
                batched_colors=looks.colours, batched_opacities=looks.opacities, opacity=1.0, lod="off",
                flat_shading=True, cast_shadow=False,
            )
            for k, ((_, text, _), pos) in enumerate(zip(sc.task_label_groups(), sc.task_label_positions())):
                name = f"/tasks/labels/{k}"
                self.handles[name] = api.add_label(name, _short(text), position=pos, anchor="bottom-center",
                                                   font_screen_scale=0.8, visible=opt.task_labels)
        if sc.robots:
            v, f = sphere_mesh(ROBOT_RADIUS * c)
            pos = sc.robot_positions(self.t, space_time=opt.space_time)
            colours = np.array([r.colour for r in sc.robots], dtype=np.uint8)
            self.handles["/robots/bodies"] = api.add_batched_meshes_simple(
                "/robots/bodies", v, f, batched_wxyzs=_identity(len(sc.robots)), batched_positions=pos.astype(np.float32),
                batched_colors=colours, lod="off",
            )
            self._bodies_at = pos
            labels = sc.robot_label_positions(self.t, space_time=opt.space_time)
            for robot, p in zip(sc.robots, labels):
                name = f"/robots/labels/{robot.index}"
                text = f"{_short(robot.name)} (offline)" if robot.status == "offline" else _short(robot.name)
                self.handles[name] = api.add_label(name, text, position=p, anchor="bottom-center", visible=opt.labels)
            self._labels_at = labels
        points, colours = sc.path_segments(space_time=False)
        if len(points):
            self.handles["/paths/flat"] = api.add_line_segments(
                "/paths/flat", points.astype(np.float32), colours, thickness=PATH_THICKNESS_PX, thickness_units="screen",
                visible=opt.paths and not opt.space_time,
            )
        if opt.space_time:
            self._ensure_space_time()

    def _ensure_space_time(self) -> None:
        if self._space_time_drawn:
            return
        self._space_time_drawn = True
        sc, api, opt = self.scene, self.api, self.options
        points, colours = sc.path_segments(space_time=True)
        if len(points):
            self.handles["/paths/space_time"] = api.add_line_segments(
                "/paths/space_time", points.astype(np.float32), colours, thickness=PATH_THICKNESS_PX,
                thickness_units="screen", visible=opt.paths and opt.space_time,
            )
        points, colours = sc.work_segments()
        if len(points):
            self.handles["/paths/work"] = api.add_line_segments(
                "/paths/work", points.astype(np.float32), colours, thickness=WORK_THICKNESS_PX,
                thickness_units="screen", visible=opt.paths and opt.space_time,
            )

    # ---- reading

    def node_names(self) -> list[str]:
        """The nodes drawn (shown or hidden), the selection's included."""
        return list(self.handles)

    def visible_nodes(self) -> list[str]:
        return [k for k in self.node_names() if self.handles[k].visible]

    # ---- updating

    # ---- the selection

    def select(self, selection: Selection | None) -> None:
        """Highlight a robot (halo, its path thick, its tasks outlined) or a task (outline, its robot's halo); None: nothing."""
        for name in [n for n in self.handles if n.startswith("/selection/")]:
            self.handles.pop(name).remove()
        self.selection = selection
        if selection is None:
            return
        sc, api = self.scene, self.api
        if selection.kind == "robot":
            robot: str | None = selection.name
            tasks = [sc.task(t) for t in sc.robot(selection.name).tasks]
        else:
            task = sc.task(selection.name)
            robot, tasks = task.robot, [task]
        if tasks:
            api_points = self._outlines([t.location for t in tasks])
            self.handles["/selection/outline"] = api.add_line_segments(
                "/selection/outline", api_points, SELECTED, thickness=SELECTED_THICKNESS_PX / 2, thickness_units="screen")
        if robot is not None:
            points, _ = sc.path_segments(space_time=self.options.space_time, only=robot)
            if len(points) and self.options.paths:
                self.handles["/selection/path"] = api.add_line_segments(
                    "/selection/path", points.astype(np.float32), SELECTED, thickness=SELECTED_THICKNESS_PX,
                    thickness_units="screen")
            self.handles["/selection/halo"] = api.add_icosphere(
                "/selection/halo", radius=HALO * ROBOT_RADIUS * sc.cell, color=SELECTED, opacity=0.45,
                position=tuple(self._robot_position(robot)), cast_shadow=False)

    def _outlines(self, cells: list[tuple[int, int]]) -> np.ndarray:
        """Square outlines (4 segments each) around ``cells``, just above the pads."""
        sc = self.scene
        half = 0.5 * (PAD_SIDE + 0.16)
        corners = np.array([[-half, -half], [half, -half], [half, half], [-half, half]])
        out = []
        for cell in cells:
            ring = np.asarray(cell, dtype=np.float64) + corners
            pts = sc.world(ring, 0.06 * sc.cell)
            out += [[pts[k], pts[(k + 1) % 4]] for k in range(4)]
        return np.asarray(out, dtype=np.float32)

    def _robot_position(self, name: str) -> np.ndarray:
        return self.scene.robot_positions(self.t, space_time=self.options.space_time)[self.scene.robot(name).index]

    def set_time(self, t: float, *, force: bool = False) -> None:
        """Move robots and labels to time ``t`` and give the tasks their looks then."""
        sc, opt = self.scene, self.options
        self.t = sc.clamp(t)
        halo = self.handles.get("/selection/halo")
        if halo is not None and self.selection is not None:
            robot = self.selection.name if self.selection.kind == "robot" else sc.task(self.selection.name).robot
            if robot is not None:
                halo.position = tuple(self._robot_position(robot))
        if sc.robots:
            pos = sc.robot_positions(self.t, space_time=opt.space_time)
            if force or self._bodies_at is None or not np.array_equal(pos, self._bodies_at):
                self.handles["/robots/bodies"].batched_positions = pos.astype(np.float32)
                self._bodies_at = pos
            if opt.labels:
                labels = sc.robot_label_positions(self.t, space_time=opt.space_time)
                moved = np.ones(len(labels), dtype=bool) if force or self._labels_at is None else \
                    np.any(labels != self._labels_at, axis=1)
                for i in np.flatnonzero(moved):
                    self.handles[f"/robots/labels/{i}"].position = labels[i]
                self._labels_at = labels
        if sc.tasks:
            states = sc.task_states(self.t)
            if force or states != self._states:
                looks = sc.task_looks(self.t)
                pads = self.handles["/tasks/pads"]
                pads.batched_colors = looks.colours
                pads.batched_scales = looks.scales
                pads.batched_opacities = looks.opacities
                self._states = states

    def set_options(self, options: ViewOptions) -> None:
        """Show or hide paths, robot and task labels and obstacles; switch space-time on or off."""
        old, self.options = self.options, options
        if options.space_time:
            self._ensure_space_time()
        h = self.handles
        if "/site/obstacles" in h and old.obstacles != options.obstacles:
            h["/site/obstacles"].visible = options.obstacles
        for prefix, before, now in (("/robots/labels/", old.labels, options.labels),
                                    ("/tasks/labels/", old.task_labels, options.task_labels)):
            if before != now:
                for name in self.node_names():
                    if name.startswith(prefix):
                        h[name].visible = now
        for name, shown in (("/paths/flat", options.paths and not options.space_time),
                            ("/paths/space_time", options.paths and options.space_time),
                            ("/paths/work", options.paths and options.space_time)):
            if name in h and h[name].visible != shown:
                h[name].visible = shown
        if old.space_time != options.space_time or (options.labels and not old.labels):
            self._labels_at = None
            self.set_time(self.t, force=old.space_time != options.space_time)
        if self.selection is not None and (old.space_time != options.space_time or old.paths != options.paths):
            self.select(self.selection)  # the thick path follows the paths shown

    def toggle(self, **changes: bool) -> None:
        """:meth:`set_options` with some fields changed, e.g. ``toggle(paths=False)``."""
        self.set_options(replace(self.options, **changes))

    def remove(self) -> None:
        """Remove every node of this drawing."""
        for handle in self.handles.values():
            handle.remove()
        self.handles.clear()
        if self.light is not None:
            self.light.remove()
            self.light = None
        self._space_time_drawn = False
        self.selection = None
