"""The one Settings object of the service.

Every configuration value is an ``HVBTA_*`` environment variable (or a line in a
``.env`` file in the working directory). Read it with :func:`get_settings`; tests
call ``get_settings.cache_clear()`` after changing the environment.
"""

from __future__ import annotations

import re
from functools import lru_cache
from pathlib import Path
from typing import Literal

from pydantic import Field, field_validator, model_validator
from pydantic_settings import BaseSettings, SettingsConfigDict

PROJECT_ROOT = Path(__file__).resolve().parent.parent


def normalize_database_url(url: str) -> str:
    """Map ``postgres://`` and ``postgresql://`` URLs to the psycopg 3 driver."""
    for prefix in ("postgres://", "postgresql://"):
        if url.startswith(prefix):
            return "postgresql+psycopg://" + url[len(prefix):]
    return url


class Settings(BaseSettings):
    """Configuration of the API, the worker, the viewer and the CLI."""

    model_config = SettingsConfigDict(
        env_prefix="HVBTA_", env_file=".env", extra="ignore", validate_default=True
    )

    # storage
    data_dir: Path = Field(Path("./var"), description="Where the embedded SQLite database and queue live.")
    database_url: str = Field(
        "",
        description="SQLAlchemy URL; empty means a SQLite file `hvbta.db` in the data directory. "
        "`postgres://` URLs are mapped to psycopg.",
    )
    queue_url: str = Field(
        "",
        description="Job queue: empty means huey on a SQLite file in the data directory; `redis://host:port/db` for Redis.",
    )
    queue_name: str = Field("hvbta", description="huey queue name (also the Redis key prefix).")

    # API
    host: str = Field("127.0.0.1", description="Address `hvbta serve` binds the API to.")
    port: int = Field(8000, description="Port of the API.")
    auth: Literal["on", "off"] = Field("on", description="`off` disables API keys (local demos only).")
    max_grid_cells_per_side: int = Field(2048, description="Largest accepted site width or height.")
    max_body_bytes: int = Field(10 * 1024 * 1024, description="Largest accepted request body.")
    page_size_max: int = Field(1000, description="Largest `limit` a list accepts.")
    idempotency_ttl_hours: float = Field(
        24.0, gt=0, description="How long the first answer to a POST with an Idempotency-Key is kept for retries."
    )
    page_cache_bytes: int = Field(
        32 * 1024 * 1024, ge=0,
        description="Memory per API process for the robot and task pages it keeps, valid while the site's revision holds (0: none).",
    )
    db_pool_size: int = Field(
        20, ge=1, le=1000,
        description="Database connections per API process, and so the requests it works on at once (the rest wait their turn).",
    )
    static_dir: Path = Field(PROJECT_ROOT / "static", description="The dashboard's files, served at `/`.")
    cors_origins: list[str] = Field(default_factory=list, description="Origins allowed by CORS (JSON list).")

    # worker and jobs
    worker_concurrency: int = Field(
        1, ge=0, le=64, description="Worker processes started by `hvbta worker` / `hvbta serve` (serve: 0 runs none)."
    )
    heartbeat_seconds: float = Field(2.0, gt=0, le=3600, description="How often a running plan's heartbeat is written.")
    heartbeat_timeout_seconds: float = Field(
        30.0, gt=0, le=86_400,
        description="A running plan whose heartbeat is older than this is taken over by another worker.",
    )
    max_attempts: int = Field(3, ge=1, le=100, description="How many times a plan is started before it fails for good.")
    plan_time_limit_seconds: float = Field(
        60.0, gt=0, le=86_400, description="Default time limit of a plan's path planning."
    )
    queue_poll_seconds: float = Field(
        0.05, gt=0, le=10,
        description="Longest pause between two looks at an empty queue (huey on SQLite; Redis waits on the list instead).",
    )
    progress_seconds: float = Field(
        0.5, gt=0, le=60, description="A running plan's progress is written to its row at most this often."
    )
    shutdown_grace_seconds: float = Field(
        10.0, ge=0, le=3600,
        description="On SIGTERM a running plan may finish within this long; then it is handed back to the queue.",
    )
    plan_overrun_seconds: float = Field(
        60.0, gt=0, le=86_400,
        description="A plan still running this long after its own time limit is stopped and fails.",
    )
    events_poll_seconds: float = Field(
        0.25, gt=0, le=10, description="How often `/v1/plans/{id}/events` looks at the plan for changes."
    )
    worker_health_file: Path | None = Field(
        None, description="File a worker touches while alive (Docker healthcheck); default: in the temp directory."
    )

    # LLM
    llm_model: str = Field("", description="litellm model string, e.g. `openai/gpt-4.1-mini`; empty: no LLM.")
    llm_api_base: str = Field("", description="Base URL of the model's API (e.g. a local OpenAI-compatible server).")
    llm_api_key: str = Field("", description="API key passed to litellm; the provider's usual variable also works.")
    llm_timeout_seconds: float = Field(30.0, gt=0, le=3600, allow_inf_nan=False, description="Timeout of one LLM request.")
    llm_max_concurrency: int = Field(4, ge=1, le=64, description="LLM requests in flight at once.")
    llm_max_calls_per_plan: int = Field(
        50, ge=0, le=100_000, description="Budget of LLM requests one plan may make (corrections and adjudications "
        "included; 0: answers come only from the cache)."
    )
    llm_max_robots_per_prompt: int = Field(
        12, ge=1, le=200, description="Robots one scoring prompt asks about (a task with more candidates gets several prompts)."
    )
    llm_retries: int = Field(
        2, ge=0, le=10, description="Retries of an LLM request answered 429 or 5xx or whose connection failed (each "
        "from the plan's budget; timeouts are not retried)."
    )
    llm_retry_backoff_seconds: float = Field(
        1.0, ge=0, le=60, allow_inf_nan=False,
        description="Wait before the first LLM retry, doubled for each further one (a `Retry-After` up to 30 s is honoured).",
    )
    llm_adjudication_margin: float = Field(
        0.05, ge=0, le=1,
        description="Adjudicate with the LLM when the hybrid's top two candidates are closer than this.",
    )

    # viewer
    viewer_host: str = Field("127.0.0.1", description="Address of the viser viewer.")
    viewer_port: int = Field(8080, ge=0, le=65535, description="Port of the viser viewer (0: any free port).")
    viewer_poll_seconds: float = Field(2.0, gt=0, le=3600, description="How often the viewer looks for new plans.")
    viewer_url: str = Field("", description="The viewer's address as browsers reach it (behind a proxy: its public URL); "
                            "empty: http://HVBTA_VIEWER_HOST:HVBTA_VIEWER_PORT/. The viewer accepts its host name.")

    @property
    def effective_viewer_url(self) -> str | None:
        """The viewer's URL for links (None: a free port that only the viewer knows)."""
        if self.viewer_url:
            return self.viewer_url.rstrip("/") + "/"
        if self.viewer_port == 0:
            return None
        host = f"[{self.viewer_host}]" if ":" in self.viewer_host else self.viewer_host
        return f"http://{host}:{self.viewer_port}/"

    # logging
    log_level: str = Field("INFO", description="Log level.")
    log_format: Literal["json", "text"] = Field("text", description="`json` for structured logs.")

    @model_validator(mode="after")
    def _heartbeat_fits_its_timeout(self) -> Settings:
        if self.heartbeat_timeout_seconds <= 2 * self.heartbeat_seconds:
            raise ValueError(
                f"heartbeat_timeout_seconds ({self.heartbeat_timeout_seconds:g}) must be more than twice "
                f"heartbeat_seconds ({self.heartbeat_seconds:g}), or live plans are taken for dead"
            )
        return self

    @field_validator("queue_url")
    @classmethod
    def _known_queue(cls, value: str) -> str:
        value = value.strip()
        if value and not value.startswith(("redis://", "rediss://", "unix://")):
            raise ValueError("must be empty (huey on SQLite in the data directory) or a redis://, rediss:// or unix:// URL")
        return value

    @field_validator("viewer_url")
    @classmethod
    def _viewer_url(cls, value: str) -> str:
        value = value.strip()
        if value and not re.fullmatch(r"https?://[^/?#\s]+(/[^?#\s]*)?", value):
            raise ValueError("must be empty or an http:// or https:// URL without a query")
        return value

    @field_validator("queue_name")
    @classmethod
    def _queue_name(cls, value: str) -> str:
        if not value or len(value) > 100 or not all(c.isalnum() or c in "-_." for c in value):
            raise ValueError("must be 1 to 100 letters, digits, '-', '_' or '.'")
        return value

    @field_validator("database_url")
    @classmethod
    def _normalize(cls, value: str) -> str:
        return normalize_database_url(value.strip())

    @property
    def effective_database_url(self) -> str:
        if self.database_url:
            return self.database_url
        return f"sqlite:///{(self.data_dir / 'hvbta.db').resolve()}"

    @property
    def is_sqlite(self) -> bool:
        return self.effective_database_url.startswith("sqlite")

    @property
    def llm_enabled(self) -> bool:
        return bool(self.llm_model)


@lru_cache
def get_settings() -> Settings:
    return Settings()
