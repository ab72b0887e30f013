"""The continuous schedule's parts: the instance, its timing, the rules, the local search, the bound, the vote.

Hand-worked examples first (each number below is worked out in the comment next to it), then
properties on random scenarios: every generator gives a complete schedule of capable robots,
the lower bound is below every schedule's makespan, the local search never makes a schedule
worse nor drops it below the floor, and the epoch matcher reaches the rounds' optimal total.
"""

from __future__ import annotations

import time

import numpy as np
import pytest

from app.engine.assignment import AssignOptions, assign, participants
from app.engine.mapf.grid import Grid
from app.engine.pipeline import path_grid
from app.engine.profiles import load_scenario
from app.engine.schedule.candidates import FITS, REFERENCE, repair, schedule_candidates
from app.engine.schedule.decision import (
    ballots,
    decide,
    decision_json,
    explain,
    reasons,
)
from app.engine.schedule.dispatch import (
    GENERATORS,
    RULES,
    dispatcher_timing,
    epoch_matcher,
    list_schedule,
)
from app.engine.schedule.metrics import lower_bound, robot_figures
from app.engine.schedule.problem import ScheduleProblem
from app.engine.schedule.search import critical_chain, improve
from app.engine.schedule.timing import check, evaluate, total_suitability
from app.engine.suitability import compute_suitability
from tests.engine.test_pipeline import random_scenario


def problem_of(doc: dict) -> ScheduleProblem:
    sc = load_scenario(doc)
    grid = path_grid(sc)
    return ScheduleProblem.build(sc, participants(sc, compute_suitability(sc), grid), grid)


def corridor(tasks: list[dict], robots: list[dict] | None = None, width: int = 10) -> dict:
    """A 1-row site of ``width`` cells: distances are |x − x'|."""
    robots = robots or [{"name": "a", "start": [0, 0]}, {"name": "b", "start": [width - 1, 0]}]
    return {"site": {"name": "c", "width": width, "height": 1}, "robots": robots, "tasks": tasks}


def task(name: str, x: int, duration: int, deps: tuple[str, ...] = (), **kw) -> dict:
    return {"name": name, "location": [x, 0], "duration": duration, "depends_on": list(deps), **kw}


# --------------------------------------------------------------------------- the instance


def test_the_problem_has_exact_distances_and_a_topological_order():
    p = problem_of(corridor([task("t1", 5, 2), task("t2", 2, 1, ("t1",)), task("t3", 8, 3)]))
    assert p.start_dist.tolist() == [[5, 2, 8], [4, 7, 1]]
    assert p.task_dist[0].tolist() == [0, 3, 3]
    assert p.deps == [(), (0,), ()] and p.succ == [[1], [], []]
    assert p.order.tolist() == [0, 1, 2]
    assert p.tail.tolist() == [3, 1, 3]  # t1 + t2 = 3; t3 alone = 3


def test_done_dependencies_are_met_and_unassignable_tasks_are_left_out():
    doc = corridor([task("t0", 1, 1, status="done"), task("t1", 5, 2, ("t0",)),
                    task("t2", 3, 1, requirements={"payload_kg": {"min": 10_000}}), task("t3", 4, 1, ("t2",))],
                   robots=[{"name": "a", "start": [0, 0], "capabilities": {"payload_kg": 100}}])
    p = problem_of(doc)
    assert p.task_names == ["t1"] and p.deps == [()]


# --------------------------------------------------------------------------- timing


def test_timing_follows_arrivals_releases_and_one_robot_per_cell():
    # b (x=9) reaches x=5 at 4 and does t3 there (4..7); a (x=0) reaches it at 5 but the cell is
    # taken: it enters one step after t3 ends and does t1 (8..10), then t2 at x=2 (arrives 13,
    # its dependency t1 ended at 10: 13..14). Work on a cell goes in the order of the earliest starts.
    p = problem_of(corridor([task("t1", 5, 2), task("t2", 2, 1, ("t1",)), task("t3", 5, 3)]))
    tm = evaluate(p, ((0, 1), (2,)))
    assert tm.feasible
    assert tm.arrival.tolist() == [5, 13, 4]
    assert tm.start.tolist() == [8, 13, 4] and tm.end.tolist() == [10, 14, 7]
    assert tm.release.tolist() == [0, 10, 0]
    assert tm.makespan == 14 and tm.travel.tolist() == [8, 4] and tm.wait.tolist() == [3, 0]
    # without the cell rule both work on x=5 at once: t1 5..7, t2 arrives 10
    assert evaluate(p, ((0, 1), (2,)), cells=False).start.tolist() == [5, 10, 4]


