"""The Python client's throughput of single PUT /v1/avatars/{id}, each way of sending them, as ratios to the sync one.

Only measures; never used by the tests. One asymface server (memory hub, 127.0.0.1), started and stopped here;
each mode runs in a process of its own (imports and event loops never mix), in alternating rounds.

    .venv/bin/python bench/client.py                                  # 3 rounds, 500 PUTs a mode
    .venv/bin/python bench/client.py --rounds 5 --calls 1000 --modes sync,async,httpx-async
    .venv/bin/python bench/client.py --profile /tmp/afprof            # one cProfile (CPU time) per mode

Modes (`--in-flight` K, 16 by default, the client's DEFAULT_LIMITS):
- sync: one `Client`, its PUTs one after another (the baseline every ratio divides by);
- httpx-sync: one bare `httpx.Client`, the same requests one after another (what our layer adds to httpx's);
- threads: one `Client` shared by K threads;
- async: one `AsyncClient`, K PUTs in flight (an asyncio.Semaphore);
- threads-stock, async-stock: the same through httpx's own transport with the same limits (`transport=`), whose
  pool has httpcore's pass instead of `_pool.assign`: the clients as they were before it;
- async-gather: one `AsyncClient`, every PUT gathered at once (the pool holds those past its limit);
- httpx-async: one bare `httpx.AsyncClient` with the same limits, K in flight, sniffio's miss recorded as
  AsyncClient records it (what our layer adds to httpx's async path);
- async-uvloop: `async` on uvloop's event loop instead of asyncio's;
- put-many: one `Client`, `avatars.put_many` of PUT_MANY avatars a request (PUT /v1/avatars), one request after
  another, the same target for each avatar: its "PUT/s" are avatars written a second, its CPU per avatar.
Each prints PUT/s and the client process's CPU ms per PUT, the median over rounds of each round's ratio to
that round's `sync`. The server is pinned to the first CPU and the clients to the others (`--no-pin`: not).
"""

from __future__ import annotations

import argparse
import asyncio
import cProfile
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable, Iterator
from concurrent.futures import ThreadPoolExecutor
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))  # tests.support: the one service launcher, free port and bounded wait

from tests.support import Service  # noqa: E402

MODES = (
    "sync",
    "httpx-sync",
    "threads",
    "threads-stock",
    "async",
    "async-stock",
    "async-gather",
    "httpx-async",
    "async-uvloop",
    "put-many",
)
BASELINE = "sync"
WARMUP_CALLS = 50  # each process's first calls: connections opened, code paths warm, not timed
AVATARS = 50  # the PUTs go to a0..a49 in turn
PUT_MANY = 1_000  # avatars in each request of put-many
PUT_MANY_FACTOR = 20  # put-many writes 20 times --calls avatars (10,000 by default): enough requests to time
BODY = b'{"left":{"keyword":"neutral"},"right":{"keyword":"happy"},"bias":-0.3}'  # what Avatar.set sends below


@dataclass(frozen=True)
class Run:
    """One mode's timed PUTs in one process: how many completed, in how long, with how much of its CPU."""

    calls: int
    seconds: float
    cpu_s: float

    @property
    def rate(self) -> float:
        return self.calls / self.seconds

    @property
    def cpu_ms(self) -> float:
        return 1000 * self.cpu_s / self.calls


# -- the child: one mode, timed ------------------------------------------------------------------


def _path(i: int) -> str:
    return f"/v1/avatars/a{i % AVATARS}"


def _set(client: Any, i: int) -> Any:
    return client.avatar(f"a{i % AVATARS}").set("neutral", "happy", bias=-0.3)


def _timed(calls: int, run: Callable[[int], int]) -> Run:
    """`run(calls)` (the number it completed), timed by the wall clock and this process's CPU clock."""
    wall, cpu = time.perf_counter(), time.process_time()
    done = run(calls)
    return Run(done, time.perf_counter() - wall, time.process_time() - cpu)


def _sync(url: str, calls: int, deadline: float, bare: bool) -> Run:
    import httpx

    from asymface_client import Client
    from asymface_client._pool import DEFAULT_LIMITS

    made: Any = httpx.Client(base_url=url, limits=DEFAULT_LIMITS) if bare else Client(url)
    with made as client:

        def one(i: int) -> None:
            if bare:
                client.put(_path(i), content=BODY, headers={"content-type": "application/json"}).raise_for_status()
            else:
                _set(client, i)

        def run(n: int) -> int:
            for i in range(n):
                if time.monotonic() > deadline:
                    return i
                one(i)
            return n

        run(WARMUP_CALLS)
        return _timed(calls, run)


