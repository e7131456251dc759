"""The VMC protocol bridge: a live avatar's stream frames sent as VMC (OSC over UDP) to a VMC Marionette.

`vmc_messages` is pure (one face -> OSC messages) and `bridge` is the thin async driver around it: the Python
client's stream in (asymface_client: its URL, hello, subscription, reconnects and frame decoding), python-osc's
UDP client out. Both are imported only to run, so the builder works without them. This module is a client of
the service; nothing in the service imports it.

Readings made here (docs/vmc.md gives each one's source in the VMC specification and EVMC4U, its reference
receiver):
- Roles. The protocol names a Marionette (receives motion and draws it; EVMC4U, VMC4UE; commonly port 39539),
  a Performer (sends all bones and expressions to a Marionette; VirtualMotionCapture, VSeeFace...; it listens
  for Assistants on 39540) and an Assistant (sends some bones or expressions to a Performer). The bridge sends
  what a Performer sends a Marionette, to MARIONETTE_PORT by default: a Performer's receive spec has no
  /VMC/Ext/Bone/Pos, so an Assistant's port would take its expressions only.
- A frame is one OSC bundle (timetag "immediately"): /VMC/Ext/OK 1 and /VMC/Ext/T (the sender's relative time),
  as the protocol's sample Performer sends them, then the Head bone when asked for, one /VMC/Ext/Blend/Val per
  expression, and /VMC/Ext/Blend/Apply last, so the receiver applies the frame's expressions at once.
- The head. /VMC/Ext/Bone/Pos always carries a position (EVMC4U rejects a shorter message, and by default sets
  the bone's localPosition to it), and the bridge cannot know the rig's rest local Head position. So the Head
  bone is sent only with `head_position` (--head-position): that rest position plus the FPA's forward shift,
  and the rotation from the rest pose. The rotation is the rig's local rotation only when the rest local
  rotation is identity: a normalized rig (VRM 0.x, or VRM 1.0's normalized ControlRig bones).
- The head pose is the `head` target's glTF pose (right-handed, +Y up, the model facing +Z, so +X is the
  character's left) mirrored into Unity's left-handed frame (+X the character's right): position (x, y, z) ->
  (-x, y, z), quaternion (x, y, z, w) -> (x, -y, -z, w).
- Names. The specification says Blend/Val names are case-sensitive (permissive receivers, EVMC4U among them,
  ignore case). Each naming is sent in the case its receivers define: ARKit in Unity's ARKitBlendShapeLocation
  PascalCase (EyeBlinkLeft, the spelling the specification links and "perfect sync" models use; `case`
  "camel" gives Apple's eyeBlinkLeft), VRM 0.x BlendShapePreset names (Joy, A, Blink_L) and VRM 1.0 expression
  presets (happy, aa, blinkLeft).
- Only the expressions the profile drives are sent (a channel with a non-zero gain: for VRM, the five emotion
  presets, aa and blinkLeft/Right). Blink, the visemes ih..oh, gaze and the ARKit channels no FPA drives are
  left out, so that the receiver's own blink, lip-sync and gaze layers keep them (the layering contract).
- With encoding json the bridge asks the stream for the "fpa" output, which is the face after the avatar's
  stored region weights and speaking flag, so those apply. A binary frame carries the face only: with
  encoding binary the avatar's layering does not apply (the client names its records by the service's
  subscribed list, which is the one avatar).
- An avatar nobody has set streams the neutral face: after each connection the bridge asks
  GET /v1/avatars/{id}, and a 404 logs one warning for that id (once per run).
- The WebSocket reconnects for as long as the bridge runs, with the client's backoff (its `Retry`: FIRST_BACKOFF_S
  doubling up to MAX_BACKOFF_S, each wait times a random factor in [0.5, 1], back to the first once a
  connection is ready, the service's answer to hello just before the first frame). A refused key (close 1008,
  or another close the client takes as final), a 4xx on the upgrade or a bad URL ends the bridge: retrying
  cannot fix those.
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
import math
import sys
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Literal

import numpy as np

from .core.errors import AsymfaceError, InvalidParameter
from .core.retarget import ARKIT_BLENDSHAPES, VRM0_NAMES, Profile, builtin_profiles, retarget
from .stream import check_avatar_id

if TYPE_CHECKING:
    from asymface_client import AsyncStream, Frame

__all__ = [
    "BLEND_APPLY",
    "BLEND_VAL",
    "BONE_POS",
    "DEFAULT_PORT",
    "HEAD_BONE",
    "MARIONETTE_PORT",
    "NAME_CASES",
    "NAMINGS",
    "NO_CLIENT",
    "NO_OSC",
    "OK",
    "PERFORMER_PORT",
    "TIME",
    "Bridge",
    "BridgeError",
    "avatar_known",
    "bridge",
    "bundle",
    "frame_face",
    "gltf_to_unity",
    "parse_destination",
    "parse_position",
    "service_urls",
    "status_messages",
    "stream_url",
    "vmc_messages",
]

log = logging.getLogger("asymface.vmc")

OK = "/VMC/Ext/OK"
TIME = "/VMC/Ext/T"
BLEND_VAL = "/VMC/Ext/Blend/Val"
BLEND_APPLY = "/VMC/Ext/Blend/Apply"
BONE_POS = "/VMC/Ext/Bone/Pos"
#: Unity's HumanBodyBones name of the head, as the VMC protocol names bones.
HEAD_BONE = "Head"
#: Where a Marionette commonly listens for its Performer: where this bridge sends by default.
MARIONETTE_PORT = 39539
#: Where a Performer commonly listens for Assistants (expressions yes, Bone/Pos no).
PERFORMER_PORT = 39540
DEFAULT_PORT = MARIONETTE_PORT
#: --names: ARKit's 52 blendshapes, VRM 0.x BlendShapePreset names, VRM 1.0 expression presets.
NAMINGS = ("arkit", "vrm0", "vrm1")
#: The case each naming is sent in by default; only arkit has a choice (vrm0 and vrm1 have one spelling each).
NAME_CASES: Mapping[str, str] = {"arkit": "pascal"}
#: The client's reconnect backoff, as the bridge sets it (the client's own stops after 10 attempts; this never).
FIRST_BACKOFF_S = 0.1
MAX_BACKOFF_S = 5.0
#: Statuses of the WebSocket upgrade that the bridge tries again after: any but a 4xx (a wrong URL or key).
RETRIED_STATUSES = frozenset(range(100, 400)) | frozenset(range(500, 600))
#: Seconds allowed for each WebSocket handshake.
OPEN_TIMEOUT_S = 5.0
#: The one line `asymface vmc` prints (exit 2) when python-osc is not installed.
NO_OSC = "asymface vmc sends OSC with python-osc, which is not installed: pip install 'asymface[osc]'"
#: The one line `asymface vmc` prints (exit 2) when the Python client, whose stream it reads, is not installed.
NO_CLIENT = (
    "asymface vmc streams with the Python client asymface-client, which is not installed: pip install 'asymface[osc]'"
)
#: Seconds the bridge waits for GET /v1/avatars/{id} before it gives up asking (the stream goes on regardless).
CHECK_TIMEOUT_S = 2.0

Message = tuple[str, list[Any]]


class BridgeError(AsymfaceError):
    """The bridge cannot go on (a refused key, a wrong URL, no python-osc); the message says which."""

    code = "vmc_bridge"


def gltf_to_unity(
    position: Sequence[float] | np.ndarray, quaternion: Sequence[float] | np.ndarray
) -> tuple[tuple[float, float, float], tuple[float, float, float, float]]:
    """A pose in the glTF frame (right-handed, +X the character's left) in Unity's (left-handed, +X its right).

    Mirroring X: a point (x, y, z) -> (-x, y, z); a rotation R -> M R M with M = diag(-1, 1, 1), which for a unit
    quaternion (x, y, z, w) is (x, -y, -z, w): rotations about X keep their sign, those about Y and Z flip.
    """
    px, py, pz = (float(v) for v in position)
    qx, qy, qz, qw = (float(v) for v in quaternion)
    return (-px + 0.0, py, pz), (qx, -qy + 0.0, -qz + 0.0, qw)


def _driven(profile: Profile) -> frozenset[str]:
    """The channels of `profile` that some FPA pole feeds (a non-zero gain column)."""
    used = np.flatnonzero(np.any(profile.gain != 0.0, axis=0))
    return frozenset(profile.channels[i] for i in used.tolist())


def status_messages(t: float) -> list[Message]:
    """/VMC/Ext/OK 1 (a model is loaded: bones and expressions follow) and /VMC/Ext/T `t` (the sender's relative
    time in seconds, which receivers use to see that data arrives)."""
    return [(OK, [1]), (TIME, [float(t)])]


def vmc_messages(
    fpa: np.ndarray,
    names: str,
    profiles: Mapping[str, Profile] | None = None,
    *,
    case: str | None = None,
    head_position: Sequence[float] | None = None,
) -> list[Message]:
    """The VMC messages of one face (2, 12) float64 (sides left, right), as [(address, args)], in sending order.

    names: "arkit" (PascalCase as Unity's ARKitBlendShapeLocation by default; case="camel" for Apple's
    eyeBlinkLeft), "vrm0" (Joy, A, Blink_L...) or "vrm1" (happy, aa, blinkLeft...). Uses the profiles "arkit"
    or "vrm", and "head" (default: the built-ins). head_position: the rig's rest local Head position (Unity
    metres); None sends no Head bone. Returns Bone/Pos "Head" [name, px, py, pz, qx, qy, qz, qw] in Unity's frame
    when head_position is given, then Blend/Val [name, value] for each driven expression in the naming's order,
    then Blend/Apply [] last.
    """
    if names not in NAMINGS:
        raise InvalidParameter("names", names, f"must be one of {', '.join(NAMINGS)}")
    if case is not None and names not in NAME_CASES:
        raise InvalidParameter("case", case, f"applies to names {', '.join(NAME_CASES)} only, not {names}")
    table = builtin_profiles() if profiles is None else profiles
    face = np.asarray(fpa, dtype=np.float64)
    out: list[Message] = []
    if head_position is not None:
        head = retarget(face, "head", profiles=table)
        (px, py, pz), quat = gltf_to_unity(head["translation"], head["quaternion"])
        rx, ry, rz = (float(v) for v in head_position)
        out.append((BONE_POS, [HEAD_BONE, rx + px, ry + py, rz + pz, *quat]))
    if names == "arkit":
        values = retarget(face, "arkit", profiles=table, case=case or NAME_CASES["arkit"])
        used = _driven(table["arkit"])
        # retarget spells the keys in the chosen case, in ARKIT_BLENDSHAPES' order.
        driven = {sent for sent, channel in zip(values, ARKIT_BLENDSHAPES, strict=True) if channel in used}
    else:
        version = "0" if names == "vrm0" else "1"
        values = retarget(face, "vrm", profiles=table, version=version)
        presets = _driven(table["vrm"])
        driven = {VRM0_NAMES[n] for n in presets if n in VRM0_NAMES} if version == "0" else set(presets)
    out.extend((BLEND_VAL, [name, float(value)]) for name, value in values.items() if name in driven)
    out.append((BLEND_APPLY, []))
    return out


def bundle(messages: Sequence[Message]) -> Any:
    """One OSC bundle (timetag immediately) of the messages: str arguments as OSC strings, int as int32, other
    numbers as float32 (the types the Marionette spec gives each argument)."""
    from pythonosc.osc_bundle_builder import IMMEDIATELY, OscBundleBuilder
    from pythonosc.osc_message_builder import OscMessageBuilder

    builder = OscBundleBuilder(IMMEDIATELY)
    for address, args in messages:
        message = OscMessageBuilder(address=address)
        for arg in args:
            message.add_arg(arg, "s" if isinstance(arg, str) else "i" if isinstance(arg, int) else "f")
        builder.add_content(message.build())
    return builder.build()


def frame_face(frame: Frame, avatar: str) -> np.ndarray | None:
    """The (2, 12) float64 face of `avatar` in a frame of the client's stream, or None when the frame lacks it.

    The avatar's "fpa" output when the frame has one (a JSON frame: the face after its layering), else its FPAs
    (a binary frame's float32, widened).
    """
    face = frame.avatars.get(avatar)
    if face is None:
        return None
    layered = frame.outputs.get(avatar, {}).get("fpa")
    if layered is not None:
        return np.array([layered["left"], layered["right"]], dtype=np.float64)
    return np.asarray(face, dtype=np.float64)


def parse_destination(text: str) -> tuple[str, int]:
    """'host:port' (or 'host', port DEFAULT_PORT) of the VMC Marionette."""
    host, sep, port = text.rpartition(":")
    if not sep:
        host, port = text, str(DEFAULT_PORT)
    if not host or not port.isdigit() or not 0 < int(port) < 65536:
        raise InvalidParameter("--to", text, "must be HOST:PORT with a port within 1..65535")
    return host.strip("[]"), int(port)


def parse_position(text: str) -> tuple[float, float, float]:
    """'x,y,z' in metres (--head-position)."""
    try:
        values = [float(v) for v in text.split(",")]
    except ValueError:
        values = []
    if len(values) != 3 or not all(math.isfinite(v) for v in values):
        raise InvalidParameter("--head-position", text, "must be X,Y,Z: three finite numbers in metres")
    return values[0], values[1], values[2]


#: URL scheme -> the HTTP scheme of the same service (--url may name the stream itself, ws:// or wss://).
_HTTP_SCHEMES = {"http://": "http://", "https://": "https://", "ws://": "http://", "wss://": "https://"}
#: The stream's path, which --url may end with; the client adds it back (asymface_client.stream_url).
_STREAM_PATH = "/v1/stream"


def _client() -> None:
    """Check that asymface_client, whose stream the bridge reads, can be imported; BridgeError if not."""
    try:
        import asymface_client  # noqa: F401  (the callers import the names they use)
    except ImportError:
        raise BridgeError(NO_CLIENT) from None


def service_urls(url: str) -> tuple[str, str]:
    """(HTTP base, WebSocket URL of /v1/stream) of the service at `url`: http(s):// or ws(s)://, its path kept
    (a service behind a prefix), with or without /v1/stream at the end. The WebSocket URL is the client's."""
    base = url.rstrip("/")
    for prefix, http in _HTTP_SCHEMES.items():
        if base.startswith(prefix):
            base = http + base[len(prefix) :].removesuffix(_STREAM_PATH)
            _client()
            from asymface_client import stream_url as client_stream_url

            return base, client_stream_url(base)
    raise InvalidParameter("--url", url, "must start with http://, https://, ws:// or wss://")


def stream_url(url: str) -> str:
    """The WebSocket URL of /v1/stream on the service at `url` (http -> ws, https -> wss)."""
    return service_urls(url)[1]


def avatar_known(base: str, avatar: str, api_key: str | None = None, timeout: float = CHECK_TIMEOUT_S) -> bool | None:
    """Whether GET {base}/v1/avatars/{avatar} finds the avatar: True (200), False (404), None (cannot tell)."""
    _client()
    import httpx

    from asymface_client import AsymfaceError as ClientError
    from asymface_client import Client, Retry

    try:
        with Client(base, api_key=api_key, timeout=timeout, retry=Retry(count=0)) as client:
            client.avatar(avatar).get()
    except ClientError as exc:  # 404, another refusal (401: no key), or no answer at all (status None)
        return False if exc.status == 404 else None
    except httpx.InvalidURL:  # a base no HTTP client can open
        return None
    return True


@dataclass(frozen=True)
class Bridge:
    """What `asymface vmc` was asked to do (see `parser` in cli.py for each flag)."""

    avatar: str
    names: str
    host: str = "127.0.0.1"
    port: int = DEFAULT_PORT
    url: str = "http://127.0.0.1:8000"
    fps: int = 60
    api_key: str | None = None
    seconds: float | None = None
    encoding: Literal["json", "binary"] = "json"
    case: str | None = None
    head_position: tuple[float, float, float] | None = None


def _udp(host: str, port: int) -> Callable[[list[Message]], None]:
    """A sender of one frame's messages as one OSC bundle to host:port over UDP; BridgeError without python-osc."""
    try:
        from pythonosc.udp_client import UDPClient
    except ImportError:
        raise BridgeError(NO_OSC) from None
    client = UDPClient(host, port)

    def send(messages: list[Message]) -> None:
        try:
            client.send(bundle(messages))
        except OSError as exc:  # a full socket buffer or an unreachable host: drop this frame
            log.debug("VMC send failed: %s", exc)

    return send


def _announce(config: Bridge) -> None:
    """Log, once at the start, what this configuration leaves out and why."""
    if config.head_position is None:
        log.info(
            "the Head bone is not sent: a VMC Bone/Pos carries a position, which receivers such as EVMC4U apply; "
            "--head-position X,Y,Z (the rig's rest local Head position in metres) sends the head's rotation"
        )
    if config.port == PERFORMER_PORT:
        log.warning(
            "port %d is where a VMC Performer listens for Assistants: it takes the expressions but no Bone/Pos; "
            "this bridge sends what a Performer sends a Marionette (commonly port %d)",
            PERFORMER_PORT,
            MARIONETTE_PORT,
        )


async def _next(stream: AsyncStream) -> Frame | None:
    """The stream's next frame, or None after an error message (logged: the session goes on).

    BridgeError when the client gives the stream up: a final close, a 4xx on the upgrade, a bad URL.
    """
    from asymface_client import AsymfaceError as ClientError
    from asymface_client import InvalidRequest, StreamClosed

    try:
        return await anext(stream)
    except StopAsyncIteration:  # a normal close: the service ends only a stream with nothing subscribed
        raise BridgeError("the server ended the stream") from None
    except StreamClosed as exc:
        raise BridgeError(f"the server closed the stream ({exc.close_code} {exc.reason})") from None
    except InvalidRequest as exc:
        if exc.status is None:  # the service's error message; it keeps the session
            log.warning("the stream answered %s: %s", exc.code, exc.detail)
            return None
        raise BridgeError(f"the server refused the stream with HTTP {exc.status}") from None
    except ClientError as exc:  # a URL the WebSocket client cannot open, a message the client cannot read
        raise BridgeError(str(exc)) from None


async def bridge(config: Bridge, send: Callable[[list[Message]], None] | None = None) -> int:
    """Stream `config.avatar` and send each frame's VMC messages until `config.seconds` pass (or forever).

    `send` takes one frame's messages (default: one OSC bundle to config.host:config.port over UDP). Returns the
    number of frames sent; raises BridgeError when reconnecting cannot help.
    """
    check_avatar_id(config.avatar, "--avatar")
    if config.names not in NAMINGS:
        raise InvalidParameter("--names", config.names, f"must be one of {', '.join(NAMINGS)}")
    profiles = builtin_profiles()
    try:  # every option of the builder, checked before the first connection rather than at the first frame
        vmc_messages(np.zeros((2, 12)), config.names, profiles, case=config.case, head_position=config.head_position)
    except InvalidParameter as exc:
        raise InvalidParameter(f"--{exc.field}", exc.value, exc.reason) from None
    base, _ = service_urls(config.url)
    import httpx

    from asymface_client import AsyncClient, Retry

    if send is None:
        send = _udp(config.host, config.port)
    try:  # the client that opens the stream, made now so that a bad --url ends the bridge before it starts
        service = AsyncClient(base, api_key=config.api_key, timeout=OPEN_TIMEOUT_S)
    except httpx.InvalidURL as exc:
        raise BridgeError(f"not a WebSocket URL: {exc}") from None
    _announce(config)

    # Forever, from FIRST_BACKOFF_S doubling up to MAX_BACKOFF_S; the client decides which failures are final.
    reconnect = Retry(count=sys.maxsize, backoff=FIRST_BACKOFF_S, max_delay=MAX_BACKOFF_S, statuses=RETRIED_STATUSES)
    outputs = ["fpa"] if config.encoding == "json" else []  # the face after the avatar's regions and speaking
    warned: set[str] = set()  # the ids already reported as never set
    start = time.monotonic()
    frames = 0
    connections = 0  # the stream's connections seen so far: a new one is announced and checks the avatar
    try:
        async with asyncio.timeout(config.seconds), service:
            stream = service.stream(
                [config.avatar], fps=config.fps, encoding=config.encoding, outputs=outputs, retry=reconnect
            )
            async with contextlib.aclosing(stream):
                while True:
                    frame = await _next(stream)
                    if frame is None:
                        continue
                    if stream.connections != connections:
                        connections = stream.connections
                        log.info("streaming %s from %s to %s:%d", config.avatar, stream.url, config.host, config.port)
                        if config.avatar not in warned:
                            known = await asyncio.to_thread(avatar_known, base, config.avatar, config.api_key)
                            if known is False:
                                warned.add(config.avatar)
                                log.warning(
                                    "avatar %r is not set on the service (GET /v1/avatars/%s answered 404): it "
                                    "shows the neutral face until a PUT or a flow sets it",
                                    config.avatar,
                                    config.avatar,
                                )
                    face = frame_face(frame, config.avatar)
                    if face is None:
                        continue
                    body = vmc_messages(
                        face, config.names, profiles, case=config.case, head_position=config.head_position
                    )
                    send(status_messages(time.monotonic() - start) + body)
                    frames += 1
    except TimeoutError:
        pass  # config.seconds passed
    return frames


def run(config: Bridge) -> int:
    """Run the bridge until config.seconds pass or Ctrl-C; 0 then. BridgeError propagates (the CLI prints it)."""
    if config.seconds is not None and not (math.isfinite(config.seconds) and config.seconds > 0):
        raise InvalidParameter("--seconds", config.seconds, "must be a positive number")
    try:
        frames = asyncio.run(bridge(config))
    except KeyboardInterrupt:
        return 0
    log.info("sent %d frames", frames)
    return 0
