"""The whole pipeline in the rounds mode: scenario → suitability → LLM hook → rounds → joined paths.

(The continuous schedule, the default, is tested in test_continuous.py with the same checks;
the properties at the end run both.)

Every plan here is checked against the independent validator (app/engine/mapf/validate.py)
on the *joined* paths of the whole plan, and its schedule against the scenario: each task
starts when its robot is on the task's cell, stays there until it ends, starts after every
task it depends on ends, and no robot does two tasks at once.
"""

from __future__ import annotations

import json
from itertools import pairwise
from typing import Any

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from pydantic import ValidationError

from app.engine.assignment import Adjudication, AssignOptions, assign
from app.engine.mapf.grid import Grid
from app.engine.mapf.validate import validate_paths
from app.engine.pipeline import (
    STAGES,
    LLMStage,
    PlanCancelled,
    PlanOptions,
    path_grid,
    run_plan,
)
from app.engine.profiles import Scenario, load_scenario, read_scenario_file
from app.engine.schedule.rounds import Job, parking_goals, plan_paths
from app.engine.suitability import SuitabilityMatrix, compute_suitability
from tests.conftest import ROOT, TABLE_1

CONSTRUCTION = ROOT / "app" / "engine" / "data" / "construction-30x60.json"
TIMING_KEYS = {"stage_seconds", "runtime_s", "time_limit_s", "seconds", "setup_s", "elapsed_s"}
ROUNDS = PlanOptions(schedule="rounds")


# --------------------------------------------------------------------------- checks


def cells_of(doc: dict[str, Any], robot: str) -> list[tuple[int, int]]:
    """A robot's path as cells, after checking its time stamps are 0, 1, 2, …"""
    path = doc["paths"][robot]
    assert [p[2] for p in path] == list(range(len(path))), f"{robot}: time stamps are not consecutive from 0"
    return [(p[0], p[1]) for p in path]


def at(line: list[tuple[int, int]], t: int) -> tuple[int, int]:
    return line[t] if t < len(line) else line[-1]


def check_plan(doc: dict[str, Any], sc: Scenario) -> None:
    """The joined paths pass the validator; the schedule is consistent with paths and dependencies."""
    assert doc["status"] == "succeeded", doc["error"]
    names = [r.name for r in sc.robots]
    assert list(doc["paths"]) == names  # every robot, idle and offline ones included
    lines = [cells_of(doc, n) for n in names]
    for r, line in zip(sc.robots, lines):
        assert line[0] == tuple(r.start)
        if r.status != "available":
            assert len(line) == 1  # offline robots never move
        if len(line) > 1:
            assert line[-1] != line[-2], f"{r.name}: the path goes on after its last move"
    v = validate_paths(Grid.from_site(sc.site), [r.start for r in sc.robots], [line[-1] for line in lines], lines, names)
    assert v.ok, v.problems
    tasks = {t.name: t for t in sc.tasks}
    line_of = dict(zip(names, lines))
    entries = {s["task"]: s for s in doc["schedule"]}
    assert len(entries) == len(doc["schedule"])  # each task at most once
    assert sorted(entries) == sorted(t for ts in doc["assignment"].values() for t in ts)
    for s in doc["schedule"]:
        task = tasks[s["task"]]
        assert s["end"] - s["start"] == task.duration
        assert s["location"] == list(task.location)
        for t in range(s["start"], s["end"] + 1):  # on the task's cell for the whole task
            assert at(line_of[s["robot"]], t) == tuple(task.location), (s, t)
        for dep in task.depends_on:
            if dep in entries:
                assert s["start"] >= entries[dep]["end"], f"{s['task']} starts before its dependency {dep} ends"
            else:
                assert tasks[dep].status == "done", f"{s['task']} scheduled although {dep} is not"
    by_robot: dict[str, list[dict[str, Any]]] = {}
    for s in doc["schedule"]:
        by_robot.setdefault(s["robot"], []).append(s)
    for robot, items in by_robot.items():
        items.sort(key=lambda s: s["start"])
        assert [s["task"] for s in items] == doc["assignment"][robot]
        for a, b in pairwise(items):
            assert b["start"] >= a["end"], f"{robot} does {a['task']} and {b['task']} at once"
    ends = [s["end"] for s in doc["schedule"]]
    assert doc["metrics"]["makespan"] >= max(ends, default=0)
    if doc["metrics"]["schedule_mode"] == "rounds":  # the rounds end with every robot at rest
        assert doc["metrics"]["makespan"] >= max((len(line) - 1 for line in lines), default=0)
    json.dumps(doc)  # JSON-ready


def strip_timing(value: Any) -> Any:
    if isinstance(value, dict):
        return {k: strip_timing(v) for k, v in value.items() if k not in TIMING_KEYS}
    if isinstance(value, list):
        return [strip_timing(v) for v in value]
    return value


def site(width: int, height: int, obstacles: list[list[int]] | None = None) -> dict[str, Any]:
    return {"name": "t", "width": width, "height": height, "obstacles": obstacles or []}


# --------------------------------------------------------------------------- the paper's Table I


