"""Ground truth for antialiasing: the filtered image a scene should give, in float64, unsnapped.

archsim draws a scene as the VGX did: float32 transforms, vertices snapped to an 8x8 sub-pixel grid,
colours in 8 bits, and each accumulation pass point-samples the scene once per pixel. The error of
an antialiased image is its distance from the scene's true filtered image, which this module
computes independently of every unit of the machine:

- screen_triangles(scene, size): the scene's triangles in window coordinates, transformed in
  float64 as archsim draws them with no sub-pixel offset (projection window(frustum), identity
  modelview, viewport 0, 0, size, size, depth range [0, 1]), clipped in homogeneous coordinates
  against the near and far planes (Sutherland-Hodgman, float64, the clipped polygon fanned), never
  snapped. The x and y planes are not clipped: a Gaussian's support reaches past the window, and the
  raster kernels below only ever visit the cells they need.
- exact(tris, size, filter): the exact filtered image of triangles that do not overlap on the screen
  (the checkerboard, the edge scene): the area of each triangle in each cell, by Sutherland-Hodgman
  against the cell's 4 sides and the shoelace formula. For the box filter the cells are the pixels;
  for the Gaussian the 2 radius square around each pixel centre is divided into cells of 1/cells
  pixel, each cell's covered area weighted by the Gaussian at the cell's centre (weights normalised
  so that a constant image gives itself). The background fills what no triangle covers. Overlapping
  triangles make that sum wrong; a pixel whose coverage sums to more than 1 + 1e-9 proves an overlap
  and raises OverlapError (a ValueError). The test is necessary, not sufficient: two triangles that
  overlap only inside pixels they leave partly uncovered pass it, so a scene that may overlap is
  sampled() instead (reference_for decides by the test; the scenes it is used on either overlap
  throughout, as polygons() does, or not at all).
- sampled(tris, size, filter, per_axis, seed): a point-sampled reference for any scene (overlaps,
  the depth test, intersecting polygons): per pixel per_axis x per_axis stratified jittered samples
  over the filter's support, each weighted by the filter, visibility by a float64 z-buffer (depth
  test "less", as archsim's) or in painter's order (later triangles win) when the depth test is off.
- reference_for(scene, size, filter): exact() when the scene's screen triangles do not overlap,
  else sampled() with 64 x 64 samples a pixel.

How many samples sampled() needs. The errors measured against it are those of archsim's images,
up to 256 samples a pixel (the largest accumulation the error study runs) of a jittered pattern: the pixel
divided into k x k strata (n = k**2 samples), one uniform sample in each. At a straight edge only
the strata the edge crosses are uncertain, about c k of them (c = |cos| + |sin| of the edge's angle,
4 / pi on average, sqrt 2 at most), each a Bernoulli variable of variance at most 1/4 (1/6
on average over where the edge cuts the stratum), weighted 1 / k**2. The coverage's rms error is
then sqrt(c k / 6) / k**2 = sqrt(c / 6) n**-0.75: for archsim's n = 256, 0.46 * 256**-0.75 = 0.0072
of full scale, 1.8 of the 255 levels (measured with archsim's own jittered patterns, sampled
exactly: 1.2 to 1.6 levels on random edges at 64 x 64); for this reference's 64 x 64 = 4096
samples, 0.46 * 4096**-0.75 = 0.00090, 0.23 levels (measured against exact() on 6 random edges:
0.15 to 0.21 levels), 8 times smaller (4096 / 256 = 16 times the samples, 16**0.75 = 8) and below
the 0.29-level rms of rounding to 8 bits that every archsim image has anyway. The two
errors are independent (the reference's samples are jittered per pixel by a hash of the seed, the
pixel and the sample, not by archsim's pattern), so they add in quadrature: the reference inflates
an rms error measured at n = 256 by sqrt(1 + 1/64) - 1 = 0.8%, and by less at every smaller n.
(The Gaussian's samples spread over its 3 x 3 pixel support and are weighted unevenly, which costs
both archsim's image and the reference alike, so the ratio holds.)

Conventions. Images are (size, size, 3) float64 in [0, 1], row 0 the BOTTOM row (y up), x to the
right: pixel [j, i] is the window square [i, i + 1] x [j, j + 1] with its centre at (i + 0.5,
j + 0.5), where archsim's rasteriser samples. That is the order of archsim's framebuffer arrays and
of the frames Machine.run hands to on_frame (archsim.memory.framebuffer: rows bottom to top, as OpenGL
numbers them); outputs.write_png flips the rows to write a PNG top row first, so compare against
arrays, or flip a read_png image back (read_png already does). Colours are the scene's float64
colours clamped to [0, 1], not rounded to 8 bits: the rounding archsim does is part of its error.

Reference.edge marks the pixels whose filtered value mixes colours (a pixel square, or for the
Gaussian any part of its support, partly covered or covered by more than one colour): where
antialiasing has work to do. Reference.key is a stable hash of the inputs (the scene's arrays, the
size and the filter's parameters, and the method's), for caching by others.

Every kernel is an archsim.core.jit kernel, float64 throughout. exact()'s cost grows with what is drawn
(each triangle visits the cells of its own bounding box), not with the screen; sampled() also
makes its per_axis**2 samples in every pixel (about 1.5 s for 256 x 256 pixels at 64 x 64).
"""

