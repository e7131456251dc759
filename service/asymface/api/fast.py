"""The hot routes (POST and GET /v1/face, GET and PUT /v1/avatars/{id}) answered ahead of the middleware stack.

A game engine polls an avatar at 60 Hz; every pass through Starlette's and FastAPI's middleware (error
handling, telemetry, body limits, the user middleware, exception handlers, routing) costs more than the face
it carries. So each hot route is an `AsgiRoute`: documented by a FastAPI endpoint, answered by a plain
function `answer(scope, body) -> bytes | None`, and `FastPaths` calls that function straight from the app's
`__call__` when nothing in the stack could change the answer:

- an HTTP request with the route's exact method (HEAD goes through the stack, which serves it as GET) and
  path, and no root_path;
- a Host the HostGuard serves, and no Origin header when CORS is on (hosts.Plain: CORS answers those with
  headers of its own; to others it adds `Vary: Origin`, which the fast answer then sends too);
- an answer: `answer` returned bytes. It returns None (or raises) for anything it does not read plainly: an
  invalid request, an unknown keyword or avatar, a missing key. The request then goes through the whole stack
  (the body replayed), where the same route answers it as before, its errors worded by the app's handlers; so
  an error costs two tries and every answer is the stack's answer, byte for byte
  (tests/api/test_fast_paths.py compares both ways).

A route that writes (PUT /v1/avatars/{id}) has a `write` instead: `async write(scope, body) -> bytes | None`, which
returns None only before it has changed anything (the stack then does the whole request), and once it writes,
answers or raises. An error raised after the write began (the hub refused it: 409, 503) also goes to the stack,
which makes the write again and words the error: one retry of an idempotent PUT, as a client would make.

`ASYMFACE_FAST_PATHS=false` sends every request through the stack, for middleware that must see every request
(FastAPI's OpenTelemetry tracing, a user's own).
"""

from __future__ import annotations

from collections.abc import Awaitable, Callable, Iterable
from typing import Generic, TypeVar

from fastapi.routing import APIRoute
from starlette.types import ASGIApp, Message, Receive, Scope, Send

from .body import read_upto, receive_body
from .hosts import Plain

__all__ = ["JSON_HEADER", "Answer", "AsgiRoute", "FastPaths", "Memo", "Write"]

#: The Content-Type of every JSON answer of the plain callables.
JSON_HEADER = (b"content-type", b"application/json")

#: A route's answer: the 200 JSON body, or None to let FastAPI's handling of its endpoint answer.
Answer = Callable[[Scope, bytes], bytes | None]
#: A writing route's answer (see above): None before it changes anything, to let FastAPI's handling answer.
Write = Callable[[Scope, bytes], Awaitable[bytes | None]]
T = TypeVar("T")


class AsgiRoute(APIRoute):
    """An APIRoute documented from `endpoint` (for OpenAPI) and served by `answer`.

    - `pure`: the answer depends on the query string and the body alone (not on headers, the clock or the
      hub), and is kept in a `Memo`;
    - `body_limit`: the route reads a body of at most that many bytes (413 above, as body.read refuses);
      None: no body;
    - `length_first`: the header order of the 200 (Content-Length then Content-Type, as Starlette's Response
      sends them; POST /v1/face has always sent the other order);
    - `endpoint_app` is FastAPI's own handling of `endpoint`: where a request goes when `answer` returns None,
      so that FastAPI validates it and words the error;
    - `write` instead of `answer`: the route writes (see the module's docstring); never pure.
    """

    def __init__(
        self,
        path: str,
        endpoint: Callable[..., object],
        *,
        answer: Answer | None = None,
        write: Write | None = None,
        body_limit: int | None = None,
        length_first: bool = True,
        pure: bool = False,
        **kwargs: object,
    ) -> None:
        if (answer is None) == (write is None) or (pure and write is not None):
            raise ValueError("an AsgiRoute has an answer (pure or not) or a write, not both")
        super().__init__(path, endpoint, **kwargs)  # type: ignore[arg-type]
        self.endpoint_app: ASGIApp = self.app
        self.answer: Answer = _no_answer if answer is None else Memo(answer) if pure else answer
        self.write = write
        self.body_limit = body_limit
        self.length_first = length_first
        self.app = self.serve

    async def serve(self, scope: Scope, receive: Receive, send: Send) -> None:
        """The route inside the stack: errors raised by `answer` go to the app's exception handlers."""
        if self.body_limit is None:
            body = b""
        else:
            body = await receive_body(scope, receive, self.body_limit)
            receive = _replay(body, False, receive)
        out = self.answer(scope, body) if self.write is None else await self.write(scope, body)
        if out is None:
            await self.endpoint_app(scope, receive, send)
        else:
            await self.respond(send, out)

    async def respond(self, send: Send, out: bytes, extra: list[tuple[bytes, bytes]] | None = None) -> None:
        """The 200 of `out`, with `extra` headers after its own (what the skipped middleware would add)."""
        length = (b"content-length", b"%d" % len(out))
        headers = [length, JSON_HEADER] if self.length_first else [JSON_HEADER, length]
        if extra:
            headers += extra
        await send({"type": "http.response.start", "status": 200, "headers": headers})
        await send({"type": "http.response.body", "body": out})


