"""Routes of live avatars: PUT/GET/DELETE /v1/avatars/{id}, PUT /v1/avatars/{id}/flow, GET and PUT /v1/avatars.

Thin: parse, call stream (new states, faces) and the hub (writes), serialize with orjson. GET computes
the face with stream.views.evaluate, the code path of the stream's frames, and its `outputs` with
stream.outputs.OutputPlan, the stream's too, so polling and streaming agree at the same t.
"""

from __future__ import annotations

import bisect
import dataclasses
import math
import re
from collections.abc import AsyncIterator, Callable, Mapping, Sequence
from contextlib import AbstractAsyncContextManager, asynccontextmanager
from itertools import chain, repeat
from typing import Annotated, Any

import numpy as np
import orjson
from fastapi import APIRouter, FastAPI, Path, Query, Request
from pydantic import BaseModel, ConfigDict, TypeAdapter, ValidationError
from starlette.datastructures import Headers
from starlette.responses import Response
from starlette.types import Scope

from ..core.asymmetry import (
    edit,
)
from ..core.decimals import round_decimals, round_time
from ..core.errors import InvalidParameter, UnknownKeyword, shown
from ..core.flows import DEFAULT_EASE, EASES, Flow, parse_flow
from ..core.lexicon import Lexicon
from ..core.retarget import REGIONS, Profile
from ..hub.base import Hub
from ..settings import Settings
from ..stream.crowd import AvatarState, UnknownAvatar
from ..stream.outputs import Output, OutputPlan, layer, parse_regions
from ..stream.pose import (
    DEFAULT_TRANSITION_S,
    MAX_TRANSITION_S,
    POSE_SIZE,
    SYMMETRIC_MIX,
    Resolver,
    Target,
    Targets,
    ease_code,
    parse_target,
)
from ..stream.protocol import SELF
from ..stream.views import View, evaluate
from . import body, face
from .auth import Keys, key_from_headers
from .errors import InvalidRequest, describe
from .fast import AsgiRoute, Memo
from .offload import Offload
from .openapi import operation_id
from .plain import FACE_NUMBERS, SYMMETRIC_SOURCE, Choice, Number, read_faces
from .schemas import (
    AVATAR_ID_PATTERN,
    AvatarBulkRequest,
    AvatarBulkResponse,
    AvatarFace,
    AvatarFlowRequest,
    AvatarId,
    AvatarList,
    AvatarTarget,
    Emotion,
    ErrorBody,
)

_JSON = orjson.OPT_SERIALIZE_NUMPY
AvatarIdPath = Annotated[str, Path(pattern=AVATAR_ID_PATTERN, description="[A-Za-z0-9_.-]{1,64}")]
_AVATAR_ID = re.compile(AVATAR_ID_PATTERN)
#: Many ids at once, each ended by a newline (which no id has): one regex pass over a bulk body's ids.
_AVATAR_IDS = re.compile(f"(?:{AVATAR_ID_PATTERN.removeprefix('^').removesuffix('$')}\n)*")
_AVATAR_QUERY = frozenset(("at", "outputs"))
_AUTH_NOTE = " With ASYMFACE_API_KEYS set, it needs a {scope} key (Authorization: Bearer KEY or X-API-Key: KEY)."


def _responses(*statuses: int) -> dict[int | str, dict[str, Any]]:
    described = {
        401: "no key, or an unknown key (only with ASYMFACE_API_KEYS)",
        403: "a read key on a write (only with ASYMFACE_API_KEYS)",
        404: "no live avatar with this id",
        409: "the service holds ASYMFACE_MAX_AVATARS avatars already",
        503: "the avatar store (Redis) is unreachable; streams go on, writes are refused",
    }
    out: dict[int | str, dict[str, Any]] = {"4XX": {"model": ErrorBody, "description": "invalid input"}}
    out.update({s: {"model": ErrorBody, "description": described[s]} for s in statuses})
    return out


def query_outputs(text: str | None) -> tuple[Output, ...]:
    """`?outputs=arkit,facs`: comma-separated target names (no options: a POST body carries those)."""
    return tuple(Output(t.strip()) for t in (text or "").split(",") if t.strip())


