"""The timing model: the fast model (fast.py) against the stepped reference (stepped.py), and both
against the model's defining properties (archsim/timing/network.py's docstring).

- Random valid networks (a forest of 1-8 units, FIFO depths 1-4, up to 60 items with 0-4 children each,
  services of 1-6 ticks, now and then ready/hold floors, and mostly clock periods of 1-4 ticks and
  latencies of 0-3 per unit) must give exactly the same Timing in both models, idle ticks, gap starts
  and issue ticks included; the stepped model must also satisfy the docstring's recurrence, evaluated
  literally here (_recurrence) as a third opinion, its busy/stalled/starved/idle must be the
  docstring's sums (check_totals, which adds them up to the total), and the fast model must agree with
  its kernel run as plain Python too (jit.disabled()).
- Tight gates (the Ramulator habit): hand-made networks with every tick written out (childless items,
  floors, clock edges, latencies, idle against starved among them), and on random networks every
  start/leave equals the earliest clock edge its constraints allow, never one earlier or later.
- Closed forms: a stream of identical items runs at the slowest unit's rate; a lone item's latency is the
  sum of the services on its path.
- FIFO depths change timing only: each unit's start order is fixed, and deeper FIFOs never delay anything.
- The fast model's cost grows with the items, not the ticks: scaling every service, floor, period and
  latency by 1000 scales every tick by 1000 exactly (the model is max-plus, and a ceiling to a
  multiple of k * P is k times the ceiling to a multiple of P) and leaves the fast model's work alone.
- validate() rejects each broken rule with a message.
- Chunks (chunks.py): a random network cut into 1-4 chunks between source items' subtrees, solved chunk
  by chunk with the carried state, gives exactly the whole network's timing; hand-made carries too.

fast.py is imported lazily: until it exists, the tests that need it skip (with that reason); an error
inside fast.py fails them.
"""

from __future__ import annotations

import contextlib
import dataclasses
import importlib
import importlib.util
import re

import numpy as np
import pytest
from hypothesis import given, note, settings, strategies as st

from archsim.core import jit
from archsim.timing.network import Network, Timing
from archsim.timing.stepped import simulate_stepped

MAX_ITEMS = 60


# ---------------------------------------------------------------------------------------------- helpers

def fast_simulate():
    """archsim.timing.fast.simulate, imported on first use; skip while fast.py does not exist yet."""
    if importlib.util.find_spec("archsim.timing.fast") is None:
        pytest.skip("archsim/timing/fast.py does not exist yet")
    return importlib.import_module("archsim.timing.fast").simulate


def simulator(model: str):
    return simulate_stepped if model == "stepped" else fast_simulate()


MODELS = ["stepped", "fast"]


def _floor(values, n):
    return None if values is None else np.array(values, np.int64).reshape(n)


def make_net(parent_unit, depth, items, names=None, ready=None, hold=None, period=None, latency=None) -> Network:
    """A Network from per-unit lists and items given as (unit, service, parent item) in array order,
    with optional per-item ready/hold floors (lists, or None for all zeros) and per-unit clock periods
    and latencies (lists, or None for all 1 / all 0)."""
    items = list(items)
    net = Network(
        unit_names=tuple(names or (chr(ord("A") + u) for u in range(len(parent_unit)))),
        parent_unit=np.array(parent_unit, np.int64),
        fifo_depth=np.array(depth, np.int64),
        item_unit=np.array([i[0] for i in items], np.int64).reshape(len(items)),
        service=np.array([i[1] for i in items], np.int64).reshape(len(items)),
        parent=np.array([i[2] for i in items], np.int64).reshape(len(items)),
        ready=_floor(ready, len(items)),
        hold=_floor(hold, len(items)),
        period=_floor(period, len(parent_unit)),
        latency=_floor(latency, len(parent_unit)),
    )
    return net


def with_(net: Network, **changes) -> Network:
    """net with some fields replaced (ready=None / hold=None drop a floor, period=None / latency=None the
    clocks)."""
    fields = dict(unit_names=net.unit_names, parent_unit=net.parent_unit, fifo_depth=net.fifo_depth,
                  item_unit=net.item_unit, service=net.service, parent=net.parent, ready=net.ready,
                  hold=net.hold, period=net.period, latency=net.latency)
    fields.update({k: v if k == "unit_names" or v is None else np.asarray(v, np.int64) for k, v in changes.items()})
    return Network(**fields)


def describe(net: Network) -> str:
    """The network as text that can be pasted back into make_net()."""
    items = [(int(u), int(s), int(p)) for u, s, p in zip(net.item_unit, net.service, net.parent)]
    floors = "".join(f",\n         {k}={np.asarray(v).tolist()}"
                     for k, v in (("ready", net.ready), ("hold", net.hold), ("period", net.period),
                                  ("latency", net.latency)) if v is not None)
    return (f"make_net(parent_unit={net.parent_unit.tolist()}, depth={net.fifo_depth.tolist()},\n"
            f"         items={items}{floors})")


def describe_timing(t: Timing) -> str:
    return (f"total={t.total_cycles} busy={t.busy.tolist()} stalled={t.stalled.tolist()} "
            f"starved={t.starved.tolist()} idle={t.idle.tolist()}\n start={t.start.tolist()}\n"
            f" finish={t.finish.tolist()}\n leave={t.leave.tolist()}\n gap_start={t.gap_start.tolist()}\n"
            f" issued={t.issued.tolist()}")


def links(net: Network):
    """Per item: the previous item of its unit, its last child, and the token fifo_depth places before
    its own token in the FIFO of its children's unit (-1 where there is none)."""
    N = net.n_items
    iu, par = net.item_unit.tolist(), net.parent.tolist()
    prev, last_seen = [-1] * N, {}
    for i in range(N):
        prev[i] = last_seen.get(iu[i], -1)
        last_seen[iu[i]] = i
    last_child, child_unit = [-1] * N, [-1] * N
    for i in range(N):
        if par[i] >= 0:
            last_child[par[i]] = max(last_child[par[i]], i)
            child_unit[par[i]] = iu[i]
    tokens: dict[int, list[int]] = {}
    blocker = [-1] * N
    for i in range(N):  # a unit's items are in array order, so its tokens enter each FIFO in array order
        v = child_unit[i]
        if v >= 0:
            queue = tokens.setdefault(v, [])
            d = int(net.fifo_depth[v])
            if len(queue) >= d:
                blocker[i] = queue[len(queue) - d]
            queue.append(i)
    return prev, last_child, blocker


def roots(net: Network) -> list[int]:
    """Per item its source ancestor (itself for a source item), by walking up its parents."""
    par = net.parent.tolist()
    out = []
    for j in range(net.n_items):
        while par[j] >= 0:
            j = par[j]
        out.append(j)
    return out


