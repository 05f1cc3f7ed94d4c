"""The fast timing model: the recurrences of network.py solved exactly, in time proportional to items.

Every start(j) and leave(j) is the clock edge at or after the maximum of a few earlier quantities plus
constants (network.py's model), so the ticks are the longest paths of a directed acyclic graph with two
nodes per item, each node's value rounded up to its unit's clock edge once all its inputs are in:
    S(j) <- ready(j), L(parent(j)) + latency(u), L(previous item of u)                  (start)
    L(j) <- hold(j), S(j) + service(j), S(last child of the token fifo_depth before j)  (leave)
Rounding commutes with the maximum (edge(max(a, b)) = max(edge(a), edge(b)), edge being a monotone
ceiling), so rounding each node once, when it is settled, is exact.
The floors ready and hold are constants: they are the values S and L start from, before any edge.
Items without children are no tokens: they take no FIFO position, so no leave waits on them.
The graph is acyclic because every edge points from an earlier item (in its unit's order, or a parent,
or a token strictly earlier in the same FIFO) or from the item's own start. When the array order is
itself topological (a network in preorder, as the pipeline's chunks are: chunks.preorder) one pass in
array order solves it (sweep), links and all; otherwise Kahn's algorithm does (link, then solve):
each node is settled once, after all its predecessors. Either way the cost is O(items), whatever the
tick counts are (they only appear as values). The stepped reference (stepped.py) must agree exactly;
tests/timing/test_timing.py holds them to it.
"""

from __future__ import annotations

import numpy as np

from archsim.core.jit import helper, kernel
from archsim.timing.network import Network, Timing, edge, timing_of


# The link table: one int32 row per item, its fields side by side, so that settling a node touches one or
# two cache lines rather than one line in each of a dozen arrays (the solve follows links all over the chunk).
NEXT, FIRST, LAST, LATER, PARENT, IN_S, IN_L, POSITION = range(8)
LINK_FIELDS = 8
MAX_ITEMS = 1 << 30  # node ids (2 per item) are int32


@helper
def link(item_unit, parent, fifo_depth, T):
    """Fill the link table T (N, LINK_FIELDS) in one pass, with no sorting (the model's order rules make
    array order every unit's order): per item, the next item of its unit, its first and last child, the
    token fifo_depth places later in the FIFO its children are in (whose leave waits for this token's
    release), its parent, the in-degrees of its start and leave nodes, and its position among the tokens
    of that FIFO (-1 for an item without children). Tokens are numbered as their first children arrive,
    which is the tokens' order: a unit's items come in their parents' order."""
    N = item_unit.shape[0]
    U = fifo_depth.shape[0]
    last_seen = np.full(U, -1, np.int64)
    # a ring of the last fifo_depth tokens per FIFO finds the token each new one is fifo_depth places after
    ring_start = np.zeros(U + 1, np.int64)
    for v in range(U):
        ring_start[v + 1] = ring_start[v] + fifo_depth[v]
    ring = np.full(ring_start[U], -1, np.int64)
    count = np.zeros(U, np.int64)
    for i in range(N):
        T[i, NEXT] = -1
        T[i, FIRST] = -1
        T[i, LAST] = -1
        T[i, LATER] = -1
        T[i, POSITION] = -1
        T[i, IN_L] = 1  # every leave waits for its own start
        u = item_unit[i]
        p = parent[i]
        T[i, PARENT] = p
        in_s = 0
        if last_seen[u] >= 0:
            T[last_seen[u], NEXT] = i
            in_s += 1
        last_seen[u] = i
        if p >= 0:
            in_s += 1
            if T[p, FIRST] < 0:  # p's first child: p's token enters u's FIFO
                T[p, FIRST] = i
                slot = ring_start[u] + count[u] % fifo_depth[u]
                if count[u] >= fifo_depth[u]:
                    T[ring[slot], LATER] = p
                    T[p, IN_L] += 1
                ring[slot] = p
                T[p, POSITION] = count[u]
                count[u] += 1
            T[p, LAST] = i
        T[i, IN_S] = in_s


