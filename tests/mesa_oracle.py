"""Test-only adapter: replay an archsim Trace through Mesa's OSMesa (libosmesa6, via PyOpenGL).

    frames = render_with_mesa(trace, driver="llvmpipe")            # list of uint8 (H, W, 4)
    frames, depths = render_with_mesa(trace, "softpipe", with_depth=True)

Each frame is what archsim's Machine.run hands on_frame at a swap: the colour buffer, uint8
H x W x RGBA, row 0 at the bottom. With with_depth=True the z buffer at each swap is returned too,
uint32 H x W holding the 24-bit window z (glReadPixels GL_DEPTH_COMPONENT / GL_UNSIGNED_INT >> 8).

How it works. The parent process (which never imports OpenGL) translates the trace command by
command into a list of OpenGL calls; anything it cannot express raises MesaAdapterError naming the
trace file, line and command, before Mesa runs. A worker process per driver (a `python
tests/mesa_oracle.py --worker` subprocess; GALLIUM_DRIVER and PYOPENGL_PLATFORM=osmesa are set before
OpenGL is imported, since Mesa reads GALLIUM_DRIVER once per process) executes the calls in a fresh
OSMesa context per trace: OSMesaCreateContextExt(OSMESA_RGBA, 24 depth, 8 stencil, 16 accum bits)
on a GL_UNSIGNED_BYTE buffer of the trace's window size. Before the first command every buffer is
cleared to zero (colour 0, z 0, stencil 0, accumulation 0), which is how archsim's memories start
(OpenGL leaves them undefined); the clear values are then OpenGL's initial ones (depth 1.0).
An OpenGL error (or PyOpenGL exception) is reported with the command and line that caused it.
Workers stay alive for the rest of the process (one per driver), so llvmpipe and softpipe can both
be used in one pytest run.

The translation:
- viewport, scissor, depth_range, matrix_mode, load_identity, load_matrix, mult_matrix (float32,
  column-major), push/pop_matrix, translate, rotate, scale, ortho, frustum: the GL call of the same
  name (Mesa builds those matrices itself, so they may differ from archsim's in the last bit).
- window, subpixmap, genwindow (the paper's appendices): glLoadMatrixf of the float32 matrix that
  archsim.units.geometry_engine builds (window_matrix, subpixmap_matrix, genwindow_matrix, with the
  viewport size in force), so both renderers see the same matrix.
- begin/end/vertex/color/normal/material: immediate mode (glBegin, glVertex4f, ...).
  draw_arrays/draw_elements: client vertex arrays (float32; indices GL_UNSIGNED_INT); afterwards the
  current colour and normal are re-issued, since archsim's current colour and normal are not changed
  by array drawing while OpenGL 1.x leaves them indeterminate.
- shade_model, enable/disable, cull_face, front_face, depth/stencil/blend state, color_mask, light,
  light_model, clear_color/depth/stencil/accum, clear: the GL call. GL_DITHER is always disabled.
- draw_pixels: glWindowPos2i + glDrawPixels (GL_RGB or GL_RGBA, GL_UNSIGNED_BYTE, unpack alignment 1).
- accum: accumulate -> glAccum(GL_ACCUM), load, return, mult, add -> GL_LOAD, GL_RETURN, GL_MULT,
  GL_ADD; archsim's "clear" (all four components to value) -> glClearAccum(v, v, v, v) +
  glClear(GL_ACCUM_BUFFER_BIT); "clear_accumulate" -> glClearAccum(0, 0, 0, 0) + glClear + GL_ACCUM.
  Both then restore the trace's clear_accum value.

Colour buffers and swap. OSMesa renders into ONE colour buffer (the user's buffer). The adapter
makes that single buffer the draw and read buffer, whatever draw_buffer/read_buffer say, and
treats swap as a frame boundary: it reads the buffer back (what the display would show) and carries
on drawing into the same pixels. That is exactly archsim with framebuffer.double_buffered = false
(draw, read and display the front). Against a double-buffered archsim config it agrees only for
traces that name at most one buffer and redraw every frame from a clear: a trace that draws into
the front buffer while double-buffered would show its drawing only after the next swap in archsim
but at once here, and a trace that relies on the old front after a swap (archsim's back buffer then
holds the frame before last) sees the last frame here instead. A trace whose draw_buffer/read_buffer
commands name both front and back needs two colour buffers, and is refused (MesaAdapterError).

mesa_available() says whether libosmesa6 and PyOpenGL are usable, and why not.
"""

from __future__ import annotations

import atexit
import ctypes.util
import importlib.util
import os
import pickle
import struct
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np

