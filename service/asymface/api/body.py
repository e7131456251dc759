"""Reading JSON request bodies: a size limit, then one pydantic-core parse (no json.loads round trip).

Routes take the raw `Request` and call `parse`; their schema reaches the OpenAPI spec via `json_body`.
"""

from __future__ import annotations

from typing import Any, TypeVar

from fastapi import Request
from pydantic import BaseModel
from starlette.types import Receive, Scope

from .errors import BodyTooLarge

M = TypeVar("M", bound=BaseModel)


async def read(request: Request, limit: int) -> bytes:
    """The request body, refused past `limit` bytes (declared or streamed) with BodyTooLarge."""
    return await receive_body(request.scope, request.receive, limit)


async def parse(request: Request, model: type[M], limit: int) -> M:
    """The body validated as `model`; pydantic's ValidationError (JSON or schema) goes to the error table."""
    return model.model_validate_json(await read(request, limit))


async def receive_body(scope: Scope, receive: Receive, limit: int) -> bytes:
    """`read` for a plain ASGI endpoint: the declared length checked first, then the same limit while reading."""
    body, _, refusal = await read_upto(scope, receive, limit)
    if refusal is not None:
        raise BodyTooLarge(refusal)
    return body


async def read_upto(scope: Scope, receive: Receive, limit: int) -> tuple[bytes, bool, str | None]:
    """(body, more, refusal): the body when it is within `limit` bytes (refusal None); else what was read of it,
    whether more follows, and why it is refused (a declared Content-Length over the limit, nothing read then; or
    more than `limit` bytes sent). The one reading of a body's limit, for receive_body and api/fast.py."""
    for name, value in scope["headers"]:
        if name == b"content-length":
            if value.isdigit() and int(value) > limit:
                return b"", True, f"the request body is {value.decode()} bytes; the limit is {limit}"
            break
    chunks: list[bytes] = []
    size = 0
    while True:
        message = await receive()
        chunk = message.get("body", b"")
        chunks.append(chunk)
        size += len(chunk)
        more = bool(message.get("more_body", False))
        if size > limit or not more:
            body = chunks[0] if len(chunks) == 1 else b"".join(chunks)
            return body, more, None if size <= limit else f"the request body is over the limit of {limit} bytes"


def json_body(model: type[BaseModel]) -> dict[str, Any]:
    """`openapi_extra` documenting a body read by `parse` (its schema is added in openapi.py)."""
    ref = {"$ref": f"#/components/schemas/{model.__name__}"}
    return {"requestBody": {"required": True, "content": {"application/json": {"schema": ref}}}}
