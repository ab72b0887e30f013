"""`hvbta bench schedule` and its CP-SAT reference: the figures it prints are the ones it computes."""

from __future__ import annotations

import csv
import json

import pytest
from click.testing import CliRunner

from app.bench.cpsat import solve_cpsat
from app.cli import main
from app.engine.assignment import participants
from app.engine.pipeline import path_grid
from app.engine.profiles import load_scenario, read_scenario_file
from app.engine.scenarios import generate
from app.engine.schedule.candidates import schedule_candidates
from app.engine.schedule.problem import ScheduleProblem
from app.engine.schedule.timing import check, evaluate, total_suitability
from app.engine.suitability import compute_suitability
from tests.conftest import TABLE_1


def problem_of(sc) -> ScheduleProblem:
    grid = path_grid(sc)
    return ScheduleProblem.build(sc, participants(sc, compute_suitability(sc), grid), grid)


def test_cpsat_is_exact_on_table_1_and_below_every_candidate_on_a_small_site():
    p = problem_of(read_scenario_file(str(TABLE_1)))
    r = solve_cpsat(p, time_limit_s=20)
    assert r.status == "optimal" and r.makespan == r.lower_bound == 17
    check(p, r.seqs)
    p = problem_of(load_scenario(generate(6, 12, seed=3)))
    cs = schedule_candidates(p)
    r = solve_cpsat(p, floor=cs.floor, time_limit_s=60)
    assert r.status == "optimal"
    check(p, r.seqs)
    assert total_suitability(p, r.seqs) >= cs.floor - 1e-3
    assert evaluate(p, r.seqs).makespan <= r.makespan  # the model is never looser than the timing rules
    assert r.makespan <= min(c.makespan for c in cs.candidates)


def test_bench_schedule_prints_and_writes_the_comparison(tmp_path):
    out = CliRunner().invoke(main, ["bench", "schedule", "--families", "generated,chains", "--sizes", "6x12",
                                    "--seeds", "1", "--cpsat-max-tasks", "12", "--cpsat-time-limit", "20",
                                    "--out", str(tmp_path), "--format", "json"])
    assert out.exit_code == 0, out.output
    doc = json.loads(out.stdout)
    rows = doc["rows"]
    assert [r["family"] for r in rows] == ["generated", "chains"]
    for r in rows:
        assert r["status"] == "succeeded" and r["valid"]
        assert r["vs_dispatcher"] == round(r["makespan"] / r["dispatcher"], 4)
        assert r["fit_vs_rounds"] == round(r["suitability"] / r["rounds_suitability"], 4)
        assert r["cpsat_status"] in ("optimal", "feasible") and r["lower_bound"] <= r["makespan"]
    assert {s["family"] for s in doc["summary"]} == {"generated", "chains"}
    with open(tmp_path / "schedule.csv", encoding="utf-8") as fh:
        assert len(list(csv.DictReader(fh))) == 2
    text = (tmp_path / "schedule.md").read_text()
    assert "hvbta bench schedule --families generated,chains --sizes 6x12" in text and "vs_dispatcher" in text


def test_bench_schedule_on_a_busy_host_still_plans_and_says_how_busy(tmp_path):
    from app.bench.schedule import busy

    out = CliRunner().invoke(main, ["bench", "schedule", "--families", "generated", "--sizes", "6x12", "--seeds", "1",
                                    "--no-rounds", "--cpsat-max-tasks", "0", "--busy", "2", "--out", str(tmp_path),
                                    "--format", "json"])
    assert out.exit_code == 0, out.output
    doc = json.loads(out.stdout)
    assert doc["meta"]["busy"] == 2
    (row,) = doc["rows"]
    assert row["status"] == "succeeded" and row["valid"] and isinstance(row["load"], float)
    assert "2 processes spinning on the CPU" in (tmp_path / "schedule.md").read_text()
    with busy(1) as spinners:
        assert spinners[0].poll() is None  # spinning
    assert spinners[0].poll() is not None  # stopped with the block


@pytest.mark.parametrize(("args", "needle"), [
    (["--families", "villas"], "unknown 'villas'"),
    (["--families", ""], "empty list"),
    (["--sizes", ""], "give at least one size"),
    (["--sizes", "6x12,6x12"], "given more than once"),
    (["--seeds", "x"], "not a comma-separated list"),
    (["--cpsat-max-tasks", "-1"], "--cpsat-max-tasks"),
    (["--busy", "-1"], "--busy"),
    (["--busy", "65"], "--busy"),
])
def test_bench_schedule_names_a_wrong_option(args, needle, tmp_path):
    out = CliRunner().invoke(main, ["bench", "schedule", "--out", str(tmp_path), *args])
    assert out.exit_code == 2 and needle in out.stderr, out.stderr
    assert not (tmp_path / "schedule.csv").exists()
