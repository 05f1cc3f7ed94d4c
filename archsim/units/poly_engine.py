"""The Poly Engine: triangle setup in exact integers (edge functions, tie rule, plane equations, slopes).

What is modelled: the VGX Poly Engine computes, per triangle, the edge equations, the parameter
values at a start sample and the X and Y slopes (pstech/11, pstech/13). The real unit is a
floating-point SIMD engine whose precision is not published; this model does the setup EXACTLY in
integers from the snapped corners, which is what the paper's Point Sampling rules ask for (section
2.3: vertices not perturbed, inclusion by the exact sample point with a fair tie rule, parameters
from the exact plane equation). The only approximation left in the pipeline is the fixed-point
slope and start value (iter_frac_bits below the parameter LSB), and that is named and bounded.

Conventions. Window coordinates, y up, in subpixel units: S = 2**subpixel_bits per pixel, and pixel
(px, py) samples at its centre (px*S + S/2, py*S + S/2). Samples are half-integers when S == 1, so
edge and plane values at samples are computed in DOUBLED coordinates, X2 = 2x = (2px + 1) * S, which
are integers for every S. Every triangle is oriented counter-clockwise (corners 1 and 2 swapped when
the signed area is negative), so no result depends on the winding. Edge i runs from corner i to
corner i+1 (mod 3):

    E_i(x, y) = A_i x + B_i y + C_i,  A_i = y_i - y_{i+1},  B_i = x_{i+1} - x_i,  C_i = x_i y_{i+1} - x_{i+1} y_i

which is >= 0 inside (the inward normal is (A_i, B_i)). A sample on an edge (E_i == 0) belongs to the
triangle when the edge OWNS its samples (tie_rule):
    top-left:    A > 0, or A == 0 and B < 0   (= the sample nudged by (+eps, -eps**2))
    left-bottom: A > 0, or A == 0 and B > 0   (= the sample nudged by (+eps, +eps**2); llvmpipe's rule)
    bottom-left: B > 0, or B == 0 and A > 0   (= the sample nudged by (+eps**2, +eps))
Being an infinitesimal nudge of the sample in a fixed direction, either rule puts every sample of a
tiling (shared edges AND shared vertices) in exactly one triangle. Both are stored as bias_i: the
sample is inside when 2*E_i(sample) >= bias_i for all i (bias 0: owned, 1: not owned).

Plane equation of parameter p, exact over the doubled area area2 > 0 (d_k = p_k - p_0, etc.):
    Nx = d1*dy2 - d2*dy1,  Ny = d2*dx1 - d1*dx2,  dp/dx = Nx/area2,  dp/dy = Ny/area2 (per subpixel)
    p(x, y) = p_0 + (Nx*(x - x_0) + Ny*(y - y_0)) / area2.

HEADROOM (int64; the config's bounds are checked once per config by _raster_terms, the triangles' per draw
call by check_triangles):
    |x|, |y| < 2**17; every triangle's extent W, H < 2**17 (subpixel units); 0 <= p < 2**24;
    S = 2**s with s = subpixel_bits <= 8; G = iter_frac_bits <= 16; s + G <= 20. (The geometry engine
    clips to the viewport, and the decoder refuses viewports of 2**17 / S pixels or more: 8192 pixels
    with s <= 4, 512 with s = 8, so 2**17 bounds the extent.)
  - corner differences, A, B:         |dx|, |dy|, |A|, |B| < 2**17
  - C = x_i y_j - x_j y_i:           |C| < 2**35
  - E at any |x|, |y| < 2**17:        |A x| + |B y| + |C| < 2**36; doubled (2E at a sample) < 2**37
  - the Area Engine's per-line edge term M = B S + A (X2 - 2x_i) - 2 B y_i (area_engine.edge_walk),
    with X2 a centre inside the triangle's extent: |B S| < 2**25, |A (X2 - 2x_i)| < 2**17 * 2**18,
    |2 B y_i| < 2**35, so |M| < 2**37; its divisor 2 |B| S < 2**26
  - area2 = dx1 dy2 - dx2 dy1:        0 < area2 <= W*H < 2**34 (a triangle has at most half the area
                                      of its bounding box); the denominator 2*area2 < 2**35
  - Nx, Ny = d1 dy2 - d2 dy1:         |N| < 2 * 2**24 * 2**17 = 2**42
  - slope numerator S*N:              < 2**(42+s), so S*N * 2**G < 2**(42+s+G) <= 2**62 because
                                      s + G <= 20: the slope is one rounded division of that by area2
  - value at a covered sample, times 2*area2 (the Area Engine's start values):
        2*p0*area2 + Nx*(X2 - 2x0) + Ny*(Y2 - 2y0)
    a covered sample lies in the triangle's bounding box, so |X2 - 2x0|, |Y2 - 2y0| < 2**18, and
    |2 p0 area2| < 2**59, |Nx (X2 - 2x0)|, |Ny (Y2 - 2y0)| < 2**60: the sum (and every partial sum)
    is < 2**59 + 2**61 < 2**62. The exact value is in [0, 2**24), so its quotient times 2**G < 2**40.
  - iteration start_q + k*slope_q (span_processor): a span of length >= 2 has both ends covered, so
    (length - 1) * |exact per-pixel slope| <= pmax - pmin < 2**24, and k*|slope_q| <= 2**(24+G) + k
    < 2**41; |start_q| < 2**40 + 1. (A single-pixel span never multiplies its slope, which can be as
    large as 2**62 on a sliver.)
  - fraction bits below a parameter's output LSB (colours carry geometry.colour_frac_bits <= 16 of
    them: 255 * 2**16 < 2**24) change none of the above, which bounds the values themselves; the
    iterated value is rounded once, by G + F bits (span_processor.span_value), and its clamp range is
    the corner range rounded by F (setup_triangles).
The start values' numerator times 2**G would not fit: fixedpoint.round_scaled_div_code rounds them
without forming it, which is what keeps them inside int64.

HEADROOM without fixed-point planes (raster.interpolation "llvmpipe": P = 0, the parameters come
from float32 planes, llvmpipe_planes): only the edge items bind, and they hold for |x|, |y| and
every extent < 2**20 (COORD_LIMIT_EDGES; below 4096 pixels at s = 8): |dx|, |dy|, |A|, |B| < 2**20;
|C| < 2**41; 2E at a sample < 2 (2**40 + 2**40 + 2**41) = 2**43; the Area Engine's M: |B S| < 2**28,
|A (X2 - 2x_i)| < 2**20 * 2**21, |2 B y_i| < 2**41, so |M| < 2**43; 2 |B| S < 2**29; area2 < 2**40.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass, field

import numpy as np

from archsim.core.config import RasterConfig
from archsim.core import jit
from archsim.core.fixedpoint import ROUNDING_CODE, Rounding, round_div_fast, round_shift_code
from archsim.core.floats import div_f32
from archsim.core.stats import WorkRecord, counter
from archsim.units.vertex_reorganizer import signed_area2

COORD_LIMIT = 1 << 17  # |x|, |y| and every triangle's extent, in subpixel units (see HEADROOM)
COORD_LIMIT_EDGES = 1 << 20  # the same when no fixed-point plane is set up (raster.interpolation "llvmpipe")
PARAM_LIMIT = 1 << 24  # parameters are in [0, 2**24)
MAX_SUBPIXEL_BITS = 8
MAX_SUBPIXEL_PLUS_ITER_BITS = 20  # s + G, the slope's headroom (see HEADROOM)
MAX_ITER_FRAC_BITS = 16
MAX_PARAM_FRAC_BITS = 16  # a parameter's bits below its output LSB (its value stays below PARAM_LIMIT)
TIE_RULES = ("bottom-left", "top-left", "left-bottom")  # their order is the kernel's tie code
SPAN_DIRECTIONS = ("vertical", "horizontal")


@dataclass
class PolyWork(WorkRecord):
    """The Poly Engine's work in one draw call (or summed over many)."""

    triangles_in: int = counter("triangles", "triangles handed to the poly engine")
    zero_area: int = counter("triangles", "triangles dropped because their snapped corners are collinear")
    triangles_set_up: int = counter("triangles", "triangles whose edge and plane equations were set up")


