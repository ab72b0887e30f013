"""The construction-scenario generator: valid, solvable, realistic, deterministic documents."""

from __future__ import annotations

import json
import math
import re
from pathlib import Path

import numpy as np
import pytest

from app.engine.archetypes import (
    ARCHETYPES,
    NUMBER_TRAITS,
    ROLE_ORDER,
    TASK_TYPES,
    TRAITS,
)
from app.engine.mapf.grid import Grid
from app.engine.profiles import (
    BooleanRequirement,
    NumberRequirement,
    OrdinalRequirement,
    Scenario,
    SetRequirement,
    UndeterminedRequirement,
    load_scenario,
)
from app.engine.scenarios import BUNDLED, LAYOUTS, ScenarioError, generate

DATA = Path(__file__).resolve().parents[2] / "app" / "engine" / "data"
BUILD_ORDER = ["site_survey", "level_ground", "transport_module", "place_floor_module", "place_wall_panel",
               "place_roof", "fasten_anchor", "weld_joint", "inspect"]


# ---------------------------------------------------------------- the check (suitability will replace it)


def meets(value, req) -> bool:
    """Whether a normalised capability meets one parsed hard requirement (missing: no)."""
    if value is None:
        return False
    if isinstance(req, NumberRequirement):
        return (req.min is None or value >= req.min) and (req.max is None or value <= req.max)
    if isinstance(req, OrdinalRequirement):
        return (req.min is None or value >= req.min) and (req.max is None or value <= req.max)
    if isinstance(req, SetRequirement):
        return req.all_of <= value and (not req.any_of or bool(req.any_of & value)) and not (req.none_of & value)
    if isinstance(req, BooleanRequirement):
        return value is req.equals
    raise AssertionError(f"the rules cannot judge {req}")


def capable(sc: Scenario) -> np.ndarray:
    """``capable[i, j]``: robot i meets every hard requirement of task j."""
    out = np.zeros((len(sc.robots), len(sc.tasks)), dtype=bool)
    for j, reqs in enumerate(sc.requirements):
        hard = [r for r in reqs.values() if r.hard]
        for i, caps in enumerate(sc.capabilities):
            out[i, j] = all(meets(caps.get(r.attribute), r) for r in hard)
    return out


def test_the_check_itself_judges_each_kind():
    sc = load_scenario({
        "site": {"name": "s", "width": 3, "height": 1},
        "robots": [{"name": "r", "start": [0, 0], "capabilities": {
            "payload_kg": 500, "terrain": "flat", "tools": ["gripper", "welder"], "anchoring": True}}],
        "tasks": [
            {"name": "ok", "location": [1, 0], "requirements": {
                "payload_kg": {"min": 500, "max": 500}, "terrain": {"min": "flat", "max": "flat"},
                "tools": {"all_of": ["gripper"], "any_of": ["welder", "x"], "none_of": ["drill"]},
                "anchoring": True, "reach_m": {"min": 9, "hard": False}}},
            {"name": "heavy", "location": [1, 0], "requirements": {"payload_kg": {"min": 500.1}}},
            {"name": "rough", "location": [1, 0], "requirements": {"terrain": {"min": "uneven"}}},
            {"name": "fixed", "location": [1, 0], "requirements": {"terrain": {"max": "fixed"}}},
            {"name": "tools", "location": [1, 0], "requirements": {"tools": {"none_of": ["welder"]}}},
            {"name": "any", "location": [1, 0], "requirements": {"tools": {"any_of": ["drill"]}}},
            {"name": "bool", "location": [1, 0], "requirements": {"anchoring": False}},
            {"name": "missing", "location": [1, 0], "requirements": {"reach_m": {"min": 1}}},
        ],
    })
    assert capable(sc)[0].tolist() == [True] + [False] * 7


# ---------------------------------------------------------------- structure


