"""The Geometry Engine: matrices, transforms, lighting, clipping, window transform and snapping.

Expectations come from three places, never from the unit's own code:
- float64 references written here from the definitions (the GL 1.x spec, section 2.13.1, for
  lighting; glRotate/glOrtho/glFrustum; Sutherland-Hodgman in float64 for clipping), compared within
  stated tolerances;
- explicit scalar float32 loops that spell out the documented operation order, compared bit for bit
  (so the documented order is the one the vectorised code really uses);
- exact rationals (fractions.Fraction) for every rounding to integers.

Tolerances are in units of u = 2**-24, float32's unit roundoff (half an ulp): a chain of k float32
operations is within about k*u of the exact result relative to the magnitudes involved (for a dot
product, k*u times sum |a_i b_i|), so each tolerance is a small multiple of the operation count.
"""

from __future__ import annotations

import contextlib
import math
from fractions import Fraction

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st
from hypothesis.extra.numpy import arrays

from archsim.units import geometry_engine as ge
from archsim.core import jit
from archsim.core.fixedpoint import Rounding, round_fraction

F32 = np.float32
U = 2.0**-24  # float32 unit roundoff


def f32(x):
    return np.asarray(x, dtype=F32)


def rng_for(seed: int):
    return np.random.default_rng(seed)


seeds = st.integers(0, 2**32 - 1)


# ------------------------------------------------------------------------------------ matrix math


def scalar_dot4(a, b):
    """((a0*b0 + a1*b1) + a2*b2) + a3*b3 with float32 scalars, one rounding per operation."""
    s = F32(a[0]) * F32(b[0])
    s = s + F32(a[1]) * F32(b[1])
    s = s + F32(a[2]) * F32(b[2])
    return s + F32(a[3]) * F32(b[3])


@pytest.mark.parametrize("seed", range(4))
def test_mat_mul_is_the_documented_scalar_order_bit_for_bit(seed):
    r = rng_for(seed)
    a, b = f32(r.normal(size=(4, 4)) * 10), f32(r.normal(size=(4, 4)))
    want = np.array([[scalar_dot4(a[i, :], b[:, j]) for j in range(4)] for i in range(4)], F32)
    got = ge.mat_mul(a, b)
    assert got.dtype == F32 and np.array_equal(got.view(np.uint32), want.view(np.uint32))
    # and within the 4-term dot product bound 4u * sum|a||b| (doubled) of the float64 product
    exact = np.einsum("ik,kj->ij", a.astype(np.float64), b.astype(np.float64))
    bound = 8 * U * np.einsum("ik,kj->ij", np.abs(a.astype(np.float64)), np.abs(b.astype(np.float64)))
    assert np.all(np.abs(got - exact) <= bound)


finite32 = st.floats(-1e6, 1e6, allow_nan=False, width=32)


@given(arrays(F32, (4, 4), elements=finite32), arrays(F32, (5, 4), elements=finite32))
def test_transform_is_dot4_per_row_and_close_to_float64(m, v):
    got = ge.transform(m, v)
    want = np.array([[scalar_dot4(m[i, :], v[k]) for i in range(4)] for k in range(len(v))], F32)
    assert np.array_equal(got, want)
    m64, v64 = m.astype(np.float64), v.astype(np.float64)
    exact = np.einsum("ij,kj->ki", m64, v64)
    # 4u * sum|m||v| (doubled), plus 2**-149 per operation for products that underflow
    bound = 8 * U * np.einsum("ij,kj->ki", np.abs(m64), np.abs(v64)) + 8 * 2.0**-149
    assert np.all(np.abs(got - exact) <= bound)


def test_identity_translate_scale():
    assert np.array_equal(ge.identity(), np.eye(4, dtype=F32))
    v = f32([[1, 2, 3, 1], [4, 5, 6, 0]])
    assert np.array_equal(ge.transform(ge.translate_matrix(1, -2, 0.5), v), f32([[2, 0, 3.5, 1], [4, 5, 6, 0]]))
    assert np.array_equal(ge.transform(ge.scale_matrix(2, 3, -1), v), f32([[2, 6, -3, 1], [8, 15, -6, 0]]))


def rotation_reference(angle_deg, x, y, z):
    """glRotate in float64 (Rodrigues' formula about the normalised axis)."""
    a = math.radians(angle_deg)
    u = np.array([x, y, z], np.float64) / math.sqrt(x * x + y * y + z * z)
    K = np.array([[0, -u[2], u[1]], [u[2], 0, -u[0]], [-u[1], u[0], 0]])
    R = np.eye(3) + math.sin(a) * K + (1 - math.cos(a)) * np.einsum("ij,jk->ik", K, K)
    out = np.eye(4)
    out[:3, :3] = R
    return out


@given(st.floats(-720, 720, width=32), arrays(F32, 3, elements=st.floats(-10, 10, width=32)))
def test_rotate_matrix_matches_glrotate(angle, axis):
    if np.sqrt(np.sum(axis.astype(np.float64) ** 2)) < 1e-3:
        return
    got = ge.rotate_matrix(angle, *axis)
    # entries are at most 1: sin/cos rounded (u each), normalisation (~4u), 3 more ops (~3u)
    assert np.allclose(got, rotation_reference(float(angle), *map(float, axis)), rtol=0, atol=16 * U)


def test_rotate_examples():
    r = ge.rotate_matrix(90, 0, 0, 2)
    assert np.allclose(ge.transform(r, f32([[1, 0, 0, 1]])), [[0, 1, 0, 1]], atol=1e-7)
    assert np.array_equal(ge.rotate_matrix(30, 0, 0, 0), ge.identity())  # as Mesa: a zero axis does nothing


def ortho_reference(l, r, b, t, n, f):
    return np.array([[2 / (r - l), 0, 0, -(r + l) / (r - l)], [0, 2 / (t - b), 0, -(t + b) / (t - b)],
                     [0, 0, -2 / (f - n), -(f + n) / (f - n)], [0, 0, 0, 1]])


def frustum_reference(l, r, b, t, n, f):
    return np.array([[2 * n / (r - l), 0, (r + l) / (r - l), 0], [0, 2 * n / (t - b), (t + b) / (t - b), 0],
                     [0, 0, -(f + n) / (f - n), -2 * f * n / (f - n)], [0, 0, -1, 0]])


boxes = st.tuples(*[st.floats(-50, 50, width=32)] * 4, st.floats(0.0625, 10, width=32),
                  st.floats(10.5, 1000, width=32))


def spread(box):
    """Make a box usable (left < right, bottom < top), keeping hypothesis' values otherwise."""
    l, r, b, t, n, f = (float(v) for v in box)
    l, r = min(l, r), max(l, r) + 0.5
    b, t = min(b, t), max(b, t) + 0.5
    return tuple(float(F32(v)) for v in (l, r, b, t, n, f))


@given(boxes)
def test_ortho_and_frustum_match_their_gl_definitions(box):
    box = spread(box)
    # each entry is at most 3 float32 operations on float32 inputs; the deltas may cancel, so the
    # bound is relative to the magnitudes that went in (|r| + |l|) / |r - l|
    l, r, b, t, n, f = box
    cond = max((abs(r) + abs(l)) / (r - l), (abs(t) + abs(b)) / (t - b), (f + n) / (f - n), 1.0)
    for fn, ref in ((ge.ortho_matrix, ortho_reference), (ge.frustum_matrix, frustum_reference)):
        got, want = fn(*box), ref(*box)
        assert np.all(np.abs(got - want) <= 8 * U * cond * np.maximum(np.abs(want), 1e-30)), fn.__name__


def test_window_is_frustum_applied_to_identity_and_follows_the_c_code():
    for box in [(-1, 1, -1, 1, 1, 10), (-0.3, 0.7, -0.2, 0.55, 0.1, 77.7), (2, 3, -5, -4, 3.3, 3.4)]:
        w = ge.window_matrix(*box)
        assert np.array_equal(ge.mat_mul(ge.identity(), ge.frustum_matrix(*box)), w)
        l, r, b, t, n, f = (F32(v) for v in box)
        zd = f - n
        # matrix[3][2] = -(2.0*far*near)/Zdelta: a double expression stored to float
        assert w[2, 3] == F32(-(2.0 * float(f) * float(n)) / float(zd))
        # matrix[2][0] = (right+left)/Xdelta: float operations
        assert w[0, 2] == (r + l) / (r - l)
        assert w[3, 2] == -1 and w[3, 3] == 0


def test_window_follows_the_double_expression_where_float_would_differ():
    """Find frustums where float-only arithmetic for -(2*far*near)/Zdelta gives another float32: the
    model must give the C code's (double) value there."""
    r = rng_for(7)
    found = 0
    for _ in range(2000):
        n, f = F32(r.uniform(0.01, 10)), F32(r.uniform(11, 1000))
        dbl = F32(-(2.0 * float(f) * float(n)) / float(f - n))
        flt = -(F32(2) * f * n) / (f - n)
        if dbl != flt:
            found += 1
            assert ge.window_matrix(-1, 1, -1, 1, n, f)[2, 3] == dbl
    assert found > 0


@pytest.mark.parametrize("fn,box", [
    (ge.frustum_matrix, (1, 1, -1, 1, 1, 10)), (ge.frustum_matrix, (-1, 1, 2, 2, 1, 10)),
    (ge.frustum_matrix, (-1, 1, -1, 1, 5, 5)), (ge.frustum_matrix, (-1, 1, -1, 1, 0, 10)),
    (ge.frustum_matrix, (-1, 1, -1, 1, 1, -10)), (ge.window_matrix, (-1, 1, -1, 1, -1, 10)),
    (ge.window_matrix, (0.5, 0.5, -1, 1, 1, 10)), (ge.ortho_matrix, (-1, 1, -1, 1, 3, 3)),
    (ge.ortho_matrix, (2, 2, -1, 1, -1, 1)), (ge.frustum_matrix, (-1, 1, -1, 1, float("nan"), 10)),
    (ge.frustum_matrix, (1.0, 1.00000001, -1, 1, 1, 10)),  # equal once rounded to float32
    # not finite (ortho has no other check that an infinity or a NaN would fail), 1e39 once in float32
    (ge.ortho_matrix, (float("-inf"), 1, -1, 1, -1, 1)), (ge.ortho_matrix, (-1, 1, float("nan"), 1, -1, 1)),
    (ge.ortho_matrix, (-1, 1e39, -1, 1, -1, 1)),
])
def test_invalid_frustums_raise(fn, box):
    with pytest.raises(ValueError), np.errstate(over="ignore"):  # (1e39 becomes an infinite float32 quietly)
        fn(*box)


