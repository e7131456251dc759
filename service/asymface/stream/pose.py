"""Poses: the ten numbers a live avatar's face is made of, targets parsed from dicts, transition eases.

numpy + stdlib only and pure: no clock, no I/O, no framework types. Faces go through asymmetry.compose.

A pose is a (..., 10) float64 vector, laid out as POSE_FIELDS:

    0:3  left side's VAD after the face edits (asymmetry.edit), not yet clamped
    3:6  right side's, the same way
    6    inter_face I          7  bias b          8  bias_valence_weight c
    9    symmetric mix s: the right side's share of the seven symmetric FPAs

Readings made here:
- A transition interpolates poses, not FPAs: that is what the paper interpolates (VAD), and it keeps
  a half-way face a face the pipeline can produce. The edits are baked into the side VADs before the
  clamp, so a rested avatar's face is exactly POST /v1/face of the same body (compose of an edited VAD
  with zero edits is the identity on the edit step).
- symmetric_source becomes a number: "left" 0, "mean" 0.5, "right" 1, and the seven symmetric FPAs are
  (1 - s) * left + s * right of the per-side predictions. At 0, 0.5 and 1 this is bit for bit what
  compose gives for the literal (multiplying by 0.5 is exact), and in between it is the cross-fade of
  the two faces' symmetric FPAs, so changing symmetric_source cross-fades over transition_s instead of
  jumping. bias_valence_weight (c) is interpolated like bias. The alternative, switching both at the
  start of the transition, would make a visible jump whenever the two sides differ.
- Eases of a transition are those of a two-key flow segment (core.flows): linear u, smooth
  u^2 (3 - 2u), cubic, which through two keys with one-sided Catmull-Rom tangents is the straight line,
  and step, which holds the old face until the transition's end.
- A pose is blended as a * (1 - w) + b * w, which is exactly a at w = 0 and exactly b at w = 1.
"""

from __future__ import annotations

import math
import numbers
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from ..core.asymmetry import (
    BIAS_RANGE,
    BIAS_VALENCE_WEIGHT_RANGE,
    DEFAULT_BIAS_VALENCE_WEIGHT,
    DELTA_RANGE,
    INTER_FACE_RANGE,
    SYMMETRIC_SOURCES,
    WEIGHT_RANGE,
    compose,
    edit,
)
from ..core.errors import InvalidParameter, InvalidVad, UnknownKeyword, shown, shown_key
from ..core.flows import DEFAULT_EASE, EASES
from ..core.lexicon import MAX_KEYWORD_CHARS
from ..core.mapping import predict
from ..core.parts import SYMMETRIC
from .outputs import Regions4, parse_regions

__all__ = [
    "BLEND_BLOCK",
    "DEFAULT_TRANSITION_S",
    "FACES_BLOCK",
    "MAX_TRANSITION_S",
    "NEUTRAL_POSE",
    "POSE_FIELDS",
    "POSE_SIZE",
    "SYMMETRIC_MIX",
    "Resolver",
    "Target",
    "Targets",
    "blend",
    "blended_faces",
    "ease_code",
    "ease_weight",
    "faces",
    "number_within",
    "parse_ease",
    "parse_mix",
    "parse_speaking",
    "parse_target",
]

POSE_FIELDS = ("lv", "la", "ld", "rv", "ra", "rd", "inter_face", "bias", "bias_valence_weight", "symmetric_mix")
POSE_SIZE = len(POSE_FIELDS)
#: symmetric_source -> s, the right side's share of the symmetric FPAs.
SYMMETRIC_MIX = {"left": 0.0, "mean": 0.5, "right": 1.0}
DEFAULT_TRANSITION_S = 0.5
#: Longest transition, seconds: an hour, the default longest flow.
MAX_TRANSITION_S = 3600.0