def check_document(doc: dict) -> Scenario:
    """Everything a generated document must satisfy, asserted; returns the parsed scenario."""
    sc = load_scenario(doc)  # names unique, cells in the grid and free, starts distinct, types, deps acyclic
    site = doc["site"]
    grid = Grid(site["width"], site["height"], [tuple(c) for c in site["obstacles"]])
    starts = [tuple(r["start"]) for r in doc["robots"]]
    assert len(set(starts)) == len(starts)
    cells = starts + [tuple(t["location"]) for t in doc["tasks"]]
    dist = grid.distances_from(grid.cell_id(cells[0]))
    assert all(dist[grid.cell_id(c)] >= 0 for c in cells), "a robot or task is cut off"
    assert doc["attributes"] == {}
    seen: set[str] = set()
    for task in doc["tasks"]:
        assert set(task["depends_on"]) <= seen, f"{task['name']} depends on a later task"
        seen.add(task["name"])
    for reqs in sc.requirements:
        assert not any(isinstance(r, UndeterminedRequirement) for r in reqs.values())
    return sc


def all_capable(doc: dict) -> np.ndarray:
    return capable(load_scenario(doc)).any(axis=0)


@pytest.mark.parametrize("layout", list(LAYOUTS))
@pytest.mark.parametrize("robots,tasks,seed", [(1, 1, 0), (2, 9, 1), (5, 17, 2), (20, 40, 3), (30, 60, 4)])
def test_documents_are_valid_and_solvable(layout, robots, tasks, seed):
    doc = generate(robots, tasks, seed, layout)
    sc = check_document(doc)
    assert (len(sc.robots), len(sc.tasks)) == (robots, tasks)
    assert all_capable(doc).all(), "a task nobody can do"


@pytest.mark.parametrize("layout", ["block", "campus"])
def test_hundreds_of_robots_and_a_thousand_tasks(layout):
    doc = generate(200, 1000, 11, layout, free_text_tasks=5)
    sc = check_document(doc)
    assert (len(sc.robots), len(sc.tasks)) == (200, 1000)
    ok = capable(sc).any(axis=0)
    assert ok.all()
    site = doc["site"]
    assert max(site["width"], site["height"]) <= 160
    assert len(site["obstacles"]) < 0.1 * site["width"] * site["height"]
    bays = int(re.search(r"in (\d+) bays", site["description"]).group(1))
    buildings = int(re.search(r"on (\d+) buildings?", site["description"]).group(1))
    assert buildings == (math.ceil(bays / 8) if layout == "campus" else 1)


def test_deterministic_per_seed_and_free_of_global_state():
    first = generate(25, 70, 5, "campus", free_text_tasks=3)
    np.random.seed(1)
    _ = generate(7, 9, 99)
    assert generate(25, 70, 5, "campus", free_text_tasks=3) == first
    assert generate(25, 70, 6, "campus", free_text_tasks=3) != first


def test_fleet_is_drawn_from_the_archetypes_in_range():
    doc = generate(120, 10, 8)
    types = [r["type"] for r in doc["robots"]]
    assert types[4] in ("survey_drone", "survey_rover")
    assert types[:7] == [types[4] if role == "survey" else role for role in ROLE_ORDER]
    assert {"mobile_crane", "mobile_manipulator", "module_transporter", "pushing_robot", "anchoring_robot", "welding_robot"} <= set(types)
    assert {"survey_drone", "survey_rover"} & set(types)
    for robot in doc["robots"]:
        arch = ARCHETYPES[robot["type"]]
        caps = robot["capabilities"]
        assert list(caps) == list(TRAITS)
        for attr in NUMBER_TRAITS:
            lo, hi, _ = arch.numbers[attr]
            assert lo <= caps[attr] <= hi, (robot["name"], attr, caps[attr])
        assert caps["terrain"] in dict(arch.terrain)
        assert set(arch.tools) <= set(caps["tools"]) <= set(arch.tools) | {n for n, _ in arch.tools_maybe}
        assert set(arch.sensors) <= set(caps["sensors"]) <= set(arch.sensors) | {n for n, _ in arch.sensors_maybe}
    names = [r["name"] for r in doc["robots"]]
    assert names[:3] == ["crane-01", "manip-01", "agv-01"]


