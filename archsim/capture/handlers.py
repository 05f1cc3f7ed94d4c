"""The GL 1.x calls archsim models, each as the trace commands it becomes (importer.py says how they are used).

One function per entry point, or per family of suffix forms (glVertex2s ... glVertex4dv: the
pattern's groups are the count and the type letter). Numbers go into the trace as GL keeps them:
vertex and raster positions, matrices and light positions unchanged (the machine rounds them to
float32 as the GL does), integer colours and normals normalised as gl.normalised says. GL's own
clamps of arguments are applied where the trace format would refuse the unclamped value (the depth
range and clear depth to [0, 1], the stencil reference and masks to the 8 stencil planes). Texture
coordinates and texgen planes are not normalised (GL converts their integers as they are); border and
environment colours are. Texturing is translated for GL_TEXTURE_2D on texture unit 0, the one archsim
models; a call on another target or unit is unmodelled, each in the summary with its unit.
"""

from __future__ import annotations

from archsim.capture import gl
from archsim.capture.apitrace import Call, Pointer
from archsim.capture.importer import (
    ClientArray,
    Importer,
    _components,
    _Unmodelled,
    family,
    handles,
)
from archsim.core import trace

# ------------------------------------------------------------------------------------ window and viewport


@handles("glViewport")
def _viewport(imp: Importer, call: Call):
    x, y, w, h = call.args[:4]
    if imp.window is None:
        imp.window = (x + w, y + h)
    if w > 0 and h > 0:
        imp.emit("viewport", x, y, w, h)


@handles("glScissor")
def _scissor(imp: Importer, call: Call):
    x, y, w, h = call.args[:4]
    if w >= 0 and h >= 0:
        imp.emit("scissor", x, y, w, h)


@handles("glDepthRange", "glDepthRangef")
def _depth_range(imp: Importer, call: Call):
    imp.emit("depth_range", *(min(max(float(v), 0.0), 1.0) for v in call.args[:2]))


# ------------------------------------------------------------------------------------ matrices


def _enum_command(imp: Importer, call: Call, command: str, table: dict, names: dict, *leading,
                  value=None, shown: str = "") -> bool:
    """`command` with the `leading` arguments and a GL enum (the call's first argument unless `value` is given)
    as table maps it; an enum the table lacks is unmodelled (named from names, after `shown`) and False is
    returned."""
    value = call.args[0] if value is None else value
    if value not in table:
        imp.unmodelled(f"{call.name}({shown}{gl.enum_name(value, names)})")
        return False
    imp.emit(command, *leading, table[value])
    return True


@handles("glMatrixMode")
def _matrix_mode(imp: Importer, call: Call):
    ok = _enum_command(imp, call, "matrix_mode", gl.MATRIX_MODES, {0x1800: "GL_COLOR"})
    imp.matrix_mode = call.args[0] if ok else None


def _matrix(imp: Importer, name: str, *args) -> None:
    """A matrix command, unless the matrix mode is one archsim does not model (its ops change nothing here);
    the texture matrix is the active texture unit's."""
    if imp.matrix_mode == gl.TEXTURE_MATRIX:
        _unit0(imp)
    if imp.matrix_mode is not None:
        imp.emit(name, *args)


@handles("glLoadIdentity")
def _load_identity(imp, call):
    _matrix(imp, "load_identity")


@handles("glPushMatrix")
def _push(imp, call):
    _matrix(imp, "push_matrix")


@handles("glPopMatrix")
def _pop(imp, call):
    _matrix(imp, "pop_matrix")


@family(r"gl(Load|Mult)(Transpose)?Matrix(?:f|d)(?:ARB)?")
def _load_matrix(imp, call, op, transpose):
    m = [float(v) for v in call.args[0]]
    if transpose:
        m = [m[4 * c + r] for r in range(4) for c in range(4)]
    _matrix(imp, "load_matrix" if op == "Load" else "mult_matrix", m)


