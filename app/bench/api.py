"""``hvbta bench api``: throughput and latency of the REST API on SQLite and PostgreSQL.

For each backend the benchmark makes a fresh database (a temp SQLite file; a
temporary PostgreSQL database, dropped afterwards), migrates it, starts
``hvbta serve`` as a separate process on a free local port, and measures over real
HTTP:

* ``GET /v1/sites/{id}/tasks`` returning 100 tasks, from ``--concurrency``
  keep-alive connections at once (closed loop: each connection sends its next
  request when the previous answer is in), ``--requests`` in total after a warm-up;
* ``GET /v1/health`` the same way: the ceiling of the framework on this machine
  (no key lookup, one ``SELECT 1``), to read the other figures against;
* ``POST /v1/sites/{id}/tasks/bulk`` with 1,000 tasks, ``--bulk-repeats`` times,
  each into a new site, one at a time;
* a 2048 × 2048 site with 1,048,576 obstacles (every other cell of every other row,
  given as MovingAI map text): its create, ``GET``, export and a ``GET /v1/sites``
  page of 20 such sites, each timed once (``--big-site``, on by default).

The load generator is a minimal HTTP/1.1 client on asyncio streams (so the client
costs the 2 cores as little as possible). Latency is from writing the request to
reading the last byte of the answer. Every answer's status is checked. Ratios are
between figures of the same run.
"""

from __future__ import annotations

import asyncio
import functools
import gc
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
from pathlib import Path
from typing import Any

import click

from app.config import PROJECT_ROOT

TARGET_GET_P99_MS = 50.0
TARGET_BULK_S = 1.0
TARGET_BIG_S = 2.0
DEFAULT_POSTGRES = os.environ.get("HVBTA_TEST_POSTGRES_URL", "postgresql://postgres@127.0.0.1:5432/postgres")


@dataclass
class Row:
    backend: str
    operation: str
    requests: int
    concurrency: int
    seconds: float
    requests_per_s: float
    p50_ms: float
    p99_ms: float
    max_ms: float
    target: str
    met: bool


def percentile(values: list[float], q: float) -> float:
    """The ``q``-quantile (0..1) by the nearest-rank method."""
    ordered = sorted(values)
    k = max(0, min(len(ordered) - 1, math.ceil(q * len(ordered)) - 1))
    return ordered[k]


def summarize(backend: str, operation: str, latencies: list[float], seconds: float, concurrency: int,
              target: str, met: Callable[[float, float], bool]) -> Row:
    p50, p99 = percentile(latencies, 0.5) * 1000, percentile(latencies, 0.99) * 1000
    return Row(backend, operation, len(latencies), concurrency, round(seconds, 3), round(len(latencies) / seconds, 1),
               round(p50, 2), round(p99, 2), round(max(latencies) * 1000, 2), target, met(p50, p99))


# --------------------------------------------------------------------------- load generator


async def _read_response(reader: asyncio.StreamReader) -> tuple[int, bytes]:
    head = await reader.readuntil(b"\r\n\r\n")
    lines = head.split(b"\r\n")
    status = int(lines[0].split(b" ", 2)[1])
    length = 0
    for line in lines[1:]:
        name, _, value = line.partition(b":")
        if name.strip().lower() == b"content-length":
            length = int(value.strip())
    body = await reader.readexactly(length) if length else b""
    return status, body


async def _closed_loop(host: str, port: int, request: bytes, total: int, concurrency: int,
                       expect: int) -> tuple[list[float], float]:
    latencies: list[float] = []
    remaining = total

    async def connection() -> None:
        nonlocal remaining
        reader, writer = await asyncio.open_connection(host, port)
        try:
            while remaining > 0:
                remaining -= 1
                start = time.perf_counter()
                writer.write(request)
                status, body = await _read_response(reader)
                latencies.append(time.perf_counter() - start)
                if status != expect:
                    raise RuntimeError(f"expected {expect}, got {status}: {body[:200]!r}")
        finally:
            writer.close()

    start = time.perf_counter()
    await asyncio.gather(*(connection() for _ in range(concurrency)))
    return latencies, time.perf_counter() - start


def load(host: str, port: int, request: bytes, total: int, concurrency: int, expect: int = 200) -> tuple[list[float], float]:
    """Send ``request`` ``total`` times from ``concurrency`` connections; latencies and wall time.

    The client's garbage collector is off while it measures: this process holds the
    ~200,000 objects of its imports, and one full collection (~150 ms here) would
    stall every connection at once and be counted as the server's latency.
    """
    gc.collect()
    gc.disable()
    try:
        import uvloop

        return uvloop.run(_closed_loop(host, port, request, total, concurrency, expect))
    except ImportError:  # pragma: no cover
        return asyncio.run(_closed_loop(host, port, request, total, concurrency, expect))
    finally:
        gc.enable()


