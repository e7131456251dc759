"""`make bench`: the HTTP hot paths as ratios against their baselines, measured in alternation in one run.

- polls and single faces (POST and GET /v1/face, GET /v1/avatars/{id}): req/s / a bare FastAPI GET's;
- a batch (POST /v1/faces, 1,000 faces): faces/s / single POST /v1/face req/s;
- bulk writes (PUT /v1/avatars, 20,000 avatars): avatars/s / req/s of single PUT /v1/avatars/{id} of different
  bodies, on the memory hub and, when redis-server is on PATH, on the Redis hub.

Only the harness lives here (servers, load generator, report); the reference apps are in baseline.py.
Absolute req/s depend on the machine and on what else runs on it, so the figures that mean something
are the ratios, each target measured in alternation with the baseline under the same uvicorn settings.
Never used by the tests: timings belong here, not in pass/fail checks.
"""

from __future__ import annotations

import argparse
import asyncio
import contextlib
import dataclasses
import importlib.metadata
import itertools
import json
import os
import platform
import shutil
import socket
import statistics
import subprocess
import sys
import tempfile
import time
import urllib.request
from collections.abc import Iterator
from dataclasses import asdict, dataclass, field
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))  # tests.support: the one free port and bounded wait, shared with the tests

from tests.support import free_port, wait_for  # noqa: E402

BENCH = ROOT / "bench"
RESULTS = BENCH / "results" / "latest.json"
HOST = "127.0.0.1"
#: The same flags for every server, so the apps are the only difference between targets.
UVICORN_ARGS = (
    *("--workers", "1", "--loop", "uvloop", "--http", "httptools"),
    *("--no-access-log", "--log-level", "warning"),
)
READY_TIMEOUT = 30.0  # seconds for a server to answer its first request, import time included
BATCH_FACES = 1_000
BULK_AVATARS = 20_000
DISTRIBUTIONS = (
    "fastapi",
    "starlette",
    "pydantic",
    "pydantic-core",
    "uvicorn",
    "uvloop",
    "httptools",
    "numpy",
    "orjson",
)
# No proxy for loopback requests, whatever http_proxy says.
_OPENER = urllib.request.build_opener(urllib.request.ProxyHandler({}))
POST_BODY = b'{"left":{"keyword":"neutral"},"right":{"keyword":"happy"},"bias":-0.3}'
AVATAR_BODY = b'{"left":{"keyword":"sad"},"right":{"keyword":"happy"},"transition_s":0}'
#: An avatar still moving an hour later: each poll computes its face (nothing kept for a resting avatar).
MOVING_BODY = b'{"left":{"keyword":"sad"},"right":{"keyword":"happy"},"transition_s":3600}'
DISTINCT = 20_000  # distinct requests of the "-new" targets: more than api/fast.Memo keeps
DISTINCT_POST = b'{"left":{"keyword":"neutral"},"right":{"keyword":"happy"},"bias":-0.{n}}'
#: A write whose body no earlier request had (past the fast path's memo of bodies): each one compiled.
DISTINCT_PUT = b'{"left":{"vad":[-0.{n},0.2,0.1]},"right":{"keyword":"happy"},"transition_s":0}'


def _batch_body() -> bytes:
    faces = [{"left": {"vad": [round(i / BATCH_FACES - 0.5, 3), 0.2, -0.1]}, "bias": 0.1} for i in range(BATCH_FACES)]
    return json.dumps({"faces": faces}, separators=(",", ":")).encode()


def _bulk_body() -> bytes:
    """BULK_AVATARS avatars, each with a body of DISTINCT_PUT's (all different, as text-derived VADs are)."""
    avatars = {f"b{i}": json.loads(DISTINCT_PUT.replace(b"{n}", b"%05d" % i)) for i in range(BULK_AVATARS)}
    return json.dumps({"avatars": avatars}, separators=(",", ":")).encode()


@dataclass(frozen=True)
class Server:
    name: str
    app: str  # uvicorn's import string
    app_dir: Path  # put first on sys.path, so the working tree is measured, installed or not
    ready_path: str
    factory: bool = False
    redis: bool = False  # started with ASYMFACE_REDIS_URL set to the run's redis-server


