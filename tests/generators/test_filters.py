"""Filters: weights sum to 1 as the hardware holds them, Gaussian symmetry, the convolution's sign and norm."""

import math
from fractions import Fraction

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from archsim.memory.accumulation_buffer import FixedArithmetic
from archsim.core.config import ACCUM_PRESETS, config_from_dict
from archsim.core.errors import ArchsimError
from archsim.core.fixedpoint import Rounding
from archsim.generators import filters as F
from archsim.generators import patterns as P

VGX = ACCUM_PRESETS["vgx"]
FRAC_BITS = VGX["weight_frac_bits"]  # 16
ROUNDING = Rounding(VGX["rounding"])  # nearest, ties away from zero


def weights_of(name: str, points: np.ndarray, sigma: float) -> np.ndarray:
    options = {"sigma": sigma} if name in ("gaussian", "convolution") else {}
    return F.make(name, points, **options)


# ------------------------------------------------------------------------------------------ sums


@settings(max_examples=60)
@given(st.sampled_from(sorted(F.FILTERS)), st.sampled_from(["regular", "relaxation", "jittered", "random"]),
       st.integers(1, 66), st.integers(0, 2**20), st.floats(0.2, 2.0))
def test_every_filters_quantised_weights_sum_to_one_within_the_format(name, pattern, n, seed, sigma):
    points = P.make(pattern, n, seed, **({"iterations": 50} if pattern == "relaxation" else {}))
    if name == "gaussian":
        points = points * 2 * F.RADIUS  # the first way spreads even samples over the support
    w = weights_of(name, points, sigma)
    assert math.isclose(w.sum(), 1.0, rel_tol=1e-12)
    q = F.quantise(w, FRAC_BITS, ROUNDING)
    total = Fraction(int(q.raw.sum()), 2**FRAC_BITS)
    assert abs(total - 1) <= Fraction(w.size, 2 ** (FRAC_BITS + 1))  # half an LSB per weight
    assert q.sum_error == total - sum(map(Fraction, w.ravel().tolist()), Fraction(0))


@given(st.integers(1, 300))
def test_box_weights_are_one_over_n_exactly(n):
    w = F.box(np.zeros((n, 2)))
    assert np.all(w == 1.0 / n)  # the correctly rounded 1/n
    q = F.quantise(w, FRAC_BITS, ROUNDING)
    assert np.all(q.raw == round(Fraction(2**FRAC_BITS, n)))  # every weight the same code
    if n & (n - 1) == 0:  # a power of two: 1/n is exact in the format and the sum is 1 exactly
        assert q.sum_error == 0 and q.raw.sum() == 2**FRAC_BITS


def test_importance_weights_are_equal_weights():
    p = P.gaussian(23, 4)
    assert np.array_equal(F.importance_weights(p), F.box(p))
    assert np.array_equal(F.make("importance", p), np.full(23, 1 / 23))


# ------------------------------------------------------------------------------------------ quantise


@given(st.lists(st.floats(-2.0, 2.0, allow_nan=False), min_size=1, max_size=20))
def test_quantise_is_what_the_accumulation_hardware_uses(ws):
    arith = FixedArithmetic(config_from_dict({}).accum)  # the vgx preset's datapath
    q = F.quantise(ws, FRAC_BITS, ROUNDING)
    assert q.raw.tolist() == [arith.weight(w)[0] for w in ws]
    assert np.array_equal(q.weights, q.raw / 2.0**FRAC_BITS)


def test_quantise_rounds_ties_away_from_zero():
    half = 2.0 ** -(FRAC_BITS + 1)
    q = F.quantise([half, -half, 3 * half, -3 * half, half / 2], FRAC_BITS, ROUNDING)
    assert q.raw.tolist() == [1, -1, 2, -2, 0]
    assert F.quantise([3 * half], FRAC_BITS, Rounding.NEAREST_EVEN).raw.tolist() == [2]
    assert F.quantise([half], FRAC_BITS, Rounding.NEAREST_EVEN).raw.tolist() == [0]
    assert F.quantise([[0.25, 0.75]], 2).raw.shape == (1, 2)  # any shape, kept


# ------------------------------------------------------------------------------------------ gaussian


