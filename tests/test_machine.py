"""The raster pipeline end to end: traces that draw geometry, through every unit into the framebuffer."""

import contextlib
import gc

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from archsim.core import jit
from archsim.tools.bench import write_bench_trace
from archsim.core.config import load_config
from archsim.core.errors import TraceError
from archsim.machine import Machine
from archsim.units import fragment_path
from archsim.core.trace import TraceWriter, read_trace
from tests.tools.test_cli import ROOT, VGX

CONFIG = load_config(VGX)


def render(tmp_path, build, window=(32, 32), overrides=(), name="t.jsonl"):
    path = tmp_path / name
    with TraceWriter(path, window) as w:
        w.cmd("viewport", 0, 0, *window)
        build(w)
        w.cmd("swap")
    machine = Machine(load_config(VGX, overrides), read_trace(path))
    frames = []
    stats = machine.run(lambda i, rgba: frames.append(rgba.copy()))
    return frames[-1], stats.totals(), machine


def ortho_pixels(w, size=32):
    """Object coordinates = window pixels."""
    w.cmd("matrix_mode", "projection")
    w.cmd("load_identity")
    w.cmd("ortho", 0.0, float(size), 0.0, float(size), -1.0, 1.0)
    w.cmd("matrix_mode", "modelview")
    w.cmd("load_identity")


def test_flat_triangle_covers_its_pixel_centres(tmp_path):
    def build(w):
        ortho_pixels(w)
        w.cmd("color", 1.0, 0.0, 0.0)
        w.cmd("begin", "triangles")
        for x, y in ((2, 2), (20, 2), (2, 20)):
            w.cmd("vertex", float(x), float(y))
        w.cmd("end")

    img, totals, _ = render(tmp_path, build)
    covered = img[..., 0] == 255
    # pixel centres (x + 0.5, y + 0.5) strictly inside x >= 2, y >= 2, x + y <= 22 (owned edges included)
    y, x = np.mgrid[0:32, 0:32]
    cx, cy = x + 0.5, y + 0.5
    want = (cx > 2) & (cy > 2) & (cx + cy < 22)
    assert np.array_equal(covered, want)
    assert totals["vertex_reorganizer.triangles"] == 1
    assert sum(v for k, v in totals.items() if k.endswith(".fragments") and k.startswith("image_engine")) == want.sum()


def test_a_one_pixel_column_lands_on_one_span_processor(tmp_path):
    def build(w):
        ortho_pixels(w)
        w.cmd("begin", "quads")
        for x, y in ((7.0, 1.0), (8.0, 1.0), (8.0, 31.0), (7.0, 31.0)):
            w.cmd("vertex", x, y)
        w.cmd("end")

    _, totals, _ = render(tmp_path, build)
    n_sp = sum(1 for k in totals if k.startswith("span_processor[") and k.endswith("].fragments"))
    per_sp = [totals[f"span_processor[{i}].fragments"] for i in range(n_sp)]
    assert per_sp == [30 if i == 7 % n_sp else 0 for i in range(n_sp)] and n_sp in (5, 10)


def test_depth_test_keeps_the_nearer_triangle(tmp_path):
    def build(w):
        ortho_pixels(w)
        w.cmd("enable", "depth_test")
        w.cmd("clear", ["color", "depth"])
        # glOrtho(..., -1, 1): object z = 0.5 is nearer (window z 0.25) than z = -0.5 (0.75); near first
        for colour, z in (((0.0, 1.0, 0.0), 0.5), ((1.0, 0.0, 0.0), -0.5)):
            w.cmd("color", *colour)
            w.cmd("begin", "triangles")
            for x, y in ((0, 0), (32, 0), (0, 32)):
                w.cmd("vertex", float(x), float(y), z)
            w.cmd("end")

    img, totals, _ = render(tmp_path, build)
    assert img[4, 4].tolist()[:3] == [0, 255, 0]
    assert sum(totals[f"image_engine[{i}].depth_fail"] for i in range(20)) > 0


def test_clipping_a_huge_triangle_fills_the_window(tmp_path):
    def build(w):
        ortho_pixels(w)
        w.cmd("begin", "triangles")
        for x, y in ((-1e30, -1e30), (1e30, -1e30), (0.0, 1e30)):
            w.cmd("vertex", x, y)
        w.cmd("end")

    img, totals, _ = render(tmp_path, build)
    assert np.all(img[..., 0] == 255)
    assert totals["geometry_engine.clipped"] == 1


def test_the_timing_models_error_comes_before_a_later_commands(tmp_path):
    """The timing model runs on its own thread (machine._BackEnd), behind the functional models:
    a record it refuses (software accumulation costed past MAX_TICKS) is the run's error even when a
    later command fails in the functional models first, and a run without it fails at that command."""
    absurd = ["host.accumulate_loads=10000", "host.load_cycles=9999.000001"]
    base = ROOT / "configs" / "vgx-base.toml"

    def run(overrides, bad_after: bool):
        path = tmp_path / "t.jsonl"
        with TraceWriter(path, (256, 256)) as w:  # (the corpus's timing-overflow case)
            w.cmd("viewport", 0, 0, 256, 256)
            w.cmd("clear", ["color"])
            w.cmd("accum", "accumulate", 0.5)
            for _ in range(20):  # enough commands for the functional models to run ahead of the thread
                w.cmd("clear", ["color"])
            if bad_after:
                w.cmd("frustum", 0.0, 0.0, -1.0, 1.0, 1.0, 10.0)
        Machine(load_config(base, overrides), read_trace(path)).run(lambda i, rgba: None)

    with pytest.raises(TraceError, match=r"t.jsonl:4: accum: its timing .*MAX_TICKS"):
        run(absurd, bad_after=True)
    with pytest.raises(TraceError, match=r"t.jsonl:4: accum: its timing .*MAX_TICKS"):
        run(absurd, bad_after=False)
    with pytest.raises(TraceError, match=r"t.jsonl:25: frustum: "):
        run([], bad_after=True)


