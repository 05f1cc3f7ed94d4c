"""A timing network: units joined by FIFOs, and the items they process.

The model (what fast.py and stepped.py both compute):
- Units form a forest: each unit has at most one upstream unit (parent_unit, -1 for a source) and any
  number of downstream units. A unit has one server that processes its items one at a time, in the
  order they appear in the item arrays (restricted to that unit), and an input FIFO of fifo_depth
  tokens (a source unit has no FIFO: the host supplies each of its items at the item's ready floor).
- Every item of a non-source unit has a parent item, an earlier item of the upstream unit. An item's
  children all lie in one downstream unit, appear contiguously in that unit's order, and children come
  in their parents' order. An item may have no children (at a sink, always): it is consumed by its
  unit, so it pushes no token into any FIFO and occupies no downstream FIFO slot.
- Time is counted in ticks of a common time base (the pipeline's is the least common multiple of the
  unit clocks), at tick boundaries t = 0, 1, 2, ... Each unit u has a clock period P(u) >= 1 in ticks
  (period, None meaning 1 for every unit) and acts only on its clock edges, the multiples of P(u); and
  a latency lat(u) >= 0 in ticks (latency, None meaning 0), the time a token takes to cross into u's
  FIFO from its upstream unit when the two lie in different clock domains (ignored for a source).
  edge(t, P) is the least multiple of P that is >= t: a ceiling to the next clock edge.
- Floors (optional, None meaning 0 for every item): ready(j) is the earliest tick item j may start
  (the host supplies it no earlier, or its unit was busy before this network began), hold(j) the
  earliest tick it may leave its server (a downstream FIFO occupied from before).
- For item j at unit u with service s(j) >= 1 ticks (any whole number of ticks, not necessarily a
  multiple of P(u)):
      start(j)  = edge(max(leave(parent(j)) + lat(u) [0 for source items],
                           leave(previous item of u) [0 for the first], ready(j)), P(u))
      finish(j) = start(j) + s(j)
      leave(j)  = edge(max(finish(j), hold(j)), P(u)) for an item without children (every item of a
                  sink unit); otherwise edge(max(finish(j), hold(j), release(k)), P(u)), where k is the
                  token fifo_depth(v) places before j's own token in the FIFO of v, the unit of j's
                  children (no constraint if there is none), and release(k) = start(last child of k).
  That is: a unit starts an item and hands one on only on its own clock edges; an item that has
  finished leaves its server at the first edge at which its token fits in the downstream FIFO
  (back-pressure, blocking after service); a token occupies the FIFO from its item's leave until the
  downstream unit starts its last child, and the first child may start lat(v) ticks after the leave
  at the earliest; transfers take no tick of their own. FIFO capacity is counted in tokens (parent
  items with children: a triangle with 40 spans takes one slot, a culled triangle none), so a unit
  holds at most fifo_depth tokens waiting plus the one its server works on. With every period 1 and
  every latency 0 a tick is a cycle of every unit and edge() is the identity.
- An item's issue tick I(j) = leave(root(j)), root(j) its source ancestor (j itself for a source item):
  from then on its work is in the network. The gap before item j is [gap_start(j), start(j)), with
  gap_start(j) = leave(previous item of u) (0 for the first); its server is empty then.
- For every unit, over [0, total_cycles) with total_cycles = the largest leave (ticks, despite the name):
      busy = sum of s(j);
      stalled = sum of (leave(j) - finish(j)) (finished, output blocked, held by its hold floor, or
                waiting for its clock edge);
      idle = per gap, the part before the item is issued, [gap_start(j), min(I(j), start(j))) (empty
             where I(j) <= gap_start(j)): the unit has nothing to do, because the host has not yet
             supplied the work (for a source unit, every gap), plus the tail [last leave of u,
             total_cycles) after its last item (drained), and all of [0, total_cycles) for a unit
             without items;
      starved = total_cycles - busy - stalled - idle: the rest of the gaps, when the item's work is in
             the network upstream of u but has not reached it (a slower upstream unit, a clock
             crossing, a clock edge not yet come).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from archsim.core.jit import helper, kernel


@dataclass(frozen=True)
class Network:
    unit_names: tuple[str, ...]
    parent_unit: np.ndarray  # (U,) int64: upstream unit, -1 for a source
    fifo_depth: np.ndarray  # (U,) int64 >= 1: the unit's input FIFO capacity in tokens (unused for sources)
    item_unit: np.ndarray  # (N,) int64
    service: np.ndarray  # (N,) int64 >= 1, ticks
    parent: np.ndarray  # (N,) int64: the parent item, -1 for items of source units
    ready: np.ndarray | None = None  # (N,) int64 >= 0: the earliest start of each item; None: all 0
    hold: np.ndarray | None = None  # (N,) int64 >= 0: the earliest leave of each item; None: all 0
    period: np.ndarray | None = None  # (U,) int64 >= 1: each unit's clock period in ticks; None: all 1
    latency: np.ndarray | None = None  # (U,) int64 >= 0: ticks from a parent's leave to its child's earliest
    # start (a clock-domain crossing into the unit's FIFO; unused for sources); None: all 0

    @property
    def n_units(self) -> int:
        return len(self.unit_names)

    @property
    def n_items(self) -> int:
        return int(self.item_unit.shape[0])

    def ready_floor(self) -> np.ndarray:
        """ready as an (N,) int64 array (zeros when None)."""
        return np.zeros(self.n_items, np.int64) if self.ready is None else np.asarray(self.ready, np.int64)

    def hold_floor(self) -> np.ndarray:
        """hold as an (N,) int64 array (zeros when None)."""
        return np.zeros(self.n_items, np.int64) if self.hold is None else np.asarray(self.hold, np.int64)

    def periods(self) -> np.ndarray:
        """period as a (U,) int64 array (ones when None)."""
        return np.ones(self.n_units, np.int64) if self.period is None else np.asarray(self.period, np.int64)

    def latencies(self) -> np.ndarray:
        """latency as a (U,) int64 array (zeros when None)."""
        return np.zeros(self.n_units, np.int64) if self.latency is None else np.asarray(self.latency, np.int64)

    def validate(self) -> None:
        """Raise ValueError naming the first broken rule of the model (see the module docstring)."""
        U, N = self.n_units, self.n_items
        pu, depth = np.asarray(self.parent_unit), np.asarray(self.fifo_depth)
        iu, svc, par = np.asarray(self.item_unit), np.asarray(self.service), np.asarray(self.parent)
        if pu.shape != (U,) or depth.shape != (U,):
            raise ValueError("parent_unit and fifo_depth need one entry per unit")
        if iu.shape != (N,) or svc.shape != (N,) or par.shape != (N,):
            raise ValueError("item_unit, service and parent need one entry per item")
        for name, arr in (("parent_unit", pu), ("fifo_depth", depth), ("item_unit", iu), ("service", svc),
                          ("parent", par)):
            if arr.size and not np.issubdtype(arr.dtype, np.integer):
                raise ValueError(f"{name} must be integers (cycles, indices), not {arr.dtype}")
        for u in range(U):
            if not -1 <= pu[u] < U or pu[u] == u:
                raise ValueError(f"unit {self.unit_names[u]}: bad parent unit {pu[u]}")
            if pu[u] >= 0 and depth[u] < 1:
                raise ValueError(f"unit {self.unit_names[u]}: FIFO depth must be >= 1, got {depth[u]}")
        _check_ticks("period", self.period, U, "unit", 1, names=self.unit_names)
        _check_ticks("latency", self.latency, U, "unit", 0, names=self.unit_names)
        # no cycles among units
        for u in range(U):
            seen, v = set(), u
            while v >= 0:
                if v in seen:
                    raise ValueError(f"unit {self.unit_names[u]}: the units' parents form a cycle")
                seen.add(v)
                v = pu[v]
        _check_ticks("ready", self.ready, N, "item", 0, what=" floor")
        _check_ticks("hold", self.hold, N, "item", 0, what=" floor")
        if N and (iu.min() < 0 or iu.max() >= U):
            raise ValueError("item_unit out of range")
        if N and svc.min() < 1:
            raise ValueError(f"item {int(np.argmin(svc))}: service time must be >= 1 cycle")
        child_unit = np.full(N, -1)
        last_parent_pos = {}
        n_children = np.zeros(N, np.int64)
        for i in range(N):
            u, p = iu[i], par[i]
            if pu[u] < 0:
                if p != -1:
                    raise ValueError(f"item {i} of source unit {self.unit_names[u]} must have no parent")
                continue
            if not 0 <= p < i or iu[p] != pu[u]:
                raise ValueError(f"item {i}: its parent must be an earlier item of unit {self.unit_names[pu[u]]}")
            if child_unit[p] not in (-1, u):
                raise ValueError(f"item {p}: its children lie in more than one unit")
            child_unit[p] = u
            if n_children[p] and last_parent_pos.get(u) != p:
                raise ValueError(f"item {p}: its children in unit {self.unit_names[u]} are not contiguous")
            if u in last_parent_pos and last_parent_pos[u] > p:
                raise ValueError(f"unit {self.unit_names[u]}: children come out of their parents' order")
            last_parent_pos[u] = p
            n_children[p] += 1
        # an item without children is allowed anywhere: it is consumed by its unit (no token)


def _check_ticks(name, values, count, per, least, what="", names=None):
    """Raise ValueError unless the optional field values (None passes) holds count integers >= least
    ticks, one per item or unit (per); the message names entry i "<per> <names[i]>" (else "<per> <i>")."""
    if values is None:
        return
    arr = np.asarray(values)
    if arr.shape != (count,):
        raise ValueError(f"{name} needs one entry per {per} (or None), got shape {arr.shape}")
    if arr.size and not np.issubdtype(arr.dtype, np.integer):
        raise ValueError(f"{name} must be integers (ticks), not {arr.dtype}")
    if arr.size and arr.min() < least:
        i = int(np.argmin(arr))
        raise ValueError(f"{per} {i if names is None else names[i]}: {name}{what} must be >= {least} "
                         f"tick{'' if least == 1 else 's'}, got {int(arr[i])}")


class AccountRows:
    """Per unit busy, stalled and idle ticks read as the rows 0, 1 and 2 of `acc` (3, U), the array a
    chunk's accounts are kept in (account's acc): a chunk's step and a segment of the run."""

    acc: np.ndarray

    @property
    def busy(self) -> np.ndarray:
        return self.acc[0]

    @property
    def stalled(self) -> np.ndarray:
        return self.acc[1]

    @property
    def idle(self) -> np.ndarray:
        return self.acc[2]


