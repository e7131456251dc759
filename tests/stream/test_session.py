"""Tests of stream/session.py with a fake clock: no sockets, no sleeps (websockets' test_protocol.py style)."""

from __future__ import annotations

import math
from collections.abc import Sequence
from collections.abc import Set as AbstractSet
from typing import Any, TypeGuard

import numpy as np
import orjson
import pytest

from asymface.core.decimals import round_decimals
from asymface.stream.crowd import Crowd
from asymface.stream.frames import FLAG_CHANGES_ONLY, decode_binary
from asymface.stream.protocol import CLOSE_NORMAL, CLOSE_POLICY, CLOSE_TOO_BIG, CLOSE_UNSUPPORTED
from asymface.stream.session import PUSH_BURST, FaceMemo, Limits, StreamSession
from asymface.stream.views import View, evaluate

from .helpers import Output, crowd, resolve, target

T0 = 1_000_000.0  # wall-clock seconds, as the driver passes them


def send(session: StreamSession, now: float, **message: Any) -> None:
    session.receive(orjson.dumps(message).decode(), now)


def texts(out: Sequence[Output]) -> list[dict[str, Any]]:
    return [orjson.loads(m) for m in out if isinstance(m, str)]


def frames(out: Sequence[Output]) -> list[Any]:
    return [decode_binary(m) if isinstance(m, bytes) else orjson.loads(m) for m in out if _is_frame(m)]


def _is_frame(m: Output) -> TypeGuard[str | bytes]:
    assert isinstance(m, str | bytes), m  # these sessions' frames are small: never a FrameJob or TextParts
    return isinstance(m, bytes) or orjson.loads(m)["type"] == "frame"


def session_with(
    c: Crowd, *ids: str, fps: int = 10, encoding: str = "binary", changes_only: bool = False, **limits: Any
) -> StreamSession:
    s = StreamSession(c, resolve, T0, Limits(**limits) if limits else None)
    send(s, T0, type="hello", fps=fps, encoding=encoding, changes_only=changes_only)
    if ids:
        send(s, T0, type="subscribe", avatars=list(ids))
    return s


def test_hello_answers_ready_and_subscribe_answers_the_index_table_and_a_full_frame() -> None:
    c, w = crowd()
    w.set("a", target("happy", transition_s=0.0), now=T0 - 1)
    s = session_with(c, "a", "ghost")
    out = s.advance(T0)
    ready, subscribed = texts(out)[:2]
    assert ready["type"] == "ready" and ready["fps"] == 10 and ready["encoding"] == "binary"
    assert ready["floats_per_avatar"] == 24 and ready["version"] == 1
    assert subscribed == {"type": "subscribed", "avatars": ["a", "ghost"]}
    (frame,) = frames(out)
    assert frame.seq == 0 and frame.t == T0 and frame.index.tolist() == [0, 1]
    np.testing.assert_array_equal(frame.fpa[1], np.zeros((2, 12)))
    np.testing.assert_array_equal(frame.fpa[0], evaluate([View(c, ["a"])], T0)[1][0].astype(np.float32))


def test_ticks_follow_the_grid_without_drift() -> None:
    c, w = crowd()
    w.set("a", target("happy"), now=T0)
    s = session_with(c, "a", fps=60)
    s.advance(T0)
    times = []
    for _ in range(6000):  # 100 s of ticks, each advance() exactly at the deadline the session asked for
        deadline = s.next_deadline()
        assert deadline is not None
        (frame,) = frames(s.advance(deadline))
        times.append(frame.t)
    k = np.arange(1, 6001)
    np.testing.assert_allclose(times, T0 + k / 60, rtol=0, atol=1e-6)
    assert s.skipped == 0 and s.frames == 6001


def test_nothing_is_sent_before_the_deadline() -> None:
    c, _ = crowd()
    s = session_with(c, "a")
    s.advance(T0)
    assert s.next_deadline() == pytest.approx(T0 + 0.1)
    assert s.advance(T0 + 0.05) == []


def test_a_late_advance_sends_one_frame_of_the_latest_tick_and_counts_the_rest() -> None:
    c, _ = crowd()
    s = session_with(c, "a", "b")
    s.advance(T0)
    out = s.advance(T0 + 10.03)  # 100 ticks late: a client that stopped reading, or a busy server
    (frame,) = frames(out)
    assert frame.t == pytest.approx(T0 + 10.0) and frame.skipped == 99 and frame.seq == 1
    assert s.skipped == 99
    (again,) = frames(s.advance(s.next_deadline() or 0.0))
    assert again.skipped == 0 and again.t == pytest.approx(T0 + 10.1)


