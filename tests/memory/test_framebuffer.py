"""The framebuffer memory on its own: clears through masks and scissor boxes, draw_pixels, read_pixels,
swap, the traffic per memory, the depth clear's rounding and the stencil write mask.

Expectations come from the definitions (OpenGL 1.1 sections 4.2.3 and 4.3, and framebuffer's
docstring: a colour pixel is 4 bytes, a z value ceil(depth_bits / 8), a stencil value 1; a masked
write still moves whole pixels and a write with every component masked moves none), computed here
pixel by pixel with Python integers and Fractions, not with the unit's own code.
"""

from __future__ import annotations

from fractions import Fraction

import numpy as np
import pytest
from hypothesis import given, strategies as st

from archsim.core import jit
from archsim.core.config import config_from_dict
from archsim.core.stats import MemoryTraffic
from archsim.memory.framebuffer import Box, Framebuffer, fill_box

W, H = 7, 5
masks = st.tuples(*[st.booleans()] * 4)
rgbas = st.tuples(*[st.integers(0, 255)] * 4)


@st.composite
def boxes(draw, width=W, height=H):
    """A box whose corners may lie outside the window, or be inverted (an empty box)."""
    x0, x1 = draw(st.integers(-2, width + 2)), draw(st.integers(-2, width + 2))
    y0, y1 = draw(st.integers(-2, height + 2)), draw(st.integers(-2, height + 2))
    return Box(x0, y0, x1, y1)


def framebuffer(seed: int = 0, **cfg) -> Framebuffer:
    """A framebuffer whose every memory holds random contents (none of the tests starts from zeros)."""
    fb = Framebuffer(config_from_dict({"framebuffer": cfg}).framebuffer, W, H, MemoryTraffic())
    rng = np.random.default_rng(seed)
    for name in fb.colour:
        fb.colour[name][...] = rng.integers(0, 256, (H, W, 4))
    fb.depth[...] = rng.integers(0, fb.depth_max + 1, (H, W))
    fb.stencil[...] = rng.integers(0, 1 << fb.cfg.stencil_bits, (H, W))
    return fb


def moved(fb: Framebuffer) -> dict[str, tuple[int, int]]:
    """(bytes read, bytes written) per memory that moved any."""
    return {name: (b.bytes_read, b.bytes_written) for name, b in fb.traffic.buffers.items()
            if b.bytes_read or b.bytes_written}


def inside(box: Box, x: int, y: int) -> bool:
    return box.x0 <= x < box.x1 and box.y0 <= y < box.y1


def check_colour_write(fb: Framebuffer, before: dict, draw_buffer: str, box: Box, mask, source) -> int:
    """Every component of every colour buffer: source(x, y, c) where a draw buffer's pixel inside the
    box has component c enabled, else what it held before; and 4 bytes written per pixel of each draw
    buffer unless every component is masked. Returns the pixels written."""
    written = ("front", "back") if draw_buffer == "front_and_back" else (draw_buffer,)
    for name in fb.colour:
        for y in range(H):
            for x in range(W):
                for c in range(4):
                    hit = name in written and inside(box, x, y) and mask[c]
                    assert fb.colour[name][y, x, c] == (source(x, y, c) if hit else before[name][y, x, c])
    pixels = box.pixels * len(written) if any(mask) else 0
    assert moved(fb) == ({"colour": (0, 4 * pixels)} if pixels else {})
    return pixels


@given(boxes(), boxes())
def test_a_box_clipped_to_another_is_their_intersection(a, b):
    clipped = a.clip(b)
    for y in range(-3, H + 4):
        for x in range(-3, W + 4):
            assert inside(clipped, x, y) == (inside(a, x, y) and inside(b, x, y))
    assert clipped.pixels == sum(inside(clipped, x, y) for y in range(-3, H + 4) for x in range(-3, W + 4))


