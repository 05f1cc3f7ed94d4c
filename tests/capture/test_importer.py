"""archsim import (archsim/capture/importer.py, handlers.py): GL calls to trace commands, property tests
over the suffix forms, display lists, client arrays, --frames and --strict, the summary; and every
checked-in capture (tests/capture/make_captures.py made them under Mesa's llvmpipe) imported and run
on configs/gl-mesa.toml against the program's own glReadPixels image."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from apitrace_writer import F32, Bitmask, Enum, Writer
from hypothesis import given, settings
from hypothesis import strategies as st

from archsim.capture import gl
from archsim.capture.importer import import_capture, parse_frames
from archsim.core.errors import CaptureError
from archsim.core.trace import read_trace

ROOT = Path(__file__).resolve().parents[2]
DATA = Path(__file__).parent / "data"
GL_QUADS, GL_TRIANGLES, GL_LINES, GL_FLOAT, GL_UNSIGNED_BYTE = 7, 4, 1, 0x1406, 0x1401


def imported(tmp_path, *calls, frames=(0, None), strict=False, viewport=True):
    """The trace commands (name and arguments, as the JSONL has them) of a capture of these calls."""
    w = Writer(6)
    if viewport:
        w.call("glViewport", 0, 0, 16, 8, fake=True)
    for call in calls:
        w.call(*call)
    (tmp_path / "c.trace").write_bytes(w.snappy())
    summary = import_capture(tmp_path / "c.trace", tmp_path / "t.jsonl", frames, strict)
    lines = (tmp_path / "t.jsonl").read_text().splitlines()
    return [json.loads(line) for line in lines[1 + viewport:]], summary


def commands(tmp_path, *calls, **kw):
    return imported(tmp_path, *calls, **kw)[0]


# ------------------------------------------------------------------------------------ suffix forms

INTS = {"b": (-128, 127), "s": (-32768, 32767), "i": (-2 ** 31, 2 ** 31 - 1), "ub": (0, 255), "us": (0, 65535),
        "ui": (0, 2 ** 32 - 1)}


def gl_value(kind: str, v):
    """The argument as the capture records it: a float32 or float64 for f and d, else the integer."""
    return F32(v) if kind == "f" else float(v) if kind == "d" else int(v)


@settings(max_examples=60)
@given(count=st.sampled_from([2, 3, 4]), kind=st.sampled_from(["s", "i", "f", "d"]), v=st.booleans(),
       xyzw=st.lists(st.integers(-30000, 30000), min_size=4, max_size=4))
def test_every_vertex_form_imports_as_the_float_form(tmp_path_factory, count, kind, v, xyzw):
    tmp = tmp_path_factory.mktemp("v")
    values = xyzw[:count]
    args = [gl_value(kind, x) for x in values]
    form = [(f"glVertex{count}{kind}v", args)] if v else [(f"glVertex{count}{kind}", *args)]
    got = commands(tmp, ("glBegin", Enum(GL_TRIANGLES)), *form, ("glEnd",))
    want = commands(tmp, ("glBegin", Enum(GL_TRIANGLES)), (f"glVertex{count}f", *[F32(x) for x in values]),
                    ("glEnd",))
    assert got == want == [["begin", "triangles"], ["vertex", *map(float, values)], ["end"]]


def expected_colour(kind: str, c: int) -> float:
    """GL 1.1 table 2.6: c / (2^b - 1) unsigned, (2c + 1) / (2^b - 1) signed, as float64."""
    bits = {"b": 8, "s": 16, "i": 32, "ub": 8, "us": 16, "ui": 32}[kind]
    return (c if kind.startswith("u") else 2 * c + 1) / (2 ** bits - 1)


@settings(max_examples=80)
@given(kind=st.sampled_from(sorted(INTS)), data=st.data(), v=st.booleans(), family=st.sampled_from(["Color", "Normal"]))
def test_every_integer_colour_and_normal_form_is_normalised_as_gl_says(tmp_path_factory, kind, data, v, family):
    if family == "Normal" and kind.startswith("u"):
        return  # glNormal has no unsigned forms
    tmp = tmp_path_factory.mktemp("c")
    lo, hi = INTS[kind]
    n = 3 if family == "Normal" else data.draw(st.sampled_from([3, 4]))
    ints = data.draw(st.lists(st.integers(lo, hi), min_size=n, max_size=n))
    name = f"gl{family}{n}{kind}" + ("v" if v else "")
    got = commands(tmp, (name, ints) if v else (name, *ints))[0]
    want = [expected_colour(kind, c) for c in ints]
    assert got[0] == family.lower()
    # float32 of the GL value: Mesa's operation order (gl.normalised) is within an ulp of it
    assert np.allclose(got[1:], want, rtol=2 ** -22, atol=0), (got, want)
    floats = commands(tmp, (f"gl{family}{n}f", *[F32(x) for x in got[1:]]))[0]
    assert floats == got  # and it is exactly what the float form with those floats imports as


def test_vertex_arrays_of_every_type_and_a_stride(tmp_path):
    xy = np.array([[0, 0], [7, 1], [3, 6], [9, 9]], np.int16)
    rgba = np.array([[255, 0, 0, 255], [0, 255, 0, 128], [0, 0, 255, 0], [10, 20, 30, 40]], np.uint8)
    interleaved = b"".join(a.tobytes() + b"\0\0" + c.tobytes() for a, c in zip(xy, rgba))  # 4+2+4 = 10 bytes
    got = commands(tmp_path, ("glEnableClientState", Enum(0x8074)), ("glEnableClientState", Enum(0x8076)),
                   ("glVertexPointer", 2, Enum(0x1402), 10, interleaved[:36]),
                   ("glColorPointer", 4, Enum(GL_UNSIGNED_BYTE), 10, interleaved[6:]),
                   ("glDrawArrays", Enum(GL_QUADS), 0, 4),
                   ("glDrawElements", Enum(GL_TRIANGLES), 3, Enum(GL_UNSIGNED_BYTE), bytes([3, 1, 0])))
    trace = read_trace(tmp_path / "t.jsonl")
    arrays = trace.commands[1]["arrays"]
    assert got[0][:2] == ["draw_arrays", "quads"] and np.array_equal(arrays["vertex"], xy)
    assert np.array_equal(arrays["color"], gl.normalised(rgba, "ub"))
    elements = trace.commands[2]
    assert elements.name == "draw_elements" and elements["indices"].tolist() == [3, 1, 0]
    assert np.array_equal(elements["arrays"]["vertex"], xy)


# ------------------------------------------------------------------------------------ lists, frames, summary

def test_display_lists_expand_where_called(tmp_path):
    got = commands(tmp_path,
                   ("glNewList", 5, Enum(gl.COMPILE)), ("glTranslatef", F32(1), F32(2), F32(3)), ("glEndList",),
                   ("glNewList", 6, Enum(gl.COMPILE_AND_EXECUTE)), ("glCallList", 5), ("glScalef", F32(2), F32(2), F32(2)),
                   ("glEndList",),
                   ("glListBase", 4), ("glCallLists", 2, Enum(GL_UNSIGNED_BYTE), bytes([2, 1])),
                   ("glDeleteLists", 5, 1), ("glCallList", 6), ("glCallList", 99))
    t, s = ["translate", 1.0, 2.0, 3.0], ["scale", 2.0, 2.0, 2.0]
    assert got == [t, s,  # compiled and executed: list 6 (which calls 5)
                   t, s, t,  # glCallLists(6, 5) through the base 4
                   s]  # list 5 deleted: list 6 calls nothing there; list 99 was never defined


def test_a_list_that_calls_itself_stops_at_the_nesting_limit(tmp_path):
    got = commands(tmp_path, ("glNewList", 1, Enum(gl.COMPILE)), ("glTranslatef", F32(1), F32(0), F32(0)),
                   ("glCallList", 1), ("glEndList",), ("glCallList", 1))
    assert len(got) == 64


def frame(k):
    return [("glClear", Bitmask(0x4000)), ("glColor3f", F32(k), F32(0), F32(0)), ("glXSwapBuffers", 0, 0)]


def test_frames_keep_state_of_earlier_frames_but_not_their_pixels(tmp_path):
    calls = [c for k in range(4) for c in frame(k)]
    got, summary = imported(tmp_path, *calls, frames=parse_frames("1:3"))
    assert got == [["color", 0.0, 0.0, 0.0], ["clear", ["color"]], ["color", 1.0, 0.0, 0.0], ["swap"],
                   ["clear", ["color"]], ["color", 2.0, 0.0, 0.0], ["swap"]]
    assert summary.frames == 3 and summary.calls == 1 + 9  # stopped after frame 2's swap
    assert parse_frames(":2") == (0, 2) and parse_frames("2:") == (2, None)
    for bad in ("2:2", "x", "1-3"):
        with pytest.raises(CaptureError, match="--frames"):
            parse_frames(bad)


def test_unmodelled_calls_are_summarised_and_strict_refuses_the_first(tmp_path):
    calls = [("glEnable", Enum(0x0DE0)), ("glTexGeni", Enum(0x2000), Enum(0x2500), Enum(0x8512)), ("glBegin", Enum(GL_LINES)),
             ("glVertex2f", F32(0), F32(0)), ("glEnd",), ("glFogf", Enum(0x0B62), F32(1)), ("glFogf", Enum(0x0B62), F32(2)),
             ("glGetError",), ("glFlush",), ("glEnable", Enum(0x0BD0)), ("glDisable", Enum(0x0B60))]
    got, summary = imported(tmp_path, *calls)
    assert got == []
    assert summary.unmodelled == {"glEnable(GL_TEXTURE_1D)": [1, 1], "glTexGeni(GL_S, GL_REFLECTION_MAP)": [1, 2],
                                  "glBegin(GL_LINES)": [1, 3], "glFogf": [2, 6]}
    assert summary.skipped == {"glGetError": 1, "glFlush": 1, "glEnable": 1, "glDisable": 1}
    assert "glFogf" in "\n".join(summary.lines("c.trace", "t.jsonl"))
    with pytest.raises(CaptureError, match=r"c\.trace: call 1: glEnable\(GL_TEXTURE_1D\) is not modelled .*--strict"):
        imported(tmp_path, *calls, strict=True)


def test_bad_input_is_one_line_naming_the_call(tmp_path):
    with pytest.raises(CaptureError, match="no glViewport"):
        imported(tmp_path, ("glClear", Bitmask(0x4000)), viewport=False)
    with pytest.raises(CaptureError, match=r"call 3: glDrawArrays: cannot be imported: the recorded array holds 1 elements, the draw call reads 3"):
        imported(tmp_path, ("glEnableClientState", Enum(0x8074)), ("glVertexPointer", 2, Enum(GL_FLOAT), 0, b"\0" * 8),
                 ("glDrawArrays", Enum(GL_TRIANGLES), 0, 3))
    with pytest.raises(CaptureError, match=r"call 1: glClearColor imports as clear_color, which archsim refuses"):
        imported(tmp_path, ("glClearColor", float("nan"), 0.0, 0.0, 0.0))


# ------------------------------------------------------------------------------------ the test captures

MANIFEST = json.loads((DATA / "captures.json").read_text())
PROGRAMS = sorted(k for k in MANIFEST if not k.startswith("_") and k != "texture")


@pytest.mark.parametrize("name", PROGRAMS)
def test_capture_renders_as_the_program_saw_it_under_mesa(tmp_path, name):
    """Each program's last frame, imported and run on configs/gl-mesa.toml, against its own glReadPixels
    image under llvmpipe. The bound is tests/test_mesa_oracle.py's: with gl-mesa archsim covers exactly
    llvmpipe's pixels, accumulates bit for bit, and rounds Gouraud and lit colours within one level
    (the programs shade smoothly only under orthographic projections, where that bound holds; the
    perspective one, depth_of_field, shades flat). Measured: every pixel of all four within 1."""
    from archsim.core.outputs import read_png
    from archsim.tools.run import run

    summary = import_capture(DATA / f"{name}.trace", tmp_path / "t.jsonl")
    assert summary.unmodelled == {} and summary.frames >= 1
    run(str(ROOT / "configs" / "gl-mesa.toml"), str(tmp_path / "t.jsonl"), str(tmp_path / "out"))
    ours = read_png(sorted((tmp_path / "out").glob("frame-*.png"))[-1]).astype(int)
    mesa = read_png(DATA / MANIFEST[name]["image"]).astype(int)
    assert (mesa > 30).any(axis=2).mean() > 0.1  # the image shows something
    assert np.abs(ours - mesa).max() <= 1, (name, int(np.abs(ours - mesa).max()))


def test_texture_capture_textures_as_mesa_did_and_summarises_the_rest(tmp_path):
    """texture.c's textured quad (a 2x2 RGB texture, alignment 1, nearest filters, modulated by grey) imports,
    and on configs/gl-mesa.toml its pixels are Mesa's exactly; its glArrayElement triangle and its line are
    unmodelled, so --strict refuses the first glArrayElement."""
    from archsim.core.outputs import read_png
    from archsim.tools.run import run

    summary = import_capture(DATA / "texture.trace", tmp_path / "t.jsonl")
    assert set(summary.unmodelled) == {"glArrayElement (apitrace records no user arrays for it)", "glBegin(GL_LINES)"}
    trace = read_trace(tmp_path / "t.jsonl")
    image = next(c for c in trace.commands if c.name == "tex_image_2d")
    assert image["format"] == "rgb8" and image["image"].tolist() == [[[255, 0, 0], [0, 255, 0]],
                                                                      [[0, 0, 255], [255, 255, 255]]]
    run(str(ROOT / "configs" / "gl-mesa.toml"), str(tmp_path / "t.jsonl"), str(tmp_path / "out"))
    ours = read_png(sorted((tmp_path / "out").glob("frame-*.png"))[-1]).astype(int)
    mesa = read_png(DATA / MANIFEST["texture"]["image"]).astype(int)
    quad = (slice(32, 61), slice(32, 61))  # window pixels 32..60 (rows bottom to top)
    texels = {(128, 0, 0), (0, 128, 0), (0, 0, 128), (128, 128, 128)}  # modulated by the grey
    assert texels <= {tuple(p) for p in mesa[quad].reshape(-1, 3).tolist()}
    assert np.array_equal(ours[quad], mesa[quad])
    first = summary.unmodelled["glArrayElement (apitrace records no user arrays for it)"][1]
    with pytest.raises(CaptureError, match=rf"texture\.trace: call {first}: glArrayElement .*is not modelled"):
        import_capture(DATA / "texture.trace", tmp_path / "u.jsonl", strict=True)
    assert not (tmp_path / "u.jsonl").exists()


def test_motion_blur_frames_select_the_last_frame(tmp_path):
    import_capture(DATA / "motion_blur.trace", tmp_path / "all.jsonl")
    summary = import_capture(DATA / "motion_blur.trace", tmp_path / "one.jsonl", parse_frames("1:"))
    assert summary.frames == 2
    one = read_trace(tmp_path / "one.jsonl")
    assert sum(c.name == "swap" for c in one.commands) == 1
