"""Scenes for the technique generators: geometry as numpy arrays, and the frustum to view it with.

No traces are written here. A Scene is what one pass draws: triangles (vertex, colour and index
arrays for draw_elements), in eye coordinates (the modelview matrix is the identity, or a translation
for moving parts), the perspective frustum (left, right, bottom, top, near, far) that window() and
subpixmap() of appendix A take, the clear colour and whether the depth test is on. Every polygon is
flat-shaded with one colour (its vertices are not shared with other polygons, so the provoking
vertex's colour is the polygon's whatever the provoking rule).

- checkerboard(squares): Figure 6's "infinite perspective checker-board" (reconstruction, see its
  docstring).
- polygons(): Figures 2 and 3's "point sampled polygons" (reconstruction, see its docstring).
- motion_square(): Figure 7's stand-in for motion blur: a static bar, a static post behind the
  square's path, and a square that the generators move along x with a translation (motion.py).
- edge(angle, offset): one straight edge across the window, white on one side and black on the
  other: the random edges of the error-slope study (how fast the antialiasing error falls with the
  number of samples, archsim.analysis.reference).

make(name, **options) builds a scene of SCENES by name; unknown names and options are errors.
"""

from __future__ import annotations

import math
import numbers
from dataclasses import dataclass

import numpy as np

from archsim.generators import GeneratorError, call_with_options, check_int, check_positive, lookup

WHITE = (1.0, 1.0, 1.0)
BLACK = (0.0, 0.0, 0.0)


@dataclass(frozen=True)
class Scene:
    """Triangles in eye coordinates, flat colours, and how to view them."""

    name: str
    vertex: np.ndarray  # float64 (n, 3), eye coordinates
    color: np.ndarray  # float64 (n, 3), 0..1
    indices: np.ndarray  # int32 (3 t,), triangles
    frustum: tuple[float, float, float, float, float, float]  # left, right, bottom, top, near, far
    clear_color: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 1.0)
    depth_test: bool = True
    description: str = ""

    @property
    def arrays(self) -> dict:
        return {"vertex": self.vertex, "color": self.color}

    @property
    def triangles(self) -> int:
        return len(self.indices) // 3


class _Builder:
    """Collects flat-coloured convex polygons (fanned into triangles, vertices not shared)."""

    def __init__(self):
        self.v: list = []
        self.c: list = []
        self.i: list = []

    def polygon(self, points, colour) -> None:
        base = len(self.v)
        self.v.extend(tuple(float(a) for a in p) for p in points)
        self.c.extend([tuple(colour)] * len(points))
        for k in range(1, len(points) - 1):
            self.i.extend((base, base + k, base + k + 1))

    def scene(self, name, frustum, **kw) -> Scene:
        if not self.i:
            raise GeneratorError(f"scene {name!r} has no polygons")
        return Scene(name, np.array(self.v, np.float64), np.array(self.c, np.float64),
                     np.array(self.i, np.int32), tuple(float(f) for f in frustum), **kw)


CHECKERBOARD_SQUARES = 128  # the default depth: the far edge about a pixel below the horizon at 256 pixels
MAX_SQUARES = 4096


def checkerboard(squares: int = CHECKERBOARD_SQUARES, eye_height: float = 1.0) -> Scene:
    """Figure 6's infinite perspective checkerboard, as a finite board that reaches the horizon.

    The eye is `eye_height` above a ground plane of unit squares and looks level along -z. The
    frustum is near = 1, left/right = -1/+1 (90 degrees across), bottom = -1 and top = +0.5, so the
    horizon (eye height, y = 0 in the eye) lies two thirds of the way up the window and the ray
    through the bottom edge meets the ground at distance eye_height: the board starts there and runs
    `squares` squares deep. Its far edge is then eye_height / (eye_height + squares) of the near
    plane below the horizon: for 128 squares and a 256-pixel window 1.3 pixels, so the board ends
    within about a pixel of the horizon and looks infinite; beyond it is the background. Across,
    each row holds the squares that the 90-degree frustum sees (|x| <= the row's far distance, plus
    one square), so no triangle is spent outside the view: about squares**2 squares in all.

    Flat colours: the white squares are drawn as quads (two triangles each) on a black clear colour,
    which supplies the black squares and the sky; half the triangles of drawing both.
    Default 128 squares: 8,512 white squares, 17,024 triangles a pass.

    Most of them are smaller than the VGX can draw, on purpose. At 256 pixels the row of squares at
    distance z is 256 / 1.5 / (z (z + 1)) pixels tall, less than the 1/8-pixel snapping step from
    z = 37 on: the 92 farthest rows, which hold 91% of the triangles (they widen with distance). Snapped,
    most collapse to zero area and the poly engine drops them after the geometry engine has
    transformed them: 777,778 of the 1,089,566 triangles that reach the poly engine in the
    throughput sweep's 64-pass point (71%, out/sweeps/throughput-checkerboard's stats; which ones
    survive depends on each pass's sub-pixel offset). That is the scene's job, not an
    accident: Figure 6's board is "infinite", its far rows are where point sampling aliases worst
    (the squares shrink below a pixel, and a pass sees some and misses others), the reference
    integrates their true areas into the grey they average to, and a VGX drawing the board pays for
    transforming them as the model does. A board ending at z = 37 would look finite, and the
    checkerboard's throughput would then measure a different, fill-bound workload.
    """
    squares = check_int("squares", squares, 1, MAX_SQUARES)
    h = check_positive("eye_height", eye_height)
    b = _Builder()
    z0 = h  # the bottom of the frustum (y = -1 at near 1) meets the ground at distance h
    for k in range(squares):
        za, zb = z0 + k, z0 + k + 1
        reach = int(math.ceil(zb)) + 1
        for j in range(-reach, reach):
            if (j + k) % 2 == 0:
                b.polygon([(j, -h, -za), (j + 1, -h, -za), (j + 1, -h, -zb), (j, -h, -zb)], WHITE)
    far = 2.0 * (z0 + squares) + 1.0
    return b.scene("checkerboard", (-1.0, 1.0, -1.0, 0.5, 1.0, far), clear_color=(0.0, 0.0, 0.0, 1.0),
                   depth_test=False,
                   description=f"Figure 6: perspective checkerboard, {squares} unit squares deep, eye {h} above it")


