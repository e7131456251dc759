"""The Redis hub: avatar states in Redis, changes on one channel, a full local replica per instance.

asyncio + redis.asyncio; frames never cross Redis (each instance computes them from its replica).

- A state is one key `{prefix}:avatar:{id}` holding its JSON record (stream.records) with a TTL of
  avatar_ttl_s; a write is one Lua script that assigns the revision, SETs the key and PUBLISHes the
  record on `{prefix}:changes`, so the order of the channel is the order of the writes. A delete
  publishes a tombstone. Revisions are Redis' clock in microseconds (kept increasing by a counter key),
  so they keep growing across a Redis restart that loses the data: a retry always lands with a newer
  revision than an original that landed before it (persisted: the counter key came back with it; lost:
  the original went with the data, and every replica drops it when it reloads).
- A bulk write (put_targets, or put_many of states) is one script too, so one round trip: every record gets the
  same revision (the ids are distinct, so one revision orders them as well as many would), is SET with the
  TTL, and the lot goes out as ONE message on `{prefix}:changes`, the records one per line (orjson never writes a raw
  newline, so a single record is a message of one line and older messages read as they did); a replica
  applies it as the writer does (hub.base.APPLY_SLICE), so its stream sessions wake as the writer's do. The
  ids and the records go to the script as two arguments, each joined by newlines, not as one argument each.
- The scripts are loaded on each connection and run by their SHA1 (EVALSHA); a NOSCRIPT (SCRIPT FLUSH) costs
  one more round trip, with the text. One Redis, not a Redis Cluster: a script touches keys of several slots.
- A 503 (HubUnavailable) on a write means "unknown": the script may have run before the connection
  broke. It never runs after the 503, though: each write carries a fence, a deadline on Redis' clock
  WRITE_FENCE_S after it was sent (estimated from the clock of the last reply, never later than the
  real one), and a script that starts after it changes nothing. Without it a Redis that stalled (a
  partition, a pause) would run the write it still holds when it resumes, after the client's retry and
  the writes that followed, and roll the avatar back.
- Every instance subscribes first, then loads every key (SCAN + MGET), replaces its replica with that
  snapshot and applies the buffered and following messages; a crowd keeps the newest revision of each
  avatar, so a message racing the snapshot cannot roll an avatar back.
- Redis down: the replica stays as it was (streams keep their last known state, expiry still runs),
  writes answer HubUnavailable at once, and a supervisor reconnects with exponential backoff capped at
  reconnect_max_s, then reloads the snapshot (Redis is the truth: what it lost, the replicas drop).
- Errors never show the Redis URL (it may hold a password).
"""

from __future__ import annotations

import asyncio
import contextlib
import hashlib
import logging
import time
from collections.abc import Awaitable, Sequence
from typing import Any, cast

import orjson

from ..core.errors import AsymfaceError
from ..stream.crowd import AvatarState, Crowd, Moves
from ..stream.pose import Targets
from ..stream.records import Tombstone, decode_moves, decode_record, encode_moves, encode_state
from .base import Hub, HubState, HubStatus, HubUnavailable, slices

try:
    import redis.asyncio as aioredis
    from redis.asyncio.retry import Retry
    from redis.backoff import NoBackoff
    from redis.exceptions import NoScriptError, RedisError
    from redis.typing import EncodableT
except ImportError as exc:  # the `redis` extra: an install that keeps avatars in memory does without it
    # Raised when open_hub first needs this module; `asymface serve` prints it as one line and exits 2.
    raise AsymfaceError(
        "ASYMFACE_REDIS_URL is set but the redis package is missing: pip install 'asymface[redis]'"
    ) from exc

__all__ = ["RedisHub"]

log = logging.getLogger("asymface.hub")


class _Script:
    """A Lua script and its SHA1, the name EVALSHA runs it by (Redis keeps the scripts it ran until it restarts)."""

    def __init__(self, text: str) -> None:
        self.text = text
        self.sha = hashlib.sha1(text.encode()).hexdigest()


