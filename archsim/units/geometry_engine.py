"""The Geometry Engine: transform, lighting, clipping and the window transform with snapping.

What is modeled (pstech/11, pstech/13): the VGX Geometry Engine is 4 identical 32-bit floating-point
datapaths under one microsequencer, up to 4 vertices at once. Per vertex it applies a 4x4 matrix
transform, a 3x3 normal transform, lighting with up to 8 lights, clipping to the 6 planes of the view
volume with trivial accept/reject, and outputs 8-bit R, G, B, A. Vertices leave it on an 8x8 subpixel
grid (pstech/20: 3 fraction bits in x and y; `geometry.subpixel_bits` in the config). The microcode's
operation order was never published, so this model fixes its own, documented below, and every result
is bit-reproducible: the SIMD width only matters to the timing model, not to the values.

Lighting is OpenGL 1.x's fixed-function lighting, exactly as the GL 1.x specification (section 2.13.1)
defines it; the matrix helpers are glTranslate/glRotate/glScale/glOrtho/glFrustum and the paper's
appendix functions window, subpixmap (appendix A) and genwindow (appendix B).

Conventions. Matrices are float32 4x4 arrays M acting on column vectors (clip = M v); OpenGL's
column-major 16 numbers m are M = np.array(m, float32).reshape(4, 4).T, and the paper's IRIS GL
matrix[i][j] (row vectors) is M[j][i]. Vertices are (n, 4) float32 (x, y, z, w); normals (n, 3).

Arithmetic: float32, one rounding per operation, in a fixed order. No BLAS (no @, dot, matmul,
einsum) and no fused multiply-add anywhere on the data path: numpy's float32 ufuncs round every add,
multiply, divide and sqrt to float32 (IEEE, correctly rounded, never fused), and the clipping kernel
uses float32 scalars only (numba does not contract a*b + c into an FMA without fastmath). Orders:
- dot4(a, b) = ((a0*b0 + a1*b1) + a2*b2) + a3*b3; dot3(a, b) = (a0*b0 + a1*b1) + a2*b2.
- mat_mul: C[i, j] = dot4(A[i, :], B[:, j]).  transform: out_i = dot4(M[i, :], v).
- normalize(v) = (v0 / s, v1 / s, v2 / s) with s = sqrt(dot3(v, v)): a true division per component,
  no reciprocal; a zero vector stays zero.
- normal_matrix: the cofactor matrix of the upper-left 3x3 A (each cofactor one difference of two
  products, e.g. C00 = a11*a22 - a12*a21), det = dot3(A[0, :], C[0, :]), N = C / det (a division per
  entry); N is the inverse transpose of A. det == 0 gives zeros.
- lighting, window transform and clipping: see light_vertices, window_coordinates and clip_triangles.

Which operations use libm (the only ones that could differ between machines):
- rotate_matrix: cos and sin of the angle (math.cos / math.sin, double, rounded to float32).
- light set-up: cos of the spot cutoff (math.cos, double, rounded to float32), once per light.
- the shininess and spot exponents: x**e is evaluated in float64 (numpy's pow: libm or its own SIMD
  code, within 1 ulp of float64) and rounded once to float32. The float32 result is the correctly
  rounded one, and can differ between machines only when x**e lies within a float64 ulp of the
  midpoint between two float32 values.
Everything else is +, -, *, / and sqrt, which IEEE 754 makes identical everywhere.

The window transform rounds window x and y to the subpixel grid and z to depth_bits, ties to even,
exactly (see to_window). Colours leave as 8-bit unsigned normalised values (colour_to_unorm8).

Python work is per draw call: everything is vectorised over vertices and triangles; the matrix
transforms are a numba kernel over the vertices (float32 scalars in the documented order), and the
few triangles that need splitting are clipped by one numba kernel (archsim.core.jit) over all of them.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from archsim.core.fixedpoint import Rounding, round_scaled_float
from archsim.core.jit import kernel
from archsim.core.stats import WorkRecord, counter

F32 = np.float32
_ZERO = F32(0.0)
_ONE = F32(1.0)
_TWO = F32(2.0)


@dataclass
class GeometryWork(WorkRecord):
    """What the Geometry Engine did in a run: vertices, lights evaluated, triangles through the clipper."""

    vertices: int = counter("vertices", "vertices transformed to clip coordinates")
    lit_vertices: int = counter("vertices", "vertices lit (lighting enabled)")
    light_evaluations: int = counter("vertex-lights", "lighting-equation terms evaluated: lit vertices times "
                                     "enabled lights")
    triangles_in: int = counter("triangles", "triangles entering the clipper")
    trivially_accepted: int = counter("triangles", "triangles with all 3 vertices inside all 6 planes")
    trivially_rejected: int = counter("triangles", "triangles with all 3 vertices outside one plane")
    clipped: int = counter("triangles", "triangles that needed splitting (neither trivially accepted nor rejected)")
    triangles_out: int = counter("triangles", "triangles leaving the clipper (accepted plus clipped pieces)")
    clip_vertices_new: int = counter("vertices", "vertices made by clipping (edge-plane intersections kept)")

    def count_clip(self, counts: dict) -> None:
        """Add the counts dict of one clip_triangles call."""
        self.triangles_in += counts["trivially_accepted"] + counts["trivially_rejected"] + counts["clipped"]
        self.trivially_accepted += counts["trivially_accepted"]
        self.trivially_rejected += counts["trivially_rejected"]
        self.clipped += counts["clipped"]
        self.triangles_out += counts["triangles_out"]
        self.clip_vertices_new += counts["vertices_new"]


# ------------------------------------------------------------------------------------------- matrices


def _as_matrix(m, name: str = "matrix") -> np.ndarray:
    m = np.asarray(m, dtype=F32)
    if m.shape != (4, 4):
        raise ValueError(f"{name}: expected a 4x4 matrix, got shape {m.shape}")
    return m


def identity() -> np.ndarray:
    return np.eye(4, dtype=F32)


def mat_mul(a, b) -> np.ndarray:
    """a b in float32: C[i, j] = ((a[i,0]*b[0,j] + a[i,1]*b[1,j]) + a[i,2]*b[2,j]) + a[i,3]*b[3,j]."""
    a, b = _as_matrix(a, "mat_mul"), _as_matrix(b, "mat_mul")
    # a[:, k:k+1] * b[k:k+1, :] is the (4, 4) outer product of column k of a and row k of b.
    return ((a[:, 0:1] * b[0:1, :] + a[:, 1:2] * b[1:2, :]) + a[:, 2:3] * b[2:3, :]) + a[:, 3:4] * b[3:4, :]


def translate_matrix(x: float, y: float, z: float) -> np.ndarray:
    """glTranslatef."""
    m = identity()
    m[0, 3], m[1, 3], m[2, 3] = F32(x), F32(y), F32(z)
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
    if not all(np.isfinite(v) for v in vals):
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


# ----------------------------------------------------------------------------------------- transforms


def transform(m, v) -> np.ndarray:
    """M v for (n, 4) float32 vertices: out[:, i] = ((m[i,0]*x + m[i,1]*y) + m[i,2]*z) + m[i,3]*w."""
    m = _as_matrix(m, "transform")
    v = np.asarray(v, dtype=F32)
    if v.ndim != 2 or v.shape[1] != 4:
        raise ValueError(f"transform: expected (n, 4) vertices, got shape {v.shape}")
    out = np.empty_like(v)
    _rows_times(np.ascontiguousarray(m), np.ascontiguousarray(v), out)
    return out


@kernel
def _rows_times(m, v, out):
    """out[k, i] = the dot product of row i of m with v[k], in float32, left to right:
    ((m[i,0] v[k,0] + m[i,1] v[k,1]) + m[i,2] v[k,2]) (+ m[i,3] v[k,3]); one vertex at a time
    (a per-vertex loop of scalars, not 28 whole-array numpy operations per matrix)."""
    J = v.shape[1]
    for k in range(v.shape[0]):
        for i in range(m.shape[0]):
            acc = m[i, 0] * v[k, 0]
            for j in range(1, J):
                acc = acc + m[i, j] * v[k, j]
            out[k, i] = acc


def normal_matrix(modelview) -> np.ndarray:
    """The inverse transpose of the upper-left 3x3 of the modelview, float32: cofactors / determinant
    (order in the module docstring). A singular 3x3 (det == 0) gives zeros."""
    a = _as_matrix(modelview, "normal_matrix")[:3, :3]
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
    v = np.asarray(normals, dtype=F32)
    if v.ndim != 2 or v.shape[1] != 3:
        raise ValueError(f"transform_normals: expected (n, 3) normals, got shape {v.shape}")
    out = np.empty_like(v)
    _rows_times(np.ascontiguousarray(nm), np.ascontiguousarray(v), out)
    return out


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


# ------------------------------------------------------------------------------------------- lighting


def _vec(values, n: int, what: str) -> tuple:
    vals = tuple(float(F32(v)) for v in np.asarray(values, dtype=np.float64).reshape(-1))
    if len(vals) != n:
        raise ValueError(f"{what}: expected {n} numbers, got {len(vals)}")
    if not all(math.isfinite(v) for v in vals):
        raise ValueError(f"{what}: numbers must be finite")
    return vals


def _scalar(value, what: str) -> float:
    v = float(F32(value))
    if not math.isfinite(v):
        raise ValueError(f"{what}: must be finite")
    return v


@dataclass(frozen=True)
class Light:
    """One light's parameters (glLightfv), OpenGL's defaults for lights 1..7; Light.default(0) is light 0
    (white diffuse and specular). position (4) and spot_direction (3) are in EYE coordinates: the
    decoder transforms them by the modelview current at glLight (eye_light_position, eye_spot_direction).
    Values are stored as float32 numbers (Python floats that are exactly float32)."""

    enabled: bool = False
    ambient: tuple = (0.0, 0.0, 0.0, 1.0)
    diffuse: tuple = (0.0, 0.0, 0.0, 1.0)
    specular: tuple = (0.0, 0.0, 0.0, 1.0)
    position: tuple = (0.0, 0.0, 1.0, 0.0)
    spot_direction: tuple = (0.0, 0.0, -1.0)
    spot_exponent: float = 0.0
    spot_cutoff: float = 180.0
    constant_attenuation: float = 1.0
    linear_attenuation: float = 0.0
    quadratic_attenuation: float = 0.0

    def __post_init__(self):
        object.__setattr__(self, "enabled", bool(self.enabled))
        for name, k in (("ambient", 4), ("diffuse", 4), ("specular", 4), ("position", 4), ("spot_direction", 3)):
            object.__setattr__(self, name, _vec(getattr(self, name), k, f"light {name}"))
        for name in ("spot_exponent", "spot_cutoff", "constant_attenuation", "linear_attenuation",
                     "quadratic_attenuation"):
            object.__setattr__(self, name, _scalar(getattr(self, name), f"light {name}"))
        if not 0.0 <= self.spot_exponent <= 128.0:
            raise ValueError(f"light spot_exponent must be in [0, 128], got {self.spot_exponent}")
        if not (0.0 <= self.spot_cutoff <= 90.0 or self.spot_cutoff == 180.0):
            raise ValueError(f"light spot_cutoff must be in [0, 90] or 180, got {self.spot_cutoff}")
        if min(self.constant_attenuation, self.linear_attenuation, self.quadratic_attenuation) < 0.0:
            raise ValueError("light attenuation factors must be >= 0")

    @classmethod
    def default(cls, index: int) -> Light:
        """OpenGL's initial state of light `index`: light 0 has white diffuse and specular."""
        if index == 0:
            return cls(diffuse=(1.0, 1.0, 1.0, 1.0), specular=(1.0, 1.0, 1.0, 1.0))
        return cls()

    @property
    def local(self) -> bool:
        """A positional light (w != 0): attenuated, direction computed per vertex."""
        return self.position[3] != 0.0


