"""The server's CPU per request of a warm list page: ``hvbta bench api --cpu-per-request``.

In one process, for one backend: a fresh database (a temp SQLite file, or a temporary
PostgreSQL database dropped afterwards), migrated; the app of :func:`app.api.main.create_app`
on it, its lifespan started; an admin key; a site with 100 tasks posted through the app. Then
``GET /v1/sites/{id}/tasks?limit=100`` with the key is sent ``warmup`` times and then
``rounds`` times ``requests`` times straight into the ASGI app (a minimal ASGI caller: no
network, no HTTP client, so nearly all the CPU counted is the app's own; one request after
another, or ``concurrency`` at once as asyncio tasks), each answer checked
(200 and the same bytes). The figure is ``time.process_time()`` (every thread of the process,
user and system: the PostgreSQL socket's system calls count) per request, in µs; the lowest
round is the reading (a busy machine only ever adds to it). The collector is run and the
objects made so far frozen first, as ``hvbta serve`` does.

The module imports only what every version of the app has had (``create_app``, ``Settings``,
``create_key``, ``migrate``), and nothing of the app at import time, so the same file can
measure another checkout: :func:`compare` runs it there and here in alternation, one process
per run, with ``python -c`` in that checkout's folder (whose ``app`` package is then imported).
"""

from __future__ import annotations

import asyncio
import cProfile
import gc
import importlib
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from app.bench.api import DEFAULT_POSTGRES, postgres_database

TASKS = 100
PAGE = f"limit={TASKS}"


# --------------------------------------------------------------------------- a minimal ASGI caller


async def call(app: Any, method: str, path: str, *, query: str = "", headers: dict[str, str] | None = None,
               body: bytes = b"") -> tuple[int, bytes]:
    """``method path?query`` sent straight to the ASGI ``app``: its status and body."""
    raw = [(b"host", b"bench"), (b"accept", b"application/json")]
    raw += [(k.lower().encode("latin-1"), v.encode("latin-1")) for k, v in (headers or {}).items()]
    if body:
        raw += [(b"content-type", b"application/json"), (b"content-length", str(len(body)).encode())]
    scope = {"type": "http", "asgi": {"version": "3.0"}, "http_version": "1.1", "method": method, "scheme": "http",
             "path": path, "raw_path": path.encode(), "query_string": query.encode(), "root_path": "",
             "headers": raw, "client": ("127.0.0.1", 50000), "server": ("127.0.0.1", 8000), "state": {}}
    sent = False
    status = 0
    chunks: list[bytes] = []

    async def receive() -> dict[str, Any]:
        nonlocal sent
        if not sent:
            sent = True
            return {"type": "http.request", "body": body, "more_body": False}
        await asyncio.Event().wait()  # the client never leaves before the answer
        return {"type": "http.disconnect"}

    async def send(message: dict[str, Any]) -> None:
        nonlocal status
        if message["type"] == "http.response.start":
            status = message["status"]
        elif message["type"] == "http.response.body":
            chunks.append(message.get("body", b""))

    await app(scope, receive, send)
    return status, b"".join(chunks)


async def _lifespan(event: str, queue: asyncio.Queue, done: asyncio.Queue) -> None:
    await queue.put({"type": f"lifespan.{event}"})
    message = await done.get()
    if not message["type"].endswith(".complete"):
        raise RuntimeError(f"lifespan {event} failed: {message}")


# --------------------------------------------------------------------------- one run


