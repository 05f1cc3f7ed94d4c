"""`archsim run` end to end, and bad input: one line, non-zero exit, no traceback, nothing written."""

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from archsim.tools.cli import main
from archsim.core.config import load_config
from archsim.core.outputs import read_png
from archsim.core.trace import TraceWriter

ROOT = Path(__file__).resolve().parents[2]
VGX = str(ROOT / "configs" / "vgx.toml")
DEMO = str(ROOT / "traces" / "accum-demo.jsonl")


def run_cli(*args, cwd=None):
    """The installed command line in a subprocess, as a user runs it."""
    return subprocess.run([sys.executable, "-m", "archsim", *args], capture_output=True, text=True, cwd=cwd)


def make_trace(path, window=(8, 4), build=None):
    with TraceWriter(path, window) as w:
        build(w)
    return str(path)


def test_quickstart_run_writes_frames_stats_and_resolved_config(tmp_path):
    out = tmp_path / "demo"
    r = run_cli("run", VGX, DEMO, "-o", str(out))
    assert r.returncode == 0, r.stderr
    assert "frames      2 written" in r.stdout and "accum" in r.stdout
    assert sorted(p.name for p in out.iterdir()) == ["config.resolved.toml", "frame-0000.png", "frame-0001.png",
                                                      "stats.json", "stats.txt"]
    stats = json.loads((out / "stats.json").read_text())
    assert (stats["format"], stats["version"]) == ("archsim-stats", 2)
    assert stats["totals"]["accumulation_buffer.accumulate_ops"] == 18
    assert stats["totals"]["accumulation_buffer.accumulate_pixels"] == 18 * 256 * 256
    assert stats["schema"]["memory.accum.bytes_read"]["unit"] == "bytes"
    assert [f["image"] for f in stats["frames"]] == ["frame-0000.png", "frame-0001.png"]
    per_frame = sum(f["stats"]["accumulation_buffer.accumulate_ops"] for f in stats["frames"])
    assert per_frame == 18
    # timing: every name has a schema entry; frames and passes add up to the run
    for name in stats["totals"]:
        assert name in stats["schema"], name
    assert stats["totals"]["timing.ticks"] == sum(f["timing"]["timing.ticks"] for f in stats["frames"])
    assert [len(f["passes"]) for f in stats["frames"]] == [16, 2]
    for frame in stats["frames"]:
        t = frame["timing"]
        assert sum(p["stats"]["timing.ticks"] for p in frame["passes"]) <= t["timing.ticks"]
        cfg = load_config(VGX)
        for unit, section in (("geometry_engine", cfg.geometry_engine), ("image_engine[7]", cfg.image_engine)):
            parts = sum(t[f"{unit}.{s}_cycles"] for s in ("busy", "stalled", "starved", "idle"))
            assert parts == pytest.approx(t["timing.seconds"] * section.clock_mhz * 1e6)  # its own clock's cycles
    assert "time " in r.stdout and "bottleneck" in r.stdout
    assert load_config(out / "config.resolved.toml") == load_config(VGX)


def test_demo_frame_is_the_box_filtered_card(tmp_path):
    # The first frame is the mean of 16 shifted copies: check it against numpy's own average.
    sys.path.insert(0, str(ROOT / "traces"))
    try:
        from make_accum_demo import test_card
    finally:
        sys.path.pop(0)
    assert main(["run", VGX, DEMO, "-o", str(tmp_path / "o")]) == 0
    card = test_card().astype(np.int64)
    total = np.zeros_like(card)
    for dy in range(4):
        for dx in range(4):
            shifted = np.zeros_like(card)
            shifted[..., 3] = 0
            shifted[dy:, dx:] = card[:256 - dy, :256 - dx]
            total += shifted
    # vgx: integer sums, RETURN 1/16 with 16 fraction bits is exact, ties away from zero
    want = np.floor(total / 16 + 0.5).astype(np.uint8)
    got = read_png(tmp_path / "o" / "frame-0000.png")
    assert np.array_equal(got, want[..., :3])


