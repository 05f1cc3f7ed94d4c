"""The fragment path: the Span Processors feeding the Image Engines, fused into one kernel.

What is modelled: the units of span_processor and image_engine, wired as the VGX wires them (pstech/13):
each span processor iterates its spans (from the Area Engine's exact start values) and hands every
fragment straight to the image engine that owns the pixel, which tests and writes it. The result is
the one of span_processor.iterate followed by image_engine.process (the readable models; the tests
run one spec against both), computed in one pass with no list of fragments, which is what makes it
fast: only each fragment's engine and outcome (for the timing model) and the work counts are kept.
A draw call in the plain state (plain_state: no blend, one draw buffer written whole) runs plain_kernel,
or with the stencil test stencil_kernel, the same pass with a smaller loop, faster; every other one
fragment_kernel.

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

import functools
import sys
from dataclasses import dataclass
from typing import Callable

import numpy as np

from archsim.core import jit
from archsim.core.config import RasterConfig
from archsim.core.fixedpoint import ROUNDING_CODE, Rounding, round_div_fast, shift_bias
from archsim.core.jit import borrow, fixed_tuple, helper
from archsim.units import image_engine, interleave, span_processor, texture
from archsim.units.area_engine import SampleSpans, Spans, plane_numerator
from archsim.units.image_engine import (STATE_CODES, STATE_DEPTH_FUNC, STATE_DEPTH_TEST, STATE_DEPTH_WRITE,
                                        STATE_STENCIL_FAIL, STATE_STENCIL_FUNC, STATE_STENCIL_MASK, STATE_STENCIL_MAX,
                                        STATE_STENCIL_REF, STATE_STENCIL_WRITEMASK, STATE_STENCIL_ZFAIL,
                                        STATE_STENCIL_ZPASS, plain_depth_passes, plain_stencil_passes,
                                        plain_stencil_value, test_fragment, write_colour)
from archsim.units.poly_engine import PLANE_MAX, PLANE_MIN, TEX_D_BITS, TEX_N_BITS, TRI_AREA2, Setup
from archsim.units.span_processor import (FRAGMENT_PARAMS, SpanWork, check_spans, clamp_value, llvmpipe_values,
                                          span_offsets, span_start, span_value, spans_per_processor, unclamped_a,
                                          unclamped_b, unclamped_g, unclamped_r, unclamped_z)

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


@helper
def in_group(x, y, vertical, groups, g):
    """Whether the span starting at pixel (x, y) is in line group g of `groups`: a vertical span lies
    in column x and a horizontal one in row y, and pixels of lines apart mod groups are disjoint,
    so each group's spans can be walked on their own, each by one group (its start values once).
    vertical is 0 or 1 (RASTER_VERTICAL)."""
    return (y + (x - y) * vertical) % groups == g


@helper
def iterator_scales(frac, G, code, floats):
    """The one rounding of the five fixed-point parameters (fragment_kernel's comment): each
    parameter's scale e = fmax - frac[p] (an array, read once a span: no more variables live through
    the fragment loop), the shift G + fmax and its biases (fixedpoint.shift_bias: add, neg, odd).
    With floats the parameters are llvmpipe's (frac unused): no scale, the shift G."""
    fmax = 0
    scale = np.zeros(FRAGMENT_PARAMS, np.int64)
    if not floats:
        for p in range(FRAGMENT_PARAMS):
            fmax = max(fmax, frac[p])
        for p in range(FRAGMENT_PARAMS):
            scale[p] = fmax - frac[p]
    add, neg, odd = shift_bias(G + fmax, code)
    return scale, G + fmax, add, neg, odd


