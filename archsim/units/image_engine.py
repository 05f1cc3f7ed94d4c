"""The Image Engines: per-fragment operations and the writes to framebuffer memory.

What is modeled (pstech/13; OpenGL 1.1 chapter 4): the VGX's 20 image engines (4 behind each of the
5 span processors) test and write the fragments of their pixels: stencil test and operations (8
planes, OpenGL 1.1 section 4.1.4), depth test with every OpenGL comparison as an integer compare of
24-bit z (section 4.1.5; integer compares, as Mesa's softpipe does, because float round trips cause
z-fighting), blending with the OpenGL 1.1 factors (section 4.1.6), and the colour, depth and stencil
write masks. Which engine owns a pixel is the config's interleave (unpublished for the VGX; units/interleave.py).

Blending on 8-bit components: result = clamp((s * Fs + d * Fd) / 255) rounded to nearest, where the
factors are integers 0..255 standing for 0..1 (an estimate of the image engines' arithmetic: the
exact rational, correctly rounded; a denominator of 255 has no ties).

Fragments are processed strictly in order (a pixel written twice in one draw call sees its first
write). The operations on one fragment are two helpers, test_fragment (the stencil and depth tests
with their updates) and write_colour, which read the draw call's state from one int64 array of codes
(state_codes; its layout is the STATE_* constants below). The machine runs them straight from the
span processors' iteration (fragment_path, no list of fragments); process runs them on a list of
fragments, in two kernels (the tests, then the colour writes of the fragments that passed, once per
draw buffer): the unit on its own, the readable model of what the fused path does.
"""

from __future__ import annotations

import dataclasses
import functools
from dataclasses import dataclass

import numpy as np

from archsim.core.frozen import hashed_once
from archsim.core.records import MEMORIES
from archsim.core.jit import borrow, fixed_tuple, helper, helper_copies, kernel
from archsim.core.stats import WorkRecord, counter
from archsim.core.trace import BLEND_FACTORS, COMPARE, STENCIL_OPS

COMPARE_CODE = {name: i for i, name in enumerate(COMPARE)}
STENCIL_OP_CODE = {name: i for i, name in enumerate(STENCIL_OPS)}
BLEND_CODE = {name: i for i, name in enumerate(BLEND_FACTORS)}


@dataclass
class ImageEngineWork(WorkRecord):
    fragments: int = counter("fragments", "fragments received")
    stencil_fail: int = counter("fragments", "fragments that failed the stencil test")
    depth_fail: int = counter("fragments", "fragments that failed the depth test")
    passed: int = counter("fragments", "fragments that passed every test")
    blended: int = counter("fragments", "passing fragments blended with the stored colour (a colour read)")
    colour_writes: int = counter("fragments", "colour writes (one per passing fragment and draw buffer)")
    depth_reads: int = counter("fragments", "z values read for the depth test")
    depth_writes: int = counter("fragments", "z values written")
    stencil_reads: int = counter("fragments", "stencil values read for the stencil test")
    stencil_writes: int = counter("fragments", "stencil values written by a stencil operation other than keep")


@dataclass(frozen=True)
class FragmentState:
    """The per-fragment state of one draw call, as the decoder holds it."""

    depth_test: bool = False
    depth_func: str = "less"
    depth_write: bool = True
    stencil_test: bool = False
    stencil_func: str = "always"
    stencil_ref: int = 0
    stencil_mask: int = 0xFF
    stencil_ops: tuple[str, str, str] = ("keep", "keep", "keep")
    stencil_writemask: int = 0xFF
    blend: bool = False
    blend_src: str = "one"
    blend_dst: str = "zero"
    colour_mask: tuple[bool, bool, bool, bool] = (True, True, True, True)

    __hash__ = hashed_once  # (a key of the decoder's, the state codes' and the outcome tables' caches)


