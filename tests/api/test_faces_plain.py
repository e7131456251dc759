"""api/faces.plain_batch against validate + Gather: the same rows and groups, or None (never another reading).

plain_batch reads a batch of the common shape without pydantic models; anything it does not read plainly goes to
validate + Gather, which word the errors. So for every body, either plain_batch gives exactly Gather's Batch, or
it gives None; and it never accepts what the wire models refuse.
"""

from __future__ import annotations

import json
from typing import Any

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from asymface.api.faces import Batch, Gather, plain_batch, validate
from asymface.core.errors import AsymfaceError
from asymface.core.lexicon import build_lexicon
from asymface.core.retarget import load_profiles

LEXICON = build_lexicon("")
GATHER = Gather(LEXICON, load_profiles(None))
MOST = 10_000


def reference(raw: bytes) -> Batch | None:
    """The Batch validate + Gather make of `raw`, or None where they refuse it."""
    try:
        return GATHER(validate(raw, MOST), False)
    except (ValueError, AsymfaceError):  # pydantic's ValidationError is a ValueError
        return None


def assert_same(raw: bytes) -> Batch | None:
    """plain_batch's reading of raw is validate + Gather's, or None; returns the plain one."""
    plain = plain_batch(raw, MOST, LEXICON)
    if plain is None:
        return None
    ref = reference(raw)
    assert ref is not None, f"plain_batch accepted what the wire models refuse: {raw[:200]!r}"
    assert plain.rows.tobytes() == ref.rows.tobytes()  # bit for bit, -0.0 included
    assert plain.groups.keys() == ref.groups.keys()
    for key, members in plain.groups.items():
        assert members.tolist() == ref.groups[key].tolist()
    assert not plain.plans and not ref.plans
    return plain


def body(faces: list[Any]) -> bytes:
    return json.dumps({"faces": faces}).encode()  # json: integers past 64 bits too


number = st.one_of(st.floats(-1, 1, allow_nan=False), st.integers(-1, 1), st.sampled_from([-0.0, 1e-300, 0.1 + 0.2]))
vad = st.lists(number, min_size=3, max_size=3)
keyword = st.sampled_from(["happy", "Sad", " angry ", "relaxed", "bored"])
edits = st.fixed_dictionaries(
    {},
    optional={"dv": st.floats(-2, 2), "da": st.integers(-2, 2), "dd": st.floats(-2, 2), "weight": st.floats(-1, 3)},
)
side = st.builds(
    lambda e, given: {**e, **given},
    edits,
    st.one_of(vad.map(lambda v: {"vad": v}), keyword.map(lambda k: {"keyword": k})),
)
#: The fields of a face beside its sides, as plain_batch reads them (test_avatars_plain adds its own).
FACE_FIELDS = {
    "right": st.one_of(st.none(), side),
    "bias": st.floats(-1, 1),
    "inter_face": st.floats(-1, 1),
    "bias_valence_weight": st.floats(0, 1),
    "symmetric_source": st.sampled_from(["left", "mean", "right"]),
}
face = st.fixed_dictionaries({"left": side}, optional=FACE_FIELDS)


@settings(max_examples=150, deadline=None)
@given(st.lists(face, min_size=1, max_size=40))
def test_valid_batches_read_plainly_are_what_gather_reads(faces: list[dict[str, Any]]) -> None:
    assert assert_same(body(faces)) is not None


def test_the_bench_batch_is_read_plainly() -> None:
    faces = [{"left": {"vad": [round(i / 1000 - 0.5, 3), 0.2, -0.1]}, "bias": 0.1} for i in range(1000)]
    assert assert_same(body(faces)) is not None


GOOD = {"left": {"keyword": "sad", "vad": None}, "right": {"vad": [0.1, 0, -1], "keyword": None}, "bias": 1}

