"""What tests and benchmarks share: paths, a free port, one bounded wait, and the real processes they start.

One home for each: a free 127.0.0.1 port (`free_port`), a poll with a deadline (`wait_for`), and one launcher
of processes (`Process`), of which `RedisServer` and `Service` (the service under uvicorn, or `asymface serve`
with `cli=True`) are the kinds; `serve()` is a Service as a context manager yielding its URL. Every wait is
bounded, and a process that does not come up fails with its output; `serve_in_thread` runs an app in this
process. bench/ imports this module too, so it needs pytest only where a program is missing (`require_program`).
"""

from __future__ import annotations

import os
import shutil
import socket
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable, Iterator, Mapping
from contextlib import contextmanager
from pathlib import Path
from types import TracebackType
from typing import Any

import httpx

ROOT = Path(__file__).resolve().parents[1]
WARRINER = ROOT.parent / "shared" / "lexicons" / "warriner2013.csv"
HOST = "127.0.0.1"
START_TIMEOUT_S = 30.0

#: What apps built by tests serve: the default hosts and `testserver`, the Host TestClient sends (its
#: websocket_connect ignores base_url), named the way a deployment names its own host. Tests of the default
#: itself pass Settings(allowed_hosts="") or set ASYMFACE_ALLOWED_HOSTS themselves.
TEST_ALLOWED_HOSTS = "localhost,127.0.0.1,[::1],testserver"


def require_program(name: str) -> str:
    """The path of `name`, or skip; under CI (ASYMFACE_REQUIRE_E2E=1) a missing program is a failure."""
    path = shutil.which(name)
    if path is None:
        import pytest

        if os.environ.get("ASYMFACE_REQUIRE_E2E") == "1":
            pytest.fail(f"{name} is required in CI (.ci/run installs it) but is not on PATH")
        pytest.skip(f"{name} is not installed")
    return path


def free_port() -> int:
    """A TCP port on 127.0.0.1 that nothing listens on now."""
    with socket.socket() as s:
        s.bind((HOST, 0))
        port: int = s.getsockname()[1]
        return port


