"""PUT /v1/avatars/{id}'s plain write (api/avatars.py answer_put_avatar) against FastAPI's own handling of
put_avatar (`AsgiRoute.endpoint_app`: pydantic's model, then parse_target): the same answers, byte for byte.

A PUT changes what the next answer says (its rev, its origin), so each request goes to two apps with the same
history and the same fixed clock: one as it is, one with FastAPI serving the route's endpoint. Then what the
plain write reads against parse_target over random bodies, and what its memo keeps.
"""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import ExitStack
from typing import Any

import orjson
import pytest
from fastapi.testclient import TestClient
from hypothesis import given, settings
from starlette.types import Receive, Scope, Send

from asymface.api.app import Asymface
from asymface.api.avatars import plain_target
from asymface.core.lexicon import build_lexicon
from asymface.stream.pose import parse_target

from ..stream.helpers import assert_same_target
from .test_avatars_plain import target
from .test_avatars_poll import NOW, READ, WRITE, fixed_clock_app, seeded
from .test_face_fast import route_of

Answer = tuple[int, list[tuple[bytes, bytes]], bytes]
PATH = "/v1/avatars/{avatar_id}"
LEXICON = build_lexicon("")


@pytest.fixture(params=["open", "keys and cors"])
def pair(request: pytest.FixtureRequest) -> Iterator[tuple[TestClient, TestClient]]:
    """(plain, reference): two seeded apps alike, the reference with FastAPI serving put_avatar's endpoint."""
    extra = {"api_keys": f"read:{READ},write:{WRITE}", "cors_origins": "https://app.example", "max_avatars": "4"}
    options = {"max_avatars": "4"} if request.param == "open" else extra
    with ExitStack() as stack:
        plain = stack.enter_context(seeded(fixed_clock_app(**options)))
        reference = stack.enter_context(seeded(fixed_clock_app(**options)))
        assert isinstance(reference.app, Asymface)
        route = route_of(reference.app, PATH, "PUT")
        route.app, reference.app.fast = route.endpoint_app, None
        yield plain, reference


def answer(client: TestClient, method: str, url: str, options: dict[str, Any]) -> Answer:
    r = client.request(method, url, **options)
    return r.status_code, list(r.headers.raw), r.content


KEY = {"X-API-Key": WRITE}
PUTS: dict[str, tuple[str, dict[str, Any]]] = {
    "a new avatar": ("carol", {"json": {"left": {"keyword": "angry"}, "transition_s": 0.5}}),
    "a moving avatar again": ("bob", {"json": {"left": {"vad": [0.2, -0.1, 0.4]}, "ease": "step", "bias": -0.4}}),
    "a resting avatar again": ("a.b", {"json": {"left": {"keyword": "sad"}, "right": {"keyword": "happy"}}}),
    "edits and every number": (
        "carol",
        {
            "json": {
                "left": {"keyword": "happy", "dv": 0.1, "da": -0.2, "dd": 0.05, "weight": 0.5},
                "right": {"vad": [0, 0, 0]},
                "inter_face": 0.3,
                "bias_valence_weight": 0.1,
                "symmetric_source": "mean",
                "transition_s": 3600,
                "ease": "cubic",
            }
        },
    ),
    "integers for floats": ("dan", {"json": {"left": {"vad": [1, 0, -1]}, "transition_s": 2}}),
    "a null right": ("carol", {"json": {"left": {"keyword": "calm"}, "right": None}}),
    "regions (FastAPI reads it)": ("a.b", {"json": {"left": {"keyword": "sad"}, "regions": {"mouth": 0.2}}}),
    "speaking (FastAPI reads it)": ("bob", {"json": {"left": {"keyword": "sad"}, "speaking": True}}),
    "both (FastAPI reads it)": ("bob", {"json": {"left": {"keyword": "sad"}, "both": {"dv": 0.2}}}),
    "a fifth avatar: 409": ("erin", {"json": {"left": {"keyword": "sad"}}}),
    "an unknown keyword": ("carol", {"json": {"left": {"keyword": "hapy"}}}),
    "a bad vad": ("carol", {"json": {"left": {"vad": [2, 0, 0]}}}),
    "a bool for a number": ("carol", {"json": {"left": {"keyword": "sad"}, "bias": True}}),
    "an unknown field": ("carol", {"json": {"left": {"keyword": "sad"}, "colour": "red"}}),
    "keyword and vad": ("carol", {"json": {"left": {"keyword": "sad", "vad": [0, 0, 0]}}}),
    "no left": ("carol", {"json": {"right": {"keyword": "sad"}}}),
    "not an object": ("carol", {"json": ["left"]}),
    "bad json": ("carol", {"content": b'{"left":'}),
    "an empty body": ("carol", {"content": b""}),
    "over the limit": ("carol", {"content": b" " * 70_000}),
    "the reserved id": ("self", {"json": {"left": {"keyword": "sad"}}}),
    "a bad id": ("bad%20id", {"json": {"left": {"keyword": "sad"}}}),
    "an id too long": ("a" * 65, {"json": {"left": {"keyword": "sad"}}}),
    "no key": ("carol", {"json": {"left": {"keyword": "sad"}}, "headers": {}}),
    "a read key": ("carol", {"json": {"left": {"keyword": "sad"}}, "headers": {"X-API-Key": READ}}),
    "an origin": ("carol", {"json": {"left": {"keyword": "sad"}}, "headers": {**KEY, "origin": "https://app.example"}}),
    "another host": ("carol", {"json": {"left": {"keyword": "sad"}}, "headers": {**KEY, "host": "evil.example"}}),
}


