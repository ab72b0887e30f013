"""Drawing scenes into a real viser scene (a server on a free local port, no browser)."""

from __future__ import annotations

import subprocess
from collections.abc import Iterator

import numpy as np
import pytest
import viser

from app.viewer import client as viewer_client
from app.viewer.client import (
    CLIENT_INDEX,
    ViewerError,
    ensure_prebuilt_client,
    quiet_server,
    stop_quietly,
)
from app.viewer.draw import SceneDrawing, box_mesh, sphere_mesh
from app.viewer.scene import ViewOptions, build_scene


@pytest.fixture(scope="module")
def server() -> Iterator[viser.ViserServer]:
    srv = quiet_server("127.0.0.1", 0)
    yield srv
    stop_quietly(srv)


@pytest.fixture
def scene_api(server: viser.ViserServer) -> Iterator[viser.SceneApi]:
    yield server.scene
    server.scene.reset()


def test_the_drawn_nodes_are_the_scene_nodes_and_toggles_show_and_hide_them(scene_api, table1):
    scene = build_scene(*table1)
    drawing = SceneDrawing(scene_api, scene)
    assert sorted(drawing.visible_nodes()) == sorted(scene.nodes())
    for name in scene.nodes():
        assert scene_api.get_handle_by_name(name) is not None, name
    for options in (ViewOptions(paths=False), ViewOptions(labels=False, task_labels=False), ViewOptions(obstacles=False),
                    ViewOptions(space_time=True), ViewOptions(space_time=True, paths=False), ViewOptions()):
        drawing.set_options(options)
        assert sorted(drawing.visible_nodes()) == sorted(scene.nodes(options)), options
    assert "/paths/space_time" in drawing.node_names()  # created when first shown, then kept
    drawing.remove()
    assert drawing.node_names() == []
    for name in scene.nodes(ViewOptions(space_time=True)):
        assert scene_api.get_handle_by_name(name) is None, name


def test_set_time_moves_bodies_and_labels_and_restyles_the_tasks(scene_api, table1):
    scene = build_scene(*table1)
    drawing = SceneDrawing(scene_api, scene)
    bodies = drawing.handles["/robots/bodies"]
    pads = drawing.handles["/tasks/pads"]
    np.testing.assert_allclose(bodies.batched_positions, scene.robot_positions(0), atol=1e-5)
    before = np.array(pads.batched_scales)
    for t in (6.5, 14.0, 17.0):
        drawing.set_time(t)
        np.testing.assert_allclose(bodies.batched_positions, scene.robot_positions(t), atol=1e-5)
        for robot in scene.robots:
            np.testing.assert_allclose(drawing.handles[f"/robots/labels/{robot.index}"].position,
                                       scene.robot_label_positions(t)[robot.index], atol=1e-5)
        looks = scene.task_looks(t)
        np.testing.assert_array_equal(pads.batched_colors, looks.colours)
        np.testing.assert_allclose(pads.batched_scales, looks.scales, atol=1e-6)
        np.testing.assert_allclose(pads.batched_opacities, looks.opacities, atol=1e-6)
    assert not np.allclose(before, pads.batched_scales)  # both tasks are done at 17: they look different
    drawing.set_options(ViewOptions(space_time=True))
    np.testing.assert_allclose(bodies.batched_positions, scene.robot_positions(17.0, space_time=True), atol=1e-4)
    drawing.remove()


def test_thousands_of_obstacles_are_one_batched_node(scene_api):
    rng = np.random.default_rng(3)
    side = 256
    cells = {(int(x), int(y)) for x, y in rng.integers(0, side, size=(15000, 2))} - {(0, 0)}
    doc = {"site": {"name": "big", "width": side, "height": side, "obstacles": sorted(cells)},
           "robots": [{"name": "r", "start": [0, 0]}], "tasks": []}
    scene = build_scene(doc)
    drawing = SceneDrawing(scene_api, scene)
    obstacles = drawing.handles["/site/obstacles"]
    assert isinstance(obstacles, viser.BatchedMeshHandle)
    assert obstacles.batched_positions.shape == (len(cells), 3)
    np.testing.assert_allclose(np.sort(obstacles.batched_positions[:, 0]), np.sort(scene.obstacle_centres()[:, 0]), atol=1e-4)
    assert [n for n in drawing.node_names() if "obstacle" in n] == ["/site/obstacles"]
    drawing.remove()


def test_meshes_are_closed_with_outward_faces():
    for vertices, faces in (box_mesh(), sphere_mesh(0.5)):
        centre = vertices.mean(axis=0)
        normals = np.cross(vertices[faces[:, 1]] - vertices[faces[:, 0]], vertices[faces[:, 2]] - vertices[faces[:, 0]])
        outward = np.einsum("ij,ij->i", normals, vertices[faces].mean(axis=1) - centre)
        assert (outward > 0).all()
        edges = np.sort(np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]]), axis=1)
        _, counts = np.unique(edges, axis=0, return_counts=True)
        assert (counts == 2).all()  # every edge shared by exactly two triangles: watertight


def test_the_viewer_never_builds_the_client(monkeypatch):
    def refuse(*args, **kwargs):
        raise AssertionError(f"a subprocess was started: {args}")

    monkeypatch.setattr(subprocess, "run", refuse)
    monkeypatch.setattr(subprocess, "Popen", refuse)
    assert ensure_prebuilt_client() == CLIENT_INDEX and CLIENT_INDEX.is_file()
    srv = quiet_server("127.0.0.1", 0)  # viser's own check of its wheel's build: no nodeenv, no npm
    stop_quietly(srv)


def test_a_source_checkout_of_viser_is_refused(monkeypatch, tmp_path):
    checkout = tmp_path / "src" / "viser"
    (checkout / "client" / "src").mkdir(parents=True)
    monkeypatch.setattr(viewer_client, "VISER_DIR", checkout)
    with pytest.raises(ViewerError, match="source checkout"):
        ensure_prebuilt_client()


def test_a_missing_client_build_is_a_clear_error(monkeypatch, tmp_path):
    monkeypatch.setattr(viewer_client, "CLIENT_INDEX", tmp_path / "index.html")
    with pytest.raises(ViewerError, match="built web client is missing"):
        ensure_prebuilt_client()


def test_selecting_a_robot_highlights_it_its_path_and_its_tasks(scene_api, table1):
    from app.viewer.scene import Selection

    scene = build_scene(*table1)
    drawing = SceneDrawing(scene_api, scene)
    drawing.select(Selection("robot", "A"))
    assert {"/selection/halo", "/selection/path", "/selection/outline"} <= set(drawing.node_names())
    assert len(drawing.handles["/selection/outline"].points) == 4  # A does one task: one square
    start = np.array(drawing.handles["/selection/halo"].position)
    drawing.set_time(10)
    np.testing.assert_allclose(drawing.handles["/selection/halo"].position,
                               scene.robot_positions(10)[scene.robot("A").index], rtol=1e-5)
    assert not np.allclose(start, drawing.handles["/selection/halo"].position)
    drawing.select(Selection("task", "Transport Module"))  # the task's outline and its robot's halo
    assert {"/selection/halo", "/selection/path", "/selection/outline"} <= set(drawing.node_names())
    drawing.select(Selection("robot", "B"))  # no task, no path: the halo only
    assert [n for n in drawing.node_names() if n.startswith("/selection/")] == ["/selection/halo"]
    drawing.select(None)
    assert not [n for n in drawing.node_names() if n.startswith("/selection/")]
    assert sorted(drawing.visible_nodes()) == sorted(scene.nodes())
