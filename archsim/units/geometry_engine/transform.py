"""The Geometry Engine's matrices and transforms, float32 in the documented order (see the package docstring).

The matrix helpers are glTranslate/glRotate/glScale/glOrtho/glFrustum and the paper's appendix functions
window, subpixmap (appendix A) and genwindow (appendix B); transform and transform_normals are one
numba kernel over the vertices (float32 scalars, left to right, no FMA).
"""

from __future__ import annotations

import math

import numpy as np

from archsim.core.jit import helper, kernel

F32 = np.float32
_ZERO = F32(0.0)
_ONE = F32(1.0)
_TWO = F32(2.0)


def _as_matrix(m, name: str = "matrix") -> np.ndarray:
    m = np.ascontiguousarray(m, dtype=F32)  # (C order: as the kernels take it)
    if m.shape != (4, 4):
        raise ValueError(f"{name}: expected a 4x4 matrix, got shape {m.shape}")
    return m


_IDENTITY = np.eye(4, dtype=F32)


def identity() -> np.ndarray:
    return _IDENTITY.copy()  # (a copy of one made once: np.eye costs several times more)


def mat_mul(a, b) -> np.ndarray:
    """a b in float32: C[i, j] = ((a[i,0]*b[0,j] + a[i,1]*b[1,j]) + a[i,2]*b[2,j]) + a[i,3]*b[3,j].

    The kernel that transforms vertices, with b's columns for the vertices: its out[j, i] is row i of a
    times column j of b in that order, so C is its transpose (one compiled call: the 28 numpy
    operations on 4x4 arrays it replaces took 35-40 us, a matrix command's whole budget many times)."""
    a, b = _as_matrix(a, "mat_mul"), _as_matrix(b, "mat_mul")
    out = np.empty((4, 4), F32)
    _rows_times(a, np.ascontiguousarray(b.T), out)
    return np.ascontiguousarray(out.T)  # (C order, as every other matrix)


def translate_matrix(x: float, y: float, z: float) -> np.ndarray:
    """glTranslatef."""
    m = identity()
    m[0, 3], m[1, 3], m[2, 3] = x, y, z  # each rounded to the nearest float32, as F32() does
    return m


def scale_matrix(x: float, y: float, z: float) -> np.ndarray:
    """glScalef."""
    m = identity()
    m[0, 0], m[1, 1], m[2, 2] = F32(x), F32(y), F32(z)
    return m


def rotate_matrix(angle_deg: float, x: float, y: float, z: float) -> np.ndarray:
    """glRotatef: `angle_deg` degrees counter-clockwise about the axis (x, y, z), normalised.

    Order: the angle is a float32; a = angle * (pi / 180) in double; c = f32(cos a), s = f32(sin a)
    (libm). The axis is normalised in float32 (normalize above); k = 1 - c. Entries, float32:
    diagonal (u*u)*k + c; off-diagonal (u*v)*k - w*s or (u*v)*k + w*s, as glRotate's matrix has them.
    A zero axis gives the identity (as Mesa does; the GL leaves it undefined).
    """
    ang = float(F32(angle_deg))
    rad = ang * (math.pi / 180.0)
    c, s = F32(math.cos(rad)), F32(math.sin(rad))
    ax, ay, az = F32(x), F32(y), F32(z)
    length = np.sqrt((ax * ax + ay * ay) + az * az)
    if not length > 0:
        return identity()
    ux, uy, uz = ax / length, ay / length, az / length
    k = _ONE - c
    m = identity()
    m[0, 0] = (ux * ux) * k + c
    m[0, 1] = (ux * uy) * k - uz * s
    m[0, 2] = (ux * uz) * k + uy * s
    m[1, 0] = (uy * ux) * k + uz * s
    m[1, 1] = (uy * uy) * k + c
    m[1, 2] = (uy * uz) * k - ux * s
    m[2, 0] = (uz * ux) * k - uy * s
    m[2, 1] = (uz * uy) * k + ux * s
    m[2, 2] = (uz * uz) * k + c
    return m