@jit.kernel
def fragment_kernel(sx, sy, length, row, triangles, planes, fplanes, raster, frac, codes, engine_x, engine_y, depth,
                    stencil, colour0, colour1, groups, g_first, g_last, engine, result, table):
    """Every span iterated as span_processor.iterate_spans does, from the Area Engine's start values
    (area_engine.start_value, computed here where they are consumed), each fragment handed straight to
    its image engine (image_engine.test_fragment, then write_colour into the RASTER_TARGETS colour
    buffers colour0, colour1), as the hardware's span processors feed their engines.

    Fragments of one pixel must meet the engines in order, and a span lies in one line (in_group), so
    the spans are split into `groups` sets by line and each set is walked in span order, here sets
    g_first to g_last - 1 (process runs the sets on threads, each call releasing the GIL): the result
    is the same for every number of groups. Writes each fragment's engine and outcome (0 passed, 1 stencil failed, 2
    depth failed) at its index in span order, and per group the (engine, outcome) counts into table
    (groups, engines, 3); returns the number of clamped values. A pixel's engine is engine_x[x] +
    engine_y[y] (interleave.engine_code is a sum of a column's part and a row's part), two lookups
    in place of three integer divisions per fragment.

    The fixed-point parameters are FRAGMENT_PARAMS, z, r, g, b, a, each iterated in a variable of its
    own (start + k slope as a running sum, the same integers): held in an array, every fragment's five
    values went through memory, and the kernel took about twice as long (59 against 30 ns a fragment
    on Figure 11's largest draw call)."""
    state = fixed_tuple(codes, STATE_CODES)
    depth, stencil, colour0, colour1 = borrow(depth), borrow(stencil), borrow(colour0), borrow(colour1)
    triangles, planes, fplanes = borrow(triangles), borrow(planes), borrow(fplanes)
    S, G, code = raster[RASTER_S], raster[RASTER_G], raster[RASTER_ROUNDING]
    vertical, n_targets = raster[RASTER_VERTICAL], raster[RASTER_TARGETS]
    floats, perspective = raster[RASTER_FLOATS] != 0, raster[RASTER_PERSPECTIVE] != 0
    height, zmax = raster[RASTER_HEIGHT], raster[RASTER_ZMAX]
    dx, dy = (0, -1) if vertical else (1, 0)
    ns = length.shape[0]
    first, nf = span_offsets(length)
    clamps = 0
    # per group: write_colour's source, destination and two factors, and the values
    scratch = np.zeros((groups, 5, max(4, FRAGMENT_PARAMS)), np.int64)
    # One rounding for the five parameters, by G + fmax bits: each iterator (start and slope) scaled up
    # by e = fmax - frac[p] bits, exactly. R(n / 2**(G + F)) rounds an exact rational, which
    # R(n 2**e / 2**(G + F + e)) is too, so every rounding gives the same values; with one shared
    # rounding the compiler keeps the five iterators in registers (Figure 11's largest draw call: about
    # 20% faster than with five). Headroom: |start_q| < 2**40 + 1 and, in a span of two or more pixels,
    # k |slope_q| < 2**41 for its pixels k (poly_engine HEADROOM) and one step more past its last, so
    # with e <= 16 (frac <= 16: geometry.colour_frac_bits' bound) the running value stays below
    # 2**56 + 2**16 + 2**58 and round_shift_biased's bias below 2**(G + 16) <= 2**32; a single-pixel
    # span's slope, which can reach 2**62, is never scaled (its step is never read).
    # (with floats P is 0 and frac unused)
    scale, shift, add, neg, odd = iterator_scales(frac, G, code, floats)
    r = (shift, add, neg, odd)
    # A rounding with no sign or parity term (floor, nearest-up: round_shift_biased's neg and odd 0) is
    # (n + add) >> shift: each iterator then starts at start + add (the same running sums, add more),
    # and a fragment's value is one shift, no more (captured draw calls: 8% less time a fragment on Figure 11, 7% on the bench).
    # Headroom: round_shift_biased adds the same bias to the same n.
    plain = neg == 0 and odd == 0
    bias = add if plain else 0
    for g in range(g_first, g_last):
        src, dst, fs, fd, values = scratch[g, 0], scratch[g, 1], scratch[g, 2], scratch[g, 3], scratch[g, 4]
        for s in range(ns):
            if not in_group(sx[s], sy[s], vertical, groups, g):
                continue
            t = row[s]
            x, y, i = sx[s], sy[s], first[s]
            n0 = n1 = n2 = n3 = n4 = d0 = d1 = d2 = d3 = d4 = 0
            lo0 = lo1 = lo2 = lo3 = lo4 = hi0 = hi1 = hi2 = hi3 = hi4 = 0
            if not floats:
                # (written out, here and in plain_kernel: through a helper, three forms tried with two builds
                # of each, this kernel took 25.0-26.9 -> 29.6-31.3 ns a fragment on Figure 11's captured calls.
                # Unconditional scaling of the starts: skipping it when fmax is 0 left merges of both versions
                # in the loop below, which ran as slowly as five roundings.)
                n0, d0, lo0, hi0 = span_start(t, 0, x, y, S, triangles, planes, G, code)
                n1, d1, lo1, hi1 = span_start(t, 1, x, y, S, triangles, planes, G, code)
                n2, d2, lo2, hi2 = span_start(t, 2, x, y, S, triangles, planes, G, code)
                n3, d3, lo3, hi3 = span_start(t, 3, x, y, S, triangles, planes, G, code)
                n4, d4, lo4, hi4 = span_start(t, 4, x, y, S, triangles, planes, G, code)
                n0, n1, n2, n3, n4 = n0 << scale[0], n1 << scale[1], n2 << scale[2], n3 << scale[3], n4 << scale[4]
                if length[s] > 1:
                    d0, d1, d2, d3, d4 = d0 << scale[0], d1 << scale[1], d2 << scale[2], d3 << scale[3], d4 << scale[4]
                n0, n1, n2, n3, n4 = n0 + bias, n1 + bias, n2 + bias, n3 + bias, n4 + bias
            for k in range(length[s]):
                if floats:
                    clamps += llvmpipe_values(fplanes, t, x, y, height, perspective, zmax, values)
                    z = values[0]
                else:
                    if plain:
                        z, c0 = clamp_value(n0 >> shift, lo0, hi0)
                        values[1], c1 = clamp_value(n1 >> shift, lo1, hi1)
                        values[2], c2 = clamp_value(n2 >> shift, lo2, hi2)
                        values[3], c3 = clamp_value(n3 >> shift, lo3, hi3)
                        values[4], c4 = clamp_value(n4 >> shift, lo4, hi4)
                    else:
                        z, c0 = span_value(n0, r, lo0, hi0)
                        values[1], c1 = span_value(n1, r, lo1, hi1)
                        values[2], c2 = span_value(n2, r, lo2, hi2)
                        values[3], c3 = span_value(n3, r, lo3, hi3)
                        values[4], c4 = span_value(n4, r, lo4, hi4)
                    clamps += c0 + c1 + c2 + c3 + c4
                    n0, n1, n2, n3, n4 = n0 + d0, n1 + d1, n2 + d2, n3 + d3, n4 + d4
                outcome = test_fragment(x, y, z, depth, stencil, state)
                if outcome == 0:
                    for target in range(n_targets):
                        for c in range(4):
                            src[c] = values[1 + c]
                        write_colour(colour0 if target == 0 else colour1, x, y, src, dst, fs, fd, state)
                e = engine_x[x] + engine_y[y]
                engine[i] = e
                result[i] = outcome
                table[g, e, outcome] += 1
                i += 1
                x += dx
                y += dy
    return clamps