_NEUTRAL = np.zeros(POSE_SIZE)
_NEUTRAL[8] = DEFAULT_BIAS_VALENCE_WEIGHT
_NEUTRAL.setflags(write=False)
#: (10,) the pose of an avatar nobody has set: VAD 0 on both sides, which gives the all-zero face.
NEUTRAL_POSE = _NEUTRAL

_LINEAR, _SMOOTH, _CUBIC, _STEP = (EASES.index(name) for name in ("linear", "smooth", "cubic", "step"))

#: keyword -> (v, a, d); raises UnknownKeyword. The same contract as core.flows.Resolver.
Resolver = Callable[[str], tuple[float, float, float]]


def ease_code(name: str) -> int:
    """The code of an ease name (an index into core.flows.EASES)."""
    return EASES.index(name)


def ease_weight(code: np.ndarray, u: np.ndarray) -> np.ndarray:
    """Weights w in [0, 1] of the new pose: code (...) int8 into EASES, u (...) float64 in [0, 1]."""
    # What np.select([smooth, step], [u * u * (3 - 2u), u >= 1], u) gives (linear, and cubic through two keys,
    # keep u), without its per-call overhead, which is most of a poll's cost for one avatar.
    w: np.ndarray = np.where(code == _SMOOTH, u * u * (3.0 - 2.0 * u), u)
    step = code == _STEP
    if step.any():
        w = np.where(step, np.where(u >= 1.0, 1.0, 0.0), w)
    return w


#: Padding of column-major scratch rows (of blend and faces with fpa32), in float64s: rows of a power of two of
#: floats (FACES_BLOCK's are 32 KiB) start at the same offset modulo 4 KiB, and the rows one pass reads side by
#: side then evict each other from the cache sets (a block's cast into float32 records cost three times as much).
_SCRATCH_PAD = 8

#: Poses per step when blend() is given a crowd: the block's product a * (1 - w) (0.6 MB) stays in a core's cache
#: until it is added.
BLEND_BLOCK = 8192


def blend(a: np.ndarray, b: np.ndarray, w: np.ndarray, *, out: np.ndarray | None = None) -> np.ndarray:
    """a * (1 - w) + b * w on (..., 10) poses with w (...): exact at w = 0 and w = 1.

    The result has b's memory layout (a crowd's poses come column-major from View.poses, see faces). `out`
    (which may be b itself, as View.poses passes its own copy) receives it; else it is a new array. A crowd
    (N, 10) longer than BLEND_BLOCK is blended block by block, the same bits.
    """
    ww = w[..., None]
    if out is None:
        out = np.empty_like(b, shape=np.broadcast_shapes(a.shape, b.shape, ww.shape))
    if out.ndim == 2 and len(out) > BLEND_BLOCK and a.shape == b.shape == out.shape and w.shape == out.shape[:1]:
        # A crowd, block by block: the product of the whole crowd (8 MB at 100,000) went to main memory and back.
        scratch = _scratch(BLEND_BLOCK, out.shape[1], not out.flags.c_contiguous)
        for lo in range(0, len(out), BLEND_BLOCK):
            block = slice(lo, lo + BLEND_BLOCK)
            _blend_into(a[block], b[block], ww[block], out[block], scratch[: len(ww[block])])
        return out
    return _blend_into(a, b, ww, out, None)


def _blend_into(
    a: np.ndarray, b: np.ndarray, ww: np.ndarray, out: np.ndarray, scratch: np.ndarray | None
) -> np.ndarray:
    """out = b * ww + a * (1 - ww), a * (1 - ww) made in `scratch` when given (else a new array)."""
    # b * w first, so that out may be b; the sum is the same either way round.
    np.multiply(b, ww, out=out)
    out += np.multiply(a, np.subtract(1.0, ww), out=scratch)
    return out


#: Poses per compose call when faces() is given a crowd of them: compose makes some thirty passes over its
#: arrays, and a block of this many avatars keeps them (~2 MB with the temporaries) in a core's cache, so a
#: crowd costs the same per avatar at 100,000 as at 20,000 (in one call, the passes went to main memory).
#: Every step of compose works avatar by avatar, so blocks give the bits one call gives.
FACES_BLOCK = 4096


