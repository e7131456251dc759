"""GET /v1/face's plain ASGI callable (api/face.py answer_get_face) against FastAPI's own handling of get_face.

The reference is the same app with the route served by `AsgiRoute.endpoint_app`, i.e. FastAPI validating
`face_query`'s parameters as it did before the fast path: every answer must be the same bytes.
"""

from __future__ import annotations

from collections.abc import Iterator
from urllib.parse import parse_qsl

import pytest
from fastapi import FastAPI
from fastapi.testclient import TestClient
from hypothesis import given
from hypothesis import strategies as st
from starlette.types import Receive, Scope, Send

from asymface.api import create_app
from asymface.api.app import Asymface
from asymface.api.face import plain_query
from asymface.api.fast import AsgiRoute
from asymface.settings import Settings

Answer = tuple[int, list[tuple[bytes, bytes]], bytes]


def route_of(app: FastAPI, path: str, method: str) -> AsgiRoute:
    return next(
        r for r in app.router.routes if isinstance(r, AsgiRoute) and r.path == path and method in (r.methods or ())
    )


def answer(client: TestClient, url: str) -> Answer:
    r = client.get(url)
    return r.status_code, list(r.headers.raw), r.content


def fast_and_reference(client: TestClient, path: str, url: str) -> tuple[Answer, Answer]:
    """The answer of the app as it is, then of the same app with FastAPI serving the route's endpoint."""
    assert isinstance(client.app, Asymface)
    route = route_of(client.app, path, "GET")
    fast = answer(client, url)
    served, fast_paths = route.app, client.app.fast
    route.app, client.app.fast = route.endpoint_app, None
    try:
        reference = answer(client, url)
    finally:
        route.app, client.app.fast = served, fast_paths
    return fast, reference


@pytest.fixture(scope="module")
def module_client() -> Iterator[TestClient]:
    with TestClient(create_app(Settings())) as c:
        yield c


VALID = {
    "the bench query": "left=sad&right=happy&bias=0.2",
    "left only": "left=sad",
    "vad sides": "left=0.1,0.2,0.3&right=-0.5,0.25,1",
    "every scalar": "left=happy&right=sad&bias=-1&inter_face=0.5&bias_valence_weight=1&symmetric_source=mean",
    "zero written as -0": "left=sad&bias=-0&inter_face=0.0",
    "long decimals": "left=sad&bias=0.12345678901234567",
    "outputs": "left=sad&right=happy&outputs=arkit,facs",
    "outputs spaced and blank items": "left=sad&outputs=%20arkit%20,,facs,",
    "blank outputs": "left=sad&outputs=",
    "speaking true": "left=happy&outputs=arkit&speaking=true",
    "speaking 0": "left=happy&outputs=arkit&speaking=0",
    "percent-encoded keyword": "left=s%61d",
    "plus and case in a keyword": "left=SAD&right=Happy",
    "an unknown parameter is ignored": "left=sad&foo=1&foo=2",
}

INVALID = {
    # FastAPI's validation (422) of each parameter class
    "missing left": "right=happy",
    "no query": "",
    "empty left": "left=",
    "left too long": "left=" + "a" * 201,
    "empty right": "left=sad&right=",
    "bias above range": "left=sad&bias=1.5",
    "bias below range": "left=sad&bias=-1.0001",
    "bias not a number": "left=sad&bias=abc",
    "bias blank": "left=sad&bias=",
    "bias without =": "left=sad&bias",
    "bias nan": "left=sad&bias=nan",
    "bias inf": "left=sad&bias=inf",
    "inter_face out of range": "left=sad&inter_face=2",
    "bias_valence_weight out of range": "left=sad&bias_valence_weight=-0.1",
    "symmetric_source unknown": "left=sad&symmetric_source=middle",
    "speaking not a bool": "left=sad&speaking=maybe",
    "outputs too long": "left=sad&outputs=" + "a" * 201,
    # the core's errors, raised while building the request
    "unknown keyword": "left=glee",
    "unknown right keyword": "left=sad&right=glee",
    "two numbers": "left=0.1,0.2",
    "four numbers": "left=0.1,0.2,0.3,0.4",
    "vad out of range": "left=0.1,0.2,5",
    "not numbers is a keyword": "left=1,x,0",
    "unknown output target": "left=sad&outputs=nope",
    # valid, but written so that only FastAPI reads them (the fast path passes them on)
    "exponent": "left=sad&bias=1e-1",
    "plus sign": "left=sad&bias=%2B0.2",
    "leading zero": "left=sad&bias=00.2",
    "spaces around a number": "left=sad&bias=%200.2%20",
    "speaking yes": "left=sad&outputs=arkit&speaking=yes",
    "repeated left": "left=sad&left=happy",
    "repeated bias": "left=sad&bias=0.1&bias=0.2",
}


