"""The service's settings: one pydantic-settings class, every field with a default, env prefix ASYMFACE_.

Nothing is read at import time: `Settings()` reads the environment when the CLI or a test builds one,
and the app receives it through `create_app(settings)`.
"""

from __future__ import annotations

import ipaddress
import re
from typing import Any, Literal

from pydantic import Field, SecretStr, field_validator
from pydantic_settings import BaseSettings, SettingsConfigDict

LogLevel = Literal["critical", "error", "warning", "info", "debug", "trace"]

# A DNS name (or a `*.` suffix pattern) or an IPv4 address: letters, digits, `-`, `_` and dots.
_HOST_NAME = re.compile(r"(\*\.)?[a-z0-9_-]+(\.[a-z0-9_-]+)*\.?")
# What a browser sends as Origin: scheme://host[:port], lowercase, no path (RFC 6454 serialization).
_ORIGIN = re.compile(
    r"(?P<scheme>[a-z][a-z0-9+.-]*)://(?P<host>\[[0-9a-f:.]+\]|[a-z0-9_.-]+)(?::(?P<port>[0-9]{1,5}))?"
)
_DEFAULT_PORTS = {"http": "80", "https": "443", "ws": "80", "wss": "443"}


def host_name(text: str) -> str:
    """`text` as a Host header names it, for comparison: lowercase, IPv6 in brackets, no port.

    ValueError (for the settings' message) when it is not a host name or address (a URL, a path, spaces...).
    """
    text = text.strip().lower()
    if text.startswith("["):
        address, bracket, _ = text[1:].partition("]")
    elif text.count(":") > 1:  # a bare IPv6 address; a port needs the brackets
        address, bracket = text, "]"
    else:
        name, colon, port = text.partition(":")
        if not _HOST_NAME.fullmatch(name) or (colon and not port.isdigit()):
            raise ValueError(f"{text!r} is not a host name or address (no scheme, no path: `app.example`, `10.0.0.2`)")
        return name
    try:
        if not bracket:
            raise ValueError(text)
        return f"[{ipaddress.IPv6Address(address).compressed}]"
    except ValueError:
        raise ValueError(f"{text!r} is not a valid IPv6 address") from None


def _comma_list(value: Any, item: Any) -> Any:
    """A comma-separated setting normalized item by item; `*` alone stands for any."""
    if not isinstance(value, str):
        return value
    items = [part.strip() for part in value.split(",") if part.strip()]
    if "*" in items:
        return "*"
    return ",".join(dict.fromkeys(item(part) for part in items))


def _origin(text: str) -> str:
    match = _ORIGIN.fullmatch(text.lower().removesuffix("/"))
    if match is None:
        raise ValueError(f"{text!r} is not an origin (scheme://host[:port], no path: `https://app.example:5173`)")
    scheme, host, port = match["scheme"], match["host"], match["port"]
    # Browsers leave the scheme's default port out of Origin; so must the list, or it would never match.
    return f"{scheme}://{host}" if port in (None, _DEFAULT_PORTS.get(scheme)) else f"{scheme}://{host}:{port}"