from __future__ import annotations

import functools
import hashlib
import json
import math
from dataclasses import dataclass

import numpy as np

from archsim.generators.filters import RADIUS, SIGMA
from archsim.core.jit import helper, kernel

REFERENCE_VERSION = "1"  # part of every key: change it when a method's results change
AREA_TOL = 1e-9  # pixel areas below this are no coverage, above 1 - this full coverage
OVERLAP_TOL = 1e-9  # a pixel's summed coverage above 1 + this proves overlapping triangles
SAMPLED_PER_AXIS = 64  # reference_for's sampled() reference: 64 x 64 samples a pixel (module docstring)
GAUSSIAN_CELLS = 16  # exact() Gaussian: cells per pixel along each axis (1/16 pixel cells; see exact())
FILTER_NAMES = ("box", "gaussian")


class OverlapError(ValueError):
    """exact() was given triangles that overlap on the screen; use sampled()."""


@dataclass(frozen=True)
class ScreenTriangles:
    """A scene's triangles in window coordinates (float64, unsnapped), as exact() and sampled() take them."""

    xy: np.ndarray  # (m, 3, 2) float64 window x, y in pixels
    z: np.ndarray  # (m, 3) float64 window depth, [0, 1]
    colour: np.ndarray  # (m, 3) float64 flat colour, 0..1
    background: np.ndarray  # (3,) float64 the clear colour
    depth_test: bool

    @property
    def count(self) -> int:
        return int(self.xy.shape[0])


@dataclass(frozen=True)
class Reference:
    """A ground-truth image (see the module docstring for the conventions)."""

    image: np.ndarray  # (size, size, 3) float64 in [0, 1], row 0 the bottom row
    edge: np.ndarray  # (size, size) bool: pixels that mix colours (partial coverage or mixed samples)
    method: str  # "exact" or "sampled"
    samples: int  # per pixel: sampled()'s samples, exact()'s cells (1 for the box: one exact area)
    key: str  # a stable hash of the inputs, for caching


# ------------------------------------------------------------------------------ screen triangles


def projection(frustum) -> np.ndarray:
    """window(l, r, b, t, n, f) of appendix A (glFrustum) in float64: the matrix M, clip = M eye."""
    l, r, b, t, n, f = (float(v) for v in frustum)
    return np.array([[2.0 * n / (r - l), 0.0, (r + l) / (r - l), 0.0],
                     [0.0, 2.0 * n / (t - b), (t + b) / (t - b), 0.0],
                     [0.0, 0.0, -(f + n) / (f - n), -2.0 * f * n / (f - n)],
                     [0.0, 0.0, -1.0, 0.0]])


def _clip_polygon(poly: np.ndarray) -> np.ndarray:
    """Sutherland-Hodgman of a (k, 4) clip-coordinate polygon against -w <= z (near), then z <= w
    (far); the new vertex lies exactly on the plane (its z set to -w or w)."""
    for sign in (1.0, -1.0):  # near: w + z >= 0; far: w - z >= 0
        if len(poly) == 0:
            break
        d = poly[:, 3] + sign * poly[:, 2]
        out = []
        for i in range(len(poly)):
            j = (i + 1) % len(poly)
            if d[i] >= 0:
                out.append(poly[i])
            if (d[i] >= 0) != (d[j] >= 0):
                t = d[i] / (d[i] - d[j])
                p = poly[i] + t * (poly[j] - poly[i])
                p[2] = -sign * p[3]
                out.append(p)
        poly = np.array(out).reshape(-1, 4)
    return poly


