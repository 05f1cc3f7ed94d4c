"""The Geometry Engine's clipper: triangles against the 6 planes of the view volume, trivial accept and
reject, Sutherland-Hodgman for the rest (clip_triangles documents every rounding)."""

from __future__ import annotations

import numpy as np

from archsim.core.jit import kernel
from archsim.units.geometry_engine.transform import F32

# Planes by outcode bit: -w <= x, x <= w, -w <= y, y <= w, -w <= z, z <= w. Plane p's distance is
# d = w + c (p even) or w - c (p odd) with c coordinate p // 2; inside is d >= 0.
# The order each clipper takes them in (geometry.clipping): archsim's is the bits' order; llvmpipe's
# is its draw module's plane table (draw_context.c: x <= w, -w <= x, y <= w, -w <= y, -w <= z, z <= w).
CLIPPERS = ("archsim", "llvmpipe")
_PLANE_ORDER = {"archsim": np.array([0, 1, 2, 3, 4, 5], np.int64), "llvmpipe": np.array([1, 0, 3, 2, 4, 5], np.int64)}
MAX_COORD = 2.0**126  # |coordinates| below this never overflow float32 in the clipper's differences


@kernel
def _clip_kernel(clip, attrs, tris, sel, n_in, order, llvm, masks):
    """Sutherland-Hodgman clipping of the triangles tris[sel] against the 6 planes in `order` (see
    clip_triangles; llvm: llvmpipe's variant, only the planes in masks[j], the triangle's outcodes).

    Returns (new_vertices (v, 4 + k) float32: clip position then attributes, new_tris (t, 3) int64
    indexing the input vertices or n_in + a row of new_vertices, count (len(sel),) triangles per
    clipped triangle). float32 scalars only, so the plain-Python run rounds exactly as the jitted one.
    """
    k = attrs.shape[1]
    nv = 4 + k
    m = sel.shape[0]
    zero = np.float32(0.0)
    new_v = np.empty((m * 9, nv), dtype=np.float32)
    new_t = np.empty((m * 7, 3), dtype=np.int64)
    count = np.zeros(m, dtype=np.int64)
    poly = np.empty((16, nv), dtype=np.float32)
    pidx = np.empty(16, dtype=np.int64)
    nxt = np.empty((16, nv), dtype=np.float32)
    nidx = np.empty(16, dtype=np.int64)
    dist = np.empty(16, dtype=np.float32)
    n_new = 0
    n_tri = 0
    for j in range(m):
        tri = sel[j]
        for c in range(3):
            vi = tris[tri, c]
            for q in range(4):
                poly[c, q] = clip[vi, q]
            for q in range(k):
                poly[c, 4 + q] = attrs[vi, q]
            pidx[c] = vi
        npoly = 3
        for step in range(6):
            p = order[step]
            if llvm and not (masks[j] >> p) & 1:
                continue  # llvmpipe clips against the planes some corner is outside only
            axis = p // 2
            for i in range(npoly):
                if p % 2 == 0:
                    dist[i] = poly[i, 3] + poly[i, axis]
                else:
                    dist[i] = poly[i, 3] - poly[i, axis]
            nout = 0
            for i in range(npoly):
                i2 = i + 1
                if i2 == npoly:
                    i2 = 0
                d0 = dist[i]
                d1 = dist[i2]
                a = -1  # the edge's inside vertex when it crosses the plane strictly
                b = -1
                if d0 >= zero:
                    for q in range(nv):
                        nxt[nout, q] = poly[i, q]
                    nidx[nout] = pidx[i]
                    nout += 1
                    if d1 < zero and (d0 > zero or llvm):  # llvmpipe also cuts at a corner on the plane
                        a = i
                        b = i2
                elif d1 > zero or (llvm and d1 >= zero):
                    a = i2
                    b = i
                if a >= 0:
                    # Interpolate from the end nearer the plane (the inside one on a tie), whichever
                    # way the edge runs: t <= 1/2 keeps the new vertex accurate relative to that end,
                    # and the two triangles sharing an edge make the same vertex.
                    if -dist[b] < dist[a]:
                        a, b = b, a
                    da = dist[a]
                    t = da / (da - dist[b])
                    for q in range(nv):
                        nxt[nout, q] = poly[a, q] + t * (poly[b, q] - poly[a, q])
                    if not llvm:  # on the plane exactly (llvmpipe keeps the coordinate as interpolated)
                        nxt[nout, axis] = -nxt[nout, 3] if p % 2 == 0 else nxt[nout, 3]
                    nidx[nout] = -1
                    nout += 1
            for i in range(nout):
                for q in range(nv):
                    poly[i, q] = nxt[i, q]
                pidx[i] = nidx[i]
            npoly = nout
            if npoly < 3:
                break
        if npoly < 3:
            continue
        # A vertex with w <= 0 left inside all planes is the clip-space origin (up to rounding): the
        # polygon's plane passes through the eye and it covers no area on the screen.
        degenerate = False
        for i in range(npoly):
            if not poly[i, 3] > zero:
                degenerate = True
        if degenerate:
            continue
        for i in range(npoly):
            if pidx[i] < 0:
                for q in range(nv):
                    new_v[n_new, q] = poly[i, q]
                pidx[i] = n_in + n_new
                n_new += 1
        # llvmpipe's fan (draw_pipe_clip.c emit_poly) is the same triangles rotated, (v_i, v_i+1, v_0):
        # the provoking vertex last
        shift = 1 if llvm else 0
        for i in range(1, npoly - 1):
            corners = (pidx[0], pidx[i], pidx[i + 1])
            for c in range(3):
                new_t[n_tri, c] = corners[(c + shift) % 3]
            n_tri += 1
            count[j] += 1
    return new_v[:n_new].copy(), new_t[:n_tri].copy(), count


