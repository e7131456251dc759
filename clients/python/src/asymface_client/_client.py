"""`Client` and `AsyncClient`: the two thin drivers that send `_calls` over httpx, with timeouts and retries.

What each endpoint sends and returns, its signature and its docstring live once in `_calls` (and `_wire`);
each public method here is that builder made a method by `_methods` (`face = sends(_calls.face)`), so the
two classes have identical signatures by construction (a test compares them) and only do I/O.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass
from functools import partial
from types import TracebackType
from typing import Any, Concatenate, ParamSpec, TypeVar

import anyio
import httpx

from . import _calls
from ._attempts import Answer, Attempts
from ._avatars import AsyncAvatar, AsyncAvatars, Avatar, Avatars
from ._methods import awaits, like, sends
from ._models import Encoding, Output
from ._pool import DEFAULT_LIMITS, fix_pool, remember_missing_sniffio
from ._protocol import StreamSession
from ._retry import DEFAULT_RETRY, Retry
from ._streams import STREAM_RETRY, AsyncStream, Stream
from ._version import __version__

P = ParamSpec("P")
T = TypeVar("T")

DEFAULT_BASE_URL = "http://127.0.0.1:8000"
DEFAULT_TIMEOUT = 5.0
USER_AGENT = f"asymface-client/{__version__} (python; httpx/{httpx.__version__})"


def _headers(extra: Mapping[str, str] | None, api_key: str | None) -> dict[str, str]:
    headers = {"user-agent": USER_AGENT, "accept": "application/json, image/svg+xml"}
    if api_key is not None:
        headers["authorization"] = f"Bearer {api_key}"
    return {**headers, **(extra or {})}


def stream_url(base_url: str) -> str:
    """The WebSocket URL `stream()` connects to: ws:// or wss:// of /v1/stream under the http:// or https://
    base URL, its path kept (a service behind a prefix): `stream_url("https://h/faces")` is
    "wss://h/faces/v1/stream". ValueError for any other scheme."""
    base_url = base_url.rstrip("/")
    if base_url.startswith("https://"):
        return "wss://" + base_url.removeprefix("https://") + "/v1/stream"
    if base_url.startswith("http://"):
        return "ws://" + base_url.removeprefix("http://") + "/v1/stream"
    raise ValueError(f"a stream needs an http:// or https:// base URL, got {base_url!r}")


def _open_timeout(timeout: float | httpx.Timeout) -> float | None:
    return timeout.connect if isinstance(timeout, httpx.Timeout) else float(timeout)


@dataclass(frozen=True, slots=True)
class _Opening:
    """What `stream(...)` was asked for: the session (given the client's key), the backoff, whether to reconnect."""

    session: Callable[..., StreamSession]
    retry: Retry
    reconnect: bool


def _stream(
    avatars: Iterable[str] = (),
    *,
    fps: int = 60,
    encoding: Encoding = "binary",
    changes_only: bool = False,
    push: bool = True,
    reconnect: bool = True,
    arrays: bool = True,
    retry: Retry = STREAM_RETRY,
    outputs: Sequence[str | Output] = (),
) -> _Opening:
    """WebSocket /v1/stream: an iterator of `Frame`s of `avatars` at `fps` (1..120), connected lazily (an async
    iterator from an `AsyncClient`, asyncio only: websockets' asyncio client).

    `encoding` "binary" (float32, 100 bytes an avatar) or "json" (float64); with `changes_only` a
    frame holds only the avatars that moved. With `push` (the default) a write to a subscribed avatar
    arrives at once, in a frame between two ticks; False keeps frames on the tick grid. Faces are
    (2, 12) numpy arrays with numpy and `arrays`, else pairs of tuples. With `reconnect` a dropped
    connection or a restarted service is reconnected with `retry`'s backoff and subscribed again (each
    wait logged as a warning of the "asymface_client" logger). With `outputs` (encoding "json" only) each
    avatar of a frame also carries those rig targets, in `Frame.outputs`: "fpa" is the face after the
    avatar's regions and speaking flag. Needs websockets (the `stream` extra).
    Use `with client.stream([...]) as frames: for frame in frames: ...`; `close()` stops it (with an
    `AsyncClient`: `async with`, `async for` and `aclose()`).
    """
    session = partial(
        StreamSession,
        avatars,
        fps=fps,
        encoding=encoding,
        changes_only=changes_only,
        push=push,
        arrays=arrays,
        outputs=outputs,
    )
    return _Opening(session, retry, reconnect)


S = TypeVar("S", Stream, AsyncStream)


def _opens(kind: type[S], build: Callable[P, _Opening]) -> Callable[Concatenate[_Base, P], S]:
    """`build` made a method that opens a `kind` of stream with the client's URL, key and timeout."""

    def method(self: _Base, /, *args: P.args, **kwargs: P.kwargs) -> S:
        opening = build(*args, **kwargs)
        return kind(
            stream_url(self.base_url),
            opening.session(key=self._api_key),
            retry=opening.retry,
            reconnect=opening.reconnect,
            open_timeout=_open_timeout(self._timeout),
        )

    return like(method, build, returns=kind.__name__)


class _Base:
    """What `Client` and `AsyncClient` keep besides their httpx client: the URL, the key, the timeout, the retry."""

    def __init__(
        self,
        base_url: str,
        api_key: str | None,
        timeout: float | httpx.Timeout,
        retry: Retry,
        headers: Mapping[str, str] | None,
    ) -> None:
        self._base_url = base_url.rstrip("/")
        self._api_key = api_key
        self._timeout = timeout
        self._retry = retry
        #: httpx.Client's or httpx.AsyncClient's arguments but the limits and the transport.
        self._http_options: dict[str, Any] = {
            "base_url": self._base_url,
            "timeout": timeout,
            "headers": _headers(headers, api_key),
        }

    @property
    def base_url(self) -> str:
        return self._base_url

    def __repr__(self) -> str:
        return f"<{type(self).__name__} base_url={self._base_url!r}>"


class Client(_Base):
    """A blocking client of the asymface HTTP API v1.

    `api_key` is sent as `Authorization: Bearer KEY` (and in a stream's hello) to a service with
    ASYMFACE_API_KEYS. `timeout` is httpx's for each attempt: seconds allowed to connect, and between
    bytes sent or received (or an `httpx.Timeout`); `retry` says how often and for how long a 503 or a
    lost connection is retried (by default twice, honouring Retry-After, within 10 s; `Retry(count=0)`:
    never). A 503 on a write means "unknown, retry": see `Retry`. `limits` bounds the connections it opens
    and keeps for reuse: by default 16, all kept (`httpx.Limits(max_connections=16,
    max_keepalive_connections=16)`; httpx's own opens up to 100, one per call of a burst, and keeps 20).
    Calls past the limit wait for a free connection within the timeout; a connection carries one call
    at a time (HTTP/1.1), so threads sharing a `Client` have at most 16 calls in flight. The pool is
    httpcore's with one fix: each call waiting for a connection gets one of its own (httpcore 1.0 gives
    every call that waits at that moment the same idle connection and queues the losers again, which
    cost an `AsyncClient` under load half its CPU). `transport` goes to httpx unchanged (tests pass an
    `httpx.MockTransport`), and then `limits` and the pool are the transport's.
    Use it as a context manager, or call `close()`.
    """

    def __init__(
        self,
        base_url: str = DEFAULT_BASE_URL,
        *,
        api_key: str | None = None,
        timeout: float | httpx.Timeout = DEFAULT_TIMEOUT,
        retry: Retry = DEFAULT_RETRY,
        headers: Mapping[str, str] | None = None,
        limits: httpx.Limits = DEFAULT_LIMITS,
        transport: httpx.BaseTransport | None = None,
    ) -> None:
        super().__init__(base_url, api_key, timeout, retry, headers)
        self._http = httpx.Client(**self._http_options, limits=limits, transport=transport)
        if transport is None:
            fix_pool(self._http)

    def __enter__(self) -> Client:
        return self

    def __exit__(
        self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> None:
        self.close()

    def close(self) -> None:
        self._http.close()

    def _send(self, call: _calls.Call[T]) -> T:
        attempts = Attempts(call, self._retry, self._base_url)
        while True:
            try:
                outcome: httpx.Response | httpx.TransportError = self._http.request(**attempts.request)
            except httpx.TransportError as exc:
                outcome = exc
            step = attempts.after(outcome)
            if isinstance(step, Answer):
                return step.value
            time.sleep(step)

    face = sends(_calls.face)
    faces = sends(_calls.faces)
    face_query = sends(_calls.face_query)
    face_svg = sends(_calls.face_svg)
    face_svg_query = sends(_calls.face_svg_query)
    keywords = sends(_calls.keywords)
    keyword = sends(_calls.keyword)
    model = sends(_calls.model)
    samples = sends(_calls.samples)
    fit = sends(_calls.fit)
    health = sends(_calls.health)
    ready = sends(_calls.ready)
    render_flow = sends(_calls.render_flow)

    def avatar(self, avatar_id: str) -> Avatar:
        """A handle on the live avatar `avatar_id` ([A-Za-z0-9_.-]{1,64}); sends nothing by itself."""
        return Avatar(self, avatar_id)

    @property
    def avatars(self) -> Avatars:
        """Every live avatar: `avatars(prefix, after, limit)` is a page of them (GET /v1/avatars), and
        `avatars.put_many({id: target, ...})` writes many in one PUT /v1/avatars; see `Avatars`."""
        return Avatars(self)

    stream = _opens(Stream, _stream)


class AsyncClient(_Base):
    """The asyncio (and trio) twin of `Client`: the same methods, awaited; `aclose()` or `async with`.

    Calls awaited together (`asyncio.gather`, a task group) are in flight together, up to `limits`'
    `max_connections` (16 by default, see `Client`); more wait for a connection. Keep one client for
    many calls: its connections are reused, where a client per call opens a connection per call.
    """

    def __init__(
        self,
        base_url: str = DEFAULT_BASE_URL,
        *,
        api_key: str | None = None,
        timeout: float | httpx.Timeout = DEFAULT_TIMEOUT,
        retry: Retry = DEFAULT_RETRY,
        headers: Mapping[str, str] | None = None,
        limits: httpx.Limits = DEFAULT_LIMITS,
        transport: httpx.AsyncBaseTransport | None = None,
    ) -> None:
        remember_missing_sniffio()
        super().__init__(base_url, api_key, timeout, retry, headers)
        self._http = httpx.AsyncClient(**self._http_options, limits=limits, transport=transport)
        if transport is None:
            fix_pool(self._http)

    async def __aenter__(self) -> AsyncClient:
        return self

    async def __aexit__(
        self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> None:
        await self.aclose()

    async def aclose(self) -> None:
        await self._http.aclose()

    async def _send(self, call: _calls.Call[T]) -> T:
        attempts = Attempts(call, self._retry, self._base_url)
        while True:
            try:
                outcome: httpx.Response | httpx.TransportError = await self._http.request(**attempts.request)
            except httpx.TransportError as exc:
                outcome = exc
            step = attempts.after(outcome)
            if isinstance(step, Answer):
                return step.value
            await anyio.sleep(step)

    face = awaits(_calls.face)
    faces = awaits(_calls.faces)
    face_query = awaits(_calls.face_query)
    face_svg = awaits(_calls.face_svg)
    face_svg_query = awaits(_calls.face_svg_query)
    keywords = awaits(_calls.keywords)
    keyword = awaits(_calls.keyword)
    model = awaits(_calls.model)
    samples = awaits(_calls.samples)
    fit = awaits(_calls.fit)
    health = awaits(_calls.health)
    ready = awaits(_calls.ready)
    render_flow = awaits(_calls.render_flow)

    def avatar(self, avatar_id: str) -> AsyncAvatar:
        """A handle on the live avatar `avatar_id` ([A-Za-z0-9_.-]{1,64}); sends nothing by itself."""
        return AsyncAvatar(self, avatar_id)

    @property
    def avatars(self) -> AsyncAvatars:
        """Every live avatar: `await avatars(...)` for a page, `await avatars.put_many(...)`; see `Client.avatars`."""
        return AsyncAvatars(self)

    stream = _opens(AsyncStream, _stream)