def test_a_robot_waits_on_its_cell_for_a_dependency_done_by_another():
    # b does t1 (x=8, arrives 1, ends 5); a goes to x=2 (arrives 2) and waits for t1: starts at 5.
    p = problem_of(corridor([task("t1", 8, 4), task("t2", 2, 1, ("t1",))]))
    tm = evaluate(p, ((1,), (0,)))
    assert (tm.arrival[1], tm.release[1], tm.start[1], tm.end[1]) == (2, 5, 5, 6)
    assert tm.wait.tolist() == [3, 0]


def test_zero_durations_and_cycles_of_waits():
    p = problem_of(corridor([task("t1", 0, 0), task("t2", 0, 0, ("t1",)), task("t3", 3, 1, ("t2",))]))
    tm = evaluate(p, ((0, 1, 2), ()))
    assert tm.start.tolist() == [0, 0, 3] and tm.makespan == 4
    # t2 after t3 on one robot while t3 depends on t2: the waits form a cycle
    bad = evaluate(p, ((0, 2, 1), ()))
    assert not bad.feasible and bad.makespan > 10**9


def test_check_names_what_is_wrong_with_a_schedule():
    p = problem_of(corridor([task("t1", 5, 2), task("t2", 2, 1)],
                            robots=[{"name": "a", "start": [0, 0], "capabilities": {"payload_kg": 100}},
                                    {"name": "b", "start": [9, 0], "capabilities": {"payload_kg": 900}}]))
    check(p, ((0,), (1,)))
    with pytest.raises(ValueError, match="scheduled 0 times"):
        check(p, ((0,), ()))
    with pytest.raises(ValueError, match="scheduled 2 times"):
        check(p, ((0, 1), (1,)))
    with pytest.raises(ValueError, match="2 sequences for 2 robots|sequences for 2 robots"):
        check(p, ((0, 1),))


# --------------------------------------------------------------------------- the rules


def test_the_dispatcher_takes_the_ready_task_it_finishes_first_and_never_travels_ahead():
    # t2 (x=2) depends on t1 (x=8). b finishes t1 first (1 + 4 = 5); a, free at 0, has no ready
    # task then (t1 is taken), so it waits; at 5 t2 is ready: a ends it at 5 + 2 + 1 = 8.
    p = problem_of(corridor([task("t1", 8, 4), task("t2", 2, 1, ("t1",))]))
    seqs, tm = dispatcher_timing(p)
    assert seqs == ((1,), (0,))
    assert tm.start.tolist() == [1, 7] and tm.makespan == 8
    # carried out by the continuous rules, a travels ahead and waits: 6
    assert evaluate(p, seqs).makespan == 6


def test_list_scheduling_puts_the_critical_path_first():
    # One robot, two independent chains: the long chain (t1 → t2, 10 steps) must start first.
    doc = corridor([task("s", 1, 1), task("t1", 2, 5), task("t2", 2, 5, ("t1",))],
                   robots=[{"name": "a", "start": [0, 0]}], width=4)
    p = problem_of(doc)
    assert list_schedule(p, "critical-path") == ((1, 2, 0),)
    for rule in RULES:
        check(p, list_schedule(p, rule))
    with pytest.raises(ValueError, match="rule"):
        list_schedule(p, "fastest")


def test_the_epoch_matcher_reaches_the_rounds_optimum():
    for seed in range(30):
        doc = random_scenario(seed)
        sc = load_scenario(doc)
        grid = path_grid(sc)
        matrix = compute_suitability(sc)
        p = ScheduleProblem.build(sc, participants(sc, matrix, grid), grid)
        rounds = assign(sc, matrix, AssignOptions(method="optimal"), grid=grid)
        assert total_suitability(p, epoch_matcher(p)) == pytest.approx(rounds.total_suitability), seed


@pytest.mark.parametrize("seed", range(40))
def test_every_generator_gives_a_complete_schedule_of_capable_robots(seed):
    p = problem_of(random_scenario(seed))
    for name, gen in GENERATORS.items():
        seqs = gen(p)
        check(p, seqs)
        assert evaluate(p, seqs).feasible, name


