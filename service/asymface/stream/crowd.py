"""Live avatars: their states (a transition or a flow) and a crowd of them in arrays (stream.views reads its faces).

numpy + stdlib only and pure: every time is an argument (wall-clock seconds, so that every instance
evaluating the same state at the same t agrees); no clock, no I/O, no asyncio.

Readings made here:
- A write never jumps: the new state starts from the pose the avatar shows at the write's time
  (`origin`, from `Crowd.pose_at`) and moves to the target (or into the flow) over transition_s with
  the ease; pose = origin * (1 - w) + destination(t) * w, w = ease((t - start) / transition_s). For a
  flow the destination is the flow sampled at t - start (before its first key it holds the first value),
  with c and s held at the request's values, so a flow fades in from the face it replaces.
- An avatar nobody has set (or one deleted or expired) shows the neutral pose: row 0 of the arrays is
  a neutral sentinel that every unknown id maps to, so views (stream.views) need no special case.
- A state is settled once its transition is over and it has no flow left to play (a looping flow never
  settles). A settled face is computed once, when the state is written, and gathered from `rest_fpa`;
  each evaluation computes only the moving avatars, all of them (of every view passed) in one
  stream.pose.faces call, which is one asymmetry.compose call.
- Writes carry a revision; a crowd applies a state only when its rev is newer than the one it holds
  (and a removal only when not older), so replicas fed the same writes in any order converge.
- Layering: each state carries the avatar's region weights and speaking flag (they scale its retargeting
  outputs, never its FPAs). A write that leaves them out keeps the ones the avatar has, so an emotion writer
  does not undo what a lip-sync writer set; they live in the `regions` and `speaking` arrays for the stream.
- Expiry: `expires` is written with the state (write time + TTL, refreshed by every write, not by
  reads); `prune(now)` drops expired avatars and `get(id, now)` hides them until then.
- Watching: `watch(callback)` hears every change synchronously, with the ids changed, so that a stream
  session can show a write at once instead of at its next tick (a callback, not I/O: the driver decides).
"""

from __future__ import annotations

import itertools
import math
import operator
import re
from collections.abc import Callable, Iterable, Iterator, Sequence
from collections.abc import Set as AbstractSet
from dataclasses import dataclass
from itertools import repeat

import numpy as np

from ..core.errors import AsymfaceError, InvalidParameter
from ..core.flows import Flow
from ..core.mapping import check_beta
from .outputs import DEFAULT_REGIONS, Regions4
from .pose import NEUTRAL_POSE, POSE_SIZE, Target, Targets, faces
from .views import View

__all__ = [
    "AVATAR_ID_PATTERN",
    "AvatarState",
    "Crowd",
    "Moves",
    "TooManyAvatars",
    "UnknownAvatar",
    "Watcher",
    "check_avatar_id",
]

#: Avatar ids: letters, digits, `_`, `.` and `-`, 1 to 64 of them; the wire schemas use the same pattern.
AVATAR_ID_PATTERN = r"^[A-Za-z0-9_.-]{1,64}$"
_ID = re.compile(AVATAR_ID_PATTERN)

#: A crowd watcher: called with the ids that changed, or None for "any of them" (Crowd.watch).
Watcher = Callable[[AbstractSet[str] | None], None]


class UnknownAvatar(AsymfaceError):
    """No live avatar has this id (never set, deleted, or expired); `avatar_id` keeps it."""

    code = "unknown_avatar"

    def __init__(self, avatar_id: str) -> None:
        self.avatar_id = avatar_id
        super().__init__(f"no live avatar {avatar_id!r} (never set, deleted, or expired)")


class TooManyAvatars(AsymfaceError):
    """A new avatar would exceed the limit of live avatars; `limit` keeps it."""

    code = "too_many_avatars"

    def __init__(self, limit: int) -> None:
        self.limit = limit
        super().__init__(f"the service holds its limit of {limit} live avatars; delete some or wait for them to expire")


