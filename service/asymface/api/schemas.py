"""Wire schemas of HTTP API v1 (pydantic v2). Field names and order are the public contract.

No computation here; ranges are those of `asymface.core.asymmetry` so the docs and the core agree.
The stream protocol's messages live in `asymface.api.messages`; the fields both use are defined here.
"""

from __future__ import annotations

from typing import Annotated, Any, Literal

from pydantic import BaseModel, ConfigDict, Field, model_validator
from pydantic.config import JsonDict

from ..core.asymmetry import (
    BIAS_RANGE,
    BIAS_VALENCE_WEIGHT_RANGE,
    DEFAULT_BIAS_VALENCE_WEIGHT,
    DELTA_RANGE,
    INTER_FACE_RANGE,
    WEIGHT_RANGE,
)
from ..core.flows import MAX_SECONDS
from ..core.lexicon import MAX_KEYWORD_CHARS
from ..core.mapping import FitMethod
from ..core.parts import FPA_COUNT


class WireModel(BaseModel):
    # strict: "0.5" is not a number and true is not 1; no NaN/Infinity; unknown fields are errors.
    model_config = ConfigDict(extra="forbid", strict=True, allow_inf_nan=False, frozen=True)


def _ranged(lo: float, hi: float, description: str) -> object:
    return Field(ge=lo, le=hi, description=description)


Axis = Annotated[float, Field(ge=-1.0, le=1.0)]
Vad = Annotated[list[Axis], Field(min_length=3, max_length=3, description="[valence, arousal, dominance]")]
FpaVector = Annotated[
    list[float], Field(min_length=FPA_COUNT, max_length=FPA_COUNT, description="12 FPA intensities, FPA1..FPA12")
]
Delta = Annotated[float, _ranged(*DELTA_RANGE, "shift of one VAD axis (the paper's V+/-, A+/-, D+/-)")]
Weight = Annotated[float, _ranged(*WEIGHT_RANGE, "VAD weight W+/-: the VAD is scaled by 1 + weight")]


class Edits(WireModel):
    """Face-edit parameters (the paper's Figure 4(a)); all default to 0 (no edit)."""

    dv: Delta = 0.0
    da: Delta = 0.0
    dd: Delta = 0.0
    weight: Weight = 0.0


# "Exactly one of keyword or vad", said in JSON Schema too so that generated clients and fuzzers know it.
_ONE_OF_KEYWORD_OR_VAD: JsonDict = {
    "oneOf": [
        {"required": ["keyword"], "properties": {"keyword": {"type": "string"}, "vad": {"type": "null"}}},
        {"required": ["vad"], "properties": {"vad": {"type": "array"}, "keyword": {"type": "null"}}},
    ]
}


class Emotion(Edits):
    """One face side's emotion: exactly one of `keyword` or `vad`, plus optional edits."""

    model_config = ConfigDict(json_schema_extra=_ONE_OF_KEYWORD_OR_VAD)

    keyword: Annotated[str, Field(min_length=1, max_length=MAX_KEYWORD_CHARS)] | None = None
    vad: Vad | None = None

    @model_validator(mode="after")
    def _exactly_one(self) -> Emotion:
        if (self.keyword is None) == (self.vad is None):
            given = "both" if self.keyword is not None else "neither"
            raise ValueError(f"give exactly one of 'keyword' or 'vad', got {given}")
        return self


class Beta(WireModel):
    """A (3 x 12) linear map: one row of 12 coefficients per VAD axis (Table 1's beta rows)."""

    valence: FpaVector
    arousal: FpaVector
    dominance: FpaVector


class OutputSpec(WireModel):
    """A retargeting output: a target name, plus that target's options (see docs/retargeting.md)."""

    target: Annotated[str, Field(min_length=1, description="fpa, arkit, facs, vrm, head, mpeg4, or a profile's name")]
    case: Literal["camel", "pascal"] | None = Field(None, description="arkit: camelCase (Apple) or PascalCase")
    version: Literal["1", "0"] | None = Field(None, description="vrm: VRM 1.0 presets or VRM 0.x names")
    letters: bool | None = Field(None, description="facs: add FACS A-E intensity letters")


