"""Plain reading of many faces at once: the elements of a batch or bulk body read column by column.

`POST /v1/faces` and `PUT /v1/avatars` carry thousands of FaceRequests or AvatarTargets. Validating each into a
pydantic model, then walking the models, cost more than everything else the request does. `read_faces` takes
the parsed JSON elements of the common shape instead: each side a keyword or a VAD with or without its own
edits, some number fields and some choice fields, nothing else. It checks them as the wire models do (types
strictly: an int is a number, a bool or a string is not; every range; exactly one of keyword and vad), with a
map of a C function (dict.get, type, len) or one set union per column over all elements, never a Python step
per element.

It never words an error: anything it does not read plainly (another field, a bad value, an unknown keyword)
gives None, and the route then validates the body with its models, which word the error as they always did.
So its readings are the models' by construction; tests compare the two over random bodies, bit for bit.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from itertools import chain, repeat
from operator import is_, is_not
from types import NoneType
from typing import Any

import numpy as np

from ..core.asymmetry import (
    BIAS_RANGE,
    BIAS_VALENCE_WEIGHT_RANGE,
    DEFAULT_BIAS_VALENCE_WEIGHT,
    DELTA_RANGE,
    INTER_FACE_RANGE,
    SYMMETRIC_SOURCES,
    WEIGHT_RANGE,
)
from ..core.errors import UnknownKeyword
from ..core.lexicon import MAX_KEYWORD_CHARS, Lexicon

__all__ = ["FACE_NUMBERS", "SYMMETRIC_SOURCE", "Choice", "Number", "Plain", "read_faces"]

_SIDE = frozenset(("keyword", "vad", "dv", "da", "dd", "weight"))
_NUMBERS = frozenset((int, float))  # what a strict float field takes (not bool: type(True) is bool)
_EDITS = ("dv", "da", "dd", "weight")
# Bounds of a side's (v, a, d, dv, da, dd, weight), as the wire models check them.
_SIDE_LOW = np.array([-1.0] * 3 + [DELTA_RANGE[0]] * 3 + [WEIGHT_RANGE[0]])
_SIDE_HIGH = np.array([1.0] * 3 + [DELTA_RANGE[1]] * 3 + [WEIGHT_RANGE[1]])


@dataclass(frozen=True)
class Number:
    """A float field: its default and inclusive bounds."""

    name: str
    default: float
    low: float
    high: float


@dataclass(frozen=True)
class Choice:
    """A string field taking one of `allowed`."""

    name: str
    default: str
    allowed: frozenset[str]


#: The number fields of every face-like element (FaceRequest, AvatarTarget), in this order, and its choice.
FACE_NUMBERS = (
    Number("inter_face", 0.0, *INTER_FACE_RANGE),
    Number("bias", 0.0, *BIAS_RANGE),
    Number("bias_valence_weight", DEFAULT_BIAS_VALENCE_WEIGHT, *BIAS_VALENCE_WEIGHT_RANGE),
)
SYMMETRIC_SOURCE = Choice("symmetric_source", "left", frozenset(SYMMETRIC_SOURCES))


@dataclass(frozen=True)
class Plain:
    """The elements read: sides (n, 2, 7) float64, per side (v, a, d, dv, da, dd, weight), left then right (an
    absent or null right is the left side, edits included, as face_arrays and parse_target have it; a side
    without edits has zeros); numbers (n, k) float64 in the order asked; choices, one list of n per field."""

    sides: np.ndarray
    numbers: np.ndarray
    choices: list[list[str]]


def read_faces(
    items: list[Any],
    lexicon: Lexicon,
    numbers: Sequence[Number],
    choices: Sequence[Choice],
    text: bytes | None = None,
) -> Plain | None:
    """`items` (parsed JSON) read as elements with "left", "right" and the given fields, or None (see above).

    `text`, the JSON they were parsed from, if given, spares a pass: a text without "true" and "false" (in a
    string or not) holds no boolean, and the numbers' types are then checked by one sum(), which refuses every
    other type but a bool (a third of the time of a type per value)."""
    fields = frozenset(("left", "right", *(f.name for f in numbers), *(f.name for f in choices)))
    try:  # dict.get refuses anything but a dict (TypeError): the elements and the sides are dicts past here
        lefts: list[Any] = list(map(dict.get, items, repeat("left")))
        rights: list[Any] = list(map(dict.get, items, repeat("right")))
        if None in rights:  # (a scan in C; a Python step per element only where some right is absent or null)
            rights = [left if right is None else right for left, right in zip(lefts, rights, strict=True)]
        sides: list[Any] = lefts + rights
        vads: list[Any] = list(map(dict.get, sides, repeat("vad")))
    except TypeError:
        return None
    # Every element's and every side's keys among the known ones: one C-level union each, not a call per dict.
    side_keys = set().union(*sides)
    if not (set().union(*items) <= fields and side_keys <= _SIDE):
        return None
    keywords = list(map(dict.get, sides, repeat("keyword")))
    # Exactly one of keyword and vad: a side names a keyword exactly where it gives no vad.
    if list(map(is_not, keywords, repeat(None))) != list(map(is_, vads, repeat(None))):
        return None
    if set(map(type, vads)) - {list, NoneType} or set(map(type, keywords)) - {str, NoneType}:
        return None
    words = set(keywords)
    words.discard(None)
    if words:
        known: dict[str | None, tuple[float, float, float]] = {}
        for keyword in words:
            assert keyword is not None
            if not 0 < len(keyword) <= MAX_KEYWORD_CHARS:
                return None
            try:
                known[keyword] = lexicon.lookup(keyword).vad
            except UnknownKeyword:
                return None
        vads = list(map(known.get, keywords, vads))  # a keyword's VAD, else the side's own (None is no keyword)
    if set(map(len, vads)) != {3}:
        return None
    # Sides without edits (a vad or a keyword alone, the common case): their columns stay 0.
    edited = not side_keys.isdisjoint(_EDITS)
    columns = [list(chain.from_iterable(vads))]
    columns += [list(map(dict.get, items, repeat(f.name), repeat(f.default))) for f in numbers]
    columns += [list(map(dict.get, sides, repeat(name), repeat(0.0))) for name in (_EDITS if edited else ())]
    given = chain.from_iterable(columns)
    if text is not None and b"true" not in text and b"false" not in text:
        try:
            sum(given)
        except (TypeError, OverflowError):  # (OverflowError: an integer past the float range beside a float)
            return None
    elif not set(map(type, given)) <= _NUMBERS:
        return None
    picked = [list(map(dict.get, items, repeat(f.name), repeat(f.default))) for f in choices]
    for f, values in zip(choices, picked, strict=True):
        if set(map(type, values)) != {str} or not set(values) <= f.allowed:
            return None
    n = len(items)
    out = np.zeros((2, n, 7))
    try:
        out[:, :, 0:3] = np.array(columns[0], dtype=np.float64).reshape(2, n, 3)
        given_numbers = np.array(columns[1 : 1 + len(numbers)], dtype=np.float64).reshape(len(numbers), n).T
        if edited:
            out[:, :, 3:7] = np.array(columns[1 + len(numbers) :], dtype=np.float64).reshape(4, 2, n).transpose(1, 2, 0)
    except OverflowError:  # an integer past the float range
        return None
    low = np.array([f.low for f in numbers])
    high = np.array([f.high for f in numbers])
    # NaN and infinities fail these too.
    if not (
        ((out >= _SIDE_LOW) & (out <= _SIDE_HIGH)).all() and ((given_numbers >= low) & (given_numbers <= high)).all()
    ):
        return None
    return Plain(np.ascontiguousarray(out.transpose(1, 0, 2)), given_numbers, picked)