def faces(pose: np.ndarray, beta: np.ndarray, *, fpa32: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Faces of poses (..., 10) float64 through asymmetry.compose; beta (3, 12) checked.

    Returns (vad, fpa): (..., 2, 3) VAD after inter-face and clamp, (..., 2, 12) FPAs ordered as PARTS,
    sides (left, right). Never mutates `pose`. A crowd (N, 10) longer than FACES_BLOCK is composed block by
    block into the result.

    `fpa32`, for a crowd (N, 10): an (N, 2, 12) float32 array of any strides (FullFrames.fpa, a binary frame's
    records) that receives the FPAs instead, as the float32 cast of the float64 ones, bit for bit; it is then
    returned as `fpa`. Each block is composed into one reused float64 scratch and cast from there while it is
    still in the cache, so a crowd's float64 FPAs (19 MB at 100,000) are never written to memory and read back.

    Layout: the arrays come back in the memory layout of `pose`. numpy is fast on long inner loops only, and
    a row-major crowd's trailing axes are 2, 3 and 12 long; so View.poses hands over a crowd column-major
    (a (10, N) array seen as (N, 10)) and every step of compose then loops over the avatars of a block.
    """
    if pose.ndim != 2 or (fpa32 is None and len(pose) <= FACES_BLOCK):
        if fpa32 is not None:
            raise ValueError(f"fpa32 is for a crowd of poses (N, 10), got poses {pose.shape}")
        return _faces(pose, beta)
    return _crowd_faces(len(pose), not pose.flags.c_contiguous, lambda block, _: pose[block], beta, fpa32)


def blended_faces(
    a: np.ndarray, b: np.ndarray, w: np.ndarray, beta: np.ndarray, *, fpa32: np.ndarray | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """faces(blend(a, b, w), beta, fpa32=fpa32) bit for bit, for a crowd: a, b (N, 10), w (N,); never mutates them.

    Each block's poses are blended into a scratch and composed from there while they are in the cache, so the
    crowd's poses (8 MB at 100,000) are never written to memory and read back. The arrays come back in the
    layout of `b`.
    """
    if not (a.ndim == 2 and a.shape == b.shape and w.shape == a.shape[:1]):
        raise ValueError(
            f"blended_faces takes poses a, b (N, 10) and weights w (N,), got {a.shape} {b.shape} {w.shape}"
        )
    size = min(len(b), FACES_BLOCK)
    column_major = not b.flags.c_contiguous
    pose, product = (_scratch(size, b.shape[1], column_major) for _ in range(2))
    ww = w[:, None]

    def blended(block: slice, count: int) -> np.ndarray:
        return _blend_into(a[block], b[block], ww[block], pose[:count], product[:count])

    return _crowd_faces(len(b), column_major, blended, beta, fpa32)


def _scratch(rows: int, cols: int, column_major: bool) -> np.ndarray:
    """An uninitialized (rows, cols) float64 array, column-major with padded rows (see _SCRATCH_PAD) if asked."""
    if column_major:
        return np.empty((cols, rows + _SCRATCH_PAD))[:, :rows].T
    return np.empty((rows, cols))


def _crowd_faces(
    n: int,
    column_major: bool,
    poses: Callable[[slice, int], np.ndarray],
    beta: np.ndarray,
    fpa32: np.ndarray | None,
) -> tuple[np.ndarray, np.ndarray]:
    """faces() of a crowd of n poses, FACES_BLOCK at a time: poses(block, count) gives a block's (count, 10).

    Without fpa32 each block is composed into its rows of the (n, 2, 12) result; with it, into one float64
    scratch, then cast into fpa32's rows from there (the one rounding of each FPA to float32: the same bits as
    casting the float64 result).
    """
    if fpa32 is not None and (fpa32.dtype != np.float32 or fpa32.shape != (n, 2, 12)):
        raise ValueError(f"fpa32 must be ({n}, 2, 12) float32 for {n} poses, got {fpa32.shape} {fpa32.dtype}")
    vad = np.empty((3, 2, n)).T if column_major else np.empty((n, 2, 3))
    if fpa32 is None:
        fpa = np.empty((12, 2, n)).T if column_major else np.empty((n, 2, 12))
    else:
        size = min(n, FACES_BLOCK)
        # Column-major: (2, 12, size) in memory, padded rows, the order of a record's 24 floats.
        if column_major:
            fpa = np.empty((2, 12, size + _SCRATCH_PAD))[:, :, :size].transpose(2, 0, 1)
        else:
            fpa = np.empty((size, 2, 12))
    for lo in range(0, n, FACES_BLOCK):
        block = slice(lo, min(n, lo + FACES_BLOCK))
        count = block.stop - lo
        if fpa32 is None:
            vad[block] = _faces(poses(block, count), beta, fpa[block])[0]
        else:
            vad[block] = _faces(poses(block, count), beta, fpa[:count])[0]
            fpa32[block] = fpa[:count]
    return vad, fpa if fpa32 is None else fpa32


def _faces(pose: np.ndarray, beta: np.ndarray, fpa_out: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """faces() in one compose call, the FPAs written into `fpa_out` when given."""
    lead = pose.shape[:-1]
    base = pose[..., 0:6].reshape(*lead, 2, 3)
    vad, fpa = compose(
        base,
        beta,
        inter_face=pose[..., 6],
        bias=pose[..., 7],
        bias_valence_weight=pose[..., 8],
        symmetric_source="left",
        fpa_out=fpa_out,
    )
    mixed = pose[..., 9] != 0.0
    if mixed.any():
        # compose("left") put the left side's prediction into the symmetric FPAs; mix in the right's,
        # on the mixed poses only (the default, "left", costs nothing here).
        s = pose[mixed][:, 9:10]
        sub = fpa[mixed]
        right = predict(vad[mixed][:, 1, :], beta)[:, SYMMETRIC]
        shared = sub[:, 0, SYMMETRIC] * (1.0 - s) + right * s
        sub[:, :, SYMMETRIC] = shared[:, None, :]
        fpa[mixed] = sub
    return vad, fpa


@dataclass(frozen=True, eq=False)
class Target:
    """A live avatar's new face: pose (10,) float64 read-only, transition_s seconds, ease code.

    regions (ordered as core.retarget.REGIONS) and speaking layer the avatar's outputs; None keeps the avatar's.
    """

    pose: np.ndarray
    transition_s: float = DEFAULT_TRANSITION_S
    ease: int = EASES.index(DEFAULT_EASE)
    regions: Regions4 | None = None
    speaking: bool | None = None


@dataclass(frozen=True, eq=False)
class Targets:
    """Many avatars' new faces column by column (a bulk write), without a Target object each: ids, poses (n, 10)
    float64 read-only, transition_s and ease codes; regions and speaking per avatar, or None when every one
    is None (the common case, nothing to layer anew)."""

    ids: list[str]
    poses: np.ndarray
    spans: list[float]
    eases: list[int]
    regions: list[Regions4 | None] | None = None
    speaking: list[bool | None] | None = None

    def __len__(self) -> int:
        return len(self.ids)

    @classmethod
    def of(cls, ids: Sequence[str], targets: Sequence[Target]) -> Targets:
        """The columns of (id, Target) pairs."""
        poses = np.array([t.pose for t in targets], dtype=np.float64).reshape(len(targets), POSE_SIZE)
        poses.setflags(write=False)
        regions = [t.regions for t in targets]
        speaking = [t.speaking for t in targets]
        return cls(
            list(ids),
            poses,
            [t.transition_s for t in targets],
            [t.ease for t in targets],
            None if all(r is None for r in regions) else regions,
            None if all(s is None for s in speaking) else speaking,
        )

    def target(self, i: int) -> Target:
        """Avatar i's Target."""
        regions = None if self.regions is None else self.regions[i]
        speaking = None if self.speaking is None else self.speaking[i]
        return Target(self.poses[i], self.spans[i], self.eases[i], regions, speaking)


