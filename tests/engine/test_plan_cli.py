"""`hvbta plan`: the paper's Table I end to end, the output forms, and a wrong version of every input."""

from __future__ import annotations

import json

import pytest
import yaml
from click.testing import CliRunner

from app.cli import main
from app.engine.mapf.grid import Grid
from app.engine.mapf.validate import validate_paths
from app.engine.pipeline import PlanOptions, run_plan
from app.engine.profiles import load_scenario, read_scenario_file
from tests.conftest import TABLE_1
from tests.engine.test_pipeline import CORRIDOR_DEADLOCK, check_plan, strip_timing


@pytest.fixture()
def runner() -> CliRunner:
    return CliRunner()  # click ≥ 8.2: stdout and stderr apart


def test_table_1_through_hvbta_plan(runner):
    out = runner.invoke(main, ["plan", str(TABLE_1)])
    assert out.exit_code == 0, out.output + out.stderr
    doc = json.loads(out.stdout)
    sc = read_scenario_file(str(TABLE_1))
    check_plan(doc, sc)  # joined paths pass the validator, schedule consistent
    assert doc["assignment"] == {"A": ["Place Wall Panel"], "C": ["Transport Module"]}
    assert doc["unassigned_robots"][0]["robot"] == "B"
    assert doc["unassigned_robots"][0]["reason"].startswith(
        "meets no task's requirements (closest: 'Place Wall Panel': fails payload_kg 100 kg, needs ≥ 400 kg")
    assert {s["task"]: s["robot"] for s in doc["schedule"]} == {"Place Wall Panel": "A", "Transport Module": "C"}
    paths = {name: [(x, y) for x, y, _ in p] for name, p in doc["paths"].items()}
    grid = Grid.from_site(sc.site)
    v = validate_paths(grid, [r.start for r in sc.robots], [paths[r.name][-1] for r in sc.robots],
                       [paths[r.name] for r in sc.robots])
    assert v.ok and paths["A"][-1] == (8, 5) and paths["C"][-1] == (3, 6) and paths["B"] == [(0, 7)]
    # the CLI's document is run_plan's to_json(), nothing added or left out
    same = run_plan(sc, PlanOptions()).to_json()
    assert strip_timing(doc) == strip_timing(json.loads(json.dumps(same)))


def test_options_reach_the_plan_and_table_yaml_out_work(runner, tmp_path):
    path = tmp_path / "t1.yaml"
    path.write_text(yaml.safe_dump(json.loads(TABLE_1.read_text())))
    target = tmp_path / "plan.json"
    out = runner.invoke(main, ["plan", str(path), "--schedule", "rounds", "--method", "borda", "--planner", "ecbs",
                               "--w", "1.5", "--time-limit", "7", "--seed", "3", "--no-llm", "--no-ecbs-fallback",
                               "--no-cells", "--out", str(target)])
    assert out.exit_code == 0 and out.stdout == ""
    doc = json.loads(target.read_text())
    o = doc["options"]
    assert (o["method"], o["planner"], o["w"], o["time_limit_s"], o["seed"], o["llm"], o["fallback_to_ecbs"]) == \
        ("borda", "ecbs", 1.5, 7.0, 3, False, False)
    assert doc["votes"]["method"] == "borda" and doc["metrics"]["search"]["rounds"][0]["algo"] == "ecbs"
    assert "cells" not in doc["suitability"] and doc["options"]["explain_cells"] is False
    out = runner.invoke(main, ["plan", str(TABLE_1), "--format", "table", "--schedule", "rounds"])
    assert out.exit_code == 0
    text = out.stdout
    assert text.startswith("Plan succeeded: 1 round(s)")
    assert "Place Wall Panel" in text and "B: meets no task's requirements" in text and "optimal" in text


def test_the_continuous_schedule_options_and_table(runner, tmp_path):
    target = tmp_path / "plan.json"
    out = runner.invoke(main, ["plan", str(TABLE_1), "--coordination", "prioritized", "--schedule-time-limit", "5",
                               "--method", "condorcet", "--out", str(target)])
    assert out.exit_code == 0, out.stderr
    doc = json.loads(target.read_text())
    assert (doc["options"]["schedule"], doc["options"]["coordination"], doc["options"]["schedule_time_limit_s"]) == \
        ("continuous", "prioritized", 5.0)
    assert doc["metrics"]["schedule_mode"] == "continuous" and doc["metrics"]["search"]["mode"] == "prioritized"
    assert doc["votes"]["rounds"][0]["decided_by"] == "condorcet"
    out = runner.invoke(main, ["plan", str(TABLE_1), "--format", "table"])
    assert out.exit_code == 0
    text = out.stdout
    assert text.startswith("Plan succeeded: continuous schedule, makespan 17 (lower bound 17")
    assert "Candidate schedules" in text and "ranking" in text and " chose #" in text
    assert "agreement 100% (6 of 6 methods rank the winner first or tied first)" in text
    for bad, needle in ((["--schedule", "waves"], "Invalid value for '--schedule'"),
                        (["--coordination", "chaos"], "Invalid value for '--coordination'"),
                        (["--schedule-time-limit", "0"], "--schedule-time-limit: Input should be greater than 0"),
                        (["--schedule-time-limit", "inf"], "--schedule-time-limit: Input should be a finite number")):
        out = runner.invoke(main, ["plan", str(TABLE_1), *bad])
        assert out.exit_code == 2 and needle in out.stderr, (bad, out.stderr)


