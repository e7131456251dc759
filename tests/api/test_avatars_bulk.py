"""Tests of PUT /v1/avatars (api/avatars.py): many avatars in one write, through TestClient."""

from __future__ import annotations

from collections.abc import Iterator
from functools import partial
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from fastapi.testclient import TestClient

from asymface.api import create_app
from asymface.api.avatars import compile_targets
from asymface.api.schemas import AvatarTarget
from asymface.settings import Settings
from asymface.stream.pose import parse_target

from ..stream.helpers import assert_same_target, resolve
from ..support import RedisServer, wait_for
from .test_stream import next_of

READ, WRITE = "read-key-0001", "write-key-0001"

#: 20 targets covering every field of AvatarTarget: keywords and VADs, edits, layering, eases, mixes.
TARGETS: list[dict[str, Any]] = [
    {"left": {"keyword": "happy"}},
    {"left": {"vad": [0.2, -0.4, 0.6]}, "right": {"keyword": "sad", "weight": 0.3}, "transition_s": 2.0},
    {"left": {"keyword": "angry", "dv": 0.1}, "both": {"da": -0.2, "weight": 0.1}, "ease": "linear"},
    {"left": {"keyword": "relaxed"}, "right": {"vad": [-0.5, 0.5, 0.0]}, "bias": 0.4, "symmetric_source": "mean"},
    {"left": {"keyword": "sad"}, "inter_face": 0.5, "bias_valence_weight": 0.1, "ease": "step", "transition_s": 1},
    {"left": {"keyword": "happy"}, "regions": {"brows": 0.5, "eyes": 1, "mouth": 0.25, "head": 0}, "speaking": True},
    {"left": {"vad": [1, 1, 1]}, "symmetric_source": "right", "ease": "cubic", "transition_s": 0},
    {"left": {"keyword": "neutral"}, "right": None, "both": None, "regions": None, "speaking": None},
    {"left": {"keyword": "afraid", "dd": -0.3}, "right": {"keyword": "surprised", "da": 0.2}, "transition_s": 0.75},
    {"left": {"vad": [-1, -1, -1]}, "bias": -0.5, "speaking": False},
] * 2


@pytest.fixture
def clock(client: TestClient, monkeypatch: pytest.MonkeyPatch) -> list[float]:
    """The app's clock, frozen: set now[0] to move it (so that writes and reads are at known times)."""
    now = [1_900_000_000.0]
    monkeypatch.setattr(client.app.state.hub, "now", lambda: now[0])  # type: ignore[attr-defined]
    return now


@pytest.fixture
def keyed() -> Iterator[TestClient]:
    with TestClient(create_app(Settings(api_keys=f"read:{READ},write:{WRITE}"))) as c:
        yield c


def test_compiled_targets_are_parse_targets_to_the_bit() -> None:
    models = [AvatarTarget.model_validate(t) for t in TARGETS]
    compiled = compile_targets([f"a{i}" for i in range(len(models))], models, resolve)
    for doc, model, got in zip(TARGETS, models, compiled, strict=True):
        for want in (parse_target(doc, resolve), parse_target(model.model_dump(exclude_none=True), resolve)):
            assert_same_target(got, want)


def bulk(client: TestClient, targets: dict[str, Any], **kw: Any) -> Any:
    return client.put("/v1/avatars", json={"avatars": targets}, **kw)


def count(client: TestClient) -> int:
    return int(client.get("/v1/avatars").json()["count"])