def check_avatar_id(avatar_id: object, field: str = "avatar id") -> str:
    """`avatar_id` if it matches AVATAR_ID_PATTERN, else InvalidParameter naming it."""
    if not isinstance(avatar_id, str) or not _ID.match(avatar_id):
        raise InvalidParameter(field, avatar_id, "must match [A-Za-z0-9_.-]{1,64}")
    return avatar_id


@dataclass(frozen=True, eq=False)
class AvatarState:
    """One write of an avatar: from `origin` at `start` to `target` (or into `flow`) over transition_s.

    origin, target: (10,) float64 poses (stream.pose). With a flow, the flow gives the target's
    VAD, inter_face and bias and target[8:10] hold c and s. start and expires are wall-clock seconds;
    ease is a code into core.flows.EASES; rev orders the writes of one avatar (0: not yet written).
    regions (brows, eyes, mouth, head) in [0, 1] and speaking layer its retargeting outputs (stream.outputs).
    """

    id: str
    rev: int
    start: float
    transition_s: float
    ease: int
    origin: np.ndarray
    target: np.ndarray
    expires: float
    flow: Flow | None = None
    regions: Regions4 = DEFAULT_REGIONS
    speaking: bool = False

    @classmethod
    def moving(
        cls,
        avatar_id: str,
        start: float,
        transition_s: float,
        ease: int,
        origin: np.ndarray,
        target: np.ndarray,
        expires: float,
        regions: Regions4,
        speaking: bool,
        rev: int = 0,
    ) -> AvatarState:
        """A transition's state (rev 0: not yet written; no flow): AvatarState(...) without the frozen dataclass's
        per-field object.__setattr__ (a bulk write makes thousands). A test holds it equal to the constructor's."""
        state = object.__new__(cls)
        state.__dict__.update(
            id=avatar_id,
            rev=rev,
            start=start,
            transition_s=transition_s,
            ease=ease,
            origin=origin,
            target=target,
            expires=expires,
            flow=None,
            regions=regions,
            speaking=speaking,
        )
        return state

    def with_rev(self, rev: int) -> AvatarState:
        """This state as written at revision `rev`: what dataclasses.replace gives, without its re-validation of
        every field (the hub stamps whole bulk writes with it). A state not yet written (rev 0, as transition and
        playback make it) is its writer's own, which no reader has seen: it is stamped in place and returned,
        not copied. A written state is copied: once written, states never change."""
        if self.rev == 0:
            object.__setattr__(self, "rev", rev)
            return self
        stamped = object.__new__(AvatarState)
        stamped.__dict__.update(self.__dict__)
        object.__setattr__(stamped, "rev", rev)
        return stamped

    @property
    def settle(self) -> float:
        """The time from which the face no longer moves (inf for a looping flow)."""
        if self.flow is None:
            return self.start + self.transition_s
        if self.flow.loop and self.flow.duration > 0:
            return math.inf
        return self.start + max(self.transition_s, self.flow.duration)

    @property
    def flow_end(self) -> float:
        """When a flow that does not loop plays its last key; inf without one."""
        if self.flow is None or (self.flow.loop and self.flow.duration > 0):
            return math.inf
        return self.start + self.flow.duration


def _frozen(a: np.ndarray) -> np.ndarray:
    a.setflags(write=False)
    return a


@dataclass(frozen=True, eq=False)
class Moves:
    """Slice lo:hi of a bulk write's transitions at `now` (Crowd.moves), column by column, without an AvatarState
    each: Crowd.file_moves writes them, stream.records.encode_moves encodes them, and `states()` are the
    transitions they stand for. ids distinct; origins and targets (k, 10) float64 read-only; regions (k, 4) and
    speaking (k,) each avatar's layering (the given one, else the avatar's, else the defaults)."""

    ids: list[str]
    now: float
    expires: float
    origins: np.ndarray
    targets: np.ndarray
    spans: list[float]
    eases: list[int]
    regions: np.ndarray
    speaking: np.ndarray

    def __len__(self) -> int:
        return len(self.ids)

    def states(self) -> list[AvatarState]:
        """The transitions (rev 0), as Crowd.transition makes each."""
        moving, now, expires = AvatarState.moving, self.now, self.expires
        layers = map(_regions4, self.regions.tolist())
        columns = (self.ids, self.spans, self.eases, self.origins, self.targets, layers, self.speaking.tolist())
        return [
            moving(avatar_id, now, span, ease, origin, target, expires, regions, speaking)
            for avatar_id, span, ease, origin, target, regions, speaking in zip(*columns, strict=True)
        ]