def test_table_1_plans_as_in_the_paper():
    sc = read_scenario_file(str(TABLE_1))
    doc = run_plan(sc, ROUNDS).to_json()
    check_plan(doc, sc)
    assert doc["assignment"] == {"A": ["Place Wall Panel"], "C": ["Transport Module"]}
    assert [u["robot"] for u in doc["unassigned_robots"]] == ["B"]
    assert "meets no task's requirements" in doc["unassigned_robots"][0]["reason"]
    assert doc["unassigned_tasks"] == []
    grid = Grid.from_site(sc.site)
    d = grid.pairwise_distances([(0, 0), (11, 0)], [(8, 5), (3, 6)])
    start = {s["task"]: s["start"] for s in doc["schedule"]}
    # alone on an open site each robot takes a shortest path, so the task starts at the grid distance
    assert start == {"Place Wall Panel": int(d[0, 0]), "Transport Module": int(d[1, 1])}
    assert doc["paths"]["B"] == [[0, 7, 0]]
    m = doc["metrics"]
    assert m["sum_of_costs"] == d[0, 0] + d[1, 1] and m["makespan"] == max(d[0, 0], d[1, 1]) + 3
    assert m["search"]["rounds"][0]["status"] == "optimal" and m["search"]["rounds"][0]["algo"] == "cbs"
    assert set(m["stage_seconds"]) >= set(STAGES) | {"total"}
    assert m["validation"]["valid"] is True
    assert doc["suitability"]["robots"] == ["A", "B", "C"] and "cells" in doc["suitability"]
    assert doc["votes"]["method"] == "hybrid" and doc["options"]["planner"] == "cbs"


def test_the_bundled_construction_site_plans(tmp_path):
    sc = read_scenario_file(str(CONSTRUCTION))
    result = run_plan(sc, PlanOptions(schedule="rounds", time_limit_s=60))
    doc = result.to_json()
    check_plan(doc, sc)
    assert doc["unassigned_tasks"] == []
    assert len(doc["schedule"]) == len(sc.tasks)
    rounds = doc["metrics"]["search"]["rounds"]
    assert len(rounds) == doc["metrics"]["rounds"] > 5
    for a, b in pairwise(rounds):
        assert b["start"] == a["end"]  # rounds follow each other in time
    assert all(r["status"] in ("optimal", "bounded") for r in rounds)
    assert doc["metrics"]["sum_of_costs"] == sum(r["sum_of_costs"] for r in rounds)
    assert doc["metrics"]["makespan"] == rounds[-1]["end"]


# --------------------------------------------------------------------------- round mechanics


def welder_and_fitter(extra_tasks: list[dict[str, Any]] | None = None, **site_kw: Any) -> dict[str, Any]:
    """W can only weld, F can only fit; 'fit' follows 'weld' on the same cell [2, 1]."""
    return {
        "site": site_kw.get("site", site(5, 3)),
        "robots": [
            {"name": "W", "start": [0, 1], "capabilities": {"tools": ["welder"]}},
            {"name": "F", "start": [4, 1], "capabilities": {"tools": ["gripper"]}},
        ],
        "tasks": [
            {"name": "weld", "location": [2, 1], "duration": 2, "requirements": {"tools": ["welder"]}},
            {"name": "fit", "location": [2, 1], "duration": 1, "depends_on": ["weld"],
             "requirements": {"tools": ["gripper"]}},
            *(extra_tasks or []),
        ],
    }


def test_an_idle_robot_on_a_goal_of_the_round_is_parked_on_the_nearest_free_cell():
    sc = load_scenario(welder_and_fitter())
    doc = run_plan(sc, ROUNDS).to_json()
    check_plan(doc, sc)
    r0, r1 = doc["metrics"]["search"]["rounds"]
    assert r0["parked"] == []
    # W stands on [2, 1] after welding, and [2, 1] is F's goal in round 1: W is parked at
    # distance 1; of the free cells at distance 1 ([1, 1], [2, 0], [2, 2]; [3, 1] is free
    # too) the smallest cell id y * 5 + x is [2, 0]
    assert r1["parked"] == [{"robot": "W", "from": [2, 1], "to": [2, 0], "for": "fit"}]
    assert doc["paths"]["W"][-1][:2] == [2, 0]
    weld, fit = doc["schedule"]
    assert (weld["task"], fit["task"]) == ("weld", "fit") and fit["start"] >= weld["end"]


