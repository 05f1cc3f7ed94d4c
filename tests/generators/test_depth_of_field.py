"""Depth of field (section 4.2, appendix B): the trace runs, the focal plane stays sharp, and points off it
spread over the circle of confusion that genwindow's matrices predict."""

from pathlib import Path

import numpy as np
import pytest

from archsim.tools.cli import main
from archsim.core.config import load_config
from archsim.generators import GeneratorError
from archsim.generators import depth_of_field as D
from archsim.generators import patterns as P
from archsim.machine import Machine
from archsim.core.trace import read_trace

ROOT = Path(__file__).resolve().parents[2]
VGX = load_config(ROOT / "configs" / "vgx.toml")
SIZE = 64


def run(path):
    frames = []
    Machine(VGX, read_trace(path)).run(lambda i, rgba: frames.append(rgba.copy()))
    return frames


def files(path: Path):
    return path.read_bytes(), path.with_suffix(".npz").read_bytes()


def footprint(image):
    """(x extent, y extent) in pixels of the non-black pixels of an RGBA frame."""
    lit = image[..., :3].any(axis=2)
    ys, xs = np.nonzero(lit)
    assert len(xs), "nothing drawn"
    return xs.max() - xs.min() + 1, ys.max() - ys.min() + 1


def test_trace_reads_runs_and_is_deterministic(tmp_path):
    a, b, c = (tmp_path / k / "t.jsonl" for k in "abc")
    meta = D.write_depth_of_field(a, samples=5, size=32, pattern_options={"iterations": 30})
    D.write_depth_of_field(b, samples=5, size=32, pattern_options={"iterations": 30})
    assert files(a) == files(b)
    D.write_depth_of_field(c, samples=5, size=32, seed=1, pattern_options={"iterations": 30})
    assert files(c)[0] != files(a)[0]
    h = read_trace(a).meta
    assert h["technique"] == "depth-of-field" and h["samples"] == 5 and len(h["lens_offsets"]) == 5
    assert h["lens_offsets"] == meta["lens_offsets"] and h["weights"] == [1.0] * 5 and h["return_scale"] == 0.2
    assert all(np.hypot(x, y) <= meta["aperture"] + 1e-12 for x, y in h["lens_offsets"])  # on the disc
    frames = run(a)
    assert len(frames) == 1 and frames[0].shape == (32, 32, 4) and frames[0][..., :3].any()


def test_the_default_is_figure_9s_23_relaxation_samples():
    offsets = D.lens_offsets(23, "relaxation", 0.15, 0, "disc")
    assert offsets.shape == (23, 2) and np.all(np.hypot(*offsets.T) <= 0.15 + 1e-12)


@pytest.mark.parametrize("lens", [(0.3, 0.0), (-0.25, 0.2), (0.0, -0.4)])
def test_focal_plane_does_not_move_under_lens_offsets(tmp_path, lens):
    # a small square exactly at the focal distance, off the axis so the shear matters
    sc = D.square_scene(4.0, 0.3, centre=(0.9, -0.5))
    ref, moved = tmp_path / "ref.jsonl", tmp_path / "moved.jsonl"
    D.write_depth_of_field(ref, scene=sc, offsets=[[0.0, 0.0]], focal_distance=4.0, subpixel=False, size=SIZE)
    D.write_depth_of_field(moved, scene=sc, offsets=[lens], focal_distance=4.0, subpixel=False, size=SIZE)
    a, b = run(ref)[0], run(moved)[0]
    assert a[..., :3].any()
    assert np.array_equal(a, b)  # bit for bit: the float32 shear cancels to well within a 1/8 pixel snap
    # the same lens offset moves a square off the focal plane
    off = tmp_path / "off.jsonl"
    D.write_depth_of_field(off, scene=sc, offsets=[lens], focal_distance=2.0, subpixel=False, size=SIZE)
    assert not np.array_equal(a, run(off)[0])


@pytest.mark.parametrize("depth,focal,lens", [(2.0, 6.0, "disc"), (10.0, 2.5, "disc"), (3.0, 9.0, "square")])
def test_off_focal_point_spreads_over_the_circle_of_confusion(tmp_path, depth, focal, lens):
    # 1.6 pixels across at 64 pixels: small, but every pass covers at least one pixel centre (a square
    # under a pixel could fall between centres and draw nothing, hiding the footprint's ends)
    half = 0.025 * depth
    aperture = 0.5
    sc = D.square_scene(depth, half)
    path = tmp_path / "t.jsonl"
    meta = D.write_depth_of_field(path, scene=sc, samples=16, pattern="relaxation", aperture=aperture,
                                  focal_distance=focal, subpixel=False, lens=lens, size=SIZE,
                                  pattern_options={"iterations": 100})
    extent = np.array(footprint(run(path)[0]), dtype=float)
    kx, ky = D.blur_pixels_per_eye_unit(sc.frustum, SIZE, depth, focal)
    L = np.array(meta["lens_offsets"])
    spread = np.array([np.ptp(L[:, 0]) * abs(kx), np.ptp(L[:, 1]) * abs(ky)])
    own = 2 * half * SIZE / (2 * depth)  # the square's own width in pixels
    predicted = spread + own
    # the blur is many pixels, and the measured footprint matches within one pixel plus the square's own
    # size (the bound asked for); in fact within one pixel: the union of the passes' squares spans
    # spread + own, and rasterising it by pixel centres gains or loses less than a pixel
    assert spread.min() > 4
    assert np.all(np.abs(extent - predicted) <= 1.0 + own), (extent, predicted)
    assert np.all(np.abs(extent - predicted) <= 1.0), (extent, predicted)
    # and the circle of confusion bounds it: the lens spans at most its diameter
    coc = D.circle_of_confusion(sc.frustum, SIZE, depth, focal, aperture)
    assert np.all(spread <= coc + 1e-9)


