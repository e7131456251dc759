"""Retargeting outputs beyond /v1/face: per-avatar layering (PUT, GET ?outputs=), flow renders, and the stream."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import httpx
import numpy as np
import pytest
from fastapi.testclient import TestClient
from pydantic import TypeAdapter

from asymface.api import create_app
from asymface.api.messages import ServerMessage
from asymface.settings import Settings
from asymface.stream.crowd import AvatarState
from asymface.stream.records import decode_record, encode_state

from ..support import RedisServer, Service, wait_for
from .test_stream import next_of

SMIRK = {"left": {"keyword": "neutral"}, "right": {"keyword": "happy"}, "bias": -0.3}
HAPPY_FLOW = {"left": [{"t": 0, "emotion": {"keyword": "neutral"}}, {"t": 1, "emotion": {"keyword": "happy"}}]}


def close(a: Any, b: Any, tol: float = 1.5e-6) -> bool:
    """Same keys in the same order and the same strings; numbers within one step of the 6th decimal."""
    if isinstance(a, dict):
        return isinstance(b, dict) and list(a) == list(b) and all(close(a[k], b[k], tol) for k in a)
    if isinstance(a, list):
        return isinstance(b, list) and len(a) == len(b) and all(close(x, y, tol) for x, y in zip(a, b, strict=True))
    if isinstance(a, float) and isinstance(b, float):
        return abs(a - b) <= tol
    return bool(a == b)


def face_outputs(client: TestClient, body: dict[str, Any], outputs: list[Any], **layering: Any) -> Any:
    return client.post("/v1/face", json={**body, "outputs": outputs, **layering}).json()["outputs"]


# --- avatars ----------------------------------------------------------------------------------------------------


def test_get_avatar_outputs_are_v1_face_outputs_with_the_avatars_stored_layering(client: TestClient) -> None:
    put = client.put("/v1/avatars/a", json={**SMIRK, "transition_s": 0, "regions": {"mouth": 0.5}, "speaking": True})
    assert "outputs" not in put.json() and "regions" not in put.json()
    got = client.get("/v1/avatars/a", params={"outputs": "arkit,facs,head"}).json()
    assert got["regions"] == {"brows": 1.0, "eyes": 1.0, "mouth": 0.5, "head": 1.0} and got["speaking"] is True
    want = face_outputs(client, SMIRK, ["arkit", "facs", "head"], regions={"mouth": 0.5}, speaking=True)
    assert close(got["outputs"], want)
    assert got["outputs"]["arkit"]["mouthSmileRight"] > got["outputs"]["arkit"]["mouthSmileLeft"]
    assert got["outputs"]["facs"]["AU12"]["R"] > got["outputs"]["facs"]["AU12"]["L"]
    plain = client.get("/v1/avatars/a").json()
    assert set(plain) == {"id", "t", "left", "right", "moving", "until", "rev", "expires"}


def test_a_write_without_layering_keeps_the_avatars_and_regions_replace_all_four(client: TestClient) -> None:
    client.put("/v1/avatars/a", json={**SMIRK, "transition_s": 0, "regions": {"mouth": 0, "head": 0.5}})
    client.put("/v1/avatars/a", json={"left": {"keyword": "happy"}, "transition_s": 0, "speaking": True})
    got = client.get("/v1/avatars/a", params={"outputs": "vrm"}).json()
    assert got["regions"]["mouth"] == 0.0 and got["regions"]["head"] == 0.5 and got["speaking"] is True
    assert got["outputs"]["vrm"]["aa"] == 0.0
    client.put("/v1/avatars/a", json={"left": {"keyword": "happy"}, "regions": {"brows": 0.2}, "speaking": False})
    got = client.get("/v1/avatars/a", params={"outputs": "vrm"}).json()
    assert got["regions"] == {"brows": 0.2, "eyes": 1.0, "mouth": 1.0, "head": 1.0} and got["speaking"] is False


def test_a_flow_write_takes_layering_too(client: TestClient) -> None:
    r = client.put("/v1/avatars/a/flow", json={"flow": HAPPY_FLOW, "regions": {"eyes": 0}, "speaking": True})
    assert r.status_code == 200, r.text
    got = client.get("/v1/avatars/a", params={"outputs": "arkit"}).json()
    assert got["regions"]["eyes"] == 0.0 and got["speaking"] is True
    assert got["outputs"]["arkit"]["eyeWideLeft"] == 0.0


@pytest.mark.parametrize(
    ("query", "status", "detail"),
    [
        ("arkt", 404, "outputs[0]: unknown target 'arkt'; known targets: fpa, arkit, facs, head, mpeg4, vrm"),
        ("arkit,arkit", 422, "outputs[1] names a target already listed, got 'arkit'"),
        (",".join(["fpa"] * 9), 422, "outputs may list at most 8 targets, got 9"),
    ],
)
def test_bad_avatar_outputs_name_the_entry(client: TestClient, query: str, status: int, detail: str) -> None:
    client.put("/v1/avatars/a", json=SMIRK)
    r = client.get("/v1/avatars/a", params={"outputs": query})
    assert r.status_code == status and r.json()["detail"] == detail, r.text


@pytest.mark.parametrize(
    "body",
    [
        pytest.param({**SMIRK, "regions": {"lips": 1}}, id="unknown-region"),
        pytest.param({**SMIRK, "regions": {"mouth": 2}}, id="region-range"),
        pytest.param({**SMIRK, "speaking": "yes"}, id="speaking-type"),
    ],
)
def test_bad_avatar_layering_is_422(client: TestClient, body: dict[str, Any]) -> None:
    assert client.put("/v1/avatars/a", json=body).status_code == 422


def test_avatar_layering_reaches_other_instances_through_redis_records() -> None:
    # The record format is what Redis stores: a replica decoding it gets the same layering (no Redis needed).
    with TestClient(create_app(Settings())) as c:
        c.put("/v1/avatars/a", json={**SMIRK, "regions": {"head": 0.25}, "speaking": True})
        state = c.app.state.hub.crowd.get("a")  # type: ignore[attr-defined]
        assert isinstance(state, AvatarState)
        back = decode_record(encode_state(state))
        assert isinstance(back, AvatarState) and back.regions == (1.0, 1.0, 1.0, 0.25) and back.speaking


# --- flow rendering ---------------------------------------------------------------------------------------------


def test_flow_render_gives_one_outputs_entry_per_frame(client: TestClient) -> None:
    body = {"flow": HAPPY_FLOW, "fps": 4, "outputs": ["head", {"target": "vrm", "version": "0"}]}
    doc = client.post("/v1/flows/render", json={**body, "regions": {"head": 0.5}, "speaking": True}).json()
    assert doc["count"] == 5 and len(doc["outputs"]) == 5
    last = doc["outputs"][-1]
    assert list(last) == ["head", "vrm"] and "Joy" in last["vrm"]
    happy = face_outputs(
        client, {"left": {"keyword": "happy"}}, ["head", {"target": "vrm", "version": "0"}],
        regions={"head": 0.5}, speaking=True,
    )  # fmt: skip
    assert close(last, happy)
    assert doc["outputs"][0]["head"]["quaternion"] == [0.0, 0.0, 0.0, 1.0]  # the neutral first key


def test_flow_render_without_outputs_is_unchanged(client: TestClient) -> None:
    doc = client.post("/v1/flows/render", json={"flow": HAPPY_FLOW, "fps": 4}).json()
    assert "outputs" not in doc


def test_binary_flow_render_refuses_outputs_naming_why(client: TestClient) -> None:
    r = client.post(
        "/v1/flows/render",
        json={"flow": HAPPY_FLOW, "outputs": ["arkit"]},
        headers={"Accept": "application/octet-stream"},
    )
    assert r.status_code == 422
    assert r.json() == {
        "error": "invalid_parameter",
        "detail": "outputs are not available with Accept: application/octet-stream, whose frames hold the FPAs "
        "only; ask for application/json, got ['arkit']",
    }
    plain = client.post("/v1/flows/render", json={"flow": HAPPY_FLOW}, headers={"Accept": "application/octet-stream"})
    assert plain.status_code == 200


def test_flow_render_unknown_target_is_404(client: TestClient) -> None:
    r = client.post("/v1/flows/render", json={"flow": HAPPY_FLOW, "outputs": ["facs", "vmr"]})
    assert r.status_code == 404 and r.json()["detail"].startswith("outputs[1]: unknown target 'vmr'")


# --- the stream -------------------------------------------------------------------------------------------------


def test_stream_frames_carry_outputs_that_equal_get_polling_at_the_same_t(client: TestClient) -> None:
    client.put("/v1/avatars/a", json={**SMIRK, "transition_s": 30, "regions": {"brows": 0.5}})
    with client.websocket_connect("/v1/stream") as ws:
        ws.send_json({"type": "hello", "fps": 60, "outputs": ["arkit", {"target": "facs", "letters": True}]})
        ready = next_of(ws, "ready")
        assert ready["outputs"] == ["arkit", "facs"]
        TypeAdapter(ServerMessage).validate_python(ready)
        ws.send_json({"type": "subscribe", "avatars": ["a", "nobody"]})
        for _ in range(3):
            frame = next_of(ws, "frame")
            TypeAdapter(ServerMessage).validate_python(frame)
            polled = client.get("/v1/avatars/a", params={"at": frame["t"], "outputs": "arkit,facs"}).json()
            assert frame["avatars"]["a"]["outputs"]["arkit"] == polled["outputs"]["arkit"]
            au12 = frame["avatars"]["a"]["outputs"]["facs"]["AU12"]
            assert {s: au12[s] for s in "LR"} == polled["outputs"]["facs"]["AU12"] and "letters" in au12
            assert frame["avatars"]["nobody"]["outputs"]["arkit"]["jawOpen"] == 0.0


def test_the_hellos_layering_multiplies_every_avatars_own(client: TestClient) -> None:
    client.put("/v1/avatars/a", json={**SMIRK, "transition_s": 0, "regions": {"mouth": 0.5}})
    with client.websocket_connect("/v1/stream") as ws:
        ws.send_json({"type": "hello", "outputs": ["arkit"], "regions": {"mouth": 0.5, "brows": 0}})
        ws.send_json({"type": "subscribe", "avatars": ["a"]})
        arkit = next_of(ws, "frame")["avatars"]["a"]["outputs"]["arkit"]
    want = face_outputs(client, SMIRK, ["arkit"], regions={"mouth": 0.25, "brows": 0})["arkit"]
    assert close(arkit, want) and arkit["browOuterUpRight"] == 0.0


def test_a_binary_hello_with_outputs_gets_an_error_naming_why_and_the_session_goes_on(client: TestClient) -> None:
    client.put("/v1/avatars/a", json=SMIRK)
    with client.websocket_connect("/v1/stream") as ws:
        ws.send_json({"type": "hello", "encoding": "binary", "outputs": ["arkit"]})
        error = next_of(ws, "error")
        assert error["error"] == "invalid_message"
        assert error["detail"].startswith("hello.outputs needs encoding json: a binary frame carries the 24 FPA floats")
        ws.send_json({"type": "hello", "encoding": "binary"})
        assert next_of(ws, "ready")["outputs"] == []
        ws.send_json({"type": "subscribe", "avatars": ["a"]})
        assert next_of(ws, "binary").index.tolist() == [0]


def test_an_unknown_hello_target_is_an_unknown_target_error(client: TestClient) -> None:
    with client.websocket_connect("/v1/stream") as ws:
        ws.send_json({"type": "hello", "outputs": ["arkit", "blendshapes"]})
        error = next_of(ws, "error")
        assert (
            error["error"] == "unknown_target" and "hello.outputs[1]: unknown target 'blendshapes'" in error["detail"]
        )


def test_stream_outputs_use_the_profiles_directory(tmp_path: Path) -> None:
    soft = json.loads((Path(__file__).resolve().parents[2] / "service/asymface/core/profiles/arkit.json").read_text())
    for entry in soft["map"]:
        entry["gain"] = entry["gain"] / 2
    (tmp_path / "arkit_soft.json").write_text(json.dumps(soft))
    with TestClient(create_app(Settings(profiles_dir=str(tmp_path)))) as c:
        c.put("/v1/avatars/a", json={**SMIRK, "transition_s": 0})
        with c.websocket_connect("/v1/stream") as ws:
            ws.send_json({"type": "hello", "outputs": ["arkit", "arkit_soft"]})
            ws.send_json({"type": "subscribe", "avatars": ["a"]})
            out = next_of(ws, "frame")["avatars"]["a"]["outputs"]
        assert out["arkit_soft"]["mouthSmileRight"] == pytest.approx(out["arkit"]["mouthSmileRight"] / 2, abs=2e-6)
        polled = c.get("/v1/avatars/a", params={"outputs": "arkit_soft"}).json()["outputs"]
        assert polled["arkit_soft"] == out["arkit_soft"]
        rendered = c.post("/v1/flows/render", json={"flow": HAPPY_FLOW, "fps": 1, "outputs": ["arkit_soft"]}).json()
        assert np.isclose(rendered["outputs"][-1]["arkit_soft"]["mouthSmileLeft"], 0.562 / 2, atol=1e-3)


@pytest.mark.e2e
def test_avatar_layering_written_on_one_instance_shows_on_another_through_real_redis(tmp_path: Path) -> None:
    with RedisServer(tmp_path) as redis:
        shared = {"redis_url": redis.url, "redis_prefix": "layering", "hub_reconnect_max_s": "0.2"}
        with (
            Service(tmp_path, cli=False, port=None, **shared) as a,
            Service(tmp_path, cli=False, port=None, **shared) as b,
        ):
            body = {**SMIRK, "transition_s": 0, "regions": {"mouth": 0.5}, "speaking": True}
            assert httpx.put(a.url + "/v1/avatars/r", json=body, timeout=5).status_code == 200

            def layered() -> bool:
                r = httpx.get(b.url + "/v1/avatars/r", params={"outputs": "arkit"}, timeout=5)
                return r.status_code == 200 and r.json()["speaking"] is True

            wait_for(layered, 5.0, "the layering to reach the other instance")
            got = httpx.get(b.url + "/v1/avatars/r", params={"outputs": "arkit"}, timeout=5).json()
            assert got["regions"]["mouth"] == 0.5
            assert got["outputs"]["arkit"]["mouthSmileRight"] == pytest.approx(0.209101, abs=1e-6)
