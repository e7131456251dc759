"""Views over a crowd: ordered selections of ids (a subscription, or one GET) and their faces at a time t.

numpy + stdlib only and pure, like stream.crowd, whose arrays they read (never write).

Readings made here:
- Speed of a tick: the crowd stores origin and target column-major and View.poses returns its poses so
  (see stream.pose.faces), blended in place in its own copy of the targets; a view keeps,
  with its FlowBank, its flow avatars' start times and flow serials; when `flows_generation` or
  `generation` changes (every write that starts, replaces or stops a flow does) it compares the serials
  (`flow_serial`, one number per applied flow state) position by position and updates its bank with
  FlowBank.update, packing only the flows that changed: one avatar's new flow in a view of 20,000 costs a
  copy of the bank's tables (~8 ms), not a new bank (~0.3 s, about 20 missed ticks at 60 Hz, on every
  session subscribed to it). A view whose every requested avatar plays a flow copies the bank's sample as
  it is, without gathering by position.
- A flow write among the same flow avatars goes into the view's own bank in place (FlowBank.assign), unless
  a BankJob in a worker thread still reads that bank; then, or when the flows do not fit the bank's tables,
  the bank is made again as above.
- evaluate() computes the settled avatars' faces from the crowd's cache and the moving ones of every view
  in one stream.pose.faces call.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import TYPE_CHECKING

import numpy as np

from ..core.flows import Flow, FlowBank
from .pose import POSE_SIZE, blend, blended_faces, ease_weight, faces

if TYPE_CHECKING:
    from .crowd import AvatarState, Crowd

__all__ = ["IN_PLACE_FLOWS", "BankJob", "FaceWork", "PoseWork", "View", "evaluate", "prepare"]


#: A view's FlowBank takes up to this many changed flows in place (View._assign_in_place); more make a new bank.
IN_PLACE_FLOWS = 256


class View:
    """An ordered selection of ids over a crowd (a subscription, or one GET), with its rows cached.

    Ids absent from the crowd show the neutral face; `rows` re-resolves when the crowd's layout changes.
    """

    def __init__(self, crowd: Crowd, ids: Sequence[str] = ()) -> None:
        self.crowd = crowd
        self._ids: list[str] = list(ids)
        self._generation = -1
        self._rows = np.zeros(0, dtype=np.intp)
        self._slice: slice | None = None
        self._bank_key: tuple[int, int] = (-1, -1)
        self._bank: FlowBank | None = None
        self._ids_version = 0  # changes with set_ids: a BankJob made for other ids is not installed
        # Cache, with _bank: positions (in the view) of its flow rows, their flow serials and start times (one
        # per bank column, 16 bytes each); checked when the crowd's (generation, flows_generation) changes.
        self._flow_at = np.zeros(0, dtype=np.intp)
        self._flow_serial = np.zeros(0, dtype=np.int64)
        self._flow_start = np.zeros(0)
        self._lent: FlowBank | None = None  # the bank a BankJob in a worker thread reads: never assigned in place

    @property
    def ids(self) -> list[str]:
        return self._ids

    def __len__(self) -> int:
        return len(self._ids)

    @property
    def bank(self) -> FlowBank | None:
        """The FlowBank the view samples its flow avatars from, one column each; None until the first poses
        with flows (and again after set_ids). Read-only to callers: the view updates it or makes a new one."""
        return self._bank

    def set_ids(self, ids: Sequence[str]) -> None:
        self._ids = list(ids)
        self._ids_version += 1
        self._generation = -1
        self._bank_key = (-1, -1)
        self._bank = None  # positions change meaning with the ids: nothing of the old bank can serve

    @property
    def rows(self) -> np.ndarray:
        """(S,) intp rows of the view's ids in the crowd, 0 for absent ones."""
        if self._generation != self.crowd.generation:
            rows = self.crowd.rows(self._ids)
            self._rows = rows
            self._generation = self.crowd.generation
            # Ids subscribed in the order they were created sit in consecutive rows: gather by slicing.
            contiguous = len(rows) > 0 and rows[0] > 0 and int(rows[-1]) - int(rows[0]) == len(rows) - 1
            contiguous = contiguous and (len(rows) == 1 or bool((np.diff(rows) == 1).all()))
            self._slice = slice(int(rows[0]), int(rows[-1]) + 1) if contiguous else None
        return self._rows

    def take(self, array: np.ndarray, at: np.ndarray | None = None) -> np.ndarray:
        """array[rows] (or array[rows[at]]), a slice (no copy: do not write to it) when rows are consecutive."""
        rows = self.rows
        if at is None and self._slice is not None:
            whole: np.ndarray = array[self._slice]
            return whole
        rows = rows if at is None else rows[at]
        if array.ndim == 2 and not array.flags.c_contiguous:  # the column-major poses stay column-major
            picked: np.ndarray = array.T.take(rows, axis=1).T
            return picked
        return array.take(rows, axis=0)

    def settled_from(self) -> float:
        """The time from which none of the view's avatars moves (until the crowd changes); -inf if empty."""
        return float(self.take(self.crowd.settle).max()) if len(self._ids) else -math.inf

    def moving(self, t: float) -> np.ndarray:
        """(S,) bool: the avatars whose face moves at t (in a transition or playing a flow)."""
        settle: np.ndarray = self.take(self.crowd.settle) > t
        return settle

    def poses(self, t: float, at: np.ndarray | None = None) -> np.ndarray:
        """(K, 10) float64 poses at t of the view's avatars at positions `at` (default: all), column-major.

        Column-major (a (10, K) array seen as (K, 10)) so that stream.pose.faces loops over the avatars.
        """
        return self.pose_work(t, at, own=False).run()

    def pose_work(self, t: float, at: np.ndarray | None = None, *, own: bool = True) -> PoseWork:
        """poses(t, at) as work for later: what it reads of the crowd is read now, what it computes is left to
        PoseWork.run(), which may run in a worker thread (stream.session's binary FrameJob) while the loop
        goes on writing the crowd.

        With `own`, every array the work keeps is its own copy (a take of consecutive rows is a slice of the
        crowd's arrays, which a write changes in place); without it (the work runs at once), slices are kept.
        The view's FlowBank is brought up to date here, and the work samples it in run(): the caller must
        not let the bank be assigned in place meanwhile (lend() it; the session's next frame waits for this one).
        """
        c = self.crowd
        target = self.take(c.target, at)
        dest = np.empty((POSE_SIZE, len(target))).T  # a copy (flows write into it, then the blend), column-major
        dest[...] = target
        flows = self._flow_plan(at, t) if c.flow_count else None
        span, start, ease, origin = (self.take(a, at) for a in (c.span, c.start, c.ease, c.origin))
        if own and self._slice is not None and at is None:  # slices of the crowd's arrays: copies of them
            span, start, ease, origin = (a.copy(order="K") for a in (span, start, ease, origin))
        return PoseWork(t, dest, flows, span, start, ease, origin)

    def lend(self, bank: FlowBank | None) -> None:
        """Keep `bank` from being assigned in place while a PoseWork samples it in a thread (until returned)."""
        if bank is not None and self._lent is None:
            self._lent = bank

    def returned(self, bank: FlowBank | None) -> None:
        """The PoseWork that sampled `bank` is done (see lend)."""
        if bank is not None and self._lent is bank:
            self._lent = None

    def _flow_plan(self, at: np.ndarray | None, t: float) -> _FlowPlan | None:
        """What the work samples of the view's FlowBank for positions `at` at t (None: no requested avatar
        plays a flow). Brings the bank up to date first."""
        c = self.crowd
        rows = self.rows
        key = (c.generation, c.flows_generation)
        if key != self._bank_key:
            self._update_bank(rows)
            self._bank_key = key
        if self._bank is None:
            return None
        every = at is None and self._flow_at.size == len(self._ids)
        k: np.ndarray | None = None
        hit: np.ndarray | None = None
        if not every:
            pos = np.arange(len(self._ids)) if at is None else at
            # Column of each requested position in the bank, -1 for avatars without a flow.
            col = np.searchsorted(self._flow_at, pos)
            col = np.minimum(col, len(self._flow_at) - 1)
            hit = self._flow_at[col] == pos
            if not hit.any():
                return None
            every = pos.size == self._flow_at.size and bool(hit.all())
            k = col[hit]
        return _FlowPlan(self._bank, (t - self._flow_start)[None, :], None if every else hit, k)

    def _update_bank(self, rows: np.ndarray) -> None:
        """Bring the bank to the crowd's flows at `rows`, reusing the columns whose (position, serial) held."""
        if self._assign_in_place(rows):
            return
        job = self._bank_job(rows)
        self._install(job, job.run())

    def _assign_in_place(self, rows: np.ndarray) -> bool:
        """The common flow write: the same avatars play flows at the same positions and a few of them play new
        ones. Those go into the bank's own columns (FlowBank.assign: a cost of the few flows, where a new bank
        copies every table: ~17 ms at 20,000 flows). False, nothing changed, when this does not apply: another
        layout of flows, many new ones, a flow that does not fit the bank's tables, or a bank lent to a job."""
        c, bank = self.crowd, self._bank
        if bank is None or bank is self._lent:
            return False
        at = np.flatnonzero(c.has_flow[rows])
        if not np.array_equal(at, self._flow_at):
            return False
        serial = c.flow_serial[rows[at]]
        changed = np.flatnonzero(serial != self._flow_serial)
        if changed.size > IN_PLACE_FLOWS:
            return False
        flows = [c.flow_of(int(rows[at[i]])) for i in changed.tolist()]
        if flows and not bank.assign(changed, flows):
            return False
        self._bank_key = (c.generation, c.flows_generation)
        self._flow_serial, self._flow_start = serial, c.start[rows[at]]
        return True

    def bank_job(self, max_inline: int) -> BankJob | None:
        """When the view's FlowBank is out of date and bringing it up to date touches more than `max_inline`
        flows (packing new ones, or copying a bank's tables): the work as a BankJob for a worker thread, to
        hand back with install(). None when the bank is current or cheap to update where it is used."""
        c = self.crowd
        if not c.flow_count or (c.generation, c.flows_generation) == self._bank_key:
            return None
        if self._assign_in_place(self.rows):
            return None
        job = self._bank_job(self.rows)
        if job.size <= max_inline:
            return None
        job.view = self
        self._lent = job.bank
        return job

    def install(self, job: BankJob, bank: FlowBank | None) -> None:
        """Take the bank a BankJob built (job.run()), unless the view's ids changed meanwhile; if the crowd's
        flows changed meanwhile, the next sample updates it from there (reusing its columns)."""
        if job.bank is self._lent:
            self._lent = None
        if job.ids_version == self._ids_version:
            self._install(job, bank)

    def _bank_job(self, rows: np.ndarray) -> BankJob:
        c = self.crowd
        at = np.flatnonzero(c.has_flow[rows])
        serial = c.flow_serial[rows[at]]
        # A flow's start changes only with a write of its avatar, which gives it a new serial.
        job = BankJob((c.generation, c.flows_generation), self._ids_version, at, serial, c.start[rows[at]])
        bank = self._bank
        if not at.size:
            return job
        if bank is None:
            # The flows are gathered in run(), from a copy of the state list (one C-level copy): states never
            # change, and a write meanwhile replaces a list slot, not the object a row held.
            job.gather = (c._states.copy(), rows[at])
            job.size = at.size
        elif not np.array_equal(at, self._flow_at) or not np.array_equal(serial, self._flow_serial):
            # Column of each flow position in the old bank, kept where the same flow state sits there still.
            col = np.minimum(np.searchsorted(self._flow_at, at), self._flow_at.size - 1)
            source = np.where((self._flow_at[col] == at) & (self._flow_serial[col] == serial), col, -1)
            fresh = np.flatnonzero(source < 0)
            if at.size == self._flow_at.size and (source[source >= 0] == np.flatnonzero(source >= 0)).all():
                flows = list(bank.flows)  # same columns: a C-level copy, then the few new ones
            else:
                old = np.empty(len(bank.flows) + 1, dtype=object)
                old[:-1] = bank.flows
                flows = old.take(source).tolist()  # -1 takes the trailing None, replaced below
            for i in fresh.tolist():
                flows[i] = c.flow_of(int(rows[at[i]]))
            job.bank, job.flows, job.source, job.size = bank, flows, source, len(flows)
        else:
            job.bank = bank  # the same flows in the same columns: the bank holds
        return job

    def _install(self, job: BankJob, bank: FlowBank | None) -> None:
        self._bank = bank
        self._bank_key = job.key
        self._flow_at, self._flow_serial, self._flow_start = job.at, job.serial, job.start


