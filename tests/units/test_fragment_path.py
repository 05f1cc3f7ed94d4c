"""The fragment path, the span processors feeding the image engines: one spec run against both models.

FragmentPathSpec is written once against the interface both models share (draw: spans in, the
framebuffer written, each fragment's engine and outcome and the work out) and subclassed for the
unfused chain (span_processor.iterate, then image_engine.process: the readable models) and for the
fused path (fragment_path.process, in one line group and in several), as PyMTL3 reuses a test
across levels. Its expectations come from the definitions: the fragments are the spans iterated as
span_processor defines it (raster_definitions.iterated), the framebuffer is OpenGL 1.1's per-fragment
operations applied to them in span order (test_image_engine.reference), a pixel belongs to the image
engine RasterConfig's interleave names, and the work and traffic follow from each fragment's outcome.

The tests after the spec hold the fused path to the unfused chain directly: the same framebuffer,
work, traffic, engines and outcomes, for every number of line groups, in numba and plain Python.
"""

from __future__ import annotations

import contextlib
from dataclasses import dataclass

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings, strategies as st

from archsim.core import jit
from archsim.units.area_engine import spans
from archsim.core.config import RasterConfig, config_from_dict
from archsim.core.fixedpoint import Rounding
from archsim.memory.framebuffer import Framebuffer
from archsim.units.image_engine import COUNTERS, FragmentState, process
from archsim.units.interleave import engine_of
from archsim.units.poly_engine import setup
from archsim.units import fragment_path
from archsim.units.fragment_path import FEED_PARALLEL_MIN, plain_state, process as fused
from archsim.units.span_processor import SpanWork, iterate
from archsim.core.stats import MemoryTraffic
from archsim.core.trace import COMPARE, STENCIL_OPS
from tests.units.raster_definitions import iterated
from tests.units.test_image_engine import reference, states  # states: every OpenGL 1.1 fragment state

W, H = 13, 11
N_SP, N_IE = 5, 4
DRAW_BUFFERS = st.sampled_from([("back",), ("front", "back")])
# The spec's properties run on each subclass's instance: hypothesis warns that one test function meets
# several executors, because a failing example saved by one is replayed on the others, which is what a
# spec shared by two models wants.
SPEC = settings(max_examples=60, suppress_health_check=[HealthCheck.differing_executors])


@st.composite
def scenes(draw):
    """(X, Y, V) of a few overlapping triangles over the window (3 subpixel bits), z in a small range
    so that depth tests go both ways."""
    m = draw(st.integers(1, 6))
    S = 8
    coord_x, coord_y = st.integers(-2 * S, (W + 2) * S), st.integers(-2 * S, (H + 2) * S)
    X = [[draw(coord_x) for _ in range(3)] for _ in range(m)]
    Y = [[draw(coord_y) for _ in range(3)] for _ in range(m)]
    V = [[[draw(st.integers(0, 40))] + [draw(st.integers(0, 255)) for _ in range(4)] for _ in range(3)]
         for _ in range(m)]
    return np.array(X, np.int64), np.array(Y, np.int64), np.array(V, np.int64)


def framebuffer(seed: int) -> Framebuffer:
    fb = Framebuffer(config_from_dict({}).framebuffer, W, H, MemoryTraffic())
    rng = np.random.default_rng(seed)
    for name in fb.colour:
        fb.colour[name][...] = rng.integers(0, 256, (H, W, 4))
    fb.depth[...] = rng.integers(0, 40, (H, W))
    fb.stencil[...] = rng.integers(0, 256, (H, W))
    return fb


def traffic(fb: Framebuffer) -> dict:
    return {name: (b.bytes_read, b.bytes_written) for name, b in fb.traffic.buffers.items()}


@dataclass
class Drawn:
    """What a fragment path reports of one draw call (the spec reads these and the framebuffer)."""

    engine: np.ndarray  # (nf,) each fragment's image engine, fragments in span order
    outcome: np.ndarray  # (nf,) 0 passed, 1 stencil failed, 2 depth failed
    work: SpanWork
    spans_per_sp: np.ndarray
    fragments_per_sp: np.ndarray


