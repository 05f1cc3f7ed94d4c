"""The environment technique (Figure 12) and its procedural textures (archsim/generators/environment.py, textures.py)."""

import json
from pathlib import Path

import numpy as np
import pytest

from archsim.core.trace import read_trace
from archsim.generators import GeneratorError
from archsim.generators import environment as E
from archsim.generators import textures as TX
from tests.generators.render import one_frame

ROOT = Path(__file__).resolve().parents[2]



def test_trace_reads_back_is_deterministic_and_weights_sum_to_one(tmp_path):
    m1 = E.write_environment(tmp_path / "a.jsonl", samples=5, size=32, seed=2)
    m2 = E.write_environment(tmp_path / "b.jsonl", samples=5, size=32, seed=2)
    assert m1 == m2
    assert (tmp_path / "a.jsonl").read_bytes() == (tmp_path / "b.jsonl").read_bytes().replace(b"b.npz", b"a.npz")
    with np.load(tmp_path / "a.npz") as a, np.load(tmp_path / "b.npz") as b:
        assert a.files == b.files and all(np.array_equal(a[k], b[k]) for k in a.files)
    trace = read_trace(tmp_path / "a.jsonl")
    names = [c.name for c in trace.commands]
    assert names.count("genwindow") == 5 and names.count("swap") == 1
    assert names.count("tex_image_2d") == 2 and names.count("generate_mipmap") == 2
    assert [c.args["mode"] for c in trace.commands if c.name == "tex_gen"] == ["sphere_map", "sphere_map"]
    accum = [c.args for c in trace.commands if c.name == "accum"]
    assert [a["op"] for a in accum] == ["accumulate"] * 5 + ["return"]
    assert sum(a["value"] for a in accum[:-1]) * accum[-1]["value"] == pytest.approx(1.0, abs=1e-12)
    assert sum(m1["weights"]) * m1["return_scale"] == pytest.approx(1.0, abs=1e-12)
    # the sphere moves across the shutter, symmetric about 0; the lens points lie on the disc
    xs = np.array(m1["sphere_x"])
    assert np.all(np.diff(xs) > 0) and xs.sum() == pytest.approx(0.0, abs=1e-12)
    assert np.all(np.hypot(*np.array(m1["lens_offsets"]).T) <= m1["aperture"] + 1e-12)
    assert E.write_environment(tmp_path / "c.jsonl", samples=5, size=32, seed=3)["lens_offsets"] != m1["lens_offsets"]


def test_the_default_is_figure_12s_24_passes(tmp_path):
    m = E.write_environment(tmp_path / "a.jsonl")
    assert m["samples"] == 24 and m["size"] == 256 and m["weights"] == [1.0] * 24 and m["return_scale"] == 1.0 / 24
    coc = m["circle_of_confusion_px"]
    assert coc["moving sphere"] == 0.0  # in focus
    # 2 aperture n |1/f - 1/z| size / (r - l): the static sphere at 10 and the far floor blur by pixels
    assert coc["static sphere"] == pytest.approx(2 * 0.06 * (1 / 6 - 1 / 10) * 256 / 0.8) and coc["static sphere"] > 2
    assert coc["floor far"] > 5


def test_the_image_is_textured(tmp_path):
    """The frame differs from the same trace with texture_2d disabled, on the spheres and on the floor."""
    E.write_environment(tmp_path / "a.jsonl", samples=2, size=32)
    text = (tmp_path / "a.jsonl").read_text()
    assert text.count('["enable","texture_2d"]') == 1
    (tmp_path / "off.jsonl").write_text(text.replace('["enable","texture_2d"]', '["disable","texture_2d"]'))
    on, off = one_frame(tmp_path / "a.jsonl")[..., :3], one_frame(tmp_path / "off.jsonl")[..., :3]
    differ = np.any(on != off, axis=2)
    assert differ[:12].mean() > 0.5  # the floor, bottom rows: checks against plain lit white
    assert differ[12:20, 12:20].mean() > 0.5  # the moving sphere, in the middle
    assert len(np.unique(on.reshape(-1, 3), axis=0)) > 40


def test_bad_options_are_one_line_errors():
    with pytest.raises(GeneratorError, match="samples must be an integer in 1..4096, got 0"):
        E.EnvironmentOptions(samples=0)
    with pytest.raises(GeneratorError, match="unknown lens_pattern value 'relax'"):
        E.EnvironmentOptions(lens_pattern="relax")
    with pytest.raises(GeneratorError, match="aperture must be a finite number >= 0"):
        E.EnvironmentOptions(aperture=-1.0)


