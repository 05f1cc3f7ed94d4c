"""The Span Processors: parameter iteration along each span, and the column interleave.

What is modelled: the VGX has 5 span processors; span processor i owns the screen columns x with
x mod 5 == i (pstech/13) and iterates each vertical span from its top pixel down (SkyWriter tech
report 9). A span's parameters start at the Area Engine's exact start value and add the Poly
Engine's per-pixel slope once per pixel, both with iter_frac_bits below the parameter LSB; the
output is the running value rounded to an integer by iter_rounding, clamped to the triangle's corner
range. A parameter that carries F bits of its own below its output LSB (colours: the Geometry
Engine's geometry.colour_frac_bits) is rounded once, by G + F bits, to its output (8-bit colour). Integer addition is exact, so the k-th pixel's value is start + k*slope, which the kernel
computes directly (bit-identical to stepping).

Error bound (nearest roundings; directed ones double it): start and slope are each within
2**-(G+1) LSB of exact, so the running value at step k is within (k+1) * 2**-(G+1) of the exact
plane value at that pixel's centre, before the output rounding. Since the exact value of a covered
sample lies in [pmin, pmax], a span shorter than 2**G pixels never needs the clamp with a nearest
rounding (the error stays below half an LSB); clamps count where slope precision ran out.

With raster.interpolation "llvmpipe" (configs/gl-mesa.toml) the parameters come instead from
llvmpipe's float32 planes (poly_engine.llvmpipe_planes), evaluated at each pixel centre as Mesa
llvmpipe's fragment shader does (llvmpipe_values): a fused multiply-add per axis (lp_bld_interp.c),
perspective-correct colours divided by the interpolated 1/w, float32 to 8 bits and to z by
round-half-even (lp_bld_conv.c, lp_bld_depth.c). That is a model of Mesa, not of the VGX.

iterate gives a draw call's fragments as a list: the unit on its own, the readable model. What the
machine runs is fragment_path, which hands each fragment to its image engine as it is iterated, with
the same helpers (span_offsets, span_value) and checks (check_spans).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from archsim.units.area_engine import Spans, pixel_value, start_value
from archsim.core.config import RasterConfig
from archsim.core import jit
from archsim.core.jit import borrow, helper, helper_copies, prange
from archsim.core.fixedpoint import (ROUNDING_CODE, Rounding, round_div_fast, round_shift_biased, round_shift_code,
                                     shift_bias)
from archsim.core.floats import div_f32, fma_f32
from archsim.units.poly_engine import (FATTR_S, FATTR_W, FPLANE_A0, FPLANE_DADX, FPLANE_DADY, PLANE_MAX, PLANE_MIN,
                                      PLANE_SLOPE, TEX_D_BITS, TEX_N_BITS, Setup, check_matches)

TEX_FIRST_PARAM = 5  # a textured draw call's fixed-point parameters: z, r, g, b, a, then Nu, Nv, D
from archsim.core.stats import WorkRecord, counter


@dataclass
class SpanWork(WorkRecord):
    """The span processors' work in one draw call (or summed over many), all processors together."""

    spans: int = counter("spans", "spans iterated")
    fragments: int = counter("fragments", "pixels iterated (fragments handed to the image engines)")
    parameter_clamps: int = counter("values", "iterated parameter values clamped to the triangle's corner range "
                                    "(llvmpipe interpolation: saturated to the output's range)")


@dataclass
class SpanProcessorWork(WorkRecord):
    """One span processor's share (its columns x mod n), for load balance across the interleave."""

    spans: int = counter("spans", "spans this span processor iterated (counted at the span's start column)")
    fragments: int = counter("fragments", "fragments this span processor produced")

    def add_counts(self, spans: int, fragments: int) -> None:
        self.spans += int(spans)
        self.fragments += int(fragments)


@dataclass
class Fragments:
    """Fragments in span order, each span in stepping order; every array int64 (nf fragments)."""

    x: np.ndarray  # (nf,) pixel
    y: np.ndarray  # (nf,)
    tri: np.ndarray  # (nf,) the triangle's index in the draw call's input
    values: np.ndarray  # (nf, P) iterated, rounded and clamped parameter values (z, r, g, b, a)
    spans_per_sp: np.ndarray  # (n_span_processors,) spans each span processor iterated
    fragments_per_sp: np.ndarray  # (n_span_processors,) fragments each produced
    work: SpanWork = field(default_factory=SpanWork)

    @property
    def n(self) -> int:
        return int(self.x.shape[0])


