"""The ground truth (archsim.analysis.reference), the error metrics (metrics) and the error slope.

The reference is checked against closed forms (a half-plane's area in a pixel square, a constant
image), against itself by independent methods (exact areas against stratified point samples, within
a bound derived from the sample count), under exact symmetries (whole-pixel translations), and then
used on archsim: a one-sample render is wrong at the edges only, and on random straight edges the
antialiasing error falls with the sample count n as n**-0.75, the law of jittered sampling, until the
VGX's 8 x 8 sub-pixel grid stops it (the last two tests).
"""

from __future__ import annotations

import json
import math
import sys

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from archsim.core import jit
from archsim.analysis import metrics as M
from archsim.analysis import reference as R
from archsim.core.config import load_config
from archsim.generators import GeneratorError
from archsim.generators import antialias as AA
from archsim.generators import scenes as S
from archsim.machine import Machine
from archsim.core.trace import read_trace

VGX = "configs/vgx.toml"
DEPTH = 2.0  # eye distance of the test scenes' polygons (frustum +-1 at near 1: exact screen placement)


def window_scene(polys, size: int, depth_test: bool = False, clear=(0.0, 0.0, 0.0, 1.0)) -> S.Scene:
    """A Scene of flat convex polygons given in window pixels of a size x size window: [(colour,
    [(x, y), ...]) or (colour, [(x, y, eye distance), ...])], placed as scenes.polygons() places its."""
    v, c, i = [], [], []
    for colour, pts in polys:
        base = len(v)
        for p in pts:
            d = p[2] if len(p) > 2 else DEPTH
            u, w = 2.0 * p[0] / size - 1.0, 2.0 * p[1] / size - 1.0
            v.append((u * d, w * d, -d))
            c.append(colour)
        for k in range(1, len(pts) - 1):
            i.extend((base, base + k, base + k + 1))
    return S.Scene("test", np.array(v, np.float64), np.array(c, np.float64), np.array(i, np.int32),
                   (-1.0, 1.0, -1.0, 1.0, 1.0, 10.0), clear_color=clear, depth_test=depth_test)


def triangles(xy, colour=(1.0, 1.0, 1.0), background=(0.0, 0.0, 0.0)) -> R.ScreenTriangles:
    """ScreenTriangles straight from window coordinates (m, 3, 2), one colour."""
    xy = np.asarray(xy, np.float64).reshape(-1, 3, 2)
    m = len(xy)
    return R.ScreenTriangles(xy, np.full((m, 3), 0.5), np.tile(np.asarray(colour, np.float64), (m, 1)),
                             np.asarray(background, np.float64), False)


def render(path, scene, samples: int, pattern: str = "jittered", size: int = 64, seed: int = 0,
           config=None, scene_options=None) -> np.ndarray:
    """archsim's displayed frame (RGBA8, row 0 at the bottom) of an antialiasing trace."""
    AA.write_antialias(path, scene=scene, samples=samples, pattern=pattern, filter="box", size=size, seed=seed,
                       scene_options=scene_options)
    frames = []
    Machine(config or load_config(VGX), read_trace(path)).run(lambda i, rgba: frames.append(rgba.copy()))
    return frames[-1]


# ------------------------------------------------------------------------------ the edge scene


def test_the_edge_scene_is_registered_and_checks_its_options():
    e = S.make("edge", angle=30.0, offset=0.1)
    assert (e.name, e.triangles, e.depth_test, e.clear_color) == ("edge", 2, False, (0.0, 0.0, 0.0, 1.0))
    assert np.all(e.color == 1.0)
    assert "edge" in S.SCENES
    with pytest.raises(GeneratorError, match="no option 'angel'"):
        S.make("edge", angel=30.0)
    with pytest.raises(GeneratorError, match="angle"):
        S.edge(angle=math.nan)


def half_plane_area(a: float, b: float, c: float) -> float:
    """Closed form: the area of {(x, y) in [0, 1]^2 : a x + b y <= c}.

    Reflect so that a >= b >= 0 (x -> 1 - x turns a x into a - a x, and x and y may swap); the
    line then cuts off a corner triangle c**2 / (2 a b) while c <= b, a trapezoid (2 c - b) / (2 a)
    while c <= a, and leaves all but the opposite corner 1 - (a + b - c)**2 / (2 a b) up to a + b:
    inclusion-exclusion of max(t, 0)**2 terms, written case by case so that no large terms cancel.
    """
    if a < 0:
        a, c = -a, c - a
    if b < 0:
        b, c = -b, c - b
    if a < b:
        a, b = b, a
    if c <= 0:
        return 0.0
    if c >= a + b:
        return 1.0
    if c <= b:
        return c * c / (2 * a * b)
    if c <= a:
        return (2 * c - b) / (2 * a)
    return 1.0 - (a + b - c) ** 2 / (2 * a * b)