# What the later stages read per triangle, packed into two int64 arrays so that a kernel takes them as
# two arguments (area_engine.start_value, fragment_path): Setup.triangles (TRIANGLE_ROWS, n), rows
# TRI_X0, TRI_Y0 (corner 0, subpixel units) and TRI_AREA2 (the doubled area); Setup.planes
# (PLANE_ROWS, n, P), per parameter PLANE_V0 (its value at corner 0), PLANE_NX, PLANE_NY (the plane's
# numerators), PLANE_SLOPE (the per-pixel step along a span), PLANE_MIN, PLANE_MAX (the corner range
# in output units: rounded by the parameter's fraction bits, the clamp of its iterated value).
TRI_X0, TRI_Y0, TRI_AREA2 = range(3)
TRIANGLE_ROWS = 3
PLANE_V0, PLANE_NX, PLANE_NY, PLANE_SLOPE, PLANE_MIN, PLANE_MAX = range(6)
PLANE_ROWS = 6
# llvmpipe's float32 planes (raster.interpolation "llvmpipe"): Setup.fplanes (FPLANE_ROWS, n, FATTRS),
# rows a0 (the value at the window origin's pixel centre), dadx, dady (per pixel, y down); attributes
# z, r, g, b, a (colours premultiplied by 1/w when perspective-correct) and FATTR_W, 1/w itself; a
# textured draw call's planes have FATTRS_TEXTURED, the texture coordinates s, t and q after them
# (FATTR_S, premultiplied by 1/w when perspective-correct, whatever the shading).
FPLANE_A0, FPLANE_DADX, FPLANE_DADY = range(3)
FPLANE_ROWS = 3
FATTR_W = 5
FATTRS = 6
FATTR_S = 6
FATTRS_TEXTURED = 9
# The float corners of llvmpipe's setup (Triangles.F): x, y' (down from the window's top), z, 1/w,
# r, g, b, a, and for a textured draw call s, t, q (TEXTURED_CORNER_COLUMNS)
CORNER_COLUMNS = 8
TEXTURED_CORNER_COLUMNS = 11