# The fixed-point parameters a span processor iterates for an untextured fragment: z, r, g, b, a.
FRAGMENT_PARAMS = 5


@helper
def span_offsets(length):
    """Each span's first fragment index in span order, and the number of fragments."""
    first = np.empty(length.shape[0], np.int64)
    nf = 0
    for s in range(length.shape[0]):
        first[s] = nf
        nf += length[s]
    return first, nf


@helper
def span_rounding(G, frac, code):
    """How span_value rounds each parameter: (P, 4) int64 rows of the shift G + frac[p] (iter_frac_bits
    plus the parameter's own bits) and its fixedpoint.shift_bias (add, neg, odd) under rounding code."""
    out = np.empty((frac.shape[0], 4), np.int64)
    for p in range(frac.shape[0]):
        add, neg, odd = shift_bias(G + frac[p], code)
        out[p, 0] = G + frac[p]
        out[p, 1] = add
        out[p, 2] = neg
        out[p, 3] = odd
    return out


@helper
def rounding_of(rounding, p):
    """Row p of span_rounding as a tuple (shift, add, neg, odd), what span_value takes."""
    return rounding[p, 0], rounding[p, 1], rounding[p, 2], rounding[p, 3]


@helper
def span_value(n, r, lo, hi):
    """A parameter's value at a span's pixel from its iterator n = start + k slope (the k-th pixel):
    R(n / 2**(G + F)), rounded as r = rounding_of(span_rounding(...), p) says (round_shift_biased, the
    same as fixedpoint.round_shift_code), clamped to [lo, hi]; returns (value, 1 if it was clamped
    else 0). Headroom: k |slope| < 2**41 (poly_engine HEADROOM, last item), so n plus the bias (below
    2**32) stays in int64."""
    return clamp_value(round_shift_biased(n, r[0], r[1], r[2], r[3]), lo, hi)


@helper
def clamp_value(v, lo, hi):
    """A parameter's rounded value clamped to its corner range [lo, hi]: (value, 1 if it was clamped
    else 0)."""
    if v < lo:
        return lo, 1
    if v > hi:
        return hi, 1
    return v, 0


@helper
def unclamped(n, d, m, shift, lo, hi):
    """Whether a parameter's values at a span's pixels k = 0..m, (n + k d) >> shift (a rounding by one
    shift, its bias in n), all lie in its clamp range [lo, hi], so that clamp_value changes none: the
    shift is monotone in n and n + k d in k, so the values run from the first pixel's to the last's,
    and those two decide. Headroom: n + m d is the iterator's value at the last pixel, which the
    running sum reaches too (span_value's bound); for a span of one pixel (m 0, whose d may be as
    large as 2**62 and is never stepped) or none, d is not read."""
    first, last = n >> shift, (n + m * d if m > 0 else n) >> shift
    return lo <= first <= hi and lo <= last <= hi


# unclamped for each of the five parameters (jit.helper_copies: one copy a call site of a kernel)
unclamped_z, unclamped_r, unclamped_g, unclamped_b, unclamped_a = helper_copies(
    unclamped, "unclamped_z", "unclamped_r", "unclamped_g", "unclamped_b", "unclamped_a")


@helper
def span_start(t, p, x, y, S, triangles, planes, G, code):
    """What iterating parameter p of triangle t along a span from pixel (x, y) takes: the start value
    (area_engine.start_value), the step (PLANE_SLOPE) and the clamp range (PLANE_MIN, PLANE_MAX)."""
    return (start_value(t, p, x, y, S, triangles, planes, G, code), planes[PLANE_SLOPE, t, p],
            planes[PLANE_MIN, t, p], planes[PLANE_MAX, t, p])


@helper
def llvmpipe_value(fplanes, t, j, fx, fy):
    """Attribute j of triangle t at pixel (fx, fy) (float32, y down): a0 + dadx fx, then + dady fy,
    each a fused multiply-add (llvmpipe's lp_build_fmuladd, fused by this machine's FMA unit)."""
    return fma_f32(fplanes[FPLANE_DADY, t, j], fy, fma_f32(fplanes[FPLANE_DADX, t, j], fx, fplanes[FPLANE_A0, t, j]))


