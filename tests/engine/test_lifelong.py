"""Lifelong paths: the reservation table, SIPP, and robots visiting goal sequences.

Every lifelong plan here is checked by the independent validator (continuity, obstacles,
vertex and swap conflicts) and by the schedule rules: a robot stands on its task's cell from
start to end, a task starts after its dependencies ended and after its robot arrived.
"""

from __future__ import annotations

import pytest

from app.engine.mapf.grid import Grid
from app.engine.mapf.lifelong import Visit, plan_lifelong
from app.engine.mapf.reservations import FOREVER, Reservations
from app.engine.mapf.sipp import COMPILED, SippStopped, sipp
from app.engine.mapf.validate import validate_paths
from tests.conftest import service_missing


def check(grid: Grid, starts, plan, visits) -> None:
    assert plan.ok, plan.failure
    lines = plan.timelines
    v = validate_paths(grid, starts, [line[-1] for line in lines], lines)
    assert v.ok, v.problems
    done = {e.task: e for e in plan.executed}
    expected = {v.task for vs in visits.values() for v in vs}
    assert set(done) == expected
    deps = {v.task: v.depends_on for vs in visits.values() for v in vs}
    for e in plan.executed:
        line = lines[e.robot]
        for t in range(e.start, e.end + 1):
            assert (line[t] if t < len(line) else line[-1]) == e.cell, (e, t)
        assert e.start >= e.arrival and e.start >= e.release
        for d in deps[e.task]:
            assert done[d].end <= e.start
    for r, vs in visits.items():  # each robot does its visits in order
        mine = sorted((e for e in plan.executed if e.robot == r), key=lambda e: e.start)
        assert [e.task for e in mine] == [v.task for v in vs]


# --------------------------------------------------------------------------- reservations and SIPP


def test_reservations_keep_intervals_release_and_restore():
    table = Reservations()
    table.add_path(1, [0, 0, 1, 2], 0)  # cell 0 at 0..1, 1 at 2, 2 from 3 on for ever
    assert table.occupant(0, 1) == 1 and table.occupant(0, 2) is None and table.occupant(2, 99) == 1
    assert table.rests(2) == 1 and table.rests(0) is None
    with pytest.raises(ValueError, match="collides"):
        table.add_path(2, [1], 2, rest=False)
    dropped = table.release_from(1, 2)
    assert table.occupant(1, 2) is None and table.occupant(0, 1) == 1 and table.rests(2) is None
    table.add_path(1, [5], 2)
    table.restore(1, 2, dropped)
    assert table.occupant(1, 2) == 1 and table.rests(2) == 1 and table.occupant(5, 3) is None
    assert table.intervals(2) == ([3], [FOREVER], [1])


def test_sipp_waits_for_a_crossing_robot_and_refuses_a_swap(compiled):
    g = Grid(3, 3)
    table = Reservations()
    table.add_path(1, [3, 4, 5], 0)  # the middle row, left to right, then rests on the right
    assert sipp(g.neighbors, table, 1, 0, 7, g.distances_from(7), compiled=compiled) == [1, 1, 4, 7]
    corridor = Grid(5, 1)
    table = Reservations()
    table.add_path(1, [4, 3, 2, 1, 0], 0, rest=False)
    # a robot going the other way in a one-cell corridor can neither pass nor swap
    assert sipp(corridor.neighbors, table, 0, 0, 4, corridor.distances_from(4), compiled=compiled) is None
    table = Reservations()
    table.add_path(1, [3], 0)  # someone rests on the goal for ever
    assert sipp(corridor.neighbors, table, 0, 0, 3, corridor.distances_from(3)) is None


@pytest.fixture(params=[False, True], ids=["python", "compiled"])
def compiled(request) -> bool:
    """Both searches; the compiled one is built by the install where a C compiler is (CI fails without it)."""
    if request.param and not COMPILED:
        service_missing("the compiled search", "the install found no C compiler; the Python search runs instead")
    return bool(request.param)


def test_the_compiled_search_is_built():
    if not COMPILED:
        service_missing("the compiled search", "the install found no C compiler; the Python search runs instead")