@helper
def solve(item_unit, service, period, latency, T, S, L, stack):
    """Longest paths by Kahn's algorithm over the S (start) and L (leave) nodes, in place: S and L come
    in holding the floors, T from link (its in-degrees are used up); stack is int32 workspace of 2N.
    period and latency are per unit (network.py): a node is rounded up to its unit's clock edge when it
    is settled, and a leave reaches its children's starts latency(their unit) later.
    Returns the number of nodes settled (2 per item unless there is a cycle)."""
    N = service.shape[0]
    top = 0
    for j in range(N):  # node ids: j for S(j), N + j for L(j)
        if T[j, IN_S] == 0:
            stack[top] = j
            top += 1
    settled = 0
    while top > 0:
        top -= 1
        node = stack[top]
        settled += 1
        if node < N:  # S(j) is final once on its unit's clock edge
            j = node
            S[j] = edge(S[j], period[item_unit[j]])
            f = S[j] + service[j]
            if f > L[j]:
                L[j] = f
            T[j, IN_L] -= 1
            if T[j, IN_L] == 0:
                stack[top] = N + j
                top += 1
            p = T[j, PARENT]
            if p >= 0 and T[p, LAST] == j and T[p, LATER] >= 0:  # starting p's last child releases p's token
                m = T[p, LATER]
                if S[j] > L[m]:
                    L[m] = S[j]
                T[m, IN_L] -= 1
                if T[m, IN_L] == 0:
                    stack[top] = N + m
                    top += 1
        else:  # L(j) is final once on its unit's clock edge
            j = node - N
            L[j] = edge(L[j], period[item_unit[j]])
            n = T[j, NEXT]
            if n >= 0:
                if L[j] > S[n]:
                    S[n] = L[j]
                T[n, IN_S] -= 1
                if T[n, IN_S] == 0:
                    stack[top] = n
                    top += 1
            c = T[j, FIRST]
            last = T[j, LAST]
            arrive = L[j] + latency[item_unit[c]] if c >= 0 else 0  # the token's crossing into the children's FIFO
            while c >= 0:
                if arrive > S[c]:
                    S[c] = arrive
                T[c, IN_S] -= 1
                if T[c, IN_S] == 0:
                    stack[top] = c
                    top += 1
                c = -1 if c == last else T[c, NEXT]
    return settled


@helper
def edge_flags(parent_unit, period, latency):
    """Per unit v with an upstream unit u, which of its ticks are known to lie on a clock edge
    (sweep's roundings skipped): bit 1 when u's leaves, latency(v) later, are on v's edges (P(v)
    divides P(u) and latency(v)), bit 2 when v's starts are on u's edges (P(u) divides P(v))."""
    U = parent_unit.shape[0]
    flags = np.zeros(U, np.int64)
    for v in range(U):
        u = parent_unit[v]
        if u >= 0:
            if period[u] % period[v] == 0 and latency[v] % period[v] == 0:
                flags[v] += 1
            if period[v] % period[u] == 0:
                flags[v] += 2
    return flags


@helper
def visit(u, floor, pl, slot, root, svc, hold, v, aligned, split, c, n_early, period, latency, flags, fifo_depth,
          last_leave, ring, count, k_next, acc, early, group_busy):
    """One item of unit u through sweep's rules, in preorder, the carried state and the accounts
    updated; returns (start, leave, its token's ring slot, gap start, issue tick, n_early).

    floor and hold: the item's floors (0 for none); slot: its parent's token's ring slot, -1 for a
    source item; pl and root: then its parent's leave and its path's root's leave (the issue tick);
    v: the unit of its children when it is a token, else -1; c: its group (group_busy's row). The
    start waits for the parent's leave latency(u) later and for the unit's previous leave; the
    leave for the start plus the service and, for a token, for the release of the token fifo_depth
    places earlier in its children's FIFO; a start releases the parent's token (its last child's
    start is the release). It reads no array of items, only the per-unit state, so that a caller
    that knows each item's place as it makes it (items.draw_chunk) needs none. The accounts are
    network.account's. For a caller whose arrays are borrowed (jit.borrow), with a copy of visit at
    each call site (jit.helper_copies): sweep writes the same rule out, for the reason its comment
    gives, and tests/timing/test_items.py holds the two to each other."""
    g = last_leave[u]
    s = floor
    on_edge = False  # s a floor: rounded unless the previous leave sets it
    if slot >= 0 and pl + latency[u] >= s:  # the parent's leave
        s = pl + latency[u]
        on_edge = (flags[u] & 1) != 0
    if g >= s:  # on u's edge already
        s = g
    elif not on_edge:
        s = edge(s, period[u])
    leave = s + svc
    rounded = aligned  # s is on u's edge, and so is s + service when the service is whole periods
    if hold > leave:
        leave = hold
        rounded = False
    k = 0  # the ring slot of the item's token, if it is one
    if v >= 0:  # a token: it enters the FIFO of its children's unit
        k = k_next[v]
        if ring[v, k] > leave:  # the token fifo_depth places earlier must have been released
            leave = ring[v, k]
            rounded = rounded and (flags[v] & 2) != 0  # a start of v's (or 0)
        ring[v, k] = 0
        count[v] += 1
        k_next[v] = k + 1 if k + 1 < fifo_depth[v] else 0
    if not rounded:
        leave = edge(leave, period[u])
    last_leave[u] = leave
    iss = leave  # a source item is its own issue
    if slot >= 0:
        iss = root
        if s > ring[u, slot]:  # the parent's token is released when its last child starts
            ring[u, slot] = s
    idle_end = max(g, min(iss, s))
    acc[0, u] += svc
    acc[1, u] += leave - s - svc
    acc[2, u] += idle_end - g
    if g < split:
        early[n_early, 0] = u
        early[n_early, 1] = g
        early[n_early, 2] = idle_end
        early[n_early, 3] = s
        early[n_early, 4] = s + svc
        early[n_early, 5] = leave
        n_early += 1
    group_busy[c, u] += svc
    return s, leave, k, g, iss, n_early


