"""archsim import of GL texturing (archsim/capture/handlers.py's texturing section, Importer.texture_command):
each translated call's trace commands exactly, the unpack layout of texture images, texture objects' names
across glDeleteTextures, sub-images, mipmap generation, texture units, the unmodelled forms in the summary;
and a synthesised textured capture that runs on configs/gl-mesa.toml to the frame of the same scene
written directly in the trace vocabulary."""

from __future__ import annotations

import numpy as np
import pytest
from apitrace_writer import F32, Bitmask, Enum
from hypothesis import given, settings
from hypothesis import strategies as st
from test_importer import ROOT, commands, imported

from archsim.core.errors import CaptureError
from archsim.core.trace import TraceWriter, read_trace

T2D, RGB, RGBA, LUM, LUM_ALPHA, UBYTE, FLOAT = 0x0DE1, 0x1907, 0x1908, 0x1909, 0x190A, 0x1401, 0x1406
NEAREST, LINEAR, LINEAR_MIPMAP_LINEAR = 0x2600, 0x2601, 0x2703
MIN_FILTER, MAG_FILTER, WRAP_S, WRAP_T, BORDER, GENERATE = 0x2801, 0x2800, 0x2802, 0x2803, 0x1004, 0x8191
UNPACK_ALIGNMENT, UNPACK_ROW_LENGTH, UNPACK_SKIP_ROWS, UNPACK_SKIP_PIXELS = 0x0CF5, 0x0CF2, 0x0CF3, 0x0CF4
TEXTURE0, TEXTURE1 = 0x84C0, 0x84C1


def tex_image(level, internal, w, h, fmt, pixels, border=0, kind=UBYTE, target=T2D):
    return ("glTexImage2D", Enum(target), level, internal, w, h, border, Enum(fmt), Enum(kind), pixels)


def images(tmp_path):
    """The tex_image_2d commands of the last import: (level, format, image array)."""
    return [(c["level"], c["format"], c["image"]) for c in read_trace(tmp_path / "t.jsonl").commands
            if c.name == "tex_image_2d"]


# ------------------------------------------------------------------------------------ texture objects

def test_bind_gives_trace_names_in_order_and_a_deleted_name_is_a_new_object(tmp_path):
    got = commands(tmp_path, ("glGenTextures", 2, [7, 9]), ("glBindTexture", Enum(T2D), 9),
                   ("glBindTexture", Enum(T2D), 7), ("glBindTexture", Enum(T2D), 9),
                   ("glDeleteTextures", 1, [7]),  # bound: the default texture is bound again
                   ("glDeleteTextures", 2, [9, 0]),  # not bound (0 is never deleted): no command
                   ("glBindTexture", Enum(T2D), 7),  # a deleted name: a new object, with GL's initial state
                   ("glBindTexture", Enum(T2D), 0))
    assert got == [["bind_texture", 1], ["bind_texture", 2], ["bind_texture", 1], ["bind_texture", 0],
                   ["bind_texture", 3], ["bind_texture", 0]]


def test_a_deleted_texture_does_not_keep_its_state_on_the_machine(tmp_path):
    """The same name's second life starts with no image: texturing with it is off (the texture is
    incomplete), so the quad is the untextured colour, as under GL."""
    quad = [("glBegin", Enum(7)), ("glTexCoord2f", F32(0.5), F32(0.5)), *[("glVertex2f", F32(x), F32(y)) for x, y in
            ((-1, -1), (1, -1), (1, 1), (-1, 1))], ("glEnd",)]
    calls = [("glBindTexture", Enum(T2D), 5), ("glPixelStorei", Enum(UNPACK_ALIGNMENT), 1),
             tex_image(0, RGB, 1, 1, RGB, bytes([0, 0, 255])), ("glTexParameteri", Enum(T2D), Enum(MIN_FILTER), Enum(NEAREST)),
             ("glEnable", Enum(T2D)), ("glColor3f", F32(1), F32(1), F32(1)), *quad, ("glXSwapBuffers", 0, 0),
             ("glDeleteTextures", 1, [5]), ("glBindTexture", Enum(T2D), 5), *quad, ("glXSwapBuffers", 0, 0)]
    imported(tmp_path, *calls)
    frames = run_frames(tmp_path / "t.jsonl", tmp_path / "out")
    assert frames[0][4, 8].tolist()[:3] == [0, 0, 255] and frames[1][4, 8].tolist()[:3] == [255, 255, 255]


