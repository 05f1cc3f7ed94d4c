"""The machine: a config's units wired together, fed by a trace's commands.

This is the host interface and command decoder of the VGX: it keeps the state that the commands set
(matrices and their stacks, the current colour and normal, lights and materials, per-fragment state,
viewport, scissor, masks, clear values, draw and read buffer) and hands each draw call through the
units in the hardware's order: Geometry Engine (transform, lighting), Vertex Reorganizer (triangles),
Geometry Engine (clipping, window transform, snapping), Vertex Reorganizer (face culling), Poly Engine
(setup), Area Engine (spans), Span Processors (iteration), Image Engines (fragment operations). It
allocates only what the trace needs: the window's framebuffer, z and stencil once used, and
accumulation memory only when the trace uses the accumulation buffer.

Python work here is per command and per draw call; every per-vertex, per-triangle and per-pixel step
is numpy or a numba kernel inside the units.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from fractions import Fraction
from typing import Callable

import numpy as np

from archsim.units import area_engine, geometry_engine as ge, image_engine, poly_engine, span_processor
from archsim.units import vertex_reorganizer as vr
from archsim.memory.accumulation_buffer import AccumulationBuffer
from archsim.core.config import Config
from archsim.core.errors import TraceError
from archsim.core.fixedpoint import Rounding, round_fraction
from archsim.memory.framebuffer import COLOUR_BYTES, Box, Framebuffer
from archsim.units.poly_engine import COORD_LIMIT
from archsim.core.stats import MemoryTraffic, StatsCollector
from archsim.timing.pipeline import DrawItems, NoTiming, PipelineTiming
from archsim.core.trace import Command, Trace

# Per-fragment operations that this version does not apply to draw_pixels rectangles.
FRAGMENT_CAPS = ("depth_test", "stencil_test", "blend")
MATRIX_STACK_DEPTH = 32  # Mesa's depth for both stacks (OpenGL's minimum is 32 and 2)
MAX_VIEWPORT = 8192  # pixels; with COORD_LIMIT, what the raster arithmetic's headroom is proven for
DRAW_COMMANDS = ("begin", "vertex", "draw_arrays", "draw_elements")
# Commands whose handlers hand their work to the timing model themselves; every other command outside
# begin/end is a state command, which costs the geometry engine a command's time.
TIMED_COMMANDS = ("begin", "vertex", "end", "draw_arrays", "draw_elements", "clear", "accum", "accum_convolve",
                  "draw_pixels", "swap")


def uses_accumulation(cmd: Command) -> bool:
    return cmd.name in ("accum", "clear_accum", "accum_convolve") or (cmd.name == "clear" and "accum" in cmd["buffers"])


def _unorm8(v: float) -> int:
    """A colour component in 0..1 (clamped) as 8 bits: round(v * 255), ties to even."""
    return round_fraction(Fraction(min(max(v, 0.0), 1.0)) * 255, Rounding.NEAREST_EVEN)


def _compact(refs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The vertices that refs (indices >= 0) use, ascending, and the map from an old index to its place
    among them (-1 for an unused one): np.unique's answer by one scatter, not a sort."""
    mark = np.zeros(int(refs.max()) + 1, np.bool_)
    mark[refs] = True
    used = np.flatnonzero(mark)
    remap = np.full(mark.size, -1, np.int64)
    remap[used] = np.arange(used.size)
    return used, remap


