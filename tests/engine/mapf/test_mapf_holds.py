"""Holds: an agent stays on its start for t = 0..holds[i] (a robot still at work), the others make way."""

from __future__ import annotations

import pytest

from app.engine.mapf import MapfInputError, prepare, solve, validate_paths
from app.engine.mapf.constraints import VERTEX, Constraint, build_table
from app.engine.mapf.environment import GridEnvironment
from app.engine.mapf.grid import Grid
from app.engine.mapf.lowlevel import space_time_search
from app.engine.mapf.mdd import build_mdd

from .test_mapf_solve import CONFIGS


def held(paths, starts, holds):
    """Whether every agent is on its start at every t ≤ its hold (a path ends on its goal for ever)."""
    for path, start, h in zip(paths, starts, holds):
        for t in range(h + 1):
            if tuple(path[min(t, len(path) - 1)]) != tuple(start):
                return False
    return True


def test_a_held_robot_in_a_corridor_makes_the_other_wait(tiny):
    # B must pass A's cell; A (held for 4 steps) can only step into the pocket after its hold
    grid = tiny.grid(["##.##", "....."])
    starts, goals = [(2, 1), (0, 1)], [(2, 0), (4, 1)]
    free = solve(grid, starts, goals)
    assert free.sum_of_costs == 1 + 4
    result = solve(grid, starts, goals, holds=[4, 0])
    assert result.status == "optimal"
    assert result.sum_of_costs == tiny.optimum(grid, starts, goals, holds=[4, 0]) == 5 + 7
    assert held(result.paths, starts, [4, 0])
    b = result.paths[1]
    assert (2, 1) not in b[:5], "B may not enter A's cell while A is held"
    assert validate_paths(grid, starts, goals, result.paths).ok
    # ECBS keeps the hold too
    bounded = solve(grid, starts, goals, holds=[4, 0], algo="ecbs", w=1.5)
    assert bounded.solved and held(bounded.paths, starts, [4, 0]) and bounded.sum_of_costs <= 1.5 * 12


def test_a_held_robot_on_its_goal_costs_nothing_and_others_go_round(tiny):
    grid = tiny.grid(["...", "...", "..."])
    starts, goals = [(1, 1), (0, 1)], [(1, 1), (2, 1)]
    result = solve(grid, starts, goals, holds=[6, 0])
    assert result.paths[0] == [(1, 1)] and result.sum_of_costs == 4  # B goes round the centre
    assert result.sum_of_costs == tiny.optimum(grid, starts, goals, holds=[6, 0])


@pytest.mark.parametrize("seed", range(14))
def test_holds_are_optimal_against_brute_force(tiny, seed):
    import numpy as np

    grid, starts, goals = tiny.random(seed + 300, width=4, height=3, agents=3, obstacles=2)
    rng = np.random.default_rng(seed)
    holds = [int(h) for h in rng.integers(0, 5, size=3)]
    best = tiny.optimum(grid, starts, goals, holds=holds, max_cost=45)
    for name in ("all on", "plain CBS", "disjoint splitting", "no MDD re-planning", "cg"):
        if best is None:  # no solution (an unsolvable instance runs to its limit): never claimed solved
            result = solve(grid, starts, goals, holds=holds, options=CONFIGS[name], node_limit=40)
            assert not result.solved, name
            continue
        result = solve(grid, starts, goals, holds=holds, options=CONFIGS[name], time_limit_s=30)
        assert result.status == "optimal", (name, result.message)
        assert result.sum_of_costs == best, name
        assert held(result.paths, starts, holds), name
        assert validate_paths(grid, starts, goals, result.paths).ok, name
    if best is not None:
        for w in (1.0, 1.3):
            result = solve(grid, starts, goals, holds=holds, algo="ecbs", w=w, time_limit_s=30)
            assert result.solved and held(result.paths, starts, holds)
            assert best <= result.sum_of_costs <= w * result.lower_bound + 1e-9 and result.lower_bound <= best


