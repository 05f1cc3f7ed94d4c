"""The accumulation buffer: property tests of its arithmetic, for every preset and for random formats.

Each expectation is derived here from the format's definition (exact rationals), not from the unit's
own code, except where it is said otherwise.
"""

from fractions import Fraction

import numpy as np
import pytest
from hypothesis import assume, given, settings, strategies as st
from hypothesis.extra.numpy import arrays

from archsim.memory.accumulation_buffer import AccumulationBuffer, shifted_operand
from archsim.core.config import ACCUM_PRESETS, config_from_dict
from archsim.core.fixedpoint import Rounding, round_fraction
from archsim.memory.framebuffer import Box
from archsim.core.stats import MemoryTraffic

PRESETS = list(ACCUM_PRESETS)
FIXED_PRESETS = [p for p in PRESETS if ACCUM_PRESETS[p]["arithmetic"] == "fixed"]
H, W = 2, 3
BOX = Box(0, 0, W, H)
ALL_BYTES = np.arange(256, dtype=np.uint8).reshape(16, 16, 1).repeat(4, axis=2)  # every byte in every channel


def unit(preset: str, h: int = H, w: int = W, **overrides) -> AccumulationBuffer:
    cfg = config_from_dict({"accum": {"preset": preset, **overrides}}).accum
    return AccumulationBuffer(cfg, w, h, MemoryTraffic())


images = arrays(np.uint8, (H, W, 4))
weights = st.one_of(st.floats(-4.0, 4.0, allow_nan=False, width=32),
                    st.integers(1, 1024).map(lambda n: 1.0 / n), st.sampled_from([1.0, -1.0, 0.5, 0.25]))


def full_white(cfg) -> int:
    """The raw value of full white: 255 colour LSBs (shift), or the largest positive value (unorm)."""
    if cfg.input_scale == "shift":
        return 255 << cfg.colour_frac_bits
    return (1 << (cfg.bits - 1)) - 1 if cfg.signed else (1 << cfg.bits) - 1


def fixed_operand(cfg, c: int, w: float) -> int:
    """ACCUMULATE's operand from the definition in AccumConfig's docstring."""
    rounding = Rounding(cfg.rounding)
    one = full_white(cfg)
    wc = min(max(w, cfg.weight_min), cfg.weight_max)
    wi = round_fraction(Fraction(wc) * 2**cfg.weight_frac_bits, rounding)
    return round_fraction(Fraction(c * wi * one, 255 * 2**cfg.weight_frac_bits), rounding)


def mesa_operand(c: int, w: float) -> int:
    """Mesa's (GLshort)(c * (1.0f / 255.0f) * (value * 32767.0f)), written out in float32."""
    f = np.float32
    x = f(f(c) * (f(1.0) / f(255.0))) * f(f(w) * f(32767.0))
    return int(np.trunc(np.float64(f(x))))


def operand(acc: AccumulationBuffer, c: int, w: float) -> int:
    return fixed_operand(acc.cfg, c, w) if acc.cfg.arithmetic == "fixed" else mesa_operand(c, w)


# ------------------------------------------------------------------------------------ commutativity


def accumulated_in_two_orders(preset, overrides, passes, rnd):
    """Two buffers, one given the passes in order, the other in a shuffled order."""
    a, b = unit(preset, **overrides), unit(preset, **overrides)
    for img, w in passes:
        a.accumulate(BOX, img, w)
    shuffled = list(passes)
    rnd.shuffle(shuffled)
    for img, w in shuffled:
        b.accumulate(BOX, img, w)
    return a, b


@pytest.mark.parametrize("preset", PRESETS)
@given(st.lists(st.tuples(images, weights), min_size=1, max_size=8), st.randoms(use_true_random=False))
def test_order_of_accumulations_does_not_change_the_result(preset, passes, rnd):
    a, b = accumulated_in_two_orders(preset, {}, passes, rnd)
    # Integer addition commutes exactly; with wrap-around (every preset) it does so even past
    # overflow, since addition modulo 2**bits is still commutative and associative.
    assert np.array_equal(a.memory, b.memory)