@helper
def unorm_f32(v, scale):
    """A float32 value to an integer in [0, scale] as llvmpipe converts it: round-half-even of the
    float32 product v * scale (lp_build_iround; for colours scale 255, then the packing saturates,
    for depth scale 2**bits - 1 after clamping v to [0, 1]), NaN to 0. Returns (value, 1 if it
    saturated else 0)."""
    q = np.float64(np.float32(v * np.float32(scale)))
    if not q == q:
        return 0, 1
    r = np.rint(q)  # nearest, ties to even: the SSE conversion in its default mode
    if r < 0:
        return 0, 1
    if r > scale:
        return scale, 1
    return np.int64(r), 0


@helper
def llvmpipe_depth(fplanes, t, fx, fy, zmax):
    """z of triangle t at pixel (fx, fy) (float32, y down) in depth units, as llvmpipe's depth test
    takes it: clamped to [0, 1] (NaN to 0) and converted by unorm_f32; returns (z, 1 if clamped)."""
    z = llvmpipe_value(fplanes, t, 0, fx, fy)
    clamped = 0
    if not z > 0:
        clamped = 1 if z != 0 else 0
        z = np.float32(0)
    elif z > 1:
        clamped = 1
        z = np.float32(1)
    v, _ = unorm_f32(z, zmax)
    return v, clamped


@helper
def llvmpipe_w(fplanes, t, fx, fy, perspective):
    """The factor that turns an interpolated a/w into a: 1 / (interpolated 1/w), a float32 division
    (lp_build_rcp), when perspective-correct; else 1."""
    if perspective:
        return div_f32(np.float32(1), llvmpipe_value(fplanes, t, FATTR_W, fx, fy))
    return np.float32(1)


@helper
def llvmpipe_values(fplanes, t, x, y, height, perspective, zmax, values):
    """values[0] = z in depth units, values[1:5] = r, g, b, a in 8 bits, of triangle t at pixel (x, y)
    (y up) from its float32 planes, as llvmpipe's fragment shader and depth test compute them: the
    pixel's row down from the top is height - 1 - y; z by llvmpipe_depth; a perspective-correct colour
    is its interpolated a/w times llvmpipe_w (a product, lp_build_mul), converted by unorm_f32.
    Returns the number of values clamped."""
    fx = np.float32(x)
    fy = np.float32(height - 1 - y)
    values[0], clamps = llvmpipe_depth(fplanes, t, fx, fy, zmax)
    oow = llvmpipe_w(fplanes, t, fx, fy, perspective)
    for c in range(4):
        a = llvmpipe_value(fplanes, t, 1 + c, fx, fy)
        if perspective:
            a = a * oow
        v, clamped = unorm_f32(a, 255)
        values[1 + c] = v
        clamps += clamped
    return clamps


@helper
def llvmpipe_texcoords(fplanes, t, fx, fy, perspective):
    """(s, t) of triangle t at pixel (fx, fy) (float32, y down) as llvmpipe's texture lookup gets them:
    s, t and q each interpolated (times llvmpipe_w when perspective-correct), then s and t times 1 / q
    (GL's projective texture coordinates: the projector lowered to a reciprocal and a product, as
    nir_lower_tex's txp lowering does)."""
    w = llvmpipe_w(fplanes, t, fx, fy, perspective)  # 1 when linear: a product by 1 is exact (no branch)
    s = llvmpipe_value(fplanes, t, FATTR_S, fx, fy) * w
    tt = llvmpipe_value(fplanes, t, FATTR_S + 1, fx, fy) * w
    rq = div_f32(np.float32(1), llvmpipe_value(fplanes, t, FATTR_S + 2, fx, fy) * w)
    return s * rq, tt * rq


