"""api/avatars.plain_bulk against parse_bulk: the same targets, bit for bit, or None (never another reading)."""

from __future__ import annotations

import dataclasses
import json
from typing import Any

import numpy as np
import orjson
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from asymface.api.avatars import bulk_answer, parse_bulk, plain_bulk
from asymface.core.errors import AsymfaceError
from asymface.core.lexicon import build_lexicon
from asymface.stream.crowd import AvatarState
from asymface.stream.pose import Targets

from ..stream.helpers import assert_same_target
from .test_faces_plain import FACE_FIELDS, side

LEXICON = build_lexicon("")
LIMIT = 1000


def reference(raw: bytes) -> Targets | None:
    try:
        return parse_bulk(raw, LEXICON.resolve, LIMIT)
    except (ValueError, AsymfaceError):  # pydantic's ValidationError is a ValueError
        return None


def assert_same(raw: bytes) -> Targets | None:
    plain = plain_bulk(raw, LEXICON, LIMIT)
    if plain is None:
        return None
    ref = reference(raw)
    assert ref is not None, f"plain_bulk accepted what the wire models refuse: {raw[:200]!r}"
    assert plain.ids == ref.ids
    assert plain.poses.tobytes() == ref.poses.tobytes() and not plain.poses.flags.writeable
    assert (plain.spans, plain.eases, plain.regions, plain.speaking) == (
        ref.spans,
        ref.eases,
        ref.regions,
        ref.speaking,
    )
    assert {type(span) for span in plain.spans} == {float}
    for i in range(len(plain)):  # and one by one, as Targets
        assert_same_target(plain.target(i), ref.target(i))
    return plain


def body(avatars: dict[str, Any]) -> bytes:
    return json.dumps({"avatars": avatars}).encode()


target = st.fixed_dictionaries(
    {"left": side},
    optional={
        **FACE_FIELDS,
        "transition_s": st.one_of(st.floats(0, 3600), st.integers(0, 3600)),
        "ease": st.sampled_from(["linear", "smooth", "cubic", "step"]),
    },
)
ids = st.from_regex(r"[A-Za-z0-9_.-]{1,64}", fullmatch=True).filter(lambda i: i != "self")


@settings(max_examples=120, deadline=None)
@given(st.dictionaries(ids, target, min_size=1, max_size=30))
def test_valid_bulk_bodies_read_plainly_are_what_parse_bulk_reads(avatars: dict[str, Any]) -> None:
    assert assert_same(body(avatars)) is not None


def test_the_bench_body_is_read_plainly() -> None:
    one = {"left": {"keyword": "sad"}, "right": {"keyword": "happy"}, "transition_s": 0}
    assert assert_same(body({f"b{i}": one for i in range(500)})) is not None


OK = {"left": {"keyword": "sad"}}
OTHER: dict[str, dict[str, Any]] = {
    "an id with a space": {"a b": OK},
    "an id with a newline": {"a\n": OK},
    "an id too long": {"a" * 65: OK},
    "the reserved id": {"self": OK},
    "regions (another shape)": {"a": {**OK, "regions": {"mouth": 0.5}}},
    "speaking (another shape)": {"a": {**OK, "speaking": True}},
    "both (another shape)": {"a": {**OK, "both": {"dv": 0.1}}},
    "a transition too long": {"a": {**OK, "transition_s": 3600.5}},
    "a negative transition": {"a": {**OK, "transition_s": -1}},
    "an unknown ease": {"a": {**OK, "ease": "bounce"}},
    "a bool bias": {"a": {**OK, "bias": True}},
    "an unknown keyword": {"a": {"left": {"keyword": "hapy"}}},
    "keyword and vad": {"a": {"left": {"keyword": "sad", "vad": [0, 0, 0]}}},
    "a target not an object": {"a": ["left"]},
}


@pytest.mark.parametrize("name", list(OTHER))
def test_what_plain_bulk_does_not_read_goes_to_parse_bulk(name: str) -> None:
    assert plain_bulk(body(OTHER[name]), LEXICON, LIMIT) is None


@pytest.mark.parametrize("raw", [b"", b"{}", b'{"avatars": {}}', b'{"avatars": []}', b'{"avatars": {}, "x": 1}'])
def test_bodies_that_are_not_bulk_writes_go_to_parse_bulk(raw: bytes) -> None:
    assert plain_bulk(raw, LEXICON, LIMIT) is None


def test_more_than_the_limit_goes_to_parse_bulk() -> None:
    assert plain_bulk(body({"a": OK, "b": OK}), LEXICON, 1) is None


def test_a_moving_state_is_the_constructors() -> None:
    origin, pose = np.zeros(10), np.ones(10)
    fields: dict[str, Any] = {
        "start": 1.5,
        "transition_s": 0.5,
        "ease": 1,
        "origin": origin,
        "target": pose,
        "expires": 9.0,
        "regions": (1.0, 0.5, 1.0, 1.0),
        "speaking": True,
    }
    made = AvatarState.moving("a", **fields)
    built = AvatarState(id="a", rev=0, **fields)
    assert made.__dict__ == built.__dict__ | {"flow": None}
    assert dataclasses.asdict(made).keys() == dataclasses.asdict(built).keys()
    with pytest.raises(dataclasses.FrozenInstanceError):
        made.rev = 3  # type: ignore[misc]


@pytest.mark.parametrize("n", [0, 1, 3, 50])
def test_the_bulk_answer_is_the_dict_orjson_writes(n: int) -> None:
    """bulk_answer against orjson.dumps of the answer's dict, built from the states such a write stores."""
    now, rev, origin = 1797540450.711563, 7, np.zeros(10)
    ids = [f"a.{i}" if i % 2 else f"B-{i}_x" for i in range(n)]
    spans = [[0.0, 0.5, 3600.0, 1 / 3][i % 4] for i in range(n)]
    states = [
        AvatarState.moving(i, now, span, 1, origin, origin, 9e9, (1.0,) * 4, False, rev)
        for i, span in zip(ids, spans, strict=True)
    ]
    written = {s.id: {"rev": s.rev, "until": round(s.settle, 6)} for s in states}
    assert bulk_answer(ids, rev, now, spans) == orjson.dumps({"avatars": written, "count": n})
