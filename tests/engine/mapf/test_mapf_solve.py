"""solve(): the classic traps, limits, bad input, and optimality against brute force."""

from __future__ import annotations

import time

import numpy as np
import pytest

from app.engine.mapf import MapfInputError, solve, validate_paths
from app.engine.mapf.cbs import CbsOptions
from app.engine.mapf.formats import parse_schedule
from app.engine.mapf.grid import Grid

CONFIGS = {
    "all on": {},
    "plain CBS": {"prioritize": False, "bypass": False, "heuristic": "none", "target_reasoning": False,
                  "corridor_reasoning": False, "rectangle_reasoning": False, "conflict_avoidance": False,
                  "mdd_replan": False},
    "cg": {"heuristic": "cg"},
    "dg": {"heuristic": "dg"},
    "no target reasoning": {"target_reasoning": False},
    "no bypass, no prioritisation": {"bypass": False, "prioritize": False},
    "no corridor reasoning": {"corridor_reasoning": False},
    "no MDD re-planning": {"mdd_replan": False},
    "no rectangle reasoning": {"rectangle_reasoning": False},
    "disjoint splitting": {"disjoint_splitting": True},
    "disjoint splitting, plain": {"disjoint_splitting": True, "prioritize": False, "bypass": False, "heuristic": "none",
                                  "target_reasoning": False, "corridor_reasoning": False,
                                  "rectangle_reasoning": False, "mdd_replan": False},
    "disjoint splitting, cg, no MDD re-planning": {"disjoint_splitting": True, "heuristic": "cg", "mdd_replan": False},
}


def check(grid, starts, goals, result):
    assert result.paths is not None, result.message
    report = validate_paths(grid, starts, goals, result.paths)
    assert report.ok, report.problems
    assert report.sum_of_costs == result.sum_of_costs
    assert report.makespan == result.makespan
    for path, goal in zip(result.paths, goals):
        assert len(path) == 1 or path[-2] != tuple(goal), "a path ends with a wait on the goal (cost counted twice)"
    return report


# --------------------------------------------------------------------------- traps


def test_swap_in_a_corridor_uses_the_side_pocket(tiny):
    grid = tiny.grid(["#####.####", ".........."])
    starts, goals = [(0, 1), (9, 1)], [(9, 1), (0, 1)]
    best = tiny.optimum(grid, starts, goals)
    for name, opts in CONFIGS.items():
        result = solve(grid, starts, goals, options=opts, time_limit_s=30)
        assert result.status == "optimal", name
        assert result.sum_of_costs == best, name
        report = check(grid, starts, goals, result)
        assert any((5, 0) in path for path in result.paths), "someone must step into the pocket"
        assert report.ok


def test_swap_in_a_corridor_without_room_is_not_claimed_solved():
    grid = Grid(6, 1)
    result = solve(grid, [(0, 0), (5, 0)], [(5, 0), (0, 0)], node_limit=30)
    assert result.status == "timeout"
    assert result.stopped_by == "node_limit"
    assert result.paths is None
    assert result.lower_bound >= 10  # both need 5 moves alone


def test_an_agent_leaves_its_goal_to_let_another_pass(tiny):
    # agent 0 sits on its goal in a corridor; agent 1 must get past it
    grid = tiny.grid([".....", "##.##"])
    starts, goals = [(1, 0), (0, 0)], [(1, 0), (4, 0)]
    best = tiny.optimum(grid, starts, goals)
    for name, opts in CONFIGS.items():
        result = solve(grid, starts, goals, options=opts, time_limit_s=30)
        assert result.sum_of_costs == best, name
        check(grid, starts, goals, result)
        assert len(result.paths[0]) > 1, "the sitting agent had to move and come back"
        assert result.paths[0][-1] == (1, 0)


def test_a_robot_without_a_task_steps_aside_and_comes_back(tiny):
    # round semantics: robot 0 has no task (goal = start) and blocks the only way
    grid = tiny.grid(["#.#", "...", "#.#"])
    starts, goals = [(1, 1), (1, 0)], [(1, 1), (1, 2)]
    result = solve(grid, starts, goals, time_limit_s=30)
    assert result.status == "optimal"
    assert result.sum_of_costs == tiny.optimum(grid, starts, goals)
    check(grid, starts, goals, result)
    assert result.paths[0][0] == result.paths[0][-1] == (1, 1)