def test_bad_geometry_is_a_one_line_error_naming_the_line(tmp_path):
    def overflow(w):
        w.cmd("scale", 1e25, 1e25, 1.0)
        w.cmd("scale", 1e25, 1e25, 1.0)
        w.cmd("begin", "triangles")
        for _ in range(3):
            w.cmd("vertex", 1.0, 1.0)
        w.cmd("end")

    with pytest.raises(TraceError, match=r"t.jsonl:9: end: vertex 0 transforms to non-finite coordinates"):
        render(tmp_path, overflow)

    def lit_overflow(w):  # the same lit: the normal matrix of that modelview overflows too, but the vertex comes first
        w.cmd("enable", "lighting")
        w.cmd("enable", "light0")
        overflow(w)

    with pytest.raises(TraceError, match=r"t.jsonl:11: end: vertex 0 transforms to non-finite coordinates"):
        render(tmp_path, lit_overflow)

    def normalize_overflow(w):  # GL_NORMALIZE of a normal whose square overflows float32: numpy's error, as before
        for cmd in (("enable", "lighting"), ("enable", "light0"), ("enable", "normalize"), ("normal", 1e20, 1e20, 1e20),
                    ("begin", "triangles"), ("vertex", 0.0, 0.0), ("vertex", 0.5, 0.0), ("vertex", 0.0, 0.5), ("end",)):
            w.cmd(*cmd)

    with pytest.raises(TraceError, match=r"t.jsonl:11: end: the command's values overflow the geometry engine's "
                                         r"float32 arithmetic"):
        render(tmp_path, normalize_overflow)
    with pytest.raises(TraceError, match=r"t.jsonl:3: viewport: a 9000x10 viewport is larger than this config's "
                                         r"raster arithmetic allows: 8192 pixels"):
        render(tmp_path, lambda w: w.cmd("viewport", 0, 0, 9000, 10))
    with pytest.raises(TraceError, match=r"t.jsonl:3: enable: light5: the config's geometry engine evaluates 4 "
                                         r"lights \(geometry.max_lights\)"):
        render(tmp_path, lambda w: w.cmd("enable", "light5"), overrides=["geometry.max_lights=4"])
    with pytest.raises(TraceError, match=r"t.jsonl:4: clear: not allowed between begin and end"):
        render(tmp_path, lambda w: (w.cmd("begin", "triangles"), w.cmd("clear", ["color"])))
    with pytest.raises(TraceError, match=r"t.jsonl:3: end: end without begin"):
        render(tmp_path, lambda w: w.cmd("end"))
    with pytest.raises(TraceError, match=r"t.jsonl:3: frustum: "):
        render(tmp_path, lambda w: w.cmd("frustum", 0.0, 0.0, -1.0, 1.0, 1.0, 10.0))
    with pytest.raises(TraceError, match=r"t.jsonl:3: pop_matrix: the modelview stack holds one matrix"):
        render(tmp_path, lambda w: w.cmd("pop_matrix"))


def test_too_few_vertices_draw_nothing_as_opengl_says(tmp_path):
    def build(w):
        ortho_pixels(w)
        w.cmd("begin", "triangles")
        w.cmd("vertex", 1.0, 1.0)
        w.cmd("vertex", 30.0, 1.0)
        w.cmd("end")

    img, totals, _ = render(tmp_path, build)
    assert not img.any() and totals["vertex_reorganizer.vertices_ignored"] == 2


def test_plain_python_and_numba_give_identical_images_and_work(tmp_path):
    path = tmp_path / "bench.jsonl"
    write_bench_trace(path, passes=2, triangles=200, size=64)
    trace = read_trace(path)
    results = []
    for jitted in (True, False):
        frames = []
        machine = Machine(CONFIG, trace)
        if jitted:
            stats = machine.run(lambda i, rgba: frames.append(rgba.copy()))
        else:
            with jit.disabled():
                stats = machine.run(lambda i, rgba: frames.append(rgba.copy()))
        results.append((frames, {**stats.totals(), **stats.timing_totals}))
    (fa, ta), (fb, tb) = results
    assert all(np.array_equal(a, b) for a, b in zip(fa, fb)) and ta == tb
    assert fa[-1].any()  # something was drawn


def test_span_direction_and_tie_rule_change_grouping_not_coverage(tmp_path):
    path = tmp_path / "mesh.jsonl"
    write_bench_trace(path, passes=1, triangles=300, size=48)
    trace = read_trace(path)
    coverage, per_sp = [], []
    for over in ([], ["raster.span_direction=horizontal"], ["raster.tie_rule=top-left"]):
        machine = Machine(load_config(VGX, over), trace)
        frames = []
        totals = machine.run(lambda i, rgba: frames.append(rgba.copy())).totals()
        coverage.append(frames[-1][..., :3].any(axis=2))
        per_sp.append([totals[f"span_processor[{i}].spans"] for i in range(5)])
    assert np.array_equal(coverage[0], coverage[1])  # the same pixels, grouped in columns or rows
    assert per_sp[0] != per_sp[1]
    assert abs(int(coverage[2].sum()) - int(coverage[0].sum())) < coverage[0].sum() // 20  # ties only


def test_viewport_limit_follows_the_subpixel_bits(tmp_path):
    """The raster arithmetic's range (2**17 subpixel units: 511 pixels with 8 subpixel bits) limits the
    viewport; every viewport, the window's default one included, is checked before the run starts."""
    with pytest.raises(TraceError, match=r"t.jsonl:4: viewport: a 600x10 viewport is larger than this config's "
                                         r"raster arithmetic allows: 511 pixels with geometry.subpixel_bits = 8"):
        render(tmp_path, lambda w: (w.cmd("swap"), w.cmd("viewport", 0, 0, 600, 10)), window=(16, 16),
               overrides=["geometry.subpixel_bits=8"])
    path = tmp_path / "default.jsonl"
    with TraceWriter(path, (512, 16)) as w:  # no viewport command: the draw uses the window's
        w.cmd("swap")
        triangle_at(((0.0, 0.0), (1.0, 0.0), (0.0, 1.0)))(w)
    with pytest.raises(TraceError, match=r"default.jsonl:3: begin: the window's default viewport: a 512x16 viewport"):
        Machine(load_config(VGX, ["geometry.subpixel_bits=8"]), read_trace(path))  # before the run
    with pytest.raises(TraceError, match=r"reaches past \+-512 pixels"):
        render(tmp_path, lambda w: w.cmd("viewport", 300, 0, 300, 10), window=(16, 16),
               overrides=["geometry.subpixel_bits=8"])
    img, _, _ = render(tmp_path, lambda w: (ortho_pixels(w), w.cmd("begin", "triangles"),
                                             *[w.cmd("vertex", x, y) for x, y in ((0.0, 0.0), (32.0, 0.0), (0.0, 32.0))],
                                             w.cmd("end")), overrides=["geometry.subpixel_bits=8"])
    assert img[..., 0].any()