DRIVERS = ("llvmpipe", "softpipe")
DEPTH_BITS, STENCIL_BITS, ACCUM_BITS = 24, 8, 16


class MesaAdapterError(Exception):
    """The trace uses something the adapter cannot express, or Mesa refused a call."""


# ------------------------------------------------------------------------------------ availability

_AVAILABLE: dict = {}


def mesa_available(driver: str = "llvmpipe") -> tuple[bool, str]:
    """(True, "") if OSMesa (libosmesa6) and PyOpenGL work here with `driver`, else (False, why)."""
    if driver in _AVAILABLE:
        return _AVAILABLE[driver]
    try:
        have_pyopengl = importlib.util.find_spec("OpenGL") is not None
    except (ImportError, ValueError):
        have_pyopengl = False
    if not have_pyopengl:
        result = (False, "PyOpenGL is not installed (pip install PyOpenGL)")
    elif ctypes.util.find_library("OSMesa") is None:
        result = (False, "libOSMesa is not installed (Debian: apt-get install libosmesa6)")
    else:
        try:
            info = _worker(driver).request(("info",))
            renderer = info.get("GL_RENDERER", "")
            if driver not in renderer:
                result = (False, f"GALLIUM_DRIVER={driver} gave renderer {renderer!r}")
            else:
                result = (True, "")
        except Exception as e:  # noqa: BLE001 - any failure means "not available", with its reason
            result = (False, f"OSMesa with {driver} does not start: {e}")
    _AVAILABLE[driver] = result
    return result


def mesa_info(driver: str = "llvmpipe") -> dict:
    """GL_VERSION, GL_RENDERER and the bit depths of a context, from the worker."""
    return _worker(driver).request(("info",))


# ------------------------------------------------------------------------------------- translation

_CAPS = {"depth_test": "GL_DEPTH_TEST", "stencil_test": "GL_STENCIL_TEST", "blend": "GL_BLEND",
         "cull_face": "GL_CULL_FACE", "lighting": "GL_LIGHTING", "normalize": "GL_NORMALIZE",
         "scissor_test": "GL_SCISSOR_TEST", **{f"light{i}": f"GL_LIGHT{i}" for i in range(8)},
         "color_material": "GL_COLOR_MATERIAL", "texture_2d": "GL_TEXTURE_2D",
         **{f"texture_gen_{c}": f"GL_TEXTURE_GEN_{c.upper()}" for c in "strq"}}
_TEX_FORMATS = {"rgba8": ("GL_RGBA8", "GL_RGBA"), "rgb8": ("GL_RGB8", "GL_RGB"), "la8": ("GL_LUMINANCE8_ALPHA8",
                "GL_LUMINANCE_ALPHA"), "l8": ("GL_LUMINANCE8", "GL_LUMINANCE")}
_TEX_PARAMS = {"min_filter": "GL_TEXTURE_MIN_FILTER", "mag_filter": "GL_TEXTURE_MAG_FILTER",
               "wrap_s": "GL_TEXTURE_WRAP_S", "wrap_t": "GL_TEXTURE_WRAP_T"}
_PRIMS = {"triangles": "GL_TRIANGLES", "triangle_strip": "GL_TRIANGLE_STRIP", "triangle_fan": "GL_TRIANGLE_FAN",
          "quads": "GL_QUADS", "quad_strip": "GL_QUAD_STRIP", "polygon": "GL_POLYGON"}
_FACES = {"front": "GL_FRONT", "back": "GL_BACK", "front_and_back": "GL_FRONT_AND_BACK"}
_FUNCS = {f: "GL_" + f.upper() for f in ("never", "less", "equal", "lequal", "greater", "notequal", "gequal",
                                         "always")}
_STENCIL_OPS = {"keep": "GL_KEEP", "zero": "GL_ZERO", "replace": "GL_REPLACE", "incr": "GL_INCR",
                "decr": "GL_DECR", "invert": "GL_INVERT"}
_BLEND = {f: "GL_" + f.upper() for f in ("zero", "one", "src_color", "one_minus_src_color", "dst_color",
                                         "one_minus_dst_color", "src_alpha", "one_minus_src_alpha", "dst_alpha",
                                         "one_minus_dst_alpha", "src_alpha_saturate")}
_LIGHT_PARAMS = {p: "GL_" + p.upper() for p in ("ambient", "diffuse", "specular", "position", "spot_direction",
                                                "spot_exponent", "spot_cutoff", "constant_attenuation",
                                                "linear_attenuation", "quadratic_attenuation")}
