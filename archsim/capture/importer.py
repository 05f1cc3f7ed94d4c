"""`archsim import`: an apitrace capture of a GL 1.x program as an ordinary archsim trace.

Every call of the capture (apitrace.py reads them) is one of three kinds:
- modelled: translated into trace commands (HANDLERS below, one function per GL entry point or family
  of suffix forms) that TraceWriter checks as it writes them;
- skipped: no effect on the image (queries, glFlush/glFinish, glReadPixels, window-system calls but
  the swap, glGenTextures, proxy-texture images, texture unit selection itself);
- unmodelled: can change the image but archsim does not model it (fog, lines and points, buffer
  objects, 1D/3D/cube textures, texture units but 0, texture images archsim's vocabulary cannot hold
  exactly, ...; state that only an unmodelled capability reads is listed too, beside the glEnable that
  would make it count). Each is counted, with its first call number, in the summary; --strict makes
  the first one an error.

What the importer keeps of GL's state is only what the translation needs: the client arrays (apitrace
records the user memory a draw call reads as a blob, in a fake glXxxPointer call just before it), the
pixel-unpack layout, the display lists (expanded where they are called, with the client arrays read
when the list was compiled, as GL does), the enabled unmodelled caps, the active texture units and the
window's size; and of texture objects (Importer.texture_command, as the commands execute, lists
expanded) what archsim's trace needs to say the same: a trace name per object (a name the program
deletes and binds again is a new object with a new trace name, since the trace's bind_texture of a
name it has seen keeps that texture's state), the images of the levels it knows exactly (so that
glTexSubImage2D becomes a whole tex_image_2d, and is unmodelled where the trace's image is not the
program's: a generated level, or a level whose glTexImage2D was unmodelled), whether the trace gives
it a level 0 (glGenerateMipmap without one is a GL error, and unmodelled) and SGIS_generate_mipmap's
flag (a generate_mipmap after every level-0 image). glGenTextures, glDeleteTextures and
glGenerateMipmap are not compiled into display lists; glBindTexture and the others are. Texture units
are followed as the calls come, also inside display lists being compiled (a list compiled on unit 0
and called with another unit active imports as if on unit 0).
Everything else (matrices, lights, the raster position) is state the machine's decoder keeps, so the
trace says what the program said. The window is the size of the first glViewport (apitrace writes a
fake one with the drawable's size when the first context is made current).

--frames A:B keeps frames A to B-1 (0 is the first frame; a frame ends with a swap): the frames before
A leave their state (every state command) but not their pixels (their draws, clears, pixel writes,
accumulation ops and swaps are dropped), and the import stops after frame B-1's swap.
"""

from __future__ import annotations

import re
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from archsim.capture import gl
from archsim.capture.apitrace import Call, read_capture
from archsim.core.errors import CaptureError, TraceError
from archsim.core.trace import TraceWriter

MAX_LIST_NESTING = 64  # GL 1.1's minimum GL_MAX_LIST_NESTING, and Mesa's
# Trace commands that draw or write pixels (dropped before --frames' first frame); the others set state.
ACTIONS = ("begin", "vertex", "end", "draw_arrays", "draw_elements", "clear", "accum", "draw_pixels",
           "draw_raster_pixels", "swap")
SKIPPED = re.compile(r"^(gl(Get|Is)[A-Z]\w*|glFlush|glFinish|glReadPixels|glHint|glGenTextures\w*|glGenBuffers"
                     r"|glDeleteBuffers|glEdgeFlag\w*|glAreTexturesResident\w*|glPrioritizeTextures\w*"
                     r"|glDebugMessage\w*|glObjectLabel|glPushDebugGroup|glPopDebugGroup|(glX|egl|wgl|CGL)\w*)$")
# Texture commands the importer follows as they execute (Importer.texture_command): bind_texture with the
# program's texture name, and importer-only ones (their names start with _) that are never written.
TEXTURE_OBJECT_COMMANDS = ("bind_texture", "tex_image_2d", "generate_mipmap", "_tex_sub_image", "_tex_level_unknown",
                           "_generate_mipmap_auto")
SWAPS = ("glXSwapBuffers", "eglSwapBuffers", "wglSwapBuffers", "CGLFlushDrawable")


