"""Reliability soak: a 60 Hz probe's worst frame gap during each attack, beside a quiet window of the same run.

Only measures and prints one table; tests/test_soak.py runs --short for the outcomes that are not timings.

    .venv/bin/python bench/soak.py                  # every attack, W = 10 s, about 3 minutes
    .venv/bin/python bench/soak.py --short          # smaller attacks, W = 3 s, about 90 s
    .venv/bin/python bench/soak.py --only fuzz,silent --window 5

One `asymface serve` (log level info, its output kept in a file for the traceback count) runs on a free
127.0.0.1 port; it is restarted only when an attack needs other settings (keys, Redis). The probe is its own
process (`soak.py --probe`, driven over its stdin and stdout): one WebSocket, hello {encoding: binary, fps: 60,
push: false}, subscribed to ["probe"], stamping every frame's arrival with time.monotonic(), which is one clock
for every process of the machine. It connects once and stays connected, reconnecting (and counting the drop) if
the server goes away; a restart the harness makes is announced to it, not counted.

Each attack gets a quiet window of W seconds, then the attack's window of the same W seconds. A window's worst
gap is the largest interval between consecutive frames that arrived in it, the window's ends counting as
frames (a probe that got nothing has a gap of W). PASS when attack worst <= quiet worst + SLACK_MS. An attack
keeps its load up for its whole window (renders run back to back, sockets stay open); whatever it still
observes after the window (a render in flight, a close code) is waited for, bounded, before the next quiet
window starts. Attacks whose effect comes after a server timeout (non-readers, silent sockets, Redis) get a
window long enough to see it; --short lowers those timeouts instead of waiting the defaults out.

Attacks: render (one maximal render: 600 s flow, 60 fps, 36,000 frames, every output), render4 (four at once;
503 busy is allowed), subscribe (one JSON client of 100,000 ids), moving (one binary client of 100,000 avatars
in an hour-long transition, written by one bulk PUT before the quiet window, so every frame computes them all),
nonreaders (10 clients of 20,000 ids that
stop reading; server RSS each second), silent (the connection limit filled with sockets that never say hello,
then a keyed client's time to ready), fuzz (hostile messages: wrong types, deep nesting, mutated valid
messages), redis (kill -9 and restart of redis-server, without and with AOF). Server RSS is also sampled
every RSS_EVERY_S over the whole run. The exit code is 0 unless the harness itself broke: timings never fail.
"""

from __future__ import annotations

import argparse
import asyncio
import bisect
import contextlib
import copy
import hashlib
import itertools
import json
import os
import random
import re
import select
import shutil
import socket
import statistics
import subprocess
import sys
import tempfile
import threading
import time
from collections import Counter
from collections.abc import Awaitable, Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import httpx
from websockets.asyncio.client import ClientConnection, connect
from websockets.exceptions import ConnectionClosed, InvalidHandshake

from asymface.settings import Settings
from stream import FPS, HOST, client_runner  # first: it puts the repository on sys.path, for tests.support

# isort: split
from tests.support import RedisServer, Service

SLACK_MS = 50.0  # PASS when the attack's worst gap is at most the quiet window's plus this
RSS_EVERY_S = 10.0
START_TIMEOUT_S = 60.0  # a server (or redis-server) that is not ready by then breaks the harness
RENDER_OUTPUTS = ["arkit", "facs", "head", "mpeg4", "vrm", "fpa"]
RENDER_TIMEOUT_S = 180.0  # one render's answer, queue wait included
READY_RETRY_S = 10.0  # the keyed client of `silent` retries a 1013 close for this long
FUZZ_RATE = 40.0  # messages a second at most: under ASYMFACE_WS_MESSAGES_PER_S (50), far from the burst (200)
AFTER_S = 30.0  # bound on what an attack still waits for after its window (renders in flight excepted)
READ_KEY, WRITE_KEY = "readkey123", "writekey123"
DEFAULTS = {name: f.default for name, f in Settings.model_fields.items()}  # the service's own defaults
CLOSE_CODES = {1000, 1003, 1008, 1009, 1011, 1012, 1013}  # docs/streaming.md; anything else is noted as is


def ws_client(url: str, **options: Any) -> connect:
    """A WebSocket client as every soak client opens it: no deflate, no proxy, no keepalive pings of its own
    (the server pings; a client's own pings would only add traffic and timeouts that are not the server's)."""
    return connect(url, **{"compression": None, "proxy": None, "ping_interval": None, "open_timeout": 10, **options})


def http_client(base: str, timeout: float = 10.0, connections: int = 4) -> httpx.AsyncClient:
    limits = httpx.Limits(max_connections=connections)
    return httpx.AsyncClient(base_url=base, timeout=timeout, trust_env=False, limits=limits)


# --- sizes: the full soak and --short --------------------------------------------------------------------


@dataclass(frozen=True)
class Scale:
    window: float  # W, seconds
    render_frames: int
    subscribe_ids: int
    nonreaders: int
    nonreader_ids: int
    silent_limit: int  # ASYMFACE_WS_MAX_CONNECTIONS of `silent`; the probe takes one of them
    fuzz_mutations: int  # mutated valid messages, beside the fixed hostile classes
    send_timeout_s: float
    hello_timeout_s: float
    reconnect_max_s: float  # ASYMFACE_HUB_RECONNECT_MAX_S of `redis`


FULL = Scale(
    window=10.0,
    render_frames=36_000,
    subscribe_ids=100_000,
    nonreaders=10,
    nonreader_ids=20_000,
    silent_limit=200,
    fuzz_mutations=300,
    send_timeout_s=DEFAULTS["ws_send_timeout_s"],
    hello_timeout_s=DEFAULTS["ws_hello_timeout_s"],
    reconnect_max_s=DEFAULTS["hub_reconnect_max_s"],
)
# Smaller attacks and shorter server timeouts, so that each attack still shows its outcome in a few seconds.
SHORT = Scale(
    window=3.0,
    render_frames=6_000,
    subscribe_ids=20_000,
    nonreaders=3,
    nonreader_ids=5_000,
    silent_limit=21,
    fuzz_mutations=25,
    send_timeout_s=2.0,
    hello_timeout_s=2.0,
    reconnect_max_s=0.5,
)


# --- processes: the service and redis-server ---------------------------------------------------------------


