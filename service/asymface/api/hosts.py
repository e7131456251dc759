"""Which Host names and browser origins the service answers: the guard against DNS rebinding, and CORS.

One pure-ASGI middleware in front of every request, the hot paths included: a header scan and a set lookup.
Parsing the settings happens once (settings.py normalizes them); nothing here allocates on the way through.
CORS itself is Starlette's CORSMiddleware, whose refused preflights answer the one error body here.
"""

from __future__ import annotations

import reprlib
from collections.abc import Sequence

from fastapi import FastAPI
from starlette.datastructures import Headers
from starlette.middleware.cors import CORSMiddleware
from starlette.responses import Response
from starlette.types import ASGIApp, Receive, Scope, Send

from ..core.errors import AsymfaceError
from ..settings import Settings, host_name
from .auth import Forbidden
from .errors import error_response, status_of

__all__ = [
    "Cors",
    "DisallowedHost",
    "DisallowedOrigin",
    "DisallowedPreflight",
    "HostGuard",
    "Plain",
    "allowed_hosts",
    "allowed_origins",
    "cors_on",
    "install",
]

#: Served when ASYMFACE_ALLOWED_HOSTS is empty, with ASYMFACE_HOST when it names one host.
LOOPBACK_HOSTS = ("localhost", "127.0.0.1", "[::1]")
#: ASYMFACE_HOST values (normalized) that bind every interface and so name no host of their own.
ANY_ADDRESS = ("0.0.0.0", "[::]")

CORS_METHODS = ("GET", "PUT", "POST", "DELETE", "HEAD", "OPTIONS")
#: Request headers a cross-origin script may send (Accept and Content-Type are safelisted by Starlette anyway).
CORS_HEADERS = ("Authorization", "X-API-Key", "Content-Type")
#: Response headers a cross-origin script may read: the binary flow render's (api/flows.py), 503's Retry-After
#: (the JS client backs off by it) and 401's WWW-Authenticate.
EXPOSED_HEADERS = (
    "X-Asymface-Frames",
    "X-Asymface-Fps",
    "X-Asymface-Start",
    "X-Asymface-Faces",
    "Retry-After",
    "WWW-Authenticate",
)

_SEEN_MAX = 1024
_SEEN_LENGTH = 128

_repr = reprlib.Repr()
_repr.maxstring = 80  # a Host or Origin header is the client's text: bounded before it goes into a message


class DisallowedHost(AsymfaceError):
    """A request whose Host names no host served here (400): DNS rebinding, or ASYMFACE_ALLOWED_HOSTS lacks it."""

    code = "disallowed_host"

    def __init__(self, host: str | None) -> None:
        self.host = host
        super().__init__(
            "the request has no Host header"
            if host is None
            else f"host {_repr.repr(host)} is not served here (ASYMFACE_ALLOWED_HOSTS)"
        )


class DisallowedOrigin(Forbidden):
    """A browser's WebSocket from an origin neither the service's own nor in ASYMFACE_CORS_ORIGINS (403)."""

    code = "disallowed_origin"

    def __init__(self, origin: str) -> None:
        self.origin = origin
        super().__init__(f"origin {_repr.repr(origin)} may not open streams here (ASYMFACE_CORS_ORIGINS)")


class DisallowedPreflight(AsymfaceError):
    """A CORS preflight asking for an origin, method or request header not allowed here (400); the browser then
    refuses to send the call itself. `reasons` name each refused value and what is allowed instead."""

    code = "disallowed_cors"

    def __init__(self, origin: str, reasons: Sequence[str]) -> None:
        self.origin = origin
        self.reasons = tuple(reasons)
        super().__init__("CORS preflight refused: " + "; ".join(self.reasons))


def refused_origin(origin: str) -> str:
    return f"origin {_repr.repr(origin)} is not allowed (ASYMFACE_CORS_ORIGINS)"


