"""The fragment path: the Span Processors feeding the Image Engines, fused into one kernel.

What is modelled: the units of span_processor and image_engine, wired as the VGX wires them (pstech/13):
each span processor iterates its spans (from the Area Engine's exact start values) and hands every
fragment straight to the image engine that owns the pixel, which tests and writes it. The result is
the one of span_processor.iterate followed by image_engine.process (the readable models; the tests
run one spec against both), computed in one pass with no list of fragments, which is what makes it
fast: only each fragment's engine and outcome (for the timing model) and the work counts are kept.

The kernel takes packed state, a handful of arrays, each laid out by named index constants that its
producer and the kernel share:

  spans       the Spans' own arrays x, y, length, row: (ns,) int64 each (area_engine.Spans)
  triangles   Setup.triangles, (poly_engine.TRIANGLE_ROWS, n) int64: rows TRI_X0, TRI_Y0 (corner 0,
              subpixel units), TRI_AREA2 (the doubled area), written by poly_engine.setup
  planes      Setup.planes, (poly_engine.PLANE_ROWS, n, P) int64: rows PLANE_V0 (the value at corner
              0), PLANE_NX, PLANE_NY (the plane's numerators), PLANE_SLOPE (the per-pixel step along a
              span), PLANE_MIN, PLANE_MAX (the corner range, the clamp), written by poly_engine.setup
  fplanes     Setup.fplanes, (poly_engine.FPLANE_ROWS, n, FATTRS) float32: llvmpipe's planes, which give
              every parameter when RASTER_FLOATS is 1 (span_processor.llvmpipe_values)
  raster      (RASTER_CODES,) int64, below (pack_raster): RASTER_S the subpixels per pixel, RASTER_G
              iter_frac_bits, RASTER_ROUNDING iter_rounding's fixedpoint.ROUNDING_CODE,
              RASTER_VERTICAL 1 for vertical spans, RASTER_TARGETS the colour buffers written (0..2),
              RASTER_FLOATS 1 for raster.interpolation "llvmpipe", RASTER_PERSPECTIVE 1 for
              perspective-correct colours, RASTER_HEIGHT the window's height, RASTER_ZMAX the largest z
  frac        Setup.frac_bits, (P,) int64: each parameter's bits below its output LSB (span_value
              rounds parameter p by G + frac[p])
  codes       (image_engine.STATE_CODES,) int64: the fragment state, image_engine's STATE_* layout
              (image_engine.state_codes)
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from archsim.core import jit
from archsim.core.config import RasterConfig
from archsim.core.fixedpoint import ROUNDING_CODE, Rounding
from archsim.core.jit import fixed_tuple
from archsim.units import image_engine, interleave
from archsim.units.area_engine import Spans, start_value
from archsim.units.image_engine import STATE_CODES, test_fragment, write_colour
from archsim.units.poly_engine import PLANE_MAX, PLANE_MIN, PLANE_SLOPE, Setup
from archsim.units.span_processor import (SpanWork, check_spans, llvmpipe_values, span_offsets, span_value,
                                          spans_per_processor)

RASTER_S, RASTER_G, RASTER_ROUNDING, RASTER_VERTICAL, RASTER_TARGETS = range(5)
RASTER_FLOATS, RASTER_PERSPECTIVE, RASTER_HEIGHT, RASTER_ZMAX = range(5, 9)
RASTER_CODES = 9

# Fragments from which process splits a draw call over the threads: below it waking them costs more
# than the split saves (Figure 11's 4,000-fragment draw calls took 0.28 ms split in two against 0.15 ms
# in one, on 2 cores).
FEED_PARALLEL_MIN = 16384


def pack_raster(setup: Setup, n_targets: int) -> np.ndarray:
    """The raster codes (RASTER_*) of the setup, writing n_targets colour buffers."""
    raster = np.empty(RASTER_CODES, np.int64)
    raster[RASTER_S] = 1 << setup.subpixel_bits
    raster[RASTER_G] = setup.iter_frac_bits
    raster[RASTER_ROUNDING] = ROUNDING_CODE[Rounding(setup.iter_rounding)]
    raster[RASTER_VERTICAL] = setup.span_direction == "vertical"
    raster[RASTER_TARGETS] = n_targets
    raster[RASTER_FLOATS] = setup.interpolation == "llvmpipe"
    raster[RASTER_PERSPECTIVE] = setup.perspective
    raster[RASTER_HEIGHT] = setup.window_height
    raster[RASTER_ZMAX] = setup.depth_max
    return raster


@jit.kernel
def fragment_kernel(sx, sy, length, row, triangles, planes, fplanes, raster, frac, codes, engine_x, engine_y, depth,
                    stencil, colour0, colour1, groups, g_first, g_last, engine, result, table):
    """Every span iterated as span_processor.iterate_spans does, from the Area Engine's start values
    (area_engine.start_value, computed here where they are consumed), each fragment handed straight to
    its image engine (image_engine.test_fragment, then write_colour into the RASTER_TARGETS colour
    buffers colour0, colour1), as the hardware's span processors feed their engines.

    Fragments of one pixel must meet the engines in order, and pixels of different columns mod
    `groups` are disjoint, so the pixels are split into `groups` sets by column (x mod groups) and each
    set is walked in span order, here sets g_first to g_last - 1 (process runs the sets on threads,
    each call releasing the GIL): the result is the same for every number of groups. Writes each fragment's engine and outcome (0 passed, 1 stencil failed, 2
    depth failed) at its index in span order, and per group the (engine, outcome) counts into table
    (groups, engines, 3); returns the number of clamped values. A pixel's engine is engine_x[x] +
    engine_y[y] (interleave.engine_code is a sum of a column's part and a row's part), two lookups
    in place of three integer divisions per fragment."""
    state = fixed_tuple(codes, STATE_CODES)
    S, G, code = raster[RASTER_S], raster[RASTER_G], raster[RASTER_ROUNDING]
    vertical, n_targets = raster[RASTER_VERTICAL], raster[RASTER_TARGETS]
    floats, perspective = raster[RASTER_FLOATS] != 0, raster[RASTER_PERSPECTIVE] != 0
    height, zmax = raster[RASTER_HEIGHT], raster[RASTER_ZMAX]
    slope_q, pmin, pmax = planes[PLANE_SLOPE], planes[PLANE_MIN], planes[PLANE_MAX]
    ns = length.shape[0]
    P = planes.shape[2]  # fixed-point parameters (0 with floats)
    first, nf = span_offsets(length)
    clamps = 0
    all_starts = np.empty((groups, P), np.int64)
    scratch = np.empty((groups, 4, 4), np.int64)  # per group: source, destination and the two factors
    all_values = np.empty((groups, max(P, 5)), np.int64)
    for g in range(g_first, g_last):
        values = all_values[g]
        start = all_starts[g]
        src, dst, fs, fd = scratch[g, 0], scratch[g, 1], scratch[g, 2], scratch[g, 3]
        for s in range(ns):
            if vertical:  # the whole span is in column sx: this group's, or not
                k0 = 0 if sx[s] % groups == g else length[s]
                step = 1
            else:  # every groups-th pixel of the row, from the first in this group's columns
                k0 = (g - sx[s]) % groups
                step = groups
            t = row[s]
            if k0 < length[s]:
                for p in range(P):
                    start[p] = start_value(t, p, sx[s], sy[s], S, triangles, planes, G, code)
            for k in range(k0, length[s], step):
                for p in range(P):
                    v, clamped = span_value(start[p], slope_q[t, p], k, pmin[t, p], pmax[t, p], G + frac[p], code)
                    values[p] = v
                    clamps += clamped
                x = sx[s] if vertical else sx[s] + k
                y = sy[s] - k if vertical else sy[s]
                if floats:
                    clamps += llvmpipe_values(fplanes, t, x, y, height, perspective, zmax, values)
                outcome = test_fragment(x, y, values[0], depth, stencil, state)
                if outcome == 0:
                    for target in range(n_targets):
                        for c in range(4):
                            src[c] = values[1 + c]
                        write_colour(colour0 if target == 0 else colour1, x, y, src, dst, fs, fd, state)
                e = engine_x[x] + engine_y[y]
                i = first[s] + k
                engine[i] = e
                result[i] = outcome
                table[g, e, outcome] += 1
    return clamps


_NO_COLOUR = np.zeros((1, 1, 4), np.uint8)  # the colour buffer argument for a buffer not written (never written)
_threads = None  # the pool that runs a large draw call's column groups side by side


def _run_groups(args: tuple, groups: int, outputs: tuple) -> int:
    """fragment_kernel over every column group: in one call, or one call per group on a pool of
    jit.threads() threads (the kernel releases the GIL); returns the clamped values. One serial build
    serves both, where a parallel build (numba's prange) took a second compile of the kernel, 60 s on
    2 cores, and ran a group at half the serial build's speed."""
    global _threads
    if groups == 1 or not jit.enabled():
        return fragment_kernel(*args, groups, 0, groups, *outputs)
    if _threads is None:
        from concurrent.futures import ThreadPoolExecutor

        _threads = ThreadPoolExecutor(max_workers=jit.threads(), thread_name_prefix="archsim-fragments")
    calls = [_threads.submit(fragment_kernel, *args, groups, g, g + 1, *outputs) for g in range(groups)]
    return sum(int(call.result()) for call in calls)


@dataclass
class PathResult:
    """What the fragment path did with one draw call's spans."""

    work: SpanWork
    spans_per_sp: np.ndarray  # (n_span_processors,)
    fragments_per_sp: np.ndarray  # (n_span_processors,)
    engine: np.ndarray  # (nf,) int64: each fragment's image engine, fragments in span order
    outcomes: image_engine.FragmentOutcomes


def process(spans: Spans, setup: Setup, cfg_raster: RasterConfig, n_span_processors: int,
            state: image_engine.FragmentState, framebuffer, draw_buffers: tuple[str, ...], counts: np.ndarray,
            groups: int | None = None) -> PathResult:
    """The span processors iterate every span (as span_processor.iterate does; the spans need no start
    values, see area_engine.spans) and hand each fragment to its image engine, which tests and writes
    it (as image_engine.process does), in one pass with no fragment list; the engines' work is added to
    counts (engines, image_engine.COUNTERS). groups: how many column sets run side by side (default:
    one per thread for a large draw call); it never changes a result."""
    n_sp = check_spans(spans, setup, cfg_raster, n_span_processors)
    n_ie = cfg_raster.image_engines_per_span_processor
    n_eng = n_sp * n_ie
    if counts.shape[0] != n_eng:
        raise ValueError(f"counts has {counts.shape[0]} rows for {n_eng} image engines")
    nf = int(spans.length.sum())
    if groups is None:  # the work is the fragments
        groups = jit.threads() if nf >= FEED_PARALLEL_MIN else 1
    engine, result = np.empty(nf, np.int64), np.empty(nf, np.int8)
    table = np.zeros((groups, n_eng, 3), np.int64)
    targets = [framebuffer.colour[name] for name in draw_buffers] if any(state.colour_mask) else []
    buffers = (targets + targets + [_NO_COLOUR] * 2)[:2]  # a dummy for a buffer not written
    engine_x, engine_y = interleave.engine_tables(framebuffer.width, framebuffer.height, n_sp, n_ie,
                                                  cfg_raster.image_engine_interleave)
    codes = image_engine.state_codes(state, framebuffer.cfg.stencil_bits)
    depth, stencil = image_engine.tested_buffers(state, framebuffer)
    # (llvmpipe interpolation's float32 may overflow and make NaNs, as llvmpipe's does; the kernel
    # saturates them. The plain-Python run must not raise on them; the fixed path has no floats.)
    with np.errstate(all="ignore"):
        clamps = _run_groups((spans.x, spans.y, spans.length, spans.row, setup.triangles, setup.planes, setup.fplanes,
                              pack_raster(setup, len(targets)), setup.frac_bits, codes, engine_x, engine_y, depth,
                              stencil, *buffers), groups, (engine, result, table))
    per_engine = table.sum(axis=0)
    outcomes = image_engine.account(per_engine, result, state, len(draw_buffers), framebuffer, counts)
    return PathResult(work=SpanWork(spans=spans.n, fragments=nf, parameter_clamps=int(clamps)),
                      spans_per_sp=spans_per_processor(spans, n_sp),
                      fragments_per_sp=per_engine.sum(axis=1).reshape(n_sp, n_ie).sum(axis=1),
                      engine=engine, outcomes=outcomes)
