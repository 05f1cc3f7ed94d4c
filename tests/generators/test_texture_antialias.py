"""Texture antialiasing two ways (archsim/generators/texture_antialias.py), its reference
(archsim/analysis/texture_reference.py) and its sweep file (configs/sweeps/texture-antialiasing.toml)."""

import math
from pathlib import Path

import numpy as np
import pytest

from archsim.analysis.metrics import errors
from archsim.analysis.reference import reference_of
from archsim.analysis.sweep import load_sweep
from archsim.analysis import texture_reference as TR
from archsim.core.trace import read_trace
from archsim.generators import GeneratorError
from archsim.generators import texture_antialias as TA
from tests.generators.render import one_frame

ROOT = Path(__file__).resolve().parents[2]
SIZE = 32



def test_trace_reads_back_is_deterministic_and_weights_sum_to_one(tmp_path):
    m1 = TA.write_texture_antialias(tmp_path / "a.jsonl", samples=4, size=SIZE)
    TA.write_texture_antialias(tmp_path / "b.jsonl", samples=4, size=SIZE)
    assert (tmp_path / "a.jsonl").read_bytes() == (tmp_path / "b.jsonl").read_bytes().replace(b"b.npz", b"a.npz")
    trace = read_trace(tmp_path / "a.jsonl")
    names = [c.name for c in trace.commands]
    assert names.count("subpixmap") == 4 and "generate_mipmap" not in names  # nearest: no mipmaps
    params = {c.args["param"]: c.args["value"] for c in trace.commands if c.name == "tex_parameter"}
    assert params == {"min_filter": "nearest", "mag_filter": "nearest", "wrap_s": "repeat", "wrap_t": "repeat"}
    assert sum(m1["weights"]) * m1["return_scale"] == pytest.approx(1.0, abs=1e-12)
    TA.write_texture_antialias(tmp_path / "m.jsonl", samples=1, pattern="regular", filter="linear_mipmap_linear",
                               size=SIZE)
    mip = read_trace(tmp_path / "m.jsonl")
    assert [c.name for c in mip.commands].count("generate_mipmap") == 1
    params = {c.args["param"]: c.args["value"] for c in mip.commands if c.name == "tex_parameter"}
    assert params["min_filter"] == "linear_mipmap_linear" and params["mag_filter"] == "linear"
    pix = [c for c in mip.commands if c.name == "subpixmap"]
    assert len(pix) == 1 and list(pix[0].args.values())[-2:] == [0.0, 0.0]  # one pass, at the pixel centre


def test_bad_options_are_one_line_errors():
    with pytest.raises(GeneratorError, match="unknown filter value 'mipmap'"):
        TA.TextureAntialiasOptions(filter="mipmap")
    with pytest.raises(GeneratorError, match="samples must be an integer in 1..4096"):
        TA.TextureAntialiasOptions(samples=0)


def test_texturing_is_used_and_both_methods_beat_one_nearest_pass(tmp_path):
    """A frame differs from the same trace with texture_2d disabled; against the float64 box-filtered
    floor, one mipmapped pass and 16 nearest passes both have less error than one nearest pass."""
    TA.write_texture_antialias(tmp_path / "n1.jsonl", samples=1, pattern="regular", size=SIZE)
    TA.write_texture_antialias(tmp_path / "n16.jsonl", samples=16, size=SIZE)
    TA.write_texture_antialias(tmp_path / "m1.jsonl", samples=1, pattern="regular", filter="linear_mipmap_linear",
                               size=SIZE)
    text = (tmp_path / "n1.jsonl").read_text()
    (tmp_path / "off.jsonl").write_text(text.replace('["enable","texture_2d"]', '["disable","texture_2d"]'))
    n1, off = one_frame(tmp_path / "n1.jsonl"), one_frame(tmp_path / "off.jsonl")
    assert np.any(n1[:16] != off[:16], axis=2).mean() > 0.5  # the floor's lower half
    ref = reference_of("texture-antialias", {"size": SIZE})
    e1 = errors(n1, ref)["rmse"]
    e16 = errors(one_frame(tmp_path / "n16.jsonl"), ref)["rmse"]
    em = errors(one_frame(tmp_path / "m1.jsonl"), ref)["rmse"]
    assert e16 < 0.6 * e1 and em < e1
    assert ref.error_bound < 0.1 * e16


