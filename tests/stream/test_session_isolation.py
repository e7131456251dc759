"""Tests of what stream/session.py does so one session costs only itself: the hello deadline, FrameJobs for
large JSON frames, hold(), and replies_pending. Fake clock, no sockets."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
import orjson
import pytest

from asymface.core.decimals import round_decimals
from asymface.stream.crowd import Crowd
from asymface.stream.frames import JSON_CHUNK, json_avatars
from asymface.stream.pose import parse_target
from asymface.stream.protocol import CLOSE_POLICY
from asymface.stream.session import INLINE_JSON_BYTES, FrameJob, Limits, StreamSession, TextParts
from asymface.stream.views import View, evaluate

from .helpers import Output, Writer, crowd, flow, resolve

T0 = 1_000_000.0


def send(session: StreamSession, now: float, **message: Any) -> None:
    session.receive(orjson.dumps(message).decode(), now)


def finished(session: StreamSession, out: Sequence[Output]) -> list[str | bytes | None]:
    """advance()'s messages with every FrameJob run (here, not in a thread) and finished, as the driver does
    (None where finish() dropped an outdated job)."""
    done = [session.finish(m, m.run()) if isinstance(m, FrameJob) else m for m in out]
    return [m.text() if isinstance(m, TextParts) else m for m in done]


def paired(
    c: Crowd, ids: list[str], limit: str, small: int, encoding: str = "json", **hello: Any
) -> list[StreamSession]:
    """Two sessions on `ids` alike but for Limits.<limit>: `small` (the job path) and unbounded (inline)."""
    sessions = []
    for value in (small, 10**9):
        s = StreamSession(c, resolve, T0, Limits(**{limit: value}))
        send(s, T0, type="hello", encoding=encoding, fps=10, **hello)
        send(s, T0, type="subscribe", avatars=ids)
        sessions.append(s)
    return sessions


def test_a_session_without_a_hello_closes_1008_at_the_hello_deadline() -> None:
    s = StreamSession(crowd()[0], resolve, T0, Limits(hello_timeout_s=5.0))
    assert s.next_deadline() == T0 + 5.0
    assert s.advance(T0 + 4.9) == [] and s.close is None
    s.advance(T0 + 5.0)
    assert s.close is not None and s.close.code == CLOSE_POLICY and "hello" in s.close.reason and s.hello_missed


def test_a_subscribe_before_any_hello_does_not_lift_the_deadline() -> None:
    s = StreamSession(crowd()[0], resolve, T0, Limits(hello_timeout_s=5.0))
    send(s, T0 + 1, type="subscribe", avatars=["a"])
    s.advance(T0 + 1)
    assert s.next_deadline() is not None and s.next_deadline() <= T0 + 5.0  # type: ignore[operator]
    s.advance(T0 + 5.0)
    assert s.close is not None and s.close.code == CLOSE_POLICY


def test_a_hello_lifts_the_deadline() -> None:
    s = StreamSession(crowd()[0], resolve, T0, Limits(hello_timeout_s=5.0, idle_timeout_s=60.0))
    send(s, T0 + 1, type="hello")
    s.advance(T0 + 1)
    assert s.next_deadline() == T0 + 1 + 60.0
    s.advance(T0 + 30)
    assert s.close is None


def test_an_invalid_hello_does_not_lift_the_deadline() -> None:
    s = StreamSession(crowd()[0], resolve, T0, Limits(hello_timeout_s=5.0))
    send(s, T0 + 1, type="hello", fps=1000)
    assert s.replies_pending
    s.advance(T0 + 1)
    assert not s.replies_pending
    s.advance(T0 + 5)
    assert s.close is not None and s.close.code == CLOSE_POLICY


def _big_crowd(n: int) -> tuple[Crowd, list[str]]:
    c, writer = crowd()
    ids = [f"a{i}" for i in range(n)]
    rng = np.random.default_rng(3)
    for avatar_id in ids[: n // 2]:  # half of them moving for an hour, the rest absent (neutral)
        vad = rng.uniform(-1, 1, 3).round(3).tolist()
        writer.set(avatar_id, parse_target({"left": {"vad": vad}, "transition_s": 3600}, resolve), T0 - 10)
    return c, ids


@pytest.mark.parametrize("changes_only", [False, True], ids=["full", "changes_only"])
def test_a_large_json_frame_is_a_frame_job_whose_text_is_the_inline_frame(changes_only: bool) -> None:
    c, ids = _big_crowd(1500)
    job_session, inline_session = paired(c, ids, "inline_json_avatars", 10, "json", changes_only=changes_only)
    for t in (T0 + 0.01, T0 + 1.0):  # the first frame (full), then one tick later (changes_only: what moved)
        out = job_session.advance(t)
        jobs = [m for m in out if isinstance(m, FrameJob)]
        assert len(jobs) == 1
        assert finished(job_session, out) == finished(inline_session, inline_session.advance(t))


def _flows_crowd(n: int, rest: bool = True) -> tuple[Crowd, Writer, list[str]]:
    """n avatars written in order (consecutive rows): a third playing looping flows, a third moving for an hour,
    a third at rest (without `rest`, moving too)."""
    c, writer = crowd()
    ids = [f"a{i}" for i in range(n)]
    rng = np.random.default_rng(5)
    for i, avatar_id in enumerate(ids):
        v = rng.uniform(-1, 1, 6).round(3).tolist()
        if i % 3 == 0:
            keys = [{"t": 0, "emotion": {"vad": v[:3]}}, {"t": 1 + i % 4, "emotion": {"vad": v[3:]}}]
            writer.play(avatar_id, flow({"left": keys, "loop": True}), T0 - 1)
        else:
            span = 3600 if i % 3 == 1 or not rest else 0
            writer.set(avatar_id, parse_target({"left": {"vad": v[:3]}, "transition_s": span}, resolve), T0 - 10)
    return c, writer, ids


#: (encoding, the Limits field of its frame jobs, hello extras)
JOB_KINDS = [
    ("binary", "inline_binary_avatars", {}),
    ("json", "inline_json_avatars", {}),
    ("json", "inline_json_avatars", {"outputs": ["arkit"], "regions": {"brows": 0.5}}),
]


@pytest.mark.parametrize(("encoding", "limit", "hello"), JOB_KINDS, ids=["binary", "json", "json_outputs"])
@pytest.mark.parametrize("kind", ["moving", "flows"])
def test_a_large_moving_frame_is_a_frame_job_whose_message_is_the_inline_frame(
    kind: str, encoding: str, limit: str, hello: dict[str, Any]
) -> None:
    if kind == "moving":
        c, ids = _big_crowd(1500)
    else:
        c, _, ids = _flows_crowd(1500)
    job_session, inline_session = paired(c, ids, limit, 10, encoding, **hello)
    for t in (T0 + 0.01, T0 + 1.0, T0 + 2.5):
        out = job_session.advance(t)
        assert [m.binary for m in out if isinstance(m, FrameJob)] == [encoding == "binary"]
        assert finished(job_session, out) == finished(inline_session, inline_session.advance(t))


@pytest.mark.parametrize(("encoding", "limit", "hello"), JOB_KINDS[:2], ids=["binary", "json"])
@pytest.mark.parametrize("rest", [True, False], ids=["some_rest", "all_move"])
def test_a_frame_job_holds_the_crowd_as_advance_read_it_and_the_next_frame_shows_the_writes(
    rest: bool, encoding: str, limit: str, hello: dict[str, Any]
) -> None:
    c, writer, ids = _flows_crowd(900, rest)
    job_session, inline_session = paired(c, ids, limit, 10, encoding, **hello)
    t = T0 + 0.01
    out = job_session.advance(t)
    expected = finished(inline_session, inline_session.advance(t))
    # Writes between advance() and the job's run: a moving avatar's new state, settled before t (written in
    # place in the crowd's rows, which the session's view reads as slices), and a new flow for a flow avatar
    # (the common flow write, assigned into a view's bank in place: not into the bank the job samples).
    writer.set("a1", parse_target({"left": {"vad": [0.9, 0.9, 0.9]}, "transition_s": 0}, resolve), t - 5)
    keys = [{"t": 0, "emotion": {"vad": [-0.9, 0.5, 0.1]}}, {"t": 2, "emotion": {"vad": [0.3, -0.2, 0.8]}}]
    writer.play("a0", flow({"left": keys, "loop": True}), t)
    assert job_session.bank_jobs() == []  # a driver's bank refresh meanwhile: the lent bank is not written
    assert finished(job_session, out) == expected
    for later in (T0 + 1.0, T0 + 1.5):  # the writes show, in both sessions alike
        frames = finished(job_session, job_session.advance(later))
        assert frames == finished(inline_session, inline_session.advance(later))
        assert frames[-1] != expected[-1]  # (the frame comes last: looping flows send no `ended`)


def test_a_large_binary_subscription_at_rest_is_no_frame_job() -> None:
    c, ids = crowd()[0], [f"n{i}" for i in range(3000)]  # absent ids: neutral faces, all resting
    job_session, inline_session = paired(c, ids, "inline_binary_avatars", 10, "binary")
    out = job_session.advance(T0 + 0.01)
    assert not [m for m in out if isinstance(m, FrameJob)]
    assert out == inline_session.advance(T0 + 0.01)


def test_a_resting_payload_over_the_inline_size_comes_as_text_parts_with_the_same_text() -> None:
    c, ids = crowd()[0], [f"n{i}" for i in range(20_000)]  # absent ids: neutral faces, all resting
    job_session, inline_session = paired(c, ids, "inline_json_avatars", 10, "json")
    first = finished(job_session, job_session.advance(T0 + 0.01))
    assert first == finished(inline_session, inline_session.advance(T0 + 0.01))
    later = job_session.advance(T0 + 0.1)  # resting: the kept payload, over INLINE_JSON_BYTES, not copied
    (parts,) = later
    assert isinstance(parts, TextParts) and len(parts.parts[1]) > INLINE_JSON_BYTES
    assert finished(job_session, later) == finished(inline_session, inline_session.advance(T0 + 0.1))


def test_hold_sends_no_frame_before_its_time_and_counts_the_ticks_passed() -> None:
    c, _ = crowd()
    s = StreamSession(c, resolve, T0)
    send(s, T0, type="hello", encoding="json", fps=10)
    send(s, T0, type="subscribe", avatars=["a"])
    s.advance(T0)
    s.hold(T0 + 0.55)
    assert s.next_deadline() == T0 + 0.55
    assert s.advance(T0 + 0.3) == []
    send(s, T0 + 0.3, type="ping")
    (pong,) = s.advance(T0 + 0.3)  # replies still go out while held
    assert isinstance(pong, str) and orjson.loads(pong)["type"] == "pong"
    (frame,) = s.advance(T0 + 0.55)
    assert isinstance(frame, str)
    doc = orjson.loads(frame)
    assert doc["type"] == "frame" and doc["skipped"] == 4  # ticks 0.1 .. 0.4 passed over; 0.5 is served


@pytest.mark.parametrize("n", [JSON_CHUNK - 1, JSON_CHUNK, JSON_CHUNK + 1, 3 * JSON_CHUNK + 7])
def test_json_avatars_in_chunks_is_exactly_one_dumps(n: int) -> None:
    rng = np.random.default_rng(n)
    ids = [f"id{i}" for i in range(n)]
    fpa = rng.uniform(-1, 1, (n, 2, 12))
    outputs = [{"fpa": {"x": float(i)}} for i in range(n)]
    shown = round_decimals(fpa).tolist()  # JSON faces show 6 decimals
    one = orjson.dumps({i: {"left": s[0], "right": s[1]} for i, s in zip(ids, shown, strict=True)})
    assert json_avatars(ids, fpa) == one
    with_outputs = orjson.dumps(
        {i: {"left": s[0], "right": s[1], "outputs": o} for i, s, o in zip(ids, shown, outputs, strict=True)}
    )
    assert json_avatars(ids, fpa, outputs) == with_outputs


def _flow_crowd(n: int) -> tuple[Crowd, Any, list[str]]:
    c, writer = crowd()
    ids = [f"f{i}" for i in range(n)]
    for k, avatar_id in enumerate(ids):
        doc = {"left": [{"t": 0, "emotion": {"vad": [0.1, 0.2, 0.3]}}, {"t": 1 + k % 5, "emotion": {"keyword": "sad"}}]}
        writer.play(avatar_id, flow({**doc, "loop": True}), T0 - 1)
    return c, writer, ids


def test_a_big_flowbank_refresh_is_a_bank_job_and_the_frames_equal_those_built_inline() -> None:
    c, writer, ids = _flow_crowd(300)
    job_session, inline_session = paired(c, ids, "inline_bank_flows", 100, "binary")
    assert inline_session.bank_jobs() == []

    def tick(t: float) -> list[Any]:
        jobs = job_session.bank_jobs()
        for job in jobs:
            job_session.install_bank(job, job.run())
        assert job_session.bank_jobs() == []
        assert job_session.advance(t) == inline_session.advance(t)
        return jobs

    assert len(tick(T0 + 0.01)) == 1  # the first bank: 300 flows packed off the loop
    assert tick(T0 + 0.1) == []  # nothing changed: no job
    writer.play(ids[7], flow({"left": [{"t": 0, "emotion": {"keyword": "happy"}}]}), T0 + 0.15)
    assert tick(T0 + 0.2) == []  # one flow replaced by one that fits the bank: written into its column in place
    four_keys = [{"t": t, "emotion": {"vad": [t / 4, 0, 0]}} for t in range(4)]
    writer.play(ids[9], flow({"left": four_keys}), T0 + 0.25)
    (update,) = tick(T0 + 0.3)  # one that does not fit (more keys than any other): the 300-column copy, off the loop
    assert update.size == 300
    writer.play(ids[11], flow({"left": four_keys[:2]}), T0 + 0.35)
    assert tick(T0 + 0.4) == []  # the bank the job made takes the next write in place again
    for t in (0.5, 1.7, 3.2):
        tick(T0 + t)


def test_a_bank_job_for_ids_since_replaced_is_not_installed() -> None:
    c, _, ids = _flow_crowd(300)
    s = StreamSession(c, resolve, T0, Limits(inline_bank_flows=100))
    send(s, T0, type="hello", encoding="binary", fps=10)
    send(s, T0, type="subscribe", avatars=ids)
    (job,) = s.bank_jobs()
    send(s, T0, type="unsubscribe", avatars=ids[:10])
    s.install_bank(job, job.run())
    (again,) = s.bank_jobs()  # still stale: the job's bank was for the old ids
    assert again.at.size == 290


def test_a_still_crowds_large_json_frame_is_gathered_in_the_job_and_equals_the_inline_one() -> None:
    c, writer = crowd()
    writer.set("n5", parse_target({"left": {"keyword": "happy"}, "transition_s": 0}, resolve), T0 - 10)
    ids = [f"n{i}" for i in range(3000)]
    job_session, inline_session = paired(c, ids, "inline_json_avatars", 10, "json")
    out = job_session.advance(T0 + 0.01)
    (job,) = [m for m in out if isinstance(m, FrameJob)]
    assert job.read_at == c.version  # it reads the crowd's rest faces itself
    assert finished(job_session, out) == finished(inline_session, inline_session.advance(T0 + 0.01))


def test_a_gathering_job_outdated_by_a_write_sends_nothing_and_the_next_frame_is_built_on_the_loop() -> None:
    c, writer = crowd()
    ids = [f"n{i}" for i in range(3000)]
    s = StreamSession(c, resolve, T0, Limits(inline_json_avatars=10))
    send(s, T0, type="hello", encoding="json", fps=10)
    send(s, T0, type="subscribe", avatars=ids)
    out = s.advance(T0 + 0.01)
    (job,) = [m for m in out if isinstance(m, FrameJob)]
    payload = job.run()
    writer.set("n1", parse_target({"left": {"keyword": "sad"}, "transition_s": 0}, resolve), T0 + 0.02)
    assert s.finish(job, payload) is None
    again = s.advance(T0 + 0.03)  # at once, not at the next tick
    (retry,) = [m for m in again if isinstance(m, FrameJob)]
    assert retry.read_at is None  # the faces were computed here, on the loop; the job only encodes
    (text,) = finished(s, again)
    assert text is not None
    doc = orjson.loads(text)
    assert doc["seq"] == 0 and doc["skipped"] == 1
    sad = round_decimals(evaluate([View(c, ["n1"])], doc["t"])[1][0])
    assert doc["avatars"]["n1"]["left"] == sad[0].tolist() and doc["avatars"]["n0"]["left"] == [0.0] * 12
