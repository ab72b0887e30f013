"""assign(): Table I, rounds, dependencies, priorities, locations, reasons, options, the adjudicator, properties."""

from __future__ import annotations

import json
from typing import Any

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from pydantic import ValidationError
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import maximum_bipartite_matching

from app.bench.assign import synthetic_scenario
from app.engine.assignment import Adjudication, AdjudicationRequest, AssignOptions, assign
from app.engine.profiles import load_scenario
from app.engine.random_voting import vote_over_random_candidates
from app.engine.suitability import SuitabilityMatrix, compute_suitability
from app.engine.voting import METHODS
from tests.conftest import TABLE_1


def table1() -> dict:
    return json.loads(TABLE_1.read_text())


def run(doc: dict, **options: Any):
    sc = load_scenario(doc)
    m = compute_suitability(sc)
    return sc, m, assign(sc, m, AssignOptions(**options))


def site(w: int = 12, h: int = 6, obstacles: list | None = None) -> dict:
    return {"name": "s", "width": w, "height": h, "obstacles": obstacles or []}


def test_table1_assignment_votes_and_why_b_is_idle():
    _, m, res = run(table1())
    assert res.assignment == {"A": ["Place Wall Panel"], "C": ["Transport Module"]}
    assert res.unassigned_tasks == []
    [b] = res.unassigned_robots
    assert b["robot"] == "B" and "meets no task's requirements" in b["reason"]
    assert "'Place Wall Panel': fails payload_kg 100 kg, needs ≥ 400 kg" in b["reason"] and "terrain fixed, needs ≥ flat" in b["reason"]
    doc = res.to_json()
    votes = doc["votes"]
    assert set(votes["methods"]) == set(METHODS)
    for result in votes["methods"].values():
        assert result["winner"] == 0 and result["ranking"][0] == 0
    assert votes["hybrid"]["winner"] == 0 and votes["hybrid"]["agreement"] == 1.0
    assert votes["candidates"][0]["pairs"] == [["A", "Place Wall Panel"], ["C", "Transport Module"]]
    assert doc["metrics"]["total_suitability"] == pytest.approx(m.scores[0, 0] + m.scores[2, 1], abs=1e-6)
    assert doc["metrics"]["quality"] == 1.0


def test_more_tasks_than_robots_rounds_dependencies_and_ordered_lists():
    doc = {
        "site": site(),
        "robots": [{"name": "R1", "start": [0, 0], "capabilities": {"payload_kg": 500}},
                   {"name": "R2", "start": [0, 5], "capabilities": {"payload_kg": 200}}],
        "tasks": [
            {"name": "foundation", "location": [3, 1], "requirements": {"payload_kg": 400}},
            {"name": "walls", "location": [4, 1], "depends_on": ["foundation"], "requirements": {"payload_kg": 100}},
            {"name": "roof", "location": [5, 1], "depends_on": ["walls"], "requirements": {"payload_kg": 100}},
            {"name": "fence", "location": [6, 4], "requirements": {"payload_kg": 100}},
            {"name": "paint", "location": [7, 4], "requirements": {"payload_kg": 50}},
        ],
    }
    sc, m, res = run(doc)
    round_of = {sc.tasks[j].name: r for r, _, j in res.pairs}
    assert set(round_of) == {"foundation", "walls", "roof", "fence", "paint"}
    assert round_of["foundation"] < round_of["walls"] < round_of["roof"]
    assert round_of["foundation"] == 0
    flat = [t for tasks in res.assignment.values() for t in tasks]
    assert sorted(flat) == sorted(round_of)
    for tasks in res.assignment.values():  # a robot's list is in round order
        assert [round_of[t] for t in tasks] == sorted(round_of[t] for t in tasks)
    for rnd in res.rounds:
        robots = [i for i, _ in rnd.pairs]
        assert len(robots) == len(set(robots))


