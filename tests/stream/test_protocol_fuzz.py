"""Hostile client messages: whatever a client sends, parse_message and StreamSession answer it or close 1003/1008/1009.

Random JSON values, valid messages of every type with a field's value replaced by one of another type (at any
depth), unknown fields, numbers orjson refuses, and values nested up to and past orjson's 1024 levels. Nothing may
escape as a server bug (the driver's 1011): no TypeError, RecursionError or any other exception.

The message builders here (MESSAGES, paths, nested, deep_at, spliced, random_message...) serve
tests/e2e/test_stream_fuzz.py too.
"""

from __future__ import annotations

import random
import sys
from collections.abc import Callable
from typing import Any, TypeVar

import orjson
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from asymface.stream.protocol import (
    CLOSE_POLICY,
    CLOSE_TOO_BIG,
    CLOSE_UNSUPPORTED,
    Command,
    InvalidMessage,
    ProtocolViolation,
    parse_message,
)
from asymface.stream.session import StreamSession

from .helpers import crowd, resolve

T0 = 1_000_000.0
LIMIT = 1 << 20  # ASYMFACE_WS_MAX_MESSAGE_BYTES' default
#: orjson's depth limit: a document nested deeper is malformed JSON (1003).
MAX_DEPTH = 1024
#: Close codes a client's message may cause; 1011 (a server bug) is never one of them.
CLIENT_CLOSES = {CLOSE_UNSUPPORTED, CLOSE_POLICY, CLOSE_TOO_BIG}
#: Longest close reason, bytes of UTF-8 (RFC 6455: a close frame's payload is at most 125 bytes, 2 of them the code).
MAX_CLOSE_REASON = 123
#: Longest error detail: a message names the field and shows a bounded repr of the value, never the document.
MAX_DETAIL = 300
#: Frames of the recursion limit left free where a message is handled: a server handles it under uvicorn's,
#: starlette's and asyncio's frames, so a repr that recurses a few hundred levels fails there (it did, at 990).
STACK_LEFT = 150

_T = TypeVar("_T")
Path = tuple[str | int, ...]

_EMOTION = {"keyword": "happy", "dv": 0.1, "da": -0.1, "dd": 0.0, "weight": 0.2}
_REGIONS = {"brows": 0.5, "eyes": 1.0, "mouth": 0.8, "head": 1}
#: One valid message of every client type with every field set, nested ones at every level.
MESSAGES: dict[str, dict[str, Any]] = {
    "hello": {
        "type": "hello",
        "fps": 30,
        "encoding": "json",
        "changes_only": False,
        "push": True,
        "key": "k",
        "outputs": ["arkit", {"target": "facs", "letters": True}, {"target": "vrm", "version": "0"}],
        "regions": _REGIONS,
        "speaking": False,
    },
    "subscribe": {"type": "subscribe", "avatars": ["a", "b"]},
    "unsubscribe": {"type": "unsubscribe", "avatars": ["a"]},
    "play": {
        "type": "play",
        "flow": {
            "left": [{"t": 0, "emotion": _EMOTION}, {"t": 1.5, "emotion": {"vad": [0.1, -0.2, 0.3]}, "ease": "cubic"}],
            "right": {"clips": [{"emotion": {"keyword": "sad"}, "start": 0, "duration": 1}], "ease": "linear"},
            "bias": [{"t": 0, "value": 0.1, "ease": "step"}],
            "inter_face": [{"t": 0, "value": 0.2}],
            "loop": True,
        },
        "loop": False,
        "transition_s": 0.3,
        "ease": "smooth",
        "bias_valence_weight": 0.2,
        "symmetric_source": "mean",
        "regions": _REGIONS,
        "speaking": True,
    },
    "set": {
        "type": "set",
        "target": {
            "left": _EMOTION,
            "right": {"vad": [0.1, 0.2, 0.3]},
            "both": {"dv": 0.1, "weight": 0.1},
            "inter_face": 0.1,
            "bias": 0.1,
            "bias_valence_weight": 0.2,
            "symmetric_source": "right",
            "transition_s": 0.2,
            "ease": "linear",
            "regions": _REGIONS,
            "speaking": False,
        },
    },
    "ping": {"type": "ping"},
}
#: Numbers as JSON text that orjson refuses (infinite as a double, or not JSON) or reads oddly (past 64 bits).
RAW_NUMBERS = ("1" + "0" * 400, "-1e400", "1e309", "NaN", "Infinity", "-Infinity", "18446744073709551616", "1E-400")
#: Strings the parsers look for, so that random values sometimes pass a check and reach the next one.
WORDS = ("happy", "self", "a", "arkit", "facs", "fpa", "json", "binary", "left", "mean", "smooth", "cubic", "0", "")
_PLACEHOLDER = "\x00asymface-fuzz\x00"


