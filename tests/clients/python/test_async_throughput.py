"""What an AsyncClient's throughput rests on: calls in flight together, connections reused within its limits,
each call sent once on a connection of its own, and no import searched for on every call. Timings belong in
benchmarks: these count, they never time.
"""

from __future__ import annotations

import asyncio
import importlib.abc
import importlib.machinery
import importlib.util
import inspect
import json
import sys
import threading
from collections.abc import Iterator, Sequence
from concurrent.futures import ThreadPoolExecutor
from contextlib import contextmanager
from types import ModuleType
from typing import Any

import anyio
import httpcore._synchronization
import httpx
import pytest
from fastapi import FastAPI
from fastapi.testclient import TestClient
from httpcore._async.http11 import AsyncHTTP11Connection
from httpcore._sync.http11 import HTTP11Connection

from asymface_client import AsyncClient, Client
from asymface_client._pool import DEFAULT_LIMITS

from ...support import serve_in_thread

IN_FLIGHT = 16


class Gate(httpx.AsyncBaseTransport):
    """Holds every request until `expected` are in flight at once, then lets them all through to `inner`.

    A client that sent its calls one at a time would never fill the gate: the first request's wait fails.
    """

    def __init__(self, inner: httpx.AsyncBaseTransport, expected: int) -> None:
        self._inner = inner
        self._expected = expected
        self._full = anyio.Event()
        self.in_flight = 0
        self.most = 0

    async def handle_async_request(self, request: httpx.Request) -> httpx.Response:
        self.in_flight += 1
        self.most = max(self.most, self.in_flight)
        if self.in_flight >= self._expected:
            self._full.set()
        try:
            with anyio.fail_after(10):  # a deadlock guard, not a timing: `expected` never arrive if calls queue
                await self._full.wait()
            return await self._inner.handle_async_request(request)
        finally:
            self.in_flight -= 1


async def _put_all(client: AsyncClient, count: int) -> list[int]:
    faces = await asyncio.gather(*(client.avatar(f"a{i}").set("neutral", "happy", bias=-0.3) for i in range(count)))
    return [face.rev for face in faces]


def test_concurrent_puts_of_one_async_client_are_in_flight_together(app: FastAPI) -> None:
    async def main() -> Gate:
        gate = Gate(httpx.ASGITransport(app=app), IN_FLIGHT)
        async with AsyncClient(transport=gate) as client:
            revs = await _put_all(client, IN_FLIGHT)
        assert len(revs) == IN_FLIGHT
        return gate

    gate = anyio.run(main)
    assert gate.most == IN_FLIGHT
    assert gate.in_flight == 0


def test_a_retried_put_waits_without_holding_up_the_others(app: FastAPI) -> None:
    # Each first attempt answers 503 (Retry-After: 0); the retries must still all be in flight together.
    refused: set[str] = set()

    class RefuseOnce(httpx.AsyncBaseTransport):
        def __init__(self, inner: httpx.AsyncBaseTransport) -> None:
            self._inner = inner

        async def handle_async_request(self, request: httpx.Request) -> httpx.Response:
            if request.url.path not in refused:
                refused.add(request.url.path)
                body = {"error": "hub_unavailable", "detail": "the hub is down"}
                return httpx.Response(503, json=body, headers={"retry-after": "0"})
            return await self._inner.handle_async_request(request)

    async def main() -> Gate:
        gate = Gate(httpx.ASGITransport(app=app), IN_FLIGHT)
        async with AsyncClient(transport=RefuseOnce(gate)) as client:
            assert len(await _put_all(client, IN_FLIGHT)) == IN_FLIGHT
        return gate

    gate = anyio.run(main)
    assert len(refused) == IN_FLIGHT
    assert gate.most == IN_FLIGHT


class Service:
    """A keep-alive HTTP/1.1 server on 127.0.0.1 answering every request with `body`, counting its connections.

    It holds the first requests until `hold` are in flight at once, so that a client able to open more
    connections than its limit opens them.
    """

    def __init__(self, body: bytes, hold: int) -> None:
        head = b"HTTP/1.1 200 OK\r\ncontent-type: application/json\r\ncontent-length: %d\r\n\r\n" % len(body)
        self._answer = head + body
        self._hold = hold
        self._full = asyncio.Event()
        self.handlers: set[asyncio.Task[Any]] = set()
        self.connections = 0  # ever opened
        self.open = 0
        self.most_open = 0
        self.requests = 0
        self.in_flight = 0
        self.most_in_flight = 0

    async def handle(self, reader: asyncio.StreamReader, writer: asyncio.StreamWriter) -> None:
        task = asyncio.current_task()
        assert task is not None
        self.handlers.add(task)
        self.connections += 1
        self.open += 1
        self.most_open = max(self.most_open, self.open)
        try:
            while head := await reader.readuntil(b"\r\n\r\n"):
                lines = head.lower().split(b"\r\n")
                await reader.readexactly(
                    next((int(line[15:]) for line in lines if line.startswith(b"content-length:")), 0)
                )
                self.requests += 1
                self.in_flight += 1
                self.most_in_flight = max(self.most_in_flight, self.in_flight)
                if self.in_flight >= self._hold:
                    self._full.set()
                await asyncio.wait_for(self._full.wait(), 10)
                self.in_flight -= 1
                writer.write(self._answer)
                await writer.drain()
        except (asyncio.IncompleteReadError, ConnectionResetError):
            pass  # the client closed the connection
        finally:
            self.open -= 1
            writer.close()


def _avatar_face_body(app: FastAPI) -> bytes:
    with TestClient(app) as wire:
        response = wire.put("/v1/avatars/a0", json={"left": {"keyword": "neutral"}, "right": {"keyword": "happy"}})
        response.raise_for_status()
        return json.dumps(response.json()).encode()


