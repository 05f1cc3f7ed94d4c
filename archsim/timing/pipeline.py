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

Service times: an item's cost in cycles of its unit's clock, from the unit's config table, times the
unit's ticks per cycle, rounded up to a whole tick (costs are read as exact decimals, so 0.8 cycles
is 4/5 exactly), and at least one tick. The model clock ("cycles" in every figure) is the least common
multiple of the unit clocks, so every unit cycle is a whole number of model cycles.

Each draw call or operation is one chunk, its items in preorder (each followed by its subtree: a
vertex, its reorganizer item, its triangles, each with its spans, each with its fragments), solved
exactly by chunks.ChunkedTiming in one pass with the FIFO and unit state carried over, so memory
stays proportional to a draw call while the pipeline overlaps draw calls, passes and frames as the
hardware does.

Segments: a pass ends with each accumulation op that takes the colour buffer in (accumulate, load,
clear_accumulate); a frame ends with each swap. A segment's interval runs from the end of the
previous one to the cycle at which all the work issued so far is done (the pipeline drained and the
host idle). Busy and stalled cycles are attributed to the interval in which they happen (an item
straddling a boundary is split), so per segment busy + stalled + starved = the segment's cycles for
every unit, exactly.
"""

from __future__ import annotations

import math
from bisect import bisect_right
from dataclasses import dataclass, field
from fractions import Fraction

import numpy as np

from archsim.core.config import Config
from archsim.core.jit import kernel
from archsim.units.image_engine import FragmentOutcomes, engine_pixel_counts
from archsim.timing.chunks import ChunkedTiming, preorder
from archsim.timing.network import Network

# The accumulation ops that take the colour buffer in: they end a pass, and in software they read pixels back.
READS_COLOUR = ("accumulate", "load", "clear_accumulate", "convolve")


class UnitCosts:
    """One unit's cost table as exact integers: cycles of the unit's clock -> model ticks."""

    def __init__(self, section, ticks_per_cycle: int, extra: dict[str, Fraction] | None = None):
        values = {f: Fraction(str(getattr(section, f))) for f in section.__dataclass_fields__
                  if f not in ("clock_mhz", "fifo_depth") and isinstance(getattr(section, f), float)}
        values.update(extra or {})
        scaled = {k: v * ticks_per_cycle for k, v in values.items()}
        self.denominator = math.lcm(*(v.denominator for v in scaled.values()))
        self.q = {k: int(v * self.denominator) for k, v in scaled.items()}  # cost in 1/denominator ticks

    def ticks(self, num) -> np.ndarray:
        """Service ticks of items whose cost is num / denominator ticks: rounded up, at least 1."""
        num = np.asarray(num, np.int64)
        return np.maximum(1, -((-num) // self.denominator))


@dataclass
class DrawItems:
    """One draw call's work, item by item, as the functional units did it."""

    vertices: int  # vertices sent (every index of draw_elements)
    lights: int  # lights evaluated per vertex (0 unlit)
    clipped_at_vertex: np.ndarray  # (vertices,) clipped triangles completed at each vertex
    triangle_vertex: np.ndarray  # (m,) the vertex (position sent) completing each triangle set up, nondecreasing
    span_triangle: np.ndarray  # (ns,) each span's triangle (index into triangle_vertex), nondecreasing
    span_length: np.ndarray  # (ns,) fragments per span
    engine: np.ndarray  # (nf,) each fragment's image engine (span processor = engine // engines per sp)
    outcomes: FragmentOutcomes | None  # None when nothing was rasterised


@dataclass
class Segment:
    kind: str  # "pass", "frame" (the rest of a frame after its passes) or "end" (after the last swap)
    line: int  # the trace line that ended it
    end: int = 0  # model cycle at which it ended
    busy: np.ndarray = None
    stalled: np.ndarray = None
    accum: int = 0  # cycles the accumulation ops added to the run's end
    traffic: dict = field(default_factory=dict)  # bytes per memory name, read and written


