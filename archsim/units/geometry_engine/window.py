"""The Geometry Engine's window transform and snapping: window coordinates in float32, x and y rounded
to the subpixel grid and z to the depth buffer's bits, colours to 8 bits, every rounding exact."""

from __future__ import annotations

import functools
import math

import numpy as np

from archsim.core.errors import FixedPointError
from archsim.core.fixedpoint import Rounding, round_scaled_float
from archsim.core.floats import fma32
from archsim.core.jit import kernel
from archsim.units.geometry_engine.lighting import clamp01
from archsim.units.geometry_engine.transform import F32, _TWO, transform


def _clip_array(clip) -> np.ndarray:
    c = np.asarray(clip, dtype=F32)
    if c.ndim != 2 or c.shape[1] != 4:
        raise ValueError(f"window_coordinates: expected (n, 4) clip coordinates, got shape {c.shape}")
    return c


def window_coordinates(clip, viewport, depth_range):
    """Window coordinates (xw, yw, zw), float32 (n,) each, of clip coordinates (n, 4).

    Order: xd = x / w, yd = y / w, zd = z / w (float32 divisions); per draw hx = f32(vw) / 2,
    cx = f32(vx) + hx (likewise hy, cy), hz = (f32(far) - f32(near)) / 2, cz = (f32(near) + f32(far)) / 2;
    per vertex xw = xd * hx + cx, yw = yd * hy + cy, zw = zd * hz + cz (product, then sum).
    """
    xyz = _window_rows(clip, viewport, depth_range)
    return xyz[0], xyz[1], xyz[2]


def _window_rows(clip, viewport, depth_range) -> np.ndarray:
    """window_coordinates' (xw, yw, zw) as the rows of one (3, n) float32 array."""
    c = _clip_array(clip)
    half, centre = _viewport_terms(tuple(int(v) for v in viewport), float(depth_range[0]), float(depth_range[1]))
    out = np.empty((3, c.shape[0]), F32)
    if not _window_kernel(np.ascontiguousarray(c), half, centre, out):
        raise ValueError("window_coordinates: vertices must be finite with w != 0 (clip them first)")
    return out


@functools.lru_cache(maxsize=64)
def _viewport_terms(viewport: tuple, near: float, far: float) -> tuple[np.ndarray, np.ndarray]:
    """window_coordinates' per-draw terms (hx, hy, hz) and (cx, cy, cz) as float32 arrays, kept per
    viewport and depth range, which a trace sets once a pass or once (never written)."""
    vx, vy, vw, vh = viewport
    near, far = F32(near), F32(far)
    hx, hy = F32(vw) / _TWO, F32(vh) / _TWO
    half = np.array([hx, hy, (far - near) / _TWO])
    centre = np.array([F32(vx) + hx, F32(vy) + hy, (near + far) / _TWO])
    return half, centre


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


def window_coordinates_llvmpipe(clip, viewport, depth_range, height: int):
    """Window coordinates as Mesa's llvmpipe computes them (its draw module's viewport transform,
    draw_llvm.c generate_viewport, with the y-down viewport the state tracker gives a window-system
    framebuffer): rw = 1 / w, then xd = x * rw and xw = fma(xd, vw / 2, vx + vw / 2), and in the
    y-down frame y' = fma(yd, -vh / 2, height - vy - vh / 2), z likewise with (far - near) / 2 and
    (near + far) / 2; everything float32, the fused multiply-add rounded once (fma32). Returns
    (xw, y', zw), float32 (n,) each: y' is measured down from the window's top."""
    return tuple(llvmpipe_positions(clip, viewport, depth_range, height)[:3])