def test_invalid_subpixmap_and_genwindow_raise():
    with pytest.raises(ValueError):
        ge.subpixmap_matrix(-1, 1, -1, 1, 0, 10, 0.5, 0.5, 64, 64)
    with pytest.raises(ValueError):
        ge.subpixmap_matrix(-1, 1, -1, 1, 1, 10, 0.5, 0.5, 0, 64)
    with pytest.raises(ValueError):
        ge.genwindow_matrix(-1, 1, -1, 1, 1, 10, 0.5, 0.5, 0.1, 0.1, 0.0, 64, 64)
    with pytest.raises(ValueError):
        ge.genwindow_matrix(-1, 1, 3, 3, 1, 10, 0.5, 0.5, 0.1, 0.1, 5.0, 64, 64)


def project(m, eye_points, viewport):
    xw, yw, _ = ge.window_coordinates(ge.transform(m, eye_points), viewport, (0.0, 1.0))
    return xw.astype(np.float64), yw.astype(np.float64)


def points_in_frustum(r, box, count, z=None):
    l, rr, b, t, n, f = box
    ze = -r.uniform(n * 1.1, f * 0.9, count) if z is None else np.full(count, -z)
    xe = r.uniform(l, rr, count) * (-ze) / n
    ye = r.uniform(b, t, count) * (-ze) / n
    return f32(np.stack([xe, ye, ze, np.ones(count)], axis=1))


@given(seeds, st.floats(-1, 1, width=32), st.floats(-1, 1, width=32))
@settings(max_examples=40)
def test_subpixmap_moves_points_by_the_subpixel_offset(seed, pixdx, pixdy):
    r = rng_for(seed)
    box = spread(r.uniform(-5, 5, 4).tolist() + [r.uniform(0.1, 2), r.uniform(5, 100)])
    vw, vh = int(r.integers(16, 1281)), int(r.integers(16, 1025))
    viewport = (int(r.integers(0, 100)), int(r.integers(0, 100)), vw, vh)
    p = points_in_frustum(r, box, 16)
    x0, y0 = project(ge.window_matrix(*box), p, viewport)
    x1, y1 = project(ge.subpixmap_matrix(*box, pixdx, pixdy, vw, vh), p, viewport)
    # ~10 float32 operations of relative error u each on values up to the window's extent in pixels;
    # the frustum's (r+l)/(r-l) loses (|r|+|l|)/(r-l) more when l and r nearly cancel (measured
    # worst case: 1.5u of extent times that factor)
    l, r_, b, t = box[:4]
    cond = 1 + max((abs(l) + abs(r_)) / (r_ - l), (abs(b) + abs(t)) / (t - b))
    tol = 8 * U * (viewport[0] + vw + viewport[1] + vh) * cond
    assert np.all(np.abs((x1 - x0) - float(pixdx)) <= tol)
    assert np.all(np.abs((y1 - y0) - float(pixdy)) <= tol)


@given(seeds, st.floats(-0.5, 0.5, width=32), st.floats(-0.5, 0.5, width=32))
@settings(max_examples=40)
def test_genwindow_keeps_the_focal_plane_still(seed, lensdx, lensdy):
    r = rng_for(seed)
    box = spread(r.uniform(-3, 3, 4).tolist() + [r.uniform(0.5, 2), r.uniform(50, 100)])
    vw, vh = int(r.integers(16, 1281)), int(r.integers(16, 1025))
    viewport = (0, 0, vw, vh)
    pixdx, pixdy = r.uniform(-0.5, 0.5, 2)
    focal = float(F32(r.uniform(box[4] * 2, box[5] * 0.5)))
    still = ge.genwindow_matrix(*box, pixdx, pixdy, 0.0, 0.0, focal, vw, vh)
    # without a lens offset genwindow is subpixmap, bit for bit
    assert np.array_equal(still, ge.subpixmap_matrix(*box, pixdx, pixdy, vw, vh))
    moved = ge.genwindow_matrix(*box, pixdx, pixdy, lensdx, lensdy, focal, vw, vh)
    on_plane = points_in_frustum(r, box, 16, z=focal)
    x0, y0 = project(still, on_plane, viewport)
    x1, y1 = project(moved, on_plane, viewport)
    # as above, with the lens shift's rounding relative to the frustum's size (measured at most 1.3u)
    tol = 8 * U * (vw + vh) * (1 + abs(box[0]) + abs(box[1]) + abs(box[2]) + abs(box[3]))
    assert np.all(np.abs(x1 - x0) <= tol) and np.all(np.abs(y1 - y0) <= tol)
    if abs(lensdx) > 0.05:  # and a point far from the focal plane does move
        off = points_in_frustum(r, box, 1, z=box[5] * 0.9)
        assert abs(project(moved, off, viewport)[0][0] - project(still, off, viewport)[0][0]) > 1e-3


# ----------------------------------------------------------------------------------- normals


def scalar_normal_matrix(mv):
    a = [[F32(mv[i][j]) for j in range(3)] for i in range(3)]
    c = [[None] * 3 for _ in range(3)]
    for i in range(3):
        for j in range(3):
            r0, r1 = [k for k in range(3) if k != i]
            c0, c1 = [k for k in range(3) if k != j]
            minor = a[r0][c0] * a[r1][c1] - a[r0][c1] * a[r1][c0]
            c[i][j] = minor if (i + j) % 2 == 0 else -minor
    det = (a[0][0] * c[0][0] + a[0][1] * c[0][1]) + a[0][2] * c[0][2]
    return np.array([[c[i][j] / det for j in range(3)] for i in range(3)], F32)


def random_modelview(r):
    m = ge.rotate_matrix(r.uniform(-180, 180), *r.normal(size=3))
    m = ge.mat_mul(m, ge.scale_matrix(*r.uniform(0.5, 2, 3) * r.choice([-1, 1], 3)))
    return ge.mat_mul(ge.translate_matrix(*r.normal(size=3) * 5), m)


@pytest.mark.parametrize("seed", range(5))
def test_normal_matrix_is_the_inverse_transpose(seed):
    r = rng_for(seed)
    mv = random_modelview(r)
    nm = ge.normal_matrix(mv)
    assert np.array_equal(nm, scalar_normal_matrix(mv))
    want = np.linalg.inv(mv[:3, :3].astype(np.float64)).T
    # condition number <= 4 (scales in [0.5, 2]): cofactors (2 ops), det (5), division (1), times cond
    assert np.all(np.abs(nm - want) <= 64 * U * np.abs(want).max())
    normals = f32(r.normal(size=(6, 3)))
    got = ge.transform_normals(nm, normals)
    want_n = np.array([[(nm[i, 0] * v[0] + nm[i, 1] * v[1]) + nm[i, 2] * v[2] for i in range(3)] for v in normals])
    assert np.array_equal(got, want_n.astype(F32))


def test_normal_matrix_of_a_singular_matrix_is_zero():
    assert np.array_equal(ge.normal_matrix(ge.scale_matrix(1, 0, 1)), np.zeros((3, 3), F32))


def test_normal_matrix_raises_in_the_callers_error_mode_whatever_an_earlier_call_kept():
    """A modelview whose cofactors overflow float32: ignored, its values (zeros: the determinant is not
    finite); then in a raising error mode the overflow raises, not the earlier call's kept matrix."""
    mv = ge.scale_matrix(1e20, 1e20, 1)
    with np.errstate(all="ignore"):
        assert np.array_equal(ge.normal_matrix(mv), np.zeros((3, 3), F32))
    with np.errstate(over="raise"), pytest.raises(FloatingPointError):
        ge.normal_matrix(mv)


@given(arrays(F32, (8, 3), elements=st.floats(-1e3, 1e3, width=32)))
def test_normalize(v):
    got = ge.normalize(v)
    for k in range(len(v)):
        x, y, z = (F32(c) for c in v[k])
        s = np.sqrt((x * x + y * y) + z * z)
        want = [F32(0)] * 3 if s == 0 else [x / s, y / s, z / s]
        assert got[k].tolist() == [float(c) for c in want]
    length = np.sqrt(np.sum(got.astype(np.float64) ** 2, axis=1))
    nonzero = np.sqrt(np.sum(v.astype(np.float64) ** 2, axis=1)) > 1e-15
    assert np.all(np.abs(length[nonzero] - 1) <= 8 * U)


# ----------------------------------------------------------------------------------- lighting


def gl_lighting_reference(eye, normals, lights, model, mat, negate):
    """GL 1.x spec 2.13.1 in float64, vectorised over vertices. Returns (rgba, ok): ok marks vertices
    away from the equation's discontinuities (n.VP = 0 switches the specular term on; the spotlight's
    cutoff cone switches the light off), where float32 and float64 may fall on different sides."""
    e = eye.astype(np.float64)
    n = normals.astype(np.float64) * (-1.0 if negate else 1.0)
    V = e[:, :3] / e[:, 3:4]
    def unit(v):
        return v / np.linalg.norm(v, axis=-1, keepdims=True)
    def dot(a, b):
        return np.sum(a * b, axis=-1)
    am, dm, sm, em = (np.array(getattr(mat, k), np.float64) for k in ("ambient", "diffuse", "specular", "emission"))
    c = em[:3] + am[:3] * np.array(model.ambient[:3])
    c = np.broadcast_to(c, (len(e), 3)).copy()
    ok = np.ones(len(e), bool)
    for lt in lights:
        P = np.array(lt.position, np.float64)
        if P[3] != 0:
            VP = P[:3] / P[3] - V
            d = np.linalg.norm(VP, axis=-1)
            VPu = VP / d[:, None]
            att = 1.0 / (lt.constant_attenuation + lt.linear_attenuation * d + lt.quadratic_attenuation * d * d)
        else:
            VPu = np.broadcast_to(unit(P[:3]), V.shape)
            att = np.ones(len(e))
        if lt.spot_cutoff != 180:
            cosang = np.maximum(dot(-VPu, unit(np.array(lt.spot_direction))), 0)
            cut = math.cos(math.radians(lt.spot_cutoff))
            spot = np.where(cosang >= cut, cosang ** lt.spot_exponent, 0)
            ok &= np.abs(cosang - cut) > 1e-4
        else:
            spot = np.ones(len(e))
        ndl = dot(n, VPu)
        ok &= np.abs(ndl) > 1e-4
        VPe = unit(-V) if model.local_viewer else np.array([0.0, 0.0, 1.0])
        h = unit(VPu + VPe)
        spec = np.where(ndl > 0, np.maximum(dot(n, h), 0) ** mat.shininess, 0)
        # Non-unit normals raise n.h above 1, and n.h ** 128 past float32's range, while a spot factor
        # can underflow it: float32 and float64 then meet 0 * huge differently (found by hypothesis:
        # |n| = 4.5, shininess 128, spot exponent 40). Such vertices are outside what is compared.
        ok &= (spec <= 1e30) & ((spot == 0) | (spot >= 1e-30))
        term = (am[:3] * np.array(lt.ambient[:3]) + np.maximum(ndl, 0)[:, None] * dm[:3] * np.array(lt.diffuse[:3])
                + spec[:, None] * sm[:3] * np.array(lt.specular[:3]))
        c += (att * spot)[:, None] * term
    rgba = np.concatenate([np.clip(c, 0, 1), np.full((len(e), 1), min(max(dm[3], 0), 1))], axis=1)
    return rgba, ok, float(np.max(c))