def get_request(host: str, port: int, path: str, key: str) -> bytes:
    return (f"GET {path} HTTP/1.1\r\nHost: {host}:{port}\r\nAuthorization: Bearer {key}\r\n"
            "Accept: application/json\r\n\r\n").encode()


# --------------------------------------------------------------------------- server


def free_port() -> int:
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        return sock.getsockname()[1]


class Server:
    """``hvbta serve`` in a child process on ``url``, with an admin key."""

    def __init__(self, database_url: str, data_dir: Path, workers: int) -> None:
        from app.apikeys import create_key
        from app.db import create_db_engine, migrate, session_scope

        migrate(database_url)
        engine = create_db_engine(database_url)
        with session_scope(engine) as session:
            _, self.key = create_key(session, "bench", "admin")
        engine.dispose()
        self.host, self.port = "127.0.0.1", free_port()
        env = os.environ | {"HVBTA_DATABASE_URL": database_url, "HVBTA_DATA_DIR": str(data_dir),
                            "HVBTA_LOG_LEVEL": "WARNING", "HVBTA_AUTH": "on"}
        self.log_path = data_dir / "server.log"
        self.log = self.log_path.open("w")
        self.process = subprocess.Popen(
            [sys.executable, "-m", "app.cli", "serve", "--host", self.host, "--port", str(self.port),
             "--workers", str(workers), "--no-migrate", "--plan-workers", "0", "--no-viewer"],
            env=env, cwd=PROJECT_ROOT, stdout=subprocess.DEVNULL, stderr=self.log,
        )
        self.base = f"http://{self.host}:{self.port}"
        self._wait()

    def _wait(self) -> None:
        import httpx

        deadline = time.monotonic() + 60
        while time.monotonic() < deadline:
            if self.process.poll() is not None:
                raise click.ClickException(f"the server exited: {self.log_tail()}")
            try:
                if httpx.get(f"{self.base}/v1/health", timeout=2).status_code == 200:
                    return
            except httpx.HTTPError:
                pass
            time.sleep(0.2)
        raise click.ClickException("the server did not become healthy within 60 s")

    def log_tail(self) -> str:
        self.log.flush()
        return self.log_path.read_text()[-3000:]

    def stop(self) -> None:
        self.process.terminate()
        try:
            self.process.wait(timeout=20)
        except subprocess.TimeoutExpired:
            self.process.kill()
            self.process.wait()
        self.log.close()


# --------------------------------------------------------------------------- the benchmark


