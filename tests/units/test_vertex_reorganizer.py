"""The Vertex Reorganizer: OpenGL 1.1's vertex order and provoking vertices, and face culling."""

import numpy as np
import pytest
from hypothesis import given, strategies as st

from archsim.units.vertex_reorganizer import assemble, cull, signed_area2

# OpenGL 1.1 section 2.6.1 and table 2.2, written out for small counts (0-based vertex numbers).
EXPECTED = {
    ("triangles", 7): ([(0, 1, 2), (3, 4, 5)], [2, 5], 1),
    ("triangle_strip", 5): ([(0, 1, 2), (2, 1, 3), (2, 3, 4)], [2, 3, 4], 0),
    ("triangle_fan", 5): ([(0, 1, 2), (0, 2, 3), (0, 3, 4)], [2, 3, 4], 0),
    ("quads", 9): ([(0, 1, 2), (0, 2, 3), (4, 5, 6), (4, 6, 7)], [3, 3, 7, 7], 1),
    ("quad_strip", 7): ([(0, 1, 3), (0, 3, 2), (2, 3, 5), (2, 5, 4)], [3, 3, 5, 5], 1),
    ("polygon", 5): ([(0, 1, 2), (0, 2, 3), (0, 3, 4)], [0, 0, 0], 0),
    ("triangle_strip", 2): ([], [], 2),
    ("quad_strip", 3): ([], [], 3),
    ("polygon", 0): ([], [], 0),
}


@pytest.mark.parametrize("key", list(EXPECTED))
def test_vertex_order_and_provoking_vertex_follow_opengl(key):
    tris, provoking, ignored = assemble(*key)
    want_tris, want_prov, want_ignored = EXPECTED[key]
    assert [tuple(t) for t in tris.tolist()] == want_tris
    assert provoking.tolist() == want_prov and ignored == want_ignored


def grid_strip(n):
    """A planar strip zig-zagging along x: vertex 2k at (k, 0), 2k+1 at (k, 1)."""
    k = np.arange(n)
    return (k // 2) * 8, (k % 2) * 8


@given(st.integers(3, 40), st.sampled_from(["triangle_strip", "quad_strip"]))
def test_strips_keep_one_winding(n, prim):
    x, y = grid_strip(n)
    tris, _, _ = assemble(prim, n)
    if len(tris):
        area = signed_area2(x[tris], y[tris])
        assert np.all(area < 0) or np.all(area > 0)


def test_cull_modes():
    area = np.array([8, -8, 0])
    keep, front = cull(area, "ccw", False, "back")
    assert keep.all() and front.tolist() == [True, False, False]
    assert cull(area, "ccw", True, "back")[0].tolist() == [True, False, False]
    assert cull(area, "ccw", True, "front")[0].tolist() == [False, True, True]
    assert cull(area, "cw", True, "back")[0].tolist() == [False, True, False]
    assert not cull(area, "ccw", True, "front_and_back")[0].any()