# Whether plain_kernel's build tests the stencil: plain_kernel's does not, its copy stencil_kernel's does
# (jit.kernel_copy; numba compiles out the steps of the other)
PLAIN_STENCIL = False


@jit.kernel
def plain_kernel(sx, sy, length, row, triangles, planes, fplanes, raster, frac, codes, engine_x, engine_y, depth,
                 stencil, words, groups, g_first, g_last, engine, result, table):
    """fragment_kernel for a draw call in the plain state (plain_state): no blend, every colour
    component written into one draw buffer, fixed-point parameters rounded by one shift, and no stencil
    test (its copy stencil_kernel: the stencil test on). Each fragment's tests and writes are
    test_fragment's steps written out for the state, and a passing fragment's colour is one 32-bit
    store into words, the draw buffer's RGBA8 pixels as native uint32 (on a little-endian host, red in
    the low byte: the same bytes as write_colour's four). The same values, outcomes and counts as
    fragment_kernel (tests/units/test_fragment_path.py holds both to the readable models); fplanes is
    unused (the argument list is fragment_kernel's up to stencil).

    Why a kernel of its own: its loop is small enough to run faster than fragment_kernel's (captured
    calls, the kernels in turns: the bench's draw calls 40.4-46.1 -> 34.8-39.5 ns a fragment, lit-mesh's
    37.0 -> 31.9, Figure 11's lit objects 22.4-23.6 -> 18.7-19.4; the bench's functional run 10% faster);
    the generic test_fragment in this loop, or a stencil-free branch in fragment_kernel's, gave no gain,
    and the stencil steps under a run-time flag here cost plain calls a sixth more time than none
    (reports/speed-note.md). Each build is 4-5 s of a first run's compile, for configs with
    fixed-point interpolation only."""
    words, depth, stencil = borrow(words), borrow(depth), borrow(stencil)
    triangles, planes = borrow(triangles), borrow(planes)
    S, G, code, vertical = raster[RASTER_S], raster[RASTER_G], raster[RASTER_ROUNDING], raster[RASTER_VERTICAL]
    dx, dy = (0, -1) if vertical else (1, 0)
    depth_test, func, depth_write = codes[STATE_DEPTH_TEST] != 0, codes[STATE_DEPTH_FUNC], codes[STATE_DEPTH_WRITE] != 0
    # the stencil test's terms (test_fragment's)
    s_func, s_mask, s_ref, s_max = (codes[STATE_STENCIL_FUNC], codes[STATE_STENCIL_MASK], codes[STATE_STENCIL_REF],
                                    codes[STATE_STENCIL_MAX])
    s_fail, s_zfail, s_zpass = codes[STATE_STENCIL_FAIL], codes[STATE_STENCIL_ZFAIL], codes[STATE_STENCIL_ZPASS]
    s_keep, s_put = ~codes[STATE_STENCIL_WRITEMASK], codes[STATE_STENCIL_WRITEMASK] & s_max
    ns = length.shape[0]
    first, nf = span_offsets(length)
    scale, shift, bias, _, _ = iterator_scales(frac, G, code, False)  # (plain_state: no sign or parity term)
    clamps = 0
    for g in range(g_first, g_last):
        for s in range(ns):
            if not in_group(sx[s], sy[s], vertical, groups, g):
                continue
            t = row[s]
            x, y, i = sx[s], sy[s], first[s]
            # (fragment_kernel's span set-up, written out as there)
            n0, d0, lo0, hi0 = span_start(t, 0, x, y, S, triangles, planes, G, code)
            n1, d1, lo1, hi1 = span_start(t, 1, x, y, S, triangles, planes, G, code)
            n2, d2, lo2, hi2 = span_start(t, 2, x, y, S, triangles, planes, G, code)
            n3, d3, lo3, hi3 = span_start(t, 3, x, y, S, triangles, planes, G, code)
            n4, d4, lo4, hi4 = span_start(t, 4, x, y, S, triangles, planes, G, code)
            n0, n1, n2, n3, n4 = n0 << scale[0], n1 << scale[1], n2 << scale[2], n3 << scale[3], n4 << scale[4]
            if length[s] > 1:  # (a single pixel's step can reach 2**62: fragment_kernel's headroom)
                d0, d1, d2, d3, d4 = d0 << scale[0], d1 << scale[1], d2 << scale[2], d3 << scale[3], d4 << scale[4]
            n0, n1, n2, n3, n4 = n0 + bias, n1 + bias, n2 + bias, n3 + bias, n4 + bias
            # Where no value of the span is clamped (unclamped: its first and last pixels' decide), no
            # fragment's is checked: five clamps a fragment were a quarter of its time (captured calls:
            # Figure 11's plain calls 19.1 -> 13.9 ns a fragment, the bench's 33.8 -> 31.8).
            m = length[s] - 1
            free = (unclamped_z(n0, d0, m, shift, lo0, hi0) and unclamped_r(n1, d1, m, shift, lo1, hi1)
                    and unclamped_g(n2, d2, m, shift, lo2, hi2) and unclamped_b(n3, d3, m, shift, lo3, hi3)
                    and unclamped_a(n4, d4, m, shift, lo4, hi4))
            for k in range(length[s]):
                if free:
                    z, red, green, blue, alpha = n0 >> shift, n1 >> shift, n2 >> shift, n3 >> shift, n4 >> shift
                else:
                    z, c0 = clamp_value(n0 >> shift, lo0, hi0)
                    red, c1 = clamp_value(n1 >> shift, lo1, hi1)
                    green, c2 = clamp_value(n2 >> shift, lo2, hi2)
                    blue, c3 = clamp_value(n3 >> shift, lo3, hi3)
                    alpha, c4 = clamp_value(n4 >> shift, lo4, hi4)
                    clamps += c0 + c1 + c2 + c3 + c4
                n0, n1, n2, n3, n4 = n0 + d0, n1 + d1, n2 + d2, n3 + d3, n4 + d4
                outcome = 0  # test_fragment's steps
                sv = 0
                if PLAIN_STENCIL:
                    sv = np.int64(stencil[y, x])
                    if not plain_stencil_passes(s_func, s_ref & s_mask, sv & s_mask):
                        outcome = 1
                if outcome == 0 and depth_test:
                    d = np.int64(depth[y, x])
                    if not plain_depth_passes(func, z, d):
                        outcome = 2
                    elif depth_write:
                        depth[y, x] = z
                if PLAIN_STENCIL:
                    op = s_zpass if outcome == 0 else s_fail if outcome == 1 else s_zfail
                    if op != 0:
                        stencil[y, x] = (sv & s_keep) | (plain_stencil_value(op, sv, s_ref, s_max) & s_put)
                if outcome == 0:  # (each component's low byte, as write_colour's uint8 stores keep)
                    words[y, x] = np.uint32((red & 255) | ((green & 255) << 8) | ((blue & 255) << 16)
                                            | ((alpha & 255) << 24))
                e = engine_x[x] + engine_y[y]
                engine[i] = e
                result[i] = outcome
                table[g, e, outcome] += 1
                i += 1
                x += dx
                y += dy
    return clamps


