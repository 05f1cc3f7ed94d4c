"""Poly Engine, Area Engine and Span Processors: coverage and parameter iteration, bit-exact.

Every expectation is derived here from the definitions of section 2.3 of the paper (Point Sampling)
and RasterConfig's docstring: a pixel is covered when its centre is inside the triangle or on an edge
that owns it by the tie rule, with exact rationals (Fraction) or exact integers; a parameter's exact
value is the plane through the three corners, evaluated at the pixel centre by barycentric weights
(a different formula from the unit's own). Only fixedpoint's rounding functions are shared.
"""

from __future__ import annotations

import dataclasses
import math
from collections import Counter
from fractions import Fraction

import numpy as np
import pytest
from hypothesis import assume, given, settings, strategies as st

from archsim.core import jit
from archsim.units.area_engine import Spans, edge_walk, spans
from archsim.core.config import ROUNDINGS, RasterConfig
from archsim.core.fixedpoint import Rounding, round_fraction
from archsim.units.poly_engine import setup
from archsim.units.span_processor import iterate

P = 5  # z, r, g, b, a
TIES = ("bottom-left", "top-left", "left-bottom")
DIRECTIONS = ("vertical", "horizontal")
NEAREST = ("nearest-even", "nearest-away", "nearest-up")
ZMAX = 2**24 - 1

sub_bits = st.one_of(st.integers(0, 4), st.just(8))  # 8: llvmpipe's grid, at the s + G = 20 headroom limit
ties = st.sampled_from(TIES)
directions = st.sampled_from(DIRECTIONS)
roundings = st.sampled_from(ROUNDINGS)


def raster(tie="bottom-left", direction="vertical", G=12, rounding="nearest-up") -> RasterConfig:
    return RasterConfig(span_direction=direction, tie_rule=tie, iter_frac_bits=G, iter_rounding=rounding)


def rasterize(X, Y, V, cfg, sb, box, n_sp=5):
    s = setup(np.asarray(X, np.int64), np.asarray(Y, np.int64), np.asarray(V, np.int64), cfg, sb)
    sp = spans(s, box, cfg, sb)
    return s, sp, iterate(sp, s, cfg, n_sp)


def zero_values(m):
    return np.zeros((m, 3, P), np.int64)


def pixel_set(fr, tri=None):
    keep = np.ones(fr.n, bool) if tri is None else fr.tri == tri
    return set(zip(fr.x[keep].tolist(), fr.y[keep].tolist()))


def covered(fr):
    """The (triangle, x, y) of every fragment, in a canonical order."""
    return sorted(zip(fr.tri.tolist(), fr.x.tolist(), fr.y.tolist()))


def counts(fr, box):
    x0, y0, x1, y1 = box
    assert np.all((fr.x >= x0) & (fr.x < x1) & (fr.y >= y0) & (fr.y < y1))
    grid = np.zeros((y1 - y0, x1 - x0), np.int64)
    np.add.at(grid, (fr.y - y0, fr.x - x0), 1)
    return grid