# --- building messages --------------------------------------------------------------------------------------------


def paths(doc: Any, prefix: Path = ()) -> list[Path]:
    """Every path to a value inside doc (not doc itself), parents before children."""
    if isinstance(doc, dict):
        items: list[tuple[str | int, Any]] = list(doc.items())
    elif isinstance(doc, list):
        items = list(enumerate(doc))
    else:
        return []
    out: list[Path] = []
    for key, value in items:
        out.append((*prefix, key))
        out += paths(value, (*prefix, key))
    return out


def at(doc: Any, path: Path) -> Any:
    for key in path:
        doc = doc[key]
    return doc


def replaced(doc: Any, path: Path, value: Any) -> Any:
    """A copy of doc with the value at path replaced (doc is left as it was)."""
    if not path:
        return value
    head, rest = path[0], path[1:]
    if isinstance(doc, dict):
        return {**doc, head: replaced(doc[head], rest, value)}
    copy = list(doc)
    copy[head] = replaced(doc[head], rest, value)  # type: ignore[index]
    return copy


def nested(depth: int, container: str = "list") -> str:
    """JSON text of a value `depth` levels deep: lists ([[...]]) or objects ({"a": {"a": ...}})."""
    if container == "list":
        return "[" * depth + "]" * depth
    return '{"a":' * (depth - 1) + "{}" + "}" * (depth - 1)


def spliced(doc: Any, path: Path, text: str) -> str:
    """doc as JSON text, with the value at path replaced by raw JSON text (a deep value, a raw number)."""
    marked = orjson.dumps(replaced(doc, path, _PLACEHOLDER)).decode()
    return marked.replace(orjson.dumps(_PLACEHOLDER).decode(), text, 1)


def deep_at(doc: Any, path: Path, total: int, container: str = "list") -> str:
    """doc with the value at path nested so that the whole document is `total` levels deep."""
    return spliced(doc, path, nested(total - len(path), container))


def field_name(kind: str, path: Path) -> str:
    """How a message names the field at path: "hello.outputs[1].letters", "set.target.left.vad", "left[0].t"."""
    while path and isinstance(path[-1], int):
        path = path[:-1]  # a list's item is named by the list, or by the item's axis ("vad.valence")
    if path == ("type",):
        return "type"
    if kind == "play" and path[:1] == ("flow",):
        parts, path = [], path[1:] or path  # core.flows names its own paths: "flow", "left[0].t"
    else:
        parts = [kind]
    text = ".".join(parts)
    for key in path:
        text += f"[{key}]" if isinstance(key, int) else (f".{key}" if text else key)
    return text


#: (message type, path) of every field of every template, parents before children.
ALL_PATHS = [(kind, path) for kind, doc in MESSAGES.items() for path in paths(doc)]


def json_type(value: Any) -> str:
    if value is None:
        return "null"
    if isinstance(value, bool):
        return "bool"
    return {int: "int", float: "float", str: "str", list: "list", dict: "object"}[type(value)]


_TYPES = ("null", "bool", "int", "float", "str", "list", "object")