def face_body(view: View, t: float, plan: OutputPlan | None = None) -> dict[str, Any]:
    """The avatar face document of a one-avatar view at t: what GET returns and what frames show.

    Its vad and fpa rounded as every JSON face is, its times to the microsecond (core.decimals). With a plan, also the
    avatar's layering (regions, speaking) and its `outputs` under that layering (of the unrounded face, as
    /v1/face computes its outputs).
    """
    vad, fpa = evaluate([view], t)
    face = round_decimals(np.concatenate((vad[0], fpa[0]), axis=-1))  # (2, 15): v, a, d, FPA1..12 per side
    state = view.crowd.get(view.ids[0])
    assert state is not None
    until = state.settle
    extra: dict[str, Any] = {}
    if plan is not None:
        weights = layer(np.array([state.regions]), np.array([state.speaking]))
        extra = {
            "regions": dict(zip(REGIONS, state.regions, strict=True)),
            "speaking": state.speaking,
            "outputs": plan.render(fpa, weights)[0],
        }
    return {
        "id": state.id,
        "t": t,
        "left": {"vad": face[0, :3], "fpa": face[0, 3:]},
        "right": {"vad": face[1, :3], "fpa": face[1, 3:]},
        "moving": bool(until > t),
        "until": round_time(until) if math.isfinite(until) else None,
        "rev": state.rev,
        "expires": round_time(state.expires),
        **extra,
    }


class Resting:
    """The GET /v1/avatars/{id} answers of avatars at rest, but for their `t`: a poll of an avatar that has
    settled (the game engine's usual case) splices the time into the answer kept for its state.

    A settled avatar's document is a function of its state (states never change: a write makes a new one) and
    of `?outputs=`, except for "t"; face_body puts "t" second, after the id, so the answer is
    `{"id":ID,"t":` + t + the rest. Kept per avatar id, at most ENTRIES ids (the oldest dropped first), and
    only for t at or after the state settles (an avatar in a flow never does). Used on the event loop only.
    """

    ENTRIES = 4096

    __slots__ = ("kept",)

    def __init__(self) -> None:
        self.kept: dict[str, tuple[AvatarState, str | None, bytes, bytes]] = {}

    def get(self, state: AvatarState, outputs: str | None, t: float) -> bytes | None:
        kept = self.kept.get(state.id)
        if kept is None or kept[0] is not state or kept[1] != outputs or not t >= state.settle:
            return None
        return kept[2] + orjson.dumps(t, option=_JSON) + kept[3]

    def keep(self, state: AvatarState, outputs: str | None, t: float, out: bytes) -> None:
        if not t >= state.settle:
            return
        head = orjson.dumps({"id": state.id, "t": t}, option=_JSON)[:-1]  # b'{"id":ID,"t":T'
        if not out.startswith(head + b","):
            return  # not face_body's order: never splice what this class cannot reproduce
        if state.id not in self.kept and len(self.kept) >= self.ENTRIES:
            del self.kept[next(iter(self.kept))]
        time = orjson.dumps(t, option=_JSON)
        self.kept[state.id] = (state, outputs, head[: len(head) - len(time)], out[len(head) :])


# --- PUT /v1/avatars: many avatars in one write ------------------------------------------------------


class _Envelope(BaseModel):
    """The bulk body's outer shape; its elements are validated a slice at a time (see parse_bulk)."""

    model_config = ConfigDict(extra="forbid", strict=True)

    avatars: dict[str, Any]


_TARGETS = TypeAdapter(dict[AvatarId, AvatarTarget])
#: Avatars validated per pydantic call: pydantic holds the GIL through a call, so a 20,000-avatar body is
#: validated in slices of a few ms each and the event loop thread gets its turn in between.
_SLICE = 500
_PLAIN_ID = re.compile(r"^[A-Za-z0-9_-]{1,64}$")


def bulk_location(avatar_id: str) -> str:
    """Where an element of a bulk body is, as error messages name it: `avatars.a17`, or `avatars['a.b']` when
    the id would not read as one name (a dot, or not an id at all: then cut, as every shown value is)."""
    return f"avatars.{avatar_id}" if _PLAIN_ID.match(avatar_id) else f"avatars[{shown(avatar_id, 80)}]"


def _relocated(errors: Sequence[Any]) -> list[dict[str, Any]]:
    """pydantic's errors of a slice of elements (loc starts with the id), located within the whole body."""
    out = []
    for e in errors:
        avatar_id, *rest = e["loc"]
        if rest == ["[key]"]:  # the id itself is wrong: say so at the id
            rest = []
        out.append({**e, "loc": (bulk_location(str(avatar_id)), *rest)})
    return out


