"""The definitions the raster units are checked against, exactly, and the scenes they are checked on.

Every expectation in test_poly_engine, test_area_engine and test_span_processor is derived from the
definitions of section 2.3 of the paper (Point Sampling) and RasterConfig's docstring: a pixel is
covered when its centre is inside the triangle or on an edge that owns it by the tie rule, with exact
rationals (Fraction) or exact integers; a parameter's exact value is the plane through the three
corners, evaluated at the pixel centre by barycentric weights (a different formula from the units'
own). Only fixedpoint's rounding functions are shared.
"""

from __future__ import annotations

import dataclasses
import math
from collections import Counter
from fractions import Fraction

import numpy as np
from hypothesis import assume, strategies as st

from archsim.core.config import ROUNDINGS, RasterConfig
from archsim.core.fixedpoint import Rounding, round_fraction
from archsim.units.area_engine import Spans, spans
from archsim.units.poly_engine import setup
from archsim.units.span_processor import iterate

P = 5  # z, r, g, b, a
TIES = ("bottom-left", "top-left", "left-bottom")
DIRECTIONS = ("vertical", "horizontal")
NEAREST = ("nearest-even", "nearest-away", "nearest-up")
ZMAX = 2**24 - 1
LIMIT = 2**17 - 1  # |x|, |y| and every extent stay below it (poly_engine HEADROOM)

sub_bits = st.one_of(st.integers(0, 4), st.just(8))  # 8: llvmpipe's grid, at the s + G = 20 headroom limit
ties = st.sampled_from(TIES)
directions = st.sampled_from(DIRECTIONS)
roundings = st.sampled_from(ROUNDINGS)


def raster(tie="bottom-left", direction="vertical", G=12, rounding="nearest-up") -> RasterConfig:
    return RasterConfig(span_direction=direction, tie_rule=tie, iter_frac_bits=G, iter_rounding=rounding)


def rasterize(X, Y, V, cfg, sb, box, n_sp=5, frac=None):
    s = setup(np.asarray(X, np.int64), np.asarray(Y, np.int64), np.asarray(V, np.int64), cfg, sb, frac)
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


# --------------------------------------------------------------------------------- scenes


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


# --------------------------------------------------------------------------------- values


def check_values(sb, X, Y, V, cfg, s, sp, fr, sample=None):
    """Start values and slopes are exactly rounded; every fragment is within the error bound.

    Bound: start_q and slope_q are each within e = Rounding.max_error (1/2 for the nearest roundings,
    1 for the directed ones) of exact, in units of 2**-G, so the running value at step k is within
    (k + 1) * e * 2**-G of the exact plane value at that pixel's centre. A parameter with F = frac_bits
    bits below its output LSB is rounded once to its output, R(running / 2**F): the bound in output
    units is divided by 2**F. sample: the fragments to check.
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
            F = 2 ** int(s.frac_bits[p])
            running, exact, bound = running / F, exact / F, bound / F  # in output units
            unclamped = round_fraction(running, R)
            # the output equals the exactly rounded plane value to within the bound (R is monotone)
            assert round_fraction(exact - bound, R) <= unclamped <= round_fraction(exact + bound, R)
            # before clamping: the exact value lies in [pmin, pmax] (the centre is inside the triangle), so
            # an error below half an LSB (nearest roundings) cannot leave the range when its ends are
            # integers (no fraction bits: with them the range is the rounded corner values, which an
            # exact value just inside can round past), below one LSB (any rounding) not by more than one
            lo, hi = int(s.pmin[r, p]), int(s.pmax[r, p])
            if bound < Fraction(1, 2) and e == Fraction(1, 2) and F == 1:
                assert lo <= unclamped <= hi
            if bound < 1:
                assert lo - 1 <= unclamped <= hi + 1
            assert fr.values[j, p] == min(max(unclamped, lo), hi)


def take(sp: Spans, idx) -> Spans:
    """A subset of spans (for iterating a few spans of a huge triangle)."""
    idx = np.asarray(idx)
    return dataclasses.replace(sp, tri=sp.tri[idx], row=sp.row[idx], x=sp.x[idx], y=sp.y[idx],
                               length=sp.length[idx], start_q=sp.start_q[idx])


def iterated(sp: Spans, s, cfg: RasterConfig) -> tuple[list, int]:
    """The span processors' fragments by their definition: in span order, each span in stepping order
    (down a column, or right along a row), the k-th pixel taking R((start_q + k slope_q) / 2**(G + F))
    (F: the parameter's frac_bits) clamped to its triangle's corner range (in output units). Returns [(x, y, tri, values)] and how many values the
    clamp changed."""
    G, R = cfg.iter_frac_bits, Rounding(cfg.iter_rounding)
    out, clamps = [], 0
    for j in range(sp.n):
        r = int(sp.row[j])
        for k in range(int(sp.length[j])):
            x, y = (int(sp.x[j]), int(sp.y[j]) - k) if cfg.span_direction == "vertical" else \
                (int(sp.x[j]) + k, int(sp.y[j]))
            values = []
            for p in range(s.n_params):
                v = round_fraction(Fraction(int(sp.start_q[j, p]) + k * int(s.slope_q[r, p]),
                                            2**(G + int(s.frac_bits[p]))), R)
                lo, hi = int(s.pmin[r, p]), int(s.pmax[r, p])
                clamps += not lo <= v <= hi
                values.append(min(max(v, lo), hi))
            out.append((x, y, int(sp.tri[j]), values))
    return out, clamps
