"""Streaming benchmark: WebSocket fan-out against bare FastAPI and websockets.broadcast(), a crowd, PUT latency.

Only measures; never used by the tests. Servers run as uvicorn subprocesses on 127.0.0.1 and are always
stopped; the load client is this process, on uvloop when it is importable (it shares the machine's cores, as
any local run does), and it counts bytes instead of parsing frames so that it takes as little of the machine
from the server as it can.

    PYTHONPATH=service .venv/bin/python bench/stream.py            # everything, about six minutes
    PYTHONPATH=service .venv/bin/python bench/stream.py --quick    # about two minutes
    PYTHONPATH=service .venv/bin/python bench/stream.py --only fanout --quick
    PYTHONPATH=service .venv/bin/python bench/stream.py --only cpu  # CPU per frame at 250 and 1,000 clients

Scenarios:
- fanout: N connections each receiving one avatar's 124-byte binary frame at 60 Hz, from a bare FastAPI app
  sending a precomputed frame (the baseline) and from asymface. The figures: the ratio of the largest
  sustained N (goal >= 0.8), and server CPU per frame sent, asymface / baseline at the same N (CPU_AT).
- cpu: server CPU per frame at fixed N (--clients, default 250 and 1,000), N connections each receiving one
  avatar's 124-byte binary frame at 60 Hz from three servers: websockets' own asyncio server handing the frame to
  websockets.asyncio.server.broadcast() from one 60 Hz timer (the library's limit: one Frame serialized and written
  per connection), the bare FastAPI loop of fanout, and asymface. Figure: server process CPU time (all threads)
  over the frames the clients received (bytes / 126), the same client and messages for all; --rounds rounds
  (3), each running every server once per N, in an order rotated every round so that the machine's drift hits
  all alike; medians over rounds, and the ratios' medians over each round's ratio (goal: asymface <= 1.5x
  broadcast). `delivered` says how many of the n * 60 frames a second arrived: where the client cannot keep up
  (1,000 connections on a loaded machine) broadcast() buffers what the client has not read (it has no
  backpressure) while asymface skips ticks, so compare at N where both deliver most. --other DIR adds the
  asymface of another checkout's service/ directory, to compare two versions in one run.
- crowd: one connection subscribed to 20,000 avatars at 60 Hz (loaded through Redis), all moving (long
  transitions), all playing looping flows, and all at rest; missed ticks (goal < 1%) and server CPU in cores
  (all threads: above 1.00 the server used more than one core).
- latency: PUT -> the first frame showing it, p50/p99 over n samples (3 alternating rounds of 90 with --quick,
  of 200 without), on one instance (memory hub) and across two instances through Redis (goal: one tick + 5 ms at
  p99, 21.7 ms); ratios to the bare push baseline: the medians of each round's ratio.

How fanout judges N (the same for both servers):
- Search: N goes up by STRIDE from STRIDE to the first N not sustained, then bisects between the last sustained
  and the first failed N until they are RESOLUTION apart; both ends are printed, and the ratio's bracket.
  Connections stay open from one step to the next (a step opens or closes only the difference).
- A step is WINDOWS back-to-back windows; it is sustained when most of them are (one disturbed window does not
  decide). A window is sustained when on time >= SUSTAINED and server CPU <= SATURATED cores.
- Windows: each window is cut by two GET /readyz answers on one keep-alive connection of the client's own event
  loop. When an answer ends, in that same callback, the client reads the time, the server's CPU time and every
  connection's byte count, and the answer carries the server's frame counters: all four describe the same
  instant up to the answer's way back, and that delay is about the same at both ends of a window. Every share is of
  n * FPS * elapsed ticks and capped at 100%. The baseline keeps the same totals (frames, late) and serves them
  on the same path, so both are measured identically.
- Three shares are printed; "on time" is judged:
  - served: frames sent + ticks dropped. asymface never queues frames: a wake-up more than a tick late sends
    the latest frame and counts the ticks passed over as `skipped`, so frames + skipped is every tick elapsed
    whenever its loop comes round at all; served cannot fail for asymface, only the CPU cap could, while the
    baseline fails it when its throughput falls behind. Not a fair test.
  - delivered: frames the client received. The same count for both, but not the same rule: a late baseline
    wake-up sends its late frames in a burst, which delivered credits, while asymface's dropped ticks count
    against it, though the client of either sees one fresh face at that moment. Biased against asymface.
  - on time: frames sent less than a tick after their tick. Every frame asymface sends is (a tick it reaches
    late is dropped instead), the baseline counts the frames it sends a tick or more late (`late`), so on time is
    delivered without the baseline's late frames, served without asymface's dropped ticks: a late wake-up costs
    both servers the same. It is the one rule both servers can fail for the same reason, so it is the one judged.
  `--judge served` or `--judge delivered` judges another share instead, for comparison.
  SUSTAINED is 90%, not 95%: on a shared 2-core VM even the baseline, at half a core, sends 4-10% of its frames
  a tick late (the client shares the cores; `steal` is the CPU the hypervisor took, machine-wide).
- CPU per frame: server CPU seconds over all of a step's windows / frames sent in them. It hardly moves when
  other processes take CPU time (they lower throughput, not CPU per frame), so it is the steadier figure.
"""

from __future__ import annotations

import argparse
import asyncio
import base64
import contextlib
import importlib.util
import itertools
import json
import logging
import math
import os
import shutil
import socket
import statistics
import struct
import subprocess
import sys
import tempfile
import time
import uuid
from collections.abc import Generator, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from fastapi import FastAPI, WebSocket
from starlette.websockets import WebSocketDisconnect

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))  # tests.support: the one free port, shared with the tests and bench/run.py

from tests.support import HOST as HOST  # noqa: E402  (re-exported: soak.py takes it from here)
from tests.support import free_port as free_port  # noqa: E402

UVICORN = ("--loop", "uvloop", "--http", "httptools", "--no-access-log", "--log-level", "warning")
FPS = 60
FRAME_BYTES = 124  # one avatar: 24-byte header + 100-byte record
WIRE_BYTES = FRAME_BYTES + 2  # plus the 2-byte WebSocket header of a server frame under 126 bytes
#: A window is sustained when at least this share of its n * FPS ticks got a frame on time (sent less than a tick
#: after the tick) while the server used at most SATURATED cores; a step (one N) is sustained when most of its
#: WINDOWS windows are. The module docstring says why on time, rather than served or delivered, and why 90%.
SUSTAINED = 0.90
SATURATED = 0.95
WINDOWS = 3  # back-to-back windows per step, judged 2 of 3
SETTLE_S = 0.5  # after opening or closing connections, before the first window
PROBE_TIMEOUT_S = 5.0  # a stats answer slower than this fails the step
STRIDE = 250  # the search steps N up by this much to the first failure, then bisects ...
RESOLUTION = 64  # ... until the last sustained and the first failed N are at most this far apart
CPU_AT = (250, 500)  # N at which server CPU per frame is compared (both servers sustain them comfortably)


# --- the baseline: a bare FastAPI fan-out of a precomputed frame (nothing of asymface) ----------------


