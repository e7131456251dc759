"""Frame encodings of the stream protocol: the little-endian binary frame and the JSON frame.

numpy + orjson + stdlib; pure functions over arrays, no I/O. The layout tables below are the one
source of the binary format: the struct is built from them and the protocol document lists them.

Binary frame, version 1, all little-endian, 24-byte header then `count` records of 100 bytes:

    offset size type    field
    0      2    bytes   magic, b"AF"
    2      1    u8      version, 1
    3      1    u8      flags; bit 0: changes_only (the records are only the avatars that moved)
    4      4    u32     seq, the session's frame number from 0 (wraps at 2**32)
    8      8    f64     t, wall-clock seconds (Unix time) the faces are computed at
    16     4    u32     count, records that follow
    20     2    u16     floats_per_avatar, 24
    22     2    u16     skipped, ticks dropped since the previous frame (saturates at 65535)
    record: u32 index in the subscription, then 24 f32: left FPA1..FPA12, right FPA1..FPA12

The counts and indices are u32 rather than u16 so that one connection can hold 100,000 avatars; the
header is 24 bytes so that records start 8-byte aligned, and each 100-byte record keeps its floats
4-byte aligned, so a client can view the payload as an array without copying.
"""

from __future__ import annotations

import struct
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import orjson

from ..core.decimals import round_decimals

__all__ = [
    "FLAG_CHANGES_ONLY",
    "FLOATS_PER_AVATAR",
    "HEADER",
    "HEADER_FIELDS",
    "MAGIC",
    "RECORD",
    "RECORD_FIELDS",
    "VERSION",
    "BinaryFrame",
    "FullFrames",
    "decode_binary",
    "encode_binary",
    "encode_json",
    "json_avatars",
    "json_frame",
    "json_frame_bytes",
]

MAGIC = b"AF"
VERSION = 1
FLOATS_PER_AVATAR = 24
FLAG_CHANGES_ONLY = 0x01

#: (name, struct code, description) of the header fields, in order.
HEADER_FIELDS: tuple[tuple[str, str, str], ...] = (
    ("magic", "2s", 'b"AF"'),
    ("version", "B", "protocol version, 1"),
    ("flags", "B", "bit 0: changes_only, the records are only the avatars whose face moved"),
    ("seq", "I", "the session's frame number, from 0, wrapping at 2**32"),
    ("t", "d", "wall-clock seconds (Unix time) the faces are computed at"),
    ("count", "I", "number of avatar records that follow"),
    ("floats_per_avatar", "H", "24: left FPA1..FPA12 then right FPA1..FPA12"),
    ("skipped", "H", "ticks dropped since the previous frame because the client or server was late (max 65535)"),
)
HEADER = struct.Struct("<" + "".join(code for _, code, _ in HEADER_FIELDS))
#: (name, numpy dtype, description) of one avatar record.
RECORD_FIELDS: tuple[tuple[str, str, str], ...] = (
    ("index", "<u4", "the avatar's position in the subscription list of the last `subscribed` message"),
    ("fpa", f"<f4[{FLOATS_PER_AVATAR}]", "left FPA1..FPA12, then right FPA1..FPA12"),
)
RECORD = np.dtype([("index", "<u4"), ("fpa", "<f4", (FLOATS_PER_AVATAR,))])
assert HEADER.size == 24 and RECORD.itemsize == 100


@dataclass(frozen=True, eq=False)
class BinaryFrame:
    """A decoded binary frame: index (n,) uint32, fpa (n, 2, 12) float32 (sides left, right)."""

    seq: int
    t: float
    flags: int
    skipped: int
    index: np.ndarray
    fpa: np.ndarray


def encode_binary(seq: int, t: float, index: np.ndarray, fpa: np.ndarray, *, flags: int = 0, skipped: int = 0) -> bytes:
    """One binary frame: index (n,) positions in the subscription, fpa (n, 24) or (n, 2, 12), any float.

    Built in one buffer, header in front.
    """
    data = _buffer(len(index))
    records = _records(data)
    records["index"] = index
    return _finish(data, records, seq, t, fpa, flags, skipped)