def triangle_at(corners, z=0.0):
    def build(w):
        w.cmd("begin", "triangles")
        for x, y in corners:
            w.cmd("vertex", x, y, z)
        w.cmd("end")
    return build


def test_gl_accepts_large_and_empty_viewports_and_clamps_depth_values(tmp_path):
    """OpenGL 1.1: a viewport may be larger than the window (what falls outside is not drawn) or empty
    (nothing is drawn); glDepthRange and glClearDepth clamp their values to [0, 1]."""
    tri = triangle_at(((2.0, 2.0), (20.0, 2.0), (2.0, 20.0)))
    small, _, _ = render(tmp_path, lambda w: (ortho_pixels(w), w.cmd("color", 1.0, 0.0, 0.0), tri(w)))
    large, _, _ = render(tmp_path, lambda w: (w.cmd("viewport", -32, -32, 96, 96), ortho_pixels(w, 96),
                                               w.cmd("translate", 32.0, 32.0, 0.0), w.cmd("color", 1.0, 0.0, 0.0),
                                               tri(w)))
    assert small[..., 0].any() and np.array_equal(small, large)
    empty, totals, _ = render(tmp_path, lambda w: (w.cmd("viewport", 4, 4, 0, 0), ortho_pixels(w), tri(w)))
    assert not empty.any() and totals["poly_engine.triangles_set_up"] == 0

    def depth(build):
        _, _, machine = render(tmp_path, lambda w: (ortho_pixels(w), w.cmd("enable", "depth_test"), build(w),
                                                     w.cmd("clear", ["depth"]), tri(w)))
        return machine.framebuffer.depth.copy()

    clamped = depth(lambda w: (w.cmd("depth_range", -0.5, 1.5), w.cmd("clear_depth", 2.0)))
    plain = depth(lambda w: (w.cmd("depth_range", 0.0, 1.0), w.cmd("clear_depth", 1.0)))
    assert np.array_equal(clamped, plain) and (plain == (1 << 24) - 1).any() and (plain < (1 << 24) - 1).any()


def test_accum_convolve_reads_replicated_neighbours_at_the_window_edge(tmp_path):
    image = np.random.default_rng(3).integers(0, 256, (3, 4, 4), dtype=np.uint8)
    left = [0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0]  # tap (i, j) = (0, 1): the pixel at (x - 1, y)
    below = [0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]  # tap (1, 0): the pixel at (x, y - 1)

    def build(kernel):
        def b(w):
            w.cmd("draw_pixels", 0, 0, image)
            w.cmd("clear", ["accum"])
            w.cmd("accum_convolve", kernel)
            w.cmd("accum", "return", 1.0)
        return b

    out, totals, _ = render(tmp_path, build(left), window=(4, 3), name="l.jsonl")
    assert np.array_equal(out, image[:, [0, 0, 1, 2]])
    assert totals["accumulation_buffer.convolve_ops"] == 1 and totals["accumulation_buffer.convolve_pixels"] == 12
    out, _, _ = render(tmp_path, build(below), window=(4, 3), name="b.jsonl")
    assert np.array_equal(out, image[[0, 0, 1]])


@pytest.mark.parametrize("frac", [0, 12])
def test_smooth_colour_is_the_plane_through_the_corner_colours_rounded_once(tmp_path, frac):
    """geometry.colour_frac_bits: corner colours leave the Geometry Engine rounded to 8 + frac bits,
    and each pixel's colour is their exact plane rounded once (nearest-up). A triangle on the subpixel
    grid, inside the window (no clipping), its colours off the 8-bit steps: with frac bits, every
    pixel whose exact colour lies farther than 2**-6 of a step from a rounding tie is the exact plane
    rounded; with none, the corners are rounded first and many pixels are not."""
    corners = ((1.0, 1.5), (30.25, 4.0), (6.5, 29.75))
    colours = ((0.1234, 0.9, 0.333), (0.71, 0.05, 0.5555), (0.42, 0.61, 0.07))

    def build(w):
        ortho_pixels(w)
        w.cmd("shade_model", "smooth")
        w.cmd("begin", "triangles")
        for (x, y), c in zip(corners, colours):
            w.cmd("color", *c)
            w.cmd("vertex", x, y)
        w.cmd("end")

    img, _, _ = render(tmp_path, build, overrides=[f"geometry.colour_frac_bits={frac}"])
    (x0, y0), (x1, y1), (x2, y2) = corners
    y, x = np.mgrid[0:32, 0:32] + 0.5
    area = (x1 - x0) * (y2 - y0) - (x2 - x0) * (y1 - y0)
    l1 = ((x - x0) * (y2 - y0) - (x2 - x0) * (y - y0)) / area
    l2 = ((x1 - x0) * (y - y0) - (x - x0) * (y1 - y0)) / area
    inside = (l1 > 0) & (l2 > 0) & (l1 + l2 < 1)
    c = np.array(colours, np.float32).astype(np.float64)
    exact = ((1 - l1 - l2)[..., None] * c[0] + l1[..., None] * c[1] + l2[..., None] * c[2]) * 255
    clear = np.abs(exact - np.floor(exact) - 0.5) > 2**-6  # not within 2**-6 of a tie
    want = np.floor(exact + 0.5)
    got = img[..., :3].astype(np.float64)
    assert inside.sum() > 300 and np.all(np.abs(got - exact)[inside] < 1)
    if frac:
        assert not np.any((got != want) & clear & inside[..., None])
    else:
        assert np.count_nonzero((got != want) & clear & inside[..., None]) > 50


