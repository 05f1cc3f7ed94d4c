"""The draw chain: one draw call's batch through the units, stage by stage.

A draw call's vertices go down the VGX in its order (architecture.md): the Geometry Engine
(transform, lighting, clipping, window transform and snapping), the Vertex Reorganizer (triangles,
face culling, corner values), the Poly Engine (setup), the Area Engine (spans), and the fragment path
(the Span Processors iterating the spans and handing each fragment to its Image Engine). Each stage
takes the batch the one before it made and returns the batch it hands on and its unit's work record;
the chain ends early when a stage has nothing left to hand on (every triangle culled, say). As
softpipe builds its quad pipeline from the state, the chain is built from the draw call's state
snapshot (decoder.DrawSnapshot), each stage bound to what its unit reads of it, and kept while the
state stays the same.

The units down to the Area Engine run when the call is drawn (their errors are the call's); the
fragment path, which reads and writes the framebuffer's memory, is handed on as the call's DrawJob,
which the machine's back end runs in the call's turn among the commands that touch that memory
(machine._BackEnd). The job's product is the draw call's work record for the timing model
(records.DrawItems), made of what the stages' batches say item by item; the units' work records add
up in `work`.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from functools import partial
from itertools import accumulate
from typing import Callable

import numpy as np

from archsim.core.config import Config
from archsim.core.records import DrawItems
from archsim.core.stats import WorkRecord
from archsim.decoder import DrawSnapshot
from archsim.memory.framebuffer import Framebuffer
from archsim.units import (area_engine, fragment_path, geometry_engine as ge, image_engine, poly_engine,
                           span_processor, texture)
from archsim.units import vertex_reorganizer as vr


@dataclass(frozen=True)
class Stage:
    unit: str  # whose work record the stage's work adds to
    run: Callable  # batch -> (batch, work record)


def _setup(tris: vr.Triangles, raster, subpixel_bits: int, geometry: ge.GeometryState, texturing=None):
    F, V, frac, offsets = tris.F, tris.V, tris.frac_bits, None
    if tris.T is not None:
        if F is not None:  # llvmpipe's planes of s, t and q too
            F = np.concatenate([F, tris.T[:, :, [0, 1, 3]]], axis=2)
        else:  # the fixed-point texture iterator's planes Nu, Nv, D after z, r, g, b, a
            tex = texturing.texture
            V_tex, offsets = poly_engine.texture_corners(tris.T, tris.W, tex.width, tex.height)
            V = np.concatenate([V, V_tex], axis=2)
            frac = np.concatenate([frac, np.zeros(poly_engine.TEX_PARAMS, np.int64)])
    setup = poly_engine.setup(tris.X, tris.Y, V, raster, subpixel_bits, frac, F, tris.flat,
                              geometry.window_height, geometry.depth_bits)
    if offsets is not None:
        setup.tex_offsets = np.ascontiguousarray(offsets[setup.tri])
    return setup, setup.work


@dataclass
class Raster:
    """The Area Engine's output: the set-up triangles and their spans."""

    setup: poly_engine.Setup
    spans: area_engine.Spans
    samples: area_engine.SampleSpans | None = None  # raster.samples > 1: each sample's runs

    @property
    def n(self) -> int:
        return self.spans.n


def _spans(setup: poly_engine.Setup, box, raster, subpixel_bits: int):
    spans = area_engine.spans(setup, box, raster, subpixel_bits, with_start=False)
    return Raster(setup, spans), spans.work


def _sample_spans(setup: poly_engine.Setup, box, raster, subpixel_bits: int, positions):
    """The multisample framebuffer's spans (raster.samples > 1)."""
    samples = area_engine.sample_spans(setup, box, raster, subpixel_bits, positions)
    return Raster(setup, samples.spans, samples), samples.spans.work


