"""Differential tests: archsim against Mesa 22.3.6 (OSMesa, llvmpipe and softpipe), via tests/mesa_oracle.py.

Every test here skips, with the reason mesa_available() gives, when libosmesa6 or PyOpenGL is missing.

What llvmpipe does (Mesa 22.3.6, x86-64, as Debian's libosmesa6 22.3.6-1+deb12u2 ships it)
-------------------------------------------------------------------------------------------
Found by reading src/gallium/drivers/llvmpipe/lp_setup_tri.c and lp_rast.h (the Debian source package,
mesa_22.3.6.orig.tar.gz) and src/mesa/state_tracker/st_atom_rasterizer.c, and confirmed by experiment
(test_llvmpipe_coverage_rule below reproduces llvmpipe's coverage of random float triangles EXACTLY with a
15-line integer model; so did 800 triangles while this module was written):

- Subpixel precision: 8 bits. lp_rast.h: FIXED_ORDER 8, FIXED_ONE 256. calc_fixed_position()
  (lp_setup_tri.c) computes (x - pixel_offset) * 256 in float32 SSE (_mm_sub_ps, _mm_mul_ps) and
  converts with _mm_cvtps_epi32, i.e. round to nearest, ties to even. pixel_offset is 0.5
  (st_atom_rasterizer.c sets half_pixel_center = 1; lp_setup.c: pixel_offset = 0.5), so samples sit
  at pixel centres, as in archsim.
- Tie rule: a sample exactly on an edge belongs to the triangle when the edge is a LEFT edge (its
  inward normal points to +x), or a HORIZONTAL edge with the triangle ABOVE it (a bottom edge), in
  OpenGL window coordinates (y up, origin bottom-left). In archsim's notation (counter-clockwise
  corners, A = y_i - y_{i+1}, B = x_{i+1} - x_i): owned iff A > 0, or A == 0 and B > 0 -- the sample
  nudged by (+eps, +eps**2). Source: lp_setup_tri.c adds 1 to the edge constant (making the test
  strict) when dcdx < 0 for both fill conventions, and for dcdx == 0 according to
  setup->bottom_edge_rule; st_atom_rasterizer.c sets bottom_edge_rule = 1 when the framebuffer is
  Y_0_TOP, which an OSMesa (window-system) framebuffer is (framebuffer.c: FlipY = true), so the
  y-down "bottom-left" convention in memory is "left edges, then bottom edges" on the y-up window.
  Experiment (16x16 window): a vertical edge at x = 4.5 covers column 4 when it is the triangle's
  left edge and column 10 is not covered by a right edge at x = 10.5; a horizontal edge at y = 4.5
  covers row 4 when the triangle is above it, a top edge at y = 10.5 does not cover row 10; a
  diagonal through pixel centres belongs to the triangle below-right of it, not above-left.
- archsim's "left-bottom" tie rule is llvmpipe's, and configs/gl-mesa.toml (8 subpixel bits,
  left-bottom, horizontal spans, the gl-mesa accumulation preset) covers exactly llvmpipe's pixels:
  the tests below require it for random float triangles, strips and fans (each pixel written once).
  archsim's other rules differ: "top-left" (A > 0, or A == 0 and B < 0) agrees on
  every edge but horizontal ones (it gives samples on a horizontal edge to the triangle BELOW);
  "bottom-left" (B > 0, or B == 0 and A > 0, the VGX config's) decides by y first and so also differs on
  slanted edges through sample points. Coverage does not depend on span_direction (both directions
  evaluate the same exact edge functions).
- softpipe differs from llvmpipe: it does not snap to a subpixel grid (sp_setup.c is a float
  scanline rasterizer) and, measured, gives samples on RIGHT and TOP edges to the triangle (the
  mirror image of llvmpipe's rule): on the 1/16 grid its coverage matches the rule
  "A < 0, or A == 0 and B < 0" exactly; with float vertices about 3% of triangles differ from any
  8-bit-snapped model. The accumulation buffer is identical in both (core Mesa code).

Measured (seeded, 300 random triangles in a 64x64 window, radius 1..20 px, vertices float32; differing
pixels over the union of covered pixels; when written, 2026-12-13):

    config                                          float vertices        vertices on 1/16 grid
    vgx (vertical, bottom-left, 3 bits)             225/12346 = 1.82 %    241/12825 = 1.88 %
    horizontal, top-left, 4 bits                    121/12285 = 0.98 %    0/12699 (see below)
    (the same configs against softpipe)             1.85 % / 1.01 %       1.93 % / 0.12 %
    configs/gl-mesa.toml (horizontal, left-bottom,  0 of 12227            0 of 12222
      8 bits: llvmpipe's rules)                     (seeds 2, 3: 0 of 12973, 0 of 13739)

  On the 1/16 grid the "horizontal, top-left, 4 bits" config differs from llvmpipe only on horizontal
  edges through sample rows (y = k + 1/2), which random triangles rarely have;
  test_grid_coverage_matches_llvmpipe_but_for_horizontal_ties forces them and checks that the
  difference is exactly archsim's tie rule.

Gouraud colour and z (1000 random smooth triangles in 64x64, vertices on the 1/16 grid, random RGBA, z
in (-1, 1) under ortho(0, 64, 0, 64, -1, 1), horizontal/top-left/4 bits so that coverage is identical:
0 of 86812 covered pixels differ): colour differs by at most 1 (of 255) per component (16.9 % of
components differ by 1), z by at most 771 LSB of 24 bits (mean 1.08 LSB). The z error is float32's:
llvmpipe sets up the z plane in float32 (dz/dx = (d1 dy2 - d2 dy1) / area2 cancels on slivers) while
archsim's setup is exact, so the error scales with kappa = (|d1 dy2| + |d2 dy1| + |d2 dx1| + |d1 dx2|) /
area2 * extent (z in [0, 1], pixels; z_condition below): measured |dz| <= 8.9 (1 + kappa) LSB.
softpipe: colour <= 1 too, z <= 562 LSB. With the vgx config (3 bits, vertical spans) colours differ by
up to 50 and z by up to 2.9e6 LSB, and 1.2 % of the covered pixels differ: 3-bit snapping moves the
vertices, so the planes differ.

With configs/gl-mesa.toml (8 subpixel bits, the corner colours carried with 12 bits below the 8-bit
LSB: geometry.colour_frac_bits), 200 random smooth triangles with float vertices that clip differ on
1.14 % of covered pixels (51.7 % with 8-bit corner colours; by more than 1 only on slivers); inside the window on the 1/256 grid
0.015 % (the rest is each renderer's plane: llvmpipe's from the float vertices, archsim's from the
snapped corners).

Colour under a PERSPECTIVE projection is not compared: Mesa interpolates colours perspective-correctly,
archsim (like the VGX) linearly in window space; a 30-triangle scene at z_eye -2.5..-3.5 gives
differences of 2..7 on many interior pixels.

Bounds asserted below (with the reason): accumulation: every byte equal (archsim's gl-mesa preset is
Mesa's float32 code step for step). Coverage, matched config: identical on the 1/16 grid except the
horizontal tie (4-bit snapping is exact there, and the rules agree on every other edge); <= 1.5 % of
pixels for float vertices (4 vs 8 subpixel bits; measured 0.98 %); vgx config <= 3 % (measured
1.82 %). Colour <= 1 (both round nearly the same plane value to 8 bits, one in fixed point, one in
float). z <= 32 (1 + kappa) LSB (Z_TOLERANCE: 3.6 times the worst measured 8.9).
"""

from __future__ import annotations

from pathlib import Path

