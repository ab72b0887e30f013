"""app.engine.replan: a previous plan, a time step and changes → the new scenario document."""

from __future__ import annotations

from typing import Any

import pytest
from pydantic import ValidationError

from app.engine.pipeline import PlanOptions, run_plan
from app.engine.profiles import load_scenario
from app.engine.replan import Changes, ReplanError, position_at, replan_scenario


def yard() -> dict[str, Any]:
    """Two robots, two chains of two tasks (T2 after T1, T4 after T3); T3 takes longer than T1."""
    return {"site": {"name": "yard", "width": 8, "height": 3},
            "robots": [{"name": "R1", "start": [0, 0]}, {"name": "R2", "start": [0, 2]}],
            "tasks": [{"name": "T1", "location": [3, 0], "duration": 2},
                      {"name": "T2", "location": [5, 0], "duration": 2, "depends_on": ["T1"]},
                      {"name": "T3", "location": [3, 2], "duration": 4},
                      {"name": "T4", "location": [6, 2], "duration": 2, "depends_on": ["T3"]}]}


@pytest.fixture(scope="module")
def planned() -> tuple[dict[str, Any], dict[str, Any]]:
    scenario = load_scenario(yard())
    result = run_plan(scenario, PlanOptions(seed=0)).to_json()
    assert result["status"] == "succeeded"
    return scenario.document(), result


def slot(result: dict[str, Any], task: str) -> dict[str, Any]:
    return next(s for s in result["schedule"] if s["task"] == task)


def errors_of(exc: pytest.ExceptionInfo[ReplanError]) -> dict[str, str]:
    return {e["field"]: e["message"] for e in exc.value.errors}


def test_position_at_a_step():
    path = [[0, 0, 0], [1, 0, 1], [1, 0, 2], [2, 0, 3]]
    assert [position_at(path, t, (9, 9)) for t in (0, 1, 2, 3, 50)] == [(0, 0), (1, 0), (1, 0), (2, 0), (2, 0)]
    assert position_at([], 4, (5, 6)) == (5, 6)
    assert position_at([[3, 3, 2]], 1, (0, 0)) == (0, 0)  # before its first entry: at its start


def test_robots_start_where_they_are_and_tasks_keep_what_is_done(planned):
    snapshot, result = planned
    t1 = slot(result, "T1")
    at = t1["end"]  # T1 just done
    new = replan_scenario(snapshot, result, at)
    tasks = {t["name"]: t for t in new.document["tasks"]}
    assert tasks["T1"]["status"] == "done" and tasks["T3"]["status"] == "in_progress"
    for name in ("T2", "T3", "T4"):
        s = slot(result, name)
        if s["end"] <= at:
            assert tasks[name]["status"] == "done"
        elif s["start"] <= at:
            assert tasks[name]["status"] == "in_progress" and tasks[name]["duration"] == s["end"] - at
        else:
            assert tasks[name]["status"] == "pending" and tasks[name]["duration"] == 2
    for robot in new.document["robots"]:
        assert robot["start"] == list(position_at(result["paths"][robot["name"]], at, (0, 0)))
    assert new.summary["at"] == at and "T1" in new.summary["done"]
    again = run_plan(new.scenario, PlanOptions(seed=0)).to_json()
    assert again["status"] == "succeeded"
    done_names = {t["name"] for t in new.document["tasks"] if t["status"] == "done"}
    assert {s["task"] for s in again["skipped_tasks"]} == done_names
    assert not done_names & set(sum(again["assignment"].values(), []))
    assert replan_scenario(snapshot, result, at).document == new.document  # deterministic


def test_at_zero_changes_nothing_but_past_the_end_everything_is_done(planned):
    snapshot, result = planned
    assert replan_scenario(snapshot, result, 0).document == load_scenario(snapshot).document()
    end = replan_scenario(snapshot, result, 10**6)
    assert all(t["status"] == "done" for t in end.document["tasks"])


def test_changes_offline_removed_obstacles_and_newcomers(planned):
    snapshot, result = planned
    at = slot(result, "T2")["start"]  # R1 has left T1's cell and started T2; T3 is done, T4 not begun
    assert slot(result, "T1")["end"] <= at and slot(result, "T3")["end"] <= at < slot(result, "T4")["start"]
    changes = Changes(offline_robots=["R2"], remove_tasks=["T4"], add_obstacles=[[3, 0], [7, 0]],
                      add_robots=[{"name": "R3", "start": [7, 1]}],
                      add_tasks=[{"name": "T5", "location": [4, 1], "depends_on": ["T1"]}])
    new = replan_scenario(snapshot, result, at, changes)
    tasks = {t["name"]: t for t in new.document["tasks"]}
    assert "T4" not in tasks  # removed
    assert "T1" not in tasks  # done, and under a new obstacle: it leaves the document ...
    assert tasks["T5"]["depends_on"] == []  # ... and counts as met
    assert tasks["T2"]["status"] == "in_progress" and tasks["T3"]["status"] == "done"
    assert [3, 0] in new.document["site"]["obstacles"] and [7, 0] in new.document["site"]["obstacles"]
    robots = {r["name"]: r for r in new.document["robots"]}
    assert robots["R2"]["status"] == "offline" and robots["R3"]["start"] == [7, 1]
    assert robots["R1"]["start"] == [5, 0]
    s = new.summary
    assert s["removed_tasks"] == ["T4"] and s["removed_dependants"] == [] and s["dropped_done_tasks"] == ["T1"]
    assert s["offline_robots"] == ["R2"] and s["added_robots"] == ["R3"] and s["added_tasks"] == ["T5"]
    assert s["added_obstacles"] == [[3, 0], [7, 0]]
    assert s["in_progress"] == [{"task": "T2", "robot": "R1", "remaining": slot(result, "T2")["end"] - at}]
    again = run_plan(new.scenario, PlanOptions()).to_json()
    assert again["status"] == "succeeded" and again["paths"]["R2"] == [[*robots["R2"]["start"], 0]]
    assert sorted(sum(again["assignment"].values(), [])) == ["T2", "T5"]