def test_priority_first_when_robots_are_short():
    doc = {
        "site": site(),
        "robots": [{"name": "R", "start": [0, 0], "capabilities": {"payload_kg": 100}}],
        "tasks": [{"name": "low", "location": [1, 1], "priority": 0, "requirements": {"payload_kg": 50}},
                  {"name": "high", "location": [2, 1], "priority": 9, "requirements": {"payload_kg": 99}},
                  {"name": "mid", "location": [3, 1], "priority": 4}],
    }
    _, _, res = run(doc)
    assert res.assignment == {"R": ["high", "mid", "low"]}


def test_tasks_sharing_a_location_go_to_different_rounds():
    doc = {
        "site": site(),
        "robots": [{"name": f"R{i}", "start": [i, 0]} for i in range(3)],
        "tasks": [{"name": "place", "location": [5, 3]}, {"name": "bolt", "location": [5, 3]},
                  {"name": "other", "location": [8, 3]}],
    }
    sc, _, res = run(doc)
    r0 = res.rounds[0]
    assert sorted(sc.tasks[j].name for _, j in r0.pairs) == ["other", "place"]
    assert r0.deferred == [{"task": "bolt", "reason": "shares location [5, 3] with 'place' in this round"}]
    assert [sc.tasks[j].name for _, j in res.rounds[1].pairs] == ["bolt"]
    for rnd in res.rounds:
        cells = [tuple(sc.tasks[j].location) for _, j in rnd.pairs]
        assert len(cells) == len(set(cells))


def test_unassignable_tasks_blocked_dependents_offline_robots_and_statuses():
    doc = {
        "site": site(),
        "robots": [{"name": "A", "start": [0, 0], "capabilities": {"payload_kg": 500, "reach_m": 1}},
                   {"name": "B", "start": [1, 0], "capabilities": {"payload_kg": 100, "reach_m": 5}},
                   {"name": "Z", "start": [2, 0], "status": "offline", "capabilities": {"payload_kg": 950}}],
        "tasks": [
            {"name": "heavy", "location": [5, 5], "requirements": {"payload_kg": {"min": 900}}},
            {"name": "after heavy", "location": [6, 5], "depends_on": ["heavy"]},
            {"name": "after that", "location": [7, 5], "depends_on": ["after heavy"]},
            {"name": "combo", "location": [8, 5], "requirements": {"payload_kg": 400, "reach_m": 3}},
            {"name": "welding", "location": [9, 5], "requirements": {"tools": ["welder"]}},
            {"name": "old", "location": [10, 5], "status": "done"},
            {"name": "dropped", "location": [11, 5], "status": "cancelled"},
            {"name": "after old", "location": [3, 3], "depends_on": ["old"]},
            {"name": "after dropped", "location": [4, 3], "depends_on": ["dropped"]},
        ],
    }
    _, _, res = run(doc)
    reasons = {u["task"]: u["reason"] for u in res.unassigned_tasks}
    assert reasons["heavy"] == ("needs payload_kg ≥ 900 kg; the strongest robot has 500 kg"
                                " (offline robots that could: Z)")
    assert reasons["after heavy"] == "blocked: depends on 'heavy', which cannot be assigned"
    assert reasons["after that"] == "blocked: depends on 'after heavy', which cannot be assigned"
    assert reasons["combo"].startswith("no robot meets all its hard requirements: ")
    assert "'A' fails reach_m 1 m, needs ≥ 3 m" in reasons["combo"] and "'B' fails payload_kg 100 kg" in reasons["combo"]
    assert reasons["welding"] == "needs tools all of {welder}; no robot has welder"
    assert reasons["after dropped"] == "blocked: depends on 'dropped', which is cancelled"
    assert "after old" not in reasons and any("after old" in ts for ts in res.assignment.values())
    assert {s["task"]: s["status"] for s in res.skipped_tasks} == {"old": "done", "dropped": "cancelled"}
    robots = {u["robot"]: u["reason"] for u in res.unassigned_robots}
    assert robots.get("Z") == "offline" and "Z" not in res.assignment


