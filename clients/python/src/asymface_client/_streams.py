"""`Stream` and `AsyncStream`: the two thin drivers of `_protocol.StreamSession` over websockets.

They connect, send what the session says, feed it what arrives and wait between attempts; every
decision (what to send, what a message or a close code means) is the session's. websockets is an
optional dependency (`pip install 'asymface-client[stream]'`), imported when a stream first connects.
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
import threading
from types import TracebackType
from typing import TYPE_CHECKING, Any

from ._errors import AsymfaceError, StreamClosed, TimedOut, TransportError, UnexpectedResponse, by_status
from ._models import Frame
from ._protocol import NORMAL_CLOSE, StreamSession, closed_error
from ._retry import Retry
from ._version import __version__

if TYPE_CHECKING:
    from collections.abc import Iterable

    from websockets.asyncio.client import ClientConnection as AsyncConnection
    from websockets.frames import Close
    from websockets.sync.client import ClientConnection as SyncConnection

#: How a stream reconnects by default: 10 attempts from 0.1 s doubling up to 2 s (about 6 to 13 s of
#: waiting in all), enough to ride out a service restart; the count starts again once a connection is ready.
STREAM_RETRY = Retry(count=10, backoff=0.1, max_delay=2.0)
#: Each wait before a reconnect is a warning here, with what failed (urllib3 logs its retries the same way).
log = logging.getLogger("asymface_client")
#: Largest message accepted: a binary frame of 100,000 avatars is 10 MB, its JSON form about 55 MB.
MAX_MESSAGE_BYTES = 64 * 1024 * 1024


def _websockets() -> Any:
    try:
        import websockets
    except ImportError:
        raise ImportError("streams need websockets: pip install 'asymface-client[stream]'") from None
    return websockets


def _user_agent() -> str:
    return f"asymface-client/{__version__} (python; websockets/{_websockets().__version__})"


def _open_error(exc: Exception, url: str, retry: Retry) -> tuple[AsymfaceError, bool]:
    """The error of a failed connection attempt, and whether trying again may help."""
    exceptions = _websockets().exceptions
    if isinstance(exc, exceptions.InvalidStatus):
        status = exc.response.status_code
        error = by_status(status)(status, f"http_{status}", f"the service refused the stream {url} with HTTP {status}")
        return error, status in retry.statuses
    if isinstance(exc, exceptions.InvalidURI):
        return TransportError(None, "transport_error", f"{url} is not a WebSocket URL: {exc}"), False
    if isinstance(exc, TimeoutError):
        return TimedOut(None, "timeout", f"no WebSocket handshake with {url} within the timeout"), True
    reason = str(exc) or type(exc).__name__
    return TransportError(None, "transport_error", f"cannot open the stream {url}: {reason}"), True


def _close_of(exc: Exception) -> tuple[int | None, str]:
    close: Close | None = getattr(exc, "rcvd", None)
    return (None, "") if close is None else (close.code, close.reason)


class _Backoff:
    """Counts the failed attempts of a stream and says how long to wait before the next one."""

    def __init__(self, retry: Retry, reconnect: bool) -> None:
        self.retry = retry
        self.reconnect = reconnect
        self.attempt = 0

    def wait(self, error: AsymfaceError) -> float:
        """Seconds before the next attempt, or raise `error` when the attempts are spent."""
        if not self.reconnect or self.attempt >= self.retry.count:
            if self.attempt == 0 or isinstance(error, StreamClosed):
                raise error
            tries = f"{error.detail} (after {self.attempt + 1} attempts)"
            raise type(error)(error.status, error.code, tries, error.suggestions) from error.__cause__
        delay = self.retry.delay(self.attempt)
        self.attempt += 1
        return delay


class _Driver:
    """What both drivers share: the session, the attempts, the public read-only state."""

    def __init__(self, url: str, session: StreamSession, *, retry: Retry, reconnect: bool, open_timeout: float | None):
        _websockets()  # without it, fail at client.stream(...) rather than at the first frame
        self._url = url
        self._session = session
        self._backoff = _Backoff(retry, reconnect)
        self._open_timeout = open_timeout
        self._delay: float | None = None
        self._closed = False
        self._connections = 0

    @property
    def url(self) -> str:
        return self._url

    @property
    def avatars(self) -> list[str]:
        """The service's subscription on the current connection, in the order of binary records."""
        return list(self._session.avatars)

    @property
    def wanted(self) -> list[str]:
        """The subscription asked for; every new connection subscribes to it again."""
        return self._session.wanted

    @property
    def connections(self) -> int:
        """How many connections this stream has opened (1 + the reconnects)."""
        return self._connections

    @property
    def closed(self) -> bool:
        return self._closed

    def __repr__(self) -> str:
        state = "closed" if self._closed else "open"
        return f"<{type(self).__name__} {self._url} {state} avatars={len(self._session.wanted)}>"

    def _failed(self, exc: Exception) -> None:
        error, retryable = _open_error(exc, self._url, self._backoff.retry)
        if not retryable:
            self._closed = True
            raise error from exc
        try:
            self._delay = self._backoff.wait(error)
        except AsymfaceError:
            self._closed = True
            raise
        log.warning("%s; reconnecting in %.1f s", error.detail, self._delay)

    def _lost(self, exc: Exception) -> None:
        """The connection closed: stop, raise, or set the delay before reconnecting."""
        self._session.connection_lost()
        if self._closed:
            return
        code, reason = _close_of(exc)
        error = closed_error(code, reason, self._backoff.reconnect)
        if error is None:
            error = StreamClosed(code or 1006, reason, f"the stream {self._url} closed with code {code or 1006}")
            try:
                self._delay = self._backoff.wait(error)
                log.warning("%s; reconnecting in %.1f s", error.detail, self._delay)
                return
            except AsymfaceError:
                self._closed = True
                raise
        self._closed = True
        if code != NORMAL_CLOSE:
            raise error

    def _received(self, data: str | bytes) -> Frame | None:
        try:
            frame = self._session.receive(data)
        except (KeyError, TypeError, ValueError) as exc:
            detail = f"cannot read a message of {self._url}: {exc}"
            raise UnexpectedResponse(None, "unexpected_message", detail) from exc
        if self._session.ready:
            self._backoff.attempt = 0  # a working connection: a later drop gets the full count again
        return frame


