"""Trace format v1: what the host sends the VGX, as JSON Lines.

Line 1 is a header object: {"format": "archsim-trace", "version": 1, "window": [width, height]}, with
optional "arrays" (an .npz file beside the trace holding bulk arrays), "description" and "meta". Every
later line is one command: a JSON array whose first element is the command name and whose other
elements are its arguments in order, e.g. ["viewport", 0, 0, 256, 256] or ["accum", "accumulate", 0.25].

The vocabulary is OpenGL-1.x-like, plus the paper's window/subpixmap/genwindow (appendices A and B).
COMMANDS below is the one declaration of every command: the reader checks traces against it, the
writer checks what generators write against it, and traces/README.md is generated from it.

Bulk arrays are either inline, {"data": [[...], ...]}, or in the header's .npz, {"npz": "name"}. The
.npz is read with allow_pickle=False, so a trace can never execute code. NaN and infinities are
rejected everywhere. Every error names file:line:command and what was expected.
"""

from __future__ import annotations

import hashlib
import json
import math
import re
import zipfile
import zlib
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from archsim.core.errors import TraceError, read_user_file
from archsim.core.outputs import write_together

FORMAT = "archsim-trace"
VERSION = 1

# Limits of what a trace may hold; anything past one is a TraceError naming the line and the limit.
MAX_MAGNITUDE = 1e30  # the largest |number| a command argument or a float array element may be (float32: 3.4e38)
MAX_INTEGER = 2**31 - 1  # the largest |integer| argument (a pixel coordinate or size)
MAX_NESTING = 64  # the deepest nesting of JSON arrays and objects on one line
MAX_VERTICES = 2**24  # vertices in one draw call's arrays
MAX_INDICES = 2**26  # indices of one draw_elements
MAX_NPZ_MEMBER_BYTES = 2**28  # one array of the .npz, inflated (256 MiB: an RGBA8 image of the largest window)
MAX_NPZ_TOTAL_BYTES = 2**30  # all arrays of the .npz together, inflated (1 GiB)
LIMITS = {"MAX_MAGNITUDE": (MAX_MAGNITUDE, "the largest magnitude of a number argument or float array element"),
          "MAX_INTEGER": (MAX_INTEGER, "the largest magnitude of an integer argument"),
          "MAX_NESTING": (MAX_NESTING, "the deepest nesting of JSON arrays and objects on one line"),
          "MAX_VERTICES": (MAX_VERTICES, "vertices of one draw call's arrays"),
          "MAX_INDICES": (MAX_INDICES, "indices of one draw_elements"),
          "MAX_NPZ_MEMBER_BYTES": (MAX_NPZ_MEMBER_BYTES, "bytes of one .npz array, inflated"),
          "MAX_NPZ_TOTAL_BYTES": (MAX_NPZ_TOTAL_BYTES, "bytes of all .npz arrays together, inflated")}

PRIMITIVES = ("triangles", "triangle_strip", "triangle_fan", "quads", "quad_strip", "polygon")
CAPS = ("depth_test", "stencil_test", "blend", "cull_face", "lighting", "normalize", "scissor_test",
        *(f"light{i}" for i in range(8)), "color_material", "texture_2d",
        "texture_gen_s", "texture_gen_t", "texture_gen_r", "texture_gen_q")
COMPARE = ("never", "less", "equal", "lequal", "greater", "notequal", "gequal", "always")
STENCIL_OPS = ("keep", "zero", "replace", "incr", "decr", "invert")
BLEND_FACTORS = ("zero", "one", "src_color", "one_minus_src_color", "dst_color", "one_minus_dst_color",
                 "src_alpha", "one_minus_src_alpha", "dst_alpha", "one_minus_dst_alpha", "src_alpha_saturate")
FACES = ("front", "back", "front_and_back")
BUFFERS = ("color", "depth", "stencil", "accum")
ACCUM_OPS = ("clear", "accumulate", "clear_accumulate", "load", "add", "mult", "return")
LIGHT_PARAMS = {"ambient": 4, "diffuse": 4, "specular": 4, "position": 4, "spot_direction": 3,
                "spot_exponent": 1, "spot_cutoff": 1, "constant_attenuation": 1, "linear_attenuation": 1,
                "quadratic_attenuation": 1}
LIGHT_MODEL_PARAMS = {"ambient": 4, "local_viewer": 1, "two_side": 1}
COLOR_MATERIAL_MODES = ("emission", "ambient", "diffuse", "specular", "ambient_and_diffuse")
# Texturing (GL 1.1 sections 3.8 and 2.10.4); archsim/units/texture.py models the lookup.
TEXTURE_FORMATS = {"rgba8": 4, "rgb8": 3, "la8": 2, "l8": 1}  # base format -> components in the image
TEXTURE_FILTERS = ("nearest", "linear", "nearest_mipmap_nearest", "linear_mipmap_nearest", "nearest_mipmap_linear",
                   "linear_mipmap_linear")
TEXTURE_WRAPS = ("repeat", "clamp", "clamp_to_edge")
TEXTURE_PARAMS = {"min_filter": TEXTURE_FILTERS, "mag_filter": TEXTURE_FILTERS[:2], "wrap_s": TEXTURE_WRAPS,
                  "wrap_t": TEXTURE_WRAPS}
TEXTURE_ENV_MODES = ("modulate", "decal", "replace", "blend")
TEXGEN_COORDS = ("s", "t", "r", "q")
TEXGEN_MODES = ("sphere_map", "object_linear", "eye_linear")
MAX_TEXTURE_LEVEL = 15  # levels 0..15: a side of up to 2**15 texels (each config's texture.max_size limits it)
MATERIAL_PARAMS = {"ambient": 4, "diffuse": 4, "specular": 4, "emission": 4, "shininess": 1,
                   "ambient_and_diffuse": 4}


@dataclass(frozen=True)
class Arg:
    """One argument of a command.

    kind: int, float, bool, enum, enums (a list of enum values), floats (a list of `count` numbers,
    or as many as the previous argument's table says), image (uint8 array h x w x 3|4),
    indices (integer array), arrays (an object of named vertex arrays), texture (uint8 array h x w or
    h x w x components, power-of-two sides).
    """

    name: str
    kind: str
    doc: str
    choices: tuple = ()
    min: float | None = None
    max: float | None = None
    count: int | None = None
    optional: bool = False
    default: object = None