class _FlowPlan:
    """The flow part of a PoseWork: the bank, the times to sample it at, and (unless every avatar plays a flow,
    in bank order) the poses that do (`hit`) and their bank columns (`k`)."""

    __slots__ = ("bank", "hit", "k", "since")

    def __init__(self, bank: FlowBank, since: np.ndarray, hit: np.ndarray | None, k: np.ndarray | None) -> None:
        self.bank, self.since, self.hit, self.k = bank, since, hit, k


class PoseWork:
    """View.poses at t, its crowd inputs read (View.pose_work): run() computes the poses from them alone and
    the FlowBank it holds, so it may run in a worker thread."""

    __slots__ = ("_dest", "_ease", "_origin", "_span", "_start", "flows", "t")

    def __init__(
        self,
        t: float,
        dest: np.ndarray,
        flows: _FlowPlan | None,
        span: np.ndarray,
        start: np.ndarray,
        ease: np.ndarray,
        origin: np.ndarray,
    ) -> None:
        self.t, self._dest, self.flows = t, dest, flows
        self._span, self._start, self._ease, self._origin = span, start, ease, origin

    @property
    def bank(self) -> FlowBank | None:
        """The FlowBank run() samples, if any."""
        return None if self.flows is None else self.flows.bank

    def run(self) -> np.ndarray:
        """The (K, 10) column-major poses (see View.poses); call once (the poses are blended into its copy)."""
        origin, dest, w = self.parts()
        return blend(origin, dest, w, out=dest)

    def parts(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(origin, target, w) of run()'s blend, the flows sampled into the target (call once, instead of run)."""
        dest, t = self._dest, self.t
        if self.flows is not None:
            _sample_into(dest, self.flows)
        span = self._span
        since = t - self._start
        spans = span > 0.0
        ratio = since / np.where(spans, span, 1.0)
        np.minimum(ratio, 1.0, out=ratio)  # np.clip's bits, from two ufuncs (np.clip costs more for a few rows)
        np.maximum(ratio, 0.0, out=ratio)
        u = np.where(spans, ratio, since >= 0.0)
        w = ease_weight(self._ease, u.astype(np.float64))
        return self._origin, dest, w


def _sample_into(dest: np.ndarray, plan: _FlowPlan) -> None:
    """The flow avatars' poses of `plan`, sampled from its bank, written into the (K, 10) poses `dest`."""
    s = plan.bank.sample(plan.since)
    if plan.hit is None:
        # Every requested avatar plays a flow, in bank order (pos is sorted): write the sample as it is
        # (the sample's layout is the poses': six runs of avatars, copied as they are).
        dest[:, 0:6].reshape(-1, 2, 3)[...] = s.vad[0]
        dest[:, 6] = s.inter_face[0]
        dest[:, 7] = s.bias[0]
        return
    k, hit = plan.k, plan.hit
    assert k is not None
    d = dest[hit]
    d[:, 0:6] = s.vad[0, k].reshape(-1, 6)
    d[:, 6] = s.inter_face[0, k]
    d[:, 7] = s.bias[0, k]
    dest[hit] = d


class BankJob:
    """A view's FlowBank brought up to date, as data: run() (thread-safe: it reads only the flows and the old
    bank, which never change) makes the bank; View.install takes it. `size` is the flows it packs or copies."""

    __slots__ = ("at", "bank", "flows", "gather", "ids_version", "key", "serial", "size", "source", "start", "view")

    def __init__(
        self, key: tuple[int, int], ids_version: int, at: np.ndarray, serial: np.ndarray, start: np.ndarray
    ) -> None:
        self.key, self.ids_version = key, ids_version
        self.at, self.serial, self.start = at, serial, start
        self.bank: FlowBank | None = None  # the bank to update (or that holds, with flows None)
        self.flows: list[Flow] | None = None
        self.source: np.ndarray | None = None  # with bank and flows: FlowBank.update's source
        self.gather: tuple[list[AvatarState | None], np.ndarray] | None = None  # (states, rows) of a new bank
        self.size = 0
        self.view: View | None = None  # set by View.bank_job: where the bank goes (run() never touches it)

    def run(self) -> FlowBank | None:
        if self.gather is not None:
            states, rows = self.gather
            return FlowBank([states[row].flow for row in rows.tolist()])
        if self.flows is None:
            return self.bank
        if self.bank is None or self.source is None:
            return FlowBank(self.flows)
        return self.bank.update(self.flows, self.source)


def evaluate(views: Sequence[View], t: float) -> tuple[np.ndarray, np.ndarray]:
    """Faces at t of all views' avatars, concatenated in order: vad (S, 2, 3), fpa (S, 2, 12) float64.

    Settled avatars come from their crowd's cache; the moving ones of every view go through one
    stream.pose.faces call. All views must use the same beta. Returns new arrays.
    """
    return prepare(views, t, own=False).run()


def prepare(views: Sequence[View], t: float, *, own: bool = True) -> FaceWork:
    """evaluate(views, t) as work for later (a worker thread): the crowds are read now, FaceWork.run() computes
    the same faces, bit for bit, from what was read. With `own` (the default), nothing it keeps is a view
    into a crowd's arrays (see View.pose_work), so writes meanwhile do not reach it."""
    total = sum(len(view) for view in views)
    if not views or not total:
        return FaceWork(views[0].crowd.beta if views else None, [], None, None)
    moving: list[np.ndarray] = []
    poses: list[PoseWork] = []
    sampled: list[tuple[View, FlowBank]] = []
    all_moving = True
    offset = 0
    for view in views:
        at = np.flatnonzero(view.take(view.crowd.settle) > t)
        work = None
        if at.size == len(view):
            work = view.pose_work(t, own=own)
        else:
            all_moving = False
            if at.size:
                work = view.pose_work(t, at, own=own)
        if work is not None:
            poses.append(work)
            if work.bank is not None:
                sampled.append((view, work.bank))
        moving.append(at + offset)
        offset += len(view)
    if all_moving:
        # Every avatar moves (a crowd mid-transition): the faces are the output, no cache gathered.
        return FaceWork(views[0].crowd.beta, poses, None, None, sampled)
    rest = (_gathered(views, "rest_vad"), _gathered(views, "rest_fpa"))
    return FaceWork(views[0].crowd.beta, poses, np.concatenate(moving), rest, sampled)


class FaceWork:
    """evaluate()'s faces, their inputs read (prepare): run() computes them, in any thread, once."""

    __slots__ = ("_beta", "_poses", "_rest", "_where", "sampled")

    def __init__(
        self,
        beta: np.ndarray | None,
        poses: list[PoseWork],
        where: np.ndarray | None,
        rest: tuple[np.ndarray, np.ndarray] | None,
        sampled: Sequence[tuple[View, FlowBank]] = (),
    ) -> None:
        self._beta, self._poses, self._where, self._rest = beta, poses, where, rest
        #: (view, bank) for each FlowBank run() samples: what a caller running it in a thread lends (View.lend).
        self.sampled = tuple(sampled)

    @property
    def moves(self) -> bool:
        """Whether any face is computed (else run() is a gather of rest faces)."""
        return bool(self._poses)

    def run(self, fpa32: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """vad (S, 2, 3), fpa (S, 2, 12) float64: evaluate()'s answer. With `fpa32` ((S, 2, 12) float32, e.g.
        FullFrames.fpa), the FPAs are written there instead, as their float32 cast, and fpa32 is returned."""
        if self._beta is None or (not self._poses and self._rest is None):
            return np.zeros((0, 2, 3)), np.zeros((0, 2, 12)) if fpa32 is None else fpa32
        if self._rest is None and len(self._poses) == 1:
            # One view, every avatar moving: each block of poses is blended and composed while in the cache.
            return blended_faces(*self._poses[0].parts(), self._beta, fpa32=fpa32)
        poses = [work.run() for work in self._poses]
        if self._rest is None:
            return faces(poses[0] if len(poses) == 1 else np.concatenate(poses), self._beta, fpa32=fpa32)
        vad, fpa = self._rest
        if poses:
            where = self._where
            vad[where], fpa[where] = faces(np.concatenate(poses), self._beta)
        if fpa32 is not None:
            fpa32[...] = fpa
            return vad, fpa32
        return vad, fpa


def _gathered(views: Sequence[View], name: str) -> np.ndarray:
    """The crowd array `name` at every view's rows, concatenated: a new array (one copy, not two, for one view)."""
    if len(views) == 1:
        taken = views[0].take(getattr(views[0].crowd, name))
        return taken if taken.flags.owndata else taken.copy()  # a slice of the crowd's array must not be written
    return np.concatenate([view.take(getattr(view.crowd, name)) for view in views])
