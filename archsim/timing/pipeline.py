"""The VGX's timing: the functional units' work items run through one FIFO-coupled network.

The network (network.py's model: one server per unit, each starting and handing on items on its own
clock edges, input FIFOs of the configured depth counted in items of the upstream unit, blocking
after service, a synchroniser's latency where a FIFO crosses clock domains), upstream to downstream:

    host -> geometry_engine -> vertex_reorganizer -> poly_engine -> area_engine -> span_processor[i]  (i < 10)
                                                                                -> image_engine[4 i + k]  (k < 4)

What an item is, per unit (each built with numpy from the functional model's work, never per pixel
in Python):
- draw call: one host item per vertex sent (its bytes over the bus: a vertex, and its normal when the
  draw call is lit), whose child is its geometry_engine item; one vertex_reorganizer item per vertex,
  whose children are the triangles it completes (a triangle leaves the reorganizer when its last
  vertex arrives; clipping may make several, culling none); one poly_engine item per triangle set up,
  whose children are its spans; one area_engine item per span, whose children are its fragments, all
  in span_processor[x mod n]; one span_processor item per fragment (the first of a span also pays the
  span's setup), whose child is the fragment's image_engine item, costed by its outcome (the tests
  passed or failed, its memory accesses, blending).
- a command that reaches the image engines (clears, accumulation ops): one item each at the host (a
  command's bytes), geometry engine, reorganizer and poly engine, then one area_engine item per span
  processor with work, one span_processor item per image engine with work, and that engine's item
  doing its pixels. accum_convolve reads its pixels' neighbours, which other engines own: each
  engine's item starts only when every engine whose pixels it reads has finished what came before.
- a pixel write (draw_pixels, software RETURN): the same, one row of the box at a time, the host's item
  sending the row's pixels and the geometry engine's moving them through its pixel path; rows
  pipeline behind each other.
- state commands (matrices, enables, ...): gathered into one host item (their bytes) and one childless
  geometry engine item (command_cycles each) ahead of the next draw call or operation.
- software accumulation (accum.implementation = "software", the base VGX): a host item per op, doing
  the op on the host's copy of the accumulation buffer; one that reads the colour buffer waits until
  the pipeline has drained (as glReadPixels does). The host does one thing at a time, so nothing after
  an op is sent before it is done. RETURN computes on the host and then writes its pixels down the
  pipeline.

Service times: an item's cost in cycles of its unit's clock, from the unit's cost table (topology.py),
read as exact decimals (0.8 cycles is 4/5) and summed, rounded up once to whole cycles (at least one),
each cycle the unit's period in ticks of the common time base (the least common multiple of the unit
clocks).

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
from archsim.core.records import AccumOp, Clear, DrawBatch, DrawItems, Owners, PixelWrite, Resolve, StateChange, Swap, Traffic
from archsim.timing.chunks import ChunkedTiming, Step
from archsim.timing.items import Level, assemble, batch_calls, call_rows, draw_chunk, network_of
from archsim.timing.network import Network
from archsim.timing.segments import Ledger
from archsim.timing.topology import MAX_TICKS, _overflow, layout

# The accumulation ops that take the colour buffer in: they end a pass, and in software they read pixels back.
READS_COLOUR = ("accumulate", "load", "clear_accumulate", "convolve")
# the distinct box ops whose items _engine_op keeps (a frame has a few; more start the set afresh)
OP_ITEMS_KEPT = 64
_NO_TICKS, _NO_CODES = np.zeros(0, np.int64), np.zeros(0, np.int8)
UNITS = ("host", "geometry_engine", "vertex_reorganizer", "poly_engine", "area_engine", "span_processor",
         "image_engine")


class PipelineTiming:
    def __init__(self, config: Config):
        self.layout = lay = layout(config)
        self.unit_names, self.clock_khz, self.costs = lay.unit_names, lay.clock_khz, lay.costs
        self.n_ie = config.raster.image_engines_per_span_processor
        self.sp0, self.ie0 = lay.first["span_processor"], lay.first["image_engine"]
        self.ids = np.array([lay.first[n] for n in UNITS], np.int64)
        self.chunks = ChunkedTiming(lay.unit_names, lay.parent_unit, lay.fifo_depth, period=lay.period,
                                    latency=lay.latency)
        self.software = config.accum.implementation == "software"
        self.ledger = Ledger(self.unit_names, self.clock_khz, lay.period)
        self.recorded: list | None = None  # set to [] to keep every chunk's items (for the stepped reference)
        self.pending = 0  # state commands not yet issued
        self._op_items: dict[tuple, tuple] = {}  # _engine_op's
        self._ticks: dict[tuple, dict] = {}  # _draw_ticks'
        self._commands = (_NO_TICKS, _NO_TICKS)  # _command_table's

    @property
    def end(self) -> int:
        """The tick at which all the work issued so far is done."""
        return self.chunks.drain_cycle

    # ------------------------------------------------------------------------- the work records
    def consume(self, record) -> None:
        """One command's work record: its traffic is accounted, its items timed. A draw call's cost is
        the ticks it adds to the end of the work issued so far (the pipeline overlaps it with what came
        before; state commands before it are issued with it), with its busiest unit."""
        self.ledger.add_traffic(record.traffic)
        # the rule for the record's type, looked up without singledispatchmethod's per-call wrapper
        _RULES.dispatch(type(record))(self, record)

    @singledispatchmethod
    def _consume(self, record) -> None:  # pragma: no cover - every record type has its method below
        raise TypeError(f"timing: no rule for a {type(record).__name__} record")

    @_consume.register
    def _(self, record: StateChange) -> None:
        self.pending += record.commands  # (command()'s, for each)

    @_consume.register
    def _(self, d: DrawItems) -> None:
        self.draw(d, [d.vertices], [d.line], [0], [d.lights])

    @_consume.register
    def _(self, batch: DrawBatch) -> None:
        self.draw(batch.items, batch.sent, batch.lines, batch.commands, batch.lights)

    @_consume.register
    def _(self, record: Clear) -> None:
        """A clear of colour, z and/or stencil (planes: the fast clear) and/or the accumulation buffer."""
        ie = self.costs["image_engine"]
        per_pixel = ie.q["fast_clear_pixel"] * record.samples if record.planes else 0
        accum = record.accum
        if accum and self.software:
            self._host_op("clear", record.owners, record.traffic, reads=False)
            accum = False
        per_pixel += ie.q["accum_clear_pixel"] if accum else 0
        if per_pixel:
            self._engine_op(record.owners, per_pixel)
        else:
            self.command()

    @_consume.register
    def _(self, record: AccumOp) -> None:
        """An accumulation op on the box, costed by its memory accesses (the bytes the memories moved)."""
        op, owners = record.op, record.owners
        before = self.end
        if self.software:
            self._host_op(op, owners, record.traffic, reads=op in READS_COLOUR)
            if op == "return":
                self._pixel_write(owners, record.traffic)
        elif owners.pixels:
            ie = self.costs["image_engine"]
            if op == "clear":  # a block write: its rate, not its accesses, sets its time
                self._engine_op(owners, ie.q["accum_clear_pixel"])
            else:
                self._engine_op(owners, ie.q[op], record.traffic, waits=record.reads_from)
        else:
            self.command()
        self.flush()
        self.ledger.open.accum += self.end - before
        if op in READS_COLOUR:
            self.ledger.close("pass", record.line, self.end)

    @_consume.register
    def _(self, record: PixelWrite) -> None:
        self._pixel_write(record.owners, record.traffic)

    @_consume.register
    def _(self, record: Resolve) -> None:
        self.resolve(record.owners, record.traffic)

    @_consume.register
    def _(self, record: Swap) -> None:
        if record.resolve is not None:
            self.resolve(record.resolve.owners, record.traffic)
        self.command()  # the swap
        self.flush()
        self.ledger.close("frame", record.line, self.end)

    # ------------------------------------------------------------------------- items
    def command(self) -> None:
        """A state command: it costs the host its bytes and the geometry engine command_cycles, issued
        with the next chunk."""
        self.pending += 1

    def draw(self, d: DrawItems, sent: list[int], lines: list[int], commands: list[int], lights: list[int]) -> Step:
        """A draw call's items, or a batch's (the calls' vertices sent, trace lines, the state commands
        before each but the first and the lights each call's vertices are lit by: DrawBatch), solved as
        one chunk (the pending commands go before the first call), each call's row as if it had been a
        chunk of its own. draw_chunk lays each vertex's items out after the one before's (preorder), so
        each call's items are one run of the chunk; no item is delayed by one issued after it (FIFO
        order in every unit), so the drain after a call is the largest leave of its items and the
        earlier ones, and its busy ticks are its items' services. A lit call's vertex costs the host
        its normal and the geometry engine its lights: each call's vertices have their call's ticks."""
        before = self.end
        first = self._take_pending()
        host_ticks, ge_ticks = self._command_table(max(commands))
        per = {n: self._draw_ticks(n, d.textured) for n in set(lights)}  # (a frame's batches: one or two counts)
        ticks = per[lights[0]]  # (the ticks after the geometry engine's are the same for every count)
        if len(per) == 1:
            call_host, call_ge = np.full(len(sent), ticks["vertex"], np.int64), np.full(len(sent), ticks["ge"], np.int64)
        else:
            call_host = np.array([per[n]["vertex"] for n in lights], np.int64)
            call_ge = np.array([per[n]["ge"] for n in lights], np.int64)
        ie_service, ie_code = self._fragment_ticks(d.outcomes, self.costs["image_engine"])
        # the calls' layout, heads, vertices' ticks and bound in one kernel call (items.batch_calls)
        heads, group_end, host_service, ge_service, clipped, largest = batch_calls(
            np.asarray(sent, np.int64), np.asarray(commands, np.int64), first[0], first[1], host_ticks, ge_ticks,
            d.triangle_vertex, d.span_triangle, d.span_length, d.engine.shape[0], d.clipped_at_vertex, call_host,
            call_ge, ie_service)
        if clipped:  # a clipped triangle's vertex costs the geometry engine its clip too
            ge_num = np.repeat(np.array([per[n]["ge_num"] for n in lights], np.int64), sent)
            ge_service = self.costs["geometry_engine"].ticks(ge_num + d.clipped_at_vertex * ticks["ge_clip"])
            largest = max(largest, int(ge_service.max()))
        n, m, ns, nf = d.vertices, d.triangle_vertex.shape[0], d.span_length.shape[0], d.engine.shape[0]
        N = int(group_end[-1])

        def total() -> float:  # every item's service (a float: the sum may pass int64)
            filled = np.count_nonzero(d.span_length)  # spans with fragments: their first pays the span's set-up
            ie_total = ie_service[ie_code].sum(dtype=np.float64) if ie_code.size else ie_service.sum(dtype=np.float64)
            return (float(heads[:, 1:].sum(dtype=np.float64)) + float(host_service.sum(dtype=np.float64))
                    + float(ge_service.sum(dtype=np.float64)) + float(ie_total) + n * ticks["vr"] + m * ticks["pe"]
                    + ns * ticks["ae"] + filled * ticks["sp_first"] + (nf - filled) * ticks["sp"])

        self._check_room(max(largest, *(t["largest"] for t in per.values())), N, total)
        # the items themselves only for the record (the stepped reference)
        items = None if self.recorded is None else (np.empty(N, np.int32), np.empty(N, np.int64), np.empty(N, np.int32))
        args = (self.ids, heads, host_service, ge_service, ticks["vr"], d.triangle_vertex, ticks["pe"],
                d.span_triangle, d.span_length, ticks["ae"], self.n_ie, ticks["sp"], ticks["sp_first"], d.engine,
                ie_service, ie_code)
        t = self.chunks.step_walked(draw_chunk, args, group_end, split=self.ledger.last_end, items=items)
        if items is not None:
            self.recorded.append((*items, np.zeros(N, np.int64)))
        self._book(t)
        # the calls' rows, in stats.json's units when the report is made (Ledger.report)
        self.ledger.open.draws.append((lines, *call_rows(t.group_busy, t.group_drain, before)))
        return t

    def _draw_ticks(self, lights: int, textured: bool) -> dict:
        """A draw call's service ticks per item that are one number for the call (the host's vertex,
        the geometry engine's vertex and, numerators, with a clip, the reorganizer's, the poly and area
        engines' and the span processors'), and the largest of them; the costs are the run's, so kept
        per (lights, textured)."""
        key = (lights, textured)
        out = self._ticks.get(key)
        if out is None:
            host, ge, vr, pe, ae, sp = (self.costs[k] for k in UNITS[:6])
            g = ge.q
            out = {"vertex": int(host.ticks(host.q["vertex"] + (host.q["normal"] if lights else 0)
                                            + (host.q["texcoord"] if textured else 0))),
                   "vr": int(vr.ticks(vr.q["vertex"])), "pe": int(pe.ticks(pe.q["triangle"])),
                   "ae": int(ae.ticks(ae.q["span"])), "sp": int(sp.ticks(sp.q["fragment"])),
                   "sp_first": int(sp.ticks(sp.q["fragment"] + sp.q["span"]))}
            ge_num = g["vertex"] + lights * g["light"]
            out["ge"] = int(ge.ticks(ge_num))
            out["largest"] = max(out.values())
            out["ge_num"], out["ge_clip"] = ge_num, g["clip"]
            self._ticks[key] = out
        return out

    def resolve(self, owners: Owners, traffic: Traffic) -> None:
        """A multisample resolve: every engine with pixels in the box reads its pixels' samples and
        writes their colour, resolve_cycles per pixel and the accesses of the bytes it moved."""
        if owners.pixels:
            self._engine_op(owners, self.costs["image_engine"].q["resolve"], traffic)
        else:
            self.command()

    def _pixel_write(self, owners: Owners, traffic: Traffic) -> None:
        """Pixels from the host written into the box (draw_pixels, software RETURN), row by row: the host
        sends each row over its bus, the geometry engine moves it through its pixel path, and each
        engine writes its pixels of it (the colour bytes the command wrote, as colour accesses)."""
        if owners.pixels == 0:
            self.command()
            return
        host, ge, ie = self.costs["host"], self.costs["geometry_engine"], self.costs["image_engine"]
        per_pixel = ie.q["pixel_write"] + self.layout.memory_cost(traffic, ("colour",)) / owners.pixels
        rows = owners.rows
        row_host = np.full(rows, host.ticks(host.q["pixel"] * owners.width), np.int64)
        row_ge = np.full(rows, ge.ticks(ge.q["pixel"] * owners.width), np.int64)
        self._broadcast(owners.per_row(), row_host, row_ge, per_pixel)

    def _fragment_ticks(self, o, ie) -> tuple[np.ndarray, np.ndarray]:
        """Each fragment's image engine ticks as (ticks, codes): with codes (the single-sample,
        untextured path) fragment f's are ticks[codes[f]], its outcome's cost
        (topology.Layout.fragment_ticks); else (codes empty) ticks[f]: with a multisample framebuffer,
        fragment_cycles once and, per covered sample, sample_cycles and what one fragment of the
        sample's outcome costs beyond fragment_cycles (its blends and memory accesses), summed and
        rounded up once; a textured fragment adds texture_cycles and its texel reads at
        texture_access_cycles each, rounded up once with the rest."""
        if o is None:
            return _NO_TICKS, _NO_CODES
        if o.texels is None and o.per_sample is None:
            return self.layout.fragment_ticks(o), o.result
        per = self.layout.fragment_costs(o)
        if o.texels is not None:  # textured: texture_cycles and each texel read, per fragment
            return ie.ticks(per[o.result] + ie.q["texture"] + o.texels * ie.q["texture_access"]), _NO_CODES
        counts = o.per_sample.astype(np.int64)
        num = ie.q["fragment"] + counts @ (per - ie.q["fragment"]) + counts.sum(axis=1) * ie.q["sample"]
        return ie.ticks(num), _NO_CODES

    def flush(self) -> None:
        """Issue the state commands still pending (at the end of a frame or run, or before a host op)."""
        if self.pending:
            self._run([])

    def finish(self, line: int) -> None:
        """The end of the trace: every unit idle after its last item, and what came after the last swap
        a segment of its own."""
        self.flush()
        self.ledger.idle_tails(self.chunks.last_leave, self.end)
        if not self.ledger.segments or self.end > self.ledger.last_end:
            self.ledger.close("end", line, self.end)

    def report(self) -> tuple[list[tuple[dict, list[dict], list]], dict]:
        """Per frame (its figures, its passes' figures, its draw calls) and the whole run's figures."""
        return self.ledger.report()

    def schema(self) -> dict[str, dict[str, str]]:
        return self.ledger.schema()

    # ------------------------------------------------------------------------- the network
    def _engine_op(self, owners: Owners, per_pixel, traffic: Traffic | None = None, waits=None) -> None:
        """A command every image engine with pixels in the box executes on its pixels: per_pixel (in
        1/denominator cycles) and its memory accesses, shared among the pixels. waits (engines, engines)
        bool: engine e's item waits for every engine e' with waits[e, e'] to finish what came before.

        A pass repeats its clears and accumulation ops on the same box with the same costs and bytes,
        so their items are made once, in preorder (_op_items), and so are they with the pending state
        commands' items in front (_headed), for each of the few heads they come with; each time only
        the engines' ready floors (waits) are new."""
        key = (owners.x0, owners.y0, owners.x1, owners.y1, per_pixel,
               None if traffic is None else traffic.bytes.tobytes())
        made = self._op_items.get(key)
        if made is None:
            host, ge = self.costs["host"], self.costs["geometry_engine"]
            pixels = owners.per_engine()
            if traffic is not None and owners.pixels:
                per_pixel = per_pixel + self.layout.memory_cost(traffic) / owners.pixels
            levels, engines = self._levels(pixels[None, :], np.array([host.ticks(host.q["command"])]),
                                           np.array([ge.ticks(ge.q["command"])]), per_pixel)
            unit, service, parent, _ = assemble(levels)
            # the engines' items in preorder: in their level's order, as preorder keeps each unit's order
            ie_at = np.flatnonzero(unit >= self.ie0)
            if len(self._op_items) >= OP_ITEMS_KEPT:
                self._op_items.clear()
            made = self._op_items[key] = (unit, service, parent, ie_at, engines, {})  # {}: with their heads
        unit, service, parent, ie_at, engines, headed = made
        head = self._take_pending()
        if head not in headed:  # (a pass's op has the same commands before it each time: made once)
            if len(headed) >= OP_ITEMS_KEPT:
                headed.clear()
            unit, service, parent = self._headed(head, unit, service, parent)
            # (the solver's types, so that each solve takes them as they are)
            headed[head] = (unit.astype(np.int32), service, parent.astype(np.int32), ie_at + (2 if head[0] else 0))
        unit, service, parent, ie_at = headed[head]
        ready = None
        if waits is not None:
            ie_leave = self.chunks.last_leave[self.ie0:self.ie0 + waits.shape[0]]
            ready = np.zeros(unit.shape[0], np.int64)
            ready[ie_at] = np.where(waits, ie_leave[None, :], 0).max(axis=1)[engines]
        if self.recorded is not None:  # (the recorded chunks are never the kept arrays)
            unit, service, parent = unit.copy(), service.copy(), parent.copy()
        self._solve(unit, service, parent, ready)

    def _broadcast(self, engine_pixels: np.ndarray, host_ticks: np.ndarray, ge_ticks: np.ndarray, per_pixel) -> None:
        """The items of _levels, solved."""
        self._run(self._levels(engine_pixels, host_ticks, ge_ticks, per_pixel)[0])

    def _levels(self, engine_pixels: np.ndarray, host_ticks: np.ndarray, ge_ticks: np.ndarray,
                per_pixel) -> tuple[list[Level], np.ndarray]:
        """Items (r, engines) of pixels for the image engines, one command per row r: a host item
        (host_ticks[r]), a geometry engine item (ge_ticks[r]), reorganizer and poly engine items, area
        engine items for the span processors with pixels, span processor items for their engines with
        pixels, and the engines' items. Returns the levels and the engine of each image engine item."""
        vr, pe, ae, sp, ie = (self.costs[k] for k in UNITS[2:])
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
        if pix.size and int(pix.max()) * per_pixel.numerator > MAX_TICKS:  # before int64 could wrap
            raise ValueError(_overflow(int(pix.max()) * per_pixel.numerator // per_pixel.denominator))
        num = (pix * per_pixel.numerator + per_pixel.denominator - 1) // per_pixel.denominator  # ceil
        ie_ticks = ie.ticks(num + ie.q["command"])
        ids = self.ids
        levels = [Level.source(ids[0], host_ticks),
                  Level(R, ids[1], ge_ticks, r_idx),
                  Level(R, ids[2], int(cmd(vr)), r_idx),
                  Level(R, ids[3], int(cmd(pe)), r_idx),
                  Level(ae_keys.size, ids[4], int(cmd(ae)), ae_parent),
                  Level(eng_e.size, self.sp0 + sp_of, int(cmd(sp)), sp_parent),
                  Level(eng_e.size, self.ie0 + eng_e, ie_ticks, np.arange(eng_e.size))]
        return levels, eng_e

    def _take_pending(self) -> tuple[int, int]:
        """The host's and the geometry engine's ticks for the state commands not yet issued ((0, 0) for
        none); they go first in the next chunk, as one host item and its childless geometry engine item.
        (Plain ints, looked up in _command_table: a draw call asks for a few small counts.)"""
        p = self.pending
        if not p:
            return 0, 0
        host, ge = self._command_table(p)
        self.pending = 0
        return int(host[p]), int(ge[p])

    def _command_table(self, most: int) -> tuple[np.ndarray, np.ndarray]:
        """_command_ticks of 0, 1, ..., at least `most` state commands (a run's batches hold a few small
        counts between their calls: kept, and made again only for a larger count; ValueError, the
        costs' own, for a count past MAX_TICKS)."""
        table = self._commands
        if table[0].shape[0] <= most:
            try:  # grown to twice its size at least, so that a run's growing counts make it a few times
                table = self._command_ticks(np.arange(max(most + 1, 2 * table[0].shape[0]), dtype=np.int64))
            except ValueError:  # the doubled table passes MAX_TICKS: the counts asked for alone (or the error)
                table = self._command_ticks(np.arange(most + 1, dtype=np.int64))
            self._commands = table
        return table

    def _command_ticks(self, count):
        """The host's and the geometry engine's ticks for `count` state commands (a number or an array)."""
        host, ge = self.costs["host"], self.costs["geometry_engine"]
        return host.ticks(count * host.q["command"]), ge.ticks(count * ge.q["command"])

    def _run(self, levels: list) -> None:
        """Solve one chunk: the pending state commands first, then the levels (host, GE, VR, PE, AE, SP, IE)."""
        none = np.zeros(0, np.int64)
        self._issue(*(assemble(levels) if levels else (none, none, none, None)))

    def _issue(self, unit, service, parent, ready) -> None:
        """Solve a chunk's items (in preorder, parents global) after the pending state commands (_headed)."""
        head = self._take_pending()
        unit, service, parent = self._headed(head, unit, service, parent)
        if head[0] and ready is not None:
            ready = np.concatenate([np.zeros(2, np.int64), ready])
        self._solve(unit, service, parent, ready)

    def _headed(self, head: tuple[int, int], unit, service, parent) -> tuple:
        """A chunk's items after the pending state commands' (head: _take_pending's ticks, (0, 0) for
        none): their host item and its childless geometry engine item go first, every index after them
        moved by two."""
        if not head[0]:
            return unit, service, parent
        return (np.concatenate([self.ids[:2], unit]), np.concatenate([np.array(head, np.int64), service]),
                np.concatenate([[-1, 0], np.where(parent >= 0, parent + 2, -1)]))

    def _solve(self, unit, service, parent, ready=None, groups=None) -> Step:
        self._check_room(int(service.max()) if len(service) else 0, len(service),
                         lambda: float(service.sum(dtype=np.float64)))
        # services are ticks(): whole cycles (aligned); the ledger splits the intervals before its last end
        t = self.chunks.step(unit, service, parent, ready=ready, aligned=True, groups=groups,
                             split=self.ledger.last_end)
        if self.recorded is not None:
            self.recorded.append((unit, service, parent, np.zeros(len(unit), np.int64) if ready is None else ready))
        return self._book(t)

    def _check_room(self, largest: int, n: int, total) -> None:
        """Every item one after another bounds a chunk, and the run's time must not pass MAX_TICKS (it
        could wrap): first the largest service times the n items, then, where that cannot decide, the
        sum itself (total(), a float)."""
        room = MAX_TICKS - self.end
        if largest * n > room:
            t = total()
            if t > room:
                raise ValueError(_overflow(int(self.end + t)))

    def _book(self, t: Step) -> Step:
        """A chunk's step into the ledger (its units' intervals)."""
        self.ledger.attribute(t.acc, t.early)
        return t

    def _host_op(self, op: str, owners: Owners, traffic: Traffic, reads: bool) -> None:
        """Software accumulation: the host does the op on its copy of the buffer's pixels (its program
        per pixel and the bytes of host memory the op moves), after reading the colour buffer back if
        the op takes it in, which waits for the pipeline to drain."""
        if owners.pixels == 0:
            return
        self.flush()
        h = self.costs["host"]
        num = owners.pixels * (h.q[op] + (h.q["read"] if reads else 0)) + traffic.moved("accum") * h.q["byte"]
        ready = np.array([self.end if reads else 0], np.int64)
        self._solve(self.ids[:1].copy(), np.array([h.ticks(num)], np.int64), np.array([-1], np.int64), ready)

    def recorded_network(self) -> Network:
        """Every chunk recorded so far as one network (items.network_of), for the stepped reference."""
        return network_of(self.recorded, self.chunks)


_RULES = vars(PipelineTiming)["_consume"].dispatcher  # consume's rules by record type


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