@dataclass(frozen=True)
class CommandSpec:
    name: str
    group: str
    doc: str
    args: tuple[Arg, ...] = ()
    table: dict | None = None  # for light/material: param name -> number of values

    @property
    def arity(self) -> tuple[int, int]:
        return sum(not a.optional for a in self.args), len(self.args)


def _f(name, doc, **kw):
    return Arg(name, "float", doc, **kw)


def _i(name, doc, **kw):
    return Arg(name, "int", doc, **kw)


def _e(name, choices, doc, **kw):
    return Arg(name, "enum", doc, choices=tuple(choices), **kw)


_BOX = (_f("left", "left edge of the view volume (at the near plane for perspective)"), _f("right", "right edge"),
        _f("bottom", "bottom edge"), _f("top", "top edge"),
        _f("near", "near plane distance (> 0 for perspective projections)"),
        _f("far", "far plane distance (> 0 for perspective projections, != near)"))
_ARRAYS_DOC = ('object of vertex arrays: "vertex" (n x 2..4, required), "color" (n x 3..4, 0..1), '
               '"normal" (n x 3), "texcoord" (n x 1..4: s, t, r, q; missing ones t = r = 0, q = 1), each '
               'inline or in the .npz')

_SPECS = [
    # --- window and viewport
    CommandSpec("viewport", "viewport", "Map normalised device x, y to window pixels (glViewport).",
                (_i("x", "left pixel"), _i("y", "bottom pixel"), _i("width", "pixels (0 draws nothing)", min=0),
                 _i("height", "pixels (0 draws nothing)", min=0))),
    CommandSpec("scissor", "viewport", "The scissor box; with scissor_test enabled, clears, draws and "
                "accumulation ops touch only pixels inside it (glScissor).",
                (_i("x", "left pixel"), _i("y", "bottom pixel"), _i("width", "pixels", min=0),
                 _i("height", "pixels", min=0))),
    CommandSpec("depth_range", "viewport", "Map normalised device z to window z (glDepthRange; both clamped to 0..1).",
                (_f("near", "window z of the near plane"), _f("far", "window z of the far plane"))),
    # --- matrices
    CommandSpec("matrix_mode", "matrix", "Select the matrix stack that later matrix commands change.",
                (_e("mode", ("modelview", "projection", "texture"), "which stack"),)),
    CommandSpec("load_identity", "matrix", "Replace the current matrix by the identity."),
    CommandSpec("load_matrix", "matrix", "Replace the current matrix (16 numbers, column-major as glLoadMatrixf).",
                (Arg("m", "floats", "the 16 elements, column-major", count=16),)),
    CommandSpec("mult_matrix", "matrix", "Post-multiply the current matrix (16 numbers, column-major).",
                (Arg("m", "floats", "the 16 elements, column-major", count=16),)),
    CommandSpec("push_matrix", "matrix", "Push a copy of the current matrix."),
    CommandSpec("pop_matrix", "matrix", "Pop the current matrix stack."),
    CommandSpec("translate", "matrix", "Post-multiply by a translation (glTranslatef).",
                (_f("x", "offset"), _f("y", "offset"), _f("z", "offset"))),
    CommandSpec("rotate", "matrix", "Post-multiply by a rotation of `angle` degrees about (x, y, z) (glRotatef).",
                (_f("angle", "degrees"), _f("x", "axis"), _f("y", "axis"), _f("z", "axis"))),
    CommandSpec("scale", "matrix", "Post-multiply by a scale (glScalef).",
                (_f("x", "factor"), _f("y", "factor"), _f("z", "factor"))),
    CommandSpec("ortho", "matrix", "Post-multiply by a parallel projection (glOrtho).", _BOX),
    CommandSpec("frustum", "matrix", "Post-multiply by a perspective projection (glFrustum).", _BOX),
    CommandSpec("window", "matrix", "The paper's appendix A: LOAD the perspective projection of the frustum.",
                _BOX),
    CommandSpec("subpixmap", "matrix", "The paper's appendix A: window() shifted by a sub-pixel offset "
                "(pixdx, pixdy) in pixels of the current viewport.",
                _BOX + (_f("pixdx", "sub-pixel x offset, pixels"), _f("pixdy", "sub-pixel y offset, pixels"))),
    CommandSpec("genwindow", "matrix", "The paper's appendix B: subpixmap() plus a lens offset (lensdx, "
                "lensdy) sheared about the focal plane; then translate(-lensdx, -lensdy, 0).",
                _BOX + (_f("pixdx", "sub-pixel x offset, pixels"), _f("pixdy", "sub-pixel y offset, pixels"),
                        _f("lensdx", "lens x offset, eye units"), _f("lensdy", "lens y offset, eye units"),
                        _f("focalplane", "distance of the plane in focus, eye units", min=0.0))),
    # --- geometry
    CommandSpec("begin", "geometry", "Start a primitive; vertices follow until end (glBegin).",
                (_e("primitive", PRIMITIVES, "how the vertices are grouped"),)),
    CommandSpec("end", "geometry", "Finish the primitive started by begin (glEnd)."),
    CommandSpec("vertex", "geometry", "A vertex with the current colour, normal and texture coordinates "
                "(glVertex2/3/4f).",
                (_f("x", "object x"), _f("y", "object y"), _f("z", "object z", optional=True, default=0.0),
                 _f("w", "object w", optional=True, default=1.0))),
    CommandSpec("color", "geometry", "Set the current colour (glColor3/4f; components 0..1).",
                (_f("r", "red"), _f("g", "green"), _f("b", "blue"), _f("a", "alpha", optional=True, default=1.0))),
    CommandSpec("normal", "geometry", "Set the current normal (glNormal3f).",
                (_f("x", "normal x"), _f("y", "normal y"), _f("z", "normal z"))),
    CommandSpec("tex_coord", "geometry", "Set the current texture coordinates (glTexCoord1/2/3/4f).",
                (_f("s", "s"), _f("t", "t", optional=True, default=0.0), _f("r", "r", optional=True, default=0.0),
                 _f("q", "q", optional=True, default=1.0))),
    CommandSpec("draw_arrays", "geometry", "Draw vertex arrays in order (glDrawArrays).",
                (_e("primitive", PRIMITIVES, "how the vertices are grouped"), Arg("arrays", "arrays", _ARRAYS_DOC))),
    CommandSpec("draw_elements", "geometry", "Draw vertex arrays through an index array (glDrawElements).",
                (_e("primitive", PRIMITIVES, "how the vertices are grouped"),
                 Arg("indices", "indices", "integer array of vertex indices"), Arg("arrays", "arrays", _ARRAYS_DOC))),
    # --- lighting and shading
    CommandSpec("shade_model", "lighting", "Flat (provoking vertex colour) or smooth (Gouraud) shading.",
                (_e("mode", ("flat", "smooth"), "shading"),)),
    CommandSpec("light", "lighting", "Set a parameter of light `index` (glLightfv); the number of values "
                "is the parameter's: " + ", ".join(f"{k} {n}" for k, n in LIGHT_PARAMS.items()) + ".",
                (_i("index", "light number", min=0, max=7), _e("param", LIGHT_PARAMS, "parameter"),
                 Arg("values", "floats", "the parameter's values")), table=LIGHT_PARAMS),
    CommandSpec("light_model", "lighting", "Set a light-model parameter (glLightModelfv): "
                + ", ".join(f"{k} {n}" for k, n in LIGHT_MODEL_PARAMS.items()) + " values.",
                (_e("param", LIGHT_MODEL_PARAMS, "parameter"), Arg("values", "floats", "the parameter's values")),
                table=LIGHT_MODEL_PARAMS),
    CommandSpec("material", "lighting", "Set a material parameter (glMaterialfv): "
                + ", ".join(f"{k} {n}" for k, n in MATERIAL_PARAMS.items()) + " values.",
                (_e("face", FACES, "which faces"), _e("param", MATERIAL_PARAMS, "parameter"),
                 Arg("values", "floats", "the parameter's values")), table=MATERIAL_PARAMS),
    CommandSpec("color_material", "lighting", "Which material parameters follow the current colour while "
                "color_material is enabled (glColorMaterial; initially front_and_back, ambient_and_diffuse): each "
                "vertex is lit with its own colour as those parameters, and the current colour is copied into "
                "them whenever it is set and when color_material is enabled.",
                (_e("face", FACES, "which faces' materials"),
                 _e("mode", COLOR_MATERIAL_MODES, "which parameters"))),
    # --- texture
    CommandSpec("bind_texture", "texture", "Make texture object `name` the one that the texture commands set and "
                "2D texturing reads (glBindTexture(GL_TEXTURE_2D)); 0 is the default texture, and a new name "
                "starts with GL's initial state.",
                (_i("name", "texture object", min=0),)),
    CommandSpec("tex_image_2d", "texture", "Give the bound texture's mipmap level `level` an image "
                "(glTexImage2D, border 0): components by format (" + ", ".join(
                    f"{k} {n}" for k, n in TEXTURE_FORMATS.items()) + "), rows from t = 0 up, sides powers of two. "
                "Mipmap filters need every level from 0 down to 1x1, each half the one before (or "
                "generate_mipmap); a texture without them is incomplete and texturing is then off.",
                (_i("level", "mipmap level (0 the base)", min=0, max=MAX_TEXTURE_LEVEL),
                 _e("format", TEXTURE_FORMATS, "base format of the image"),
                 Arg("image", "texture", "uint8 array height x width (x components), rows bottom to top"))),
    CommandSpec("generate_mipmap", "texture", "Make every level of the bound texture below its base level from the "
                "base level (glGenerateMipmap; what gluBuild2DMipmaps asks of the GL): each level a 2x2 box filter "
                "of the one above (archsim/units/texture.py names the rounding)."),
    CommandSpec("tex_parameter", "texture", "Set a parameter of the bound texture (glTexParameteri): "
                + "; ".join(f"{k} one of {', '.join(v)}" for k, v in TEXTURE_PARAMS.items())
                + ". Initially min_filter nearest_mipmap_linear, mag_filter linear, wrap repeat.",
                (_e("param", TEXTURE_PARAMS, "parameter"),
                 _e("value", dict.fromkeys(TEXTURE_FILTERS + TEXTURE_WRAPS), "value"))),
    CommandSpec("tex_border_color", "texture", "The bound texture's border colour, which wrap clamp blends in at the "
                "edges (glTexParameterfv(GL_TEXTURE_BORDER_COLOR); clamped to 0..1; initially 0, 0, 0, 0).",
                (_f("r", "red"), _f("g", "green"), _f("b", "blue"), _f("a", "alpha"))),
    CommandSpec("tex_env", "texture", "How a texel combines with the fragment's colour (glTexEnvi("
                "GL_TEXTURE_ENV_MODE), GL 1.1 table 3.18; initially modulate).",
                (_e("mode", TEXTURE_ENV_MODES, "function"),)),
    CommandSpec("tex_env_color", "texture", "The colour that tex_env blend uses (GL_TEXTURE_ENV_COLOR; clamped to "
                "0..1; initially 0, 0, 0, 0).",
                (_f("r", "red"), _f("g", "green"), _f("b", "blue"), _f("a", "alpha"))),
    CommandSpec("tex_gen", "texture", "How texture coordinate `coord` is generated while texture_gen_<coord> is "
                "enabled (glTexGeni): object_linear (the plane's dot product with the object vertex), eye_linear "
                "(with the eye vertex), sphere_map (for environment mapping; s and t only). Initially "
                "eye_linear.",
                (_e("coord", TEXGEN_COORDS, "coordinate"), _e("mode", TEXGEN_MODES, "generation"))),
    CommandSpec("tex_gen_plane", "texture", "The object or eye plane of coordinate `coord` (glTexGenfv "
                "GL_OBJECT_PLANE, GL_EYE_PLANE: an eye plane is multiplied by the inverse of the modelview "
                "matrix when it is set). Initially s (1, 0, 0, 0), t (0, 1, 0, 0), r and q 0.",
                (_e("coord", TEXGEN_COORDS, "coordinate"), _e("plane", ("object", "eye"), "which plane"),
                 Arg("values", "floats", "the plane's 4 coefficients", count=4))),
    # --- per-fragment state
    CommandSpec("enable", "state", "Enable a capability (glEnable).", (_e("cap", CAPS, "capability"),)),
    CommandSpec("disable", "state", "Disable a capability (glDisable).", (_e("cap", CAPS, "capability"),)),
    CommandSpec("cull_face", "state", "Which faces culling removes (glCullFace).", (_e("face", FACES, "faces"),)),
    CommandSpec("front_face", "state", "Which winding is front-facing (glFrontFace).",
                (_e("winding", ("ccw", "cw"), "winding of front faces in window coordinates"),)),
    CommandSpec("depth_func", "state", "The depth comparison (glDepthFunc).", (_e("func", COMPARE, "comparison"),)),
    CommandSpec("depth_mask", "state", "Enable or disable depth writes (glDepthMask).",
                (Arg("write", "bool", "true: passing fragments write z"),)),
    CommandSpec("stencil_func", "state", "The stencil test (glStencilFunc).",
                (_e("func", COMPARE, "comparison"), _i("ref", "reference value", min=0, max=255),
                 _i("mask", "bits compared", min=0, max=255))),
    CommandSpec("stencil_op", "state", "Stencil updates on stencil fail, depth fail, depth pass (glStencilOp).",
                (_e("fail", STENCIL_OPS, "stencil test fails"), _e("zfail", STENCIL_OPS, "depth test fails"),
                 _e("zpass", STENCIL_OPS, "both pass"))),
    CommandSpec("stencil_mask", "state", "Stencil planes that may be written (glStencilMask).",
                (_i("mask", "bit mask", min=0, max=255),)),
    CommandSpec("blend_func", "state", "Source and destination blend factors (glBlendFunc).",
                (_e("src", BLEND_FACTORS, "source factor"), _e("dst", BLEND_FACTORS, "destination factor"))),
    CommandSpec("color_mask", "state", "Colour components that may be written (glColorMask).",
                (Arg("r", "bool", "red"), Arg("g", "bool", "green"), Arg("b", "bool", "blue"),
                 Arg("a", "bool", "alpha"))),
    # --- framebuffer
    CommandSpec("clear_color", "framebuffer", "Colour that clear writes (glClearColor; clamped to 0..1).",
                (_f("r", "red"), _f("g", "green"), _f("b", "blue"), _f("a", "alpha"))),
    CommandSpec("clear_depth", "framebuffer", "Depth that clear writes (glClearDepth; clamped to 0..1).",
                (_f("depth", "window z"),)),
    CommandSpec("clear_stencil", "framebuffer", "Stencil value that clear writes (glClearStencil).",
                (_i("value", "stencil value", min=0, max=255),)),
    CommandSpec("clear_accum", "framebuffer", "Value that clearing the accumulation buffer writes "
                "(glClearAccum; clamped to -1..1).",
                (_f("r", "red"), _f("g", "green"), _f("b", "blue"), _f("a", "alpha"))),
    CommandSpec("clear", "framebuffer", "Clear any subset of the buffers (glClear) inside the scissor box.",
                (Arg("buffers", "enums", "non-empty list of buffers to clear", choices=BUFFERS),)),
    CommandSpec("draw_buffer", "framebuffer", "Colour buffer that drawing, draw_pixels and RETURN write.",
                (_e("buffer", ("front", "back", "front_and_back"), "buffer"),)),
    CommandSpec("read_buffer", "framebuffer", "Colour buffer that ACCUMULATE and LOAD read.",
                (_e("buffer", ("front", "back"), "buffer"),)),
    CommandSpec("draw_pixels", "framebuffer", "Write an RGBA image with its lower left corner at window "
                "pixel (x, y), through the colour write mask (glWindowPos + glDrawPixels).",
                (_i("x", "window x of the image's left column"), _i("y", "window y of the image's bottom row"),
                 Arg("image", "image", "uint8 array, rows bottom to top, height x width x 3 or 4"))),
    CommandSpec("raster_pos", "framebuffer", "Set the current raster position (glRasterPos): the object point "
                "(x, y, z, w) through the modelview and projection matrices and the viewport, in the Geometry "
                "Engine's float32, to the nearest window pixel (ties to even); a point outside the view volume "
                "makes the raster position invalid. Initially pixel (0, 0), valid.",
                (_f("x", "object x"), _f("y", "object y"), _f("z", "object z", optional=True, default=0.0),
                 _f("w", "object w", optional=True, default=1.0))),
    CommandSpec("draw_raster_pixels", "framebuffer", "Write an RGBA image with its lower left corner at the "
                "current raster position, through the colour write mask (glDrawPixels after glRasterPos); "
                "nothing when the raster position is invalid.",
                (Arg("image", "image", "uint8 array, rows bottom to top, height x width x 3 or 4"),)),
    CommandSpec("accum", "accumulation", "An accumulation-buffer operation on the pixels of the scissor box "
                "(the whole window without scissor_test): clear (all components to value), accumulate "
                "(add the read buffer times weight value), clear_accumulate (clear to zero, then accumulate), "
                "load (replace by the read buffer times value), add (add value), mult (multiply by value), "
                "return (write the buffer times value, clamped to the colour range, to the draw buffer).",
                (_e("op", ACCUM_OPS, "operation"), _f("value", "weight, value or scale"))),
    CommandSpec("accum_convolve", "accumulation", "ACCUMULATE the read buffer convolved by a 3x3 kernel (section "
                "3.4's third way): acc(x, y) += sum over i, j in 0..2 of kernel[3 j + i] * colour(x + i - 1, "
                "y + j - 1), on the pixels of the scissor box; rows of the kernel from the bottom (y - 1) up, "
                "columns from the left; a neighbour outside the window reads as the nearest window pixel.",
                (Arg("kernel", "floats", "the 9 weights, row by row from the bottom row", count=9),)),
    CommandSpec("resolve", "framebuffer", "A multisample framebuffer (raster.samples > 1): box-filter the samples "
                "of the scissor box's pixels (the whole window without scissor_test) into the draw buffer(s): each "
                "component the sum of the pixel's sample values over the sample count, rounded by "
                "raster.resolve_rounding. Every swap resolves the whole window first, into the buffer about to be "
                "shown. With one sample per pixel the colour buffers hold the pixels already, and resolve does "
                "nothing (it costs a command's time)."),
    CommandSpec("swap", "framebuffer", "End a frame: swap front and back colour buffers; the new front "
                "buffer is written as frame-NNNN.png (with a multisample framebuffer, after resolving the "
                "window into the back buffer, or the front one if single-buffered)."),
]

