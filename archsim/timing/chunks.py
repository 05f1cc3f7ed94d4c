"""A long run's timing solved chunk by chunk, so that memory stays proportional to one chunk.

A chunk is a closed set of items of one unit network (network.py's model): every item's parent lies
in the same chunk (so chunk boundaries fall between source items' whole subtrees), and in every unit's
processing order the items of a chunk come after all items of earlier chunks. Then no item of an
earlier chunk depends on a later one (its parent, its unit's previous item and the token that blocks
its leave, with that token's children, are all earlier), and a chunk depends on the earlier ones only
through two kinds of state, carried here exactly:
- per unit, the leave of its last item so far: the first item of the unit in the next chunk starts
  no earlier (a ready floor), and its gap (network.py) starts there;
- per FIFO (unit v with an upstream unit), the release ticks (start of the token's last child) of the
  last fifo_depth(v) tokens pushed into v's FIFO, oldest first: the k-th token of the next chunk
  (k = 0, 1, ...) with k < fifo_depth(v) has, as its blocker in the whole network, the token
  fifo_depth(v) places earlier, which is the carried token k; it leaves no earlier than that token's
  release (a hold floor). Fewer tokens so far count as releases at tick 0, which constrain nothing.
The units' clock periods and latencies are fixed for the run; a latency never crosses a chunk boundary
(an item's parent is in its chunk), and the carried leaves and releases are on their units' edges.
Each chunk is then one Network with those floors, solved as fast.simulate solves a network (one
fast.sweep when the chunk is in preorder, as the pipeline builds its chunks, with the carried state
read and updated as it goes; Kahn's algorithm otherwise), and the concatenated chunk timings are
exactly the timing of the whole network (tests/timing/test_timing.py holds them to it).
"""

from __future__ import annotations

import numpy as np

from archsim.core.jit import helper, kernel
from archsim.timing.fast import FIRST, LAST, LINK_FIELDS, POSITION, check_size, link, solve, sweep
from archsim.timing.network import Network, Timing, account


@kernel
def preorder(level_start, unit, service, parent, out_unit, out_service, out_parent):
    """A chunk given level after level (level k's items at level_start[k]:level_start[k + 1], the
    first level's parents -1, every other item's parent a global index into the level above, each
    level's parents nondecreasing) rewritten in preorder: every item followed by its subtree, children
    in their order. Each level is read front to back by one cursor and the output written front to
    back, so this is a merge of the levels, O(N). The chunk stays valid (a unit's items keep their
    order), and every edge of its timing graph points forward, so fast.sweep solves it in one pass.
    Returns False (outputs unfinished) if a level's parents are not nondecreasing."""
    K = level_start.shape[0] - 1
    cursor = level_start[:K].copy()
    path = np.empty(K, np.int64)  # output positions of the items on the current path, by level
    here = np.empty(K, np.int64)  # their level-order indices
    out = 0
    depth = -1
    while True:
        # the next item: a child of the deepest item on the path that has one left, else a new root
        while depth >= 0:
            c = cursor[depth + 1] if depth + 1 < K else -1
            if c >= 0 and c < level_start[depth + 2] and parent[c] == here[depth]:
                break
            depth -= 1
        if depth < 0:
            if cursor[0] == level_start[1]:
                break
            c = cursor[0]
        cursor[depth + 1] += 1
        depth += 1
        out_unit[out] = unit[c]
        out_service[out] = service[c]
        out_parent[out] = -1 if depth == 0 else path[depth - 1]
        path[depth] = out
        here[depth] = c
        out += 1
    return out == unit.shape[0]


@helper
def _floors(item_unit, fifo_depth, T, last_leave, release, S, L):
    """The carried state as floors (module docstring): S holds the ready floors and gets the units'
    last leaves; L gets the carried releases (0 elsewhere)."""
    seen = np.zeros(fifo_depth.shape[0], np.bool_)
    for j in range(item_unit.shape[0]):
        u = item_unit[j]
        if not seen[u]:  # the unit's first item in this chunk
            seen[u] = True
            if last_leave[u] > S[j]:
                S[j] = last_leave[u]
        L[j] = 0
        k = T[j, POSITION]
        if k >= 0:
            v = item_unit[T[j, FIRST]]
            if k < fifo_depth[v]:  # blocked by the token fifo_depth places earlier: a carried one
                L[j] = release[v, k]