def test_the_sphere_mesh_is_a_closed_unit_sphere_scaled():
    m = E.sphere_mesh(0.8, 8, 4)
    assert np.allclose(np.linalg.norm(m["normal"], axis=1), 1.0)
    assert np.allclose(m["vertex"], 0.8 * m["normal"])
    assert len(m["indices"]) == 3 * 2 * 8 * 4 and m["indices"].max() == len(m["vertex"]) - 1
    tri = m["vertex"][m["indices"].reshape(-1, 3)]
    cross = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    big = np.linalg.norm(cross, axis=1) > 1e-9  # the pole triangles' degenerate halves aside
    assert np.all(np.einsum("ij,ij->i", cross[big], tri[big].mean(axis=1)) > 0)  # counter-clockwise from outside


# ------------------------------------------------------------------------------ the textures


def _sphere_map_st(r):
    """GL 1.1 eq. 2.6: (s, t) of the reflected direction r."""
    m = 2.0 * np.sqrt(r[0] ** 2 + r[1] ** 2 + (r[2] + 1.0) ** 2)
    return r[0] / m + 0.5, r[1] / m + 0.5


def test_sphere_directions_invert_gl_s_sphere_map():
    size = 64
    d = TX.sphere_directions(size)
    assert d.shape == (size, size, 3) and np.allclose(np.linalg.norm(d, axis=2), 1.0)
    c = (np.arange(size) + 0.5) / size
    for j, i in [(32, 32), (10, 40), (50, 20), (40, 50)]:
        s, t = _sphere_map_st(d[j, i])
        assert (s, t) == (pytest.approx(c[i], abs=1e-9), pytest.approx(c[j], abs=1e-9))
    # outside the disc: the rim's direction along the radius, so the colours continue outwards
    assert np.allclose(d[0, 0], d[0, 0] / np.linalg.norm(d[0, 0])) and d[0, 0][2] < -0.9


def test_the_environment_is_what_its_docstring_says():
    img = TX.sphere_environment(128)
    assert img.shape == (128, 128, 3) and img.dtype == np.uint8
    assert np.array_equal(img, TX.sphere_environment(128))  # deterministic
    d = TX.sphere_directions(128)
    y = d[..., 1]
    plain = np.ones(y.shape, bool)
    for direction, radius, _ in TX.FEATURES:  # a margin of a texel's worth of angle around each disc
        plain &= (d @ direction) < np.cos(radius + 0.1)
    sky, ground = plain & (y > 0.02), plain & (y < -0.02)
    assert sky.sum() > 2000 and ground.sum() > 2000
    # the sky is blue above pale, the ground brown (red > green > blue) and darker downward
    assert np.all(img[sky][:, 2] >= img[sky][:, 0]) and np.all(img[ground][:, 0] > img[ground][:, 1])
    assert np.all(img[ground][:, 1] > img[ground][:, 2])
    # exactly the stated blends: sky SKY_HORIZON to SKY_ZENITH as sqrt(y), ground GROUND_NEAR to GROUND_NADIR in -y
    u = np.sqrt(y[sky])[:, None]
    assert np.array_equal(img[sky], np.rint(255 * (TX.SKY_HORIZON * (1 - u) + TX.SKY_ZENITH * u)).astype(np.uint8))
    g = -y[ground][:, None]
    assert np.array_equal(img[ground], np.rint(255 * (TX.GROUND_NEAR * (1 - g) + TX.GROUND_NADIR * g)).astype(np.uint8))
    up, down = np.argmax(np.where(sky, y, -2)), np.argmin(np.where(ground, y, 2))
    assert np.allclose(img.reshape(-1, 3)[up] / 255, TX.SKY_ZENITH, atol=0.08)  # overhead: deep blue
    assert np.allclose(img.reshape(-1, 3)[down] / 255, TX.GROUND_NADIR, atol=0.08)  # underfoot: dark brown
    # each feature is a disc of its own colour where a mirrored sphere shows its direction
    for direction, radius, colour in TX.FEATURES:
        s, t = _sphere_map_st(direction)
        assert np.array_equal(img[int(t * 128), int(s * 128)], np.rint(colour * 255).astype(np.uint8))
        assert ((d @ direction) > np.cos(radius)).sum() > 20


def test_checker():
    c = TX.checker(8, 4)
    assert c.shape == (8, 8) and c[0, 0] == 40 and c[0, 2] == 230 and c[2, 2] == 40 and c[1, 1] == 40
    assert TX.checker(16, 2, (1, 2, 3), (4, 5, 6)).shape == (16, 16, 3)
    with pytest.raises(GeneratorError, match="size must be a power of two, got 12"):
        TX.checker(12, 4)
    with pytest.raises(GeneratorError, match="checks must be at most size"):
        TX.checker(8, 16)


def test_generate_environment_on_the_command_line(tmp_path):
    from archsim.tools.cli import main as cli_main

    assert cli_main(["generate", "environment", "--samples", "3", "--size", "16", "-o", str(tmp_path / "e.jsonl")]) == 0
    header = json.loads((tmp_path / "e.jsonl").read_text().splitlines()[0])
    assert header["meta"]["technique"] == "environment" and header["meta"]["samples"] == 3
