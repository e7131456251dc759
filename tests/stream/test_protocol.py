"""Tests of stream/protocol.py: client messages parse into commands; what is an error and what closes."""

from __future__ import annotations

import orjson
import pytest

from asymface.core.errors import UnknownKeyword
from asymface.stream.protocol import (
    CLOSE_TOO_BIG,
    CLOSE_UNSUPPORTED,
    Hello,
    InvalidMessage,
    Ping,
    Play,
    ProtocolViolation,
    Set,
    Subscribe,
    Unsubscribe,
    error_message,
    parse_message,
)

LIMIT = 1 << 16

#: (message, command); shared with tests/api/test_stream.py, which checks the wire models accept them too.
VALID = [
    pytest.param({"type": "hello"}, Hello(), id="hello-defaults"),
    pytest.param(
        {"type": "hello", "fps": 120, "encoding": "binary", "changes_only": True, "key": "k" * 10},
        Hello(120, "binary", True, "k" * 10),
        id="hello-full",
    ),
    pytest.param({"type": "hello", "fps": None}, Hello(), id="null-is-absent"),
    pytest.param({"type": "subscribe", "avatars": ["a", "b.c", "a"]}, Subscribe(("a", "b.c")), id="subscribe"),
    pytest.param({"type": "unsubscribe"}, Unsubscribe(None), id="unsubscribe-all"),
    pytest.param({"type": "unsubscribe", "avatars": ["self"]}, Unsubscribe(("self",)), id="unsubscribe-self"),
    pytest.param(
        {"type": "play", "flow": {"left": [{"t": 0, "emotion": {"keyword": "happy"}}]}, "loop": True},
        Play({"left": [{"t": 0, "emotion": {"keyword": "happy"}}]}, loop=True),
        id="play",
    ),
    pytest.param({"type": "set", "target": {"left": {"keyword": "sad"}}}, Set({"left": {"keyword": "sad"}}), id="set"),
    pytest.param({"type": "ping"}, Ping(), id="ping"),
]

#: Messages answered with an error message (the session stays open).
INVALID = [
    pytest.param([1, 2], id="not-an-object"),
    pytest.param({"fps": 30}, id="no-type"),
    pytest.param({"type": "dance"}, id="unknown-type"),
    pytest.param({"type": "hello", "fsp": 30}, id="unknown-field"),
    pytest.param({"type": "hello", "fps": 0}, id="fps-low"),
    pytest.param({"type": "hello", "fps": 121}, id="fps-high"),
    pytest.param({"type": "hello", "fps": 30.0}, id="fps-float"),
    pytest.param({"type": "hello", "fps": True}, id="fps-bool"),
    pytest.param({"type": "hello", "encoding": "msgpack"}, id="encoding"),
    pytest.param({"type": "hello", "changes_only": 1}, id="changes-only-int"),
    pytest.param({"type": "hello", "key": ""}, id="empty-key"),
    pytest.param({"type": "subscribe"}, id="subscribe-nothing"),
    pytest.param({"type": "subscribe", "avatars": "a"}, id="subscribe-string"),
    pytest.param({"type": "subscribe", "avatars": ["a/b"]}, id="subscribe-bad-id"),
    pytest.param({"type": "subscribe", "avatars": ["self"]}, id="subscribe-self"),
    pytest.param({"type": "play", "flow": []}, id="play-flow-list"),
    pytest.param({"type": "play", "flow": {"left": []}, "loop": "yes"}, id="play-loop"),
    pytest.param({"type": "set"}, id="set-nothing"),
    pytest.param({"type": "ping", "id": 1}, id="ping-field"),
]


@pytest.mark.parametrize(("message", "command"), VALID)
def test_valid_messages_parse_into_commands(message: dict[str, object], command: object) -> None:
    assert parse_message(orjson.dumps(message).decode(), LIMIT) == command


@pytest.mark.parametrize("message", INVALID)
def test_invalid_messages_are_invalid_message_errors(message: object) -> None:
    with pytest.raises(InvalidMessage):
        parse_message(orjson.dumps(message).decode(), LIMIT)


@pytest.mark.parametrize(
    ("data", "code"),
    [
        pytest.param("{", CLOSE_UNSUPPORTED, id="malformed-json"),
        pytest.param("", CLOSE_UNSUPPORTED, id="empty"),
        pytest.param(b'{"type": "ping"}', CLOSE_UNSUPPORTED, id="binary"),
        pytest.param('{"type": "ping", "pad": "' + "x" * LIMIT + '"}', CLOSE_TOO_BIG, id="too-big"),
        pytest.param('"' + "é" * (LIMIT // 2) + '"', CLOSE_TOO_BIG, id="too-big-in-bytes"),
    ],
)
def test_some_messages_close_the_session(data: str | bytes, code: int) -> None:
    with pytest.raises(ProtocolViolation) as info:
        parse_message(data, LIMIT)
    assert info.value.close.code == code


def test_a_key_is_never_echoed_in_an_error() -> None:
    with pytest.raises(InvalidMessage) as info:
        parse_message(orjson.dumps({"type": "hello", "key": "s" * 300}).decode(), LIMIT)
    assert "sss" not in str(info.value)


def test_error_messages_carry_code_detail_and_suggestions() -> None:
    doc = orjson.loads(error_message(UnknownKeyword("hapy", ["happy"])))
    assert doc == {"type": "error", "error": "unknown_keyword", "detail": doc["detail"], "suggestions": ["happy"]}
    assert "hapy" in doc["detail"]
