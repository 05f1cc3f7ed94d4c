"""The Geometry Engine's texture coordinates (archsim/units/geometry_engine/texgen.py): generation in its
documented float32 order, GL's sphere map, the eye planes' inverse modelview, the texture matrix."""

from __future__ import annotations

import numpy as np
from hypothesis import example, given, settings, strategies as st
from hypothesis.extra.numpy import arrays

from archsim.units import geometry_engine as ge
from archsim.units.geometry_engine.texgen import TexCoords, inverse, sphere_map, texture_coordinates

F32 = np.float32
finite = st.floats(-100, 100, allow_nan=False, width=32)
vec4 = arrays(np.float32, (5, 4), elements=finite)


def dot4(p, v):
    """((p0 x + p1 y) + p2 z) + p3 w in float32, one rounding per operation."""
    p, v = p.astype(F32), v.astype(F32)
    return ((p[0] * v[0] + p[1] * v[1]) + p[2] * v[2]) + p[3] * v[3]


def state(gen, obj=None, eye=None, matrix=None, normalize=False):
    planes = arrays_or(obj), arrays_or(eye)
    return TexCoords(tuple(gen), planes[0], planes[1], ge.identity() if matrix is None else matrix, normalize)


def arrays_or(p):
    return np.eye(4, dtype=F32) if p is None else np.asarray(p, F32)


@settings(max_examples=40, deadline=None)
@given(vec4, vec4, arrays(np.float32, (4, 4), elements=finite), arrays(np.float32, (4, 4), elements=finite))
def test_linear_generation_is_dot4_of_the_plane_in_order_and_host_coordinates_pass(host, obj, oplanes, eplanes):
    eye = obj[::-1].copy()
    gen = ("object_linear", "eye_linear", None, "object_linear")
    with np.errstate(all="ignore"):
        out = texture_coordinates(host, obj, eye, None, state(gen, oplanes, eplanes))
        for k in range(len(obj)):
            assert out[k, 0] == dot4(oplanes[0], obj[k]) or np.isnan(out[k, 0])
            assert out[k, 1] == dot4(eplanes[1], eye[k]) or np.isnan(out[k, 1])
            assert out[k, 3] == dot4(oplanes[3], obj[k]) or np.isnan(out[k, 3])
    assert np.array_equal(out[:, 2], host[:, 2])  # r: the host's


def test_the_texture_matrix_transforms_after_generation():
    host = np.array([[0.25, 0.5, 0.0, 1.0], [1.0, 2.0, 3.0, 1.0]], F32)
    m = ge.mat_mul(ge.translate_matrix(0.5, -1.0, 0.0), ge.scale_matrix(2.0, 3.0, 1.0))
    out = texture_coordinates(host, host, None, None, state((None,) * 4, matrix=m))
    assert np.array_equal(out, ge.transform(m, host))
    assert np.array_equal(out[0], np.array([1.0, 0.5, 0.0, 1.0], F32))


def test_sphere_map_of_gl_equation_2_6():
    # looking down -z at a point on the axis with the normal facing the eye: r = (0, 0, 1), s = t = 1/2
    s, t = sphere_map(np.array([[0, 0, -5, 1]], F32), np.array([[0, 0, 1]], F32))
    assert (s[0], t[0]) == (0.5, 0.5)
    # a normal tilted 45 degrees about y: u = (0, 0, -1), r = u - 2 (n.u) n = (-1, 0, 0), m = 2 sqrt(2)
    n = np.array([[-np.sqrt(0.5), 0, np.sqrt(0.5)]], F32)
    s, t = sphere_map(np.array([[0, 0, -1, 1]], F32), n)
    assert abs(float(s[0]) - (0.5 - 1 / (2 * np.sqrt(2)))) < 1e-6 and t[0] == 0.5


@settings(max_examples=50, deadline=None)
@given(arrays(np.float32, (6, 4), elements=st.floats(-10, 10, width=32)),
       arrays(np.float32, (6, 3), elements=st.floats(-1, 1, width=32)))
@example(np.array([[0, 3.9397736e-22, 0, 0]] * 6, np.float32), np.zeros((6, 3), np.float32))  # subnormal squares
def test_sphere_map_is_within_float32_of_the_float64_formula_and_in_0_1(eye, normals):
    eye[:, 2] = -np.abs(eye[:, 2]) - F32(0.5)  # in front of the eye
    n64 = normals.astype(np.float64)
    n64 /= np.maximum(np.linalg.norm(n64, axis=1, keepdims=True), 1e-3)
    nrm = n64.astype(F32)
    s, t = sphere_map(eye, nrm)
    u = eye[:, :3].astype(np.float64)
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    n = nrm.astype(np.float64)
    r = u - 2 * np.sum(n * u, axis=1, keepdims=True) * n
    m = 2 * np.sqrt(r[:, 0] ** 2 + r[:, 1] ** 2 + (r[:, 2] + 1) ** 2)
    ok = m > 1e-2  # near r = (0, 0, -1) the map is singular: float32 cancellation is unbounded there
    assert np.all(np.abs(s[ok] - (r[ok, 0] / m[ok] + 0.5)) < 1e-4 / m[ok])
    assert np.all(np.abs(t[ok] - (r[ok, 1] / m[ok] + 0.5)) < 1e-4 / m[ok])
    # |rx|, |ry| <= m / 2, so s and t lie in [0, 1] up to the last additions' rounding, wherever
    # (m / 2)^2 is a normal float32 (m > 2^-62): below that the squares are subnormal, their relative
    # error unbounded, and m no longer bounds rx and ry (next to the singular point; an eye vector
    # (0, 1e-21, -1) with a zero normal gave t = 1.00004)
    normal = m > 2.0 ** -61
    assert np.all((s[normal] >= -1e-6) & (s[normal] <= 1 + 1e-6) & (t[normal] >= -1e-6) & (t[normal] <= 1 + 1e-6))


@settings(max_examples=50, deadline=None)
@given(st.floats(-180, 180), arrays(np.float32, (3,), elements=st.floats(-5, 5, width=32)),
       st.floats(0.25, 4))
def test_inverse_and_the_eye_plane(angle, offset, scale):
    m = ge.mat_mul(ge.translate_matrix(*offset), ge.mat_mul(ge.rotate_matrix(angle, 0.3, 1.0, -0.2),
                                                            ge.scale_matrix(scale, scale, scale)))
    inv = inverse(m)
    assert np.allclose(inv.astype(np.float64) @ m.astype(np.float64), np.eye(4), atol=1e-4)
    # GL 1.1 section 2.10.4: the eye plane (p M^-1) dotted with the eye vertex M v is the plane dotted with v
    plane = np.array([0.5, -1.0, 2.0, 0.25], F32)
    v = np.array([1.0, 2.0, -3.0, 1.0], F32)
    eye = ge.transform(m, v[None])[0]
    got = dot4(ge.eye_plane(plane, m), eye)
    assert abs(float(got) - float(plane.astype(np.float64) @ v)) < 1e-3 * (1 + abs(float(plane @ v)))


def test_a_singular_modelview_gives_a_zero_eye_plane():
    assert not inverse(np.zeros((4, 4), F32)).any()