@dataclass(frozen=True)
class Target:
    name: str
    label: str
    server: str
    method: str
    path: str
    body: bytes = b""
    items: int = 1  # faces or avatars per request: the figure is items/s
    per: str = "baseline"  # the target whose rate this one's is divided by, in the same round
    goal: float | None = None  # the goal for that ratio (bench/README.md)
    connections: int | None = None  # overrides --connections (big bodies need few)
    min_seconds: float = 0.0  # a floor on --seconds: enough for a target whose requests take ~0.5 s each
    setup: bytes = b""  # a PUT body for the path, sent once before the run (an avatar for GET to poll)
    #: > 0: "{n}" in the path and the body becomes n, 0 to distinct - 1 in turn, zero-padded to five digits,
    #: so that no request repeats within a cycle: the figure of a route's compute, not of its memo
    distinct: int = 0

    def requests(self) -> list[tuple[str, bytes]]:
        """The (path, body) pairs sent in turn: one, or `distinct` of them."""
        if not self.distinct:
            return [(self.path, self.body)]
        return [
            (self.path.replace("{n}", f"{n:05d}"), self.body.replace(b"{n}", b"%05d" % n)) for n in range(self.distinct)
        ]


SERVERS = {
    s.name: s
    for s in (
        Server("fastapi", "baseline:app", BENCH, "/"),
        Server("raw", "baseline:raw", BENCH, "/"),
        Server("asymface", "asymface.api.app:factory", ROOT / "service", "/readyz", factory=True),
        Server("asymface-redis", "asymface.api.app:factory", ROOT / "service", "/readyz", factory=True, redis=True),
    )
}
BASELINE = "baseline"
BULK_BODY = _bulk_body()  # ~1.2 MB of JSON, built once for both hubs' targets


def _bulk_put(name: str, label: str, server: str, *, per: str) -> Target:
    """PUT /v1/avatars of BULK_AVATARS avatars on `server`, its avatars/s over `per`'s single PUTs."""
    return Target(
        name,
        label,
        server,
        "PUT",
        "/v1/avatars",
        BULK_BODY,
        items=BULK_AVATARS,
        per=per,
        goal=25.0,
        connections=2,
        min_seconds=10.0,
    )


def _new_put(name: str, label: str, server: str) -> Target:
    """Single PUTs on `server`, each of another of DISTINCT bodies (past the fast path's memo of bodies)."""
    return Target(name, label, server, "PUT", "/v1/avatars/one", DISTINCT_PUT, distinct=DISTINCT)


TARGETS = {
    t.name: t
    for t in (
        Target(BASELINE, "bare FastAPI GET /", "fastapi", "GET", "/"),
        Target("post-face", "POST /v1/face", "asymface", "POST", "/v1/face", POST_BODY, goal=1.2),
        Target("get-face", "GET /v1/face?...", "asymface", "GET", "/v1/face?left=sad&right=happy&bias=0.2", goal=1.2),
        Target(
            "get-avatar", "GET /v1/avatars/{id}", "asymface", "GET", "/v1/avatars/poll", goal=1.2, setup=AVATAR_BODY
        ),
        # The same routes with every request new (past their memos: a face computed each time), no goal.
        Target(
            "post-face-new", "POST /v1/face, each new", "asymface", "POST", "/v1/face", DISTINCT_POST, distinct=DISTINCT
        ),
        Target(
            "get-face-new",
            "GET /v1/face, each new",
            "asymface",
            "GET",
            "/v1/face?left=sad&right=happy&bias=0.{n}",
            distinct=DISTINCT,
        ),
        Target(
            "get-avatar-moving",
            "GET /v1/avatars/{id}, moving",
            "asymface",
            "GET",
            "/v1/avatars/moving",
            setup=MOVING_BODY,
        ),
        Target("raw-asgi", "raw ASGI GET /", "raw", "GET", "/"),
        Target(
            "faces-batch",
            f"POST /v1/faces x{BATCH_FACES:,}",
            "asymface",
            "POST",
            "/v1/faces",
            _batch_body(),
            items=BATCH_FACES,
            per="post-face-new",  # 1,000 different faces against single requests of different faces
            goal=25.0,
            connections=8,
        ),
        Target("put-one", "PUT /v1/avatars/{id}", "asymface", "PUT", "/v1/avatars/one", AVATAR_BODY),
        # The bulk's avatars are all different, so it is divided by single PUTs of different bodies (as the
        # batch is by post-face-new): 20,000 single writes of those bodies would get nothing from the memo.
        _new_put("put-one-new", "PUT /v1/avatars/{id}, each new", "asymface"),
        _bulk_put("put-bulk", f"PUT /v1/avatars x{BULK_AVATARS:,}", "asymface", per="put-one-new"),
        _new_put("put-one-redis-new", "PUT one, Redis hub, each new", "asymface-redis"),
        _bulk_put("put-bulk-redis", f"PUT x{BULK_AVATARS:,}, Redis hub", "asymface-redis", per="put-one-redis-new"),
    )
}
REDIS_TARGETS = {name for name, t in TARGETS.items() if SERVERS[t.server].redis}