@family(r"gl(Translate|Scale)(?:f|d)")
def _translate(imp, call, op):
    _matrix(imp, op.lower(), *(float(v) for v in call.args[:3]))


@family(r"glRotate(?:f|d)")
def _rotate(imp, call):
    _matrix(imp, "rotate", *(float(v) for v in call.args[:4]))


@handles("glFrustum", "glOrtho")
def _projection(imp, call):
    _matrix(imp, call.name[2:].lower(), *(float(v) for v in call.args[:6]))


# ------------------------------------------------------------------------------------ immediate mode


@handles("glBegin")
def _begin(imp, call):
    imp.skip_primitive = not _enum_command(imp, call, "begin", gl.PRIMITIVES, gl.UNDRAWN_PRIMITIVES)


@handles("glEnd")
def _end(imp, call):
    if not imp.skip_primitive:
        imp.emit("end")
    imp.skip_primitive = False


@family(r"glVertex([234])(s|i|f|d)v?")
def _vertex(imp, call, count, kind):
    if not imp.skip_primitive:
        imp.emit("vertex", *(float(v) for v in _components(call, int(count))))


@family(r"glColor([34])(b|s|i|f|d|ub|us|ui)v?")
def _colour(imp, call, count, kind):
    imp.emit("color", *gl.normalised(_components(call, int(count)), kind).tolist())


@family(r"glNormal3(b|s|i|f|d)v?")
def _normal(imp, call, kind):
    imp.emit("normal", *gl.normalised(_components(call, 3), kind).tolist())


@family(r"glTexCoord([1234])(s|i|f|d)v?")
def _tex_coord(imp, call, count, kind):
    imp.emit("tex_coord", *(float(v) for v in _components(call, int(count))))


@family(r"glMultiTexCoord([1234])(s|i|f|d)v?(?:ARB)?")
def _multi_tex_coord(imp, call, count, kind):
    if call.args[0] != gl.TEXTURE0:
        raise _Unmodelled(f"{call.name} (texture unit {call.args[0] - gl.TEXTURE0})")
    imp.emit("tex_coord", *(float(v) for v in _components(call, int(count), skip=1)))


@family(r"glRasterPos([234])(s|i|f|d)v?")
def _raster_pos(imp, call, count, kind):
    imp.emit("raster_pos", *(float(v) for v in _components(call, int(count))))


# ------------------------------------------------------------------------------------ client arrays


@handles("glEnableClientState", "glDisableClientState")
def _client_state(imp, call):
    key = gl.CLIENT_ARRAYS.get(call.args[0])
    if key is None:
        raise _Unmodelled(f"{call.name}({gl.enum_name(call.args[0])})")
    if key == "texcoord":
        _unit0(imp, client=True, what=f"{call.name}(GL_TEXTURE_COORD_ARRAY)")
    (imp.enabled_arrays.add if call.name == "glEnableClientState" else imp.enabled_arrays.discard)(key)


def _pointer(imp: Importer, key: str, size: int, kind: int, stride: int, pointer) -> None:
    if gl.ARRAY_BUFFER_BINDINGS[0] in imp.buffers_bound or not isinstance(pointer, (bytes, type(None))):
        imp.arrays[key] = ClientArray(size, gl.TYPES.get(kind, "f"), stride, None)
    else:
        imp.arrays[key] = ClientArray(size, gl.TYPES[kind], stride, pointer or b"")


@handles("glVertexPointer", "glColorPointer")
def _vertex_pointer(imp, call):
    size, kind, stride, pointer = call.args[:4]
    _pointer(imp, "vertex" if call.name == "glVertexPointer" else "color", size, kind, stride, pointer)


@handles("glNormalPointer")
def _normal_pointer(imp, call):
    kind, stride, pointer = call.args[:3]
    _pointer(imp, "normal", 3, kind, stride, pointer)


@handles("glTexCoordPointer")
def _tex_pointer(imp, call):
    _unit0(imp, client=True)
    size, kind, stride, pointer = call.args[:4]
    _pointer(imp, "texcoord", size, kind, stride, pointer)