COMMANDS: dict[str, CommandSpec] = {s.name: s for s in _SPECS}


@dataclass(frozen=True)
class Command:
    """One decoded command: its name, its arguments by name, and its line in the trace."""

    name: str
    args: dict
    line: int

    def __getitem__(self, key):
        return self.args[key]


@dataclass
class Trace:
    path: str
    window: tuple[int, int]
    commands: list[Command]
    description: str = ""
    meta: dict = field(default_factory=dict)
    arrays_file: str | None = None

    def uses(self, *names: str) -> bool:
        return any(c.name in names for c in self.commands)


# ---------------------------------------------------------------------------------------- checking


def _reject_constant(name):
    raise ValueError(f"{name} is not a number archsim accepts")


_STRING = re.compile(r'"(?:[^"\\]|\\.)*"')


def _nesting(text: str) -> int:
    """The deepest nesting of [ and { in a JSON text, strings left out (checked before parsing: the
    parser recurses once per level); a line with few brackets gives their count, an upper bound."""
    opening = text.count("[") + text.count("{")
    if opening <= MAX_NESTING:
        return opening
    code = np.frombuffer(_STRING.sub("", text).encode("utf-8", "replace"), np.uint8)
    depth = deepest = 0
    for start in range(0, len(code), 1 << 20):  # in chunks: a long inline array costs little memory
        c = code[start:start + (1 << 20)]
        run = np.cumsum((c == ord("[")).astype(np.int32) + (c == ord("{")) - (c == ord("]")) - (c == ord("}"))) + depth
        if run.size:
            deepest, depth = max(deepest, int(run.max())), int(run[-1])
    return deepest


