"""A draw call's items (archsim/timing/items.py): draw_chunk makes them and solves them as it goes;
its items are the ones the module docstring defines (a reference written out below) and its timing is
the generic sweep's of those items (chunks.ChunkedTiming.step), carried state and accounts alike."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from archsim.timing.chunks import ChunkedTiming
from archsim.timing.items import draw_chunk


def reference_items(ids, heads, vertex_service, ge_service, vr_service, triangle_vertex, pe_service, span_triangle,
                    span_length, ae_service, n_ie, sp_service, sp_first_service, engine, ie_service, ie_code):
    """The draw call's items (unit, service, parent) in preorder, one Python loop per level."""
    host, ge, vr, pe, ae, sp0, ie0 = (int(i) for i in ids)
    if len(ie_code):  # fragment f's ticks by its code
        ie_service = ie_service[ie_code]
    items = []

    def add(unit, service, parent):
        items.append((unit, int(service), parent))
        return len(items) - 1

    t = s = f = h = 0
    for j in range(len(ge_service) + 1):
        while h < len(heads) and heads[h, 0] == j:
            add(ge, heads[h, 2], add(host, heads[h, 1], -1))
            h += 1
        if j == len(ge_service):
            break
        v = add(vr, vr_service, add(ge, ge_service[j], add(host, vertex_service[j], -1)))
        while t < len(triangle_vertex) and triangle_vertex[t] == j:
            tri = add(pe, pe_service, v)
            while s < len(span_triangle) and span_triangle[s] == t:
                span = add(ae, ae_service, tri)
                sp = sp0 + int(engine[f]) // n_ie if span_length[s] else -1
                for k in range(span_length[s]):
                    add(ie0 + int(engine[f]), ie_service[f], add(sp, sp_first_service if k == 0 else sp_service, span))
                    f += 1
                s += 1
            t += 1
    return tuple(np.array(c, dt) for c, dt in zip(zip(*items), (np.int32, np.int64, np.int32))) if items else (
        np.zeros(0, np.int32), np.zeros(0, np.int64), np.zeros(0, np.int32))