@dataclass
class Summary:
    """What an import did: counts, and every unmodelled call (name -> [count, first call number])."""

    calls: int = 0
    commands: int = 0
    frames: int = 0
    skipped: dict = field(default_factory=dict)
    unmodelled: dict = field(default_factory=dict)
    window: tuple = (0, 0)

    def lines(self, capture: str, out: str) -> list[str]:
        w, h = self.window
        lines = [f"archsim import: {capture} -> {out} ({self.calls} calls, {self.commands} commands, "
                 f"{self.frames} frame{'s' if self.frames != 1 else ''}, {w}x{h} window)"]
        if self.skipped:
            top = sorted(self.skipped.items(), key=lambda kv: -kv[1])
            lines.append(f"  skipped     {sum(self.skipped.values())} calls without effect on the image ("
                         + ", ".join(f"{n} {c}" for n, c in top[:6]) + (", ..." if len(top) > 6 else "") + ")")
        if self.unmodelled:
            lines.append(f"  unmodelled  {sum(c for c, _ in self.unmodelled.values())} calls that can change "
                         f"the image are not in the trace (--strict refuses them):")
            width = max(len(name) for name in self.unmodelled)
            lines.append(f"    {'call':<{width}}  {'count':>7}  first call")
            for name, (count, first) in sorted(self.unmodelled.items(), key=lambda kv: kv[1][1]):
                lines.append(f"    {name:<{width}}  {count:>7}  {first}")
        return lines


@dataclass
class TextureObject:
    """What the importer knows of one of the program's GL_TEXTURE_2D objects: its name in the trace (a name
    the program deletes and binds again is a new object, so it gets a new trace name), the levels whose image
    it knows exactly (level -> (format, image) as the trace has them), whether the trace gives it a level 0
    (generate_mipmap needs one) and SGIS_generate_mipmap's GL_GENERATE_MIPMAP."""

    name: int
    images: dict = field(default_factory=dict)
    has_base: bool = False
    generate_mipmap: bool = False


@dataclass
class ClientArray:
    size: int
    kind: str  # gl.TYPES value
    stride: int
    data: bytes | None  # None: in a buffer object (not modelled)


