"""End to end, one real uvicorn: a client that stops reading, sockets that never speak and a reading client's
burst each cost only their own session (the outcomes, never timings: those are bench/soak.py's)."""

from __future__ import annotations

import asyncio
import json
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import httpx
import pytest
import websockets
from websockets.asyncio.client import ClientConnection, connect

from asymface.api import create_app, stream
from asymface.settings import Settings
from asymface.stream.frames import decode_binary

from ..support import Service, serve_in_thread

pytestmark = pytest.mark.timeout(120)

KEY = "readkey-123"


@pytest.fixture
def service(tmp_path: Path, request: pytest.FixtureRequest) -> Iterator[Service]:
    variables: dict[str, str] = getattr(request, "param", {})
    with Service(tmp_path, cli=False, port=None, **variables) as s:  # named: no variable is taken for them
        yield s
        assert s.log is not None
        log = s.log.read_text(errors="replace")
    assert "Traceback" not in log and "stream session failed" not in log, log[-3000:]


def readyz(service: Service) -> dict[str, Any]:
    doc: dict[str, Any] = httpx.get(service.url + "/readyz", timeout=5).json()
    return doc


async def _recv(ws: ClientConnection, timeout: float = 10.0) -> Any:
    return json.loads(await asyncio.wait_for(ws.recv(), timeout))


@pytest.mark.parametrize(
    "service", [{"ws_send_timeout_s": "2", "ws_idle_timeout_s": "600"}], indirect=True, ids=["send-timeout-2s"]
)
def test_clients_that_stop_reading_are_closed_after_the_send_timeout_and_counted(service: Service) -> None:
    async def main() -> None:
        stuck = []
        for _ in range(3):
            ws = await connect(service.ws_url, max_queue=1, max_size=None)
            await ws.send(json.dumps({"type": "hello", "encoding": "json"}))
            await ws.send(json.dumps({"type": "subscribe", "avatars": [f"x{i}" for i in range(20_000)]}))
            ws.transport.pause_reading()  # and never read again
            stuck.append(ws)
        async with connect(service.ws_url) as reader:  # a reading client beside them keeps its stream
            await reader.send(json.dumps({"type": "hello", "fps": 30, "push": False}))
            await reader.send(json.dumps({"type": "subscribe", "avatars": ["probe"]}))
            deadline = time.monotonic() + 30
            while readyz(service)["stream"]["stalled"] < 3:
                assert time.monotonic() < deadline, readyz(service)
                for _ in range(10):
                    assert (await _recv(reader))["type"] in ("ready", "subscribed", "frame")
            assert readyz(service)["stream"]["connections"] == 1
            assert (await _recv(reader))["type"] == "frame"
        for ws in stuck:
            ws.transport.abort()
            await ws.close()

    asyncio.run(main())


def test_a_reading_clients_burst_of_150_pings_gets_150_pongs_and_stays_open(service: Service) -> None:
    async def main() -> None:
        async with connect(service.ws_url) as ws:
            await ws.send(json.dumps({"type": "hello"}))
            assert (await _recv(ws))["type"] == "ready"
            for _ in range(150):
                await ws.send('{"type": "ping"}')
            kinds = [(await _recv(ws))["type"] for _ in range(150)]
            assert kinds == ["pong"] * 150
            await ws.send('{"type": "ping"}')
            assert (await _recv(ws))["type"] == "pong"

    asyncio.run(main())


@pytest.mark.parametrize(
    "service",
    [{"api_keys": f"read:{KEY}", "ws_max_connections": "20", "ws_hello_timeout_s": "1"}],
    indirect=True,
    ids=["keys-20-connections"],
)
def test_silent_sockets_filling_the_limit_are_closed_at_the_hello_deadline_and_a_keyed_client_gets_in(
    service: Service,
) -> None:
    async def main() -> None:
        silent = [await connect(service.ws_url) for _ in range(20)]
        deadline = time.monotonic() + 15
        ready = None
        refused: int | None = None
        while ready is None:
            assert time.monotonic() < deadline, "no keyed client got in"
            try:
                async with connect(service.ws_url) as ws:
                    await ws.send(json.dumps({"type": "hello", "key": KEY}))
                    ready = await _recv(ws, 5)
            except websockets.ConnectionClosed as exc:
                refused = exc.rcvd.code if exc.rcvd else None
                if ready is None:
                    assert refused == 1013  # the limit is still full: try again
                    await asyncio.sleep(0.2)
        assert ready["type"] == "ready"
        closes = []
        for ws in silent:
            with pytest.raises(websockets.ConnectionClosed) as info:
                await asyncio.wait_for(ws.recv(), 10)
            closes.append(info.value.rcvd.code if info.value.rcvd else None)
            await ws.close()
        assert closes == [1008] * 20
        assert readyz(service)["stream"]["no_hello"] == 20

    asyncio.run(main())