def coord_limit(cfg_raster: RasterConfig) -> int:
    """|x|, |y| and every extent must stay below this, in subpixel units (HEADROOM): the fixed-point
    planes' bound, or the edges' alone when parameters come from llvmpipe's float planes."""
    return COORD_LIMIT_EDGES if cfg_raster.interpolation == "llvmpipe" else COORD_LIMIT


def _row(block: str, index: int, doc: str) -> property:
    """A read-only attribute that is row `index` of the array attribute `block`."""
    return property(lambda self: getattr(self, block)[index], doc=doc)


@dataclass
class Setup:
    """Set-up triangles, struct of arrays (n = triangles set up, P = parameters); every array int64.

    Corners are oriented counter-clockwise; edge i runs from corner i to corner i+1 (mod 3). The
    per-triangle results are rows of triangles and planes (the TRI_* and PLANE_* layout), read by name
    through the attributes below the fields.
    """

    tri: np.ndarray  # (n,)  index of the triangle in the draw call's input (zero-area ones are absent)
    x: np.ndarray  # (n, 3)  corner x, subpixel units, counter-clockwise
    y: np.ndarray  # (n, 3)  corner y
    a: np.ndarray  # (n, 3)  edge coefficient A_i = y_i - y_{i+1}
    b: np.ndarray  # (n, 3)  edge coefficient B_i = x_{i+1} - x_i
    bias: np.ndarray  # (n, 3) 0 if edge i owns the samples on it, else 1: inside iff 2*E_i(sample) >= bias_i
    triangles: np.ndarray  # (TRIANGLE_ROWS, n) corner 0 and area2
    planes: np.ndarray  # (PLANE_ROWS, n, P) corner 0's values, nx, ny, slope_q, pmin, pmax
    subpixel_bits: int
    tie_rule: str
    span_direction: str
    iter_frac_bits: int
    iter_rounding: str
    frac_bits: np.ndarray  # (P,) int64: each parameter's bits below its output LSB (colours: geometry.colour_frac_bits)
    work: PolyWork = field(default_factory=PolyWork)
    # raster.interpolation "llvmpipe": the float32 planes (FPLANE_ROWS, n, FATTRS) that give every
    # parameter (P is then 0), whether the colours' are perspective-correct, the window height (the
    # planes' y is measured down from its top) and the depth buffer's largest value
    interpolation: str = "fixed"
    fplanes: np.ndarray = field(default_factory=lambda: np.zeros((FPLANE_ROWS, 0, FATTRS), np.float32))
    perspective: bool = False
    window_height: int = 0
    depth_max: int = 0
    # a textured draw call under fixed-point interpolation: each triangle's whole-texel offsets o_u, o_v
    # (n, 2) of its texture planes Nu, Nv, D (texture_corners), the last three parameters
    tex_offsets: np.ndarray | None = None
    # the input's corners (X, Y, V) as setup was given them, for v below (not copies: they must not change)
    source: tuple = ()

    @property
    def n(self) -> int:
        return int(self.tri.shape[0])

    @property
    def n_params(self) -> int:
        return int(self.planes.shape[2])

    # The edge constants and the corner values in the set-up corner order, made when asked: no later
    # stage reads them (the edge walk and the planes need the rest), and not writing them took a fifth
    # of the set-up's time (the bench's draw calls, 97 -> 75 ns a triangle).
    @property
    def c(self) -> np.ndarray:
        """(n, 3) edge constant C_i = x_i y_{i+1} - x_{i+1} y_i."""
        x1, y1 = np.roll(self.x, -1, axis=1), np.roll(self.y, -1, axis=1)
        return self.x * y1 - x1 * self.y

    @property
    def v(self) -> np.ndarray:
        """(n, 3, P) corner parameter values, in the corners' counter-clockwise order (corners 1 and 2
        of a clockwise input triangle swapped)."""
        X, Y, V = self.source
        swapped = signed_area2(X[self.tri], Y[self.tri]) < 0
        order = np.where(swapped[:, None], np.array([0, 2, 1]), np.array([0, 1, 2]))
        return V[self.tri[:, None], order]

    # the packed rows by name: views, not copies
    area2 = _row("triangles", TRI_AREA2, "(n,) doubled area, > 0")
    nx = _row("planes", PLANE_NX, "(n, P) dp/dx = nx / area2 (per subpixel unit)")
    ny = _row("planes", PLANE_NY, "(n, P) dp/dy = ny / area2")
    slope_q = _row("planes", PLANE_SLOPE, "(n, P) per-pixel step along a span, iter_frac_bits below the LSB")
    pmin = _row("planes", PLANE_MIN, "(n, P) smallest corner value, in output units (rounded by frac_bits)")
    pmax = _row("planes", PLANE_MAX, "(n, P) largest corner value, in output units")


