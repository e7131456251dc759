"""Tests of stream/outputs.py and of outputs in the engine: plans agree with core.retarget face by face, layering
lives in avatar states (and their records), and sessions put outputs in JSON frames (fake clock, no sockets)."""

from __future__ import annotations

from typing import Any

import numpy as np
import orjson
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from asymface.core.decimals import round_decimals
from asymface.core.errors import AsymfaceError, InvalidParameter, UnknownTarget
from asymface.core.flows import Flow
from asymface.core.parts import FPA_HIGH, FPA_LOW
from asymface.core.retarget import REGIONS, builtin_profiles, region_weights, retarget
from asymface.stream.crowd import AvatarState
from asymface.stream.outputs import DEFAULT_REGIONS, Output, OutputPlan, layer, parse_outputs, parse_regions
from asymface.stream.protocol import Hello, InvalidMessage, parse_message
from asymface.stream.records import decode_record, encode_state
from asymface.stream.session import StreamSession
from asymface.stream.views import View, evaluate

from .helpers import crowd, flow, resolve, target

PROFILES = builtin_profiles()
T0 = 1_000_000.0
#: Every target with each of its options; the plan must format each as retarget does.
SPECS = [
    pytest.param(Output("fpa"), id="fpa"),
    pytest.param(Output("arkit"), id="arkit"),
    pytest.param(Output("arkit", (("case", "pascal"),)), id="arkit-pascal"),
    pytest.param(Output("facs"), id="facs"),
    pytest.param(Output("facs", (("letters", True),)), id="facs-letters"),
    pytest.param(Output("vrm"), id="vrm1"),
    pytest.param(Output("vrm", (("version", "0"),)), id="vrm0"),
    pytest.param(Output("head"), id="head"),
    pytest.param(Output("mpeg4"), id="mpeg4"),
]


def rounded(value: Any) -> Any:
    if isinstance(value, float):
        return round(value, 6) + 0.0
    if isinstance(value, dict):
        return {k: rounded(v) for k, v in value.items()}
    if isinstance(value, list):
        return [rounded(v) for v in value]
    return value


def close(a: Any, b: Any) -> bool:
    """Equal structure, names and None/str values; numbers within one step of the 6th decimal."""
    if isinstance(a, dict):
        return isinstance(b, dict) and list(a) == list(b) and all(close(a[k], b[k]) for k in a)
    if isinstance(a, list):
        return isinstance(b, list) and len(a) == len(b) and all(close(x, y) for x, y in zip(a, b, strict=True))
    if isinstance(a, float):
        return isinstance(b, float) and abs(a - b) <= 1.5e-6
    return bool(a == b)


def random_faces(rng: np.random.Generator, n: int) -> np.ndarray:
    return rng.uniform(FPA_LOW, FPA_HIGH, size=(n, 2, 12))


@pytest.mark.parametrize("spec", SPECS)
def test_a_plan_formats_each_face_as_retarget_does(spec: Output) -> None:
    rng = np.random.default_rng(5)
    fpa = random_faces(rng, 40)
    regions = rng.uniform(0, 1, size=(40, 4))
    speaking = rng.uniform(size=40) < 0.5
    got = OutputPlan([spec], PROFILES).render(fpa, layer(regions, speaking))
    for face, r, talk, doc in zip(fpa, regions, speaking, got, strict=True):
        want = retarget(
            face, spec.target, profiles=PROFILES, regions=dict(zip(REGIONS, r, strict=True)), speaking=bool(talk),
            **dict(spec.options),
        )  # fmt: skip
        assert close(doc[spec.target], rounded(want))


def test_a_plan_keeps_the_order_asked_for_and_one_entry_per_face() -> None:
    plan = OutputPlan([Output("head"), Output("fpa"), Output("arkit")], PROFILES)
    docs = plan.render(np.zeros((3, 2, 12)))
    assert len(docs) == 3 and all(list(d) == ["head", "fpa", "arkit"] for d in docs)
    assert plan.targets == ("head", "fpa", "arkit") and len(plan) == 3
    assert docs[0]["head"]["quaternion"] == [0.0, 0.0, 0.0, 1.0]


