"""The integral references of motion blur, the moving average, depth of field, soft shadows and all
at once (archsim.analysis.integrals).

exact_motion is checked against the interval arithmetic it is built on (a static scene is its own
point-sampled image; a pixel centre crossed by an edge for part of the shutter gets that part);
sampled() is checked against exact_motion, and its stated error bound (half the two halves'
difference) against the error it actually has there; and every technique's bound is shown well
under archsim's own error at the largest pass count its sweep (reports/sweeps/error-*.toml) runs.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from archsim.analysis import integrals as I
from archsim.analysis import metrics as M
from archsim.analysis.reference import reference_of
from archsim.core import jit
from archsim.core.config import load_config
from archsim.core.trace import read_trace
from archsim.generators.techniques import TECHNIQUES
from archsim.machine import Machine

VGX = "configs/vgx.toml"


def render(tmp_path, technique: str, options: dict) -> np.ndarray:
    path = tmp_path / f"{technique}.jsonl"
    TECHNIQUES[technique].write_checked(path, options)
    frames = []
    Machine(load_config(VGX), read_trace(path)).run(lambda i, rgba: frames.append(rgba.copy()))
    return frames[-1]


def test_a_static_motion_scene_is_its_own_point_sampled_image():
    """travel 0: every object covers a pixel centre for all of the shutter or none of it."""
    setup = I.setup_of("motion-blur", {"size": 16, "travel": 0.0})
    image, edge = I.exact_motion(dataclasses.replace(setup, shift=(-1e-9, 1e-9)), 16)
    assert not edge.any()
    colours = {tuple(c) for c in image.reshape(-1, 3).round(12)}
    assert colours <= {tuple(c) for c in setup.colour} | {tuple(setup.background)}


@settings(max_examples=25, deadline=None)
@given(travel=st.floats(0.05, 0.6), square=st.floats(0.1, 0.4))
def test_a_pixel_centre_is_covered_for_the_part_of_the_shutter_the_square_spans_it(travel, square):
    """Along the middle row (inside the square, above the bar) each pixel is the square's colours in
    proportion to the time the moving square covers its centre, and for the rest of the shutter what
    lies behind it: the static post where its centre falls on the post, else the background (the
    interval arithmetic by hand)."""
    size = 24
    setup = I.setup_of("motion-blur", {"size": size, "travel": travel, "square": square})
    image, _ = I.exact_motion(setup, size)
    j = size // 2
    v = -1.0 + 2.0 * (j + 0.5) / size  # the row's centre on the near plane (at distance 1)
    lo, hi = setup.shift
    for i in range(size):
        u = -1.0 + 2.0 * (i + 0.5) / size
        X = u * 3.0  # eye x at depth 3 (the square's) of the pixel centre
        covered, time = np.zeros(3), 0.0
        for k in np.flatnonzero(setup.moving):
            x0, x1 = setup.box[k, :2]
            a, b = max(X - x1, lo), min(X - x0, hi)  # shifts that put the centre inside the half
            covered += max(b - a, 0.0) / (hi - lo) * setup.colour[k]
            time += max(b - a, 0.0) / (hi - lo)
        behind = setup.background
        for k in np.flatnonzero(~setup.moving):  # the static objects, all behind the square or below the row
            d = -setup.z[k]  # eye z is negative in front of the eye
            x0, x1, y0, y1 = setup.box[k]
            if x0 <= u * d <= x1 and y0 <= v * d <= y1:
                behind = setup.colour[k]
        np.testing.assert_allclose(image[j, i], covered + (1.0 - time) * behind, atol=1e-12)


def test_sampled_agrees_with_exact_motion_within_its_stated_bound():
    """The quasi-Monte Carlo integral against the exact one on the motion scene (a size and travel
    whose edges do not fall on the time strata); its stated bound, half the difference of two
    independent halves, is the error it has, within a factor of 2 either way."""
    size = 20
    setup = I.setup_of("motion-blur", {"size": size, "travel": 0.37, "square": 0.31})
    exact, edge = I.exact_motion(setup, size)
    a, ea = I.sampled(setup, size, 8, seed=1)
    b, eb = I.sampled(setup, size, 8, seed=2)
    stated = math.sqrt(np.mean(((a - b) / 2) ** 2))
    actual = math.sqrt(np.mean(((a + b) / 2 - exact) ** 2))
    assert 0 < actual < 0.01  # 64 samples a pixel in each half: measured 0.0007 of full scale
    assert 0.5 * actual < stated < 2.0 * actual  # measured 0.8 of it
    assert np.array_equal(ea | eb, edge)


def test_the_kernel_runs_unjitted_with_the_same_results():
    setup = I.setup_of("all-at-once", {"size": 8})
    jitted = I.sampled(setup, 4, 2, seed=3)
    with jit.disabled():
        plain = I.sampled(setup, 4, 2, seed=3)
    np.testing.assert_allclose(jitted[0], plain[0], rtol=0, atol=1e-12)
    assert np.array_equal(jitted[1], plain[1])


def test_soft_shadows_without_an_occluder_are_the_lit_ground():
    """No occluder: the ground lit by every point of the light, no shadow: between its ambient and its
    fully lit colour, and brighter under the light (x > 0) than far from it."""
    ref = I.reference_for("soft-shadows", {"size": 16, "occluder": "none"}, per_axis=4)
    g = np.array((0.8, 0.8, 0.75))
    lum = ref.image[2:14, 2:14] / g  # the ground fills the window but its outer 5%
    assert lum.min() > 0.2 and lum.max() <= 1.2 + 1e-12
    assert np.allclose(lum[..., 0], lum[..., 2])  # lit in proportion to its colour
    assert lum[:, 8:].mean() > lum[:, :4].mean()


def test_the_moving_average_integrates_over_the_frames_it_holds():
    o = {"size": 16, "window": 4, "steps": 2, "speed": 0.02, "start": -0.25}
    lo, hi = I.setup_of("moving-average", o).shift
    width = 6.0  # the window at the square's depth 3
    assert math.isclose(lo, (-0.25 + 2 * 0.02 - 0.01) * width) and math.isclose(hi, (-0.25 + 5 * 0.02 + 0.01) * width)


def test_references_are_keyed_by_what_they_integrate_not_by_pass_count():
    a = I.reference_for("soft-shadows", {"size": 8, "samples": 4}, per_axis=4)
    b = I.reference_for("soft-shadows", {"size": 8, "samples": 16, "pattern": "random"}, per_axis=4)
    c = I.reference_for("soft-shadows", {"size": 8, "light_size": 2.0}, per_axis=4)
    assert a is b and a.key != c.key
    matte = reference_of("all-at-once", {"size": 8})
    glossy = reference_of("all-at-once", {"size": 8, "normal_spread": 10.0})
    assert glossy is not None and glossy.key not in (matte.key, reference_of("all-at-once", {"size": 8, "normal_spread": 20.0}).key)


@settings(max_examples=200, deadline=None)
@given(colour=st.floats(0, 1), p=st.tuples(st.floats(-4, 4), st.floats(-4, 4), st.floats(-10, -6)),
       light=st.tuples(st.floats(-3, 3), st.floats(-3, 3), st.floats(-2, 0)), shin=st.floats(0, 128))
def test_the_lighting_with_no_specular_and_the_normal_up_is_the_matte_colour_to_the_bit(colour, p, light, shin):
    """One helper lights every surface: with no specular and the normal +z its added terms are exact
    zeros, so the matte references are what they were before the glossy ground was added."""
    dx, dy, dz = (light[i] - p[i] for i in range(3))
    matte = min(colour * (0.2 + max(dz / math.sqrt(dx * dx + dy * dy + dz * dz), 0.0)), 1.0)
    assert I._lit(colour, 0.2, 0.0, shin, 0.0, 1.0, *p, *light) == matte


def test_the_glossy_ground_reference_is_archsims_image_where_it_is_smooth(tmp_path):
    """All at once with normal_spread, only the sub-pixel offset and the ground's tilt varied: on most
    pixels (the lit, smooth ground) archsim's 66 passes and the float64 integral agree to well under a
    level, and leaving out the specular term or the tilt does not (it moves the highlight's streak)."""
    opts = {"size": 24, "samples": 66, "normal_spread": 30.0, "travel": 0.0, "aperture": 0.0, "light_size": 0.0}
    image = render(tmp_path, "all-at-once", opts)[..., :3].astype(float)
    setup = I.setup_of("all-at-once", opts)
    assert setup.gloss and math.isclose(setup.tilt, math.radians(30.0))

    def median_error(s):
        return float(np.median(np.abs(image - 255 * I.sampled(s, 24, 8)[0])))

    right = median_error(setup)
    assert right < 0.6  # measured 0.33
    assert median_error(dataclasses.replace(setup, specular=0.0)) > 5 * right  # measured 11.6
    assert median_error(dataclasses.replace(setup, tilt=0.0)) > 2 * right  # measured 7.8


# the largest pass count of each technique's sweep (reports/sweeps/error-*.toml), at 32 x 32
# and all at once with the glossy ground (normal_spread), which no shipped sweep runs
SWEPT = [("motion-blur", {"frames": 128, "shutter": "jittered"}), ("depth-of-field", {"samples": 64}),
         ("soft-shadows", {"samples": 64}), ("all-at-once", {"samples": 66}),
         ("all-at-once", {"samples": 66, "normal_spread": 10.0})]


@pytest.mark.parametrize("technique,options", SWEPT, ids=[t + (" glossy" if "normal_spread" in o else "")
                                                         for t, o in SWEPT])
def test_the_stated_bound_is_well_under_archsims_error_at_the_most_passes_swept(tmp_path, technique, options):
    """The reference's own rms error (error_bound: 0 for the exact motion integral) is at most a
    tenth of archsim's rms error against it at the sweep's largest pass count."""
    opts = {"size": 32, **options}
    ref = I.reference_for(technique, opts)
    err = M.errors(render(tmp_path, technique, opts), ref)["rmse"]
    assert ref.error_bound < 0.1 * err, (ref.error_bound, err)