class Server(Service):
    """`asymface serve` from this working tree on a free port, on the service's defaults and `variables` only (the
    environment's ASYMFACE_* variables are dropped), its output in `log`; stop() always ends it."""

    start_timeout_s = START_TIMEOUT_S
    inherit_variables = False

    def __init__(self, variables: dict[str, str], logs: Path, number: int) -> None:
        names = {k.removeprefix("ASYMFACE_").lower(): v for k, v in variables.items()}
        super().__init__(logs, cli=True, port=None, **{"log_level": "info", **names})
        self.variables = variables
        shown = {k.removeprefix("ASYMFACE_"): "(keys)" if k == "ASYMFACE_API_KEYS" else v for k, v in variables.items()}
        settings = " ".join(f"{k}={v}" for k, v in shown.items())
        self.label = f"#{number} {settings or 'defaults'}"
        self.log = logs / f"server-{number}-{self.port}.log"

    def ready(self) -> bool:
        return self.answers("/readyz", timeout=2.0)

    def alive(self) -> bool:
        """Running and answering /healthz (a server shutting down still runs, but has closed its port)."""
        proc = self.proc
        return proc is not None and proc.poll() is None and self.answers("/healthz", timeout=5.0)

    def rss_kb(self) -> int | None:
        """VmRSS in KiB, or None once the server has ended."""
        with contextlib.suppress(OSError):
            return self.rss_bytes() // 1024
        return None

    def log_size(self) -> int:
        assert self.log is not None
        return self.log.stat().st_size

    def tracebacks_since(self, offset: int) -> int:
        assert self.log is not None
        with open(self.log, "rb") as f:
            f.seek(offset)
            return sum(line.startswith(b"Traceback") for line in f)


class RssLog:
    """The current server's VmRSS every RSS_EVERY_S (and at each start and stop), by server, over the whole run."""

    def __init__(self) -> None:
        self.service: Server | None = None
        self.samples: dict[str, list[int]] = {}
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="rss", daemon=True)
        self._thread.start()

    def sample(self) -> None:
        service = self.service
        if service is not None and (kb := service.rss_kb()) is not None:
            self.samples.setdefault(service.label, []).append(kb)

    def _run(self) -> None:
        while not self._stop.wait(RSS_EVERY_S):
            self.sample()

    def close(self) -> None:
        self._stop.set()
        self._thread.join(timeout=5)

    def lines(self) -> list[str]:
        return [
            f"server RSS {label}: start {mb(s[0])}, peak {mb(max(s))}, end {mb(s[-1])} ({len(s)} samples)"
            for label, s in self.samples.items()
        ]


def mb(kb: float) -> str:
    return f"{kb / 1024:.0f} MB"


# --- the probe: its own process, a 60 Hz subscriber stamping every frame --------------------------------


class Probe:
    """The harness's side of `soak.py --probe`: one JSON command a line on its stdin, one JSON answer a line."""

    def __init__(self) -> None:
        self.proc = subprocess.Popen(
            [sys.executable, __file__, "--probe"], stdin=subprocess.PIPE, stdout=subprocess.PIPE
        )
        self._buffer = b""

    def ask(self, command: dict[str, Any], timeout: float = 40.0) -> dict[str, Any]:
        assert self.proc.stdin is not None and self.proc.stdout is not None
        self.proc.stdin.write((json.dumps(command) + "\n").encode())
        self.proc.stdin.flush()
        fd = self.proc.stdout.fileno()
        deadline = time.monotonic() + timeout
        while b"\n" not in self._buffer:
            ready, _, _ = select.select([fd], [], [], max(0.0, deadline - time.monotonic()))
            if not ready:
                raise RuntimeError(f"the probe did not answer {command['cmd']!r} within {timeout:g} s")
            chunk = os.read(fd, 1 << 16)
            if not chunk:
                raise RuntimeError(f"the probe exited ({self.proc.poll()})")
            self._buffer += chunk
        line, self._buffer = self._buffer.split(b"\n", 1)
        answer: dict[str, Any] = json.loads(line)
        return answer

    def target(self, service: Server, key: str | None) -> None:
        """Follow `service` (a restart the harness made, not a drop); returns once frames arrive."""
        answer = self.ask({"cmd": "target", "url": service.ws_url, "key": key})
        if not answer["ok"]:
            raise RuntimeError(f"the probe got no frame from the server: {answer['error']}")

    def window(self, t0: float, t1: float) -> dict[str, Any]:
        return self.ask({"cmd": "window", "t0": t0, "t1": t1})

    def close(self) -> None:
        with contextlib.suppress(Exception):
            self.ask({"cmd": "stop"}, timeout=5)
        try:
            self.proc.wait(timeout=5)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait(timeout=5)


class ProbeLink:
    """In the probe process: the connection kept open to the current target, and every frame's arrival time."""

    def __init__(self) -> None:
        self.arrivals: list[float] = []  # time.monotonic() of each binary frame, in order
        self.drops: list[tuple[float, int | None]] = []  # (when, close code) of each connection lost uncommanded
        self.error = ""
        self.first: asyncio.Future[None] | None = None

    async def stay_connected(self, url: str, key: str | None) -> None:
        hello: dict[str, Any] = {"type": "hello", "encoding": "binary", "fps": FPS, "push": False}
        if key is not None:
            hello["key"] = key
        while True:
            established = False
            try:
                async with ws_client(url) as ws:
                    await ws.send(json.dumps(hello))
                    ready = json.loads(await asyncio.wait_for(ws.recv(), 10))
                    if ready.get("type") != "ready":
                        raise ValueError(f"hello answered {ready}")
                    await ws.send(json.dumps({"type": "subscribe", "avatars": ["probe"]}))
                    established = True
                    async for message in ws:
                        if isinstance(message, bytes):
                            self.arrivals.append(time.monotonic())
                            if self.first is not None and not self.first.done():
                                self.first.set_result(None)
                    code = ws.close_code
            except (OSError, TimeoutError, InvalidHandshake, ValueError) as e:
                self.error, code = repr(e), None
            except ConnectionClosed as e:
                self.error, code = repr(e), e.rcvd.code if e.rcvd else None
            if established:
                self.drops.append((time.monotonic(), code))
            await asyncio.sleep(0.2)

    def window(self, t0: float, t1: float) -> dict[str, Any]:
        a = self.arrivals
        i, j = bisect.bisect_left(a, t0), bisect.bisect_right(a, t1)
        points = [t0, *a[i:j], t1]
        gap = max(b - a for a, b in itertools.pairwise(points))
        drops = [code for when, code in self.drops if t0 <= when <= t1]
        return {"frames": j - i, "worst_gap_ms": gap * 1e3, "drops": drops}


