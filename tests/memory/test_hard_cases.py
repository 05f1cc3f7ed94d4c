"""Hard cases of the accumulation arithmetic as properties (issue 19): 1024-pass accumulation, negative
weights on signed and unsigned formats, and the 3x3 convolution at the window's border.

The other hard cases the issue names have their properties elsewhere: every format's overflow
boundary (tests/memory/test_accumulation_buffer.py, test_exact_overflow_boundary_for_full_white, over
every preset and both overflow rules), ties at every sub-pixel position and slivers
(tests/units/test_area_engine.py, test_poly_engine.py, test_span_processor.py), coordinate range
limits (test_area_engine.py, test_coordinates_at_the_limits_do_not_overflow).
"""

from __future__ import annotations

from fractions import Fraction
from types import SimpleNamespace

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from archsim.core.config import ACCUM_PRESETS, AccumConfig, FramebufferConfig, RasterConfig
from archsim.core.fixedpoint import Rounding, round_fraction
from archsim.core.stats import MemoryTraffic
from archsim.generators.antialias import equal_weights
from archsim.memory.accumulation_buffer import AccumulationBuffer
from archsim.memory.framebuffer import Box, Framebuffer
from archsim.memory.operations import BoxOperations

FIXED = [p for p in ACCUM_PRESETS if ACCUM_PRESETS[p]["arithmetic"] == "fixed"]
SIGNED_SYMMETRIC = [p for p in FIXED if ACCUM_PRESETS[p]["signed"] and ACCUM_PRESETS[p]["rounding"] == "nearest-away"]
H = W = 4
BOX = Box(0, 0, W, H)


def buffer(preset: str, h: int = H, w: int = W) -> AccumulationBuffer:
    return AccumulationBuffer(AccumConfig(preset=preset, **ACCUM_PRESETS[preset]), w, h, MemoryTraffic())


@settings(max_examples=12, deadline=None)
@given(preset=st.sampled_from(FIXED), n=st.integers(1, 1024), image=arrays(np.uint8, (H, W, 4)))
def test_up_to_1024_passes_at_the_generators_weights_never_overflow_and_return_by_the_definition(preset, n, image):
    """n passes of one image at antialias.equal_weights (weight 1 while n frames of white fit, else the
    largest weight below fit/n whose n white operands fit) never overflow, whatever the colours; the
    returned byte is the definition's, round(n op(c) S 255 / (one 2**G)) clamped, computed here with
    fractions; and white returns as white, black as black."""
    acc = buffer(preset)
    cfg = acc.cfg
    weights, scale, _ = equal_weights(n, cfg)
    acc.clear(BOX, (0.0, 0.0, 0.0, 0.0))
    for w in weights:
        acc.accumulate(BOX, image, w)
    assert acc.work.overflow_components == 0
    out = acc.return_(BOX, scale)
    rnd = Rounding(cfg.rounding)
    wi = round_fraction(Fraction(weights[0]) * 2**cfg.weight_frac_bits, rnd)
    si = round_fraction(Fraction(scale) * 2**cfg.scale_frac_bits, rnd)
    one = acc.arith.one
    for c in np.unique(image):
        op = round_fraction(Fraction(int(c) * wi * one, 255 * 2**cfg.weight_frac_bits), rnd)
        want = min(max(round_fraction(Fraction(n * op * si * 255, one * 2**cfg.scale_frac_bits), rnd), 0), 255)
        assert np.all(out[image == c] == want), (c, want)
    white = np.full((H, W, 4), 255, np.uint8)
    acc.clear(BOX, (0.0, 0.0, 0.0, 0.0))
    for w in weights:
        acc.accumulate(BOX, white, w)
    assert np.all(acc.return_(BOX, scale) == 255)


@settings(max_examples=20, deadline=None)
@given(preset=st.sampled_from(SIGNED_SYMMETRIC), image=arrays(np.uint8, (H, W, 4)),
       w=st.floats(0.0625, 4.0, allow_nan=False, width=32))
def test_a_negative_weight_adds_exactly_the_negated_operand_and_returns_black(preset, image, w):
    """Signed formats with a symmetric rounding: ACCUMULATE at -w holds exactly minus what +w holds (the
    moving average's subtraction cancels bit for bit), and RETURN of a negative sum clamps to black."""
    plus, minus = buffer(preset), buffer(preset)
    plus.accumulate(BOX, image, w)
    minus.accumulate(BOX, image, -w)
    assert np.array_equal(minus.memory, -plus.memory)
    assert minus.work.overflow_components == 0
    assert np.all(minus.return_(BOX, 1.0) == 0)


@settings(max_examples=20, deadline=None)
@given(image=arrays(np.uint8, (H, W, 4), elements=st.integers(1, 255)), w=st.floats(0.0625, 4.0, width=32))
def test_the_unsigned_paper_format_wraps_every_negative_result_and_counts_it(image, w):
    """The paper's format is unsigned: a negative weight's nonzero operand cannot be held; it wraps
    modulo 2**16 and every such component is counted as an overflow (the paper's section 3.2 allows
    negative weights: on this format a subtraction must never take a component below zero)."""
    acc = buffer("paper")
    op = acc.arith.operand_table(-w)[0][image]
    acc.accumulate(BOX, image, -w)
    assert acc.work.overflow_components == int(np.count_nonzero(op))
    assert np.array_equal(acc.memory, np.mod(op, 1 << 16))


kernels = st.lists(st.floats(-1.0, 1.0, allow_nan=False, width=32), min_size=9, max_size=9)


@settings(max_examples=15, deadline=None)
@given(preset=st.sampled_from(FIXED), image=arrays(np.uint8, (6, 5, 4)), kernel=kernels,
       corner=st.tuples(st.integers(0, 4), st.integers(0, 5)), extent=st.tuples(st.integers(1, 5), st.integers(1, 6)))
def test_convolution_at_the_window_border_reads_the_nearest_window_pixel(preset, image, kernel, corner, extent):
    """accum_convolve of any box, the window's edges included: each tap reads the pixel at (x + i - 1,
    y + j - 1) clamped into the window (a replicated border), through its own rounded product; the
    sum is the nine products added exactly. Checked against that definition pixel by pixel."""
    h, w = image.shape[:2]
    x0, y0 = min(corner[0], w - 1), min(corner[1], h - 1)
    box = Box(x0, y0, min(x0 + extent[0], w), min(y0 + extent[1], h))
    acc = buffer(preset, h, w)
    fb = Framebuffer(FramebufferConfig(), w, h, MemoryTraffic())
    fb.colour["back"][...] = image
    ops = BoxOperations(RasterConfig(), fb, acc)
    ops.accum_convolve(SimpleNamespace(read_buffer="back"), box, kernel)
    tables = [acc.arith.operand_table(float(k))[0] for k in kernel]
    want = np.zeros((h, w, 4), np.int64)
    for y in range(box.y0, box.y1):
        for x in range(box.x0, box.x1):
            for j in range(3):
                for i in range(3):
                    yy, xx = min(max(y + j - 1, 0), h - 1), min(max(x + i - 1, 0), w - 1)
                    want[y, x] += tables[3 * j + i][image[yy, xx]]
    want = acc.fmt.fit(want)
    assert np.array_equal(acc.memory, want)
