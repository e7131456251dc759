"""The client side of the stream protocol, sans I/O: what to send on a connection, what a message means.

No sockets, no clock, no sleeps: `Stream` and `AsyncStream` (in `_streams`) move the bytes and wait.
The session keeps the subscription the caller wants across connections, so that after a reconnect
`outgoing()` says hello and subscribes again; it maps binary records to ids with the service's last
`subscribed` list, and decides which close codes are worth reconnecting after.
"""

from __future__ import annotations

import json
import re
from collections.abc import Iterable, Sequence
from typing import Any

from ._errors import CODES, AsymfaceError, InvalidRequest, StreamClosed
from ._frames import decode_binary, decode_json
from ._models import Encoding, Frame, Output
from ._wire import output

MAX_FPS = 120
#: The avatar id pattern of the service ("self" is the session's private avatar, never subscribed).
AVATAR_ID = re.compile(r"[A-Za-z0-9_.-]{1,64}")
#: Ids per subscribe message: 5,000 ids of 64 characters stay far below the 1 MiB message limit.
SUBSCRIBE_CHUNK = 5000
#: Close codes after which the same connection would be refused again: raise, do not reconnect.
#: 1002 protocol error, 1003 unsupported data, 1007 bad data, 1008 policy (a wrong key), 1009 too big,
#: 1010 a missing extension. The rest (1001 going away, 1006 dropped, 1011, 1012 restart, 1013 try
#: again later...) reconnect; 1000 is the service's normal end (an idle stream) and ends the iteration.
PERMANENT_CLOSE_CODES = frozenset({1002, 1003, 1007, 1008, 1009, 1010})
NORMAL_CLOSE = 1000
ABNORMAL_CLOSE = 1006


def check_ids(avatars: Iterable[str]) -> list[str]:
    """The ids as a list, in order, without duplicates; InvalidRequest names the first bad one."""
    if isinstance(avatars, str):
        raise TypeError(f"avatars must be a list of ids, got the string {avatars!r}")
    out = list(dict.fromkeys(avatars))
    for i, avatar_id in enumerate(out):
        if not isinstance(avatar_id, str) or not AVATAR_ID.fullmatch(avatar_id) or avatar_id == "self":
            detail = f"avatars[{i}] must match [A-Za-z0-9_.-]{{1,64}} and not be 'self', got {avatar_id!r}"
            raise InvalidRequest(None, "invalid_message", detail)
    return out