def textured_spans_llvmpipe(sx, sy, length, row, fplanes, vertical, height, perspective, tex_perspective, zmax):
    """Every span's fragments in stepping order, for a textured draw call under llvmpipe interpolation:
    x, y, the span of each fragment, z (llvmpipe_depth), the float32 colours (interpolated, times
    llvmpipe_w when perspective; not yet rounded: the texture environment combines them with the
    texel first), the texture coordinates (llvmpipe_texcoords) and their differences across the
    fragment's 2x2 quad of llvmpipe's y-down pixel grid (columns and rows from an even one:
    ds/dx = s(right) - s(left) and ds/dy = s(below) - s(above) along the quad's top row and left
    column, one for the four pixels, as llvmpipe's lp_build_rho takes them), and the number of z
    values clamped. Spans are independent: in chunks side by side, as textured_spans_fixed."""
    first, nf = _fragment_offsets(length)
    x, y, sid, z = (np.empty(nf, np.int64) for _ in range(4))
    colour = np.empty((nf, 4), np.float32)
    st = np.empty((nf, 2), np.float32)
    deriv = np.empty((nf, 4), np.float32)  # ds/dx, ds/dy, dt/dx, dt/dy
    clamps = jit.run_split(lambda a, b: _textured_spans_llvmpipe(
        sx, sy, length, row, fplanes, vertical, height, perspective, tex_perspective, zmax, a, b, first, x, y, sid, z,
        colour, st, deriv), length.shape[0], length)
    return x, y, sid, z, colour, st, deriv, sum(clamps)


def _fragment_offsets(length: np.ndarray) -> tuple[np.ndarray, int]:
    """span_offsets in numpy, for the span walks split into chunks: each span's first fragment index
    and the number of fragments."""
    return np.cumsum(length) - length, int(length.sum())


@jit.kernel
def _textured_spans_llvmpipe(sx, sy, length, row, fplanes, vertical, height, perspective, tex_perspective, zmax, s0,
                             s1, first, x, y, sid, z, colour, st, deriv):
    """textured_spans_llvmpipe's spans s0 .. s1 - 1 into its outputs; returns their clamped z values."""
    fplanes = borrow(fplanes)
    clamps = 0
    for s in range(s0, s1):
        t = row[s]
        i = first[s]
        for k in range(length[s]):
            px = sx[s] if vertical else sx[s] + k
            py = sy[s] - k if vertical else sy[s]
            x[i], y[i], sid[i] = px, py, s
            fx = np.float32(px)
            yd = height - 1 - py
            fy = np.float32(yd)
            z[i], c = llvmpipe_depth(fplanes, t, fx, fy, zmax)
            clamps += c
            oow = llvmpipe_w(fplanes, t, fx, fy, perspective)  # 1 when linear (an exact product)
            for ch in range(4):
                colour[i, ch] = llvmpipe_value(fplanes, t, 1 + ch, fx, fy) * oow
            st[i, 0], st[i, 1] = llvmpipe_texcoords(fplanes, t, fx, fy, tex_perspective)
            qx = np.float32(px - (px & 1))
            qy = np.float32(yd - (yd & 1))
            s00, t00 = llvmpipe_texcoords(fplanes, t, qx, qy, tex_perspective)
            s10, t10 = llvmpipe_texcoords(fplanes, t, qx + np.float32(1), qy, tex_perspective)
            s01, t01 = llvmpipe_texcoords(fplanes, t, qx, qy + np.float32(1), tex_perspective)
            deriv[i, 0], deriv[i, 1] = s10 - s00, s01 - s00
            deriv[i, 2], deriv[i, 3] = t10 - t00, t01 - t00
            i += 1
    return clamps


@jit.kernel(parallel=True, work="length")
def iterate_spans(sx, sy, length, row, start_q, slope_q, pmin, pmax, G, frac, code, vertical, fplanes, floats,
                  height, perspective, zmax):
    """Every span's fragments in stepping order: value_k = R((start_q + k slope_q) / 2**(G + frac[p])),
    clamped; or, floats, llvmpipe_values from the triangles' float32 planes (five values).

    Spans are independent (each writes its own fragments, from its offset: a parallel loop); the
    clamp count is a sum. Returns x, y, the span of each fragment, the values and the number of
    clamped values.
    """
    ns = length.shape[0]
    P = 5 if floats else start_q.shape[1]
    first, nf = span_offsets(length)
    x = np.empty(nf, np.int64)
    y = np.empty(nf, np.int64)
    sid = np.empty(nf, np.int64)
    values = np.empty((nf, P), np.int64)
    rounding = span_rounding(G, frac, code)
    clamps = 0
    for s in prange(ns):
        t = row[s]
        i = first[s]
        for k in range(length[s]):
            x[i] = sx[s] if vertical else sx[s] + k
            y[i] = sy[s] - k if vertical else sy[s]
            if floats:
                clamps += llvmpipe_values(fplanes, t, x[i], y[i], height, perspective, zmax, values[i])
            for p in range(0 if floats else P):
                v, clamped = span_value(start_q[s, p] + k * slope_q[t, p], rounding_of(rounding, p), pmin[t, p],
                                        pmax[t, p])
                values[i, p] = v
                clamps += clamped
            sid[i] = s
            i += 1
    return x, y, sid, values, clamps