@dataclass
class Sample:
    """One timed run of the load generator against one target."""

    requests: int  # 2xx responses completed within the duration
    seconds: float
    errors: int  # non-2xx responses, socket errors and timeouts
    p50_ms: float | None = None
    p99_ms: float | None = None
    server_cpu_s: float | None = None  # CPU time the server process used during the run (Linux)
    items: int = 1  # faces or avatars per request

    @property
    def rps(self) -> float:
        return self.requests / self.seconds if self.seconds > 0 else 0.0

    @property
    def items_per_s(self) -> float:
        return self.rps * self.items

    @property
    def cpu_us(self) -> float | None:
        """Server CPU microseconds per request: unlike req/s, barely moved by other processes."""
        if self.server_cpu_s is None or not self.requests:
            return None
        return self.server_cpu_s / self.requests * 1e6


@dataclass
class Outcome:
    target: str
    label: str
    samples: list[Sample] = field(default_factory=list)

    def median(self, attr: str) -> float | None:
        values = [v for s in self.samples if (v := getattr(s, attr)) is not None]
        return statistics.median(values) if values else None

    def ratio(self, baseline: Outcome) -> float | None:
        """Median over rounds of this target's items/s (req/s for one item a request) over the baseline's req/s
        in the same round.

        Pairing each run with the baseline run of its own round cancels slow drifts of the machine
        (another process, CPU frequency) that a ratio of two medians would keep.
        """
        pairs = [s.items_per_s / b.rps for s, b in zip(self.samples, baseline.samples, strict=True) if b.rps > 0]
        return statistics.median(pairs) if pairs else None

    def cpu_ratio(self, baseline: Outcome) -> float | None:
        """The baseline's server CPU time per request over this target's per item, median over rounds (higher is
        faster)."""
        pairs = [
            b.cpu_us / (s.cpu_us / s.items)
            for s, b in zip(self.samples, baseline.samples, strict=True)
            if s.cpu_us is not None and b.cpu_us is not None and s.cpu_us > 0
        ]
        return statistics.median(pairs) if pairs else None


# ---------------------------------------------------------------------------------------------- servers


def cpu_seconds(pid: int) -> float | None:
    """CPU time (user + system) of process `pid` so far, from /proc; None where there is no /proc."""
    # schedstat: nanoseconds on CPU, finer than stat's clock ticks; per thread, so summed over the tasks (the
    # process's own file counts its main thread only, and batches and renders run in worker threads).
    try:
        tasks = list(Path(f"/proc/{pid}/task").iterdir())
    except OSError:
        return None
    total = 0
    for task in tasks:
        try:
            total += int((task / "schedstat").read_text().split()[0])
        except (OSError, ValueError, IndexError):
            continue  # a thread that ended meanwhile; its time is lost to this reading, a few ms at most
    return total / 1e9 if tasks else None