def _json_loads(text: str):
    """One line of JSON; ValueError (with why) for bad JSON, NaN or infinity, or nesting past MAX_NESTING."""
    depth = _nesting(text)
    if depth > MAX_NESTING:
        raise ValueError(f"nested {depth} deep, more than the {MAX_NESTING} levels a trace line may have")
    try:
        return json.loads(text, parse_constant=_reject_constant)
    except RecursionError:  # pragma: no cover - MAX_NESTING keeps the parser far from the recursion limit
        raise ValueError(f"nested more than the {MAX_NESTING} levels a trace line may have") from None


def _describe(value) -> str:
    s = json.dumps(value) if not isinstance(value, np.ndarray) else f"array{value.shape}"
    return s if len(s) <= 40 else s[:37] + "..."


class _ArrayStore:
    """Resolves {"npz": name} references against the .npz beside a trace.

    The .npz is opened as a zip file and each member read as .npy without pickle, so a trace can never
    execute code; sizes are checked before anything is inflated (MAX_NPZ_MEMBER_BYTES for one array,
    MAX_NPZ_TOTAL_BYTES for all), and every way the file can be damaged is a TraceError naming it."""

    # What reading a damaged zip or .npy raises (a bad CRC, bad deflate data, a truncated file, an
    # unsupported zip version, a bad .npy header).
    DAMAGED = (OSError, ValueError, EOFError, zipfile.BadZipFile, zlib.error, NotImplementedError, KeyError,
               TypeError, IndexError)

    def __init__(self, path: Path | None, shown: str):
        self.path, self.shown, self._zip, self._members = path, shown, None, {}
        self._cache: dict[str, np.ndarray] = {}
        # each member's checked and converted array by (name, what it was checked as): the commands
        # that refer to one member share one read-only array, checked once (a program's repeated
        # shapes: checking the many-small-draws benchmark's 24,000 array references one by one took
        # half of the 0.7 s its trace took to read)
        self.checked: dict[tuple[str, str], np.ndarray] = {}

    def close(self) -> None:
        if self._zip is not None:
            self._zip.close()
        self._zip, self._cache = None, {}

    def _open(self, where: str) -> None:
        try:
            self._zip = zipfile.ZipFile(self.path)
            infos = self._zip.infolist()
        except FileNotFoundError:
            raise TraceError(f"{where}: arrays file {self.shown} does not exist") from None
        except IsADirectoryError:
            raise TraceError(f"{where}: arrays file {self.shown} is a folder, not an .npz file") from None
        except self.DAMAGED as e:
            raise TraceError(f"{where}: arrays file {self.shown} is not a readable .npz: {e}") from None
        total = sum(i.file_size for i in infos)
        if total > MAX_NPZ_TOTAL_BYTES:
            raise TraceError(f"{where}: arrays file {self.shown} inflates to {total} bytes, more than "
                             f"MAX_NPZ_TOTAL_BYTES = {MAX_NPZ_TOTAL_BYTES}")
        self._members = {i.filename[:-4] if i.filename.endswith(".npy") else i.filename: i for i in infos}

    def get(self, name: str, where: str):
        if self.path is None:
            raise TraceError(f"{where}: refers to npz array '{name}' but the header names no \"arrays\" file")
        if name in self._cache:
            return self._cache[name]
        if self._zip is None:
            self._open(where)
        info = self._members.get(name)
        if info is None:
            raise TraceError(f"{where}: array '{name}' is not in {self.shown}")
        bad = f"{where}: array '{name}' in {self.shown}"
        if info.file_size > MAX_NPZ_MEMBER_BYTES:
            raise TraceError(f"{bad} inflates to {info.file_size} bytes, more than MAX_NPZ_MEMBER_BYTES = "
                             f"{MAX_NPZ_MEMBER_BYTES}")
        fmt = np.lib.format
        try:
            with self._zip.open(info) as f:
                version = fmt.read_magic(f)
                read_header = fmt.read_array_header_1_0 if version == (1, 0) else fmt.read_array_header_2_0
                shape, _, dtype = read_header(f)
                if dtype.hasobject:
                    raise TraceError(f"{bad} holds Python objects, which cannot be read without pickle")
                nbytes = math.prod(shape) * dtype.itemsize
                if nbytes > info.file_size:
                    raise TraceError(f"{bad} claims shape {shape} of {dtype} ({nbytes} bytes) but holds "
                                     f"{info.file_size} bytes")
            with self._zip.open(info) as f:
                arr = fmt.read_array(f, allow_pickle=False)
        except TraceError:
            raise
        except self.DAMAGED as e:
            raise TraceError(f"{bad} is not a readable .npy array: {e}") from None
        self._cache[name] = arr
        return arr