_LIGHT_MODEL = {"ambient": "GL_LIGHT_MODEL_AMBIENT", "local_viewer": "GL_LIGHT_MODEL_LOCAL_VIEWER",
                "two_side": "GL_LIGHT_MODEL_TWO_SIDE"}
_MATERIAL = {p: "GL_" + p.upper() for p in ("ambient", "diffuse", "specular", "emission", "shininess",
                                            "ambient_and_diffuse")}
_ACCUM = {"accumulate": "GL_ACCUM", "load": "GL_LOAD", "return": "GL_RETURN", "mult": "GL_MULT", "add": "GL_ADD"}
_CLEAR_BITS = {"color": "GL_COLOR_BUFFER_BIT", "depth": "GL_DEPTH_BUFFER_BIT", "stencil": "GL_STENCIL_BUFFER_BIT",
               "accum": "GL_ACCUM_BUFFER_BIT"}
MAX_WINDOW = 8192


def _e(name: str) -> str:
    """A GL enum, named by its PyOpenGL attribute; every str argument is one (resolved in the worker)."""
    assert name.startswith("GL_"), name
    return name


def _f32(values) -> np.ndarray:
    return np.ascontiguousarray(np.asarray(values, dtype=np.float32))


def _column_major(m: np.ndarray) -> np.ndarray:
    """archsim's matrices are M with M @ v; glLoadMatrixf reads 16 floats column-major."""
    return _f32(np.asarray(m, dtype=np.float32).T.ravel())


