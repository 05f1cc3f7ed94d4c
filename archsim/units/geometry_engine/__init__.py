"""The Geometry Engine: transform, lighting, clipping and the window transform with snapping.

What is modeled (pstech/11, pstech/13): the VGX Geometry Engine is 4 identical 32-bit floating-point
datapaths under one microsequencer, up to 4 vertices at once. Per vertex it applies a 4x4 matrix
transform, a 3x3 normal transform, lighting with up to 8 lights, clipping to the 6 planes of the view
volume with trivial accept/reject, and outputs 8-bit R, G, B, A. Vertices leave it on an 8x8 subpixel
grid (pstech/20: 3 fraction bits in x and y; `geometry.subpixel_bits` in the config). The microcode's
operation order was never published, so this model fixes its own, documented below, and every result
is bit-reproducible: the SIMD width only matters to the timing model, not to the values.

Lighting is OpenGL 1.x's fixed-function lighting, exactly as the GL 1.x specification (section 2.13.1)
defines it; the matrix helpers are glTranslate/glRotate/glScale/glOrtho/glFrustum and the paper's
appendix functions window, subpixmap (appendix A) and genwindow (appendix B).

Conventions. Matrices are float32 4x4 arrays M acting on column vectors (clip = M v); OpenGL's
column-major 16 numbers m are M = np.array(m, float32).reshape(4, 4).T, and the paper's IRIS GL
matrix[i][j] (row vectors) is M[j][i]. Vertices are (n, 4) float32 (x, y, z, w); normals (n, 3).

Arithmetic: float32, one rounding per operation, in a fixed order. No BLAS (no @, dot, matmul,
einsum) and no fused multiply-add anywhere on the data path: numpy's float32 ufuncs round every add,
multiply, divide and sqrt to float32 (IEEE, correctly rounded, never fused), and the clipping kernel
uses float32 scalars only (numba does not contract a*b + c into an FMA without fastmath). Orders:
- dot4(a, b) = ((a0*b0 + a1*b1) + a2*b2) + a3*b3; dot3(a, b) = (a0*b0 + a1*b1) + a2*b2.
- mat_mul: C[i, j] = dot4(A[i, :], B[:, j]).  transform: out_i = dot4(M[i, :], v).
- normalize(v) = (v0 / s, v1 / s, v2 / s) with s = sqrt(dot3(v, v)): a true division per component,
  no reciprocal; a zero vector stays zero.
- normal_matrix: the cofactor matrix of the upper-left 3x3 A (each cofactor one difference of two
  products, e.g. C00 = a11*a22 - a12*a21), det = dot3(A[0, :], C[0, :]), N = C / det (a division per
  entry); N is the inverse transpose of A. det == 0 gives zeros.
- lighting, window transform and clipping: see light_vertices, window_coordinates and clip_triangles.

Which operations use libm (the only ones that could differ between machines):
- rotate_matrix: cos and sin of the angle (math.cos / math.sin, double, rounded to float32).
- light set-up: cos of the spot cutoff (math.cos, double, rounded to float32), once per light.
- the shininess and spot exponents: x**e is evaluated in float64 (numpy's pow: libm or its own SIMD
  code, within 1 ulp of float64) and rounded once to float32. The float32 result is the correctly
  rounded one, and can differ between machines only when x**e lies within a float64 ulp of the
  midpoint between two float32 values.
Everything else is +, -, *, / and sqrt, which IEEE 754 makes identical everywhere.

The window transform rounds window x and y to the subpixel grid and z to depth_bits, ties to even,
exactly (see to_window). Colours leave as unsigned fixed point, 8-bit normalised with geometry.colour_frac_bits below the LSB
(colour_to_fixed).

The package, in the order a draw call's vertices meet it: transform (the matrices, vertex and
normal transforms), lighting, clipping, window (window coordinates, snapping, 8-bit colours). Its
entry, process, takes one draw call's vertex batch as the host sends it and a frozen snapshot of the
GL state it reads (GeometryState) and returns the batch it hands the Vertex Reorganizer (WindowBatch)
and its work record (GeometryWork). The clipper needs the primitive's triangles, so the Geometry
Engine groups the vertices as the reorganizer will (vertex_reorganizer.assemble) and hands the
grouping on with the vertices; with geometry.clipping "llvmpipe", as llvmpipe does, which depends on
whether its draw module clips the call (vertex_reorganizer.llvmpipe_assemble, from the clip outcodes).

Python work is per draw call: everything is vectorised over vertices and triangles; the matrix
transforms are a numba kernel over the vertices (float32 scalars in the documented order), and the
few triangles that need splitting are clipped by one numba kernel (archsim.core.jit) over all of them.
"""

from __future__ import annotations

from collections import OrderedDict
from itertools import accumulate
from dataclasses import dataclass

import numpy as np

from archsim.core import jit
from archsim.core.frozen import hashed_once
from archsim.core.stats import WorkRecord, counter
from archsim.units.geometry_engine.clipping import CLIPPERS, MAX_COORD, clip_triangles, outcodes
from archsim.units.geometry_engine.lighting import (FLT_MAX, Light, LightModel, Material, eye_light_position,
                                                    eye_spot_direction, light_vertices)
