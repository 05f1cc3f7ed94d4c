"""Texturing through the whole machine: the trace vocabulary and its checks, the decoder's texture objects
and GL's completeness rule, the fixed-point texture iterator's perspective-correct coordinates against
the exact ones, the texel reads' timing, and batched textured draw calls. The texture unit on its own is
tests/units/test_texture.py; against Mesa, tests/units/test_texture_mesa.py and tests/test_mesa_oracle.py."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from archsim.core.config import load_config
from archsim.core.errors import TraceError
from archsim.core.fixedpoint import ROUNDING_CODE, Rounding
from archsim.decoder import Decoder, complete_texture
from archsim.draw_chain import _setup
from archsim.machine import Machine
from archsim.memory.framebuffer import Box
from archsim.units import area_engine, geometry_engine as ge, poly_engine, span_processor, vertex_reorganizer as vr
from archsim.units.geometry_engine.texgen import TexCoords
from tests.mesa_oracle import make_trace

VGX = load_config("configs/vgx.toml")
CHECKER = np.kron((np.indices((4, 4)).sum(axis=0) % 2) * 255, np.ones((4, 4))).astype(np.uint8)  # 16x16 L8
QUAD = np.array([[0.0, 0.0], [32.0, 0.0], [32.0, 32.0], [0.0, 32.0]])
TC = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]])
ORTHO = [["matrix_mode", "projection"], ["ortho", 0, 32, 0, 32, -1, 1], ["matrix_mode", "modelview"]]


def frame(config, commands, window=(32, 32), machine_out: list | None = None):
    machine = Machine(config, make_trace(window, commands + [["swap"]]))
    frames = []
    machine.run(lambda i, rgba: frames.append(np.array(rgba)))
    if machine_out is not None:
        machine_out.append(machine)
    return frames[-1]


def textured_quad(*setup, arrays=None):
    """The checker on the 32x32 quad (2:1 magnified), min filter nearest (GL's default mipmap filter would
    leave the one-level texture incomplete) unless setup says otherwise."""
    return ORTHO + [["tex_image_2d", 0, "l8", CHECKER], ["tex_parameter", "min_filter", "nearest"], *setup, ["enable", "texture_2d"], ["tex_env", "replace"],
                    ["draw_arrays", "quads", arrays or {"vertex": QUAD, "texcoord": TC}]]


# ------------------------------------------------------------------------------------- vocabulary

@pytest.mark.parametrize("command, message", [
    (["tex_parameter", "mag_filter", "linear_mipmap_linear"], "mag_filter must be one of nearest, linear"),
    (["tex_parameter", "wrap_s", "linear"], "wrap_s must be one of repeat, clamp, clamp_to_edge"),
    (["tex_gen", "q", "sphere_map"], "sphere_map generates s and t only"),
    (["tex_image_2d", 0, "rgb8", np.zeros((4, 6, 3), np.uint8)], "powers of two"),
    (["tex_image_2d", 0, "rgba8", np.zeros((4, 4, 3), np.uint8)], "(height, width, 4)"),
    (["draw_arrays", "triangles", {"vertex": QUAD[:3], "texcoord": np.zeros((3, 5))}], "texcoord: expected shape"),
])
def test_the_trace_refuses_what_gl_refuses_naming_the_line(command, message):
    with pytest.raises(TraceError, match=message) as e:
        make_trace((8, 8), [["clear", ["color"]], command])
    assert ":3:" in str(e.value)


def test_a_texture_larger_than_the_configs_texture_memory_is_refused_before_the_run():
    big = np.zeros((2048, 2048, 1), np.uint8)
    with pytest.raises(TraceError, match=r":2: tex_image_2d: .*texture.max_size = 1024"):
        Machine(VGX, make_trace((8, 8), [["tex_image_2d", 0, "l8", big], ["swap"]]))


def test_texturing_with_a_multisample_framebuffer_is_refused_before_the_run():
    with pytest.raises(TraceError, match=r":2: enable: texturing with a multisample framebuffer"):
        Machine(load_config("configs/reality-engine.toml"), make_trace((8, 8), [["enable", "texture_2d"], ["swap"]]))


# ------------------------------------------------------------------------------------- the decoder

def test_completeness_mipmap_filters_need_every_level_in_one_format():
    img = {0: ("rgba8", np.zeros((4, 8, 4), np.uint8))}
    assert complete_texture(img, mipmapped=False) is not None
    assert complete_texture(img, mipmapped=True) is None  # levels 1..3 missing
    levels = img | {1: ("rgba8", np.zeros((2, 4, 4), np.uint8)), 2: ("rgba8", np.zeros((1, 2, 4), np.uint8)),
                    3: ("rgba8", np.zeros((1, 1, 4), np.uint8))}
    assert len(complete_texture(levels, mipmapped=True).levels) == 4
    assert complete_texture(levels | {2: ("rgb8", np.zeros((1, 2, 3), np.uint8))}, mipmapped=True) is None
    assert complete_texture(levels | {2: ("rgba8", np.zeros((2, 2, 4), np.uint8))}, mipmapped=True) is None
    assert complete_texture({}, mipmapped=False) is None


def test_an_incomplete_texture_draws_as_if_texturing_were_off_and_generate_mipmap_completes_it():
    untextured = frame(VGX, ORTHO + [["draw_arrays", "quads", {"vertex": QUAD, "texcoord": TC}]])
    incomplete = frame(VGX, textured_quad(["tex_parameter", "min_filter", "linear_mipmap_linear"]))
    assert np.array_equal(incomplete, untextured)  # white: the current colour, no texture
    done = frame(VGX, textured_quad(["tex_parameter", "min_filter", "linear_mipmap_linear"], ["generate_mipmap"]))
    assert not np.array_equal(done, untextured)
    assert np.array_equal(done, frame(VGX, textured_quad()))  # 2:1 magnified: the mag filter, levels unused


def test_generate_mipmap_keeps_the_formats_components_and_texture_objects_keep_their_own_state():
    d = Decoder(VGX, Box(0, 0, 8, 8))
    for cmd in make_trace((8, 8), [["bind_texture", 3], ["tex_image_2d", 0, "la8", np.zeros((4, 4, 2), np.uint8)],
                                   ["generate_mipmap"], ["tex_parameter", "wrap_s", "clamp"], ["bind_texture", 0],
                                   ["tex_parameter", "wrap_s", "clamp_to_edge"]]).commands:
        d.set(cmd)
    obj = d.state.textures[3]
    assert [obj.images[i][1].shape for i in range(3)] == [(4, 4, 2), (2, 2, 2), (1, 1, 2)]
    assert obj.sampler.wrap_s == "clamp" and d.state.textures[0].sampler.wrap_s == "clamp_to_edge"


def test_switching_texture_objects_switches_the_texture_drawn():
    white = np.full((16, 16, 1), 255, np.uint8)
    draw = ["draw_arrays", "quads", {"vertex": QUAD, "texcoord": TC}]
    nearest = ["tex_parameter", "min_filter", "nearest"]
    cmds = ORTHO + [["bind_texture", 1], ["tex_image_2d", 0, "l8", CHECKER], nearest, ["bind_texture", 2],
                    ["tex_image_2d", 0, "l8", white], nearest, ["enable", "texture_2d"], ["tex_env", "replace"]]
    with_white = frame(VGX, cmds + [draw])
    with_checker = frame(VGX, cmds + [["bind_texture", 1], draw])
    assert (with_white[:, :, :3] == 255).all() and np.array_equal(with_checker, frame(VGX, textured_quad()))


# ------------------------------------------------------------------------------------- the fixed-point iterator

def iterate_fixed(pos, tex, width, config=VGX):
    """Every fragment's (u, v) from the fixed-point texture iterator for one triangle (object
    coordinates pos (3, 4) under a frustum), with what the exact value is computed from."""
    proj = ge.frustum_matrix(-0.5, 0.5, -0.5, 0.5, 1.0, 40.0)
    gen = TexCoords((None,) * 4, np.eye(4, dtype=np.float32), np.eye(4, dtype=np.float32), ge.identity())
    state = ge.GeometryState(ge.identity(), proj, None, False, (0, 0, 64, 64), (0.0, 1.0),
                             config.geometry.subpixel_bits, 24, texcoords=gen)
    batch = ge.VertexBatch("triangles", pos, np.ones((3, 4)), np.tile([0, 0, 1.0], (3, 1)), texcoord=tex)
    tris, _ = vr.process(ge.process(batch, state)[0], vr.ReorganizerState())

    class Size:
        texture = type("T", (), {"width": width, "height": width})

    setup, _ = _setup(tris, config.raster, config.geometry.subpixel_bits, state, Size)
    spans = area_engine.spans(setup, (0, 0, 64, 64), config.raster, config.geometry.subpixel_bits, with_start=False)
    fc = config.texture.coord_frac_bits
    x, y, sid, _, uv, _, _ = span_processor.textured_spans_fixed(
        spans.x, spans.y, spans.length, spans.row, setup.triangles, setup.planes, setup.frac_bits,
        setup.iter_frac_bits, ROUNDING_CODE[Rounding(setup.iter_rounding)], spans.span_direction == "vertical",
        1 << setup.subpixel_bits, setup.tex_offsets, poly_engine.TEX_D_BITS + fc - poly_engine.TEX_N_BITS)
    return tris, spans.tri[sid], x, y, uv / 2.0 ** fc


@settings(max_examples=60, deadline=None)
@given(st.integers(0, 2**32 - 1))
def test_the_fixed_texture_iterator_is_perspective_correct_within_its_stated_bound(seed):
    """u per fragment against the exact perspective-correct value at the pixel centre in the snapped
    triangle (u = sum b_i u_i Q_i / sum b_i Q_i, Q = q / w, b the window-space barycentrics). The bound:
    Nu and Nv are kept to 2**-TEX_N_BITS texel times Q' = Q / max Q, so divided by Q' their rounding is
    up to 2**-(TEX_N_BITS + 1) max Q / min Q (the iteration adds at most as much again), u itself is
    rounded to 2**-coord_frac_bits, and the Poly Engine's float32 costs a relative 2**-21 of |u|."""
    rng = np.random.default_rng(seed)
    pos = np.c_[rng.uniform(-1.5, 1.5, (3, 2)), -rng.uniform(1.1, 30, 3), np.ones(3)]
    tex = np.c_[rng.uniform(-3, 3, (3, 2)), np.zeros(3), rng.uniform(0.5, 2, 3)]
    tris, tri, x, y, uv = iterate_fixed(pos, tex, 256)
    S = 1 << VGX.geometry.subpixel_bits
    for t in np.unique(tri):
        X, Y = tris.X[t] / S, tris.Y[t] / S
        T, W = tris.T[t].astype(np.float64), tris.W[t].astype(np.float64)
        sel = tri == t
        px, py = x[sel] + 0.5, y[sel] + 0.5
        area = (X[1] - X[0]) * (Y[2] - Y[0]) - (X[2] - X[0]) * (Y[1] - Y[0])
        b1 = ((px - X[0]) * (Y[2] - Y[0]) - (X[2] - X[0]) * (py - Y[0])) / area
        b2 = ((X[1] - X[0]) * (py - Y[0]) - (px - X[0]) * (Y[1] - Y[0])) / area
        b = np.stack([1 - b1 - b2, b1, b2], axis=1)
        Q = T[:, 3] / W
        for c in range(2):
            exact = (b * (T[:, c] / T[:, 3] * 256 * Q)).sum(axis=1) / (b * Q).sum(axis=1)
            bound = (2.0 ** -poly_engine.TEX_N_BITS * Q.max() / Q.min() + 2.0 ** -VGX.texture.coord_frac_bits
                     + np.abs(exact) * 2.0 ** -21)
            assert np.all(np.abs(uv[sel, c] - exact) <= bound)


