"""Depth of field by accumulation (section 4.2, Figures 8 and 9, appendix B) as a trace generator.

write_depth_of_field() writes one trace that renders a scene once per lens sample, each pass through
genwindow() (appendix B) with that sample's lens offset (and, optionally, a sub-pixel offset),
accumulates every pass with equal weight, returns the sum and swaps: one displayed image.

Lens samples. The pattern (patterns.make: relaxation by default, Figure 8's 23 points) lies in the
unit square [-0.5, 0.5)^2. lens="disc" (default) maps it onto the circular aperture of radius
`aperture` eye units with Shirley and Chiu's concentric map (square rings to circles; it keeps the
pattern's even spread and stratification, and the square's centre to the lens centre); lens="square"
scales it to the square [-aperture, aperture)^2. The pass's genwindow lens offset (lensdx, lensdy) is
that point, in eye units: genwindow's translate(-lensdx, -lensdy, 0) moves the eye to (lensdx, lensdy)
on the lens, and its shear re-aims the frustum so the plane at `focal_distance` stays put.

Sub-pixel jitter (subpixel=True): a second pattern, `subpixel_pattern` (default jittered) of the
same count drawn with seed + 1, gives each pass a sub-pixel offset (pixdx, pixdy) as antialias.py's
subpixmap passes do, so the accumulated image is antialiased as well as blurred (Figure 11 varies
both together). It is a different pattern (and seed) from the lens's, and each of the two is put in
an order of its own (patterns.in_own_order, streams [seed, 1] sub-pixel and [seed, 2] lens, as
all_at_once.py orders its patterns), so the two offsets of a pass are not correlated: jittered points
come in cell order, and a jittered lens paired in that order with a jittered sub-pixel pattern tied
each pass's lens y to its sub-pixel y (at 32x32 and 64 passes its error was 19.4 levels rms against
10.5 to 12.3 for the other pairings, and stopped falling with more passes). Explicit `offsets` keep
the order they are given in. subpixel=False: every pixdx, pixdy is 0.

Weights: antialias.equal_weights, section 3.3's rule: weight 1 per pass and RETURN 1/n while n frames
of white fit the buffer (vgx: n <= 128), else the largest weight that fits.

The scene (dof_scene): the frustum is +-1 at near 1 (90 degrees across), far 50, depth test on.
Five upright flat-coloured squares face the viewer at eye distances 2, 3, 5, 8 and 13 (red, orange,
green, blue, magenta, left to right), each placed at screen fraction (u, v) times its depth, so all
five look the same size (0.28 of the window's half width across) and stand in a row just above the
horizon; below them a floor of white unit squares (a checkerboard on the black clear colour) at
eye height 1 from distance 1 to 21, which shows the blur growing continuously with distance from the
focal plane. Default focal distance 5: the green square is sharp, the others blur in both
directions.

Circle of confusion (derived from genwindow_matrix). For an eye-space point (X, Y, -z) genwindow
gives window(l + dx, r + dx, ...) * translate(-L, 0, 0) with dx = -(pixdx (r - l) / W + L n / f):
x_ndc = 2 n (X - L) / ((r - l) z) - (r + l + 2 dx) / (r - l), so against the pinhole image (L = 0,
pixdx = 0) the point moves by

    shift_px = pixdx + L * n * (1/f - 1/z) * W / (r - l)

pixels (W = viewport width; (r - l) / W is the pixel size on the near plane), the same in y with
(t - b) and H. At z = f the lens term vanishes: the focal plane does not move. A lens sample set
spread over the aperture [-A, A] therefore smears a point at depth z across a circle of confusion
2 A n |1/f - 1/z| W / (r - l) pixels across (blur_pixels_per_eye_unit gives the factor; the meta
records each scene square's diameter). The tests check both statements on the machine.

write_pinhole() is the same scene drawn once with window(), no lens, no accumulation: what a
single lens sample at offset 0 must equal.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from archsim.generators import GeneratorError, check_int, check_points, check_positive, lookup
from archsim.generators import options as O
from archsim.generators import patterns as P
from archsim.generators import scenes as S
from archsim.generators.antialias import (accum_config, begin_trace, check_size, draw, equal_weights,
                                          with_option, write_passes)
from archsim.core.trace import TraceWriter

LENS_SHAPES = ("disc", "square")
SUBPIXEL_STREAM, LENS_STREAM = 1, 2  # each pattern's order: patterns.in_own_order(points, seed, stream)


def lens_option():
    return O.option("disc", "-", "aperture shape: disc (the pattern mapped onto it concentrically) or square",
                    choices=LENS_SHAPES)


@dataclass(frozen=True)
class DepthOfFieldOptions(O.Common):
    """The options of write_depth_of_field and `archsim generate depth-of-field`."""

    samples: int = O.passes(23, "lens samples, one pass each (Figure 9: 23)")
    pattern: str = O.pattern("relaxation", "the lens pattern (Figure 8: relaxation)")
    aperture: float = O.option(0.15, "eye units", "lens radius (disc) or half width (square); the nearest "
                               "square (distance 2) blurs over 2 x aperture x (1/2 - 1/focal distance) x size/2 "
                               "pixels", above=0)
    focal_distance: float = O.option(5.0, "eye units", "eye distance of the plane in focus; the squares stand "
                                     "at 2, 3, 5, 8, 13", above=0)
    lens: str = lens_option()
    subpixel: bool = O.option(True, "-", "also jitter each pass by a sub-pixel offset from subpixel_pattern; "
                              "off (--no-subpixel): every pass at the pixel centre")
    subpixel_pattern: str = O.pattern("jittered", "pattern of each pass's sub-pixel offset, drawn with seed + 1")
    iterations: int | None = O.iterations("the lens pattern")
    seed: int = O.seed("seed of the lens pattern (the sub-pixel pattern's is seed + 1)")
FRUSTUM = (-1.0, 1.0, -1.0, 1.0, 1.0, 50.0)
# (eye distance, screen u of the centre, colour) of the upright squares, left to right
SQUARES = ((2.0, -0.72, (1.0, 0.2, 0.15)), (3.0, -0.36, (1.0, 0.6, 0.1)), (5.0, 0.0, (0.2, 0.85, 0.25)),
           (8.0, 0.36, (0.25, 0.45, 1.0)), (13.0, 0.72, (0.85, 0.3, 0.9)))
SQUARE_V = 0.17  # screen v of the squares' centres
SQUARE_HALF = 0.14  # their half size, screen fraction
FLOOR_DEPTH = 20  # floor rows, unit squares from distance 1


# ------------------------------------------------------------------------------ lens geometry


def concentric_disc(points) -> np.ndarray:
    """Shirley and Chiu's concentric map of [-0.5, 0.5]^2 onto the unit disc (radius 1)."""
    p = check_points(points, "lens pattern")
    a, b = 2.0 * p[:, 0], 2.0 * p[:, 1]
    out = np.zeros_like(p)
    for i, (x, y) in enumerate(zip(a, b)):
        if x == 0.0 and y == 0.0:
            continue
        if abs(x) > abs(y):
            r, phi = x, (math.pi / 4.0) * (y / x)
        else:
            r, phi = y, math.pi / 2.0 - (math.pi / 4.0) * (x / y)
        out[i] = (r * math.cos(phi), r * math.sin(phi))
    return out


