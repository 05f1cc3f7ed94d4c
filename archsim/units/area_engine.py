"""The Area Engine: the edge iterator that turns set-up triangles into spans, exactly.

What is modelled: the VGX Area Engine steps, for each pixel column a triangle covers, both bounding
edges and outputs the y intercepts, the exact parameter values along one edge and the y slopes
(pstech/11, pstech/13); its spans are vertical and the span processor iterates them top to bottom
(SkyWriter tech report 9). Here the covered run of a column is computed exactly from the three
integer edge functions (see poly_engine): by convexity the covered pixel centres of a column form one
contiguous run, bounded below by the edges whose normal points up (B > 0) and above by those whose
normal points down (B < 0), and an edge with B == 0 (vertical) admits or rejects the whole column.
Each bound is one floor division honouring the tie rule's bias, so inclusion is exact and fair.
span_direction "horizontal" is the same with x and y exchanged (one span per row, left to right).

The start value of every parameter at the span's first pixel centre is exact (the plane equation's
numerator over 2*area2, see poly_engine HEADROOM), rounded once into iter_frac_bits fixed point.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from archsim.core import jit
from archsim.core.jit import helper, prange
from archsim.core.config import RasterConfig
from archsim.core.fixedpoint import (ROUNDING_CODE, Rounding, floor_divmod_f64, round_scaled_div_f64,
                                     round_scaled_div_fast)
from archsim.units.poly_engine import PLANE_NX, PLANE_NY, PLANE_V0, TRI_AREA2, TRI_X0, TRI_Y0, Setup, check_matches
from archsim.core.stats import WorkRecord, counter


@dataclass
class AreaWork(WorkRecord):
    """The Area Engine's work in one draw call (or summed over many)."""

    triangles: int = counter("triangles", "set-up triangles walked")
    spans: int = counter("spans", "spans handed to the span processors (non-empty, clipped to the box)")
    fragments: int = counter("fragments", "pixels in those spans")
    columns_stepped: int = counter("columns", "vertical spans: pixel columns stepped (centre within the "
                                   "triangle's x extent and the clip box), empty ones included")
    rows_stepped: int = counter("rows", "horizontal spans: pixel rows stepped, empty ones included")


@dataclass
class Spans:
    """Spans, struct of arrays (ns spans, P parameters); every array int64.

    A vertical span starts at its TOP pixel (x, y) and covers (x, y), (x, y-1), ... (x, y-length+1);
    a horizontal one starts at its left pixel and covers (x, y), (x+1, y), ... Spans come in
    triangle order, then columns left to right (rows bottom to top).
    """

    tri: np.ndarray  # (ns,) the triangle's index in the draw call's input
    row: np.ndarray  # (ns,) the triangle's row in the Setup
    x: np.ndarray  # (ns,) start pixel
    y: np.ndarray  # (ns,)
    length: np.ndarray  # (ns,) pixels, >= 1
    start_q: np.ndarray | None  # (ns, P) parameter values at the start pixel's centre, iter_frac_bits below
    # the LSB (None when spans() was asked for none)
    span_direction: str
    work: AreaWork = field(default_factory=AreaWork)

    @property
    def n(self) -> int:
        return int(self.tri.shape[0])


@helper
def edge_start(t, i, c0, u, v, au, av, bias, S):
    """Edge i of triangle t at line c0, as edge_walk steps it: (f, r, qf, qr, den), the floor quotient
    f and remainder r of N = M - bias by den = 2 |B| S (edge_walk's M at line c0), and the same of the
    step N takes a line, 2 A S, so that line by line f and r follow with no division. An edge with
    B == 0 bounds no run: its f is N itself (den 1, no remainder), whose sign admits or rejects the line.
    (floor_divmod_f64's bounds: |N| < 2**44, |2 A S| < 2**29 and 0 < den < 2**29 at every line within
    the triangle's extent, poly_engine HEADROOM, with fixed-point planes or without; the stepped f and r
    are those of that line's N, so they keep its bounds.)"""
    A, B = au[t, i], av[t, i]
    N = B * S + A * ((2 * c0 + 1) * S - 2 * u[t, i]) - 2 * B * v[t, i] - bias[t, i]
    if B == 0:
        return N, 0, 2 * A * S, 0, 1
    den = 2 * abs(B) * S
    f, r = floor_divmod_f64(N, den)
    qf, qr = floor_divmod_f64(2 * A * S, den)
    return f, r, qf, qr, den


