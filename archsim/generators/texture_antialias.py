"""Texture antialiasing two ways, as one trace generator: mipmapping, or supersampling by accumulation.

A texture minified under perspective aliases: a checker floor receding to the horizon, sampled at
one texel per pixel with the nearest filter, breaks into moire where many checks fall in one pixel.
The two remedies compared (configs/sweeps/texture-antialiasing.toml, reports/texture-antialiasing/):
- mipmapping, one pass: filter linear_mipmap_linear (trilinear; generate_mipmap's box-filtered levels),
  samples 1 (pattern regular: the one pass at the pixel centre);
- supersampling by accumulation: filter nearest (no mipmaps), `samples` passes, each through
  subpixmap (appendix A) with its own sub-pixel offset from `pattern` (jittered by default),
  accumulated with equal weight as antialias.py does (antialias.equal_weights).
Both are the same generator: any texture filter with any number of passes (mipmapping and
supersampling together is filter linear_mipmap_linear with samples > 1).

The scene (FloorScene constants, which archsim/analysis/texture_reference.py reads to rebuild it):
the eye EYE_HEIGHT above an infinite-looking floor and looking level along -z through the frustum of
scenes.checkerboard (left/right +-1, bottom -1, top 0.5 at near 1: the horizon two thirds up the
window). The floor is one quad from z = -FLOOR_NEAR to -FLOOR_FAR, x within +-FLOOR_HALF (beyond the
frustum's sides at every depth), with texture coordinates (x / TILE, -z / TILE), wrap repeat, the
texture textures.checker(TEXTURE_SIZE, CHECKS) (l8: dark 40, light 230, a check TILE / CHECKS eye
units across), tex_env replace, unlit: each fragment's colour is the texel's. Above the floor's far
edge the clear colour SKY. At 128 pixels (the sweep's size) a check is less than a pixel tall from about 6.5 eye units
on: most of the floor is minified, much of it far beyond one check a pixel.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from archsim.core.trace import TEXTURE_FILTERS
from archsim.generators import options as O
from archsim.generators import patterns as P
from archsim.generators import scenes as S
from archsim.generators import textures as TX
from archsim.generators.antialias import accum_config, begin_trace, equal_weights, subpixel, write_passes

FRUSTUM = (-1.0, 1.0, -1.0, 0.5, 1.0, 401.0)
EYE_HEIGHT = 1.0
FLOOR_NEAR, FLOOR_FAR = 0.5, 200.0  # the bottom edge of the view meets the floor at EYE_HEIGHT / 1
FLOOR_HALF = FLOOR_FAR + 1.0  # wider than the 90-degree frustum at the far edge
TILE = 4.0  # eye units per texture repeat
TEXTURE_SIZE, CHECKS = 256, 8  # 32 texels a check: about one texel a pixel where the floor is nearest
DARK, LIGHT = 40, 230
SKY = (0.5, 0.6, 0.8, 1.0)
TEXTURE_NAME = 1


@dataclass(frozen=True)
class TextureAntialiasOptions(O.Common):
    """The options of write_texture_antialias and `archsim generate texture-antialias`."""

    samples: int = O.passes(16, "passes, each at its own sub-pixel offset, accumulated with equal weight; 1: one pass "
                            "(mipmapping alone)")
    filter: str = O.option("nearest", "-", "the floor texture's minification filter: nearest (no mipmaps), the "
                           "supersampling method; linear_mipmap_linear, mipmapping; any GL filter",
                           choices=TEXTURE_FILTERS)
    pattern: str = O.pattern("jittered", "the sub-pixel pattern (regular with samples 1: the pixel centre)")
    seed: int = O.seed("seed of the sub-pixel pattern")


def floor_scene() -> tuple[S.Scene, np.ndarray]:
    """(the floor quad as a scenes.Scene: white, depth test off, clear colour SKY; its texture coordinates)."""
    y = -EYE_HEIGHT
    v = np.array([[-FLOOR_HALF, y, -FLOOR_NEAR], [FLOOR_HALF, y, -FLOOR_NEAR], [FLOOR_HALF, y, -FLOOR_FAR],
                  [-FLOOR_HALF, y, -FLOOR_FAR]], np.float64)
    sc = S.Scene("texture-floor", v, np.ones((4, 3)), np.array([0, 1, 2, 0, 2, 3], np.int32), FRUSTUM,
                 clear_color=SKY, depth_test=False,
                 description="a checker-textured floor receding to the horizon")
    return sc, np.column_stack([v[:, 0] / TILE, -v[:, 2] / TILE])


def floor_texture() -> np.ndarray:
    return TX.checker(TEXTURE_SIZE, CHECKS, (DARK,), (LIGHT,))


def mag_filter(filter: str) -> str:
    """The magnification filter that goes with a minification filter: nearest for the nearest ones."""
    return "nearest" if filter.startswith("nearest") else "linear"


def write_texture_antialias(path, **options) -> dict:
    """Write a texture-antialiasing trace (see the module docstring); returns the header's meta.

    options: TextureAntialiasOptions by name (samples, filter, pattern, seed, size, accum)."""
    o = TextureAntialiasOptions(**options)
    sc, texcoord = floor_scene()
    offsets = P.make(o.pattern, o.samples, o.seed)
    weights, scale, rule = equal_weights(o.samples, accum_config(o.accum))
    meta = {"technique": "texture-antialias", "samples": o.samples, "filter": o.filter, "pattern": o.pattern,
            "seed": o.seed, "size": o.size, "accum_preset": o.accum,
            "offsets": [[float(x), float(y)] for x, y in offsets], "weights": [float(x) for x in weights],
            "return_scale": scale, "weight_rule": rule, "texture": {"size": TEXTURE_SIZE, "checks": CHECKS,
                                                                    "tile": TILE, "dark": DARK, "light": LIGHT}}
    desc = f"texture antialiasing: checker floor, filter {o.filter}, {o.samples} {o.pattern} passes, seed {o.seed}"

    def begin(w):
        begin_trace(w, sc, o.size)
        TX.load(w, TEXTURE_NAME, floor_texture(), "l8", o.filter, mag_filter(o.filter))
        w.cmd("tex_env", "replace")
        w.cmd("enable", "texture_2d")

    def one_pass(w, k):
        subpixel(w, sc, *offsets[k])
        w.cmd("clear", ["color"])
        w.cmd("draw_elements", "triangles", sc.indices, {**sc.arrays, "texcoord": texcoord})

    return write_passes(path, o.size, desc, meta, begin, weights, scale, one_pass)


def summary(meta: dict) -> str:
    """What a texture-antialias trace holds, for `archsim generate`'s one line."""
    return f"checker floor, filter {meta['filter']}, {meta['samples']} {meta['pattern']} passes"