def random_scene(r, n_vertices=64):
    """Vertices in front of the eye, several lights of every kind, random colours."""
    def colour(scale=1.0):
        return tuple(float(v) for v in np.append(r.uniform(0, scale, 3), r.uniform(0, 1)))
    lights = []
    for kind in r.permutation(["directional", "point", "spot", "directional-spot", "point"])[: r.integers(1, 6)]:
        pos = r.normal(size=3) * 4
        lt = dict(enabled=True, ambient=colour(0.1), diffuse=colour(0.4), specular=colour(0.4))
        if kind.startswith("directional"):
            lt["position"] = (*pos, 0.0)
        else:
            w = float(r.choice([1.0, 2.0, 0.5]))
            lt["position"] = (*(pos * w), w)
            lt.update(constant_attenuation=r.uniform(0.5, 2), linear_attenuation=r.choice([0, r.uniform(0, 0.3)]),
                      quadratic_attenuation=r.choice([0, r.uniform(0, 0.1)]))
        if kind.endswith("spot"):
            lt.update(spot_direction=tuple(-pos + r.normal(size=3)), spot_exponent=float(r.choice([0, 1, 7.5, 40])),
                      spot_cutoff=float(r.choice([20, 45, 90])))
        lights.append(ge.Light(**lt))
    def material():
        return ge.Material(ambient=colour(), diffuse=colour(), specular=colour(), emission=colour(0.1),
                           shininess=float(r.choice([0, 1, 5.5, 30, 128])))
    model = ge.LightModel(ambient=colour(0.3), local_viewer=bool(r.integers(2)), two_side=bool(r.integers(2)))
    xyz = np.stack([r.uniform(-3, 3, n_vertices), r.uniform(-3, 3, n_vertices), r.uniform(-8, -1, n_vertices)], 1)
    w = r.choice([1.0, 1.0, 2.0], n_vertices)[:, None]
    eye = f32(np.concatenate([xyz * w, w], axis=1))
    normals = f32(r.normal(size=(n_vertices, 3)) * r.choice([1.0, 0.5, 2.0]))
    return eye, normals, lights, model, material(), material()


@given(seeds)
@settings(max_examples=150)
def test_lighting_matches_the_gl_spec_in_float64(seed):
    """... or, where a lit colour passes float32's range (non-unit normals raise n.h above 1, and n.h ** 128
    past 3.4e38), refuses it as overflow (issue 17: never a silently infinite colour), which the float64
    reference confirms: some unclamped colour of the scene lies beyond 1e37."""
    r = rng_for(seed)
    eye, normals, lights, model, front, back = random_scene(r)
    try:
        got_f, got_b = ge.light_vertices(eye, normals, lights, model, front, back)
    except ValueError as e:
        assert "overflows float32" in str(e)
        peaks = [gl_lighting_reference(eye, normals, lights, model, mat, neg)[2]
                 for mat, neg in ((front, False), (back, True))]
        assert max(peaks) > 1e37, peaks
        return
    assert got_f.dtype == F32 and got_f.shape == (len(eye), 4)
    assert (got_b is None) == (not model.two_side)
    faces = [(got_f, front, False)] + ([(got_b, back, True)] if model.two_side else [])
    for got, mat, negate in faces:
        want, ok, _ = gl_lighting_reference(eye, normals, lights, model, mat, negate)
        # ~40 float32 operations per light, each within u; a power x**s turns a relative error e of x
        # into s*e, so the exponents (up to 128 + 40) scale the bound; colours are at most 1.
        # Measured over 1500 scenes: at most 1.6 of this unit, 600u = 3.6e-5 absolute.
        tol = 8 * U * (1 + mat.shininess + max([lt.spot_exponent for lt in lights] + [0])) * (1 + len(lights))
        assert np.all(np.abs(got[ok] - want[ok]) <= tol)


def scalar_lighting(eye, normals, lights, model, mat, negate):
    """The documented float32 order (light_vertices' docstring), one vertex and one light at a time."""
    one, zero = F32(1), F32(0)
    def norm3(x, y, z):
        s = np.sqrt((x * x + y * y) + z * z)
        return (zero, zero, zero) if not s > 0 else (x / s, y / s, z / s)
    def dot3(a, b):
        return (a[0] * b[0] + a[1] * b[1]) + a[2] * b[2]
    def powf(x, e):  # float64 power rounded once, saturating at the largest float32
        return F32(min(np.power(np.float64(x), np.float64(e)), float(np.finfo(F32).max)))
    A = lambda lt, k: [F32(getattr(mat, k)[c]) * F32(getattr(lt, k)[c]) for c in range(3)]
    out = np.empty((len(eye), 4), F32)
    for v in range(len(eye)):
        x, y, z, w = (F32(c) for c in eye[v])
        V = (x / w, y / w, z / w)
        nrm = tuple(F32(c) for c in normals[v])
        col = [F32(mat.emission[c]) + F32(mat.ambient[c]) * F32(model.ambient[c]) for c in range(3)]
        for lt in lights:
            P = [F32(c) for c in lt.position]
            if P[3] != 0:
                d = [P[i] / P[3] - V[i] for i in range(3)]
                dist2 = (d[0] * d[0] + d[1] * d[1]) + d[2] * d[2]
                dist = np.sqrt(dist2)
                L = [d[i] / dist for i in range(3)]
                att = one / ((F32(lt.constant_attenuation) + F32(lt.linear_attenuation) * dist)
                             + F32(lt.quadratic_attenuation) * dist2)
            else:
                L = norm3(P[0], P[1], P[2])
                att = one
            scale = att
            if lt.spot_cutoff != 180:
                s = norm3(*(F32(c) for c in lt.spot_direction))
                c = max(dot3((-L[0], -L[1], -L[2]), s), zero)
                spot = powf(c, lt.spot_exponent) if c >= F32(math.cos(lt.spot_cutoff * (math.pi / 180))) else zero
                scale = att * spot
            nl = dot3(nrm, L)
            if model.local_viewer:
                E = norm3(-V[0], -V[1], -V[2])
                h = norm3(L[0] + E[0], L[1] + E[1], L[2] + E[2])
            else:
                h = norm3(L[0], L[1], L[2] + one)
            nh = dot3(nrm, h)
            if negate:
                nl, nh = -nl, -nh
            spec = powf(max(nh, zero), mat.shininess) if nl > zero else zero
            a_, d_, s_ = A(lt, "ambient"), A(lt, "diffuse"), A(lt, "specular")
            for c in range(3):
                col[c] = col[c] + scale * ((a_[c] + max(nl, zero) * d_[c]) + spec * s_[c])
        out[v, :3] = [min(max(c, zero), one) for c in col]
        out[v, 3] = min(max(F32(mat.diffuse[3]), zero), one)
    return out


@pytest.mark.parametrize("seed", range(4))
def test_lighting_is_the_documented_scalar_order_bit_for_bit(seed):
    r = rng_for(100 + seed)
    eye, normals, lights, model, front, back = random_scene(r, 24)
    model = ge.LightModel(model.ambient, local_viewer=bool(seed % 2), two_side=True)
    got_f, got_b = ge.light_vertices(eye, normals, lights, model, front, back)
    assert np.array_equal(got_f, scalar_lighting(eye, normals, lights, model, front, False))
    assert np.array_equal(got_b, scalar_lighting(eye, normals, lights, model, back, True))


def test_lighting_defaults_and_simple_cases():
    light0 = ge.Light.default(0)
    assert light0.diffuse == (1, 1, 1, 1) and light0.specular == (1, 1, 1, 1) and not light0.enabled
    assert ge.Light.default(3).diffuse == (0, 0, 0, 1) and ge.Light.default(3).position == (0, 0, 1, 0)
    mat, model = ge.Material(), ge.LightModel()
    assert mat.diffuse == (F32(0.8),) * 3 + (1,) and model.ambient == (F32(0.2),) * 3 + (1,)
    on = ge.Light(**{**light0.__dict__, "enabled": True})
    eye = f32([[0, 0, -5, 1], [1, 2, -3, 1]])
    nrm = f32([[0, 0, 1], [0, 0, -1]])
    front, back = ge.light_vertices(eye, nrm, [on], model, mat, mat)
    assert back is None
    # facing the light: 0.2*0.2 (model ambient) + 0.8 (diffuse); facing away: ambient only
    assert front[0, 0] == F32(0.2) * F32(0.2) + F32(1) * F32(0.8) and front[0, 3] == 1
    assert front[1, 0] == F32(0.2) * F32(0.2)
    # a disabled light contributes nothing; two-sided lighting uses the negated normal
    front2, back2 = ge.light_vertices(eye, nrm, [on, ge.Light.default(1)], ge.LightModel(two_side=True), mat, mat)
    assert np.array_equal(front2, front) and np.array_equal(back2[::-1], front2)
    # clamping: a white emission saturates; alpha is the material's diffuse alpha
    hot = ge.Material(emission=(2, 2, 2, 1), diffuse=(0.8, 0.8, 0.8, 0.25))
    assert np.array_equal(ge.light_vertices(eye, nrm, [on], model, hot, hot)[0], f32([[1, 1, 1, 0.25]] * 2))


def test_attenuation_applies_only_to_local_lights_and_spot_cone():
    eye, nrm = f32([[0, 0, 0, 1]]), f32([[0, 0, 1]])
    mat = ge.Material(ambient=(0, 0, 0, 1), diffuse=(1, 1, 1, 1))
    model = ge.LightModel(ambient=(0, 0, 0, 1))
    base = dict(enabled=True, diffuse=(1, 1, 1, 1), constant_attenuation=1, linear_attenuation=1,
                quadratic_attenuation=1)
    far = ge.light_vertices(eye, nrm, [ge.Light(position=(0, 0, 2, 1), **base)], model, mat, mat)[0]
    assert np.isclose(far[0, 0], 1 / (1 + 2 + 4), rtol=4 * U)
    inf = ge.light_vertices(eye, nrm, [ge.Light(position=(0, 0, 2, 0), **base)], model, mat, mat)[0]
    assert inf[0, 0] == 1
    # a spotlight pointing away leaves the vertex dark; pointing at it, exponent 0, full light
    away = ge.Light(position=(0, 0, 2, 1), spot_direction=(0, 0, 1), spot_cutoff=45, **base)
    at = ge.Light(position=(0, 0, 2, 1), spot_direction=(0, 0, -1), spot_cutoff=45, **base)
    assert ge.light_vertices(eye, nrm, [away], model, mat, mat)[0][0, 0] == 0
    assert np.isclose(ge.light_vertices(eye, nrm, [at], model, mat, mat)[0][0, 0], 1 / 7, rtol=4 * U)


