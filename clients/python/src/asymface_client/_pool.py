"""The HTTP connection pool of `Client` and `AsyncClient`: its default limits, and a fix of httpcore's async pool.

Settings and one process-wide fix only; sending, retrying and decoding live in `_client` and `_calls`.
"""

from __future__ import annotations

import importlib.util
import sys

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