@jit.kernel
def check_triangles(X, Y, V, limit):
    """The HEADROOM bounds of every triangle of X, Y, V (coordinates and extents below `limit`, the
    parameters in [0, PARAM_LIMIT)): (0, -1) when all hold, else the first bound broken (1: |x| or |y|,
    2: extent, 3: a parameter) and where; setup runs it before any arithmetic that the bounds protect."""
    P = V.shape[2]
    for t in range(X.shape[0]):
        x0 = min(X[t, 0], X[t, 1], X[t, 2])
        x1 = max(X[t, 0], X[t, 1], X[t, 2])
        y0 = min(Y[t, 0], Y[t, 1], Y[t, 2])
        y1 = max(Y[t, 0], Y[t, 1], Y[t, 2])
        if x0 <= -limit or y0 <= -limit or x1 >= limit or y1 >= limit:
            return 1, t
        if x1 - x0 >= limit or y1 - y0 >= limit:
            return 2, t
        for i in range(3):
            for p in range(P):
                if V[t, i, p] < 0 or V[t, i, p] >= PARAM_LIMIT:
                    return 3, t
    return 0, -1


@jit.kernel
def setup_triangles(X, Y, V, keep, tie, vertical, S, G, code, frac, k0, k1, x, y, a, b, bias, triangles, planes):
    """Set up the triangles keep[k0:k1] (non-zero area; check_triangles passed) of X, Y, V into the
    output arrays at k0 .. k1 - 1 (see Setup; the packed ones by their rows, TRI_* and PLANE_*).
    Parameter p carries frac[p] bits below its output LSB; its corner range is kept in output units,
    R(value / 2**frac[p]) with the output rounding `code`: the exact plane value at a covered sample
    lies between the corner values, and R is monotone, so the rounded value of a covered sample lies
    in that range (the clamp). Triangles are independent: a large draw call's run in chunks side by
    side (setup)."""
    P = V.shape[2]
    area2 = triangles[TRI_AREA2]
    nx, ny, slope_q = planes[PLANE_NX], planes[PLANE_NY], planes[PLANE_SLOPE]
    pmin, pmax = planes[PLANE_MIN], planes[PLANE_MAX]
    for k in range(k0, k1):
        t = keep[k]
        signed = (X[t, 1] - X[t, 0]) * (Y[t, 2] - Y[t, 0]) - (X[t, 2] - X[t, 0]) * (Y[t, 1] - Y[t, 0])
        i1 = 1 if signed > 0 else 2  # counter-clockwise: swap corners 1 and 2 of clockwise triangles
        i2 = 3 - i1
        for i in range(3):
            src = i1 if i == 1 else i2 if i == 2 else 0
            x[k, i] = X[t, src]
            y[k, i] = Y[t, src]
        triangles[TRI_X0, k] = x[k, 0]
        triangles[TRI_Y0, k] = y[k, 0]
        area2[k] = signed if signed > 0 else -signed
        for i in range(3):
            j = (i + 1) % 3
            A = y[k, i] - y[k, j]
            B = x[k, j] - x[k, i]
            a[k, i] = A
            b[k, i] = B
            if tie == 0:  # bottom-left
                owns = B > 0 or (B == 0 and A > 0)
            elif tie == 1:  # top-left
                owns = A > 0 or (A == 0 and B < 0)
            else:  # left-bottom
                owns = A > 0 or (A == 0 and B > 0)
            bias[k, i] = 0 if owns else 1
        dx1 = x[k, 1] - x[k, 0]
        dy1 = y[k, 1] - y[k, 0]
        dx2 = x[k, 2] - x[k, 0]
        dy2 = y[k, 2] - y[k, 0]
        for p in range(P):
            v0, v1, v2 = V[t, 0, p], V[t, i1, p], V[t, i2, p]
            planes[PLANE_V0, k, p] = v0
            d1 = v1 - v0
            d2 = v2 - v0
            nx[k, p] = d1 * dy2 - d2 * dy1
            ny[k, p] = d2 * dx1 - d1 * dx2
            # per-pixel slope along the span: vertical spans step y by -1 pixel, horizontal ones x by +1
            step = -S * ny[k, p] if vertical else S * nx[k, p]
            # |step| 2**G < 2**(42 + s + G) <= 2**62 (HEADROOM): the scaled numerator fits, and with
            # 0 < area2 < 2**35 round_div_fast's bounds hold: its float estimate in place of an int64
            # division wherever the quotient allows (five a triangle: the bench's set-up 1.50 -> 1.15 ms a call)
            slope_q[k, p] = round_div_fast(step * (1 << G), area2[k], code)
            pmin[k, p] = round_shift_code(min(v0, v1, v2), frac[p], code)
            pmax[k, p] = round_shift_code(max(v0, v1, v2), frac[p], code)