# The fragment state as the kernels take it: one int64 array (STATE_CODES entries, packed by
# state_codes). Flags are 0 or 1; comparisons are numbered as trace.COMPARE, stencil operations as
# trace.STENCIL_OPS, blend factors as trace.BLEND_FACTORS; STATE_STENCIL_MAX is 2**stencil_bits - 1;
# STATE_COLOUR_MASK + c (c = 0..3: red, green, blue, alpha) is component c's write enable.
(STATE_DEPTH_TEST, STATE_DEPTH_FUNC, STATE_DEPTH_WRITE, STATE_STENCIL_TEST, STATE_STENCIL_FUNC, STATE_STENCIL_REF,
 STATE_STENCIL_MASK, STATE_STENCIL_FAIL, STATE_STENCIL_ZFAIL, STATE_STENCIL_ZPASS, STATE_STENCIL_WRITEMASK,
 STATE_STENCIL_MAX, STATE_BLEND, STATE_BLEND_SRC, STATE_BLEND_DST, STATE_COLOUR_MASK) = range(16)
STATE_CODES = STATE_COLOUR_MASK + 4


@functools.lru_cache(maxsize=64)
def state_codes(state: FragmentState, stencil_bits: int) -> np.ndarray:
    """The state's codes (STATE_* layout) for a framebuffer of stencil_bits stencil planes. Cached per
    state (a frame has a handful), so the array is shared: read it only."""
    codes = np.zeros(STATE_CODES, np.int64)
    codes[STATE_DEPTH_TEST] = state.depth_test
    codes[STATE_DEPTH_FUNC] = COMPARE_CODE[state.depth_func]
    codes[STATE_DEPTH_WRITE] = state.depth_write
    codes[STATE_STENCIL_TEST] = state.stencil_test
    codes[STATE_STENCIL_FUNC] = COMPARE_CODE[state.stencil_func]
    codes[STATE_STENCIL_REF] = state.stencil_ref
    codes[STATE_STENCIL_MASK] = state.stencil_mask
    codes[STATE_STENCIL_FAIL], codes[STATE_STENCIL_ZFAIL], codes[STATE_STENCIL_ZPASS] = (
        STENCIL_OP_CODE[op] for op in state.stencil_ops)
    codes[STATE_STENCIL_WRITEMASK] = state.stencil_writemask
    codes[STATE_STENCIL_MAX] = (1 << stencil_bits) - 1
    codes[STATE_BLEND] = state.blend
    codes[STATE_BLEND_SRC] = BLEND_CODE[state.blend_src]
    codes[STATE_BLEND_DST] = BLEND_CODE[state.blend_dst]
    codes[STATE_COLOUR_MASK:STATE_COLOUR_MASK + 4] = state.colour_mask
    return codes


def tested_buffers(state: FragmentState, framebuffer) -> tuple[np.ndarray, np.ndarray]:
    """The depth and stencil buffers test_fragment works on under this state (a dummy for a test
    that is off: it is never read)."""
    depth = framebuffer.depth if state.depth_test else _NO_DEPTH
    stencil = framebuffer.stencil if state.stencil_test else _NO_STENCIL
    return depth, stencil


_NO_DEPTH, _NO_STENCIL = np.zeros((1, 1), np.uint32), np.zeros((1, 1), np.uint8)  # never read (tested_buffers)


@helper
def passes(func, a, b):
    """Whether a OP b for the comparison code func (trace.COMPARE's order: never, less, equal, lequal,
    greater, notequal, gequal, always): the stencil test's (ref & mask) OP (stencil & mask) and the
    depth test's z OP stored z."""
    return (func == 7 or (func == 1 and a < b) or (func == 2 and a == b) or (func == 3 and a <= b)
            or (func == 4 and a > b) or (func == 5 and a != b) or (func == 6 and a >= b))


# passes at each site that inlines it (jit.helper_copies): test_fragment's stencil and depth tests,
# fragment_path.plain_kernel's depth and stencil tests
stencil_passes, depth_passes, plain_depth_passes, plain_stencil_passes = helper_copies(
    passes, "stencil_passes", "depth_passes", "plain_depth_passes", "plain_stencil_passes")


@helper
def new_stencil(op, sv, ref, stencil_max):
    """The value stencil operation op (trace.STENCIL_OPS' order: keep, zero, replace, incr, decr,
    invert; not keep) makes of the stored stencil value sv, before the write mask: zero, the reference,
    sv + 1 or sv - 1 saturated to [0, stencil_max], or sv's bits inverted."""
    if op == 1:
        return 0
    if op == 2:
        return ref
    if op == 3:
        return sv + 1 if sv < stencil_max else stencil_max
    if op == 4:
        return sv - 1 if sv > 0 else 0
    return ~sv & stencil_max


