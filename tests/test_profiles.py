"""The scenario schema: typed profiles, requirements and whole-document validation."""

from __future__ import annotations

import json

import pytest
from pydantic import ValidationError

from app.engine.profiles import (
    NumberRequirement,
    OrdinalRequirement,
    SetRequirement,
    UndeterminedRequirement,
    dependency_cycle,
    format_errors,
    load_scenario,
)
from tests.conftest import TABLE_1


def table1() -> dict:
    return json.loads(TABLE_1.read_text())


def errors_of(doc: dict) -> list[dict[str, str]]:
    with pytest.raises(ValidationError) as info:
        load_scenario(doc)
    return format_errors(info.value)


def test_table1_parses_with_typed_profiles():
    sc = load_scenario(table1())
    assert [r.name for r in sc.robots] == ["A", "B", "C"]
    assert sc.capabilities[0] == {"payload_kg": 500.0, "terrain": 1, "reach_m": 2.0}
    req = sc.requirements[1]
    assert req["payload_kg"] == NumberRequirement("payload_kg", 300.0, None, "kg")
    assert req["terrain"] == OrdinalRequirement("terrain", 2, None, ("fixed", "flat", "uneven"))


def test_units_convert_and_unknown_units_are_named():
    doc = table1()
    doc["robots"][0]["capabilities"]["payload_kg"] = "0.5 t"
    doc["tasks"][0]["requirements"]["reach_m"] = {"min": "180 cm", "hard": False, "weight": 2}
    sc = load_scenario(doc)
    assert sc.capabilities[0]["payload_kg"] == pytest.approx(500.0)
    assert sc.requirements[0]["reach_m"] == NumberRequirement("reach_m", pytest.approx(1.8), None, "m", False, 2.0)
    doc["robots"][2]["capabilities"]["reach_m"] = "2.8 parsecs"
    errs = errors_of(doc)
    assert errs[0]["field"] == "robots[2].capabilities.reach_m"
    assert "robot 'C'" in errs[0]["message"] and "parsecs" in errs[0]["message"]
    doc = table1()
    doc["tasks"][0]["requirements"]["payload_kg"] = {"min": "3 m"}
    errs = errors_of(doc)
    assert errs[0]["field"] == "tasks[0].requirements.payload_kg"
    assert "cannot convert m (length) to kg (mass)" in errs[0]["message"]


def test_sets_booleans_and_undetermined():
    doc = table1()
    doc["robots"][0]["capabilities"].update(tools=["Gripper", "welder"], anchoring=True, magic_wand=3)
    doc["tasks"][0]["requirements"].update(
        tools={"any_of": ["welder", "bolt_driver"], "none_of": ["torch"]}, anchoring=True, karma={"min": 3}
    )
    sc = load_scenario(doc)
    assert sc.capabilities[0]["tools"] == frozenset({"gripper", "welder"})
    assert sc.capabilities[0]["magic_wand"] == 3  # undeclared: kept as given
    reqs = sc.requirements[0]
    assert reqs["tools"] == SetRequirement("tools", any_of=frozenset({"welder", "bolt_driver"}), none_of=frozenset({"torch"}))
    assert isinstance(reqs["karma"], UndeterminedRequirement) and "not declared" in reqs["karma"].reason