class _Translator:
    def __init__(self, trace):
        self.trace = trace
        w, h = trace.window
        self.viewport = (0, 0, w, h)
        self.colour = (1.0, 1.0, 1.0, 1.0)
        self.normal = (0.0, 0.0, 1.0)
        self.texcoord = (0.0, 0.0, 0.0, 1.0)
        self.clear_accum = (0.0, 0.0, 0.0, 0.0)
        self.buffers: dict[str, int] = {}  # colour buffer named -> first line naming it
        self.calls: list = []  # (line, command name, gl function name or special, args)

    def where(self, cmd) -> str:
        return f"{self.trace.path}:{cmd.line}: {cmd.name}"

    def gl(self, cmd, fn: str, *args):
        self.calls.append((cmd.line, cmd.name, fn, args))

    def translate(self) -> list:
        w, h = self.trace.window
        if w > MAX_WINDOW or h > MAX_WINDOW:
            raise MesaAdapterError(f"{self.trace.path}:1: header: a {w}x{h} window is larger than the adapter's "
                                   f"{MAX_WINDOW}x{MAX_WINDOW} OSMesa buffers")
        for cmd in self.trace.commands:
            handler = getattr(self, f"_do_{cmd.name}", None)
            if handler is None:
                raise MesaAdapterError(f"{self.where(cmd)}: the Mesa adapter has no OpenGL equivalent for "
                                       f"command '{cmd.name}'")
            try:
                handler(cmd)
            except MesaAdapterError:
                raise
            except (KeyError, TypeError, ValueError) as e:
                raise MesaAdapterError(f"{self.where(cmd)}: cannot be expressed in OpenGL: {e}") from None
        return self.calls

    # --- viewport, matrices
    def _do_viewport(self, cmd):
        self.viewport = (cmd["x"], cmd["y"], cmd["width"], cmd["height"])
        self.gl(cmd, "glViewport", *self.viewport)

    def _do_scissor(self, cmd):
        self.gl(cmd, "glScissor", cmd["x"], cmd["y"], cmd["width"], cmd["height"])

    def _do_depth_range(self, cmd):
        self.gl(cmd, "glDepthRange", cmd["near"], cmd["far"])

    def _do_matrix_mode(self, cmd):
        self.gl(cmd, "glMatrixMode", _e("GL_" + cmd["mode"].upper()))

    def _do_load_identity(self, cmd):
        self.gl(cmd, "glLoadIdentity")

    def _do_load_matrix(self, cmd):
        self.gl(cmd, "glLoadMatrixf", _f32(cmd["m"]))

    def _do_mult_matrix(self, cmd):
        self.gl(cmd, "glMultMatrixf", _f32(cmd["m"]))

    def _do_push_matrix(self, cmd):
        self.gl(cmd, "glPushMatrix")

    def _do_pop_matrix(self, cmd):
        self.gl(cmd, "glPopMatrix")

    def _do_translate(self, cmd):
        self.gl(cmd, "glTranslatef", cmd["x"], cmd["y"], cmd["z"])

    def _do_rotate(self, cmd):
        self.gl(cmd, "glRotatef", cmd["angle"], cmd["x"], cmd["y"], cmd["z"])

    def _do_scale(self, cmd):
        self.gl(cmd, "glScalef", cmd["x"], cmd["y"], cmd["z"])

    def _box(self, cmd):
        return (cmd["left"], cmd["right"], cmd["bottom"], cmd["top"], cmd["near"], cmd["far"])

    def _do_ortho(self, cmd):
        self.gl(cmd, "glOrtho", *self._box(cmd))

    def _do_frustum(self, cmd):
        self.gl(cmd, "glFrustum", *self._box(cmd))

    def _do_window(self, cmd):
        from archsim.units import geometry_engine as ge
        self.gl(cmd, "glLoadMatrixf", _column_major(ge.window_matrix(*self._box(cmd))))

    def _do_subpixmap(self, cmd):
        from archsim.units import geometry_engine as ge
        _, _, w, h = self.viewport
        m = ge.subpixmap_matrix(*self._box(cmd), cmd["pixdx"], cmd["pixdy"], w, h)
        self.gl(cmd, "glLoadMatrixf", _column_major(m))

    def _do_genwindow(self, cmd):
        from archsim.units import geometry_engine as ge
        _, _, w, h = self.viewport
        m = ge.genwindow_matrix(*self._box(cmd), cmd["pixdx"], cmd["pixdy"], cmd["lensdx"], cmd["lensdy"],
                                cmd["focalplane"], w, h)
        self.gl(cmd, "glLoadMatrixf", _column_major(m))

    # --- geometry
    def _do_begin(self, cmd):
        self.gl(cmd, "glBegin", _e(_PRIMS[cmd["primitive"]]))

    def _do_end(self, cmd):
        self.gl(cmd, "glEnd")

    def _do_vertex(self, cmd):
        self.gl(cmd, "glVertex4f", cmd["x"], cmd["y"], cmd["z"], cmd["w"])

    def _do_color(self, cmd):
        self.colour = (cmd["r"], cmd["g"], cmd["b"], cmd["a"])
        self.gl(cmd, "glColor4f", *self.colour)

    def _do_normal(self, cmd):
        self.normal = (cmd["x"], cmd["y"], cmd["z"])
        self.gl(cmd, "glNormal3f", *self.normal)

    def _do_tex_coord(self, cmd):
        self.texcoord = (cmd["s"], cmd["t"], cmd["r"], cmd["q"])
        self.gl(cmd, "glTexCoord4f", *self.texcoord)

    # --- texture
    def _do_bind_texture(self, cmd):
        self.gl(cmd, "glBindTexture", _e("GL_TEXTURE_2D"), cmd["name"])

    def _do_tex_image_2d(self, cmd):
        img = np.ascontiguousarray(cmd["image"], dtype=np.uint8)
        internal, fmt = _TEX_FORMATS[cmd["format"]]
        self.gl(cmd, "glTexImage2D", _e("GL_TEXTURE_2D"), cmd["level"], _e(internal), img.shape[1], img.shape[0], 0,
                _e(fmt), _e("GL_UNSIGNED_BYTE"), img)

    def _do_generate_mipmap(self, cmd):
        self.gl(cmd, "glGenerateMipmap", _e("GL_TEXTURE_2D"))

    def _do_tex_parameter(self, cmd):
        self.gl(cmd, "glTexParameteri", _e("GL_TEXTURE_2D"), _e(_TEX_PARAMS[cmd["param"]]), _e("GL_" + cmd["value"].upper()))

    def _do_tex_border_color(self, cmd):
        self.gl(cmd, "glTexParameterfv", _e("GL_TEXTURE_2D"), _e("GL_TEXTURE_BORDER_COLOR"),
                _f32([cmd[k] for k in "rgba"]))

    def _do_tex_env(self, cmd):
        self.gl(cmd, "glTexEnvi", _e("GL_TEXTURE_ENV"), _e("GL_TEXTURE_ENV_MODE"), _e("GL_" + cmd["mode"].upper()))

    def _do_tex_env_color(self, cmd):
        self.gl(cmd, "glTexEnvfv", _e("GL_TEXTURE_ENV"), _e("GL_TEXTURE_ENV_COLOR"), _f32([cmd[k] for k in "rgba"]))

    def _do_tex_gen(self, cmd):
        self.gl(cmd, "glTexGeni", _e("GL_" + cmd["coord"].upper()), _e("GL_TEXTURE_GEN_MODE"),
                _e("GL_" + cmd["mode"].upper()))

    def _do_tex_gen_plane(self, cmd):
        self.gl(cmd, "glTexGenfv", _e("GL_" + cmd["coord"].upper()), _e(f"GL_{cmd['plane'].upper()}_PLANE"),
                _f32(cmd["values"]))

    def _arrays(self, cmd, indices=None):
        arrays = cmd["arrays"]
        vert = _f32(arrays["vertex"])
        col = _f32(arrays["color"]) if "color" in arrays else None
        nrm = _f32(arrays["normal"]) if "normal" in arrays else None
        tex = _f32(arrays["texcoord"]) if "texcoord" in arrays else None
        idx = None if indices is None else np.ascontiguousarray(indices, dtype=np.uint32)
        self.gl(cmd, "@draw_arrays", _e(_PRIMS[cmd["primitive"]]), vert, col, nrm, idx, tex)
        if tex is not None:
            self.gl(cmd, "glTexCoord4f", *self.texcoord)
        # archsim keeps the current colour and normal; OpenGL 1.x leaves them indeterminate
        if col is not None:
            self.gl(cmd, "glColor4f", *self.colour)
        if nrm is not None:
            self.gl(cmd, "glNormal3f", *self.normal)

    def _do_draw_arrays(self, cmd):
        self._arrays(cmd)

    def _do_draw_elements(self, cmd):
        self._arrays(cmd, cmd["indices"])

    # --- lighting
    def _do_shade_model(self, cmd):
        self.gl(cmd, "glShadeModel", _e("GL_FLAT" if cmd["mode"] == "flat" else "GL_SMOOTH"))

    def _do_light(self, cmd):
        self.gl(cmd, "glLightfv", _e(f"GL_LIGHT{cmd['index']}"), _e(_LIGHT_PARAMS[cmd["param"]]), _f32(cmd["values"]))

    def _do_light_model(self, cmd):
        self.gl(cmd, "glLightModelfv", _e(_LIGHT_MODEL[cmd["param"]]), _f32(cmd["values"]))

    def _do_material(self, cmd):
        self.gl(cmd, "glMaterialfv", _e(_FACES[cmd["face"]]), _e(_MATERIAL[cmd["param"]]), _f32(cmd["values"]))

    # --- state
    def _do_enable(self, cmd):
        self.gl(cmd, "glEnable", _e(_CAPS[cmd["cap"]]))

    def _do_disable(self, cmd):
        self.gl(cmd, "glDisable", _e(_CAPS[cmd["cap"]]))

    def _do_cull_face(self, cmd):
        self.gl(cmd, "glCullFace", _e(_FACES[cmd["face"]]))

    def _do_front_face(self, cmd):
        self.gl(cmd, "glFrontFace", _e("GL_CCW" if cmd["winding"] == "ccw" else "GL_CW"))

    def _do_depth_func(self, cmd):
        self.gl(cmd, "glDepthFunc", _e(_FUNCS[cmd["func"]]))

    def _do_depth_mask(self, cmd):
        self.gl(cmd, "glDepthMask", bool(cmd["write"]))

    def _do_stencil_func(self, cmd):
        self.gl(cmd, "glStencilFunc", _e(_FUNCS[cmd["func"]]), cmd["ref"], cmd["mask"])

    def _do_stencil_op(self, cmd):
        self.gl(cmd, "glStencilOp", *(_e(_STENCIL_OPS[cmd[k]]) for k in ("fail", "zfail", "zpass")))

    def _do_stencil_mask(self, cmd):
        self.gl(cmd, "glStencilMask", cmd["mask"])

    def _do_blend_func(self, cmd):
        self.gl(cmd, "glBlendFunc", _e(_BLEND[cmd["src"]]), _e(_BLEND[cmd["dst"]]))

    def _do_color_mask(self, cmd):
        self.gl(cmd, "glColorMask", *(bool(cmd[k]) for k in "rgba"))

    # --- framebuffer
    def _do_clear_color(self, cmd):
        self.gl(cmd, "glClearColor", cmd["r"], cmd["g"], cmd["b"], cmd["a"])

    def _do_clear_depth(self, cmd):
        self.gl(cmd, "glClearDepth", cmd["depth"])

    def _do_clear_stencil(self, cmd):
        self.gl(cmd, "glClearStencil", cmd["value"])

    def _do_clear_accum(self, cmd):
        self.clear_accum = (cmd["r"], cmd["g"], cmd["b"], cmd["a"])
        self.gl(cmd, "glClearAccum", *self.clear_accum)

    def _do_clear(self, cmd):
        self.gl(cmd, "@clear", tuple(_e(_CLEAR_BITS[b]) for b in cmd["buffers"]))

    def _buffer(self, cmd):
        buf = cmd["buffer"]
        named = {"front_and_back": ("front", "back")}.get(buf, (buf,))
        if cmd.name == "read_buffer" or buf != "front_and_back":
            for b in named:
                self.buffers.setdefault(b, cmd.line)
        if "front" in self.buffers and "back" in self.buffers:
            first = min(self.buffers.values())
            raise MesaAdapterError(f"{self.where(cmd)}: {buf}: the trace uses both the front and the back colour "
                                   f"buffer (line {first} named the other); OSMesa has one colour buffer")

    def _do_draw_buffer(self, cmd):
        self._buffer(cmd)  # the single OSMesa buffer is always the draw buffer

    def _do_read_buffer(self, cmd):
        self._buffer(cmd)  # and the read buffer

    def _do_draw_pixels(self, cmd):
        img = np.ascontiguousarray(cmd["image"], dtype=np.uint8)
        fmt = "GL_RGBA" if img.shape[2] == 4 else "GL_RGB"
        self.gl(cmd, "glWindowPos2i", cmd["x"], cmd["y"])
        self.gl(cmd, "glDrawPixels", img.shape[1], img.shape[0], _e(fmt), _e("GL_UNSIGNED_BYTE"), img)

    def _do_swap(self, cmd):
        self.gl(cmd, "@frame")

    # --- accumulation
    def _do_accum(self, cmd):
        op, v = cmd["op"], cmd["value"]
        if op == "clear":
            self.gl(cmd, "glClearAccum", v, v, v, v)
            self.gl(cmd, "glClear", _e("GL_ACCUM_BUFFER_BIT"))
            self.gl(cmd, "glClearAccum", *self.clear_accum)
        elif op == "clear_accumulate":
            self.gl(cmd, "glClearAccum", 0.0, 0.0, 0.0, 0.0)
            self.gl(cmd, "glClear", _e("GL_ACCUM_BUFFER_BIT"))
            self.gl(cmd, "glClearAccum", *self.clear_accum)
            self.gl(cmd, "glAccum", _e("GL_ACCUM"), v)
        elif op in _ACCUM:
            self.gl(cmd, "glAccum", _e(_ACCUM[op]), v)
        else:
            raise MesaAdapterError(f"{self.where(cmd)}: accumulation op '{op}' has no OpenGL equivalent")