def run_batched(cfg, trace, merge: bool = True):
    """A run's frames, its stats.json and the sizes of the batches Machine._flush ran; merge False: every
    draw call a batch of its own (the reference a batch must equal)."""
    import archsim.machine as M
    saved, M.MERGE_VERTICES = M.MERGE_VERTICES, (M.MERGE_VERTICES if merge else -1)
    try:
        machine = Machine(cfg, trace)
        batches = []
        flush = machine._flush
        machine._flush = lambda: (batches.append(len(machine._pending)), flush())[1]
        frames = []
        stats = machine.run(lambda i, rgba: frames.append(rgba.copy()))
    finally:
        M.MERGE_VERTICES = saved
    return frames, stats.to_json({}), [n for n in batches if n]


PRIMS = ["triangles", "triangle_strip", "triangle_fan", "quads", "quad_strip", "polygon"]


@settings(max_examples=25, deadline=None)
@given(draws=st.lists(st.tuples(st.sampled_from(PRIMS), st.integers(1, 9), st.booleans(), st.booleans(),
                                st.sampled_from(["none", "translate", "push-rotate-pop", "colour", "normal",
                                                 "projection", "shading", "material", "back-material",
                                                 "material-again", "depth-func", "depth-mask", "stencil", "blend",
                                                 "colour-mask", "depth-off", "lighting-off", "lighting-on"]),
                                st.integers(0, 2**32 - 1), st.booleans()), min_size=2, max_size=7),
       config=st.sampled_from(["vgx.toml", "gl-mesa.toml", "reality-engine.toml"]), cull=st.booleans(), flat=st.booleans(),
       lit=st.sampled_from(["off", "on", "two-sided", "colour-material"]))
def test_consecutive_draw_calls_run_as_one_batch_give_what_they_give_one_by_one(draws, config, cull, flat, lit,
                                                                                tmp_path_factory):
    """Machine._flush runs consecutive draw calls of one state but for the modelview and the materials
    as one batch: frames, every unit's work and the timing (every draw call's row, the frame's figures)
    must be those of one call at a time, whatever the primitives, indices, clipping (vertices past the
    window and behind the eye), culling, shading and lighting (one- or two-sided, colour material),
    and whatever comes between two calls: nothing, modelview, colour, normal or material commands
    (which the batch carries; a material set to what it was, too), the fragment state's commands (the
    depth function and mask, the stencil test, blending, the colour mask, the depth test off: the
    batch carries each call's, on the single-sample path; the multisample config's batch ends),
    lighting turned off or on (the batch carries it: its runs of lit and unlit calls timed as records of
    their own), or a projection or shading change (which ends it); vertex arrays or begin ... end."""
    path = tmp_path_factory.mktemp("merge") / "t.jsonl"
    with TraceWriter(path, (24, 20)) as w:
        w.cmd("viewport", 0, 0, 24, 20)
        w.cmd("frustum", -1.0, 1.0, -1.0, 1.0, 1.0, 10.0)
        w.cmd("matrix_mode", "modelview")
        w.cmd("enable", "depth_test")
        w.cmd("clear", ["color", "depth"])  # (the depth memory starts at 0, where no fragment passes)
        if cull:
            w.cmd("enable", "cull_face")
        if flat:
            w.cmd("shade_model", "flat")
        if lit != "off":
            w.cmd("light", 0, "position", [0.3, 0.5, 1.0, 0.0])
            for cap in ("lighting", "light0", "normalize"):
                w.cmd("enable", cap)
        if lit == "two-sided":
            w.cmd("light_model", "two_side", [1.0])
        if lit == "colour-material":
            w.cmd("color_material", "front", "diffuse")
            w.cmd("enable", "color_material")
        for k, (prim, n, indexed, colours, between, seed, immediate) in enumerate(draws):
            r = np.random.default_rng(seed)
            pos = np.column_stack([r.uniform(-3, 3, (n, 2)), r.uniform(-4, 0.5, n)])
            arrays = {"vertex": pos, "normal": r.uniform(-1, 1, (n, 3))}
            if colours:
                arrays["color"] = r.uniform(0, 1, (n, 4))
            if immediate:  # begin, a colour and normal per vertex if given, end
                w.cmd("begin", prim)
                for j, p in enumerate(pos):
                    if colours:
                        w.cmd("color", *map(float, arrays["color"][j]))
                        w.cmd("normal", *map(float, arrays["normal"][j]))
                    w.cmd("vertex", *map(float, p))
                w.cmd("end")
            elif indexed:
                w.cmd("draw_elements", prim, r.integers(0, n, r.integers(0, 10)), arrays)
            else:
                w.cmd("draw_arrays", prim, arrays)
            if between == "translate":
                w.cmd("translate", 0.25, 0.0, -0.5)
            elif between == "push-rotate-pop":
                w.cmd("push_matrix")
                w.cmd("rotate", 30.0, 0.0, 1.0, 0.2)
                w.cmd("draw_arrays", "triangles", {"vertex": pos[:3]} if n >= 3 else {"vertex": pos})
                w.cmd("pop_matrix")
            elif between == "colour":  # the current colour: the batch goes on (it is in the arrays)
                w.cmd("color", 0.5, 0.25, 1.0, 1.0)
            elif between == "normal":
                w.cmd("normal", 0.0, 0.6, 0.8)
            elif between == "material":  # the batch goes on, each call lit by its own material
                w.cmd("material", "front", "ambient_and_diffuse", [*map(float, r.uniform(0, 1, 3)), 1.0])
                w.cmd("material", "front", "shininess", [float(r.uniform(0, 128))])
            elif between == "back-material":
                w.cmd("material", "back", "diffuse", [*map(float, r.uniform(0, 1, 3)), 1.0])
                w.cmd("material", "front_and_back", "specular", [*map(float, r.uniform(0, 1, 3)), 1.0])
            elif between == "material-again":  # the material it has: the decoder keeps the same one
                w.cmd("material", "front", "emission", [0.0, 0.0, 0.0, 1.0])
            elif between == "depth-func":  # the fragment state: the batch goes on, each call with its own
                w.cmd("depth_func", ["less", "lequal", "greater", "always", "notequal"][int(r.integers(0, 5))])
            elif between == "depth-mask":
                w.cmd("depth_mask", bool(r.integers(0, 2)))
            elif between == "stencil":
                w.cmd("enable", "stencil_test")
                w.cmd("stencil_func", ["always", "equal", "notequal"][int(r.integers(0, 3))], int(r.integers(0, 3)), 255)
                w.cmd("stencil_op", "keep", "incr", ["replace", "incr", "invert"][int(r.integers(0, 3))])
            elif between == "blend":
                w.cmd("enable", "blend")
                w.cmd("blend_func", "src_alpha", "one_minus_src_alpha")
            elif between == "colour-mask":
                w.cmd("color_mask", True, bool(r.integers(0, 2)), False, True)
            elif between == "depth-off":
                w.cmd("disable", "depth_test")
            elif between == "lighting-off":  # lighting off and on: each call lit or not, in one batch
                w.cmd("disable", "lighting")
            elif between == "lighting-on":
                w.cmd("enable", "lighting")
                w.cmd("material", "front", "diffuse", [*map(float, r.uniform(0, 1, 3)), 1.0])
            elif between == "shading":  # a change the snapshot holds: the batch ends
                w.cmd("shade_model", "smooth" if flat else "flat")
            elif between == "projection":
                w.cmd("matrix_mode", "projection")
                w.cmd("translate", 0.1, 0.0, 0.0)
                w.cmd("matrix_mode", "modelview")
        w.cmd("swap")
    trace, cfg = read_trace(path), load_config(str(ROOT / "configs" / config))

    (frames, merged, _), (frames1, alone, _) = run_batched(cfg, trace), run_batched(cfg, trace, False)
    assert len(frames) == len(frames1) and all(np.array_equal(a, b) for a, b in zip(frames, frames1))
    assert merged == alone


