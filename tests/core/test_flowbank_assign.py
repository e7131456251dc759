"""Tests of FlowBank.assign (core/flows.py): flows written into a bank's columns in place, or refused.

After an assign every sample must be bit for bit that of a bank packed from scratch with the same flows
(compared as bytes, so that even the sign of a zero counts); a refusal must leave the bank as it was.
"""

from __future__ import annotations

import re
from typing import Any

import numpy as np
import pytest
from hypothesis import event, given, settings
from hypothesis import strategies as st

from asymface.core.errors import InvalidParameter
from asymface.core.flows import Flow, FlowBank, parse_flow

from .test_flows import A, B, _mixed_flows, flow, flow_docs, key, resolve, sample_times, scalar_tracks, vad_tracks

TIMES = np.concatenate([[-5.0, 0.0, 1.0, 2.0, 3.0, 4.0, 6.0, 9.0], np.random.default_rng(11).uniform(-2, 130, 60)])


def _bits(a: np.ndarray) -> tuple[tuple[int, ...], str, bytes]:
    return a.shape, str(a.dtype), np.ascontiguousarray(a).tobytes()


def _same_bits(bank: FlowBank, flows: list[Flow], times: np.ndarray = TIMES) -> None:
    """bank samples, bit for bit, as FlowBank(flows) does, at times shared by all flows and per flow."""
    scratch = FlowBank(flows)
    assert bank.flows == tuple(flows)
    assert len(bank) == len(flows)
    assert _bits(bank.duration) == _bits(scratch.duration)
    per_flow = times[:, None] + np.linspace(0.0, 3.7, len(flows))  # (T, N): each flow its own clock
    for t in (times, per_flow):
        got, want = bank.sample(t), scratch.sample(t)
        for name in ("vad", "bias", "inter_face"):
            assert _bits(getattr(got, name)) == _bits(getattr(want, name)), name


def two_keys(t1: float, loop: bool = True, ease: str | None = None) -> Flow:
    """A two-key looping flow per side, as bench/crowd.py's crowd plays them."""
    return flow([key(0.0, A, ease), key(t1, B)], right=[key(0.0, B, ease), key(2.0, A)], loop=loop)


def _crowd(n: int) -> list[Flow]:
    return [two_keys(1.0 + i % 7) for i in range(n)]


# --- cases -------------------------------------------------------------------------------------------

LIVE_SCALARS = {
    "bias": [{"t": 0.0, "value": -0.5}, {"t": 3.0, "value": 0.5, "ease": "linear"}],
    "inter_face": [{"t": 1.0, "value": 0.25, "ease": "step"}, {"t": 2.0, "value": -0.25}],
}


@pytest.mark.parametrize(
    ("base", "column", "new"),
    [
        pytest.param(_crowd(6), 3, two_keys(9.5), id="other-duration"),
        pytest.param(_crowd(6), 0, two_keys(2.0, loop=False), id="loop-to-once"),
        pytest.param(_crowd(6), 5, two_keys(0.0), id="duration-zero"),
        pytest.param(_crowd(6), 2, two_keys(4.0, ease="linear"), id="new-ease"),
        pytest.param(_crowd(6), 1, flow([key(0.0, B)], right=[key(0.0, A), key(1.0, B)]), id="one-key-left"),
        pytest.param(_crowd(6), 4, flow([key(0.5, -A, "cubic")]), id="one-key-both"),
        pytest.param(_crowd(6), 3, flow([key(0.0, A, "step"), key(1.0, A)], loop=True), id="hold"),
        pytest.param(_mixed_flows(), 1, two_keys(3.0), id="fewer-keys"),
        pytest.param(_mixed_flows(), 3, flow([key(0.0, A, "cubic"), key(2.0, B), key(2.0, -B)]), id="cubic"),
        pytest.param(_mixed_flows(), 2, flow([key(0.0, B)], **LIVE_SCALARS), id="live-scalars"),
        pytest.param(_mixed_flows(), 2, flow([key(0.0, B)], bias=[{"t": 3.0, "value": 1.0}]), id="one-key-scalar"),
        pytest.param([two_keys(1.0)], 0, two_keys(6.0, ease="smooth"), id="bank-of-one"),
    ],
)
def test_assign_writes_the_column_and_samples_as_a_bank_packed_from_scratch(
    base: list[Flow], column: int, new: Flow
) -> None:
    bank = FlowBank(base)
    assert bank.assign(np.array([column]), [new]) is True
    _same_bits(bank, [new if n == column else f for n, f in enumerate(base)])


def test_assign_of_several_columns_and_again() -> None:
    base = _crowd(10)
    bank = FlowBank(base)
    wanted = list(base)
    for columns, new in (([7, 2, 5], [two_keys(3.3), two_keys(0.4, False), flow([key(0.0, B)])]), ([2], [base[0]])):
        assert bank.assign(np.array(columns), new)
        for c, f in zip(columns, new, strict=True):
            wanted[c] = f
        _same_bits(bank, wanted)
    assert bank.assign(np.array([], dtype=np.intp), [])  # nothing to write
    _same_bits(bank, wanted)


def test_assign_keeps_the_sampling_path_of_a_bank_packed_from_scratch() -> None:
    # The eases a bank's rows use pick its sampling path (a single ease skips the per-slot select): an assign
    # that removes the only linear flow gives back the smooth-only path, a one-key track takes a present ease.
    base = _crowd(5)
    bank = FlowBank(base)
    assert bank.assign(np.array([1]), [two_keys(2.0, ease="linear")])
    assert bank.vad_eases == {"linear", "smooth"}
    smooth, still = two_keys(2.0), flow([key(0.0, A, "cubic")])
    assert bank.assign(np.array([1, 3]), [smooth, still])
    wanted = [base[0], smooth, base[2], still, base[4]]
    assert bank.vad_eases == FlowBank(wanted).vad_eases == {"smooth"}
    _same_bits(bank, wanted)