def test_changes_only_sends_just_the_avatars_that_moved() -> None:
    c, w = crowd()
    w.set("still", target("happy", transition_s=0.0), now=T0 - 5)
    w.set("moving", target("sad", transition_s=1.0), now=T0)
    s = session_with(c, "still", "moving", changes_only=True)
    (first,) = frames(s.advance(T0))
    assert first.index.tolist() == [0, 1] and first.flags == 0
    (second,) = frames(s.advance(T0 + 0.1))
    assert second.index.tolist() == [1] and second.flags & FLAG_CHANGES_ONLY
    for k in range(2, 12):
        s.advance(T0 + k / 10)
    assert frames(s.advance(T0 + 1.2)) == []  # settled: nothing moved, nothing sent
    w.set("still", target("angry", transition_s=0.5), now=T0 + 1.25)
    (third,) = frames(s.advance(T0 + 1.3))
    assert third.index.tolist() == [0]


def test_a_put_shows_in_the_next_frame_and_moves_smoothly_over_transition_s() -> None:
    c, w = crowd()
    w.set("a", target("happy", transition_s=0.0), now=T0 - 1)
    s = session_with(c, "a", fps=50)
    s.advance(T0)
    w.set("a", target("sad", "angry", transition_s=0.6, bias=0.5), now=T0 + 0.005)
    track = [frames(s.advance(T0 + k / 50))[0].fpa[0] for k in range(1, 40)]
    steps = np.abs(np.diff(np.array(track), axis=0)).max(axis=(1, 2))
    assert steps[:29].max() < 0.2 and steps[:29].min() > 0  # moving, in small steps, over 0.6 s
    np.testing.assert_array_equal(track[-1], track[-2])  # then at rest


def test_json_frames_show_what_polling_shows_at_the_same_t() -> None:
    c, w = crowd()
    w.set("a", target("happy", "sad", transition_s=2.0, symmetric_source="mean"), now=T0)
    s = session_with(c, "a", "b", encoding="json")
    s.advance(T0)
    frame = frames(s.advance(T0 + 0.7))[0]
    polled = round_decimals(evaluate([View(c, ["a"])], frame["t"])[1][0])  # JSON faces show 6 decimals
    assert frame["avatars"]["a"]["left"] == polled[0].tolist()
    assert frame["avatars"]["a"]["right"] == polled[1].tolist()


def test_binary_and_json_frames_carry_the_same_faces() -> None:
    c, w = crowd()
    w.set("a", target("afraid", "relaxed", transition_s=1.0), now=T0)
    b, j = session_with(c, "a", encoding="binary"), session_with(c, "a", encoding="json")
    b.advance(T0)
    j.advance(T0)
    binary, text = frames(b.advance(T0 + 0.3))[0], frames(j.advance(T0 + 0.3))[0]
    assert binary.t == text["t"]
    # float32 of the face, and the face to 6 decimals (core.decimals): within half a millionth and a float32 step.
    np.testing.assert_allclose(
        binary.fpa[0], [text["avatars"]["a"][k] for k in ("left", "right")], rtol=0, atol=5e-7 + 6e-8
    )


def test_play_makes_self_the_last_index_and_ended_comes_once() -> None:
    c, _ = crowd()
    s = session_with(c, "a")
    s.advance(T0)
    flow = {"left": [{"t": 0, "emotion": {"keyword": "happy"}}, {"t": 0.25, "emotion": {"keyword": "sad"}}]}
    send(s, T0 + 0.01, type="play", flow=flow, transition_s=0)
    out = s.advance(T0 + 0.01)
    assert {"type": "subscribed", "avatars": ["a", "self"]} in texts(out)
    ended = []
    for k in range(1, 10):
        ended += [m for m in texts(s.advance(T0 + k / 10)) if m["type"] == "ended"]
    assert ended == [{"type": "ended", "avatar": "self", "t": pytest.approx(T0 + 0.26)}]


