"""``hvbta mapf solve|check`` and ``hvbta bench mapf``: outputs, exit codes, bad input."""

from __future__ import annotations

import json

import pytest
import yaml
from click.testing import CliRunner

from app.cli import main

POCKET = """
map: {dimensions: [10, 2], obstacles: [[0,0],[1,0],[2,0],[3,0],[4,0],[6,0],[7,0],[8,0],[9,0]]}
agents:
- {name: left, start: [0, 1], goal: [9, 1]}
- {name: right, start: [9, 1], goal: [0, 1]}
"""
NO_ROOM = """
map: {dimensions: [6, 1], obstacles: []}
agents:
- {name: a, start: [0, 0], goal: [5, 0]}
- {name: b, start: [5, 0], goal: [0, 0]}
"""
SPLIT = """
map: {dimensions: [5, 3], obstacles: [[2, 0], [2, 1], [2, 2]]}
agents:
- {name: a, start: [0, 0], goal: [4, 2]}
"""


@pytest.fixture
def files(tmp_path):
    out = {}
    for name, text in (("pocket", POCKET), ("no_room", NO_ROOM), ("split", SPLIT)):
        path = tmp_path / f"{name}.yaml"
        path.write_text(text)
        out[name] = str(path)
    out["dir"] = tmp_path
    return out


def run(*args):
    return CliRunner().invoke(main, [str(a) for a in args], catch_exceptions=False)


def test_solve_prints_the_result_and_writes_a_schedule_that_check_accepts(files):
    schedule = files["dir"] / "out.yaml"
    res = run("mapf", "solve", files["pocket"], "--time-limit", 10, "--schedule", schedule)
    assert res.exit_code == 0, res.output
    data = json.loads(res.output)
    assert data["status"] == "optimal" and data["sum_of_costs"] == 20 and data["makespan"] > 0
    assert data["runtime_s"] >= 0 and data["stats"]["high_level_expanded"] >= 1
    doc = yaml.safe_load(schedule.read_text())
    assert doc["statistics"]["cost"] == 20 and set(doc["schedule"]) == {"left", "right"}
    res = run("mapf", "check", files["pocket"], schedule)
    assert res.exit_code == 0 and "valid: 2 agents, sum of costs 20" in res.output


def test_solve_yaml_format_and_ecbs(files):
    res = run("mapf", "solve", files["pocket"], "--algo", "ecbs", "--w", 1.5, "--format", "yaml", "--quiet")
    assert res.exit_code == 0, res.output
    data = yaml.safe_load(res.output)
    assert data["status"] == "bounded" and data["sum_of_costs"] <= 1.5 * data["lower_bound"] and data["w"] == 1.5


def test_solve_options_switch_improvements(files):
    res = run("mapf", "solve", files["pocket"], "--option", "heuristic=cg", "--option", "bypass=false")
    assert res.exit_code == 0, res.output
    assert json.loads(res.output)["stats"]["options"]["heuristic"] == "cg"
    assert json.loads(res.output)["stats"]["options"]["bypass"] is False


def test_solve_shared_movingai_instance(shared_data):
    d = shared_data / "mapf/movingai"
    res = run("mapf", "solve", d / "random-32-32-10.map", "--scen", d / "random-32-32-10-random-1.scen", "--agents", 20)
    assert res.exit_code == 0, res.output
    assert json.loads(res.output)["sum_of_costs"] == 474  # reference.csv


def test_timeout_and_infeasible_exit_codes(files):
    res = run("mapf", "solve", files["no_room"], "--node-limit", 5)
    assert res.exit_code == 3
    data = json.loads(res.output)
    assert data["status"] == "timeout" and data["stopped_by"] == "node_limit" and data["lower_bound"] >= 10
    res = run("mapf", "solve", files["split"])
    assert res.exit_code == 4
    data = json.loads(res.output)
    assert data["status"] == "infeasible" and data["agent"] == "a" and data["cell"] == [4, 2]