Unit = Annotated[float, Field(ge=0.0, le=1.0)]


class Regions(WireModel):
    """Region weights for layering: each scales its region's outputs (1 = the emotion as is, 0 = off)."""

    brows: Unit = 1.0
    eyes: Unit = 1.0
    mouth: Unit = 1.0
    head: Unit = 1.0


# Target names are not bounded or enumerated here: profiles can add targets, and an unknown one is a 404.
Outputs = Annotated[list[Annotated[str, Field(min_length=1)] | OutputSpec], Field(max_length=8)]


class FaceRequest(WireModel):
    left: Emotion
    right: Emotion | None = Field(None, description="Defaults to `left` (a symmetric face).")
    both: Edits | None = Field(None, description="Edits applied to both sides (Figure 5's green boxes).")
    inter_face: Annotated[float, _ranged(*INTER_FACE_RANGE, "I+/-: 1 = both sides at their mean VAD")] = 0.0
    bias: Annotated[float, _ranged(*BIAS_RANGE, "left-bias b of Eq. 4; > 0 makes the left side more intense")] = 0.0
    bias_valence_weight: Annotated[
        float, _ranged(*BIAS_VALENCE_WEIGHT_RANGE, "c of Eq. 4: extra bias for negative valence")
    ] = DEFAULT_BIAS_VALENCE_WEIGHT
    symmetric_source: Literal["left", "mean", "right"] = Field(
        "left", description="Which side drives the seven symmetric FPAs."
    )
    beta: Beta | None = Field(None, description="A custom map; defaults to the paper's published beta.")
    outputs: Outputs = Field(
        default_factory=list, description="rig targets to add under `outputs`, by name or with options"
    )
    regions: Regions | None = Field(None, description="region weights applied to `outputs`")
    speaking: bool = Field(False, description="lower the mouth region in `outputs` so visemes can be layered")


class FpaFace(WireModel):
    """A face given directly as FPAs (e.g. a stream frame), to be drawn; values outside ranges are clipped."""

    left: FpaVector
    right: FpaVector | None = Field(None, description="Defaults to `left`.")


class SideFace(BaseModel):
    vad: list[float] = Field(description="[v, a, d] after edits, inter-face weight and clamping")
    fpa: list[float] = Field(description="FPA1..FPA12 intensities")


class FaceResponse(BaseModel):
    left: SideFace
    right: SideFace
    outputs: dict[str, Any] | None = Field(None, description="one entry per requested output, keyed by target")


class FacesRequest(WireModel):
    """Many faces in one request: each element is a FaceRequest, answered as POST /v1/face answers it."""

    # The upper bound is a setting (ASYMFACE_MAX_BATCH_FACES, checked by the route), so the schema states its
    # default without validating it here, as KeySeconds does for ASYMFACE_MAX_FLOW_SECONDS.
    faces: Annotated[
        list[FaceRequest],
        Field(
            min_length=1,
            description="1 to ASYMFACE_MAX_BATCH_FACES (10000 unless the server sets another) faces",
            json_schema_extra={"maxItems": 10_000},
        ),
    ]


class FacesResponse(BaseModel):
    faces: list[FaceResponse] = Field(description="one face per requested face, in order")


class KeywordEntry(BaseModel):
    keyword: str
    vad: list[float]
    source: str = Field(
        description='"paper" for the built-in Table 1 words, `format:file` for a loaded lexicon\'s, '
        '"synonym of <word>" for a built-in synonym (its VAD is that Table 1 word\'s)'
    )


class KeywordList(BaseModel):
    keywords: list[KeywordEntry]


class PoleInfo(BaseModel):
    name: str
    action_units: list[str]


