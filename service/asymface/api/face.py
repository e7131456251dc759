"""Routes POST /v1/face and GET /v1/face: wire -> arrays -> `core.asymmetry.compose` -> JSON bytes.

The hot path of the service: one pydantic-core parse, one vectorized compose, one orjson dump, answered by
`fast.AsgiRoute`. Here too the plain query reading of the polling routes (GET /v1/face, GET /v1/avatars/{id}).
"""

import re
from collections.abc import Collection, Mapping, Sequence
from typing import Annotated, Any, Literal
from urllib.parse import parse_qsl

import numpy as np
import orjson
from fastapi import APIRouter, Depends, Query, Request
from starlette.responses import Response
from starlette.types import Scope

from ..core.asymmetry import (
    BIAS_RANGE,
    BIAS_VALENCE_WEIGHT_RANGE,
    DEFAULT_BIAS_VALENCE_WEIGHT,
    INTER_FACE_RANGE,
    compose,
    parse_vad_text,
)
from ..core.decimals import round_decimals
from ..core.lexicon import Lexicon
from ..core.mapping import check_beta
from ..core.render import render_svg
from ..core.retarget import Profile
from ..stream.outputs import DEFAULT_REGIONS, OutputPlan, layer, parse_outputs, parse_regions
from . import body
from .fast import AsgiRoute
from .openapi import operation_id
from .schemas import Edits, Emotion, ErrorBody, FaceRequest, FaceResponse, FpaFace, OutputSpec, Regions

_JSON = orjson.OPT_SERIALIZE_NUMPY
ERRORS: dict[int | str, dict[str, Any]] = {
    "4XX": {"model": ErrorBody, "description": "invalid input; the body names the field and value"}
}


def _base(emotion: Emotion, lexicon: Lexicon) -> list[float] | tuple[float, float, float]:
    return emotion.vad if emotion.vad is not None else lexicon.lookup(emotion.keyword or "").vad


def _edits(e: Edits) -> tuple[list[float], float] | None:
    if e.dv == 0.0 and e.da == 0.0 and e.dd == 0.0 and e.weight == 0.0:
        return None
    return [e.dv, e.da, e.dd], e.weight


