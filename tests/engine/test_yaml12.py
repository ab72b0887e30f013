"""``app.engine.yaml12``: scenario YAML means what the dashboard's js-yaml CORE_SCHEMA reads.

The expected values are the YAML 1.2 core schema's (spec section 10.3.2), which is what
``js-yaml.load(text, {schema: CORE_SCHEMA})`` gives for every scalar below.
"""

from __future__ import annotations

import json
import math

import pytest
import yaml
from click.testing import CliRunner

from app.cli import main
from app.cli.scenario import dumps_yaml
from app.engine import yaml12
from app.engine.mapf.instance import load_instance
from app.engine.profiles import load_scenario, read_scenario_file
from app.engine.scenarios import generate

CORE = [  # (plain scalar, YAML 1.2 core value, what PyYAML's YAML 1.1 safe_load made of it)
    ("NO", "NO", False),
    ("yes", "yes", True),
    ("on", "on", True),
    ("off", "off", False),
    ("2024-05-01", "2024-05-01", None),  # a datetime.date in 1.1
    ("1:30", "1:30", 90),  # base 60 in 1.1
    ("0o17", 15, "0o17"),
    ("0x1f", 31, 31),
    ("012", 12, 10),  # octal in 1.1
    ("1e3", 1000.0, "1e3"),
    ("1.5E+3", 1500.0, 1500.0),
    ("+.5", 0.5, "+.5"),
    (".inf", math.inf, math.inf),
    ("-.Inf", -math.inf, -math.inf),
    ("~", None, None),
    ("Null", None, None),
    ("", None, None),
    ("True", True, True),
    ("FALSE", False, False),
    ("tRUE", "tRUE", "tRUE"),
    ("<<", "<<", None),  # a merge key in 1.1
    ("1_000", "1_000", 1000),
    ("0o8", "0o8", "0o8"),
]


@pytest.mark.parametrize("text,expected,yaml11", CORE, ids=[c[0] or "empty" for c in CORE])
def test_plain_scalars_resolve_by_the_yaml_1_2_core_schema(text, expected, yaml11):
    value = yaml12.load(f"v: {text}\n")["v"]
    assert type(value) is type(expected) and value == expected
    if yaml11 is not None and text != "<<":
        assert yaml.safe_load(f"v: {text}\n")["v"] == yaml11  # what the CLI used to read


def test_nan_and_quoted_scalars():
    assert math.isnan(yaml12.load("v: .NaN")["v"])
    assert yaml12.load("v: 'NO'\nw: \"1:30\"\nx: !!str 12") == {"v": "NO", "w": "1:30", "x": "12"}


def test_a_document_with_every_kind_of_scalar():
    text = """
site: {name: NO, description: 2024-05-01}
robots:
- {name: yes, duration: 1:30, count: 0o17, mask: 0x1f, big: 1e3, far: .inf, none: ~, ok: True}
<<: {merged: 1}
"""
    assert yaml12.load(text) == {
        "site": {"name": "NO", "description": "2024-05-01"},
        "robots": [{"name": "yes", "duration": "1:30", "count": 15, "mask": 31, "big": 1000.0,
                    "far": math.inf, "none": None, "ok": True}],
        "<<": {"merged": 1},  # no merge keys: js-yaml's CORE_SCHEMA has none either
    }


def test_dump_quotes_what_either_yaml_version_would_misread():
    tricky = {text: text for text, _, _ in CORE}
    tricky.update({"y": "n", "plain": "crane-01", "n": [1, 2.5, 1e17, math.inf, None, True]})
    text = yaml12.dump(tricky, sort_keys=False)
    assert yaml12.load(text) == tricky
    assert yaml.safe_load(text) == tricky
    assert "plain: crane-01" in text


SCENARIO = """
site: {name: 2024-05-01, width: 6, height: 4, description: 1:30}
robots:
- {name: NO, start: [0, 0], capabilities: {payload_kg: 500}}
- {name: on, start: [5, 3], capabilities: {payload_kg: 0x1f}}
tasks:
- {name: yes, location: [3, 2], duration: 3, requirements: {payload_kg: {min: 1e2}}}
"""


def test_a_scenario_file_reads_names_and_descriptions_as_strings(tmp_path):
    path = tmp_path / "site.yaml"
    path.write_text(SCENARIO)
    scenario = read_scenario_file(path)
    assert scenario.site.name == "2024-05-01" and scenario.site.description == "1:30"
    assert [r.name for r in scenario.robots] == ["NO", "on"] and [t.name for t in scenario.tasks] == ["yes"]
    assert scenario.robots[1].capabilities == {"payload_kg": 31}
    assert scenario.tasks[0].requirements == {"payload_kg": {"min": 100.0}}
    with pytest.raises(ValueError, match="site.name"):  # what YAML 1.1 made of it: a date, 90, False, True
        load_scenario(yaml.safe_load(SCENARIO))


def test_mapf_instance_agent_names_are_strings(tmp_path):
    path = tmp_path / "i.yaml"
    path.write_text("map: {dimensions: [3, 1], obstacles: []}\n"
                    "agents:\n- {name: NO, start: [0, 0], goal: [2, 0]}\n- {name: 1:30, start: [2, 0], goal: [1, 0]}\n")
    assert load_instance(path).names == ["NO", "1:30"]


def test_a_generated_scenario_round_trips_through_yaml(tmp_path):
    doc = generate(12, 30, 5, "campus", free_text_tasks=3, name="NO")
    doc["robots"][0]["name"] = "yes"
    doc["robots"][1]["description"] = "2024-05-01"
    doc["tasks"][0]["name"] = "1:30"
    doc["tasks"][1]["description"] = "1e3"
    text = dumps_yaml(doc)
    assert yaml12.load(text) == json.loads(json.dumps(doc))
    assert yaml.safe_load(text) == json.loads(json.dumps(doc))


def test_hvbta_scenario_generate_yaml_reads_back_as_its_json(tmp_path):
    args = ["scenario", "generate", "--robots", "9", "--tasks", "20", "--seed", "4", "--name", "2024-05-01"]
    runner = CliRunner()
    out = tmp_path / "x.yaml"
    assert runner.invoke(main, [*args, "--out", str(out)], catch_exceptions=False).exit_code == 0
    as_json = runner.invoke(main, args, catch_exceptions=False)
    assert yaml12.load(out.read_text()) == json.loads(as_json.stdout)
    assert read_scenario_file(out).site.name == "2024-05-01"