def test_texture_calls_in_display_lists_bind_the_name_as_the_list_executes(tmp_path):
    got = commands(tmp_path, ("glNewList", 1, Enum(0x1300)), ("glBindTexture", Enum(T2D), 4), ("glEndList",),
                   ("glCallList", 1), ("glDeleteTextures", 1, [4]), ("glCallList", 1))
    assert got == [["bind_texture", 1], ["bind_texture", 0], ["bind_texture", 2]]


# ------------------------------------------------------------------------------------ images

def test_an_odd_width_rgb_image_with_alignment_4_skips_each_rows_padding(tmp_path):
    """A 1x2 RGB image (3 bytes a row) with the default alignment 4: rows 4 bytes apart; then alignment 1
    packs them. Width 1 is a power of two; the padding byte is not a texel."""
    padded = bytes([1, 2, 3, 99, 4, 5, 6, 99])
    commands(tmp_path, tex_image(0, RGB, 1, 2, RGB, padded), ("glPixelStorei", Enum(UNPACK_ALIGNMENT), 1),
             tex_image(1, RGB, 1, 2, RGB, bytes([1, 2, 3, 4, 5, 6])))
    (l0, f0, a), (l1, f1, b) = images(tmp_path)
    assert (l0, f0, l1, f1) == (0, "rgb8", 1, "rgb8")
    assert a.tolist() == b.tolist() == [[[1, 2, 3]], [[4, 5, 6]]]


def test_row_length_and_skips_select_a_sub_rectangle_of_user_memory(tmp_path):
    """GL_UNPACK_ROW_LENGTH 5 (RGB: 15 bytes, aligned to 16), skip 1 row and 2 pixels: a 2x2 image."""
    memory = np.arange(16 * 4, dtype=np.uint8).reshape(4, 16)
    commands(tmp_path, ("glPixelStorei", Enum(UNPACK_ROW_LENGTH), 5), ("glPixelStorei", Enum(UNPACK_SKIP_ROWS), 1),
             ("glPixelStorei", Enum(UNPACK_SKIP_PIXELS), 2), tex_image(0, RGB, 2, 2, RGB, memory.tobytes()))
    (_, _, img), = images(tmp_path)
    want = np.stack([memory[1, 6:12], memory[2, 6:12]]).reshape(2, 2, 3)
    assert np.array_equal(img, want)


@settings(max_examples=60, deadline=None)
@given(data=st.data(), fmt=st.sampled_from([LUM, LUM_ALPHA, RGB, RGBA]), alignment=st.sampled_from([1, 2, 4, 8]),
       log_w=st.integers(0, 3), log_h=st.integers(0, 2), extra=st.integers(0, 3), skip_rows=st.integers(0, 2),
       skip_pixels=st.integers(0, 2), row_length=st.booleans())