@jit.kernel
def edge_walk(u, v, au, av, bias, S, ub0, ub1, vb0, vb1):
    """Covered runs of every triangle, line by line (u: the line axis, v: the axis along a span).

    u, v: (n, 3) corners; au, av: (n, 3) edge coefficients on u and v; bias: (n, 3) tie bias.
    The clip box is [ub0, ub1) x [vb0, vb1) in pixels. Returns (row, line, lo, hi, lines_stepped,
    length, pixels): for each non-empty run, the triangle's row, its line (pixel index on u), its
    inclusive pixel range lo..hi on v and its length hi - lo + 1, in triangle order then line order;
    and the runs' pixels, summed (the spans' lengths and fragments, made here where numpy's two steps
    cost a small draw call more than the walk's stores).

    The doubled edge value at the centre of pixel (line c, w) is
        2E = au*(U2 - 2u_i) + av*(V2 - 2v_i),  U2 = (2c + 1) S,  V2 = (2w + 1) S
           = 2 av S w + M,  M = av S + au (U2 - 2u_i) - 2 av v_i       (|M| < 2**37, poly_engine HEADROOM)
    and 2E >= bias is a bound on w: w >= ceil((bias - M) / (2 av S)) = -floor((M - bias) / (2 av S))
    when av > 0, w <= floor((M - bias) / (-2 av S)) when av < 0, and all-or-nothing (M >= bias) when
    av == 0. M grows by 2 au S a line, so each edge's floor quotient and remainder are stepped from
    line to line as the Area Engine steps its edges (edge_start): one carry a line in place of a
    division (Figure 11's draw calls, about 30 lines a triangle: 425 -> 290 ns a triangle; the bench's,
    3.5 lines: 80 -> 66).
    """
    n = u.shape[0]
    S2 = 2 * S
    # S is a power of two (1 << subpixel_bits), so a floor division by 2S is an arithmetic shift by
    # its exponent: two a triangle, in place of two int64 divisions
    shift = 0
    while (1 << shift) < S2:
        shift += 1
    if (1 << shift) != S2:
        raise ValueError("edge_walk: S must be a power of two")
    # pass 1: the lines whose centre lies within each triangle's u extent and the box (an upper bound
    # on the runs, so the outputs are allocated once)
    first = np.empty(n, np.int64)
    last = np.empty(n, np.int64)
    total = 0
    for t in range(n):
        umin = min(u[t, 0], u[t, 1], u[t, 2])
        umax = max(u[t, 0], u[t, 1], u[t, 2])
        c0 = -((S - 2 * umin) >> shift)  # ceil((2 umin - S) / 2S): first centre >= umin
        c1 = (2 * umax - S) >> shift  # last centre <= umax
        c0 = max(c0, ub0)
        c1 = min(c1, ub1 - 1)
        first[t] = c0
        last[t] = c1
        if c1 >= c0:
            total += c1 - c0 + 1
    out_row = np.empty(total, np.int64)
    out_line = np.empty(total, np.int64)
    out_lo = np.empty(total, np.int64)
    out_hi = np.empty(total, np.int64)
    out_length = np.empty(total, np.int64)
    ns = pixels = 0
    for t in range(n):
        c0 = first[t]
        if last[t] < c0:
            continue
        # (the three edges' state in variables, not an array: the compiler keeps them in registers)
        f0, r0, qf0, qr0, d0 = edge_start(t, 0, c0, u, v, au, av, bias, S)
        f1, r1, qf1, qr1, d1 = edge_start(t, 1, c0, u, v, au, av, bias, S)
        f2, r2, qf2, qr2, d2 = edge_start(t, 2, c0, u, v, au, av, bias, S)
        b0, b1, b2 = av[t, 0], av[t, 1], av[t, 2]
        for c in range(c0, last[t] + 1):
            lo = vb0
            hi = vb1 - 1
            lo = max(lo, -f0) if b0 > 0 else lo
            hi = min(hi, f0) if b0 < 0 else hi
            lo = max(lo, -f1) if b1 > 0 else lo
            hi = min(hi, f1) if b1 < 0 else hi
            lo = max(lo, -f2) if b2 > 0 else lo
            hi = min(hi, f2) if b2 < 0 else hi
            if (b0 == 0 and f0 < 0) or (b1 == 0 and f1 < 0) or (b2 == 0 and f2 < 0):
                hi = lo - 1
            if hi >= lo:
                out_row[ns] = t
                out_line[ns] = c
                out_lo[ns] = lo
                out_hi[ns] = hi
                out_length[ns] = hi - lo + 1
                pixels += hi - lo + 1
                ns += 1
            # the next line: N + 2 A S = (f + qf) den + r + qr, with r + qr < 2 den: one carry at most
            r0 += qr0
            k0 = r0 >= d0
            r0 -= k0 * d0
            f0 += qf0 + k0
            r1 += qr1
            k1 = r1 >= d1
            r1 -= k1 * d1
            f1 += qf1 + k1
            r2 += qr2
            k2 = r2 >= d2
            r2 -= k2 * d2
            f2 += qf2 + k2
    return out_row[:ns], out_line[:ns], out_lo[:ns], out_hi[:ns], total, out_length[:ns], pixels