@jit.kernel
def llvmpipe_planes(F, keep, swap, perspective, tex_perspective, fplanes, k0, k1):
    """llvmpipe's plane equations (lp_state_setup.c: init_args, calc_coef4) of the triangles keep of
    F (m, 3, CORNER_COLUMNS: x, y' down from the window's top, z, 1/w, r, g, b, a, or
    TEXTURED_CORNER_COLUMNS: then s, t, q; float32) into fplanes (see FPLANE_*; its last axis says how
    many attributes), in float32 with one rounding per operation in llvmpipe's order and no fused
    operation. perspective: the colours' planes are of a/w; tex_perspective: the texture coordinates'.

    llvmpipe sets a triangle up with its corners in the order (v0, v1, v2) when its area (as
    calc_fixed_position computes it) is positive, else (v1, v0, v2) (lp_setup_tri.c triangle_both,
    last-vertex provoking): swap[k] is true for the second. With the pixel centre offset of 0.5
    (GL's half-pixel centres), per triangle
        dxy01 = p0 - p1, dxy20 = p2 - p0, ooa = 1 / (dx01 dy20 - dy01 dx20)
    and per attribute a (premultiplied by its corner's 1/w when perspective, as apply_perspective_corr)
        da01 = a0 - a1, da20 = a2 - a0
        dadx = da01 (dy20 ooa) - da20 (dy01 ooa),  dady = da20 (dx01 ooa) - da01 (dx20 ooa)
        a0' = a0 - (dadx (x0 - 0.5) + dady (y0' - 0.5))
    so that the value at pixel (px, py') is a0' + dadx px + dady py'. z and 1/w are never
    premultiplied (the position is linear). The arithmetic may overflow or divide by zero (a sliver
    whose float area is 0) as llvmpipe's does: the infinities and NaNs then reach the fragments, which
    saturate them (span_processor.llvmpipe_values)."""
    half = np.float32(0.5)
    one = np.float32(1.0)
    for k in range(k0, k1):  # triangles keep[k0:k1]; they are independent (setup runs chunks side by side)
        t = keep[k]
        i0 = 1 if swap[k] else 0
        i1 = 1 - i0
        x0, y0 = F[t, i0, 0], F[t, i0, 1]
        dx01 = x0 - F[t, i1, 0]
        dy01 = y0 - F[t, i1, 1]
        dx20 = F[t, 2, 0] - x0
        dy20 = F[t, 2, 1] - y0
        ooa = div_f32(one, dx01 * dy20 - dy01 * dx20)  # a float32 area of 0 (a sliver): infinities, as llvmpipe's
        dx20o, dy20o = dx20 * ooa, dy20 * ooa
        dx01o, dy01o = dx01 * ooa, dy01 * ooa
        x0c, y0c = x0 - half, y0 - half
        for j in range(fplanes.shape[2]):
            # z, then r, g, b, a, then 1/w, then s, t, q
            col = 2 if j == 0 else (3 if j == FATTR_W else (3 + j if j < FATTR_W else 2 + j))
            a0, a1, a2 = F[t, i0, col], F[t, i1, col], F[t, 2, col]
            if (perspective if j < FATTR_W else tex_perspective) and j != 0 and j != FATTR_W:
                a0, a1, a2 = a0 * F[t, i0, 3], a1 * F[t, i1, 3], a2 * F[t, 2, 3]
            da01 = a0 - a1
            da20 = a2 - a0
            dadx = da01 * dy20o - da20 * dy01o
            dady = da20 * dx01o - da01 * dx20o
            fplanes[FPLANE_A0, k, j] = a0 - (dadx * x0c + dady * y0c)
            fplanes[FPLANE_DADX, k, j] = dadx
            fplanes[FPLANE_DADY, k, j] = dady