class Importer:
    """Translates calls into (command, args, call) triples; the state the translation needs."""

    def __init__(self, shown: str, frames: tuple[int, int | None] = (0, None), strict: bool = False):
        self.shown, self.strict = shown, strict
        self.first_frame, self.end_frame = frames
        self.out: list[tuple[str, tuple, Call]] = []
        self.summary = Summary()
        self.frame = 0
        self.done = False
        self.call: Call | None = None
        self.arrays: dict[str, ClientArray] = {}
        self.enabled_arrays: set[str] = set()
        self.buffers_bound: set[int] = set()
        self.unpack = dict(gl.UNPACK_DEFAULTS)
        self.other_caps: set[int] = set()  # enabled unmodelled caps
        self.texture_unit = self.client_unit = 0  # glActiveTexture's and glClientActiveTexture's, from 0
        self.texture_objects: dict[int, TextureObject] = {0: TextureObject(0)}  # by the program's name
        self.bound_texture = 0  # the program's name of unit 0's GL_TEXTURE_2D binding
        self.texture_names = 0  # the last trace name given to a texture object
        self.lists: dict[int, list] = {}
        self.list_base = 0
        self.compiling: tuple[int, int, list] | None = None  # (list, mode, entries)
        self.nesting = 0
        self.skip_primitive = False
        self.matrix_mode: int | None = 0x1700  # GL_MODELVIEW; None: a mode archsim does not model
        self.window: tuple[int, int] | None = None

    # --- what a call becomes
    def emit(self, name: str, *args) -> None:
        """A trace command from the current call: into the list being compiled, and executed unless the
        list is compiled only."""
        if self.compiling is not None:
            self.compiling[2].append(("cmd", name, args, self.call))
            if self.compiling[1] == gl.COMPILE:
                return
        self.execute(name, args, self.call)

    def execute(self, name: str, args: tuple, call: Call) -> None:
        if name in TEXTURE_OBJECT_COMMANDS:
            for name, args in self.texture_command(name, args, call):
                self.output(name, args, call)
        else:
            self.output(name, args, call)

    def output(self, name: str, args: tuple, call: Call) -> None:
        if self.frame < self.first_frame and name in ACTIONS:
            if name == "swap":
                self.frame += 1
            return
        self.out.append((name, args, call))
        if name == "swap":
            self.frame += 1
            if self.end_frame is not None and self.frame >= self.end_frame:
                self.done = True

    def unmodelled(self, what: str | None = None, call: Call | None = None) -> None:
        """The current call (or `call`, of a display list being executed) is left out, as `what`."""
        call = call or self.call
        name = what or call.name
        if self.strict:
            raise CaptureError(f"{self.shown}: call {call.no}: {name} is not modelled by archsim (--strict; "
                               f"without it the call is left out and listed in the summary)")
        entry = self.summary.unmodelled.setdefault(name, [0, call.no])
        entry[0] += 1

    def skip(self) -> None:
        self.summary.skipped[self.call.name] = self.summary.skipped.get(self.call.name, 0) + 1

    def fail(self, what: str):
        raise CaptureError(f"{self.shown}: call {self.call.no}: {self.call.name}: {what}")

    # --- the calls
    def feed(self, call: Call) -> None:
        self.call = call
        self.summary.calls += 1
        found = _handler(call.name)
        if found is None:
            if call.name in SWAPS:
                self.emit("swap")
            elif SKIPPED.match(call.name):
                self.skip()
            else:
                self.unmodelled()
            return
        fn, groups = found
        try:
            fn(self, call, *groups)
        except _Unmodelled as e:
            self.unmodelled(str(e))
        except (TypeError, IndexError, KeyError, ValueError) as e:
            if isinstance(e, KeyError) and e.args and isinstance(e.args[0], int):
                self.unmodelled(f"{call.name}({gl.enum_name(e.args[0])})")
                return
            self.fail(f"cannot be imported: {e} (its arguments: {_brief(call.args)})")

    def call_list(self, number: int) -> None:
        """Execute display list `number` (a list not defined is nothing, as in GL)."""
        if self.nesting >= MAX_LIST_NESTING:
            return  # GL: calls nested deeper than GL_MAX_LIST_NESTING are ignored
        self.nesting += 1
        for entry in self.lists.get(number, ()):
            if entry[0] == "call":
                self.call_list(entry[1])
            else:
                _, name, args, call = entry
                self.execute(name, args, call)
        self.nesting -= 1

    # --- texture objects
    def texture_command(self, name: str, args: tuple, call: Call) -> list[tuple[str, tuple]]:
        """A texture command as it executes (in the order of the program, display lists expanded): the
        commands it becomes, with what the importer knows of the bound texture object updated."""
        obj = self.texture_objects[self.bound_texture]
        if name == "bind_texture":  # a name not in use makes a new object (GL 1.1 section 3.8.8)
            if args[0] not in self.texture_objects:
                self.texture_names += 1
                self.texture_objects[args[0]] = TextureObject(self.texture_names)
            self.bound_texture = args[0]
            return [(name, (self.texture_objects[args[0]].name,))]
        if name == "_tex_level_unknown":  # an unmodelled glTexImage2D: the trace keeps what it had
            obj.images.pop(args[0], None)
            return []
        if name == "_generate_mipmap_auto":
            obj.generate_mipmap = args[0]
            return []
        if name == "generate_mipmap":
            if not obj.has_base:  # GL: no level 0 image, nothing to make the others from
                self.unmodelled(f"{call.name} (the texture has no level 0 image in the trace)", call)
                return []
            obj.images = {level: v for level, v in obj.images.items() if level == 0}
            return [(name, args)]
        if name == "_tex_sub_image":  # merged into the level's image, if the importer knows it exactly
            level, x, y, pixels = args
            if level not in obj.images:
                self.unmodelled(f"{call.name} (into a level whose image the trace does not hold exactly)", call)
                return []
            fmt, image = obj.images[level]
            h, w = pixels.shape[:2]
            if x < 0 or y < 0 or x + w > image.shape[1] or y + h > image.shape[0]:
                self.unmodelled(f"{call.name} (outside the level's image: a GL error)", call)
                return []
            image = image.copy()
            image[y:y + h, x:x + w] = gl.texel_components(pixels, image.shape[2])
            name, args = "tex_image_2d", (level, fmt, image)
        level, fmt, image = args  # tex_image_2d
        obj.images[level] = (fmt, image)
        obj.has_base |= level == 0
        if level == 0 and obj.generate_mipmap:  # SGIS_generate_mipmap: the base level changed
            return [(name, args)] + self.texture_command("generate_mipmap", (), call)
        return [(name, args)]

    def delete_textures(self, names) -> None:
        """glDeleteTextures (at once, even while a list is compiled): the names' objects are gone, and a
        deleted bound texture leaves the default texture 0 bound."""
        for n in names:
            if n and self.texture_objects.pop(n, None) is not None and self.bound_texture == n:
                self.bound_texture = 0
                self.output("bind_texture", (0,), self.call)

    # --- client arrays
    def array_data(self, count: int) -> dict:
        """The enabled vertex, colour, normal and texture coordinate arrays' first `count` elements, as the
        trace takes them (integer texture coordinates are converted as they are, like vertices)."""
        out = {}
        for key in ("vertex", "color", "normal", "texcoord"):
            if key not in self.enabled_arrays:
                continue
            a = self.arrays.get(key)
            if a is None or a.data is None:
                raise _Unmodelled(f"{self.call.name} (a {key} array in a buffer object)" if a else
                                  f"{self.call.name} (the {key} array was never given)")
            rows = gl.array_rows(a.data, a.size, a.kind, a.stride, count)
            out[key] = rows.astype(np.float64) if key in ("vertex", "texcoord") else gl.normalised(rows, a.kind)
        if "vertex" not in out:
            raise _Unmodelled(f"{self.call.name} (without GL_VERTEX_ARRAY)")
        return out