def test_the_default_time_limit_comes_from_the_settings(runner, monkeypatch):
    from app.config import get_settings

    monkeypatch.setenv("HVBTA_PLAN_TIME_LIMIT_SECONDS", "12.5")
    get_settings.cache_clear()
    try:
        out = runner.invoke(main, ["plan", str(TABLE_1)])
    finally:
        get_settings.cache_clear()
    assert json.loads(out.stdout)["options"]["time_limit_s"] == 12.5


def test_a_failed_plan_exits_1_with_the_document_and_the_reason(runner, tmp_path):
    path = tmp_path / "deadlock.json"
    path.write_text(json.dumps(CORRIDOR_DEADLOCK))
    out = runner.invoke(main, ["plan", str(path), "--time-limit", "0.2", "--schedule", "rounds"])
    assert out.exit_code == 1
    doc = json.loads(out.stdout)
    assert doc["status"] == "failed" and doc["error"]["round"] == 0
    assert "plan failed: round 0: no collision-free paths" in out.stderr
    out = runner.invoke(main, ["plan", str(path), "--time-limit", "0.2", "--format", "table", "--schedule", "rounds"])
    assert out.exit_code == 1 and out.stdout.startswith("Plan FAILED: round 0")
    # the continuous schedule: the joint search gives up within its share, the prioritized
    # fallback sees that B cannot make way in the dead end
    out = runner.invoke(main, ["plan", str(path), "--time-limit", "1"])
    assert out.exit_code == 1
    doc = json.loads(out.stdout)
    assert doc["status"] == "failed" and doc["error"]["kind"] == "stuck" and doc["error"]["robot"] == "B"
    assert doc["schedule"] == [] and doc["paths"] == {}
    assert "plan failed: step 0: robot 'B' at [1, 0] must make way" in out.stderr


@pytest.mark.parametrize(("args", "needle"), [
    (["--method", "dictator"], "Invalid value for '--method'"),
    (["--planner", "astar"], "Invalid value for '--planner'"),
    (["--w", "0.5"], "--w: Input should be greater than or equal to 1"),
    (["--w", "inf"], "--w: Input should be a finite number"),
    (["--w", "x"], "Invalid value for '--w'"),
    (["--time-limit", "0"], "--time-limit: Input should be greater than 0"),
    (["--time-limit", "-3"], "--time-limit: Input should be greater than 0"),
    (["--time-limit", "nan"], "--time-limit: Input should be a finite number"),
    (["--seed", "x"], "Invalid value for '--seed'"),
    (["--format", "xml"], "Invalid value for '--format'"),
    (["--out", "/"], "Invalid value for '--out'"),
    (["--no-llm=yes"], "does not take a value"),
    (["--no-cells=1"], "does not take a value"),
    (["--no-ecbs-fallback=no"], "does not take a value"),
])
def test_plan_rejects_bad_options(runner, args, needle, tmp_path):
    out = runner.invoke(main, ["plan", str(TABLE_1), *args])
    assert out.exit_code == 2, out.stdout
    assert needle in out.stderr and out.stdout == ""


def test_plan_rejects_bad_scenario_files_and_writes_nothing(runner, tmp_path):
    target = tmp_path / "out.json"
    out = runner.invoke(main, ["plan", str(tmp_path / "missing.json"), "--out", str(target)])
    assert out.exit_code == 2 and "does not exist" in out.stderr
    broken = tmp_path / "broken.json"
    broken.write_text("{not json")
    out = runner.invoke(main, ["plan", str(broken), "--out", str(target)])
    assert out.exit_code == 2 and "Invalid value for SCENARIO" in out.stderr and "broken.json" in out.stderr
    listy = tmp_path / "list.yaml"
    listy.write_text("- 1\n- 2\n")
    out = runner.invoke(main, ["plan", str(listy)])
    assert out.exit_code == 2 and "a scenario is a mapping" in out.stderr
    bad = json.loads(TABLE_1.read_text())
    bad["robots"][1]["start"] = [40, 2]
    path = tmp_path / "bad.json"
    path.write_text(json.dumps(bad))
    out = runner.invoke(main, ["plan", str(path), "--out", str(target)])
    assert out.exit_code == 2 and "robots[1].start" in out.stderr and "outside the 12×8 grid" in out.stderr
    assert not target.exists()
    load_scenario(json.loads(TABLE_1.read_text()))  # the original is fine


def test_plan_refuses_an_out_in_a_missing_directory_before_planning(runner, tmp_path, monkeypatch):
    import app.cli.plan as plan_cli

    monkeypatch.setattr(plan_cli, "run_plan", lambda *a, **k: pytest.fail("planned although --out cannot be written"))
    out = runner.invoke(main, ["plan", str(TABLE_1), "--no-llm", "--out", str(tmp_path / "nowhere" / "plan.json")])
    assert out.exit_code == 2 and "'--out'" in out.stderr and "does not exist" in out.stderr and out.stdout == ""
    assert not (tmp_path / "nowhere").exists()