def llvmpipe_positions(clip, viewport, depth_range, height: int, clipped=None) -> np.ndarray:
    """(4, n) float32: the window coordinates of window_coordinates_llvmpipe and rw = 1 / w, the
    position llvmpipe's draw module hands its triangle setup (its w component is 1 / w).

    clipped: (n,) bool, the vertices llvmpipe's clipper made. It computes their positions in C
    instead (draw_pipe_clip.c interp): oow = 1 / w, then x * oow * scale + translate, a product, a
    product and a sum, each rounded (Mesa's x86-64 build has no fused multiply-add)."""
    c = _clip_array(clip)
    if not (np.all(np.isfinite(c)) and np.all(c[:, 3] != 0)):
        raise ValueError("window_coordinates: vertices must be finite with w != 0 (clip them first)")
    vx, vy, vw, vh = (int(v) for v in viewport)
    near, far = F32(depth_range[0]), F32(depth_range[1])
    rw = F32(1) / c[:, 3]
    hx, hy = F32(vw) / _TWO, F32(vh) / _TWO
    half = np.array([hx, -hy, (far - near) / _TWO], F32)
    centre = np.array([F32(vx) + hx, F32(height) - (F32(vy) + hy), (near + far) / _TWO], F32)
    out = np.stack([fma32(c[:, a] * rw, half[a], centre[a]) for a in range(3)] + [rw])
    if clipped is not None and np.any(clipped):
        with np.errstate(over="ignore"):
            out[:3, clipped] = (c[clipped, :3] * rw[clipped, None] * half + centre).T
    return out


WINDOW_TRANSFORMS = ("multiply-add", "llvmpipe")


def to_window(clip, viewport, depth_range, subpixel_bits: int, depth_bits: int,
              transform: str = "multiply-add", height: int = 0, xyz=None):
    """Snapped window coordinates (X, Y, Z), int64 (n,) each.

    X = round-half-even(xw * 2**subpixel_bits), Y likewise: exact (float64 of a float32 times a power
    of two is exact). Z = round-half-even(zw * (2**depth_bits - 1)), exact too (a 24-bit float32
    mantissa times an integer below 2**29 fits float64's 53 bits), clamped to [0, 2**depth_bits - 1].
    transform "multiply-add" is window_coordinates; "llvmpipe" is window_coordinates_llvmpipe, whose
    y' is snapped in its y-down frame and turned up exactly, Y = height * 2**subpixel_bits - Y'
    (y' is snapped where llvmpipe snaps it; a tie then rounds to the even y', which is the even Y only
    when height * 2**subpixel_bits is even). xyz: the (3, n)
    float32 window coordinates of that transform when the caller has them already.
    """
    if not 0 <= depth_bits <= 29:
        raise ValueError(f"to_window: depth_bits must be in [0, 29] for exact snapping, got {depth_bits}")
    if xyz is not None:
        xyz = np.asarray(xyz, F32)
    elif transform == "llvmpipe":
        xyz = llvmpipe_positions(clip, viewport, depth_range, height)[:3]
    else:
        xyz = _window_rows(clip, viewport, depth_range)  # (3, n) float32
    zmax = (1 << depth_bits) - 1
    # one rounding of the three, each scaled exactly first (a power of two; z's integer, see above)
    X, Y, Z = _snapped(xyz, (1 << subpixel_bits, 1 << subpixel_bits, zmax), (_INF, _INF, zmax), False)
    if transform == "llvmpipe":
        Y = (height << subpixel_bits) - Y
    return X, Y, Z


_INF = float("inf")


def _snapped(rows: np.ndarray, scales: tuple, highs: tuple, unit: bool) -> np.ndarray:
    """The (k, n) float32 rows, row i scaled exactly by scales[i] and rounded to the nearest integer,
    ties to even, in one kernel (_snap_kernel; a draw call's dozen numpy passes before); row i then
    clamped to [0, highs[i]] (highs[i] infinite: unclamped, no lower bound either). unit: each value
    is first clamped to [0, 1] in float32, NaN to 0 (lighting.clamp01). (k, n) int64."""
    x = np.ascontiguousarray(rows, F32)
    out = np.empty(x.shape, np.int64)
    k = len(scales)  # the kernel's rows: one per scale (a single scale: every value one row)
    if not _snap_kernel(x.reshape(k, -1), *_snap_terms(scales, highs), unit, out.reshape(k, -1)):
        raise FixedPointError("value cannot be rounded exactly into a format with 0 fraction bits")
    return out


