"""The VGX's timing: the functional units' work items run through one FIFO-coupled network.

The network (network.py's model: one server per unit, input FIFOs of the configured depth counted in
items of the upstream unit, blocking after service), upstream to downstream:

    geometry_engine -> vertex_reorganizer -> poly_engine -> area_engine -> span_processor[i]  (i < 5)
                                                                        -> image_engine[4 i + k]  (k < 4)

The host supplies the Geometry Engine's items (it is the source unit: no FIFO; the host is never the
bottleneck of command issue, but its own work, software accumulation, delays what it issues next).

What an item is, per unit (each built with numpy from the functional model's work, never per pixel
in Python):
- draw call: one geometry_engine item per vertex sent; one vertex_reorganizer item per vertex, whose
  children are the triangles it completes (a triangle leaves the reorganizer when its last vertex
  arrives; clipping may make several, culling none); one poly_engine item per triangle set up, whose
  children are its spans; one area_engine item per span, whose children are its fragments, all in
  span_processor[x mod 5]; one span_processor item per fragment (the first of a span also pays the
  span's setup), whose child is the fragment's image_engine item, costed by its outcome (the tests
  passed or failed, the bytes it moved, blending).
- a command that reaches the image engines (clears, accumulation ops): one item each at the geometry
  engine, reorganizer and poly engine, then one area_engine item per span processor with work, one
  span_processor item per image engine with work, and that engine's item doing its pixels.
- a pixel write (draw_pixels, software RETURN): the same, one row of the box at a time, the geometry
  engine's item moving the row's pixels through its pixel path; rows pipeline behind each other.
- state commands (matrices, enables, ...): command_cycles each at the geometry engine, gathered into
  one childless item ahead of the next draw call or operation.
- software accumulation (accum.implementation = "software", the base VGX): an op that reads the colour
  buffer waits until the pipeline has drained (as glReadPixels does), the host reads the pixels and
  does the op in its memory; nothing after it is issued before the host is done. RETURN computes on
  the host and then writes its pixels down the pipeline.

Service times: an item's cost in cycles of its unit's clock, from the unit's cost table (topology.py), times the
unit's ticks per cycle, rounded up to a whole tick (costs are read as exact decimals, so 0.8 cycles
is 4/5 exactly), and at least one tick. The model clock ("cycles" in every figure) is the least common
multiple of the unit clocks, so every unit cycle is a whole number of model cycles.

The network's units, their FIFOs and cost tables are data (topology.py). The machine hands every
command's work record (archsim/core/records.py) to consume(), the model's one entry point. Each draw
call or operation is one chunk of items in preorder (items.py), solved exactly by
chunks.ChunkedTiming in one pass with the FIFO and unit state carried over, so memory stays
proportional to a draw call while the pipeline overlaps draw calls, passes and frames as the hardware
does. The cycles and the traffic are accounted per pass and per frame in segments.py.
"""

from __future__ import annotations

from fractions import Fraction
from functools import singledispatchmethod

import numpy as np

from archsim.core.config import Config
from archsim.core.records import AccumOp, Clear, DrawItems, Owners, PixelWrite, StateChange, Swap
from archsim.timing.chunks import ChunkedTiming
from archsim.timing.items import Level, assemble, draw_chunk
from archsim.timing.network import Network
from archsim.timing.segments import Ledger
from archsim.timing.topology import layout

# The accumulation ops that take the colour buffer in: they end a pass, and in software they read pixels back.
READS_COLOUR = ("accumulate", "load", "clear_accumulate", "convolve")


