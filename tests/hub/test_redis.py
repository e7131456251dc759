"""Tests of hub/redis.py against a real redis-server: replicas converge, and survive a Redis restart."""

from __future__ import annotations

import asyncio
import re
import time
from collections.abc import Awaitable, Callable, Iterator
from pathlib import Path
from typing import Any, cast

import numpy as np
import pytest
import redis
import redis.asyncio

from asymface.hub import HubUnavailable, open_hub
from asymface.hub.base import APPLY_SLICE
from asymface.hub.redis import WRITTEN_KEPT, RedisHub
from asymface.stream.crowd import ROW_ARRAYS, TooManyAvatars
from asymface.stream.pose import Targets
from asymface.stream.records import decode_record, encode_state
from asymface.stream.views import View, evaluate

from ..stream.helpers import BETA, flow, target
from ..support import RedisServer

pytestmark = pytest.mark.e2e


@pytest.fixture
def redis_server(tmp_path: Path) -> Iterator[RedisServer]:
    with RedisServer(tmp_path) as server:
        yield server


def hub_of(server: RedisServer, prefix: str = "t") -> RedisHub:
    hub = open_hub(BETA, redis_url=server.url, prefix=prefix, ttl_s=60, reconnect_max_s=0.2)
    assert isinstance(hub, RedisHub)
    return hub


async def until(predicate: Callable[[], bool], timeout: float = 5.0) -> None:
    deadline = time.monotonic() + timeout
    while not predicate():
        assert time.monotonic() < deadline, "timed out"
        await asyncio.sleep(0.005)


def run(main: Callable[[], Awaitable[None]], timeout: float = 30.0) -> None:
    asyncio.run(asyncio.wait_for(main(), timeout))


def test_a_write_on_one_replica_reaches_the_other_with_the_same_faces(redis_server: RedisServer) -> None:
    async def main() -> None:
        async with hub_of(redis_server) as a, hub_of(redis_server) as b:
            assert await a.wait_ready(10) and await b.wait_ready(10)
            now = a.now()
            stored = await a.put(a.crowd.transition("x", target("happy", "sad", transition_s=1.0), now, a.ttl_s))
            f = flow({"left": [{"t": 0, "emotion": {"keyword": "angry"}}, {"t": 1, "emotion": {"keyword": "sad"}}]})
            await b.put(
                b.crowd.playback(
                    "y", f, now, b.ttl_s, transition_s=0.2, ease=1, bias_valence_weight=0.5, symmetric_mix=0.5
                )
            )
            await until(lambda: "x" in b.crowd and "y" in a.crowd)
            assert b.crowd.get("x").rev == stored.rev  # type: ignore[union-attr]
            for t in (now, now + 0.3, now + 0.9, now + 5):
                np.testing.assert_array_equal(
                    evaluate([View(a.crowd, ["x", "y"])], t)[1], evaluate([View(b.crowd, ["x", "y"])], t)[1]
                )
            assert await b.delete("x")
            await until(lambda: "x" not in a.crowd)
            assert not await a.delete("x")

    run(main)


def test_a_starting_replica_loads_what_redis_holds(redis_server: RedisServer) -> None:
    async def main() -> None:
        async with hub_of(redis_server) as a:
            assert await a.wait_ready(10)
            for i in range(1500):  # more than one SCAN/MGET batch
                await a.put(a.crowd.transition(f"a{i}", target("happy"), a.now(), a.ttl_s))
            async with hub_of(redis_server) as late, hub_of(redis_server, prefix="other") as other:
                assert await late.wait_ready(10) and await other.wait_ready(10)
                assert len(late.crowd) == 1500 and len(other.crowd) == 0

    run(main)


def test_redis_down_keeps_the_replica_refuses_writes_and_reconnects(redis_server: RedisServer) -> None:
    async def main() -> None:
        async with hub_of(redis_server) as hub:
            assert await hub.wait_ready(10)
            before = await hub.put(hub.crowd.transition("x", target("happy"), hub.now(), hub.ttl_s))
            await asyncio.to_thread(redis_server.stop)
            await until(lambda: hub.status().state == "degraded")
            assert "x" in hub.crowd  # streams go on with the last known state
            with pytest.raises(HubUnavailable):
                await hub.put(hub.crowd.transition("x", target("sad"), hub.now(), hub.ttl_s))
            with pytest.raises(HubUnavailable):
                await hub.delete("x")
            await asyncio.to_thread(redis_server.start)  # same port, empty: no persistence
            await until(lambda: hub.status().state == "ready", timeout=10)
            assert hub.reconnects == 1
            assert "x" not in hub.crowd  # Redis is the truth, and it lost x
            after = await hub.put(hub.crowd.transition("x", target("sad"), hub.now(), hub.ttl_s))
            assert after.rev > before.rev  # revisions keep growing across the restart

    run(main)