@pytest.mark.parametrize(
    ("mutate", "field", "needle"),
    [
        (lambda d: d["robots"][1].update(start=[5, 3]), "robots[1].start", "obstacle"),
        (lambda d: d["robots"][1].update(start=[12, 0]), "robots[1].start", "outside"),
        (lambda d: d["robots"][1].update(start=[0, 0]), "robots[1].start", "taken by robot 'A'"),
        (lambda d: d["robots"][1].update(name="A"), "robots[1].name", "used twice"),
        (lambda d: d["tasks"][1].update(location=[5, 4]), "tasks[1].location", "obstacle"),
        (lambda d: d["tasks"][1].update(depends_on=["Nope"]), "tasks[1].depends_on[0]", "'Nope'"),
        (lambda d: d["tasks"][0]["requirements"].update(terrain={"min": "lava"}), "tasks[0].requirements.terrain", "levels"),
        (lambda d: d["tasks"][0]["requirements"].update(reach_m={"mn": 2}), "tasks[0].requirements.reach_m", "unknown key 'mn'"),
        (lambda d: d["tasks"][0]["requirements"].update(reach_m={"min": 3, "max": 2}), "tasks[0].requirements.reach_m", "greater than max"),
        (lambda d: d["tasks"][0]["requirements"].update(reach_m={"min": 2, "weight": 0}), "tasks[0].requirements.reach_m", "weight"),
        (lambda d: d["attributes"].update(colour={"kind": "rainbow"}), "attributes", "unknown kind 'rainbow'"),
        (lambda d: d["site"].update(width=5000), "site.width", "limit 2048"),
        (lambda d: d["site"].update(step_s=-2), "site.step_s", "greater than 0"),
        (lambda d: d["site"].update(step_s=float("nan")), "site.step_s", "finite"),
        # physically impossible quantities, and declared ranges
        (lambda d: d["robots"][0]["capabilities"].update(payload_kg=-500), "robots[0].capabilities.payload_kg",
         "robot 'A': payload_kg: -500 kg is impossible: must be ≥ 0 kg"),
        (lambda d: d["robots"][1]["capabilities"].update(reach_m=-3), "robots[1].capabilities.reach_m",
         "-3 m is impossible: must be ≥ 0 m"),
        (lambda d: d["robots"][2]["capabilities"].update(speed_m_s="-1 km/h"), "robots[2].capabilities.speed_m_s",
         "-0.277778 m/s is impossible: must be ≥ 0 m/s"),
        (lambda d: d["robots"][0]["capabilities"].update(payload_kg="-0.5 t"), "robots[0].capabilities.payload_kg",
         "-500 kg is impossible"),
        (lambda d: d["tasks"][0]["requirements"].update(payload_kg={"min": -100}), "tasks[0].requirements.payload_kg",
         "task 'Place Wall Panel': payload_kg: min -100 kg is impossible: must be ≥ 0 kg"),
        (lambda d: d["tasks"][1]["requirements"].update(precision_mm={"max": -1, "hard": False}), "tasks[1].requirements.precision_mm",
         "max -1 mm is impossible: must be ≥ 0 mm"),
        (lambda d: d["tasks"][1]["requirements"].update(reach_m=-2), "tasks[1].requirements.reach_m", "min -2 m is impossible"),
        (lambda d: (d["attributes"].update(lift_t={"kind": "number", "unit": "t", "min": 0, "max": 40}),
                    d["robots"][0]["capabilities"].update(lift_t="50000 kg")), "robots[0].capabilities.lift_t",
         "50 t is impossible: must be ≤ 40 t"),
        (lambda d: (d["attributes"].update(lift_t={"kind": "number", "unit": "t", "max": 40}),
                    d["tasks"][0]["requirements"].update(lift_t={"min": 41})), "tasks[0].requirements.lift_t",
         "min 41 t is impossible: must be ≤ 40 t"),
        (lambda d: d["attributes"].update(lift_t={"kind": "number", "min": 5, "max": 1}), "attributes.lift_t.number",
         "min 5 is greater than max 1"),
        (lambda d: d["attributes"].update(lift_t={"kind": "number", "min": float("nan")}), "attributes.lift_t.number.min",
         "finite"),
        (lambda d: d["attributes"].update(lift_t={"kind": "number", "max": "heavy"}), "attributes.lift_t.number.max",
         "valid number"),
    ],
)
def test_bad_documents_name_the_field(mutate, field, needle):
    doc = table1()
    mutate(doc)
    errs = errors_of(doc)
    assert any(e["field"] == field and needle in e["message"] for e in errs), errs


