"""Sample weights for the accumulation buffer: the box, and the three Gaussians of section 3.4.

A pass rendered with sub-pixel offset d is added to the accumulation buffer with a weight; a filter
is the choice of those weights (and, for the third way, of a small kernel per pass). Every filter
here returns weights that sum to 1, so the accumulated image needs RETURN with scale 1.

- box: every sample 1/n (section 3.3). The paper's own recipe is weight 1 per pass and RETURN with
  scale 1/n, which keeps the sums exact integers; the two are the same filter.
- gaussian_weights ("first way"): samples evenly distributed around the pixel centre, each weighted
  by the Gaussian of its offset, normalised to sum 1.
- importance_weights ("second way"): samples distributed as the Gaussian (patterns.gaussian), each
  weighted equally. The filter lives in where the samples are, not in the weights.
- convolution_kernels ("third way"): each pass is convolved by a size x size kernel computed from its
  offset before it is added (see convolution_kernel for the sign convention).

The Gaussian is exp(-r**2 / (2 sigma**2)), sigma in pixels. The paper gives no sigma or support; the
defaults are pbrt-v4's GaussianFilter (sigma 0.5, radius 1.5): radius 1.5 is also exactly the reach of
the third way's 3x3 kernel over offsets in the pixel, so the three ways filter with one Gaussian,
truncated to the same 3 x 3 pixel square. Unlike pbrt, the value at the radius is not subtracted.

quantise() gives the weights as the accumulation hardware holds them (weight_frac_bits fixed point,
archsim.memory.accumulation_buffer), so a generator can say how far from 1 their sum really is.
"""

from __future__ import annotations

from fractions import Fraction
from typing import NamedTuple

import numpy as np

from archsim.core.fixedpoint import Rounding, round_fraction
from archsim.generators import GeneratorError, call_with_options, check_int, check_points, check_positive, lookup

SIGMA = 0.5  # pixels: pbrt-v4's GaussianFilter default (the paper gives none)
RADIUS = 1.5  # pixels: pbrt-v4's default radius, and the reach of a 3x3 kernel over offsets in the pixel


def gauss(x, y, sigma: float) -> np.ndarray:
    """The unnormalised Gaussian exp(-(x**2 + y**2) / (2 sigma**2)), 1 at the centre."""
    return np.exp(-(np.square(x) + np.square(y)) / (2.0 * sigma * sigma))


def box(points) -> np.ndarray:
    """Equal weights 1/n: the box filter over whatever region the samples cover (section 3.3)."""
    n = len(check_points(points))
    return np.full(n, 1.0 / n)


def gaussian_weights(points, sigma: float = SIGMA) -> np.ndarray:
    """The first way: each sample weighted by the Gaussian of its offset, normalised to sum 1.

    The samples should be evenly distributed over the filter's support, e.g. a pattern spread over
    the 3 x 3 pixels around the centre (relaxation(n, seed) * 2 * RADIUS, which stays even because
    the relaxation pattern tiles). Samples confined to the pixel give a Gaussian truncated to it.
    """
    p = check_points(points)
    w = gauss(p[:, 0], p[:, 1], check_positive("sigma", sigma))
    return w / w.sum()


def importance_weights(points) -> np.ndarray:
    """The second way: Gaussian-distributed samples (patterns.gaussian), weighted equally.

    The weights are the box's; this function exists so that a generator says which method it uses.
    """
    return box(points)


