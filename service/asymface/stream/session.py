"""The sans-I/O stream session: receive(message, now), advance(now) -> messages, next_deadline().

Pure: never reads a clock, never sleeps, never touches a socket (the websockets `protocol.py` split).
The driver in api/stream.py moves bytes and passes the time; tests pass a fake one.

Readings made here:
- Ticks follow a fixed grid, k / fps in wall-clock seconds (t0 = 0: the Unix epoch), so they never drift,
  and every session at one fps ticks at the same instants, in every instance: the driver wakes them with
  one timer per tick, and two instances' frames for one tick carry the same t. A frame shows the faces
  at its tick's time. When advance() is called late, the ticks passed over are dropped, counted in the
  next frame's `skipped` and in `skipped` overall: at most one frame per call, so nothing queues whatever
  the client does, and a slow reader gets the latest faces.
- A (re)subscription or hello makes the next advance() send a full frame at once (at t = now), then the
  grid goes on. With changes_only a frame lists only the avatars whose float32 face differs from the
  one last sent, and a tick with no change sends nothing (seq counts frames sent, not ticks).
- Push (hello.push, on by default): a write to a subscribed shared avatar (the driver passes the crowd's
  notices to touched()) makes the next advance() send a frame at once, off the grid, at the time the
  driver noticed the write (one time for every session it wakes, so they share the faces: FaceMemo) or
  at the advance's time, so a pipeline's PUT shows within the write's own latency instead of up to a tick
  later. Pushes are rationed by a token bucket over every frame the session sends: it holds PUSH_BURST
  (2) frames, refills at twice the fps, and each frame sent, tick or push, takes one; a write that finds
  less than one shows at the next tick (ticks always go). So a client gets at most 2 * fps * W +
  PUSH_BURST frames in any W seconds whatever the writers do, and writes are pushed whenever the frames
  stay under that: about fps pushes a second beside a moving subscription's ticks, twice that for a
  changes_only one at rest (a rule of one push per tick interval made a second write between two ticks
  wait up to a tick). The full frame a client causes itself (after a hello or a subscribe) takes no
  token: the message rate limit bounds those. The bucket is kept lazily: touched() refills it for the
  time passed and charges the frames counted since (`frames`), which never lets more through than the
  continuous bucket. A push that serves a tick already due is that tick's frame. The grid itself does
  not move.
- The subscription lists the shared avatars in the order subscribed, then "self" (the private avatar
  of play and set) while it exists; an index in a binary frame is a position in that list, which the
  server resends in `subscribed` after every change.
- Time is one clock: the driver passes wall-clock seconds read from a monotonic clock plus a fixed
  offset, so the grid cannot jump with the wall clock and faces agree with the hub's wall-clock states.
- Outputs: a hello may ask for retargeting outputs (stream.outputs); JSON frames then carry each avatar's
  `outputs`, computed for the whole frame with one apply() per target and layered with each avatar's stored
  regions and speaking times the hello's. Without outputs a frame is computed exactly as before. With
  changes_only an avatar counts as changed when its face or its layering changed.
- Idle: a session with nothing subscribed that has received nothing for idle_timeout_s closes (1000).
  With keys required, the first message must be a hello with a valid read key, else it closes (1008).
- Hello deadline: a session that has not had a valid hello within hello_timeout_s of its start closes
  (1008), so sockets that never speak free their connection slot (with keys or without: every client
  of the protocol starts with a hello).
- Large JSON frames: encoding the `avatars` object costs about as much per avatar as computing the face,
  so a frame of more than `Limits.inline_json_avatars` avatars is not encoded inside advance():
  advance() returns a FrameJob in its place, which the driver runs in a worker thread (it holds its own
  copies: ids, faces) and hands back to finish(), which keeps the payload for the resting path. A JSON
  frame whose payload is over INLINE_JSON_BYTES (a finished job's, or a resting one reused) comes as
  TextParts, the frame's text as UTF-8 pieces (header, payload, closing brace) that the driver writes
  as fragments of one text message, so the payload is never copied into a frame. Such a session spends
  its own ticks on its frames: the driver calls advance() again only after the frame is sent, and the
  ticks passed meanwhile count in `skipped`.
- Large moving frames: a full frame of more than `Limits.inline_binary_avatars` (binary) or
  `Limits.inline_json_avatars` (JSON) avatars whose faces move is computed outside advance() too.
  advance() reads the crowd (views.prepare: the inputs copied, the flow banks brought up to date and
  lent) and returns a FrameJob whose run() computes the faces and encodes the frame (binary: straight into
  its float32 records; JSON: its `avatars`, outputs included), in a worker thread; finish() returns the
  frame and keeps what the resting path reuses. So the loop pays for reading a 20,000-avatar crowd (about
  a millisecond), not for its faces. The job's faces are those of the crowd as advance() read it, bit for
  bit what the frame would have held inline; a write meanwhile shows in the next frame (its push). Such
  subscriptions are never memoized (FaceMemo.MAX_IDS is far below either limit), so no other session
  waits for the job's faces.
"""

from __future__ import annotations

import dataclasses
import math
import struct
from collections.abc import Callable, Mapping
from collections.abc import Set as AbstractSet
from dataclasses import dataclass

import numpy as np

