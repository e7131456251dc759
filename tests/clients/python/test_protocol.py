"""The client's stream session, sans I/O: what it sends on each connection, what it makes of each message."""

import json

import numpy as np
import pytest

from asymface.stream import frames as server
from asymface_client import InvalidRequest, StreamClosed, UnknownKeyword
from asymface_client._protocol import SUBSCRIBE_CHUNK, StreamSession, check_ids, closed_error


def _sent(session: StreamSession) -> list[dict[str, object]]:
    return [json.loads(m) for m in session.outgoing()]


def test_a_new_connection_says_hello_first_then_subscribes() -> None:
    session = StreamSession(["ada", "bob", "ada"], fps=30, encoding="json", changes_only=True, key="secret-key")
    assert _sent(session) == [
        {"type": "hello", "fps": 30, "encoding": "json", "changes_only": True, "key": "secret-key"},
        {"type": "subscribe", "avatars": ["ada", "bob"]},
    ]
    assert session.outgoing() == []  # nothing more to say on this connection


def test_the_hello_has_no_key_or_changes_only_unless_asked() -> None:
    assert _sent(StreamSession()) == [{"type": "hello", "fps": 60, "encoding": "binary"}]


def test_push_false_is_said_in_the_hello_and_push_true_is_the_default_left_unsaid() -> None:
    assert _sent(StreamSession(push=False))[0] == {"type": "hello", "fps": 60, "encoding": "binary", "push": False}


def test_after_a_lost_connection_the_whole_subscription_is_sent_again() -> None:
    session = StreamSession(["ada"])
    session.outgoing()
    session.subscribe(["bob"])
    assert _sent(session) == [{"type": "subscribe", "avatars": ["bob"]}]
    session.connection_lost()
    assert _sent(session)[1:] == [{"type": "subscribe", "avatars": ["ada", "bob"]}]


def test_unsubscribe_sends_only_what_the_connection_had_asked_for() -> None:
    session = StreamSession(["ada", "bob", "cy"])
    session.outgoing()
    session.unsubscribe(["bob", "zed"])
    session.subscribe(["dee"])
    assert _sent(session) == [
        {"type": "unsubscribe", "avatars": ["bob"]},
        {"type": "subscribe", "avatars": ["dee"]},
    ]
    session.unsubscribe()
    assert _sent(session) == [{"type": "unsubscribe", "avatars": ["ada", "cy", "dee"]}]
    assert session.wanted == []


def test_a_big_subscription_is_sent_in_chunks_in_order() -> None:
    ids = [f"a{i}" for i in range(2 * SUBSCRIBE_CHUNK + 1)]
    messages = _sent(StreamSession(ids))[1:]
    assert [len(m["avatars"]) for m in messages] == [SUBSCRIBE_CHUNK, SUBSCRIBE_CHUNK, 1]  # type: ignore[arg-type]
    assert [i for m in messages for i in m["avatars"]] == ids  # type: ignore[attr-defined]


@pytest.mark.parametrize("bad", ["self", "", "a b", "x" * 65, 7], ids=["self", "empty", "space", "long", "int"])
def test_bad_ids_are_refused_before_anything_is_sent(bad: object) -> None:
    with pytest.raises(InvalidRequest, match=r"avatars\[1\]") as caught:
        check_ids(["ok", bad])  # type: ignore[list-item]
    assert caught.value.code == "invalid_message" and caught.value.status is None
    with pytest.raises(TypeError, match="list of ids"):
        check_ids("ada")


@pytest.mark.parametrize(
    ("kwargs", "match"), [({"fps": 0}, "fps"), ({"fps": 121}, "fps"), ({"encoding": "xml"}, "encoding")]
)
def test_bad_options_raise_value_error(kwargs: dict[str, object], match: str) -> None:
    with pytest.raises(ValueError, match=match):
        StreamSession(**kwargs)  # type: ignore[arg-type]


def test_binary_records_index_the_last_subscribed_list() -> None:
    session = StreamSession(["ada", "bob"])
    assert session.receive('{"type":"ready","version":1,"fps":60,"encoding":"binary"}') is None
    assert session.ready
    assert session.receive('{"type":"subscribed","avatars":["ada","bob"]}') is None
    faces = np.stack([np.full((2, 12), 0.25), np.full((2, 12), -0.5)])
    frame = session.receive(server.encode_binary(0, 1.0, np.arange(2), faces))
    assert frame is not None and list(frame.avatars) == ["ada", "bob"]
    assert float(np.asarray(frame.avatars["bob"])[1, 11]) == -0.5
    session.receive('{"type":"subscribed","avatars":["bob"]}')
    frame = session.receive(server.encode_binary(1, 1.1, np.arange(1), faces[1:]))
    assert frame is not None and list(frame.avatars) == ["bob"]


def test_a_json_frame_is_changes_only_after_the_first_full_one() -> None:
    session = StreamSession(["ada"], encoding="json", changes_only=True)
    session.receive('{"type":"subscribed","avatars":["ada"]}')
    face = '{"ada":{"left":[0,0,0,0,0,0,0,0,0,0,0,0],"right":[0,0,0,0,0,0,0,0,0,0,0,0]}}'
    first = session.receive(f'{{"type":"frame","seq":0,"t":1.0,"skipped":0,"avatars":{face}}}')
    second = session.receive(f'{{"type":"frame","seq":1,"t":1.1,"skipped":0,"avatars":{face}}}')
    assert first is not None and second is not None
    assert (first.changes_only, second.changes_only) == (False, True)


def test_an_error_message_raises_its_leaf_and_the_session_goes_on() -> None:
    session = StreamSession(["ada"])
    with pytest.raises(UnknownKeyword, match="glee") as caught:
        session.receive(
            '{"type":"error","error":"unknown_keyword","detail":"unknown keyword \'glee\'","suggestions":["glad"]}'
        )
    assert caught.value.suggestions == ("glad",) and caught.value.status is None
    with pytest.raises(InvalidRequest) as other:
        session.receive('{"type":"error","error":"too_many_subscriptions","detail":"at most 2"}')
    assert other.value.code == "too_many_subscriptions"
    assert session.receive('{"type":"pong","t":1,"frames":0,"skipped":0}') is None
    assert session.receive('{"type":"something_newer"}') is None


def test_a_lost_connection_forgets_the_index_table() -> None:
    session = StreamSession(["ada"])
    session.receive('{"type":"ready"}')
    session.receive('{"type":"subscribed","avatars":["ada"]}')
    session.connection_lost()
    assert session.avatars == [] and not session.ready
    with pytest.raises(ValueError, match="index 0"):
        session.receive(server.encode_binary(0, 1.0, np.arange(1), np.zeros((1, 2, 12))))


@pytest.mark.parametrize(
    ("code", "reconnect", "outcome"),
    [
        (1012, True, None),
        (1011, True, None),
        (1013, True, None),
        (None, True, None),
        (1001, True, None),
        (1008, True, 1008),
        (1003, True, 1003),
        (1009, True, 1009),
        (1000, True, 1000),
        (1012, False, 1012),
        (None, False, 1006),
    ],
    ids=[
        "restart",
        "bug",
        "busy",
        "dropped",
        "going-away",
        "policy",
        "unsupported",
        "too-big",
        "normal",
        "no-re",
        "no-re-drop",
    ],
)
def test_which_closes_reconnect(code: int | None, reconnect: bool, outcome: int | None) -> None:
    error = closed_error(code, "why", reconnect)
    if outcome is None:
        assert error is None
    else:
        assert isinstance(error, StreamClosed) and error.close_code == outcome and "why" in str(error)