def test_parking_goals_rule():
    grid = Grid(4, 3, [(1, 0)])
    # robot 0 on [0, 0] must leave; [0, 1] (id 4) is robot 1's goal, so the nearest free cell
    # nobody wants is at distance 2: [0, 2] (id 8) or [1, 1] (id 5): the smaller id wins
    position = {0: (0, 0), 1: (0, 1), 2: (3, 2)}
    goal = {0: (0, 0), 1: (0, 1), 2: (0, 0)}  # robot 2 goes to robot 0's cell
    assert parking_goals(grid, position, goal, [0]) == {0: (1, 1)}
    # two robots parked in robot order: the second may not take the first one's cell
    position = {0: (0, 0), 1: (1, 2), 2: (0, 2), 3: (2, 2)}
    goal = {0: (0, 0), 1: (1, 2), 2: (0, 0), 3: (1, 2)}
    # robot 0: distance 1 is [0, 1] (id 4); robot 1 on [1, 2]: distance 1 has [1, 1] (id 5),
    # [0, 2] (robot 2's goal) and [2, 2] (id 10): [1, 1]
    assert parking_goals(grid, position, goal, [1, 0]) == {0: (0, 1), 1: (1, 1)}
    goal[2] = (1, 1)  # now robot 2 leaves [0, 2] for [1, 1]: only goals count, so robot 1 takes [0, 2]
    assert parking_goals(grid, position, goal, [0, 1]) == {0: (0, 1), 1: (0, 2)}
    # nowhere to go
    tiny = Grid(2, 1)
    assert parking_goals(tiny, {0: (0, 0), 1: (1, 0)}, {0: (0, 0), 1: (1, 0), 2: (0, 0)}, [0]) == {0: None}


def test_an_idle_robot_steps_aside_and_comes_back():
    # a 5-cell corridor with one side pocket at [2, 1]; idle B stands in the middle of A's way
    doc_in = {
        "site": site(5, 2, [[0, 1], [1, 1], [3, 1], [4, 1]]),
        "robots": [{"name": "A", "start": [0, 0], "capabilities": {"tools": ["welder"]}},
                   {"name": "B", "start": [2, 0]}],
        "tasks": [{"name": "T", "location": [4, 0], "duration": 1, "requirements": {"tools": ["welder"]}}],
    }
    sc = load_scenario(doc_in)
    doc = run_plan(sc, ROUNDS).to_json()
    check_plan(doc, sc)
    b = cells_of(doc, "B")
    assert (2, 1) in b and b[-1] == (2, 0)  # stepped into the pocket and back
    assert doc["unassigned_robots"][0]["robot"] == "B"


def test_rounds_with_zero_durations_and_a_robot_reusing_its_cell():
    extra = [{"name": "weld again", "location": [2, 1], "duration": 0, "depends_on": ["fit"],
              "requirements": {"tools": ["welder"]}}]
    sc = load_scenario(welder_and_fitter(extra))
    doc = run_plan(sc, ROUNDS).to_json()
    check_plan(doc, sc)
    assert doc["assignment"] == {"W": ["weld", "weld again"], "F": ["fit"]}
    last = doc["schedule"][-1]
    assert last["task"] == "weld again" and last["start"] == last["end"]
    parked = [p for r in doc["metrics"]["search"]["rounds"] for p in r["parked"]]
    assert [p["robot"] for p in parked] == ["W", "F"]  # each in turn leaves the shared cell


# --------------------------------------------------------------------------- edge cases


def test_no_robots_no_tasks_and_everyone_offline_give_clear_results():
    doc = run_plan(load_scenario({"site": site(3, 3)}), ROUNDS).to_json()
    assert doc["status"] == "succeeded" and doc["paths"] == {} and doc["schedule"] == []
    sc = load_scenario({"site": site(3, 3), "robots": [{"name": "a", "start": [0, 0]}]})
    doc = run_plan(sc, ROUNDS).to_json()
    check_plan(doc, sc)
    assert doc["unassigned_robots"] == [{"robot": "a", "reason": "no tasks to do"}] and doc["paths"] == {"a": [[0, 0, 0]]}
    doc = run_plan(load_scenario({"site": site(3, 3), "tasks": [{"name": "t", "location": [1, 1]}]}), ROUNDS).to_json()
    assert doc["status"] == "succeeded" and doc["unassigned_tasks"] == [{"task": "t", "reason": "no robot is available"}]
    sc = load_scenario({"site": site(3, 3), "robots": [{"name": "a", "start": [0, 0], "status": "offline"}],
                        "tasks": [{"name": "t", "location": [1, 1]}]})
    doc = run_plan(sc, ROUNDS).to_json()
    check_plan(doc, sc)
    assert doc["unassigned_robots"] == [{"robot": "a", "reason": "offline"}]
    assert doc["unassigned_tasks"][0]["reason"].startswith("no robot is available")
    assert doc["metrics"]["makespan"] == 0 and doc["metrics"]["search"]["rounds"] == []


def test_tasks_nobody_can_do_and_their_dependants_are_reported():
    sc = load_scenario({
        "site": site(4, 4),
        "robots": [{"name": "a", "start": [0, 0], "capabilities": {"payload_kg": 100}}],
        "tasks": [
            {"name": "heavy", "location": [3, 3], "requirements": {"payload_kg": {"min": 900}}},
            {"name": "after heavy", "location": [2, 2], "depends_on": ["heavy"]},
            {"name": "light", "location": [1, 1], "requirements": {"payload_kg": {"min": 50}}},
        ],
    })
    doc = run_plan(sc, ROUNDS).to_json()
    check_plan(doc, sc)
    reasons = {u["task"]: u["reason"] for u in doc["unassigned_tasks"]}
    assert "needs payload_kg ≥ 900 kg" in reasons["heavy"] and "100 kg" in reasons["heavy"]
    assert reasons["after heavy"] == "blocked: depends on 'heavy', which cannot be assigned"
    assert doc["assignment"] == {"a": ["light"]}