@dataclass
class Timing:
    """A network's timing (the module docstring): per item its start, finish and leave tick, where the
    gap before it starts and its issue tick; per unit its busy, stalled, starved and idle ticks over
    [0, total_cycles), which add up to total_cycles. (ChunkedTiming.run returns one per chunk, whose
    per-unit figures it defines.)"""

    start: np.ndarray  # (N,) int64 tick
    finish: np.ndarray  # (N,)
    leave: np.ndarray  # (N,)
    total_cycles: int  # ticks
    busy: np.ndarray  # (U,) int64 ticks
    stalled: np.ndarray  # (U,)
    starved: np.ndarray  # (U,)
    idle: np.ndarray  # (U,)
    gap_start: np.ndarray  # (N,) the leave of the unit's previous item (0 for its first)
    issued: np.ndarray  # (N,) I(j): the leave of the item's source ancestor (its own for a source item)

    def same_as(self, other: Timing) -> bool:
        return (self.total_cycles == other.total_cycles
                and all(np.array_equal(getattr(self, k), getattr(other, k))
                        for k in ("start", "finish", "leave", "busy", "stalled", "starved", "idle", "gap_start",
                                  "issued")))


@helper
def edge(t, period):
    """The least multiple of period that is >= t (t >= 0): a ceiling to the unit's next clock edge."""
    return (t + period - 1) // period * period