async def probe_process() -> None:
    loop = asyncio.get_running_loop()
    commands: asyncio.Queue[str | None] = asyncio.Queue()

    def read_commands() -> None:
        for line in sys.stdin:
            loop.call_soon_threadsafe(commands.put_nowait, line)
        loop.call_soon_threadsafe(commands.put_nowait, None)

    threading.Thread(target=read_commands, daemon=True).start()
    link = ProbeLink()
    task: asyncio.Task[None] | None = None
    target: tuple[str, str | None] | None = None

    def answer(doc: dict[str, Any]) -> None:
        sys.stdout.write(json.dumps(doc) + "\n")
        sys.stdout.flush()

    try:
        while (line := await commands.get()) is not None:
            command = json.loads(line)
            if command["cmd"] == "target":
                if (command["url"], command["key"]) == target and link.first is not None and link.first.done():
                    answer({"ok": True})  # the same server: the connection it has stays
                    continue
                if task is not None:
                    task.cancel()
                    with contextlib.suppress(asyncio.CancelledError):
                        await task
                target = (command["url"], command["key"])
                link.first = loop.create_future()
                task = asyncio.ensure_future(link.stay_connected(*target))
                try:
                    await asyncio.wait_for(asyncio.shield(link.first), 30)
                    answer({"ok": True})
                except TimeoutError:
                    answer({"ok": False, "error": link.error or "no frame in 30 s"})
            elif command["cmd"] == "window":
                answer(link.window(command["t0"], command["t1"]))
            else:
                answer({"ok": True})
                return
    finally:
        if task is not None:
            task.cancel()
            with contextlib.suppress(asyncio.CancelledError):
                await task


# --- attacks ----------------------------------------------------------------------------------------------


@dataclass
class Context:
    service: Server
    scale: Scale
    redis: RedisServer | None = None
    prepared: dict[str, Any] = field(default_factory=dict)  # what the attack's `prepare` returned


@dataclass
class Attack:
    name: str  # what --only names
    label: str  # the table's first column
    run: Callable[[Context, float], Awaitable[dict[str, Any]]]  # (context, end of the window) -> facts
    env: dict[str, str] = field(default_factory=dict)
    window: float = 0.0  # at least this long, whatever --window says
    key: str | None = None  # the probe's hello key
    redis_aof: bool | None = None  # needs a fresh redis-server, with AOF or without
    prepare: Callable[[Context], Awaitable[dict[str, Any]]] | None = None  # before the quiet window


def render_body(frames: int) -> dict[str, Any]:
    """A 600 s flow (keys on the left, clips on the right, a bias track) baked at FPS from t = 0 into `frames`
    frames with every output target: at 36,000 frames, the largest render ASYMFACE_MAX_RENDER_FRAMES allows."""
    flow = {
        "left": [
            {"t": 0, "emotion": {"keyword": "neutral"}},
            {"t": 150, "emotion": {"keyword": "happy"}},
            {"t": 300, "emotion": {"keyword": "sad"}, "ease": "cubic"},
            {"t": 450, "emotion": {"vad": [0.4, -0.6, 0.2]}},
            {"t": 600, "emotion": {"keyword": "neutral"}},
        ],
        "right": {
            "clips": [
                {"emotion": {"keyword": "sad"}, "start": 10, "duration": 200},
                {"emotion": {"keyword": "happy"}, "start": 300, "duration": 250},
            ]
        },
        "bias": [{"t": 0, "value": 0.2}, {"t": 600, "value": -0.2}],
    }
    return {"flow": flow, "fps": FPS, "end": (frames - 1) / FPS, "outputs": RENDER_OUTPUTS}


async def one_render(http: httpx.AsyncClient, body: dict[str, Any]) -> dict[str, Any]:
    started = time.monotonic()
    digest, size = hashlib.sha256(), 0
    try:
        async with http.stream("POST", "/v1/flows/render", json=body) as r:
            async for chunk in r.aiter_bytes():
                digest.update(chunk)
                size += len(chunk)
            return {
                "status": r.status_code,
                "bytes": size,
                "sha": digest.hexdigest()[:12],
                "seconds": time.monotonic() - started,
            }
    except httpx.HTTPError as e:  # a dropped connection or a timeout: never an answer
        return {"status": None, "error": f"{type(e).__name__}: {e}", "seconds": time.monotonic() - started}


def renders(at_once: int) -> Callable[[Context, float], Awaitable[dict[str, Any]]]:
    async def run(ctx: Context, until: float) -> dict[str, Any]:
        body = render_body(ctx.scale.render_frames)
        results: list[dict[str, Any]] = []
        async with http_client(ctx.service.url, RENDER_TIMEOUT_S, at_once) as http:
            while True:  # rounds of `at_once` renders, back to back, until the window ends
                results += await asyncio.gather(*(one_render(http, body) for _ in range(at_once)))
                if time.monotonic() >= until:
                    break
        answered = [r for r in results if r["status"] == 200]
        statuses = Counter(str(r["status"]) for r in results)
        seconds = [r["seconds"] for r in answered]
        shas = sorted({r["sha"] for r in answered})
        facts: dict[str, Any] = {
            "statuses": dict(statuses),
            "dropped": [r["error"] for r in results if r["status"] is None],
            "bytes": sorted({r["bytes"] for r in answered}),
            "shas": shas,
            "frames": ctx.scale.render_frames,
            "seconds_median": statistics.median(seconds) if seconds else None,
            "seconds_max": max(seconds) if seconds else None,
        }
        notes = [f"{ctx.scale.render_frames} frames x{at_once}", "status " + counts(statuses)]
        if answered:
            notes.append(f"{'/'.join(str(b) for b in facts['bytes'])} B")
            notes.append(f"sha {','.join(shas)} ({'same in all' if len(shas) == 1 else 'DIFFERENT'})")
            notes.append(f"{facts['seconds_median']:.1f} s median, {facts['seconds_max']:.1f} s max")
        if facts["dropped"]:
            notes.append(f"DROPPED {len(facts['dropped'])}: {facts['dropped'][0]}")
        facts["notes"] = "; ".join(notes)
        return facts

    return run


def counts(counter: Counter[Any] | dict[Any, int]) -> str:
    return ", ".join(f"{k}x{v}" for k, v in sorted(counter.items(), key=lambda kv: str(kv[0]))) or "none"


def subscribe_messages(ids: list[str], max_bytes: int) -> list[str]:
    """One compact subscribe message of `ids`, or halves of it (recursively) until each fits in `max_bytes`."""
    text = json.dumps({"type": "subscribe", "avatars": ids}, separators=(",", ":"))
    if len(text.encode()) <= max_bytes or len(ids) < 2:
        return [text]
    half = len(ids) // 2
    return subscribe_messages(ids[:half], max_bytes) + subscribe_messages(ids[half:], max_bytes)


SKIPPED = re.compile(rb'"skipped":\s*(\d+)')


def json_skipped(data: bytes) -> int | None:
    """A JSON frame's `skipped` (from its head only, not parsing 50 MB frames); None for other messages."""
    if not data.startswith(b'{"type":"frame"'):
        return None
    found = SKIPPED.search(data[:200])
    return int(found.group(1)) if found else 0