def test_vertices_at_infinity_are_lit_as_directions():
    """GL 1.x 2.13.1: from a point at infinity (w = 0) to a finite light is minus the point's direction,
    and its distance is infinite, so only an unattenuated light (k1 = k2 = 0) reaches it, at 1/k0."""
    eye, nrm = f32([[0, 0, -3, 0]]), f32([[0, 0, 1]])
    mat = ge.Material(ambient=(0, 0, 0, 1), diffuse=(1, 1, 1, 1))
    model = ge.LightModel(ambient=(0, 0, 0, 1))
    base = dict(enabled=True, diffuse=(1, 1, 1, 1), position=(5, 5, 5, 1))
    lit = ge.light_vertices(eye, nrm, [ge.Light(constant_attenuation=2, **base)], model, mat, mat)[0]
    assert lit[0].tolist() == [0.5, 0.5, 0.5, 1]
    dark = ge.light_vertices(eye, nrm, [ge.Light(linear_attenuation=0.1, **base)], model, mat, mat)[0]
    assert dark[0].tolist() == [0, 0, 0, 1]


def test_light_state_helpers_and_checks():
    mv = random_modelview(rng_for(3))
    pos = ge.eye_light_position((1, 2, 3, 1), mv)
    assert pos == tuple(float(c) for c in ge.transform(mv, f32([[1, 2, 3, 1]]))[0])
    d = ge.eye_spot_direction((0, 0, -1), mv)
    assert np.array_equal(f32(d), f32([mv[0, 2] * F32(-1), mv[1, 2] * F32(-1), mv[2, 2] * F32(-1)]))
    for bad in (dict(spot_cutoff=95), dict(spot_exponent=200), dict(linear_attenuation=-1)):
        with pytest.raises(ValueError):
            ge.Light(**bad)
    with pytest.raises(ValueError):
        ge.Material(shininess=129)


@given(st.lists(st.floats(-1e30, 1e30), min_size=4, max_size=4))
@settings(max_examples=50)
def test_a_replaced_light_or_material_holds_what_a_new_one_does(values):
    """Light and Material round every vector to float32 again on replace (their __post_init__); the
    vectors it made are passed on as they are (lighting._vec), which must give the values a new state
    made from scratch holds, and a made vector asked for at another length is still refused."""
    from dataclasses import replace

    from archsim.units.geometry_engine.lighting import _MADE, _vec

    _MADE.clear()  # (a full memo is cleared when a vector is made: so it could be between m and its replace)
    m = ge.Material(diffuse=values)
    again = replace(m, shininess=2.0)
    assert again.diffuse is m.diffuse and again == ge.Material(diffuse=values, shininess=2.0)
    assert again.diffuse == tuple(float(F32(v)) for v in values)
    light = replace(ge.Light(position=values), diffuse=list(values))
    assert light == ge.Light(position=values, diffuse=values)
    with pytest.raises(ValueError, match="expected 3 numbers"):
        _vec(m.diffuse, 3, "light spot_direction")


# ----------------------------------------------------------------------------------- clipping


def sh_clip_reference(poly, planes):
    """Sutherland-Hodgman in float64 on rows [position..., attributes...]; planes: functions of a row."""
    for plane in planes:
        out = []
        for i in range(len(poly)):
            a, b = poly[i], poly[(i + 1) % len(poly)]
            da, db = plane(a), plane(b)
            if da >= 0:
                out.append(a)
            if (da >= 0) != (db >= 0):
                t = da / (da - db)
                out.append(a + t * (b - a))
        poly = out
        if not poly:
            break
    return poly


CLIP_PLANES = [lambda v: v[3] + v[0], lambda v: v[3] - v[0], lambda v: v[3] + v[1], lambda v: v[3] - v[1],
               lambda v: v[3] + v[2], lambda v: v[3] - v[2]]


def polygon_area(points):
    """Signed (counter-clockwise positive) area of a 2D polygon."""
    if len(points) < 3:
        return 0.0
    p = np.array(points, np.float64)
    x, y = p[:, 0], p[:, 1]
    return 0.5 * float(np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y))


def triangle_batch(seed, mode, m):
    """m separate triangles (3 vertices each) of one of several kinds of coordinates."""
    r = rng_for(seed)
    v = r.normal(size=(m, 3, 4))
    if mode == "near":  # around the volume, some inside, many crossing
        v *= 1.5
        v[..., 3] = np.abs(v[..., 3]) + 0.2
    elif mode == "wpos":  # w > 0 everywhere and inside the z slab: the NDC area test applies
        v *= 3
        v[..., 3] = np.abs(v[..., 3]) + 0.05
        v[..., 2] = v[..., 3] * r.uniform(-0.99, 0.99, size=(m, 3))
    elif mode == "behind":  # crossing w = 0, some vertices behind the eye
        v *= 2
    elif mode == "huge":  # each vertex scaled by 1e-2 .. 1e30
        v *= 10.0 ** r.integers(-2, 31, size=(m, 3, 1))
    elif mode == "far":  # far outside, on every side
        v[..., :3] += r.choice([-1, 1], size=(m, 1, 3)) * r.uniform(0, 50, size=(m, 1, 3))
        v[..., 3] = np.abs(v[..., 3]) + 0.1
    return f32(v)


MODES = ["near", "wpos", "behind", "huge", "far"]
# float32 values, so the arrays strategy never sees a double it would have to round
special = st.sampled_from([float(np.float32(s)) for s in (0.0, 1.0, -1.0, 0.5, -0.5, 2.0, -2.0, 1e30, -1e30, 1e-30, 3.0)])
hypo_triangles = arrays(F32, (4, 3, 4), elements=st.one_of(special, st.floats(-4, 4, width=32)))


def check_clipping(V, extra_attrs=2, clipper="archsim"):
    """Every clipping property on separate triangles V (m, 3, 4); returns the clipper's outputs. They
    hold for both clippers (geometry.clipping): llvmpipe's leaves the plane's coordinate as
    interpolated, within the same few u of the plane."""
    m = len(V)
    clip = V.reshape(-1, 4)
    r = rng_for(m)
    extra = f32(r.uniform(-1, 1, size=(3 * m, extra_attrs)))
    bary = np.tile(np.eye(3, dtype=F32), (m, 1))  # vertex i of each triangle carries e_i
    attrs = np.concatenate([bary, extra], axis=1)
    tris = np.arange(3 * m, dtype=np.int64).reshape(m, 3)
    clip2, attrs2, tris2, src, counts = ge.clip_triangles(clip, attrs, tris, clipper)

    # the input vertices come first, unchanged; the counts add up; output in input order
    n = len(clip)
    assert np.array_equal(clip2[:n], clip) and np.array_equal(attrs2[:n], attrs)
    assert counts["trivially_accepted"] + counts["trivially_rejected"] + counts["clipped"] == m
    assert counts["triangles_out"] == len(tris2) == len(src)
    assert counts["vertices_new"] == len(clip2) - n == len(attrs2) - n
    assert np.all(np.diff(src) >= 0) and (len(src) == 0 or (src.min() >= 0 and src.max() < m))
    assert tris2.dtype == np.int64 and (len(tris2) == 0 or (tris2.min() >= 0 and tris2.max() < len(clip2)))

    # trivially accepted triangles (all vertices inside, classified here in float64; the float32
    # test w + x >= 0 is exact in sign) come out once and unchanged; trivially rejected ones vanish
    V64 = V.astype(np.float64)
    w = V64[..., 3]
    inside = np.all((np.abs(V64[..., :3]) <= w[..., None]) & (w[..., None] > 0), axis=(1, 2))
    outside = [V64[..., 3] + s * V64[..., a] < 0 for a in range(3) for s in (1, -1)]
    rejected = np.any([o.all(axis=1) for o in outside], axis=0)
    assert counts["trivially_accepted"] == inside.sum() and counts["trivially_rejected"] == rejected.sum()
    for i in np.flatnonzero(inside):
        assert np.array_equal(tris2[src == i], tris[i:i + 1])
    assert not np.isin(src, np.flatnonzero(rejected)).any()

    P = clip2[tris2].astype(np.float64)  # (m2, 3, 4)
    B = attrs2[tris2][..., :3].astype(np.float64)
    E = attrs2[tris2][..., 3:].astype(np.float64)
    Vs = V64[src]
    # the coordinates the interpolations worked on: the piece's and its source triangle's (a small
    # piece of a large triangle crossing w = 0 carries errors of the large one's size)
    scale = np.maximum(np.abs(P).max(axis=(1, 2)), np.abs(Vs).max(axis=(1, 2)))[:, None, None]
    # inside the clip volume: a vertex made on one plane lies on it exactly; later planes move it by
    # interpolation errors of a few u of the polygon's coordinates (measured at most 2.5u)
    assert np.all(np.abs(P[..., :3]) - P[..., 3:4] <= 8 * U * scale)
    assert np.all(P[..., 3] > 0)
    # attributes are the linear interpolation: the barycentric attributes say where each vertex is in
    # its source triangle; position and other attributes agree with them (up to 6 interpolations,
    # each 3 operations, relative to the triangle's coordinates: measured at most 4.5u)
    assert np.all(B >= -8 * U) and np.all(np.abs(B.sum(axis=2) - 1) <= 8 * U)
    recon = np.einsum("tvi,tij->tvj", B, Vs)
    assert np.all(np.abs(recon - P) <= 16 * U * np.abs(Vs).max(axis=(1, 2))[:, None, None])
    recon_e = np.einsum("tvi,tij->tvj", B, extra[tris][src].astype(np.float64))
    assert np.all(np.abs(recon_e - E) <= 16 * U)
    # so every output triangle is a piece of its source inside the volume, and so its source
    # intersects the volume. The winding is kept: in barycentric coordinates the source is
    # (0,0), (1,0), (0,1), counter-clockwise, and every piece must be too (or flat)
    area_b = ((B[:, 1, 0] - B[:, 0, 0]) * (B[:, 2, 1] - B[:, 0, 1])
              - (B[:, 2, 0] - B[:, 0, 0]) * (B[:, 1, 1] - B[:, 0, 1]))
    assert np.all(area_b >= -16 * U)
    # the pieces cover exactly the part of the triangle inside the volume: the barycentric area of the
    # float64 Sutherland-Hodgman polygon (positions, then barycentrics, per row); each vertex moves
    # by a few u in barycentric space, so the areas agree within a few u of the perimeter (< 4)
    got = np.bincount(src, weights=area_b / 2, minlength=m)
    for i in range(m):
        rows = [np.concatenate([V64[i, k], np.eye(3)[k]]) for k in range(3)]
        poly = sh_clip_reference(rows, CLIP_PLANES)
        if poly and min(p[3] for p in poly) <= 64 * U * np.abs(V64[i]).max():
            continue  # reaches the eye (w = 0) inside the volume: no screen area, the clipper may drop it
        if any(max(abs(plane(v)) for v in V64[i]) <= 64 * U * np.abs(V64[i]).max() for plane in CLIP_PLANES):
            continue  # lies in a clip plane to float32's precision: which side it is on is not defined
        want = polygon_area([p[4:6] for p in poly])
        assert abs(got[i] - want) <= 64 * U, (i, got[i], want)
    return clip2, attrs2, tris2, src, counts


