"""The Span Processors on their own: parameter iteration along each span, and the column interleave.

Expectations come from span_processor's definition and the exact plane (raster_definitions): the k-th
pixel of a span takes R((start_q + k slope_q) / 2**G) clamped to the triangle's corner range, which is
within (k + 1) e 2**-G of the exact plane value at the pixel's centre; a span processor owns the
columns x mod n. test_each_value_is_the_rounded_running_sum_clamped iterates spans made up here, so
it needs no Area Engine.
"""

from __future__ import annotations

import contextlib
from collections import Counter
from fractions import Fraction

import numpy as np
import pytest
from hypothesis import assume, given, settings, strategies as st

from archsim.core import jit
from archsim.core.fixedpoint import Rounding, round_fraction
from archsim.units.area_engine import Spans, spans
from archsim.units.poly_engine import setup
from archsim.units.span_processor import iterate, spans_per_processor, unclamped, unorm_f32
from tests.units.raster_definitions import (DIRECTIONS, NEAREST, P, ZMAX, bounding_box, centre, check_values,
                                            directions, iterated, plane_value, raster, rasterize, roundings,
                                            small_triangles, ties, zero_values)


@st.composite
def made_up_spans(draw):
    """(cfg, setup, spans, n_sp): spans over a few set-up triangles made up here (any start pixel and
    length, start values up to 4 LSB outside the corner range, so that the clamp acts), kept within
    the iteration's headroom (k |slope_q| < 2**41, poly_engine HEADROOM)."""
    sb, X, Y, V = draw(small_triangles(max_pixels=12))
    G = draw(st.integers(0, min(16, 20 - sb)))
    cfg = raster(draw(ties), draw(directions), G, draw(roundings))
    s = setup(X, Y, V, cfg, sb, draw(st.lists(st.integers(0, 16), min_size=P, max_size=P)))
    assume(s.n > 0)
    ns = draw(st.integers(0, 8))
    row = np.array([draw(st.integers(0, s.n - 1)) for _ in range(ns)], np.int64)
    length = np.array([draw(st.integers(1, 24)) for _ in range(ns)], np.int64)
    assume(all((n - 1) * int(abs(s.slope_q[r]).max()) < 2**40 for r, n in zip(row, length)))
    start_q = np.array([[draw(st.integers(int(s.pmin[r, p] - 4) << (G + int(s.frac_bits[p])),
                                          int(s.pmax[r, p] + 4) << (G + int(s.frac_bits[p])))) for p in range(P)]
                        for r in row], np.int64).reshape(ns, P)
    xy = st.integers(-20, 20)
    sp = Spans(tri=s.tri[row], row=row, x=np.array([draw(xy) for _ in range(ns)], np.int64),
               y=np.array([draw(xy) for _ in range(ns)], np.int64), length=length, start_q=start_q,
               span_direction=cfg.span_direction)
    return cfg, s, sp, draw(st.integers(1, 7))


@settings(max_examples=100)
@given(made_up_spans())
def test_each_value_is_the_rounded_running_sum_clamped(case):
    cfg, s, sp, n_sp = case
    fr = iterate(sp, s, cfg, n_sp)
    want, clamps = iterated(sp, s, cfg)
    got = list(zip(fr.x.tolist(), fr.y.tolist(), fr.tri.tolist(), fr.values.tolist()))
    assert got == want  # span order, each span in stepping order
    assert (fr.work.spans, fr.work.fragments, fr.work.parameter_clamps) == (sp.n, len(want), clamps)
    assert fr.spans_per_sp.tolist() == [sum(int(x) % n_sp == i for x in sp.x) for i in range(n_sp)]
    assert fr.fragments_per_sp.tolist() == [sum(w[0] % n_sp == i for w in want) for i in range(n_sp)]


def test_iterate_refuses_a_setup_of_another_config_or_no_span_processors():
    """(Moved from the Poly Engine's headroom test.)"""
    cfg = raster()
    s = setup(np.array([[0, 8, 0]]), np.array([[0, 0, 8]]), zero_values(1), cfg, 3)
    with pytest.raises(ValueError, match="raster config"):
        iterate(spans(s, (0, 0, 4, 4), cfg, 3), s, raster(G=8), 5)
    with pytest.raises(ValueError, match="n_span_processors"):
        iterate(spans(s, (0, 0, 4, 4), cfg, 3), s, cfg, 0)