def _raster_terms(subpixel_bits: int, cfg: RasterConfig) -> tuple:
    """The HEADROOM assumptions on the config and the subpixel grid (the triangles' own are
    check_triangles'), and the setup's terms of them: (rounding, its ROUNDING_CODE, G, S, the
    coordinate limit, the tie rule's index, whether spans are vertical); checked once per config
    (_checked_terms) rather than at every draw call's setup."""
    if not isinstance(subpixel_bits, (int, np.integer)) or not 0 <= subpixel_bits <= MAX_SUBPIXEL_BITS:
        raise ValueError(f"subpixel_bits must be an integer in 0..{MAX_SUBPIXEL_BITS}, not {subpixel_bits!r}")
    return _checked_terms(int(subpixel_bits), cfg)


@functools.lru_cache(maxsize=16)
def _checked_terms(subpixel_bits: int, cfg: RasterConfig) -> tuple:
    if not 0 <= cfg.iter_frac_bits <= MAX_ITER_FRAC_BITS:
        raise ValueError(f"iter_frac_bits must be in 0..{MAX_ITER_FRAC_BITS} (int64 headroom), "
                         f"not {cfg.iter_frac_bits}")
    if subpixel_bits + cfg.iter_frac_bits > MAX_SUBPIXEL_PLUS_ITER_BITS:
        raise ValueError(f"subpixel_bits + iter_frac_bits must be at most {MAX_SUBPIXEL_PLUS_ITER_BITS} "
                         f"(int64 headroom of the slopes), not {subpixel_bits} + {cfg.iter_frac_bits}")
    if cfg.tie_rule not in TIE_RULES:
        raise ValueError(f"unknown tie_rule {cfg.tie_rule!r}; expected one of {TIE_RULES}")
    if cfg.span_direction not in SPAN_DIRECTIONS:
        raise ValueError(f"unknown span_direction {cfg.span_direction!r}; expected one of {SPAN_DIRECTIONS}")
    rounding = Rounding(cfg.iter_rounding)
    return (rounding, ROUNDING_CODE[rounding], cfg.iter_frac_bits, 1 << subpixel_bits, coord_limit(cfg),
            TIE_RULES.index(cfg.tie_rule), cfg.span_direction == "vertical")


def _raise_bound(status: int, t: int, X, Y, V, limit: int = COORD_LIMIT) -> None:
    """The message for a HEADROOM bound that check_triangles found broken at triangle t."""
    bits = limit.bit_length() - 1
    if status == 1:
        raise ValueError(f"snapped window coordinates must satisfy |x|, |y| < 2**{bits} subpixel units "
                         f"(triangle {t}: x {X[t].tolist()}, y {Y[t].tolist()})")
    if status == 2:
        ext = max(int(np.ptp(X[t])), int(np.ptp(Y[t])))
        raise ValueError(f"triangle {t} spans {ext} subpixel units; the limit is 2**{bits} - 1 "
                         f"(the geometry engine clips to viewports below 2**{bits} subpixel units)")
    raise ValueError(f"parameter values must lie in [0, 2**24), got [{int(V[t].min())}, {int(V[t].max())}] "
                     f"at triangle {t}")


def _int_array(a, name: str) -> np.ndarray:
    if type(a) is np.ndarray and a.dtype == np.int64 and a.flags.c_contiguous:  # (the draw chain's: as it is)
        return a
    a = np.asarray(a)
    if a.size and not np.issubdtype(a.dtype, np.integer):
        raise ValueError(f"{name} must be an integer array (snapped fixed point), not {a.dtype}")
    return np.ascontiguousarray(a, dtype=np.int64)  # one layout: one compiled signature of setup_triangles


