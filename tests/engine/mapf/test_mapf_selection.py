"""Conflict selection rules: which conflict each picks, and CBS stays optimal under every rule."""

from __future__ import annotations

import pytest

from app.engine.mapf import MapfInputError, solve
from app.engine.mapf.conflicts import CORRIDOR_CONFLICT, TARGET_CONFLICT, VERTEX_CONFLICT, Conflict
from app.engine.mapf.selection import RULES, rule, selection_key
from app.engine.mapf.tree import CARDINAL, NON_CARDINAL, SEMI_CARDINAL

CONFLICTS = [
    (Conflict(VERTEX_CONFLICT, 0, 1, 5, -1, 2), CARDINAL),
    (Conflict(TARGET_CONFLICT, 2, 3, 7, -1, 9), NON_CARDINAL),
    (Conflict(CORRIDOR_CONFLICT, 4, 5, 8, 9, 1, t1=3, t2=4), SEMI_CARDINAL),
]


def picked(name):
    return min(CONFLICTS, key=lambda cp: selection_key(cp[0], cp[1], name))[0].kind


def test_each_rule_picks_by_its_order():
    assert picked("target-first") == TARGET_CONFLICT
    assert picked("priority-first") == VERTEX_CONFLICT  # the cardinal one
    assert picked("earliest") == CORRIDOR_CONFLICT  # t = 1


def test_a_rule_name_is_registered_once():
    with pytest.raises(ValueError):
        rule("earliest")(lambda c, p: (0,))


@pytest.mark.parametrize("name", sorted(RULES))
@pytest.mark.parametrize("seed", range(6))
def test_cbs_stays_optimal_under_every_rule(tiny, name, seed):
    grid, starts, goals = tiny.random(seed + 40, width=4, height=3, agents=3, obstacles=2)
    best = tiny.optimum(grid, starts, goals)
    if best is None:
        return
    result = solve(grid, starts, goals, options={"selection": name}, time_limit_s=30)
    assert result.status == "optimal" and result.sum_of_costs == best
    assert result.stats["options"]["selection"] == name


def test_an_unknown_rule_names_the_option():
    with pytest.raises(MapfInputError, match="options.selection: must be one of"):
        solve(tiny_grid(), [(0, 0)], [(1, 0)], options={"selection": "random"})


def tiny_grid():
    from app.engine.mapf.grid import Grid

    return Grid(2, 1)