def test_a_bulk_put_reads_back_as_single_puts_of_the_same_targets(client: TestClient, clock: list[float]) -> None:
    # Twice, the second write mid-way through the first's transitions: the origins come from the crowd.
    for round_, shift in enumerate((0, 3)):
        targets = TARGETS[shift:] + TARGETS[:shift]
        singles = [client.put(f"/v1/avatars/s{i}", json=t) for i, t in enumerate(targets)]
        assert [s.status_code for s in singles] == [200] * 20
        r = bulk(client, {f"b{i}": t for i, t in enumerate(targets)})
        assert r.status_code == 200, r.text
        doc = r.json()
        assert doc["count"] == 20 and list(doc["avatars"]) == [f"b{i}" for i in range(20)]
        assert len({w["rev"] for w in doc["avatars"].values()}) == 1  # one write, one revision
        for i, single in enumerate(singles):
            assert single.status_code == 200
            assert doc["avatars"][f"b{i}"]["until"] == single.json()["until"]
        for dt in (0.0, 0.3, 0.5, 1.0, 5.0):
            at: dict[str, float | str] = {"at": clock[0] + dt, "outputs": "arkit"}
            for i in range(20):
                one = client.get(f"/v1/avatars/s{i}", params=at).json()
                many = client.get(f"/v1/avatars/b{i}", params=at).json()
                assert (many["rev"], one["rev"]) == (doc["avatars"][f"b{i}"]["rev"], singles[i].json()["rev"])
                for key in ("t", "moving", "until", "expires", "regions", "speaking"):
                    assert many[key] == one[key], (round_, dt, i, key)
                for side in ("left", "right"):
                    for part in ("vad", "fpa"):
                        np.testing.assert_allclose(many[side][part], one[side][part], rtol=0, atol=1e-12)
                np.testing.assert_allclose(
                    list(many["outputs"]["arkit"].values()), list(one["outputs"]["arkit"].values()), atol=1e-12
                )
        clock[0] += 0.3


@pytest.mark.parametrize(
    ("element", "status", "named"),
    [
        ({"left": {"vad": [2, 0, 0]}}, 422, "avatars.a3.left.vad[0]"),
        ({"left": {"keyword": "happy"}, "ease": "bouncy"}, 422, "avatars.a3.ease"),
        ({"left": {"keyword": "happy"}, "colour": "red"}, 422, "avatars.a3.colour: unknown field"),
        ({"right": {"keyword": "happy"}}, 422, "avatars.a3.left: field required"),
        ({"left": {"keyword": "glee-ish"}}, 404, "avatars.a3.left.keyword: unknown keyword 'glee-ish'"),
        ({"left": {"keyword": "sad"}, "right": {"keyword": "glum-ish"}}, 404, "avatars.a3.right.keyword: unknown"),
    ],
    ids=["range", "ease", "unknown-field", "missing", "unknown-keyword", "unknown-right-keyword"],
)
def test_one_bad_element_refuses_the_whole_write_naming_it(
    client: TestClient, element: dict[str, Any], status: int, named: str
) -> None:
    targets = {f"a{i}": {"left": {"keyword": "happy"}} for i in range(6)}
    targets["a3"] = element
    r = bulk(client, targets)
    assert r.status_code == status, r.text
    assert named in r.json()["detail"], r.json()
    assert r.json()["error"] == ("unknown_keyword" if status == 404 else "invalid_request")
    assert count(client) == 0


@pytest.mark.parametrize(
    ("avatar_id", "named"),
    [("a 17", "avatars['a 17']"), ("x" * 65, "avatars['xxx"), ("self", "avatars.self"), ("", "avatars['']")],
    ids=["space", "long", "self", "empty"],
)
def test_a_bad_id_is_a_422_naming_it_and_nothing_is_written(client: TestClient, avatar_id: str, named: str) -> None:
    r = bulk(client, {"ok": {"left": {"keyword": "happy"}}, avatar_id: {"left": {"keyword": "sad"}}})
    assert r.status_code == 422 and r.json()["detail"].startswith(named), r.json()
    assert count(client) == 0


def test_an_id_with_a_dot_is_named_in_brackets(client: TestClient) -> None:
    r = bulk(client, {"crowd.a1": {"left": {"vad": [0, 0, 1.5]}}})
    assert r.status_code == 422 and r.json()["detail"].startswith("avatars['crowd.a1'].left.vad[2]:"), r.json()
    assert bulk(client, {"crowd.a1": {"left": {"vad": [0, 0, 1]}}}).status_code == 200


@pytest.mark.parametrize(
    ("body", "named"),
    [({}, "avatars: field required"), ({"avatars": []}, "avatars: input should be an object"), ({"a": 1}, "a:")],
    ids=["missing", "list", "unknown"],
)
def test_a_body_of_the_wrong_shape_is_a_422(client: TestClient, body: dict[str, Any], named: str) -> None:
    r = client.put("/v1/avatars", json=body)
    assert r.status_code == 422 and named in r.json()["detail"], r.json()


def test_an_empty_write_writes_nothing(client: TestClient) -> None:
    assert bulk(client, {}).json() == {"avatars": {}, "count": 0}