REFUSED_OR_OTHER: dict[str, Any] = {
    "a bool in a vad": [{"left": {"vad": [True, 0, 0]}}],
    "a string number": [{"left": {"vad": ["0.5", 0, 0]}}],
    "a null edit": [{"left": {"vad": [0, 0, 0], "dv": None}}],
    "a bool bias": [{"left": {"keyword": "sad"}, "bias": False}],
    "a vad out of range": [{"left": {"vad": [1.5, 0, 0]}}],
    "a huge integer": [{"left": {"vad": [10**400, 0, 0]}}],
    "a huge integer beside a float": [{"left": {"vad": [0.5, 10**400, 0]}}],  # (sum() overflows)
    "a null in a vad": [{"left": {"vad": [0, None, 0]}}],
    "a dict in a vad": [{"left": {"vad": [0, 0, {}]}}],
    "a bool beside a true string": [{"left": {"keyword": "sad", "dv": True}, "symmetric_source": "true"}],
    "a vad of two": [{"left": {"vad": [0, 0]}}],
    "a nested vad": [{"left": {"vad": [[0], 0, 0]}}],
    "keyword and vad": [{"left": {"keyword": "sad", "vad": [0, 0, 0]}}],
    "neither": [{"left": {"dv": 0.1}}],
    "an unknown keyword": [{"left": {"keyword": "hapy"}}],
    "an empty keyword": [{"left": {"keyword": ""}}],
    "a keyword too long": [{"left": {"keyword": "a" * 201}}],
    "a keyword not a string": [{"left": {"keyword": 3}}],
    "an unknown field": [{"left": {"keyword": "sad"}, "colour": 1}],
    "an unknown side field": [{"left": {"keyword": "sad", "colour": 1}}],
    "a source not listed": [{"left": {"keyword": "sad"}, "symmetric_source": "both"}],
    "a source not a string": [{"left": {"keyword": "sad"}, "symmetric_source": ["left"]}],
    "no left": [{"right": {"keyword": "sad"}}],
    "a null left": [{"left": None}],
    "a face not an object": [["left"]],
    "both edits (another shape)": [{"left": {"keyword": "sad"}, "both": {"dv": 0.1}}],
    "outputs (another shape)": [{"left": {"keyword": "sad"}, "outputs": ["arkit"]}],
    "a custom beta (another shape)": [{"left": {"keyword": "sad"}, "beta": None}],
    "c out of range": [{"left": {"keyword": "sad"}, "bias_valence_weight": -0.1}],
    "a good face after a bad one": [{"left": {"vad": [2, 0, 0]}}, GOOD],
}


@pytest.mark.parametrize("name", list(REFUSED_OR_OTHER))
def test_what_plain_batch_does_not_read_goes_to_gather(name: str) -> None:
    assert plain_batch(body(REFUSED_OR_OTHER[name]), MOST, LEXICON) is None


@pytest.mark.parametrize(
    "raw",
    [
        b"",
        b"[]",
        b'{"faces": []}',
        b'{"faces": {}}',
        b'{"faces": [], "x": 1}',
        b'{"faces":',
        b"NaN",
        b'{"faces": [NaN]}',
    ],
)
def test_bodies_that_are_not_batches_go_to_validate(raw: bytes) -> None:
    assert plain_batch(raw, MOST, LEXICON) is None


def test_nan_and_infinity_are_refused() -> None:
    for text in ("NaN", "Infinity", "-Infinity", "1e999"):
        raw = b'{"faces": [{"left": {"vad": [' + text.encode() + b", 0, 0]}}]}"
        assert plain_batch(raw, MOST, LEXICON) is None, text


def test_more_than_most_goes_to_validate() -> None:
    raw = body([GOOD] * 3)
    assert plain_batch(raw, 2, LEXICON) is None
    assert assert_same(raw) is not None


def test_explicit_nulls_and_integers_read_as_the_models_read_them() -> None:
    plain = assert_same(json.dumps({"faces": [GOOD, {**GOOD, "right": None}]}).encode())
    assert plain is not None
    assert np.array_equal(plain.rows[1, 0:3], plain.rows[1, 3:6])  # right null: left copied