def test_unreachable_tasks_and_idle_robots():
    walls = [[4, y] for y in range(6)]
    doc = {
        "site": site(obstacles=walls),
        "robots": [{"name": "L", "start": [0, 0]}, {"name": "L2", "start": [1, 0]}],
        "tasks": [{"name": "far", "location": [9, 3]}, {"name": "near", "location": [2, 3]}],
    }
    _, _, res = run(doc)
    reasons = {u["task"]: u["reason"] for u in res.unassigned_tasks}
    assert reasons["far"].startswith("no robot that can do it can reach its location [9, 3]")
    [idle] = res.unassigned_robots
    assert "went to another robot (near)" in idle["reason"]


def test_every_method_can_decide_and_bad_options_are_named():
    sc = load_scenario(synthetic_scenario(12, 12, requirements=4, seed=2))
    m = compute_suitability(sc)
    for method in ("optimal", *METHODS):
        res = assign(sc, m, AssignOptions(method=method))
        assert all(r.decided_by == method for r in res.rounds)
        assert all(r.winner == r.methods[method].winner for r in res.rounds if method in METHODS)
    bad = [({"method": "dictator"}, "method"), ({"quality_floor": 0}, "quality_floor"),
           ({"approval_threshold": 1.1}, "approval_threshold"), ({"grade_bands": (0.9, 0.1)}, "grade_bands"),
           ({"generators": ("optimal", "psychic")}, "generators"), ({"max_rounds": 0}, "max_rounds"),
           ({"idle_rating": -1}, "idle_rating"), ({"k_best": -1}, "k_best"), ({"colour": "red"}, "colour"),
           ({"budget": 0}, "budget"), ({"murty_max_pairs": -1}, "murty_max_pairs"), ({"perturbed": 21}, "perturbed"),
           ({"perturbation": 0}, "perturbation"), ({"adjudication_margin": 2}, "adjudication_margin"),
           ({"seed": "x"}, "seed")]
    for kwargs, field in bad:
        with pytest.raises(ValidationError) as info:
            AssignOptions(**kwargs)
        assert info.value.errors()[0]["loc"][0] == field


def test_max_rounds_and_mismatched_matrices():
    doc = {"site": site(), "robots": [{"name": "R", "start": [0, 0]}],
           "tasks": [{"name": f"T{k}", "location": [k + 1, 1]} for k in range(3)]}
    _, _, res = run(doc, max_rounds=2)
    assert len(res.rounds) == 2
    assert res.unassigned_tasks == [{"task": "T2", "reason": "not reached within max_rounds = 2"}]
    sc = load_scenario(doc)
    wrong = SuitabilityMatrix.from_scores(["X"], ["T0", "T1", "T2"], np.ones((1, 3)))
    with pytest.raises(ValueError, match="matrix"):
        assign(sc, wrong)


def close_scenario() -> dict:
    """Two robots, two tasks, two assignments of almost the same total: the hybrid margin is small."""
    return {
        "site": site(),
        "robots": [{"name": "R1", "start": [0, 0], "capabilities": {"payload_kg": 120}},
                   {"name": "R2", "start": [0, 5], "capabilities": {"payload_kg": 118}}],
        "tasks": [{"name": "T1", "location": [5, 1], "requirements": {"payload_kg": 100}},
                  {"name": "T2", "location": [5, 4], "requirements": {"payload_kg": 101}}],
    }