@pytest.mark.parametrize("nx,ny", [(2, 2), (3, 3), (4, 4), (5, 5), (3, 5), (8, 8)])
@pytest.mark.parametrize("sigma", [0.3, 0.5, 1.0])
def test_gaussian_weights_are_symmetric_for_symmetric_patterns(nx, ny, sigma):
    p = P.regular(nx, ny) * 3  # spread over the 3 x 3 pixels
    w = dict(zip(map(tuple, p.tolist()), F.gaussian_weights(p, sigma)))
    for (x, y), weight in w.items():
        assert w[(-x, y)] == w[(x, -y)] == w[(-x, -y)] == weight  # mirror images: exactly equal
        if nx == ny:
            assert w[(y, x)] == weight


def test_gaussian_weights_fall_with_distance_and_tend_to_the_box():
    p = P.regular(5, 5) * 3
    w = F.gaussian_weights(p, 0.5)
    r = np.hypot(p[:, 0], p[:, 1])
    order = np.argsort(r, kind="stable")
    assert np.all(np.diff(w[order]) <= 1e-18)
    assert np.allclose(F.gaussian_weights(p, 1e4), F.box(p), rtol=1e-6)


# ------------------------------------------------------------------------------------------ convolution


@given(st.floats(-0.5, 0.5), st.floats(-0.5, 0.5), st.floats(0.2, 2.0), st.sampled_from([1, 3, 5]))
def test_convolution_kernel_is_the_gaussian_at_tap_minus_offset(dx, dy, sigma, size):
    k = F.convolution_kernel(dx, dy, sigma, size)
    h = size // 2
    for j in range(-h, h + 1):
        for i in range(-h, h + 1):
            want = math.exp(-((i - dx) ** 2 + (j - dy) ** 2) / (2 * sigma * sigma))
            assert math.isclose(k[j + h, i + h], want, rel_tol=1e-12)  # row = y offset, column = x offset


@pytest.mark.parametrize("dx,dy", [(0.3, -0.2), (-0.45, 0.1), (0.0, 0.25), (0.5, 0.5)])
def test_convolution_kernel_is_centred_on_the_offset(dx, dy):
    # Wide and large enough that the taps sample the whole Gaussian: the centroid is +(dx, dy) (the
    # lattice sum's first moment differs by ~exp(-2 pi**2 sigma**2) = 3e-9 at sigma = 1).
    k = F.convolution_kernel(dx, dy, 1.0, 15)
    taps = np.arange(15) - 7
    cx = (k.sum(axis=0) * taps).sum() / k.sum()
    cy = (k.sum(axis=1) * taps).sum() / k.sum()
    assert math.isclose(cx, dx, abs_tol=1e-7) and math.isclose(cy, dy, abs_tol=1e-7)
    # The 3 x 3 kernel's centroid moves the same way, if not as far.
    k3 = F.convolution_kernel(dx, dy)
    c3 = ((k3.sum(axis=0) * [-1, 0, 1]).sum() / k3.sum(), (k3.sum(axis=1) * [-1, 0, 1]).sum() / k3.sum())
    assert np.all(np.sign(np.round(c3, 15)) == np.sign([dx, dy]))
    assert np.all(np.abs(c3) <= np.abs([dx, dy]) + 1e-15)


@pytest.mark.parametrize("nx,ny", [(1, 1), (2, 2), (3, 3), (4, 4), (8, 8), (2, 3)])
def test_convolution_kernels_over_a_regular_pattern_sum_to_one_and_are_centred(nx, ny):
    p = P.regular(nx, ny)
    k = F.convolution_kernels(p)
    assert k.shape == (nx * ny, 3, 3)
    assert math.isclose(k.sum(), 1.0, rel_tol=1e-12)
    # Pass d's tap (i, j) samples the scene at offset (i - dx, j - dy): the combined filter's centroid
    # is the pixel centre.
    taps = np.arange(3) - 1
    ux = taps[None, None, :] - p[:, 0, None, None]
    uy = taps[None, :, None] - p[:, 1, None, None]
    assert abs((k * ux).sum()) < 1e-15 and abs((k * uy).sum()) < 1e-15
    # ... and it is the first way's Gaussian on the combined offsets, a regular grid over 3 x 3 pixels.
    combined = np.stack(np.broadcast_arrays(ux, uy), axis=-1).reshape(-1, 2)
    assert np.allclose(k.ravel(), F.gaussian_weights(combined), rtol=1e-12, atol=0)
    assert sorted(map(tuple, np.round(combined, 12).tolist())) == sorted(
        map(tuple, np.round(P.regular(3 * nx, 3 * ny) * 3, 12).tolist()))


