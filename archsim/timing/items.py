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

from archsim.core.jit import borrow, helper, helper_copies, kernel
from archsim.timing.chunks import ChunkedTiming, carry_back, preorder
from archsim.timing.fast import visit
from archsim.timing.network import Network, edge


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


@helper
def engine_item(ie, l_sp, k_sp, l_host, svc, split, c, n_early, period, latency, flags, last_leave, ring, acc, early,
                group_busy):
    """fast.visit's rule written out for the image engine item of a span's later fragment (unit ie, its
    parent the span processor item that left at l_sp, whose token took slot k_sp of ie's FIFO, its
    path's root leaving at l_host): childless, so it never stalls, and its start is that token's
    release (written into the slot, which visit's entry of the token would have zeroed first). Returns
    (leave, n_early). draw_chunk's time on Figure
    11's draw calls: a third less with this and the span processor items written out than with a
    visit for each (tests/timing/test_items.py holds them to the sweep); the span's first fragment
    takes the visits (written out too, it made the kernel 5% slower there and the bench no faster)."""
    g = last_leave[ie]
    s = l_sp + latency[ie]
    if g >= s:
        s = g
    elif (flags[ie] & 1) == 0:
        s = edge(s, period[ie])
    leave = s + svc
    last_leave[ie] = leave
    ring[ie, k_sp] = s
    idle_end = max(g, min(l_host, s))
    acc[0, ie] += svc
    acc[2, ie] += idle_end - g
    if g < split:
        early[n_early, 0] = ie
        early[n_early, 1] = g
        early[n_early, 2] = idle_end
        early[n_early, 3] = s
        early[n_early, 4] = s + svc
        early[n_early, 5] = leave
        n_early += 1
    group_busy[c, ie] += svc
    return leave, n_early


# fast.visit at each of draw_chunk's call sites, a copy a site (jit.helper_copies)
(_visit_head, _visit_head_ge, _visit_host, _visit_ge, _visit_vr, _visit_pe, _visit_ae, _visit_sp,
 _visit_ie) = helper_copies(visit, "visit_head", "visit_head_ge", "visit_host", "visit_ge", "visit_vr", "visit_pe",
                            "visit_ae", "visit_sp", "visit_ie")


