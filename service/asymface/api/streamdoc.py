"""The stream protocol document: openapi/stream.schema.json, generated from the wire models and engine tables.

`python -m asymface.api.streamdoc [path]` rewrites the committed file; a test fails when it drifts.
"""

from __future__ import annotations

import json
import struct
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from pydantic import TypeAdapter

from ..settings import Settings
from ..stream.frames import FLOATS_PER_AVATAR, HEADER, HEADER_FIELDS, RECORD, RECORD_FIELDS
from ..stream.protocol import CLOSE_CODES, MAX_FPS, PROTOCOL_VERSION
from .messages import ClientMessage, ServerMessage

DEFAULT_PATH = Path("openapi/stream.schema.json")


def protocol_document() -> dict[str, Any]:
    """The stream protocol as one JSON Schema (2020-12) document, from the wire models and engine tables."""
    defs: dict[str, Any] = {}
    roots = {}
    for name, adapter in (("ClientMessage", TypeAdapter(ClientMessage)), ("ServerMessage", TypeAdapter(ServerMessage))):
        schema = adapter.json_schema(ref_template="#/$defs/{model}")
        defs.update(schema.pop("$defs", {}))
        roots[name] = schema
    defs.update(roots)
    defaults = Settings.model_fields
    return {
        "$schema": "https://json-schema.org/draft/2020-12/schema",
        "$id": "https://asymface.invalid/stream.schema.json",
        "title": f"asymface stream protocol, version {PROTOCOL_VERSION}",
        "description": (
            "WebSocket /v1/stream. Client messages are JSON text objects with a `type` (ClientMessage); "
            "the server sends JSON text (ServerMessage) and, with encoding binary, frames in the layout of "
            "x-binary-frame. A bad message gets an `error` message and the session stays open; the close "
            "codes of x-close-codes end it. See docs/streaming.md."
        ),
        "x-endpoint": "/v1/stream",
        "x-limits": {
            "max_fps": MAX_FPS,
            "max_message_bytes": defaults["ws_max_message_bytes"].default,
            "max_subscriptions": defaults["ws_max_subscriptions"].default,
            "idle_timeout_s": defaults["ws_idle_timeout_s"].default,
            "messages_per_s": defaults["ws_messages_per_s"].default,
            "message_burst": defaults["ws_message_burst"].default,
            "max_connections": defaults["ws_max_connections"].default,
        },
        "x-binary-frame": {
            "byte_order": "little-endian",
            "header_bytes": HEADER.size,
            "header": _layout(HEADER_FIELDS, HEADER.format),
            "record_bytes": RECORD.itemsize,
            "record": [
                {"name": name, "offset": RECORD_FIELD_OFFSETS[name], "type": kind, "description": text}
                for name, kind, text in RECORD_FIELDS
            ],
            "floats_per_avatar": FLOATS_PER_AVATAR,
        },
        "x-close-codes": {str(code): text for code, text in sorted(CLOSE_CODES.items())},
        "oneOf": [{"$ref": "#/$defs/ClientMessage"}, {"$ref": "#/$defs/ServerMessage"}],
        "$defs": dict(sorted(defs.items())),
    }


RECORD_FIELD_OFFSETS = {name: field[1] for name, field in (RECORD.fields or {}).items()}
_STRUCT_TYPES = {"2s": "bytes[2]", "B": "u8", "H": "u16", "I": "u32", "d": "f64"}


def _layout(fields: Sequence[tuple[str, str, str]], fmt: str) -> list[dict[str, Any]]:
    out, offset = [], 0
    for name, code, text in fields:
        out.append({"name": name, "offset": offset, "type": _STRUCT_TYPES[code], "description": text})
        offset += struct.calcsize("<" + code)
    assert offset == struct.calcsize(fmt)
    return out


def export() -> str:
    return json.dumps(protocol_document(), indent=2, sort_keys=True, ensure_ascii=False) + "\n"


def main(argv: Sequence[str] = ()) -> int:
    path = Path(argv[0]) if argv else DEFAULT_PATH
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(export(), encoding="utf-8")
    print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