def test_the_reference_is_the_floor_and_the_sky():
    ref = TR.reference_for({"size": SIZE}, per_axis=8)
    sky = np.asarray(TA.SKY[:3])
    top = ref.image[-SIZE // 4:]  # above the horizon (two thirds up): the sky alone
    assert np.allclose(top, sky) and not ref.edge[-SIZE // 4:].any()
    # the bottom row sees the floor from about 1 to 1.1 eye units: texels of one check row, dark or light
    row = ref.image[0, :, 0] * 255
    assert set(np.unique(np.rint(row))) <= {TA.DARK, TA.LIGHT} | set(range(TA.DARK, TA.LIGHT + 1))
    assert row.min() < 100 and row.max() > 180
    # near the horizon the checks average to their mean
    j = int(SIZE * 2 / 3) - 2
    assert abs(ref.image[j, SIZE // 4:3 * SIZE // 4, 0].mean() * 255 - (TA.DARK + TA.LIGHT) / 2) < 20
    assert TR.reference_for({"size": SIZE}, per_axis=8) is ref  # cached
    assert ref.error_bound > 0


def test_the_sweep_file_loads():
    s = load_sweep(ROOT / "configs" / "sweeps" / "texture-antialiasing.toml")
    assert s.technique == "texture-antialias"
    got = {(p.options["filter"], p.options["samples"]) for p in s.points}
    assert ("linear_mipmap_linear", 1) in got and {("nearest", n) for n in (1, 4, 16, 64)} <= got
    assert all(p.options["size"] == 128 for p in s.points)


def _point(filter, samples, seconds, rmse):
    from archsim.analysis.report import Point

    return Point(f"k{filter}{samples}", "configs/vgx.toml", [], "texture-antialias",
                 {"filter": filter, "samples": samples, "size": 128}, {"timing.seconds": seconds}, {},
                 {"rmse": rmse, "edge_rmse": 2 * rmse, "edge_pixels": 100, "max_error": 90.0,
                  "reference": {"error_bound": 0.2}}, [Path("frame-0000.png")], {})


def test_the_comparison_is_computed_from_the_points():
    from archsim.analysis import texture_comparison as C

    pts = [_point("linear_mipmap_linear", 1, 0.001, 16.0), _point("linear_mipmap_linear", 4, 0.004, 8.0)]
    pts += [_point("nearest", n, 0.001 * n, e) for n, e in ((1, 32.0), (4, 20.0), (16, 8.0), (64, 4.0))]
    assert [C.method_of(p) for p in pts] == ["mipmapping", "both"] + ["supersampling"] * 4
    rows = dict(C.findings(pts))
    assert rows["mipmapping, one pass"].startswith("1 ms a frame; 16.00 levels rms (32.00 at the 100 pixels")
    # 16 levels lies between 20 (4 passes) and 8 (16): log-interpolated, 4 * 4**(ln(20/16) / ln(20/8))
    n = 4 * 4 ** (math.log(20 / 16) / math.log(20 / 8))
    assert rows["supersampling passes for mipmapping's error"].startswith(f"about {n:.1f} passes")
    assert rows["error at the most passes"].startswith("64 nearest passes: 4.00 rms, 4.0x under mipmapping's for 64.0x")
    assert rows["the reference's own error"].startswith("0.20 levels rms")
    fig, caption = C.figure(pts)
    assert len(fig.axes) == 2 and "vgx.toml at 128x128" in caption
    # error panel: mipmapping's one point, its dotted level across, supersampling's 4, both's 1
    assert [len(line.get_xdata()) for line in fig.axes[1].lines] == [1, 2, 4, 1]
    blocks = C.lead_blocks(pts)
    assert [b[0] for b in blocks] == ["table", "figures"]
    never = [_point("linear_mipmap_linear", 1, 0.001, 2.0)] + pts[2:]
    assert dict(C.findings(never))["supersampling passes for mipmapping's error"] == \
        "not reached by 64 passes (4.00 rms)"
