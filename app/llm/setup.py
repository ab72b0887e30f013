"""The LLM hooks of a plan, built from Settings, with answers cached in the database.

:func:`llm_hooks` is **the one entry point** for everything that runs plans from the settings
(``hvbta plan``, the worker's plan job)::

    stage, adjudicator = llm_hooks(settings, engine)      # once per plan
    result = run_plan(scenario, options, llm=stage, adjudicator=adjudicator)

No model configured (``HVBTA_LLM_MODEL`` empty, the default) gives ``(None, None)``: the
pipeline keeps the rules' flagged fallback and says so (a plan whose options say ``llm: false``
never uses the hooks either; the pipeline checks that). Otherwise both hooks share one
:class:`~app.llm.client.LLMClient` (one budget of ``HVBTA_LLM_MAX_CALLS_PER_PLAN`` calls,
one set of counters) and cache answers in the ``llm_answers`` table of ``engine``'s
database (:class:`~app.llm.database.DatabaseAnswerCache`); without an engine, in memory for
the hooks' life. A wrong setting raises :class:`LLMSettingsError` (a ValueError) naming the
variable; ``hvbta worker`` checks this at start-up (:func:`check_llm_settings`), so a worker
never starts with one.
"""

from __future__ import annotations

from typing import NamedTuple

from pydantic import ValidationError
from sqlalchemy import Engine

from app.config import Settings
from app.engine.assignment import Adjudicator
from app.engine.pipeline import LLMStage

from .cache import MemoryAnswerCache
from .client import litellm_module
from .config import LLMConfig
from .database import DatabaseAnswerCache
from .stage import make_hooks

# Settings field → LLMConfig field
_FIELDS = {
    "llm_model": "model", "llm_api_base": "api_base", "llm_api_key": "api_key",
    "llm_timeout_seconds": "timeout_s", "llm_max_concurrency": "max_concurrency",
    "llm_max_calls_per_plan": "max_calls_per_plan", "llm_max_robots_per_prompt": "max_robots_per_prompt",
    "llm_retries": "retries", "llm_retry_backoff_seconds": "retry_backoff_s",
}


class LLMSettingsError(ValueError):
    """A wrong LLM setting; the message starts with the environment variable."""


class LLMHooks(NamedTuple):
    """The pipeline's ``llm`` stage and ``adjudicator`` (a pair: ``stage, adjudicator = hooks``)."""

    llm: LLMStage | None = None
    adjudicator: Adjudicator | None = None


def llm_config(settings: Settings) -> LLMConfig:
    """The client's :class:`~app.llm.config.LLMConfig` from the ``HVBTA_LLM_*`` settings."""
    try:
        return LLMConfig(**{target: getattr(settings, name) for name, target in _FIELDS.items()})
    except ValidationError as exc:
        reverse = {v: k for k, v in _FIELDS.items()}
        problems = [f"HVBTA_{reverse.get(str(e['loc'][0]), str(e['loc'][0])).upper()}: {e['msg']}"
                    for e in exc.errors(include_url=False)]
        raise LLMSettingsError("; ".join(problems)) from None


def check_model(config: LLMConfig) -> None:
    """Raise :class:`LLMSettingsError` if litellm does not know the model's provider (no request is made)."""
    litellm = litellm_module()
    try:
        litellm.get_llm_provider(config.model, api_base=config.api_base or None)
    except Exception as exc:  # noqa: BLE001 - litellm raises its BadRequestError
        first = " ".join(str(exc).split())[:200]
        raise LLMSettingsError(f"HVBTA_LLM_MODEL: {config.model!r} names no provider litellm knows "
                               f"(use provider/model, e.g. openai/gpt-4.1-mini or ollama/llama3.1): {first}") from None


def llm_hooks(settings: Settings, engine: Engine | None = None) -> LLMHooks:
    """The plan's LLM stage and adjudicator from ``settings``, or ``(None, None)`` with no model.

    ``engine``: the database whose ``llm_answers`` table caches the answers (migrated);
    None: an in-memory cache. Build one pair per plan (the budget and the report are the
    plan's). Raises :class:`LLMSettingsError` naming the variable for a wrong setting.
    """
    if not settings.llm_enabled:
        return LLMHooks(None, None)
    config = llm_config(settings)
    check_model(config)
    cache = DatabaseAnswerCache(engine) if engine is not None else MemoryAnswerCache()
    return LLMHooks(*make_hooks(config, cache))


def check_llm_settings(settings: Settings) -> None:
    """Raise :class:`LLMSettingsError` (naming the variable) for a wrong LLM setting."""
    llm_hooks(settings, None)


__all__ = ["LLMHooks", "LLMSettingsError", "check_llm_settings", "check_model", "llm_config", "llm_hooks"]