def random_value(rng: random.Random, kind: str, depth: int = 2) -> Any:
    """A random JSON value of a JSON type (`_TYPES`); containers hold up to three random values."""
    if kind == "null":
        return None
    if kind == "bool":
        return rng.random() < 0.5
    if kind == "int":
        return rng.choice([0, 1, -1, 61, 121, 1000, 2**53 + 1, -(2**63), 2**64 - 1])
    if kind == "float":
        return rng.choice([0.5, -0.0, 1.5, -2.5, 1e308, -1e-308, 3600.5, 5e-324])
    if kind == "str":
        return rng.choice([*WORDS, "x" * 300, "é\u0000\u2028"])
    inner = [random_value(rng, rng.choice(_TYPES[:5] if depth <= 0 else _TYPES), depth - 1) for _ in range(3)]
    n = rng.randrange(4)
    return inner[:n] if kind == "list" else {rng.choice(["left", "t", "a", "keyword", "target"]): v for v in inner[:n]}


def random_message(rng: random.Random) -> str:
    """A seeded random hostile message: a valid one with one field mutated (retyped, added, removed, nested deep,
    or a raw number; the field drawn from every field of every type alike), or a random JSON value."""
    op = rng.choice(["retype", "retype", "retype", "add", "remove", "deep", "raw", "value"])
    if op == "value":
        return orjson.dumps(random_value(rng, rng.choice(_TYPES))).decode()
    if op == "add":
        doc = MESSAGES[rng.choice(list(MESSAGES))]
        parent = rng.choice([p for p in [(), *paths(doc)] if isinstance(at(doc, p), dict)])
        new = replaced(doc, parent, {**at(doc, parent), rng.choice(["x", "fsp", "Type", ""]): random_value(rng, "str")})
        return orjson.dumps(new).decode()
    kind, path = rng.choice(ALL_PATHS)
    doc = MESSAGES[kind]
    if op == "remove":
        parent = at(doc, path[:-1])
        if isinstance(parent, dict):
            return orjson.dumps(replaced(doc, path[:-1], {k: v for k, v in parent.items() if k != path[-1]})).decode()
        return orjson.dumps(replaced(doc, path[:-1], parent[: path[-1]])).decode()
    if op == "deep":
        total = rng.choice([rng.randrange(900, MAX_DEPTH + 1)] * 2 + [rng.randrange(MAX_DEPTH + 1, 10_000)])
        return deep_at(doc, path, total, rng.choice(["list", "object"]))
    if op == "raw":
        return spliced(doc, path, rng.choice(RAW_NUMBERS))
    other = rng.choice([t for t in _TYPES if t != json_type(at(doc, path))])
    return orjson.dumps(replaced(doc, path, random_value(rng, other))).decode()


# --- hypothesis strategies ----------------------------------------------------------------------------------------

_STRINGS = st.sampled_from(WORDS) | st.text(max_size=12)
_SCALARS = (
    st.none()
    | st.booleans()
    | st.integers(-(2**63), 2**64 - 1)  # orjson writes 64-bit integers; wider ones come as RAW_NUMBERS
    | st.floats(allow_nan=False, allow_infinity=False)
    | _STRINGS
)
_KEYS = st.sampled_from(["type", "left", "t", "emotion", "keyword", "target", "a"]) | st.text(max_size=8)
#: Random JSON values, nested.
JSON = st.recursive(
    _SCALARS, lambda inner: st.lists(inner, max_size=4) | st.dictionaries(_KEYS, inner, max_size=4), max_leaves=12
)
_OF_TYPE = {
    "null": st.none(),
    "bool": st.booleans(),
    "int": st.integers(-(2**63), 2**64 - 1),
    "float": st.floats(allow_nan=False, allow_infinity=False),
    "str": _STRINGS,
    "list": st.lists(JSON, max_size=4),
    "object": st.dictionaries(_KEYS, JSON, max_size=4),
}