def parse_bulk(raw: bytes, resolve: Resolver, limit: int) -> Targets:
    """A PUT /v1/avatars body, every element validated and compiled (nothing is written before all are).

    Thread-safe and pure (the resolver reads the lexicon only): the route runs it off the event loop.
    Raises pydantic's ValidationError for the envelope, InvalidRequest naming the element and field,
    InvalidParameter for a count over `limit` or the reserved id, UnknownKeyword naming the id and side.
    """
    avatars = _Envelope.model_validate_json(raw).avatars
    if len(avatars) > limit:
        raise InvalidParameter(
            "avatars", f"{len(avatars)} avatars", f"holds at most {limit} avatars (ASYMFACE_MAX_BULK_AVATARS)"
        )
    items = list(avatars.items())
    models: list[AvatarTarget] = []
    for i in range(0, len(items), _SLICE):
        try:
            models += _TARGETS.validate_python(dict(items[i : i + _SLICE])).values()
        except ValidationError as exc:
            raise InvalidRequest(describe(_relocated(exc.errors()))[1]) from None
    ids = [avatar_id for avatar_id, _ in items]
    if SELF in avatars:
        raise InvalidParameter(bulk_location(SELF), SELF, "is reserved for a stream's private avatar")
    return Targets.of(ids, compile_targets(ids, models, resolve))


def compile_targets(ids: Sequence[str], models: Sequence[AvatarTarget], resolve: Resolver) -> list[Target]:
    """stream.pose.parse_target of validated AvatarTargets, the edits of all of them in ONE asymmetry.edit call.

    parse_target validates and compiles one dict (~80 us, mostly its checks and a small-array edit: 1.6 s for
    20,000); pydantic has validated these already, so only the compilation is left, vectorized. The poses are
    those of parse_target to the bit (tests/api/test_avatars_bulk.py compares them, and GETs with single PUTs).
    """
    n = len(models)
    words: dict[str, tuple[float, float, float]] = {}

    def side(avatar_id: str, name: str, e: Emotion) -> tuple[float, ...]:
        if e.keyword is None:
            assert e.vad is not None
            v, a, d = e.vad
        elif (vad := words.get(e.keyword)) is not None:
            v, a, d = vad
        else:
            try:
                v, a, d = words[e.keyword] = resolve(e.keyword)
            except UnknownKeyword as exc:
                exc.detail = f"{bulk_location(avatar_id)}.{name}.keyword: {exc.detail}"
                exc.args = (exc.detail,)
                raise
        return float(v), float(a), float(d), e.dv, e.da, e.dd, e.weight

    sides = np.empty((n, 2, 7))  # per side: v, a, d, dv, da, dd, weight
    both = np.zeros((n, 4))
    scalars = np.empty((n, 4))  # inter_face, bias, bias_valence_weight, symmetric mix
    for row, (avatar_id, m) in enumerate(zip(ids, models, strict=True)):
        left = side(avatar_id, "left", m.left)
        sides[row, 0] = left
        sides[row, 1] = left if m.right is None else side(avatar_id, "right", m.right)
        if m.both is not None:
            both[row] = (m.both.dv, m.both.da, m.both.dd, m.both.weight)
        scalars[row] = (m.inter_face, m.bias, m.bias_valence_weight, SYMMETRIC_MIX[m.symmetric_source])
    pose = compile_poses(sides, both, scalars)
    return [
        Target(
            pose[row],
            m.transition_s,
            ease_code(m.ease),
            None if m.regions is None else tuple(getattr(m.regions, name) for name in REGIONS),
            m.speaking,
        )
        for row, m in enumerate(models)
    ]


def compile_poses(sides: np.ndarray, both: np.ndarray, scalars: np.ndarray) -> np.ndarray:
    """(n, POSE_SIZE) read-only poses, parse_target's to the bit, from each avatar's sides (n, 2, 7: v, a, d, dv,
    da, dd, weight), both-sides edits (n, 4: dv, da, dd, weight) and scalars (n, 4: I, b, c, symmetric mix):
    the edits of all of them in one asymmetry.edit call."""
    n = len(sides)
    pose = np.empty((n, POSE_SIZE))
    pose[:, 0:6] = edit(sides[..., 0:3], sides[..., 3:6], sides[..., 6], both[:, 0:3], both[:, 3]).reshape(n, 6)
    pose[:, 6:10] = scalars
    pose.setflags(write=False)  # its rows are the targets' poses, read-only as parse_target's are
    return pose