def split_edge_walk(u, v, au, av, bias, S, ub, vb) -> tuple:
    """edge_walk over the triangles, in chunks of them side by side (jit.run_split; the triangles are
    independent and their runs come in triangle order, so the chunks' runs one after another are the
    whole walk's), its rows the triangles' in the whole batch."""
    def walk(a, b):
        return edge_walk(u[a:b], v[a:b], au[a:b], av[a:b], bias[a:b], S, ub[0], ub[1], vb[0], vb[1])

    ranges = jit.chunks(u.shape[0])
    parts = jit.run_chunks(walk, ranges)
    if len(parts) == 1:
        return parts[0]
    return (np.concatenate([p[0] + a for p, (a, _) in zip(parts, ranges)]),
            *(np.concatenate([p[k] for p in parts]) for k in (1, 2, 3)), sum(int(p[4]) for p in parts),
            np.concatenate([p[5] for p in parts]), sum(int(p[6]) for p in parts))


@helper
def plane_numerator(t, p, X2, Y2, triangles, planes):
    """Parameter p of triangle t at the point of doubled subpixel coordinates (X2, Y2), exactly, as a
    numerator over 2 area2 (the setup's packed triangles and planes, poly_engine TRI_*, PLANE_*).

    The value at (X, Y) is p0 + (Nx (X - x0) + Ny (Y - y0)) / area2; in doubled coordinates that is
    (2 p0 area2 + Nx (X2 - 2 x0) + Ny (Y2 - 2 y0)) / (2 area2), a numerator below 2**62 for a point
    inside the triangle's bounding box (poly_engine HEADROOM)."""
    area2 = triangles[TRI_AREA2, t]
    return (2 * planes[PLANE_V0, t, p] * area2 + planes[PLANE_NX, t, p] * (X2 - 2 * triangles[TRI_X0, t])
            + planes[PLANE_NY, t, p] * (Y2 - 2 * triangles[TRI_Y0, t]))


@helper
def start_value(t, p, sx, sy, S, triangles, planes, G, code):
    """Parameter p of triangle t at the centre of a covered pixel (sx, sy) (doubled coordinates
    (2 sx + 1) S; a span's start pixel), exactly, with G fraction bits: plane_numerator over 2 area2,
    rounded by fixedpoint.round_scaled_div_f64 without forming the numerator times 2**G. Its bound
    holds: the value at a covered pixel lies in the corner range, [0, 2**24), so the quotient is below
    2**(24 + G) <= 2**40 (poly_engine HEADROOM), and 2 area2 < 2**35. A pixel that need not be
    covered takes pixel_value."""
    num = plane_numerator(t, p, (2 * sx + 1) * S, (2 * sy + 1) * S, triangles, planes)
    return round_scaled_div_f64(num, 2 * triangles[TRI_AREA2, t], G, code)


@helper
def pixel_value(t, p, x, y, S, triangles, planes, G, code):
    """start_value at the centre of any pixel (x, y) within a pixel of the triangle's bounding box
    (plane_numerator's bound), covered or not: an extrapolated value may be large, so it is rounded
    by fixedpoint.round_scaled_div_fast (exact for every quotient round_scaled_div_code takes)."""
    num = plane_numerator(t, p, (2 * x + 1) * S, (2 * y + 1) * S, triangles, planes)
    return round_scaled_div_fast(num, 2 * triangles[TRI_AREA2, t], G, code)


