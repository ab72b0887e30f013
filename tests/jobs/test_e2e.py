"""End to end over real HTTP with a real worker process: SQLite + huey on SQLite, and PostgreSQL + huey on Redis.

A site, its robots and its tasks are posted one by one, a plan is requested, its
Server-Sent Events are followed until it succeeds, and the result is read back.
"""

from __future__ import annotations

import json
import signal
from pathlib import Path
from typing import Any

import httpx
import pytest

from app.api import create_app
from app.db import create_db_engine
from app.jobs.queue import make_queue
from tests.api.harness import make_api, serve_in_thread
from tests.jobs.conftest import FAST, process_env, table1


def follow(client: httpx.Client, plan_id: int) -> list[dict[str, Any]]:
    seen = []
    with client.stream("GET", f"/v1/plans/{plan_id}/events", timeout=60) as stream:
        assert stream.status_code == 200 and stream.headers["content-type"].startswith("text/event-stream")
        for line in stream.iter_lines():
            if line.startswith("data:"):
                seen.append(json.loads(line[5:]))
    return seen


def run_end_to_end(base: str, headers: dict[str, str]) -> dict[str, Any]:
    doc = table1()
    with httpx.Client(base_url=base, headers=headers, timeout=30) as client:
        site = client.post("/v1/sites", json=doc["site"] | {"attributes": doc["attributes"]})
        assert site.status_code == 201, site.text
        site_id = site.json()["id"]
        for robot in doc["robots"]:
            assert client.post(f"/v1/sites/{site_id}/robots", json=robot).status_code == 201
        for task in doc["tasks"]:
            assert client.post(f"/v1/sites/{site_id}/tasks", json=task).status_code == 201
        accepted = client.post(f"/v1/sites/{site_id}/plans", json={"options": {"method": "borda"}},
                               headers={"Idempotency-Key": "e2e-1"})
        assert accepted.status_code == 202, accepted.text
        location = accepted.headers["location"]
        seen = [event["status"] for event in follow(client, accepted.json()["id"])]
        # the stream's first look may already find the plan done (a fast worker): the statuses only move forward
        order = ["queued", "running", "succeeded"]
        assert seen and seen[-1] == "succeeded" and seen == sorted(seen, key=order.index), seen
        plan = client.get(location).json()
        assert plan["status"] == "succeeded" and plan["attempts"] == 1
        result = plan["result"]
        assert result["assignment"] == {"A": ["Place Wall Panel"], "C": ["Transport Module"]}
        assert result["votes"]["method"] == "borda" and result["metrics"]["validation"]["valid"]
        return plan


@pytest.mark.slow
def test_sqlite_and_huey_on_sqlite(tmp_path: Path, worker_process):
    from app.db import migrate

    url = f"sqlite:///{tmp_path / 'hvbta.db'}"
    migrate(url)
    engine = create_db_engine(url)
    with make_api("sqlite", url, engine, tmp_path, **FAST) as api:
        worker = worker_process(process_env(api))
        with serve_in_thread(api.app) as base:
            plan = run_end_to_end(base, api.admin)
        assert plan["worker_id"].split(":")[1] == str(worker.process.pid)
        assert (tmp_path / "queue.db").exists()
    engine.dispose()


@pytest.mark.slow
@pytest.mark.postgres
@pytest.mark.redis
def test_postgres_and_huey_on_redis(tmp_path: Path, worker_process, module_postgres_url: str, redis_url: str,
                                    redis_prefix: str):
    import redis

    engine = create_db_engine(module_postgres_url)
    with make_api("postgres", module_postgres_url, engine, tmp_path, queue_url=redis_url, queue_name=redis_prefix,
                  **FAST) as api:
        worker = worker_process(process_env(api))
        with serve_in_thread(create_app(api.settings, engine=engine)) as base:
            plan = run_end_to_end(base, api.admin)
        assert plan["worker_id"].split(":")[1] == str(worker.process.pid)
        assert not (tmp_path / "queue.db").exists()  # the queue is Redis, under this run's own prefix
        worker.signal(signal.SIGTERM)
        assert worker.wait(30) == 0
        site = api.client.post("/v1/sites/import", json=table1(), headers=api.admin).json()
        waiting = api.client.post(f"/v1/sites/{site['id']}/plans", json={}, headers=api.admin).json()
        client = redis.Redis.from_url(redis_url)
        assert client.llen(f"huey.redis.{redis_prefix}") == 1  # the id waits under the queue name, kept as given
        queue = make_queue(api.settings)
        assert queue.pending_ids() == [waiting["id"]]
        queue.close()
    engine.dispose()