#: The fields of a plainly read AvatarTarget beside its sides (api/plain.py), and the codes of its choices.
_PLAIN_NUMBERS = (*FACE_NUMBERS, Number("transition_s", DEFAULT_TRANSITION_S, 0.0, MAX_TRANSITION_S))
_PLAIN_CHOICES = (SYMMETRIC_SOURCE, Choice("ease", DEFAULT_EASE, frozenset(EASES)))
_EASE_CODES: dict[str, int] = {name: ease_code(name) for name in EASES}


def plain_bulk(raw: bytes, lexicon: Lexicon, limit: int) -> Targets | None:
    """What parse_bulk gives for `raw`, or None when its avatars are not all plainly of the common shape
    (plain_targets) with valid ids; raises nothing. Then parse_bulk reads it, and words its errors."""
    try:
        doc = orjson.loads(raw)  # (stricter than pydantic's parser, never looser: what it refuses, parse_bulk reads)
    except orjson.JSONDecodeError:
        return None
    avatars = doc.get("avatars") if type(doc) is dict and len(doc) == 1 else None
    if type(avatars) is not dict or not 0 < len(avatars) <= limit or SELF in avatars:
        return None
    ids = list(avatars)
    if not _AVATAR_IDS.fullmatch("\n".join(ids) + "\n"):  # (a fifth of the time of a fullmatch per id)
        return None
    return plain_targets(ids, list(avatars.values()), lexicon, raw)


def plain_target(raw: bytes, lexicon: Lexicon) -> Target | None:
    """A PUT /v1/avatars/{id} body's target as parse_target compiles it, or None when it is not plainly of the
    common shape (plain_targets); raises nothing. Then the route's models read it, and word its errors."""
    try:
        doc = orjson.loads(raw)  # (never looser than pydantic's parser: see plain_bulk)
    except orjson.JSONDecodeError:
        return None
    targets = plain_targets([""], [doc], lexicon, raw)
    return None if targets is None else targets.target(0)


def plain_targets(ids: list[str], docs: list[Any], lexicon: Lexicon, text: bytes | None = None) -> Targets | None:
    """The avatars `ids`' AvatarTargets (parsed JSON; from `text`, if given) compiled as parse_target compiles
    them, all in one compile_poses call, or None unless each is plainly of the common shape (api/plain.read_faces:
    no both, regions or speaking) with valid values."""
    plain = read_faces(docs, lexicon, _PLAIN_NUMBERS, _PLAIN_CHOICES, text)
    if plain is None:
        return None
    n = len(docs)
    scalars = np.empty((n, 4))
    scalars[:, 0:3] = plain.numbers[:, 0:3]
    scalars[:, 3] = list(map(SYMMETRIC_MIX.__getitem__, plain.choices[0]))
    pose = compile_poses(plain.sides, np.zeros((n, 4)), scalars)
    return Targets(ids, pose, plain.numbers[:, 3].tolist(), list(map(_EASE_CODES.__getitem__, plain.choices[1])))


def bulk_answer(ids: Sequence[str], rev: int, now: float, spans: Sequence[float]) -> bytes:
    """PUT /v1/avatars' answer, `{"avatars": {id: {"rev", "until"}}, "count": n}`, as orjson writes that dict, for a
    write at `now` under `rev` of transitions of `spans` seconds (until = now + span), without a dict per avatar:
    an id matches AVATAR_ID_PATTERN (no character to escape), and each distinct until is written once."""
    if not ids:
        return b'{"avatars":{},"count":0}'
    tails = {span: b'":{"rev":%d,"until":%b},' % (rev, orjson.dumps(round_time(now + span))) for span in set(spans)}
    joined = b"".join(
        chain.from_iterable(zip(repeat(b'"'), "\n".join(ids).encode().split(b"\n"), map(tails.__getitem__, spans)))
    )
    return b'{"avatars":{' + joined[:-1] + b'},"count":%d}' % len(ids)