@jit.kernel(parallel=True, work="row")
def start_values(row, sx, sy, S, triangles, planes, G, code):
    """Every span's parameters at its start pixel's centre (start_value)."""
    ns = row.shape[0]
    P = planes.shape[2]
    out = np.empty((ns, P), np.int64)
    for k in prange(ns):  # spans are independent
        for p in range(P):
            out[k, p] = start_value(row[k], p, sx[k], sy[k], S, triangles, planes, G, code)
    return out


def _box(box) -> tuple[int, int, int, int]:
    """A clip box (x0, y0, x1, y1), half-open, in pixels: a framebuffer.Box or a 4-sequence."""
    vals = (box.x0, box.y0, box.x1, box.y1) if hasattr(box, "x0") else tuple(box)
    if len(vals) != 4 or not all(isinstance(b, (int, np.integer)) for b in vals):
        raise ValueError(f"the clip box must be four integers (x0, y0, x1, y1), got {box!r}")
    if any(abs(int(b)) >= 1 << 31 for b in vals):
        raise ValueError(f"clip box coordinates must be below 2**31 in magnitude, got {box!r}")
    return tuple(int(b) for b in vals)


def _walk_setup(setup: Setup, box, cfg_raster: RasterConfig, subpixel_bits: int) -> tuple:
    """What both walks (spans, sample_spans) check and read first: the setup made for this raster
    config and subpixel grid; the clip box, the subpixels per pixel and whether spans are vertical."""
    check_matches(setup, cfg_raster, "area engine")
    if subpixel_bits != setup.subpixel_bits:
        raise ValueError(f"area engine: subpixel_bits {subpixel_bits} differs from the setup's "
                         f"{setup.subpixel_bits}")
    return (*_box(box), 1 << setup.subpixel_bits, cfg_raster.span_direction == "vertical")


def spans(setup: Setup, box, cfg_raster: RasterConfig, subpixel_bits: int, with_start: bool = True) -> Spans:
    """Walk every set-up triangle over the clip box (half-open pixels) and emit its spans, with their
    start values unless with_start is False (fragment_path.process computes them itself,
    as it consumes them, with the same start_value)."""
    x0, y0, x1, y1, S, vertical = _walk_setup(setup, box, cfg_raster, subpixel_bits)
    if vertical:  # lines are columns (u = x), spans run along y
        u, v, au, av, ub, vb = setup.x, setup.y, setup.a, setup.b, (x0, x1), (y0, y1)
    else:  # lines are rows (u = y), spans run along x
        u, v, au, av, ub, vb = setup.y, setup.x, setup.b, setup.a, (y0, y1), (x0, x1)
    row, line, lo, hi, stepped, length, fragments = split_edge_walk(u, v, au, av, setup.bias, S, ub, vb)
    if vertical:
        sx, sy = line, hi  # the top pixel
    else:
        sx, sy = lo, line  # the left pixel

    sx, sy = np.asarray(sx, np.int64), np.asarray(sy, np.int64)
    start_q = None
    if with_start:
        start_q = start_values(row, sx, sy, S, setup.triangles, setup.planes, setup.iter_frac_bits,
                               ROUNDING_CODE[Rounding(setup.iter_rounding)])

    work = AreaWork(triangles=setup.n, spans=int(row.shape[0]), fragments=int(fragments))
    if vertical:
        work.columns_stepped = int(stepped)
    else:
        work.rows_stepped = int(stepped)
    return Spans(tri=setup.tri[row], row=row.astype(np.int64, copy=False), x=sx, y=sy,
                 length=length.astype(np.int64, copy=False), start_q=start_q,
                 span_direction=cfg_raster.span_direction, work=work)


@dataclass
class SampleSpans:
    """Multisample spans (raster.samples > 1): the spans of the pixels with at least one sample covered
    (each the hull of its samples' runs in its line), and each sample's own run in that line.

    spans: as Spans (no start values); sample_lo, sample_hi: (ns, N) int64, sample i of the span's
    pixels lo..hi on the span axis is covered (lo > hi: none in this line). A pixel inside the hull
    may have no sample covered (a sliver whose samples' runs do not overlap): the span processors still
    iterate it, and its fragment reaches the image engine with an empty coverage mask.
    """

    spans: Spans
    sample_lo: np.ndarray
    sample_hi: np.ndarray
    sample_runs: int  # the samples' non-empty runs, summed over the samples

    @property
    def n(self) -> int:
        return self.spans.n


