"""The pipeline with the continuous schedule (the default): votes over candidate schedules, lifelong paths.

Every plan is checked as in test_pipeline.py (the independent validator on the joined paths,
the schedule against the paths and the dependencies), and the continuous rules on top: a task
starts at ``max(arrival, release)``, its ``release`` is its dependencies' last end.
"""

from __future__ import annotations

from typing import Any

import pytest

from app.engine.assignment import Adjudication
from app.engine.mapf.grid import Grid
from app.engine.pipeline import STAGES, PlanCancelled, PlanOptions, path_grid, run_plan
from app.engine.profiles import load_scenario, read_scenario_file
from app.engine.schedule.continuous import assign_continuous
from app.engine.schedule.dispatch import dispatcher_timing
from app.engine.suitability import compute_suitability
from tests.conftest import TABLE_1
from tests.engine.test_pipeline import CONSTRUCTION, check_plan, site, welder_and_fitter

ROUNDS = PlanOptions(schedule="rounds")


def check_continuous(doc: dict[str, Any], sc) -> None:
    check_plan(doc, sc)
    ends = {s["task"]: s["end"] for s in doc["schedule"]}
    deps = {t.name: t.depends_on for t in sc.tasks}
    for s in doc["schedule"]:
        assert s["round"] is None and s["start"] >= s["arrival"]
        assert s["release"] == max((ends[d] for d in deps[s["task"]] if d in ends), default=0)
        assert s["start"] == max(s["arrival"], s["release"]) or s["start"] > s["release"]
    m = doc["metrics"]
    assert m["schedule_mode"] == "continuous"
    assert m["makespan"] == max(ends.values(), default=0)
    assert m["lower_bound"]["value"] <= m["makespan"]
    assert set(m["robots"]) == {r.name for r in sc.robots}
    for name, f in m["robots"].items():
        assert f["work"] + f["travel"] + f["wait"] + f["idle"] == m["makespan"], name


def test_table_1_plans_as_in_the_paper():
    sc = read_scenario_file(str(TABLE_1))
    doc = run_plan(sc).to_json()
    check_continuous(doc, sc)
    assert doc["assignment"] == {"A": ["Place Wall Panel"], "C": ["Transport Module"]}
    assert [u["robot"] for u in doc["unassigned_robots"]] == ["B"]
    grid = Grid.from_site(sc.site)
    d = grid.pairwise_distances([(0, 0), (11, 0)], [(8, 5), (3, 6)])
    start = {s["task"]: s["start"] for s in doc["schedule"]}
    assert start == {"Place Wall Panel": int(d[0, 0]), "Transport Module": int(d[1, 1])}
    m = doc["metrics"]
    assert m["makespan"] == 17 and m["lower_bound"] == {"value": 17, "critical_path": 17, "workload": 11}
    assert m["makespan_ratio"] == 1.0 and m["quality"] == 1.0
    votes = doc["votes"]["rounds"][0]
    assert votes["winner"] == 0 and "finishes 3 steps earlier" in votes["explanation"]["summary"]
    assert doc["votes"]["explanation"] == votes["explanation"]
    assert {r["task"]: r["robot"] for r in doc["assignment_reasons"]} == {"Place Wall Panel": "A", "Transport Module": "C"}
    assert all("starts at step" in r["reason"] for r in doc["assignment_reasons"])
    for c in votes["candidates"]:
        assert c["total_suitability"] >= votes["floor"] - 1e-6 and c["makespan"] >= 17


def test_the_bundled_site_beats_the_dispatcher_and_keeps_the_rounds_fit():
    sc = read_scenario_file(str(CONSTRUCTION))
    doc = run_plan(sc, PlanOptions(explain_cells=False, time_limit_s=3600)).to_json()  # time to spare on a busy machine
    check_continuous(doc, sc)
    rounds = run_plan(sc, ROUNDS.model_copy(update={"explain_cells": False})).to_json()
    grid = path_grid(sc)
    problem = assign_continuous(sc, compute_suitability(sc), grid).problem
    baseline = dispatcher_timing(problem)[1].makespan
    m = doc["metrics"]
    assert m["makespan"] < baseline < rounds["metrics"]["makespan"]
    assert m["total_suitability"] >= 0.98 * rounds["metrics"]["total_suitability"]
    assert m["estimated_makespan"] <= m["makespan"]
    assert m["search"]["events"] >= 1 and m["validation"]["valid"]
    # 30 robots: joint coordination, every event's paths proved optimal by CBS
    assert m["search"]["mode"] == "joint" and m["search"]["fallbacks"] == 0
    assert m["search"]["optimal_events"] == m["search"]["events"]
    assert all(e["solver"] == "cbs" and e["status"] == "optimal" and e["bound"] == 1.0
               for e in m["search"]["events_detail"])