def _pin(cpus: set[int] | None) -> None:
    if cpus is not None:
        os.sched_setaffinity(0, cpus)


def start(
    server: Server, port: int, log: Path, cpus: set[int] | None, env: dict[str, str] | None = None
) -> subprocess.Popen[bytes]:
    cmd = [sys.executable, "-m", "uvicorn", server.app, "--app-dir", str(server.app_dir)]
    cmd += ["--factory"] if server.factory else []
    cmd += ["--host", HOST, "--port", str(port), *UVICORN_ARGS]
    with log.open("wb") as out:
        return subprocess.Popen(
            cmd,
            stdout=out,
            stderr=subprocess.STDOUT,
            stdin=subprocess.DEVNULL,
            cwd=ROOT,
            env={**os.environ, **(env or {})},
            preexec_fn=lambda: _pin(cpus),
        )


def start_redis(port: int, log: Path, cpus: set[int] | None) -> subprocess.Popen[bytes]:
    """redis-server without persistence on `port`, beside the servers (on their CPU: the hub's cost is theirs)."""
    cmd = [str(shutil.which("redis-server")), "--port", str(port), "--bind", HOST, "--save", "", "--appendonly", "no"]
    with log.open("wb") as out:
        return subprocess.Popen(
            cmd, stdout=out, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL, preexec_fn=lambda: _pin(cpus)
        )


def wait_ready(proc: subprocess.Popen[bytes], url: str, log: Path) -> None:
    deadline = time.monotonic() + READY_TIMEOUT
    while True:
        if proc.poll() is not None:
            raise SystemExit(f"bench: server exited with {proc.returncode} before answering {url}:\n{log.read_text()}")
        try:
            with _OPENER.open(url, timeout=1.0) as r:
                if r.status == 200:
                    return
        except OSError:
            pass
        if time.monotonic() > deadline:
            raise SystemExit(f"bench: {url} did not answer within {READY_TIMEOUT:g} s:\n{log.read_text()}")
        time.sleep(0.05)


def stop(procs: list[subprocess.Popen[bytes]]) -> None:
    for p in procs:
        if p.poll() is None:
            p.terminate()
    for p in procs:
        try:
            p.wait(timeout=10)
        except subprocess.TimeoutExpired:
            p.kill()
            p.wait()


def check(target: Target, base: str) -> None:
    """One request first: a target that answers 4xx would be measured as fast and wrong."""
    if target.setup:
        put = urllib.request.Request(base + target.path, data=target.setup, method="PUT")
        put.add_header("Content-Type", "application/json")
        with _OPENER.open(put, timeout=5.0) as r:
            r.read()
    path, body = target.requests()[-1]
    request = urllib.request.Request(base + path, data=body or None, method=target.method)
    if body:
        request.add_header("Content-Type", "application/json")
    try:
        with _OPENER.open(request, timeout=30.0) as r:
            json.loads(r.read())
    except Exception as exc:
        raise SystemExit(f"bench: {target.method} {target.path} does not answer 200 with JSON: {exc}") from exc


# ----------------------------------------------------------------------------------------- wrk


_WRK_DONE = """
done = function(summary, latency, requests)
  local e = summary.errors
  io.write(string.format(
    'BENCH {"requests":%d,"duration_us":%d,"p50_us":%.1f,"p99_us":%.1f,"errors":%d,"non_2xx":%d}\\n',
    summary.requests, summary.duration, latency:percentile(50), latency:percentile(99),
    e.connect + e.read + e.write + e.timeout, e.status))
end
"""


_WRK_DISTINCT = """
local n = -1
request = function()
  n = (n + 1) % {distinct}
  local v = string.format("%05d", n)
  local path = wrk.path:gsub("{{n}}", v)
  local body = wrk.body and (wrk.body:gsub("{{n}}", v)) or nil
  return wrk.format(nil, path, nil, body)
end
"""