def test_dependency_cycle_is_named():
    doc = table1()
    doc["tasks"][0]["depends_on"] = ["Transport Module"]
    doc["tasks"][1]["depends_on"] = ["Place Wall Panel"]
    errs = errors_of(doc)
    assert any("dependency cycle: Place Wall Panel → Transport Module → Place Wall Panel" in e["message"] for e in errs)
    assert dependency_cycle({"a": ["b"], "b": ["c"], "c": []}) is None


def test_site_from_movingai_map():
    text = "type octile\nheight 2\nwidth 3\nmap\n.@.\nGT.\n"
    sc = load_scenario({"site": {"name": "m", "map": text}})
    assert (sc.site.width, sc.site.height) == (3, 2)
    assert sorted(sc.site.obstacles) == [(1, 0), (1, 1)]
    with pytest.raises(ValidationError, match="row 1"):
        load_scenario({"site": {"name": "m", "map": "type octile\nheight 2\nwidth 3\nmap\n...\n.\n"}})


def test_read_scenario_file_takes_str_and_path_json_and_yaml(tmp_path):
    import yaml

    from app.engine.profiles import read_scenario_file

    assert read_scenario_file(TABLE_1).site.name == read_scenario_file(str(TABLE_1)).site.name
    doc = json.loads(TABLE_1.read_text())
    upper = tmp_path / "TABLE.YML"
    upper.write_text(yaml.safe_dump(doc))
    assert [r.name for r in read_scenario_file(upper).robots] == [r["name"] for r in doc["robots"]]
    listy = tmp_path / "list.yaml"
    listy.write_text("- 1\n")
    with pytest.raises(ValueError, match="list.yaml: a scenario is a mapping"):
        read_scenario_file(listy)


def test_the_step_length_is_optional_and_kept():
    doc = table1()
    assert load_scenario(doc).site.step_s is None
    doc["site"]["step_s"] = 2.5
    sc = load_scenario(doc)
    assert sc.site.step_s == 2.5 and load_scenario(sc.document()).site.step_s == 2.5


def test_quantities_at_their_bounds_pass_and_a_redeclared_attribute_has_its_own_range():
    doc = table1()
    doc["robots"][0]["capabilities"].update(payload_kg=0, speed_m_s="0 km/h")
    doc["tasks"][0]["requirements"].update(payload_kg={"min": 0, "max": "1 t"})
    sc = load_scenario(doc)
    assert sc.capabilities[0]["payload_kg"] == 0 and sc.requirements[0]["payload_kg"] == NumberRequirement("payload_kg", 0, 1000, "kg")
    doc["attributes"]["depth_m"] = {"kind": "number", "min": -30, "max": 0, "description": "below ground"}
    doc["robots"][0]["capabilities"]["depth_m"] = -12.5
    assert load_scenario(doc).capabilities[0]["depth_m"] == -12.5
    doc["attributes"]["payload_kg"] = {"kind": "number", "unit": "kg"}  # a declaration replaces the default, range included
    doc["robots"][0]["capabilities"]["payload_kg"] = -5
    assert load_scenario(doc).capabilities[0]["payload_kg"] == -5
    assert load_scenario(load_scenario(doc).document()).capabilities[0]["depth_m"] == -12.5  # the export keeps the range


def test_hvbta_plan_refuses_an_impossible_quantity_naming_the_field(tmp_path):
    from click.testing import CliRunner

    from app.cli import main

    doc = table1()
    doc["robots"][2]["capabilities"]["payload_kg"] = -500
    path = tmp_path / "negative.json"
    path.write_text(json.dumps(doc))
    out = CliRunner().invoke(main, ["plan", str(path)])
    assert out.exit_code == 2 and out.stdout == ""
    assert "robots[2].capabilities.payload_kg" in out.stderr and "-500 kg is impossible: must be ≥ 0 kg" in out.stderr
