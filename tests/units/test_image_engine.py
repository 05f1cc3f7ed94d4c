"""The Image Engines: stencil, depth, blend and masks, checked fragment by fragment against OpenGL 1.1."""

import numpy as np
from hypothesis import given, strategies as st

from archsim.core import jit
from archsim.core.config import config_from_dict
from archsim.memory.framebuffer import Framebuffer
from archsim.units.image_engine import COUNTERS, FragmentState, ImageEngineWork, add_counts, process
from archsim.units.interleave import engine_of
from archsim.core.stats import MemoryTraffic
from archsim.core.trace import BLEND_FACTORS, COMPARE, STENCIL_OPS

W, H = 4, 3


def compare(func, a, b):
    return {"never": False, "less": a < b, "equal": a == b, "lequal": a <= b, "greater": a > b,
            "notequal": a != b, "gequal": a >= b, "always": True}[func]


def stencil_op(op, value, ref):
    return {"keep": value, "zero": 0, "replace": ref, "incr": min(value + 1, 255), "decr": max(value - 1, 0),
            "invert": ~value & 255}[op]


def factor(name, s, d, c):
    """An OpenGL 1.1 blend factor for component c, in 0..255 units (table 4.1 and 4.2)."""
    return {"zero": 0, "one": 255, "src_color": s[c], "one_minus_src_color": 255 - s[c], "dst_color": d[c],
            "one_minus_dst_color": 255 - d[c], "src_alpha": s[3], "one_minus_src_alpha": 255 - s[3],
            "dst_alpha": d[3], "one_minus_dst_alpha": 255 - d[3],
            "src_alpha_saturate": 255 if c == 3 else min(s[3], 255 - d[3])}[name]


def reference(frags, state, colour, depth, stencil):
    """One fragment at a time, straight from OpenGL 1.1 section 4.1: the colour, depth and stencil
    buffers after them, and each fragment's outcome (0 passed, 1 stencil failed, 2 depth failed)."""
    colour, depth, stencil = colour.copy(), depth.copy(), stencil.copy()
    outcomes = []
    for x, y, z, rgba in frags:
        s_ok = True
        if state.stencil_test:
            s_ok = compare(state.stencil_func, state.stencil_ref & state.stencil_mask,
                           int(stencil[y, x]) & state.stencil_mask)
        d_ok = True
        if s_ok and state.depth_test:
            d_ok = compare(state.depth_func, z, int(depth[y, x]))
        if state.stencil_test:
            op = state.stencil_ops[0] if not s_ok else state.stencil_ops[1] if not d_ok else state.stencil_ops[2]
            v = int(stencil[y, x])
            new = stencil_op(op, v, state.stencil_ref)
            stencil[y, x] = (v & ~state.stencil_writemask) | (new & state.stencil_writemask)
        outcomes.append(0 if s_ok and d_ok else 1 if not s_ok else 2)
        if not (s_ok and d_ok):
            continue
        if state.depth_test and state.depth_write:
            depth[y, x] = z
        d = [int(v) for v in colour[y, x]]
        out = list(rgba)
        if state.blend:
            out = [min(255, round((rgba[c] * factor(state.blend_src, rgba, d, c)
                                   + d[c] * factor(state.blend_dst, rgba, d, c)) / 255)) for c in range(4)]
        for c in range(4):
            if state.colour_mask[c]:
                colour[y, x, c] = out[c]
    return colour, depth, stencil, outcomes


states = st.builds(
    FragmentState, depth_test=st.booleans(), depth_func=st.sampled_from(COMPARE), depth_write=st.booleans(),
    stencil_test=st.booleans(), stencil_func=st.sampled_from(COMPARE), stencil_ref=st.integers(0, 255),
    stencil_mask=st.integers(0, 255), stencil_ops=st.tuples(*[st.sampled_from(STENCIL_OPS)] * 3),
    stencil_writemask=st.integers(0, 255), blend=st.booleans(), blend_src=st.sampled_from(BLEND_FACTORS),
    blend_dst=st.sampled_from(BLEND_FACTORS), colour_mask=st.tuples(*[st.booleans()] * 4))
fragments = st.lists(st.tuples(st.integers(0, W - 1), st.integers(0, H - 1), st.integers(0, 15),
                               st.tuples(*[st.integers(0, 255)] * 4)), min_size=1, max_size=30)


def framebuffer(seed):
    cfg = config_from_dict({}).framebuffer
    fb = Framebuffer(cfg, W, H, MemoryTraffic())
    rng = np.random.default_rng(seed)
    fb.colour["back"][...] = rng.integers(0, 256, (H, W, 4))
    fb.depth[...] = rng.integers(0, 16, (H, W))
    fb.stencil[...] = rng.integers(0, 256, (H, W))
    return fb