@given(boxes(), rgbas, masks, st.sampled_from(["front", "back", "front_and_back"]), st.integers(0, 1000))
def test_a_colour_clear_writes_the_masked_components_inside_the_box(box, rgba, mask, draw_buffer, seed):
    fb = framebuffer(seed)
    before = {name: c.copy() for name, c in fb.colour.items()}
    box = box.clip(fb.window)  # the machine clears its scissor box clipped to the window
    fb.clear_colour(draw_buffer, box, np.array(rgba, np.uint8), mask)
    pixels = check_colour_write(fb, before, draw_buffer, box, mask, lambda x, y, c: rgba[c])
    assert fb.work.colour_clear_pixels == pixels


@pytest.mark.parametrize("depth, stored", [
    (0.0, 0), (1.0, 2**24 - 1),
    (0.25, 4194304),  # 0.25 (2**24 - 1) = 4194303.75
    (0.75, 12582911),  # 12582911.25
    (0.5, 8388608),  # 8388607.5: half way, to the even neighbour
    (1e-9, 0),  # 0.0168
    (1 - 2**-25, 2**24 - 1),  # 16777214.5000000298...
])
def test_a_depth_clear_rounds_depth_times_the_largest_z_to_nearest(depth, stored):
    fb = framebuffer(1)
    box = Box(1, 1, 4, 3)
    before = fb.depth.copy()
    fb.clear_depth(box, depth)
    for y in range(H):
        for x in range(W):
            assert fb.depth[y, x] == (stored if inside(box, x, y) else before[y, x])
    assert moved(fb) == {"depth": (0, 3 * box.pixels)}  # 24-bit z: 3 bytes a value
    assert fb.work.depth_clear_pixels == box.pixels


def test_a_16_bit_depth_clear_scales_to_its_own_largest_z_and_moves_2_bytes_a_value():
    fb = framebuffer(2, depth_bits=16)
    fb.clear_depth(Box(0, 0, W, H), 0.5)
    assert np.all(fb.depth == 32768)  # 0.5 (2**16 - 1) = 32767.5, to the even neighbour
    assert moved(fb) == {"depth": (0, 2 * W * H)}


@given(boxes(), st.integers(0, 255), st.integers(0, 255), st.sampled_from([8, 4, 1]), st.integers(0, 1000))
def test_a_stencil_clear_writes_only_the_planes_of_its_writemask(box, value, writemask, bits, seed):
    fb = framebuffer(seed, stencil_bits=bits)
    before = fb.stencil.copy()
    box = box.clip(fb.window)
    fb.clear_stencil(box, value, writemask)
    for y in range(H):
        for x in range(W):
            for plane in range(bits):
                source = value if inside(box, x, y) and writemask >> plane & 1 else int(before[y, x])
                assert fb.stencil[y, x] >> plane & 1 == source >> plane & 1
            assert fb.stencil[y, x] >> bits == 0  # no value beyond the stencil planes
    assert moved(fb) == ({"stencil": (0, box.pixels)} if box.pixels else {})
    assert fb.work.stencil_clear_pixels == box.pixels


@given(st.integers(0, W - 1), st.integers(0, W), st.integers(0, H - 1), st.integers(0, H), masks,
       st.sampled_from(["back", "front_and_back"]), st.integers(0, 1000))
def test_draw_pixels_writes_its_image_into_the_box_through_the_mask(x0, dx, y0, dy, mask, draw_buffer, seed):
    box = Box(x0, y0, min(W, x0 + dx), min(H, y0 + dy))
    fb = framebuffer(seed)
    before = {name: c.copy() for name, c in fb.colour.items()}
    image = np.random.default_rng(seed + 1).integers(0, 256, (box.y1 - box.y0, box.x1 - box.x0, 4)).astype(np.uint8)
    fb.write_pixels(draw_buffer, box, image, mask, "draw_pixels_pixels")
    pixels = check_colour_write(fb, before, draw_buffer, box, mask, lambda x, y, c: image[y - y0, x - x0, c])
    assert fb.work.draw_pixels_pixels == pixels