def test_sipp_finds_the_earliest_arrival_around_a_robot_at_work(compiled):
    g = Grid(5, 1)
    table = Reservations()
    table.add_path(1, [2] * 6 + [3], 0, rest=False)  # works on the middle cell 0..5, steps right at 6
    table.add_path(1, [3, 4], 7)
    path = sipp(g.neighbors, table, 0, 0, 2, g.distances_from(2), compiled=compiled)
    assert path is not None and path[-1] == 2 and len(path) - 1 == 6  # enters as the other leaves
    with pytest.raises(SippStopped) as stop:
        sipp(g.neighbors, table, 0, 0, 2, g.distances_from(2), deadline=0.0, compiled=compiled)
    assert stop.value.reason == "time_limit"
    with pytest.raises(SippStopped) as stop:
        sipp(g.neighbors, table, 0, 0, 2, g.distances_from(2), cancel=lambda: True, compiled=compiled)
    assert stop.value.reason == "cancel"
    stats: dict[str, int] = {}
    sipp(g.neighbors, table, 0, 0, 2, [2, 1, 0, 1, 2], stats=stats, compiled=compiled)  # distances as a list
    assert stats["expanded"] >= 3


def _earliest_by_brute_force(grid: Grid, table: Reservations, start: int, t0: int, goal: int, horizon: int) -> int | None:
    """The earliest step the robot can be on ``goal`` with the goal free from then on, by a
    breadth-first search over (cell, step): wait or move, no vertex collision, no swap."""
    def free(c: int, t: int) -> bool:
        return table.occupant(c, t) is None

    def rests_from(t: int) -> bool:
        _, ends, _ = table.intervals(goal)
        return all(e < t for e in ends)

    layer = {start}
    for t in range(t0, horizon):
        if goal in layer and rests_from(t):
            return t
        nxt = set()
        for u in layer:
            for v in [u, *grid.neighbors[u]]:
                if not free(v, t + 1):
                    continue
                other = table.occupant(v, t)
                if v != u and other is not None and table.occupant(u, t + 1) == other:
                    continue  # a swap
                nxt.add(v)
        layer = nxt
    return None


@pytest.mark.parametrize("seed", range(300))
def test_sipp_arrives_as_early_as_a_search_over_every_cell_and_step(seed, compiled):
    """SIPP (with its bound: no arrival before the goal's last safe interval opens) against a
    breadth-first search of the time-expanded grid, on random grids crossed by random robots,
    some of which work on the goal for a while: the same earliest arrival, and a path that
    collides with no one; the compiled search returns the very path of the Python one."""
    import random

    rng = random.Random(seed)
    w, h = rng.randint(3, 7), rng.randint(3, 7)
    obstacles = [(x, y) for x in range(w) for y in range(h) if rng.random() < 0.15]
    grid = Grid(w, h, obstacles)
    blocked = set(obstacles)
    cells = [grid.cell_id((x, y)) for x in range(w) for y in range(h) if (x, y) not in blocked]
    table = Reservations()
    for agent in range(1, rng.randint(4, 16)):
        c, line = rng.choice(cells), []
        line.append(c)
        for _ in range(rng.randint(1, 25)):
            if rng.random() < 0.3 or not grid.neighbors[c]:
                line.append(c)  # works there a step
            else:
                c = rng.choice(grid.neighbors[c])
                line.append(c)
        t0 = rng.randint(0, 5)
        trial = Reservations()
        for a, entries in table.of_agent.items():
            for cell, s, e in entries:
                trial._insert(a, cell, s, e)
        try:
            trial.add_path(agent, line, t0, rest=rng.random() < 0.3)
        except ValueError:
            continue  # would collide with an earlier robot: left out
        table = trial
    start, goal = rng.choice(cells), rng.choice(cells)
    if table.occupant(start, 0) is not None:
        start = next(c for c in cells if table.occupant(c, 0) is None)
    d = grid.distances_from(goal)
    path = sipp(grid.neighbors, table, start, 0, goal, d, compiled=compiled)
    assert path == sipp(grid.neighbors, table, start, 0, goal, d, compiled=False)
    expected = _earliest_by_brute_force(grid, table, start, 0, goal, 200)
    if expected is None:
        assert path is None
        return
    assert path is not None and path[0] == start and path[-1] == goal
    assert len(path) - 1 == expected
    for t in range(1, len(path)):
        assert path[t] == path[t - 1] or path[t] in grid.neighbors[path[t - 1]]
        assert table.occupant(path[t], t) is None
        other = table.occupant(path[t], t - 1)
        assert not (path[t] != path[t - 1] and other is not None and table.occupant(path[t - 1], t) == other)
    assert all(e < len(path) - 1 for e in table.intervals(goal)[1])