class PipelineTiming:
    def __init__(self, config: Config):
        self.layout = lay = layout(config)
        self.unit_names, self.clock_khz, self.costs = lay.unit_names, lay.clock_khz, lay.costs
        self.n_ie = config.raster.image_engines_per_span_processor
        self.sp0, self.ie0 = lay.first["span_processor"], lay.first["image_engine"]
        self.ids = np.array([lay.first[n] for n in ("geometry_engine", "vertex_reorganizer", "poly_engine",
                                                   "area_engine", "span_processor", "image_engine")], np.int64)
        self.chunks = ChunkedTiming(lay.network_names, lay.parent_unit, lay.fifo_depth)
        self.software = config.accum.implementation == "software"
        self.ledger = Ledger(self.unit_names, self.clock_khz, self.software)
        self.recorded: list | None = None  # set to [] to keep every chunk's items (for the stepped reference)
        self.pending = 0  # state commands not yet issued
        self.host_free = 0  # the host's work is done by this cycle
        self._chunk_busy = np.zeros(len(lay.network_names), np.int64)  # the last chunk's busy cycles per unit

    @property
    def end(self) -> int:
        """The cycle at which all the work issued so far is done."""
        return max(self.chunks.drain_cycle, self.host_free)

    # ------------------------------------------------------------------------- the work records
    def consume(self, record) -> None:
        """One command's work record: its traffic is accounted, its items timed. A draw call's cost is
        the cycles it adds to the end of the work issued so far (the pipeline overlaps it with what came
        before; state commands before it are issued with it), with its busiest unit."""
        self.ledger.add_traffic(record.traffic)
        before = self.end
        self._consume(record)
        if isinstance(record, DrawItems):
            busiest = int(np.argmax(self._chunk_busy))
            self.ledger.open.draws.append((record.line, self.end - before, self.unit_names[busiest],
                                           int(self._chunk_busy[busiest])))

    @singledispatchmethod
    def _consume(self, record) -> None:  # pragma: no cover - every record type has its method below
        raise TypeError(f"timing: no rule for a {type(record).__name__} record")

    @_consume.register
    def _(self, record: StateChange) -> None:
        self.command()

    @_consume.register
    def _(self, d: DrawItems) -> None:
        self.draw(d)

    @_consume.register
    def _(self, record: Clear) -> None:
        """A clear of colour, z and/or stencil (planes: the fast clear) and/or the accumulation buffer."""
        ie = self.costs["image_engine"]
        per_pixel = ie.q["fast_clear_pixel"] if record.planes else 0
        accum = record.accum
        if accum and self.software:
            self._host_op("clear", record.owners, reads=False)
            accum = False
        per_pixel += ie.q["accum_clear_pixel"] if accum else 0
        if per_pixel:
            self._engine_op(record.owners, per_pixel)
        else:
            self.command()

    @_consume.register
    def _(self, record: AccumOp) -> None:
        """An accumulation op on the box, costed by the bytes the memories moved for it."""
        op, owners = record.op, record.owners
        before = self.end
        if self.software:
            self._host_op(op, owners, reads=op in READS_COLOUR)
            if op == "return":
                self._pixel_write(owners, record.traffic.moved("colour"))
        elif owners.pixels:
            ie = self.costs["image_engine"]
            # a clear of the accumulation buffer is a block write: its rate, not its bytes, sets its time
            kind, nbytes = ("accum_clear_pixel", 0) if op == "clear" else (op, record.traffic.total())
            self._engine_op(owners, ie.q[kind], nbytes)
        else:
            self.command()
        self.flush()
        self.ledger.open.accum += self.end - before
        if op in READS_COLOUR:
            self.ledger.close("pass", record.line, self.end)

    @_consume.register
    def _(self, record: PixelWrite) -> None:
        self._pixel_write(record.owners, record.traffic.total())

    @_consume.register
    def _(self, record: Swap) -> None:
        self.command()  # the swap
        self.flush()
        self.ledger.close("frame", record.line, self.end)

    # ------------------------------------------------------------------------- items
    def command(self) -> None:
        """A state command: it costs the geometry engine command_cycles, issued with the next chunk."""
        self.pending += 1

    def draw(self, d: DrawItems) -> None:
        ge, vr, pe, ae, sp, ie = (self.costs[k] for k in ("geometry_engine", "vertex_reorganizer", "poly_engine",
                                                          "area_engine", "span_processor", "image_engine"))
        n, m = d.vertices, d.triangle_vertex.shape[0]
        g = ge.q
        ge_num = np.full(n, g["vertex"] + d.lights * g["light"], np.int64)
        ge_num += d.clipped_at_vertex * g["clip"]
        ns, nf = d.span_length.shape[0], d.engine.shape[0]
        head = self._take_pending()
        N = (head > 0) + 2 * n + m + ns + 2 * nf
        unit, service, parent, ready = (np.empty(N, np.int64) for _ in range(4))
        o = d.outcomes
        per = (ie.q["fragment"] + o.blends * ie.q["blend"] + o.bytes * ie.q["byte"]
               if o is not None else np.zeros(3, np.int64))
        sp_ticks = sp.ticks([sp.q["fragment"], sp.q["fragment"] + sp.q["span"]])
        done = draw_chunk(self.ids, ge.ticks(ge_num), head, self.host_free, int(vr.ticks(vr.q["vertex"])),
                          d.triangle_vertex, int(pe.ticks(pe.q["triangle"])), d.span_triangle, d.span_length,
                          int(ae.ticks(ae.q["span"])), self.n_ie, int(sp_ticks[0]), int(sp_ticks[1]), d.engine,
                          ie.ticks(per), o.result if o is not None else np.zeros(0, np.int8),
                          unit, service, parent, ready)
        if done != N:  # pragma: no cover - DrawItems' order rules (nondecreasing triangle_vertex, span_triangle)
            raise RuntimeError("timing: a draw call's triangles or spans are out of order")
        self._solve(unit, service, parent, ready)

    def _pixel_write(self, owners: Owners, nbytes: int) -> None:
        """Pixels from the host written into the box (draw_pixels, software RETURN), row by row."""
        if owners.pixels == 0:
            self.command()
            return
        ge, ie = self.costs["geometry_engine"], self.costs["image_engine"]
        per_pixel = ie.q["pixel_write"] + Fraction(nbytes, owners.pixels) * ie.q["byte"]
        row_ge = np.full(owners.rows, ge.ticks(ge.q["pixel"] * owners.width), np.int64)
        self._broadcast(owners.per_row(), row_ge, per_pixel)

    def flush(self) -> None:
        """Issue the state commands still pending (at the end of a frame or run, or before a host op)."""
        if self.pending:
            self._run([])

    def finish(self, line: int) -> None:
        """The end of the trace: what came after the last swap becomes a segment of its own."""
        self.flush()
        if not self.ledger.segments or self.end > self.ledger.last_end:
            self.ledger.close("end", line, self.end)

    def report(self) -> tuple[list[tuple[dict, list[dict], list]], dict]:
        """Per frame (its figures, its passes' figures, its draw calls) and the whole run's figures."""
        return self.ledger.report()

    def schema(self) -> dict[str, dict[str, str]]:
        return self.ledger.schema()

    # ------------------------------------------------------------------------- the network
    def _engine_op(self, owners: Owners, per_pixel, nbytes: int = 0) -> None:
        """A command every image engine with pixels in the box executes on its pixels."""
        ie = self.costs["image_engine"]
        pixels = owners.per_engine()
        per_pixel = per_pixel + (Fraction(nbytes, owners.pixels) * ie.q["byte"] if owners.pixels else 0)
        ge = self.costs["geometry_engine"]
        self._broadcast(pixels[None, :], np.array([ge.ticks(ge.q["command"])]), per_pixel)

    def _broadcast(self, engine_pixels: np.ndarray, ge_ticks: np.ndarray, per_pixel) -> None:
        """Items (r, engines) of pixels for the image engines, one command per row r: a geometry engine
        item (ge_ticks[r]), reorganizer and poly engine items, area engine items for the span processors
        with pixels, span processor items for their engines with pixels, and the engines' items."""
        vr, pe, ae, sp, ie = (self.costs[k] for k in ("vertex_reorganizer", "poly_engine", "area_engine",
                                                      "span_processor", "image_engine"))
        R = engine_pixels.shape[0]
        r_idx = np.arange(R)
        eng_r, eng_e = np.nonzero(engine_pixels)  # row-major: rows in order, engines in order
        n_sp = self.layout.count["span_processor"]
        sp_of = eng_e // self.n_ie
        key = eng_r * n_sp + sp_of
        ae_keys = np.unique(key)  # the (row, span processor) pairs with pixels, in order
        ae_parent = ae_keys // n_sp  # each pair's row
        sp_parent = np.searchsorted(ae_keys, key)
        cmd = lambda c: c.ticks(c.q["command"])  # noqa: E731
        pix = engine_pixels[eng_r, eng_e]
        per_pixel = Fraction(per_pixel)
        num = (pix * per_pixel.numerator + per_pixel.denominator - 1) // per_pixel.denominator  # ceil
        ie_ticks = ie.ticks(num + ie.q["command"])
        ids = self.ids
        levels = [Level.source(ids[0], ge_ticks),
                  Level(R, ids[1], int(cmd(vr)), r_idx),
                  Level(R, ids[2], int(cmd(pe)), r_idx),
                  Level(ae_keys.size, ids[3], int(cmd(ae)), ae_parent),
                  Level(eng_e.size, self.sp0 + sp_of, int(cmd(sp)), sp_parent),
                  Level(eng_e.size, self.ie0 + eng_e, ie_ticks, np.arange(eng_e.size))]
        self._run(levels)

    def _take_pending(self) -> int:
        """The geometry engine's ticks for the state commands not yet issued (0 for none); they go first in
        the next chunk, as one childless item."""
        if not self.pending:
            return 0
        ge = self.costs["geometry_engine"]
        ticks = int(ge.ticks(self.pending * ge.q["command"]))
        self.pending = 0
        return ticks

    def _run(self, levels: list) -> None:
        """Solve one chunk: the pending state commands first, then the levels (GE, VR, PE, AE, SP, IE)."""
        head = self._take_pending()
        if head:
            first = Level.source(self.ids[0], np.array([head]))
            levels = [first.join(levels[0])] + levels[1:] if levels else [first]
            if len(levels) > 1:
                levels[1] = levels[1].shifted(1)
        unit, service, parent = assemble(levels)
        self._solve(unit, service, parent, np.where(parent < 0, self.host_free, 0))  # the host issues the sources

    def _solve(self, unit, service, parent, ready) -> None:
        t = self.chunks.run(unit, service, parent, ready=ready)
        self._chunk_busy = t.busy
        if self.recorded is not None:
            self.recorded.append((unit, service, parent, ready))
        host = np.zeros(1, np.int64)  # the host takes no part in the network
        self.ledger.attribute(unit, t.start, t.finish, t.leave, np.concatenate([t.busy, host]),
                              np.concatenate([t.stalled, host]))

    def _host_op(self, op: str, owners: Owners, reads: bool) -> None:
        """Software accumulation: the host's share of an op on the box's pixels."""
        self.flush()
        h = self.costs["host"]
        start = max(self.chunks.drain_cycle, self.host_free) if reads else self.host_free
        num = owners.pixels * (h.q[op] + (h.q["read"] if reads else 0))
        busy = int(h.ticks(num)) if owners.pixels else 0
        self.host_free = start + busy
        self.ledger.attribute(np.array([self.layout.host]), np.array([start]), np.array([start + busy]),
                              np.array([start + busy]))

    def recorded_network(self) -> Network:
        """Every chunk recorded so far as one network (the chunks' items in order, parents made global):
        the network whose exact timing the chunks computed, for the stepped reference to check."""
        sizes = [len(c[0]) for c in self.recorded]
        offsets = np.concatenate([[0], np.cumsum(sizes)]).astype(np.int64)
        cat = lambda i: np.concatenate([c[i] for c in self.recorded]).astype(np.int64)  # noqa: E731
        parent = np.concatenate([np.where(c[2] < 0, -1, c[2] + off) for c, off in zip(self.recorded, offsets)])
        ch = self.chunks
        return Network(ch.unit_names, ch.parent_unit, ch.fifo_depth, cat(0), cat(1), parent.astype(np.int64),
                       ready=cat(3))


class NoTiming:
    """The machine without its timing model (`archsim run --no-timing`, gem5's atomic mode): the units'
    functional models run as always and their work records are kept, but no item reaches a timing
    network, and stats.json has no timing figures. For images and work counts when cycles are not
    wanted, and for measuring what the functional models cost on their own (archsim.tools.bench)."""

    clock_khz = 0

    def __init__(self):
        self.frames = 0

    def consume(self, record) -> None:
        if isinstance(record, Swap):
            self.frames += 1

    def finish(self, line: int) -> None:
        pass

    def report(self) -> tuple[list[tuple[dict, list[dict], list]], dict]:
        return [({}, [], []) for _ in range(self.frames)], {}

    def schema(self) -> dict:
        return {}