@settings(max_examples=25)
@given(angle=st.floats(-720.0, 720.0), offset=st.floats(-0.6, 0.6))
def test_exact_box_coverage_of_the_edge_scene_is_the_half_plane_area(angle, offset):
    size = 16
    ref = R.exact(R.screen_triangles(S.edge(angle, offset), size), size)
    t = math.radians(angle)
    nx, ny = -math.sin(t), math.cos(t)  # white where n . (p - centre) >= offset * size
    c0 = -offset * size - (nx + ny) * size / 2
    want = np.array([[half_plane_area(-nx, -ny, c0 + nx * i + ny * j) for i in range(size)] for j in range(size)])
    assert np.abs(ref.image[..., 0] - want).max() <= 1e-9
    assert np.array_equal(ref.image[..., 0], ref.image[..., 2])
    inner = (want > 1e-7) & (want < 1 - 1e-7)
    assert np.all(ref.edge[inner]) and not np.any(ref.edge[(want == 0) | (want == 1)])


# ------------------------------------------------------------------------------ exact: closed forms


def full_window(size: int, colour, clear, margin: float = 4.0) -> S.Scene:
    lo, hi = -margin, size + margin
    return window_scene([(colour, [(lo, lo), (hi, lo), (hi, hi), (lo, hi)])], size, clear=clear)


def test_a_full_window_quad_gives_exactly_its_colour():
    size, colour = 12, (0.3, 0.6, 0.9)
    sc = full_window(size, colour, clear=(0.1, 0.2, 0.7, 1.0))
    tris = R.screen_triangles(sc, size)
    for ref in (R.exact(tris, size), R.sampled(tris, size, per_axis=4)):
        assert np.array_equal(ref.image, np.broadcast_to(colour, (size, size, 3))) and not ref.edge.any()


def test_the_gaussian_of_a_constant_image_is_that_constant():
    """The weights are normalised over the support: a quad beyond the support's reach gives itself."""
    size, colour = 12, (0.3, 0.6, 0.9)
    tris = R.screen_triangles(full_window(size, colour, clear=(0.1, 0.2, 0.7, 1.0)), size)
    for cells in (2, 16):
        ref = R.exact(tris, size, "gaussian", cells=cells)
        np.testing.assert_allclose(ref.image, np.broadcast_to(colour, (size, size, 3)), rtol=0, atol=1e-12)
        assert not ref.edge.any() and ref.samples == (3 * cells) ** 2


def test_a_ground_plane_is_clipped_at_the_near_and_far_planes():
    """A ground quad at y = -1 from eye distance 0.5 (before the near plane, 1) to 30 (beyond the far
    plane, 10), 100 wide: clipped, it runs from the window's bottom (y/d = -1 at d = 1) up to the far
    plane's line, y/d = -1/10, i.e. y_w = 0.45 size = 9 at size 20: rows 0..8 white, the rest black."""
    size = 20
    ground = [(-50.0, -1.0, -0.5), (50.0, -1.0, -0.5), (50.0, -1.0, -30.0), (-50.0, -1.0, -30.0)]
    sc = S.Scene("ground", np.array(ground), np.ones((4, 3)), np.array([0, 1, 2, 0, 2, 3], np.int32),
                 (-1.0, 1.0, -1.0, 1.0, 1.0, 10.0), depth_test=False)
    tris = R.screen_triangles(sc, size)
    assert tris.z.min() == 0.0 and abs(tris.z.max() - 1.0) < 1e-12  # vertices made on the planes
    assert np.all(np.isfinite(tris.xy)) and abs(tris.xy[..., 1].max() - 9.0) < 1e-12
    ref = R.exact(tris, size)
    assert np.all(ref.image[:9] == 1.0) and np.all(ref.image[9:] == 0.0) and not ref.edge.any()


