"""Tests of vmc.py: the pure VMC message builder, and `asymface vmc` end to end against a real uvicorn and a
real OSC UDP server (python-osc) that applies what it receives as EVMC4U, the protocol's reference Marionette,
does: through a server restart, Ctrl-C, a never-set avatar, a missing python-osc and a missing Python client."""

from __future__ import annotations

import signal
import socket
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from typing import Any

import httpx
import numpy as np
import orjson
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from pythonosc import dispatcher, osc_server
from pythonosc.osc_bundle import OscBundle

from asymface.core.asymmetry import compose
from asymface.core.errors import InvalidParameter
from asymface.core.lexicon import build_lexicon
from asymface.core.retarget import (
    ARKIT_BLENDSHAPES,
    VRM0_NAMES,
    VRM_PRESETS,
    builtin_profiles,
    head_quaternion,
    retarget,
)
from asymface.core.samples import PUBLISHED_BETA
from asymface.stream.frames import encode_binary, encode_json
from asymface.vmc import (
    BLEND_APPLY,
    BLEND_VAL,
    BONE_POS,
    DEFAULT_PORT,
    MARIONETTE_PORT,
    NO_CLIENT,
    NO_OSC,
    OK,
    TIME,
    avatar_known,
    bundle,
    frame_face,
    gltf_to_unity,
    parse_destination,
    parse_position,
    service_urls,
    status_messages,
    stream_url,
    vmc_messages,
)
from asymface_client import Frame
from asymface_client._protocol import StreamSession

from .support import free_port, serve

PROFILES = builtin_profiles()
LEXICON = build_lexicon()
SMIRK: dict[str, Any] = {"left": {"keyword": "neutral"}, "right": {"keyword": "happy"}, "bias": -0.3}
#: The smirk with the head FPAs read from the happy side, so that the head moves too.
SMIRK_HEAD = {**SMIRK, "symmetric_source": "mean"}
#: Seconds any one wait of the end-to-end tests may take.
WAIT_S = 30.0

Messages = list[tuple[str, list[Any]]]


def face_of(body: dict[str, Any] | None = None) -> np.ndarray:
    """The (2, 12) FPAs of a /v1/face body with keywords (the core pipeline, without HTTP)."""
    body = body or SMIRK
    sides = [body["left"], body.get("right", body["left"])]
    base = np.array([LEXICON.lookup(side["keyword"]).vad for side in sides])
    _, fpa = compose(
        base, PUBLISHED_BETA, bias=body.get("bias", 0.0), symmetric_source=body.get("symmetric_source", "left")
    )
    return fpa


def blends(messages: Messages) -> dict[str, float]:
    return {args[0]: args[1] for address, args in messages if address == BLEND_VAL}


def rotate(q: np.ndarray, v: np.ndarray) -> np.ndarray:
    """v rotated by the unit quaternion q = [x, y, z, w] (the Hamilton product, as Unity and glTF use it)."""
    u, w = q[:3], q[3]
    out: np.ndarray = v + 2 * np.cross(u, np.cross(u, v) + w * v)
    return out


# --- the pure builder -------------------------------------------------------------------------------------------


def test_the_smirk_in_arkit_names_smiles_right_and_ends_with_apply() -> None:
    messages = vmc_messages(face_of(), "arkit", PROFILES)
    assert messages[-1] == (BLEND_APPLY, [])
    assert [a for a, _ in messages].count(BLEND_APPLY) == 1
    values = blends(messages)
    assert values["MouthSmileRight"] > values["MouthSmileLeft"] + 0.3
    assert all(isinstance(v, float) and 0.0 <= v <= 1.0 for v in values.values())
    want = retarget(face_of(), "arkit", case="pascal")
    assert all(values[n] == want[n] for n in values)


