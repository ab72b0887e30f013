"""The rule-based Suitability Matrix: curve, requirement kinds, explanations, undetermined cells, LLM answers."""

from __future__ import annotations

import json

import numpy as np
import pytest

from app.bench.assign import synthetic_scenario
from app.engine.profiles import load_scenario
from app.engine.suitability import (
    MarginCurve,
    SuitabilityMatrix,
    SuitabilityRules,
    compute_suitability,
    keywords,
)
from tests.conftest import TABLE_1


def table1() -> dict:
    return json.loads(TABLE_1.read_text())


def one_task(requirements: dict, robots: list[dict], **task) -> SuitabilityMatrix:
    doc = {
        "site": {"name": "s", "width": 10, "height": 3},
        "robots": [{"name": f"R{i}", "start": [i, 0], **r} for i, r in enumerate(robots)],
        "tasks": [{"name": "T", "location": [9, 2], "requirements": requirements, **task}],
    }
    return compute_suitability(load_scenario(doc))


def test_table1_scores_and_why_b_fails():
    m = compute_suitability(load_scenario(table1()))
    assert m.robots == ["A", "B", "C"] and m.tasks == ["Place Wall Panel", "Transport Module"]
    # A/Wall Panel: payload +25 % (1.0), terrain just meets (0.8), reach just meets (0.8)
    assert m.scores[0, 0] == pytest.approx((1.0 + 0.8 + 0.8) / 3)
    # C/Wall Panel: payload +12.5 % (0.9), terrain one of two steps above (1.0), reach +40 % (1.0)
    assert m.scores[2, 0] == pytest.approx((0.9 + 1.0 + 1.0) / 3)
    # C/Transport Module: payload +50 %, terrain just meets, reach +12 % (0.8 + 0.2 · 0.12 / 0.25)
    assert m.scores[2, 1] == pytest.approx((1.0 + 0.8 + 0.896) / 3)
    assert m.scores[0, 1] == 0 and not m.scores[1].any()
    assert m.feasible.tolist() == [[True, False], [False, False], [True, True]]
    cell = m.cell(1, 1)
    assert cell["source"] == "rules" and cell["score"] == 0
    by_attr = {r["attribute"]: r for r in cell["requirements"]}
    assert by_attr["payload_kg"]["passed"] is False and by_attr["payload_kg"]["margin"] == -200
    assert by_attr["terrain"]["value"] == "fixed" and by_attr["terrain"]["margin"] == -2
    assert by_attr["reach_m"]["margin"] == pytest.approx(-1.3)
    assert "payload_kg 100 kg, needs ≥ 300 kg" in cell["reason"]
    ok = {r["attribute"]: r for r in m.cell(0, 0)["requirements"]}
    assert ok["payload_kg"]["passed"] and ok["payload_kg"]["relative_margin"] == 0.25 and ok["payload_kg"]["fit"] == 1.0


def test_margin_curve_points_and_over_qualification():
    c = MarginCurve()
    assert c.fit(np.array([0.0, 0.125, 0.25, 1.0, 2.5, 4.0, 10.0])).tolist() == pytest.approx(
        [0.8, 0.9, 1.0, 1.0, 0.925, 0.85, 0.85])
    m = one_task({"payload_kg": {"min": 100}}, [{"capabilities": {"payload_kg": v}} for v in (100, 150, 200, 1000)])
    s = m.scores[:, 0]
    assert s[1] > s[0] and s[1] == s[2] == 1.0 and 0.8 < s[3] < s[2]  # the giant is slightly worse
    with pytest.raises(ValueError, match="comfortable"):
        MarginCurve(comfortable=2.0, over_start=1.0)
    with pytest.raises(ValueError, match="soft_miss_fit"):
        SuitabilityRules(soft_miss_fit=0)


def test_max_bounds_ranges_units_and_missing_capabilities():
    m = one_task({"precision_mm": {"max": 2}, "payload_kg": {"min": "0.2 t", "max": "1 t"}}, [
        {"capabilities": {"precision_mm": 2, "payload_kg": "0.5 t"}},
        {"capabilities": {"precision_mm": 3, "payload_kg": 500}},
        {"capabilities": {"payload_kg": 500}},  # precision not stated: fails
        {"capabilities": {"precision_mm": 1, "payload_kg": 1200}},
    ])
    assert m.feasible[:, 0].tolist() == [True, False, False, False]
    assert m.scores[0, 0] == pytest.approx((0.8 + 1.0) / 2)  # precision just meets; payload inside its range
    missing = {r["attribute"]: r for r in m.cell(2, 0)["requirements"]}["precision_mm"]
    assert missing["value"] is None and missing["value_text"] == "(not stated)" and not missing["passed"]
    over = {r["attribute"]: r for r in m.cell(3, 0)["requirements"]}["payload_kg"]
    assert over["margin"] == pytest.approx(-200) and over["required"] == "200 kg … 1000 kg"