from fractions import Fraction

import numpy as np
import pytest
from hypothesis import assume, example, given, settings
from hypothesis import strategies as st

import mesa_oracle as mo
from archsim.core.config import load_config
from archsim.core.trace import Command, Trace


def f32(lo, hi):
    """float32 values in [lo, hi] (bounds rounded to float32)."""
    return st.floats(float(np.float32(lo)), float(np.float32(hi)), width=32)


ROOT = Path(__file__).resolve().parent.parent
VGX = ROOT / "configs" / "vgx.toml"

_OK, _WHY = mo.mesa_available("llvmpipe")
pytestmark = pytest.mark.skipif(not _OK, reason=f"Mesa oracle unavailable: {_WHY}")


def needs(driver):
    ok, why = mo.mesa_available(driver) if _OK else (False, _WHY)
    return pytest.mark.skipif(not ok, reason=f"Mesa oracle ({driver}) unavailable: {why}")


def config(*overrides):
    return load_config(VGX, list(overrides) + ["framebuffer.double_buffered=false"])


MATCHED = ("raster.span_direction=horizontal", "raster.tie_rule=top-left", "geometry.subpixel_bits=4")

# ------------------------------------------------------------------------------------ accumulation

AW, AH = 16, 4
PROBE = 32767.0 / 255.0  # a RETURN scale that shows the raw accumulation value of small sums
RETURN_SCALES = [1.0, 0.5, 0.3, 1 / 3, 1.5, 2.0, 4.0, 1 / 255, 255.0, 0.999, 1.001, -1.0, PROBE, 0.0]
WEIGHTS = [1.0, 0.5, 1 / 3, 1 / 7, 1 / 16, 1 / 23, 1 / 64, 1 / 255, 1 / 256, -1.0, -0.3, -1 / 3, 2.0, 3.7]


def image(seed: int) -> np.ndarray:
    if seed == 0:
        return np.full((AH, AW, 4), 255, np.uint8)  # white: overflow
    if seed == 1:
        return np.arange(AH * AW * 4, dtype=np.int64).reshape(AH, AW, 4).astype(np.uint8) * 3 + 1
    return np.random.default_rng(seed).integers(0, 256, (AH, AW, 4), dtype=np.uint8)


value = st.one_of(st.sampled_from(WEIGHTS), f32(-1.5, 1.5))
accum_op = st.one_of(
    st.tuples(st.just("draw"), st.integers(0, 20)),
    st.tuples(st.just("passes"), st.integers(1, 40), st.integers(0, 20)),  # N x (draw, accumulate 1/N)
    st.tuples(st.sampled_from(["accumulate", "load", "clear_accumulate"]), value),
    st.tuples(st.just("add"), f32(-1.1, 1.1)),
    st.tuples(st.just("mult"), st.one_of(f32(-3.0, 3.0), st.sampled_from([0.0, 70000.0, 1e6]))),
    st.tuples(st.just("clear"), f32(-1.5, 1.5)),
    st.tuples(st.just("return"), st.one_of(st.sampled_from(RETURN_SCALES), f32(-0.5, 4.0))),
    st.tuples(st.just("scissor"), st.integers(0, AW - 1), st.integers(0, AH - 1), st.integers(0, AW),
              st.integers(0, AH)),
    st.tuples(st.just("noscissor")),
)


def accum_trace(first_image: int, clear: tuple, ops) -> Trace:
    cmds = [["draw_pixels", 0, 0, image(first_image)], ["clear_accum", *clear], ["clear", ["accum"]]]
    for op in ops:
        kind = op[0]
        if kind == "draw":
            cmds.append(["draw_pixels", 0, 0, image(op[1])])
        elif kind == "passes":
            n = op[1]
            for k in range(n):
                cmds += [["draw_pixels", 0, 0, image(op[2] + k)], ["accum", "accumulate", 1.0 / n]]
        elif kind == "scissor":
            cmds += [["enable", "scissor_test"], ["scissor", *op[1:]]]
        elif kind == "noscissor":
            cmds.append(["disable", "scissor_test"])
        else:
            cmds.append(["accum", kind, float(op[1])])
            if kind == "return":
                cmds.append(["swap"])
    cmds += [["disable", "scissor_test"], ["accum", "return", 1.0], ["swap"], ["accum", "return", PROBE], ["swap"]]
    return mo.make_trace((AW, AH), cmds)


GL_MESA = config("accum.preset=gl-mesa")


def assert_same_frames(trace, cfg, driver="llvmpipe"):
    ours = mo.render_with_archsim(cfg, trace)
    mesa = mo.render_with_mesa(trace, driver)
    assert len(ours) == len(mesa)
    for k, (a, m) in enumerate(zip(ours, mesa)):
        if not np.array_equal(a, m):
            bad = np.argwhere(a != m)[0]
            raise AssertionError(f"frame {k}: {int(np.count_nonzero(a != m))} bytes differ; first at (y, x, c) = "
                                 f"{tuple(bad)}: archsim {a[tuple(bad)]}, Mesa {m[tuple(bad)]}")


@settings(max_examples=150)
@given(first=st.integers(0, 20), clear=st.tuples(*[f32(-1.2, 1.2)] * 4),
       ops=st.lists(accum_op, min_size=1, max_size=10))
def test_accumulation_sequences_bit_exact(first, clear, ops):
    assert_same_frames(accum_trace(first, clear, ops), GL_MESA)


@pytest.mark.parametrize("n", [1, 2, 3, 7, 16, 64, 100, 256])
def test_n_passes_of_weight_one_over_n_bit_exact(n):
    ops = [("passes", n, 2), ("return", 1.0), ("mult", 0.5), ("return", 2.0), ("accumulate", -1.0 / n),
           ("return", 1.0)]
    assert_same_frames(accum_trace(1, (0.0, 0.0, 0.0, 0.0), ops), GL_MESA)


@pytest.mark.parametrize("n", [1, 2, 3, 4])
def test_overflow_of_white_bit_exact(n):
    ops = [("draw", 0)] + [("accumulate", 1.0)] * n + [("return", 1.0 / n), ("return", 0.5), ("add", 0.9),
                                                        ("add", 0.9), ("return", 1.0), ("mult", 1e6), ("return", -1.0)]
    assert_same_frames(accum_trace(0, (0.0, 0.0, 0.0, 0.0), ops), GL_MESA)


@needs("softpipe")
def test_softpipe_accumulation_equals_llvmpipe():
    ops = [("passes", 5, 3), ("return", 1.7), ("load", -0.3), ("mult", 2.5), ("return", -1.0), ("clear", 0.4),
           ("return", 1.0)]
    trace = accum_trace(4, (0.1, -0.2, 0.3, 0.9), ops)
    for a, b in zip(mo.render_with_mesa(trace, "llvmpipe"), mo.render_with_mesa(trace, "softpipe")):
        assert np.array_equal(a, b)


# ------------------------------------------------------------------------------------ raster coverage

W = H = 64


def coverage_trace(tris, smooth=None) -> Trace:
    """One frame per triangle: clear, the flat white triangle (pixel coordinates), swap."""
    cmds = [["matrix_mode", "projection"], ["ortho", 0, W, 0, H, -1, 1], ["matrix_mode", "modelview"],
            ["shade_model", "flat"]]
    for t in tris:
        cmds += [["clear", ["color"]], ["begin", "triangles"], *[["vertex", float(x), float(y)] for x, y in t],
                 ["end"], ["swap"]]
    return mo.make_trace((W, H), cmds)


def covered(frames) -> np.ndarray:
    return np.array(frames)[..., 0] > 0