class Cors(CORSMiddleware):
    """Starlette's CORSMiddleware, except that a refused preflight answers the one error body naming what was
    refused (Starlette's own answer is a plain-text `Disallowed CORS origin, method`). Starlette decides; this
    only says why, from the same attributes Starlette checked, and keeps the headers Starlette sent."""

    def preflight_response(self, request_headers: Headers) -> Response:
        response = super().preflight_response(request_headers)
        if response.status_code != 400:
            return response
        error = DisallowedPreflight(request_headers["origin"], self.refusals(request_headers))
        headers = {k: v for k, v in response.headers.items() if k not in ("content-length", "content-type")}
        if not error.reasons:  # a refusal this class does not know (a newer Starlette): its own words
            error = DisallowedPreflight(error.origin, [bytes(response.body).decode("latin-1")])
        return error_response(status_of(error), error.code, error.detail, headers=headers)

    def refusals(self, request_headers: Headers) -> list[str]:
        """What Starlette's preflight_response refuses, said with the values (each bounded) and what is allowed."""
        reasons = []
        origin = request_headers["origin"]
        if not self.is_allowed_origin(origin=origin):
            reasons.append(refused_origin(origin))
        method = request_headers["access-control-request-method"]
        if method not in self.allow_methods:
            reasons.append(f"method {_repr.repr(method)} is not allowed (allowed: {', '.join(self.allow_methods)})")
        requested = request_headers.get("access-control-request-headers")
        if requested is not None and not self.allow_all_headers:
            refused = [h.strip() for h in requested.lower().split(",") if h.strip() not in self.allow_headers]
            if refused:
                reasons.append(
                    f"request headers {_repr.repr(refused)} are not allowed (allowed: {', '.join(self.allow_headers)})"
                )
        if "access-control-request-private-network" in request_headers and not self.allow_private_network:
            reasons.append("private network access is not allowed")
        return reasons


def allowed_hosts(settings: Settings) -> frozenset[str] | None:
    """The Host names served (lowercase, IPv6 in brackets, no ports, `*.` suffix patterns kept); None: any."""
    names = [name for name in settings.allowed_hosts.split(",") if name]
    if names == ["*"]:
        return None
    if not names:
        names = list(LOOPBACK_HOSTS)
        try:
            bound = host_name(settings.host)
        except ValueError:
            bound = ""  # not a host a browser could name (uvicorn will say what is wrong with it)
        if bound and bound not in ANY_ADDRESS:
            names.append(bound)
    return frozenset(names)


def allowed_origins(settings: Settings) -> frozenset[str] | None:
    """The browser origins allowed besides the service's own (settings.py normalized them); None: any."""
    origins = frozenset(origin for origin in settings.cors_origins.split(",") if origin)
    return None if "*" in origins else origins