def _array_value(value, where: str, store: _ArrayStore, numeric: str) -> np.ndarray:
    """An inline {"data": ...} or {"npz": name} array, or an ndarray (from the writer). An npz member
    is checked once for each way it is read and then shared, read-only (_ArrayStore.checked)."""
    if isinstance(value, dict) and set(value) == {"npz"} and isinstance(value["npz"], str):
        key = (value["npz"], numeric)
        arr = store.checked.get(key)
        if arr is None:
            arr = _checked_array(store.get(value["npz"], where), where, numeric)  # (a converted copy)
            arr.setflags(write=False)
            store.checked[key] = arr
        return arr
    if isinstance(value, np.ndarray):
        arr = value
    elif isinstance(value, dict) and set(value) == {"data"}:
        try:
            arr = np.array(value["data"])
        except ValueError:
            raise TraceError(f"{where}: inline array data is ragged") from None
        if arr.size == 0 and numeric != "float":
            arr = arr.astype(np.int64)
    else:
        raise TraceError(f"{where}: expected an array, {{\"data\": [...]}} or {{\"npz\": \"name\"}}, "
                         f"got {_describe(value)}")
    return _checked_array(arr, where, numeric)


def _checked_array(arr: np.ndarray, where: str, numeric: str) -> np.ndarray:
    """arr checked and converted as `numeric` says (float, uint8, index)."""
    if numeric == "float":
        if arr.dtype.kind not in "fiu" or arr.dtype.kind == "b":
            raise TraceError(f"{where}: expected a numeric array, got dtype {arr.dtype}")
        arr = arr.astype(np.float64)
        if not np.all(np.isfinite(arr)):
            raise TraceError(f"{where}: array holds NaN or infinite values")
        if arr.size and np.abs(arr).max() > MAX_MAGNITUDE:
            raise TraceError(f"{where}: array holds a value of magnitude {np.abs(arr).max():.3g}, more than "
                             f"MAX_MAGNITUDE = {MAX_MAGNITUDE:g}")
    elif numeric == "uint8":
        if arr.dtype.kind not in "iu" or (arr.size and (arr.min() < 0 or arr.max() > 255)):
            raise TraceError(f"{where}: expected an array of integers 0..255 (uint8), got dtype {arr.dtype}"
                             + (f" with range {arr.min()}..{arr.max()}" if arr.size and arr.dtype.kind in "iuf" else ""))
        arr = arr.astype(np.uint8)
    elif numeric == "index":
        if arr.dtype.kind not in "iu" or (arr.size and arr.min() < 0):
            raise TraceError(f"{where}: expected an array of non-negative integers, got dtype {arr.dtype}")
        if arr.size and arr.max() >= MAX_VERTICES:  # checked before the cast: a uint64 past int64 would wrap
            raise TraceError(f"{where}: index {arr.max()} is past the largest a draw call may have "
                             f"(MAX_VERTICES = {MAX_VERTICES})")
        if arr.size > MAX_INDICES:
            raise TraceError(f"{where}: {arr.size} indices, more than MAX_INDICES = {MAX_INDICES}")
        arr = arr.astype(np.int64)
    return arr