async def _gathered_puts(body: bytes, calls: int, rounds: int = 1) -> Service:
    """`rounds` rounds of `calls` PUTs gathered at once through one AsyncClient, against a Service that holds
    the first IN_FLIGHT until all of them are in flight; the Service once each handler saw its connection
    closed by the client."""
    service = Service(body, hold=IN_FLIGHT)
    server = await asyncio.start_server(service.handle, "127.0.0.1", 0)
    port = server.sockets[0].getsockname()[1]
    try:
        async with AsyncClient(f"http://127.0.0.1:{port}") as client:
            for _ in range(rounds):
                assert len(await _put_all(client, calls)) == calls
        await asyncio.wait(service.handlers, timeout=10)
    finally:
        server.close()
        await server.wait_closed()
    return service


def test_default_limits_keep_every_connection_they_open() -> None:
    assert DEFAULT_LIMITS.max_keepalive_connections == DEFAULT_LIMITS.max_connections == IN_FLIGHT


def test_many_puts_reuse_at_most_the_default_limit_of_connections(app: FastAPI) -> None:
    calls = 5 * IN_FLIGHT  # gathered at once: the pool holds the calls past its limit
    # A second round goes on the same connections.
    service = asyncio.run(_gathered_puts(_avatar_face_body(app), calls, rounds=2))
    assert service.requests == 2 * calls
    assert service.most_in_flight == service.most_open == IN_FLIGHT
    assert service.connections == IN_FLIGHT  # every call after the first 16 reused one of theirs
    assert service.open == 0


class Sends:
    """Counts the requests httpcore's HTTP/1.1 connections are asked to send, and those they refuse as taken.

    A pool that hands one idle connection to several requests at once sees all but one refused
    (ConnectionNotAvailable), and each of those queue again for another pass of the pool.
    """

    def __init__(self, monkeypatch: pytest.MonkeyPatch) -> None:
        self.asked = 0
        self.refused = 0
        self._lock = threading.Lock()
        send_async, send = AsyncHTTP11Connection.handle_async_request, HTTP11Connection.handle_request

        async def counted_async(connection: AsyncHTTP11Connection, request: httpcore.Request) -> httpcore.Response:
            with self._counting():
                return await send_async(connection, request)

        def counted(connection: HTTP11Connection, request: httpcore.Request) -> httpcore.Response:
            with self._counting():
                return send(connection, request)

        monkeypatch.setattr(AsyncHTTP11Connection, "handle_async_request", counted_async)
        monkeypatch.setattr(HTTP11Connection, "handle_request", counted)

    @contextmanager
    def _counting(self) -> Iterator[None]:
        with self._lock:  # threads share a sync Client's connections
            self.asked += 1
        try:
            yield
        except httpcore.ConnectionNotAvailable:
            with self._lock:
                self.refused += 1
            raise


def test_gathered_puts_are_each_sent_once_on_a_connection_of_their_own(
    app: FastAPI, monkeypatch: pytest.MonkeyPatch
) -> None:
    # The service holds the first 16 until all are in flight, then answers them at once: the 64 queued calls
    # meet 16 connections turning idle together. httpcore 1.0's pool gave every queued call the same one.
    calls = 5 * IN_FLIGHT
    sends = Sends(monkeypatch)
    asyncio.run(_gathered_puts(_avatar_face_body(app), calls))
    assert sends.refused == 0
    assert sends.asked == calls


def test_puts_from_threads_sharing_a_client_are_each_sent_once(app: FastAPI, monkeypatch: pytest.MonkeyPatch) -> None:
    calls = 5 * IN_FLIGHT
    sends = Sends(monkeypatch)
    with serve_in_thread(app) as port, Client(f"http://127.0.0.1:{port}") as client, ThreadPoolExecutor(16) as threads:
        faces = list(threads.map(lambda i: client.avatar(f"a{i}").set("neutral", "happy"), range(calls)))
    assert len(faces) == calls
    assert sends.refused == 0
    assert sends.asked == calls


def test_sync_client_takes_the_same_limits() -> None:
    # Both constructors take `limits` with one default (their parameters are compared in test_client.py).
    for cls in (Client, AsyncClient):
        assert inspect.signature(cls.__init__).parameters["limits"].default is DEFAULT_LIMITS


class SniffioSearches(importlib.abc.MetaPathFinder):
    """Records each time the import system searches for sniffio (and finds nothing itself)."""

    def __init__(self) -> None:
        self.count = 0

    def find_spec(
        self, fullname: str, path: Sequence[str] | None, target: ModuleType | None = None
    ) -> importlib.machinery.ModuleSpec | None:
        if fullname == "sniffio":
            self.count += 1
        return None


@pytest.mark.skipif(importlib.util.find_spec("sniffio") is not None, reason="sniffio installed: imported once")
def test_an_async_client_stops_httpcore_searching_for_a_missing_sniffio(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.delitem(sys.modules, "sniffio", raising=False)
    searches = SniffioSearches()
    monkeypatch.setattr(sys, "meta_path", [searches, *sys.meta_path])

    def ask() -> Any:
        return httpcore._synchronization.current_async_library()

    ask()
    assert searches.count == 1  # each lock or event of httpcore's async pool searched sys.path again
    anyio.run(AsyncClient("http://127.0.0.1:1").aclose)
    before = searches.count
    for _ in range(10):
        assert ask() == "asyncio"
    assert searches.count == before
    with pytest.raises(ModuleNotFoundError):
        import sniffio  # type: ignore[import-not-found]  # noqa: F401  # absent on purpose: the test checks that
