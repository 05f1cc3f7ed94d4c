"""Work records: what one command did, as the functional models report it to the timing model.

The machine's run loop hands every command's record to `timing.consume(record)`, its one meeting
point with the timing model (PyMTL3's functional and cycle-level models meet at an interface in the
same way; gem5 layers its timing requests on the same accesses). A record says what the units did,
never how long it took: the timing model turns it into items and cycles from the config's cost
tables, and it never reads pixels, the GL state or the memories.

- StateChange: commands in a row that only change state (matrices, enables, ...); the geometry engine passes them.
- DrawItems: one draw call's work, item by item (vertices, triangles, spans, fragments).
- DrawBatch: consecutive draw calls of one state run as one batch, their DrawItems as one.
- Clear: a clear of colour, z or stencil planes (the image engines' fast clear) and/or accumulation.
- AccumOp: an accumulation-buffer operation on a box of pixels.
- PixelWrite: pixels from the host written into a box (draw_pixels).
- Resolve: a multisample framebuffer's samples box-filtered into a colour buffer (raster.samples > 1).
- Swap: the end of a frame (with the multisample framebuffer's resolve before it, if there is one).

Every record carries the bytes its command moved per memory (Traffic), as the memories counted them,
and its command's trace line; the operations on boxes carry which image engine owns how many of the box's pixels (Owners,
from archsim/units/interleave.py, the one model of the pixel interleave).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from archsim.units.image_engine import FragmentOutcomes

MEMORIES = ("colour", "depth", "stencil", "accum", "texture")


@dataclass(frozen=True)
class Traffic:
    """Bytes one command read and wrote per framebuffer memory: (len(MEMORIES), 2) int64, [read, written]."""

    bytes: np.ndarray = field(default_factory=lambda: np.zeros((len(MEMORIES), 2), np.int64))

    def moved(self, memory: str) -> int:
        """Bytes read and written of one memory."""
        return int(self.bytes[MEMORIES.index(memory)].sum())

    def total(self) -> int:
        return int(self.bytes.sum())


NO_TRAFFIC = Traffic()


@dataclass(frozen=True)
class Owners:
    """Which image engine owns how many pixels of a box [x0, x1) x [y0, y1): by_residue[k, e] is the
    pixels engine e owns in one row whose y mod n_ie is k (the interleave repeats every n_ie rows).
    The box's rows and per-engine totals follow without a pass over its pixels."""

    x0: int
    y0: int
    x1: int
    y1: int
    by_residue: np.ndarray  # (n_ie, engines) int64

    @property
    def width(self) -> int:
        return max(0, self.x1 - self.x0)

    @property
    def rows(self) -> int:
        return max(0, self.y1 - self.y0)

    @property
    def pixels(self) -> int:
        return self.width * self.rows

    def per_row(self) -> np.ndarray:
        """(rows, engines): the pixels each engine owns in each row of the box, bottom row first."""
        n_ie = self.by_residue.shape[0]
        return self.by_residue[(self.y0 + np.arange(self.rows)) % n_ie]

    def per_engine(self) -> np.ndarray:
        """(engines,): the pixels each engine owns in the box."""
        n_ie = self.by_residue.shape[0]
        residues = np.bincount((self.y0 + np.arange(self.rows)) % n_ie, minlength=n_ie)
        return residues @ self.by_residue


@dataclass
class Record:
    """What every record carries, set by the run loop: the bytes its command moved, its trace line."""

    traffic: Traffic = field(default=NO_TRAFFIC, kw_only=True)
    line: int = field(default=0, kw_only=True)


@dataclass
class StateChange(Record):
    """Commands that change state only, in a row: each costs the geometry engine a command's time.
    The record's line is the last one's."""

    commands: int = 1


@dataclass
class DrawItems(Record):
    """One draw call's work, item by item, as the functional units did it."""

    vertices: int  # vertices sent (every index of draw_elements)
    lights: int  # lights evaluated per vertex (0 unlit)
    clipped_at_vertex: np.ndarray  # (vertices,) clipped triangles completed at each vertex
    triangle_vertex: np.ndarray  # (m,) the vertex (position sent) completing each triangle set up, nondecreasing
    span_triangle: np.ndarray  # (ns,) each span's triangle (index into triangle_vertex), nondecreasing
    span_length: np.ndarray  # (ns,) fragments per span
    engine: np.ndarray  # (nf,) each fragment's image engine (span processor = engine // engines per sp)
    outcomes: FragmentOutcomes | None  # None when nothing was rasterised
    textured: bool = False  # the host sends each vertex's texture coordinates too


@dataclass
class DrawBatch(Record):
    """Consecutive draw calls under one state but for the modelview, the materials and the fragment
    state that the units ran as one batch (geometry_engine.merge): their items as one DrawItems, each
    call's vertices after the one before's (and each fragment's outcome code its own call's state's:
    fragment_path.prepare_runs), and each call's vertices sent, trace line and the state commands
    issued just before it, which the timing model issues with it, and the lights each call's vertices
    are lit by (0: an unlit call; items.lights is the batch's lit calls'). The timing model gives each
    call its own row (PipelineTiming)."""

    items: DrawItems
    sent: list[int]
    lines: list[int]
    commands: list[int]  # the state commands (modelview, material, fragment ones) just before each call but the first
    lights: list[int]


@dataclass
class Clear(Record):
    """glClear on the box: planes (colour, z or stencil, the fast clear) and/or the accumulation buffer.
    Either flag is False for an empty box."""

    owners: Owners
    planes: bool
    accum: bool
    samples: int = 1  # values per pixel the planes' clear writes (raster.samples with a multisample framebuffer)


@dataclass
class AccumOp(Record):
    """An accumulation op on the box: clear, accumulate, clear_accumulate, load, add, mult, return or
    convolve (accum_convolve)."""

    op: str
    owners: Owners
    # convolve: reads_from[e, e'] when engine e reads pixels engine e' owns (a pixel's neighbours)
    reads_from: np.ndarray | None = None


@dataclass
class PixelWrite(Record):
    """Pixels from the host written into the box, row by row (draw_pixels); an empty box writes nothing."""

    owners: Owners


@dataclass
class Resolve(Record):
    """The samples of the box's pixels box-filtered into the draw buffer(s): each engine reads its
    pixels' samples and writes their colour (the bytes are the record's traffic)."""

    owners: Owners


@dataclass
class Swap(Record):
    """The buffers swapped: a frame ends. resolve: the window's resolve that came first (a multisample
    framebuffer's; its bytes are the record's traffic)."""

    resolve: Resolve | None = None
