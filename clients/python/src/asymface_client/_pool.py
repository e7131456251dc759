"""The HTTP connection pools of `Client` and `AsyncClient`: their default limits, and fixes of httpcore's pools.

Settings, the transports built on them and process-wide fixes only; sending, retrying and decoding live in
`_client`, `_attempts` and `_calls`.
"""

from __future__ import annotations

import importlib.util
import sys
from typing import Any

import httpcore
import httpx

#: Most connections a client opens to the service, all of them kept open between calls. httpx's own
#: default opens up to 100 and keeps 20: a burst of 100 gathered calls opens 100 connections (and 100 TCP
#: handshakes) to a service that answers them on one event loop, then closes 80.
#: A uvicorn process runs one request at a time on its event loop, so 16 calls in flight keep it busy;
#: and httpcore's pool checks every idle connection (a readiness poll) whenever a call starts or ends,
#: so each extra connection costs every call some CPU. Calls past the limit wait for a free connection.
DEFAULT_LIMITS = httpx.Limits(max_connections=16, max_keepalive_connections=16, keepalive_expiry=5.0)


def remember_missing_sniffio() -> None:
    """Record in `sys.modules` that sniffio is not installed, once, so that importing it fails at once.

    httpcore's async pool asks which event loop runs by `import sniffio` inside each lock, event and
    cancellation shield it sets up, about ten times a call, and falls back to asyncio when that import
    fails. anyio 4.11 stopped installing sniffio, and Python does not cache a failed import: each one
    searches sys.path again, ~0.1 ms, about a millisecond of CPU added to every call (httpcore
    discussion #1102; the upstream fix imports it once, at import). A `None` in `sys.modules` is
    Python's own "this import fails" (ModuleNotFoundError); it changes nothing where sniffio is
    installed, and nothing for code that imports it, which would fail anyway.
    """
    if "sniffio" not in sys.modules and importlib.util.find_spec("sniffio") is None:
        sys.modules["sniffio"] = None  # type: ignore[assignment]


def assign(pool: Any) -> list[Any]:
    """One pass of an HTTP/1.1 httpcore pool (sync or async): queued requests given connections, in order.

    httpcore 1.0's own pass (`_assign_requests_to_connections`, run when a request joins the pool and
    when one leaves it) gives every request queued in one pass the first idle connection, and takes as
    idle a connection already given to a request that has not yet started on it (the request takes it
    when it wakes, after a lock's checkpoint). Each request that loses such a race meets
    ConnectionNotAvailable and queues again, for another pass: with 16 calls in flight, ~5 passes a
    call instead of 2, each polling every idle socket. Its keep-alive check also counts every connection
    once per connection (O(n^2) calls of is_idle a pass), and counts all of them, not the idle ones
    (httpcore PR #1035). Here a connection given to a request is that request's until it leaves the pool,
    and a pass walks the connections once. Otherwise httpcore's rules, in its order: closed connections
    go, expired ones are closed, free idle ones past `max_keepalive_connections` are closed (the first in
    the pool's order), and a queued request gets a free connection to its origin, else a new one under
    `max_connections`, else a new one in place of a free connection to another origin.
    Returns the connections to close (the caller closes them outside its lock, as httpcore's does).
    """
    reserved = {request.connection for request in pool._requests if request.connection is not None}
    closing: list[Any] = []
    kept: list[Any] = []
    for connection in pool._connections:
        if connection.is_closed():
            continue
        if connection.has_expired():
            closing.append(connection)
            continue
        kept.append(connection)
    free = [c for c in kept if c not in reserved and c.is_idle()]
    surplus = len(free) - pool._max_keepalive_connections
    if surplus > 0:
        closing += free[:surplus]
        kept = [c for c in kept if c not in closing]
        free = free[surplus:]
    pool._connections[:] = kept
    free = [c for c in free if c.is_available()]
    for request in pool._requests:
        if not request.is_queued():
            continue
        origin = request.request.url.origin
        connection = next((c for c in free if c.can_handle_request(origin)), None)
        if connection is not None:
            free.remove(connection)
        elif len(pool._connections) < pool._max_connections:
            connection = pool.create_connection(origin)
            pool._connections.append(connection)
        elif free:
            other = free.pop(0)  # a free connection to another origin makes room for one to this one
            pool._connections.remove(other)
            closing.append(other)
            connection = pool.create_connection(origin)
            pool._connections.append(connection)
        else:
            break  # the pool is full and every connection is taken: the rest wait for the next pass
        request.assign_to_connection(connection)
    return closing


class _Pool(httpcore.ConnectionPool):
    """httpcore's ConnectionPool with the pass of `assign`."""

    def _assign_requests_to_connections(self) -> list[httpcore.ConnectionInterface]:
        return assign(self)


class _AsyncPool(httpcore.AsyncConnectionPool):
    """httpcore's AsyncConnectionPool with the pass of `assign`."""

    def _assign_requests_to_connections(self) -> list[httpcore.AsyncConnectionInterface]:
        return assign(self)


#: The attributes of httpcore 1.0's pools that `assign` reads, besides the methods of every pool and connection.
_POOL_NAMES = ("_connections", "_requests", "_max_connections", "_max_keepalive_connections", "_http2")
_FIXED = {httpcore.ConnectionPool: _Pool, httpcore.AsyncConnectionPool: _AsyncPool}


def _fix(transport: object) -> None:
    """Give `transport`'s pool the pass of `assign`, when it is httpcore's own HTTP/1.1 pool as `assign` knows it.

    The pool keeps everything httpx made it with (TLS context, limits, retries): only its class becomes the
    subclass that overrides the pass. Any other pool (a proxy's, HTTP/2, a later httpcore without that method)
    is left as it is: slower under load, never wrong.
    """
    pool = getattr(transport, "_pool", None)
    fixed = _FIXED.get(type(pool))
    if (
        fixed is not None
        and "_assign_requests_to_connections" in vars(type(pool))
        and all(hasattr(pool, name) for name in _POOL_NAMES)
        and pool._http2 is False  # type: ignore[union-attr]
    ):
        pool.__class__ = fixed  # a subclass with no state of its own: the same object, one method replaced


def fix_pool(http: httpx.Client | httpx.AsyncClient) -> None:
    """Give the pool of the transport httpx made for `http` the pass of `assign` (see _fix).

    httpx builds its transports as it always does, so what it reads from the environment (HTTP_PROXY and the
    other proxy variables, SSL_CERT_FILE) still applies; the mounts it makes for proxies keep their own pools.
    Call it only on a client made without `transport=`: a transport of the caller's is used as it is.
    """
    _fix(getattr(http, "_transport", None))