@kernel
def _chunk_kernel(item_unit, service, parent, fifo_depth, period, latency, ready, last_leave, release, T, stack,
                  slot, aligned):
    """One chunk with the carried state (module docstring): floors from last_leave (U,) and release
    (U, max depth; each FIFO's last fifo_depth releases, oldest first), the longest paths (fast.sweep
    for a chunk in preorder, else fast.link and fast.solve), then the state updated in place for the
    next chunk. T, stack and slot are workspace of at least N rows, 2N and N. Returns S, L, settled,
    each item's gap_start and issued tick, and busy, stalled and idle (of the chunk's gaps) per unit."""
    N = item_unit.shape[0]
    U = fifo_depth.shape[0]
    S = ready.copy()
    L = np.zeros(N, np.int64)
    leaves = last_leave.copy()  # the sweep's; last_leave stays the carried one until account reads it
    ring = release.copy()  # the carried token k (oldest first) is position k - depth: slot k
    tokens = np.zeros(U, np.int64)
    if sweep(item_unit, service, parent, fifo_depth, period, latency, S, L, leaves, ring, tokens, slot,
             np.empty(U + 1, np.int64), aligned):
        settled = 2 * N
        for v in range(U):  # oldest first: the i-th of the last fifo_depth positions, tokens - depth + i
            for i in range(fifo_depth[v]):
                release[v, i] = ring[v, (tokens[v] + i) % fifo_depth[v]]
    else:
        link(item_unit, parent, fifo_depth, T)
        S[:] = ready
        _floors(item_unit, fifo_depth, T, last_leave, release, S, L)
        settled = solve(item_unit, service, period, latency, T, S, L, stack)
        tokens[:] = 0
        for j in range(N):
            if T[j, POSITION] >= 0:
                tokens[item_unit[T[j, FIRST]]] += 1
        # each FIFO's last fifo_depth releases: the old ones shift left by the chunk's tokens, the
        # chunk's last tokens fill the right
        for v in range(U):
            d = fifo_depth[v]
            n = tokens[v]
            if 0 < n < d:
                for i in range(d - n):
                    release[v, i] = release[v, i + n]
        for j in range(N):
            k = T[j, POSITION]
            if k >= 0:
                v = item_unit[T[j, FIRST]]
                k -= tokens[v] - fifo_depth[v]
                if k >= 0:
                    release[v, k] = S[T[j, LAST]]
    # the gaps start from the carried leaves, which this advances to the chunk's last leaves
    gap_start, issued, busy, stalled, idle = account(item_unit, service, parent, S, L, last_leave)
    return S, L, settled, gap_start, issued, busy, stalled, idle