def test_a_triangle_spanning_more_than_the_iterators_range_is_refused():
    pos = np.array([[-1, -1, -2, 1], [1, -1, -2, 1], [0, 1, -2, 1]], float)
    tex = np.array([[0, 0, 0, 1], [300, 0, 0, 1], [0, 1, 0, 1]], float)  # 300 * 256 texels > 2**16
    with pytest.raises(ValueError, match="span 2\\*\\*16 texels"):
        iterate_fixed(pos, tex, 256)


# ------------------------------------------------------------------------------------- timing and batching

def engine_busy(machine) -> int:
    return sum(v for k, v in machine.stats.timing_totals.items() if k.startswith("image_engine[")
               and k.endswith(".busy_cycles"))


@pytest.mark.parametrize("filters, texels", [(("nearest", "nearest"), 1), (("linear", "linear"), 4)])
def test_a_textured_fragment_costs_texture_cycles_and_its_texel_reads(filters, texels):
    """vgx: texture_cycles 2 and texture_access_cycles 2, integers, so each fragment's ticks grow by
    exactly 2 + 2 texels cycles over the untextured quad's; its texture memory reads are 4 bytes a texel."""
    plain, textured = [], []
    frame(VGX, ORTHO + [["draw_arrays", "quads", {"vertex": QUAD, "texcoord": TC}]], machine_out=plain)
    frame(VGX, textured_quad(["tex_parameter", "mag_filter", filters[1]], ["tex_parameter", "min_filter", filters[0]]),
          machine_out=textured)
    totals = textured[0].stats.totals()
    n = totals["texture.fragments"]
    assert n == 32 * 32 and totals["texture.texel_fetches"] == texels * n
    assert totals["memory.texture.bytes_read"] == 4 * texels * n
    assert engine_busy(textured[0]) - engine_busy(plain[0]) == n * (2 + 2 * texels)