@dataclass
class DrawState:
    """What the commands have set; OpenGL 1.1's initial values."""

    viewport: tuple[int, int, int, int]
    scissor: tuple[int, int, int, int]
    enabled: set = field(default_factory=set)
    colour_mask: tuple = (True, True, True, True)
    clear_colour: tuple = (0.0, 0.0, 0.0, 0.0)
    clear_depth: float = 1.0
    clear_stencil: int = 0
    clear_accum: tuple = (0.0, 0.0, 0.0, 0.0)
    draw_buffer: str = "back"
    read_buffer: str = "back"
    depth_range: tuple = (0.0, 1.0)
    fragment: image_engine.FragmentState = field(default_factory=image_engine.FragmentState)
    shade_model: str = "smooth"
    cull_face: str = "back"
    front_face: str = "ccw"
    matrix_mode: str = "modelview"
    stacks: dict = field(default_factory=lambda: {"modelview": [ge.identity()], "projection": [ge.identity()]})
    colour: tuple = (1.0, 1.0, 1.0, 1.0)
    normal: tuple = (0.0, 0.0, 1.0)
    lights: list = field(default_factory=lambda: [ge.Light.default(i) for i in range(8)])
    light_model: ge.LightModel = field(default_factory=ge.LightModel)
    materials: dict = field(default_factory=lambda: {"front": ge.Material(), "back": ge.Material()})
    primitive: str | None = None  # inside begin/end
    vertices: list = field(default_factory=list)  # (position, colour, normal) between begin and end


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
        back = "back" if fb.double_buffered else "front"
        self.state = DrawState(viewport=(0, 0, width, height), scissor=(0, 0, width, height),
                               draw_buffer=back, read_buffer=back)
        raster = config.raster
        self.n_sp, self.n_ie = raster.span_processors, raster.image_engines_per_span_processor
        self.geometry_work = ge.GeometryWork()
        self.reorganizer_work = vr.ReorganizerWork()
        self.poly_work = poly_engine.PolyWork()
        self.area_work = area_engine.AreaWork()
        self.span_totals = span_processor.SpanWork()
        self.span_work = [span_processor.SpanProcessorWork() for _ in range(self.n_sp)]
        self.engine_work = [image_engine.ImageEngineWork() for _ in range(self.n_sp * self.n_ie)]
        # the engines' counts of the draw calls since the records were last brought up to date
        self.engine_counts = np.zeros((self.n_sp * self.n_ie, len(image_engine.COUNTERS)), np.int64)
        records = {"framebuffer": self.framebuffer.work}
        if self.accum is not None:
            records["accumulation_buffer"] = self.accum.work
        if any(c.name in DRAW_COMMANDS for c in trace.commands):
            records.update({"geometry_engine": self.geometry_work, "vertex_reorganizer": self.reorganizer_work,
                            "poly_engine": self.poly_work, "area_engine": self.area_work,
                            "span_processors": self.span_totals})
            records.update({f"span_processor[{i}]": w for i, w in enumerate(self.span_work)})
            records.update({f"image_engine[{i}]": w for i, w in enumerate(self.engine_work)})
        records.update({f"memory.{name}": rec for name, rec in self.traffic.buffers.items()})
        self.stats = StatsCollector(records)
        self.timing = PipelineTiming(config, self.traffic) if timing else NoTiming()

    def _update_engine_work(self) -> None:
        """Bring the image engines' work records up to date (their counts gather per draw call in an
        array; the records are read at frame ends and at the end of the run)."""
        image_engine.add_counts(self.engine_work, self.engine_counts)
        self.engine_counts[:] = 0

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

    def _box(self) -> Box:
        if "scissor_test" not in self.state.enabled:
            return self.framebuffer.window
        x, y, w, h = self.state.scissor
        return Box(x, y, x + w, y + h).clip(self.framebuffer.window)

    def run(self, on_frame: Callable[[int, np.ndarray], None]) -> StatsCollector:
        """Execute every command; on_frame(index, rgba) receives each displayed frame."""
        for cmd in self.trace.commands:
            inside = self.state.primitive is not None
            if inside and cmd.name not in ("vertex", "color", "normal", "material", "end"):
                raise TraceError(f"{self._where(cmd)}: not allowed between begin and end "
                                 f"(only vertex, color, normal, material and end are)")
            try:
                getattr(self, f"_do_{cmd.name}")(cmd)
            except ValueError as e:  # a unit refused its input (e.g. a degenerate frustum)
                raise TraceError(f"{self._where(cmd)}: {e}") from None
            if not inside and cmd.name not in TIMED_COMMANDS:
                self.timing.command()
            if cmd.name == "swap":
                self._update_engine_work()
                index = len(self.stats.frames)
                self.stats.end_frame({"frame": index, "line": cmd.line})
                on_frame(index, self.framebuffer.colour["front"])
        if self.state.primitive is not None:
            raise TraceError(f"{self.trace.path}: the trace ends inside begin/end (no end command)")
        self._update_engine_work()
        self.timing.finish(self.trace.commands[-1].line if self.trace.commands else 1)
        frames, totals = self.timing.report()
        self.stats.add_timing(frames, totals, self.timing.schema(), self.timing.clock_khz / 1000)
        return self.stats

    # --- viewport and per-fragment state
    def _do_viewport(self, cmd):
        fb = self.config.framebuffer
        if cmd["width"] > fb.width or cmd["height"] > fb.height:
            raise TraceError(f"{self._where(cmd)}: a {cmd['width']}x{cmd['height']} viewport is larger than the "
                             f"{fb.width}x{fb.height} framebuffer (framebuffer.width/height)")
        limit = min(MAX_VIEWPORT, (COORD_LIMIT >> self.config.geometry.subpixel_bits) - 1)
        if max(cmd["width"], cmd["height"]) > limit:
            raise TraceError(f"{self._where(cmd)}: viewports are limited to {limit} pixels with "
                             f"geometry.subpixel_bits = {self.config.geometry.subpixel_bits} (the raster "
                             f"arithmetic's headroom, archsim/units/poly_engine.py)")
        if not all(-MAX_VIEWPORT <= v <= MAX_VIEWPORT for v in (cmd["x"], cmd["y"])):
            raise TraceError(f"{self._where(cmd)}: viewport origin must lie within +-{MAX_VIEWPORT} pixels")
        self.state.viewport = (cmd["x"], cmd["y"], cmd["width"], cmd["height"])

    def _do_scissor(self, cmd):
        self.state.scissor = (cmd["x"], cmd["y"], cmd["width"], cmd["height"])

    def _do_depth_range(self, cmd):
        self.state.depth_range = (cmd["near"], cmd["far"])

    def _set_fragment(self, **changes):
        self.state.fragment = replace(self.state.fragment, **changes)

    def _do_enable(self, cmd, on=True):
        cap = cmd["cap"]
        (self.state.enabled.add if on else self.state.enabled.discard)(cap)
        if cap == "depth_test":
            self._set_fragment(depth_test=on)
        elif cap == "stencil_test":
            self._set_fragment(stencil_test=on)
        elif cap == "blend":
            self._set_fragment(blend=on)
        elif cap.startswith("light") and cap != "lighting":
            self.state.lights[int(cap[5:])] = replace(self.state.lights[int(cap[5:])], enabled=on)

    def _do_disable(self, cmd):
        self._do_enable(cmd, on=False)

    def _do_color_mask(self, cmd):
        self.state.colour_mask = (cmd["r"], cmd["g"], cmd["b"], cmd["a"])
        self._set_fragment(colour_mask=self.state.colour_mask)

    def _do_depth_func(self, cmd):
        self._set_fragment(depth_func=cmd["func"])

    def _do_depth_mask(self, cmd):
        self._set_fragment(depth_write=cmd["write"])

    def _do_stencil_func(self, cmd):
        self._set_fragment(stencil_func=cmd["func"], stencil_ref=cmd["ref"], stencil_mask=cmd["mask"])

    def _do_stencil_op(self, cmd):
        self._set_fragment(stencil_ops=(cmd["fail"], cmd["zfail"], cmd["zpass"]))

    def _do_stencil_mask(self, cmd):
        self._set_fragment(stencil_writemask=cmd["mask"])

    def _do_blend_func(self, cmd):
        self._set_fragment(blend_src=cmd["src"], blend_dst=cmd["dst"])

    def _do_cull_face(self, cmd):
        self.state.cull_face = cmd["face"]

    def _do_front_face(self, cmd):
        self.state.front_face = cmd["winding"]

    def _do_shade_model(self, cmd):
        self.state.shade_model = cmd["mode"]

    # --- matrices (the Geometry Engine's matrix arithmetic, float32)
    def _stack(self) -> list:
        return self.state.stacks[self.state.matrix_mode]

    def _load(self, m: np.ndarray) -> None:
        self._stack()[-1] = m

    def _mult(self, m: np.ndarray) -> None:
        with np.errstate(over="ignore", invalid="ignore"):  # a non-finite matrix is reported when it is used
            self._stack()[-1] = ge.mat_mul(self._stack()[-1], m)

    def _do_matrix_mode(self, cmd):
        self.state.matrix_mode = cmd["mode"]

    def _do_load_identity(self, cmd):
        self._load(ge.identity())

    def _do_load_matrix(self, cmd):
        self._load(np.array(cmd["m"], np.float32).reshape(4, 4).T.copy())

    def _do_mult_matrix(self, cmd):
        self._mult(np.array(cmd["m"], np.float32).reshape(4, 4).T.copy())

    def _do_push_matrix(self, cmd):
        stack = self._stack()
        if len(stack) >= MATRIX_STACK_DEPTH:
            raise TraceError(f"{self._where(cmd)}: the {self.state.matrix_mode} stack is full "
                             f"({MATRIX_STACK_DEPTH} matrices)")
        stack.append(stack[-1].copy())

    def _do_pop_matrix(self, cmd):
        stack = self._stack()
        if len(stack) == 1:
            raise TraceError(f"{self._where(cmd)}: the {self.state.matrix_mode} stack holds one matrix; "
                             f"nothing to pop")
        stack.pop()

    def _do_translate(self, cmd):
        self._mult(ge.translate_matrix(cmd["x"], cmd["y"], cmd["z"]))

    def _do_rotate(self, cmd):
        self._mult(ge.rotate_matrix(cmd["angle"], cmd["x"], cmd["y"], cmd["z"]))

    def _do_scale(self, cmd):
        self._mult(ge.scale_matrix(cmd["x"], cmd["y"], cmd["z"]))

    def _box_args(self, cmd):
        return (cmd["left"], cmd["right"], cmd["bottom"], cmd["top"], cmd["near"], cmd["far"])

    def _do_ortho(self, cmd):
        self._mult(ge.ortho_matrix(*self._box_args(cmd)))

    def _do_frustum(self, cmd):
        self._mult(ge.frustum_matrix(*self._box_args(cmd)))

    def _do_window(self, cmd):
        self._load(ge.window_matrix(*self._box_args(cmd)))

    def _do_subpixmap(self, cmd):
        _, _, w, h = self.state.viewport
        self._load(ge.subpixmap_matrix(*self._box_args(cmd), cmd["pixdx"], cmd["pixdy"], w, h))

    def _do_genwindow(self, cmd):
        _, _, w, h = self.state.viewport
        self._load(ge.genwindow_matrix(*self._box_args(cmd), cmd["pixdx"], cmd["pixdy"], cmd["lensdx"],
                                       cmd["lensdy"], cmd["focalplane"], w, h))

    # --- lighting state
    def _do_light(self, cmd):
        i, param, values = cmd["index"], cmd["param"], cmd["values"]
        modelview = self.state.stacks["modelview"][-1]
        if param == "position":
            value = ge.eye_light_position(values, modelview)
        elif param == "spot_direction":
            value = ge.eye_spot_direction(values, modelview)
        elif len(values) == 1:
            value = values[0]
        else:
            value = tuple(values)
        if param == "spot_cutoff" and not (0.0 <= value <= 90.0 or value == 180.0):
            raise TraceError(f"{self._where(cmd)}: spot_cutoff must be in [0, 90] or 180, got {value}")
        if param == "spot_exponent" and not 0.0 <= value <= 128.0:
            raise TraceError(f"{self._where(cmd)}: spot_exponent must be in [0, 128], got {value}")
        self.state.lights[i] = replace(self.state.lights[i], **{param: value})

    def _do_light_model(self, cmd):
        param, values = cmd["param"], cmd["values"]
        value = tuple(values) if param == "ambient" else bool(values[0])
        self.state.light_model = replace(self.state.light_model, **{param: value})

    def _do_material(self, cmd):
        face, param, values = cmd["face"], cmd["param"], cmd["values"]
        if param == "shininess" and not 0.0 <= values[0] <= 128.0:
            raise TraceError(f"{self._where(cmd)}: shininess must be in [0, 128], got {values[0]}")
        params = ("ambient", "diffuse") if param == "ambient_and_diffuse" else (param,)
        for side in ("front", "back") if face == "front_and_back" else (face,):
            changes = {p: (values[0] if p == "shininess" else tuple(values)) for p in params}
            self.state.materials[side] = replace(self.state.materials[side], **changes)

    # --- geometry
    def _do_color(self, cmd):
        self.state.colour = (cmd["r"], cmd["g"], cmd["b"], cmd["a"])

    def _do_normal(self, cmd):
        self.state.normal = (cmd["x"], cmd["y"], cmd["z"])

    def _do_begin(self, cmd):
        self.state.primitive, self.state.vertices = cmd["primitive"], []

    def _do_vertex(self, cmd):
        if self.state.primitive is None:
            raise TraceError(f"{self._where(cmd)}: a vertex outside begin/end")
        self.state.vertices.append(((cmd["x"], cmd["y"], cmd["z"], cmd["w"]), self.state.colour, self.state.normal))

    def _do_end(self, cmd):
        if self.state.primitive is None:
            raise TraceError(f"{self._where(cmd)}: end without begin")
        prim, verts = self.state.primitive, self.state.vertices
        self.state.primitive, self.state.vertices = None, []
        n = len(verts)
        pos = np.array([v[0] for v in verts], np.float64).reshape(n, 4)
        col = np.array([v[1] for v in verts], np.float64).reshape(n, 4)
        nrm = np.array([v[2] for v in verts], np.float64).reshape(n, 3)
        self._draw(cmd, prim, pos, col, nrm)

    def _arrays(self, arrays: dict, n: int):
        pos = arrays["vertex"]
        if pos.shape[1] < 4:
            pad = np.zeros((n, 4 - pos.shape[1]))
            pad[:, -1] = 1.0  # z = 0, w = 1 as glVertex2/3 give
            pos = np.concatenate([pos, pad], axis=1)
        col = arrays.get("color")
        if col is None:
            col = np.broadcast_to(np.array(self.state.colour), (n, 4))
        elif col.shape[1] == 3:
            col = np.concatenate([col, np.ones((n, 1))], axis=1)
        nrm = arrays.get("normal")
        if nrm is None:
            nrm = np.broadcast_to(np.array(self.state.normal), (n, 3))
        return pos, col, nrm

    def _do_draw_arrays(self, cmd):
        arrays = cmd["arrays"]
        self._draw(cmd, cmd["primitive"], *self._arrays(arrays, len(arrays["vertex"])))

    def _do_draw_elements(self, cmd):
        arrays = cmd["arrays"]
        pos, col, nrm = self._arrays(arrays, len(arrays["vertex"]))
        self._draw(cmd, cmd["primitive"], pos, col, nrm, cmd["indices"])

    def _draw(self, cmd, primitive: str, pos: np.ndarray, col: np.ndarray, nrm: np.ndarray,
              indices: np.ndarray | None = None) -> None:
        self.timing.draw(self._draw_units(cmd, primitive, pos, col, nrm, indices))

    def _draw_units(self, cmd, primitive: str, pos: np.ndarray, col: np.ndarray, nrm: np.ndarray,
                    indices: np.ndarray | None = None) -> DrawItems:
        """One draw call through the units. Vertex data arrives as float64 from the trace and enters the
        Geometry Engine as float32 (rounded to nearest, as a host's float32 vertex arrays are).

        Every vertex sent (every index of draw_elements) is one vertex through the Geometry Engine, and
        the work records count it so; the simulator transforms and lights each distinct array vertex
        once, which gives the same values, since the Geometry Engine's arithmetic is per vertex. Returns
        the draw call's work item by item, for the timing model."""
        st, geo = self.state, self.config.geometry
        gw, rw = self.geometry_work, self.reorganizer_work
        n = len(pos) if indices is None else len(indices)
        rw.primitives += 1
        rw.vertices += n
        tris, provoking, ignored = vr.assemble(primitive, n)
        rw.vertices_ignored += ignored
        rw.triangles += len(tris)
        last = tris.max(axis=1) if len(tris) else np.zeros(0, np.int64)  # a triangle leaves at its last vertex
        lights = len([light for light in st.lights if light.enabled]) if "lighting" in st.enabled else 0
        none = np.zeros(0, np.int64)
        items = DrawItems(vertices=n, lights=lights, clipped_at_vertex=np.zeros(n, np.int64), triangle_vertex=none,
                          span_triangle=none, span_length=none, engine=none, outcomes=None)
        if len(tris) == 0:
            return items
        if indices is not None:
            tris, provoking = indices[tris], indices[provoking]
        used, remap = _compact(tris)
        tris, provoking = remap[tris], remap[provoking]
        pos, col, nrm = pos[used], col[used], nrm[used]
        pos32, col32, nrm32 = (np.ascontiguousarray(a, dtype=np.float32) for a in (pos, col, nrm))
        modelview, projection = st.stacks["modelview"][-1], st.stacks["projection"][-1]
        with np.errstate(over="ignore", invalid="ignore"):  # overflow is reported below, with the line
            eye = ge.transform(modelview, pos32)
            clip = ge.transform(projection, eye)
        if not np.all(np.isfinite(clip)):
            bad = int(used[np.argmax(~np.all(np.isfinite(clip), axis=1))])
            raise TraceError(f"{self._where(cmd)}: vertex {bad} transforms to non-finite coordinates "
                             f"(NaN or overflow of float32)")
        gw.vertices += n
        two_side = False
        if "lighting" in st.enabled:
            normals = ge.transform_normals(ge.normal_matrix(modelview), nrm32)
            if "normalize" in st.enabled:
                normals = ge.normalize(normals)
            lights = [light for light in st.lights if light.enabled]
            front, back = ge.light_vertices(eye, normals, lights, st.light_model, st.materials["front"],
                                            st.materials["back"])
            gw.lit_vertices += n
            gw.light_evaluations += n * len(lights)
            two_side = back is not None
        else:
            front, back = np.clip(col32, np.float32(0), np.float32(1)), None
        flat = st.shade_model == "flat"
        if flat:
            # The provoking vertex's colour for the whole triangle: after clipping, the pieces of a
            # triangle take the colour of their source triangle's provoking vertex.
            flat_front = front[provoking]
            flat_back = back[provoking] if two_side else None
        attrs = front if not two_side else np.concatenate([front, back], axis=1)
        clip2, attrs2, tris2, src, counts = ge.clip_triangles(clip, np.ascontiguousarray(attrs), tris)
        gw.count_clip(counts)
        items.clipped_at_vertex = np.bincount(last[counts["split"]], minlength=n).astype(np.int64)
        if len(tris2) == 0:
            return items
        if counts["clipped"] or counts["trivially_rejected"]:
            # Only the vertices that surviving triangles use go on (clipping keeps rejected ones in place).
            used, remap = _compact(tris2)
            clip2, attrs2, tris2 = clip2[used], attrs2[used], remap[tris2]
        X, Y, Z = ge.to_window(clip2, st.viewport, st.depth_range, geo.subpixel_bits,
                               self.config.framebuffer.depth_bits)
        TX, TY = X[tris2], Y[tris2]
        keep, front_facing = vr.cull(vr.signed_area2(TX, TY), st.front_face, "cull_face" in st.enabled, st.cull_face)
        culled = int(np.count_nonzero(~keep))
        rw.culled += culled
        if culled:
            tris2, src, front_facing, TX, TY = tris2[keep], src[keep], front_facing[keep], TX[keep], TY[keep]
        # corner values (z r g b a) of the triangles that go on
        V = np.empty(tris2.shape + (5,), np.int64)
        V[:, :, 0] = Z[tris2]
        if flat:
            V[:, :, 1:] = ge.colour_to_unorm8(flat_front)[src][:, None, :]
            if two_side:
                back_corner = ge.colour_to_unorm8(flat_back)[src][:, None, :]
        else:
            V[:, :, 1:] = ge.colour_to_unorm8(attrs2[:, :4])[tris2]
            if two_side:
                back_corner = ge.colour_to_unorm8(attrs2[:, 4:])[tris2]
        if two_side:
            V[:, :, 1:] = np.where(front_facing[:, None, None], V[:, :, 1:], back_corner)
        items.triangle_vertex = last[src]
        if len(TX):
            self._rasterize(TX, TY, V, items)
        return items

    def _rasterize(self, X: np.ndarray, Y: np.ndarray, V: np.ndarray, items: DrawItems) -> None:
        """Snapped triangles (corners X, Y (m, 3), corner values V (m, 3, z r g b a)) from the Poly
        Engine's setup to the Image Engines' writes; their spans and fragments go into items."""
        st, ras, sb = self.state, self.config.raster, self.config.geometry.subpixel_bits
        setup = poly_engine.setup(X, Y, V, ras, sb)
        self.poly_work.add(setup.work)
        spans = area_engine.spans(setup, self._box(), ras, sb, with_start=False)
        self.area_work.add(spans.work)
        from archsim.units import fragment_path  # the span processors feeding the image engines, fused

        fed = fragment_path.process(spans, setup, ras, self.n_sp, st.fragment, self.framebuffer,
                                    self.framebuffer.targets(st.draw_buffer), self.engine_counts)
        self.span_totals.add(fed.work)
        for i, work in enumerate(self.span_work):
            work.add_counts(fed.spans_per_sp[i], fed.fragments_per_sp[i])
        items.outcomes = fed.outcomes
        items.span_triangle, items.span_length, items.engine = spans.tri, spans.length, fed.engine

    # --- framebuffer
    def _do_clear_color(self, cmd):
        self.state.clear_colour = (cmd["r"], cmd["g"], cmd["b"], cmd["a"])

    def _do_clear_depth(self, cmd):
        self.state.clear_depth = cmd["depth"]

    def _do_clear_stencil(self, cmd):
        self.state.clear_stencil = cmd["value"]

    def _do_clear_accum(self, cmd):
        self.state.clear_accum = (cmd["r"], cmd["g"], cmd["b"], cmd["a"])

    def _do_draw_buffer(self, cmd):
        self.state.draw_buffer = cmd["buffer"]

    def _do_read_buffer(self, cmd):
        self.state.read_buffer = cmd["buffer"]

    def _do_clear(self, cmd):
        box, fb, st = self._box(), self.framebuffer, self.state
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
        self.timing.clear(box, planes and box.pixels > 0, "accum" in cmd["buffers"] and box.pixels > 0)

    def _do_draw_pixels(self, cmd):
        on = [cap for cap in FRAGMENT_CAPS if cap in self.state.enabled]
        if on:
            raise TraceError(f"{self.trace.path}:{cmd.line}: draw_pixels: {on[0]} is enabled, and this version "
                             f"does not apply per-fragment operations to pixel rectangles")
        img = cmd["image"]
        if img.shape[2] == 3:
            img = np.concatenate([img, np.full(img.shape[:2] + (1,), 255, np.uint8)], axis=2)
        x, y = cmd["x"], cmd["y"]
        target = Box(x, y, x + img.shape[1], y + img.shape[0])
        box = target.clip(self._box())
        if box.pixels == 0:
            self.timing.command()
            return
        part = img[box.y0 - y:box.y1 - y, box.x0 - x:box.x1 - x]
        before = self.traffic.snapshot()
        self.framebuffer.write_pixels(self.state.draw_buffer, box, part, self.state.colour_mask, "draw_pixels_pixels")
        self.timing.pixel_write(box, sum(self.traffic.moved_since(before).values()))

    def _do_swap(self, cmd):
        self.framebuffer.swap()
        self.timing.end_frame(cmd.line)

    # --- accumulation
    def _do_accum(self, cmd):
        before = self.traffic.snapshot()
        self._accum_op(cmd)
        self.timing.accum_op(cmd["op"], self._box(), self.traffic.moved_since(before), cmd.line)

    def _do_accum_convolve(self, cmd):
        before = self.traffic.snapshot()
        box, fb = self._box(), self.framebuffer
        if box.pixels:
            # the box and a one-pixel border, each border pixel outside the window replaced by the
            # nearest window pixel (a replicated border)
            ys = np.clip(np.arange(box.y0 - 1, box.y1 + 1), 0, fb.height - 1)
            xs = np.clip(np.arange(box.x0 - 1, box.x1 + 1), 0, fb.width - 1)
            colour = fb.colour[self.state.read_buffer][np.ix_(ys, xs)]
            fb.traffic.read("colour", 9 * box.pixels * COLOUR_BYTES)  # each pixel's 3x3 neighbourhood
            self.accum.accumulate_convolved(box, colour, cmd["kernel"])
        self.timing.accum_op("convolve", box, self.traffic.moved_since(before), cmd.line)

    def _accum_op(self, cmd):
        op, value, box, st = cmd["op"], cmd["value"], self._box(), self.state
        acc = self.accum
        if box.pixels == 0:
            return
        if op == "clear":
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