def binary_skipped(data: bytes) -> int | None:
    """A binary frame's `skipped` (its header's u16 at 22); None for other messages."""
    return int.from_bytes(data[22:24], "little") if data[:2] == b"AF" and len(data) >= 24 else None


async def subscriber(ctx: Context, until: float, ids: list[str], encoding: str, what: str) -> dict[str, Any]:
    """One client subscribing to `ids` with `encoding`, reading every frame for the window: only each frame's
    head is looked at (its `skipped`), so that the client spends its time reading, not decoding."""
    skipped_of = binary_skipped if encoding == "binary" else json_skipped
    messages = subscribe_messages(ids, DEFAULTS["ws_max_message_bytes"])
    frames = skipped = size = 0
    first_s: float | None = None
    close: tuple[int | None, str] | None = None
    async with ws_client(ctx.service.ws_url, max_size=None) as ws:
        await ws.send(json.dumps({"type": "hello", "encoding": encoding, "fps": FPS}))
        await asyncio.wait_for(ws.recv(), 10)
        subscribed = time.monotonic()
        for message in messages:
            await ws.send(message)
        while (left := until - time.monotonic()) > 0:
            try:
                data = await asyncio.wait_for(ws.recv(decode=False), left)
            except TimeoutError:
                break
            except ConnectionClosed as e:
                close = (e.rcvd.code if e.rcvd else None, e.rcvd.reason if e.rcvd else "")
                break
            if (behind := skipped_of(data)) is not None:
                frames += 1
                size += len(data)
                skipped += behind
                if first_s is None:
                    first_s = time.monotonic() - subscribed
    facts: dict[str, Any] = {
        "ids": len(ids),
        "messages": len(messages),
        "frames": frames,
        "skipped": skipped,
        "first_frame_s": first_s,
        "frame_mb": size / max(frames, 1) / 1e6,
        "close": close,
    }
    notes = [
        what,
        f"{frames} frames, skipped {skipped}",
        f"first frame {first_s:.1f} s" if first_s is not None else "no frame",
        f"{facts['frame_mb']:.1f} MB/frame",
    ]
    if close is not None:
        notes.append(f"closed by the server {close[0]} {close[1]!r}")
    facts["notes"] = "; ".join(notes)
    return facts


async def subscribe_many(ctx: Context, until: float) -> dict[str, Any]:
    """One JSON client subscribing to `subscribe_ids` ids (none written: neutral faces at rest)."""
    ids = [f"s{i}" for i in range(ctx.scale.subscribe_ids)]
    n = len(subscribe_messages(ids, DEFAULTS["ws_max_message_bytes"]))
    return await subscriber(ctx, until, ids, "json", f"{len(ids)} ids in {n} message{'s' if n > 1 else ''}")


MOVING_PREFIX = "m"


async def write_moving(ctx: Context) -> dict[str, Any]:
    """Before the quiet window: `subscribe_ids` avatars in an hour-long transition, in one bulk PUT."""
    rng = random.Random(7)
    avatars = {
        f"{MOVING_PREFIX}{i}": {
            "left": {"vad": [round(rng.uniform(-1, 1), 3) for _ in range(3)]},
            "right": {"vad": [round(rng.uniform(-1, 1), 3) for _ in range(3)]},
            "transition_s": 3600,
        }
        for i in range(ctx.scale.subscribe_ids)
    }
    async with http_client(ctx.service.url, timeout=60) as http:
        r = await http.put("/v1/avatars", json={"avatars": avatars})
        r.raise_for_status()
        return {"written": r.json()["count"]}


async def subscribe_moving(ctx: Context, until: float) -> dict[str, Any]:
    """One binary client subscribed to every avatar write_moving wrote: each frame computes every face (the
    session's FrameJob, off the loop)."""
    ids = [f"{MOVING_PREFIX}{i}" for i in range(ctx.scale.subscribe_ids)]
    return await subscriber(ctx, until, ids, "binary", f"{len(ids)} moving avatars, binary")


async def readyz(http: httpx.AsyncClient) -> dict[str, Any]:
    r = await http.get("/readyz")
    doc: dict[str, Any] = r.json()
    return doc


async def nonreaders(ctx: Context, until: float) -> dict[str, Any]:
    """Subscribers that stop reading: a 4 KiB receive buffer and a websockets queue of one frame, so after the
    first frames nothing is read from the socket. The server's own count of open streams (/readyz) says when it
    closes them; a drain after the window reads what each one got last, its close code among it."""
    n, per = ctx.scale.nonreaders, ctx.scale.nonreader_ids
    loop = asyncio.get_running_loop()
    conns: list[ClientConnection] = []
    rss: list[int] = []
    closed_at: list[float] = []
    try:
        async with http_client(ctx.service.url) as http:
            before = (await readyz(http))["stream"]["connections"]
            rss.append(ctx.service.rss_kb() or 0)
            for k in range(n):
                sock = socket.socket()
                sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4096)  # before connect: the window scale
                sock.setblocking(False)
                await loop.sock_connect(sock, (HOST, ctx.service.port))
                ws = await ws_client(ctx.service.ws_url, sock=sock, max_queue=1, max_size=None)
                conns.append(ws)
                await ws.send(json.dumps({"type": "hello", "encoding": "json", "fps": FPS}))
                await asyncio.wait_for(ws.recv(), 10)
                await ws.send(json.dumps({"type": "subscribe", "avatars": [f"r{k}.{i}" for i in range(per)]}))
            opened = time.monotonic()
            still = n
            while time.monotonic() < until:
                await asyncio.sleep(min(1.0, max(0.0, until - time.monotonic())))
                rss.append(ctx.service.rss_kb() or 0)
                with contextlib.suppress(httpx.HTTPError):
                    now_open = max(0, (await readyz(http))["stream"]["connections"] - before)
                    closed_at += [time.monotonic() - opened] * max(0, still - now_open)
                    still = min(still, now_open)
        codes = await asyncio.gather(*(drain(ws, 3.0) for ws in conns))
    finally:
        for ws in conns:
            ws.transport.abort()
    facts: dict[str, Any] = {
        "clients": n,
        "ids": per,
        "closed_by_server": len(closed_at),
        "closed_at_s": [round(t, 1) for t in closed_at],
        "close_codes": dict(Counter(str(c) for c in codes)),
        "rss_start_kb": rss[0],
        "rss_peak_kb": max(rss),
    }
    when = f" at {', '.join(f'{t:.0f}' for t in sorted(set(facts['closed_at_s'])))} s" if closed_at else ""
    facts["notes"] = (
        f"{n} x {per} ids; server closed {len(closed_at)}/{n}{when} (send timeout {ctx.scale.send_timeout_s:g} s); "
        f"close codes {counts(facts['close_codes'])}; RSS {mb(rss[0])} -> peak {mb(max(rss))} "
        f"(+{mb(max(rss) - rss[0])})"
    )
    return facts