@settings(max_examples=60)
@given(small_triangles(max_pixels=12), ties, directions, st.integers(0, 16), roundings,
       st.lists(st.integers(0, 16), min_size=P, max_size=P))
def test_values_are_the_exact_plane_within_the_error_bound_and_within_the_corner_range(
        tri, tie, direction, G, rounding, frac):
    """frac: each parameter's bits below its output LSB (colours with geometry.colour_frac_bits)."""
    sb, X, Y, V = tri
    G = min(G, 20 - sb)  # the slopes' headroom: subpixel_bits + iter_frac_bits <= 20
    cfg = raster(tie, direction, G, rounding)
    box = bounding_box(X, Y, 1 << sb)
    s, sp, fr = rasterize(X, Y, V, cfg, sb, box, frac=frac)
    check_values(sb, X, Y, V, cfg, s, sp, fr)
    # Before clamping: the running value is within (k+1) * e * 2**-G of an exact value that lies in the
    # corner range [pmin, pmax] (a covered centre is inside the triangle). With a nearest rounding,
    # e = 1/2, and every span shorter than 2**G pixels keeps that below half an LSB, so the rounded
    # value is already in range and the clamp never acts: iter_frac_bits = 12 needs no clamp on spans
    # up to 4095 pixels (the VGX's 1024-pixel columns need 11 bits; an 8192-pixel span 14). Directed
    # roundings can step one LSB outside (floor of pmin - tiny), so they need the clamp.
    # (With fraction bits the range's ends are rounded corner values, which a value within the bound can
    # round past: the clamp then acts, as check_values allows.)
    if sp.n and rounding in NEAREST and int(sp.length.max()) < 2**G and not any(frac):
        assert fr.work.parameter_clamps == 0


def test_clamps_are_counted_where_slope_precision_runs_out():
    # G = 0: a slope of 0.5 LSB per pixel rounds to 1 (nearest-up), so a long span overshoots its range
    X, Y = [[0, 64 * 8, 0]], [[0, 0, 8 * 8]]
    V = zero_values(1)
    V[0, 1, 1] = 32  # r rises by 32 over 64 pixels: 0.5 per pixel
    cfg = raster("bottom-left", "horizontal", 0, "nearest-up")
    s, sp, fr = rasterize(X, Y, V, cfg, 3, (0, 0, 64, 8))
    assert s.slope_q[0, 1] == 1
    assert fr.work.parameter_clamps > 0
    assert fr.values[:, 1].min() >= 0 and fr.values[:, 1].max() <= 32
    fr12 = rasterize(X, Y, V, raster("bottom-left", "horizontal", 12, "nearest-up"), 3, (0, 0, 64, 8))[2]
    assert fr12.work.parameter_clamps == 0


@settings(max_examples=30)
@given(small_triangles(max_pixels=20), ties, directions, st.integers(1, 7))
def test_span_order_stepping_order_and_span_processor_counts(tri, tie, direction, n_sp):
    sb, X, Y, V = tri
    box = bounding_box(X, Y, 1 << sb)
    _, sp, fr = rasterize(X, Y, V, raster(tie, direction), sb, box, n_sp)
    line = sp.x if direction == "vertical" else sp.y
    assert np.all(np.diff(sp.tri) >= 0)
    same = np.diff(sp.tri) == 0
    assert np.all(np.diff(line)[same] > 0)  # one span per line, lines in increasing order
    sid = np.repeat(np.arange(sp.n), sp.length)
    d = np.diff(fr.y if direction == "vertical" else fr.x)[sid[1:] == sid[:-1]]
    assert np.all(d == (-1 if direction == "vertical" else 1))  # top to bottom, or left to right
    assert fr.spans_per_sp.sum() == sp.n and fr.fragments_per_sp.sum() == fr.n
    assert np.array_equal(fr.fragments_per_sp, np.bincount(fr.x % n_sp, minlength=n_sp))
    assert np.array_equal(fr.spans_per_sp, np.bincount(sp.x % n_sp, minlength=n_sp))


