"""The command decoder: the GL state that a trace's commands set, and the table of its setters.

This is the host interface of the VGX as a GL library sees it: it keeps what the state commands set
(matrices and their stacks, the current colour and normal, lights and materials, the per-fragment
state, viewport, scissor, masks, clear values, draw and read buffer) and the vertices between begin
and end, and freezes what one draw call reads into a snapshot (DrawSnapshot) for the units. SETTERS
is the table of the state commands: each reads its command's arguments (already checked against
the trace format, archsim/core/trace.py) and changes the state; a value the GL refuses is a
ValueError, which the machine reports with the command's trace line. Matrix arithmetic is the
Geometry Engine's (float32, archsim/units/geometry_engine/transform.py), as on the VGX, where the
host sends matrix commands to the Geometry Engine.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass, field, replace
from typing import Callable

import numpy as np

from archsim.core.config import Config
from archsim.core.trace import Command
from archsim.memory.framebuffer import Box, Framebuffer
from archsim.units import geometry_engine as ge, texture
from archsim.units.image_engine import FragmentState
from archsim.units.poly_engine import coord_limit
from archsim.units.vertex_reorganizer import ReorganizerState

MATRIX_STACK_DEPTH = {"modelview": 32, "projection": 32, "texture": 10}  # Mesa's depths (OpenGL's minimums: 32, 2, 2)
MAX_VIEWPORT = 8192  # pixels; with poly_engine.coord_limit, what the raster arithmetic's headroom is proven for
# The commands allowed between begin and end (OpenGL 1.1 section 2.6.3, the subset the trace has).
BETWEEN_BEGIN_END = ("vertex", "color", "normal", "tex_coord", "material", "end")
TEXGEN_PLANES = {"s": (1.0, 0.0, 0.0, 0.0), "t": (0.0, 1.0, 0.0, 0.0), "r": (0.0,) * 4, "q": (0.0,) * 4}  # GL's initial


@dataclass
class TextureObject:
    """One texture object (glBindTexture's name): its images by level and its parameters, GL's initial
    values; `built` is the texture unit's Texture of the images, made when a draw call first needs it."""

    images: dict = field(default_factory=dict)  # level -> (base format, uint8 (h, w, components))
    sampler: texture.Sampler = field(default_factory=texture.Sampler)
    built: dict = field(default_factory=dict)  # mipmapped or not -> complete_texture's answer


@dataclass
class GLState:
    """What the commands have set; OpenGL 1.1's initial values."""

    viewport: tuple[int, int, int, int]
    scissor: tuple[int, int, int, int]
    draw_buffer: str
    read_buffer: str
    enabled: set = field(default_factory=set)
    colour_mask: tuple = (True, True, True, True)
    clear_colour: tuple = (0.0, 0.0, 0.0, 0.0)
    clear_depth: float = 1.0
    clear_stencil: int = 0
    clear_accum: tuple = (0.0, 0.0, 0.0, 0.0)
    depth_range: tuple = (0.0, 1.0)
    fragment: FragmentState = field(default_factory=FragmentState)
    shade_model: str = "smooth"
    cull_face: str = "back"
    front_face: str = "ccw"
    matrix_mode: str = "modelview"
    stacks: dict = field(default_factory=lambda: {m: [ge.identity()] for m in MATRIX_STACK_DEPTH})
    colour: tuple = (1.0, 1.0, 1.0, 1.0)
    normal: tuple = (0.0, 0.0, 1.0)
    texcoord: tuple = (0.0, 0.0, 0.0, 1.0)
    textures: dict = field(default_factory=lambda: {0: TextureObject()})  # name -> TextureObject
    bound_texture: int = 0
    tex_env: str = "modulate"
    tex_env_colour: tuple = (0.0, 0.0, 0.0, 0.0)
    texgen: dict = field(default_factory=lambda: dict.fromkeys("strq", "eye_linear"))  # coord -> mode
    texgen_planes: dict = field(default_factory=lambda: {(c, p): v for c, v in TEXGEN_PLANES.items()
                                                         for p in ("object", "eye")})
    lights: list = field(default_factory=lambda: [ge.Light.default(i) for i in range(8)])
    light_model: ge.LightModel = field(default_factory=ge.LightModel)
    materials: dict = field(default_factory=lambda: {"front": ge.Material(), "back": ge.Material()})
    colour_material: tuple = ("front_and_back", "ambient_and_diffuse")  # glColorMaterial's face and mode
    raster: tuple[int, int] | None = (0, 0)  # the raster position's window pixel; None: invalid
    primitive: str | None = None  # inside begin/end
    vertices: list = field(default_factory=list)  # (position, colour, normal, texcoord) between begin and end


@dataclass(frozen=True)
class Texturing:
    """What the texture unit reads in one draw call: the texture, how it is sampled, and the texture
    environment (GL 1.1 section 3.8.9)."""

    texture: texture.Texture
    sampler: texture.Sampler
    env_mode: str  # trace.TEXTURE_ENV_MODES
    env_colour: tuple  # (4,) floats in [0, 1]


def complete_texture(images: dict, mipmapped: bool) -> texture.Texture | None:
    """The texture unit's Texture of a texture object's images (level -> (base format, image)), or
    None when it is incomplete (GL 1.1 section 3.8.9): a level 0 image, and for a mipmap filter every
    level down to 1x1, each level's sides half the one's above (at least 1) and in the same format."""
    if 0 not in images:
        return None
    fmt, base = images[0]
    h, w = base.shape[:2]
    count = max(w, h).bit_length() if mipmapped else 1
    for i in range(count):
        if i not in images or images[i][0] != fmt or images[i][1].shape[:2] != (max(h >> i, 1), max(w >> i, 1)):
            return None
    return texture.Texture(tuple(texture.expand(images[i][1], fmt) for i in range(count)), fmt)


@dataclass(frozen=True)
class DrawSnapshot:
    """The state one draw call reads, frozen when it is made: per unit, and the scissor box and the
    colour buffers it draws into."""

    geometry: ge.GeometryState
    reorganizer: ReorganizerState
    fragment: FragmentState
    box: Box
    draw_buffers: tuple[str, ...]
    texturing: Texturing | None = None  # 2D texturing on, with a complete texture; else None


@dataclass(frozen=True)
class Setter:
    apply: Callable[[Decoder, Command], None]
    vertex_data: bool  # begin and vertex: part of the next draw call, not a command of their own


SETTERS: dict[str, Setter] = {}
# the setters that change only the current matrix stack (the modelview's, in modelview mode)
MATRIX_OPS = frozenset(("load_identity", "load_matrix", "mult_matrix", "push_matrix", "pop_matrix", "translate",
                        "rotate", "scale", "ortho", "frustum", "window", "subpixmap", "genwindow"))


def setter(*names: str, vertex_data: bool = False):
    def register(fn):
        for name in names:
            SETTERS[name] = Setter(fn, vertex_data)
        return fn
    return register


# what a short vertex, colour or texture coordinate lacks, as glVertex2/3, glColor3 and glTexCoord1/2/3
# give: z (r) = 0 and w (alpha, q) = 1
_PAD = (0.0, 0.0, 0.0, 1.0)


def _filled(given: np.ndarray | None, width: int, fill, n: int = 0) -> np.ndarray:
    """(rows, width) float64: the given array's columns first and `fill`'s entries after them (every
    column from fill when none is given, n rows). Two writes into one new array, a draw call's
    cheapest way (np.full and np.concatenate cost several times more on a few vertices)."""
    k = 0 if given is None else given.shape[1]
    out = np.empty((n if given is None else len(given), width))
    if k:
        out[:, :k] = given
    out[:, k:] = fill[k:]
    return out


class _Filled:
    """_filled's arrays, made once and shared read-only: for a read-only given array (the trace's
    arrays of an .npz member, shared by the commands that name it: a program drawing one shape many
    times) by that array, and for a fill alone by its values and rows. The cache holds each given
    array, so its id names it while it is kept; at most MAX entries or MAX_BYTES of arrays made, then
    it starts again."""

    MAX, MAX_BYTES = 4096, 64 << 20

    def __init__(self):
        self._kept: dict[tuple, tuple] = {}
        self._bytes = 0

    def __call__(self, given: np.ndarray | None, width: int, fill, n: int = 0) -> np.ndarray:
        if given is not None and given.flags.writeable:
            return _filled(given, width, fill, n)
        # (the whole fill in the key even where the given array's columns cover part of it: a key is
        # made per draw call, and slicing costs more than the few cache entries it would share)
        fill = fill if type(fill) is tuple else tuple(fill)
        key = (width, fill, n) if given is None else (width, fill, id(given), "array")  # (never alike)
        hit = self._kept.get(key)
        if hit is not None:
            return hit[1]
        out = _filled(given, width, fill, n)
        if len(self._kept) >= self.MAX or self._bytes + out.nbytes > self.MAX_BYTES:
            self._kept.clear()
            self._bytes = 0
        out.setflags(write=False)
        self._kept[key] = (given, out)
        self._bytes += out.nbytes
        return out


class Decoder:
    """The GL state of one window and its setters."""

    def __init__(self, config: Config, window: Box):
        self.config, self.window = config, window
        back = "back" if config.framebuffer.double_buffered else "front"
        w, h = window.x1, window.y1
        self.state = GLState(viewport=(0, 0, w, h), scissor=(0, 0, w, h), draw_buffer=back, read_buffer=back)
        self._snapshot: DrawSnapshot | None = None
        self._fills = _Filled()  # array_batch's padded and filled arrays
        # counts the changes to what a draw call's snapshot holds but for the modelview matrix, the
        # materials, the fragment state and lighting on or off (see _keeps_version): consecutive draw
        # calls of one version differ at most in those (Machine batches them)
        self.version = 0

    @property
    def inside(self) -> bool:
        """Between begin and end."""
        return self.state.primitive is not None

    def set(self, cmd: Command) -> bool:
        """Apply a state command; False if it is part of the next draw call rather than a command of
        its own (begin, vertex, and what is set between begin and end)."""
        s = SETTERS[cmd.name]
        inside = self.inside
        s.apply(self, cmd)
        self._snapshot = None
        if not self._keeps_version(cmd, s):
            self.version += 1
        return not (s.vertex_data or inside)

    def _keeps_version(self, cmd: Command, s: Setter) -> bool:
        """The command changed nothing a draw call's snapshot holds but the modelview, the materials
        and the fragment state: a matrix command in modelview mode, matrix_mode, begin and vertex, the
        current normal and texture coordinates, the current colour unless color_material makes it a
        material (a call's current colour and normal go into its vertex arrays, decoder.array_batch and
        end_primitive), a material, the per-fragment tests, writes and masks (FRAGMENT_COMMANDS,
        and the fragment capabilities' enable and disable), and lighting's enable and disable: each
        call of a batch carries its modelview, its materials, its fragment state and whether it is
        lit (Machine._step)."""
        name = cmd.name
        if name in MATRIX_OPS:
            return self.state.matrix_mode == "modelview"
        if name in ("enable", "disable"):
            return cmd["cap"] in _FRAGMENT_CAPS or cmd["cap"] == "lighting"
        return (s.vertex_data or name in ("matrix_mode", "normal", "tex_coord", "material") or name in FRAGMENT_COMMANDS
                or (name == "color" and "color_material" not in self.state.enabled))

    def box(self) -> Box:
        """The window, cut to the scissor box when the scissor test is on."""
        if "scissor_test" not in self.state.enabled:
            return self.window
        x, y, w, h = self.state.scissor
        return Box(x, y, x + w, y + h).clip(self.window)

    def snapshot(self) -> DrawSnapshot:
        """What a draw call reads of the state (kept until the state next changes)."""
        if self._snapshot is None:
            st, cfg = self.state, self.config
            lighting = None
            if "lighting" in st.enabled:
                lighting = ge.Lighting(tuple(light for light in st.lights if light.enabled), st.light_model,
                                       st.materials["front"], st.materials["back"], "normalize" in st.enabled,
                                       st.colour_material if "color_material" in st.enabled else None)
            geometry = ge.GeometryState(st.stacks["modelview"][-1], st.stacks["projection"][-1], lighting,
                                        st.shade_model == "flat", st.viewport, st.depth_range,
                                        cfg.geometry.subpixel_bits, cfg.framebuffer.depth_bits,
                                        cfg.geometry.colour_frac_bits, cfg.geometry.window_transform,
                                        self.window.y1, cfg.raster.interpolation == "llvmpipe",
                                        cfg.geometry.clipping)
            texturing = self.texturing()
            if texturing is not None:
                geometry = replace(geometry, texcoords=self.texcoord_state())
            self._snapshot = DrawSnapshot(geometry, ReorganizerState(st.front_face, "cull_face" in st.enabled,
                                                                     st.cull_face),
                                          st.fragment, self.box(), Framebuffer.targets(st.draw_buffer), texturing)
        return self._snapshot

    def texturing(self) -> Texturing | None:
        """What the texture unit reads in a draw call: the bound texture, its sampler and the
        environment, or None when 2D texturing is off or the texture is incomplete (GL 1.1 section
        3.8.9: texturing is then as if disabled)."""
        st = self.state
        if "texture_2d" not in st.enabled:
            return None
        obj = st.textures[st.bound_texture]
        mipmapped = "mipmap" in obj.sampler.min_filter
        if mipmapped not in obj.built:
            obj.built[mipmapped] = complete_texture(obj.images, mipmapped)
        tex = obj.built[mipmapped]
        return None if tex is None else Texturing(tex, obj.sampler, st.tex_env, st.tex_env_colour)

    def texcoord_state(self) -> ge.TexCoords:
        """What the Geometry Engine reads to make a vertex's texture coordinates: the modes of the
        coordinates generated (None for one that is not), the planes, the texture matrix."""
        st = self.state
        gen = tuple(st.texgen[c] if f"texture_gen_{c}" in st.enabled else None for c in "strq")
        planes = {p: np.array([st.texgen_planes[(c, p)] for c in "strq"], np.float32) for p in ("object", "eye")}
        return ge.TexCoords(gen, planes["object"], planes["eye"], st.stacks["texture"][-1], "normalize" in st.enabled)

    def end_primitive(self) -> ge.VertexBatch:
        """The vertices between begin and end as one batch (end)."""
        st = self.state
        prim, verts = st.primitive, st.vertices
        st.primitive, st.vertices = None, []
        n = len(verts)
        pos = np.array([v[0] for v in verts], np.float64).reshape(n, 4)
        col = np.array([v[1] for v in verts], np.float64).reshape(n, 4)
        nrm = np.array([v[2] for v in verts], np.float64).reshape(n, 3)
        tex = np.array([v[3] for v in verts], np.float64).reshape(n, 4) if "texture_2d" in st.enabled else None
        return ge.VertexBatch(prim, pos, col, nrm, texcoord=tex)

    def array_batch(self, cmd: Command) -> ge.VertexBatch:
        """The vertex arrays of draw_arrays or draw_elements as one batch; a missing colour or normal
        array takes the current colour or normal, 2 and 3 coordinates get z = 0 and w = 1."""
        arrays = cmd["arrays"]
        pos = arrays["vertex"]
        n = len(pos)
        if pos.shape[1] < 4:
            pos = self._fills(pos, 4, _PAD)  # z = 0, w = 1 as glVertex2/3 give
        col = arrays.get("color")
        if col is None:
            col = self._fills(None, 4, self.state.colour, n)
        elif col.shape[1] == 3:
            col = self._fills(col, 4, _PAD)
        nrm = arrays.get("normal")
        if nrm is None:
            nrm = self._fills(None, 3, self.state.normal, n)
        tex = None
        if "texture_2d" in self.state.enabled:  # (texturing's state changes end a batch: no mixed batches)
            tex = arrays.get("texcoord")
            if tex is None:
                tex = self._fills(None, 4, self.state.texcoord, n)
            elif tex.shape[1] < 4:  # t = r = 0, q = 1 as glTexCoord1/2/3 give
                tex = self._fills(tex, 4, _PAD)
        return ge.VertexBatch(cmd["primitive"], pos, col, nrm, cmd.args.get("indices"), texcoord=tex)

    def raster_target(self) -> tuple[Box, int, int]:
        """Where draw_raster_pixels writes: the box its pixels are cut to (empty when the raster
        position is invalid) and the image's lower left corner."""
        if self.state.raster is None:
            return Box(0, 0, 0, 0), 0, 0
        return self.box(), *self.state.raster

    # --- matrices (the Geometry Engine's matrix arithmetic, float32)
    def stack(self) -> list:
        return self.state.stacks[self.state.matrix_mode]

    def load(self, m: np.ndarray) -> None:
        self.stack()[-1] = m

    def mult(self, m: np.ndarray) -> None:
        # (a kernel: an overflow gives a non-finite matrix, which is reported when it is used)
        self.stack()[-1] = ge.mat_mul(self.stack()[-1], m)

    def set_fragment(self, **changes) -> None:
        self.change_fragment(tuple(changes.items()))

    def change_fragment(self, changes: tuple) -> None:
        """The fragment state with the changes ((field, value), ...) made."""
        # (the values are the trace's checked enums, integers and booleans, or tuples of them: keys)
        self.state.fragment = _replaced(self.state.fragment, changes)


@functools.lru_cache(maxsize=512)
def _replaced(state, changes: tuple, spelled: str = ""):
    """replace(state, **dict(changes)) of a frozen state value, kept per (state, changes): a trace sets
    the same fragment states and materials pass after pass (Figure 11: 860 enables, disables and tests,
    and 265 materials at 28 us each made anew, their checks and float32 roundings included). spelled,
    repr(changes) where a value is zero, keeps -0.0 and 0.0 apart, equal values that make different
    states (a zero keeps its sign through the float32 rounding); other equal values (1 and 1.0) make
    the same state, which the rounding to float32 sees to."""
    return replace(state, **dict(changes))


# ------------------------------------------------------------------------------------------- viewport, masks

def viewport_problem(config: Config, x: int, y: int, width: int, height: int) -> str | None:
    """Why this machine cannot render through the viewport (x, y, width, height), or None.

    A viewport larger than the framebuffer is legal (GL draws what falls in the window) and a zero
    size draws nothing; what is refused is the raster arithmetic's headroom (poly_engine HEADROOM):
    clipped vertices lie in the viewport's rectangle, which must stay inside |x|, |y| < 2**17
    subpixel units (2**20 with raster.interpolation "llvmpipe", which sets up no fixed-point plane),
    its sides below that, and within MAX_VIEWPORT pixels."""
    s = config.geometry.subpixel_bits
    limit = coord_limit(config.raster) >> s  # pixels
    if max(width, height) >= min(limit, MAX_VIEWPORT + 1):
        return (f"a {width}x{height} viewport is larger than this config's raster arithmetic allows: "
                f"{min(limit - 1, MAX_VIEWPORT)} pixels with geometry.subpixel_bits = {s} "
                f"(archsim/units/poly_engine.py HEADROOM)")
    if not all(-MAX_VIEWPORT <= v <= MAX_VIEWPORT for v in (x, y)) or not (
            -limit < x and x + width < limit and -limit < y and y + height < limit):
        return (f"the viewport ({x}, {y}, {width}, {height}) reaches past +-{limit} pixels, the raster "
                f"arithmetic's range with geometry.subpixel_bits = {s} (archsim/units/poly_engine.py HEADROOM)")
    return None


@setter("viewport")
def _viewport(d: Decoder, cmd):
    problem = viewport_problem(d.config, cmd["x"], cmd["y"], cmd["width"], cmd["height"])
    if problem:  # Machine checks every viewport before the run (this is for a decoder on its own)
        raise ValueError(problem)
    d.state.viewport = (cmd["x"], cmd["y"], cmd["width"], cmd["height"])


def _assign(name: str, attribute: str, *keys: str, clamp01: bool = False):
    """A setter that stores its arguments (one, or a tuple of several) in a GLState attribute; clamp01:
    each clamped to [0, 1] first, as glDepthRange and glClearDepth do."""
    def apply(d: Decoder, cmd):
        values = tuple(min(max(float(cmd[k]), 0.0), 1.0) if clamp01 else cmd[k] for k in keys)
        setattr(d.state, attribute, values[0] if len(keys) == 1 else values)
    setter(name)(apply)


_assign("scissor", "scissor", "x", "y", "width", "height")
_assign("depth_range", "depth_range", "near", "far", clamp01=True)
_assign("cull_face", "cull_face", "face")
_assign("front_face", "front_face", "winding")
_assign("shade_model", "shade_model", "mode")
_assign("matrix_mode", "matrix_mode", "mode")
_assign("clear_color", "clear_colour", "r", "g", "b", "a")
_assign("clear_depth", "clear_depth", "depth", clamp01=True)
_assign("clear_stencil", "clear_stencil", "value")
_assign("clear_accum", "clear_accum", "r", "g", "b", "a")
_assign("draw_buffer", "draw_buffer", "buffer")
_assign("read_buffer", "read_buffer", "buffer")
_assign("normal", "normal", "x", "y", "z")

# caps that are also per-fragment state
_FRAGMENT_CAPS = ("depth_test", "stencil_test", "blend")


@setter("color")
def _colour(d: Decoder, cmd):
    d.state.colour = (cmd["r"], cmd["g"], cmd["b"], cmd["a"])
    _track_colour(d)


@setter("enable", "disable")
def _enable(d: Decoder, cmd):
    cap, on = cmd["cap"], cmd.name == "enable"
    (d.state.enabled.add if on else d.state.enabled.discard)(cap)
    if cap == "color_material":
        _track_colour(d)
    elif cap in _FRAGMENT_CAPS:
        d.set_fragment(**{cap: on})
    elif cap.startswith("light") and cap != "lighting":
        i = int(cap[5:])
        d.state.lights[i] = replace(d.state.lights[i], enabled=on)


@setter("color_mask")
def _colour_mask(d: Decoder, cmd):
    d.state.colour_mask = (cmd["r"], cmd["g"], cmd["b"], cmd["a"])
    d.set_fragment(colour_mask=d.state.colour_mask)


def _fragment(name: str, **fields: str):
    """A setter of FragmentState fields (field=argument, or field=(arguments...) for a tuple)."""
    items = tuple(fields.items())

    def apply(d: Decoder, cmd):
        # (the changes made directly, with no keyword packing: a program may set its fragment state at
        # every draw call)
        args = cmd.args
        d.change_fragment(tuple((f, tuple(args[a] for a in arg) if type(arg) is tuple else args[arg])
                                for f, arg in items))
    setter(name)(apply)


# the setters of the fragment state alone (and enable, disable of _FRAGMENT_CAPS): Decoder._keeps_version
FRAGMENT_COMMANDS = frozenset(("depth_func", "depth_mask", "stencil_func", "stencil_op", "stencil_mask", "blend_func",
                               "color_mask"))
_fragment("depth_func", depth_func="func")
_fragment("depth_mask", depth_write="write")
_fragment("stencil_func", stencil_func="func", stencil_ref="ref", stencil_mask="mask")
_fragment("stencil_op", stencil_ops=("fail", "zfail", "zpass"))
_fragment("stencil_mask", stencil_writemask="mask")
_fragment("blend_func", blend_src="src", blend_dst="dst")


# ------------------------------------------------------------------------------------------- matrices

@setter("load_identity")
def _load_identity(d: Decoder, cmd):
    d.load(ge.identity())


@setter("load_matrix", "mult_matrix")
def _matrix(d: Decoder, cmd):
    m = np.array(cmd["m"], np.float32).reshape(4, 4).T.copy()  # OpenGL's column-major 16 numbers
    (d.load if cmd.name == "load_matrix" else d.mult)(m)


@setter("push_matrix")
def _push(d: Decoder, cmd):
    stack = d.stack()
    if len(stack) >= MATRIX_STACK_DEPTH[d.state.matrix_mode]:
        raise ValueError(f"the {d.state.matrix_mode} stack is full ({MATRIX_STACK_DEPTH[d.state.matrix_mode]} "
                         f"matrices)")
    stack.append(stack[-1].copy())


@setter("pop_matrix")
def _pop(d: Decoder, cmd):
    stack = d.stack()
    if len(stack) == 1:
        raise ValueError(f"the {d.state.matrix_mode} stack holds one matrix; nothing to pop")
    stack.pop()


@setter("translate")
def _translate(d: Decoder, cmd):
    d.mult(ge.translate_matrix(cmd["x"], cmd["y"], cmd["z"]))


@setter("rotate")
def _rotate(d: Decoder, cmd):
    d.mult(ge.rotate_matrix(cmd["angle"], cmd["x"], cmd["y"], cmd["z"]))


@setter("scale")
def _scale(d: Decoder, cmd):
    d.mult(ge.scale_matrix(cmd["x"], cmd["y"], cmd["z"]))


def _box_args(cmd) -> tuple:
    return (cmd["left"], cmd["right"], cmd["bottom"], cmd["top"], cmd["near"], cmd["far"])


@setter("ortho")
def _ortho(d: Decoder, cmd):
    d.mult(ge.ortho_matrix(*_box_args(cmd)))


@setter("frustum")
def _frustum(d: Decoder, cmd):
    d.mult(ge.frustum_matrix(*_box_args(cmd)))


@setter("window")
def _window(d: Decoder, cmd):
    d.load(ge.window_matrix(*_box_args(cmd)))


@setter("subpixmap")
def _subpixmap(d: Decoder, cmd):
    _, _, w, h = d.state.viewport
    d.load(ge.subpixmap_matrix(*_box_args(cmd), cmd["pixdx"], cmd["pixdy"], w, h))


@setter("genwindow")
def _genwindow(d: Decoder, cmd):
    _, _, w, h = d.state.viewport
    d.load(ge.genwindow_matrix(*_box_args(cmd), cmd["pixdx"], cmd["pixdy"], cmd["lensdx"], cmd["lensdy"],
                               cmd["focalplane"], w, h))


# ------------------------------------------------------------------------------------------- lighting

@setter("light")
def _light(d: Decoder, cmd):
    i, param, values = cmd["index"], cmd["param"], cmd["values"]
    modelview = d.state.stacks["modelview"][-1]
    if param == "position":
        value = ge.eye_light_position(values, modelview)
    elif param == "spot_direction":
        value = ge.eye_spot_direction(values, modelview)
    elif len(values) == 1:
        value = values[0]
    else:
        value = tuple(values)
    if param == "spot_cutoff" and not (0.0 <= value <= 90.0 or value == 180.0):
        raise ValueError(f"spot_cutoff must be in [0, 90] or 180, got {value}")
    if param == "spot_exponent" and not 0.0 <= value <= 128.0:
        raise ValueError(f"spot_exponent must be in [0, 128], got {value}")
    d.state.lights[i] = replace(d.state.lights[i], **{param: value})


@setter("light_model")
def _light_model(d: Decoder, cmd):
    param, values = cmd["param"], cmd["values"]
    value = tuple(values) if param == "ambient" else bool(values[0])
    d.state.light_model = replace(d.state.light_model, **{param: value})


def set_material(d: Decoder, face: str, param: str, values: tuple) -> None:
    """Set a material parameter (trace.MATERIAL_PARAMS) of one face or both."""
    v = values[0] if param == "shininess" else tuple(values)
    changes = (("ambient", v), ("diffuse", v)) if param == "ambient_and_diffuse" else ((param, v),)
    # (spelled out only where a value is zero, whose sign makes another material: repr costs a material
    # command a third of its time)
    spelled = repr(changes) if 0 in values else ""
    for side in ("front", "back") if face == "front_and_back" else (face,):
        d.state.materials[side] = _replaced(d.state.materials[side], changes, spelled)


@setter("material")
def _material(d: Decoder, cmd):
    if cmd["param"] == "shininess" and not 0.0 <= cmd["values"][0] <= 128.0:
        raise ValueError(f"shininess must be in [0, 128], got {cmd['values'][0]}")
    set_material(d, cmd["face"], cmd["param"], cmd["values"])


def _track_colour(d: Decoder) -> None:
    """With color_material enabled the material parameters it names take the current colour (GL 1.1
    section 2.13.3): when the colour is set and when color_material is enabled."""
    if "color_material" in d.state.enabled:
        set_material(d, *d.state.colour_material, d.state.colour)


@setter("color_material")
def _colour_material(d: Decoder, cmd):
    d.state.colour_material = (cmd["face"], cmd["mode"])
    _track_colour(d)


@setter("raster_pos")
def _raster_pos(d: Decoder, cmd):
    d.state.raster = ge.raster_position((cmd["x"], cmd["y"], cmd["z"], cmd["w"]), d.state.stacks["modelview"][-1],
                                        d.state.stacks["projection"][-1], d.state.viewport, d.state.depth_range)


# ------------------------------------------------------------------------------------------- begin/end

@setter("begin", vertex_data=True)
def _begin(d: Decoder, cmd):
    d.state.primitive, d.state.vertices = cmd["primitive"], []


@setter("vertex", vertex_data=True)
def _vertex(d: Decoder, cmd):
    if d.state.primitive is None:
        raise ValueError("a vertex outside begin/end")
    d.state.vertices.append(((cmd["x"], cmd["y"], cmd["z"], cmd["w"]), d.state.colour, d.state.normal,
                             d.state.texcoord))


@setter("tex_coord")
def _tex_coord(d: Decoder, cmd):
    d.state.texcoord = (cmd["s"], cmd["t"], cmd["r"], cmd["q"])


# ------------------------------------------------------------------------------------------- texture

_COMPONENTS = {"rgba8": [0, 1, 2, 3], "rgb8": [0, 1, 2], "la8": [0, 3], "l8": [0]}  # of an expanded RGBA texel


def _bound(d: Decoder) -> TextureObject:
    return d.state.textures[d.state.bound_texture]


@setter("bind_texture")
def _bind_texture(d: Decoder, cmd):
    d.state.textures.setdefault(cmd["name"], TextureObject())
    d.state.bound_texture = cmd["name"]


@setter("tex_image_2d")
def _tex_image(d: Decoder, cmd):
    obj = _bound(d)
    obj.images[cmd["level"]] = (cmd["format"], cmd["image"])
    obj.built = {}


@setter("generate_mipmap")
def _generate_mipmap(d: Decoder, cmd):
    obj = _bound(d)
    if 0 not in obj.images:
        raise ValueError("the bound texture has no level 0 image to make its mipmaps from")
    fmt, image = obj.images[0]
    # the levels of the expanded RGBA image, each brought back to the format's components (the box
    # filter works on each component alone)
    levels = texture.generate_mipmaps(texture.expand(image, fmt))
    obj.images = {0: obj.images[0]} | {i: (fmt, level[:, :, _COMPONENTS[fmt]]) for i, level in enumerate(levels)
                                       if i > 0}
    obj.built = {}


@setter("tex_parameter")
def _tex_parameter(d: Decoder, cmd):
    obj = _bound(d)
    obj.sampler = replace(obj.sampler, **{cmd["param"]: cmd["value"]})


@setter("tex_border_color")
def _tex_border(d: Decoder, cmd):
    obj = _bound(d)
    # GL's floats clamped to [0, 1]; the fixed path's border is an 8-bit texel (to nearest), llvmpipe's
    # SoA path takes the floats themselves (texture.border_float32)
    bf = tuple(min(max(float(cmd[k]), 0.0), 1.0) for k in "rgba")
    obj.sampler = replace(obj.sampler, border=tuple(round(c * 255) for c in bf), border_float=bf)


_assign("tex_env", "tex_env", "mode")
_assign("tex_env_color", "tex_env_colour", "r", "g", "b", "a", clamp01=True)


@setter("tex_gen")
def _tex_gen(d: Decoder, cmd):
    d.state.texgen[cmd["coord"]] = cmd["mode"]


@setter("tex_gen_plane")
def _tex_gen_plane(d: Decoder, cmd):
    plane = np.array(cmd["values"], np.float32)
    if cmd["plane"] == "eye":  # GL 1.1 section 2.10.4: (p1 p2 p3 p4) M^-1 with M the modelview when it is set
        plane = ge.eye_plane(plane, d.state.stacks["modelview"][-1])
    d.state.texgen_planes[(cmd["coord"], cmd["plane"])] = tuple(float(v) for v in plane)