# new_stencil at each site that inlines it: test_fragment's, fragment_path.plain_kernel's
stencil_value, plain_stencil_value = helper_copies(new_stencil, "stencil_value", "plain_stencil_value")


@helper
def test_fragment(x, y, z, depth, stencil, state):
    """One fragment's stencil and depth tests with their updates under the state's codes (STATE_*, an
    array or its fixed_tuple); returns 0 passed, 1 stencil failed, 2 depth failed."""
    stencil_test = state[STATE_STENCIL_TEST]
    depth_test = state[STATE_DEPTH_TEST]
    sfail = False
    if stencil_test:
        sv = np.int64(stencil[y, x])
        a = state[STATE_STENCIL_REF] & state[STATE_STENCIL_MASK]
        b = sv & state[STATE_STENCIL_MASK]
        sfail = not stencil_passes(state[STATE_STENCIL_FUNC], a, b)
    dfail = False
    if not sfail and depth_test:
        d = np.int64(depth[y, x])
        dfail = not depth_passes(state[STATE_DEPTH_FUNC], z, d)
    if stencil_test:
        # (three constant indices: a computed index into the state tuple stores the tuple first, per fragment)
        op = state[STATE_STENCIL_FAIL] if sfail else state[STATE_STENCIL_ZFAIL] if dfail else state[STATE_STENCIL_ZPASS]
        if op != 0:
            stencil_max = state[STATE_STENCIL_MAX]
            sv = np.int64(stencil[y, x])
            nv = stencil_value(op, sv, state[STATE_STENCIL_REF], stencil_max)
            writemask = state[STATE_STENCIL_WRITEMASK]
            stencil[y, x] = (sv & ~writemask) | (nv & writemask & stencil_max)
    if sfail:
        return 1
    if dfail:
        return 2
    if depth_test and state[STATE_DEPTH_WRITE]:
        depth[y, x] = z
    return 0


@helper
def write_colour(colour, x, y, s, d, fs, fd, state):
    """Write the source colour s (4,) of a passing fragment at (x, y), blended if the state's codes
    (STATE_*) ask, through their colour mask; d, fs, fd are (4,) int64 scratch. s is used up (it ends
    holding the blended colour). The stored colour is read only to blend."""
    if state[STATE_BLEND]:
        for c in range(4):
            d[c] = colour[y, x, c]
        for which in range(2):
            code = state[STATE_BLEND_SRC] if which == 0 else state[STATE_BLEND_DST]
            f = fs if which == 0 else fd
            for c in range(4):
                if code == 0:
                    v = 0
                elif code == 1:
                    v = 255
                elif code == 2:
                    v = s[c]
                elif code == 3:
                    v = 255 - s[c]
                elif code == 4:
                    v = d[c]
                elif code == 5:
                    v = 255 - d[c]
                elif code == 6:
                    v = s[3]
                elif code == 7:
                    v = 255 - s[3]
                elif code == 8:
                    v = d[3]
                elif code == 9:
                    v = 255 - d[3]
                else:  # src_alpha_saturate: (f, f, f, 1) with f = min(As, 1 - Ad)
                    v = 255 if c == 3 else min(s[3], 255 - d[3])
                f[c] = v
        for c in range(4):
            # (s Fs + d Fd) / 255, rounded to nearest (no ties: 255 is odd), clamped to 255.
            v = (s[c] * fs[c] + d[c] * fd[c] + 127) // 255
            s[c] = v if v < 255 else 255
    for c in range(4):
        if state[STATE_COLOUR_MASK + c]:
            colour[y, x, c] = s[c]


@kernel
def depth_stencil_kernel(xs, ys, zs, depth, stencil, codes, result):
    """Tests every fragment in order under the state's codes; result[i] = 0 passed, 1 stencil failed,
    2 depth failed."""
    state = fixed_tuple(codes, STATE_CODES)
    depth, stencil = borrow(depth), borrow(stencil)
    for i in range(xs.shape[0]):
        result[i] = test_fragment(xs[i], ys[i], zs[i], depth, stencil, state)


