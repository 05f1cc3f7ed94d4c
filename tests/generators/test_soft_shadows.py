"""Soft shadows (section 4.3, Figure 10): the trace runs, one light sample casts the exact planar
projection of the occluder, the stencil darkens each ground pixel at most once, and the accumulated
penumbra is as wide as similar triangles say."""

import math
from pathlib import Path

import numpy as np
import pytest

from archsim.tools.cli import main
from archsim.core.config import load_config
from archsim.generators import GeneratorError
from archsim.generators import soft_shadows as S
from archsim.machine import Machine
from archsim.core.trace import read_trace

ROOT = Path(__file__).resolve().parents[2]
VGX = load_config(ROOT / "configs" / "vgx.toml")
LIGHT = (1.9, 0.15, -1.0)  # a single point light near the area light's centre


def run(path):
    frames = []
    Machine(VGX, read_trace(path)).run(lambda i, rgba: frames.append(rgba.copy()))
    return frames


def image(tmp_path, name, **kw):
    path = tmp_path / name / "t.jsonl"
    S.write_soft_shadows(path, **kw)
    frames = run(path)
    assert len(frames) == 1
    return frames[0][..., :3].astype(np.int64)


def files(path: Path):
    return path.read_bytes(), path.with_suffix(".npz").read_bytes()


def to_window(points, size):
    """Eye-space points -> continuous window (x, y) through the scene's frustum and viewport."""
    l, r, b, t, n, _ = S.FRUSTUM
    p = np.asarray(points, np.float64)
    ndc_x = (2 * n * p[:, 0] / -p[:, 2] - (r + l)) / (r - l)
    ndc_y = (2 * n * p[:, 1] / -p[:, 2] - (t + b)) / (t - b)
    return (ndc_x + 1) * size / 2, (ndc_y + 1) * size / 2


def rect_in_window(points, size):
    """(x0, x1, y0, y1) window bounds of an axis-aligned rectangle given by its eye-space corners."""
    x, y = to_window(points, size)
    return x.min(), x.max(), y.min(), y.max()


def centres(size):
    c = np.arange(size) + 0.5
    return np.meshgrid(c, c)  # X[row, col], Y[row, col]; rows bottom to top as the frames are


def inside(rect, X, Y, margin=0.0):
    x0, x1, y0, y1 = rect
    return (X > x0 + margin) & (X < x1 - margin) & (Y > y0 + margin) & (Y < y1 - margin)


def near_edge(rect, X, Y, eps):
    return inside(rect, X, Y, -eps) & ~inside(rect, X, Y, eps)


def test_trace_reads_runs_and_is_deterministic(tmp_path):
    a, b, c = (tmp_path / k / "t.jsonl" for k in "abc")
    opts = dict(samples=5, size=32, pattern_options={"iterations": 30})
    meta = S.write_soft_shadows(a, **opts)
    S.write_soft_shadows(b, **opts)
    assert files(a) == files(b)
    S.write_soft_shadows(c, seed=1, **opts)
    assert files(c)[0] != files(a)[0]
    h = read_trace(a).meta
    assert h["technique"] == "soft-shadows" and h["samples"] == 5 and len(h["light_positions"]) == 5
    assert h["light_positions"] == meta["light_positions"] and h["weights"] == [1.0] * 5
    assert h["return_scale"] == 0.2
    pos = np.array(h["light_positions"])
    cx, cy, cz = S.LIGHT_CENTRE
    assert np.all(np.abs(pos[:, 0] - cx) <= 0.5) and np.all(np.abs(pos[:, 1] - cy) <= 0.5)  # on the square
    assert np.all(pos[:, 2] == cz)
    frames = run(a)
    assert len(frames) == 1 and frames[0].shape == (32, 32, 4) and frames[0][..., :3].any()
    assert np.array_equal(frames[0], run(b)[0])