RULES = {  # owned iff ...; counter-clockwise corners, A = y_i - y_{i+1}, B = x_{i+1} - x_i
    "left-bottom": lambda A, B: A > 0 or (A == 0 and B > 0),  # llvmpipe
    "top-left": lambda A, B: A > 0 or (A == 0 and B < 0),  # archsim
    "bottom-left": lambda A, B: B > 0 or (B == 0 and A > 0),  # archsim
    "right-top": lambda A, B: A < 0 or (A == 0 and B < 0),  # softpipe, on a grid
}


def model_coverage(tri, bits: int, rule: str, snap: str, near: list | None = None) -> np.ndarray:
    """Point-sampled coverage of one triangle, exact in integers. near: if a list, the mask of samples
    strictly off but within one subpixel unit (1/2**bits pixel) of an edge is appended to it.

    snap="llvmpipe": X = rne((x - 0.5f) * 2**bits) in float32, samples at px * 2**bits (lp_setup_tri.c);
    snap="archsim": X = rne(x * 2**bits) (geometry_engine.to_window), samples at px * 2**bits + 2**bits / 2."""
    t = np.asarray(tri, np.float32)
    s = 1 << bits
    if snap == "llvmpipe":
        X, Y = (np.rint((t[:, k] - np.float32(0.5)) * np.float32(s)).astype(np.int64) for k in (0, 1))
        off = 0
    else:
        X, Y = (np.rint(t[:, k].astype(np.float64) * s).astype(np.int64) for k in (0, 1))
        off = s // 2
    area = (X[1] - X[0]) * (Y[2] - Y[0]) - (X[2] - X[0]) * (Y[1] - Y[0])
    if area == 0:
        if near is not None:
            near.append(np.zeros((H, W), bool))
        return np.zeros((H, W), bool)
    if area < 0:
        X, Y = X[[0, 2, 1]], Y[[0, 2, 1]]
    py, px = np.mgrid[0:H, 0:W]
    sx, sy = px * s + off, py * s + off
    cov = np.ones((H, W), bool)
    close = np.zeros((H, W), bool)
    for i in range(3):
        j = (i + 1) % 3
        A, B = int(Y[i] - Y[j]), int(X[j] - X[i])
        e = A * (sx - X[i]) + B * (sy - Y[i])
        cov &= (e >= 0) if RULES[rule](A, B) else (e > 0)
        close |= (e != 0) & (e * e < A * A + B * B)  # |distance| < 1 subpixel unit, not on the edge
    if near is not None:
        near.append(close)
    return cov


def random_triangles(rng, n, grid=None):
    out = []
    for _ in range(n):
        c, r = rng.uniform(4, W - 4, 2), rng.uniform(1, 20)
        t = np.clip(c + rng.uniform(-r, r, (3, 2)), 0.0, W).astype(np.float32).astype(np.float64)
        out.append(np.round(t * grid) / grid if grid else t)
    return out


coord = f32(0.0, W)
triangle = st.tuples(*[st.tuples(coord, coord)] * 3)
grid_coord = st.integers(0, W * 16).map(lambda v: v / 16)
grid_triangle = st.tuples(*[st.tuples(grid_coord, grid_coord)] * 3)


@settings(max_examples=60)
@given(tris=st.lists(triangle, min_size=1, max_size=12))
def test_llvmpipe_coverage_rule(tris):
    """The findings above, as a test: llvmpipe == 8 subpixel bits, left-then-bottom tie rule, at every
    sample exactly on an edge and every sample at least one subpixel unit off it. Closer than that
    (but not on it) llvmpipe's own edge arithmetic may decide otherwise for large triangles: found by
    hypothesis on 2026-12-13, the triangle (0, 0), (12, 3.9277327), (64, 39.652344) in a 64-pixel
    window, whose edge passes 0.11 subpixel units (1/2300 pixel) inside the sample (56, 34), which
    llvmpipe leaves out. Exact integer edges (archsim's) include it."""
    got = covered(mo.render_with_mesa(coverage_trace(tris)))
    for k, t in enumerate(tris):
        near = []
        want = model_coverage(t, 8, "left-bottom", "llvmpipe", near)
        assert np.array_equal(got[k] & ~near[0], want & ~near[0]), t


def test_llvmpipe_differs_within_a_subpixel_unit_of_a_long_edge():
    """The counterexample above, pinned: the one sample llvmpipe and the exact rule on a window
    transform of multiply, then add disagree on. The cause is the window transform, not the edge
    arithmetic: with llvmpipe's own (geometry.window_transform = "llvmpipe", configs/gl-mesa.toml:
    1 / w, a fused multiply-add, y snapped measured down from the top) archsim covers exactly
    llvmpipe's samples there."""
    t = ((0.0, 0.0), (12.0, 3.9277327060699463), (64.0, 39.65234375))
    got = covered(mo.render_with_mesa(coverage_trace([t])))[0]
    near = []
    want = model_coverage(t, 8, "left-bottom", "llvmpipe", near)
    assert [tuple(p) for p in np.argwhere(got != want)] == [(34, 56)] and near[0][34, 56]
    plain = load_config(ROOT / "configs" / "gl-mesa.toml", ["geometry.window_transform=multiply-add", "raster.interpolation=fixed",
                                                                "raster.perspective_correct=false"])
    assert covered(mo.render_with_archsim(plain, coverage_trace([t])))[0][34, 56]  # as the exact rule
    assert np.array_equal(covered(mo.render_with_archsim(GL_MESA_CONFIG, coverage_trace([t])))[0], got)


@settings(max_examples=30)
@given(tris=st.lists(triangle, min_size=1, max_size=12))
def test_archsim_coverage_model(tris):
    """The same integer model reproduces archsim (so the two differ exactly by bits and tie rule)."""
    for cfg, bits, rule in ((config(*MATCHED), 4, "top-left"), (config(), 3, "bottom-left")):
        got = covered(mo.render_with_archsim(cfg, coverage_trace(tris)))
        for k, t in enumerate(tris):
            assert np.array_equal(got[k], model_coverage(t, bits, rule, "archsim")), t


def difference(cfg, tris, driver="llvmpipe"):
    trace = coverage_trace(tris)
    a, m = covered(mo.render_with_archsim(cfg, trace)), covered(mo.render_with_mesa(trace, driver))
    return int(np.count_nonzero(a ^ m)), int(np.count_nonzero(a | m))


@pytest.mark.parametrize("name, overrides, bound", [
    ("vgx", (), 0.03),  # measured 1.82 %: 3 vs 8 subpixel bits, and the y-first tie rule
    ("matched", MATCHED, 0.015),  # measured 0.98 %: 4 vs 8 subpixel bits (ties hardly occur off-grid)
])
def test_coverage_difference_is_bounded(name, overrides, bound):
    diff, union = difference(config(*overrides), random_triangles(np.random.default_rng(1), 300))
    assert 0 < diff <= bound * union, (name, diff, union)


def has_horizontal_tie(t) -> bool:
    """An edge of the triangle lies on a sample row y = k + 1/2."""
    return any(t[i][1] == t[(i + 1) % 3][1] and (t[i][1] * 2) % 2 == 1 for i in range(3))


@settings(max_examples=60)
@given(tris=st.lists(grid_triangle, min_size=1, max_size=12),
       flat=st.lists(st.tuples(grid_coord, st.integers(0, H - 1), grid_coord, grid_coord, grid_coord), max_size=4))