def test_arkit_names_are_unity_pascal_case_by_default_and_camel_on_request() -> None:
    # The Marionette spec: Blend/Val names are case-sensitive; it points to Unity's ARKitBlendShapeLocation.
    pascal = blends(vmc_messages(face_of(), "arkit", PROFILES))
    assert {"EyeBlinkLeft", "JawOpen", "MouthSmileLeft", "BrowInnerUp", "CheekSquintRight"} <= set(pascal)
    assert all(n[0].isupper() for n in pascal)
    camel = blends(vmc_messages(face_of(), "arkit", PROFILES, case="camel"))
    assert "mouthSmileRight" in camel and "MouthSmileRight" not in camel
    assert sorted(camel.values()) == sorted(pascal.values())
    assert blends(vmc_messages(face_of(), "arkit", PROFILES, case="pascal")) == pascal


def test_only_the_channels_the_emotion_drives_are_sent() -> None:
    values = blends(vmc_messages(face_of(), "arkit", PROFILES))
    # Gaze, tongue, cheekPuff... are never driven by an FPA: they stay with the receiver's own layers.
    assert "EyeLookInLeft" not in values and "TongueOut" not in values and "CheekPuff" not in values
    assert len(values) == 25


def test_vrm0_and_vrm1_names() -> None:
    happy = face_of({"left": {"keyword": "happy"}})
    v0 = blends(vmc_messages(happy, "vrm0", PROFILES))
    assert set(v0) == {"Joy", "Angry", "Sorrow", "Fun", "A", "Blink_L", "Blink_R"}
    assert v0["Joy"] == pytest.approx(1.0)
    v1 = blends(vmc_messages(happy, "vrm1", PROFILES))
    assert set(v1) == {"happy", "angry", "sad", "relaxed", "surprised", "aa", "blinkLeft", "blinkRight"}
    assert set(v1) <= set(VRM_PRESETS) and set(v0) <= set(VRM0_NAMES.values())
    assert v0["Joy"] == v1["happy"] and v0["A"] == v1["aa"]


def test_case_is_for_arkit_only() -> None:
    with pytest.raises(InvalidParameter, match="case applies to names arkit only, not vrm1"):
        vmc_messages(face_of(), "vrm1", PROFILES, case="pascal")


def test_no_head_bone_is_sent_without_a_rest_position() -> None:
    # A Bone/Pos always carries a position, and EVMC4U sets localPosition to it: without the rig's rest position
    # there is no position to send that keeps the head on the neck, so there is no Head bone at all.
    messages = vmc_messages(face_of(SMIRK_HEAD), "arkit", PROFILES)
    assert BONE_POS not in [a for a, _ in messages]
    assert [a for a, _ in messages] == [BLEND_VAL] * 25 + [BLEND_APPLY]


def test_the_head_is_bone_head_at_the_rest_position_plus_the_shift_with_a_unit_quaternion_first() -> None:
    face = face_of(SMIRK_HEAD)
    messages = vmc_messages(face, "arkit", PROFILES, head_position=(0.0, 0.06, 0.01))
    address, args = messages[0]
    assert address == BONE_POS and args[0] == "Head" and len(args) == 8
    assert all(isinstance(a, float) for a in args[1:])
    q = np.array(args[4:])
    assert np.linalg.norm(q) == pytest.approx(1.0, abs=1e-12) and not np.allclose(q, [0, 0, 0, 1])
    head = retarget(face, "head")
    assert args[1:4] == pytest.approx([0.0, 0.06, 0.01 + head["translation"][2]], abs=1e-12)
    # Chin up in the face (pitch > 0) is the head's forward (+Z in both frames) turning up (+Y) in Unity too.
    assert head["pitch"] > 0 and rotate(q, np.array([0.0, 0.0, 1.0]))[1] > 0
    # A turn toward the character's left is toward -X in Unity (+X is the character's right there).
    turned = gltf_to_unity([0, 0, 0], head_quaternion(0, 30, 0))[1]
    assert rotate(np.array(turned), np.array([0.0, 0.0, 1.0]))[0] < -0.4