def test_draw_calls_with_their_own_materials_run_as_one_batch_lit_each_by_its_own(tmp_path):
    """Draw calls apart only by material commands go down the chain as one batch (Machine._flush), each
    call lit by its own material; a pass drawn again with the same vertices and modelviews but another
    material for its second call is lit anew (the Geometry Engine's memo of eye coordinates and
    colours is keyed by the calls' materials too). Frames and statistics as one call at a time."""
    left = np.array([[2, 2, 0], [14, 2, 0], [2, 28, 0]], float)
    right = left + [16, 0, 0]
    up = np.array([[0, 0, 1.0]] * 3)

    def build(w):
        ortho_pixels(w)
        w.cmd("light", 0, "position", [0.0, 0.0, 1.0, 0.0])
        for cap in ("lighting", "light0"):
            w.cmd("enable", cap)
        for second in ([0.0, 1.0, 0.0, 1.0], [0.0, 0.0, 1.0, 1.0]):
            w.cmd("clear", ["color"])
            w.cmd("material", "front", "ambient_and_diffuse", [1.0, 0.0, 0.0, 1.0])
            w.cmd("draw_arrays", "triangles", {"vertex": left, "normal": up})
            w.cmd("material", "front", "ambient_and_diffuse", second)
            w.cmd("draw_arrays", "triangles", {"vertex": right, "normal": up})
            w.cmd("swap")

    path = tmp_path / "m.jsonl"
    with TraceWriter(path, (32, 32)) as w:
        w.cmd("viewport", 0, 0, 32, 32)
        build(w)
    trace = read_trace(path)

    cfg = load_config(VGX)
    (frames, merged, batches), (frames1, alone, _) = run_batched(cfg, trace), run_batched(cfg, trace, False)
    assert batches == [2, 2]  # each pass's two calls as one batch
    # the left triangle red, the right one green, then blue: each call's own material
    assert [tuple(f[15, 20, :3]) for f in frames] == [(0, 255, 0), (0, 0, 255)]
    assert all(tuple(f[15, 4, :3]) == (255, 0, 0) for f in frames)
    assert all(np.array_equal(a, b) for a, b in zip(frames, frames1)) and merged == alone


def test_the_small_draws_with_a_fragment_state_each_batch_as_the_plain_ones_and_draw_their_image(tmp_path):
    """archsim.tools.bench's many small draws with a depth_func command before each call (less and
    lequal in turn): the calls of a pass batch as the plain workload's do (the fragment state rides
    along), and the image is the plain workload's but where two fragments' z tie."""
    from archsim.tools.bench import write_small_draws_trace

    runs = {}
    for states in (False, True):
        path = tmp_path / f"s{int(states)}.jsonl"
        assert write_small_draws_trace(path, passes=1, draws=16, size=48, fragment_states=states) == 16
        trace = read_trace(path)
        assert sum(c.name == "depth_func" for c in trace.commands) == (16 if states else 0)
        frames, _, batches = run_batched(load_config(VGX), trace)
        runs[states] = (frames[-1], batches)
    (plain, plain_batches), (each, each_batches) = runs[False], runs[True]
    assert each_batches == plain_batches and max(each_batches) > 1
    assert np.count_nonzero(plain) > 100 and np.mean(np.any(plain != each, axis=2)) < 0.01


