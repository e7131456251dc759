"""A crowd of 1,000 live avatars read on one binary stream, with the frames per second and skipped ticks.

Needs the stream extra (`pip install './clients/python[stream]'`: websockets); numpy, when installed,
makes each face a (2, 12) float32 array. With a service running (`make serve`):

    python examples/crowd.py --url http://127.0.0.1:8000 --seconds 10 --avatars 1000

It creates the avatars (`crowd-0000`...) in one write (`avatars.put_many`: one PUT /v1/avatars), subscribes
to all of them on one WebSocket (binary frames: 100 bytes an avatar) while a tenth of them change emotion
every second (one put_many a second), and prints each second's frames, skipped ticks (ticks the service
dropped because this reader or the service was late) and the crowd's mean right lip corner; then deletes
the avatars (--keep: not).
"""

from __future__ import annotations

import argparse
import asyncio
import contextlib
import random
import statistics
import time
from collections.abc import Awaitable, Callable

from asymface_client import AsyncClient, Frame

EMOTIONS = ("happy", "sad", "angry", "surprised", "relaxed", "afraid", "hopeful", "bored", "neutral")
CONCURRENCY = 16  # requests in flight while deleting


async def _each(ids: list[str], call: Callable[[str], Awaitable[object]]) -> None:
    gate = asyncio.Semaphore(CONCURRENCY)

    async def one(avatar_id: str) -> None:
        async with gate:
            await call(avatar_id)

    await asyncio.gather(*(one(i) for i in ids))


def _mean_smile(frame: Frame) -> float:
    # face[1][6] is the right side's FPA7 for an array and for a pair of tuples alike.
    return statistics.fmean(float(face[1][6]) for face in frame.avatars.values()) if frame.avatars else 0.0


async def run(args: argparse.Namespace) -> None:
    rng = random.Random(args.seed)
    ids = [f"{args.prefix}{i:04d}" for i in range(args.avatars)]
    async with AsyncClient(args.url, api_key=args.api_key) as client:
        started = time.monotonic()
        # Each target as Avatar.set takes its arguments; all of them checked before any is written.
        await client.avatars.put_many(
            {i: {"left": rng.choice(EMOTIONS), "transition_s": rng.uniform(0.2, 2.0)} for i in ids}
        )
        print(f"created {len(ids)} avatars in {time.monotonic() - started:.2f} s")

        async def keep_moving() -> None:  # a tenth of the crowd changes emotion every second, beside the reader
            while True:
                await asyncio.sleep(1.0)
                movers = rng.sample(ids, max(1, len(ids) // 10))
                await client.avatars.put_many({i: {"left": rng.choice(EMOTIONS), "transition_s": 1.0} for i in movers})

        frames = skipped = 0
        sizes: set[int] = set()
        mover = asyncio.create_task(keep_moving())
        try:
            # push=False: a crowd view redraws on its own tick and needs no frame between ticks for each write
            # (with push, each of the movers' writes could add a whole-crowd frame, up to twice the fps).
            async with client.stream(ids, fps=args.fps, encoding="binary", push=False) as stream:
                start = last_report = time.monotonic()
                second_frames = second_skipped = 0
                async for frame in stream:
                    frames += 1
                    skipped += frame.skipped
                    second_frames += 1
                    second_skipped += frame.skipped
                    sizes.add(len(frame.avatars))
                    now = time.monotonic()
                    if now - last_report >= 1.0:
                        rate = second_frames / (now - last_report)
                        print(
                            f"t={now - start:5.1f}s  frames={second_frames} ({rate:.1f}/s)"
                            f"  skipped={second_skipped}  avatars={len(frame.avatars)}"
                            f"  mean right lip corner={_mean_smile(frame):+.3f}"
                        )
                        last_report, second_frames, second_skipped = now, 0, 0
                    if now - start >= args.seconds:
                        break
                elapsed = time.monotonic() - start
        finally:
            mover.cancel()
            with contextlib.suppress(asyncio.CancelledError):
                await mover
        print(
            f"{frames} frames in {elapsed:.2f} s: {frames / elapsed:.1f} frames/s of {args.fps};"
            f" skipped ticks: {skipped}; avatars per frame: {','.join(map(str, sorted(sizes)))}"
        )
        if not args.keep:
            await _each(ids, lambda i: client.avatar(i).delete())
            print(f"deleted {len(ids)} avatars")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--url", default="http://127.0.0.1:8000", help="the service's base URL")
    parser.add_argument("--seconds", type=float, default=10.0, help="how long to read the stream")
    parser.add_argument("--avatars", type=int, default=1000, help="the crowd's size")
    parser.add_argument("--fps", type=int, default=60, help="frames per second asked of the stream (1..120)")
    parser.add_argument("--prefix", default="crowd-", help="the avatars' id prefix")
    parser.add_argument("--seed", type=int, default=1, help="seed of the emotions and transitions")
    parser.add_argument("--keep", action="store_true", help="do not delete the avatars at the end")
    parser.add_argument("--api-key", help="a write key, for a service with ASYMFACE_API_KEYS")
    asyncio.run(run(parser.parse_args(argv)))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
