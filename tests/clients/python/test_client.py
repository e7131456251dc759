"""Every endpoint through both Python clients against the app in-process; answers equal the raw wire's."""

import inspect
from typing import Any

import numpy as np
import pytest
from fastapi.testclient import TestClient

from asymface_client import (
    AsyncAvatar,
    AsyncAvatars,
    AsyncClient,
    AsyncStream,
    Avatar,
    Avatars,
    Beta,
    Client,
    Edits,
    Face,
    InvalidRequest,
    Output,
    Regions,
    Sample,
    Side,
    Stream,
    UnknownKeyword,
    UnknownTarget,
)

HAPPY = (0.8, 0.37, 0.41)


def _as_wire(face: Face) -> dict[str, Any]:
    doc: dict[str, Any] = {
        side: {"vad": list(s.vad), "fpa": list(s.fpa)} for side, s in (("left", face.left), ("right", face.right))
    }
    if face.outputs is not None:
        doc["outputs"] = face.outputs
    return doc


def test_smirk_lifts_the_right_lip_corner(api: Client) -> None:
    face = api.face("neutral", "happy", bias=-0.3)
    assert isinstance(face, Face) and isinstance(face.left, Side)
    assert face.right.vad == HAPPY
    assert face.right.fpa[6] == pytest.approx(0.697004)  # the README's curl answer
    assert face.left.fpa[6] == 0.0
    assert len(face.left.fpa) == len(face.right.fpa) == 12
    assert face.outputs is None


def test_every_keyword_argument_reaches_the_wire(api: Client, wire: TestClient) -> None:
    beta = Beta(valence=(0.5,) * 12, arousal=(0.1,) * 12, dominance=(0.0,) * 12)
    face = api.face(
        "sad",
        [0.8, 0.37, 0.41],
        left_edits=Edits(dv=0.1, weight=0.2),
        right_edits=Edits(da=-0.3, dd=0.2),
        both_edits=Edits(dv=-0.05, weight=0.1),
        inter_face=0.2,
        bias=0.3,
        bias_valence_weight=0.5,
        symmetric_source="mean",
        beta=beta,
        outputs=["fpa", Output("arkit", case="pascal"), Output("facs", letters=True), Output("vrm", version="0")],
        regions=Regions(brows=0.5, mouth=0.8),
        speaking=True,
    )
    expected = wire.post(
        "/v1/face",
        json={
            "left": {"keyword": "sad", "dv": 0.1, "weight": 0.2},
            "right": {"vad": list(HAPPY), "da": -0.3, "dd": 0.2},
            "both": {"dv": -0.05, "weight": 0.1},
            "inter_face": 0.2,
            "bias": 0.3,
            "bias_valence_weight": 0.5,
            "symmetric_source": "mean",
            "beta": {"valence": [0.5] * 12, "arousal": [0.1] * 12, "dominance": [0.0] * 12},
            "outputs": [
                "fpa",
                {"target": "arkit", "case": "pascal"},
                {"target": "facs", "letters": True},
                {"target": "vrm", "version": "0"},
            ],
            "regions": {"brows": 0.5, "mouth": 0.8},
            "speaking": True,
        },
    )
    assert expected.status_code == 200, expected.text
    assert _as_wire(face) == expected.json()
    assert "JawOpen" in face.outputs["arkit"] and "letters" in face.outputs["facs"]["AU1"]  # type: ignore[index]


def test_face_query_equals_face(api: Client) -> None:
    kwargs: dict[str, Any] = {"inter_face": 0.1, "bias": 0.2, "bias_valence_weight": 0.4, "symmetric_source": "right"}
    posted = api.face("sad", HAPPY, outputs=["arkit"], speaking=True, **kwargs)
    got = api.face_query("sad", HAPPY, outputs=["arkit"], speaking=True, **kwargs)
    assert got == posted
    assert got.outputs is not None and set(got.outputs) == {"arkit"}


def test_a_numpy_vad_is_a_side(api: Client) -> None:
    assert api.face(np.array(HAPPY)) == api.face("happy")
    assert api.face_query(np.array(HAPPY)) == api.face("happy")


