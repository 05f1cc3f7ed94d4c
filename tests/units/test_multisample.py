"""The multisample framebuffer (raster.samples > 1): coverage, per-sample z, the resolve and its cost.

The must-show property (issue 20): on a flat-shaded scene without depth complexity, N-sample
multisample equals N point-sampled passes at the same sample positions (the projection jittered by the
sample offsets) accumulated with equal weights. What "equal" means, rounding by rounding:

- coverage: exactly. Sample i of every pixel holds, byte for byte, the pixel of pass i, whose
  triangles were translated by (S/2 - ox_i, S/2 - oy_i) subpixels. The translation is exact in the
  Geometry Engine's float32 here because every vertex and every offset is a multiple of 1/S pixel with
  few bits (so the snapped corners are the multisample corners translated by whole subpixels, and the
  Area Engine's walk is the same integer walk); for vertices off the subpixel grid the float32 sum
  vertex + offset may round, and a snapped corner then moves by one subpixel. The scene stays half a
  pixel inside the window: a pass whose jitter moved a corner out of the view volume would be clipped,
  and the clipper's new corners are snapped to the grid, which changes the edges (a difference of
  accumulation, not of multisampling: found by this test).
- the resolve: exactly round(sum_i c_i / N) per component, rounded by raster.resolve_rounding
  (nearest-away in the configs).
- the accumulation buffer (the vgx preset, weight 1 per pass, RETURN with scale 1/N): its sum is
  exact, and RETURN rounds sum * code(1/N) * 255 / (255 * 2**16) with nearest-away, where code(1/N) is
  1/N in 16 fraction bits. For N a power of two the code is exact and the result equals the resolve
  exactly. For other N the code is 1/N rounded, off by less than 2**-17, so the product is off by less
  than 16 * 255 / N * 2**-17 < 0.005 of a level: it rounds differently from the resolve only where
  sum / N is within that of a half, which for sums of integers over N <= 16 means exactly at a tie
  (2 sum = N mod 2N), and there by one level.
"""

from __future__ import annotations

import tempfile
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from archsim.core.config import DEFAULT_SAMPLE_POSITIONS, load_config
from archsim.core.errors import ConfigError, TraceError
from archsim.core.fixedpoint import Rounding, round_div
from archsim.core.trace import TraceWriter, read_trace
from archsim.machine import Machine
from archsim.memory.framebuffer import Box
from archsim.memory.sample_memory import SampleMemory
from archsim.core.stats import MemoryTraffic

VGX = str(Path(__file__).resolve().parents[2] / "configs" / "vgx.toml")
S = 8  # vgx: 3 subpixel bits
W = H = 32
CELL = 16  # each triangle lies in its own 16x16 cell of the window: no depth complexity


def _ortho(w, dx=0.0, dy=0.0):
    w.cmd("viewport", 0, 0, W, H)
    w.cmd("matrix_mode", "projection")
    w.cmd("load_identity")
    w.cmd("ortho", 0.0, float(W), 0.0, float(H), -1.0, 1.0)
    w.cmd("matrix_mode", "modelview")
    w.cmd("load_identity")
    if dx or dy:
        w.cmd("translate", dx, dy, 0.0)


def _scene(w, triangles, depth=True):
    w.cmd("shade_model", "flat")
    w.cmd("clear_color", 0.25, 0.5, 0.75, 1.0)
    if depth:
        w.cmd("enable", "depth_test")
    w.cmd("clear", ["color", "depth"])
    for corners, rgba in triangles:
        w.cmd("color", *rgba)
        w.cmd("begin", "triangles")
        for x, y, z in corners:
            w.cmd("vertex", x, y, z)
        w.cmd("end")


def _run(tmp: Path, name: str, build, overrides=()):
    path = tmp / name
    with TraceWriter(path, (W, H)) as w:
        build(w)
    machine = Machine(load_config(VGX, overrides), read_trace(path), timing=False)
    frames = []
    machine.run(lambda i, rgba: frames.append(rgba.copy()))
    return frames, machine


def _overrides(positions):
    text = " ".join(f"{x},{y}" for x, y in positions)
    return [f"raster.samples={len(positions)}", f'raster.sample_positions="{text}"']