@kernel
def draw_chunk(ids, heads, vertex_service, ge_service, vr_service, triangle_vertex, pe_service, span_triangle,
               span_length, ae_service, n_ie, sp_service, sp_first_service, engine, ie_service, ie_code, fifo_depth,
               period, latency, flags, last_leave, release, ring, tokens, k_next, split, acc, early, group_end,
               group_busy, group_drain, unit, service, parent):
    """A draw call's (or a batch of calls') items (the module docstring's) solved as they are made, in
    preorder, with no arrays of items: before vertex heads[h, 0] (nondecreasing; the vertex count for
    after the last) the pending commands' host item (heads[h, 1] ticks) and its geometry engine item
    (heads[h, 2]); per vertex j its host item (vertex_service[j]), its geometry engine item, its
    reorganizer item, and per triangle it completes the poly engine item, per span of that the area
    engine item, per fragment of that its span processor and image engine items (fragment f's image
    engine ticks ie_service[ie_code[f]], or ie_service[f] when ie_code is empty). ids: the unit ids of
    the host, geometry engine, reorganizer, poly engine, area engine and the first span processor and
    image engine (topology.Layout).

    Each item goes through fast.visit, the sweep's rule (a span's later fragments through that rule
    written out: the loop's span processor items and engine_item), its parent the item one level up the
    vertex's path, so the timing is fast.sweep's of the chunk's item arrays, exactly: every service
    whole clock periods (aligned), no floors. The carried state, last_leave and release, is updated
    as chunks._chunk_kernel updates it (ring, tokens and k_next are workspace of release's and (U,)
    shapes); the accounts go to acc, early (a row per item at most), group_busy and group_drain as
    sweep keeps them, the groups (group_end: each group's end) by item index, each beginning at a
    pending-commands item or a vertex's host item (a call's first item, as DrawBatch's calls begin).
    unit, service and parent (int32, int64, int32) get the items, for the stepped reference, unless
    they are empty. Every index is read in order (triangle_vertex and span_triangle are
    nondecreasing); returns (items, early items), the items fewer than the chunk's when they are not."""
    # (vertex_service not borrowed: borrowed, the kernel ran 10-15% longer on Figure 11's and the bench's
    # replayed records, builds alternated in one process)
    ids, heads, ge_service, triangle_vertex = borrow(ids), borrow(heads), borrow(ge_service), borrow(triangle_vertex)
    span_triangle, span_length, engine, ie_service = (borrow(span_triangle), borrow(span_length), borrow(engine),
                                                      borrow(ie_service))
    ie_code = borrow(ie_code)
    coded = ie_code.shape[0] > 0
    fifo_depth, period, latency, flags = borrow(fifo_depth), borrow(period), borrow(latency), borrow(flags)
    last_leave, release = borrow(last_leave), borrow(release)
    ring, tokens, k_next = borrow(ring), borrow(tokens), borrow(k_next)
    acc, early, group_end = borrow(acc), borrow(early), borrow(group_end)
    group_busy, group_drain = borrow(group_busy), borrow(group_drain)
    unit, service, parent = borrow(unit), borrow(service), borrow(parent)
    ring[:, :] = release  # the carried token k (oldest first) at slot k, as _chunk_kernel starts
    tokens[:] = 0
    k_next[:] = 0
    host, ge, vr, pe, ae, sp0, ie0 = ids[0], ids[1], ids[2], ids[3], ids[4], ids[5], ids[6]
    m, ns, nh, nv = triangle_vertex.shape[0], span_triangle.shape[0], heads.shape[0], ge_service.shape[0]
    keep = unit.shape[0] > 0
    # each image engine's span processor, looked up per span where a division by n_ie was (the bench's
    # draw calls, replayed: 3-6% less time)
    sp_of = np.empty(last_leave.shape[0] - ie0, np.int64)
    for e in range(sp_of.shape[0]):
        sp_of[e] = sp0 + e // n_ie
    o = n_early = drain = c = 0
    t = s = f = h = 0
    # Each item: (_, its leave, its token's ring slot, _, _, n_early) = visit(unit, floor 0, its parent's
    # leave, the parent's token's slot (-1: a source item), the root's leave, service, hold 0, its
    # children's unit (-1: none), ...); its parent is the last item one level up.
    for j in range(nv + 1):
        while h < nh and heads[h, 0] == j:  # the pending commands: a host item, its childless GE item
            while o >= group_end[c]:  # the groups that ended before item o
                group_drain[c] = drain
                c += 1
            _, l_head, k_head, _, _, n_early = _visit_head(
                host, 0, 0, -1, 0, heads[h, 1], 0, ge, True, split, c, n_early, period, latency, flags, fifo_depth,
                last_leave, ring, tokens, k_next, acc, early, group_busy)
            _, leave, _, _, _, n_early = _visit_head_ge(
                ge, 0, l_head, k_head, l_head, heads[h, 2], 0, -1, True, split, c, n_early, period, latency, flags,
                fifo_depth, last_leave, ring, tokens, k_next, acc, early, group_busy)
            if keep:
                unit[o], service[o], parent[o] = host, heads[h, 1], -1
                unit[o + 1], service[o + 1], parent[o + 1] = ge, heads[h, 2], o
            drain = max(drain, l_head, leave)
            o += 2
            h += 1
        if j == nv:
            break
        while o >= group_end[c]:
            group_drain[c] = drain
            c += 1
        completes = t < m and triangle_vertex[t] == j
        _, l_host, k_host, _, _, n_early = _visit_host(
            host, 0, 0, -1, 0, vertex_service[j], 0, ge, True, split, c, n_early, period, latency, flags, fifo_depth,
            last_leave, ring, tokens, k_next, acc, early, group_busy)
        _, l_ge, k_ge, _, _, n_early = _visit_ge(
            ge, 0, l_host, k_host, l_host, ge_service[j], 0, vr, True, split, c, n_early, period, latency, flags,
            fifo_depth, last_leave, ring, tokens, k_next, acc, early, group_busy)
        _, l_vr, k_vr, _, _, n_early = _visit_vr(
            vr, 0, l_ge, k_ge, l_host, vr_service, 0, pe if completes else -1, True, split, c, n_early, period,
            latency, flags, fifo_depth, last_leave, ring, tokens, k_next, acc, early, group_busy)
        if keep:
            unit[o], service[o], parent[o] = host, vertex_service[j], -1
            unit[o + 1], service[o + 1], parent[o + 1] = ge, ge_service[j], o
            unit[o + 2], service[o + 2], parent[o + 2] = vr, vr_service, o + 1
        drain = max(drain, l_host, l_ge, l_vr)
        i_vr = o + 2
        o += 3
        while t < m and triangle_vertex[t] == j:  # the triangles the vertex completes
            has_spans = s < ns and span_triangle[s] == t
            _, l_pe, k_pe, _, _, n_early = _visit_pe(
                pe, 0, l_vr, k_vr, l_host, pe_service, 0, ae if has_spans else -1, True, split, c, n_early, period,
                latency, flags, fifo_depth, last_leave, ring, tokens, k_next, acc, early, group_busy)
            if keep:
                unit[o], service[o], parent[o] = pe, pe_service, i_vr
            drain = max(drain, l_pe)
            i_pe = o
            o += 1
            while s < ns and span_triangle[s] == t:
                # a span's fragments all go to its first pixel's span processor (its column's, for
                # vertical spans): an item's children are in one unit
                sp = sp_of[engine[f]] if span_length[s] > 0 else -1
                _, l_ae, k_ae, _, _, n_early = _visit_ae(
                    ae, 0, l_pe, k_pe, l_host, ae_service, 0, sp, True, split, c, n_early, period, latency, flags,
                    fifo_depth, last_leave, ring, tokens, k_next, acc, early, group_busy)
                if keep:
                    unit[o], service[o], parent[o] = ae, ae_service, i_pe
                drain = max(drain, l_ae)
                i_ae = o
                o += 1
                length = span_length[s]
                # the first fragment (its span processor item also sets the span up) before the loop
                # over the others: with the first one a branch inside the loop, the kernel took 40%
                # longer on the bench's draw calls (reports/speed-note.md)
                if length > 0:
                    ie = ie0 + engine[f]
                    svc_ie = ie_service[ie_code[f]] if coded else ie_service[f]
                    s_sp, l_sp, k_sp, _, _, n_early = _visit_sp(
                        sp, 0, l_ae, k_ae, l_host, sp_first_service, 0, ie, True, split, c, n_early, period,
                        latency, flags, fifo_depth, last_leave, ring, tokens, k_next, acc, early, group_busy)
                    _, l_ie, _, _, _, n_early = _visit_ie(
                        ie, 0, l_sp, k_sp, l_host, svc_ie, 0, -1, True, split, c, n_early, period, latency,
                        flags, fifo_depth, last_leave, ring, tokens, k_next, acc, early, group_busy)
                    if keep:
                        unit[o], service[o], parent[o] = sp, sp_first_service, i_ae
                        unit[o + 1], service[o + 1], parent[o + 1] = ie, svc_ie, o
                    drain = max(drain, l_sp, l_ie)
                    o += 2
                    f += 1
                sp_stall = 0
                for _ in range(1, length):
                    # visit's rule written out for a later fragment's span processor item (as
                    # engine_item for the image engine's; tests/timing/test_items.py holds them to the
                    # sweep): its parent (the span's item) left before the fragment before started, so
                    # it starts at that one's leave, on the unit's edge and with no idle gap; the unit's
                    # accounts and its release of the span's token wait for the span's end (nothing
                    # reads them before).
                    ie = ie0 + engine[f]
                    svc_ie = ie_service[ie_code[f]] if coded else ie_service[f]
                    g = l_sp
                    l_sp = g + sp_service
                    k_sp = k_next[ie]
                    rounded = True
                    if ring[ie, k_sp] > l_sp:  # the token fifo_depth places earlier must have been released
                        l_sp = ring[ie, k_sp]
                        rounded = (flags[ie] & 2) != 0
                    tokens[ie] += 1
                    k_next[ie] = k_sp + 1 if k_sp + 1 < fifo_depth[ie] else 0
                    if not rounded:
                        l_sp = edge(l_sp, period[sp])
                    sp_stall += l_sp - g - sp_service
                    if g < split:
                        early[n_early, 0] = sp
                        early[n_early, 1] = g
                        early[n_early, 2] = g
                        early[n_early, 3] = g
                        early[n_early, 4] = g + sp_service
                        early[n_early, 5] = l_sp
                        n_early += 1
                    l_ie, n_early = engine_item(ie, l_sp, k_sp, l_host, svc_ie, split, c, n_early, period, latency,
                                                flags, last_leave, ring, acc, early, group_busy)
                    if keep:
                        unit[o], service[o], parent[o] = sp, sp_service, i_ae
                        unit[o + 1], service[o + 1], parent[o + 1] = ie, svc_ie, o
                    drain = max(drain, l_ie)
                    o += 2
                    f += 1
                    s_sp = g
                if length > 1:  # the later fragments' span processor accounts and release, summed
                    last_leave[sp] = l_sp
                    if s_sp > ring[sp, k_ae]:
                        ring[sp, k_ae] = s_sp
                    acc[0, sp] += (length - 1) * sp_service
                    acc[1, sp] += sp_stall
                    group_busy[c, sp] += (length - 1) * sp_service
                    drain = max(drain, l_sp)
                s += 1
            t += 1
    for g in range(c, group_end.shape[0]):
        group_drain[g] = drain
    carry_back(fifo_depth, ring, tokens, release)
    return o, n_early