async def drain(ws: ClientConnection, seconds: float) -> int | str:
    """Read what `ws` has until the server's close (its code; 1006 when the TCP connection ended without one)
    or `seconds` ("open": the server still streams to it)."""
    deadline = time.monotonic() + seconds
    with contextlib.suppress(TimeoutError):
        while (left := deadline - time.monotonic()) > 0:
            try:
                await asyncio.wait_for(ws.recv(decode=False), left)
            except ConnectionClosed as e:
                return e.rcvd.code if e.rcvd else 1006
    return "open"


async def silent(ctx: Context, until: float) -> dict[str, Any]:
    """Fill the connection limit (less the probe) with sockets that complete the handshake and never send a
    hello, then time a keyed client from its first try to `ready`, retrying each 1013 for READY_RETRY_S."""
    url = ctx.service.ws_url
    n = ctx.scale.silent_limit - 1
    socks: list[ClientConnection] = []
    closes: list[tuple[float, int | None]] = []
    watchers: list[asyncio.Task[None]] = []
    gate = asyncio.Semaphore(50)
    errors: Counter[str] = Counter()

    async def watch(ws: ClientConnection, opened: float) -> None:
        with contextlib.suppress(ConnectionClosed):
            await ws.recv()  # a silent socket gets no message: the first event is its close
        await ws.wait_closed()
        closes.append((time.monotonic() - opened, ws.close_code))

    async def open_one() -> None:
        async with gate:
            try:
                ws = await ws_client(url)
            except (OSError, TimeoutError, InvalidHandshake) as e:
                errors[type(e).__name__] += 1
                return
            socks.append(ws)
            watchers.append(asyncio.ensure_future(watch(ws, time.monotonic())))

    attempts: Counter[str] = Counter()
    ready_s: float | None = None
    try:
        await asyncio.gather(*(open_one() for _ in range(n)))
        started = time.monotonic()
        while ready_s is None and (left := started + READY_RETRY_S - time.monotonic()) > 0:
            try:
                async with ws_client(url, open_timeout=left) as ws:
                    await ws.send(json.dumps({"type": "hello", "key": READ_KEY, "encoding": "json"}))
                    reply = json.loads(await asyncio.wait_for(ws.recv(), left))
                    if reply.get("type") == "ready":
                        ready_s = time.monotonic() - started
                    else:
                        attempts[str(reply.get("error", reply.get("type")))] += 1
            except ConnectionClosed as e:
                attempts[str(e.rcvd.code if e.rcvd else 1006)] += 1
                await asyncio.sleep(0.1)
            except (OSError, TimeoutError, InvalidHandshake) as e:
                attempts[type(e).__name__] += 1
                await asyncio.sleep(0.1)
        await asyncio.sleep(max(0.0, until - time.monotonic()))  # the silent ones stay as long as the server lets them
    finally:
        for task in watchers:
            task.cancel()
        for ws in socks:
            ws.transport.abort()
        await asyncio.gather(*watchers, return_exceptions=True)
    bound = ctx.scale.hello_timeout_s + 1
    codes = Counter(str(code) for _, code in closes)
    facts: dict[str, Any] = {
        "silent": n,
        "opened": len(socks),
        "open_errors": dict(errors),
        "ready_s": ready_s,
        "ready_bound_s": bound,
        "attempts": dict(attempts),
        "silent_closed": len(closes),
        "silent_close_codes": dict(codes),
        "silent_closed_median_s": statistics.median(t for t, _ in closes) if closes else None,
    }
    if ready_s is None:
        ready = f"NO ready in {READY_RETRY_S:g} s"
    else:
        ready = f"ready in {ready_s:.1f} s ({'within' if ready_s <= bound else 'OVER'} hello timeout + 1 = {bound:g} s)"
    notes = [f"{len(socks)}/{n} silent open (limit {ctx.scale.silent_limit})", ready]
    notes.append(f"before it: {counts(attempts)}")
    silent_note = f"silent closed {len(closes)}/{len(socks)} ({counts(codes)})"
    if closes:
        silent_note += f", median {facts['silent_closed_median_s']:.1f} s after opening"
    notes.append(silent_note)
    if errors:
        notes.append(f"open errors {counts(errors)}")
    facts["notes"] = "; ".join(notes)
    return facts


# The fuzzer's valid messages, one of each kind (docs/streaming.md), and the values its mutations put in.
VALID: dict[str, dict[str, Any]] = {
    "hello": {"type": "hello", "fps": FPS, "encoding": "json", "changes_only": False, "push": True},
    "subscribe": {"type": "subscribe", "avatars": ["fuzz-a", "fuzz-b"]},
    "unsubscribe": {"type": "unsubscribe", "avatars": ["fuzz-a"]},
    "play": {
        "type": "play",
        "flow": {
            "left": [{"t": 0, "emotion": {"keyword": "happy"}}, {"t": 1, "emotion": {"vad": [0.1, 0.2, 0.3]}}],
            "bias": [{"t": 0, "value": 0.1}],
        },
        "loop": True,
        "transition_s": 0.2,
        "ease": "smooth",
    },
    "set": {"type": "set", "target": {"left": {"keyword": "sad"}, "bias": 0.1, "transition_s": 0.3}},
    "ping": {"type": "ping"},
}
HOSTILE: list[Any] = [
    None,
    True,
    0,
    -1,
    1.5,
    1e308,
    -1e308,
    2**64,
    float("nan"),  # json.dumps writes NaN and Infinity, which are not JSON: a parser must refuse them cleanly
    float("inf"),
    "",
    "x" * 1000,
    "\ud800",
    "self",
    [],
    {},
    [None],
    {"": None},
    [[[[]]]],
]
DEPTHS = (900, 1000, 1024, 5000, 10000)


@dataclass(frozen=True)
class Hostile:
    kind: str  # type, depth, malformed, mutation
    payload: str | bytes
    first: bool = False  # sent as a connection's first message, in place of the hello


def mutate(rng: random.Random, message: dict[str, Any]) -> str:
    """`message` with one value somewhere in it (its `type` too) replaced by a value of another type, or a key
    dropped, or an unknown key added."""
    doc = copy.deepcopy(message)
    slots: list[tuple[Any, Any]] = []

    def walk(node: Any) -> None:
        items = node.items() if isinstance(node, dict) else enumerate(node) if isinstance(node, list) else ()
        for key, value in items:
            slots.append((node, key))
            walk(value)

    walk(doc)
    parent, key = rng.choice(slots)
    roll = rng.random()
    if roll < 0.1 and isinstance(parent, dict):
        del parent[key]
    elif roll < 0.15:
        doc[rng.choice(["extra", "__proto__", "avatars" if "avatars" not in doc else "flow"])] = rng.choice(HOSTILE)
    else:
        parent[key] = rng.choice([v for v in HOSTILE if type(v) is not type(parent[key])])
    return json.dumps(doc)


