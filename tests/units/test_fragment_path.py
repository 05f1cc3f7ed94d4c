"""The span processors feeding the image engines in one pass (fragment_path.process) against the two
units run one after the other (span_processor.iterate, then image_engine.process): the same
framebuffer, work, traffic, engines and outcomes, for every number of column groups."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings, strategies as st

from archsim.core import jit
from archsim.units.area_engine import spans
from archsim.core.config import RasterConfig, config_from_dict
from archsim.memory.framebuffer import Framebuffer
from archsim.units.image_engine import COUNTERS, FragmentState, engine_of, process
from archsim.units.poly_engine import setup
from archsim.units.fragment_path import FEED_PARALLEL_MIN, process as fused
from archsim.units.span_processor import iterate
from archsim.core.stats import MemoryTraffic
from tests.units.test_image_engine import states  # every OpenGL 1.1 fragment state

W, H = 13, 11
N_SP, N_IE = 5, 4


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


def both_ways(X, Y, V, cfg: RasterConfig, state, targets, seed, groups_list):
    s = setup(X, Y, V, cfg, 3)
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
        assert np.array_equal(fed.outcomes.bytes, ref_out.bytes) and np.array_equal(fed.outcomes.blends,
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


def test_a_large_draw_call_runs_the_parallel_build_alike():
    """Enough fragments for the parallel build (FEED_PARALLEL_MIN): one column group per thread, and more."""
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


def test_plain_python_and_numba_agree():
    rng = np.random.default_rng(9)
    m = 20
    X, Y = rng.integers(-16, (W + 2) * 8, (m, 3)), rng.integers(-16, (H + 2) * 8, (m, 3))
    V = np.concatenate([rng.integers(0, 40, (m, 3, 1)), rng.integers(0, 256, (m, 3, 4))], axis=2)
    state = FragmentState(depth_test=True, depth_func="lequal", blend=True, blend_src="dst_color")
    with jit.disabled():
        both_ways(X, Y, V, RasterConfig(), state, ("back",), 1, groups_list=(1, 2))
    both_ways(X, Y, V, RasterConfig(), state, ("back",), 1, groups_list=(1, 2))