@kernel
def colour_kernel(xs, ys, rgba, passed, colour, codes):
    """Writes the colour of every passing fragment in order, blended if the state's codes ask, through
    their mask."""
    state = fixed_tuple(codes, STATE_CODES)
    colour = borrow(colour)
    s = np.zeros(4, np.int64)
    d = np.zeros(4, np.int64)
    fs = np.zeros(4, np.int64)
    fd = np.zeros(4, np.int64)
    for i in range(xs.shape[0]):
        if passed[i]:
            for c in range(4):
                s[c] = rgba[i, c]
            write_colour(colour, xs[i], ys[i], s, d, fs, fd, state)


COUNTERS = tuple(f.name for f in dataclasses.fields(ImageEngineWork))


def add_counts(works: list[ImageEngineWork], counts: np.ndarray) -> None:
    """Add an (engines, COUNTERS) array of counts into the engines' work records."""
    for work, row in zip(works, counts.tolist()):
        for key, v in zip(COUNTERS, row):
            setattr(work, key, getattr(work, key) + v)


def process(xs, ys, zs, rgba, state: FragmentState, framebuffer, draw_buffers: tuple[str, ...],
            engine: np.ndarray, counts: np.ndarray) -> FragmentOutcomes:
    """Run the fragments of one draw call through the image engines into the framebuffer; the work
    is added to counts, an (engines, COUNTERS) int64 array (add_counts puts it into work records: the
    caller does that once per frame, not once per draw call)."""
    result = np.zeros(xs.shape[0], np.int8)
    codes = state_codes(state, framebuffer.cfg.stencil_bits)
    # contiguous arrays whatever the caller's views: one compiled signature of each kernel, not one per layout
    xs, ys, zs, rgba = (np.ascontiguousarray(a) for a in (xs, ys, zs, rgba))
    depth_stencil_kernel(xs, ys, zs, *tested_buffers(state, framebuffer), codes, result)
    passed = result == 0
    if any(state.colour_mask):
        for name in draw_buffers:
            colour_kernel(xs, ys, rgba, passed, framebuffer.colour[name], codes)
    n_eng = counts.shape[0]
    table = np.bincount(engine * 3 + result, minlength=3 * n_eng).reshape(n_eng, 3)
    return account(table, result, state, len(draw_buffers), framebuffer, counts)


def account(table: np.ndarray, result: np.ndarray, state: FragmentState, n_targets: int, framebuffer,
            counts: np.ndarray) -> FragmentOutcomes:
    """The work and traffic of one draw call's fragments from table, the (engines, 3) count of their
    (engine, outcome) pairs: the outcome (0 passed, 1 stencil failed, 2 depth failed) decides every
    counter, as the stencil ops are fixed for the draw call. Adds to counts; result is each fragment's
    outcome, for the timing model."""
    matrix, accesses, blends = _outcome_tables(state, n_targets)
    moved = np.empty((len(MEMORIES), 2), np.int64)
    _account_kernel(np.ascontiguousarray(table, np.int64), matrix, counts, accesses,
                    _access_sizes(framebuffer.depth_bytes), moved)
    framebuffer.traffic.add(moved)
    return FragmentOutcomes(result=result, accesses=accesses, blends=blends)


@kernel
def _account_kernel(table, matrix, counts, accesses, sizes, moved):
    """counts += table @ matrix (each engine's counters from its fragments of each outcome) and moved
    (memories, 2) = the bytes read and written: each memory's access size (sizes) times its accesses
    by one fragment of each outcome (accesses, outcome_accesses) times the draw call's fragments of
    that outcome. One call: the numpy and dictionary steps it replaces cost a draw call some 20 us.
    Headroom: counts of fragments (below 2**40 in any run) times counters and sizes below 2**8."""
    E, C = counts.shape
    per_outcome = np.zeros(3, np.int64)
    for e in range(E):
        for c in range(C):
            counts[e, c] += table[e, 0] * matrix[0, c] + table[e, 1] * matrix[1, c] + table[e, 2] * matrix[2, c]
        for o in range(3):
            per_outcome[o] += table[e, o]
    for m in range(moved.shape[0]):
        for d in range(2):
            moved[m, d] = sizes[m] * (per_outcome[0] * accesses[0, m, d] + per_outcome[1] * accesses[1, m, d]
                                      + per_outcome[2] * accesses[2, m, d])


