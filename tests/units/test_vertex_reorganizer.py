"""The Vertex Reorganizer: OpenGL 1.1's vertex order and provoking vertices, and face culling."""

import numpy as np
import pytest
from hypothesis import given, strategies as st

from archsim.units.vertex_reorganizer import LLVMPIPE_SEGMENT, assemble, cull, llvmpipe_assemble, signed_area2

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


# llvmpipe's decompositions (Mesa 22.3: draw_decompose_tmp.h with last_vertex_last for "pipeline",
# lp_setup_vbuf.c for the others), written out; the provoking vertex is each triangle's last corner.
LLVMPIPE = {
    ("quads", 9, "pipeline"): [(0, 1, 3), (1, 2, 3), (4, 5, 7), (5, 6, 7)],
    ("quads", 9, "vbuf_arrays"): [(0, 1, 2), (0, 2, 3), (4, 5, 6), (4, 6, 7)],
    ("quads", 9, "vbuf_arrays_flat"): [(0, 1, 3), (1, 2, 3), (4, 5, 7), (5, 6, 7)],
    ("quads", 9, "vbuf_elements"): [(0, 1, 3), (1, 2, 3), (4, 5, 7), (5, 6, 7)],
    ("quad_strip", 7, "pipeline"): [(2, 0, 3), (0, 1, 3), (4, 2, 5), (2, 3, 5)],
    ("quad_strip", 7, "vbuf_arrays"): [(0, 1, 3), (2, 0, 3), (2, 3, 5), (4, 2, 5)],
    ("quad_strip", 7, "vbuf_elements"): [(0, 1, 3), (2, 0, 3), (2, 3, 5), (4, 2, 5)],
    ("polygon", 5, "pipeline"): [(1, 2, 0), (2, 3, 0), (3, 4, 0)],
    ("polygon", 5, "vbuf_elements"): [(1, 2, 0), (2, 3, 0), (3, 4, 0)],
    ("triangle_strip", 5, "pipeline"): [(0, 1, 2), (2, 1, 3), (2, 3, 4)],
    ("triangle_fan", 5, "vbuf_arrays"): [(0, 1, 2), (0, 2, 3), (0, 3, 4)],
}


@pytest.mark.parametrize("key", list(LLVMPIPE))
def test_llvmpipe_decompositions_keep_the_triangles_and_provoke_by_the_last_corner(key):
    tris, provoking, ignored = assemble(*key)
    gl_tris, gl_provoking, gl_ignored = assemble(*key[:2])
    assert [tuple(t) for t in tris.tolist()] == LLVMPIPE[key]
    assert np.array_equal(provoking, gl_provoking) and ignored == gl_ignored
    if key[2] != "vbuf_arrays":  # smooth shading only, where no vertex provokes
        assert np.array_equal(tris[:, 2], provoking)
    if key[0] != "quads":  # the same triangles, per quad (quads: the other diagonal but for vbuf_arrays)
        def pairs(t):
            return sorted(sorted(map(sorted, t[i:i + 2])) for i in range(0, len(t), 2)) if key[0] == "quad_strip" \
                else [sorted(x) for x in t]
        assert pairs(tris.tolist()) == pairs(gl_tris.tolist())


def test_llvmpipe_decomposes_by_vertex_segment():
    """Only a segment with a triangle outside is decomposed by the pipeline; quads of an arrays call
    share a segment of 4096 vertices (1024 quads), an indexed call's 1024 indices (256 quads); quad
    strips' segments overlap by 2 vertices (2047 and 511 quads)."""
    for primitive, n, step in (("quads", 4 * 1030, 4), ("quad_strip", 2 * 2100 + 2, 2)):
        for indexed in (False, True):
            per = (LLVMPIPE_SEGMENT[indexed] - 4) // step + 1
            m = 2 * ((n - 4) // step + 1)
            outside = np.zeros(m, bool)
            assert np.array_equal(llvmpipe_assemble(primitive, n, indexed, False, outside)[0],
                                  assemble(primitive, n, "vbuf_elements" if indexed else "vbuf_arrays")[0])
            outside[-1] = True  # the last quad: its segment only
            tris = llvmpipe_assemble(primitive, n, indexed, False, outside)[0]
            pipe = assemble(primitive, n, "pipeline")[0]
            vbuf = assemble(primitive, n, "vbuf_elements" if indexed else "vbuf_arrays")[0]
            first = 2 * per * ((m // 2 - 1) // per)  # the last segment's first triangle
            assert np.array_equal(tris[first:], pipe[first:]) and np.array_equal(tris[:first], vbuf[:first])
            assert first == (2 * 1024 if primitive == "quads" else 2 * 2047) if not indexed else first > 0
            assert not np.array_equal(pipe[first - 2:first], vbuf[first - 2:first]) or (indexed and primitive == "quads")
            # polygons and fans decompose alike on every path
            assert np.array_equal(llvmpipe_assemble("polygon", 7, indexed, True, np.ones(5, bool))[0],
                                  assemble("polygon", 7, "pipeline")[0])


def test_an_unknown_decomposition_is_refused():
    with pytest.raises(ValueError, match="decomposition"):
        assemble("quads", 4, "llvm")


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


coords = st.integers(-(1 << 20) + 1, (1 << 20) - 1)


@given(st.lists(st.tuples(*[coords] * 6), min_size=0, max_size=20))
def test_signed_area_is_the_exact_cross_product_jitted_and_plain(corners):
    """signed_area2 (one kernel for the reorganizer's facing and the Poly Engine's zero-area test) is
    the exact integer cross product, in the plain-Python run too, over the Poly Engine's widest
    coordinate range (|x|, |y| < 2**20)."""
    from archsim.core import jit

    X = np.array([c[0::2] for c in corners], np.int64).reshape(-1, 3)
    Y = np.array([c[1::2] for c in corners], np.int64).reshape(-1, 3)
    want = [(x1 - x0) * (y2 - y0) - (x2 - x0) * (y1 - y0) for (x0, y0, x1, y1, x2, y2) in corners]
    got = signed_area2(X, Y)
    with jit.disabled():
        plain = signed_area2(X, Y)
    assert got.dtype == np.int64 and got.tolist() == want == plain.tolist()
