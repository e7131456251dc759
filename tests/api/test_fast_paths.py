"""api/fast.py: the hot routes answered ahead of the middleware stack give the stack's answers, byte for byte.

Each request is sent to two apps built alike, one with ASYMFACE_FAST_PATHS on (the default) and one with it
off, and the status, raw headers and body must be equal: valid and invalid requests, refused hosts, CORS, HEAD,
bodies over the limit, unknown keywords and avatars, missing keys. Then the two caches behind the fast answers
(api/fast.Memo for the pure face routes, api/avatars.Resting for resting avatars) against fresh computation.
"""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import ExitStack
from typing import Any

import pytest
from fastapi.testclient import TestClient
from starlette.types import Receive, Scope, Send

from asymface.api import create_app
from asymface.api.app import Asymface
from asymface.api.fast import Memo
from asymface.settings import Settings

from .test_avatars_poll import NOW, READ, WRITE, fixed_clock_app, seeded

Answer = tuple[int, list[tuple[bytes, bytes]], bytes]
POST_BODY = b'{"left":{"keyword":"neutral"},"right":{"keyword":"happy"},"bias":-0.3}'

REQUESTS: dict[str, tuple[str, str, dict[str, Any]]] = {
    "get face": ("GET", "/v1/face?left=sad&right=happy&bias=0.2", {}),
    "get face, outputs": ("GET", "/v1/face?left=0.1,0.2,0.3&outputs=arkit,facs&speaking=true", {}),
    "get face, bias out of range": ("GET", "/v1/face?left=sad&bias=7", {}),
    "get face, unknown keyword": ("GET", "/v1/face?left=hapy", {}),
    "get face, no left": ("GET", "/v1/face", {}),
    "get face, another host": ("GET", "/v1/face?left=sad", {"headers": {"host": "evil.example"}}),
    "get face, an origin": ("GET", "/v1/face?left=sad", {"headers": {"origin": "https://app.example"}}),
    "head face": ("HEAD", "/v1/face?left=sad", {}),
    "post face": ("POST", "/v1/face", {"content": POST_BODY}),
    "post face, outputs": ("POST", "/v1/face", {"json": {"left": {"keyword": "sad"}, "outputs": ["vrm"]}}),
    "post face, bad json": ("POST", "/v1/face", {"content": b'{"left":'}),
    "post face, bad vad": ("POST", "/v1/face", {"json": {"left": {"vad": [2, 0, 0]}}}),
    "post face, unknown keyword": ("POST", "/v1/face", {"json": {"left": {"keyword": "hapy"}}}),
    "post face, over the limit": ("POST", "/v1/face", {"content": b" " * 70_000}),
    "post face, streamed over the limit": ("POST", "/v1/face", {"chunks": [b" " * 40_000] * 2}),
    "post face, streamed": ("POST", "/v1/face", {"chunks": [POST_BODY[:20], POST_BODY[20:]]}),
    "put face": ("PUT", "/v1/face", {"content": POST_BODY}),
    "poll moving": ("GET", "/v1/avatars/bob", {}),
    "poll resting": ("GET", "/v1/avatars/a.b", {}),
    "poll resting, at": ("GET", f"/v1/avatars/a.b?at={NOW + 5}", {}),
    "poll moving, at": ("GET", f"/v1/avatars/bob?at={NOW + 0.5}&outputs=arkit", {}),
    "poll, unknown": ("GET", "/v1/avatars/nobody", {}),
    "poll, bad id": ("GET", "/v1/avatars/bad%20id", {}),
    "poll, bad at": ("GET", "/v1/avatars/bob?at=soon", {}),
    "poll, trailing slash": ("GET", "/v1/avatars/bob/", {}),
    "poll, flow path": ("GET", "/v1/avatars/bob/flow", {}),
}


def answer(client: TestClient, method: str, url: str, options: dict[str, Any]) -> Answer:
    """The answer to a request; options "chunks" sends a body of those chunks without a Content-Length."""
    if "chunks" in options:
        options = {"content": iter(options["chunks"])}
    r = client.request(method, url, **options)
    return r.status_code, list(r.headers.raw), r.content


@pytest.fixture(scope="module", params=["open", "keys and cors"])
def pair(request: pytest.FixtureRequest) -> Iterator[tuple[TestClient, TestClient]]:
    """Two seeded apps alike but for ASYMFACE_FAST_PATHS: (fast, stack)."""
    extra = {"api_keys": f"read:{READ},write:{WRITE}", "cors_origins": "https://app.example"}
    settings = {} if request.param == "open" else extra
    with ExitStack() as stack:
        fast = stack.enter_context(seeded(fixed_clock_app(**settings)))
        slow = stack.enter_context(seeded(fixed_clock_app(**settings, fast_paths="false")))
        assert isinstance(fast.app, Asymface) and fast.app.fast is not None
        assert isinstance(slow.app, Asymface) and slow.app.fast is None
        yield fast, slow