# a corner within its cell, on the subpixel grid, half a pixel inside the window's edges: no pass's jitter
# (below half a pixel) moves a corner out of the view volume, where the clipper would cut the triangle
# and snap the corners it makes, which the multisample walk of the unclipped triangle does not do
_coord = st.integers(S // 2, CELL * S - S // 2)
_corner = st.tuples(_coord, _coord, st.integers(0, 900))
_colour = st.tuples(*(st.integers(0, 255) for _ in range(4)))


@st.composite
def scenes(draw):
    cells = draw(st.lists(st.sampled_from([(0, 0), (1, 0), (0, 1), (1, 1)]), min_size=1, max_size=4, unique=True))
    out = []
    for cx, cy in cells:
        corners = [(cx * CELL + x / S, cy * CELL + y / S, z / 1000) for x, y, z in draw(st.lists(_corner, min_size=3,
                                                                                                   max_size=3))]
        out.append((corners, tuple(c / 255 for c in draw(_colour))))
    return out


@st.composite
def sample_tables(draw):
    if draw(st.booleans()):
        return DEFAULT_SAMPLE_POSITIONS[draw(st.sampled_from(sorted(DEFAULT_SAMPLE_POSITIONS)))]
    grid = [(x, y) for x in range(S) for y in range(S)]
    return tuple(draw(st.lists(st.sampled_from(grid), min_size=2, max_size=16, unique=True)))


rasters = st.tuples(st.sampled_from(["vertical", "horizontal"]), st.sampled_from(["bottom-left", "top-left",
                                                                                  "left-bottom"]))


@settings(max_examples=25, deadline=None)
@given(scenes(), sample_tables(), rasters)
def test_multisample_equals_accumulated_passes_at_the_same_positions(scene, positions, raster):
    N = len(positions)
    machine = [f"raster.span_direction={raster[0]}", f"raster.tie_rule={raster[1]}"]  # either walk, any fair rule
    with tempfile.TemporaryDirectory() as d:
        tmp = Path(d)
        frames, ms = _run(tmp, "ms.jsonl", lambda w: (_ortho(w), _scene(w, scene), w.cmd("swap")),
                          _overrides(positions) + machine)
        samples = ms.framebuffer.samples.colour.reshape(H, W, N, 4)
        passes = []
        for i, (ox, oy) in enumerate(positions):
            dx, dy = (S / 2 - ox) / S, (S / 2 - oy) / S  # puts sample i where the pixel centre samples
            f, _ = _run(tmp, f"p{i}.jsonl", lambda w: (_ortho(w, dx, dy), _scene(w, scene), w.cmd("swap")), machine)
            passes.append(f[-1])
            assert np.array_equal(samples[:, :, i], f[-1]), f"sample {i} at {(ox, oy)} differs from its pass"

        def accumulated(w):
            for i, (ox, oy) in enumerate(positions):
                _ortho(w, (S / 2 - ox) / S, (S / 2 - oy) / S)
                _scene(w, scene)
                w.cmd("accum", "load" if i == 0 else "accumulate", 1.0)
            w.cmd("accum", "return", 1.0 / N)
            w.cmd("swap")

        acc, _ = _run(tmp, "acc.jsonl", accumulated, machine)
    total = np.sum(passes, axis=0, dtype=np.int64)
    want = round_div(total, N, Rounding.NEAREST_AWAY)
    assert np.array_equal(frames[-1], want)  # the resolve
    diff = acc[-1].astype(np.int64) - frames[-1]
    if N & (N - 1) == 0:
        assert not diff.any()
    else:
        tie = (2 * total) % (2 * N) == N
        assert np.abs(diff).max() <= 1 and not diff[~tie].any()


def test_a_tie_at_a_non_power_of_two_is_the_only_difference_from_accumulation():
    """The rounding the property test allows does happen: at N = 6 a sum of 3 (+ 6k) is a tie, which the
    resolve rounds away and RETURN's 16-bit 1/6 (10923/65536, above 1/6) rounds up too; a sum of 9 is
    1.5, the same. The exact tie arithmetic, side by side."""
    code = round(65536 / 6)
    for total in (3, 9, 15, 1527):
        resolve = round_div(np.int64(total), 6, Rounding.NEAREST_AWAY)
        accum = round_div(np.int64(total * code * 255), 255 * 65536, Rounding.NEAREST_AWAY)
        assert abs(int(resolve) - int(accum)) <= 1


def test_per_sample_depth_keeps_each_sample_of_an_intersection():
    """Two triangles crossing in depth: each sample keeps the nearer surface at its own position, so an
    edge of the intersection inside a pixel is resolved (the resolved pixel mixes both colours)."""
    def build(w):
        _ortho(w)
        w.cmd("shade_model", "flat")
        w.cmd("enable", "depth_test")
        w.cmd("clear", ["color", "depth"])
        for rgba, (za, zb) in (((1.0, 0.0, 0.0, 1.0), (0.1, 0.9)), ((0.0, 1.0, 0.0, 1.0), (0.9, 0.1))):
            w.cmd("color", *rgba)
            w.cmd("begin", "triangles")
            # both cover the window's left half; z runs across x the other way for each
            for x, y, z in ((0.0, 0.0, za), (31.0, 0.0, zb), (0.0, 40.0, za)):
                w.cmd("vertex", x, y, z)
            w.cmd("end")
        w.cmd("swap")

    with tempfile.TemporaryDirectory() as d:
        frames, ms = _run(Path(d), "x.jsonl", build, ["raster.samples=4"])
    red, green = frames[-1][4, :, 0].astype(int), frames[-1][4, :, 1].astype(int)
    mixed = (red > 0) & (green > 0)
    assert mixed.sum() >= 1  # the crossing (x = 15.5) inside a pixel
    inside = slice(0, 24)  # left of the triangles' slanted right edge, where every sample is covered
    assert np.all(red[inside] + green[inside] >= 254)  # each sample one surface or the other, none empty
    assert np.array_equal(np.flatnonzero(mixed), [15])


@settings(max_examples=200, deadline=None)
@given(st.integers(2, 16), st.integers(1, 6), st.integers(1, 6), st.data())
def test_resolve_is_the_rounded_mean_of_the_samples(n, w, h, data):
    values = data.draw(st.lists(st.integers(0, 255), min_size=h * w * n * 4, max_size=h * w * n * 4))
    rounding = data.draw(st.sampled_from(list(Rounding)))
    mem = SampleMemory(n, [(k, 0) for k in range(n)], w, h, 24, 8, rounding.value, MemoryTraffic())
    mem.colour[...] = np.array(values, np.uint8).reshape(h, w * n, 4)
    got = mem.resolve(Box(0, 0, w, h))
    samples = np.array(values, np.int64).reshape(h, w, n, 4)
    from fractions import Fraction

    from archsim.core.fixedpoint import round_fraction
    want = [[[round_fraction(Fraction(int(samples[y, x, :, c].sum()), n), rounding) for c in range(4)]
             for x in range(w)] for y in range(h)]
    assert np.array_equal(got, np.array(want))
    assert mem.traffic.buffers["colour"].bytes_read == h * w * n * 4


def test_sample_memory_traffic_and_size_are_counted(tmp_path):
    def build(w):
        _ortho(w)
        w.cmd("clear", ["color", "depth", "stencil"])
        w.cmd("swap")

    _, one = _run(tmp_path, "one.jsonl", build)
    _, four = _run(tmp_path, "four.jsonl", build, ["raster.samples=4"])
    t1 = one.stats.totals()
    t4 = four.stats.totals()
    assert "multisample.resolves" not in t1
    px = W * H
    # clears: 4 samples of colour (4 bytes), z (3 bytes), stencil (1 byte); the swap's resolve reads the
    # 4 colour samples and writes one colour
    assert t4["memory.colour.bytes_written"] == px * 4 * 4 + px * 4
    assert t4["memory.colour.bytes_read"] == px * 4 * 4
    assert t4["memory.depth.bytes_written"] == px * 4 * 3
    assert t4["memory.stencil.bytes_written"] == px * 4
    assert t4["multisample.resolves"] == 1 and t4["multisample.resolve_pixels"] == px
    assert t4["multisample.sample_bytes_written"] == px * 4 * (4 + 3 + 1)
    assert four.framebuffer.samples.bytes_per_pixel == 4 * (4 + 3 + 1)
    run = four.stats.document({})["run"]["sample_memory"]  # in stats.json's run, for archsim run and sweeps
    assert run == {"samples": 4, "positions": [[1, 5], [3, 1], [5, 7], [7, 3]], "bytes_per_pixel": 32,
                   "bytes": 32 * px}
    assert "sample_memory" not in one.stats.document({})["run"]
    assert t1["memory.colour.bytes_written"] == px * 4


def test_samples_cost_image_engine_time(tmp_path):
    """A covered sample costs its image engine sample_cycles and its accesses: more samples, more time."""
    def build(w):
        _ortho(w)
        w.cmd("enable", "depth_test")
        w.cmd("clear", ["depth"])
        w.cmd("color", 1.0, 1.0, 1.0)
        w.cmd("begin", "triangles")
        for x, y in ((1.0, 1.0), (30.0, 2.0), (3.0, 29.0)):
            w.cmd("vertex", x, y, 0.5)
        w.cmd("end")
        w.cmd("swap")

    busy = {}
    for n in (1, 4, 16):
        path = tmp_path / f"t{n}.jsonl"
        with TraceWriter(path, (W, H)) as w:
            build(w)
        m = Machine(load_config(VGX, [f"raster.samples={n}"]), read_trace(path))
        totals = m.run(lambda i, rgba: None).timing_totals
        busy[n] = sum(v for k, v in totals.items() if k.startswith("image_engine[") and k.endswith(".busy_cycles"))
    assert busy[1] < busy[4] < busy[16]


def test_resolve_command_is_a_command_on_a_point_sampled_machine_and_takes_no_arguments(tmp_path):
    def build(w):
        _ortho(w)
        w.cmd("resolve")
        w.cmd("swap")

    frames, m = _run(tmp_path, "r.jsonl", build)
    assert m.framebuffer.samples is None
    bad = tmp_path / "bad.jsonl"
    bad.write_text('{"format":"archsim-trace","version":1,"window":[8,8]}\n["resolve", 1]\n')
    with pytest.raises(TraceError, match=r"bad.jsonl:2"):
        read_trace(bad)


@pytest.mark.parametrize("overrides, message", [
    (["raster.samples=3"], "no built-in table of sample_positions for 3 samples"),
    (["raster.samples=2", 'raster.sample_positions="1,1 1,1"'], "distinct"),
    (["raster.samples=2", 'raster.sample_positions="1,1 8,1"'], "outside the pixel's 8x8 subpixel grid"),
    (["raster.sample_positions=\"1,1\""], "needs samples > 1"),
    (["raster.samples=4", "geometry.subpixel_bits=2"], "needs geometry.subpixel_bits >= 3"),
    (["raster.samples=17"], "expected a value in"),
    (["raster.samples=4", "raster.interpolation=llvmpipe", "geometry.window_transform=llvmpipe"],
     "raster.samples > 1 needs raster.interpolation"),
])
def test_bad_multisample_configs_say_which_key(overrides, message):
    with pytest.raises(ConfigError, match=message) as e:
        load_config(VGX, overrides)
    assert "--set raster." in str(e.value) or "geometry.subpixel_bits" in str(e.value)


def test_the_antialias_generator_writes_a_multisample_pass_without_accumulation(tmp_path):
    """single_pass = true: one pass, no accumulation op, the swap's resolve the only filter; refused with
    more than one pass (the option says which)."""
    from archsim.generators import GeneratorError
    from archsim.generators.antialias import write_antialias

    path = tmp_path / "ms.jsonl"
    write_antialias(path, scene="polygons", size=32, samples=1, single_pass=True, pattern="multisample")
    names = [c.name for c in read_trace(path).commands]
    assert "accum" not in names and names.count("draw_elements") == 1 and names[-1] == "swap"
    with pytest.raises(GeneratorError, match="single_pass applies to samples 1 only"):
        write_antialias(tmp_path / "bad.jsonl", scene="polygons", size=32, samples=4, single_pass=True)


def test_multisample_and_accumulation_of_the_polygons_agree_to_the_documented_rounding(tmp_path):
    """Figures 2 and 3's polygons (overlapping, flat-shaded, depth-tested, slivers): 4-sample
    multisample against 4 accumulated passes at the same positions (pattern multisample). The scene has
    depth complexity, so per-sample z (exact at the sample) and a pass's z (iterated along its span)
    could decide an overlap differently; on this scene they do not, and the images are equal."""
    from archsim.generators.antialias import write_antialias

    # (pattern multisample's one point is the pixel centre; the default pattern, jittered, would move it)
    write_antialias(tmp_path / "ms.jsonl", scene="polygons", size=64, samples=1, single_pass=True, pattern="multisample")
    write_antialias(tmp_path / "acc.jsonl", scene="polygons", size=64, samples=4, pattern="multisample")
    images = []
    for name, overrides in (("ms.jsonl", ["raster.samples=4"]), ("acc.jsonl", [])):
        m = Machine(load_config(VGX, overrides), read_trace(tmp_path / name), timing=False)
        frames = []
        m.run(lambda i, rgba: frames.append(rgba.copy()))
        images.append(frames[-1])
    assert np.array_equal(images[0], images[1])


def test_stencil_is_per_sample(tmp_path):
    """A triangle that writes only stencil marks its covered samples; a full-window quad drawn where the
    stencil is 1 then colours exactly those samples, so the image equals drawing the triangle itself."""
    tri = ((3.0, 2.0), (29.0, 9.0), (11.0, 30.0))

    def triangle(w):
        w.cmd("begin", "triangles")
        for x, y in tri:
            w.cmd("vertex", x, y)
        w.cmd("end")

    def stencilled(w):
        _ortho(w)
        w.cmd("clear", ["color", "stencil"])
        w.cmd("enable", "stencil_test")
        w.cmd("stencil_func", "always", 1, 255)
        w.cmd("stencil_op", "keep", "keep", "replace")
        w.cmd("color_mask", False, False, False, False)
        triangle(w)
        w.cmd("color_mask", True, True, True, True)
        w.cmd("stencil_func", "equal", 1, 255)
        w.cmd("stencil_op", "keep", "keep", "keep")
        w.cmd("color", 1.0, 0.5, 0.25)
        w.cmd("begin", "quads")
        for x, y in ((0.0, 0.0), (32.0, 0.0), (32.0, 32.0), (0.0, 32.0)):
            w.cmd("vertex", x, y)
        w.cmd("end")
        w.cmd("swap")

    def direct(w):
        _ortho(w)
        w.cmd("clear", ["color"])
        w.cmd("color", 1.0, 0.5, 0.25)
        triangle(w)
        w.cmd("swap")

    a, _ = _run(tmp_path, "s.jsonl", stencilled, ["raster.samples=8"])
    b, _ = _run(tmp_path, "d.jsonl", direct, ["raster.samples=8"])
    assert np.array_equal(a[-1], b[-1])
    partial = (b[-1][..., 0] > 0) & (b[-1][..., 0] < 255)
    assert partial.sum() > 10  # the edges are resolved: the test sees per-sample stencil, not per-pixel


def test_draw_pixels_writes_every_sample_and_returns_through_the_resolve_unchanged(tmp_path):
    rng = np.random.default_rng(5)
    image = rng.integers(0, 256, (7, 9, 4), dtype=np.uint8)

    def build(w):
        _ortho(w)
        w.cmd("clear", ["color"])
        w.cmd("draw_pixels", 3, 4, image)
        w.cmd("swap")

    frames, m = _run(tmp_path, "p.jsonl", build, ["raster.samples=16"])
    assert np.array_equal(frames[-1][4:11, 3:12], image)  # the mean of 16 equal values is the value
    samples = m.framebuffer.samples.colour.reshape(H, W, 16, 4)
    assert np.array_equal(samples[4:11, 3:12], np.repeat(image[:, :, None], 16, axis=2))