@kernel
def batch_calls(sent, commands, first_host, first_ge, host_ticks, ge_ticks, triangle_vertex, span_triangle,
                span_length, n_fragments, clipped_at_vertex, call_host, call_ge, ie_service):
    """A batch's calls (or one call's) laid out in its chunk, as draw_chunk makes its items
    (PipelineTiming.draw), and what the chunk needs besides, in one kernel call (a numpy op costs a
    microsecond or more, and a Figure 11 run times about 200 batches): heads (h, 3) for the calls with
    state commands before them, (the call's first vertex, the host's ticks, the geometry engine's
    ticks), the pending commands' (first_host, first_ge) before call 0 and commands[k] commands before
    call k > 0, their ticks host_ticks[commands[k]] and ge_ticks[commands[k]] (the costs' own, for
    every count up to the largest); each call's items' end in the chunk (group_end: its head's two
    items, then 3 a vertex, 1 a triangle, 1 a span, 2 a fragment, after every item of the calls before
    it; the last call's end is the chunk's item count, n_fragments being the spans' lengths summed);
    each vertex's host ticks, its call's call_host (a lit call's vertex sends its normal too), and its
    geometry engine ticks, its call's call_ge (a lit call's vertex is lit), or none when a vertex
    completes a clipped triangle (clipped: their ticks are the caller's); and the largest of the
    heads' and the image engines' ticks (ie_service), for the chunk's bound on the run's time (the
    calls' own ticks are in the caller's bound already: PipelineTiming._draw_ticks' largest).
    triangle_vertex and span_triangle are nondecreasing, so each call's first triangle, span and
    fragment are found by one walk (numpy's searchsorted, left).
    Returns (heads, group_end, host_service, ge_service, clipped, largest)."""
    k = sent.shape[0]
    nh = 0
    for i in range(k):
        if (first_host > 0) if i == 0 else (commands[i] > 0):
            nh += 1
    heads = np.empty((nh, 3), np.int64)
    group_end = np.empty(k, np.int64)
    v0 = t = s = f = h = 0
    for i in range(k):
        while t < triangle_vertex.shape[0] and triangle_vertex[t] < v0:
            t += 1
        while s < span_triangle.shape[0] and span_triangle[s] < t:
            f += span_length[s]
            s += 1
        if i > 0:  # call i's first item is the end of call i - 1's
            group_end[i - 1] = 2 * h + 3 * v0 + t + s + 2 * f
        if i == 0 and first_host > 0:
            heads[h, 0], heads[h, 1], heads[h, 2] = v0, first_host, first_ge
            h += 1
        elif i > 0 and commands[i] > 0:
            heads[h, 0], heads[h, 1], heads[h, 2] = v0, host_ticks[commands[i]], ge_ticks[commands[i]]
            h += 1
        v0 += sent[i]
    # the last call's end: every item (each triangle is completed by a vertex sent)
    group_end[k - 1] = 2 * nh + 3 * v0 + triangle_vertex.shape[0] + span_triangle.shape[0] + 2 * n_fragments
    largest = 0
    for r in range(nh):
        largest = max(largest, heads[r, 1], heads[r, 2])
    for e in range(ie_service.shape[0]):
        largest = max(largest, ie_service[e])
    clipped = False
    for j in range(clipped_at_vertex.shape[0]):
        if clipped_at_vertex[j] != 0:
            clipped = True
            break
    host_service = np.empty(v0, np.int64)
    ge_service = np.empty(0 if clipped else v0, np.int64)
    v = 0
    for i in range(k):
        host_service[v:v + sent[i]] = call_host[i]
        if not clipped:
            ge_service[v:v + sent[i]] = call_ge[i]
        v += sent[i]
    return heads, group_end, host_service, ge_service, clipped, largest


