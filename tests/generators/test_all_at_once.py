"""all_at_once (section 4.4, Figure 11): every pass varies sub-pixel offset, time, lens and light point together."""

import json
from pathlib import Path

import numpy as np
import pytest

from archsim.tools.cli import main as cli_main
from archsim.core.config import load_config
from archsim.generators import GeneratorError
from archsim.generators import all_at_once as A
from archsim.machine import Machine
from archsim.core.trace import read_trace

ROOT = Path(__file__).resolve().parents[2]
VGX = load_config(ROOT / "configs" / "vgx.toml")


def _image(path):
    frames = []
    Machine(VGX, read_trace(path)).run(lambda i, rgba: frames.append(rgba.copy()))
    assert len(frames) == 1
    return frames[0]


def test_trace_reads_runs_and_is_deterministic(tmp_path):
    m1 = A.write_all_at_once(tmp_path / "a.jsonl", samples=6, size=32, seed=3)
    m2 = A.write_all_at_once(tmp_path / "b.jsonl", samples=6, size=32, seed=3)
    assert m1 == m2
    assert (tmp_path / "a.jsonl").read_text().replace("b.npz", "a.npz") == \
        (tmp_path / "b.jsonl").read_text().replace("b.npz", "a.npz")
    trace = read_trace(tmp_path / "a.jsonl")
    names = [c.name for c in trace.commands]
    assert names.count("genwindow") == 6 and names.count("swap") == 1
    assert [c.args["op"] for c in trace.commands if c.name == "accum"] == ["accumulate"] * 6 + ["return"]
    assert np.array_equal(_image(tmp_path / "a.jsonl"), _image(tmp_path / "b.jsonl"))
    m3 = A.write_all_at_once(tmp_path / "c.jsonl", samples=6, size=32, seed=4)
    assert m3["subpixel_offsets"] != m1["subpixel_offsets"]


def test_zero_spread_one_sample_equals_the_plain_single_pass(tmp_path):
    A.write_all_at_once(tmp_path / "a.jsonl", samples=1, size=48, travel=0.0, aperture=0.0, light_size=0.0)
    A.write_single_pass(tmp_path / "s.jsonl", size=48)
    one, plain = _image(tmp_path / "a.jsonl"), _image(tmp_path / "s.jsonl")
    assert np.array_equal(one[..., :3], plain[..., :3])
    assert len(np.unique(plain[..., :3].reshape(-1, 3), axis=0)) > 4  # ground, shadows, three objects


def test_blur_changes_the_image(tmp_path):
    A.write_all_at_once(tmp_path / "a.jsonl", samples=8, size=48)
    A.write_single_pass(tmp_path / "s.jsonl", size=48)
    assert not np.array_equal(_image(tmp_path / "a.jsonl"), _image(tmp_path / "s.jsonl"))


def test_each_quantity_has_its_own_independent_pattern(tmp_path):
    m = A.write_all_at_once(tmp_path / "a.jsonl", samples=16, size=32)
    assert m["seeds"] == {"subpixel": 0, "lens": 1, "light": 2}
    units = {k: np.array(m[f"{k}_unit"]) for k in ("subpixel", "lens", "light")}
    times = np.array(m["times"])
    assert np.allclose(np.diff(times), 1 / 16)  # the paper's equal steps
    seqs = {"time": times, **{f"{k}_{a}": u[:, i] for k, u in units.items() for i, a in enumerate("xy")}}
    keys = list(seqs)
    for i, a in enumerate(keys):
        for b in keys[i + 1:]:
            assert not np.allclose(seqs[a], seqs[b]), (a, b)
            if a.split("_")[0] != b.split("_")[0]:  # across quantities: not (strongly) correlated
                assert abs(np.corrcoef(seqs[a], seqs[b])[0, 1]) < 0.8, (a, b)
    # the mapped per-pass offsets are all different sequences too
    assert len({json.dumps(m[k]) for k in ("subpixel_offsets", "lens_offsets", "light_positions")}) == 3
    assert len(set(m["occluder_x"])) == 16


def test_a_jittered_pattern_is_reordered_so_it_does_not_follow_time():
    s = A.pass_samples(16, 0, "jittered", "relaxation", "relaxation")
    assert abs(np.corrcoef(s["subpixel"][:, 1], s["times"])[0, 1]) < 0.8