# The scripts return {rev, Redis' clock in µs}; rev is -1 when the fence (Redis µs) had passed.
# KEYS: avatar key, revision key. ARGV: record without rev ('{"id":...}'), TTL ms, channel, fence.
_PUT = _Script("""
local t = redis.call('TIME')
local now = tonumber(t[1]) * 1000000 + tonumber(t[2])
local clock = string.format('%.0f', now)
if now > tonumber(ARGV[4]) then return {'-1', clock} end
local last = tonumber(redis.call('GET', KEYS[2]) or '0')
local rev = string.format('%.0f', math.max(now, last + 1))
redis.call('SET', KEYS[2], rev)
local record = '{"rev":' .. rev .. ',' .. string.sub(ARGV[1], 2)
redis.call('SET', KEYS[1], record, 'PX', ARGV[2])
redis.call('PUBLISH', ARGV[3], record)
return {rev, clock}
""")
# KEYS: revision key. ARGV: key prefix ('{prefix}:avatar:'), TTL ms, channel, the ids joined by '\n', the records
# without rev joined by '\n' (in the order of the ids), fence. One revision for all; one message, the records one per
# line. The ids and records come as two arguments, not one each: redis-py packs 40,000 arguments in pure Python
# (about 55 ms for 20,000 avatars), and Redis parses them one by one; two it takes as they are. Neither holds a raw
# '\n' (ids match [A-Za-z0-9_.-]{1,64}; orjson escapes it in strings), so string.find splits them exactly.
# A reading of Redis' rule that a script declares its keys in KEYS: the avatar keys are built here from the prefix,
# so they are not declared. One Redis (what the hub is: one ASYMFACE_REDIS_URL) runs it as any other script. A Redis
# Cluster would not, but no script here is Cluster-safe anyway: each touches keys of more than one hash slot.
_PUT_MANY = _Script("""
local t = redis.call('TIME')
local now = tonumber(t[1]) * 1000000 + tonumber(t[2])
local clock = string.format('%.0f', now)
if now > tonumber(ARGV[6]) then return {'-1', clock} end
local last = tonumber(redis.call('GET', KEYS[1]) or '0')
local rev = string.format('%.0f', math.max(now, last + 1))
redis.call('SET', KEYS[1], rev)
local head = '{"rev":' .. rev .. ','
local prefix, ttl, ids, lines = ARGV[1], ARGV[2], ARGV[4], ARGV[5]
local records = {}
local i, j, n = 1, 1, 0
while i <= #ids do
  local e = string.find(ids, '\\n', i, true) or #ids + 1
  local f = string.find(lines, '\\n', j, true) or #lines + 1
  local record = head .. string.sub(lines, j + 1, f - 1)
  redis.call('SET', prefix .. string.sub(ids, i, e - 1), record, 'PX', ttl)
  n = n + 1
  records[n] = record
  i, j = e + 1, f + 1
end
redis.call('PUBLISH', ARGV[3], table.concat(records, '\\n'))
return {rev, clock}
""")
# KEYS: avatar key, revision key. ARGV: id as a JSON string, channel, fence. rev 0: no such avatar.
_DELETE = _Script("""
local t = redis.call('TIME')
local now = tonumber(t[1]) * 1000000 + tonumber(t[2])
local clock = string.format('%.0f', now)
if now > tonumber(ARGV[3]) then return {'-1', clock} end
if redis.call('DEL', KEYS[1]) == 0 then return {'0', clock} end
local last = tonumber(redis.call('GET', KEYS[2]) or '0')
local rev = string.format('%.0f', math.max(now, last + 1))
redis.call('SET', KEYS[2], rev)
redis.call('PUBLISH', ARGV[2], '{"rev":' .. rev .. ',"id":' .. ARGV[1] .. ',"deleted":true}')
return {rev, clock}
""")
_SCRIPTS = (_PUT, _PUT_MANY, _DELETE)

#: Seconds: connect and command timeouts (a write fails within about this when Redis hangs).
CONNECT_TIMEOUT_S = 1.0
COMMAND_TIMEOUT_S = 2.0
#: Seconds after sending within which a write's script must start, or it does nothing; below
#: COMMAND_TIMEOUT_S, so a write the hub gave up on (503) can no longer land.
WRITE_FENCE_S = 1.0
#: First wait before a reconnect, doubled after each failure up to reconnect_max_s.
FIRST_BACKOFF_S = 0.05
#: Keys per SCAN step and per MGET while loading the snapshot.
BATCH = 1000
#: Seconds between expiry sweeps of the replica, and the pub/sub read timeout.
SWEEP_S = 1.0
#: Own revisions kept to recognise their messages (RedisHub._written).
WRITTEN_KEPT = 256