def test_tasks_follow_the_build_sequence():
    doc = generate(30, 120, 3, storeys=2)
    by_name = {t["name"]: t for t in doc["tasks"]}

    def ancestors(name: str) -> set[str]:
        out, todo = set(), list(by_name[name]["depends_on"])
        while todo:
            n = todo.pop()
            if n not in out:
                out.add(n)
                todo += by_name[n]["depends_on"]
        return out

    assert {t["type"] for t in doc["tasks"]} == set(TASK_TYPES)
    for task in doc["tasks"]:
        for dep in task["depends_on"]:
            a, b = BUILD_ORDER.index(by_name[dep]["type"]), BUILD_ORDER.index(task["type"])
            assert a < b or (by_name[dep]["type"] == "fasten_anchor" and task["type"] == "place_floor_module"), (dep, task["name"])
    up = ancestors("Inspect M001")
    assert {"Site survey S1", "Fasten M001", "Place roof cassette M001", "Place wall panel M001-W1",
            "Place floor module M001", "Transport module M001"} <= up
    assert any(n.startswith("Level bay ") for n in up)
    upper = next(t for t in doc["tasks"] if t["type"] == "place_floor_module" and "storey 2" in t["description"])
    assert any(d.startswith("Fasten ") for d in upper["depends_on"])
    weld = next(t for t in doc["tasks"] if t["type"] == "weld_joint")
    assert len([d for d in weld["depends_on"] if d.startswith("Fasten ")]) == 2
    assert all(t["priority"] in range(-1000, 1001) and t["duration"] >= 1 for t in doc["tasks"])


def test_thresholds_come_from_the_site():
    doc = generate(40, 200, 21, storeys=3, wind_m_s=6.0)
    assert "Wind 6 m/s gusting 9 m/s" in doc["site"]["description"]
    lifts = [t for t in doc["tasks"] if t["type"] in ("place_floor_module", "place_roof")]
    hooks = {t["requirements"]["lift_height_m"]["min"] for t in lifts}
    assert max(hooks) >= 2 * 3.0 + 1.5, hooks  # the third storey
    assert all(t["requirements"]["max_wind_m_s"]["min"] <= 9.0 for t in lifts)
    assert sum(t["requirements"]["max_wind_m_s"]["min"] == 9.0 for t in lifts) > len(lifts) / 2
    assert all(t["requirements"]["reach_m"]["min"] >= 1.0 for t in lifts)
    # a module weighs the same when it is carried and when it is set (unless a witness clipped it)
    pairs = []
    for t in doc["tasks"]:
        if t["type"] == "transport_module":
            floor = next(f for f in doc["tasks"] if f["name"] == "Place floor module " + t["name"].split()[-1])
            carried, lifted = t["requirements"]["payload_kg"]["min"], floor["requirements"]["payload_kg"]["min"]
            assert f"({carried:g} kg)" in t["description"] and f"({lifted:g} kg)" in floor["description"]
            pairs.append(carried == lifted)
    assert len(pairs) > 20 and sum(pairs) >= 0.9 * len(pairs)


def test_cell_size_scales_the_site():
    coarse = generate(10, 40, 2, cell_size_m=4.0, storeys=1)
    fine = generate(10, 40, 2, cell_size_m=1.0, storeys=1)
    assert coarse["site"]["cell_size_m"] == 4.0 and fine["site"]["cell_size_m"] == 1.0
    assert fine["site"]["width"] * fine["site"]["height"] > 2 * coarse["site"]["width"] * coarse["site"]["height"]
    check_document(coarse)
    check_document(fine)


def test_walls_per_module():
    none = generate(10, 30, 4, walls_per_module=0)
    assert not any(t["type"] == "place_wall_panel" for t in none["tasks"])
    roof = next(t for t in none["tasks"] if t["type"] == "place_roof")
    assert roof["depends_on"] == [roof["name"].replace("Place roof cassette", "Place floor module")]
    four = generate(10, 30, 4, walls_per_module=4)
    assert sum(t["name"].startswith("Place wall panel M001-") for t in four["tasks"]) == 4


def test_small_fleets_leave_out_what_they_cannot_do():
    doc = generate(1, 10, 0)  # one crane: floors and roofs only
    assert doc["robots"][0]["type"] == "mobile_crane"
    assert {t["type"] for t in doc["tasks"]} <= {"place_floor_module", "place_roof", "place_wall_panel"}
    check_document(doc)
    assert all_capable(doc).all()
    by_name = {t["name"]: t for t in doc["tasks"]}
    assert by_name["Place floor module M001"]["depends_on"] == []  # survey, levelling and transport left out
    assert by_name["Place roof cassette M001"]["depends_on"] == ["Place wall panel M001-W1", "Place wall panel M001-W2"]
    assert "Fasten M001" not in by_name


