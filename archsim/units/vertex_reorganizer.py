"""The Vertex Reorganizer: vertices into triangles, and face culling.

What is modeled (pstech/11, pstech/13): the unit between the Geometry Engine and the Poly Engine that
groups a primitive's vertices into triangles (the VGX "tmesh" is a triangle strip) and hands them on.
Vertex order and the provoking vertex (whose colour a flat-shaded triangle takes) follow the OpenGL
1.1 specification, section 2.6.1 and table 2.2:

| primitive      | triangle k of the primitive (0-based vertex indices) | provoking vertex |
|----------------|-------------------------------------------------------|------------------|
| triangles      | (3k, 3k+1, 3k+2)                                      | 3k+2             |
| triangle_strip | (k, k+1, k+2) for even k, (k+1, k, k+2) for odd k      | k+2              |
| triangle_fan   | (0, k+1, k+2)                                         | k+2              |
| quads          | quad q = 4q..4q+3 as (4q, 4q+1, 4q+2), (4q, 4q+2, 4q+3) | 4q+3             |
| quad_strip     | quad q as (2q, 2q+1, 2q+3), (2q, 2q+3, 2q+2)           | 2q+3             |
| polygon        | (0, k+1, k+2) (a convex polygon as a fan)             | 0                |

OpenGL ignores the vertices of an incomplete primitive (a triangle list of 7 vertices draws 2
triangles); so does this unit, and it counts them. Face culling uses the sign of the triangle's
doubled area in snapped window coordinates, an exact integer.

process takes the Geometry Engine's batch of one draw call (its clipped triangles over snapped
vertices) and a frozen snapshot of the state the reorganizer reads, culls, picks each corner's colour
(the vertex's or, flat shaded, the provoking vertex's; front or back by the triangle's facing), and
returns the triangles the Poly Engine sets up, with its work record.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from archsim.core.jit import kernel
from archsim.core.stats import WorkRecord, counter

if TYPE_CHECKING:
    from archsim.units.geometry_engine import WindowBatch


@dataclass
class ReorganizerWork(WorkRecord):
    primitives: int = counter("primitives", "primitives (begin/end pairs and vertex-array draws) received")
    vertices: int = counter("vertices", "vertices received")
    vertices_ignored: int = counter("vertices", "vertices of incomplete primitives, ignored as OpenGL does")
    triangles: int = counter("triangles", "triangles assembled")
    culled: int = counter("triangles", "triangles removed by face culling")


# Mesa 22.3's llvmpipe (configs/gl-mesa.toml) decomposes a primitive into triangles in one of four
# ways, by the path its draw module sends a vertex segment down (llvmpipe_decomposition picks it).
# Corners are in the order llvmpipe sets them up (which its clipper's fan and its planes depend on),
# and the provoking vertex is the last corner (GL's last-vertex convention: the draw module's
# last_vertex_last, lp_setup's !flatshade_first) but in "vbuf_arrays", which is for smooth shading
# only. Per primitive, the two triangles of quad q as
# patterns over its vertices (quads: 4q + (0..3); quad_strip: 2q + (0..3)), in the order drawn:
# - "pipeline": a segment with a vertex outside the view volume goes through the draw module's
#   pipeline (draw_pt_fetch_shade_pipeline_llvm.c llvm_pipeline_generic: clipped -> draw_pipeline_run),
#   which decomposes by draw_decompose_tmp.h (last_vertex_last, quads_flatshade_last false).
# - "vbuf_arrays", "vbuf_arrays_flat": the rest of a draw_arrays or begin/end call goes straight to
#   lp_setup_vbuf.c lp_setup_draw_arrays; its quads, smooth (!uses_constant_interp), go through rect(),
#   which falls back to the triangles (0, 1, 2), (0, 2, 3) (never an axis-aligned rectangle here: the
#   linear rasterizer is off with this config's state); flat, it sets up (0, 1, 3), (1, 2, 3).
# - "vbuf_elements": the rest of a draw_elements call (lp_setup_draw_elements).
# Triangles, strips and fans are GL's order in all four; a polygon is the fan (k+1, k+2, 0) in all
# four. Measured against the installed Mesa: each primitive rendered equals, pixel for pixel, the
# GL_TRIANGLES list of these corners, where GL's order differs (tests/test_mesa_oracle.py
# test_gl_mesa_config_decomposes_primitives_as_llvmpipe).
_LLVMPIPE_QUADS = {
    "pipeline": {"quads": ((0, 1, 3), (1, 2, 3)), "quad_strip": ((2, 0, 3), (0, 1, 3))},
    "vbuf_arrays": {"quads": ((0, 1, 2), (0, 2, 3)), "quad_strip": ((0, 1, 3), (2, 0, 3))},
    "vbuf_arrays_flat": {"quads": ((0, 1, 3), (1, 2, 3)), "quad_strip": ((0, 1, 3), (2, 0, 3))},
    "vbuf_elements": {"quads": ((0, 1, 3), (1, 2, 3)), "quad_strip": ((0, 1, 3), (2, 0, 3))},
}
DECOMPOSITIONS = ("gl", *_LLVMPIPE_QUADS)


@functools.lru_cache(maxsize=256)
def assemble(primitive: str, n: int, decomposition: str = "gl") -> tuple[np.ndarray, np.ndarray, int]:
    """Triangles (m, 3) of vertex indices, their provoking vertices (m,), and the ignored vertex count:
    decomposition "gl" is the table of the module docstring, the others llvmpipe's (_LLVMPIPE_QUADS),
    the same triangles of a primitive in another corner order (and a quad strip's two per quad in
    the other order). Cached (a program's draw calls repeat a few sizes), so the arrays are shared:
    read them only."""
    if decomposition not in DECOMPOSITIONS:
        raise ValueError(f"unknown decomposition {decomposition!r}; expected one of {DECOMPOSITIONS}")
    llvmpipe = decomposition != "gl"
    if primitive == "triangles":
        m = n // 3
        base = 3 * np.arange(m)
        tris = np.stack([base, base + 1, base + 2], axis=1)
        return tris, base + 2, n - 3 * m
    if primitive == "triangle_strip":
        m = max(n - 2, 0)
        k = np.arange(m)
        odd = (k & 1) == 1
        tris = np.stack([np.where(odd, k + 1, k), np.where(odd, k, k + 1), k + 2], axis=1)
        return tris, k + 2, n if n < 3 else 0
    if primitive in ("triangle_fan", "polygon"):
        m = max(n - 2, 0)
        k = np.arange(m)
        tris = np.stack([np.zeros(m, np.int64), k + 1, k + 2], axis=1)
        if primitive == "triangle_fan":
            return tris, k + 2, n if n < 3 else 0
        if llvmpipe:  # the first vertex last: it provokes
            tris = tris[:, [1, 2, 0]]
        return tris, np.zeros(m, np.int64), n if n < 3 else 0
    if primitive in ("quads", "quad_strip"):
        step = 4 if primitive == "quads" else 2
        nq = n // 4 if primitive == "quads" else max((n - 2) // 2, 0)
        used = (step * nq + (4 - step)) if nq else 0
        gl = {"quads": ((0, 1, 2), (0, 2, 3)), "quad_strip": ((0, 1, 3), (0, 3, 2))}[primitive]
        pattern = np.array(_LLVMPIPE_QUADS[decomposition][primitive] if llvmpipe else gl, np.int64)
        q = step * np.arange(nq)
        tris = (q[:, None, None] + pattern[None]).reshape(-1, 3)
        return tris, np.repeat(q + 3, 2), n - used
    raise ValueError(f"unknown primitive {primitive!r}")


# The draw module's vertex segments (draw_pt_vsplit.c, draw_split_tmp.h): a draw_arrays or begin/end
# call of up to 4096 vertices (the llvm middle end's max_vertices, vsplit's max_count_simple for linear
# runs; measured: 1200 and 2400 vertices of quads go as one segment, 4400 as 4096 + 304) and a
# draw_elements call of up to 1024 indices (vsplit SEGMENT_SIZE) is one segment, and the clipper runs
# on a whole segment or none of it. Longer ones split into segments of this many vertices, whole quads
# each (a quad strip's overlapping by 2). Only quads and quad strips need it: the other primitives
# decompose the same way on every path.
LLVMPIPE_SEGMENT = {False: 4096, True: 1024}  # by indexed


def llvmpipe_assemble(primitive: str, n: int, indexed: bool, flat: bool,
                      outside: np.ndarray) -> tuple[np.ndarray, np.ndarray, int]:
    """assemble's answer for one draw call as llvmpipe decomposes it: each vertex segment
    (LLVMPIPE_SEGMENT) with a triangle in `outside` (m,) (the call's triangles in assemble's order, any
    corner outside the view volume: clipping.outcodes) by "pipeline", the others by its draw_arrays or
    draw_elements path ("vbuf_arrays", flat "vbuf_arrays_flat", or "vbuf_elements"; _LLVMPIPE_QUADS).
    Not modeled: Mesa's draw_elements of up to 1024 indices spanning no more rows than indices runs the
    vertex shader, and tests for clipping, on every row from the least index to the greatest, used or
    not; here only the rows the triangles use count."""
    path = "vbuf_elements" if indexed else "vbuf_arrays_flat" if flat else "vbuf_arrays"
    tris, provoking, ignored = assemble(primitive, n, path)
    if primitive not in ("quads", "quad_strip") or not outside.any():
        return tris, provoking, ignored
    pipe = assemble(primitive, n, "pipeline")[0]
    step = 4 if primitive == "quads" else 2
    per_segment = (LLVMPIPE_SEGMENT[indexed] - 4) // step + 1  # whole quads: (seg_max - first) / incr + 1
    quad_out = outside.reshape(-1, 2).any(axis=1)
    segment = np.arange(len(quad_out)) // per_segment
    clipped = np.zeros(int(segment[-1]) + 1, bool)
    clipped[segment[quad_out]] = True
    return np.where(np.repeat(clipped[segment], 2)[:, None], pipe, tris), provoking, ignored


def signed_area2(X: np.ndarray, Y: np.ndarray) -> np.ndarray:
    """Twice the signed area of triangles (m, 3) of integer corners in snapped window units, int64; > 0
    counter-clockwise (the reorganizer's facing, and the Poly Engine's zero-area test).

    Headroom: |X|, |Y| < 2**17 (the geometry engine's output bound), so each product < 2**35; with
    the Poly Engine's widest bound, |x|, |y| < 2**20 (poly_engine.COORD_LIMIT_EDGES), below 2**42.
    (The Poly Engine computes it before it checks that bound: out of it, a value may wrap, as numpy's
    did, and the check then refuses the triangle.)
    """
    X, Y = np.ascontiguousarray(X, np.int64), np.ascontiguousarray(Y, np.int64)
    out = np.empty(X.shape[0], np.int64)
    _signed_area2(X, Y, out)  # (one kernel call: seven numpy passes a draw call before)
    return out


@kernel
def _signed_area2(X, Y, out):
    for t in range(X.shape[0]):
        out[t] = (X[t, 1] - X[t, 0]) * (Y[t, 2] - Y[t, 0]) - (X[t, 2] - X[t, 0]) * (Y[t, 1] - Y[t, 0])


def cull(area2: np.ndarray, front_face: str, cull_enabled: bool, cull_face: str) -> tuple[np.ndarray, np.ndarray]:
    """(keep, front_facing) for triangles with the given signed doubled areas (OpenGL 1.1 section 2.13.1, 3.5.1)."""
    front = area2 > 0 if front_face == "ccw" else area2 < 0
    if not cull_enabled:
        return np.ones(area2.shape, bool), front
    if cull_face == "front_and_back":
        return np.zeros(area2.shape, bool), front
    return (~front if cull_face == "front" else front), front


@dataclass(frozen=True)
class ReorganizerState:
    """What the reorganizer reads of the GL state in one draw call."""

    front_face: str = "ccw"
    cull: bool = False  # GL_CULL_FACE
    cull_face: str = "back"


@dataclass
class Triangles:
    """Triangles for the Poly Engine: snapped corners, corner values and where each left the reorganizer."""

    X: np.ndarray  # (m, 3) int64 subpixel units
    Y: np.ndarray  # (m, 3)
    V: np.ndarray  # (m, 3, 5) int64 corner values: z, r, g, b, a
    vertex: np.ndarray  # (m,) the vertex sent that completes each (nondecreasing), for the timing model
    frac_bits: np.ndarray  # (5,) int64: each value's bits below its output LSB (z none, colours the batch's)
    F: np.ndarray | None = None  # (m, 3, 8) float32 corners x, y', z, 1/w, r, g, b, a (WindowBatch.position32)
    flat: bool = False  # the colours are each triangle's provoking vertex's (flat shading)
    T: np.ndarray | None = None  # texturing on: (m, 3, 4) float32 corner texture coordinates s, t, r, q
    W: np.ndarray | None = None  # texturing on: (m, 3) float32 corner clip w

    @property
    def n(self) -> int:
        return int(self.X.shape[0])


_NO_FACING = np.zeros(0, np.bool_)


@kernel
def corner_values(tris, src, flat, Z, front, back, front_facing, V):
    """The Poly Engine's corner values of the triangles (m, 3) into V (m, 3, 5): each corner's z, and
    its colour (4 values: the corner vertex's, or flat, the triangle's provoking vertex's, of primitive
    triangle src[t]) from front, or from back where front_facing[t] is False (two-sided lighting; an
    empty front_facing: front throughout). One pass, in place of numpy's gathers into V's strided
    columns (about 0.5 ms a pass of 10,000 triangles)."""
    two_sided = front_facing.shape[0] > 0
    for t in range(tris.shape[0]):
        colours = back if two_sided and not front_facing[t] else front
        for k in range(3):
            v = tris[t, k]
            V[t, k, 0] = Z[v]
            row = src[t] if flat else v
            for c in range(4):
                V[t, k, 1 + c] = colours[row, c]


def process(batch: WindowBatch, state: ReorganizerState) -> tuple[Triangles, ReorganizerWork]:
    """One draw call's triangles through the reorganizer: counted, culled, corner values chosen."""
    work = ReorganizerWork(primitives=batch.primitives, vertices=batch.sent, vertices_ignored=batch.ignored,
                           triangles=batch.assembled)
    tris, src = batch.triangles, batch.source
    frac = np.array([0] + [batch.colour_frac_bits] * 4, np.int64)
    if len(tris) == 0:
        empty = np.zeros((0, 3), np.int64)
        return Triangles(empty, empty, np.zeros((0, 3, 5), np.int64), np.zeros(0, np.int64), frac), work
    TX, TY = batch.X[tris], batch.Y[tris]
    keep, front_facing = cull(signed_area2(TX, TY), state.front_face, state.cull, state.cull_face)
    work.culled = int(np.count_nonzero(~keep))
    if work.culled:
        tris, src, front_facing, TX, TY = tris[keep], src[keep], front_facing[keep], TX[keep], TY[keep]
    V = np.empty(tris.shape + (5,), np.int64)
    # flat: the provoking vertex's colour, per primitive triangle; smooth: each corner's own
    def corner(c):  # (rows gathered with np.take: the same arrays as indexing, in a third of the time)
        return np.take(c, src, axis=0)[:, None, :] if batch.flat else np.take(c, tris, axis=0)

    two_sided = batch.back is not None
    corner_values(np.ascontiguousarray(tris), np.ascontiguousarray(src), batch.flat, np.ascontiguousarray(batch.Z),
                  np.ascontiguousarray(batch.front), np.ascontiguousarray(batch.back if two_sided else batch.front),
                  np.ascontiguousarray(front_facing) if two_sided else _NO_FACING, V)
    F = None
    if batch.position32 is not None:  # the same corners and faces in float32, for llvmpipe's setup
        F = np.empty(tris.shape + (8,), np.float32)
        F[:, :, :4] = np.take(batch.position32, tris, axis=0)
        F[:, :, 4:] = corner(batch.front32)
        if batch.back32 is not None:
            F[:, :, 4:] = np.where(front_facing[:, None, None], F[:, :, 4:], corner(batch.back32))
    T = W = None
    if batch.texcoord32 is not None:  # texture coordinates are per vertex, flat shading or not
        T, W = np.take(batch.texcoord32, tris, axis=0), batch.w32[tris]
    return Triangles(TX, TY, V, batch.last[src], frac, F, batch.flat, T, W), work