def test_disc_light_samples_lie_on_the_disc():
    pos = S.light_samples(23, "relaxation", 0.8, 0, "disc")
    r = np.hypot(pos[:, 0] - S.LIGHT_CENTRE[0], pos[:, 1] - S.LIGHT_CENTRE[1])
    assert pos.shape == (23, 3) and np.all(r <= 0.4 + 1e-12) and r.max() > 0.3


def test_shadow_matrix_puts_points_on_the_plane_along_the_light_ray():
    pts = np.array([[0.3, -0.2, -6.0], [-0.6, 0.6, -6.0], [1.0, 2.0, -4.0]])
    proj = S.project_to_plane(pts, LIGHT)
    assert np.allclose(proj[:, 2], S.GROUND_Z)
    d1, d2 = pts - np.array(LIGHT), proj - np.array(LIGHT)
    assert np.allclose(np.cross(d1, d2), 0.0, atol=1e-12)  # collinear with the light


def test_one_sample_is_the_exact_hard_shadow(tmp_path):
    size = 64
    img = image(tmp_path, "hard", light_positions=[LIGHT], size=size)
    amb = np.array([round(255 * c) for c in S.ambient_colour(S.GROUND_COLOUR)])
    shadowed = np.all(np.abs(img - amb) <= 1, axis=2)
    occ = S.occluder_quads("square")[0]
    X, Y = centres(size)
    shadow_rect = rect_in_window(S.project_to_plane(occ, LIGHT), size)
    occ_rect = rect_in_window(occ, size)
    g = S.GROUND_HALF
    ground_rect = rect_in_window([(-g, -g, S.GROUND_Z), (g, g, S.GROUND_Z)], size)
    expected = inside(shadow_rect, X, Y) & ~inside(occ_rect, X, Y) & inside(ground_rect, X, Y)
    # Vertices are snapped to 1/8 pixel (3 sub-pixel bits): a centre within a quarter pixel of an edge
    # may fall either way; every other pixel must agree exactly.
    unsure = near_edge(shadow_rect, X, Y, 0.25) | near_edge(occ_rect, X, Y, 0.25)
    assert expected.sum() > 100
    assert np.array_equal(shadowed[~unsure], expected[~unsure])
    # and the lit ground is much brighter than the shadow
    lit = inside(ground_rect, X, Y, 1) & ~expected & ~inside(occ_rect, X, Y, -1) & ~unsure
    assert img[lit].min() > amb.max() + 100


def test_stencil_darkens_each_ground_pixel_at_most_once(tmp_path):
    size = 64
    kw = dict(light_positions=[LIGHT], size=size, shadow="blend")
    ref = image(tmp_path, "ref", occluder="none", **kw)[..., 1]
    once = image(tmp_path, "once", occluder="quads", **kw)[..., 1]
    many = image(tmp_path, "many", occluder="quads", stencil=False, **kw)[..., 1]
    X, Y = centres(size)
    quads = S.occluder_quads("quads")
    rects = [rect_in_window(S.project_to_plane(q, LIGHT), size) for q in quads]
    coverage = sum(inside(r, X, Y).astype(int) for r in rects)  # projected quads over each pixel
    h = S.OCCLUDER_HALF
    occ_rect = rect_in_window([(-h, -h, S.OCCLUDER_Z), (h, h, S.OCCLUDER_Z)], size)
    unsure = inside(occ_rect, X, Y, -1) | np.any([near_edge(r, X, Y, 0.25) for r in rects], axis=0)
    sure = ~unsure & (ref > 100)
    assert (coverage[sure] >= 2).sum() > 20  # the projected quads overlap

    def times_darkened(img):
        return np.rint(np.log(np.maximum(img, 1) / np.maximum(ref, 1)) / math.log(S.BLEND_DARKEN)).astype(int)

    assert np.array_equal(times_darkened(once)[sure], np.minimum(coverage, 1)[sure])  # at most once
    assert np.array_equal(times_darkened(many)[sure], coverage[sure])  # without it: once per quad
    single = np.abs(once - ref * S.BLEND_DARKEN) <= 1
    assert np.all(single[sure & (coverage >= 1)])