class ChunkedTiming:
    """The timing of one unit network fed chunk by chunk (see the module docstring)."""

    def __init__(self, unit_names, parent_unit, fifo_depth, period=None, latency=None):
        """The units as in Network: names, upstream units, FIFO depths, and optionally each unit's clock
        period and latency in ticks (None: all 1, all 0)."""
        self.unit_names = tuple(unit_names)
        self.parent_unit = np.asarray(parent_unit, np.int64)
        self.fifo_depth = np.asarray(fifo_depth, np.int64)
        U = len(self.unit_names)
        empty = np.zeros(0, np.int64)
        units = Network(self.unit_names, self.parent_unit, self.fifo_depth, empty, empty, empty, period=period,
                        latency=latency)
        units.validate()
        self.period, self.latency = units.periods(), units.latencies()
        self._last_leave = np.zeros(U, np.int64)  # 0 before a unit's first item: no constraint
        # per FIFO, the last fifo_depth releases, oldest first (0: no token that far back yet)
        self._release = np.zeros((U, int(self.fifo_depth.max(initial=1))), np.int64)
        self._drain = 0
        self._busy = np.zeros(U, np.int64)
        self._stalled = np.zeros(U, np.int64)
        self._idle = np.zeros(U, np.int64)  # of the gaps so far (the tails are added by the idle property)
        # the solver's workspace, kept from chunk to chunk (grown, never shrunk): fresh pages for every
        # draw call would cost more than the solve's own memory traffic
        self._links = np.empty((0, LINK_FIELDS), np.int32)
        self._stack = np.empty(0, np.int32)
        self._slot = np.empty(0, np.int64)

    @property
    def drain_cycle(self) -> int:
        """The largest leave so far: the tick at which the whole pipeline is empty."""
        return self._drain

    @property
    def busy(self) -> np.ndarray:
        """(U,) busy ticks of every unit over all chunks so far."""
        return self._busy.copy()

    @property
    def stalled(self) -> np.ndarray:
        """(U,) stalled ticks of every unit over all chunks so far."""
        return self._stalled.copy()

    @property
    def idle(self) -> np.ndarray:
        """(U,) idle ticks of every unit over [0, drain_cycle): its gaps' idle parts so far and its tail
        from its last leave to drain_cycle (network.py)."""
        return self._idle + self._drain - self._last_leave

    @property
    def starved(self) -> np.ndarray:
        """(U,) starved ticks of every unit over [0, drain_cycle)."""
        return self._drain - self._busy - self._stalled - self.idle

    @property
    def last_leave(self) -> np.ndarray:
        """(U,) the leave of every unit's last item so far (0 for none): where its tail begins."""
        return self._last_leave.copy()

    def run(self, item_unit, service, parent, ready=None, aligned: bool = False) -> Timing:
        """Solve the next chunk: its items in array order, parent indices local to the chunk (-1 for
        source items), ready optional extra start floors (e.g. the host releasing the chunk late);
        aligned: every service is a whole number of its unit's clock periods (fast.sweep then rounds
        less; it must be true when given).

        Returns the chunk's items' start, finish and leave in absolute ticks, their gap_start (the
        carried last leave for a unit's first item in the chunk) and issued ticks, busy and stalled of
        this chunk's items, idle of their gaps (no tail), total_cycles = drain_cycle (over all chunks so
        far) and starved = total_cycles - busy - stalled - idle: the ticks of [0, total_cycles) in which
        the unit's server held no item of this chunk, less the idle parts of this chunk's gaps (so the
        starved parts of those gaps and everything outside them: earlier chunks' items and gaps, and the
        time after the unit's last item of this chunk). The chunk must be valid (Network.validate of the
        chunk alone, and the ordering rule of the module docstring); that is not checked here."""
        iu = np.ascontiguousarray(item_unit, np.int64)
        svc = np.ascontiguousarray(service, np.int64)
        par = np.ascontiguousarray(parent, np.int64)
        N = iu.shape[0]
        check_size(N)
        if self._links.shape[0] < N:
            self._links = np.empty((max(N, 2 * self._links.shape[0]), LINK_FIELDS), np.int32)
            self._stack = np.empty(2 * self._links.shape[0], np.int32)
            self._slot = np.empty(self._links.shape[0], np.int64)
        floor_s = np.zeros(N, np.int64) if ready is None else np.asarray(ready, np.int64).reshape(N)
        S, L, settled, gap_start, issued, busy, stalled, idle = _chunk_kernel(
            iu, svc, par, self.fifo_depth, self.period, self.latency, floor_s, self._last_leave, self._release,
            self._links, self._stack, self._slot, aligned)
        if settled != 2 * N:  # pragma: no cover - the graph is acyclic for every valid chunk
            raise RuntimeError("timing chunk has a dependency cycle (is it valid? see Network.validate)")
        if N:
            self._drain = max(self._drain, int(L.max()))
        self._busy += busy
        self._stalled += stalled
        self._idle += idle
        return Timing(start=S, finish=S + svc, leave=L, total_cycles=self._drain, busy=busy, stalled=stalled,
                      starved=self._drain - busy - stalled - idle, idle=idle, gap_start=gap_start, issued=issued)
