"""The multisample framebuffer's sample memory: colour, z and stencil per sample (raster.samples > 1).

What is modelled: RealityEngine's image memory (Akeley, SIGGRAPH 1993) holds 4 to 16 samples per pixel,
each with its own colour, z and stencil, beside the displayed colour buffers; the fragment path writes
the samples (one colour per fragment, to the samples it covers and that pass their own z and stencil
tests), and a resolve box-filters a pixel's samples into the displayed colour (the average of its N
sample colours, per component, rounded once by raster.resolve_rounding). The layout of the memory and
the resolve's arithmetic are not in this project's sources: the samples of a pixel are stored side by
side (a row of W pixels is W*N sample values, pixel x's sample i at column x*N + i), which is what lets
the image engines' own per-pixel operations (image_engine.test_fragment, write_colour) work on samples
unchanged.

With samples, every command that writes colour writes the samples: clears (colour, z, stencil), the
fragments, draw_pixels and accumulation RETURN (every sample of a pixel gets the pixel's value, as
OpenGL's multisample rules write pixel rectangles); the displayed colour buffers change only at a
resolve (the trace's resolve command, and every swap, which resolves the window into the buffer about
to be shown). A colour read (ACCUMULATE, LOAD, CLEAR_ACCUMULATE) reads the resolve of the box's samples.

Traffic is counted in the framebuffer's own memories, which the samples live in: a sample's colour is 4
bytes of colour memory, its z ceil(depth_bits / 8) bytes of depth memory, its stencil 1 byte of stencil
memory; MultisampleWork counts the sample memory's share of them.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from archsim.core.fixedpoint import Rounding, round_div
from archsim.core.stats import MemoryTraffic, WorkRecord, counter

COLOUR_BYTES = 4
STENCIL_BYTES = 1


@dataclass
class MultisampleWork(WorkRecord):
    """The multisample framebuffer's work (present in stats.json only with raster.samples > 1)."""

    fragments: int = counter("fragments", "fragments with at least one covered sample (one colour each)")
    empty_fragments: int = counter("fragments", "pixels inside a multisample span with no sample covered (iterated, "
                                   "nothing tested or written)")
    samples_covered: int = counter("samples", "covered samples of the fragments, each tested against its own z and "
                                   "stencil (the image engines' fragment counters count these: a covered sample is "
                                   "one fragment's tests and writes)")
    samples_passed: int = counter("samples", "covered samples that passed every test")
    sample_runs: int = counter("runs", "each sample's covered runs the area engine walked (one walk per sample)")
    resolves: int = counter("commands", "resolves (resolve commands and swaps)")
    resolve_pixels: int = counter("pixels", "pixels resolved (their samples box-filtered into a colour buffer)")
    sample_bytes_read: int = counter("bytes", "bytes read from the sample memory (colour, z, stencil of samples)")
    sample_bytes_written: int = counter("bytes", "bytes written to the sample memory")


class SampleMemory:
    """The N samples per pixel of one window (rows bottom to top; pixel x's sample i at column x*N + i)."""

    def __init__(self, samples: int, positions, width: int, height: int, depth_bits: int, stencil_bits: int,
                 resolve_rounding: str, traffic: MemoryTraffic):
        self.n, self.positions = samples, tuple(positions)
        self.width, self.height = width, height
        self.depth_bytes = (depth_bits + 7) // 8
        self.stencil_bits = stencil_bits
        self.rounding = Rounding(resolve_rounding)
        self.traffic = traffic
        self.work = MultisampleWork()
        self.colour = np.zeros((height, width * samples, 4), np.uint8)
        self.depth = np.zeros((height, width * samples), np.uint32)
        self.stencil = np.zeros((height, width * samples), np.uint8)

    @property
    def bytes_per_pixel(self) -> int:
        """The sample memory of one pixel: N samples of colour, z and stencil."""
        return self.n * (COLOUR_BYTES + self.depth_bytes + (STENCIL_BYTES if self.stencil_bits else 0))

    def _cols(self, box) -> slice:
        return slice(box.x0 * self.n, box.x1 * self.n)

    def _read(self, memory: str, nbytes: int) -> None:
        self.traffic.read(memory, nbytes)
        self.work.sample_bytes_read += int(nbytes)

    def _wrote(self, memory: str, nbytes: int) -> None:
        self.traffic.write(memory, nbytes)
        self.work.sample_bytes_written += int(nbytes)

    def count_fragments(self, read: np.ndarray, written: np.ndarray) -> None:
        """The sample memory's share of a draw call's traffic: (memories, ) bytes read and written (the
        framebuffer's counters have them already, image_engine.account)."""
        self.work.sample_bytes_read += int(read.sum())
        self.work.sample_bytes_written += int(written.sum())

    def clear_colour(self, box, rgba: np.ndarray, mask) -> None:
        if not any(mask) or box.pixels == 0:
            return
        region = self.colour[box.y0:box.y1, self._cols(box)]
        for c in range(4):
            if mask[c]:
                region[..., c] = rgba[c]
        self._wrote("colour", box.pixels * self.n * COLOUR_BYTES)

    def clear_depth(self, box, value: int) -> None:
        self.depth[box.y0:box.y1, self._cols(box)] = value
        self._wrote("depth", box.pixels * self.n * self.depth_bytes)

    def clear_stencil(self, box, value: int, writemask: int) -> None:
        limit = (1 << self.stencil_bits) - 1
        region = self.stencil[box.y0:box.y1, self._cols(box)]
        region[...] = (region & (~writemask & limit)) | (value & writemask & limit)
        self._wrote("stencil", box.pixels * self.n * STENCIL_BYTES)

    def write_pixels(self, box, rgba: np.ndarray, mask) -> None:
        """An image of the box's size written to every sample of its pixels, through the colour mask."""
        if not any(mask) or box.pixels == 0:
            return
        region = self.colour[box.y0:box.y1, self._cols(box)].reshape(box.y1 - box.y0, box.x1 - box.x0, self.n, 4)
        for c in range(4):
            if mask[c]:
                region[..., c] = rgba[..., None, c]
        self._wrote("colour", box.pixels * self.n * COLOUR_BYTES)

    def resolve(self, box) -> np.ndarray:
        """The box's pixels as (h, w, 4) uint8: each component the sum of the pixel's N sample values
        over N, rounded once by raster.resolve_rounding (the sum is at most 16 * 255, so exact in int64;
        the quotient is in [0, 255], so no clamp is needed)."""
        h, w = box.y1 - box.y0, box.x1 - box.x0
        region = self.colour[box.y0:box.y1, self._cols(box)].reshape(h, w, self.n, 4)
        total = region.sum(axis=2, dtype=np.int64)
        self._read("colour", box.pixels * self.n * COLOUR_BYTES)
        return round_div(total, self.n, self.rounding).astype(np.uint8)