@dataclass(frozen=True)
class Material:
    """A material (glMaterialfv), OpenGL's defaults."""

    ambient: tuple = (0.2, 0.2, 0.2, 1.0)
    diffuse: tuple = (0.8, 0.8, 0.8, 1.0)
    specular: tuple = (0.0, 0.0, 0.0, 1.0)
    emission: tuple = (0.0, 0.0, 0.0, 1.0)
    shininess: float = 0.0

    def __post_init__(self):
        for name in ("ambient", "diffuse", "specular", "emission"):
            object.__setattr__(self, name, _vec(getattr(self, name), 4, f"material {name}"))
        object.__setattr__(self, "shininess", _scalar(self.shininess, "material shininess"))
        if not 0.0 <= self.shininess <= 128.0:
            raise ValueError(f"material shininess must be in [0, 128], got {self.shininess}")


@dataclass(frozen=True)
class LightModel:
    """The light model (glLightModelfv), OpenGL's defaults."""

    ambient: tuple = (0.2, 0.2, 0.2, 1.0)
    local_viewer: bool = False
    two_side: bool = False

    def __post_init__(self):
        object.__setattr__(self, "ambient", _vec(self.ambient, 4, "light model ambient"))
        object.__setattr__(self, "local_viewer", bool(self.local_viewer))
        object.__setattr__(self, "two_side", bool(self.two_side))


