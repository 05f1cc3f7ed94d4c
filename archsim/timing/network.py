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
- Floors (optional, None meaning 0 for every item): ready(j) is the earliest cycle item j may start
  (the host supplies it no earlier, or its unit was busy before this network began), hold(j) the
  earliest cycle it may leave its server (a downstream FIFO occupied from before).
- Cycles are counted at cycle boundaries t = 0, 1, 2, ... For item j at unit u with service s(j) >= 1:
      start(j)  = max(leave(parent(j)) [0 for source items], leave(previous item of u) [0 for the first],
                      ready(j))
      finish(j) = start(j) + s(j)
      leave(j)  = max(finish(j), hold(j)) for an item without children (every item of a sink unit);
                  otherwise max(finish(j), hold(j), release(k)), where k is the token fifo_depth(v)
                  places before j's own token in the FIFO of v, the unit of j's children (no constraint
                  if there is none), and release(k) = start(last child of k).
  That is: an item that has finished leaves its server only when its token fits in the downstream
  FIFO (back-pressure, blocking after service); a token occupies the FIFO from its item's leave until
  the downstream unit starts its last child; transfers take no cycle of their own. FIFO capacity is
  counted in tokens (parent items with children: a triangle with 40 spans takes one slot, a culled
  triangle none), so a unit holds at most fifo_depth tokens waiting plus the one its server works on.
- For every unit, over [0, total_cycles) with total_cycles = the largest leave:
      busy = sum of s(j); stalled = sum of (leave(j) - finish(j)) (finished, output blocked or held by
      its hold floor); starved = total_cycles - busy - stalled (no item in the server, including an
      empty server waiting for its next item's ready floor).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Network:
    unit_names: tuple[str, ...]
    parent_unit: np.ndarray  # (U,) int64: upstream unit, -1 for a source
    fifo_depth: np.ndarray  # (U,) int64 >= 1: the unit's input FIFO capacity in tokens (unused for sources)
    item_unit: np.ndarray  # (N,) int64
    service: np.ndarray  # (N,) int64 >= 1, cycles
    parent: np.ndarray  # (N,) int64: the parent item, -1 for items of source units
    ready: np.ndarray | None = None  # (N,) int64 >= 0: the earliest start of each item; None: all 0
    hold: np.ndarray | None = None  # (N,) int64 >= 0: the earliest leave of each item; None: all 0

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
        # no cycles among units
        for u in range(U):
            seen, v = set(), u
            while v >= 0:
                if v in seen:
                    raise ValueError(f"unit {self.unit_names[u]}: the units' parents form a cycle")
                seen.add(v)
                v = pu[v]
        for name, floor in (("ready", self.ready), ("hold", self.hold)):
            if floor is None:
                continue
            arr = np.asarray(floor)
            if arr.shape != (N,):
                raise ValueError(f"{name} needs one entry per item (or None), got shape {arr.shape}")
            if arr.size and not np.issubdtype(arr.dtype, np.integer):
                raise ValueError(f"{name} must be integers (cycles), not {arr.dtype}")
            if arr.size and arr.min() < 0:
                raise ValueError(f"item {int(np.argmin(arr))}: {name} floor must be >= 0 cycles, "
                                 f"got {int(arr.min())}")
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


@dataclass
class Timing:
    start: np.ndarray  # (N,) int64 cycle
    finish: np.ndarray  # (N,)
    leave: np.ndarray  # (N,)
    total_cycles: int
    busy: np.ndarray  # (U,) int64
    stalled: np.ndarray  # (U,)
    starved: np.ndarray  # (U,)

    def same_as(self, other: Timing) -> bool:
        return (self.total_cycles == other.total_cycles
                and all(np.array_equal(getattr(self, k), getattr(other, k))
                        for k in ("start", "finish", "leave", "busy", "stalled", "starved")))


def unit_totals(net: Network, finish: np.ndarray, leave: np.ndarray) -> tuple[int, np.ndarray, np.ndarray, np.ndarray]:
    """total_cycles and per-unit busy, stalled, starved from the items' finish and leave cycles."""
    U = net.n_units
    total = int(leave.max()) if leave.size else 0
    busy = np.bincount(net.item_unit, weights=net.service, minlength=U).astype(np.int64)
    stalled = np.bincount(net.item_unit, weights=leave - finish, minlength=U).astype(np.int64)
    return total, busy, stalled, total - busy - stalled