def test_bad_values_are_errors(tmp_path):
    for kw in ({"samples": 0}, {"aperture": -1.0}, {"light_size": float("nan")}, {"lens": "hexagon"},
               {"subpixel_pattern": "nope"}, {"focal_distance": 0.0}, {"travel": "far"}, {"samples": 5000}, {"accum": "nope"}):
        with pytest.raises(GeneratorError):
            A.write_all_at_once(tmp_path / "x.jsonl", size=16, **kw)


def test_cli_generates_and_bad_option_is_one_line(tmp_path, capsys):
    out = tmp_path / "t.jsonl"
    assert cli_main(["generate", "all-at-once", "--samples", "4", "--size", "32", "-o", str(out)]) in (0, None)
    assert "all-at-once" in capsys.readouterr().out
    meta = read_trace(out).meta
    assert meta["technique"] == "all-at-once" and meta["samples"] == 4
    # --normal-spread reaches the writer (the command line once dropped it): the glossy, tilted ground
    assert cli_main(["generate", "all-at-once", "--samples", "4", "--size", "32", "--normal-spread", "10",
                     "-o", str(out)]) == 0
    meta = read_trace(out).meta
    assert meta["normal_spread"] == 10.0 and len(meta["ground_normals"]) == 4
    capsys.readouterr()
    for args in (["--sampels", "4"], ["--filter", "box"], ["--aperture", "wide"], ["--normal-spread", "100"]):
        try:
            code = cli_main(["generate", "all-at-once", *args, "-o", str(tmp_path / "bad.jsonl")])
        except SystemExit as e:
            code = e.code
        err = capsys.readouterr().err.strip().splitlines()
        assert code == 2 and len(err) == 1 and "Traceback" not in err[0], (args, err)
    assert not (tmp_path / "bad.jsonl").exists()


# ------------------------------------------------------------------ anisotropic reflection (section 5)

def _luminance(tmp_path, spread, name):
    # only the normals vary: no motion, lens or light spread, so any difference is the highlight's
    A.write_all_at_once(tmp_path / name, samples=16, size=128, normal_spread=spread, travel=0.0, aperture=0.0,
                        light_size=0.0)
    return _image(tmp_path / name)[..., :3].astype(int).sum(axis=2)


def test_distributed_normals_streak_the_highlight_along_x_only(tmp_path):
    still = _luminance(tmp_path, 0.0, "s.jsonl")
    y0, x0 = np.unravel_index(np.argmax(still), still.shape)
    # the glossy ground's highlight lies under the light (x = 2 eye units, y = 0): right of the centre
    assert abs(y0 - 64) <= 2 and x0 > 80
    bands = {}
    for spread in (4.0, 10.0):
        d = _luminance(tmp_path, spread, f"a{spread}.jsonl") - still
        gained = np.clip(d, 0, None)
        across_x = gained[y0 - 2:y0 + 3].sum()  # the row band through the highlight
        across_y = gained[:, x0 - 2:x0 + 3].sum() - gained[y0 - 2:y0 + 3, x0 - 2:x0 + 3].sum()
        assert d[y0, x0] < 0 and across_x > 0 and across_y == 0, (spread, d[y0, x0], across_x, across_y)
        bands[spread] = across_x
    assert bands[10.0] > bands[4.0]  # a wider spread carries more of the highlight sideways


def test_normal_spread_tilts_about_y_in_equal_steps(tmp_path):
    meta = A.write_all_at_once(tmp_path / "a.jsonl", samples=8, size=32, normal_spread=14.0)
    n = np.array(meta["ground_normals"])
    tilts = np.degrees(np.arctan2(n[:, 0], n[:, 2]))
    assert np.allclose(n[:, 1], 0) and np.allclose(np.linalg.norm(n, axis=1), 1)
    assert np.allclose(np.sort(tilts), 14.0 * ((np.arange(8) + 0.5) / 8 - 0.5))
    assert not np.allclose(tilts, np.sort(tilts))  # in an order of their own, not tied to the pass index
    assert A.write_all_at_once(tmp_path / "b.jsonl", samples=8, size=32)["ground_normals"] is None
    with pytest.raises(GeneratorError, match="normal_spread"):
        A.write_all_at_once(tmp_path / "c.jsonl", samples=8, size=32, normal_spread=-1.0)