def test_no_early_finish_before_a_later_pass_over_the_goal(tiny):
    # agent 0 reaches its goal (1, 0) fast; agent 1 must cross (1, 0) later; agent 0
    # must not be "done" at (1, 0) while agent 1 passes
    grid = tiny.grid(["......", "#.####"])
    starts, goals = [(2, 0), (5, 0)], [(1, 0), (0, 0)]
    best = tiny.optimum(grid, starts, goals)
    for name, opts in CONFIGS.items():
        result = solve(grid, starts, goals, options=opts, time_limit_s=30)
        assert result.sum_of_costs == best, name
        check(grid, starts, goals, result)


def test_head_on_in_a_corridor_is_split_once_as_a_corridor_conflict(tiny):
    # a ring: the top row is a corridor; one agent must go round the bottom
    grid = tiny.grid(["........", ".######.", "........"])
    starts, goals = [(1, 0), (6, 0)], [(6, 0), (1, 0)]
    best = tiny.optimum(grid, starts, goals)
    result = solve(grid, starts, goals, time_limit_s=30)
    assert result.sum_of_costs == best == 18
    assert result.stats["conflicts_split"]["corridor"] >= 1
    check(grid, starts, goals, result)
    plain = solve(grid, starts, goals, options={"corridor_reasoning": False}, time_limit_s=30)
    assert plain.sum_of_costs == best and plain.stats["conflicts_split"]["corridor"] == 0


@pytest.mark.parametrize("seed", [5014, 5022, 5035, 5037, 5039])
def test_corridor_reasoning_stays_optimal_on_narrow_grids(seed, tiny):
    grid, starts, goals = tiny.random(seed, width=6, height=3, agents=3, obstacles=5)
    best = tiny.optimum(grid, starts, goals, max_cost=80)
    result = solve(grid, starts, goals, time_limit_s=30)
    assert result.stats["conflicts_split"]["corridor"] >= 1
    assert result.status == "optimal" and result.sum_of_costs == best
    check(grid, starts, goals, result)


def crossing_instance(seed: int):
    """Agents from the top-left quarter to the bottom-right quarter (2 agents on 7×7, 3 on 5×5)."""
    rng = np.random.default_rng(seed)
    agents, width = (3, 5) if seed % 2 else (2, 7)
    grid = Grid(width, width, [tuple(c) for c in rng.integers(0, width, size=(seed % 3, 2)).tolist()])
    cells = [(x, y) for x in range(width) for y in range(width) if not grid.blocked[y * width + x]]
    half = width // 2
    top_left = [c for c in cells if c[0] <= half and c[1] <= half]
    bottom_right = [c for c in cells if c[0] >= half and c[1] >= half]
    starts = [top_left[i] for i in rng.permutation(len(top_left))[:agents]]
    goals = [bottom_right[i] for i in rng.permutation(len(bottom_right))[:agents]]
    return grid, starts, goals


@pytest.mark.parametrize("seed", [10, 17, 39, 179])
def test_rectangle_reasoning_stays_optimal_when_agents_cross(seed, tiny):
    grid, starts, goals = crossing_instance(seed)
    best = tiny.optimum(grid, starts, goals)
    result = solve(grid, starts, goals, time_limit_s=30)
    assert result.stats["conflicts_split"]["rectangle"] >= 1
    assert result.status == "optimal" and result.sum_of_costs == best
    check(grid, starts, goals, result)


def test_rectangle_reasoning_resolves_open_crossings_in_few_nodes():
    from app.bench.mapf import random_instance

    grid = Grid(32, 32)
    inst = random_instance(grid, 40, seed=0)
    fast = solve(grid, inst.starts, inst.goals, time_limit_s=60)
    slow = solve(grid, inst.starts, inst.goals, time_limit_s=60, options={"rectangle_reasoning": False})
    assert fast.status == slow.status == "optimal" and fast.sum_of_costs == slow.sum_of_costs
    assert fast.stats["conflicts_split"]["rectangle"] >= 1
    check(grid, inst.starts, inst.goals, fast)
    assert 5 * fast.stats["high_level_expanded"] < slow.stats["high_level_expanded"]  # 3 against 83 when measured


def test_two_agents_with_the_same_goal_is_a_clear_error():
    grid = Grid(5, 5)
    with pytest.raises(MapfInputError, match=r"goals\[1\].*same goal"):
        solve(grid, [(0, 0), (4, 4)], [(2, 2), (2, 2)], time_limit_s=1)


def test_unreachable_goal_is_reported_with_agent_and_cell():
    # a wall at x = 2 splits the grid
    grid = Grid(5, 3, [(2, y) for y in range(3)])
    result = solve(grid, [(0, 0), (0, 2)], [(1, 1), (4, 1)], names=["A", "B"], time_limit_s=60)
    assert result.status == "infeasible"
    assert result.stopped_by is None and "nodes_expanded" not in result.stats  # found before any search, no limit hit
    assert result.agent == 1 and result.cell == (4, 1)
    assert "agent 1 (B)" in result.message and "[4, 1]" in result.message and "separate regions" in result.message
    assert result.to_json()["agent"] == "B"