def lens_offsets(samples: int, pattern: str, aperture: float, seed: int, lens: str,
                 pattern_options: dict | None = None) -> np.ndarray:
    """(n, 2) lens offsets in eye units: the pattern mapped onto the aperture (module docstring)."""
    aperture = check_positive("aperture", aperture)
    lookup({k: None for k in LENS_SHAPES}, "lens shape", lens)
    return lens_map(P.make(pattern, samples, seed, **(pattern_options or {})), aperture, lens)


def lens_map(points, aperture: float, lens: str) -> np.ndarray:
    """Unit-square pattern points onto the lens, eye units: aperture * concentric_disc(points) (disc) or
    2 * aperture * points (square)."""
    return aperture * (concentric_disc(points) if lens == "disc" else 2.0 * check_points(points, "lens pattern"))


def blur_pixels_per_eye_unit(frustum, size: int, depth: float, focal_distance: float) -> tuple[float, float]:
    """(kx, ky): the image of a point at eye distance `depth` moves kx * lensdx, ky * lensdy pixels
    under genwindow with focal plane `focal_distance` (module docstring): n (1/f - 1/z) W / (r - l)."""
    l, r, b, t, n, _ = frustum
    g = n * (1.0 / focal_distance - 1.0 / depth)
    return g * size / (r - l), g * size / (t - b)


