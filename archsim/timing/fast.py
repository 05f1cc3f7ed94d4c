"""The fast timing model: the recurrences of network.py solved exactly, in time proportional to items.

Every start(j) and leave(j) is the maximum of a few earlier quantities plus constants (network.py's
model), so the cycles are the longest paths of a directed acyclic graph with two nodes per item:
    S(j) <- ready(j), L(parent(j)), L(previous item of the unit)                       (start)
    L(j) <- hold(j), S(j) + service(j), S(last child of the token fifo_depth before j)  (leave)
The floors ready and hold are constants: they are the values S and L start from, before any edge.
Items without children are no tokens: they take no FIFO position, so no leave waits on them.
The graph is acyclic because every edge points from an earlier item (in its unit's order, or a parent,
or a token strictly earlier in the same FIFO) or from the item's own start. It is solved by Kahn's
algorithm in one numba kernel: each node is settled once, after all its predecessors, so the cost is
O(items), whatever the cycle counts are (they only appear as values). The stepped reference
(stepped.py) must agree exactly; tests/test_timing.py holds them to it.
"""

from __future__ import annotations

import numpy as np

from archsim.jit import helper, kernel
from archsim.timing.network import Network, Timing, unit_totals


@helper
def link(item_unit, parent, fifo_depth):
    """Per item, in one pass each (no sorting; the model's order rules make array order every unit's
    order): the previous item of its unit, its first and last child, the token fifo_depth places later
    in the FIFO its children are in (whose leave waits for this token's release), the item after it in
    its unit, and its position among the tokens of that FIFO (-1 for an item without children)."""
    N = item_unit.shape[0]
    U = fifo_depth.shape[0]
    prev_u = np.full(N, -1, np.int64)
    next_u = np.full(N, -1, np.int64)
    last_seen = np.full(U, -1, np.int64)
    for i in range(N):
        u = item_unit[i]
        if last_seen[u] >= 0:
            prev_u[i] = last_seen[u]
            next_u[last_seen[u]] = i
        last_seen[u] = i
    first_child = np.full(N, -1, np.int64)
    last_child = np.full(N, -1, np.int64)
    for i in range(N):  # children come in index order: the first seen is the first, the last seen the last
        p = parent[i]
        if p >= 0:
            if first_child[p] < 0:
                first_child[p] = i
            last_child[p] = i
    # tokens enter each FIFO in their unit's order, which is array order; a ring of the last
    # fifo_depth tokens per FIFO finds the token each new one is fifo_depth places after
    ring_start = np.zeros(U + 1, np.int64)
    for v in range(U):
        ring_start[v + 1] = ring_start[v] + fifo_depth[v]
    ring = np.full(ring_start[U], -1, np.int64)
    count = np.zeros(U, np.int64)
    later = np.full(N, -1, np.int64)
    position = np.full(N, -1, np.int64)
    for k in range(N):
        c = first_child[k]
        if c < 0:
            continue
        v = item_unit[c]
        d = fifo_depth[v]
        slot = ring_start[v] + count[v] % d
        if count[v] >= d:
            later[ring[slot]] = k
        ring[slot] = k
        position[k] = count[v]
        count[v] += 1
    return prev_u, next_u, first_child, last_child, later, position


@helper
def solve(service, parent, S, L, prev_u, next_u, first_child, last_child, later):
    """Longest paths by Kahn's algorithm over the S (start) and L (leave) nodes, in place: S and L come
    in holding the floors; returns the number of nodes settled (2 per item unless there is a cycle)."""
    N = service.shape[0]
    indeg_s = np.zeros(N, np.int64)
    indeg_l = np.ones(N, np.int64)  # every leave waits for its own start
    for j in range(N):
        # written with ifs: numpy booleans add as a logical or in plain Python
        indeg_s[j] = (1 if parent[j] >= 0 else 0) + (1 if prev_u[j] >= 0 else 0)
    for k in range(N):
        if later[k] >= 0:
            indeg_l[later[k]] += 1
    stack = np.empty(2 * N, np.int64)  # node ids: j for S(j), N + j for L(j)
    top = 0
    for j in range(N):
        if indeg_s[j] == 0:
            stack[top] = j
            top += 1
    settled = 0
    while top > 0:
        top -= 1
        node = stack[top]
        settled += 1
        if node < N:  # S(j) is final
            j = node
            f = S[j] + service[j]
            if f > L[j]:
                L[j] = f
            indeg_l[j] -= 1
            if indeg_l[j] == 0:
                stack[top] = N + j
                top += 1
            p = parent[j]
            if p >= 0 and last_child[p] == j and later[p] >= 0:  # starting p's last child releases p's token
                m = later[p]
                if S[j] > L[m]:
                    L[m] = S[j]
                indeg_l[m] -= 1
                if indeg_l[m] == 0:
                    stack[top] = N + m
                    top += 1
        else:  # L(j) is final
            j = node - N
            n = next_u[j]
            if n >= 0:
                if L[j] > S[n]:
                    S[n] = L[j]
                indeg_s[n] -= 1
                if indeg_s[n] == 0:
                    stack[top] = n
                    top += 1
            c = first_child[j]
            while c >= 0:
                if L[j] > S[c]:
                    S[c] = L[j]
                indeg_s[c] -= 1
                if indeg_s[c] == 0:
                    stack[top] = c
                    top += 1
                c = -1 if c == last_child[j] else next_u[c]
    return settled


@kernel
def _simulate_kernel(item_unit, service, parent, fifo_depth, ready, hold):
    """A whole network: its links, then its longest paths; returns (S, L, settled)."""
    prev_u, next_u, first_child, last_child, later, _ = link(item_unit, parent, fifo_depth)
    S = ready.copy()
    L = hold.copy()
    settled = solve(service, parent, S, L, prev_u, next_u, first_child, last_child, later)
    return S, L, settled


def kernel_args(net: Network):
    """_simulate_kernel's arguments for net."""
    return (np.asarray(net.item_unit, np.int64), np.asarray(net.service, np.int64), np.asarray(net.parent, np.int64),
            np.asarray(net.fifo_depth, np.int64), net.ready_floor(), net.hold_floor())


def simulate(net: Network) -> Timing:
    """Every item's start, finish and leave cycle, and every unit's busy, stalled and starved cycles.

    The network must be valid (Network.validate, which the builder of a network calls once; it is not
    repeated here because it walks the items in Python)."""
    N = net.n_items
    args = kernel_args(net)
    service = args[1]
    S, L, settled = _simulate_kernel(*args)
    if settled != 2 * N:  # pragma: no cover - the graph is acyclic for every valid network
        raise RuntimeError("timing network has a dependency cycle (is it valid? see Network.validate)")
    finish = S + service
    total, busy, stalled, starved = unit_totals(net, finish, L)
    return Timing(start=S, finish=finish, leave=L, total_cycles=total, busy=busy, stalled=stalled, starved=starved)
