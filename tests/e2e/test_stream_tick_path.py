"""End to end, one real uvicorn (websockets-sansio): the Ticker serves resting subscribers' ticks itself, writing
their frames through uvicorn's protocol without waking each session's sending loop, and the frames it writes are
the stream's frames (every seq in order, the faces GET gives, binary and JSON alike)."""

from __future__ import annotations

import asyncio
import json
from collections.abc import Callable
from typing import Any

import httpx
import numpy as np
import pytest
from websockets.asyncio.client import ClientConnection, connect

from asymface.api import create_app, stream
from asymface.settings import Settings
from asymface.stream.frames import decode_binary, encode_binary

from ..support import serve_in_thread

pytestmark = pytest.mark.timeout(120)

FRAMES = 60  # per client: one second at 60 Hz
BINARY_CLIENTS = 4


async def _frames(ws: ClientConnection, encoding: str) -> list[str | bytes]:
    await ws.send(json.dumps({"type": "hello", "fps": 60, "encoding": encoding}))
    await ws.send(json.dumps({"type": "subscribe", "avatars": ["a"]}))
    got: list[str | bytes] = []
    while len(got) < FRAMES:
        message = await asyncio.wait_for(ws.recv(), 10)
        if isinstance(message, bytes) or json.loads(message)["type"] == "frame":
            got.append(message)
    return got


def test_the_ticker_writes_resting_frames_without_waking_each_sessions_loop(monkeypatch: pytest.MonkeyPatch) -> None:
    rings = [0]
    ring = stream.Alarm.ring

    def counted(self: stream.Alarm) -> None:
        rings[0] += 1
        ring(self)

    monkeypatch.setattr(stream.Alarm, "ring", counted)
    with serve_in_thread(create_app(Settings())) as port:
        base = f"http://127.0.0.1:{port}"
        httpx.put(f"{base}/v1/avatars/a", json={"left": {"keyword": "happy"}, "transition_s": 0}, timeout=10)
        face = httpx.get(f"{base}/v1/avatars/a", timeout=10).json()

        async def main() -> list[list[str | bytes]]:
            sockets = [await connect(f"ws://127.0.0.1:{port}/v1/stream") for _ in range(BINARY_CLIENTS + 1)]
            try:
                encodings = ["binary"] * BINARY_CLIENTS + ["json"]
                return await asyncio.gather(*(_frames(ws, e) for ws, e in zip(sockets, encodings, strict=True)))
            finally:
                for ws in sockets:
                    await ws.close()

        rings[0] = 0
        streams = asyncio.run(main())
    expected = np.array([face["left"]["fpa"], face["right"]["fpa"]])
    for frames in streams[:BINARY_CLIENTS]:
        decoded = [decode_binary(m) for m in frames if isinstance(m, bytes)]
        assert [f.seq for f in decoded] == list(range(FRAMES))  # every frame sent arrived, in order
        for f, m in zip(decoded, frames, strict=True):
            # The bytes are the stream's frame as the session encodes it (framing and all: the client parsed it).
            assert m == encode_binary(f.seq, f.t, f.index, f.fpa, flags=f.flags, skipped=f.skipped)
            np.testing.assert_allclose(f.fpa[0], expected, atol=1e-6)
    docs = [json.loads(m) for m in streams[BINARY_CLIENTS]]
    assert [d["seq"] for d in docs] == list(range(FRAMES))
    assert all([d["avatars"]["a"]["left"], d["avatars"]["a"]["right"]] == expected.tolist() for d in docs)
    # Each session's loop wakes for its client's messages and a few ticks (its first frame, a late loop's
    # catch-up handed over), not for each of its frames: with one wake-up a frame this would be 300 or more.
    frames_sent = FRAMES * (BINARY_CLIENTS + 1)
    assert rings[0] < frames_sent // 3, (rings[0], frames_sent)


