"""A Flow (its tracks) and a FlowBank (many flows packed and sampled together), and render of a sample."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, replace
from functools import cached_property
from typing import Any

import numpy as np

from ..asymmetry import (
    BIAS_VALENCE_WEIGHT_RANGE,
    DEFAULT_BIAS_VALENCE_WEIGHT,
    SymmetricSource,
    check_range,
    compose,
)
from ..errors import InvalidParameter
from ..mapping import check_beta
from .sampler import _check_times, _locate_bisect, _locate_sorted, _Packed, _put, _Rows
from .tracks import EASES, Ease, FlowSample, Track, _frozen


@dataclass(frozen=True, eq=False)
class Flow:
    """A parsed flow: VAD tracks per side (right is left when the document had none) and scalar tracks.

    bias and inter_face are constant 0 when absent. loop wraps time modulo `duration`.
    """

    left: Track
    right: Track
    bias: Track
    inter_face: Track
    loop: bool = False

    @property
    def tracks(self) -> tuple[Track, Track, Track, Track]:
        """(left, right, bias, inter_face)."""
        return (self.left, self.right, self.bias, self.inter_face)

    @property
    def duration(self) -> float:
        """Seconds from 0 to the latest key of any track (a clip's end for clips)."""
        return max(track.duration for track in self.tracks)

    @cached_property
    def _packed(self) -> _Packed:
        # Cache: this flow's sampling tables (a one-flow _Packed), built at its first sample or bank and never
        # invalidated (a Flow never changes); it lives as long as the flow. Every FlowBank holding the flow is
        # joined from it, so a bank of many flows packs each flow once, not once per bank. Memory: about
        # 40 small arrays (~5 KB) plus 8 (19 with a cubic ease) float64 per slot, K + 1 slots per track of K >= 2
        # keys: a two-key flow is ~6 KB, next to the ~3 KB of its tracks.
        return _Packed.build([self])

    def sample(self, times: object) -> FlowSample:
        """Sample at times (T,) float64 seconds: vad (T, 2, 3), bias (T,), inter_face (T,), float64."""
        t = _check_times(times, "times")
        if t.ndim != 1:
            raise InvalidParameter("times", t.shape, "must be a 1-D array of seconds (T,)")
        out = self._packed.sample(t[:, None], _locate_sorted)
        return FlowSample(out.vad[:, 0], out.bias[:, 0], out.inter_face[:, 0])


class FlowBank:
    """Many flows packed into padded arrays, sampled together with one vectorized path.

    The tracks are packed into padded per-segment tables (_Rows: VAD tracks and scalar tracks apart, one-key
    tracks computed once); each row is searched only within its own keys, so padding never shows in a sample.

    A bank is joined from its flows' own cached tables (Flow._packed), a few concatenations and one gather
    per table rather than a pass over the keys of every flow, and `update` makes the bank of a changed
    list of flows from this one's tables plus those of the new flows only: a crowd's stream replaces one
    avatar's flow in a bank of 20,000 at the cost of a copy of the tables (a few ms), not of a new packing
    (a side cache in the view, keyed by flow, was the alternative; the tables already sit with each flow).
    `assign` goes further when the new flows fit the bank's layout: it writes their tables into the bank's
    own columns, in place, at a cost that depends on the flows written, not on the bank's size.
    Every sample is bit-identical to that of a bank packed from scratch, and to each Flow.sample.
    """

    def __init__(self, flows: Sequence[Flow]) -> None:
        self._flows: list[Flow] = list(flows)
        self._tuple: tuple[Flow, ...] | None = None  # `flows`, made when read (assign changes _flows in place)
        if not self._flows:
            self._packed = _Packed.build(())
        else:
            self._packed = _Packed.join([flow._packed for flow in self._flows], np.arange(len(self._flows)))
        # True when the tables are also another's (a bank of one flow is that flow's cached pack): the first
        # assign copies them. join makes new tables unless it returns its one part whole.
        self._shared = bool(self._flows) and self._packed is self._flows[0]._packed
        self._owned = False  # the tables are this bank's alone and writable through _put (see _claim)

    @property
    def flows(self) -> tuple[Flow, ...]:
        """The flows, in column order."""
        if self._tuple is None:
            self._tuple = tuple(self._flows)
        return self._tuple

    def update(self, flows: Sequence[Flow], source: object) -> FlowBank:
        """The bank of `flows` (N'), reusing this bank's tables: source (N',) ints, for each flow the column
        of this bank that holds that same flow (flows[n] is self.flows[source[n]]), or -1 for a flow new to it.

        Each column of this bank serves at most once; the caller vouches for the identity (it is not checked:
        that would be a pass over every flow). This bank is left as it was.
        """
        src = np.asarray(source)
        n = len(self._flows)
        if src.shape != (len(flows),) or not np.issubdtype(src.dtype, np.integer):
            raise InvalidParameter("source", src.shape, f"must be ({len(flows)},) integers")
        if src.size and (src.min() < -1 or src.max() >= n):
            raise InvalidParameter(
                "source", int(src.min() if src.min() < -1 else src.max()), f"must be -1 or a column < {n}"
            )
        old = src[src >= 0]
        if old.size and np.bincount(old, minlength=n).max() > 1:
            raise InvalidParameter("source", int(np.bincount(old).argmax()), "names a column more than once")
        fresh = np.flatnonzero(src < 0)
        if not len(flows) or (n and fresh.size == len(flows)):
            return FlowBank(flows)
        columns = src.astype(np.intp)
        columns[fresh] = n + np.arange(fresh.size)
        bank = FlowBank.__new__(FlowBank)
        bank._flows = list(flows)
        bank._tuple = None
        parts = [self._packed, *(bank._flows[i]._packed for i in fresh.tolist())]
        bank._packed = _Packed.join(parts, columns)
        bank._owned = False
        bank._shared = bank._packed is parts[0]  # the same flows in the same columns: this bank's tables
        if bank._shared:  # then neither bank may write them in place
            self._shared, self._owned = True, False
        return bank

    def assign(self, columns: object, flows: Sequence[Flow]) -> bool:
        """Put flows[i] in column columns[i] of THIS bank, in place, if the flows fit its layout: True when
        written, False when not (and then nothing changed: make the bank with `update` instead).

        columns (K,) ints, distinct, each < len(self); flows (K,). Afterwards `flows` has flows[i] at
        columns[i], and every sample is bit-identical to that of FlowBank(self.flows) (a bank packed from
        scratch; not always the same tables: this bank keeps its padded width). The cost depends on K and
        the new flows' keys, not on the bank's size: a few dozen numpy calls (the first assign of a bank that
        shares its tables, a bank of one flow or the result of an `update` that changed nothing, copies them
        first). It mutates the bank: the caller must own it, and no other thread may use it meanwhile (sample,
        update, duration, flows): a sample or an update taken during an assign could see a mix of old and new
        flows. Arrays returned by `duration` before an assign may change with it.

        Refuses (False) when a new flow would change the layout, which it keeps:
        - a track with more keys than the bank's padded width (the most keys of any of its tracks, per row
          group: VAD tracks, scalar tracks);
        - a track of two keys or more where the bank holds a one-key track of that column (one-key tracks are
          not sampled rows: bias and inter_face of a flow without them, most often);
        - a cubic ease where the bank has no cubic tables (no flow of it had one when it was packed).
        A one-key track where the bank has a live row is written as a live row of one key (see _Rows.plan).
        Raises InvalidParameter for columns of the wrong shape, out of range or repeated.
        """
        cols = np.asarray(columns)
        k, n = len(flows), len(self._flows)
        if cols.shape != (k,) or not np.issubdtype(cols.dtype, np.integer):
            raise InvalidParameter("columns", cols.shape, f"must be ({k},) integers")
        if not k:
            return True
        if cols.min() < 0 or cols.max() >= n:
            raise InvalidParameter(
                "columns", int(cols.min() if cols.min() < 0 else cols.max()), f"must be within [0, {n})"
            )
        cols = cols.astype(np.intp)
        if k > 1:
            ordered = np.sort(cols)
            twice = ordered[1:][ordered[1:] == ordered[:-1]]
            if twice.size:
                raise InvalidParameter("columns", int(twice[0]), "names a column more than once")
        new = flows[0]._packed if k == 1 else _Packed.join([flow._packed for flow in flows], np.arange(k))
        plans = (self._packed.vad.plan(new.vad, cols), self._packed.scalar.plan(new.scalar, cols))
        if plans[0] is None or plans[1] is None:
            return False
        packed = self._packed if self._owned else self._claim()
        for table, name in ((packed.duration, "duration"), (packed.wrap, "wrap"), (packed.period, "period")):
            _put(table, cols, getattr(new, name))
        packed.vad.write(plans[0])
        packed.scalar.write(plans[1])
        for column, flow in zip(cols.tolist(), flows, strict=True):
            self._flows[column] = flow
        self._tuple = None
        return True

    def _claim(self) -> _Packed:
        """This bank's tables made its own, each writable by _put: a copy of those another object shares (a
        flow's cached pack, or a bank `update` returned unchanged), the others as they are. Once per bank."""
        packed = self._packed

        def own(a: np.ndarray) -> np.ndarray:
            if not a.size:  # never written (and maybe a shared empty table)
                return a
            if not self._shared:
                try:
                    a.setflags(write=True)
                except ValueError:  # a view of a read-only array: copied below
                    pass
                else:
                    a.setflags(write=False)
                    return a
            return _frozen(a.copy())

        rows = []
        for r in (packed.vad, packed.scalar):
            tables: dict[str, Any] = {name: own(getattr(r, name)) for name in _Rows.WRITTEN}
            rows.append(replace(r, **tables))
        self._packed = replace(
            packed,
            vad=rows[0],
            scalar=rows[1],
            duration=own(packed.duration),
            wrap=own(packed.wrap),
            period=own(packed.period),
        )
        self._shared, self._owned = False, True
        return self._packed

    def __len__(self) -> int:
        return len(self._flows)

    @property
    def duration(self) -> np.ndarray:
        """(N,) float64 seconds, each flow's duration, in the order of `flows`."""
        return self._packed.duration

    @property
    def vad_eases(self) -> frozenset[Ease]:
        """The eases (names of EASES) of the VAD tracks' segments: they pick the bank's sampling path, so a bank
        changed by `assign` has those of a bank packed from scratch with the same flows."""
        return frozenset(EASES[code] for code in self._packed.vad.eases)

    def sample(self, times: object) -> FlowSample:
        """Sample at times (T,) shared by all flows, or (T, N) per flow; float64 seconds.

        Returns vad (T, N, 2, 3), bias (T, N), inter_face (T, N), float64, flows in the order given.
        """
        t = _check_times(times, "times")
        n = len(self._flows)
        if t.ndim == 1:
            t = np.broadcast_to(t[:, None], (t.shape[0], n))
        elif t.ndim != 2 or t.shape[1] != n:
            raise InvalidParameter("times", t.shape, f"must have shape (T,) or (T, {n})")
        return self._packed.sample(t, _locate_bisect)


def render(
    sample: FlowSample,
    beta: np.ndarray,
    bias_valence_weight: np.ndarray | float = DEFAULT_BIAS_VALENCE_WEIGHT,
    symmetric_source: SymmetricSource = "left",
) -> tuple[np.ndarray, np.ndarray]:
    """Faces of a sample through asymmetry.compose (one call): beta (3, 12) as mapping.check_beta takes it.

    Returns (vad, fpa): (..., 2, 3) VAD after inter-face and clamp, and (..., 2, 12) FPAs ordered as
    PARTS, sides (left, right); ... is (T,) for a Flow's sample and (T, N) for a FlowBank's.
    """
    c = check_range(bias_valence_weight, "bias_valence_weight", *BIAS_VALENCE_WEIGHT_RANGE)
    return compose(
        sample.vad,
        check_beta(beta),
        inter_face=sample.inter_face,
        bias=sample.bias,
        bias_valence_weight=c,
        symmetric_source=symmetric_source,
    )