def test_rows_run_bottom_to_top_as_archsim_stores_them(tmp_path):
    """edge(0, -1/4): white above y = size/4, so row 0 (the bottom) is black in both images."""
    size = 16
    ref = R.reference_for(S.edge(0.0, -0.25), size)
    assert np.all(ref.image[: size // 4] == 0) and np.all(ref.image[size // 4:] == 1)
    img = render(tmp_path / "t.jsonl", "edge", 1, "regular", size, scene_options={"angle": 0.0, "offset": -0.25})
    assert np.array_equal(img[..., :3], np.round(ref.image * 255).astype(np.uint8))


# ------------------------------------------------------------------------------ exact against sampled


def stratified_sigma(p: int, edges: int = 1, weight_mean: float = 1.0) -> float:
    """Standard deviation bound of a p x p stratified jittered estimate of a pixel cut by straight edges.

    A line crosses at most 2p - 1 cells of a p x p grid; each crossed stratum's sample is a Bernoulli
    variable (on one side or the other) of variance at most 1/4, the others are exact. With weights
    w <= 1 normalised by their sum, about p**2 * weight_mean, the estimate's variance is at most
    edges (2p - 1) / 4 / (p**2 weight_mean)**2 for a colour difference of 1 across each edge.
    """
    return math.sqrt(edges * (2 * p - 1) / 4.0) / (p * p * weight_mean)


EDGES = [(17.0, 0.03), (63.5, -0.21), (101.0, 0.12), (200.0, -0.05), (333.3, 0.27)]


def test_exact_and_sampled_box_agree_within_the_stratified_bound():
    """|exact - sampled| per pixel within 6 sigma (a chance below 2e-9 a pixel) and its rms over the
    edge pixels within sigma: sigma = sqrt(31/4)/256 = 0.011 at 16 x 16 samples."""
    size, p = 32, 16
    sigma = stratified_sigma(p)
    for angle, offset in EDGES:
        tris = R.screen_triangles(S.edge(angle, offset), size)
        ex, sa = R.exact(tris, size), R.sampled(tris, size, per_axis=p, seed=7)
        d = (sa.image - ex.image)[..., 0]
        assert np.abs(d).max() <= 6 * sigma
        assert math.sqrt((d[ex.edge] ** 2).mean()) <= sigma
        assert np.array_equal(sa.image[~ex.edge], ex.image[~ex.edge])  # pure pixels exactly
        assert not np.any(sa.edge & ~ex.edge)  # samples cannot mix where the area does not


def test_exact_and_sampled_gaussian_agree_within_the_stratified_bound():
    """The Gaussian: p x p samples over the 3 x 3 support weighted gauss(offset) <= 1, whose mean over
    the support is (sigma sqrt(2 pi) erf(radius / (sigma sqrt 2)) / (2 radius))**2 = 0.174; the exact
    reference's own discretisation (cells 16) is below 0.001 (exact()'s docstring), negligible here."""
    size, p = 24, 24
    s, r = R.SIGMA, R.RADIUS
    mean_w = (s * math.sqrt(2 * math.pi) * math.erf(r / (s * math.sqrt(2))) / (2 * r)) ** 2
    sigma = stratified_sigma(p, weight_mean=mean_w)
    for angle, offset in EDGES[:3]:
        tris = R.screen_triangles(S.edge(angle, offset), size)
        ex, sa = R.exact(tris, size, "gaussian"), R.sampled(tris, size, "gaussian", per_axis=p, seed=3)
        d = (sa.image - ex.image)[..., 0]
        assert np.abs(d).max() <= 6 * sigma
        assert math.sqrt((d[ex.edge] ** 2).mean()) <= sigma
        assert not np.any(sa.edge & ~ex.edge)


def test_sampled_resolves_depth_and_paints_in_order():
    """Two overlapping quads: the nearer wins under the depth test whatever the order; without it the later."""
    size = 8
    red = ((1.0, 0.0, 0.0), [(0, 0, 3.0), (8, 0, 3.0), (8, 8, 3.0), (0, 8, 3.0)])
    blue = ((0.0, 0.0, 1.0), [(-2, -2, 2.0), (10, -2, 2.0), (10, 10, 2.0), (-2, 10, 2.0)])
    for order, depth_test, want in (([red, blue], True, 2), ([blue, red], True, 2), ([blue, red], False, 0)):
        ref = R.sampled(R.screen_triangles(window_scene(order, size, depth_test), size), size, per_axis=4)
        assert np.all(ref.image[..., want] == 1.0) and not ref.edge.any()


def test_exact_refuses_overlaps_and_reference_for_falls_back_to_samples():
    size = 16
    quad = [(2, 2), (12, 2), (12, 12), (2, 12)]
    two = window_scene([((1.0, 1.0, 1.0), quad), ((1.0, 0.0, 0.0), quad)], size)
    with pytest.raises(R.OverlapError, match="overlap"):
        R.exact(R.screen_triangles(two, size), size)
    assert issubclass(R.OverlapError, ValueError)
    ref = R.reference_for(S.polygons(), 32)
    assert (ref.method, ref.samples) == ("sampled", 64 * 64) and ref.edge.any()
    assert R.reference_for(S.edge(10.0, 0.0), 32).method == "exact"
    assert R.reference_for(S.checkerboard(8), 32).method == "exact"


def test_keys_are_stable_and_tell_inputs_apart():
    a, b = S.edge(30.0, 0.1), S.edge(30.0, 0.1)
    k = R.reference_key(a, 16)
    assert k == R.reference_key(b, 16) == R.reference_for(b, 16).key
    assert k != R.reference_key(S.edge(30.0, 0.2), 16) != R.reference_key(a, 32)
    assert R.reference_key(a, 16, "gaussian") != R.reference_key(a, 16, "gaussian", sigma=0.6)
    assert R.reference_key(a, 16, "box", sigma=0.6) == k  # the box has no sigma
    tris = R.screen_triangles(a, 16)
    assert R.exact(tris, 16).key == R.exact(tris, 16).key != R.sampled(tris, 16, per_axis=2).key


# ------------------------------------------------------------------------------ properties


COORD = st.integers(0, 2**20).map(lambda k: k / 2**20)  # multiples of 2**-20: exact under integer shifts


@settings(max_examples=40)
@given(pts=st.lists(st.tuples(COORD, COORD), min_size=3, max_size=3), i=st.integers(0, 5), j=st.integers(0, 5))
def test_a_triangle_inside_one_pixel_covers_its_shoelace_area(pts, i, j):
    (x0, y0), (x1, y1), (x2, y2) = pts
    area = abs((x1 - x0) * (y2 - y0) - (x2 - x0) * (y1 - y0)) / 2
    ref = R.exact(triangles([[(x + i, y + j) for x, y in pts]]), 6)
    want = np.zeros((6, 6))
    want[j, i] = area if area > R.AREA_TOL else 0.0  # areas up to AREA_TOL are no coverage
    assert np.abs(ref.image[..., 0] - want).max() <= 1e-12
    assert ref.edge[j, i] == (area > R.AREA_TOL) and ref.edge.sum() <= 1


@settings(max_examples=30)
@given(tri=st.lists(st.tuples(st.integers(0, 6 * 2**16), st.integers(0, 6 * 2**16)), min_size=3, max_size=3),
       dx=st.integers(0, 3), dy=st.integers(0, 3), filter=st.sampled_from(["box", "gaussian"]))
def test_whole_pixel_translations_shift_the_exact_image_exactly(tri, dx, dy, filter):
    """Coordinates are multiples of 2**-16 below 10, so adding whole pixels is exact, and so is every
    coordinate relative to a cell: the shifted image is bit-identical."""
    pts = [(x / 2**16 + 1, y / 2**16 + 1) for x, y in tri]
    size = 12
    a = R.exact(triangles([pts]), size, filter, cells=2)
    b = R.exact(triangles([[(x + dx, y + dy) for x, y in pts]]), size, filter, cells=2)
    assert np.array_equal(b.image[dy:, dx:], a.image[:size - dy, :size - dx])
    assert np.array_equal(b.edge[dy:, dx:], a.edge[:size - dy, :size - dx])


def test_kernels_run_unjitted_with_the_same_results():
    tris = R.screen_triangles(S.edge(37.0, 0.05), 8)
    runs = [lambda: R.exact(tris, 8), lambda: R.exact(tris, 8, "gaussian", cells=2),
            lambda: R.sampled(tris, 8, per_axis=3, seed=5), lambda: R.sampled(tris, 8, "gaussian", per_axis=3)]
    jitted = [f() for f in runs]
    with jit.disabled():
        plain = [f() for f in runs]
    for a, b in zip(jitted, plain):
        np.testing.assert_allclose(a.image, b.image, rtol=0, atol=1e-15)  # math.exp may differ by an ulp
        assert np.array_equal(a.edge, b.edge)


# ------------------------------------------------------------------------------ archsim against it


def test_a_one_sample_render_is_wrong_at_the_edges_only(tmp_path):
    """Point sampling at the pixel centres: the edge pixels are off by up to full scale, the others
    only by rounding the colours to 8 bits (at most half a level). Snapping the vertices to the
    1/8-pixel grid moves an edge by at most about 1/16 pixel, never across the centre of a pixel
    whose square the true edge misses (the centre is half a pixel from the square's sides)."""
    size = 32
    sc = S.checkerboard(16)
    ref = R.reference_for(sc, size)
    img = render(tmp_path / "t.jsonl", "checkerboard", 1, "regular", size, scene_options={"squares": 16})
    err = M.error_map(img, ref)
    assert (err[ref.edge] > 0.5).mean() >= 0.5  # measured: every one of the 272 edge pixels
    assert err[~ref.edge].max() <= 0.5  # measured: 0 (black and white are whole levels)
    e = M.errors(img, ref)
    assert e["edge_rmse"] > 5 * M.errors(np.round(ref.image * 255).astype(np.uint8), ref)["edge_rmse"]


# ------------------------------------------------------------------------------ metrics


def quantised(ref: R.Reference) -> np.ndarray:
    rgb = np.round(ref.image * 255).astype(np.uint8)
    return np.concatenate([rgb, np.full(rgb.shape[:2] + (1,), 255, np.uint8)], axis=2)


def test_metrics_of_the_reference_rounded_to_8_bits():
    ref = R.reference_for(S.edge(21.0, 0.07), 24)
    e = M.errors(quantised(ref), ref)
    assert 0 < e["rmse"] <= 0.5 and e["max_error"] <= 0.5 and 0 < e["mean_error"] <= e["rmse"]
    assert e["psnr"] == pytest.approx(20 * math.log10(255 / e["rmse"]))
    mse = np.mean((quantised(ref)[..., :3] - ref.image * 255) ** 2)
    assert e["psnr"] == pytest.approx(10 * math.log10(255**2 / mse))
    assert e["edge_pixels"] == int(ref.edge.sum()) > 0 and 0 < e["edge_rmse"] <= 0.5
    assert 0.99 < e["ssim"] <= 1.0
    assert json.loads(json.dumps(e)) == e
    assert all(type(v) in (float, int) for v in e.values())
    assert M.error_map(quantised(ref), ref).shape == (24, 24) and M.error_map(quantised(ref), ref).max() <= 0.5


def test_metrics_of_a_perfect_image_and_of_no_edges(monkeypatch):
    ref = R.reference_for(full_window(16, (0.2, 0.4, 1.0), clear=(0.0, 0.0, 0.0, 1.0)), 16)
    e = M.errors(quantised(ref), ref)  # 0.2 * 255 = 51 and 0.4 * 255 = 102: whole levels
    assert e["rmse"] == 0.0 and e["psnr"] is None and e["edge_rmse"] is None and e["edge_pixels"] == 0
    assert e["ssim"] == pytest.approx(1.0)
    monkeypatch.setitem(sys.modules, "skimage.metrics", None)  # scikit-image missing
    e = M.errors(quantised(ref), ref)
    assert "ssim" in e and e["ssim"] is None and json.dumps(e)
    with pytest.raises(ValueError, match="pixels"):
        M.errors(np.zeros((8, 8, 4), np.uint8), ref)


@settings(max_examples=25)
@given(seed=st.integers(0, 2**32 - 1), level=st.floats(0.0, 1.0))
def test_metrics_are_the_formulas_on_random_images(seed, level):
    rng = np.random.default_rng(seed)
    img = rng.integers(0, 256, (9, 10, 4), dtype=np.uint8)
    ref = R.Reference(np.full((9, 10, 3), level), rng.random((9, 10)) < 0.3, "exact", 1, "k")
    d = img[..., :3].astype(float) - level * 255
    e = M.errors(img, ref)
    assert e["rmse"] == pytest.approx(math.sqrt((d**2).mean()))
    assert e["mean_error"] == pytest.approx(np.abs(d).mean()) and e["max_error"] == pytest.approx(np.abs(d).max())
    if ref.edge.any():
        assert e["edge_rmse"] == pytest.approx(math.sqrt((d[ref.edge] ** 2).mean()))
    np.testing.assert_allclose(M.error_map(img, ref), np.abs(d).mean(axis=2))


# ------------------------------------------------------------------------------ the error slope


SLOPE_SAMPLES = (1, 4, 16, 64, 256)
SLOPE_EDGES = 4
SLOPE_SIZE = 64


@pytest.fixture(scope="module")
def slope_errors(tmp_path_factory):
    """edge_rmse (edges x samples) of archsim on SLOPE_EDGES random edges, for the vgx config and for
    it with a 256 x 256 sub-pixel grid (geometry.subpixel_bits = 8)."""
    path = tmp_path_factory.mktemp("slope") / "t.jsonl"
    rng = np.random.default_rng(2024)
    edges = [S.edge(float(rng.uniform(0, 360)), float(rng.uniform(-0.25, 0.25))) for _ in range(SLOPE_EDGES)]
    refs = [R.reference_for(e, SLOPE_SIZE) for e in edges]
    assert all(r.method == "exact" for r in refs)
    out = {}
    for bits in (3, 8):
        cfg = load_config(VGX, [] if bits == 3 else [f"geometry.subpixel_bits={bits}"])
        out[bits] = np.array([[M.errors(render(path, e, n, "jittered", SLOPE_SIZE, seed=k, config=cfg),
                                        ref)["edge_rmse"] for n in SLOPE_SAMPLES]
                              for k, (e, ref) in enumerate(zip(edges, refs))])
    return out


def pooled_slope(rms: np.ndarray) -> float:
    """The log-log slope of the edges' pooled rms error (root mean square over the edges) against n."""
    return float(np.polyfit(np.log(SLOPE_SAMPLES), np.log(np.sqrt((rms**2).mean(axis=0))), 1)[0])


def test_the_error_falls_as_n_to_the_minus_three_quarters(slope_errors):
    """The error slope of jittered antialiasing: edge rmse against n = 1, 4, 16, 64, 256 on 4 random
    straight edges (64 x 64, box filter, seeds fixed), fitted in log-log, must lie in [-0.92, -0.60].

    Theory (reference.py's docstring): an edge crosses about k of the k x k strata, each a Bernoulli
    error of 1/n, so the rms error is proportional to sqrt(k) / n = n**-0.75. This test renders
    with a fine sub-pixel grid (geometry.subpixel_bits = 8), so that it sees the sampling alone.
    Measured: the pooled slope of this set is -0.706 (pooled rms 71.4, 30.5, 10.6, 3.71, 1.53
    levels); with n up to 128 (scratch runs, 4 edges a set, this set and 5 others) -0.713 to -0.791,
    single edges -0.65 to -0.86. The band is -0.75 +- 0.16.
    """
    slope = pooled_slope(slope_errors[8])
    assert -0.92 <= slope <= -0.60, (slope, slope_errors[8])


def test_the_vgx_sub_pixel_grid_flattens_the_error_slope(slope_errors):
    """The same edges on configs/vgx.toml as it is: vertices snapped to the VGX's 8 x 8 sub-pixel grid
    (pstech/20). Each pass snaps the shifted edge's ends by up to 1/16 pixel, a pseudo-random
    function of the pass's offset that is not stratified, so past n of about 16 the error falls
    only as fast as random sampling's n**-0.5 near the edge. Measured: this set's pooled slope with
    n up to 256 is -0.472 (pooled rms 73.7, 29.5, 11.7, 6.84, 5.81 levels: past 64 samples the 8 x 8
    grid's 64 distinct offsets leave little to gain); with n up to 128 (scratch runs, as above)
    -0.523 to -0.600 (all six), single edges -0.45 to -0.64; other
    sets of edges with 4, 5, 6 and 8 sub-pixel bits: -0.67, -0.73, -0.75, -0.75. The vgx error equals
    the fine grid's at n = 1 (ratio 0.97 to 1.05) and is 2.3 to 2.8 times it at n = 128 (3.8 at 256). Asserted:
    the slope lies in [-0.66, -0.44] and at least 0.1 flatter than with the fine grid, and the
    errors agree at n = 1 within 25% but not at n = 256 (vgx at least 1.5 times larger)."""
    vgx, fine = pooled_slope(slope_errors[3]), pooled_slope(slope_errors[8])
    assert -0.66 <= vgx <= -0.44 and vgx >= fine + 0.1, (vgx, fine)
    pooled = {b: np.sqrt((slope_errors[b] ** 2).mean(axis=0)) for b in (3, 8)}
    assert abs(pooled[3][0] / pooled[8][0] - 1) < 0.25 and pooled[3][-1] > 1.5 * pooled[8][-1]


def test_256_box_samples_of_white_return_white(tmp_path):
    # antialias.equal_weights once gave n = 256 the weight 128/256, which rounds white's operand up to
    # 128, and 256 * 128 overflows the signed 16-bit sum: white came back black.
    img = render(tmp_path / "t.jsonl", S.edge(0.0, -0.75), 256, "jittered", 8)  # white everywhere
    assert np.all(img[..., :3] == 255)