stencil_kernel = jit.kernel_copy(plain_kernel, "stencil_kernel", PLAIN_STENCIL=True)


def plain_state(setup: Setup, state: image_engine.FragmentState, n_targets: int) -> bool:
    """Whether a draw call runs plain_kernel (or, with the stencil test on, stencil_kernel): fixed-point
    parameters rounded by one shift (the rounding has no sign or parity term at the one shift
    fragment_kernel rounds by), no blend, every colour component written into one draw buffer, on a
    little-endian host (plain_kernel's 32-bit colour store)."""
    if (setup.interpolation == "llvmpipe" or setup.planes.shape[2] != FRAGMENT_PARAMS
            or state.blend or not all(state.colour_mask) or n_targets != 1 or sys.byteorder != "little"):
        return False
    return _one_shift(tuple(setup.frac_bits.tolist()), setup.iter_frac_bits, setup.iter_rounding)


@functools.lru_cache(maxsize=64)
def _one_shift(frac: tuple, G: int, rounding: str) -> bool:
    """Whether the five parameters' one rounding (iterator_scales) has no sign or parity term: kept per
    fraction bits and rounding (a run has a few; iterator_scales as plain Python cost a draw call 10 us)."""
    *_, neg, odd = iterator_scales(np.array(frac, np.int64), G, ROUNDING_CODE[Rounding(rounding)], False)
    return neg == 0 and odd == 0


_NO_COLOUR = np.zeros((1, 1, 4), np.uint8)  # the colour buffer argument for a buffer not written (never written)


def _run_groups(args: tuple, groups: int, outputs: tuple, kernel=fragment_kernel) -> int:
    """fragment_kernel (or plain_kernel, stencil_kernel, multisample_kernel) over every line group (in_group): in one call, or one
    call per group side by side (jit.run_chunks; the kernel releases the GIL); returns the sum of what
    the calls return. One serial build serves both, where a parallel build (numba's prange) took a
    second compile of the kernel, 60 s on 2 cores, and ran a group at half the serial build's speed."""
    if groups == 1 or not jit.enabled():
        return kernel(*args, groups, 0, groups, *outputs)
    return sum(int(r) for r in jit.run_chunks(lambda g0, g1: kernel(*args, groups, g0, g1, *outputs),
                                              [(g, g + 1) for g in range(groups)]))


@dataclass
class PathResult:
    """What the fragment path did with one draw call's spans."""

    work: SpanWork
    spans_per_sp: np.ndarray  # (n_span_processors,)
    fragments_per_sp: np.ndarray  # (n_span_processors,)
    engine: np.ndarray  # (nf,) int64: each fragment's image engine, fragments in span order
    outcomes: image_engine.FragmentOutcomes


def _engines(spans: Spans, setup: Setup, cfg_raster: RasterConfig, n_span_processors: int, counts: np.ndarray):
    """The span processors and image engines of a draw call's fragments (check_spans), checked against
    the engines' counts array (engines, image_engine.COUNTERS)."""
    n_sp = check_spans(spans, setup, cfg_raster, n_span_processors)
    n_eng = n_sp * cfg_raster.image_engines_per_span_processor
    if counts.shape[0] != n_eng:
        raise ValueError(f"counts has {counts.shape[0]} rows for {n_eng} image engines")
    return n_sp, n_eng