def test_grid_coverage_matches_llvmpipe_but_for_horizontal_ties(tris, flat):
    """Vertices on the 1/16 grid: 4-bit snapping is exact, so the matched config covers exactly llvmpipe's
    samples except those on a horizontal edge, which archsim's top-left rule gives to the triangle below.
    `flat` adds triangles with a horizontal edge through the sample row y = k + 1/2."""
    tris = list(tris) + [((x0, k + 0.5), (x1, k + 0.5), (x2, y2)) for x0, k, x1, x2, y2 in flat]
    trace = coverage_trace(tris)
    a, m = covered(mo.render_with_archsim(config(*MATCHED), trace)), covered(mo.render_with_mesa(trace))
    for k, t in enumerate(tris):
        assert np.array_equal(a[k], model_coverage(t, 8, "top-left", "llvmpipe")), t
        if not has_horizontal_tie(t):
            assert np.array_equal(a[k], m[k]), t
        else:
            rows = {int(t[i][1]) for i in range(3) if t[i][1] == t[(i + 1) % 3][1]}
            assert set(np.flatnonzero((a[k] ^ m[k]).any(axis=1))) <= rows, t


@needs("softpipe")
def test_softpipe_rule_on_the_grid_and_its_difference():
    tris = random_triangles(np.random.default_rng(3), 150, grid=16)
    got = covered(mo.render_with_mesa(coverage_trace(tris), "softpipe"))
    for k, t in enumerate(tris):
        assert np.array_equal(got[k], model_coverage(t, 8, "right-top", "llvmpipe")), t
    diff, union = difference(config(*MATCHED), random_triangles(np.random.default_rng(1), 300), "softpipe")
    assert diff <= 0.015 * union


# ------------------------------------------------------------------------------- Gouraud colour and z


def gouraud_trace(tris) -> Trace:
    cmds = [["matrix_mode", "projection"], ["ortho", 0, W, 0, H, -1, 1], ["matrix_mode", "modelview"],
            ["shade_model", "smooth"], ["enable", "depth_test"], ["depth_func", "always"]]
    for t, c, z in tris:
        cmds += [["clear", ["color", "depth"]], ["begin", "triangles"]]
        for k in range(3):
            cmds += [["color", *map(float, c[k])], ["vertex", float(t[k][0]), float(t[k][1]), float(z[k])]]
        cmds += [["end"], ["swap"]]
    return mo.make_trace((W, H), cmds)


ZMAX = (1 << 24) - 1
Z_TOLERANCE = 32  # LSB per unit of (1 + kappa); measured at most 8.9 (see the module docstring)


def z_condition(t, z) -> float:
    """kappa = (|d1 dy2| + |d2 dy1| + |d2 dx1| + |d1 dx2|) / area2 * extent, z in [0, 1], x, y in pixels:
    how much float32 rounding in a plane-equation setup (products rounded to 2**-24 relative, then
    cancelling in dz/dx = (d1 dy2 - d2 dy1) / area2, then times the distance from the start vertex) is
    amplified, in 24-bit LSB. ortho(-1, 1) maps z_obj to window z 1/2 - z/2."""
    x, y = np.array([p[0] for p in t]), np.array([p[1] for p in t])
    zw = 0.5 - 0.5 * np.asarray(z, float)
    a2 = abs((x[1] - x[0]) * (y[2] - y[0]) - (x[2] - x[0]) * (y[1] - y[0]))
    if a2 == 0:
        return 0.0
    d1, d2 = zw[1] - zw[0], zw[2] - zw[0]
    dx1, dy1, dx2, dy2 = x[1] - x[0], y[1] - y[0], x[2] - x[0], y[2] - y[0]
    products = abs(d1 * dy2) + abs(d2 * dy1) + abs(d2 * dx1) + abs(d1 * dx2)
    return products / a2 * max(np.ptp(x), np.ptp(y))


unit = f32(0.0, 1.0)
smooth_triangle = st.tuples(grid_triangle, st.tuples(*[st.tuples(unit, unit, unit, unit)] * 3),
                            st.tuples(*[f32(-0.99, 0.99)] * 3))


@settings(max_examples=60)
@given(tris=st.lists(smooth_triangle, min_size=1, max_size=12))
def test_gouraud_colour_and_z_within_tolerance(tris):
    trace = gouraud_trace(tris)
    a, az = (np.array(v) for v in mo.render_with_archsim(config(*MATCHED), trace, with_depth=True))
    m, mz = (np.array(v) for v in mo.render_with_mesa(trace, with_depth=True))
    for k, (t, c, z) in enumerate(tris):
        ca, cm = az[k] != ZMAX, mz[k] != ZMAX  # a fragment's z is below 1.0 (z_obj > -0.99)
        if not has_horizontal_tie(t):
            assert np.array_equal(ca, cm), t  # the grid coverage test's claim
        both = ca & cm
        if not both.any():
            continue
        dc = np.abs(a[k].astype(int) - m[k].astype(int))[both]
        assert dc.max() <= 1, (t, c, int(dc.max()))
        dz = np.abs(az[k].astype(np.int64) - mz[k].astype(np.int64))[both]
        assert dz.max() <= Z_TOLERANCE * (1 + z_condition(t, z)), (t, z, int(dz.max()), z_condition(t, z))


# ------------------------------------------------------------------------------------ what cannot run


def test_unknown_command_is_refused_with_its_name_and_line():
    trace = mo.make_trace((8, 8), [["clear", ["color"]], ["swap"]], path="x.jsonl")
    trace = Trace(path="x.jsonl", window=(8, 8), commands=trace.commands[:1] + [Command("fog", {"mode": "linear"}, 3)]
                  + trace.commands[1:])
    with pytest.raises(mo.MesaAdapterError, match=r"x\.jsonl:3: fog: .*no OpenGL equivalent"):
        mo.render_with_mesa(trace)


def test_trace_needing_two_colour_buffers_is_refused():
    """archsim (double-buffered) runs this; OSMesa has one colour buffer, so the adapter must refuse it."""
    cmds = [["clear", ["color"]], ["draw_buffer", "front"], ["clear", ["color"]], ["draw_buffer", "back"],
            ["swap"]]
    trace = mo.make_trace((8, 8), cmds, path="two.jsonl")
    mo.render_with_archsim(load_config(VGX), trace)  # archsim can
    with pytest.raises(mo.MesaAdapterError, match=r"two\.jsonl:5: draw_buffer: back: .*both the front and the back"):
        mo.render_with_mesa(trace)


def test_gl_error_names_the_command():
    trace = mo.make_trace((8, 8), [["pop_matrix"], ["swap"]], path="pop.jsonl")
    with pytest.raises(mo.MesaAdapterError, match=r"pop\.jsonl:2: pop_matrix: Mesa"):
        mo.render_with_mesa(trace)


def _scene(projection, lit: bool) -> Trace:
    rng = np.random.default_rng(5)
    n = 40
    verts = np.c_[rng.uniform(-1, 1, (n, 2)), rng.uniform(-3.5, -2.5, n)]
    normals = rng.normal(size=(n, 3))
    normals /= np.linalg.norm(normals, axis=1, keepdims=True)
    idx = rng.integers(0, n, 3 * 30)
    light = [["enable", "lighting"], ["enable", "light0"], ["enable", "normalize"],
             ["light", 0, "position", [1.0, 1.0, 1.0, 0.0]],
             ["material", "front_and_back", "diffuse", [0.8, 0.6, 0.2, 1.0]], ["light_model", "two_side", [1.0]]]
    cmds = [["viewport", 0, 0, W, H], ["matrix_mode", "projection"], projection, ["matrix_mode", "modelview"],
            *(light if lit else []), ["enable", "depth_test"], ["clear", ["color", "depth"]],
            ["draw_elements", "triangles", idx, {"vertex": verts, "normal": normals}], ["swap"]]
    return mo.make_trace((W, H), cmds)