# --------------------------------------------------------------------------- lifelong plans


def V(task: str, cell: tuple[int, int], duration: int, deps: tuple[str, ...] = (), order: float = 0.0) -> Visit:
    return Visit(task, cell, duration, deps, order)


@pytest.mark.parametrize("mode", ["prioritized", "joint"])
def test_a_robot_waits_for_a_dependency_another_robot_does(mode, joint):
    g = Grid(6, 3)
    starts = [(0, 0), (5, 2)]
    visits = {0: [V("lift", (4, 1), 5, order=4)], 1: [V("fasten", (1, 1), 2, ("lift",), order=9)]}
    plan = plan_lifelong(g, ["a", "b"], starts, [0, 1], visits, mode=mode, joint=joint(g))
    check(g, starts, plan, visits)
    fasten = next(e for e in plan.executed if e.task == "fasten")
    lift = next(e for e in plan.executed if e.task == "lift")
    assert fasten.release == lift.end and fasten.start == max(fasten.arrival, lift.end)
    assert plan.makespan == fasten.end


@pytest.mark.parametrize("mode", ["prioritized", "joint"])
def test_two_robots_share_a_task_cell_one_after_the_other(mode, joint):
    g = Grid(5, 3)
    starts = [(0, 1), (4, 1)]
    visits = {0: [V("weld", (2, 1), 3, order=2)], 1: [V("inspect", (2, 1), 1, ("weld",), order=5)]}
    plan = plan_lifelong(g, ["a", "b"], starts, [0, 1], visits, mode=mode, joint=joint(g))
    check(g, starts, plan, visits)
    weld, insp = sorted(plan.executed, key=lambda e: e.start)
    assert insp.start >= weld.end + 1  # the welder must leave the cell first


def test_robots_swap_ends_of_a_corridor_through_a_side_pocket(joint):
    # The corridor y = 0 with one pocket cell (2, 1): two robots exchange their cells.
    g = Grid(5, 2, [(0, 1), (1, 1), (3, 1), (4, 1)])
    starts = [(0, 0), (4, 0)]
    visits = {0: [V("east", (4, 0), 1, order=4)], 1: [V("west", (0, 0), 1, order=4)]}
    for mode in ("prioritized", "joint"):
        plan = plan_lifelong(g, ["a", "b"], starts, [0, 1], visits, mode=mode, joint=joint(g))
        check(g, starts, plan, visits)


def test_a_done_robot_on_a_needed_cell_is_parked(joint):
    g = Grid(4, 3)
    starts = [(1, 1), (3, 2)]
    visits = {0: [], 1: [V("t", (1, 1), 2, order=3)]}  # a stands, with nothing to do, on b's task cell
    plan = plan_lifelong(g, ["a", "b"], starts, [0, 1], visits, mode="prioritized")
    check(g, starts, plan, visits)
    assert plan.stats["parked"] == 1 and plan.timelines[0][-1] != (1, 1)