def bounding_box(X, Y, S, margin=1):
    """A pixel box holding every pixel whose centre the corners could reach, plus a margin."""
    X, Y = np.asarray(X), np.asarray(Y)
    return (int(X.min()) // S - margin, int(Y.min()) // S - margin,
            -(-int(X.max()) // S) + margin + 1, -(-int(Y.max()) // S) + margin + 1)


def permuted(X, Y, V, seed):
    """Every triangle's corners in a random order (both windings, every rotation)."""
    perms = np.array([[0, 1, 2], [1, 2, 0], [2, 0, 1], [0, 2, 1], [2, 1, 0], [1, 0, 2]])
    p = perms[np.random.default_rng(seed).integers(0, 6, len(X))]
    return (np.take_along_axis(np.asarray(X), p, 1), np.take_along_axis(np.asarray(Y), p, 1),
            np.take_along_axis(np.asarray(V), p[:, :, None], 1))


# ------------------------------------------------------------------------ the definitions, exactly


def owns(nx, ny, tie) -> bool:
    """RasterConfig: which edges own the samples on them, by their inward normal (nx, ny)."""
    if tie == "top-left":
        return nx > 0 or (nx == 0 and ny < 0)
    if tie == "left-bottom":
        return nx > 0 or (nx == 0 and ny > 0)
    return ny > 0 or (ny == 0 and nx > 0)


def centre(px, py, S):
    return Fraction((2 * px + 1) * S, 2), Fraction((2 * py + 1) * S, 2)


def cross(a, b, c):
    """Twice the signed area of a, b, c (positive: counter-clockwise)."""
    return (b[0] - a[0]) * (c[1] - a[1]) - (b[1] - a[1]) * (c[0] - a[0])


def covers(xs, ys, px, py, S, tie) -> bool:
    """The centre of pixel (px, py) is inside the triangle, or on an edge that owns it."""
    pts = list(zip(map(int, xs), map(int, ys)))
    area = cross(*pts)
    if area == 0:
        return False
    if area < 0:
        pts = [pts[0], pts[2], pts[1]]
    c = centre(px, py, S)
    for i in range(3):
        a, b = pts[i], pts[(i + 1) % 3]
        nx, ny = -(b[1] - a[1]), b[0] - a[0]  # the edge direction turned left: inward for CCW
        e = nx * (c[0] - a[0]) + ny * (c[1] - a[1])
        if e < 0 or (e == 0 and not owns(nx, ny, tie)):
            return False
    return True


def reference_pixels(xs, ys, S, tie):
    x0, y0, x1, y1 = bounding_box(xs, ys, S)
    return {(px, py) for px in range(x0, x1) for py in range(y0, y1) if covers(xs, ys, px, py, S, tie)}


def plane_value(xs, ys, ps, pt) -> Fraction:
    """The plane through the corners at point pt, by barycentric weights."""
    v = list(zip(map(int, xs), map(int, ys)))
    area = cross(*v)
    w = (cross(pt, v[1], v[2]), cross(pt, v[2], v[0]), cross(pt, v[0], v[1]))
    return sum(Fraction(int(p) * wi, area) for p, wi in zip(ps, w))


def max_error(rounding: str) -> Fraction:
    return Rounding(rounding).max_error


# --------------------------------------------------------------------------------- meshes


def on_centres_often(lo: int, hi: int, S: int):
    """Subpixel coordinates in [lo*S, hi*S], half of them on pixel centres (where ties happen)."""
    return st.one_of(st.integers(lo * S, hi * S), st.integers(lo, hi - 1).map(lambda p: p * S + S // 2))


@st.composite
def meshes(draw):
    """(sb, vertices (nv, 2), triangles (nt, 3)) tiling a disk: every triangle counter-clockwise.

    A disk triangulated with every triangle positively oriented and a simple boundary is a tiling
    (no overlaps, no holes), which is what the exactly-once property needs.
    """
    sb = draw(sub_bits)
    S = 1 << sb
    kind = draw(st.sampled_from(["pair", "fan", "open-fan", "strip", "grid"]))
    coord = on_centres_often(0, 24, S)
    if kind == "pair":  # a random quad (convex or not) split along a diagonal; slivers included
        pts = [(draw(coord), draw(coord)) for _ in range(4)]
        assume(cross(pts[0], pts[1], pts[2]) > 0 and cross(pts[0], pts[1], pts[3]) < 0)
        tris = [(0, 1, 2), (1, 0, 3)]
    elif kind in ("fan", "open-fan"):  # triangles around a shared vertex
        c = (draw(on_centres_often(11, 13, S)), draw(on_centres_often(11, 13, S)))
        angles = sorted(set(draw(st.lists(st.integers(0, 359), min_size=3, max_size=9))))
        assume(len(angles) >= 3)
        radii = draw(st.lists(st.integers(S, 12 * S), min_size=len(angles), max_size=len(angles)))
        ring = [(c[0] + round(r * math.cos(math.radians(a))), c[1] + round(r * math.sin(math.radians(a))))
                for a, r in zip(angles, radii)]
        pts = [c] + ring
        n = len(ring)
        tris = [(0, 1 + i, 1 + (i + 1) % n) for i in range(n)]
        # Rounding can step the ring backwards; the closed fan must be a tiling before one is removed.
        assume(all(cross(pts[a], pts[b], pts[c]) > 0 for a, b, c in tris))
        if kind == "open-fan":
            tris.pop(draw(st.integers(0, n - 1)))
    elif kind == "strip":  # a triangle strip between two x-monotone chains
        n = draw(st.integers(1, 6))
        xs = st.lists(on_centres_often(0, 24, S), min_size=n + 1, max_size=n + 1, unique=True).map(sorted)
        bx, tx = draw(xs), draw(xs)
        by = draw(st.lists(st.integers(0, 8 * S), min_size=n + 1, max_size=n + 1))
        ty = draw(st.lists(st.integers(16 * S, 24 * S), min_size=n + 1, max_size=n + 1))
        pts = list(zip(bx, by)) + list(zip(tx, ty))
        tris = []
        for j in range(n):
            tris += [(j, j + 1, n + 1 + j), (n + 1 + j, j + 1, n + 2 + j)]
    else:  # a grid of jittered vertices, each cell split along a random diagonal
        nx, ny = draw(st.integers(1, 4)), draw(st.integers(1, 4))
        cell = draw(st.one_of(st.integers(max(4, 2 * S), 6 * S), st.integers(max(2, 4 // S), 6).map(lambda c: c * S)))
        jit_ = cell // 4 - 1 if cell >= 8 else 0
        jitter = st.integers(-jit_, jit_)
        pts = [(i * cell + S // 2 + draw(jitter), j * cell + S // 2 + draw(jitter))
               for j in range(ny + 1) for i in range(nx + 1)]
        tris = []
        for j in range(ny):
            for i in range(nx):
                v00, v10 = j * (nx + 1) + i, j * (nx + 1) + i + 1
                v01, v11 = v00 + nx + 1, v10 + nx + 1
                if draw(st.booleans()):
                    tris += [(v00, v10, v11), (v00, v11, v01)]
                else:
                    tris += [(v00, v10, v01), (v10, v11, v01)]
    verts = np.array(pts, np.int64)
    tris = np.array(tris, np.int64)
    assume(all(cross(*verts[t].tolist()) > 0 for t in tris))
    shift = st.one_of(st.integers(-40 * S, 40 * S), st.integers(-40, 40).map(lambda p: p * S))
    offset = np.array([draw(shift), draw(shift)])
    return sb, verts + offset, tris


def union_expectation(verts, tris, S, box):
    """For every pixel of box: 1 if its centre is in the union's interior, 0 outside, -1 on the boundary.

    Exact integers in doubled coordinates. The boundary is the union of the edges used by one
    triangle only (closed segments).
    """
    x0, y0, x1, y1 = box
    PX, PY = np.meshgrid((2 * np.arange(x0, x1) + 1) * S, (2 * np.arange(y0, y1) + 1) * S)
    V2 = 2 * verts
    closed = np.zeros(PX.shape, bool)
    uses = Counter()
    for t in tris:
        inside = np.ones(PX.shape, bool)
        for i in range(3):
            a, b = V2[t[i]], V2[t[(i + 1) % 3]]
            inside &= (b[0] - a[0]) * (PY - a[1]) - (b[1] - a[1]) * (PX - a[0]) >= 0
            uses[frozenset((int(t[i]), int(t[(i + 1) % 3])))] += 1
        closed |= inside
    boundary = np.zeros(PX.shape, bool)
    for edge, n in uses.items():
        if n == 1:
            a, b = V2[sorted(edge)]
            on = (b[0] - a[0]) * (PY - a[1]) - (b[1] - a[1]) * (PX - a[0]) == 0
            on &= (PX >= min(a[0], b[0])) & (PX <= max(a[0], b[0]))
            on &= (PY >= min(a[1], b[1])) & (PY <= max(a[1], b[1]))
            boundary |= on
    return np.where(boundary, -1, closed.astype(np.int64))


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


# ------------------------------------------------------------------------ inclusion is exact


@st.composite
def small_triangles(draw, max_pixels=10, n=st.integers(1, 4)):
    """(sb, X, Y, V) for a few small triangles, slivers and near-degenerate ones among them."""
    sb = draw(sub_bits)
    S = 1 << sb
    coord = on_centres_often(-max_pixels // 2, max_pixels // 2, S)
    m = draw(n)
    X, Y = [], []
    for _ in range(m):
        a = (draw(coord), draw(coord))
        b = (draw(coord), draw(coord))
        if draw(st.booleans()):  # a sliver: the third corner near the line ab
            t = Fraction(draw(st.integers(-4, 12)), 8)
            c = (round(a[0] + t * (b[0] - a[0])) + draw(st.integers(-2, 2)),
                 round(a[1] + t * (b[1] - a[1])) + draw(st.integers(-2, 2)))
        else:
            c = (draw(coord), draw(coord))
        X.append([a[0], b[0], c[0]])
        Y.append([a[1], b[1], c[1]])
    z = st.one_of(st.integers(0, ZMAX), st.sampled_from([0, ZMAX]))
    colour = st.one_of(st.integers(0, 255), st.sampled_from([0, 255]))
    V = [[[draw(z)] + [draw(colour) for _ in range(P - 1)] for _ in range(3)] for _ in range(m)]
    return sb, np.array(X, np.int64), np.array(Y, np.int64), np.array(V, np.int64)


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


def test_zero_area_triangles_write_nothing():
    X = np.array([[0, 8, 16], [5, 5, 5], [0, 40, 20], [3, 50, 3]])
    Y = np.array([[0, 8, 16], [5, 5, 5], [4, 4, 4], [0, 0, 7]])  # collinear, a point, a horizontal line
    s, sp, fr = rasterize(X, Y, zero_values(4), raster(), 3, (-10, -10, 20, 20))
    assert s.work.triangles_in == 4 and s.work.zero_area == 3 and s.work.triangles_set_up == 1
    assert set(fr.tri.tolist()) <= {3} and s.tri.tolist() == [3]
    for tie in TIES:
        for direction in DIRECTIONS:
            fr = rasterize(X[:3], Y[:3], zero_values(3), raster(tie, direction), 3, (-10, -10, 20, 20))[2]
            assert fr.n == 0 and fr.work.spans == 0


def test_empty_draw_call():
    s, sp, fr = rasterize(np.zeros((0, 3)), np.zeros((0, 3)), zero_values(0), raster(), 3, (0, 0, 10, 10))
    assert s.n == 0 and sp.n == 0 and fr.n == 0 and fr.values.shape == (0, P)
    assert fr.spans_per_sp.tolist() == [0] * 5


# --------------------------------------------------------------------------------- values


def check_values(sb, X, Y, V, cfg, s, sp, fr, sample=None):
    """Start values and slopes are exactly rounded; every fragment is within the error bound.

    Bound: start_q and slope_q are each within e = Rounding.max_error (1/2 for the nearest roundings,
    1 for the directed ones) of exact, in units of 2**-G, so the running value at step k is within
    (k + 1) * e * 2**-G of the exact plane value at that pixel's centre. sample: the fragments to check.
    """
    S, G, R = 1 << sb, cfg.iter_frac_bits, Rounding(cfg.iter_rounding)
    e = R.max_error
    step = (0, -S) if cfg.span_direction == "vertical" else (S, 0)  # one pixel down, or one right
    for r in range(s.n):  # slopes: the exact per-pixel step, exactly rounded
        t = s.tri[r]
        for p in range(P):
            exact = plane_value(X[t], Y[t], V[t, :, p], step) - plane_value(X[t], Y[t], V[t, :, p], (0, 0))
            assert s.slope_q[r, p] == round_fraction(exact * 2**G, R)
    begin = np.cumsum(sp.length) - sp.length
    sid = np.repeat(np.arange(sp.n), sp.length)
    k = np.arange(fr.n) - begin[sid]
    idx = range(fr.n) if sample is None else sample
    for j in idx:
        t, r = int(fr.tri[j]), int(sp.row[sid[j]])
        pt = centre(int(fr.x[j]), int(fr.y[j]), S)
        for p in range(P):
            exact = plane_value(X[t], Y[t], V[t, :, p], pt)
            if k[j] == 0:
                assert sp.start_q[sid[j], p] == round_fraction(exact * 2**G, R)
            running = Fraction(int(sp.start_q[sid[j], p]) + int(k[j]) * int(s.slope_q[r, p]), 2**G)
            bound = (int(k[j]) + 1) * e / 2**G
            assert abs(running - exact) <= bound
            unclamped = round_fraction(running, R)
            # the output equals the exactly rounded plane value to within the bound (R is monotone)
            assert round_fraction(exact - bound, R) <= unclamped <= round_fraction(exact + bound, R)
            # before clamping: the exact value lies in [pmin, pmax] (the centre is inside the triangle), so
            # an error below half an LSB (nearest roundings) cannot leave the range, below one LSB (any
            # rounding) cannot leave it by more than one
            lo, hi = int(s.pmin[r, p]), int(s.pmax[r, p])
            if bound < Fraction(1, 2) and e == Fraction(1, 2):
                assert lo <= unclamped <= hi
            if bound < 1:
                assert lo - 1 <= unclamped <= hi + 1
            assert fr.values[j, p] == min(max(unclamped, lo), hi)


@settings(max_examples=60)
@given(small_triangles(max_pixels=12), ties, directions, st.integers(0, 16), roundings)
def test_values_are_the_exact_plane_within_the_error_bound_and_within_the_corner_range(
        tri, tie, direction, G, rounding):
    sb, X, Y, V = tri
    G = min(G, 20 - sb)  # the slopes' headroom: subpixel_bits + iter_frac_bits <= 20
    cfg = raster(tie, direction, G, rounding)
    box = bounding_box(X, Y, 1 << sb)
    s, sp, fr = rasterize(X, Y, V, cfg, sb, box)
    check_values(sb, X, Y, V, cfg, s, sp, fr)
    # Before clamping: the running value is within (k+1) * e * 2**-G of an exact value that lies in the
    # corner range [pmin, pmax] (a covered centre is inside the triangle). With a nearest rounding,
    # e = 1/2, and every span shorter than 2**G pixels keeps that below half an LSB, so the rounded
    # value is already in range and the clamp never acts: iter_frac_bits = 12 needs no clamp on spans
    # up to 4095 pixels (the VGX's 1024-pixel columns need 11 bits; an 8192-pixel span 14). Directed
    # roundings can step one LSB outside (floor of pmin - tiny), so they need the clamp.
    if sp.n and rounding in NEAREST and int(sp.length.max()) < 2**G:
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


# ------------------------------------------------------------------ coordinates at the limits


def take(sp: Spans, idx) -> Spans:
    """A subset of spans (for iterating a few spans of a huge triangle)."""
    idx = np.asarray(idx)
    return dataclasses.replace(sp, tri=sp.tri[idx], row=sp.row[idx], x=sp.x[idx], y=sp.y[idx],
                               length=sp.length[idx], start_q=sp.start_q[idx])


LIMIT = 2**17 - 1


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


def test_the_headroom_limits_are_checked():
    V = zero_values(1)
    cfg = raster()
    ok = setup(np.array([[-LIMIT, LIMIT - 1, 0]]) // 2, np.array([[0, 0, LIMIT]]), V, cfg, 4)
    assert ok.n == 1
    with pytest.raises(ValueError, match="2\\*\\*17"):
        setup(np.array([[2**17, 0, 0]]), np.array([[0, 0, 5]]), V, cfg, 3)
    with pytest.raises(ValueError, match="2\\*\\*17"):
        setup(np.array([[0, 0, 5]]), np.array([[0, -(2**17), 0]]), V, cfg, 3)
    with pytest.raises(ValueError, match="spans"):  # corners in range, extent too large
        setup(np.array([[-65536, 65536, 0]]), np.array([[0, 0, 5]]), V, cfg, 3)
    with pytest.raises(ValueError, match="2\\*\\*24"):
        setup(np.array([[0, 8, 0]]), np.array([[0, 0, 8]]), np.full((1, 3, P), 2**24), cfg, 3)
    with pytest.raises(ValueError, match="2\\*\\*24"):
        setup(np.array([[0, 8, 0]]), np.array([[0, 0, 8]]), np.full((1, 3, P), -1), cfg, 3)
    with pytest.raises(ValueError, match="integer"):
        setup(np.array([[0, 8.5, 0]]), np.array([[0, 0, 8]]), V, cfg, 3)
    with pytest.raises(ValueError, match="subpixel_bits"):
        setup(np.array([[0, 8, 0]]), np.array([[0, 0, 8]]), V, cfg, 9)
    with pytest.raises(ValueError, match="shape"):
        setup(np.array([[0, 8]]), np.array([[0, 0]]), V, cfg, 3)
    s = setup(np.array([[0, 8, 0]]), np.array([[0, 0, 8]]), V, cfg, 3)
    with pytest.raises(ValueError, match="raster config"):
        spans(s, (0, 0, 4, 4), raster(direction="horizontal"), 3)
    with pytest.raises(ValueError, match="subpixel_bits"):
        spans(s, (0, 0, 4, 4), cfg, 2)
    with pytest.raises(ValueError, match="raster config"):
        iterate(spans(s, (0, 0, 4, 4), cfg, 3), s, raster(G=8), 5)
    with pytest.raises(ValueError, match="n_span_processors"):
        iterate(spans(s, (0, 0, 4, 4), cfg, 3), s, cfg, 0)


# ---------------------------------------------------------------------- order and interleave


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


# ------------------------------------------------------------------------------ numba vs plain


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
    for a, b in ((sp1, sp2), (fr1, fr2)):
        for f in dataclasses.fields(a):
            va, vb = getattr(a, f.name), getattr(b, f.name)
            assert np.array_equal(va, vb) if isinstance(va, np.ndarray) else va == vb, f.name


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
    S = 1 << sb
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


def test_subpixel_and_iteration_bits_together_are_checked():
    V = np.zeros((1, 3, 5), np.int64)
    with pytest.raises(ValueError, match=r"subpixel_bits \+ iter_frac_bits must be at most 20"):
        setup(np.array([[0, 8, 0]]), np.array([[0, 0, 8]]), V, raster(G=13), 8)
    assert setup(np.array([[0, 8, 0]]), np.array([[0, 0, 8]]), V, raster(G=12), 8).n == 1
