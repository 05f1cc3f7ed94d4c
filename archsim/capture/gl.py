"""The OpenGL side of an import: the GL enum values archsim knows, and GL's conversions of numbers.

The enum values are OpenGL's (the Khronos registry's gl.xml, as GL/gl.h gives them). An apitrace
capture records enums as numbers with the names of the library's headers; the importer reads the
numbers and names only what it knows (unmodelled ones go into the summary by hex value).

Conversions of integer colours and normals to floats follow the GL 1.1 specification (table 2.6:
c / (2^b - 1) for unsigned, (2c + 1) / (2^b - 1) for signed types) in float32, with Mesa's
operation order (src/mesa/main/macros.h: UBYTE_TO_FLOAT divides, the others multiply by a float32
reciprocal), because the test captures' images come from Mesa.
"""

from __future__ import annotations

import numpy as np

F32 = np.float32

PRIMITIVES = {4: "triangles", 5: "triangle_strip", 6: "triangle_fan", 7: "quads", 8: "quad_strip", 9: "polygon"}
UNDRAWN_PRIMITIVES = {0: "GL_POINTS", 1: "GL_LINES", 2: "GL_LINE_LOOP", 3: "GL_LINE_STRIP"}
MATRIX_MODES = {0x1700: "modelview", 0x1701: "projection", 0x1702: "texture"}
CAPS = {0x0B71: "depth_test", 0x0B90: "stencil_test", 0x0BE2: "blend", 0x0B44: "cull_face", 0x0B50: "lighting",
        0x0BA1: "normalize", 0x0C11: "scissor_test", 0x0B57: "color_material",
        **{0x4000 + i: f"light{i}" for i in range(8)}, 0x0DE1: "texture_2d",
        **{0x0C60 + i: f"texture_gen_{c}" for i, c in enumerate("strq")}}
# Caps that belong to the active texture unit (GL 1.3 section 2.7): archsim models unit 0's.
UNIT_CAPS = (0x0DE1, 0x0C60, 0x0C61, 0x0C62, 0x0C63)
# Caps whose state cannot change a single-sampled image that llvmpipe or archsim makes: llvmpipe does not
# dither (Gallium has no dithering state) and neither does archsim; a single-sampled visual ignores
# GL_MULTISAMPLE (GL 1.3 section 3.2.1).
NO_EFFECT_CAPS = {0x0BD0: "GL_DITHER", 0x809D: "GL_MULTISAMPLE"}
# Texture targets archsim does not model (1D, 3D and cube map textures).
TEXTURE_CAPS = {0x0DE0: "GL_TEXTURE_1D", 0x806F: "GL_TEXTURE_3D", 0x8513: "GL_TEXTURE_CUBE_MAP"}
# Names of the unmodelled caps a GL 1.x program is likely to enable, for the summary.
OTHER_CAPS = {**TEXTURE_CAPS, 0x0B60: "GL_FOG", 0x0BC0: "GL_ALPHA_TEST", 0x0B20: "GL_LINE_SMOOTH",
              0x0B41: "GL_POLYGON_SMOOTH", 0x0B10: "GL_POINT_SMOOTH", 0x8037: "GL_POLYGON_OFFSET_FILL",
              0x0BF2: "GL_COLOR_LOGIC_OP", 0x0B42: "GL_POLYGON_STIPPLE", 0x0B24: "GL_LINE_STIPPLE",
              0x803A: "GL_RESCALE_NORMAL", 0x0D80: "GL_AUTO_NORMAL", **{0x3000 + i: f"GL_CLIP_PLANE{i}" for i in range(6)}}
CLIENT_ARRAYS = {0x8074: "vertex", 0x8075: "normal", 0x8076: "color", 0x8078: "texcoord"}
COMPARE = {0x0200 + i: f for i, f in enumerate(("never", "less", "equal", "lequal", "greater", "notequal",
                                                 "gequal", "always"))}
STENCIL_OPS = {0x1E00: "keep", 0: "zero", 0x1E01: "replace", 0x1E02: "incr", 0x1E03: "decr", 0x150A: "invert"}
BLEND_FACTORS = {0: "zero", 1: "one", 0x0300: "src_color", 0x0301: "one_minus_src_color", 0x0302: "src_alpha",
                 0x0303: "one_minus_src_alpha", 0x0304: "dst_alpha", 0x0305: "one_minus_dst_alpha",
                 0x0306: "dst_color", 0x0307: "one_minus_dst_color", 0x0308: "src_alpha_saturate"}