class RedisHub(Hub):
    kind = "redis"

    def __init__(
        self, crowd: Crowd, ttl_s: float, url: str, prefix: str = "asymface", reconnect_max_s: float = 5.0
    ) -> None:
        super().__init__(crowd, ttl_s)
        self._url = url
        self._prefix = prefix
        self._key_prefix = f"{prefix}:avatar:"
        self._rev_key = f"{prefix}:rev"
        self._channel = f"{prefix}:changes"
        self.reconnect_max_s = reconnect_max_s
        self._client: aioredis.Redis | None = None
        self._state: HubState = "starting"
        self._detail = "connecting to Redis"
        self._task: asyncio.Task[None] | None = None
        self.reconnects = 0  # successful (re)loads after the first, for tests and /readyz
        # Redis' clock minus time.monotonic(), in µs: from the last reply, so never above the truth
        # (the reply left Redis before it arrived); the fences are computed from it.
        self._clock_offset_us = 0.0
        # The revisions of this instance's own writes, applied to the crowd when their script answered: their
        # messages, when the channel brings them back, would change nothing (every record is at a revision the
        # crowd holds already), so they are not decoded. Bounded: an older one is just decoded and skipped.
        self._written: dict[int, None] = {}

    def key(self, avatar_id: str) -> str:
        return self._key_prefix + avatar_id

    def _connect(self) -> aioredis.Redis:
        return aioredis.Redis.from_url(
            self._url,
            socket_connect_timeout=CONNECT_TIMEOUT_S,
            socket_timeout=COMMAND_TIMEOUT_S,
            retry=Retry(NoBackoff(), 0),
            health_check_interval=5,
        )

    # --- lifecycle ----------------------------------------------------------------------------------

    async def start(self) -> None:
        if self._task is None:
            self._task = asyncio.create_task(self._supervise(), name="asymface-redis-hub")

    async def stop(self) -> None:
        if self._task is not None:
            self._task.cancel()
            with contextlib.suppress(asyncio.CancelledError):
                await self._task
            self._task = None

    def status(self) -> HubStatus:
        return HubStatus(self.kind, self._state, len(self.crowd), self._detail)

    async def wait_ready(self, timeout: float) -> bool:
        """Wait up to `timeout` seconds for the snapshot to be loaded; True if it is."""
        loop = asyncio.get_running_loop()
        deadline = loop.time() + timeout
        while self._state != "ready" and loop.time() < deadline:
            await asyncio.sleep(0.01)
        return self._state == "ready"

    async def _supervise(self) -> None:
        backoff = FIRST_BACKOFF_S
        loaded_once = False
        while True:
            client = self._connect()
            try:
                async with client.pubsub(ignore_subscribe_messages=True) as pubsub:
                    await pubsub.subscribe(self._channel)
                    for script in _SCRIPTS:  # so that a write is one EVALSHA from the first (see _run)
                        await client.script_load(script.text)
                    seconds, micros = await client.time()
                    self._observe_clock(seconds * 1_000_000 + micros)
                    self.crowd.replace(await self._snapshot(client))
                    self._client = client
                    self._state, self._detail = "ready", ""
                    self.reconnects += loaded_once
                    loaded_once = True
                    backoff = FIRST_BACKOFF_S
                    log.info("redis hub: loaded %d avatars", len(self.crowd))
                    await self._follow(pubsub)
            except (RedisError, OSError) as exc:
                self._detail = f"Redis unreachable ({type(exc).__name__}); retrying"
                if self._state == "ready":
                    log.warning("redis hub: lost Redis (%s); streaming on the last known state", type(exc).__name__)
            except Exception:  # a bug must not end the supervisor: log it and reconnect
                self._detail = "internal error in the Redis hub; retrying"
                log.exception("redis hub: unexpected error")
            finally:
                self._client = None
                if self._state == "ready":
                    self._state = "degraded"
                with contextlib.suppress(Exception):
                    await client.aclose()
            self.crowd.prune(self.now())
            await asyncio.sleep(backoff)
            backoff = min(backoff * 2, self.reconnect_max_s)

    async def _snapshot(self, client: aioredis.Redis) -> list[AvatarState]:
        states: list[AvatarState] = []
        keys: list[bytes] = []
        async for key in client.scan_iter(match=f"{self._prefix}:avatar:*", count=BATCH):
            keys.append(key)
            if len(keys) >= BATCH:
                states += self._decode_many(await client.mget(keys))
                keys = []
        if keys:
            states += self._decode_many(await client.mget(keys))
        return states

    def _decode_many(self, values: list[Any]) -> list[AvatarState]:
        out = []
        for value in values:
            record = self._decode(value) if value is not None else None
            if isinstance(record, AvatarState):
                out.append(record)
        return out

    @staticmethod
    def _decode(value: bytes) -> AvatarState | Tombstone | None:
        try:
            return decode_record(value)
        except ValueError:
            log.warning("redis hub: skipped a record that is not an avatar state")
            return None

    async def _follow(self, pubsub: Any) -> None:
        """Apply published changes until the connection fails (which raises)."""
        loop = asyncio.get_running_loop()
        next_sweep = loop.time() + SWEEP_S
        while True:
            message = await pubsub.get_message(timeout=SWEEP_S)
            batch: list[AvatarState] = []
            while message is not None:
                if message.get("type") == "message":
                    data: bytes = message["data"]
                    own = self._own(data)  # applied when its script answered: nothing to decode
                    lines = [] if own else data.split(b"\n") if b"\n" in data else [data]  # bulk records, or one
                    # A bulk write's message: decoding tens of thousands of records at once would hold the loop, so
                    # it is decoded and applied a slice at a time, the loop free in between. A slice of what
                    # put_targets publishes (states without flows, of one rev and time) is decoded and filed
                    # column by column (records.decode_moves, Crowd.file_moves), as the writer filed it; any
                    # other, record by record.
                    async for lo, hi in slices(len(lines)):
                        moves = decode_moves(lines[lo:hi]) if len(lines) > 1 else None
                        if moves is not None:
                            await self._upsert(batch)  # (what came before it first)
                            batch = []
                            self.crowd.file_moves(*moves)
                            continue
                        for line in lines[lo:hi]:
                            record = self._decode(line)
                            if isinstance(record, AvatarState):
                                batch.append(record)
                            elif isinstance(record, Tombstone):
                                await self._upsert(batch)
                                batch = []
                                self.crowd.remove(record.id, record.rev)
                        if len(lines) > 1:
                            await self._upsert(batch)
                            batch = []
                if len(batch) >= BATCH:
                    break
                message = await pubsub.get_message(timeout=0)
            await self._upsert(batch)
            if loop.time() >= next_sweep:
                self.crowd.prune(self.now())
                next_sweep = loop.time() + SWEEP_S

    # --- writes -------------------------------------------------------------------------------------

    def _observe_clock(self, redis_us: int) -> None:
        """Note Redis' clock (µs) as a reply just brought it."""
        self._clock_offset_us = redis_us - time.monotonic() * 1e6

    def _fence(self) -> str:
        """The deadline on Redis' clock (µs) of a write sent now."""
        return f"{time.monotonic() * 1e6 + self._clock_offset_us + WRITE_FENCE_S * 1e6:.0f}"

    async def _run(self, client: aioredis.Redis, script: _Script, what: str, *args: EncodableT, keys: int = 2) -> int:
        """Run a write script; its revision (0: nothing to delete). HubUnavailable when Redis fails or was late.

        `args` are the script's `keys` keys, then its arguments; the fence goes after them, last. The script goes
        by its SHA1 (EVALSHA): the supervisor loads the scripts on each connection, and a Redis that restarted is a
        new connection. Its text goes only when Redis answers NOSCRIPT all the same (SCRIPT FLUSH): EVAL runs it and
        caches it again. That retry is safe, a NOSCRIPT ran nothing, and it keeps the first fence."""
        args = (*args, self._fence())
        try:
            try:
                reply = await cast(Awaitable[list[bytes]], client.evalsha(script.sha, keys, *args))
            except NoScriptError:
                reply = await cast(Awaitable[list[bytes]], client.eval(script.text, keys, *args))
        except (RedisError, OSError) as exc:
            raise HubUnavailable(f"the avatar store (Redis) failed the {what} ({type(exc).__name__})") from None
        rev, clock = reply
        self._observe_clock(int(clock))
        if int(rev) < 0:
            raise HubUnavailable(f"the avatar store (Redis) was too slow to take the {what}; it was not applied")
        return int(rev)

    def _ready_client(self) -> aioredis.Redis:
        if self._client is None or self._state != "ready":
            raise HubUnavailable("the avatar store (Redis) is unreachable; streaming goes on, writes are refused")
        return self._client

    async def put(self, state: AvatarState) -> AvatarState:
        client = self._ready_client()
        self.crowd.check_room(state.id)
        ttl_ms = max(1, round(self.ttl_s * 1000))
        record = encode_state(state, with_rev=False)
        rev = await self._run(client, _PUT, "write", self.key(state.id), self._rev_key, record, ttl_ms, self._channel)
        stored = self._apply(state, rev)
        self._wrote(rev)
        return stored

    async def put_many(self, states: Sequence[AvatarState]) -> list[AvatarState]:
        if not states:
            return []
        records: list[bytes] = []
        async for lo, hi in slices(len(states)):  # a slice at a time, the loop free in between (as above)
            records += [encode_state(state, with_rev=False) for state in states[lo:hi]]
        rev = await self._write_many([state.id for state in states], records)
        stored = await self._apply_many(states, rev)
        self._wrote(rev)
        return stored

    async def put_targets(self, targets: Targets, now: float) -> int:
        """Hub.put_targets as put_many writes, without the states in between: each slice's moves (Crowd.moves)
        are encoded column by column (records.encode_moves, the bytes encode_state gives), and filed column by
        column (Crowd.file_moves) once the script answered, from the origins they were encoded with."""
        if not len(targets):
            return 0
        made: dict[int, Moves] = {}  # by the slice's lo
        records: list[bytes] = []
        async for lo, hi in slices(len(targets)):  # a slice at a time, the loop free in between (as above)
            moves = made[lo] = self.crowd.moves(targets, now, self.ttl_s, lo, hi)
            records.append(encode_moves(moves))
        rev = await self._write_many(targets.ids, records)
        async for lo, _ in slices(len(targets)):
            self.crowd.file_moves(made[lo], rev)
        self._wrote(rev)
        return rev

    async def _write_many(self, ids: Sequence[str], records: Sequence[bytes]) -> int:
        """The bulk script over `ids` and their records without rev (each a record, or a slice's records joined by
        newlines, in the order of the ids): its revision. Called after the caller's last yield, so that nothing
        comes in between the room check and the script."""
        client = self._ready_client()
        self._check_room_many(ids)
        ttl_ms = max(1, round(self.ttl_s * 1000))
        args = (self._rev_key, self._key_prefix, ttl_ms, self._channel, "\n".join(ids), b"\n".join(records))
        return await self._run(client, _PUT_MANY, "bulk write", *args, keys=1)

    def _wrote(self, rev: int) -> None:
        """Note a revision this instance wrote and applied (see _written)."""
        if len(self._written) >= WRITTEN_KEPT:
            del self._written[next(iter(self._written))]
        self._written[rev] = None

    def _own(self, data: bytes) -> bool:
        """Whether a message is one of this instance's writes, applied already (and forget it: it comes once)."""
        if not data.startswith(b'{"rev":') or not self._written:
            return False
        end = data.find(b",", 7)
        head = data[7:end]
        rev = int(head) if end > 0 and head.isdigit() else None
        if rev is None or rev not in self._written:
            return False
        del self._written[rev]
        return True

    async def delete(self, avatar_id: str) -> bool:
        client = self._ready_client()
        args = (self.key(avatar_id), self._rev_key, orjson.dumps(avatar_id), self._channel)
        rev = await self._run(client, _DELETE, "delete", *args)
        if rev == 0:
            # Not in Redis (expired there, or lost): a replica still holding it is stale.
            self.crowd.remove(avatar_id)
            return False
        self.crowd.remove(avatar_id, rev)
        return True