def test_ordinal_sets_booleans_and_soft_requirements():
    robots = [
        {"capabilities": {"terrain": "flat", "tools": ["gripper", "welder"], "anchoring": True}},
        {"capabilities": {"terrain": "rough", "tools": ["gripper", "torch"], "anchoring": True}},
        {"capabilities": {"terrain": "uneven", "tools": ["welder"]}},
    ]
    m = one_task({"terrain": {"equals": "flat"}, "tools": {"all_of": ["welder"], "none_of": ["torch"]}, "anchoring": True},
                 robots)
    assert m.feasible[:, 0].tolist() == [True, False, False]
    assert m.scores[0, 0] == 1.0  # equals and sets and booleans pass with fit 1
    tools = {r["attribute"]: r for r in m.cell(1, 0)["requirements"]}["tools"]
    assert tools["missing"] == ["welder"] and tools["excluded_present"] == ["torch"] and tools["margin"] == -2
    soft = one_task({"terrain": {"min": "uneven", "hard": False, "weight": 3}, "tools": {"any_of": ["welder", "bolt_driver"]}},
                    robots)
    # robot 0: soft terrain miss (0.25 · 3) + tools (1.0): feasible but lower than robot 2 (terrain just meets)
    assert soft.scores[0, 0] == pytest.approx((0.25 * 3 + 1.0) / 4)
    assert soft.scores[2, 0] == pytest.approx((0.8 * 3 + 1.0) / 4)
    assert not soft.feasible[1, 0]  # no welder, no bolt driver
    assert {r["attribute"]: r for r in soft.cell(1, 0)["requirements"]}["tools"]["missing_any_of"] == ["bolt_driver", "welder"]


def test_task_without_requirements_fits_everyone():
    m = one_task({}, [{"capabilities": {}}, {"capabilities": {"payload_kg": 5}}])
    assert m.scores[:, 0].tolist() == [0.8, 0.8] and not m.undetermined.any()
    assert "any robot" in m.cell(0, 0)["reason"]


def test_undetermined_cells_keyword_fallback_and_decided_failures():
    robots = [
        {"capabilities": {"anchoring": True, "weight_kg": 9000}, "description": "heavy anchoring rig for storms"},
        {"capabilities": {"payload_kg": 10}, "description": "small survey drone"},
    ]
    m = one_task({}, robots, description="Anchor the modules placed today before the storm")
    assert m.undetermined[:, 0].all() and m.SOURCES[m.source[0, 0]] == "fallback"
    cell = m.cell(0, 0)
    assert cell["source"] == "fallback" and cell["rule"] == "keyword-match" and "fallback" in cell["reason"]
    [comp] = cell["undetermined"]
    assert comp["kind"] == "description" and set(comp["matched_keywords"]) >= {"anchor", "storm"}
    assert m.scores[0, 0] == pytest.approx(0.8) and m.scores[1, 0] == pytest.approx(0.5)
    assert [c.kind for c in m.components(1, 0)] == ["description"]
    # an undeclared requirement is undetermined, but a failing judged hard requirement decides the cell
    m2 = one_task({"karma": {"min": 3}, "payload_kg": {"min": 100}}, [{"capabilities": {"payload_kg": 200}},
                                                                      {"capabilities": {"payload_kg": 50}}])
    assert m2.undetermined[:, 0].tolist() == [True, False]
    assert m2.scores[1, 0] == 0 and m2.components(1, 0) == []
    assert m2.scores[0, 0] == pytest.approx((1.0 + 0.5) / 2)
    assert m2.undetermined_cells() == [(0, 0)]
    assert m2.components(0, 0)[0].attribute == "karma" and "not declared" in m2.components(0, 0)[0].reason


def test_undeclared_robot_capability_flags_cells_without_changing_scores():
    m = one_task({"payload_kg": {"min": 100}}, [{"capabilities": {"payload_kg": 200, "magic_wand": 3}},
                                                {"capabilities": {"payload_kg": 200}}])
    assert m.undetermined[:, 0].tolist() == [True, False]
    assert m.scores[0, 0] == m.scores[1, 0] == 1.0
    cell = m.cell(0, 0)
    assert cell["source"] == "fallback" and cell["undetermined"][0]["kind"] == "robot_capability"
    assert cell["undetermined"][0]["fit"] is None