@settings(max_examples=100, deadline=None)
@given(st.lists(st.floats(-1, 1), min_size=4, max_size=4).filter(lambda v: sum(x * x for x in v) > 1e-3))
def test_gltf_to_unity_is_the_x_mirror_m_r_m(raw: list[float]) -> None:
    q = np.array(raw) / np.linalg.norm(raw)
    mirror = np.diag([-1.0, 1.0, 1.0])
    p = np.array([0.3, -0.2, 0.7])
    position, quat = gltf_to_unity(p, q)
    np.testing.assert_allclose(position, mirror @ p, rtol=0, atol=0)
    for v in np.eye(3):
        np.testing.assert_allclose(rotate(np.array(quat), v), mirror @ rotate(q, mirror @ v), rtol=0, atol=1e-12)


def test_a_symmetric_face_sends_equal_pairs() -> None:
    values = blends(vmc_messages(face_of({"left": {"keyword": "happy"}}), "arkit", PROFILES))
    pairs = [(n, n.replace("Left", "Right")) for n in values if n.endswith("Left")]
    assert pairs and all(values[a] == values[b] for a, b in pairs)


def test_a_bundle_holds_the_messages_in_order_with_osc_types() -> None:
    messages = status_messages(12.5) + vmc_messages(face_of(), "vrm0", PROFILES, head_position=(0, 0.1, 0))
    packet = bundle(messages)
    parsed = OscBundle(packet.dgram)
    got = [(m.address, list(m.params)) for m in parsed]
    assert [a for a, _ in got] == [a for a, _ in messages]
    assert got[:2] == [(OK, [1]), (TIME, [12.5])] and isinstance(got[0][1][0], int)
    assert got[2][1][0] == "Head" and got[-1] == (BLEND_APPLY, [])
    for (_, sent), (_, back) in zip(messages, got, strict=True):
        assert back[:1] == sent[:1] and back[1:] == pytest.approx(sent[1:], abs=1e-6)
    # The OSC type tags: OK's loaded flag an int32, T and every pose or weight a float32, names strings.
    tags = {m.address: "".join(_type_tags(m.dgram)) for m in parsed}
    assert tags[OK] == "i" and tags[TIME] == "f" and tags[BONE_POS] == "sfffffff" and tags[BLEND_VAL] == "sf"


def _type_tags(dgram: bytes) -> list[str]:
    """The OSC type tags of one message datagram (after its address, the ',' string)."""
    tags = dgram[dgram.index(b",", dgram.index(b"\x00")) :]
    return list(tags[1 : tags.index(b"\x00")].decode())


def received(message: str | bytes, subscribed: list[str]) -> Frame | None:
    """What the client's stream (the bridge's) makes of one message on a connection subscribed to `subscribed`."""
    session = StreamSession(subscribed, encoding="json", outputs=["fpa"])
    session.receive(orjson.dumps({"type": "subscribed", "avatars": subscribed}).decode())
    return session.receive(message)


def frame_of(message: str | bytes, subscribed: list[str]) -> Frame:
    frame = received(message, subscribed)
    assert frame is not None
    return frame


def test_frame_face_reads_json_outputs_first_and_binary_record_zero() -> None:
    face = face_of()
    doc = orjson.loads(encode_json(3, 1.0, ["a", "b"], np.stack([np.zeros((2, 12)), face])))
    assert frame_face(frame_of(orjson.dumps(doc).decode(), ["a", "b"]), "b") == pytest.approx(face)
    assert frame_face(frame_of(orjson.dumps(doc).decode(), ["a", "b"]), "c") is None
    doc["avatars"]["b"]["outputs"] = {"fpa": {"left": [0.5] * 12, "right": [0.25] * 12}}
    layered = frame_face(frame_of(orjson.dumps(doc).decode(), ["a", "b"]), "b")
    assert layered is not None and layered[0, 0] == 0.5 and layered[1, 0] == 0.25
    assert received('{"type": "pong", "t": 1, "frames": 0, "skipped": 0}', ["b"]) is None
    binary = encode_binary(0, 1.0, np.array([0]), face[None])
    got = frame_face(frame_of(binary, ["anything"]), "anything")
    assert got is not None and got.dtype == np.float64
    np.testing.assert_allclose(got, face, atol=1e-6)
    # A frame whose one record is another avatar's (index 1 of the service's list) has no face for x.
    assert frame_face(frame_of(encode_binary(0, 1.0, np.array([1]), face[None]), ["x", "y"]), "x") is None