FACES = {0x0404: "front", 0x0405: "back", 0x0408: "front_and_back"}
# glDrawBuffer/glReadBuffer: the left buffers of a mono visual are the front and back buffers.
BUFFERS = {0x0404: "front", 0x0405: "back", 0x0408: "front_and_back", 0x0400: "front", 0x0402: "back",
           0x0406: "front_and_back"}
WINDINGS = {0x0900: "cw", 0x0901: "ccw"}
SHADE_MODELS = {0x1D00: "flat", 0x1D01: "smooth"}
CLEAR_BITS = ((0x4000, "color"), (0x0100, "depth"), (0x0400, "stencil"), (0x0200, "accum"))
ACCUM_OPS = {0x0100: "accumulate", 0x0101: "load", 0x0102: "return", 0x0103: "mult", 0x0104: "add"}
LIGHT_PARAMS = {0x1200: "ambient", 0x1201: "diffuse", 0x1202: "specular", 0x1203: "position", 0x1204: "spot_direction",
                0x1205: "spot_exponent", 0x1206: "spot_cutoff", 0x1207: "constant_attenuation",
                0x1208: "linear_attenuation", 0x1209: "quadratic_attenuation"}
MATERIAL_PARAMS = {0x1200: "ambient", 0x1201: "diffuse", 0x1202: "specular", 0x1600: "emission",
                   0x1601: "shininess", 0x1602: "ambient_and_diffuse"}
COLOR_MATERIAL_MODES = {k: v for k, v in MATERIAL_PARAMS.items() if v != "shininess"}
LIGHT_MODEL_PARAMS = {0x0B53: "ambient", 0x0B51: "local_viewer", 0x0B52: "two_side"}
LIGHT_MODEL_COLOR_CONTROL, SINGLE_COLOR = 0x81F8, 0x81F9
COLOUR_PARAMS = ("ambient", "diffuse", "specular", "emission", "ambient_and_diffuse")  # normalised when integer
COMPILE, COMPILE_AND_EXECUTE = 0x1300, 0x1301
TYPES = {0x1400: "b", 0x1401: "ub", 0x1402: "s", 0x1403: "us", 0x1404: "i", 0x1405: "ui", 0x1406: "f", 0x140A: "d"}
DTYPES = {"b": "<i1", "ub": "<u1", "s": "<i2", "us": "<u2", "i": "<i4", "ui": "<u4", "f": "<f4", "d": "<f8"}
PIXEL_FORMATS = {0x1907: 3, 0x1908: 4}  # GL_RGB, GL_RGBA
UNSIGNED_BYTE = 0x1401
UNPACK = {0x0CF5: "alignment", 0x0CF2: "row_length", 0x0CF3: "skip_rows", 0x0CF4: "skip_pixels"}
PACK = range(0x0D00, 0x0D06)  # GL_PACK_*: glReadPixels only
UNPACK_DEFAULTS = {"alignment": 4, "row_length": 0, "skip_rows": 0, "skip_pixels": 0}
ARRAY_BUFFER_BINDINGS = (0x8892, 0x8893)  # GL_ARRAY_BUFFER, GL_ELEMENT_ARRAY_BUFFER
PIXEL_UNPACK_BUFFER = 0x88EC

# Texturing (GL 1.1 section 3.8, GL 1.3's texture units, SGIS_generate_mipmap)
TEXTURE_2D, PROXY_TEXTURE_2D, TEXTURE0, TEXTURE_MATRIX = 0x0DE1, 0x8064, 0x84C0, 0x1702
TEXTURE_TARGETS = {0x0DE0: "GL_TEXTURE_1D", 0x0DE1: "GL_TEXTURE_2D", 0x806F: "GL_TEXTURE_3D",
                   0x8513: "GL_TEXTURE_CUBE_MAP", **{0x8515 + i: f"GL_TEXTURE_CUBE_MAP_{f}" for i, f in
                                                     enumerate(("POSITIVE_X", "NEGATIVE_X", "POSITIVE_Y", "NEGATIVE_Y",
                                                                "POSITIVE_Z", "NEGATIVE_Z"))}}
# glTexImage2D's pixels: external format -> components (L, LA, RGB, RGBA)
TEXTURE_PIXEL_FORMATS = {0x1909: 1, 0x190A: 2, 0x1907: 3, 0x1908: 4}
# Internal formats -> the trace's base format: GL 1.1's 1..4 and base formats, and the sized formats of 8 bits
# a component, which are what GL chooses for them (Mesa stores them as 8-bit texels; so does archsim).
TEXTURE_INTERNAL_FORMATS = {1: "l8", 2: "la8", 3: "rgb8", 4: "rgba8", 0x1909: "l8", 0x190A: "la8", 0x1907: "rgb8",
                            0x1908: "rgba8", 0x8040: "l8", 0x8045: "la8", 0x8051: "rgb8", 0x8058: "rgba8"}
