"""``hvbta bench worker``: plans per minute with 1 and 2 workers, and the submission → start latency.

Everything is real and separate: a fresh SQLite database and queue in a temp
directory, the API (``hvbta serve --plan-workers 0``) in its own process, and
``hvbta worker --concurrency N`` processes. The site is a generated construction site
(``--robots`` × ``--tasks``, 20 × 40 by default), imported over HTTP.

* **Throughput** (per worker count): after one warm-up plan per worker (a new process
  loads its libraries on its first plan), ``--plans`` plan requests posted at once;
  plans per minute = plans / (last ``finished_at`` − first ``created_at``) × 60.
* **Latency**: with one idle worker, plans are posted one at a time, each after an
  idle gap (0.5 to 3 s, fixed sequence) so the consumer's polling has backed off as it
  would between real requests; latency = the plan's ``started_at`` (the worker's claim)
  − its ``created_at`` (the API's insert), both written on this machine. It is measured
  with the tuned polling (``HVBTA_QUEUE_POLL_SECONDS``, 50 ms) and, in the same run,
  with the pause capped at huey's default 10 s, to show what the tuning buys.

``--queue redis`` (or ``both``) runs the same with huey on Redis (``--redis-url``,
a key prefix of its own, deleted afterwards). Ratios are between rows of one run.
"""

from __future__ import annotations

import json
import math
import os
import secrets
import socket
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass
from datetime import datetime
from pathlib import Path
from typing import Any

import click

from app.config import PROJECT_ROOT

TARGET_LATENCY_MS = 200.0
GAPS_S = (0.5, 1.5, 3.0, 1.0, 2.0, 0.7, 2.5, 1.2)
HUEY_DEFAULT_MAX_DELAY_S = 10.0
DEFAULT_REDIS = os.environ.get("HVBTA_TEST_REDIS_URL", "redis://127.0.0.1:6379/0")


@dataclass
class Row:
    queue: str
    workers: int
    polling: str
    plans: int
    seconds: float | None
    plans_per_min: float | None
    latency_p50_ms: float | None
    latency_p95_ms: float | None
    latency_max_ms: float | None
    target: str
    met: bool | None


def percentile(values: list[float], q: float) -> float:
    """The ``q``-quantile (0..1) by the nearest-rank method."""
    ordered = sorted(values)
    return ordered[max(0, min(len(ordered) - 1, math.ceil(q * len(ordered)) - 1))]


def free_port() -> int:
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        return sock.getsockname()[1]


def parse_time(value: str) -> float:
    return datetime.fromisoformat(value.replace("Z", "+00:00")).timestamp()


class Process:
    """A ``python -m app.cli …`` child with its output in a log file."""

    def __init__(self, args: list[str], env: dict[str, str], log: Path) -> None:
        self.log_path = log
        self.log = log.open("w")
        self.process = subprocess.Popen([sys.executable, "-m", "app.cli", *args], env=env, cwd=PROJECT_ROOT,
                                        stdout=self.log, stderr=subprocess.STDOUT, start_new_session=True)

    def text(self) -> str:
        self.log.flush()
        return self.log_path.read_text()

    def stop(self) -> None:
        if self.process.poll() is None:
            self.process.terminate()
            try:
                self.process.wait(timeout=30)
            except subprocess.TimeoutExpired:
                self.process.kill()
                self.process.wait()
        self.log.close()


