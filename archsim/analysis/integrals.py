"""Ground truth for the techniques that integrate over time, the lens and the light (sections 4.1-4.4).

Every technique estimates an integral with its passes: motion blur the image averaged over the
shutter interval, depth of field over the lens aperture, soft shadows over the area light, all at
once over all of them and over the pixel. This module computes those integrals in float64 without
any part of the simulated machine: no projection matrix, no rasteriser, no snapping, no 8-bit colour.
Each scene is rebuilt here as what it is in eye space (the generators' constants say where its
objects are; nothing of their pass loops is used): axis-aligned rectangles facing the viewer, and
for depth of field a checkerboard floor, and every sample is a ray cast from the lens into it.

The estimand of a technique is what its passes average, so the reference varies exactly what the
technique varies:
- the point in the pixel: uniform over the pixel square when the technique jitters the sub-pixel
  offset (depth of field with subpixel on, all at once: a box filter), else the pixel centre, where
  archsim's rasteriser samples (motion blur, the moving average, soft shadows, depth of field with
  subpixel off): their reference is the integral of the point-sampled image, so their error is that
  of sampling time, lens or light and not the aliasing they do not try to remove;
- time: uniform over the shutter interval [-1/2, 1/2) (motion.shutter_times' interval); the moving
  object is translated by time * travel * (window width at its depth);
- the lens: uniform over the aperture (a disc of radius `aperture`, or the square of half width
  `aperture`); a sample at lens point (lx, ly) sees along the ray from (lx, ly, 0) through the point
  of the focal plane z = -focal_distance that the pinhole ray through the pixel sample meets (the
  thin lens that appendix B's genwindow models);
- the light: uniform over the area light (a square of side light_size, or a disc of that diameter,
  centred on soft_shadows.LIGHT_CENTRE in the plane parallel to the ground).
- the ground's normal (all at once with normal_spread, the glossy ground): tilted about y by an angle
  uniform over normal_spread x [-1/2, 1/2) (the generator's tilts are normal_spread x the equal
  steps of that interval, in an order of their own), independent of everything else.

Shading, as the traces ask OpenGL for it: flat colours (motion, depth of field), or per-vertex
lighting interpolated across each triangle (soft shadows, all at once): a point light of diffuse 1,
the light model's ambient 0.2, material ambient and diffuse = the object's colour, normal +z, so a
vertex v gets colour * (0.2 + max(0, n . (L - v) / |L - v|)), clamped to 1; the ground's 8 x 8 cells
and every quad are split along their (x0, y0)-(x1, y1) diagonal as the generators' index lists split
them. The glossy ground (soft_shadows.draw_receiver with a normal: material GLOSS, a white specular
light, one normal n for the whole ground) adds, where n . L > 0, the specular term
s * max(n . h, 0)**shininess with h the halfway vector of L and the infinite viewer's (0, 0, 1), s
the material's specular times the light's; its diffuse term is colour * max(n . L, 0) with the tilted
n. A ground point is in shadow when the segment from it to the light point meets an object (the
geometric fact that the planar projected shadows with the stencil draw): it takes the ground's
ambient-only colour (shadow "ambient"), or its lit colour times soft_shadows.BLEND_DARKEN ("blend").
The glossy ground's shadows are painted in the matte ground's ambient-only colour, as
all_at_once._pass paints them. Nearest hit wins; on equal depth the object drawn first (depth test
"less").

Two ways to the integral:
- exact_motion(): motion blur and the moving average, exactly. At a pixel centre every object
  covers the centre for one interval of the shift (a rectangle translating along x), so the time
  average is a sum of interval lengths: the shift range is cut at every interval's ends, and the
  object visible in each piece (the nearest covering one) is decided at its midpoint.
- sampled(): every technique, by randomised quasi-Monte Carlo. Per pixel M = k**2 samples, each
  varied quantity stratified on its own (2-D quantities on a k x k jittered grid, time and the
  ground's tilt in M equal slices) and the strata of each quantity put in an order of their own per pixel (Fisher-Yates by a
  hash of seed, pixel and quantity), so every quantity is evenly covered and no two are correlated:
  the sampling the generators use for their passes, with M far beyond their pass counts.

The error of a sampled() reference is measured, not assumed: reference_for computes two independent
halves (seeds 1 and 2), returns their mean, and states as its error bound the rms of half their
difference (the rms error of the mean of two independent estimates, each of variance s**2, is
s/sqrt(2) = rms(difference)/2), over every pixel and RGB component, in 8-bit levels. exact_motion's
bound is 0 (up to float64 rounding). The tests (tests/analysis/test_integrals.py) check sampled()
against exact_motion() on the motion scene within that bound, and that every technique's bound is
well under archsim's own error at the sample counts its sweep runs.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from archsim.analysis.reference import Reference, _digest, _hash32
from archsim.core.jit import helper, kernel, prange

INTEGRALS_VERSION = "1"  # part of every key: change it when a method's results change
PER_AXIS = 64  # reference_for's sampled(): 64 x 64 = 4096 samples a pixel in each of its two halves
TECHNIQUES = ("motion-blur", "moving-average", "depth-of-field", "soft-shadows", "all-at-once")
LENS = {"none": 0, "disc": 1, "square": 2}
LIGHT = {"none": 0, "square": 1, "disc": 2}


@dataclass(frozen=True)
class Setup:
    """A technique's scene in eye space and what its passes vary (module docstring)."""

    frustum: tuple  # l, r, b, t, near, far of the pinhole
    background: np.ndarray  # (3,)
    # rectangles facing the viewer, in draw order: (R, 4) x0, x1, y0, y1; (R,) z; (R, 3) colour;
    # (R,) grid: 0 flat colour, g > 0 lit with g x g Gouraud cells; moving, casts, receives: bool
    box: np.ndarray
    z: np.ndarray
    colour: np.ndarray
    grid: np.ndarray
    moving: np.ndarray
    casts: np.ndarray
    receives: np.ndarray
    floor: bool = False  # depth of field's checkerboard floor at y = -1
    subpixel: bool = False  # a box over the pixel (True) or its centre
    shift: tuple = (0.0, 0.0)  # the moving objects' x shift range, eye units, uniform over it
    lens: str = "none"
    aperture: float = 0.0
    focal: float = 1.0
    light: str = "none"
    light_centre: tuple = (0.0, 0.0, 0.0)
    light_size: float = 0.0
    ambient: float = 0.2
    darken: float = -1.0  # shadow "blend": lit colour times this; < 0: the ambient-only colour
    # all at once's glossy ground (normal_spread): the receiver's specular s_m * s_light and shininess,
    # its normal tilted about y by an angle uniform over [-tilt/2, tilt/2) (radians); gloss False: matte
    gloss: bool = False
    specular: float = 0.0
    shininess: float = 0.0
    tilt: float = 0.0
    shadow_colour: tuple | None = None  # a shadowed receiver's colour; None: ambient x its own colour

    def flags(self) -> dict:
        """Everything but the arrays, for the key (the glossy ground's only when it is glossy, so the
        matte setups keep their keys)."""
        names = ["frustum", "floor", "subpixel", "shift", "lens", "aperture", "focal", "light", "light_centre",
                 "light_size", "ambient", "darken"]
        if self.gloss:
            names += ["gloss", "specular", "shininess", "tilt", "shadow_colour"]
        return {k: getattr(self, k) for k in names}


