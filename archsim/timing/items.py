"""A chunk's items, as the timing network's arrays (network.py's model) in preorder.

Each draw call or operation is one chunk, its items in preorder (each followed by its subtree: a
vertex's host item, its geometry engine item, its reorganizer item, its triangles, each with its
spans, each with its fragments), so that
fast.sweep solves it in one pass (chunks.ChunkedTiming). A draw call's items are written straight into
preorder by one kernel (draw_chunk); operations on boxes of pixels are given level after level
(Level: one unit level's items) and merged into preorder (assemble, chunks.preorder).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from archsim.core.jit import kernel
from archsim.timing.chunks import ChunkedTiming, preorder
from archsim.timing.network import Network


@dataclass
class Level:
    """One unit level's items of a chunk: n items, their unit, service ticks and ready floors (each an
    int for all of them, or an (n,) array) and parent (index into the level above; None for source
    items)."""

    n: int
    unit: int | np.ndarray
    service: int | np.ndarray
    parent: np.ndarray | None
    ready: int | np.ndarray = 0

    @classmethod
    def source(cls, unit, service):
        service = np.asarray(service, np.int64)
        return cls(len(service), unit, service, None)


def assemble(levels: list[Level]):
    """The chunk's item arrays in preorder (chunks.preorder: each item followed by its subtree, so
    that the chunk's timing is one sweep), parents as global indices: (unit, service, parent, ready)."""
    N = sum(lv.n for lv in levels)
    unit, service, parent, ready = (np.empty(N, np.int64) for _ in range(4))
    level_start = np.zeros(len(levels) + 1, np.int64)
    for k, lv in enumerate(levels):  # level after level, each into its slice
        start = level_start[k]
        end = level_start[k + 1] = start + lv.n
        unit[start:end] = lv.unit
        service[start:end] = lv.service
        ready[start:end] = lv.ready
        if lv.parent is None:
            parent[start:end] = -1
        else:
            np.add(lv.parent, level_start[k - 1], out=parent[start:end])
    out = tuple(np.empty(N, np.int64) for _ in range(3))
    ready_out = np.empty(N, np.int64)
    # the same permutation twice (preorder depends on the units and parents only): once for the
    # services, once for the ready floors
    if not (preorder(level_start, unit, service, parent, *out)
            and preorder(level_start, unit, ready, parent, out[0].copy(), ready_out, out[2].copy())):
        raise RuntimeError("timing chunk: a level's parents are not in order")  # pragma: no cover
    return (*out, ready_out)


@kernel
def draw_chunk(ids, heads, vertex_service, ge_service, vr_service, triangle_vertex, pe_service, span_triangle,
               span_length, ae_service, n_ie, sp_service, sp_first_service, engine, ie_service, unit,
               service, parent):
    """A draw call's (or a batch of calls') items straight into preorder (the module docstring's
    items; chunks.preorder's order): before vertex heads[h, 0] (nondecreasing; the vertex count for
    after the last) the pending commands' host item (heads[h, 1] ticks) and its geometry engine item
    (heads[h, 2]); per vertex its host item (vertex_service), its geometry engine item, its
    reorganizer item, and per triangle it completes the poly engine item, per span of that the area
    engine item, per fragment of that its span processor and image engine items (ie_service: each fragment's
    ticks, in span order). Every index is read
    in order (triangle_vertex and span_triangle are nondecreasing); returns the number of items
    written, short if they are not. ids: the unit ids of the host, geometry engine, reorganizer, poly
    engine, area engine and the first span processor and image engine (topology.Layout)."""
    host, ge, vr, pe, ae, sp0, ie0 = ids[0], ids[1], ids[2], ids[3], ids[4], ids[5], ids[6]
    o = 0
    m, ns, nh = triangle_vertex.shape[0], span_triangle.shape[0], heads.shape[0]
    t = s = f = h = 0
    nv = ge_service.shape[0]
    for j in range(nv + 1):
        while h < nh and heads[h, 0] == j:
            unit[o], service[o], parent[o] = host, heads[h, 1], -1
            unit[o + 1], service[o + 1], parent[o + 1] = ge, heads[h, 2], o
            o += 2
            h += 1
        if j == nv:
            break
        unit[o], service[o], parent[o] = host, vertex_service, -1
        unit[o + 1], service[o + 1], parent[o + 1] = ge, ge_service[j], o
        unit[o + 2], service[o + 2], parent[o + 2] = vr, vr_service, o + 1
        v = o + 2
        o += 3
        while t < m and triangle_vertex[t] == j:
            unit[o], service[o], parent[o] = pe, pe_service, v
            tri = o
            o += 1
            while s < ns and span_triangle[s] == t:
                unit[o], service[o], parent[o] = ae, ae_service, tri
                span = o
                o += 1
                # a span's fragments all go to its first pixel's span processor (its column's, for vertical
                # spans): an item's children are in one unit
                sp = sp0 + engine[f] // n_ie
                for k in range(span_length[s]):
                    unit[o], parent[o] = sp, span
                    service[o] = sp_first_service if k == 0 else sp_service  # the first also sets the span up
                    unit[o + 1], service[o + 1] = ie0 + engine[f], ie_service[f]
                    parent[o + 1] = o
                    o += 2
                    f += 1
                s += 1
            t += 1
    return o


def network_of(recorded: list, chunks: ChunkedTiming) -> Network:
    """Chunks' items (unit, service, parent, ready per chunk, in the order solved) as one network of the
    chunked timing's units, parents made global: the network whose exact timing the chunks computed."""
    sizes = [len(c[0]) for c in recorded]
    offsets = np.concatenate([[0], np.cumsum(sizes)]).astype(np.int64)
    cat = lambda i: np.concatenate([c[i] for c in recorded]).astype(np.int64)  # noqa: E731
    parent = np.concatenate([np.where(c[2] < 0, -1, c[2] + off) for c, off in zip(recorded, offsets)])
    return Network(chunks.unit_names, chunks.parent_unit, chunks.fifo_depth, cat(0), cat(1), parent.astype(np.int64),
                   ready=cat(3), period=chunks.period, latency=chunks.latency)