def test_set_moves_self_and_unsubscribe_self_stops_it() -> None:
    c, _ = crowd()
    s = session_with(c)
    assert s.next_deadline() == -math.inf  # the ready message waits
    s.advance(T0)
    assert s.next_deadline() == T0 + 60.0  # nothing subscribed: only the idle timeout
    send(s, T0, type="set", target={"left": {"keyword": "happy"}, "transition_s": 0})
    out = s.advance(T0)
    assert {"type": "subscribed", "avatars": ["self"]} in texts(out)
    (frame,) = frames(out)
    assert frame.index.tolist() == [0] and frame.fpa[0].any()
    send(s, T0 + 0.1, type="unsubscribe", avatars=["self"])
    assert texts(s.advance(T0 + 0.1)) == [{"type": "subscribed", "avatars": []}]
    assert frames(s.advance(T0 + 0.5)) == []


def test_bad_messages_get_errors_and_the_session_goes_on() -> None:
    c, _ = crowd()
    s = session_with(c, "a")
    s.advance(T0)
    send(s, T0, type="subscribe", avatars=["no/slash"])
    send(s, T0, type="set", target={"left": {"keyword": "hapy"}})
    send(s, T0, type="play", flow={"left": [{"t": 2, "emotion": {"keyword": "sad"}}, {"t": 1, "emotion": {}}]})
    send(s, T0, type="dance")
    errors = [m for m in texts(s.advance(T0 + 0.1)) if m["type"] == "error"]
    assert [e["error"] for e in errors] == ["invalid_message", "unknown_keyword", "invalid_flow", "invalid_message"]
    assert errors[1]["suggestions"][0] == "happy"
    assert s.close is None
    assert frames(s.advance(T0 + 0.2))


def test_too_many_subscriptions_is_an_error_and_changes_nothing() -> None:
    c, _ = crowd()
    s = session_with(c, "a", "b", max_subscriptions=3)
    s.advance(T0)
    send(s, T0, type="subscribe", avatars=["b", "c", "d"])
    (error,) = texts(s.advance(T0))
    assert error["error"] == "too_many_subscriptions"
    assert s.avatars == ["a", "b"]


@pytest.mark.parametrize(
    ("data", "code"),
    [
        pytest.param("{not json", CLOSE_UNSUPPORTED, id="malformed"),
        pytest.param(b"\x00\x01", CLOSE_UNSUPPORTED, id="binary"),
        pytest.param('{"type":"ping","x":"' + "x" * 5000 + '"}', CLOSE_TOO_BIG, id="too-big"),
    ],
)
def test_protocol_abuse_closes_with_its_code(data: str | bytes, code: int) -> None:
    c, _ = crowd()
    s = session_with(c, "a", max_message_bytes=4096)
    s.receive(data, T0 + 0.01)
    assert s.close is not None and s.close.code == code
    s.advance(T0 + 0.01)
    assert s.next_deadline() == -math.inf  # the driver closes at once


def test_more_messages_than_the_rate_allows_close_1008() -> None:
    c, _ = crowd()
    s = session_with(c, messages_per_s=10, message_burst=5)
    for i in range(4):
        send(s, T0 + i * 0.001, type="ping")
    assert s.close is None
    send(s, T0 + 0.005, type="ping")
    assert s.close is not None and s.close.code == CLOSE_POLICY
    slow = session_with(c, messages_per_s=10, message_burst=5)
    for i in range(100):  # at the allowed rate, reading the replies: never closed
        send(slow, T0 + 0.1 * (i + 1), type="ping")
        slow.advance(T0 + 0.1 * (i + 1))
    assert slow.close is None


def test_a_client_that_sends_but_never_reads_is_closed_1008() -> None:
    c, _ = crowd()
    s = session_with(c, max_pending_replies=8, messages_per_s=1000)
    for i in range(20):
        send(s, T0 + i * 0.01, type="ping")
    assert s.close is not None and s.close.code == CLOSE_POLICY


def test_an_idle_session_closes_normally() -> None:
    c, _ = crowd()
    s = session_with(c, idle_timeout_s=5.0)
    s.advance(T0)
    assert s.advance(T0 + 4.9) == [] and s.close is None
    s.advance(T0 + 5.0)
    assert s.close is not None and s.close.code == CLOSE_NORMAL


