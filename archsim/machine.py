"""The machine: a config's units wired together, fed by a trace's commands.

The run loop hands each command to the command decoder (decoder.py: the GL state and its setters) or
to the unit that executes it: a draw call goes down the draw chain (draw_chain.py: Geometry Engine,
Vertex Reorganizer, Poly Engine, Area Engine, Span Processors, Image Engines), clears, pixel writes
and accumulation ops to the box operations on the framebuffer and accumulation memories
(memory/operations.py); consecutive draw calls under one state but for the modelview, the materials
and the fragment state wait and go down the chain as one batch (_flush). Every command gives one work record (core/records.py; a batch of draw
calls one DrawBatch, which the timing model splits into the calls' own rows), which carries
the bytes its command moved per memory, and the loop hands it to the timing model: `timing.consume`
is the one place where the functional models and the timing model meet. The work on the memories
(each draw call's fragment path, clears, accumulation ops) and the timing model run behind the loop,
each on a thread of its own, command by command in order (_BackEnd), while the loop goes on with the
next commands' decoding and geometry. The machine
allocates only what the trace needs: the window's framebuffer, z and stencil once used, and
accumulation memory only when the trace uses the accumulation buffer.

Python work here is per command and per draw call; every per-vertex, per-triangle and per-pixel step
is numpy or a numba kernel inside the units.
"""

from __future__ import annotations

import contextlib
import gc
import queue
import threading
from functools import partial
from typing import Callable

import numpy as np

from archsim.core import jit
from archsim.core.config import Config
from archsim.core.errors import TraceError
from archsim.core.frozen import shallow_copy
from archsim.core.records import DrawBatch, Record, Resolve, StateChange, Swap
from archsim.core.stats import MemoryTraffic, StatsCollector
from archsim.core.trace import Command, Trace
from archsim.decoder import BETWEEN_BEGIN_END, SETTERS, Decoder, DrawSnapshot, viewport_problem
from archsim.draw_chain import DrawChain, DrawJob, call_snapshot
from archsim.memory.accumulation_buffer import AccumulationBuffer
from archsim.units.geometry_engine import VertexBatch
from archsim.memory.framebuffer import Framebuffer
from archsim.memory.operations import BoxOperations
from archsim.memory.sample_memory import SampleMemory
from archsim.units import fragment_path
from archsim.units.image_engine import FragmentState
from archsim.timing.pipeline import NoTiming, PipelineTiming
from archsim.timing.segments import DRAW_COLUMNS

DRAW_COMMANDS = ("begin", "vertex", "draw_arrays", "draw_elements")
# Draw calls that run batched while consecutive calls share a state (Machine._flush), up to MERGE_VERTICES
# vertices sent a batch: enough to share the overhead of many small calls, and no call is held back
# longer than the ones beside it take to draw.
MERGED = ("draw_arrays", "draw_elements")  # and end, the immediate-mode draw call
MERGE_VERTICES = 1 << 14
# The commands a unit executes (every other command is the decoder's, decoder.SETTERS): its method here;
# the draw calls (MERGED, and end inside begin/end) go to the draw chain from _flush.
ACTIONS = {"end": "_end", "clear": "_clear",
           "draw_pixels": "_draw_pixels", "draw_raster_pixels": "_draw_raster_pixels", "swap": "_swap", "accum": "_accum", "accum_convolve": "_accum_convolve",
           "resolve": "_resolve"}


RAISE = {"over": "raise", "invalid": "raise", "divide": "raise"}  # the run's floating-point error mode (run)
# Commands waiting for the back end's thread at most (_BackEnd): the host's half of the loop may run this
# far ahead, which bounds the memory the waiting draw calls and records hold.
BACK_END_QUEUE = 64


# The allocator's thresholds while archsim runs (_keep_freed_memory): blocks up to MMAP_THRESHOLD come from
# the heap, and freed memory goes back to the system only past TRIM_THRESHOLD at the heap's top.
MMAP_THRESHOLD, TRIM_THRESHOLD = 32 << 20, 1 << 30  # (32 MiB: glibc's largest on 64 bits)
_kept_freed = False