@pytest.mark.parametrize(
    ("outputs", "error", "detail"),
    [
        ([Output("arkit"), Output("arkit")], InvalidParameter, "outputs[1] names a target already listed"),
        ([Output("arkt")], UnknownTarget, "outputs[0]: unknown target 'arkt'; known targets: fpa, arkit"),
        ([Output("head", (("case", "pascal"),))], InvalidParameter, "outputs[0].case is not an option of target"),
        ([Output("vrm", (("version", "2"),))], InvalidParameter, "outputs[0].version must be one of '1', '0'"),
        ([Output("fpa")] * 9, InvalidParameter, "outputs may list at most 8 targets"),
    ],
)
def test_bad_plans_name_the_entry_as_v1_face_does(
    outputs: list[Output], error: type[AsymfaceError], detail: str
) -> None:
    with pytest.raises(error) as info:
        OutputPlan(outputs, PROFILES)
    assert info.value.detail.startswith(detail)


@pytest.mark.parametrize(
    ("raw", "detail"),
    [
        ("arkit", "outputs must be a list"),
        ([""], "outputs[0] must be a non-empty target name"),
        ([1], "outputs[0] must be a target name or"),
        ([{"case": "pascal"}], "outputs[0].target must be a non-empty target name"),
        ([{"target": "arkit", "colour": 1}], "outputs[0].colour is not an option"),
    ],
)
def test_parse_outputs_names_the_bad_entry(raw: object, detail: str) -> None:
    with pytest.raises(InvalidParameter) as info:
        parse_outputs(raw)
    assert info.value.detail.startswith(detail)


def test_parse_outputs_reads_names_and_options_nulls_absent() -> None:
    got = parse_outputs(["fpa", {"target": "arkit", "case": "pascal", "letters": None}])
    assert got == (Output("fpa"), Output("arkit", (("case", "pascal"),)))


def test_parse_regions_defaults_absent_names_to_one_and_checks_ranges() -> None:
    assert parse_regions({"mouth": 0.25, "head": None}) == (1.0, 1.0, 0.25, 1.0)
    with pytest.raises(InvalidParameter, match=r"regions\.lips is not a region"):
        parse_regions({"lips": 1})
    with pytest.raises(InvalidParameter, match=r"regions\.eyes must be a number within \[0, 1\]"):
        parse_regions({"eyes": 1.5})
    with pytest.raises(InvalidParameter, match=r"regions\.eyes must be a number"):
        parse_regions({"eyes": True})


@settings(max_examples=50, deadline=None)
@given(
    st.tuples(*[st.floats(0, 1)] * 4),
    st.tuples(*[st.floats(0, 1)] * 4),
    st.booleans(),
    st.booleans(),
)
def test_layers_multiply_and_commute_and_speaking_is_either(
    a: tuple[float, float, float, float], b: tuple[float, float, float, float], sa: bool, sb: bool
) -> None:
    ab = layer(np.array(a), np.array(sa), b, sb)
    np.testing.assert_array_equal(ab, layer(np.array(b), np.array(sb), a, sa))
    product = dict(zip(REGIONS, np.array(a) * np.array(b), strict=True))
    np.testing.assert_array_equal(ab, region_weights(product, sa or sb))
    assert ((ab >= 0) & (ab <= 1)).all()


# --- layering in avatar states ----------------------------------------------------------------------------------


def test_a_write_stores_its_layering_and_a_write_without_keeps_it() -> None:
    c, w = crowd()
    first = w.set("a", target("happy", regions={"mouth": 0.5}), now=T0)
    assert first.regions == (1.0, 1.0, 0.5, 1.0) and not first.speaking
    w.set("a", target("sad", speaking=True), now=T0 + 1)
    state = c.get("a")
    assert state is not None and state.regions == (1.0, 1.0, 0.5, 1.0) and state.speaking
    w.set("a", target("sad", regions={}, speaking=False), now=T0 + 2)
    state = c.get("a")
    assert state is not None and state.regions == DEFAULT_REGIONS and not state.speaking
    row = c.row("a")
    assert c.regions[row].tolist() == list(DEFAULT_REGIONS) and not c.speaking[row]


def test_layering_moves_with_its_row_when_another_avatar_is_dropped() -> None:
    c, w = crowd()
    w.set("a", target("happy"), now=T0)
    w.set("b", target("happy", regions={"brows": 0.0}, speaking=True), now=T0)
    c.remove("a")
    row = c.row("b")
    assert c.regions[row].tolist() == [0.0, 1.0, 1.0, 1.0] and c.speaking[row]