def test_a_task_cell_no_capable_robot_can_reach():
    # [3, 0] is walled off by obstacles
    sc = load_scenario({
        "site": site(4, 2, [[2, 0], [3, 1]]),
        "robots": [{"name": "a", "start": [0, 0]}],
        "tasks": [{"name": "walled", "location": [3, 0]}, {"name": "open", "location": [1, 1]}],
    })
    doc = run_plan(sc, ROUNDS).to_json()
    check_plan(doc, sc)
    assert doc["unassigned_tasks"][0]["task"] == "walled"
    assert "can reach its location [3, 0]" in doc["unassigned_tasks"][0]["reason"]
    assert doc["assignment"] == {"a": ["open"]}


def test_offline_robots_are_obstacles_for_the_others():
    # a corridor 5 × 1 with a pocket; offline Z blocks the corridor at [2, 0], so only the
    # task on the near side is reachable, and the task on Z's own cell names Z
    sc = load_scenario({
        "site": site(5, 1),
        "robots": [{"name": "a", "start": [0, 0]}, {"name": "Z", "start": [2, 0], "status": "offline"}],
        "tasks": [{"name": "near", "location": [1, 0]}, {"name": "on Z", "location": [2, 0]},
                  {"name": "far", "location": [4, 0]}],
    })
    doc = run_plan(sc, ROUNDS).to_json()
    check_plan(doc, sc)
    reasons = {u["task"]: u["reason"] for u in doc["unassigned_tasks"]}
    assert set(reasons) == {"on Z", "far"}
    assert "occupied by offline robot 'Z'" in reasons["on Z"]
    assert "can reach its location [4, 0]" in reasons["far"]
    assert doc["assignment"] == {"a": ["near"]} and doc["paths"]["Z"] == [[2, 0, 0]]
    assert path_grid(sc).blocked[2] and not Grid.from_site(sc.site).blocked[2]


def test_assign_takes_the_grid_robots_move_on():
    sc = read_scenario_file(str(TABLE_1))
    m = compute_suitability(sc)
    with pytest.raises(ValueError, match=r"grid: 3×3 is not the site's 12×8"):
        assign(sc, m, grid=Grid(3, 3))
    with pytest.raises(ValueError, match=r"grid: the start \[0, 0\] of available robot 'A' is blocked"):
        assign(sc, m, grid=Grid(12, 8, [(0, 0)]))
    # Transport Module's cell walled in: only the wall panel is left, and C suits it best
    walls = [(2, 6), (4, 6), (3, 5), (3, 7)]
    res = assign(sc, m, grid=Grid(12, 8, [*sc.site.obstacles, *walls]))
    assert res.assignment == {"C": ["Place Wall Panel"]}
    assert res.unassigned_tasks[0]["task"] == "Transport Module"
    assert "can reach its location [3, 6]" in res.unassigned_tasks[0]["reason"]


# --------------------------------------------------------------------------- limits and failures


CORRIDOR_DEADLOCK = {  # A must pass idle B in a one-cell-wide corridor: no solution exists
    "site": site(3, 1),
    "robots": [{"name": "A", "start": [0, 0], "capabilities": {"tools": ["welder"]}}, {"name": "B", "start": [1, 0]}],
    "tasks": [{"name": "T", "location": [2, 0], "requirements": {"tools": ["welder"]}}],
}


@pytest.mark.parametrize("planner", ["cbs", "ecbs"])
def test_a_round_without_paths_fails_the_plan_within_the_time_limit(planner):
    sc = load_scenario(CORRIDOR_DEADLOCK)
    result = run_plan(sc, PlanOptions(schedule="rounds", planner=planner, time_limit_s=1.5))
    doc = result.to_json()
    assert doc["status"] == "failed" and not result.succeeded
    err = doc["error"]
    assert err["stage"] == "paths" and err["round"] == 0 and err["kind"] == "timeout"
    assert err["message"].startswith("round 0: no collision-free paths within the path stage's time limit of 1.5 s")
    assert doc["schedule"] == [] and doc["paths"] == {}
    assert doc["metrics"]["sum_of_costs"] is None and doc["assignment"] == {"A": ["T"]}
    attempts = doc["metrics"]["search"]["rounds"][0]["attempts"]
    # the fallback's ladder: CBS, then ECBS(w), then ECBS with 1.5·w and 3·w
    ladder = [("ecbs", 1.2), ("ecbs", 1.8), ("ecbs", 3.6)]
    want = ([("cbs", None)] + ladder) if planner == "cbs" else ladder
    tried = [(a["algo"], a.get("w")) for a in attempts]
    # in the ladder's order; on a loaded machine a rung can overrun its share and leave the
    # later ones no time (the limit is the plan's, not each rung's), so the ladder may end early
    assert tried and tried == want[:len(tried)]
    assert all(a["status"] == "timeout" for a in attempts)
    assert sum(a["time_limit_s"] for a in attempts) <= 1.5 + 1e-6
    json.dumps(doc)