@functools.lru_cache(maxsize=8)
def _access_sizes(depth_bytes: int) -> np.ndarray:
    """The bytes of one access of each memory (records.MEMORIES) by a fragment: a colour, a z (depth_bytes),
    a stencil value (_ACCESS_BYTES); 0 for those a fragment's tests and writes do not touch."""
    sizes = np.zeros(len(MEMORIES), np.int64)
    for memory, _, size in _ACCESS_BYTES.values():
        sizes[MEMORIES.index(memory)] = depth_bytes if size == "depth" else size
    return sizes


@functools.lru_cache(maxsize=64)
def _outcome_tables(state: FragmentState, n_targets: int) -> tuple[np.ndarray, ...]:
    """outcome_work as a (3, COUNTERS) matrix, with outcome_accesses and the blends per outcome: cached
    per state (a frame has a handful), so the arrays are shared: read them only."""
    per_outcome = outcome_work(state, n_targets)
    return (np.ascontiguousarray(np.stack([per_outcome[key] for key in COUNTERS], axis=1)),
            outcome_accesses(per_outcome), per_outcome["blended"])


# Which counter is a memory access, and its memory, direction and bytes ("depth": framebuffer.depth_bytes).
_ACCESS_BYTES = {"blended": ("colour", "read", 4), "colour_writes": ("colour", "write", 4),
                 "depth_reads": ("depth", "read", "depth"), "depth_writes": ("depth", "write", "depth"),
                 "stencil_reads": ("stencil", "read", 1), "stencil_writes": ("stencil", "write", 1)}


def outcome_work(state: FragmentState, n_targets: int) -> dict[str, np.ndarray]:
    """Per counter of ImageEngineWork, what one fragment of each outcome (passed, stencil failed, depth
    failed) adds to it under this state: the one table behind the work records, the traffic and the
    image engines' timing."""
    one = lambda *v: np.array(v, np.int64)  # noqa: E731 - (passed, stencil failed, depth failed)
    none = one(0, 0, 0)
    targets = n_targets if any(state.colour_mask) else 0
    ops = [STENCIL_OP_CODE[o] for o in state.stencil_ops]
    work = {"fragments": one(1, 1, 1), "passed": one(1, 0, 0), "stencil_fail": one(0, 1, 0),
            "depth_fail": one(0, 0, 1)}
    work["blended"] = one(targets, 0, 0) if state.blend else none
    work["colour_writes"] = one(targets, 0, 0)
    work["depth_reads"] = one(1, 0, 1) if state.depth_test else none
    work["depth_writes"] = one(1, 0, 0) if state.depth_test and state.depth_write else none
    work["stencil_reads"] = one(1, 1, 1) if state.stencil_test else none
    # stencil ops are (fail, zfail, zpass); outcomes are (passed, stencil failed, depth failed)
    work["stencil_writes"] = (one(ops[2] != 0, ops[0] != 0, ops[1] != 0) if state.stencil_test else none)
    return work


def outcome_accesses(per_outcome: dict[str, np.ndarray]) -> np.ndarray:
    """Memory accesses of one fragment of each outcome: (3 outcomes, records.MEMORIES, 2) int64, the
    reads and the writes of each buffer's value for its pixel."""
    out = np.zeros((3, len(MEMORIES), 2), np.int64)
    for key, (memory, direction, _) in _ACCESS_BYTES.items():
        out[:, MEMORIES.index(memory), 0 if direction == "read" else 1] += per_outcome[key]
    return out


@dataclass
class FragmentOutcomes:
    """What the image engines did with each fragment of a draw call, for the timing model."""

    result: np.ndarray  # (nf,) int8: 0 passed, 1 stencil failed, 2 depth failed (a batch of calls of k
    # fragment states: 3 j + outcome for its call's state, the j-th: fragment_path.prepare_runs)
    accesses: np.ndarray  # (3 k, memories, 2) reads and writes of each memory by one fragment of each code
    blends: np.ndarray  # (3 k,) blended colour writes of one fragment of each code
    # raster.samples > 1: (nf, 3) int8, each fragment's covered samples of each outcome (each sample's
    # tests and writes are one fragment's, by its outcome); None for point sampling
    per_sample: np.ndarray | None = None
    # a textured draw call: (nf,) int64, each fragment's texel reads (texture.sample_*), which its
    # tests and writes do not change (a texel is read whatever the fragment's outcome); None untextured
    texels: np.ndarray | None = None