@pytest.mark.parametrize(
    ("text", "want"),
    [("127.0.0.1:39540", ("127.0.0.1", 39540)), ("localhost", ("localhost", 39539)), ("[::1]:9000", ("::1", 9000))],
)
def test_parse_destination(text: str, want: tuple[str, int]) -> None:
    assert parse_destination(text) == want


def test_the_default_destination_is_the_marionette_port() -> None:
    assert DEFAULT_PORT == MARIONETTE_PORT == 39539


@pytest.mark.parametrize("text", ["host:0", "host:port", ":39539", "host:70000"])
def test_bad_destinations_are_errors(text: str) -> None:
    with pytest.raises(InvalidParameter, match="--to"):
        parse_destination(text)


@pytest.mark.parametrize(
    ("url", "want"),
    [
        ("http://127.0.0.1:8000", ("http://127.0.0.1:8000", "ws://127.0.0.1:8000/v1/stream")),
        ("https://faces.example/", ("https://faces.example", "wss://faces.example/v1/stream")),
        ("ws://h/v1/stream", ("http://h", "ws://h/v1/stream")),
        ("wss://h/faces/v1/stream/", ("https://h/faces", "wss://h/faces/v1/stream")),
        ("http://h/faces", ("http://h/faces", "ws://h/faces/v1/stream")),
    ],
)
def test_service_urls_give_the_http_base_and_the_stream(url: str, want: tuple[str, str]) -> None:
    assert service_urls(url) == want
    assert stream_url(url) == want[1]


def test_bad_urls_and_head_positions_are_errors() -> None:
    with pytest.raises(InvalidParameter, match="--url"):
        stream_url("ftp://h")
    assert parse_position("0,0.05,-0.01") == (0.0, 0.05, -0.01)
    with pytest.raises(InvalidParameter, match="--head-position"):
        parse_position("1,2")
    with pytest.raises(InvalidParameter, match="--head-position"):
        parse_position("0,nan,0")


def test_unknown_names_are_an_error() -> None:
    with pytest.raises(InvalidParameter, match="names must be one of arkit, vrm0, vrm1"):
        vmc_messages(face_of(), "unreal", PROFILES)


# --- a Marionette as EVMC4U applies the messages ----------------------------------------------------------------

#: The rig of the receiving model: its Neck's world position at rest (identity rotation, a normalized rig) and the
#: Head's rest local position under it, in Unity metres.
NECK_WORLD = np.array([0.0, 1.45, 0.0])
HEAD_REST = (0.0, 0.1, 0.0)
#: A point on the face, in the Head's local frame: the middle of the eyes, in front of and above the Head joint.
FACE_POINT = np.array([0.0, 0.06, 0.08])
#: The expressions a model has, by naming, spelled as its receiver registers them: 52 "perfect sync" clips named
#: as Unity's ARKitBlendShapeLocation, the VRM 0.x BlendShapePreset names, the VRM 1.0 expression presets.
RIG_NAMES = {
    "arkit": frozenset(n[0].upper() + n[1:] for n in ARKIT_BLENDSHAPES),
    "vrm0": frozenset(VRM0_NAMES.values()),
    "vrm1": frozenset(VRM_PRESETS),
}