def circle_of_confusion(frustum, size: int, depth: float, focal_distance: float, aperture: float) -> float:
    """Diameter in pixels (x) of the blur of a point at `depth` through a lens of radius `aperture`."""
    return abs(2.0 * aperture * blur_pixels_per_eye_unit(frustum, size, depth, focal_distance)[0])


# ------------------------------------------------------------------------------ scenes


def dof_scene(floor: bool = True) -> S.Scene:
    """Five upright squares at eye distances 2, 3, 5, 8, 13 and a checkerboard floor (module docstring)."""
    bld = S._Builder()
    v, h = SQUARE_V, SQUARE_HALF
    for d, u, colour in SQUARES:
        bld.polygon([((u - h) * d, (v - h) * d, -d), ((u + h) * d, (v - h) * d, -d),
                     ((u + h) * d, (v + h) * d, -d), ((u - h) * d, (v + h) * d, -d)], colour)
    if floor:
        for k in range(FLOOR_DEPTH):
            za, zb = 1.0 + k, 2.0 + k
            reach = int(math.ceil(zb)) + 1
            for j in range(-reach, reach):
                if (j + k) % 2 == 0:
                    bld.polygon([(j, -1.0, -za), (j + 1, -1.0, -za), (j + 1, -1.0, -zb), (j, -1.0, -zb)],
                                S.WHITE)
    return bld.scene("depth-of-field", FRUSTUM, clear_color=(0.0, 0.0, 0.0, 1.0), depth_test=True,
                     description="depth of field: five squares at distances 2, 3, 5, 8, 13 over a "
                                 "checkerboard floor")


def square_scene(depth: float, half: float, centre=(0.0, 0.0), colour=S.WHITE, frustum=FRUSTUM) -> S.Scene:
    """One upright square facing the viewer at eye distance `depth`, `half` eye units half-wide,
    centred at eye (x, y) = centre: the tests' point-like object."""
    depth, half = check_positive("depth", depth), check_positive("half", half)
    cx, cy = (float(c) for c in centre)
    bld = S._Builder()
    bld.polygon([(cx - half, cy - half, -depth), (cx + half, cy - half, -depth),
                 (cx + half, cy + half, -depth), (cx - half, cy + half, -depth)], colour)
    return bld.scene("square", frustum, clear_color=(0.0, 0.0, 0.0, 1.0), depth_test=True,
                     description=f"a square {2 * half} eye units across at distance {depth}")


# ------------------------------------------------------------------------------ the generators


def lens_pass(w: TraceWriter, frustum, pix, lensd, focal: float) -> None:
    """Appendix B: the projection becomes genwindow(frustum, pixdx, pixdy, lensdx, lensdy, focal)."""
    w.cmd("matrix_mode", "projection")
    w.cmd("genwindow", *frustum, float(pix[0]), float(pix[1]), float(lensd[0]), float(lensd[1]), float(focal))
    w.cmd("matrix_mode", "modelview")