@kernel
def _codes_kernel(c, max_coord, codes):
    """Per vertex of the (n, 4) float32 clip coordinates c: bit p (p < 6) set when the vertex is
    outside plane p, d = w + c[p // 2] (p even) or w - c[p // 2] (p odd) not >= 0 (NaN is outside),
    bit 6 when a coordinate is not below max_coord in magnitude (NaN and infinities too), bit 7 when
    w is not > 0 (float32 throughout, as numpy's ufuncs compute it)."""
    zero = np.float32(0.0)
    for k in range(c.shape[0]):
        w = c[k, 3]
        code = 0
        for p in range(6):
            d = w + c[k, p // 2] if p % 2 == 0 else w - c[k, p // 2]
            if not d >= zero:
                code |= 1 << p
        if not (abs(c[k, 0]) < max_coord and abs(c[k, 1]) < max_coord and abs(c[k, 2]) < max_coord
                and abs(w) < max_coord):
            code |= 64
        if not w > zero:
            code |= 128
        codes[k] = code


@kernel
def _all_accepted(codes, tris):
    """Whether every triangle's corners have codes 0 (_codes_kernel: inside every plane, valid, w > 0):
    the triangles are then trivially accepted, as they are (clip_triangles' common case, decided in
    one pass over the corners in place of a dozen numpy passes a draw call); -1 if a corner indexes
    no vertex."""
    n = codes.shape[0]
    accepted = 1
    for t in range(tris.shape[0]):
        for c in range(3):
            v = tris[t, c]
            if v < 0 or v >= n:
                return -1
            if codes[v] != 0:
                accepted = 0
    return accepted


def _codes(clip) -> np.ndarray:
    """The outcodes (bits 0-5), the invalid bit (6) and the w <= 0 bit (7) of every vertex, uint8."""
    c = np.ascontiguousarray(clip, dtype=F32)
    codes = np.empty(c.shape[0], np.uint8)
    _codes_kernel(c, F32(MAX_COORD), codes)
    return codes


def outcodes(clip) -> np.ndarray:
    """Per vertex, bit p set when the vertex is outside plane p (or a distance is NaN), uint8."""
    return _codes(clip) & np.uint8(63)


_NO_SPLIT = np.zeros(0, np.int64)


def _accepted_counts(m: int) -> dict:
    """clip_triangles' counts when its m triangles are all trivially accepted."""
    return {"trivially_accepted": m, "trivially_rejected": 0, "clipped": 0, "triangles_out": m,
            "vertices_new": 0, "invalid": 0, "split": _NO_SPLIT}


def clip_triangles(clip, attrs, tris, clipper: str = "archsim"):
    """Clip triangles to the view volume -w <= x, y, z <= w: (clip2, attrs2, tris2, src, counts).

    clip (n, 4) float32 clip coordinates, attrs (n, k) float32 attributes (e.g. front and back RGBA),
    tris (m, 3) int64 vertex indices. Returns the vertices (the n inputs unchanged, then the new ones),
    their attributes, the output triangles tris2 (m2, 3) indexing them, src (m2,) the input triangle
    of each output triangle (output in input order), and counts: trivially_accepted,
    trivially_rejected, clipped, triangles_out, vertices_new (and invalid, a part of trivially_rejected),
    and split: the indices of the clipped input triangles (int64 array; the timing model costs them).

    - Trivially accepted: all 3 vertices inside all 6 planes (and w > 0): passed on unchanged.
    - Trivially rejected: all 3 outside one plane; also triangles with a NaN, infinite or huge
      (>= 2**126) coordinate ("invalid"; the GL leaves them undefined), which are dropped.
    - The rest ("clipped") go through Sutherland-Hodgman against the planes in the order -w<=x, x<=w,
      -w<=y, y<=w, -w<=z, z<=w. Distances d = w + c or w - c (float32); inside is d >= 0. An edge
      between an inside vertex (d > 0) and an outside one (d < 0) makes a vertex; of the edge's two
      ends, a is the one nearer the plane (smaller |d|; the inside one when |d| is equal) and b the
      other: t = d_a / (d_a - d_b) (so 0 < t <= 1/2), P = P_a + t * (P_b - P_a) for all 4 coordinates
      and every attribute (float32, that order: the difference, the product, the sum), then the
      plane's coordinate is set to exactly -w or w. The choice of a does not depend on which way the
      edge runs, so triangles sharing an edge make bit-identical vertices on it, and t <= 1/2 keeps
      the vertex accurate to a few ulps of the nearer end (not of the farther one, which may be
      1e30 away). The convex result is a fan (v0, vi, vi+1) from its first vertex, keeping the
      winding. A result with fewer than 3 vertices, or with a vertex at w <= 0 (possible only when the
      triangle's plane passes through the eye, so it has no area on the screen), gives no triangles.
    - clipper "llvmpipe" is Mesa's draw module (draw_pipe_clip.c do_clip_tri, emit_poly), which
      differs in four ways: planes in its order (x <= w first), only those some corner is outside; an
      edge from a corner exactly on the plane to one outside is cut too (a repeated vertex, whose
      triangles have no area); the plane's coordinate is left as interpolated; and the fan is
      (v_i, v_i+1, v_0), the provoking vertex last. Its rule for t and for the end interpolated from
      (the nearer one, the inside one on a tie) is the one above.
    """
    if clipper not in CLIPPERS:
        raise ValueError(f"clip_triangles: unknown clipper {clipper!r}; expected one of {CLIPPERS}")
    clip = np.ascontiguousarray(clip, dtype=F32)
    n = clip.shape[0]
    if clip.ndim != 2 or clip.shape[1] != 4:
        raise ValueError(f"clip_triangles: expected (n, 4) clip coordinates, got shape {clip.shape}")
    attrs = np.ascontiguousarray(attrs, dtype=F32)
    if attrs.ndim != 2 or attrs.shape[0] != n:
        raise ValueError(f"clip_triangles: expected ({n}, k) attributes, got shape {attrs.shape}")
    tris = np.ascontiguousarray(np.asarray(tris, dtype=np.int64).reshape(-1, 3))
    m = tris.shape[0]
    # per vertex: the six plane bits, then bit 6 for an invalid coordinate and bit 7 for w <= 0, so
    # that one gather per corner decides every triangle
    codes = _codes(clip)
    accepted = _all_accepted(codes, tris)
    if accepted < 0:
        raise ValueError("clip_triangles: a triangle indexes a vertex that does not exist")
    if accepted:  # every triangle trivially accepted: passed on as they are
        return clip, attrs, tris, np.arange(m, dtype=np.int64), _accepted_counts(m)
    c0, c1, c2 = codes[tris[:, 0]], codes[tris[:, 1]], codes[tris[:, 2]]
    valid = ((c0 | c1 | c2) & np.uint8(64)) == 0
    accept = (c0 | c1 | c2) == 0
    reject = ((c0 & c1 & c2 & np.uint8(63)) != 0) | ~valid
    split = ~(accept | reject)
    sel = np.flatnonzero(split).astype(np.int64)
    if len(sel):
        masks = (c0 | c1 | c2)[sel].astype(np.int64)
        new_v, new_t, count = _clip_kernel(clip, attrs, tris, sel, np.int64(n), _PLANE_ORDER[clipper],
                                           clipper == "llvmpipe", masks)
    else:
        new_v = np.empty((0, 4 + attrs.shape[1]), F32)
        new_t = np.empty((0, 3), np.int64)
        count = np.empty(0, np.int64)
    per_tri = accept.astype(np.int64)
    per_tri[sel] = count
    total = int(per_tri.sum())
    start = np.cumsum(per_tri) - per_tri  # first output row of each input triangle
    tris2 = np.empty((total, 3), np.int64)
    tris2[start[accept]] = tris[accept]
    if len(new_t):
        # row r of new_t is piece r - first[j] of clipped triangle j
        first = np.cumsum(count) - count
        owner = np.repeat(np.arange(len(sel)), count)
        rows = start[sel][owner] + (np.arange(len(new_t)) - first[owner])
        tris2[rows] = new_t
    src = np.repeat(np.arange(m, dtype=np.int64), per_tri)
    clip2 = np.concatenate([clip, new_v[:, :4]], axis=0)
    attrs2 = np.concatenate([attrs, new_v[:, 4:]], axis=0)
    counts = {"trivially_accepted": int(accept.sum()), "trivially_rejected": int(reject.sum()),
              "clipped": int(split.sum()), "triangles_out": total, "vertices_new": int(len(new_v)),
              "invalid": int((~valid).sum()), "split": sel}
    return clip2, attrs2, tris2, src, counts
