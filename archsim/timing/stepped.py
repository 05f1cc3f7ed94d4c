"""The stepped reference: network.py's timing model simulated one tick at a time, for small networks.

This is deliberately the most literal reading of the model, written to be obviously correct rather
than fast (plain Python loops, cost proportional to ticks x units). fast.py must agree with it
exactly; tests/timing/test_timing.py holds the two to that.

State, per unit u:
- server[u]: the item in u's server, or -1 when the server is empty; the item's finish tick is
  start + service, recorded when it starts;
- nxt[u]: the position (in u's processing order) of the next item u will start;
- emptied[u]: the tick at which u's server last emptied (0 before its first item): where the gap
  before its next item begins;
- fifo[u]: u's input FIFO, a deque of parent item ids ("tokens"). A token is pushed when its item
  leaves the upstream server, and popped when u starts the token's LAST child. An item without
  children pushes no token. A source unit has no FIFO (its deque stays empty): the host supplies each
  of its items from the item's ready floor.

At every tick boundary t = 0, 1, 2, ... the events of that instant are applied until nothing changes
(transfers take no tick of their own, so one event can enable another at the same t). A unit acts
only on its clock edges: when t is a multiple of its period P(u).
  (a) leave: if t is an edge of u and u's server holds an item j with finish(j) <= t and hold(j) <= t,
      and j has no children or the FIFO of the unit of its children holds fewer than fifo_depth tokens,
      j leaves at t: leave(j) = t, the server empties, and j's token (if it has children) is pushed
      into that FIFO;
  (b) start: if t is an edge of u, u's server is empty and u's next item j is ready (ready(j) <= t,
      and j is a source item or its parent's token is in u's FIFO and has been there for u's latency:
      pushed at or before t - latency(u)), j starts at t: start(j) = t, finish(j) = t + service(j); if j
      is its parent's last child, the parent's token is popped.
Then the tick [t, t+1) is accounted for each unit: busy if its server holds an unfinished item, stalled
if it holds a finished item that has not left (output blocked, held by its hold floor, or waiting for
its clock edge); with an empty server, idle if it has no next item or the next item's source ancestor
(its root) has not left its unit by t (the host has not issued the work yet), starved otherwise.
The run ends at the boundary where the last item leaves (that boundary is total_cycles, and no tick
after it is accounted). The per-tick counts, and each item's gap start and issue tick, are checked
against network.timing_of() of the recorded ticks: this is a reference, so any disagreement is raised,
never papered over.
"""

from __future__ import annotations

from collections import deque

import numpy as np

from archsim.timing.network import Network, Timing, timing_of


def _structure(U: int, parent_unit: list, item_unit: list, parent: list):
    """The network's static structure: each unit's items in processing (array) order, which units are
    sinks, each item's last child and its children's unit (-1 for none), and each item's root (its
    source ancestor, itself for a source item)."""
    N = len(item_unit)
    order: list[list[int]] = [[] for _ in range(U)]
    for i in range(N):
        order[item_unit[i]].append(i)
    is_sink = [True] * U
    for u in range(U):
        if parent_unit[u] >= 0:
            is_sink[parent_unit[u]] = False
    # Children of an item are contiguous and in order, so its last child is the one with the largest index.
    last_child = [-1] * N
    child_unit = [-1] * N
    root = list(range(N))
    for i in range(N):
        p = parent[i]
        if p >= 0:
            last_child[p] = max(last_child[p], i)
            child_unit[p] = item_unit[i]
            root[i] = root[p]  # a parent comes before its children
    return order, is_sink, last_child, child_unit, root