def test_a_one_pixel_wide_vertical_sliver_lands_on_one_span_processor():
    # x extent 57..63 holds only the centre of column 7 (x = 60): every fragment goes to span processor 2
    X, Y = [[57, 63, 60]], [[0, 0, 400]]
    for direction in DIRECTIONS:
        s, sp, fr = rasterize(X, Y, zero_values(1), raster(direction=direction), 3, (0, 0, 64, 64))
        assert fr.n > 40 and set(fr.x.tolist()) == {7}
        assert fr.fragments_per_sp.tolist() == [0, 0, fr.n, 0, 0]
        assert fr.spans_per_sp.tolist() == [0, 0, sp.n, 0, 0]
        assert sp.n == (1 if direction == "vertical" else fr.n)
        assert (sp.work.columns_stepped, sp.work.rows_stepped) == ((1, 0) if direction == "vertical" else (0, 50))


# --------------------------------------------------------------- intersecting and coplanar z


def z_by_pixel(sb, X, Y, V, cfg, box):
    """{(x, y): (z, exact z, bound)} for the one triangle given."""
    s, sp, fr = rasterize(X, Y, V, cfg, sb, box)
    S, G, e = 1 << sb, cfg.iter_frac_bits, Rounding(cfg.iter_rounding).max_error
    k = np.arange(fr.n) - np.repeat(np.cumsum(sp.length) - sp.length, sp.length)
    out = {}
    for j in range(fr.n):
        pt = centre(int(fr.x[j]), int(fr.y[j]), S)
        out[int(fr.x[j]), int(fr.y[j])] = (int(fr.values[j, 0]), plane_value(X[0], Y[0], V[0, :, 0], pt),
                                           (int(k[j]) + 1) * e / 2**G)
    return out