@handles("glBindBuffer", "glBindBufferARB")
def _bind_buffer(imp, call):
    target, buffer = call.args[:2]
    (imp.buffers_bound.add if buffer else imp.buffers_bound.discard)(target)
    if buffer:
        imp.unmodelled(f"glBindBuffer({gl.enum_name(target, {0x8892: 'GL_ARRAY_BUFFER'})})")


def _primitive(imp: Importer, mode: int) -> str:
    if mode not in gl.PRIMITIVES:
        raise _Unmodelled(f"{imp.call.name}({gl.enum_name(mode, gl.UNDRAWN_PRIMITIVES)})")
    return gl.PRIMITIVES[mode]


@handles("glDrawArrays", "glDrawArraysEXT")
def _draw_arrays(imp, call):
    mode, first, count = call.args[:3]
    primitive = _primitive(imp, mode)
    if count <= 0:
        return
    arrays = {k: v[first:first + count] for k, v in imp.array_data(first + count).items()}
    imp.emit("draw_arrays", primitive, arrays)


def _draw_indexed(imp: Importer, mode: int, count: int, kind: int, indices) -> None:
    primitive = _primitive(imp, mode)
    if count <= 0:
        return
    if not isinstance(indices, bytes) or gl.ARRAY_BUFFER_BINDINGS[1] in imp.buffers_bound:
        raise _Unmodelled(f"{imp.call.name} (indices in a buffer object)")
    idx = gl.array_rows(indices, 1, gl.TYPES[kind], 0, count)[:, 0].astype("int64")
    imp.emit("draw_elements", primitive, idx, imp.array_data(int(idx.max()) + 1))


@handles("glDrawElements")
def _draw_elements(imp, call):
    _draw_indexed(imp, *call.args[:4])


@handles("glDrawRangeElements", "glDrawRangeElementsEXT")
def _draw_range_elements(imp, call):
    mode, _, _, count, kind, indices = call.args[:6]
    _draw_indexed(imp, mode, count, kind, indices)


@handles("glArrayElement", "glArrayElementEXT")
def _array_element(imp, call):
    """apitrace does not record the user memory glArrayElement reads (it warns "user arrays with
    glArrayElement not supported"), so the capture does not hold the vertex."""
    raise _Unmodelled("glArrayElement (apitrace records no user arrays for it)")


# ------------------------------------------------------------------------------------ per-fragment state


@handles("glEnable", "glDisable")
def _enable(imp, call):
    cap, on = call.args[0], call.name == "glEnable"
    if cap in gl.UNIT_CAPS and imp.texture_unit and not on:
        imp.skip()  # back to what archsim models, or never enabled (the enable is in the summary)
    elif cap in gl.CAPS:
        if cap in gl.UNIT_CAPS:
            _unit0(imp, what=f"{call.name}({gl.enum_name(cap, gl.CAPS)})")
        imp.emit("enable" if on else "disable", gl.CAPS[cap])
    elif cap in gl.NO_EFFECT_CAPS:
        imp.skip()
    elif on:
        imp.other_caps.add(cap)
        imp.unmodelled(f"glEnable({gl.enum_name(cap, gl.OTHER_CAPS)})")
    else:  # back to what archsim models (the enable is in the summary), or a cap that was never enabled
        imp.other_caps.discard(cap)
        imp.skip()


@handles("glDepthFunc")
def _depth_func(imp, call):
    imp.emit("depth_func", gl.COMPARE[call.args[0]])


@handles("glDepthMask")
def _depth_mask(imp, call):
    imp.emit("depth_mask", bool(call.args[0]))


@handles("glStencilFunc")
def _stencil_func(imp, call):
    func, ref, mask = call.args[:3]
    imp.emit("stencil_func", gl.COMPARE[func], min(max(int(ref), 0), 255), int(mask) & 0xFF)