from ..core.asymmetry import BIAS_VALENCE_WEIGHT_RANGE, DEFAULT_BIAS_VALENCE_WEIGHT
from ..core.decimals import round_time
from ..core.errors import AsymfaceError
from ..core.flows import MAX_KEYFRAMES, MAX_SECONDS, FlowBank, parse_flow
from ..core.retarget import Profile, builtin_profiles
from .crowd import AvatarState, Crowd
from .frames import (
    FLAG_CHANGES_ONLY,
    FLOATS_PER_AVATAR,
    HEADER,
    MAGIC,
    VERSION,
    FullFrames,
    encode_binary,
    json_avatars,
    json_frame,
    json_frame_bytes,
)
from .outputs import OutputPlan, Regions4, layer
from .pose import DEFAULT_TRANSITION_S, MAX_TRANSITION_S, Resolver, number_within, parse_ease, parse_mix, parse_target
from .protocol import (
    CLOSE_NORMAL,
    CLOSE_POLICY,
    PROTOCOL_VERSION,
    SELF,
    Close,
    Command,
    Hello,
    InvalidMessage,
    Ping,
    Play,
    ProtocolViolation,
    Set,
    Subscribe,
    Unsubscribe,
    error_message,
    parse_message,
    server_message,
)
from .views import BankJob, FaceWork, View, evaluate, prepare

__all__ = [
    "EARLY_S",
    "INLINE_JSON_BYTES",
    "FaceMemo",
    "FrameJob",
    "Limits",
    "StreamSession",
    "TextParts",
    "TooManySubscriptions",
]

#: Seconds before a deadline at which advance() already serves it: event-loop timers fire to the
#: millisecond, sometimes just before the time asked, and waking again for the last microseconds wastes CPU.
EARLY_S = 0.001
#: Frames the push bucket holds: pushes a session may send at once beyond its refill (see Push).
PUSH_BURST = 2.0
#: A resting JSON payload larger than this is joined to its header in the driver's worker thread, not in advance().
INLINE_JSON_BYTES = 1 << 18

#: A full frame's header (stream.frames.HEADER) as its constant first 4 bytes (magic, version, flags 0) and the
#: packing of the rest: a third of the time of packing all eight fields (the resting path runs per client per tick).
_HEADER_HEAD = HEADER.pack(MAGIC, VERSION, 0, 0, 0.0, 0, 0, 0)[:4]
_pack_header_tail = struct.Struct("<" + HEADER.format[1:].removeprefix("2sBB")).pack
assert HEADER.format == "<2sBBIdIHH"  # (the split above assumes this layout)


def _header(seq: int, t: float, count: int, skipped: int) -> bytes:
    """A full binary frame's header (stream.frames.HEADER), flags 0, skipped saturating at 0xFFFF."""
    # (A conditional, not min(): this runs once per client per tick.)
    skipped = skipped if skipped < 0xFFFF else 0xFFFF
    return _HEADER_HEAD + _pack_header_tail(seq & 0xFFFFFFFF, t, count, FLOATS_PER_AVATAR, skipped)


#: Grid times already rounded (round_time(k / fps)), for steady(): a correctly rounded decimal round costs more than
#: the rest of a resting tick, and every session on one grid rounds the same few times. Cleared when GRID_TIMES_KEPT
#: are held; any thread may read it (a lost entry is only computed again).
_GRID_TIMES: dict[float, float] = {}
GRID_TIMES_KEPT = 64


def _grid_time(raw: float) -> float:
    """round_time(raw), remembered (see _GRID_TIMES)."""
    t = _GRID_TIMES.get(raw)
    if t is None:
        if len(_GRID_TIMES) >= GRID_TIMES_KEPT:
            _GRID_TIMES.clear()
        t = _GRID_TIMES[raw] = round_time(raw)
    return t


class TooManySubscriptions(AsymfaceError):
    """A subscribe that would hold more than max_subscriptions avatars; nothing of it is applied."""

    code = "too_many_subscriptions"

    def __init__(self, limit: int, wanted: int) -> None:
        self.limit = limit
        super().__init__(f"a connection may subscribe to at most {limit} avatars; this would make {wanted}")


@dataclass(frozen=True)
class Limits:
    """Per-session limits; the defaults are those of Settings."""

    max_message_bytes: int = 1 << 20
    max_subscriptions: int = 100_000
    idle_timeout_s: float = 60.0
    messages_per_s: float = 50.0
    message_burst: int = 200
    max_keyframes: int = MAX_KEYFRAMES
    max_flow_seconds: float = MAX_SECONDS
    max_pending_replies: int = 64
    hello_timeout_s: float = 5.0
    #: Full or changes_only JSON frames of more avatars than this are encoded off the loop (a FrameJob).
    inline_json_avatars: int = 1000
    #: A FlowBank refresh that packs or copies more flows than this is built off the loop (bank_jobs).
    inline_bank_flows: int = 2000
    #: Full binary frames of more avatars than this, some of them moving, are computed and encoded off the
    #: loop (a FrameJob): ~0.2 ms of faces at 1,000 moving avatars, a few ms at 20,000.
    inline_binary_avatars: int = 2000


class FrameJob:
    """A frame to build in a worker thread: run() there, then StreamSession.finish(job, result).

    A JSON job's run() encodes the `avatars` object; a `binary` one's computes the faces and returns the whole
    binary frame. run() reads its own copies (ids, faces, outputs, the crowd inputs of views.prepare) and
    nothing the session may change meanwhile (the flow banks it samples are lent: `lent`, returned by
    finish()); a job with `read_at` also reads the crowd's rest faces, and finish() drops it if the crowd
    changed since.
    """

    __slots__ = ("_build", "binary", "keep", "lent", "read_at", "seq", "skipped", "t")

    def __init__(
        self,
        seq: int,
        t: float,
        skipped: int,
        build: Callable[[], bytes],
        keep: tuple[tuple[int, int, int], float, int, tuple[str, ...] | None] | None = None,
        read_at: int | None = None,
        *,
        binary: bool = False,
        lent: tuple[tuple[View, FlowBank], ...] = (),
    ) -> None:
        self.seq, self.t, self.skipped = seq, t, skipped
        self._build = build
        self.binary = binary
        #: (view, bank) pairs: the flow banks run() samples, lent by their views until finish()
        self.lent = lent
        #: The crowd version at which run() reads the crowd itself (its rest faces); None: run() reads only
        #: the job's own copies. Such a job's frame holds only if the crowd did not change meanwhile.
        self.read_at = read_at
        #: (rest key, rest_from, count, memo key) when the payload may serve the resting path and the memo.
        self.keep = keep

    def run(self) -> bytes:
        """The encoded `avatars` object, or the binary frame (thread-safe)."""
        return self._build()