# The polygons of Figures 2 and 3, in "screen" units u, v in [-1, 1] at eye distance d; see polygons().
_POLYGONS = (
    # (colour, [(u, v, d), ...]) back to front in the list, but depth-tested, so the order is free
    ((0.9, 0.2, 0.15), [(-0.85, -0.7, 3.0), (0.7, -0.55, 3.0), (-0.2, 0.85, 3.0)]),  # large red triangle
    ((1.0, 0.85, 0.1), [(0.05, -0.85, 2.2), (0.85, -0.15, 3.6), (0.25, 0.6, 3.6)]),  # yellow, pierces red
    ((0.15, 0.75, 0.25), [(-0.92, 0.12, 2.5), (0.92, 0.17, 2.5), (0.92, 0.29, 2.5), (-0.92, 0.22, 2.5)]),  # band
    ((0.2, 0.35, 1.0), [(-0.75, -0.88, 2.0), (0.82, 0.9, 2.0), (0.78, 0.92, 2.0)]),  # blue diagonal sliver
    ((0.95, 0.95, 0.95), [(-0.95, -0.36, 2.3), (0.65, -0.30, 2.3), (0.65, -0.292, 2.3)]),  # near-horizontal sliver
    ((0.8, 0.3, 0.9), [(0.3, 0.45, 2.8), (0.95, 0.5, 2.8), (0.9, 0.95, 2.8), (0.45, 0.8, 2.8)]),  # magenta quad
)


def polygons() -> Scene:
    """Figures 2 and 3's point-sampled polygons: a reconstruction (the paper shows only the image).

    Six flat-shaded convex polygons over a black background, depth-tested: a large red triangle; a
    yellow triangle whose vertices lie at different depths so that it pierces the red one (an
    intersection edge, which no area-sampling method gets right, section 3.1); a long green band
    whose edges are nearly horizontal (slope 1/37, the edges point sampling staircases worst); a
    blue diagonal sliver and a white, almost horizontal one, each at most a couple of pixels wide at
    256 x 256, which point sampling breaks into dashes (the thin polygons of section 3.1); and a
    magenta quad partly covered by the band. Vertices are given as screen fractions (u, v) in
    [-1, 1] at eye distance d and placed at (u d, v d, -d), so the frustum +-1 at near 1 shows them
    where (u, v) says whatever their depth.
    """
    b = _Builder()
    for colour, pts in _POLYGONS:
        b.polygon([(u * d, v * d, -d) for u, v, d in pts], colour)
    return b.scene("polygons", (-1.0, 1.0, -1.0, 1.0, 1.0, 10.0), clear_color=(0.0, 0.0, 0.0, 1.0),
                   depth_test=True, description="Figures 2 and 3: overlapping flat polygons with slivers "
                   "and near-horizontal edges (reconstruction)")


MOTION_DEPTH = 3.0  # eye distance of the motion scene's square and bar
POST_DEPTH = 4.0  # eye distance of the static post behind the square's path


