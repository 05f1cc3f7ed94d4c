"""The Area Engine on its own: which pixels each triangle covers (its spans), and their start values.

Expectations come from the definitions of section 2.3 of the paper (Point Sampling) and RasterConfig's
tie rules, computed here with exact integers and rationals (raster_definitions): a pixel is covered
when its centre is inside the triangle or on an edge that owns it; a tiling covers every pixel of its
union once; a span starts at the exactly rounded plane value of its first pixel's centre. Most tests
look at the covered pixels through the span processors' fragments (span_processor.iterate, whose
pixels are the spans' by its own tests); test_spans_are_the_covered_runs_of_each_line reads the
spans alone.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from archsim.core import jit
from archsim.core.config import ROUNDINGS
from archsim.core.fixedpoint import Rounding, round_fraction
from archsim.units.area_engine import edge_walk, spans
from archsim.units.poly_engine import setup
from archsim.units.span_processor import iterate
from tests.units.raster_definitions import (DIRECTIONS, LIMIT, P, TIES, ZMAX, bounding_box, centre, check_values,
                                            counts, covered, covers, directions, meshes, permuted, pixel_set,
                                            plane_value, raster, rasterize, reference_pixels, roundings,
                                            small_triangles, take, ties, union_expectation, zero_values)


@settings(max_examples=80)
@given(small_triangles(max_pixels=12), ties, directions, st.integers(0, 16), roundings)
def test_spans_are_the_covered_runs_of_each_line(tri, tie, direction, G, rounding):
    """Each span is a run of covered pixels on one line whose neighbours beyond both ends are not
    covered (or outside the box), one span per triangle and line, together every covered pixel once;
    each starts at the exactly rounded plane value at its first pixel's centre."""
    sb, X, Y, V = tri
    S, G = 1 << sb, min(G, 20 - sb)
    cfg = raster(tie, direction, G, rounding)
    box = bounding_box(X, Y, S)
    s = setup(X, Y, V, cfg, sb)
    sp = spans(s, box, cfg, sb)
    vertical = direction == "vertical"
    pixels = {t: set() for t in range(len(X))}
    for j in range(sp.n):
        t, x, y, n = int(sp.tri[j]), int(sp.x[j]), int(sp.y[j]), int(sp.length[j])
        assert n >= 1 and s.tri[sp.row[j]] == t
        run = [(x, y - k) if vertical else (x + k, y) for k in range(n)]
        beyond = [(x, y + 1), (x, y - n)] if vertical else [(x - 1, y), (x + n, y)]
        assert all(covers(X[t], Y[t], px, py, S, tie) for px, py in run)
        assert not any(covers(X[t], Y[t], px, py, S, tie) for px, py in beyond
                       if box[0] <= px < box[2] and box[1] <= py < box[3])
        assert not pixels[t] & set(run)
        pixels[t] |= set(run)
        for p in range(P):
            exact = plane_value(X[t], Y[t], V[t, :, p], centre(x, y, S))
            assert sp.start_q[j, p] == round_fraction(exact * 2**G, Rounding(rounding))
    for t in range(len(X)):
        assert pixels[t] == reference_pixels(X[t], Y[t], S, tie)
    lines = list(zip(sp.tri.tolist(), (sp.x if vertical else sp.y).tolist()))
    assert len(set(lines)) == len(lines)
    assert sp.work.spans == sp.n and sp.work.fragments == int(sp.length.sum())
    assert sp.work.triangles == s.n


@pytest.mark.parametrize("tie", TIES)
@pytest.mark.parametrize("direction", DIRECTIONS)
def test_two_triangles_with_every_corner_on_a_centre_follow_the_tie_rule(tie, direction):
    """LOWER and UPPER share their hypotenuse; EXPECTED, worked out by hand, is what each owns."""
    both = set()
    for half, (X, Y) in (("lower", LOWER), ("upper", UPPER)):
        assert EXPECTED[(tie, half)] == reference_pixels(X, Y, 8, tie)
        for seed in range(6):
            Xp, Yp, V = permuted([X], [Y], zero_values(1), seed)
            fr = rasterize(Xp, Yp, V, raster(tie, direction), 3, (-2, -2, 8, 8))[2]
            assert pixel_set(fr) == EXPECTED[(tie, half)]
        assert not both & EXPECTED[(tie, half)]
        both |= EXPECTED[(tie, half)]
    # together the halves tile the 5 x 5 centres; each rule owns two adjacent sides of the square
    assert len(both) == 16