def test_with_keys_the_first_message_must_be_a_hello_with_a_read_key() -> None:
    c, _ = crowd()
    good = StreamSession(c, resolve, T0, authorize=lambda key: key == "read-key-1")
    send(good, T0, type="hello", key="read-key-1")
    send(good, T0, type="subscribe", avatars=["a"])
    assert good.close is None and frames(good.advance(T0))
    for first in ({"type": "subscribe", "avatars": ["a"]}, {"type": "hello", "key": "wrong-key"}, {"type": "x"}):
        s = StreamSession(c, resolve, T0, authorize=lambda key: key == "read-key-1")
        send(s, T0, **first)
        assert s.close is not None and s.close.code == CLOSE_POLICY
        assert "wrong-key" not in s.close.reason


def test_ping_answers_pong_with_counters() -> None:
    c, _ = crowd()
    s = session_with(c, "a")
    s.advance(T0)
    send(s, T0 + 0.05, type="ping")
    (pong,) = texts(s.advance(T0 + 0.05))
    assert pong == {"type": "pong", "t": T0 + 0.05, "frames": 1, "skipped": 0}


def test_memory_stays_bounded_whatever_the_client_does() -> None:
    c, w = crowd()
    for i in range(200):
        w.set(f"a{i}", target("happy", transition_s=100.0), now=T0)
    s = session_with(c, *[f"a{i}" for i in range(200)], fps=120)
    s.advance(T0)
    # However long advance() is not called, it returns at most the replies and one frame.
    for late in (1.0, 60.0, 3600.0):
        out = s.advance(T0 + late)
        assert len(frames(out)) == 1 and len(out) == 1


def watched(c: Crowd, s: StreamSession) -> list[bool]:
    """Wire the crowd's notices to the session as the driver does; returns what touched() answered."""
    answers: list[bool] = []
    c.watch(lambda ids: answers.append(s.touched(ids)))
    return answers


def test_a_write_to_a_subscribed_avatar_is_pushed_at_once_off_the_grid() -> None:
    c, w = crowd()
    w.set("a", target("happy", transition_s=0.0), now=T0 - 1)
    s = session_with(c, "a", fps=10)
    clock = [T0]
    answers: list[bool] = []
    c.watch(lambda ids: answers.append(s.touched(ids, clock[0])))  # as the driver does, with the time

    def write(word: str, now: float, avatar_id: str = "a") -> None:
        clock[0] = now
        w.set(avatar_id, target(word, transition_s=0.0), now=now)

    s.advance(T0)  # the first frame, the client's own, takes no token: the bucket (2, refilled at 20/s) holds 2
    write("sad", T0 + 0.02, "b")  # not subscribed: nothing to push
    assert answers == [False] and s.next_deadline() == T0 + 0.1
    write("sad", T0 + 0.03)
    assert answers[-1] is True and s.next_deadline() == -math.inf
    (frame,) = frames(s.advance(T0 + 0.03))
    assert frame.t == pytest.approx(T0 + 0.03) and frame.seq == 1
    np.testing.assert_array_equal(frame.fpa[0], evaluate([View(c, ["a"])], T0 + 0.03)[1][0].astype(np.float32))
    # A second write before the tick is pushed too (2 - 1 + 0.4); a third finds 0.6 and waits for the tick, and
    # the grid has not moved.
    write("angry", T0 + 0.05)
    assert answers[-1] is True
    (second,) = frames(s.advance(T0 + 0.05))
    assert second.t == pytest.approx(T0 + 0.05) and second.seq == 2
    write("happy", T0 + 0.06)
    assert answers[-1] is False and s.next_deadline() == T0 + 0.1
    assert frames(s.advance(T0 + 0.06)) == []
    (tick,) = frames(s.advance(T0 + 0.1))
    assert tick.t == pytest.approx(T0 + 0.1) and tick.skipped == 0
    np.testing.assert_array_equal(tick.fpa[0], evaluate([View(c, ["a"])], T0 + 0.1)[1][0].astype(np.float32))
    # The tick took a token too: 0.6 - 1 + 1.2 = 0.8 at 0.12; a whole one again by 0.13.
    write("sad", T0 + 0.12)
    assert answers[-1] is False
    write("angry", T0 + 0.131)
    assert answers[-1] is True and frames(s.advance(T0 + 0.131))[0].t == pytest.approx(T0 + 0.131)