class Memo(Generic[T]):
    """A pure route's answers by (query string, body): a poll that repeats its request is a dict lookup. Also
    what a writing route reads of its body (PUT /v1/avatars/{id}: the compiled target).

    Bounded: at most ENTRIES answers of requests up to KEY_BYTES long, the oldest dropped first (a client
    cycling through more distinct requests than that just computes them). Only answers are kept: a request
    answered None or with an error is computed again each time. Used on the event loop only.
    """

    ENTRIES = 1024
    KEY_BYTES = 2048

    __slots__ = ("answer", "answers")

    def __init__(self, answer: Callable[[Scope, bytes], T | None]) -> None:
        self.answer = answer
        self.answers: dict[tuple[bytes, bytes], T] = {}

    def __call__(self, scope: Scope, body: bytes) -> T | None:
        query: bytes = scope["query_string"]
        key = (query, body)
        out = self.answers.get(key)
        if out is None:
            out = self.answer(scope, body)
            if out is not None and len(query) + len(body) <= self.KEY_BYTES:
                if len(self.answers) >= self.ENTRIES:
                    del self.answers[next(iter(self.answers))]
                self.answers[key] = out
        return out


class FastPaths:
    """The AsgiRoutes by (method, path), and the one path prefix with a parameter (`/v1/avatars/{avatar_id}`:
    a route whose path ends in one `{name}` is matched as Starlette's `str` convertor matches it, one or more
    characters without a slash)."""

    def __init__(self, routes: Iterable[AsgiRoute], plain: Plain) -> None:
        self.plain = plain
        self.exact: dict[tuple[str, str], AsgiRoute] = {}
        self.prefixed: dict[tuple[str, str], tuple[str, AsgiRoute]] = {}
        for route in routes:
            for method in route.methods or ():
                if method == "HEAD":
                    continue
                if not route.param_convertors:
                    self.exact[method, route.path] = route
                    continue
                prefix, _, name = route.path.rpartition("{")
                if "{" in prefix or not name.endswith("}") or route.param_convertors[name[:-1]].regex != "[^/]+":
                    raise ValueError(f"{route.path!r}: only one trailing str parameter is served on the fast path")
                self.prefixed[method, prefix] = (name[:-1], route)

    def route(self, scope: Scope) -> AsgiRoute | None:
        """The route that may answer an HTTP request without the stack (its path parameter put in the scope)."""
        method, path = scope["method"], scope["path"]
        route = self.exact.get((method, path))
        if route is None:
            prefix, slash, rest = path.rpartition("/")
            found = self.prefixed.get((method, prefix + slash)) if rest else None
            if found is None:
                return None
            name, route = found
            scope["path_params"] = {name: rest}
        if scope.get("root_path") or not self.plain(scope):
            return None
        return route

    async def serve(
        self,
        route: AsgiRoute,
        scope: Scope,
        receive: Receive,
        send: Send,
        stack: Callable[[Scope, Receive, Send], Awaitable[None]],
    ) -> None:
        """Answer a request `route` matched, or hand it to `stack` (the app's middleware) with its body replayed."""
        body, more, refusal = b"", False, None
        if route.body_limit is not None:
            body, more, refusal = await read_upto(scope, receive, route.body_limit)
        if refusal is None:
            try:
                write = route.write
                out = route.answer(scope, body) if write is None else await write(scope, body)
            except Exception:  # the stack answers it again and words the error
                out = None
            if out is not None:
                await route.respond(send, out, self.plain.headers)
                return
        await stack(scope, _replay(body, more, receive), send)


def _no_answer(scope: Scope, body: bytes) -> bytes | None:
    """The `answer` of a writing route, which is never called: its `write` answers."""
    raise AssertionError("a writing AsgiRoute answers with its write")  # pragma: no cover


def _replay(body: bytes, more: bool, receive: Receive) -> Receive:
    """`receive` with what was read of the body given back first, as one message."""
    given = False

    async def again() -> Message:
        nonlocal given
        if given:
            return await receive()
        given = True
        return {"type": "http.request", "body": body, "more_body": more}

    return again