@helper
def account(item_unit, service, parent, start, leave, last_leave, acc, gap_start, issued, split, early, group_end,
            group_busy, group_drain):
    """The items' accounts (module docstring) in one pass in array order (a parent comes before its
    children, so its issue tick is known): each item's gap_start and issued tick (N,), and each unit's
    busy, stalled and idle ticks added to acc (3, U), the idle ticks of the gaps only, not of the tail
    after a unit's last item. last_leave (U,) comes in holding each unit's leave before these items
    (0 for none) and leaves holding its last leave (leaves grow along a unit's order). The items whose
    gaps begin before tick split are written to early (N, 6), one row each: unit, gap start, end of
    the gap's idle part, start, finish, leave (for the caller to split their intervals at split).
    The items come in groups (group_end: each group's end, nondecreasing, the last N): group_busy
    (groups, U) gets each group's busy ticks per unit and group_drain (groups,) the largest leave of
    the items up to the group's end (0 for none). Returns the number of early items.
    (fast.sweep keeps the same accounts as it goes.)"""
    N = item_unit.shape[0]
    n_early = 0
    drain = 0
    c = 0
    for j in range(N):
        while group_end[c] <= j:  # the groups that ended before item j
            group_drain[c] = drain
            c += 1
        u = item_unit[j]
        p = parent[j]
        s = start[j]
        g = last_leave[u]
        issued[j] = leave[j] if p < 0 else issued[p]
        gap_start[j] = g
        idle_end = max(g, min(issued[j], s))  # the gap is idle until the item is issued, starved after
        acc[0, u] += service[j]
        acc[1, u] += leave[j] - s - service[j]
        acc[2, u] += idle_end - g
        if g < split:
            early[n_early, 0] = u
            early[n_early, 1] = g
            early[n_early, 2] = idle_end
            early[n_early, 3] = s
            early[n_early, 4] = s + service[j]
            early[n_early, 5] = leave[j]
            n_early += 1
        group_busy[c, u] += service[j]
        drain = max(drain, leave[j])
        last_leave[u] = leave[j]
    for k in range(c, group_end.shape[0]):
        group_drain[k] = drain
    return n_early