@pytest.mark.parametrize("config", ["vgx.toml", "gl-mesa.toml", "reality-engine.toml"])
@pytest.mark.parametrize("two_side,flat,normalize", [(False, False, False), (True, False, True), (False, True, False)])
def test_draw_calls_lit_and_unlit_in_turn_run_as_one_batch_each_lit_or_not(tmp_path, config, two_side, flat,
                                                                           normalize):
    """A pass as Figure 11 draws it, a lit floor, unlit shadows under the stencil test, lit objects of
    their own materials (and a lit call that makes no triangle), with lighting turned off and on between
    them, goes down the chain as one batch (the lit calls' lighting and each call's own lighting on or
    off ride along), one- or two-sided, smooth or flat, with GL_NORMALIZE or not. Frames and
    statistics (the timing's every row: the batch's lit and unlit runs are timed as records of their
    own) as one call at a time."""
    quad = np.array([[2, 2, 0], [14, 2, 0], [14, 14, 0], [2, 14, 0]], float)
    up = np.array([[0.2, 0.1, 1.0]] * 4)
    path = tmp_path / "l.jsonl"
    with TraceWriter(path, (32, 32)) as w:
        ortho_pixels(w)
        w.cmd("light", 0, "position", [0.3, 0.5, 1.0, 0.0])
        for cap in ("light0", "depth_test") + (("normalize",) if normalize else ()):
            w.cmd("enable", cap)
        if two_side:
            w.cmd("light_model", "two_side", [1.0])
        if flat:
            w.cmd("shade_model", "flat")
        for p in range(2):
            w.cmd("clear", ["color", "depth", "stencil"])
            w.cmd("enable", "lighting")
            w.cmd("enable", "stencil_test")
            w.cmd("stencil_func", "always", 1, 255)
            w.cmd("stencil_op", "keep", "keep", "replace")
            w.cmd("draw_arrays", "quads", {"vertex": quad * [2, 2, 1] + [0, 0, -0.5], "normal": up * 3})
            w.cmd("disable", "lighting")
            w.cmd("disable", "depth_test")
            w.cmd("stencil_func", "equal", 1, 255)
            w.cmd("stencil_op", "keep", "keep", "zero")
            for k in range(2):  # (the second one's back face shown: an unlit call's back colours are its front ones)
                w.cmd("draw_arrays", "quads", {"vertex": (quad if k == 0 else quad[::-1]) + [4 * k + p, 3, 0],
                                               "color": np.full((4, 4), 0.2 + 0.3 * k)})
            w.cmd("disable", "stencil_test")
            w.cmd("enable", "lighting")
            w.cmd("enable", "depth_test")
            w.cmd("draw_arrays", "triangles", {"vertex": quad[:2], "normal": up[:2]})  # (no triangle)
            for k in range(2):
                w.cmd("material", "front_and_back", "ambient_and_diffuse", [0.9, 0.3 * k, 0.2, 1.0])
                w.cmd("draw_arrays", "quads", {"vertex": quad[::-1] + [12 + k, 10 * k, 0.3], "normal": -up})
            w.cmd("swap")
    trace, cfg = read_trace(path), load_config(str(ROOT / "configs" / config))
    (frames, merged, batches), (frames1, alone, _) = run_batched(cfg, trace), run_batched(cfg, trace, False)
    # each pass's six calls as one batch (the multisample path ends one at a fragment-state change)
    assert batches == ([1, 2, 3] * 2 if config == "reality-engine.toml" else [6, 6])
    assert all(np.count_nonzero(f) > 2000 for f in frames)
    assert all(np.array_equal(a, b) for a, b in zip(frames, frames1)) and merged == alone


@pytest.mark.parametrize("config", ["vgx.toml", "gl-mesa.toml", "reality-engine.toml"])
def test_draw_calls_apart_by_their_fragment_state_run_as_one_batch_each_with_its_own(tmp_path, config):
    """Draw calls apart only by fragment-state commands (the depth function and mask, the stencil test
    and its operations, blending, the colour mask) go down the chain as one batch on the single-sample
    path, each call's fragments tested and written by its own state, and the states alternating past
    fragment_path.MAX_RUN_STATES in a pass end a batch there; the multisample path ends a batch at
    each change. Frames and statistics (the timing's every row) as one call at a time."""
    squares = [np.array([[x, 4, z], [x + 10, 4, z], [x + 10, 20, z], [x, 20, z]], float)
               for x, z in ((2, -0.2), (8, 0.3), (14, -0.5), (20, 0.1))]
    states = [[("depth_func", "less")], [("depth_func", "greater"), ("depth_mask", False)],
              [("enable", "stencil_test"), ("stencil_func", "always", 1, 255), ("stencil_op", "keep", "keep", "incr")],
              [("stencil_func", "equal", 1, 255), ("enable", "blend"), ("blend_func", "src_alpha", "one")],
              [("disable", "blend"), ("disable", "stencil_test"), ("color_mask", True, False, True, True),
               ("depth_mask", True), ("depth_func", "lequal")]]
    path = tmp_path / "f.jsonl"
    with TraceWriter(path, (32, 32)) as w:
        ortho_pixels(w)
        w.cmd("enable", "depth_test")
        w.cmd("clear", ["color", "depth", "stencil"])
        for k in range(3 * fragment_path.MAX_RUN_STATES):  # the states in turn, then a state a call
            if k < 2 * len(states):
                for c in states[k % len(states)]:
                    w.cmd(*c)
            else:  # (a stencil reference of each call's own: as many states as calls)
                w.cmd("enable", "stencil_test")
                w.cmd("stencil_func", "gequal", k % 256, 255)
            w.cmd("color", *(np.array([k % 3, k % 5, k % 7, 3]) / [2, 4, 6, 4]).tolist())
            w.cmd("draw_arrays", "quads", {"vertex": squares[k % 4] + [0, 0, 0.01 * (k % 9)]})
        w.cmd("swap")
    trace = read_trace(path)

    cfg = load_config(str(ROOT / "configs" / config))
    (frames, merged, batches), (frames1, alone, _) = run_batched(cfg, trace), run_batched(cfg, trace, False)
    calls = 3 * fragment_path.MAX_RUN_STATES
    if config == "reality-engine.toml":  # (the multisample framebuffer: a batch per state)
        assert len(batches) > calls // 2
    else:  # a batch takes the first MAX_RUN_STATES states it meets
        assert sum(batches) == calls and len(batches) == 3 and min(batches) >= fragment_path.MAX_RUN_STATES - 2
    assert np.count_nonzero(frames[0]) > 1000
    assert all(np.array_equal(a, b) for a, b in zip(frames, frames1)) and merged == alone


def test_an_error_in_a_batch_names_its_own_draw_call(tmp_path):
    """A batch the units refuse runs again call by call (Machine._flush), so the error names the call
    whose vertex overflows, not the batch's first or last."""
    tri = np.array([[-1, -1, 0], [1, -1, 0], [-1, 1, 0]], float)

    def build(w):
        w.cmd("draw_arrays", "triangles", {"vertex": tri})
        w.cmd("scale", 1e25, 1e25, 1.0)
        w.cmd("scale", 1e25, 1e25, 1.0)  # a modelview command: the batch goes on
        w.cmd("draw_arrays", "triangles", {"vertex": tri})  # line 6: overflows float32 under the scale
        w.cmd("draw_arrays", "triangles", {"vertex": tri})

    with pytest.raises(TraceError, match=r"t.jsonl:6: draw_arrays: vertex 0 transforms to non-finite"):
        render(tmp_path, build, window=(8, 8))