def test_robots_waiting_for_dependencies_step_aside_for_a_robot_walled_in():
    # Column x = 1 holds three robots waiting at their tasks (released only at the end);
    # robot c, west of them, must cross to x = 3: the waiting robots step aside and come back.
    g = Grid(4, 3)
    starts = [(1, 0), (1, 1), (1, 2), (0, 1)]
    final = ("cross",)
    visits = {0: [V("w0", (1, 0), 1, final, 9)], 1: [V("w1", (1, 1), 1, final, 9)], 2: [V("w2", (1, 2), 1, final, 9)],
              3: [V("cross", (3, 1), 1, order=1)]}
    plan = plan_lifelong(g, list("abcd"), starts, [0, 1, 2, 3], visits, mode="prioritized")
    check(g, starts, plan, visits)
    assert plan.stats["parked"] >= 1


def test_a_plan_that_cannot_go_on_fails_with_the_robot_and_the_cell():
    # A dead-end corridor: b, done, rests at its end; a must reach that cell: b cannot leave.
    g = Grid(3, 1)
    starts = [(0, 0), (2, 0)]
    visits = {0: [V("end", (2, 0), 1, order=2)], 1: []}
    plan = plan_lifelong(g, ["a", "b"], starts, [0, 1], visits, mode="prioritized")
    assert not plan.ok and plan.failure.kind in ("stuck", "infeasible")
    assert plan.failure.robot in ("a", "b") and plan.failure.message


def test_the_time_limit_and_cancel_stop_a_plan_with_a_reason():
    g = Grid(30, 30)
    starts = [(0, 0), (29, 29)]
    visits = {0: [V(f"t{k}", (k % 30, (k * 7) % 30), 1, order=k) for k in range(1, 40)], 1: []}
    ticks = iter(range(10**6))
    plan = plan_lifelong(g, ["a", "b"], starts, [0, 1], visits, mode="prioritized", time_limit_s=5,
                         clock=lambda: next(ticks))
    assert not plan.ok and plan.failure.kind == "timeout" and "time limit" in plan.failure.message
    plan = plan_lifelong(g, ["a", "b"], starts, [0, 1], visits, mode="prioritized", cancel=lambda: True)
    assert not plan.ok and plan.failure.kind == "cancelled"


def test_modes_are_validated():
    g = Grid(2, 2)
    with pytest.raises(ValueError, match="mode"):
        plan_lifelong(g, ["a"], [(0, 0)], [0], {0: []}, mode="fastest")
    with pytest.raises(ValueError, match="joint planner"):
        plan_lifelong(g, ["a"], [(0, 0)], [0], {0: []}, mode="joint")


@pytest.fixture
def joint():
    from app.engine.schedule.continuous import joint_planner

    return lambda grid: joint_planner(grid, planner="cbs", w=1.2, fallback=True)


def test_a_plan_short_of_time_stops_shortening_detours_and_says_so():
    # Six robots wait on column x = 4 for tasks released only after three robots cross it, each
    # after a first task near the west edge: with time the waiting robots step aside for them
    # (a detour of 12 steps saved), short of time the crossers go round by the south row.
    g = Grid(9, 7)
    final = ("cross0", "cross1", "cross2")
    starts = [(4, y) for y in range(6)] + [(0, 0), (0, 2), (0, 4)]
    visits = {y: [V(f"w{y}", (4, y), 1, final, 9)] for y in range(6)}
    for k in range(3):
        visits[6 + k] = [V(f"pre{k}", (1, 2 * k), 3, order=k), V(f"cross{k}", (8, 2 * k), 1, order=5 + k)]

    def run(limit: float):
        ticks = iter(range(10**7))  # a clock that advances one unit per reading: a slow machine
        return plan_lifelong(g, [f"r{i}" for i in range(9)], starts, list(range(9)), visits, mode="prioritized",
                             time_limit_s=limit, clock=lambda: next(ticks))
    tight, ample = run(50), run(10**6)
    check(g, starts, tight, visits)
    check(g, starts, ample, visits)
    assert "degraded" not in ample.stats and ample.stats["detours"] >= 1
    assert "detours were no longer shortened from step 0" in tight.stats["degraded"]
    assert "would not fit in the" in tight.stats["degraded"]
    assert tight.stats["detours"] == 0 and tight.makespan > ample.makespan  # what the pace gave up
    (first, to), *_ = tight.stats["degraded_steps"]
    assert first == 0 and (to is None or to > first)
