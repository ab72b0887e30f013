"""Low level: space-time A*, focal search and MDDs against a plain dynamic program.

The reference (:func:`reachable`) reads the raw constraint tuples, not the
constraint table, and expands every (cell, time) by brute force.
"""

from __future__ import annotations

import numpy as np
import pytest

from app.engine.mapf.constraints import EDGE, LENGTH_GT, LENGTH_LE, VERTEX, build_table
from app.engine.mapf.environment import GridEnvironment
from app.engine.mapf.grid import Grid
from app.engine.mapf.heuristics import vertex_cover, weighted_vertex_cover
from app.engine.mapf.lowlevel import Budget, SearchStopped, space_time_astar
from app.engine.mapf.mdd import build_mdd, dependent


def allowed(constraints, agent, v, t, prev=None):
    for kind, a, c, c2, tc in constraints:
        if kind == VERTEX and a == agent and c == v and tc == t:
            return False
        if kind == EDGE and a == agent and prev is not None and c == prev and c2 == v and tc == t:
            return False
        if kind == LENGTH_LE and a != agent and c == v and t >= tc:
            return False
    return True


def finish_ok(constraints, agent, goal, T, horizon):
    for kind, a, _c, _, tc in constraints:
        if a == agent and kind == LENGTH_LE and T > tc:
            return False
        if a == agent and kind == LENGTH_GT and T <= tc:
            return False
    return all(allowed(constraints, agent, goal, t) for t in range(T + 1, horizon + 2))


def reachable(grid, start, goal, constraints, agent, horizon):
    """``levels[t]``: cells reachable at ``t`` under the constraints; and the optimal cost (or None)."""
    succ = [tuple(nb) + (v,) for v, nb in enumerate(grid.neighbors)]
    levels = [{start} if allowed(constraints, agent, start, 0) else set()]
    for t in range(1, horizon + 1):
        levels.append({u for v in levels[-1] for u in succ[v] if allowed(constraints, agent, u, t, v)})
    best = None
    for T in range(horizon + 1):
        if goal not in levels[T] or not finish_ok(constraints, agent, goal, T, horizon):
            continue
        if T == 0 or any(goal in succ[v] and v != goal and allowed(constraints, agent, goal, T, v) for v in levels[T - 1]):
            best = T
            break
    return levels, best


def random_problem(seed, size=6, blocked=6, constraints=8):
    rng = np.random.default_rng(seed)
    cells = [(x, y) for y in range(size) for x in range(size)]
    order = rng.permutation(len(cells))
    grid = Grid(size, size, [cells[i] for i in order[:blocked]])
    free = [grid.cell_id(cells[i]) for i in order[blocked:]]
    start, goal = int(free[0]), int(free[1])
    cons = []
    for _ in range(constraints):
        kind = int(rng.choice([VERTEX, VERTEX, VERTEX, EDGE, LENGTH_GT, LENGTH_LE]))
        t = int(rng.integers(1, 12))
        v = int(rng.choice(free))
        if kind == VERTEX:
            cons.append((VERTEX, 0, v if rng.random() < 0.7 else goal, -1, t))
        elif kind == EDGE:
            nb = grid.neighbors[v]
            if nb:
                cons.append((EDGE, 0, v, int(rng.choice(nb)), t))
        elif kind == LENGTH_GT:
            cons.append((LENGTH_GT, 0, goal, -1, t))
        else:  # another agent's goal closed from t on (never our own goal)
            if v != goal and v != start:
                cons.append((LENGTH_LE, 1, v, -1, t))
    return grid, start, goal, cons


@pytest.mark.parametrize("seed", range(60))
def test_astar_cost_matches_the_dynamic_program(seed):
    grid, start, goal, cons = random_problem(seed)
    env = GridEnvironment(grid, [grid.xy(start)], [grid.xy(goal)])
    table = build_table(grid.size, 0, goal, cons)
    _, best = reachable(grid, start, goal, cons, 0, horizon=60)
    out = space_time_astar(env.succ, env.h[0], start, goal, table)
    if best is None:
        assert out is None
        return
    assert out is not None
    path, _ = out
    assert len(path) - 1 == best
    assert path[0] == start and path[-1] == goal and (len(path) == 1 or path[-2] != goal)
    for t in range(1, len(path)):
        assert path[t] in env.succ[path[t - 1]]
        assert allowed(cons, 0, path[t], t, path[t - 1])
    assert finish_ok(cons, 0, goal, len(path) - 1, 60)
    # focal search: within w of optimal, and its lower bound is a true lower bound
    for w in (1.0, 1.5):
        fpath, _, lb = env.search(0, table, None, w)
        assert lb <= best <= len(fpath) - 1 <= w * lb + 1e-9