def wrk_script(target: Target) -> str:
    lines = [f'wrk.method = "{target.method}"']
    if target.body:
        # A long bracket string: the JSON needs no escaping.
        lines += [f"wrk.body = [==[{target.body.decode()}]==]", 'wrk.headers["Content-Type"] = "application/json"']
    if target.distinct:
        lines.append(_WRK_DISTINCT.format(distinct=target.distinct))
    return "\n".join(lines) + "\n" + _WRK_DONE


def run_wrk(wrk: str, url: str, script: Path, seconds: float, connections: int, cpus: set[int] | None) -> Sample:
    cmd = [wrk, "-t1", f"-c{connections}", f"-d{max(1, round(seconds))}s", "--timeout", "30s", "--latency"]
    cmd += ["-s", str(script), url]
    out = subprocess.run(
        cmd, capture_output=True, text=True, timeout=seconds + 60, check=True, preexec_fn=lambda: _pin(cpus)
    ).stdout
    line = next((x for x in out.splitlines() if x.startswith("BENCH ")), None)
    if line is None:
        raise SystemExit(f"bench: could not read wrk's output:\n{out}")
    r = json.loads(line.removeprefix("BENCH "))
    # wrk counts non-2xx/3xx responses in `requests` too; they are not successful requests here.
    return Sample(
        requests=r["requests"] - r["non_2xx"],
        seconds=r["duration_us"] / 1e6,
        errors=r["errors"] + r["non_2xx"],
        p50_ms=r["p50_us"] / 1000,
        p99_ms=r["p99_us"] / 1000,
    )


# ---------------------------------------------------------------------------- Python fallback client


def http_requests(target: Target, port: int) -> list[bytes]:
    out = []
    for path, body in target.requests():
        head = f"{target.method} {path} HTTP/1.1\r\nHost: {HOST}:{port}\r\n"
        if body:
            head += f"Content-Type: application/json\r\nContent-Length: {len(body)}\r\n"
        out.append((head + "\r\n").encode() + body)
    return out


async def _connection(
    port: int, requests: list[bytes], deadline: float, latencies: list[float], errors: list[int]
) -> None:
    """One keep-alive connection sending `requests` in turn until `deadline`; only complete 2xx responses count."""
    try:
        reader, writer = await asyncio.open_connection(HOST, port)
    except OSError:
        errors.append(1)
        return
    try:
        turn = itertools.cycle(requests)
        while (start := time.perf_counter()) < deadline:
            writer.write(next(turn))
            head = await reader.readuntil(b"\r\n\r\n")
            at = head.lower().find(b"\r\ncontent-length:")
            if at < 0:  # every app here sends Content-Length; anything else is not HTTP we can count
                errors.append(1)
                return
            await reader.readexactly(int(head[at + 17 : head.index(b"\r\n", at + 2)]))
            end = time.perf_counter()
            if end > deadline:
                return
            if head[9:10] == b"2":
                latencies.append(end - start)
            else:
                errors.append(1)
    except (OSError, asyncio.IncompleteReadError, asyncio.LimitOverrunError):
        errors.append(1)
    finally:
        writer.close()