@pytest.mark.parametrize("scenario", [
    {"site": site(3, 3)},
    {"site": site(3, 3), "robots": [{"name": "a", "start": [0, 0]}]},
    {"site": site(3, 3), "tasks": [{"name": "t", "location": [1, 1]}]},
    {"site": site(3, 3), "robots": [{"name": "a", "start": [0, 0], "status": "offline"}],
     "tasks": [{"name": "t", "location": [1, 1]}]},
    {"site": site(4, 4), "robots": [{"name": "a", "start": [0, 0], "capabilities": {"payload_kg": 100}}],
     "tasks": [{"name": "heavy", "location": [3, 3], "requirements": {"payload_kg": {"min": 900}}},
               {"name": "after heavy", "location": [2, 2], "depends_on": ["heavy"]},
               {"name": "light", "location": [1, 1], "requirements": {"payload_kg": {"min": 50}}}]},
    {"site": site(4, 2, [[2, 0], [3, 1]]), "robots": [{"name": "a", "start": [0, 0]}],
     "tasks": [{"name": "walled", "location": [3, 0]}, {"name": "open", "location": [1, 1]}]},
    {"site": site(5, 1), "robots": [{"name": "a", "start": [0, 0]}, {"name": "Z", "start": [2, 0], "status": "offline"}],
     "tasks": [{"name": "near", "location": [1, 0]}, {"name": "on Z", "location": [2, 0]},
               {"name": "far", "location": [4, 0]}]},
])
def test_edge_cases_give_the_same_reasons_as_the_rounds(scenario):
    sc = load_scenario(scenario)
    doc = run_plan(sc).to_json()
    assert doc["status"] == "succeeded", doc["error"]
    if sc.robots:
        check_continuous(doc, sc)
    other = run_plan(sc, ROUNDS).to_json()
    assert doc["unassigned_tasks"] == other["unassigned_tasks"]
    assert doc["assignment"] == other["assignment"]
    assert sorted(u["robot"] for u in doc["unassigned_robots"]) == sorted(u["robot"] for u in other["unassigned_robots"])


def test_a_plan_out_of_time_fails_with_the_reason_and_no_paths():
    sc = read_scenario_file(str(CONSTRUCTION))
    # a time limit below one event's work: the first re-planning event runs out
    doc = run_plan(sc, PlanOptions(time_limit_s=1e-6, explain_cells=False, coordination="prioritized")).to_json()
    assert doc["status"] == "failed" and doc["schedule"] == [] and doc["paths"] == {}
    assert doc["error"]["stage"] == "paths" and doc["error"]["kind"] == "timeout" and "time limit" in doc["error"]["message"]
    assert doc["assignment"] and doc["votes"]["rounds"]  # the vote and the assignment are kept


def test_progress_and_cancel_in_the_continuous_paths():
    sc = load_scenario(welder_and_fitter())
    events: list[dict[str, Any]] = []
    run_plan(sc, progress=events.append)
    fractions = [e["fraction"] for e in events]
    assert fractions == sorted(fractions) and fractions[-1] == 1.0
    assert [e["stage"] for e in events if e["event"] == "start"] == list(STAGES)
    polls = [0]

    def cancel() -> bool:
        polls[0] += 1
        return polls[0] > 4  # after the four stage polls: inside the path stage
    with pytest.raises(PlanCancelled) as info:
        run_plan(sc, PlanOptions(coordination="prioritized"), cancel=cancel)
    assert info.value.stage == "paths"


def test_the_adjudicator_settles_a_close_vote_between_schedules():
    sc = read_scenario_file(str(TABLE_1))  # two candidate schedules: A and C in parallel, or C alone
    asked = []

    def adjudicator(request):
        asked.append(request)
        return Adjudication(choice=request.ids[1], rationale="prefer the second", model="fake")

    opts = PlanOptions(adjudication_margin=1.0)  # margin 1: always ask
    doc = run_plan(sc, opts, adjudicator=adjudicator).to_json()
    check_continuous(doc, sc)
    entry = doc["votes"]["rounds"][0]
    assert len(asked) == 1 and entry["hybrid"]["adjudication"]["model"] == "fake"
    assert entry["winner"] == asked[0].ids[1] == 1 and entry["decided_by"] == "adjudicator"
    assert doc["assignment"] == {"C": ["Place Wall Panel", "Transport Module"]}
    assert {"makespan", "total_suitability"} <= set(asked[0].candidates[0])
    assert {d["robot"] for d in asked[0].differences} == {"A", "C"}
    assert "The adjudicator chose #1" in entry["explanation"]["summary"]
    asked.clear()
    doc = run_plan(sc, opts.model_copy(update={"llm": False}), adjudicator=adjudicator).to_json()
    assert asked == [] and doc["votes"]["rounds"][0]["hybrid"]["adjudication"] is None


def test_continuous_options_are_validated_with_the_field_named():
    from pydantic import ValidationError

    for field, value in (("schedule", "waves"), ("coordination", "chaos"), ("joint_max_robots", 0),
                         ("joint_max_robots", True), ("schedule_time_limit_s", 0), ("schedule_time_limit_s", float("nan"))):
        with pytest.raises(ValidationError) as info:
            PlanOptions(**{field: value})
        assert info.value.errors()[0]["loc"] == (field,)
