"""The Span Processors: parameter iteration along each span, and the column interleave.

What is modelled: the VGX has 5 span processors; span processor i owns the screen columns x with
x mod 5 == i (pstech/13) and iterates each vertical span from its top pixel down (SkyWriter tech
report 9). A span's parameters start at the Area Engine's exact start value and add the Poly
Engine's per-pixel slope once per pixel, both with iter_frac_bits below the parameter LSB; the
output is the running value rounded to an integer by iter_rounding, clamped to the triangle's corner
range. Integer addition is exact, so the k-th pixel's value is start + k*slope, which the kernel
computes directly (bit-identical to stepping).

Error bound (nearest roundings; directed ones double it): start and slope are each within
2**-(G+1) LSB of exact, so the running value at step k is within (k+1) * 2**-(G+1) of the exact
plane value at that pixel's centre, before the output rounding. Since the exact value of a covered
sample lies in [pmin, pmax], a span shorter than 2**G pixels never needs the clamp with a nearest
rounding (the error stays below half an LSB); clamps count where slope precision ran out.

iterate gives a draw call's fragments as a list (the unit on its own); iterate_and_write, what the
machine runs, hands each fragment to its image engine as it is iterated, in one parallel kernel, and
keeps only each fragment's engine and outcome (for the timing model) and the work counts.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from archsim.units import image_engine
from archsim.units.area_engine import Spans, start_operands, start_value
from archsim.core.config import RasterConfig
from archsim.core import jit
from archsim.core.jit import helper, prange
from archsim.core.fixedpoint import ROUNDING_CODE, Rounding, round_shift_code
from archsim.units.image_engine import test_fragment, write_colour
from archsim.units.poly_engine import Setup, check_matches
from archsim.core.stats import WorkRecord, counter


@dataclass
class SpanWork(WorkRecord):
    """The span processors' work in one draw call (or summed over many), all processors together."""

    spans: int = counter("spans", "spans iterated")
    fragments: int = counter("fragments", "pixels iterated (fragments handed to the image engines)")
    parameter_clamps: int = counter("values", "iterated parameter values clamped to the triangle's corner range")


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
def span_value(start, slope, k, lo, hi, G, code):
    """The k-th pixel's value of a span: R((start + k slope) / 2**G), clamped to [lo, hi]; returns
    (value, 1 if it was clamped else 0). Headroom: k |slope| < 2**41 (poly_engine HEADROOM, last item),
    so start + k slope stays in int64."""
    v = round_shift_code(start + k * slope, G, code)
    if v < lo:
        return lo, 1
    if v > hi:
        return hi, 1
    return v, 0


@jit.kernel(parallel=True)
def iterate_spans(sx, sy, length, row, start_q, slope_q, pmin, pmax, G, code, vertical):
    """Every span's fragments in stepping order: value_k = R((start_q + k slope_q) / 2**G), clamped.

    Spans are independent (each writes its own fragments, from its offset: a parallel loop); the
    clamp count is a sum. Returns x, y, the span of each fragment, the values and the number of
    clamped values.
    """
    ns = length.shape[0]
    P = start_q.shape[1]
    first, nf = span_offsets(length)
    x = np.empty(nf, np.int64)
    y = np.empty(nf, np.int64)
    sid = np.empty(nf, np.int64)
    values = np.empty((nf, P), np.int64)
    clamps = 0
    for s in prange(ns):
        t = row[s]
        i = first[s]
        for k in range(length[s]):
            for p in range(P):
                v, clamped = span_value(start_q[s, p], slope_q[t, p], k, pmin[t, p], pmax[t, p], G, code)
                values[i, p] = v
                clamps += clamped
            x[i] = sx[s] if vertical else sx[s] + k
            y[i] = sy[s] - k if vertical else sy[s]
            sid[i] = s
            i += 1
    return x, y, sid, values, clamps