def simulate_stepped(net: Network, max_cycles: int = 1_000_000) -> Timing:
    """Step the network tick by tick; every item's start/finish/leave and every unit's busy, stalled,
    starved and idle ticks. Raises RuntimeError if items are still in flight after max_cycles ticks
    (a deadlock, which for a valid network would be a bug in the model)."""
    net.validate()
    U, N = net.n_units, net.n_items
    parent_unit = [int(x) for x in net.parent_unit]
    depth = [int(x) for x in net.fifo_depth]
    period = [int(x) for x in net.periods()]
    latency = [int(x) for x in net.latencies()]
    item_unit = [int(x) for x in net.item_unit]
    service = [int(x) for x in net.service]
    parent = [int(x) for x in net.parent]
    ready = [int(x) for x in net.ready_floor()]
    hold = [int(x) for x in net.hold_floor()]

    order, is_sink, last_child, child_unit, root = _structure(U, parent_unit, item_unit, parent)

    server = [-1] * U
    nxt = [0] * U
    emptied = [0] * U
    fifo: list[deque[int]] = [deque() for _ in range(U)]
    start = [-1] * N
    finish = [-1] * N
    leave = [-1] * N
    gap_start = [-1] * N
    busy = [0] * U
    stalled = [0] * U
    starved = [0] * U
    idle = [0] * U
    n_left = 0

    t = 0
    while True:
        # All events at boundary t, repeated to a fixed point.
        changed = True
        while changed:
            changed = False
            for u in range(U):
                if t % period[u]:  # not a clock edge of u: u does nothing at t
                    continue
                # (a) the item in the server leaves if it has finished, its hold floor has passed and
                # its token (if it has children) fits downstream
                j = server[u]
                if j >= 0 and finish[j] <= t and hold[j] <= t:
                    v = child_unit[j]
                    assert v == -1 or not is_sink[u], "an item of a sink unit has children"
                    # an item without children is consumed here: no token, no FIFO slot
                    can_leave = v == -1 or len(fifo[v]) < depth[v]
                    if can_leave:
                        leave[j] = t
                        server[u] = -1
                        emptied[u] = t
                        n_left += 1
                        if v >= 0:
                            fifo[v].append(j)
                        changed = True
                # (b) an empty server starts the unit's next item if it is ready and its parent's token
                # has crossed into the FIFO (latency ticks after the parent left)
                if server[u] == -1 and nxt[u] < len(order[u]):
                    j = order[u][nxt[u]]
                    p = parent[j]
                    if ready[j] <= t and (p == -1 or (p in fifo[u] and leave[p] + latency[u] <= t)):
                        if p != -1:
                            # the model's ordering rules make the parent's token the oldest in the FIFO
                            assert fifo[u][0] == p, "a token is not at the head of the FIFO when its child starts"
                        start[j] = t
                        finish[j] = t + service[j]
                        gap_start[j] = emptied[u]
                        server[u] = j
                        nxt[u] += 1
                        if p != -1 and last_child[p] == j:
                            fifo[u].popleft()
                        changed = True
        if n_left == N:
            break
        if t >= max_cycles:
            raise RuntimeError(f"stepped timing: {N - n_left} of {N} items still in flight after {max_cycles} "
                               "ticks (deadlock?)")
        # Account the tick [t, t+1).
        for u in range(U):
            j = server[u]
            if j == -1:
                waiting = order[u][nxt[u]] if nxt[u] < len(order[u]) else -1
                if waiting == -1 or leave[root[waiting]] == -1:
                    idle[u] += 1
                else:
                    starved[u] += 1
            elif finish[j] > t:
                busy[u] += 1
            else:
                stalled[u] += 1
        t += 1

    counted = Timing(start=np.array(start, np.int64).reshape(N), finish=np.array(finish, np.int64).reshape(N),
                     leave=np.array(leave, np.int64).reshape(N), total_cycles=t, busy=np.array(busy, np.int64),
                     stalled=np.array(stalled, np.int64), starved=np.array(starved, np.int64),
                     idle=np.array(idle, np.int64), gap_start=np.array(gap_start, np.int64).reshape(N),
                     issued=np.array([leave[root[j]] for j in range(N)], np.int64).reshape(N))
    recorded = timing_of(net, counted.start, counted.leave)
    if not counted.same_as(recorded):
        raise AssertionError(f"stepped timing: the per-tick counts {counted} disagree with timing_of the recorded "
                             f"ticks {recorded}")
    return counted