def test_any_unpack_layout_reads_the_texels_gl_says(tmp_path_factory, data, fmt, alignment, log_w, log_h, extra,
                                                    skip_rows, skip_pixels, row_length):
    """GL 1.1 section 3.6.3 written out here: a row is ceil(l * n / a) * a bytes for l pixels of n bytes (l the
    row length, or the width), the image starts skip_rows rows and skip_pixels pixels in."""
    tmp = tmp_path_factory.mktemp("u")
    n = {LUM: 1, LUM_ALPHA: 2, RGB: 3, RGBA: 4}[fmt]
    w, h = 1 << log_w, 1 << log_h
    length = w + skip_pixels + extra if row_length else w + skip_pixels
    row = -(-length * n // alignment) * alignment
    memory = bytes(data.draw(st.binary(min_size=row * (h + skip_rows), max_size=row * (h + skip_rows))))
    want = np.array([[list(memory[(skip_rows + y) * row + (skip_pixels + x) * n:][:n]) for x in range(w)]
                     for y in range(h)], np.uint8)
    stores = [(UNPACK_ALIGNMENT, alignment), (UNPACK_SKIP_ROWS, skip_rows), (UNPACK_SKIP_PIXELS, skip_pixels)]
    if row_length:
        stores.append((UNPACK_ROW_LENGTH, length))
    elif skip_pixels:  # without a row length the row is the width: skipped pixels come from the row before
        return
    commands(tmp, *[("glPixelStorei", Enum(k), v) for k, v in stores], tex_image(0, n, w, h, fmt, memory))
    (_, _, img), = images(tmp)
    assert np.array_equal(img, want)


@settings(max_examples=40, deadline=None)
@given(count=st.integers(1, 4), kind=st.sampled_from(["s", "i", "f", "d"]), v=st.booleans(), multi=st.booleans(),
       strq=st.lists(st.integers(-30000, 30000), min_size=4, max_size=4))
def test_every_tex_coord_form_imports_as_its_numbers(tmp_path_factory, count, kind, v, multi, strq):
    tmp = tmp_path_factory.mktemp("t")
    args = [F32(x) if kind == "f" else float(x) if kind == "d" else x for x in strq[:count]]
    name = f"gl{'Multi' if multi else ''}TexCoord{count}{kind}{'v' if v else ''}"
    unit = [Enum(TEXTURE0)] if multi else []
    got = commands(tmp, (name, *unit, args) if v else (name, *unit, *args))
    assert got == [["tex_coord", *map(float, strq[:count])]]


@pytest.mark.parametrize("internal,base", [(1, "l8"), (2, "la8"), (3, "rgb8"), (4, "rgba8"), (LUM, "l8"),
                                           (LUM_ALPHA, "la8"), (RGB, "rgb8"), (RGBA, "rgba8"), (0x8040, "l8"),
                                           (0x8045, "la8"), (0x8051, "rgb8"), (0x8058, "rgba8")])
def test_the_base_format_is_the_internal_formats_and_pixels_convert_to_it(tmp_path, internal, base):
    """RGBA pixels (10, 20, 30, 40) into each internal format: GL 1.1 table 3.15 (luminance takes R)."""
    commands(tmp_path, tex_image(0, internal, 1, 1, RGBA, bytes([10, 20, 30, 40])))
    (_, fmt, img), = images(tmp_path)
    want = {"l8": [10], "la8": [10, 40], "rgb8": [10, 20, 30], "rgba8": [10, 20, 30, 40]}[base]
    assert fmt == base and img.reshape(-1).tolist() == want


@pytest.mark.parametrize("fmt,pixels,want", [(LUM, [7], [7, 7, 7, 255]), (LUM_ALPHA, [7, 9], [7, 7, 7, 9]),
                                             (RGB, [1, 2, 3], [1, 2, 3, 255])])
def test_fewer_components_expand_to_rgba_as_gl_says(tmp_path, fmt, pixels, want):
    commands(tmp_path, ("glPixelStorei", Enum(UNPACK_ALIGNMENT), 1), tex_image(0, RGBA, 1, 1, fmt, bytes(pixels)))
    assert images(tmp_path)[0][2].reshape(-1).tolist() == want


def test_sub_images_merge_into_the_levels_image(tmp_path):
    base = bytes(range(16))  # 2x2 RGBA
    got = commands(tmp_path, tex_image(0, RGBA, 2, 2, RGBA, base),
                   ("glTexSubImage2D", Enum(T2D), 0, 1, 0, 1, 2, Enum(LUM), Enum(UBYTE), bytes([200, 0, 0, 0, 201])),
                   ("glTexSubImage2D", Enum(T2D), 0, 0, 0, 0, 0, Enum(RGBA), Enum(UBYTE), b""))  # empty: nothing
    assert [c[0] for c in got] == ["tex_image_2d", "tex_image_2d"]
    merged = images(tmp_path)[1][2]
    want = np.frombuffer(base, np.uint8).reshape(2, 2, 4).copy()
    want[0, 1], want[1, 1] = [200, 200, 200, 255], [201, 201, 201, 255]
    assert np.array_equal(merged, want)


def test_generate_mipmap_and_sgis_generate_mipmap(tmp_path):
    one = bytes([9, 9, 9, 9])
    got, summary = imported(tmp_path, ("glBindTexture", Enum(T2D), 3), ("glGenerateMipmap", Enum(T2D)),
                            tex_image(0, RGBA, 1, 1, RGBA, one), ("glGenerateMipmapEXT", Enum(T2D)),
                            ("glTexParameteri", Enum(T2D), Enum(GENERATE), 1),
                            tex_image(0, RGBA, 1, 1, RGBA, one), tex_image(1, RGBA, 1, 1, RGBA, one),
                            ("glTexSubImage2D", Enum(T2D), 0, 0, 0, 1, 1, Enum(RGBA), Enum(UBYTE), one),
                            ("glTexParameterf", Enum(T2D), Enum(GENERATE), 0.0), tex_image(0, RGBA, 1, 1, RGBA, one))
    names = [c[0] for c in got]
    assert names == ["bind_texture", "tex_image_2d", "generate_mipmap",
                     "tex_image_2d", "generate_mipmap", "tex_image_2d",  # only after level 0
                     "tex_image_2d", "generate_mipmap", "tex_image_2d"]  # a sub-image of level 0 too; then off
    assert summary.unmodelled == {"glGenerateMipmap (the texture has no level 0 image in the trace)": [1, 2]}


def test_a_sub_image_of_a_generated_or_unknown_level_is_unmodelled(tmp_path):
    one = bytes([1, 2, 3, 4])
    sub = ("glTexSubImage2D", Enum(T2D), 1, 0, 0, 1, 1, Enum(RGBA), Enum(UBYTE), one)
    got, summary = imported(tmp_path, tex_image(0, RGBA, 2, 2, RGBA, one * 4), tex_image(1, RGBA, 1, 1, RGBA, one),
                            ("glGenerateMipmap", Enum(T2D)), sub,
                            ("glTexSubImage2D", Enum(T2D), 0, 1, 1, 2, 1, Enum(RGBA), Enum(UBYTE), one * 2),
                            tex_image(0, RGBA, 3, 2, RGBA, one * 6),  # unmodelled: the trace keeps the old one
                            ("glTexSubImage2D", Enum(T2D), 0, 0, 0, 1, 1, Enum(RGBA), Enum(UBYTE), one))
    assert [c[0] for c in got] == ["tex_image_2d", "tex_image_2d", "generate_mipmap"]
    assert summary.unmodelled == {
        "glTexSubImage2D (into a level whose image the trace does not hold exactly)": [2, 4],
        "glTexSubImage2D (outside the level's image: a GL error)": [1, 5],
        "glTexImage2D (sides not powers of two)": [1, 6]}


# ------------------------------------------------------------------------------------ parameters, environment, generation

def test_tex_parameter_forms(tmp_path):
    got = commands(tmp_path, ("glTexParameteri", Enum(T2D), Enum(MIN_FILTER), Enum(LINEAR_MIPMAP_LINEAR)),
                   ("glTexParameterf", Enum(T2D), Enum(MAG_FILTER), float(NEAREST)),
                   ("glTexParameteriv", Enum(T2D), Enum(WRAP_S), [0x2900]),
                   ("glTexParameterfv", Enum(T2D), Enum(WRAP_T), [float(0x812F)]),
                   ("glTexParameteri", Enum(T2D), Enum(WRAP_S), Enum(0x2901)),
                   ("glTexParameterfv", Enum(T2D), Enum(BORDER), [F32(0.25), F32(0.5), F32(2.0), F32(-1)]),
                   ("glTexParameteriv", Enum(T2D), Enum(BORDER), [2 ** 31 - 1, 0, -2 ** 31, 2 ** 30]),
                   ("glTexParameteri", Enum(T2D), Enum(0x8072), Enum(0x2900)))  # GL_TEXTURE_WRAP_R: no effect
    assert got[:5] == [["tex_parameter", "min_filter", "linear_mipmap_linear"], ["tex_parameter", "mag_filter", "nearest"],
                       ["tex_parameter", "wrap_s", "clamp"], ["tex_parameter", "wrap_t", "clamp_to_edge"],
                       ["tex_parameter", "wrap_s", "repeat"]]
    assert got[5] == ["tex_border_color", 0.25, 0.5, 2.0, -1.0]  # the machine clamps, as GL does
    assert got[6][0] == "tex_border_color" and np.allclose(got[6][1:], [1.0, 1 / (2 ** 32 - 1), -1.0, 0.5],
                                                             atol=1e-7)  # (2c + 1) / (2^32 - 1)
    assert len(got) == 7


def test_tex_env_and_tex_gen_forms(tmp_path):
    env, coord = Enum(0x2300), {c: Enum(0x2000 + i) for i, c in enumerate("strq")}
    got = commands(tmp_path, ("glTexEnvi", env, Enum(0x2200), Enum(0x2101)), ("glTexEnvf", env, Enum(0x2200), float(0x0BE2)),
                   ("glTexEnviv", env, Enum(0x2200), [0x1E01]), ("glTexEnvi", env, Enum(0x2200), Enum(0x2100)),
                   ("glTexEnvfv", env, Enum(0x2201), [F32(0.5), F32(0.25), F32(0), F32(1)]),
                   ("glTexEnviv", env, Enum(0x2201), [2 ** 31 - 1, 0, 0, 2 ** 31 - 1]),
                   ("glTexGeni", coord["s"], Enum(0x2500), Enum(0x2402)), ("glTexGenf", coord["t"], Enum(0x2500), float(0x2401)),
                   ("glTexGendv", coord["r"], Enum(0x2500), [float(0x2400)]),
                   ("glTexGenfv", coord["s"], Enum(0x2501), [F32(1), F32(2), F32(3), F32(4)]),
                   ("glTexGendv", coord["q"], Enum(0x2502), [0.5, 0.0, 0.0, 1.0]),
                   ("glTexGeniv", coord["t"], Enum(0x2502), [0, 2, 0, -3]))
    assert got == [["tex_env", "decal"], ["tex_env", "blend"], ["tex_env", "replace"], ["tex_env", "modulate"],
                   ["tex_env_color", 0.5, 0.25, 0.0, 1.0], ["tex_env_color", 1.0, got[5][2], got[5][3], 1.0],
                   ["tex_gen", "s", "sphere_map"], ["tex_gen", "t", "object_linear"], ["tex_gen", "r", "eye_linear"],
                   ["tex_gen_plane", "s", "object", [1.0, 2.0, 3.0, 4.0]], ["tex_gen_plane", "q", "eye", [0.5, 0.0, 0.0, 1.0]],
                   ["tex_gen_plane", "t", "eye", [0.0, 2.0, 0.0, -3.0]]]  # integer planes are not normalised
    assert 0 < got[5][2] < 1e-9


def test_tex_coord_forms_caps_and_the_texture_matrix(tmp_path):
    got = commands(tmp_path, ("glTexCoord1f", F32(0.5)), ("glTexCoord2i", 3, -4), ("glTexCoord3sv", [1, 2, 3]),
                   ("glTexCoord4d", 0.25, 0.5, 0.75, 2.0), ("glMultiTexCoord2fARB", Enum(TEXTURE0), F32(1), F32(2)),
                   ("glMultiTexCoord4iv", Enum(TEXTURE0), [1, 2, 3, 4]),
                   ("glEnable", Enum(T2D)), ("glEnable", Enum(0x0C60)), ("glEnable", Enum(0x0C63)), ("glDisable", Enum(0x0C61)),
                   ("glMatrixMode", Enum(0x1702)), ("glLoadIdentity",), ("glScalef", F32(2), F32(2), F32(1)),
                   ("glMatrixMode", Enum(0x1700)))
    assert got == [["tex_coord", 0.5], ["tex_coord", 3.0, -4.0], ["tex_coord", 1.0, 2.0, 3.0],
                   ["tex_coord", 0.25, 0.5, 0.75, 2.0], ["tex_coord", 1.0, 2.0], ["tex_coord", 1.0, 2.0, 3.0, 4.0],
                   ["enable", "texture_2d"], ["enable", "texture_gen_s"], ["enable", "texture_gen_q"],
                   ["disable", "texture_gen_t"], ["matrix_mode", "texture"], ["load_identity"], ["scale", 2.0, 2.0, 1.0],
                   ["matrix_mode", "modelview"]]


def test_texture_coordinate_arrays_go_with_the_draw(tmp_path):
    st = np.array([[0, 0], [1, 0], [1, 1]], np.float32)
    xy = np.array([[0, 0], [4, 0], [4, 4]], np.float32)
    ints = np.array([[1, 2, 3], [4, 5, 6], [7, 8, 9]], np.int16)
    commands(tmp_path, ("glEnableClientState", Enum(0x8074)), ("glEnableClientState", Enum(0x8078)),
             ("glVertexPointer", 2, Enum(FLOAT), 0, xy.tobytes()), ("glTexCoordPointer", 2, Enum(FLOAT), 0, st.tobytes()),
             ("glDrawArrays", Enum(4), 0, 3),
             ("glTexCoordPointer", 3, Enum(0x1402), 0, ints.tobytes()),
             ("glDrawElements", Enum(4), 3, Enum(UBYTE), bytes([2, 1, 0])),
             ("glDisableClientState", Enum(0x8078)), ("glDrawArrays", Enum(4), 0, 3))
    draws = [c for c in read_trace(tmp_path / "t.jsonl").commands if c.name.startswith("draw_")]
    assert np.array_equal(draws[0]["arrays"]["texcoord"], st)
    assert np.array_equal(draws[1]["arrays"]["texcoord"], ints)  # integers as they are, not normalised
    assert "texcoord" not in draws[2]["arrays"]


# ------------------------------------------------------------------------------------ texture units

def test_calls_on_texture_units_but_0_are_unmodelled_each(tmp_path):
    one = bytes([1, 2, 3, 4])
    got, summary = imported(
        tmp_path, ("glActiveTexture", Enum(TEXTURE1)), ("glBindTexture", Enum(T2D), 2), tex_image(0, RGBA, 1, 1, RGBA, one),
        ("glTexParameteri", Enum(T2D), Enum(MIN_FILTER), Enum(NEAREST)), ("glTexEnvi", Enum(0x2300), Enum(0x2200), Enum(0x2100)),
        ("glTexGeni", Enum(0x2000), Enum(0x2500), Enum(0x2402)), ("glEnable", Enum(T2D)), ("glDisable", Enum(T2D)),
        ("glMatrixMode", Enum(0x1702)), ("glLoadIdentity",), ("glMultiTexCoord2f", Enum(TEXTURE1), F32(0), F32(0)),
        ("glClientActiveTexture", Enum(TEXTURE1)), ("glEnableClientState", Enum(0x8078)),
        ("glTexCoordPointer", 2, Enum(FLOAT), 0, b"\0" * 8),
        ("glActiveTexture", Enum(TEXTURE0)), ("glClientActiveTexture", Enum(TEXTURE0)), ("glLoadIdentity",),
        ("glTexCoord2f", F32(1), F32(1)), ("glBindTexture", Enum(T2D), 2))
    assert got == [["matrix_mode", "texture"], ["load_identity"], ["tex_coord", 1.0, 1.0], ["bind_texture", 1]]
    assert summary.unmodelled == {
        "glBindTexture (texture unit 1)": [1, 2], "glTexImage2D (texture unit 1)": [1, 3],
        "glTexParameteri (texture unit 1)": [1, 4], "glTexEnvi (texture unit 1)": [1, 5],
        "glTexGeni (texture unit 1)": [1, 6], "glEnable(GL_TEXTURE_2D) (texture unit 1)": [1, 7],
        "glLoadIdentity (texture unit 1)": [1, 10], "glMultiTexCoord2f (texture unit 1)": [1, 11],
        "glEnableClientState(GL_TEXTURE_COORD_ARRAY) (texture unit 1)": [1, 13],
        "glTexCoordPointer (texture unit 1)": [1, 14]}
    assert summary.skipped["glActiveTexture"] == 2 and summary.skipped["glDisable"] == 1


# ------------------------------------------------------------------------------------ what stays unmodelled

def test_unmodelled_texture_forms_are_summarised_never_raised(tmp_path):
    one = bytes([1, 2, 3, 4])
    calls = [tex_image(0, RGBA, 3, 4, RGBA, one * 12), tex_image(0, RGBA, 4, 4, RGBA, one * 16, kind=FLOAT),
             tex_image(0, RGBA, 2, 2, RGBA, one * 9, border=1), tex_image(0, RGBA, 2, 2, RGBA, None),
             tex_image(0, 0x8056, 1, 1, RGBA, one), tex_image(0, RGBA, 1, 1, 0x80E1, one),
             tex_image(0, RGBA, 1, 1, RGBA, one, target=0x0DE0), tex_image(0, RGBA, 1, 1, RGBA, one, target=0x8064),
             ("glCopyTexImage2D", Enum(T2D), 0, Enum(RGBA), 0, 0, 4, 4, 0),
             ("glBindTexture", Enum(0x8513), 1), ("glEnable", Enum(0x806F)),
             ("glTexParameteri", Enum(T2D), Enum(WRAP_S), Enum(0x8370)),
             ("glTexParameteri", Enum(T2D), Enum(MAG_FILTER), Enum(LINEAR_MIPMAP_LINEAR)),
             ("glTexParameteri", Enum(T2D), Enum(0x813D), 0), ("glTexParameterf", Enum(T2D), Enum(BORDER), 1.0),
             ("glTexEnvi", Enum(0x2300), Enum(0x2200), Enum(0x8570)), ("glTexEnvi", Enum(0x2300), Enum(0x8571), Enum(0x2100)),
             ("glTexEnvf", Enum(0x8500), Enum(0x8501), 1.0),
             ("glTexGeni", Enum(0x2002), Enum(0x2500), Enum(0x2402)), ("glTexGeni", Enum(0x2000), Enum(0x2500), Enum(0x8512)),
             ("glTexGeni", Enum(0x2000), Enum(0x2501), 1), ("glMatrixMode", Enum(0x1800)), ("glLoadIdentity",),
             ("glTexCoord2f", F32(0), F32(0))]
    got, summary = imported(tmp_path, *calls)
    assert got == [["tex_coord", 0.0, 0.0]]
    assert summary.unmodelled == {
        "glTexImage2D (sides not powers of two)": [1, 1],
        "glTexImage2D (format GL_RGBA, type GL_FLOAT)": [1, 2],
        "glTexImage2D (a border)": [1, 3],
        "glTexImage2D (no pixels: a null pointer)": [1, 4],
        "glTexImage2D (internal format GL_RGBA4)": [1, 5],
        "glTexImage2D (format GL_BGRA, type GL_UNSIGNED_BYTE)": [1, 6],
        "glTexImage2D(GL_TEXTURE_1D)": [1, 7],
        "glCopyTexImage2D": [1, 9],
        "glBindTexture(GL_TEXTURE_CUBE_MAP)": [1, 10],
        "glEnable(GL_TEXTURE_3D)": [1, 11],
        "glTexParameteri(GL_TEXTURE_WRAP_S, GL_MIRRORED_REPEAT)": [1, 12],
        "glTexParameteri(GL_TEXTURE_MAG_FILTER, GL_LINEAR_MIPMAP_LINEAR)": [1, 13],
        "glTexParameteri(GL_TEXTURE_MAX_LEVEL)": [1, 14],
        "glTexParameterf(GL_TEXTURE_BORDER_COLOR) (one value: a GL error)": [1, 15],
        "glTexEnvi(GL_COMBINE)": [1, 16], "glTexEnvi(GL_COMBINE_RGB)": [1, 17],
        "glTexEnvf(GL_TEXTURE_FILTER_CONTROL)": [1, 18],
        "glTexGeni(GL_R, GL_SPHERE_MAP) (a GL error)": [1, 19],
        "glTexGeni(GL_S, GL_REFLECTION_MAP)": [1, 20], "glTexGeni(GL_OBJECT_PLANE)": [1, 21],
        "glMatrixMode(GL_COLOR)": [1, 22]}
    assert summary.skipped["glTexImage2D"] == 1  # the proxy target: a query
    with pytest.raises(CaptureError, match=r"call 1: glTexImage2D \(sides not powers of two\) is not modelled"):
        imported(tmp_path, *calls, strict=True)


def test_a_short_pixel_blob_is_one_line_naming_the_call(tmp_path):
    with pytest.raises(CaptureError, match=r"call 1: glTexImage2D: cannot be imported: the recorded pixels hold 4 "
                                           r"bytes, a 2x2 image needs 16"):
        imported(tmp_path, tex_image(0, RGBA, 2, 2, RGBA, bytes(4)))


# ------------------------------------------------------------------------------------ round trip

def run_frames(trace, out) -> list[np.ndarray]:
    from archsim.core.outputs import read_png
    from archsim.tools.run import run

    run(str(ROOT / "configs" / "gl-mesa.toml"), str(trace), str(out))
    return [read_png(p) for p in sorted(out.glob("frame-*.png"))]


def scene_image():
    """An 8x8 RGB image: gradients in red and green, a checker in blue."""
    y, x = np.mgrid[0:8, 0:8]
    return np.stack([(x * 32) % 256, (y * 32) % 256, ((x + y) % 2) * 255], axis=2).astype(np.uint8)


def test_a_textured_scene_imports_to_the_frame_of_the_same_scene_written_directly(tmp_path):
    """Two textured quads (immediate mode with a generated mipmap and trilinear filter, then client arrays
    with s and t from object-linear generation and a texture matrix, in decal mode) and an untextured one:
    the capture imported and the trace written with the vocabulary run to the same frame on gl-mesa."""
    img = scene_image()
    padded = np.zeros((8, 9 * 3 + 5), np.uint8)  # row length 9 pixels (27 bytes), aligned to 8: 32 bytes a row
    padded[:, :24] = img.reshape(8, 24)
    quad = np.array([[-0.9, -0.9], [0.1, -0.9], [0.1, 0.1], [-0.9, 0.1]], np.float32)
    st = np.array([[0, 0], [2, 0], [2, 2], [0, 2]], np.float32)
    q2 = quad + np.float32(0.8)
    plane_s, plane_t = [0.5, 0.0, 0.0, 0.5], [0.0, 0.5, 0.0, 0.5]
    w, h = 16, 8
    capture = [
        ("glClearColor", F32(0.1), F32(0.2), F32(0.3), F32(1)), ("glClear", Bitmask(0x4000)),
        ("glGenTextures", 1, [1]), ("glBindTexture", Enum(T2D), 1),
        ("glPixelStorei", Enum(UNPACK_ALIGNMENT), 8), ("glPixelStorei", Enum(UNPACK_ROW_LENGTH), 9),
        tex_image(0, 3, 8, 8, RGB, padded.tobytes()), ("glGenerateMipmap", Enum(T2D)),
        ("glTexParameteri", Enum(T2D), Enum(MIN_FILTER), Enum(LINEAR_MIPMAP_LINEAR)),
        ("glTexParameteri", Enum(T2D), Enum(WRAP_S), Enum(0x812F)),
        ("glEnable", Enum(T2D)), ("glColor3f", F32(1), F32(0.5), F32(1)),
        ("glBegin", Enum(7)), *[c for (x, y), (s, t) in zip(quad, st) for c in
                                 (("glTexCoord2f", F32(s), F32(t)), ("glVertex2f", F32(x), F32(y)))], ("glEnd",),
        ("glTexEnvi", Enum(0x2300), Enum(0x2200), Enum(0x2101)),
        ("glTexGeni", Enum(0x2000), Enum(0x2500), Enum(0x2401)), ("glTexGeni", Enum(0x2001), Enum(0x2500), Enum(0x2401)),
        ("glTexGenfv", Enum(0x2000), Enum(0x2501), [F32(v) for v in plane_s]),
        ("glTexGenfv", Enum(0x2001), Enum(0x2501), [F32(v) for v in plane_t]),
        ("glEnable", Enum(0x0C60)), ("glEnable", Enum(0x0C61)),
        ("glMatrixMode", Enum(0x1702)), ("glRotatef", F32(30), F32(0), F32(0), F32(1)), ("glMatrixMode", Enum(0x1700)),
        ("glEnableClientState", Enum(0x8074)), ("glVertexPointer", 2, Enum(FLOAT), 0, q2.tobytes()),
        ("glDrawArrays", Enum(7), 0, 4),
        ("glDisable", Enum(T2D)), ("glColor3f", F32(0), F32(1), F32(0)),
        ("glBegin", Enum(4)), ("glVertex2f", F32(0.5), F32(-0.9)), ("glVertex2f", F32(0.9), F32(-0.9)),
        ("glVertex2f", F32(0.9), F32(-0.5)), ("glEnd",),
        ("glXSwapBuffers", 0, 0)]
    summary = imported(tmp_path, *capture)[1]  # after a glViewport(0, 0, 16, 8)
    assert summary.unmodelled == {}
    direct = TraceWriter(tmp_path / "d.jsonl", (w, h))
    f = [float(np.float32(v)) for v in (0.1, 0.2, 0.3, 0.5, 0.9)]  # the capture's numbers are float32
    for cmd in [("viewport", 0, 0, w, h), ("clear_color", f[0], f[1], f[2], 1.0), ("clear", ["color"]),
                ("bind_texture", 1), ("tex_image_2d", 0, "rgb8", img), ("generate_mipmap",),
                ("tex_parameter", "min_filter", "linear_mipmap_linear"), ("tex_parameter", "wrap_s", "clamp_to_edge"),
                ("enable", "texture_2d"), ("color", 1.0, 0.5, 1.0), ("begin", "quads"),
                *[c for (x, y), (s, t) in zip(quad.tolist(), st.tolist()) for c in (("tex_coord", s, t), ("vertex", x, y))],
                ("end",), ("tex_env", "decal"), ("tex_gen", "s", "object_linear"), ("tex_gen", "t", "object_linear"),
                ("tex_gen_plane", "s", "object", plane_s), ("tex_gen_plane", "t", "object", plane_t),
                ("enable", "texture_gen_s"), ("enable", "texture_gen_t"),
                ("matrix_mode", "texture"), ("rotate", 30.0, 0.0, 0.0, 1.0), ("matrix_mode", "modelview"),
                ("draw_arrays", "quads", {"vertex": q2.astype(np.float64)}),
                ("disable", "texture_2d"), ("color", 0.0, 1.0, 0.0), ("begin", "triangles"),
                ("vertex", f[3], -f[4]), ("vertex", f[4], -f[4]), ("vertex", f[4], -f[3]), ("end",), ("swap",)]:
        direct.cmd(*cmd)
    direct.close()
    ours, theirs = run_frames(tmp_path / "t.jsonl", tmp_path / "a"), run_frames(tmp_path / "d.jsonl", tmp_path / "b")
    assert len(ours) == len(theirs) == 1
    frame = ours[0]
    assert np.array_equal(frame, theirs[0])
    colours = {tuple(p) for p in frame.reshape(-1, frame.shape[2]).tolist()}
    assert len(colours) > 6  # textured: more than the clear colour, the green triangle and a flat quad