def eye_light_position(position4, modelview) -> tuple:
    """A light position as glLight stores it: transformed by the current modelview (transform above)."""
    p = np.asarray(_vec(position4, 4, "light position"), dtype=F32).reshape(1, 4)
    return tuple(float(c) for c in transform(modelview, p)[0])


def eye_spot_direction(dir3, modelview) -> tuple:
    """A spot direction as glLight stores it: transformed by the upper-left 3x3 of the current
    modelview (not its inverse transpose), out_i = (m[i,0]*x + m[i,1]*y) + m[i,2]*z."""
    m = _as_matrix(modelview, "eye_spot_direction")
    d = np.asarray(_vec(dir3, 3, "light spot_direction"), dtype=F32).reshape(1, 3)
    return tuple(float(c) for c in transform_normals(m[:3, :3], d)[0])


FLT_MAX = float(np.finfo(F32).max)


def _pow(x: np.ndarray, e: float) -> np.ndarray:
    """x**e for x >= 0 in float64, rounded once to float32 (see the module docstring); 0**0 = 1.
    A power beyond float32's range (a long normal and a high exponent) saturates at the largest
    float32 instead of becoming infinite, so that a zero factor (spot 0, specular colour 0) still
    gives 0 rather than NaN; the colour clamps to 1 as the exact result does."""
    return np.minimum(np.power(x.astype(np.float64), np.float64(e)), FLT_MAX).astype(F32)


