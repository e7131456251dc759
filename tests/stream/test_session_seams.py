"""StreamSession's read-only views for tests and drivers: own_state, the private avatar "self"'s state."""

from __future__ import annotations

import json
from typing import Any

import pytest

from asymface.stream.session import StreamSession

from .helpers import crowd, resolve

T0 = 1_000_000.0


def send(session: StreamSession, now: float, **message: Any) -> None:
    session.receive(json.dumps(message), now)


def test_own_state_is_none_until_a_set_and_none_again_after_unsubscribing_self() -> None:
    c, _ = crowd()
    s = StreamSession(c, resolve, T0)
    send(s, T0, type="hello", fps=10)
    assert s.own_state is None
    send(s, T0, type="set", target={"left": {"keyword": "happy"}, "transition_s": 0})
    state = s.own_state
    assert state is not None and state.rev == 1
    send(s, T0 + 0.1, type="unsubscribe", avatars=["self"])
    assert s.own_state is None


def test_own_state_cannot_be_assigned() -> None:
    c, _ = crowd()
    s = StreamSession(c, resolve, T0)
    with pytest.raises(AttributeError):
        s.own_state = None  # type: ignore[misc]
