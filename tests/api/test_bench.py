"""``hvbta bench api`` runs end to end (tiny numbers) and rejects bad options."""

from __future__ import annotations

import json

import pytest
from click.testing import CliRunner

from app.bench.api import command, percentile


def test_percentile_is_nearest_rank():
    values = [float(v) for v in range(1, 101)]
    assert percentile(values, 0.5) == 50.0 and percentile(values, 0.99) == 99.0 and percentile(values, 1.0) == 100.0
    assert percentile([3.0], 0.99) == 3.0


@pytest.mark.slow
def test_bench_api_smoke_on_sqlite():
    result = CliRunner().invoke(command, ["--backend", "sqlite", "--requests", "100", "--concurrency", "5",
                                          "--bulk-repeats", "1", "--no-big-site", "--format", "json"])
    assert result.exit_code == 0, result.output
    report = json.loads(result.stdout)
    operations = [r["operation"] for r in report["rows"]]
    assert operations == ["GET /v1/sites/{id}/tasks (100 tasks)", "GET /v1/health (ceiling: no key, SELECT 1)",
                          "POST /v1/sites/{id}/tasks/bulk (1,000 tasks)"]
    get, _, bulk = report["rows"]
    assert get["requests"] == 100 and get["requests_per_s"] > 0 and get["p99_ms"] >= get["p50_ms"] > 0
    assert bulk["requests"] == 1 and bulk["concurrency"] == 1
    assert report["ratios"][0].startswith("sqlite: GET tasks throughput")
    stalls = report["machine_stalls_ms"]
    assert all(g > 5 for g in stalls) and stalls == sorted(stalls, reverse=True)


def test_machine_stalls_reports_each_pause_over_the_threshold_longest_first(monkeypatch):
    """What the ``machine:`` line reports, on a scripted clock: every gap between two looks
    at the clock longer than ``over_ms`` (a gap of exactly ``over_ms`` is not one), in ms,
    longest first, for looks until ``seconds`` have passed. The clock ticks in 1/1024 s, so
    every figure is exact."""
    from types import SimpleNamespace

    import app.bench.api as bench_api

    tick = 1 / 1024  # 0.9765625 ms
    at = [0, 0, 1, 10, 11, 19, 20, 52, 1500, 2047, 2049]  # ticks after the start; the loop runs to 2048
    looks = iter(100.0 + k * tick for k in at)
    monkeypatch.setattr(bench_api, "time", SimpleNamespace(perf_counter=lambda: next(looks)))
    stalls = bench_api.machine_stalls(seconds=2.0, over_ms=8 * tick * 1000)  # 7.8125 ms: 8 ticks
    # gaps of 9 (counted), 8 (the threshold itself: not), 32, 1448 and 547 ticks; 1 and 2 are short
    assert stalls == [1448 * tick * 1000, 547 * tick * 1000, 32 * tick * 1000, 9 * tick * 1000]
    assert next(looks, None) is None  # the look past the end was the last one


def test_machine_stalls_of_a_clock_that_never_pauses_is_empty(monkeypatch):
    from types import SimpleNamespace

    import app.bench.api as bench_api

    clock = iter([k / 1000 for k in range(2002)])  # a look every millisecond
    monkeypatch.setattr(bench_api, "time", SimpleNamespace(perf_counter=lambda: next(clock)))
    assert bench_api.machine_stalls(seconds=2.0, over_ms=5.0) == []


@pytest.mark.parametrize(("args", "needle"), [(["--requests", "5"], "--requests"), (["--backend", "mysql"], "--backend"),
                                              (["--concurrency", "0"], "--concurrency"), (["--format", "csv"], "--format"),
                                              (["--bulk-repeats", "0"], "--bulk-repeats"), (["--workers", "0"], "--workers")])
def test_bench_api_bad_options(args: list[str], needle: str):
    result = CliRunner().invoke(command, args)
    assert result.exit_code == 2 and needle in result.output


def test_bench_api_reports_an_unreachable_postgres():
    result = CliRunner().invoke(command, ["--backend", "postgres", "--postgres-url", "postgresql://nobody@127.0.0.1:1/x",
                                          "--format", "json"])
    assert result.exit_code == 0, result.output
    report = json.loads(result.stdout)
    assert report["rows"] == [] and report["notes"][0].startswith("postgres skipped: cannot create a database")


@pytest.mark.slow
def test_bench_api_cpu_per_request_of_this_checkout_and_against_another(tmp_path):
    """``--cpu-per-request`` measures the warm page in a process of its own (the app of the checkout it is
    given, checked by where ``app`` was imported from); ``--against`` alternates two checkouts (here this
    one twice) and gives the ratio."""
    from app.config import PROJECT_ROOT

    result = CliRunner().invoke(command, ["--cpu-per-request", "--backend", "sqlite", "--requests", "100", "--format", "json",
                                          "--concurrency", "3"])
    assert result.exit_code == 0, result.output
    (run,) = json.loads(result.stdout)["runs"]
    assert run["backend"] == "sqlite" and run["code"] == str(PROJECT_ROOT) and run["requests"] == 100
    assert len(run["cpu_us_rounds"]) == 3 and run["cpu_us"] == min(run["cpu_us_rounds"]) > 0 and run["page_bytes"] > 10_000
    assert run["concurrency"] == 3
    result = CliRunner().invoke(command, ["--cpu-per-request", "--backend", "sqlite", "--requests", "100", "--against",
                                          str(PROJECT_ROOT), "--pairs", "1"])
    assert result.exit_code == 0, result.output
    assert "sqlite: median" in result.output and "after/before" in result.output and "1 at once" in result.output
