"""`Avatar` and `AsyncAvatar`: handles on one live avatar of a client (PUT, GET and DELETE /v1/avatars/{id}).

A handle holds only its client and the id; nothing is sent until a method is called. The two classes
have identical signatures (a test compares them); the bodies come from `_wire`, the calls from `_calls`.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import TYPE_CHECKING, Any

from . import _calls, _wire
from ._models import AvatarFace, Ease, Edits, SymmetricSource
from ._wire import EmotionLike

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