@pytest.mark.parametrize("seed", range(30))
def test_mdd_levels_are_exactly_the_optimal_path_cells(seed):
    grid, start, goal, cons = random_problem(seed, constraints=5)
    env = GridEnvironment(grid, [grid.xy(start)], [grid.xy(goal)])
    table = build_table(grid.size, 0, goal, cons)
    levels, best = reachable(grid, start, goal, cons, 0, horizon=60)
    if best is None:
        return
    mdd = build_mdd(env.succ, env.h[0], start, goal, table, best)
    # brute force: cells on some valid path whose final arrival is exactly `best`
    succ = env.succ
    back = [set() for _ in range(best + 1)]
    back[best] = {goal}
    for t in range(best - 1, -1, -1):
        back[t] = {v for v in levels[t] if any(u in back[t + 1] and allowed(cons, 0, u, t + 1, v) for u in succ[v])}
        if t == best - 1:
            back[t].discard(goal)
    assert [set(level) for level in mdd.levels] == back
    for t in range(best + 3):
        expected = next(iter(back[min(t, best)])) if len(back[min(t, best)]) == 1 else -1
        assert mdd.single_at(t) == expected


def test_goal_constraint_after_arrival_delays_the_finish():
    grid = Grid(5, 1)
    env = GridEnvironment(grid, [(0, 0)], [(4, 0)])
    table = build_table(grid.size, 0, 4, [(VERTEX, 0, 4, -1, 9)])
    path, _ = space_time_astar(env.succ, env.h[0], 0, 4, table)
    assert len(path) - 1 == 10  # not 4: the agent may not finish before t = 9 is over
    assert path[9] != 4


def test_length_above_t_forbids_finishing_by_waiting_on_the_goal():
    grid = Grid(3, 1)
    env = GridEnvironment(grid, [(0, 0)], [(1, 0)])
    table = build_table(grid.size, 0, 1, [(LENGTH_GT, 0, 1, -1, 4)])
    path, _ = space_time_astar(env.succ, env.h[0], 0, 1, table)
    assert len(path) - 1 == 5 and path[4] != 1  # must *enter* the goal at 5


def test_impossible_constraints_end_with_none_not_a_hang():
    grid = Grid(4, 1)
    env = GridEnvironment(grid, [(0, 0)], [(3, 0)])
    # the goal's only neighbour is closed for ever from t = 1 (another agent's goal)
    table = build_table(grid.size, 0, 3, [(LENGTH_LE, 1, 2, -1, 1)])
    assert space_time_astar(env.succ, env.h[0], 0, 3, table) is None
    assert env.search(0, table, None, 1.5) is None
    # length at most 2 but the goal is 3 away
    assert space_time_astar(env.succ, env.h[0], 0, 3, build_table(grid.size, 0, 3, [(LENGTH_LE, 0, 3, -1, 2)])) is None


def test_conflict_avoidance_picks_the_free_equal_cost_path():
    grid = Grid(3, 3)
    env = GridEnvironment(grid, [(0, 0), (1, 1)], [(2, 2), (1, 1)])
    # agent 1 sits on the centre; agent 0 has 6 shortest paths, 4 avoid the centre
    table = env.avoidance()
    table.sync([(0,), (grid.cell_id((1, 1)),)])
    with table.avoiding(0) as cat:
        path, conflicts = space_time_astar(env.succ, env.h[0], 0, 8, build_table(grid.size, 0, 8, []), cat)
    assert len(path) == 5 and conflicts == 0 and grid.cell_id((1, 1)) not in path


def test_budget_stops_a_search():
    grid = Grid(60, 60)
    env = GridEnvironment(grid, [(0, 0)], [(59, 59)])
    table = build_table(grid.size, 0, grid.size - 1, [(VERTEX, 0, grid.size - 1, -1, 3000)])
    with pytest.raises(SearchStopped) as info:
        space_time_astar(env.succ, env.h[0], 0, grid.size - 1, table, budget=Budget(cancel=lambda: True))
    assert info.value.reason == "cancel"