@pytest.mark.parametrize("projection", [
    ["subpixmap", -0.5, 0.5, -0.5, 0.5, 1.0, 10.0, 0.25, -0.125],
    ["genwindow", -0.5, 0.5, -0.5, 0.5, 1.0, 10.0, 0.25, -0.125, 0.05, -0.03, 3.0],
    ["frustum", -0.5, 0.5, -0.5, 0.5, 1.0, 10.0],
])
def test_paper_matrices_cover_the_same_pixels(projection):
    """window/subpixmap/genwindow go to Mesa as archsim's own float32 matrices; unlit white triangles with
    float vertices then differ only by 4 vs 8 subpixel bits (measured: 4 or 5 of 4096 pixels)."""
    trace = _scene(projection, lit=False)
    a, m = mo.render_with_archsim(config(*MATCHED), trace)[0], mo.render_with_mesa(trace)[0]
    assert (a > 0).any()
    assert np.count_nonzero((a != m).any(axis=2)) <= 0.005 * W * H


def test_lit_scene_agrees_within_one():
    """Two-sided lighting of directional light 0 under an orthographic projection (float32 in both, in
    different orders): measured 12 % of pixels differ, by 1 (edges excepted: 4 vs 8 subpixel bits). Under a
    perspective projection Mesa interpolates colours perspective-correctly while archsim (the VGX)
    interpolates linearly in window space, which gives differences of several units: not tested here."""
    trace = _scene(["ortho", -1.5, 1.5, -1.5, 1.5, 1.0, 10.0], lit=True)
    a = mo.render_with_archsim(config(*MATCHED), trace)[0].astype(int)
    m = mo.render_with_mesa(trace)[0].astype(int)
    d = np.abs(a - m).max(axis=2)
    assert (a > 0).any()
    assert (d <= 1).mean() >= 0.99, (d <= 1).mean()


def test_mesa_available_reports_a_reason():
    ok, why = mo.mesa_available()
    assert ok and why == ""
    info = mo.mesa_info()
    assert "llvmpipe" in info["GL_RENDERER"] and info["bits"]["ACCUM_RED"] == 16 and info["bits"]["DEPTH"] == 24


# ------------------------------------------------------------------- configs/gl-mesa.toml: exact coverage

GL_MESA_CONFIG = load_config(ROOT / "configs" / "gl-mesa.toml")


@settings(max_examples=60)
@given(tris=st.lists(triangle, min_size=1, max_size=12))
def test_gl_mesa_config_covers_exactly_llvmpipes_pixels(tris):
    """8 subpixel bits and the left-bottom rule: archsim's coverage IS llvmpipe's, float vertices too."""
    trace = coverage_trace(tris)
    a, m = covered(mo.render_with_archsim(GL_MESA_CONFIG, trace)), covered(mo.render_with_mesa(trace))
    for k, t in enumerate(tris):
        assert np.array_equal(a[k], m[k]), t


wide_coord = f32(-4.0 * W, 5.0 * W)
wide_triangle = st.tuples(*[st.tuples(wide_coord, wide_coord)] * 3)


@settings(max_examples=40)
@given(tris=st.lists(wide_triangle, min_size=1, max_size=12))
def test_gl_mesa_config_covers_llvmpipes_pixels_with_corners_within_4x_the_window(tris):
    """Corners up to four window widths outside it on every side (so most triangles clip, in float32
    in both renderers): the same pixels (measured: 0 differing of 1.37 million covered, 1,500
    triangles)."""
    trace = coverage_trace(tris)
    a, m = covered(mo.render_with_archsim(GL_MESA_CONFIG, trace)), covered(mo.render_with_mesa(trace))
    for k, t in enumerate(tris):
        assert np.array_equal(a[k], m[k]), t


def exact_inside(tri, px: int, py: int) -> bool | None:
    """Whether pixel (px, py)'s centre lies inside the triangle of float corners tri (pixel units),
    in exact rationals; None when it lies exactly on an edge's line (the tie rule decides)."""
    P = [(Fraction(float(x)), Fraction(float(y))) for x, y in tri]
    sx, sy = Fraction(2 * px + 1, 2), Fraction(2 * py + 1, 2)
    e = [(P[j][0] - P[i][0]) * (sy - P[i][1]) - (P[j][1] - P[i][1]) * (sx - P[i][0]) for i, j in ((0, 1), (1, 2), (2, 0))]
    if any(v == 0 for v in e):
        return None
    return all(v > 0 for v in e) or all(v < 0 for v in e)


far_corner = st.tuples(f32(0.0, W), f32(0.0, W), st.floats(0, 2 * np.pi), st.sampled_from([5e7, 1e12, 9e29]))  # trace numbers stay within 1e30


@settings(max_examples=30)
@given(near=st.tuples(f32(0.0, W), f32(0.0, W)), far=st.lists(far_corner, min_size=2, max_size=2),
       n_far=st.integers(1, 2))
def test_gl_mesa_config_far_corners_where_renderers_differ_archsim_is_exact(near, far, n_far):
    """Corners 5e7, 1e12 or 9e29 pixels away: both renderers clip in float32, and wherever their
    pixels differ the exact rational test of the pixel centre against the unclipped triangle must
    side with archsim (llvmpipe's clipper was seen to lose such corners' edges; on this
    implementation none differed in 400 seeded triangles)."""
    tri = [near]
    for x, y, angle, dist in far[:n_far]:
        tri.append((float(np.float32(x + dist * np.cos(angle))), float(np.float32(y + dist * np.sin(angle)))))
    tri += [(f[0], f[1]) for f in far[n_far:]]
    trace = coverage_trace([tri])
    a, m = covered(mo.render_with_archsim(GL_MESA_CONFIG, trace))[0], covered(mo.render_with_mesa(trace))[0]
    for py, px in np.argwhere(a != m):
        inside = exact_inside(tri, int(px), int(py))
        assert inside is None or inside == a[py, px], (tri, int(px), int(py), bool(a[py, px]))


def test_gl_mesa_config_difference_on_many_triangles_is_zero():
    for grid in (None, 16):
        diff, union = difference(GL_MESA_CONFIG, random_triangles(np.random.default_rng(1), 300, grid))
        assert diff == 0 and union > 10_000, (grid, diff, union)


def additive_trace(primitive, vertex_lists) -> Trace:
    """One frame per primitive; every write adds 1 to red (blend one, one), so a pixel's red is the
    number of times it was written: meshes and fans must write every covered pixel exactly once."""
    cmds = [["matrix_mode", "projection"], ["ortho", 0, W, 0, H, -1, 1], ["matrix_mode", "modelview"],
            ["enable", "blend"], ["blend_func", "one", "one"], ["color", 1 / 255, 0.0, 0.0]]
    for verts in vertex_lists:
        cmds += [["clear", ["color"]], ["begin", primitive], *[["vertex", float(x), float(y)] for x, y in verts],
                 ["end"], ["swap"]]
    return mo.make_trace((W, H), cmds)


def strip(rng):
    """A random zig-zag strip across the window (both windings occur in a strip)."""
    n = int(rng.integers(4, 16))
    xs = np.sort(rng.uniform(2, W - 2, n))
    ys = np.where(np.arange(n) % 2 == 0, rng.uniform(8, 28, n), rng.uniform(36, 56, n))
    return np.stack([xs, ys], 1).astype(np.float32)