def _box(l, r, b, t, n, f, what: str, perspective: bool):
    vals = [F32(v) for v in (l, r, b, t, n, f)]
    if not all(math.isfinite(v) for v in vals):  # (math's: numpy's on a scalar costs a microsecond each)
        raise ValueError(f"{what}: the frustum's numbers must be finite")
    l, r, b, t, n, f = vals
    if l == r:
        raise ValueError(f"{what}: left == right ({float(l)})")
    if b == t:
        raise ValueError(f"{what}: bottom == top ({float(b)})")
    if n == f:
        raise ValueError(f"{what}: near == far ({float(n)})")
    if perspective and not (n > 0 and f > 0):
        raise ValueError(f"{what}: near and far must be > 0 for a perspective projection "
                         f"(near {float(n)}, far {float(f)})")
    return l, r, b, t, n, f


def ortho_matrix(l: float, r: float, b: float, t: float, n: float, f: float) -> np.ndarray:
    """glOrtho, in float32 as Mesa computes it: deltas first (r - l etc.), then
    2/(r-l), 2/(t-b), -2/(f-n) and -(r+l)/(r-l), -(t+b)/(t-b), -(f+n)/(f-n)."""
    l, r, b, t, n, f = _box(l, r, b, t, n, f, "ortho", perspective=False)
    dx, dy, dz = r - l, t - b, f - n
    m = identity()
    m[0, 0] = _TWO / dx
    m[1, 1] = _TWO / dy
    m[2, 2] = -_TWO / dz
    m[0, 3] = -(r + l) / dx
    m[1, 3] = -(t + b) / dy
    m[2, 3] = -(f + n) / dz
    return m


def _window(l, r, b, t, n, f, what: str) -> np.ndarray:
    """The paper's appendix A window(), its C arithmetic as an ANSI C compiler evaluates it: float
    operands give float operations (Xdelta = right - left, (right+left)/Xdelta, -(far+near)/Zdelta);
    an expression with the double literal 2.0 is evaluated in double and stored to float
    ((2.0*near)/Xdelta, -(2.0*far*near)/Zdelta)."""
    l, r, b, t, n, f = _box(l, r, b, t, n, f, what, perspective=True)
    xd, yd, zd = r - l, t - b, f - n
    m = np.zeros((4, 4), dtype=F32)  # M = matrix^T of the paper's row-vector matrix[i][j]
    m[0, 0] = F32((2.0 * float(n)) / float(xd))  # matrix[0][0]
    m[1, 1] = F32((2.0 * float(n)) / float(yd))  # matrix[1][1]
    m[0, 2] = (r + l) / xd  # matrix[2][0]
    m[1, 2] = (t + b) / yd  # matrix[2][1]
    m[2, 2] = -(f + n) / zd  # matrix[2][2]
    m[3, 2] = F32(-1.0)  # matrix[2][3]
    m[2, 3] = F32(-(2.0 * float(f) * float(n)) / float(zd))  # matrix[3][2]
    return m


def frustum_matrix(l: float, r: float, b: float, t: float, n: float, f: float) -> np.ndarray:
    """glFrustum, to post-multiply the current matrix. It uses the paper's window() arithmetic (see
    _window), so that frustum() on an identity matrix is bit-identical to window(); Mesa's float-only
    -(2*f*n)/(f-n) can differ from it in the last bit."""
    return _window(l, r, b, t, n, f, "frustum")


def window_matrix(l: float, r: float, b: float, t: float, n: float, f: float) -> np.ndarray:
    """Appendix A's window(): the perspective projection that REPLACES the current matrix."""
    return _window(l, r, b, t, n, f, "window")


def _pixels(viewport_w: int, viewport_h: int, what: str):
    if int(viewport_w) < 1 or int(viewport_h) < 1:
        raise ValueError(f"{what}: the viewport must be at least 1x1 pixels, got {viewport_w}x{viewport_h}")
    return F32(int(viewport_w)), F32(int(viewport_h))