@pytest.mark.parametrize("query", list(VALID.values()), ids=list(VALID))
def test_a_valid_query_answers_the_bytes_of_fastapi(module_client: TestClient, query: str) -> None:
    fast, reference = fast_and_reference(module_client, "/v1/face", f"/v1/face?{query}")
    assert fast[0] == 200
    assert fast == reference


@pytest.mark.parametrize("query", list(INVALID.values()), ids=list(INVALID))
def test_any_other_query_answers_what_fastapi_answers(module_client: TestClient, query: str) -> None:
    fast, reference = fast_and_reference(module_client, "/v1/face", f"/v1/face?{query}")
    assert fast == reference


@pytest.mark.parametrize(
    ("query", "status", "code"),
    [
        ("right=happy", 422, "invalid_request"),
        ("left=sad&bias=1.5", 422, "invalid_request"),
        ("left=sad&bias=abc", 422, "invalid_request"),
        ("left=glee", 404, "unknown_keyword"),
        ("left=0.1,0.2", 422, "invalid_vad"),
        ("left=sad&outputs=nope", 404, "unknown_target"),
    ],
    ids=["missing", "range", "number", "keyword", "vad", "target"],
)
def test_bad_parameters_keep_their_status_and_code(
    module_client: TestClient, query: str, status: int, code: str
) -> None:
    r = module_client.get(f"/v1/face?{query}")
    assert (r.status_code, r.json()["error"]) == (status, code)
    assert r.headers["content-type"] == "application/json"


@pytest.mark.parametrize("query", list(VALID.values()), ids=list(VALID))
def test_a_valid_plainly_written_query_never_reaches_fastapi(query: str) -> None:
    app = create_app(Settings())
    route = route_of(app, "/v1/face", "GET")

    async def refuse(scope: Scope, receive: Receive, send: Send) -> None:
        raise AssertionError(f"passed on to FastAPI: {scope['query_string']!r}")

    route.endpoint_app = refuse
    with TestClient(app) as client:
        assert client.get(f"/v1/face?{query}").status_code == 200


def test_get_answers_the_bytes_of_post(module_client: TestClient) -> None:
    got = module_client.get("/v1/face?left=sad&right=0.8,0.37,0.41&bias=0.2&inter_face=0.1&symmetric_source=mean")
    posted = module_client.post(
        "/v1/face",
        json={
            "left": {"keyword": "sad"},
            "right": {"vad": [0.8, 0.37, 0.41]},
            "bias": 0.2,
            "inter_face": 0.1,
            "symmetric_source": "mean",
        },
    )
    assert got.status_code == posted.status_code == 200
    assert got.content == posted.content


NAMES = ("a", "b", "left", "")


PIECES = st.sampled_from(["a", "b", "left", "=", "&", ";", "+", "%", "%61", "%2", "x"])


@given(st.lists(PIECES, max_size=12).map("".join))
def test_plain_query_reads_what_starlette_reads(text: str) -> None:
    pairs = [pair for pair in parse_qsl(text, keep_blank_values=True) if pair[0] in NAMES]
    found = dict(pairs)
    assert plain_query(text.encode("latin-1"), NAMES) == (found if len(found) == len(pairs) else None)