def motion_square(size: float = 0.25) -> tuple[Scene, Scene]:
    """Figure 7's stand-in: (static, moving), both at eye distance MOTION_DEPTH, frustum +-1 at near 1.

    static: a grey bar across the lower quarter of the window, which stays sharp while the square
    blurs, and a dark green post standing in the square's path behind it (eye distance POST_DEPTH,
    screen x from 0.30 to 0.38 of the half width, the middle 90% of the height), so that the blurred
    square passes over a sharp static object, the contrast of the paper's Figure 7: where the square
    covers the post for part of the shutter, the post shows through in proportion. moving: a square
    `size` window widths across, centred in the window, two-coloured (an orange left half and a
    light-blue right half, so that the direction of motion is visible in the blur). The generators
    move it along x by translating the modelview matrix; the window is 2 * MOTION_DEPTH eye units
    wide at that depth.
    """
    size = check_positive("size", size)
    d, half = MOTION_DEPTH, size * MOTION_DEPTH  # window width at depth d is 2 d
    frustum = (-1.0, 1.0, -1.0, 1.0, 1.0, 10.0)
    s = _Builder()
    s.polygon([(-d, -0.75 * d, -d), (d, -0.75 * d, -d), (d, -0.55 * d, -d), (-d, -0.55 * d, -d)], (0.5, 0.5, 0.5))
    p = POST_DEPTH
    s.polygon([(0.30 * p, -0.45 * p, -p), (0.38 * p, -0.45 * p, -p), (0.38 * p, 0.45 * p, -p), (0.30 * p, 0.45 * p, -p)],
              (0.15, 0.45, 0.2))
    static = s.scene("motion-static", frustum)
    m = _Builder()
    m.polygon([(-half, -half, -d), (0.0, -half, -d), (0.0, half, -d), (-half, half, -d)], (1.0, 0.55, 0.1))
    m.polygon([(0.0, -half, -d), (half, -half, -d), (half, half, -d), (0.0, half, -d)], (0.55, 0.8, 1.0))
    moving = m.scene("motion-square", frustum)
    return static, moving


def window_width_at(scene: Scene, depth: float) -> float:
    """Eye units across the window at eye distance `depth` (the frustum's width scaled to it)."""
    left, right, _, _, near, _ = scene.frustum
    return (right - left) * depth / near


EDGE_DEPTH = 2.0  # eye distance of the edge scene's quad
EDGE_REACH = 8.0  # half-size of the edge scene's quad, in screen fractions: far beyond the window (+-1)


def _finite(what: str, value) -> float:
    if isinstance(value, bool) or not isinstance(value, numbers.Real) or not math.isfinite(value):
        raise GeneratorError(f"{what} must be a finite number, got {value!r}")
    return float(value)


def edge(angle: float = 30.0, offset: float = 0.0) -> Scene:
    """One straight edge across the window: a flat white quad over exactly one side of a line.

    The line runs at `angle` degrees from the window's x axis (counter-clockwise, y up) through the
    window centre shifted by `offset` window widths along its normal n = (-sin angle, cos angle); the
    white side is the one n points to (left of the direction (cos angle, sin angle)), the other side
    is the black clear colour. In window pixels of a size x size window the white region is
    {p : n . (p - (size/2, size/2)) >= offset * size}.

    The quad is a square EDGE_REACH screen fractions across on each side of the line (the window
    spans +-1), placed as polygons() places its vertices: screen fractions (u, v) at eye distance
    EDGE_DEPTH, (u d, v d, -d), under the frustum +-1 at near 1, so that screen placement is exact
    (no perspective distortion: every vertex has the same depth). The clipper cuts it to the window,
    so only the line itself is ever an edge. Depth test off. Two triangles (the quad's fan), whose
    shared diagonal is no edge: both are white.
    """
    angle, offset = _finite("angle", angle), _finite("offset", offset)
    a = math.radians(angle)
    t = (math.cos(a), math.sin(a))  # along the line
    n = (-t[1], t[0])  # its normal, towards the white side
    c, r, d = 2.0 * offset, EDGE_REACH, EDGE_DEPTH  # the window is 2 screen fractions across
    base = (c * n[0], c * n[1])  # the line's point nearest the window centre
    corners = [(base[0] + s * r * t[0] + h * n[0], base[1] + s * r * t[1] + h * n[1])
               for s, h in ((-1.0, 0.0), (1.0, 0.0), (1.0, r), (-1.0, r))]  # counter-clockwise
    b = _Builder()
    b.polygon([(u * d, v * d, -d) for u, v in corners], WHITE)
    return b.scene("edge", (-1.0, 1.0, -1.0, 1.0, 1.0, 10.0), clear_color=(0.0, 0.0, 0.0, 1.0),
                   depth_test=False, description=f"a straight edge at {angle} degrees, offset {offset} "
                   "window widths from the centre: white on one side, black on the other")


SCENES = {"checkerboard": checkerboard, "polygons": polygons, "edge": edge}


def make(name: str, **options) -> Scene:
    """SCENES[name](**options): the antialiasing scenes by name (checkerboard takes squares, eye_height;
    edge takes angle, offset)."""
    return call_with_options("scene", name, lookup(SCENES, "scene", name), (), options)
