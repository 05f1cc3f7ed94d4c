"""The stepped reference: network.py's timing model simulated one cycle at a time, for small networks.

This is deliberately the most literal reading of the model, written to be obviously correct rather
than fast (plain Python loops, cost proportional to cycles x units). fast.py must agree with it
exactly; tests/timing/test_timing.py holds the two to that.

State, per unit u:
- server[u]: the item in u's server, or -1 when the server is empty; the item's finish cycle is
  start + service, recorded when it starts;
- nxt[u]: the position (in u's processing order) of the next item u will start;
- fifo[u]: u's input FIFO, a deque of parent item ids ("tokens"). A token is pushed when its item
  leaves the upstream server, and popped when u starts the token's LAST child. An item without
  children pushes no token. A source unit has no FIFO (its deque stays empty): the host supplies each
  of its items from the item's ready floor.

At every cycle boundary t = 0, 1, 2, ... the events of that instant are applied until nothing
changes (transfers take no cycle of their own, so one event can enable another at the same t):
  (a) leave: if u's server holds an item j with finish(j) <= t and hold(j) <= t, and j has no
      children or the FIFO of the unit of its children holds fewer than fifo_depth tokens, j leaves
      at t: leave(j) = t, the server empties, and j's token (if it has children) is pushed into that
      FIFO;
  (b) start: if u's server is empty and u's next item j is ready (ready(j) <= t, and j is a source
      item or its parent's token is in u's FIFO, i.e. the parent has left), j starts at t:
      start(j) = t, finish(j) = t + service(j); if j is its parent's last child, the parent's token
      is popped.
Then the cycle [t, t+1) is accounted for each unit: busy if its server holds an unfinished item,
stalled if it holds a finished item that could not leave (output blocked, or held by its hold floor),
starved if it is empty (also while its next item waits for its ready floor).
The run ends at the boundary where the last item leaves (that boundary is total_cycles, and no cycle
after it is accounted). The per-cycle counts are checked against network.unit_totals() of the
recorded cycles: this is a reference, so any disagreement is raised, never papered over.
"""

from __future__ import annotations

from collections import deque

import numpy as np

from archsim.timing.network import Network, Timing, unit_totals


def _structure(U: int, parent_unit: list, item_unit: list, parent: list):
    """The network's static structure: each unit's items in processing (array) order, which units are
    sinks, and each item's last child and its children's unit (-1 for none)."""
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
    for i in range(N):
        p = parent[i]
        if p >= 0:
            last_child[p] = max(last_child[p], i)
            child_unit[p] = item_unit[i]
    return order, is_sink, last_child, child_unit


def simulate_stepped(net: Network, max_cycles: int = 1_000_000) -> Timing:
    """Step the network cycle by cycle; every item's start/finish/leave and every unit's busy,
    stalled and starved cycles. Raises RuntimeError if items are still in flight after max_cycles
    (a deadlock, which for a valid network would be a bug in the model)."""
    net.validate()
    U, N = net.n_units, net.n_items
    parent_unit = [int(x) for x in net.parent_unit]
    depth = [int(x) for x in net.fifo_depth]
    item_unit = [int(x) for x in net.item_unit]
    service = [int(x) for x in net.service]
    parent = [int(x) for x in net.parent]
    ready = [int(x) for x in net.ready_floor()]
    hold = [int(x) for x in net.hold_floor()]

    order, is_sink, last_child, child_unit = _structure(U, parent_unit, item_unit, parent)

    server = [-1] * U
    nxt = [0] * U
    fifo: list[deque[int]] = [deque() for _ in range(U)]
    start = [-1] * N
    finish = [-1] * N
    leave = [-1] * N
    busy = [0] * U
    stalled = [0] * U
    starved = [0] * U
    n_left = 0

    t = 0
    while True:
        # All events at boundary t, repeated to a fixed point.
        changed = True
        while changed:
            changed = False
            for u in range(U):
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
                        n_left += 1
                        if v >= 0:
                            fifo[v].append(j)
                        changed = True
                # (b) an empty server starts the unit's next item if it is ready
                if server[u] == -1 and nxt[u] < len(order[u]):
                    j = order[u][nxt[u]]
                    p = parent[j]
                    if ready[j] <= t and (p == -1 or p in fifo[u]):
                        if p != -1:
                            # the model's ordering rules make the parent's token the oldest in the FIFO
                            assert fifo[u][0] == p, "a token is not at the head of the FIFO when its child starts"
                        start[j] = t
                        finish[j] = t + service[j]
                        server[u] = j
                        nxt[u] += 1
                        if p != -1 and last_child[p] == j:
                            fifo[u].popleft()
                        changed = True
        if n_left == N:
            break
        if t >= max_cycles:
            raise RuntimeError(f"stepped timing: {N - n_left} of {N} items still in flight after {max_cycles} "
                               "cycles (deadlock?)")
        # Account the cycle [t, t+1).
        for u in range(U):
            j = server[u]
            if j == -1:
                starved[u] += 1
            elif finish[j] > t:
                busy[u] += 1
            else:
                stalled[u] += 1
        t += 1

    start_a = np.array(start, np.int64).reshape(N)
    finish_a = np.array(finish, np.int64).reshape(N)
    leave_a = np.array(leave, np.int64).reshape(N)
    total, busy_t, stalled_t, starved_t = unit_totals(net, finish_a, leave_a)
    counted = (t, np.array(busy, np.int64), np.array(stalled, np.int64), np.array(starved, np.int64))
    if not (counted[0] == total and np.array_equal(counted[1], busy_t) and np.array_equal(counted[2], stalled_t)
            and np.array_equal(counted[3], starved_t)):
        raise AssertionError(f"stepped timing: per-cycle counts (total, busy, stalled, starved) = {counted} "
                             f"disagree with unit_totals of the recorded cycles {(total, busy_t, stalled_t, starved_t)}")
    return Timing(start=start_a, finish=finish_a, leave=leave_a, total_cycles=total,
                  busy=counted[1], stalled=counted[2], starved=counted[3])
