"""`hvbta assign` and `hvbta bench assign`: outputs, options, and wrong versions of every input."""

from __future__ import annotations

import json

import pytest
import yaml
from click.testing import CliRunner

from app.bench.assign import command as bench_command
from app.bench.assign import parse_sizes
from app.cli import main
from tests.conftest import TABLE_1


@pytest.fixture()
def runner() -> CliRunner:
    return CliRunner()


def test_assign_json_has_the_plan_result_sections(runner):
    out = runner.invoke(main, ["assign", str(TABLE_1)])
    assert out.exit_code == 0, out.output
    doc = json.loads(out.output)
    assert doc["status"] == "succeeded"
    assert set(doc) >= {"suitability", "votes", "assignment", "unassigned_tasks", "unassigned_robots", "metrics"}
    assert doc["assignment"] == {"A": ["Place Wall Panel"], "C": ["Transport Module"]}
    assert doc["suitability"]["cells"][1][1]["source"] == "rules"
    assert doc["unassigned_robots"][0]["robot"] == "B"
    assert "suitability" in doc["metrics"]["stage_seconds"]
    out = runner.invoke(main, ["assign", str(TABLE_1), "--no-cells", "--method", "borda"])
    doc = json.loads(out.output)
    assert "cells" not in doc["suitability"] and doc["votes"]["method"] == "borda"


def test_assign_table_yaml_and_out_file(runner, tmp_path):
    path = tmp_path / "t1.yaml"
    path.write_text(yaml.safe_dump(json.loads(TABLE_1.read_text())))
    out = runner.invoke(main, ["assign", str(path), "--format", "table"])
    assert out.exit_code == 0, out.output
    assert "Place Wall Panel" in out.output and "A: Place Wall Panel" in out.output
    assert "B: meets no task's requirements" in out.output and "borda" in out.output
    target = tmp_path / "result.json"
    out = runner.invoke(main, ["assign", str(TABLE_1), "--out", str(target), "--seed", "4", "--max-rounds", "1"])
    assert out.exit_code == 0 and out.output == ""
    assert json.loads(target.read_text())["assignment"]["C"] == ["Transport Module"]


@pytest.mark.parametrize(("args", "needle"), [
    (["--method", "dictator"], "Invalid value for '--method'"),
    (["--quality-floor", "1.5"], "--quality-floor"),
    (["--quality-floor", "0"], "--quality-floor"),
    (["--approval-threshold", "-0.1"], "--approval-threshold"),
    (["--idle-rating", "2"], "--idle-rating"),
    (["--max-rounds", "0"], "--max-rounds"),
    (["--seed", "x"], "Invalid value for '--seed'"),
    (["--format", "xml"], "Invalid value for '--format'"),
    (["--out", "/"], "Invalid value for '--out'"),
])
def test_assign_rejects_bad_options(runner, args, needle):
    out = runner.invoke(main, ["assign", str(TABLE_1), *args])
    assert out.exit_code == 2 and needle in out.output


def test_assign_rejects_bad_files(runner, tmp_path):
    out = runner.invoke(main, ["assign", str(tmp_path / "missing.json")])
    assert out.exit_code == 2 and "does not exist" in out.output
    broken = tmp_path / "broken.json"
    broken.write_text("{not json")
    out = runner.invoke(main, ["assign", str(broken)])
    assert out.exit_code == 2 and "broken.json" in out.output
    listy = tmp_path / "list.yaml"
    listy.write_text("- 1\n- 2\n")
    out = runner.invoke(main, ["assign", str(listy)])
    assert out.exit_code == 2 and "a scenario is a mapping" in out.output
    bad = json.loads(TABLE_1.read_text())
    bad["tasks"][0]["requirements"]["payload_kg"] = {"min": "3 parsecs"}
    path = tmp_path / "bad.json"
    path.write_text(json.dumps(bad))
    out = runner.invoke(main, ["assign", str(path)])
    assert out.exit_code == 2
    assert "tasks[0].requirements.payload_kg" in out.output and "parsecs" in out.output


def test_bench_prints_a_table_and_json(runner):
    out = runner.invoke(bench_command, ["--sizes", "6x6,5x9", "--repeat", "1", "--requirements", "4"])
    assert out.exit_code == 0, out.output
    lines = out.output.splitlines()
    assert lines[0].startswith("| size") and "hybrid/opt" in lines[0] and "random/opt" in lines[0]
    assert sum(line.startswith("| 6x6") for line in lines) == 2  # rules matrix and the random matrix
    out = runner.invoke(bench_command, ["--sizes", "6x6", "--repeat", "1", "--no-random-matrix", "--format", "json"])
    [row] = json.loads(out.output)
    assert row["hybrid_infeasible"] == 0 and row["hybrid_ratio"] >= 0.99 and row["size"] == "6x6"


@pytest.mark.parametrize(("args", "needle"), [
    (["--sizes", "10by10"], "not ROBOTSxTASKS"), (["--sizes", "0x5"], "between 1 and 5000"),
    (["--repeat", "0"], "--repeat"), (["--requirements", "99"], "--requirements"),
    (["--baseline-candidates", "0"], "--baseline-candidates"), (["--format", "csv"], "--format"),
    (["--seed", "x"], "--seed"),
])
def test_bench_rejects_bad_options(runner, args, needle):
    out = runner.invoke(bench_command, args)
    assert out.exit_code == 2 and needle in out.output


def test_parse_sizes():
    assert parse_sizes("10x10, 200×1000") == [(10, 10), (200, 1000)]


def test_assign_refuses_an_out_in_a_missing_directory_before_assigning(runner, tmp_path, monkeypatch):
    import app.cli.assign as assign_cli

    monkeypatch.setattr(assign_cli, "run_assign", lambda *a, **k: pytest.fail("assigned although --out cannot be written"))
    out = runner.invoke(main, ["assign", str(TABLE_1), "--out", str(tmp_path / "nowhere" / "a.json")])
    assert out.exit_code == 2 and "'--out'" in out.output and "does not exist" in out.output
    assert not (tmp_path / "nowhere").exists()


def test_assign_table_shows_ties_as_ties(runner):
    from tests.engine.test_pipeline import CONSTRUCTION

    out = runner.invoke(main, ["assign", str(CONSTRUCTION), "--format", "table"])
    assert out.exit_code == 0, out.stderr
    doc = json.loads(runner.invoke(main, ["assign", str(CONSTRUCTION)]).stdout)
    round0 = doc["votes"]["rounds"][0]
    for name, res in round0["methods"].items():
        assert f"  {name}: {res['ranking_text']}" in out.stdout
    assert f"  hybrid: {round0['hybrid']['ranking_text']}" in out.stdout
    if any(len(res["tiers"][0]) > 1 for res in round0["methods"].values()):
        assert "1=" in out.stdout  # a place shared by tied candidates