@given(st.lists(st.tuples(images, weights), min_size=1, max_size=8), st.randoms(use_true_random=False))
def test_order_does_not_matter_with_saturation_while_nothing_overflows(passes, rnd):
    a, b = accumulated_in_two_orders("vgx", {"overflow": "saturate"}, passes, rnd)
    assume(a.work.overflow_components == 0 and b.work.overflow_components == 0)
    assert np.array_equal(a.memory, b.memory)


def test_saturation_makes_order_matter_once_it_overflows():
    white, black = np.full((H, W, 4), 255, np.uint8), np.zeros((H, W, 4), np.uint8)
    a, b = unit("vgx", overflow="saturate"), unit("vgx", overflow="saturate")
    for _ in range(129):  # 129 * 255 > 32767: saturates, then the subtraction pulls it back down
        a.accumulate(BOX, white, 1.0)
    a.accumulate(BOX, white, -1.0)
    b.accumulate(BOX, white, -1.0)
    for _ in range(129):
        b.accumulate(BOX, white, 1.0)
    assert a.work.overflow_components > 0
    assert not np.array_equal(a.memory, b.memory)
    assert black.sum() == 0


# ------------------------------------------------------------------------------------ +w then -w


@pytest.mark.parametrize("preset", PRESETS)
@given(images, st.floats(-2, 2, allow_nan=False), images, weights)
def test_adding_a_frame_with_w_then_minus_w_restores_the_buffer(preset, start, w0, img, w):
    acc = unit(preset)
    acc.accumulate(BOX, start, w0)
    before = acc.memory.copy()
    acc.accumulate(BOX, img, w)
    acc.accumulate(BOX, img, -w)
    # Every preset rounds symmetrically (R(-x) = -R(x)) and wraps, so the two operands cancel exactly.
    assert np.array_equal(acc.memory, before)


@given(images, images, weights)
def test_w_then_minus_w_with_saturation_restores_when_nothing_overflows(start, img, w):
    acc = unit("vgx", overflow="saturate")
    acc.accumulate(BOX, start, 1.0)
    before = acc.memory.copy()
    acc.accumulate(BOX, img, w)
    acc.accumulate(BOX, img, -w)
    assume(acc.work.overflow_components == 0)
    assert np.array_equal(acc.memory, before)


def test_asymmetric_rounding_breaks_w_then_minus_w():
    # Why the presets round symmetrically: with ties toward +infinity, +w and -w round apart.
    acc = unit("vgx", rounding="nearest-up")
    img = np.full((H, W, 4), 1, np.uint8)
    acc.accumulate(BOX, img, 0.5)  # 0.5 -> 1
    acc.accumulate(BOX, img, -0.5)  # -0.5 -> 0
    assert np.all(acc.memory == 1)


# ------------------------------------------------------------------------------------ overflow boundary


def largest_n_without_overflow(acc: AccumulationBuffer, o: int) -> int:
    return acc.fmt.hi // o


# Mesa's buffer always wraps (GLshort arithmetic); the config refuses saturate with it.
OVERFLOW_CASES = [(p, o) for p in PRESETS for o in ("wrap", "saturate")
                  if not (ACCUM_PRESETS[p]["arithmetic"] == "mesa-float32" and o == "saturate")]


@pytest.mark.parametrize("preset,overflow", OVERFLOW_CASES)
@pytest.mark.parametrize("w", [1.0, 0.5, 2.0, 1 / 3, 0.25])
def test_exact_overflow_boundary_for_full_white(preset, overflow, w):
    acc = unit(preset, overflow=overflow)
    o = operand(acc, 255, w)
    assert o > 0
    n = largest_n_without_overflow(acc, o)
    white = np.full((H, W, 4), 255, np.uint8)
    start = max(0, n - 300)  # the wide formats hold 10**5 frames: start 300 short of the boundary
    acc.memory[...] = start * o
    for _ in range(n - start):
        acc.accumulate(BOX, white, w)
    assert acc.work.overflow_components == 0
    assert np.all(acc.memory == n * o)
    acc.accumulate(BOX, white, w)
    assert acc.work.overflow_components == H * W * 4
    exact = (n + 1) * o
    if overflow == "wrap":
        assert np.all(acc.memory == (exact - acc.fmt.lo) % (1 << acc.fmt.bits) + acc.fmt.lo)
    else:
        assert np.all(acc.memory == acc.fmt.hi)