def test_the_driver_reaches_uvicorns_websocket_protocol_for_writability_and_abort(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """Without it the driver falls back to a timeout around each send and builds frames for stuck clients."""
    seen: list[object] = []
    original = stream._Wire.__init__

    def spy(self: stream._Wire, websocket: Any) -> None:
        original(self, websocket)
        seen.append(self.protocol)

    monkeypatch.setattr(stream._Wire, "__init__", spy)
    with serve_in_thread(create_app(Settings())) as port:

        async def main() -> None:
            async with connect(f"ws://127.0.0.1:{port}/v1/stream") as ws:
                await ws.send(json.dumps({"type": "hello"}))
                assert (await _recv(ws))["type"] == "ready"

        asyncio.run(main())
    assert len(seen) == 1 and seen[0] is not None and hasattr(seen[0], "writable"), seen


def test_a_keepalive_timeout_mid_stream_is_an_ordinary_close_not_an_error(tmp_path: Path) -> None:
    service = Service(tmp_path)
    service.argv += ["--ws-ping-interval", "0.3", "--ws-ping-timeout", "0.3"]
    with service:

        async def main() -> None:
            ws = await connect(service.ws_url, ping_interval=None, max_size=None)
            await ws.send(json.dumps({"type": "hello", "encoding": "json", "fps": 60}))
            await ws.send(json.dumps({"type": "subscribe", "avatars": ["k"]}))
            # No pong, while the socket's buffers still take the small frames: uvicorn's keepalive gives up and
            # closes while the stream is sending.
            ws.transport.pause_reading()
            deadline = time.monotonic() + 20
            while readyz(service)["stream"]["connections"]:
                assert time.monotonic() < deadline, "the keepalive never closed the stream"
                await asyncio.sleep(0.1)
            ws.transport.abort()
            await ws.close()

        asyncio.run(main())
        log = service.output()
    assert "Traceback" not in log and "stream session failed" not in log and "ERROR" not in log, log


def test_clients_closing_while_frames_flow_are_ordinary_closes(service: Service) -> None:
    async def main() -> None:
        for i in range(30):
            ws = await connect(service.ws_url, max_size=None)
            await ws.send(json.dumps({"type": "hello", "encoding": "binary", "fps": 120}))
            await ws.send(json.dumps({"type": "subscribe", "avatars": [f"c{j}" for j in range(500)]}))
            for _ in range(i % 4):
                await _recv_any(ws)
            await ws.close()
        deadline = time.monotonic() + 20
        while readyz(service)["stream"]["connections"]:
            assert time.monotonic() < deadline
            await asyncio.sleep(0.1)

    asyncio.run(main())  # the fixture asserts the server logged no traceback and no failed session


async def _recv_any(ws: ClientConnection) -> object:
    return await asyncio.wait_for(ws.recv(), 10)


@pytest.mark.parametrize("encoding", ["json", "binary"])
def test_frames_larger_than_a_fragment_arrive_whole(service: Service, encoding: str) -> None:
    """They go out as WebSocket fragments of one message (stream.FRAGMENT_BYTES): a client sees one frame."""
    ids = [f"big{i}" for i in range(6000)]  # JSON ~2 MB, binary 600 KB: both over a fragment
    httpx.put(service.url + "/v1/avatars/big7", json={"left": {"keyword": "happy"}, "transition_s": 0}, timeout=5)

    async def main() -> None:
        async with connect(service.ws_url, max_size=None) as ws:
            await ws.send(json.dumps({"type": "hello", "encoding": encoding, "fps": 10}))
            await ws.send(json.dumps({"type": "subscribe", "avatars": ids}))
            got: list[Any] = []
            while len(got) < 2:
                message = await asyncio.wait_for(ws.recv(), 10)
                if isinstance(message, bytes):
                    got.append(decode_binary(message))
                elif json.loads(message)["type"] == "frame":
                    got.append(json.loads(message))
        want = httpx.get(service.url + "/v1/avatars/big7", timeout=5).json()
        for frame in got:
            if encoding == "json":
                assert list(frame["avatars"]) == ids
                assert frame["avatars"]["big7"]["left"] == want["left"]["fpa"]
            else:
                assert frame.index.tolist() == list(range(6000))
                assert frame.fpa[7, 0].tolist() == pytest.approx(want["left"]["fpa"], abs=1e-6)

    asyncio.run(main())