@handles("glStencilOp")
def _stencil_op(imp, call):
    imp.emit("stencil_op", *(gl.STENCIL_OPS[v] for v in call.args[:3]))


@handles("glStencilMask")
def _stencil_mask(imp, call):
    imp.emit("stencil_mask", int(call.args[0]) & 0xFF)


@handles("glBlendFunc")
def _blend_func(imp, call):
    imp.emit("blend_func", *(gl.BLEND_FACTORS[v] for v in call.args[:2]))


@handles("glColorMask")
def _colour_mask(imp, call):
    imp.emit("color_mask", *(bool(v) for v in call.args[:4]))


@handles("glShadeModel")
def _shade_model(imp, call):
    imp.emit("shade_model", gl.SHADE_MODELS[call.args[0]])


@handles("glCullFace")
def _cull_face(imp, call):
    imp.emit("cull_face", gl.FACES[call.args[0]])


@handles("glFrontFace")
def _front_face(imp, call):
    imp.emit("front_face", gl.WINDINGS[call.args[0]])


# ------------------------------------------------------------------------------------ lighting


def _values(call: Call, index: int, kind: str, colour: bool) -> list[float]:
    """The parameter values of a glLight/glMaterial/glLightModel call (scalar or v form); integer
    colours normalised (GL 1.1 section 2.13.2), other integers taken as they are."""
    value = call.args[index]
    values = value if isinstance(value, list) else [value]
    if kind == "i" and colour:
        return gl.normalised(values, "i").tolist()
    return [float(v) for v in values]


@family(r"glLight(f|i)v?")
def _light(imp, call, kind):
    light, pname = call.args[:2]
    if not 0x4000 <= light < 0x4008:
        raise _Unmodelled(f"{call.name}({gl.enum_name(light)})")
    param = gl.LIGHT_PARAMS[pname]
    values = _values(call, 2, kind, param in gl.COLOUR_PARAMS)
    imp.emit("light", light - 0x4000, param, values[:trace.LIGHT_PARAMS[param]])


@family(r"glLightModel(f|i)v?")
def _light_model(imp, call, kind):
    pname = call.args[0]
    if pname == gl.LIGHT_MODEL_COLOR_CONTROL:
        if _values(call, 1, kind, False)[0] != gl.SINGLE_COLOR:
            raise _Unmodelled(f"{call.name}(GL_LIGHT_MODEL_COLOR_CONTROL, GL_SEPARATE_SPECULAR_COLOR)")
        return
    param = gl.LIGHT_MODEL_PARAMS[pname]
    values = _values(call, 1, kind, param == "ambient")
    imp.emit("light_model", param, values[:trace.LIGHT_MODEL_PARAMS[param]])


@family(r"glMaterial(f|i)v?")
def _material(imp, call, kind):
    face, pname = call.args[:2]
    param = gl.MATERIAL_PARAMS[pname]
    values = _values(call, 2, kind, param in gl.COLOUR_PARAMS)
    imp.emit("material", gl.FACES[face], param, values[:trace.MATERIAL_PARAMS[param]])


@handles("glColorMaterial")
def _colour_material(imp, call):
    face, mode = call.args[:2]
    imp.emit("color_material", gl.FACES[face], gl.COLOR_MATERIAL_MODES[mode])


# ------------------------------------------------------------------------------------ framebuffer


@handles("glClear")
def _clear(imp, call):
    mask = call.args[0]
    buffers = [name for bit, name in gl.CLEAR_BITS if mask & bit]
    if buffers:
        imp.emit("clear", buffers)


@handles("glClearColor", "glClearAccum")
def _clear_colour(imp, call):
    imp.emit("clear_color" if call.name == "glClearColor" else "clear_accum", *(float(v) for v in call.args[:4]))


@handles("glClearDepth", "glClearDepthf")
def _clear_depth(imp, call):
    imp.emit("clear_depth", min(max(float(call.args[0]), 0.0), 1.0))