def test_convolution_sign_convention_on_a_scene():
    """Render passes as subpixmap does (the image moves by +d, so pixel (x, y) holds the scene at
    (x - dx, y - dy)), correlate each with its kernel as the docstring says, add: every accumulated
    pixel is the Gaussian-weighted sum of the scene at the combined offsets (i - dx, j - dy)."""
    def scene(x, y):  # smooth, and asymmetric in x, in y and between them
        return np.sin(0.9 * x + 0.3) + 0.5 * np.cos(0.4 * y - 0.2) + 0.1 * x * y + 0.05 * x * x

    p = P.relaxation(7, 3)  # no symmetry to hide a sign or a transposition
    k = F.convolution_kernels(p, sigma=0.6)
    xs, ys = np.meshgrid(np.arange(-3, 4), np.arange(-2, 3))  # rows y, columns x: the kernel's layout
    acc = np.zeros(xs.shape)
    for (dx, dy), kernel in zip(p, k):
        for j in (-1, 0, 1):
            for i in (-1, 0, 1):
                acc += kernel[j + 1, i + 1] * scene(xs + i - dx, ys + j - dy)  # pass(x + i, y + j)
    u = np.array([(i - dx, j - dy) for dx, dy in p for j in (-1, 0, 1) for i in (-1, 0, 1)])
    w = F.gaussian_weights(u, 0.6)
    want = sum(wk * scene(xs + ux, ys + uy) for wk, (ux, uy) in zip(w, u))
    assert np.allclose(acc, want, rtol=0, atol=1e-13)
    # The same passes with the kernel's sign flipped (gauss(i + dx, j + dy)) filter differently.
    flipped = np.stack([F.convolution_kernel(-dx, -dy, 0.6) for dx, dy in p])
    assert not np.allclose(flipped / flipped.sum(), k, atol=1e-3)


def test_convolution_kernels_are_not_each_one_over_n():
    # The normalisation is over all passes (see convolution_kernels): passes whose taps sit differently
    # under the Gaussian carry different totals.
    k = F.convolution_kernels(P.regular(2, 2) * 2)  # offsets +-0.5: taps at 0.5, 1.5 off the Gaussian
    per_pass = k.sum(axis=(1, 2))
    assert np.allclose(per_pass, 0.25)  # symmetric pattern: equal
    k = F.convolution_kernels([[0.0, 0.0], [0.5, 0.5]])
    per_pass = k.sum(axis=(1, 2))
    assert math.isclose(per_pass.sum(), 1.0) and not math.isclose(per_pass[0], 0.5, rel_tol=1e-3)


# ------------------------------------------------------------------------------------------ make


def test_make_rejects_unknown_names_and_options_naming_them():
    p = P.regular(2, 2)
    with pytest.raises(ValueError, match=r"unknown filter 'gauss' \(did you mean 'gaussian'\?\); known: box, "
                                         r"convolution, gaussian, importance"):
        F.make("gauss", p)
    with pytest.raises(ValueError, match=r"filter 'box' has no option 'sigma'; its options: none"):
        F.make("box", p, sigma=0.5)
    with pytest.raises(ValueError, match=r"filter 'convolution' has no option 'width'; its options: sigma, size"):
        F.make("convolution", p, width=3)
    with pytest.raises(ValueError, match=r"filter 'convolution': size must be odd"):
        F.make("convolution", p, size=4)
    with pytest.raises(ValueError, match=r"filter 'gaussian': sigma must be a finite number > 0, got -1"):
        F.make("gaussian", p, sigma=-1)
    with pytest.raises(ValueError, match=r"filter 'box': points must be an \(n, 2\) array"):
        F.make("box", np.zeros((3, 3)))
    with pytest.raises(ArchsimError, match=r"frac_bits must be an integer in 0..40"):
        F.quantise([0.5], 41)
