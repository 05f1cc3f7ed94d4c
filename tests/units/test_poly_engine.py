"""The Poly Engine on its own: triangle setup against the definitions (edge functions, tie rule,
plane equations, slopes), and the headroom checks.

Expectations come from poly_engine's conventions and section 2.3 of the paper, computed here with
exact integers and rationals (raster_definitions): an edge function vanishes on its edge and is
positive inside; an edge owns its samples as RasterConfig's tie rule says; the plane through the
three corners, by barycentric weights, gives the slopes, which are then rounded once.
"""

from __future__ import annotations

from fractions import Fraction

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from archsim.core.fixedpoint import Rounding, round_fraction
from archsim.units.poly_engine import (PLANE_MAX, PLANE_MIN, PLANE_NX, PLANE_NY, PLANE_SLOPE, PLANE_V0, TRI_AREA2,
                                       TRI_X0, TRI_Y0, setup)
from tests.units.raster_definitions import (DIRECTIONS, LIMIT, P, TIES, cross, directions, owns, plane_value, raster,
                                            rasterize, roundings, small_triangles, ties, zero_values)


@settings(max_examples=80)
@given(small_triangles(max_pixels=16), ties, directions, st.integers(0, 16), roundings,
       st.lists(st.integers(0, 16), min_size=P, max_size=P))
def test_setup_follows_the_definitions(tri, tie, direction, G, rounding, frac):
    """... and parameter p, carrying frac[p] bits below its output LSB, keeps its corner range in
    output units: the corner values rounded by frac[p] bits with the output rounding."""
    sb, X, Y, V = tri
    S, G = 1 << sb, min(G, 20 - sb)  # the slopes' headroom: subpixel_bits + iter_frac_bits <= 20
    s = setup(X, Y, V, raster(tie, direction, G, rounding), sb, frac)
    assert s.frac_bits.tolist() == frac
    areas = [cross(*zip(X[t].tolist(), Y[t].tolist())) for t in range(len(X))]
    assert s.tri.tolist() == [t for t, area in enumerate(areas) if area != 0]  # zero-area ones dropped
    step = (0, -S) if direction == "vertical" else (S, 0)  # one pixel along the span
    for r, t in enumerate(s.tri.tolist()):
        corners = list(zip(s.x[r].tolist(), s.y[r].tolist()))
        # the input's corners, counter-clockwise, each with its own values
        assert sorted(corners) == sorted(zip(X[t].tolist(), Y[t].tolist()))
        assert cross(*corners) == s.area2[r] == abs(areas[t]) > 0
        for k, (cx, cy) in enumerate(corners):
            src = [i for i in range(3) if (X[t, i], Y[t, i]) == (cx, cy)][0]
            assert s.v[r, k].tolist() == V[t, src].tolist()
        for i in range(3):
            A, B, C = int(s.a[r, i]), int(s.b[r, i]), int(s.c[r, i])
            E = [A * x + B * y + C for x, y in corners]
            # edge i vanishes at its two ends and is twice the area at the opposite corner
            assert E[i] == E[(i + 1) % 3] == 0 and E[(i + 2) % 3] == s.area2[r]
            assert s.bias[r, i] == (0 if owns(A, B, tie) else 1)
        for p in range(P):
            values = V[t, :, p]
            exact_dx = plane_value(X[t], Y[t], values, (1, 0)) - plane_value(X[t], Y[t], values, (0, 0))
            exact_dy = plane_value(X[t], Y[t], values, (0, 1)) - plane_value(X[t], Y[t], values, (0, 0))
            assert Fraction(int(s.nx[r, p]), int(s.area2[r])) == exact_dx
            assert Fraction(int(s.ny[r, p]), int(s.area2[r])) == exact_dy
            exact_step = plane_value(X[t], Y[t], values, step) - plane_value(X[t], Y[t], values, (0, 0))
            assert s.slope_q[r, p] == round_fraction(exact_step * 2**G, Rounding(rounding))
            out = [round_fraction(Fraction(int(value), 2**frac[p]), Rounding(rounding)) for value in values]
            assert (s.pmin[r, p], s.pmax[r, p]) == (min(out), max(out))


def test_the_packed_rows_are_the_named_quantities():
    """Setup.triangles and Setup.planes, the layout the kernels read, hold what their rows are named,
    and the named fields are views of those rows."""
    X, Y = np.array([[0, 40, 8], [16, 0, 0]]), np.array([[0, 8, 32], [0, 24, 0]])
    V = np.arange(2 * 3 * P).reshape(2, 3, P) * 1000
    s = setup(X, Y, V, raster(), 3)
    assert s.x[:, 0].tolist() == [0, 16] and s.y[:, 0].tolist() == [0, 0]  # corner 0 stays first
    assert s.triangles[TRI_X0].tolist() == [0, 16] and s.triangles[TRI_Y0].tolist() == [0, 0]
    assert s.triangles[TRI_AREA2].tolist() == [40 * 32 - 8 * 8, 16 * 24]
    assert np.array_equal(s.planes[PLANE_V0], s.v[:, 0, :])
    assert s.planes[PLANE_MIN].tolist() == V.min(axis=1).tolist()
    assert s.planes[PLANE_MAX].tolist() == V.max(axis=1).tolist()
    assert np.shares_memory(s.area2, s.triangles[TRI_AREA2])
    for row, name in ((PLANE_NX, "nx"), (PLANE_NY, "ny"), (PLANE_SLOPE, "slope_q"), (PLANE_MIN, "pmin"),
                      (PLANE_MAX, "pmax")):
        assert np.shares_memory(getattr(s, name), s.planes[row]), name


def test_fraction_bits_are_checked():
    X, Y, V = np.array([[0, 40, 8]]), np.array([[0, 8, 32]]), np.zeros((1, 3, P), np.int64)
    for bad in ([0] * (P - 1), [0, 17, 0, 0, 0], [-1, 0, 0, 0, 0]):
        with pytest.raises(ValueError, match="frac_bits"):
            setup(X, Y, V, raster(), 3, bad)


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


def test_subpixel_and_iteration_bits_together_are_checked():
    V = np.zeros((1, 3, 5), np.int64)
    with pytest.raises(ValueError, match=r"subpixel_bits \+ iter_frac_bits must be at most 20"):
        setup(np.array([[0, 8, 0]]), np.array([[0, 0, 8]]), V, raster(G=13), 8)
    assert setup(np.array([[0, 8, 0]]), np.array([[0, 0, 8]]), V, raster(G=12), 8).n == 1