from archsim.units.geometry_engine.texgen import TexCoords, eye_plane, texture_coordinates
from archsim.units.geometry_engine.transform import (F32, frustum_matrix, genwindow_matrix, identity, mat_mul,
                                                     normal_matrix, normalize, ortho_matrix, rotate_matrix, row_times,
                                                     scale_matrix, subpixmap_matrix, transform, transform_normals,
                                                     translate_matrix, window_matrix)
from archsim.units.geometry_engine.window import (colour_to_fixed, colour_to_unorm8, fma32, llvmpipe_positions,
                                                 raster_position, to_window, window_coordinates,
                                                 window_coordinates_llvmpipe)
from archsim.units.vertex_reorganizer import LLVMPIPE_SEGMENT, assemble, llvmpipe_assemble

__all__ = ["TexCoords", "eye_plane", "texture_coordinates", "CLIPPERS", "FLT_MAX", "MAX_COORD", "GeometryState", "GeometryWork", "Light", "LightModel", "Lighting", "Material",
           "EyeMemo", "Memo", "VertexBatch", "WindowBatch", "clip_triangles", "colour_to_fixed", "colour_to_unorm8", "eye_light_position",
           "eye_spot_direction", "frustum_matrix", "genwindow_matrix", "identity", "light_vertices", "mat_mul",
           "normal_matrix", "normalize", "ortho_matrix", "outcodes", "process", "raster_position", "rotate_matrix", "scale_matrix",
           "subpixmap_matrix", "to_window", "transform", "transform_normals", "translate_matrix", "window_coordinates",
           "window_coordinates_llvmpipe", "fma32",
           "window_matrix"]


@dataclass
class GeometryWork(WorkRecord):
    """What the Geometry Engine did in a run: vertices, lights evaluated, triangles through the clipper."""

    vertices: int = counter("vertices", "vertices transformed to clip coordinates")
    lit_vertices: int = counter("vertices", "vertices lit (lighting enabled)")
    light_evaluations: int = counter("vertex-lights", "lighting-equation terms evaluated: lit vertices times "
                                     "enabled lights")
    triangles_in: int = counter("triangles", "triangles entering the clipper")
    trivially_accepted: int = counter("triangles", "triangles with all 3 vertices inside all 6 planes")
    trivially_rejected: int = counter("triangles", "triangles with all 3 vertices outside one plane")
    clipped: int = counter("triangles", "triangles that needed splitting (neither trivially accepted nor rejected)")
    triangles_out: int = counter("triangles", "triangles leaving the clipper (accepted plus clipped pieces)")
    clip_vertices_new: int = counter("vertices", "vertices made by clipping (edge-plane intersections kept)")

    def count_clip(self, counts: dict) -> None:
        """Add the counts dict of one clip_triangles call."""
        self.triangles_in += counts["trivially_accepted"] + counts["trivially_rejected"] + counts["clipped"]
        self.trivially_accepted += counts["trivially_accepted"]
        self.trivially_rejected += counts["trivially_rejected"]
        self.clipped += counts["clipped"]
        self.triangles_out += counts["triangles_out"]
        self.clip_vertices_new += counts["vertices_new"]


@dataclass(frozen=True)
class Lighting:
    """The lighting state of one draw call: the enabled lights in order, the model, both materials."""

    lights: tuple[Light, ...]
    model: LightModel
    front: Material
    back: Material
    normalize: bool  # GL_NORMALIZE
    colour_material: tuple[str, str] | None = None  # glColorMaterial's (face, mode) while enabled, else None

    __hash__ = hashed_once  # (the eye memo's key holds it: a draw call looks it up and keeps it)


@dataclass(frozen=True)
class GeometryState:
    """What the Geometry Engine reads of the GL state in one draw call, frozen when the call is made.
    The matrices are the decoder's float32 (4, 4) arrays, which it replaces and never writes in place."""

    modelview: np.ndarray
    projection: np.ndarray
    lighting: Lighting | None  # None: unlit, the vertex colours pass (clamped to [0, 1])
    flat: bool  # flat shading: each triangle takes its provoking vertex's colour
    viewport: tuple[int, int, int, int]
    depth_range: tuple[float, float]
    subpixel_bits: int
    depth_bits: int
    colour_frac_bits: int = 0  # geometry.colour_frac_bits: the colours' bits below the 8-bit LSB
    window_transform: str = "multiply-add"  # geometry.window_transform (window.WINDOW_TRANSFORMS)
    window_height: int = 0  # the window's height in pixels (the llvmpipe transform measures y down from its top)
    float_attributes: bool = False  # hand on the float32 positions and colours too (raster.interpolation "llvmpipe")
    clipper: str = "archsim"  # geometry.clipping (clipping.CLIPPERS)
    texcoords: TexCoords | None = None  # texturing on: how each vertex's texture coordinates are made; else none are