class FullFrames:
    """Full binary frames of `count` records (indices 0..count-1) built in one reused buffer.

    A cache for one session's ticks: the buffer and its indices are written once, each frame() then writes
    only the header and the faces and returns them as new bytes (one copy; the buffer is never handed out).
    A session makes a new one when its subscription's size changes. Holds 24 + 100 * count bytes.
    """

    def __init__(self, count: int) -> None:
        self.count = count
        self._data = _buffer(count)
        self._records = _records(self._data)
        self._records["index"] = np.arange(count)
        #: (count, 2, 12) float32, the records' faces (strides 100, 48, 4): stream.pose.faces(..., fpa32=) writes
        #: a crowd's faces straight in here, and frame(seq, t) then encodes them as they are.
        self.fpa: np.ndarray = self._records["fpa"].reshape(count, 2, FLOATS_PER_AVATAR // 2)

    def frame(self, seq: int, t: float, fpa: np.ndarray | None = None, *, skipped: int = 0) -> bytes:
        """The frame of fpa (count, 24) or (count, 2, 12), any float and layout, flags 0; without fpa, the frame
        of the faces written into `self.fpa` since (the previous frame's, if none were)."""
        return _finish(self._data, self._records, seq, t, fpa, 0, skipped)


def _buffer(count: int) -> np.ndarray:
    return np.empty(HEADER.size + count * RECORD.itemsize, dtype=np.uint8)


def _records(data: np.ndarray) -> np.ndarray:
    records: np.ndarray = data[HEADER.size :].view(RECORD)
    return records


def _finish(
    data: np.ndarray, records: np.ndarray, seq: int, t: float, fpa: np.ndarray | None, flags: int, skipped: int
) -> bytes:
    if fpa is not None:
        # One cast-and-copy pass straight into the records, whatever the layout of `fpa` (evaluate's: column-major).
        records["fpa"].reshape(np.shape(fpa))[...] = fpa
    HEADER.pack_into(
        data.data,  # the buffer as a memoryview
        0,
        MAGIC,
        VERSION,
        flags,
        seq & 0xFFFFFFFF,
        t,
        len(records),
        FLOATS_PER_AVATAR,
        min(max(skipped, 0), 0xFFFF),
    )
    return data.tobytes()


def decode_binary(data: bytes) -> BinaryFrame:
    """Parse a binary frame; ValueError when the bytes are not one (magic, version, sizes)."""
    if len(data) < HEADER.size:
        raise ValueError(f"a frame has a {HEADER.size}-byte header, got {len(data)} bytes")
    magic, version, flags, seq, t, count, per, skipped = HEADER.unpack_from(data)
    if magic != MAGIC or version != VERSION or per != FLOATS_PER_AVATAR:
        raise ValueError(f"not a version {VERSION} frame: magic {magic!r}, version {version}, {per} floats")
    if len(data) != HEADER.size + count * RECORD.itemsize:
        raise ValueError(f"{count} records need {HEADER.size + count * RECORD.itemsize} bytes, got {len(data)}")
    records = np.frombuffer(data, dtype=RECORD, count=count, offset=HEADER.size)
    return BinaryFrame(seq, t, flags, skipped, records["index"].copy(), records["fpa"].reshape(count, 2, 12).copy())


#: Avatars per orjson call when json_avatars encodes a large frame (a few ms of GIL each).
JSON_CHUNK = 2000
_AVATAR = b'"%b":{"left":[%b],"right":[%b]}'
_NUMPY = orjson.OPT_SERIALIZE_NUMPY


def json_avatars(ids: Sequence[str], fpa: np.ndarray, outputs: Sequence[Mapping[str, Any]] | None = None) -> bytes:
    """The `avatars` object of a JSON frame: {id: {left: [12], right: [12]}}; fpa (n, 2, 12) float64, any layout.

    The numbers are rounded as every JSON face is (core.decimals), in one vectorized pass over the frame.
    With `outputs` (one {target: value} per avatar, stream.outputs, rounded there), each avatar also has
    "outputs". Large frames are encoded in chunks of JSON_CHUNK avatars, so that no one C call holds the GIL
    for long when a worker thread encodes beside the event loop; the pieces join into the same bytes.
    """
    return _avatars(ids, round_decimals(fpa), outputs)  # a new C-contiguous float64 array, whatever fpa's layout


def _avatars(ids: Sequence[str], fpa: np.ndarray, outputs: Sequence[Mapping[str, Any]] | None) -> bytes:
    """json_avatars of rounded faces, fpa (n, 2, 12) C-contiguous float64."""
    n = len(ids)
    if outputs is None:
        # orjson writes the (2n, 12) rows as it writes Python floats (the same shortest repr), so splitting its
        # numpy output at the rows gives each side's numbers without a Python float or list per value: no
        # tolist(), and none of the hundreds of thousands of GC-tracked lists whose collection would pause
        # every thread. Ids match AVATAR_ID_PATTERN (or are "self"), so they need no escaping.
        parts = []
        for i in range(0, n, JSON_CHUNK):
            rows = orjson.dumps(fpa[i : i + JSON_CHUNK].reshape(-1, 12), option=_NUMPY)[2:-2].split(b"],[")
            keys = [avatar_id.encode() for avatar_id in ids[i : i + JSON_CHUNK]]
            parts.append(b",".join(map(_AVATAR.__mod__, zip(keys, rows[0::2], rows[1::2], strict=True))))
        return b"{" + b",".join(parts) + b"}" if n else b"{}"
    if n > JSON_CHUNK:
        chunks = [
            _avatars(ids[i : i + JSON_CHUNK], fpa[i : i + JSON_CHUNK], outputs[i : i + JSON_CHUNK])
            for i in range(0, n, JSON_CHUNK)
        ]
        return b"{" + b",".join(chunk[1:-1] for chunk in chunks) + b"}"
    return orjson.dumps(
        {
            i: {"left": side[0], "right": side[1], "outputs": out}
            for i, side, out in zip(ids, fpa.tolist(), outputs, strict=True)
        }
    )


def json_frame(seq: int, t: float, avatars: bytes, *, skipped: int = 0) -> str:
    """A JSON frame from its encoded `avatars` object (json_avatars), so an unchanged one can be reused."""
    return json_frame_bytes(seq, t, avatars, skipped=skipped).decode()


def json_frame_bytes(seq: int, t: float, avatars: bytes, *, skipped: int = 0) -> bytes:
    """json_frame as the UTF-8 bytes of the text message (what a driver writing frames itself sends)."""
    return b'{"type":"frame","seq":%d,"t":%b,"skipped":%d,"avatars":%b}' % (
        seq & 0xFFFFFFFF,
        orjson.dumps(t),
        skipped,
        avatars,
    )


def encode_json(seq: int, t: float, ids: Sequence[str], fpa: np.ndarray, *, skipped: int = 0) -> str:
    """One JSON frame: {"type": "frame", seq, t, skipped, avatars: {id: {left: [12], right: [12]}}}.

    fpa (n, 2, 12) float64, in the order of `ids`; numbers rounded as GET returns them (core.decimals).
    """
    return json_frame(seq, t, json_avatars(ids, fpa), skipped=skipped)