class PartPoles(BaseModel):
    positive: PoleInfo
    negative: PoleInfo | None


class PartInfo(BaseModel):
    id: int
    name: str
    range: list[float]
    asymmetric: bool
    poles: PartPoles


class BetaRows(BaseModel):
    valence: list[float]
    arousal: list[float]
    dominance: list[float]


class ModelInfo(BaseModel):
    parts: list[PartInfo]
    beta: BetaRows
    bias_valence_weight: float


class SampleEntry(BaseModel):
    name: str
    vad: list[float]
    fpa: list[float]


class SampleList(BaseModel):
    samples: list[SampleEntry]


class FitSample(WireModel):
    name: Annotated[str, Field(max_length=100)] | None = None
    vad: Vad
    fpa: Annotated[
        list[Annotated[float, Field(ge=-1.0, le=1.0)]],
        Field(min_length=FPA_COUNT, max_length=FPA_COUNT, description="FPA1..FPA12 intensities"),
    ]


MAX_FIT_SAMPLES = 1000  # with 12 + 3 numbers and a name each, well under max_fit_body_bytes


class FitRequest(WireModel):
    samples: Annotated[list[FitSample], Field(min_length=3, max_length=MAX_FIT_SAMPLES)]
    method: FitMethod = "per-axis"


class FitResponse(BaseModel):
    beta: BetaRows
    residual_rms: list[float] = Field(description="per FPA, RMS of sample - prediction of the fitted beta")


class Health(BaseModel):
    status: str
    version: str = Field(description="the service's version")


class ErrorBody(BaseModel):
    """The one error body of the service, for every 4xx (FastAPI's validation errors included)."""

    error: str = Field(description="stable machine-readable code, e.g. invalid_request, unknown_keyword")
    detail: str = Field(description="a message naming the bad field and value")
    suggestions: list[str] | None = Field(None, description="for unknown_keyword: up to 3 close keywords")


# --- Flows, live avatars and the stream protocol ---------------------------------------------------------

EaseName = Literal["linear", "smooth", "cubic", "step"]
SymmetricSourceName = Literal["left", "mean", "right"]
#: The avatar id pattern of stream.crowd.AVATAR_ID_PATTERN (a test keeps the two equal).
AVATAR_ID_PATTERN = r"^[A-Za-z0-9_.-]{1,64}$"
AvatarId = Annotated[str, Field(pattern=AVATAR_ID_PATTERN, description="[A-Za-z0-9_.-]{1,64}")]
Seconds = Annotated[float, Field(ge=0.0, description="seconds")]
TransitionSeconds = Annotated[
    float, Field(ge=0.0, le=3600.0, description="seconds to move from the face shown now to the new one")
]
BiasValenceWeight = Annotated[float, _ranged(*BIAS_VALENCE_WEIGHT_RANGE, "c of Eq. 4: extra bias for negative valence")]
_EASE_DOC = "segment ease: linear, smooth (ease in/out, the default), cubic (Catmull-Rom), step"
# A flow key's time. parse_flow checks it against the server's ASYMFACE_MAX_FLOW_SECONDS (one home for the
# rule, with its message); the schema states that setting's default (core.flows.MAX_SECONDS) as the maximum
# without validating it here, so a server that sets another value keeps accepting what it was told to.
_MAX_KEY_DOC = f"at most ASYMFACE_MAX_FLOW_SECONDS ({MAX_SECONDS:g} unless the server sets another)"
KeySeconds = Annotated[
    float, Field(ge=0.0, description=f"seconds, {_MAX_KEY_DOC}", json_schema_extra={"maximum": MAX_SECONDS})
]


class FlowKeyframe(WireModel):
    """One key of a VAD track: at `t`, the side shows `emotion`; `ease` shapes the segment it starts."""

    t: KeySeconds
    emotion: Emotion
    ease: EaseName | None = Field(None, description=_EASE_DOC)


