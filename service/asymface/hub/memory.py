"""The in-memory hub, the default: one process's crowd is the whole truth; `make serve` needs nothing else.

asyncio only for the expiry sweep; state is lost when the process ends.
"""

from __future__ import annotations

import asyncio
import contextlib
from collections.abc import Sequence

from ..stream.crowd import AvatarState, Crowd
from ..stream.pose import Targets
from .base import Hub, HubStatus, slices

__all__ = ["MemoryHub"]

#: Seconds between expiry sweeps; reads hide an expired avatar before its sweep anyway.
SWEEP_S = 1.0


class MemoryHub(Hub):
    kind = "memory"

    def __init__(self, crowd: Crowd, ttl_s: float) -> None:
        super().__init__(crowd, ttl_s)
        self._rev = 0
        self._sweeper: asyncio.Task[None] | None = None

    async def start(self) -> None:
        if self._sweeper is None:
            self._sweeper = asyncio.create_task(self._sweep(), name="asymface-memory-hub-sweep")

    async def stop(self) -> None:
        if self._sweeper is not None:
            self._sweeper.cancel()
            with contextlib.suppress(asyncio.CancelledError):
                await self._sweeper
            self._sweeper = None

    async def _sweep(self) -> None:
        while True:
            await asyncio.sleep(SWEEP_S)
            self.crowd.prune(self.now())

    async def put(self, state: AvatarState) -> AvatarState:
        self.crowd.prune(state.start)  # so that a full crowd frees its expired avatars first
        self.crowd.check_room(state.id)
        self._rev += 1
        return self._apply(state, self._rev)

    async def put_many(self, states: Sequence[AvatarState]) -> list[AvatarState]:
        if not states:
            return []
        return await self._apply_many(states, self._bulk_rev([state.id for state in states], states[0].start))

    async def put_targets(self, targets: Targets, now: float) -> int:
        """Hub.put_targets without states to hand over: each slice's states are made and written column by column
        (crowd.write_targets), the same crowd as put_many of crowd.transitions gives."""
        if not len(targets):
            return 0
        rev = self._bulk_rev(targets.ids, now)  # (other writes may take the next ones while the loop is free)
        async for lo, hi in slices(len(targets)):
            self.crowd.write_targets(targets, now, self.ttl_s, rev, lo, hi)
        return rev

    def _bulk_rev(self, ids: Sequence[str], now: float) -> int:
        """The revision of a bulk write of `ids` at `now`, once the expired avatars are gone and its new ids fit
        (TooManyAvatars otherwise, nothing taken)."""
        self.crowd.prune(now)
        self._check_room_many(ids)
        self._rev += 1
        return self._rev

    async def delete(self, avatar_id: str) -> bool:
        return self.crowd.remove(avatar_id)

    def status(self) -> HubStatus:
        return HubStatus(self.kind, "ready", len(self.crowd))