# Names of pixel formats, unmodelled internal formats and pixel types a GL 1.x program is likely to use, for the
# summary.
TYPE_NAMES = {0x1400: "GL_BYTE", 0x1401: "GL_UNSIGNED_BYTE", 0x1402: "GL_SHORT", 0x1403: "GL_UNSIGNED_SHORT",
              0x1404: "GL_INT", 0x1405: "GL_UNSIGNED_INT", 0x1406: "GL_FLOAT", 0x8033: "GL_UNSIGNED_SHORT_4_4_4_4",
              0x8034: "GL_UNSIGNED_SHORT_5_5_5_1", 0x8363: "GL_UNSIGNED_SHORT_5_6_5",
              0x8367: "GL_UNSIGNED_INT_8_8_8_8_REV"}
FORMAT_NAMES = {0x1909: "GL_LUMINANCE", 0x190A: "GL_LUMINANCE_ALPHA", 0x1907: "GL_RGB", 0x1908: "GL_RGBA",
                0x1906: "GL_ALPHA", 0x8049: "GL_INTENSITY", 0x803C: "GL_ALPHA8", 0x804B: "GL_INTENSITY8",
                0x803F: "GL_LUMINANCE4", 0x8043: "GL_LUMINANCE4_ALPHA4", 0x2A10: "GL_R3_G3_B2", 0x804F: "GL_RGB4",
                0x8050: "GL_RGB5", 0x8056: "GL_RGBA4", 0x8057: "GL_RGB5_A1", 0x80E0: "GL_BGR", 0x80E1: "GL_BGRA",
                0x1903: "GL_RED", 0x1900: "GL_COLOR_INDEX", 0x8C41: "GL_SRGB8", 0x8C43: "GL_SRGB8_ALPHA8"}
TEXTURE_FILTERS = {0x2600: "nearest", 0x2601: "linear", 0x2700: "nearest_mipmap_nearest",
                   0x2701: "linear_mipmap_nearest", 0x2702: "nearest_mipmap_linear", 0x2703: "linear_mipmap_linear"}
TEXTURE_WRAPS = {0x2901: "repeat", 0x2900: "clamp", 0x812F: "clamp_to_edge"}
OTHER_TEXTURE_WRAPS = {0x8370: "GL_MIRRORED_REPEAT", 0x812D: "GL_CLAMP_TO_BORDER"}
# glTexParameter: pname -> (the trace's parameter, its values)
TEXTURE_PARAMS = {0x2801: ("min_filter", TEXTURE_FILTERS), 0x2800: ("mag_filter", {
    k: v for k, v in TEXTURE_FILTERS.items() if "mipmap" not in v}), 0x2802: ("wrap_s", TEXTURE_WRAPS),
                  0x2803: ("wrap_t", TEXTURE_WRAPS)}
TEXTURE_BORDER_COLOR, GENERATE_MIPMAP = 0x1004, 0x8191
COLOUR_PNAMES = {0x1004: "GL_TEXTURE_BORDER_COLOR", 0x2201: "GL_TEXTURE_ENV_COLOR"}
# glTexParameter pnames that cannot change a 2D texture's image: r wrapping (2D textures have no r) and the
# residence priority.
NO_EFFECT_TEXTURE_PARAMS = {0x8072: "GL_TEXTURE_WRAP_R", 0x8066: "GL_TEXTURE_PRIORITY"}
OTHER_TEXTURE_PARAMS = {0x813A: "GL_TEXTURE_MIN_LOD", 0x813B: "GL_TEXTURE_MAX_LOD", 0x813C: "GL_TEXTURE_BASE_LEVEL",
                        0x813D: "GL_TEXTURE_MAX_LEVEL", 0x8501: "GL_TEXTURE_LOD_BIAS",
                        0x84FE: "GL_TEXTURE_MAX_ANISOTROPY", 0x884C: "GL_TEXTURE_COMPARE_MODE",
                        0x884B: "GL_DEPTH_TEXTURE_MODE", **NO_EFFECT_TEXTURE_PARAMS}
TEXTURE_ENV, TEXTURE_ENV_MODE, TEXTURE_ENV_COLOR = 0x2300, 0x2200, 0x2201
TEXTURE_ENV_MODES = {0x2100: "modulate", 0x2101: "decal", 0x1E01: "replace", 0x0BE2: "blend"}
OTHER_TEXTURE_ENV = {0x0104: "GL_ADD", 0x8570: "GL_COMBINE", 0x8500: "GL_TEXTURE_FILTER_CONTROL",
                     0x8861: "GL_POINT_SPRITE", 0x8571: "GL_COMBINE_RGB", 0x8572: "GL_COMBINE_ALPHA",
                     0x8573: "GL_RGB_SCALE"}