class _Unmodelled(Exception):
    """Raised inside a handler: the call is unmodelled, with this description."""


Handler = Callable[..., None]  # handler(importer, call, *groups of its family's pattern)
HANDLERS: dict[str, Handler] = {}
# Families of suffix forms (glVertex3fv, glColor4ub, ...): (regex, handler), the regex's groups passed on
FAMILIES: list[tuple[re.Pattern, Handler]] = []
_resolved: dict[str, tuple[Handler, tuple] | None] = {}


def handles(*names: str):
    def register(fn):
        for name in names:
            HANDLERS[name] = fn
        return fn
    return register


def family(pattern: str):
    def register(fn):
        FAMILIES.append((re.compile(pattern), fn))
        return fn
    return register


def _handler(name: str) -> tuple[Handler, tuple] | None:
    """The handler of a GL entry point and its family's groups (cached: a capture repeats few names)."""
    if name not in _resolved:
        found = (HANDLERS[name], ()) if name in HANDLERS else None
        for pattern, fn in FAMILIES if found is None else ():
            m = pattern.fullmatch(name)
            if m:
                found = (fn, m.groups())
                break
        _resolved[name] = found
    return _resolved[name]


def _brief(args) -> str:
    text = repr([f"blob({len(a)})" if isinstance(a, bytes) else a for a in args])
    return text if len(text) < 80 else text[:77] + "..."


def _components(call: Call, count: int | None, skip: int = 0) -> list:
    """A call's numbers after its first `skip` arguments: its scalar arguments, or the one array of a v form."""
    args = call.args[skip:]
    values = args[0] if len(args) == 1 and isinstance(args[0], list) else args
    return list(values if count is None else values[:count])


def import_capture(path: str | Path, out: str | Path, frames: tuple[int, int | None] = (0, None),
                   strict: bool = False) -> Summary:
    """Import a capture into the trace `out` (and its .npz); nothing is written if it fails."""
    from archsim.capture import handlers  # noqa: F401  (registers the handlers)

    shown = str(path)
    capture = read_capture(path)
    imp = Importer(shown, frames, strict)
    for call in capture.calls:
        if imp.done:
            break
        imp.feed(call)
    if imp.window is None:
        raise CaptureError(f"{shown}: no glViewport in the capture, so the window's size is unknown")
    meta = {"source": "apitrace", "capture": Path(path).name, "apitrace_version": capture.version,
            "calls": imp.summary.calls, "unmodelled": {k: v for k, v in imp.summary.unmodelled.items()},
            **({"frames": [frames[0], frames[1]]} if frames != (0, None) else {}),
            **({"program": capture.properties["process.name"]} if "process.name" in capture.properties else {})}
    writer = TraceWriter(out, imp.window, description=f"imported by archsim import from {Path(path).name}", meta=meta)
    for name, args, call in imp.out:
        try:
            writer.cmd(name, *args)
        except TraceError as e:
            message = str(e).split(": ", 2)[-1]
            raise CaptureError(f"{shown}: call {call.no}: {call.name} imports as {name}, which archsim refuses: "
                               f"{message}") from None
    writer.close()
    imp.summary.commands, imp.summary.frames, imp.summary.window = len(imp.out), imp.frame, imp.window
    return imp.summary


def parse_frames(text: str | None) -> tuple[int, int | None]:
    """--frames A:B (either side may be left out) as (first, end); CaptureError if malformed."""
    if text is None:
        return 0, None
    m = re.fullmatch(r"\s*(\d*)\s*:\s*(\d*)\s*", text)
    if not m:
        raise CaptureError(f"--frames: expected A:B (frames A to B-1, counting from 0), got {text!r}")
    first = int(m.group(1)) if m.group(1) else 0
    end = int(m.group(2)) if m.group(2) else None
    if end is not None and end <= first:
        raise CaptureError(f"--frames: {text!r} selects no frame (B must be greater than A)")
    return first, end
