"""Tests of api/stream.py (WebSocket /v1/stream) through TestClient, and of the committed protocol document."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import orjson
import pytest
from fastapi.testclient import TestClient
from pydantic import TypeAdapter, ValidationError
from starlette.testclient import WebSocketTestSession
from starlette.websockets import WebSocketDisconnect

from asymface.api import create_app
from asymface.api.messages import ClientMessage, ServerMessage
from asymface.api.streamdoc import export
from asymface.settings import Settings
from asymface.stream.frames import decode_binary
from asymface.stream.protocol import InvalidMessage, parse_message

from ..stream.test_protocol import INVALID, VALID

COMMITTED = Path(__file__).resolve().parents[2] / "openapi" / "stream.schema.json"


def next_of(ws: WebSocketTestSession, kind: str, limit: int = 500) -> Any:
    """The next server message of `kind` ("frame" for JSON frames, "binary" for binary ones)."""
    for _ in range(limit):
        message = ws.receive()
        if message["type"] == "websocket.close":
            raise WebSocketDisconnect(message["code"], message.get("reason"))
        if message.get("bytes") is not None:
            if kind == "binary":
                return decode_binary(message["bytes"])
            continue
        doc = orjson.loads(message["text"])
        if doc["type"] == kind:
            return doc
    raise AssertionError(f"no {kind} message in {limit}")


def closed_with(ws: WebSocketTestSession, limit: int = 500) -> int:
    for _ in range(limit):
        message = ws.receive()
        if message["type"] == "websocket.close":
            return int(message["code"])
    raise AssertionError("the server did not close")


def test_json_frames_show_what_get_polling_shows_at_the_same_t(client: TestClient) -> None:
    client.put("/v1/avatars/a", json={"left": {"keyword": "sad"}, "right": {"keyword": "happy"}, "transition_s": 60})
    with client.websocket_connect("/v1/stream") as ws:
        ws.send_json({"type": "hello", "fps": 60})
        assert next_of(ws, "ready")["fps"] == 60
        ws.send_json({"type": "subscribe", "avatars": ["a", "nobody"]})
        assert next_of(ws, "subscribed")["avatars"] == ["a", "nobody"]
        for _ in range(3):
            frame = next_of(ws, "frame")
            polled = client.get("/v1/avatars/a", params={"at": frame["t"]}).json()
            for side in ("left", "right"):
                np.testing.assert_allclose(frame["avatars"]["a"][side], polled[side]["fpa"], rtol=0, atol=1e-12)
            assert frame["avatars"]["nobody"] == {"left": [0.0] * 12, "right": [0.0] * 12}


def test_a_put_reaches_binary_subscribers_in_the_next_frames(client: TestClient) -> None:
    client.put("/v1/avatars/a", json={"left": {"keyword": "happy"}, "transition_s": 0})
    with client.websocket_connect("/v1/stream") as ws:
        ws.send_json({"type": "hello", "fps": 100, "encoding": "binary", "changes_only": True})
        ws.send_json({"type": "subscribe", "avatars": ["a"]})
        first = next_of(ws, "binary")
        assert first.index.tolist() == [0]
        put = client.put("/v1/avatars/a", json={"left": {"keyword": "sad"}, "transition_s": 0}).json()
        moved = next_of(ws, "binary")  # changes_only: the first frame after the put is the changed face
        assert moved.t >= put["t"]
        sad = client.post("/v1/face", json={"left": {"keyword": "sad"}}).json()
        np.testing.assert_allclose(moved.fpa[0, 0], sad["left"]["fpa"], atol=1e-6)


def test_a_put_is_pushed_to_subscribers_before_the_next_tick(client: TestClient) -> None:
    client.put("/v1/avatars/a", json={"left": {"keyword": "happy"}, "transition_s": 0})
    with client.websocket_connect("/v1/stream") as ws:
        ws.send_json({"type": "hello", "fps": 1, "encoding": "binary"})  # one tick a second
        ws.send_json({"type": "subscribe", "avatars": ["a"]})
        assert next_of(ws, "ready")["push"] is True
        first = next_of(ws, "binary")
        put = client.put("/v1/avatars/a", json={"left": {"keyword": "sad"}, "transition_s": 0}).json()
        pushed = next_of(ws, "binary")
        assert pushed.seq == first.seq + 1 and put["t"] <= pushed.t < first.t + 1  # off the grid, not a tick
        sad = client.post("/v1/face", json={"left": {"keyword": "sad"}}).json()
        np.testing.assert_allclose(pushed.fpa[0, 0], sad["left"]["fpa"], atol=1e-6)


def test_bad_messages_get_errors_and_the_stream_goes_on(client: TestClient) -> None:
    with client.websocket_connect("/v1/stream") as ws:
        ws.send_json({"type": "subscribe", "avatars": ["a"]})
        next_of(ws, "frame")
        ws.send_json({"type": "subscribe", "avatars": ["bad id"]})
        error = next_of(ws, "error")
        assert error["error"] == "invalid_message" and "bad id" in error["detail"]
        ws.send_json({"type": "set", "target": {"left": {"keyword": "glee"}}})
        assert next_of(ws, "error")["error"] == "unknown_keyword"
        assert next_of(ws, "frame")["type"] == "frame"


def test_play_streams_self_until_the_flow_ends(client: TestClient) -> None:
    flow = {"left": [{"t": 0, "emotion": {"keyword": "happy"}}, {"t": 0.05, "emotion": {"keyword": "sad"}}]}
    with client.websocket_connect("/v1/stream") as ws:
        ws.send_json({"type": "play", "flow": flow, "transition_s": 0})
        assert next_of(ws, "subscribed")["avatars"] == ["self"]
        ended = next_of(ws, "ended")
        assert ended["avatar"] == "self"


@pytest.mark.parametrize(
    ("data", "code"),
    [
        pytest.param("{oops", 1003, id="malformed-json"),
        pytest.param(b"\x01\x02", 1003, id="binary-message"),
        pytest.param(json.dumps({"type": "ping", "pad": "x" * 2000}), 1009, id="too-big"),
    ],
)
def test_abuse_closes_with_the_standard_codes(data: str | bytes, code: int) -> None:
    with TestClient(create_app(Settings(ws_max_message_bytes=1024))) as c, c.websocket_connect("/v1/stream") as ws:
        if isinstance(data, bytes):
            ws.send_bytes(data)
        else:
            ws.send_text(data)
        assert closed_with(ws) == code
    with TestClient(create_app(Settings())) as c, c.websocket_connect("/v1/stream") as ws:
        ws.send_json({"type": "ping"})
        assert next_of(ws, "pong")["frames"] == 0  # a fresh app: still healthy


def test_more_connections_than_allowed_close_1013() -> None:
    with TestClient(create_app(Settings(ws_max_connections=1))) as c, c.websocket_connect("/v1/stream") as first:
        first.send_json({"type": "ping"})
        next_of(first, "pong")
        with c.websocket_connect("/v1/stream") as second:
            assert closed_with(second) == 1013
        assert c.get("/readyz").json()["stream"]["connections"] == 1


def test_streams_need_a_read_key_in_a_header_or_the_hello() -> None:
    settings = Settings(api_keys="read:read-key-0001,write:write-key-0001")
    with TestClient(create_app(settings)) as c:
        with c.websocket_connect("/v1/stream", headers={"X-API-Key": "read-key-0001"}) as ws:
            ws.send_json({"type": "ping"})
            assert next_of(ws, "pong")["type"] == "pong"
        with c.websocket_connect("/v1/stream") as ws:
            ws.send_json({"type": "hello", "key": "write-key-0001"})
            assert next_of(ws, "ready")["type"] == "ready"
        with c.websocket_connect("/v1/stream") as ws:
            ws.send_json({"type": "subscribe", "avatars": ["a"]})
            assert closed_with(ws) == 1008
        with c.websocket_connect("/v1/stream", headers={"Authorization": "Bearer nope-nope-nope"}) as ws:
            assert closed_with(ws) == 1008


def test_readyz_counts_connections_and_frames(client: TestClient) -> None:
    with client.websocket_connect("/v1/stream") as ws:
        ws.send_json({"type": "subscribe", "avatars": ["a"]})
        next_of(ws, "frame")
        next_of(ws, "frame")
        stats = client.get("/readyz").json()["stream"]
        assert stats["connections"] == 1 and stats["frames"] >= 2
    assert client.get("/readyz").json()["stream"]["connections"] == 0


def test_committed_protocol_document_matches_the_code() -> None:
    assert COMMITTED.read_text(encoding="utf-8") == export(), (
        "openapi/stream.schema.json is out of date: run "
        "`PYTHONPATH=service .venv/bin/python -m asymface.api.streamdoc` and commit the result"
    )


def test_the_protocol_document_states_the_binary_layout() -> None:
    doc = json.loads(COMMITTED.read_text(encoding="utf-8"))
    frame = doc["x-binary-frame"]
    assert frame["header_bytes"] == 24 and frame["record_bytes"] == 100 and frame["floats_per_avatar"] == 24
    assert [(f["name"], f["offset"], f["type"]) for f in frame["header"]] == [
        ("magic", 0, "bytes[2]"),
        ("version", 2, "u8"),
        ("flags", 3, "u8"),
        ("seq", 4, "u32"),
        ("t", 8, "f64"),
        ("count", 16, "u32"),
        ("floats_per_avatar", 20, "u16"),
        ("skipped", 22, "u16"),
    ]
    assert set(doc["x-close-codes"]) == {"1000", "1003", "1008", "1009", "1011", "1012", "1013"}


CLIENT = TypeAdapter(ClientMessage)
SERVER = TypeAdapter(ServerMessage)


@pytest.mark.parametrize(("message", "command"), VALID)
def test_the_wire_models_accept_what_the_engine_accepts(message: dict[str, Any], command: object) -> None:
    CLIENT.validate_json(orjson.dumps(message))


@pytest.mark.parametrize("message", INVALID)
def test_the_wire_models_reject_what_the_engine_rejects(message: object) -> None:
    with pytest.raises(InvalidMessage):
        parse_message(orjson.dumps(message).decode(), 1 << 16)
    if message == {"type": "subscribe", "avatars": ["self"]}:
        return  # JSON Schema cannot say "any id but self"; the description says it
    with pytest.raises(ValidationError):
        CLIENT.validate_json(orjson.dumps(message))


def test_server_messages_follow_their_wire_models(client: TestClient) -> None:
    client.put("/v1/avatars/a", json={"left": {"keyword": "happy"}})
    flow = {"left": [{"t": 0, "emotion": {"keyword": "happy"}}, {"t": 0.02, "emotion": {"keyword": "sad"}}]}
    seen: set[str] = set()
    with client.websocket_connect("/v1/stream") as ws:
        for message in (
            {"type": "hello", "fps": 120},
            {"type": "subscribe", "avatars": ["a"]},
            {"type": "ping"},
            {"type": "set", "target": {"left": {"keyword": "nope"}}},
            {"type": "play", "flow": flow},
        ):
            ws.send_json(message)
        while seen != {"ready", "subscribed", "frame", "pong", "error", "ended"}:
            text = ws.receive_text()
            seen.add(SERVER.validate_json(text).type)


def test_a_write_asks_only_the_sessions_subscribed_to_its_avatars() -> None:
    from asymface.api.stream import Streams
    from asymface.stream.session import StreamSession

    from ..stream.helpers import crowd, resolve, target

    asked: list[str] = []

    class Asked(StreamSession):
        name = ""

        def touched(self, ids: Any, now: float | None = None) -> bool:
            asked.append(self.name)
            return super().touched(ids, now)

    c, w = crowd()
    streams = Streams()
    c.watch(streams.touched)
    sessions = {}
    for name, ids in (("ab", ["a", "b"]), ("b", ["b"]), ("c", ["c"])):
        s = Asked(c, resolve, 1000.0)
        s.name = name
        streams.opened(s)
        for message in ({"type": "hello", "encoding": "binary"}, {"type": "subscribe", "avatars": ids}):
            s.receive(orjson.dumps(message).decode(), 1000.0)
            streams.reindex(s)
        sessions[name] = s
    w.set("a", target("happy"), now=1000.0)
    assert asked == ["ab"]
    asked.clear()
    w.set("b", target("sad"), now=1000.0)
    assert sorted(asked) == ["ab", "b"]
    sessions["b"].receive(orjson.dumps({"type": "unsubscribe", "avatars": ["b"]}).decode(), 1000.0)
    streams.reindex(sessions["b"])
    streams.closed(sessions["ab"])
    asked.clear()
    w.set("b", target("angry"), now=1000.0)
    w.set("c", target("angry"), now=1000.0)
    assert asked == ["c"]
