"""A chunk's items, as the timing network's arrays (network.py's model) in preorder.

Each draw call or operation is one chunk, its items in preorder (each followed by its subtree: a
vertex, its reorganizer item, its triangles, each with its spans, each with its fragments), so that
fast.sweep solves it in one pass (chunks.ChunkedTiming). A draw call's items are written straight into
preorder by one kernel (draw_chunk); operations on boxes of pixels are given level after level
(Level: one unit level's items) and merged into preorder (assemble, chunks.preorder).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from archsim.core.jit import kernel
from archsim.timing.chunks import preorder


@dataclass
class Level:
    """One unit level's items of a chunk: n items, their unit and service ticks (each an int for all
    of them, or an (n,) array) and parent (index into the level above; None for source items)."""

    n: int
    unit: int | np.ndarray
    service: int | np.ndarray
    parent: np.ndarray | None

    @classmethod
    def source(cls, unit, service):
        service = np.asarray(service, np.int64)
        return cls(len(service), unit, service, None)

    def join(self, other: Level) -> Level:
        """Two source levels one after the other."""
        unit = np.concatenate([np.broadcast_to(lv.unit, lv.n) for lv in (self, other)])
        service = np.concatenate([np.broadcast_to(lv.service, lv.n) for lv in (self, other)])
        return Level(self.n + other.n, unit, service, None)

    def shifted(self, k: int) -> Level:
        return Level(self.n, self.unit, self.service, self.parent + k)


def assemble(levels: list[Level]):
    """The chunk's item arrays in preorder (chunks.preorder: each item followed by its subtree, so
    that the chunk's timing is one sweep), parents as global indices."""
    N = sum(lv.n for lv in levels)
    unit, service, parent = (np.empty(N, np.int64) for _ in range(3))
    level_start = np.zeros(len(levels) + 1, np.int64)
    for k, lv in enumerate(levels):  # level after level, each into its slice
        start = level_start[k]
        end = level_start[k + 1] = start + lv.n
        unit[start:end] = lv.unit
        service[start:end] = lv.service
        if lv.parent is None:
            parent[start:end] = -1
        else:
            np.add(lv.parent, level_start[k - 1], out=parent[start:end])
    out = tuple(np.empty(N, np.int64) for _ in range(3))
    if not preorder(level_start, unit, service, parent, *out):  # pragma: no cover - the levels' order rule
        raise RuntimeError("timing chunk: a level's parents are not in order")
    return out


@kernel
def draw_chunk(ids, ge_service, head, host_free, vr_service, triangle_vertex, pe_service, span_triangle, span_length,
               ae_service, n_ie, sp_service, sp_first_service, engine, ie_service, result, unit, service, parent,
               ready):
    """A draw call's items straight into preorder (the module docstring's items; chunks.preorder's
    order): the pending commands' item if head > 0 (its geometry engine ticks), then per vertex its
    geometry engine item, its reorganizer item, and per triangle it completes the poly engine item,
    per span of that the area engine item, per fragment of that its span processor and image engine
    items. The sources (the head and the vertices) are ready at host_free. Every index is read in
    order (triangle_vertex and span_triangle are nondecreasing); returns the number of items written,
    short if they are not. ids: the unit ids of the geometry engine, reorganizer, poly engine, area
    engine and the first span processor and image engine (topology.Layout)."""
    ge, vr, pe, ae, sp0, ie0 = ids[0], ids[1], ids[2], ids[3], ids[4], ids[5]
    o = 0
    if head > 0:
        unit[0], service[0], parent[0], ready[0] = ge, head, -1, host_free
        o = 1
    m, ns = triangle_vertex.shape[0], span_triangle.shape[0]
    t = s = f = 0
    for j in range(ge_service.shape[0]):
        unit[o], service[o], parent[o], ready[o] = ge, ge_service[j], -1, host_free
        unit[o + 1], service[o + 1], parent[o + 1], ready[o + 1] = vr, vr_service, o, 0
        v = o + 1
        o += 2
        while t < m and triangle_vertex[t] == j:
            unit[o], service[o], parent[o], ready[o] = pe, pe_service, v, 0
            tri = o
            o += 1
            while s < ns and span_triangle[s] == t:
                unit[o], service[o], parent[o], ready[o] = ae, ae_service, tri, 0
                span = o
                o += 1
                # a span's fragments all go to its first pixel's span processor (its column's, for vertical
                # spans): an item's children are in one unit
                sp = sp0 + engine[f] // n_ie
                for k in range(span_length[s]):
                    unit[o], parent[o], ready[o] = sp, span, 0
                    service[o] = sp_first_service if k == 0 else sp_service  # the first also sets the span up
                    unit[o + 1], service[o + 1] = ie0 + engine[f], ie_service[result[f]]
                    parent[o + 1], ready[o + 1] = o, 0
                    o += 2
                    f += 1
                s += 1
            t += 1
    return o
