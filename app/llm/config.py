"""What the LLM client needs to know: the model, how to reach it and one plan's limits."""

from __future__ import annotations

from pydantic import BaseModel, ConfigDict, Field


class LLMConfig(BaseModel):
    """How to reach the model and the limits of one plan; every field is validated by name."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    model: str = Field(min_length=1, max_length=200, description="A litellm model string, e.g. openai/gpt-4.1-mini.")
    api_base: str = Field("", max_length=2000, description="Base URL of the model's API; empty: the provider's default.")
    api_key: str = Field("", repr=False, description="API key; empty: the provider's usual environment variable.")
    timeout_s: float = Field(30.0, gt=0, le=3600, allow_inf_nan=False, description="Timeout of one request.")
    max_concurrency: int = Field(4, ge=1, le=64, description="Requests in flight at once.")
    max_calls_per_plan: int = Field(50, ge=0, le=100_000, description="HTTP requests one plan may make (0: cache only).")
    max_robots_per_prompt: int = Field(12, ge=1, le=200, description="Robots scored in one prompt.")
    temperature: float = Field(0.0, ge=0, le=2, allow_inf_nan=False, description="Sampling temperature.")
    retries: int = Field(2, ge=0, le=10, description="Retries of a request answered 429 or 5xx (each from the budget).")
    retry_backoff_s: float = Field(1.0, ge=0, le=60, allow_inf_nan=False,
                                   description="Wait before the first retry, doubled for each further one.")


__all__ = ["LLMConfig"]