def test_set_override_reaches_the_resolved_config(tmp_path):
    out = tmp_path / "o"
    assert main(["run", VGX, DEMO, "-o", str(out), "--set", "accum.bits=24", "--set", "accum.colour_frac_bits=8"]) == 0
    cfg = load_config(out / "config.resolved.toml")
    assert (cfg.accum.bits, cfg.accum.colour_frac_bits) == (24, 8)
    assert "--set accum.bits=24" in (out / "config.resolved.toml").read_text()
    stats = json.loads((out / "stats.json").read_text())
    assert stats["totals"]["memory.accum.bytes_written"] % 12 == 0  # 4 x 24 bits = 12 bytes per pixel


def test_rerun_replaces_earlier_results(tmp_path):
    out = tmp_path / "o"
    assert main(["run", VGX, DEMO, "-o", str(out)]) == 0
    one = make_trace(tmp_path / "one.jsonl", build=lambda w: w.cmd("swap"))
    assert main(["run", VGX, one, "-o", str(out)]) == 0
    assert sorted(p.name for p in out.iterdir()) == ["config.resolved.toml", "frame-0000.png", "stats.json",
                                                      "stats.txt"]
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")]  # no staging left behind


def bad_input_cases(tmp_path):
    good = make_trace(tmp_path / "good.jsonl", build=lambda w: w.cmd("swap"))
    accum = make_trace(tmp_path / "accum.jsonl", build=lambda w: (w.cmd("accum", "accumulate", 1.0), w.cmd("swap")))
    big = make_trace(tmp_path / "big.jsonl", window=(2000, 8), build=lambda w: w.cmd("swap"))
    geometry = make_trace(tmp_path / "geom.jsonl", build=lambda w: w.cmd("frustum", 0.0, 0.0, -1.0, 1.0, 1.0, 9.0))
    bad_cfg = tmp_path / "bad.toml"
    bad_cfg.write_text("[accum]\nbitz = 16\n")
    bad_trace = tmp_path / "bad.jsonl"
    bad_trace.write_text('{"format": "archsim-trace", "version": 1, "window": [8, 8]}\n["swap", 1]\n')
    blocker = tmp_path / "a-file"
    blocker.write_text("x")
    full = tmp_path / "not-results"
    full.mkdir()
    (full / "notes.txt").write_text("mine")
    return [
        (["run", str(bad_cfg), good], r"bad.toml:2: unknown key accum.bitz \(did you mean 'bits'\?\)"),
        (["run", VGX, good, "--set", "accum.bits=20"], r"--set accum.bits=20: accum.bits: expected one of"),
        (["run", VGX, str(bad_trace)], r"bad.jsonl:2: swap: expected 0 arguments \(none\), got 1"),
        (["run", VGX, str(tmp_path / "none.jsonl")], r"none.jsonl: no such trace file"),
        (["run", VGX, accum, "--set", "accum.implementation=none"],
         r"accum.jsonl:2: accum: the config has no accumulation buffer \(accum.implementation = \"none\"\)"),
        (["run", VGX, big], r"big.jsonl:1: header: window 2000x8 does not fit the 1280x1024 framebuffer"),
        (["run", VGX, geometry], r"geom.jsonl:2: frustum: "),
        (["run", VGX, good, "--set", "framebuffer.double_buffered=false"], None),  # fine: front only
    ], blocker, full, good


def test_bad_input_is_one_line_non_zero_and_writes_nothing(tmp_path):
    cases, blocker, full, good = bad_input_cases(tmp_path)
    for args, pattern in cases:
        out = tmp_path / "out"
        r = run_cli(*args, "-o", str(out)) if "-o" not in args else run_cli(*args)
        if pattern is None:
            assert r.returncode == 0, r.stderr
            continue
        assert r.returncode == 2, (args, r.stdout, r.stderr)
        assert "Traceback" not in r.stderr
        lines = r.stderr.strip().splitlines()
        assert len(lines) == 1 and lines[0].startswith("archsim: error: "), r.stderr
        import re
        assert re.search(pattern, lines[0]), (pattern, lines[0])
        assert not out.exists(), args
        assert not [p for p in tmp_path.iterdir() if p.name.startswith(".out")], "staging left behind"


