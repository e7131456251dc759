"""The app factory: `create_app(settings)` wires the lexicon, the model and the routes together.

No module-level app and no settings read at import; uvicorn calls `asymface.api.app:factory`.
"""

from __future__ import annotations

import gc
from functools import cache
from pathlib import Path

from fastapi import FastAPI
from fastapi.responses import FileResponse, HTMLResponse
from fastapi.staticfiles import StaticFiles
from starlette.types import Receive, Scope, Send

from .. import __version__, gallery
from ..core.lexicon import build_lexicon
from ..core.retarget import load_profiles
from ..core.samples import PUBLISHED_BETA
from ..hub import open_hub
from ..settings import Settings
from . import avatars, errors, face, faces, flows, head, health, hosts, lexicon, model, openapi, stream
from .auth import Keys
from .fast import AsgiRoute, FastPaths
from .schemas import AvatarFlowRequest, AvatarTarget, FaceRequest, FitRequest, FlowRenderRequest, FpaFace

DESCRIPTION = """Asymmetric facial expressions from Valence-Arousal-Dominance, after Ahn, Gobron, Thalmann
and Boulic (EPFL). An emotion (a keyword or a VAD point) per face side becomes 12 Facial Part Actions
per side. Every error has the body `{"error": code, "detail": message}`."""


STATIC = Path(__file__).resolve().parent.parent / "static"


async def editor() -> FileResponse:
    """The face editor (a static page using the JS client)."""
    return FileResponse(STATIC / "index.html", media_type="text/html")


@cache
def _gallery_html() -> str:
    return gallery.comparison_html()


def gallery_page() -> HTMLResponse:
    """Table 1's faces beside the model's: the page `make gallery` writes to docs/gallery/table1.html.

    A plain def, so the one build (~0.1 s, then cached: the page depends on nothing but the code) runs in
    the thread pool, off the event loop."""
    return HTMLResponse(_gallery_html())


class Asymface(FastAPI):
    """FastAPI, with the hot routes answered ahead of its middleware when that changes nothing (api/fast.py)."""

    fast: FastPaths | None = None

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if self.fast is not None and scope["type"] == "http":
            route = self.fast.route(scope)
            if route is not None:
                await self.fast.serve(route, scope, receive, send, super().__call__)
                return
        await super().__call__(scope, receive, send)


def create_app(settings: Settings) -> FastAPI:
    lex = build_lexicon(settings.lexicons)
    profiles = load_profiles(Path(settings.profiles_dir) if settings.profiles_dir else None)
    beta = PUBLISHED_BETA
    keys = Keys.parse(settings.api_keys.get_secret_value())
    hub = open_hub(
        beta,
        redis_url=settings.redis_url.get_secret_value(),
        prefix=settings.redis_prefix,
        ttl_s=settings.avatar_ttl_s,
        max_avatars=settings.max_avatars,
        reconnect_max_s=settings.hub_reconnect_max_s,
    )
    streams = stream.Streams()
    app = Asymface(
        title="asymface",
        version=__version__,
        description=DESCRIPTION,
        generate_unique_id_function=openapi.operation_id,
        openapi_url="/openapi.json",
        docs_url=None,  # /docs and /redoc with their assets served from here: openapi.install_docs
        redoc_url=None,
        lifespan=avatars.lifespan(hub),
    )
    app.state.settings = settings
    app.state.lexicon = lex
    app.state.hub = hub
    routers = [
        face.router(lex, beta, settings.max_body_bytes, profiles),
        faces.router(lex, beta, settings, profiles),
        lexicon.router(lex, settings.keyword_limit_max),
        model.router(beta, settings.max_fit_body_bytes),
        health.router(hub, streams),
        avatars.router(hub, lex, settings, keys, profiles),
        flows.router(lex, beta, settings, profiles),
        stream.router(hub, lex, settings, keys, streams, profiles),
    ]
    # Not include_router: FastAPI 0.168 wraps each included router in an _IncludedRouter whose matching costs
    # more per request than the whole face computation (measured in bench/README.md). The routes go in front,
    # ahead of /openapi.json and /docs.
    app.router.routes[0:0] = [route for router in routers for route in router.routes]
    errors.install(app, [route for router in routers for route in router.routes])
    openapi.install(app, [FaceRequest, FpaFace, FitRequest, AvatarTarget, AvatarFlowRequest, FlowRenderRequest])
    openapi.install_docs(app)
    # The face editor at /, its assets and the JS client under /static (a mount at / would shadow 404s/405s).
    app.add_middleware(stream.RawSend)  # user middleware passes send on as is; the exception layer wraps it
    app.add_middleware(head.HeadAsGet)  # HEAD on every GET route, the fast paths and /static included
    app.mount("/static", StaticFiles(directory=STATIC), name="static")
    app.add_api_route("/", editor, include_in_schema=False, response_class=FileResponse)
    app.add_api_route("/gallery", gallery_page, include_in_schema=False, response_class=HTMLResponse)
    hosts.install(app, settings)  # Host and Origin checks (DNS rebinding), CORS when origins are listed
    if settings.fast_paths:
        app.fast = FastPaths([r for r in app.router.routes if isinstance(r, AsgiRoute)], hosts.Plain(settings))
    return app


def factory() -> FastAPI:
    """For `uvicorn --factory asymface.api.app:factory`: settings from the environment.

    The objects made at start (the lexicon, the profiles, the routes: hundreds of thousands with a real
    lexicon) are frozen out of the cyclic collector: a full collection then scans only what requests and
    streams made since, instead of holding the GIL for tens of ms over everything, every thread included.

    The collector's thresholds are GC_THRESHOLDS, not Python's (700, 10, 10): a bulk write of 20,000 avatars
    allocates ~200,000 containers, which at 700 set off ~300 young and ~30 middle collections, each scanning
    what two such writes in flight hold (measured: 15% of a bulk write's CPU with two in flight). A young
    collection of 20,000 objects takes well under a millisecond, which no stream's frame notices.
    """
    app = create_app(Settings())
    gc.collect()
    gc.freeze()
    gc.set_threshold(*GC_THRESHOLDS)
    return app


#: gc.set_threshold in factory(): allocations between young collections, young collections per middle one,
#: middle collections per full one (which Python runs only when it would scan 25% more than the last one did).
GC_THRESHOLDS = (20_000, 20, 20)
