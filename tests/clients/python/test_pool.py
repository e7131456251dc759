"""The pools of the clients' transports: one pass of `_pool.assign` over connections in given states, sans I/O.

The pool is the real one a `Client` gets (httpcore's ConnectionPool with the pass replaced), its requests
httpcore's own; the connections are stand-ins in a given state, so nothing here opens a socket.
"""

from __future__ import annotations

import anyio
import httpcore
import httpx
import pytest
from httpcore._sync.connection_pool import PoolRequest

from asymface_client import AsyncClient, Client
from asymface_client._pool import _AsyncPool, _fix, _Pool

URL = "http://127.0.0.1:1/v1/avatars/a"
ORIGIN = httpcore.URL(URL).origin
OTHER = httpcore.URL("http://127.0.0.1:2/").origin


class Connection(httpcore.ConnectionInterface):
    """An HTTP/1.1 connection as a pool pass sees it: "idle", "active", "closed" (by us) or "expired"
    (idle, and the server has closed it, or its keep-alive ran out)."""

    def __init__(self, state: str = "idle", origin: httpcore.Origin = ORIGIN) -> None:
        self.state = state
        self.origin = origin

    def is_closed(self) -> bool:
        return self.state == "closed"

    def has_expired(self) -> bool:
        return self.state == "expired"

    def is_idle(self) -> bool:
        return self.state == "idle"

    def is_available(self) -> bool:  # HTTP/1.1: one request at a time, so available is idle
        return self.state == "idle"

    def can_handle_request(self, origin: httpcore.Origin) -> bool:
        return origin == self.origin

    def __repr__(self) -> str:
        return f"<Connection {self.state}>"


def pool(connections: list[Connection], max_connections: int, max_keepalive: int | None = None) -> _Pool:
    limits = httpx.Limits(max_connections=max_connections, max_keepalive_connections=max_keepalive)
    transport = httpx.HTTPTransport(limits=limits)
    _fix(transport)
    made = transport._pool
    assert isinstance(made, _Pool)
    made._connections[:] = connections
    return made


def queue(into: _Pool, count: int, url: str = URL) -> list[PoolRequest]:
    requests = [PoolRequest(httpcore.Request("PUT", url)) for _ in range(count)]
    into._requests += requests
    return requests


def test_requests_queued_together_get_a_connection_each() -> None:
    # httpcore's own pass gives all three the first idle connection; two then fail and queue again.
    idle = [Connection(), Connection()]
    p = pool([Connection("active"), *idle, Connection("active")], max_connections=4)
    first, second, third = queue(p, 3)
    assert p._assign_requests_to_connections() == []
    assert [first.connection, second.connection] == idle
    assert third.is_queued()


def test_a_connection_given_to_a_request_not_yet_started_on_it_stays_that_requests() -> None:
    # Given, but still idle until its request wakes and starts: neither given again nor closed as surplus.
    idle = Connection()
    p = pool([idle], max_connections=1, max_keepalive=0)
    (waking,) = queue(p, 1)
    waking.assign_to_connection(idle)
    (later,) = queue(p, 1)
    assert p._assign_requests_to_connections() == []
    assert waking.connection is idle
    assert later.is_queued()
    assert p._connections == [idle]


def test_idle_connections_past_the_keepalive_limit_are_closed_first_in_the_pools_order() -> None:
    idle = [Connection() for _ in range(5)]
    active = [Connection("active") for _ in range(3)]
    p = pool([idle[0], active[0], *idle[1:3], *active[1:], *idle[3:]], max_connections=8, max_keepalive=2)
    assert p._assign_requests_to_connections() == idle[:3]
    assert p._connections == [active[0], *active[1:], *idle[3:]]


def test_the_keepalive_limit_counts_idle_connections_not_all_of_them() -> None:
    # httpcore 1.0 closes the one idle connection because 8 connections are more than 4 (httpcore PR #1035).
    connections = [Connection(), *(Connection("active") for _ in range(7))]
    p = pool(connections, max_connections=8, max_keepalive=4)
    assert p._assign_requests_to_connections() == []
    assert p._connections == connections


def test_closed_connections_leave_the_pool_and_expired_ones_are_closed() -> None:
    closed, expired, idle = Connection("closed"), Connection("expired"), Connection()
    p = pool([closed, expired, idle], max_connections=4)
    (request,) = queue(p, 1)
    assert p._assign_requests_to_connections() == [expired]  # closed: nothing left to close
    assert p._connections == [idle]
    assert request.connection is idle


def test_under_the_limit_a_request_with_no_free_connection_gets_a_new_one() -> None:
    active = Connection("active")
    p = pool([active], max_connections=2)
    first, second = queue(p, 2)
    assert p._assign_requests_to_connections() == []
    assert isinstance(first.connection, httpcore.HTTPConnection)
    assert first.connection.can_handle_request(ORIGIN)
    assert p._connections == [active, first.connection]
    assert second.is_queued()  # the new connection is first's, and the pool is full


def test_a_full_pool_closes_a_free_connection_to_another_origin_to_open_one_to_this_one() -> None:
    elsewhere, active = Connection(origin=OTHER), Connection("active")
    p = pool([elsewhere, active], max_connections=2)
    (request,) = queue(p, 1)
    assert p._assign_requests_to_connections() == [elsewhere]
    assert isinstance(request.connection, httpcore.HTTPConnection)
    assert p._connections == [active, request.connection]


def test_both_clients_send_through_pools_with_this_pass() -> None:
    with Client("http://127.0.0.1:1") as client:
        assert type(client._http._transport._pool) is _Pool  # type: ignore[attr-defined]

    async def pool_type() -> type:
        async with AsyncClient("http://127.0.0.1:1") as client:
            return type(client._http._transport._pool)  # type: ignore[attr-defined]

    assert anyio.run(pool_type) is _AsyncPool


def test_the_clients_still_take_their_proxies_from_the_environment(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("HTTP_PROXY", "http://127.0.0.1:9")
    monkeypatch.delenv("NO_PROXY", raising=False)
    monkeypatch.delenv("no_proxy", raising=False)
    with Client("http://service.example") as client:
        (proxy,) = [t for pattern, t in client._http._mounts.items() if pattern.matches(httpx.URL("http://a.example"))]
        assert proxy is not None and type(proxy._pool) is httpcore.HTTPProxy  # type: ignore[attr-defined]
        assert type(client._http._transport._pool) is _Pool  # type: ignore[attr-defined]


@pytest.mark.parametrize(
    "transport",
    [
        pytest.param(lambda: httpx.HTTPTransport(proxy="http://127.0.0.1:9"), id="proxy"),
        pytest.param(lambda: httpx.HTTPTransport(http2=True), id="http2"),
    ],
)
def test_pools_the_pass_does_not_know_are_left_as_httpcore_made_them(transport: object) -> None:
    made = transport()  # type: ignore[operator]
    kind = type(made._pool)
    _fix(made)
    assert type(made._pool) is kind
    assert kind not in (_Pool, _AsyncPool)