@dataclass(slots=True)  # (made per draw call: slots make it cheaper to make and read)
class VertexBatch:
    """One draw call's vertices as the host sends them: float64 arrays (the trace's numbers), and
    the indices of draw_elements (every index is a vertex sent) or None (the arrays in order)."""

    primitive: str
    position: np.ndarray  # (k, 4)
    colour: np.ndarray  # (k, 4)
    normal: np.ndarray  # (k, 3)
    indices: np.ndarray | None = None
    texcoord: np.ndarray | None = None  # (k, 4) s, t, r, q the host sent (texturing on), else None
    # merge: the draw calls this batch is made of, in order, as (primitive, vertices sent, array rows,
    # modelview, indexed: draw_elements) each; None for one draw call (primitive, sent, its rows,
    # GeometryState.modelview, indices is not None)
    parts: tuple[tuple[str, int, int, np.ndarray, bool], ...] | None = None
    # merge: each call's lighting where the calls' materials differ (the calls of a batch differ in
    # their modelviews and their materials only); None when every call has GeometryState.lighting
    lightings: tuple[Lighting, ...] | None = None

    @property
    def sent(self) -> int:
        return len(self.position) if self.indices is None else len(self.indices)

    @property
    def primitives(self) -> int:
        """The draw calls in the batch."""
        return 1 if self.parts is None else len(self.parts)


def merge(batches: list[VertexBatch], modelviews: list[np.ndarray],
          lightings: tuple[Lighting, ...] | None = None) -> VertexBatch:
    """Consecutive draw calls under one state but for their modelview matrices (and their materials:
    lightings, each call's, or None where they all have the state's) as one batch, which the
    units give the values and the work of the draw calls one after another: each vertex is
    transformed by its own call's modelview and lit by its own call's material, each triangle set up, rasterised and
    its fragments written in order, so only the Python and numpy overhead of a draw call is shared
    (what a program of many small draw calls pays). Each call's arrays follow the one before; its
    indices (or, for draw_arrays, its vertices in order) are moved past them, and its primitive is
    assembled on its own (_assemble)."""
    pos, col, nrm, idx, parts, rows, sent = [], [], [], [], [], [], []
    for b, m in zip(batches, modelviews):  # (one pass over the calls: a draw call's budget is microseconds)
        n, ix = len(b.position), b.indices
        pos.append(b.position)
        col.append(b.colour)
        nrm.append(b.normal)
        idx.append(_counting(n) if ix is None else ix)
        rows.append(n)
        sent.append(len(idx[-1]))
        parts.append((b.primitive, sent[-1], n, m, ix is not None))
    rows, sent = np.array(rows, np.int64), np.array(sent, np.int64)
    # each call's indices moved past the rows of the calls before
    indices = np.concatenate(idx, dtype=np.int64) + np.repeat(np.cumsum(rows) - rows, sent)
    tex = None if batches[0].texcoord is None else np.concatenate([b.texcoord for b in batches])
    return VertexBatch(batches[0].primitive, np.concatenate(pos), np.concatenate(col), np.concatenate(nrm), indices,
                       tex, tuple(parts), lightings)


_COUNTING = np.arange(0, dtype=np.int64)


def _counting(n: int) -> np.ndarray:
    """0, 1, ..., n - 1 (int64, read-only): a draw_arrays call's vertices in order, as indices."""
    global _COUNTING
    counting = _COUNTING  # (read once: a thread that grows it meanwhile leaves this one its own)
    if len(counting) < n:
        counting = np.arange(max(n, 2 * len(counting)), dtype=np.int64)
        counting.setflags(write=False)
        _COUNTING = counting
    return counting[:n]


def _runs(batch: VertexBatch, cuts: list[int] | None, n: int, modelview: np.ndarray) -> list[list]:
    """[matrix, start, stop] over the n used array rows (ascending; cuts: _assembled's): each run the
    used rows of consecutive draw calls with one modelview (the same array: a push, translate, pop
    between two calls makes a new one), which transform as one."""
    if batch.parts is None:
        return [[modelview, 0, n]]
    return _runs_of(cuts, [part[3] for part in batch.parts])


def _runs_of(cuts: list[int], values: list) -> list[list]:
    """[value, start, stop] over the used array rows of a merged batch (ascending; cuts: each call's
    end among them, _assembled's): each run the used rows of consecutive draw calls with one value
    (the same object), values[k] the k-th call's."""
    runs, start = [], 0
    for v, stop in zip(values, cuts):
        if runs and runs[-1][0] is v:
            runs[-1][2] = stop
        elif stop > start:
            runs.append([v, start, stop])
        start = stop
    return runs


def _by_runs(fn, runs: list[list], rows: np.ndarray) -> np.ndarray:
    """fn(matrix, rows of the run) over each run, in order (per vertex, so the same values as one call
    per draw call)."""
    if len(runs) == 1:
        return fn(runs[0][0], rows)
    return np.concatenate([fn(m, rows[a:b]) for m, a, b in runs])


def _parts(batch: VertexBatch, modelview: np.ndarray | None) -> tuple[tuple[str, int, int, np.ndarray, bool], ...]:
    """The batch's draw calls as VertexBatch.parts lists them (one draw call: its own, with modelview)."""
    return batch.parts or ((batch.primitive, batch.sent, len(batch.position), modelview, batch.indices is not None),)