def sample_spans(setup: Setup, box, cfg_raster: RasterConfig, subpixel_bits: int, positions) -> SampleSpans:
    """Every set-up triangle's multisample spans over the clip box: coverage of each sample by the same
    exact edge functions and tie rule as a pixel centre (edge_walk), one walk per sample.

    Sample i at (ox, oy) subpixels from its pixel's lower left corner is covered exactly when the
    pixel centre (S/2, S/2) of the triangle translated by (S/2 - ox, S/2 - oy) is: a translation by
    whole subpixels changes no edge's A, B (so no tie decision) and moves every edge value by the same
    exact integer, so each sample's runs are edge_walk's on the translated corners. Headroom: the
    translation is below S/2 <= 2**7 subpixels, so the corners stay below 2**17 + 2**7 < 2**18 in
    magnitude and edge_walk's per-line term M below 2**38 (poly_engine HEADROOM bounds it by 2**37
    for 2**17), far inside int64.

    Work: spans and fragments count the multisample spans and their pixels; columns_stepped (or
    rows_stepped) the lines the N samples' walks stepped, all of them (a sum over triangles and
    samples, so that a batch of draw calls counts what its calls count one by one). The
    timing model costs a multisample span as one span (area_engine.span_cycles): where RealityEngine
    computes its coverage masks and what a sample costs there is not in this project's sources, an
    estimate that puts the per-sample work in the image engines (image_engine.sample_cycles)."""
    x0, y0, x1, y1, S, vertical = _walk_setup(setup, box, cfg_raster, subpixel_bits)
    N = len(positions)
    runs, stepped = [], 0
    for ox, oy in positions:
        dx, dy = S // 2 - ox, S // 2 - oy  # the translation that puts the sample at the pixel centre
        if vertical:
            out = edge_walk(setup.x + dx, setup.y + dy, setup.a, setup.b, setup.bias, S, x0, x1, y0, y1)
        else:
            out = edge_walk(setup.y + dy, setup.x + dx, setup.b, setup.a, setup.bias, S, y0, y1, x0, x1)
        runs.append(out[:4])
        stepped += int(out[4])
    row = np.concatenate([r[0] for r in runs])
    line = np.concatenate([r[1] for r in runs])
    if row.size:
        lmin = int(line.min())
        width = int(line.max()) - lmin + 1
        key = row * width + (line - lmin)  # row < 2**31 triangles, width < 2**18 lines: below 2**49
    else:
        lmin, width, key = 0, 1, np.zeros(0, np.int64)
    uniq, inverse = np.unique(key, return_inverse=True)  # triangle order, then line order
    ns = uniq.shape[0]
    sample_lo = np.ones((ns, N), np.int64)
    sample_hi = np.zeros((ns, N), np.int64)
    start = 0
    for i, r in enumerate(runs):
        k = inverse[start:start + r[0].shape[0]]
        sample_lo[k, i], sample_hi[k, i] = r[2], r[3]
        start += r[0].shape[0]
    empty = sample_lo > sample_hi
    lo = np.where(empty, np.iinfo(np.int64).max, sample_lo).min(axis=1)
    hi = np.where(empty, np.iinfo(np.int64).min, sample_hi).max(axis=1)
    srow = (uniq // width).astype(np.int64)
    sline = (uniq % width + lmin).astype(np.int64)
    length = hi - lo + 1
    sx, sy = (sline, hi) if vertical else (lo, sline)
    work = AreaWork(triangles=setup.n, spans=int(ns), fragments=int(length.sum()))
    if vertical:
        work.columns_stepped = stepped
    else:
        work.rows_stepped = stepped
    spans_ = Spans(tri=setup.tri[srow], row=srow, x=np.asarray(sx, np.int64), y=np.asarray(sy, np.int64),
                   length=length.astype(np.int64), start_q=None, span_direction=cfg_raster.span_direction, work=work)
    return SampleSpans(spans_, sample_lo, sample_hi, int(row.shape[0]))