def _clamp01(c: np.ndarray) -> np.ndarray:
    """Clamp to [0, 1]; NaN (possible only from 0 * inf with a zero attenuation denominator) gives 0."""
    return np.where(c >= _ONE, _ONE, np.where(c > _ZERO, c, _ZERO)).astype(F32)


def light_vertices(eye_pos, eye_normals, lights, model: LightModel, front: Material, back: Material):
    """OpenGL 1.x lighting (GL 1.x spec 2.13.1) of n vertices: (front_rgba (n, 4), back_rgba (n, 4) or None).

    eye_pos (n, 4) are eye coordinates, eye_normals (n, 3) transformed (and, with GL_NORMALIZE,
    normalised) normals; `lights` the enabled lights (lights with enabled False are skipped). The back
    colour (only with model.two_side) uses the back material and the negated normal.

    The equation, per colour component c (R, G, B):
        colour = e_m + a_m * a_model + sum_i att_i * spot_i * (a_m*a_i + max(n.L, 0) * d_m*d_i
                                                               + f_i * max(n.h, 0)**shininess * s_m*s_i)
    with f_i = 1 when n.L > 0, else 0; alpha = the material's diffuse alpha; all clamped to [0, 1].

    Float32 order. Once per draw (per light, per component): A_i = a_m*a_i, D_i = d_m*d_i, S_i =
    s_m*s_i, scene = e_m + a_m*a_model. Per vertex:
    - V = eye.xyz / eye.w (three divisions; a vertex with w == 0 is a direction, V = eye.xyz).
    - L: a directional light (position w == 0): L = normalize(P.xyz) (per light; for a vertex at
      infinity normalize(P.xyz - V)). A positional light: P' = P.xyz / P.w (per light), d = P' - V
      per component (d = -V for a vertex at infinity), dist2 = dot3(d, d), dist = sqrt(dist2), L = d / dist
      per component (zero when dist == 0).
    - att = 1 / ((k0 + k1*dist) + k2*dist2) for a positional light (the float32 dist2 above, not
      dist*dist); 1 for a directional one. For a vertex at infinity att = 1/k0 if k1 = k2 = 0, else 0.
    - spot (cutoff != 180): s = normalize(spot_direction) (per light), c = dot3(-L, s); spot =
      pow(max(c, 0), spot_exponent) if max(c, 0) >= f32(cos(cutoff * pi / 180)), else 0. Else spot = 1.
      pow is _pow: float64 power rounded once to float32, saturating at the largest float32.
    - nl = dot3(n, L); h = (Lx, Ly, Lz + 1) for an infinite viewer, h = L + normalize(-V) per component
      for a local viewer; hn = normalize(h); nh = dot3(n, hn); spec = pow(max(nh, 0), shininess) where
      nl > 0, else 0.
    - term = (A_i + max(nl, 0) * D_i) + spec * S_i; colour = (...(scene + (att*spot) * term_0) + ...)
      + (att*spot) * term_last, lights in list order.
    - back: the same with the back material, nl -> -nl and nh -> -nh (bit-identical to dot products
      with the negated normal, since negation is exact).
    """
    e = np.asarray(eye_pos, dtype=F32)
    nrm = np.asarray(eye_normals, dtype=F32)
    if e.ndim != 2 or e.shape[1] != 4 or nrm.shape != (e.shape[0], 3):
        raise ValueError(f"light_vertices: expected (n, 4) positions and (n, 3) normals, got {e.shape} "
                         f"and {nrm.shape}")
    lights = [lt for lt in lights if lt.enabled]
    faces = [front, back] if model.two_side else [front]
    n = e.shape[0]
    # Per draw: the products of material and light colours, the scene colour.
    mats = [{k: np.asarray(getattr(m, k), F32) for k in ("ambient", "diffuse", "specular", "emission")}
            for m in faces]
    model_ambient = np.asarray(model.ambient, F32)
    colours = [np.broadcast_to(mt["emission"][:3] + mt["ambient"][:3] * model_ambient[:3], (n, 3)).copy()
               for mt in mats]
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        w = e[:, 3]
        finite = w != 0
        V = [np.divide(e[:, i], w, out=e[:, i].copy(), where=finite) for i in range(3)]
        n3 = (nrm[:, 0], nrm[:, 1], nrm[:, 2])
        if model.local_viewer:
            E = _normalize3(-V[0], -V[1], -V[2])
        for lt in lights:
            P = np.asarray(lt.position, F32)
            if lt.local:
                Pp = [P[i] / P[3] for i in range(3)]
                d = [np.where(finite, Pp[i] - V[i], -V[i]) for i in range(3)]
                dist2 = (d[0] * d[0] + d[1] * d[1]) + d[2] * d[2]
                dist = np.sqrt(dist2)
                L = [np.divide(d[i], dist, out=np.zeros(n, F32), where=dist > 0) for i in range(3)]
                k0, k1, k2 = F32(lt.constant_attenuation), F32(lt.linear_attenuation), F32(lt.quadratic_attenuation)
                att = _ONE / ((k0 + k1 * dist) + k2 * dist2)
                if not finite.all():
                    far = (_ONE / k0) if (k1 == 0 and k2 == 0) else _ZERO
                    att = np.where(finite, att, far).astype(F32)
            else:
                Linf = _normalize3(P[0], P[1], P[2])
                L = [np.broadcast_to(Linf[i], (n,)) for i in range(3)]
                if not finite.all():
                    Lv = _normalize3(P[0] - V[0], P[1] - V[1], P[2] - V[2])
                    L = [np.where(finite, L[i], Lv[i]) for i in range(3)]
                att = np.ones(n, F32)
            if lt.spot_cutoff != 180.0:
                s = _normalize3(*np.asarray(lt.spot_direction, F32))
                c = _dot3((-L[0], -L[1], -L[2]), s)
                c = np.maximum(c, _ZERO)
                cos_cut = F32(math.cos(lt.spot_cutoff * (math.pi / 180.0)))
                spot = np.where(c >= cos_cut, _pow(c, lt.spot_exponent), _ZERO).astype(F32)
                scale = att * spot
            else:
                scale = att
            nl = _dot3(n3, L)
            if model.local_viewer:
                h = _normalize3(L[0] + E[0], L[1] + E[1], L[2] + E[2])
            else:
                h = _normalize3(L[0], L[1], L[2] + _ONE)
            nh = _dot3(n3, h)
            amb, dif, spc = (np.asarray(getattr(lt, k), F32) for k in ("ambient", "diffuse", "specular"))
            for face, (mt, col) in enumerate(zip(mats, colours)):
                fnl, fnh = (nl, nh) if face == 0 else (-nl, -nh)
                A = mt["ambient"][:3] * amb[:3]
                D = mt["diffuse"][:3] * dif[:3]
                S = mt["specular"][:3] * spc[:3]
                shin = (front if face == 0 else back).shininess
                spec = np.where(fnl > _ZERO, _pow(np.maximum(fnh, _ZERO), shin), _ZERO).astype(F32)
                diff = np.maximum(fnl, _ZERO)
                term = (A[None, :] + diff[:, None] * D[None, :]) + spec[:, None] * S[None, :]
                col += scale[:, None] * term
    out = []
    for mt, col in zip(mats, colours):
        rgba = np.empty((n, 4), F32)
        rgba[:, :3] = _clamp01(col)
        rgba[:, 3] = _clamp01(mt["diffuse"][3:4])[0]
        out.append(rgba)
    return out[0], (out[1] if model.two_side else None)


