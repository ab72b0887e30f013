"""When to retry a request: the doubling backoff and the provider's ``Retry-After`` (in seconds)."""

from __future__ import annotations

MAX_RETRY_WAIT_S = 30.0  # the longest wait before a retry, whatever Retry-After says


def retry_after_s(exc: BaseException) -> float | None:
    """The provider's ``Retry-After`` in seconds, when its answer had one (a number of seconds)."""
    response = getattr(exc, "response", None)
    headers = getattr(response, "headers", None)
    try:
        value = headers.get("retry-after") if headers is not None else None
        return float(value) if value is not None else None
    except (TypeError, ValueError, AttributeError):
        return None


def retry_wait_s(backoff_s: float, attempt: int, retry_after_s: float | None) -> float:
    """The wait before retry ``attempt + 1``: ``backoff_s · 2^attempt``, or the provider's
    ``Retry-After`` when longer, never over :data:`MAX_RETRY_WAIT_S`."""
    return min(max(backoff_s * 2 ** attempt, retry_after_s or 0.0), MAX_RETRY_WAIT_S)


__all__ = ["MAX_RETRY_WAIT_S", "retry_after_s", "retry_wait_s"]