def _check_arrays(value, where: str, store: _ArrayStore) -> dict:
    if not isinstance(value, dict):
        raise TraceError(f"{where}: expected {_ARRAYS_DOC}")
    allowed = {"vertex": (2, 4), "color": (3, 4), "normal": (3, 3), "texcoord": (1, 4)}
    unknown = set(value) - set(allowed)
    if unknown:
        raise TraceError(f"{where}: unknown vertex array '{sorted(unknown)[0]}'; expected vertex, color, normal, "
                         f"texcoord")
    if "vertex" not in value:
        raise TraceError(f"{where}: the \"vertex\" array is required")
    out, n = {}, None
    for key, (lo, hi) in allowed.items():
        if key not in value:
            continue
        arr = _array_value(value[key], f"{where}: {key}", store, "float")
        if arr.ndim != 2 or not lo <= arr.shape[1] <= hi:
            raise TraceError(f"{where}: {key}: expected shape (n, {lo}..{hi}), got {arr.shape}")
        if n is not None and arr.shape[0] != n:
            raise TraceError(f"{where}: {key}: has {arr.shape[0]} rows but vertex has {n}")
        if arr.shape[0] > MAX_VERTICES:
            raise TraceError(f"{where}: {key}: {arr.shape[0]} vertices, more than MAX_VERTICES = {MAX_VERTICES}")
        n = arr.shape[0]
        out[key] = arr
    return out


def _check_texture(value, where: str, store: _ArrayStore, components: int) -> np.ndarray:
    """A texture image: uint8 (height, width, components), or (height, width) for one component; sides
    powers of two of at most 2**MAX_TEXTURE_LEVEL."""
    img = _array_value(value, where, store, "uint8")
    if img.ndim == 2 and components == 1:
        img = img[:, :, None]
    if img.ndim != 3 or img.shape[2] != components:
        raise TraceError(f"{where}: expected an image of shape (height, width, {components}) for this format, "
                         f"got {img.shape}")
    for side in img.shape[:2]:
        if side < 1 or side & (side - 1) or side > 1 << MAX_TEXTURE_LEVEL:
            raise TraceError(f"{where}: image sides must be powers of two up to 2**{MAX_TEXTURE_LEVEL}, got "
                             f"{img.shape[1]}x{img.shape[0]}")
    return img


