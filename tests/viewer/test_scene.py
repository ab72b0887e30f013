"""The pure scene model: nodes, positions at time t, task states, colours, picking, details, bad documents."""

from __future__ import annotations

import copy
import itertools
from typing import Any

import numpy as np
import pytest

from app.viewer.colours import OFFLINE, UNASSIGNED, mix, robot_colour
from app.viewer.details import LEGEND, md, plan_summary, robot_details, task_details
from app.viewer.scene import (
    PAD_HEIGHT,
    ROBOT_RADIUS,
    SceneError,
    ViewOptions,
    build_scene,
    default_options,
)


def small_site() -> dict[str, Any]:
    """A 4 × 3 site (cells of 2 m): robot r walks (0,0) → (2,0) with a wait, then works on task T at (2,0)."""
    return {
        "site": {"name": "small", "width": 4, "height": 3, "cell_size_m": 2.0, "obstacles": [[1, 1]]},
        "robots": [{"name": "r", "start": [0, 0]}, {"name": "idle", "start": [3, 2]}],
        "tasks": [{"name": "T", "location": [2, 0], "duration": 2}, {"name": "U", "location": [0, 2]}],
    }


def small_result() -> dict[str, Any]:
    return {
        "status": "succeeded",
        "assignment": {"r": ["T"]},
        "unassigned_tasks": [{"task": "U", "reason": "nobody can"}],
        "unassigned_robots": [{"robot": "idle", "reason": "no tasks left"}],
        "schedule": [{"task": "T", "robot": "r", "round": 0, "start": 3, "end": 5, "location": [2, 0]}],
        # step 1 missing: r holds (0, 0) through step 1, reaches (1, 0) at 2, (2, 0) at 3
        "paths": {"r": [[0, 0, 0], [1, 0, 2], [2, 0, 3]], "idle": [[3, 2, 0]]},
        "metrics": {"makespan": 5, "sum_of_costs": 3},
    }


# --------------------------------------------------------------------------- geometry and time


def test_world_coordinates_put_row_zero_at_the_far_edge_and_scale_by_the_cell_size():
    scene = build_scene(small_site(), small_result())
    assert scene.cell == 2.0
    np.testing.assert_allclose(scene.world([[0, 0]]), [[1.0, 5.0, 0.0]])  # (x + ½)·2, (3 − 0 − ½)·2
    np.testing.assert_allclose(scene.world([[3, 2]]), [[7.0, 1.0, 0.0]])
    assert scene.cell_of((1.0, 5.0)) == (0, 0) and scene.cell_of((7.9, 0.1)) == (3, 2)
    assert scene.cell_of((-0.1, 1.0)) is None and scene.cell_of((1.0, 6.1)) is None
    np.testing.assert_allclose(scene.obstacle_centres(), [[3.0, 3.0, 0.0]])


def test_positions_at_time_t_follow_the_path_hold_missing_steps_and_interpolate():
    scene = build_scene(small_site(), small_result())
    assert scene.horizon == 5  # the task's end is after the last path entry
    z = ROBOT_RADIUS * 2.0
    r, idle = 0, 1
    expect = {0: (0, 0), 1: (0, 0), 2: (1, 0), 3: (2, 0), 4: (2, 0), 5: (2, 0)}
    for t, cell in expect.items():
        np.testing.assert_allclose(scene.robot_positions(t)[r], scene.world([cell], z)[0])
    np.testing.assert_allclose(scene.cells_at(1.5)[r], [0.5, 0.0])  # between (0,0) at 1 and (1,0) at 2
    np.testing.assert_allclose(scene.cells_at(2.25)[r], [1.25, 0.0])
    np.testing.assert_allclose(scene.cells_at(99)[r], [2, 0])  # clamped to the horizon: stays put
    np.testing.assert_allclose(scene.cells_at(-3)[r], [0, 0])
    for t in (0, 2.5, 5):
        np.testing.assert_allclose(scene.cells_at(t)[idle], [3, 2])
    assert scene.robot("r").moves == 2 and scene.robot("idle").moves == 0


def test_table_1_robots_are_on_their_path_entries_at_every_step(table1):
    snapshot, result = table1
    scene = build_scene(snapshot, result)
    for robot in scene.robots:
        for x, y, t in result["paths"][robot.name]:
            np.testing.assert_allclose(scene.cells_at(t)[robot.index], [x, y])
        last = result["paths"][robot.name][-1]
        np.testing.assert_allclose(scene.cells_at(scene.horizon)[robot.index], last[:2])
    assert scene.horizon == max(max(p[-1][2] for p in result["paths"].values()), max(s["end"] for s in result["schedule"]))