class FlowClip(WireModel):
    """The paper's animator clip: `emotion` held from `start` for `duration` seconds."""

    emotion: Emotion
    start: KeySeconds
    duration: Annotated[KeySeconds, Field(description=f"seconds; start + duration too is {_MAX_KEY_DOC}")]


class FlowClipTrack(WireModel):
    """Clips in time order, not overlapping; the gaps between them are interpolated with `ease`."""

    clips: Annotated[list[FlowClip], Field(min_length=1)]
    ease: EaseName | None = Field(None, description="ease of the gaps between clips; default smooth")


class FlowScalarKeyframe(WireModel):
    t: KeySeconds
    value: Annotated[float, Field(ge=-1.0, le=1.0)]
    ease: EaseName | None = Field(None, description=_EASE_DOC)


FlowTrack = Annotated[list[FlowKeyframe], Field(min_length=1)] | FlowClipTrack
ScalarTrack = Annotated[list[FlowScalarKeyframe], Field(min_length=1)]


class FlowDocument(WireModel):
    """A pair of VAD flows (section 4.1): keys times non-decreasing, within ASYMFACE_MAX_FLOW_SECONDS."""

    left: FlowTrack
    right: FlowTrack | None = Field(None, description="Defaults to `left`.")
    bias: ScalarTrack | None = Field(None, description="Left bias b over time; default 0.")
    inter_face: ScalarTrack | None = Field(None, description="Inter-face weight I over time; default 0.")
    loop: bool | None = Field(None, description="Play again from 0 after the last key; default false.")


class FlowRenderRequest(WireModel):
    flow: FlowDocument
    fps: Annotated[int, Field(ge=1, le=1000, description="frames per second")] = 60
    start: Seconds | None = Field(None, description="first frame's time; default 0")
    end: Seconds | None = Field(None, description="last frame's time (inclusive); default the flow's duration")
    bias_valence_weight: BiasValenceWeight = DEFAULT_BIAS_VALENCE_WEIGHT
    symmetric_source: SymmetricSourceName = "left"
    outputs: Outputs = Field(
        default_factory=list,
        description="rig targets to add to every frame under `outputs` (JSON only: a binary render refuses them)",
    )
    regions: Regions | None = Field(None, description="region weights applied to `outputs`")
    speaking: bool = Field(False, description="lower the mouth region in `outputs` so visemes can be layered")


class RenderedSide(BaseModel):
    vad: list[list[float]] = Field(description="(T, 3): [v, a, d] per frame")
    fpa: list[list[float]] = Field(description="(T, 12): FPA1..FPA12 per frame")


class FlowRenderResponse(BaseModel):
    fps: int
    start: float
    count: int = Field(description="number of frames T; frame k is at start + k / fps")
    duration: float = Field(description="the flow's duration, seconds")
    t: list[float]
    left: RenderedSide
    right: RenderedSide
    outputs: list[dict[str, Any]] | None = Field(
        None, description="with `outputs` asked for: one {target: value} per frame, in frame order"
    )


class AvatarTarget(WireModel):
    """A live avatar's new emotion; it moves there from the face it shows now over `transition_s`."""

    left: Emotion
    right: Emotion | None = Field(None, description="Defaults to `left`.")
    both: Edits | None = Field(None, description="Edits applied to both sides.")
    inter_face: Annotated[float, _ranged(*INTER_FACE_RANGE, "I+/-: 1 = both sides at their mean VAD")] = 0.0
    bias: Annotated[float, _ranged(*BIAS_RANGE, "left-bias b of Eq. 4")] = 0.0
    bias_valence_weight: BiasValenceWeight = DEFAULT_BIAS_VALENCE_WEIGHT
    symmetric_source: SymmetricSourceName = Field("left", description="cross-faded over transition_s when changed")
    transition_s: TransitionSeconds = 0.5
    ease: EaseName = "smooth"
    regions: Regions | None = Field(
        None, description="the avatar's region weights for its outputs (all four; absent: keep the avatar's)"
    )
    speaking: bool | None = Field(None, description="lower the avatar's mouth region in its outputs; absent: keep")