class Bench:
    """One queue kind: the database, the API process, and helpers to run worker processes."""

    def __init__(self, tmp: Path, queue_url: str, queue_name: str, say: Callable[[str], None]) -> None:
        from app.db import migrate

        self.tmp, self.say = tmp, say
        migrate(f"sqlite:///{tmp / 'hvbta.db'}")
        self.env = os.environ | {
            "HVBTA_DATA_DIR": str(tmp), "HVBTA_DATABASE_URL": "", "HVBTA_QUEUE_URL": queue_url,
            "HVBTA_QUEUE_NAME": queue_name, "HVBTA_AUTH": "off", "HVBTA_LOG_LEVEL": "INFO",
            "PYTHONPATH": os.pathsep.join(p for p in (str(PROJECT_ROOT), os.environ.get("PYTHONPATH", "")) if p)}
        self.port = free_port()
        self.base = f"http://127.0.0.1:{self.port}"
        self.api = Process(["serve", "--port", str(self.port), "--plan-workers", "0", "--no-viewer", "--no-migrate"],
                           self.env | {"HVBTA_LOG_LEVEL": "WARNING"}, tmp / "api.log")
        self._wait(lambda: self._healthy(), "the API to answer", 60, self.api)

    def _healthy(self) -> bool:
        import httpx

        try:
            return httpx.get(f"{self.base}/v1/health", timeout=2).status_code == 200
        except httpx.HTTPError:
            return False

    @staticmethod
    def _wait(probe: Callable[[], Any], what: str, timeout: float, proc: Process | None = None) -> Any:
        deadline = time.monotonic() + timeout
        while True:
            value = probe()
            if value:
                return value
            if proc is not None and proc.process.poll() is not None:
                raise click.ClickException(f"{what}: the process exited:\n{proc.text()[-2000:]}")
            if time.monotonic() > deadline:
                raise click.ClickException(f"timed out after {timeout:g} s waiting for {what}")
            time.sleep(0.02)

    def workers(self, n: int, poll_s: float) -> Process:
        proc = Process(["worker", "--concurrency", str(n)], self.env | {"HVBTA_QUEUE_POLL_SECONDS": str(poll_s)},
                       self.tmp / f"worker-{n}-{poll_s:g}.log")
        self._wait(lambda: proc.text().count("taking plans from") >= n, f"{n} worker(s) to start", 90, proc)
        return proc

    def site(self, document: dict[str, Any]) -> int:
        import httpx

        answer = httpx.post(f"{self.base}/v1/sites/import", json=document, timeout=60)
        if answer.status_code != 201:
            raise click.ClickException(f"importing the site answered {answer.status_code}: {answer.text[:300]}")
        return answer.json()["id"]

    def post(self, client: Any, site_id: int) -> int:
        answer = client.post(f"/v1/sites/{site_id}/plans", json={})
        if answer.status_code != 202:
            raise click.ClickException(f"a plan request answered {answer.status_code}: {answer.text[:300]}")
        return answer.json()["id"]

    def finished(self, client: Any, plan_ids: list[int], timeout: float) -> list[dict[str, Any]]:
        def all_done() -> list[dict[str, Any]] | None:
            plans = [client.get(f"/v1/plans/{i}").json() for i in plan_ids]
            return plans if all(p["status"] in ("succeeded", "failed", "cancelled") for p in plans) else None
        plans = self._wait(all_done, f"{len(plan_ids)} plan(s) to finish", timeout)
        bad = [p for p in plans if p["status"] != "succeeded"]
        if bad:
            raise click.ClickException(f"plan {bad[0]['id']} {bad[0]['status']}: {bad[0].get('error')}")
        return plans

    def close(self) -> None:
        self.api.stop()


def throughput(bench: Bench, site_id: int, queue: str, n_workers: int, n_plans: int, poll_s: float) -> Row:
    import httpx

    bench.say(f"{queue}: {n_plans} plans with {n_workers} worker(s)")
    proc = bench.workers(n_workers, poll_s)
    try:
        with httpx.Client(base_url=bench.base, timeout=60) as client:
            bench.finished(client, [bench.post(client, site_id) for _ in range(n_workers)], 120)  # warm-up
            ids = [bench.post(client, site_id) for _ in range(n_plans)]
            plans = bench.finished(client, ids, 60 + 30 * n_plans)
    finally:
        proc.stop()
    first = min(parse_time(p["created_at"]) for p in plans)
    last = max(parse_time(p["finished_at"]) for p in plans)
    seconds = last - first
    return Row(queue, n_workers, _polling(queue, poll_s), n_plans, round(seconds, 3), round(n_plans / seconds * 60, 1),
               None, None, None, "-", None)