def test_spans_refuse_a_setup_of_another_config_or_grid():
    """(Moved from the Poly Engine's headroom test.)"""
    cfg = raster()
    s = setup(np.array([[0, 8, 0]]), np.array([[0, 0, 8]]), zero_values(1), cfg, 3)
    with pytest.raises(ValueError, match="raster config"):
        spans(s, (0, 0, 4, 4), raster(direction="horizontal"), 3)
    with pytest.raises(ValueError, match="subpixel_bits"):
        spans(s, (0, 0, 4, 4), cfg, 2)


@pytest.mark.parametrize("direction", DIRECTIONS)
def test_a_batch_walked_in_chunks_side_by_side_has_the_one_walks_spans(direction):
    """spans() walks a large batch's triangles in chunks on the threads (split_edge_walk): the same
    spans in the same order, rows into the whole batch, and the same lines stepped as one edge_walk."""
    rng = np.random.default_rng(7)
    m = 3 * jit.PARALLEL_MIN  # enough triangles to split on two or more threads
    cx, cy = rng.integers(0, 64 * 8, m), rng.integers(0, 64 * 8, m)
    X, Y = cx[:, None] + rng.integers(-30, 31, (m, 3)), cy[:, None] + rng.integers(-30, 31, (m, 3))
    cfg = raster(direction=direction)
    s = setup(X, Y, zero_values(m), cfg, 3)
    assert s.n > jit.PARALLEL_MIN and len(jit.chunks(s.n)) == jit.threads()
    vertical = direction == "vertical"
    u, v, au, av = (s.x, s.y, s.a, s.b) if vertical else (s.y, s.x, s.b, s.a)
    one = edge_walk(u, v, au, av, s.bias, 8, 0, 64, 0, 64)
    got = spans(s, (0, 0, 64, 64), cfg, 3, with_start=False)
    line, lo, hi = (got.x, got.y - got.length + 1, got.y) if vertical else (got.y, got.x, got.x + got.length - 1)
    assert np.array_equal(got.row, one[0]) and np.array_equal(line, one[1])
    assert np.array_equal(lo, one[2]) and np.array_equal(hi, one[3])
    assert (got.work.columns_stepped if vertical else got.work.rows_stepped) == one[4]


# ---------------------------------------------------------------------- tilings


@settings(max_examples=150)
@given(meshes(), ties, directions, st.integers(0, 2**32 - 1))
def test_shared_edges_and_vertices_write_every_pixel_of_the_union_exactly_once(mesh, tie, direction, seed):
    sb, verts, tris = mesh
    S = 1 << sb
    X, Y, V = permuted(verts[tris, 0], verts[tris, 1], zero_values(len(tris)), seed)
    box = bounding_box(X, Y, S)
    _, _, fr = rasterize(X, Y, V, raster(tie, direction), sb, box)
    got = counts(fr, box)
    want = union_expectation(verts, tris, S, box)
    assert np.array_equal(got[want == 1], np.ones(np.count_nonzero(want == 1), np.int64))
    assert not got[want == 0].any()
    assert got[want == -1].max(initial=0) <= 1