def _put_many(url: str, calls: int, deadline: float) -> Run:
    """`calls` avatars written PUT_MANY at a time (the last request of a run may hold fewer)."""
    from asymface_client import Client

    target = {"left": "neutral", "right": "happy", "bias": -0.3}
    with Client(url) as client:

        def run(n: int) -> int:
            done = 0
            while done < n and time.monotonic() <= deadline:
                size = min(PUT_MANY, n - done)
                written = client.avatars.put_many({f"m{done + i}": target for i in range(size)})
                assert len(written) == size
                done += size
            return done

        run(PUT_MANY)
        return _timed(calls, run)


def _threads(url: str, calls: int, deadline: float, in_flight: int, stock: bool) -> Run:
    import httpx

    from asymface_client import Client
    from asymface_client._pool import DEFAULT_LIMITS

    transport = httpx.HTTPTransport(limits=DEFAULT_LIMITS) if stock else None
    with Client(url, transport=transport) as client, ThreadPoolExecutor(in_flight) as pool:

        def one(i: int) -> bool:
            if time.monotonic() > deadline:
                return False
            _set(client, i)
            return True

        def run(n: int) -> int:
            return sum(pool.map(one, range(n)))

        run(WARMUP_CALLS)
        return _timed(calls, run)


def _async(url: str, calls: int, deadline: float, in_flight: int | None, bare: bool, stock: bool) -> Run:
    """`in_flight` None: every call gathered at once."""
    import httpx

    from asymface_client import AsyncClient
    from asymface_client._pool import DEFAULT_LIMITS, remember_missing_sniffio

    async def main() -> Run:
        remember_missing_sniffio()  # as AsyncClient does: the bare client is measured with the same fix
        made: Any = (
            httpx.AsyncClient(base_url=url, limits=DEFAULT_LIMITS)
            if bare
            else AsyncClient(url, transport=httpx.AsyncHTTPTransport(limits=DEFAULT_LIMITS) if stock else None)
        )
        async with made as client:

            async def one(i: int) -> None:
                if bare:
                    response = await client.put(_path(i), content=BODY, headers={"content-type": "application/json"})
                    response.raise_for_status()
                else:
                    await _set(client, i)

            gate = asyncio.Semaphore(in_flight or calls)

            async def gated(i: int) -> bool:
                async with gate:
                    if time.monotonic() > deadline:
                        return False
                    await one(i)
                    return True

            async def run(n: int) -> int:
                return sum(await asyncio.gather(*(gated(i) for i in range(n))))

            await run(WARMUP_CALLS)
            wall, cpu = time.perf_counter(), time.process_time()
            done = await run(calls)
            return Run(done, time.perf_counter() - wall, time.process_time() - cpu)

    return asyncio.run(main())


def measure(mode: str, url: str, calls: int, in_flight: int, limit_s: float) -> Run:
    """The timed PUTs of `mode`; calls not started within `limit_s` seconds are not sent (and not counted)."""
    deadline = time.monotonic() + limit_s
    if mode == "put-many":
        return _put_many(url, calls * PUT_MANY_FACTOR, deadline)
    if mode in ("sync", "httpx-sync"):
        return _sync(url, calls, deadline, bare=mode == "httpx-sync")
    if mode in ("threads", "threads-stock"):
        return _threads(url, calls, deadline, in_flight, stock=mode == "threads-stock")
    if mode == "async-uvloop":
        import uvloop

        uvloop.install()  # asyncio.run() below then runs on uvloop
    gathered = None if mode == "async-gather" else in_flight
    return _async(url, calls, deadline, gathered, bare=mode == "httpx-async", stock=mode == "async-stock")


def child(args: argparse.Namespace) -> None:
    if args.pin is not None:
        os.sched_setaffinity(0, {int(cpu) for cpu in args.pin.split(",")})
    if args.profile:
        profile = cProfile.Profile(time.process_time)  # CPU time: a wait on a socket costs nothing
        run = profile.runcall(measure, args.child, args.url, args.calls, args.in_flight, args.limit)
        profile.dump_stats(args.profile)
    else:
        run = measure(args.child, args.url, args.calls, args.in_flight, args.limit)
    print(json.dumps({"calls": run.calls, "seconds": run.seconds, "cpu_s": run.cpu_s}))


# -- the parent: the server, the rounds, the report ---------------------------------------------


@contextmanager
def server(pin: set[int] | None) -> Iterator[str]:
    """An asymface server (memory hub, uvicorn on 127.0.0.1), on the CPUs `pin`: yields its URL, always stops it."""
    with tempfile.TemporaryDirectory(prefix="asymface-bench-client-") as tmp:
        service = Service(Path(tmp))
        try:
            service.start()
            if pin is not None:
                os.sched_setaffinity(service.pid, pin)  # the server's threads start after this (numpy's, anyio's)
            yield service.url
        finally:
            service.stop()


def cpu_split(no_pin: bool) -> tuple[set[int] | None, set[int] | None]:
    """(server CPUs, client CPUs): the first CPU for the server, the others for the client, when there are 2+."""
    cpus = sorted(os.sched_getaffinity(0))
    if no_pin or len(cpus) < 2:
        return None, None
    return {cpus[0]}, set(cpus[1:])