def process(spans: Spans, setup: Setup, cfg_raster: RasterConfig, n_span_processors: int,
            state: image_engine.FragmentState, framebuffer, draw_buffers: tuple[str, ...], counts: np.ndarray,
            groups: int | None = None) -> PathResult:
    """The span processors iterate every span (as span_processor.iterate does; the spans need no start
    values, see area_engine.spans) and hand each fragment to its image engine, which tests and writes
    it (as image_engine.process does), in one pass with no fragment list; the engines' work is added to
    counts (engines, image_engine.COUNTERS). groups: how many line sets run side by side (default:
    one per thread for a large draw call); it never changes a result."""
    return prepare(spans, setup, cfg_raster, n_span_processors, state, framebuffer, draw_buffers, counts, groups)()


def prepare(spans: Spans, setup: Setup, cfg_raster: RasterConfig, n_span_processors: int,
            state: image_engine.FragmentState, framebuffer, draw_buffers: tuple[str, ...], counts: np.ndarray,
            groups: int | None = None) -> Callable[[], PathResult]:
    """process in two halves: its checks of the input now (ValueError), and the span processors' and
    image engines' work when the returned function is called (it raises nothing): the machine's back
    end runs that half behind the draw calls that follow (machine._BackEnd). Until then the arguments
    must not change; the framebuffer's contents are read and written only then. (prepare_runs with
    one run.)"""
    return prepare_runs(spans, setup, cfg_raster, n_span_processors, [(0, spans.n, state)], framebuffer,
                        draw_buffers, counts, groups)


# A batch of draw calls of more than one fragment state (Machine._takes): its spans in runs of one
# state each, every run's fragments through the path in turn, the fragment outcome codes of the k-th
# distinct state offset by 3 k (FragmentOutcomes: one int8 code a fragment, so at most 42 states).
MAX_RUN_STATES = 127 // 3


def state_runs(first: np.ndarray, n: int, states: list) -> list[tuple[int, int, image_engine.FragmentState]]:
    """(first span, end span, state) for each run of consecutive spans whose calls have one fragment
    state (equal states are one): first, each call's first span (nondecreasing: a call's spans follow
    the call before's), n the spans, states each call's fragment state."""
    runs: list[tuple[int, int, image_engine.FragmentState]] = []
    ends = [*first[1:].tolist(), n]
    for a, b, state in zip(first.tolist(), ends, states):
        if a == b:  # (a call without spans)
            continue
        if runs and (runs[-1][2] is state or runs[-1][2] == state):
            runs[-1] = (runs[-1][0], b, runs[-1][2])
        else:
            runs.append((a, b, state))
    return runs