@given(seeds, st.sampled_from(MODES), st.sampled_from(ge.CLIPPERS))
@settings(max_examples=80)
def test_clipping_properties_on_random_batches(seed, mode, clipper):
    check_clipping(triangle_batch(seed, mode, 60), clipper=clipper)


@given(hypo_triangles)
@settings(max_examples=150)
def test_clipping_properties_on_hypothesis_triangles(V):
    check_clipping(V)


@given(seeds)
@settings(max_examples=40)
def test_clipped_area_in_ndc_is_the_triangle_intersected_with_the_square(seed):
    """For w > 0 everywhere (and z inside the slab), the pieces' NDC area equals the NDC triangle's
    intersection with [-1, 1]^2, clipped here in 2D in float64. Pieces' vertices are within a few u
    of their exact place in clip space; divided by w >= 0.05 and with NDC coordinates <= 1 after
    clipping, 1e-5 of absolute area (the square's is 4) holds with a wide margin."""
    V = triangle_batch(seed, "wpos", 60)
    clip2, _, tris2, src, _ = check_clipping(V, extra_attrs=0)
    ndc = clip2[:, :2].astype(np.float64) / clip2[:, 3:4]
    p = ndc[tris2]
    area = 0.5 * ((p[:, 1, 0] - p[:, 0, 0]) * (p[:, 2, 1] - p[:, 0, 1])
                  - (p[:, 2, 0] - p[:, 0, 0]) * (p[:, 1, 1] - p[:, 0, 1]))
    got = np.bincount(src, weights=area, minlength=len(V))
    square = [lambda q: q[0] + 1, lambda q: 1 - q[0], lambda q: q[1] + 1, lambda q: 1 - q[1]]
    for i in range(len(V)):
        tri = V[i].astype(np.float64)
        pts = [tri[k, :2] / tri[k, 3] for k in range(3)]
        want = polygon_area(sh_clip_reference(pts, square))
        assert abs(got[i] - want) <= 1e-5, (i, got[i], want)
        # winding: each piece has the sign of its source's NDC area (or is flat)
        whole = polygon_area(pts)
        assert np.all(area[src == i] * np.sign(whole) >= -1e-6)


def test_a_crossing_triangle_is_really_split():
    clip = f32([[0, 0, 0, 1], [2, 0, 0, 1], [0, 0.5, 0, 1]])  # vertex 1 beyond x = w
    attrs = f32([[0], [1], [0]])
    clip2, attrs2, tris2, src, counts = ge.clip_triangles(clip, attrs, np.array([[0, 1, 2]]))
    assert np.array_equal(counts.pop("split"), [0])
    assert counts == {"trivially_accepted": 0, "trivially_rejected": 0, "clipped": 1, "triangles_out": 2,
                      "vertices_new": 2, "invalid": 0}
    assert np.array_equal(src, [0, 0])
    # the quad (v0, (1, 0), (1, 0.25), v2) as a fan from v0, counter-clockwise like the input
    assert np.array_equal(clip2[3:], f32([[1, 0, 0, 1], [1, 0.25, 0, 1]]))
    assert np.array_equal(attrs2[3:, 0], f32([0.5, 0.5]))
    assert tris2.tolist() == [[0, 3, 4], [0, 4, 2]]


def test_llvmpipes_clipper_emits_its_fan_with_the_first_vertex_last():
    """The same triangle through llvmpipe's clipper (draw_pipe_clip.c emit_poly, last-vertex
    provoking): the same quad, as the fan (v_i, v_i+1, v_0)."""
    clip = f32([[0, 0, 0, 1], [2, 0, 0, 1], [0, 0.5, 0, 1]])
    clip2, _, tris2, _, _ = ge.clip_triangles(clip, f32([[0], [1], [0]]), np.array([[0, 1, 2]]), "llvmpipe")
    assert np.array_equal(clip2[3:], f32([[1, 0, 0, 1], [1, 0.25, 0, 1]]))
    assert tris2.tolist() == [[3, 4, 0], [4, 2, 0]]


def test_llvmpipes_clipper_cuts_at_a_corner_on_the_plane():
    """A corner exactly on x = w with the next one outside: llvmpipe's clipper makes a vertex there
    too (t = 0, a copy of the corner), so its fan has a piece with no area; archsim's makes none."""
    clip = f32([[1, 0, 0, 1], [2, 0.5, 0, 1], [0, 0.5, 0, 1]])
    _, _, tris_a, _, count_a = ge.clip_triangles(clip, np.zeros((3, 0), F32), np.array([[0, 1, 2]]))
    clip_l, _, tris_l, _, count_l = ge.clip_triangles(clip, np.zeros((3, 0), F32), np.array([[0, 1, 2]]),
                                                      "llvmpipe")
    assert count_l["vertices_new"] == count_a["vertices_new"] + 1 and len(tris_l) == len(tris_a) + 1
    assert np.array_equal(clip_l[3], clip[0])  # the copy of corner 0


def test_triangles_through_the_eye_give_nothing():
    """A triangle with a vertex at the clip-space origin lies in a plane through the eye: no screen
    area. It is not trivially accepted (w > 0 is part of inside) and its pieces are dropped."""
    clip = f32([[0, 0, 0, 0], [0.5, 0, 0, 1], [0, 0.5, 0, 1]])
    _, _, tris2, _, counts = ge.clip_triangles(clip, np.zeros((3, 0), F32), np.array([[0, 1, 2]]))
    assert len(tris2) == 0 and counts["clipped"] == 1 and counts["trivially_accepted"] == 0


def test_shared_edges_clip_to_identical_vertices():
    """Two triangles sharing an edge that crosses a plane make bit-identical vertices on it, whichever
    way each triangle runs along the edge (no cracks between them)."""
    r = rng_for(5)
    for _ in range(50):
        a, b = f32([*r.uniform(-0.9, 0.9, 3), 1]), f32([*r.uniform(1.1, 3, 1), *r.uniform(-0.9, 0.9, 2), 1])
        c, d = f32([*r.uniform(-0.9, 0.9, 2), 0.5, 1]), f32([*r.uniform(-0.9, 0.9, 2), -0.5, 1])
        clip = np.stack([a, b, c, d])
        attrs = f32(r.uniform(0, 1, (4, 3)))
        clip2, attrs2, tris2, src, _ = ge.clip_triangles(clip, attrs, np.array([[0, 1, 2], [1, 0, 3]]))
        new0 = {tuple(clip2[v]) + tuple(attrs2[v]) for v in tris2[src == 0].ravel() if v >= 4}
        new1 = {tuple(clip2[v]) + tuple(attrs2[v]) for v in tris2[src == 1].ravel() if v >= 4}
        shared = new0 & new1  # the vertex made on x = w on edge (a, b), and no other
        assert len(shared) == 1 and all(v[0] == v[3] for v in shared)


def test_invalid_triangles_are_dropped_and_counted():
    clip = f32([[0, 0, 0, 1], [0.5, 0, 0, 1], [0, 0.5, 0, 1], [np.nan, 0, 0, 1], [np.inf, 0, 0, 1]])
    tris = np.array([[0, 1, 2], [0, 1, 3], [0, 4, 2]])
    _, _, tris2, src, counts = ge.clip_triangles(clip, np.zeros((5, 0), F32), tris)
    assert tris2.tolist() == [[0, 1, 2]] and src.tolist() == [0]
    assert counts["trivially_rejected"] == 2 and counts["invalid"] == 2 and counts["trivially_accepted"] == 1


def test_empty_and_bad_inputs():
    clip2, attrs2, tris2, src, counts = ge.clip_triangles(np.zeros((0, 4), F32), np.zeros((0, 8), F32),
                                                          np.zeros((0, 3), np.int64))
    assert len(tris2) == 0 and counts["triangles_out"] == 0 and attrs2.shape == (0, 8)
    with pytest.raises(ValueError):
        ge.clip_triangles(np.zeros((3, 4), F32), np.zeros((3, 1), F32), np.array([[0, 1, 3]]))
    inside = f32([[0, 0, 0, 1], [0.5, 0, 0, 1], [0, 0.5, 0, 1]])  # trivially accepted, but for the index
    for bad in ([[0, 1, 2], [0, 1, -1]], [[0, 1, 2], [3, 1, 2]]):
        with pytest.raises(ValueError, match="indexes a vertex that does not exist"):
            ge.clip_triangles(inside, np.zeros((3, 1), F32), np.array(bad))


@pytest.mark.parametrize("clipper", ge.CLIPPERS)
def test_jitted_and_plain_clipping_agree(clipper):
    V = np.concatenate([triangle_batch(s, mode, 40) for s, mode in enumerate(MODES)])
    clip = V.reshape(-1, 4)
    attrs = f32(rng_for(9).uniform(0, 1, (len(clip), 8)))
    tris = rng_for(10).integers(0, len(clip), (len(V) * 2, 3))  # shared vertices too
    jitted = ge.clip_triangles(clip, attrs, tris, clipper)
    with jit.disabled():
        plain = ge.clip_triangles(clip, attrs, tris, clipper)
    assert np.array_equal(jitted[4].pop("split"), plain[4].pop("split"))
    assert jitted[4] == plain[4] and jitted[4]["clipped"] > 100
    for a, b in zip(jitted[:4], plain[:4]):
        assert a.dtype == b.dtype and np.array_equal(a.view(np.uint8), b.view(np.uint8))


# ------------------------------------------------------------------ window transform and snapping


def scalar_window(clip, viewport, depth_range):
    vx, vy, vw, vh = viewport
    n, f = F32(depth_range[0]), F32(depth_range[1])
    two = F32(2)
    hx, hy = F32(vw) / two, F32(vh) / two
    cx, cy = F32(vx) + hx, F32(vy) + hy
    hz, cz = (f - n) / two, (n + f) / two
    out = []
    for x, y, z, w in clip:
        out.append(((F32(x) / F32(w)) * hx + cx, (F32(y) / F32(w)) * hy + cy, (F32(z) / F32(w)) * hz + cz))
    return np.array(out, F32).T


viewports = st.tuples(st.integers(-64, 512), st.integers(-64, 512), st.integers(1, 1280), st.integers(1, 1024))
depth_ranges = st.tuples(st.floats(0, 1, width=32), st.floats(0, 1, width=32))


