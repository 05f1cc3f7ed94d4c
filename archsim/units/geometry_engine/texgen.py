"""The Geometry Engine's texture coordinates: generation (glTexGen) and the texture matrix.

What is modelled: OpenGL 1.1 section 2.10.4. Each vertex's texture coordinates (s, t, r, q) are the
host's, or, for a coordinate whose texture_gen_<c> is enabled, generated: object_linear (the
coordinate's object plane dotted with the object vertex), eye_linear (its eye plane, multiplied by the
inverse modelview when it was set, dotted with the eye vertex) or sphere_map (environment mapping, s
and t only). Then the texture matrix transforms them. The VGX's Geometry Engine did this work in its
float32 datapaths as it did the rest of the vertex (pstech/13 lists the texture coordinate as a vertex
parameter of the VGXT); the operation order is this model's, below, one float32 rounding per operation.

Orders (float32; transform is the package's dot4 kernel):
- object_linear, eye_linear: g = dot4(plane, v) = ((p0 x + p1 y) + p2 z) + p3 w, every plane at once
  as transform(planes, v) with the planes as a matrix's rows.
- sphere_map (GL 1.1 eq. 2.6): u = normalize(eye x, y, z) (a true division by the square root, as
  the package's normalize), n = the eye normal (normalized first when normalize is enabled: Mesa's
  fixed-function vertex program does the same), d2 = 2 dot3(n, u), r = u - n d2 (a product, then a
  difference, per component), m = 2 sqrt((rx rx + ry ry) + (rz + 1)(rz + 1)), s = rx / m + 0.5,
  t = ry / m + 0.5.
- the eye plane's inverse modelview: the exact adjugate formula in float64 (fixed order, numpy's
  element-wise arithmetic, so the same on every machine) rounded once to float32, then p M^-1 by dot4.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from archsim.units.geometry_engine.transform import F32, normalize, transform

COORDS = "strq"


@dataclass(frozen=True)
class TexCoords:
    """What the Geometry Engine reads to make texture coordinates in one draw call."""

    gen: tuple  # (4,) per coordinate s, t, r, q: its generation mode (trace.TEXGEN_MODES), or None for the host's
    object_planes: np.ndarray  # (4, 4) float32, row c the object plane of coordinate c
    eye_planes: np.ndarray  # (4, 4) float32, row c the eye plane (already times the inverse modelview)
    matrix: np.ndarray  # (4, 4) float32 texture matrix
    normalize: bool = False  # GL_NORMALIZE: sphere_map's eye normals are normalized first

    @property
    def uses_normals(self) -> bool:
        return "sphere_map" in self.gen

    @property
    def uses_eye(self) -> bool:
        return "sphere_map" in self.gen or "eye_linear" in self.gen


def inverse(m: np.ndarray) -> np.ndarray:
    """The inverse of a 4x4 matrix: the adjugate over the determinant in float64 (each cofactor the
    expansion below, in order), rounded once to float32; a singular matrix gives zeros (GL leaves the
    result undefined; Mesa keeps the previous inverse)."""
    a = np.asarray(m, np.float64)
    cof = np.empty((4, 4))
    for i in range(4):
        for j in range(4):
            minor = np.delete(np.delete(a, i, 0), j, 1)
            det3 = (minor[0, 0] * (minor[1, 1] * minor[2, 2] - minor[1, 2] * minor[2, 1])
                    - minor[0, 1] * (minor[1, 0] * minor[2, 2] - minor[1, 2] * minor[2, 0])
                    + minor[0, 2] * (minor[1, 0] * minor[2, 1] - minor[1, 1] * minor[2, 0]))
            cof[i, j] = det3 if (i + j) % 2 == 0 else -det3
    det = ((a[0, 0] * cof[0, 0] + a[0, 1] * cof[0, 1]) + a[0, 2] * cof[0, 2]) + a[0, 3] * cof[0, 3]
    if det == 0 or not np.isfinite(det):
        return np.zeros((4, 4), F32)
    return (cof.T / det).astype(F32)


def eye_plane(plane: np.ndarray, modelview: np.ndarray) -> np.ndarray:
    """An eye plane as glTexGen stores it: (p1 p2 p3 p4) M^-1, M the modelview when it is set."""
    return transform(inverse(modelview).T.copy(), np.asarray(plane, F32).reshape(1, 4))[0]


def sphere_map(eye: np.ndarray, normals: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """s and t of GL's sphere map (the order in the module docstring) for eye positions (n, 4) and eye
    normals (n, 3), float32."""
    u = normalize(np.ascontiguousarray(eye[:, :3]))
    d2 = F32(2) * ((normals[:, 0] * u[:, 0] + normals[:, 1] * u[:, 1]) + normals[:, 2] * u[:, 2])
    r = u - normals * d2[:, None]
    rz1 = r[:, 2] + F32(1)
    m = F32(2) * np.sqrt((r[:, 0] * r[:, 0] + r[:, 1] * r[:, 1]) + rz1 * rz1)
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        s, t = r[:, 0] / m + F32(0.5), r[:, 1] / m + F32(0.5)
    # m = 0 (r = (0, 0, -1), or a float32 underflow next to it): GL leaves the map undefined there; the
    # centre of the map, 1/2, stands in for the infinity or NaN of the division
    return (np.where(np.isfinite(s), s, F32(0.5)).astype(F32), np.where(np.isfinite(t), t, F32(0.5)).astype(F32))


def texture_coordinates(host: np.ndarray, obj: np.ndarray, eye: np.ndarray | None, normals: np.ndarray | None,
                        state: TexCoords) -> np.ndarray:
    """(n, 4) float32 texture coordinates of the vertices: host's (n, 4) float32, or generated from the
    object vertices obj (n, 4), the eye vertices and the eye normals (needed only by the modes that
    read them), then through the texture matrix."""
    out = host.copy()
    if "object_linear" in state.gen:
        gen = transform(state.object_planes, obj)
        for c, mode in enumerate(state.gen):
            if mode == "object_linear":
                out[:, c] = gen[:, c]
    if "eye_linear" in state.gen:
        gen = transform(state.eye_planes, eye)
        for c, mode in enumerate(state.gen):
            if mode == "eye_linear":
                out[:, c] = gen[:, c]
    if state.uses_normals:
        s, t = sphere_map(eye, normals)
        for c, g in ((0, s), (1, t)):
            if state.gen[c] == "sphere_map":
                out[:, c] = g
    if not np.array_equal(state.matrix, np.eye(4, dtype=F32)):  # the identity changes nothing: skip its work
        out = transform(state.matrix, out)
    return out
