"""Stream frames -> `Frame`: the binary layout of protocol version 1 and the JSON frame, decoded.

Pure functions, no I/O; numpy is optional and imported on first use. The layout mirrors the service's
(docs/streaming.md, openapi/stream.schema.json `x-binary-frame`), all little-endian:

    offset size type    field
    0      2    bytes   magic, b"AF"
    2      1    u8      version, 1
    3      1    u8      flags; bit 0: changes_only (the records are only the avatars that moved)
    4      4    u32     seq, the connection's frame number from 0 (wraps at 2**32)
    8      8    f64     t, Unix seconds of the faces
    16     4    u32     count, records that follow
    20     2    u16     floats_per_avatar, 24
    22     2    u16     skipped, ticks dropped since the previous frame (saturates at 65535)
    record (100 bytes): u32 index in the last `subscribed` list, then 24 f32: left FPA1..12, right FPA1..12
"""

from __future__ import annotations

import functools
import struct
from collections.abc import Mapping, Sequence
from types import ModuleType
from typing import TYPE_CHECKING, Any

from ._models import Frame

if TYPE_CHECKING:
    from ._models import SidePair

MAGIC = b"AF"
VERSION = 1
FLOATS_PER_AVATAR = 24
FLAG_CHANGES_ONLY = 0x01
HEADER = struct.Struct("<2sBBIdIHH")
RECORD = struct.Struct("<I24f")
assert HEADER.size == 24 and RECORD.size == 100


@functools.cache
def numpy() -> ModuleType | None:
    """numpy, or None when it is not installed (frames are then tuples)."""
    try:
        import numpy as np
    except ImportError:
        return None
    return np


@functools.cache
def _record_dtype() -> Any:
    np = numpy()
    assert np is not None
    return np.dtype([("index", "<u4"), ("fpa", "<f4", (FLOATS_PER_AVATAR,))])


def _names(index: list[int], ids: Sequence[str]) -> Sequence[str]:
    if len(index) == len(ids) and index == list(range(len(ids))):
        return ids  # a full frame lists the subscription in order: no lookup per avatar
    try:
        return [ids[i] for i in index]
    except IndexError:
        raise ValueError(f"a record names avatar index {max(index)}, the subscription has {len(ids)}") from None


def decode_binary(data: bytes, ids: Sequence[str], *, arrays: bool = True) -> Frame:
    """A binary frame; `ids` is the last `subscribed` list. ValueError when `data` is not a version 1 frame.

    With numpy and `arrays`, each face is a (2, 12) float32 array (a view into one (n, 2, 12) copy of
    the payload); otherwise a pair of 12-tuples of the same float32 values as Python floats.
    """
    if len(data) < HEADER.size:
        raise ValueError(f"a frame has a {HEADER.size}-byte header, got {len(data)} bytes")
    magic, version, flags, seq, t, count, per, skipped = HEADER.unpack_from(data)
    if magic != MAGIC or version != VERSION or per != FLOATS_PER_AVATAR:
        raise ValueError(f"not a version {VERSION} frame: magic {magic!r}, version {version}, {per} floats")
    if len(data) != HEADER.size + count * RECORD.size:
        raise ValueError(f"{count} records need {HEADER.size + count * RECORD.size} bytes, got {len(data)}")
    np = numpy() if arrays else None
    avatars: dict[str, SidePair]
    if np is not None:
        records = np.frombuffer(data, dtype=_record_dtype(), count=count, offset=HEADER.size)
        fpa = records["fpa"].reshape(count, 2, 12).copy()  # contiguous and writable, not a view of the bytes
        avatars = dict(zip(_names(records["index"].tolist(), ids), fpa, strict=True))
    else:
        index: list[int] = []
        faces: list[SidePair] = []
        for record in RECORD.iter_unpack(memoryview(data)[HEADER.size :]):
            index.append(record[0])
            faces.append((record[1:13], record[13:25]))
        avatars = dict(zip(_names(index, ids), faces, strict=True))
    return Frame(seq=seq, t=t, skipped=skipped, avatars=avatars, changes_only=bool(flags & FLAG_CHANGES_ONLY))


def decode_json(doc: Mapping[str, Any], *, arrays: bool = True, changes_only: bool = False) -> Frame:
    """A JSON frame `{type: frame, seq, t, skipped, avatars: {id: {left: [12], right: [12], outputs?}}}`, parsed.

    With numpy and `arrays`, each face is a (2, 12) float64 array; otherwise a pair of 12-tuples.
    `changes_only` says whether `avatars` holds only the avatars that moved (JSON frames carry no flag).
    An avatar's `outputs` (the hello asked for some) are kept as they came, in `Frame.outputs`.
    """
    faces: Mapping[str, Any] = doc["avatars"]
    np = numpy() if arrays else None
    avatars: dict[str, SidePair]
    if np is not None:
        fpa = np.array([(face["left"], face["right"]) for face in faces.values()], dtype=np.float64)
        avatars = dict(zip(faces, fpa.reshape(len(faces), 2, 12), strict=True))
    else:
        avatars = {
            name: (tuple(float(x) for x in face["left"]), tuple(float(x) for x in face["right"]))
            for name, face in faces.items()
        }
    return Frame(
        seq=int(doc["seq"]),
        t=float(doc["t"]),
        skipped=int(doc.get("skipped", 0)),
        avatars=avatars,
        changes_only=changes_only,
        outputs={name: face["outputs"] for name, face in faces.items() if face.get("outputs") is not None},
    )