def test_without_the_time_touched_refills_the_push_bucket_as_of_the_last_frame() -> None:
    c, w = crowd()
    w.set("a", target("happy", transition_s=0.0), now=T0 - 1)
    s = session_with(c, "a", fps=10)
    s.advance(T0)
    for now in (T0 + 0.01, T0 + 0.02):  # two pushes: 2 - 1 + 0.2 = 1.2 left as of T0 + 0.02, less the second
        assert s.touched({"a"}, now) and frames(s.advance(now))
    answers = watched(c, s)  # touched(ids), no time
    w.set("a", target("sad", transition_s=0.0), now=T0 + 0.05)
    assert answers == [False]  # 1.2 - 1 as of the last frame (T0 + 0.02)
    assert s.touched({"a"}, T0 + 0.06)  # 0.2 + 0.8 as of the time given


def test_the_full_frame_after_a_subscribe_takes_no_push_token() -> None:
    c, w = crowd()
    w.set("a", target("happy", transition_s=0.0), now=T0 - 1)
    start = math.floor(T0) + 0.8  # 0.2 s before a tick of the 1 Hz grid
    s = StreamSession(c, resolve, start)
    send(s, start, type="hello", fps=1, encoding="binary")
    send(s, start, type="subscribe", avatars=["a"])
    assert len(frames(s.advance(start))) == 1  # the subscription's full frame: the client's own
    (tick,) = frames(s.advance(start + 0.2))
    assert tick.t == pytest.approx(start + 0.2)
    # The tick took one token, the full frame none: 2 - 1 + 0.1 * 2 >= 1, so the write is pushed (charged for
    # both, 0.2 + 0.2 = 0.4 would make it wait 0.8 s for the next tick).
    w.set("a", target("sad", transition_s=0.0), now=start + 0.3)
    assert s.touched({"a"}, start + 0.3)
    (pushed,) = frames(s.advance(start + 0.3))
    assert pushed.t == pytest.approx(start + 0.3)


@pytest.mark.parametrize("changes_only", [False, True], ids=["full", "changes_only"])
def test_frames_stay_under_twice_fps_whatever_the_writers_do(changes_only: bool) -> None:
    c, w = crowd()
    w.set("a", target("happy", transition_s=0.0), now=T0 - 1)
    s = session_with(c, "a", fps=10, changes_only=changes_only)
    clock = [T0]

    def hear(ids: AbstractSet[str] | None) -> None:  # as the driver does, with the time
        s.touched(ids, clock[0])

    c.watch(hear)
    s.advance(T0)
    sent: list[float] = []
    for i in range(1, 301):  # a write every 10 ms for 3 s, each followed by an advance, as the driver does
        now = clock[0] = T0 + i / 100
        w.set("a", target(("sad", "happy")[i % 2], transition_s=0.0), now=now)
        sent += [f.t for f in frames(s.advance(now))]
    # 2 * fps * W + PUSH_BURST frames at most in any W seconds (W = 3 s, and every 0.5 s window)...
    assert len(sent) <= 2 * 10 * 3 + PUSH_BURST
    assert max(sum(1 for u in sent if t <= u < t + 0.5) for t in sent) <= 2 * 10 * 0.5 + PUSH_BURST
    # ...and the bucket's whole rate is used: the writes the ticks do not show are pushed.
    assert len(sent) >= 2 * 10 * 3 - 2
    ticks = [t for t in sent if abs(t * 10 - round(t * 10)) < 1e-6]
    assert len(sent) - len(ticks) >= 10 * 3 - 2


def test_push_false_keeps_frames_on_the_grid_and_changes_only_pushes_only_what_changed() -> None:
    c, w = crowd()
    for i in "ab":
        w.set(i, target("happy", transition_s=0.0), now=T0 - 1)
    grid = StreamSession(c, resolve, T0)
    send(grid, T0, type="hello", fps=10, encoding="binary", push=False)
    send(grid, T0, type="subscribe", avatars=["a", "b"])
    assert texts(grid.advance(T0))[0]["push"] is False
    pushed = session_with(c, "a", "b", fps=10, changes_only=True)
    pushed.advance(T0)
    answers = [watched(c, grid), watched(c, pushed)]
    w.set("b", target("sad", transition_s=0.0), now=T0 + 0.04)
    assert answers == [[False], [True]]
    assert frames(grid.advance(T0 + 0.04)) == []
    (frame,) = frames(pushed.advance(T0 + 0.04))
    assert frame.flags & FLAG_CHANGES_ONLY and frame.index.tolist() == [1]


