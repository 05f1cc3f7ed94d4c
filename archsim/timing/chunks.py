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

from dataclasses import dataclass

import numpy as np

from archsim.core.jit import helper, kernel
from archsim.timing.fast import FIRST, LAST, LINK_FIELDS, POSITION, check_size, edge_flags, link, solve, sweep
from archsim.timing.network import AccountRows, Network, Timing, account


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
def _chunk_kernel(item_unit, service, parent, fifo_depth, period, latency, flags, ready, last_leave, release, T, stack,
                  aligned, split, S, L, acc, gap_start, issued, early, group_end, group_busy, group_drain):
    """One chunk with the carried state (module docstring): floors from last_leave (U,) and release
    (U, max depth; each FIFO's last fifo_depth releases, oldest first), the longest paths and the
    accounts (fast.sweep), then the state updated in place for the next chunk. ready: the items'
    floors, or empty for none; T and stack are workspace of at least N rows and 2N; the outputs S, L,
    acc, gap_start, issued, early and the groups' are sweep's (S and L empty: not wanted). Returns
    (settled, early items), or (-1, -1) and nothing changed for a chunk not in preorder (then
    _chunk_fallback)."""
    N = item_unit.shape[0]
    U = fifo_depth.shape[0]
    leaves = last_leave.copy()  # the carried state stays as it was in case the order is not preorder
    ring = release.copy()  # the carried token k (oldest first) is position k - depth: slot k
    tokens = np.zeros(U, np.int64)
    n_early = sweep(item_unit, service, parent, fifo_depth, period, latency, flags, ready, np.empty(0, np.int64), S,
                    L, leaves, ring, tokens, np.empty((3, U + 1), np.int64), aligned, split, acc, gap_start, issued,
                    early, group_end, group_busy, group_drain)
    if n_early < 0:
        return -1, -1  # not in preorder: _chunk_fallback's, from the state as it was
    last_leave[:] = leaves
    carry_back(fifo_depth, ring, tokens, release)
    return 2 * N, n_early


@helper
def carry_back(fifo_depth, ring, tokens, release):
    """The carried releases after a chunk swept from ring = release and no tokens (the carried token k,
    oldest first, at slot k): each FIFO's last fifo_depth releases into release, oldest first, from
    ring (slot = position mod depth) and the chunk's tokens per FIFO."""
    for v in range(fifo_depth.shape[0]):  # oldest first: the i-th of the last depth positions, tokens - depth + i
        for i in range(fifo_depth[v]):
            release[v, i] = ring[v, (tokens[v] + i) % fifo_depth[v]]


@kernel
def _chunk_fallback(item_unit, service, parent, fifo_depth, period, latency, ready, last_leave, release, T, stack,
                    split, S, L, acc, gap_start, issued, early, group_end, group_busy, group_drain):
    """_chunk_kernel for a chunk not in preorder: fast.link, fast.solve and network.account (Kahn's
    algorithm), the state updated the same way. A kernel of its own: the pipeline's chunks are in
    preorder, and a first run need not wait for this one's compile (_chunk_kernel compiled in 11 s
    without it, 20 s with it, on this 2-core machine)."""
    N = item_unit.shape[0]
    U = fifo_depth.shape[0]
    tokens = np.zeros(U, np.int64)
    if S.shape[0] == 0:  # Kahn's algorithm needs them
        S = np.empty(N, np.int64)
        L = np.empty(N, np.int64)
    link(item_unit, parent, fifo_depth, T)
    for j in range(N):
        S[j] = ready[j] if ready.shape[0] > 0 else 0
    L[:] = 0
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
    # the accounts in array order (a parent before its children), as sweep keeps them; the gaps
    # start from the carried leaves, which this advances to the chunk's last leaves
    acc[:] = 0
    group_busy[:] = 0
    full = gap_start.shape[0] > 0
    n_early = account(item_unit, service, parent, S, L, last_leave, acc, gap_start if full else np.empty(N, np.int64),
                      issued if full else np.empty(N, np.int64), split, early, group_end, group_busy, group_drain)
    return settled, n_early