def check_spans(spans: Spans, setup: Setup, cfg_raster: RasterConfig, n_span_processors: int) -> int:
    """The spans, setup and config belong together; returns the number of span processors."""
    check_matches(setup, cfg_raster, "span processors")
    if spans.span_direction != setup.span_direction:
        raise ValueError(f"span processors: spans are {spans.span_direction} but the setup's slopes are "
                         f"{setup.span_direction}")
    if not isinstance(n_span_processors, (int, np.integer)) or n_span_processors < 1:
        raise ValueError(f"n_span_processors must be a positive integer, not {n_span_processors!r}")
    return int(n_span_processors)


def spans_per_processor(spans: Spans, n_sp: int) -> np.ndarray:
    """(n_sp,) int64: the spans each span processor iterates (a span counts at its start column, x mod
    n_sp; _count_by_processor)."""
    out = np.zeros(n_sp, np.int64)
    if spans.x.shape[0]:
        _count_by_processor(np.ascontiguousarray(spans.x, np.int64), n_sp, out)
    return out


@jit.kernel
def _count_by_processor(x, n_sp, out):
    """out[c mod n_sp] += the spans starting in column c, for every column (the modulo floored, as a
    box's columns may be negative): counted by column, then the columns folded, one modulo a column
    rather than a span (the bench's 35,000 spans a draw call: an int64 modulo of each took three times
    as long), in one call where numpy's eight steps cost a small draw call some 15 us. x is not empty."""
    lo, hi = x[0], x[0]
    for s in range(x.shape[0]):
        lo = min(lo, x[s])
        hi = max(hi, x[s])
    per_column = np.zeros(hi - lo + 1, np.int64)
    for s in range(x.shape[0]):
        per_column[x[s] - lo] += 1
    for c in range(per_column.shape[0]):
        out[(c + lo) % n_sp] += per_column[c]


def iterate(spans: Spans, setup: Setup, cfg_raster: RasterConfig, n_span_processors: int) -> Fragments:
    """Iterate every span: value_k = R((start_q + k*slope_q) / 2**(G + frac_bits)), clamped to [pmin, pmax]."""
    n_sp = check_spans(spans, setup, cfg_raster, n_span_processors)
    G = setup.iter_frac_bits
    rounding = Rounding(setup.iter_rounding)

    with np.errstate(all="ignore"):  # llvmpipe interpolation's float32 overflows as llvmpipe's (fragment_path)
        x, y, sid, values, clamps = iterate_spans(
            spans.x, spans.y, spans.length, spans.row, spans.start_q, setup.slope_q, setup.pmin, setup.pmax, G,
            setup.frac_bits, ROUNDING_CODE[rounding], spans.span_direction == "vertical", setup.fplanes,
            setup.interpolation == "llvmpipe", setup.window_height, setup.perspective, setup.depth_max)
    nf = x.shape[0]
    fragments_per_sp = np.bincount(x % n_sp, minlength=n_sp).astype(np.int64)
    spans_per_sp = spans_per_processor(spans, n_sp)
    work = SpanWork(spans=spans.n, fragments=nf, parameter_clamps=clamps)
    return Fragments(x=x, y=y, tri=spans.tri[sid], values=values, spans_per_sp=spans_per_sp,
                     fragments_per_sp=fragments_per_sp, work=work)


@helper
def texture_coordinate(offset, n, d, shift, code):
    """A fragment's texture coordinate in units of 2**-coord_frac_bits texel from the fixed-point
    texture iterator (poly_engine.texture_corners): offset + n / d, the quotient rounded by `code` once,
    as R(n 2**shift / d) with shift = TEX_D_BITS + coord_frac_bits - TEX_N_BITS. Headroom: |n| < 2**25
    (a plane's value at a pixel on or beside its triangle) and shift <= 31, so |n 2**shift| < 2**56;
    |offset| < 2**30 and coord_frac_bits <= 16 keep the sum below 2**47."""
    return (offset << (shift - (TEX_D_BITS - TEX_N_BITS))) + round_div_fast(n << shift, d, code)