@helper
def sweep(item_unit, service, parent, fifo_depth, period, latency, flags, ready, hold, S, L, last_leave, ring, count,
          path, aligned, split, acc, gap_start, issued, early, group_end, group_busy, group_drain):
    """The longest paths and the accounts in one pass, for a network in preorder (every item followed
    by its subtree, children in order: chunks.preorder); returns the number of early items (below),
    or -1, with the outputs unfinished, at the first item that shows the order is not preorder.

    In preorder every edge points forward: a start waits for the leaves of its parent and of its
    unit's previous item, both earlier; a token's leave waits for the start of the last child of the
    token fifo_depth places earlier in its FIFO, and that token and its subtree come before this one.
    An item is a token exactly when the next item is its child (its first child follows it). A
    token's release is the largest start among its children (starts grow along a unit's order, so
    it is the last child's), gathered as they come into ring[v, its position mod depth], where the
    token fifo_depth places later reads it. Each start and leave is rounded up to its unit's clock edge
    (period) as soon as its inputs are in, a parent's leave reaching its child latency(child's unit)
    later. The order is checked as it goes: each item's parent must be on the current path of ancestors,
    whose root's leave is the item's issue tick.

    The rounding is a division, the costliest step, and is skipped where it is known to change
    nothing: a start that the unit's previous leave sets (a leave is on the unit's edge), or its
    parent's leave when the clocks line up (flags: edge_flags), and, when `aligned` (every service a
    whole number of its unit's periods, as the pipeline's are), a leave that the item's own start and
    service set, or a release when the clocks line up.

    ready and hold: the items' floors, or empty for none (all 0); S and L (N,) get the starts and leaves
    unless they are empty.
    last_leave (U,): each unit's last leave so far (0 for none), updated; ring (U, >= max depth): per
    FIFO the releases of its last fifo_depth tokens, the token at position k in slot k mod depth
    (0 for none), updated; count (U,): tokens so far per FIFO, updated (positions continue from it).
    path (3, U + 1) is int64 workspace: the current item's ancestors, root first, their leaves and their
    tokens' ring slots. The accounts are network.account's, with
    gap_start and issued filled unless empty (the issue tick is the leave of the root of the path)."""
    N = item_unit.shape[0]
    U = fifo_depth.shape[0]
    k_next = np.empty(U, np.int64)  # each FIFO's next ring slot, count mod depth
    for v in range(U):
        k_next[v] = count[v] % fifo_depth[v]
    n_early = 0
    drain = 0
    top = 0  # path[:top]: the current item's ancestors, root first
    for c in range(group_end.shape[0]):  # the items of group c, then its drain
        for j in range(group_end[c - 1] if c > 0 else 0, group_end[c]):
            p = parent[j]
            while top > 0 and path[0, top - 1] != p:
                top -= 1
            if p >= 0 and top == 0:
                return -1
            u = item_unit[j]
            g = last_leave[u]
            s = ready[j] if ready.shape[0] > 0 else 0
            on_edge = False  # s a floor: rounded unless the previous leave sets it
            if p >= 0 and path[1, top - 1] + latency[u] >= s:  # the parent's leave
                s = path[1, top - 1] + latency[u]
                on_edge = (flags[u] & 1) != 0
            if g >= s:  # on u's edge already
                s = g
            elif not on_edge:
                s = edge(s, period[u])
            svc = service[j]
            leave = s + svc
            rounded = aligned  # s is on u's edge, and so is s + service when the service is whole periods
            if hold.shape[0] > 0 and hold[j] > leave:
                leave = hold[j]
                rounded = False
            k = 0  # the ring slot of j's token, if it is one
            if j + 1 < N and parent[j + 1] == j:  # a token: it enters the FIFO of its children's unit
                v = item_unit[j + 1]
                k = k_next[v]
                if ring[v, k] > leave:  # the token fifo_depth places earlier must have been released
                    leave = ring[v, k]
                    rounded = rounded and (flags[v] & 2) != 0  # a start of v's (or 0)
                ring[v, k] = 0
                count[v] += 1
                k_next[v] = k + 1 if k + 1 < fifo_depth[v] else 0
            if not rounded:
                leave = edge(leave, period[u])
            if S.shape[0] > 0:
                S[j] = s
                L[j] = leave
            last_leave[u] = leave
            if p >= 0 and s > ring[u, path[2, top - 1]]:  # p's token is released when its last child starts
                ring[u, path[2, top - 1]] = s
            # the accounts as network.account keeps them, and the item's rule as visit applies it, both
            # written out here: a helper taking the arrays, called per item, costs their reference
            # counts each time (sweep calling visit ran at 64-68 ns an item against 16-17, on Figure
            # 11's chunks); visit's caller, items.draw_chunk, borrows its arrays (jit.borrow)
            iss = path[1, 0] if top > 0 else leave  # the root's leave
            idle_end = max(g, min(iss, s))
            acc[0, u] += svc
            acc[1, u] += leave - s - svc
            acc[2, u] += idle_end - g
            if gap_start.shape[0] > 0:
                gap_start[j] = g
                issued[j] = iss
            if g < split:
                early[n_early, 0] = u
                early[n_early, 1] = g
                early[n_early, 2] = idle_end
                early[n_early, 3] = s
                early[n_early, 4] = s + svc
                early[n_early, 5] = leave
                n_early += 1
            group_busy[c, u] += svc
            if leave > drain:
                drain = leave
            path[0, top] = j
            path[1, top] = leave
            path[2, top] = k
            top += 1
        group_drain[c] = drain
    return n_early


