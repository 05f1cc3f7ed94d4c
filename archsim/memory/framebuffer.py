"""The framebuffer memory of one window: colour (RGBA8, double-buffered), z and stencil.

What is modeled (pstech/7, pstech/22): 24-bit RGB plus 8-bit alpha per pixel, double-buffered; a
24-bit z buffer; 8 stencil planes. Only the trace's window is held, not the whole 1280x1024 screen,
and z and stencil memory exist only once a trace clears or uses them. Rows are stored bottom to top,
as OpenGL numbers them.

Traffic is counted in bytes per memory: a colour pixel is 4 bytes (RGB + alpha), a z value
ceil(depth_bits / 8) bytes, a stencil value 1 byte. A masked write still writes whole pixels (the
VRAM write mask selects bits within the word), so it counts the whole pixel; a write with every
component masked off writes nothing.

With raster.samples > 1 the framebuffer has a sample memory (sample_memory.py): clears, pixel writes
and colour reads go to the samples, and the colour buffers are written by resolve().
"""

from __future__ import annotations

import functools
from dataclasses import dataclass
from fractions import Fraction

import numpy as np

from archsim.core import jit
from archsim.core.config import FramebufferConfig
from archsim.core.fixedpoint import Rounding, round_fraction
from archsim.core.stats import MemoryTraffic, WorkRecord, counter

COLOUR_BYTES = 4


@dataclass
class FramebufferWork(WorkRecord):
    colour_clear_pixels: int = counter("pixels", "colour pixels cleared (every selected draw buffer counts)")
    depth_clear_pixels: int = counter("pixels", "z values cleared")
    stencil_clear_pixels: int = counter("pixels", "stencil values cleared")
    draw_pixels_pixels: int = counter("pixels", "pixels written by draw_pixels")
    return_pixels: int = counter("pixels", "colour pixels written by accumulation RETURN")
    swaps: int = counter("frames", "buffer swaps (frames displayed)")


@dataclass(frozen=True)
class Box:
    """A half-open pixel rectangle [x0, x1) x [y0, y1) in window coordinates."""

    x0: int
    y0: int
    x1: int
    y1: int

    @property
    def pixels(self) -> int:
        return max(0, self.x1 - self.x0) * max(0, self.y1 - self.y0)

    @property
    def slices(self) -> tuple[slice, slice]:
        return slice(self.y0, self.y1), slice(self.x0, self.x1)

    def clip(self, other: Box) -> Box:
        x0, y0 = max(self.x0, other.x0), max(self.y0, other.y0)
        return Box(x0, y0, max(x0, min(self.x1, other.x1)), max(y0, min(self.y1, other.y1)))


@functools.lru_cache(maxsize=256)
def _window_depth(depth: float, depth_max: int) -> int:
    """depth in [0, 1] as window z: depth * depth_max rounded to nearest, ties to even, exactly (kept
    per value: every clear asks for the same one)."""
    return round_fraction(Fraction(depth) * depth_max, Rounding.NEAREST_EVEN)


@jit.kernel(holds_gil=True)
def fill_box(buffer, y0, y1, x0, x1, value):
    """buffer[y0:y1, x0:x1] = value, for a clear's fill of a whole buffer's box (buffer 2-D and
    C-contiguous: the window's buffer itself, so that every box makes the same build). Holding the
    GIL: a clear is three fills of tens of microseconds on the back end's thread, and numpy's fill
    releases the GIL, after which the back end waited about 90 us a fill to take it back while the
    loop ran its draw chain (Figure 11's clears waited 11-31 ms a run, now 0-2; the run, the two fills
    in turns: 17 of 20 rounds faster, median 0.92; reports/speed-note.md)."""
    buffer[y0:y1, x0:x1] = value