def test_penumbra_width_matches_similar_triangles(tmp_path):
    size, samples, light_size = 128, 23, 1.0
    meta = S.write_soft_shadows(tmp_path / "p" / "t.jsonl", samples=samples, light_size=light_size, size=size)
    img = run(tmp_path / "p" / "t.jsonl")[0][..., :3].astype(np.int64)
    ref = image(tmp_path, "ref", samples=samples, light_size=light_size, size=size, occluder="none")
    amb = np.array([round(255 * c) for c in S.ambient_colour(S.GROUND_COLOUR)])
    row = size // 2
    px_per_unit = size / (2 * 0.4 * -S.GROUND_Z)  # window pixels per eye unit on the ground
    h = S.OCCLUDER_HALF
    occ_left = to_window([(-h, 0.0, S.OCCLUDER_Z)], size)[0][0]
    cols = np.arange(int(occ_left) - 2)  # left of the occluder's image: the shadow's left edge
    line, lit = img[row, cols], ref[row, cols]
    umbra = np.all(np.abs(line - amb) <= 1, axis=1)
    full = np.all(line == lit, axis=1)
    penumbra = ~umbra & ~full  # some of the samples see the pixel, some do not
    assert umbra.any() and full.any()
    measured = int(penumbra.sum())
    idx = np.nonzero(penumbra)[0]
    assert idx.max() - idx.min() + 1 == measured  # one contiguous run
    # the visible fraction rises monotonically from the umbra to full light across the run
    frac = (line[:, 1] - amb[1]) / (lit[:, 1] - amb[1])
    assert np.all(np.diff(frac[idx.min() - 1:idx.max() + 2]) <= 0.02)
    # similar triangles: the full light's penumbra and the one these samples span
    predicted = S.penumbra_width(light_size) * px_per_unit
    assert predicted == pytest.approx(light_size * 0.8 * 16)
    lx = np.array(meta["light_positions"])[:, 0]
    ratio = (S.OCCLUDER_Z - S.GROUND_Z) / (S.LIGHT_CENTRE[2] - S.OCCLUDER_Z)
    spanned = (lx.max() - lx.min()) * ratio * px_per_unit
    spacing = light_size / math.sqrt(samples) * ratio * px_per_unit
    assert abs(measured - spanned) <= 1.5
    assert abs(measured - predicted) <= 2 + spacing


def test_bad_options_are_errors(tmp_path):
    with pytest.raises(GeneratorError, match="light_size"):
        S.write_soft_shadows(tmp_path / "t.jsonl", light_size=0)
    with pytest.raises(GeneratorError, match="occluder"):
        S.write_soft_shadows(tmp_path / "t.jsonl", occluder="teapot")
    with pytest.raises(GeneratorError, match="beyond the occluder"):
        S.write_soft_shadows(tmp_path / "t.jsonl", light_positions=[(2.0, 0.0, -8.0)])


def test_cli_generates_soft_shadows(tmp_path, capsys):
    out = tmp_path / "s.jsonl"
    assert main(["generate", "soft-shadows", "--samples", "4", "--size", "32", "-o", str(out)]) == 0
    h = read_trace(out).meta
    assert h["technique"] == "soft-shadows" and h["samples"] == 4 and h["size"] == 32
    assert len(run(out)) == 1
    assert main(["generate", "soft-shadows", "--light-size", "0.5", "--light-shape", "disc", "--size", "32",
                 "--samples", "3", "-o", str(out)]) == 0
    assert read_trace(out).meta["light_size"] == 0.5
    capsys.readouterr()
    for bad in (["--light-size", "big"], ["--frames", "3"], ["--light-shape", "round"], ["--bogus", "1"]):
        with pytest.raises(SystemExit) as e:
            code = main(["generate", "soft-shadows", *bad, "-o", str(tmp_path / "x.jsonl")])
            raise SystemExit(code)
        assert e.value.code == 2
        err = capsys.readouterr().err.strip()
        assert err and "\n" not in err