# ------------------------------------------------------------------------------------------- clipping

# Planes, in clipping order: -w <= x, x <= w, -w <= y, y <= w, -w <= z, z <= w. Plane p's distance is
# d = w + c (p even) or w - c (p odd) with c coordinate p // 2; inside is d >= 0.
MAX_COORD = 2.0**126  # |coordinates| below this never overflow float32 in the clipper's differences


@kernel
def _clip_kernel(clip, attrs, tris, sel, n_in):
    """Sutherland-Hodgman clipping of the triangles tris[sel] against the 6 planes (see clip_triangles).

    Returns (new_vertices (v, 4 + k) float32: clip position then attributes, new_tris (t, 3) int64
    indexing the input vertices or n_in + a row of new_vertices, count (len(sel),) triangles per
    clipped triangle). float32 scalars only, so the plain-Python run rounds exactly as the jitted one.
    """
    k = attrs.shape[1]
    nv = 4 + k
    m = sel.shape[0]
    zero = np.float32(0.0)
    new_v = np.empty((m * 9, nv), dtype=np.float32)
    new_t = np.empty((m * 7, 3), dtype=np.int64)
    count = np.zeros(m, dtype=np.int64)
    poly = np.empty((16, nv), dtype=np.float32)
    pidx = np.empty(16, dtype=np.int64)
    nxt = np.empty((16, nv), dtype=np.float32)
    nidx = np.empty(16, dtype=np.int64)
    dist = np.empty(16, dtype=np.float32)
    n_new = 0
    n_tri = 0
    for j in range(m):
        tri = sel[j]
        for c in range(3):
            vi = tris[tri, c]
            for q in range(4):
                poly[c, q] = clip[vi, q]
            for q in range(k):
                poly[c, 4 + q] = attrs[vi, q]
            pidx[c] = vi
        npoly = 3
        for p in range(6):
            axis = p // 2
            for i in range(npoly):
                if p % 2 == 0:
                    dist[i] = poly[i, 3] + poly[i, axis]
                else:
                    dist[i] = poly[i, 3] - poly[i, axis]
            nout = 0
            for i in range(npoly):
                i2 = i + 1
                if i2 == npoly:
                    i2 = 0
                d0 = dist[i]
                d1 = dist[i2]
                a = -1  # the edge's inside vertex when it crosses the plane strictly
                b = -1
                if d0 >= zero:
                    for q in range(nv):
                        nxt[nout, q] = poly[i, q]
                    nidx[nout] = pidx[i]
                    nout += 1
                    if d1 < zero and d0 > zero:
                        a = i
                        b = i2
                elif d1 > zero:
                    a = i2
                    b = i
                if a >= 0:
                    # Interpolate from the end nearer the plane (the inside one on a tie), whichever
                    # way the edge runs: t <= 1/2 keeps the new vertex accurate relative to that end,
                    # and the two triangles sharing an edge make the same vertex.
                    if -dist[b] < dist[a]:
                        a, b = b, a
                    da = dist[a]
                    t = da / (da - dist[b])
                    for q in range(nv):
                        nxt[nout, q] = poly[a, q] + t * (poly[b, q] - poly[a, q])
                    if p % 2 == 0:
                        nxt[nout, axis] = -nxt[nout, 3]
                    else:
                        nxt[nout, axis] = nxt[nout, 3]
                    nidx[nout] = -1
                    nout += 1
            for i in range(nout):
                for q in range(nv):
                    poly[i, q] = nxt[i, q]
                pidx[i] = nidx[i]
            npoly = nout
            if npoly < 3:
                break
        if npoly < 3:
            continue
        # A vertex with w <= 0 left inside all planes is the clip-space origin (up to rounding): the
        # polygon's plane passes through the eye and it covers no area on the screen.
        degenerate = False
        for i in range(npoly):
            if not poly[i, 3] > zero:
                degenerate = True
        if degenerate:
            continue
        for i in range(npoly):
            if pidx[i] < 0:
                for q in range(nv):
                    new_v[n_new, q] = poly[i, q]
                pidx[i] = n_in + n_new
                n_new += 1
        for i in range(1, npoly - 1):
            new_t[n_tri, 0] = pidx[0]
            new_t[n_tri, 1] = pidx[i]
            new_t[n_tri, 2] = pidx[i + 1]
            n_tri += 1
            count[j] += 1
    return new_v[:n_new].copy(), new_t[:n_tri].copy(), count


