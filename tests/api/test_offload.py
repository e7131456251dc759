"""api/offload.Offload: a job's outcome reaches its awaiting request, and its slot is held until its thread ends."""

from __future__ import annotations

import asyncio
import threading

import pytest

from asymface.api.offload import Busy, Offload


def test_results_errors_and_slots() -> None:
    async def main() -> None:
        pool = Offload("t", 1, 1)
        assert await pool.run(sum, [1, 2, 3]) == 6 and pool.held == 0
        with pytest.raises(ZeroDivisionError):
            await pool.run(divmod, 1, 0)
        assert pool.held == 0
        gate = threading.Event()
        first = pool.submit(gate.wait, 10)
        second = pool.submit(lambda: "queued")
        with pytest.raises(Busy):
            pool.submit(lambda: None)
        first.cancel()  # its request has gone: the thread still runs the job, which still holds its slot
        await asyncio.sleep(0.05)
        assert pool.held == 2
        gate.set()
        assert await asyncio.wait_for(second, 10) == "queued"
        assert pool.held == 0 and first.cancelled()

    asyncio.run(asyncio.wait_for(main(), 20))