def test_adjudicator_is_asked_when_close_and_recorded():
    sc = load_scenario(close_scenario())
    m = compute_suitability(sc)
    seen: list[AdjudicationRequest] = []

    def prefer_second(request: AdjudicationRequest) -> Adjudication:
        seen.append(request)
        return Adjudication(choice=request.ids[1], rationale="keep the heavier robot for T2", model="plain-function")

    opts = AssignOptions(adjudication_margin=1.0, quality_floor=0.9)
    res = assign(sc, m, opts, adjudicator=prefer_second)
    [request] = seen
    assert len(request.candidates) == 2 and request.differences
    assert {d["robot"] for d in request.differences} == {"R1", "R2"}
    rnd = res.rounds[0]
    assert rnd.winner == request.ids[1] and rnd.decided_by == "adjudicator"
    assert rnd.adjudication["rationale"] == "keep the heavier robot for T2" and rnd.adjudication["choice"] == request.ids[1]
    assert res.to_json()["votes"]["hybrid"]["adjudication"]["model"] == "plain-function"
    # abstaining or failing keeps the hybrid's winner, recorded
    res = assign(sc, m, opts, adjudicator=lambda request: None)
    assert res.rounds[0].adjudication["choice"] is None and res.rounds[0].decided_by == "hybrid"

    def broken(request):
        raise TimeoutError("model timed out")

    res = assign(sc, m, opts, adjudicator=broken)
    assert "TimeoutError" in res.rounds[0].adjudication["error"] and res.rounds[0].winner == res.rounds[0].hybrid.winner
    with pytest.raises(ValueError, match="adjudicator"):
        assign(sc, m, opts, adjudicator=lambda request: Adjudication(choice=99))
    # with a zero margin nobody is asked
    assign(sc, m, AssignOptions(adjudication_margin=0.0, quality_floor=0.9), adjudicator=prefer_second)
    assert len(seen) == 1


def test_llm_answers_change_the_assignment():
    doc = {"site": site(),
           "robots": [{"name": "rig", "start": [0, 0], "capabilities": {"anchoring": True}},
                      {"name": "drone", "start": [1, 0]}],
           "tasks": [{"name": "anchor", "location": [5, 3], "description": "secure the modules before the storm"}]}
    sc = load_scenario(doc)
    m = compute_suitability(sc)
    assert m.undetermined.all()
    m2 = m.with_llm_scores({(0, 0): (0.1, "cannot fly"), (1, 0): (0.95, "fast")})
    assert assign(sc, m2).assignment == {"drone": ["anchor"]}
    m3 = m.with_llm_scores({(0, 0): (0.9, "anchors"), (1, 0): (0.0, "too light")})
    res = assign(sc, m3)
    assert res.assignment == {"rig": ["anchor"]}
    assert res.unassigned_robots[0]["reason"] == ("meets no task's requirements (closest: 'anchor': "
                                                  "was judged unsuitable by the LLM (too light))")
    m4 = m.with_llm_scores({(0, 0): (0.0, "no"), (1, 0): (0.0, "neither")})
    assert "judged unsuitable by the LLM (no)" in assign(sc, m4).unassigned_tasks[0]["reason"]



def test_an_idle_robot_is_told_the_task_it_misses_by_the_least():
    # crane-02 fails one hard requirement of each task: the survey's sensors wholly, the floor module's wind by 4 %
    doc = {"site": site(),
           "robots": [{"name": "crane-01", "start": [0, 0], "capabilities": {"max_wind_m_s": 14, "payload_kg": 3000}},
                      {"name": "crane-02", "start": [1, 0], "capabilities": {"max_wind_m_s": 11.5, "payload_kg": 3000}},
                      {"name": "drone-01", "start": [2, 0], "capabilities": {"sensors": ["lidar", "gnss"]}}],
           "tasks": [{"name": "Site survey S1", "location": [5, 3], "requirements": {"sensors": ["lidar", "gnss"]}},
                     {"name": "Place floor module M001", "location": [6, 3],
                      "requirements": {"max_wind_m_s": 12, "payload_kg": 2000}},
                     {"name": "Place roof R1", "location": [7, 3], "depends_on": ["Place floor module M001"],
                      "requirements": {"max_wind_m_s": 14, "payload_kg": 2500}}]}
    sc, m, res = run(doc)
    i, survey, floor, roof = 1, 0, 1, 2
    assert m.hard_failures[i].tolist() == [1, 1, 1]
    assert m.shortfall([i], [survey, floor, roof]).round(4).tolist() == [[1.0, 0.0417, 0.1786]]
    [idle] = res.unassigned_robots
    assert idle == {"robot": "crane-02", "reason": "meets no task's requirements (closest: 'Place floor module M001': "
                                                   "fails max_wind_m_s 11.5 m/s, needs ≥ 12 m/s)"}
    # fewer failed hard requirements come first, whatever the shortfall: two small misses lose to one whole miss
    doc = {"site": site(), "robots": [doc["robots"][1]],
           "tasks": [{"name": "Place floor module M001", "location": [6, 3], "requirements": {"max_wind_m_s": 12, "payload_kg": 3100}},
                     {"name": "Site survey S1", "location": [5, 3], "requirements": {"sensors": ["lidar"]}}]}
    _, m, res = run(doc)
    assert m.hard_failures[0].tolist() == [2, 1] and m.shortfall([0], [0, 1]).round(4).tolist() == [[0.0739, 1.0]]
    assert res.unassigned_robots[0]["reason"] == ("meets no task's requirements (closest: 'Site survey S1': "
                                                  "fails sensors {}, needs all of {lidar})")