def test_overflow_boundaries_of_the_presets():
    # The tension configs/SOURCES.md notes, made exact: at weight 1 the VGX's signed 16 bits hold 128 frames
    # of full white, the paper's unsigned 16 bits hold 257 (so its "256 samples" fit), and Mesa's
    # normalised SNORM16 buffer holds one.
    for preset, expected in (("vgx", 128), ("paper", 257), ("gl-mesa", 1)):
        acc = unit(preset)
        assert largest_n_without_overflow(acc, operand(acc, 255, 1.0)) == expected, preset


@pytest.mark.parametrize("preset", PRESETS)
def test_operand_tables_follow_the_definition(preset):
    acc = unit(preset)
    for w in (1.0, -1.0, 0.5, 1 / 3, 1 / 7, 1 / 23, 1 / 255, 1 / 1024, 3.7, -0.3):
        table, _ = acc.arith.operand_table(w)
        assert table.tolist() == [operand(acc, c, w) for c in range(256)], w


# ------------------------------------------------------------------------------------ return


def fixed_return(cfg, raw: int, s: float) -> int:
    rounding = Rounding(cfg.rounding)
    one = full_white(cfg)
    sc = min(max(s, cfg.scale_min), cfg.scale_max)
    si = round_fraction(Fraction(sc) * 2**cfg.scale_frac_bits, rounding)
    value = round_fraction(Fraction(raw * si * 255, one * 2**cfg.scale_frac_bits), rounding)
    return min(max(value, 0), 255)


fixed_formats = st.fixed_dictionaries({
    "bits": st.sampled_from([12, 16, 24, 32]), "signed": st.booleans(),
    "input_scale": st.sampled_from(["shift", "unorm"]), "colour_frac_bits": st.integers(0, 3),
    "weight_frac_bits": st.integers(0, 20), "scale_frac_bits": st.integers(0, 20),
    "rounding": st.sampled_from([r.value for r in Rounding]), "overflow": st.sampled_from(["wrap", "saturate"]),
})


@given(fixed_formats, st.data())
def test_return_is_the_exactly_rounded_clamped_product(fmt, data):
    acc = unit("vgx", h=1, w=8, **fmt)
    raw = data.draw(arrays(np.int64, (1, 8, 4), elements=st.integers(acc.fmt.lo, acc.fmt.hi)))
    s = data.draw(st.one_of(st.floats(0, 300, allow_nan=False), st.integers(1, 1024).map(lambda n: 1.0 / n)))
    acc.memory[...] = raw
    out = acc.return_(Box(0, 0, 8, 1), s)
    want = [fixed_return(acc.cfg, int(r), s) for r in raw.ravel()]
    assert out.ravel().tolist() == want