@kernel
def _account_kernel(item_unit, service, parent, start, leave, last_leave):
    """account compiled, for a whole network (last_leave zeros, updated in place): gap_start, issued, busy,
    stalled and idle."""
    N = item_unit.shape[0]
    U = last_leave.shape[0]
    gap_start = np.empty(N, np.int64)
    issued = np.empty(N, np.int64)
    acc = np.zeros((3, U), np.int64)
    account(item_unit, service, parent, start, leave, last_leave, acc, gap_start, issued, 0, np.empty((0, 6), np.int64),
            np.full(1, N, np.int64), np.zeros((1, U), np.int64), np.zeros(1, np.int64))
    return gap_start, issued, acc[0].copy(), acc[1].copy(), acc[2].copy()


def timing_of(net: Network, start: np.ndarray, leave: np.ndarray) -> Timing:
    """net's Timing from its items' start and leave ticks: finish = start + service, total_cycles = the
    largest leave, and every unit's busy, stalled, idle (its gaps' and its tail's) and starved ticks as
    the module docstring defines them."""
    start, leave = np.asarray(start, np.int64), np.asarray(leave, np.int64)
    service = np.asarray(net.service, np.int64)
    last_leave = np.zeros(net.n_units, np.int64)  # no item before the network's
    gap_start, issued, busy, stalled, idle = _account_kernel(
        np.asarray(net.item_unit, np.int64), service, np.asarray(net.parent, np.int64), start, leave, last_leave)
    total = int(leave.max()) if leave.size else 0
    idle += total - last_leave  # the tail: drained (all of it for a unit without items)
    return Timing(start=start, finish=start + service, leave=leave, total_cycles=total, busy=busy, stalled=stalled,
                  starved=total - busy - stalled - idle, idle=idle, gap_start=gap_start, issued=issued)