def translate(trace) -> list:
    """The OpenGL calls for `trace` (raises MesaAdapterError for what cannot be expressed)."""
    return _Translator(trace).translate()


# -------------------------------------------------------------------------------- parent <-> worker


def _send(stream, obj) -> None:
    data = pickle.dumps(obj, protocol=pickle.HIGHEST_PROTOCOL)
    stream.write(struct.pack("<Q", len(data)))
    stream.write(data)
    stream.flush()


def _recv(stream):
    head = stream.read(8)
    if len(head) < 8:
        raise EOFError("worker closed its pipe")
    (n,) = struct.unpack("<Q", head)
    data = stream.read(n)
    if len(data) < n:
        raise EOFError("worker closed its pipe mid-message")
    return pickle.loads(data)


class _Worker:
    def __init__(self, driver: str):
        if driver not in DRIVERS:
            raise ValueError(f"driver must be one of {DRIVERS}, not {driver!r}")
        env = dict(os.environ, GALLIUM_DRIVER=driver, PYOPENGL_PLATFORM="osmesa")
        env.pop("DISPLAY", None)
        self.driver = driver
        self.lock = threading.Lock()
        self.proc = subprocess.Popen([sys.executable, str(Path(__file__).resolve()), "--worker"],
                                     stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.PIPE, env=env)

    def request(self, msg):
        with self.lock:
            try:
                _send(self.proc.stdin, msg)
                status, payload = _recv(self.proc.stdout)
            except (EOFError, BrokenPipeError, OSError) as e:
                err = b""
                if self.proc.poll() is not None:
                    err = self.proc.stderr.read()
                raise RuntimeError(f"the OSMesa worker ({self.driver}) died: {e}; "
                                   f"stderr: {err.decode(errors='replace')[-2000:]}") from None
        if status == "ok":
            return payload
        if status == "gl-error":
            raise MesaAdapterError(payload)
        raise RuntimeError(payload)

    def close(self):
        if self.proc.poll() is None:
            try:
                self.proc.stdin.close()
                self.proc.wait(timeout=10)
            except Exception:  # noqa: BLE001
                self.proc.kill()