def test_removing_a_task_removes_what_depends_on_it(planned):
    snapshot, result = planned
    new = replan_scenario(snapshot, result, 0, Changes(remove_tasks=["T1"]))
    assert [t["name"] for t in new.document["tasks"]] == ["T3", "T4"]
    assert new.summary["removed_dependants"] == ["T2"]


def test_a_cancelled_task_under_a_new_obstacle_leaves_with_its_dependants(planned):
    snapshot, result = planned
    doc = load_scenario(snapshot).document()
    doc["tasks"][2]["status"] = "cancelled"  # T3
    new = replan_scenario(doc, result, 0, Changes(add_obstacles=[[3, 2]]))
    names = [t["name"] for t in new.document["tasks"]]
    assert names == ["T1", "T2"]
    assert new.summary["dropped_cancelled_tasks"] == ["T3"] and new.summary["removed_dependants"] == ["T4"]


@pytest.mark.parametrize(
    ("changes", "field", "needle"),
    [
        ({"offline_robots": ["R9"]}, "changes.offline_robots[0]", "no robot 'R9'"),
        ({"remove_tasks": ["T9"]}, "changes.remove_tasks[0]", "no task 'T9'"),
        ({"add_obstacles": [[8, 0]]}, "changes.add_obstacles[0]", "outside the 8×3 grid"),
        ({"add_obstacles": [[0, 0]]}, "changes.add_obstacles[0]", "robot 'R1' stands"),
        ({"add_obstacles": [[1, 1], [5, 0]]}, "changes.add_obstacles[1]", "holds task 'T2' (pending)"),
        ({"add_robots": [{"name": "R1", "start": [7, 1]}]}, "changes.add_robots[0].name", "used twice"),
        ({"add_robots": [{"name": "R3", "start": [0, 0]}]}, "changes.add_robots[0].start", "taken by robot 'R1'"),
        ({"add_tasks": [{"name": "T1", "location": [1, 1]}]}, "changes.add_tasks[0].name", "already a task"),
        ({"add_tasks": [{"name": "T5", "location": [9, 9]}]}, "changes.add_tasks[0].location", "outside"),
        ({"add_tasks": [{"name": "T5", "location": [1, 1], "depends_on": ["T3"]}], "remove_tasks": ["T3"]},
         "changes.add_tasks[0].depends_on[0]", "not a task of this site"),
    ],
)
def test_bad_changes_are_named(planned, changes: dict[str, Any], field: str, needle: str):
    snapshot, result = planned
    with pytest.raises(ReplanError) as info:
        replan_scenario(snapshot, result, 0, Changes.model_validate(changes))
    assert needle in errors_of(info).get(field, ""), info.value.errors


def test_bad_steps_and_previous_plans_are_named(planned):
    snapshot, result = planned
    for at in (-1, True, 1.5):
        with pytest.raises(ReplanError) as info:
            replan_scenario(snapshot, result, at)  # type: ignore[arg-type]
        assert "at" in errors_of(info)
    with pytest.raises(ReplanError) as info:
        replan_scenario(snapshot, {**result, "status": "failed"}, 0)
    assert "did not succeed" in errors_of(info)["plan_id"]
    with pytest.raises(ReplanError) as info:
        replan_scenario({"site": {"name": "x", "width": 0, "height": 1}}, result, 0)
    assert "not a valid scenario" in errors_of(info)["plan_id"]
    t1_end = slot(result, "T1")["end"]
    with pytest.raises(ReplanError) as info:
        replan_scenario(snapshot, result, t1_end, Changes(remove_tasks=["T1"]))
    assert "already done" in errors_of(info)["changes.remove_tasks[0]"]


def test_changes_reject_duplicates_and_unknown_fields():
    with pytest.raises(ValidationError, match="names the same one twice"):
        Changes(offline_robots=["A", "A"])
    with pytest.raises(ValidationError, match="Extra inputs"):
        Changes.model_validate({"teleport": ["A"]})


def test_an_in_progress_task_stays_with_the_robot_on_its_cell_and_goes_on_at_once(planned):
    snapshot, result = planned
    t3 = slot(result, "T3")
    at = t3["start"] + 1  # T3 half done
    new = replan_scenario(snapshot, result, at)
    again = run_plan(new.scenario, PlanOptions(seed=0)).to_json()
    assert again["status"] == "succeeded"
    entry = slot(again, "T3")
    assert entry["robot"] == t3["robot"] and entry["start"] == 0 and entry["end"] == t3["end"] - at
    assert again["assignment"][t3["robot"]][0] == "T3"
    # every candidate of the vote keeps it so: nobody else can take a half-done task over
    for cand in again["votes"]["rounds"][0]["candidates"]:
        assert [t3["robot"], "T3"] in cand["pairs"]