@given(seeds, viewports, depth_ranges, st.integers(0, 4), st.sampled_from([16, 24]))
@settings(max_examples=60)
def test_window_transform_and_snapping(seed, viewport, depth_range, sub, db):
    r = rng_for(seed)
    w = r.uniform(0.01, 100, 32)
    clip = f32(np.stack([r.uniform(-1, 1, 32) * w, r.uniform(-1, 1, 32) * w, r.uniform(-1, 1, 32) * w, w], 1))
    xw, yw, zw = ge.window_coordinates(clip, viewport, depth_range)
    assert np.array_equal(np.stack([xw, yw, zw]), scalar_window(clip, viewport, depth_range))
    # float64 reference: divide (u), then product and sum (2u) relative to |xd*hx| + |cx|
    c = clip.astype(np.float64)
    vx, vy, vw, vh = viewport
    n, f = float(F32(depth_range[0])), float(F32(depth_range[1]))
    for got, ref, bound in ((xw, c[:, 0] / c[:, 3] * vw / 2 + vx + vw / 2, abs(vx) + vw),
                            (yw, c[:, 1] / c[:, 3] * vh / 2 + vy + vh / 2, abs(vy) + vh),
                            (zw, c[:, 2] / c[:, 3] * (f - n) / 2 + (n + f) / 2, 1.0)):
        assert np.all(np.abs(got - ref) <= 8 * U * bound)
    X, Y, Z = ge.to_window(clip, viewport, depth_range, sub, db)
    zmax = 2**db - 1
    for k in range(len(clip)):
        assert X[k] == round_fraction(Fraction(float(xw[k])) * 2**sub, Rounding.NEAREST_EVEN)
        assert Y[k] == round_fraction(Fraction(float(yw[k])) * 2**sub, Rounding.NEAREST_EVEN)
        want_z = round_fraction(Fraction(float(zw[k])) * zmax, Rounding.NEAREST_EVEN)
        assert Z[k] == min(max(want_z, 0), zmax)
    assert X.dtype == Y.dtype == Z.dtype == np.int64


def test_snapping_ties_go_to_even():
    # viewport (0, 0, 8, 8): xw = xd * 4 + 4 exactly for these xd, and xw * 8 = k + 1/2 exactly
    xw = np.array([0.0625, 0.1875, 1.0625, 1.1875, 2.9375, 7.9375, 4.5625])
    clip = f32(np.stack([(xw - 4) / 4, (xw - 4) / 4, np.zeros_like(xw), np.ones_like(xw)], 1))
    assert np.array_equal(ge.window_coordinates(clip, (0, 0, 8, 8), (0, 1))[0], f32(xw))
    X, Y, _ = ge.to_window(clip, (0, 0, 8, 8), (0, 1), 3, 24)
    assert X.tolist() == Y.tolist() == [0, 2, 8, 10, 24, 64, 36]  # 0.5, 1.5, 8.5, 9.5, 23.5, 63.5, 36.5
    # negative window coordinates too (a viewport left of the window)
    X, _, _ = ge.to_window(clip, (-8, 0, 8, 8), (0, 1), 3, 24)
    assert X.tolist() == [-64, -62, -56, -54, -40, 0, -28]  # -63.5, -62.5, -55.5, -54.5, -40.5, -0.5, -27.5


