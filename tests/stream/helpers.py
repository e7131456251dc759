"""Shared builders for the engine tests: the real lexicon, targets and states with a fake clock."""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np

from asymface.core.flows import Flow, parse_flow
from asymface.core.lexicon import build_lexicon
from asymface.core.samples import PUBLISHED_BETA
from asymface.stream.crowd import AvatarState, Crowd
from asymface.stream.pose import Target, parse_target
from asymface.stream.session import FrameJob, TextParts

LEXICON = build_lexicon()
BETA = PUBLISHED_BETA
TTL = 3600.0
#: One item of StreamSession.advance()'s answer.
Output = str | bytes | FrameJob | TextParts


def resolve(word: str) -> tuple[float, float, float]:
    return LEXICON.lookup(word).vad


def target(left: str = "happy", right: str | None = None, **rest: Any) -> Target:
    doc: dict[str, Any] = {"left": {"keyword": left}, **rest}
    if right is not None:
        doc["right"] = {"keyword": right}
    return parse_target(doc, resolve)


def assert_same_target(mine: Target, theirs: Target) -> None:
    """`mine` is `theirs` to the bit (a fast reader's Target against parse_target's), its pose read-only."""
    assert mine.pose.tobytes() == theirs.pose.tobytes() and not mine.pose.flags.writeable
    assert (mine.transition_s, mine.ease, mine.regions, mine.speaking) == (
        theirs.transition_s,
        theirs.ease,
        theirs.regions,
        theirs.speaking,
    )


def flow(doc: dict[str, Any]) -> Flow:
    return parse_flow(doc, resolve)


class Writer:
    """Writes states into a crowd with increasing revisions, as a hub would."""

    def __init__(self, crowd: Crowd) -> None:
        self.crowd = crowd
        self.rev = 0

    def put(self, state: AvatarState) -> AvatarState:
        self.rev += 1
        stored = dataclasses.replace(state, rev=self.rev)
        assert self.crowd.upsert([stored]) == [stored]
        return stored

    def set(self, avatar_id: str, t: Target, now: float) -> AvatarState:
        return self.put(self.crowd.transition(avatar_id, t, now, TTL))

    def play(self, avatar_id: str, f: Flow, now: float, transition_s: float = 0.0) -> AvatarState:
        return self.put(
            self.crowd.playback(
                avatar_id, f, now, TTL, transition_s=transition_s, ease=0, bias_valence_weight=0.25, symmetric_mix=0.0
            )
        )


def crowd() -> tuple[Crowd, Writer]:
    c = Crowd(BETA)
    return c, Writer(c)


def zeros_face() -> np.ndarray:
    return np.zeros((2, 12))