def baseline_factory() -> Any:
    """`uvicorn --factory stream:baseline_factory --app-dir bench`: FastAPI as a new project writes it."""
    frame = broadcast_frame()
    app = FastAPI()
    # The benchmark's only addition: totals in the shape of asymface's /readyz `stream`, where `late` counts the
    # frames sent a tick or more after their tick (asymface drops such a tick and counts it in `skipped`).
    stream = {"frames": 0, "late": 0, "skipped": 0}

    @app.get("/readyz")
    async def readyz() -> dict[str, Any]:
        return {"stream": stream}

    @app.websocket("/v1/stream")
    async def fanout(websocket: WebSocket) -> None:
        await websocket.accept()
        loop = asyncio.get_running_loop()
        start, k = loop.time(), 0
        with contextlib.suppress(WebSocketDisconnect, OSError):
            while True:
                k += 1
                due = start + k / FPS
                delay = due - loop.time()
                if delay > 0:
                    await asyncio.sleep(delay)
                if loop.time() - due >= 1 / FPS:
                    stream["late"] += 1
                stream["frames"] += 1
                await websocket.send_bytes(frame)

    return app


def broadcast_frame() -> bytes:
    """The 124-byte frame both baselines send: one avatar's binary frame as asymface encodes it."""
    frame = struct.pack("<2sBBIdIHH", b"AF", 1, 0, 0, 0.0, 1, 24, 0) + struct.pack("<I24f", 0, *([0.25] * 24))
    assert len(frame) == FRAME_BYTES
    return frame


async def broadcast_serve(port: int) -> None:
    """The library's limit: the websockets asyncio server, every connection in one set, and one 60 Hz timer that
    hands the same frame to websockets.asyncio.server.broadcast() (one Frame serialized and written per connection,
    the least the library does per message). Ticks on the grid start + k / FPS; a tick reached late is dropped,
    as asymface drops it. Client messages (the hello and subscribe the load client sends every server) are read
    and ignored. `python bench/stream.py --serve-broadcast PORT`: a process of its own, on uvloop when importable."""
    from websockets.asyncio.server import ServerConnection, broadcast, serve

    # broadcast() logs a warning for every connection it could not write to (those the client just aborted):
    # kept out of the measurement, and out of a stderr pipe that would fill.
    logging.getLogger("websockets").setLevel(logging.ERROR)
    frame = broadcast_frame()
    clients: set[ServerConnection] = set()

    async def handler(connection: ServerConnection) -> None:
        clients.add(connection)
        try:
            async for _ in connection:
                pass
        finally:
            clients.discard(connection)

    async with serve(handler, HOST, port, compression=None, max_queue=None, backlog=2048):  # uvicorn's backlog
        loop = asyncio.get_running_loop()
        start, k = loop.time(), 0
        while True:
            k += 1
            delay = start + k / FPS - loop.time()
            if delay <= 0:
                k = math.floor((loop.time() - start) * FPS)  # late: the ticks passed over are dropped
            # Always through the loop, late or not, so that handshakes and reads go on between two ticks.
            await asyncio.sleep(max(delay, 0))
            broadcast(clients, frame)


def stop(proc: subprocess.Popen[Any]) -> None:
    """Terminate a server this benchmark started, and kill it if it has not exited 10 s later."""
    proc.terminate()
    try:
        proc.wait(timeout=10)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.wait(timeout=10)