class Framebuffer:
    def __init__(self, cfg: FramebufferConfig, width: int, height: int, traffic: MemoryTraffic):
        self.cfg = cfg
        self.width, self.height = width, height
        self.window = Box(0, 0, width, height)
        self.traffic = traffic
        self.work = FramebufferWork()
        names = ("front", "back") if cfg.double_buffered else ("front",)
        self.colour = {name: np.zeros((height, width, 4), np.uint8) for name in names}
        self.depth_bytes = (cfg.depth_bits + 7) // 8
        self.depth_max = (1 << cfg.depth_bits) - 1
        self._depth: np.ndarray | None = None
        self._stencil: np.ndarray | None = None
        self.samples = None  # the multisample framebuffer's SampleMemory (raster.samples > 1), set by the machine

    @property
    def depth(self) -> np.ndarray:
        if self._depth is None:
            self._depth = np.zeros((self.height, self.width), np.uint32)
        return self._depth

    @property
    def stencil(self) -> np.ndarray:
        if self._stencil is None:
            self._stencil = np.zeros((self.height, self.width), np.uint8)
        return self._stencil

    @staticmethod
    def targets(draw_buffer: str) -> tuple[str, ...]:
        return ("front", "back") if draw_buffer == "front_and_back" else (draw_buffer,)

    def clear_colour(self, draw_buffer: str, box: Box, rgba: np.ndarray, mask: tuple[bool, bool, bool, bool]):
        """Set the colour of every pixel in box of the draw buffer(s), through the write mask."""
        rgba = np.asarray(rgba, np.uint8).reshape(4)
        if self.samples is not None:  # the samples are the buffer drawn into, whichever is displayed
            self.samples.clear_colour(box, rgba, mask)
            self.work.colour_clear_pixels += box.pixels if any(mask) else 0
            return
        for name in self.targets(draw_buffer):
            if all(mask) and box.pixels:  # every plane: one 32-bit store per pixel (a fill, not a broadcast copy)
                words = self.colour[name].view(np.uint32).reshape(self.height, self.width)
                fill_box(words, box.y0, box.y1, box.x0, box.x1, rgba.view(np.uint32)[0])
                self.traffic.write("colour", box.pixels * COLOUR_BYTES)
            else:
                self._write(name, box, np.broadcast_to(rgba, (box.y1 - box.y0, box.x1 - box.x0, 4)), mask)
            self.work.colour_clear_pixels += box.pixels if any(mask) else 0

    def clear_depth(self, box: Box, depth: float) -> None:
        # Window z is a depth_bits unsigned integer; 1.0 is the largest value (OpenGL's mapping),
        # rounded to nearest, ties to even.
        value = _window_depth(depth, self.depth_max)
        self.work.depth_clear_pixels += box.pixels
        if self.samples is not None:
            self.samples.clear_depth(box, value)
            return
        fill_box(self.depth, box.y0, box.y1, box.x0, box.x1, np.uint32(value))
        self.traffic.write("depth", box.pixels * self.depth_bytes)

    def clear_stencil(self, box: Box, value: int, writemask: int) -> None:
        if self.samples is not None:
            self.samples.clear_stencil(box, value, writemask)
            self.work.stencil_clear_pixels += box.pixels
            return
        limit = (1 << self.cfg.stencil_bits) - 1
        keep = ~writemask & limit
        if keep:
            region = self.stencil[box.slices]
            region[...] = (region & keep) | (value & writemask & limit)
        else:  # every plane written: a fill (no read of the old values, no temporaries)
            fill_box(self.stencil, box.y0, box.y1, box.x0, box.x1, np.uint8(value & limit))
        self.work.stencil_clear_pixels += box.pixels
        self.traffic.write("stencil", box.pixels)

    def _write(self, name: str, box: Box, rgba: np.ndarray, mask) -> None:
        if not any(mask) or box.pixels == 0:
            return
        region = self.colour[name][box.slices]
        if all(mask):
            region[...] = rgba
        else:
            for c in range(4):
                if mask[c]:
                    region[..., c] = rgba[..., c]
        self.traffic.write("colour", box.pixels * COLOUR_BYTES)

    def write_pixels(self, draw_buffer: str, box: Box, rgba: np.ndarray, mask, counter_name: str) -> None:
        """Write an image of box's size into the draw buffer(s) through the write mask (with samples:
        into every sample of its pixels, once whatever the draw buffer)."""
        if self.samples is not None:
            self.samples.write_pixels(box, rgba, mask)
            if any(mask):
                setattr(self.work, counter_name, getattr(self.work, counter_name) + box.pixels)
            return
        for name in self.targets(draw_buffer):
            self._write(name, box, rgba, mask)
            if any(mask):
                setattr(self.work, counter_name, getattr(self.work, counter_name) + box.pixels)

    def read_pixels(self, read_buffer: str, box: Box) -> np.ndarray:
        """The box's colours (with samples: the resolve of its samples, which the colour buffers hold
        only after a resolve)."""
        if self.samples is not None:
            return self.samples.resolve(box)
        self.traffic.read("colour", box.pixels * COLOUR_BYTES)
        return self.colour[read_buffer][box.slices]

    def resolve(self, draw_buffer: str, box: Box) -> None:
        """Box-filter the samples of the box's pixels into the draw buffer(s) (every component: the
        colour mask applied when the samples were written)."""
        rgba = self.samples.resolve(box)
        for name in self.targets(draw_buffer):
            self._write(name, box, rgba, (True, True, True, True))
        self.samples.work.resolves += 1
        self.samples.work.resolve_pixels += box.pixels

    def swap(self) -> np.ndarray:
        """Flip front and back; returns the new front buffer (what the display now shows)."""
        if self.cfg.double_buffered:
            self.colour["front"], self.colour["back"] = self.colour["back"], self.colour["front"]
        self.work.swaps += 1
        return self.colour["front"]