@handles("glClearStencil")
def _clear_stencil(imp, call):
    imp.emit("clear_stencil", int(call.args[0]) & 0xFF)


@handles("glAccum")
def _accum(imp, call):
    op, value = call.args[:2]
    imp.emit("accum", gl.ACCUM_OPS[op], float(value))


@handles("glDrawBuffer", "glReadBuffer")
def _buffer(imp, call):
    buffer = gl.BUFFERS.get(call.args[0])
    if buffer is None:
        raise _Unmodelled(f"{call.name}({gl.enum_name(call.args[0], {0: 'GL_NONE'})})")
    if call.name == "glReadBuffer" and buffer == "front_and_back":
        raise _Unmodelled(f"{call.name}(GL_FRONT_AND_BACK)")
    imp.emit("draw_buffer" if call.name == "glDrawBuffer" else "read_buffer", buffer)


@handles("glPixelStorei", "glPixelStoref")
def _pixel_store(imp, call):
    pname, value = call.args[:2]
    if pname in gl.UNPACK:
        imp.unpack[gl.UNPACK[pname]] = int(value)
    elif pname in gl.PACK:
        imp.skip()  # glReadPixels' layout
    else:
        raise _Unmodelled(f"glPixelStore({gl.enum_name(pname)})")


def _pixels(imp: Importer, call: Call, width: int, height: int, fmt: int, kind: int, pixels, formats: dict):
    """The unsigned-byte image (height, width, components) a call reads from user memory through the
    GL_UNPACK_* state, formats mapping its pixel formats to their components; None if it is empty."""
    if fmt not in formats or kind != gl.UNSIGNED_BYTE:
        raise _Unmodelled(f"{call.name} (format {gl.enum_name(fmt, gl.FORMAT_NAMES)}, type "
                          f"{gl.enum_name(kind, gl.TYPE_NAMES)})")
    if pixels is None and gl.PIXEL_UNPACK_BUFFER not in imp.buffers_bound:
        raise _Unmodelled(f"{call.name} (no pixels: a null pointer)")
    if not isinstance(pixels, bytes) or gl.PIXEL_UNPACK_BUFFER in imp.buffers_bound:
        raise _Unmodelled(f"{call.name} (pixels in a buffer object)")
    if width <= 0 or height <= 0:
        return None
    return gl.pixel_rows(pixels, width, height, formats[fmt], imp.unpack)


@handles("glDrawPixels")
def _draw_pixels(imp, call):
    width, height, fmt, kind, pixels = call.args[:5]
    image = _pixels(imp, call, width, height, fmt, kind, pixels, gl.PIXEL_FORMATS)
    if image is not None:
        imp.emit("draw_raster_pixels", image)


# ------------------------------------------------------------------------------------ texturing


def _unit0(imp: Importer, client: bool = False, what: str | None = None) -> None:
    """Unmodelled unless the active texture unit (the client one for client arrays) is unit 0, archsim's."""
    unit = imp.client_unit if client else imp.texture_unit
    if unit:
        raise _Unmodelled(f"{what or imp.call.name} (texture unit {unit})")


def _texture_2d(imp: Importer, call: Call) -> None:
    """Unmodelled unless the call's target (its first argument) is unit 0's GL_TEXTURE_2D."""
    if call.args[0] != gl.TEXTURE_2D:
        raise _Unmodelled(f"{call.name}({gl.enum_name(call.args[0], gl.TEXTURE_TARGETS)})")
    _unit0(imp)


def _enum_value(value):
    """An enum given as a number of a float form (glTexParameterf(..., GL_LINEAR)) as the integer it is."""
    return int(value) if float(value).is_integer() else value


@handles("glActiveTexture", "glActiveTextureARB", "glClientActiveTexture", "glClientActiveTextureARB")
def _active_texture(imp, call):
    """The unit later texture calls apply to; calls on a unit but 0 are unmodelled (each in the summary)."""
    setattr(imp, "client_unit" if "Client" in call.name else "texture_unit", call.args[0] - gl.TEXTURE0)
    imp.skip()