def test_joined_windows_with_holds_pass_the_validator(tiny):
    """Two windows joined in time: robots that reached a task in the first stay there for its
    duration (a hold) while the second window starts; the joined paths are one valid plan."""
    grid = tiny.grid(["......", ".#..#.", "......"])
    starts = [(0, 0), (5, 0), (0, 2), (5, 2)]
    goals1 = [(3, 0), (2, 2), (3, 2), (5, 1)]
    first = solve(grid, starts, goals1)
    assert first.status == "optimal"
    end = first.makespan
    # robot 0 works 6 steps at its task from its arrival; robot 2 works 3 steps
    durations = [6, 0, 3, 0]
    holds = [max(0, len(p) - 1 + d - end) for p, d in zip(first.paths, durations)]
    assert holds[0] > 0 and holds[2] > 0
    goals2 = [(0, 2), (3, 0), (5, 0), (0, 0)]
    second = solve(grid, goals1, goals2, holds=holds)
    assert second.status == "optimal" and held(second.paths, goals1, holds)
    joined = []
    for p1, p2 in zip(first.paths, second.paths):
        line = list(p1) + [p1[-1]] * (end + 1 - len(p1))
        joined.append(line + list(p2[1:]))
    report = validate_paths(grid, starts, goals2, joined)
    assert report.ok, report.problems
    for a, (p1, d) in enumerate(zip(first.paths, durations)):
        arrival = len(p1) - 1
        assert all(joined[a][t] == goals1[a] for t in range(arrival, arrival + d + 1)), "the work is not interrupted"


def test_a_constraint_on_a_held_agent_within_its_hold_has_no_path():
    grid = Grid(5, 3)
    env = GridEnvironment(grid, [(2, 1)], [(4, 1)], holds=[3])
    start, goal = env.starts[0], env.goals[0]
    table = env.table(0, ())
    assert table.must == {t: start for t in range(4)} and table.earliest_finish == 4
    out = space_time_search(env.succ, env.h[0], start, goal, table)
    assert out is not None and len(out[0]) - 1 == 3 + 2 and out[0][:4] == (start,) * 4
    blocked = env.table(0, [Constraint(VERTEX, 0, start, -1, 2)])
    assert space_time_search(env.succ, env.h[0], start, goal, blocked) is None
    assert space_time_search(env.succ, env.h[0], start, goal, blocked, None, 1.5) is None
    mdd = build_mdd(env.succ, env.h[0], start, goal, table, 5)
    assert [mdd.single_at(t) for t in range(4)] == [start] * 4
    # the same constraint after the hold only delays the agent
    later = build_table(grid.size, 0, goal, [Constraint(VERTEX, 0, start + 1, -1, 4)], hold=3, start=start)
    assert len(space_time_search(env.succ, env.h[0], start, goal, later)[0]) - 1 == 6


@pytest.mark.parametrize(("holds", "field"), [
    ([0, -1], "holds[1] (b): must be a whole number of time steps ≥ 0, not -1"),
    ([1.5, 0], "holds[0] (a): must be a whole number of time steps ≥ 0, not 1.5"),
    ([True, 0], "holds[0] (a): must be a whole number of time steps ≥ 0, not True"),
    (["2", 0], "holds[0] (a): must be a whole number of time steps ≥ 0, not '2'"),
    ([1], "holds: 1 holds for 2 agents (one each)"),
    (3, "holds: expected one whole number of time steps per agent, not int"),
])
def test_bad_holds_name_the_field(holds, field):
    grid = Grid(4, 1)
    with pytest.raises(MapfInputError) as info:
        solve(grid, [(0, 0), (3, 0)], [(1, 0), (2, 0)], names=["a", "b"], holds=holds)
    assert str(info.value) == field
    with pytest.raises(MapfInputError):
        prepare(grid, [(0, 0), (3, 0)], [(1, 0), (2, 0)], names=["a", "b"], holds=holds)