class Settings(BaseSettings):
    model_config = SettingsConfigDict(env_prefix="ASYMFACE_", extra="ignore", frozen=True)

    host: str = Field("127.0.0.1", description="Address to bind. Loopback unless told otherwise.")
    port: int = Field(8000, ge=0, le=65535, description="TCP port to bind.")
    workers: int = Field(1, ge=1, le=64, description="uvicorn worker processes.")
    log_level: LogLevel = Field("info", description="uvicorn log level.")
    access_log: bool = Field(False, description="Log every request (off: it costs ~10% throughput).")
    lexicons: str = Field("", description="Extra lexicons, comma-separated `format:path`; earlier wins.")
    max_body_bytes: int = Field(65536, ge=1024, description="Largest request body accepted (413 above).")
    max_fit_body_bytes: int = Field(1 << 20, ge=1024, description="Largest body of POST /v1/model/fit.")
    profiles_dir: str = Field("", description="A directory of retargeting profiles (*.json) overriding built-ins.")
    keyword_limit_max: int = Field(1000, ge=1, description="Largest `limit` of GET /v1/keywords.")

    # Flows and live avatars.
    max_keyframes: int = Field(1000, ge=1, le=100_000, description="Most keyframes (or clips) in one flow track.")
    max_flow_seconds: float = Field(3600.0, gt=0, le=86400, description="Latest key time of a flow, seconds.")
    max_flow_body_bytes: int = Field(1 << 20, ge=1024, description="Largest body of the flow routes.")
    max_render_frames: int = Field(36_000, ge=1, description="Most frames one POST /v1/flows/render may bake.")
    avatar_ttl_s: float = Field(3600.0, gt=0, description="An avatar expires this long after its last write.")
    max_avatars: int = Field(100_000, ge=1, description="Most live avatars an instance holds (409 above).")
    api_keys: SecretStr = Field(
        SecretStr(""),
        description="Comma-separated `read:KEY` / `write:KEY`; empty: no keys needed. Write keys also read.",
    )
    redis_url: SecretStr = Field(SecretStr(""), description="Redis for avatar state across instances; empty: memory.")
    redis_prefix: str = Field("asymface", min_length=1, description="Prefix of the Redis keys and channel.")
    hub_reconnect_max_s: float = Field(5.0, gt=0, le=300, description="Longest wait between Redis reconnects.")
    ws_deflate: bool = Field(False, description="Offer permessage-deflate on WebSockets (costs ~2.8x CPU per frame).")
    ws_max_connections: int = Field(2000, ge=1, description="Most concurrent /v1/stream connections (1013 above).")
    ws_max_subscriptions: int = Field(100_000, ge=1, description="Most avatars one stream connection subscribes to.")
    ws_max_message_bytes: int = Field(1 << 20, ge=1024, description="Largest client message on /v1/stream (1009).")
    ws_idle_timeout_s: float = Field(60.0, gt=0, description="Close a stream with nothing subscribed after this.")
    ws_messages_per_s: float = Field(50.0, gt=0, description="Sustained client messages per second (1008 above).")
    ws_message_burst: int = Field(200, ge=1, description="Client messages allowed in a burst above that rate.")
    ws_send_timeout_s: float = Field(
        10.0, gt=0, description="Close a stream (1008) whose client has not accepted a frame for this long."
    )
    ws_hello_timeout_s: float = Field(5.0, gt=0, description="Close a stream (1008) that sent no valid hello by then.")

    # Isolation: heavy work off the event loop, hosts and origins, connection limits.
    render_workers: int = Field(1, ge=1, le=16, description="Threads baking POST /v1/flows/render off the event loop.")
    render_queue: int = Field(4, ge=0, le=1000, description="Renders that may wait for a thread (503 busy above).")
    stream_workers: int = Field(1, ge=1, le=16, description="Threads building the frames of large stream sessions.")
    allowed_hosts: str = Field(
        "",
        description="Comma-separated Host names served (ports ignored; `*`: any); empty: localhost, 127.0.0.1, "
        "[::1] and ASYMFACE_HOST when it is a name or a specific address.",
    )
    cors_origins: str = Field(
        "", description="Comma-separated browser origins allowed to call the API and open streams (`*`: any)."
    )
    fast_paths: bool = Field(
        True,
        description="Answer POST/GET /v1/face and GET/PUT /v1/avatars/{id} ahead of the middleware stack when it "
        "would not change the answer; false: every request through it (e.g. for OpenTelemetry tracing).",
    )
    limit_concurrency: int = Field(
        0, ge=0, description="uvicorn's limit_concurrency: connections plus tasks before 503s (0: no limit)."
    )

    # Batches: many faces in one request, many avatars in one write.
    max_batch_faces: int = Field(10_000, ge=1, le=1_000_000, description="Most faces in one POST /v1/faces.")
    max_batch_body_bytes: int = Field(
        16 << 20, ge=1024, description="Largest body of POST /v1/faces and PUT /v1/avatars (413 above)."
    )
    max_bulk_avatars: int = Field(100_000, ge=1, description="Most avatars in one PUT /v1/avatars.")

    @field_validator("log_level", mode="before")
    @classmethod
    def _lowercase_log_level(cls, value: Any) -> Any:
        # uvicorn's own levels are lowercase; ASYMFACE_LOG_LEVEL=DEBUG is what people type.
        return value.strip().lower() if isinstance(value, str) else value

    @field_validator("allowed_hosts", mode="before")
    @classmethod
    def _normalize_hosts(cls, value: Any) -> Any:
        # Normalized once here (lowercase, brackets, no ports) so that each request costs one set lookup.
        return _comma_list(value, host_name)

    @field_validator("cors_origins", mode="before")
    @classmethod
    def _normalize_origins(cls, value: Any) -> Any:
        return _comma_list(value, _origin)