@pytest.mark.parametrize("name", list(REQUESTS))
def test_the_fast_paths_answer_what_the_stack_answers(pair: tuple[TestClient, TestClient], name: str) -> None:
    method, url, options = REQUESTS[name]
    fast, slow = pair
    for attempt in range(2):  # the second time from the caches
        assert answer(fast, method, url, options) == answer(slow, method, url, options), attempt


@pytest.mark.parametrize("key", [None, READ])
def test_a_keyed_poll_answers_what_the_stack_answers(pair: tuple[TestClient, TestClient], key: str | None) -> None:
    fast, slow = pair
    headers = {} if key is None else {"X-API-Key": key}
    for url in ("/v1/avatars/a.b", "/v1/avatars/bob"):
        assert answer(fast, "GET", url, {"headers": headers}) == answer(slow, "GET", url, {"headers": headers})


@pytest.mark.parametrize("url", ["/v1/face?left=sad", "/v1/avatars/a.b", "/v1/avatars/bob?outputs=facs"])
def test_a_plain_request_never_enters_the_middleware(url: str) -> None:
    app = fixed_clock_app()
    with seeded(app) as client:
        assert isinstance(app, Asymface)
        built = app.middleware_stack

        async def refuse(scope: Scope, receive: Receive, send: Send) -> None:
            raise AssertionError(f"went through the middleware: {scope['method']} {scope['path']}")

        app.middleware_stack = refuse
        try:
            assert client.get(url).status_code == 200
            assert client.post("/v1/face", content=POST_BODY).status_code == 200
        finally:
            app.middleware_stack = built
        assert client.get("/v1/avatars/nobody").status_code == 404  # errors go through it


def test_the_memo_is_bounded_and_keeps_only_answers() -> None:
    calls: list[bytes] = []

    def answer(scope: Scope, body: bytes) -> bytes | None:
        calls.append(body)
        return None if body == b"none" else b"out:" + body

    memo = Memo(answer)
    scope: Scope = {"query_string": b"q"}
    for i in range(Memo.ENTRIES + 10):
        assert memo(scope, b"%d" % i) == b"out:%d" % i
    assert len(memo.answers) == Memo.ENTRIES
    assert (b"q", b"0") not in memo.answers and (b"q", b"%d" % (Memo.ENTRIES + 9)) in memo.answers
    assert memo(scope, b"none") is None and memo(scope, b"none") is None
    assert calls.count(b"none") == 2
    big = b"x" * (Memo.KEY_BYTES + 1)
    memo(scope, big)
    assert (b"q", big) not in memo.answers
    before = len(calls)
    assert memo(scope, b"5000") == b"out:5000" and memo(scope, b"5000") == b"out:5000"
    assert len(calls) == before + 1


def test_a_resting_poll_spliced_is_the_poll_computed() -> None:
    """Polls of a resting avatar at several t, answered from Resting, against fresh apps answering each first."""
    times = [None, NOW + 1, NOW + 2.5, NOW + 1e6, 1e9 + 0.123456]
    with seeded(fixed_clock_app()) as warm:
        warm.get("/v1/avatars/a.b")  # computed once, then kept
        for t in times:
            url = "/v1/avatars/a.b" + ("" if t is None else f"?at={t}")
            with seeded(fixed_clock_app()) as cold:
                assert warm.get(url).content == cold.get(url).content, url


def test_a_write_replaces_what_resting_kept() -> None:
    with seeded(fixed_clock_app()) as client:
        first = client.get("/v1/avatars/a.b").json()
        body = {"left": {"keyword": "angry"}, "transition_s": 0}
        assert client.put("/v1/avatars/a.b", json=body).status_code == 200
        second = client.get("/v1/avatars/a.b").json()
        assert second["rev"] > first["rev"] and second["left"] != first["left"]
        assert client.delete("/v1/avatars/a.b").status_code == 204
        assert client.get("/v1/avatars/a.b").status_code == 404


def test_fast_paths_off_is_a_setting() -> None:
    assert isinstance(create_app(Settings()), Asymface)
    app = create_app(Settings(fast_paths=False))
    assert isinstance(app, Asymface) and app.fast is None