class HostGuard:
    """Refuses (400) a request or handshake whose Host is not served, and (403) a browser's WebSocket handshake
    from another origin; anything else goes through untouched.

    `hosts` None: any host; `origins` None: any origin. A WebSocket without an Origin header (not a browser) is
    accepted, as is one whose Origin names the Host it was sent to (the face editor at / opening /v1/stream).
    With no origins listed there is no CORS middleware behind it: a CORS preflight (OPTIONS with Origin and
    Access-Control-Request-Method) is then refused here (400 disallowed_cors), as Cors refuses an unlisted origin,
    instead of reaching the routes as a 405.
    """

    def __init__(self, app: ASGIApp, hosts: frozenset[str] | None, origins: frozenset[str] | None) -> None:
        self.app = app
        # Header values are bytes; compare bytes, so that the way through decodes nothing.
        self.hosts = None if hosts is None else frozenset(h.encode("ascii") for h in hosts if not h.startswith("*"))
        self.suffixes = tuple(h[1:].encode("ascii") for h in hosts or () if h.startswith("*."))
        self.origins = None if origins is None else frozenset(o.encode("ascii") for o in origins)
        self.preflights = origins is not None and not origins  # no CORS middleware: the guard refuses preflights
        # Host header values already found served, port and case as sent ("127.0.0.1:8000"): the way through is
        # one set lookup. Bounded in count and length, since a client picks the port and the case (and the port
        # is not parsed); a refused value is never kept.
        self.seen: set[bytes] = set()

    def served(self, host: bytes) -> bool:
        """Whether a Host header value names a host served here (the port ignored, any case)."""
        hosts = self.hosts
        if hosts is None or host in self.seen:
            return True
        # The port goes: after `]` for an IPv6 literal, else after the first colon.
        name = (host[: host.find(b"]") + 1] if host[:1] == b"[" else host.partition(b":")[0]).lower()
        if name in hosts or (self.suffixes and name.endswith(self.suffixes)):
            if len(self.seen) < _SEEN_MAX and len(host) <= _SEEN_LENGTH:
                self.seen.add(host)
            return True
        return False

    def http_refusal(self, scope: Scope) -> AsymfaceError | None:
        """Why an HTTP request is refused here, or None: it goes through."""
        if self.hosts is not None:
            for key, value in scope["headers"]:
                if key == b"host":
                    if value not in self.seen and not self.served(value):
                        return DisallowedHost(value.decode("latin-1"))
                    break
            else:
                return DisallowedHost(None)
        if self.preflights and scope["method"] == "OPTIONS":
            return self.preflight(scope["headers"])
        return None

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        kind = scope["type"]
        error: AsymfaceError | None = None
        if kind == "http":
            error = self.http_refusal(scope)
        elif kind == "websocket":
            host = origin = None
            for key, value in scope["headers"]:
                if key == b"host":
                    host = value
                elif key == b"origin":
                    origin = value
            if self.hosts is not None and (host is None or not self.served(host)):
                error = DisallowedHost(None if host is None else host.decode("latin-1"))
            elif origin is not None and not self.origin_allowed(origin, host):
                error = DisallowedOrigin(origin.decode("latin-1"))
        if error is None:
            await self.app(scope, receive, send)
        else:
            await self.refuse(scope, receive, send, error)

    @staticmethod
    def preflight(headers: Sequence[tuple[bytes, bytes]]) -> DisallowedPreflight | None:
        """The refusal of a CORS preflight (any origin: none is listed), or None for a plain OPTIONS."""
        origin = method = None
        for key, value in headers:
            if key == b"origin":
                origin = value
            elif key == b"access-control-request-method":
                method = value
        if origin is None or method is None:
            return None
        return DisallowedPreflight(origin.decode("latin-1"), [refused_origin(origin.decode("latin-1"))])

    def origin_allowed(self, origin: bytes, host: bytes | None) -> bool:
        if self.origins is None or origin in self.origins:
            return True
        # Same origin: the Origin's host[:port] is the Host header (browsers leave default ports out of both).
        return host is not None and origin.partition(b"://")[2].lower() == host.lower()

    @staticmethod
    async def refuse(scope: Scope, receive: Receive, send: Send, error: AsymfaceError) -> None:
        response = error_response(status_of(error), error.code, error.detail)
        if scope["type"] == "websocket":
            await receive()  # websocket.connect: the handshake is answered, never accepted
            if "websocket.http.response" not in (scope.get("extensions") or {}):
                # No denial responses on this server: closing before accepting makes it answer a bare 403.
                await send({"type": "websocket.close", "code": 1008})
                return
        await response(scope, receive, send)


def cors_on(origins: frozenset[str] | None) -> bool:
    """Whether install() puts CORS in: any origin (None) or a listed one; with none listed, the guard refuses."""
    return origins is None or bool(origins)


class Plain:
    """Whether an HTTP request passes the HostGuard and CORS untouched but for `headers` (fast.FastPaths skips
    them for those): a served Host, and no Origin header when CORS is on. Starlette's CORSMiddleware answers a
    preflight itself and adds headers to the answer of a request with an Origin; to one without, it adds
    `Vary: Origin`, which `headers` then holds, for the fast path to send as CORS would."""

    __slots__ = ("cors", "guard", "headers")

    def __init__(self, settings: Settings) -> None:
        hosts, origins = allowed_hosts(settings), allowed_origins(settings)
        self.guard = HostGuard(_unused, hosts, origins)
        self.cors = cors_on(origins)
        self.headers: list[tuple[bytes, bytes]] = [(b"vary", b"Origin")] if self.cors else []

    def __call__(self, scope: Scope) -> bool:
        if self.cors:
            for key, _ in scope["headers"]:
                if key == b"origin":
                    return False
        return self.guard.http_refusal(scope) is None


async def _unused(scope: Scope, receive: Receive, send: Send) -> None:  # pragma: no cover
    raise AssertionError("Plain asks the guard, and never calls through it")


def install(app: FastAPI, settings: Settings) -> None:
    """Add CORS (when ASYMFACE_CORS_ORIGINS lists origins) and, in front of it, the HostGuard (unless both say `*`)."""
    hosts, origins = allowed_hosts(settings), allowed_origins(settings)
    if cors_on(origins):
        app.add_middleware(
            Cors,
            allow_origins=["*"] if origins is None else sorted(origins),
            allow_methods=CORS_METHODS,
            allow_headers=CORS_HEADERS,
            expose_headers=EXPOSED_HEADERS,
        )
    if hosts is not None or origins is not None:
        app.add_middleware(HostGuard, hosts=hosts, origins=origins)  # added last: the outermost, ahead of CORS
