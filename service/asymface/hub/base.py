"""The hub interface: where live avatars' states are written, and the local replica every instance reads.

May use asyncio (the hub is the async edge of the engine); no framework here. Readers (sessions, GET)
read `hub.crowd` synchronously; only writes await.
"""

from __future__ import annotations

import asyncio
import time
from abc import ABC, abstractmethod
from collections.abc import AsyncIterator, Sequence
from dataclasses import dataclass
from types import TracebackType
from typing import Literal, Self

from ..core.errors import AsymfaceError
from ..stream.crowd import AvatarState, Crowd, TooManyAvatars
from ..stream.pose import Targets

__all__ = ["APPLY_SLICE", "Hub", "HubState", "HubStatus", "HubUnavailable", "slices"]

#: States per crowd.upsert when a bulk write is applied: a write of tens of thousands of avatars in one piece
#: would hold the event loop for all of them, so it goes in slices with the loop free between them (`make bench`
#: measures a bulk write). Watchers hear of each slice: a stream session wakes once per slice holding some of its
#: avatars (once, for up to APPLY_SLICE avatars written together).
APPLY_SLICE = 1000


async def slices(n: int) -> AsyncIterator[tuple[int, int]]:
    """(lo, hi) of n items in slices of APPLY_SLICE, the event loop free between them (a sleep(0) before each
    slice but the first): the one way a bulk write's steps on the loop take turns with everything else."""
    for lo in range(0, n, APPLY_SLICE):
        if lo:
            await asyncio.sleep(0)
        yield lo, lo + APPLY_SLICE


HubState = Literal["ready", "starting", "degraded"]


class HubUnavailable(AsymfaceError):
    """The shared store cannot take writes now (Redis unreachable); streaming goes on with the last state.

    Raised by a write, it means "unknown": the store may have applied the write before its answer was
    lost (never after the hub raised, see hub.redis). Writes are idempotent in their end state, so the
    caller retries the same write (HTTP: 503 hub_unavailable with Retry-After).
    """

    code = "hub_unavailable"


@dataclass(frozen=True)
class HubStatus:
    """kind: "memory" or "redis"; state: ready, starting (no state loaded yet) or degraded (store lost)."""

    kind: str
    state: HubState
    avatars: int
    detail: str = ""


class Hub(ABC):
    """Writes go through `put`, `put_many` and `delete`; `crowd` is this instance's replica of every avatar.

    A state passed to `put` comes from `crowd.transition` or `crowd.playback` with rev 0; the hub gives
    it the next revision, stores it, applies it to the local crowd and returns it. `put_many` is one write
    of many avatars (distinct ids): one revision for all, all stored or none, applied in slices of APPLY_SLICE.
    """

    kind = "hub"

    def __init__(self, crowd: Crowd, ttl_s: float) -> None:
        self.crowd = crowd
        self.ttl_s = ttl_s

    @staticmethod
    def now() -> float:
        """Wall-clock seconds: avatar timelines are in Unix time so that instances agree."""
        return time.time()

    async def start(self) -> None:  # noqa: B027 (optional hook: the memory hub needs no start)
        """Connect and load; returns at once (readiness tells when the state is loaded)."""

    async def stop(self) -> None:  # noqa: B027
        """Disconnect and end every task the hub started."""

    @abstractmethod
    async def put(self, state: AvatarState) -> AvatarState:
        """Store `state` under the next revision; HubUnavailable (applied or not) or stream.TooManyAvatars."""

    @abstractmethod
    async def put_many(self, states: Sequence[AvatarState]) -> list[AvatarState]:
        """`put` of every state at once under one revision; all or nothing, HubUnavailable or TooManyAvatars."""

    @abstractmethod
    async def put_targets(self, targets: Targets, now: float) -> int:
        """A bulk write: crowd.transitions of every target at `now`, as put_many writes those states (all or
        nothing, under one revision), without making them (Crowd.moves, Crowd.file_moves); returns that revision
        (0 for no targets). The loop is free between slices."""

    @abstractmethod
    async def delete(self, avatar_id: str) -> bool:
        """Remove the avatar; False if it did not exist. HubUnavailable (removed or not) when the store fails."""

    @abstractmethod
    def status(self) -> HubStatus: ...

    def _apply(self, state: AvatarState, rev: int) -> AvatarState:
        stored = state.with_rev(rev)
        self.crowd.upsert([stored])
        return stored

    async def _apply_many(self, states: Sequence[AvatarState], rev: int) -> list[AvatarState]:
        stored: list[AvatarState] = []
        async for lo, hi in slices(len(states)):
            part = [state.with_rev(rev) for state in states[lo:hi]]
            self.crowd.upsert(part)
            stored += part
        return stored

    async def _upsert(self, states: Sequence[AvatarState]) -> None:
        """crowd.upsert in slices of APPLY_SLICE, the loop free in between (see APPLY_SLICE)."""
        async for lo, hi in slices(len(states)):
            self.crowd.upsert(states[lo:hi])

    def _check_room_many(self, ids: Sequence[str]) -> None:
        """crowd.check_room for a whole write: TooManyAvatars if its new ids would exceed max_avatars."""
        limit = self.crowd.max_avatars
        if limit is not None:
            fresh = self.crowd.count_new(ids)
            if fresh and len(self.crowd) + fresh > limit:
                raise TooManyAvatars(limit)

    async def __aenter__(self) -> Self:
        await self.start()
        return self

    async def __aexit__(
        self, kind: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> None:
        await self.stop()
