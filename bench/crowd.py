"""In-process micro-benchmark of one stream tick for a crowd: evaluate, binary encode, and the session's frame.

Only measures; never used by the tests. Deterministic (seeded crowd, fake clock), no sockets, no servers.

    PYTHONPATH=service .venv/bin/python bench/crowd.py                      # 20,000 avatars, every state
    PYTHONPATH=service .venv/bin/python bench/crowd.py --avatars 100000 --states flows --ticks 100

The crowd is the one bench/stream.py's `populate()` writes to Redis, built here in memory: N avatars with
random sides, "moving" in an hour-long transition, playing "flows" (looping two-key flows, 1-7 s), or at
"rest" (their transition ended). One StreamSession (binary, 60 Hz) subscribes to all of them, and the
ticks run at advancing t on the 60 Hz grid. Per tick and state:
- evaluate: stream.views.evaluate(views, t), the faces;
- encode: stream.frames.FullFrames.frame of those faces (the session's full binary frame);
- tick: StreamSession.advance(t), which is _frame(t) (evaluate + encode + header, or the reused rest
  frame) plus the `ended` check, and the FrameJob it returns for a large binary frame run and finished here
  (the driver runs it in a worker thread): the real per-tick work of a session;
- loop: the part of that tick spent in advance() itself, which is what the event loop pays (for a large
  moving subscription, reading the crowd; the faces and the encoding are the FrameJob's).
Each is the median and p99 of wall-clock ms over the ticks, with the median's share of the 16.7 ms
budget; `cpu` is the process CPU ms per tick of the tick loop, which exceeds the wall time when
threads (OpenBLAS) work in parallel. For "flows", two more rows, each over --writes samples (cpu: their mean):
- subscribe: the first tick of a new session subscribed to every avatar (its rows and FlowBank made then);
- write: the first tick after one avatar's flow is replaced (a new state, as a PUT .../flow applies),
  which updates the session's FlowBank; compare with the flows tick.
"""

from __future__ import annotations

import argparse
import statistics
import time
from collections.abc import Callable

import numpy as np

from asymface.core.flows import parse_flow
from asymface.core.samples import PUBLISHED_BETA
from asymface.stream.crowd import AvatarState, Crowd
from asymface.stream.frames import FullFrames
from asymface.stream.pose import parse_target
from asymface.stream.session import FrameJob, StreamSession
from asymface.stream.views import evaluate

FPS = 60
BUDGET_MS = 1000.0 / FPS
T0 = 1_700_000_000.0  # a wall-clock time, as the service passes them
STATES = ("moving", "flows", "rest")


def _no_keywords(word: str) -> tuple[float, float, float]:
    raise AssertionError("the bench crowd uses VAD points only")


def populate(n: int, kind: str) -> tuple[Crowd, list[str]]:
    """A crowd of n avatars in state `kind`, written as bench/stream.py's populate() writes them (rev 1)."""
    scratch = Crowd(PUBLISHED_BETA)  # populate() derives every state from an empty crowd: origin neutral
    rng = np.random.default_rng(1)
    ids = [f"c{i}" for i in range(n)]
    states: list[AvatarState] = []
    for i, avatar_id in enumerate(ids):
        v = rng.uniform(-1, 1, 6).round(3).tolist()
        if kind == "flows":
            flow = parse_flow(
                {
                    "left": [{"t": 0, "emotion": {"vad": v[:3]}}, {"t": 1 + i % 7, "emotion": {"vad": v[3:]}}],
                    "right": [{"t": 0, "emotion": {"vad": v[3:]}}, {"t": 2, "emotion": {"vad": v[:3]}}],
                    "loop": True,
                },
                _no_keywords,
            )
            state = scratch.playback(
                avatar_id, flow, T0, 3600, transition_s=0, ease=1, bias_valence_weight=0.25, symmetric_mix=0
            )
        else:
            doc = {"left": {"vad": v[:3]}, "right": {"vad": v[3:]}, "transition_s": 3600}
            start = T0 - (3600 if kind == "rest" else 0)
            state = scratch.transition(avatar_id, parse_target(doc, _no_keywords), start, 86400)
        states.append(AvatarState(**{**state.__dict__, "rev": 1}))
    crowd = Crowd(PUBLISHED_BETA)
    crowd.upsert(states)
    return crowd, ids