_TARGET_FIELDS = (
    "left",
    "right",
    "both",
    "inter_face",
    "bias",
    "bias_valence_weight",
    "symmetric_source",
    "transition_s",
    "ease",
    "regions",
    "speaking",
)
_EDIT_FIELDS = ("dv", "da", "dd", "weight")


def parse_target(doc: object, resolve: Resolver, path: str = "target") -> Target:
    """Validate a target document and compile it; the fields and ranges of the wire AvatarTarget.

    {"left": EMOTION, "right": EMOTION?, "both": EDITS?, "inter_face", "bias", "bias_valence_weight",
    "symmetric_source", "transition_s", "ease", "regions"?, "speaking"?}; EMOTION is {"keyword" | "vad", "dv",
    "da", "dd", "weight"}, EDITS the same without keyword and vad; regions {brows, eyes, mouth, head}. A field
    set to None counts as absent.
    Raises InvalidParameter or InvalidVad naming the field, or the resolver's UnknownKeyword.
    """
    f = _fields(doc, path, _TARGET_FIELDS, required=("left",))
    left = _emotion(f["left"], f"{path}.left", resolve)
    right = _emotion(f["right"], f"{path}.right", resolve) if "right" in f else left
    both = _edits(_fields(f["both"], f"{path}.both", _EDIT_FIELDS), f"{path}.both") if "both" in f else (0, 0, 0, 0)
    vad = edit(
        np.array([left[0], right[0]]),
        np.array([left[1][:3], right[1][:3]]),
        np.array([left[1][3], right[1][3]]),
        np.array(both[:3]),
        both[3],
    )
    source = f.get("symmetric_source", "left")
    if not isinstance(source, str) or source not in SYMMETRIC_MIX:
        raise InvalidParameter(f"{path}.symmetric_source", source, f"must be one of {', '.join(SYMMETRIC_SOURCES)}")
    pose = np.empty(POSE_SIZE)
    pose[0:6] = vad.reshape(6)
    pose[6] = _within(f.get("inter_face", 0.0), f"{path}.inter_face", INTER_FACE_RANGE)
    pose[7] = _within(f.get("bias", 0.0), f"{path}.bias", BIAS_RANGE)
    pose[8] = _within(
        f.get("bias_valence_weight", DEFAULT_BIAS_VALENCE_WEIGHT),
        f"{path}.bias_valence_weight",
        BIAS_VALENCE_WEIGHT_RANGE,
    )
    pose[9] = SYMMETRIC_MIX[source]
    pose.setflags(write=False)
    transition = _within(f.get("transition_s", DEFAULT_TRANSITION_S), f"{path}.transition_s", (0.0, MAX_TRANSITION_S))
    regions = parse_regions(f["regions"], f"{path}.regions") if "regions" in f else None
    speaking = parse_speaking(f.get("speaking"), f"{path}.speaking")
    return Target(pose, transition, parse_ease(f.get("ease"), f"{path}.ease"), regions, speaking)


