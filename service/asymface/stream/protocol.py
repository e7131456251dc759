"""The stream protocol's messages: client messages parsed into commands, server messages built, close codes.

Pure: orjson + stdlib; the flow and target inside `play` and `set` are left as documents for the
session, which compiles them with core.flows.parse_flow and stream.pose.parse_target.

Client messages (JSON text, each with "type"); a field set to null counts as absent:

    hello       {fps: 1..120 = 60, encoding: "json" | "binary" = "json", changes_only: false, push: true, key?,
                 outputs?: [target | {target, ...options}], regions?: {brows, eyes, mouth, head}, speaking?}
                 outputs need encoding json: binary frames carry the 24 FPA floats of each avatar only
    subscribe   {avatars: [id, ...]}             adds to the subscription, in order, without duplicates
    unsubscribe {avatars?: [id, ...]}            removes those ids; without avatars, everything
    play        {flow, loop?, transition_s?, ease?, bias_valence_weight?, symmetric_source?, regions?, speaking?}
    set         {target}                         a live target for the private avatar "self"
    ping        {}

Server messages: ready, subscribed {avatars}, frame (JSON, or binary: stream.frames), error
{error, detail}, ended {avatar, t}, pong {t, frames, skipped}.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any, Literal, TypeVar

import orjson

from ..core.errors import AsymfaceError, InvalidInput, UnknownKeyword, shown, shown_key
from .crowd import check_avatar_id
from .outputs import Output, Regions4, parse_outputs, parse_regions

__all__ = [
    "CLIENT_TYPES",
    "CLOSE_CODES",
    "CLOSE_INTERNAL_ERROR",
    "CLOSE_NORMAL",
    "CLOSE_POLICY",
    "CLOSE_SERVICE_RESTART",
    "CLOSE_TOO_BIG",
    "CLOSE_TRY_AGAIN_LATER",
    "CLOSE_UNSUPPORTED",
    "MAX_FPS",
    "PROTOCOL_VERSION",
    "SELF",
    "SERVER_TYPES",
    "Close",
    "Command",
    "Hello",
    "InvalidMessage",
    "Ping",
    "Play",
    "ProtocolViolation",
    "Set",
    "Subscribe",
    "Unsubscribe",
    "error_message",
    "parse_message",
    "server_message",
]

PROTOCOL_VERSION = 1
MAX_FPS = 120
DEFAULT_FPS = 60
#: The private avatar of a session (play and set); it is listed last in `subscribed` while it exists.
SELF = "self"
Encoding = Literal["json", "binary"]
_T = TypeVar("_T")

CLOSE_NORMAL = 1000
CLOSE_UNSUPPORTED = 1003
CLOSE_POLICY = 1008
CLOSE_TOO_BIG = 1009
CLOSE_INTERNAL_ERROR = 1011
CLOSE_SERVICE_RESTART = 1012
CLOSE_TRY_AGAIN_LATER = 1013
#: code -> when the server closes with it.
CLOSE_CODES: dict[int, str] = {
    CLOSE_NORMAL: "idle timeout: nothing subscribed and no message for ASYMFACE_WS_IDLE_TIMEOUT_S",
    CLOSE_UNSUPPORTED: "a message that is not JSON text (malformed JSON, or a binary message)",
    CLOSE_POLICY: "abuse: a missing or wrong key, or more messages per second than allowed",
    CLOSE_TOO_BIG: "a message larger than ASYMFACE_WS_MAX_MESSAGE_BYTES",
    CLOSE_INTERNAL_ERROR: "a bug in the server; it has been logged",
    CLOSE_SERVICE_RESTART: "the server is shutting down or restarting (sent by uvicorn)",
    CLOSE_TRY_AGAIN_LATER: "the server holds ASYMFACE_WS_MAX_CONNECTIONS connections already",
}

CLIENT_TYPES = ("hello", "subscribe", "unsubscribe", "play", "set", "ping")
SERVER_TYPES = ("ready", "subscribed", "frame", "error", "ended", "pong")


@dataclass(frozen=True)
class Close:
    """Why the session ends: a WebSocket close code and a short reason (never a key)."""

    code: int
    reason: str


class ProtocolViolation(AsymfaceError):
    """A message the session cannot go on after; `close` is the code and reason to close with."""

    code = "protocol_violation"

    def __init__(self, close_code: int, reason: str) -> None:
        self.close = Close(close_code, reason)
        super().__init__(reason)


class InvalidMessage(InvalidInput):
    """A message with an unknown type or a bad field: answered with an error message, the session stays."""

    code = "invalid_message"


@dataclass(frozen=True)
class Hello:
    fps: int = DEFAULT_FPS
    encoding: Encoding = "json"
    changes_only: bool = False
    key: str | None = None
    outputs: tuple[Output, ...] = ()
    regions: Regions4 | None = None
    speaking: bool = False
    push: bool = True


@dataclass(frozen=True)
class Subscribe:
    avatars: tuple[str, ...]


@dataclass(frozen=True)
class Unsubscribe:
    avatars: tuple[str, ...] | None = None


@dataclass(frozen=True)
class Play:
    flow: Mapping[str, object]
    loop: bool | None = None
    transition_s: object = None
    ease: object = None
    bias_valence_weight: object = None
    symmetric_source: object = None
    regions: Regions4 | None = None
    speaking: bool | None = None


@dataclass(frozen=True)
class Set:
    target: object


@dataclass(frozen=True)
class Ping:
    pass


Command = Hello | Subscribe | Unsubscribe | Play | Set | Ping

_FIELDS: dict[str, tuple[str, ...]] = {
    "hello": ("fps", "encoding", "changes_only", "push", "key", "outputs", "regions", "speaking"),
    "subscribe": ("avatars",),
    "unsubscribe": ("avatars",),
    "play": ("flow", "loop", "transition_s", "ease", "bias_valence_weight", "symmetric_source", "regions", "speaking"),
    "set": ("target",),
    "ping": (),
}


def parse_message(data: str | bytes, max_bytes: int) -> Command:
    """Parse one client message. ProtocolViolation for what closes the session, InvalidMessage otherwise."""
    if isinstance(data, bytes):
        raise ProtocolViolation(CLOSE_UNSUPPORTED, "client messages are JSON text; binary messages are not accepted")
    if len(data) > max_bytes or (4 * len(data) > max_bytes and len(data.encode()) > max_bytes):
        raise ProtocolViolation(CLOSE_TOO_BIG, f"a message may have at most {max_bytes} bytes")
    try:
        doc = orjson.loads(data)
    except orjson.JSONDecodeError as exc:
        # A close reason may hold 123 bytes of UTF-8: cut the bytes, not the characters.
        reason = f"malformed JSON: {exc}".encode()[:120].decode(errors="ignore")
        raise ProtocolViolation(CLOSE_UNSUPPORTED, reason) from None
    if not isinstance(doc, dict):
        raise InvalidMessage(f"a message must be a JSON object with a type, got {shown(doc)}")
    kind = doc.get("type")
    if not isinstance(kind, str) or kind not in _FIELDS:  # a list or an object is not even hashable
        raise InvalidMessage(f"type must be one of {', '.join(CLIENT_TYPES)}, got {shown(kind)}")
    allowed = _FIELDS[kind]
    for name in doc:
        if name != "type" and name not in allowed:
            expected = ", ".join(allowed) or "no other field"
            raise InvalidMessage(f"{kind}.{shown_key(name)} is not a field of {kind}; expected {expected}")
    f = {k: v for k, v in doc.items() if v is not None and k != "type"}
    if kind == "hello":
        encoding = _choice(f.get("encoding", "json"), "hello.encoding", ("json", "binary"))
        outputs = _structure(parse_outputs, f["outputs"], "hello.outputs") if "outputs" in f else ()
        if outputs and encoding == "binary":
            raise InvalidMessage(
                "hello.outputs needs encoding json: a binary frame carries the 24 FPA floats of each avatar only "
                "(retarget them client-side with the profiles of docs/retargeting.md, or use encoding json)"
            )
        return Hello(
            fps=_int(f.get("fps", DEFAULT_FPS), "hello.fps", 1, MAX_FPS),
            encoding=encoding,  # type: ignore[arg-type]
            changes_only=_bool(f.get("changes_only", False), "hello.changes_only"),
            push=_bool(f.get("push", True), "hello.push"),
            key=_key(f.get("key")),
            outputs=outputs,
            regions=_structure(parse_regions, f["regions"], "hello.regions") if "regions" in f else None,
            speaking=_bool(f.get("speaking", False), "hello.speaking"),
        )
    if kind == "subscribe":
        if "avatars" not in f:
            raise InvalidMessage("subscribe.avatars is required")
        return Subscribe(_ids(f["avatars"], "subscribe.avatars"))
    if kind == "unsubscribe":
        return Unsubscribe(_ids(f["avatars"], "unsubscribe.avatars") if "avatars" in f else None)
    if kind == "play":
        flow = f.get("flow")
        if not isinstance(flow, dict):
            raise InvalidMessage(f"play.flow must be a flow object, got {shown(flow)}")
        loop = f.get("loop")
        return Play(
            flow=flow,
            loop=None if loop is None else _bool(loop, "play.loop"),
            transition_s=f.get("transition_s"),
            ease=f.get("ease"),
            bias_valence_weight=f.get("bias_valence_weight"),
            symmetric_source=f.get("symmetric_source"),
            regions=_structure(parse_regions, f["regions"], "play.regions") if "regions" in f else None,
            speaking=_bool(f["speaking"], "play.speaking") if "speaking" in f else None,
        )
    if kind == "set":
        if "target" not in f:
            raise InvalidMessage("set.target is required")
        return Set(f["target"])
    return Ping()


def server_message(kind: str, **fields: Any) -> str:
    """A server message as JSON text: {"type": kind, **fields}."""
    return orjson.dumps({"type": kind, **fields}).decode()


def error_message(exc: AsymfaceError) -> str:
    """The `error` message of an error: {"type": "error", "error": code, "detail": message}."""
    extra = {"suggestions": exc.suggestions} if isinstance(exc, UnknownKeyword) and exc.suggestions else {}
    return server_message("error", error=exc.code, detail=exc.detail, **extra)


def _structure(parse: Callable[[object, str], _T], raw: object, path: str) -> _T:
    """parse(raw, path), its InvalidParameter answered as an InvalidMessage with the same words."""
    try:
        return parse(raw, path)
    except AsymfaceError as exc:
        raise InvalidMessage(exc.detail) from None


def _int(raw: object, path: str, low: int, high: int) -> int:
    if not isinstance(raw, int) or isinstance(raw, bool) or not low <= raw <= high:
        raise InvalidMessage(f"{path} must be an integer within [{low}, {high}], got {shown(raw)}")
    return raw


def _bool(raw: object, path: str) -> bool:
    if not isinstance(raw, bool):
        raise InvalidMessage(f"{path} must be true or false, got {shown(raw)}")
    return raw


def _choice(raw: object, path: str, choices: Sequence[str]) -> str:
    if not isinstance(raw, str) or raw not in choices:
        raise InvalidMessage(f"{path} must be one of {', '.join(choices)}, got {shown(raw)}")
    return raw


def _key(raw: object) -> str | None:
    if raw is None:
        return None
    if not isinstance(raw, str) or not 1 <= len(raw) <= 256:
        raise InvalidMessage("hello.key must be a string of 1 to 256 characters")  # never echo a key
    return raw


def _ids(raw: object, path: str) -> tuple[str, ...]:
    if not isinstance(raw, list):
        raise InvalidMessage(f"{path} must be a list of avatar ids, got {shown(raw)}")
    for i, avatar_id in enumerate(raw):
        if avatar_id == SELF and path.startswith("subscribe"):
            raise InvalidMessage(f"{path}[{i}]: 'self' is the session's private avatar; use play or set")
        try:
            check_avatar_id(avatar_id, f"{path}[{i}]")
        except AsymfaceError as exc:
            raise InvalidMessage(exc.detail) from None
    return tuple(dict.fromkeys(raw))  # in order, each id once (a large message is parsed off the event loop)