def session_over(crowd: Crowd, ids: list[str]) -> StreamSession:
    """A binary 60 Hz session subscribed to `ids`, its replies drained and its first full frame sent."""
    s = StreamSession(crowd, _no_keywords, now=T0)
    s.receive('{"type":"hello","fps":60,"encoding":"binary"}', T0)
    s.receive('{"type":"subscribe","avatars":[' + ",".join(f'"{i}"' for i in ids) + "]}", T0)
    advance(s, T0)
    return s


def advance(session: StreamSession, t: float) -> list[object]:
    """session.advance(t) with every FrameJob run and finished here, as the driver does in a worker thread."""
    return [session.finish(m, m.run()) if isinstance(m, FrameJob) else m for m in session.advance(t)]


def timed(ticks: int, step: Callable[[float], object]) -> tuple[list[float], float]:
    """Wall ms of step(t) per tick on the 60 Hz grid, and the process CPU ms per tick."""
    ms = []
    cpu0 = time.process_time()
    for k in range(1, ticks + 1):
        t = T0 + k / FPS
        start = time.perf_counter()
        step(t)
        ms.append((time.perf_counter() - start) * 1e3)
    return ms, (time.process_time() - cpu0) * 1e3 / ticks


def p99(ms: list[float]) -> float:
    return sorted(ms)[min(len(ms) - 1, int(0.99 * len(ms)))]


def measure(kind: str, n: int, ticks: int, writes: int = 30) -> dict[str, tuple[list[float], float]]:
    """{part: (wall ms per tick, cpu ms per tick)} for evaluate, encode and the session's tick (and, for
    flows, the first-subscribe tick and the tick after a flow write)."""
    crowd, ids = populate(n, kind)
    session = session_over(crowd, ids)
    views = session._views()  # the session's own views: the same row and flow-bank caches as its ticks use
    full = FullFrames(len(ids))
    fpa = evaluate(views, T0)[1]
    loop: list[float] = []

    def tick(t: float) -> None:
        start = time.perf_counter()
        out = session.advance(t)
        loop.append((time.perf_counter() - start) * 1e3)
        for m in out:
            if isinstance(m, FrameJob):
                session.finish(m, m.run())

    parts = {
        "evaluate": timed(ticks, lambda t: evaluate(views, t)),
        "encode": timed(ticks, lambda t: full.frame(0, t, fpa)),  # the faces of t = T0, encoded
        "tick": timed(ticks, tick),
        "loop": (loop, float("nan")),
    }
    assert session.skipped == 0, "the tick loop must land on the grid"
    if kind == "flows":
        parts.update(flow_writes(crowd, ids, session, writes))
    return parts