@helper
def texture_at(t, x, y, S, triangles, planes, G, code, ou, ov, shift):
    """(u, v) of triangle t at pixel (x, y), which need not be covered (the derivatives' neighbours):
    the exact plane values (area_engine.pixel_value) rounded to the iterator's units, unclamped, D at
    least 1. Headroom: a neighbour lies within a pixel of the triangle's bounding box, which keeps
    plane_numerator below 2**62 (poly_engine HEADROOM has the slack)."""
    p = TEX_FIRST_PARAM
    nu = round_shift_code(pixel_value(t, p, x, y, S, triangles, planes, G, code), G, code)
    nv = round_shift_code(pixel_value(t, p + 1, x, y, S, triangles, planes, G, code), G, code)
    d = max(round_shift_code(pixel_value(t, p + 2, x, y, S, triangles, planes, G, code), G, code), 1)
    return texture_coordinate(ou, nu, d, shift, code), texture_coordinate(ov, nv, d, shift, code)


def textured_spans_fixed(sx, sy, length, row, triangles, planes, frac, G, code, vertical, S, offsets, shift):
    """Every span's fragments in stepping order, for a textured draw call under fixed-point
    interpolation: x, y, the span of each fragment, its values z, r, g, b, a (span_value, as
    iterate_spans), its texture coordinates u, v (texture_coordinate, from the iterated Nu, Nv, D),
    and their forward differences to the pixels right of and above it (texture_at): du/dx, du/dy,
    dv/dx, dv/dy, all in units of 2**-coord_frac_bits texel; and the number of values clamped.
    Spans are independent (each writes its own fragments, from its offset): a large draw call's run in
    chunks side by side (jit.run_split), the chunks split by fragments."""
    first, nf = _fragment_offsets(length)
    x, y, sid = (np.empty(nf, np.int64) for _ in range(3))
    values = np.empty((nf, TEX_FIRST_PARAM), np.int64)
    uv = np.empty((nf, 2), np.int64)
    deriv = np.empty((nf, 4), np.int64)
    clamps = jit.run_split(lambda a, b: _textured_spans_fixed(
        sx, sy, length, row, triangles, planes, frac, G, code, vertical, S, offsets, shift, a, b, first, x, y, sid,
        values, uv, deriv), length.shape[0], length)
    return x, y, sid, values, uv, deriv, sum(clamps)


@jit.kernel
def _textured_spans_fixed(sx, sy, length, row, triangles, planes, frac, G, code, vertical, S, offsets, shift, s0, s1,
                          first, x, y, sid, values, uv, deriv):
    """textured_spans_fixed's spans s0 .. s1 - 1 into its outputs (span s's fragments from first[s]);
    returns their clamped values."""
    triangles, planes = borrow(triangles), borrow(planes)
    P = planes.shape[2]
    slope_q, pmin, pmax = planes[PLANE_SLOPE], planes[PLANE_MIN], planes[PLANE_MAX]
    clamps = 0
    start = np.empty(P, np.int64)
    it = np.empty(P, np.int64)
    rounding = span_rounding(G, frac, code)
    for s in range(s0, s1):
        t = row[s]
        i = first[s]
        for p in range(P):
            start[p] = start_value(t, p, sx[s], sy[s], S, triangles, planes, G, code)
        ou, ov = offsets[t, 0], offsets[t, 1]
        for k in range(length[s]):
            px = sx[s] if vertical else sx[s] + k
            py = sy[s] - k if vertical else sy[s]
            x[i], y[i], sid[i] = px, py, s
            for p in range(P):
                v, clamped = span_value(start[p] + k * slope_q[t, p], rounding_of(rounding, p), pmin[t, p], pmax[t, p])
                it[p] = v
                clamps += clamped
            for p in range(TEX_FIRST_PARAM):
                values[i, p] = it[p]
            d = it[TEX_FIRST_PARAM + 2]  # >= 1: its clamp range is the corners', each >= 1
            u = texture_coordinate(ou, it[TEX_FIRST_PARAM], d, shift, code)
            v = texture_coordinate(ov, it[TEX_FIRST_PARAM + 1], d, shift, code)
            uv[i, 0], uv[i, 1] = u, v
            for up in range(2):  # the right neighbour, then the upper one (one call site: inlined once)
                un, vn = texture_at(t, px + 1 - up, py + up, S, triangles, planes, G, code, ou, ov, shift)
                deriv[i, up], deriv[i, 2 + up] = un - u, vn - v
            i += 1
    return clamps