def test_space_time_lifts_robots_and_paths_by_the_time_step():
    scene = build_scene(small_site(), small_result())
    h = scene.step_height
    assert h == pytest.approx(0.75 * 4 * 2.0 / 5)
    np.testing.assert_allclose(scene.robot_positions(2.5, space_time=True)[:, 2], ROBOT_RADIUS * 2 + 2.5 * h)
    flat, flat_colours = scene.path_segments()
    lifted, _ = scene.path_segments(space_time=True)
    assert flat.shape == (2, 2, 3)  # r's two moves; a wait is no segment flat; idle never moves
    assert lifted.shape == (3, 2, 3)  # one segment per step up to r's last entry (step 3), the wait vertical
    wait = lifted[0]
    np.testing.assert_allclose(wait[0, :2], wait[1, :2])
    assert wait[1, 2] - wait[0, 2] == pytest.approx(h)
    assert (flat_colours == robot_colour(0)).all()
    work, work_colours = scene.work_segments()
    assert work.shape == (1, 2, 3)
    np.testing.assert_allclose(work[0, :, 2], [3 * h, 5 * h])
    assert tuple(work_colours[0, 0]) == robot_colour(0)


# --------------------------------------------------------------------------- tasks and colours


def test_task_states_change_at_start_and_end_and_unassigned_tasks_are_grey():
    scene = build_scene(small_site(), small_result())
    assert [scene.task_states(t)[0] for t in (0, 2.9, 3, 4.5, 5, 9)] == ["waiting", "waiting", "working", "working", "done", "done"]
    assert all(s[1] == "unassigned" for s in (scene.task_states(t) for t in (0, 3, 5)))
    t_task, u_task = scene.tasks
    assert t_task.colour == robot_colour(0) and u_task.colour == UNASSIGNED
    assert u_task.reason == "nobody can" and scene.robot("idle").reason == "no tasks left"
    waiting, working, done = (scene.task_looks(t) for t in (0, 3, 5))
    assert tuple(waiting.colours[0]) == robot_colour(0) and tuple(working.colours[0]) == robot_colour(0)
    assert tuple(done.colours[0]) == mix(robot_colour(0), (255, 255, 255), 0.6)
    assert waiting.scales[0, 2] == pytest.approx(PAD_HEIGHT["waiting"] * 2)
    assert working.scales[0, 2] == pytest.approx(PAD_HEIGHT["working"] * 2)
    assert working.scales[0, 2] > waiting.scales[0, 2]
    assert working.opacities[0] > waiting.opacities[0]
    assert tuple(done.colours[1]) == UNASSIGNED


def test_robot_colours_are_distinct_and_stable():
    colours = [robot_colour(i) for i in range(200)]
    assert len(set(colours)) == 200
    near = min(sum(abs(a - b) for a, b in zip(p, q)) for p, q in itertools.combinations(colours[:12], 2))
    assert near >= 40  # the first dozen robots are told apart at a glance
    assert robot_colour(7) == colours[7]
    with pytest.raises(ValueError, match="negative"):
        robot_colour(-1)
    with pytest.raises(ValueError, match="share"):
        mix((0, 0, 0), (255, 255, 255), 1.5)


# --------------------------------------------------------------------------- nodes and picking


def test_nodes_follow_the_view_options(table1):
    scene = build_scene(*table1)
    base = ["/site/ground", "/site/obstacles", "/robots/bodies", "/robots/labels/0", "/robots/labels/1",
            "/robots/labels/2", "/tasks/pads", "/tasks/labels/0", "/tasks/labels/1", "/paths/flat"]
    assert scene.nodes() == base
    assert scene.nodes(ViewOptions(space_time=True)) == base[:-1] + ["/paths/space_time", "/paths/work"]
    hidden = scene.nodes(ViewOptions(paths=False, labels=False, task_labels=False, obstacles=False))
    assert hidden == ["/site/ground", "/robots/bodies", "/tasks/pads"]
    no_obstacles = build_scene({**table1[0], "site": {**table1[0]["site"], "obstacles": []}}, table1[1])
    assert "/site/obstacles" not in no_obstacles.nodes()