@dataclass
class Step(AccountRows):
    """A chunk's timing as the pipeline keeps it (ChunkedTiming.step): per unit its items' busy and
    stalled ticks and their gaps' idle ticks, per group of items (step's groups) each unit's busy ticks
    and the largest leave up to the group's end (0 for none), and the items whose gaps begin before the
    tick `split`, one row each: unit, gap start, end of the gap's idle part, start, finish, leave (a
    view of the solver's workspace: valid until the next chunk)."""

    acc: np.ndarray  # (3, U): busy, stalled, idle (AccountRows)
    group_busy: np.ndarray
    group_drain: np.ndarray
    early: np.ndarray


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
        self._flags = edge_flags(self.parent_unit, self.period, self.latency)
        self._last_leave = np.zeros(U, np.int64)  # 0 before a unit's first item: no constraint
        # per FIFO, the last fifo_depth releases, oldest first (0: no token that far back yet)
        self._release = np.zeros((U, int(self.fifo_depth.max(initial=1))), np.int64)
        self._drain = 0
        # busy, stalled and idle ticks so far (the idle of the gaps; the tails are added by the idle
        # property), rows of one array as a chunk's accounts are (one addition a chunk)
        self._totals = np.zeros((3, U), np.int64)
        self._busy, self._stalled, self._idle = self._totals
        # the solver's workspace, kept from chunk to chunk (grown, never shrunk): fresh pages for every
        # draw call would cost more than the solve's own memory traffic
        self._links = np.empty((0, LINK_FIELDS), np.int32)
        self._stack = np.empty(0, np.int32)
        self._early = np.empty((0, 6), np.int64)
        self._no_items = np.empty(0, np.int64)
        self._no_units = np.empty(0, np.int32)
        # step_walked's workspace
        self._ring = np.empty_like(self._release)
        self._tokens, self._k_next = np.empty(U, np.int64), np.empty(U, np.int64)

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
        N = len(item_unit)
        S, L, gap_start, issued = (np.empty(N, np.int64) for _ in range(4))
        svc = np.ascontiguousarray(service, np.int64)
        t = self._solve(item_unit, svc, parent, ready, aligned, None, 0, S, L, gap_start, issued)
        return Timing(start=S, finish=S + svc, leave=L, total_cycles=self._drain, busy=t.busy, stalled=t.stalled,
                      starved=self._drain - t.busy - t.stalled - t.idle, idle=t.idle, gap_start=gap_start,
                      issued=issued)

    def step(self, item_unit, service, parent, ready=None, aligned: bool = False, groups=None, split: int = 0) -> Step:
        """Solve the next chunk as run() does, keeping only what the pipeline's accounts need (Step):
        no per-item ticks. groups: each group's first item (nondecreasing, the first 0; None: one group,
        all the items); split: the tick before which an item's gap must begin for it to be among the early items."""
        none = self._no_items
        return self._solve(item_unit, service, parent, ready, aligned, groups, split, none, none, none, none)

    def step_walked(self, walk, args: tuple, group_end: np.ndarray, split: int = 0, items=None) -> Step:
        """Solve the next chunk as step() does, its items made and swept at once by walk (a kernel:
        items.draw_chunk), called as walk(*args, fifo_depth, period, latency, edge flags, last_leave,
        release, ring, tokens, k_next, split, acc, early, group_end, group_busy, group_drain, unit,
        service, parent) and returning (items, early items); every service whole clock periods
        (aligned). group_end: each group's end (nondecreasing; the last, the chunk's item count).
        items: (N,) int32, int64 and int32 arrays for the walk to write the items' units, services and
        parents into, or None."""
        N = int(group_end[-1])
        acc, group_busy, group_drain = self._workspace(N, group_end)
        unit, service, parent = (self._no_units, self._no_items, self._no_units) if items is None else items
        done, n_early = walk(*args, self.fifo_depth, self.period, self.latency, self._flags, self._last_leave,
                             self._release, self._ring, self._tokens, self._k_next, split, acc, self._early, group_end,
                             group_busy, group_drain, unit, service, parent)
        if done != N:  # pragma: no cover - the walk's order rules (items.draw_chunk)
            raise RuntimeError("timing: a draw call's triangles or spans are out of order")
        return self._close(N, acc, group_busy, group_drain, n_early)

    def _workspace(self, N: int, group_end: np.ndarray, links: bool = False):
        """The solver's workspace grown for N items (the link table and stack too with links: a chunk
        not in preorder needs them), and a chunk's zeroed accounts for its groups (their ends)."""
        check_size(N)
        if self._early.shape[0] < N:
            self._early = np.empty((max(N, 2 * self._early.shape[0]), 6), np.int64)
        if links and self._links.shape[0] < N:
            self._links = np.empty((max(N, 2 * self._links.shape[0]), LINK_FIELDS), np.int32)
            self._stack = np.empty(2 * self._links.shape[0], np.int32)
        U, n = len(self.unit_names), len(group_end)
        return np.zeros((3, U), np.int64), np.zeros((n, U), np.int64), np.empty(n, np.int64)

    def _close(self, N: int, acc, group_busy, group_drain, n_early: int) -> Step:
        """The run's totals after a chunk's accounts."""
        if N:
            self._drain = max(self._drain, int(group_drain[-1]))
        self._totals += acc
        return Step(acc=acc, group_busy=group_busy, group_drain=group_drain, early=self._early[:n_early])

    def _solve(self, item_unit, service, parent, ready, aligned, groups, split, S, L, gap_start, issued) -> Step:
        iu = np.ascontiguousarray(item_unit, np.int32)
        svc = np.ascontiguousarray(service, np.int64)
        par = np.ascontiguousarray(parent, np.int32)
        N = iu.shape[0]
        group_end = np.full(1, N, np.int64) if groups is None else np.append(np.asarray(groups[1:], np.int64), N)
        acc, group_busy, group_drain = self._workspace(N, group_end, links=True)
        floor_s = self._no_items if ready is None else np.ascontiguousarray(ready, np.int64).reshape(N)
        settled, n_early = _chunk_kernel(
            iu, svc, par, self.fifo_depth, self.period, self.latency, self._flags, floor_s, self._last_leave,
            self._release, self._links, self._stack, aligned, split, S, L, acc, gap_start, issued,
            self._early, group_end, group_busy, group_drain)
        if settled < 0:
            settled, n_early = _chunk_fallback(
                iu, svc, par, self.fifo_depth, self.period, self.latency, floor_s, self._last_leave, self._release,
                self._links, self._stack, split, S, L, acc, gap_start, issued, self._early, group_end, group_busy,
                group_drain)
        if settled != 2 * N:  # pragma: no cover - the graph is acyclic for every valid chunk
            raise RuntimeError("timing chunk has a dependency cycle (is it valid? see Network.validate)")
        return self._close(N, acc, group_busy, group_drain, n_early)
