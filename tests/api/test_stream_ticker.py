"""api/stream.py's Ticker and the frames its tick path writes: the Ticker runs an alarm's tick() instead of waking
its loop, files the alarm for the tick tick() returns, passes over stale entries, wakes the loop when tick() declines
(returns None); the frame heads the driver writes itself
are the bytes websockets' own serializer writes for a server."""

from __future__ import annotations

import asyncio
from collections.abc import Callable

import pytest
from websockets.frames import Frame, Opcode

from asymface.api.stream import Alarm, Ticker, frame_head


@pytest.mark.parametrize("size", [0, 1, 124, 125, 126, 127, 65535, 65536, 300_000], ids=lambda n: f"{n}B")
@pytest.mark.parametrize("opcode", [Opcode.TEXT, Opcode.BINARY], ids=["text", "binary"])
def testframe_heads_are_websockets_own_server_framing(opcode: Opcode, size: int) -> None:
    data = bytes(range(256)) * (size // 256) + bytes(size % 256)
    expected = Frame(opcode, data).serialize(mask=False, extensions=[])
    assert frame_head(int(opcode), size) + data == expected


#: The Ticker's clock in these tests, and a tick after every test's end on it (a served alarm filed for it waits).
def _clock() -> float:
    return 0.0


LATER = 3600.0


async def _fire_once(ticker: Ticker, alarms: list[Alarm], deadline: float = 1.0) -> None:
    for alarm in alarms:
        ticker.wake(deadline, 0.0, alarm)
    await asyncio.sleep(0.05)  # the one call_later(0) the group made has run


def test_a_tick_that_is_served_does_not_wake_the_loop_and_one_that_declines_does() -> None:
    async def main() -> None:
        loop = asyncio.get_running_loop()
        served, declined = Alarm(), Alarm()
        served.future, declined.future = loop.create_future(), loop.create_future()
        calls: list[str] = []

        def serve() -> float:
            calls.append("served")
            return LATER

        def decline() -> None:
            calls.append("declined")

        served.tick, declined.tick = serve, decline
        await _fire_once(Ticker(_clock), [served, declined])
        assert calls == ["served", "declined"]
        assert not served.future.done() and served.tick is serve  # still parked, still served by the Ticker
        assert served.due == LATER  # filed for the tick its tick() named
        assert declined.future.done() and declined.tick is None  # woken: its loop does its own work now

    asyncio.run(main())


def test_an_alarm_filed_again_or_rung_early_is_passed_over_by_its_stale_entry() -> None:
    async def main() -> None:
        loop = asyncio.get_running_loop()
        ticker = Ticker(_clock)
        calls: list[float] = []
        again, rung = Alarm(), Alarm()
        for alarm in (again, rung):
            alarm.future = loop.create_future()

        def serve() -> float:
            calls.append(1.0)
            return LATER

        again.tick = serve
        ticker.wake(1.0, 0.0, again)
        ticker.wake(2.0, 0.3, again)  # filed again for a later tick before the first fired: only that one counts
        ticker.wake(1.0, 0.0, rung)
        rung.ring()  # a message came: its loop woke and waits otherwise now
        rung.due = None
        rung.future = waiting = loop.create_future()
        await asyncio.sleep(0.05)
        assert calls == [] and not waiting.done()
        assert again.future is not None and not again.future.done()
        assert again.due == 2.0

    asyncio.run(main())


def test_the_same_alarm_twice_in_one_group_is_served_once() -> None:
    async def main() -> None:
        loop = asyncio.get_running_loop()
        alarm = Alarm()
        alarm.future = loop.create_future()
        calls: list[int] = []

        def serve() -> float:
            calls.append(1)
            return LATER

        alarm.tick = serve
        await _fire_once(Ticker(_clock), [alarm, alarm])
        assert calls == [1] and alarm.due == LATER

    asyncio.run(main())


def test_alarms_served_for_the_same_next_tick_are_served_again_on_it_in_order() -> None:
    async def main() -> None:
        loop = asyncio.get_running_loop()
        ticker = Ticker(_clock)
        calls: list[tuple[str, int]] = []
        alarms = {name: Alarm() for name in ("a", "b")}

        def serving(name: str) -> Callable[[], float | None]:
            def serve() -> float | None:
                calls.append((name, len(calls)))
                return 0.02 if len(calls) <= 2 else None  # the next tick once, then the loops' own work

            return serve

        for name, alarm in alarms.items():
            alarm.future = loop.create_future()
            alarm.tick = serving(name)
        await _fire_once(ticker, list(alarms.values()), deadline=0.01)
        await asyncio.sleep(0.1)  # the one timer the first tick started for 0.02
        assert calls == [("a", 0), ("b", 1), ("a", 2), ("b", 3)]
        assert all(alarm.future is not None and alarm.future.done() for alarm in alarms.values())  # declined: woken

    asyncio.run(main())