def test_cbs_timeout_falls_back_to_ecbs_and_is_recorded():
    doc_in = {  # a swap through a corridor with a pocket: the root has a conflict
        "site": site(5, 2, [[0, 1], [1, 1], [3, 1], [4, 1]]),
        "robots": [{"name": "A", "start": [0, 0], "capabilities": {"tools": ["welder"]}},
                   {"name": "B", "start": [4, 0], "capabilities": {"tools": ["gripper"]}}],
        "tasks": [{"name": "TA", "location": [4, 0], "requirements": {"tools": ["welder"]}},
                  {"name": "TB", "location": [0, 0], "requirements": {"tools": ["gripper"]}}],
    }
    sc = load_scenario(doc_in)
    # CBS gets a vanishing share of the time: it times out, ECBS(w) solves with the rest
    doc = run_plan(sc, PlanOptions(schedule="rounds", cbs_time_share=1e-9, w=1.5)).to_json()
    check_plan(doc, sc)
    r0 = doc["metrics"]["search"]["rounds"][0]
    assert r0["fallback"] is True and r0["algo"] == "ecbs" and r0["status"] == "bounded"
    assert [a["algo"] for a in r0["attempts"]] == ["cbs", "ecbs"] and r0["attempts"][0]["status"] == "timeout"
    assert r0["attempts"][1]["w"] == 1.5 and r0["bound"] <= 1.5
    # the share applies only with the fallback: without it CBS has all the time
    doc = run_plan(sc, PlanOptions(schedule="rounds", cbs_time_share=1e-9, fallback_to_ecbs=False)).to_json()
    assert doc["status"] == "succeeded" and doc["metrics"]["search"]["rounds"][0]["algo"] == "cbs"
    # and a CBS timeout without the fallback fails the plan, naming the round and the planner
    doc = run_plan(load_scenario(CORRIDOR_DEADLOCK), PlanOptions(schedule="rounds", time_limit_s=0.2, fallback_to_ecbs=False)).to_json()
    assert doc["status"] == "failed" and doc["error"]["round"] == 0
    assert "cbs stopped by its time limit of 0.2 s" in doc["error"]["message"]
    assert [a["algo"] for a in doc["metrics"]["search"]["rounds"][0]["attempts"]] == ["cbs"]
    # with the optimal planner and time to spare, CBS proves the optimum
    doc = run_plan(sc, ROUNDS).to_json()
    r0 = doc["metrics"]["search"]["rounds"][0]
    assert r0["status"] == "optimal" and r0["fallback"] is False and r0["bound"] == 1.0


def test_plan_paths_reports_infeasible_rounds_with_the_robot_and_cell():
    # a goal in a region the robot cannot reach (the caller did not check): infeasible at once
    grid = Grid(3, 2, [(1, 0), (1, 1)])
    plan = plan_paths(grid, ["a"], [(0, 0)], [0], [[Job(0, "t", (2, 0), 1)]], time_limit_s=5)
    f = plan.failure
    assert f is not None and f.kind == "infeasible" and f.round == 0 and f.robot == "a" and f.cell == (2, 0)
    assert f.message.startswith("round 0: no collision-free paths (cbs): agent 0 (a): its goal [2, 0] cannot be reached")
    with pytest.raises(ValueError, match="planner: must be one of cbs, ecbs"):
        plan_paths(grid, ["a"], [(0, 0)], [0], [], planner="astar")


def test_the_time_limit_is_shared_by_the_rounds():
    now = [0.0]
    grid = Grid(4, 1)
    rounds = [[Job(0, "t1", (1, 0), 1)], [Job(0, "t2", (2, 0), 1)]]

    def jump(event: dict[str, Any]) -> None:  # round 0 "takes" 100 s
        if event["event"] == "round_end":
            now[0] = 100.0

    plan = plan_paths(grid, ["a"], [(0, 0)], [0], rounds, time_limit_s=10, clock=lambda: now[0], progress=jump)
    assert plan.failure is not None and plan.failure.round == 1 and plan.failure.kind == "time_limit"
    assert "used up by the earlier rounds" in plan.failure.message
    # cbs: half of the round's part (10 s over the 2 rounds left)
    assert plan.rounds[0].attempts[0].time_limit_s == pytest.approx(2.5)