def _keep_freed_memory() -> None:
    """Have glibc's malloc keep the memory a run frees for the next allocations (mallopt), once per
    process. A draw call's arrays of a few hundred kilobytes are made and freed every pass; past glibc's
    default threshold each is a fresh mmap, whose pages the kernel zeroes at their first touch, every
    time: with the heap keeping them, the bench's loop took about a tenth less CPU time and Figure 11
    with timing ran 5-10% faster (reports/speed-note.md). The process's memory then stays at its peak
    after a run. Elsewhere than glibc, nothing is done."""
    global _kept_freed
    if _kept_freed:
        return
    _kept_freed = True
    try:
        import ctypes

        libc = ctypes.CDLL(None)
        mallopt = libc.mallopt
    except (OSError, AttributeError, TypeError):  # not glibc (or no C library to ask): its allocator's ways
        return
    M_TRIM_THRESHOLD, M_MMAP_THRESHOLD = -1, -3  # glibc's malloc.h
    mallopt(M_MMAP_THRESHOLD, MMAP_THRESHOLD)
    mallopt(M_TRIM_THRESHOLD, TRIM_THRESHOLD)


class _Stage:
    """A thread that does its commands' work in the order they are submitted, while the loop goes on:
    work(cmd, job) for each; the first that raises stops it (its error is kept, and raised at the next
    submit, sync or stop; the jobs after it are dropped). `then`, a stage after this one, is stopped
    with it, and its error, which is of an earlier command, comes first. The stage's kernels run on
    `fewer` threads fewer than the machine's (jit.fewer_threads)."""

    def __init__(self, work: Callable, name: str, then: _Stage | None = None, fewer: int = 0):
        self.work, self.then, self.error, self.cancelled = work, then, None, False
        self.fewer = fewer
        self.alone = False  # set while the loop waits for the stage: its jobs then use every core
        self.queue: queue.Queue = queue.Queue(maxsize=BACK_END_QUEUE)
        self.thread = threading.Thread(target=self._run, name=name, daemon=True)
        self.thread.start()

    def submit(self, cmd: Command, job, before: StateChange | None = None) -> None:
        """Queue work(cmd, job, before)."""
        if self.error is not None:
            raise self.error
        self.queue.put((cmd, job, before))

    def sync(self) -> None:
        """Wait until every job submitted is done."""
        self.queue.join()
        if self.error is not None:
            raise self.error

    def stop(self, cancel: bool = False):
        """Wait until every job submitted is done (or, cancel, dropped), and the stages after it; the
        first error (of the earliest command), if any, else None."""
        self.cancelled = cancel
        if self.thread.is_alive():
            self.queue.put(None)
            # (joined in steps, the queue's consumer woken at each: after a Ctrl-C that ended the loop's
            # wait inside the queue, the back end was seen waiting for an item with the end marker
            # already queued, and the run never ended, 1 run in 10-100 with the cores busy)
            while self.thread.is_alive():
                self.thread.join(0.1)
                with self.queue.not_empty:
                    self.queue.not_empty.notify()
        later = self.then.stop(cancel) if self.then is not None else None
        return later if later is not None else self.error

    def _run(self) -> None:
        # the machine's error mode (np.errstate is per thread), and the stage's share of the cores
        with np.errstate(**RAISE), jit.fewer_threads(self.fewer):
            while (item := self.queue.get()) is not None:
                try:
                    if self.error is None and not self.cancelled:  # else refused or interrupted: dropped
                        if self.alone:  # (read a job at a time)
                            with jit.every_thread():
                                self.work(*item)
                        else:
                            self.work(*item)
                except BaseException as e:  # noqa: BLE001 - the caller's to see (a TraceError, or a fault)
                    self.error = e
                finally:
                    self.queue.task_done()
            self.queue.task_done()