def test_unwritable_output_folders(tmp_path):
    _, blocker, full, good = bad_input_cases(tmp_path)
    for out, pattern in ((blocker, "output path exists and is not a folder"),
                         (blocker / "sub", "cannot write the output folder"),
                         (full, "output folder is not empty and holds no archsim results")):
        r = run_cli("run", VGX, good, "-o", str(out))
        assert r.returncode == 2 and "Traceback" not in r.stderr
        assert pattern in r.stderr, r.stderr
    assert sorted(p.name for p in full.iterdir()) == ["notes.txt"]


def test_help_says_what_each_command_does():
    r = run_cli("--help")
    assert r.returncode == 0 and "accumulation buffer" in r.stdout
    for sub, phrase in (("run", "frame-NNNN.png"), ("config", "print it as TOML"), ("docs", "configs/README.md")):
        r = run_cli(sub, "--help")
        assert r.returncode == 0 and phrase in r.stdout, sub
    assert run_cli().returncode == 2


def test_config_command_prints_the_resolved_config():
    r = run_cli("config", VGX, "--set", "accum.preset=paper")
    assert r.returncode == 0 and "signed = false" in r.stdout


# ------------------------------------------------------------------------------ machine behaviour


def run_trace(tmp_path, build, window=(8, 4), overrides=()):
    trace = make_trace(tmp_path / "t.jsonl", window, build)
    out = tmp_path / "o"
    assert main(["run", VGX, trace, "-o", str(out), *sum((["--set", o] for o in overrides), [])]) == 0
    frames = sorted(out.glob("frame-*.png"))
    return [read_png(f) for f in frames], json.loads((out / "stats.json").read_text())


def test_draw_pixels_clips_to_the_window_and_honours_the_colour_mask(tmp_path):
    img = np.full((3, 3, 4), 200, np.uint8)

    def build(w):
        w.cmd("clear_color", 0.0, 0.0, 1.0, 1.0)
        w.cmd("clear", ["color"])
        w.cmd("color_mask", True, False, True, True)
        w.cmd("draw_pixels", 6, -1, img)  # hangs over the right and bottom edges
        w.cmd("swap")

    (frame,), stats = run_trace(tmp_path, build)
    assert frame[0, 6].tolist() == [200, 0, 200] and frame[1, 7].tolist() == [200, 0, 200]
    assert frame[2, 6].tolist() == [0, 0, 255] and frame[0, 5].tolist() == [0, 0, 255]
    assert stats["totals"]["framebuffer.draw_pixels_pixels"] == 4


def test_scissor_limits_clear_and_accumulation(tmp_path):
    white = np.full((4, 8, 4), 255, np.uint8)

    def build(w):
        w.cmd("clear", ["color", "accum"])
        w.cmd("draw_pixels", 0, 0, white)
        w.cmd("scissor", 2, 1, 3, 2)
        w.cmd("enable", "scissor_test")
        w.cmd("accum", "accumulate", 0.5)
        w.cmd("disable", "scissor_test")
        w.cmd("accum", "return", 1.0)
        w.cmd("swap")

    (frame,), stats = run_trace(tmp_path, build)
    inside = frame[1:3, 2:5]
    assert np.all(inside == 128)  # 255 * 0.5 = 127.5 -> 128 (ties away from zero)
    assert frame[0, 0].tolist() == [0, 0, 0] and frame[3, 7].tolist() == [0, 0, 0]
    assert stats["totals"]["accumulation_buffer.accumulate_pixels"] == 6


def test_swap_shows_the_back_buffer_and_front_buffer_drawing_shows_at_once(tmp_path):
    red = np.zeros((4, 8, 4), np.uint8)
    red[..., 0] = 255

    def build(w):
        w.cmd("draw_pixels", 0, 0, red)  # into the back buffer
        w.cmd("swap")  # red shows
        w.cmd("swap")  # the old front (black) shows
        w.cmd("swap")  # red again

    frames, stats = run_trace(tmp_path, build)
    assert [int(f[0, 0, 0]) for f in frames] == [255, 0, 255]
    assert stats["totals"]["framebuffer.swaps"] == 3