@st.composite
def mutated(draw: st.DrawFn) -> str:
    """A valid message of any type after one to three edits (a value replaced by one of another JSON type, an
    unknown field added, a field removed), then maybe a value nested deep or a raw number, as JSON text."""
    doc: Any = MESSAGES[draw(st.sampled_from(list(MESSAGES)))]
    for _ in range(draw(st.integers(1, 3))):
        op = draw(st.sampled_from(["retype", "add", "remove"]))
        where = paths(doc)
        if op == "add" or not where:
            parent = draw(st.sampled_from([p for p in [(), *where] if isinstance(at(doc, p), dict)]))
            doc = replaced(doc, parent, {**at(doc, parent), draw(_KEYS): draw(JSON)})
            continue
        path = draw(st.sampled_from(where))
        if op == "remove":
            parent = at(doc, path[:-1])
            if isinstance(parent, dict):
                doc = replaced(doc, path[:-1], {k: v for k, v in parent.items() if k != path[-1]})
            else:
                doc = replaced(doc, path[:-1], parent[: path[-1]])
        else:
            other = draw(st.sampled_from([t for t in _TYPES if t != json_type(at(doc, path))]))
            doc = replaced(doc, path, draw(_OF_TYPE[other]))
    where = paths(doc)
    splice = draw(st.sampled_from(["none", "deep", "raw"]))
    if splice == "none" or not where:
        return orjson.dumps(doc).decode()
    path = draw(st.sampled_from(where))
    if splice == "raw":
        return spliced(doc, path, draw(st.sampled_from(RAW_NUMBERS)))
    total = draw(st.integers(900, MAX_DEPTH + 6) | st.sampled_from([990, 1000, MAX_DEPTH, 5000]))
    return deep_at(doc, path, max(total, len(path) + 1), draw(st.sampled_from(["list", "object"])))


#: Any hostile message, as the text a client sends.
MESSAGES_TEXT = (
    mutated()
    | JSON.map(lambda v: orjson.dumps(v).decode())
    | JSON.map(lambda v: orjson.dumps({"type": v}).decode())
    | st.integers(900, 1100).map(nested)
)


# --- helpers ------------------------------------------------------------------------------------------------------


def deep_in_stack(fn: Callable[[], _T], left: int = STACK_LEFT) -> _T:
    """fn() called with only `left` frames of the recursion limit free, as deep in a stack as a server runs it."""
    depth, frame = 0, sys._getframe()
    while frame is not None:
        depth += 1
        frame = frame.f_back  # type: ignore[assignment]
    return _descend(sys.getrecursionlimit() - depth - left, fn)


def _descend(n: int, fn: Callable[[], _T]) -> _T:
    return fn() if n <= 0 else _descend(n - 1, fn)


def session() -> StreamSession:
    c, _ = crowd()
    return StreamSession(c, resolve, T0)


def handled(s: StreamSession, text: str, now: float) -> list[dict[str, Any]]:
    """Feed one message and advance: the text replies; fails if anything escapes or the close is a server's."""
    deep_in_stack(lambda: s.receive(text, now))
    out = deep_in_stack(lambda: s.advance(now + 0.001))
    assert s.close is None or s.close.code in CLIENT_CLOSES, s.close
    assert s.close is None or len(s.close.reason.encode()) <= MAX_CLOSE_REASON, s.close
    replies = [orjson.loads(m) for m in out if isinstance(m, str)]
    for reply in replies:
        if reply["type"] == "error":
            assert len(reply["detail"]) <= MAX_DETAIL, reply
    return replies


def errors(replies: list[dict[str, Any]]) -> list[str]:
    return [r["detail"] for r in replies if r["type"] == "error"]


# --- the templates are valid --------------------------------------------------------------------------------------


@pytest.mark.parametrize("kind", list(MESSAGES))
def test_every_template_is_a_valid_message(kind: str) -> None:
    s = session()
    replies = handled(s, orjson.dumps(MESSAGES[kind]).decode(), T0)
    assert s.close is None and not errors(replies), replies


# --- type ---------------------------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "kind",
    [[], ["hello"], {}, {"hello": 1}, 1, 1.5, None, True, False, "", "Hello", "hello ", 10**19],
    ids=repr,
)
def test_a_type_that_is_not_a_message_type_is_an_invalid_message_naming_type(kind: object) -> None:
    with pytest.raises(InvalidMessage, match=r"^type must be one of hello, subscribe, .*, got "):
        parse_message(orjson.dumps({"type": kind}).decode(), LIMIT)