def test_records_carry_the_layering_and_old_records_read_as_none() -> None:
    _, w = crowd()
    state = w.set("a", target("happy", regions={"eyes": 0.2}, speaking=True), now=T0)
    back = decode_record(encode_state(state))
    assert isinstance(back, AvatarState) and back.regions == (1.0, 0.2, 1.0, 1.0) and back.speaking
    doc = orjson.loads(encode_state(state))
    del doc["regions"], doc["speaking"]
    old = decode_record(orjson.dumps(doc))
    assert isinstance(old, AvatarState) and old.regions == DEFAULT_REGIONS and old.speaking is False
    with pytest.raises(ValueError, match="regions"):
        decode_record(orjson.dumps({**doc, "regions": [1, 2, 3, 4]}))


def test_flow_playback_takes_or_keeps_the_layering() -> None:
    c, w = crowd()
    w.set("a", target("happy", speaking=True), now=T0)
    f = c.playback("a", _flow(), T0 + 1, 60.0, transition_s=0, ease=0, bias_valence_weight=0.25, symmetric_mix=0)
    assert f.speaking and f.regions == DEFAULT_REGIONS
    g = c.playback(
        "a", _flow(), T0 + 1, 60.0, transition_s=0, ease=0, bias_valence_weight=0.25, symmetric_mix=0,
        regions=(0.0, 0.0, 0.0, 0.0), speaking=False,
    )  # fmt: skip
    assert not g.speaking and g.regions == (0.0, 0.0, 0.0, 0.0)


def _flow() -> Flow:
    return flow({"left": [{"t": 0, "emotion": {"keyword": "sad"}}]})


# --- the session ------------------------------------------------------------------------------------------------


def send(session: StreamSession, now: float, **message: Any) -> None:
    session.receive(orjson.dumps(message).decode(), now)


def messages(session: StreamSession, now: float) -> list[dict[str, Any]]:
    return [orjson.loads(m) for m in session.advance(now) if isinstance(m, str)]


def of_type(docs: list[dict[str, Any]], kind: str) -> list[dict[str, Any]]:
    return [d for d in docs if d["type"] == kind]


def test_hello_outputs_parse_and_binary_refuses_them_naming_why() -> None:
    hello = parse_message('{"type": "hello", "outputs": ["arkit"], "regions": {"mouth": 0}, "speaking": true}', 4096)
    assert hello == Hello(outputs=(Output("arkit"),), regions=(1.0, 1.0, 0.0, 1.0), speaking=True)
    with pytest.raises(InvalidMessage, match=r"hello\.outputs needs encoding json: a binary frame carries the 24 FPA"):
        parse_message('{"type": "hello", "encoding": "binary", "outputs": ["arkit"]}', 4096)
    with pytest.raises(InvalidMessage, match=r"hello\.outputs\[0\]\.colour is not an option"):
        parse_message('{"type": "hello", "outputs": [{"target": "arkit", "colour": 1}]}', 4096)


def test_json_frames_carry_each_avatars_outputs_with_its_layering_times_the_hellos() -> None:
    c, w = crowd()
    w.set("a", target("neutral", "happy", bias=-0.3, transition_s=0.0, regions={"mouth": 0.5}), now=T0 - 1)
    w.set("b", target("happy", transition_s=0.0, speaking=True), now=T0 - 1)
    s = StreamSession(c, resolve, T0)
    send(s, T0, type="hello", fps=10, outputs=["arkit", "fpa"], regions={"brows": 0.5})
    send(s, T0, type="subscribe", avatars=["a", "b", "ghost"])
    out = messages(s, T0)
    assert of_type(out, "ready")[0]["outputs"] == ["arkit", "fpa"]
    (frame,) = of_type(out, "frame")
    _, fpa = evaluate([View(c, ["a", "b", "ghost"])], frame["t"])
    for i, (avatar, regions, talk) in enumerate(
        [("a", {"mouth": 0.5, "brows": 0.5}, False), ("b", {"brows": 0.5}, True), ("ghost", {"brows": 0.5}, False)]
    ):
        doc = frame["avatars"][avatar]
        assert doc["left"] == round_decimals(fpa[i, 0]).tolist()  # the face itself is not layered
        want = retarget(fpa[i], "arkit", regions=regions, speaking=talk)
        assert close(doc["outputs"]["arkit"], rounded(want))
    arkit = frame["avatars"]["a"]["outputs"]["arkit"]
    assert arkit["mouthSmileRight"] > arkit["mouthSmileLeft"] + 0.1