_WORKERS: dict[str, _Worker] = {}


def _worker(driver: str) -> _Worker:
    w = _WORKERS.get(driver)
    if w is None or w.proc.poll() is not None:
        w = _WORKERS[driver] = _Worker(driver)
    return w


@atexit.register
def _close_workers():
    for w in _WORKERS.values():
        w.close()


def render_with_mesa(trace, driver: str = "llvmpipe", with_depth: bool = False):
    """Replay `trace` (an archsim.core.trace.Trace) through OSMesa with `driver`; the frames at each swap.

    Returns a list of uint8 (H, W, 4) arrays, row 0 at the bottom (with_depth: (frames, depths),
    depths uint32 (H, W) of 24-bit z). Raises MesaAdapterError naming the command and its line for
    anything the adapter cannot express or Mesa refuses."""
    frames, depths, _ = _run(trace, driver, with_depth)
    return (frames, depths) if with_depth else frames


def _run(trace, driver: str, with_depth: bool):
    calls = translate(trace)
    return _worker(driver).request(("run", tuple(trace.window), str(trace.path), calls, with_depth))


def time_with_mesa(trace, driver: str = "llvmpipe") -> tuple[list, float]:
    """(frames, seconds): Mesa's time to execute the trace's calls, read-backs included, measured in the
    worker (context creation and the transfer of the trace and frames are not counted)."""
    frames, _, seconds = _run(trace, driver, False)
    return frames, seconds


