"""GET /v1/avatars/{id}'s plain ASGI callable (api/avatars.py answer_get_avatar) against FastAPI's own handling
of get_avatar (`AsgiRoute.endpoint_app`, as before the fast path): every answer must be the same bytes."""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager

import pytest
from fastapi import FastAPI
from fastapi.testclient import TestClient
from starlette.types import Receive, Scope, Send

from asymface.api import create_app
from asymface.api.app import Asymface
from asymface.settings import Settings

from .test_face_fast import Answer, route_of

READ, WRITE = "read-key-0001", "write-key-0001"
NOW = 1_800_000_000.0
PATH = "/v1/avatars/{avatar_id}"


def fixed_clock_app(**settings: str) -> FastAPI:
    """An app whose hub reads NOW, whichever route answers, with avatars `bob` (moving) and `a.b` (at rest)."""
    app = create_app(Settings(**settings))  # type: ignore[arg-type]
    app.state.hub.now = lambda: NOW
    return app


@contextmanager
def seeded(app: FastAPI) -> Iterator[TestClient]:
    with TestClient(app) as c:
        auth = {"X-API-Key": WRITE}
        body = {"left": {"keyword": "sad"}, "right": {"keyword": "happy"}, "bias": 0.3, "transition_s": 2.0}
        assert c.put("/v1/avatars/bob", json=body, headers=auth).status_code == 200
        rest = {"left": {"vad": [0.1, 0.2, 0.3]}, "transition_s": 0, "regions": {"mouth": 0.5}, "speaking": True}
        assert c.put("/v1/avatars/a.b", json=rest, headers=auth).status_code == 200
        yield c


@pytest.fixture(scope="module")
def open_client() -> Iterator[TestClient]:
    with seeded(fixed_clock_app()) as c:
        yield c


@pytest.fixture(scope="module")
def keyed_client() -> Iterator[TestClient]:
    with seeded(fixed_clock_app(api_keys=f"read:{READ},write:{WRITE}")) as c:
        yield c


def fast_and_reference(client: TestClient, url: str, headers: dict[str, str] | None = None) -> tuple[Answer, Answer]:
    assert isinstance(client.app, Asymface)
    route = route_of(client.app, PATH, "GET")

    def answer() -> Answer:
        r = client.get(url, headers=headers)
        return r.status_code, list(r.headers.raw), r.content

    fast = answer()
    served, fast_paths = route.app, client.app.fast
    route.app, client.app.fast = route.endpoint_app, None
    try:
        reference = answer()
    finally:
        route.app, client.app.fast = served, fast_paths
    return fast, reference


VALID = {
    "now": "bob",
    "at rest, dotted id": "a.b",
    "at": "bob?at=1800000001.25",
    "at in the past": "bob?at=-5",
    "at integer": "bob?at=1800000000",
    "outputs": "bob?outputs=arkit,facs",
    "outputs with layering": "a.b?outputs=arkit",
    "outputs blank": "bob?outputs=",
    "at and outputs": "a.b?at=1800000000.5&outputs=%20facs%20,",
    "unknown parameter ignored": "bob?x=1&x=2",
}

INVALID = {
    "unknown avatar": "ghost",
    "unknown avatar with outputs": "ghost?outputs=arkit",
    "bad id character": "bad%20id",
    "id too long": "a" * 65,
    "at not a number": "bob?at=abc",
    "at blank": "bob?at=",
    "at nan": "bob?at=nan",
    "at inf": "bob?at=inf",
    "outputs too long": "bob?outputs=" + "a" * 201,
    "unknown output target": "bob?outputs=nope",
    "unknown target on an unknown avatar": "ghost?outputs=nope",
    "bad id and bad at": "bad%20id?at=abc",
    # valid, written so that only FastAPI reads them (the fast path passes them on)
    "at exponent": "bob?at=1.8e9",
    "at plus sign": "bob?at=%2B1800000000",
    "repeated at": "bob?at=1&at=2",
    "repeated outputs": "bob?outputs=arkit&outputs=facs",
}


@pytest.mark.parametrize("url", list(VALID.values()), ids=list(VALID))
def test_a_valid_poll_answers_the_bytes_of_fastapi(open_client: TestClient, url: str) -> None:
    fast, reference = fast_and_reference(open_client, f"/v1/avatars/{url}")
    assert fast[0] == 200
    assert fast == reference


@pytest.mark.parametrize("url", list(INVALID.values()), ids=list(INVALID))
def test_any_other_poll_answers_what_fastapi_answers(open_client: TestClient, url: str) -> None:
    fast, reference = fast_and_reference(open_client, f"/v1/avatars/{url}")
    assert fast == reference


@pytest.mark.parametrize(
    ("url", "status", "code"),
    [
        ("ghost", 404, "unknown_avatar"),
        ("bad%20id", 422, "invalid_request"),
        ("bob?at=abc", 422, "invalid_request"),
        ("bob?outputs=nope", 404, "unknown_target"),
    ],
    ids=["unknown", "id", "at", "target"],
)
def test_bad_polls_keep_their_status_and_code(open_client: TestClient, url: str, status: int, code: str) -> None:
    r = open_client.get(f"/v1/avatars/{url}")
    assert (r.status_code, r.json()["error"]) == (status, code)


KEYED = {
    "no key": ("bob", {}),
    "unknown key": ("bob", {"X-API-Key": "nope-nope-nope"}),
    "read key": ("bob", {"X-API-Key": READ}),
    "write key as bearer": ("bob?outputs=arkit", {"Authorization": f"Bearer {WRITE}"}),
    "bearer without a token": ("bob", {"Authorization": "Bearer "}),
    "no key on an unknown avatar": ("ghost", {}),
    "no key and a bad at": ("bob?at=abc", {}),
    "no key and a bad id": ("bad%20id", {}),
    "read key on an unknown avatar": ("ghost", {"X-API-Key": READ}),
}


@pytest.mark.parametrize(("url", "headers"), list(KEYED.values()), ids=list(KEYED))
def test_the_key_check_answers_what_fastapi_answers(
    keyed_client: TestClient, url: str, headers: dict[str, str]
) -> None:
    fast, reference = fast_and_reference(keyed_client, f"/v1/avatars/{url}", headers)
    assert fast == reference


def test_a_poll_without_a_key_is_401_with_its_challenge(keyed_client: TestClient) -> None:
    r = keyed_client.get("/v1/avatars/bob")
    assert (r.status_code, r.json()["error"], r.headers["www-authenticate"]) == (401, "unauthorized", "Bearer")


@pytest.mark.parametrize("url", list(VALID.values()), ids=list(VALID))
def test_a_valid_plainly_written_poll_never_reaches_fastapi(url: str) -> None:
    app = fixed_clock_app()
    route = route_of(app, PATH, "GET")

    async def refuse(scope: Scope, receive: Receive, send: Send) -> None:
        raise AssertionError(f"passed on to FastAPI: {scope['path']} {scope['query_string']!r}")

    route.endpoint_app = refuse
    with seeded(app) as client:
        assert client.get(f"/v1/avatars/{url}").status_code == 200
