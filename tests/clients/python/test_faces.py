"""Client.faces and AsyncClient.faces: POST /v1/faces, each element the Face that face(**element) gives."""

from typing import Any

import pytest
from fastapi.testclient import TestClient

from asymface_client import Beta, Client, Edits, Face, InvalidRequest, Output, Regions, UnknownKeyword

ELEMENTS: list[dict[str, Any]] = [
    {"left": "sad"},
    {"left": "neutral", "right": "happy", "bias": -0.3},
    {"left": (0.1, -0.2, 0.3), "right": [-0.5, 0.5, 0.1], "left_edits": Edits(dv=0.2, weight=0.5)},
    {"left": "sad", "right_edits": Edits(dv=0.5), "both_edits": Edits(dd=0.3), "inter_face": 0.4},
    {"left": "angry", "symmetric_source": "mean", "bias": 0.6, "bias_valence_weight": 1.0},
    {"left": "happy", "beta": Beta(valence=(1.0,) + (0.0,) * 11, arousal=(0.0,) * 12, dominance=(0.0,) * 12)},
    {"left": "happy", "outputs": ["arkit", Output("facs", letters=True)], "regions": Regions(mouth=0.5)},
    {"left": "sad", "right": "happy", "outputs": ["vrm"], "speaking": True},
]


def test_each_face_is_the_face_of_its_arguments(api: Client) -> None:
    faces = api.faces(ELEMENTS)
    assert len(faces) == len(ELEMENTS) and all(isinstance(f, Face) for f in faces)
    assert faces == [api.face(**element) for element in ELEMENTS]
    assert faces[6].outputs is not None and set(faces[6].outputs) == {"arkit", "facs"}


def test_the_client_sends_the_body_face_would(api: Client, wire: TestClient) -> None:
    raw = wire.post("/v1/faces", json={"faces": [{"left": {"keyword": "sad"}}, {"left": {"vad": [0.8, 0.37, 0.41]}}]})
    assert raw.status_code == 200
    faces = api.faces([{"left": "sad"}, {"left": [0.8, 0.37, 0.41]}])
    assert [f.left.fpa for f in faces] == [tuple(f["left"]["fpa"]) for f in raw.json()["faces"]]


def test_a_wire_face_request_is_sent_as_is(api: Client) -> None:
    wire_face = {"left": {"keyword": "sad", "weight": 0.2}, "right": {"vad": [0.8, 0.37, 0.41]}, "bias": 0.1}
    got = api.faces([wire_face, {"left": "sad"}])
    assert got == [api.face("sad", (0.8, 0.37, 0.41), left_edits=Edits(weight=0.2), bias=0.1), api.face("sad")]


def test_a_bad_element_raises_naming_it(api: Client) -> None:
    with pytest.raises(InvalidRequest, match=r"faces\[1\]\.left\.vad\[0\]"):
        api.faces([{"left": "sad"}, {"left": [1.5, 0.0, 0.0]}])
    with pytest.raises(UnknownKeyword, match=r"faces\[2\]\.left\.keyword: unknown keyword 'hapy'") as caught:
        api.faces([{"left": "sad"}, {"left": "happy"}, {"left": "hapy"}])
    assert caught.value.suggestions == ("happy",)


def test_an_element_with_arguments_face_does_not_take_is_a_type_error(api: Client) -> None:
    with pytest.raises(TypeError, match=r"faces\[1\] has unknown arguments colour"):
        api.faces([{"left": "sad"}, {"left": "sad", "colour": "red"}])
    with pytest.raises(TypeError, match=r"faces\[0\] has no 'left'"):
        api.faces([{"right": "sad"}])
    with pytest.raises(TypeError, match=r"faces\[0\] must be a mapping"):
        api.faces(["sad"])  # type: ignore[list-item]