def latency(bench: Bench, site_id: int, queue: str, samples: int, poll_s: float, gap_scale: float) -> Row:
    import httpx

    bench.say(f"{queue}: submission → start latency, {samples} plans, polling capped at {poll_s:g} s")
    proc = bench.workers(1, poll_s)
    delays: list[float] = []
    try:
        with httpx.Client(base_url=bench.base, timeout=60) as client:
            bench.finished(client, [bench.post(client, site_id)], 120)  # warm-up
            for k in range(samples):
                time.sleep(GAPS_S[k % len(GAPS_S)] * gap_scale)  # the worker idles, its polling backs off
                (plan,) = bench.finished(client, [bench.post(client, site_id)], 120)
                delays.append(parse_time(plan["started_at"]) - parse_time(plan["created_at"]))
    finally:
        proc.stop()
    ms = [d * 1000 for d in delays]
    p50, p95 = percentile(ms, 0.5), percentile(ms, 0.95)
    return Row(queue, 1, _polling(queue, poll_s), samples, None, None, round(p50, 1), round(p95, 1), round(max(ms), 1),
               f"p95 < {TARGET_LATENCY_MS:g} ms", p95 < TARGET_LATENCY_MS)


def _polling(queue: str, poll_s: float) -> str:
    if queue == "redis":
        return "blocks (BRPOP)"
    return f"cap {poll_s:g} s" + (" (huey's default)" if poll_s == HUEY_DEFAULT_MAX_DELAY_S else "")


def render(rows: list[Row]) -> str:
    def fmt(value: Any) -> str:
        return "–" if value is None else f"{value:g}" if isinstance(value, float) else str(value)

    header = ["queue", "workers", "polling", "plans", "seconds", "plans/min", "start p50 ms", "p95 ms", "max ms",
              "target", "met"]
    table = [header] + [[r.queue, str(r.workers), r.polling, str(r.plans), fmt(r.seconds), fmt(r.plans_per_min),
                         fmt(r.latency_p50_ms), fmt(r.latency_p95_ms), fmt(r.latency_max_ms), r.target,
                         "–" if r.met is None else "yes" if r.met else "NO"] for r in rows]
    widths = [max(len(row[i]) for row in table) for i in range(len(header))]
    lines = ["  ".join(cell.ljust(w) for cell, w in zip(row, widths, strict=True)).rstrip() for row in table]
    lines.insert(1, "  ".join("-" * w for w in widths))
    return "\n".join(lines)


def ratios(rows: list[Row]) -> list[str]:
    out = []
    for queue in dict.fromkeys(r.queue for r in rows):
        rate = {r.workers: per_min for r in rows if r.queue == queue and (per_min := r.plans_per_min)}
        if 1 in rate and 2 in rate:
            out.append(f"{queue}: 2 workers / 1 worker = ×{rate[2] / rate[1]:.2f} plans per minute")
        lat = [p50 for r in rows if r.queue == queue and (p50 := r.latency_p50_ms) is not None]
        if len(lat) == 2 and lat[0]:
            out.append(f"{queue}: start latency p50 with huey's default polling cap / tuned = "
                       f"×{lat[1] / lat[0]:.1f}")
    return out


@click.command()
@click.option("--plans", "n_plans", type=click.IntRange(1, 1000), default=20, show_default=True,
              help="Plans posted at once per worker count.")
@click.option("--robots", type=click.IntRange(1, 1000), default=20, show_default=True, help="Robots of the site.")
@click.option("--tasks", type=click.IntRange(1, 5000), default=40, show_default=True, help="Tasks of the site.")
@click.option("--workers", "worker_counts", default="1,2", show_default=True,
              help="Worker counts to measure, comma-separated (each 1 to 16).")
@click.option("--latency-samples", type=click.IntRange(0, 1000), default=10, show_default=True,
              help="Plans posted one at a time for the latency (0: skip).")
@click.option("--gap-scale", type=click.FloatRange(0, 10), default=1.0, show_default=True,
              help="Scale of the idle gaps before each latency sample (0.5 to 3 s at 1).")
