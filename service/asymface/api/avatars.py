"""Routes of live avatars: PUT/GET/DELETE /v1/avatars/{id}, PUT /v1/avatars/{id}/flow, GET /v1/avatars.

Thin: parse, call stream (new states, faces) and the hub (writes), serialize with orjson. GET computes
the face with stream.crowd.evaluate, the code path of the stream's frames, and its `outputs` with
stream.outputs.OutputPlan, the stream's too, so polling and streaming agree at the same t.
"""

from __future__ import annotations

import bisect
import dataclasses
import itertools
import math
from collections.abc import AsyncIterator, Callable, Mapping
from contextlib import AbstractAsyncContextManager, asynccontextmanager
from typing import Annotated, Any

import numpy as np
import orjson
from fastapi import APIRouter, FastAPI, Path, Query, Request
from starlette.responses import Response

from ..core.errors import InvalidParameter
from ..core.flows import Flow, parse_flow
from ..core.lexicon import Lexicon
from ..core.retarget import REGIONS, Profile
from ..hub.base import Hub
from ..settings import Settings
from ..stream.crowd import AvatarState, UnknownAvatar, View, evaluate
from ..stream.outputs import Output, OutputPlan, layer, parse_regions
from ..stream.pose import SYMMETRIC_MIX, Resolver, ease_code, parse_target
from ..stream.protocol import SELF
from . import body
from .auth import Keys, key_from_headers
from .openapi import operation_id
from .schemas import (
    AVATAR_ID_PATTERN,
    AvatarFace,
    AvatarFlowRequest,
    AvatarList,
    AvatarTarget,
    ErrorBody,
)

_JSON = orjson.OPT_SERIALIZE_NUMPY
AvatarIdPath = Annotated[str, Path(pattern=AVATAR_ID_PATTERN, description="[A-Za-z0-9_.-]{1,64}")]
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

    With a plan, also the avatar's layering (regions, speaking) and its `outputs` under that layering.
    """
    vad, fpa = evaluate([view], t)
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
        "left": {"vad": vad[0, 0], "fpa": fpa[0, 0]},
        "right": {"vad": vad[0, 1], "fpa": fpa[0, 1]},
        "moving": bool(until > t),
        "until": until if math.isfinite(until) else None,
        "rev": state.rev,
        "expires": state.expires,
        **extra,
    }


def router(hub: Hub, lexicon: Lexicon, settings: Settings, keys: Keys, profiles: Mapping[str, Profile]) -> APIRouter:
    api = APIRouter(generate_unique_id_function=operation_id, tags=["avatars"])
    table = profiles
    resolve: Resolver = lambda word: lexicon.lookup(word).vad  # noqa: E731

    def json(doc: object, status: int = 200) -> Response:
        return Response(orjson.dumps(doc, option=_JSON), status_code=status, media_type="application/json")

    def writable(avatar_id: str) -> None:
        if avatar_id == SELF:
            raise InvalidParameter("avatar id", avatar_id, "is reserved for a stream's private avatar")

    async def write(avatar_id: str, make: Callable[[float], AvatarState]) -> Response:
        stored = await hub.put(make(hub.now()))
        return json(face_body(View(hub.crowd, [avatar_id]), stored.start))

    @api.put(
        "/v1/avatars/{avatar_id}",
        response_model=AvatarFace,
        responses=_responses(401, 403, 409, 503),
        openapi_extra=body.json_body(AvatarTarget),
        description="The avatar moves from the face it shows now to this target over `transition_s`, with "
        "`ease`; an avatar that does not exist yet starts from the neutral face. `regions` and `speaking` are "
        "stored with the avatar and layer its outputs (GET ?outputs=, stream hello outputs); a write without "
        "them keeps the avatar's. Returns its face now." + _AUTH_NOTE.format(scope="write"),
    )
    async def put_avatar(avatar_id: AvatarIdPath, request: Request) -> Response:
        """Set a live avatar's target emotion."""
        keys.check(key_from_headers(request.headers), "write")
        writable(avatar_id)
        req = await body.parse(request, AvatarTarget, settings.max_body_bytes)
        target = parse_target(req.model_dump(exclude_none=True), resolve)
        return await write(avatar_id, lambda now: hub.crowd.transition(avatar_id, target, now, hub.ttl_s))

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
        return await write(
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

    @api.get(
        "/v1/avatars/{avatar_id}",
        response_model=AvatarFace,
        responses=_responses(401, 404),
        description="Interpolated at the server's clock, or at `at`; computed as the stream computes its "
        "frames, so both show the same face at the same t. `?outputs=arkit,facs` adds the retargeting outputs "
        "of /v1/face, layered with the avatar's stored `regions` and `speaking` (returned with them)."
        + _AUTH_NOTE.format(scope="read"),
    )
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
        keys.check(key_from_headers(request.headers), "read")
        wanted = query_outputs(outputs)
        plan = OutputPlan(wanted, table) if wanted else None
        now = hub.now()
        if hub.crowd.get(avatar_id, now) is None:
            raise UnknownAvatar(avatar_id)
        return json(face_body(View(hub.crowd, [avatar_id]), now if at is None else at, plan))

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
        now = hub.now()
        crowd = hub.crowd
        ordered = crowd.sorted_ids()
        start = max(bisect.bisect_right(ordered, after), bisect.bisect_left(ordered, prefix))
        ids = list(itertools.islice(itertools.takewhile(lambda i: i.startswith(prefix), ordered[start:]), limit + 1))
        page = ids[:limit]
        states = [s for s in (crowd.get(i, now) for i in page) if s is not None]
        moving = np.array([s.settle > now for s in states], dtype=bool)
        return json(
            {
                "avatars": [
                    {"id": s.id, "moving": bool(m), "rev": s.rev, "expires": s.expires}
                    for s, m in zip(states, moving.tolist(), strict=True)
                ],
                "next": page[-1] if len(ids) > limit else None,
                "count": len(crowd),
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