def test_a_task_nobody_can_do_names_the_closest_robots_first():
    doc = {"site": site(),
           "robots": [{"name": "far", "start": [0, 0], "capabilities": {"payload_kg": 100, "reach_m": 1}},
                      {"name": "half", "start": [1, 0], "capabilities": {"payload_kg": 500, "reach_m": 3}},
                      {"name": "near", "start": [2, 0], "capabilities": {"payload_kg": 1000, "reach_m": 2.5}}],
           "tasks": [{"name": "lift", "location": [5, 3], "requirements": {"payload_kg": 1000, "reach_m": 3}}]}
    _, m, res = run(doc)
    assert m.hard_failures[:, 0].tolist() == [2, 1, 1]
    assert m.shortfall([0, 1, 2], [0]).round(4).tolist() == [[1.5667], [0.5], [0.1667]]
    assert res.unassigned_tasks[0]["reason"] == (
        "no robot meets all its hard requirements: 'near' fails reach_m 2.5 m, needs ≥ 3 m; "
        "'half' fails payload_kg 500 kg, needs ≥ 1000 kg; "
        "'far' fails payload_kg 100 kg, needs ≥ 1000 kg; reach_m 1 m, needs ≥ 3 m")


def test_hybrid_quality_and_the_random_baseline_on_a_synthetic_site():
    sc = load_scenario(synthetic_scenario(40, 60, requirements=6, seed=11))
    m = compute_suitability(sc)
    res = assign(sc, m, AssignOptions(seed=3))
    ref = assign(sc, m, AssignOptions(method="optimal"))
    assert res.total_suitability >= 0.99 * ref.total_suitability
    assert all(m.feasible[i, j] for _, i, j in res.pairs)
    for rnd in res.rounds:
        assert all(c.quality >= 0.99 - 1e-9 for c in rnd.candidates)
    base = vote_over_random_candidates(np.where(m.feasible, m.scores, 0), candidates=20, seed=3, max_rounds=len(ref.rounds))
    assert base.infeasible_pairs > 0 and base.total(m.scores) < 0.9 * ref.total_suitability
    assert all(m.feasible[i, j] for _, i, j in base.pairs)
    with pytest.raises(ValueError, match="method"):
        vote_over_random_candidates(m.scores, method="dictator")
    with pytest.raises(ValueError, match="candidates"):
        vote_over_random_candidates(m.scores, candidates=0)
    with pytest.raises(ValueError, match="max_rounds"):
        vote_over_random_candidates(m.scores, max_rounds=0)


# --------------------------------------------------------------------------- properties

LEVELS = ["fixed", "flat", "uneven", "rough"]


