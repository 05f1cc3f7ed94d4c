"""The Vertex Reorganizer: vertices into triangles, and face culling.

What is modeled (pstech/11, pstech/13): the unit between the Geometry Engine and the Poly Engine that
groups a primitive's vertices into triangles (the VGX "tmesh" is a triangle strip) and hands them on.
Vertex order and the provoking vertex (whose colour a flat-shaded triangle takes) follow the OpenGL
1.1 specification, section 2.6.1 and table 2.2:

| primitive      | triangle k of the primitive (0-based vertex indices) | provoking vertex |
|----------------|-------------------------------------------------------|------------------|
| triangles      | (3k, 3k+1, 3k+2)                                      | 3k+2             |
| triangle_strip | (k, k+1, k+2) for even k, (k+1, k, k+2) for odd k      | k+2              |
| triangle_fan   | (0, k+1, k+2)                                         | k+2              |
| quads          | quad q = 4q..4q+3 as (4q, 4q+1, 4q+2), (4q, 4q+2, 4q+3) | 4q+3             |
| quad_strip     | quad q as (2q, 2q+1, 2q+3), (2q, 2q+3, 2q+2)           | 2q+3             |
| polygon        | (0, k+1, k+2) (a convex polygon as a fan)             | 0                |

OpenGL ignores the vertices of an incomplete primitive (a triangle list of 7 vertices draws 2
triangles); so does this unit, and it counts them. Face culling uses the sign of the triangle's
doubled area in snapped window coordinates, an exact integer.

process takes the Geometry Engine's batch of one draw call (its clipped triangles over snapped
vertices) and a frozen snapshot of the state the reorganizer reads, culls, picks each corner's colour
(the vertex's or, flat shaded, the provoking vertex's; front or back by the triangle's facing), and
returns the triangles the Poly Engine sets up, with its work record.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from archsim.core.stats import WorkRecord, counter

if TYPE_CHECKING:
    from archsim.units.geometry_engine import WindowBatch


@dataclass
class ReorganizerWork(WorkRecord):
    primitives: int = counter("primitives", "primitives (begin/end pairs and vertex-array draws) received")
    vertices: int = counter("vertices", "vertices received")
    vertices_ignored: int = counter("vertices", "vertices of incomplete primitives, ignored as OpenGL does")
    triangles: int = counter("triangles", "triangles assembled")
    culled: int = counter("triangles", "triangles removed by face culling")


@functools.lru_cache(maxsize=256)
def assemble(primitive: str, n: int) -> tuple[np.ndarray, np.ndarray, int]:
    """Triangles (m, 3) of vertex indices, their provoking vertices (m,), and the ignored vertex count.
    Cached (a program's draw calls repeat a few sizes), so the arrays are shared: read them only."""
    if primitive == "triangles":
        m = n // 3
        base = 3 * np.arange(m)
        tris = np.stack([base, base + 1, base + 2], axis=1)
        return tris, base + 2, n - 3 * m
    if primitive == "triangle_strip":
        m = max(n - 2, 0)
        k = np.arange(m)
        odd = (k & 1) == 1
        tris = np.stack([np.where(odd, k + 1, k), np.where(odd, k, k + 1), k + 2], axis=1)
        return tris, k + 2, n if n < 3 else 0
    if primitive in ("triangle_fan", "polygon"):
        m = max(n - 2, 0)
        k = np.arange(m)
        tris = np.stack([np.zeros(m, np.int64), k + 1, k + 2], axis=1)
        provoking = k + 2 if primitive == "triangle_fan" else np.zeros(m, np.int64)
        return tris, provoking, n if n < 3 else 0
    if primitive == "quads":
        q = 4 * np.arange(n // 4)
        tris = np.stack([np.stack([q, q + 1, q + 2], 1), np.stack([q, q + 2, q + 3], 1)], axis=1).reshape(-1, 3)
        return tris, np.repeat(q + 3, 2), n - 4 * (n // 4)
    if primitive == "quad_strip":
        nq = max((n - 2) // 2, 0)
        q = 2 * np.arange(nq)
        tris = np.stack([np.stack([q, q + 1, q + 3], 1), np.stack([q, q + 3, q + 2], 1)], axis=1).reshape(-1, 3)
        used = 2 * nq + 2 if nq else 0
        return tris, np.repeat(q + 3, 2), n - used
    raise ValueError(f"unknown primitive {primitive!r}")


def signed_area2(X: np.ndarray, Y: np.ndarray) -> np.ndarray:
    """Twice the signed area of triangles (m, 3) in snapped window units; > 0 counter-clockwise.

    Headroom: |X|, |Y| < 2**17 (the geometry engine's output bound), so each product < 2**35.
    """
    return (X[:, 1] - X[:, 0]) * (Y[:, 2] - Y[:, 0]) - (X[:, 2] - X[:, 0]) * (Y[:, 1] - Y[:, 0])


def cull(area2: np.ndarray, front_face: str, cull_enabled: bool, cull_face: str) -> tuple[np.ndarray, np.ndarray]:
    """(keep, front_facing) for triangles with the given signed doubled areas (OpenGL 1.1 section 2.13.1, 3.5.1)."""
    front = area2 > 0 if front_face == "ccw" else area2 < 0
    if not cull_enabled:
        return np.ones(area2.shape, bool), front
    if cull_face == "front_and_back":
        return np.zeros(area2.shape, bool), front
    return (~front if cull_face == "front" else front), front


@dataclass(frozen=True)
class ReorganizerState:
    """What the reorganizer reads of the GL state in one draw call."""

    front_face: str = "ccw"
    cull: bool = False  # GL_CULL_FACE
    cull_face: str = "back"


@dataclass
class Triangles:
    """Triangles for the Poly Engine: snapped corners, corner values and where each left the reorganizer."""

    X: np.ndarray  # (m, 3) int64 subpixel units
    Y: np.ndarray  # (m, 3)
    V: np.ndarray  # (m, 3, 5) int64 corner values: z, r, g, b, a
    vertex: np.ndarray  # (m,) the vertex sent that completes each (nondecreasing), for the timing model
    frac_bits: np.ndarray  # (5,) int64: each value's bits below its output LSB (z none, colours the batch's)
    F: np.ndarray | None = None  # (m, 3, 8) float32 corners x, y', z, 1/w, r, g, b, a (WindowBatch.position32)
    flat: bool = False  # the colours are each triangle's provoking vertex's (flat shading)
    T: np.ndarray | None = None  # texturing on: (m, 3, 4) float32 corner texture coordinates s, t, r, q
    W: np.ndarray | None = None  # texturing on: (m, 3) float32 corner clip w

    @property
    def n(self) -> int:
        return int(self.X.shape[0])


def process(batch: WindowBatch, state: ReorganizerState) -> tuple[Triangles, ReorganizerWork]:
    """One draw call's triangles through the reorganizer: counted, culled, corner values chosen."""
    work = ReorganizerWork(primitives=batch.primitives, vertices=batch.sent, vertices_ignored=batch.ignored,
                           triangles=batch.assembled)
    tris, src = batch.triangles, batch.source
    frac = np.array([0] + [batch.colour_frac_bits] * 4, np.int64)
    if len(tris) == 0:
        empty = np.zeros((0, 3), np.int64)
        return Triangles(empty, empty, np.zeros((0, 3, 5), np.int64), np.zeros(0, np.int64), frac), work
    TX, TY = batch.X[tris], batch.Y[tris]
    keep, front_facing = cull(signed_area2(TX, TY), state.front_face, state.cull, state.cull_face)
    work.culled = int(np.count_nonzero(~keep))
    if work.culled:
        tris, src, front_facing, TX, TY = tris[keep], src[keep], front_facing[keep], TX[keep], TY[keep]
    V = np.empty(tris.shape + (5,), np.int64)
    V[:, :, 0] = batch.Z[tris]
    # flat: the provoking vertex's colour, per primitive triangle; smooth: each corner's own
    corner = (lambda c: c[src][:, None, :]) if batch.flat else (lambda c: c[tris])  # noqa: E731
    V[:, :, 1:] = corner(batch.front)
    if batch.back is not None:
        V[:, :, 1:] = np.where(front_facing[:, None, None], V[:, :, 1:], corner(batch.back))
    F = None
    if batch.position32 is not None:  # the same corners and faces in float32, for llvmpipe's setup
        F = np.empty(tris.shape + (8,), np.float32)
        F[:, :, :4] = batch.position32[tris]
        F[:, :, 4:] = corner(batch.front32)
        if batch.back32 is not None:
            F[:, :, 4:] = np.where(front_facing[:, None, None], F[:, :, 4:], corner(batch.back32))
    T = W = None
    if batch.texcoord32 is not None:  # texture coordinates are per vertex, flat shading or not
        T, W = batch.texcoord32[tris], batch.w32[tris]
    return Triangles(TX, TY, V, batch.last[src], frac, F, batch.flat, T, W), work