@click.option("--compare-default-polling/--no-compare-default-polling", default=True, show_default=True,
              help="Also measure the latency with the polling pause capped at huey's default 10 s.")
@click.option("--queue", "queues", type=click.Choice(["sqlite", "redis", "both"]), default="sqlite", show_default=True)
@click.option("--redis-url", default=DEFAULT_REDIS, show_default=True, help="Redis for --queue redis (a prefix of its own).")
@click.option("--seed", type=click.IntRange(0), default=1, show_default=True, help="Seed of the generated site.")
@click.option("--format", "fmt", type=click.Choice(["text", "json"]), default="text", show_default=True)
def command(n_plans: int, robots: int, tasks: int, worker_counts: str, latency_samples: int, gap_scale: float,
            compare_default_polling: bool, queues: str, redis_url: str, seed: int, fmt: str) -> None:
    """Plans per minute with 1 and 2 workers, and the submission → worker start latency (a table)."""
    from app.config import Settings
    from app.engine.scenarios import ScenarioError, generate

    try:
        counts = sorted({int(x) for x in worker_counts.split(",") if x.strip()})
    except ValueError:
        raise click.BadParameter(f"{worker_counts!r}: whole numbers separated by commas", param_hint="--workers") from None
    if not counts or not all(1 <= c <= 16 for c in counts):
        raise click.BadParameter("each worker count must be 1 to 16", param_hint="--workers")
    try:
        document = generate(robots, tasks, seed)
    except ScenarioError as exc:
        raise click.BadParameter(str(exc), param_hint="--robots/--tasks") from None
    progress = fmt == "text" and sys.stderr.isatty()

    def say(message: str) -> None:
        if progress:
            click.echo(f"… {message}", err=True)

    poll = Settings().queue_poll_seconds
    rows: list[Row] = []
    notes: list[str] = []
    for queue in (["sqlite", "redis"] if queues == "both" else [queues]):
        prefix = f"hvbta-bench-{secrets.token_hex(4)}"
        url = redis_url if queue == "redis" else ""
        if queue == "redis" and not _redis_ok(redis_url, notes):
            continue
        with tempfile.TemporaryDirectory(prefix="hvbta-bench-worker-") as tmp:
            bench = Bench(Path(tmp), url, prefix, say)
            try:
                site_id = bench.site(document)
                for n in counts:
                    rows.append(throughput(bench, site_id, queue, n, n_plans, poll))
                if latency_samples:
                    rows.append(latency(bench, site_id, queue, latency_samples, poll, gap_scale))
                    if compare_default_polling and queue == "sqlite":  # Redis does not poll
                        rows.append(latency(bench, site_id, queue, latency_samples, HUEY_DEFAULT_MAX_DELAY_S, gap_scale))
            finally:
                bench.close()
                if queue == "redis":
                    _drop_prefix(redis_url, prefix)
    info = {"cpus": os.cpu_count(), "site": f"{robots} robots × {tasks} tasks (seed {seed})",
            "load_average": round(os.getloadavg()[0], 2) if hasattr(os, "getloadavg") else None}
    if fmt == "json":
        click.echo(json.dumps({"rows": [asdict(r) for r in rows], "ratios": ratios(rows), "notes": notes, **info}, indent=2))
        return
    click.echo(render(rows))
    for line in ratios(rows) + notes:
        click.echo(line)
    click.echo(f"({info['cpus']} CPUs, load average {info['load_average']} at the end; site {info['site']}; "
               "API, workers and client on the same machine)")


def _redis_ok(url: str, notes: list[str]) -> bool:
    import redis

    try:
        redis.Redis.from_url(url, socket_connect_timeout=3).ping()
        return True
    except Exception as exc:  # noqa: BLE001
        notes.append(f"redis skipped: cannot reach {url}: {exc}")
        return False


def _drop_prefix(url: str, prefix: str) -> None:
    import redis

    client = redis.Redis.from_url(url)
    keys = list(client.scan_iter(match=f"*{prefix}*"))
    if keys:
        client.delete(*keys)