@st.composite
def scenarios(draw) -> dict:
    w, h = draw(st.integers(3, 6)), draw(st.integers(2, 5))
    cells = [(x, y) for y in range(h) for x in range(w)]
    n_r = draw(st.integers(1, min(5, len(cells))))
    n_t = draw(st.integers(1, 7))
    starts = draw(st.permutations(cells))[:n_r]
    robots = []
    for i in range(n_r):
        caps = {"payload_kg": draw(st.integers(0, 5)) * 100, "terrain": draw(st.sampled_from(LEVELS))}
        if draw(st.booleans()):
            caps["tools"] = draw(st.lists(st.sampled_from(["gripper", "welder", "drill"]), max_size=2, unique=True))
        robots.append({"name": f"R{i}", "start": list(starts[i]), "capabilities": caps,
                       "status": draw(st.sampled_from(["available"] * 4 + ["offline"]))})
    tasks = []
    for j in range(n_t):
        reqs: dict[str, Any] = {}
        if draw(st.booleans()):
            reqs["payload_kg"] = {"min": draw(st.integers(0, 5)) * 100, "hard": draw(st.sampled_from([True, True, False]))}
        if draw(st.booleans()):
            reqs["terrain"] = {"min": draw(st.sampled_from(LEVELS))}
        if draw(st.booleans()):
            reqs["tools"] = {"any_of": [draw(st.sampled_from(["gripper", "welder", "drill"]))]}
        deps = [f"T{k}" for k in range(j) if draw(st.integers(0, 3)) == 0]
        tasks.append({"name": f"T{j}", "location": list(draw(st.sampled_from(cells))), "requirements": reqs,
                      "priority": draw(st.integers(0, 2)), "depends_on": deps,
                      "status": draw(st.sampled_from(["pending"] * 5 + ["in_progress", "done", "cancelled"]))})
    return {"site": site(w, h), "robots": robots, "tasks": tasks}


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(doc=scenarios(), seed=st.integers(0, 3))
def test_properties_on_random_scenarios(doc, seed):
    sc = load_scenario(doc)
    m = compute_suitability(sc)
    res = assign(sc, m, AssignOptions(seed=seed))
    tasks = sc.tasks
    seen: set[int] = set()
    round_of: dict[int, int] = {}
    for rnd in res.rounds:
        robots = [i for i, _ in rnd.pairs]
        assert len(robots) == len(set(robots)), "a robot has two tasks in one round"
        cells = [tuple(tasks[j].location) for _, j in rnd.pairs]
        assert len(cells) == len(set(cells)), "two tasks share a cell in one round"
        for i, j in rnd.pairs:
            assert m.feasible[i, j], "an infeasible pair was assigned"
            assert sc.robots[i].status == "available" and tasks[j].status in ("pending", "in_progress")
            assert j not in seen
            seen.add(j)
            round_of[j] = rnd.index
        # the round assigns as many tasks as the maximum feasible matching of its pool
        rows = np.array(rnd.robots)
        cols = np.array(rnd.tasks)
        grid_ok = np.array([[True] * len(cols)] * len(rows))
        F = m.feasible[np.ix_(rows, cols)] & grid_ok
        best = int((maximum_bipartite_matching(csr_matrix(F.astype(np.int8)), perm_type="column") >= 0).sum())
        assert len(rnd.pairs) == best
    index = {t.name: k for k, t in enumerate(tasks)}
    for j, r in round_of.items():
        for dep in tasks[j].depends_on:
            k = index[dep]
            assert tasks[k].status == "done" or round_of.get(k, r) < r, "a dependency was not met first"
    open_names = {t.name for t in tasks if t.status in ("pending", "in_progress")}
    reported = {u["task"] for u in res.unassigned_tasks}
    assigned = {tasks[j].name for j in seen}
    assert assigned | reported == open_names and not (assigned & reported)
    assert {u["robot"] for u in res.unassigned_robots} | set(res.assignment) == {r.name for r in sc.robots}
    again = assign(sc, compute_suitability(load_scenario(doc)), AssignOptions(seed=seed))
    a, b = res.to_json(), again.to_json()
    a["metrics"].pop("stage_seconds"), b["metrics"].pop("stage_seconds")
    assert a == b, "identical input and seed must give identical results"