def test_a_hard_round_climbs_the_ladder_without_starving_the_later_rounds(monkeypatch):
    """Each attempt but the last gets a share of the round's part; the last all that remains."""
    from app.engine.mapf.result import MapfResult
    from app.engine.mapf.solver import MapfProblem

    now = [0.0]
    calls: list[tuple[int, str, float | None, float]] = []
    real = MapfProblem.solve

    def fake(problem, *, algo, w, time_limit_s, **kw):
        calls.append((current[0], algo, w if algo == "ecbs" else None, time_limit_s))
        if current[0] == 0 and not (algo == "ecbs" and w >= 3.0):  # round 0: only the loosest bound works
            now[0] += time_limit_s  # a timeout uses its whole limit
            return MapfResult(status="timeout", algo=algo, names=list(problem.names), stopped_by="time_limit",
                              lower_bound=1, w=w if algo == "ecbs" else None)
        return real(problem, algo=algo, w=w, time_limit_s=time_limit_s, **kw)

    current = [0]

    def on(event: dict[str, Any]) -> None:
        if event["event"] == "round":
            current[0] = event["round"]

    monkeypatch.setattr(MapfProblem, "solve", fake)
    grid = Grid(4, 1)
    rounds = [[Job(0, f"t{k}", (k + 1, 0), 1)] for k in range(3)]
    plan = plan_paths(grid, ["a"], [(0, 0)], [0], rounds, time_limit_s=12, clock=lambda: now[0], progress=on)
    assert plan.failure is None
    first = [(algo, w, round(t, 6)) for r, algo, w, t in calls if r == 0]
    # part = 12 / 3 = 4 s: CBS 2 s, ECBS(1.2) 1 s (half of the part's 2 s left), ECBS(1.8) 0.5 s,
    # ECBS(3.6) everything that remains (12 − 3.5 s)
    assert first == [("cbs", None, 2.0), ("ecbs", 1.2, 1.0), ("ecbs", 1.8, 0.5), ("ecbs", 3.6, 8.5)]
    assert plan.rounds[0].result.status == "bounded" and plan.rounds[0].result.w == 3.6
    assert [a.result.algo for a in plan.rounds[1].attempts] == ["cbs"]  # round 1 still had time
    assert plan.rounds[1].attempts[0].time_limit_s == pytest.approx(8.5 / 2 * 0.5)


# --------------------------------------------------------------------------- hooks


def test_progress_reports_every_stage_in_order_and_ends_at_one():
    sc = load_scenario(welder_and_fitter())
    events: list[dict[str, Any]] = []
    run_plan(sc, ROUNDS, progress=events.append)
    fractions = [e["fraction"] for e in events]
    assert fractions == sorted(fractions) and fractions[-1] == 1.0 and fractions[0] == 0.0
    starts = [e["stage"] for e in events if e["event"] == "start"]
    assert starts == list(STAGES)
    rounds = [e for e in events if e["event"] == "round"]
    assert [(e["round"], e["rounds"]) for e in rounds] == [(0, 2), (1, 2)]
    assert all(0.3 <= e["fraction"] < 1.0 for e in rounds)


def crowded_welder_and_fitter() -> Scenario:
    """welder_and_fitter on a 5 × 2 site with idle X in the way: round 0 has conflicts."""
    doc_in = welder_and_fitter(site=site(5, 2))
    doc_in["robots"].append({"name": "X", "start": [1, 0]})
    return load_scenario(doc_in)


@pytest.mark.parametrize(("after", "stage", "round_"), [
    (0, "suitability", None), (1, "llm", None), (2, "assignment", None), (3, "paths", None),
    (4, "paths", 0),  # the poll before round 0
    (5, "paths", 0),  # inside the planner of round 0
])
def test_cancel_is_polled_before_every_stage_and_round_and_inside_the_planner(after, stage, round_):
    sc = crowded_welder_and_fitter()
    calls: list[int] = []

    def cancel() -> bool:
        calls.append(1)
        return len(calls) > after

    with pytest.raises(PlanCancelled) as info:
        run_plan(sc, ROUNDS, cancel=cancel)
    assert (info.value.stage, info.value.round) == (stage, round_)
    assert str(info.value).startswith("plan cancelled during " + stage)
    assert len(calls) == after + 1  # nothing polled after the cancellation


def test_cancel_between_rounds():
    sc = crowded_welder_and_fitter()
    events: list[dict[str, Any]] = []
    with pytest.raises(PlanCancelled) as info:
        run_plan(sc, ROUNDS, progress=events.append, cancel=lambda: any(e["event"] == "round_end" for e in events))
    assert (info.value.stage, info.value.round) == ("paths", 1)
    assert [e["round"] for e in events if e["event"] == "round_end"] == [0]


def test_the_planner_polls_cancel_inside_a_round():
    sc = crowded_welder_and_fitter()
    polls = {"n": 0}

    def count() -> bool:
        polls["n"] += 1
        return False

    run_plan(sc, ROUNDS, cancel=count)
    assert polls["n"] > 4 + 2  # 4 stages, 2 rounds: the rest came from inside the planner


class FakeLLM:
    """Scores every undetermined cell 1.0 for robots named 'anchor*', 0.0 otherwise."""

    def __init__(self) -> None:
        self.calls = 0

    def score(self, scenario: Scenario, matrix: SuitabilityMatrix) -> tuple[SuitabilityMatrix, dict[str, Any]]:
        self.calls += 1
        answers = {(i, j): (1.0 if matrix.robots[i].startswith("anchor") else 0.0, {"model": "fake", "rationale": "test"})
                   for i, j in matrix.undetermined_cells()}
        return matrix.with_llm_scores(answers), {"model": "fake", "calls": len(answers)}