def engine_by_definition(x: int, y: int, interleave: str) -> int:
    """RasterConfig: span processor x mod 5 owns the pixel, and of its 4 engines row-mod picks y mod 4,
    column-mod (x div 5) mod 4; engines are numbered span processor first."""
    local = y % N_IE if interleave == "row-mod" else (x // N_SP) % N_IE
    return (x % N_SP) * N_IE + local


def work_by_definition(state: FragmentState, outcome: int, n_targets: int) -> dict:
    """What one fragment of this outcome adds to each counter (ImageEngineWork's docstrings): every
    fragment is received; the depth test reads z unless the stencil test failed first; a fragment
    that passes writes z if depth writes are on, and its colour into each draw buffer unless every
    component is masked, reading the stored colour when it blends; the stencil test reads the stencil
    value, and the operation for the outcome (fail, zfail, zpass) writes it unless it is keep."""
    writes = n_targets if any(state.colour_mask) else 0
    op = state.stencil_ops[{1: 0, 2: 1, 0: 2}[outcome]]
    return {"fragments": 1, "passed": int(outcome == 0), "stencil_fail": int(outcome == 1),
            "depth_fail": int(outcome == 2), "blended": writes * (outcome == 0) * state.blend,
            "colour_writes": writes * (outcome == 0), "depth_reads": int(state.depth_test and outcome != 1),
            "depth_writes": int(state.depth_test and state.depth_write and outcome == 0),
            "stencil_reads": int(state.stencil_test), "stencil_writes": int(state.stencil_test and op != "keep")}


class FragmentPathSpec:
    """The fragment path's spec; a subclass says how to draw (the unfused chain, or the fused path)."""

    def draw(self, sp, s, cfg: RasterConfig, state, fb, targets, counts) -> Drawn:
        raise NotImplementedError

    def run(self, scene, state, cfg, targets, seed):
        """Draw a scene on a framebuffer of random contents; returns (fragments by definition, the
        reference framebuffer contents, their outcomes, what the path drew, its framebuffer, counts)."""
        s = setup(*scene, cfg, 3)
        sp = spans(s, (0, 0, W, H), cfg, 3)
        fb = framebuffer(seed)
        frags, clamps = iterated(sp, s, cfg)
        ops = [(x, y, values[0], values[1:]) for x, y, _, values in frags]
        want = {name: reference(ops, state, fb.colour[name], fb.depth, fb.stencil) for name in targets}
        counts = np.zeros((N_SP * N_IE, len(COUNTERS)), np.int64)
        drawn = self.draw(sp, s, cfg, state, fb, targets, counts)
        return frags, clamps, want, drawn, fb, counts

    @SPEC
    @given(scenes(), states, st.sampled_from(["vertical", "horizontal"]), st.sampled_from(["row-mod", "column-mod"]),
           DRAW_BUFFERS, st.integers(0, 1000))
    def test_fragments_meet_opengl_in_span_order(self, scene, state, direction, interleave, targets, seed):
        cfg = RasterConfig(span_direction=direction, image_engine_interleave=interleave)
        before = framebuffer(seed)
        frags, clamps, want, drawn, fb, counts = self.run(scene, state, cfg, targets, seed)
        for name in fb.colour:  # the draw buffers as OpenGL writes them, the others untouched
            assert np.array_equal(fb.colour[name], want[name][0] if name in targets else before.colour[name])
        colour, depth, stencil, outcomes = want[targets[0]]
        assert np.array_equal(fb.depth, depth) and np.array_equal(fb.stencil, stencil)
        assert drawn.outcome.tolist() == outcomes
        assert drawn.engine.tolist() == [engine_by_definition(x, y, interleave) for x, y, _, _ in frags]
        n_sp = [x % N_SP for x, _, _, _ in frags]
        assert drawn.fragments_per_sp.tolist() == [n_sp.count(i) for i in range(N_SP)]

    @SPEC
    @given(scenes(), states, st.sampled_from(["row-mod", "column-mod"]), DRAW_BUFFERS, st.integers(0, 1000))
    def test_work_and_traffic_follow_the_outcomes(self, scene, state, interleave, targets, seed):
        cfg = RasterConfig(image_engine_interleave=interleave)
        frags, clamps, want, drawn, fb, counts = self.run(scene, state, cfg, targets, seed)
        expected = np.zeros_like(counts)
        for (x, y, _, _), outcome in zip(frags, want[targets[0]][3]):
            per = work_by_definition(state, outcome, len(targets))
            expected[engine_by_definition(x, y, interleave)] += [per[key] for key in COUNTERS]
        assert np.array_equal(counts, expected)
        total = dict(zip(COUNTERS, expected.sum(axis=0).tolist()))
        z_bytes = (config_from_dict({}).framebuffer.depth_bits + 7) // 8  # a 24-bit z value is 3 bytes
        assert traffic(fb) == {"colour": (4 * total["blended"], 4 * total["colour_writes"]),  # RGBA8
                               "depth": (z_bytes * total["depth_reads"], z_bytes * total["depth_writes"]),
                               "stencil": (total["stencil_reads"], total["stencil_writes"]),  # 8 planes
                               "accum": (0, 0), "texture": (0, 0)}  # untextured: no texel read
        spans_at = [int(x) % N_SP for x in spans(setup(*scene, cfg, 3), (0, 0, W, H), cfg, 3).x]
        assert drawn.work == SpanWork(spans=len(spans_at), fragments=len(frags), parameter_clamps=clamps)
        assert drawn.spans_per_sp.tolist() == [spans_at.count(i) for i in range(N_SP)]

    def test_a_pixel_drawn_twice_in_one_call_sees_its_first_write(self):
        """The same triangle twice, z test less: the second copy fails wherever the first one passed."""
        X, Y = np.array([[0, 96, 0]] * 2), np.array([[0, 0, 80]] * 2)
        V = np.array([[[10, 200, 100, 50, 255]] * 3] * 2)
        state = FragmentState(depth_test=True, depth_func="less")
        fb = framebuffer(0)
        fb.depth[...] = 0xFFFFFF
        s = setup(X, Y, V, RasterConfig(), 3)
        counts = np.zeros((N_SP * N_IE, len(COUNTERS)), np.int64)
        drawn = self.draw(spans(s, (0, 0, W, H), RasterConfig(), 3), s, RasterConfig(), state, fb, ("back",), counts)
        half = drawn.outcome.shape[0] // 2
        assert half > 20 and drawn.outcome[:half].tolist() == [0] * half and drawn.outcome[half:].tolist() == [2] * half
        written = fb.depth != 0xFFFFFF
        assert int(written.sum()) == half and np.all(fb.depth[written] == 10)
        assert np.all(fb.colour["back"][written] == [200, 100, 50, 255])

    def test_masked_colour_writes_nothing_and_moves_no_colour(self):
        X, Y, V = np.array([[0, 96, 0]]), np.array([[0, 0, 80]]), np.full((1, 3, 5), 100)
        state = FragmentState(blend=True, blend_src="src_alpha", blend_dst="one", colour_mask=(False,) * 4)
        fb = framebuffer(1)
        before = {name: c.copy() for name, c in fb.colour.items()}
        s = setup(X, Y, V, RasterConfig(), 3)
        counts = np.zeros((N_SP * N_IE, len(COUNTERS)), np.int64)
        drawn = self.draw(spans(s, (0, 0, W, H), RasterConfig(), 3), s, RasterConfig(), state, fb, ("front", "back"),
                          counts)
        assert drawn.outcome.shape[0] > 20 and np.all(drawn.outcome == 0)
        assert all(np.array_equal(fb.colour[name], before[name]) for name in fb.colour)
        assert traffic(fb)["colour"] == (0, 0)
        column = dict(zip(COUNTERS, counts.sum(axis=0).tolist()))
        assert column["passed"] == drawn.outcome.shape[0] and column["colour_writes"] == column["blended"] == 0


class TestUnfusedChain(FragmentPathSpec):
    """The span processors' fragment list, then the image engines' two kernels (the readable models)."""

    def draw(self, sp, s, cfg, state, fb, targets, counts):
        fr = iterate(sp, s, cfg, N_SP)
        engine = engine_of(fr.x, fr.y, N_SP, N_IE, cfg.image_engine_interleave)
        out = process(fr.x, fr.y, fr.values[:, 0], fr.values[:, 1:], state, fb, targets, engine, counts)
        return Drawn(engine, out.result, fr.work, fr.spans_per_sp, fr.fragments_per_sp)


class TestFusedPath(FragmentPathSpec):
    """fragment_path.process as the machine calls it (one line group for a small draw call)."""

    groups = None

    def draw(self, sp, s, cfg, state, fb, targets, counts):
        fed = fused(sp, s, cfg, N_SP, state, fb, targets, counts, groups=self.groups)
        return Drawn(fed.engine, fed.outcomes.result, fed.work, fed.spans_per_sp, fed.fragments_per_sp)


class TestFusedPathInColumnGroups(TestFusedPath):
    """The fused path split into 3 line groups: each group a call of the kernel, on the pool's threads."""

    groups = 3


def both_ways(X, Y, V, cfg: RasterConfig, state, targets, seed, groups_list, F=None, frac=None):
    s = setup(X, Y, V, cfg, 3, frac, F=F, window_height=H)
    sp = spans(s, (0, 0, W, H), cfg, 3)
    ref_fb = framebuffer(seed)
    fr = iterate(sp, s, cfg, N_SP)
    engine = engine_of(fr.x, fr.y, N_SP, N_IE, cfg.image_engine_interleave)
    ref_counts = np.zeros((N_SP * N_IE, len(COUNTERS)), np.int64)
    ref_out = process(fr.x, fr.y, fr.values[:, 0], fr.values[:, 1:], state, ref_fb, targets, engine, ref_counts)
    for groups in groups_list:
        fb = framebuffer(seed)
        counts = np.zeros_like(ref_counts)
        fed = fused(sp, s, cfg, N_SP, state, fb, targets, counts, groups=groups)
        for name in fb.colour:
            assert np.array_equal(fb.colour[name], ref_fb.colour[name]), (groups, name)
        assert np.array_equal(fb.depth, ref_fb.depth) and np.array_equal(fb.stencil, ref_fb.stencil), groups
        assert np.array_equal(counts, ref_counts), groups
        assert traffic(fb) == traffic(ref_fb)
        assert np.array_equal(fed.engine, engine) and np.array_equal(fed.outcomes.result, ref_out.result)
        assert np.array_equal(fed.outcomes.accesses, ref_out.accesses) and np.array_equal(fed.outcomes.blends,
                                                                                    ref_out.blends)
        assert fed.work == fr.work
        assert np.array_equal(fed.spans_per_sp, fr.spans_per_sp)
        assert np.array_equal(fed.fragments_per_sp, fr.fragments_per_sp)
    return fr.n


@settings(max_examples=150)
@given(scenes(), states, st.sampled_from(["vertical", "horizontal"]), st.sampled_from(["row-mod", "column-mod"]),
       st.sampled_from([("back",), ("front", "back")]), st.integers(0, 1000))
def test_one_pass_equals_the_units_one_after_the_other(scene, state, direction, interleave, targets, seed):
    cfg = RasterConfig(span_direction=direction, image_engine_interleave=interleave,
                       image_engines_per_span_processor=N_IE)
    both_ways(*scene, cfg, state, targets, seed, groups_list=(1, 2, 3, 7))


@settings(max_examples=60)
@given(scenes(), states, st.sampled_from(["vertical", "horizontal"]), st.sampled_from(["row-mod", "column-mod"]),
       st.integers(0, 1000), st.lists(st.integers(0, 16), min_size=5, max_size=5), st.integers(0, 16),
       st.sampled_from(list(Rounding)))
def test_one_pass_equals_the_units_with_each_parameters_own_fraction_bits(scene, state, direction, interleave, seed,
                                                                          frac, G, rounding):
    """The kernel rounds the five parameters by one shift, each iterator scaled up to the largest frac
    (fragment_kernel): the same values as the span processors' own rounding of each by G + frac[p],
    for every rounding, iter_frac_bits and mix of fraction bits (the corner values scaled by them)."""
    X, Y, V = scene
    cfg = RasterConfig(span_direction=direction, image_engine_interleave=interleave,
                       image_engines_per_span_processor=N_IE, iter_frac_bits=G, iter_rounding=rounding.value)
    V = V << np.array(frac, np.int64)
    both_ways(X, Y, V, cfg, state, ("back",), seed, groups_list=(1, 3), frac=np.array(frac, np.int64))


def test_a_large_draw_call_runs_the_parallel_build_alike():
    """Enough fragments for the parallel build (FEED_PARALLEL_MIN): one line group per thread, and more."""
    rng = np.random.default_rng(5)
    m = 12000
    cx, cy = rng.integers(0, W * 8, m), rng.integers(0, H * 8, m)
    X = cx[:, None] + rng.integers(-40, 41, (m, 3))
    Y = cy[:, None] + rng.integers(-40, 41, (m, 3))
    V = np.concatenate([rng.integers(0, 40, (m, 3, 1)), rng.integers(0, 256, (m, 3, 4))], axis=2)
    state = FragmentState(depth_test=True, depth_func="less", stencil_test=True, stencil_func="always",
                          stencil_ops=("keep", "incr", "invert"), blend=True, blend_src="src_alpha",
                          blend_dst="one_minus_src_alpha")
    s = setup(X, Y, V, RasterConfig(), 3)
    assert spans(s, (0, 0, W, H), RasterConfig(), 3).length.sum() >= FEED_PARALLEL_MIN
    assert both_ways(X, Y, V, RasterConfig(), state, ("back",), 3, groups_list=(None, 2, 5)) > 0


def llvmpipe_floats(rng, X, Y):
    """Float corners for raster.interpolation "llvmpipe": the snapped corners (3 subpixel bits) moved
    by less than half a subpixel, y measured down from the top, z, 1/w in (0.1, 1], colours in [0, 1]."""
    m = X.shape[0]
    F = np.empty((m, 3, 8), np.float32)
    F[..., 0] = X / 8 + rng.uniform(-1 / 16, 1 / 16, X.shape)
    F[..., 1] = H - (Y / 8 + rng.uniform(-1 / 16, 1 / 16, Y.shape))
    F[..., 2] = rng.uniform(-0.05, 1.05, X.shape)  # a little outside [0, 1]: the clamp acts
    F[..., 3] = rng.uniform(0.1, 1.0, X.shape)
    F[..., 4:] = rng.uniform(-0.02, 1.02, (m, 3, 4))  # and the colours saturate
    return F


@pytest.mark.parametrize("perspective", [False, True])
def test_llvmpipe_interpolation_one_pass_equals_the_units_and_plain_python(perspective):
    """raster.interpolation "llvmpipe": the fused path and the readable chain evaluate the same float32
    planes (span_processor.llvmpipe_values), jitted and in plain Python, with saturation counted."""
    rng = np.random.default_rng(13)
    m = 30
    X, Y = rng.integers(-16, (W + 2) * 8, (m, 3)), rng.integers(-16, (H + 2) * 8, (m, 3))
    F = llvmpipe_floats(rng, X, Y)
    cfg = RasterConfig(span_direction="horizontal", interpolation="llvmpipe", perspective_correct=perspective)
    state = FragmentState(depth_test=True, depth_func="lequal", blend=True, blend_src="dst_color")
    assert both_ways(X, Y, np.zeros((m, 3, 0), np.int64), cfg, state, ("back",), 2, (1, 3), F) > 0
    with jit.disabled():
        both_ways(X, Y, np.zeros((m, 3, 0), np.int64), cfg, state, ("back",), 2, (1, 3), F)
    s = setup(X, Y, None, cfg, 3, F=F, window_height=H)
    fr = iterate(spans(s, (0, 0, W, H), cfg, 3), s, cfg, N_SP)
    assert fr.values.shape[1] == 5 and fr.work.parameter_clamps > 0
    assert fr.values[:, 1:].min() >= 0 and fr.values[:, 1:].max() <= 255 and fr.values[:, 0].max() <= 2**24 - 1


def test_plain_python_and_numba_agree():
    rng = np.random.default_rng(9)
    m = 20
    X, Y = rng.integers(-16, (W + 2) * 8, (m, 3)), rng.integers(-16, (H + 2) * 8, (m, 3))
    V = np.concatenate([rng.integers(0, 40, (m, 3, 1)), rng.integers(0, 256, (m, 3, 4))], axis=2)
    state = FragmentState(depth_test=True, depth_func="lequal", blend=True, blend_src="dst_color")
    with jit.disabled():
        both_ways(X, Y, V, RasterConfig(), state, ("back",), 1, groups_list=(1, 2))
    both_ways(X, Y, V, RasterConfig(), state, ("back",), 1, groups_list=(1, 2))


plain_states = st.builds(FragmentState, depth_test=st.booleans(), depth_write=st.booleans(),
                         depth_func=st.sampled_from(COMPARE), stencil_test=st.booleans(),
                         stencil_func=st.sampled_from(COMPARE), stencil_ref=st.integers(0, 255),
                         stencil_mask=st.integers(0, 255), stencil_ops=st.tuples(*[st.sampled_from(STENCIL_OPS)] * 3),
                         stencil_writemask=st.integers(0, 255))


@contextlib.contextmanager
def kernels_run():
    """The kernels fragment_path runs meanwhile (each _run_groups call's), in a set."""
    ran, real = set(), fragment_path._run_groups

    def recording(args, groups, outputs, kernel=fragment_path.fragment_kernel):
        ran.add(kernel)
        return real(args, groups, outputs, kernel)

    fragment_path._run_groups = recording
    try:
        yield ran
    finally:
        fragment_path._run_groups = real


def plain_kernel_of(state: FragmentState):
    return fragment_path.stencil_kernel if state.stencil_test else fragment_path.plain_kernel


@settings(max_examples=150)
@given(scenes(), plain_states, st.sampled_from(["vertical", "horizontal"]), st.sampled_from(["row-mod", "column-mod"]),
       st.sampled_from([Rounding.FLOOR, Rounding.NEAREST_UP]), st.integers(0, 2), st.integers(0, 1000))
def test_the_plain_state_runs_plain_kernel_with_the_units_results(scene, state, direction, interleave, rounding, G,
                                                                  seed):
    """No blend, every component into one draw buffer, a one-shift rounding: the draw call runs
    plain_kernel, or with the stencil test stencil_kernel (plain_state), and its every result is the
    readable models' as fragment_kernel's is, in every line group split. Few iterator fraction bits (G)
    leave values past their clamp range, so that spans with clamped values and spans without meet."""
    cfg = RasterConfig(span_direction=direction, image_engine_interleave=interleave,
                       image_engines_per_span_processor=N_IE, iter_rounding=rounding.value, iter_frac_bits=G)
    assert plain_state(setup(*scene, cfg, 3), state, 1)
    with kernels_run() as ran:
        both_ways(*scene, cfg, state, ("back",), seed, groups_list=(1, 2, 3))
    assert ran <= {plain_kernel_of(state)}


@pytest.mark.parametrize("stencil", [False, True])
def test_the_plain_kernels_clamp_the_spans_that_need_it(stencil):
    """plain_kernel and stencil_kernel check a span's values only where its first or last pixel's lie
    outside the clamp range (span_processor.unclamped): a draw call with values clamped in some spans
    gives the readable models' values and clamp count, compiled and as plain Python."""
    rng = np.random.default_rng(0)
    m = 20
    X, Y = rng.integers(-16, (W + 2) * 8, (m, 3)), rng.integers(-16, (H + 2) * 8, (m, 3))
    V = np.concatenate([rng.integers(0, 40, (m, 3, 1)), rng.integers(0, 256, (m, 3, 4))], axis=2)
    cfg = RasterConfig(iter_frac_bits=0, iter_rounding=Rounding.FLOOR.value)
    state = FragmentState(depth_test=True, depth_func="lequal", stencil_test=stencil, stencil_func="gequal",
                          stencil_ref=100, stencil_ops=("incr", "replace", "decr"))
    s = setup(X, Y, V, cfg, 3)
    fr = iterate(spans(s, (0, 0, W, H), cfg, 3), s, cfg, N_SP)
    assert 0 < fr.work.parameter_clamps < fr.n  # (fewer clamped values than fragments, five values each)
    for plain_python in (False, True):
        with kernels_run() as ran, (jit.disabled() if plain_python else contextlib.nullcontext()):
            both_ways(X, Y, V, cfg, state, ("back",), 4, groups_list=(1, 2))
        assert ran == {plain_kernel_of(state)}


def test_plain_kernel_runs_exactly_the_plain_states():
    """plain_state: each condition of the plain state, broken one at a time, takes fragment_kernel (the
    stencil test takes stencil_kernel, plain_kernel's copy)."""
    X, Y = np.array([[0, 96, 0]]), np.array([[0, 0, 80]])
    V = np.array([[[10, 200, 100, 50, 255]] * 3])
    s = setup(X, Y, V, RasterConfig(), 3)
    plain = FragmentState(depth_test=True, depth_func="lequal")
    assert plain_state(s, plain, 1)
    assert not plain_state(s, plain, 2)  # front and back
    assert not plain_state(s, plain, 0)
    assert plain_state(s, FragmentState(stencil_test=True), 1)  # stencil_kernel's
    assert not plain_state(s, FragmentState(blend=True), 1)
    assert not plain_state(s, FragmentState(colour_mask=(True, True, False, True)), 1)
    # a rounding with a parity or sign term at the kernel's shift
    for rounding, expected in ((Rounding.FLOOR, True), (Rounding.NEAREST_EVEN, False), (Rounding.TRUNCATE, False)):
        cfg = RasterConfig(iter_rounding=rounding.value)
        assert plain_state(setup(X, Y, V, cfg, 3), plain, 1) == expected, rounding



@settings(max_examples=200, deadline=None)
@given(spans=st.lists(st.integers(0, 3), min_size=1, max_size=8), picks=st.lists(st.integers(0, 2), min_size=8,
                                                                                   max_size=8))
def test_state_runs_are_the_runs_of_each_spans_calls_state(spans, picks):
    """fragment_path.state_runs from each call's first span: the runs of consecutive spans whose calls'
    states are equal (equal but distinct states are one), each with that state, covering every span."""
    made = [FragmentState(), FragmentState(depth_test=True), FragmentState()]  # the first and last equal
    states = [made[p] for p in picks[:len(spans)]]
    first = np.concatenate([[0], np.cumsum(spans)[:-1]]).astype(np.int64)
    n = int(sum(spans))
    of_span = [states[c] for c, k in enumerate(spans) for _ in range(k)]
    want = []
    for s, state in enumerate(of_span):
        if want and want[-1][2] == state:
            want[-1][1] = s + 1
        else:
            want.append([s, s + 1, state])
    got = fragment_path.state_runs(first, n, states)
    assert [(a, b) for a, b, _ in got] == [(a, b) for a, b, _ in want]
    assert all(g[2] == w[2] for g, w in zip(got, want))