@kernel
def _simulate_kernel(item_unit, service, parent, parent_unit, fifo_depth, period, latency, ready, hold):
    """A whole network's longest paths: sweep for a network in preorder, else its links and solve;
    returns (S, L, settled). (timing_of does the accounts.)"""
    N = item_unit.shape[0]
    U = fifo_depth.shape[0]
    S = np.empty(N, np.int64)
    L = np.empty(N, np.int64)
    no_items = np.empty(0, np.int64)
    if sweep(item_unit, service, parent, fifo_depth, period, latency, edge_flags(parent_unit, period, latency), ready,
             hold, S, L,
             np.zeros(U, np.int64), np.zeros((U, max(1, fifo_depth.max())), np.int64), np.zeros(U, np.int64),
             np.empty((3, U + 1), np.int64), False, 0, np.zeros((3, U), np.int64), no_items,
             no_items, np.empty((0, 6), np.int64), np.full(1, N, np.int64), np.zeros((1, U), np.int64),
             np.zeros(1, np.int64)) >= 0:
        return S, L, 2 * N
    T = np.empty((N, LINK_FIELDS), np.int32)
    link(item_unit, parent, fifo_depth, T)
    S = ready.copy()
    L = hold.copy()
    settled = solve(item_unit, service, period, latency, T, S, L, np.empty(2 * N, np.int32))
    return S, L, settled


def check_size(n_items: int) -> None:
    if n_items >= MAX_ITEMS:
        raise ValueError(f"timing: {n_items} items in one network; the solver's int32 links hold fewer than "
                         f"{MAX_ITEMS}")


def kernel_args(net: Network):
    """_simulate_kernel's arguments for net."""
    return (np.asarray(net.item_unit, np.int64), np.asarray(net.service, np.int64), np.asarray(net.parent, np.int64),
            np.asarray(net.parent_unit, np.int64), np.asarray(net.fifo_depth, np.int64), net.periods(), net.latencies(),
            net.ready_floor(), net.hold_floor())


def simulate(net: Network) -> Timing:
    """Every item's start, finish and leave tick, and every unit's busy, stalled, starved and idle ticks
    (network.timing_of).

    The network must be valid (Network.validate, which the builder of a network calls once; it is not
    repeated here because it walks the items in Python)."""
    N = net.n_items
    check_size(N)
    S, L, settled = _simulate_kernel(*kernel_args(net))
    if settled != 2 * N:  # pragma: no cover - the graph is acyclic for every valid network
        raise RuntimeError("timing network has a dependency cycle (is it valid? see Network.validate)")
    return timing_of(net, S, L)