def test_a_hub_that_never_reaches_redis_stays_starting_and_refuses_writes() -> None:
    async def main() -> None:
        hub = open_hub(BETA, redis_url="redis://127.0.0.1:1/0", reconnect_max_s=0.05)
        async with hub:
            assert not await hub.wait_ready(0.3)  # type: ignore[attr-defined]
            assert hub.status().state == "starting" and "Redis" in hub.status().detail
            with pytest.raises(HubUnavailable) as info:
                await hub.put(hub.crowd.transition("x", target("sad"), hub.now(), hub.ttl_s))
            assert "127.0.0.1" not in str(info.value)

    run(main)


#: Commands a write script runs inside Redis (commandstats counts them too), and the client's health checks.
_INSIDE_SCRIPTS = {"cmdstat_set", "cmdstat_get", "cmdstat_time", "cmdstat_publish"}
_AROUND = {"cmdstat_info", "cmdstat_ping"}


def test_a_bulk_write_is_one_round_trip_and_reaches_the_other_replica_as_one_change(
    redis_server: RedisServer,
) -> None:
    store = redis.Redis.from_url(redis_server.url, socket_timeout=5)

    def calls() -> dict[str, int]:
        return {k: v["calls"] for k, v in store.info("commandstats").items()}

    async def main() -> None:
        async with hub_of(redis_server) as a, hub_of(redis_server) as b:
            assert await a.wait_ready(10) and await b.wait_ready(10)
            now = a.now()
            first = await a.put(a.crowd.transition("x0", target("sad"), now, a.ttl_s))  # one-record messages apply too
            await until(lambda: "x0" in b.crowd)
            heard: list[object] = []
            b.crowd.watch(heard.append)
            ids = [f"x{i}" for i in range(2500)]  # three slices of APPLY_SLICE
            states = [a.crowd.transition(i, target("happy", "sad", transition_s=1.0), now, a.ttl_s) for i in ids]
            before = await asyncio.to_thread(calls)
            stored = await a.put_many(states)
            after = await asyncio.to_thread(calls)
            made = {k: n - before.get(k, 0) for k, n in after.items() if n != before.get(k, 0)}
            assert {k: n for k, n in made.items() if k not in _INSIDE_SCRIPTS | _AROUND} == {"cmdstat_evalsha": 1}
            assert made["cmdstat_publish"] == 1 and made["cmdstat_set"] == 2501  # one message; records + rev key
            assert len({s.rev for s in stored}) == 1 and stored[0].rev > first.rev
            await until(lambda: all(i in b.crowd for i in ids) and b.crowd.get("x0").rev == stored[0].rev)  # type: ignore[union-attr]
            # The replica applies the one message as the writer does, a slice at a time (one notice each).
            assert heard == [set(ids[i : i + APPLY_SLICE]) for i in range(0, 2500, APPLY_SLICE)]
            for t in (now, now + 0.5, now + 2):
                np.testing.assert_array_equal(
                    evaluate([View(a.crowd, ids)], t)[1], evaluate([View(b.crowd, ids)], t)[1]
                )
            raw = await asyncio.to_thread(store.get, a.key("x7"))
            assert raw is not None and decode_record(raw).rev == stored[0].rev

    try:
        run(main)
    finally:
        store.close()


#: Every character an avatar id may hold (stream.crowd.AVATAR_ID_PATTERN), one id each, and ids mixing them.
_ID_CHARS = "ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789_.-"
_ODD_IDS = [*_ID_CHARS, "a.b-c_D9", "..", "-_-", "x" * 64, _ID_CHARS[:64]]


@pytest.mark.parametrize(
    "ids",
    [["solo"], ["x" * 64], _ODD_IDS, [f"m{i}" for i in range(2500)]],
    ids=["one", "one-of-64-chars", "every-char", "2500"],
)
def test_a_bulk_write_stores_and_publishes_each_record_as_a_single_write_does(
    redis_server: RedisServer, ids: list[str]
) -> None:
    """The bulk script splits the ids and records it gets joined: each key holds the record encode_state gives
    (rev first), with the TTL, and the one message is those records one per line, in the order of the write."""
    store = redis.Redis.from_url(redis_server.url, socket_timeout=5)

    async def main() -> None:
        listener = redis.asyncio.Redis.from_url(redis_server.url, socket_timeout=5)
        async with hub_of(redis_server) as hub, listener.pubsub() as pubsub:
            assert await hub.wait_ready(10)
            await pubsub.subscribe("t:changes")
            first = await pubsub.get_message(timeout=5)
            assert first is not None and first["type"] == "subscribe"
            states = [hub.crowd.transition(i, target("happy", "sad", transition_s=1.0), hub.now(), 60) for i in ids]
            stored = await hub.put_many(states)
            message = await pubsub.get_message(timeout=5)
            assert message is not None and message["type"] == "message"
            assert message["data"] == b"\n".join(encode_state(s) for s in stored)
            assert [s.id for s in stored] == ids and len({s.rev for s in stored}) == 1
            raw = await asyncio.to_thread(store.mget, [hub.key(i) for i in ids])
            assert raw == [encode_state(s) for s in stored]
            ttls = await asyncio.to_thread(lambda: [store.pttl(hub.key(i)) for i in (ids[0], ids[-1])])
            assert all(55_000 < ms <= 60_000 for ms in ttls), ttls
            assert await asyncio.to_thread(store.dbsize) == len(ids) + 1  # the avatars and the revision key
        await listener.aclose()

    try:
        run(main)
    finally:
        store.close()