class TextParts:
    """A text message given as UTF-8 pieces to write one after the other (a large JSON frame: its header,
    its `avatars` payload as encoded, its closing brace). len() is the message's size in bytes."""

    __slots__ = ("parts", "size")

    def __init__(self, *parts: bytes) -> None:
        self.parts = parts
        self.size = sum(len(p) for p in parts)

    def __len__(self) -> int:
        return self.size

    def text(self) -> str:
        """The whole message as one str (for a driver that cannot write fragments)."""
        return b"".join(self.parts).decode()


def _text_frame(seq: int, t: float, payload: bytes, skipped: int) -> str | TextParts:
    """A JSON frame: a str, or TextParts when its payload is too large to copy into one on the event loop."""
    if len(payload) <= INLINE_JSON_BYTES:
        return json_frame(seq, t, payload, skipped=skipped)
    head = json_frame_bytes(seq, t, b"", skipped=skipped)[:-1]  # without the closing brace: ..."avatars":
    return TextParts(head, payload, b"}")


class FaceMemo:
    """The faces of one tick, shared by the sessions that subscribe to the same avatars (a fan-out).

    Sessions tick on one grid, so every viewer of an avatar computes its face at the same t; the first
    session of a tick computes it, the others reuse it. Keyed by (t, crowd version, subscription): any
    write to the crowd changes the version, so a memo never outlives a change. Only subscriptions of at
    most MAX_IDS shared avatars are memoized (a big one is rarely shared and its key costs a hash of every
    id); a session with a private "self" never is. Holds the faces of the latest t only: at most one
    (S <= MAX_IDS, 2, 12) array per distinct subscription of that tick. The arrays are read-only.
    """

    MAX_IDS = 64

    def __init__(self) -> None:
        self._t = -math.inf
        self._faces: dict[tuple[int, tuple[str, ...]], np.ndarray] = {}
        self._parts: dict[tuple[int, tuple[str, ...], bool], tuple[bytes, int, float]] = {}

    def get(self, t: float, version: int, ids: tuple[str, ...]) -> np.ndarray | None:
        return self._faces.get((version, ids)) if t == self._t else None

    def put(self, t: float, version: int, ids: tuple[str, ...], fpa: np.ndarray) -> None:
        if self._at(t):
            fpa.flags.writeable = False
            self._faces[(version, ids)] = fpa

    def part(self, t: float, version: int, ids: tuple[str, ...], binary: bool) -> tuple[bytes, int, float] | None:
        """A full frame's encoded avatars (binary records or the JSON `avatars` object), their count, and
        the time from which they rest: what a session without outputs or changes_only sends after its header."""
        return self._parts.get((version, ids, binary)) if t == self._t else None

    def put_part(
        self, t: float, version: int, ids: tuple[str, ...], binary: bool, part: tuple[bytes, int, float]
    ) -> None:
        if self._at(t):
            self._parts[(version, ids, binary)] = part

    def _at(self, t: float) -> bool:
        """Make t the memo's tick if it is newer (dropping the older tick's entries); True if t is the tick."""
        if t > self._t:
            self._t = t
            self._faces.clear()
            self._parts.clear()
        return t == self._t


