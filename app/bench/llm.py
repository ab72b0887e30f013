"""``hvbta bench llm``: the LLM stage's wall time by concurrency, and with the database cache.

Runs the stage (:class:`app.llm.stage.LLMScorer`) on a generated construction site whose
free-text tasks make every robot's cell undetermined, against the tests' local
OpenAI-compatible server (``tests/llm/fake_llm.py``, so it needs a checkout) answering each
request after ``--latency`` seconds, through litellm's ``openai/`` provider. Per concurrency:
the stage's median wall time, the ratio to concurrency 1 in the same run, and the ideal
ratio ``ceil(prompts / 1) / ceil(prompts / c)``. Then one plan with a SQLite answer cache
in a temporary directory: the first fills it, the same plan again (median of ``--repeat``)
makes no request.
"""

from __future__ import annotations

import json
import math
import statistics
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import click

from app.config import PROJECT_ROOT


def _server_module() -> Any:
    if str(PROJECT_ROOT) not in sys.path:
        sys.path.insert(0, str(PROJECT_ROOT))
    try:
        from tests.llm import fake_llm
    except ImportError as exc:  # an installed package without the tests
        raise click.ClickException(f"the local LLM server of tests/llm/fake_llm.py is not available: {exc}") from None
    return fake_llm


def _concurrency(text: str) -> list[int]:
    try:
        values = [int(x) for x in text.split(",") if x.strip()]
    except ValueError:
        raise click.BadParameter(f"{text!r} is not a comma-separated list of whole numbers", param_hint="--concurrency") from None
    if not values or any(not 1 <= v <= 64 for v in values):
        raise click.BadParameter("each value must be from 1 to 64", param_hint="--concurrency")
    return sorted(set(values) | {1})


@click.command("llm")
@click.option("--robots", type=click.IntRange(1, 500), default=24, show_default=True, help="Robots on the site.")
@click.option("--free-text-tasks", type=click.IntRange(1, 100), default=8, show_default=True,
              help="Tasks described only in words (each robot's cell with them is undetermined).")
@click.option("--latency", type=click.FloatRange(0, 10), default=0.2, show_default=True,
              help="Seconds the local server waits before each answer.")
@click.option("--concurrency", "concurrency_text", default="1,2,4,8", show_default=True, help="Concurrency levels to run.")
@click.option("--repeat", type=click.IntRange(1, 20), default=3, show_default=True, help="Runs per level (median).")
@click.option("--format", "fmt", type=click.Choice(["table", "json"]), default="table", show_default=True)
def command(robots: int, free_text_tasks: int, latency: float, concurrency_text: str, repeat: int, fmt: str) -> None:
    """The LLM stage's wall time by concurrency against a local server, and a cached re-plan."""
    levels = _concurrency(concurrency_text)
    fake_llm = _server_module()
    from app.db import create_db_engine, migrate
    from app.engine.profiles import load_scenario
    from app.engine.scenarios import generate
    from app.engine.suitability import compute_suitability
    from app.llm.config import LLMConfig
    from app.llm.database import DatabaseAnswerCache
    from app.llm.stage import make_hooks

    doc = generate(robots, free_text_tasks + 1, seed=1, free_text_tasks=free_text_tasks)
    scenario = load_scenario(doc)
    matrix = compute_suitability(scenario)
    server = fake_llm.FakeLLMServer().start()
    good = fake_llm.scores(fake_llm.anchoring_scores)

    def slow(body: dict[str, Any]) -> Any:
        reply = good(body)
        reply.delay_s = latency
        return reply

    def config(c: int) -> LLMConfig:
        return LLMConfig(model="openai/gpt-4o-mini", api_base=server.url, api_key="bench", max_concurrency=c,
                         max_calls_per_plan=100_000, timeout_s=60)

    def stage_run(c: int, cache: Any = None) -> tuple[float, dict[str, Any]]:
        stage, _ = make_hooks(config(c), cache)
        t0 = time.perf_counter()
        _, report = stage.score(scenario, matrix)
        return time.perf_counter() - t0, report

    rows: list[dict[str, Any]] = []
    try:
        server.reset(slow)
        stage_run(1)  # warm-up: litellm's import and first connection
        base = None
        for c in levels:
            times: list[float] = []
            report: dict[str, Any] = {}
            for _ in range(repeat):
                server.reset(slow)
                seconds, report = stage_run(c)
                times.append(seconds)
            median = statistics.median(times)
            base = median if c == 1 else base
            prompts = report["prompts"]
            rows.append({"case": f"concurrency {c}", "cells": report["llm_cells"], "prompts": prompts,
                         "requests": len(server.requests), "max_in_flight": server.max_in_flight,
                         "seconds": round(median, 3), "speedup": round((base or median) / median, 2),
                         "ideal": round(math.ceil(prompts / 1) / math.ceil(prompts / c), 2),
                         "tokens": report["usage"]["total_tokens"], "cost_usd": report["usage"]["cost_usd"]})
        with tempfile.TemporaryDirectory() as tmp:
            url = f"sqlite:///{Path(tmp) / 'hvbta.db'}"
            migrate(url)
            engine = create_db_engine(url)
            c = max(levels)
            try:
                for case, runs in (("database cache, first plan", 1), ("database cache, same plan again", repeat)):
                    times = []
                    for _ in range(runs):
                        server.reset(slow)
                        seconds, report = stage_run(c, DatabaseAnswerCache(engine))
                        times.append(seconds)
                    seconds = statistics.median(times)
                    rows.append({"case": f"{case} (concurrency {c})", "cells": report["llm_cells"],
                                 "prompts": report["prompts"], "requests": len(server.requests),
                                 "max_in_flight": server.max_in_flight, "seconds": round(seconds, 3),
                                 "speedup": round((base or seconds) / seconds, 2), "ideal": None,
                                 "tokens": report["usage"]["total_tokens"], "cost_usd": report["usage"]["cost_usd"]})
            finally:
                engine.dispose()
    finally:
        server.stop()
    if fmt == "json":
        click.echo(json.dumps(rows, indent=1))
        return
    header = ["case", "cells", "prompts", "requests", "max_in_flight", "seconds", "speedup", "ideal", "tokens", "cost_usd"]
    table = [[str(r[h]) if r[h] is not None else "–" for h in header] for r in rows]
    widths = [max(len(x) for x in col) for col in zip(header, *table)]
    for line in [header, ["-" * w for w in widths], *table]:
        click.echo("| " + " | ".join(x.ljust(w) for x, w in zip(line, widths)) + " |")
    click.echo(f"{robots} robots × {free_text_tasks} free-text tasks, server latency {latency:g} s, median of {repeat}; "
               "speedup: concurrency 1's seconds over this row's (same run); ideal: ceil(prompts) / ceil(prompts / c).")
