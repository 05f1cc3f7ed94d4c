"""The machine: a config's units wired together, fed by a trace's commands.

The run loop hands each command to the command decoder (decoder.py: the GL state and its setters) or
to the unit that executes it: a draw call goes down the draw chain (draw_chain.py: Geometry Engine,
Vertex Reorganizer, Poly Engine, Area Engine, Span Processors, Image Engines), clears and pixel writes
to the framebuffer (memory/framebuffer.py), accumulation ops to the accumulation buffer
(memory/accumulation_buffer.py). Every command gives one work record (core/records.py), which carries
the bytes its command moved per memory, and the loop hands it to the timing model: `timing.consume`
is the one place where the functional models and the timing model meet. The machine allocates only
what the trace needs: the window's framebuffer, z and stencil once used, and accumulation memory only
when the trace uses the accumulation buffer.

Python work here is per command and per draw call; every per-vertex, per-triangle and per-pixel step
is numpy or a numba kernel inside the units.
"""

from __future__ import annotations

from fractions import Fraction
from typing import Callable

import numpy as np

from archsim.core.config import Config
from archsim.core.errors import TraceError
from archsim.core.fixedpoint import Rounding, round_fraction
from archsim.core.records import AccumOp, Clear, PixelWrite, Record, StateChange, Swap
from archsim.core.stats import MemoryTraffic, StatsCollector
from archsim.core.trace import Command, Trace
from archsim.decoder import BETWEEN_BEGIN_END, SETTERS, Decoder
from archsim.draw_chain import DrawChain
from archsim.memory.accumulation_buffer import AccumulationBuffer
from archsim.memory.framebuffer import COLOUR_BYTES, Box, Framebuffer
from archsim.timing.pipeline import NoTiming, PipelineTiming
from archsim.units.interleave import owners

# Per-fragment operations that this version does not apply to draw_pixels rectangles.
FRAGMENT_CAPS = ("depth_test", "stencil_test", "blend")
DRAW_COMMANDS = ("begin", "vertex", "draw_arrays", "draw_elements")
# The commands a unit executes (every other command is the decoder's, decoder.SETTERS): its method here.
ACTIONS = {"end": "_end", "draw_arrays": "_draw_arrays", "draw_elements": "_draw_arrays", "clear": "_clear",
           "draw_pixels": "_draw_pixels", "swap": "_swap", "accum": "_accum", "accum_convolve": "_accum_convolve"}


def uses_accumulation(cmd: Command) -> bool:
    return cmd.name in ("accum", "clear_accum", "accum_convolve") or (cmd.name == "clear" and "accum" in cmd["buffers"])


def _unorm8(v: float) -> int:
    """A colour component in 0..1 (clamped) as 8 bits: round(v * 255), ties to even."""
    return round_fraction(Fraction(min(max(v, 0.0), 1.0)) * 255, Rounding.NEAREST_EVEN)