@dataclass
class Applied:
    """What the model shows after one /VMC/Ext/Blend/Apply, and the messages that came since the previous one."""

    blends: dict[str, float]
    head_position: np.ndarray  # the Head's local position
    head_rotation: np.ndarray  # its local rotation [x, y, z, w]
    messages: Messages = field(default_factory=list)

    @property
    def head_world(self) -> np.ndarray:
        out: np.ndarray = NECK_WORLD + self.head_position
        return out

    @property
    def face_world(self) -> np.ndarray:
        out: np.ndarray = self.head_world + rotate(self.head_rotation, FACE_POINT)
        return out

    def above_the_neck(self) -> bool:
        """The head joint and the face both sit clearly above the neck joint (by half the rest offset at least)."""
        margin = NECK_WORLD[1] + HEAD_REST[1] / 2
        return bool(self.head_world[1] > margin and self.face_world[1] > margin)


class Marionette:
    """A VMC Marionette on a real python-osc UDP server (127.0.0.1, a free port) that applies the messages as
    EVMC4U's ExternalReceiver does (EVMC4U/ExternalReceiver.cs, ProcessMessage and BoneSynchronizeSingle):

    - /VMC/Ext/Bone/Pos needs a string and seven floats; fewer arguments or other types raise there, and EVMC4U
      then stops receiving (recorded in `broken`). A known bone gets localPosition = p (BonePositionSynchronize,
      on by default) and localRotation = q: a position is applied only when a Bone/Pos brings one.
    - /VMC/Ext/Blend/Val stores a value for a name the model has; /VMC/Ext/Blend/Apply commits what is stored.
      Names match case-exactly, as the VMC specification says they are (EVMC4U itself lowercases both sides, a
      permissive receiver): a name the model lacks is recorded in `unmatched` and changes nothing.
    - /VMC/Ext/OK takes an int, /VMC/Ext/T a float.

    One thread serves the datagrams in arrival order (BlockingOSCUDPServer), as one receiver would.
    """

    def __init__(self, names: frozenset[str]) -> None:
        self.names = names
        self.lock = threading.Lock()
        self.head_position = np.array(HEAD_REST, dtype=np.float64)
        self.head_rotation = np.array([0.0, 0.0, 0.0, 1.0])
        self.pending: dict[str, float] = {}
        self.committed: dict[str, float] = {}
        self.unmatched: set[str] = set()
        self.broken: list[str] = []
        self.bones: list[list[Any]] = []  # every Bone/Pos received
        self.since: Messages = []
        self.applied: list[Applied] = []
        table = dispatcher.Dispatcher()
        table.map(BONE_POS, self._bone)
        table.map(BLEND_VAL, self._blend)
        table.map(BLEND_APPLY, self._apply)
        table.map(OK, self._typed(int))
        table.map(TIME, self._typed(float))
        table.set_default_handler(self._other)
        self.server = osc_server.BlockingOSCUDPServer(("127.0.0.1", 0), table)
        self.port = int(self.server.server_address[1])

    def _record(self, address: str, args: tuple[Any, ...]) -> None:
        self.since.append((address, list(args)))

    def _bone(self, address: str, *args: Any) -> None:
        with self.lock:
            self._record(address, args)
            if len(args) < 8 or not isinstance(args[0], str) or not all(isinstance(a, float) for a in args[1:8]):
                self.broken.append(f"{address} {args!r}")
                return
            self.bones.append(list(args))
            if args[0] == "Head":
                self.head_position = np.array(args[1:4], dtype=np.float64)
                self.head_rotation = np.array(args[4:8], dtype=np.float64)

    def _blend(self, address: str, *args: Any) -> None:
        with self.lock:
            self._record(address, args)
            if len(args) < 2 or not isinstance(args[0], str) or not isinstance(args[1], float):
                self.broken.append(f"{address} {args!r}")
            elif args[0] in self.names:
                self.pending[args[0]] = args[1]
            else:
                self.unmatched.add(args[0])

    def _apply(self, address: str, *args: Any) -> None:
        with self.lock:
            self._record(address, args)
            self.committed.update(self.pending)
            state = Applied(dict(self.committed), self.head_position.copy(), self.head_rotation.copy(), self.since)
            self.applied.append(state)
            self.since = []

    def _typed(self, kind: type) -> Callable[..., None]:
        def handle(address: str, *args: Any) -> None:
            with self.lock:
                self._record(address, args)
                if not args or type(args[0]) is not kind:
                    self.broken.append(f"{address} {args!r}")

        return handle

    def _other(self, address: str, *args: Any) -> None:
        with self.lock:
            self._record(address, args)  # EVMC4U ignores addresses it does not know

    def count(self) -> int:
        with self.lock:
            return len(self.applied)

    def wait_for(self, check: Callable[[Applied], bool], timeout: float = WAIT_S, after: int = 0) -> Applied:
        """The newest applied frame (of those after the first `after`) that passes `check`, waiting at most
        `timeout` seconds."""
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            with self.lock:
                frames = self.applied[after:]
            for frame in reversed(frames):
                if check(frame):
                    return frame
            time.sleep(0.05)
        raise AssertionError(f"no matching applied VMC frame within {timeout} s; {self.count()} applied")