# --------------------------------------------------------------------------- local search, bound


@pytest.mark.parametrize("seed", range(25))
def test_the_local_search_never_worsens_and_keeps_the_floor(seed):
    p = problem_of(random_scenario(seed))
    start = list_schedule(p, "regret")
    floor = total_suitability(p, start) * 0.999
    before = evaluate(p, start)
    seqs, tm, evals = improve(p, start, floor=floor, max_evals=300)
    check(p, seqs)
    assert (tm.makespan, tm.flow) <= (before.makespan, before.flow)
    assert total_suitability(p, seqs) >= floor - 1e-9
    assert evals <= 300
    again = evaluate(p, seqs)
    assert (tm.makespan, tm.flow) == (again.makespan, again.flow)


def test_the_critical_chain_walks_back_through_what_set_each_start():
    # The timing of test_timing_follows_…: t2 ends last (14); it started on its robot's arrival
    # after t1, which waited for its cell until t3 ended.
    p = problem_of(corridor([task("t1", 5, 2), task("t2", 2, 1, ("t1",)), task("t3", 5, 3)]))
    seqs = ((0, 1), (2,))
    assert critical_chain(p, seqs, evaluate(p, seqs)) == [1, 0, 2]


@pytest.mark.parametrize("seed", range(40))
def test_the_lower_bound_is_below_every_schedule(seed):
    p = problem_of(random_scenario(seed))
    lb = lower_bound(p)
    assert lb["value"] == max(lb["critical_path"], lb["workload"])
    for gen in GENERATORS.values():
        assert evaluate(p, gen(p)).makespan >= lb["value"]
    assert dispatcher_timing(p)[1].makespan >= lb["value"]


def test_robot_figures_add_up_to_the_makespan():
    lines = [[(0, 0), (1, 0), (2, 0)], [(5, 0)]]
    schedule = [{"robot": "a", "start": 2, "end": 5}, {"robot": "b", "start": 0, "end": 1}]
    figs = robot_figures(["a", "b"], lines, schedule, 7)
    assert figs["a"] == {"tasks": 1, "work": 3, "travel": 2, "wait": 0, "idle": 2, "finish": 5}
    assert figs["b"] == {"tasks": 1, "work": 1, "travel": 0, "wait": 0, "idle": 6, "finish": 1}


# --------------------------------------------------------------------------- candidates and vote


@pytest.mark.parametrize("seed", range(20))
def test_candidates_are_distinct_complete_and_never_below_the_floor(seed):
    p = problem_of(random_scenario(seed))
    cs = schedule_candidates(p, quality_floor=0.97)
    assert cs.candidates[0].generators[0] == REFERENCE and cs.candidates[0].id == 0
    assert len({c.seqs for c in cs.candidates}) == len(cs.candidates)
    for c in cs.candidates:
        check(p, c.seqs)
        assert c.total >= cs.floor - 1e-9
        assert c.timing.makespan == evaluate(p, c.seqs).makespan
    rest = cs.candidates[1:]
    assert [c.makespan for c in rest] == sorted(c.makespan for c in rest)


@pytest.mark.parametrize("seed", range(6))
def test_a_time_limit_already_out_still_offers_the_first_rule_beside_the_reference(seed):
    """On a machine too busy for any candidate within the limit, the vote still has the
    critical-path schedule (unless the reference dominates it), and the stats say the rest was cut."""
    p = problem_of(random_scenario(seed))
    full = schedule_candidates(p, quality_floor=0.97)
    cut = schedule_candidates(p, quality_floor=0.97, deadline=0.0)
    assert "before rule 'priority'" in cut.stats["stopped"]
    offered = [c for c in cut.candidates if "critical-path" in c.generators]
    dominated = [d for d in cut.stats.get("dominated", []) if "critical-path" in d]
    assert len(offered) + len(dominated) == 1
    before = [c for c in full.candidates if "critical-path" in c.generators]
    if offered and before and before[0].fit in FITS[:2]:  # found without the cut binary search: the same
        assert offered[0].seqs == before[0].seqs