def parse_speaking(raw: object, path: str) -> bool | None:
    """A speaking flag (None: absent, which keeps the avatar's)."""
    if raw is not None and not isinstance(raw, bool):
        raise InvalidParameter(path, raw, "must be true or false")
    return raw


def parse_ease(raw: object, path: str) -> int:
    """An ease name (None: the default, smooth) as its code."""
    if raw is None:
        return EASES.index(DEFAULT_EASE)
    if not isinstance(raw, str) or raw not in EASES:
        raise InvalidParameter(path, raw, f"must be one of {', '.join(EASES)}")
    return EASES.index(raw)


def parse_mix(raw: object, path: str) -> float:
    """A symmetric_source name (None: left) as its symmetric mix s."""
    source = "left" if raw is None else raw
    if not isinstance(source, str) or source not in SYMMETRIC_MIX:
        raise InvalidParameter(path, raw, f"must be one of {', '.join(SYMMETRIC_SOURCES)}")
    return SYMMETRIC_MIX[source]


def number_within(raw: object, path: str, bounds: tuple[float, float], default: float) -> float:
    """A JSON number in bounds (None: default), as pydantic's strict float reads it: no bools, no strings."""
    return default if raw is None else _within(raw, path, bounds)


def _emotion(raw: object, path: str, resolve: Resolver) -> tuple[tuple[float, float, float], tuple[float, ...]]:
    f = _fields(raw, path, ("keyword", "vad", *_EDIT_FIELDS))
    if ("keyword" in f) == ("vad" in f):
        given = "both" if "keyword" in f else "neither"
        raise InvalidParameter(path, given, "must give exactly one of 'keyword' or 'vad'")
    if "keyword" in f:
        word = f["keyword"]
        if not isinstance(word, str) or not 1 <= len(word) <= MAX_KEYWORD_CHARS:
            raise InvalidParameter(f"{path}.keyword", word, f"must be a string of 1 to {MAX_KEYWORD_CHARS} characters")
        try:
            v, a, d = resolve(word)
        except UnknownKeyword as exc:
            exc.add_note(f"at {path}.keyword")
            raise
        base = (float(v), float(a), float(d))
    else:
        raw_vad = f["vad"]
        if not isinstance(raw_vad, list | tuple) or len(raw_vad) != 3:
            raise InvalidVad(
                f"{path}.vad", raw_vad, f"{path}.vad must be [valence, arousal, dominance], got {shown(raw_vad)}"
            )
        for i, x in enumerate(raw_vad):
            axis = ("valence", "arousal", "dominance")[i]
            if not _is_number(x) or not -1.0 <= float(x) <= 1.0:
                raise InvalidVad(
                    f"{path}.vad.{axis}",
                    x,
                    f"{path}.vad: {axis} must be a finite number within [-1, 1], got {shown(x)}",
                )
        base = (float(raw_vad[0]), float(raw_vad[1]), float(raw_vad[2]))
    return base, _edits(f, path)


