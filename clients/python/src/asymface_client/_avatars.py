"""`Avatar` and `AsyncAvatar`: handles on one live avatar of a client (PUT, GET and DELETE /v1/avatars/{id});
`Avatars` and `AsyncAvatars`: a client's `avatars`, all of them (GET and PUT /v1/avatars).

A handle holds only its client (and the id); nothing is sent until a method is called. The sync and async
classes have identical signatures (a test compares them); the bodies come from `_wire`, the calls from `_calls`.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import TYPE_CHECKING, Any

from . import _calls, _wire
from ._models import AvatarFace, AvatarList, AvatarWrite, Ease, Edits, SymmetricSource
from ._wire import EmotionLike, TargetLike

if TYPE_CHECKING:
    from ._client import AsyncClient, Client


class Avatar:
    """A live avatar of a `Client`, by id: `set` a target, `play` a flow, `get` its face, `delete` it.

    Every poller and stream subscriber, on any instance of the service, sees it move.

    Writes under store faults: a 503 (`hub_unavailable`) means the write may or may not have been
    applied. `set`, `play` and `delete` are idempotent in their end state, so the client retries them
    (the `Retry` of the client: 3 attempts by default, Retry-After honoured, within 10 s); one that
    still raises `ServiceUnavailable` may have landed or not: write again to be sure.
    """

    def __init__(self, client: Client, avatar_id: str) -> None:
        self._client = client
        self._id = avatar_id

    @property
    def id(self) -> str:
        return self._id

    def __repr__(self) -> str:
        return f"<Avatar {self._id!r}>"

    def set(
        self,
        left: EmotionLike,
        right: EmotionLike | None = None,
        *,
        left_edits: Edits | None = None,
        right_edits: Edits | None = None,
        both_edits: Edits | None = None,
        inter_face: float = 0.0,
        bias: float = 0.0,
        bias_valence_weight: float | None = None,
        symmetric_source: SymmetricSource = "left",
        transition_s: float = 0.5,
        ease: Ease = "smooth",
        regions: Mapping[str, float] | None = None,
        speaking: bool | None = None,
    ) -> AvatarFace:
        """PUT /v1/avatars/{id}: move from the face shown now to this one over `transition_s` seconds.

        The emotion arguments are those of `Client.face`; `ease` is linear, smooth, cubic or step. An
        avatar nobody has set starts from the neutral face. Returns its face at the write's time.
        """
        body = _wire.avatar_target(
            left,
            right,
            left_edits=left_edits,
            right_edits=right_edits,
            both_edits=both_edits,
            inter_face=inter_face,
            bias=bias,
            bias_valence_weight=bias_valence_weight,
            symmetric_source=symmetric_source,
            transition_s=transition_s,
            ease=ease,
            regions=regions,
            speaking=speaking,
        )
        return self._client._send(_calls.put_avatar(self._id, body))

    def play(
        self,
        flow: Mapping[str, Any],
        loop: bool | None = None,
        *,
        transition_s: float = 0.5,
        ease: Ease = "smooth",
        bias_valence_weight: float | None = None,
        symmetric_source: SymmetricSource = "left",
    ) -> AvatarFace:
        """PUT /v1/avatars/{id}/flow: play `flow` (the wire's flow document) from now, faded in.

        `loop` None keeps the flow's own `loop`; a flow that does not loop holds its last face.
        """
        body = _wire.avatar_flow(
            flow,
            loop=loop,
            transition_s=transition_s,
            ease=ease,
            bias_valence_weight=bias_valence_weight,
            symmetric_source=symmetric_source,
        )
        return self._client._send(_calls.put_avatar_flow(self._id, body))

    def get(self, at: float | None = None, outputs: Sequence[str] = ()) -> AvatarFace:
        """GET /v1/avatars/{id}: its face now at the service's clock, or at Unix time `at`.

        `outputs` names rig targets ("arkit", "facs", ...) to add, scaled by the avatar's stored layering.
        """
        return self._client._send(_calls.get_avatar(self._id, at, outputs))

    def delete(self) -> None:
        """DELETE /v1/avatars/{id}: subscribers see the neutral face from then on.

        An avatar that does not exist raises `InvalidRequest` (404 unknown_avatar), unless an earlier
        attempt of this call may have deleted it (a 503 or a lost answer): then the 404 is success.
        """
        self._client._send(_calls.delete_avatar(self._id))


class AsyncAvatar:
    """A live avatar of an `AsyncClient`: the methods of `Avatar`, awaited."""

    def __init__(self, client: AsyncClient, avatar_id: str) -> None:
        self._client = client
        self._id = avatar_id

    @property
    def id(self) -> str:
        return self._id

    def __repr__(self) -> str:
        return f"<AsyncAvatar {self._id!r}>"

    async def set(
        self,
        left: EmotionLike,
        right: EmotionLike | None = None,
        *,
        left_edits: Edits | None = None,
        right_edits: Edits | None = None,
        both_edits: Edits | None = None,
        inter_face: float = 0.0,
        bias: float = 0.0,
        bias_valence_weight: float | None = None,
        symmetric_source: SymmetricSource = "left",
        transition_s: float = 0.5,
        ease: Ease = "smooth",
        regions: Mapping[str, float] | None = None,
        speaking: bool | None = None,
    ) -> AvatarFace:
        """PUT /v1/avatars/{id}; see `Avatar.set`."""
        body = _wire.avatar_target(
            left,
            right,
            left_edits=left_edits,
            right_edits=right_edits,
            both_edits=both_edits,
            inter_face=inter_face,
            bias=bias,
            bias_valence_weight=bias_valence_weight,
            symmetric_source=symmetric_source,
            transition_s=transition_s,
            ease=ease,
            regions=regions,
            speaking=speaking,
        )
        return await self._client._send(_calls.put_avatar(self._id, body))

    async def play(
        self,
        flow: Mapping[str, Any],
        loop: bool | None = None,
        *,
        transition_s: float = 0.5,
        ease: Ease = "smooth",
        bias_valence_weight: float | None = None,
        symmetric_source: SymmetricSource = "left",
    ) -> AvatarFace:
        """PUT /v1/avatars/{id}/flow; see `Avatar.play`."""
        body = _wire.avatar_flow(
            flow,
            loop=loop,
            transition_s=transition_s,
            ease=ease,
            bias_valence_weight=bias_valence_weight,
            symmetric_source=symmetric_source,
        )
        return await self._client._send(_calls.put_avatar_flow(self._id, body))

    async def get(self, at: float | None = None, outputs: Sequence[str] = ()) -> AvatarFace:
        """GET /v1/avatars/{id}; see `Avatar.get`."""
        return await self._client._send(_calls.get_avatar(self._id, at, outputs))

    async def delete(self) -> None:
        """DELETE /v1/avatars/{id}; see `Avatar.delete`."""
        await self._client._send(_calls.delete_avatar(self._id))


class Avatars:
    """A `Client`'s live avatars: call it for a page of them (GET /v1/avatars), `put_many` to write many at once."""

    def __init__(self, client: Client) -> None:
        self._client = client

    def __repr__(self) -> str:
        return "<Avatars>"

    def __call__(self, prefix: str = "", after: str = "", limit: int | None = None) -> AvatarList:
        """GET /v1/avatars: a page of live avatar ids starting with `prefix`, in order, after `after`.

        `limit` is 1..1000 (None: the service's 100); the page's `next` goes into `after` for the next one.
        """
        return self._client._send(_calls.list_avatars(prefix, after, limit))

    def put_many(self, targets: Mapping[str, TargetLike]) -> dict[str, AvatarWrite]:
        """PUT /v1/avatars: every avatar of `targets` (id -> target) moves as `Avatar.set` moves one, in ONE write.

        A target is an emotion ("happy", or a VAD triple), a dict of `Avatar.set`'s arguments
        ({"left": "sad", "right": "happy", "transition_s": 2.0}), or the wire's AvatarTarget as a dict. The
        service checks every one before it writes any (a bad one raises `InvalidRequest` naming its id, and
        nothing is written), and refuses the whole write (409) past its limit of live avatars. Retried after
        a 503 as `Avatar.set` is: the whole write landed or none of it, and a repeat ends in the same state.
        Returns each avatar's revision and rest time, by id.
        """
        return self._client._send(_calls.put_avatars(targets))


class AsyncAvatars:
    """An `AsyncClient`'s live avatars: the methods of `Avatars`, awaited."""

    def __init__(self, client: AsyncClient) -> None:
        self._client = client

    def __repr__(self) -> str:
        return "<AsyncAvatars>"

    async def __call__(self, prefix: str = "", after: str = "", limit: int | None = None) -> AvatarList:
        """GET /v1/avatars; see `Avatars.__call__`."""
        return await self._client._send(_calls.list_avatars(prefix, after, limit))

    async def put_many(self, targets: Mapping[str, TargetLike]) -> dict[str, AvatarWrite]:
        """PUT /v1/avatars; see `Avatars.put_many`."""
        return await self._client._send(_calls.put_avatars(targets))