class AsyncStream(_Driver):
    """An async iterator of `Frame`s from /v1/stream that reconnects and subscribes again by itself.

    Made by `AsyncClient.stream(...)`; it connects on `async with` (or the first `async for`). After
    a dropped connection or a service restart it reconnects with the backoff of `retry` and
    subscribes to the same avatars; frames resume without the caller doing anything. It raises
    `TransportError` when the attempts run out, `StreamClosed` when the service ends the stream for
    good (a wrong key), the service's `error` messages as their error leaves (the stream goes on),
    and stops when `aclose()` is called or the service ends an idle stream. asyncio only.
    """

    def __init__(self, url: str, session: StreamSession, *, retry: Retry, reconnect: bool, open_timeout: float | None):
        super().__init__(url, session, retry=retry, reconnect=reconnect, open_timeout=open_timeout)
        self._ws: AsyncConnection | None = None
        self._stop: asyncio.Event | None = None

    async def __aenter__(self) -> AsyncStream:
        if not self._closed and self._ws is None:
            await self._open()
        return self

    async def __aexit__(
        self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> None:
        await self.aclose()

    def __aiter__(self) -> AsyncStream:
        return self

    async def __anext__(self) -> Frame:
        while not self._closed:
            ws = self._ws or await self._open()
            if ws is None:
                break
            try:
                data = await ws.recv()
            except _websockets().exceptions.ConnectionClosed as exc:
                if self._ws is ws:
                    self._ws = None
                self._lost(exc)
                continue
            frame = self._received(data)
            if frame is not None:
                return frame
        raise StopAsyncIteration

    async def subscribe(self, avatars: Iterable[str]) -> None:
        """Add avatars to the subscription (now, and on every reconnect)."""
        self._session.subscribe(avatars)
        await self._flush()

    async def unsubscribe(self, avatars: Iterable[str] | None = None) -> None:
        """Remove avatars from the subscription (None: all of them)."""
        self._session.unsubscribe(avatars)
        await self._flush()

    async def aclose(self) -> None:
        """Close the connection and end the iteration; waiting between attempts stops at once."""
        self._closed = True
        if self._stop is not None:
            self._stop.set()
        ws, self._ws = self._ws, None
        if ws is not None:
            await ws.close()

    async def _flush(self) -> None:
        ws = self._ws
        if ws is None:
            return  # the next connection sends the whole subscription
        with contextlib.suppress(_websockets().exceptions.ConnectionClosed):  # the reader reconnects
            for message in self._session.outgoing():
                await ws.send(message)

    async def _pause(self, delay: float) -> None:
        if self._stop is None:
            self._stop = asyncio.Event()
        with contextlib.suppress(TimeoutError):
            await asyncio.wait_for(self._stop.wait(), delay)

    async def _open(self) -> AsyncConnection | None:
        websockets = _websockets()
        from websockets.asyncio.client import connect

        while not self._closed:
            if self._delay is not None:
                delay, self._delay = self._delay, None
                await self._pause(delay)
                continue
            try:
                ws = await connect(
                    self._url,
                    open_timeout=self._open_timeout,
                    max_size=MAX_MESSAGE_BYTES,
                    user_agent_header=_user_agent(),
                )
            except (OSError, TimeoutError, websockets.exceptions.WebSocketException) as exc:
                self._failed(exc)
                continue
            self._connections += 1
            try:
                # Until nothing is left: a subscribe() during these sends only updated the session.
                while messages := self._session.outgoing():
                    for message in messages:
                        await ws.send(message)
            except websockets.exceptions.ConnectionClosed as exc:
                self._lost(exc)
                continue
            if self._closed:  # aclose() ran during the sends
                await ws.close()
                return None
            self._ws = ws
            return ws
        return None


class Stream(_Driver):
    """The blocking twin of `AsyncStream`, made by `Client.stream(...)`: iterate with `for`, stop with `close()`.

    `close()` may be called from another thread; the iteration then ends.
    """

    def __init__(self, url: str, session: StreamSession, *, retry: Retry, reconnect: bool, open_timeout: float | None):
        super().__init__(url, session, retry=retry, reconnect=reconnect, open_timeout=open_timeout)
        self._ws: SyncConnection | None = None
        self._stop = threading.Event()
        self._lock = threading.Lock()  # subscribe() from another thread sends while the reader reads

    def __enter__(self) -> Stream:
        if not self._closed and self._ws is None:
            self._open()
        return self

    def __exit__(
        self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> None:
        self.close()

    def __iter__(self) -> Stream:
        return self

    def __next__(self) -> Frame:
        while not self._closed:
            ws = self._ws or self._open()
            if ws is None:
                break
            try:
                data = ws.recv()
            except _websockets().exceptions.ConnectionClosed as exc:
                with self._lock:
                    if self._ws is ws:
                        self._ws = None
                self._lost(exc)
                continue
            frame = self._received(data)
            if frame is not None:
                return frame
        raise StopIteration

    def subscribe(self, avatars: Iterable[str]) -> None:
        """Add avatars to the subscription (now, and on every reconnect)."""
        with self._lock:
            self._session.subscribe(avatars)
            self._flush()

    def unsubscribe(self, avatars: Iterable[str] | None = None) -> None:
        """Remove avatars from the subscription (None: all of them)."""
        with self._lock:
            self._session.unsubscribe(avatars)
            self._flush()

    def close(self) -> None:
        """Close the connection and end the iteration; waiting between attempts stops at once."""
        self._closed = True
        self._stop.set()
        with self._lock:
            ws, self._ws = self._ws, None
        if ws is not None:
            ws.close()

    def _flush(self) -> None:
        if self._ws is None:
            return
        with contextlib.suppress(_websockets().exceptions.ConnectionClosed):
            for message in self._session.outgoing():
                self._ws.send(message)

    def _open(self) -> SyncConnection | None:
        websockets = _websockets()
        from websockets.sync.client import connect

        while not self._closed:
            if self._delay is not None:
                delay, self._delay = self._delay, None
                self._stop.wait(delay)
                continue
            try:
                ws = connect(
                    self._url,
                    open_timeout=self._open_timeout,
                    max_size=MAX_MESSAGE_BYTES,
                    user_agent_header=_user_agent(),
                )
            except (OSError, TimeoutError, websockets.exceptions.WebSocketException) as exc:
                self._failed(exc)
                continue
            # websockets >= 17.1 warns about a connection not used as a context manager; close() ends it.
            ws.__enter__()
            self._connections += 1
            try:
                with self._lock:
                    for message in self._session.outgoing():
                        ws.send(message)
                    if not self._closed:
                        self._ws = ws
                        return ws
            except websockets.exceptions.ConnectionClosed as exc:
                self._lost(exc)
                continue
            ws.close()
        return None
