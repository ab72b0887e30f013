"""``hvbta bench eval``: the quick mode end to end, its outputs, and wrong inputs."""

from __future__ import annotations

import csv
from pathlib import Path

import pytest
from click.testing import CliRunner

from app.cli import main

pytestmark = pytest.mark.timeout(600)  # a hang limit only; the quick mode takes seconds

TIMING = {"seconds_suitability", "seconds_llm", "seconds_assignment", "seconds_travel", "seconds_candidates",
          "seconds_voting", "seconds_paths", "seconds_validation", "seconds_total"}


def _run(*args: str):
    return CliRunner().invoke(main, ["bench", "eval", *args], catch_exceptions=False)


def _rows(path: Path) -> list[dict[str, str]]:
    with path.open() as f:
        return list(csv.DictReader(f))


@pytest.fixture(scope="module")
def quick(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("eval") / "report"
    result = _run("--quick", "--out", str(out))
    assert result.exit_code == 0, result.output
    assert "| hybrid " in result.output and "random-voting" in result.output
    return out


def test_quick_writes_every_output(quick):
    for name in ("runs.csv", "llm.csv", "schedule.csv", "README.md", "ratio.png", "paths.png", "balance.png", "stages.png"):
        assert (quick / name).is_file(), name
    for name in ("ratio.png", "paths.png", "balance.png", "stages.png"):
        data = (quick / name).read_bytes()
        assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 5000, name
    report = (quick / "README.md").read_text()
    assert f"hvbta bench eval --out {quick} --quick" in report
    assert "scenario seeds: 1, 2" in report and "10x20, 20x40" in report
    assert "## The LLM stage" in report and "## Summary over all runs" in report
    assert "total ÷ best method's" in report and "per-round ratio" in report
    assert "ratio to optimal" not in report
    # the headline: plans over time, before the definitions of the assignment comparison
    assert report.index("## Plans over time (the headline)") < report.index("## Definitions")
    rows = _rows(quick / "schedule.csv")
    assert {r["family"] for r in rows} == {"generated", "chains"} and len(rows) == 8
    assert {r["size"] for r in rows if r["family"] == "chains"} == {"10x30", "20x60"}
    for r in rows:
        assert r["status"] == "succeeded" and r["valid"] == "True"
        assert float(r["vs_dispatcher"]) == pytest.approx(int(r["makespan"]) / int(r["dispatcher"]), abs=1e-4)
        assert float(r["fit_vs_rounds"]) >= 0.98


def test_quick_numbers_are_sane(quick):
    rows = [r for r in _rows(quick / "runs.csv") if r["llm"] == "off"]
    scenarios = {(r["size"], r["seed"]) for r in rows}
    assert scenarios == {("10x20", "1"), ("10x20", "2"), ("20x40", "1"), ("20x40", "2")}
    by = {(r["size"], r["seed"], r["method"]): r for r in rows}
    engine = ["hybrid", "borda", "approval", "majority_judgment", "cumulative", "condorcet", "range", "priority-optimal"]
    for size, seed in scenarios:
        def ratio(m: str, size: str = size, seed: str = seed) -> float:
            return float(by[(size, seed, m)]["per_round_ratio"])

        assert ratio("optimal") == pytest.approx(1.0, abs=1e-9)
        for m in [*engine, "greedy", "auction", "random-voting"]:
            assert ratio(m) <= 1 + 1e-9, (size, seed, m)
            assert by[(size, seed, m)]["status"] == "succeeded"
            assert int(by[(size, seed, m)]["sum_of_costs"]) > 0 and int(by[(size, seed, m)]["makespan"]) > 0
        assert ratio("hybrid") >= 0.99 * ratio("greedy")
        assert ratio("hybrid") >= 0.99  # voting over strong candidates keeps each round (near) optimal
        best = {m: float(by[(size, seed, m)]["ratio_to_best_total"]) for m in [*engine, "optimal", "greedy", "auction",
                                                                             "random-voting"]}
        assert max(best.values()) == pytest.approx(1.0) and all(0 < v <= 1 + 1e-9 for v in best.values())
        totals = {m: float(by[(size, seed, m)]["total_suitability"]) for m in best}
        top = max(totals.values())
        for m, value in best.items():
            assert value == pytest.approx(totals[m] / top, abs=1e-5), m
        for m in engine:
            assert by[(size, seed, m)]["infeasible_pairs"] == "0", m
            assert by[(size, seed, m)]["unassigned_tasks"] == "0", m
        assert 0 <= float(by[(size, seed, "hybrid")]["gini_tasks"]) < 1
    mean = {m: sum(float(by[(s, d, m)]["per_round_ratio"]) for s, d in scenarios) / 4 for m in ("hybrid", "random-voting")}
    assert mean["random-voting"] < mean["hybrid"]


def test_quick_llm_comparison(quick):
    rows = _rows(quick / "llm.csv")
    assert len(rows) == 4
    for r in rows:
        assert r["llm_error"] == ""
        assert int(r["llm_cells"]) > 0 and int(r["calls"]) > 0
        assert 0 <= int(r["changed_tasks"]) <= int(r["tasks"])
        assert int(r["free_text_capable_llm"]) == int(r["free_text_tasks"])  # the canned model knows the archetypes
    on = [r for r in _rows(quick / "runs.csv") if r["llm"] == "on"]
    assert len(on) == 4 and all(r["method"] == "hybrid" for r in on)
    assert all(r["ratio_to_best_total"] == "" for r in on)  # its matrix holds the LLM's scores


SMALL = ("--sizes", "10x20", "--seeds", "1", "--methods", "hybrid,greedy", "--no-llm", "--no-schedule")


def test_default_out_is_var_evaluation_under_the_cwd(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    result = _run("--quick", *SMALL)
    assert result.exit_code == 0, result.output
    out = tmp_path / "var" / "evaluation"
    assert (out / "README.md").is_file() and (out / "runs.csv").is_file()
    assert not (tmp_path / "docs").exists()
    assert "wrote var/evaluation/" in result.output


def test_no_llm_leaves_llm_outputs_alone(tmp_path):
    out = tmp_path / "report"
    out.mkdir()
    (out / "llm.csv").write_text("kept\n")
    result = _run(*SMALL, "--out", str(out))
    assert result.exit_code == 0, result.output
    assert (out / "llm.csv").read_text() == "kept\n"
    assert "llm.csv" not in (out / "README.md").read_text() and "## The LLM stage" not in (out / "README.md").read_text()
    fresh = tmp_path / "fresh"
    assert _run(*SMALL, "--out", str(fresh)).exit_code == 0
    assert not (fresh / "llm.csv").exists()
    assert not (fresh / "schedule.csv").exists() and "Plans over time" not in (fresh / "README.md").read_text()


def test_deterministic_except_timings(tmp_path):
    outs = []
    for k in range(2):
        out = tmp_path / f"run{k}"
        result = _run("--sizes", "10x20", "--seeds", "4", "--methods", "hybrid,greedy,random-voting", "--no-llm",
                      "--no-schedule", "--out", str(out))
        assert result.exit_code == 0, result.output
        outs.append([{k: v for k, v in r.items() if k not in TIMING} for r in _rows(out / "runs.csv")])
    assert outs[0] == outs[1]
    assert [r["method"] for r in outs[0]] == ["hybrid", "greedy", "random-voting"]


@pytest.mark.parametrize(("args", "option"), [
    (["--sizes", "10by20"], "--sizes"),
    (["--sizes", "0x5"], "--sizes"),
    (["--sizes", "2000x3000"], "--sizes"),
    (["--seeds", "1,x"], "--seeds"),
    (["--seeds", "-1"], "--seeds"),
    (["--seeds", "1,1"], "--seeds"),
    (["--seeds", ","], "--seeds"),
    (["--seeds", ""], "--seeds"),
    (["--sizes", ""], "--sizes"),
    (["--sizes", "10x20,10x20"], "--sizes"),
    (["--sizes", "10x20,20x40,10X20"], "--sizes"),
    (["--methods", "hybrid,best"], "--methods"),
    (["--free-text-share", "0.9"], "--free-text-share"),
])
def test_bad_input_exits_2_and_writes_nothing(tmp_path, args, option):
    out = tmp_path / "out"
    result = CliRunner().invoke(main, ["bench", "eval", "--quick", "--out", str(out), *args])
    assert result.exit_code == 2, result.output
    assert option in result.output
    assert not out.exists()


def test_unwritable_out_dir(tmp_path):
    blocker = tmp_path / "file.txt"
    blocker.write_text("not a directory")
    result = CliRunner().invoke(main, ["bench", "eval", "--quick", "--out", str(blocker / "sub")])
    assert result.exit_code == 2, result.output
    assert "--out" in result.output and "is not a directory" in result.output
    assert blocker.read_text() == "not a directory"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["file.txt"]


def test_out_dir_that_is_a_file(tmp_path):
    blocker = tmp_path / "report"
    blocker.write_text("x")
    result = CliRunner().invoke(main, ["bench", "eval", "--quick", "--out", str(blocker)])
    assert result.exit_code == 2 and "--out" in result.output
    assert sorted(p.name for p in tmp_path.iterdir()) == ["report"]