class _BackEnd(_Stage):
    """The machine's back end on a thread of its own: the work on the framebuffer's and accumulation
    buffer's memories (each draw call's fragment path, clears, accumulation ops), command by command
    in the trace's order, while the loop goes on with the next commands' host half (the decoder, and
    the draw chain's units down to the spans); and behind it, on a thread of its own too, the timing
    model consuming the work records. The halves meet only through what a command hands on: its work
    record, or a function that does its memory work and gives its record (a DrawJob, a clear). A record
    is never changed once made, and each takes the bytes moved since the one before (MemoryTraffic.take),
    which only the back end moves; so every value and cycle is the one a run command by command gives,
    and on two cores the kernels (which release the GIL) run side by side. The split is the
    simulator's, for speed: it models nothing of the VGX.

    Work on the memories that the loop does itself (pixel writes, swaps, textured draw calls) waits
    for the back end first (sync). A command refused (the functional models' ValueError or
    FloatingPointError, the timing model's MAX_TICKS) stops the back end: its error, a TraceError
    naming the command, is raised at the next submit, sync or stop, before any error of a later one."""

    def __init__(self, timing, traffic: MemoryTraffic, where: Callable[[Command], str],
                 refused: Callable[[Command, Exception], TraceError], timed: bool, fewer: int):
        self.timing, self.traffic, self.where, self.refused = timing, traffic, where, refused
        then = _Stage(self._time, "archsim-timing") if timed else None
        self.hand_on = then.submit if then is not None else self._time
        self.states, self.state_cmd = 0, None  # the state commands in a row not yet submitted, the last
        super().__init__(self._do, "archsim-back-end", then, fewer)

    def submit(self, cmd: Command, job) -> None:
        # State commands in a row go on as one record (their count) with the next command's job, which
        # the timing model consumes before that job's: each has its cost in the timing model and no
        # other work, and a record's hand-off to two threads costs more than the model's rule (1,800 of
        # them a run of Figure 11, and 200 hand-offs of their records until these rode with the jobs)
        if type(job) is StateChange:
            self.states, self.state_cmd = self.states + 1, cmd
            return
        super().submit(cmd, job, self._state_record())

    def _state_record(self) -> StateChange | None:
        """The state commands not yet submitted as one record (its line the last one's), or None."""
        if not self.states:
            return None
        record = StateChange(commands=self.states, line=self.state_cmd.line)
        self.states = 0
        return record

    def _states(self) -> None:
        """The state commands not yet submitted, as one record (after an error the stage drops it)."""
        record = self._state_record()
        if record is not None:
            self.queue.put((self.state_cmd, record, None))

    @contextlib.contextmanager
    def _waited_for(self):
        """While the loop waits for the back end its core is idle: with no timing thread to take it,
        the back end's jobs until then use every core (jit.every_thread). A run's last pass waits so
        for the draw calls queued behind it: 36 ms a run of Figure 11 and 62 ms of the bench went on
        one core, the bench's 30-45 ms now. A split changes no value (fragment_path's line groups,
        the accumulation ops' rows)."""
        self.alone = self.then is None
        try:
            yield
        finally:
            self.alone = False

    def sync(self) -> None:
        self._states()
        with self._waited_for():
            super().sync()

    def stop(self, cancel: bool = False):
        if not cancel:
            self._states()
        with self._waited_for():
            return super().stop(cancel)

    def _do(self, cmd: Command, job, before: StateChange | None) -> None:
        try:
            record = job if isinstance(job, Record) else job()
        except (ValueError, FloatingPointError) as e:
            raise self.refused(cmd, e) from None
        record.traffic, record.line = self.traffic.take(), cmd.line
        self.hand_on(cmd, record, before)

    def _time(self, cmd: Command, record: Record, before: StateChange | None = None) -> None:
        """The record, after the state commands before its command (before: their record, or None)."""
        try:
            if before is not None:
                self.timing.consume(before)
            self.timing.consume(record)
        except (ValueError, FloatingPointError) as e:  # the timing model refused the items (MAX_TICKS)
            raise TraceError(f"{self.where(cmd)}: {e}") from None


def _batched(job: DrawJob, sent: list[int], lines: list[int], commands: list[int], lights: list[int]) -> DrawBatch:
    """A batch of draw calls' record, from the job of their one run down the chain (Machine._flush)."""
    return DrawBatch(job(), sent, lines, commands, lights)


# the commands Machine._problem checks before a run
PRECHECKED = frozenset(("viewport", "tex_image_2d", "enable", "accum_convolve", "accum", "clear_accum", "clear",
                        "draw_buffer", "read_buffer"))