def prepare_runs(spans: Spans, setup: Setup, cfg_raster: RasterConfig, n_span_processors: int, runs: list,
                 framebuffer, draw_buffers: tuple[str, ...], counts: np.ndarray,
                 groups: int | None = None) -> Callable[[], PathResult]:
    """prepare for spans in runs of one fragment state each (state_runs: (first, end, state), in
    order, covering the spans): the function returned runs each run's spans through the kernel of its
    state in turn, each adding its own engines' counts to counts, and gives their result as one draw
    call's, each fragment's outcome code offset by 3 times its state's place among the distinct
    states (whose outcome tables, FragmentOutcomes' accesses and blends, are those places' in turn),
    so that each fragment costs the timing model what its own draw call's would. The same values,
    work and counts as the calls one by one."""
    n_sp, n_eng = _engines(spans, setup, cfg_raster, n_span_processors, counts)
    if setup.planes.shape[2] not in (0, FRAGMENT_PARAMS):
        raise ValueError(f"fragment path: an untextured setup has {FRAGMENT_PARAMS} fixed-point parameters (z, r, g, "
                         f"b, a) or none (llvmpipe's floats), not {setup.planes.shape[2]}")
    # what reads neither the framebuffer's memories nor its contents is made now, by the caller's thread
    # (the machine's back end is the busier one)
    n_ie = cfg_raster.image_engines_per_span_processor
    engine_x, engine_y = interleave.engine_tables(framebuffer.width, framebuffer.height, n_sp, n_ie,
                                                  cfg_raster.image_engine_interleave)
    if len(runs) == 1:
        ends = [int(spans.length.sum())]
    else:
        ends = np.cumsum(spans.length)[[b - 1 for _, b, _ in runs]].tolist()
    nf = ends[-1] if ends else 0
    places: dict = {}  # per distinct state: its place, and what its runs' kernels take of it
    parts = []  # per run: its fragments' first and end, its state, the state's place, the kernel's inputs
    for (a, b, state), f1, f0 in zip(runs, ends, [0, *ends[:-1]]):
        own = places.get(state)
        if own is None:
            writes = any(state.colour_mask)
            own = places[state] = (len(places), writes, pack_raster(setup, len(draw_buffers) if writes else 0),
                                   image_engine.state_codes(state, framebuffer.cfg.stencil_bits),
                                   plain_state(setup, state, len(draw_buffers)))
        place, writes, raster, codes, plain = own
        fixed = (spans.x[a:b], spans.y[a:b], spans.length[a:b], spans.row[a:b], setup.triangles, setup.planes,
                 setup.fplanes, raster, setup.frac_bits, codes, engine_x, engine_y)
        parts.append((f0, f1, state, place, fixed, writes, plain))
    if len(places) > MAX_RUN_STATES:  # pragma: no cover - Machine._takes holds a batch to MAX_RUN_STATES
        raise ValueError(f"fragment path: {len(places)} fragment states in one batch, at most {MAX_RUN_STATES}")
    spans_per_sp = spans_per_processor(spans, n_sp)

    def run() -> PathResult:
        engine, result = np.empty(nf, np.int64), np.empty(nf, np.int8)
        # each run's line groups (the work is its fragments, the threads the running thread's share), and
        # a table of (engine, outcome) counts a state, which its runs' kernels add to: a state's counts,
        # traffic and outcome tables are linear in its table, so one account a state gives the runs'
        threads = jit.threads() if groups is None else groups
        split = [groups if groups is not None else threads if f1 - f0 >= FEED_PARALLEL_MIN else 1
                 for f0, f1, *_ in parts]
        tables: list[np.ndarray] = [None] * len(places)
        for (_, _, _, place, *_), n_groups in zip(parts, split):
            if tables[place] is None or tables[place].shape[0] < n_groups:
                tables[place] = np.zeros((n_groups, n_eng, 3), np.int64)
        clamps = 0
        buffers: dict = {}  # per state's place: its kernel and the memories it works on (made at its first run)
        for (f0, f1, state, place, fixed, writes, plain), n_groups in zip(parts, split):
            outputs = (engine[f0:f1], result[f0:f1], tables[place])
            if place not in buffers:
                targets = [framebuffer.colour[name] for name in draw_buffers] if writes else []
                tested = image_engine.tested_buffers(state, framebuffer)
                if plain:
                    words = targets[0].view(np.uint32).reshape(targets[0].shape[:2])
                    buffers[place] = (stencil_kernel if state.stencil_test else plain_kernel, (*tested, words))
                else:  # (a dummy for a buffer not written)
                    buffers[place] = (fragment_kernel, (*tested, *(targets + targets + [_NO_COLOUR] * 2)[:2]))
            kernel, memories = buffers[place]
            if plain:
                clamps += _run_groups((*fixed, *memories), n_groups, outputs, kernel)
            else:
                # (llvmpipe interpolation's float32 may overflow and make NaNs, as llvmpipe's does; the kernel
                # saturates them. The plain-Python run must not raise on them; the fixed path has no floats.)
                with jit.python_floats(all="ignore"):
                    clamps += _run_groups((*fixed, *memories), n_groups, outputs, kernel)
        if len(places) > 1:  # each fragment's code offset by 3 times its state's place, once for the batch
            offset = np.repeat(np.array([3 * part[3] for part in parts], np.int8), [part[1] - part[0] for part in parts])
            result += offset  # (3 place + 2 <= 127: MAX_RUN_STATES)
        fragments_per_sp, made = 0, []
        for state, table in zip(places, tables):  # (places: the states in their places' order)
            per_engine = table[0] if table.shape[0] == 1 else table.sum(axis=0)
            made.append(image_engine.account(per_engine, result, state, len(draw_buffers), framebuffer, counts))
            fragments_per_sp = fragments_per_sp + per_engine.reshape(n_sp, -1).sum(axis=1)
        outcomes = made[0] if len(made) == 1 else image_engine.FragmentOutcomes(
            result=result, accesses=np.concatenate([o.accesses for o in made]),
            blends=np.concatenate([o.blends for o in made]))
        return PathResult(work=SpanWork(spans=spans.n, fragments=nf, parameter_clamps=int(clamps)),
                          spans_per_sp=spans_per_sp, fragments_per_sp=fragments_per_sp, engine=engine,
                          outcomes=outcomes)

    return run


# ------------------------------------------------------------------------------------- multisample
@helper
def sample_value(t, p, X2, Y2, triangles, planes, F, code):
    """Parameter p of triangle t at a covered sample (doubled subpixel coordinates X2, Y2), rounded once
    from the exact plane (area_engine.plane_numerator) to its output, F bits above the plane's LSB, by
    rounding `code`, clamped to the corner range. Headroom: a covered sample lies in the triangle's
    bounding box, so |numerator| < 2**62 (poly_engine HEADROOM), and the divisor 2 area2 2**F < 2**35
    2**16 = 2**51: their sum stays below 2**63, what round_div_code needs (round_div_fast: the same
    value, by a float estimate where the quotient allows)."""
    v = round_div_fast(plane_numerator(t, p, X2, Y2, triangles, planes), (2 * triangles[TRI_AREA2, t]) << F, code)
    if v < planes[PLANE_MIN, t, p]:  # (never for z, which is exact at a covered sample: a safeguard)
        return planes[PLANE_MIN, t, p]
    if v > planes[PLANE_MAX, t, p]:
        return planes[PLANE_MAX, t, p]
    return v