@contextlib.contextmanager
def broadcast_server() -> Iterator[Server]:
    """The websockets broadcast() baseline as a subprocess (see broadcast_serve), always stopped."""
    port = free_port()
    argv = [sys.executable, str(Path(__file__).resolve()), "--serve-broadcast", str(port)]
    proc = subprocess.Popen(argv, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        wait_port(port)
        yield Server(proc, port)
    finally:
        stop(proc)


def latency_baseline_factory() -> Any:
    """`uvicorn --factory stream:latency_baseline_factory --app-dir bench`: the floor of PUT -> frame.

    A bare FastAPI app that does the least a push service can: PUT /v1/avatars/{id} with a keyword stores its
    sign (happy +, anything else -) and wakes every stream connection, which sends one 124-byte frame whose left
    FPA7 has that sign at once. No model, no grid, no hub: what is left is uvicorn, FastAPI and this machine.
    """
    app = FastAPI()
    wakers: set[asyncio.Event] = set()
    lip = [0.0]

    @app.put("/v1/avatars/{avatar_id}")
    async def put_avatar(avatar_id: str, body: dict[str, Any]) -> dict[str, Any]:
        lip[0] = 0.5 if body.get("left", {}).get("keyword") == "happy" else -0.5
        for event in wakers:
            event.set()
        return {"id": avatar_id, "t": time.time()}

    @app.get("/readyz")
    async def readyz() -> dict[str, Any]:
        return {"status": "ready"}

    @app.websocket("/v1/stream")
    async def stream(websocket: WebSocket) -> None:
        await websocket.accept()
        event = asyncio.Event()
        wakers.add(event)

        async def drain() -> None:  # the hello and subscribe: read and ignored
            while (await websocket.receive())["type"] != "websocket.disconnect":
                pass

        reader = asyncio.ensure_future(drain())
        try:
            with contextlib.suppress(WebSocketDisconnect, OSError, RuntimeError):
                while not reader.done():
                    await event.wait()
                    event.clear()
                    record = [0.0] * 24
                    record[6] = lip[0]
                    header = struct.pack("<2sBBIdIHH", b"AF", 1, 0, 0, time.time(), 1, 24, 0)
                    await websocket.send_bytes(header + struct.pack("<I24f", 0, *record))
        finally:
            wakers.discard(event)
            reader.cancel()

    return app


# --- the machine's floor: a bare 60 Hz loop beside the scenario ----------------------------------------

FLOOR_SCRIPT = """
import asyncio, sys, time
try:
    import uvloop
except ImportError:
    uvloop = None
async def main(window, fps):
    loop = asyncio.get_running_loop()
    start = time.monotonic()
    k = missed = 0
    late = []
    while time.monotonic() - start < window:
        k += 1
        delay = start + k / fps - time.monotonic()
        if delay > 0:
            await asyncio.sleep(delay)
        lag = time.monotonic() - (start + k / fps)
        late.append(lag)
        if lag >= 1 / fps:
            skip = int(lag * fps)
            missed += skip
            k += skip
    late.sort()
    print(k, missed, late[int(0.99 * (len(late) - 1))], late[-1])
(uvloop.run if uvloop else asyncio.run)(main(float(sys.argv[1]), float(sys.argv[2])))
"""


@contextlib.contextmanager
def floor_probe(window: float) -> Iterator[dict[str, float]]:
    """A process ticking at FPS with no work, beside the scenario: the share of its ticks missed (a wake-up a tick
    or more late, as asymface counts them) and its wake-up lateness p99 and max. The VM's own stalls (this
    machine's 1 ms sleeps oversleep by 40-160 ms a few times a minute) hit every process; this is their share."""
    proc = subprocess.Popen(
        [sys.executable, "-c", FLOOR_SCRIPT, str(window), str(FPS)], stdout=subprocess.PIPE, stderr=subprocess.DEVNULL
    )
    out: dict[str, float] = {}
    try:
        yield out
    finally:
        try:
            stdout, _ = proc.communicate(timeout=window + 30)
            ticks, missed, p99, worst = stdout.split()
            out.update(missed=int(missed) / max(int(ticks), 1), p99_ms=float(p99) * 1e3, max_ms=float(worst) * 1e3)
        except (subprocess.TimeoutExpired, ValueError):
            proc.kill()
            proc.wait(timeout=10)


def floor_text(floor: dict[str, float]) -> str:
    if not floor:
        return "floor: no answer"
    return (
        f"floor: a bare {FPS} Hz loop beside it missed {floor['missed']:5.1%}, "
        f"late p99 {floor['p99_ms']:4.1f} ms, max {floor['max_ms']:5.1f} ms"
    )


# --- processes -----------------------------------------------------------------------------------------


@dataclass
class Server:
    proc: subprocess.Popen[bytes]
    port: int

    def cpu_seconds(self) -> float:
        fields = Path(f"/proc/{self.proc.pid}/stat").read_text().rsplit(")", 1)[1].split()
        return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def wait_port(port: int, timeout: float = 30.0) -> None:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        with contextlib.suppress(OSError), socket.create_connection((HOST, port), timeout=0.2):
            return
        time.sleep(0.05)
    raise SystemExit(f"nothing listens on {port} after {timeout:g} s")


@contextlib.contextmanager
def uvicorn(target: str, env: dict[str, str] | None = None, app_dir: str | None = None) -> Iterator[Server]:
    port = free_port()
    argv = [sys.executable, "-m", "uvicorn", "--factory", target, "--host", HOST, "--port", str(port), *UVICORN]
    argv += ["--ws-per-message-deflate", "false"] + (["--app-dir", app_dir] if app_dir else [])
    full_env = {**os.environ, "PYTHONPATH": str(ROOT / "service"), **(env or {})}
    proc = subprocess.Popen(argv, env=full_env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    try:
        wait_port(port)
        yield Server(proc, port)
    finally:
        stop(proc)


@contextlib.contextmanager
def redis_server() -> Iterator[int]:
    binary = shutil.which("redis-server")
    if binary is None:
        raise SystemExit("the crowd and cross-instance scenarios need redis-server (apt-get install redis-server)")
    port = free_port()
    with tempfile.TemporaryDirectory() as tmp:
        argv = [binary, "--port", str(port), "--bind", HOST, "--save", "", "--appendonly", "no", "--dir", tmp]
        proc = subprocess.Popen(argv, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        try:
            wait_port(port)
            yield port
        finally:
            stop(proc)


def ours(env: dict[str, str] | None = None) -> contextlib.AbstractContextManager[Server]:
    return uvicorn("asymface.api.app:factory", env={"ASYMFACE_WS_MAX_CONNECTIONS": "20000", **(env or {})})


# --- the load client: this process, on uvloop when it is importable -------------------------------------


def client_runner() -> asyncio.Runner:
    """An event loop for the load client: uvloop if importable (it spends less CPU per byte), else asyncio's."""
    try:
        import uvloop
    except ImportError:
        return asyncio.Runner()
    return asyncio.Runner(loop_factory=uvloop.new_event_loop)


def client_loop_name() -> str:
    return "uvloop" if importlib.util.find_spec("uvloop") else "asyncio"


# --- a cheap WebSocket client: handshake, two masked text messages, then it only counts bytes -----------


def _masked(text: str) -> bytes:
    payload = text.encode()
    mask = os.urandom(4)
    n = len(payload)
    if n < 126:
        head = bytes([0x81, 0x80 | n])
    elif n < 1 << 16:
        head = bytes([0x81, 0x80 | 126]) + struct.pack("!H", n)
    else:
        head = bytes([0x81, 0x80 | 127]) + struct.pack("!Q", n)
    whole = (mask * (n // 4 + 1))[:n]
    return head + mask + (int.from_bytes(payload, "little") ^ int.from_bytes(whole, "little")).to_bytes(n, "little")


class Counter(asyncio.Protocol):
    def __init__(self, messages: list[str], opened: asyncio.Future[None]) -> None:
        self.messages = messages
        self.opened = opened
        self.buffer = b""
        self.received = 0
        self.transport: asyncio.Transport | None = None

    def connection_made(self, transport: asyncio.BaseTransport) -> None:
        self.transport = transport  # type: ignore[assignment]
        key = base64.b64encode(os.urandom(16)).decode()
        request = (
            f"GET /v1/stream HTTP/1.1\r\nHost: {HOST}\r\nUpgrade: websocket\r\nConnection: Upgrade\r\n"
            f"Sec-WebSocket-Key: {key}\r\nSec-WebSocket-Version: 13\r\n\r\n"
        )
        transport.write(request.encode())  # type: ignore[attr-defined]

    def data_received(self, data: bytes) -> None:
        if self.opened.done():
            self.received += len(data)
            return
        self.buffer += data
        if b"\r\n\r\n" in self.buffer:
            head, rest = self.buffer.split(b"\r\n\r\n", 1)
            if not head.startswith(b"HTTP/1.1 101"):
                self.opened.set_exception(RuntimeError(head[:80].decode(errors="replace")))
                return
            self.received += len(rest)
            assert self.transport is not None
            for message in self.messages:
                self.transport.write(_masked(message))
            self.opened.set_result(None)

    def connection_lost(self, exc: Exception | None) -> None:
        if not self.opened.done():
            self.opened.set_exception(ConnectionError("closed during the handshake"))

    def abort(self) -> None:
        if self.transport is not None:
            self.transport.abort()


class Pool:
    """The open connections of one server; grown and shrunk between steps, so a step opens only the difference."""

    def __init__(self, port: int, messages: list[str]) -> None:
        self.port = port
        self.messages = messages
        self.counters: list[Counter] = []

    async def resize(self, n: int, timeout: float = 30.0) -> None:
        """Open or abort connections until n are open; raises (after `timeout` at most) when that fails."""
        for c in self.counters[n:]:
            c.abort()
        del self.counters[n:]
        loop = asyncio.get_running_loop()
        gate = asyncio.Semaphore(100)

        def made(opened: asyncio.Future[None]) -> Counter:
            counter = Counter(self.messages, opened)
            self.counters.append(counter)  # before the handshake ends, so that close() aborts it whatever happens
            return counter

        async def one() -> None:
            async with gate:
                opened: asyncio.Future[None] = loop.create_future()
                await loop.create_connection(lambda: made(opened), HOST, self.port)
                await opened

        try:
            async with asyncio.timeout(timeout), asyncio.TaskGroup() as group:  # one failure cancels the others
                for _ in range(n - len(self.counters)):
                    group.create_task(one())
        except ExceptionGroup as errors:
            raise errors.exceptions[0] from None

    def close(self) -> None:
        for c in self.counters:
            c.abort()
        self.counters.clear()


# --- the measurement window: one snapshot of client bytes, server CPU and server counters ---------------


def stolen_seconds() -> float:
    """CPU time the hypervisor gave to others (all cores, /proc/stat `steal`): a VM's noise, printed per step."""
    fields = Path("/proc/stat").read_text().split("\n", 1)[0].split()
    return int(fields[8]) / os.sysconf("SC_CLK_TCK") if len(fields) > 8 else 0.0


@dataclass
class Snapshot:
    t: float  # time.monotonic() when the stats response ended
    cpu: float  # the server's CPU seconds (all its threads), read at that moment
    steal: float  # stolen_seconds() at that moment
    received: list[int]  # bytes received by each connection, read at that moment
    frames: int  # /readyz stream.frames: frames sent
    skipped: int  # /readyz stream.skipped: ticks dropped (asymface; the baseline never drops one)
    late: int  # /readyz stream.late: frames sent a tick or more late (the baseline; asymface never sends one)


class Probe(asyncio.Protocol):
    """A keep-alive HTTP/1.1 connection for GET /readyz on the client's own event loop (no thread, no new
    connection per request). The time, the server's CPU and every connection's byte count are read in the very
    callback that completes the response, before anything else runs in this process: as close as a client can
    get to the moment the server read its counters (it sends them right after). Both servers are probed the
    same way, so both servers' windows are cut the same way."""

    def __init__(self, server: Server, pool: Pool) -> None:
        self.server = server
        self.pool = pool
        self.transport: asyncio.Transport | None = None
        self.buffer = b""
        self.pending: asyncio.Future[Snapshot] | None = None

    def connection_made(self, transport: asyncio.BaseTransport) -> None:
        self.transport = transport  # type: ignore[assignment]

    def snapshot(self) -> asyncio.Future[Snapshot]:
        assert self.transport is not None and (self.pending is None or self.pending.done())
        self.pending = asyncio.get_running_loop().create_future()
        self.buffer = b""
        self.transport.write(f"GET /readyz HTTP/1.1\r\nHost: {HOST}\r\n\r\n".encode())
        return self.pending

    def data_received(self, data: bytes) -> None:
        self.buffer += data
        end = self.buffer.find(b"\r\n\r\n")
        if end < 0 or self.pending is None or self.pending.done():
            return
        head = self.buffer[:end].decode("latin-1").lower().split("\r\n")
        length = next((int(h.split(":", 1)[1]) for h in head if h.startswith("content-length:")), 0)
        if len(self.buffer) < end + 4 + length:
            return
        t, cpu, steal = time.monotonic(), self.server.cpu_seconds(), stolen_seconds()
        received = [c.received for c in self.pool.counters]
        try:
            stream = json.loads(self.buffer[end + 4 : end + 4 + length])["stream"]
            counts = int(stream["frames"]), int(stream.get("skipped", 0)), int(stream.get("late", 0))
        except (ValueError, KeyError, TypeError) as exc:
            self.pending.set_exception(RuntimeError(f"no stream totals on /readyz: {self.buffer[:80]!r} ({exc})"))
            return
        self.pending.set_result(Snapshot(t, cpu, steal, received, *counts))

    def connection_lost(self, exc: Exception | None) -> None:
        if self.pending is not None and not self.pending.done():
            self.pending.set_exception(ConnectionError("the stats connection closed"))


@dataclass
class Window:
    """One window; every share is of the n * FPS * elapsed ticks and capped at 1 (what was possible)."""

    elapsed: float  # seconds between the two snapshots
    served: float  # ticks the server answered: frames sent (late ones too) + ticks it dropped
    on_time: float  # frames sent less than a tick after their tick (a dropped tick or a late frame is not): judged
    delivered: float  # frames the client received (its byte count / WIRE_BYTES)
    slowest: float  # the slowest connection's delivered share
    cpu: float  # server CPU over the window, cores
    steal: float  # machine-wide CPU stolen by the hypervisor over the window, cores
    sent: int  # frames sent
    cpu_s: float  # server CPU seconds

    def sustained(self, judged: str = "on_time") -> bool:
        share: float = getattr(self, judged)
        return share >= SUSTAINED and self.cpu <= SATURATED


def window_between(a: Snapshot, b: Snapshot, n: int) -> Window:
    elapsed = b.t - a.t
    ticks = FPS * elapsed
    per = [(y - x) / WIRE_BYTES for x, y in zip(a.received, b.received, strict=True)]
    sent = b.frames - a.frames
    return Window(
        elapsed,
        served=min(1.0, (sent + b.skipped - a.skipped) / (n * ticks)),
        on_time=min(1.0, (sent - (b.late - a.late)) / (n * ticks)),
        delivered=min(1.0, sum(per) / (n * ticks)),
        slowest=min(1.0, min(per, default=0.0) / ticks),
        cpu=(b.cpu - a.cpu) / elapsed,
        steal=(b.steal - a.steal) / elapsed,
        sent=sent,
        cpu_s=b.cpu - a.cpu,
    )


@dataclass
class Step:
    """One N: WINDOWS windows; sustained when most of them are. The shares are medians over the windows."""

    n: int
    sustained: bool = False
    passed: int = 0  # windows sustained
    served: float = 0.0
    on_time: float = 0.0
    delivered: float = 0.0
    slowest: float = 0.0
    cpu: float = 0.0
    steal: float = 0.0
    us_per_frame: float = 0.0  # server CPU per frame sent, over all the windows together
    windows: list[Window] = field(default_factory=list)
    error: str = ""


async def fanout_step(server: Server, pool: Pool, n: int, window: float, judged: str) -> Step:
    """WINDOWS back-to-back windows of `window` seconds with n connections open (the pool resized to n)."""
    try:
        await pool.resize(n)
    except (TimeoutError, OSError, RuntimeError, ConnectionError) as exc:
        pool.close()
        await asyncio.sleep(SETTLE_S)
        return Step(n, error=f"could not open {n} connections ({type(exc).__name__})")
    await asyncio.sleep(SETTLE_S)
    loop = asyncio.get_running_loop()
    try:
        _, probe = await loop.create_connection(lambda: Probe(server, pool), HOST, server.port)
    except OSError as exc:
        return Step(n, error=f"no stats connection ({type(exc).__name__})")
    try:
        snaps = [await asyncio.wait_for(probe.snapshot(), PROBE_TIMEOUT_S)]
        for _ in range(WINDOWS):
            await asyncio.sleep(window)
            snaps.append(await asyncio.wait_for(probe.snapshot(), PROBE_TIMEOUT_S))
    except (TimeoutError, ConnectionError, RuntimeError) as exc:
        return Step(n, error=f"no stats answer ({type(exc).__name__}: {exc})")
    finally:
        assert probe.transport is not None
        probe.transport.close()
    ws = [window_between(a, b, n) for a, b in itertools.pairwise(snaps)]
    passed = sum(w.sustained(judged) for w in ws)
    return Step(
        n,
        sustained=passed * 2 > len(ws),
        passed=passed,
        served=statistics.median(w.served for w in ws),
        on_time=statistics.median(w.on_time for w in ws),
        delivered=statistics.median(w.delivered for w in ws),
        slowest=statistics.median(w.slowest for w in ws),
        cpu=statistics.median(w.cpu for w in ws),
        steal=statistics.median(w.steal for w in ws),
        us_per_frame=sum(w.cpu_s for w in ws) / max(sum(w.sent for w in ws), 1) * 1e6,
        windows=ws,
    )


def search(start: int, stride: int, top: int, resolution: int) -> Generator[int, bool, tuple[int, int | None]]:
    """Yields the N to try next and is sent whether it was sustained: up from `start` by `stride` to the first
    failure (or `top`), then bisection between the last sustained and the first failed N until they are at most
    `resolution` apart. Returns (largest sustained N, smallest failed N or None)."""
    ok, bad = 0, None
    n = start
    while n <= top:
        if (yield n):
            ok, n = n, n + stride
        else:
            bad = n
            break
    while bad is not None and bad - ok > resolution:
        mid = (ok + bad) // 2
        if (yield mid):
            ok = mid
        else:
            bad = mid
    return ok, bad


def fanout_search(name: str, server: Server, messages: list[str], quick: bool, judged: str) -> dict[str, Any]:
    window = 0.6 if quick else 1.5
    top = 1500 if quick else 2000
    rows: list[Step] = []
    pool = Pool(server.port, messages)
    gen = search(STRIDE, STRIDE, top, RESOLUTION)
    deadline = time.monotonic() + (30 if quick else 60)  # the search stops there, its bracket wider
    with client_runner() as runner:
        try:
            n = next(gen)
            while True:
                if time.monotonic() > deadline:
                    print(f"  fanout {name:8} stopped: over its time budget, so the bracket below is wider")
                    gen.close()
                    break
                step = runner.run(fanout_step(server, pool, n, window, judged))
                rows.append(step)
                print_step(name, step)
                n = gen.send(step.sustained)
        except StopIteration as stop:
            ok, bad = stop.value
        else:
            ok = max((s.n for s in rows if s.sustained), default=0)
            bad = min((s.n for s in rows if not s.sustained and s.n > ok), default=None)
        finally:
            pool.close()
            runner.run(asyncio.sleep(0.3))
    return {"sustained": ok, "failed_at": bad, "steps": [step_doc(s) for s in rows]}


def print_step(name: str, s: Step) -> None:
    if s.error:
        print(f"  fanout {name:9} n={s.n:5}  {s.error}: not sustained")
        return
    print(
        f"  fanout {name:8} n={s.n:4}  on time {s.on_time:6.1%}  served {s.served:6.1%}  delivered {s.delivered:6.1%}"
        f" (slowest {s.slowest:6.1%})  cpu {s.cpu:4.2f}  {s.us_per_frame:4.1f} us/frame  steal {s.steal:4.2f}"
        f"  {s.passed}/{len(s.windows)} {'sustained' if s.sustained else 'NOT sustained'}"
    )


def step_doc(s: Step) -> dict[str, Any]:
    doc = {k: v for k, v in s.__dict__.items() if k != "windows"}
    doc["windows"] = [w.__dict__ for w in s.windows]
    return doc


def fanout(quick: bool, judged: str = "on_time") -> dict[str, Any]:
    hello = [
        json.dumps({"type": "hello", "fps": FPS, "encoding": "binary"}),
        json.dumps({"type": "subscribe", "avatars": ["bench"]}),
    ]
    print(
        f"  client on {client_loop_name()}; {WINDOWS} windows a step, sustained when most have "
        f"{judged.replace('_', ' ')} >= {SUSTAINED:.0%} and server cpu <= {SATURATED} cores "
        "(steal: cores the hypervisor took, machine-wide)"
    )
    out: dict[str, Any] = {}
    with uvicorn("stream:baseline_factory", app_dir=str(ROOT / "bench")) as server:
        out["baseline"] = fanout_search("baseline", server, [], quick, judged)
    with ours() as server:
        wait_ready(server.port)
        put(server.port, "bench", {"left": {"keyword": "happy"}, "transition_s": 0})
        out["asymface"] = fanout_search("asymface", server, hello, quick, judged)
        # The same, with the avatar moving (an hour-long transition): every tick computes a face, once for all
        # the connections (stream.session.FaceMemo), where the baseline still sends a precomputed frame.
        put(server.port, "bench", {"left": {"keyword": "sad"}, "transition_s": 3600})
        out["asymface moving"] = fanout_search("moving", server, hello, quick, judged)
    base, mine = out["baseline"], out["asymface"]
    moving = out["asymface moving"]
    out["moving_ratio"] = moving["sustained"] / base["sustained"] if base["sustained"] else float("nan")
    out["ratio"] = mine["sustained"] / base["sustained"] if base["sustained"] else float("nan")
    # The bracket: each search knows its N only to within [sustained, failed_at).
    lo = mine["sustained"] / base["failed_at"] if base["failed_at"] else float("nan")
    hi = (mine["failed_at"] or mine["sustained"]) / base["sustained"] if base["sustained"] else float("nan")
    out["ratio_bracket"] = [lo, hi]
    cpu: dict[str, float] = {}
    for n in CPU_AT:
        a = next((s for s in mine["steps"] if s["n"] == n and not s["error"]), None)
        b = next((s for s in base["steps"] if s["n"] == n and not s["error"]), None)
        if a and b and b["us_per_frame"] > 0:
            cpu[str(n)] = a["us_per_frame"] / b["us_per_frame"]
    out["cpu_per_frame_ratio"] = cpu
    return out


def print_fanout(f: dict[str, Any]) -> None:
    def bracket(d: dict[str, Any]) -> str:
        return f"{d['sustained']}" + (f" (fails at {d['failed_at']})" if d["failed_at"] else " (top of the search)")

    lo, hi = f["ratio_bracket"]
    print(
        f"  => sustained clients at 60 Hz: baseline {bracket(f['baseline'])}, asymface {bracket(f['asymface'])}; "
        f"ratio {f['ratio']:.2f} (bracket {lo:.2f}..{hi:.2f}; goal >= 0.8)"
    )
    cpu = "  ".join(f"n={n}: {r:.2f}x" for n, r in f["cpu_per_frame_ratio"].items()) or "no common N"
    print(f"  => server CPU per frame sent, asymface / baseline at the same N: {cpu} (lower is better)")
    print(
        f"  => with the avatar moving: asymface {bracket(f['asymface moving'])}, "
        f"ratio {f['moving_ratio']:.2f} to the baseline's precomputed frame"
    )


# --- cpu: server CPU per frame at fixed N, asymface against both baselines, rounds alternating ------------

CPU_CLIENTS = (250, 1000)
CPU_VARIANTS = ("broadcast", "fastapi", "asymface")  # websockets.broadcast(), the bare FastAPI loop, asymface


async def cpu_window(server: Server, messages: list[str], n: int, seconds: float) -> dict[str, float]:
    """n connections (opened afresh, SETTLE_S + 0.5 s to settle), then one window of `seconds`: the server's CPU
    seconds (all threads, /proc) over the frames the clients received (bytes / WIRE_BYTES), both read in one
    callback at each end. Every variant gets the same client: the same connections and the same two messages."""
    pool = Pool(server.port, messages)
    try:
        try:
            await pool.resize(n, timeout=30)
        except (TimeoutError, OSError, RuntimeError, ConnectionError) as exc:
            # The bare FastAPI loop, once late, sends its late frames without yielding, so a saturated one may
            # stop accepting connections: that variant has no figure at this N (nan), the others go on.
            print(f"  could not open {n} connections ({type(exc).__name__})")
            nan = float("nan")
            return {"us_per_frame": nan, "delivered": nan, "cores": nan, "frames": 0.0}
        await asyncio.sleep(SETTLE_S + 0.5)
        t0, cpu0, got0 = time.monotonic(), server.cpu_seconds(), sum(c.received for c in pool.counters)
        await asyncio.sleep(seconds)
        t1, cpu1, got1 = time.monotonic(), server.cpu_seconds(), sum(c.received for c in pool.counters)
    finally:
        pool.close()
        await asyncio.sleep(SETTLE_S)  # let the server see the connections go before the next variant
    frames = (got1 - got0) / WIRE_BYTES
    elapsed = t1 - t0
    return {
        "us_per_frame": (cpu1 - cpu0) / max(frames, 1) * 1e6,
        "delivered": frames / (n * FPS * elapsed),
        "cores": (cpu1 - cpu0) / elapsed,
        "frames": frames,
    }


def cpu(rounds: int, clients: tuple[int, ...], seconds: float, other: str | None = None) -> dict[str, Any]:
    """Server CPU per frame sent, asymface against websockets.broadcast() and the bare FastAPI loop, at each N in
    `clients`: `rounds` rounds, each running every variant once per N, the order rotated every round so that the
    machine's drift hits all alike. Medians over rounds; the ratios are medians of each round's own ratio.
    `other`: another checkout's service/ directory, run as one more variant ("other", to compare two versions)."""
    variants = CPU_VARIANTS + (("other",) if other else ())
    messages = [
        json.dumps({"type": "hello", "fps": FPS, "encoding": "binary"}),
        json.dumps({"type": "subscribe", "avatars": ["bench"]}),
    ]
    rows: dict[str, dict[int, list[dict[str, float]]]] = {v: {n: [] for n in clients} for v in variants}
    print(f"  client on {client_loop_name()}; {rounds} rounds x {seconds:g} s windows, order rotated each round")
    fastapi = uvicorn("stream:baseline_factory", app_dir=str(ROOT / "bench"))
    theirs = ours({"PYTHONPATH": other}) if other else contextlib.nullcontext()
    with broadcast_server() as bcast, fastapi as bare, ours() as mine, theirs as alt, client_runner() as runner:
        servers = {"broadcast": bcast, "fastapi": bare, "asymface": mine}
        if alt is not None:
            servers["other"] = alt
        for server in (mine, alt):
            if server is not None:
                wait_ready(server.port)
                put(server.port, "bench", {"left": {"keyword": "happy"}, "transition_s": 0})
        for name in variants:  # a first window warms every server up (its first sessions, caches): not counted
            runner.run(cpu_window(servers[name], messages, min(clients), 1.0))
        for r in range(rounds):
            order = variants[r % len(variants) :] + variants[: r % len(variants)]
            for n in clients:
                for name in order:
                    if rows[name][n] and math.isnan(rows[name][n][-1]["us_per_frame"]):
                        doc = rows[name][n][-1]  # it could not open n connections: not tried again at this n
                    else:
                        doc = runner.run(cpu_window(servers[name], messages, n, seconds))
                    rows[name][n].append(doc)
                    print(
                        f"  round {r + 1} n={n:5} {name:9} {doc['us_per_frame']:6.1f} us/frame  "
                        f"delivered {doc['delivered']:6.1%}  server {doc['cores']:4.2f} cores"
                    )
    out: dict[str, Any] = {"rounds": rows, "median_us": {}, "ratio": {}}
    for n in clients:
        med = {v: _median(d["us_per_frame"] for d in rows[v][n]) for v in variants}
        out["median_us"][str(n)] = med

        def ratio(a: str, b: str, n: int = n) -> float:
            return _median(x["us_per_frame"] / y["us_per_frame"] for x, y in zip(rows[a][n], rows[b][n], strict=True))

        out["ratio"][str(n)] = {
            "asymface/broadcast": ratio("asymface", "broadcast"),
            "fastapi/broadcast": ratio("fastapi", "broadcast"),
            "asymface/fastapi": ratio("asymface", "fastapi"),
        }
        if other:
            out["ratio"][str(n)]["other/broadcast"] = ratio("other", "broadcast")
            out["ratio"][str(n)]["asymface/other"] = ratio("asymface", "other")
    return out


def _median(values: Iterator[float]) -> float:
    """The median of the values that are numbers (a variant that could not open its connections gave nan)."""
    kept = [v for v in values if not math.isnan(v)]
    return statistics.median(kept) if kept else float("nan")


def print_cpu(c: dict[str, Any]) -> None:
    print("  server CPU per frame sent, us (median of rounds)      ratios (median of each round's)")
    print("      n  broadcast  fastapi  asymface    asymface/broadcast  fastapi/broadcast  asymface/fastapi")
    for n, med in c["median_us"].items():
        r = c["ratio"][n]
        print(
            f"  {n:>5}  {med['broadcast']:9.1f}  {med['fastapi']:7.1f}  {med['asymface']:8.1f}    "
            f"{r['asymface/broadcast']:17.2f}x  {r['fastapi/broadcast']:16.2f}x  {r['asymface/fastapi']:15.2f}x"
        )
        if "other" in med:
            print(
                f"         other ({med['other']:.1f} us): other/broadcast {r['other/broadcast']:.2f}x, "
                f"asymface/other {r['asymface/other']:.2f}x"
            )
    print("  (goal: asymface/broadcast <= 1.5x at 250 and 1000 clients)")


# --- HTTP ----------------------------------------------------------------------------------------------


def put(port: int, avatar_id: str, body: dict[str, Any]) -> float:
    import httpx

    r = httpx.put(f"http://{HOST}:{port}/v1/avatars/{avatar_id}", json=body, timeout=10)
    r.raise_for_status()
    t: float = r.json()["t"]
    return t


def wait_ready(port: int, timeout: float = 60.0) -> None:
    import httpx

    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        with contextlib.suppress(httpx.HTTPError):
            if httpx.get(f"http://{HOST}:{port}/readyz", timeout=2).status_code == 200:
                return
        time.sleep(0.05)
    raise SystemExit("the service did not become ready")


# --- crowd: 20,000 avatars on one connection ----------------------------------------------------------


def populate(redis_port: int, prefix: str, n: int, kind: str) -> list[str]:
    """Write n avatar records straight into Redis (as the hub would), so the service loads them at start."""
    import numpy as np
    import redis

    from asymface.core.flows import parse_flow
    from asymface.core.samples import PUBLISHED_BETA
    from asymface.stream.crowd import Crowd
    from asymface.stream.pose import parse_target
    from asymface.stream.records import encode_state

    crowd = Crowd(PUBLISHED_BETA)
    now = time.time()
    rng = np.random.default_rng(1)
    client = redis.Redis(host=HOST, port=redis_port)
    pipe = client.pipeline(transaction=False)
    ids = [f"c{i}" for i in range(n)]
    for i, avatar_id in enumerate(ids):
        v = rng.uniform(-1, 1, 6).round(3).tolist()
        target = parse_target(
            {"left": {"vad": v[:3]}, "right": {"vad": v[3:]}, "transition_s": 3600}, lambda w: (0, 0, 0)
        )
        if kind == "flows":
            flow = parse_flow(
                {
                    "left": [{"t": 0, "emotion": {"vad": v[:3]}}, {"t": 1 + i % 7, "emotion": {"vad": v[3:]}}],
                    "right": [{"t": 0, "emotion": {"vad": v[3:]}}, {"t": 2, "emotion": {"vad": v[:3]}}],
                    "loop": True,
                },
                lambda w: (0, 0, 0),
            )
            state = crowd.playback(
                avatar_id, flow, now, 3600, transition_s=0, ease=1, bias_valence_weight=0.25, symmetric_mix=0
            )
        else:
            state = crowd.transition(avatar_id, target, now - (3600 if kind == "rest" else 0), 3600 * 24)
        pipe.set(f"{prefix}:avatar:{avatar_id}", encode_state(state.__class__(**{**state.__dict__, "rev": 1})))
        if len(pipe) >= 1000:
            pipe.execute()
    pipe.execute()
    client.close()
    return ids


class FrameHeads(Counter):
    """A Counter that also walks the WebSocket framing (server frames are unmasked) and reads the first 24 bytes
    of every binary message, the stream header, passing over the records without copying them: a 2 MB frame
    costs the client a few slices instead of a reassembled message, so the client does not become the limit."""

    def __init__(self, messages: list[str], opened: asyncio.Future[None]) -> None:
        super().__init__(messages, opened)
        self.head = bytearray()  # the frame head being read
        self.remaining = 0  # payload bytes of the current frame still to come
        self.want = 0  # stream-header bytes still wanted from the current binary frame
        self.stream_header = bytearray()
        self.frames = self.skipped = self.size = 0
        self.first = asyncio.get_running_loop().create_future()  # set by the first binary frame

    def data_received(self, data: bytes) -> None:
        if self.opened.done():
            self.received += len(data)
            self.feed(data)
            return
        super().data_received(data)
        if self.opened.done() and not self.opened.exception():
            self.feed(self.buffer[self.buffer.index(b"\r\n\r\n") + 4 :])  # what came after the handshake

    def feed(self, data: bytes) -> None:
        i, n = 0, len(data)
        while i < n:
            if self.remaining:
                take = min(self.remaining, n - i)
                if self.want:
                    w = min(self.want, take)
                    self.stream_header += data[i : i + w]
                    self.want -= w
                    if not self.want:
                        self.header(bytes(self.stream_header))
                        self.stream_header.clear()
                self.remaining -= take
                i += take
                continue
            self.head.append(data[i])  # a frame head is 2 to 10 bytes: byte by byte is cheap enough
            i += 1
            if len(self.head) < 2:
                continue
            code = self.head[1] & 0x7F
            size_at = 2 if code < 126 else 4 if code == 126 else 10
            if len(self.head) < size_at:
                continue
            length = code if code < 126 else int.from_bytes(self.head[2:size_at], "big")
            binary = self.head[0] & 0x0F == 0x2
            self.head.clear()
            self.remaining = length
            self.want = min(24, length) if binary else 0
            self.size += length if binary else 0

    def header(self, head: bytes) -> None:
        if len(head) == 24:
            self.frames += 1
            self.skipped += struct.unpack_from("<H", head, 22)[0]
            if not self.first.done():
                self.first.set_result(None)


async def watch_crowd(server: Server, ids: list[str], window: float, changes_only: bool) -> dict[str, Any]:
    """Frames, skipped ticks (as the frames report them), ticks elapsed, mean frame MB and server CPU (cores,
    all its threads) over `window`, which starts SETTLE_S after the first frame: the first frame of a new
    subscription also builds the session's caches (a FlowBank of 20,000 flows takes about half a second), which
    `first_ms` reports (subscribe -> first frame) instead of counting it as missed ticks."""
    loop = asyncio.get_running_loop()
    opened: asyncio.Future[None] = loop.create_future()
    hello = {"type": "hello", "fps": FPS, "encoding": "binary", "changes_only": changes_only}
    messages = [json.dumps(hello), json.dumps({"type": "subscribe", "avatars": ids})]
    _, reader = await loop.create_connection(lambda: FrameHeads(messages, opened), HOST, server.port)
    try:
        await asyncio.wait_for(opened, 30)
        subscribed = time.monotonic()
        await asyncio.wait_for(reader.first, 60)
        first_ms = (time.monotonic() - subscribed) * 1e3
        await asyncio.sleep(SETTLE_S)
        frames0, skipped0, size0 = reader.frames, reader.skipped, reader.size
        t0, cpu0 = time.monotonic(), server.cpu_seconds()
        await asyncio.sleep(window)
        elapsed = time.monotonic() - t0
        cpu = (server.cpu_seconds() - cpu0) / elapsed
        frames, skipped = reader.frames - frames0, reader.skipped - skipped0
        size = reader.size - size0
    finally:
        reader.abort()
    return {
        "frames": frames,
        "skipped": skipped,
        "ticks": round(elapsed * FPS),
        "frame_mb": size / max(frames, 1) / 1e6,
        "cpu": cpu,
        "first_ms": first_ms,
    }


KINDS = (("moving", (False,)), ("flows", (False,)), ("rest", (False, True)))  # kind, changes_only runs


def crowd(quick: bool, n: int = 20_000) -> dict[str, Any]:
    window = 1.5 if quick else 4.0
    out: dict[str, Any] = {}
    for kind, variants in KINDS:
        with redis_server() as redis_port:
            prefix = f"bench-{uuid.uuid4().hex[:6]}"
            ids = populate(redis_port, prefix, n, kind)  # once per kind: the slow part of this scenario
            env = {"ASYMFACE_REDIS_URL": f"redis://{HOST}:{redis_port}/0", "ASYMFACE_REDIS_PREFIX": prefix}
            for changes_only in variants:
                with ours(env) as server, client_runner() as runner:
                    wait_ready(server.port)
                    with floor_probe(window + 1.0) as floor:
                        doc = runner.run(watch_crowd(server, ids, window, changes_only))
                doc["floor"] = floor
                crowd_row(out, n, f"{kind}{' changes_only' if changes_only else ''}", doc)
    return out


def crowd_row(out: dict[str, Any], n: int, label: str, doc: dict[str, Any]) -> None:
    # Of the ticks the frames account for (each frame: its own tick + the ticks dropped before it): a first
    # frame's skips may predate the window, so skipped / ticks elapsed could pass 100%; this share cannot.
    doc["missed"] = doc["skipped"] / max(doc["frames"] + doc["skipped"], 1)
    out[label] = doc
    cores = f"{doc['cpu']:4.2f} cores" + (" (over one core: threads)" if doc["cpu"] > 1.0 else "")
    print(
        f"  crowd {n} {label:19} frames {doc['frames']:4}/{doc['ticks']:4} ticks  skipped {doc['skipped']:4} "
        f"({doc['missed']:5.1%}, goal < 1%)  {doc['frame_mb']:5.2f} MB/frame  server cpu {cores}  "
        f"first frame {doc['first_ms']:4.0f} ms"
    )
    print(f"    {floor_text(doc['floor'])}")


# --- latency: PUT -> first frame showing it -------------------------------------------------------------


async def latency_run(put_port: int, watch_port: int, count: int, budget_s: float) -> list[float]:
    """Up to `count` samples, fewer when `budget_s` runs out first; the PUTs spread evenly over the tick phase."""
    import httpx
    from websockets.asyncio.client import connect

    samples: list[float] = []
    async with (
        connect(f"ws://{HOST}:{watch_port}/v1/stream", compression=None) as ws,
        httpx.AsyncClient(base_url=f"http://{HOST}:{put_port}", timeout=10) as http,
    ):
        await ws.send(json.dumps({"type": "hello", "fps": FPS, "encoding": "binary", "changes_only": True}))
        await ws.send(json.dumps({"type": "subscribe", "avatars": ["lat"]}))
        deadline = time.monotonic() + budget_s
        for i in range(count):
            if time.monotonic() > deadline:
                break
            word = ("happy", "sad")[i % 2]
            sent = time.perf_counter()
            r = await http.put("/v1/avatars/lat", json={"left": {"keyword": word}, "transition_s": 0})
            r.raise_for_status()
            while True:
                message = await asyncio.wait_for(ws.recv(), 5)
                if isinstance(message, bytes):
                    lip = struct.unpack_from("<f", message, 24 + 4 + 6 * 4)[0]  # left FPA7, lip corners
                    if (lip > 0) == (word == "happy") and abs(lip) > 1e-3:
                        samples.append(time.perf_counter() - sent)
                        break
            # The next PUT lands 0.25..1.25 ticks after this frame, its phase in the tick following the golden-ratio
            # sequence, so the samples cover the whole tick evenly (a PUT just after a tick waits the longest).
            await asyncio.sleep((0.25 + (i * 0.6180339887) % 1) / FPS)
    return samples


#: Rounds of the latency legs; each round runs every leg once, in an order rotated every round.
LATENCY_ROUNDS = 3


def latency(quick: bool) -> dict[str, Any]:
    """The latency legs in LATENCY_ROUNDS alternating rounds, every server up throughout, so that the machine's
    drift (its p50 wanders by a millisecond from one half-minute to the next) hits the baseline and asymface
    alike. Each leg's p50 and p99 are over all its rounds' samples; the ratios are the medians of each round's
    ratio to the baseline of that round."""
    count, budget = (90, 4.0) if quick else (200, 10.0)
    legs: dict[str, tuple[int, int]] = {}
    with contextlib.ExitStack() as stack:
        bare = stack.enter_context(uvicorn("stream:latency_baseline_factory", app_dir=str(ROOT / "bench")))
        one = stack.enter_context(ours())
        redis_port = stack.enter_context(redis_server())
        env = {"ASYMFACE_REDIS_URL": f"redis://{HOST}:{redis_port}/0", "ASYMFACE_REDIS_PREFIX": "lat"}
        a, b = stack.enter_context(ours(env)), stack.enter_context(ours(env))
        for server in (bare, one, a, b):
            wait_ready(server.port)
        legs = {
            "baseline (bare push)": (bare.port, bare.port),
            "one instance": (one.port, one.port),
            "two instances via Redis": (a.port, b.port),
        }
        runner = stack.enter_context(client_runner())
        rounds: dict[str, list[list[float]]] = {name: [] for name in legs}
        floors: dict[str, list[dict[str, float]]] = {name: [] for name in legs}
        names = list(legs)
        for k in range(LATENCY_ROUNDS):
            for name in names[k % len(names) :] + names[: k % len(names)]:
                with floor_probe(budget) as floor:
                    rounds[name].append(runner.run(latency_run(*legs[name], count, budget)))
                floors[name].append(floor)
    goal = 1 / FPS + 0.005

    def percentiles(samples: list[float]) -> tuple[float, float]:
        ms = sorted(x * 1000 for x in samples)
        return statistics.median(ms), ms[math.ceil(0.99 * len(ms)) - 1]  # nearest rank: the 2nd slowest at n=200

    report: dict[str, dict[str, Any]] = {}
    for name in legs:
        p50, p99 = percentiles([x for one_round in rounds[name] for x in one_round])
        worst = max(floors[name], key=lambda f: f.get("p99_ms", math.inf))
        n = sum(map(len, rounds[name]))
        report[name] = {"p50_ms": p50, "p99_ms": p99, "n": n, "goal_ms": goal * 1000, "floor": worst}
        print(f"  latency {name:24} p50 {p50:5.1f} ms  p99 {p99:5.1f} ms  (goal p99 <= {goal * 1000:.1f} ms, n={n})")
        print(f"    {floor_text(worst)} (the worst of its rounds)")
    base = "baseline (bare push)"
    for name in ("one instance", "two instances via Redis"):
        by_round = [
            (mine[0] / theirs[0], mine[1] / theirs[1])
            for mine, theirs in zip(map(percentiles, rounds[name]), map(percentiles, rounds[base]), strict=True)
        ]
        r = report[name]
        r["p50_ratio"] = statistics.median(p50 for p50, _ in by_round)
        r["p99_ratio"] = statistics.median(p99 for _, p99 in by_round)
        r["rounds"] = [{"p50_ratio": p50, "p99_ratio": p99} for p50, p99 in by_round]
        each = ", ".join(f"{p50:.2f}/{p99:.2f}" for p50, p99 in by_round)
        print(
            f"  => {name}: p50 {r['p50_ratio']:.2f}x, p99 {r['p99_ratio']:.2f}x the bare push baseline's "
            f"(medians over {len(by_round)} rounds; each round's p50/p99 ratio: {each})"
        )
    return report


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--only", default="fanout,crowd,latency,cpu", help="comma-separated: fanout, crowd, latency, cpu")
    p.add_argument("--quick", action="store_true", help="shorter windows, fewer steps")
    p.add_argument(
        "--judge",
        choices=("on_time", "served", "delivered"),
        default="on_time",
        help="the fanout share judged against SUSTAINED (default on_time; the docstring says why)",
    )
    p.add_argument("--avatars", type=int, default=20_000, help="crowd size (the stretch goal is 100000)")
    p.add_argument("--json", help="also write the figures to this file")
    p.add_argument("--rounds", type=int, default=3, help="cpu: rounds, each running every variant once per N")
    p.add_argument("--clients", default=",".join(map(str, CPU_CLIENTS)), help="cpu: comma-separated N")
    p.add_argument("--seconds", type=float, default=3.0, help="cpu: seconds of each window")
    p.add_argument("--other", metavar="DIR", help="cpu: also run the asymface of this service/ directory")
    p.add_argument("--serve-broadcast", type=int, metavar="PORT", help=argparse.SUPPRESS)
    args = p.parse_args(argv)
    if args.serve_broadcast:  # the websockets broadcast() baseline's own process (broadcast_server)
        try:
            import uvloop
        except ImportError:
            asyncio.run(broadcast_serve(args.serve_broadcast))
        else:
            uvloop.run(broadcast_serve(args.serve_broadcast))
        return 0
    results: dict[str, Any] = {}
    for name in args.only.split(","):
        print(f"{name}:")
        started = time.monotonic()
        if name == "fanout":
            results[name] = fanout(args.quick, args.judge)
            print_fanout(results[name])
        elif name == "crowd":
            results[name] = crowd(args.quick, args.avatars)
        elif name == "latency":
            results[name] = latency(args.quick)
        elif name == "cpu":
            clients = tuple(int(n) for n in args.clients.split(","))
            results[name] = cpu(args.rounds, clients, args.seconds, args.other)
            print_cpu(results[name])
        else:
            p.error(f"unknown scenario {name!r}")
        print(f"  ({name} took {time.monotonic() - started:.0f} s)")
    if args.json:
        Path(args.json).write_text(json.dumps(results, indent=2, default=str) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