class AvatarBulkRequest(WireModel):
    """Many live avatars' new emotions in one write: id -> the body of PUT /v1/avatars/{id}."""

    # The upper bound is a setting (ASYMFACE_MAX_BULK_AVATARS, checked by the route); the schema states its default.
    avatars: Annotated[
        dict[AvatarId, AvatarTarget],
        Field(
            description="up to ASYMFACE_MAX_BULK_AVATARS (100000 unless the server sets another) avatars by id",
            # Said in JSON Schema as well: pydantic states the id pattern as patternProperties only.
            json_schema_extra={
                "maxProperties": 100_000,
                "propertyNames": {"pattern": AVATAR_ID_PATTERN},
                "additionalProperties": False,
            },
        ),
    ]


class AvatarWrite(BaseModel):
    rev: int = Field(description="revision of the avatar's write (one for the whole bulk write)")
    until: float | None = Field(description="when it stops moving; null for a looping flow")


class AvatarBulkResponse(BaseModel):
    avatars: dict[str, AvatarWrite] = Field(description="each avatar written, by id (as PUT /v1/avatars/{id})")
    count: int = Field(description="avatars written")


class AvatarFlowRequest(WireModel):
    """Play a flow on a live avatar from now on, faded in from its current face over `transition_s`."""

    flow: FlowDocument
    loop: bool | None = Field(None, description="Overrides the flow's own `loop`.")
    transition_s: TransitionSeconds = 0.5
    ease: EaseName = "smooth"
    bias_valence_weight: BiasValenceWeight = DEFAULT_BIAS_VALENCE_WEIGHT
    symmetric_source: SymmetricSourceName = "left"
    regions: Regions | None = Field(
        None, description="the avatar's region weights for its outputs (all four; absent: keep the avatar's)"
    )
    speaking: bool | None = Field(None, description="lower the avatar's mouth region in its outputs; absent: keep")


class AvatarFace(BaseModel):
    id: str
    t: float = Field(description="wall-clock seconds (Unix time) the face is computed at")
    left: SideFace
    right: SideFace
    moving: bool = Field(description="in a transition or playing a flow at t")
    until: float | None = Field(description="when it stops moving; null for a looping flow")
    rev: int = Field(description="revision of the avatar's last write")
    expires: float = Field(description="when the avatar expires unless written again (Unix time)")
    regions: Regions | None = Field(None, description="with `outputs` asked for: the avatar's stored region weights")
    speaking: bool | None = Field(None, description="with `outputs` asked for: the avatar's stored speaking flag")
    outputs: dict[str, Any] | None = Field(None, description="one entry per requested output, keyed by target")


class AvatarSummary(BaseModel):
    id: str
    moving: bool
    rev: int
    expires: float


class AvatarList(BaseModel):
    avatars: list[AvatarSummary]
    next: str | None = Field(description="pass as `after` for the next page; null on the last page")
    count: int = Field(description="live avatars whose id starts with `prefix` (all of them without one), on all pages")


class HubInfo(BaseModel):
    kind: str = Field(description="memory or redis")
    state: str = Field(description="ready, starting (no state loaded yet) or degraded (Redis lost)")
    avatars: int
    detail: str


class StreamInfo(BaseModel):
    connections: int
    frames: int = Field(description="frames sent since start")
    skipped: int = Field(description="ticks dropped for slow clients since start")
    stalled: int = Field(
        description="sessions closed (1008) since start: their client accepted no frame for ASYMFACE_WS_SEND_TIMEOUT_S"
    )
    no_hello: int = Field(description="sessions closed (1008) since start: no hello within ASYMFACE_WS_HELLO_TIMEOUT_S")


class Readiness(BaseModel):
    status: str = Field(description="ready, starting (503) or degraded (200: streams go on, writes answer 503)")
    hub: HubInfo
    stream: StreamInfo