@jit.kernel
def multisample_kernel(sx, sy, length, row, sample_lo, sample_hi, ox, oy, triangles, planes, raster, frac, codes,
                       engine_x, engine_y, depth, stencil, colour, groups, g_first, g_last, engine, result,
                       per_sample, table, fragment_table):
    """fragment_kernel's walk over multisample spans (area_engine.SampleSpans): every pixel of every
    span, in the same line groups and span order, handed to its image engine with its covered
    samples: sample i of pixel (x, y) is covered when the pixel's index along the span axis lies in the
    sample's run sample_lo[s, i]..sample_hi[s, i] (the Area Engine's exact edge walk per sample).

    One colour per fragment: each colour parameter's exact plane value at the fragment's first covered
    sample in the table's order, rounded once to the output (sample_value; a sample, unlike the pixel
    centre, is inside the triangle, so the value needs no extrapolation and no iteration). Each covered
    sample then has its own z, the exact plane value at the sample rounded once (sample_value), and
    its own stencil and depth tests (image_engine.test_fragment) on its own z and stencil, and a sample
    that passes has its colour written (image_engine.write_colour, blending with its own stored colour)
    into `colour` when RASTER_TARGETS is 1. The sample memory is (height, width * N): pixel x's sample
    i at column x * N + i.

    Per fragment (span order): its engine, its outcome (0 if any sample passed, else 1 if any failed
    the stencil test, else 2: depth failed, or no sample covered) and per_sample (nf, 3) the covered
    samples of each outcome. table (groups, engines, 3) counts covered samples by engine and outcome
    (image_engine.account's table: a covered sample is one fragment's tests and writes),
    fragment_table (groups, engines, 2) the fragments with a covered sample and the empty ones."""
    state = fixed_tuple(codes, STATE_CODES)
    depth, stencil, colour = borrow(depth), borrow(stencil), borrow(colour)
    triangles, planes = borrow(triangles), borrow(planes)
    S, code = raster[RASTER_S], raster[RASTER_ROUNDING]
    vertical, n_targets = raster[RASTER_VERTICAL], raster[RASTER_TARGETS]
    ns = length.shape[0]
    P = planes.shape[2]
    N = ox.shape[0]
    first, nf = span_offsets(length)
    scratch = np.empty((groups, 4, 4), np.int64)
    all_values = np.empty((groups, max(P, 5)), np.int64)
    for g in range(g_first, g_last):
        values = all_values[g]
        src, dst, fs, fd = scratch[g, 0], scratch[g, 1], scratch[g, 2], scratch[g, 3]
        for s in range(ns):
            if not in_group(sx[s], sy[s], vertical, groups, g):
                continue
            t = row[s]
            for k in range(length[s]):
                x = sx[s] if vertical else sx[s] + k
                y = sy[s] - k if vertical else sy[s]
                w = y if vertical else x  # the pixel's index along the span axis
                e = engine_x[x] + engine_y[y]
                i = first[s] + k
                engine[i] = e
                per_sample[i, 0] = 0
                per_sample[i, 1] = 0
                per_sample[i, 2] = 0
                coloured = False
                for j in range(N):
                    if w < sample_lo[s, j] or w > sample_hi[s, j]:
                        continue
                    X2 = 2 * (x * S + ox[j])
                    Y2 = 2 * (y * S + oy[j])
                    if not coloured:  # the fragment's one colour, at its first covered sample
                        for p in range(1, P):
                            values[p] = sample_value(t, p, X2, Y2, triangles, planes, frac[p], code)
                        coloured = True
                    z = sample_value(t, 0, X2, Y2, triangles, planes, frac[0], code)
                    outcome = test_fragment(x * N + j, y, z, depth, stencil, state)
                    if outcome == 0 and n_targets > 0:
                        for c in range(4):
                            src[c] = values[1 + c]
                        write_colour(colour, x * N + j, y, src, dst, fs, fd, state)
                    per_sample[i, outcome] += 1
                    table[g, e, outcome] += 1
                if not coloured:
                    result[i] = 2
                    fragment_table[g, e, 1] += 1
                else:
                    result[i] = 0 if per_sample[i, 0] > 0 else 1 if per_sample[i, 1] > 0 else 2
                    fragment_table[g, e, 0] += 1
    return nf


def process_multisample(spans: SampleSpans, setup: Setup, cfg_raster: RasterConfig, n_span_processors: int,
                        state: image_engine.FragmentState, framebuffer, counts: np.ndarray,
                        groups: int | None = None) -> PathResult:
    """process() for a multisample framebuffer (raster.samples > 1): the span processors iterate the
    multisample spans and each fragment's covered samples are tested and written in the sample memory
    (multisample_kernel). The image engines' counters and the traffic count a covered sample as one
    fragment's tests and writes; the span processors' count fragments (pixels)."""
    n_sp, n_eng = _engines(spans.spans, setup, cfg_raster, n_span_processors, counts)
    if setup.n_params < 5:  # pragma: no cover - the fixed-point setup always has z, r, g, b, a
        raise ValueError("multisample: the setup has no fixed-point planes (raster.interpolation must be fixed)")
    memory = framebuffer.samples
    N = memory.n
    if spans.sample_lo.shape[1] != N:
        raise ValueError(f"multisample: the spans have {spans.sample_lo.shape[1]} samples, the memory {N}")
    sp = spans.spans
    nf = int(sp.length.sum())
    if groups is None:
        groups = jit.threads() if nf * N >= FEED_PARALLEL_MIN else 1
    engine, result = np.empty(nf, np.int64), np.empty(nf, np.int8)
    per_sample = np.empty((nf, 3), np.int8)  # at most MAX_SAMPLES = 16 samples per outcome
    table = np.zeros((groups, n_eng, 3), np.int64)
    fragment_table = np.zeros((groups, n_eng, 2), np.int64)
    n_targets = 1 if any(state.colour_mask) else 0
    engine_x, engine_y = interleave.engine_tables(framebuffer.width, framebuffer.height, n_sp,
                                                  cfg_raster.image_engines_per_span_processor,
                                                  cfg_raster.image_engine_interleave)
    codes = image_engine.state_codes(state, framebuffer.cfg.stencil_bits)
    depth, stencil = image_engine.tested_buffers(state, memory)
    ox = np.array([p[0] for p in memory.positions], np.int64)
    oy = np.array([p[1] for p in memory.positions], np.int64)
    args = (sp.x, sp.y, sp.length, sp.row, spans.sample_lo, spans.sample_hi, ox, oy, setup.triangles, setup.planes,
            pack_raster(setup, n_targets), setup.frac_bits, codes, engine_x, engine_y, depth, stencil, memory.colour)
    outputs = (engine, result, per_sample, table, fragment_table)
    _run_groups(args, groups, outputs, multisample_kernel)
    per_engine = table.sum(axis=0)
    before = np.array([(b.bytes_read, b.bytes_written) for b in framebuffer.traffic.buffers.values()], np.int64)
    outcomes = image_engine.account(per_engine, result, state, n_targets, framebuffer, counts)
    after = np.array([(b.bytes_read, b.bytes_written) for b in framebuffer.traffic.buffers.values()], np.int64)
    memory.count_fragments((after - before)[:, 0], (after - before)[:, 1])
    outcomes.per_sample = per_sample
    frags = fragment_table.sum(axis=0)
    work = memory.work
    work.fragments += int(frags[:, 0].sum())
    work.empty_fragments += int(frags[:, 1].sum())
    work.samples_covered += int(per_engine.sum())
    work.samples_passed += int(per_engine[:, 0].sum())
    work.sample_runs += spans.sample_runs
    return PathResult(work=SpanWork(spans=sp.n, fragments=nf, parameter_clamps=0),
                      spans_per_sp=spans_per_processor(sp, n_sp),
                      fragments_per_sp=frags.sum(axis=1).reshape(n_sp, -1).sum(axis=1),
                      engine=engine, outcomes=outcomes)


