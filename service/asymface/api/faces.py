"""Route POST /v1/faces: many FaceRequests in one body -> one vectorized `compose` -> JSON or float32 binary.

Thin like /v1/face, and never different from it: each element of the answer is, byte for byte, what POST /v1/face
answers for that element alone (a test compares them). No computation of its own beyond stacking and grouping.

Binary (`Accept: application/octet-stream`): n faces of (2, 12) float32, little-endian, row-major (face, side
left/right, FPA1..FPA12), 96 bytes a face, with X-Asymface-Faces: n; the JSON's FPAs (rounded to 1e-6) cast to
float32, so that both forms give the same face. `outputs` come only in JSON, as in flow renders: a binary batch
that asks for them is a 422.

Off the event loop (api.offload): the body is read on the loop; a body of more than INLINE_BYTES is validated,
gathered, computed and encoded in the app's "faces" pool (503 busy beyond its queue), each step in pieces of a few
ms of GIL-holding C work (`validate`: VALIDATE_FACES faces per pydantic-core call; the JSON: CHUNK_FACES faces per
orjson call), so the loop gets the GIL back between them. Measured on the 2-core dev box (gc frozen as in
`factory`), 10,000 faces: ~15 ms to parse the JSON (the one piece left whole), ~95 to validate, ~40 to gather, ~8 to
compose, ~30 to encode. The loop's longest stall meanwhile is ~40 ms: that parse, or one full collection of the
cyclic GC over the batch's objects (~30 ms). Validated in one call on the loop, as /v1/face is, they stalled it
for 100-230 ms.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from itertools import chain, repeat
from operator import attrgetter
from typing import Any

import numpy as np
import orjson
import pydantic_core
from fastapi import APIRouter, Request
from fastapi.routing import APIRoute
from pydantic import TypeAdapter, ValidationError
from starlette.responses import Response

from ..core.asymmetry import (
    SYMMETRIC_SOURCES,
    SymmetricSource,
    compose,
)
from ..core.decimals import round_decimals
from ..core.errors import AsymfaceError, InvalidParameter, UnknownKeyword, UnknownTarget
from ..core.lexicon import Lexicon
from ..core.mapping import check_beta
from ..core.retarget import Profile, targets
from ..settings import Settings
from ..stream.outputs import OutputPlan
from . import body
from .face import ERRORS, layering, output_plan
from .flows import BINARY, wants_binary
from .offload import Offload
from .openapi import operation_id
from .plain import FACE_NUMBERS, SYMMETRIC_SOURCE, read_faces
from .schemas import Emotion, ErrorBody, FaceRequest, FacesRequest, FacesResponse

#: Bodies of at most this many bytes (~150 faces) are answered on the loop, where they cost less than the hand-off
#: to a thread would; larger ones in the pool.
INLINE_BYTES = 16 << 10
#: Faces per pydantic-core call of `validate`, which holds the GIL through a call: small enough that the loop gets
#: its turn between calls within a few ms.
VALIDATE_FACES = 250
#: Faces per orjson call of a JSON answer in the pool (GIL-holding C work, kept to about a millisecond a call).
CHUNK_FACES = 1_000

_JSON = orjson.OPT_SERIALIZE_NUMPY
_FACE_LIST = TypeAdapter(list[FaceRequest])

# Columns of Batch.rows, one row of numbers per face: the VAD of each side, their edits, the both-sides edits, I, b, c.
_BASE, _DELTA, _WEIGHT = slice(0, 6), slice(6, 12), slice(12, 14)
_BOTH_DELTA, _BOTH_WEIGHT, _INTER, _BIAS, _C = slice(14, 17), 17, 18, 19, 20
_ROW = 21

#: A group of faces computed by one compose call: (symmetric_source, beta as 36 numbers or None for the app's).
GroupKey = tuple[SymmetricSource, tuple[float, ...] | None]


def _at(exc: AsymfaceError, where: str, profiles: Mapping[str, Profile]) -> AsymfaceError:
    """The error of one element as the batch reports it: the same class and code, its field under `where`."""
    if isinstance(exc, InvalidParameter):
        return exc.within(where)
    if isinstance(exc, UnknownTarget):
        return UnknownTarget(f"{where}.{exc.field}", exc.target, targets(profiles))
    if not isinstance(exc, UnknownKeyword):  # pragma: no cover - face_arrays and output_plan raise nothing else
        return exc
    out = UnknownKeyword(exc.keyword, exc.suggestions)
    out.detail = f"{where}: {out.detail}"
    out.args = (out.detail,)
    return out


@dataclass
class Batch:
    """A validated batch as arrays: rows (n, _ROW) float64, the compose groups, and the output plans' faces."""

    rows: np.ndarray
    groups: dict[GroupKey, np.ndarray]
    plans: list[tuple[OutputPlan, list[int], list[np.ndarray]]]

    def faces(self, beta: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """vad (n, 2, 3) and fpa (n, 2, 12) float64 of every face.

        One compose per group: compose takes one `symmetric_source` (it picks a code path, not a per-face value)
        and predict one (3, 12) beta; every other parameter broadcasts per face over the leading axis (edits,
        weights, I, b, c: arrays of n). A batch of one kind (the common case) is one call over all its faces.
        """
        n = len(self.rows)
        vad, fpa = np.empty((n, 2, 3)), np.empty((n, 2, 12))
        for (source, custom), members in self.groups.items():
            rows = self.rows if len(members) == n else self.rows[members]
            v, f = compose(
                rows[:, _BASE].reshape(-1, 2, 3),
                beta if custom is None else check_beta(np.reshape(custom, (3, 12))),
                delta=rows[:, _DELTA].reshape(-1, 2, 3),
                weight=rows[:, _WEIGHT],
                both_delta=rows[:, _BOTH_DELTA],
                both_weight=rows[:, _BOTH_WEIGHT],
                inter_face=rows[:, _INTER],
                bias=rows[:, _BIAS],
                bias_valence_weight=rows[:, _C],
                symmetric_source=source,
            )
            if len(members) == n:
                vad, fpa = v, f
            else:
                vad[members], fpa[members] = v, f
        return vad, fpa

    def outputs(self, fpa: np.ndarray) -> dict[int, dict[str, Any]]:
        """The `outputs` of the faces that asked for them, by index: one plan.render per distinct `outputs` list,
        with each face's own region weights (a (k, 12) stack; plan.render takes them per face)."""
        out: dict[int, dict[str, Any]] = {}
        for plan, members, weights in self.plans:
            out.update(zip(members, plan.render(fpa[members], np.array(weights)), strict=True))
        return out

    def binary(self, beta: np.ndarray) -> bytes:
        """The FPAs of the JSON answer (rounded as it is) as float32: the two forms give the same faces."""
        fpa = self.faces(beta)[1]
        return round_decimals(fpa, out=fpa).astype("<f4").tobytes()

    def json(self, beta: np.ndarray, chunk: int = CHUNK_FACES) -> bytes:
        """{"faces": [...]}, each element the bytes of face.face_json for that face alone.

        Written as orjson writes it, without a dict per face: orjson writes each number of an array alone and the
        same from a numpy array as from a float, so the rows of one dumps per (chunk, 3) or (chunk, 12) array,
        cut at their "],[", are each face's lists (a test holds every element to /v1/face's bytes).
        """
        vad, fpa = self.faces(beta)
        extras = self.outputs(fpa) if self.plans else {}
        both = np.concatenate((vad, fpa), axis=-1)
        round_decimals(both, out=both)  # (n, 2, 15): [v, a, d, FPA1..12] per side
        pieces = []
        for start in range(0, len(both), chunk):
            part = both[start : start + chunk]
            mine = extras.keys() & range(start, start + len(part))
            if not mine:
                pieces.append(_joined(part))
                continue
            lv, lf, rv, rf = (_rows(part[:, s, cols]) for s in (0, 1) for cols in (slice(0, 3), slice(3, 15)))
            faces = [_FACE % face for face in zip(lv, lf, rv, rf, strict=True)]
            for i in mine:
                faces[i - start] = faces[i - start][:-1] + b',"outputs":' + orjson.dumps(extras[i]) + b"}"
            pieces.append(b",".join(faces) + b",")
        return b'{"faces":[' + b"".join(pieces)[:-1] + b"]}"


_FACE = b'{"left":{"vad":[%b],"fpa":[%b]},"right":{"vad":[%b],"fpa":[%b]}}'
#: What goes around the sides' rows in _joined (each left row comes with its "[", each right row with its "]").
_SIDE_PIECES = (b'{"left":{"vad":', b'],"fpa":', b']},"right":{"vad":[', b',"fpa":[', b"}},")


def _joined(part: np.ndarray) -> bytes:
    """The faces of a (k, 2, 15) rounded chunk as _FACE writes them, each followed by a comma, at C speed.

    One dumps of the (k, 2, 3) VADs and one of the (k, 2, 12) FPAs, each split at "],[": that cuts between the
    two sides of a face and inside the "]],[[" between faces, so the pieces alternate left, right, the left ones
    starting with "[" and the right ones ending with "]" (the first and the last with two more brackets, cut).
    Joined with _SIDE_PIECES in between: no Python operation per face.
    """
    lv, rv = _sides(part[:, :, 0:3])
    lf, rf = _sides(part[:, :, 3:15])
    p0, p1, p2, p3, p4 = map(repeat, _SIDE_PIECES)
    faces = zip(p0, lv, p1, lf, p2, rv, p3, rf, p4, strict=False)  # the repeats are endless
    return b"".join(chain.from_iterable(faces))


def _sides(a: np.ndarray) -> tuple[list[bytes], list[bytes]]:
    cut = orjson.dumps(np.ascontiguousarray(a), option=_JSON).split(b"],[")
    cut[0], cut[-1] = cut[0][2:], cut[-1][:-2]
    return cut[0::2], cut[1::2]


def _rows(a: np.ndarray) -> list[bytes]:
    """A (k, m) float64 array's rows as orjson writes each row's numbers, without brackets."""
    return orjson.dumps(np.ascontiguousarray(a), option=_JSON)[2:-2].split(b"],[")


def validate(raw: bytes, most: int, chunk: int = VALIDATE_FACES) -> list[FaceRequest]:
    """The body's faces as FacesRequest.model_validate_json gives them; more than `most` is a 422 before they are.

    In pieces: one parse by pydantic-core's own JSON parser (the one validate_json uses), the count, then the faces
    `chunk` at a time in Python mode, strict as the wire models are (the same rules: a test sends the edge cases).
    Any error, of the JSON, the envelope or an element, is raised by validate_json itself over the whole body: the
    error body is exactly the one-call answer (its first five errors, named `faces[i]...`).
    """
    try:
        doc = pydantic_core.from_json(raw)
    except ValueError:
        doc = None
    faces = doc.get("faces") if isinstance(doc, dict) and len(doc) == 1 else None
    if isinstance(faces, list) and len(faces) > most:
        raise InvalidParameter("faces", len(faces), f"may hold at most {most} faces (ASYMFACE_MAX_BATCH_FACES)")
    if isinstance(faces, list) and faces:
        pieces = (faces[i : i + chunk] for i in range(0, len(faces), chunk))
        try:
            return [face for piece in pieces for face in _FACE_LIST.validate_python(piece)]
        except ValidationError:
            pass
    return FacesRequest.model_validate_json(raw).faces  # raises the error (a valid body never gets here)


# --- Plain batches: read without pydantic models ------------------------------------------------------


def plain_batch(raw: bytes, most: int, lexicon: Lexicon) -> Batch | None:
    """The Batch that validate and Gather make of `raw`, or None when its faces are not all plainly of the common
    shape (api/plain.read_faces: no both, beta, outputs, regions or speaking) with valid values; raises nothing.
    Then validate and Gather read it, and word its errors."""
    try:
        doc = orjson.loads(raw)  # (stricter than pydantic's parser, never looser: what it refuses, validate reads)
    except orjson.JSONDecodeError:
        return None
    faces = doc.get("faces") if type(doc) is dict and len(doc) == 1 else None
    if type(faces) is not list or not 0 < len(faces) <= most:
        return None
    plain = read_faces(faces, lexicon, FACE_NUMBERS, (SYMMETRIC_SOURCE,), raw)  # a face's fields beside its sides
    if plain is None:
        return None
    n = len(faces)
    rows = np.zeros((n, _ROW))  # the both-sides edits stay 0, as Gather writes them for faces without any
    rows[:, _BASE] = plain.sides[:, :, 0:3].reshape(n, 6)
    rows[:, _DELTA] = plain.sides[:, :, 3:6].reshape(n, 6)
    rows[:, _WEIGHT] = plain.sides[:, :, 6]
    rows[:, _INTER : _C + 1] = plain.numbers
    sources = plain.choices[0]
    groups: dict[GroupKey, np.ndarray] = {}
    for source in SYMMETRIC_SOURCES:
        if source in sources:
            groups[source, None] = np.flatnonzero([s == source for s in sources])
    return Batch(rows, groups, [])


_EDITS = attrgetter("dv", "da", "dd", "weight")
_SOURCE = attrgetter("symmetric_source")
# From the gathered order (left vad, right vad, left dv da dd w, right dv da dd w, both dv da dd w, I, b, c)
# to _ROW's (vads, deltas, weights, both, I, b, c).
_COLUMNS = np.r_[0:6, 6:9, 10:13, 9, 13, 14:21]
_SCALARS = attrgetter("inter_face", "bias", "bias_valence_weight")
_NO_EDITS = (0.0, 0.0, 0.0, 0.0)


class Gather:
    """Turns validated FaceRequests into a Batch: keywords looked up, output plans built once per distinct list.

    Errors are those of /v1/face for the first bad element, named `faces[i]...`: when the fast path meets one,
    `_first_error` walks the faces in order, each as face_arrays and outputs check one face.
    """

    def __init__(self, lexicon: Lexicon, profiles: Mapping[str, Profile]) -> None:
        self._lexicon = lexicon
        self._profiles = profiles

    def __call__(self, faces: Sequence[FaceRequest], binary: bool) -> Batch:
        if binary:  # refused before anything else is checked, as a binary flow render refuses them
            for i, req in enumerate(faces):
                if req.outputs:
                    raise InvalidParameter(
                        f"faces[{i}].outputs",
                        [o if isinstance(o, str) else o.target for o in req.outputs],
                        "are not available with Accept: application/octet-stream, whose faces hold the FPAs only; "
                        "ask for application/json",
                    )
        try:
            return self._batch(faces)
        except (UnknownKeyword, UnknownTarget, InvalidParameter):
            raise self._first_error(faces) from None

    def _batch(self, faces: Sequence[FaceRequest]) -> Batch:
        # Column by column, each a C-level map or a comprehension into np.fromiter: a Python row per face cost
        # more than the whole compose.
        n = len(faces)
        lefts = [f.left for f in faces]
        rights = [f.right or f.left for f in faces]  # face_arrays: an absent right copies left, edits included
        known: dict[str | None, tuple[float, float, float]] = {}

        def resolve(e: Emotion) -> tuple[float, float, float]:
            found = known[e.keyword] = self._lexicon.lookup(e.keyword or "").vad
            return found

        def column(values: Iterable[Iterable[float]], width: int) -> np.ndarray:
            return np.fromiter(chain.from_iterable(values), np.float64, n * width).reshape(n, width)

        rows = np.concatenate(
            [
                column((e.vad if e.vad is not None else known.get(e.keyword) or resolve(e) for e in lefts), 3),
                column((e.vad if e.vad is not None else known.get(e.keyword) or resolve(e) for e in rights), 3),
                # Zero edits where face_arrays passes none: x + 0.0 and x * 1.0 are x, so the numbers are the same.
                column(map(_EDITS, lefts), 4),
                column(map(_EDITS, rights), 4),
                column((_NO_EDITS if f.both is None else _EDITS(f.both) for f in faces), 4),
                column(map(_SCALARS, faces), 3),
            ],
            axis=1,
        )
        rows = rows[:, _COLUMNS]  # the layout of _ROW, one copy
        groups: dict[GroupKey, np.ndarray] = {}
        if all(f.beta is None for f in faces):
            sources = list(map(_SOURCE, faces))
            for source in set(sources):
                groups[source, None] = np.flatnonzero([s == source for s in sources])
        else:
            members: dict[GroupKey, list[int]] = {}
            for i, f in enumerate(faces):
                # The wire's Beta is 3 x 12 finite numbers already: check_beta (in Batch.faces) cannot refuse it.
                custom = None if f.beta is None else (*f.beta.valence, *f.beta.arousal, *f.beta.dominance)
                members.setdefault((f.symmetric_source, custom), []).append(i)
            groups = {key: np.array(m) for key, m in members.items()}
        plans: dict[tuple[Any, ...], tuple[OutputPlan, list[int], list[np.ndarray]]] = {}
        layers: dict[tuple[Any, ...], np.ndarray] = {}
        for i in [i for i, f in enumerate(faces) if f.outputs]:
            req = faces[i]
            entry = plans.get(key := tuple(req.outputs))
            if entry is None:
                plan = output_plan(req.outputs, self._profiles)
                assert plan is not None  # req.outputs is not empty
                entry = plans[key] = (plan, [], [])
            weights = layers.get(layer := (req.regions, req.speaking))
            if weights is None:
                weights = layers[layer] = layering(req.regions, req.speaking)
            entry[1].append(i)
            entry[2].append(weights)
        return Batch(rows, groups, list(plans.values()))

    def _first_error(self, faces: Sequence[FaceRequest]) -> AsymfaceError:
        """The error /v1/face gives for the first face that has one, its field under `faces[i]`."""
        for i, req in enumerate(faces):
            sides = [("left", req.left)] + ([("right", req.right)] if req.right is not None else [])
            try:
                for name, e in sides:
                    if e.vad is None:
                        try:
                            self._lexicon.lookup(e.keyword or "")
                        except UnknownKeyword as exc:
                            raise _at(exc, f"faces[{i}].{name}.keyword", self._profiles) from None
                output_plan(req.outputs, self._profiles)
            except (InvalidParameter, UnknownTarget) as exc:
                return _at(exc, f"faces[{i}]", self._profiles)
            except UnknownKeyword as exc:
                return exc
        raise AssertionError("the fast path raised for a batch without a bad face")  # pragma: no cover


class FacesRoute(APIRoute):
    """The batch route; `pool` is the app's faces pool (tests hold it busy through it)."""

    pool: Offload


def router(lexicon: Lexicon, beta: np.ndarray, settings: Settings, profiles: Mapping[str, Profile]) -> APIRouter:
    api = APIRouter(generate_unique_id_function=operation_id, tags=["face"], route_class=FacesRoute)
    pool = Offload("faces", 1, 8)
    gather = Gather(lexicon, profiles)
    most = settings.max_batch_faces

    def answer(raw: bytes, binary: bool) -> Response:
        batch = plain_batch(raw, most, lexicon) or gather(validate(raw, most), binary)
        if binary:
            headers = {"X-Asymface-Faces": str(len(batch.rows))}
            return Response(batch.binary(beta), media_type=BINARY, headers=headers)
        return Response(batch.json(beta), media_type="application/json")

    # The schema inline (FacesRequest's own, its FaceRequest a reference to the component /v1/face registers).
    schema = FacesRequest.model_json_schema(ref_template="#/components/schemas/{model}")
    schema.pop("$defs", None)
    request_body = {"requestBody": {"required": True, "content": {"application/json": {"schema": schema}}}}
    responses: dict[int | str, dict[str, Any]] = {
        200: {
            "content": {BINARY: {"schema": {"type": "string", "format": "binary"}}},
            "description": "JSON, or with Accept: application/octet-stream n x 2 x 12 float32 little-endian",
        },
        **ERRORS,
        503: {"model": ErrorBody, "description": "busy: large batches are computed one at a time"},
    }

    @api.post("/v1/faces", response_model=FacesResponse, responses=responses, openapi_extra=request_body)
    async def post_faces(request: Request) -> Response:
        """Many faces in one request, each the face POST /v1/face gives for it, computed in one vectorized pass."""
        raw = await body.read(request, settings.max_batch_body_bytes)
        binary = wants_binary(request.headers.get("accept"))
        if len(raw) <= INLINE_BYTES:
            return answer(raw, binary)
        return await pool.run(answer, raw, binary)

    route = api.routes[-1]
    assert isinstance(route, FacesRoute)
    route.pool = pool
    return api
