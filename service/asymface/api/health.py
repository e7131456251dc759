"""Routes GET /healthz (the process answers) and GET /readyz (it can serve faces and avatars now).

Readiness reads the hub's status and the stream totals; it never calls Redis itself.
"""

from typing import Any

import orjson
from fastapi import APIRouter
from starlette.responses import Response

from .. import __version__
from ..hub.base import Hub
from .openapi import operation_id
from .schemas import Health, Readiness
from .stream import Streams


def router(hub: Hub, streams: Streams) -> APIRouter:
    api = APIRouter(generate_unique_id_function=operation_id, tags=["health"])

    @api.get("/healthz")
    async def healthz() -> Health:
        """Liveness: the process is up and its event loop answers (200 even while Redis is down)."""
        return Health(status="ok", version=__version__)

    responses: dict[int | str, dict[str, Any]] = {
        503: {"model": Readiness, "description": "starting: the avatar state is not loaded yet (Redis not reached)"}
    }

    @api.get("/readyz", response_model=Readiness, responses=responses)
    async def readyz() -> Response:
        """Readiness: 200 ready, 200 degraded (Redis lost: streams go on with the last state, writes get 503), 503
        starting (no avatar state loaded yet)."""
        status = hub.status()
        doc = {
            "status": status.state,
            "hub": {"kind": status.kind, "state": status.state, "avatars": status.avatars, "detail": status.detail},
            "stream": streams.stats(),
        }
        code = 503 if status.state == "starting" else 200
        return Response(orjson.dumps(doc), status_code=code, media_type="application/json")

    return api