def test_depth_snapping_is_exact_and_clamps():
    zmax = 2**24 - 1
    # z values on either side of the midpoints (2k + 1) / (2 zmax): no float32 is exactly a tie
    zs = []
    for k in (0, 1, 12345, zmax // 2, zmax - 1):
        mid = float(Fraction(2 * k + 1, 2 * zmax))
        zs += [np.nextafter(F32(mid), F32(0)), np.nextafter(F32(mid), F32(1))]
    zw = f32(zs)
    clip = f32(np.stack([np.zeros_like(zw), np.zeros_like(zw), zw * 2 - 1, np.ones_like(zw)], 1))
    _, _, Z = ge.to_window(clip, (0, 0, 4, 4), (0, 1), 3, 24)
    _, _, zwin = ge.window_coordinates(clip, (0, 0, 4, 4), (0, 1))
    assert Z.tolist() == [round_fraction(Fraction(float(z)) * zmax, Rounding.NEAREST_EVEN) for z in zwin]
    # beyond the near and far planes by rounding: clamped
    edge = f32([[0, 0, 1.0000001, 1], [0, 0, -1.0000001, 1], [0, 0, 2, 2], [0, 0, -3, 3]])
    assert ge.to_window(edge, (0, 0, 4, 4), (0, 1), 3, 24)[2].tolist() == [zmax, 0, zmax, 0]
    assert ge.to_window(edge, (0, 0, 4, 4), (1, 0), 3, 16)[2].tolist() == [0, 2**16 - 1, 0, 2**16 - 1]
    with pytest.raises(ValueError):
        ge.to_window(f32([[0, 0, 0, 0]]), (0, 0, 4, 4), (0, 1), 3, 24)


def test_colour_to_unorm8():
    levels = f32(np.arange(256) / 255)
    assert ge.colour_to_unorm8(levels.reshape(64, 4)).ravel().tolist() == list(range(256))
    below, above = [], []
    for k in range(255):
        mid = Fraction(2 * k + 1, 510)  # a float32 only at k = 127 (1/2, a tie: to even, 128)
        lo = F32(float(mid))
        lo = lo if Fraction(float(lo)) < mid else np.nextafter(lo, F32(0))
        below.append(lo)
        above.append(np.nextafter(lo, F32(1)))
    got_lo = ge.colour_to_unorm8(f32(below + [0]).reshape(64, 4)).ravel()[:255]
    got_hi = ge.colour_to_unorm8(f32(above + [0]).reshape(64, 4)).ravel()[:255]
    assert got_lo.tolist() == list(range(255)) and got_hi.tolist() == list(range(1, 256))
    clamped = ge.colour_to_unorm8(f32([[-1, 2, np.nan, np.inf], [-np.inf, 1, 0, 0.5]]))
    assert clamped.tolist() == [[0, 255, 0, 255], [0, 255, 0, 128]] and clamped.dtype == np.int64


@given(c=st.floats(-0.5, 1.5, width=32), frac=st.integers(0, 16))
def test_colour_to_fixed_is_the_colour_rounded_once_to_its_format(c, frac):
    """geometry.colour_frac_bits: c clamped to [0, 1], times 255 * 2**frac, rounded to the nearest
    integer, ties to even (exact rationals here); within the Poly Engine's parameter bound."""
    got = int(ge.colour_to_fixed(f32([[c, 0, 0, 0]]), frac)[0, 0])
    exact = min(max(Fraction(float(F32(c))), Fraction(0)), Fraction(1)) * 255 * 2**frac
    lo = exact.numerator // exact.denominator
    up = exact - lo > Fraction(1, 2) or (exact - lo == Fraction(1, 2) and lo % 2 == 1)
    assert got == lo + up < 2**24


def nearest_float32(exact: Fraction) -> np.float32:
    """The float32 nearest to an exact rational, ties to the even mantissa."""
    f = F32(float(exact))
    candidates = [np.nextafter(f, F32(-np.inf)), f, np.nextafter(f, F32(np.inf))]
    return min(candidates, key=lambda c: (abs(Fraction(float(c)) - exact), int(np.array(c).view(np.int32)) & 1))


finite32 = st.floats(float(F32(-1e15)), float(F32(1e15)), width=32, allow_subnormal=False)


@settings(max_examples=300)
@given(a=finite32, b=finite32, c=finite32)
def test_fma32_is_the_exact_product_and_sum_rounded_once(a, b, c):
    exact = Fraction(float(a)) * Fraction(float(b)) + Fraction(float(c))
    got = ge.fma32(f32([a]), f32([b]), f32([c]))[0]
    assert got == nearest_float32(exact), (a, b, c)


def test_fma32_differs_from_a_product_then_a_sum_where_the_product_rounds():
    # (1 + 2**-12)**2 = 1 + 2**-11 + 2**-24: alone, the product rounds to 1 + 2**-11 in float32 (a tie
    # at a step of 2**-23, to even), so adding -(1 + 2**-11) gives 0 unfused and 2**-24 fused
    a, c = f32([1 + 2**-12]), f32([-(1 + 2**-11)])
    assert (a * a + c)[0] == 0 and ge.fma32(a, a, c)[0] == F32(2**-24)


@given(st.lists(st.tuples(*[st.integers(-64, 64).map(lambda v: v / 64)] * 3), min_size=1, max_size=8),
       st.integers(0, 8), st.integers(1, 64), st.integers(1, 64))
def test_the_llvmpipe_window_transform_is_the_multiply_add_one_where_both_are_exact(points, sb, vw, vh):
    """Clip coordinates on a coarse dyadic grid with w = 1: every operation of both transforms is
    exact, so llvmpipe's (1 / w, fused multiply-add, y down then turned up) and the multiply-add
    one (x / w, product then sum, y up) snap every vertex alike, for an even window height (a tie
    rounds to even in y', and H - y' is even only when H is)."""
    clip = f32([[x, y, z, 1.0] for x, y, z in points])
    viewport, height = (3, 5, vw, vh), vh + 10 - vh % 2
    plain = ge.to_window(clip, viewport, (0.0, 1.0), sb, 24)
    llvm = ge.to_window(clip, viewport, (0.0, 1.0), sb, 24, "llvmpipe", height)
    assert all(np.array_equal(p, q) for p, q in zip(plain, llvm))


def test_colour_to_fixed_refuses_more_than_16_fraction_bits():
    with pytest.raises(ValueError, match="frac_bits"):
        ge.colour_to_fixed(f32([[0.5, 0, 0, 0]]), 17)


# ----------------------------------------------------------------------------------- work record


def test_geometry_work_record():
    work = ge.GeometryWork()
    schema = ge.GeometryWork.schema("geometry_engine")
    for name in ("vertices", "lit_vertices", "light_evaluations", "triangles_in", "trivially_accepted",
                 "trivially_rejected", "clipped", "triangles_out", "clip_vertices_new"):
        assert f"geometry_engine.{name}" in schema
    _, _, _, _, counts = ge.clip_triangles(f32([[0, 0, 0, 1], [2, 0, 0, 1], [0, 0.5, 0, 1]]), np.zeros((3, 0), F32),
                                           np.array([[0, 1, 2], [0, 1, 2]]))
    work.count_clip(counts)
    assert (work.triangles_in, work.clipped, work.triangles_out, work.clip_vertices_new) == (2, 2, 4, 4)


@given(arrays(F32, (4, 4), elements=st.floats(-1e6, 1e6, width=32)),
       arrays(F32, (7, 4), elements=st.one_of(special, st.floats(-1e6, 1e6, width=32))))
def test_transforms_follow_the_documented_order_bit_for_bit(m, v):
    """transform and transform_normals are dot products left to right in float32, exactly as numpy's
    float32 operations on whole columns give them (and so on every machine)."""
    with np.errstate(all="ignore"):
        want = np.stack([((m[i, 0] * v[:, 0] + m[i, 1] * v[:, 1]) + m[i, 2] * v[:, 2]) + m[i, 3] * v[:, 3]
                         for i in range(4)], axis=1)
        want_n = np.stack([(m[i, 0] * v[:, 0] + m[i, 1] * v[:, 1]) + m[i, 2] * v[:, 2] for i in range(3)], axis=1)
        got, got_n = ge.transform(m, v), ge.transform_normals(m[:3, :3], v[:, :3])
    assert got.dtype == F32 and np.array_equal(got, want, equal_nan=True)
    assert got_n.dtype == F32 and np.array_equal(got_n, want_n, equal_nan=True)


@given(arrays(F32, (9, 4), elements=st.floats(-1e6, 1e6, width=32)), st.integers(-50, 50), st.integers(1, 600),
       st.floats(0, 1), st.floats(0, 1))
def test_window_coordinates_follow_the_documented_order_bit_for_bit(c, x0, size, near, far):
    c[:, 3] = np.where(c[:, 3] == 0, F32(1), c[:, 3])
    hx, cx = F32(size) / F32(2), F32(x0) + F32(size) / F32(2)
    hz, cz = (F32(far) - F32(near)) / F32(2), (F32(near) + F32(far)) / F32(2)
    with np.errstate(all="ignore"):
        want = [(c[:, 0] / c[:, 3]) * hx + cx, (c[:, 1] / c[:, 3]) * hx + cx, (c[:, 2] / c[:, 3]) * hz + cz]
        got = ge.window_coordinates(c, (x0, x0, size, size), (near, far))
    for g, w in zip(got, want):
        assert g.dtype == F32 and np.array_equal(g, w, equal_nan=True)
    c[4, 3] = F32(0)
    with pytest.raises(ValueError, match="w != 0"):
        ge.window_coordinates(c, (x0, x0, size, size), (near, far))


# ------------------------------------------------------------------------------- the unit's entry


def _state(lighting=None, flat=False, viewport=(0, 0, 64, 64)):
    return ge.GeometryState(ge.identity(), ge.identity(), lighting, flat, viewport, (0.0, 1.0), 3, 24)


@given(st.lists(st.integers(0, 5), min_size=0, max_size=40), st.integers(0, 3), st.booleans())
def test_process_counts_every_vertex_sent_and_every_light_evaluated(indices, n_lights, flat):
    """Every index of draw_elements is a vertex through the Geometry Engine (the model lights each
    distinct vertex once, which gives the same values): the work counts vertices sent, those of a call
    that completes no triangle too (the engine transforms each as it arrives, before the reorganizer
    knows; the timing model charges each the same, and a batch of calls counts what they count)."""
    r = rng_for(len(indices) * 7 + n_lights)
    pos = np.concatenate([r.uniform(-0.9, 0.9, (6, 2)), np.zeros((6, 1)), np.ones((6, 1))], axis=1)
    lights = tuple(ge.Light(enabled=True, diffuse=(1.0, 1.0, 1.0, 1.0)) for _ in range(n_lights))
    lighting = ge.Lighting(lights, ge.LightModel(), ge.Material(), ge.Material(), False) if n_lights else None
    batch = ge.VertexBatch("triangles", pos, r.uniform(0, 1, (6, 4)), np.tile([0.0, 0.0, 1.0], (6, 1)),
                           np.array(indices, np.int64))
    out, work = ge.process(batch, _state(lighting, flat))
    m = len(indices) // 3
    assert (out.sent, out.assembled, out.ignored, out.lights) == (len(indices), m, len(indices) - 3 * m, n_lights)
    sent = len(indices)
    assert work.vertices == sent
    assert (work.lit_vertices, work.light_evaluations) == ((sent, sent * n_lights) if n_lights else (0, 0))
    assert work.triangles_in == m == work.trivially_accepted == work.triangles_out  # all inside the volume
    assert out.last.tolist() == [3 * k + 2 for k in range(m)]


@pytest.mark.parametrize("flat", [False, True])
def test_process_hands_on_the_snapped_window_vertices_and_their_8_bit_colours(flat):
    r = rng_for(11)
    pos = np.concatenate([r.uniform(-0.9, 0.9, (9, 3)), np.ones((9, 1))], axis=1)
    col = r.uniform(0, 1, (9, 4))
    out, _ = ge.process(ge.VertexBatch("triangle_strip", pos, col, np.tile([0.0, 0.0, 1.0], (9, 1))),
                        _state(flat=flat))
    p32 = f32(pos)
    X, Y, Z = ge.to_window(ge.transform(ge.identity(), ge.transform(ge.identity(), p32)), (0, 0, 64, 64),
                           (0.0, 1.0), 3, 24)
    assert np.array_equal(out.X, X) and np.array_equal(out.Y, Y) and np.array_equal(out.Z, Z)
    c8 = ge.colour_to_unorm8(np.clip(f32(col), F32(0), F32(1)))
    # strip triangle k's provoking vertex is k + 2 (OpenGL 1.1 table 2.2)
    assert np.array_equal(out.front, c8[np.arange(7) + 2] if flat else c8)
    assert out.back is None and out.triangles.shape == (7, 3) and out.source.tolist() == list(range(7))


@pytest.mark.parametrize("lit", [False, True])
def test_process_with_a_memo_repeats_its_results_exactly(lit):
    """A draw call repeated under another projection takes its eye coordinates and colours from the
    memo (one entry, kept by the vertices, modelview and lights): the results are those without one."""
    r = rng_for(5)
    pos = np.concatenate([r.uniform(-0.9, 0.9, (9, 3)), np.ones((9, 1))], axis=1)
    nrm = r.uniform(-1, 1, (9, 3))
    batch = ge.VertexBatch("triangle_strip", pos, r.uniform(0, 1, (9, 4)), nrm)
    lighting = (ge.Lighting((ge.Light(enabled=True, diffuse=(1.0, 0.5, 0.25, 1.0)),), ge.LightModel(), ge.Material(),
                            ge.Material(), True) if lit else None)
    memo = ge.EyeMemo()
    for k, projection in enumerate((ge.identity(), ge.scale_matrix(0.5, 0.75, 1.0))):
        state = ge.GeometryState(ge.identity(), projection, lighting, False, (0, 0, 64, 64), (0.0, 1.0), 3, 24)
        (got, got_work), (want, want_work) = ge.process(batch, state, memo), ge.process(batch, state)
        assert len(memo._kept) == 1 and got_work == want_work
        for name in ("X", "Y", "Z", "front", "triangles", "source", "clipped_at_vertex"):
            assert np.array_equal(getattr(got, name), getattr(want, name)), (k, name)


_WINDOW_FIELDS = ("sent", "primitives", "ignored", "assembled", "lights", "clipped_at_vertex", "last", "triangles",
                  "source", "X", "Y", "Z", "front", "back")


@settings(max_examples=60)
@given(calls=st.lists(st.tuples(st.sampled_from(["triangles", "triangle_strip", "triangle_fan", "quads", "polygon"]),
                                st.integers(0, 14), st.sampled_from([None, np.int64, np.int32, np.uint16])),
                      min_size=1, max_size=4),
       seed=st.integers(0, 1000), lit=st.booleans())
def test_process_with_an_assembly_memo_gives_what_assembling_anew_gives(calls, seed, lit):
    """Batches of draw calls (one, or merged: each with its primitive, vertex count and indices, or
    none) through the Geometry Engine with the assembly memo, twice (the second from the memo), and
    without: every output equal, the work too. The memo is kept by the indices' bytes with their type
    and shape: int32 indices whose bytes are an int64 array's are another entry."""
    r = rng_for(seed)
    batches, modelviews = [], []
    for k, (primitive, n, index_type) in enumerate(calls):
        rows = max(n, 1)
        pos = np.c_[r.uniform(-1.2, 1.2, (rows, 3)), np.ones(rows)]  # some corners outside: clipped
        indices = None if index_type is None else r.integers(0, rows, n).astype(index_type)
        if indices is not None:
            indices.setflags(write=False)  # (a trace's arrays are read-only)
        batches.append(ge.VertexBatch(primitive, pos, r.uniform(0, 1, (rows, 4)), r.uniform(-1, 1, (rows, 3)),
                                      indices))
        modelviews.append(ge.identity() if k % 2 == 0 else ge.scale_matrix(0.5, 0.5, 1.0))
    lighting = (ge.Lighting((ge.Light(enabled=True, diffuse=(1.0, 0.5, 0.25, 1.0)),), ge.LightModel(), ge.Material(),
                            ge.Material(), True) if lit else None)
    batch = batches[0] if len(batches) == 1 else ge.merge(batches, modelviews)
    state = ge.GeometryState(modelviews[0], ge.identity(), lighting, False, (0, 0, 64, 64), (0.0, 1.0), 3, 24)
    memo = ge.Memo()
    want, want_work = ge.process(batch, state)
    for k in range(2):
        got, got_work = ge.process(batch, state, assembly=memo)
        assert len(memo._kept) == 1 and got_work == want_work
        for name in _WINDOW_FIELDS:
            a, b = getattr(got, name), getattr(want, name)
            assert (a is None) == (b is None) and (a is None or np.array_equal(a, b)), (k, name)


def test_the_assembly_memo_keeps_batches_apart_by_their_indices_type_and_their_calls():
    """Six int32 indices whose bytes are three int64 ones are two triangles, not one; two strips of 3
    and 3 vertices, merged, are two triangles where strips of 2 and 4 are two others (the same
    merged indices, 0 to 5)."""
    pos = np.array([[0.0, 0.0, 0.0, 1.0], [0.5, 0.0, 0.0, 1.0], [0.0, 0.5, 0.0, 1.0]])
    batches = [ge.VertexBatch("triangles", pos, np.ones((3, 4)), np.tile([0.0, 0.0, 1.0], (3, 1)),
                              np.array(ix, dtype)) for ix, dtype in (([0, 1, 2], np.int64), ([0, 0, 1, 0, 2, 0], np.int32))]
    assert batches[0].indices.tobytes() == batches[1].indices.tobytes()
    strip = lambda n: ge.VertexBatch("triangle_strip", np.c_[np.arange(n) % 2 * 0.5, np.arange(n) * 0.1,  # noqa: E731
                                                            np.zeros(n), np.ones(n)], np.ones((n, 4)), np.ones((n, 3)))
    for split in ((3, 3), (2, 4)):
        batches.append(ge.merge([strip(n) for n in split], [ge.identity()] * 2))
    assert np.array_equal(batches[2].indices, batches[3].indices)
    memo = ge.Memo()
    for batch in batches:
        got, _ = ge.process(batch, _state(), assembly=memo)
        want, _ = ge.process(batch, _state())
        assert got.assembled == want.assembled
        for name in _WINDOW_FIELDS[5:10]:
            assert np.array_equal(getattr(got, name), getattr(want, name)), name
    assert len(memo._kept) == 4


# ------------------------------------------------------------------------------------ colour material, raster position

unit_f = st.floats(0.0, 1.0, width=32)


@settings(max_examples=40)
@given(face=st.sampled_from(["front", "back", "front_and_back"]),
       mode=st.sampled_from(["emission", "ambient", "diffuse", "specular", "ambient_and_diffuse"]),
       colours=st.lists(st.tuples(unit_f, unit_f, unit_f, unit_f), min_size=1, max_size=5), two_side=st.booleans(),
       seed=st.integers(0, 100))
def test_colour_material_lights_each_vertex_as_its_own_material(face, mode, colours, two_side, seed):
    """Lighting n vertices with colour material equals lighting each alone with the material's parameters
    set to its colour, bit for bit (the same products, per vertex)."""
    rng = np.random.default_rng(seed)
    n = len(colours)
    eye = np.c_[rng.uniform(-1, 1, (n, 3)), np.ones(n)].astype(np.float32)
    normals = rng.normal(size=(n, 3)).astype(np.float32)
    from dataclasses import replace

    lights = (replace(ge.Light.default(0), enabled=True),
              ge.Light(enabled=True, diffuse=(0.5, 0.5, 0.5, 1.0), position=(1.0, 2.0, 1.0, 1.0), linear_attenuation=0.5))
    model = ge.LightModel(two_side=two_side)
    front, back = ge.Material(specular=(0.5, 0.5, 0.5, 1.0), shininess=10.0), ge.Material(diffuse=(0.1, 0.9, 0.3, 0.5))
    c = np.array(colours, np.float32)
    got = ge.light_vertices(eye, normals, lights, model, front, back, (face, mode, c))
    params = ("ambient", "diffuse") if mode == "ambient_and_diffuse" else (mode,)
    for k in range(n):
        m = {"front": front, "back": back}
        for side in ("front", "back"):
            if face in (side, "front_and_back"):
                m[side] = replace(m[side], **{p: tuple(map(float, c[k])) for p in params})
        one = ge.light_vertices(eye[k:k + 1], normals[k:k + 1], lights, model, m["front"], m["back"])
        assert np.array_equal(got[0][k], one[0][0])
        assert (got[1] is None) == (one[1] is None) and (got[1] is None or np.array_equal(got[1][k], one[1][0]))


@settings(max_examples=40)
@given(seed=st.integers(0, 10_000), cuts=st.lists(st.integers(1, 23), max_size=4, unique=True),
       colour_material=st.booleans())
def test_materials_by_runs_light_each_run_as_a_call_of_its_own(seed, cuts, colour_material):
    """light_vertices with runs (a merged batch's calls, each with its own materials) gives, row for
    row, the values of one call per run, bit for bit, with colour material or without, compiled and
    as plain Python (its one kernel call takes the materials and shininess per row)."""
    r = rng_for(seed)
    eye, normals, lights, model, front, back = random_scene(r, 24)
    bounds = [0, *sorted(cuts), 24]
    runs = []
    for a, b in zip(bounds, bounds[1:]):
        _, _, _, _, f, bk = random_scene(r, 1)
        runs.append((f, bk, a, b))
    cm = ("front_and_back", "diffuse", r.uniform(0, 1, (24, 4)).astype(np.float32)) if colour_material else None
    for plain_python in (False, True):
        with jit.disabled() if plain_python else contextlib.nullcontext():
            got_f, got_b = ge.light_vertices(eye, normals, lights, model, front, back, cm, tuple(runs))
            for f, bk, a, b in runs:
                own = None if cm is None else (*cm[:2], cm[2][a:b])
                one_f, one_b = ge.light_vertices(eye[a:b], normals[a:b], lights, model, f, bk, own)
                assert np.array_equal(got_f[a:b], one_f)
                assert (got_b is None) == (one_b is None) and (got_b is None or np.array_equal(got_b[a:b], one_b))


def test_raster_position_is_the_vertex_transform_rounded_and_invalid_outside_the_volume():
    proj = ge.ortho_matrix(0, 64, 0, 64, -1, 1)
    assert ge.raster_position((10.0, 20.0, 0.0, 1.0), ge.identity(), proj, (0, 0, 64, 64), (0.0, 1.0)) == (10, 20)
    assert ge.raster_position((10.5, 21.5, 0, 1), ge.identity(), proj, (0, 0, 64, 64), (0.0, 1.0)) == (10, 22)  # ties to even
    assert ge.raster_position((10.0, 20.0, 0.0, 1.0), ge.translate_matrix(4, 0, 0), proj, (8, 0, 64, 64),
                              (0.0, 1.0)) == (22, 20)
    assert ge.raster_position((65.0, 20.0, 0.0, 1.0), ge.identity(), proj, (0, 0, 64, 64), (0.0, 1.0)) is None
    assert ge.raster_position((10.0, 20.0, 2.0, 1.0), ge.identity(), proj, (0, 0, 64, 64), (0.0, 1.0)) is None


@settings(max_examples=60, deadline=None)
@given(st.data())
def test_rows_and_compact_kernels_are_numpys_answers(data):
    """_compact's kernel is np.unique's answer with its inverse map, and _rows32's kernel gathers and
    rounds to float32 as np.take and numpy's conversion do, bit for bit (NaN, infinities, -0, values
    past float32's range, which numpy's conversion refuses in the run's error mode, and so does it)."""
    n = data.draw(st.integers(1, 40))
    refs = data.draw(arrays(np.int64, data.draw(st.integers(1, 30)), elements=st.integers(0, n - 1)))
    used, remap = ge._compact(refs.reshape(-1, 1))
    np.testing.assert_array_equal(used, np.unique(refs))
    want = np.full(int(refs.max()) + 1, -1, np.int64)
    want[used] = np.arange(len(used))
    np.testing.assert_array_equal(remap, want)
    a = data.draw(arrays(np.float64, (n, data.draw(st.integers(1, 4))),
                         elements=st.floats(allow_nan=True, allow_infinity=True, width=64)))
    with np.errstate(over="raise"):
        try:
            expected = np.ascontiguousarray(np.take(a, used, axis=0), dtype=np.float32)
        except FloatingPointError:
            with pytest.raises(FloatingPointError):
                ge._rows32(used, a)
            return
        got, = ge._rows32(used, a)
    assert got.dtype == np.float32 and got.flags.c_contiguous
    np.testing.assert_array_equal(got.view(np.uint32), expected.view(np.uint32))


_finite_or_wild = st.one_of(st.floats(-4, 4, width=32),
                            st.sampled_from([0.0, 1e30, -1e30, 3e38, 3.4e38, float("inf"), float("nan")]))


@settings(max_examples=150, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), n_rows=st.integers(1, 12), cuts=st.lists(st.integers(0, 12), max_size=3),
       normals=st.booleans(), wild=st.lists(_finite_or_wild, min_size=3, max_size=3), overflow=st.booleans())