def tasks_document(n: int, width: int, prefix: str) -> list[dict]:
    return [{"name": f"{prefix}{i}", "location": [i % width, i // width], "duration": 1 + i % 5, "priority": i % 3,
             "type": "place" if i % 2 else "transport",
             "requirements": {"payload_kg": {"min": 100 + i % 400}, "reach_m": {"min": "1.5 m"}},
             "depends_on": [f"{prefix}{i - 1}"] if i % 10 else []} for i in range(n)]


BIG_SIDE = 2048
BIG_SITES_LISTED = 20


def big_map() -> str:
    """MovingAI map text of a 2048 × 2048 site with 1,048,576 obstacles (x and y both even)."""
    blocked = "".join("@" if x % 2 == 0 else "." for x in range(BIG_SIDE))
    rows = [blocked if y % 2 == 0 else "." * BIG_SIDE for y in range(BIG_SIDE)]
    return f"type octile\nheight {BIG_SIDE}\nwidth {BIG_SIDE}\nmap\n" + "\n".join(rows) + "\n"


def bench_big_site(backend: str, http: Any, say: Callable[[str], None], sites: int = BIG_SITES_LISTED) -> list[Row]:
    """Create, read, export and list 2048 × 2048 sites with a million obstacles, one request at a time."""
    text = big_map()
    timings: dict[str, list[float]] = {"create": [], "get": [], "export": [], "list": []}

    def timed(name: str, call: Callable[[], Any]) -> Any:
        t0 = time.perf_counter()
        answer = call()
        timings[name].append(time.perf_counter() - t0)
        if answer.status_code >= 300:
            raise click.ClickException(f"{name} of a big site answered {answer.status_code}: {answer.text[:300]}")
        return answer

    for k in range(sites):
        say(f"{backend}: 2048×2048 site with 1,048,576 obstacles, {k + 1}/{sites}")
        site = timed("create", functools.partial(http.post, "/v1/sites", json={"name": f"big {k}", "map": text})).json()
        if k == 0:
            url = f"/v1/sites/{site['id']}"
            timed("get", functools.partial(http.get, url))
            timed("export", functools.partial(http.get, f"{url}/export"))
    page = timed("list", lambda: http.get("/v1/sites", params={"limit": 1000}))
    if len(page.json()["data"]) < sites:
        raise click.ClickException("the list of sites is missing big sites")
    labels = {"create": "POST /v1/sites (2048², 1 M obstacles, map text)", "get": "GET /v1/sites/{id} (2048², 1 M obstacles)",
              "export": "GET /v1/sites/{id}/export (2048², 1 M obstacles)", "list": f"GET /v1/sites ({sites} such sites)"}
    return [summarize(backend, labels[name], values, sum(values), 1, f"< {TARGET_BIG_S:g} s",
                      lambda p50, p99: p99 < TARGET_BIG_S * 1000) for name, values in timings.items()]


def bench_backend(backend: str, database_url: str, *, requests: int, concurrency: int, bulk_repeats: int,
                  workers: int, say: Callable[[str], None], big_site: bool = True) -> list[Row]:
    import httpx

    with tempfile.TemporaryDirectory(prefix="hvbta-bench-") as tmp:
        say(f"{backend}: starting the server ({workers} worker{'s' if workers > 1 else ''})")
        server = Server(database_url, Path(tmp), workers)
        try:
            headers = {"Authorization": f"Bearer {server.key}"}
            with httpx.Client(base_url=server.base, headers=headers, timeout=60) as http:
                site = http.post("/v1/sites", json={"name": "bench", "width": 64, "height": 64}).raise_for_status().json()
                http.post(f"/v1/sites/{site['id']}/tasks/bulk", json={"tasks": tasks_document(100, 64, "t")}).raise_for_status()
                path = f"/v1/sites/{site['id']}/tasks?limit=100"
                page = http.get(path).raise_for_status().json()
                assert len(page["data"]) == 100 and page["total"] == 100
                request = get_request(server.host, server.port, path, server.key)
                say(f"{backend}: GET 100 tasks, warm-up")
                load(server.host, server.port, request, min(500, requests), concurrency)
                say(f"{backend}: GET 100 tasks, {requests} requests from {concurrency} connections")
                latencies, seconds = load(server.host, server.port, request, requests, concurrency)
                rows = [summarize(backend, "GET /v1/sites/{id}/tasks (100 tasks)", latencies, seconds, concurrency,
                                  f"p99 < {TARGET_GET_P99_MS:g} ms", lambda p50, p99: p99 < TARGET_GET_P99_MS)]
                say(f"{backend}: GET /v1/health (the framework's ceiling), {requests} requests")
                health = get_request(server.host, server.port, "/v1/health", server.key)
                latencies, seconds = load(server.host, server.port, health, requests, concurrency)
                rows.append(summarize(backend, "GET /v1/health (ceiling: no key, SELECT 1)", latencies, seconds,
                                      concurrency, "-", lambda p50, p99: True))
                bulk: list[float] = []
                start = time.perf_counter()
                for r in range(bulk_repeats + 1):
                    say(f"{backend}: bulk create of 1,000 tasks, {r}/{bulk_repeats}")
                    target = http.post("/v1/sites", json={"name": f"bulk {r}", "width": 64, "height": 64}).raise_for_status().json()
                    body = {"tasks": tasks_document(1000, 64, "b")}
                    t0 = time.perf_counter()
                    answer = http.post(f"/v1/sites/{target['id']}/tasks/bulk", json=body)
                    elapsed = time.perf_counter() - t0
                    if answer.status_code != 201 or len(answer.json()) != 1000:
                        raise click.ClickException(f"bulk create answered {answer.status_code}: {answer.text[:300]}")
                    if r == 0:  # warm-up
                        start = time.perf_counter()
                        continue
                    bulk.append(elapsed)
                rows.append(summarize(backend, "POST /v1/sites/{id}/tasks/bulk (1,000 tasks)", bulk,
                                      sum(bulk), 1, f"< {TARGET_BULK_S:g} s", lambda p50, p99: p99 < TARGET_BULK_S * 1000))
                del start
                if big_site:
                    http.timeout = httpx.Timeout(300)
                    rows += bench_big_site(backend, http, say)
            return rows
        except Exception as exc:
            raise click.ClickException(f"{backend}: {type(exc).__name__}: {exc}\nserver log:\n{server.log_tail()}") from exc
        finally:
            server.stop()


def postgres_database(admin_url: str) -> tuple[str, Callable[[], None]]:
    """A new empty database on the server of ``admin_url``: its SQLAlchemy URL and a function dropping it."""
    import psycopg

    from app.config import normalize_database_url

    name = f"hvbta_bench_{secrets.token_hex(4)}"
    with psycopg.connect(admin_url, autocommit=True, connect_timeout=5) as conn:
        conn.execute(f'CREATE DATABASE "{name}"')

    def drop() -> None:
        with psycopg.connect(admin_url, autocommit=True, connect_timeout=5) as conn:
            conn.execute(f'DROP DATABASE IF EXISTS "{name}" WITH (FORCE)')

    return normalize_database_url(admin_url.rsplit("/", 1)[0] + "/" + name), drop


def machine_stalls(seconds: float = 2.0, over_ms: float = 5.0) -> list[float]:
    """The pauses (ms, longest first) a busy loop in this process saw in ``seconds``: how long
    the machine itself keeps a runnable process off its core. A pause of the server as long as
    the p99 puts every connection in flight over it, whatever the server does."""
    gaps: list[float] = []
    end = time.perf_counter() + seconds
    last = time.perf_counter()
    while last < end:
        now = time.perf_counter()
        if (now - last) * 1000 > over_ms:
            gaps.append((now - last) * 1000)
        last = now
    return sorted(gaps, reverse=True)


def render(rows: list[Row]) -> str:
    header = ["backend", "operation", "requests", "conc.", "req/s", "p50 ms", "p99 ms", "max ms", "target", "met"]
    table = [header] + [[r.backend, r.operation, str(r.requests), str(r.concurrency), f"{r.requests_per_s:g}",
                         f"{r.p50_ms:.1f}", f"{r.p99_ms:.1f}", f"{r.max_ms:.1f}", r.target, "yes" if r.met else "NO"]
                        for r in rows]
    widths = [max(len(row[i]) for row in table) for i in range(len(header))]
    lines = ["  ".join(cell.ljust(w) for cell, w in zip(row, widths, strict=True)) for row in table]
    lines.insert(1, "  ".join("-" * w for w in widths))
    return "\n".join(lines)


def ratios(rows: list[Row]) -> list[str]:
    out = []
    by = {(r.backend, r.operation): r for r in rows}
    for backend in dict.fromkeys(r.backend for r in rows):
        tasks = by.get((backend, "GET /v1/sites/{id}/tasks (100 tasks)"))
        ceiling = by.get((backend, "GET /v1/health (ceiling: no key, SELECT 1)"))
        if tasks and ceiling:
            out.append(f"{backend}: GET tasks throughput = ×{tasks.requests_per_s / ceiling.requests_per_s:.2f} of GET health")
    for op in dict.fromkeys(r.operation for r in rows):
        sq, pg = by.get(("sqlite", op)), by.get(("postgres", op))
        if sq and pg:
            out.append(f"postgres / sqlite, {op}: throughput ×{pg.requests_per_s / sq.requests_per_s:.2f}, "
                       f"p99 ×{pg.p99_ms / sq.p99_ms:.2f}")
    return out


@click.command()
@click.option("--backend", type=click.Choice(["sqlite", "postgres", "both"]), default="both", show_default=True)
@click.option("--postgres-url", default=DEFAULT_POSTGRES, show_default=True,
              help="A PostgreSQL server (any database on it); the benchmark makes and drops its own database.")
@click.option("--requests", "n_requests", type=click.IntRange(100, 1_000_000), default=3000, show_default=True,
              help="GET requests measured per backend.")
@click.option("--concurrency", type=click.IntRange(1, 1000), default=None,
              help="Requests in flight at once: 100 by default, 1 with --cpu-per-request.")
@click.option("--bulk-repeats", type=click.IntRange(1, 1000), default=10, show_default=True)
@click.option("--workers", type=click.IntRange(1, 64), default=1, show_default=True, help="API processes.")
@click.option("--big-site/--no-big-site", default=True, show_default=True,
              help="Also time 2048×2048 sites with 1,048,576 obstacles (create, get, export, list).")
@click.option("--format", "fmt", type=click.Choice(["text", "json"]), default="text", show_default=True)
@click.option("--cpu-per-request", is_flag=True,
              help="Instead: the server's CPU per warm GET of 100 tasks, in µs, in one process with no network "
                   "(app/bench/read_cpu.py); --requests per round, three rounds, the lowest counts.")
@click.option("--cpu-client", type=click.Choice(["asgi", "httpx", "httpx-gzip"]), default="asgi", show_default=True,
              help="With --cpu-per-request: requests straight into the ASGI app, or through httpx's ASGI transport "
                   "(whose own CPU is then counted too), without gzip or with httpx's own Accept-Encoding (gzip).")
@click.option("--against", type=click.Path(exists=True, file_okay=False, path_type=Path),
              help="With --cpu-per-request: another checkout of the code (the code before), measured in alternation "
                   "with this one, a process per run; the table has both and the ratio.")
@click.option("--pairs", type=click.IntRange(1, 100), default=3, show_default=True,
              help="With --against: runs of each checkout per backend.")
def command(backend: str, postgres_url: str, n_requests: int, concurrency: int | None, bulk_repeats: int, workers: int,
            big_site: bool, fmt: str, cpu_per_request: bool, cpu_client: str, against: Path | None, pairs: int) -> None:
    """Requests/s and p50/p99 latency of the API on SQLite and PostgreSQL (a table)."""
    progress = fmt == "text" and sys.stderr.isatty()

    def say(message: str) -> None:
        if progress:
            click.echo(f"… {message}", err=True)

    if cpu_per_request:
        cpu_command(["sqlite", "postgres"] if backend == "both" else [backend], postgres_url, n_requests, cpu_client,
                    against, pairs, fmt, say, concurrency=concurrency or 1)
        return
    concurrency = concurrency or 100

    rows: list[Row] = []
    notes: list[str] = []
    say("the machine's own pauses: a busy loop for 2 s")
    stalls = machine_stalls()
    for name in (["sqlite", "postgres"] if backend == "both" else [backend]):
        if name == "sqlite":
            with tempfile.TemporaryDirectory(prefix="hvbta-bench-db-") as tmp:
                rows += bench_backend("sqlite", f"sqlite:///{tmp}/bench.db", requests=n_requests, concurrency=concurrency,
                                      bulk_repeats=bulk_repeats, workers=workers, say=say, big_site=big_site)
            continue
        try:
            url, drop = postgres_database(postgres_url)
        except Exception as exc:  # noqa: BLE001 - report and go on with the other backend
            notes.append(f"postgres skipped: cannot create a database on {postgres_url}: {exc}")
            continue
        try:
            rows += bench_backend("postgres", url, requests=n_requests, concurrency=concurrency,
                                  bulk_repeats=bulk_repeats, workers=workers, say=say, big_site=big_site)
        finally:
            drop()
    if fmt == "json":
        click.echo(json.dumps({"rows": [asdict(r) for r in rows], "ratios": ratios(rows), "notes": notes,
                               "cpus": os.cpu_count(), "workers": workers,
                               "machine_stalls_ms": [round(g, 1) for g in stalls[:10]]}, indent=2))
        return
    click.echo(render(rows))
    for line in ratios(rows) + notes:
        click.echo(line)
    worst = f" (longest: {', '.join(f'{g:.0f}' for g in stalls[:3])} ms)" if stalls else ""
    click.echo(f"machine: a busy loop in this process was paused {len(stalls)} times over 5 ms in 2 s before the run{worst}")
    load_avg = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    click.echo(f"({os.cpu_count()} CPUs, load average {load_avg:.2f} at the end, {workers} API process"
               f"{'es' if workers > 1 else ''}; client and server on the same machine)")


def cpu_command(backends: list[str], postgres_url: str, n_requests: int, client: str, against: Path | None, pairs: int,
                fmt: str, say: Callable[[str], None], *, concurrency: int = 1) -> None:
    """``--cpu-per-request``: this checkout alone (one run per backend), or against another in alternation."""
    from app.bench import read_cpu

    options: dict[str, Any] = {"requests": n_requests, "postgres_url": postgres_url, "client": client}
    if concurrency > 1:
        options["concurrency"] = concurrency
    if against is None:
        runs = []
        for name in backends:
            say(f"{name}: {n_requests} warm GETs of 100 tasks, three rounds")
            runs.append(read_cpu.run_in(PROJECT_ROOT, name, **options))
        if fmt == "json":
            click.echo(json.dumps({"runs": runs}, indent=2))
            return
        for run in runs:
            click.echo(f"{run['backend']}: {run['cpu_us']:.1f} µs of CPU per request ({client}; rounds "
                       f"{', '.join(f'{v:.1f}' for v in run['cpu_us_rounds'])})")
        return
    rows = read_cpu.compare(against, PROJECT_ROOT, backends, pairs, say, **options)
    if fmt == "json":
        click.echo(json.dumps({"pairs": rows, "before": str(against), "after": str(PROJECT_ROOT)}, indent=2))
        return
    click.echo(f"before: {against}; after: {PROJECT_ROOT}; {n_requests} requests × 3 rounds per run ({client}, "
               f"{concurrency} at once)")
    click.echo(read_cpu.render(rows))