def test_a_replaced_crowd_pushes_and_an_unsubscribed_session_never_spins() -> None:
    c, w = crowd()
    w.set("a", target("happy", transition_s=0.0), now=T0 - 1)
    s = session_with(c, "a", fps=10)
    s.advance(T0)
    answers = watched(c, s)
    c.replace([])  # a snapshot (the Redis hub after a reconnect): any avatar may have changed
    assert answers == [True]
    send(s, T0 + 0.01, type="unsubscribe")
    assert texts(s.advance(T0 + 0.01))[0]["type"] == "subscribed"
    assert s.next_deadline() == T0 + 0.01 + Limits().idle_timeout_s  # the push was dropped with the subscription


def test_sessions_at_one_fps_tick_on_one_grid_whenever_they_said_hello() -> None:
    c, w = crowd()
    w.set("a", target("happy"), now=T0)
    early = session_with(c, "a", fps=60)
    late = StreamSession(c, resolve, T0 + 0.0123)
    send(late, T0 + 0.0123, type="hello", fps=60, encoding="binary")
    send(late, T0 + 0.0123, type="subscribe", avatars=["a"])
    early.advance(T0)
    (first,) = frames(late.advance(T0 + 0.0123))
    assert first.t == pytest.approx(T0 + 0.0123)  # the full frame of a subscription comes at once
    assert early.next_deadline() == late.next_deadline() == (round(T0 * 60) + 1) / 60
    for _ in range(5):
        deadline = early.next_deadline()
        assert deadline is not None and deadline == late.next_deadline()
        (a,) = frames(early.advance(deadline))
        (b,) = frames(late.advance(deadline))
        assert a.t == b.t and a.t * 60 == pytest.approx(round(a.t * 60))


def test_sessions_sharing_a_face_memo_send_what_each_computes_alone_and_a_write_invalidates_it() -> None:
    c, w = crowd()
    w.set("a", target("happy"), now=T0 - 1)
    w.set("a", target("sad", transition_s=10.0), now=T0)  # moving for the whole test
    memo = FaceMemo()

    def make(memo: FaceMemo | None) -> StreamSession:
        s = StreamSession(c, resolve, T0, memo=memo)
        send(s, T0, type="hello", fps=10, encoding="binary")
        send(s, T0, type="subscribe", avatars=["a"])
        s.advance(T0)
        return s

    one, two, alone = make(memo), make(memo), make(None)
    deadline = one.next_deadline()
    assert deadline is not None
    a, b, c0 = (frames(s.advance(deadline))[0] for s in (one, two, alone))
    np.testing.assert_array_equal(a.fpa, c0.fpa)
    np.testing.assert_array_equal(b.fpa, c0.fpa)
    # A write between two sessions' frames of one tick: the second shows it, as it would alone.
    deadline += 0.1
    (a,) = frames(one.advance(deadline))
    w.set("a", target("angry", transition_s=0.0), now=deadline - 0.5)
    (b,) = frames(two.advance(deadline))
    (c1,) = frames(alone.advance(deadline))
    np.testing.assert_array_equal(b.fpa, c1.fpa)
    assert not np.array_equal(a.fpa, b.fpa)


@pytest.mark.parametrize("encoding", ["binary", "json"])
def test_a_shared_frame_part_carries_each_sessions_own_header(encoding: str) -> None:
    c, w = crowd()
    w.set("a", target("happy"), now=T0 - 1)
    w.set("a", target("sad", transition_s=10.0), now=T0)
    memo = FaceMemo()
    sessions = []
    for memo_or_none in (memo, memo, None):
        s = StreamSession(c, resolve, T0, memo=memo_or_none)
        send(s, T0, type="hello", fps=10, encoding=encoding)
        send(s, T0, type="subscribe", avatars=["a", "b"])
        s.advance(T0)
        sessions.append(s)
    sessions[1].advance(T0 + 0.1)  # one frame ahead of the others
    sessions[1].advance(T0 + 0.2)
    out = [frames(s.advance(T0 + 0.3))[0] for s in sessions]  # the first computes, the second reuses
    if encoding == "binary":
        assert [(f.seq, f.skipped, f.t) for f in out] == [(1, 2, T0 + 0.3), (3, 0, T0 + 0.3), (1, 2, T0 + 0.3)]
        np.testing.assert_array_equal(out[0].fpa, out[2].fpa)
        np.testing.assert_array_equal(out[1].fpa, out[2].fpa)
    else:
        assert [(f["seq"], f["skipped"]) for f in out] == [(1, 2), (3, 0), (1, 2)]
        assert out[0]["avatars"] == out[1]["avatars"] == out[2]["avatars"]