def test_a_write_pushes_its_frame_from_the_write_before_its_answer(monkeypatch: pytest.MonkeyPatch) -> None:
    """A session resting in the Ticker gets a write's push frame from the write itself (Streams.touched runs its
    tick()): written before the PUT's answer goes out, no alarm rung, the frame showing the face written."""
    events: list[str] = []
    ring, touched = stream.Alarm.ring, stream.Streams.touched

    def rung(self: stream.Alarm) -> None:
        events.append("ring")
        ring(self)

    inside = [False]  # in a write's Streams.touched (not the Ticker's own tick)

    def watched(self: stream.Streams, ids: object, *rest: object) -> None:
        for alarm in self._alarms.values():
            tick = alarm.tick
            if tick is not None and not hasattr(tick, "counted"):

                def inline(tick: Callable[[], float | None] = tick) -> float | None:
                    if inside[0]:
                        events.append("tick")
                    return tick()

                inline.counted = True  # type: ignore[attr-defined]
                alarm.tick = inline
        inside[0] = True
        try:
            touched(self, ids, *rest)  # type: ignore[arg-type]
        finally:
            inside[0] = False

    monkeypatch.setattr(stream.Alarm, "ring", rung)
    monkeypatch.setattr(stream.Streams, "touched", watched)
    app = create_app(Settings())

    async def answers(scope: Any, receive: Any, send: Any) -> None:
        if scope["type"] != "http":  # (a WebSocket's send must stay uvicorn's own: api.stream.RawSend)
            return await app(scope, receive, send)

        async def sending(message: Any) -> None:
            if message["type"] == "http.response.start" and scope["method"] == "PUT":
                events.append("answer")
            await send(message)

        await app(scope, receive, sending)

    words = ["happy", "sad"] * 5
    clients = stream.INLINE_PUSHES + 2  # the first INLINE_PUSHES sessions a write asks get it inline, the rest wake
    assert stream.INLINE_PUSHES > 0

    async def watching(ws: ClientConnection) -> None:
        await ws.send(json.dumps({"type": "hello", "fps": 60, "encoding": "binary", "changes_only": True}))
        await ws.send(json.dumps({"type": "subscribe", "avatars": ["p"]}))

    async def shown(ws: ClientConnection, word: str) -> float:
        while True:
            message = await asyncio.wait_for(ws.recv(), 10)
            if isinstance(message, bytes):
                lip = float(decode_binary(message).fpa[0, 0, 6])  # left FPA7, the lip corners
                if (lip > 0) == (word == "happy") and abs(lip) > 1e-3:
                    return lip

    with serve_in_thread(answers) as port:

        async def main() -> list[list[float]]:
            lips = []
            sockets = [await connect(f"ws://127.0.0.1:{port}/v1/stream") for _ in range(clients)]
            try:
                async with httpx.AsyncClient(base_url=f"http://127.0.0.1:{port}", timeout=10) as http:
                    await asyncio.gather(*map(watching, sockets))
                    for word in words:
                        await asyncio.sleep(0.1)  # every session rests in the Ticker again
                        events.append("put")
                        r = await http.put("/v1/avatars/p", json={"left": {"keyword": word}, "transition_s": 0})
                        assert r.status_code == 200
                        lips.append(await asyncio.gather(*(shown(ws, word) for ws in sockets)))
            finally:
                for ws in sockets:
                    await ws.close()
            return lips

        lips = asyncio.run(main())
    assert len(lips) == len(words) and all(len(set(each)) == 1 for each in lips)  # one face for every session
    writes = [w.split() for w in " ".join(events).split("put")[1:]]
    # Each write, before its answer: INLINE_PUSHES ticks and the others' rings (after it, the woken ones' own steps).
    served = sorted(["ring"] * (clients - stream.INLINE_PUSHES) + ["tick"] * stream.INLINE_PUSHES)
    assert all(w.index("answer") == clients and sorted(w[:clients]) == served for w in writes), writes
