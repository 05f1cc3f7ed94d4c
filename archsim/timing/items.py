"""A chunk's items, as the timing network's arrays (network.py's model) in preorder.

Each draw call or operation is one chunk, its items in preorder (each followed by its subtree: a
vertex's host item, its geometry engine item, its reorganizer item, its triangles, each with its
spans, each with its fragments), so that
fast.sweep solves it in one pass (chunks.ChunkedTiming). A draw call's items are solved as one kernel
makes them in preorder (draw_chunk, through fast.visit, the sweep's rule for one item), never stored
but for the stepped reference; operations on boxes of pixels are given level after level (Level: one
unit level's items), merged into preorder (assemble, chunks.preorder) and swept.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from archsim.core.jit import borrow, kernel
from archsim.timing.chunks import ChunkedTiming, carry_back, preorder
from archsim.timing.fast import visit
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


# draw_chunk's levels: the items of a vertex's path, the pending commands' two, and what follows an item
HOST, GE, VR, PE, AE, SP, IE, HEAD, HEAD_GE, NEXT, DONE = range(11)


@kernel
def draw_chunk(ids, heads, vertex_service, ge_service, vr_service, triangle_vertex, pe_service, span_triangle,
               span_length, ae_service, n_ie, sp_service, sp_first_service, engine, ie_service, fifo_depth, period,
               latency, flags, last_leave, release, ring, tokens, k_next, split, acc, early, group_end, group_busy,
               group_drain, unit, service, parent):
    """A draw call's (or a batch of calls') items (the module docstring's) solved as they are made, in
    preorder, with no arrays of items: before vertex heads[h, 0] (nondecreasing; the vertex count for
    after the last) the pending commands' host item (heads[h, 1] ticks) and its geometry engine item
    (heads[h, 2]); per vertex its host item (vertex_service), its geometry engine item, its
    reorganizer item, and per triangle it completes the poly engine item, per span of that the area
    engine item, per fragment of that its span processor and image engine items (ie_service: each
    fragment's ticks, in span order). ids: the unit ids of the host, geometry engine, reorganizer,
    poly engine, area engine and the first span processor and image engine (topology.Layout).

    Each item goes through fast.visit, the sweep's rules, its parent the item one level up the
    vertex's path, so the timing is fast.sweep's of the chunk's item arrays, exactly: every service
    whole clock periods (aligned), no floors. The carried state, last_leave and release, is updated
    as chunks._chunk_kernel updates it (ring, tokens and k_next are workspace of release's and (U,)
    shapes); the accounts go to acc, early (a row per item at most), group_busy and group_drain as
    sweep keeps them, the groups (group_end) by item index. unit, service and parent (int32, int64,
    int32) get the items, for the stepped reference, unless they are empty. Every index is read in
    order (triangle_vertex and span_triangle are nondecreasing); returns (items, early items), the
    items fewer than the chunk's when they are not."""
    ids, heads, ge_service, triangle_vertex = borrow(ids), borrow(heads), borrow(ge_service), borrow(triangle_vertex)
    span_triangle, span_length, engine, ie_service = (borrow(span_triangle), borrow(span_length), borrow(engine),
                                                      borrow(ie_service))
    fifo_depth, period, latency, flags = borrow(fifo_depth), borrow(period), borrow(latency), borrow(flags)
    last_leave, release = borrow(last_leave), borrow(release)
    ring, tokens, k_next = borrow(ring), borrow(tokens), borrow(k_next)
    acc, early, group_end = borrow(acc), borrow(early), borrow(group_end)
    group_busy, group_drain = borrow(group_busy), borrow(group_drain)
    unit, service, parent = borrow(unit), borrow(service), borrow(parent)
    ring[:, :] = release  # the carried token k (oldest first) at slot k, as _chunk_kernel starts
    tokens[:] = 0
    k_next[:] = 0
    m, ns, nh, nv = triangle_vertex.shape[0], span_triangle.shape[0], heads.shape[0], ge_service.shape[0]
    keep = unit.shape[0] > 0
    # the path: per level (HOST .. IE) its last item's index, leave and token's ring slot; the host item is
    # the root
    path_item = np.zeros(IE + 1, np.int64)
    path_leave = np.zeros(IE + 1, np.int64)
    path_slot = np.zeros(IE + 1, np.int64)
    o = n_early = drain = c = 0
    j = h = t = s = f = k = span_sp = 0
    level = HEAD if nh > 0 and heads[0, 0] == 0 else (HOST if nv > 0 else DONE)
    # one item an iteration: fast.visit inlined once (numba's IR inlining of several copies fails its own
    # checks of the kernel's variables; a called visit ran at a quarter of the speed)
    while level != DONE:
        while o >= group_end[c]:  # the groups that ended before item o
            group_drain[c] = drain
            c += 1
        # the item: its unit, service, the unit of its children (a token) or -1, its parent's level, and
        # what follows it (the fragments' first: most items are theirs)
        if level == IE:  # the fragment's image engine item
            u, svc, v, up = ids[6] + engine[f], ie_service[f], -1, SP
            f += 1
            k += 1
            after = SP if k < span_length[s] else NEXT
        elif level == SP:  # the first also sets the span up
            u, svc, v, up, after = span_sp, sp_first_service if k == 0 else sp_service, ids[6] + engine[f], AE, IE
        elif level == HEAD:  # the pending commands' host item, its child their childless geometry engine item
            u, svc, v, up, after = ids[0], heads[h, 1], ids[1], -1, HEAD_GE
        elif level == HEAD_GE:
            u, svc, v, up = ids[1], heads[h, 2], -1, HOST
            h += 1
            after = HEAD if h < nh and heads[h, 0] == j else (HOST if j < nv else DONE)
        elif level == HOST:  # a vertex: its host, geometry engine and reorganizer items
            u, svc, v, up, after = ids[0], vertex_service, ids[1], -1, GE
        elif level == GE:
            u, svc, v, up, after = ids[1], ge_service[j], ids[2], HOST, VR
        elif level == VR:
            u, svc, up = ids[2], vr_service, GE
            v, after = (ids[3], PE) if t < m and triangle_vertex[t] == j else (-1, NEXT)
        elif level == PE:  # a triangle the vertex completes
            u, svc, up = ids[3], pe_service, VR
            v, after = (ids[4], AE) if s < ns and span_triangle[s] == t else (-1, NEXT)
        else:  # AE: a span of the triangle; its fragments all go to its first pixel's span processor (its
            # column's, for vertical spans): an item's children are in one unit
            u, svc, up = ids[4], ae_service, PE
            span_sp = ids[5] + engine[f] // n_ie if span_length[s] > 0 else -1
            v, after = (span_sp, SP) if span_sp >= 0 else (-1, NEXT)
            k = 0
        slot = path_slot[up] if up >= 0 else -1
        _, leave, token_slot, _, _, n_early = visit(
            u, 0, path_leave[up] if up >= 0 else 0, slot, path_leave[HOST], svc, 0, v, True, split, c, n_early,
            period, latency, flags, fifo_depth, last_leave, ring, tokens, k_next, acc, early, group_busy)
        if keep:
            unit[o], service[o], parent[o] = u, svc, path_item[up] if up >= 0 else -1
        at = HOST if level == HEAD else (GE if level == HEAD_GE else level)
        path_item[at], path_leave[at], path_slot[at] = o, leave, token_slot
        drain = max(drain, leave)
        o += 1
        if after == NEXT:  # up the path to the next span, triangle or vertex
            if level != PE and level != VR:  # the span is done (its last fragment's, or a span without any)
                s += 1
            if level != VR and s < ns and span_triangle[s] == t:
                after = AE
            else:
                if level != VR:  # the triangle is done
                    t += 1
                if t < m and triangle_vertex[t] == j:
                    after = PE
                else:  # the vertex is done
                    j += 1
                    after = HEAD if h < nh and heads[h, 0] == j else (HOST if j < nv else DONE)
        level = after
    for g in range(c, group_end.shape[0]):
        group_drain[g] = drain
    carry_back(fifo_depth, ring, tokens, release)
    return o, n_early

def network_of(recorded: list, chunks: ChunkedTiming) -> Network:
    """Chunks' items (unit, service, parent, ready per chunk, in the order solved) as one network of the
    chunked timing's units, parents made global: the network whose exact timing the chunks computed."""
    sizes = [len(c[0]) for c in recorded]
    offsets = np.concatenate([[0], np.cumsum(sizes)]).astype(np.int64)
    cat = lambda i: np.concatenate([c[i] for c in recorded]).astype(np.int64)  # noqa: E731
    parent = np.concatenate([np.where(c[2] < 0, -1, c[2] + off) for c, off in zip(recorded, offsets)])
    return Network(chunks.unit_names, chunks.parent_unit, chunks.fifo_depth, cat(0), cat(1), parent.astype(np.int64),
                   ready=cat(3), period=chunks.period, latency=chunks.latency)
