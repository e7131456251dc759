"""`Client` and `AsyncClient`: the two thin drivers that send `_calls` over httpx, with timeouts and retries.

What each endpoint sends and returns lives in `_calls` and `_wire`; the two classes here only do I/O,
and their public methods have identical signatures (a test compares them).
"""

from __future__ import annotations

import time
from collections.abc import Iterable, Mapping, Sequence
from types import TracebackType
from typing import Any, Literal, TypeVar, overload

import anyio
import httpx

from . import _calls, _wire
from ._avatars import AsyncAvatar, AsyncAvatars, Avatar, Avatars
from ._errors import AsymfaceError, TimedOut, TransportError, UnexpectedResponse, from_response
from ._frames import numpy
from ._models import (
    Beta,
    Edits,
    Encoding,
    Face,
    FitMethod,
    FitResult,
    FlowRender,
    Health,
    Keyword,
    Model,
    Output,
    Regions,
    Sample,
    SymmetricSource,
)
from ._pool import DEFAULT_LIMITS, remember_missing_sniffio
from ._protocol import StreamSession
from ._retry import DEFAULT_RETRY, Retry, after_error, after_response, may_have_run
from ._streams import STREAM_RETRY, AsyncStream, Stream
from ._version import __version__
from ._wire import EmotionLike

T = TypeVar("T")

DEFAULT_BASE_URL = "http://127.0.0.1:8000"
DEFAULT_TIMEOUT = 5.0
USER_AGENT = f"asymface-client/{__version__} (python; httpx/{httpx.__version__})"


def _headers(extra: Mapping[str, str] | None, api_key: str | None) -> dict[str, str]:
    headers = {"user-agent": USER_AGENT, "accept": "application/json, image/svg+xml"}
    if api_key is not None:
        headers["authorization"] = f"Bearer {api_key}"
    return {**headers, **(extra or {})}


def _stream_url(base_url: str) -> str:
    """ws:// or wss:// of /v1/stream under the base URL (its path kept, for a service behind a prefix)."""
    if base_url.startswith("https://"):
        return "wss://" + base_url.removeprefix("https://") + "/v1/stream"
    if base_url.startswith("http://"):
        return "ws://" + base_url.removeprefix("http://") + "/v1/stream"
    raise ValueError(f"a stream needs an http:// or https:// base URL, got {base_url!r}")


def _open_timeout(timeout: float | httpx.Timeout) -> float | None:
    return timeout.connect if isinstance(timeout, httpx.Timeout) else float(timeout)


def _binary_ok(binary: bool) -> None:
    if binary and numpy() is None:
        raise ImportError("render_flow(binary=True) returns a numpy array: pip install numpy")


def _transport_error(exc: httpx.TransportError, call: _calls.Call[Any], url: str, attempts: int) -> AsymfaceError:
    what = f"{call.method} {url}{call.path}"
    tries = f" after {attempts} attempts" if attempts > 1 else ""
    reason = str(exc) or type(exc).__name__
    if isinstance(exc, httpx.TimeoutException):
        return TimedOut(None, "timeout", f"no answer to {what} within the timeout{tries}: {reason}")
    return TransportError(None, "transport_error", f"{what} failed{tries}: {reason}")


def _decode(call: _calls.Call[T], response: httpx.Response) -> T:
    try:
        return call.decode(response)
    except (KeyError, IndexError, TypeError, ValueError) as exc:
        if not response.is_success:  # an error status whose body is not an answer: the service's error body
            raise from_response(response) from None
        raise UnexpectedResponse(
            response.status_code,
            "unexpected_response",
            f"cannot read the answer to {call.method} {response.request.url}: {type(exc).__name__}: {exc}",
        ) from exc