def outcodes(clip) -> np.ndarray:
    """Per vertex, bit p set when the vertex is outside plane p (or a distance is NaN), uint8."""
    c = np.asarray(clip, dtype=F32)
    w = c[:, 3]
    codes = np.zeros(c.shape[0], dtype=np.uint8)
    for p in range(6):
        d = w + c[:, p // 2] if p % 2 == 0 else w - c[:, p // 2]
        codes |= (~(d >= _ZERO)).astype(np.uint8) << np.uint8(p)
    return codes


def clip_triangles(clip, attrs, tris):
    """Clip triangles to the view volume -w <= x, y, z <= w: (clip2, attrs2, tris2, src, counts).

    clip (n, 4) float32 clip coordinates, attrs (n, k) float32 attributes (e.g. front and back RGBA),
    tris (m, 3) int64 vertex indices. Returns the vertices (the n inputs unchanged, then the new ones),
    their attributes, the output triangles tris2 (m2, 3) indexing them, src (m2,) the input triangle
    of each output triangle (output in input order), and counts: trivially_accepted,
    trivially_rejected, clipped, triangles_out, vertices_new (and invalid, a part of trivially_rejected),
    and split: the indices of the clipped input triangles (int64 array; the timing model costs them).

    - Trivially accepted: all 3 vertices inside all 6 planes (and w > 0): passed on unchanged.
    - Trivially rejected: all 3 outside one plane; also triangles with a NaN, infinite or huge
      (>= 2**126) coordinate ("invalid"; the GL leaves them undefined), which are dropped.
    - The rest ("clipped") go through Sutherland-Hodgman against the planes in the order -w<=x, x<=w,
      -w<=y, y<=w, -w<=z, z<=w. Distances d = w + c or w - c (float32); inside is d >= 0. An edge
      between an inside vertex (d > 0) and an outside one (d < 0) makes a vertex; of the edge's two
      ends, a is the one nearer the plane (smaller |d|; the inside one when |d| is equal) and b the
      other: t = d_a / (d_a - d_b) (so 0 < t <= 1/2), P = P_a + t * (P_b - P_a) for all 4 coordinates
      and every attribute (float32, that order: the difference, the product, the sum), then the
      plane's coordinate is set to exactly -w or w. The choice of a does not depend on which way the
      edge runs, so triangles sharing an edge make bit-identical vertices on it, and t <= 1/2 keeps
      the vertex accurate to a few ulps of the nearer end (not of the farther one, which may be
      1e30 away). The convex result is a fan (v0, vi, vi+1) from its first vertex, keeping the
      winding. A result with fewer than 3 vertices, or with a vertex at w <= 0 (possible only when the
      triangle's plane passes through the eye, so it has no area on the screen), gives no triangles.
    """
    clip = np.ascontiguousarray(clip, dtype=F32)
    n = clip.shape[0]
    if clip.ndim != 2 or clip.shape[1] != 4:
        raise ValueError(f"clip_triangles: expected (n, 4) clip coordinates, got shape {clip.shape}")
    attrs = np.ascontiguousarray(attrs, dtype=F32)
    if attrs.ndim != 2 or attrs.shape[0] != n:
        raise ValueError(f"clip_triangles: expected ({n}, k) attributes, got shape {attrs.shape}")
    tris = np.ascontiguousarray(np.asarray(tris, dtype=np.int64).reshape(-1, 3))
    m = tris.shape[0]
    if m and (tris.min() < 0 or tris.max() >= n):
        raise ValueError("clip_triangles: a triangle indexes a vertex that does not exist")
    # per vertex: the six plane bits, then bit 6 for an invalid coordinate and bit 7 for w <= 0, so
    # that one gather per corner decides every triangle
    codes = outcodes(clip)
    codes |= (~np.all(np.abs(clip) < F32(MAX_COORD), axis=1)).astype(np.uint8) << np.uint8(6)  # NaN, inf too
    codes |= (~(clip[:, 3] > _ZERO)).astype(np.uint8) << np.uint8(7)
    c0, c1, c2 = codes[tris[:, 0]], codes[tris[:, 1]], codes[tris[:, 2]]
    valid = ((c0 | c1 | c2) & np.uint8(64)) == 0
    accept = (c0 | c1 | c2) == 0
    reject = ((c0 & c1 & c2 & np.uint8(63)) != 0) | ~valid
    split = ~(accept | reject)
    sel = np.flatnonzero(split).astype(np.int64)
    if len(sel):
        new_v, new_t, count = _clip_kernel(clip, attrs, tris, sel, np.int64(n))
    else:
        new_v = np.empty((0, 4 + attrs.shape[1]), F32)
        new_t = np.empty((0, 3), np.int64)
        count = np.empty(0, np.int64)
    per_tri = accept.astype(np.int64)
    per_tri[sel] = count
    total = int(per_tri.sum())
    if total == m and not len(sel):  # every triangle trivially accepted: passed on as they are
        src = np.arange(m, dtype=np.int64)
        counts = {"trivially_accepted": m, "trivially_rejected": 0, "clipped": 0, "triangles_out": m,
                  "vertices_new": 0, "invalid": 0, "split": sel}
        return clip, attrs, tris, src, counts
    start = np.cumsum(per_tri) - per_tri  # first output row of each input triangle
    tris2 = np.empty((total, 3), np.int64)
    tris2[start[accept]] = tris[accept]
    if len(new_t):
        # row r of new_t is piece r - first[j] of clipped triangle j
        first = np.cumsum(count) - count
        owner = np.repeat(np.arange(len(sel)), count)
        rows = start[sel][owner] + (np.arange(len(new_t)) - first[owner])
        tris2[rows] = new_t
    src = np.repeat(np.arange(m, dtype=np.int64), per_tri)
    clip2 = np.concatenate([clip, new_v[:, :4]], axis=0)
    attrs2 = np.concatenate([attrs, new_v[:, 4:]], axis=0)
    counts = {"trivially_accepted": int(accept.sum()), "trivially_rejected": int(reject.sum()),
              "clipped": int(split.sum()), "triangles_out": total, "vertices_new": int(len(new_v)),
              "invalid": int((~valid).sum()), "split": sel}
    return clip2, attrs2, tris2, src, counts


# ------------------------------------------------------------------------------ window and snapping


def window_coordinates(clip, viewport, depth_range):
    """Window coordinates (xw, yw, zw), float32 (n,) each, of clip coordinates (n, 4).

    Order: xd = x / w, yd = y / w, zd = z / w (float32 divisions); per draw hx = f32(vw) / 2,
    cx = f32(vx) + hx (likewise hy, cy), hz = (f32(far) - f32(near)) / 2, cz = (f32(near) + f32(far)) / 2;
    per vertex xw = xd * hx + cx, yw = yd * hy + cy, zw = zd * hz + cz (product, then sum).
    """
    c = np.asarray(clip, dtype=F32)
    if c.ndim != 2 or c.shape[1] != 4:
        raise ValueError(f"window_coordinates: expected (n, 4) clip coordinates, got shape {c.shape}")
    vx, vy, vw, vh = (int(v) for v in viewport)
    near, far = F32(depth_range[0]), F32(depth_range[1])
    hx, hy = F32(vw) / _TWO, F32(vh) / _TWO
    cx, cy = F32(vx) + hx, F32(vy) + hy
    hz, cz = (far - near) / _TWO, (near + far) / _TWO
    out = np.empty((3, c.shape[0]), F32)
    if not _window_kernel(np.ascontiguousarray(c), np.array([hx, hy, hz]), np.array([cx, cy, cz]), out):
        raise ValueError("window_coordinates: vertices must be finite with w != 0 (clip them first)")
    return out[0], out[1], out[2]


@kernel
def _window_kernel(c, half, centre, out):
    """out[a, k] = (c[k, a] / c[k, 3]) * half[a] + centre[a] in float32 (a = x, y, z); False if a
    vertex is not finite or has w == 0 (nothing is then promised of out)."""
    for k in range(c.shape[0]):
        w = c[k, 3]
        if w == 0 or not (math.isfinite(c[k, 0]) and math.isfinite(c[k, 1]) and math.isfinite(c[k, 2])
                          and math.isfinite(w)):
            return False
        for a in range(3):
            out[a, k] = (c[k, a] / w) * half[a] + centre[a]
    return True


def to_window(clip, viewport, depth_range, subpixel_bits: int, depth_bits: int):
    """Snapped window coordinates (X, Y, Z), int64 (n,) each.

    X = round-half-even(xw * 2**subpixel_bits), Y likewise: exact (float64 of a float32 times a power
    of two is exact). Z = round-half-even(zw * (2**depth_bits - 1)), exact too (a 24-bit float32
    mantissa times an integer below 2**29 fits float64's 53 bits), clamped to [0, 2**depth_bits - 1].
    """
    if not 0 <= depth_bits <= 29:
        raise ValueError(f"to_window: depth_bits must be in [0, 29] for exact snapping, got {depth_bits}")
    xyz = np.stack(window_coordinates(clip, viewport, depth_range))  # (3, n) float32, views of one array
    zmax = (1 << depth_bits) - 1
    # one rounding of the three, each scaled exactly first (a power of two; z's integer, see above)
    scale = np.array([[1 << subpixel_bits], [1 << subpixel_bits], [zmax]], np.float64)
    X, Y, Z = round_scaled_float(xyz.astype(np.float64) * scale, 0, Rounding.NEAREST_EVEN)
    return X, Y, np.clip(Z, 0, zmax)


def colour_to_unorm8(rgba) -> np.ndarray:
    """float32 colours (n, 4) to 8-bit unsigned normalised, int64: clamp to [0, 1] (NaN -> 0), then
    round-half-even(c * 255), exact (float64 holds the 32-bit product). A float32 can never lie exactly
    on a tie ((2k + 1) / 510 is not a binary fraction), so this is round-to-nearest."""
    c = _clamp01(np.asarray(rgba, dtype=F32))
    return round_scaled_float(c.astype(np.float64) * 255.0, 0, Rounding.NEAREST_EVEN)