def test_dependency_of_two_mdds():
    grid = Grid(3, 1)
    env = GridEnvironment(grid, [(0, 0), (2, 0)], [(2, 0), (0, 0)])
    t0, t1 = build_table(grid.size, 0, 2, []), build_table(grid.size, 1, 0, [])
    m0, m1 = build_mdd(env.succ, env.h[0], 0, 2, t0, 2), build_mdd(env.succ, env.h[1], 2, 0, t1, 2)
    assert dependent(m0, m1, env.succ)  # head-on in a corridor: no conflict-free optimal pair
    open_grid = Grid(3, 3)
    env = GridEnvironment(open_grid, [(0, 0), (2, 0)], [(2, 2), (0, 2)])
    m0 = build_mdd(env.succ, env.h[0], env.starts[0], env.goals[0], build_table(9, 0, env.goals[0], []), 4)
    m1 = build_mdd(env.succ, env.h[1], env.starts[1], env.goals[1], build_table(9, 1, env.goals[1], []), 4)
    assert not dependent(m0, m1, env.succ)


@pytest.mark.parametrize("seed", range(40))
def test_vertex_covers_against_brute_force(seed):
    import itertools

    rng = np.random.default_rng(seed)
    n = int(rng.integers(2, 8))
    edges = {(a, b): int(rng.choice([1, 1, 2, 3])) for a in range(n) for b in range(a + 1, n) if rng.random() < 0.45}
    top = max(edges.values(), default=0)
    best = min(
        (sum(x) for x in itertools.product(range(top + 1), repeat=n) if all(x[a] + x[b] >= w for (a, b), w in edges.items())),
        default=0,
    )
    assert weighted_vertex_cover(edges) == best
    unit = min(
        (sum(x) for x in itertools.product((0, 1), repeat=n) if all(x[a] + x[b] >= 1 for a, b in edges)), default=0
    )
    assert vertex_cover(set(edges)) == unit


def _mdd_paths(mdd, succ, size):
    """Every path of an MDD (one cell per level), by depth-first search."""
    out = []

    def walk(path):
        t = len(path) - 1
        if t == mdd.cost:
            out.append(tuple(path))
            return
        v = path[-1]
        for u in succ[v]:
            if u in mdd.levels[t + 1] and not (u != v and ((t + 1) * size + v) * size + u in mdd.table.edge):
                walk(path + [u])

    walk([next(iter(mdd.levels[0]))])
    return out


def _conflict_free(p, q):
    depth = max(len(p), len(q))
    at = lambda path, t: path[min(t, len(path) - 1)]  # noqa: E731
    for t in range(depth):
        if at(p, t) == at(q, t):
            return False
        if t and at(p, t) == at(q, t - 1) and at(q, t) == at(p, t - 1):
            return False
    return True


@pytest.mark.parametrize("seed", range(40))
def test_dependency_of_two_mdds_against_every_pair_of_paths(seed):
    rng = np.random.default_rng(seed)
    grid = Grid(4, 4, [(int(x), int(y)) for x, y in rng.integers(0, 4, size=(2, 2))])
    free = [v for v in range(grid.size) if not grid.blocked[v]]
    s1, g1, s2, g2 = (int(v) for v in rng.choice(free, size=4, replace=False))
    env = GridEnvironment(grid, [grid.xy(s1), grid.xy(s2)], [grid.xy(g1), grid.xy(g2)])
    if env.distance(0, s1) > 100 or env.distance(1, s2) > 100:
        return
    mdds = []
    for a, (s, g) in enumerate(((s1, g1), (s2, g2))):
        cons = [(VERTEX, a, int(rng.choice(free)), -1, int(rng.integers(1, 5)))] if rng.random() < 0.5 else []
        table = build_table(grid.size, a, g, cons)
        out = space_time_astar(env.succ, env.h[a], s, g, table)
        if out is None:
            return
        mdds.append(build_mdd(env.succ, env.h[a], s, g, table, len(out[0]) - 1))
    p1, p2 = (_mdd_paths(m, env.succ, grid.size) for m in mdds)
    expected = not any(_conflict_free(p, q) for p in p1 for q in p2)
    assert dependent(mdds[0], mdds[1], env.succ) == expected


def test_a_merge_too_wide_counts_as_independent(monkeypatch):
    import app.engine.mapf.mdd as mdd_module

    grid = Grid(3, 1)
    env = GridEnvironment(grid, [(0, 0), (2, 0)], [(2, 0), (0, 0)])
    t0, t1 = build_table(grid.size, 0, 2, []), build_table(grid.size, 1, 0, [])
    m0, m1 = build_mdd(env.succ, env.h[0], 0, 2, t0, 2), build_mdd(env.succ, env.h[1], 2, 0, t1, 2)
    assert dependent(m0, m1, env.succ)
    monkeypatch.setattr(mdd_module, "DEPENDENCY_PAIR_LIMIT", 0)
    assert not dependent(m0, m1, env.succ)  # an under-estimate: the heuristic stays admissible