def next_edge(t: int, period: int) -> int:
    """The least multiple of period that is >= t (network.py's edge, written independently)."""
    return -(-t // period) * period


def _recurrence(net: Network) -> tuple[list[int], list[int]]:
    """start and leave from network.py's recurrence, read literally and iterated to its fixed point
    from below (Jacobi iteration; it converges in at most 2N+1 rounds because the dependencies are
    acyclic, and failing to converge would show a cycle)."""
    N = net.n_items
    svc, par, iu = net.service.tolist(), net.parent.tolist(), net.item_unit.tolist()
    ready, hold = net.ready_floor().tolist(), net.hold_floor().tolist()
    P, lat = net.periods().tolist(), net.latencies().tolist()
    prev, last_child, blocker = links(net)
    S, L = [0] * N, [0] * N
    for _ in range(2 * N + 2):
        S2 = [next_edge(max(L[par[j]] + lat[iu[j]] if par[j] >= 0 else 0, L[prev[j]] if prev[j] >= 0 else 0,
                            ready[j]), P[iu[j]]) for j in range(N)]
        L2 = [next_edge(max(S2[j] + svc[j], S[last_child[blocker[j]]] if blocker[j] >= 0 else 0, hold[j]), P[iu[j]])
              for j in range(N)]
        if S2 == S and L2 == L:
            return S, L
        S, L = S2, L2
    raise AssertionError("the recurrence did not converge: its dependencies have a cycle")


def assert_same(a: Timing, b: Timing, net: Network, what=("fast", "stepped")) -> None:
    if not a.same_as(b):
        raise AssertionError(f"{what[0]} and {what[1]} disagree on\n{describe(net)}\n"
                             f"{what[0]}: {describe_timing(a)}\n{what[1]}: {describe_timing(b)}")


def idle_parts(net: Network, t: Timing) -> tuple[list[int], list[int], list[int]]:
    """Per item, from network.py's definitions read literally: the start of its gap (its unit's previous
    leave, 0 for the first), its issue tick (its root's leave) and the idle ticks of its gap."""
    prev = links(net)[0]
    gap_start = [int(t.leave[prev[j]]) if prev[j] >= 0 else 0 for j in range(net.n_items)]
    issued = [int(t.leave[r]) for r in roots(net)]
    idle = [len(range(g, min(i, int(s)))) for g, i, s in zip(gap_start, issued, t.start)]
    return gap_start, issued, idle


def check_totals(net: Network, t: Timing) -> None:
    """Busy/stalled/idle/starved are network.py's per-unit sums, and the four add up to the total for
    every unit; every start and leave is on its unit's clock edge."""
    U = net.n_units
    assert t.total_cycles == (int(t.leave.max()) if net.n_items else 0)
    np.testing.assert_array_equal(t.finish, t.start + net.service)
    P = net.periods()[net.item_unit]
    assert (t.start % P == 0).all() and (t.leave % P == 0).all()
    gap_start, issued, idle_of = idle_parts(net, t)
    assert t.gap_start.tolist() == gap_start and t.issued.tolist() == issued
    busy, stalled, idle = np.zeros(U, np.int64), np.zeros(U, np.int64), np.zeros(U, np.int64)
    last_leave = np.zeros(U, np.int64)
    for j in range(net.n_items):
        u = net.item_unit[j]
        busy[u] += net.service[j]
        stalled[u] += t.leave[j] - t.finish[j]
        idle[u] += idle_of[j]
        last_leave[u] = t.leave[j]
    idle += t.total_cycles - last_leave  # the tail, and all of it for a unit without items
    np.testing.assert_array_equal(t.busy, busy)
    np.testing.assert_array_equal(t.stalled, stalled)
    np.testing.assert_array_equal(t.idle, idle)
    np.testing.assert_array_equal(t.busy + t.stalled + t.starved + t.idle, np.full(U, t.total_cycles))
    assert (t.starved >= 0).all() and (t.stalled >= 0).all()


def expect(t: Timing, start, finish, leave, total, busy, stalled, starved, idle, gap_start=None, issued=None) -> None:
    assert t.start.tolist() == start
    assert t.finish.tolist() == finish
    assert t.leave.tolist() == leave
    assert t.total_cycles == total
    assert t.busy.tolist() == busy
    assert t.stalled.tolist() == stalled
    assert t.starved.tolist() == starved
    assert t.idle.tolist() == idle
    if gap_start is not None:
        assert t.gap_start.tolist() == gap_start
    if issued is not None:
        assert t.issued.tolist() == issued


# ------------------------------------------------------------------------------------- random networks

@st.composite
def forests(draw, max_units=8):
    """parent_unit of a random forest: unit 0 is a source, each later unit hangs from a random earlier
    unit (chains and forks) or, now and then, starts a new tree."""
    U = draw(st.integers(1, max_units))
    parent_unit = [-1]
    for u in range(1, U):
        pick = draw(st.integers(0, 3 * u))  # 0..3u-1: an earlier unit; 3u: a new source
        parent_unit.append(-1 if pick == 3 * u else pick % u)
    return parent_unit


def heights(parent_unit):
    """H[u]: the most units on a downward path from u (1 for a sink): the most items that one item of u
    and its descendants can be when every item has exactly one child."""
    U = len(parent_unit)
    H = [1] * U
    for u in reversed(range(U)):  # a unit's parent has a smaller index
        if parent_unit[u] >= 0:
            H[parent_unit[u]] = max(H[parent_unit[u]], 1 + H[u])
    return H


def _draw_items(draw, rnd, parent_unit, slowest, max_items, childless):
    """One random forest of items over the units, as (unit, service, parent index) in array order, at
    most max_items of them: 1-6 source items, each item of a unit with downstream units 1-4 children in
    one of them, or none (childless tenths of the time: the item is consumed by its unit), every
    parent placed before its children."""
    U = len(parent_unit)
    down = [[v for v in range(U) if parent_unit[v] == u] for u in range(U)]
    H = heights(parent_unit)
    sources = [u for u in range(U) if parent_unit[u] < 0]
    # per unit, its items in order as (service, parent as (unit, index in that unit's list))
    per_unit: list[list[tuple[int, tuple[int, int] | None]]] = [[] for _ in range(U)]
    for _ in range(draw(st.integers(1, max(1, min(6, max_items // max(H[u] for u in sources)))))):
        per_unit[draw(st.sampled_from(sources))].append((0, None))
    # committed: the items there will be if every item not yet expanded gets one child (an upper
    # bound, H[u] per pending item; <= max_items to begin with); extra children only within the budget
    committed = sum(H[u] * len(per_unit[u]) for u in sources)
    for u in range(U):  # units in index order: a unit's items are all known before it is expanded
        for k in range(len(per_unit[u])):
            per_unit[u][k] = (draw(st.integers(1, slowest[u])), per_unit[u][k][1])
            if down[u] and not (childless and draw(st.integers(0, 9)) < childless):
                v = draw(st.sampled_from(down[u]))
                room = (max_items - committed + H[u] - 1) // H[v]
                c = min(draw(st.integers(1, 4)), max(1, room))
                committed += 1 + c * H[v] - H[u]
                per_unit[v].extend([(0, (u, k))] * c)
            else:  # a sink item, or one consumed by its unit
                committed += 1 - H[u]
    # a random interleave of the units' lists into one array, every parent before its children
    placed: dict[tuple[int, int], int] = {}
    nxt = [0] * U
    items = []
    while len(items) < sum(map(len, per_unit)):
        ready = [u for u in range(U) if nxt[u] < len(per_unit[u])
                 and (per_unit[u][nxt[u]][1] is None or per_unit[u][nxt[u]][1] in placed)]
        u = rnd.choice(ready)
        svc, p = per_unit[u][nxt[u]]
        placed[(u, nxt[u])] = len(items)
        items.append((u, svc, -1 if p is None else placed[p]))
        nxt[u] += 1
    assert len(items) <= max_items
    return items


@st.composite
def floors(draw, n):
    """ready or hold floors for n items: None half the time; otherwise a drawn share of the items get a
    cycle up to a drawn top (small ones interleave with the items' own timing, large ones dominate it),
    the others 0."""
    if not draw(st.booleans()):
        return None
    share, top = draw(st.sampled_from([1, 3, 10])), draw(st.sampled_from([4, 30, 200]))
    return [draw(st.integers(1, top)) if draw(st.integers(0, 9)) < share else 0 for _ in range(n)]


@st.composite
def clocks(draw, U):
    """(period, latency) for U units: each None a third of the time (all 1 / all 0: one clock, no
    crossings), else a period of 1-4 ticks and a latency of 0-3 ticks per unit (drawn for sources too:
    the models must ignore a source's latency)."""
    period = None if draw(st.integers(0, 2)) == 0 else [draw(st.integers(1, 4)) for _ in range(U)]
    latency = None if draw(st.integers(0, 2)) == 0 else [draw(st.integers(0, 3)) for _ in range(U)]
    return period, latency


@st.composite
def networks(draw, max_items=MAX_ITEMS, depths=st.integers(1, 4), with_floors=True):
    """A random valid network. Each unit draws its own largest service (1-6 ticks) and its items draw
    theirs up to it, so that some units are steadily slower than others and back-pressure is common.
    Some networks have childless items in units with downstream units, some ready and hold floors, most
    clock periods and latencies (clocks)."""
    parent_unit = draw(forests())
    U = len(parent_unit)
    depth = [draw(depths) for _ in range(U)]  # drawn for sources too: the models must ignore those
    slowest = [draw(st.integers(1, 6)) for _ in range(U)]
    childless = draw(st.sampled_from([0, 1, 3]))  # tenths of the items (of non-sink units) without children
    rnd = draw(st.randoms(use_true_random=False))
    items = _draw_items(draw, rnd, parent_unit, slowest, max_items, childless)
    ready = draw(floors(len(items))) if with_floors else None
    hold = draw(floors(len(items))) if with_floors else None
    period, latency = draw(clocks(U))
    net = make_net(parent_unit, depth, items, ready=ready, hold=hold, period=period, latency=latency)
    net.validate()
    return net


def chunk_of(net: Network, a: int, b: int) -> Network:
    """Items [a, b) of net as a network of their own, parents made local (a parent before a would turn
    into a negative index, or -1 for a non-source item: invalid either way)."""
    par = net.parent[a:b]
    return with_(net, item_unit=net.item_unit[a:b], service=net.service[a:b], parent=np.where(par >= 0, par - a, -1),
                 ready=None if net.ready is None else net.ready[a:b], hold=None if net.hold is None else net.hold[a:b])


@st.composite
def chunked_networks(draw, max_items=MAX_ITEMS):
    """(net, bounds): a random valid network built chunk by chunk, 1-4 chunks with [a, b) item ranges
    bounds. Each chunk is a valid network of its own (drawn like networks(), childless items included)
    placed after all earlier chunks' items in the arrays, hence in every unit's order; every source
    item draws a ready floor now and then (the host supplying it late); the units draw clocks."""
    parent_unit = draw(forests())
    U = len(parent_unit)
    depth = [draw(st.integers(1, 4)) for _ in range(U)]
    slowest = [draw(st.integers(1, 6)) for _ in range(U)]
    childless = draw(st.sampled_from([0, 1, 3]))
    rnd = draw(st.randoms(use_true_random=False))
    n_chunks = draw(st.integers(1, 4))
    items, ready, bounds = [], [], []
    for _ in range(n_chunks):
        a = len(items)
        for u, svc, p in _draw_items(draw, rnd, parent_unit, slowest, max_items // n_chunks, childless):
            items.append((u, svc, p + a if p >= 0 else -1))
            ready.append(draw(st.integers(1, 60)) if p < 0 and draw(st.integers(0, 3)) == 0 else 0)
        bounds.append((a, len(items)))
    period, latency = draw(clocks(U))
    net = make_net(parent_unit, depth, items, ready=ready, period=period, latency=latency)
    for a, b in bounds:
        chunk_of(net, a, b).validate()
    return net, bounds


# ------------------------------------------------------------------------------- agreement of the models

@settings(max_examples=1000)
@given(networks())
def test_fast_agrees_with_stepped(net):
    simulate = fast_simulate()
    note(describe(net))
    fast, stepped = simulate(net), simulate_stepped(net)
    assert_same(fast, stepped, net)
    check_totals(net, fast)


@settings(max_examples=200)
@given(networks())
def test_unjitted_fast_agrees_with_stepped(net):
    """The fast model's kernel run as plain Python (jit.disabled(), the house rule for every kernel)."""
    simulate = fast_simulate()
    note(describe(net))
    with jit.disabled():
        fast = simulate(net)
    assert_same(fast, simulate_stepped(net), net, what=("unjitted fast", "stepped"))


@settings(max_examples=300)
@given(networks())
def test_stepped_follows_the_recurrence(net):
    """The stepped model against the docstring's equations, so the reference is checked on its own."""
    note(describe(net))
    t = simulate_stepped(net)
    S, L = _recurrence(net)
    assert t.start.tolist() == S
    assert t.leave.tolist() == L
    check_totals(net, t)


@pytest.mark.parametrize("model", MODELS)
def test_empty_network(model):
    net = make_net([-1, 0], [1, 2], [])
    t = simulator(model)(net)
    assert t.total_cycles == 0
    assert t.busy.tolist() == t.stalled.tolist() == t.starved.tolist() == t.idle.tolist() == [0, 0]
    assert t.start.shape == t.finish.shape == t.leave.shape == (0,)


def test_stepped_gives_up_after_max_cycles():
    net = make_net([-1, 0], [1, 1], [(0, 1, -1), (1, 20, 0)])
    assert simulate_stepped(net, max_cycles=21).total_cycles == 21
    with pytest.raises(RuntimeError, match="still in flight"):
        simulate_stepped(net, max_cycles=20)


# ------------------------------------------------------------------------------------------ tight gates

def two_chain(depth: int) -> Network:
    """A (1 cycle per item) -> B (5 cycles per item), 3 items with one child each: B is the bottleneck."""
    return make_net([-1, 0], [1, depth], [(0, 1, -1), (0, 1, -1), (0, 1, -1), (1, 5, 0), (1, 5, 1), (1, 5, 2)])


@pytest.mark.parametrize("model", MODELS)
def test_gate_two_unit_chain_depth_1(model):
    t = simulator(model)(two_chain(1))
    # a0 leaves at 1 and b0 starts at 1, popping a0's token; a1 leaves the moment it finishes (2): the
    # FIFO is empty. a2 finishes at 3 but a1's token fills the FIFO until b1 starts at 6, when b0
    # leaves: a2 leaves at 6 exactly, not at 5. A is idle once drained (6..16); B is idle until a0, the
    # root of b0, leaves (0..1), and then never starved: B is the bottleneck.
    expect(t, start=[0, 1, 2, 1, 6, 11], finish=[1, 2, 3, 6, 11, 16], leave=[1, 2, 6, 6, 11, 16],
           total=16, busy=[3, 15], stalled=[3, 0], starved=[0, 0], idle=[10, 1],
           gap_start=[0, 1, 2, 0, 6, 11], issued=[1, 2, 6, 1, 2, 6])


@pytest.mark.parametrize("model", MODELS)
def test_gate_two_unit_chain_depth_2(model):
    t = simulator(model)(two_chain(2))
    # two tokens fit: a2's token has room at its finish (3), so it leaves at 3; B's timing is unchanged
    expect(t, start=[0, 1, 2, 1, 6, 11], finish=[1, 2, 3, 6, 11, 16], leave=[1, 2, 3, 6, 11, 16],
           total=16, busy=[3, 15], stalled=[0, 0], starved=[0, 0], idle=[13, 1])


@pytest.mark.parametrize("model", MODELS)
def test_gate_token_released_by_the_last_child(model):
    # a0 has three children in B (2 cycles each), a1 one; depth 1. a0's token stays in the FIFO until
    # its LAST child b2 starts at 5, so a1 (finished at 2) leaves at 5, not at 4 (b1 is still in service).
    net = make_net([-1, 0], [1, 1], [(0, 1, -1), (0, 1, -1), (1, 2, 0), (1, 2, 0), (1, 2, 0), (1, 2, 1)])
    t = simulator(model)(net)
    expect(t, start=[0, 1, 1, 3, 5, 7], finish=[1, 2, 3, 5, 7, 9], leave=[1, 5, 3, 5, 7, 9],
           total=9, busy=[2, 8], stalled=[3, 0], starved=[0, 0], idle=[4, 1])


@pytest.mark.parametrize("model", MODELS)
def test_gate_back_pressure_propagates(model):
    # A (1) -> B (1) -> C (10), depth 1 each, 5 items: C's back-pressure blocks B (b2 waits for b1's
    # token, released when c1 starts at 12), and then A (a4 waits for a3's token, released at 12).
    # C is idle until a0 leaves (0..1) and starved while b0, issued, is in B (1..2); A and B idle once
    # drained (12..52, 32..52), and B before a0 leaves (0..1).
    items = [(0, 1, -1)] * 5 + [(1, 1, k) for k in range(5)] + [(2, 10, 5 + k) for k in range(5)]
    t = simulator(model)(make_net([-1, 0, 1], [1, 1, 1], items))
    expect(t,
           start=[0, 1, 2, 3, 4] + [1, 2, 3, 12, 22] + [2, 12, 22, 32, 42],
           finish=[1, 2, 3, 4, 5] + [2, 3, 4, 13, 23] + [12, 22, 32, 42, 52],
           leave=[1, 2, 3, 4, 12] + [2, 3, 12, 22, 32] + [12, 22, 32, 42, 52],
           total=52, busy=[5, 5, 50], stalled=[7, 26, 0], starved=[0, 0, 1], idle=[40, 21, 1])


@pytest.mark.parametrize("model", MODELS)
def test_gate_fifo_depth_changes_the_total(model):
    # A: 1, 1, 1, 6 cycles -> B: 6, 1, 1, 1. With depth 1, a2 waits for b1 to start (7) and a3, the
    # long one, starts only then; with depth 2 a2 leaves at once and a3 overlaps B's long b0. b3 waits
    # for a3, which is still in its source unit: B is idle then (9..13 with depth 1), not starved.
    items = [(0, 1, -1), (0, 1, -1), (0, 1, -1), (0, 6, -1), (1, 6, 0), (1, 1, 1), (1, 1, 2), (1, 1, 3)]
    t1 = simulator(model)(make_net([-1, 0], [1, 1], items))
    expect(t1, start=[0, 1, 2, 7, 1, 7, 8, 13], finish=[1, 2, 3, 13, 7, 8, 9, 14],
           leave=[1, 2, 7, 13, 7, 8, 9, 14], total=14, busy=[9, 9], stalled=[4, 0], starved=[0, 0], idle=[1, 5])
    t2 = simulator(model)(make_net([-1, 0], [1, 2], items))
    expect(t2, start=[0, 1, 2, 3, 1, 7, 8, 9], finish=[1, 2, 3, 9, 7, 8, 9, 10],
           leave=[1, 2, 3, 9, 7, 8, 9, 10], total=10, busy=[9, 9], stalled=[0, 0], starved=[0, 0], idle=[1, 1])


@pytest.mark.parametrize("model", MODELS)
def test_gate_childless_item_takes_no_fifo_slot(model):
    # A (1 cycle) -> B (5 cycles), depth 1; a1 has no child (consumed by A, like a culled triangle).
    # a1 leaves at its finish (2) and pushes no token, so a2 finds the FIFO empty (a0's token was popped
    # when b0 started at 1) and leaves at 3; only a3 waits, for a2's token, released when b1 starts (6).
    # Were a1 a parent, its token would hold a2 until 6 and a3 until 11.
    net = make_net([-1, 0], [1, 1], [(0, 1, -1)] * 4 + [(1, 5, 0), (1, 5, 2), (1, 5, 3)])
    t = simulator(model)(net)
    expect(t, start=[0, 1, 2, 3, 1, 6, 11], finish=[1, 2, 3, 4, 6, 11, 16], leave=[1, 2, 3, 6, 6, 11, 16],
           total=16, busy=[4, 15], stalled=[2, 0], starved=[0, 0], idle=[10, 1])


@pytest.mark.parametrize("model", MODELS)
def test_gate_ready_and_hold_floors(model):
    # A (1) -> B (2), depth 1, two items each. a0 is held until 3 (stalled 1..3), so b0 starts at 3;
    # a1 may not start before 5 (A idle 3..5: the host has not supplied it); b1 starts when a1 leaves
    # (6); b1, a sink item, is held until 10 (stalled 8..10). b0's ready floor 2 and a1's hold floor 6
    # are already met: no effect. B is idle until each of its items' roots leaves (0..3, 5..6).
    net = make_net([-1, 0], [1, 1], [(0, 1, -1), (0, 1, -1), (1, 2, 0), (1, 2, 1)],
                   ready=[0, 5, 2, 0], hold=[3, 6, 0, 10])
    t = simulator(model)(net)
    expect(t, start=[0, 5, 3, 6], finish=[1, 6, 5, 8], leave=[3, 6, 5, 10],
           total=10, busy=[2, 4], stalled=[2, 2], starved=[0, 0], idle=[6, 4])


@pytest.mark.parametrize("model", MODELS)
def test_gate_floors_on_a_childless_item(model):
    # the same A -> B, a0 childless with ready 2 and hold 7: it starts at 2, leaves at 7 without a token
    # (no FIFO slot, but its server is held), so a1 starts at 7; b0 (a1's child) at 8.
    net = make_net([-1, 0], [1, 1], [(0, 1, -1), (0, 1, -1), (1, 2, 1)], ready=[2, 0, 0], hold=[7, 0, 0])
    t = simulator(model)(net)
    expect(t, start=[2, 7, 8], finish=[3, 8, 10], leave=[7, 8, 10], total=10, busy=[2, 2], stalled=[4, 0],
           starved=[0, 0], idle=[4, 8])


@pytest.mark.parametrize("model", MODELS)
def test_gate_a_child_starts_at_its_units_next_clock_edge(model):
    # A (period 1) -> B (period 3): a0 takes s ticks and leaves at s; b0 (1 tick) starts at B's first
    # edge at or after s: at s itself when s is a multiple of 3, else at the next one, never earlier or
    # later. It finishes a tick later and leaves at B's next edge (stalled 2). B is idle until a0 leaves
    # and starved from then until its edge.
    first_edge = {1: 3, 2: 3, 3: 3, 4: 6, 5: 6, 6: 6, 7: 9}
    for s, e in first_edge.items():
        net = make_net([-1, 0], [1, 1], [(0, s, -1), (1, 1, 0)], period=[1, 3])
        t = simulator(model)(net)
        expect(t, start=[0, e], finish=[s, e + 1], leave=[s, e + 3], total=e + 3, busy=[s, 1], stalled=[0, 2],
               starved=[0, e - s], idle=[e + 3 - s, s], gap_start=[0, 0], issued=[s, s])


@pytest.mark.parametrize("model", MODELS)
def test_gate_units_start_and_hand_on_only_on_their_own_edges(model):
    # A (period 2) -> B (period 3), depth 1. a0 (3 ticks) finishes at 3 and leaves at A's edge 4; b0
    # (2) starts at B's edge 6 and leaves at 9. a1 (1) starts at 4, finishes at 5 and waits for a0's
    # token's release (b0's start, 6). b1 starts when b0 leaves (9). a2 (1) runs 6..7; its blocker, a1's
    # token, is released when b1 starts at 9, between A's edges: a2 leaves at 10. b2 (4) starts at 12
    # (b1 left at 12), finishes at 16 and leaves at 18.
    net = make_net([-1, 0], [1, 1], [(0, 3, -1), (0, 1, -1), (0, 1, -1), (1, 2, 0), (1, 1, 1), (1, 4, 2)],
                   period=[2, 3])
    t = simulator(model)(net)
    expect(t, start=[0, 4, 6, 6, 9, 12], finish=[3, 5, 7, 8, 10, 16], leave=[4, 6, 10, 9, 12, 18], total=18,
           busy=[5, 7], stalled=[5, 5], starved=[0, 2], idle=[8, 4],
           gap_start=[0, 4, 6, 0, 9, 12], issued=[4, 6, 10, 4, 6, 10])


@pytest.mark.parametrize("model", MODELS)
def test_gate_a_latency_delays_exactly_that_much(model):
    # A -> B, depth 1, one clock; B's latency L (A's, 5, is a source's: ignored). a0 (2) leaves at 2 and
    # b0 may start L ticks later; a0's token holds B's FIFO slot from 2 until b0 starts, so a1 (2..3)
    # leaves at max(3, 2 + L); b1 starts at max(a1's leave + L, b0's leave). B starved while the
    # token crosses.
    # L: start, leave, A's stalled and idle (its drained tail), B's starved (b0's L ticks and, for L = 3,
    # b1's wait from b0's leave at 6 until a1's token has crossed at 8)
    cases = {0: ([0, 2, 2, 3], [2, 3, 3, 4], 0, 1, 0),
             1: ([0, 2, 3, 4], [2, 3, 4, 5], 0, 2, 1),
             3: ([0, 2, 5, 8], [2, 5, 6, 9], 2, 4, 5)}
    for L, (start, leave, stalled_a, idle_a, starved_b) in cases.items():
        net = make_net([-1, 0], [1, 1], [(0, 2, -1), (0, 1, -1), (1, 1, 0), (1, 1, 1)], latency=[5, L])
        t = simulator(model)(net)
        assert t.start[2] == t.leave[0] + L
        expect(t, start=start, finish=[2, 3, start[2] + 1, start[3] + 1], leave=leave, total=leave[3],
               busy=[3, 2], stalled=[stalled_a, 0], starved=[0, starved_b], idle=[idle_a, 2],
               gap_start=[0, 2, 0, leave[2]], issued=[2, leave[1], 2, leave[1]])


@pytest.mark.parametrize("model", MODELS)
def test_gate_idle_until_the_work_is_issued_then_starved(model):
    # A -> B -> C, and D under A with no items; depth 1, one clock. The host supplies a0 (2 ticks) at 5
    # and a1 (1) at 20. Until a root leaves A its work is not in the network: A, B and C are idle
    # (A 0..5 and 7..20, B 0..7 and 10..21, C 0..7 and 11..21). Once it has left, C is starved while
    # the work is in B (7..10, 21..24). Drained tails are idle (A 21..25, B 24..25); D is idle throughout.
    net = make_net([-1, 0, 1, 0], [1, 1, 1, 1],
                   [(0, 2, -1), (0, 1, -1), (1, 3, 0), (1, 3, 1), (2, 1, 2), (2, 1, 3)], ready=[5, 20, 0, 0, 0, 0])
    t = simulator(model)(net)
    expect(t, start=[5, 20, 7, 21, 10, 24], finish=[7, 21, 10, 24, 11, 25], leave=[7, 21, 10, 24, 11, 25],
           total=25, busy=[3, 6, 2, 0], stalled=[0, 0, 0, 0], starved=[0, 0, 6, 0], idle=[22, 19, 17, 25],
           gap_start=[0, 7, 0, 10, 0, 11], issued=[7, 21, 7, 21, 7, 21])


@pytest.mark.parametrize("model", MODELS)
@settings(max_examples=200)
@given(net=networks())
def test_gates_are_tight(model, net):
    """Every start is the first clock edge of its unit at or after the tick its parent's token has
    crossed (leave + latency), its predecessor has left and its ready floor allows, and every leave the
    first edge at which the item has finished, its hold floor has passed and its token (if it has
    children) fits downstream: never a tick earlier (too loose) or later (too strict). leave == finish
    exactly when the FIFO has room then, the hold floor is no later and finish is an edge."""
    t = simulator(model)(net)
    note(describe(net))
    prev, last_child, blocker = links(net)
    ready_f, hold_f = net.ready_floor(), net.hold_floor()
    P, lat = net.periods(), net.latencies()
    for j in range(net.n_items):
        p, u = int(net.parent[j]), int(net.item_unit[j])
        ready = max(t.leave[p] + lat[u] if p >= 0 else 0, t.leave[prev[j]] if prev[j] >= 0 else 0, ready_f[j])
        assert t.start[j] == next_edge(ready, P[u]), f"item {j} starts at {t.start[j]}, may start at {ready}"
        room_at = t.start[last_child[blocker[j]]] if blocker[j] >= 0 else 0  # when its token fits
        may_leave = max(room_at, hold_f[j])
        assert t.leave[j] == next_edge(max(t.finish[j], may_leave), P[u]), f"item {j} leaves at {t.leave[j]}"
        assert (t.leave[j] == t.finish[j]) == (may_leave <= t.finish[j] and t.finish[j] % P[u] == 0)
        if last_child[j] == -1:  # a childless item is never blocked by a FIFO: it has no token
            assert blocker[j] == -1 and t.leave[j] == next_edge(max(t.finish[j], hold_f[j]), P[u])


# -------------------------------------------------------------------------------------- closed forms

def stream(services, n, depths) -> Network:
    """n identical items through a chain of units with the given services; each item has one child."""
    m = len(services)
    items = [(u, services[u], -1 if u == 0 else (u - 1) * n + k) for u in range(m) for k in range(n)]
    return make_net([-1] + list(range(m - 1)), depths, items)


@pytest.mark.parametrize("model", MODELS)
@settings(max_examples=60)
@given(services=st.lists(st.integers(1, 6), min_size=1, max_size=5), n=st.integers(1, 40), data=st.data())
def test_stream_runs_at_the_slowest_units_rate(model, services, n, data):
    depths = data.draw(st.lists(st.integers(1, 4), min_size=len(services), max_size=len(services)))
    t = simulator(model)(stream(services, n, depths))
    # closed form: the first item's latency is the sum of the services; every later one comes out of
    # the last unit exactly max(services) after the one before (the slowest unit never starves, since
    # every unit upstream of it is at least as fast, and never stalls, since every unit downstream is)
    s_max = max(services)
    assert t.total_cycles == sum(services) + (n - 1) * s_max
    out = t.leave[(len(services) - 1) * n:]
    assert out[0] == sum(services)
    assert (np.diff(out) == s_max).all()
    b = services.index(s_max)  # the first slowest unit: busy from its first start to its last finish
    assert t.stalled[b] == 0
    # before its first item: idle until a0 leaves the source unit, then starved while the first item is
    # in the units between; after its last item: drained, idle
    assert t.idle[b] == (services[0] if b > 0 else 0) + sum(services[b + 1:])
    assert t.starved[b] == sum(services[1:b])


def test_stream_closed_form_by_hand():
    # 2, 5, 3 cycles, 10 items: 10 cycles for the first, then one every 5: 10 + 9 * 5 = 55
    for depth in (1, 4):
        net = stream([2, 5, 3], 10, [depth] * 3)
        assert simulate_stepped(net).total_cycles == 55
        if importlib.util.find_spec("archsim.timing.fast") is not None:
            assert fast_simulate()(net).total_cycles == 55


@pytest.mark.parametrize("model", MODELS)
@settings(max_examples=60)
@given(parent_unit=forests(), data=st.data())
def test_lone_item_latency_is_the_sum_of_services_and_latencies(model, parent_unit, data):
    # one source item and one descendant per unit on a path from a source down to a sink, one clock
    U = len(parent_unit)
    path = [data.draw(st.sampled_from([u for u in range(U) if parent_unit[u] < 0]))]
    while down := [v for v in range(U) if parent_unit[v] == path[-1]]:
        path.append(data.draw(st.sampled_from(down)))
    services = [data.draw(st.integers(1, 1000)) for _ in path]
    depths = [data.draw(st.integers(1, 4)) for _ in range(U)]
    latency = [data.draw(st.integers(0, 3)) for _ in range(U)]
    crossing = [0] + [latency[u] for u in path[1:]]  # a source's latency is no crossing
    items = [(u, s, k - 1) for k, (u, s) in enumerate(zip(path, services))]
    t = simulator(model)(make_net(parent_unit, depths, items, latency=latency))
    leave = np.cumsum(np.add(services, crossing)).tolist()
    assert t.total_cycles == sum(services) + sum(crossing)
    assert t.leave.tolist() == leave
    assert (t.leave == t.finish).all()  # nothing waits for anything but the crossings
    assert t.stalled.tolist() == [0] * U
    # a unit on the path is idle until the source item leaves (at services[0]), then starved until its
    # item starts (its parent's leave and crossing)
    starts = [0] + [leave[k - 1] + crossing[k] for k in range(1, len(path))]
    assert [int(t.starved[u]) for u in path] == [0] + [s - services[0] for s in starts[1:]]


# ------------------------------------------------------------------------------------------ FIFO depths

@pytest.mark.parametrize("model", MODELS)
@settings(max_examples=300)
@given(net=networks(), data=st.data())
def test_deeper_fifos_change_timing_only_and_never_delay(model, net, data):
    simulate = simulator(model)
    deeper = [d + data.draw(st.integers(0, 3)) for d in net.fifo_depth.tolist()]
    net2 = with_(net, fifo_depth=deeper)
    note(describe(net) + f"\ndeeper depths: {deeper}")
    t1, t2 = simulate(net), simulate(net2)
    for t in (t1, t2):  # which item goes where is fixed: each unit starts its items in array order
        for u in range(net.n_units):
            starts = t.start[net.item_unit == u]
            assert (np.diff(starts) > 0).all()
    np.testing.assert_array_equal(t1.busy, t2.busy)
    # monotonicity (the model is max-plus, and a deeper FIFO only moves each leave's blocking token
    # earlier): no item starts, finishes or leaves later, so the total is never larger
    assert (t2.start <= t1.start).all() and (t2.leave <= t1.leave).all()
    assert t2.total_cycles <= t1.total_cycles


# ---------------------------------------------------------------------- cost grows with work, not cycles

def scaled(net: Network, k: int) -> Network:
    """Every constant of the model times k: the services, the floors, the periods and the latencies."""
    return with_(net, service=net.service * k, ready=None if net.ready is None else net.ready * k,
                 hold=None if net.hold is None else net.hold * k, period=None if net.period is None else net.period * k,
                 latency=None if net.latency is None else net.latency * k)


def assert_scaled(a: Timing, b: Timing, k: int) -> None:
    """b is a with every tick multiplied by k."""
    for f in ("start", "finish", "leave", "busy", "stalled", "starved", "idle", "gap_start", "issued"):
        np.testing.assert_array_equal(getattr(b, f), getattr(a, f) * k, err_msg=f)
    assert b.total_cycles == a.total_cycles * k


@settings(max_examples=200)
@given(networks())
def test_fast_scales_exactly_with_services(net):
    simulate = fast_simulate()
    note(describe(net))
    assert_scaled(simulate(net), simulate(scaled(net, 1000)), 1000)


@settings(max_examples=30)
@given(networks(max_items=30), st.integers(2, 3))
def test_stepped_scales_exactly_with_services(net, k):
    note(describe(net))
    assert_scaled(simulate_stepped(net), simulate_stepped(scaled(net, k)), k)


def test_fast_work_does_not_grow_with_the_cycles():
    """The fast model's work is counted, not timed (speed belongs to benchmarks): its kernel settles
    exactly two nodes (start, leave) per item, whether the services are 1..6 ticks or 1000 times that."""
    from archsim.timing.fast import _simulate_kernel, kernel_args

    simulate = fast_simulate()
    rng = np.random.default_rng(4)
    n, m = 500, 4
    items = [(u, int(rng.integers(1, 7)), -1 if u == 0 else (u - 1) * n + k) for u in range(m) for k in range(n)]
    net = make_net([-1, 0, 1, 2], [1, 2, 3, 4], items, period=[1, 2, 3, 4], latency=[0, 1, 2, 3])
    big = scaled(net, 1000)
    assert_scaled(simulate(net), simulate(big), 1000)
    for x in (net, big):
        *_, settled = _simulate_kernel(*kernel_args(x))
        assert settled == 2 * x.n_items


# ------------------------------------------------------------------------------------------ validate()

def valid_fork() -> tuple[list, list, list]:
    """A -> B, A -> C, B -> D: a valid network to break one rule at a time."""
    parent_unit, depth = [-1, 0, 0, 1], [1, 2, 2, 2]
    items = [(0, 1, -1), (0, 1, -1),  # a0, a1
             (1, 2, 0), (1, 2, 0),  # b0, b1: children of a0
             (2, 3, 1),  # c0: child of a1
             (3, 1, 2), (3, 1, 3)]  # d0, d1: children of b0, b1
    return parent_unit, depth, items


def test_valid_fork_is_valid():
    make_net(*valid_fork()).validate()


def test_childless_items_are_valid():
    # b1 (of B, which has the downstream unit D) without its child d1: consumed by B; and a0 too
    parent_unit, depth, items = valid_fork()
    make_net(parent_unit, depth, items[:6]).validate()
    make_net(parent_unit, depth, [A0, A1, (2, 3, 1)]).validate()


def test_clocks_are_valid():
    make_net(*valid_fork(), period=[1, 2, 3, 4], latency=[7, 0, 3, 1]).validate()  # a source's latency is unused
    dataclasses.replace(make_net(*valid_fork()), period=np.ones(4, np.int32)).validate()


def test_floors_are_valid():
    n = len(valid_fork()[2])
    make_net(*valid_fork(), ready=[0, 3, 0, 9, 0, 0, 1], hold=[5] * n).validate()
    make_net(*valid_fork(), ready=[0] * n, hold=None).validate()
    dataclasses.replace(make_net(*valid_fork()), ready=np.zeros(n, np.int32)).validate()  # any integer dtype


def broken(parent_unit=None, depth=None, items=None, **item_changes):
    """valid_fork() with some of its lists replaced, or single items changed (item_<index>=new item)."""
    pu0, d0, it0 = valid_fork()
    items = list(items if items is not None else it0)
    for key, item in item_changes.items():
        items[int(key.removeprefix("item_"))] = item
    return make_net(parent_unit if parent_unit is not None else pu0, depth if depth is not None else d0, items)


A0, A1 = (0, 1, -1), (0, 1, -1)
BROKEN = {
    # c0 a child of a0, whose other children are in B
    "two-units": (broken(item_4=(2, 3, 0)), "item 0: its children lie in more than one unit"),
    # a0's children in B interrupted by one of a1's (a1's child in C moved to B)
    "non-contiguous": (broken(items=[A0, A1, (1, 2, 0), (1, 2, 1), (1, 2, 0), (3, 1, 2), (3, 1, 3), (3, 1, 4)]),
                       "item 0: its children in unit B are not contiguous"),
    # a1's child in B before a0's
    "parents-order": (broken(items=[A0, A1, (1, 2, 1), (1, 2, 0), (3, 1, 2), (3, 1, 3)]),
                      "unit B: children come out of their parents' order"),
    # d0's parent is a0, an item of A, not of D's parent unit B
    "wrong-unit": (broken(item_5=(3, 1, 0)), "item 5: its parent must be an earlier item of unit B"),
    # b0's parent d0 is in the wrong unit and later in the arrays
    "later-parent": (broken(item_2=(1, 2, 5)), "item 2: its parent must be an earlier item of unit A"),
    # a source item with a parent
    "source-parent": (broken(item_1=(0, 1, 0)), "item 1 of source unit A must have no parent"),
    "service-0": (broken(item_4=(2, 0, 1)), "item 4: service time must be >= 1 cycle"),
    "depth-0": (broken(depth=[1, 2, 2, 0]), "unit D: FIFO depth must be >= 1, got 0"),
    # A's parent is D: A -> B -> D -> A, no source left
    "unit-cycle": (broken(parent_unit=[3, 0, 0, 1], items=[]), "the units' parents form a cycle"),
    "self-parent": (broken(parent_unit=[-1, 0, 2, 1]), "unit C: bad parent unit 2"),
    "missing-unit": (broken(parent_unit=[-1, 0, 0, 7]), "unit D: bad parent unit 7"),
    "ready-shape": (with_(make_net(*valid_fork()), ready=[0, 0, 0]), "ready needs one entry per item"),
    "ready-negative": (make_net(*valid_fork(), ready=[0, 0, 0, 0, -2, 0, 0]),
                       "item 4: ready floor must be >= 0 ticks, got -2"),
    "hold-float": (dataclasses.replace(make_net(*valid_fork()), hold=np.zeros(7)), "hold must be integers"),
    "hold-negative": (make_net(*valid_fork(), hold=[0, -1, 0, 0, 0, 0, 0]),
                      "item 1: hold floor must be >= 0 ticks, got -1"),
    "period-shape": (with_(make_net(*valid_fork()), period=[1, 1]), "period needs one entry per unit"),
    "period-0": (make_net(*valid_fork(), period=[1, 0, 2, 2]), "unit B: period must be >= 1 tick, got 0"),
    "period-float": (dataclasses.replace(make_net(*valid_fork()), period=np.ones(4)), "period must be integers"),
    "latency-negative": (make_net(*valid_fork(), latency=[0, 0, -1, 0]), "unit C: latency must be >= 0 ticks, got -1"),
    "latency-shape": (with_(make_net(*valid_fork()), latency=[[0, 0, 0, 0]]), "latency needs one entry per unit"),
}


@pytest.mark.parametrize("case", list(BROKEN))
def test_validate_rejects(case):
    net, message = BROKEN[case]
    with pytest.raises(ValueError, match=re.escape(message)):
        net.validate()


def test_stepped_validates_its_input():
    with pytest.raises(ValueError, match="FIFO depth"):
        simulate_stepped(BROKEN["depth-0"][0])


# ---------------------------------------------------------------------------------------------- chunks

def chunked_timing():
    """archsim.timing.chunks.ChunkedTiming (it needs fast.py: skip while that does not exist yet)."""
    fast_simulate()
    return importlib.import_module("archsim.timing.chunks").ChunkedTiming


def run_chunks(net: Network, bounds):
    """net solved chunk by chunk; returns the ChunkedTiming and the chunks' Timings."""
    ct = chunked_timing()(net.unit_names, net.parent_unit, net.fifo_depth, net.period, net.latency)
    parts = []
    for a, b in bounds:
        c = chunk_of(net, a, b)
        parts.append(ct.run(c.item_unit, c.service, c.parent, c.ready))
    return ct, parts


def joined(ct, parts) -> Timing:
    """The chunks' Timings as one: their items' ticks in order, and the ChunkedTiming's accounting."""
    cat = lambda f: np.concatenate([getattr(t, f) for t in parts])  # noqa: E731
    return Timing(start=cat("start"), finish=cat("finish"), leave=cat("leave"), total_cycles=ct.drain_cycle,
                  busy=ct.busy, stalled=ct.stalled, starved=ct.starved, idle=ct.idle, gap_start=cat("gap_start"),
                  issued=cat("issued"))


@settings(max_examples=300)
@given(chunked_networks())
def test_chunks_give_the_whole_networks_timing(case):
    """Cut between source items' subtrees, solved chunk by chunk with only the carried state, a network
    has exactly the timing of the whole: every item's cycles, and the units' cumulative accounting."""
    net, bounds = case
    note(describe(net) + f"\nchunks: {bounds}")
    net.validate()  # the concatenation of valid chunks in this order is a valid network
    whole, stepped = fast_simulate()(net), simulate_stepped(net)
    ct, parts = run_chunks(net, bounds)
    idle_of = idle_parts(net, whole)[2]
    U = net.n_units
    for (a, b), t in zip(bounds, parts):
        # each chunk's Timing: its items' busy and stalled and their gaps' idle ticks, over [0, the
        # largest leave so far)
        assert t.total_cycles == int(whole.leave[:b].max(initial=0))
        c = chunk_of(net, a, b)
        np.testing.assert_array_equal(t.busy, np.bincount(c.item_unit, c.service, U).astype(np.int64))
        stalled = np.bincount(c.item_unit, whole.leave[a:b] - whole.finish[a:b], U).astype(np.int64)
        np.testing.assert_array_equal(t.stalled, stalled)
        np.testing.assert_array_equal(t.idle, np.bincount(c.item_unit, idle_of[a:b], U).astype(np.int64))
        np.testing.assert_array_equal(t.busy + t.stalled + t.starved + t.idle, np.full(U, t.total_cycles))
        assert (t.starved >= 0).all()
    assert ct.drain_cycle == whole.total_cycles
    last = np.zeros(U, np.int64)  # each unit's last leave, where its tail begins
    for j in range(net.n_items):
        last[net.item_unit[j]] = whole.leave[j]
    np.testing.assert_array_equal(ct.last_leave, last)
    chunked = joined(ct, parts)
    assert_same(chunked, whole, net, what=("chunked", "whole fast"))
    assert_same(chunked, stepped, net, what=("chunked", "whole stepped"))


def carried_chain(depth: int, second_chunk):
    """A (1 cycle) -> B, chunk 1: a0 -> b0 (10 cycles), a1 -> b1 (1 cycle); then second_chunk."""
    ct = chunked_timing()(("A", "B"), [-1, 0], [1, depth])
    t1 = ct.run([0, 0, 1, 1], [1, 1, 10, 1], [-1, -1, 0, 1])
    # b0 starts at 1 (popping a0's token) and runs to 11; a1 leaves at 2 into the empty FIFO, and its
    # token is released late, when b1 starts at 11
    # (per chunk, starved is what the chunk's items leave unaccounted: A's 10 drained ticks are another
    # chunk's business; B is idle until a0 leaves)
    expect(t1, start=[0, 1, 1, 11], finish=[1, 2, 11, 12], leave=[1, 2, 11, 12], total=12, busy=[2, 11],
           stalled=[0, 0], starved=[10, 0], idle=[0, 1])
    units, service, parent = second_chunk
    return ct, ct.run(units, service, parent)


def test_chunks_carry_a_fifo_hold():
    # depth 1: a1's token from chunk 1 fills B's FIFO until 11, so chunk 2's a2 (finished at 3) is held
    # until 11; b2 starts when b1 leaves (12), B's carried last leave, where b2's gap starts
    ct, t2 = carried_chain(1, ([0, 1], [1, 1], [-1, 0]))
    expect(t2, start=[2, 12], finish=[3, 13], leave=[11, 13], total=13, busy=[1, 1], stalled=[8, 0],
           starved=[4, 12], idle=[0, 0], gap_start=[2, 12], issued=[11, 11])
    assert ct.drain_cycle == 13 and ct.last_leave.tolist() == [11, 13]
    # over the run: A drained 11..13, B idle until a0 left (0..1); neither starved
    assert ct.busy.tolist() == [3, 12] and ct.stalled.tolist() == [8, 0]
    assert ct.starved.tolist() == [0, 0] and ct.idle.tolist() == [2, 1]
    # the same network in one piece
    whole = fast_simulate()(make_net([-1, 0], [1, 1], [(0, 1, -1), (0, 1, -1), (1, 10, 0), (1, 1, 1),
                                                       (0, 1, -1), (1, 1, 4)]))
    assert whole.leave.tolist() == [1, 2, 11, 12, 11, 13]


def test_chunks_carry_only_the_last_depth_tokens():
    # depth 2: a2's blocker is a0's token (two places earlier), released at 1: a2 leaves at its finish
    ct, t2 = carried_chain(2, ([0, 1], [1, 1], [-1, 0]))
    expect(t2, start=[2, 12], finish=[3, 13], leave=[3, 13], total=13, busy=[1, 1], stalled=[0, 0],
           starved=[12, 12], idle=[0, 0])
    assert ct.starved.tolist() == [0, 0] and ct.idle.tolist() == [10, 1]


def test_chunks_ready_and_drain():
    # chunk 2, a single childless item of A, leaves at 3 without a token (the full FIFO does not hold
    # it): the drain stays at chunk 1's 12. Chunk 3, released by the host at 20, runs 20..22: A is idle
    # from its last leave (3) until then; an empty chunk changes nothing.
    ct, t2 = carried_chain(1, ([0], [1], [-1]))
    expect(t2, start=[2], finish=[3], leave=[3], total=12, busy=[1, 0], stalled=[0, 0], starved=[11, 12],
           idle=[0, 0])
    assert ct.last_leave.tolist() == [3, 12] and ct.idle.tolist() == [9, 1]  # A's tail 3..12, B's wait 0..1
    t3 = ct.run([0], [2], [-1], ready=[20])
    expect(t3, start=[20], finish=[22], leave=[22], total=22, busy=[2, 0], stalled=[0, 0], starved=[3, 22],
           idle=[17, 0], gap_start=[3], issued=[22])
    t4 = ct.run([], [], [])
    assert t4.total_cycles == ct.drain_cycle == 22 and t4.start.shape == t4.gap_start.shape == (0,)
    assert t4.idle.tolist() == [0, 0]
    assert ct.busy.tolist() == [5, 11] and ct.stalled.tolist() == [0, 0]
    assert ct.starved.tolist() == [0, 0] and ct.idle.tolist() == [17, 11] and ct.last_leave.tolist() == [22, 12]


def test_chunks_carry_the_clocks():
    # A (period 2) -> B (period 3, latency 1), depth 1. Chunk 1: a0 (3) leaves at A's edge 4, b0 (2)
    # may start at 5 and does at B's edge 6, leaving at 9. Chunk 2: a1 (1), supplied at 5, starts at A's
    # edge 6 (its gap, idle, from the carried 4), finishes at 7 (a0's token was released at 6) and
    # leaves at 8; b1 may start at 9 (crossing) and B's carried leave, 9, an edge: 9..10, leaves at 12.
    ct = chunked_timing()(("A", "B"), [-1, 0], [1, 1], period=[2, 3], latency=[0, 1])
    t1 = ct.run([0, 1], [3, 2], [-1, 0])
    expect(t1, start=[0, 6], finish=[3, 8], leave=[4, 9], total=9, busy=[3, 2], stalled=[1, 1], starved=[5, 2],
           idle=[0, 4], gap_start=[0, 0], issued=[4, 4])
    assert ct.last_leave.tolist() == [4, 9]
    t2 = ct.run([0, 1], [1, 1], [-1, 0], ready=[5, 0])
    expect(t2, start=[6, 9], finish=[7, 10], leave=[8, 12], total=12, busy=[1, 1], stalled=[1, 2], starved=[8, 9],
           idle=[2, 0], gap_start=[4, 9], issued=[8, 8])
    assert ct.last_leave.tolist() == [8, 12]
    # over the run: A idle 4..6 and drained 8..12; B idle 0..4, starved 4..6 (the crossing and its edge)
    assert ct.busy.tolist() == [4, 3] and ct.stalled.tolist() == [2, 3]
    assert ct.idle.tolist() == [6, 4] and ct.starved.tolist() == [0, 2]
    whole = make_net([-1, 0], [1, 1], [(0, 3, -1), (1, 2, 0), (0, 1, -1), (1, 1, 2)], ready=[0, 0, 5, 0],
                     period=[2, 3], latency=[0, 1])
    assert fast_simulate()(whole).leave.tolist() == [4, 9, 8, 12]
    assert simulate_stepped(whole).same_as(joined(ct, [t1, t2]))


# ---------------------------------------------------------------------------- preorder and the sweep

def preorder_of(net: Network) -> np.ndarray:
    """Item indices in preorder (each item followed by its subtree, children and roots in array order),
    by a plain depth-first walk."""
    children: dict[int, list[int]] = {}
    for j, p in enumerate(net.parent.tolist()):
        children.setdefault(p, []).append(j)
    order: list[int] = []
    stack = list(reversed(children.get(-1, [])))
    while stack:
        j = stack.pop()
        order.append(j)
        stack.extend(reversed(children.get(j, [])))
    return np.array(order, np.int64)


def permuted(net: Network, order: np.ndarray) -> Network:
    """net with its items in the given order (order[k] = the old index of new item k)."""
    new_of = np.empty(net.n_items, np.int64)
    new_of[order] = np.arange(net.n_items)
    parent = net.parent[order]
    return with_(net, item_unit=net.item_unit[order], service=net.service[order],
                 parent=np.where(parent < 0, -1, new_of[np.maximum(parent, 0)]),
                 ready=None if net.ready is None else net.ready[order],
                 hold=None if net.hold is None else net.hold[order])


def sweep_solves(net: Network):
    """fast.sweep run as plain Python on net: (whether it took the order for preorder, S, L); aligned
    (fewer roundings) when every service is whole periods of its unit."""
    fast = importlib.import_module("archsim.timing.fast")
    U, N = net.n_units, net.n_items
    S, L = np.empty(N, np.int64), np.empty(N, np.int64)
    aligned = bool(np.all(np.asarray(net.service) % net.periods()[np.asarray(net.item_unit)] == 0))
    flags = fast.edge_flags(np.asarray(net.parent_unit), net.periods(), net.latencies())
    none = np.empty(0, np.int64)
    ok = fast.sweep(net.item_unit, net.service, net.parent, net.fifo_depth, net.periods(), net.latencies(), flags,
                    net.ready_floor(), net.hold_floor(), S, L, np.zeros(U, np.int64),
                    np.zeros((U, int(net.fifo_depth.max())), np.int64), np.zeros(U, np.int64),
                    np.empty((3, U + 1), np.int64), aligned, 0, np.zeros((3, U), np.int64), none, none,
                    np.empty((0, 6), np.int64), np.full(1, N, np.int64), np.zeros((1, U), np.int64),
                    np.zeros(1, np.int64)) >= 0
    return ok, S, L


@settings(max_examples=300)
@given(networks())
def test_a_network_in_preorder_is_solved_by_one_sweep(net):
    """Rewritten in preorder a valid network stays valid, the sweep accepts its order, and its start
    and leave cycles are the stepped model's (item by item, in the new order)."""
    fast_simulate()
    net2 = permuted(net, preorder_of(net))
    note(describe(net2))
    net2.validate()
    ok, S, L = sweep_solves(net2)
    assert ok
    stepped = simulate_stepped(net2)
    assert S.tolist() == stepped.start.tolist() and L.tolist() == stepped.leave.tolist()
    assert fast_simulate()(net2).same_as(stepped)


def test_the_sweep_refuses_an_order_that_is_not_preorder():
    # A -> B with depth 1, level order a0 a1 b0 b1: a1's leave waits for b0's start, which comes later
    net = make_net([-1, 0], [1, 1], [(0, 1, -1), (0, 1, -1), (1, 5, 0), (1, 1, 1)])
    assert not sweep_solves(net)[0]
    t = fast_simulate()(net)  # solved by Kahn's algorithm instead
    assert t.same_as(simulate_stepped(net)) and t.leave.tolist() == [1, 2, 6, 7]
    assert sweep_solves(permuted(net, preorder_of(net)))[0]


@st.composite
def level_chunks(draw):
    """Levels as the pipeline builds them: each level's items with nondecreasing parents in the level
    above (some items childless), as (level sizes, parent per level with level-local indices)."""
    sizes, parents = [draw(st.integers(1, 6))], [None]
    for _ in range(draw(st.integers(0, 4))):
        above = sizes[-1]
        counts = [draw(st.integers(0, 3)) for _ in range(above)]
        sizes.append(sum(counts))
        parents.append(np.repeat(np.arange(above), counts))
        if sizes[-1] == 0:
            break
    return sizes, parents


@given(level_chunks(), st.booleans())
def test_preorder_merges_the_levels_into_a_depth_first_order(case, plain):
    chunks = importlib.import_module("archsim.timing.chunks")
    sizes, parents = case
    start = np.concatenate([[0], np.cumsum(sizes)]).astype(np.int64)
    N = int(start[-1])
    parent = np.full(N, -1, np.int64)
    for k in range(1, len(sizes)):
        parent[start[k]:start[k + 1]] = parents[k] + start[k - 1]
    unit = np.repeat(np.arange(len(sizes)), sizes).astype(np.int64)
    service = np.arange(N, dtype=np.int64) + 100  # names the items
    out = [np.empty(N, np.int64) for _ in range(3)]
    with jit.disabled() if plain else contextlib.nullcontext():
        assert chunks.preorder(start, unit, service, parent, *out)
    net = make_net([-1] + list(range(len(sizes) - 1)), [1] * len(sizes), zip(unit, service, parent))
    order = preorder_of(net)
    want = permuted(net, order)
    assert out[0].tolist() == want.item_unit.tolist() and out[1].tolist() == want.service.tolist()
    assert out[2].tolist() == want.parent.tolist()
    if len(sizes) > 1 and sizes[1] > 1 and len(set(parents[1].tolist())) > 1:  # out of order: refused
        bad = parent.copy()
        bad[start[1]:start[2]] = bad[start[1]:start[2]][::-1]
        assert not chunks.preorder(start, unit, service, bad, *out)


@settings(max_examples=300)
@given(chunked_networks())
def test_chunks_in_preorder_give_the_whole_networks_timing(case):
    """The same with every chunk rewritten in preorder, as the pipeline sends them: the chunks are
    solved by the sweep, carrying the state from chunk to chunk, and agree with the stepped model."""
    net, bounds = case
    order = np.concatenate([a + preorder_of(chunk_of(net, a, b)) for a, b in bounds]).astype(np.int64)
    net2 = permuted(net, order)
    note(describe(net2) + f"\nchunks: {bounds}")
    net2.validate()
    ct, parts = run_chunks(net2, bounds)
    for a, b in bounds:
        assert sweep_solves(chunk_of(net2, a, b))[0]
    assert_same(joined(ct, parts), simulate_stepped(net2), net2, what=("chunked in preorder", "whole stepped"))


@given(st.lists(st.integers(-50, 50), max_size=30).map(sorted), st.integers(-60, 60))
def test_the_ledgers_search_is_numpys_searchsorted_right(ends, a):
    """segments._first_after, the ledger kernel's binary search written out, is np.searchsorted(side="right")."""
    from archsim.timing.segments import _first_after

    arr = np.array(ends, np.int64)
    assert _first_after(arr, a) == int(np.searchsorted(arr, a, side="right"))