@contextmanager
def marionette(naming: str) -> Iterator[Marionette]:
    receiver = Marionette(RIG_NAMES[naming])
    thread = threading.Thread(target=receiver.server.serve_forever, kwargs={"poll_interval": 0.05}, daemon=True)
    thread.start()
    try:
        yield receiver
    finally:
        receiver.server.shutdown()
        receiver.server.server_close()
        thread.join(timeout=5)


def smiles_right(frame: Applied) -> bool:
    return frame.blends.get("MouthSmileRight", 0.0) > frame.blends.get("MouthSmileLeft", 1.0) + 0.3


def smiles_both(frame: Applied) -> bool:
    return frame.blends.get("MouthSmileLeft", 0.0) > 0.3 and frame.blends.get("MouthSmileRight", 0.0) > 0.3


def vmc(*args: str) -> list[str]:
    return [sys.executable, "-m", "asymface", "vmc", *args]


def stop(bridge: subprocess.Popen[str]) -> str:
    """Ctrl-C the bridge; its stderr (it must exit 0)."""
    bridge.send_signal(signal.SIGINT)
    _, err = bridge.communicate(timeout=15)
    assert bridge.returncode == 0, err
    return err


def test_the_marionette_puts_a_head_sent_at_0_0_0_into_the_neck_and_breaks_on_a_short_bone() -> None:
    # The failures the bridge's default avoids, through the same receiver: a Head at (0, 0, 0), a short Bone/Pos.
    with marionette("arkit") as receiver:
        to = ("127.0.0.1", receiver.port)
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as client:
            client.sendto(
                bundle([(BONE_POS, ["Head", 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0]), (BLEND_APPLY, [])]).dgram, to
            )
            frame = receiver.wait_for(lambda f: True)
            assert not frame.above_the_neck() and frame.head_world[1] == pytest.approx(NECK_WORLD[1])
            short = [(BONE_POS, ["Head", 0.0, 0.0, 0.0, 1.0]), (BLEND_VAL, ["mouthSmileLeft", 1.0])]
            client.sendto(bundle(short).dgram, to)
            client.sendto(bundle([(BLEND_APPLY, [])]).dgram, to)
        after = receiver.wait_for(lambda f: True, after=1)
        assert receiver.broken and receiver.unmatched == {"mouthSmileLeft"} and after.blends == {}


# --- end to end -------------------------------------------------------------------------------------------------


def neutral(frame: Applied) -> bool:
    return frame.blends.get("MouthSmileRight", 1.0) == 0.0 == frame.blends.get("MouthSmileLeft", 1.0)