@pytest.mark.parametrize("direction", DIRECTIONS)
@pytest.mark.parametrize("G", [4, 12])
def test_intersecting_triangles_meet_along_a_sharp_line(direction, G):
    # two big triangles whose z planes cross along a line through the middle of the box
    sb, box = 3, (0, 0, 48, 48)
    cfg = raster("bottom-left", direction, G, "nearest-even")
    # A: z rises with x across the whole box; B: a plane close to A's, tilted so that they cross along a
    # slanted line (B - A goes from +300 at the lower left to about -3000 far right)
    zero = [0] * (P - 1)
    A = (np.array([[-8, 1600, -8]]), np.array([[-8, -8, 1600]]), np.array([[[0] + zero, [ZMAX] + zero, [0] + zero]]))
    a_at = [ZMAX * (x + 8) // 1608 for x in (0, 1600, 0)]
    B = (np.array([[0, 1600, 0]]), np.array([[-16, -16, 1600]]),
         np.array([[[a_at[0] + 300] + zero, [a_at[1] - 3000] + zero, [a_at[2] + 100] + zero]]))
    za, zb = z_by_pixel(sb, *A, cfg, box), z_by_pixel(sb, *B, cfg, box)
    both = za.keys() & zb.keys()
    assert len(both) > 1000
    signs = Counter()
    for px in both:
        (z1, e1, b1), (z2, e2, b2) = za[px], zb[px]
        exact = e1 - e2
        band = b1 + b2 + 1  # each iterated value within its bound, then within 1/2 of that once rounded
        if exact > band:
            assert z1 > z2
        elif exact < -band:
            assert z1 < z2
        else:
            signs["band"] += 1
        signs[np.sign(exact)] += 1
    assert signs[1] > 100 and signs[-1] > 100  # the line really crosses the box
    assert signs["band"] < 48 * 4  # the band is a few pixels wide along a 48-pixel line


@pytest.mark.parametrize("direction", DIRECTIONS)
def test_coplanar_triangles_agree_where_they_overlap(direction):
    # z = 1000 + (7x + 5y) / 3 (subpixel units), corners on multiples of 3 so every corner is on the plane
    sb, box = 3, (0, 0, 40, 40)
    cfg = raster("bottom-left", direction, 12, "nearest-up")

    def tri(xs, ys):
        return (np.array([xs]), np.array([ys]),
                np.array([[[1000 + (7 * x + 5 * y) // 3] + [0] * 4 for x, y in zip(xs, ys)]]))

    za = z_by_pixel(sb, *tri([0, 300, 0], [0, 0, 300]), cfg, box)
    zb = z_by_pixel(sb, *tri([30, 318, 150], [6, 120, 309]), cfg, box)
    both = za.keys() & zb.keys()
    assert len(both) > 200
    for px in both:
        (z1, e1, b1), (z2, e2, b2) = za[px], zb[px]
        assert e1 == e2
        R = Rounding("nearest-up")
        lo, hi = round_fraction(e1 - max(b1, b2), R), round_fraction(e1 + max(b1, b2), R)
        assert lo <= z1 <= hi and lo <= z2 <= hi and hi - lo <= 1


@settings(max_examples=300)
@given(v=st.one_of(st.floats(width=32), st.floats(-2.0, 2.0, width=32)), scale=st.sampled_from([255, 2**16 - 1, 2**24 - 1]))
def test_llvmpipe_conversion_is_the_float32_product_rounded_half_even_and_saturated(v, scale):
    """unorm_f32: f32(v * scale), then round-half-even, then saturated to [0, scale]; NaN gives 0."""
    with np.errstate(over="ignore", invalid="ignore"):  # inf and NaN are cases here
        got, saturated = unorm_f32(np.float32(v), scale)
        product = np.float32(np.float32(v) * np.float32(scale))
    if np.isnan(product):
        assert (got, saturated) == (0, 1)
        return
    exact = round_fraction(Fraction(float(product)), Rounding.NEAREST_EVEN) if np.isfinite(product) else (
        scale + 1 if product > 0 else -1)
    assert got == min(max(exact, 0), scale) and saturated == int(not 0 <= exact <= scale), (v, scale, got, exact)


@given(st.lists(st.integers(-3000, 3000), max_size=60), st.integers(1, 12))
def test_each_span_counts_at_its_start_columns_processor(columns, n_sp):
    """spans_per_processor (by column, then folded) counts a span at its start column mod n_sp, for any
    columns (a clip box's may be negative) and processor count, none included."""
    sp = Spans(tri=np.zeros(len(columns), np.int64), row=np.zeros(len(columns), np.int64),
               x=np.array(columns, np.int64), y=np.zeros(len(columns), np.int64),
               length=np.ones(len(columns), np.int64), start_q=None, span_direction="vertical")
    want = [sum(x % n_sp == i for x in columns) for i in range(n_sp)]
    for plain_python in (False, True):  # (its kernel, compiled and as plain Python)
        with jit.disabled() if plain_python else contextlib.nullcontext():
            got = spans_per_processor(sp, n_sp)
        assert got.dtype == np.int64 and got.tolist() == want


@settings(max_examples=500)
@given(st.integers(-2**56, 2**56), st.integers(-2**41, 2**41), st.integers(0, 40), st.integers(0, 40),
       st.integers(-3, 3), st.integers(0, 6), st.data())
def test_a_spans_first_and_last_values_decide_whether_any_is_clamped(n, d, m, shift, lo_off, width, data):
    """unclamped (the plain kernels' test of a span): its answer is whether every value (n + k d) >> shift,
    k = 0..m, lies in [lo, hi], for ranges around the span's first value (both answers come up)."""
    if m > 0:  # (within a span's headroom: m |d| below 2**57)
        d = d // m
    values = [(n + k * d) >> shift for k in range(m + 1)]
    lo = values[0] + lo_off - data.draw(st.integers(0, 3))
    hi = lo + width + data.draw(st.integers(0, 2 * abs(values[-1] - values[0]) + 1))
    assert unclamped(np.int64(n), np.int64(d), m, shift, lo, hi) == all(lo <= v <= hi for v in values)