def test_assign_to_a_bank_that_shares_its_tables_leaves_the_others_alone() -> None:
    # A bank of one flow is that flow's own cached tables; an update that changes nothing shares the old bank's.
    f, g = two_keys(1.0), two_keys(5.0)
    alone = f.sample(TIMES)
    one = FlowBank([f])
    assert one.assign(np.array([0]), [g])
    _same_bits(one, [g])
    assert _bits(f.sample(TIMES).vad) == _bits(alone.vad)
    _same_bits(FlowBank([f]), [f])
    base = _crowd(4)
    bank = FlowBank(base)
    same = bank.update(base, np.arange(4))
    assert same.assign(np.array([2]), [g])
    _same_bits(bank, base)
    _same_bits(same, [base[0], base[1], g, base[3]])
    again = bank.update(base, np.arange(4))  # and the other way round: the old bank written, the new one kept
    assert bank.assign(np.array([1]), [g])
    _same_bits(again, base)
    _same_bits(bank, [base[0], g, base[2], base[3]])


def test_update_from_an_assigned_bank_samples_as_from_scratch() -> None:
    base = _crowd(6)
    bank = FlowBank(base)
    assert bank.assign(np.array([4]), [two_keys(2.5)])
    flows = list(bank.flows)
    wanted = [flows[5], flows[4], flow([key(0.0, A), key(1.0, B), key(2.0, A)]), flows[0]]
    _same_bits(bank.update(wanted, np.array([5, 4, -1, 0])), wanted)


# --- refusals ----------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("base", "new"),
    [
        pytest.param(_crowd(4), flow([key(0.0, A), key(1.0, B), key(2.0, A)]), id="more-keys"),
        pytest.param(_crowd(4), flow([key(0.0, A), key(1.0, B)], **LIVE_SCALARS), id="live-bias"),
        pytest.param(_crowd(4), two_keys(3.0, ease="cubic"), id="cubic-without-tables"),
        pytest.param([flow([key(0.0, A)]), *_crowd(3)], two_keys(2.0), id="live-into-one-key"),
        pytest.param(
            [flow([key(0.0, A), key(1.0, B)], **LIVE_SCALARS)] * 3,
            flow(
                [key(0.0, A), key(1.0, B)], bias=[{"t": 0.0, "value": 0.1}, {"t": 1, "value": 0}, {"t": 2, "value": 0}]
            ),
            id="more-scalar-keys",
        ),
    ],
)
def test_assign_refuses_a_flow_that_does_not_fit_and_changes_nothing(base: list[Flow], new: Flow) -> None:
    bank = FlowBank(base)
    assert bank.assign(np.array([0]), [new]) is False
    _same_bits(bank, base)
    assert bank.assign(np.array([1, 0]), [two_keys(2.0), new]) is False  # one misfit refuses the lot
    _same_bits(bank, base)
    wanted = [new, *base[1:]]
    _same_bits(bank.update(wanted, np.array([-1, *range(1, len(base))])), wanted)  # the fallback


@pytest.mark.parametrize(
    ("columns", "message"),
    [
        ([0, 0], "columns names a column more than once, got 0"),
        ([1, 4], "columns must be within [0, 4), got 4"),
        ([-1, 2], "columns must be within [0, 4), got -1"),
        ([1], "must be (2,) integers"),
        ([1.0, 2.0], "must be (2,) integers"),
    ],
    ids=["twice", "past-the-end", "negative", "shape", "floats"],
)
def test_assign_rejects_bad_columns(columns: list[Any], message: str) -> None:
    base = _crowd(4)
    bank = FlowBank(base)
    with pytest.raises(InvalidParameter, match=re.escape(message)):
        bank.assign(np.array(columns), [two_keys(2.0), two_keys(3.0)])
    _same_bits(bank, base)


# --- properties --------------------------------------------------------------------------------------

# Flows with every track live (two keys or more) make banks that many flows fit; flow_docs mixes one-key
# and absent tracks in, so that refusals and one-key writes come up too.
full_docs = st.fixed_dictionaries(
    {
        "left": vad_tracks,
        "right": vad_tracks,
        "bias": scalar_tracks().filter(lambda track: len(track) > 1),
        "inter_face": scalar_tracks().filter(lambda track: len(track) > 1),
    },
    optional={"loop": st.booleans()},
)
bank_docs = full_docs | flow_docs
writes = st.lists(
    st.tuples(st.lists(st.integers(0, 5), min_size=1, max_size=3), st.lists(bank_docs, min_size=3, max_size=3)),
    min_size=1,
    max_size=3,
)


@settings(deadline=None, max_examples=100)
@given(st.lists(bank_docs, min_size=1, max_size=6), writes, sample_times)
def test_assign_then_sample_is_bit_identical_to_a_bank_packed_from_scratch(
    docs: list[dict[str, Any]], steps: list[tuple[list[int], list[dict[str, Any]]]], times: np.ndarray
) -> None:
    flows = [parse_flow(doc, resolve) for doc in docs]
    bank = FlowBank(flows)
    for picks, new_docs in steps:
        columns = list(dict.fromkeys(p % len(flows) for p in picks))
        new = [parse_flow(doc, resolve) for doc in new_docs[: len(columns)]]
        written = bank.assign(np.array(columns), new)
        event("written" if written else "refused")
        if written:
            for c, f in zip(columns, new, strict=True):
                flows[c] = f
        _same_bits(bank, flows, times)  # written, or (refused) as it was