def subpixmap_matrix(l: float, r: float, b: float, t: float, n: float, f: float, pixdx: float, pixdy: float,
                     viewport_w: int, viewport_h: int) -> np.ndarray:
    """Appendix A's subpixmap(): window() of the frustum shifted by (pixdx, pixdy) pixels of the
    viewport (xpixels = viewport width, ypixels = height). Float32, as the C code:
    dx = ((-pixdx) * (r - l)) / xpixels, then window(l + dx, r + dx, b + dy, t + dy, n, f)."""
    l, r, b, t, n, f = _box(l, r, b, t, n, f, "subpixmap", perspective=True)
    xpixels, ypixels = _pixels(viewport_w, viewport_h, "subpixmap")
    dx = (-F32(pixdx) * (r - l)) / xpixels
    dy = (-F32(pixdy) * (t - b)) / ypixels
    return _window(l + dx, r + dx, b + dy, t + dy, n, f, "subpixmap")


def genwindow_matrix(l: float, r: float, b: float, t: float, n: float, f: float, pixdx: float, pixdy: float,
                     lensdx: float, lensdy: float, focalplane: float, viewport_w: int,
                     viewport_h: int) -> np.ndarray:
    """Appendix B's genwindow(): subpixmap() plus a lens offset, in float32 as the C code:
    dx = -(((pixdx * (r - l)) / xpixels) + ((lensdx * near) / focalplane)), the same for y;
    window(l + dx, r + dx, b + dy, t + dy, n, f) post-multiplied by translate(-lensdx, -lensdy, 0),
    so that points on the plane z_eye = -focalplane stay where they were."""
    l, r, b, t, n, f = _box(l, r, b, t, n, f, "genwindow", perspective=True)
    xpixels, ypixels = _pixels(viewport_w, viewport_h, "genwindow")
    fp = F32(focalplane)
    if not (np.isfinite(fp) and fp > 0):
        raise ValueError(f"genwindow: focalplane must be > 0, got {float(focalplane)}")
    ldx, ldy = F32(lensdx), F32(lensdy)
    dx = -((F32(pixdx) * (r - l)) / xpixels + (ldx * n) / fp)
    dy = -((F32(pixdy) * (t - b)) / ypixels + (ldy * n) / fp)
    w = _window(l + dx, r + dx, b + dy, t + dy, n, f, "genwindow")
    return mat_mul(w, translate_matrix(-ldx, -ldy, _ZERO))


def transform(m, v) -> np.ndarray:
    """M v for (n, 4) float32 vertices: out[:, i] = ((m[i,0]*x + m[i,1]*y) + m[i,2]*z) + m[i,3]*w."""
    return _apply(_as_matrix(m, "transform"), v, "transform", "vertices")


def _apply(m: np.ndarray, v, what: str, items: str) -> np.ndarray:
    """m (k, k) float32 times each of the (n, k) rows of v, checked (_rows_times' order)."""
    k = m.shape[0]
    v = np.asarray(v, dtype=F32)
    if v.ndim != 2 or v.shape[1] != k:
        raise ValueError(f"{what}: expected (n, {k}) {items}, got shape {v.shape}")
    out = np.empty_like(v)
    _rows_times(np.ascontiguousarray(m), np.ascontiguousarray(v), out)
    return out


@helper
def row_times(m, v, k, out):
    """out[k, i] = the dot product of row i of m with v[k], in float32, left to right:
    ((m[i,0] v[k,0] + m[i,1] v[k,1]) + m[i,2] v[k,2]) (+ m[i,3] v[k,3]), for every row i of m."""
    for i in range(m.shape[0]):
        acc = m[i, 0] * v[k, 0]
        for j in range(1, v.shape[1]):
            acc = acc + m[i, j] * v[k, j]
        out[k, i] = acc


@kernel
def _rows_times(m, v, out):
    """row_times for every vertex v[k]: one vertex at a time (a per-vertex loop of scalars, not 28
    whole-array numpy operations per matrix)."""
    for k in range(v.shape[0]):
        row_times(m, v, k, out)


_NORMAL_MATRICES: dict[bytes, np.ndarray] = {}  # normal_matrix's, by the modelview's bytes
NORMAL_MATRICES_KEPT = 1024