def flow_writes(
    crowd: Crowd, ids: list[str], session: StreamSession, writes: int
) -> dict[str, tuple[list[float], float]]:
    """The first tick of a new subscription, and the first tick after a one-avatar flow write, `writes` times."""
    first = []
    for _ in range(max(1, writes // 10)):  # each new session builds its bank: ~0.1-0.3 s, so fewer of them
        fresh = StreamSession(crowd, _no_keywords, now=T0)
        fresh.receive('{"type":"hello","fps":60,"encoding":"binary"}', T0)
        fresh.receive('{"type":"subscribe","avatars":[' + ",".join(f'"{i}"' for i in ids) + "]}", T0)
        start = time.perf_counter()
        assert advance(fresh, T0)
        first.append((time.perf_counter() - start) * 1e3)
    rng = np.random.default_rng(2)
    after = []
    cpu0 = time.process_time()
    tick = 10 * FPS  # past the ticks timed above; every t below is on the 60 Hz grid
    for k in range(writes):
        avatar_id = ids[int(rng.integers(len(ids)))]
        old = crowd.get(avatar_id)
        assert old is not None and old.flow is not None
        v = rng.uniform(-1, 1, 3).round(3).tolist()
        flow = parse_flow(
            {"left": [{"t": 0, "emotion": {"vad": v}}, {"t": 1 + k % 5, "emotion": {"vad": v[::-1]}}], "loop": True},
            _no_keywords,
        )
        state = crowd.playback(
            avatar_id, flow, T0 + tick / FPS, 3600, transition_s=0, ease=1, bias_valence_weight=0.25, symmetric_mix=0
        )
        crowd.upsert([AvatarState(**{**state.__dict__, "rev": old.rev + 1})])
        start = time.perf_counter()
        assert advance(session, T0 + (tick + 1) / FPS), "a frame is due on every tick"
        after.append((time.perf_counter() - start) * 1e3)
        advance(session, T0 + (tick + 2) / FPS)  # a normal tick between writes
        tick += 2
    cpu = (time.process_time() - cpu0) * 1e3 / writes
    return {"subscribe": (first, float("nan")), "write": (after, cpu)}


def scaling(small: int, large: int, ticks: int, rounds: int, writes: int) -> None:
    """`make bench`'s rows: the large crowd's tick over the small one's (moving, flows), and the flow write.

    Rounds alternate the two sizes, so that noise from other work lands on both; each figure is a median over
    rounds of per-round medians of thread CPU ms (time.thread_time: this thread's own work, which other
    processes on the machine move less than wall time; numpy runs the tick on this one thread).
    """
    print(f"crowd tick: {large:,} avatars over {small:,}, {rounds} alternating rounds of {ticks} ticks (thread CPU ms)")
    for kind in ("moving", "flows"):
        sessions = {n: session_over(*populate(n, kind)) for n in (small, large)}
        ms: dict[int, list[float]] = {small: [], large: []}
        tick = 0
        for _ in range(rounds):
            for n in (small, large):
                per_tick = []
                for _ in range(ticks):
                    tick += 1
                    start = time.thread_time()
                    advance(sessions[n], T0 + tick / FPS)
                    per_tick.append((time.thread_time() - start) * 1e3)
                ms[n].append(statistics.median(per_tick))
        a, b = statistics.median(ms[small]), statistics.median(ms[large])
        ratio = b / a
        verdict = "meets" if ratio <= 5.5 * large / small / 5 else "misses"
        print(
            f"  {kind:7} tick {small:>7,}: {a:6.2f} ms  {large:>7,}: {b:6.2f} ms  ratio {ratio:.2f}x"
            f" ({large / small:g}x the avatars; {verdict} the goal of <= {5.5 * large / small / 5:g}x)"
        )
    crowd, ids = populate(small, "flows")
    session = session_over(crowd, ids)
    tick_ms, _ = timed(ticks, lambda t: advance(session, t))
    write_ms, _ = flow_writes(crowd, ids, session, writes)["write"]
    a, b = statistics.median(tick_ms), statistics.median(write_ms)
    print(
        f"  flow write at {small:,}: the tick after it {b:.2f} ms, a plain tick {a:.2f} ms: the write costs"
        f" {b - a:.2f} ms ({'meets' if b - a <= 1.0 else 'misses'} the goal of <= 1 ms; wall ms, {writes} writes)"
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument(
        "--scaling",
        action="store_true",
        help="only make bench's rows: the tick of --large avatars over that of --avatars, and the flow write",
    )
    parser.add_argument("--large", type=int, default=100_000, help="the large crowd of --scaling")
    parser.add_argument("--rounds", type=int, default=3, help="alternating rounds of --scaling")
    parser.add_argument("--avatars", type=int, default=20_000)
    parser.add_argument("--ticks", type=int, default=300, help="ticks timed per state and part")
    parser.add_argument("--states", nargs="+", choices=STATES, default=list(STATES))
    parser.add_argument("--writes", type=int, default=30, help="flow writes timed (flows state)")
    args = parser.parse_args()
    if args.scaling:
        scaling(args.avatars, args.large, args.ticks, args.rounds, args.writes)
        return
    print(f"{args.avatars:,} avatars, {args.ticks} ticks per row, budget {BUDGET_MS:.1f} ms per tick")
    print(f"{'state':8} {'part':9} {'median ms':>10} {'p99 ms':>8} {'budget':>7} {'cpu ms':>7}")
    for kind in args.states:
        for part, (ms, cpu) in measure(kind, args.avatars, args.ticks, args.writes).items():
            median = statistics.median(ms)
            print(f"{kind:8} {part:9} {median:10.2f} {p99(ms):8.2f} {median / BUDGET_MS:7.1%} {cpu:7.2f}", flush=True)


if __name__ == "__main__":
    main()