def _rects(items) -> dict:
    """(x0, x1, y0, y1, z, colour, grid, moving, casts, receives) tuples as Setup's arrays."""
    cols = list(zip(*items))
    return {"box": np.array([c[:4] for c in items], np.float64).reshape(-1, 4),
            "z": np.array(cols[4], np.float64), "colour": np.array(cols[5], np.float64).reshape(-1, 3),
            "grid": np.array(cols[6], np.int64), "moving": np.array(cols[7], bool),
            "casts": np.array(cols[8], bool), "receives": np.array(cols[9], bool)}


def setup_of(technique: str, options: dict) -> Setup:
    """The scene and the varied quantities of a technique with these options (its declared defaults
    for what they leave out); ValueError for what this module does not integrate."""
    from archsim.generators import all_at_once as AA
    from archsim.generators import depth_of_field as DF
    from archsim.generators import motion as MO
    from archsim.generators import scenes as S
    from archsim.generators import soft_shadows as SS

    if technique in ("motion-blur", "moving-average"):
        o = (MO.MotionBlurOptions if technique == "motion-blur" else MO.MovingAverageOptions)(**options)
        static, moving = MO.motion_parts(o.square)
        items = []
        for part, moves in ((static, False), (moving, True)):  # static drawn first, as draw_frame does
            for q in range(len(part.indices) // 6):  # each polygon: a quad fanned into two triangles
                v = part.vertex[4 * q:4 * q + 4]
                items.append((v[:, 0].min(), v[:, 0].max(), v[:, 1].min(), v[:, 1].max(), v[0, 2],
                              part.color[4 * q], 0, moves, False, False))
        width = S.window_width_at(moving, S.MOTION_DEPTH)
        if technique == "motion-blur":
            shift = (-0.5 * o.travel * width, 0.5 * o.travel * width)
        else:  # the last displayed image holds frames K .. K + N - 1: their positions' midpoint-rule interval
            step = o.speed * width
            first = o.start * width + o.steps * step
            shift = (first - 0.5 * step, first + (o.window - 0.5) * step)
        return Setup(static.frustum, np.array(static.clear_color[:3], np.float64), **_rects(items), shift=shift)
    if technique == "depth-of-field":
        o = DF.DepthOfFieldOptions(**options)
        v, h = DF.SQUARE_V, DF.SQUARE_HALF
        items = [((u - h) * d, (u + h) * d, (v - h) * d, (v + h) * d, -d, c, 0, False, False, False)
                 for d, u, c in DF.SQUARES]
        return Setup(DF.FRUSTUM, np.zeros(3), **_rects(items), floor=True, subpixel=o.subpixel, lens=o.lens,
                     aperture=o.aperture, focal=o.focal_distance)
    if technique in ("soft-shadows", "all-at-once"):
        o = (SS.SoftShadowsOptions if technique == "soft-shadows" else AA.AllAtOnceOptions)(**options)
        g = SS.GROUND_HALF
        items = []
        if technique == "soft-shadows":
            for q in SS.occluder_quads(o.occluder):
                items.append((q[0][0], q[2][0], q[0][1], q[2][1], q[0][2], SS.OCCLUDER_COLOUR, 1, False, True, False))
            darken = SS.BLEND_DARKEN if o.shadow == "blend" else -1.0
            setup = dict(light=o.light_shape)
        else:
            for _, x, y, z, hw, c in AA.STATIC:  # drawn first, then the moving occluder
                items.append((x - hw, x + hw, y - hw, y + hw, z, c, 1, False, True, False))
            hw = SS.OCCLUDER_HALF
            items.append((-hw, hw, -hw, hw, SS.OCCLUDER_Z, SS.OCCLUDER_COLOUR, 1, True, True, False))
            darken = -1.0
            width = AA._window_width_at(-AA.MOVING_Z)
            setup = dict(light="square" if o.light_size > 0 else "none", subpixel=True,
                         shift=(-0.5 * o.travel * width, 0.5 * o.travel * width),
                         lens=o.lens if o.aperture > 0 else "none", aperture=o.aperture, focal=o.focal_distance)
        ground = SS.GROUND_COLOUR
        if technique == "all-at-once" and o.normal_spread is not None:
            # the glossy ground (soft_shadows.draw_receiver): GLOSS's colour and specular under a white
            # specular light, one normal tilted by normal_spread * t, t uniform over the shutter's
            # [-1/2, 1/2) (the generator's equal steps); its shadows keep the matte ground's ambient colour
            # (all_at_once._pass paints them with ambient_colour(GROUND_COLOUR))
            ground = SS.GLOSS["colour"]
            setup.update(gloss=True, specular=float(SS.GLOSS["specular"][0]), shininess=float(SS.GLOSS["shininess"]),
                         tilt=math.radians(o.normal_spread), shadow_colour=SS.ambient_colour(SS.GROUND_COLOUR))
        # the ground is drawn first in every pass, but lies behind everything: its place in the list
        # decides no tie
        items.insert(0, (-g, g, -g, g, SS.GROUND_Z, ground, SS.GROUND_CELLS, False, False, True))
        return Setup(SS.FRUSTUM, np.array(SS.CLEAR_COLOUR[:3], np.float64), **_rects(items),
                     light_centre=tuple(SS.LIGHT_CENTRE), light_size=o.light_size, ambient=SS.MODEL_AMBIENT,
                     darken=darken, **setup)
    raise ValueError(f"no integral reference for technique {technique!r}; this module knows {', '.join(TECHNIQUES)}")


# ------------------------------------------------------------------------------ exact motion blur


def exact_motion(setup: Setup, size: int) -> tuple[np.ndarray, np.ndarray]:
    """(image, edge) of flat rectangles, some translating along x uniformly over setup.shift, at the
    pixel centres, exactly (module docstring). Only for setups with no lens, light, floor or lighting."""
    if setup.subpixel or setup.lens != "none" or setup.light != "none" or setup.floor or setup.grid.any():
        raise ValueError("exact_motion integrates flat rectangles moving along x at the pixel centres only")
    l, r, b, t, n, _ = setup.frustum
    c = (np.arange(size) + 0.5) / size
    u, v = l + c * (r - l), b + c * (t - b)  # near-plane coordinates of the pixel centres
    lo, hi = setup.shift
    R = len(setup.z)
    U = np.broadcast_to(u[None, :], (size, size))
    V = np.broadcast_to(v[:, None], (size, size))
    # each object covers the centre for shifts s in [a, b] (static: all or nothing)
    a = np.empty((R, size, size))
    e = np.empty((R, size, size))
    for k in range(R):
        x0, x1, y0, y1 = setup.box[k]
        d = -setup.z[k]
        X, Y = U * d / n, V * d / n  # the pixel centre's ray at the object's depth
        iny = (Y >= y0) & (Y <= y1)
        if setup.moving[k]:
            a[k], e[k] = np.where(iny, X - x1, np.inf), np.where(iny, X - x0, -np.inf)
        else:
            full = iny & (X >= x0) & (X <= x1)
            a[k], e[k] = np.where(full, -np.inf, np.inf), np.where(full, np.inf, -np.inf)
    cuts = np.sort(np.concatenate([np.clip(a, lo, hi), np.clip(e, lo, hi),
                                   np.full((1, size, size), lo), np.full((1, size, size), hi)]), axis=0)
    order = sorted(range(R), key=lambda k: (-setup.z[k], k))  # nearest first; ties to the first drawn
    image = np.zeros((size, size, 3))
    seen = np.zeros((R + 1, size, size), bool)
    for p in range(len(cuts) - 1):
        length = cuts[p + 1] - cuts[p]
        mid = 0.5 * (cuts[p + 1] + cuts[p])
        colour = np.broadcast_to(setup.background, (size, size, 3)).copy()
        which = np.full((size, size), R)
        for k in reversed(order):  # the nearest covering object is written last
            cover = (a[k] <= mid) & (mid <= e[k])
            colour[cover] = setup.colour[k]
            which[cover] = k
        image += length[..., None] * colour
        for k in range(R + 1):
            seen[k] |= (which == k) & (length > 0)
    total = hi - lo
    if total <= 0:
        raise ValueError("the shift range is empty")
    edge = seen.sum(axis=0) > 1
    return image / total, edge


# ------------------------------------------------------------------------------ sampled integrals


@helper
def _specular(spec, shin, nx, nz, dx, dy, dz):
    """spec * max(n . h, 0)**shin for the unit normal (nx, 0, nz) and the unit direction d to the light,
    h the halfway vector of d and the infinite viewer's (0, 0, 1)."""
    hz = dz + 1.0
    h = math.sqrt(dx * dx + dy * dy + hz * hz)
    return spec * max((nx * dx + nz * hz) / h, 0.0) ** shin


@helper
def _lit(colour, amb, spec, shin, nx, nz, px, py, pz, lx, ly, lz):
    """The per-vertex lighting of a vertex at p with the unit normal (nx, 0, nz) by a point light at l,
    one component (module docstring): ambient, diffuse and, where the light is in front (n . L > 0),
    the specular term (_specular; GL 1.x 2.13.1, as the geometry engine lights it), clamped to 1. With
    spec 0 and the normal +z it is the matte colour * (amb + max(n . L, 0)) to the bit (the added
    terms are exact zeros)."""
    dx, dy, dz = lx - px, ly - py, lz - pz
    d = math.sqrt(dx * dx + dy * dy + dz * dz)
    dx, dy, dz = dx / d, dy / d, dz / d
    nl = nx * dx + nz * dz
    matte = colour * (amb + max(nl, 0.0))
    if nl > 0.0:
        return min(matte + _specular(spec, shin, nx, nz, dx, dy, dz), 1.0)
    return min(matte, 1.0)


@helper
def _unit(h):
    """A uniform value in [0, 1) from 24 bits of a hash."""
    return (h >> 8) * (1.0 / 16777216.0)


@kernel(parallel=True, work="size")
def _sample_kernel(size, per_axis, seed, l, r, b, t, near, box, z, colour, grid, moving, casts, receives, bg,
                   floor, subpixel, shift_lo, shift_hi, lens, aperture, focal, light, lcx, lcy, lcz, lsize,
                   amb, darken, gloss, spec, shin, tilt, own_shadow, shadow):
    """sampled()'s image and edge mask (module docstring), one row of pixels per iteration."""
    m = per_axis * per_axis
    nr = z.shape[0]
    image = np.zeros((size, size, 3))
    edge = np.zeros((size, size), dtype=np.bool_)
    for j in prange(size):
        perm = np.empty((5, m), dtype=np.int64)
        for i in range(size):
            hp = _hash32(_hash32(seed) ^ (j * size + i))
            for q in range(5 if gloss else 4):  # 0 sub-pixel, 1 time, 2 lens, 3 light, 4 the ground's tilt
                for s in range(m):
                    perm[q, s] = s
                hq = _hash32(hp ^ (q + 1) * 0x9E3779B9)
                for s in range(m - 1, 0, -1):  # Fisher-Yates
                    hq = _hash32(hq + s)
                    k = hq % (s + 1)
                    tmp = perm[q, s]
                    perm[q, s] = perm[q, k]
                    perm[q, k] = tmp
            acc0 = 0.0
            acc1 = 0.0
            acc2 = 0.0
            f0 = -1.0
            f1 = -1.0
            f2 = -1.0
            mixed = False
            for s in range(m):
                hs = _hash32(hp ^ (0x68E31DA4 + 4 * s))
                h1 = _hash32(hs + 1)
                h2 = _hash32(hs + 2)
                h3 = _hash32(hs + 3)
                h4 = _hash32(hs + 4)
                # the pixel sample
                sx = i + 0.5
                sy = j + 0.5
                if subpixel:
                    c = perm[0, s]
                    sx = i + ((c % per_axis) + _unit(hs)) / per_axis
                    sy = j + ((c // per_axis) + _unit(h1)) / per_axis
                shift = shift_lo + (shift_hi - shift_lo) * ((perm[1, s] + _unit(h2)) / m)
                nx = 0.0
                nz = 1.0
                if gloss:  # the ground's normal, tilted about y
                    angle = tilt * ((perm[4, s] + _unit(_hash32(hs + 5))) / m - 0.5)
                    nx = math.sin(angle)
                    nz = math.cos(angle)
                ex = 0.0
                ey = 0.0
                if lens > 0:
                    c = perm[2, s]
                    a = ((c % per_axis) + _unit(h3)) / per_axis
                    bb = ((c // per_axis) + _unit(_hash32(h3))) / per_axis
                    if lens == 1:  # uniform on the disc: radius sqrt(a), angle 2 pi b
                        rad = aperture * math.sqrt(a)
                        ex = rad * math.cos(2.0 * math.pi * bb)
                        ey = rad * math.sin(2.0 * math.pi * bb)
                    else:
                        ex = aperture * (2.0 * a - 1.0)
                        ey = aperture * (2.0 * bb - 1.0)
                Lx = lcx
                Ly = lcy
                if light > 0:
                    c = perm[3, s]
                    a = ((c % per_axis) + _unit(h4)) / per_axis
                    bb = ((c // per_axis) + _unit(_hash32(h4))) / per_axis
                    if light == 1:
                        Lx = lcx + lsize * (a - 0.5)
                        Ly = lcy + lsize * (bb - 0.5)
                    else:
                        rad = 0.5 * lsize * math.sqrt(a)
                        Lx = lcx + rad * math.cos(2.0 * math.pi * bb)
                        Ly = lcy + rad * math.sin(2.0 * math.pi * bb)
                # the ray: from the lens point through the focal-plane point of the pinhole ray
                u = l + sx / size * (r - l)
                v = b + sy / size * (t - b)
                dx = u * focal / near - ex
                dy = v * focal / near - ey
                dz = -focal
                best = -1
                bz = -1e300
                bx = 0.0
                by = 0.0
                for k in range(nr):
                    tk = (z[k] - 0.0) / dz
                    if tk <= 0.0:
                        continue
                    hx = ex + tk * dx
                    hy = ey + tk * dy
                    off = shift if moving[k] else 0.0
                    if hx < box[k, 0] + off or hx > box[k, 1] + off or hy < box[k, 2] or hy > box[k, 3]:
                        continue
                    if z[k] > bz:
                        bz = z[k]
                        best = k
                        bx = hx - off
                        by = hy
                c0 = bg[0]
                c1 = bg[1]
                c2 = bg[2]
                if floor and dy < 0.0:  # the checkerboard floor at y = -1, rows from z = -1 to -21
                    tf = (-1.0 - ey) / dy
                    fz = tf * dz
                    fx = ex + tf * dx
                    if fz > bz and fz <= -1.0 and fz >= -21.0:
                        row = int(math.floor(-fz)) - 1
                        col = int(math.floor(fx))
                        reach = row + 3
                        if row >= 0 and row < 20 and col >= -reach and col < reach and (col + row) % 2 == 0:
                            best = -2
                            c0 = 1.0
                            c1 = 1.0
                            c2 = 1.0
                if best >= 0:
                    g = grid[best]
                    if g == 0:
                        c0 = colour[best, 0]
                        c1 = colour[best, 1]
                        c2 = colour[best, 2]
                    else:  # Gouraud over g x g cells, each split along its (x0, y0)-(x1, y1) diagonal
                        w = (box[best, 1] - box[best, 0]) / g
                        hgt = (box[best, 3] - box[best, 2]) / g
                        ci = min(max(int(math.floor((bx - box[best, 0]) / w)), 0), g - 1)
                        cj = min(max(int(math.floor((by - box[best, 2]) / hgt)), 0), g - 1)
                        x0 = box[best, 0] + ci * w
                        y0 = box[best, 2] + cj * hgt
                        fa = (bx - x0) / w
                        fb = (by - y0) / hgt
                        if fa >= fb:  # vertices (0, 0), (1, 0), (1, 1)
                            wa, wb, wc, wd = 1.0 - fa, fa - fb, fb, 0.0
                        else:  # (0, 0), (1, 1), (0, 1)
                            wa, wb, wc, wd = 1.0 - fb, 0.0, fa, fb - fa
                        zz = z[best]
                        px = x0 + (shift if moving[best] else 0.0)
                        # the glossy ground's specular and tilted normal; every other surface matte, facing +z
                        sp, gx, gz = (spec, nx, nz) if gloss and receives[best] else (0.0, 0.0, 1.0)
                        c0 = (wa * _lit(colour[best, 0], amb, sp, shin, gx, gz, px, y0, zz, Lx, Ly, lcz)
                              + wb * _lit(colour[best, 0], amb, sp, shin, gx, gz, px + w, y0, zz, Lx, Ly, lcz)
                              + wc * _lit(colour[best, 0], amb, sp, shin, gx, gz, px + w, y0 + hgt, zz, Lx, Ly, lcz)
                              + wd * _lit(colour[best, 0], amb, sp, shin, gx, gz, px, y0 + hgt, zz, Lx, Ly, lcz))
                        c1 = (wa * _lit(colour[best, 1], amb, sp, shin, gx, gz, px, y0, zz, Lx, Ly, lcz)
                              + wb * _lit(colour[best, 1], amb, sp, shin, gx, gz, px + w, y0, zz, Lx, Ly, lcz)
                              + wc * _lit(colour[best, 1], amb, sp, shin, gx, gz, px + w, y0 + hgt, zz, Lx, Ly, lcz)
                              + wd * _lit(colour[best, 1], amb, sp, shin, gx, gz, px, y0 + hgt, zz, Lx, Ly, lcz))
                        c2 = (wa * _lit(colour[best, 2], amb, sp, shin, gx, gz, px, y0, zz, Lx, Ly, lcz)
                              + wb * _lit(colour[best, 2], amb, sp, shin, gx, gz, px + w, y0, zz, Lx, Ly, lcz)
                              + wc * _lit(colour[best, 2], amb, sp, shin, gx, gz, px + w, y0 + hgt, zz, Lx, Ly, lcz)
                              + wd * _lit(colour[best, 2], amb, sp, shin, gx, gz, px, y0 + hgt, zz, Lx, Ly, lcz))
                        if receives[best]:  # in shadow: the segment to the light meets an object
                            hx = bx
                            hy = by
                            shadowed = False
                            for k in range(nr):
                                if not casts[k] or k == best:
                                    continue
                                tt = (z[k] - zz) / (lcz - zz)
                                if tt <= 0.0 or tt >= 1.0:
                                    continue
                                qx = hx + tt * (Lx - hx)
                                qy = hy + tt * (Ly - hy)
                                off = shift if moving[k] else 0.0
                                if box[k, 0] + off <= qx <= box[k, 1] + off and box[k, 2] <= qy <= box[k, 3]:
                                    shadowed = True
                                    break
                            if shadowed:
                                if own_shadow:  # a colour of its own (the glossy ground's: module docstring)
                                    c0 = shadow[0]
                                    c1 = shadow[1]
                                    c2 = shadow[2]
                                elif darken < 0.0:
                                    c0 = amb * colour[best, 0]
                                    c1 = amb * colour[best, 1]
                                    c2 = amb * colour[best, 2]
                                else:
                                    c0 = c0 * darken
                                    c1 = c1 * darken
                                    c2 = c2 * darken
                if s == 0:
                    f0 = c0
                    f1 = c1
                    f2 = c2
                elif c0 != f0 or c1 != f1 or c2 != f2:
                    mixed = True
                acc0 += c0
                acc1 += c1
                acc2 += c2
            image[j, i, 0] = acc0 / m
            image[j, i, 1] = acc1 / m
            image[j, i, 2] = acc2 / m
            edge[j, i] = mixed
    return image, edge


def sampled(setup: Setup, size: int, per_axis: int = PER_AXIS, seed: int = 1) -> tuple[np.ndarray, np.ndarray]:
    """(image, edge) by per_axis**2 stratified samples a pixel of everything the setup varies (module
    docstring); deterministic in seed. edge: the pixels whose samples are not all one colour."""
    size, per_axis = int(size), int(per_axis)
    if size < 1 or per_axis < 1:
        raise ValueError(f"size and per_axis must be at least 1, got {size}, {per_axis}")
    l, r, b, t, n, _ = (float(x) for x in setup.frustum)
    lc = setup.light_centre
    image, edge = _sample_kernel(size, per_axis, int(seed) & 0xFFFFFFFF, l, r, b, t, n,
                                 np.ascontiguousarray(setup.box), np.ascontiguousarray(setup.z),
                                 np.ascontiguousarray(setup.colour), np.ascontiguousarray(setup.grid),
                                 np.ascontiguousarray(setup.moving), np.ascontiguousarray(setup.casts),
                                 np.ascontiguousarray(setup.receives), np.asarray(setup.background, np.float64),
                                 bool(setup.floor), bool(setup.subpixel), float(setup.shift[0]),
                                 float(setup.shift[1]), LENS[setup.lens], float(setup.aperture),
                                 float(setup.focal), LIGHT[setup.light], float(lc[0]), float(lc[1]), float(lc[2]),
                                 float(setup.light_size), float(setup.ambient), float(setup.darken),
                                 bool(setup.gloss), float(setup.specular), float(setup.shininess), float(setup.tilt),
                                 setup.shadow_colour is not None,
                                 np.asarray(setup.shadow_colour if setup.shadow_colour is not None else (0.0, 0.0, 0.0),
                                            np.float64))
    return np.clip(image, 0.0, 1.0), edge


# ------------------------------------------------------------------------------ the choice


@dataclass(frozen=True)
class IntegralReference(Reference):
    """A Reference with its stated error: error_bound, the rms error in 8-bit levels (module docstring)."""

    error_bound: float = 0.0


def setup_key(setup: Setup, size: int, method: str, per_axis: int) -> str:
    """A stable hash of everything a reference depends on: the setup (scene arrays, what varies and
    how), the size and the method; not the pass count, pattern or seed of the technique."""
    parts = {"integrals": INTEGRALS_VERSION, "size": int(size), "method": method, "per_axis": int(per_axis),
             **{k: repr(v) for k, v in setup.flags().items()}}
    return _digest(parts, {"box": setup.box, "z": setup.z, "colour": setup.colour, "grid": setup.grid,
                           "moving": setup.moving, "casts": setup.casts, "receives": setup.receives,
                           "background": setup.background})


_CACHE: dict[str, IntegralReference] = {}
CACHE_SIZE = 8


def reference_for(technique: str, options: dict, per_axis: int = PER_AXIS) -> IntegralReference:
    """The technique's integral at its size: exact_motion() where it applies (motion blur and the
    moving average), else the mean of two independent sampled() halves with the measured error bound.
    Computed once per process for the same setup (a sweep's points over pass counts, patterns and seeds
    share one)."""
    from archsim.generators.options import check, declarations
    from archsim.generators.techniques import TECHNIQUES as REGISTRY

    if technique not in TECHNIQUES:
        raise ValueError(f"no integral reference for technique {technique!r}")
    values = check(REGISTRY[technique].options, dict(options))
    size = int(values.get("size", declarations(REGISTRY[technique].options)["size"].default))
    setup = setup_of(technique, options)
    exact = technique in ("motion-blur", "moving-average")
    key = setup_key(setup, size, "exact" if exact else "sampled", 0 if exact else per_axis)
    if key in _CACHE:
        return _CACHE[key]
    if exact:
        image, edge = exact_motion(setup, size)
        ref = IntegralReference(image, edge, "exact", 1, key, 0.0)
    else:
        a, ea = sampled(setup, size, per_axis, seed=1)
        b, eb = sampled(setup, size, per_axis, seed=2)
        bound = 255.0 * math.sqrt(float(np.mean(((a - b) / 2.0) ** 2)))
        ref = IntegralReference((a + b) / 2.0, ea | eb, "sampled", 2 * per_axis * per_axis, key, bound)
    if len(_CACHE) >= CACHE_SIZE:
        _CACHE.pop(next(iter(_CACHE)))
    _CACHE[key] = ref
    return ref
