"""Procedural texture images for the texturing generators, and the commands that load one.

No downloaded data: every image is made here with numpy from a few constants, deterministically (no
random numbers), as uint8 arrays in the trace's layout (rows from t = 0 up, archsim.core.trace's
tex_image_2d).

- checker(size, checks, dark, light): a checkerboard of checks x checks squares, each size / checks
  texels across, texel (0, 0) in a `dark` square; grey (l8, 2-D) or coloured (rgb8, (size, size, 3)).
- sphere_environment(size): a sphere map (GL 1.1 section 2.10.4) of a simple outdoor scene, the image
  a perfectly mirrored sphere shows an orthographic viewer looking down -z (environment()'s docstring
  says exactly what is in it).
- load(w, name, image, format, min_filter, mag_filter, wrap): the commands that make texture object
  `name` hold the image, with generated mipmaps when the minification filter needs them.
"""

from __future__ import annotations

import numpy as np

from archsim.generators import GeneratorError, check_int
from archsim.core.trace import TEXTURE_FILTERS, TraceWriter

MIPMAP_FILTERS = tuple(f for f in TEXTURE_FILTERS if "mipmap" in f)


def _power_of_two(what: str, value, lo: int = 1) -> int:
    n = check_int(what, value, lo, 1 << 12)
    if n & (n - 1):
        raise GeneratorError(f"{what} must be a power of two, got {n}")
    return n


def checker(size: int = 64, checks: int = 8, dark=(40,), light=(230,)) -> np.ndarray:
    """size x size texels of checks x checks squares (size / checks texels each), texel (0, 0) dark.

    dark and light: 1 value (an l8 image, shape (size, size)) or 3 (rgb8, (size, size, 3)), 0..255.
    """
    size = _power_of_two("size", size, 2)
    checks = _power_of_two("checks", checks)
    if checks > size:
        raise GeneratorError(f"checks must be at most size ({size}), got {checks}")
    i = np.arange(size) // (size // checks)
    odd = ((i[:, None] + i[None, :]) % 2).astype(bool)
    d, li = np.asarray(dark, np.uint8), np.asarray(light, np.uint8)
    img = np.where(odd[..., None], li, d)
    return img[..., 0] if img.shape[-1] == 1 else img


# The sphere map's world, as directions R = (x, y, z) from the sphere's centre in eye coordinates
# (y up, the viewer on +z): SUN and LAMPS as (unit direction, angular radius in radians, rgb 0..1).
SKY_ZENITH = np.array([0.20, 0.40, 0.85])
SKY_HORIZON = np.array([0.80, 0.88, 1.00])
GROUND_NEAR = np.array([0.60, 0.45, 0.30])  # just below the horizon
GROUND_NADIR = np.array([0.25, 0.17, 0.10])


def _unit(v) -> np.ndarray:
    v = np.asarray(v, np.float64)
    return v / np.linalg.norm(v)


FEATURES = (
    (_unit((-0.55, 0.60, 0.58)), 0.30, np.array([1.00, 0.95, 0.70])),  # the sun: upper left, towards the viewer
    (_unit((0.80, 0.15, 0.59)), 0.22, np.array([1.00, 0.15, 0.10])),  # a red lamp, right, just above the horizon
    (_unit((0.20, -0.40, 0.89)), 0.25, np.array([0.10, 0.95, 0.90])),  # a cyan lamp on the ground, lower right
)


def environment(directions: np.ndarray) -> np.ndarray:
    """rgb in [0, 1] of the world seen along unit directions (..., 3), eye coordinates.

    Above the horizon (y > 0) the sky: SKY_HORIZON at y = 0 blending to SKY_ZENITH at y = 1 as
    sqrt(y) (a bright band at the horizon, deep blue overhead); below it the ground: GROUND_NEAR at y = 0
    to GROUND_NADIR at y = -1, linearly in -y; so the horizon is one sharp edge between pale sky and
    brown ground. On top, three discs of constant colour (FEATURES): wherever the angle between the
    direction and a feature's direction is below its radius, the feature's colour replaces the rest.
    """
    d = np.asarray(directions, np.float64)
    y = d[..., 1:2]
    up = np.sqrt(np.clip(y, 0.0, 1.0))
    sky = SKY_HORIZON * (1.0 - up) + SKY_ZENITH * up
    down = np.clip(-y, 0.0, 1.0)
    ground = GROUND_NEAR * (1.0 - down) + GROUND_NADIR * down
    out = np.where(y > 0.0, sky, ground)
    for direction, radius, colour in FEATURES:
        inside = (d @ direction) > np.cos(radius)
        out = np.where(inside[..., None], colour, out)
    return out


def sphere_directions(size: int) -> np.ndarray:
    """(size, size, 3) the reflected direction at each texel centre of a sphere map, rows from t = 0 up.

    GL's sphere map (GL 1.1 eq. 2.6) gives the reflection r of the view vector (0, 0, -1) about the
    normal n the texture coordinate (s, t) = (r_x / m + 1/2, r_y / m + 1/2), m = 2 sqrt(r_x**2 + r_y**2
    + (r_z + 1)**2). Inverted: x = 2 s - 1, y = 2 t - 1 are n_x and n_y of the unit normal, n_z =
    sqrt(1 - x**2 - y**2), and r = (2 n_z n_x, 2 n_z n_y, 2 n_z**2 - 1). Texels outside the disc of
    radius 1 - 1/(2 size) (never reached by a sphere's own normals, only by a filter's footprint at
    the rim) take the direction of the point at that radius along their own radius, so the rim's
    colours continue outward (at the rim itself every direction tends to straight ahead, (0, 0, -1)).
    """
    size = _power_of_two("size", size, 2)
    c = (np.arange(size) + 0.5) / size * 2.0 - 1.0
    x, y = np.meshgrid(c, c)  # y from row 0 (t near 0) up
    r = np.sqrt(x * x + y * y)
    rim = 1.0 - 0.5 / size
    scale = np.where(r > rim, rim / np.maximum(r, 1e-300), 1.0)
    nx, ny = x * scale, y * scale
    nz = np.sqrt(np.clip(1.0 - nx * nx - ny * ny, 0.0, 1.0))
    return np.stack([2.0 * nz * nx, 2.0 * nz * ny, 2.0 * nz * nz - 1.0], axis=-1)


def sphere_environment(size: int = 128) -> np.ndarray:
    """The rgb8 sphere map (size, size, 3) of environment(): each texel environment(sphere_directions)
    at its centre, times 255, rounded to nearest."""
    return np.rint(environment(sphere_directions(size)) * 255.0).astype(np.uint8)


def load(w: TraceWriter, name: int, image: np.ndarray, format: str, min_filter: str, mag_filter: str = "linear",
         wrap: str = "repeat") -> None:
    """Make texture object `name` hold image (level 0; generate_mipmap when min_filter is a mipmap
    filter) with these filters and wrap on both axes; leaves it bound."""
    w.cmd("bind_texture", int(name))
    w.cmd("tex_image_2d", 0, format, image)
    if min_filter in MIPMAP_FILTERS:
        w.cmd("generate_mipmap")
    w.cmd("tex_parameter", "min_filter", min_filter)
    w.cmd("tex_parameter", "mag_filter", mag_filter)
    w.cmd("tex_parameter", "wrap_s", wrap)
    w.cmd("tex_parameter", "wrap_t", wrap)