def convolution_kernel(dx: float, dy: float, sigma: float = SIGMA, size: int = 3) -> np.ndarray:
    """The third way's kernel for one pass, unnormalised: k[j, i] = gauss(i - dx, j - dy, sigma).

    i and j run over -(size // 2) .. size // 2; row j of the array is the y offset (y up, as the
    framebuffer stores rows), column i the x offset: k[j + size // 2, i + size // 2].

    Sign convention. (dx, dy) is the pass's sub-pixel offset as subpixmap() (appendix A) takes it:
    the image moves by +(dx, dy) pixels, so the pass's pixel (x, y) holds the scene's point sample
    at (x - dx, y - dy). The kernel is applied as OpenGL's glConvolutionFilter2D applies one (a
    correlation: the output reads its neighbours),

        accumulated(x, y) += sum over i, j of k[j, i] * pass(x + i, y + j),

    so the sample that pass(x + i, y + j) holds, at offset (i - dx, j - dy) from pixel (x, y), gets
    exactly the Gaussian of that offset. Applied as a true convolution (pass(x - i, y - j)), use the
    kernel flipped, k[::-1, ::-1].

    A single pass's kernel is meaningful only relative to the others': convolution_kernels()
    normalises them together.
    """
    sigma = check_positive("sigma", sigma)
    size = check_int("size", size, 1)
    if size % 2 == 0:
        raise GeneratorError(f"size must be odd (the kernel is centred on the pixel), got {size}")
    taps = np.arange(size, dtype=np.float64) - size // 2
    return gauss(taps[None, :] - float(dx), taps[:, None] - float(dy), sigma)


def convolution_kernels(points, sigma: float = SIGMA, size: int = 3) -> np.ndarray:
    """The third way for every pass: an (n, size, size) array of kernels that sums to 1 over all.

    Normalisation. The accumulated pixel is a weighted sum of point samples at the offsets
    u = (i - dx, j - dy) over every pass d and tap (i, j); each weight is gauss(u) divided by one
    constant, the sum over all passes and taps. That is the first way's Gaussian on the combined
    samples, so the filter is the Gaussian itself: with a regular pattern the offsets u are a regular
    grid over the 3 x 3 pixels and the result equals gaussian_weights() on that grid. Normalising
    each pass's kernel to 1/n instead would multiply the samples of pass d by 1 / (n * sum_ij k_d),
    which depends on d (where the offset puts the taps under the Gaussian), so the combined filter
    would be a Gaussian modulated by a pixel-periodic factor: biased. The cost is that each pass's
    kernel sums to slightly more or less than 1/n.
    """
    p = check_points(points)
    k = np.stack([convolution_kernel(dx, dy, sigma, size) for dx, dy in p])
    return k / k.sum()


class Quantised(NamedTuple):
    """Weights as the accumulation hardware uses them."""

    raw: np.ndarray  # int64: the weight in fixed point, raw / 2**frac_bits
    weights: np.ndarray  # float64: raw / 2**frac_bits (exact while |raw| < 2**53)
    sum_error: Fraction  # sum(weights) - sum(the weights given), exactly


def quantise(weights, frac_bits: int, rounding: Rounding = Rounding.NEAREST_AWAY) -> Quantised:
    """The weights as ACCUMULATE holds them: round(w * 2**frac_bits), with the hardware's rounding.

    The same conversion as archsim.memory.accumulation_buffer's FixedArithmetic.weight (the float64 weight
    as an exact Fraction, scaled and rounded once; the vgx preset: 16 bits, nearest with ties away
    from zero), without its clamp to [-256, 256], which no normalised weight reaches. Each weight
    moves by at most half a unit in the last place, so n weights' sum moves by at most n *
    2**-(frac_bits + 1).
    """
    frac_bits = check_int("frac_bits", frac_bits, 0, 40)  # 40: raw fits int64 for any |w| < 2**22
    w = np.asarray(weights, dtype=np.float64)
    if not np.all(np.isfinite(w)):
        raise GeneratorError("weights must be finite")
    exact = [Fraction(float(x)) for x in w.ravel()]
    raw = np.array([round_fraction(x * (1 << frac_bits), Rounding(rounding)) for x in exact],
                   dtype=np.int64).reshape(w.shape)
    error = Fraction(int(raw.sum()), 1 << frac_bits) - sum(exact, Fraction(0))
    return Quantised(raw, np.ldexp(raw.astype(np.float64), -frac_bits), error)


FILTERS = {
    "box": box,
    "gaussian": gaussian_weights,
    "importance": importance_weights,
    "convolution": convolution_kernels,
}


def make(name: str, points, **options) -> np.ndarray:
    """FILTERS[name](points, **options); unknown names and options are errors that name them.

    Returns (n,) weights, or (n, size, size) kernels for "convolution".
    """
    return call_with_options("filter", name, lookup(FILTERS, "filter", name), (points,), options)
