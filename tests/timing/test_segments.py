"""The ledger (archsim.timing.segments): its conversions of ticks (the common time base) to a unit's own
cycles, and its attribution of a chunk's ticks to the segments they fall in."""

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


@st.composite
def early_rows(draw, U):
    """Ledger.attribute's early rows: unit, gap start <= idle end <= start <= finish <= leave."""
    rows = []
    for _ in range(draw(st.integers(1, 6))):
        points = sorted(draw(st.lists(st.integers(0, 60), min_size=5, max_size=5)))
        rows.append([draw(st.integers(0, U - 1)), *points])
    return np.array(rows, np.int64)


@settings(max_examples=300, deadline=None)
@given(data=st.data(), steps=st.lists(st.integers(0, 15), min_size=0, max_size=5))
def test_attribute_puts_each_early_interval_in_the_segments_it_lies_in(data, steps):
    """A chunk's accounts go to the open segment but for the parts of its early items' intervals (idle
    [gap start, idle end), busy [start, finish), stalled [finish, leave)) that lie before the last
    segment's end, which go to the segments they lie in, segment k holding [end k - 1, end k); every
    tick stays accounted for once."""
    U = 3
    ledger = Ledger(tuple(f"u{i}" for i in range(U)), 1000, np.ones(U, np.int64))
    ends = np.cumsum(steps).tolist()
    for end in ends:
        ledger.close("pass", 1, end)
    early = data.draw(early_rows(U))
    acc = np.zeros((3, U), np.int64)
    for u, g, idle_end, start, finish, leave in early.tolist():
        acc[:, u] += (finish - start, leave - finish, idle_end - g)
    acc += np.array(data.draw(st.lists(st.integers(0, 9), min_size=3 * U, max_size=3 * U)), np.int64).reshape(3, U)
    ledger.attribute(acc, early)

    want = np.zeros((len(ends) + 1, 3, U), np.int64)  # the segments', then the open one's
    want[-1] = acc
    bounds = [-1, *[ledger.segments[k].end for k in range(len(ends))]]
    for u, g, idle_end, start, finish, leave in early.tolist():
        for state, (a, b) in enumerate(((start, finish), (finish, leave), (g, idle_end))):
            for k in range(len(ends)):
                cut = max(0, min(b, bounds[k + 1]) - max(a, bounds[k]))  # its overlap with [end k - 1, end k)
                want[k, state, u] += cut
                want[-1, state, u] -= cut
    got = np.stack([seg.acc for seg in ledger.segments] + [ledger.open.acc])
    np.testing.assert_array_equal(got, want)