def test_a_list_schedule_stops_at_its_deadline_and_the_candidates_say_during_which_rule(monkeypatch):
    import app.engine.schedule.candidates as candidates
    from app.engine.scenarios import generate
    from app.engine.schedule.dispatch import RULES, OutOfTime

    p = problem_of(generate(20, 80, seed=1))
    assert p.m >= 64  # the deadline is read every 64 tasks
    with pytest.raises(OutOfTime):
        list_schedule(p, "regret", 0.0, deadline=0.0)
    check(p, list_schedule(p, "regret", 0.0, deadline=time.perf_counter() + 3600))
    by_fit = candidates._by_fit

    def second_rule_runs_out(problem, rule, floor, deadline):
        assert (deadline is None) == (rule == RULES[0])  # the first rule is never cut
        if rule == RULES[1]:
            raise OutOfTime(rule)
        return by_fit(problem, rule, floor, deadline)

    monkeypatch.setattr(candidates, "_by_fit", second_rule_runs_out)
    cut = schedule_candidates(p, quality_floor=0.97, deadline=time.perf_counter() + 3600)
    assert cut.stats["stopped"] == f"the time limit stopped the candidates during rule {RULES[1]!r}"
    named = [g for c in cut.candidates for g in c.generators] + cut.stats.get("dominated", [])
    assert RULES[0] in " ".join(named) and not any(RULES[2] in g for g in named)


def test_repair_moves_tasks_to_better_suited_robots_until_the_floor():
    doc = corridor([task("t1", 1, 1), task("t2", 8, 1)],
                   robots=[{"name": "a", "start": [0, 0], "capabilities": {"payload_kg": 100}},
                           {"name": "b", "start": [9, 0], "capabilities": {"payload_kg": 1000}}])
    for t in doc["tasks"]:
        t["requirements"] = {"payload_kg": {"min": 50}}
    p = problem_of(doc)
    worst = ((), (0, 1)) if p.score[1, 0] < p.score[0, 0] else ((0, 1), ())
    fixed = repair(p, worst, total_suitability(p, worst) + 1e-6)
    assert fixed is not None and total_suitability(p, fixed) > total_suitability(p, worst)
    assert repair(p, worst, 1e9) is None


def test_voters_weigh_time_and_ties_show_as_ties():
    p = problem_of(corridor([task("t1", 5, 2), task("t2", 2, 1, ("t1",)), task("t3", 8, 3)]))
    cs = schedule_candidates(p, quality_floor=0.5)
    r = ballots(p, cs.candidates)
    assert r.shape == (p.n + p.m, len(cs.candidates)) and ((0 <= r) & (r <= 1)).all()
    d = decide(p, cs)
    js = decision_json(d)
    for res in js["methods"].values():
        assert res["ranking_text"].count("#") == len(cs.candidates)
        flat = [c for tier in res["tiers"] for c in tier]
        assert sorted(flat) == list(range(len(cs.candidates)))
    assert js["hybrid"]["agreement"] == pytest.approx(len(js["hybrid"]["agreeing"]) / 6)
    assert js["explanation"]["winner"] == d.winner
    assert {(x["robot"], x["task"]) for x in reasons(p, d)} == {tuple(pair) for pair in js["candidates"][d.winner]["pairs"]}
    assert decide(p, cs, method="optimal").winner == 0
    assert decide(p, cs, method="borda").decided_by == "borda"


def test_the_explanation_names_what_the_winner_wins_on():
    p = problem_of(corridor([task("t1", 5, 2), task("t2", 2, 1, ("t1",)), task("t3", 8, 3)]))
    cs = schedule_candidates(p, quality_floor=0.5)
    fast, slow = sorted(cs.candidates, key=lambda c: c.makespan)[0], sorted(cs.candidates, key=lambda c: c.makespan)[-1]
    if fast.makespan == slow.makespan:
        pytest.skip("one makespan only")
    text = explain(p, fast, slow, "hybrid")
    assert f"finishes {slow.makespan - fast.makespan} steps earlier" in text["summary"]
    assert text["runner_up"] == slow.id and text["wins_on"]


def test_grid_of_the_problem_matches_the_scenario():
    doc = corridor([task("t1", 5, 2)])
    doc["site"]["obstacles"] = [[3, 0]]
    p = problem_of(doc)
    assert not p.capable[0, 0] and p.capable[1, 0]  # a (x=0) is cut off from x=5 by the obstacle
    assert Grid(10, 1, [(3, 0)]).pairwise_distances([(9, 0)], [(5, 0)])[0, 0] == p.start_dist[1, 0]
    assert np.isfinite(p.best_score).all()