def centre_grid_mesh(n: int, step: int, S: int, flip: bool):
    """An n x n grid of vertices exactly on pixel centres, `step` pixels apart, cells split along
    alternating diagonals (flip chooses the phase): every edge runs through centres, every vertex is one."""
    verts = np.array([(i * step * S + S // 2, j * step * S + S // 2) for j in range(n) for i in range(n)], np.int64)
    tris = []
    for j in range(n - 1):
        for i in range(n - 1):
            v00, v10, v01, v11 = j * n + i, j * n + i + 1, (j + 1) * n + i, (j + 1) * n + i + 1
            if (i + j + flip) % 2:
                tris += [(v00, v10, v11), (v00, v11, v01)]
            else:
                tris += [(v00, v10, v01), (v10, v11, v01)]
    return verts, np.array(tris, np.int64)


def centre_fan(S: int):
    """Eight triangles around the centre of pixel (2, 2), spokes to the centres 2 pixels away."""
    ring = [(4, 2), (4, 4), (2, 4), (0, 4), (0, 2), (0, 0), (2, 0), (4, 0)]
    verts = np.array([(2 * S + S // 2, 2 * S + S // 2)] + [(x * S + S // 2, y * S + S // 2) for x, y in ring])
    return verts, np.array([(0, 1 + i, 1 + (i + 1) % 8) for i in range(8)], np.int64)


@pytest.mark.parametrize("tie", TIES)
@pytest.mark.parametrize("direction", DIRECTIONS)
@pytest.mark.parametrize("mesh", ["grid", "grid-flipped", "fan"])
def test_meshes_with_every_vertex_and_edge_on_pixel_centres_write_each_pixel_once(tie, direction, mesh):
    S = 8
    verts, tris = centre_fan(S) if mesh == "fan" else centre_grid_mesh(6, 2, S, mesh == "grid-flipped")
    box = bounding_box(verts[:, 0], verts[:, 1], S)
    want = union_expectation(verts, tris, S, box)
    for seed in range(4):
        X, Y, V = permuted(verts[tris, 0], verts[tris, 1], zero_values(len(tris)), seed)
        got = counts(rasterize(X, Y, V, raster(tie, direction), 3, box)[2], box)
        assert np.all(got[want == 1] == 1) and not got[want == 0].any() and got.max() <= 1
    # the square's own boundary: each rule owns two adjacent sides of it (bottom-left: the bottom and left
    # ones; top-left: the left and top ones), so a square of side x side centres writes (side - 1)**2
    side = (verts[:, 0].max() - verts[:, 0].min()) // S + 1
    assert int(got.sum()) == (side - 1) ** 2


# ---------------------------------------------------------------------- hand-made tie cases

# Two triangles with every corner on a pixel centre (S = 8: centres at 8 p + 4); together they are the
# 5 x 5 centres of pixels 0..4. Lower-left: corners at the centres of (0, 0), (4, 0), (0, 4); its
# bottom edge lies on row 0, its left edge on column 0, its hypotenuse through (1, 3), (2, 2), (3, 1).
LOWER = ([4, 36, 4], [4, 4, 36])
UPPER = ([36, 4, 36], [36, 36, 4])  # corners at (4, 4), (0, 4), (4, 0): top edge row 4, right edge column 4
EXPECTED = {
    # bottom-left: bottom edges (normal up) and left edges (normal right) own their samples
    ("bottom-left", "lower"): {(0, 0), (1, 0), (2, 0), (3, 0), (0, 1), (1, 1), (2, 1), (0, 2), (1, 2), (0, 3)},
    ("bottom-left", "upper"): {(1, 3), (2, 2), (2, 3), (3, 1), (3, 2), (3, 3)},
    # top-left: left edges (normal right) and top edges (normal down) own theirs
    ("top-left", "lower"): {(0, 1), (1, 1), (2, 1), (0, 2), (1, 2), (0, 3)},
    ("top-left", "upper"): {(0, 4), (1, 3), (1, 4), (2, 2), (2, 3), (2, 4), (3, 1), (3, 2), (3, 3), (3, 4)},
}
# left-bottom owns the same edges here: axis-aligned ones like bottom-left, and the hypotenuses have
# normals (-, -) and (+, +), owned by neither rule and by both. (They part on slanted edges with
# normals (+, -) or (-, +), which the Fraction reference tests cover.)
EXPECTED.update({("left-bottom", half): EXPECTED[("bottom-left", half)] for half in ("lower", "upper")})
# Corners off the centres, edges exactly through them. S = 8; columns 1, 2, 3 have centres x = 12, 20,
# 28 and rows 1, 2, 3 y = 12, 20, 28. Each case: (X, Y, {tie rule: covered pixels}).
OFF_CENTRE = [
    # bottom edge y = 12 from x = 10 to 29 through the centres of row 1 (normal up: owned by
    # bottom-left only); left edge x = 10 and hypotenuse x + y = 41 pass no centre
    ([10, 29, 10], [12, 12, 31], {"bottom-left": {(1, 1), (2, 1), (3, 1), (1, 2), (2, 2), (1, 3)},
                                  "top-left": {(1, 2), (2, 2), (1, 3)}}),
    # the same mirrored in y: y = -12 (row -2) is now a top edge (normal down: owned by top-left only)
    ([10, 29, 10], [-12, -12, -31], {"bottom-left": {(1, -3), (2, -3), (1, -4)},
                                     "top-left": {(1, -2), (2, -2), (3, -2), (1, -3), (2, -3), (1, -4)}}),
    # transposed: x = 12 through the centres of column 1 is a left edge (normal right: owned by both)
    ([12, 12, 31], [10, 29, 10], {"bottom-left": {(1, 1), (1, 2), (1, 3), (2, 1), (2, 2), (3, 1)},
                                  "top-left": {(1, 1), (1, 2), (1, 3), (2, 1), (2, 2), (3, 1)}}),
    # mirrored in x: x = -12 (column -2) is a right edge (normal left: owned by neither)
    ([-12, -12, -31], [10, 29, 10], {"bottom-left": {(-3, 1), (-3, 2), (-4, 1)},
                                     "top-left": {(-3, 1), (-3, 2), (-4, 1)}}),
]


@pytest.mark.parametrize("tie", TIES)
@pytest.mark.parametrize("direction", DIRECTIONS)
@pytest.mark.parametrize("case", range(len(OFF_CENTRE)))
def test_edges_through_centres_between_off_centre_corners_follow_the_tie_rule(tie, direction, case):
    X, Y, expected = OFF_CENTRE[case]
    # axis-aligned edges only: left-bottom decides them as bottom-left does
    expected = {**expected, "left-bottom": expected["bottom-left"]}
    for seed in range(6):
        Xp, Yp, V = permuted([X], [Y], zero_values(1), seed)
        fr = rasterize(Xp, Yp, V, raster(tie, direction), 3, (-8, -8, 8, 8))[2]
        assert pixel_set(fr) == expected[tie]
    assert expected[tie] == reference_pixels(X, Y, 8, tie)


def test_a_horizontal_edge_through_centres_belongs_to_one_side_only():
    # y = 12 through the centres of row 1, x from 4 to 28 (the centres of columns 0..3): a triangle above
    # (normal up: bottom edge) and one below (normal down: top edge)
    above = ([4, 28, 16], [12, 12, 40])
    below = ([4, 16, 28], [12, -16, 12])
    row = {(0, 1), (1, 1), (2, 1), (3, 1)}
    for direction in DIRECTIONS:
        for tie, owner in (("bottom-left", 0), ("top-left", 1), ("left-bottom", 0)):
            fr = rasterize([above[0], below[0]], [above[1], below[1]], zero_values(2), raster(tie, direction), 3,
                           (-4, -4, 8, 8))[2]
            on_row = {(x, y, t) for x, y, t in zip(fr.x.tolist(), fr.y.tolist(), fr.tri.tolist()) if y == 1}
            # (0, 1) and (3, 1) are corners: the other edge there decides; (1, 1), (2, 1) go to the owner
            assert {(1, 1, owner), (2, 1, owner)} <= on_row
            assert len({(x, y) for x, y, _ in on_row}) == len(on_row)
            assert {(x, y) for x, y, _ in on_row} <= row


@settings(max_examples=120)
@given(small_triangles(), ties, directions)
def test_covered_pixels_equal_the_exact_definition(tri, tie, direction):
    sb, X, Y, V = tri
    S = 1 << sb
    box = bounding_box(X, Y, S, margin=2)
    _, sp, fr = rasterize(X, Y, V, raster(tie, direction), sb, box)
    for t in range(len(X)):
        assert pixel_set(fr, t) == reference_pixels(X[t], Y[t], S, tie)
    assert sp.work.fragments == fr.n == fr.work.fragments


@settings(max_examples=60)
@given(meshes(), ties, directions, st.integers(0, 2**32 - 1), st.integers(-50, 50), st.integers(-50, 50))
def test_coverage_and_values_are_invariant_under_translation_winding_and_corner_order(
        mesh, tie, direction, seed, kx, ky):
    sb, verts, tris = mesh
    S = 1 << sb
    rng = np.random.default_rng(seed)
    X, Y = verts[tris, 0], verts[tris, 1]
    V = np.stack([rng.integers(0, ZMAX + 1, (len(tris), 3))] + [rng.integers(0, 256, (len(tris), 3))
                                                                   for _ in range(P - 1)], axis=2)
    cfg = raster(tie, direction)
    box = bounding_box(X, Y, S)
    _, sp, fr = rasterize(X, Y, V, cfg, sb, box)
    # any corner order, either winding: the same spans and fragments, bit for bit (start values and
    # slopes are exact roundings of exact quantities, which do not depend on the corner order)
    for X2, Y2, V2 in (permuted(X, Y, V, seed + 1), (X[:, ::-1], Y[:, ::-1], V[:, ::-1])):  # the 2nd: reversed
        _, sp2, fr2 = rasterize(X2, Y2, V2, cfg, sb, box)
        for f in ("x", "y", "tri", "values"):
            assert np.array_equal(getattr(fr, f), getattr(fr2, f))
        assert np.array_equal(sp.start_q, sp2.start_q) and np.array_equal(sp.length, sp2.length)
    # translation by whole pixels moves the fragments and keeps their values
    moved = (box[0] + kx, box[1] + ky, box[2] + kx, box[3] + ky)
    fr3 = rasterize(X + kx * S, Y + ky * S, V, cfg, sb, moved)[2]
    assert np.array_equal(fr3.x, fr.x + kx) and np.array_equal(fr3.y, fr.y + ky)
    assert np.array_equal(fr3.values, fr.values)
    # the other span direction covers the same pixels, grouped differently
    other = raster(tie, "horizontal" if direction == "vertical" else "vertical")
    fr4 = rasterize(X, Y, V, other, sb, box)[2]
    assert covered(fr4) == covered(fr)


@settings(max_examples=40)
@given(small_triangles(max_pixels=16), ties, directions, st.data())
def test_a_clip_box_keeps_exactly_the_pixels_inside_it(tri, tie, direction, data):
    sb, X, Y, V = tri
    S = 1 << sb
    full = bounding_box(X, Y, S)
    x0, x1 = sorted(data.draw(st.lists(st.integers(full[0], full[2]), min_size=2, max_size=2)))
    y0, y1 = sorted(data.draw(st.lists(st.integers(full[1], full[3]), min_size=2, max_size=2)))
    cfg = raster(tie, direction)
    _, _, fr = rasterize(X, Y, V, cfg, sb, full)
    _, sp, clipped = rasterize(X, Y, V, cfg, sb, (x0, y0, x1, y1))
    inside = (fr.x >= x0) & (fr.x < x1) & (fr.y >= y0) & (fr.y < y1)
    assert sp.work.fragments == clipped.n == int(inside.sum())
    got = sorted(zip(clipped.tri.tolist(), clipped.x.tolist(), clipped.y.tolist(), clipped.values.tolist()))
    want = sorted(zip(fr.tri[inside].tolist(), fr.x[inside].tolist(), fr.y[inside].tolist(),
                      fr.values[inside].tolist()))
    assert [g[:3] for g in got] == [w[:3] for w in want]
    # a clipped span starts from the exact value at its first pixel inside the box, the unclipped one
    # reaches that pixel after some slope steps: both are within half an LSB of the exact value
    # before the output rounding (G = 12, short spans), so they differ by at most one
    assert all(max(abs(a - b) for a, b in zip(g[3], w[3])) <= 1 for g, w in zip(got, want))


def test_empty_draw_call():
    s, sp, fr = rasterize(np.zeros((0, 3)), np.zeros((0, 3)), zero_values(0), raster(), 3, (0, 0, 10, 10))
    assert s.n == 0 and sp.n == 0 and fr.n == 0 and fr.values.shape == (0, P)
    assert fr.spans_per_sp.tolist() == [0] * 5


@pytest.mark.parametrize("direction", DIRECTIONS)
@pytest.mark.parametrize("case", ["covers-4096-box", "negative-corner", "sliver"])
def test_coordinates_at_the_limits_do_not_overflow(direction, case):
    tie = "bottom-left"
    if case == "covers-4096-box":  # S = 8: a triangle of 16375 pixels covering the box 4096 x 4096
        sb, box = 3, (0, 0, 4096, 4096)
        X, Y = np.array([[-1000, 130000, -1000]]), np.array([[-1000, -1000, 130000]])
    elif case == "negative-corner":  # S = 16: every corner near -2**17, extent 2**17 - 2
        sb, box = 4, (-8192, -8192, 0, 0)
        X, Y = np.array([[-LIMIT, -1, -LIMIT]]), np.array([[-LIMIT, -LIMIT, -1]])
    else:  # S = 16: a sliver 2 subpixels tall and 2**17 - 2 wide at the top of the range, crossing the
        # centres of row 8191 (y = 131064) for 6144 pixels; its y slopes are near 2**24 LSB per subpixel
        sb, box = 4, (-8192, -8192, 8192, 8192)
        X, Y = np.array([[-65535, 65535, 0]]), np.array([[131063, 131064, 131065]])
    S = 1 << sb
    V = np.array([[[0, 0, 255, 17, 255], [ZMAX, 255, 0, 200, 0], [2**23, 128, 1, 255, 254]]], np.int64)
    cfg = raster(tie, direction)
    s = setup(X, Y, V, cfg, sb)
    sp = spans(s, box, cfg, sb)
    assert sp.n > 0
    if case == "covers-4096-box":
        assert sp.n == 4096 and np.all(sp.length == 4096) and sp.work.fragments == 4096**2
    # the run of every sampled line against the definition: both ends covered, the next pixels not
    rng = np.random.default_rng(1)
    sample = rng.choice(sp.n, min(sp.n, 24), replace=False)
    for j in sample:
        x, y, n = int(sp.x[j]), int(sp.y[j]), int(sp.length[j])
        cells = [(x, y - i) for i in (0, n - 1)] if direction == "vertical" else [(x + i, y) for i in (0, n - 1)]
        outside = [(x, y + 1), (x, y - n)] if direction == "vertical" else [(x - 1, y), (x + n, y)]
        for px, py in cells:
            assert covers(X[0], Y[0], px, py, S, tie)
        for px, py in outside:
            if box[0] <= px < box[2] and box[1] <= py < box[3]:
                assert not covers(X[0], Y[0], px, py, S, tie)
    fr = iterate(take(sp, sample), s, cfg, 5)
    picks = np.random.default_rng(2).choice(fr.n, min(fr.n, 300), replace=False)
    check_values(sb, X, Y, V, cfg, s, take(sp, sample), fr, sample=picks)


@settings(max_examples=10)
@given(meshes(), ties, directions, st.integers(0, 2**32 - 1))
def test_the_numba_kernel_and_the_plain_code_agree(mesh, tie, direction, seed):
    sb, verts, tris = mesh
    rng = np.random.default_rng(seed)
    X, Y = verts[tris, 0], verts[tris, 1]
    V = rng.integers(0, 256, (len(tris), 3, P))
    cfg = raster(tie, direction, int(rng.integers(0, 21 - max(sb, 4))), str(rng.choice(ROUNDINGS)))
    box = bounding_box(X, Y, 1 << sb)
    s1, sp1, fr1 = rasterize(X, Y, V, cfg, sb, box)
    assert not jit.enabled() or edge_walk._jit is not None
    with jit.disabled():
        s2, sp2, fr2 = rasterize(X, Y, V, cfg, sb, box)
    for a, b in ((s1, s2), (sp1, sp2), (fr1, fr2)):
        for f in dataclasses.fields(a):
            va, vb = getattr(a, f.name), getattr(b, f.name)
            assert np.array_equal(va, vb) if isinstance(va, np.ndarray) else va == vb, f.name