def hostile_messages(mutations: int, seed: int = 1) -> list[Hostile]:
    rng = random.Random(seed)
    out = [Hostile("type", json.dumps({"type": t})) for t in (["hello"], {"hello": 1}, 1, None)]
    out += [Hostile("type", text) for text in ("[]", "1", "null", '"hello"')]  # not an object at all
    for depth in DEPTHS:
        lists = "[" * depth + "]" * depth
        out.append(Hostile("depth", '{"type":"subscribe","avatars":' + lists + "}"))
        out.append(Hostile("depth", lists, first=True))
        out.append(Hostile("depth", '{"a":' * depth + "1" + "}" * depth))
    out += [Hostile("malformed", '{"type": "ping"'), Hostile("malformed", b"\x00binary")]
    kinds = list(VALID)
    for i in range(mutations):
        kind = kinds[i % len(kinds)]
        out.append(Hostile("mutation", mutate(rng, VALID[kind]), first=kind == "hello"))
    return out


class FuzzConnection:
    """One fuzz connection and the task reading it: replies counted by type (errors by code), and the close."""

    def __init__(self, ws: ClientConnection, replies: Counter[str]) -> None:
        self.ws = ws
        self.replies = replies
        self.used = False  # a message of the fuzz was sent on it
        self.ours = False  # we closed it ourselves (to start a hello-less one): not counted as the server's
        self.ready = asyncio.get_running_loop().create_future()
        self.reader = asyncio.ensure_future(self._read())

    async def _read(self) -> None:
        with contextlib.suppress(ConnectionClosed):
            async for message in self.ws:
                if isinstance(message, bytes):
                    self.replies["binary frame"] += 1
                    continue
                with contextlib.suppress(ValueError):
                    doc = json.loads(message)
                    kind = doc.get("type")
                    self.replies[f"error {doc.get('error')}" if kind == "error" else str(kind)] += 1
                    if kind == "ready" and not self.ready.done():
                        self.ready.set_result(None)

    @property
    def closed(self) -> bool:
        return self.reader.done()

    def code(self) -> int | None:
        return self.ws.close_code


async def fuzz(ctx: Context, until: float) -> dict[str, Any]:
    """Hostile messages, paced to fill the window at most FUZZ_RATE a second, on connections that each start
    with a valid hello (unless the message replaces it); a connection the server closes is replaced."""
    messages = hostile_messages(ctx.scale.fuzz_mutations)
    interval = max(1 / FUZZ_RATE, (until - time.monotonic()) / len(messages))
    deadline = until + AFTER_S
    replies: Counter[str] = Counter()
    closes: Counter[str] = Counter()
    closed_by: dict[str, Counter[str]] = {}  # close code -> the kinds of message that preceded it
    connects = sent = 0
    conn: FuzzConnection | None = None

    async def retire(c: FuzzConnection, ours: bool) -> None:
        if ours:
            c.ours = True
            await c.ws.close()
        with contextlib.suppress(TimeoutError):
            await asyncio.wait_for(asyncio.shield(c.reader), 5)

    async def settle(c: FuzzConnection, last: Hostile | None) -> None:
        """Count `c`'s close if the server closed it."""
        if c.closed and not c.ours:
            code = str(c.code())
            closes[code] += 1
            if last is not None:
                closed_by.setdefault(code, Counter())[last.kind] += 1

    last: Hostile | None = None
    try:
        for message in messages:
            if time.monotonic() > deadline:
                break
            if conn is not None and conn.closed:
                await settle(conn, last)
                conn = None
            # A first message needs a connection that has said nothing; any other one, a session that is ready
            # (a mutated hello may have left none): else this connection is done with, and a fresh one opens.
            if conn is not None and conn.used and (message.first or not conn.ready.done()):
                await retire(conn, ours=True)
                conn = None
            if conn is None:
                try:
                    conn = FuzzConnection(await ws_client(ctx.service.ws_url, max_size=None), replies)
                except (OSError, TimeoutError, InvalidHandshake) as e:
                    replies[f"connect failed {type(e).__name__}"] += 1
                    await asyncio.sleep(0.5)
                    continue
                connects += 1
                if not message.first:
                    with contextlib.suppress(ConnectionClosed, TimeoutError):
                        await conn.ws.send(json.dumps(VALID["hello"]))
                        await asyncio.wait_for(asyncio.shield(conn.ready), 5)
            try:
                await conn.ws.send(message.payload)
                conn.used = True
                sent += 1
                last = message
            except ConnectionClosed:
                pass
            await asyncio.sleep(interval)
        if conn is not None:
            await asyncio.sleep(0.5)  # the last message's answer, or its close
            if conn.closed:
                await settle(conn, last)
            else:
                await retire(conn, ours=True)
    finally:
        if conn is not None:
            conn.ws.transport.abort()
    facts: dict[str, Any] = {
        "messages": len(messages),
        "sent": sent,
        "connects": connects,
        "closes": dict(closes),
        "closed_after": {code: dict(kinds) for code, kinds in closed_by.items()},
        "replies": dict(replies),
        "close_1011": closes.get("1011", 0),
    }
    unknown = sorted(c for c in closes if not c.isdigit() or int(c) not in CLOSE_CODES)
    by_code = [f"{code}x{n} (after {counts(closed_by.get(code, {}))})" for code, n in sorted(closes.items())]
    notes = [
        f"{sent}/{len(messages)} sent on {connects} connections",
        f"closes {', '.join(by_code) or 'none'}",
        f"1011 x{facts['close_1011']}",
        f"errors {sum(v for k, v in replies.items() if k.startswith('error'))}",
    ]
    if unknown:
        notes.append(f"unlisted close codes {', '.join(unknown)}")
    facts["notes"] = "; ".join(notes)
    return facts


async def put_probe(ctx: Context) -> dict[str, Any]:
    """The probe's avatar, written before the quiet window: what Redis keeps of it is read after the attack."""
    async with http_client(ctx.service.url) as http:
        r = await http.put("/v1/avatars/probe", json={"left": {"keyword": "happy"}, "transition_s": 0})
        r.raise_for_status()
        return {"rev": r.json().get("rev")}