def fan(rng):
    """A random closed fan around a centre; jittered angles with every gap below pi, so every triangle
    turns the same way and the fan tiles a star-shaped polygon."""
    n = int(rng.integers(4, 12))
    c = rng.uniform(20, 44, 2)
    ang = (np.arange(n) + rng.uniform(0, 0.8, n)) * (2 * np.pi / n)
    r = rng.uniform(4, 18, n)
    ring = c + np.stack([r * np.cos(ang), r * np.sin(ang)], 1)
    return np.concatenate([[c], ring, ring[:1]]).astype(np.float32)


@pytest.mark.parametrize("primitive, make", [("triangle_strip", strip), ("triangle_fan", fan)])
def test_meshes_and_fans_write_the_same_pixels_the_same_number_of_times(primitive, make):
    rng = np.random.default_rng(7)
    trace = additive_trace(primitive, [make(rng) for _ in range(40)])
    a = np.array(mo.render_with_archsim(GL_MESA_CONFIG, trace))[..., 0]
    m = np.array(mo.render_with_mesa(trace))[..., 0]
    assert np.array_equal(a, m)
    assert a.max() == 1 and a.sum() > 1000  # every covered pixel exactly once, in both


fine_coord = st.integers(0, W * 256).map(lambda v: v / 256)
fine_triangle = st.tuples(*[st.tuples(fine_coord, fine_coord)] * 3)


def _differences(trace):
    """archsim (gl-mesa) against llvmpipe on a trace: per frame, the covered pixels (Mesa's z below
    1.0), and whether coverage, colour and z agree there."""
    a, az = (np.array(v) for v in mo.render_with_archsim(GL_MESA_CONFIG, trace, with_depth=True))
    m, mz = (np.array(v) for v in mo.render_with_mesa(trace, with_depth=True))
    covered = mz != ZMAX
    return covered, np.abs(a.astype(int) - m.astype(int)).max(axis=-1), az.astype(np.int64) - mz, az != ZMAX


@settings(max_examples=40)
@given(tris=st.lists(st.tuples(fine_triangle, st.tuples(*[st.tuples(unit, unit, unit, unit)] * 3),
                               st.tuples(*[f32(-0.99, 0.99)] * 3)), min_size=1, max_size=12))
def test_gl_mesa_config_gouraud_colour_and_z_are_llvmpipes_inside_the_window(tris):
    """Triangles inside the window (on the 1/256 grid, so nothing clips): with
    raster.interpolation = "llvmpipe" archsim sets up llvmpipe's float32 planes from the same float
    window coordinates, in its corner order, and evaluates them as it does (fused multiply-adds at
    the pixel centre, float32 to 8 bits and to 24-bit z by round-half-even), so coverage, colour and
    z are the same pixel for pixel (measured: 0 differing of 241,655 covered pixels on 800 random
    float triangles; 1.2 % of colours and most z values differed with the fixed-point iterators)."""
    covered, dc, dz, cov_a = _differences(gouraud_trace(tris))
    assert np.array_equal(cov_a, covered)
    assert not dc[covered].any() and not dz[covered].any(), (int(dc[covered].max()), int(np.abs(dz[covered]).max()))


def perspective_trace(tris, cmds=()) -> Trace:
    cmds = [["matrix_mode", "projection"], ["frustum", -1, 1, -1, 1, 1, 10], ["matrix_mode", "modelview"],
            ["shade_model", "smooth"], ["enable", "depth_test"], *cmds]
    for t, c in tris:
        cmds += [["clear", ["color", "depth"]], ["begin", "triangles"]]
        for k in range(3):
            cmds += [["color", *map(float, c[k])], ["vertex", *map(float, t[k])]]
        cmds += [["end"], ["swap"]]
    return mo.make_trace((W, H), cmds)


# a vertex around the frustum (-1, 1, -1, 1, 1, 10): depth d in [0.3, 14] and x, y up to twice the
# view's half-width at d, so triangles cross the near, far and side planes
frustum_vertex = st.tuples(f32(-2.0, 2.0), f32(-2.0, 2.0), f32(0.3, 14.0)).map(
    lambda v: (float(np.float32(v[0] * v[2])), float(np.float32(v[1] * v[2])), -v[2]))


@settings(max_examples=30)
@given(tris=st.lists(st.tuples(st.tuples(*[frustum_vertex] * 3), st.tuples(*[st.tuples(unit, unit, unit, unit)] * 3)),
                     min_size=1, max_size=10))
# a sliver whose float32 area is 0: llvmpipe's planes are infinite there (numba's `/` raised on it)
@example(tris=[(((0.0, 0.0, -11.0), (1.0, 1.5, -1.0), (0.0, 0.0, -1.0)), ((0.0, 0.0, 0.0, 0.0),) * 3)])
def test_gl_mesa_config_perspective_correct_colour_is_llvmpipes(tris):
    """Perspective-correct colour (raster.perspective_correct, on in gl-mesa): corner colours times
    1/w set up as planes with 1/w's own, and per fragment a/w times 1 / (1/w), in float32 as llvmpipe;
    triangles crossing the frustum's planes are clipped as llvmpipe's draw module clips them
    (geometry.clipping). Coverage, colour and z are llvmpipe's exactly (measured: 0 differing of
    256,957 covered pixels on 800 triangles inside the frustum and of 380,659 on 600 crossing it;
    linear interpolation was up to 30 levels off)."""
    covered, dc, dz, cov_a = _differences(perspective_trace(tris))
    assert np.array_equal(cov_a, covered)
    assert not dc[covered].any() and not dz[covered].any(), (int(dc[covered].max()), int(np.abs(dz[covered]).max()))


@settings(max_examples=25)
@given(plane=st.tuples(f32(-0.4, 0.4), f32(-0.4, 0.4), f32(2.0, 6.0)),
       pieces=st.lists(st.tuples(*[st.tuples(f32(-0.9, 0.9), f32(-0.9, 0.9))] * 6), min_size=1, max_size=4),
       func=st.sampled_from(["less", "lequal"]))
def test_gl_mesa_config_coplanar_z_fighting_is_llvmpipes(plane, pieces, func):
    """Two overlapping triangles on one plane in perspective, a green one drawn over a red one. Exact
    depth would keep the red everywhere they overlap under LESS and show the green under LEQUAL; with
    float32 z some overlap pixels show the other triangle (z-fighting). Each pair is drawn three
    times (red alone, green alone, both) so the overlap is known; archsim's wrong-triangle pixels must
    be within 1.2x of Mesa's (the issue's bound, plus one pixel), and with llvmpipe's z they are the
    same pixels (measured: identical images)."""
    ax, ay, d = plane  # the eye-space plane -z = d + ax x_n d + ay y_n d, x_n, y_n normalised

    def on_plane(x, y):
        z = d + ax * x * d + ay * y * d
        return float(np.float32(x * z)), float(np.float32(y * z)), float(np.float32(-z))
    red, green = (1.0, 0.0, 0.0, 1.0), (0.0, 1.0, 0.0, 1.0)
    cmds = [["matrix_mode", "projection"], ["frustum", -1, 1, -1, 1, 1, 10], ["matrix_mode", "modelview"],
            ["enable", "depth_test"], ["depth_func", func]]
    for p in pieces:
        first, second = [on_plane(*q) for q in p[:3]], [on_plane(*q) for q in p[3:]]
        for drawn in ((first, red), (second, green), (first, red, second, green)):
            cmds += [["clear", ["color", "depth"]]]
            for verts, colour in zip(drawn[::2], drawn[1::2]):
                cmds += [["color", *colour], ["begin", "triangles"], *[["vertex", *v] for v in verts], ["end"]]
            cmds += [["swap"]]
    trace = mo.make_trace((W, H), cmds)
    a, m = np.array(mo.render_with_archsim(GL_MESA_CONFIG, trace)), np.array(mo.render_with_mesa(trace))
    wrong = 1 if func == "less" else 0  # the channel of the triangle exact depth would hide
    for k in range(len(pieces)):
        alone_red, alone_green, both_a, both_m = m[3 * k, ..., 0] > 0, m[3 * k + 1, ..., 1] > 0, a[3 * k + 2], m[3 * k + 2]
        assert np.array_equal(a[3 * k: 3 * k + 2], m[3 * k: 3 * k + 2])  # coverage is llvmpipe's
        overlap = alone_red & alone_green
        wrong_a = int(np.count_nonzero(overlap & (both_a[..., wrong] > 0)))
        wrong_m = int(np.count_nonzero(overlap & (both_m[..., wrong] > 0)))
        assert wrong_a <= 1.2 * wrong_m + 1 and wrong_m <= 1.2 * wrong_a + 1, (k, wrong_a, wrong_m, int(overlap.sum()))