def uses_accumulation(cmd: Command) -> bool:
    return cmd.name in ("accum", "clear_accum", "accum_convolve") or (cmd.name == "clear" and "accum" in cmd["buffers"])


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
        raster = config.raster
        if raster.samples > 1:
            self.framebuffer.samples = SampleMemory(raster.samples, raster.sample_table(config.geometry.subpixel_bits),
                                                    width, height, fb.depth_bits, fb.stencil_bits,
                                                    raster.resolve_rounding, self.traffic)
        self.accum = (AccumulationBuffer(config.accum, width, height, self.traffic)
                      if any(uses_accumulation(c) for c in trace.commands) else None)
        self.decoder = Decoder(config, self.framebuffer.window)
        self.chain = DrawChain(config, self.framebuffer)
        self.ops = BoxOperations(config.raster, self.framebuffer, self.accum)
        records = {"framebuffer": self.framebuffer.work}
        if self.accum is not None:
            records["accumulation_buffer"] = self.accum.work
        if self.framebuffer.samples is not None:
            records["multisample"] = self.framebuffer.samples.work
        if any(c.name in DRAW_COMMANDS for c in trace.commands):
            records.update(self.chain.records())
        records.update({f"memory.{name}": rec for name, rec in self.traffic.buffers.items()})
        self.stats = StatsCollector(records)
        samples = self.framebuffer.samples
        if samples is not None:  # the multisample framebuffer's memory, beside the colour buffers, in stats.json's run
            self.stats.machine_info["sample_memory"] = {
                "samples": samples.n, "positions": [list(p) for p in samples.positions],
                "bytes_per_pixel": samples.bytes_per_pixel, "bytes": samples.bytes_per_pixel * width * height}
        self.timing = PipelineTiming(config) if timing else NoTiming()
        self._direct = False  # (run: whether a record made by the loop goes to the timing model at once)
        # (an action's result: its record, or the function that does its memory work and gives it)
        self._actions: dict[str, Callable[[Command], Record | Callable[[], Record]]] = {
            name: getattr(self, m) for name, m in ACTIONS.items()}
        # draw calls waiting to run as one batch (_flush): each with its batch, its modelview, the
        # modelview, material, fragment and lighting commands (held) between it and the call before, its
        # materials (front, back), its fragment state and whether it is lit; the first call's snapshot,
        # and the batch's fragment states
        self._pending: list[tuple[Command, VertexBatch, np.ndarray, list[Command], tuple, FragmentState, bool]] = []
        self._pending_snap: DrawSnapshot | None = None
        self._pending_fragments: set[FragmentState] = set()
        self._pending_lighting = None  # the lighting of the batch's lit calls (their materials aside)
        self._pending_version, self._pending_sent = -1, 0
        self._held: list[Command] = []
        self._back: _BackEnd | None = None  # the back end's thread while run() runs

    def _precheck(self) -> None:
        """Refuse, before anything runs, what this machine cannot execute."""
        default = viewport_problem(self.config, 0, 0, *self.trace.window)  # the window's, until a viewport command
        for cmd in self.trace.commands:
            name = cmd.name
            if name == "viewport":
                default = None
            elif default and (name in DRAW_COMMANDS or name == "raster_pos"):
                raise TraceError(f"{self._where(cmd)}: the window's default viewport: {default}")
            if name in PRECHECKED:  # (a name test first: the checks are a trace's length of work)
                problem = self._problem(cmd)
                if problem:
                    raise TraceError(f"{self._where(cmd)}: {problem}")

    def _problem(self, cmd: Command) -> str | None:
        """Why this machine cannot execute the command (one of PRECHECKED), or None."""
        if cmd.name == "viewport":
            return viewport_problem(self.config, cmd["x"], cmd["y"], cmd["width"], cmd["height"])
        if cmd.name == "tex_image_2d":
            h, w = cmd["image"].shape[:2]
            if max(w, h) > self.config.texture.max_size:
                return (f"a {w}x{h} texture image is larger than this config's texture memory "
                        f"takes (texture.max_size = {self.config.texture.max_size})")
        if cmd.name == "enable" and cmd["cap"] == "texture_2d":
            sampling, raster = self.config.texture.sampling, self.config.raster
            if (sampling == "llvmpipe") != (raster.interpolation == "llvmpipe"):
                return (f"texturing with texture.sampling = {sampling!r} needs "
                        f"raster.interpolation = {'llvmpipe' if sampling == 'llvmpipe' else 'fixed'!r} "
                        f"(llvmpipe's sampling takes llvmpipe's float coordinates, the fixed-point one the "
                        f"fixed-point iterator's), got {raster.interpolation!r}")
            if raster.samples > 1:
                return (f"texturing with a multisample framebuffer (raster.samples = "
                        f"{raster.samples}) is not modelled in this version")
        if cmd.name == "accum_convolve" and self.config.raster.samples > 1:
            return (f"accum_convolve reads its pixels' neighbours, which this version does not "
                    f"resolve from a multisample framebuffer (raster.samples = {self.config.raster.samples})")
        if uses_accumulation(cmd) and self.config.accum.implementation == "none":
            return "the config has no accumulation buffer (accum.implementation = \"none\")"
        if (cmd.name in ("draw_buffer", "read_buffer") and cmd["buffer"] != "front"
                and not self.config.framebuffer.double_buffered):
            return f"{cmd['buffer']}: the config's framebuffer is single-buffered (framebuffer.double_buffered = false)"
        if cmd.name == "enable" and cmd["cap"].startswith("light") and cmd["cap"] != "lighting":
            index = int(cmd["cap"][5:])
            if index >= self.config.geometry.max_lights:
                return (f"{cmd['cap']}: the config's geometry engine evaluates "
                        f"{self.config.geometry.max_lights} lights (geometry.max_lights)")
        return None

    def _where(self, cmd: Command) -> str:
        return f"{self.trace.path}:{cmd.line}: {cmd.name}"

    def run(self, on_frame: Callable[[int, np.ndarray], None]) -> StatsCollector:
        """Execute every command; on_frame(index, rgba) receives each displayed frame."""
        # Floating-point overflow, invalid operations and division by zero are errors of the command
        # (_execute names it), never warnings; the arithmetic that means to produce them says so
        # (np.errstate). Set once for the commands: entering np.errstate costs several microseconds,
        # a state command's whole budget.
        caller = np.geterr()
        _keep_freed_memory()
        # The loop and the back end share the cores, each splitting its kernels over half of them
        # (jit.fewer_threads; on 2 cores, one each): on 2 cores, the bench ran in 0.36 s so against 0.49 s
        # with both splitting over two, Figure 11 in 0.29 against 0.32 s (reports/speed-note.md). The
        # timing model's kernels are never split.
        cores = jit.threads()
        self._direct = type(self.timing) is NoTiming
        back = self._back = _BackEnd(self.timing, self.traffic, self._where, self._refused,
                                     isinstance(self.timing, PipelineTiming), fewer=cores - cores // 2)
        # The trace's commands and everything else made before the run live through it: out of the
        # garbage collector's scans while it runs (gc.freeze). Otherwise each collection of the oldest
        # generation walks them all, and the draw calls held for a batch bring one on every few
        # thousand: a fifth of a run of many small draw calls went there (measured on 2,000 a pass).
        gc.freeze()
        try:
            with np.errstate(**RAISE), jit.fewer_threads(cores // 2):
                for cmd in self.trace.commands:
                    self._step(cmd, on_frame, caller)
                self._flush()
            if self.decoder.inside:
                raise TraceError(f"{self.trace.path}: the trace ends inside begin/end (no end command)")
        except Exception:
            # a command the back end refused came before the one that raised here
            error = back.stop()
            if error is not None:
                raise error from None
            raise
        except BaseException:  # an interrupt: the commands waiting are dropped
            back.stop(cancel=True)
            raise
        finally:
            self._back = None
            gc.unfreeze()
        error = back.stop()
        if error is not None:
            raise error
        self.chain.update_work()
        last = self.trace.commands[-1].line if self.trace.commands else 1
        try:
            self.timing.finish(last)
        except ValueError as e:  # the state commands still pending overflow the timing (MAX_TICKS)
            raise TraceError(f"{self.trace.path}:{last}: {e}") from None
        frames, totals = self.timing.report()
        self.stats.add_timing(frames, totals, self.timing.schema(), self.timing.clock_khz / 1000, DRAW_COLUMNS)
        return self.stats

    def _step(self, cmd: Command, on_frame, caller: dict) -> None:
        """One command: executed, its record timed, and a displayed frame handed on (to on_frame, in
        the caller's floating-point error mode). Draw calls (vertex arrays, or begin ... end) wait in
        _pending while the ones after them share their state but for the modelview, the materials and
        the fragment state (decoder.version; another fragment state where the batch takes it: _takes),
        each with its own, and the commands between them that change only those, the current colour
        or normal wait with them (_flush)."""
        decoder, name = self.decoder, cmd.name
        inside = decoder.inside
        if (name in MERGED and not inside) or (name == "end" and inside):
            # (a draw call's whole budget is a few microseconds: _guarded's work written out, no closures)
            try:
                batch = decoder.end_primitive() if inside else decoder.array_batch(cmd)
            except (ValueError, FloatingPointError) as e:
                raise self._refused(cmd, e) from None
            sent = batch.sent
            fragment = decoder.state.fragment
            lit = "lighting" in decoder.state.enabled
            other = fragment is not self._pending[-1][5] if self._pending else False  # (most calls: the same object)
            if self._pending and (decoder.version != self._pending_version
                                  or self._pending_sent + sent > MERGE_VERTICES
                                  or (other and fragment not in self._pending_fragments and not self._takes(fragment))
                                  or (lit != self._pending[-1][6] and self._pending_snap.texturing is not None)):
                self._flush()
            if not self._pending:  # the batch's state (the calls after differ only in their modelviews,
                # materials, fragment states and lighting on or off)
                self._pending_snap, self._pending_version = self._guarded(cmd, decoder.snapshot), decoder.version
                self._pending_fragments = {fragment}
                self._pending_lighting = self._pending_snap.geometry.lighting
            elif other:
                self._pending_fragments.add(fragment)
            if lit and self._pending_lighting is None:  # the batch's lighting, for its lit calls
                self._pending_lighting = self._guarded(cmd, decoder.snapshot).geometry.lighting
            materials = decoder.state.materials
            self._pending.append((cmd, batch, decoder.state.stacks["modelview"][-1], self._held,
                                  (materials["front"], materials["back"]), fragment, lit))
            self._held, self._pending_sent = [], self._pending_sent + sent
            return
        if self._pending and cmd.name in SETTERS:
            version = self.decoder.version
            record = self._execute(cmd)
            if self.decoder.version == version:  # the modelview, a material or the fragment state: the batch
                # goes on, the command waits
                if record is not None:
                    self._held.append(cmd)
                return
            self._flush()
            if record is not None:
                self._time(cmd, record)
            return
        self._flush()
        record = self._execute(cmd)
        if record is not None:
            self._time(cmd, record)
        if cmd.name == "swap":
            self.chain.update_work()
            index = len(self.stats.frames)
            self.stats.end_frame({"frame": index, "line": cmd.line})
            with np.errstate(**caller):
                on_frame(index, self.framebuffer.colour["front"])

    def _takes(self, fragment: FragmentState) -> bool:
        """Whether the batch waiting may take a call of another fragment state: on the untextured,
        single-sample path (DrawChain.draw_many, fragment_path.prepare_runs), up to
        fragment_path.MAX_RUN_STATES states a batch."""
        return (self._pending_snap.texturing is None and self.config.raster.samples == 1
                and len(self._pending_fragments) < fragment_path.MAX_RUN_STATES)

    def _time(self, cmd: Command, job) -> None:
        """Hand the command's work record, or the function that does its memory work and gives it, to
        the back end (_BackEnd), which times it in its turn."""
        if self._direct and isinstance(job, Record):  # (NoTiming reads only what a record is: it needs no turn)
            self.timing.consume(job)
            return
        self._back.submit(cmd, job)

    def _now(self, job: DrawJob):
        """A draw call's job as the back end takes it: deferrable, the job itself; else its record, made
        here once the back end is done (its ValueError is the call's)."""
        if job.deferrable:
            return job
        self._back.sync()
        return job()

    def _flush(self) -> None:
        """Run the draw calls waiting in _pending down the draw chain as one batch (DrawChain.draw_many:
        the same values and work as one by one, for one call's overhead) and time them as one DrawBatch
        record (the timing model gives each call its own row). A batch the units refuse runs again call
        by call, so that the error names its own call's line."""
        if not self._pending:
            return
        pending, held = self._pending, self._held
        self._pending, self._pending_sent, self._held = [], 0, []
        snap = self._pending_snap  # the first call's: the others differ from it only in their modelviews,
        # materials, fragment states and lighting on or off (lighting: the lit calls', any)
        lighting = self._pending_lighting
        try:
            items = self._now(self.chain.draw_many([p[1] for p in pending], [p[2] for p in pending], snap,
                                                   [p[4] for p in pending], [p[5] for p in pending],
                                                   [p[6] for p in pending], lighting))
        except (ValueError, FloatingPointError):
            # call by call, each after its held commands, until the call that raises (in _guarded)
            for cmd, batch, modelview, before, materials, fragment, lit in pending:
                for c in before:
                    self._time(c, StateChange())
                own = call_snapshot(snap, modelview, materials, fragment, lighting if lit else None)
                self._time(cmd, self._guarded(cmd, lambda: self._now(self.chain.draw(batch, own))))
        else:
            if len(pending) > 1:
                sent, lines = [p[1].sent for p in pending], [p[0].line for p in pending]
                commands = [len(p[3]) for p in pending]
                lights = [len(lighting.lights) if p[6] else 0 for p in pending]  # (lighting: any call lit)
                items = (DrawBatch(items, sent, lines, commands, lights) if isinstance(items, Record) else
                         partial(_batched, items, sent, lines, commands, lights))
            self._time(pending[-1][0], items)
        for c in held:  # the modelview, material and fragment commands after the last call
            self._time(c, StateChange())

    def _execute(self, cmd: Command):
        """One command: its work record (or the function that does its memory work in the back end's
        turn and gives it: _BackEnd), or None for vertex data (it goes with its draw call)."""
        if self.decoder.inside and cmd.name not in BETWEEN_BEGIN_END:
            raise TraceError(f"{self._where(cmd)}: not allowed between begin and end "
                             f"(only {', '.join(BETWEEN_BEGIN_END[:-1])} and end are)")
        try:  # (_guarded written out: most commands are a few microseconds' work)
            if cmd.name in SETTERS:  # (floating-point errors raise here: see run)
                return StateChange() if self.decoder.set(cmd) else None
            return self._actions[cmd.name](cmd)
        except (ValueError, FloatingPointError) as e:
            raise self._refused(cmd, e) from None

    def _guarded(self, cmd: Command, fn):
        """fn(), its errors made the command's: a TraceError with its file and line."""
        try:
            return fn()
        except (ValueError, FloatingPointError) as e:
            raise self._refused(cmd, e) from None

    def _refused(self, cmd: Command, e: Exception) -> TraceError:
        """A unit's or the GL's refusal of the command's input (e.g. a degenerate frustum: ValueError), or
        an overflow of the float32 arithmetic on its values (FloatingPointError), as the command's error."""
        if isinstance(e, FloatingPointError):
            return TraceError(f"{self._where(cmd)}: the command's values overflow the geometry engine's float32 "
                              f"arithmetic ({e}); use smaller coordinates, normals, axes or positions")
        return TraceError(f"{self._where(cmd)}: {e}")

    # --- draw calls
    def _end(self, cmd):
        # end inside begin/end is a draw call (_step batches it); here there is no begin
        raise ValueError("end without begin")

    # --- box operations (the framebuffer's and the accumulation buffer's memories)
    # (a clear and an accumulation op run in the back end's turn, on the state of their own: a copy, as
    # the decoder replaces what a setter changes; the others work on the memories at once, once the back
    # end is done)
    def _clear(self, cmd):
        return partial(self.ops.clear, shallow_copy(self.decoder.state), self.decoder.box(), cmd["buffers"])

    def _draw_pixels(self, cmd):
        self._back.sync()
        return self.ops.draw_pixels(self.decoder.state, self.decoder.box(), cmd["x"], cmd["y"], cmd["image"])

    def _draw_raster_pixels(self, cmd):
        self._back.sync()
        return self.ops.draw_pixels(self.decoder.state, *self.decoder.raster_target(), cmd["image"])

    def _accum(self, cmd):
        return partial(self.ops.accum, shallow_copy(self.decoder.state), self.decoder.box(), cmd["op"], cmd["value"])

    def _accum_convolve(self, cmd):
        self._back.sync()
        return self.ops.accum_convolve(self.decoder.state, self.decoder.box(), cmd["kernel"])

    def _resolve(self, cmd):
        """The samples of the scissor box into the draw buffer(s); nothing to do when the framebuffer
        samples each pixel once (its colour buffers hold the pixels already): a command's time."""
        if self.framebuffer.samples is None:
            return StateChange()
        self._back.sync()
        return self.ops.resolve(self.decoder.state, self.decoder.box())

    def _swap(self, cmd):
        self._back.sync()  # (and so the frame's work records are whole: _step ends the frame)
        resolve = None
        if self.framebuffer.samples is not None:  # the whole window into the buffer about to be shown
            fb = self.framebuffer
            resolve = Resolve(self.ops.owners(fb.window))
            fb.resolve("back" if fb.cfg.double_buffered else "front", fb.window)
        self.framebuffer.swap()
        return Swap(resolve=resolve)