_TRIANGLE = np.array([[-1, -1, 0], [1, -1, 0], [-1, 1, 0]], float)


def _one_triangle(tmp_path):
    """A trace of one triangle and a swap, in an 8x8 window."""
    path = tmp_path / "ok.jsonl"
    with TraceWriter(path, (8, 8)) as w:
        w.cmd("viewport", 0, 0, 8, 8)
        w.cmd("draw_arrays", "triangles", {"vertex": _TRIANGLE})
        w.cmd("swap")
    return read_trace(path)


def _overflows(w):
    """A draw call whose vertices transform to infinities: the run ends in a TraceError."""
    w.cmd("scale", 1e25, 1e25, 1.0)
    w.cmd("scale", 1e25, 1e25, 1.0)
    w.cmd("draw_arrays", "triangles", {"vertex": _TRIANGLE})


def test_a_run_leaves_the_garbage_collector_as_it_found_it(tmp_path):
    """Machine.run keeps what was made before it out of the collector's scans while it runs (gc.freeze),
    and gives those objects back to it afterwards, whether the run ends well or in an error."""
    assert gc.get_freeze_count() == 0
    during = []
    Machine(CONFIG, _one_triangle(tmp_path)).run(lambda i, rgba: during.append(gc.get_freeze_count()))
    assert during[0] > 0  # the trace's commands among them
    assert gc.get_freeze_count() == 0 and gc.isenabled()
    with pytest.raises(TraceError):
        render(tmp_path, _overflows, window=(8, 8))
    assert gc.get_freeze_count() == 0