# ------------------------------------------------------------------------------- helpers for tests


def make_trace(window, commands, path: str = "<generated>"):
    """An archsim Trace from [name, arg, ...] lists, each checked as read_trace checks a line (numpy
    arrays may stand for inline arrays); command k gets line k + 2, as if line 1 were the header."""
    from archsim.core.trace import Trace, _ArrayStore, check_command
    store = _ArrayStore(None, path)
    cmds = [check_command(c[0], list(c[1:]), k + 2, path, store) for k, c in enumerate(commands)]
    return Trace(path=path, window=tuple(window), commands=cmds)


def render_with_archsim(config, trace, with_depth: bool = False):
    """archsim's frames (copies of what on_frame gets) and, with_depth, its z buffer at each swap."""
    from archsim.machine import Machine
    machine = Machine(config, trace)
    frames, depths = [], []

    def on_frame(index, rgba):
        frames.append(np.array(rgba, copy=True))
        if with_depth:
            depths.append(np.array(machine.framebuffer.depth, dtype=np.uint32, copy=True))

    machine.run(on_frame)
    return (frames, depths) if with_depth else frames


# ------------------------------------------------------------------------------------------ worker


def _worker_main() -> None:  # pragma: no cover - runs in the subprocess
    os.environ.setdefault("PYOPENGL_PLATFORM", "osmesa")
    from OpenGL import GL, arrays, osmesa

    stdin, stdout = sys.stdin.buffer, sys.stdout.buffer
    sys.stdout = sys.stderr  # nothing else may write to the pipe

    def resolve(a):
        return getattr(GL, a) if isinstance(a, str) else a

    def read_frame(w, h, with_depth):
        rgba = np.frombuffer(GL.glReadPixels(0, 0, w, h, GL.GL_RGBA, GL.GL_UNSIGNED_BYTE),
                             np.uint8).reshape(h, w, 4).copy()
        z = None
        if with_depth:
            raw = GL.glReadPixels(0, 0, w, h, GL.GL_DEPTH_COMPONENT, GL.GL_UNSIGNED_INT)
            z = (np.asarray(raw, dtype=np.uint32).reshape(h, w) >> (32 - DEPTH_BITS)).astype(np.uint32)
        return rgba, z

    def draw_arrays(prim, vert, col, nrm, idx, tex=None):
        if tex is not None:
            GL.glEnableClientState(GL.GL_TEXTURE_COORD_ARRAY)
            GL.glTexCoordPointer(tex.shape[1], GL.GL_FLOAT, 0, tex)
        GL.glEnableClientState(GL.GL_VERTEX_ARRAY)
        GL.glVertexPointer(vert.shape[1], GL.GL_FLOAT, 0, vert)
        if col is not None:
            GL.glEnableClientState(GL.GL_COLOR_ARRAY)
            GL.glColorPointer(col.shape[1], GL.GL_FLOAT, 0, col)
        if nrm is not None:
            GL.glEnableClientState(GL.GL_NORMAL_ARRAY)
            GL.glNormalPointer(GL.GL_FLOAT, 0, nrm)
        if idx is None:
            GL.glDrawArrays(prim, 0, vert.shape[0])
        elif idx.size:
            GL.glDrawElements(prim, idx.size, GL.GL_UNSIGNED_INT, idx)
        for cap in (GL.GL_VERTEX_ARRAY, GL.GL_COLOR_ARRAY, GL.GL_NORMAL_ARRAY, GL.GL_TEXTURE_COORD_ARRAY):
            GL.glDisableClientState(cap)

    def run(window, path, calls, with_depth):
        w, h = window
        ctx = osmesa.OSMesaCreateContextExt(osmesa.OSMESA_RGBA, DEPTH_BITS, STENCIL_BITS, ACCUM_BITS, None)
        if not ctx:
            raise RuntimeError("OSMesaCreateContextExt failed")
        buf = arrays.GLubyteArray.zeros((h, w, 4))
        try:
            if not osmesa.OSMesaMakeCurrent(ctx, buf, GL.GL_UNSIGNED_BYTE, w, h):
                raise RuntimeError("OSMesaMakeCurrent failed")
            GL.glDisable(GL.GL_DITHER)
            GL.glPixelStorei(GL.GL_PACK_ALIGNMENT, 1)
            GL.glPixelStorei(GL.GL_UNPACK_ALIGNMENT, 1)
            GL.glViewport(0, 0, w, h)
            GL.glScissor(0, 0, w, h)
            # archsim's memories start at zero (colour, z, stencil, accumulation); OpenGL's are undefined
            GL.glClearColor(0.0, 0.0, 0.0, 0.0)
            GL.glClearDepth(0.0)
            GL.glClearStencil(0)
            GL.glClearAccum(0.0, 0.0, 0.0, 0.0)
            GL.glClear(GL.GL_COLOR_BUFFER_BIT | GL.GL_DEPTH_BUFFER_BIT | GL.GL_STENCIL_BUFFER_BIT
                       | GL.GL_ACCUM_BUFFER_BIT)
            GL.glClearDepth(1.0)  # OpenGL's (and archsim's) initial clear value
            while GL.glGetError():
                pass
            frames, depths = [], []
            in_begin = False
            start = time.perf_counter()  # rendering time only: no context set-up, no transfer
            for line, name, fn, args in calls:
                try:
                    if fn == "@frame":
                        GL.glFinish()
                        rgba, z = read_frame(w, h, with_depth)
                        frames.append(rgba)
                        depths.append(z)
                    elif fn == "@clear":
                        bits = 0
                        for b in args[0]:
                            bits |= resolve(b)
                        GL.glClear(bits)
                    elif fn == "@draw_arrays":
                        draw_arrays(resolve(args[0]), *args[1:])
                    else:
                        getattr(GL, fn)(*(resolve(a) for a in args))
                    if fn == "glBegin":
                        in_begin = True
                    elif fn == "glEnd":
                        in_begin = False
                    err = 0 if in_begin else GL.glGetError()
                except Exception as e:  # noqa: BLE001 - PyOpenGL's GLError and friends
                    return "gl-error", f"{path}:{line}: {name}: Mesa refused {fn}: {e}"
                if err:
                    return "gl-error", f"{path}:{line}: {name}: Mesa reported GL error 0x{err:04x} in {fn}"
            return "ok", (frames, depths, time.perf_counter() - start)
        finally:
            osmesa.OSMesaDestroyContext(ctx)

    while True:
        try:
            msg = _recv(stdin)
        except EOFError:
            return
        try:
            if msg[0] == "info":
                ctx = osmesa.OSMesaCreateContextExt(osmesa.OSMESA_RGBA, DEPTH_BITS, STENCIL_BITS, ACCUM_BITS, None)
                buf = arrays.GLubyteArray.zeros((4, 4, 4))
                osmesa.OSMesaMakeCurrent(ctx, buf, GL.GL_UNSIGNED_BYTE, 4, 4)
                bits = {k: int(GL.glGetIntegerv(getattr(GL, f"GL_{k}_BITS")))
                        for k in ("RED", "GREEN", "BLUE", "ALPHA", "DEPTH", "STENCIL", "ACCUM_RED", "ACCUM_ALPHA")}
                reply = ("ok", {"GL_VERSION": GL.glGetString(GL.GL_VERSION).decode(),
                                "GL_RENDERER": GL.glGetString(GL.GL_RENDERER).decode(), "bits": bits,
                                "GALLIUM_DRIVER": os.environ.get("GALLIUM_DRIVER")})
                osmesa.OSMesaDestroyContext(ctx)
            elif msg[0] == "run":
                reply = run(*msg[1:])
            else:
                reply = ("error", f"unknown request {msg[0]!r}")
        except Exception as e:  # noqa: BLE001
            import traceback
            reply = ("error", f"worker failed: {e}\n{traceback.format_exc()}")
        _send(stdout, reply)


if __name__ == "__main__":
    if sys.argv[1:] == ["--worker"]:
        _worker_main()