STORM = {
    "site": site(6, 3),
    "robots": [{"name": "anchor-1", "start": [0, 0], "description": "a small rig", "capabilities": {"payload_kg": 50}},
               {"name": "storm-bot", "start": [5, 2], "description": "heavy anchoring rig for storms",
                "capabilities": {"payload_kg": 60}}],
    "tasks": [{"name": "Anchor modules", "location": [3, 1], "duration": 2,
               "description": "Anchor the modules placed today before the storm"}],
}


def test_the_llm_stage_hook_rescores_undetermined_cells():
    sc = load_scenario(STORM)
    # without an LLM the keyword fallback prefers storm-bot ("anchoring", "storm" in its description)
    doc = run_plan(sc, ROUNDS).to_json()
    assert doc["assignment"] == {"storm-bot": ["Anchor modules"]}
    assert doc["llm"]["used"] is False and "no LLM stage configured" in doc["llm"]["reason"]
    assert doc["suitability"]["cells"][1][0]["source"] == "fallback"
    fake = FakeLLM()
    assert isinstance(fake, LLMStage)
    doc = run_plan(sc, ROUNDS, llm=fake).to_json()
    check_plan(doc, sc)
    assert fake.calls == 1 and doc["llm"]["used"] is True and doc["llm"]["report"] == {"model": "fake", "calls": 2}
    assert doc["llm"]["llm_cells"] == 2 and doc["suitability"]["cells"][0][0]["source"] == "llm"
    assert doc["assignment"] == {"anchor-1": ["Anchor modules"]}
    # options.llm = false: the stage is not called
    doc = run_plan(sc, PlanOptions(schedule="rounds", llm=False), llm=fake).to_json()
    assert fake.calls == 1 and doc["llm"]["enabled"] is False and doc["assignment"] == {"storm-bot": ["Anchor modules"]}


def test_a_failing_llm_stage_keeps_the_fallback_and_a_wrong_one_is_refused():
    sc = load_scenario(STORM)

    class Broken:
        def score(self, scenario, matrix):
            raise RuntimeError("model unreachable")

    doc = run_plan(sc, ROUNDS, llm=Broken()).to_json()
    assert doc["status"] == "succeeded" and doc["llm"]["error"] == "RuntimeError: model unreachable"
    assert doc["assignment"] == {"storm-bot": ["Anchor modules"]}

    class Wrong:
        def score(self, scenario, matrix):
            return matrix

    with pytest.raises(TypeError, match=r"llm stage: score\(\) must return \(SuitabilityMatrix, dict\)"):
        run_plan(sc, ROUNDS, llm=Wrong())

    class Other:
        def score(self, scenario, matrix):
            return SuitabilityMatrix.from_scores(["x", "y"], ["z"], np.zeros((2, 1))), {}

    with pytest.raises(ValueError, match="other robots or tasks"):
        run_plan(sc, ROUNDS, llm=Other())
    with pytest.raises(TypeError, match=r"llm: must have a score\(scenario, matrix\) method"):
        run_plan(sc, ROUNDS, llm=object())  # type: ignore[arg-type]


def test_the_adjudicator_is_passed_to_assign_unless_the_llm_is_off():
    sc = load_scenario({
        "site": site(6, 3),
        "robots": [{"name": "p", "start": [0, 0], "capabilities": {"payload_kg": 500}},
                   {"name": "q", "start": [5, 2], "capabilities": {"payload_kg": 450}}],
        "tasks": [{"name": "t1", "location": [2, 1], "requirements": {"payload_kg": {"min": 400}}},
                  {"name": "t2", "location": [4, 1], "requirements": {"payload_kg": {"min": 300}}}],
    })
    asked = []

    def adjudicator(request):
        asked.append(request)
        return Adjudication(choice=request.ids[1], rationale="prefer the second", model="fake")

    # a low quality floor lets the swapped assignment be a candidate; margin 1: always ask
    opts = PlanOptions(schedule="rounds", adjudication_margin=1.0, quality_floor=0.5)
    assert run_plan(sc, opts).to_json()["assignment"] == {"p": ["t1"], "q": ["t2"]}
    doc = run_plan(sc, opts, adjudicator=adjudicator).to_json()
    check_plan(doc, sc)
    rnd = doc["votes"]["rounds"][0]
    assert len(asked) == 1 and rnd["decided_by"] == "adjudicator" and rnd["hybrid"]["adjudication"]["model"] == "fake"
    assert doc["assignment"] == {"p": ["t2"], "q": ["t1"]} and doc["llm"]["adjudicator"] is True
    asked.clear()
    doc = run_plan(sc, opts.model_copy(update={"llm": False}), adjudicator=adjudicator).to_json()
    assert asked == [] and doc["votes"]["rounds"][0]["hybrid"]["adjudication"] is None
    assert doc["assignment"] == {"p": ["t1"], "q": ["t2"]}


# --------------------------------------------------------------------------- options