TEXGEN_COORDS = {0x2000: "s", 0x2001: "t", 0x2002: "r", 0x2003: "q"}
TEXGEN_MODE = 0x2500
TEXGEN_MODES = {0x2401: "object_linear", 0x2400: "eye_linear", 0x2402: "sphere_map"}
OTHER_TEXGEN_MODES = {0x8511: "GL_NORMAL_MAP", 0x8512: "GL_REFLECTION_MAP"}
TEXGEN_PLANES = {0x2501: "object", 0x2502: "eye"}


def enum_name(value: int, *tables: dict) -> str:
    """A GL enum's name from the tables given (GL_ plus the trace's name, upper case), else its hex value."""
    for table in tables:
        if value in table:
            name = table[value]
            return name if name.startswith("GL_") else "GL_" + name.upper()
    return f"0x{value:04X}" if isinstance(value, int) else repr(value)


def normalised(values, kind: str) -> np.ndarray:
    """Integer colour or normal components as GL's floats (float32, as float64 values); floats pass."""
    a = np.asarray(values)
    if kind in ("f", "d"):
        return a.astype(F32).astype(np.float64)
    x = a.astype(F32)
    if kind == "ub":
        out = x / F32(255)
    elif kind == "us":
        out = x * F32(1.0 / 65535.0)
    elif kind == "ui":
        out = a.astype(np.float64).astype(F32) * F32(1.0 / 4294967295.0)
    else:
        two_c_plus_1 = F32(2) * x + F32(1)
        out = two_c_plus_1 * F32({"b": 1.0 / 255.0, "s": 1.0 / 65535.0, "i": 1.0 / 4294967294.0}[kind])
    return out.astype(F32).astype(np.float64)


def array_rows(blob: bytes, size: int, kind: str, stride: int, rows: int | None = None) -> np.ndarray:
    """A client array in user memory (apitrace's blob) as (rows, size) numbers: `size` components of
    type `kind` per element, `stride` bytes apart (0: packed); every whole element the blob holds when
    rows is None. ValueError if the blob holds fewer."""
    dtype = np.dtype(DTYPES[kind])
    element = size * dtype.itemsize
    stride = stride or element
    have = (len(blob) - element) // stride + 1 if len(blob) >= element else 0
    if rows is None:
        rows = have
    if rows > have:
        raise ValueError(f"the recorded array holds {have} elements, the draw call reads {rows}")
    if rows == 0:
        return np.zeros((0, size), dtype)
    return np.ndarray((rows, size), dtype, buffer=blob, strides=(stride, dtype.itemsize)).copy()


def texel_components(image: np.ndarray, components: int) -> np.ndarray:
    """Pixels of 1 to 4 components (L, LA, RGB, RGBA) in a texture of `components`: GL's conversion to RGBA (L to
    R = G = B, a missing alpha 1) and from RGBA to the base format (GL 1.1 table 3.15: luminance takes R)."""
    have = image.shape[2]
    if have == components:
        return image
    rgba = image[:, :, {1: [0, 0, 0, 0], 2: [0, 0, 0, 1], 3: [0, 1, 2, 0], 4: [0, 1, 2, 3]}[have]]
    if have in (1, 3):
        rgba[:, :, 3] = 255
    return rgba[:, :, {1: [0], 2: [0, 3], 3: [0, 1, 2], 4: [0, 1, 2, 3]}[components]]


def pixel_rows(blob: bytes, width: int, height: int, channels: int, unpack: dict) -> np.ndarray:
    """glDrawPixels' unsigned-byte image (height, width, channels), rows bottom to top, from user memory
    laid out as the GL_UNPACK_* state says (row length, skipped rows and pixels, row alignment)."""
    row_pixels = unpack["row_length"] or width
    align = unpack["alignment"]
    row_bytes = -(-row_pixels * channels // align) * align
    start = unpack["skip_rows"] * row_bytes + unpack["skip_pixels"] * channels
    need = start + (height - 1) * row_bytes + width * channels
    if len(blob) < need:
        raise ValueError(f"the recorded pixels hold {len(blob)} bytes, a {width}x{height} image needs {need}")
    return np.ndarray((height, width, channels), np.uint8, buffer=blob, offset=start,
                      strides=(row_bytes, channels, 1)).copy()