async def _load(port: int, requests: list[bytes], seconds: float, connections: int) -> Sample:
    latencies: list[float] = []
    errors: list[int] = []
    deadline = time.perf_counter() + seconds  # perf_counter: uvloop's loop.time() ticks in whole ms
    tasks = [
        asyncio.ensure_future(_connection(port, requests, deadline, latencies, errors)) for _ in range(connections)
    ]
    # One bound for the whole run rather than a timer per request (which would cost the client more than
    # the server): a connection still waiting 5 s after the deadline is cancelled and counted as an error.
    _, stuck = await asyncio.wait(tasks, timeout=seconds + 5.0)
    for task in stuck:
        task.cancel()
    errors.extend(1 for _ in stuck)
    latencies.sort()
    p50 = latencies[len(latencies) // 2] * 1000 if latencies else None
    p99 = latencies[min(len(latencies) - 1, int(len(latencies) * 0.99))] * 1000 if latencies else None
    return Sample(requests=len(latencies), seconds=seconds, errors=len(errors), p50_ms=p50, p99_ms=p99)


def run_python(target: Target, port: int, seconds: float, connections: int) -> Sample:
    """HTTP/1.1 keep-alive over raw asyncio sockets, `connections` at a time, in this process."""
    coro = _load(port, http_requests(target, port), seconds, connections)
    try:
        import uvloop  # uvicorn[standard] brings it; a faster client disturbs the measurement less
    except ImportError:
        return asyncio.run(coro)
    return uvloop.run(coro)


# --------------------------------------------------------------------------------------------- main


def parse_args(argv: list[str] | None) -> argparse.Namespace:
    p = argparse.ArgumentParser(prog="bench/run.py", description=__doc__.splitlines()[0] if __doc__ else None)
    p.add_argument(
        "--seconds",
        type=float,
        default=5.0,
        help="duration of one run of one target; whole seconds with wrk (default 5)",
    )
    p.add_argument("--rounds", type=int, default=3, help="rounds; each runs every target once (default 3)")
    p.add_argument("--connections", type=int, default=64, help="concurrent keep-alive connections (default 64)")
    p.add_argument("--warmup", type=float, default=1.0, help="seconds per target before round 1, not counted")
    default_targets = ",".join(TARGETS)
    p.add_argument(
        "--targets",
        default=default_targets,
        help=f"comma-separated, from {', '.join(TARGETS)}; {BASELINE} is always run (default: all)",
    )
    p.add_argument("--client", choices=("auto", "wrk", "python"), default="auto", help="load generator (default auto)")
    p.add_argument("--no-pin", action="store_true", help="do not pin the servers and the client to separate CPUs")
    p.add_argument(
        "--service",
        type=Path,
        default=ROOT / "service",
        help="the directory holding the asymface package to measure, e.g. another checkout (default: this tree)",
    )
    p.add_argument("--output", type=Path, default=RESULTS, help=f"JSON result (default {RESULTS.relative_to(ROOT)})")
    args = p.parse_args(argv)
    names = [n.strip() for n in args.targets.split(",") if n.strip()]
    unknown = [n for n in names if n not in TARGETS]
    if unknown:
        p.error(f"unknown target(s) {', '.join(unknown)}; choose from {', '.join(TARGETS)}")
    if shutil.which("redis-server") is None:
        skipped = [n for n in names if n in REDIS_TARGETS]
        if skipped and args.targets != default_targets:
            p.error(f"{', '.join(skipped)} need redis-server on PATH")
        names = [n for n in names if n not in REDIS_TARGETS]
    # Every target's own baseline runs too, in the same rounds.
    needed = [BASELINE]
    for n in names:
        for name in (TARGETS[n].per, n):
            if name not in needed:
                needed.append(name)
    args.targets = needed
    if args.seconds <= 0 or args.rounds < 1 or args.connections < 1:
        p.error("--seconds must be > 0, --rounds and --connections >= 1")
    return args


def pick_client(choice: str) -> str | None:
    """The path to wrk, or None for the Python client."""
    wrk = shutil.which("wrk")
    if choice == "python":
        return None
    if wrk is None:
        msg = "bench: wrk not found; install it with `apt-get install -y wrk` (Debian/Ubuntu) or `brew install wrk`."
        if choice == "wrk":
            raise SystemExit(msg)
        print(msg, file=sys.stderr)
        print("bench: falling back to the built-in Python client.", file=sys.stderr)
    return wrk


def cpu_split(no_pin: bool) -> tuple[set[int] | None, set[int] | None]:
    """(server CPUs, client CPUs): one CPU for the servers, the others for the client, when there are 2+."""
    if no_pin or not hasattr(os, "sched_getaffinity"):
        return None, None
    cpus = sorted(os.sched_getaffinity(0))
    if len(cpus) < 2:
        return None, None
    return {cpus[0]}, set(cpus[1:])


@contextlib.contextmanager
def servers(names: set[str], logs: Path, cpus: set[int] | None, service: Path) -> Iterator[dict[str, tuple[int, int]]]:
    """Start one uvicorn per needed app, wait until each answers, yield {name: (port, pid)}, always stop them."""
    procs: list[subprocess.Popen[bytes]] = []
    ports: dict[str, tuple[int, int]] = {}
    try:
        redis_url = None
        if any(SERVERS[name].redis for name in names):
            redis_port = free_port()
            procs.append(start_redis(redis_port, logs / "redis.log", cpus))
            redis_url = f"redis://{HOST}:{redis_port}/0"
            try:
                wait_for(lambda: _accepts(redis_port), READY_TIMEOUT, "redis-server to accept connections", 0.05)
            except AssertionError as exc:
                raise SystemExit(f"bench: {exc}:\n{(logs / 'redis.log').read_text()}") from None
        for name in sorted(names):
            server = SERVERS[name]
            if name.startswith("asymface"):
                server = dataclasses.replace(server, app_dir=service)
            port = free_port()
            log = logs / f"{name}.log"
            env = {"ASYMFACE_REDIS_URL": redis_url} if server.redis and redis_url else None
            procs.append(start(server, port, log, cpus, env))
            ports[name] = (port, procs[-1].pid)
            wait_ready(procs[-1], f"http://{HOST}:{port}{server.ready_path}", log)
        yield ports
    finally:
        stop(procs)


def _accepts(port: int) -> bool:
    try:
        with socket.create_connection((HOST, port), timeout=0.5):
            return True
    except OSError:
        return False


def versions() -> dict[str, str | None]:
    out: dict[str, str | None] = {}
    for dist in DISTRIBUTIONS:
        try:
            out[dist] = importlib.metadata.version(dist)
        except importlib.metadata.PackageNotFoundError:
            out[dist] = None
    return out


def fmt(value: float | None, spec: str) -> str:
    return "-" if value is None else format(value, spec)


def report(outcomes: dict[str, Outcome], client: str, args: argparse.Namespace) -> dict[str, object]:
    header = (
        "target",
        "/s median",
        "min..max",
        "p50 ms",
        "p99 ms",
        "errors",
        "per",
        "ratio",
        "us CPU/req",
        "CPU ratio",
    )
    print()
    print("{:<26} {:>11} {:>19} {:>7} {:>7} {:>6} {:<20} {:>7} {:>10} {:>9}".format(*header))
    rows: dict[str, object] = {}
    verdicts = []
    for name, o in outcomes.items():
        target = TARGETS[name]
        per = outcomes[target.per]
        rates = [s.items_per_s for s in o.samples]
        med = statistics.median(rates) if rates else 0.0
        ratio, cpu_ratio = o.ratio(per), o.cpu_ratio(per)
        cpu_us = o.median("cpu_us")
        errors = sum(s.errors for s in o.samples)
        p50, p99 = o.median("p50_ms"), o.median("p99_ms")
        spread = f"{min(rates):,.0f}..{max(rates):,.0f}" if rates else "-"
        print(
            f"{o.label:<26} {med:>11,.0f} {spread:>19} {fmt(p50, '.2f'):>7} {fmt(p99, '.1f'):>7} {errors:>6}"
            f" {per.label[:20]:<20} {fmt(ratio, '.2f') + 'x':>7} {fmt(cpu_us, '.0f'):>10}"
            f" {fmt(cpu_ratio, '.2f') + 'x':>9}"
        )
        if target.goal is not None and ratio is not None:
            verdicts.append(
                f"{o.label}: {ratio:.2f}x {per.label}; {'meets' if ratio >= target.goal else 'misses'}"
                f" the goal of >= {target.goal:g}x"
            )
        rows[name] = {
            "label": o.label,
            "items_per_request": target.items,
            "per": target.per,
            "per_s_median": med,
            "ratio": ratio,
            "goal": target.goal,
            "cpu_us_per_request_median": cpu_us,
            "cpu_ratio": cpu_ratio,
            "p50_ms_median": p50,
            "p99_ms_median": p99,
            "errors": errors,
            "samples": [asdict(s) | {"rps": s.rps, "cpu_us_per_request": s.cpu_us} for s in o.samples],
        }
    print()
    print(f"/s: requests (or faces, avatars for a batch) per second; ratio: median over {args.rounds} rounds of a")
    print("target's /s over its `per` target's req/s in the same round; CPU ratio: the same for the server's CPU time")
    print("per item, inverted (other processes move it less)")
    print(f"(targets alternate within each round, {args.seconds:g} s each, after {args.warmup:g} s of warm-up each)")
    for line in verdicts:
        print(line)
    if client == "python":
        print("note: the Python client shares the CPUs with the servers; its numbers are less accurate than wrk's")
    return rows


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    wrk = None if args.client == "python" else pick_client(args.client)
    client = "wrk" if wrk else "python"
    server_cpus, client_cpus = cpu_split(args.no_pin)
    targets = [TARGETS[n] for n in args.targets]
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else None
    if load is not None and load > 0.5:
        print(f"bench: the 1-minute load average is {load:.2f} before starting; other work skews the numbers")
    outcomes = {t.name: Outcome(t.name, t.label) for t in targets}
    with (
        tempfile.TemporaryDirectory(prefix="asymface-bench-") as tmp,
        servers({t.server for t in targets}, Path(tmp), server_cpus, args.service.resolve()) as running,
    ):
        scripts = {}
        for t in targets:
            check(t, f"http://{HOST}:{running[t.server][0]}")
            scripts[t.name] = Path(tmp) / f"{t.name}.lua"
            scripts[t.name].write_text(wrk_script(t))

        def measure(t: Target, seconds: float) -> Sample:
            port, pid = running[t.server]
            connections = min(args.connections, t.connections or args.connections)
            seconds = max(seconds, t.min_seconds)
            cpu_before = cpu_seconds(pid)
            if wrk:
                url = f"http://{HOST}:{port}{t.path}"
                sample = run_wrk(wrk, url, scripts[t.name], seconds, connections, client_cpus)
            else:
                if client_cpus:
                    os.sched_setaffinity(0, client_cpus)
                sample = run_python(t, port, seconds, connections)
            sample.items = t.items
            cpu_after = cpu_seconds(pid)
            if cpu_before is not None and cpu_after is not None:
                sample.server_cpu_s = cpu_after - cpu_before
            return sample

        pinned = (
            f"servers on CPU {sorted(server_cpus)}, client on {sorted(client_cpus or ())}"
            if server_cpus
            else "unpinned"
        )
        print(f"bench: {client}, {args.connections} connections, {pinned}")
        for t in targets:
            if args.warmup > 0:
                measure(t, args.warmup)
        for r in range(args.rounds):
            # Each round starts one target later, so no target always runs first (or right after the baseline).
            for t in targets[r % len(targets) :] + targets[: r % len(targets)]:
                sample = measure(t, args.seconds)
                outcomes[t.name].samples.append(sample)
                cpu = fmt(sample.cpu_us, ".0f")
                print(
                    f"  round {r + 1}/{args.rounds} {t.label:<26} {sample.items_per_s:>9,.0f} /s {cpu:>7} us CPU/req"
                    f"  {sample.errors} errors"
                )
    rows = report(outcomes, client, args)
    result = {
        "when": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
        "client": client,
        "seconds": args.seconds,
        "rounds": args.rounds,
        "connections": args.connections,
        "cpus": {"servers": sorted(server_cpus or ()), "client": sorted(client_cpus or ())},
        "uvicorn_args": list(UVICORN_ARGS),
        "service": str(args.service.resolve()),
        "load_average_before": load,
        "load_average_after": os.getloadavg()[0] if hasattr(os, "getloadavg") else None,
        "machine": {"python": platform.python_version(), "cpus": os.cpu_count(), "platform": platform.platform()},
        "versions": versions(),
        "goals": {n: {"per": t.per, "min_ratio": t.goal} for n, t in TARGETS.items() if t.goal and n in outcomes},
        "targets": rows,
    }
    args.output.parent.mkdir(parents=True, exist_ok=True)
    args.output.write_text(json.dumps(result, indent=2) + "\n")
    print(f"wrote {args.output}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