def redis_kill(aof: bool) -> Callable[[Context, float], Awaitable[dict[str, Any]]]:
    async def run(ctx: Context, until: float) -> dict[str, Any]:
        """kill -9 redis-server a second into the window, start it again (same port, same directory) 2 s later;
        meanwhile /readyz every 0.2 s and a PUT every 0.25 s, until the window ends and both have recovered."""
        assert ctx.redis is not None
        redis = ctx.redis
        states: list[str] = []
        puts: list[str] = []
        done = asyncio.Event()

        def note(seen: list[str], value: str) -> None:
            if not seen or seen[-1] != value:
                seen.append(value)

        async def poll_ready(http: httpx.AsyncClient) -> None:
            while not done.is_set():
                try:
                    r = await http.get("/readyz")
                    note(states, str(r.json().get("status", r.status_code)))
                except (httpx.HTTPError, ValueError) as e:
                    note(states, type(e).__name__)
                await asyncio.sleep(0.2)

        async def poll_put(http: httpx.AsyncClient) -> None:
            while not done.is_set():
                try:
                    body = {"left": {"keyword": "sad"}, "transition_s": 0}
                    note(puts, str((await http.put("/v1/avatars/soak-writer", json=body)).status_code))
                except httpx.HTTPError as e:
                    note(puts, type(e).__name__)
                await asyncio.sleep(0.25)

        started = time.monotonic()
        async with http_client(ctx.service.url, timeout=5) as http:
            pollers = [asyncio.ensure_future(poll_ready(http)), asyncio.ensure_future(poll_put(http))]
            try:
                await asyncio.sleep(1.0)
                await asyncio.to_thread(redis.kill)
                killed = time.monotonic()
                await asyncio.sleep(2.0)
                await asyncio.to_thread(redis.start)
                restarted = time.monotonic()
                bound = max(until, restarted + AFTER_S)
                while time.monotonic() < until or (
                    time.monotonic() < bound and not (states[-1:] == ["ready"] and puts[-1:] == ["200"])
                ):
                    await asyncio.sleep(0.1)
                recovered = time.monotonic() - restarted if states[-1:] == ["ready"] and puts[-1:] == ["200"] else None
            finally:
                done.set()
                for task in pollers:
                    task.cancel()
                await asyncio.gather(*pollers, return_exceptions=True)
            r = await http.get("/v1/avatars/probe")
            rev_after = r.json().get("rev") if r.status_code == 200 else f"http {r.status_code}"
        rev_before = ctx.prepared.get("rev")
        kept = "kept" if rev_after == rev_before else "lost" if rev_after == "http 404" else f"rev {rev_after}"
        refused = "503" in puts and puts.index("503") > 0 and "200" in puts[puts.index("503") :]
        facts: dict[str, Any] = {
            "aof": aof,
            "readyz": states,
            "puts": puts,
            "put_503_then_200": refused,
            "killed_at_s": killed - started,
            "down_s": restarted - killed,
            "recovered_s": recovered,
            "probe_rev_before": rev_before,
            "probe_rev_after": rev_after,
            "probe_avatar": kept,
        }
        facts["notes"] = "; ".join(
            [
                f"readyz {'>'.join(states)}",
                f"PUT {'>'.join(puts)} (503 then 200: {'yes' if refused else 'NO'})",
                f"recovered {recovered:.1f} s after restart" if recovered is not None else "NOT recovered",
                f"probe avatar {kept} after the restart",
            ]
        )
        return facts

    return run


def setting(name: str, value: float) -> dict[str, str]:
    """The variable of Settings field `name` set to `value`, unless that is the default: an attack at the
    defaults then shares the server of the attack before it instead of restarting it."""
    return {} if value == DEFAULTS[name] else {f"ASYMFACE_{name.upper()}": f"{value:g}"}


def attacks(scale: Scale, window: float) -> list[Attack]:
    send = setting("ws_send_timeout_s", scale.send_timeout_s)
    hello = setting("ws_hello_timeout_s", scale.hello_timeout_s)
    backoff = setting("hub_reconnect_max_s", scale.reconnect_max_s)
    keys = {"ASYMFACE_API_KEYS": f"read:{READ_KEY},write:{WRITE_KEY}"}
    limit = {"ASYMFACE_WS_MAX_CONNECTIONS": str(scale.silent_limit)}
    # 1 s up, 2 s down, the hub's longest backoff, 1 s to reload
    redis: dict[str, Any] = {
        "env": backoff,
        "window": max(window, 1.0 + 2.0 + scale.reconnect_max_s + 1.0),
        "prepare": put_probe,
    }
    return [
        Attack("render", "render, maximal", renders(1)),
        Attack("render4", "render, 4 at once", renders(4)),
        Attack("subscribe", f"subscribe {scale.subscribe_ids:,} ids", subscribe_many),
        Attack("moving", f"binary {scale.subscribe_ids:,} moving", subscribe_moving, prepare=write_moving),
        Attack(
            "nonreaders",
            f"{scale.nonreaders} non-readers x {scale.nonreader_ids:,}",
            nonreaders,
            env=send,
            window=max(window, scale.send_timeout_s + 5),
        ),
        Attack(
            "silent",
            f"{scale.silent_limit - 1} silent sockets",
            silent,
            env={**keys, **limit, **hello},
            window=max(window, scale.hello_timeout_s + 3),
            key=READ_KEY,
        ),
        Attack("fuzz", "fuzz", fuzz),
        Attack("redis", "redis kill -9, no AOF", redis_kill(False), **redis, redis_aof=False),
        Attack("redis", "redis kill -9, AOF", redis_kill(True), **redis, redis_aof=True),
    ]


# --- the run ------------------------------------------------------------------------------------------------


@dataclass
class Row:
    label: str
    server: str = "-"  # which server (the RSS lines' #N): a new number is a restart for other settings
    window: float = 0.0
    quiet: dict[str, Any] = field(default_factory=dict)
    attack: dict[str, Any] = field(default_factory=dict)
    facts: dict[str, Any] = field(default_factory=dict)
    tracebacks: int = 0
    verdict: str = "ERROR"
    notes: str = ""