def test_textured_draw_calls_batched_give_what_they_give_one_by_one():
    """Draw calls under one texture state batch (Machine); each call's quad moved by translate."""
    cmds = textured_quad(["tex_parameter", "min_filter", "linear"])[:-1]
    small = QUAD / 4
    draws = []
    for i in range(6):
        draws += [["push_matrix"], ["translate", 5.0 * i, 3.0 * (i % 3), 0.0],
                  ["draw_arrays", "quads", {"vertex": small, "texcoord": TC * (i + 1)}], ["pop_matrix"]]
    batched, single = [], []
    a = frame(VGX, cmds + draws, machine_out=batched)
    config = VGX
    import archsim.machine as machine_module
    old = machine_module.MERGE_VERTICES
    machine_module.MERGE_VERTICES = 1  # every call alone
    try:
        b = frame(config, cmds + draws, machine_out=single)
    finally:
        machine_module.MERGE_VERTICES = old
    assert np.array_equal(a, b)
    assert batched[0].stats.totals() == single[0].stats.totals()
    assert batched[0].stats.timing_totals == single[0].stats.timing_totals


def test_a_texture_sampling_that_does_not_match_the_interpolation_is_refused_where_texturing_is_enabled():
    config = load_config("configs/gl-mesa.toml", ["texture.sampling=fixed"])
    with pytest.raises(TraceError, match=r":3: enable: texturing with texture.sampling = 'fixed' needs "
                                         r"raster.interpolation = 'fixed'"):
        Machine(config, make_trace((8, 8), [["clear", ["color"]], ["enable", "texture_2d"], ["swap"]]))
    Machine(config, make_trace((8, 8), [["clear", ["color"]], ["swap"]]))  # untextured: runs