def test_plan_options_are_validated_with_the_field_named():
    cases = {
        "planner": "astar", "w": 0.9, "time_limit_s": 0, "cbs_time_share": 1.5, "method": "dictator",
        "quality_floor": 2, "seed": "x", "max_rounds": 0,
    }
    for field, value in cases.items():
        with pytest.raises(ValidationError) as info:
            PlanOptions(**{field: value})
        assert info.value.errors()[0]["loc"] == (field,), field
    for bad in (float("inf"), float("nan")):
        with pytest.raises(ValidationError):
            PlanOptions(time_limit_s=bad)
        with pytest.raises(ValidationError):
            PlanOptions(w=bad)
    with pytest.raises(ValidationError) as info:
        PlanOptions(speed="fast")
    assert info.value.errors()[0]["loc"] == ("speed",)
    opts = PlanOptions(method="borda", planner="ecbs", w=2, time_limit_s=5, seed=3, llm=False)
    again = PlanOptions.model_validate_json(opts.model_dump_json())
    assert again == opts
    assert opts.assign_options() == AssignOptions(method="borda", seed=3)
    schema = PlanOptions.model_json_schema()
    assert schema["additionalProperties"] is False and schema["properties"]["planner"]["enum"] == ["cbs", "ecbs"]


def test_run_plan_refuses_wrong_arguments():
    sc = read_scenario_file(str(TABLE_1))
    with pytest.raises(TypeError, match="scenario: expected a validated Scenario"):
        run_plan({"site": {}})  # type: ignore[arg-type]
    with pytest.raises(TypeError, match="options: expected PlanOptions"):
        run_plan(sc, AssignOptions())  # type: ignore[arg-type]
    with pytest.raises(TypeError, match="progress: must be callable"):
        run_plan(sc, progress=3)  # type: ignore[arg-type]
    with pytest.raises(TypeError, match="cancel: must be callable"):
        run_plan(sc, cancel="no")  # type: ignore[arg-type]


# --------------------------------------------------------------------------- properties


def random_scenario(seed: int) -> dict[str, Any]:
    """A small random site: open grid, or from 5 × 5 on a pillar lattice (the free grid stays
    2-connected and is no cycle, so with two free cells every round has paths: Kornhauser,
    Miller, Spirakis, FOCS 1984), 1–5 robots on at most a quarter of the cells, 0–7 tasks
    with dependencies, priorities, durations 0–3 and shared task cells."""
    rng = np.random.default_rng(seed)
    w, h = int(rng.integers(3, 8)), int(rng.integers(3, 6))
    pillars = w >= 5 and h >= 5 and rng.random() < 0.5
    obstacles = [[x, y] for x in range(1, w - 1, 2) for y in range(1, h - 1, 2)] if pillars else []
    free = [(x, y) for y in range(h) for x in range(w) if [x, y] not in obstacles]
    n_r = int(rng.integers(1, min(5, len(free) // 4) + 1))
    starts = rng.choice(len(free), size=n_r, replace=False)
    tools = ["welder", "gripper", "drill"]
    robots = [{"name": f"r{k}", "start": list(free[int(s)]),
               "capabilities": {"tools": [t for t in tools if rng.random() < 0.5] or ["drill"],
                                "payload_kg": int(rng.integers(100, 600))}}
              for k, s in enumerate(starts)]
    tasks = []
    for j in range(int(rng.integers(0, 8))):
        deps = [f"t{d}" for d in range(j) if rng.random() < 0.3]
        tasks.append({"name": f"t{j}", "location": list(free[int(rng.integers(len(free)))]),
                      "duration": int(rng.integers(0, 4)), "priority": int(rng.integers(0, 3)), "depends_on": deps,
                      "requirements": {"tools": {"any_of": [tools[int(rng.integers(3))]]},
                                       "payload_kg": {"min": int(rng.integers(50, 500))}}})
    return {"site": {"name": f"random-{seed}", "width": w, "height": h, "obstacles": obstacles},
            "robots": robots, "tasks": tasks}


@settings(max_examples=80, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(seed=st.integers(0, 2**31 - 1), planner=st.sampled_from(["cbs", "ecbs"]),
       schedule=st.sampled_from(["continuous", "rounds"]), coordination=st.sampled_from(["joint", "prioritized"]))
def test_random_small_scenarios_give_valid_plans(seed, planner, schedule, coordination):
    sc = load_scenario(random_scenario(seed))
    opts = PlanOptions(planner=planner, time_limit_s=20, seed=seed % 7, schedule=schedule, coordination=coordination)
    doc = run_plan(sc, opts).to_json()
    check_plan(doc, sc)
    assigned = {t for ts in doc["assignment"].values() for t in ts}
    left = {u["task"] for u in doc["unassigned_tasks"]}
    assert assigned | left == {t.name for t in sc.tasks} and not assigned & left


@settings(max_examples=12, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), schedule=st.sampled_from(["continuous", "rounds"]))
def test_plans_are_deterministic_per_seed(seed, schedule):
    sc = load_scenario(random_scenario(seed))
    opts = PlanOptions(seed=seed % 5, time_limit_s=20, schedule=schedule)
    first = strip_timing(run_plan(sc, opts).to_json())
    again = strip_timing(run_plan(load_scenario(random_scenario(seed)), opts).to_json())
    assert first == again