def test_accumulation_memory_exists_only_when_a_trace_uses_it(tmp_path):
    _, stats = run_trace(tmp_path, lambda w: (w.cmd("clear", ["color", "depth", "stencil"]), w.cmd("swap")))
    assert not any(k.startswith("accumulation_buffer.") for k in stats["totals"])
    assert stats["totals"]["memory.depth.bytes_written"] == 8 * 4 * 3  # 24-bit z
    assert stats["totals"]["memory.stencil.bytes_written"] == 8 * 4


def test_draw_pixels_with_fragment_operations_enabled_is_refused(tmp_path):
    img = np.zeros((1, 1, 4), np.uint8)
    trace = make_trace(tmp_path / "t.jsonl", build=lambda w: (w.cmd("enable", "depth_test"),
                                                             w.cmd("draw_pixels", 0, 0, img), w.cmd("swap")))
    r = run_cli("run", VGX, trace, "-o", str(tmp_path / "o"))
    assert r.returncode == 2 and "t.jsonl:3: draw_pixels: depth_test is enabled" in r.stderr
    assert not (tmp_path / "o").exists()


def test_summary_shows_the_raster_work(tmp_path):
    r = run_cli("run", VGX, str(ROOT / "traces" / "lit-mesh.jsonl"), "-o", str(tmp_path / "o"))
    assert r.returncode == 0, r.stderr
    assert "triangles set up" in r.stdout and "per span processor" in r.stdout
    assert "(frame-0000.png)" in r.stdout


def test_generate_writes_a_trace_that_runs(tmp_path):
    trace = tmp_path / "aa.jsonl"
    r = run_cli("generate", "antialias", "--samples", "4", "--size", "32", "-o", str(trace))
    assert r.returncode == 0, r.stderr
    assert trace.exists() and "4 jittered samples" in r.stdout
    r = run_cli("run", VGX, str(trace), "-o", str(tmp_path / "o"))
    assert r.returncode == 0, r.stderr
    assert "accumulate 4" in r.stdout


def test_generate_bad_options_are_one_line_errors(tmp_path):
    for args, pattern in ((["antialias", "--sampels", "4"], "did you mean '--samples'?"),
                          (["antialias", "--filter", "convolve"], "did you mean 'convolution'"),
                          (["blur"], "blur"),
                          (["antialias"], "-o")):
        r = run_cli("generate", *args, *(["-o", str(tmp_path / "t.jsonl")] if args != ["antialias"] else []))
        lines = r.stderr.strip().splitlines()
        assert r.returncode == 2 and len(lines) == 1 and pattern in lines[0], (args, r.stderr)
        assert "Traceback" not in r.stderr
    assert not (tmp_path / "t.jsonl").exists()
    r = run_cli("run", VGX, DEMO, "-o", str(tmp_path / "x"), "--bogus")
    assert r.returncode == 2 and "unrecognized arguments: --bogus" in r.stderr


def test_import_of_a_damaged_capture_is_one_line_and_writes_nothing(tmp_path):
    capture = Path(__file__).resolve().parents[1] / "capture" / "data" / "lighting.trace"
    (tmp_path / "cut.trace").write_bytes(capture.read_bytes()[:5000])
    r = run_cli("import", str(tmp_path / "cut.trace"), "-o", str(tmp_path / "t.jsonl"))
    assert r.returncode == 2 and r.stderr.count("\n") == 1
    assert r.stderr.startswith(f"archsim: error: {tmp_path / 'cut.trace'}: damaged snappy container")
    assert not (tmp_path / "t.jsonl").exists()
    r = run_cli("import", str(capture), "-o", str(tmp_path / "t.jsonl"), "--frames", "0:1")
    assert r.returncode == 0 and "1 frame, 64x64 window" in r.stdout and (tmp_path / "t.jsonl").exists()