def test_more_than_max_bulk_avatars_is_a_422() -> None:
    with TestClient(create_app(Settings(max_bulk_avatars=3))) as c:
        r = bulk(c, {f"a{i}": {"left": {"keyword": "happy"}} for i in range(4)})
        assert r.status_code == 422 and "at most 3 avatars" in r.json()["detail"], r.json()
        assert bulk(c, {f"a{i}": {"left": {"keyword": "happy"}} for i in range(3)}).status_code == 200


def test_a_body_over_max_batch_body_bytes_is_a_413() -> None:
    with TestClient(create_app(Settings(max_batch_body_bytes=2048))) as c:
        r = bulk(c, {f"a{i}": {"left": {"keyword": "happy"}} for i in range(100)})
        assert r.status_code == 413 and r.json()["error"] == "body_too_large"
        assert count(c) == 0


def test_a_write_past_max_avatars_is_refused_whole() -> None:
    with TestClient(create_app(Settings(max_avatars=10))) as c:
        for i in range(8):
            assert c.put(f"/v1/avatars/a{i}", json={"left": {"keyword": "happy"}}).status_code == 200
        happy = {"left": {"keyword": "sad"}}
        r = bulk(c, {"a0": happy, "n1": happy, "n2": happy, "n3": happy})
        assert r.status_code == 409 and r.json()["error"] == "too_many_avatars"
        assert count(c) == 8 and c.get("/v1/avatars/a0").json()["rev"] == 1  # a0 was not rewritten either
        assert bulk(c, {"a0": happy, "n1": happy, "n2": happy}).status_code == 200  # exactly to the limit
        assert count(c) == 10


def test_a_bulk_write_needs_a_write_key(keyed: TestClient) -> None:
    targets = {"a": {"left": {"keyword": "happy"}}}
    assert bulk(keyed, targets).status_code == 401
    assert bulk(keyed, targets, headers={"Authorization": f"Bearer {READ}"}).status_code == 403
    assert bulk(keyed, targets, headers={"X-API-Key": WRITE}).status_code == 200
    assert keyed.get("/v1/avatars/a", headers={"X-API-Key": READ}).status_code == 200


def test_a_session_of_50_written_avatars_gets_one_push_for_the_bulk_write(client: TestClient) -> None:
    ids = [f"p{i}" for i in range(60)]
    with client.websocket_connect("/v1/stream") as ws:
        ws.send_json({"type": "hello", "fps": 1, "encoding": "binary"})  # one tick a second
        ws.send_json({"type": "subscribe", "avatars": ids[:50]})
        first = next_of(ws, "binary")
        while first.t != round(first.t):  # a tick (whole seconds): the write then has a second before the next
            first = next_of(ws, "binary")
        r = bulk(client, {i: {"left": {"keyword": "sad"}, "transition_s": 0} for i in ids})
        assert r.status_code == 200
        pushed = next_of(ws, "binary")
        assert pushed.seq == first.seq + 1 and pushed.t != round(pushed.t)  # off the grid (whole seconds): a push
        sad = client.post("/v1/face", json={"left": {"keyword": "sad"}}).json()
        np.testing.assert_allclose(pushed.fpa[:, 0], np.tile(sad["left"]["fpa"], (50, 1)), atol=1e-6)
        after = next_of(ws, "binary")  # the next frame is the next tick: no second push for the same write
        assert after.seq == pushed.seq + 1 and after.t == round(after.t)


def hub_ready(c: TestClient) -> bool:
    return bool(c.get("/readyz").json()["status"] == "ready")


@pytest.mark.e2e
def test_a_bulk_write_on_one_instance_is_read_on_another_over_redis(tmp_path: Path) -> None:
    with RedisServer(tmp_path) as server:
        settings = Settings(redis_url=server.url, redis_prefix="bulk")
        with TestClient(create_app(settings)) as a, TestClient(create_app(settings)) as b:
            for c in (a, b):
                wait_for(partial(hub_ready, c), 10, "the hub to load")
            targets = {f"r{i}": TARGETS[i % len(TARGETS)] for i in range(1500)}
            written = bulk(a, targets).json()
            assert written["count"] == 1500
            wait_for(lambda: b.get("/v1/avatars").json()["count"] == 1500, 10, "the write to reach B")
            for avatar_id in ("r0", "r5", "r1499"):
                at = {"at": written["avatars"][avatar_id]["until"] + 1.0}
                here, there = (c.get(f"/v1/avatars/{avatar_id}", params=at).json() for c in (a, b))
                assert here == there and there["rev"] == written["avatars"][avatar_id]["rev"]