def _assemble(batch: VertexBatch, outside: np.ndarray | None = None,
              flat: bool = False) -> tuple[np.ndarray, np.ndarray, int]:
    """vertex_reorganizer.assemble over each draw call of the batch, its vertices sent after the ones
    before; with outside (the batch's triangles of that answer with a corner outside the view volume),
    llvmpipe's decomposition of each call instead (vertex_reorganizer.llvmpipe_assemble)."""
    parts = _parts(batch, None)
    if outside is None and len(parts) > 1 and len({part[:2] for part in parts}) == 1:
        # every call the same primitive of as many vertices (a program drawing one shape again and
        # again): its triangles once, moved past each call's vertices
        t, p, i = assemble(parts[0][0], parts[0][1])
        start = parts[0][1] * np.arange(len(parts), dtype=np.int64)
        return ((t[None] + start[:, None, None]).reshape(-1, 3), (p[None] + start[:, None]).reshape(-1),
                i * len(parts))
    tris, provoking, ignored, start, first = [], [], 0, 0, 0
    for primitive, n, _, _, indexed in parts:
        if outside is None:
            t, p, i = assemble(primitive, n)
        else:
            m = len(assemble(primitive, n)[0])
            t, p, i = llvmpipe_assemble(primitive, n, indexed, flat, outside[first:first + m])
            first += m
        tris.append(t + start)
        provoking.append(p + start)
        ignored, start = ignored + i, start + n
    if len(parts) == 1:
        return tris[0], provoking[0], ignored
    return np.concatenate(tris), np.concatenate(provoking), ignored


def _outside(batch: VertexBatch, state: GeometryState, clip: np.ndarray, tris: np.ndarray, used: np.ndarray) -> np.ndarray:
    """Per triangle of _assemble's answer (tris: into the used rows, clip their clip coordinates),
    whether llvmpipe's draw module clips the vertex segment it is in for that corner or another row
    it fetches: a corner outside the view volume (clipping.outcodes), or, for a draw_elements call
    of at most 1024 indices after trimming whose indices (all of the call's) span no more rows than
    there are indices, any row from its least index to its greatest, used or not (draw_pt_vsplit_tmp.h vsplit_primitive:
    run_linear_elts shades and clip-tests them all; measured: 2,542 pixels differed on 12 quad strips
    with an unused row outside in the range, 0 with it counted)."""
    outside = np.any(outcodes(clip)[tris] != 0, axis=1)
    sent = first = 0
    for primitive, n, _, modelview, indexed in _parts(batch, state.modelview):
        triangles, _, ignored = assemble(primitive, n)
        m = len(triangles)
        if indexed and m and n - ignored <= LLVMPIPE_SEGMENT[True]:
            ix = batch.indices[sent:sent + n]
            lo, hi = int(ix.min()), int(ix.max())
            if hi - lo <= n - ignored - 1:  # the fetched range: rows lo..hi, used ones' codes known
                extra = np.setdiff1d(np.arange(lo, hi + 1), used, assume_unique=True)
                if len(extra):
                    pos = np.asarray(batch.position[extra], F32)
                    with np.errstate(over="ignore", invalid="ignore"):
                        far = transform(state.projection, transform(modelview, pos))
                    if np.any(outcodes(far) != 0):
                        outside[first:first + m] = True
        sent, first = sent + n, first + m
    return outside


@dataclass
class WindowBatch:
    """What the Geometry Engine hands the Vertex Reorganizer for one draw call: the clipped triangles
    over snapped window vertices, their colours (8-bit with colour_frac_bits below the LSB), and what the reorganizer and the timing model
    count. Colours are per vertex (smooth shading) or per primitive triangle (flat), front and, with
    two-sided lighting, back."""

    sent: int  # vertices sent
    primitives: int  # the draw calls they came in (VertexBatch.primitives)
    flat: bool  # colours per primitive triangle (flat shading) rather than per vertex
    ignored: int  # vertices of an incomplete primitive (OpenGL ignores them)
    assembled: int  # triangles the primitive makes, before clipping
    lights: int  # lights evaluated per vertex (0 unlit)
    clipped_at_vertex: np.ndarray  # (sent,) clipped triangles completed at each vertex sent
    last: np.ndarray  # (assembled,) the vertex sent that completes each primitive triangle
    triangles: np.ndarray  # (t, 3) int64 indices into X, Y, Z
    source: np.ndarray  # (t,) the primitive triangle each comes from, nondecreasing
    X: np.ndarray | None = None  # (v,) int64 snapped window x, y and z of the vertices the triangles use
    Y: np.ndarray | None = None
    Z: np.ndarray | None = None
    colour_frac_bits: int = 0  # the colours' bits below the 8-bit LSB (colour_to_fixed)
    front: np.ndarray | None = None  # (v, 4) or, flat, (assembled, 4) int64 colours (colour_to_fixed)
    back: np.ndarray | None = None  # the same for back faces (two-sided lighting only)
    # With GeometryState.float_attributes, what llvmpipe's setup reads: the float32 positions (v, 4),
    # x, y' (down from the window's top), z and 1 / w (llvmpipe_positions), and the float32 colours,
    # shaped as front and back, before any rounding to fixed point.
    position32: np.ndarray | None = None
    front32: np.ndarray | None = None
    back32: np.ndarray | None = None
    # texturing on: each vertex's float32 texture coordinates (v, 4: s, t, r, q, clipped as the colours
    # are) and its clip w (v,)
    texcoord32: np.ndarray | None = None
    w32: np.ndarray | None = None


_NONE = np.zeros(0, np.int64)


def _last_corner(tris: np.ndarray) -> np.ndarray:
    """Each triangle's greatest corner index (tris.max(axis=1), which numpy reduces 20 times slower
    along a row of three)."""
    return np.maximum(np.maximum(tris[:, 0], tris[:, 1]), tris[:, 2])


