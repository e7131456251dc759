"""Heavy work off the event loop: a bounded thread pool per kind of work, and the 503 beyond its queue.

Only the asyncio side lives here; what runs in a thread is plain numpy/orjson code from core/ and stream/.

Why threads, not processes: the heavy parts (numpy over whole arrays, orjson over chunks) are C calls,
numpy's release the GIL, and a thread shares the request's arrays without a copy through a pipe. What
keeps the loop responsive is that no single C call holding the GIL runs long: callers cut their work
in chunks (a few ms each), so the loop thread gets the GIL back within one switch interval
(sys.getswitchinterval(), 5 ms) after a chunk. A pool is bounded twice: `workers` threads run, `queue`
more jobs wait; one more is refused at once with Busy (503 `busy`, Retry-After), so a flood of heavy
requests costs its senders a retry, not every stream a stall.
"""

from __future__ import annotations

import asyncio
import concurrent.futures
import contextlib
from collections.abc import Callable
from typing import TypeVar

from ..core.errors import AsymfaceError

T = TypeVar("T")

__all__ = ["Busy", "Offload"]


class Busy(AsymfaceError):
    """Every thread of a pool is busy and its queue is full: try again shortly (503 with Retry-After)."""

    code = "busy"

    def __init__(self, what: str, limit: int) -> None:
        self.limit = limit
        super().__init__(f"{what}: {limit} jobs are running or waiting already; retry in a moment")


class Offload:
    """A thread pool of `workers` threads with room for `queue` waiting jobs; `run` awaits one job.

    A job counts until its thread finishes it, even when the awaiting request has gone (a thread cannot
    be stopped midway), so the bound holds for the threads' real work.
    """

    def __init__(self, name: str, workers: int, queue: int) -> None:
        self.name = name
        self.capacity = workers + queue
        self._pool = concurrent.futures.ThreadPoolExecutor(max_workers=workers, thread_name_prefix=f"asymface-{name}")
        self._held = 0

    @property
    def held(self) -> int:
        """Jobs running or waiting now."""
        return self._held

    def submit(self, fn: Callable[..., T], *args: object) -> asyncio.Future[T]:
        """Start `fn(*args)` in a thread now; Busy if the pool is full. The future resolves on this loop.

        The thread hands its outcome to the loop with ONE call_soon_threadsafe (a wake-up of the loop), which both
        counts the job off and resolves the future: asyncio.wrap_future and a done callback cost two, each a
        write to the loop's wake-up pipe from a thread holding the GIL the loop then waits for."""
        if self._held >= self.capacity:
            raise Busy(self.name, self.capacity)
        loop = asyncio.get_running_loop()
        future: asyncio.Future[T] = loop.create_future()
        settle = self._settle

        def work() -> None:
            try:
                result = fn(*args)
            except BaseException as exc:  # (the awaiting request raises it, as it would have itself)
                outcome: tuple[T | None, BaseException | None] = (None, exc)
            else:
                outcome = (result, None)
            with contextlib.suppress(RuntimeError):  # the loop closed meanwhile: nobody waits any more
                loop.call_soon_threadsafe(settle, future, *outcome)

        self._held += 1
        try:
            self._pool.submit(work)
        except BaseException:  # (a pool shut down: nothing runs, nothing is held)
            self._held -= 1
            raise
        return future

    async def run(self, fn: Callable[..., T], *args: object) -> T:
        """`fn(*args)` in a thread; Busy when `workers` run and `queue` wait already."""
        return await self.submit(fn, *args)

    def _settle(self, future: asyncio.Future[T], result: T | None, exc: BaseException | None) -> None:
        """On the loop, as a job ends: count it off, and resolve its future (unless its request has gone)."""
        self._held -= 1
        if future.cancelled():
            return
        if exc is not None:
            future.set_exception(exc)
        else:
            future.set_result(result)  # type: ignore[arg-type]