# ------------------------------------------------------------------------------------- texturing
TEXEL_BYTES = 4  # a texel as the texture memory holds it: RGBA, 8 bits each (every format expanded; an estimate)


def process_textured(spans: Spans, setup: Setup, cfg_raster: RasterConfig, n_span_processors: int,
                     state: image_engine.FragmentState, framebuffer, draw_buffers: tuple[str, ...], counts: np.ndarray,
                     texturing, cfg_texture) -> tuple[PathResult, texture.TextureWork]:
    """A textured draw call's fragments: the span processors iterate each fragment's depth, colour and
    texture coordinates with their derivatives (span_processor.textured_spans_*), the image engines
    look the texel up and combine it with the colour (texture), then test and write the fragments
    (image_engine.process). The same units as process, in stages over arrays of the draw call's
    fragments rather than fused: only textured draw calls pay for the arrays."""
    n_sp, n_eng = _engines(spans, setup, cfg_raster, n_span_processors, counts)
    tex, sampler = texturing.texture, texturing.sampler
    vertical = spans.span_direction == "vertical"
    if setup.interpolation == "llvmpipe":
        with np.errstate(all="ignore"):  # llvmpipe's float32 arithmetic, infinities and NaNs included
            x, y, _, z, colour32, st, deriv, clamps = span_processor.textured_spans_llvmpipe(
                spans.x, spans.y, spans.length, spans.row, setup.fplanes, vertical, setup.window_height,
                setup.perspective, cfg_raster.perspective_correct, setup.depth_max)
            lod = texture.lod_llvmpipe(deriv[:, 0], deriv[:, 1], deriv[:, 2], deriv[:, 3], tex.width, tex.height)
            _, texel, work, texels = texture.sample_llvmpipe_full(tex, sampler, st[:, 0], st[:, 1], lod)
            rgba = texture.environment_llvmpipe(texturing.env_mode, tex.format, colour32, texel,
                                                np.array(texturing.env_colour, np.float32))
    else:
        fc = cfg_texture.coord_frac_bits
        x, y, _, values, uv, deriv, clamps = span_processor.textured_spans_fixed(
            spans.x, spans.y, spans.length, spans.row, setup.triangles, setup.planes, setup.frac_bits,
            setup.iter_frac_bits, ROUNDING_CODE[Rounding(setup.iter_rounding)], vertical, 1 << setup.subpixel_bits,
            setup.tex_offsets, TEX_D_BITS + fc - TEX_N_BITS)
        z = values[:, 0]
        lod = texture.lod_fixed(deriv[:, 0], deriv[:, 1], deriv[:, 2], deriv[:, 3], cfg_texture)
        texel, work, texels = texture.sample_fixed_counts(tex, sampler, uv[:, 0], uv[:, 1], lod, cfg_texture)
        env = np.rint(np.array(texturing.env_colour) * 255).astype(np.int64)  # GL float to unorm8: nearest, ties even
        rgba = texture.environment_fixed(texturing.env_mode, tex.format, np.ascontiguousarray(values[:, 1:]),
                                         texel, env)
    engine_x, engine_y = interleave.engine_tables(framebuffer.width, framebuffer.height, n_sp,
                                                  cfg_raster.image_engines_per_span_processor,
                                                  cfg_raster.image_engine_interleave)
    engine = engine_x[x] + engine_y[y]
    outcomes = image_engine.process(x, y, z, rgba, state, framebuffer, draw_buffers, engine, counts)
    outcomes.texels = texels
    framebuffer.traffic.read("texture", int(texels.sum()) * TEXEL_BYTES)
    per_engine = np.bincount(engine, minlength=n_eng)
    return PathResult(work=SpanWork(spans=spans.n, fragments=int(x.shape[0]), parameter_clamps=int(clamps)),
                      spans_per_sp=spans_per_processor(spans, n_sp),
                      fragments_per_sp=per_engine.reshape(n_sp, -1).sum(axis=1), engine=engine,
                      outcomes=outcomes), work