@pytest.mark.parametrize(
    "args, match",
    [
        (["--algo", "astar"], "--algo"),
        (["--w", "0.5"], "--w"),
        (["--time-limit", "0"], "--time-limit"),
        (["--node-limit", "0"], "--node-limit"),
        (["--agents", "0"], "--agents"),
        (["--agents", "5"], "agents: 5 asked for"),
        (["--option", "heuristic"], "NAME=VALUE"),
        (["--option", "heuristic=best"], "options.heuristic"),
        (["--option", "speed=11"], "options.speed: unknown option"),
        (["--algo", "ecbs", "--option", "heuristic=cg"], "cbs only"),
        (["--format", "xml"], "--format"),
        (["--scen", "x.scen"], "--scen goes with a MovingAI .map"),
    ],
)
def test_solve_rejects_bad_options(files, args, match):
    res = CliRunner().invoke(main, ["mapf", "solve", files["pocket"], *args])
    assert res.exit_code == 2, res.output
    assert match in res.output


def test_solve_rejects_bad_files(files, tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text("map: {dimensions: [4, 3]}\nagents: [{start: [0, 0], goal: [7, 7]}]\n")
    for path, match in ((bad, "outside"), (tmp_path / "none.yaml", "cannot be read"), (tmp_path / "x.map", "cannot be read")):
        res = CliRunner().invoke(main, ["mapf", "solve", str(path)])
        assert res.exit_code == 2 and match in res.output, res.output


def test_check_reports_problems(files):
    good = files["dir"] / "good.yaml"
    assert run("mapf", "solve", files["pocket"], "--schedule", good).exit_code == 0
    doc = yaml.safe_load(good.read_text())
    # make the two agents pass through each other: teleport "right" onto "left"'s path
    doc["schedule"]["right"] = [{"x": 9 - t, "y": 1, "t": t} for t in range(10)]
    doc["schedule"]["left"] = [{"x": t, "y": 1, "t": t} for t in range(10)]
    broken = files["dir"] / "broken.json"
    broken.write_text(json.dumps(doc))
    res = run("mapf", "check", files["pocket"], broken)
    assert res.exit_code == 1 and "invalid" in res.output and "conflict" in res.output
    res = run("mapf", "check", files["pocket"], broken, "--format", "json")
    assert res.exit_code == 1 and json.loads(res.output)["valid"] is False
    del doc["schedule"]["right"]
    doc["schedule"]["stranger"] = doc["schedule"]["left"]
    broken.write_text(json.dumps(doc))
    res = run("mapf", "check", files["pocket"], broken)
    assert res.exit_code == 1 and "no path for agent right" in res.output and "stranger" in res.output


@pytest.mark.parametrize(
    "content, match",
    [
        ("schedule: [1, 2]", "expected a mapping"),
        ("schedule: {left: [{x: 0, y: 1, t: 1}]}", "t is 1"),
        ("schedule: {left: [{x: 0, y: 1, t: 0}", "not valid YAML"),
    ],
)
def test_check_rejects_malformed_schedules(files, content, match):
    path = files["dir"] / "s.yaml"
    path.write_text(content)
    res = CliRunner().invoke(main, ["mapf", "check", files["pocket"], str(path)])
    assert res.exit_code == 2 and match in res.output, res.output
    res = CliRunner().invoke(main, ["mapf", "check", files["pocket"], str(files["dir"] / "missing.yaml")])
    assert res.exit_code == 2 and "cannot be read" in res.output


def test_bench_prints_counts_next_to_the_reference(shared_data):
    res = run("bench", "mapf", "--data", shared_data, "--sets", "random,obst204", "--agents", "10", "--limits", "1,2",
              "--scale", "30", "--ablation", "--ablation-agents", "10", "--ablation-limit", "1")
    assert res.exit_code == 0, res.output
    out = res.output
    assert "CBS ≤1s" in out and "CBSH2 60s" in out and "libMRP ≤2s" in out
    assert "every CBS cost equals the reference where there is one" in out
    row = next(line for line in out.splitlines() if line.startswith("| obst204"))
    cells = [c.strip() for c in row.strip("|").split("|")]
    assert cells[:5] == ["obst204", "10", "5", "5", "5"]  # all five solved within 1 s and 2 s
    assert "ECBS(w=1.2) at scale" in out and "heuristic cg" in out
    res = run("bench", "mapf", "--data", shared_data, "--sets", "random", "--agents", "10", "--limits", "1",
              "--algos", "ecbs", "--format", "json")
    data = json.loads(res.output)
    assert data["rows"][0]["ecbs_solved_1s"] == 1 and data["rows"][0]["cbsh2-rtc_solved_60s"] == 1


@pytest.mark.parametrize(
    "args, match",
    [
        (["--sets", "warehouse"], "--sets"),
        (["--ablation", "--ablation-sets", "maze"], "--ablation-sets"),
        (["--agents", "ten"], "--agents"),
        (["--agents", "0"], "--agents"),
        (["--limits", "0"], "--limits"),
        (["--algos", "lacam"], "--algos"),
        (["--scale", "x"], "--scale"),
        (["--w", "0.9"], "--w"),
        (["--cat", "--cat-agents", "x"], "--cat-agents"),
        (["--cat", "--cat-limit", "0"], "--cat-limit"),
    ],
)
def test_bench_rejects_bad_options(shared_data, args, match):
    res = CliRunner().invoke(main, ["bench", "mapf", "--data", str(shared_data), *args])
    assert res.exit_code == 2 and match in res.output, res.output


def test_bench_compares_the_incremental_conflict_avoidance_table_in_the_same_run(shared_data):
    res = run("bench", "mapf", "--data", shared_data, "--sets", "obst204", "--agents", "10", "--limits", "2",
              "--algos", "cbs", "--cat", "--cat-agents", "10", "--cat-limit", "5", "--format", "json")
    assert res.exit_code == 0, res.output
    cat = json.loads(res.output)["cat"][0]
    assert cat["instances"] == cat["common"] == 5 and cat["same_costs"]
    assert cat["expanded_incremental"] == cat["expanded_rebuilt"]  # the same search, only the table differs
    assert cat["speedup"] > 0
    res = run("bench", "mapf", "--data", shared_data, "--sets", "obst204", "--agents", "10", "--limits", "2",
              "--algos", "cbs", "--cat", "--cat-agents", "10", "--cat-limit", "5")
    assert "rebuilt / inc" in res.output


def test_bench_open_map_sets_have_no_reference_columns(shared_data):
    res = run("bench", "mapf", "--data", shared_data, "--sets", "empty", "--agents", "10", "--limits", "2",
              "--algos", "cbs", "--format", "json")
    row = json.loads(res.output)["rows"][0]
    assert row["instances"] == 5 and row["cbs_solved_2s"] == 5 and row["cbsh2-rtc_solved_60s"] is None


def test_bench_needs_the_data(tmp_path):
    res = CliRunner().invoke(main, ["bench", "mapf", "--data", str(tmp_path)])
    assert res.exit_code == 2 and "reference.csv not found" in res.output


def test_solve_refuses_a_schedule_in_a_missing_directory_before_solving(files, monkeypatch):
    import app.engine.mapf.solver as solver

    def never(*args, **kwargs):
        raise AssertionError("solved although --schedule cannot be written")

    monkeypatch.setattr(solver, "solve", never)
    for target, needle in ((files["dir"] / "nowhere" / "s.yaml", "does not exist"),
                           (files["dir"] / "pocket.yaml" / "s.yaml", "is not a directory")):
        res = CliRunner().invoke(main, ["mapf", "solve", files["pocket"], "--schedule", str(target)])
        assert res.exit_code == 2, res.output
        assert "--schedule" in res.stderr and needle in res.stderr and res.stdout == ""
    assert not (files["dir"] / "nowhere").exists()


def test_a_yaml_schedule_quotes_agent_names_yaml_would_misread(files):
    inst = files["dir"] / "names.yaml"
    inst.write_text("map: {dimensions: [3, 2], obstacles: []}\nagents:\n- {name: 'NO', start: [0, 0], goal: [2, 0]}\n"
                    "- {name: '0o17', start: [2, 0], goal: [0, 0]}\n")
    schedule = files["dir"] / "s.yaml"
    assert run("mapf", "solve", inst, "--schedule", schedule, "--quiet").exit_code == 0
    assert list(yaml.safe_load(schedule.read_text())["schedule"]) == ["NO", "0o17"]
    assert run("mapf", "check", inst, schedule).exit_code == 0