def test_boxed_in_robot_is_reported():
    grid = Grid(3, 3, [(1, 0), (0, 1), (2, 1), (1, 2)])
    result = solve(grid, [(1, 1), (0, 0)], [(2, 2), (0, 0)])
    assert result.status == "infeasible"
    assert result.agent == 0 and result.cell == (1, 1)
    assert "boxed in" in result.message


def test_boxed_in_robot_without_a_task_is_fine():
    grid = Grid(5, 3, [(1, 0), (0, 1), (2, 1), (1, 2)])
    result = solve(grid, [(1, 1), (3, 0)], [(1, 1), (4, 2)])
    assert result.status == "optimal" and result.sum_of_costs == 3


def test_no_agents():
    result = solve(Grid(2, 2), [], [])
    assert result.status == "optimal" and result.sum_of_costs == 0 and result.paths == []


# --------------------------------------------------------------------------- limits and callbacks


def test_time_limit_stops_with_a_lower_bound():
    grid = Grid(8, 1)
    t0 = time.perf_counter()
    result = solve(grid, [(0, 0), (7, 0)], [(7, 0), (0, 0)], time_limit_s=0.3)
    assert time.perf_counter() - t0 < 20  # generous: only guards against a hang
    assert result.status == "timeout" and result.stopped_by == "time_limit"
    assert result.lower_bound >= 14
    assert "time limit" in result.message


def test_cancel_is_polled_and_progress_is_reported():
    grid = Grid(8, 1)
    calls = {"cancel": 0}
    reports: list[dict] = []

    def cancel() -> bool:
        calls["cancel"] += 1
        return len(reports) >= 2

    result = solve(grid, [(0, 0), (7, 0)], [(7, 0), (0, 0)], time_limit_s=60, cancel=cancel, progress=reports.append)
    assert result.status == "timeout" and result.stopped_by == "cancel"
    assert calls["cancel"] > 0
    assert len(reports) >= 2
    assert {"nodes_expanded", "nodes_generated", "lower_bound", "elapsed_s", "open"} <= set(reports[0])
    assert reports[-1]["nodes_expanded"] >= reports[0]["nodes_expanded"]


@pytest.mark.parametrize("algo", ["cbs", "ecbs"])
def test_deterministic(algo, tiny):
    grid, starts, goals = tiny.random(7, width=6, height=6, agents=6, obstacles=6)
    a = solve(grid, starts, goals, algo=algo, time_limit_s=30)
    b = solve(grid, starts, goals, algo=algo, time_limit_s=30)
    assert a.paths == b.paths and a.sum_of_costs == b.sum_of_costs


# --------------------------------------------------------------------------- bad input


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"algo": "astar"}, "algo"),
        ({"algo": "ecbs", "w": 0.9}, "w:"),
        ({"w": float("nan")}, "w:"),
        ({"time_limit_s": 0}, "time_limit_s"),
        ({"time_limit_s": -1.0}, "time_limit_s"),
        ({"node_limit": 0}, "node_limit"),
        ({"node_limit": 2.5}, "node_limit"),
        ({"options": {"heuristic": "best"}}, "options.heuristic"),
        ({"options": {"bypas": True}}, "options.bypas"),
        ({"options": {"bypass": "yes"}}, "options.bypass"),
        ({"options": {"pair_node_limit": 0}}, "options.pair_node_limit"),
        ({"options": {"corridor_reasoning": 1}}, "options.corridor_reasoning"),
        ({"options": {"mdd_replan": None}}, "options.mdd_replan"),
        ({"options": {"rectangle_reasoning": "on"}}, "options.rectangle_reasoning"),
        ({"options": ["bypass"]}, "options"),
        ({"algo": "ecbs", "options": {"heuristic": "cg"}}, "options.heuristic.*cbs only"),
        ({"algo": "ecbs", "options": CbsOptions()}, "options"),
        ({"cancel": True}, "cancel"),
        ({"progress": "print"}, "progress"),
        ({"names": ["a", "a"]}, "names"),
        ({"names": ["a"]}, "names"),
    ],
)
def test_bad_arguments_name_the_field(kwargs, match):
    grid = Grid(4, 4)
    with pytest.raises(MapfInputError, match=match):
        solve(grid, [(0, 0), (3, 3)], [(3, 3), (0, 0)], **kwargs)


