"""The commands that work on a box of framebuffer memory: clears, pixel writes and accumulation ops.

On the VGX the Image Engines execute them on the pixels they own (pstech/13, pstech/17): the fast
clear of colour, z and stencil planes, draw_pixels' writes from the host, and the accumulation
buffer's operations on the MultiBuffer memory (or, on the base VGX, the host's software emulation,
which the timing model accounts for; the values are the same). This is their functional model: each
operation changes the memories of the box (the window, cut to the scissor box) and returns its work
record, with the pixels each engine owns (units/interleave.py) for the timing model. The bytes moved
are counted by the memories themselves (framebuffer.py, accumulation_buffer.py).
"""

from __future__ import annotations

import functools
from fractions import Fraction
from typing import TYPE_CHECKING

import numpy as np

from archsim.core.config import RasterConfig
from archsim.core.fixedpoint import Rounding, round_fraction
from archsim.core.records import AccumOp, Clear, Owners, PixelWrite, Resolve
from archsim.memory.accumulation_buffer import AccumulationBuffer
from archsim.memory.framebuffer import COLOUR_BYTES, Box, Framebuffer
from archsim.units.interleave import neighbour_owners, owners

if TYPE_CHECKING:
    from archsim.decoder import GLState

# Per-fragment operations that this version does not apply to draw_pixels rectangles.
FRAGMENT_CAPS = ("depth_test", "stencil_test", "blend")


@functools.lru_cache(maxsize=1024)
def unorm8(v: float) -> int:
    """A colour component in 0..1 (clamped) as 8 bits: round(v * 255), ties to even (kept per value: a
    pass's clear asks for the same four, and the exact rational arithmetic was half of a clear's time)."""
    return round_fraction(Fraction(min(max(v, 0.0), 1.0)) * 255, Rounding.NEAREST_EVEN)


class BoxOperations:
    """The box commands of one window's memories (accum is None when the trace uses no accumulation)."""

    def __init__(self, raster: RasterConfig, framebuffer: Framebuffer, accum: AccumulationBuffer | None):
        self.raster, self.framebuffer, self.accumulation = raster, framebuffer, accum

    def owners(self, box: Box) -> Owners:
        r = self.raster
        return owners(box, r.span_processors, r.image_engines_per_span_processor, r.image_engine_interleave)

    def clear(self, st: GLState, box: Box, buffers) -> Clear:
        """glClear of the named buffers, through the masks."""
        fb = self.framebuffer
        planes = False  # colour, z or stencil: the image engines' fast clear
        if "color" in buffers:
            rgba = np.array([unorm8(v) for v in st.clear_colour], np.uint8)
            fb.clear_colour(st.draw_buffer, box, rgba, st.colour_mask)
            planes = True
        if "depth" in buffers and st.fragment.depth_write:  # glDepthMask(false) also stops clears
            fb.clear_depth(box, st.clear_depth)
            planes = True
        if "stencil" in buffers:
            fb.clear_stencil(box, st.clear_stencil, st.fragment.stencil_writemask)
            planes = True
        if "accum" in buffers:
            self.accumulation.clear(box, st.clear_accum)
        samples = fb.samples.n if fb.samples is not None else 1
        return Clear(self.owners(box), planes and box.pixels > 0, "accum" in buffers and box.pixels > 0, samples)

    def draw_pixels(self, st: GLState, box: Box, x: int, y: int, image: np.ndarray) -> PixelWrite:
        """An RGB or RGBA image with its lower left corner at (x, y), cut to the box."""
        on = [cap for cap in FRAGMENT_CAPS if cap in st.enabled]
        if on:
            raise ValueError(f"{on[0]} is enabled, and this version does not apply per-fragment operations "
                             f"to pixel rectangles")
        if image.shape[2] == 3:
            image = np.concatenate([image, np.full(image.shape[:2] + (1,), 255, np.uint8)], axis=2)
        box = Box(x, y, x + image.shape[1], y + image.shape[0]).clip(box)
        if box.pixels:
            part = image[box.y0 - y:box.y1 - y, box.x0 - x:box.x1 - x]
            self.framebuffer.write_pixels(st.draw_buffer, box, part, st.colour_mask, "draw_pixels_pixels")
        return PixelWrite(self.owners(box))

    def resolve(self, st: GLState, box: Box) -> Resolve:
        """The multisample framebuffer's samples of the box box-filtered into the draw buffer(s)."""
        if box.pixels:
            self.framebuffer.resolve(st.draw_buffer, box)
        return Resolve(self.owners(box))

    def accum(self, st: GLState, box: Box, op: str, value: float) -> AccumOp:
        """One accumulation op (trace.ACCUM_OPS) with its weight, constant or scale."""
        acc, fb = self.accumulation, self.framebuffer
        if box.pixels == 0:
            pass
        elif op == "clear":
            acc.clear(box, (value,) * 4)
        elif op in ("accumulate", "load", "clear_accumulate"):
            getattr(acc, op)(box, fb.read_pixels(st.read_buffer, box), value)
        elif op == "add":
            acc.add(box, value)
        elif op == "mult":
            acc.mult(box, value)
        elif op == "return":
            fb.write_pixels(st.draw_buffer, box, acc.return_(box, value), st.colour_mask, "return_pixels")
        else:  # pragma: no cover - trace.ACCUM_OPS and this dispatch must agree
            raise AssertionError(op)
        return AccumOp(op, self.owners(box))

    def accum_convolve(self, st: GLState, box: Box, kernel) -> AccumOp:
        """ACCUMULATE of the read buffer convolved by a 3x3 kernel (accumulation_buffer.accumulate_convolved)."""
        fb = self.framebuffer
        if box.pixels:
            # the box and a one-pixel border, each border pixel outside the window replaced by the
            # nearest window pixel (a replicated border)
            ys = np.clip(np.arange(box.y0 - 1, box.y1 + 1), 0, fb.height - 1)
            xs = np.clip(np.arange(box.x0 - 1, box.x1 + 1), 0, fb.width - 1)
            colour = fb.colour[st.read_buffer][np.ix_(ys, xs)]
            fb.traffic.read("colour", 9 * box.pixels * COLOUR_BYTES)  # each pixel's 3x3 neighbourhood
            self.accumulation.accumulate_convolved(box, colour, kernel)
        r = self.raster
        reads = neighbour_owners(box, fb.window, r.span_processors, r.image_engines_per_span_processor,
                                 r.image_engine_interleave)
        return AccumOp("convolve", self.owners(box), reads_from=reads)