def test_gl_mesa_config_gouraud_colour_of_float_triangles_that_clip():
    """200 random smooth triangles (seeded) with float32 vertices up to 8 pixels outside the 64x64
    window, random float colours, so that most clip: with geometry.clipping = "llvmpipe" (its plane
    order, its fan, its arithmetic for the corners it makes) coverage, colour and z are llvmpipe's
    exactly (measured: 0 of 88,216 covered pixels; 4 differ by 1 with archsim's own clipper, 1.14 %
    with the fixed-point iterators, 51.7 % before geometry.colour_frac_bits). The issue's bound is
    0.5 % differing by at most 1."""
    rng = np.random.default_rng(1)
    cmds = [["matrix_mode", "projection"], ["ortho", 0, W, 0, H, -1, 1], ["matrix_mode", "modelview"],
            ["shade_model", "smooth"], ["enable", "depth_test"], ["depth_func", "always"]]
    for _ in range(200):
        xy = rng.uniform(-8, W + 8, (3, 2)).astype(np.float32)
        colour = rng.uniform(0, 1, (3, 4)).astype(np.float32)
        cmds += [["clear", ["color", "depth"]], ["begin", "triangles"]]
        for k in range(3):
            cmds += [["color", *map(float, colour[k])], ["vertex", float(xy[k, 0]), float(xy[k, 1]), 0.0]]
        cmds += [["end"], ["swap"]]
    covered, dc, dz, cov_a = _differences(mo.make_trace((W, H), cmds))
    assert np.array_equal(cov_a, covered) and covered.sum() > 50_000
    assert not dc[covered].any() and not dz[covered].any(), (int(np.count_nonzero(dc[covered])), int(dc.max()))


def test_gl_mesa_config_renders_a_2048_window_as_llvmpipe():
    """A full 2048x2048 window (GL accepts it; the fixed-point planes' headroom stops at 511 pixels with
    8 subpixel bits, the edges' alone at 4095): two smooth triangles covering it, pixel for pixel."""
    n = 2048
    cmds = [["matrix_mode", "projection"], ["ortho", 0, n, 0, n, -1, 1], ["matrix_mode", "modelview"],
            ["shade_model", "smooth"], ["enable", "depth_test"], ["clear", ["color", "depth"]],
            ["begin", "triangles"]]
    for x, y, c in ((0, 0, (1, 0, 0, 1)), (n, 0, (0, 1, 0, 1)), (0, n, (0, 0, 1, 1)),
                    (n, 0, (0, 1, 0, 1)), (n, n, (1, 1, 1, 1)), (0.5, n - 0.25, (0, 0, 1, 1))):
        cmds += [["color", *map(float, c)], ["vertex", float(x), float(y), 0.25]]
    cmds += [["end"], ["swap"]]
    trace = mo.make_trace((n, n), cmds)
    covered, dc, dz, cov_a = _differences(trace)
    assert np.array_equal(cov_a, covered) and covered.sum() > 0.99 * n * n
    assert not dc[covered].any() and not dz[covered].any()


# ------------------------------------------------------------------- the technique traces, against Mesa

# Mesa has no convolution in its accumulation path (accum.c; the imaging subset's glConvolutionFilter2D
# is gone from Mesa), so the third-way Gaussian traces (accum_convolve) have no Mesa rendering.
FIGURE_TRACES = sorted(p for p in (ROOT / "traces").glob("fig*.jsonl") if '"accum_convolve"' not in p.read_text())


@pytest.mark.parametrize("path", FIGURE_TRACES, ids=lambda p: p.stem)
def test_figure_traces_render_in_mesa_as_in_archsim(path):
    """Every shipped technique trace (stencil shadows, genwindow, motion, 1..66 passes) is expressible
    in OpenGL and, with configs/gl-mesa.toml, archsim's image agrees with llvmpipe's: measured at the
    end of 2026-12-13, at most 1.2 % of pixels differ by more than 2 levels (soft shadows, where
    llvmpipe's perspective-correct colour and float plane setup differ from archsim's) and the mean
    difference is below 0.3; the checkerboards and the motion blur are identical or nearly."""
    from archsim.core.trace import read_trace

    t = read_trace(path)
    a = np.array(mo.render_with_archsim(GL_MESA_CONFIG, t))[-1].astype(int)
    m = np.array(mo.render_with_mesa(t))[-1].astype(int)
    d = np.abs(a - m)[..., :3].max(axis=2)
    assert (d > 2).mean() <= 0.02 and d.mean() <= 0.5, (path.name, float((d > 2).mean()), float(d.mean()))


# ------------------------------------------------------------------------------------------ texturing
# Textured triangles through the whole machine on configs/gl-mesa.toml against llvmpipe: interpolated
# colours, coordinates that are not exact, perspective, every filter, wrap, environment and two formats,
# corners a little outside the view volume (so that some quads clip, and the draw module decomposes the
# call as its clipping pipeline does: vertex_reorganizer.llvmpipe_assemble). tests/units/test_texture_mesa.py
# holds the texture unit to 0 differing pixels (exact coordinates, the GL_CLAMP border, the blend
# environment); here random textured quads of every mode are llvmpipe's pixel for pixel too (before the
# GL_CLAMP border was kept in float, 2.7% of pixels were off by 1, all on that path).
TEXTURE_FILTERS = ("nearest", "linear", "nearest_mipmap_nearest", "linear_mipmap_nearest", "nearest_mipmap_linear",
                   "linear_mipmap_linear")


