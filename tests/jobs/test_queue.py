"""The queue from Settings: huey on SQLite in the data directory, or on Redis under the queue name."""

from __future__ import annotations

from pathlib import Path

import pytest
from huey import RedisHuey, SqliteHuey
from pydantic import ValidationError

from app.config import Settings
from app.jobs.healthcheck import health_file
from app.jobs.queue import QueueError, consumer_options, describe, make_queue, queue_file


def test_the_embedded_queue_is_a_sqlite_file_in_the_data_directory(tmp_path: Path):
    settings = Settings(data_dir=tmp_path / "data", queue_name="yard-1")
    queue = make_queue(settings)
    assert isinstance(queue.huey, SqliteHuey) and queue_file(settings) == (tmp_path / "data" / "queue.db").resolve()
    queue.submit(41)
    queue.submit(42)
    assert queue.pending() == 2 and queue.pending_ids() == [41, 42]
    other = make_queue(Settings(data_dir=tmp_path / "data", queue_name="yard-2"))  # same file, another queue
    assert other.pending() == 0
    assert "huey on SQLite" in describe(settings) and "queue yard-1" in describe(settings)
    queue.close()
    other.close()


@pytest.mark.redis
def test_redis_keys_carry_the_queue_name_exactly(redis_url: str, redis_prefix: str, tmp_path: Path):
    import redis

    settings = Settings(data_dir=tmp_path, queue_url=redis_url, queue_name=f"{redis_prefix}-q.1")
    queue = make_queue(settings)
    assert isinstance(queue.huey, RedisHuey)
    queue.submit(7)
    client = redis.Redis.from_url(redis_url)
    assert client.llen(f"huey.redis.{redis_prefix}-q.1") == 1  # not cleaned to "…q1": runs never share keys
    assert queue.pending_ids() == [7]
    assert not (tmp_path / "queue.db").exists()
    assert "huey on Redis" in describe(settings) and f"key prefix {redis_prefix}-q.1" in describe(settings)
    queue.huey.flush()
    queue.close()


def test_an_unreachable_queue_is_a_clear_error(tmp_path: Path):
    queue = make_queue(Settings(data_dir=tmp_path, queue_url="redis://127.0.0.1:1/0"))
    with pytest.raises(QueueError, match="cannot enqueue plan 3 on huey on Redis redis://127.0.0.1:1/0"):
        queue.submit(3)
    with pytest.raises(QueueError, match="does not answer"):
        queue.ping()
    (tmp_path / "blocked").write_text("a file where the data directory should be")
    with pytest.raises(QueueError, match="cannot open the queue file"):
        make_queue(Settings(data_dir=tmp_path / "blocked"))


def test_redis_passwords_are_not_shown(tmp_path: Path):
    text = describe(Settings(data_dir=tmp_path, queue_url="redis://user:s3cret@cache:6379/2"))
    assert "s3cret" not in text and "cache:6379/2" in text


def test_polling_is_tuned_from_settings():
    options = consumer_options(Settings(queue_poll_seconds=0.2))
    assert options["max_delay"] == 0.2 and options["initial_delay"] == 0.01 and options["workers"] == 1
    assert options["worker_type"] == "thread" and options["periodic"] is False
    assert consumer_options(Settings(queue_poll_seconds=0.005))["initial_delay"] == 0.005


def test_worker_settings_and_their_wrong_values(tmp_path: Path, monkeypatch):
    for key, value in {"HVBTA_HEARTBEAT_SECONDS": "0.5", "HVBTA_HEARTBEAT_TIMEOUT_SECONDS": "4", "HVBTA_MAX_ATTEMPTS": "5",
                       "HVBTA_PROGRESS_SECONDS": "0.3", "HVBTA_SHUTDOWN_GRACE_SECONDS": "7",
                       "HVBTA_PLAN_OVERRUN_SECONDS": "9", "HVBTA_EVENTS_POLL_SECONDS": "0.5",
                       "HVBTA_WORKER_HEALTH_FILE": str(tmp_path / "alive")}.items():
        monkeypatch.setenv(key, value)
    s = Settings()
    assert (s.heartbeat_seconds, s.heartbeat_timeout_seconds, s.max_attempts, s.progress_seconds) == (0.5, 4, 5, 0.3)
    assert (s.shutdown_grace_seconds, s.plan_overrun_seconds, s.events_poll_seconds) == (7, 9, 0.5)
    assert health_file(s) == tmp_path / "alive"
    for key, value, needle in [("HVBTA_PROGRESS_SECONDS", "0", "progress_seconds"),
                               ("HVBTA_PLAN_OVERRUN_SECONDS", "-5", "plan_overrun_seconds"),
                               ("HVBTA_EVENTS_POLL_SECONDS", "99", "events_poll_seconds"),
                               ("HVBTA_PLAN_TIME_LIMIT_SECONDS", "0", "plan_time_limit_seconds"),
                               ("HVBTA_QUEUE_URL", "amqp://rabbit", "queue_url"),
                               ("HVBTA_QUEUE_NAME", "", "queue_name"),
                               ("HVBTA_HEARTBEAT_TIMEOUT_SECONDS", "0.9", "heartbeat_timeout_seconds")]:
        monkeypatch.setenv(key, value)
        with pytest.raises(ValidationError) as info:
            Settings()
        assert needle in str(info.value), (key, str(info.value))
        monkeypatch.delenv(key)