def wait_for(predicate: Callable[[], object], timeout: float, what: str, interval: float = 0.02) -> None:
    """Poll `predicate()` until it is true, or fail (AssertionError) after `timeout` seconds."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if predicate():
            return
        time.sleep(interval)
    raise AssertionError(f"timed out after {timeout:g} s waiting for {what}")


def _redis_answers(port: int) -> bool:
    try:
        with socket.create_connection((HOST, port), timeout=0.2) as s:
            s.sendall(b"PING\r\n")
            return s.recv(16).startswith(b"+PONG")
    except OSError:
        return False


class Process:
    """A child process with its output in `log`, stopped (terminate, then kill) by stop()."""

    #: How long start() waits for the process to get ready before it fails.
    start_timeout_s = START_TIMEOUT_S

    def __init__(self, argv: list[str], env: Mapping[str, str] | None = None, log: Path | None = None) -> None:
        self.argv = argv
        self.env = env
        self.log = log
        self.proc: subprocess.Popen[bytes] | None = None

    def start(self) -> None:
        out = open(self.log, "ab") if self.log else subprocess.DEVNULL  # noqa: SIM115 (closed in stop)
        self._out = out
        self.proc = subprocess.Popen(self.argv, env=self.env, stdout=out, stderr=subprocess.STDOUT)

    def stop(self) -> None:
        if self.proc is not None and self.proc.poll() is None:
            self.proc.terminate()
            try:
                self.proc.wait(timeout=10)
            except subprocess.TimeoutExpired:  # uvicorn waits for open connections; a blocked one never ends
                self.proc.kill()
                self.proc.wait(timeout=10)
        self.proc = None
        if self.log:
            self._out.close()  # type: ignore[union-attr]

    def kill(self) -> None:
        """End the process at once, as `kill -9` does (no shutdown of its own), then stop() as usual."""
        if self.proc is not None and self.proc.poll() is None:
            self.proc.kill()
            self.proc.wait(timeout=10)
        self.stop()

    @property
    def pid(self) -> int:
        assert self.proc is not None
        return self.proc.pid

    def rss_bytes(self) -> int:
        """Resident memory of the running process (VmRSS, from /proc); ProcessLookupError once it has ended."""
        proc = self.proc
        if proc is not None:
            for line in Path(f"/proc/{proc.pid}/status").read_text().splitlines():
                if line.startswith("VmRSS:"):
                    return int(line.split()[1]) * 1024
        # Not started, stopped, or a zombie (exited, not yet reaped: its status has no VmRSS).
        raise ProcessLookupError(f"{self.argv[0]} is not running")

    def output(self) -> str:
        return self.log.read_text(errors="replace")[-4000:] if self.log and self.log.exists() else ""

    def _start_until(self, ready: Callable[[], bool], what: str, interval: float = 0.05) -> None:
        """Process.start, then wait until `ready()`; a process that exits or never gets ready fails with its output."""
        Process.start(self)

        def up() -> bool:
            if self.proc is not None and self.proc.poll() is not None:
                raise AssertionError(f"{what} exited with {self.proc.returncode}:\n{self.output()}")
            return ready()

        try:
            wait_for(up, self.start_timeout_s, what, interval)
        except AssertionError as exc:
            self.stop()
            raise AssertionError(f"{exc}\n{self.output()}") from None


class RedisServer(Process):
    """redis-server on a free port, its files in `tmp`: without persistence, or with an append-only file (`aof`).

    Started again after stop() or kill(), it keeps its port; without aof it has lost its data.
    """

    def __init__(self, tmp: Path, *, aof: bool = False) -> None:
        self.port = free_port()
        binary = require_program("redis-server")
        argv = [binary, "--port", str(self.port), "--bind", HOST, "--save", "", "--appendonly", "yes" if aof else "no"]
        super().__init__([*argv, "--dir", str(tmp)], log=tmp / f"redis-{self.port}.log")

    @property
    def url(self) -> str:
        return f"redis://{HOST}:{self.port}/0"

    def start(self) -> None:
        self._start_until(lambda: _redis_answers(self.port), "redis-server to accept connections", 0.02)

    def __enter__(self) -> RedisServer:
        self.start()
        return self

    def __exit__(self, kind: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None) -> None:
        self.stop()


class Service(Process):
    """The service on a free port (or `port`), with ASYMFACE_* variables given as keywords.

    By default `uvicorn --factory asymface.api.app:factory` on the defaults (the test run's own ASYMFACE_*
    variables are dropped); with cli=True, `asymface serve` as a user starts it, inheriting them (conftest sets
    ASYMFACE_ALLOWED_HOSTS), ready once /healthz answers.
    """

    #: Whether the process gets this process's own ASYMFACE_* variables; None: with cli=True only. (A class
    #: attribute, not a keyword: every keyword but cli and port is a variable.) bench/soak.py's server says False.
    inherit_variables: bool | None = None

    def __init__(self, tmp: Path, *, cli: bool = False, port: int | None = None, **variables: str) -> None:
        self.port = port or free_port()
        self.cli = cli
        inherit = cli if self.inherit_variables is None else self.inherit_variables
        env = dict(os.environ) if inherit else {k: v for k, v in os.environ.items() if not k.startswith("ASYMFACE_")}
        env["PYTHONPATH"] = str(ROOT / "service") + os.pathsep + env.get("PYTHONPATH", "")
        if cli:
            env.update({"ASYMFACE_HOST": HOST, "ASYMFACE_PORT": str(self.port), "ASYMFACE_LOG_LEVEL": "warning"})
            argv = [sys.executable, "-m", "asymface", "serve"]
        else:
            argv = [sys.executable, "-m", "uvicorn", "--factory", "asymface.api.app:factory", "--host", HOST]
            argv += ["--port", str(self.port), "--ws-per-message-deflate", "false", "--log-level", "warning"]
        env.update({f"ASYMFACE_{k.upper()}": v for k, v in variables.items()})
        super().__init__(argv, env=env, log=tmp / f"service-{self.port}.log")

    @property
    def url(self) -> str:
        return f"http://{HOST}:{self.port}"

    @property
    def ws_url(self) -> str:
        return f"ws://{HOST}:{self.port}/v1/stream"

    def answers(self, path: str, timeout: float = 1.0) -> bool:
        """Whether GET `path` answers 200 within `timeout` seconds (straight to the port, no proxy from the env)."""
        try:
            return httpx.get(self.url + path, timeout=timeout, trust_env=False).status_code == 200
        except httpx.HTTPError:
            return False

    def ready(self) -> bool:
        return self.answers("/healthz" if self.cli else "/readyz")

    def start(self) -> None:
        self._start_until(self.ready, "the service")

    def __enter__(self) -> Service:
        self.start()
        return self

    def __exit__(self, kind: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None) -> None:
        self.stop()


@contextmanager
def serve(env: Mapping[str, str] | None = None, *, port: int | None = None) -> Iterator[str]:
    """`asymface serve` on a free 127.0.0.1 port (or `port`) with `env` added: yields its base URL, then stops it."""
    with tempfile.TemporaryDirectory(prefix="asymface-serve-") as tmp:
        service = Service(Path(tmp), cli=True, port=port)
        service.env = {**(service.env or {}), **(env or {})}
        with service:
            yield service.url


@contextmanager
def serve_in_thread(app: Any) -> Iterator[int]:
    """`app` under uvicorn in a thread of this process, on a free 127.0.0.1 port: yields the port, then stops it.

    For the tests that patch the service's code (a monkeypatch reaches no child process); the others use
    `Service`."""
    import threading

    import uvicorn

    port = free_port()
    server = uvicorn.Server(uvicorn.Config(app, host=HOST, port=port, log_level="warning"))
    thread = threading.Thread(target=server.run, daemon=True)
    thread.start()
    try:
        wait_for(lambda: server.started, 20, "uvicorn to start", 0.05)
        yield port
    finally:
        server.should_exit = True
        thread.join(10)