@st.composite
def networks(draw):
    """A pipeline-shaped unit network (host, geometry engine, reorganizer, poly and area engines, span
    processors, each with its image engines) with random clocks, latencies and FIFO depths."""
    n_sp, n_ie = draw(st.integers(1, 3)), draw(st.integers(1, 3))
    U = 5 + n_sp + n_sp * n_ie
    parent_unit = [-1, 0, 1, 2, 3] + [4] * n_sp + [5 + i // n_ie for i in range(n_sp * n_ie)]
    period = draw(st.lists(st.integers(1, 4), min_size=U, max_size=U))
    latency = draw(st.lists(st.integers(0, 3), min_size=U, max_size=U))
    depth = draw(st.lists(st.integers(1, 4), min_size=U, max_size=U))
    return n_sp, n_ie, parent_unit, period, latency, depth


@st.composite
def draw_calls(draw, net):
    """draw_chunk's arguments for a draw call on net: vertices, the triangles they complete, spans
    (some without fragments), fragments on random engines and pending commands, every service a whole
    number of its unit's periods; and the item count, groups and split tick for the step."""
    n_sp, n_ie, _, period, _, _ = net
    ids = np.array([0, 1, 2, 3, 4, 5, 5 + n_sp], np.int64)
    cycles = st.integers(1, 5)

    def indices(count, below):  # nondecreasing, each below `below`
        if count == 0:
            return np.zeros(0, np.int64)
        return np.sort(np.array(draw(st.lists(st.integers(0, below - 1), min_size=count, max_size=count)), np.int64))

    n = draw(st.integers(0, 8))
    m = draw(st.integers(0, 10)) if n else 0
    ns = draw(st.integers(0, 12)) if m else 0
    triangle_vertex, span_triangle = indices(m, n), indices(ns, m)
    span_length = np.array(draw(st.lists(st.integers(0, 7), min_size=ns, max_size=ns)), np.int64)
    nf = int(span_length.sum())
    engine = np.array(draw(st.lists(st.integers(0, n_sp * n_ie - 1), min_size=nf, max_size=nf)), np.int64)
    if draw(st.booleans()):  # each fragment's ticks of its own
        ie_service = np.array([draw(cycles) * period[ids[6] + e] for e in engine], np.int64)
        ie_code = np.zeros(0, np.int8)
    else:  # a table of ticks by outcome code (whole periods of every engine) and each fragment's code
        ie_period = int(np.lcm.reduce(period[ids[6]:]))
        ie_service = np.array([draw(cycles) * ie_period for _ in range(3)], np.int64)
        ie_code = np.array(draw(st.lists(st.integers(0, 2), min_size=nf, max_size=nf)), np.int8)
    heads = np.array([[at, draw(cycles) * period[0], draw(cycles) * period[1]] for at in indices(draw(
        st.integers(0, 3)), n + 1)], np.int64).reshape(-1, 3)
    sp_period = int(np.lcm.reduce(period[5:5 + n_sp]))  # a span's services: whole periods of any span processor
    args = (ids, heads, np.array([draw(cycles) * period[0] for _ in range(n)], np.int64),
            np.array([draw(cycles) * period[1] for _ in range(n)], np.int64),
            draw(cycles) * period[2], triangle_vertex, draw(cycles) * period[3], span_triangle, span_length,
            draw(cycles) * period[4], n_ie, draw(cycles) * sp_period, draw(cycles) * sp_period, engine, ie_service,
            ie_code)
    N = 2 * len(heads) + 3 * n + m + ns + 2 * nf
    # groups begin at host items (a call's pending commands or its first vertex, as a batch's calls do)
    starts = np.flatnonzero(reference_items(*args)[0] == ids[0]).tolist() or [0]
    return args, N, sorted({0, *draw(st.lists(st.sampled_from(starts), max_size=3))}), draw(st.integers(0, 40))


def _state(chunks: ChunkedTiming):
    return chunks.last_leave, chunks._release.copy(), chunks.drain_cycle, chunks.busy, chunks.stalled, chunks.idle


@settings(max_examples=300, deadline=None)
@given(st.data())
def test_draw_chunk_makes_the_reference_items_and_times_them_as_the_sweep_does(data):
    """Draw calls in a row on one network (each meets the state the one before leaves): each one's
    items are the reference's, and its step (accounts, groups, early items, carried state) is the one
    ChunkedTiming.step computes from those items, on a twin of the network."""
    net = data.draw(networks())
    _, _, parent_unit, period, latency, depth = net
    names = [f"u{i}" for i in range(len(parent_unit))]
    walked, swept = (ChunkedTiming(names, parent_unit, depth, period=period, latency=latency) for _ in range(2))
    for _ in range(data.draw(st.integers(1, 3))):
        args, N, groups, split = data.draw(draw_calls(net))
        items = tuple(np.empty(N, dt) for dt in (np.int32, np.int64, np.int32))
        a = walked.step_walked(draw_chunk, args, np.append(groups[1:], N), split=split, items=items)
        reference = reference_items(*args)
        for got, want in zip(items, reference):
            np.testing.assert_array_equal(got, want)
        b = swept.step(*reference, aligned=True, groups=groups, split=split)
        for field in ("busy", "stalled", "idle", "group_busy", "group_drain", "early"):
            np.testing.assert_array_equal(getattr(a, field), getattr(b, field), err_msg=field)
        for x, y in zip(_state(walked), _state(swept)):
            np.testing.assert_array_equal(x, y)


@settings(max_examples=200, deadline=None)
@given(data=st.data(), calls=st.integers(1, 6), first_host=st.sampled_from([0, 0, 3, 40]))
def test_batch_calls_lays_a_batch_out_as_numpys_searches_and_the_costs_ticks(data, calls, first_host):
    """items.batch_calls (PipelineTiming.draw's layout of a batch's calls) against the same written
    with numpy's searchsorted and cumsums: each call's head (the pending commands before the first,
    commands[k] before call k, with the tables' ticks of that count) and end in the chunk, each
    vertex's host and geometry engine ticks (its call's; the latter none if a vertex clips), and the
    largest of the heads' and the engines' ticks."""
    from archsim.timing.items import batch_calls

    sent = np.array(data.draw(st.lists(st.integers(0, 6), min_size=calls, max_size=calls)), np.int64)
    commands = np.array([0] + data.draw(st.lists(st.integers(0, 3), min_size=calls - 1, max_size=calls - 1)),
                        np.int64)
    n = int(sent.sum())
    triangle_vertex = np.sort(np.array(data.draw(st.lists(st.integers(0, max(n - 1, 0)), max_size=8)),
                                       np.int64)) if n else np.zeros(0, np.int64)
    m = len(triangle_vertex)
    span_triangle = np.sort(np.array(data.draw(st.lists(st.integers(0, max(m - 1, 0)), max_size=10)),
                                     np.int64)) if m else np.zeros(0, np.int64)
    span_length = np.array(data.draw(st.lists(st.integers(0, 4), min_size=len(span_triangle),
                                              max_size=len(span_triangle))), np.int64)
    host_ticks = np.array(data.draw(st.lists(st.integers(1, 10**6), min_size=4, max_size=4)), np.int64)
    ge_ticks = np.array(data.draw(st.lists(st.integers(1, 10**6), min_size=4, max_size=4)), np.int64)
    clipped_at_vertex = np.array(data.draw(st.lists(st.sampled_from([0, 0, 0, 1, 2]), min_size=n, max_size=n)),
                                 np.int64)
    call_host, call_ge = (np.array(data.draw(st.lists(st.integers(1, 10**6), min_size=calls, max_size=calls)),
                                   np.int64) for _ in range(2))
    ie_service = np.array(data.draw(st.lists(st.integers(1, 10**7), max_size=5)), np.int64)
    heads, group_end, host_service, ge_service, clipped, largest = batch_calls(
        sent, commands, first_host, 7, host_ticks, ge_ticks, triangle_vertex, span_triangle, span_length,
        int(span_length.sum()), clipped_at_vertex, call_host, call_ge, ie_service)

    v0 = np.cumsum(sent) - sent
    has = commands > 0
    has[0] = first_host > 0
    t0 = np.searchsorted(triangle_vertex, v0)
    s0 = np.searchsorted(span_triangle, t0)
    f0 = np.concatenate([np.zeros(1, np.int64), np.cumsum(span_length)])[s0]
    start = 2 * (np.cumsum(has) - has) + 3 * v0 + t0 + s0 + 2 * f0
    N = 2 * int(has.sum()) + 3 * n + m + len(span_triangle) + 2 * int(span_length.sum())
    assert group_end.tolist() == start[1:].tolist() + [N]
    rows = np.flatnonzero(has)
    assert heads[:, 0].tolist() == v0[rows].tolist()
    want_host, want_ge = host_ticks[commands[rows]], ge_ticks[commands[rows]]
    if has[0]:
        want_host[0], want_ge[0] = first_host, 7
    assert heads[:, 1].tolist() == want_host.tolist() and heads[:, 2].tolist() == want_ge.tolist()
    assert clipped == bool(clipped_at_vertex.any())
    assert host_service.tolist() == np.repeat(call_host, sent).tolist()
    assert ge_service.tolist() == ([] if clipped else np.repeat(call_ge, sent).tolist())
    assert largest == max([0, *want_host.tolist(), *want_ge.tolist(), *ie_service.tolist()])


@settings(max_examples=200, deadline=None)
@given(busy=st.lists(st.lists(st.integers(0, 5), min_size=4, max_size=4), min_size=1, max_size=5),
       steps=st.lists(st.integers(0, 9), min_size=5, max_size=5), before=st.integers(0, 30))
def test_call_rows_are_each_calls_added_ticks_and_numpys_argmax(busy, steps, before):
    """items.call_rows: each call's ticks added to the end (its drain, at least the end before, less
    the call before's) and its busiest unit as numpy's argmax picks it (the first of a tie)."""
    from archsim.timing.items import call_rows

    group_busy = np.array(busy, np.int64)
    group_drain = np.cumsum(steps[:len(busy)]).astype(np.int64)  # drains are nondecreasing
    ticks, top, top_busy = call_rows(group_busy, group_drain, before)
    drain = np.maximum(group_drain, before)
    assert ticks.tolist() == np.diff(drain, prepend=before).tolist()
    assert top.tolist() == np.argmax(group_busy, axis=1).tolist()
    assert top_busy.tolist() == group_busy.max(axis=1).tolist()