class Machine:
    def __init__(self, config: Config, trace: Trace, timing: bool = True):
        self.config, self.trace = config, trace
        width, height = trace.window
        fb = config.framebuffer
        if width > fb.width or height > fb.height:
            raise TraceError(f"{trace.path}:1: header: window {width}x{height} does not fit the "
                             f"{fb.width}x{fb.height} framebuffer of config framebuffer.width/height")
        self._precheck()
        self.traffic = MemoryTraffic()
        self.framebuffer = Framebuffer(fb, width, height, self.traffic)
        self.accum = (AccumulationBuffer(config.accum, width, height, self.traffic)
                      if any(uses_accumulation(c) for c in trace.commands) else None)
        self.decoder = Decoder(config, self.framebuffer.window)
        self.chain = DrawChain(config, self.framebuffer)
        records = {"framebuffer": self.framebuffer.work}
        if self.accum is not None:
            records["accumulation_buffer"] = self.accum.work
        if any(c.name in DRAW_COMMANDS for c in trace.commands):
            records.update(self.chain.records())
        records.update({f"memory.{name}": rec for name, rec in self.traffic.buffers.items()})
        self.stats = StatsCollector(records)
        self.timing = PipelineTiming(config) if timing else NoTiming()
        self._actions: dict[str, Callable[[Command], Record]] = {name: getattr(self, m) for name, m in ACTIONS.items()}

    def _precheck(self) -> None:
        """Refuse, before anything runs, what this machine cannot execute."""
        for cmd in self.trace.commands:
            where = self._where(cmd)
            if uses_accumulation(cmd) and self.config.accum.implementation == "none":
                raise TraceError(f"{where}: the config has no accumulation buffer "
                                 f"(accum.implementation = \"none\")")
            if (cmd.name in ("draw_buffer", "read_buffer") and cmd["buffer"] != "front"
                    and not self.config.framebuffer.double_buffered):
                raise TraceError(f"{where}: {cmd['buffer']}: the config's framebuffer is single-buffered "
                                 f"(framebuffer.double_buffered = false)")
            if cmd.name == "enable" and cmd["cap"].startswith("light") and cmd["cap"] != "lighting":
                index = int(cmd["cap"][5:])
                if index >= self.config.geometry.max_lights:
                    raise TraceError(f"{where}: {cmd['cap']}: the config's geometry engine evaluates "
                                     f"{self.config.geometry.max_lights} lights (geometry.max_lights)")

    def _where(self, cmd: Command) -> str:
        return f"{self.trace.path}:{cmd.line}: {cmd.name}"

    def run(self, on_frame: Callable[[int, np.ndarray], None]) -> StatsCollector:
        """Execute every command; on_frame(index, rgba) receives each displayed frame."""
        for cmd in self.trace.commands:
            record = self._execute(cmd)
            if record is not None:
                record.traffic = self.traffic.take()
                self.timing.consume(record)
            if cmd.name == "swap":
                self.chain.update_engine_work()
                index = len(self.stats.frames)
                self.stats.end_frame({"frame": index, "line": cmd.line})
                on_frame(index, self.framebuffer.colour["front"])
        if self.decoder.inside:
            raise TraceError(f"{self.trace.path}: the trace ends inside begin/end (no end command)")
        self.chain.update_engine_work()
        self.timing.finish(self.trace.commands[-1].line if self.trace.commands else 1)
        frames, totals = self.timing.report()
        self.stats.add_timing(frames, totals, self.timing.schema(), self.timing.clock_khz / 1000)
        return self.stats

    def _execute(self, cmd: Command) -> Record | None:
        """One command: its work record, or None for vertex data (it goes with its draw call)."""
        if self.decoder.inside and cmd.name not in BETWEEN_BEGIN_END:
            raise TraceError(f"{self._where(cmd)}: not allowed between begin and end "
                             f"(only {', '.join(BETWEEN_BEGIN_END[:-1])} and end are)")
        try:
            if cmd.name in SETTERS:
                return StateChange() if self.decoder.set(cmd) else None
            return self._actions[cmd.name](cmd)
        except ValueError as e:  # a unit or the GL refused its input (e.g. a degenerate frustum)
            raise TraceError(f"{self._where(cmd)}: {e}") from None

    def _owners(self, box):
        raster = self.config.raster
        return owners(box, raster.span_processors, raster.image_engines_per_span_processor,
                      raster.image_engine_interleave)

    # --- draw calls
    def _end(self, cmd):
        if not self.decoder.inside:
            raise ValueError("end without begin")
        return self.chain.draw(self.decoder.end_primitive(), self.decoder.snapshot())

    def _draw_arrays(self, cmd):
        return self.chain.draw(self.decoder.array_batch(cmd), self.decoder.snapshot())

    # --- framebuffer
    def _clear(self, cmd):
        box, fb, st = self.decoder.box(), self.framebuffer, self.decoder.state
        planes = False  # colour, z or stencil: the image engines' fast clear
        if "color" in cmd["buffers"]:
            rgba = np.array([_unorm8(v) for v in st.clear_colour], np.uint8)
            fb.clear_colour(st.draw_buffer, box, rgba, st.colour_mask)
            planes = True
        if "depth" in cmd["buffers"] and st.fragment.depth_write:  # glDepthMask(false) also stops clears
            fb.clear_depth(box, st.clear_depth)
            planes = True
        if "stencil" in cmd["buffers"]:
            fb.clear_stencil(box, st.clear_stencil, st.fragment.stencil_writemask)
            planes = True
        if "accum" in cmd["buffers"]:
            self.accum.clear(box, st.clear_accum)
        return Clear(self._owners(box), planes and box.pixels > 0, "accum" in cmd["buffers"] and box.pixels > 0)

    def _draw_pixels(self, cmd):
        st = self.decoder.state
        on = [cap for cap in FRAGMENT_CAPS if cap in st.enabled]
        if on:
            raise ValueError(f"{on[0]} is enabled, and this version does not apply per-fragment operations "
                             f"to pixel rectangles")
        img = cmd["image"]
        if img.shape[2] == 3:
            img = np.concatenate([img, np.full(img.shape[:2] + (1,), 255, np.uint8)], axis=2)
        x, y = cmd["x"], cmd["y"]
        target = Box(x, y, x + img.shape[1], y + img.shape[0])
        box = target.clip(self.decoder.box())
        if box.pixels:
            part = img[box.y0 - y:box.y1 - y, box.x0 - x:box.x1 - x]
            self.framebuffer.write_pixels(st.draw_buffer, box, part, st.colour_mask, "draw_pixels_pixels")
        return PixelWrite(self._owners(box))

    def _swap(self, cmd):
        self.framebuffer.swap()
        return Swap(cmd.line)

    # --- accumulation
    def _accum(self, cmd):
        op, value, box, st = cmd["op"], cmd["value"], self.decoder.box(), self.decoder.state
        acc = self.accum
        if box.pixels == 0:
            pass
        elif op == "clear":
            acc.clear(box, (value,) * 4)
        elif op in ("accumulate", "load", "clear_accumulate"):
            colour = self.framebuffer.read_pixels(st.read_buffer, box)
            getattr(acc, op)(box, colour, value)
        elif op == "add":
            acc.add(box, value)
        elif op == "mult":
            acc.mult(box, value)
        elif op == "return":
            out = acc.return_(box, value)
            self.framebuffer.write_pixels(st.draw_buffer, box, out, st.colour_mask, "return_pixels")
        else:  # pragma: no cover - trace.ACCUM_OPS and this dispatch must agree
            raise AssertionError(op)
        return AccumOp(op, self._owners(box), cmd.line)

    def _accum_convolve(self, cmd):
        box, fb = self.decoder.box(), self.framebuffer
        if box.pixels:
            # the box and a one-pixel border, each border pixel outside the window replaced by the
            # nearest window pixel (a replicated border)
            ys = np.clip(np.arange(box.y0 - 1, box.y1 + 1), 0, fb.height - 1)
            xs = np.clip(np.arange(box.x0 - 1, box.x1 + 1), 0, fb.width - 1)
            colour = fb.colour[self.decoder.state.read_buffer][np.ix_(ys, xs)]
            fb.traffic.read("colour", 9 * box.pixels * COLOUR_BYTES)  # each pixel's 3x3 neighbourhood
            self.accum.accumulate_convolved(box, colour, cmd["kernel"])
        return AccumOp("convolve", self._owners(box), cmd.line)