def test_absent_right_copies_left_with_its_edits(api: Client) -> None:
    face = api.face("sad", left_edits=Edits(weight=0.1))
    assert face.left == face.right
    assert face.left.vad == pytest.approx((-0.85 * 1.1, -0.22 * 1.1, -0.39 * 1.1))


def test_right_edits_alone_edit_a_copy_of_left(api: Client) -> None:
    face = api.face("sad", left_edits=Edits(weight=0.5), right_edits=Edits(dv=0.5))
    assert face == api.face("sad", "sad", left_edits=Edits(weight=0.5), right_edits=Edits(dv=0.5))
    assert face.right.vad[0] == pytest.approx(-0.35)


def test_both_edits_equal_the_same_edits_per_side(api: Client) -> None:
    shift = Edits(dv=0.2, da=-0.1)
    assert api.face("sad", "happy", both_edits=shift) == api.face("sad", "happy", left_edits=shift, right_edits=shift)


def test_a_custom_beta_replaces_the_published_one(api: Client) -> None:
    beta = Beta(valence=(1.0,) + (0.0,) * 11, arousal=(0.0,) * 12, dominance=(0.0,) * 12)
    assert api.face([0.5, 0.9, 0.9], beta=beta).left.fpa == (0.5,) + (0.0,) * 11


def test_face_svg_is_an_svg_document_of_the_requested_size(api: Client) -> None:
    svg = api.face_svg("neutral", "happy", bias=-0.3, size=64)
    assert svg.startswith("<svg") and svg.rstrip().endswith("</svg>")
    assert 'width="64"' in svg
    assert api.face_svg("neutral", "happy", bias=-0.3, size=64, mirror=True) != svg
    assert api.face_svg_query("neutral", "happy", bias=-0.3, size=64) == svg


def test_face_svg_follows_the_edits(api: Client) -> None:
    assert api.face_svg("sad", left_edits=Edits(weight=1.0)) != api.face_svg("sad")


def test_keywords_by_prefix_and_limit(api: Client) -> None:
    words = api.keywords("s")
    assert [k.keyword for k in words] == ["sad", "shy", "surprised"]
    assert words[0].vad == (-0.85, -0.22, -0.39) and words[0].source == "paper"
    assert [k.keyword for k in api.keywords(limit=2)] == ["afraid", "angry"]


def test_keyword(api: Client) -> None:
    happy = api.keyword("happy")
    assert (happy.keyword, happy.vad, happy.source) == ("happy", HAPPY, "paper")


def test_unknown_keyword_carries_the_suggestions(api: Client) -> None:
    with pytest.raises(UnknownKeyword) as caught:
        api.keyword("hapy")
    error = caught.value
    assert (error.status, error.code, error.suggestions) == (404, "unknown_keyword", ("happy",))
    assert str(error) == error.detail == "unknown keyword 'hapy' (did you mean 'happy'?)"


def test_unknown_keyword_in_a_face(api: Client) -> None:
    with pytest.raises(UnknownKeyword, match="glee"):
        api.face("neutral", "glee")
    with pytest.raises(UnknownKeyword, match="glee"):
        api.face_query("glee")


def test_a_keyword_with_a_space_is_sent_as_one_path_segment(api: Client) -> None:
    with pytest.raises(UnknownKeyword, match="'no such'"):
        api.keyword("no such")


def test_out_of_range_values_are_invalid_requests_naming_the_field(api: Client) -> None:
    with pytest.raises(InvalidRequest, match=r"^bias: .*got 1\.5$") as caught:
        api.face("sad", bias=1.5)
    assert (caught.value.status, caught.value.code) == (422, "invalid_request")
    with pytest.raises(InvalidRequest, match=r"left\.vad\[0\]: input should be a finite number"):
        api.face([float("nan"), 0.0, 0.0])
    with pytest.raises(InvalidRequest, match=r"left\.weight"):
        api.face("sad", left_edits=Edits(weight=-1.5))
    with pytest.raises(InvalidRequest, match="limit"):
        api.keywords(limit=0)


def test_unknown_output_target(api: Client) -> None:
    with pytest.raises(UnknownTarget, match="'nope'") as caught:
        api.face("sad", outputs=["nope"])
    assert caught.value.status == 404 and caught.value.code == "unknown_target"