@given(boxes(), st.sampled_from(["front", "back"]), st.integers(0, 1000))
def test_read_pixels_returns_the_box_bottom_row_first_and_reads_4_bytes_a_pixel(box, read_buffer, seed):
    fb = framebuffer(seed)
    box = box.clip(fb.window)
    image = fb.read_pixels(read_buffer, box)
    assert image.shape == (max(0, box.y1 - box.y0), max(0, box.x1 - box.x0), 4)
    for j in range(image.shape[0]):  # rows bottom to top, as OpenGL numbers them
        for i in range(image.shape[1]):
            assert image[j, i].tolist() == fb.colour[read_buffer][box.y0 + j, box.x0 + i].tolist()
    assert moved(fb) == ({"colour": (4 * box.pixels, 0)} if box.pixels else {})


def test_swap_exchanges_the_buffers_and_shows_the_old_back():
    fb = framebuffer(3)
    front, back = fb.colour["front"].copy(), fb.colour["back"].copy()
    shown = fb.swap()
    assert np.array_equal(shown, back) and np.array_equal(fb.colour["front"], back)
    assert np.array_equal(fb.colour["back"], front)
    fb.swap()
    assert np.array_equal(fb.colour["front"], front) and fb.work.swaps == 2
    assert moved(fb) == {}  # a swap flips which buffer is displayed: no memory moves


def test_a_single_buffered_framebuffer_shows_its_one_buffer_at_a_swap():
    fb = framebuffer(4, double_buffered=False)
    assert list(fb.colour) == ["front"]
    front = fb.colour["front"].copy()
    assert np.array_equal(fb.swap(), front) and np.array_equal(fb.colour["front"], front)
    assert fb.work.swaps == 1


@given(rgbas, st.integers(0, 1000))
def test_a_full_clear_is_a_fill_with_every_component(rgba, seed):
    """The unmasked clear's fast path (one 32-bit store per pixel) writes the same bytes as any other."""
    fb, ref = framebuffer(seed), framebuffer(seed)
    rgba = np.array(rgba, np.uint8)
    fb.clear_colour("back", fb.window, rgba, (True,) * 4)
    ref.write_pixels("back", ref.window, np.broadcast_to(rgba, (H, W, 4)), (True,) * 4, "draw_pixels_pixels")
    assert np.array_equal(fb.colour["back"], ref.colour["back"]) and np.all(fb.colour["back"] == rgba)
    assert moved(fb) == moved(ref) == {"colour": (0, 4 * W * H)}


def test_depth_clear_values_are_the_exact_rounding_of_a_fraction():
    """Every representable depth d of a fine grid: stored = floor(d (2**24 - 1) + 1/2), except that a
    value exactly half way goes to the even neighbour."""
    fb = framebuffer(5)
    box = Box(0, 0, 1, 1)
    for k in range(0, 2**10 + 1):
        d = k / 2**10
        fb.clear_depth(box, d)
        exact = Fraction(k, 2**10) * (2**24 - 1)
        down = exact.numerator // exact.denominator
        want = down + (exact - down > Fraction(1, 2) or (exact - down == Fraction(1, 2) and down % 2 == 1))
        assert fb.depth[0, 0] == want, d


@given(boxes(), st.sampled_from([np.uint8, np.uint32]), st.integers(0, 2**32 - 1), st.integers(0, 1000))
def test_fill_box_compiled_and_as_plain_python_writes_the_value_inside_the_box_only(box, dtype, value, seed):
    top = np.iinfo(dtype).max
    before = np.random.default_rng(seed).integers(0, top, (H, W), endpoint=True).astype(dtype)
    box = box.clip(Box(0, 0, W, H))  # (the clears' boxes are clipped to the window)
    value = dtype(value % (int(top) + 1))
    compiled, plain = before.copy(), before.copy()
    fill_box(compiled, box.y0, box.y1, box.x0, box.x1, value)
    with jit.disabled():
        fill_box(plain, box.y0, box.y1, box.x0, box.x1, value)
    for y in range(H):
        for x in range(W):
            assert compiled[y, x] == plain[y, x] == (value if inside(box, x, y) else before[y, x])


def test_the_clears_fill_holds_the_gil_where_other_kernels_release_it():
    """fill_box's reason to be a kernel (its docstring): the back end's thread keeps the GIL through a
    fill, where every other kernel releases it."""
    from archsim.memory.accumulation_buffer import add_shifted

    assert fill_box.jit.targetoptions["nogil"] is False
    assert add_shifted.jit.targetoptions["nogil"] is True