def normal_matrix(modelview) -> np.ndarray:
    """The inverse transpose of the upper-left 3x3 of the modelview, float32: cofactors / determinant
    (order in the module docstring). A singular 3x3 (det == 0) gives zeros. Kept per modelview (its
    bytes: the same matrix gives the same float32 values), so the array is shared: read it only (its
    thirty scalar float32 operations cost a lit draw call 14 us a modelview)."""
    m = _as_matrix(modelview, "normal_matrix")
    key = m.tobytes()
    nm = _NORMAL_MATRICES.get(key)
    if nm is None:
        # only a matrix made with no floating-point exception is kept, so that what a later call gets
        # never depends on the error mode of an earlier one: one that overflows is made again in each
        # caller's mode, which raises it or gives its values
        try:
            with np.errstate(all="raise"):
                nm = _normal_matrix(m)
        except FloatingPointError:
            return _normal_matrix(m)
        nm.setflags(write=False)
        if len(_NORMAL_MATRICES) >= NORMAL_MATRICES_KEPT:
            _NORMAL_MATRICES.clear()
        _NORMAL_MATRICES[key] = nm
    return nm


def _normal_matrix(m: np.ndarray) -> np.ndarray:
    a = m[:3, :3]
    c = np.empty((3, 3), dtype=F32)
    c[0, 0] = a[1, 1] * a[2, 2] - a[1, 2] * a[2, 1]
    c[0, 1] = a[1, 2] * a[2, 0] - a[1, 0] * a[2, 2]
    c[0, 2] = a[1, 0] * a[2, 1] - a[1, 1] * a[2, 0]
    c[1, 0] = a[0, 2] * a[2, 1] - a[0, 1] * a[2, 2]
    c[1, 1] = a[0, 0] * a[2, 2] - a[0, 2] * a[2, 0]
    c[1, 2] = a[0, 1] * a[2, 0] - a[0, 0] * a[2, 1]
    c[2, 0] = a[0, 1] * a[1, 2] - a[0, 2] * a[1, 1]
    c[2, 1] = a[0, 2] * a[1, 0] - a[0, 0] * a[1, 2]
    c[2, 2] = a[0, 0] * a[1, 1] - a[0, 1] * a[1, 0]
    det = (a[0, 0] * c[0, 0] + a[0, 1] * c[0, 1]) + a[0, 2] * c[0, 2]
    if det == 0 or not np.isfinite(det):
        return np.zeros((3, 3), dtype=F32)
    return c / det


def transform_normals(nm, normals) -> np.ndarray:
    """N n for (n, 3) float32 normals: out[:, i] = (nm[i,0]*nx + nm[i,1]*ny) + nm[i,2]*nz."""
    nm = np.asarray(nm, dtype=F32)
    if nm.shape != (3, 3):
        raise ValueError(f"transform_normals: expected a 3x3 matrix, got shape {nm.shape}")
    return _apply(nm, normals, "transform_normals", "normals")


def _dot3(a, b):
    return (a[0] * b[0] + a[1] * b[1]) + a[2] * b[2]


def _normalize3(x, y, z):
    """(x, y, z) / sqrt(dot3) per component (true divisions); zero-length vectors stay zero."""
    x, y, z = np.asarray(x, F32), np.asarray(y, F32), np.asarray(z, F32)
    s = np.sqrt((x * x + y * y) + z * z)
    ok = s > 0
    return tuple(np.divide(c, s, out=np.zeros(np.broadcast(c, s).shape, F32), where=ok) for c in (x, y, z))


def normalize(normals) -> np.ndarray:
    """GL_NORMALIZE: each (n, 3) normal divided by its length, float32 (order in the module docstring)."""
    v = np.asarray(normals, dtype=F32)
    if v.ndim != 2 or v.shape[1] != 3:
        raise ValueError(f"normalize: expected (n, 3) normals, got shape {v.shape}")
    return np.stack(_normalize3(v[:, 0], v[:, 1], v[:, 2]), axis=1)