@functools.lru_cache(maxsize=64)
def _snap_terms(scales: tuple, highs: tuple) -> tuple[np.ndarray, np.ndarray]:
    """_snapped's scales and highs as the kernel's float64 arrays, kept per format (never written: a
    read-only array would be a second build of the kernel)."""
    return np.array(scales, np.float64), np.array(highs, np.float64)


@kernel
def _snap_kernel(x, scales, highs, unit, out):
    """out[i, j] = rint(float64(x[i, j]) * scales[i]), clamped to [0, highs[i]] when highs[i] is
    finite; x[i, j] first clamped to [0, 1] (NaN to 0) when unit. rint is round-half-even, and
    exact: the callers' products are exact in float64 (to_window and colour_to_fixed say why) and
    below 2**53 in magnitude, else False (round_scaled_float's check: NaN or an infinity fails it
    too)."""
    for i in range(x.shape[0]):
        scale, high = scales[i], highs[i]
        for j in range(x.shape[1]):
            v = x[i, j]
            if unit:
                v = clamp01(v)
            s = np.float64(v) * scale
            if not abs(s) < 2.0**53:
                return False
            r = np.rint(s)
            if high < np.inf:
                r = min(max(r, 0.0), high)
            out[i, j] = np.int64(r)
    return True


def colour_to_fixed(rgba, frac_bits: int = 0) -> np.ndarray:
    """float32 colours (n, 4) to unsigned fixed point with frac_bits below the 8-bit LSB, int64 (the
    colour format the Geometry Engine hands to setup, geometry.colour_frac_bits): clamp to [0, 1]
    (NaN -> 0), then round-half-even(c * 255 * 2**frac_bits), exact: float64 holds the product of a
    24-bit mantissa and 255 * 2**frac_bits. Ties are the colours j / 2**(frac_bits + 1), j odd (0.5
    at frac_bits = 0); they round to even. The result is at most 255 * 2**16 < 2**24, the Poly
    Engine's parameter bound, for frac_bits <= 16."""
    if not 0 <= frac_bits <= 16:
        raise ValueError(f"colour_to_fixed: frac_bits must be in [0, 16], got {frac_bits}")
    return _snapped(rgba, (255 << frac_bits,), (_INF,), True)


def colour_to_unorm8(rgba) -> np.ndarray:
    """float32 colours (n, 4) to 8-bit unsigned normalised, int64: colour_to_fixed with no fraction bits."""
    return colour_to_fixed(rgba, 0)


def raster_position(point, modelview, projection, viewport, depth_range) -> tuple[int, int] | None:
    """glRasterPos: the window pixel of an object point (x, y, z, w), or None (an invalid raster
    position) when it lies outside the view volume (-w <= x, y, z <= w in clip coordinates, GL 1.1
    section 2.12). The point goes through the vertex transforms and window_coordinates as a vertex
    does; its window x and y are rounded to the nearest pixel, ties to even (round_scaled_float)."""
    v = np.asarray([point], dtype=F32)
    with np.errstate(over="ignore", invalid="ignore"):
        clip = transform(projection, transform(modelview, v))
    x, y, z, w = (float(c) for c in clip[0])
    if not all(math.isfinite(c) for c in (x, y, z, w)) or not all(-w <= c <= w for c in (x, y, z)):
        return None
    xw, yw, _ = window_coordinates(clip, viewport, depth_range)
    X, Y = round_scaled_float(np.array([xw[0], yw[0]], np.float64), 0, Rounding.NEAREST_EVEN)
    return int(X), int(Y)