def write_depth_of_field(path, *, scene: S.Scene | None = None, offsets=None, pattern_options: dict | None = None,
                         **options) -> dict:
    """Write a depth-of-field trace (see the module docstring); returns the header's meta.

    options: DepthOfFieldOptions by name (samples, pattern, aperture, focal_distance, lens, subpixel,
    subpixel_pattern, iterations, seed, size, accum), whose declarations give each one's default and
    range. scene: a scenes.Scene (default dof_scene()). offsets: explicit (n, 2) lens offsets in eye
    units instead of the pattern (then samples, pattern and aperture are not used for them; n
    passes). pattern_options go to patterns.make, with iterations when it is given.
    """
    o = DepthOfFieldOptions(**options)
    pattern_options = with_option(pattern_options, "iterations", o.iterations)
    sc = dof_scene() if scene is None else scene
    if not isinstance(sc, S.Scene):
        raise GeneratorError("scene must be a scenes.Scene (or None for the depth-of-field scene)")
    if offsets is None:
        samples = o.samples
        lensd = P.in_own_order(lens_offsets(samples, o.pattern, o.aperture, o.seed, o.lens, pattern_options),
                               o.seed, LENS_STREAM)
        source = o.pattern
    else:
        lensd = check_points(offsets, "offsets")
        samples = check_int("samples", len(lensd), 1, O.MAX_PASSES)
        source = "given"
    pix = (P.in_own_order(P.make(o.subpixel_pattern, samples, o.seed + 1), o.seed, SUBPIXEL_STREAM) if o.subpixel
           else np.zeros((samples, 2)))
    weights, scale, rule = equal_weights(samples, accum_config(o.accum))
    coc = {f"{d:g}": circle_of_confusion(sc.frustum, o.size, d, o.focal_distance, o.aperture)
           for d, _, _ in SQUARES} if scene is None else {}
    meta = {"technique": "depth-of-field", "scene": sc.name, "samples": samples, "pattern": source,
            "pattern_options": pattern_options, "lens": o.lens, "aperture": o.aperture,
            "focal_distance": o.focal_distance, "seed": o.seed, "size": o.size, "accum_preset": o.accum,
            "subpixel": o.subpixel, "subpixel_pattern": o.subpixel_pattern if o.subpixel else None,
            "order_streams": {"subpixel": [o.seed, SUBPIXEL_STREAM] if o.subpixel else None,
                              "lens": [o.seed, LENS_STREAM] if offsets is None else None},
            "lens_offsets": [[float(x), float(y)] for x, y in lensd],
            "subpixel_offsets": [[float(x), float(y)] for x, y in pix],
            "weights": [float(x) for x in weights], "return_scale": scale, "weight_rule": rule,
            "circle_of_confusion_px": coc, "triangles_per_pass": sc.triangles}
    desc = (f"depth of field: {sc.name}, {samples} {source} lens samples, aperture {o.aperture}, focal distance "
            f"{o.focal_distance}, seed {o.seed}")

    def one_pass(w, k):
        lens_pass(w, sc.frustum, pix[k], lensd[k], o.focal_distance)
        w.cmd("clear", ["color", "depth"])
        draw(w, sc)

    return write_passes(path, o.size, desc, meta, lambda w: begin_trace(w, sc, o.size), weights, scale, one_pass)


def summary(meta: dict) -> str:
    """What a depth-of-field trace holds, for `archsim generate`'s one line."""
    return (f"{meta['samples']} {meta['pattern']} lens samples, aperture {meta['aperture']}, "
            f"focal distance {meta['focal_distance']}")


def write_pinhole(path, scene: S.Scene | None = None, size: int = O.Common.size) -> dict:
    """The scene drawn once through window() (no lens, no accumulation); returns the meta."""
    size = check_size(size)
    sc = dof_scene() if scene is None else scene
    meta = {"technique": "pinhole", "scene": sc.name, "size": size}
    with TraceWriter(Path(path), (size, size), description=f"pinhole: {sc.name}", meta=meta) as w:
        begin_trace(w, sc, size)
        w.cmd("clear", ["color", "depth"])
        draw(w, sc)
        w.cmd("swap")
    return meta