def _check_scalar(arg: Arg, value, where: str):
    if arg.kind == "int":
        if not isinstance(value, int) or isinstance(value, bool):
            raise TraceError(f"{where}: expected an integer, got {_describe(value)}")
        if abs(value) > MAX_INTEGER:
            raise TraceError(f"{where}: expected an integer of magnitude at most MAX_INTEGER = {MAX_INTEGER}, "
                             f"got {_describe(value)}")
    elif arg.kind == "float":
        if not isinstance(value, (int, float)) or isinstance(value, bool):
            raise TraceError(f"{where}: expected a number, got {_describe(value)}")
        if value != value or value in (float("inf"), float("-inf")):
            raise TraceError(f"{where}: expected a finite number, got {value}")
        if abs(value) > MAX_MAGNITUDE:
            raise TraceError(f"{where}: expected a number of magnitude at most MAX_MAGNITUDE = {MAX_MAGNITUDE:g}, "
                             f"got {_describe(value)}")
        value = float(value)
    elif arg.kind == "bool":
        if not isinstance(value, bool):
            raise TraceError(f"{where}: expected true or false, got {_describe(value)}")
    elif arg.kind == "enum":
        if value not in arg.choices:
            raise TraceError(f"{where}: expected one of {', '.join(arg.choices)}, got {_describe(value)}")
    if arg.min is not None and value < arg.min or arg.max is not None and value > arg.max:
        if arg.min is not None and arg.max is not None:
            wanted = f"in [{arg.min}, {arg.max}]"
        else:
            wanted = f">= {arg.min}" if arg.min is not None else f"<= {arg.max}"
        raise TraceError(f"{where}: expected a value {wanted}, got {value}")
    return value


def check_command(name, raw_args: list, line: int, where_file: str, store: _ArrayStore) -> Command:
    """Check one command's arguments against COMMANDS; returns the decoded Command."""
    if not isinstance(name, str):
        raise TraceError(f"{where_file}:{line}: expected a command name (string) first, got {_describe(name)}")
    spec = COMMANDS.get(name)
    if spec is None:
        import difflib
        close = difflib.get_close_matches(name, list(COMMANDS), n=1)
        hint = f" (did you mean '{close[0]}'?)" if close else ""
        raise TraceError(f"{where_file}:{line}: unknown command '{name}'{hint}")
    lo, hi = spec.arity
    if not lo <= len(raw_args) <= hi:
        want = str(lo) if lo == hi else f"{lo} to {hi}"
        names = " ".join(a.name if not a.optional else f"[{a.name}]" for a in spec.args)
        raise TraceError(f"{where_file}:{line}: {name}: expected {want} argument{'s' if hi != 1 else ''} "
                         f"({names or 'none'}), got {len(raw_args)}")
    args = {}
    for i, arg in enumerate(spec.args):
        where = f"{where_file}:{line}: {name}: argument {i + 1} ({arg.name})"
        if i >= len(raw_args):
            args[arg.name] = arg.default
            continue
        value = raw_args[i]
        if arg.kind in ("int", "float", "bool", "enum"):
            args[arg.name] = _check_scalar(arg, value, where)
        elif arg.kind == "floats":
            count = arg.count if arg.count is not None else spec.table[args[spec.args[i - 1].name]]
            if (not isinstance(value, list) or len(value) != count
                    or not all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in value)):
                raise TraceError(f"{where}: expected a list of {count} number{'s' if count > 1 else ''}, "
                                 f"got {_describe(value)}")
            if not all(abs(v) <= MAX_MAGNITUDE and math.isfinite(v) for v in value):
                raise TraceError(f"{where}: expected finite numbers of magnitude at most MAX_MAGNITUDE = "
                                 f"{MAX_MAGNITUDE:g}, got {_describe(value)}")
            floats = tuple(float(v) for v in value)
            args[arg.name] = floats
        elif arg.kind == "enums":
            if (not isinstance(value, list) or not value or not all(v in arg.choices for v in value)
                    or len(set(value)) != len(value)):
                raise TraceError(f"{where}: expected a non-empty list of distinct values from "
                                 f"{', '.join(arg.choices)}, got {_describe(value)}")
            args[arg.name] = tuple(value)
        elif arg.kind == "image":
            img = _array_value(value, where, store, "uint8")
            if img.ndim != 3 or img.shape[2] not in (3, 4) or img.shape[0] < 1 or img.shape[1] < 1:
                raise TraceError(f"{where}: expected an image of shape (height, width, 3 or 4), got {img.shape}")
            args[arg.name] = img
        elif arg.kind == "texture":
            args[arg.name] = _check_texture(value, where, store, TEXTURE_FORMATS[args["format"]])
        elif arg.kind == "indices":
            idx = _array_value(value, where, store, "index")
            if idx.ndim != 1:
                raise TraceError(f"{where}: expected a 1-D index array, got shape {idx.shape}")
            args[arg.name] = idx
        elif arg.kind == "arrays":
            args[arg.name] = _check_arrays(value, where, store)
        else:  # pragma: no cover - a COMMANDS declaration error
            raise AssertionError(arg.kind)
    if name == "tex_parameter" and args["value"] not in TEXTURE_PARAMS[args["param"]]:
        raise TraceError(f"{where_file}:{line}: tex_parameter: {args['param']} must be one of "
                         f"{', '.join(TEXTURE_PARAMS[args['param']])}, got {args['value']}")
    if name == "tex_gen" and args["mode"] == "sphere_map" and args["coord"] in ("r", "q"):
        raise TraceError(f"{where_file}:{line}: tex_gen: sphere_map generates s and t only, not {args['coord']}")
    if name == "draw_elements" and args["indices"].size and args["indices"].max() >= len(args["arrays"]["vertex"]):
        raise TraceError(f"{where_file}:{line}: draw_elements: index {int(args['indices'].max())} is past the "
                         f"last of {len(args['arrays']['vertex'])} vertices")
    return Command(name, args, line)


_HEADER_KEYS = ("format", "version", "window", "arrays", "description", "meta")