@pytest.mark.parametrize("rounding", [r.value for r in Rounding])
@pytest.mark.parametrize("input_scale", ["shift", "unorm"])
def test_return_rounds_every_tie_and_clamps_at_both_ends(rounding, input_scale):
    """RETURN of every raw value from below zero up to a thousand, and of the thousand below the clamp
    (where the bytes reach 255), at scales whose ratio has a power-of-two denominator (input_scale
    "shift": return_shifted) or not ("unorm": return_operands), against the definition: 1/2, 3/8 and
    1/64 make ties of every other or every eighth value, where nearest-even, nearest-away and
    nearest-up part."""
    for scale in (0.5, 0.375, 1 / 64, 1.0, 2.5):
        acc = unit("vgx", h=1, w=1, rounding=rounding, input_scale=input_scale, bits=12)
        top = int(256 * acc.arith.one / (255 * scale)) + 8
        raw = np.unique(np.concatenate([np.arange(-8, 1000), np.arange(max(top - 1000, 0), top)]))
        raw = raw[raw <= acc.fmt.hi]
        raw = raw[: raw.size // 4 * 4]
        out = acc.arith.return_bytes(raw.reshape(-1, 1, 4), scale)[0]
        assert out.ravel().tolist() == [fixed_return(acc.cfg, int(r), scale) for r in raw], scale
        si = round_fraction(Fraction(scale) * 2**acc.cfg.scale_frac_bits, Rounding(rounding))
        q = Fraction(255 * si, acc.arith.one << acc.cfg.scale_frac_bits).denominator
        assert (q & (q - 1) == 0) == (input_scale == "shift")  # which kernel the scale takes


@given(arrays(np.int64, (H, W, 4), elements=st.integers(-32768, 32767)), st.floats(0, 8, allow_nan=False, width=32))
def test_mesa_return_is_within_half_an_lsb_of_the_exact_product(raw, s):
    acc = unit("gl-mesa")
    acc.memory[...] = raw
    out = acc.return_(BOX, s).astype(np.float64)
    exact = np.clip(raw * (s / 32767) * 255, 0, 255)
    # float32 scale and product (relative error < 2**-22 together), then rounding to nearest
    assert np.all(np.abs(out - exact) <= 0.5 + exact * 2.0**-21 + 1e-9)


# ------------------------------------------------------------------------------------ mean of N frames


def mean_is_exact(acc: AccumulationBuffer, n: int) -> bool:
    """When does accumulating a frame n times at weight 1 and returning with 1/n give the frame back?

    Fixed arithmetic, input_scale shift: the sum n * c * one / 255 is exact (weight 1 is exact), the
    return computes R(n * c * S / 2**G) with S = R(2**G / n). That is c for every c <= 255 when
    255 * |n * S / 2**G - 1| < 1/2 (rounding to nearest) -- and when the sum does not overflow.
    """
    cfg = acc.cfg
    if cfg.input_scale != "shift" or cfg.arithmetic != "fixed" or not Rounding(cfg.rounding).max_error < 1:
        return False
    s = round_fraction(Fraction(1, n) * 2**cfg.scale_frac_bits, Rounding(cfg.rounding))
    fits = n * (255 << cfg.colour_frac_bits) <= acc.fmt.hi
    return fits and 255 * abs(Fraction(n * s, 2**cfg.scale_frac_bits) - 1) < Fraction(1, 2)


@pytest.mark.parametrize("preset", FIXED_PRESETS)
@pytest.mark.parametrize("n", [1, 2, 3, 7, 16, 23, 64, 128, 257])
def test_mean_of_n_equal_frames_returns_the_frame(preset, n):
    acc = unit(preset, h=16, w=16)
    box = Box(0, 0, 16, 16)
    for _ in range(n):
        acc.accumulate(box, ALL_BYTES, 1.0)
    out = acc.return_(box, 1.0 / n)
    if mean_is_exact(acc, n):
        assert np.array_equal(out, ALL_BYTES)
    else:
        # only overflow spoils it (vgx at n = 257: 257 frames of 255 overflow signed 16 bits; re-12 from
        # n = 16): the image cannot come back
        assert n * acc.arith.one > acc.fmt.hi
        assert (preset, n) == ("vgx", 257) or preset == "re-12"
        assert not np.array_equal(out, ALL_BYTES)


def test_the_vgx_mean_is_exact_up_to_its_overflow_limit():
    acc = unit("vgx")
    assert all(mean_is_exact(acc, n) for n in range(1, 129))
    assert not mean_is_exact(acc, 129)


def test_a_truncating_format_cannot_average_with_weight_one_over_n():
    # With truncation every operand rounds down: three frames of 255 at weight 1/3 sum to 252.
    acc = unit("vgx", rounding="truncate", h=16, w=16)
    box = Box(0, 0, 16, 16)
    for _ in range(3):
        acc.accumulate(box, ALL_BYTES, 1 / 3)
    out = acc.return_(box, 1.0)
    assert out[15, 15, 0] == 252
    assert np.all(out.astype(int) <= ALL_BYTES)


@pytest.mark.parametrize("n", [1, 2, 3, 5, 7, 10, 23, 64])
def test_mesa_mean_with_weight_one_over_n_is_exact_to_64_frames(n):
    # Recorded from Mesa 22.3.6 (tests/memory/test_accumulation_mesa.py replays the recordings): N passes of
    # ACCUM 1/N then RETURN 1.0 give every byte back for N <= 64, and not at N = 100.
    acc = unit("gl-mesa", h=16, w=16)
    box = Box(0, 0, 16, 16)
    for _ in range(n):
        acc.accumulate(box, ALL_BYTES, 1.0 / n)
    assert np.array_equal(acc.return_(box, 1.0), ALL_BYTES)


def test_mesa_mean_with_weight_one_over_100_loses_bytes():
    acc = unit("gl-mesa", h=16, w=16)
    box = Box(0, 0, 16, 16)
    for _ in range(100):
        acc.accumulate(box, ALL_BYTES, 1.0 / 100)
    out = acc.return_(box, 1.0)
    assert not np.array_equal(out, ALL_BYTES)
    assert np.all(out.astype(int) <= ALL_BYTES)  # truncation only ever loses


# ------------------------------------------------------------------------------------ error bound


def predicted_error_bound(acc: AccumulationBuffer, n: int, c: np.ndarray) -> np.ndarray:
    """The largest |returned - c| after n frames of c at weight 1/n, returned with scale 1.

    Fixed: the weight is within e of 2**F / n (e = the rounding's max error), every operand within e of
    its exact value, and the return within e again, so |out - c| <= e (1 + 255 n / one + n c / 2**F).
    Mesa: each operand truncates (error < 1) after float32 products (relative error < 2**-22), the
    return rounds to nearest: |out - c| <= 1/2 + 255 n / 32767 + 2**-14.
    """
    cfg = acc.cfg
    if cfg.arithmetic == "mesa-float32":
        return 0.5 + 255 * n / 32767 + 2.0**-14 + 0 * c
    e = float(Rounding(cfg.rounding).max_error)
    return e * (1 + 255 * n / acc.arith.one + n * c / 2**cfg.weight_frac_bits)


N_VALUES = [1, 2, 3, 5, 7, 16, 23, 64, 100, 255, 256, 257, 512, 1000, 1024]


@pytest.mark.parametrize("preset", PRESETS)
@pytest.mark.parametrize("n", N_VALUES)
def test_rounding_error_of_n_frames_at_weight_one_over_n_is_bounded(preset, n):
    acc = unit(preset, h=16, w=16)
    box = Box(0, 0, 16, 16)
    for _ in range(n):
        acc.accumulate(box, ALL_BYTES, 1.0 / n)
    assert acc.work.overflow_components == 0
    out = acc.return_(box, 1.0).astype(np.int64)
    c = ALL_BYTES.astype(np.int64)
    err = np.abs(out - c)
    bound = predicted_error_bound(acc, n, c)
    assert np.all(err <= bound), f"max error {err.max()} > bound {bound[err > bound].min():.3f}"


@given(fixed_formats.filter(lambda f: f["input_scale"] == "shift"), st.sampled_from(N_VALUES))
def test_rounding_error_bound_holds_for_random_formats(fmt, n):
    acc = unit("vgx", h=16, w=16, **fmt)
    box = Box(0, 0, 16, 16)
    for _ in range(n):
        acc.accumulate(box, ALL_BYTES, 1.0 / n)
    assume(acc.work.overflow_components == 0)
    out = acc.return_(box, 1.0).astype(np.int64)
    c = ALL_BYTES.astype(np.int64)
    assert np.all(np.abs(out - c) <= predicted_error_bound(acc, n, c))


def test_more_than_256_frames_need_fraction_bits_to_be_accurate():
    # Section 6: past 256 samples "a weight less than 1.0 can be used to avoid overflow". On the VGX
    # format (integer colour LSBs) 1024 frames at weight 1/1024 each round to zero; a 24-bit buffer with
    # 8 bits below the colour LSB keeps them to within a few LSBs.
    n = 1024
    for over, worst in (({}, 255), ({"bits": 24, "colour_frac_bits": 8}, 3)):
        acc = unit("vgx", h=16, w=16, **over)
        box = Box(0, 0, 16, 16)
        for _ in range(n):
            acc.accumulate(box, ALL_BYTES, 1.0 / n)
        err = np.abs(acc.return_(box, 1.0).astype(int) - ALL_BYTES)
        assert err.max() <= worst
        assert err.max() >= (255 if not over else 0)


# ------------------------------------------------------------------------------------ other operations


def test_fixed_clear_add_mult_load():
    acc = unit("vgx")
    acc.clear(BOX, (0.5, -0.25, 1.7, -3.0))  # clamped to [-1, 1], then rounded: 127.5 -> 128 (ties away)
    assert acc.memory[0, 0].tolist() == [128, -64, 255, -255]
    acc.add(BOX, 0.1)  # + R(25.5) = 26
    assert acc.memory[0, 0].tolist() == [154, -38, 281, -229]
    acc.mult(BOX, 0.5)
    assert acc.memory[0, 0].tolist() == [77, -19, 141, -115]  # 140.5 -> 141, -114.5 -> -115
    img = np.full((H, W, 4), 200, np.uint8)
    acc.load(BOX, img, 0.5)
    assert np.all(acc.memory == 100)
    acc.clear_accumulate(BOX, img, 2.0)
    assert np.all(acc.memory == 400)
    assert acc.work.load_ops == 1 and acc.work.clear_accumulate_ops == 1


def test_weights_and_scales_are_clamped_and_counted():
    acc = unit("vgx")
    img = np.full((H, W, 4), 1, np.uint8)
    acc.accumulate(BOX, img, 1000.0)  # acbuf clamps the weight to 256
    assert np.all(acc.memory == 256)
    assert acc.work.values_clamped == 1
    acc.return_(BOX, -1.0)  # the scale is positive (paper, section 3.2): clamped to 0
    assert acc.work.values_clamped == 2


def test_mesa_clear_add_mult_values():
    # Values recorded from Mesa 22.3.6: FLOAT_TO_SHORT for the clear, 32767 scaling for ADD.
    acc = unit("gl-mesa")
    acc.clear(BOX, (0.5, -0.25, 1 / 3, 1.7))
    assert acc.memory[0, 0].tolist() == [16383, -8192, 10922, 32767]
    acc.clear(BOX, (-1.0, 0.1, 1 / 255, 0.0))
    assert acc.memory[0, 0].tolist() == [-32768, 3276, 128, 0]
    acc.clear(BOX, (0.9, 0.9, 0.9, 0.9))
    acc.add(BOX, 0.9)
    acc.add(BOX, -0.9)
    assert acc.memory[0, 0, 0] == 29490  # (GLshort)(0.9f * 32767.0f) = 29490 each way
    white = np.full((H, W, 4), 255, np.uint8)
    acc.load(BOX, white, 1.0)
    acc.accumulate(BOX, white, 1.0)
    assert np.all(acc.memory == -2)  # 65534 wraps (GLshort), as Mesa does


def test_traffic_and_work_are_counted_per_pixel():
    acc = unit("vgx")
    img = np.zeros((H, W, 4), np.uint8)
    acc.clear(BOX, (0, 0, 0, 0))
    acc.accumulate(BOX, img, 1.0)
    acc.return_(BOX, 1.0)
    traffic = acc.traffic.buffers["accum"]
    px = H * W
    assert traffic.bytes_written == 2 * px * 8  # clear and accumulate write 64 bits per pixel
    assert traffic.bytes_read == 2 * px * 8  # accumulate and return read them
    assert (acc.work.clear_pixels, acc.work.accumulate_pixels, acc.work.return_pixels) == (px, px, px)
    assert unit("vgx", bits=12).bytes_per_pixel == 6 and unit("vgx", bits=32).bytes_per_pixel == 16


# ------------------------------------------------------------------------------ accum_convolve (3x3)

kernels = st.lists(st.one_of(st.floats(-2.0, 2.0, allow_nan=False, width=32), st.just(0.0)), min_size=9, max_size=9)


def padded_of(image: np.ndarray) -> np.ndarray:
    """image with a one-pixel replicated border, as the machine reads it for a whole-window box."""
    return np.pad(image, ((1, 1), (1, 1), (0, 0)), mode="edge")


@pytest.mark.parametrize("preset", FIXED_PRESETS)
@given(image=images, kernel=kernels)
def test_convolution_is_nine_rounded_products_added_exactly(preset, image, kernel):
    # Each tap is ACCUMULATE's product (one rounding each, from the format's definition), the nine are
    # added exactly, then the overflow rule: the operand of tap (i, j) reads pixel (x + i - 1, y + j - 1).
    acc = unit(preset)
    cfg = acc.cfg
    acc.accumulate_convolved(BOX, padded_of(image), kernel)
    pad = padded_of(image).astype(np.int64)
    want = np.zeros((H, W, 4), np.int64)
    for y in range(H):
        for x in range(W):
            for c in range(4):
                want[y, x, c] = sum(fixed_operand(cfg, int(pad[y + j, x + i, c]), kernel[3 * j + i])
                                    for j in range(3) for i in range(3))
    assert np.array_equal(acc.memory, acc.fmt.fit(want))
    assert acc.work.convolve_ops == 1 and acc.work.convolve_pixels == H * W


@pytest.mark.parametrize("preset", FIXED_PRESETS)
@given(image=images, w=weights)
def test_a_centre_only_kernel_is_accumulate(preset, image, w):
    a, b = unit(preset), unit(preset)
    a.accumulate(BOX, image, w)
    b.accumulate_convolved(BOX, padded_of(image), [0.0] * 4 + [w] + [0.0] * 4)
    assert np.array_equal(a.memory, b.memory)


@pytest.mark.parametrize("preset", FIXED_PRESETS)
@given(image=images, kernel=kernels)
def test_convolution_equals_nine_accumulates_of_shifted_images(preset, image, kernel):
    # Integer addition is exact and wrapping is modular: one pass through the 3x3 kernel equals nine
    # ACCUMULATEs of the image shifted by each tap's offset (saturation is not modular: wrap only).
    assume(ACCUM_PRESETS[preset]["overflow"] == "wrap")
    conv, taps = unit(preset), unit(preset)
    conv.accumulate_convolved(BOX, padded_of(image), kernel)
    pad = padded_of(image)
    for j in range(3):
        for i in range(3):
            taps.accumulate(BOX, np.ascontiguousarray(pad[j:j + H, i:i + W]), kernel[3 * j + i])
    assert np.array_equal(conv.memory, taps.memory)


def test_mesa_arithmetic_has_no_convolution():
    acc = unit("gl-mesa")
    with pytest.raises(ValueError, match="mesa-float32 arithmetic has no convolution"):
        acc.accumulate_convolved(BOX, padded_of(np.zeros((H, W, 4), np.uint8)), [0.0] * 9)


@settings(max_examples=200)
@given(fixed_formats, st.data())
def test_accumulate_load_and_clear_accumulate_follow_the_definition_on_any_box(fmt, data):
    """ACCUMULATE, LOAD and CLEAR_ACCUMULATE of a box of a 6x9 window hold the definition, for any fixed
    format and weight (overflowing ones too): each component becomes fit((acc if the op adds else 0) +
    fixed_operand(c, w)), fit the format's wrap or saturation, and every sum outside the range is
    counted. Formats with input_scale "shift" and an int32 memory take add_shifted, the others the
    operand table (add_operands); both are held to the same definition."""
    h, w = 6, 9
    acc = unit("vgx", h=h, w=w, **fmt)
    lo, hi = acc.fmt.lo, acc.fmt.hi
    x0, x1 = sorted(data.draw(st.lists(st.integers(0, w), min_size=2, max_size=2, unique=True)))
    y0, y1 = sorted(data.draw(st.lists(st.integers(0, h), min_size=2, max_size=2, unique=True)))
    box = Box(x0, y0, x1, y1)
    # (values at the range's ends and large weights, so that sums overflow both ways)
    start = data.draw(arrays(np.int64, (h, w, 4), elements=st.one_of(st.integers(lo, hi), st.sampled_from([lo, hi]))))
    colour = data.draw(arrays(np.uint8, (h, w, 4)))
    weight = data.draw(st.one_of(weights, st.floats(-256, 256, allow_nan=False, width=32),
                                 st.sampled_from([-256.0, -3.0, 3.0, 256.0])))
    op = data.draw(st.sampled_from(["accumulate", "load", "clear_accumulate"]))
    acc.memory[...] = start
    getattr(acc, op)(box, colour[box.slices], weight)
    table = [fixed_operand(acc.cfg, c, weight) for c in range(256)]
    want, over = start.copy(), 0
    for y in range(y0, y1):
        for x in range(x0, x1):
            for k in range(4):
                raw = (int(start[y, x, k]) if op == "accumulate" else 0) + table[colour[y, x, k]]
                if raw < lo or raw > hi:
                    over += 1
                    wrapped = (raw - lo) % (1 << fmt["bits"]) + lo
                    raw = min(max(raw, lo), hi) if fmt["overflow"] == "saturate" else wrapped
                want[y, x, k] = raw
    assert acc.memory.tolist() == want.tolist()
    assert acc.work.overflow_components == over


@pytest.mark.parametrize("rounding", [r.value for r in Rounding])
def test_the_shifted_operands_are_the_tables_for_every_byte(rounding):
    """FixedArithmetic.shifted_operands, as add_shifted computes it (shifted_operand), gives the operand
    table's value for every colour byte, for every rounding and for weights whose product has whole
    parts and ties (1.5 with one fraction bit: c 3 / 2), both signs, and fraction and colour bits; its
    reach bounds them all."""
    for F, cfb in ((0, 0), (1, 0), (4, 2), (16, 0), (20, 3)):
        acc = unit("vgx", rounding=rounding, weight_frac_bits=F, colour_frac_bits=cfb, bits=24)
        for w in (1 / 64, 1 / 3, 0.5, 1.0, 1.5, 3.0, 7.25, -0.37, -1.5, -3.0, 256.0, -256.0):
            so = acc.arith.shifted_operands(w)
            got = [shifted_operand(c, so.kh, so.kl, so.shift, so.add, so.neg, so.odd) for c in range(256)]
            assert got == acc.arith.operand_table(w)[0].tolist(), (F, cfb, w)
            assert max(abs(v) for v in got) <= so.reach


def test_the_shifted_operands_serve_the_presets_that_count_colour_lsbs():
    """The VGX and paper presets (input_scale "shift", 16 bits) take add_shifted for every weight in
    the clamp range (its headroom holds), so the tests above hold the kernel the runs use; Mesa's
    float32 products have no shifted form."""
    for preset in ("vgx", "paper"):
        acc = unit(preset)
        for w in (1 / 64, 1.0, -0.37, 256.0, -256.0):
            so = acc.arith.shifted_operands(w)
            assert so is not None and max(-acc.fmt.lo, acc.fmt.hi) + so.reach < 1 << 31
    assert unit("gl-mesa").arith.shifted_operands(1.0) is None