class StreamSession:
    """The state of one logical stream across its connections: hello, subscription, index table.

    `wanted` is the subscription the caller asked for; `avatars` is the service's table on the current
    connection (the last `subscribed` message), which binary records index into.
    """

    def __init__(
        self,
        avatars: Iterable[str] = (),
        *,
        fps: int = 60,
        encoding: Encoding = "binary",
        changes_only: bool = False,
        key: str | None = None,
        arrays: bool = True,
        push: bool = True,
        outputs: Sequence[str | Output] = (),
    ) -> None:
        if isinstance(fps, bool) or not isinstance(fps, int) or not 1 <= fps <= MAX_FPS:
            raise ValueError(f"fps must be an integer within [1, {MAX_FPS}], got {fps!r}")
        if encoding not in ("binary", "json"):
            raise ValueError(f"encoding must be 'binary' or 'json', got {encoding!r}")
        if isinstance(outputs, str):
            raise TypeError(f"outputs must be a list of targets, got the string {outputs!r}")
        if outputs and encoding != "json":
            raise ValueError("outputs need encoding 'json': a binary frame carries the faces only")
        self.fps = fps
        self.encoding: Encoding = encoding
        self.outputs = tuple(outputs)
        self.changes_only = changes_only
        self.push = push
        self.arrays = arrays
        self._key = key
        self._wanted: dict[str, None] = dict.fromkeys(check_ids(avatars))
        self._requested: dict[str, None] = {}  # what this connection has asked the service for
        self._hello_sent = False
        self.avatars: list[str] = []
        self.ready = False  # the service answered this connection's hello
        self._fresh = True  # the next JSON frame is a full one (after ready or subscribed)

    @property
    def wanted(self) -> list[str]:
        return list(self._wanted)

    def _hello(self) -> str:
        doc: dict[str, Any] = {"type": "hello", "fps": self.fps, "encoding": self.encoding}
        if self.outputs:
            doc["outputs"] = [output(o) for o in self.outputs]  # each avatar of a frame then carries them
        if self.changes_only:
            doc["changes_only"] = True
        if not self.push:
            doc["push"] = False  # the service pushes a frame for a write at once unless told not to
        if self._key is not None:
            doc["key"] = self._key  # the first message, as the protocol asks (browsers cannot send headers)
        return json.dumps(doc, separators=(",", ":"))

    # --- what the caller wants ------------------------------------------------------------------

    def subscribe(self, avatars: Iterable[str]) -> None:
        """Add `avatars` (in order, duplicates ignored) to the subscription; `outgoing()` sends it."""
        self._wanted.update(dict.fromkeys(check_ids(avatars)))

    def unsubscribe(self, avatars: Iterable[str] | None = None) -> None:
        """Remove `avatars` (None: all) from the subscription; `outgoing()` sends it."""
        if avatars is None:
            self._wanted.clear()
            return
        for avatar_id in check_ids(avatars):
            self._wanted.pop(avatar_id, None)

    def outgoing(self) -> list[str]:
        """The messages that bring this connection to the wanted subscription: hello first on a new one."""
        out: list[str] = []
        if not self._hello_sent:
            out.append(self._hello())
            self._hello_sent = True
        drop = [i for i in self._requested if i not in self._wanted]
        if drop:
            out.append(json.dumps({"type": "unsubscribe", "avatars": drop}, separators=(",", ":")))
            for avatar_id in drop:
                del self._requested[avatar_id]
        add = [i for i in self._wanted if i not in self._requested]
        for start in range(0, len(add), SUBSCRIBE_CHUNK):
            chunk = add[start : start + SUBSCRIBE_CHUNK]
            out.append(json.dumps({"type": "subscribe", "avatars": chunk}, separators=(",", ":")))
        self._requested.update(dict.fromkeys(add))
        return out

    # --- what the service says ------------------------------------------------------------------

    def connection_lost(self) -> None:
        """The connection is gone: the next one starts with hello and the whole subscription."""
        self._requested.clear()
        self._hello_sent = False
        self.avatars = []
        self.ready = False
        self._fresh = True

    def receive(self, data: str | bytes) -> Frame | None:
        """One message from the service: a Frame, or None (ready, subscribed, pong, ended...).

        An `error` message raises its AsymfaceError leaf (status None); the stream goes on. Anything
        unreadable raises ValueError.
        """
        if isinstance(data, bytes | bytearray | memoryview):
            return decode_binary(bytes(data), self.avatars, arrays=self.arrays)
        doc = json.loads(data)
        kind = doc.get("type") if isinstance(doc, dict) else None
        if kind == "frame":
            frame = decode_json(doc, arrays=self.arrays, changes_only=self.changes_only and not self._fresh)
            self._fresh = False
            return frame
        if kind == "subscribed":
            self.avatars = [str(i) for i in doc["avatars"]]
            self._fresh = True
        elif kind == "ready":
            self.ready = True
            self._fresh = True
        elif kind == "error":
            code = str(doc.get("error", "error"))
            suggestions = tuple(str(s) for s in doc.get("suggestions") or ())
            raise CODES.get(code, InvalidRequest)(None, code, str(doc.get("detail", code)), suggestions)
        return None  # pong, ended, or a message type newer than this client


def closed_error(close_code: int | None, reason: str, reconnect: bool) -> AsymfaceError | None:
    """What a closed connection means: None to reconnect, else the error to raise (StreamClosed).

    A normal close (1000) is a StreamClosed too: the driver ends the iteration on it instead of raising.
    """
    code = ABNORMAL_CLOSE if close_code is None else close_code
    if code == NORMAL_CLOSE or code in PERMANENT_CLOSE_CODES or not reconnect:
        return StreamClosed(code, reason)
    return None
