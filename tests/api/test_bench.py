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


def test_machine_stalls_sees_a_pause_of_this_process():
    import threading
    import time

    from app.bench.api import machine_stalls

    def hog() -> None:  # holds the GIL in long slices: the busy loop is kept off for ~20 ms at a time
        import sys

        old = sys.getswitchinterval()
        sys.setswitchinterval(0.02)
        try:
            end = time.perf_counter() + 0.5
            while time.perf_counter() < end:
                pass
        finally:
            sys.setswitchinterval(old)

    thread = threading.Thread(target=hog)
    thread.start()
    stalls = machine_stalls(seconds=0.6, over_ms=5.0)
    thread.join()
    assert stalls and stalls[0] >= 10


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