def test_writes_recover_when_redis_forgot_the_scripts(redis_server: RedisServer) -> None:
    """Scripts go by EVALSHA; after SCRIPT FLUSH (or a Redis restart) a NOSCRIPT makes the hub send the text once
    (EVAL, which caches it again), and the write lands as usual."""
    store = redis.Redis.from_url(redis_server.url, socket_timeout=5)

    def calls() -> dict[str, int]:
        stats = store.info("commandstats")
        return {k: stats.get(f"cmdstat_{k}", {}).get("calls", 0) for k in ("eval", "evalsha")}

    async def main() -> None:
        async with hub_of(redis_server) as hub:
            assert await hub.wait_ready(10)
            now = hub.now()
            writes: dict[str, Callable[[], Awaitable[object]]] = {
                "put": lambda: hub.put(hub.crowd.transition("one", target("sad"), now, 60)),
                "put_many": lambda: hub.put_many([hub.crowd.transition(i, target("sad"), now, 60) for i in "ab"]),
                "delete": lambda: hub.delete("one"),
            }
            for name, write in writes.items():
                await asyncio.to_thread(store.script_flush)
                before = await asyncio.to_thread(calls)
                assert await write(), name
                middle = await asyncio.to_thread(calls)
                assert {k: middle[k] - before[k] for k in middle} == {"eval": 1, "evalsha": 1}, name
                if name != "delete":
                    assert await write(), name
                    after = await asyncio.to_thread(calls)
                    assert {k: after[k] - middle[k] for k in after} == {"eval": 0, "evalsha": 1}, name  # cached
            assert "one" not in hub.crowd and "a" in hub.crowd and "b" in hub.crowd
            raw = await asyncio.to_thread(store.get, hub.key("a"))
            assert raw == encode_state(hub.crowd.get("a"))  # type: ignore[arg-type]

    try:
        run(main)
    finally:
        store.close()


def test_a_bulk_write_past_the_limit_sends_nothing(redis_server: RedisServer) -> None:
    async def main() -> None:
        hub = open_hub(BETA, redis_url=redis_server.url, prefix="l", ttl_s=60, max_avatars=2, reconnect_max_s=0.2)
        async with hub:
            assert await hub.wait_ready(10)  # type: ignore[attr-defined]
            states = [hub.crowd.transition(i, target("sad"), hub.now(), hub.ttl_s) for i in ("a", "b", "c")]
            with pytest.raises(TooManyAvatars):
                await hub.put_many(states)
            assert len(hub.crowd) == 0
            assert await hub.put_many(states[:2])

    run(main)


def test_a_replica_knows_the_messages_of_its_own_applied_writes_once() -> None:
    """RedisHub._own: a message whose rev this instance wrote and applied is recognised (not decoded) once;
    any other message, or a malformed head, is decoded as before."""
    hub = open_hub(BETA, redis_url="redis://127.0.0.1:1/0", prefix="t", ttl_s=60)  # never started
    assert isinstance(hub, RedisHub)
    assert not hub._own(b'{"rev":5,"id":"a"}')
    hub._wrote(5)
    assert not hub._own(b'{"rev":6,"id":"a"}') and not hub._own(b'{"id":"a","rev":5}') and not hub._own(b'{"rev":5}')
    assert hub._own(b'{"rev":5,"id":"a"}\n{"rev":5,"id":"b"}')
    assert not hub._own(b'{"rev":5,"id":"a"}')  # once
    for rev in range(1000):
        hub._wrote(rev)
    assert len(hub._written) == WRITTEN_KEPT
    assert hub._own(b'{"rev":999,"id":"a"}') and not hub._own(b'{"rev":0,"id":"a"}')


def _without_revs(data: bytes) -> bytes:
    return re.sub(rb'\{"rev":\d+,', b"{", data)