def screen_triangles(scene, size: int) -> ScreenTriangles:
    """The scene's triangles as archsim draws them with no sub-pixel offset, in float64 (module docstring).

    Each triangle takes the colour of its provoking vertex (the last, OpenGL's rule for triangles;
    the scenes give all of a polygon's vertices one colour anyway), clamped to [0, 1]. Triangles
    that cross the near or far plane are clipped and the piece fanned from its first vertex; those
    wholly outside one of them are dropped, as are pieces with a vertex at w <= 0 (their plane passes
    through the eye: no area on the screen).
    """
    size = int(size)
    if size < 1:
        raise ValueError(f"size must be at least 1, got {size}")
    vertex = np.asarray(scene.vertex, dtype=np.float64)
    idx = np.asarray(scene.indices, dtype=np.int64).reshape(-1, 3)
    eye = np.concatenate([vertex, np.ones((len(vertex), 1))], axis=1)
    clip = eye @ projection(scene.frustum).T  # float64; the order of the sums does not matter here
    colour = np.clip(np.asarray(scene.color, dtype=np.float64)[idx[:, 2]], 0.0, 1.0)
    c = clip[idx]  # (m, 3, 4)
    dn, df = c[..., 3] + c[..., 2], c[..., 3] - c[..., 2]
    inside = (dn >= 0).all(axis=1) & (df >= 0).all(axis=1) & (c[..., 3] > 0).all(axis=1)
    outside = (dn < 0).all(axis=1) | (df < 0).all(axis=1)
    polys = [c[k] for k in range(len(idx))]
    pieces, piece_colour = [c[inside]], [colour[inside]]
    for k in np.flatnonzero(~inside & ~outside):
        p = _clip_polygon(polys[k].copy())
        if len(p) < 3 or not (p[:, 3] > 0).all():
            continue
        fan = np.stack([np.stack([p[0], p[q], p[q + 1]]) for q in range(1, len(p) - 1)])
        pieces.append(fan)
        piece_colour.append(np.repeat(colour[k:k + 1], len(fan), axis=0))
    c = np.concatenate(pieces, axis=0).reshape(-1, 3, 4)
    ndc = c[..., :3] / c[..., 3:4]
    half = size / 2.0  # viewport 0, 0, size, size: x_w = x_d * size/2 + size/2
    xy = ndc[..., :2] * half + half
    z = ndc[..., 2] * 0.5 + 0.5  # depth range [0, 1]
    background = np.clip(np.asarray(scene.clear_color[:3], dtype=np.float64), 0.0, 1.0)
    return ScreenTriangles(np.ascontiguousarray(xy), np.ascontiguousarray(z),
                           np.ascontiguousarray(np.concatenate(piece_colour, axis=0).reshape(-1, 3)),
                           background, bool(scene.depth_test))


# ------------------------------------------------------------------------------ keys


def _digest(parts: dict, arrays: dict) -> str:
    """sha256 of the parameters (as sorted repr) and the arrays (dtype, shape, little-endian bytes)."""
    h = hashlib.sha256(f"archsim-reference-{REFERENCE_VERSION}".encode())
    h.update(repr(sorted(parts.items())).encode())
    for name in sorted(arrays):
        a = np.ascontiguousarray(arrays[name])
        a = a.astype(a.dtype.newbyteorder("<"), copy=False)
        h.update(f"{name}:{a.dtype.str}:{a.shape}".encode())
        h.update(a.tobytes())
    return h.hexdigest()[:32]


def _filter_parts(filter: str, sigma: float, radius: float) -> dict:
    if filter == "box":
        return {"filter": "box"}
    return {"filter": filter, "sigma": float(sigma), "radius": float(radius)}


def reference_key(scene, size: int, filter: str = "box", sigma: float = SIGMA, radius: float = RADIUS) -> str:
    """The key reference_for(scene, size, filter, sigma, radius) gives its Reference, computed without
    drawing anything: a hash of the scene's arrays (vertices, colours, indices), frustum, clear colour
    and depth test, the size and the filter's parameters (sigma and radius only for the Gaussian)."""
    _check_filter(filter, sigma, radius)
    parts = {"size": int(size), "frustum": tuple(float(v) for v in scene.frustum),
             "clear": tuple(float(v) for v in scene.clear_color), "depth_test": bool(scene.depth_test),
             "sampled_per_axis": SAMPLED_PER_AXIS, "cells": GAUSSIAN_CELLS, **_filter_parts(filter, sigma, radius)}
    return _digest(parts, {"vertex": np.asarray(scene.vertex, np.float64), "color": np.asarray(scene.color, np.float64),
                           "indices": np.asarray(scene.indices, np.int64)})


def _tris_key(tris: ScreenTriangles, parts: dict) -> str:
    return _digest({**parts, "depth_test": tris.depth_test},
                   {"xy": tris.xy, "z": tris.z, "colour": tris.colour, "background": tris.background})


# ------------------------------------------------------------------------------ exact areas


@helper
def _cell_area(tx, ty, x0, y0, x1, y1, px, py, qx, qy):
    """Area of the triangle (tx, ty) (3 vertices) inside the cell [x0, x1] x [y0, y1].

    Sutherland-Hodgman against the cell's 4 sides, ping-ponging between the scratch arrays (px, py)
    and (qx, qy) (8 entries each: a triangle cut by 4 lines has at most 7 vertices), then the shoelace
    formula on coordinates relative to the cell's corner (x0, y0), so that the products are of
    numbers no larger than the cell and the area is accurate to rounding of the cell's own size.
    """
    n = 3
    for k in range(3):
        px[k] = tx[k] - x0
        py[k] = ty[k] - y0
    w, h = x1 - x0, y1 - y0
    for side in range(4):
        m = 0
        for i in range(n):
            j = i + 1
            if j == n:
                j = 0
            # signed distance inside the side: x >= 0, x <= w, y >= 0, y <= h
            if side == 0:
                di, dj = px[i], px[j]
            elif side == 1:
                di, dj = w - px[i], w - px[j]
            elif side == 2:
                di, dj = py[i], py[j]
            else:
                di, dj = h - py[i], h - py[j]
            if di >= 0.0:
                qx[m] = px[i]
                qy[m] = py[i]
                m += 1
            if (di >= 0.0) != (dj >= 0.0):
                t = di / (di - dj)
                qx[m] = px[i] + t * (px[j] - px[i])
                qy[m] = py[i] + t * (py[j] - py[i])
                if side == 0:  # the new vertex lies on the side exactly
                    qx[m] = 0.0
                elif side == 1:
                    qx[m] = w
                elif side == 2:
                    qy[m] = 0.0
                else:
                    qy[m] = h
                m += 1
        for i in range(m):
            px[i] = qx[i]
            py[i] = qy[i]
        n = m
        if n < 3:
            return 0.0
    s = 0.0
    for i in range(n):
        j = i + 1
        if j == n:
            j = 0
        s += px[i] * py[j] - px[j] * py[i]
    return abs(s) * 0.5