@pytest.mark.parametrize(
    "starts, goals, match",
    [
        ([(0, 0), (0, 0)], [(1, 1), (2, 2)], r"starts\[1\].*share a start"),
        ([(0, 0), (9, 0)], [(1, 1), (2, 2)], r"starts\[1\].*outside"),
        ([(0, 0), (1, 0)], [(1, 1), (3, 3)], r"starts\[1\].*obstacle"),
        ([(0, 0), (2, 0)], [(1, 1)], r"goals: 1 goals for 2 starts"),
        ([(0, 0), (2, 0)], [(1, 1), (-1, 2)], r"goals\[1\].*outside"),
        ([(0, 0), (2, 0)], [(1, 1), ("a", 2)], r"goals\[1\].*two whole numbers"),
        ([(0, 0), (2, 0)], [(1, 1), (1.5, 2)], r"goals\[1\].*two whole numbers"),
    ],
)
def test_bad_cells_name_the_agent(starts, goals, match):
    grid = Grid(4, 4, [(1, 0)])
    with pytest.raises(MapfInputError, match=match):
        solve(grid, starts, goals)


# --------------------------------------------------------------------------- optimality


@pytest.mark.parametrize("seed", range(20))
def test_cbs_is_optimal_on_tiny_instances(seed, tiny):
    grid, starts, goals = tiny.random(seed, width=4, height=4, agents=3, obstacles=3)
    best = tiny.optimum(grid, starts, goals)
    assert best is not None
    for name, opts in CONFIGS.items():
        result = solve(grid, starts, goals, options=opts, time_limit_s=60)
        assert result.status == "optimal", (name, result.message)
        assert result.sum_of_costs == best, name
        check(grid, starts, goals, result)
    bounded = solve(grid, starts, goals, algo="ecbs", w=1.5, time_limit_s=60)
    assert bounded.status == "bounded"
    check(grid, starts, goals, bounded)
    assert best <= bounded.sum_of_costs <= 1.5 * best + 1e-9
    assert bounded.lower_bound <= best and bounded.bound <= 1.5 + 1e-9


@pytest.mark.parametrize("seed", range(100, 112))
def test_ecbs_bounds_hold_for_every_weight(seed, tiny):
    grid, starts, goals = tiny.random(seed, width=4, height=4, agents=3, obstacles=2)
    best = tiny.optimum(grid, starts, goals)
    for w in (1.0, 1.2, 2.0):
        result = solve(grid, starts, goals, algo="ecbs", w=w, time_limit_s=60)
        assert result.status == "bounded"
        check(grid, starts, goals, result)
        # the reported lower bound is a true lower bound, and the cost is within w of it
        assert result.lower_bound <= best <= result.sum_of_costs <= w * result.lower_bound + 1e-9


def test_result_json_and_schedule_agree(tiny):
    grid = tiny.grid(["#####.####", ".........."])
    starts, goals = [(0, 1), (9, 1)], [(9, 1), (0, 1)]
    result = solve(grid, starts, goals, names=["left", "right"])
    data = result.to_json()
    assert data["status"] == "optimal" and data["sum_of_costs"] == result.sum_of_costs
    assert set(data["paths"]) == {"left", "right"} and data["paths"]["left"][0] == [0, 1]
    assert data["stats"]["high_level_expanded"] >= 1
    schedule = result.to_schedule()
    assert schedule["statistics"]["cost"] == result.sum_of_costs
    assert schedule["statistics"]["makespan"] == result.makespan
    steps = parse_schedule(schedule)
    assert validate_paths(grid, starts, goals, [steps["left"], steps["right"]]).ok
    assert "sum_of_costs" in result.dumps("yaml")
    with pytest.raises(ValueError, match="format"):
        result.dumps("xml")
    timeout = solve(Grid(6, 1), [(0, 0), (5, 0)], [(5, 0), (0, 0)], node_limit=3)
    with pytest.raises(ValueError, match="no schedule"):
        timeout.to_schedule()


DISJOINT_CONFIGS = {name: opts for name, opts in CONFIGS.items() if opts.get("disjoint_splitting")}


def test_disjoint_splitting_is_optimal_where_it_splits(tiny):
    # narrow tiny instances so that positive constraints are actually made and re-planned
    # around; every result against brute force
    splits = 0
    for seed in range(30):
        grid, starts, goals = tiny.random(1000 + seed, width=5, height=3, agents=3, obstacles=2)
        best = tiny.optimum(grid, starts, goals)
        for name, opts in DISJOINT_CONFIGS.items():
            result = solve(grid, starts, goals, options=opts, time_limit_s=60)
            assert result.status == "optimal", (seed, name, result.message)
            assert result.sum_of_costs == best, (seed, name)
            check(grid, starts, goals, result)
            splits += result.stats["disjoint_splits"]
    assert splits >= 10, "the instances should exercise disjoint splits"
