"""The ledger's conversions of ticks (the common time base) to a unit's own cycles (archsim.timing.segments)."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings, strategies as st

from archsim.timing.segments import Ledger
from archsim.timing.topology import MAX_TICKS


@settings(max_examples=200, deadline=None)
@given(st.lists(st.integers(1, 1000), min_size=1, max_size=6),
       st.lists(st.tuples(st.integers(0, 5), st.one_of(st.integers(0, 10**6), st.integers(0, MAX_TICKS))),
                min_size=0, max_size=20))
def test_many_in_cycles_is_in_cycles_for_each(periods, picks):
    # the same value and type (an int when whole, else the float of int / int), whatever the ticks
    ledger = Ledger(tuple(f"u{i}" for i in range(len(periods))), 1000, np.array(periods, np.int64))
    units = np.array([u % len(periods) for u, _ in picks], np.int64)
    ticks = np.array([t for _, t in picks], np.int64)
    got = ledger.many_in_cycles(units, ticks)
    want = [ledger.in_cycles(int(u), int(t)) for u, t in zip(units, ticks)]
    assert [(type(g), g) for g in got] == [(type(w), w) for w in want]


def test_many_in_cycles_past_float64s_exact_integers():
    # 2**53 + 3 ticks of a 3-tick clock: float64 would round the ticks to 2**53 + 4 first, a quotient
    # half a cycle off the correctly rounded 3002399751580331.5
    ledger = Ledger(("a",), 1000, np.array([3], np.int64))
    t = 2**53 + 3
    assert ledger.many_in_cycles(np.array([0]), np.array([t], np.int64)).tolist() == [t / 3] == [3002399751580331.5]
    whole = ledger.many_in_cycles(np.array([0]), np.array([3 * 2**52], np.int64)).tolist()
    assert whole == [2**52] and type(whole[0]) is int
