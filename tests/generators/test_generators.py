"""Trace generators: they read back and run, are deterministic, and have their techniques' defining properties."""

import argparse
from fractions import Fraction
from pathlib import Path

import numpy as np
import pytest

from archsim.core.config import ACCUM_PRESETS, load_config
from archsim.core.errors import ArchsimError
from archsim.core.fixedpoint import Rounding, round_fraction
from archsim.generators import GeneratorError
from archsim.generators import antialias as AA
from archsim.generators import cli as GC
from archsim.generators import motion as M
from archsim.generators import scenes as S
from archsim.machine import Machine
from archsim.core.trace import read_trace

ROOT = Path(__file__).resolve().parents[2]
VGX = load_config(ROOT / "configs" / "vgx.toml")
FRAC = ACCUM_PRESETS["vgx"]["weight_frac_bits"]
SMALL = {"squares": 24}  # a checkerboard that is quick at 32-64 pixels


def run(path):
    """(frames, machine) of a trace run on the VGX config."""
    frames = []
    machine = Machine(VGX, read_trace(path))
    machine.run(lambda i, rgba: frames.append(rgba.copy()))
    return frames, machine


def files(path: Path) -> tuple[bytes, bytes | None]:
    npz = path.with_suffix(".npz")
    return path.read_bytes(), npz.read_bytes() if npz.exists() else None


GENERATORS = {
    "antialias-box": lambda p, seed: AA.write_antialias(p, samples=4, seed=seed, size=32, scene_options=SMALL),
    "antialias-gaussian": lambda p, seed: AA.write_antialias(p, "polygons", samples=5, filter="gaussian",
                                                             pattern="relaxation", seed=seed, size=32,
                                                             pattern_options={"iterations": 30}),
    "antialias-importance": lambda p, seed: AA.write_antialias(p, "polygons", samples=4, filter="importance",
                                                               seed=seed, size=32),
    "motion-blur": lambda p, seed: M.write_motion_blur(p, frames=5, size=32, shutter="jittered", seed=seed),
    "moving-average": lambda p, seed: M.write_moving_average(p, window=3, steps=2, size=32),
}
RANDOM = {"antialias-box", "antialias-gaussian", "antialias-importance", "motion-blur"}


@pytest.mark.parametrize("name", sorted(GENERATORS))
def test_every_generator_reads_back_runs_and_is_deterministic(name, tmp_path):
    gen = GENERATORS[name]
    a, b, c = tmp_path / "a" / "t.jsonl", tmp_path / "b" / "t.jsonl", tmp_path / "c" / "t.jsonl"
    meta = gen(a, 0)
    gen(b, 0)
    assert files(a) == files(b)  # the same seed: identical trace and .npz
    trace = read_trace(a)
    assert trace.meta["technique"] == meta["technique"]
    frames, machine = run(a)
    assert len(frames) == (meta["steps"] + 1 if name == "moving-average" else 1)
    assert frames[0].shape == (32, 32, 4) and frames[0][..., :3].any()
    if name in RANDOM:
        gen(c, 1)
        assert files(c)[0] != files(a)[0]


def test_antialias_meta_records_the_technique(tmp_path):
    meta = AA.write_antialias(tmp_path / "t.jsonl", samples=4, pattern="relaxation", seed=3, size=32,
                              scene_options=SMALL, pattern_options={"iterations": 20})
    h = read_trace(tmp_path / "t.jsonl").meta
    for key in ("technique", "pattern", "filter", "samples", "seed", "offsets", "weights", "return_scale"):
        assert h[key] == meta[key]
    assert (h["technique"], h["pattern"], h["filter"], h["samples"], h["seed"]) == ("antialias", "relaxation",
                                                                                  "box", 4, 3)
    assert len(h["offsets"]) == 4 and h["weights"] == [1.0] * 4 and h["return_scale"] == 0.25


# ------------------------------------------------------------------------------ sub-pixel offsets


def edge_scene() -> S.Scene:
    """A white quad whose left edge is at window x = 10.1, its bottom edge at y = 12.1, of a 32-pixel window.

    The VGX snaps vertices to 1/8 pixel (geometry.subpixel_bits = 3): 10.1 + d for the offsets tested
    stays at least 1/8 pixel from every pixel centre after snapping, so no sample is a tie.
    """
    d, size = 2.0, 32
    x = (10.1 / size * 2 - 1) * d  # frustum +-1 at near 1: window x -> eye x at depth d
    y = (12.1 / size * 2 - 1) * d
    v = np.array([(x, y, -d), (0.9 * d, y, -d), (0.9 * d, 0.9 * d, -d), (x, 0.9 * d, -d)])
    return S.Scene("edge", v, np.ones((4, 3)), np.array([0, 1, 2, 0, 2, 3], np.int32),
                   (-1.0, 1.0, -1.0, 1.0, 1.0, 10.0), depth_test=False)