@helper
def _corner_class(tx, ty, sgn, x0, y0, x1, y1):
    """1 when the square [x0, x1] x [y0, y1] lies inside the triangle (its 4 corners on the inner
    side of all 3 edges, closed), -1 when it lies outside one edge (all 4 corners on its outer side,
    closed), else 0. sgn is the sign of the triangle's doubled area (its winding)."""
    full = True
    for k in range(3):
        k2 = k + 1
        if k2 == 3:
            k2 = 0
        ex, ey = tx[k2] - tx[k], ty[k2] - ty[k]
        e00 = sgn * (ex * (y0 - ty[k]) - ey * (x0 - tx[k]))
        e10 = sgn * (ex * (y0 - ty[k]) - ey * (x1 - tx[k]))
        e01 = sgn * (ex * (y1 - ty[k]) - ey * (x0 - tx[k]))
        e11 = sgn * (ex * (y1 - ty[k]) - ey * (x1 - tx[k]))
        if e00 <= 0.0 and e10 <= 0.0 and e01 <= 0.0 and e11 <= 0.0:
            return -1
        if e00 < 0.0 or e10 < 0.0 or e01 < 0.0 or e11 < 0.0:
            full = False
    if full:
        return 1
    return 0


@kernel
def _box_kernel(xy, colour, ox, oy, nx, ny, tol):
    """Exact coverage of unit cells [ox + i, ox + i + 1] x [oy + j, oy + j + 1], i < nx, j < ny.

    Returns cov (ny, nx) the summed covered area, col (ny, nx, 3) the summed area times colour,
    first (ny, nx) the first triangle covering more than tol of the cell (-1: none) and mixed (ny, nx)
    whether a later one of another colour covers more than tol too. Each triangle visits only the
    cells of its bounding box; cells wholly inside or outside it are decided from their corners.
    """
    m = xy.shape[0]
    cov = np.zeros((ny, nx))
    col = np.zeros((ny, nx, 3))
    first = np.full((ny, nx), -1, dtype=np.int64)
    mixed = np.zeros((ny, nx), dtype=np.bool_)
    tx, ty = np.empty(3), np.empty(3)
    px, py, qx, qy = np.empty(8), np.empty(8), np.empty(8), np.empty(8)
    for t in range(m):
        for k in range(3):
            tx[k] = xy[t, k, 0]
            ty[k] = xy[t, k, 1]
        area2 = (tx[1] - tx[0]) * (ty[2] - ty[0]) - (tx[2] - tx[0]) * (ty[1] - ty[0])
        if area2 == 0.0:
            continue
        sgn = 1.0 if area2 > 0.0 else -1.0
        i0 = max(int(math.floor(min(tx[0], tx[1], tx[2]) - ox)), 0)
        i1 = min(int(math.ceil(max(tx[0], tx[1], tx[2]) - ox)), nx)
        j0 = max(int(math.floor(min(ty[0], ty[1], ty[2]) - oy)), 0)
        j1 = min(int(math.ceil(max(ty[0], ty[1], ty[2]) - oy)), ny)
        for j in range(j0, j1):
            y0 = oy + j
            for i in range(i0, i1):
                x0 = ox + i
                cls = _corner_class(tx, ty, sgn, x0, y0, x0 + 1.0, y0 + 1.0)
                if cls < 0:
                    continue
                a = 1.0 if cls > 0 else _cell_area(tx, ty, x0, y0, x0 + 1.0, y0 + 1.0, px, py, qx, qy)
                if a <= 0.0:
                    continue
                cov[j, i] += a
                for c in range(3):
                    col[j, i, c] += a * colour[t, c]
                if a > tol:
                    f = first[j, i]
                    if f < 0:
                        first[j, i] = t
                    elif (colour[t, 0] != colour[f, 0] or colour[t, 1] != colour[f, 1]
                          or colour[t, 2] != colour[f, 2]):
                        mixed[j, i] = True
    return cov, col, first, mixed