def _regions4(weights: list[float]) -> Regions4:
    """A row of Crowd.regions as a state's regions (DEFAULT_REGIONS itself when it is that)."""
    regions = (weights[0], weights[1], weights[2], weights[3])
    return DEFAULT_REGIONS if regions == DEFAULT_REGIONS else regions


class Crowd:
    """Avatars in struct-of-arrays form, row 0 the neutral sentinel. Not thread-safe; one event loop owns it.

    A row's AvatarState is kept as written (upsert), or, for a bulk write filed column by column (file_moves),
    built from the row's columns when first read (`_state`) and kept from then on: a bulk write makes no object
    per avatar. Either way it is the state written, field for field (tests/stream/test_crowd.py).

    `generation` changes whenever ids gain, lose or change rows (views re-resolve their rows then);
    `flows_generation` whenever a flow starts or stops anywhere (views update their FlowBank then, from
    `flow_serial`: per row, a number no other applied flow state had, 0 for no flow);
    `version` with every change at all (a session whose avatars all rest reuses its last frame until then).
    """

    def __init__(self, beta: np.ndarray, max_avatars: int | None = None, capacity: int = 64) -> None:
        self.beta = check_beta(beta)
        self.max_avatars = max_avatars
        self.generation = 0
        self.flows_generation = 0
        self.version = 0  # changes with every applied write, removal or replacement
        self.flow_count = 0
        self._serials = 0  # the last flow serial given; never reset (replace keeps it), so serials never repeat
        self._watchers: set[Watcher] = set()
        self._sorted_ids: list[str] = []
        self._sorted_generation = -1
        self._kept_faces: dict[bytes, tuple[np.ndarray, np.ndarray]] = {}  # rest pose bits -> (vad, fpa): _rest_faces
        self._allocate(max(capacity, 2))

    def _allocate(self, capacity: int) -> None:
        self._index: dict[str, int] = {}
        # Per row: its state, or None where file_moves filed one by columns (built when read: _state); and its id.
        self._states: list[AvatarState | None] = [None]
        self._ids: list[str] = [""]
        self.rev = np.zeros(capacity, dtype=np.int64)
        # Column-major, (10, capacity) seen as (capacity, 10): View.poses reads them in runs of avatars.
        self.origin = _column_major(capacity)
        self.target = _column_major(capacity)
        self.start = np.zeros(capacity)
        self.span = np.zeros(capacity)
        self.ease = np.zeros(capacity, dtype=np.int8)
        self.settle = np.zeros(capacity)
        self.flow_end = np.full(capacity, math.inf)
        self.expires = np.full(capacity, math.inf)
        self._expiry_floor = math.inf  # at most the earliest expiry held: prune before it has nothing to scan for
        self.has_flow = np.zeros(capacity, dtype=bool)
        self.flow_serial = np.zeros(capacity, dtype=np.int64)
        self.regions = np.ones((capacity, len(DEFAULT_REGIONS)))
        self.speaking = np.zeros(capacity, dtype=bool)
        self.rest_vad = np.zeros((capacity, 2, 3))
        self.rest_fpa = np.zeros((capacity, 2, 12))
        self.origin[0] = self.target[0] = NEUTRAL_POSE
        self.start[0] = self.settle[0] = -math.inf
        vad, fpa = faces(NEUTRAL_POSE[None], self.beta)
        self.rest_vad[0], self.rest_fpa[0] = vad[0], fpa[0]

    # --- reading ------------------------------------------------------------------------------------

    def __len__(self) -> int:
        return len(self._index)

    def __contains__(self, avatar_id: object) -> bool:
        return avatar_id in self._index

    def count_new(self, ids: Sequence[str]) -> int:
        """How many of `ids` the crowd does not hold (with repeats)."""
        return len(ids) - sum(map(self._index.__contains__, ids))

    def __iter__(self) -> Iterator[str]:
        return iter(self._index)

    def sorted_ids(self) -> list[str]:
        """The ids in sorted order, for paging (a shared list: do not change it). Sorted again only once ids
        came or went (`generation`), so paging through 100,000 avatars is a bisect a page, not a sort."""
        if self._sorted_generation != self.generation:
            self._sorted_ids = sorted(self._index)
            self._sorted_generation = self.generation
        return self._sorted_ids

    def get(self, avatar_id: str, now: float | None = None) -> AvatarState | None:
        """The avatar's state, or None; with `now`, an expired avatar is None even before `prune`."""
        row = self._index.get(avatar_id)
        if row is None:
            return None
        state = self._state(row)
        if now is not None and state.expires <= now:
            return None
        return state

    def _state(self, row: int) -> AvatarState:
        """The state of a row in the index: the one written, or the one file_moves filed, built from the columns
        (and kept: its identity lasts until the row is written again, as a written state's does)."""
        state = self._states[row]
        if state is None:
            regions = _regions4(self.regions[row].tolist())
            origin, target = _frozen(self.origin[row].copy()), _frozen(self.target[row].copy())
            state = self._states[row] = AvatarState.moving(
                self._ids[row],
                float(self.start[row]),
                float(self.span[row]),
                int(self.ease[row]),
                origin,
                target,
                float(self.expires[row]),
                regions,
                bool(self.speaking[row]),
                int(self.rev[row]),
            )
        return state

    def row(self, avatar_id: str) -> int:
        """The avatar's row, or 0 (the neutral sentinel) when it is absent."""
        return self._index.get(avatar_id, 0)

    def rows(self, ids: Sequence[str]) -> np.ndarray:
        """(S,) intp rows of `ids`, 0 for absent ones."""
        # map over the bound get with a repeated default runs in C, about three times the speed of a generator.
        return np.fromiter(map(self._index.get, ids, itertools.repeat(0)), dtype=np.intp, count=len(ids))

    def flow_of(self, row: int) -> Flow:
        """The flow of the avatar at `row`, which must have one."""
        state = self._states[row]
        assert state is not None and state.flow is not None
        return state.flow

    def states(self) -> list[AvatarState]:
        return [self._state(row) for row in range(1, len(self._states))]

    def pose_at(self, avatar_id: str, t: float) -> np.ndarray:
        """(10,) float64: the pose the avatar shows at t (neutral when absent), View.poses' to the bit."""
        state = self.get(avatar_id)
        if state is not None and state.flow is None:
            # A settled avatar (a new write's usual origin) without a View: PoseWork's weight u is 1 exactly when
            # since / span >= 1 (or since >= 0 for no span), every ease gives w = 1.0 at u = 1, and its blend is
            # then target * 1.0 + origin * 0.0, which differs from the target only in the sign of a zero.
            since, span = t - state.start, state.transition_s
            if (since / span >= 1.0) if span > 0.0 else since >= 0.0:
                settled: np.ndarray = state.target * 1.0 + state.origin * 0.0
                return settled
        pose: np.ndarray = View(self, [avatar_id]).poses(t)[0]
        return pose

    def layering(
        self, avatar_id: str, regions: Regions4 | None = None, speaking: bool | None = None
    ) -> tuple[Regions4, bool]:
        """A new write's (regions, speaking): the given ones, else the avatar's (defaults when absent)."""
        held = self.get(avatar_id)
        if regions is None:
            regions = DEFAULT_REGIONS if held is None else held.regions
        if speaking is None:
            speaking = False if held is None else held.speaking
        return regions, speaking

    # --- new states ---------------------------------------------------------------------------------

    def check_room(self, avatar_id: str) -> None:
        """Raise TooManyAvatars if adding `avatar_id` would exceed max_avatars."""
        if self.max_avatars is not None and avatar_id not in self._index and len(self._index) >= self.max_avatars:
            raise TooManyAvatars(self.max_avatars)

    def transition(self, avatar_id: str, target: Target, now: float, ttl: float) -> AvatarState:
        """The state of a write of `target` at `now` (rev 0: the hub assigns it); not applied."""
        regions, speaking = self.layering(avatar_id, target.regions, target.speaking)
        return AvatarState(
            id=avatar_id,
            rev=0,
            start=now,
            transition_s=target.transition_s,
            ease=target.ease,
            origin=_frozen(self.pose_at(avatar_id, now)),
            target=target.pose,
            expires=now + ttl,
            regions=regions,
            speaking=speaking,
        )

    def transitions(
        self, targets: Targets, now: float, ttl: float, lo: int = 0, hi: int | None = None
    ) -> list[AvatarState]:
        """transition() of avatars lo:hi of `targets` (a bulk write) at `now`, with every origin from ONE View.poses
        call: the same states (tests/api/test_avatars_bulk.py reads them back as single writes), where pose_at would
        cost a View and a blend per moving avatar, thousands of times."""
        return self.moves(targets, now, ttl, lo, hi).states()

    def moves(self, targets: Targets, now: float, ttl: float, lo: int = 0, hi: int | None = None) -> Moves:
        """The transitions of avatars lo:hi of `targets` at `now` as columns (see Moves): the origins from one
        View.poses call, each avatar's layering from its row (row 0, an absent avatar's, holds the defaults)."""
        ids = targets.ids[lo:hi]
        view = View(self, ids)
        origins = np.ascontiguousarray(view.poses(now)) if ids else np.zeros((0, POSE_SIZE))
        origins.setflags(write=False)
        rows = view.rows  # (the ones poses resolved)
        regions, speaking = self.regions[rows], self.speaking[rows]
        if targets.regions is not None:
            given = [(k, r) for k, r in enumerate(targets.regions[lo:hi]) if r is not None]
            if given:
                regions[[k for k, _ in given]] = [r for _, r in given]
        if targets.speaking is not None:
            told = [(k, b) for k, b in enumerate(targets.speaking[lo:hi]) if b is not None]
            if told:
                speaking[[k for k, _ in told]] = [b for _, b in told]
        poses = targets.poses[lo:hi]
        return Moves(ids, now, now + ttl, origins, poses, targets.spans[lo:hi], targets.eases[lo:hi], regions, speaking)

    def write_targets(
        self, targets: Targets, now: float, ttl: float, rev: int, lo: int = 0, hi: int | None = None
    ) -> None:
        """upsert of transitions(targets, now, ttl, lo, hi) stamped with `rev` (a bulk write), to the same crowd: a
        held state of that rev or newer is kept, as upsert keeps it (tests/stream/test_crowd.py compares the two
        crowds field by field)."""
        self.file_moves(self.moves(targets, now, ttl, lo, hi), rev)

    def file_moves(self, moves: Moves, rev: int) -> None:
        """upsert of moves.states() stamped with `rev`, column by column: no state is made (each is built from its
        row when read, see _state), the rows written with one assignment per array. The moves may have been made
        before an await (the Redis hub's script): a state held meanwhile at `rev` or newer is kept, as upsert keeps
        it, and ids that came meanwhile are found."""
        ids = moves.ids
        if not ids:
            return
        rows = self.rows(ids)
        held = rows > 0
        written = ~(held & (self.rev[rows] >= rev))
        if not written.any():
            return
        flows_dropped = int(np.count_nonzero(self.has_flow[rows[written & held]]))
        fresh = np.flatnonzero(~held)
        if fresh.size:
            rows[fresh] = self._append_many([ids[k] for k in fresh.tolist()])
        every = bool(written.all())
        chosen: slice | np.ndarray = slice(None) if every else np.flatnonzero(written)
        at = rows[chosen]
        states = self._states
        for row in at.tolist():
            states[row] = None  # the state is built when read (a store each: ~1 ms for 20,000 rows rewritten)
        target = moves.targets[chosen]
        now = moves.now
        self.rev[at] = rev
        self.origin[at] = moves.origins[chosen]
        self.target[at] = target
        self.start[at] = now
        span_of = np.array(moves.spans, dtype=np.float64)[chosen]
        self.span[at] = span_of
        self.ease[at] = np.array(moves.eases)[chosen]
        self.settle[at] = now + span_of  # AvatarState.settle without a flow: start + transition_s, the same IEEE sum
        self.flow_end[at] = math.inf
        self.expires[at] = moves.expires
        self._expiry_floor = min(self._expiry_floor, moves.expires)
        self.has_flow[at] = False
        self.flow_serial[at] = 0
        self.regions[at] = moves.regions[chosen]
        self.speaking[at] = moves.speaking[chosen]
        self.rest_vad[at], self.rest_fpa[at] = faces(np.ascontiguousarray(target), self.beta)
        if flows_dropped:
            self.flow_count -= flows_dropped
            self.flows_generation += 1
        self.version += 1
        if self._watchers:
            self._notify(set(ids) if every else {ids[k] for k in np.flatnonzero(written).tolist()})

    def playback(
        self,
        avatar_id: str,
        flow: Flow,
        now: float,
        ttl: float,
        *,
        transition_s: float,
        ease: int,
        bias_valence_weight: float,
        symmetric_mix: float,
        regions: Regions4 | None = None,
        speaking: bool | None = None,
    ) -> AvatarState:
        """The state of playing `flow` from `now` on, faded in over transition_s; not applied.

        regions and speaking None keep the avatar's (see `layering`).
        """
        regions, speaking = self.layering(avatar_id, regions, speaking)
        target = np.zeros(POSE_SIZE)
        target[8], target[9] = bias_valence_weight, symmetric_mix
        return AvatarState(
            id=avatar_id,
            rev=0,
            start=now,
            transition_s=transition_s,
            ease=ease,
            origin=_frozen(self.pose_at(avatar_id, now)),
            target=_frozen(target),
            expires=now + ttl,
            flow=flow,
            regions=regions,
            speaking=speaking,
        )

    # --- watching -----------------------------------------------------------------------------------

    def watch(self, watcher: Watcher) -> None:
        """Call `watcher(ids)` after every change, for the crowd's life, synchronously: ids is the set of
        avatars changed (written or dropped), or None when every avatar may have (a snapshot replaced it).
        """
        self._watchers.add(watcher)

    def _notify(self, ids: AbstractSet[str] | None) -> None:
        for watcher in tuple(self._watchers):
            watcher(ids)

    # --- writing ------------------------------------------------------------------------------------

    def upsert(self, states: Iterable[AvatarState]) -> list[AvatarState]:
        """Apply the states newer than the ones held (by rev); returns those applied, in order."""
        applied: list[AvatarState] = []
        final: dict[int, tuple[AvatarState, int]] = {}  # row -> (its last applied state, that state's flow serial)
        flows_changed = False
        for state in states:
            row = self._index.get(state.id)
            if row is not None:
                old = self._states[row]  # None: filed by file_moves, whose columns tell its rev, and no flow
                if (int(self.rev[row]) if old is None else old.rev) >= state.rev:
                    continue
                had_flow = old is not None and old.flow is not None
                flows_changed |= had_flow
                self.flow_count -= had_flow
            else:
                row = self._append(state.id)
            self._states[row] = state
            serial = 0
            if state.flow is not None:
                self._serials += 1
                serial = self._serials
                self.flow_count += 1
                flows_changed = True
            final[row] = (state, serial)
            applied.append(state)
        if flows_changed:
            self.flows_generation += 1
        if applied:
            self.version += 1
            self._store(final)
            if self._watchers:
                self._notify({state.id for state in applied})
        return applied

    def _store(self, final: dict[int, tuple[AvatarState, int]]) -> None:
        """Write each row's state into the arrays, and its rest face. A few rows are stored one by one; more, with
        one assignment per array for all of them (a write of 20,000 avatars is then one pass per column, not
        20,000 per-row stores of each, while one avatar's write is not slowed by building lists)."""
        rows = np.fromiter(final, dtype=np.intp, count=len(final))
        written = [state for state, _ in final.values()]
        if len(final) <= _ROW_BY_ROW:
            for row, (state, serial) in final.items():
                self.rev[row] = state.rev
                self.origin[row] = state.origin
                self.target[row] = state.target
                self.start[row] = state.start
                self.span[row] = state.transition_s
                self.ease[row] = state.ease
                self.settle[row] = state.settle
                self.flow_end[row] = state.flow_end
                self.expires[row] = state.expires
                self._expiry_floor = min(self._expiry_floor, state.expires)
                self.has_flow[row] = state.flow is not None
                self.flow_serial[row] = serial
                self.regions[row] = state.regions
                self.speaking[row] = state.speaking
            self.rest_vad[rows], self.rest_fpa[rows] = self._rest_faces([_rest_pose(state) for state in written])
            return
        # The states' fields column by column: one C-level pass gathers them all, one transposes them.
        rev, start, span, ease, expires, flow, regions, speaking, origins, targets = zip(
            *map(_FIELDS, written), strict=True
        )
        self.rev[rows] = rev
        self.origin[rows] = _stacked(origins)
        target = self.target[rows] = _stacked(targets)
        self.start[rows], self.span[rows], self.ease[rows], self.expires[rows] = start, span, ease, expires
        self._expiry_floor = min(self._expiry_floor, min(expires))
        has_flow = self.has_flow[rows] = list(map(operator.is_not, flow, repeat(None)))
        flows = any(has_flow)
        if flows:
            self.settle[rows] = [state.settle for state in written]
            self.flow_end[rows] = [state.flow_end for state in written]
        else:  # AvatarState.settle and flow_end without a flow, as float64 adds them (the same IEEE sum)
            self.settle[rows] = self.start[rows] + self.span[rows]
            self.flow_end[rows] = math.inf
        self.flow_serial[rows] = [serial for _, serial in final.values()]
        if all(map(operator.is_, regions, repeat(regions[0]))):  # (a bulk write's usual case: DEFAULT_REGIONS)
            self.regions[rows] = regions[0]
        else:
            self.regions[rows] = np.array(regions, dtype=np.float64).reshape(len(rows), -1)
        self.speaking[rows] = speaking
        # Without flows, the rest poses are the targets (_rest_pose): stacked once.
        rest = _stacked([_rest_pose(state) for state in written]) if flows else target
        vad, fpa = faces(rest, self.beta)
        self.rest_vad[rows], self.rest_fpa[rows] = vad, fpa

    def _rest_faces(self, poses: list[np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
        """faces() of a few rest poses, each kept by its bits: a writer repeats a character's few targets, and one
        compose costs more than the rest of a single write. compose works pose by pose, so a face kept is the
        face computed, bit for bit. At most REST_FACES_KEPT poses, the oldest dropped first."""
        kept = self._kept_faces
        keys = [pose.tobytes() for pose in poses]
        missing = [i for i, key in enumerate(keys) if key not in kept]
        if missing:
            vad, fpa = faces(np.array([poses[i] for i in missing]), self.beta)
            for j, i in enumerate(missing):
                if len(kept) >= REST_FACES_KEPT:
                    del kept[next(iter(kept))]
                kept[keys[i]] = (vad[j], fpa[j])
        found = [kept[key] for key in keys]
        return np.array([v for v, _ in found]), np.array([f for _, f in found])

    def remove(self, avatar_id: str, rev: int | None = None) -> bool:
        """Drop the avatar (unless `rev` is older than the state held); True if it was dropped."""
        row = self._index.get(avatar_id)
        if row is None:
            return False
        if rev is not None and self.rev[row] > rev:
            return False
        self._drop(row)
        return True

    def prune(self, now: float) -> list[str]:
        """Drop the avatars expired at `now`; returns their ids.

        Every write prunes first (the memory hub's), so this is O(1) until the earliest expiry: only then are the
        expiries scanned, and their minimum kept for the next call (writes can only lower it, drops raise it).
        """
        if now < self._expiry_floor:
            return []
        n = len(self._states)
        expired = np.flatnonzero(self.expires[1:n] <= now) + 1
        ids = [self._id_of(int(row)) for row in expired]
        for avatar_id in ids:
            self._drop(self._index[avatar_id])
        n = len(self._states)
        self._expiry_floor = float(self.expires[1:n].min()) if n > 1 else math.inf
        return ids

    def replace(self, states: Iterable[AvatarState]) -> None:
        """Hold exactly `states` (a snapshot), dropping every other avatar."""
        capacity = self.origin.shape[0]
        self._allocate(capacity)
        self.flow_count = 0
        self.generation += 1
        self.flows_generation += 1
        self.version += 1
        watchers, self._watchers = self._watchers, set()  # one notice for the whole snapshot, below
        try:
            self.upsert(states)
        finally:
            self._watchers = watchers
        self._notify(None)

    # --- rows ---------------------------------------------------------------------------------------

    def _id_of(self, row: int) -> str:
        return self._ids[row]

    def _append(self, avatar_id: str) -> int:
        row = len(self._states)
        if row == self.origin.shape[0]:
            self._grow(2 * row)
        self._states.append(None)
        self._ids.append(avatar_id)
        self._index[avatar_id] = row
        self.generation += 1
        return row

    def _append_many(self, ids: list[str]) -> np.ndarray:
        """_append of each of `ids` (none held, no repeats), at once: their rows."""
        first, n = len(self._states), len(ids)
        if first + n > self.origin.shape[0]:
            self._grow(max(2 * self.origin.shape[0], first + n))
        self._states.extend(repeat(None, n))
        self._ids.extend(ids)
        self._index.update(zip(ids, range(first, first + n), strict=True))
        self.generation += 1
        return np.arange(first, first + n, dtype=np.intp)

    def _grow(self, capacity: int) -> None:
        for name in ROW_ARRAYS:
            old = getattr(self, name)
            if name in ("origin", "target"):
                new = _column_major(capacity)
            else:  # (the rows past the last are never read: regions ones, as _allocate has them)
                new = (np.ones if name == "regions" else np.zeros)((capacity, *old.shape[1:]), dtype=old.dtype)
            new[: old.shape[0]] = old
            setattr(self, name, new)

    def _drop(self, row: int) -> None:
        """Swap the last row into `row` and shrink by one."""
        avatar_id = self._ids[row]
        del self._index[avatar_id]
        if self.has_flow[row]:
            self.flow_count -= 1
            self.flows_generation += 1
        last = len(self._states) - 1
        if row != last:
            moved = self._ids[last]
            self._states[row], self._ids[row] = self._states[last], moved
            self._index[moved] = row
            for name in ROW_ARRAYS:
                a = getattr(self, name)
                a[row] = a[last]
        self._states.pop()
        self._ids.pop()
        self.generation += 1
        self.version += 1
        if self._watchers:
            self._notify({avatar_id})


#: The Crowd's arrays of one row per avatar (row 0 the neutral sentinel).
ROW_ARRAYS = (
    "rev",
    "origin",
    "target",
    "start",
    "span",
    "ease",
    "settle",
    "flow_end",
    "expires",
    "has_flow",
    "flow_serial",
    "regions",
    "speaking",
    "rest_vad",
    "rest_fpa",
)

#: Crowd._store writes up to this many rows one by one (see there).
_ROW_BY_ROW = 8
#: Rest faces Crowd._rest_faces keeps, by pose: ~0.5 KB each.
REST_FACES_KEPT = 1024


def _column_major(capacity: int) -> np.ndarray:
    """(capacity, 10) float64 zeros, column-major."""
    return np.zeros((POSE_SIZE, capacity)).T


#: The fields Crowd._store gathers of many states at once, in one C-level pass.
_FIELDS = operator.attrgetter(
    "rev", "start", "transition_s", "ease", "expires", "flow", "regions", "speaking", "origin", "target"
)


def _stacked(poses: Sequence[np.ndarray]) -> np.ndarray:
    """(n, 10) from n (10,) poses: np.array's, a third faster for thousands of small arrays."""
    return np.concatenate(poses).reshape(len(poses), POSE_SIZE)


def _rest_pose(state: AvatarState) -> np.ndarray:
    """The pose a settled state shows: its target, or the last value of a flow that does not loop."""
    if state.flow is None:
        return state.target
    pose = state.target.copy()
    sample = state.flow.sample(np.array([state.flow.duration]))
    pose[0:6] = sample.vad[0].reshape(6)
    pose[6], pose[7] = sample.inter_face[0], sample.bias[0]
    return pose