class DrawChain:
    """The draw chain of one machine: its stages for a state, and the units' work records."""

    def __init__(self, config: Config, framebuffer: Framebuffer):
        self.config, self.framebuffer = config, framebuffer
        raster = config.raster
        self.n_sp, self.n_ie = raster.span_processors, raster.image_engines_per_span_processor
        self.work: dict[str, WorkRecord] = {
            "geometry_engine": ge.GeometryWork(), "vertex_reorganizer": vr.ReorganizerWork(),
            "poly_engine": poly_engine.PolyWork(), "area_engine": area_engine.AreaWork(),
            "span_processors": span_processor.SpanWork(), "texture": texture.TextureWork()}
        self.span_work = [span_processor.SpanProcessorWork() for _ in range(self.n_sp)]
        self.engine_work = [image_engine.ImageEngineWork() for _ in range(self.n_sp * self.n_ie)]
        # the engines' counts of the draw calls since the records were last brought up to date
        self.engine_counts = np.zeros((self.n_sp * self.n_ie, len(image_engine.COUNTERS)), np.int64)
        self.span_counts = np.zeros((self.n_sp, 2), np.int64)  # the span processors' (spans, fragments), the same way
        self._built: tuple[DrawSnapshot | None, list[Stage]] = (None, [])
        self.eye_memo = ge.EyeMemo()  # the Geometry Engine's values of repeated draw calls (ge.EyeMemo)
        self.assembly = ge.Memo(16 << 20)  # and their triangles (ge._assembled)

    def records(self) -> dict[str, WorkRecord]:
        """Every unit's work record by its stats name."""
        out = dict(self.work)
        out.update({f"span_processor[{i}]": w for i, w in enumerate(self.span_work)})
        out.update({f"image_engine[{i}]": w for i, w in enumerate(self.engine_work)})
        return out

    def update_work(self) -> None:
        """Bring the image engines' and span processors' work records up to date (their counts gather
        per draw call in arrays; the records are read at frame ends and at the end of the run)."""
        image_engine.add_counts(self.engine_work, self.engine_counts)
        self.engine_counts[:] = 0
        for work, (spans, fragments) in zip(self.span_work, self.span_counts.tolist()):
            work.add_counts(spans, fragments)
        self.span_counts[:] = 0

    def stages(self, snap: DrawSnapshot) -> list[Stage]:
        """The chain for this state down to the spans, built once per state (the fragment path, which
        works on the framebuffer's memory, is the back end's half: _fragments)."""
        if self._built[0] is not snap:
            raster, sb = self.config.raster, self.config.geometry.subpixel_bits
            walk = (partial(_spans, box=snap.box, raster=raster, subpixel_bits=sb) if raster.samples == 1 else
                    partial(_sample_spans, box=snap.box, raster=raster, subpixel_bits=sb,
                            positions=raster.sample_table(sb)))
            self._built = (snap, [
                Stage("geometry_engine", partial(ge.process, state=snap.geometry, memo=self.eye_memo,
                                                    assembly=self.assembly)),
                Stage("vertex_reorganizer", partial(vr.process, state=snap.reorganizer)),
                Stage("poly_engine", partial(_setup, raster=raster, subpixel_bits=sb, geometry=snap.geometry,
                                             texturing=snap.texturing)),
                Stage("area_engine", walk)])
        return self._built[1]

    def _fragments(self, raster: Raster, snap: DrawSnapshot, tris: vr.Triangles,
                   calls: tuple | None = None) -> tuple[Callable[[], fragment_path.PathResult], bool]:
        """The fragment path of the raster's spans as a function to call later, and whether it may run
        behind the calls that follow (DrawJob.deferrable): the untextured single-sample path is checked
        now and raises nothing when called; texturing and the multisample memory check their input as
        they go (a texture coordinate out of range is the trace's error), so they run at once. calls
        (draw's): the spans in runs of one fragment state each (fragment_path.prepare_runs)."""
        if snap.texturing is not None:
            def run():
                fed, work = fragment_path.process_textured(raster.spans, raster.setup, self.config.raster, self.n_sp,
                                                           snap.fragment, self.framebuffer, snap.draw_buffers,
                                                           self.engine_counts, snap.texturing, self.config.texture)
                self.work["texture"].add(work)
                return fed
            return run, False
        if raster.samples is not None:  # the multisample framebuffer: its sample memory, whatever the draw buffer
            return partial(fragment_path.process_multisample, raster.samples, raster.setup, self.config.raster,
                           self.n_sp, snap.fragment, self.framebuffer, self.engine_counts), False
        runs = [(0, raster.spans.n, snap.fragment)]
        if calls is not None:  # (Machine._takes: only on this path, the untextured single-sample one)
            ends, states = calls
            # each call's first span: a span is its triangle's, a triangle the call's whose vertices sent hold
            # the vertex completing it (both in order: one search a call, not one a span)
            first_triangle = np.searchsorted(tris.vertex, [0, *ends[:-1]])
            runs = fragment_path.state_runs(np.searchsorted(raster.spans.tri, first_triangle), raster.spans.n, states)
        return fragment_path.prepare_runs(raster.spans, raster.setup, self.config.raster, self.n_sp, runs,
                                          self.framebuffer, snap.draw_buffers, self.engine_counts), True

    def draw_many(self, batches: list[ge.VertexBatch], modelviews: list[np.ndarray], snap: DrawSnapshot,
                  materials: list[tuple] | None = None,
                  fragments: list[image_engine.FragmentState] | None = None,
                  lit: list[bool] | None = None, lighting: ge.Lighting | None = None) -> DrawJob:
        """Consecutive draw calls under one state (snap) but for their modelviews, their materials
        (each call's (front, back), or None: snap's) and their fragment states (each call's, or None:
        snap's; more than one only on the untextured single-sample path, Machine._takes) and whether
        each is lit (lit; lighting: the lit calls' lighting but for their materials, or None: snap's)
        down the chain as one batch (ge.merge): the values and work of running them one after another,
        with the Python and numpy overhead of one call; their items as one record, each call's vertices
        after the one before's (DrawBatch)."""
        if len(batches) == 1:
            return self.draw(batches[0], snap)
        calls = None
        # (equal states are one: the decoder may make an equal state anew, and only the untextured
        # single-sample path takes calls of more than one, Machine._takes)
        if fragments is not None and any(f is not snap.fragment and f != snap.fragment for f in fragments):
            calls = (list(accumulate(b.sent for b in batches)), fragments)
        lightings = call_lightings(lighting if lighting is not None else snap.geometry.lighting, materials, lit)
        return self.draw(ge.merge(batches, modelviews, lightings), snap, calls)

    def draw(self, batch: ge.VertexBatch, snap: DrawSnapshot, calls: tuple | None = None) -> DrawJob:
        """Run one draw call down the chain to its spans (the units' errors raise here), and return the
        rest, the fragment path, as its DrawJob, which gives the call's work record for the timing model.
        calls: for a batch of calls of more than one fragment state, (each call's end among the vertices
        sent, each call's fragment state)."""
        out, works = {}, []
        for stage in self.stages(snap):
            batch, work = stage.run(batch)
            works.append((stage.unit, work))
            out[stage.unit] = batch
            if getattr(batch, "n", 1) == 0:
                break
        window, none = out["geometry_engine"], np.zeros(0, np.int64)
        tris, raster = out.get("vertex_reorganizer"), out.get("area_engine")
        fragments, deferrable = self._fragments(raster, snap, tris, calls) if raster is not None and raster.n else (None, True)

        def finish() -> DrawItems:
            fed = None
            if fragments is not None:
                fed = fragments()
                works.append(("span_processors", fed.work))
                self.span_counts[:, 0] += fed.spans_per_sp
                self.span_counts[:, 1] += fed.fragments_per_sp
            # added once every stage has run, so that a batch some stage refuses (a ValueError) adds nothing
            for unit, work in works:
                self.work[unit].add(work)
            return DrawItems(vertices=window.sent, lights=window.lights, clipped_at_vertex=window.clipped_at_vertex,
                             triangle_vertex=tris.vertex if tris is not None else none,
                             span_triangle=raster.spans.tri if raster is not None else none,
                             span_length=raster.spans.length if raster is not None else none,
                             engine=fed.engine if fed is not None else none,
                             outcomes=fed.outcomes if fed is not None else None, textured=snap.texturing is not None)

        return DrawJob(finish, deferrable)