@kernel
def _gauss_kernel(xy, colour, gx, gy, h, k, weights, size):
    """The Gaussian over cells: sum over cells of weight * (covered area / cell area) * colour.

    The cell grid has origin (gx, gy) (pixel 0's support corner, 0.5 - radius) and cells h = 1/k
    pixels across; pixel i's support is cells i k .. i k + N - 1 (N = len(weights)) on each axis, cell
    a of it weighted weights[a] (normalised, sum 1), so cell (cx, cy) adds to the pixels i with
    i k <= cx < i k + N. Returns out (size, size, 3), the weighted colour, and wsum (size, size), the
    weighted coverage (the background gets 1 - wsum).
    """
    m = xy.shape[0]
    N = weights.shape[0]
    nf = (size - 1) * k + N  # cells per axis
    out = np.zeros((size, size, 3))
    wsum = np.zeros((size, size))
    tx, ty = np.empty(3), np.empty(3)
    px, py, qx, qy = np.empty(8), np.empty(8), np.empty(8), np.empty(8)
    cell = h * h
    for t in range(m):
        for q in range(3):
            tx[q] = xy[t, q, 0]
            ty[q] = xy[t, q, 1]
        area2 = (tx[1] - tx[0]) * (ty[2] - ty[0]) - (tx[2] - tx[0]) * (ty[1] - ty[0])
        if area2 == 0.0:
            continue
        sgn = 1.0 if area2 > 0.0 else -1.0
        c0 = max(int(math.floor((min(tx[0], tx[1], tx[2]) - gx) / h)), 0)
        c1 = min(int(math.ceil((max(tx[0], tx[1], tx[2]) - gx) / h)), nf)
        r0 = max(int(math.floor((min(ty[0], ty[1], ty[2]) - gy) / h)), 0)
        r1 = min(int(math.ceil((max(ty[0], ty[1], ty[2]) - gy) / h)), nf)
        for cy in range(r0, r1):
            y0 = gy + cy * h
            y1 = gy + (cy + 1) * h
            jlo = max((cy - N + k) // k, 0)  # ceil((cy - N + 1) / k)
            jhi = min(cy // k, size - 1)
            for cx in range(c0, c1):
                x0 = gx + cx * h
                x1 = gx + (cx + 1) * h
                cls = _corner_class(tx, ty, sgn, x0, y0, x1, y1)
                if cls < 0:
                    continue
                a = 1.0 if cls > 0 else _cell_area(tx, ty, x0, y0, x1, y1, px, py, qx, qy) / cell
                if a <= 0.0:
                    continue
                ilo = max((cx - N + k) // k, 0)
                ihi = min(cx // k, size - 1)
                for j in range(jlo, jhi + 1):
                    wy = weights[cy - j * k] * a
                    for i in range(ilo, ihi + 1):
                        ww = wy * weights[cx - i * k]
                        wsum[j, i] += ww
                        for c in range(3):
                            out[j, i, c] += ww * colour[t, c]
    return out, wsum


def _check_filter(filter: str, sigma: float, radius: float) -> None:
    if filter not in FILTER_NAMES:
        raise ValueError(f"unknown filter {filter!r}; the references know {', '.join(FILTER_NAMES)}")
    if filter == "gaussian" and not (math.isfinite(sigma) and sigma > 0 and math.isfinite(radius) and radius > 0):
        raise ValueError(f"sigma and radius must be finite and > 0, got {sigma}, {radius}")


def _check(tris: ScreenTriangles, size: int) -> int:
    size = int(size)
    if size < 1:
        raise ValueError(f"size must be at least 1, got {size}")
    if not (np.all(np.isfinite(tris.xy)) and np.all(np.isfinite(tris.z))):
        raise ValueError("screen triangles must be finite")
    return size


def _box_image(cov, col, first, mixed, colour, bg, tol=AREA_TOL):
    """The box image of _box_kernel's sums, and its edge mask.

    A pixel of one colour (mixed False) is composed from that colour and its coverage snapped to 0
    or 1 within tol, so that a pixel inside a polygon is the polygon's colour exactly, whatever the
    rounding of the areas of the triangles that tile it; a mixed pixel is sum(area * colour) plus the
    uncovered area times the background.
    """
    own = np.where(first[..., None] >= 0, colour[np.maximum(first, 0)], bg)
    c = np.where(cov >= 1.0 - tol, 1.0, np.where(cov <= tol, 0.0, cov))[..., None]
    single = c * own + (1.0 - c) * bg
    blend = col + np.maximum(1.0 - cov, 0.0)[..., None] * bg
    image = np.where(mixed[..., None], blend, single)
    partial = (cov > tol) & (cov < 1.0 - tol) & np.any(own != bg, axis=-1)
    return np.clip(image, 0.0, 1.0), mixed | partial, own


def _support_reach(radius: float) -> int:
    """How many pixels beyond its own a pixel's Gaussian support reaches: ceil(radius - 1/2)."""
    return max(int(math.ceil(radius - 0.5 - 1e-12)), 0)


def exact(tris: ScreenTriangles, size: int, filter: str = "box", sigma: float = SIGMA, radius: float = RADIUS,
          cells: int = GAUSSIAN_CELLS) -> Reference:
    """The exact filtered image of non-overlapping triangles (module docstring); OverlapError if they overlap.

    box: each pixel the exact area-weighted mean of the colours in its square. gaussian: the 2 radius
    square around each pixel centre in cells of 1/cells pixel (2 radius cells must be a whole number),
    each cell's exact covered area weighted by gauss(cell centre - pixel centre, sigma), the weights
    normalised to sum 1 over the support (so a constant image gives itself). The overlap test and the
    edge mask come from the box coverage of the pixels (for the Gaussian, of every pixel its support
    touches, the window's border included): a Gaussian pixel is an edge pixel when any pixel square in
    its support is one, or the squares in it are not all of one colour.

    The Gaussian's cells. Weighting each cell by the Gaussian at its centre is the midpoint rule,
    whose error falls as cells**-2. Measured against cells = 64 (scratch runs: a 32-square
    checkerboard and a random edge at 64 x 64, sigma 0.5, radius 1.5): cells 8 is off by 0.16 levels
    rms over the edge pixels (0.8 at most), cells 16 by 0.034 rms (0.20 at most), cells 32 by 0.008
    (0.05). The default 16 keeps the reference's own error two orders of magnitude below the errors
    it measures (and below the 0.29-level rms of 8-bit rounding); weighting by the Gaussian's
    integral over each cell instead converges no faster.
    """
    size = _check(tris, size)
    _check_filter(filter, sigma, radius)
    colour = np.ascontiguousarray(tris.colour, dtype=np.float64)
    bg = np.asarray(tris.background, dtype=np.float64)
    r = 0 if filter == "box" else _support_reach(radius)
    cov, col, first, mixed = _box_kernel(tris.xy, colour, float(-r), float(-r), size + 2 * r, size + 2 * r, AREA_TOL)
    worst = float(cov.max()) if cov.size else 0.0
    if worst > 1.0 + OVERLAP_TOL:
        j, i = np.unravel_index(int(np.argmax(cov)), cov.shape)
        raise OverlapError(f"the triangles overlap on the screen: pixel ({i - r}, {j - r}) is covered "
                           f"{worst:.9g} times over; use sampled()")
    box_img, box_edge, _ = _box_image(cov, col, first, mixed, colour, bg)
    if filter == "box":
        parts = {"method": "exact", "size": size, **_filter_parts(filter, sigma, radius)}
        return Reference(box_img, box_edge, "exact", 1, _tris_key(tris, parts))
    cells = int(cells)
    n_support = 2.0 * radius * cells
    N = int(round(n_support))
    if cells < 1 or abs(n_support - N) > 1e-9 or N < 1:
        raise ValueError(f"the Gaussian's support, 2 radius = {2 * radius} pixels, must be a whole number of "
                         f"cells of 1/cells pixel (cells = {cells})")
    h = 1.0 / cells
    offsets = -radius + (np.arange(N) + 0.5) * h  # cell centres from the pixel centre
    w = np.exp(-offsets**2 / (2.0 * sigma * sigma))
    w = w / w.sum()  # separable: w[a] w[b] sums to 1 over the support
    out, wsum = _gauss_kernel(tris.xy, colour, 0.5 - radius, 0.5 - radius, h, cells, w, size)
    image = np.clip(out + np.maximum(1.0 - wsum, 0.0)[..., None] * bg, 0.0, 1.0)
    # edge: any pixel square in the support an edge, or the squares' (uniform) colours differ
    plain = np.where(box_edge[..., None], np.nan, box_img)  # NaN never equals: edges count as different
    edge = np.zeros((size, size), dtype=bool)
    centre = plain[r:r + size, r:r + size]
    for dj in range(-r, r + 1):
        for di in range(-r, r + 1):
            other = plain[r + dj:r + dj + size, r + di:r + di + size]
            edge |= ~np.all(other == centre, axis=-1)
    parts = {"method": "exact", "size": size, "cells": cells, **_filter_parts(filter, sigma, radius)}
    return Reference(image, edge, "exact", N * N, _tris_key(tris, parts))


# ------------------------------------------------------------------------------ point samples


@helper
def _mul32(x, m):
    """(x * m) mod 2**32 for 0 <= x, m < 2**32, in pieces whose products stay below 2**49 (no int64
    overflow in numba, the same integers in Python)."""
    return (x * (m & 0xFFFF) + (((x * (m >> 16)) & 0xFFFF) << 16)) & 0xFFFFFFFF


@helper
def _hash32(x):
    """Chris Wellons' lowbias32 integer hash of x mod 2**32: a uniform 32-bit value."""
    x = x & 0xFFFFFFFF
    x = x ^ (x >> 16)
    x = _mul32(x, 0x7FEB352D)
    x = x ^ (x >> 15)
    x = _mul32(x, 0x846CA68B)
    x = x ^ (x >> 16)
    return x


@kernel
def _sample_kernel(xy, z, colour, bg, size, p, half, sigma, gaussian, depth_test, seed):
    """sampled()'s image and edge mask, pixel by pixel, each with its own samples and z-buffer.

    Pixel (i, j)'s samples: the support square [i + 1/2 - half, i + 1/2 + half] x [...] (half = 1/2
    for the box, the radius for the Gaussian) in p x p strata, one point in each at a jitter hashed
    from (seed, pixel, stratum): 16 bits per axis, 1/65536 of a stratum. A pixel's samples and
    z-buffer fit in the cache; the triangles it visits are those of its row whose bounding box meets
    its support. A support square wholly inside a triangle takes it for every sample without the
    edge tests, one wholly outside an edge is skipped. Inside is closed (edge functions >= 0 for the
    triangle's winding); depth is the plane through the 3 vertices' window z, tested "less" against
    a z-buffer cleared to 1 when depth_test, else later triangles overwrite.
    """
    m = xy.shape[0]
    ns = p * p
    image = np.zeros((size, size, 3))
    edge = np.zeros((size, size), dtype=np.bool_)
    step = 2.0 * half / p
    two_s2 = 2.0 * sigma * sigma
    xmin, xmax = np.empty(m), np.empty(m)
    ymin, ymax = np.empty(m), np.empty(m)
    area2 = np.empty(m)
    for t in range(m):
        xmin[t] = min(xy[t, 0, 0], xy[t, 1, 0], xy[t, 2, 0])
        xmax[t] = max(xy[t, 0, 0], xy[t, 1, 0], xy[t, 2, 0])
        ymin[t] = min(xy[t, 0, 1], xy[t, 1, 1], xy[t, 2, 1])
        ymax[t] = max(xy[t, 0, 1], xy[t, 1, 1], xy[t, 2, 1])
        area2[t] = ((xy[t, 1, 0] - xy[t, 0, 0]) * (xy[t, 2, 1] - xy[t, 0, 1])
                    - (xy[t, 2, 0] - xy[t, 0, 0]) * (xy[t, 1, 1] - xy[t, 0, 1]))
    row = np.empty(m, dtype=np.int64)  # the triangles of the current row, in drawing order
    sx, sy = np.empty(ns), np.empty(ns)
    ids = np.empty(ns, dtype=np.int64)
    zb = np.empty(ns)
    tx, ty = np.empty(3), np.empty(3)
    base = _hash32(seed)
    for j in range(size):
        ylo = j + 0.5 - half
        yhi = j + 0.5 + half
        nrow = 0
        for t in range(m):
            if ymax[t] >= ylo and ymin[t] <= yhi and area2[t] != 0.0:
                row[nrow] = t
                nrow += 1
        for i in range(size):
            xlo = i + 0.5 - half
            xhi = i + 0.5 + half
            hp = _hash32(base ^ (j * size + i))
            s = 0
            for b in range(p):
                for a in range(p):
                    r = _hash32(hp ^ s)
                    sx[s] = xlo + (a + (r & 0xFFFF) * (1.0 / 65536.0)) * step
                    sy[s] = ylo + (b + (r >> 16) * (1.0 / 65536.0)) * step
                    ids[s] = -1
                    zb[s] = 1.0
                    s += 1
            for q in range(nrow):
                t = row[q]
                if xmax[t] < xlo or xmin[t] > xhi:
                    continue
                for k in range(3):
                    tx[k] = xy[t, k, 0]
                    ty[k] = xy[t, k, 1]
                sgn = 1.0 if area2[t] > 0.0 else -1.0
                cls = _corner_class(tx, ty, sgn, xlo, ylo, xhi, yhi)
                if cls < 0:
                    continue
                if cls > 0 and not depth_test:
                    for s in range(ns):
                        ids[s] = t
                    continue
                for s in range(ns):
                    x = sx[s]
                    y = sy[s]
                    # barycentric weights: wa opposite vertex 0, and so on, each with the winding's sign
                    wa = (tx[2] - tx[1]) * (y - ty[1]) - (ty[2] - ty[1]) * (x - tx[1])
                    wb = (tx[0] - tx[2]) * (y - ty[2]) - (ty[0] - ty[2]) * (x - tx[2])
                    wc = (tx[1] - tx[0]) * (y - ty[0]) - (ty[1] - ty[0]) * (x - tx[0])
                    if cls == 0 and (sgn * wa < 0.0 or sgn * wb < 0.0 or sgn * wc < 0.0):
                        continue
                    if depth_test:
                        zs = (wa * z[t, 0] + wb * z[t, 1] + wc * z[t, 2]) / area2[t]
                        if zs < zb[s]:
                            zb[s] = zs
                            ids[s] = t
                    else:
                        ids[s] = t
            acc0 = 0.0
            acc1 = 0.0
            acc2 = 0.0
            wsum = 0.0
            mixed = False
            t = ids[0]
            f0, f1, f2 = bg[0], bg[1], bg[2]
            if t >= 0:
                f0, f1, f2 = colour[t, 0], colour[t, 1], colour[t, 2]
            for s in range(ns):
                w = 1.0
                if gaussian:
                    dx = sx[s] - (i + 0.5)
                    dy = sy[s] - (j + 0.5)
                    w = math.exp(-(dx * dx + dy * dy) / two_s2)
                t = ids[s]
                if t >= 0:
                    c0, c1, c2 = colour[t, 0], colour[t, 1], colour[t, 2]
                else:
                    c0, c1, c2 = bg[0], bg[1], bg[2]
                if c0 != f0 or c1 != f1 or c2 != f2:
                    mixed = True
                acc0 += w * c0
                acc1 += w * c1
                acc2 += w * c2
                wsum += w
            edge[j, i] = mixed
            if mixed:
                image[j, i, 0] = acc0 / wsum
                image[j, i, 1] = acc1 / wsum
                image[j, i, 2] = acc2 / wsum
            else:  # one colour: exactly it
                image[j, i, 0] = f0
                image[j, i, 1] = f1
                image[j, i, 2] = f2
    return image, edge


def sampled(tris: ScreenTriangles, size: int, filter: str = "box", sigma: float = SIGMA, radius: float = RADIUS,
            per_axis: int = SAMPLED_PER_AXIS, seed: int = 0) -> Reference:
    """A point-sampled float64 reference for any scene (module docstring: why 64 x 64 is enough).

    Per pixel per_axis x per_axis stratified jittered samples over the filter's support (box: the
    pixel square; gaussian: the 2 radius square around the centre), weighted equally (box) or by
    gauss(offset, sigma) (Gaussian), normalised by the pixel's own sum of weights; visibility by a
    float64 z-buffer (depth test "less", cleared to 1) when tris.depth_test, else painter's order.
    A pixel is an edge pixel when its samples are not all one colour. Deterministic in seed.
    """
    size = _check(tris, size)
    _check_filter(filter, sigma, radius)
    per_axis = int(per_axis)
    if per_axis < 1:
        raise ValueError(f"per_axis must be at least 1, got {per_axis}")
    if int(seed) < 0:
        raise ValueError(f"seed must be >= 0, got {seed}")
    half = 0.5 if filter == "box" else float(radius)
    image, edge = _sample_kernel(tris.xy, np.ascontiguousarray(tris.z, dtype=np.float64),
                                 np.ascontiguousarray(tris.colour, dtype=np.float64),
                                 np.asarray(tris.background, dtype=np.float64), size, per_axis, half,
                                 float(sigma), filter == "gaussian", bool(tris.depth_test), int(seed) & 0xFFFFFFFF)
    parts = {"method": "sampled", "size": size, "per_axis": per_axis, "seed": int(seed),
             **_filter_parts(filter, sigma, radius)}
    return Reference(np.clip(image, 0.0, 1.0), edge, "sampled", per_axis * per_axis, _tris_key(tris, parts))


# ------------------------------------------------------------------------------ the choice


def reference_for(scene, size: int, filter: str = "box", sigma: float = SIGMA, radius: float = RADIUS) -> Reference:
    """exact() when the scene's screen triangles do not overlap, else sampled() with 64 x 64 samples.

    The key is reference_key(scene, size, filter, sigma, radius): computable before any drawing.
    """
    key = reference_key(scene, size, filter, sigma, radius)
    tris = screen_triangles(scene, size)
    try:
        ref = exact(tris, size, filter, sigma, radius)
    except OverlapError:
        ref = sampled(tris, size, filter, sigma, radius, per_axis=SAMPLED_PER_AXIS, seed=0)
    return Reference(ref.image, ref.edge, ref.method, ref.samples, key)


# ------------------------------------------------------------------------------ a technique's truth

# The antialias generator's filters and the filter their ideal image has: importance sampling and the
# 3x3 convolution estimate the Gaussian, as the first way does.
FILTER_OF = {"box": "box", "gaussian": "gaussian", "importance": "gaussian", "convolution": "gaussian"}


@functools.lru_cache(maxsize=16)
def _cached(scene_name: str, scene_options: str, size: int, filter: str, sigma: float, radius: float) -> Reference:
    from archsim.generators import scenes as S

    return reference_for(S.make(scene_name, **json.loads(scene_options)), size, filter, sigma, radius)


def reference_of(technique: str, options: dict) -> Reference | None:
    """The ground truth of an `archsim generate` technique with these options, or None where there is
    none: the antialias technique's scene (checkerboard, polygons, edge) at its size, through the
    ideal filter its weights estimate (box, or the Gaussian of sigma for gaussian, importance and
    convolution); for motion blur, the moving average, depth of field, soft shadows and all at once
    the integral over what they vary (archsim.analysis.integrals, with its stated error bound); for
    texture-antialias the box-filtered textured floor (archsim.analysis.texture_reference, likewise).
    Computed once per process for the same arguments (a sweep's points share a few)."""
    if technique == "texture-antialias":
        from archsim.analysis import texture_reference

        return texture_reference.reference_for(options)
    if technique != "antialias":
        from archsim.analysis import integrals

        if technique not in integrals.TECHNIQUES:
            return None
        try:
            return integrals.reference_for(technique, options)
        except ValueError:  # a variant it cannot integrate (a motion of no extent: an empty shutter interval)
            return None
    from archsim.generators.antialias import AntialiasOptions, with_option

    o = AntialiasOptions(**options)  # the declared defaults for what the options leave out
    scene_opts = with_option({}, "squares", o.squares)
    return _cached(o.scene, json.dumps(scene_opts, sort_keys=True), o.size, FILTER_OF[o.filter], o.sigma, o.radius)