@pytest.mark.parametrize("d", [0.0, 0.25, 0.5, 0.75, 1.0, 1.5])
def test_a_subpixel_offset_moves_the_image_by_that_fraction_of_a_pixel(d, tmp_path):
    AA.write_point_sampled(tmp_path / "t.jsonl", edge_scene(), size=32, offset=(d, d))
    img = run(tmp_path / "t.jsonl")[0][0][..., 0]
    # Point sampling at pixel centres i + 1/2: the edge at 10.1 + d covers columns with i + 1/2 > 10.1 + d.
    first = int(np.ceil(10.1 + d - 0.5))
    row = img[20]
    assert row[first] == 255 and row[first - 1] == 0
    col = img[:, 20]  # the bottom edge at 12.1 + d likewise, in y (rows bottom to top)
    assert col[int(np.ceil(12.1 + d - 0.5))] == 255 and col[int(np.ceil(12.1 + d - 0.5)) - 1] == 0


def test_a_whole_pixel_offset_shifts_the_image_by_one_pixel(tmp_path):
    AA.write_point_sampled(tmp_path / "a.jsonl", "polygons", size=48)
    AA.write_point_sampled(tmp_path / "b.jsonl", "polygons", size=48, offset=(1.0, 0.0))
    a, b = run(tmp_path / "a.jsonl")[0][0], run(tmp_path / "b.jsonl")[0][0]
    assert np.array_equal(b[:, 1:], a[:, :-1])


def test_the_checkerboard_at_one_sample_is_the_point_sampled_render(tmp_path):
    AA.write_antialias(tmp_path / "a.jsonl", samples=1, pattern="regular", size=64, scene_options=SMALL)
    AA.write_point_sampled(tmp_path / "p.jsonl", "checkerboard", size=64, scene_options=SMALL)
    a, p = run(tmp_path / "a.jsonl")[0][0], run(tmp_path / "p.jsonl")[0][0]
    assert np.array_equal(a, p) and 0 < a[..., 0].mean() < 255


# ------------------------------------------------------------------------------ weights


def accum_values(path, op):
    return [c["value"] for c in read_trace(path).commands if c.name == "accum" and c["op"] == op]


def hw(v: float) -> Fraction:
    """A weight or scale as the vgx hardware holds it (16 fraction bits, nearest, ties away)."""
    return Fraction(round_fraction(Fraction(v) * 2**FRAC, Rounding.NEAREST_AWAY), 2**FRAC)


@pytest.mark.parametrize("n", [1, 3, 16, 23, 128, 129, 200, 256, 1000])
def test_box_weights_in_the_trace_sum_to_one_within_the_format(n, tmp_path):
    path = tmp_path / "t.jsonl"
    AA.write_antialias(path, "polygons", samples=n, pattern="random", size=16)
    weights, (scale,) = accum_values(path, "accumulate"), accum_values(path, "return")
    assert len(weights) == n
    if n <= 128:  # section 3.3: weight 1, return 1/n (n frames of white fit in signed 16 bits)
        assert weights == [1.0] * n and scale == 1.0 / n
        total = sum(map(hw, weights)) * hw(scale)
        assert abs(total - 1) <= Fraction(n, 2 ** (FRAC + 1))  # half an LSB of the format per pass
    else:  # the largest weight near 128/n whose n rounded white operands fit, and white returns white
        (w,) = set(weights)
        assert hw(w) == Fraction(w) and 0.99 * 128 / n <= w <= 128 / n
        white = n * AA.white_operand(AA.accum_config("vgx"), w)
        above = w + 2**-FRAC  # the next weight up is beyond 128/n or overflows
        assert white <= 32767 and (above > 128 / n or n * AA.white_operand(AA.accum_config("vgx"), above) > 32767)
        assert round(white * hw(scale)) == 255