@handles("glBindTexture", "glBindTextureEXT")
def _bind_texture(imp, call):
    _texture_2d(imp, call)
    imp.emit("bind_texture", int(call.args[1]))  # the trace's name for it: Importer.texture_command


@handles("glDeleteTextures", "glDeleteTexturesEXT")
def _delete_textures(imp, call):
    n, names = call.args[:2]
    if not isinstance(names, list):
        raise _Unmodelled(f"{call.name} (texture names not recorded)")
    imp.delete_textures(names[:n])


def _power_of_two(side: int) -> bool:
    return 1 <= side <= 1 << trace.MAX_TEXTURE_LEVEL and not side & (side - 1)


@handles("glTexImage2D", "glTexImage2DEXT")
def _tex_image_2d(imp, call):
    target, level, internal, width, height, border, fmt, kind, pixels = call.args[:9]
    if target == gl.PROXY_TEXTURE_2D:
        imp.skip()  # a query of whether the image would fit
        return
    _texture_2d(imp, call)
    try:
        base = gl.TEXTURE_INTERNAL_FORMATS.get(internal)
        if base is None:
            raise _Unmodelled(f"{call.name} (internal format {gl.enum_name(internal, gl.FORMAT_NAMES)})")
        if border:
            raise _Unmodelled(f"{call.name} (a border)")
        if not 0 <= level <= trace.MAX_TEXTURE_LEVEL:
            raise _Unmodelled(f"{call.name} (level {level})")
        if not (_power_of_two(width) and _power_of_two(height)):
            raise _Unmodelled(f"{call.name} (sides not powers of two)")
        image = _pixels(imp, call, width, height, fmt, kind, pixels, gl.TEXTURE_PIXEL_FORMATS)
    except _Unmodelled:
        imp.emit("_tex_level_unknown", level)
        raise
    imp.emit("tex_image_2d", level, base, gl.texel_components(image, trace.TEXTURE_FORMATS[base]))


@handles("glTexSubImage2D", "glTexSubImage2DEXT")
def _tex_sub_image_2d(imp, call):
    target, level, x, y, width, height, fmt, kind, pixels = call.args[:9]
    _texture_2d(imp, call)
    image = _pixels(imp, call, width, height, fmt, kind, pixels, gl.TEXTURE_PIXEL_FORMATS)
    if image is None:
        imp.skip()  # an empty rectangle
    else:
        imp.emit("_tex_sub_image", level, x, y, image)  # merged as it executes: Importer.texture_command


@handles("glGenerateMipmap", "glGenerateMipmapEXT")
def _generate_mipmap(imp, call):
    _texture_2d(imp, call)
    imp.execute("generate_mipmap", (), call)  # at once: GL 3.0 section 5.4 does not compile it into lists


@family(r"glTexParameter(i|f)v?")
def _tex_parameter(imp, call, kind):
    _texture_2d(imp, call)
    pname = call.args[1]
    if pname == gl.TEXTURE_BORDER_COLOR:
        _colour_of(imp, call, kind, "tex_border_color")
        return
    value = _enum_value(_values(call, 2, kind, False)[0])
    if pname == gl.GENERATE_MIPMAP:
        imp.emit("_generate_mipmap_auto", bool(value))
    elif pname in gl.NO_EFFECT_TEXTURE_PARAMS:
        imp.skip()
    elif pname not in gl.TEXTURE_PARAMS:
        raise _Unmodelled(f"{call.name}({gl.enum_name(pname, gl.OTHER_TEXTURE_PARAMS)})")
    else:
        param, table = gl.TEXTURE_PARAMS[pname]
        _enum_command(imp, call, "tex_parameter", table, {**gl.TEXTURE_FILTERS, **gl.OTHER_TEXTURE_WRAPS}, param,
                      value=value, shown=f"GL_TEXTURE_{param.upper()}, ")