class StreamSession:
    """One client's stream: subscription, encoding, tick grid, the private avatar "self".

    authorize(key) -> bool checks a hello's key; None means the session is authorized already (no
    keys configured, or a valid key came in a header). `profiles` are the targets a hello's outputs may name
    (default: the built-in profiles). `memo`, shared by the sessions of one process, shares faces between
    sessions that compute the same ones at the same t (FaceMemo).
    """

    # Slots, the resting tick's first (steady() reads them once per client per tick): a fan-out's thousands of
    # sessions are each read once a tick between other work, and a few adjacent fields cost fewer cache misses
    # than a 46-entry instance dict.
    __slots__ = (  # noqa: RUF023  (in the order of their layout, the hot ones adjacent: see above)
        "_outbox",
        "close",
        "_hello_by",
        "_streaming",
        "_due",
        "_push",
        "_rest_count",
        "changes_only",
        "crowd",
        "_own",
        "fps",
        "_t0",
        "_next",
        "_held_until",
        "_rest_from",
        "_rest_key",
        "_epoch",
        "_pending_skips",
        "skipped",
        "_push_t",
        "frames",
        "_prev_t",
        "_rest_payload",
        "_memo",
        "_memo_key",
        "profiles",
        "resolve",
        "limits",
        "_authorize",
        "encoding",
        "push",
        "outputs",
        "regions",
        "speaking",
        "hello_missed",
        "_shared",
        "_self",
        "_subscribed",
        "_push_tokens",
        "_push_tokens_t",
        "_push_frames",
        "_last",
        "_active",
        "_tokens",
        "_token_t",
        "_self_rev",
        "_full",
        "_gather_on_loop",
    )

    def __init__(
        self,
        crowd: Crowd,
        resolve: Resolver,
        now: float,
        limits: Limits | None = None,
        authorize: Callable[[str], bool] | None = None,
        profiles: Mapping[str, Profile] | None = None,
        memo: FaceMemo | None = None,
    ) -> None:
        self.crowd = crowd
        self._memo = memo
        self._memo_key: tuple[str, ...] | None = None  # the subscription, when the memo may hold its faces
        self.profiles = builtin_profiles() if profiles is None else profiles
        self.resolve = resolve
        self.limits = limits or Limits()
        self._authorize = authorize
        self.fps = 60
        self.encoding = "json"
        self.changes_only = False
        self.push = True
        self.outputs: OutputPlan | None = None
        self.regions: Regions4 | None = None  # the hello's layer over every avatar's own
        self.speaking = False
        self.close: Close | None = None
        self.frames = 0  # frames sent
        self.skipped = 0  # ticks dropped, overall
        self.hello_missed = False  # closed at the hello deadline
        self._own = Crowd(crowd.beta, max_avatars=1)
        self._shared = View(crowd)
        self._self = View(self._own, [SELF])
        self._subscribed: set[str] = set()
        self._outbox: list[str] = []
        self._t0 = 0.0  # the grid's origin: ticks are at t0 + k / fps (see the module's readings)
        self._next = math.floor(now * self.fps) + 1  # index k of the next tick on the grid
        self._due = False  # send a full frame at the next advance
        self._push = False  # send a frame at the next advance: a subscribed avatar changed (see touched)
        self._push_t: float | None = None  # when the change was noticed, if the driver said
        # The push bucket (see Push): its tokens as of the time _push_tokens_t and of the frame count _push_frames.
        self._push_tokens = PUSH_BURST
        self._push_tokens_t = now
        self._push_frames = 0
        self._pending_skips = 0
        self._last: np.ndarray | None = None  # (S, 24) float32 last sent, for changes_only
        self._prev_t = now
        self._active = now
        self._hello_by: float | None = now + self.limits.hello_timeout_s  # None once a hello was applied
        self._held_until = -math.inf  # no frame before this (hold): the driver paces a session by its frames' cost
        self._tokens = float(self.limits.message_burst)
        self._token_t = now
        self._self_rev = 0
        self._epoch = 0
        self._streaming = False
        self._rest_key: tuple[int, int, int] | None = None
        self._rest_from = math.inf
        self._rest_payload = b""
        self._rest_count = -1  # records in _rest_payload when it is binary, else -1
        self._full: FullFrames | None = None  # the buffer of full binary frames, for the subscription's size
        self._gather_on_loop = False  # a gathering FrameJob was outdated by a write: gather the next one here

    # --- the subscription ---------------------------------------------------------------------------

    @property
    def avatars(self) -> list[str]:
        """The subscription in index order: shared ids as subscribed, then "self" while it exists."""
        return [*self._shared.ids, SELF] if SELF in self._own else list(self._shared.ids)

    @property
    def streaming(self) -> bool:
        """True while the subscription is not empty (frames are due on the grid)."""
        return self._streaming

    @property
    def subscribed(self) -> AbstractSet[str]:
        """The shared avatars subscribed to (a live view: do not change it)."""
        return self._subscribed

    @property
    def own_state(self) -> AvatarState | None:
        """The private avatar "self"'s state (set and play write it), or None while it does not exist."""
        return self._own.get(SELF)

    @property
    def epoch(self) -> int:
        """Changes whenever the subscription or the session's settings change (a hello)."""
        return self._epoch

    # --- input --------------------------------------------------------------------------------------

    def receive(self, data: str | bytes, now: float, parsed: Command | AsymfaceError | None = None) -> None:
        """Take one client message received at `now`: replies queue for advance(), or `close` is set.

        `parsed`: what protocol.parse_message(data, limits.max_message_bytes) returned or raised, when the
        driver parsed a large message in a worker thread.
        """
        if self.close is not None:
            return
        if len(self._outbox) >= self.limits.max_pending_replies:
            self.close = Close(CLOSE_POLICY, "the client sends messages faster than it reads the replies")
            return
        self._active = now
        self._tokens = min(
            float(self.limits.message_burst), self._tokens + (now - self._token_t) * self.limits.messages_per_s
        )
        self._token_t = now
        if self._tokens < 1.0:
            self.close = Close(CLOSE_POLICY, f"more than {self.limits.messages_per_s:g} messages per second")
            return
        self._tokens -= 1.0
        try:
            if parsed is None:
                command = parse_message(data, self.limits.max_message_bytes)
            elif isinstance(parsed, AsymfaceError):
                raise parsed
            else:
                command = parsed
        except ProtocolViolation as exc:
            self.close = exc.close
            return
        except InvalidMessage as exc:
            if self._authorize is not None:
                self.close = Close(CLOSE_POLICY, "unauthorized: the first message must be a hello with a read key")
            else:
                self._outbox.append(error_message(exc))
            return
        if self._authorize is not None:
            if not (isinstance(command, Hello) and command.key is not None and self._authorize(command.key)):
                self.close = Close(CLOSE_POLICY, "unauthorized: the first message must be a hello with a read key")
                return
            self._authorize = None
        try:
            self._apply(command, now)
        except AsymfaceError as exc:
            self._outbox.append(error_message(exc))

    def _apply(self, command: Command, now: float) -> None:
        if isinstance(command, Hello):
            # Checked first: a hello with a bad output is answered with an error and changes nothing.
            plan = OutputPlan(command.outputs, self.profiles, "hello.outputs") if command.outputs else None
            self.fps, self.encoding, self.changes_only = command.fps, command.encoding, command.changes_only
            self.push = command.push
            self.outputs, self.regions, self.speaking = plan, command.regions, command.speaking
            self._next = math.floor(now * self.fps) + 1
            self._hello_by = None
            self._restart()
            self._outbox.append(
                server_message(
                    "ready",
                    version=PROTOCOL_VERSION,
                    fps=self.fps,
                    encoding=self.encoding,
                    changes_only=self.changes_only,
                    push=self.push,
                    floats_per_avatar=FLOATS_PER_AVATAR,
                    max_subscriptions=self.limits.max_subscriptions,
                    outputs=list(plan.targets) if plan is not None else [],
                    t=now,
                )
            )
        elif isinstance(command, Subscribe):
            # command.avatars holds each id once (protocol._ids); an empty subscription takes them as they are.
            subscribed = self._subscribed
            new = [i for i in command.avatars if i not in subscribed] if subscribed else list(command.avatars)
            wanted = len(self._shared.ids) + len(new)
            if wanted > self.limits.max_subscriptions:
                raise TooManySubscriptions(self.limits.max_subscriptions, wanted)
            self._subscribed.update(new)
            self._shared.set_ids([*self._shared.ids, *new])
            self._changed()
        elif isinstance(command, Unsubscribe):
            drop = set(command.avatars) if command.avatars is not None else {*self._subscribed, SELF}
            if SELF in drop:
                self._own.remove(SELF)
            self._subscribed -= drop
            self._shared.set_ids([i for i in self._shared.ids if i not in drop])
            self._changed()
        elif isinstance(command, Play):
            self._play(command, now)
        elif isinstance(command, Set):
            target = parse_target(command.target, self.resolve, "set.target")
            self._write_self(self._own.transition(SELF, target, now, math.inf))
        elif isinstance(command, Ping):
            self._outbox.append(server_message("pong", t=round_time(now), frames=self.frames, skipped=self.skipped))

    def _play(self, command: Play, now: float) -> None:
        flow = parse_flow(
            command.flow,
            self.resolve,
            max_keyframes=self.limits.max_keyframes,
            max_seconds=self.limits.max_flow_seconds,
        )
        if command.loop is not None:
            flow = dataclasses.replace(flow, loop=command.loop)
        state = self._own.playback(
            SELF,
            flow,
            now,
            math.inf,
            transition_s=number_within(
                command.transition_s, "play.transition_s", (0.0, MAX_TRANSITION_S), DEFAULT_TRANSITION_S
            ),
            ease=parse_ease(command.ease, "play.ease"),
            bias_valence_weight=number_within(
                command.bias_valence_weight,
                "play.bias_valence_weight",
                BIAS_VALENCE_WEIGHT_RANGE,
                DEFAULT_BIAS_VALENCE_WEIGHT,
            ),
            symmetric_mix=parse_mix(command.symmetric_source, "play.symmetric_source"),
            regions=command.regions,
            speaking=command.speaking,
        )
        self._write_self(state)

    def _write_self(self, state: AvatarState) -> None:
        existed = SELF in self._own
        self._self_rev += 1
        self._own.upsert([dataclasses.replace(state, rev=self._self_rev)])
        if existed:
            self._due = True
        else:
            self._changed()

    def _changed(self) -> None:
        """The subscription changed: tell the client the new index table and send a full frame."""
        self._outbox.append(server_message("subscribed", avatars=self.avatars))
        self._restart()

    def _restart(self) -> None:
        self._streaming = bool(self._shared.ids) or SELF in self._own
        self._epoch += 1  # invalidates the reusable frame: the subscription or the encoding changed
        self._last = None
        self._due = self._streaming
        shared = self._shared.ids
        memoized = self._memo is not None and SELF not in self._own and 0 < len(shared) <= FaceMemo.MAX_IDS
        self._memo_key = tuple(shared) if memoized else None

    def touched(self, ids: AbstractSet[str] | None, now: float | None = None) -> bool:
        """Shared avatars changed (`ids`; None: any of them), noticed at `now` if given. True when the session
        now wants advance(): a push frame is due (see the module's readings); the driver calls this from the
        crowd's watch. The push frame shows the faces at `now` (so every session woken by one write computes
        the same faces, which FaceMemo shares), or at the time of its advance() without it; the push bucket
        is refilled as of `now` (without it, as of the last frame).
        """
        if not self.push or self._push or self.close is not None or not self._shared.ids:
            return False
        if ids is not None and self._subscribed.isdisjoint(ids):
            return False
        if self._refilled(self._prev_t if now is None else now) < 1.0:
            return False  # the bucket is empty: the write shows at the next tick
        self._push = True
        self._push_t = now
        return True

    def _refilled(self, now: float) -> float:
        """The push bucket's tokens at `now`: refilled at twice the fps since the last time (up to PUSH_BURST),
        less one per frame sent since; kept as of now."""
        tokens = self._push_tokens - (self.frames - self._push_frames)
        if now > self._push_tokens_t:
            tokens += (now - self._push_tokens_t) * 2 * self.fps
            self._push_tokens_t = now
        self._push_tokens = min(PUSH_BURST, tokens)
        self._push_frames = self.frames
        return self._push_tokens

    # --- output -------------------------------------------------------------------------------------

    def next_deadline(self) -> float | None:
        """When advance() has something to do next (-inf: now); None: only a message can change that."""
        if self._outbox or self.close is not None:
            return -math.inf
        if self._streaming:
            tick = -math.inf if self._due or self._push else self._t0 + self._next / self.fps
            deadline = max(tick, self._held_until)
        else:
            deadline = self._active + self.limits.idle_timeout_s
        return deadline if self._hello_by is None else min(deadline, self._hello_by)

    @property
    def tick_deadline(self) -> float:
        """The time of the next tick on the grid."""
        return self._t0 + self._next / self.fps

    def hold(self, until: float) -> None:
        """Send no frame before `until` (replies still go out); the ticks passed meanwhile count in `skipped`.
        The driver holds a session whose frames are large for as long as sending one costs the loop, so a
        big subscriber's frame rate falls with its size instead of the loop's time for everyone else."""
        self._held_until = until

    def bank_jobs(self) -> list[BankJob]:
        """The FlowBank refreshes the next frame needs that are too big for the event loop (a subscription to
        thousands of flow avatars, or a write to one of them): the driver runs each job.run() in a worker
        thread and hands the bank to install_bank() before advance(). Empty when nothing is heavy."""
        if not self._streaming or not (self.crowd.flow_count or self._own.flow_count):
            return []
        limit = self.limits.inline_bank_flows
        return [job for job in (view.bank_job(limit) for view in self._views()) if job is not None]

    def install_bank(self, job: BankJob, bank: FlowBank | None) -> None:
        """Take a bank job.run() made (see bank_jobs)."""
        if job.view is not None:
            job.view.install(job, bank)

    @property
    def replies_pending(self) -> bool:
        """True while replies to received messages wait for advance() (the driver sends them before reading on)."""
        return bool(self._outbox)

    def advance(self, now: float) -> list[str | bytes | FrameJob | TextParts]:
        """The messages to send at `now`: queued replies, then at most one frame, then `ended` messages.

        Text messages are str, binary frames bytes. Check `close` afterwards. A call up to EARLY_S before
        a deadline serves it (timers round to the millisecond), so a driver never spins toward a deadline.
        """
        if self._outbox:
            out: list[str | bytes | FrameJob | TextParts] = list(self._outbox)
            self._outbox.clear()
        else:
            out = []
        if self.close is not None:
            return out
        if self._hello_by is not None and now >= self._hello_by:
            self.close = Close(CLOSE_POLICY, f"no hello within {self.limits.hello_timeout_s:g} s")
            self.hello_missed = True
            return out
        now += EARLY_S
        if not self._streaming:
            self._push = False
            if now >= self._active + self.limits.idle_timeout_s:
                self.close = Close(CLOSE_NORMAL, "idle timeout")
            return out
        if now < self._held_until:
            return out
        fps, t0, nxt = self.fps, self._t0, self._next
        due = self._due
        if due or self._push:
            # A frame at t = now; it also serves the grid's ticks passed by now (a late tick served on the grid's
            # time would show a pushed write's face from before the write).
            t = now - EARLY_S
            k = math.floor((now - t0) * fps)
            if k >= nxt:
                if not self._due:
                    self._pending_skips += k - nxt
                    self.skipped += k - nxt
                self._next = k + 1
            elif not self._due and self._push_t is not None and self._push_t <= t:
                t = self._push_t  # no tick passed since the change: the time it was noticed
            self._due = False
        elif now >= t0 + nxt / fps:
            k = math.floor((now - t0) * fps)
            if k > nxt:
                self._pending_skips += k - nxt
                self.skipped += k - nxt
            else:
                k = nxt
            self._next = k + 1
            t = t0 + k / fps
        else:
            return out
        t = round_time(t)  # the faces are those of the instant the frame names (core.decimals)
        self._push = False
        self._push_t = None
        counted = self.frames
        frame = self._frame(t)
        if due:
            self._push_frames += self.frames - counted  # the client's own full frame: the push bucket's due
        if frame is not None:
            out.append(frame)
        if self.crowd.flow_count or self._own.flow_count:
            out.extend(self._ended(t))
        self._prev_t = t
        return out

    # --- the driver's per-tick shortcut (api/stream.py's Ticker) -----------------------------------

    def steady(self, now: float) -> bytes | None:
        """advance(now)'s one message in the commonest case of a fan-out, or None when this call is not that
        case (then nothing changed: call advance()). The case: nothing queued, no hello pending, no close, no
        push or full frame due, not held, no flow in the crowds, not changes_only, a tick of the grid due, and
        a binary subscription resting since its last full frame, so the frame is the kept records behind a new
        header. Returns and changes exactly what advance(now) would (tests/stream/test_session_steady.py); it
        only skips the checks and the list that the general path needs, since the driver's Ticker calls it
        once per client per tick. After a frame from it, next_deadline() is tick_deadline (nothing queued,
        no hold past now), so the driver may wait for that without asking."""
        if (
            self._outbox
            or self.close is not None
            or self._hello_by is not None
            or not self._streaming
            or self._due
            or self._push
            or self._rest_count < 0
            or self.changes_only
            or self.crowd.flow_count
            or self._own.flow_count
        ):
            return None
        now += EARLY_S
        fps, t0, nxt = self.fps, self._t0, self._next
        if now < self._held_until or now < t0 + nxt / fps:
            return None
        k = math.floor((now - t0) * fps)
        if k <= nxt:
            k = nxt
        raw = t0 + k / fps
        t = _GRID_TIMES.get(raw)
        if t is None:
            t = _grid_time(raw)
        if t < self._rest_from or self._rest_key != (self.crowd.version, self._own.version, self._epoch):
            return None
        if k > nxt:
            self._pending_skips += k - nxt
            self.skipped += k - nxt
        self._next = k + 1
        self._push_t = None
        seq, skipped = self.frames, self._pending_skips
        self.frames = seq + 1
        self._pending_skips = 0
        self._prev_t = t
        return _header(seq, t, self._rest_count, skipped) + self._rest_payload

    def _views(self) -> list[View]:
        return [self._shared, self._self] if SELF in self._own else [self._shared]

    def finish(self, job: FrameJob, payload: bytes) -> str | bytes | TextParts | None:
        """The frame of a FrameJob, from job.run()'s payload; keeps the payload for the resting path if
        nothing changed meanwhile (the same subscription, encoding and crowd versions). None when the job
        read the crowd and the crowd changed meanwhile: its faces may mix two states, so nothing is sent
        and the tick counts as skipped (the next advance computes the frame on the loop). A binary job's
        payload is its frame."""
        for view, bank in job.lent:
            view.returned(bank)
        if job.binary:
            assert job.keep is not None  # (_frame_job gives every binary job its keep)
            key, rest_from, count, _ = job.keep
            if key == (self.crowd.version, self._own.version, self._epoch) and job.t >= rest_from:
                self._keep(key, job.t, rest_from, payload[HEADER.size :], count)
            return payload
        if job.read_at is not None and job.read_at != self.crowd.version:
            self.frames -= 1  # the seq is given to the next frame: this one never went out
            self._pending_skips += 1 + job.skipped
            self.skipped += 1
            self._due = self._due or self._streaming
            self._gather_on_loop = True  # the next frame is computed on the loop: writers cannot starve it
            return None
        self._gather_on_loop = False
        if job.keep is not None:
            key, rest_from, count, shared = job.keep
            if key == (self.crowd.version, self._own.version, self._epoch):
                self._keep(key, job.t, rest_from, payload, -1)
            if shared is not None and self._memo is not None:
                self._memo.put_part(job.t, key[0], shared, False, (payload, count, rest_from))
        return _text_frame(job.seq, job.t, payload, job.skipped)

    def _frame(self, t: float) -> str | bytes | FrameJob | TextParts | None:
        key = (self.crowd.version, self._own.version, self._epoch)
        resting = key == self._rest_key and t >= self._rest_from
        seq, skipped = self.frames, self._pending_skips
        if resting and self._rest_count >= 0:
            # The hot path of a resting binary subscription: the records are reused, the header's seq, t and
            # skipped move (_header: this runs once per client per tick).
            if self.changes_only and self._last is not None:
                return None  # every avatar rests and none changed since the last frame sent
            self.frames = seq + 1
            self._pending_skips = 0
            return _header(seq, t, self._rest_count, skipped) + self._rest_payload
        if resting and self.changes_only and self._last is not None:
            return None  # every avatar rests and none changed since the last frame sent
        binary = self.encoding == "binary"
        if resting:
            # The faces are those of the last computed frame: reuse its encoded avatars (only the header moves).
            payload = self._rest_payload
        else:
            memo = self._memo if not self.changes_only and self.outputs is None else None
            shared = self._memo_key if memo is not None else None
            part = memo.part(t, self.crowd.version, shared, binary) if memo is not None and shared is not None else None
            if part is not None:
                # Another session sent these avatars at this t: only the header is this session's.
                payload, count, rest_from = part
                self._keep(key, t, rest_from, payload, count if binary else -1)
                self.frames = seq + 1
                self._pending_skips = 0
                if binary:
                    return _header(seq, t, count, skipped) + payload
                return json_frame(seq, t, payload, skipped=skipped)
            still_from = None if binary else self._still_from(t)
            if still_from is not None:
                # Every avatar of the crowd rests: the faces are a gather of the cached rest faces, done in the
                # worker thread with the encoding, unless the crowd changes meanwhile (finish() checks).
                self.frames = seq + 1
                self._pending_skips = 0
                self._rest_key = None
                crowd, ids = self.crowd, list(self._shared.ids)

                def gather_and_encode() -> bytes:
                    return json_avatars(ids, crowd.rest_fpa.take(crowd.rows(ids), axis=0))

                return FrameJob(seq, t, skipped, gather_and_encode, (key, still_from, len(ids), None), crowd.version)
            views = self._views()
            inline = self.limits.inline_binary_avatars if binary else self.limits.inline_json_avatars
            if not self.changes_only and (count := sum(map(len, views))) > inline:
                # (never memoized: FaceMemo.MAX_IDS is far below either limit)
                work = prepare(views, t)
                if work.moves:
                    return self._frame_job(work, views, count, t, key, seq, skipped)
                fpa = work.run()[1]  # a gather of rest faces: cheaper here than a job
            else:
                fpa = self._faces(views, t)
            n = len(fpa)
            index: np.ndarray | None = None  # None: a full frame
            plan = self.outputs
            weights = self._weights(views) if plan is not None else None
            if self.changes_only:
                # One cast pass into the float32 faces (the same values as fpa.reshape(n, 24).astype(np.float32)).
                f32 = np.empty((n, FLOATS_PER_AVATAR), dtype=np.float32)
                f32.reshape(fpa.shape)[...] = fpa
                if weights is not None:
                    f32 = np.concatenate((f32, weights.astype(np.float32)), axis=1)
                last, self._last = self._last, f32
                if last is not None:
                    index = np.flatnonzero((f32 != last).any(axis=1))
                    if not index.size:
                        return None
            if index is not None:  # changes_only, after the first frame: the avatars that changed
                self.frames += 1
                self._pending_skips = 0
                self._rest_key = None
                if binary:
                    # f32 holds fpa cast to float32: the records' values, without casting fpa[index] again.
                    faces = f32[index, :FLOATS_PER_AVATAR]
                    return encode_binary(seq, t, index, faces, flags=FLAG_CHANGES_ONLY, skipped=skipped)
                ids = self.avatars
                picked = [ids[i] for i in index.tolist()]
                changed, changed_weights = fpa[index], None if weights is None else weights[index]

                def build() -> bytes:
                    if plan is None or changed_weights is None:
                        return json_avatars(picked, changed)
                    return json_avatars(picked, changed, plan.render(changed, changed_weights))

                if len(picked) > self.limits.inline_json_avatars:
                    return FrameJob(seq, t, skipped, build)
                return _text_frame(seq, t, build(), skipped)
            rest_from = max((v.settled_from() for v in views), default=-math.inf)
            if binary:
                self.frames += 1
                self._pending_skips = 0
                full = self._full
                if full is None or full.count != n:
                    full = self._full = FullFrames(n)
                frame = full.frame(seq, t, fpa, skipped=skipped)
                if (memo is not None and shared is not None) or t >= rest_from:
                    records = frame[HEADER.size :]
                    if memo is not None and shared is not None:
                        memo.put_part(t, self.crowd.version, shared, True, (records, n, rest_from))
                    self._keep(key, t, rest_from, records, n)
                else:
                    self._rest_key = None
                return frame
            if n > self.limits.inline_json_avatars:
                self.frames += 1
                self._pending_skips = 0
                self._rest_key = None
                ids, mine = self.avatars, weights

                def build_full() -> bytes:
                    return json_avatars(ids, fpa, None if plan is None else plan.render(fpa, mine))

                keep = (key, rest_from, n, shared if memo is not None else None)
                return FrameJob(seq, t, skipped, build_full, keep=keep)
            payload = json_avatars(self.avatars, fpa, None if plan is None else plan.render(fpa, weights))
            if memo is not None and shared is not None:
                memo.put_part(t, self.crowd.version, shared, False, (payload, n, rest_from))
            self._keep(key, t, rest_from, payload, -1)
        self.frames += 1
        self._pending_skips = 0
        return _text_frame(seq, t, payload, skipped)

    def _frame_job(
        self, work: FaceWork, views: list[View], n: int, t: float, key: tuple[int, int, int], seq: int, skipped: int
    ) -> FrameJob:
        """The full frame at t of the n avatars of `views` as a FrameJob computing `work` and encoding it (see the
        module's readings)."""
        for view, bank in work.sampled:
            view.lend(bank)
        rest_from = max((v.settled_from() for v in views), default=-math.inf)
        self.frames += 1
        self._pending_skips = 0
        self._rest_key = None
        keep = (key, rest_from, n, None)
        if self.encoding == "binary":
            full = self._full
            if full is None or full.count != n:
                full = self._full = FullFrames(n)

            def build() -> bytes:
                work.run(fpa32=full.fpa)  # the faces straight into the frame's records
                return full.frame(seq, t, skipped=skipped)

            return FrameJob(seq, t, skipped, build, keep, binary=True, lent=work.sampled)
        ids, plan = self.avatars, self.outputs
        weights = self._weights(views) if plan is not None else None  # (new arrays: the job's own)

        def build_json() -> bytes:
            fpa = work.run()[1]
            return json_avatars(ids, fpa, None if plan is None or weights is None else plan.render(fpa, weights))

        return FrameJob(seq, t, skipped, build_json, keep, lent=work.sampled)

    def _still_from(self, t: float) -> float | None:
        """When the next full JSON frame is a large gather of rest faces only (no outputs, no changes_only, no
        "self", no flow in the crowd, nothing in the crowd moving at t): the time from which no avatar of the
        crowd moves (row 0, the neutral sentinel, included). None otherwise."""
        if (
            len(self._shared.ids) <= self.limits.inline_json_avatars
            or self.changes_only
            or self.outputs is not None
            or SELF in self._own
            or self.crowd.flow_count
            or self._gather_on_loop
        ):
            return None
        settled_from = float(self.crowd.settle[: len(self.crowd) + 1].max())
        return settled_from if settled_from <= t else None

    def _keep(self, key: tuple[int, int, int], t: float, rest_from: float, payload: bytes, count: int) -> None:
        """Keep a full frame's encoded avatars for the resting path when every avatar rests from t on (else
        forget the kept ones); count: their binary records, -1 for JSON."""
        if t >= rest_from:
            self._rest_key, self._rest_from, self._rest_payload, self._rest_count = key, rest_from, payload, count
        else:
            self._rest_key = None

    def _faces(self, views: list[View], t: float) -> np.ndarray:
        """(S, 2, 12) FPAs of the subscription at t: evaluate(), or the memo's when another session had them."""
        key, memo = self._memo_key, self._memo
        if key is None or memo is None:
            return evaluate(views, t)[1]
        version = self.crowd.version
        fpa = memo.get(t, version, key)
        if fpa is None:
            fpa = evaluate(views, t)[1]
            memo.put(t, version, key, fpa)
        return fpa

    def _weights(self, views: list[View]) -> np.ndarray:
        """(S, 12) FPA weights of the subscription: each avatar's regions and speaking, layered with the hello's."""
        regions = np.concatenate([view.take(view.crowd.regions) for view in views])
        speaking = np.concatenate([view.take(view.crowd.speaking) for view in views])
        return layer(regions, speaking, self.regions, self.speaking)

    def _ended(self, t: float) -> list[str]:
        out: list[str] = []
        offset = 0
        for view in self._views():
            if view.crowd.flow_count:
                end = view.crowd.flow_end[view.rows]
                for i in np.flatnonzero((end > self._prev_t) & (end <= t)).tolist():
                    out.append(server_message("ended", avatar=self.avatars[offset + i], t=round_time(float(end[i]))))
            offset += len(view)
        return out