def run(frags, state, fb):
    xs = np.array([f[0] for f in frags], np.int64)
    ys = np.array([f[1] for f in frags], np.int64)
    zs = np.array([f[2] for f in frags], np.int64)
    rgba = np.array([f[3] for f in frags], np.int64)
    works = [ImageEngineWork() for _ in range(20)]
    counts = np.zeros((20, len(COUNTERS)), np.int64)
    process(xs, ys, zs, rgba, state, fb, ("back",), engine_of(xs, ys, 5, 4, "row-mod"), counts)
    add_counts(works, counts)
    return works


@given(fragments, states, st.integers(0, 1000))
def test_fragment_operations_follow_opengl_fragment_by_fragment(frags, state, seed):
    fb = framebuffer(seed)
    want = reference(frags, state, fb.colour["back"], fb.depth, fb.stencil)
    works = run(frags, state, fb)
    assert np.array_equal(fb.colour["back"], want[0])
    assert np.array_equal(fb.depth, want[1])
    assert np.array_equal(fb.stencil, want[2])
    total = sum(w.fragments for w in works)
    assert total == len(frags)
    assert sum(w.passed + w.stencil_fail + w.depth_fail for w in works) == total


def test_plain_python_and_numba_agree():
    rng = np.random.default_rng(7)
    frags = [(int(rng.integers(W)), int(rng.integers(H)), int(rng.integers(16)), tuple(rng.integers(0, 256, 4)))
             for _ in range(200)]
    state = FragmentState(depth_test=True, depth_func="lequal", stencil_test=True, stencil_func="notequal",
                          stencil_ref=3, stencil_ops=("incr", "invert", "replace"), blend=True,
                          blend_src="src_alpha", blend_dst="one_minus_src_alpha")
    a, b = framebuffer(1), framebuffer(1)
    wa = run(frags, state, a)
    with jit.disabled():
        wb = run(frags, state, b)
    assert np.array_equal(a.colour["back"], b.colour["back"]) and np.array_equal(a.depth, b.depth)
    assert np.array_equal(a.stencil, b.stencil) and wa == wb


def test_interleave_puts_a_one_pixel_column_on_one_span_processor():
    ys = np.arange(16)
    xs = np.full(16, 7)
    eng = engine_of(xs, ys, 5, 4, "row-mod")
    assert set((eng // 4).tolist()) == {2}  # column 7 -> span processor 7 mod 5
    assert np.bincount(eng % 4).tolist() == [4, 4, 4, 4]  # rows spread over its 4 engines
    eng = engine_of(np.arange(40), np.zeros(40, np.int64), 5, 4, "column-mod")
    assert np.bincount(eng, minlength=20).tolist() == [2] * 20


def test_traffic_counts_reads_and_writes():
    fb = framebuffer(3)
    state = FragmentState(depth_test=True, depth_func="always", blend=True)
    run([(0, 0, 1, (1, 2, 3, 4)), (1, 0, 1, (1, 2, 3, 4))], state, fb)
    t = fb.traffic.buffers
    assert (t["depth"].bytes_read, t["depth"].bytes_written) == (6, 6)
    assert (t["colour"].bytes_read, t["colour"].bytes_written) == (8, 8)


@given(states, st.integers(1, 2), st.lists(st.tuples(*[st.integers(0, 10**6)] * 3), min_size=20, max_size=20),
       st.sampled_from([16, 24]))
def test_account_adds_each_outcomes_work_and_bytes_times_its_fragments(state, n_targets, rows, depth_bits):
    """image_engine.account (one kernel call): each engine's counters grow by its fragments of each
    outcome times outcome_work's row for it, and each memory's bytes by the accesses of _ACCESS_BYTES
    times their size, a z of the framebuffer's depth_bytes."""
    from archsim.units.image_engine import _ACCESS_BYTES, account, outcome_work

    cfg = config_from_dict({"framebuffer": {"depth_bits": depth_bits}}).framebuffer
    fb = Framebuffer(cfg, W, H, MemoryTraffic())
    table = np.array(rows, np.int64)
    counts = np.arange(20 * len(COUNTERS), dtype=np.int64).reshape(20, len(COUNTERS))
    before = counts.copy()
    account(table, np.zeros(0, np.int8), state, n_targets, fb, counts)
    per = outcome_work(state, n_targets)
    for k, name in enumerate(COUNTERS):
        assert (counts[:, k] - before[:, k]).tolist() == [sum(int(r[o]) * int(per[name][o]) for o in range(3))
                                                          for r in rows]
    expect = {(m, d): 0 for m in ("colour", "depth", "stencil") for d in ("read", "write")}
    for key, (memory, direction, size) in _ACCESS_BYTES.items():
        size = fb.depth_bytes if size == "depth" else size
        expect[memory, direction] += size * sum(int(r[o]) * int(per[key][o]) for r in rows for o in range(3))
    t = fb.traffic.buffers
    assert {(m, d): getattr(t[m], f"bytes_{'read' if d == 'read' else 'written'}") for m, d in expect} == expect