def test_put_targets_stores_publishes_and_applies_what_put_many_of_the_transitions_does(
    redis_server: RedisServer,
) -> None:
    """RedisHub.put_targets (each slice's moves encoded and filed column by column) against put_many of
    crowd.transitions, on two prefixes with the same history at the same time: the same records in Redis and in
    the one message but for the revision, the same crowd, the same replica. Three slices of APPLY_SLICE; held
    avatars moving, playing a flow (dropped) and layered, and new ids, some of them layered anew."""
    store = redis.Redis.from_url(redis_server.url, socket_timeout=5)
    ids = ["h0", "h1", "h2", *(f"n{i}" for i in range(2500))]

    def layering(i: int) -> dict[str, Any]:
        return {"regions": {"eyes": 0.5}, "speaking": True} if i % 9 == 4 else {}

    kinds = [target("angry", bias=i / 3000, transition_s=[0.0, 0.7][i % 2], **layering(i)) for i in range(len(ids))]
    targets = Targets.of(ids, kinds)

    async def main() -> None:
        listener = redis.asyncio.Redis.from_url(redis_server.url, socket_timeout=5)
        async with (
            hub_of(redis_server, "p") as mine,
            hub_of(redis_server, "q") as theirs,
            hub_of(redis_server, "p") as replica,
            listener.pubsub() as pubsub,
        ):
            assert all([await h.wait_ready(10) for h in (mine, theirs, replica)])
            await pubsub.subscribe("p:changes", "q:changes")
            now = mine.now()
            for hub in (mine, theirs):
                c = hub.crowd
                await hub.put(c.transition("h0", target("sad", transition_s=30), now - 1, hub.ttl_s))
                f = flow({"left": [{"t": 0, "emotion": {"keyword": "sad"}}, {"t": 2, "emotion": {"vad": [0.1, 0, 0]}}]})
                played = c.playback(
                    "h1", f, now - 1, hub.ttl_s, transition_s=0.0, ease=1, bias_valence_weight=0.25, symmetric_mix=0.0
                )
                await hub.put(played)
                await hub.put(c.transition("h2", target("happy", regions={"mouth": 0.3}, speaking=True), now, 60))
            rev = await mine.put_targets(targets, now)
            stored = await theirs.put_many(theirs.crowd.transitions(targets, now, theirs.ttl_s))
            assert rev > 0 and {s.rev for s in stored} == {stored[0].rev}
            published: dict[bytes, bytes] = {}
            while len(published) < 2 or not all(b"n2499" in data for data in published.values()):
                message = await pubsub.get_message(timeout=5)
                assert message is not None
                if message["type"] == "message":
                    published[message["channel"]] = message["data"]
            assert published[b"p:changes"].startswith(b'{"rev":%d,' % rev)
            assert _without_revs(published[b"p:changes"]) == _without_revs(published[b"q:changes"])
            raw = await asyncio.to_thread(lambda: [store.mget([f"{p}:avatar:{i}" for i in ids]) for p in "pq"])
            assert all(isinstance(r, bytes) for r in raw[0] + raw[1])
            assert [_without_revs(cast(bytes, r)) for r in raw[0]] == [_without_revs(cast(bytes, r)) for r in raw[1]]
            a, b = mine.crowd, theirs.crowd
            n = len(a._states)
            assert n == len(b._states) == len(ids) + 1
            for name in ROW_ARRAYS:
                if name != "rev":  # (Redis' clock: each prefix's write has its own)
                    assert getattr(a, name)[:n].tobytes() == getattr(b, name)[:n].tobytes(), name
            assert (a.rev[1:n] == rev).all() and (b.rev[1:n] == stored[0].rev).all()
            assert (a.flow_count, a.flows_generation) == (b.flow_count, b.flows_generation)
            for avatar_id in ids:
                x, y = a.get(avatar_id), b.get(avatar_id)
                assert x is not None and y is not None and x.rev == rev and y.rev == stored[0].rev
                assert _without_revs(encode_state(x)) == _without_revs(encode_state(y)), avatar_id
            r = replica.crowd
            await until(lambda: all(r.row(i) and r.rev[r.row(i)] == rev for i in ids))  # (row and rev: builds nothing)
            for name in ROW_ARRAYS:  # the replica filed the message's slices column by column too, no state made
                assert getattr(replica.crowd, name)[:n].tobytes() == getattr(a, name)[:n].tobytes(), name
            assert replica.crowd._states[1:] == [None] * (n - 1)
            for t in (now, now + 0.5, now + 2):
                np.testing.assert_array_equal(
                    evaluate([View(a, ids)], t)[1], evaluate([View(replica.crowd, ids)], t)[1]
                )
        await listener.aclose()

    try:
        run(main)
    finally:
        store.close()
