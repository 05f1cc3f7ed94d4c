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
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from archsim.core.stats import WorkRecord, counter


@dataclass
class ReorganizerWork(WorkRecord):
    primitives: int = counter("primitives", "primitives (begin/end pairs and vertex-array draws) received")
    vertices: int = counter("vertices", "vertices received")
    vertices_ignored: int = counter("vertices", "vertices of incomplete primitives, ignored as OpenGL does")
    triangles: int = counter("triangles", "triangles assembled")
    culled: int = counter("triangles", "triangles removed by face culling")


def assemble(primitive: str, n: int) -> tuple[np.ndarray, np.ndarray, int]:
    """Triangles (m, 3) of vertex indices, their provoking vertices (m,), and the ignored vertex count."""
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