def face_arrays(req: FaceRequest, lexicon: Lexicon, beta: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The request as (vad (2, 3), fpa (2, 12)); unknown keywords raise UnknownKeyword."""
    left = req.left
    right = req.right or left
    base = np.array([_base(left, lexicon), _base(right, lexicon)], dtype=np.float64)
    kwargs: dict[str, Any] = {}
    le, re = _edits(left), _edits(right)
    if le or re:
        le = le or ([0.0, 0.0, 0.0], 0.0)
        re = re or ([0.0, 0.0, 0.0], 0.0)
        kwargs["delta"] = np.array([le[0], re[0]])
        kwargs["weight"] = np.array([le[1], re[1]])
    if req.both is not None and (both := _edits(req.both)):
        kwargs["both_delta"] = np.array(both[0])
        kwargs["both_weight"] = both[1]
    if req.beta is not None:
        beta = check_beta([req.beta.valence, req.beta.arousal, req.beta.dominance])
    return compose(
        base,
        beta,
        inter_face=req.inter_face,
        bias=req.bias,
        bias_valence_weight=req.bias_valence_weight,
        symmetric_source=req.symmetric_source,
        **kwargs,
    )


def output_plan(specs: Sequence[str | OutputSpec], profiles: Mapping[str, Profile]) -> OutputPlan | None:
    """The wire's `outputs` list checked once against the profiles (None when empty): /v1/face and flow renders."""
    if not specs:
        return None
    wanted = parse_outputs([s if isinstance(s, str) else s.model_dump(exclude_none=True) for s in specs])
    return OutputPlan(wanted, profiles)


def layering(regions: Regions | None, speaking: bool) -> np.ndarray:
    """(12,) FPA weights of a request's `regions` and `speaking` (absent regions weigh 1)."""
    weights = parse_regions(regions.model_dump()) if regions is not None else DEFAULT_REGIONS
    return layer(np.array(weights), np.array(speaking))


def outputs(req: FaceRequest, fpa: np.ndarray, profiles: Mapping[str, Profile]) -> dict[str, Any] | None:
    """The requested retargeting outputs of one face (2, 12), keyed by target; None when none were asked for."""
    plan = output_plan(req.outputs, profiles)
    if plan is None:
        return None
    return plan.render(fpa, layering(req.regions, req.speaking))[0]


def face_json(vad: np.ndarray, fpa: np.ndarray, extra: dict[str, Any] | None = None) -> bytes:
    """One face's JSON: vad (2, 3) and fpa (2, 12) float64, rounded as every JSON face is (core.decimals), and
    `extra` as its "outputs" (rounded by stream.outputs already)."""
    both = np.concatenate((vad, fpa), axis=-1)
    left, right = round_decimals(both, out=both).tolist()
    doc: dict[str, Any] = {"left": {"vad": left[:3], "fpa": left[3:]}, "right": {"vad": right[:3], "fpa": right[3:]}}
    if extra is not None:
        doc["outputs"] = extra
    return orjson.dumps(doc, option=_JSON)


def parse_side(text: str, field: str) -> Emotion:
    """A query value: 'v,a,d' when it is comma-separated numbers, else a keyword (unknown ones are a 404)."""
    values = parse_vad_text(text, field)
    return Emotion(keyword=text) if values is None else Emotion(vad=values.tolist())


def query_request(
    left: str,
    right: str | None,
    bias: float,
    inter_face: float,
    bias_valence_weight: float,
    symmetric_source: Literal["left", "mean", "right"],
    outputs: str | None,
    speaking: bool,
) -> FaceRequest:
    """The FaceRequest of GET /v1/face's validated parameters: `face_query` and `answer_get_face` both call it."""
    targets: list[str | OutputSpec] = [t.strip() for t in (outputs or "").split(",") if t.strip()]
    return FaceRequest(
        left=parse_side(left, "left"),
        right=parse_side(right, "right") if right is not None else None,
        bias=bias,
        inter_face=inter_face,
        bias_valence_weight=bias_valence_weight,
        symmetric_source=symmetric_source,
        outputs=targets,
        speaking=speaking,
    )


async def face_query(
    left: Annotated[str, Query(min_length=1, max_length=200, description="keyword or 'v,a,d'")],
    right: Annotated[str | None, Query(min_length=1, max_length=200, description="defaults to left")] = None,
    bias: Annotated[float, Query(ge=BIAS_RANGE[0], le=BIAS_RANGE[1], allow_inf_nan=False)] = 0.0,
    inter_face: Annotated[float, Query(ge=INTER_FACE_RANGE[0], le=INTER_FACE_RANGE[1], allow_inf_nan=False)] = 0.0,
    bias_valence_weight: Annotated[
        float, Query(ge=BIAS_VALENCE_WEIGHT_RANGE[0], le=BIAS_VALENCE_WEIGHT_RANGE[1], allow_inf_nan=False)
    ] = DEFAULT_BIAS_VALENCE_WEIGHT,
    symmetric_source: Literal["left", "mean", "right"] = "left",
    outputs: Annotated[
        str | None, Query(max_length=200, description="comma-separated targets, e.g. arkit,facs")
    ] = None,
    speaking: Annotated[bool, Query(description="lower the mouth region of the outputs")] = False,
) -> FaceRequest:
    """The query form of a FaceRequest (no edits or output options: use POST for those)."""
    return query_request(left, right, bias, inter_face, bias_valence_weight, symmetric_source, outputs, speaking)


# --- Plain query reading for the polling routes ---------------------------------------------------------
# A polling route's ASGI callable reads only what is plainly valid (each known name once, numbers written
# plainly and in range, strings within their lengths) and passes anything else to FastAPI's own handling of
# the documenting endpoint, which then words the error (or, for a value it reads more leniently: "1e-1",
# "yes", "+0.2", takes it): so the errors, their order and their wording are FastAPI's by construction.

#: Numbers as a client writes them (pydantic reads these as float() does; anything else goes to FastAPI).
_PLAIN_NUMBER = re.compile(r"-?(?:0|[1-9][0-9]{0,15})(?:\.[0-9]{1,17})?")
_PLAIN_BOOL = {"true": True, "false": False, "1": True, "0": False}
_SOURCES: dict[str, Literal["left", "mean", "right"]] = {"left": "left", "mean": "mean", "right": "right"}
_FACE_QUERY = frozenset(
    ("left", "right", "bias", "inter_face", "bias_valence_weight", "symmetric_source", "outputs", "speaking")
)


def plain_query(raw: bytes, names: Collection[str]) -> dict[str, str] | None:
    """The query string's `names` as Starlette reads them (latin-1, parse_qsl, blanks kept; other names are
    ignored, as FastAPI ignores them), or None when one of `names` is given twice (FastAPI decides then)."""
    if not raw:
        return {}
    text = raw.decode("latin-1")
    if "%" in text or "+" in text:
        split = parse_qsl(text, keep_blank_values=True)
    else:  # what parse_qsl does without escapes to undo, at a third of its cost: "a" is ("a", ""), "" is skipped
        split = [(name, value) for name, _, value in (item.partition("=") for item in text.split("&") if item)]
    pairs = [pair for pair in split if pair[0] in names]
    found = dict(pairs)
    return found if len(found) == len(pairs) else None


def plain_float(text: str | None, default: float, low: float = -np.inf, high: float = np.inf) -> float | None:
    """`text` as a float within [low, high] (`default` when absent), or None: not plainly valid."""
    if text is None:
        return default
    if _PLAIN_NUMBER.fullmatch(text) is None:
        return None
    value = float(text)
    return value if low <= value <= high else None


def plain_text(text: str | None, low: int, high: int) -> bool:
    """Whether an optional string parameter is plainly valid: absent, or of `low` to `high` characters."""
    return text is None or low <= len(text) <= high


def _plain_face_query(raw: bytes) -> FaceRequest | None:
    """GET /v1/face's query as `face_query` reads it, or None when it is not plainly valid (see above)."""
    q = plain_query(raw, _FACE_QUERY)
    if q is None:
        return None
    left, right, outputs = q.get("left"), q.get("right"), q.get("outputs")
    if left is None or not (plain_text(left, 1, 200) and plain_text(right, 1, 200) and plain_text(outputs, 0, 200)):
        return None
    bias = plain_float(q.get("bias"), 0.0, *BIAS_RANGE)
    inter_face = plain_float(q.get("inter_face"), 0.0, *INTER_FACE_RANGE)
    weight = plain_float(q.get("bias_valence_weight"), DEFAULT_BIAS_VALENCE_WEIGHT, *BIAS_VALENCE_WEIGHT_RANGE)
    source = _SOURCES.get(q.get("symmetric_source", "left"))
    speaking = _PLAIN_BOOL.get(q.get("speaking", "false"))
    if bias is None or inter_face is None or weight is None or source is None or speaking is None:
        return None
    return query_request(left, right, bias, inter_face, weight, source, outputs, speaking)


def svg_options(
    mirror: Annotated[bool, Query(description="draw the character's left on the viewer's left")] = False,
    size: Annotated[int, Query(ge=16, le=4096, description="width in pixels (height is 1.2x)")] = 256,
) -> dict[str, Any]:
    return {"mirror": mirror, "size": size}


SVG: dict[int | str, dict[str, Any]] = {
    200: {"content": {"image/svg+xml": {"schema": {"type": "string"}}}, "description": "an SVG face"}
}


def _svg(req: FaceRequest, lexicon: Lexicon, beta: np.ndarray, options: dict[str, Any]) -> Response:
    _, fpa = face_arrays(req, lexicon, beta)
    return Response(render_svg(fpa[0], fpa[1], **options), media_type="image/svg+xml")


def router(lexicon: Lexicon, beta: np.ndarray, max_body_bytes: int, profiles: Mapping[str, Profile]) -> APIRouter:
    api = APIRouter(generate_unique_id_function=operation_id, tags=["face"])

    def face_bytes(req: FaceRequest) -> bytes:
        """The answer of POST and GET /v1/face to `req`."""
        vad, fpa = face_arrays(req, lexicon, beta)
        return face_json(vad, fpa, outputs(req, fpa, profiles))

    async def post_face(request: Request) -> Response:
        """A face from one emotion per side, with the paper's face-edit parameters and left bias."""
        raise AssertionError("documents POST /v1/face; answer_post_face answers it")  # pragma: no cover

    def answer_post_face(scope: Scope, body: bytes) -> bytes:
        # FastAPI's per-request endpoint handling (dependency solving, response wrapping) cost more than the
        # face itself. A validation or keyword error raises, for the app's handlers to word.
        return face_bytes(FaceRequest.model_validate_json(body))

    api.routes.append(
        AsgiRoute(
            "/v1/face",
            post_face,
            answer=answer_post_face,
            body_limit=max_body_bytes,
            pure=True,
            length_first=False,  # the order POST /v1/face has always sent
            methods=["POST"],
            tags=["face"],
            response_model=FaceResponse,
            responses=ERRORS,
            openapi_extra=body.json_body(FaceRequest),
            generate_unique_id_function=operation_id,
        )
    )

    async def get_face(req: Annotated[FaceRequest, Depends(face_query)]) -> Response:
        """The same face as POST, from query parameters, for polling and curl."""
        # Served by FastAPI only for what answer_get_face passes on (invalid or unusually written queries).
        return Response(face_bytes(req), media_type="application/json")

    def answer_get_face(scope: Scope, body: bytes) -> bytes | None:
        # FastAPI's dependency solving of eight query parameters cost more than the face. The same bytes as
        # get_face (tests/api/test_face_fast.py).
        req = _plain_face_query(scope["query_string"])
        return None if req is None else face_bytes(req)

    api.routes.append(
        AsgiRoute(
            "/v1/face",
            get_face,
            answer=answer_get_face,
            pure=True,
            methods=["GET"],
            tags=["face"],
            response_model=FaceResponse,
            responses=ERRORS,
            generate_unique_id_function=operation_id,
        )
    )

    @api.post(
        "/v1/face.svg", response_class=Response, responses={**SVG, **ERRORS}, openapi_extra=body.json_body(FaceRequest)
    )
    async def post_face_svg(request: Request, options: Annotated[dict[str, Any], Depends(svg_options)]) -> Response:
        """The face of POST /v1/face drawn as SVG (the character's left on the viewer's right)."""
        req = await body.parse(request, FaceRequest, max_body_bytes)
        return _svg(req, lexicon, beta, options)

    @api.post(
        "/v1/fpa.svg", response_class=Response, responses={**SVG, **ERRORS}, openapi_extra=body.json_body(FpaFace)
    )
    async def post_fpa_svg(request: Request, options: Annotated[dict[str, Any], Depends(svg_options)]) -> Response:
        """Draw a face given as FPAs (a frame of a stream or a flow render) as SVG."""
        req = await body.parse(request, FpaFace, max_body_bytes)
        right = req.right if req.right is not None else req.left
        return Response(render_svg(req.left, right, **options), media_type="image/svg+xml")

    @api.get("/v1/face.svg", response_class=Response, responses={**SVG, **ERRORS})
    async def get_face_svg(
        req: Annotated[FaceRequest, Depends(face_query)], options: Annotated[dict[str, Any], Depends(svg_options)]
    ) -> Response:
        """The face of GET /v1/face drawn as SVG."""
        return _svg(req, lexicon, beta, options)

    return api
