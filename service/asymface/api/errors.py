"""Errors -> HTTP: the one table of status codes and the one error body, for every route.

The core raises `AsymfaceError` leaves; FastAPI and pydantic raise their own. Every one of them leaves
here as `{"error": code, "detail": message}` with a 4xx status; only a bug is a 500.
"""

from __future__ import annotations

import logging
from collections.abc import Mapping, Sequence
from typing import Any

import orjson
from fastapi import FastAPI, Request
from fastapi.exceptions import RequestValidationError
from pydantic import ValidationError
from starlette.exceptions import HTTPException as StarletteHTTPException
from starlette.responses import Response
from starlette.routing import BaseRoute, Route

from ..core.errors import (
    AsymfaceError,
    DegenerateSamples,
    InvalidInput,
    LexiconError,
    UnknownKeyword,
    UnknownTarget,
    shown,
)
from ..hub.base import HubUnavailable
from ..stream.crowd import TooManyAvatars, UnknownAvatar
from .auth import Forbidden, Unauthorized
from .offload import Busy

log = logging.getLogger("asymface.api")


class BodyTooLarge(AsymfaceError):
    code = "body_too_large"


class InvalidJson(AsymfaceError):
    code = "invalid_json"


class InvalidRequest(AsymfaceError):
    """A request that fails schema validation; `detail` names the field and the value."""

    code = "invalid_request"


#: Most specific class first; the first match wins.
STATUS: tuple[tuple[type[AsymfaceError], int], ...] = (
    (UnknownAvatar, 404),
    (TooManyAvatars, 409),
    (Unauthorized, 401),
    (Forbidden, 403),
    (HubUnavailable, 503),
    (Busy, 503),
    (UnknownKeyword, 404),
    (UnknownTarget, 404),
    (BodyTooLarge, 413),
    (InvalidJson, 400),
    (DegenerateSamples, 422),
    (InvalidRequest, 422),
    (InvalidInput, 422),
    (LexiconError, 422),
    (AsymfaceError, 400),
)

#: 401 says how to authenticate; 503 (the hub is down, or heavy work is queued full) says when to try again.
_STATUS_HEADERS = {401: {"WWW-Authenticate": "Bearer"}, 503: {"Retry-After": "1"}}

_HTTP_CODES = {
    400: "bad_request",
    404: "not_found",
    405: "method_not_allowed",
    406: "not_acceptable",
    413: "body_too_large",
    415: "unsupported_media_type",
}


def status_of(exc: AsymfaceError) -> int:
    return next(status for cls, status in STATUS if isinstance(exc, cls))


def error_response(
    status: int, code: str, detail: str, headers: Mapping[str, str] | None = None, **extra: Any
) -> Response:
    body: dict[str, Any] = {"error": code, "detail": detail}
    body.update({k: v for k, v in extra.items() if v is not None})
    return Response(orjson.dumps(body), status_code=status, media_type="application/json", headers=headers)


def _short(value: Any) -> str:
    return shown(value, 80)


def _location(loc: Sequence[int | str]) -> str:
    out = ""
    for part in loc:
        if isinstance(part, int):
            out += f"[{part}]"
        elif part in ("body",) and not out:
            continue
        else:
            out += f".{part}" if out else str(part)
    return out or "body"


def describe(errors: Sequence[Any]) -> tuple[str, str]:
    """(code, detail) for pydantic/FastAPI error dicts: names each bad field and the value it got."""
    if any(e.get("type") in ("json_invalid", "json_type") for e in errors):
        first = next(e for e in errors if e.get("type") in ("json_invalid", "json_type"))
        return InvalidJson.code, f"the body is not valid JSON: {first.get('msg', '')}".rstrip(": ")
    parts = []
    for e in errors[:5]:
        msg = str(e.get("msg", "invalid")).removeprefix("Value error, ")
        where = _location(e.get("loc", ()))
        if e.get("type") == "missing":
            parts.append(f"{where}: field required")
        elif e.get("type") == "extra_forbidden":
            parts.append(f"{where}: unknown field")
        elif e.get("type") == "value_error":
            parts.append(f"{where}: {msg}")
        else:
            parts.append(f"{where}: {msg[:1].lower() + msg[1:]}, got {_short(e.get('input'))}")
    more = f" (and {len(errors) - 5} more)" if len(errors) > 5 else ""
    return InvalidRequest.code, "; ".join(parts) + more


def validation_response(errors: Sequence[Any]) -> Response:
    code, detail = describe(errors)
    return error_response(400 if code == InvalidJson.code else 422, code, detail)


def install(app: FastAPI, routes: Sequence[BaseRoute]) -> None:
    """Register the handlers that make every error leave with the one body; `routes` feed 405's Allow."""

    async def on_asymface(_: Request, exc: Exception) -> Response:
        assert isinstance(exc, AsymfaceError)
        suggestions = exc.suggestions if isinstance(exc, UnknownKeyword) else None
        status = status_of(exc)
        headers = _STATUS_HEADERS.get(status)
        return error_response(status, exc.code, exc.detail, headers=headers, suggestions=suggestions)

    async def on_validation(_: Request, exc: Exception) -> Response:
        assert isinstance(exc, RequestValidationError | ValidationError)
        return validation_response(exc.errors())

    async def on_http(request: Request, exc: Exception) -> Response:
        assert isinstance(exc, StarletteHTTPException)
        code = _HTTP_CODES.get(exc.status_code, "http_error")
        detail = exc.detail if isinstance(exc.detail, str) else str(exc.detail)
        if exc.status_code in (404, 405):
            detail = f"{detail}: {request.method} {request.url.path}"
            if exc.status_code == 404:
                detail += " (the API lives under /v1; see /docs)"
        headers = exc.headers
        if exc.status_code == 405:
            # Starlette lists only the first route matching the path; one path may have several routes.
            allowed = {
                m
                for route in routes
                if isinstance(route, Route) and route.path_regex.match(request.url.path)
                for m in route.methods or ()
            }
            headers = {"Allow": ", ".join(sorted(allowed))}
        return error_response(exc.status_code, code, detail, headers=headers)

    async def on_bug(request: Request, exc: Exception) -> Response:
        log.exception("unhandled error on %s %s", request.method, request.url.path, exc_info=exc)
        return error_response(500, "internal_error", "internal server error; it has been logged")

    app.add_exception_handler(AsymfaceError, on_asymface)
    app.add_exception_handler(RequestValidationError, on_validation)
    app.add_exception_handler(ValidationError, on_validation)
    app.add_exception_handler(StarletteHTTPException, on_http)
    app.add_exception_handler(Exception, on_bug)