def _edits(f: Mapping[str, object], path: str) -> tuple[float, float, float, float]:
    dv, da, dd = (_within(f.get(name, 0.0), f"{path}.{name}", DELTA_RANGE) for name in ("dv", "da", "dd"))
    return dv, da, dd, _within(f.get("weight", 0.0), f"{path}.weight", WEIGHT_RANGE)


def _fields(raw: object, path: str, allowed: tuple[str, ...], required: tuple[str, ...] = ()) -> dict[str, object]:
    if not isinstance(raw, Mapping):
        raise InvalidParameter(path, raw, "must be an object")
    for key in raw:
        if key not in allowed:
            raise InvalidParameter(
                f"{path}.{shown_key(key)}", raw[key], f"is not a field; expected {', '.join(allowed)}"
            )
    present = {str(k): v for k, v in raw.items() if v is not None}
    for key in required:
        if key not in present:
            raise InvalidParameter(f"{path}.{key}", None, "is required")
    return present


def _is_number(x: object) -> bool:
    return isinstance(x, numbers.Real) and not isinstance(x, bool) and math.isfinite(float(x))


def _within(raw: object, path: str, bounds: tuple[float, float]) -> float:
    if not _is_number(raw):
        raise InvalidParameter(path, raw, "must be a finite number")
    value = float(raw)  # type: ignore[arg-type]
    if not bounds[0] <= value <= bounds[1]:
        raise InvalidParameter(path, value, f"must be within [{bounds[0]:g}, {bounds[1]:g}]")
    return value