def run_mode(args: argparse.Namespace, mode: str, url: str, pin: set[int] | None, profile: Path | None) -> Run:
    argv = [sys.executable, __file__, "--child", mode, "--url", url, "--calls", str(args.calls)]
    argv += ["--in-flight", str(args.in_flight), "--limit", str(args.limit)]
    argv += ["--pin", ",".join(map(str, sorted(pin)))] if pin is not None else []
    argv += ["--profile", str(profile)] if profile is not None else []
    # The child stops sending after --limit s; this bounds imports and a hung call on top of it.
    done = subprocess.run(argv, capture_output=True, text=True, timeout=args.limit + 60, check=False)
    if done.returncode != 0:
        raise RuntimeError(f"mode {mode} failed ({done.returncode}):\n{done.stderr[-3000:]}")
    result = json.loads(done.stdout.strip().splitlines()[-1])
    return Run(result["calls"], result["seconds"], result["cpu_s"])


def report(modes: list[str], rounds: list[dict[str, Run]], calls: int) -> None:
    print(f"\n{'mode':14s} {'PUT/s':>7s} {'min..max':>13s} {'x sync':>7s} {'CPU ms/PUT':>11s} {'x sync':>7s}  calls")
    for mode in modes:
        expected = calls * (PUT_MANY_FACTOR if mode == "put-many" else 1)
        runs = [r[mode] for r in rounds]
        rates = [run.rate for run in runs]
        rate_x = statistics.median(r[mode].rate / r[BASELINE].rate for r in rounds)
        cpu_x = statistics.median(r[mode].cpu_ms / r[BASELINE].cpu_ms for r in rounds)
        cpu = statistics.median(run.cpu_ms for run in runs)
        cut = [run.calls for run in runs]
        short = "" if all(n == expected for n in cut) else f"  (cut by --limit: {cut})"
        print(
            f"{mode:14s} {statistics.median(rates):7.0f} {min(rates):6.0f}..{max(rates):<6.0f} {rate_x:6.2f}x"
            f" {cpu:11.3f} {cpu_x:6.2f}x  {runs[0].calls}{short}"
        )
    print("x sync: the median over rounds of each round's ratio to that round's sync Client (PUT/s, CPU per PUT);")
    print(f"put-many: avatars written, {PUT_MANY:,} a request")


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--rounds", type=int, default=3)
    p.add_argument("--calls", type=int, default=500, help="timed PUTs of each mode in each round")
    p.add_argument("--in-flight", type=int, default=16, help="PUTs in flight (threads, semaphore)")
    p.add_argument("--modes", default=",".join(MODES), help=f"comma-separated, of {', '.join(MODES)}")
    p.add_argument("--limit", type=float, default=30.0, help="seconds a mode may send for in one round")
    p.add_argument("--no-pin", action="store_true", help="do not pin the server and the clients to separate CPUs")
    p.add_argument(
        "--profile", type=Path, help="a directory: run each mode once under cProfile (CPU time, main thread), MODE.prof"
    )
    # The child's own options: one mode in this process.
    p.add_argument("--child", choices=MODES, help=argparse.SUPPRESS)
    p.add_argument("--url", help=argparse.SUPPRESS)
    p.add_argument("--pin", help=argparse.SUPPRESS)
    args = p.parse_args()
    if args.child:
        child(args)
        return
    modes = [m for m in args.modes.split(",") if m]
    unknown = sorted(set(modes) - set(MODES))
    if unknown:
        p.error(f"unknown modes {', '.join(unknown)}; the modes are {', '.join(MODES)}")
    if BASELINE not in modes:
        modes.insert(0, BASELINE)
    server_cpus, client_cpus = cpu_split(args.no_pin)
    where = f"server on CPUs {server_cpus or 'any'}, clients on {client_cpus or 'any'}"
    print(f"load average {os.getloadavg()[0]:.2f}; {where}")
    rounds: list[dict[str, Run]] = []
    with server(server_cpus) as url:
        if args.profile:
            args.profile.mkdir(parents=True, exist_ok=True)
            for mode in modes:
                run = run_mode(args, mode, url, client_cpus, args.profile / f"{mode}.prof")
                print(f"{mode}: {run.calls} PUTs profiled in {args.profile / f'{mode}.prof'}")
            return
        for n in range(args.rounds):
            order = modes[n % len(modes) :] + modes[: n % len(modes)]  # each round starts one mode later
            results = {mode: run_mode(args, mode, url, client_cpus, None) for mode in order}
            rounds.append(results)
            line = "  ".join(f"{m} {results[m].rate:.0f}/s {results[m].cpu_ms:.2f}ms" for m in modes)
            print(f"round {n + 1}: {line}", flush=True)
    print(f"load average {os.getloadavg()[0]:.2f} at the end")
    report(modes, rounds, args.calls)


if __name__ == "__main__":
    main()