def setup(X, Y, V, cfg_raster: RasterConfig, subpixel_bits: int, frac_bits=None, F=None, flat: bool = False,
          window_height: int = 0, depth_bits: int = 24) -> Setup:
    """Set up m triangles: X, Y int64 (m, 3) subpixel corners, V int64 (m, 3, P) corner parameters,
    parameter p with frac_bits[p] bits below its output LSB (default none).

    With cfg_raster.interpolation "llvmpipe" the parameters come from F instead, (m, 3, 8) float32
    corners (vertex_reorganizer.Triangles.F), as llvmpipe_planes; V and frac_bits are then not used
    (no fixed-point plane is set up), flat says the colours are the provoking vertex's (llvmpipe's
    constant interpolation: never perspective-corrected), window_height is the window's height in
    pixels and depth_bits the depth buffer's."""
    X, Y = _int_array(X, "X"), _int_array(Y, "Y")
    if X.ndim != 2 or X.shape[1] != 3 or Y.shape != X.shape:
        raise ValueError(f"X and Y must have shape (m, 3), got {X.shape} and {Y.shape}")
    floats = cfg_raster.interpolation == "llvmpipe"
    if floats:
        F = np.zeros((X.shape[0], 3, CORNER_COLUMNS), np.float32) if F is None and X.shape[0] == 0 else F
        if F is None or np.asarray(F).shape[:2] != X.shape or np.asarray(F).shape[2] not in (
                CORNER_COLUMNS, TEXTURED_CORNER_COLUMNS):
            raise ValueError(f"interpolation 'llvmpipe' needs F of shape {X.shape + (CORNER_COLUMNS,)} (or "
                             f"{TEXTURED_CORNER_COLUMNS} columns, textured) float32 corners")
        F = np.ascontiguousarray(F, dtype=np.float32)
        V, frac_bits = np.zeros(X.shape + (0,), np.int64), None
    V = _int_array(V, "V")
    if V.ndim != 3 or V.shape[:2] != X.shape:
        raise ValueError(f"V must have shape (m, 3, P) with m = {X.shape[0]}, got {V.shape}")
    rounding, code, G, S, limit, rule, vertical = _raster_terms(subpixel_bits, cfg_raster)
    frac = np.zeros(V.shape[2], np.int64) if frac_bits is None else np.asarray(frac_bits, np.int64)
    # (a few values, checked in Python: numpy's two reductions cost a draw call some microseconds more)
    if frac.shape != (V.shape[2],) or not all(0 <= f <= MAX_PARAM_FRAC_BITS for f in frac.tolist()):
        raise ValueError(f"frac_bits must be {V.shape[2]} integers in 0..{MAX_PARAM_FRAC_BITS}, not {frac_bits!r}")
    m = X.shape[0]

    signed2 = signed_area2(X, Y)
    keep = np.flatnonzero(signed2 != 0)
    n, P = keep.shape[0], V.shape[2]
    x, y, a, b, bias = np.empty((5, n, 3), np.int64)  # (five C-ordered views of one block: one allocation)
    triangles = np.empty((TRIANGLE_ROWS, n), np.int64)
    planes = np.empty((PLANE_ROWS, n, P), np.int64)
    status, bad = check_triangles(X, Y, V, limit)
    if status:
        _raise_bound(status, bad, X, Y, V, limit)
    jit.run_split(lambda k0, k1: setup_triangles(X, Y, V, keep, rule, vertical, S, G, code, frac,
                                                 k0, k1, x, y, a, b, bias, triangles, planes), n)
    work = PolyWork(triangles_in=m, zero_area=m - n, triangles_set_up=n)
    out = Setup(tri=keep.astype(np.int64), x=x, y=y, a=a, b=b, bias=bias, triangles=triangles,
                planes=planes, subpixel_bits=int(subpixel_bits), tie_rule=cfg_raster.tie_rule,
                span_direction=cfg_raster.span_direction, iter_frac_bits=G, iter_rounding=rounding.value,
                frac_bits=frac, work=work, source=(X, Y, V))
    if floats:
        out.interpolation, out.window_height, out.depth_max = "llvmpipe", int(window_height), (1 << depth_bits) - 1
        out.perspective = bool(cfg_raster.perspective_correct and not flat)
        attrs = FATTRS_TEXTURED if F.shape[2] == TEXTURED_CORNER_COLUMNS else FATTRS
        out.fplanes = np.empty((FPLANE_ROWS, n, attrs), np.float32)
        # llvmpipe's area, dx01 dy20 - dx20 dy01 in its y-down frame, has signed2's sign (two sign changes:
        # its differences run from corner 1 to 0, and y is flipped): positive keeps the corners' order
        with np.errstate(all="ignore"):  # the float arithmetic is llvmpipe's, infinities and NaNs included
            swap, tex_perspective = signed2[keep] < 0, bool(cfg_raster.perspective_correct)
            jit.run_split(lambda k0, k1: llvmpipe_planes(F, keep, swap, out.perspective, tex_perspective, out.fplanes,
                                                         k0, k1), n)
    return out


def check_matches(setup_: Setup, cfg_raster: RasterConfig, who: str) -> None:
    """A later stage must run with the raster config the triangles were set up with."""
    want = (setup_.tie_rule, setup_.span_direction, setup_.iter_frac_bits, setup_.iter_rounding, setup_.interpolation)
    # (the config's rounding compared as its name first: Rounding's lookup costs a draw call microseconds)
    if (cfg_raster.tie_rule, cfg_raster.span_direction, cfg_raster.iter_frac_bits, cfg_raster.iter_rounding,
            cfg_raster.interpolation) == want:
        return
    got = (cfg_raster.tie_rule, cfg_raster.span_direction, cfg_raster.iter_frac_bits,
           Rounding(cfg_raster.iter_rounding).value, cfg_raster.interpolation)
    if got != want:
        raise ValueError(f"{who}: raster config (tie_rule, span_direction, iter_frac_bits, iter_rounding, "
                         f"interpolation) "
                         f"= {got} differs from the one the triangles were set up with, {want}")