def iterate(spans: Spans, setup: Setup, cfg_raster: RasterConfig, n_span_processors: int) -> Fragments:
    """Iterate every span: value_k = R((start_q + k*slope_q) / 2**G), clamped to [pmin, pmax]."""
    check_matches(setup, cfg_raster, "span processors")
    if spans.span_direction != setup.span_direction:
        raise ValueError(f"span processors: spans are {spans.span_direction} but the setup's slopes are "
                         f"{setup.span_direction}")
    if not isinstance(n_span_processors, (int, np.integer)) or n_span_processors < 1:
        raise ValueError(f"n_span_processors must be a positive integer, not {n_span_processors!r}")
    n_sp = int(n_span_processors)
    G = setup.iter_frac_bits
    rounding = Rounding(setup.iter_rounding)

    x, y, sid, values, clamps = iterate_spans(
        spans.x, spans.y, spans.length, spans.row, spans.start_q, setup.slope_q, setup.pmin, setup.pmax, G,
        ROUNDING_CODE[rounding], spans.span_direction == "vertical")
    nf = x.shape[0]
    fragments_per_sp = np.bincount(x % n_sp, minlength=n_sp).astype(np.int64)
    spans_per_sp = np.bincount(spans.x % n_sp, minlength=n_sp).astype(np.int64)
    work = SpanWork(spans=spans.n, fragments=nf, parameter_clamps=clamps)
    return Fragments(x=x, y=y, tri=spans.tri[sid], values=values, spans_per_sp=spans_per_sp,
                     fragments_per_sp=fragments_per_sp, work=work)


# Fragments from which iterate_and_write splits a draw call over the threads: below it waking them costs
# more than the split saves (Figure 11's 4,000-fragment draw calls took 0.28 ms split in two against
# 0.15 ms in one, on 2 cores).
FEED_PARALLEL_MIN = 16384


@jit.kernel(parallel=True)
def iterate_to_engines(length, sx, sy, row, S, cx, cy, v0, area2, nx, ny, slope_q, pmin, pmax, G, code, vertical,
                       groups, engine_x, engine_y, depth, stencil, depth_test, depth_func, depth_write, stencil_test,
                       stencil_func, stencil_ref, stencil_mask, op_fail, op_zfail, op_zpass, stencil_writemask,
                       stencil_max, colour0, colour1, n_targets, blend, src_factor, dst_factor, mask, engine, result,
                       table):
    """Every span iterated as iterate_spans does, from the Area Engine's start values
    (area_engine.start_value with its operands S ... ny, computed here where they are consumed), each
    fragment handed straight to its image engine (image_engine.test_fragment, then write_colour into
    the n_targets colour buffers), as the hardware's span processors feed their engines: no list of
    fragments is kept.

    Fragments of one pixel must meet the engines in order, and pixels of different columns mod
    `groups` are disjoint, so the pixels are split into `groups` sets by column (x mod groups) and each
    set is walked in span order by its own iteration of a parallel loop: the result is the same for
    every number of groups. Writes each fragment's engine and outcome (0 passed, 1 stencil failed, 2
    depth failed) at its index in span order, and per group the (engine, outcome) counts into table
    (groups, engines, 3); returns the number of clamped values. A pixel's engine is engine_x[x] +
    engine_y[y] (image_engine.engine_code is a sum of a column's part and a row's part), two lookups
    in place of three integer divisions per fragment."""
    ns = length.shape[0]
    P = v0.shape[1]
    first, nf = span_offsets(length)
    clamps = 0
    all_starts = np.empty((groups, P), np.int64)
    scratch = np.empty((groups, 4, 4), np.int64)  # per group: source, destination and the two factors
    all_values = np.empty((groups, P), np.int64)
    for g in prange(groups):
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
                    start[p] = start_value(t, p, sx[s], sy[s], S, cx, cy, v0, area2, nx, ny, G, code)
            for k in range(k0, length[s], step):
                for p in range(P):
                    v, clamped = span_value(start[p], slope_q[t, p], k, pmin[t, p], pmax[t, p], G, code)
                    values[p] = v
                    clamps += clamped
                x = sx[s] if vertical else sx[s] + k
                y = sy[s] - k if vertical else sy[s]
                outcome = test_fragment(x, y, values[0], depth, stencil, depth_test, depth_func, depth_write,
                                        stencil_test, stencil_func, stencil_ref, stencil_mask, op_fail, op_zfail,
                                        op_zpass, stencil_writemask, stencil_max)
                if outcome == 0:
                    for target in range(n_targets):
                        for c in range(4):
                            src[c] = values[1 + c]
                        write_colour(colour0 if target == 0 else colour1, x, y, src, dst, fs, fd, blend,
                                     src_factor, dst_factor, mask)
                e = engine_x[x] + engine_y[y]
                i = first[s] + k
                engine[i] = e
                result[i] = outcome
                table[g, e, outcome] += 1
    return clamps


