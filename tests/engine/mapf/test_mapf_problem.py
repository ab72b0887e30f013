"""One prepared problem, several searches: the environment and the root paths are built once."""

from __future__ import annotations

import pytest

from app.engine.mapf import prepare, solve, validate_paths
from app.engine.mapf import solver as solver_module
from app.engine.mapf.grid import Grid
from app.engine.mapf.instance import load_instance
from app.engine.schedule import rounds as schedule


@pytest.fixture
def counted_environments(monkeypatch):
    """Counts the environments (distance tables per goal) the solver builds."""
    built = []

    class Counting(solver_module.GridEnvironment):
        def __init__(self, *args, **kw):
            built.append(1)
            super().__init__(*args, **kw)

    monkeypatch.setattr(solver_module, "GridEnvironment", Counting)
    return built


def test_an_ecbs_attempt_starts_from_the_root_cbs_found(shared_data, counted_environments):
    inst = load_instance(shared_data / "mapf" / "libmrp-32x32-obst204/map_32by32_obst204_agents30_ex0.yaml")
    n = len(inst.starts)
    fresh = solve(inst.grid, inst.starts, inst.goals, algo="ecbs", w=1.2)
    assert fresh.stats["low_level_searches"] >= n
    counted_environments.clear()
    problem = prepare(inst.grid, inst.starts, inst.goals, names=inst.names)
    first = problem.solve(algo="cbs", node_limit=1)
    assert first.status == "timeout" and first.stats["low_level_searches"] >= n
    assert all(p is not None for p in problem.root.paths) and set(problem.root.weights) == {1.0}
    second = problem.solve(algo="ecbs", w=1.2)
    assert second.status == "bounded"
    assert second.stats["root_lower_bound"] == first.stats["root_sum_of_costs"]
    # the root was not planned again, only the children (fewer searches than agents)
    assert second.stats["low_level_searches"] <= 2 * (second.stats["high_level_generated"] - 1) < n
    assert validate_paths(inst.grid, inst.starts, inst.goals, second.paths).ok
    assert second.sum_of_costs <= 1.2 * second.lower_bound
    third = problem.solve(algo="cbs")
    assert third.status == "optimal" and validate_paths(inst.grid, inst.starts, inst.goals, third.paths).ok
    assert counted_environments == [1]


def test_a_focal_root_is_reused_only_within_its_weight():
    grid = Grid(8, 8)
    starts, goals = [(0, 0), (7, 0), (0, 7)], [(7, 7), (0, 7), (7, 0)]
    problem = prepare(grid, starts, goals)
    problem.solve(algo="ecbs", w=2.0)
    assert set(problem.root.weights) == {2.0}
    again = problem.solve(algo="ecbs", w=3.0)  # looser: reuses
    assert again.stats["low_level_searches"] < 3
    tight = problem.solve(algo="ecbs", w=1.5)  # tighter: plans its own root
    assert tight.stats["low_level_searches"] >= 3
    optimal = problem.solve(algo="cbs")
    assert optimal.status == "optimal" and optimal.sum_of_costs == solve(grid, starts, goals).sum_of_costs


def test_the_path_stage_prepares_each_round_once_across_its_fallbacks(counted_environments):
    # a swap in a corridor without room: no planner solves it, every rung is tried
    grid = Grid(6, 1)
    jobs = [[schedule.Job(0, "a", (5, 0), 1), schedule.Job(1, "b", (0, 0), 1)]]
    plan = schedule.plan_paths(grid, ["r0", "r1"], [(0, 0), (5, 0)], [0, 1], jobs, time_limit_s=1.0)
    assert not plan.ok and plan.failure.kind == "timeout"
    attempts = plan.rounds[0].attempts
    assert len(attempts) >= 2 and attempts[0].result.algo == "cbs" and attempts[1].result.algo == "ecbs"
    assert counted_environments == [1]
