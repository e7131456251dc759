"""Tests of hub/memory.py: revisions, capacity, deletion and the expiry sweep, on a real event loop."""

from __future__ import annotations

import asyncio

import pytest

from asymface.hub import MemoryHub, open_hub
from asymface.hub import memory as memory_module
from asymface.stream.crowd import Crowd, TooManyAvatars

from ..stream.helpers import BETA, target


def test_puts_get_increasing_revisions_and_apply_locally() -> None:
    async def main() -> None:
        hub = MemoryHub(Crowd(BETA), ttl_s=60)
        first = await hub.put(hub.crowd.transition("a", target("happy"), 0.0, hub.ttl_s))
        second = await hub.put(hub.crowd.transition("a", target("sad"), 1.0, hub.ttl_s))
        assert (first.rev, second.rev) == (1, 2)
        assert hub.crowd.get("a") is second
        assert await hub.delete("a") and not await hub.delete("a")
        assert hub.status().state == "ready" and hub.status().kind == "memory"

    asyncio.run(asyncio.wait_for(main(), 10))


def test_a_full_hub_refuses_new_avatars_after_dropping_expired_ones() -> None:
    async def main() -> None:
        hub = MemoryHub(Crowd(BETA, max_avatars=1), ttl_s=10)
        await hub.put(hub.crowd.transition("a", target("happy"), 0.0, hub.ttl_s))
        with pytest.raises(TooManyAvatars):
            await hub.put(hub.crowd.transition("b", target("happy"), 5.0, hub.ttl_s))
        await hub.put(hub.crowd.transition("b", target("happy"), 10.0, hub.ttl_s))  # "a" expired at 10
        assert list(hub.crowd) == ["b"]

    asyncio.run(asyncio.wait_for(main(), 10))


def test_the_sweep_prunes_expired_avatars(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(memory_module, "SWEEP_S", 0.01)

    async def main() -> None:
        hub = open_hub(BETA, ttl_s=0.05)
        async with hub:
            await hub.put(hub.crowd.transition("a", target("happy"), hub.now(), hub.ttl_s))
            assert "a" in hub.crowd
            for _ in range(200):
                if "a" not in hub.crowd:
                    break
                await asyncio.sleep(0.01)
            assert "a" not in hub.crowd

    asyncio.run(asyncio.wait_for(main(), 10))


def test_put_many_is_one_write_one_revision_and_one_change() -> None:
    async def main() -> None:
        hub = MemoryHub(Crowd(BETA), ttl_s=60)
        await hub.put(hub.crowd.transition("a", target("happy"), 0.0, hub.ttl_s))
        heard: list[object] = []
        hub.crowd.watch(heard.append)
        states = [hub.crowd.transition(i, target("sad"), 1.0, hub.ttl_s) for i in ("a", "b", "c")]
        stored = await hub.put_many(states)
        assert [s.rev for s in stored] == [2, 2, 2] and [s.id for s in stored] == ["a", "b", "c"]
        assert heard == [{"a", "b", "c"}]
        assert all(hub.crowd.get(s.id) is s for s in stored)
        assert await hub.put_many([]) == [] and heard == [{"a", "b", "c"}]

    asyncio.run(asyncio.wait_for(main(), 10))


def test_put_many_past_the_limit_writes_nothing_after_dropping_expired_ones() -> None:
    async def main() -> None:
        hub = MemoryHub(Crowd(BETA, max_avatars=3), ttl_s=10)
        await hub.put(hub.crowd.transition("a", target("happy"), 0.0, hub.ttl_s))
        await hub.put(hub.crowd.transition("b", target("happy"), 5.0, hub.ttl_s))
        many = [hub.crowd.transition(i, target("sad"), 6.0, hub.ttl_s) for i in ("a", "c", "d")]
        with pytest.raises(TooManyAvatars):
            await hub.put_many(many)
        assert sorted(hub.crowd) == ["a", "b"] and hub.crowd.get("a").rev == 1  # type: ignore[union-attr]
        later = [hub.crowd.transition(i, target("sad"), 10.0, hub.ttl_s) for i in ("b", "c", "d")]
        await hub.put_many(later)  # "a" expired at 10: room for two new ones beside "b"
        assert sorted(hub.crowd) == ["b", "c", "d"]

    asyncio.run(asyncio.wait_for(main(), 10))
