"""Tests of stream/records.py: states survive JSON exactly, so replicas compute the writer's faces."""

from __future__ import annotations

import dataclasses
import re

import numpy as np
import orjson
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from asymface.stream.crowd import ROW_ARRAYS, Crowd, Moves
from asymface.stream.pose import Targets
from asymface.stream.records import (
    Tombstone,
    decode_moves,
    decode_record,
    encode_moves,
    encode_state,
    encode_tombstone,
)
from asymface.stream.views import View, evaluate

from .helpers import BETA, crowd, flow, target


def test_a_transition_and_a_flow_round_trip_to_the_same_faces() -> None:
    c, w = crowd()
    w.set("a", target("sad", "happy", bias=0.3, transition_s=1.3, ease="cubic", symmetric_source="mean"), now=5.0)
    f = flow(
        {
            "left": {"clips": [{"emotion": {"keyword": "happy"}, "start": 0, "duration": 1}], "ease": "cubic"},
            "right": [{"t": 0, "emotion": {"vad": [0.1, 0.2, 0.3]}}, {"t": 2, "emotion": {"keyword": "afraid"}}],
            "bias": [{"t": 0, "value": -0.5}, {"t": 1.5, "value": 0.5, "ease": "linear"}],
            "loop": True,
        }
    )
    w.play("b", f, now=5.5, transition_s=0.25)
    replica = Crowd(BETA)
    replica.upsert([decode_record(encode_state(s)) for s in c.states()])  # type: ignore[misc]
    ids = ["a", "b"]
    for t in np.linspace(5.0, 9.0, 37):
        np.testing.assert_array_equal(evaluate([View(replica, ids)], t)[1], evaluate([View(c, ids)], t)[1])


def test_records_without_rev_start_with_the_id_for_the_redis_script() -> None:
    _, w = crowd()
    state = w.set("a", target("happy"), now=0.0)
    assert encode_state(state, with_rev=False).startswith(b'{"id":"a",')
    assert orjson.loads(encode_state(state))["rev"] == state.rev


def test_tombstones_round_trip() -> None:
    assert decode_record(encode_tombstone(Tombstone("x", 12))) == Tombstone("x", 12)


@pytest.mark.parametrize("data", [b"[]", b'{"id": "a"}', b'{"id":"a","rev":1,"flow":null,"origin":[1]}', b"nope"])
def test_garbage_is_a_value_error(data: bytes) -> None:
    with pytest.raises(ValueError, match=r"\w"):  # any message: the hub logs it and skips the record
        decode_record(data)


_FLOATS = st.floats(allow_nan=False, allow_infinity=False)
_ROWS = st.lists(st.lists(_FLOATS, min_size=10, max_size=10), min_size=1, max_size=8)


@given(origins=_ROWS, data=st.data())
@settings(max_examples=60, deadline=None)
def test_a_bulk_writes_records_are_encode_states_bytes(origins: list[list[float]], data: st.DataObject) -> None:
    """encode_moves, column by column, against encode_state of each of the moves' states: any floats (zeros of both
    signs, tiny and huge ones), ints where the wire allows them, every id character, any layering."""
    k = len(origins)
    rows = st.lists(st.lists(_FLOATS, min_size=10, max_size=10), min_size=k, max_size=k)
    numbers = st.one_of(_FLOATS, st.integers(-(10**6), 10**6))
    regions = st.lists(st.lists(st.floats(0, 1), min_size=4, max_size=4), min_size=k, max_size=k)
    moves = Moves(
        ids=data.draw(st.lists(st.from_regex(r"[A-Za-z0-9_.-]{1,64}", fullmatch=True), min_size=k, max_size=k)),
        now=data.draw(numbers),
        expires=data.draw(numbers),
        origins=np.array(origins),
        targets=np.array(data.draw(rows)),
        spans=data.draw(st.lists(numbers, min_size=k, max_size=k)),
        eases=data.draw(st.lists(st.integers(0, 5), min_size=k, max_size=k)),
        regions=np.array(data.draw(st.one_of(st.just([[1.0] * 4] * k), regions))),
        speaking=np.array(data.draw(st.lists(st.booleans(), min_size=k, max_size=k))),
    )
    assert encode_moves(moves) == b"\n".join(encode_state(s, with_rev=False) for s in moves.states())
    empty = dataclasses.replace(moves, ids=[], origins=moves.origins[:0], targets=moves.targets[:0], spans=[], eases=[])
    assert encode_moves(empty) == b""


def _bulk_lines(moves: Moves, rev: int) -> list[bytes]:
    """The message put_targets publishes: each record of encode_moves with the rev the script puts first."""
    return [b'{"rev":%d,' % rev + line[1:] for line in encode_moves(moves).split(b"\n")]


def test_a_bulk_message_decodes_to_the_moves_it_was_encoded_from() -> None:
    """decode_moves of a bulk write's message: the same moves, and the crowd file_moves makes of them is the one
    decode_record and upsert make; anything else (a flow, another rev or time, a repeated id, a bad pose, an old
    record without regions) is None, for decode_record to read one by one."""
    c, w = crowd()
    w.set("a", target("sad", transition_s=2.0), now=0.0)
    w.set("b", target("happy", regions={"mouth": 0.25}, speaking=True), now=0.0)
    ids = ["a", "b", "c", "d"]
    kinds = [target("angry", bias=i / 4, transition_s=[0.0, 0.5][i % 2], ease="linear") for i in range(4)]
    moves = c.moves(Targets.of(ids, kinds), 1.0, 60.0)
    lines = _bulk_lines(moves, 7)
    found = decode_moves(lines)
    assert found is not None and found[1] == 7
    decoded = found[0]
    for name in ("ids", "now", "expires", "spans", "eases"):
        assert getattr(decoded, name) == getattr(moves, name), name
    for name in ("origins", "targets", "regions", "speaking"):
        assert getattr(decoded, name).tobytes() == getattr(moves, name).tobytes(), name
    filed, upserted = Crowd(BETA), Crowd(BETA)
    filed.file_moves(decoded, 7)
    upserted.upsert([decode_record(line) for line in lines])  # type: ignore[misc]
    n = len(filed._states)
    for name in ROW_ARRAYS:
        assert getattr(filed, name)[:n].tobytes() == getattr(upserted, name)[:n].tobytes(), name
    assert [encode_state(filed.get(i)) for i in ids] == [encode_state(upserted.get(i)) for i in ids]  # type: ignore[arg-type]
    played = w.play("e", flow({"left": [{"t": 0, "emotion": {"keyword": "sad"}}]}), now=0.5)
    others = {
        "a flow": [*lines, encode_state(played)],
        "two revs": [*lines[:2], *_bulk_lines(moves, 8)[2:]],
        "a repeated id": [lines[0], lines[0]],
        "a bad pose": [lines[0].replace(b'"origin":[', b'"origin":[1e999,'), *lines[1:]],
        "no regions": [re.sub(rb',"regions":\[[^]]*\]', b"", lines[0]), *lines[1:]],
        "not JSON": [*lines, b"{"],
        "a tombstone": [*lines, encode_tombstone(Tombstone("z", 9))],
    }
    for name, message in others.items():
        assert decode_moves(message) is None, name