@pytest.mark.e2e
def test_asymface_vmc_drives_a_marionette_with_no_head_position_through_a_restart_and_exits_on_ctrl_c() -> None:
    port = free_port()
    with marionette("arkit") as receiver:
        bridge = None
        try:
            with serve(port=port) as base:
                bridge = subprocess.Popen(
                    vmc("--avatar", "vmc-1", "--to", f"127.0.0.1:{receiver.port}", "--names", "arkit", "--url", base,
                        "--fps", "30", "--seconds", "90"),
                    stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                )  # fmt: skip
                # Nobody has set vmc-1 yet: it streams the neutral face (and the bridge says so, once).
                receiver.wait_for(neutral)
                put = httpx.put(f"{base}/v1/avatars/vmc-1", json={**SMIRK_HEAD, "transition_s": 0}, timeout=10)
                assert put.status_code == 200
                frame = receiver.wait_for(smiles_right)
                polled = httpx.get(f"{base}/v1/avatars/vmc-1", params={"outputs": "fpa"}, timeout=10).json()
            # What the model shows is what the builder makes of the avatar's face (float32 on the wire), every
            # name found case-exactly among the model's clips; the head stays where the rig holds it.
            fpa = polled["outputs"]["fpa"]
            want = blends(vmc_messages(np.array([fpa["left"], fpa["right"]]), "arkit", PROFILES))
            assert frame.blends == pytest.approx(want, abs=1e-6) and len(want) == 25
            assert receiver.unmatched == set() and receiver.broken == []
            assert frame.above_the_neck() and tuple(frame.head_position) == HEAD_REST
            # No Bone/Pos at all, so no Head at (0, 0, 0): only the status, the expressions and Apply.
            assert receiver.bones == []
            assert [a for a, _ in frame.messages] == [OK, TIME] + [BLEND_VAL] * 25 + [BLEND_APPLY]
            assert frame.messages[0] == (OK, [1]) and frame.messages[1][1][0] >= 0.0
            # The server goes away and comes back (an empty memory hub): the bridge reconnects by itself, to an
            # avatar again unknown there (neutral frames, not the smirk), and then follows the new write.
            before = receiver.count()
            with serve(port=port) as base:
                receiver.wait_for(neutral, after=before)
                httpx.put(f"{base}/v1/avatars/vmc-1", json={"left": {"keyword": "happy"}, "transition_s": 0})
                receiver.wait_for(smiles_both)
            assert bridge.poll() is None
            err = stop(bridge)
            assert "Traceback" not in err and "reconnecting" in err
            assert err.count("streaming vmc-1 from") == 2, err
            # Both connections found vmc-1 unset (GET answered 404): one warning, for the first.
            assert err.count("avatar 'vmc-1' is not set on the service (GET /v1/avatars/vmc-1 answered 404)") == 1
            assert err.count("the Head bone is not sent") == 1
            assert receiver.bones == [] and receiver.broken == []
        finally:
            if bridge is not None and bridge.poll() is None:
                bridge.kill()
                bridge.communicate(timeout=10)


READ_KEY, WRITE_KEY = "read-key-0001", "write-key-0001"


@pytest.fixture(scope="module")
def keyed() -> Iterator[str]:
    """One service with API keys for the tests below (a server start each would cost seconds)."""
    with serve({"ASYMFACE_API_KEYS": f"read:{READ_KEY},write:{WRITE_KEY}"}) as base:
        yield base