def _inline_body(model: type[BaseModel]) -> dict[str, Any]:
    """`openapi_extra` of a body read by hand whose schema is not among openapi.install's body models: the
    schema inline; its parts ($defs: AvatarTarget and what it holds) are components already."""
    schema = model.model_json_schema(ref_template="#/components/schemas/{model}")
    schema.pop("$defs", None)
    return {"requestBody": {"required": True, "content": {"application/json": {"schema": schema}}}}


def router(hub: Hub, lexicon: Lexicon, settings: Settings, keys: Keys, profiles: Mapping[str, Profile]) -> APIRouter:
    api = APIRouter(generate_unique_id_function=operation_id, tags=["avatars"])
    table = profiles
    # One thread: a bulk write is validated there, off the loop; more waiting ones get 503 busy at once.
    bulk = Offload("bulk-avatars", 1, 4)
    resolve: Resolver = lexicon.resolve

    def read_bulk(raw: bytes) -> Targets:
        """A bulk body's targets: read plainly when it can be, else by the models (which word its errors)."""
        most = settings.max_bulk_avatars
        return plain_bulk(raw, lexicon, most) or parse_bulk(raw, resolve, most)

    def json(doc: object, status: int = 200) -> Response:
        return Response(orjson.dumps(doc, option=_JSON), status_code=status, media_type="application/json")

    def writable(avatar_id: str) -> None:
        if avatar_id == SELF:
            raise InvalidParameter("avatar id", avatar_id, "is reserved for a stream's private avatar")

    async def write(avatar_id: str, make: Callable[[float], AvatarState]) -> bytes:
        """The write of the state `make` builds for now, and its answer: the avatar's face at the write."""
        stored = await hub.put(make(round_time(hub.now())))
        return orjson.dumps(face_body(View(hub.crowd, [avatar_id]), stored.start), option=_JSON)

    def json_bytes(out: bytes) -> Response:
        return Response(out, media_type="application/json")

    async def put_avatar(avatar_id: AvatarIdPath, request: Request) -> Response:
        """Set a live avatar's target emotion."""
        # Served by FastAPI only for what answer_put_avatar passes on (any body not plainly of the common shape).
        keys.check(key_from_headers(request.headers), "write")
        writable(avatar_id)
        req = await body.parse(request, AvatarTarget, settings.max_body_bytes)
        target = parse_target(req.model_dump(exclude_none=True), resolve)
        return json_bytes(await write(avatar_id, lambda now: hub.crowd.transition(avatar_id, target, now, hub.ttl_s)))

    # What a body reads as, kept: a writer repeats a few bodies (a character's emotions), each a compile.
    plain_read: Memo[Target] = Memo(lambda scope, raw: plain_target(raw, lexicon))

    async def answer_put_avatar(scope: Scope, raw: bytes) -> bytes | None:
        # A single write is the game engine's and the push's hot path: FastAPI's dependency solving, pydantic's
        # model and parse_target's checks cost more than the write itself. The same bytes as put_avatar
        # (tests/api/test_avatars_put_fast.py); None, with nothing written, for anything not plainly valid.
        avatar_id: str = scope["path_params"]["avatar_id"]
        if not _AVATAR_ID.fullmatch(avatar_id):
            return None
        writable(avatar_id)  # (raises for the reserved id: the stack words it, nothing written)
        if keys.enabled:
            keys.check(key_from_headers(Headers(scope=scope)), "write")  # (raises before anything is written)
        target = plain_read(scope, raw)
        if target is None:
            return None
        return await write(avatar_id, lambda now: hub.crowd.transition(avatar_id, target, now, hub.ttl_s))

    api.routes.append(
        AsgiRoute(
            "/v1/avatars/{avatar_id}",
            put_avatar,
            write=answer_put_avatar,
            body_limit=settings.max_body_bytes,
            methods=["PUT"],
            tags=["avatars"],
            response_model=AvatarFace,
            responses=_responses(401, 403, 409, 503),
            openapi_extra=body.json_body(AvatarTarget),
            description="The avatar moves from the face it shows now to this target over `transition_s`, with "
            "`ease`; an avatar that does not exist yet starts from the neutral face. `regions` and `speaking` are "
            "stored with the avatar and layer its outputs (GET ?outputs=, stream hello outputs); a write without "
            "them keeps the avatar's. Returns its face now." + _AUTH_NOTE.format(scope="write"),
            generate_unique_id_function=operation_id,
        )
    )

    @api.put(
        "/v1/avatars/{avatar_id}/flow",
        response_model=AvatarFace,
        responses=_responses(401, 403, 409, 503),
        openapi_extra=body.json_body(AvatarFlowRequest),
        description="The flow starts now (its time 0) and fades in from the current face over `transition_s`; "
        "a flow that does not loop holds its last value after its end." + _AUTH_NOTE.format(scope="write"),
    )
    async def put_avatar_flow(avatar_id: AvatarIdPath, request: Request) -> Response:
        """Play a flow on a live avatar."""
        keys.check(key_from_headers(request.headers), "write")
        writable(avatar_id)
        req = await body.parse(request, AvatarFlowRequest, settings.max_flow_body_bytes)
        flow: Flow = parse_flow(
            req.flow.model_dump(exclude_none=True),
            resolve,
            max_keyframes=settings.max_keyframes,
            max_seconds=settings.max_flow_seconds,
        )
        if req.loop is not None:
            flow = dataclasses.replace(flow, loop=req.loop)
        return json_bytes(
            await write(
                avatar_id,
                lambda now: hub.crowd.playback(
                    avatar_id,
                    flow,
                    now,
                    hub.ttl_s,
                    transition_s=req.transition_s,
                    ease=ease_code(req.ease),
                    bias_valence_weight=req.bias_valence_weight,
                    symmetric_mix=SYMMETRIC_MIX[req.symmetric_source],
                    regions=parse_regions(req.regions.model_dump()) if req.regions is not None else None,
                    speaking=req.speaking,
                ),
            )
        )

    resting = Resting()

    def avatar_bytes(avatar_id: str, headers: Mapping[str, str], at: float | None, outputs: str | None) -> bytes:
        keys.check(key_from_headers(headers), "read")
        now = round_time(hub.now())
        state = hub.crowd.get(avatar_id, now)
        if state is None:
            raise UnknownAvatar(avatar_id)
        t = now if at is None else at
        out = resting.get(state, outputs, t)
        if out is None:
            wanted = query_outputs(outputs)
            plan = OutputPlan(wanted, table) if wanted else None
            out = orjson.dumps(face_body(View(hub.crowd, [avatar_id]), t, plan), option=_JSON)
            resting.keep(state, outputs, t, out)
        return out

    async def get_avatar(
        avatar_id: AvatarIdPath,
        request: Request,
        at: Annotated[
            float | None,
            Query(description="Unix time to evaluate the avatar's current state at; default now", allow_inf_nan=False),
        ] = None,
        outputs: Annotated[
            str | None, Query(max_length=200, description="comma-separated targets, e.g. arkit,facs")
        ] = None,
    ) -> Response:
        """A live avatar's face now."""
        # Served by FastAPI only for what answer_get_avatar passes on (invalid or unusually written parameters).
        return json_bytes(avatar_bytes(avatar_id, request.headers, at, outputs))

    def answer_get_avatar(scope: Scope, body: bytes) -> bytes | None:
        # The game engine's poll (face.answer_get_face's reasons): the same bytes and errors as get_avatar,
        # which FastAPI serves for any parameter not plainly valid.
        avatar_id: str = scope["path_params"]["avatar_id"]
        q = face.plain_query(scope["query_string"], _AVATAR_QUERY)
        if q is not None and _AVATAR_ID.fullmatch(avatar_id) and face.plain_text(q.get("outputs"), 0, 200):
            text = q.get("at")
            at = None if text is None else face.plain_float(text, 0.0)
            if text is None or at is not None:
                return avatar_bytes(avatar_id, Headers(scope=scope), at, q.get("outputs"))
        return None

    get_route = AsgiRoute(
        "/v1/avatars/{avatar_id}",
        get_avatar,
        answer=answer_get_avatar,
        methods=["GET"],
        tags=["avatars"],
        response_model=AvatarFace,
        responses=_responses(401, 404),
        description="Interpolated at the server's clock, or at `at`; computed as the stream computes its "
        "frames, so both show the same face at the same t. `?outputs=arkit,facs` adds the retargeting outputs "
        "of /v1/face, layered with the avatar's stored `regions` and `speaking` (returned with them)."
        + _AUTH_NOTE.format(scope="read"),
        generate_unique_id_function=operation_id,
    )
    api.routes.append(get_route)

    @api.delete(
        "/v1/avatars/{avatar_id}",
        status_code=204,
        responses=_responses(401, 403, 404, 503),
        description="Subscribers see the neutral face from then on." + _AUTH_NOTE.format(scope="write"),
    )
    async def delete_avatar(avatar_id: AvatarIdPath, request: Request) -> Response:
        """Delete a live avatar."""
        keys.check(key_from_headers(request.headers), "write")
        if not await hub.delete(avatar_id):
            raise UnknownAvatar(avatar_id)
        return Response(status_code=204)

    @api.put(
        "/v1/avatars",
        response_model=AvatarBulkResponse,
        responses=_responses(401, 403, 409, 503),
        openapi_extra=_inline_body(AvatarBulkRequest),
        description="Each avatar moves to its target as PUT /v1/avatars/{id} moves one, in ONE write: every "
        "element is validated first (a 422 or 404 names the first bad one, and nothing is written), the whole "
        "write is refused with 409 if its new avatars would exceed ASYMFACE_MAX_AVATARS, and streams see it as "
        "one change. Up to ASYMFACE_MAX_BULK_AVATARS avatars and ASYMFACE_MAX_BATCH_BODY_BYTES. A 503 means the "
        "write may or may not have landed, all of it or none: send it again (PUT is idempotent)."
        + _AUTH_NOTE.format(scope="write"),
    )
    async def put_avatars(request: Request) -> Response:
        """Set many live avatars' target emotions in one write."""
        keys.check(key_from_headers(request.headers), "write")
        raw = await body.read(request, settings.max_batch_body_bytes)
        # Decoding, validation and compilation run in a thread, validation in slices of _SLICE so that the loop
        # gets the GIL between them; the JSON decode is one C call that holds the GIL (pydantic's, as fast as
        # orjson's). What touches the crowd stays on the loop, in slices of APPLY_SLICE with the loop free
        # between them: the states and their write (hub.put_targets). The loop's longest stalls are then that
        # decode and the full collections of the cyclic GC over the request's objects.
        targets = await bulk.run(read_bulk, raw)
        now = round_time(hub.now())
        rev = await hub.put_targets(targets, now)
        return json_bytes(bulk_answer(targets.ids, rev, now, targets.spans))

    @api.get(
        "/v1/avatars",
        response_model=AvatarList,
        responses=_responses(401),
        description="In id order, a page at a time." + _AUTH_NOTE.format(scope="read"),
    )
    async def list_avatars(
        request: Request,
        prefix: Annotated[str, Query(max_length=64, description="keep ids starting with this")] = "",
        after: Annotated[str, Query(max_length=64, description="start after this id (the previous `next`)")] = "",
        limit: Annotated[int, Query(ge=1, le=1000)] = 100,
    ) -> Response:
        """Live avatars."""
        keys.check(key_from_headers(request.headers), "read")
        now = round_time(hub.now())
        crowd = hub.crowd
        ordered = crowd.sorted_ids()
        first = bisect.bisect_left(ordered, prefix)
        # The ids starting with `prefix` are the sorted run [first, end): ids are ASCII, so all of them sort
        # below prefix + the largest code point.
        end = bisect.bisect_left(ordered, prefix + "\U0010ffff", first) if prefix else len(ordered)
        start = max(bisect.bisect_right(ordered, after), first)
        ids = ordered[start : min(end, start + limit + 1)]
        page = ids[:limit]
        states = [s for s in (crowd.get(i, now) for i in page) if s is not None]
        moving = np.array([s.settle > now for s in states], dtype=bool)
        return json(
            {
                "avatars": [
                    {"id": s.id, "moving": bool(m), "rev": s.rev, "expires": round_time(s.expires)}
                    for s, m in zip(states, moving.tolist(), strict=True)
                ],
                "next": page[-1] if len(ids) > limit else None,
                "count": end - first,
            }
        )

    return api


def lifespan(hub: Hub) -> Callable[[FastAPI], AbstractAsyncContextManager[None]]:
    """The app's lifespan: the hub starts (connects, loads) with the app and stops with it."""

    @asynccontextmanager
    async def run(_: FastAPI) -> AsyncIterator[None]:
        async with hub:
            yield

    return run