@pytest.mark.parametrize("preset", [p for p in ACCUM_PRESETS if ACCUM_PRESETS[p]["arithmetic"] == "fixed"])
def test_equal_weights_return_n_frames_of_white_as_white_for_every_n_to_1024(preset):
    """Every n, not a sample: the return scale's own rounding is what loses white (re-24 with a 16-bit
    scale returned 253 from n = 300 on), so each n is run through the buffer's RETURN arithmetic."""
    from archsim.memory.accumulation_buffer import FixedArithmetic
    cfg = AA.accum_config(preset)
    arith = FixedArithmetic(cfg)
    lost = []
    for n in range(1, 1025):
        weights, scale, _ = AA.equal_weights(n, cfg)
        white = n * int(arith.operands(np.array([255]), weights[0])[0][0])
        assert white <= arith.fmt.hi, n
        if arith.return_bytes(np.array([white], np.int64), scale)[0][0] != 255:
            lost.append(n)
    assert lost == []


def test_equal_weights_refuse_a_weight_that_adds_nothing():
    """re-12 holds 8 frames of white: at 4112 passes the weight that fits rounds white's product to 0,
    which is a clear generator error, not a division by zero."""
    with pytest.raises(GeneratorError, match="4112 passes.*adds nothing for full white"):
        AA.equal_weights(4112, AA.accum_config("re-12"))


@pytest.mark.parametrize("n", [4, 16, 23])
def test_gaussian_weights_in_the_trace_are_hardware_exact_and_sum_to_one(n, tmp_path):
    path = tmp_path / "t.jsonl"
    meta = AA.write_antialias(path, "polygons", samples=n, filter="gaussian", size=16)
    weights, (scale,) = accum_values(path, "accumulate"), accum_values(path, "return")
    # scaled to the 128 frames of white the vgx buffer holds, so that each pass keeps its colour's bits
    assert scale == 1.0 / 128 and all(hw(w) == Fraction(w) for w in weights)
    assert sum(map(Fraction, weights)) * Fraction(scale) == 1
    offsets = np.array(meta["offsets"])
    assert np.abs(offsets).max() <= 1.5 and np.abs(offsets).max() > 0.5  # spread over the 3x3 support
    centre = np.argmin(np.hypot(*offsets.T))
    assert weights[centre] == max(weights)