def textured_trace(seed: int, min_filter: str, wrap: str, env: str, fmt: str, perspective: bool) -> Trace:
    from archsim.units import texture as T
    rng = np.random.default_rng(seed)
    comps = {"rgba8": [0, 1, 2, 3], "l8": [0]}[fmt]
    levels = T.generate_mipmaps(T.expand(rng.integers(0, 256, (16, 16, len(comps)), dtype=np.uint8), fmt))
    cmds = [["matrix_mode", "projection"]]
    if perspective:
        quad = np.array([[-1, -1, -2], [1, -1, -2], [1, 1, -8], [-1, 1, -8]], float) + rng.uniform(-0.2, 0.2, (4, 3))
        cmds.append(["frustum", -0.5, 0.5, -0.5, 0.5, 1, 10])
    else:
        quad = np.array([[1, 1, 0], [W - 1, 0, 0], [W - 2, H - 1, 0], [0, H - 2, 0]], float) + rng.uniform(-1, 1, (4, 3))
        quad[:, 2] = 0
        cmds.append(["ortho", 0, W, 0, H, -1, 1])
    tc = np.array([[0, 0], [1, 0], [1, 1], [0, 1]], float) * rng.uniform(0.3, 4) - rng.uniform(0, 1, 2)
    cmds += [["matrix_mode", "modelview"],
             *[["tex_image_2d", i, fmt, np.ascontiguousarray(lv[:, :, comps])] for i, lv in enumerate(levels)],
             ["tex_parameter", "min_filter", min_filter],
             ["tex_parameter", "mag_filter", "linear" if min_filter.startswith("linear") else "nearest"],
             ["tex_parameter", "wrap_s", wrap], ["tex_parameter", "wrap_t", wrap],
             ["tex_border_color", *map(float, rng.uniform(0, 1, 4))], ["tex_env_color", *map(float, rng.uniform(0, 1, 4))],
             ["tex_env", env], ["enable", "texture_2d"], ["clear", ["color"]],
             ["draw_arrays", "quads", {"vertex": quad, "texcoord": tc, "color": rng.uniform(0, 1, (4, 4))}], ["swap"]]
    return mo.make_trace((W, H), cmds)


@settings(max_examples=40)
@given(seed=st.integers(0, 2**32 - 1), min_filter=st.sampled_from(TEXTURE_FILTERS),
       wrap=st.sampled_from(("repeat", "clamp_to_edge", "clamp")),
       env=st.sampled_from(("modulate", "decal", "replace", "blend")), fmt=st.sampled_from(("rgba8", "l8")),
       perspective=st.booleans())
def test_gl_mesa_config_textured_quads_are_llvmpipes_pixel_for_pixel(seed, min_filter, wrap, env, fmt, perspective):
    assume(not (env == "decal" and fmt == "l8"))  # GL leaves decal of a luminance texture undefined
    trace = textured_trace(seed, min_filter, wrap, env, fmt, perspective)
    a = mo.render_with_archsim(GL_MESA_CONFIG, trace)[0].astype(int)
    b = mo.render_with_mesa(trace)[0].astype(int)
    covered = np.any(a != 0, axis=2) | np.any(b != 0, axis=2)
    differs = np.any(a != b, axis=2)
    assert covered.sum() > 0 and not differs.any(), (int(differs.sum()), int(covered.sum()),
                                                     int(np.abs(a - b).max()))


# ------------------------------------------------------------------------- primitive decomposition

DECOMPOSED = {"triangles": (3, 12), "triangle_strip": (3, 12), "triangle_fan": (3, 10), "quads": (4, 16),
              "quad_strip": (4, 12), "polygon": (3, 9)}  # vertex counts drawn from


def decomposition_trace(calls, flat) -> Trace:
    """One frame of draw calls (primitive, n, how, inside, seed): n float32 vertices with random colours,
    inside the window or up to 16 pixels past it (so some clip), by draw_arrays, draw_elements (a
    shuffled array, every row used) or begin/end."""
    cmds = [["matrix_mode", "projection"], ["ortho", 0, W, 0, H, -1, 1], ["matrix_mode", "modelview"],
            ["shade_model", "flat" if flat else "smooth"], ["clear", ["color"]]]
    for primitive, n, how, inside, seed in calls:
        rng = np.random.default_rng(seed)
        lo, hi = (1.0, W - 1.0) if inside else (-16.0, W + 16.0)
        xy = rng.uniform(lo, hi, (n, 2)).astype(np.float32).astype(float)
        colour = rng.uniform(0, 1, (n, 4)).astype(np.float32).astype(float)
        if how == "begin":
            cmds += [["begin", primitive]]
            for k in range(n):
                cmds += [["color", *colour[k]], ["vertex", *xy[k], 0.0]]
            cmds += [["end"]]
        elif how == "elements":
            perm = rng.permutation(n)
            cmds += [["draw_elements", primitive, np.argsort(perm), {"vertex": xy[perm], "color": colour[perm]}]]
        else:
            cmds += [["draw_arrays", primitive, {"vertex": xy, "color": colour}]]
    return mo.make_trace((W, H), cmds + [["swap"]])


@settings(max_examples=60)
@given(calls=st.lists(st.tuples(st.sampled_from(list(DECOMPOSED)), st.integers(0, 1000),
                                st.sampled_from(["arrays", "elements", "begin"]), st.booleans(),
                                st.integers(0, 2**32 - 1)), min_size=1, max_size=4),
       flat=st.booleans())
def test_gl_mesa_config_decomposes_primitives_as_llvmpipe(calls, flat):
    """Random quads, quad strips, polygons, fans, strips and triangle lists (several primitives per
    call, random colours, smooth or flat, some calls wholly inside the window and some with vertices
    past it) drawn as vertex arrays, indexed or begin/end: llvmpipe decomposes a call by the path its
    draw module takes (vertex_reorganizer.llvmpipe_assemble: the clipping pipeline's
    draw_decompose_tmp.h when a vertex of the call is outside, else lp_setup_vbuf.c's draw_arrays or
    draw_elements), and so does archsim, so every pixel is llvmpipe's (measured: 0 differing of
    1,228,800 pixels on 300 such frames, and 0 on single calls of 1,200 to 8,400 vertices of quads and
    quad strips, which span several of the draw module's vertex segments; with GL's table for every
    call, a frame of two quads, one inside and one crossing x = 0, differed on 994 of 4,096)."""
    calls = [(p, DECOMPOSED[p][0] + n % (DECOMPOSED[p][1] - DECOMPOSED[p][0] + 1), how, inside, seed)
             for p, n, how, inside, seed in calls]
    trace = decomposition_trace(calls, flat)
    a = np.array(mo.render_with_archsim(GL_MESA_CONFIG, trace)[0]).astype(int)
    m = np.array(mo.render_with_mesa(trace)[0]).astype(int)
    assert a.shape == m.shape
    differ = np.any(a != m, axis=-1)
    assert not differ.any(), (int(differ.sum()), calls)


def test_gl_mesa_config_clips_an_indexed_call_for_an_unused_row_it_fetches():
    """A draw_elements quad strip of 10 indices over rows 0..8 that leaves row 4, which lies past
    the window, unused: llvmpipe's draw module shades and clip-tests the whole row range of such a
    call (draw_pt_vsplit_tmp.h vsplit_primitive), so the call goes down its clipping pipeline and its
    quads come in that path's triangle order; so in archsim (measured: 0 differing pixels on the 12
    seeded frames; 2,542 differed when only the rows used counted)."""
    differ = 0
    for seed in range(12):
        rng = np.random.default_rng(seed)
        xy = rng.uniform(4, 60, (9, 2)).astype(np.float32).astype(float)
        xy[4] = [-20.0, 30.0]
        colour = rng.uniform(0, 1, (9, 4)).astype(np.float32).astype(float)
        cmds = [["matrix_mode", "projection"], ["ortho", 0, W, 0, H, -1, 1], ["matrix_mode", "modelview"],
                ["clear", ["color"]], ["draw_elements", "quad_strip", np.array([0, 1, 2, 3, 5, 6, 7, 8, 2, 3]),
                                        {"vertex": xy, "color": colour}], ["swap"]]
        trace = mo.make_trace((W, H), cmds)
        a = np.array(mo.render_with_archsim(GL_MESA_CONFIG, trace)[0]).astype(int)
        m = np.array(mo.render_with_mesa(trace)[0]).astype(int)
        differ += int(np.any(a != m, axis=-1).sum())
    assert differ == 0, differ