def _colour_of(imp: Importer, call: Call, kind: str, command: str) -> None:
    """A colour parameter (the third argument, 4 values, integers normalised) as `command`."""
    values = _values(call, 2, kind, True)
    if len(values) < 4:
        raise _Unmodelled(f"{call.name}({gl.enum_name(call.args[1], gl.COLOUR_PNAMES)}) (one value: a GL error)")
    imp.emit(command, *values[:4])


@family(r"glTexEnv(i|f)v?")
def _tex_env(imp, call, kind):
    target, pname = call.args[:2]
    _unit0(imp)
    if target != gl.TEXTURE_ENV or pname not in (gl.TEXTURE_ENV_MODE, gl.TEXTURE_ENV_COLOR):
        raise _Unmodelled(f"{call.name}({gl.enum_name(target if target != gl.TEXTURE_ENV else pname, gl.OTHER_TEXTURE_ENV)})")
    if pname == gl.TEXTURE_ENV_COLOR:
        _colour_of(imp, call, kind, "tex_env_color")
    else:
        _enum_command(imp, call, "tex_env", gl.TEXTURE_ENV_MODES, gl.OTHER_TEXTURE_ENV,
                      value=_enum_value(_values(call, 2, kind, False)[0]))


@family(r"glTexGen(i|f|d)v?")
def _tex_gen(imp, call, kind):
    coord, pname = call.args[:2]
    _unit0(imp)
    c = gl.TEXGEN_COORDS[coord]
    values = _values(call, 2, kind, False)
    if pname == gl.TEXGEN_MODE:
        mode = _enum_value(values[0])
        if gl.TEXGEN_MODES.get(mode) == "sphere_map" and c in "rq":
            raise _Unmodelled(f"{call.name}(GL_{c.upper()}, GL_SPHERE_MAP) (a GL error)")
        _enum_command(imp, call, "tex_gen", gl.TEXGEN_MODES, gl.OTHER_TEXGEN_MODES, c, value=mode,
                      shown=f"GL_{c.upper()}, ")
    elif pname in gl.TEXGEN_PLANES and len(values) >= 4:
        imp.emit("tex_gen_plane", c, gl.TEXGEN_PLANES[pname], values[:4])
    else:
        raise _Unmodelled(f"{call.name}({gl.enum_name(pname, {0x2501: 'GL_OBJECT_PLANE', 0x2502: 'GL_EYE_PLANE'})})")


# ------------------------------------------------------------------------------------ display lists


@handles("glNewList")
def _new_list(imp, call):
    number, mode = call.args[:2]
    if imp.compiling is None:
        imp.compiling = (number, mode, [])


@handles("glEndList")
def _end_list(imp, call):
    if imp.compiling is not None:
        number, _, entries = imp.compiling
        imp.lists[number] = entries
        imp.compiling = None


def _call_lists(imp: Importer, numbers) -> None:
    if imp.compiling is not None:
        imp.compiling[2].extend(("call", n) for n in numbers)
        if imp.compiling[1] == gl.COMPILE:
            return
    for n in numbers:
        imp.call_list(n)


@handles("glCallList")
def _call_list(imp, call):
    _call_lists(imp, [call.args[0]])


@handles("glCallLists")
def _call_lists_call(imp, call):
    n, kind, lists = call.args[:3]
    if isinstance(lists, bytes):
        lists = gl.array_rows(lists, 1, gl.TYPES[kind], 0, n)[:, 0].tolist()
    elif isinstance(lists, Pointer) or lists is None:
        raise _Unmodelled("glCallLists (list names not recorded)")
    _call_lists(imp, [imp.list_base + int(v) for v in lists[:n]])


@handles("glListBase")
def _list_base(imp, call):
    imp.list_base = int(call.args[0])


@handles("glDeleteLists")
def _delete_lists(imp, call):
    first, count = call.args[:2]
    for n in range(first, first + count):
        imp.lists.pop(n, None)


@handles("glGenLists", "glIsList")
def _list_queries(imp, call):
    imp.skip()