class Soak:
    """Every process of the run, so that close() stops them all whatever happened."""

    def __init__(self, scale: Scale, logs: Path) -> None:
        self.scale = scale
        self.logs = logs
        self.service: Server | None = None
        self.redis: RedisServer | None = None
        self.probe: Probe | None = None
        self.rss = RssLog()
        self.servers = 0

    def ensure(self, env: dict[str, str]) -> Server:
        """The server with `env`, restarted only when its settings differ (or it died)."""
        if self.service is not None and self.service.variables == env and self.service.alive():
            return self.service
        if self.service is not None:
            self.rss.sample()
            self.service.stop()
            self.service = None
        self.servers += 1
        self.service = Server(env, self.logs, self.servers)
        self.service.start()
        self.rss.service = self.service
        self.rss.sample()
        return self.service

    async def run_one(self, attack: Attack, window: float) -> Row:
        row = Row(attack.label, window=window)
        if attack.redis_aof is not None:
            if shutil.which("redis-server") is None:
                return Row(attack.label, verdict="SKIP", notes="redis-server is not on PATH")
            old = self.redis
            # Its own directory: an AOF run's files are that server's alone.
            self.redis = RedisServer(Path(tempfile.mkdtemp(prefix="redis-", dir=self.logs)), aof=attack.redis_aof)
            self.redis.start_timeout_s = START_TIMEOUT_S
            self.redis.start()
            env = {**attack.env, "ASYMFACE_REDIS_URL": self.redis.url, "ASYMFACE_REDIS_PREFIX": "soak"}
            service = self.ensure(env)
            if old is not None:
                old.stop()
        else:
            service = self.ensure(attack.env)
        row.server = service.label.split()[0]
        assert self.probe is not None
        self.probe.target(service, attack.key)
        ctx = Context(service, self.scale, self.redis)
        if attack.prepare is not None:
            ctx.prepared = await attack.prepare(ctx)
        t0 = time.monotonic()
        await asyncio.sleep(window)
        quiet = (t0, time.monotonic())
        offset = service.log_size()
        t0 = time.monotonic()
        row.facts = await attack.run(ctx, t0 + window)
        row.quiet = self.probe.window(*quiet)
        row.attack = self.probe.window(t0, t0 + window)
        row.tracebacks = service.tracebacks_since(offset)
        row.facts["tracebacks"] = row.tracebacks
        passed = row.attack["worst_gap_ms"] <= row.quiet["worst_gap_ms"] + SLACK_MS
        row.verdict = "PASS" if passed else "FAIL"
        row.notes = row.facts.pop("notes")
        if not service.alive():
            code = service.proc.poll() if service.proc is not None else None
            row.facts["server_down"] = True
            row.notes += "; SERVER DOWN after the attack" + (f" (exit {code})" if code is not None else "")
        return row

    async def run(self, chosen: list[Attack], window: float) -> list[Row]:
        self.probe = Probe()
        rows = []
        for attack in chosen:
            try:
                rows.append(await self.run_one(attack, max(window, attack.window)))
            except Exception as e:  # the harness broke on this attack: say so in its row, go on with the next
                rows.append(Row(attack.label, verdict="ERROR", notes=f"{type(e).__name__}: {e}"))
        return rows

    def close(self) -> None:
        self.rss.sample()
        self.rss.close()
        for stop in (
            self.probe.close if self.probe else None,
            self.service.stop if self.service else None,
            self.redis.stop if self.redis else None,
        ):
            if stop is not None:
                with contextlib.suppress(Exception):
                    stop()


def table(rows: list[Row]) -> list[str]:
    head = ["attack", "server", "window s", "quiet worst ms", "attack worst ms", "delta ms", "verdict", "frames q/a"]
    head += ["probe drops", "tracebacks", "notes"]
    lines = []
    for r in rows:
        if r.quiet:
            q, a = r.quiet["worst_gap_ms"], r.attack["worst_gap_ms"]
            drops = r.quiet["drops"] + r.attack["drops"]
            cells = [f"{q:.0f}", f"{a:.0f}", f"{a - q:+.0f}", r.verdict, f"{r.quiet['frames']}/{r.attack['frames']}"]
            cells += [str(len(drops)) + (f" ({counts(Counter(str(d) for d in drops))})" if drops else "")]
            cells += [str(r.tracebacks)]
        else:
            cells = ["-", "-", "-", r.verdict, "-", "-", "-"]
        lines.append([r.label, r.server, f"{r.window:g}" if r.window else "-", *cells, r.notes])
    widths = [max(len(row[i]) for row in [head, *lines]) for i in range(len(head) - 1)]

    def text(row: list[str]) -> str:
        left = (0, 1, 6)  # attack, server, verdict; the figures align right
        cells = [c.ljust(w) if i in left else c.rjust(w) for i, (c, w) in enumerate(zip(row, widths, strict=False))]
        return "| " + " | ".join([*cells, row[-1]]) + " |"

    rule = "|" + "|".join("-" * (w + 2) for w in widths) + "|" + "-" * (len(head[-1]) + 2) + "|"
    return [text(head), rule, *(text(row) for row in lines)]


@contextlib.contextmanager
def log_dir(path: str | None) -> Iterator[Path]:
    if path:
        Path(path).mkdir(parents=True, exist_ok=True)
        yield Path(path)
        return
    with tempfile.TemporaryDirectory(prefix="soak-") as tmp:
        yield Path(tmp)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--short", action="store_true", help="smaller attacks, W = 3 s, shorter server timeouts")
    names = ("render", "render4", "subscribe", "moving", "nonreaders", "silent", "fuzz", "redis")
    p.add_argument("--only", help=f"comma-separated attacks: {', '.join(names)}")
    p.add_argument("--window", type=float, help="W, seconds (default 10, or 3 with --short)")
    p.add_argument("--json", help="also write every row, its facts included, to this file")
    p.add_argument("--logs", help="keep the servers' and redis' logs in this directory (default: a temporary one)")
    p.add_argument("--probe", action="store_true", help=argparse.SUPPRESS)  # the probe process itself
    args = p.parse_args(argv)
    if args.probe:
        with contextlib.suppress(KeyboardInterrupt), client_runner() as runner:  # a Ctrl-C reaches it too
            runner.run(probe_process())
        return 0
    scale = SHORT if args.short else FULL
    window = args.window or scale.window
    chosen = attacks(scale, window)
    if args.only:
        wanted = args.only.split(",")
        if unknown := sorted(set(wanted) - set(names)):
            p.error(f"unknown attack {', '.join(unknown)} (choose from {', '.join(names)})")
        chosen = [a for a in chosen if a.name in wanted]
    print(f"soak: {len(chosen)} attacks, W = {window:g} s, PASS when attack worst <= quiet worst + {SLACK_MS:g} ms")
    started = time.monotonic()
    with log_dir(args.logs) as logs:
        soak = Soak(scale, logs)
        try:
            with client_runner() as runner:
                rows = runner.run(soak.run(chosen, window))
        except KeyboardInterrupt:
            print("soak: interrupted; every process it started is stopped")
            return 130
        finally:
            soak.close()
        for line in table(rows):
            print(line)
        for line in soak.rss.lines():
            print(line)
        if args.logs:
            print(f"logs in {logs}")
    verdicts = Counter(r.verdict for r in rows)
    if args.json:
        doc = [{k: v for k, v in r.__dict__.items()} for r in rows]
        Path(args.json).write_text(json.dumps(doc, indent=2, default=str) + "\n")
    print(f"({time.monotonic() - started:.0f} s)")
    tail = "".join(f", {verdicts[v]} {w}" for v, w in (("SKIP", "skipped"), ("ERROR", "broke")) if verdicts[v])
    print(f"soak: {verdicts['PASS']} passed, {verdicts['FAIL']} failed{tail}")
    return 1 if verdicts["ERROR"] else 0


if __name__ == "__main__":
    raise SystemExit(main())