@dataclass
class EngineFeed:
    """What iterate_and_write did with one draw call's spans."""

    work: SpanWork
    spans_per_sp: np.ndarray  # (n_span_processors,)
    fragments_per_sp: np.ndarray  # (n_span_processors,)
    engine: np.ndarray  # (nf,) int64: each fragment's image engine, fragments in span order
    outcomes: image_engine.FragmentOutcomes


def iterate_and_write(spans: Spans, setup: Setup, cfg_raster: RasterConfig, n_span_processors: int,
                      state: image_engine.FragmentState, framebuffer, draw_buffers: tuple[str, ...],
                      counts: np.ndarray, groups: int | None = None) -> EngineFeed:
    """The span processors iterate every span (as iterate does; the spans need no start values, see
    area_engine.spans) and hand each fragment to its image
    engine, which tests and writes it (as image_engine.process does), in one pass with no fragment
    list; the engines' work is added to counts (engines, COUNTERS). groups: how many column sets
    run side by side (default: one per thread for a large draw call); it never changes a result."""
    check_matches(setup, cfg_raster, "span processors")
    if spans.span_direction != setup.span_direction:
        raise ValueError(f"span processors: spans are {spans.span_direction} but the setup's slopes are "
                         f"{setup.span_direction}")
    n_sp, n_ie = int(n_span_processors), cfg_raster.image_engines_per_span_processor
    n_eng = n_sp * n_ie
    if counts.shape[0] != n_eng:
        raise ValueError(f"counts has {counts.shape[0]} rows for {n_eng} image engines")
    nf = int(spans.length.sum())
    if groups is None:  # the work is the fragments
        groups = jit.threads() if nf >= FEED_PARALLEL_MIN else 1
    engine, result = np.empty(nf, np.int64), np.empty(nf, np.int8)
    table = np.zeros((groups, n_eng, 3), np.int64)
    writes, *colour = image_engine.colour_args(state)
    targets = [framebuffer.colour[name] for name in draw_buffers] if writes else []
    buffers = (targets + targets + [np.zeros((1, 1, 4), np.uint8)] * 2)[:2]
    clamps = iterate_to_engines.run(
        groups > 1,
        spans.length, spans.x, spans.y, spans.row, *start_operands(setup)[:-2], setup.slope_q, setup.pmin, setup.pmax,
        setup.iter_frac_bits, ROUNDING_CODE[Rounding(setup.iter_rounding)], spans.span_direction == "vertical",
        groups, *image_engine.engine_tables(framebuffer.width, framebuffer.height, n_sp, n_ie,
                                            cfg_raster.image_engine_interleave),
        *image_engine.test_args(state, framebuffer), *buffers, len(targets), *colour, engine, result, table)
    per_engine = table.sum(axis=0)
    outcomes = image_engine.account(per_engine, result, state, len(draw_buffers), framebuffer, counts)
    return EngineFeed(work=SpanWork(spans=spans.n, fragments=nf, parameter_clamps=int(clamps)),
                      spans_per_sp=np.bincount(spans.x % n_sp, minlength=n_sp).astype(np.int64),
                      fragments_per_sp=per_engine.sum(axis=1).reshape(n_sp, n_ie).sum(axis=1),
                      engine=engine, outcomes=outcomes)
