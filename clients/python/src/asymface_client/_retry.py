"""When a failed call is tried again, and after how long: the Retry policy and its decisions.

Pure: it decides and never sleeps; `Client` sleeps with `time.sleep`, `AsyncClient` with `anyio.sleep`.
"""

from __future__ import annotations

import random
from dataclasses import dataclass

import httpx


@dataclass(frozen=True, slots=True)
class Retry:
    """Retry a call up to `count` more times after a 503 (or another status in `statuses`) or a lost connection.

    Waits `backoff * 2**n` seconds before retry n (0-based), at most `max_delay`, times a random factor
    in [0.5, 1] so that many clients do not come back at once; a `Retry-After` header (in seconds)
    replaces that wait, still capped by `max_delay`. No retry starts later than `total` seconds after
    the call's first attempt began (an attempt under way keeps its own timeout). `Retry(count=0)` never
    retries.

    A 503 means "unknown": a write (PUT or DELETE /v1/avatars/...) may have been applied before the
    service lost its store's answer. So is a call whose connection broke after the request was sent, or
    that got no answer in time. Such a call is retried only if it is idempotent; every call of API v1
    is: PUT and DELETE end in the same state however often they land, and the POSTs compute without
    storing anything. A call marked not idempotent would be retried only after errors raised before any
    byte of it left (a refused connection), never after a 503.
    """

    count: int = 2
    backoff: float = 0.25
    max_delay: float = 4.0
    statuses: frozenset[int] = frozenset({503})
    total: float = 10.0

    def delay(self, attempt: int, retry_after: float | None = None) -> float:
        """Seconds to wait before retry number `attempt` (0-based)."""
        if retry_after is not None:
            return min(self.max_delay, max(0.0, retry_after))
        # 2.0**1024 overflows a float; 2**64 times any backoff is far past any max_delay already.
        return min(self.max_delay, self.backoff * 2.0 ** min(attempt, 64)) * random.uniform(0.5, 1.0)


DEFAULT_RETRY = Retry()

# Errors raised before any byte of the request left: retrying cannot run the call twice.
_NOT_SENT = (httpx.ConnectError, httpx.ConnectTimeout, httpx.PoolTimeout)
# Errors that the same request will meet again.
_PERMANENT = (httpx.UnsupportedProtocol, httpx.LocalProtocolError)


def _retry_after(response: httpx.Response) -> float | None:
    value = response.headers.get("retry-after", "").strip()
    # The HTTP-date form is rare for 503s and would need a clock; the backoff covers it.
    return float(value) if value.isdigit() else None


def _within(retry: Retry, wait: float, elapsed: float) -> float | None:
    return wait if elapsed + wait <= retry.total else None


def may_have_run(error: httpx.TransportError) -> bool:
    """Whether a call that failed with `error` may have reached the service (and been applied there)."""
    return not isinstance(error, _NOT_SENT)


def after_response(
    retry: Retry, attempt: int, idempotent: bool, response: httpx.Response, elapsed: float = 0.0
) -> float | None:
    """The wait before retrying a call that got `response` on attempt `attempt`, or None: do not retry.

    `elapsed`: seconds since the call's first attempt began.
    """
    if attempt >= retry.count or not idempotent or response.status_code not in retry.statuses:
        return None
    return _within(retry, retry.delay(attempt, _retry_after(response)), elapsed)


def after_error(
    retry: Retry, attempt: int, idempotent: bool, error: httpx.TransportError, elapsed: float = 0.0
) -> float | None:
    """The wait before retrying a call that failed with `error` on attempt `attempt`, or None."""
    if attempt >= retry.count or isinstance(error, _PERMANENT):
        return None
    if not idempotent and may_have_run(error):
        return None
    return _within(retry, retry.delay(attempt), elapsed)