def test_one_sample_at_lens_zero_equals_window(tmp_path):
    dof, pin = tmp_path / "dof.jsonl", tmp_path / "pin.jsonl"
    D.write_depth_of_field(dof, offsets=[[0.0, 0.0]], subpixel=False, size=SIZE)
    D.write_pinhole(pin, size=SIZE)
    a, b = run(dof)[0], run(pin)[0]
    assert a[..., :3].any() and np.array_equal(a, b)


def test_circle_of_confusion_formula():
    # n (1/f - 1/z) W / (r - l) per eye unit of lens offset; zero on the focal plane, sign flips across it
    kx, ky = D.blur_pixels_per_eye_unit((-1.0, 1.0, -0.5, 0.5, 1.0, 50.0), 100, 4.0, 2.0)
    assert kx == pytest.approx(1.0 * (0.5 - 0.25) * 100 / 2) and ky == pytest.approx(0.25 * 100 / 1)
    assert D.blur_pixels_per_eye_unit(D.FRUSTUM, 64, 3.0, 3.0) == (0.0, 0.0)
    assert D.blur_pixels_per_eye_unit(D.FRUSTUM, 64, 1.5, 3.0)[0] < 0


def test_bad_arguments_are_generator_errors(tmp_path):
    for kw in ({"aperture": 0}, {"focal_distance": -1}, {"samples": 0}, {"pattern": "relax"}, {"lens": "hex"},
               {"subpixel": 1}):
        with pytest.raises(GeneratorError):
            D.write_depth_of_field(tmp_path / "t.jsonl", size=32, **kw)
    assert not (tmp_path / "t.jsonl").exists()


def test_cli_generate_depth_of_field(tmp_path, capsys):
    out = tmp_path / "dof.jsonl"
    assert main(["generate", "depth-of-field", "--samples", "4", "--size", "32", "--aperture", "0.2",
                 "--focal-distance", "3", "-o", str(out)]) == 0
    assert "depth-of-field" in capsys.readouterr().out
    h = read_trace(out).meta
    assert (h["samples"], h["aperture"], h["focal_distance"], h["size"]) == (4, 0.2, 3.0, 32)
    assert run(out)[0][..., :3].any()
    assert main(["generate", "depth-of-field", "--samples", "4", "--size", "32", "--no-subpixel",
                 "--lens", "square", "-o", str(tmp_path / "b.jsonl")]) == 0
    assert read_trace(tmp_path / "b.jsonl").meta["subpixel"] is False
    capsys.readouterr()
    for args, pattern in ((["--aperture", "-1"], "aperture"), (["--focal-distanse", "3"], "--focal-distance"),
                          (["--frames", "3"], "does not apply"), (["--aperture", "wide"], "number")):
        bad = tmp_path / "bad.jsonl"
        assert main(["generate", "depth-of-field", *args, "-o", str(bad)]) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and pattern in err[0], (args, err)
        assert not bad.exists()


def test_a_jittered_lens_and_a_jittered_subpixel_pattern_are_not_paired_in_cell_order(tmp_path):
    """Both jittered patterns come in cell order (rows bottom to top); each is put in an order of its own,
    so a pass's lens y does not follow its sub-pixel y (it did: 19.4 levels rms at 32x32 and 64 passes,
    against 10 to 12 for the other pairings)."""
    meta = D.write_depth_of_field(tmp_path / "t.jsonl", samples=64, pattern="jittered", subpixel_pattern="jittered",
                                  size=16)
    lens, pix = np.array(meta["lens_offsets"]), np.array(meta["subpixel_offsets"])
    for i in range(2):
        for j in range(2):
            assert abs(np.corrcoef(lens[:, i], pix[:, j])[0, 1]) < 0.5, (i, j)
    # the same points as the patterns give, only reordered
    assert np.allclose(np.sort(pix, axis=0), np.sort(P.make("jittered", 64, 1), axis=0))
    assert meta["order_streams"] == {"subpixel": [0, D.SUBPIXEL_STREAM], "lens": [0, D.LENS_STREAM]}