def _check_header(obj, shown: str):
    where = f"{shown}:1: header"
    if not isinstance(obj, dict):
        raise TraceError(f"{where}: expected a JSON object {{\"format\": \"{FORMAT}\", \"version\": {VERSION}, "
                         f"\"window\": [w, h]}}, got {_describe(obj)}")
    if obj.get("format") != FORMAT:
        raise TraceError(f"{where}: \"format\" must be \"{FORMAT}\", got {_describe(obj.get('format'))}")
    if type(obj.get("version")) is not int or obj.get("version") != VERSION:  # true == 1 in Python
        raise TraceError(f"{where}: unsupported version {_describe(obj.get('version'))}; "
                         f"this archsim reads version {VERSION}")
    for key in obj:
        if key not in _HEADER_KEYS:
            raise TraceError(f"{where}: unknown key '{key}'; expected {', '.join(_HEADER_KEYS)}")
    win = obj.get("window")
    if (not isinstance(win, list) or len(win) != 2
            or not all(isinstance(v, int) and not isinstance(v, bool) and 1 <= v <= 8192 for v in win)):
        raise TraceError(f"{where}: \"window\" must be [width, height], integers 1..8192, got {_describe(win)}")
    arrays = obj.get("arrays")
    if arrays is not None and (not isinstance(arrays, str) or not arrays or "/" in arrays or "\\" in arrays):
        raise TraceError(f"{where}: \"arrays\" must be the name of an .npz file beside the trace, "
                         f"got {_describe(arrays)}")
    if not isinstance(obj.get("description", ""), str):
        raise TraceError(f"{where}: \"description\" must be a string")
    if not isinstance(obj.get("meta", {}), dict):
        raise TraceError(f"{where}: \"meta\" must be an object")


def read_trace(path: str | Path) -> Trace:
    """Read and check a whole trace; any problem is a TraceError naming file:line:command."""
    path = Path(path)
    shown = str(path)
    text = read_user_file(path, shown, "trace", TraceError)
    lines = text.split("\n")
    if not lines[0].strip():
        raise TraceError(f"{shown}:1: header: the trace is empty; expected a header line")
    try:
        header = _json_loads(lines[0])
    except ValueError as e:
        raise TraceError(f"{shown}:1: header: not valid JSON: {e}") from None
    _check_header(header, shown)
    arrays = header.get("arrays")
    store = _ArrayStore(path.parent / arrays if arrays else None, str(path.parent / arrays) if arrays else "")
    commands = []
    try:
        for n, line in enumerate(lines[1:], 2):
            if not line.strip():
                continue
            try:
                obj = _json_loads(line)
            except ValueError as e:
                raise TraceError(f"{shown}:{n}: not valid JSON: {e}") from None
            if not isinstance(obj, list) or not obj:
                raise TraceError(f"{shown}:{n}: expected a command [\"name\", args...], got {_describe(obj)}")
            commands.append(check_command(obj[0], obj[1:], n, shown, store))
    finally:
        store.close()
    return Trace(shown, (header["window"][0], header["window"][1]), commands,
                 header.get("description", ""), header.get("meta", {}), arrays)


# ---------------------------------------------------------------------------------------- writing


def _json_ready(value):
    if isinstance(value, tuple):
        return [_json_ready(v) for v in value]
    if isinstance(value, np.generic):
        return value.item()
    return value


_LINE_ENCODER = json.JSONEncoder(separators=(",", ":"), allow_nan=False)  # made once: one per line is slow


class TraceWriter:
    """Writes a trace (and its .npz) that read_trace accepts; generators use it.

    Every command is checked as the reader checks it, at the moment it is written, so a generator
    bug shows up in the generator. Numpy arrays go to the .npz; small ones may be inlined. Files are
    written under temporary names and renamed when close() succeeds, so nothing is half-written.
    """

    def __init__(self, path: str | Path, window: tuple[int, int], description: str = "", meta: dict | None = None,
                 inline_limit: int = 0):
        self.path = Path(path)
        self.window = (int(window[0]), int(window[1]))
        self.description, self.meta, self.inline_limit = description, dict(meta or {}), inline_limit
        self._lines: list[str] = []
        self._arrays: dict[str, np.ndarray] = {}
        self._names: dict[tuple, str] = {}
        header = {"format": FORMAT, "version": VERSION, "window": list(self.window)}
        _check_header(header, str(self.path))
        self._store = _ArrayStore(None, "")

    @property
    def arrays_name(self) -> str:
        return self.path.name.rsplit(".", 1)[0] + ".npz"

    def _encode(self, value):
        if isinstance(value, np.ndarray):
            if value.size <= self.inline_limit:
                return {"data": value.tolist()}
            # The same array written twice (a scene redrawn every pass) is stored once.
            key = (value.dtype.str, value.shape, hashlib.sha256(np.ascontiguousarray(value).tobytes()).hexdigest())
            name = self._names.get(key)
            if name is None:
                name = self._names[key] = f"a{len(self._arrays)}"
                self._arrays[name] = np.ascontiguousarray(value)
            return {"npz": name}
        if isinstance(value, dict):
            return {k: self._encode(v) for k, v in value.items()}
        return _json_ready(value)

    def cmd(self, name: str, *args) -> None:
        line = len(self._lines) + 2
        check_command(name, [_json_ready(a) for a in args], line, str(self.path), self._store)
        self._lines.append(_LINE_ENCODER.encode([name, *[self._encode(a) for a in args]]))

    def close(self) -> None:
        header = {"format": FORMAT, "version": VERSION, "window": list(self.window)}
        if self._arrays:
            header["arrays"] = self.arrays_name
        if self.description:
            header["description"] = self.description
        if self.meta:
            header["meta"] = self.meta
        text = "\n".join([json.dumps(header, separators=(",", ":"))] + self._lines) + "\n"
        files = [(self.path, lambda f: f.write(text.encode("utf-8")))]
        if self._arrays:
            files.append((self.path.parent / self.arrays_name, lambda f: np.savez_compressed(f, **self._arrays)))
        write_together(files)

    def __enter__(self):
        return self

    def __exit__(self, exc_type, *_):
        if exc_type is None:
            self.close()


def reference_markdown() -> str:
    """The command table of traces/README.md, generated from COMMANDS."""
    out = []
    group = None
    for spec in _SPECS:
        if spec.group != group:
            group = spec.group
            out += ["", f"### {group.capitalize()}", "", "| command | arguments | meaning |", "|---|---|---|"]
        args = "<br>".join(
            f"`{a.name}`{' (optional, ' + json.dumps(a.default) + ')' if a.optional else ''}: "
            f"{a.kind}{' of ' + ', '.join(a.choices) if a.choices else ''}"
            f"{f' {a.min}..{a.max}' if a.min is not None or a.max is not None else ''}"
            f"{f' x{a.count}' if a.count else ''} — {a.doc}" for a in spec.args) or "none"
        out.append(f"| `{spec.name}` | {args} | {spec.doc} |")
    return "\n".join(out).lstrip("\n") + "\n"