def test_a_site_without_a_plan_is_drawn_still_with_every_task_unassigned(table1):
    scene = build_scene(table1[0], None)
    assert scene.status is None and scene.horizon == 0 and scene.result is None
    assert all(t.robot is None and t.reason == "no plan yet" for t in scene.tasks)
    np.testing.assert_allclose(scene.cells_at(0), [r["start"] for r in table1[0]["robots"]])
    assert "/paths/flat" not in scene.nodes() and "/robots/bodies" in scene.nodes()
    assert "no plan yet" in plan_summary(scene)


def test_task_labels_start_hidden_on_a_site_with_many_tasks():
    doc = small_site()
    doc["site"].update(width=12, height=12, obstacles=[])
    doc["tasks"] = [{"name": f"t{k}", "location": [k % 12, 1 + k // 12]} for k in range(41)]
    assert default_options(build_scene(doc)) == ViewOptions(task_labels=False)
    doc["tasks"] = doc["tasks"][:40]
    assert default_options(build_scene(doc)) == ViewOptions()


def test_pick_selects_the_robot_hit_then_the_task_or_robot_on_the_ground_cell():
    scene = build_scene(small_site(), small_result())
    down = (0.0, 0.0, -1.0)

    def above(cell):
        return (*scene.world([cell])[0, :2], 10.0)

    assert scene.pick(above((0, 0)), down, 0).name == "r"  # through r's sphere
    assert scene.pick(above((2, 0)), down, 0).name == "T"  # T's pad; r is not there yet
    assert scene.pick(above((2, 0)), down, 4).name == "r"  # now r works on T: its sphere is hit first
    assert scene.pick(above((0, 2)), down, 0).name == "U"
    assert scene.pick(above((3, 0)), down, 0) is None  # an empty cell
    assert scene.pick(above((0, 0)), (0.0, 0.0, 1.0), 0) is None  # looking up
    assert scene.pick((-50.0, 1.0, 10.0), (0.0, 0.0, -1.0), 0) is None  # outside the site
    # a slanted ray that passes over r at step 0 lands beyond it, on T's cell
    o = scene.world([[0, 0]], 10.0)[0]
    target = scene.world([[2, 0]])[0]
    assert scene.pick(o, target - o, 0).name == "T"
    assert scene.pick(o, target - o, 3).name == "r"  # at step 3 r stands on T's cell


# --------------------------------------------------------------------------- details


def test_details_quote_profile_assignment_schedule_and_suitability(table1):
    scene = build_scene(*table1)
    a = robot_details(scene, "A")
    assert "**Robot A**" in a and "Place Wall Panel: works at steps 13–16" in a  # continuous: no rounds
    assert "payload\\_kg: 500" in a and "← assigned" in a
    b = robot_details(scene, "B")
    assert "**No task**" in b and "meets no task" in b
    t = task_details(scene, "Transport Module")
    assert "**Assigned** to C: works at steps 14–17" in t
    assert "**Suitability of C**: 0.899 (rules)" in t
    assert "✓ reach\\_m 2.8 m, needs ≥ 2.5 m" in t
    assert "- A: 0.000: fails terrain flat" in t  # a robot that cannot do it says why
    assert "status **succeeded**" in plan_summary(scene, "plan 1")
    assert "3 robots · 2 of 2 tasks to do assigned" in plan_summary(scene)
    snapshot, result = table1
    lean = copy.deepcopy(result)
    del lean["suitability"]["cells"]
    assert "(the plan kept no per-cell explanations)" in task_details(build_scene(snapshot, lean), "Transport Module")
    with pytest.raises(KeyError):
        robot_details(scene, "Z")
    assert md("a_b*[c]") == "a\\_b\\*\\[c\\]"


def test_a_replan_counts_tasks_done_before_it_apart_and_offline_robots_look_offline():
    doc = small_site()
    doc["tasks"].append({"name": "Old", "location": [3, 0], "status": "done"})
    doc["robots"][1]["status"] = "offline"
    scene = build_scene(doc, small_result())
    text = plan_summary(scene)
    assert "2 robots (1 offline) · 1 of 2 tasks to do assigned · 1 done before this plan" in text
    assert scene.robot("idle").colour == OFFLINE and scene.robot("r").colour == robot_colour(0)
    assert "Boxes" in LEGEND and "offline" in LEGEND


def test_tasks_stacked_on_one_cell_share_one_label():
    doc = small_site()
    doc["tasks"] += [{"name": "T storey 2", "location": [2, 0]}, {"name": "T storey 3", "location": [2, 0]}]
    scene = build_scene(doc, None)
    groups = scene.task_label_groups()
    assert [(cell, text) for cell, text, _ in groups] == [((2, 0), "T +2"), ((0, 2), "U")]
    assert groups[0][2] == (0, 2, 3)
    assert scene.nodes().count("/tasks/labels/0") == 1 and "/tasks/labels/2" not in scene.nodes()
    assert scene.task_label_positions().shape == (2, 3)


def test_a_continuous_schedule_without_rounds_is_drawn():
    result = small_result()
    result["schedule"][0].update(round=None, arrival=3, release=0, type="lifting")
    scene = build_scene(small_site(), result)
    assert scene.task("T").round is None
    assert "**Assigned** to r: works at steps 3–5" in task_details(scene, "T")


def test_the_space_time_camera_stands_back_to_fit_the_column():
    scene = build_scene(small_site(), small_result())
    flat, flat_at = scene.camera()
    lifted, lifted_at = scene.camera(space_time=True)
    column = scene.step_height * scene.horizon
    assert lifted_at[2] == pytest.approx(column / 2) and flat_at[2] == 0
    assert np.linalg.norm(lifted - lifted_at) > np.linalg.norm(flat - flat_at)


def test_one_robots_path_segments():
    scene = build_scene(small_site(), small_result())
    mine, _ = scene.path_segments(only="r")
    everyone, _ = scene.path_segments()
    assert len(mine) == 2 and len(everyone) == 2  # idle never moves
    assert len(scene.path_segments(only="idle")[0]) == 0


# --------------------------------------------------------------------------- bad documents


def _fields(snapshot: Any, result: Any) -> list[str]:
    with pytest.raises(SceneError) as info:
        build_scene(snapshot, result)
    assert str(info.value)
    return [e["field"] for e in info.value.errors]


@pytest.mark.parametrize(
    ("change", "field", "message"),
    [
        (lambda s, r: r["paths"].update(ghost=[[0, 0, 0]]), "result.paths.ghost", "not in the snapshot"),
        (lambda s, r: r["paths"]["r"].append([9, 0, 4]), "result.paths.r[3]", "outside the 4×3 grid"),
        (lambda s, r: r["paths"]["r"].append([1, 1, 4]), "result.paths.r[3]", "is an obstacle"),
        (lambda s, r: r["paths"]["r"].append([2, 0, 3]), "result.paths.r[3]", "not after the previous entry"),
        (lambda s, r: r["paths"]["r"].__setitem__(0, [0, 0, -1]), "result.paths.r[0]", "negative"),
        (lambda s, r: r["paths"]["r"].__setitem__(0, [0, 0]), "result.paths.r[0][2]", "Field required"),
        (lambda s, r: r["schedule"][0].update(task="nope"), "result.schedule[0].task", "not in the snapshot"),
        (lambda s, r: r["schedule"][0].update(robot="nope"), "result.schedule[0].robot", "not in the snapshot"),
        (lambda s, r: r["schedule"][0].update(location=[3, 0]), "result.schedule[0].location", "is not task 'T''s location"),
        (lambda s, r: r["schedule"][0].update(end=1), "result.schedule[0].end", "before start"),
        (lambda s, r: r["schedule"][0].update(start="soon"), "result.schedule[0].start", "valid integer"),
        (lambda s, r: r["assignment"].update(r=["T", "nope"]), "result.assignment.r[1]", "not in the snapshot"),
        (lambda s, r: r.update(suitability={"robots": ["r"], "tasks": ["T"], "scores": [[0.5, 0.1]]}),
         "result.suitability", "robots × tasks"),
        (lambda s, r: s["robots"][0].update(start=[7, 7]), "snapshot.robots[0].start", "outside the 4×3 grid"),
        (lambda s, r: s["site"].update(width=0), "snapshot.site.width", "greater than or equal to 1"),
    ],
)
def test_bad_documents_name_the_field(change, field, message):
    snapshot, result = small_site(), small_result()
    change(snapshot, result)
    with pytest.raises(SceneError) as info:
        build_scene(snapshot, result)
    errors = {e["field"]: e["message"] for e in info.value.errors}
    assert field in errors, errors
    assert message in errors[field]


def test_documents_of_the_wrong_type_are_refused():
    assert _fields([], None) == ["snapshot"]
    assert _fields(small_site(), "a plan") == ["result"]
    assert _fields("x", 3) == ["snapshot", "result"]