def call_lightings(lit: ge.Lighting | None, materials: list[tuple] | None,
                   on: list[bool] | None = None) -> tuple[ge.Lighting | None, ...] | None:
    """Each call's lighting: lit (the batch's) with the call's materials ((front, back) each), None for
    a call with lighting off (on: each call's, or None: every call lit if lit is); or None where every
    call has lit's own (or none is lit): calls with one material share one object."""
    mixed = on is not None and not all(on)
    if lit is None or ((materials is None or all(f is lit.front and b is lit.back for f, b in materials))
                       and not mixed):
        return None
    made = {(id(lit.front), id(lit.back)): lit}
    out = []
    for k, (f, b) in enumerate(materials if materials is not None else [(lit.front, lit.back)] * len(on)):
        if mixed and not on[k]:
            out.append(None)
            continue
        key = (id(f), id(b))
        if key not in made:
            made[key] = replace(lit, front=f, back=b)
        out.append(made[key])
    return tuple(out)


def call_snapshot(snap: DrawSnapshot, modelview: np.ndarray, materials: tuple, fragment: image_engine.FragmentState,
                  lighting: ge.Lighting | None) -> DrawSnapshot:
    """The snapshot of a call of a batch made under snap: its own modelview, materials, fragment state
    and lighting (the batch's, or None: lighting off)."""
    lit = call_lightings(lighting, [materials])
    geometry = replace(snap.geometry, modelview=modelview, lighting=lighting if lit is None else lit[0])
    return replace(snap, geometry=geometry, fragment=fragment)


@dataclass(frozen=True)
class DrawJob:
    """A draw call's half that works on the framebuffer's memory (the fragment path, from the spans
    the units before it made), to run in the call's turn among the commands that touch that memory;
    calling it gives the call's work record. deferrable: it raises nothing, so the machine may run it
    behind the calls that follow (machine._BackEnd); otherwise it runs at once, and its ValueError is
    the call's."""

    finish: Callable[[], DrawItems]
    deferrable: bool

    def __call__(self) -> DrawItems:
        return self.finish()