def test_without_outputs_frames_are_as_before() -> None:
    c, w = crowd()
    w.set("a", target("happy", transition_s=0.0, regions={"mouth": 0}), now=T0 - 1)
    s = StreamSession(c, resolve, T0)
    send(s, T0, type="hello", fps=10)
    send(s, T0, type="subscribe", avatars=["a"])
    out = messages(s, T0)
    assert of_type(out, "ready")[0]["outputs"] == []
    assert list(of_type(out, "frame")[0]["avatars"]["a"]) == ["left", "right"]


def test_a_bad_hello_output_is_an_error_and_changes_nothing() -> None:
    c, w = crowd()
    w.set("a", target("happy", transition_s=0.0), now=T0 - 1)
    s = StreamSession(c, resolve, T0)
    send(s, T0, type="hello", fps=10, outputs=["facs"])
    send(s, T0, type="subscribe", avatars=["a"])
    messages(s, T0)
    send(s, T0 + 0.01, type="hello", fps=30, outputs=["facs", "arkt"])
    (error,) = of_type(messages(s, T0 + 0.01), "error")
    assert error["error"] == "unknown_target" and error["detail"].startswith("hello.outputs[1]: unknown target 'arkt'")
    assert s.fps == 10 and s.outputs is not None and s.outputs.targets == ("facs",)
    (frame,) = of_type(messages(s, T0 + 0.1), "frame")
    assert list(frame["avatars"]["a"]["outputs"]) == ["facs"]


def test_changes_only_sends_an_avatar_whose_layering_changed_though_its_face_did_not() -> None:
    c, w = crowd()
    w.set("a", target("happy", transition_s=0.0), now=T0 - 1)
    w.set("b", target("sad", transition_s=0.0), now=T0 - 1)
    s = StreamSession(c, resolve, T0)
    send(s, T0, type="hello", fps=10, changes_only=True, outputs=["vrm"])
    send(s, T0, type="subscribe", avatars=["a", "b"])
    assert len(of_type(messages(s, T0), "frame")) == 1
    assert of_type(messages(s, T0 + 0.1), "frame") == []  # nothing moved
    w.set("a", target("happy", transition_s=0.0, regions={"mouth": 0.0}), now=T0 + 0.15)
    (frame,) = of_type(messages(s, T0 + 0.2), "frame")
    assert list(frame["avatars"]) == ["a"] and frame["avatars"]["a"]["outputs"]["vrm"]["aa"] == 0.0


def test_the_private_avatar_takes_its_layering_from_set_and_play() -> None:
    c, _ = crowd()
    s = StreamSession(c, resolve, T0)
    send(s, T0, type="hello", fps=10, outputs=["arkit"])
    send(s, T0, type="set", target={"left": {"keyword": "happy"}, "transition_s": 0, "regions": {"mouth": 0}})
    (frame,) = of_type(messages(s, T0), "frame")
    assert frame["avatars"]["self"]["outputs"]["arkit"]["mouthSmileLeft"] == 0.0
    send(s, T0 + 0.05, type="play", flow={"left": [{"t": 0, "emotion": {"keyword": "happy"}}]}, speaking=True)
    state = s.own_state
    assert state is not None and state.regions == (1.0, 1.0, 0.0, 1.0) and state.speaking


def test_a_resting_subscription_reuses_its_frame_with_outputs_until_a_write() -> None:
    c, w = crowd()
    w.set("a", target("happy", transition_s=0.0), now=T0 - 1)
    s = StreamSession(c, resolve, T0)
    send(s, T0, type="hello", fps=10, outputs=["head"])
    send(s, T0, type="subscribe", avatars=["a"])
    first = of_type(messages(s, T0), "frame")[0]["avatars"]
    again = of_type(messages(s, T0 + 0.1), "frame")[0]["avatars"]
    assert first == again
    w.set("a", target("happy", transition_s=0.0, regions={"head": 0}), now=T0 + 0.15)
    later = of_type(messages(s, T0 + 0.2), "frame")[0]["avatars"]
    assert later["a"]["outputs"]["head"]["pitch"] == 0.0 != first["a"]["outputs"]["head"]["pitch"]