@pytest.mark.e2e
def test_asymface_vmc_with_a_head_position_keeps_the_head_on_the_neck_and_turns_it(keyed: str) -> None:
    write = {"Authorization": f"Bearer {WRITE_KEY}"}
    put = httpx.put(f"{keyed}/v1/avatars/vmc-2", json={**SMIRK_HEAD, "transition_s": 0}, headers=write, timeout=10)
    assert put.status_code == 200
    with marionette("vrm1") as receiver:
        done = subprocess.run(
            vmc("--avatar", "vmc-2", "--to", f"127.0.0.1:{receiver.port}", "--names", "vrm1", "--url", keyed,
                "--api-key", READ_KEY, "--fps", "20", "--encoding", "binary", "--head-position", "0,0.1,0",
                "--seconds", "2"),
            capture_output=True, text=True, timeout=60,
        )  # fmt: skip
        assert done.returncode == 0, done.stderr
        frame = receiver.wait_for(lambda f: f.blends.get("happy", 0.0) > 0, timeout=5)
    assert "blink" not in frame.blends and receiver.unmatched == set() and receiver.broken == []
    assert [a for a, _ in frame.messages][:3] == [OK, TIME, BONE_POS]
    head = retarget(face_of(SMIRK_HEAD), "head")
    # The rest position plus the forward shift (float32 on the wire), and the turn from the rest pose.
    np.testing.assert_allclose(frame.head_position, [0.0, 0.1, head["translation"][2]], atol=1e-6)
    _, quat = gltf_to_unity(head["translation"], head["quaternion"])
    np.testing.assert_allclose(frame.head_rotation, quat, atol=1e-6)
    assert not np.allclose(frame.head_rotation, [0, 0, 0, 1], atol=1e-3)
    assert frame.above_the_neck()
    assert "the Head bone is not sent" not in done.stderr and "is not set on the service" not in done.stderr


@pytest.mark.e2e
def test_avatar_known_asks_the_service_with_the_key(keyed: str) -> None:
    write = {"Authorization": f"Bearer {WRITE_KEY}"}
    assert httpx.put(f"{keyed}/v1/avatars/known-1", json=SMIRK, headers=write, timeout=10).status_code == 200
    assert avatar_known(keyed, "known-1", READ_KEY) is True
    assert avatar_known(keyed, "nobody-set-this", READ_KEY) is False
    assert avatar_known(keyed, "known-1") is None  # 401 without the key: it cannot tell
    assert avatar_known(f"http://127.0.0.1:{free_port()}", "known-1", READ_KEY) is None  # nothing listens


@pytest.mark.e2e
def test_a_destination_on_the_performer_port_warns() -> None:
    # Nothing listens: the bridge retries until --seconds, sending nothing; the start-up notes are the test.
    done = subprocess.run(
        vmc("--avatar", "a", "--names", "vrm0", "--to", "127.0.0.1:39540", "--url", f"http://127.0.0.1:{free_port()}",
            "--seconds", "1"),
        capture_output=True, text=True, timeout=30,
    )  # fmt: skip
    assert done.returncode == 0, done.stderr
    assert "port 39540 is where a VMC Performer listens for Assistants" in done.stderr
    assert "the Head bone is not sent" in done.stderr


@pytest.mark.parametrize(
    ("missing", "line"), [("pythonosc", NO_OSC), ("asymface_client", NO_CLIENT)], ids=["python-osc", "client"]
)
def test_without_python_osc_or_the_client_asymface_vmc_exits_2_with_the_install_line(missing: str, line: str) -> None:
    code = (
        f"import sys; sys.modules[{missing!r}] = None\n"
        "from asymface.cli import main\n"
        "raise SystemExit(main(['vmc', '--avatar', 'a', '--names', 'arkit', '--url', 'http://127.0.0.1:9']))\n"
    )
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=30)
    assert done.returncode == 2, done.stderr
    assert done.stderr.splitlines() == [f"asymface: {line}"]
    assert "pip install 'asymface[osc]'" in line


@pytest.mark.e2e
def test_a_refused_key_ends_the_bridge_with_a_message(keyed: str) -> None:
    with marionette("arkit") as receiver:
        done = subprocess.run(
            vmc("--avatar", "x", "--to", f"127.0.0.1:{receiver.port}", "--names", "arkit", "--url", keyed,
                "--api-key", "wrong-key-0001", "--seconds", "30"),
            capture_output=True, text=True, timeout=60,
        )  # fmt: skip
    assert done.returncode == 2 and "the server closed the stream (1008" in done.stderr, done.stderr
