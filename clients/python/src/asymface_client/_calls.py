"""Each endpoint of API v1 as a Call: what to send and how to read the answer, named by operation id.

Sans-I/O: building a Call touches no socket; `Client` and `AsyncClient` are the two drivers that send it.
"""

from __future__ import annotations

import json
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any, Generic, TypeVar
from urllib.parse import quote

import httpx

from . import _wire
from ._frames import numpy
from ._models import AvatarFace, AvatarList, AvatarWrite, Face, FitResult, FlowRender, Health, Keyword, Model, Sample

T = TypeVar("T")


@dataclass(frozen=True, slots=True)
class Call(Generic[T]):
    method: str
    path: str
    decode: Callable[[httpx.Response], T]
    params: Mapping[str, str] | None = None
    body: Any = None  # JSON-able; None sends no body
    idempotent: bool = True  # the drivers retry idempotent calls after errors that may have reached the service
    answers: frozenset[int] = frozenset()  # statuses besides 2xx that are an answer to decode, not an error
    # Statuses that are an answer once an earlier attempt may have run the call (a 503, or a connection
    # lost after sending): DELETE's 404 then means "gone", perhaps by that earlier attempt.
    answers_after_unknown: frozenset[int] = frozenset()
    accept: str | None = None  # replaces the client's Accept header

    def is_answer(self, response: httpx.Response, unknown: bool = False) -> bool:
        """`unknown`: an earlier attempt of this call may have been applied."""
        status = response.status_code
        return response.is_success or status in self.answers or (unknown and status in self.answers_after_unknown)

    def headers(self, content: bytes | None) -> dict[str, str] | None:
        headers = {"content-type": "application/json"} if content else {}
        if self.accept is not None:
            headers["accept"] = self.accept
        return headers or None

    def content(self) -> bytes | None:
        # json.dumps, not httpx's json=: httpx refuses NaN, and the service's 422 names the field that holds it.
        return None if self.body is None else json.dumps(self.body, separators=(",", ":")).encode()


def _json(decoder: Callable[[Any], T]) -> Callable[[httpx.Response], T]:
    def decode(response: httpx.Response) -> T:
        return decoder(response.json())

    return decode


def _svg(response: httpx.Response) -> str:
    if "svg" not in response.headers.get("content-type", ""):
        raise ValueError(f"expected image/svg+xml, got {response.headers.get('content-type')!r}")
    return response.text


def _nothing(response: httpx.Response) -> None:
    return None


def _float32_frames(response: httpx.Response) -> Any:
    """The binary render: T frames of (2, 12) float32, little-endian, as a (T, 2, 12) numpy array."""
    np = numpy()
    assert np is not None  # render_flow checks before sending
    if "octet-stream" not in response.headers.get("content-type", ""):
        raise ValueError(f"expected application/octet-stream, got {response.headers.get('content-type')!r}")
    count = int(response.headers["x-asymface-frames"])
    return np.frombuffer(response.content, dtype="<f4").reshape(count, 2, 12).astype(np.float32)


def _avatar_path(avatar_id: str) -> str:
    return f"/v1/avatars/{quote(avatar_id, safe='')}"


def put_avatar(avatar_id: str, body: dict[str, Any]) -> Call[AvatarFace]:
    # Idempotent as PUT is: a repeat restarts the same transition toward the same target, so a retry
    # after a 503 (which may or may not have been applied) ends where one write would.
    return Call("PUT", _avatar_path(avatar_id), _json(_wire.to_avatar_face), body=body)


def put_avatar_flow(avatar_id: str, body: dict[str, Any]) -> Call[AvatarFace]:
    return Call("PUT", f"{_avatar_path(avatar_id)}/flow", _json(_wire.to_avatar_face), body=body)


def get_avatar(avatar_id: str, at: float | None, outputs: Sequence[str] = ()) -> Call[AvatarFace]:
    params: dict[str, str] = {} if at is None else {"at": repr(float(at))}
    if outputs:
        params["outputs"] = ",".join(outputs)
    return Call("GET", _avatar_path(avatar_id), _json(_wire.to_avatar_face), params=params or None)


def delete_avatar(avatar_id: str) -> Call[None]:
    # Idempotent in its end state (the avatar is gone); a repeat that lands after an attempt that did
    # delete it answers 404, which after an unknown attempt is the answer "gone", not an error.
    return Call("DELETE", _avatar_path(avatar_id), _nothing, answers_after_unknown=frozenset({404}))


def list_avatars(prefix: str, after: str, limit: int | None) -> Call[AvatarList]:
    params = _wire.avatar_list_query(prefix, after, limit)
    return Call("GET", "/v1/avatars", _json(_wire.to_avatar_list), params=params or None)


def put_avatars(targets: Mapping[str, _wire.TargetLike]) -> Call[dict[str, AvatarWrite]]:
    # Idempotent as put_avatar is (and retried alike): a 503 means the whole write landed or none of it, and
    # a repeat ends where one write would.
    body = {"avatars": {str(avatar_id): _wire.bulk_target(t) for avatar_id, t in targets.items()}}
    return Call("PUT", "/v1/avatars", _json(_wire.to_avatar_writes), body=body)


def render_flow(body: dict[str, Any]) -> Call[FlowRender]:
    return Call("POST", "/v1/flows/render", _json(_wire.to_render), body=body)


def render_flow_binary(body: dict[str, Any]) -> Call[Any]:
    return Call("POST", "/v1/flows/render", _float32_frames, body=body, accept="application/octet-stream")


def post_face(body: dict[str, Any]) -> Call[Face]:
    return Call("POST", "/v1/face", _json(_wire.to_face), body=body)


def post_faces(body: dict[str, Any]) -> Call[list[Face]]:
    return Call("POST", "/v1/faces", _json(_wire.to_faces), body=body)


def get_face(params: dict[str, str]) -> Call[Face]:
    return Call("GET", "/v1/face", _json(_wire.to_face), params=params)


def post_face_svg(body: dict[str, Any], options: dict[str, str]) -> Call[str]:
    return Call("POST", "/v1/face.svg", _svg, params=options or None, body=body)


def get_face_svg(params: dict[str, str], options: dict[str, str]) -> Call[str]:
    return Call("GET", "/v1/face.svg", _svg, params={**params, **options})


def list_keywords(prefix: str, limit: int | None) -> Call[list[Keyword]]:
    params = {"prefix": prefix} if prefix else {}
    if limit is not None:
        params["limit"] = str(int(limit))
    return Call("GET", "/v1/keywords", _json(_wire.to_keywords), params=params or None)


def get_keyword(word: str) -> Call[Keyword]:
    return Call("GET", f"/v1/keywords/{quote(word, safe='')}", _json(_wire.to_keyword))


def get_model() -> Call[Model]:
    return Call("GET", "/v1/model", _json(_wire.to_model))


def get_samples() -> Call[list[Sample]]:
    return Call("GET", "/v1/model/samples", _json(_wire.to_samples))


def fit_model(samples: Iterable[Sample], method: str) -> Call[FitResult]:
    return Call("POST", "/v1/model/fit", _json(_wire.to_fit), body=_wire.fit_request(samples, method))


def healthz() -> Call[Health]:
    return Call("GET", "/healthz", _json(_wire.to_health))


def readyz() -> Call[Health]:
    # 503 with a status ("starting") is readiness's answer "not yet", not a failure to retry.
    return Call("GET", "/readyz", _json(_wire.to_health), answers=frozenset({503}))