def test_the_loop_and_the_back_end_share_the_cores_and_give_them_back(tmp_path, monkeypatch):
    """The loop's kernels split over half the cores (rounded up) and the back end's over the rest, at
    least one each (jit.fewer_threads: the two run side by side), timed or not, but for the jobs the
    back end starts while the loop waits for it with no timing thread (every core: _BackEnd._waited_for);
    afterwards this thread's count is what it was, after a good run and after an error."""
    if not jit.enabled():
        pytest.skip("kernels disabled")
    from archsim import machine as machine_module
    from archsim.units import fragment_path

    prepare, in_back_end = fragment_path.prepare_runs, []

    def counted(*args, **kw):
        run = prepare(*args, **kw)
        return lambda: (in_back_end.append(jit.threads()), run())[1]

    monkeypatch.setattr(fragment_path, "prepare_runs", counted)
    trace = _one_triangle(tmp_path)
    before = jit.threads()
    for timing, waited_for in ((True, True), (False, False)):
        with pytest.MonkeyPatch.context() as mp:
            if not waited_for:  # the loop's wait left out: the back end keeps its share
                mp.setattr(machine_module._BackEnd, "_waited_for", lambda self: contextlib.nullcontext())
            seen, in_back_end[:] = [], []
            Machine(CONFIG, trace, timing=timing).run(lambda i, rgba: seen.append(jit.threads()))
        assert seen == [max(1, before - before // 2)] and in_back_end == [max(1, before // 2)]
        assert jit.threads() == before
    # untimed, the draw call held back behind a slow clear: the loop waits at the swap meanwhile
    in_back_end[:] = []
    with pytest.MonkeyPatch.context() as mp:
        _slow_back_end(mp, 0.3)
        mp.setattr(fragment_path, "prepare_runs", counted)
        path = tmp_path / "cleared.jsonl"
        with TraceWriter(path, (8, 8)) as w:
            w.cmd("viewport", 0, 0, 8, 8)
            w.cmd("clear", ["color"])
            w.cmd("draw_arrays", "triangles", {"vertex": _TRIANGLE})
            w.cmd("swap")
        Machine(CONFIG, read_trace(path), timing=False).run(lambda i, rgba: None)
    assert in_back_end == [before]
    assert jit.threads() == before
    with pytest.raises(TraceError):
        render(tmp_path, _overflows, window=(8, 8))
    assert jit.threads() == before


def _slow_back_end(monkeypatch, seconds=0.2):
    """The back end's memory work delayed (each clear and each draw call's fragment path), so that the
    loop runs well ahead of it: what a test of the order then sees does not depend on the threads' luck."""
    import time

    from archsim.memory import operations
    from archsim.units import fragment_path

    clear, prepare = operations.BoxOperations.clear, fragment_path.prepare_runs

    def slow_clear(*args, **kw):
        time.sleep(seconds)
        return clear(*args, **kw)

    def slow_prepare(*args, **kw):
        run = prepare(*args, **kw)
        return lambda: (time.sleep(seconds), run())[1]

    monkeypatch.setattr(operations.BoxOperations, "clear", slow_clear)
    monkeypatch.setattr(fragment_path, "prepare_runs", slow_prepare)


def test_a_draw_call_the_loop_waits_for_splits_over_every_core_and_gives_what_one_core_gives(tmp_path):
    """Untimed, a large draw call the back end starts while the loop waits for it (here at the swap,
    behind a slow clear) runs its fragment path over every core (line groups), and the frame, the
    work and the traffic are those of the run that keeps it on the back end's share."""
    if not jit.enabled() or jit.threads() < 2:
        pytest.skip("needs compiled kernels and two cores")
    from archsim import machine as machine_module
    from archsim.units import fragment_path

    path = tmp_path / "quad.jsonl"
    with TraceWriter(path, (256, 256)) as w:
        w.cmd("viewport", 0, 0, 256, 256)
        w.cmd("shade_model", "smooth")
        w.cmd("enable", "depth_test")
        w.cmd("clear", ["color", "depth"])
        quad = np.array([[-1, -1, -0.5], [1, -1, 0.5], [1, 1, 0.0], [-1, -1, -0.5], [1, 1, 0.0], [-1, 1, 0.9]])
        colours = np.array([[1, 0, 0, 1], [0, 1, 0, 1], [0, 0, 1, 1], [1, 0, 0, 1], [0, 0, 1, 1], [1, 1, 0, 0.5]])
        w.cmd("draw_arrays", "triangles", {"vertex": quad, "color": colours})
        w.cmd("swap")
    trace = read_trace(path)
    groups, run_groups = [], fragment_path._run_groups

    def recorded(args, n, outputs, kernel=fragment_path.fragment_kernel):
        groups.append(n)
        return run_groups(args, n, outputs, kernel)

    def run(waited_for: bool):
        frames = []
        groups[:] = []
        with pytest.MonkeyPatch.context() as mp:
            _slow_back_end(mp, 0.3)
            mp.setattr(fragment_path, "_run_groups", recorded)
            if not waited_for:
                mp.setattr(machine_module._BackEnd, "_waited_for", lambda self: contextlib.nullcontext())
            stats = Machine(CONFIG, trace, timing=False).run(lambda i, rgba: frames.append(rgba.copy()))
        return frames, stats.totals(), list(groups)

    split, kept = run(True), run(False)
    assert split[2] == [jit.threads()] and kept[2] == [1]
    assert len(split[0]) == 1 and np.array_equal(split[0][0], kept[0][0])
    assert split[1] == kept[1] and split[1]["span_processors.fragments"] >= fragment_path.FEED_PARALLEL_MIN
    assert len(np.unique(split[0][0].reshape(-1, 4), axis=0)) > 1000  # shaded: the groups' pixels differ


def test_the_back_end_clears_with_the_state_of_its_command(tmp_path, monkeypatch):
    """A clear runs in the back end's turn, behind the loop (machine._BackEnd): it must clear with the
    clear colour and masks its own command saw, not the ones the loop has set since."""
    _slow_back_end(monkeypatch)

    def build(w):
        w.cmd("clear_color", 1.0, 0.0, 0.0, 1.0)
        w.cmd("clear", ["color"])
        w.cmd("clear_color", 0.0, 0.0, 1.0, 1.0)
        w.cmd("color_mask", False, True, True, True)

    img, _, _ = render(tmp_path, build)
    assert np.all(img == [255, 0, 0, 255])


def test_the_back_end_draws_before_the_memory_work_of_later_commands(tmp_path, monkeypatch):
    """A draw call's fragment path runs behind the loop; a later command that writes the memories
    itself (draw_pixels) must wait for it, and one the back end runs (a clear) must come after it."""
    _slow_back_end(monkeypatch)

    def build(w, then):
        ortho_pixels(w)
        w.cmd("color", 1.0, 0.0, 0.0)
        triangle_at(((0.0, 0.0), (64.0, 0.0), (0.0, 64.0)))(w)
        then(w)

    img, _, _ = render(tmp_path, lambda w: build(w, lambda w: w.cmd("draw_pixels", 0, 0,
                                                                       np.full((32, 32, 4), 9, np.uint8))))
    assert np.all(img == 9)
    img, totals, _ = render(tmp_path, lambda w: build(w, lambda w: w.cmd("clear", ["color"])))
    assert not img.any() and totals["span_processors.fragments"] == 32 * 32


_STEPS = st.one_of(
    st.tuples(st.just("clear"), st.sampled_from([["color"], ["depth"], ["color", "depth", "stencil"], ["accum"]])),
    st.tuples(st.just("clear_color"), st.floats(0, 1), st.floats(0, 1)),
    st.tuples(st.just("color_mask"), st.booleans(), st.booleans()),
    st.tuples(st.just("depth"), st.booleans()),
    st.tuples(st.just("triangle"), st.lists(st.floats(-2, 34), min_size=6, max_size=6), st.floats(-0.9, 0.9)),
    st.tuples(st.just("accum"), st.sampled_from(["accumulate", "load", "return", "mult"]), st.floats(0.1, 1.0)),
    st.tuples(st.just("draw_pixels"), st.integers(0, 255)),
    st.tuples(st.just("swap")),
)


def _write_steps(w, steps):
    ortho_pixels(w, 16)
    w.cmd("clear_accum", 0.0, 0.0, 0.0, 0.0)
    w.cmd("clear", ["accum"])
    for step in steps:
        kind = step[0]
        if kind == "clear":
            w.cmd("clear", step[1])
        elif kind == "clear_color":
            w.cmd("clear_color", step[1], step[2], 0.5, 1.0)
        elif kind == "color_mask":
            w.cmd("color_mask", step[1], step[2], True, True)
        elif kind == "depth":
            w.cmd("enable" if step[1] else "disable", "depth_test")
        elif kind == "triangle":
            xy, z = step[1], step[2]
            w.cmd("color", xy[0] / 34, xy[3] / 34, 0.25)
            triangle_at(list(zip(xy[::2], xy[1::2])), z)(w)
        elif kind == "accum":
            w.cmd("accum", step[1], step[2])
        elif kind == "draw_pixels":
            w.cmd("draw_pixels", 3, 4, np.full((5, 7, 4), step[1], np.uint8))
        else:
            w.cmd("swap")
    w.cmd("swap")


@settings(max_examples=100, deadline=None)
@given(steps=st.lists(_STEPS, max_size=14), timing=st.booleans())
def test_the_back_end_gives_what_a_run_in_order_gives(tmp_path_factory, steps, timing):
    """Whatever the commands, a run with the back end behind the loop (machine._BackEnd; here held back
    further) gives the frames, work, traffic and cycles (or the error) of a run that waits for it after
    every command."""
    from archsim import machine as machine_module

    path = tmp_path_factory.mktemp("steps") / "t.jsonl"
    with TraceWriter(path, (16, 16)) as w:
        _write_steps(w, steps)
    trace = read_trace(path)

    def run():  # (a refused command, say draw_pixels with the depth test on, must be refused alike)
        frames = []
        try:
            stats = Machine(CONFIG, trace, timing=timing).run(lambda i, rgba: frames.append(rgba.copy()))
        except TraceError as e:
            return frames, str(e)
        return frames, stats.totals(), stats.timing_totals, stats.frames

    with pytest.MonkeyPatch.context() as mp:  # the back end well behind the loop
        _slow_back_end(mp, 0.002)
        behind = run()
    submit = machine_module._BackEnd.submit

    def in_order(self, cmd, job):
        submit(self, cmd, job)
        self.sync()

    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(machine_module._BackEnd, "submit", in_order)
        waited = run()
    assert len(behind[0]) == len(waited[0]) and all(np.array_equal(a, b) for a, b in zip(behind[0], waited[0]))
    assert behind[1:] == waited[1:]