@pytest.mark.parametrize("n", [4, 16])
def test_convolution_kernels_in_the_trace_are_hardware_exact_and_sum_to_one(n, tmp_path):
    path = tmp_path / "t.jsonl"
    meta = AA.write_antialias(path, "polygons", samples=n, filter="convolution", size=16)
    kernels = [c["kernel"] for c in read_trace(path).commands if c.name == "accum_convolve"]
    (scale,) = accum_values(path, "return")
    assert len(kernels) == n and not accum_values(path, "accumulate") and all(len(k) == 9 for k in kernels)
    # the weights total the frames of white that fit, less the 9 n roundings' worst case (1 LSB each)
    total = AA.safe_total(AA.accum_config("vgx"), 9 * n)
    assert total == min(128, (32767 - 9 * n) // 255) and scale == 1.0 / total
    assert all(hw(w) == Fraction(w) for k in kernels for w in k)
    assert sum(Fraction(w) for k in kernels for w in k) == total  # exactly; RETURN then scales by 1/total
    assert meta["weights"] == [list(k) for k in kernels]
    # each pass's kernel is the Gaussian at (tap - offset): its largest tap is the one nearest the offset
    for k, (dx, dy) in zip(kernels, meta["offsets"]):
        j, i = divmod(int(np.argmax(k)), 3)
        assert (i - 1, j - 1) == (int(np.rint(dx)), int(np.rint(dy)))


def test_convolution_equals_the_first_way_on_the_same_samples(tmp_path):
    # Section 3.4's third way with a regular 2x2 pattern puts samples at tap - offset: the regular 6x6
    # grid over [-1.25, 1.25]^2, which is where the first way puts a regular 6x6 pattern spread over
    # the 3x3-pixel support (radius 1.5). Both weigh each sample by its Gaussian, normalised over all:
    # the images agree inside the window up to the roundings (the border pixels read replicated
    # neighbours in the third way, real samples in the first).
    AA.write_antialias(tmp_path / "c.jsonl", "polygons", samples=4, pattern="regular", filter="convolution",
                       size=32)
    AA.write_antialias(tmp_path / "g.jsonl", "polygons", samples=36, pattern="regular", filter="gaussian",
                       size=32)
    conv, gauss = (run(tmp_path / f"{k}.jsonl")[0][0][1:-1, 1:-1, :3].astype(int) for k in ("c", "g"))
    assert np.abs(conv - gauss).max() <= 2
    assert len(np.unique(conv)) > 8  # edges are filtered: many levels, not a point-sampled image


# ------------------------------------------------------------------------------ motion blur


@pytest.mark.parametrize("frames", [2, 23, 128])
def test_a_static_scene_is_unchanged_by_motion_blur_bit_for_bit(frames, tmp_path):
    # Exact for N <= 128 on vgx: weight 1 sums exact LSBs, RETURN 1/N rounds N c back to c (motion.py).
    M.write_motion_blur(tmp_path / "one.jsonl", frames=1, travel=0.0, size=32)
    M.write_motion_blur(tmp_path / "n.jsonl", frames=frames, travel=0.0, size=32)
    one, n = run(tmp_path / "one.jsonl")[0][0], run(tmp_path / "n.jsonl")[0][0]
    assert np.array_equal(one, n)
    assert len(np.unique(one[..., :3])) > 3  # the square's two colours, the bar and the background


def test_a_moving_square_blurs_and_the_bar_stays_sharp(tmp_path):
    M.write_motion_blur(tmp_path / "s.jsonl", frames=1, travel=0.0, size=32)
    M.write_motion_blur(tmp_path / "m.jsonl", frames=23, travel=0.25, size=32)
    s, m = run(tmp_path / "s.jsonl")[0][0], run(tmp_path / "m.jsonl")[0][0]
    assert np.array_equal(s[:8], m[:8])  # the static bar (lower quarter) is the same
    row = m[16, :, 0].astype(int)
    assert len(np.unique(row)) > len(np.unique(s[16, :, 0])) + 3  # intermediate levels: a ramp


@pytest.mark.parametrize("window,steps", [(4, 3), (8, 5)])
def test_the_moving_average_equals_a_fresh_sum_of_the_last_frames_bit_for_bit(window, steps, tmp_path):
    M.write_moving_average(tmp_path / "avg.jsonl", window=window, steps=steps, speed=0.03, size=32)
    M.write_window_sum(tmp_path / "ref.jsonl", first=steps, window=window, speed=0.03, size=32)
    frames, avg = run(tmp_path / "avg.jsonl")
    ref_frames, ref = run(tmp_path / "ref.jsonl")
    assert len(frames) == steps + 1
    assert np.array_equal(avg.accum.memory, ref.accum.memory)
    assert np.array_equal(frames[-1], ref_frames[0])
    assert not np.array_equal(frames[0], frames[-1])  # it did move
    # One displayed image per two frames drawn after the first window.
    cmds = read_trace(tmp_path / "avg.jsonl").commands
    draws = [c for c in cmds if c.name == "draw_elements"]
    assert len(draws) == 2 * (window + 2 * steps)  # static and moving part per frame
    assert [c["value"] for c in cmds if c.name == "accum" and c["op"] == "accumulate"][window:] == [-1.0, 1.0] * steps


def test_a_fresh_window_sum_is_what_the_moving_average_starts_with(tmp_path):
    M.write_moving_average(tmp_path / "avg.jsonl", window=4, steps=0, size=32)
    M.write_window_sum(tmp_path / "ref.jsonl", first=0, window=4, size=32)
    assert np.array_equal(run(tmp_path / "avg.jsonl")[1].accum.memory, run(tmp_path / "ref.jsonl")[1].accum.memory)


# ------------------------------------------------------------------------------ refusals and the CLI


def test_the_convolution_filter_is_refused_for_mesa_arithmetic(tmp_path):
    with pytest.raises(GeneratorError, match="convolution.*'gl-mesa'.*does not have"):
        AA.write_antialias(tmp_path / "t.jsonl", filter="convolution", size=16, accum="gl-mesa")
    assert not (tmp_path / "t.jsonl").exists()


@pytest.mark.parametrize("call,match", [
    (lambda p: AA.write_antialias(p, filter="tent"), "unknown filter value 'tent'"),
    (lambda p: AA.write_antialias(p, pattern="poisson"), "unknown pattern value 'poisson'"),
    (lambda p: AA.write_antialias(p, scene="teapot"), "unknown scene 'teapot'"),
    (lambda p: AA.write_antialias(p, scene_options={"sqaures": 4}), "no option 'sqaures'"),
    (lambda p: AA.write_antialias(p, samples=0), "samples"),
    (lambda p: AA.write_antialias(p, accum="ibm"), "unknown accum value 'ibm'"),
    (lambda p: AA.write_antialias(p, filter="importance", pattern="regular"), "importance"),
    (lambda p: M.write_motion_blur(p, shutter="open"), "shutter"),
    (lambda p: M.write_motion_blur(p, travel=float("nan")), "travel"),
    (lambda p: M.write_moving_average(p, window=0), "window"),
])
def test_bad_generator_options_are_one_line_errors(call, match, tmp_path):
    with pytest.raises(GeneratorError, match=match) as e:
        call(tmp_path / "t.jsonl")
    assert "\n" not in str(e.value) and isinstance(e.value, ArchsimError)


def cli(argv):
    p = argparse.ArgumentParser(prog="archsim")
    GC.add_parser(p.add_subparsers(dest="command"))
    args, unknown = p.parse_known_args(argv)
    return GC.run(args, unknown)


def test_cli_writes_the_same_trace_as_the_api(tmp_path):
    meta = cli(["generate", "antialias", "-o", str(tmp_path / "c" / "t.jsonl"), "--size", "32", "--samples", "4",
                "--squares", "24", "--seed", "5"])
    AA.write_antialias(tmp_path / "a" / "t.jsonl", samples=4, size=32, seed=5, scene_options=SMALL)
    assert files(tmp_path / "c" / "t.jsonl") == files(tmp_path / "a" / "t.jsonl")
    assert "weight 1, return 1/4" in GC.summary(meta, "c.jsonl")
    cli(["generate", "moving-average", "-o", str(tmp_path / "m.jsonl"), "--size", "32", "--window", "3"])
    cli(["generate", "motion-blur", "-o", str(tmp_path / "b.jsonl"), "--size", "32", "--frames", "3"])
    assert read_trace(tmp_path / "m.jsonl").meta["window"] == 3
    assert read_trace(tmp_path / "b.jsonl").meta["frames"] == 3


@pytest.mark.parametrize("argv,match", [
    (["generate", "blur", "-o", "x.jsonl"], "unknown technique 'blur'.*motion-blur"),
    (["generate", "-o", "x.jsonl"], "give a TECHNIQUE"),
    (["generate", "antialias"], "-o TRACE"),
    (["generate", "antialias", "-o", "x.jsonl", "--filter", "gauss"], "did you mean 'gaussian'"),
    (["generate", "antialias", "-o", "x.jsonl", "--samples", "many"], "--samples must be an integer"),
    (["generate", "motion-blur", "-o", "x.jsonl", "--samples", "4"], "--samples does not apply"),
    (["generate", "motion-blur", "-o", "x.jsonl", "--frams", "4"], "unrecognized.*did you mean '--frames'"),
    (["generate", "antialias", "-o", "x.jsonl", "--scene", "polygons", "--squares", "4"], "--squares"),
])
def test_cli_errors_are_one_line_generator_errors(argv, match, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    with pytest.raises(GeneratorError, match=match) as e:
        cli(argv)
    assert "\n" not in str(e.value)
    assert not (tmp_path / "x.jsonl").exists()


def test_cli_help_explains_every_option(capsys):
    with pytest.raises(SystemExit) as e:
        cli(["generate", "--help"])
    assert e.value.code == 0
    text = capsys.readouterr().out
    p = argparse.ArgumentParser(prog="archsim")
    g = GC.add_parser(p.add_subparsers())
    for action in g._actions:
        assert action.help, action.dest
        for opt in action.option_strings:
            assert opt in text


def test_interleave_gives_the_passes_the_interleaved_multisample_offsets(tmp_path):
    """Both methods at once: the antialias and all-at-once passes' sub-pixel offsets are the multisample
    table scaled to interleave with the framebuffer's samples (patterns.multisample), in the trace."""
    from archsim.generators import all_at_once as A
    from archsim.generators import patterns as P

    want = P.make("multisample", 4, interleave=4)
    meta = AA.write_antialias(tmp_path / "a.jsonl", "polygons", samples=4, pattern="multisample", interleave=4, size=16)
    assert np.array_equal(np.array(meta["offsets"]), want)
    assert meta["pattern_options"] == {"interleave": 4}
    plain = AA.write_antialias(tmp_path / "b.jsonl", "polygons", samples=4, pattern="multisample", size=16)
    assert np.array_equal(np.array(plain["offsets"]), P.make("multisample", 4)) and plain["pattern_options"] == {}
    meta = A.write_all_at_once(tmp_path / "c.jsonl", samples=4, subpixel_pattern="multisample", interleave=4, size=16)
    got = np.array(meta["subpixel_offsets"])
    assert meta["interleave"] == 4 and sorted(map(tuple, got)) == sorted(map(tuple, want))  # in an order of its own