def test_the_vertex_stage_gives_the_step_by_step_values(seed, n_rows, cuts, normals, wild, overflow):
    """ge._vertex_stage (one kernel call) against the steps it replaces: the used rows as float32
    (_rows32), their eye coordinates run by run (transform of each run's modelview), clip coordinates
    (transform by the projection), eye normals (normal_matrix, transform_normals; GL_NORMALIZE is the
    caller's), bit for bit; the first row whose clip coordinates are not finite; and None for a finite
    value that float32 cannot hold (the step-by-step path's numpy conversion raises it)."""
    if not jit.enabled():
        pytest.skip("the stage is a kernel (the plain-Python run takes the steps)")
    r = np.random.default_rng(seed)
    k = 16
    used = np.sort(r.choice(k, n_rows, replace=False)).astype(np.int64)
    pos = r.uniform(-3, 3, (k, 4))
    pos[:, 3] = r.uniform(0.5, 2, k)
    pos[used[r.integers(0, n_rows)], r.integers(0, 3)] = wild[0]  # huge, infinite or NaN: a clip row not finite
    col, nrm = r.uniform(0, 1, (k, 4)), r.uniform(-1, 1, (k, 3))
    nrm[used[r.integers(0, n_rows)]] = 0.0  # a zero normal stays zero when normalized
    nrm[used[r.integers(0, n_rows)], 0] = wild[1] if not math.isnan(wild[1]) else 0.5
    if overflow:
        col[used[r.integers(0, n_rows)], r.integers(0, 4)] = 1e39  # finite in float64, infinite in float32
    stops = sorted({min(c, n_rows) for c in cuts if 0 < c < n_rows}) + [n_rows]
    mats = [ge.rotate_matrix(float(r.uniform(0, 360)), *r.uniform(-1, 1, 3)) @ np.diag(
        np.append(r.uniform(0.2, 3, 3), 1)).astype(F32) for _ in stops]
    mats[0] = mats[0] * F32(wild[2]) if abs(wild[2]) < 1e3 else mats[0]  # (a NaN scale: NaN rows)
    runs = [[m.astype(F32), a, b] for m, a, b in zip(mats, [0] + stops[:-1], stops)]
    projection = ge.frustum_matrix(-1, 1, -1, 1, 1, 10)
    batch = ge.VertexBatch("triangles", pos, col, nrm)
    fused = ge._vertex_stage(used, batch, runs, projection, normals)
    if overflow:
        assert fused is None
        return
    assert fused is not None
    pos32, col32, nrm32, eye, clip, eye_nrm, bad = fused
    want = ge._rows32(used, pos, col, nrm)
    for got, expected in zip((pos32, col32, nrm32), want):
        assert got.tobytes() == expected.tobytes()
    with np.errstate(all="ignore"):
        want_eye = ge._by_runs(ge.transform, runs, want[0])
        want_clip = ge.transform(projection, want_eye)
        assert eye.tobytes() == want_eye.tobytes() and clip.tobytes() == want_clip.tobytes()
        finite = np.all(np.isfinite(want_clip), axis=1)
        assert bad == (-1 if finite.all() else int(np.argmax(~finite)))
        if normals:
            assert eye_nrm.tobytes() == ge._eye_normals(want[2], runs).tobytes()
        else:
            assert eye_nrm is None


def test_the_vertex_stage_finds_an_infinite_clip_row_and_refuses_an_overflow():
    """A clip row infinite but not NaN (z = 3e38 through window(): -11/9 of it overflows float32) is
    the first bad row; a colour of 1e39 (finite, past float32) sends the caller back to numpy's
    conversion (None)."""
    if not jit.enabled():
        pytest.skip("the stage is a kernel")
    pos = np.array([[0.0, 0.0, -2.0, 1.0], [0.0, 0.0, 3e38, 1.0], [0.0, 0.0, -2.0, 1.0]])
    col, nrm = np.full((3, 4), 0.5), np.tile([0.0, 0.0, 1.0], (3, 1))
    runs = [[ge.identity(), 0, 3]]
    used = np.arange(3, dtype=np.int64)
    fused = ge._vertex_stage(used, ge.VertexBatch("triangles", pos, col, nrm), runs,
                             ge.frustum_matrix(-1, 1, -1, 1, 1, 10), True)
    clip, bad = fused[4], fused[6]
    assert bad == 1 and np.isinf(clip[1, 2]) and not np.isnan(clip[1]).any() and np.isfinite(clip[[0, 2]]).all()
    col[2, 1] = 1e39
    assert ge._vertex_stage(used, ge.VertexBatch("triangles", pos, col, nrm), runs, ge.identity(), True) is None
