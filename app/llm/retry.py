"""When to retry a request: the doubling backoff and the provider's ``Retry-After``.

``Retry-After`` (RFC 9110, section 10.2.3) is either a number of seconds (``120``; a decimal such
as ``0.5`` is accepted too) or an HTTP date (``Wed, 21 Oct 2026 07:28:00 GMT``; the obsolete
RFC 850 and asctime forms are read as well, in GMT). A date is turned into seconds from the
current time. A date in the past and a negative number ask for no wait (0 s); anything else that
cannot be read is ignored, so the backoff alone decides. The wait is never shorter than the
backoff and never longer than :data:`MAX_RETRY_WAIT_S`.
"""

from __future__ import annotations

import math
from datetime import UTC, datetime
from email.utils import parsedate_to_datetime

MAX_RETRY_WAIT_S = 30.0  # the longest wait before a retry, whatever Retry-After says


def parse_retry_after(value: object, now: datetime | None = None) -> float | None:
    """The seconds a ``Retry-After`` value asks to wait (≥ 0), or None when it cannot be read.

    ``now`` is the clock a date is measured from (default: the current time, UTC; a naive
    datetime is taken as UTC).
    """
    if isinstance(value, (int, float)) and not isinstance(value, bool):
        value = str(value)
    if not isinstance(value, str) or not value.strip():
        return None
    text = value.strip()
    try:
        seconds = float(text)
    except ValueError:
        pass
    else:
        return max(seconds, 0.0) if math.isfinite(seconds) else None
    try:
        when = parsedate_to_datetime(text)
    except (TypeError, ValueError, IndexError, OverflowError):
        return None
    if when is None:  # pragma: no cover - older Pythons returned None for an unreadable date
        return None
    if when.tzinfo is None:
        when = when.replace(tzinfo=UTC)
    if now is None:
        now = datetime.now(UTC)
    elif now.tzinfo is None:
        now = now.replace(tzinfo=UTC)
    return max((when - now).total_seconds(), 0.0)


def retry_after_s(exc: BaseException, now: datetime | None = None) -> float | None:
    """The provider's ``Retry-After`` in seconds, when the failed request's answer had a readable one."""
    response = getattr(exc, "response", None)
    headers = getattr(response, "headers", None)
    try:
        value = headers.get("retry-after") if headers is not None else None
    except (TypeError, ValueError, AttributeError):
        return None
    return parse_retry_after(value, now)


def retry_wait_s(backoff_s: float, attempt: int, retry_after_s: float | None) -> float:
    """The wait before retry ``attempt + 1``: ``backoff_s · 2^attempt``, or the provider's
    ``Retry-After`` when longer, never over :data:`MAX_RETRY_WAIT_S`."""
    return min(max(backoff_s * 2 ** attempt, retry_after_s or 0.0), MAX_RETRY_WAIT_S)


__all__ = ["MAX_RETRY_WAIT_S", "parse_retry_after", "retry_after_s", "retry_wait_s"]
