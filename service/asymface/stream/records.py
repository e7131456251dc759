"""Avatar states as JSON records, the form the Redis hub stores and publishes; and removal tombstones.

Pure: orjson + numpy + stdlib. A flow travels compiled (key times, values, ease codes per track), so a
replica rebuilds exactly the writer's curves without resolving keywords with its own lexicon. Floats
round-trip exactly (orjson writes the shortest repr), so every replica computes the same faces.

    {"rev": int, "id": str, "start": s, "transition_s": s, "ease": code, "origin": [10], "target": [10],
     "expires": s, "flow": null | {"left": TRACK, "right": TRACK, "bias": TRACK, "inter_face": TRACK,
     "loop": bool}, "regions": [4], "speaking": bool}   TRACK = {"t": [K], "v": [[C] * K], "e": [K]}
    {"rev": int, "id": str, "deleted": true}                                           a tombstone

`encode_state` leaves "rev" out when asked, for the Redis script that assigns it and writes it first. A record
without "regions" or "speaking" (written before they existed) reads as no layering: weights 1, not speaking.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from itertools import chain, repeat
from typing import Any

import numpy as np
import orjson

from ..core.flows import Flow, Track
from .crowd import AvatarState, Moves
from .outputs import DEFAULT_REGIONS, Regions4
from .pose import POSE_SIZE

__all__ = ["Tombstone", "decode_moves", "decode_record", "encode_moves", "encode_state", "encode_tombstone"]


@dataclass(frozen=True)
class Tombstone:
    """An avatar deleted at revision `rev`."""

    id: str
    rev: int


_NUMPY = orjson.OPT_SERIALIZE_NUMPY


def _track(track: Track) -> dict[str, Any]:
    return {"t": track.times.tolist(), "v": track.values.tolist(), "e": track.ease.tolist()}


def encode_state(state: AvatarState, *, with_rev: bool = True) -> bytes:
    """The record of a state; without rev it starts with "id" (the Redis script prepends the rev)."""
    flow = state.flow
    doc: dict[str, Any] = {  # a literal, not dict.update(**kw): a bulk write encodes tens of thousands
        "id": state.id,
        "start": state.start,
        "transition_s": state.transition_s,
        "ease": state.ease,
        "origin": state.origin.tolist(),
        "target": state.target.tolist(),
        "expires": state.expires,
        "flow": None
        if flow is None
        else {
            "left": _track(flow.left),
            "right": _track(flow.right),
            "bias": _track(flow.bias),
            "inter_face": _track(flow.inter_face),
            "loop": flow.loop,
        },
        "regions": state.regions,  # a tuple: orjson writes it as the array it is
        "speaking": state.speaking,
    }
    return orjson.dumps({"rev": state.rev, **doc} if with_rev else doc)


#: What goes around each field of a record without rev and without a flow, in encode_state's order.
_MOVE_PIECES = (
    b'{"id":"',
    b'","start":',
    b',"transition_s":',
    b',"ease":',
    b',"origin":[',
    b'],"target":[',
    b'],"expires":',
    b',"flow":null,"regions":[',
    b'],"speaking":',
    b"}\n",
)
_JSON_BOOLS = {False: b"false", True: b"true"}


def encode_moves(moves: Moves) -> bytes:
    """b"\\n".join(encode_state(s, with_rev=False) for s in moves.states()): a bulk write's records, the form the
    Redis script takes, column by column.

    No state, no dict and no dumps per avatar: one dumps per column, cut at its separators (orjson writes a float
    the same from a list as alone, and a float64 array's numbers as the floats they are), joined with the constant
    pieces in between at C speed. Ids need no escaping: they match AVATAR_ID_PATTERN. tests/stream/test_records.py
    holds it to encode_state byte for byte.
    """
    k = len(moves)
    if not k:
        return b""
    columns = (
        map(str.encode, moves.ids),
        repeat(orjson.dumps(moves.now), k),
        _cut(moves.spans, b","),
        _cut(moves.eases, b","),
        _cut(moves.origins, b"],["),
        _cut(moves.targets, b"],["),
        repeat(orjson.dumps(moves.expires), k),
        _cut(moves.regions, b"],["),
        map(_JSON_BOOLS.__getitem__, moves.speaking.tolist()),
    )
    p = [repeat(piece) for piece in _MOVE_PIECES]
    fields = zip(p[0], *chain.from_iterable(zip(columns, p[1:], strict=True)), strict=False)  # (pieces: endless)
    return b"".join(chain.from_iterable(fields))[:-1]


def _cut(values: Any, separator: bytes) -> list[bytes]:
    """A column's values as orjson writes each (a (k, m) array: each row's numbers), from one dumps."""
    text = orjson.dumps(np.ascontiguousarray(values) if isinstance(values, np.ndarray) else values, option=_NUMPY)
    inner = text[2:-2] if separator == b"],[" else text[1:-1]
    return inner.split(separator)


def encode_tombstone(tombstone: Tombstone) -> bytes:
    return orjson.dumps({"rev": tombstone.rev, "id": tombstone.id, "deleted": True})


def _pose(raw: object) -> np.ndarray:
    a = np.array(raw, dtype=np.float64)
    if a.shape != (POSE_SIZE,) or not np.isfinite(a).all():
        raise ValueError(f"a pose has {POSE_SIZE} finite numbers, got {raw!r}")
    a.setflags(write=False)
    return a


def _regions(raw: object) -> Regions4:
    if raw is None:
        return DEFAULT_REGIONS
    a = [float(x) for x in raw] if isinstance(raw, list) else []
    if len(a) != len(DEFAULT_REGIONS) or not all(0.0 <= x <= 1.0 for x in a):
        raise ValueError(f"regions are {len(DEFAULT_REGIONS)} weights within [0, 1], got {raw!r}")
    return a[0], a[1], a[2], a[3]


def _compile(raw: dict[str, Any]) -> Track:
    return Track.compile(raw["t"], raw["v"], raw["e"])


def decode_record(data: bytes | str) -> AvatarState | Tombstone:
    """A record or tombstone from its JSON; ValueError when it is not one."""
    try:
        return _decode(orjson.loads(data))
    except (KeyError, TypeError, AttributeError, IndexError) as exc:
        raise ValueError(f"not an avatar record: {type(exc).__name__} {exc}") from None


def _decode(doc: Any) -> AvatarState | Tombstone:
    if doc.get("deleted"):
        return Tombstone(str(doc["id"]), int(doc["rev"]))
    raw_flow = doc["flow"]
    flow = (
        None
        if raw_flow is None
        else Flow(
            _compile(raw_flow["left"]),
            _compile(raw_flow["right"]),
            _compile(raw_flow["bias"]),
            _compile(raw_flow["inter_face"]),
            bool(raw_flow["loop"]),
        )
    )
    return AvatarState(
        id=str(doc["id"]),
        rev=int(doc["rev"]),
        start=float(doc["start"]),
        transition_s=float(doc["transition_s"]),
        ease=int(doc["ease"]),
        origin=_pose(doc["origin"]),
        target=_pose(doc["target"]),
        expires=float(doc["expires"]),
        flow=flow,
        regions=_regions(doc.get("regions")),
        speaking=bool(doc.get("speaking", False)),
    )


#: The fields of a record encode_moves writes (a state without a flow), each once.
_MOVE_KEYS = frozenset(
    ("rev", "id", "start", "transition_s", "ease", "origin", "target", "expires", "flow", "regions", "speaking")
)


def decode_moves(lines: Sequence[bytes]) -> tuple[Moves, int] | None:
    """Records (one per line: a bulk write's message) as Moves and their revision, as file_moves takes them: the
    crowd decode_record and upsert would make of them, column by column. None unless every one is a state without
    a flow with every field, all of one rev, start and expiry (what RedisHub.put_targets publishes) and valid as
    decode_record checks it: those go through decode_record, record by record, as before."""
    try:
        docs = orjson.loads(b"[" + b",".join(lines) + b"]")
    except orjson.JSONDecodeError:
        return None
    if not docs or set(map(type, docs)) != {dict} or set().union(*docs) != _MOVE_KEYS or set(map(len, docs)) != {11}:
        return None
    get: Any = dict.get  # (over parsed JSON: its values are checked below)
    if list(map(get, docs, repeat("flow"))).count(None) != len(docs):
        return None
    ids = list(map(get, docs, repeat("id")))
    try:  # (a set of unhashable values, a list or a dict where a number goes, raises TypeError)
        revs, starts, expires = (set(map(get, docs, repeat(key))) for key in ("rev", "start", "expires"))
    except TypeError:
        return None
    if len(revs) != 1 or len(starts) != 1 or len(expires) != 1 or set(map(type, ids)) != {str}:
        return None
    if len(set(ids)) != len(ids):  # (a write's ids are distinct; file_moves files each once)
        return None
    try:
        rev, start, until = int(revs.pop()), float(starts.pop()), float(expires.pop())
        spans = np.array(list(map(get, docs, repeat("transition_s"))), dtype=np.float64)
        eases = np.array(list(map(get, docs, repeat("ease"))), dtype=np.int64)
        poses = [np.array(list(map(get, docs, repeat(key))), dtype=np.float64) for key in ("origin", "target")]
        regions = np.array(list(map(get, docs, repeat("regions"))), dtype=np.float64)
        speaking = np.array(list(map(bool, map(get, docs, repeat("speaking")))), dtype=bool)
    except (TypeError, ValueError, OverflowError):
        return None
    k = len(docs)
    if any(p.shape != (k, POSE_SIZE) or not np.isfinite(p).all() for p in poses) or regions.shape != (k, 4):
        return None
    if not ((regions >= 0.0) & (regions <= 1.0)).all() or spans.shape != (k,) or eases.shape != (k,):
        return None
    for p in poses:
        p.setflags(write=False)
    moves = Moves(ids, start, until, poses[0], poses[1], spans.tolist(), eases.tolist(), regions, speaking)
    return moves, rev
