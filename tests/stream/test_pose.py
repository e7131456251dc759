"""Tests of stream/pose.py: targets compile to poses whose faces are POST /v1/face's, eases, the symmetric mix."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from asymface.core.asymmetry import compose
from asymface.core.errors import InvalidParameter, InvalidVad, UnknownKeyword
from asymface.core.flows import EASES
from asymface.core.parts import ASYMMETRIC, FPA_HIGH, FPA_LOW, SYMMETRIC
from asymface.stream.frames import FullFrames, encode_binary
from asymface.stream.pose import (
    BLEND_BLOCK,
    FACES_BLOCK,
    NEUTRAL_POSE,
    POSE_SIZE,
    blend,
    blended_faces,
    ease_weight,
    faces,
    parse_target,
)

from .helpers import BETA, resolve

HAPPY = np.array(resolve("happy"))
SAD = np.array(resolve("sad"))


def _face_of_body(doc: dict[str, Any]) -> tuple[np.ndarray, np.ndarray]:
    """What POST /v1/face computes for `doc` (api/face.py's reading), straight through compose."""

    def side(e: dict[str, Any]) -> tuple[list[float], list[float], float]:
        base = list(resolve(e["keyword"])) if "keyword" in e else e["vad"]
        return base, [e.get("dv", 0.0), e.get("da", 0.0), e.get("dd", 0.0)], e.get("weight", 0.0)

    left = side(doc["left"])
    right = side(doc.get("right", doc["left"]))
    both = doc.get("both", {})
    return compose(
        np.array([left[0], right[0]], dtype=np.float64),
        BETA,
        delta=np.array([left[1], right[1]]),
        weight=np.array([left[2], right[2]]),
        both_delta=np.array([both.get("dv", 0.0), both.get("da", 0.0), both.get("dd", 0.0)]),
        both_weight=both.get("weight", 0.0),
        inter_face=doc.get("inter_face", 0.0),
        bias=doc.get("bias", 0.0),
        bias_valence_weight=doc.get("bias_valence_weight", 0.25),
        symmetric_source=doc.get("symmetric_source", "left"),
    )


BODIES = [
    pytest.param({"left": {"keyword": "happy"}}, id="symmetric"),
    pytest.param({"left": {"keyword": "neutral"}, "right": {"keyword": "happy"}, "bias": -0.3}, id="smirk"),
    pytest.param(
        {"left": {"keyword": "sad", "weight": 0.5, "dv": -0.2}, "right": {"vad": [0.8, 0.37, 0.41], "da": 0.3}},
        id="edits-per-side",
    ),
    pytest.param(
        {"left": {"keyword": "angry"}, "both": {"weight": 2.5, "dd": 1.5}, "inter_face": 0.4}, id="both-edits-clamped"
    ),
    pytest.param(
        {"left": {"keyword": "sad"}, "right": {"keyword": "happy"}, "symmetric_source": "mean", "bias": 0.6},
        id="mean-source",
    ),
    pytest.param(
        {"left": {"keyword": "afraid"}, "right": {"keyword": "relaxed"}, "symmetric_source": "right", "inter_face": -1},
        id="right-source",
    ),
    pytest.param({"left": {"keyword": "sad"}, "bias": 1.0, "bias_valence_weight": 1.0}, id="full-bias"),
]


@pytest.mark.parametrize("doc", BODIES)
def test_a_rested_target_shows_the_face_post_face_gives(doc: dict[str, Any]) -> None:
    t = parse_target(doc, resolve)
    vad, fpa = faces(t.pose[None], BETA)
    want_vad, want_fpa = _face_of_body(doc)
    # Up to the last bit of a matmul: (2, 3) @ beta and (1, 2, 3) @ beta take different numpy loops.
    np.testing.assert_allclose(fpa[0], want_fpa, rtol=0, atol=1e-12)
    np.testing.assert_allclose(vad[0], want_vad, rtol=0, atol=1e-12)


@pytest.mark.parametrize(("source", "s"), [("left", 0.0), ("mean", 0.5), ("right", 1.0)])
def test_the_symmetric_mix_is_compose_s_literal_bit_for_bit(source: str, s: float) -> None:
    rng = np.random.default_rng(7)
    pose = np.zeros((500, POSE_SIZE))
    pose[:, :6] = rng.uniform(-1.5, 1.5, (500, 6))
    pose[:, 6] = rng.uniform(-1, 1, 500)
    pose[:, 7] = rng.uniform(-1, 1, 500)
    pose[:, 8] = rng.uniform(0, 1, 500)
    pose[:, 9] = s
    vad, fpa = faces(pose, BETA)
    want_vad, want_fpa = compose(
        pose[:, :6].reshape(500, 2, 3),
        BETA,
        inter_face=pose[:, 6],
        bias=pose[:, 7],
        bias_valence_weight=pose[:, 8],
        symmetric_source=source,  # type: ignore[arg-type]
    )
    np.testing.assert_array_equal(fpa, want_fpa)
    np.testing.assert_array_equal(vad, want_vad)


def test_a_mix_between_sources_cross_fades_only_the_symmetric_fpas() -> None:
    pose = parse_target({"left": {"keyword": "sad"}, "right": {"keyword": "happy"}, "bias": 0.3}, resolve).pose
    poses = np.repeat(pose[None], 3, axis=0)
    poses[:, 9] = [0.0, 0.25, 1.0]
    _, fpa = faces(poses, BETA)
    np.testing.assert_allclose(fpa[1][:, SYMMETRIC], 0.75 * fpa[0][:, SYMMETRIC] + 0.25 * fpa[2][:, SYMMETRIC])
    np.testing.assert_array_equal(fpa[1][:, ASYMMETRIC], fpa[0][:, ASYMMETRIC])


def test_the_neutral_pose_is_the_zero_face() -> None:
    vad, fpa = faces(NEUTRAL_POSE[None], BETA)
    np.testing.assert_array_equal(fpa[0], np.zeros((2, 12)))
    np.testing.assert_array_equal(vad[0], np.zeros((2, 3)))


def test_faces_never_mutate_their_poses() -> None:
    pose = parse_target({"left": {"keyword": "sad"}, "symmetric_source": "mean"}, resolve).pose[None].copy()
    before = pose.copy()
    faces(pose, BETA)
    np.testing.assert_array_equal(pose, before)


@pytest.mark.parametrize("column_major", [True, False])
def test_a_crowd_composed_in_blocks_is_one_compose_call_bit_for_bit(column_major: bool) -> None:
    rng = np.random.default_rng(7)
    n = 2 * FACES_BLOCK + 123  # two whole blocks and a short one
    rows = np.empty((n, POSE_SIZE))
    rows[:, 0:6] = rng.uniform(-1.3, 1.3, (n, 6))  # edited side VADs, beyond the cube before the clamp
    rows[:, 6] = rng.uniform(-1, 1, n)
    rows[:, 7] = np.where(rng.random(n) < 0.3, 0.0, rng.uniform(-1, 1, n))
    rows[:, 8] = rng.uniform(0, 1, n)
    rows[:, 9] = np.where(rng.random(n) < 0.5, 0.0, rng.choice([0.5, 1.0, 0.25], n))
    pose = np.asfortranarray(rows) if column_major else rows
    vad, fpa = faces(pose, BETA)
    # The same faces pose by pose, each one compose call (and the mixing faces() applies after it).
    one_vad, one_fpa = zip(*(faces(row[None], BETA) for row in rows), strict=True)
    assert np.array_equal(vad, np.concatenate(one_vad)) and np.array_equal(fpa, np.concatenate(one_fpa))
    assert vad.flags.f_contiguous == column_major and fpa.flags.f_contiguous == column_major


@pytest.mark.parametrize(
    ("ease", "weights"),
    [
        pytest.param("linear", [0.0, 0.25, 0.5, 1.0], id="linear"),
        pytest.param("smooth", [0.0, 0.15625, 0.5, 1.0], id="smooth"),
        pytest.param("cubic", [0.0, 0.25, 0.5, 1.0], id="cubic-through-two-keys-is-the-line"),
        pytest.param("step", [0.0, 0.0, 0.0, 1.0], id="step"),
    ],
)
def test_ease_weights(ease: str, weights: list[float]) -> None:
    u = np.array([0.0, 0.25, 0.5, 1.0])
    w = ease_weight(np.full(4, EASES.index(ease), dtype=np.int8), u)
    np.testing.assert_allclose(w, weights, rtol=0, atol=1e-15)


def test_blend_is_exact_at_both_ends() -> None:
    a = np.array([[0.1, 0.7, -0.3, 0.3, 0.3, 0.3, 0.1, 0.2, 0.25, 0.0]])
    b = np.array([[0.9, -0.2, 0.33, 0.1, 0.2, 0.4, -0.5, 0.7, 0.5, 1.0]])
    np.testing.assert_array_equal(blend(a, b, np.array([0.0])), a)
    np.testing.assert_array_equal(blend(a, b, np.array([1.0])), b)


pose_values = st.lists(st.floats(-3, 3), min_size=6, max_size=6)


@settings(max_examples=100, deadline=None)
@given(pose_values, st.floats(-1, 1), st.floats(-1, 1), st.floats(0, 1), st.floats(0, 1))
def test_faces_stay_in_range_and_finite(vads: list[float], inter: float, bias: float, c: float, s: float) -> None:
    pose = np.array([[*vads, inter, bias, c, s]])
    vad, fpa = faces(pose, BETA)
    assert np.isfinite(fpa).all() and np.isfinite(vad).all()
    assert (fpa >= FPA_LOW).all() and (fpa <= FPA_HIGH).all()
    assert (np.abs(vad) <= 1.0).all()


@pytest.mark.parametrize(
    ("doc", "error", "field"),
    [
        pytest.param({}, InvalidParameter, "target.left", id="no-left"),
        pytest.param({"left": {"keyword": "happy"}, "mood": 1}, InvalidParameter, "target.mood", id="unknown-field"),
        pytest.param({"left": {"keyword": "happy", "vad": [0, 0, 0]}}, InvalidParameter, "target.left", id="both"),
        pytest.param({"left": {"vad": [0, 0, 1.5]}}, InvalidVad, "target.left.vad.dominance", id="vad-range"),
        pytest.param({"left": {"vad": [0, 0]}}, InvalidVad, "target.left.vad", id="vad-shape"),
        pytest.param({"left": {"vad": [0, True, 0]}}, InvalidVad, "target.left.vad.arousal", id="bool-is-not-a-number"),
        pytest.param({"left": {"keyword": "happy", "weight": 3.5}}, InvalidParameter, "left.weight", id="weight"),
        pytest.param({"left": {"keyword": "happy"}, "bias": "0.5"}, InvalidParameter, "target.bias", id="string"),
        pytest.param({"left": {"keyword": "happy"}, "transition_s": -1}, InvalidParameter, "transition_s", id="t<0"),
        pytest.param({"left": {"keyword": "happy"}, "ease": "bounce"}, InvalidParameter, "target.ease", id="ease"),
        pytest.param(
            {"left": {"keyword": "happy"}, "symmetric_source": "both"}, InvalidParameter, "symmetric_source", id="src"
        ),
        pytest.param({"left": {"keyword": "happy"}, "both": {"keyword": "x"}}, InvalidParameter, "keyword", id="kw"),
        pytest.param({"left": {"keyword": ""}}, InvalidParameter, "target.left.keyword", id="empty-keyword"),
    ],
)
def test_bad_targets_name_their_field(doc: dict[str, Any], error: type[Exception], field: str) -> None:
    with pytest.raises(error) as info:
        parse_target(doc, resolve)
    assert isinstance(info.value, InvalidParameter | InvalidVad)
    assert field in info.value.field and info.value.field.split(".")[-1] in str(info.value)


def test_an_unknown_keyword_keeps_its_suggestions() -> None:
    with pytest.raises(UnknownKeyword) as info:
        parse_target({"left": {"keyword": "hapy"}}, resolve)
    assert "happy" in info.value.suggestions


def test_right_defaults_to_left_and_none_counts_as_absent() -> None:
    t = parse_target({"left": {"keyword": "sad"}, "right": None, "bias": None, "ease": None}, resolve)
    np.testing.assert_array_equal(t.pose[0:3], t.pose[3:6])
    assert t.pose[7] == 0.0 and t.transition_s == 0.5 and EASES[t.ease] == "smooth"


def _crowd_poses(rng: np.random.Generator, n: int) -> np.ndarray:
    """n poses (n, 10) row-major over every range a pose takes, some of them exactly on the bounds."""
    rows = np.empty((n, POSE_SIZE))
    rows[:, 0:6] = rng.uniform(-1.3, 1.3, (n, 6))
    rows[:, 6] = rng.uniform(-1, 1, n)
    rows[:, 7] = np.where(rng.random(n) < 0.3, 0.0, rng.uniform(-1, 1, n))
    rows[:, 8] = rng.uniform(0, 1, n)
    rows[:, 9] = np.where(rng.random(n) < 0.5, 0.0, rng.choice([0.5, 1.0, 0.25], n))
    edge = rng.random((n, 6)) < 0.05
    rows[:, 0:6][edge] = rng.choice([-1.0, 0.0, 1.0, 1e-300, -1e-300], int(edge.sum()))
    return rows


@settings(max_examples=12, deadline=None)
@given(
    st.integers(1, 3 * FACES_BLOCK),
    st.integers(0, 2**32 - 1),
    st.booleans(),
)
def test_faces_into_float32_are_the_float64_faces_cast_bit_for_bit(n: int, seed: int, column_major: bool) -> None:
    rows = _crowd_poses(np.random.default_rng(seed), n)
    pose = np.asfortranarray(rows) if column_major else rows
    want_vad, want_fpa = faces(pose, BETA)
    full = FullFrames(n)  # the records' float32 faces: strides (100, 48, 4), as a binary frame holds them
    vad, fpa = faces(pose, BETA, fpa32=full.fpa)
    assert fpa is full.fpa
    assert np.array_equal(want_fpa.astype(np.float32).view(np.uint32), full.fpa.view(np.uint32))
    np.testing.assert_array_equal(vad, want_vad)
    # The frame of the faces written in place is the frame of the float64 faces.
    assert full.frame(3, 1.5) == encode_binary(3, 1.5, np.arange(n), want_fpa) == FullFrames(n).frame(3, 1.5, want_fpa)


@pytest.mark.parametrize("n", [1, FACES_BLOCK - 1, FACES_BLOCK, FACES_BLOCK + 1, 2 * FACES_BLOCK + 123])
def test_faces_into_a_contiguous_float32_array_at_block_edges(n: int) -> None:
    pose = np.asfortranarray(_crowd_poses(np.random.default_rng(n), n))
    out = np.full((n, 2, 12), np.nan, dtype=np.float32)
    faces(pose, BETA, fpa32=out)
    np.testing.assert_array_equal(out, faces(pose, BETA)[1].astype(np.float32))


@pytest.mark.parametrize(
    "out",
    [np.zeros((5, 2, 12)), np.zeros((4, 2, 12), dtype=np.float32), np.zeros((5, 24), dtype=np.float32)],
    ids=["float64", "too-few", "flat"],
)
def test_faces_into_a_wrong_array_names_it(out: np.ndarray) -> None:
    with pytest.raises(ValueError, match=r"fpa32 must be \(5, 2, 12\) float32"):
        faces(np.zeros((5, POSE_SIZE)), BETA, fpa32=out)


@pytest.mark.parametrize("n", [BLEND_BLOCK - 1, BLEND_BLOCK + 1, 2 * BLEND_BLOCK + 77])
@pytest.mark.parametrize("in_place", [True, False])
def test_a_crowd_blended_in_blocks_is_the_whole_formula_bit_for_bit(n: int, in_place: bool) -> None:
    rng = np.random.default_rng(n)
    a = np.asfortranarray(_crowd_poses(rng, n))
    b = np.asfortranarray(_crowd_poses(rng, n))
    w = np.where(rng.random(n) < 0.1, rng.choice([0.0, 1.0], n), rng.random(n))
    want = b * w[:, None] + a * (1.0 - w[:, None])
    before_a, before_b = a.copy(), b.copy()
    out = b if in_place else None
    got = blend(a, b, w, out=out)
    assert np.array_equal(got, want) and got.flags.f_contiguous
    assert (got is b) == in_place
    np.testing.assert_array_equal(a, before_a)
    if not in_place:
        np.testing.assert_array_equal(b, before_b)


@settings(max_examples=10, deadline=None)
@given(st.integers(1, 3 * FACES_BLOCK), st.integers(0, 2**32 - 1), st.booleans(), st.booleans())
def test_blended_faces_are_the_faces_of_the_blend_bit_for_bit(n: int, seed: int, column_major: bool, f32: bool) -> None:
    rng = np.random.default_rng(seed)
    a, b = (_crowd_poses(rng, n) for _ in range(2))
    if column_major:
        a, b = np.asfortranarray(a), np.asfortranarray(b)
    w = np.where(rng.random(n) < 0.2, rng.choice([0.0, 1.0], n), rng.random(n))
    before = a.copy(), b.copy(), w.copy()
    want_vad, want_fpa = faces(blend(a, b, w), BETA)
    full = FullFrames(n)
    vad, fpa = blended_faces(a, b, w, BETA, fpa32=full.fpa if f32 else None)
    np.testing.assert_array_equal(vad, want_vad)
    if f32:
        assert fpa is full.fpa and full.frame(0, 2.0) == FullFrames(n).frame(0, 2.0, want_fpa)
    else:
        assert fpa.dtype == np.float64 and np.array_equal(fpa, want_fpa)
        assert n <= FACES_BLOCK or fpa.flags.f_contiguous == column_major  # the layout of the poses
    for array, copy in zip((a, b, w), before, strict=True):
        np.testing.assert_array_equal(array, copy)


def test_blended_faces_of_mismatched_poses_name_their_shapes() -> None:
    with pytest.raises(ValueError, match=r"got \(3, 10\) \(4, 10\) \(3,\)"):
        blended_faces(np.zeros((3, POSE_SIZE)), np.zeros((4, POSE_SIZE)), np.zeros(3), BETA)
