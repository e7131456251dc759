"""Wire schemas of the stream protocol (WebSocket /v1/stream): the client's and the server's messages.

Documentation only: openapi/stream.schema.json is generated from them, the engine validates messages itself.
The HTTP models, and the fields both share, live in `asymface.api.schemas`.
"""

from __future__ import annotations

from typing import Annotated, Any, Literal

from pydantic import BaseModel, Field

from .schemas import (
    AvatarId,
    AvatarTarget,
    BiasValenceWeight,
    EaseName,
    FlowDocument,
    Outputs,
    Regions,
    SymmetricSourceName,
    TransitionSeconds,
    WireModel,
)


class HelloMessage(WireModel):
    """Settings of the session; may be sent again. As in every message, a null field counts as absent."""

    type: Literal["hello"]
    fps: Annotated[int, Field(ge=1, le=120)] | None = 60
    encoding: Literal["json", "binary"] | None = "json"
    changes_only: bool | None = Field(False, description="send only the avatars whose face moved")
    push: bool | None = Field(
        True,
        description="a write to a subscribed avatar sends a frame at once, not at the next tick, while the "
        "frames sent stay under twice fps (two at once); false keeps frames on the tick grid only",
    )
    key: Annotated[str, Field(min_length=1, max_length=256)] | None = Field(
        None, description="a read key, when the server has keys and none came in a header"
    )
    outputs: Outputs | None = Field(
        None, description="rig targets each avatar of a JSON frame carries under `outputs`; not with encoding binary"
    )
    regions: Regions | None = Field(None, description="region weights multiplying every avatar's own, for `outputs`")
    speaking: bool | None = Field(False, description="lower the mouth region of every avatar's `outputs`")


class SubscribeMessage(WireModel):
    type: Literal["subscribe"]
    avatars: list[AvatarId] = Field(description='ids to add, in order; "self" is not allowed (use play or set)')


class UnsubscribeMessage(WireModel):
    type: Literal["unsubscribe"]
    avatars: list[AvatarId] | None = Field(None, description='ids to remove ("self" stops it); none: all')


class PlayMessage(WireModel):
    type: Literal["play"]
    flow: FlowDocument
    loop: bool | None = None
    transition_s: TransitionSeconds | None = None
    ease: EaseName | None = None
    bias_valence_weight: BiasValenceWeight | None = None
    symmetric_source: SymmetricSourceName | None = None
    regions: Regions | None = Field(None, description="the private avatar's region weights; absent: keep")
    speaking: bool | None = Field(None, description="the private avatar's speaking flag; absent: keep")


class SetMessage(WireModel):
    type: Literal["set"]
    target: AvatarTarget


class PingMessage(WireModel):
    type: Literal["ping"]


ClientMessage = Annotated[
    HelloMessage | SubscribeMessage | UnsubscribeMessage | PlayMessage | SetMessage | PingMessage,
    Field(discriminator="type"),
]


class ReadyMessage(BaseModel):
    type: Literal["ready"]
    version: int
    fps: int
    encoding: Literal["json", "binary"]
    changes_only: bool
    push: bool
    floats_per_avatar: int
    max_subscriptions: int
    outputs: list[str] = Field(description="the targets of the hello's outputs, in order (empty: none)")
    t: float


class SubscribedMessage(BaseModel):
    type: Literal["subscribed"]
    avatars: list[str] = Field(description="the whole subscription; a binary record's index is a position here")


class FrameAvatar(BaseModel):
    left: list[float] = Field(description="FPA1..FPA12")
    right: list[float] = Field(description="FPA1..FPA12")
    outputs: dict[str, Any] | None = Field(None, description="with the hello's outputs: {target: value}")


class FrameMessage(BaseModel):
    type: Literal["frame"]
    seq: int = Field(description="frame number of the session, from 0")
    t: float = Field(description="wall-clock seconds (Unix time) of the faces")
    skipped: int = Field(description="ticks dropped since the previous frame")
    avatars: dict[str, FrameAvatar]


class ErrorMessage(BaseModel):
    type: Literal["error"]
    error: str
    detail: str
    suggestions: list[str] | None = None


class EndedMessage(BaseModel):
    type: Literal["ended"]
    avatar: str
    t: float = Field(description="when the flow played its last key")


class PongMessage(BaseModel):
    type: Literal["pong"]
    t: float
    frames: int
    skipped: int


ServerMessage = Annotated[
    ReadyMessage | SubscribedMessage | FrameMessage | ErrorMessage | EndedMessage | PongMessage,
    Field(discriminator="type"),
]
