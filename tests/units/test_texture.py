"""The texture unit (archsim/units/texture.py): the numeric invariants of its fixed-point and llvmpipe
paths, checked with hypothesis, and plain Python against the numba kernels."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from archsim.core import jit
from archsim.core.config import TextureConfig, config_from_dict, load_config
from archsim.core.errors import ConfigError
from archsim.units import texture as T

CFG = TextureConfig()
SIDES = st.sampled_from([1, 2, 4, 8, 16])
SEEDS = st.integers(0, 2**32 - 1)
FORMATS_CFG = st.builds(TextureConfig, coord_frac_bits=st.integers(1, 12), lod_frac_bits=st.integers(1, 6),
                        weight_bits=st.integers(1, 10), weight_rounding=st.sampled_from(["nearest-up", "floor",
                                                                                         "nearest-even"]),
                        filter_rounding=st.sampled_from(["nearest-up", "floor", "truncate", "nearest-even"]))


def random_texture(rng, w, h, fmt="rgba8", mipmaps=True, lo=0, hi=256) -> T.Texture:
    img = T.expand(rng.integers(lo, hi, (h, w, T.CHANNELS[fmt]), dtype=np.uint8), fmt)
    return T.Texture(T.generate_mipmaps(img) if mipmaps else (img,), fmt)


def samplers(wraps=T.WRAPS):
    return st.builds(T.Sampler, min_filter=st.sampled_from(T.FILTERS), mag_filter=st.sampled_from(("nearest", "linear")),
                     wrap_s=st.sampled_from(wraps), wrap_t=st.sampled_from(wraps),
                     border=st.tuples(*[st.integers(0, 255)] * 4))


def coords(rng, n, tex, F, spread=3):
    u = rng.integers(-spread * tex.width << F, spread * tex.width << F, n)
    v = rng.integers(-spread * tex.height << F, spread * tex.height << F, n)
    return u, v


def neighbourhood(tex, sampler, level, u, v, F, linear):
    """The texels (or border) the fixed path may read on `level` for level-0 coordinate (u, v), straight
    from OpenGL 1.1 section 3.8.5 (i0 = floor(u - 1/2), i1 = i0 + 1; nearest: floor(u))."""
    img = tex.levels[level]
    h, w = img.shape[:2]
    if sampler.wrap_s == "clamp":
        u = min(max(u, 0), tex.width << F)
    if sampler.wrap_t == "clamp":
        v = min(max(v, 0), tex.height << F)
    ul, vl = u >> level, v >> level
    if linear:
        i0, j0 = (ul - (1 << (F - 1))) >> F, (vl - (1 << (F - 1))) >> F
        idx = [(i0, j0), (i0 + 1, j0), (i0, j0 + 1), (i0 + 1, j0 + 1)]
    else:
        idx = [(ul >> F, vl >> F)]
    out = []
    for i, j in idx:
        ii = {"repeat": i % w, "clamp_to_edge": min(max(i, 0), w - 1), "clamp": i}[sampler.wrap_s]
        jj = {"repeat": j % h, "clamp_to_edge": min(max(j, 0), h - 1), "clamp": j}[sampler.wrap_t]
        if 0 <= ii < w and 0 <= jj < h:
            out.append(img[jj, ii].astype(np.int64))
        else:
            out.append(T.border_texel(sampler.border, tex.format))
    return out


# ------------------------------------------------------------------------------------- fixed point


@settings(max_examples=60, deadline=None)
@given(w=SIDES, h=SIDES, sampler=samplers(), fmt=FORMATS_CFG, seed=SEEDS)
def test_filtered_colour_lies_within_the_texels_it_reads(w, h, sampler, fmt, seed):
    rng = np.random.default_rng(seed)
    tex = random_texture(rng, w, h)
    F, LB = fmt.coord_frac_bits, fmt.lod_frac_bits
    n = 64
    u, v = coords(rng, n, tex, F)
    lod = rng.integers(-2 << LB, (tex.max_level + 2) << LB, n)
    got, work = T.sample_fixed(tex, sampler, u, v, lod, fmt)
    minf, minmip, magf = T.FILTER_PARTS[sampler.min_filter] + (T.FILTER_PARTS[sampler.mag_filter][0],)
    for k in range(n):
        img, d1, d2, f, _ = T.fixed_levels(int(lod[k]), minf, minmip, magf, T.c_switch(sampler, LB), tex.max_level, LB)
        read = neighbourhood(tex, sampler, d1, int(u[k]), int(v[k]), F, img)
        if f:
            read += neighbourhood(tex, sampler, d2, int(u[k]), int(v[k]), F, img)
        read = np.array(read)
        assert np.all(read.min(axis=0) <= got[k]) and np.all(got[k] <= read.max(axis=0)), (k, read, got[k])
    assert work.fragments == n and work.texel_fetches >= n


@settings(max_examples=40, deadline=None)
@given(w=SIDES, h=SIDES, sampler=samplers(), fmt=FORMATS_CFG, seed=SEEDS, colour=st.tuples(*[st.integers(0, 255)] * 4))
def test_a_constant_texture_samples_to_its_colour_under_every_filter_wrap_and_lod(w, h, sampler, fmt, seed, colour):
    rng = np.random.default_rng(seed)
    img = np.tile(np.array(colour, np.uint8), (h, w, 1))
    tex = T.Texture(T.generate_mipmaps(img))
    sampler = T.Sampler(sampler.min_filter, sampler.mag_filter, sampler.wrap_s, sampler.wrap_t, border=colour)
    u, v = coords(rng, 50, tex, fmt.coord_frac_bits)
    lod = rng.integers(-3 << fmt.lod_frac_bits, 8 << fmt.lod_frac_bits, 50)
    got, _ = T.sample_fixed(tex, sampler, u, v, lod, fmt)
    assert np.all(got == np.array(colour))
    s, t = (rng.random(50) * 6 - 3).astype(np.float32), (rng.random(50) * 6 - 3).astype(np.float32)
    got, _ = T.sample_llvmpipe(tex, sampler, s, t, (rng.random(50) * 10 - 3).astype(np.float32))
    assert np.all(got == np.array(colour))


@settings(max_examples=40, deadline=None)
@given(w=SIDES, h=SIDES, fmt=FORMATS_CFG, seed=SEEDS, mag=st.sampled_from(("nearest", "linear")),
       wrap=st.sampled_from(T.WRAPS))
def test_nearest_and_linear_at_texel_centres_return_the_texel(w, h, fmt, seed, mag, wrap):
    rng = np.random.default_rng(seed)
    tex = random_texture(rng, w, h, mipmaps=False)
    F = fmt.coord_frac_bits
    i, j = rng.integers(0, w, 40), rng.integers(0, h, 40)
    u, v = (i << F) + (1 << (F - 1)), (j << F) + (1 << (F - 1))
    lod = rng.integers(-5 << fmt.lod_frac_bits, 1, 40)  # magnified
    sampler = T.Sampler(min_filter=mag, mag_filter=mag, wrap_s=wrap, wrap_t=wrap)
    got, work = T.sample_fixed(tex, sampler, u, v, lod, fmt)
    assert np.array_equal(got, tex.levels[0][j, i].astype(np.int64))
    assert work.border_texels == 0 or wrap == "clamp"  # clamp: the border is read, with weight 0
    # llvmpipe's AoS path: a texel centre is exact too (s = (i + 1/2) / w in float32)
    if wrap != "clamp":
        s, t = ((i + 0.5) / w).astype(np.float32), ((j + 0.5) / h).astype(np.float32)
        got, _ = T.sample_llvmpipe(tex, sampler, s, t, np.zeros(40, np.float32))
        assert np.array_equal(got, tex.levels[0][j, i].astype(np.int64))


@settings(max_examples=40, deadline=None)
@given(w=SIDES, h=SIDES, sampler=samplers(("repeat",)), fmt=FORMATS_CFG, seed=SEEDS, ku=st.integers(-3, 3),
       kv=st.integers(-3, 3))
def test_repeat_is_periodic(w, h, sampler, fmt, seed, ku, kv):
    rng = np.random.default_rng(seed)
    tex = random_texture(rng, w, h)
    F = fmt.coord_frac_bits
    u, v = coords(rng, 50, tex, F)
    lod = rng.integers(-2 << fmt.lod_frac_bits, 6 << fmt.lod_frac_bits, 50)
    a, _ = T.sample_fixed(tex, sampler, u, v, lod, fmt)
    b, _ = T.sample_fixed(tex, sampler, u + ku * (w << F), v + kv * (h << F), lod, fmt)
    assert np.array_equal(a, b)


@settings(max_examples=40, deadline=None)
@given(w=SIDES, h=SIDES, sampler=samplers(("clamp_to_edge",)), fmt=FORMATS_CFG, seed=SEEDS)
def test_clamp_to_edge_never_reads_outside_the_image(w, h, sampler, fmt, seed):
    rng = np.random.default_rng(seed)
    tex = random_texture(rng, w, h, hi=101)  # texels 0..100, the border 255: any border read would show
    sampler = T.Sampler(sampler.min_filter, sampler.mag_filter, "clamp_to_edge", "clamp_to_edge", (255,) * 4)
    u, v = coords(rng, 80, tex, fmt.coord_frac_bits, spread=8)
    lod = rng.integers(-2 << fmt.lod_frac_bits, 6 << fmt.lod_frac_bits, 80)
    got, work = T.sample_fixed(tex, sampler, u, v, lod, fmt)
    assert work.border_texels == 0 and got[:, :3].max() <= 100
    s, t = (rng.random(80) * 16 - 8).astype(np.float32), (rng.random(80) * 16 - 8).astype(np.float32)
    got, work = T.sample_llvmpipe(tex, sampler, s, t, (rng.random(80) * 8 - 2).astype(np.float32))
    assert got[:, :3].max() <= 100


def test_clamp_reads_the_border_outside_the_image():
    tex = T.Texture((np.full((4, 4, 4), 7, np.uint8),))
    sampler = T.Sampler("linear", "linear", "clamp", "clamp", border=(255, 255, 255, 255))
    F = CFG.coord_frac_bits
    u = np.array([0, 4 << F, 2 << F])  # at the left edge: half border; inside: none
    v = np.array([2 << F] * 3)
    got, work = T.sample_fixed(tex, sampler, u, v, np.zeros(3, np.int64), CFG)
    assert got[0, 0] == 131 and got[1, 0] == 131 and got[2, 0] == 7  # (7 + 255) / 2 rounded up
    assert work.border_texels == 4


@settings(max_examples=30, deadline=None)
@given(w=SIDES, h=SIDES, colour=st.tuples(*[st.integers(0, 255)] * 4), rounding=st.sampled_from(["nearest-up", "floor"]))
def test_mipmaps_of_a_constant_image_are_constant_and_halve(w, h, colour, rounding):
    levels = T.generate_mipmaps(np.tile(np.array(colour, np.uint8), (h, w, 1)), rounding)
    tex = T.Texture(levels)
    assert tex.complete and len(levels) == tex.max_level + 1 == max(w, h).bit_length()
    for i, lv in enumerate(levels):
        assert lv.shape == (max(1, h >> i), max(1, w >> i), 4) and np.all(lv == np.array(colour))


def test_mipmap_box_filter_rounds_as_named():
    img = np.array([[[0, 0, 0, 0], [1, 1, 1, 1]], [[1, 1, 1, 1], [0, 0, 0, 1]]], np.uint8)  # sums 2, 2, 2, 3
    assert T.generate_mipmaps(img, "nearest-up")[1][0, 0].tolist() == [1, 1, 1, 1]  # 2/4 ties up, 3/4 up
    assert T.generate_mipmaps(img, "floor")[1][0, 0].tolist() == [0, 0, 0, 0]
    assert T.generate_mipmaps(img, "nearest-even")[1][0, 0].tolist() == [0, 0, 0, 1]


@settings(max_examples=40, deadline=None)
@given(fmt=FORMATS_CFG, seed=SEEDS)
def test_lod_fixed_is_monotone_in_rho_exact_at_powers_of_two_and_correctly_rounded(fmt, seed):
    rng = np.random.default_rng(seed)
    F, LB = fmt.coord_frac_bits, fmt.lod_frac_bits
    rho = np.sort(np.unique(rng.integers(1, 1 << 30, 300)))
    zero = np.zeros_like(rho)
    lam = T.lod_fixed(rho, -zero, zero, zero, fmt)
    assert np.all(np.diff(lam) >= 0)
    # any of the four derivatives, either sign, is rho: max of the absolute values
    assert np.array_equal(T.lod_fixed(zero, zero, -rho, rho // 2, fmt), lam)
    k = np.arange(0, 30)
    assert np.array_equal(T.lod_fixed(1 << k, 0 * k, 0 * k, 0 * k, fmt), (k - F) << LB)
    if fmt.filter_rounding in ("nearest-up", "nearest-even"):
        exact = np.log2(rho.astype(np.float64)) - F
        assert np.max(np.abs(lam / 2.0**LB - exact)) <= 2.0 ** -(LB + 1) + 1e-9
    assert T.lod_fixed(np.zeros(1, np.int64), zero[:1], zero[:1], zero[:1], fmt)[0] == T.LOD_NONE


def test_log2_thresholds_are_exact():
    G = 4
    t = T.log2_thresholds(G)
    for j in range(1, 1 << G):
        assert int(t[j]) ** 16 >= 2 ** (60 * 16 + j) > (int(t[j]) - 1) ** 16


def test_level_selection_follows_gl_1_1():
    c = T.c_switch(T.Sampler("nearest_mipmap_nearest", "linear"), 8)
    assert c == 128 and T.c_switch(T.Sampler("linear_mipmap_nearest", "linear"), 8) == 0
    # nearest mipmap: d = ceil(lambda + 1/2) - 1 for lambda > 1/2
    for lam, d in ((0.5, 0), (0.75, 1), (1.5, 1), (1.51, 2), (2.4, 2), (9.0, 3)):
        raw = int(round(lam * 256))
        assert T.fixed_levels(raw, 0, 1, 1, 0, 3, 8)[1] == d, lam
    assert T.fixed_levels(128, 0, 1, 1, 128, 3, 8)[4] == 0  # lambda = c is magnified
    assert T.fixed_levels(1 * 256 + 64, 1, 2, 1, 0, 3, 8)[1:4] == (1, 2, 64)
    assert T.fixed_levels(5 * 256 + 64, 1, 2, 1, 0, 3, 8)[1:4] == (3, 3, 0)


def test_work_counts_texel_fetches_per_filter():
    rng = np.random.default_rng(3)
    tex = random_texture(rng, 16, 16)
    n = 10
    u, v = coords(rng, n, tex, CFG.coord_frac_bits)
    lod = np.full(n, 256 + 77)  # minified, between levels 1 and 2
    for f, per in T.TEXELS_PER_SAMPLE.items():
        _, work, fetches = T.sample_fixed_counts(tex, T.Sampler(f, "linear"), u, v, lod, CFG)
        assert np.all(fetches == per) and work.texel_fetches == per * n and work.minified == n
    _, work, fetches = T.sample_fixed_counts(tex, T.Sampler("linear_mipmap_linear", "nearest"), u, v, -lod, CFG)
    assert np.all(fetches == 1) and work.magnified == n


# ------------------------------------------------------------------------------------- environment


@settings(max_examples=40, deadline=None)
@given(fmt=st.sampled_from(T.FORMATS), seed=SEEDS)
def test_environment_identities(fmt, seed):
    rng = np.random.default_rng(seed)
    n = 50
    colour = rng.integers(0, 256, (n, 4))
    texel = T.expand(rng.integers(0, 256, (n, 1, T.CHANNELS[fmt]), dtype=np.uint8), fmt)[:, 0].astype(np.int64)
    env = rng.integers(0, 256, 4)
    white = np.full((n, 4), 255)
    has_alpha = fmt in ("rgba8", "la8")
    for env_fn, c32, w32, t32, e32 in ((T.environment_fixed, colour, white, texel, env),
                                       (T.environment_llvmpipe, (colour / 255).astype(np.float32), white, texel,
                                        (env / 255).astype(np.float32))):
        assert np.array_equal(env_fn("modulate", fmt, c32, w32, e32), colour)
        rep = env_fn("replace", fmt, c32, t32, e32)
        assert np.array_equal(rep[:, :3], texel[:, :3])
        assert np.array_equal(rep[:, 3], texel[:, 3] if has_alpha else colour[:, 3])
        opaque = texel.copy()
        opaque[:, 3] = 255
        dec = env_fn("decal", fmt, c32, opaque, e32)
        assert np.array_equal(dec[:, :3], opaque[:, :3] if fmt in ("rgba8", "rgb8") else colour[:, :3])
        assert np.array_equal(dec[:, 3], colour[:, 3])
        blk = env_fn("blend", fmt, c32, np.zeros((n, 4), np.int64), e32)  # Ct = 0: the fragment's colour
        assert np.array_equal(blk[:, :3], colour[:, :3])


def test_environment_fixed_rounds_each_product():
    c = np.array([[100, 100, 100, 100]])
    t = np.array([[128, 128, 128, 128]])
    # 100 * 128 / 255 = 50.196...: nearest 50, and with a floor rounding 50 too; 200 * 200 / 255 = 156.86
    assert T.environment_fixed("modulate", "rgba8", c, t, [0] * 4).tolist() == [[50] * 4]
    assert T.environment_fixed("modulate", "rgba8", 2 * c, t + 72, [0] * 4, "floor").tolist() == [[156] * 4]
    assert T.environment_fixed("modulate", "rgba8", 2 * c, t + 72, [0] * 4, "nearest-up").tolist() == [[157] * 4]


# ---------------------------------------------------------------------------------------- llvmpipe


def test_lod_llvmpipe_is_exact_at_powers_of_two_and_piecewise_linear():
    k = np.arange(-6, 10)
    d = (2.0 ** k / 16).astype(np.float32)  # rho = 2**k texels per pixel on a 16-wide texture
    z = np.zeros_like(d)
    assert np.array_equal(T.lod_llvmpipe(d, z, z, z, 16, 16), k.astype(np.float32))
    # rho**2 = 3 * 2**(2k): exponent 2k + 1, so fast_log2 is 2k + 1.5, half of it k + 0.75 (log2(sqrt 3) = 0.79)
    d3 = (np.sqrt(3.0) * 2.0 ** k / 16).astype(np.float32)
    lam = T.lod_llvmpipe(d3, z, z, z, 16, 16)
    assert np.all(np.abs(lam - (k + 0.75)) < 1e-5)
    # the larger of the two axes' lengths: (3, 4) texels per pixel is rho = 5
    lam = T.lod_llvmpipe(np.float32([3 / 16]), np.float32([0]), np.float32([4 / 8]), np.float32([0]), 16, 8)
    assert abs(lam[0] - 0.5 * (4 + 25 / 16 - 1)) < 1e-6 and abs(lam[0] - math.log2(5)) < 0.1


def test_lerp8_rounds_half_up_as_pmulhrsw():
    assert T.lerp8(139, 83, 84) == 84 and T.lerp8(128, 83, 84) == 84 and T.lerp8(127, 83, 84) == 83
    assert T.lerp8(128, 86, 85) == 86 and T.lerp8(129, 86, 85) == 85
    assert T.lerp8(255, 0, 255) == 254 and T.lerp8(0, 17, 200) == 17


def test_unorm8_float_round_trips():
    c = np.arange(256)
    f = np.array([T.unorm8_f32(x) for x in c], np.float32)
    assert np.array_equal(np.rint((f * np.float32(255)).astype(np.float32)), c)


def test_llvmpipe_path_choice():
    assert not T.llvmpipe_uses_soa(T.Sampler(wrap_s="repeat", wrap_t="clamp_to_edge"))
    assert T.llvmpipe_uses_soa(T.Sampler(wrap_s="repeat", wrap_t="clamp"))


# ------------------------------------------------------------------------------- jit and plain Python


@settings(max_examples=10, deadline=None)
@given(w=SIDES, h=SIDES, sampler=samplers(), fmt=FORMATS_CFG, seed=SEEDS, tfmt=st.sampled_from(T.FORMATS),
       mode=st.sampled_from(T.ENV_MODES))
def test_jitted_and_plain_python_agree(w, h, sampler, fmt, seed, tfmt, mode):
    rng = np.random.default_rng(seed)
    tex = random_texture(rng, w, h, tfmt)
    n = 40
    u, v = coords(rng, n, tex, fmt.coord_frac_bits)
    lod = rng.integers(-2 << fmt.lod_frac_bits, 6 << fmt.lod_frac_bits, n)
    d = rng.integers(-5000, 5000, (4, n))
    s, t = (rng.random(n) * 4 - 2).astype(np.float32), (rng.random(n) * 4 - 2).astype(np.float32)
    fl = (rng.random((4, n)) - 0.5).astype(np.float32)
    colour = rng.integers(0, 256, (n, 4))
    env = rng.integers(0, 256, 4)

    def run():
        a = T.sample_fixed_counts(tex, sampler, u, v, lod, fmt)
        lam = T.lod_llvmpipe(*fl, w, h)
        b = T.sample_llvmpipe_full(tex, sampler, s, t, lam)
        return (a[0], a[1], a[2], T.lod_fixed(*d, fmt), lam, b[0], b[1], b[2], b[3],
                T.environment_fixed(mode, tfmt, colour, a[0], env),
                T.environment_llvmpipe(mode, tfmt, (colour / 255).astype(np.float32), b[1],
                                       (env / 255).astype(np.float32)))

    jitted = run()
    with jit.disabled():
        plain = run()
    for x, y in zip(jitted, plain):
        if isinstance(x, np.ndarray):
            assert x.dtype == y.dtype and np.array_equal(x, y)
        else:
            assert x == y


# ---------------------------------------------------------------------------------- bad parameters


def test_bad_parameters_are_value_errors():
    tex = T.Texture((np.zeros((4, 4, 4), np.uint8),))
    one = np.zeros(1, np.int64)
    with pytest.raises(ValueError, match="min_filter must be one of"):
        T.Sampler(min_filter="bilinear")
    with pytest.raises(ValueError, match="wrap_s must be one of"):
        T.Sampler(wrap_s="mirror")
    with pytest.raises(ValueError, match="border must be four 8-bit"):
        T.Sampler(border=(0, 0, 0, 256))
    with pytest.raises(ValueError, match="powers of two"):
        T.Texture((np.zeros((3, 4, 4), np.uint8),))
    with pytest.raises(ValueError, match=r"\(h, w, 4\) uint8"):
        T.Texture((np.zeros((4, 4, 3), np.uint8),))
    with pytest.raises(ValueError, match="complete mipmap pyramid"):
        T.sample_fixed(tex, T.Sampler(), one, one, one, CFG)
    with pytest.raises(ValueError, match="1-D of one length"):
        T.sample_fixed(tex, T.Sampler("linear"), one, np.zeros(2, np.int64), one, CFG)
    with pytest.raises(ValueError, match="larger than texture.max_size"):
        T.sample_fixed(T.Texture((np.zeros((1, 2048, 4), np.uint8),)), T.Sampler("linear"), one, one, one, CFG)
    with pytest.raises(ValueError, match="a rgb8 image is"):
        T.expand(np.zeros((2, 2, 4), np.uint8), "rgb8")
    with pytest.raises(ValueError, match="texture environment mode must be one of"):
        T.environment_fixed("add", "rgba8", np.zeros((1, 4)), np.zeros((1, 4)), [0] * 4)
    with pytest.raises(ValueError, match="8-bit values"):
        T.environment_fixed("modulate", "rgba8", np.full((1, 4), 256), np.zeros((1, 4)), [0] * 4)
    assert not T.Texture((np.zeros((4, 4, 4), np.uint8), np.zeros((2, 2, 4), np.uint8))).complete


def test_expand_follows_gl_base_formats():
    raw = np.array([[[10, 20]]], np.uint8)
    assert T.expand(raw, "la8")[0, 0].tolist() == [10, 10, 10, 20]
    assert T.expand(raw[:, :, :1], "l8")[0, 0].tolist() == [10, 10, 10, 255]
    assert T.expand(np.array([[[1, 2, 3]]], np.uint8), "rgb8")[0, 0].tolist() == [1, 2, 3, 255]
    assert T.border_texel((1, 2, 3, 4), "la8").tolist() == [1, 1, 1, 4]


# ------------------------------------------------------------------------------------------ config


def test_config_section_loads_and_checks():
    vgx = load_config("configs/vgx.toml").texture
    mesa = load_config("configs/gl-mesa.toml").texture
    assert vgx.sampling == "fixed" and mesa.sampling == "llvmpipe"
    with pytest.raises(ConfigError, match="texture.max_size: must be a power of two"):
        config_from_dict({"texture": {"max_size": 1000}})
    with pytest.raises(ConfigError, match="texture.weight_bits"):
        config_from_dict({"texture": {"weight_bits": 0}})