def _compact(refs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The vertices that refs (indices >= 0) use, ascending, and the map from an old index to its place
    among them (-1 for an unused one): np.unique's answer by one scatter, not a sort (_compact_kernel:
    one call, where numpy's five cost a small draw call some 20 microseconds)."""
    refs = np.ascontiguousarray(refs, np.int64).reshape(-1)
    return _compact_kernel(refs, int(refs.max()) + 1)


@jit.kernel
def _compact_kernel(refs, size):
    """_compact's answer for refs (flat, each below size): the marks, then the used indices in order."""
    mark = np.zeros(size, np.bool_)
    for i in range(refs.shape[0]):
        mark[refs[i]] = True
    remap = np.full(size, -1, np.int64)
    k = 0
    for v in range(size):
        if mark[v]:
            remap[v] = k
            k += 1
    used = np.empty(k, np.int64)
    for v in range(size):
        if mark[v]:
            used[remap[v]] = v
    return used, remap


def _rows32(used: np.ndarray, *arrays: np.ndarray) -> list[np.ndarray]:
    """The used rows of each array as float32, rounded to nearest as numpy's conversion: for a float64
    array in C order (the decoder's) one kernel call (_rows32_kernel) in place of a take and a
    conversion; else, or where a finite value overflows float32 (whose error numpy's conversion raises
    in the run's error mode), numpy's."""
    out = []
    for a in arrays:
        if a.dtype == np.float64 and a.ndim == 2 and a.flags.c_contiguous:
            rows = np.empty((used.shape[0], a.shape[1]), F32)
            if a.flags.writeable:  # (one build: the decoder's arrays are read-only, a batch's own are not)
                a = a.view()
                a.setflags(write=False)
            if _rows32_kernel(used, a, rows):
                out.append(rows)
                continue
        out.append(np.ascontiguousarray(np.take(a, used, axis=0), dtype=F32))
    return out


@jit.helper
def row32(a, r, out, k):
    """Row r of the float64 array a into row k of out as float32 (rounded to nearest, as numpy's
    conversion); False if a finite value became infinite there (numpy's conversion would raise)."""
    ok = True
    for j in range(a.shape[1]):
        x = a[r, j]
        y = np.float32(x)
        if np.isinf(y) and not np.isinf(x):
            ok = False
        out[k, j] = y
    return ok


@jit.kernel
def _rows32_kernel(used, a, out):
    """_rows32's gather; False if a finite value became infinite (numpy's conversion would raise)."""
    ok = True
    for k in range(used.shape[0]):
        ok = row32(a, used[k], out, k) and ok
    return ok


def _vertex_stage(used: np.ndarray, batch: VertexBatch, runs: list[list], projection: np.ndarray,
                  normals: bool) -> tuple | None:
    """The used rows of the batch's positions, colours and normals as float32, their eye and clip
    coordinates and, with normals, their eye normals (before GL_NORMALIZE, which is the caller's), in
    one kernel call (_vertex_kernel): the values _rows32, transform by the runs (_runs), the projection
    and _eye_normals give, and the first row whose clip coordinates are not finite (-1 for none). None
    where the kernel does not take the arrays (not C-ordered float64, or the kernels disabled) or a
    finite value overflows float32 (numpy's conversion then raises it: the caller's path); the caller
    then takes those steps one by one. A draw call's dozen kernel and numpy calls before (Figure 11's
    batches: some 40 us of the Geometry Engine's 150-200)."""
    if not jit.enabled():
        return None
    arrays = []
    for a in (batch.position, batch.colour, batch.normal):
        if a.dtype != np.float64 or a.ndim != 2 or not a.flags.c_contiguous:
            return None
        if a.flags.writeable:  # (one build: the decoder's arrays are read-only, a batch's own are not)
            a = a.view()
            a.setflags(write=False)
        arrays.append(a)
    n, k = used.shape[0], len(runs)
    stops = np.empty(k, np.int64)
    mats = np.empty((k, 4, 4), F32)
    nmats = np.empty((k if normals else 0, 3, 3), F32)
    for i, (m, _, stop) in enumerate(runs):
        stops[i] = stop
        mats[i] = m
        if normals:
            try:
                nmats[i] = normal_matrix(m)
            except FloatingPointError:  # (the run's error mode: the steps one by one raise it where they do,
                return None  # after the vertices' own checks, and only when the normals are needed)
    proj = np.empty((4, 4), F32)
    proj[...] = projection
    pos32, col32, eye, clip = (np.empty((n, 4), F32) for _ in range(4))
    nrm32, eye_nrm = np.empty((n, 3), F32), np.empty((n if normals else 0, 3), F32)
    bad = _vertex_kernel(used, *arrays, stops, mats, nmats, proj, normals, pos32, col32, nrm32, eye, clip, eye_nrm)
    if bad == VERTEX_OVERFLOW:
        return None
    return pos32, col32, nrm32, eye, clip, eye_nrm if normals else None, int(bad)


VERTEX_OVERFLOW = -2  # _vertex_kernel's answer for a finite value that float32 cannot hold
# row32 and transform.row_times at each of _vertex_kernel's call sites, a copy a site (jit.helper_copies)
_row32_position, _row32_colour, _row32_normal = jit.helper_copies(row32, "row32_position", "row32_colour", "row32_normal")
_times_modelview, _times_projection, _times_normal_matrix = jit.helper_copies(
    row_times, "times_modelview", "times_projection", "times_normal_matrix")


@jit.kernel
def _vertex_kernel(used, position, colour, normal, stops, mats, nmats, projection, normals, pos32, col32, nrm32, eye,
                   clip, eye_nrm):
    """_vertex_stage's values, vertex by vertex: row used[k] of each array as float32 (numpy's conversion,
    round to nearest), eye[k] = mats[run] pos32[k] and clip[k] = projection eye[k] (transform's order:
    ((m0 v0 + m1 v1) + m2 v2) + m3 v3), and with normals eye_nrm[k] = nmats[run] nrm32[k] (transform_normals'
    order), run the one whose stop (stops, ascending, the last n) is the first above k. Returns the
    first k whose clip coordinates are not all finite, -1 for none, or VERTEX_OVERFLOW at the first
    finite value that becomes infinite in float32 (nothing is then promised of the outputs)."""
    bad = -1
    run = 0
    for k in range(used.shape[0]):
        while k >= stops[run]:
            run += 1
        r = used[k]
        if not (_row32_position(position, r, pos32, k) and _row32_colour(colour, r, col32, k)
                and _row32_normal(normal, r, nrm32, k)):
            return VERTEX_OVERFLOW
        _times_modelview(mats[run], pos32, k, eye)
        _times_projection(projection, eye, k, clip)
        if bad < 0 and not (np.isfinite(clip[k, 0]) and np.isfinite(clip[k, 1]) and np.isfinite(clip[k, 2])
                            and np.isfinite(clip[k, 3])):
            bad = k
        if normals:
            _times_normal_matrix(nmats[run], nrm32, k, eye_nrm)
    return bad


def _eye_normals(normals: np.ndarray, runs: list[list]) -> np.ndarray:
    """The vertices' normals in eye coordinates (each run's normal matrix, _runs), before GL_NORMALIZE:
    what lighting and the sphere map read."""
    return _by_runs(lambda m, rows: transform_normals(normal_matrix(m), rows), runs, normals)


def _light(eye: np.ndarray, colours: np.ndarray, eye_normals: np.ndarray | None, lit: Lighting | None,
           light_runs: list[list] | None = None):
    """Front and back (or None) float32 colours of the vertices: lit (eye_normals: _eye_normals) by
    lit, or by each run's ([lighting, start, stop] over the rows: a merged batch's calls with their own
    materials; None: a call with lighting off), or the vertex colours clamped. A batch's unlit rows'
    back colours are their front ones (the front colours are what a call without back colours shows on
    either face)."""
    if lit is None:
        return np.clip(colours, F32(0), F32(1)), None
    # (a batch's calls' lightings differ from lit in their materials only, or are None: call_lightings)
    if light_runs is not None and any(run is None for run, _, _ in light_runs):
        front = np.clip(colours, F32(0), F32(1))
        back = front.copy() if lit.model.two_side else None
        lit_rows = [np.arange(a, b) for run, a, b in light_runs if run is not None]
        if not lit_rows:  # (the lit calls use no rows: they make no triangle)
            return front, back
        rows = np.concatenate(lit_rows)
        runs, k = [], 0
        for run, a, b in light_runs:
            if run is not None:  # (each lit run's rows after the one before's, among the lit rows)
                runs.append((run.front, run.back, k, k + b - a))
                k += b - a
        f, bk = light_vertices(eye[rows], eye_normals[rows], lit.lights, lit.model, lit.front, lit.back,
                               (*lit.colour_material, colours[rows]) if lit.colour_material else None, tuple(runs))
        front[rows] = f
        if back is not None:
            back[rows] = bk
        return front, back
    runs = None if light_runs is None else tuple((run.front, run.back, a, b) for run, a, b in light_runs)
    return light_vertices(eye, eye_normals, lit.lights, lit.model, lit.front, lit.back,
                          (*lit.colour_material, colours) if lit.colour_material else None, runs)


class Memo:
    """Values kept by key, at most max_bytes of keys and values (_size), the least recently used
    dropped first. A value is a function of its key alone, so a hit gives what making it anew gives;
    its arrays are shared: read them only."""

    def __init__(self, max_bytes: int = 32 << 20):
        self.max_bytes, self.bytes = max_bytes, 0
        self._kept: OrderedDict[tuple, tuple] = OrderedDict()

    def get(self, key: tuple) -> tuple | None:
        """The value kept for the key, or None."""
        value = self._kept.get(key)
        if value is not None:
            self._kept.move_to_end(key)
        return value

    @staticmethod
    def _size(key: tuple, value: tuple) -> int:
        return (sum(a.nbytes for a in value if isinstance(a, np.ndarray))
                + sum(len(k) for k in key if isinstance(k, bytes)))

    def keep(self, key: tuple, value: tuple) -> None:
        size = self._size(key, value)
        if size > self.max_bytes:
            return
        self._kept[key] = value
        self.bytes += size
        while self.bytes > self.max_bytes:
            self.bytes -= self._size(*self._kept.popitem(last=False))


class EyeMemo(Memo):
    """The eye coordinates and colours of the draw calls one machine saw lately, by the bytes they are
    computed from: a scene drawn pass after pass with only its projection changed (the accumulation
    buffer's jittered antialiasing, section 3.3) transforms and lights the same vertices under the
    same modelview and lights every pass. The values are a function of the key alone (float32
    arithmetic in a fixed order), so a repeat reuses them exactly."""

    @staticmethod
    def key(pos32: np.ndarray, col32: np.ndarray, nrm32: np.ndarray, lit: Lighting | None, runs: list[list],
            light_runs: list[list] | None = None) -> tuple:
        """What a draw call's (or a batch's) eye coordinates and colours are computed from (lit and
        light_runs: _light's, the calls' own lighting by rows)."""
        lights = lit if light_runs is None else tuple((run, a, b) for run, a, b in light_runs)
        unlit = lit is None or (light_runs is not None and any(run is None for run, _, _ in light_runs))
        return (pos32.tobytes(), tuple((m.tobytes(), a, b) for m, a, b in runs), lights,
                nrm32.tobytes() if lit is not None else b"", col32.tobytes() if unlit or lit.colour_material else b"")

    @staticmethod
    def _size(key: tuple, value: tuple) -> int:
        runs = key[1]  # (matrix bytes, start, stop) per run
        return Memo._size(key, value) + sum(len(m) for m, _, _ in runs)


def _assembled(batch: VertexBatch, memo: Memo | None) -> tuple:
    """The batch's triangles as the Geometry Engine works on them, and what it reads of their
    grouping: (tris, provoking, ignored, last, used, remap, cuts), tris and provoking into the used
    array rows (ascending: used; remap, an array row's place among them, -1 for an unused one), last
    each triangle's completing vertex sent (_last_corner), cuts the used rows' end of each call of a
    merged batch (None for one call); used and remap None when the primitive makes no triangle.
    Kept in memo by what they are made of: the primitive and the calls' vertex counts and array rows,
    and the indices' bytes (a program draws the same index arrays pass after pass: Figure 11's 198
    batches of draw calls are two, 99 times each; a pass of the bench or of the many small draws, one)."""
    ix, parts = batch.indices, batch.parts
    key = None
    if memo is not None:
        key = (batch.primitive, len(batch.position),
               None if parts is None else tuple((p[0], p[1], p[2]) for p in parts),
               *((None, None, b"") if ix is None else (ix.dtype.str, ix.shape, ix.tobytes())))
        made = memo.get(key)
        if made is not None:
            return made
    tris, provoking, ignored = _assemble(batch)
    last = _last_corner(tris)  # a triangle leaves the reorganizer at its last vertex
    used = remap = cuts = None
    if len(tris):
        if ix is not None:
            tris, provoking = ix[tris], ix[provoking]
        used, remap = _compact(tris)
        tris, provoking = remap[tris], remap[provoking]
        if parts is not None:  # (the calls' row ends summed in Python: np.cumsum of a list of a few cost 5 us)
            cuts = used.searchsorted(list(accumulate(part[2] for part in parts))).tolist()
    made = (tris, provoking, ignored, last, used, remap, cuts)
    if key is not None:
        memo.keep(key, made)
    return made


def process(batch: VertexBatch, state: GeometryState, memo: EyeMemo | None = None,
            assembly: Memo | None = None) -> tuple[WindowBatch, GeometryWork]:
    """One draw call through the Geometry Engine: transform, lighting, clipping, window transform
    (memo: the eye coordinates and colours of earlier draw calls, to reuse and add to; assembly: their
    triangles, _assembled's).

    Every vertex sent (every index of draw_elements) is one vertex through the Geometry Engine, and the
    work counts it so; the model transforms and lights each distinct array vertex once, which gives the
    same values, since the arithmetic is per vertex. Vertices enter as float32 (rounded to nearest, as a
    host's float32 vertex arrays are). ValueError (the decoder adds the trace line) for a vertex that
    transforms to non-finite coordinates."""
    n = batch.sent
    work = GeometryWork()
    tris, provoking, ignored, last, used, remap, cuts = _assembled(batch, assembly)
    lit, lit_sent = state.lighting, n
    if batch.lightings is not None and any(c is None for c in batch.lightings):  # some calls unlit
        lit = next((c for c in batch.lightings if c is not None), None)  # (the lit calls' lights and model)
        lit_sent = sum(part[1] for part, c in zip(batch.parts, batch.lightings) if c is not None)
    out = WindowBatch(sent=n, primitives=batch.primitives, flat=state.flat, ignored=ignored, assembled=len(tris), lights=len(lit.lights) if lit else 0,
                      clipped_at_vertex=np.zeros(n, np.int64), last=last, triangles=np.zeros((0, 3), np.int64),
                      source=_NONE, colour_frac_bits=state.colour_frac_bits)
    # every vertex sent is transformed (and lit, a lit call's), whether or not it completes a triangle
    work.vertices += n
    if lit is not None:
        work.lit_vertices += lit_sent
        work.light_evaluations += lit_sent * len(lit.lights)
    if len(tris) == 0:
        return out, work
    runs = _runs(batch, cuts, len(used), state.modelview)
    tex = state.texcoords
    normalized = lit.normalize if lit is not None else tex is not None and tex.normalize
    fused = _vertex_stage(used, batch, runs, state.projection, lit is not None or (tex is not None and tex.uses_normals))
    if fused is not None:
        pos32, col32, nrm32, eye, clip, eye_nrm, bad = fused
    else:
        pos32, col32, nrm32 = _rows32(used, batch.position, batch.colour, batch.normal)
    light_runs = None if batch.lightings is None or lit is None else _runs_of(cuts, list(batch.lightings))
    key = EyeMemo.key(pos32, col32, nrm32, lit, runs, light_runs) if memo is not None else None
    seen = memo.get(key) if memo is not None else None
    if fused is None:
        with jit.python_floats(over="ignore", invalid="ignore"):  # overflow is reported below
            eye = _by_runs(transform, runs, pos32) if seen is None else seen[0]
            clip = transform(state.projection, eye)
        finite = np.all(np.isfinite(clip), axis=1)
        bad = -1 if finite.all() else int(np.argmax(~finite))
    if bad >= 0:
        raise ValueError(f"vertex {int(used[bad])} transforms to non-finite coordinates (NaN or overflow of float32)")
    if state.clipper == "llvmpipe":  # its decomposition depends on whether its draw module clips the call
        tris_sent, provoking_sent, _ = _assemble(batch, _outside(batch, state, clip, tris, used), state.flat)
        out.last = last = _last_corner(tris_sent)
        if batch.indices is not None:
            tris_sent, provoking_sent = batch.indices[tris_sent], batch.indices[provoking_sent]
        tris, provoking = remap[tris_sent], remap[provoking_sent]
    # eye normals, once, for lighting (unless the memo has the colours) and for the sphere map
    if not ((seen is None and lit is not None) or (tex is not None and tex.uses_normals)):
        eye_nrm = None
    else:
        if fused is None:
            eye_nrm = _eye_normals(nrm32, runs)
        if normalized:  # GL_NORMALIZE by numpy, whichever path: its float32 overflow raises in the run's error mode
            eye_nrm = normalize(eye_nrm)
    if seen is None:
        front, back = _light(eye, col32, eye_nrm, lit, light_runs)
        if memo is not None:
            memo.keep(key, (eye, front, back))
    else:
        front, back = seen[1:]
    if state.flat:
        # The provoking vertex's colour for the whole triangle: after clipping, the pieces of a
        # triangle take the colour of their source triangle's provoking vertex.
        front_p = np.take(front, provoking, axis=0)
        back_p = np.take(back, provoking, axis=0) if back is not None else None
        out.front = colour_to_fixed(front_p, state.colour_frac_bits)
        out.back = colour_to_fixed(back_p, state.colour_frac_bits) if back is not None else None
        if state.float_attributes:
            out.front32, out.back32 = front_p, back_p
    attrs = front if back is None else np.concatenate([front, back], axis=1)
    if tex is not None:  # the texture coordinates are clipped with the colours, after them
        sent_tex = np.asarray(np.take(batch.texcoord, used, axis=0), F32)
        attrs = np.concatenate([attrs, texture_coordinates(sent_tex, pos32, eye, eye_nrm, tex)], axis=1)
    n_in = len(clip)  # (the clipper's new vertices come after these)
    clip2, attrs2, tris2, src, counts = clip_triangles(clip, np.ascontiguousarray(attrs), tris, state.clipper)
    work.count_clip(counts)
    if len(counts["split"]):  # (none clipped: the zeros out was made with; the common case, its numpy steps skipped)
        out.clipped_at_vertex = np.bincount(last[counts["split"]], minlength=n).astype(np.int64)
    if len(tris2) == 0:
        return out, work
    made = None  # which vertices the clipper made (llvmpipe's positions ask), once the rows are final
    if counts["clipped"] or counts["trivially_rejected"]:
        # Only the vertices that surviving triangles use go on (clipping keeps rejected ones in place).
        used, remap = _compact(tris2)
        clip2, attrs2 = np.take(clip2, used, axis=0), np.take(attrs2, used, axis=0)
        tris2, made = remap[tris2], used >= n_in
    xyz = None
    if state.window_transform == "llvmpipe":  # the positions once, for snapping and for llvmpipe's setup
        if state.clipper == "llvmpipe" and made is None:
            made = np.arange(len(clip2)) >= n_in
        positions = llvmpipe_positions(clip2, state.viewport, state.depth_range, state.window_height,
                                       made if state.clipper == "llvmpipe" else None)
        xyz = positions[:3]
        if state.float_attributes:
            out.position32 = positions.T.copy()
    out.X, out.Y, out.Z = to_window(clip2, state.viewport, state.depth_range, state.subpixel_bits, state.depth_bits,
                                    state.window_transform, state.window_height, xyz)
    out.triangles, out.source = tris2, src
    if tex is not None:
        out.texcoord32, out.w32 = np.ascontiguousarray(attrs2[:, -4:]), np.ascontiguousarray(clip2[:, 3])
    if not state.flat:
        out.front = colour_to_fixed(attrs2[:, :4], state.colour_frac_bits)
        out.back = colour_to_fixed(attrs2[:, 4:8], state.colour_frac_bits) if back is not None else None
        if state.float_attributes:
            out.front32 = np.ascontiguousarray(attrs2[:, :4])
            out.back32 = np.ascontiguousarray(attrs2[:, 4:8]) if back is not None else None
    return out, work
