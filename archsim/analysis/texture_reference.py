"""Ground truth for texture antialiasing: the checker floor's texture integrated over each pixel, in float64.

The texture-antialias technique (archsim/generators/texture_antialias.py) antialiases a minified
texture two ways, mipmapping in one pass and supersampling a nearest-sampled texture by accumulating
passes at sub-pixel offsets. Both estimate one image: at every pixel, the average over the pixel
square of what the floor shows at each point of it, the box filter of the texture as the scene
projects it (supersampling converges to it as the passes grow; mipmapping approximates it in one
lookup, its box-filtered levels and trilinear blend being the classic approximation of that
footprint). This module computes that average without any part of the simulated machine: no
projection matrix, no rasteriser, no texture unit, no 8-bit rounding of coordinates.

Each sample point (px, py) of the window (pixel [j, i] is [i, i + 1] x [j, j + 1], row 0 at the
bottom, as reference.py's conventions) is a ray from the eye through the near plane at
x = l + (r - l) px / size, y = b + (t - b) py / size (the generator's frustum, near 1). It meets the
floor y = -EYE_HEIGHT at eye distance q = EYE_HEIGHT / -y (y < 0), the point (x q, -EYE_HEIGHT, -q);
where q lies in [FLOOR_NEAR, FLOOR_FAR] and |x q| <= FLOOR_HALF the floor's texture coordinates are
(x q / TILE, q / TILE) and its colour the texel that GL's nearest filter picks at them with wrap
repeat (texel floor(s n) mod n, row floor(t n) mod n of the n x n textures.checker), divided by 255;
elsewhere the sky (the clear colour). The floor is a plane and the texture is exact: the only
approximation is the integral over the pixel, by sampling.

Sampling and its error: per pixel per_axis x per_axis stratified samples (one uniform point in each
cell of the grid, numpy's default Generator seeded with [seed, row of cells]), averaged. As
integrals.reference_for does, two independent halves (seeds 1 and 2) are computed; the reference is
their mean and its stated error bound is the rms of half their difference over every pixel and
component, in 8-bit levels (the rms error of the mean of two independent estimates). At 128 pixels
and 48 x 48 samples per half the bound is 0.20 levels (reports/texture-antialiasing
states the measured value), below the 0.29-level rms of 8-bit rounding that every archsim image has.
Reference.edge marks the pixels whose samples were not all one colour (where antialiasing has work).
"""

from __future__ import annotations

import math

import numpy as np

from archsim.analysis.integrals import IntegralReference
from archsim.analysis.reference import _digest

TEXTURE_REFERENCE_VERSION = "1"
PER_AXIS = 48  # samples per pixel along each axis, in each of the two halves


def _sample_half(size: int, per_axis: int, seed: int):
    """(image (size, size, 3) float64, edge (size, size) bool) of one half (module docstring)."""
    from archsim.generators import texture_antialias as TA

    l, r, b, t, near, _ = TA.FRUSTUM
    tex = TA.floor_texture().astype(np.float64) / 255.0
    n = tex.shape[0]
    sky = np.asarray(TA.SKY[:3], np.float64)
    j, i = np.meshgrid(np.arange(size, dtype=np.float64), np.arange(size, dtype=np.float64), indexing="ij")
    total = np.zeros((size, size, 3))
    lo = np.full((size, size), np.inf)
    hi = np.full((size, size), -np.inf)
    sky_seen = np.zeros((size, size), bool)
    for cy in range(per_axis):
        rng = np.random.default_rng([seed, cy])
        for cx in range(per_axis):
            jit = rng.random((2, size, size))
            px = i + (cx + jit[0]) / per_axis
            py = j + (cy + jit[1]) / per_axis
            xe = (l + (r - l) * px / size) / near
            ye = (b + (t - b) * py / size) / near
            with np.errstate(divide="ignore", invalid="ignore"):
                q = np.where(ye < 0.0, TA.EYE_HEIGHT / -ye, np.inf)
            x = xe * q
            on = (q >= TA.FLOOR_NEAR) & (q <= TA.FLOOR_FAR) & (np.abs(x) <= TA.FLOOR_HALF)
            qs = np.where(on, q, 0.0)
            s_i = np.floor(np.where(on, x, 0.0) / TA.TILE * n).astype(np.int64) % n
            t_i = np.floor(qs / TA.TILE * n).astype(np.int64) % n
            value = tex[t_i, s_i]
            grey = np.where(on, value, np.nan)
            total += np.where(on[..., None], value[..., None], sky)
            lo = np.fmin(lo, grey)
            hi = np.fmax(hi, grey)
            sky_seen |= ~on
    m = per_axis * per_axis
    floor_seen = np.isfinite(lo)
    edge = (floor_seen & (hi > lo)) | (floor_seen & sky_seen)
    return total / m, edge


_CACHE: dict[str, IntegralReference] = {}


def reference_key(size: int, per_axis: int) -> str:
    from archsim.generators import texture_antialias as TA

    parts = {"texture_reference": TEXTURE_REFERENCE_VERSION, "size": int(size), "per_axis": int(per_axis),
             "frustum": repr(TA.FRUSTUM), "floor": repr((TA.EYE_HEIGHT, TA.FLOOR_NEAR, TA.FLOOR_FAR, TA.FLOOR_HALF,
                                                        TA.TILE)), "sky": repr(TA.SKY)}
    return _digest(parts, {"texture": TA.floor_texture()})


def reference_for(options: dict, per_axis: int = PER_AXIS) -> IntegralReference:
    """The box-filtered floor at the options' size (the filter, samples, pattern and seed do not change
    it): the mean of two sampled halves, with their measured error bound; once per process per size."""
    from archsim.generators.texture_antialias import TextureAntialiasOptions

    size = TextureAntialiasOptions(**options).size
    key = reference_key(size, per_axis)
    if key not in _CACHE:
        a, ea = _sample_half(size, per_axis, 1)
        b, eb = _sample_half(size, per_axis, 2)
        bound = 255.0 * math.sqrt(float(np.mean(((a - b) / 2.0) ** 2)))
        _CACHE[key] = IntegralReference((a + b) / 2.0, ea | eb, "sampled", 2 * per_axis * per_axis, key, bound)
    return _CACHE[key]