@kernel
def call_rows(group_busy, group_drain, before):
    """Each call's row from its batch's chunk (PipelineTiming.draw; its groups the calls): the ticks it
    added to the end of the work issued before it (its drain, the largest leave of its items and the
    earlier ones', less the call before's; the first call's less `before`, the end before the chunk),
    its busiest unit (the first with the most busy ticks, as numpy's argmax picks) and that unit's
    busy ticks. Returns (ticks, unit, busy), one row a call."""
    k, U = group_busy.shape
    cost, top, busy = np.empty(k, np.int64), np.empty(k, np.int64), np.empty(k, np.int64)
    last = before
    for g in range(k):
        drain = max(group_drain[g], before)
        cost[g] = drain - last
        last = drain
        u = 0
        for v in range(1, U):
            if group_busy[g, v] > group_busy[g, u]:
                u = v
        top[g], busy[g] = u, group_busy[g, u]
    return cost, top, busy


def network_of(recorded: list, chunks: ChunkedTiming) -> Network:
    """Chunks' items (unit, service, parent, ready per chunk, in the order solved) as one network of the
    chunked timing's units, parents made global: the network whose exact timing the chunks computed."""
    sizes = [len(c[0]) for c in recorded]
    offsets = np.concatenate([[0], np.cumsum(sizes)]).astype(np.int64)
    cat = lambda i: np.concatenate([c[i] for c in recorded]).astype(np.int64)  # noqa: E731
    parent = np.concatenate([np.where(c[2] < 0, -1, c[2] + off) for c, off in zip(recorded, offsets)])
    return Network(chunks.unit_names, chunks.parent_unit, chunks.fifo_depth, cat(0), cat(1), parent.astype(np.int64),
                   ready=cat(3), period=chunks.period, latency=chunks.latency)