def tasks_document(n: int, width: int) -> list[dict[str, Any]]:
    """``n`` tasks as ``hvbta bench api`` posts them (requirements, dependencies, two types)."""
    return [{"name": f"t{i}", "location": [i % width, i // width], "duration": 1 + i % 5, "priority": i % 3,
             "type": "place" if i % 2 else "transport",
             "requirements": {"payload_kg": {"min": 100 + i % 400}, "reach_m": {"min": "1.5 m"}},
             "depends_on": [f"t{i - 1}"] if i % 10 else []} for i in range(n)]


async def _measure(app: Any, key: str, requests: int, rounds: int, warmup: int, client: str,
                   profile: str | None = None, concurrency: int = 1) -> dict[str, Any]:
    lifespan_in: asyncio.Queue = asyncio.Queue()
    lifespan_out: asyncio.Queue = asyncio.Queue()
    lifespan = asyncio.ensure_future(app({"type": "lifespan", "asgi": {"version": "3.0"}, "state": {}},
                                         lifespan_in.get, lifespan_out.put))
    await _lifespan("startup", lifespan_in, lifespan_out)
    try:
        auth = {"Authorization": f"Bearer {key}"}
        status, body = await call(app, "POST", "/v1/sites", headers=auth,
                                  body=json.dumps({"name": "bench", "width": 64, "height": 64}).encode())
        if status != 201:
            raise RuntimeError(f"create site: {status} {body[:300]!r}")
        site = json.loads(body)["id"]
        status, body = await call(app, "POST", f"/v1/sites/{site}/tasks/bulk", headers=auth,
                                  body=json.dumps({"tasks": tasks_document(TASKS, 64)}).encode())
        if status != 201:
            raise RuntimeError(f"post tasks: {status} {body[:300]!r}")
        path = f"/v1/sites/{site}/tasks"
        status, page = await call(app, "GET", path, query=PAGE, headers=auth)
        document = json.loads(page)
        if status != 200 or len(document["data"]) != TASKS or document["total"] != TASKS:
            raise RuntimeError(f"the page: {status} {page[:300]!r}")

        if client in ("httpx", "httpx-gzip"):
            import httpx

            encoding = {} if client == "httpx-gzip" else {"Accept-Encoding": "identity"}  # as the ASGI caller: no gzip
            http = httpx.AsyncClient(transport=httpx.ASGITransport(app=app), base_url="http://bench", headers=auth | encoding)

            async def get() -> tuple[int, bytes]:
                answer = await http.get(path, params={"limit": TASKS})
                return answer.status_code, answer.content
        else:

            async def get() -> tuple[int, bytes]:
                return await call(app, "GET", path, query=PAGE, headers=auth)

        async def one_after_another(n: int) -> None:
            for _ in range(n):
                status, body = await get()
                if status != 200 or body != page:
                    raise RuntimeError(f"GET {path}: {status} {body[:300]!r}")

        async def run(n: int) -> None:
            shares = [n // concurrency + (1 if k < n % concurrency else 0) for k in range(concurrency)]
            await asyncio.gather(*(one_after_another(share) for share in shares))

        await run(warmup)
        gc.collect()
        gc.freeze()
        cpu: list[float] = []
        wall: list[float] = []
        profiler = _Profiler(profile)
        for _ in range(rounds):
            w0, c0 = time.perf_counter(), time.process_time()
            profiler.start()
            await run(requests)
            profiler.stop()
            c1, w1 = time.process_time(), time.perf_counter()
            cpu.append((c1 - c0) / requests * 1e6)
            wall.append((w1 - w0) / requests * 1e6)
        profiler.save()
        return {"cpu_us": round(min(cpu), 1), "cpu_us_rounds": [round(v, 1) for v in cpu],
                "wall_us_rounds": [round(v, 1) for v in wall], "page_bytes": len(page)}
    finally:
        await _lifespan("shutdown", lifespan_in, lifespan_out)
        await lifespan


class _Profiler:
    """Nothing (no file), cProfile on process CPU (``FILE.prof``, for pstats or snakeviz), or a sampling
    profile by pyinstrument if it is installed (``FILE.txt``, a call tree as text: it distorts less)."""

    def __init__(self, path: str | None) -> None:
        self.path, self.tool = path, None if path is None else "pyinstrument" if path.endswith(".txt") else "cProfile"
        self._profile: Any = None
        if self.tool == "pyinstrument":
            self._profile = importlib.import_module("pyinstrument").Profiler(interval=0.001, async_mode="disabled")
        elif self.tool == "cProfile":
            self._profile = cProfile.Profile(time.process_time)

    def start(self) -> None:
        if self._profile is not None:
            self._profile.start() if self.tool == "pyinstrument" else self._profile.enable()

    def stop(self) -> None:
        if self._profile is not None:
            self._profile.stop() if self.tool == "pyinstrument" else self._profile.disable()

    def save(self) -> None:
        if self.path is None:
            return
        if self.tool == "pyinstrument":
            Path(self.path).write_text(self._profile.output_text(unicode=True))
        else:
            self._profile.dump_stats(self.path)


def measure(backend: str, *, requests: int = 3000, rounds: int = 3, warmup: int = 300,
            postgres_url: str = DEFAULT_POSTGRES, loop: str = "uvloop", client: str = "asgi",
            profile: str | None = None, concurrency: int = 1) -> dict[str, Any]:
    """µs of process CPU per warm ``GET /v1/sites/{id}/tasks?limit=100`` of this checkout's app on ``backend``."""
    import logging

    from app.api.main import create_app
    from app.apikeys import create_key
    from app.config import Settings
    from app.db import create_db_engine, migrate, session_scope

    logging.getLogger("hvbta").setLevel(logging.WARNING)
    with tempfile.TemporaryDirectory(prefix="hvbta-cpu-") as tmp:
        drop: Callable[[], None] = lambda: None  # noqa: E731
        url = f"sqlite:///{tmp}/bench.db"
        if backend == "postgres":
            url, drop = postgres_database(postgres_url)
        try:
            migrate(url)
            settings = Settings(database_url=url, data_dir=Path(tmp), auth="on")
            engine = create_db_engine(url, pool_size=settings.db_pool_size)
            try:
                with session_scope(engine) as session:
                    _, key = create_key(session, "bench", "admin")
                app = create_app(settings, engine=engine)
                runner: Callable[[Any], Any] = asyncio.run
                if loop == "uvloop":
                    import uvloop

                    runner = uvloop.run
                result = runner(_measure(app, key, requests, rounds, warmup, client, profile, concurrency))
            finally:
                gc.unfreeze()
                engine.dispose()
        finally:
            drop()
    import app as package

    return {"backend": backend, "code": str(Path(package.__file__).resolve().parent.parent), "requests": requests,
            "rounds": rounds, "loop": loop, "client": client, "concurrency": concurrency} | result


# --------------------------------------------------------------------------- before / after


def run_in(checkout: Path, backend: str, **options: Any) -> dict[str, Any]:
    """:func:`measure` of ``checkout``'s app (its own ``app`` package), in a new process."""
    args = [f"--backend={backend}"] + [f"--{k.replace('_', '-')}={v}" for k, v in options.items()]
    code = ("import runpy, sys; sys.argv = ['read_cpu', *sys.argv[1:]]; "
            f"runpy.run_path({str(Path(__file__).resolve())!r}, run_name='__main__')")
    env = os.environ | {"PYTHONPATH": str(checkout)}
    done = subprocess.run([sys.executable, "-c", code, *args], cwd=checkout, env=env, capture_output=True, text=True,
                          check=False)
    if done.returncode != 0:
        raise RuntimeError(f"the run in {checkout} failed:\n{done.stderr[-3000:]}")
    result: dict[str, Any] = json.loads(done.stdout.strip().splitlines()[-1])
    if Path(result["code"]) != checkout.resolve():
        raise RuntimeError(f"the run in {checkout} imported the app of {result['code']}")
    return result


def compare(before: Path, after: Path, backends: list[str], pairs: int, say: Callable[[str], None],
            **options: Any) -> list[dict[str, Any]]:
    """``pairs`` runs of each checkout per backend, back to back, the order swapped every pair."""
    rows = []
    for backend in backends:
        for k in range(pairs):
            order = [("before", before), ("after", after)] if k % 2 == 0 else [("after", after), ("before", before)]
            got = {}
            for label, checkout in order:
                say(f"{backend}: pair {k + 1}/{pairs}, {label}")
                got[label] = run_in(checkout, backend, **options)
            rows.append({"backend": backend, "pair": k + 1, "before_us": got["before"]["cpu_us"],
                         "after_us": got["after"]["cpu_us"], "ratio": round(got["after"]["cpu_us"] / got["before"]["cpu_us"], 3),
                         "before_rounds": got["before"]["cpu_us_rounds"], "after_rounds": got["after"]["cpu_us_rounds"]})
    return rows


def render(rows: list[dict[str, Any]]) -> str:
    lines = ["backend   pair  before µs  after µs  after/before"]
    for r in rows:
        lines.append(f"{r['backend']:<9} {r['pair']:>4}  {r['before_us']:>9.1f}  {r['after_us']:>8.1f}  ×{r['ratio']:.3f}")
    for backend in dict.fromkeys(r["backend"] for r in rows):
        mine = [r for r in rows if r["backend"] == backend]
        before = statistics.median(r["before_us"] for r in mine)
        after = statistics.median(r["after_us"] for r in mine)
        lines.append(f"{backend}: median {before:.1f} µs before, {after:.1f} µs after: ×{after / before:.3f} "
                     f"(pairs ×{min(r['ratio'] for r in mine):.3f}–×{max(r['ratio'] for r in mine):.3f})")
    return "\n".join(lines)


def _main() -> None:
    """The child's entry (``python -c`` through :func:`run_in`, or ``python -m app.bench.read_cpu``): one JSON line."""
    import argparse

    parser = argparse.ArgumentParser(description=__doc__.split("\n", 1)[0])
    parser.add_argument("--backend", choices=["sqlite", "postgres"], required=True)
    parser.add_argument("--requests", type=int, default=3000)
    parser.add_argument("--rounds", type=int, default=3)
    parser.add_argument("--warmup", type=int, default=300)
    parser.add_argument("--postgres-url", default=DEFAULT_POSTGRES)
    parser.add_argument("--loop", choices=["uvloop", "asyncio"], default="uvloop")
    parser.add_argument("--client", choices=["asgi", "httpx", "httpx-gzip"], default="asgi")
    parser.add_argument("--concurrency", type=int, default=1, help="requests in flight at once (asyncio tasks)")
    parser.add_argument("--profile", metavar="FILE", help="profile the measured rounds: FILE.prof (cProfile) or FILE.txt "
                                                          "(pyinstrument, if installed); use --rounds 1 with .txt")
    args = parser.parse_args()
    print(json.dumps(measure(args.backend, requests=args.requests, rounds=args.rounds, warmup=args.warmup,
                             postgres_url=args.postgres_url, loop=args.loop, client=args.client,
                             profile=args.profile, concurrency=args.concurrency)))


if __name__ == "__main__":
    _main()