def test_with_llm_scores_combines_and_validates():
    m = one_task({"karma": {"min": 3, "weight": 2}, "payload_kg": {"min": 100}},
                 [{"capabilities": {"payload_kg": 200}}, {"capabilities": {"payload_kg": 50}}])
    before = m.scores.copy()
    m2 = m.with_llm_scores({(0, 0): (0.9, {"model": "m", "rationale": "karmic", "cached": False})})
    assert m2.scores[0, 0] == pytest.approx((1.0 + 2 * 0.9) / 3)
    assert m2.cell(0, 0)["source"] == "llm" and m2.cell(0, 0)["rationale"] == "karmic"
    assert np.array_equal(m.scores, before)  # the original is unchanged
    assert m.with_llm_scores({(0, 0): (0.0, "no")}).scores[0, 0] == 0.0  # a hard component judged impossible
    for bad, needle in [({(1, 0): (0.5, "x")}, "not undetermined"), ({(0, 0): (1.5, "x")}, r"\[0, 1\]"),
                        ({(0, 0): (float("nan"), "x")}, r"\[0, 1\]"), ({(5, 0): (0.5, "x")}, "outside"),
                        ({(0, 0): 0.5}, "expected"), ({"cell": (0.5, "x")}, "not a cell"), ({(0, 0): (0.5, 3)}, "mapping")]:
        with pytest.raises(ValueError, match=needle):
            m.with_llm_scores(bad)


def test_vectorised_scores_match_the_cell_explanations():
    sc = load_scenario(synthetic_scenario(40, 60, requirements=8, seed=3))
    m = compute_suitability(sc)
    assert m.feasible.any()
    for i in range(0, 40, 3):
        for j in range(0, 60, 7):
            reqs = m.cell(i, j)["requirements"]
            if any(r["hard"] and not r["passed"] for r in reqs):
                assert m.scores[i, j] == 0
                assert m.hard_failures[i, j] == sum(r["hard"] and not r["passed"] for r in reqs)
            else:
                w = sum(r["weight"] for r in reqs)
                assert m.scores[i, j] == pytest.approx(sum(r["weight"] * r["fit"] for r in reqs) / w, abs=1e-4)


def test_to_json_and_given_matrices():
    m = compute_suitability(load_scenario(table1()))
    doc = m.to_json()
    assert set(doc) == {"robots", "tasks", "scores", "undetermined", "cells"}
    assert doc["scores"][2][1] == round(m.scores[2, 1], 4) and doc["cells"][1][0]["source"] == "rules"
    assert "cells" not in m.to_json(cells=False)
    g = SuitabilityMatrix.from_scores(["a", "b"], ["t"], np.array([[0.5], [0.0]]))
    assert g.cell(0, 0) == {"score": 0.5, "source": "given"} and g.feasible[:, 0].tolist() == [True, False]
    with pytest.raises(ValueError, match="shape"):
        SuitabilityMatrix.from_scores(["a"], ["t"], np.zeros((2, 1)))
    with pytest.raises(ValueError, match=r"\[0, 1\]"):
        SuitabilityMatrix.from_scores(["a"], ["t"], np.array([[1.2]]))
    with pytest.raises(ValueError, match="outside"):
        m.cell(3, 0)


def test_keywords_are_stemmed_and_filtered():
    assert keywords("Anchoring the anchored modules, before storms!") == {"anchor", "module", "storm"}
    assert keywords("a to of 42") == set()


def test_shortfall_sums_how_far_the_failed_hard_requirements_miss():
    m = one_task({"payload_kg": {"min": 400}, "reach_m": {"min": 2, "hard": False}, "karma": 3, "tools": ["welder"]}, [
        {"capabilities": {"payload_kg": 300, "reach_m": 1}},  # payload misses by 25 %, tools wholly; reach is soft
        {"capabilities": {"payload_kg": 400, "tools": ["welder"]}},  # meets every judged hard requirement
    ])
    assert m.hard_failures[:, 0].tolist() == [2, 0]
    assert m.shortfall([0, 1], [0]).tolist() == [[1.25], [0.0]]
    assert m.shortfall([1, 0], [0]).tolist() == [[0.0], [1.25]] and m.shortfall([], [0]).shape == (0, 1)
    assert SuitabilityMatrix.from_scores(["a"], ["t"], np.zeros((1, 1))).shortfall([0], [0]).tolist() == [[0.0]]