def test_generate_mipmap_without_a_base_image_names_its_line():
    with pytest.raises(TraceError, match=r"^<generated>:3: generate_mipmap: the bound texture has no level 0 image"):
        Machine(VGX, make_trace((8, 8), [["bind_texture", 2], ["generate_mipmap"], ["swap"]])).run(lambda i, r: None)


def test_texcoord_arrays_of_fewer_components_get_gls_t_r_q_and_a_missing_array_the_current_coordinates():
    d = Decoder(VGX, Box(0, 0, 8, 8))
    tri = np.zeros((3, 2))
    cmds = make_trace((8, 8), [["enable", "texture_2d"], ["tex_coord", 0.25, 0.5],
                               ["draw_arrays", "triangles", {"vertex": tri, "texcoord": np.array([[0.5], [1.5], [2.5]])}],
                               ["draw_arrays", "triangles", {"vertex": tri, "texcoord": np.full((3, 3), 2.0)}],
                               ["draw_arrays", "triangles", {"vertex": tri}]]).commands
    for cmd in cmds[:2]:
        d.set(cmd)
    one, three, none = (d.array_batch(c).texcoord for c in cmds[2:])
    assert one.tolist() == [[0.5, 0, 0, 1], [1.5, 0, 0, 1], [2.5, 0, 0, 1]]
    assert three.tolist() == [[2, 2, 2, 1]] * 3
    assert none.tolist() == [[0.25, 0.5, 0, 1]] * 3
