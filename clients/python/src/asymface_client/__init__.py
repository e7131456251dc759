"""asymface-client: the Python client of the asymface HTTP API v1, blocking (`Client`) and async (`AsyncClient`).

The public names are the ones in `__all__`; the modules behind them are private and may move::

    from asymface_client import Client, Edits

    with Client("http://127.0.0.1:8000") as client:
        face = client.face("neutral", "happy", bias=-0.3, right_edits=Edits(weight=0.2))
        print(face.right.fpa[6])  # FPA7, the right lip corner puller

Live avatars and their stream (websockets, the `stream` extra; numpy optional)::

    async with AsyncClient() as client:
        await client.avatar("ada").set("happy", transition_s=1.0)
        async with client.stream(["ada"]) as frames:
            async for frame in frames:
                left, right = frame.avatars["ada"]  # (2, 12) float32 with numpy
"""

from ._avatars import AsyncAvatar, AsyncAvatars, Avatar, Avatars
from ._client import AsyncClient, Client, stream_url
from ._errors import (
    AsymfaceError,
    InvalidRequest,
    ServerError,
    ServiceUnavailable,
    StreamClosed,
    TimedOut,
    TransportError,
    UnexpectedResponse,
    UnknownKeyword,
    UnknownTarget,
)
from ._models import (
    AvatarFace,
    AvatarList,
    AvatarSummary,
    AvatarWrite,
    Beta,
    Edits,
    Face,
    FitResult,
    FlowRender,
    Frame,
    Health,
    Keyword,
    Model,
    Output,
    Part,
    Pole,
    Poles,
    Regions,
    RenderedSide,
    Sample,
    Side,
)
from ._retry import Retry
from ._streams import AsyncStream, Stream
from ._version import __version__

__all__ = [
    "AsymfaceError",
    "AsyncAvatar",
    "AsyncAvatars",
    "AsyncClient",
    "AsyncStream",
    "Avatar",
    "AvatarFace",
    "AvatarList",
    "AvatarSummary",
    "AvatarWrite",
    "Avatars",
    "Beta",
    "Client",
    "Edits",
    "Face",
    "FitResult",
    "FlowRender",
    "Frame",
    "Health",
    "InvalidRequest",
    "Keyword",
    "Model",
    "Output",
    "Part",
    "Pole",
    "Poles",
    "Regions",
    "RenderedSide",
    "Retry",
    "Sample",
    "ServerError",
    "ServiceUnavailable",
    "Side",
    "Stream",
    "StreamClosed",
    "TimedOut",
    "TransportError",
    "UnexpectedResponse",
    "UnknownKeyword",
    "UnknownTarget",
    "__version__",
    "stream_url",
]

# Reprs and tracebacks show `asymface_client.UnknownKeyword`, not the private module (httpx does the same).
for _name in __all__:
    if not _name.startswith("__"):
        globals()[_name].__module__ = "asymface_client"
del _name
