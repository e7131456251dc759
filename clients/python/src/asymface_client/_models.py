"""The client's typed values: what a call sends (Edits, Regions, Output, Beta, Sample) and what it returns.

Frozen dataclasses whose fields are named and ordered as the wire's JSON; no I/O, no parsing here.
A VAD is (valence, arousal, dominance), each in [-1, 1]; an FPA vector is 12 floats, FPA1..FPA12.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, Literal

if TYPE_CHECKING:  # numpy is optional: frames are tuples without it
    from numpy.typing import NDArray

Vad = tuple[float, float, float]
SymmetricSource = Literal["left", "mean", "right"]
FitMethod = Literal["per-axis", "joint"]
Ease = Literal["linear", "smooth", "cubic", "step"]
Encoding = Literal["binary", "json"]


@dataclass(frozen=True, slots=True)
class Edits:
    """The paper's face edits of one side (or both): VAD shifts in [-2, 2], a weight in [-1, 3].

    The side's VAD becomes `(base + shift) * (1 + weight)`; all zero is no edit.
    """

    dv: float = 0.0
    da: float = 0.0
    dd: float = 0.0
    weight: float = 0.0


@dataclass(frozen=True, slots=True)
class Regions:
    """Region weights in [0, 1] that scale the retargeting `outputs` (1 = the emotion as is, 0 = off)."""

    brows: float = 1.0
    eyes: float = 1.0
    mouth: float = 1.0
    head: float = 1.0


@dataclass(frozen=True, slots=True)
class Output:
    """A retargeting target with options; a bare target name (`"arkit"`) needs no Output."""

    target: str
    case: Literal["camel", "pascal"] | None = None  # arkit: Apple's camelCase or Unreal's PascalCase
    version: Literal["1", "0"] | None = None  # vrm: VRM 1.0 presets or VRM 0.x names
    letters: bool | None = None  # facs: add FACS A-E intensity letters


@dataclass(frozen=True, slots=True)
class Beta:
    """A (3 x 12) linear map VAD -> FPA: one row of 12 coefficients per VAD axis (Table 1's beta)."""

    valence: tuple[float, ...]
    arousal: tuple[float, ...]
    dominance: tuple[float, ...]


@dataclass(frozen=True, slots=True)
class Side:
    """One side of a face: its VAD after edits, inter-face weight and clamping, and its 12 FPAs."""

    vad: Vad
    fpa: tuple[float, ...]


@dataclass(frozen=True, slots=True)
class Face:
    """A face; `left` is the character's own left (FACS, ARKit). `outputs` holds the requested targets' JSON."""

    left: Side
    right: Side
    outputs: dict[str, Any] | None = None


@dataclass(frozen=True, slots=True)
class Keyword:
    """A lexicon entry; `source` is "paper" for Table 1's words, else the lexicon's `format:file`."""

    keyword: str
    vad: Vad
    source: str


@dataclass(frozen=True, slots=True)
class Pole:
    name: str
    action_units: tuple[str, ...]


@dataclass(frozen=True, slots=True)
class Poles:
    positive: Pole
    negative: Pole | None  # None for the [0, 1] FPAs 5, 6, 11 and 12


@dataclass(frozen=True, slots=True)
class Part:
    """One of the 12 Facial Part Actions: its range, whether its sides may differ, and its poles."""

    id: int
    name: str
    range: tuple[float, float]
    asymmetric: bool
    poles: Poles


@dataclass(frozen=True, slots=True)
class Model:
    """The model the service uses: the 12 FPAs, its beta and Eq. 4's default c."""

    parts: tuple[Part, ...]
    beta: Beta
    bias_valence_weight: float


@dataclass(frozen=True, slots=True)
class Sample:
    """An emotion with its FPA intensities: a row of Table 1, or one of your own samples for `fit`."""

    name: str
    vad: Vad
    fpa: tuple[float, ...]


@dataclass(frozen=True, slots=True)
class FitResult:
    """A fitted, normalized beta and, per FPA, the RMS of sample minus prediction."""

    beta: Beta
    residual_rms: tuple[float, ...]


@dataclass(frozen=True, slots=True)
class Health:
    """The answer of /healthz ("ok") or /readyz ("ready", "degraded" or "starting")."""

    status: str


@dataclass(frozen=True, slots=True)
class AvatarFace:
    """A live avatar's face at `t` (Unix seconds) and where its motion stands.

    `moving` is true during a transition or a flow; `until` is when it rests (None: a looping flow);
    `rev` is the revision of its last write; it expires at `expires` unless written again.
    """

    id: str
    t: float
    left: Side
    right: Side
    moving: bool
    until: float | None
    rev: int
    expires: float
    outputs: dict[str, Any] | None = None  # the rig outputs asked for with get(outputs=[...])


@dataclass(frozen=True, slots=True)
class AvatarSummary:
    """One live avatar of a listing: its id, whether it moves now, its revision and expiry."""

    id: str
    moving: bool
    rev: int
    expires: float


@dataclass(frozen=True, slots=True)
class AvatarList:
    """A page of live avatars in id order; pass `next` as `after` for the next page (None: the last)."""

    avatars: tuple[AvatarSummary, ...]
    next: str | None
    count: int  # live avatars in all, not only on this page


@dataclass(frozen=True, slots=True)
class AvatarWrite:
    """One avatar of a bulk write (`avatars.put_many`): its revision and when it rests, as `AvatarFace` has them.

    `until` is None for a looping flow; every avatar of one bulk write has the same `rev`.
    """

    rev: int
    until: float | None


@dataclass(frozen=True, slots=True)
class RenderedSide:
    """One side of a rendered flow over T frames: (T, 3) VADs and (T, 12) FPAs."""

    vad: tuple[Vad, ...]
    fpa: tuple[tuple[float, ...], ...]


@dataclass(frozen=True, slots=True)
class FlowRender:
    """A flow baked into `count` frames; frame k is at `start + k / fps` (`t[k]`), seconds of the flow."""

    fps: int
    start: float
    count: int
    duration: float
    t: tuple[float, ...]
    left: RenderedSide
    right: RenderedSide


@dataclass(frozen=True, slots=True, eq=False)
class Frame:
    """One frame of a stream: the faces of (some of) the subscribed avatars at `t` (Unix seconds).

    `avatars` maps an avatar id to its face as a pair (left, right) of 12 FPAs each: a (2, 12) numpy
    array (float32 from binary frames, float64 from JSON ones) when numpy is installed and the stream
    has `arrays=True`, else a pair of tuples; `left, right = frame.avatars[id]` reads both. `seq`
    numbers the frames of one connection from 0 (it starts again after a reconnect); `skipped` counts
    the ticks dropped since the previous frame; with `changes_only`, `avatars` holds only the avatars
    whose face moved since the previous frame. `outputs` maps an avatar id to the targets the stream
    asked for with `outputs` (JSON frames only), as the service sends them: `{"fpa": {"left": [...], ...}}`.
    """

    seq: int
    t: float
    skipped: int
    avatars: dict[str, SidePair]
    changes_only: bool = False
    outputs: dict[str, dict[str, Any]] = field(default_factory=dict)


#: A face in a frame: a (2, 12) array, rows left and right; or (left, right) tuples of 12 floats.
if TYPE_CHECKING:
    SidePair = NDArray[Any] | tuple[tuple[float, ...], tuple[float, ...]]
else:  # numpy may be absent: at run time the alias only has to resolve (typing.get_type_hints)
    SidePair = Any