def test_model_lists_the_twelve_parts_and_beta(api: Client) -> None:
    model = api.model()
    assert [p.id for p in model.parts] == list(range(1, 13))
    assert [p.id for p in model.parts if p.asymmetric] == [1, 2, 3, 7, 8]
    assert model.parts[4].range == (0.0, 1.0) and model.parts[4].poles.negative is None
    assert model.parts[6].poles.positive.action_units == ("AU12",)
    assert len(model.beta.valence) == len(model.beta.arousal) == len(model.beta.dominance) == 12
    assert model.bias_valence_weight == 0.25


def test_fitting_table_1_per_axis_gives_back_the_published_beta(api: Client) -> None:
    samples = api.samples()
    assert len(samples) == 18 and isinstance(samples[0], Sample) and len(samples[0].fpa) == 12
    fitted = api.fit(samples)
    published = api.model().beta
    for axis in ("valence", "arousal", "dominance"):
        np.testing.assert_allclose(getattr(fitted.beta, axis), getattr(published, axis), atol=0.022)
    assert len(fitted.residual_rms) == 12
    joint = api.fit(samples, "joint")
    assert np.abs(np.array(joint.beta.valence) - published.valence).max() > 0.1


def test_fit_needs_three_samples(api: Client) -> None:
    with pytest.raises(InvalidRequest, match="samples"):
        api.fit(api.samples()[:2])


def test_health_and_ready(api: Client) -> None:
    assert api.health().status == "ok"
    assert api.ready().status == "ready"


def _public_methods(cls: type) -> dict[str, inspect.Signature]:
    return {
        name: inspect.signature(member)
        for name, member in vars(cls).items()
        if callable(member) and not name.startswith("_") and name not in ("close", "aclose")
    }


#: Methods that return a handle (an avatar, a stream) rather than an answer: plain methods on both.
FACTORIES = {"avatar", "stream"}


def test_both_clients_have_the_same_methods_and_signatures() -> None:
    sync, async_ = _public_methods(Client), _public_methods(AsyncClient)
    assert sync.keys() == async_.keys()
    assert {
        "face",
        "face_query",
        "face_svg",
        "face_svg_query",
        "keywords",
        "keyword",
        "model",
        "samples",
        "fit",
        "avatar",
        "render_flow",
        "stream",
    } <= set(sync)
    for name, signature in sync.items():
        if name in FACTORIES:
            assert signature.parameters == async_[name].parameters, name
            assert not inspect.iscoroutinefunction(getattr(AsyncClient, name)), name
            continue
        assert signature == async_[name], name
        assert inspect.iscoroutinefunction(getattr(AsyncClient, name)), name
    assert (
        inspect.signature(Client.__init__).parameters.keys()
        == inspect.signature(AsyncClient.__init__).parameters.keys()
    )


@pytest.mark.parametrize(
    ("blocking", "awaited"),
    [(Avatar, AsyncAvatar), (Avatars, AsyncAvatars), (Stream, AsyncStream)],
    ids=["avatar", "avatars", "stream"],
)
def test_the_handles_of_both_clients_have_the_same_methods(blocking: type, awaited: type) -> None:
    sync, async_ = _public_methods(blocking), _public_methods(awaited)
    if blocking is Avatars:  # called for a page, as client.avatars(...) always was
        sync["__call__"], async_["__call__"] = (
            inspect.signature(Avatars.__call__),
            inspect.signature(AsyncAvatars.__call__),
        )
    assert sync.keys() == async_.keys() and sync
    for name, signature in sync.items():
        assert signature == async_[name], name
        assert inspect.iscoroutinefunction(getattr(awaited, name)), name
    if blocking is Stream:
        assert callable(Stream.close) and inspect.iscoroutinefunction(AsyncStream.aclose)


@pytest.mark.anyio
async def test_async_client_as_an_async_context_manager(app: Any) -> None:
    import httpx

    async with AsyncClient(transport=httpx.ASGITransport(app=app)) as client:
        assert (await client.face("neutral", "happy", bias=-0.3)).right.vad == HAPPY
    with pytest.raises(RuntimeError):  # closed: httpx refuses to send
        await client.health()