class PipelineTiming:
    def __init__(self, config: Config, traffic=None):
        self.config, self.traffic = config, traffic
        ras = config.raster
        self.n_sp, self.n_ie = ras.span_processors, ras.image_engines_per_span_processor
        n_eng = self.n_sp * self.n_ie
        self.sp0, self.ie0 = 4, 4 + self.n_sp
        names = (["geometry_engine", "vertex_reorganizer", "poly_engine", "area_engine"]
                 + [f"span_processor[{i}]" for i in range(self.n_sp)] + [f"image_engine[{j}]" for j in range(n_eng)])
        parent_unit = np.array([-1, 0, 1, 2] + [3] * self.n_sp + [self.sp0 + j // self.n_ie for j in range(n_eng)],
                               np.int64)
        depth = np.array([1, config.vertex_reorganizer.fifo_depth, config.poly_engine.fifo_depth,
                          config.area_engine.fifo_depth] + [config.span_processor.fifo_depth] * self.n_sp
                         + [config.image_engine.fifo_depth] * n_eng, np.int64)
        self.unit_names = tuple(names) + ("host",)
        self.chunks = ChunkedTiming(tuple(names), parent_unit, depth)
        sections = {k: getattr(config, k) for k in ("host", "geometry_engine", "vertex_reorganizer", "poly_engine",
                                                    "area_engine", "span_processor", "image_engine")}
        khz = {k: int(round(s.clock_mhz * 1000)) for k, s in sections.items()}
        self.clock_khz = math.lcm(*khz.values())
        tpc = {k: self.clock_khz // v for k, v in khz.items()}
        ie = config.image_engine
        self.costs = {k: UnitCosts(s, tpc[k]) for k, s in sections.items() if k != "image_engine"}
        per_byte = 1 / Fraction(str(ie.memory_bytes_per_cycle))
        self.costs["image_engine"] = UnitCosts(ie, tpc["image_engine"], {
            "byte": per_byte, "fast_clear_pixel": 1 / Fraction(str(ie.fast_clear_pixels_per_cycle)),
            "accum_clear_pixel": 1 / Fraction(str(ie.accum_clear_pixels_per_cycle))})
        self.software = config.accum.implementation == "software"
        self.interleave = ras.image_engine_interleave
        self.recorded: list | None = None  # set to [] to keep every chunk's items (for the stepped reference)
        self.pending = 0  # state commands not yet issued
        self.host_free = 0  # the host's work is done by this cycle
        self.segments: list[Segment] = []
        U = len(self.unit_names)
        self.open = Segment("end", 0, busy=np.zeros(U, np.int64), stalled=np.zeros(U, np.int64))
        self._traffic_mark = self._traffic_now()

    # ------------------------------------------------------------------------------ what the machine calls
    @property
    def end(self) -> int:
        """The cycle at which all the work issued so far is done."""
        return max(self.chunks.drain_cycle, self.host_free)

    def command(self) -> None:
        """A state command: it costs the geometry engine command_cycles, issued with the next chunk."""
        self.pending += 1

    def draw(self, d: DrawItems) -> None:
        ge, vr, pe, ae, sp, ie = (self.costs[k] for k in ("geometry_engine", "vertex_reorganizer", "poly_engine",
                                                          "area_engine", "span_processor", "image_engine"))
        n, m = d.vertices, d.triangle_vertex.shape[0]
        g = ge.q
        ge_num = np.full(n, g["vertex_cycles"] + d.lights * g["light_cycles"], np.int64)
        ge_num += d.clipped_at_vertex * g["clip_cycles"]
        ns, nf = d.span_length.shape[0], d.engine.shape[0]
        head = self._take_pending()
        N = (head > 0) + 2 * n + m + ns + 2 * nf
        unit, service, parent, ready = (np.empty(N, np.int64) for _ in range(4))
        o = d.outcomes
        per = (ie.q["fragment_cycles"] + o.blends * ie.q["blend_cycles"] + o.bytes * ie.q["byte"]
               if o is not None else np.zeros(3, np.int64))
        sp_ticks = sp.ticks([sp.q["fragment_cycles"], sp.q["fragment_cycles"] + sp.q["span_cycles"]])
        done = _draw_chunk(ge.ticks(ge_num), head, self.host_free, int(vr.ticks(vr.q["vertex_cycles"])),
                           d.triangle_vertex, int(pe.ticks(pe.q["triangle_cycles"])), d.span_triangle, d.span_length,
                           int(ae.ticks(ae.q["span_cycles"])), self.sp0, self.n_ie, int(sp_ticks[0]), int(sp_ticks[1]),
                           self.ie0, d.engine, ie.ticks(per), o.result if o is not None else np.zeros(0, np.int8),
                           unit, service, parent, ready)
        if done != N:  # pragma: no cover - DrawItems' order rules (nondecreasing triangle_vertex, span_triangle)
            raise RuntimeError("timing: a draw call's triangles or spans are out of order")
        self._solve(unit, service, parent, ready)

    def clear(self, box, colour_planes: bool, accum: bool) -> None:
        """A clear of colour, z and/or stencil (colour_planes: the fast clear) and/or the accumulation buffer."""
        ie = self.costs["image_engine"]
        per_pixel = (ie.q["fast_clear_pixel"] if colour_planes else 0)
        if accum and self.software:
            self._host_op("clear", box, reads=False)
            accum = False
        per_pixel += ie.q["accum_clear_pixel"] if accum else 0
        if per_pixel:
            self._engine_op(box, per_pixel)
        else:
            self.command()

    def accum_op(self, op: str, box, moved: dict[str, int], line: int) -> None:
        """An accumulation op on the box; moved is the bytes per memory the functional model counted for it."""
        before = self.end
        if self.software:
            self._host_op(op, box, reads=op in READS_COLOUR)
            if op == "return":
                self.pixel_write(box, moved.get("colour", 0))
        elif box.pixels:
            ie = self.costs["image_engine"]
            # a clear of the accumulation buffer is a block write: its rate, not its bytes, sets its time
            key, nbytes = ("accum_clear_pixel", 0) if op == "clear" else (f"{op}_cycles", sum(moved.values()))
            self._engine_op(box, ie.q[key], nbytes)
        else:
            self.command()
        self.flush()
        self.open.accum += self.end - before
        if op in READS_COLOUR:
            self._close("pass", line)

    def pixel_write(self, box, nbytes: int) -> None:
        """Pixels from the host written into the box (draw_pixels, software RETURN), row by row."""
        if box.pixels == 0:
            self.command()
            return
        ge, ie = self.costs["geometry_engine"], self.costs["image_engine"]
        rows = box.y1 - box.y0
        width = box.x1 - box.x0
        per_pixel = ie.q["pixel_write_cycles"] + Fraction(nbytes, box.pixels) * ie.q["byte"]
        counts = engine_pixel_counts(box.x0, box.y0, box.x1, box.y1, self.n_sp, self.n_ie, self.interleave)
        row_counts = counts[(box.y0 + np.arange(rows)) % self.n_ie]  # (rows, engines)
        row_ge = np.full(rows, ge.ticks(ge.q["pixel_cycles"] * width), np.int64)
        self._broadcast(row_counts, row_ge, per_pixel)

    def end_frame(self, line: int) -> None:
        self.command()  # the swap
        self.flush()
        self._close("frame", line)

    def flush(self) -> None:
        """Issue the state commands still pending (at the end of a frame or run, or before a host op)."""
        if self.pending:
            self._run([])

    def finish(self, line: int) -> None:
        """The end of the trace: what came after the last swap becomes a segment of its own."""
        self.flush()
        if not self.segments or self.end > self.segments[-1].end:
            self._close("end", line)

    def report(self) -> tuple[list[tuple[dict, list[dict]]], dict]:
        """Per frame (its figures, its passes' figures) and the whole run's figures."""
        frames, passes, start, frame_start, frame_segs = [], [], 0, 0, []
        for seg in self.segments:
            frame_segs.append(seg)
            if seg.kind == "pass":
                passes.append({"line": seg.line, "stats": self.figures([seg], start)})
            elif seg.kind == "frame":
                frames.append((self.figures(frame_segs, frame_start), passes))
                passes, frame_start, frame_segs = [], seg.end, []
            start = seg.end
        return frames, self.figures(self.segments, 0)

    def schema(self) -> dict[str, dict[str, str]]:
        """Unit and description of every name figures() writes."""
        clock = f"cycles of the {self.clock_khz / 1000:g} MHz model clock (the least common multiple of the unit clocks)"
        out = {"timing.cycles": {"unit": "cycles", "desc": f"from the interval's start until its work is done; {clock}"},
               "timing.seconds": {"unit": "s", "desc": "modelled time of the interval"},
               "timing.accum_cycles": {"unit": "cycles", "desc": "cycles the accumulation ops added to the end of "
                                       "the work (each op: the end after it minus the end before it)"},
               "timing.accum_share": {"unit": "-", "desc": "accum_cycles / cycles"},
               "timing.bottleneck": {"unit": "-", "desc": "the pipeline unit with the most busy cycles"}}
        for name in self.unit_names:
            if name == "host" and not self.software:
                continue
            out[f"{name}.busy_cycles"] = {"unit": "cycles", "desc": "cycles serving an item"}
            out[f"{name}.stalled_cycles"] = {"unit": "cycles", "desc": "cycles holding a finished item that the "
                                             "full FIFO downstream would not take"}
            out[f"{name}.starved_cycles"] = {"unit": "cycles", "desc": "cycles with no item to serve"}
            out[f"{name}.utilization"] = {"unit": "-", "desc": "busy_cycles / timing.cycles"}
        if self.traffic is not None:
            for name in self.traffic.buffers:
                out[f"memory.{name}.bytes_moved"] = {"unit": "bytes", "desc": "bytes read and written in the "
                                                     "interval"}
                out[f"memory.{name}.bandwidth"] = {"unit": "bytes/s", "desc": "bytes read and written per "
                                                   "modelled second"}
        return out

    # ------------------------------------------------------------------------------------- the network
    def _engine_op(self, box, per_pixel, nbytes: int = 0) -> None:
        """A command every image engine with pixels in the box executes on its pixels."""
        ie = self.costs["image_engine"]
        counts = engine_pixel_counts(box.x0, box.y0, box.x1, box.y1, self.n_sp, self.n_ie, self.interleave)
        residues = np.bincount((box.y0 + np.arange(box.y1 - box.y0)) % self.n_ie, minlength=self.n_ie)
        pixels = residues @ counts  # (engines,)
        per_pixel = per_pixel + (Fraction(nbytes, box.pixels) * ie.q["byte"] if box.pixels else 0)
        ge = self.costs["geometry_engine"]
        self._broadcast(pixels[None, :], np.array([ge.ticks(ge.q["command_cycles"])]), per_pixel)

    def _broadcast(self, engine_pixels: np.ndarray, ge_ticks: np.ndarray, per_pixel) -> None:
        """Items (r, engines) of pixels for the image engines, one command per row r: a geometry engine
        item (ge_ticks[r]), reorganizer and poly engine items, area engine items for the span processors
        with pixels, span processor items for their engines with pixels, and the engines' items."""
        vr, pe, ae, sp, ie = (self.costs[k] for k in ("vertex_reorganizer", "poly_engine", "area_engine",
                                                      "span_processor", "image_engine"))
        R = engine_pixels.shape[0]
        r_idx = np.arange(R)
        eng_r, eng_e = np.nonzero(engine_pixels)  # row-major: rows in order, engines in order
        sp_of = eng_e // self.n_ie
        key = eng_r * self.n_sp + sp_of
        ae_keys = np.unique(key)  # the (row, span processor) pairs with pixels, in order
        ae_parent = ae_keys // self.n_sp  # each pair's row
        sp_parent = np.searchsorted(ae_keys, key)
        cmd = lambda c: c.ticks(c.q["command_cycles"])  # noqa: E731
        pix = engine_pixels[eng_r, eng_e]
        per_pixel = Fraction(per_pixel)
        num = (pix * per_pixel.numerator + per_pixel.denominator - 1) // per_pixel.denominator  # ceil
        ie_ticks = ie.ticks(num + ie.q["command_cycles"])
        levels = [_Level.source(0, ge_ticks),
                  _Level(R, 1, int(cmd(vr)), r_idx),
                  _Level(R, 2, int(cmd(pe)), r_idx),
                  _Level(ae_keys.size, 3, int(cmd(ae)), ae_parent),
                  _Level(eng_e.size, self.sp0 + sp_of, int(cmd(sp)), sp_parent),
                  _Level(eng_e.size, self.ie0 + eng_e, ie_ticks, np.arange(eng_e.size))]
        self._run(levels)

    def _take_pending(self) -> int:
        """The geometry engine's ticks for the state commands not yet issued (0 for none); they go first in
        the next chunk, as one childless item."""
        if not self.pending:
            return 0
        ge = self.costs["geometry_engine"]
        ticks = int(ge.ticks(self.pending * ge.q["command_cycles"]))
        self.pending = 0
        return ticks

    def _run(self, levels: list) -> None:
        """Solve one chunk: the pending state commands first, then the levels (GE, VR, PE, AE, SP, IE)."""
        head = self._take_pending()
        if head:
            first = _Level.source(0, np.array([head]))
            levels = [first.join(levels[0])] + levels[1:] if levels else [first]
            if len(levels) > 1:
                levels[1] = levels[1].shifted(1)
        unit, service, parent = _assemble(levels)
        self._solve(unit, service, parent, np.where(parent < 0, self.host_free, 0))  # the host issues the sources

    def _solve(self, unit, service, parent, ready) -> None:
        t = self.chunks.run(unit, service, parent, ready=ready)
        if self.recorded is not None:
            self.recorded.append((unit, service, parent, ready))
        host = np.zeros(1, np.int64)  # the host takes no part in the network
        self._attribute(unit, t.start, t.finish, t.leave, np.concatenate([t.busy, host]),
                        np.concatenate([t.stalled, host]))

    def _host_op(self, op: str, box, reads: bool) -> None:
        """Software accumulation: the host's share of an op on the box's pixels."""
        self.flush()
        h = self.costs["host"]
        start = max(self.chunks.drain_cycle, self.host_free) if reads else self.host_free
        num = box.pixels * (h.q[f"{op}_cycles_per_pixel"] + (h.q["read_cycles_per_pixel"] if reads else 0))
        busy = int(h.ticks(num)) if box.pixels else 0
        self.host_free = start + busy
        U = len(self.unit_names)
        self._attribute(np.array([U - 1]), np.array([start]), np.array([start + busy]), np.array([start + busy]))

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

    # ------------------------------------------------------------------------------------- accounting
    def _traffic_now(self) -> dict:
        if self.traffic is None:
            return {}
        return {f"{name}.{k}": getattr(rec, k) for name, rec in self.traffic.buffers.items()
                for k in ("bytes_read", "bytes_written")}

    def _attribute(self, unit, S, F, L, busy=None, stalled=None) -> None:
        """Add busy [S, F) and stalled [F, L) cycles per unit to the segments whose intervals they fall in
        (busy, stalled: the per-unit sums over all the items, if the caller has them)."""
        U = len(self.unit_names)
        if unit.size == 0:
            return
        if busy is None:
            busy = np.bincount(unit, F - S, minlength=U).astype(np.int64)
            stalled = np.bincount(unit, L - F, minlength=U).astype(np.int64)
        ends = [s.end for s in self.segments]
        k0 = bisect_right(ends, int(S.min()))
        if k0 < len(ends):  # some items began before the last boundary: split those at the boundaries
            early = np.flatnonzero(S < ends[-1])
            unit, S, F, L = unit[early], S[early], F[early], L[early]
        done_b = np.zeros(U, np.int64)
        done_s = np.zeros(U, np.int64)
        for k in range(k0, len(self.segments)):
            b = ends[k]
            upto_b = np.bincount(unit, np.clip(b - S, 0, F - S), minlength=U).astype(np.int64)
            upto_s = np.bincount(unit, np.clip(b - F, 0, L - F), minlength=U).astype(np.int64)
            self.segments[k].busy += upto_b - done_b
            self.segments[k].stalled += upto_s - done_s
            done_b, done_s = upto_b, upto_s
        self.open.busy += busy[:U] - done_b
        self.open.stalled += stalled[:U] - done_s

    def _close(self, kind: str, line: int) -> None:
        seg = self.open
        seg.kind, seg.line = kind, line
        seg.end = max(self.end, self.segments[-1].end if self.segments else 0)
        now = self._traffic_now()
        seg.traffic = {k: v - self._traffic_mark.get(k, 0) for k, v in now.items()}
        self._traffic_mark = now
        self.segments.append(seg)
        U = len(self.unit_names)
        self.open = Segment("end", 0, busy=np.zeros(U, np.int64), stalled=np.zeros(U, np.int64))

    # ------------------------------------------------------------------------------------- figures
    def figures(self, segs: list[Segment], start: int) -> dict:
        """Timing stats of consecutive segments taken together (a pass, a frame, the run)."""
        end = segs[-1].end if segs else start
        cycles = end - start
        busy = sum((s.busy for s in segs), np.zeros(len(self.unit_names), np.int64))
        stalled = sum((s.stalled for s in segs), np.zeros(len(self.unit_names), np.int64))
        seconds = cycles / (self.clock_khz * 1e3)
        out = {"timing.cycles": int(cycles), "timing.seconds": seconds,
               "timing.accum_cycles": int(sum(s.accum for s in segs)),
               "timing.accum_share": (sum(s.accum for s in segs) / cycles) if cycles else 0.0}
        net = len(self.unit_names) - 1
        out["timing.bottleneck"] = self.unit_names[int(np.argmax(busy[:net]))] if cycles else ""
        for u, name in enumerate(self.unit_names):
            if name == "host" and not self.software:
                continue
            out[f"{name}.busy_cycles"] = int(busy[u])
            out[f"{name}.stalled_cycles"] = int(stalled[u])
            out[f"{name}.starved_cycles"] = int(cycles - busy[u] - stalled[u])
            out[f"{name}.utilization"] = float(busy[u] / cycles) if cycles else 0.0
        if self.traffic is not None:
            for name in self.traffic.buffers:
                moved = sum(s.traffic.get(f"{name}.bytes_read", 0) + s.traffic.get(f"{name}.bytes_written", 0)
                            for s in segs)
                out[f"memory.{name}.bytes_moved"] = int(moved)
                out[f"memory.{name}.bandwidth"] = moved / seconds if seconds else 0.0
        return out


@dataclass
class _Level:
    """One unit level's items of a chunk: n items, their unit and service ticks (each an int for all
    of them, or an (n,) array) and parent (index into the level above; None for source items)."""

    n: int
    unit: int | np.ndarray
    service: int | np.ndarray
    parent: np.ndarray | None

    @classmethod
    def source(cls, unit, service):
        service = np.asarray(service, np.int64)
        return cls(len(service), unit, service, None)

    def join(self, other: _Level) -> _Level:
        """Two source levels one after the other."""
        unit = np.concatenate([np.broadcast_to(lv.unit, lv.n) for lv in (self, other)])
        service = np.concatenate([np.broadcast_to(lv.service, lv.n) for lv in (self, other)])
        return _Level(self.n + other.n, unit, service, None)

    def shifted(self, k: int) -> _Level:
        return _Level(self.n, self.unit, self.service, self.parent + k)


def _assemble(levels: list[_Level]):
    """The chunk's item arrays in preorder (chunks.preorder: each item followed by its subtree, so
    that the chunk's timing is one sweep), parents as global indices."""
    N = sum(lv.n for lv in levels)
    unit, service, parent = (np.empty(N, np.int64) for _ in range(3))
    level_start = np.zeros(len(levels) + 1, np.int64)
    for k, lv in enumerate(levels):  # level after level, each into its slice
        start = level_start[k]
        end = level_start[k + 1] = start + lv.n
        unit[start:end] = lv.unit
        service[start:end] = lv.service
        if lv.parent is None:
            parent[start:end] = -1
        else:
            np.add(lv.parent, level_start[k - 1], out=parent[start:end])
    out = tuple(np.empty(N, np.int64) for _ in range(3))
    if not preorder(level_start, unit, service, parent, *out):  # pragma: no cover - the levels' order rule
        raise RuntimeError("timing chunk: a level's parents are not in order")
    return out


@kernel
def _draw_chunk(ge_service, head, host_free, vr_service, triangle_vertex, pe_service, span_triangle, span_length,
                ae_service, sp0, n_ie, sp_service, sp_first_service, ie0, engine, ie_service, result,
                unit, service, parent, ready):
    """A draw call's items straight into preorder (the module docstring's items; chunks.preorder's
    order): the pending commands' item if head > 0 (its geometry engine ticks), then per vertex its
    geometry engine item, its reorganizer item, and per triangle it completes the poly engine item,
    per span of that the area engine item, per fragment of that its span processor and image engine
    items. The sources (the head and the vertices) are ready at host_free. Every index is read in
    order (triangle_vertex and span_triangle are nondecreasing); returns the number of items written,
    short if they are not."""
    o = 0
    if head > 0:
        unit[0], service[0], parent[0], ready[0] = 0, head, -1, host_free
        o = 1
    m, ns = triangle_vertex.shape[0], span_triangle.shape[0]
    t = s = f = 0
    for j in range(ge_service.shape[0]):
        unit[o], service[o], parent[o], ready[o] = 0, ge_service[j], -1, host_free
        unit[o + 1], service[o + 1], parent[o + 1], ready[o + 1] = 1, vr_service, o, 0
        v = o + 1
        o += 2
        while t < m and triangle_vertex[t] == j:
            unit[o], service[o], parent[o], ready[o] = 2, pe_service, v, 0
            tri = o
            o += 1
            while s < ns and span_triangle[s] == t:
                unit[o], service[o], parent[o], ready[o] = 3, ae_service, tri, 0
                span = o
                o += 1
                # a span's fragments all go to its first pixel's span processor (its column's, for vertical
                # spans): an item's children are in one unit
                sp = sp0 + engine[f] // n_ie
                for k in range(span_length[s]):
                    unit[o], parent[o], ready[o] = sp, span, 0
                    service[o] = sp_first_service if k == 0 else sp_service  # the first also sets the span up
                    unit[o + 1], service[o + 1] = ie0 + engine[f], ie_service[result[f]]
                    parent[o + 1], ready[o + 1] = o, 0
                    o += 2
                    f += 1
                s += 1
            t += 1
    return o


class NoTiming:
    """The machine without its timing model (`archsim run --no-timing`, gem5's atomic mode): the units'
    functional models run as always and their work records are kept, but no item reaches a timing
    network, and stats.json has no timing figures. For images and work counts when cycles are not
    wanted, and for measuring what the functional models cost on their own (archsim.tools.bench)."""

    clock_khz = 0

    def __init__(self):
        self.frames = 0

    def command(self) -> None:
        pass

    def draw(self, d: DrawItems) -> None:
        pass

    def clear(self, box, colour_planes: bool, accum: bool) -> None:
        pass

    def accum_op(self, op: str, box, moved: dict, line: int) -> None:
        pass

    def pixel_write(self, box, nbytes: int) -> None:
        pass

    def end_frame(self, line: int) -> None:
        self.frames += 1

    def finish(self, line: int) -> None:
        pass

    def report(self) -> tuple[list[tuple[dict, list[dict]]], dict]:
        return [({}, []) for _ in range(self.frames)], {}

    def schema(self) -> dict:
        return {}