# ------------------------------------------------------------------------------------- texture coordinates
# The fixed-point texture iterator's corner values (raster.interpolation "fixed"; the VGX's precision
# is not published, so both widths are estimates): perspective-correct texture coordinates come from
# three planes linear in window space, Nu = (u - o_u) Q', Nv = (v - o_v) Q' and D = Q', with u, v the
# corner's coordinates in texels (s / q times the level-0 width, t / q times the height), o_u, o_v the
# triangle's whole-texel offsets (the floor of its smallest u and v) and Q' = (q / w) / max over the
# corners of q / w, in (0, 1]. Per fragment u = o_u + Nu / D (span_processor.texture_coordinate).
TEX_D_BITS = 23  # D in units of 2**-23: D <= 2**23 < PARAM_LIMIT (estimate: a 24-bit iterator's range)
TEX_N_BITS = 8  # Nu, Nv in units of 2**-8 texel: a triangle may span up to 2**16 texels (estimate)
TEX_PARAMS = 3  # the planes Nu, Nv, D, after z, r, g, b, a
TEX_OFFSET_LIMIT = 1 << 30  # |u|, |v| in texels at a corner (the offsets' and the fragments' headroom)


def texture_corners(T: np.ndarray, W: np.ndarray, width: int, height: int) -> tuple[np.ndarray, np.ndarray]:
    """The fixed-point texture iterator's corner values of m triangles: T (m, 3, 4) float32 corner
    texture coordinates (s, t, r, q), W (m, 3) float32 corner clip w, the texture's level-0 size.
    Returns (V (m, 3, TEX_PARAMS) int64: Nu, Nv, D; offsets (m, 2) int64: o_u, o_v in texels).

    The Poly Engine's float arithmetic, float32 with one rounding per operation: Q = q / w, Q' = Q /
    max(Q) (a corner with q <= 0, where GL leaves texturing undefined, takes the smallest positive
    Q' code, 1), u = (s / q) width (a power of two: exact), then to fixed point by round-half-even of
    the exact products (u - o_u) Q' 2**TEX_N_BITS and Q' 2**TEX_D_BITS (float32 to integer, as an FPU's
    conversion). ValueError when a corner's u or v reaches TEX_OFFSET_LIMIT texels or a triangle's
    coordinates span 2**(24 - TEX_N_BITS) texels or more (the iterator's range, PARAM_LIMIT)."""
    f32 = np.float32
    s, t, q = T[:, :, 0], T[:, :, 1], T[:, :, 3]
    with np.errstate(all="ignore"):
        Q = q / W
        Qmax = Q.max(axis=1, keepdims=True)
        Qn = np.where(Qmax > 0, Q / Qmax, f32(0)).astype(f32)
        u = (s / q) * f32(width)
        v = (t / q) * f32(height)
    for name, c in (("s", u), ("t", v)):
        if not np.all(np.abs(c) < TEX_OFFSET_LIMIT):
            raise ValueError(f"a triangle's texture coordinate {name} / q reaches {TEX_OFFSET_LIMIT} texels or is "
                             f"not finite; the fixed-point texture iterator takes less (poly_engine.TEX_OFFSET_LIMIT)")
    offsets = np.stack([np.floor(u.min(axis=1)), np.floor(v.min(axis=1))], axis=1).astype(np.int64)
    V = np.empty(T.shape[:2] + (TEX_PARAMS,), np.int64)
    for k, c in enumerate((u, v)):
        rel = (c - offsets[:, k:k + 1].astype(f32)).astype(f32) * Qn  # float32: one rounding each
        V[:, :, k] = np.rint(rel.astype(np.float64) * (1 << TEX_N_BITS)).astype(np.int64)
    V[:, :, 2] = np.maximum(np.rint(Qn.astype(np.float64) * (1 << TEX_D_BITS)).astype(np.int64), 1)
    if V[:, :, :2].max(initial=0) >= PARAM_LIMIT:
        bad = int(np.argmax(V[:, :, :2].max(axis=(1, 2))))
        raise ValueError(f"triangle {bad}'s texture coordinates span 2**{24 - TEX_N_BITS} texels or more, the "
                         f"fixed-point texture iterator's range (poly_engine.TEX_N_BITS)")
    return V, offsets