def test_free_text_tasks_are_words_only():
    assert all(t["requirements"] for t in generate(10, 30, 1)["tasks"])  # off by default
    doc = generate(10, 30, 1, free_text_tasks=4)
    words = [t for t in doc["tasks"] if not t["requirements"]]
    assert len(words) == 4 and len(doc["tasks"]) == 30
    assert words[0]["type"] == "fasten_anchor" and "storm" in words[0]["description"]
    assert all(t["description"] and t["depends_on"] == [] for t in words)
    check_document(doc)
    all_words = generate(3, 2, 1, free_text_tasks=2)
    assert [t["requirements"] for t in all_words["tasks"]] == [{}, {}]


def test_infeasible_tasks_are_exactly_the_ones_asked_for():
    doc = generate(12, 40, 9, infeasible_tasks=5)
    ok = all_capable(doc)
    flagged = ["more" in t["description"] and "than any robot" in t["description"] for t in doc["tasks"]]
    assert (~ok).sum() == 5
    assert (~ok).tolist() == flagged


def test_bundled_demo_regenerates_identically():
    for filename, args in BUNDLED.items():
        on_disk = json.loads((DATA / filename).read_text(encoding="utf-8"))
        assert on_disk == json.loads(json.dumps(generate(**args)))
        sc = check_document(on_disk)
        assert 25 <= len(sc.robots) <= 35 and 50 <= len(sc.tasks) <= 70


# ---------------------------------------------------------------- wrong arguments


@pytest.mark.parametrize("kwargs,field", [
    ({"robots": 0}, "robots"), ({"robots": 5001}, "robots"), ({"robots": 2.5}, "robots"), ({"robots": True}, "robots"),
    ({"robots": "3"}, "robots"), ({"tasks": 0}, "tasks"), ({"tasks": 20001}, "tasks"), ({"tasks": None}, "tasks"),
    ({"seed": -1}, "seed"), ({"seed": "x"}, "seed"), ({"seed": 1.0}, "seed"), ({"layout": "moon"}, "layout"),
    ({"colour": "red"}, "colour"), ({"storeys": 0}, "storeys"), ({"storeys": 7}, "storeys"), ({"storeys": "2"}, "storeys"),
    ({"cell_size_m": 0.5}, "cell_size_m"), ({"cell_size_m": 5}, "cell_size_m"), ({"cell_size_m": math.nan}, "cell_size_m"),
    ({"cell_size_m": "2"}, "cell_size_m"), ({"walls_per_module": -1}, "walls_per_module"), ({"walls_per_module": 5}, "walls_per_module"),
    ({"wind_m_s": -1.0}, "wind_m_s"), ({"wind_m_s": 30}, "wind_m_s"), ({"free_text_tasks": 11}, "free_text_tasks"),
    ({"free_text_tasks": -1}, "free_text_tasks"), ({"infeasible_tasks": 11}, "infeasible_tasks"),
    ({"free_text_tasks": 6, "infeasible_tasks": 5}, "infeasible_tasks"), ({"name": ""}, "name"), ({"name": 3}, "name"),
])
def test_wrong_arguments_are_named(kwargs, field):
    args = {"robots": 5, "tasks": 10, "seed": 1, **kwargs}
    with pytest.raises(ScenarioError) as info:
        generate(**args)
    assert str(info.value).startswith(f"{field}:"), str(info.value)


def test_the_recorded_command_is_canonical():
    a = generate(5, 9, 1, name="north yard", cell_size_m=3, storeys=1)
    b = generate(5, 9, 1, storeys=1, cell_size_m=3.0, name="north yard", wind_m_s=None)
    assert a == b
    assert a["site"]["description"].endswith(
        "Generated by: hvbta scenario generate --robots 5 --tasks 9 --seed 1 --layout block --cell-size-m 3 --storeys 1 "
        "--name 'north yard'.")