def test_every_put_answers_the_bytes_of_fastapi(pair: tuple[TestClient, TestClient]) -> None:
    """In one history: each PUT twice (the second from the memo), each followed by a poll of the avatar."""
    plain, reference = pair
    statuses = set()
    for name, (avatar_id, options) in PUTS.items():
        options = {"headers": KEY, **options}
        for attempt in range(2):
            mine = answer(plain, "PUT", f"/v1/avatars/{avatar_id}", options)
            assert mine == answer(reference, "PUT", f"/v1/avatars/{avatar_id}", options), (name, attempt)
            statuses.add(mine[0])
            poll = ("GET", f"/v1/avatars/{avatar_id}", {"headers": {"X-API-Key": READ}})
            assert answer(plain, *poll) == answer(reference, *poll), (name, attempt)
    assert {200, 404, 409, 413, 422} <= statuses


def test_a_plain_put_never_enters_the_middleware_nor_fastapi() -> None:
    app = fixed_clock_app()
    with seeded(app) as client:
        assert isinstance(app, Asymface)
        built, route = app.middleware_stack, route_of(app, PATH, "PUT")
        endpoint = route.endpoint_app

        async def refuse(scope: Scope, receive: Receive, send: Send) -> None:
            raise AssertionError(f"went through the middleware: {scope['method']} {scope['path']}")

        app.middleware_stack, route.endpoint_app = refuse, refuse
        try:
            r = client.put("/v1/avatars/bob", json={"left": {"keyword": "happy"}, "transition_s": 0})
            assert r.status_code == 200 and r.json()["t"] == NOW
        finally:
            app.middleware_stack, route.endpoint_app = built, endpoint


@settings(max_examples=150, deadline=None)
@given(target)
def test_a_plain_target_is_parse_targets_to_the_bit(doc: dict[str, Any]) -> None:
    mine = plain_target(orjson.dumps(doc), LEXICON)
    assert mine is not None, doc
    assert_same_target(mine, parse_target(doc, LEXICON.resolve))


def test_a_repeated_put_is_written_anew_and_a_refused_one_refused_again() -> None:
    """The memo of what bodies read as (api/fast.Memo, tested in test_fast_paths) keeps no write and no error."""
    app = fixed_clock_app()
    with seeded(app) as client:
        good, bad = {"left": {"keyword": "happy"}}, {"left": {"keyword": "hapy"}}
        for _ in range(3):
            assert client.put("/v1/avatars/z", json=good).status_code == 200
            assert client.put("/v1/avatars/z", json=bad).status_code == 404
        revs = [client.put("/v1/avatars/z", json=good).json()["rev"] for _ in range(2)]
        assert revs[1] == revs[0] + 1