class Client:
    """A blocking client of the asymface HTTP API v1.

    `api_key` is sent as `Authorization: Bearer KEY` (and in a stream's hello) to a service with
    ASYMFACE_API_KEYS. `timeout` is httpx's for each attempt: seconds allowed to connect, and between
    bytes sent or received (or an `httpx.Timeout`); `retry` says how often and for how long a 503 or a
    lost connection is retried (by default twice, honouring Retry-After, within 10 s; `Retry(count=0)`:
    never). A 503 on a write means "unknown, retry": see `Retry`. `limits` bounds the connections it opens
    and keeps for reuse: by default 16, all kept (`httpx.Limits(max_connections=16,
    max_keepalive_connections=16)`; httpx's own opens up to 100, one per call of a burst, and keeps 20).
    Calls past the limit wait for a free connection within the timeout; a connection carries one call
    at a time (HTTP/1.1), so threads sharing a `Client` have at most 16 calls in flight. `transport` goes
    to httpx unchanged (tests pass an `httpx.MockTransport`), and then `limits` are the transport's.
    Use it as a context manager, or call `close()`.
    """

    def __init__(
        self,
        base_url: str = DEFAULT_BASE_URL,
        *,
        api_key: str | None = None,
        timeout: float | httpx.Timeout = DEFAULT_TIMEOUT,
        retry: Retry = DEFAULT_RETRY,
        headers: Mapping[str, str] | None = None,
        limits: httpx.Limits = DEFAULT_LIMITS,
        transport: httpx.BaseTransport | None = None,
    ) -> None:
        self._base_url = base_url.rstrip("/")
        self._api_key = api_key
        self._timeout = timeout
        self._retry = retry
        self._http = httpx.Client(
            base_url=self._base_url,
            timeout=timeout,
            headers=_headers(headers, api_key),
            limits=limits,
            transport=transport,
        )

    @property
    def base_url(self) -> str:
        return self._base_url

    def __repr__(self) -> str:
        return f"<Client base_url={self._base_url!r}>"

    def __enter__(self) -> Client:
        return self

    def __exit__(
        self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> None:
        self.close()

    def close(self) -> None:
        self._http.close()

    def _send(self, call: _calls.Call[T]) -> T:
        content = call.content()
        attempt, started = 0, time.monotonic()
        unknown = False  # an earlier attempt may have been applied (a 503, or sent and then lost)
        while True:
            try:
                response = self._http.request(
                    call.method, call.path, params=call.params, content=content, headers=call.headers(content)
                )
            except httpx.TransportError as exc:
                unknown |= may_have_run(exc)
                wait = after_error(self._retry, attempt, call.idempotent, exc, time.monotonic() - started)
                if wait is None:
                    raise _transport_error(exc, call, self._base_url, attempt + 1) from exc
            else:
                if call.is_answer(response, unknown):
                    return _decode(call, response)
                wait = after_response(self._retry, attempt, call.idempotent, response, time.monotonic() - started)
                if wait is None:
                    raise from_response(response)
                unknown = True
            time.sleep(wait)
            attempt += 1

    def face(
        self,
        left: EmotionLike,
        right: EmotionLike | None = None,
        *,
        left_edits: Edits | None = None,
        right_edits: Edits | None = None,
        both_edits: Edits | None = None,
        inter_face: float = 0.0,
        bias: float = 0.0,
        bias_valence_weight: float | None = None,
        symmetric_source: SymmetricSource = "left",
        beta: Beta | None = None,
        outputs: Sequence[str | Output] = (),
        regions: Regions | None = None,
        speaking: bool = False,
    ) -> Face:
        """POST /v1/face: the face of one emotion per side.

        `left` and `right` are each a keyword (`"sad"`) or a VAD triple (`[0.8, 0.37, 0.41]`, any iterable
        of 3 numbers). An absent `right` copies `left`, edits included; with only `right_edits` the right
        side is left's emotion with those edits. `left_edits`, `right_edits` and `both_edits` are the
        wire's `left.dv..weight`, `right.dv..weight` and `both`. `inter_face` is I± in [-1, 1], `bias` the
        left-bias b of Eq. 4, `bias_valence_weight` Eq. 4's c (None: the service's default, 0.25),
        `symmetric_source` the side driving the seven symmetric FPAs, `beta` a custom map (e.g. a
        `fit(...).beta`). `outputs` are retargeting targets (`"arkit"` or `Output("facs", letters=True)`),
        scaled by `regions` and, with `speaking`, with the mouth lowered for visemes.
        """
        body = _wire.face_request(
            left,
            right,
            left_edits=left_edits,
            right_edits=right_edits,
            both_edits=both_edits,
            inter_face=inter_face,
            bias=bias,
            bias_valence_weight=bias_valence_weight,
            symmetric_source=symmetric_source,
            beta=beta,
            outputs=outputs,
            regions=regions,
            speaking=speaking,
        )
        return self._send(_calls.post_face(body))

    def faces(self, faces: Iterable[Mapping[str, Any]]) -> list[Face]:
        """POST /v1/faces: many faces in one request, each the `Face` that `face(**element)` gives.

        Each element is a mapping of `face`'s keyword arguments (`{"left": "sad", "right": "happy", "bias": 0.2}`)
        or a wire FaceRequest (`{"left": {"keyword": "sad"}}`), sent as is. The service takes 1 to
        ASYMFACE_MAX_BATCH_FACES (10,000 by default) faces; a bad element raises the error `face` would, its
        detail naming the element (`faces[3].left.vad[0]: ...`).
        """
        return self._send(_calls.post_faces(_wire.faces_request(faces)))

    def face_query(
        self,
        left: EmotionLike,
        right: EmotionLike | None = None,
        *,
        inter_face: float = 0.0,
        bias: float = 0.0,
        bias_valence_weight: float | None = None,
        symmetric_source: SymmetricSource = "left",
        outputs: Sequence[str] = (),
        speaking: bool = False,
    ) -> Face:
        """GET /v1/face: the same face as `face`, from a query string (cacheable; no edits, beta or regions)."""
        params = _wire.face_query(
            left,
            right,
            inter_face=inter_face,
            bias=bias,
            bias_valence_weight=bias_valence_weight,
            symmetric_source=symmetric_source,
            outputs=outputs,
            speaking=speaking,
        )
        return self._send(_calls.get_face(params))

    def face_svg(
        self,
        left: EmotionLike,
        right: EmotionLike | None = None,
        *,
        left_edits: Edits | None = None,
        right_edits: Edits | None = None,
        both_edits: Edits | None = None,
        inter_face: float = 0.0,
        bias: float = 0.0,
        bias_valence_weight: float | None = None,
        symmetric_source: SymmetricSource = "left",
        beta: Beta | None = None,
        mirror: bool = False,
        size: int | None = None,
    ) -> str:
        """POST /v1/face.svg: the face of `face` drawn as an SVG document.

        `mirror` draws the character's left on the viewer's left; `size` is the width in pixels
        (16..4096, None: the service's 256; the height is 1.2 times the width).
        """
        body = _wire.face_request(
            left,
            right,
            left_edits=left_edits,
            right_edits=right_edits,
            both_edits=both_edits,
            inter_face=inter_face,
            bias=bias,
            bias_valence_weight=bias_valence_weight,
            symmetric_source=symmetric_source,
            beta=beta,
        )
        return self._send(_calls.post_face_svg(body, _wire.svg_options(mirror, size)))

    def face_svg_query(
        self,
        left: EmotionLike,
        right: EmotionLike | None = None,
        *,
        inter_face: float = 0.0,
        bias: float = 0.0,
        bias_valence_weight: float | None = None,
        symmetric_source: SymmetricSource = "left",
        mirror: bool = False,
        size: int | None = None,
    ) -> str:
        """GET /v1/face.svg: the face of `face_query` drawn as SVG (`mirror` and `size` as in `face_svg`)."""
        params = _wire.face_query(
            left,
            right,
            inter_face=inter_face,
            bias=bias,
            bias_valence_weight=bias_valence_weight,
            symmetric_source=symmetric_source,
        )
        return self._send(_calls.get_face_svg(params, _wire.svg_options(mirror, size)))

    def keywords(self, prefix: str = "", limit: int | None = None) -> list[Keyword]:
        """GET /v1/keywords: keywords starting with `prefix`, alphabetical; `limit` None is the service's 50."""
        return self._send(_calls.list_keywords(prefix, limit))

    def keyword(self, word: str) -> Keyword:
        """GET /v1/keywords/{word}: one keyword's VAD; an unknown word raises UnknownKeyword with suggestions."""
        return self._send(_calls.get_keyword(word))

    def model(self) -> Model:
        """GET /v1/model: the 12 FPAs, the beta in use and Eq. 4's default c."""
        return self._send(_calls.get_model())

    def samples(self) -> list[Sample]:
        """GET /v1/model/samples: Table 1's 18 emotions with their VAD and FPA intensities."""
        return self._send(_calls.get_samples())

    def fit(self, samples: Iterable[Sample], method: FitMethod = "per-axis") -> FitResult:
        """POST /v1/model/fit: beta fitted to `samples` (at least 3) by Eq. 2, `per-axis` or `joint`."""
        return self._send(_calls.fit_model(samples, method))

    def health(self) -> Health:
        """GET /healthz: liveness (`status == "ok"`)."""
        return self._send(_calls.healthz())

    def ready(self) -> Health:
        """GET /readyz: readiness; `status` is "ready", "degraded" or "starting" (a 503, not retried)."""
        return self._send(_calls.readyz())

    def avatar(self, avatar_id: str) -> Avatar:
        """A handle on the live avatar `avatar_id` ([A-Za-z0-9_.-]{1,64}); sends nothing by itself."""
        return Avatar(self, avatar_id)

    @property
    def avatars(self) -> Avatars:
        """Every live avatar: `avatars(prefix, after, limit)` is a page of them (GET /v1/avatars), and
        `avatars.put_many({id: target, ...})` writes many in one PUT /v1/avatars; see `Avatars`."""
        return Avatars(self)

    @overload
    def render_flow(
        self,
        flow: Mapping[str, Any],
        fps: int = 60,
        start: float | None = None,
        end: float | None = None,
        *,
        binary: Literal[False] = False,
        bias_valence_weight: float | None = None,
        symmetric_source: SymmetricSource = "left",
    ) -> FlowRender: ...

    @overload
    def render_flow(
        self,
        flow: Mapping[str, Any],
        fps: int = 60,
        start: float | None = None,
        end: float | None = None,
        *,
        binary: Literal[True],
        bias_valence_weight: float | None = None,
        symmetric_source: SymmetricSource = "left",
    ) -> Any: ...

    def render_flow(
        self,
        flow: Mapping[str, Any],
        fps: int = 60,
        start: float | None = None,
        end: float | None = None,
        *,
        binary: bool = False,
        bias_valence_weight: float | None = None,
        symmetric_source: SymmetricSource = "left",
    ) -> FlowRender | Any:
        """POST /v1/flows/render: `flow` (the wire's flow document) baked at `fps` from `start` to `end`.

        Frames are at `start + k / fps` up to `end` inclusive (defaults: 0 and the flow's duration). With
        `binary` the answer is a (T, 2, 12) float32 numpy array (frame, side left/right, FPA1..12),
        96 bytes a frame on the wire; otherwise a FlowRender with VADs and FPAs per side.
        """
        _binary_ok(binary)
        body = _wire.render_request(
            flow,
            fps=fps,
            start=start,
            end=end,
            bias_valence_weight=bias_valence_weight,
            symmetric_source=symmetric_source,
        )
        if binary:
            return self._send(_calls.render_flow_binary(body))
        return self._send(_calls.render_flow(body))

    def stream(
        self,
        avatars: Iterable[str] = (),
        *,
        fps: int = 60,
        encoding: Encoding = "binary",
        changes_only: bool = False,
        push: bool = True,
        reconnect: bool = True,
        arrays: bool = True,
        retry: Retry = STREAM_RETRY,
    ) -> Stream:
        """WebSocket /v1/stream: an iterator of `Frame`s of `avatars` at `fps` (1..120), connected lazily.

        `encoding` "binary" (float32, 100 bytes an avatar) or "json" (float64); with `changes_only` a
        frame holds only the avatars that moved. With `push` (the default) a write to a subscribed avatar
        arrives at once, in a frame between two ticks; False keeps frames on the tick grid. Faces are
        (2, 12) numpy arrays with numpy and `arrays`, else pairs of tuples. With `reconnect` a dropped
        connection or a restarted service is reconnected with `retry`'s backoff and subscribed again.
        Needs websockets (the `stream` extra).
        Use `with client.stream([...]) as frames: for frame in frames: ...`; `close()` stops it.
        """
        session = StreamSession(
            avatars,
            fps=fps,
            encoding=encoding,
            changes_only=changes_only,
            push=push,
            key=self._api_key,
            arrays=arrays,
        )
        return Stream(
            _stream_url(self._base_url),
            session,
            retry=retry,
            reconnect=reconnect,
            open_timeout=_open_timeout(self._timeout),
        )


class AsyncClient:
    """The asyncio (and trio) twin of `Client`: the same methods, awaited; `aclose()` or `async with`.

    Calls awaited together (`asyncio.gather`, a task group) are in flight together, up to `limits`'
    `max_connections` (16 by default, see `Client`); more wait for a connection. Keep one client for
    many calls: its connections are reused, where a client per call opens a connection per call.
    """

    def __init__(
        self,
        base_url: str = DEFAULT_BASE_URL,
        *,
        api_key: str | None = None,
        timeout: float | httpx.Timeout = DEFAULT_TIMEOUT,
        retry: Retry = DEFAULT_RETRY,
        headers: Mapping[str, str] | None = None,
        limits: httpx.Limits = DEFAULT_LIMITS,
        transport: httpx.AsyncBaseTransport | None = None,
    ) -> None:
        remember_missing_sniffio()
        self._base_url = base_url.rstrip("/")
        self._api_key = api_key
        self._timeout = timeout
        self._retry = retry
        self._http = httpx.AsyncClient(
            base_url=self._base_url,
            timeout=timeout,
            headers=_headers(headers, api_key),
            limits=limits,
            transport=transport,
        )

    @property
    def base_url(self) -> str:
        return self._base_url

    def __repr__(self) -> str:
        return f"<AsyncClient base_url={self._base_url!r}>"

    async def __aenter__(self) -> AsyncClient:
        return self

    async def __aexit__(
        self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> None:
        await self.aclose()

    async def aclose(self) -> None:
        await self._http.aclose()

    async def _send(self, call: _calls.Call[T]) -> T:
        content = call.content()
        attempt, started = 0, time.monotonic()
        unknown = False  # an earlier attempt may have been applied (a 503, or sent and then lost)
        while True:
            try:
                response = await self._http.request(
                    call.method, call.path, params=call.params, content=content, headers=call.headers(content)
                )
            except httpx.TransportError as exc:
                unknown |= may_have_run(exc)
                wait = after_error(self._retry, attempt, call.idempotent, exc, time.monotonic() - started)
                if wait is None:
                    raise _transport_error(exc, call, self._base_url, attempt + 1) from exc
            else:
                if call.is_answer(response, unknown):
                    return _decode(call, response)
                wait = after_response(self._retry, attempt, call.idempotent, response, time.monotonic() - started)
                if wait is None:
                    raise from_response(response)
                unknown = True
            await anyio.sleep(wait)
            attempt += 1

    async def face(
        self,
        left: EmotionLike,
        right: EmotionLike | None = None,
        *,
        left_edits: Edits | None = None,
        right_edits: Edits | None = None,
        both_edits: Edits | None = None,
        inter_face: float = 0.0,
        bias: float = 0.0,
        bias_valence_weight: float | None = None,
        symmetric_source: SymmetricSource = "left",
        beta: Beta | None = None,
        outputs: Sequence[str | Output] = (),
        regions: Regions | None = None,
        speaking: bool = False,
    ) -> Face:
        """POST /v1/face; see `Client.face`."""
        body = _wire.face_request(
            left,
            right,
            left_edits=left_edits,
            right_edits=right_edits,
            both_edits=both_edits,
            inter_face=inter_face,
            bias=bias,
            bias_valence_weight=bias_valence_weight,
            symmetric_source=symmetric_source,
            beta=beta,
            outputs=outputs,
            regions=regions,
            speaking=speaking,
        )
        return await self._send(_calls.post_face(body))

    async def faces(self, faces: Iterable[Mapping[str, Any]]) -> list[Face]:
        """POST /v1/faces; see `Client.faces`."""
        return await self._send(_calls.post_faces(_wire.faces_request(faces)))

    async def face_query(
        self,
        left: EmotionLike,
        right: EmotionLike | None = None,
        *,
        inter_face: float = 0.0,
        bias: float = 0.0,
        bias_valence_weight: float | None = None,
        symmetric_source: SymmetricSource = "left",
        outputs: Sequence[str] = (),
        speaking: bool = False,
    ) -> Face:
        """GET /v1/face; see `Client.face_query`."""
        params = _wire.face_query(
            left,
            right,
            inter_face=inter_face,
            bias=bias,
            bias_valence_weight=bias_valence_weight,
            symmetric_source=symmetric_source,
            outputs=outputs,
            speaking=speaking,
        )
        return await self._send(_calls.get_face(params))

    async def face_svg(
        self,
        left: EmotionLike,
        right: EmotionLike | None = None,
        *,
        left_edits: Edits | None = None,
        right_edits: Edits | None = None,
        both_edits: Edits | None = None,
        inter_face: float = 0.0,
        bias: float = 0.0,
        bias_valence_weight: float | None = None,
        symmetric_source: SymmetricSource = "left",
        beta: Beta | None = None,
        mirror: bool = False,
        size: int | None = None,
    ) -> str:
        """POST /v1/face.svg; see `Client.face_svg`."""
        body = _wire.face_request(
            left,
            right,
            left_edits=left_edits,
            right_edits=right_edits,
            both_edits=both_edits,
            inter_face=inter_face,
            bias=bias,
            bias_valence_weight=bias_valence_weight,
            symmetric_source=symmetric_source,
            beta=beta,
        )
        return await self._send(_calls.post_face_svg(body, _wire.svg_options(mirror, size)))

    async def face_svg_query(
        self,
        left: EmotionLike,
        right: EmotionLike | None = None,
        *,
        inter_face: float = 0.0,
        bias: float = 0.0,
        bias_valence_weight: float | None = None,
        symmetric_source: SymmetricSource = "left",
        mirror: bool = False,
        size: int | None = None,
    ) -> str:
        """GET /v1/face.svg; see `Client.face_svg_query`."""
        params = _wire.face_query(
            left,
            right,
            inter_face=inter_face,
            bias=bias,
            bias_valence_weight=bias_valence_weight,
            symmetric_source=symmetric_source,
        )
        return await self._send(_calls.get_face_svg(params, _wire.svg_options(mirror, size)))

    async def keywords(self, prefix: str = "", limit: int | None = None) -> list[Keyword]:
        """GET /v1/keywords; see `Client.keywords`."""
        return await self._send(_calls.list_keywords(prefix, limit))

    async def keyword(self, word: str) -> Keyword:
        """GET /v1/keywords/{word}; see `Client.keyword`."""
        return await self._send(_calls.get_keyword(word))

    async def model(self) -> Model:
        """GET /v1/model; see `Client.model`."""
        return await self._send(_calls.get_model())

    async def samples(self) -> list[Sample]:
        """GET /v1/model/samples; see `Client.samples`."""
        return await self._send(_calls.get_samples())

    async def fit(self, samples: Iterable[Sample], method: FitMethod = "per-axis") -> FitResult:
        """POST /v1/model/fit; see `Client.fit`."""
        return await self._send(_calls.fit_model(samples, method))

    async def health(self) -> Health:
        """GET /healthz; see `Client.health`."""
        return await self._send(_calls.healthz())

    async def ready(self) -> Health:
        """GET /readyz; see `Client.ready`."""
        return await self._send(_calls.readyz())

    def avatar(self, avatar_id: str) -> AsyncAvatar:
        """A handle on the live avatar `avatar_id` ([A-Za-z0-9_.-]{1,64}); sends nothing by itself."""
        return AsyncAvatar(self, avatar_id)

    @property
    def avatars(self) -> AsyncAvatars:
        """Every live avatar: `await avatars(...)` for a page, `await avatars.put_many(...)`; see `Client.avatars`."""
        return AsyncAvatars(self)

    @overload
    async def render_flow(
        self,
        flow: Mapping[str, Any],
        fps: int = 60,
        start: float | None = None,
        end: float | None = None,
        *,
        binary: Literal[False] = False,
        bias_valence_weight: float | None = None,
        symmetric_source: SymmetricSource = "left",
    ) -> FlowRender: ...

    @overload
    async def render_flow(
        self,
        flow: Mapping[str, Any],
        fps: int = 60,
        start: float | None = None,
        end: float | None = None,
        *,
        binary: Literal[True],
        bias_valence_weight: float | None = None,
        symmetric_source: SymmetricSource = "left",
    ) -> Any: ...

    async def render_flow(
        self,
        flow: Mapping[str, Any],
        fps: int = 60,
        start: float | None = None,
        end: float | None = None,
        *,
        binary: bool = False,
        bias_valence_weight: float | None = None,
        symmetric_source: SymmetricSource = "left",
    ) -> FlowRender | Any:
        """POST /v1/flows/render: `flow` (the wire's flow document) baked at `fps` from `start` to `end`.

        Frames are at `start + k / fps` up to `end` inclusive (defaults: 0 and the flow's duration). With
        `binary` the answer is a (T, 2, 12) float32 numpy array (frame, side left/right, FPA1..12),
        96 bytes a frame on the wire; otherwise a FlowRender with VADs and FPAs per side.
        """
        _binary_ok(binary)
        body = _wire.render_request(
            flow,
            fps=fps,
            start=start,
            end=end,
            bias_valence_weight=bias_valence_weight,
            symmetric_source=symmetric_source,
        )
        if binary:
            return await self._send(_calls.render_flow_binary(body))
        return await self._send(_calls.render_flow(body))

    def stream(
        self,
        avatars: Iterable[str] = (),
        *,
        fps: int = 60,
        encoding: Encoding = "binary",
        changes_only: bool = False,
        push: bool = True,
        reconnect: bool = True,
        arrays: bool = True,
        retry: Retry = STREAM_RETRY,
    ) -> AsyncStream:
        """WebSocket /v1/stream: an async iterator of `Frame`s of `avatars` at `fps` (1..120), connected lazily.

        `encoding` "binary" (float32, 100 bytes an avatar) or "json" (float64); with `changes_only` a
        frame holds only the avatars that moved. With `push` (the default) a write to a subscribed avatar
        arrives at once, in a frame between two ticks; False keeps frames on the tick grid. Faces are
        (2, 12) numpy arrays with numpy and `arrays`, else pairs of tuples. With `reconnect` a dropped
        connection or a restarted service is reconnected with `retry`'s backoff and subscribed again.
        Needs websockets (the `stream` extra).
        Use `async with client.stream([...]) as frames: async for frame in frames: ...`; `aclose()`
        stops it. asyncio only (websockets' asyncio client).
        """
        session = StreamSession(
            avatars,
            fps=fps,
            encoding=encoding,
            changes_only=changes_only,
            push=push,
            key=self._api_key,
            arrays=arrays,
        )
        return AsyncStream(
            _stream_url(self._base_url),
            session,
            retry=retry,
            reconnect=reconnect,
            open_timeout=_open_timeout(self._timeout),
        )