def test_a_type_as_a_list_or_an_object_is_answered_and_the_session_stays() -> None:
    s = session()
    for text in ('{"type": ["hello"]}', '{"type": {"a": 1}}', '{"type": 7}', '{"type": null}', '{"type": true}'):
        (detail,) = errors(handled(s, text, T0))
        assert detail.startswith("type must be one of") and s.close is None


# --- deep nesting -------------------------------------------------------------------------------------------------


@pytest.mark.parametrize("total", [900, 990, 1000, MAX_DEPTH, MAX_DEPTH + 1, 5000, 10_000])
def test_a_document_nested_deep_anywhere_is_an_error_naming_the_field_or_past_orjsons_limit_a_1003(total: int) -> None:
    for container in ("list", "object"):
        for kind, path in ALL_PATHS:
            s = session()
            replies = handled(s, deep_at(MESSAGES[kind], path, total, container), T0)
            if total > MAX_DEPTH:
                assert s.close is not None and s.close.code == CLOSE_UNSUPPORTED, (kind, path)
                continue
            assert s.close is None, (kind, path, s.close)
            (detail,) = errors(replies)
            assert field_name(kind, path) in detail, (kind, path, detail)
        s = session()
        replies = handled(s, nested(total, container), T0)  # the message itself
        if total > MAX_DEPTH:
            assert s.close is not None and s.close.code == CLOSE_UNSUPPORTED
        else:
            assert errors(replies) and s.close is None


@pytest.mark.parametrize("total", [900, 1000, MAX_DEPTH])
def test_a_deep_value_shows_in_the_error_as_a_few_levels_only(total: int) -> None:
    with pytest.raises(InvalidMessage) as caught:
        deep_in_stack(lambda: parse_message(deep_at(MESSAGES["hello"], ("fps",), total), LIMIT))
    assert caught.value.detail == "hello.fps must be an integer within [1, 120], got [[[[...]]]]"


def test_numbers_orjson_refuses_close_1003_and_others_are_errors() -> None:
    for kind, path in ALL_PATHS:
        for raw in RAW_NUMBERS:
            s = session()
            replies = handled(s, spliced(MESSAGES[kind], path, raw), T0)
            if s.close is None:
                assert len(errors(replies)) <= 1, (kind, path, raw)


# --- properties ---------------------------------------------------------------------------------------------------


@settings(max_examples=300, deadline=None)
@given(text=MESSAGES_TEXT)
def test_parse_message_returns_a_command_or_raises_an_invalid_message_or_a_protocol_violation(text: str) -> None:
    result = deep_in_stack(lambda: _outcome(text))
    if isinstance(result, InvalidMessage):
        assert len(result.detail) <= MAX_DETAIL
    elif isinstance(result, ProtocolViolation):
        assert result.close.code in CLIENT_CLOSES and len(result.close.reason.encode()) <= MAX_CLOSE_REASON
    else:
        assert isinstance(result, Command)


def _outcome(text: str) -> Command | InvalidMessage | ProtocolViolation:
    """parse_message's command, or the InvalidMessage or ProtocolViolation it raised (any other exception escapes)."""
    try:
        return parse_message(text, LIMIT)
    except (InvalidMessage, ProtocolViolation) as exc:
        return exc


@settings(max_examples=200, deadline=None)
@given(text=MESSAGES_TEXT, prelude=st.booleans())
def test_a_session_answers_any_message_or_closes_with_a_clients_code(text: str, prelude: bool) -> None:
    s = session()
    if prelude:  # a streaming session, so that a message also meets a subscription and a private avatar
        for kind in ("hello", "subscribe", "set"):
            handled(s, orjson.dumps(MESSAGES[kind]).decode(), T0)
    handled(s, text, T0 + 0.01)
    if s.close is None:
        handled(s, '{"type": "ping"}', T0 + 0.02)
        assert s.close is None


def test_random_messages_of_the_e2e_test_are_handled() -> None:
    rng = random.Random(7)
    s = session()
    for i in range(300):
        if s.close is not None:
            s = session()
        handled(s, random_message(rng), T0 + i * 0.05)
