"""The Image Engines' texture lookup: texel addressing, level of detail, filtering and the texture environment.

What is modelled. The VGX's image engines did the texture lookup (bilinear mipmapped textured fill at
17 Mpixel/s, pstech/26); how they did it, and in what precision, is not published. This unit is
OpenGL 1.1's texturing (section 3.8, tables 3.18 and 3.19) on 2D images of the base formats RGBA, RGB,
L and LA with 8 bits per component and power-of-two sides, in two arithmetics:

- "fixed" (configs/vgx.toml, [texture] in archsim/core/config.py): integers throughout, every format
  an estimate (the reasons are in configs/vgx.toml). A texture coordinate arrives in level-0 texels
  with F = coord_frac_bits fraction bits (u = s * width * 2**F); level L's coordinate is u >> L (floor:
  dropping the low bits). Nearest takes texel floor(u_L / 2**F). Linear takes u_L - 2**(F-1) (the
  half-texel offset of GL's i0 = floor(u - 1/2)), its integer part i0 and its fraction, rounded to W =
  weight_bits by weight_rounding (a weight a in [0, 2**W]); the bilinear colour is the exact sum
  sum t_ij (2**W - a or a)(2**W - b or b) and, for the *_mipmap_linear filters, the two levels' sums
  weighted 2**L - f and f by lambda's fraction f (L = lod_frac_bits), rounded ONCE to 8 bits by
  filter_rounding. So the colour is a correctly rounded convex combination: it lies within the
  min and max of the texels read, a texel centre under linear returns the texel exactly, a constant
  texture samples to its constant. The level of detail lambda = log2(rho) in L fraction bits, with rho
  = max(|du/dx|, |du/dy|, |dv/dx|, |dv/dy|) (an estimate: the bound OpenGL allows, max(m_u, m_v) <= rho
  <= m_u + m_v of section 3.8.5, reached by comparators and no multiplier or square root), log2
  correctly rounded by filter_rounding (exact integer threshold tables, lod_fixed). Level selection is
  OpenGL 1.1 section 3.8.8's, with its c = 0.5 switch-over point when the magnification filter is
  linear and the minification filter is nearest_mipmap_nearest or nearest_mipmap_linear. The texture
  environment (environment_fixed) is table 3.18/3.19 per base format with each product of two 8-bit
  values over 255 rounded by env_rounding (the exact rational: a denominator of 255 has no ties).

- "llvmpipe" (configs/gl-mesa.toml): Mesa 22.3.6 llvmpipe's sampling, step for step, so that archsim's
  gl-mesa mode matches the Mesa oracle (tests/units/test_texture_mesa.py). What was read in Mesa's
  source (src/gallium/auxiliary/gallivm/) and what was found by experiment against the installed
  llvmpipe (libosmesa6 22.3.6, LLVM 15, an AVX2 machine):

  * Path. lp_bld_sample_soa.c lp_build_sample_soa_code samples 8-bit unorm formats (all four here) on
    the AoS path (lp_bld_sample_aos.c) when every wrap mode is a "simple" one (lp_is_simple_wrap_mode:
    repeat and clamp_to_edge); GL_CLAMP (PIPE_TEX_WRAP_CLAMP) on either axis takes the float SoA path.
  * Level of detail (lp_bld_sample.c lp_build_lod_selector, lp_build_rho). GALLIVM_PERF's rho_approx and
    brilinear are opt-in (the strings in libOSMesa.so.8: "enable rho_approx optimization", "enable
    brilinear optimization"), so by default rho is not approximated: rho**2 = max((dsdx w)**2 + (dtdx
    h)**2, (dsdy w)**2 + (dtdy h)**2), each product and sum a float32 operation, from the per-quad
    differences of the normalized coordinates (lp_build_packed_ddx_ddy_twocoord; one lod per 2x2 quad,
    no_quad_lod being opt-in too). With no lod bias and GL's default min/max lod (the fast path of
    lp_build_lod_selector): for the mipmap-linear filters lambda = 0.5 * lp_build_fast_log2(rho**2),
    fast_log2(x) = (exponent - 1) + mantissa in [1, 2) (a piecewise-linear log2, exact at powers of
    two), float32 throughout; lp_build_ifloor_fract splits it, lp_build_linear_mip_levels clamps the
    two levels to the pyramid (a fraction of 0 at either end), and lp_build_sample_mipmap makes the
    fraction an 8-bit weight by truncation (FPToSI of fpart * 256). For the nearest-mipmap and
    non-mipmap filters the level is lp_build_ilog2_sqrt(rho**2) = (exponent(rho**2) + 1) >> 1, which
    lod_llvmpipe's lambda gives as floor(lambda + 1/2) (the same integer except where float32's
    rounding of (exponent - 1) + mantissa reaches the next integer: mantissas within 2**-23 * |exponent|
    of 2); minification is rho**2 > 1, i.e. lambda > 0 (c = 0 always, the comment in
    lp_build_lod_selector quotes GL 4.1). When the min and mag filters are equal no min/mag decision is
    made at all (lp_build_sample_aos). (llvmpipe takes the decision of a vector of 8 pixels, two quads,
    from its first quad: lod is passed per fragment here, and the two agree when a quad pair has one lod.)
  * AoS coordinates (lp_build_sample_image_linear, _nearest): linear: iround(s * float(size << 8))
    (one float32 product, round half to even: cvtps2dq), minus 128 (the half texel), >> 8 for the
    texel, & 255 for the 8-bit weight; nearest: ifloor(s * float(size)). Wrap (lp_build_sample_wrap_
    linear_int, block length 1): repeat: i & (size - 1) for both texels; clamp_to_edge: i0 and i1 each
    clamped to [0, size - 1].
  * AoS filtering (lp_bld_arit.c lp_build_lerp, LP_BLD_LERP_PRESCALED_WEIGHTS, on 16-bit lanes):
    v0 + ((w * (v1 - v0) + 128) >> 8), i.e. the product rounded half up: llvmpipe uses pmulhrsw
    (x86 ssse3/avx2) for (w * (delta << 7)) rounded at bit 15. Found by experiment too: a 2-texel ramp
    (83 -> 84) at weight 139 gives 84, where a truncating lerp gives 83. Bilinear is lerp in s on both
    rows, then in t (lp_build_lerp_2d); trilinear lerps the two levels' 8-bit colours by the 8-bit lod
    weight. The 8-bit result becomes float32 as c * f32(1/255) (lp_build_rgba8_to_fi32_soa,
    lp_build_unsigned_norm_to_float).
  * SoA coordinates and filtering (lp_bld_sample_soa.c lp_build_sample_wrap_linear, _nearest): float32
    u = s * size; linear: repeat: u - 0.5, floor and fraction, both texels & (size - 1); clamp_to_edge:
    min(u, size) - 0.5, max(., 0), floor and fraction, i1 = min(i0 + 1, size - 1); clamp: clamp(u, 0,
    size) - 0.5, floor and fraction, texels outside the image are the border colour; nearest: floor(u),
    repeat & (size - 1), clamp and clamp_to_edge clamped to [0, size - 1]. The border colour is GL's
    float border colour itself (float32, clamped to [0, 1]: lp_build_clamp_border_color, which clamps
    for unorm formats and does not quantize them, its comment says so; lp_build_sample_texel_soa
    selects it per channel), not the 8-bit value nearest it: a border of 0.5 is f32(0.5), not 128/255
    nor 127/255 (by experiment: a GL_CLAMP quad whose border is (0.2, 0.5, 0.9, 0.7) differs from Mesa
    by 1 in green, blue and alpha on up to half its pixels, through every environment, when the border
    is quantized, and in none when it is not; red, 0.2 = 51/255, and every L8 case, which takes red,
    never differed). Sampler.border_float carries GL's floats (the decoder sets it), border_float32 maps
    them to the base format. Texels are c * f32(1/255);
    the lerps are float32 fused multiply-adds w * (v1 - v0) + v0 (lp_build_lerp -> lp_build_mad ->
    llvm.fmuladd, fused by this machine's FMA unit: archsim/core/floats.py).
  * Texture environment (src/mesa/main/texstate.c turns the legacy modes into combine state,
    src/mesa/main/ff_fragment_shader.cpp emits them, interpolation as a lrp that NIR lowers; its form
    found by experiment: Cf (1 - w) + C w, each operation a float32 rounding, unfused): modulate Cf * Ct;
    replace Ct; decal rgb Cf (1 - At) + Ct At (RGBA; RGB: Ct; L and LA, which GL 1.1 leaves undefined:
    Cf, as Mesa does after NV_texture_shader); blend rgb Cf (1 - Ct) + Cc Ct;
    alpha Af, or Af * At where the texture has alpha (Ct for replace). The fragment's colour is its
    interpolated float32 colour; the result goes to 8 bits as the rest of archsim's llvmpipe mode does
    (span_processor.unorm_f32: round half to even of f32(c * 255), saturated). The tests check every
    step against Mesa.

GL_CLAMP on the fixed path is GL 1.1's: the coordinate is clamped to [0, 1] (u to [0, width 2**F])
before the lookup and a texel outside the image is the border colour (border_texel: as a texel of the
texture's base format). Texel reads are counted as the filter's footprint (nearest 1, bilinear 4, times
two levels when the level weight is nonzero), zero weights included.

The calls: sample_fixed / sample_fixed_counts (with the per-fragment fetch counts), lod_fixed,
environment_fixed; sample_llvmpipe / sample_llvmpipe_full (with the float32 texels and the fetch counts),
lod_llvmpipe, environment_llvmpipe. A fragment kernel may call the per-fragment helpers itself
(fixed_levels, fixed_level_taps, fixed_tap_sum, lp_levels, aos_level, soa_level, env_fixed_one, env_f32_one).

Layout. A Texture holds its levels as uint8 (h, w, 4) RGBA arrays (expand gives RGBA from the base
formats), row 0 first (t = 0), as glTexImage2D takes them. The per-fragment work runs in numba kernels
over int64/float32 arrays (one texel wrap and address core, texel_row, shared by every path); the Python
functions check parameters once per call and raise ValueError with what is wrong.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np

from archsim.core.fixedpoint import ROUNDING_CODE, Rounding, round_quotient_code, round_shift_code
from archsim.core.floats import fma_f32
from archsim.core import jit
from archsim.core.jit import borrow, helper, kernel
from archsim.core.stats import WorkRecord, counter
from archsim.units.span_processor import unorm_f32

FORMATS = ("rgba8", "rgb8", "l8", "la8")  # base formats of a texture image (8 bits per component)
FILTERS = ("nearest", "linear", "nearest_mipmap_nearest", "linear_mipmap_nearest", "nearest_mipmap_linear",
           "linear_mipmap_linear")
WRAPS = ("repeat", "clamp", "clamp_to_edge")  # GL_REPEAT, GL_CLAMP (border colour, GL 1.0), GL_CLAMP_TO_EDGE
ENV_MODES = ("modulate", "decal", "replace", "blend")

CHANNELS = {"rgba8": 4, "rgb8": 3, "l8": 1, "la8": 2}
FORMAT_CODE = {f: i for i, f in enumerate(FORMATS)}
WRAP_CODE = {w: i for i, w in enumerate(WRAPS)}
ENV_CODE = {m: i for i, m in enumerate(ENV_MODES)}
# A filter as (image filter: 0 nearest, 1 linear; mipmap filter: 0 none, 1 nearest, 2 linear)
FILTER_PARTS = {"nearest": (0, 0), "linear": (1, 0), "nearest_mipmap_nearest": (0, 1),
                "linear_mipmap_nearest": (1, 1), "nearest_mipmap_linear": (0, 2), "linear_mipmap_linear": (1, 2)}
TEXELS_PER_SAMPLE = {"nearest": 1, "linear": 4, "nearest_mipmap_nearest": 1, "linear_mipmap_nearest": 4,
                     "nearest_mipmap_linear": 2, "linear_mipmap_linear": 8}
WRAP_REPEAT, WRAP_CLAMP, WRAP_CLAMP_TO_EDGE = 0, 1, 2
FMT_RGBA, FMT_RGB, FMT_L, FMT_LA = 0, 1, 2, 3
ENV_MODULATE, ENV_DECAL, ENV_REPLACE, ENV_BLEND = 0, 1, 2, 3
LOD_NONE = -(1 << 40)  # lod_fixed's lambda for rho = 0 (no texel step at all): magnified by any c
UNORM8_SCALE = np.float32(1.0 / 255.0)  # lp_build_unsigned_norm_to_float's constant, rounded to float32


def _check_choice(what: str, value, choices) -> str:
    if value not in choices:
        raise ValueError(f"{what} must be one of {', '.join(choices)}; got {value!r}")
    return value


def _is_pow2(n: int) -> bool:
    return n >= 1 and not n & (n - 1)


# ------------------------------------------------------------------------------------ images and levels


def expand(image: np.ndarray, fmt: str) -> np.ndarray:
    """A uint8 (h, w, c) image of base format fmt (c = its components; (h, w) for l8 too) as (h, w, 4)
    RGBA, as OpenGL 1.1 table 3.15 maps base formats to texels: L -> (L, L, L, 255), LA -> (L, L, L, A),
    RGB -> (R, G, B, 255)."""
    _check_choice("texture format", fmt, FORMATS)
    img = np.asarray(image)
    if img.dtype != np.uint8:
        raise ValueError(f"a texture image is uint8, not {img.dtype}")
    c = CHANNELS[fmt]
    if img.ndim == 2 and c == 1:
        img = img[:, :, None]
    if img.ndim != 3 or img.shape[2] != c:
        raise ValueError(f"a {fmt} image is (h, w, {c}), not {img.shape}")
    h, w = img.shape[:2]
    out = np.empty((h, w, 4), np.uint8)
    out[:, :, 3] = 255
    if fmt in ("rgba8", "rgb8"):
        out[:, :, :c] = img
    else:
        out[:, :, :3] = img[:, :, :1]
        if fmt == "la8":
            out[:, :, 3] = img[:, :, 1]
    return out


def generate_mipmaps(level0: np.ndarray, rounding: Rounding | str = Rounding.NEAREST_UP) -> tuple[np.ndarray, ...]:
    """Every level of a (h, w, 4) uint8 power-of-two image down to 1x1: each texel of level i+1 the box
    filter of the 2x2 texels of level i it covers (2x1 or 1x2 once a side is 1), the sum over the count
    rounded by `rounding` (nearest-up: add half and shift, the choice of a hardware adder; GL leaves the
    filter to the implementation: gluBuild2DMipmaps and Mesa's _mesa_generate_mipmap average 2x2
    boxes too, Mesa's do_row for unsigned bytes adding half before its division)."""
    img = np.asarray(level0)
    if img.dtype != np.uint8 or img.ndim != 3 or img.shape[2] != 4:
        raise ValueError(f"generate_mipmaps takes a (h, w, 4) uint8 image, not {img.dtype} {img.shape}")
    h, w = img.shape[:2]
    if not (_is_pow2(h) and _is_pow2(w)):
        raise ValueError(f"texture sides must be powers of two, got {w}x{h}")
    code = ROUNDING_CODE[Rounding(rounding)]
    levels = [img]
    cur = img.astype(np.int64)
    while cur.shape[0] > 1 or cur.shape[1] > 1:
        if cur.shape[0] > 1:
            cur = cur[0::2] + cur[1::2]
            rows = 1
        else:
            rows = 0
        if cur.shape[1] > 1:
            cur = cur[:, 0::2] + cur[:, 1::2]
            cols = 1
        else:
            cols = 0
        cur = round_shift_code(cur, rows + cols, code)  # sum of 2**(rows + cols) texels over their count
        levels.append(cur.astype(np.uint8))
    return tuple(levels)


@dataclass(frozen=True, eq=False)
class Texture:
    """A 2D texture: its levels as (h, w, 4) uint8 RGBA (expand), level 0 first, each level's rows
    bottom to top (row 0 is t = 0), and its base format (which decides the texture environment).
    Compared and hashed by identity (its arrays are large; the kernels' packed view is cached on it)."""

    levels: tuple
    format: str = "rgba8"

    def __post_init__(self):
        _check_choice("texture format", self.format, FORMATS)
        levels = tuple(np.asarray(lv) for lv in self.levels)
        if not levels:
            raise ValueError("a texture needs at least level 0")
        for i, lv in enumerate(levels):
            if lv.dtype != np.uint8 or lv.ndim != 3 or lv.shape[2] != 4:
                raise ValueError(f"texture level {i} must be (h, w, 4) uint8 (see expand), not {lv.dtype} {lv.shape}")
            if not (_is_pow2(lv.shape[0]) and _is_pow2(lv.shape[1])):
                raise ValueError(f"texture level {i} is {lv.shape[1]}x{lv.shape[0]}: sides must be powers of two")
        object.__setattr__(self, "levels", levels)

    @property
    def width(self) -> int:
        return int(self.levels[0].shape[1])

    @property
    def height(self) -> int:
        return int(self.levels[0].shape[0])

    @property
    def max_level(self) -> int:
        """q of OpenGL 1.1 section 3.8.8: the last level of a complete pyramid, log2 of the longer side."""
        return max(self.width, self.height).bit_length() - 1

    @property
    def complete(self) -> bool:
        """Mipmap completeness (OpenGL 1.1 section 3.8.9): levels 0..q, level i of size
        max(1, w >> i) x max(1, h >> i)."""
        if len(self.levels) != self.max_level + 1:
            return False
        return all(lv.shape[:2] == (max(1, self.height >> i), max(1, self.width >> i))
                   for i, lv in enumerate(self.levels))

    def check_size(self, max_size: int) -> None:
        if self.width > max_size or self.height > max_size:
            raise ValueError(f"texture is {self.width}x{self.height}, larger than texture.max_size = {max_size}")

    @functools.cached_property
    def packed(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """The kernels' view: texels (N, 4) int64 of every level, row by row; each level's first texel,
        width and height (int64)."""
        widths = np.array([lv.shape[1] for lv in self.levels], np.int64)
        heights = np.array([lv.shape[0] for lv in self.levels], np.int64)
        offsets = np.concatenate([[0], np.cumsum(widths * heights)[:-1]]).astype(np.int64)
        texels = np.concatenate([lv.reshape(-1, 4) for lv in self.levels]).astype(np.int64)
        return texels, offsets, widths, heights


@dataclass(frozen=True)
class Sampler:
    """Texture parameters (OpenGL 1.1 section 3.8.4; the defaults are GL's initial state)."""

    min_filter: str = "nearest_mipmap_linear"
    mag_filter: str = "linear"
    wrap_s: str = "repeat"
    wrap_t: str = "repeat"
    border: tuple = (0, 0, 0, 0)  # the border colour, 8-bit RGBA (GL's floats times 255, to nearest)
    # GL's float border colour (glTexParameterfv's values clamped to [0, 1]), which llvmpipe's SoA path
    # uses unquantized (border_float32); None: border / 255
    border_float: tuple | None = None

    def __post_init__(self):
        _check_choice("min_filter", self.min_filter, FILTERS)
        _check_choice("mag_filter", self.mag_filter, ("nearest", "linear"))
        _check_choice("wrap_s", self.wrap_s, WRAPS)
        _check_choice("wrap_t", self.wrap_t, WRAPS)
        border = tuple(int(c) for c in self.border)
        if len(border) != 4 or not all(0 <= c <= 255 for c in border):
            raise ValueError(f"border must be four 8-bit values, got {self.border!r}")
        object.__setattr__(self, "border", border)
        if self.border_float is not None:
            bf = tuple(float(c) for c in self.border_float)
            if len(bf) != 4 or not all(0.0 <= c <= 1.0 for c in bf):
                raise ValueError(f"border_float must be four values in [0, 1], got {self.border_float!r}")
            object.__setattr__(self, "border_float", bf)

    @property
    def mipmapped(self) -> bool:
        return FILTER_PARTS[self.min_filter][1] != 0

    def codes(self) -> np.ndarray:
        """(min image filter, min mipmap filter, mag filter, wrap s, wrap t) as the kernels take them."""
        return np.array([*FILTER_PARTS[self.min_filter], FILTER_PARTS[self.mag_filter][0],
                         WRAP_CODE[self.wrap_s], WRAP_CODE[self.wrap_t]], np.int64)


def _as_base_format(b: np.ndarray, fmt: str, one) -> np.ndarray:
    """An RGBA colour (4,) as the texture's base format sees it (one: the value of full alpha)."""
    b = b.copy()
    if fmt == "rgb8":
        b[3] = one
    elif fmt == "l8":
        b[:] = (b[0], b[0], b[0], one)
    elif fmt == "la8":
        b[:3] = b[0]
    return b


def border_texel(border, fmt: str) -> np.ndarray:
    """The border colour as a texel of the texture's base format (OpenGL 1.1 section 3.8.4: it is
    converted as the image is: L takes red, LA red and alpha, RGB forces alpha to 255): (4,) int64."""
    return _as_base_format(np.array(border, np.int64), fmt, 255)


def border_float32(sampler: Sampler, fmt: str) -> np.ndarray:
    """The border colour llvmpipe's SoA path puts in place of a texel outside the image: GL's float
    border colour (sampler.border_float, or border / 255) rounded to float32, clamped to [0, 1] and not
    quantized to the 8-bit format (lp_bld_sample_soa.c lp_build_clamp_border_color: "technically
    probably should also quantize the data"; lp_build_sample_texel_soa selects it per channel), and
    mapped to the base format as border_texel does (the state tracker's st_translate_color): (4,) float32."""
    bf = np.array(sampler.border, np.float64) / 255.0 if sampler.border_float is None else np.array(sampler.border_float)
    return _as_base_format(bf.astype(np.float32), fmt, np.float32(1))


@dataclass
class TextureWork(WorkRecord):
    """The texture unit's work in one draw call (or summed over many)."""

    fragments: int = counter("fragments", "fragments textured")
    texel_fetches: int = counter("texels", "texels read (nearest 1, bilinear 4, trilinear 8, nearest-mipmap-linear "
                                 "2 per fragment)")
    magnified: int = counter("fragments", "fragments sampled with the magnification filter")
    minified: int = counter("fragments", "fragments sampled with the minification filter")
    nearest: int = counter("fragments", "fragments filtered nearest in one level")
    bilinear: int = counter("fragments", "fragments filtered bilinearly in one level")
    two_level: int = counter("fragments", "fragments filtered across two mipmap levels (a nonzero level weight)")
    border_texels: int = counter("texels", "texels that were the border colour (wrap clamp)")


def _work(n: int, fetches: np.ndarray, kinds: np.ndarray) -> TextureWork:
    """kinds: per fragment bit 0 minified, bit 1 linear, bit 2 two levels; bits 3.. border texels."""
    k = kinds
    return TextureWork(fragments=n, texel_fetches=int(fetches.sum()), minified=int(np.count_nonzero(k & 1)),
                       magnified=int(n - np.count_nonzero(k & 1)),
                       nearest=int(np.count_nonzero((k & 2) == 0)), bilinear=int(np.count_nonzero(k & 2)),
                       two_level=int(np.count_nonzero(k & 4)), border_texels=int((k >> 3).sum()))


# -------------------------------------------------------------------------------- the shared fetch core


@helper
def wrap_index(i, size, wrap):
    """Texel index i on an axis of `size` texels under a wrap mode: repeat i mod size (size a power of
    two, so i & (size - 1): floor modulo for any sign), clamp_to_edge clamped to [0, size - 1], clamp
    -1 outside the image (the border colour)."""
    if wrap == 0:
        return i & (size - 1)
    if wrap == 2:
        return min(max(i, 0), size - 1)
    if i < 0 or i >= size:
        return -1
    return i


@helper
def texel_row(offs, widths, heights, level, i, j, wrap_s, wrap_t):
    """The row of texels that holds texel (i, j) of `level` after wrapping, or -1 for the border colour."""
    w = widths[level]
    ii = wrap_index(i, w, wrap_s)
    jj = wrap_index(j, heights[level], wrap_t)
    if ii < 0 or jj < 0:
        return -1
    return offs[level] + jj * w + ii


@helper
def texel_value(texels, border, row, c):
    """Component c of the texel in `row` (texel_row), or of the border colour for -1."""
    if row < 0:
        return border[c]
    return texels[row, c]


@helper
def texel_at(texels, offs, widths, heights, level, i, j, wrap_s, wrap_t, border, c):
    """Component c of texel (i, j) of `level` after wrapping, or of the border colour; the second value
    is 1 when it was the border colour."""
    row = texel_row(offs, widths, heights, level, i, j, wrap_s, wrap_t)
    if row < 0:  # (two returns, not a conditional in one: numba's SSA pass warns on that once inlined)
        return border[c], 1
    return texels[row, c], 0


# --------------------------------------------------------------------------------------- fixed point


@helper
def fixed_levels(lod, min_img, min_mip, mag_img, c_raw, last, LB):
    """OpenGL 1.1 section 3.8.8 on lambda `lod` (LB fraction bits): (image filter, level d1, level d2,
    weight of d2 in LB bits, 1 if minified). c_raw is the switch-over point c in LB bits."""
    if lod <= c_raw:
        return mag_img, 0, 0, 0, 0
    if min_mip == 0:
        return min_img, 0, 0, 0, 1
    one = 1 << LB
    if min_mip == 1:
        half = one >> 1
        d = 0
        if lod > half:  # d = ceil(lambda + 1/2) - 1
            d = -((-(lod + half)) >> LB) - 1
        return min_img, min(d, last), 0, 0, 1
    d1 = lod >> LB  # lod > c >= 0, so floor is >= 0
    if d1 >= last:
        return min_img, last, last, 0, 1
    return min_img, d1, d1 + 1, lod & (one - 1), 1


@helper
def fixed_axis(u, level, F, W, linear, wcode):
    """A level-0 coordinate u (F fraction bits) on `level`: nearest (linear 0): (texel, texel, 0);
    linear (1): (i0, i0 + 1, weight of i1 in W bits, rounded by wcode), from u_L - 1/2."""
    ul = (u >> level) - linear * (1 << (F - 1))  # u >> level: floor, the level's coordinate in F bits
    i0 = ul >> F
    fr = (ul & ((1 << F) - 1)) * linear
    a = round_shift_code(fr << max(W - F, 0), max(F - W, 0), wcode)  # exact when W >= F
    return i0, i0 + linear, a


@helper
def fixed_level_taps(offs, widths, heights, level, u, v, F, W, linear, wcode, wrap_s, wrap_t):
    """Where one level's filter reads for the level-0 coordinates (u, v) (F fraction bits): the rows of
    its four taps t00, t10, t01, t11 (texel_row: -1 for the border colour), the weights a, b of the
    second column and row in W bits, and how many taps are the border colour. Nearest (linear 0):
    the one texel four times over, a = b = 0, so that fixed_tap_sum gives it times 2**(2W)."""
    i0, i1, a = fixed_axis(u, level, F, W, linear, wcode)
    j0, j1, b = fixed_axis(v, level, F, W, linear, wcode)
    r00 = texel_row(offs, widths, heights, level, i0, j0, wrap_s, wrap_t)
    if not linear:
        return r00, r00, r00, r00, a, b, 1 if r00 < 0 else 0
    r10 = texel_row(offs, widths, heights, level, i1, j0, wrap_s, wrap_t)
    r01 = texel_row(offs, widths, heights, level, i0, j1, wrap_s, wrap_t)
    r11 = texel_row(offs, widths, heights, level, i1, j1, wrap_s, wrap_t)
    nb = (1 if r00 < 0 else 0) + (1 if r10 < 0 else 0) + (1 if r01 < 0 else 0) + (1 if r11 < 0 else 0)
    return r00, r10, r01, r11, a, b, nb


@helper
def fixed_tap_sum(texels, border, r00, r10, r01, r11, a, b, W, c):
    """The exact weighted sum of component c of a level's taps (fixed_level_taps), in units of
    2**-(2W). Headroom: 255 * 2**(2W) < 2**33."""
    one = 1 << W
    t00, t10 = texel_value(texels, border, r00, c), texel_value(texels, border, r10, c)
    t01, t11 = texel_value(texels, border, r01, c), texel_value(texels, border, r11, c)
    return (t00 * (one - a) + t10 * a) * (one - b) + (t01 * (one - a) + t11 * a) * b


@helper
def clamp_coord(u, lo, hi):
    return min(max(u, lo), hi)


@kernel
def _sample_fixed_kernel(u, v, lod, texels, offs, widths, heights, codes, border, F, W, LB, wcode, fcode, c_raw,
                         out, fetches, kinds):
    """Every fragment's filtered colour under the fixed-point formats (see the module docstring).
    Fragments are independent: a large draw call's run in chunks side by side (jit.run_split)."""
    texels, offs, widths, heights = borrow(texels), borrow(offs), borrow(widths), borrow(heights)
    border = borrow(border)
    last = widths.shape[0] - 1
    min_img, min_mip, mag_img, wrap_s, wrap_t = codes[0], codes[1], codes[2], codes[3], codes[4]
    umax = widths[0] << F
    vmax = heights[0] << F
    for k in range(u.shape[0]):
        img, d1, d2, f, minified = fixed_levels(lod[k], min_img, min_mip, mag_img, c_raw, last, LB)
        uk = u[k]
        vk = v[k]
        if wrap_s == 1:  # GL_CLAMP clamps s to [0, 1] before the lookup
            uk = clamp_coord(uk, 0, umax)
        if wrap_t == 1:
            vk = clamp_coord(vk, 0, vmax)
        two = f != 0
        nb = 0
        # each level's taps found once for the four components (their wrapping and addresses were a
        # third of the sampler's time when found per component); one call site per helper, each
        # inlined once; the weighted sums gather in out, then are rounded
        for li in range(2 if two else 1):
            r00, r10, r01, r11, a, b, nbl = fixed_level_taps(offs, widths, heights, d2 if li else d1, uk, vk, F, W,
                                                             img, wcode, wrap_s, wrap_t)
            nb += nbl
            weight = f if li else (1 << LB) - f
            for c in range(4):
                # Headroom: 255 * 2**(2W + LB) < 2**8 * 2**(24 + 8) = 2**40 (W <= 12, LB <= 8), for the two levels' sum
                sl = fixed_tap_sum(texels, border, r00, r10, r01, r11, a, b, W, c) * weight
                out[k, c] = out[k, c] + sl if li else sl
        for c in range(4):
            out[k, c] = round_shift_code(out[k, c], 2 * W + LB, fcode)
        per_level = 4 if img else 1
        fetches[k] = per_level * (2 if two else 1)
        kinds[k] = minified + 2 * img + 4 * two + 8 * nb


def _fixed_params(fmt) -> tuple[int, int, int, int, int]:
    F, LB, W = int(fmt.coord_frac_bits), int(fmt.lod_frac_bits), int(fmt.weight_bits)
    if not 1 <= F <= 16 or not 1 <= LB <= 8 or not 1 <= W <= 12:
        raise ValueError(f"texture formats out of range: coord_frac_bits {F} (1..16), lod_frac_bits {LB} (1..8), "
                         f"weight_bits {W} (1..12)")
    return F, LB, W, ROUNDING_CODE[Rounding(fmt.weight_rounding)], ROUNDING_CODE[Rounding(fmt.filter_rounding)]


def _check_sampling(tex: Texture, sampler: Sampler, n_arrays) -> None:
    if not isinstance(tex, Texture):
        raise ValueError(f"tex must be a Texture, not {type(tex).__name__}")
    if not isinstance(sampler, Sampler):
        raise ValueError(f"sampler must be a Sampler, not {type(sampler).__name__}")
    if sampler.mipmapped and not tex.complete:
        raise ValueError(f"min_filter {sampler.min_filter} needs a complete mipmap pyramid (levels 0..{tex.max_level} "
                         f"halving down to 1x1); this texture has {len(tex.levels)} level(s) "
                         "(OpenGL disables texturing then: the caller decides)")
    sizes = {np.shape(a) for a in n_arrays}
    if len(sizes) != 1 or len(next(iter(sizes))) != 1:
        raise ValueError(f"the per-fragment arrays must be 1-D of one length, got shapes {sorted(sizes)}")


def c_switch(sampler: Sampler, lod_frac_bits: int) -> int:
    """OpenGL 1.1's switch-over point c in lod_frac_bits: 0.5 when the magnification filter is linear
    and the minification filter nearest_mipmap_nearest or nearest_mipmap_linear, else 0."""
    if sampler.mag_filter == "linear" and sampler.min_filter in ("nearest_mipmap_nearest", "nearest_mipmap_linear"):
        return 1 << (lod_frac_bits - 1)
    return 0


def sample_fixed(tex: Texture, sampler: Sampler, u, v, lod, fmt) -> tuple[np.ndarray, TextureWork]:
    """The filtered texels (n, 4) int64 8-bit of n fragments, and the work, under the fixed-point formats
    of fmt (a TextureConfig): u, v int64 level-0 texel coordinates with coord_frac_bits fraction bits
    (any sign), lod int64 lambda with lod_frac_bits (lod_fixed). sample_fixed_counts gives the
    per-fragment texel fetch counts too."""
    colours, work, _ = sample_fixed_counts(tex, sampler, u, v, lod, fmt)
    return colours, work


def sample_fixed_counts(tex: Texture, sampler: Sampler, u, v, lod, fmt):
    """sample_fixed, and the per-fragment texel fetch counts (n,) int64 (for the timing model)."""
    _check_sampling(tex, sampler, (u, v, lod))
    tex.check_size(int(getattr(fmt, "max_size", 1 << 30)))
    F, LB, W, wcode, fcode = _fixed_params(fmt)
    u, v, lod = (np.ascontiguousarray(a, dtype=np.int64) for a in (u, v, lod))
    # Headroom: |u|, |v| < 2**40 keeps u - 2**(F-1) and the clamps far inside int64
    for name, a in (("u", u), ("v", v)):
        if a.size and int(np.max(np.abs(a))) >= 1 << 40:
            raise ValueError(f"texture coordinate {name} beyond 2**40 (the unit's coordinate range)")
    texels, offs, widths, heights = tex.packed
    n = u.shape[0]
    out = np.empty((n, 4), np.int64)
    fetches = np.empty(n, np.int64)
    kinds = np.empty(n, np.int64)
    border = border_texel(sampler.border, tex.format)
    shared = (texels, offs, widths, heights, sampler.codes(), border, F, W, LB, wcode, fcode, c_switch(sampler, LB))
    jit.run_split(lambda a, b: _sample_fixed_kernel(u[a:b], v[a:b], lod[a:b], *shared, out[a:b], fetches[a:b],
                                                    kinds[a:b]), n)
    return out, _work(n, fetches, kinds), fetches


@functools.lru_cache(maxsize=16)
def log2_thresholds(G: int) -> np.ndarray:
    """T[j] = ceil(2**(60 + j / 2**G)) for j = 0 .. 2**G - 1, exactly (int64): a mantissa m in
    [2**60, 2**61) has floor(2**G log2(m / 2**60)) = the number of j >= 1 with T[j] <= m, because
    2**(j / 2**G) is irrational for 0 < j < 2**G, so m is never equal to the real threshold. Each T[j]
    is the least integer t with t**(2**G) >= 2**(60 2**G + j): estimated in 60-digit decimal arithmetic,
    then settled by exact integer powers."""
    import decimal

    n = 1 << G
    out = np.empty(n, np.int64)
    out[0] = 1 << 60
    ctx = decimal.Context(prec=60)
    ln2 = ctx.ln(decimal.Decimal(2))
    for j in range(1, n):
        target = 1 << (60 * n + j)
        t = int(ctx.multiply(ctx.exp(ctx.multiply(ln2, decimal.Decimal(j) / n)), decimal.Decimal(1 << 60))) + 1
        while t ** n < target:
            t += 1
        while (t - 1) ** n >= target:
            t -= 1
        out[j] = t
    return out


@helper
def log2_fixed(x, thresholds, G, out_bits, code):
    """log2(x) for an integer x > 0 in out_bits fraction bits, rounded by `code`, exactly: the floor
    at G = out_bits + 1 bits from the threshold table (log2_thresholds(G)), whether it is exact (x a
    power of two), and the rounding decided on 2 floor + (1 if inexact) over 4 (the inexact half-unit
    lies strictly between the floor and the next value, so every rounding sees the right side)."""
    e = 0
    t = x
    while t > 1:
        t = t >> 1
        e += 1
    if e <= 60:
        m = x << (60 - e)
    else:
        m = x >> (e - 60)  # floor(x / 2**s) >= T  <=>  x >= T 2**s for integer T: exact
    lo = 0
    hi = thresholds.shape[0] - 1
    while lo < hi:  # the last j with T[j] <= m
        mid = (lo + hi + 1) >> 1
        if thresholds[mid] <= m:
            lo = mid
        else:
            hi = mid - 1
    q = (e << G) + lo
    inexact = 1 if (x & (x - 1)) != 0 else 0
    num = 2 * q + inexact
    den = 1 << (G - out_bits + 1)
    qq = num >> (G - out_bits + 1)
    return round_quotient_code(qq, num - qq * den, den, num, code)


@kernel
def _lod_fixed_kernel(dudx, dudy, dvdx, dvdy, thresholds, G, F, LB, code, out):
    for k in range(out.shape[0]):
        rho = max(max(abs(dudx[k]), abs(dudy[k])), max(abs(dvdx[k]), abs(dvdy[k])))
        if rho == 0:
            out[k] = -(1 << 40)
        else:
            out[k] = log2_fixed(rho, thresholds, G, LB, code) - (F << LB)


def lod_fixed(dudx, dudy, dvdx, dvdy, fmt) -> np.ndarray:
    """lambda = log2(rho), rho = max(|du/dx|, |du/dy|, |dv/dx|, |dv/dy|) (inputs in level-0 texels with
    coord_frac_bits fraction bits, like u and v), as int64 with lod_frac_bits fraction bits, correctly
    rounded by filter_rounding; rho = 0 gives LOD_NONE (magnified)."""
    F, LB, _, _, fcode = _fixed_params(fmt)
    arrs = [np.ascontiguousarray(a, dtype=np.int64) for a in (dudx, dudy, dvdx, dvdy)]
    if len({a.shape for a in arrs}) != 1 or arrs[0].ndim != 1:
        raise ValueError("lod_fixed's four derivative arrays must be 1-D of one length")
    for a in arrs:
        if a.size and int(np.max(np.abs(a))) >= 1 << 62:
            raise ValueError("a texture derivative beyond 2**62")
    G = LB + 1
    out = np.empty(arrs[0].shape[0], np.int64)
    _lod_fixed_kernel(*arrs, log2_thresholds(G), G, F, LB, fcode, out)
    return out


# ---------------------------------------------------------------------------------- texture environment


# What a component of the texture environment's result is (env_op): the fragment's, the texel's, their
# product, the decal mix Cf (1 - At) + Ct At, or the blend mix Cf (1 - Ct) + Cc Ct.
ENV_FRAGMENT, ENV_TEXEL, ENV_PRODUCT, ENV_DECAL_MIX, ENV_BLEND_MIX = range(5)


@helper
def env_op(mode, fmt, c):
    """OpenGL 1.1 tables 3.18 and 3.19 for component c (3: alpha) under environment `mode` and base
    format `fmt` (ENV_*, FMT_* codes): which ENV_* term it is. Decal on L and LA, undefined in GL 1.1,
    keeps the fragment's colour, as Mesa does."""
    has_alpha = fmt == 0 or fmt == 3
    if c == 3:
        if mode == 2:  # replace
            return ENV_TEXEL if has_alpha else ENV_FRAGMENT
        if (mode == 0 or mode == 3) and has_alpha:  # modulate, blend: Af At
            return ENV_PRODUCT
        return ENV_FRAGMENT  # decal, and the formats without alpha
    if mode == 0:
        return ENV_PRODUCT
    if mode == 2 or (mode == 1 and fmt == 1):
        return ENV_TEXEL
    if mode == 1:
        return ENV_DECAL_MIX if fmt == 0 else ENV_FRAGMENT
    return ENV_BLEND_MIX


@helper
def env_fixed_one(mode, fmt, cf, ct, cc, c, code):
    """Component c of the texture environment (env_op) on 8-bit values: fragment colour cf, texel ct,
    env colour cc; a product or mix of 8-bit values over 255 rounded once by `code`. Headroom: p <
    2 * 255**2."""
    op = env_op(mode, fmt, c)
    if op == ENV_FRAGMENT:
        return cf[c]
    if op == ENV_TEXEL:
        return ct[c]
    if op == ENV_PRODUCT:
        return div255(cf[c] * ct[c], code)
    if op == ENV_DECAL_MIX:
        return div255(cf[c] * (255 - ct[3]) + ct[c] * ct[3], code)
    return div255(cf[c] * (255 - ct[c]) + cc[c] * ct[c], code)


@helper
def div255(p, code):
    """p / 255 rounded by `code` (p >= 0; the exact quotient and remainder)."""
    q = p // 255
    return round_quotient_code(q, p - q * 255, 255, p, code)


@kernel
def _env_fixed_kernel(mode, fmt, colour, texel, env, code, out):
    for k in range(out.shape[0]):
        for c in range(4):
            out[k, c] = env_fixed_one(mode, fmt, colour[k], texel[k], env, c, code)


def _check_env(mode: str, fmt_base: str, colour, texel) -> None:
    _check_choice("texture environment mode", mode, ENV_MODES)
    _check_choice("texture format", fmt_base, FORMATS)
    if np.shape(colour) != np.shape(texel) or np.ndim(colour) != 2 or np.shape(colour)[1] != 4:
        raise ValueError(f"colour and texel must both be (n, 4), got {np.shape(colour)} and {np.shape(texel)}")


def environment_fixed(mode: str, fmt_base: str, colour, texel, env_colour, rounding: Rounding | str =
                      Rounding.NEAREST_UP) -> np.ndarray:
    """OpenGL 1.1 tables 3.18/3.19: the textured fragment colours (n, 4) int64 from the fragments'
    8-bit colours, the texels (expanded RGBA) and the environment colour (4,), each product over 255
    rounded by `rounding` (the config's env_rounding)."""
    _check_env(mode, fmt_base, colour, texel)
    colour, texel = (np.ascontiguousarray(a, dtype=np.int64) for a in (colour, texel))
    env = np.ascontiguousarray(env_colour, dtype=np.int64)
    for name, a in (("colour", colour), ("texel", texel), ("env_colour", env)):
        if a.size and (a.min() < 0 or a.max() > 255):
            raise ValueError(f"{name} must hold 8-bit values")
    if env.shape != (4,):
        raise ValueError(f"env_colour must be 4 values, got shape {env.shape}")
    out = np.empty(colour.shape, np.int64)
    _env_fixed_kernel(ENV_CODE[mode], FORMAT_CODE[fmt_base], colour, texel, env, ROUNDING_CODE[Rounding(rounding)],
                      out)
    return out


# -------------------------------------------------------------------------------------- llvmpipe path


@helper
def fast_log2_f32(x):
    """lp_build_fast_log2 of a float32 x: (exponent - 1) + mantissa in [1, 2), from x's bits (so zero
    and denormals as llvmpipe's bit extraction sees them), one float32 addition."""
    a = abs(np.float64(x))
    if a < 2.0 ** -126:  # zero and denormals: exponent field 0, mantissa 1.fraction bits
        e = -127
        mant = 1.0 + a * 2.0 ** 126  # exact
    else:
        m, k = math.frexp(a)  # a = m 2**k, m in [0.5, 1): exponent k - 1, mantissa 2 m (exact)
        e = k - 1
        mant = 2.0 * m
    return np.float32(np.float32(e - 1) + np.float32(mant))


@kernel
def _lod_llvmpipe_kernel(dsdx, dsdy, dtdx, dtdy, w, h, out):
    for k in range(out.shape[0]):
        sx = dsdx[k] * w
        sy = dsdy[k] * w
        tx = dtdx[k] * h
        ty = dtdy[k] * h
        rx = np.float32(sx * sx) + np.float32(tx * tx)
        ry = np.float32(sy * sy) + np.float32(ty * ty)
        rho2 = max(rx, ry)
        out[k] = np.float32(fast_log2_f32(rho2) * np.float32(0.5))


def lod_llvmpipe(dsdx, dsdy, dtdx, dtdy, width: int, height: int) -> np.ndarray:
    """llvmpipe's lambda (float32, (n,)) from the per-quad differences of the normalized coordinates
    and the level-0 size: 0.5 * fast_log2(max((dsdx w)**2 + (dtdx h)**2, (dsdy w)**2 + (dtdy h)**2)),
    float32 step by step (lp_build_rho without rho_approx, lp_build_lod_selector; module docstring)."""
    arrs = [np.ascontiguousarray(a, dtype=np.float32) for a in (dsdx, dsdy, dtdx, dtdy)]
    if len({a.shape for a in arrs}) != 1 or arrs[0].ndim != 1:
        raise ValueError("lod_llvmpipe's four derivative arrays must be 1-D of one length")
    if not (_is_pow2(int(width)) and _is_pow2(int(height))):
        raise ValueError(f"texture sides must be powers of two, got {width}x{height}")
    out = np.empty(arrs[0].shape[0], np.float32)
    with np.errstate(all="ignore"):
        _lod_llvmpipe_kernel(*arrs, np.float32(width), np.float32(height), out)
    return out


@helper
def lp_levels(lod, min_img, min_mip, mag_img, last):
    """llvmpipe's level choice on float32 lambda: (image filter, level0, level1, the level weight as
    float32, 1 if minified). min == mag filter: no min/mag decision (lp_build_sample_aos)."""
    minified = 1 if lod > 0 else 0
    if min_img != mag_img and not minified:
        return mag_img, 0, 0, np.float32(0), 0
    img = min_img
    if min_mip == 0:
        return img, 0, 0, np.float32(0), minified
    if min_mip == 1:
        d = np.floor(np.float64(lod) + 0.5)  # (exponent(rho**2) + 1) >> 1, see the module docstring
        d = 0 if not d > 0 else (last if d > last else np.int64(d))
        return img, d, d, np.float32(0), minified
    fl = np.floor(lod)  # lp_build_ifloor_fract
    fpart = np.float32(lod - fl)
    d0 = np.int64(fl) if fl == fl and abs(fl) < 2.0 ** 31 else -(1 << 31)
    if d0 < 0:
        return img, 0, 0, np.float32(0), minified
    if d0 >= last:
        return img, last, last, np.float32(0), minified
    return img, d0, d0 + 1, fpart, minified


@helper
def f32_to_i32(x):
    """A float32 already rounded to an integer, as cvtps2dq/cvttps2dq give it: out of int32's range or NaN
    -> -2**31 (the x86 'integer indefinite')."""
    if x == x and abs(x) < 2.0 ** 31:
        return np.int64(x)
    return -(1 << 31)


@helper
def aos_axis(s, size, linear):
    """AoS texel coordinate (lp_build_sample_image_linear/_nearest): nearest: (ifloor(s * size), ., 0);
    linear: iround(s * (size << 8)) - 128, >> 8 and & 255."""
    if not linear:
        i = f32_to_i32(np.floor(np.float32(s * np.float32(size))))
        return i, i, 0
    x = f32_to_i32(np.rint(np.float32(s * np.float32(size * 256)))) - 128
    return x >> 8, (x >> 8) + 1, x & 255


@helper
def lerp8(w, v0, v1):
    """lp_build_lerp on 8-bit unorm with prescaled weights: v0 + round-half-up(w (v1 - v0) / 256)
    (pmulhrsw: (w * ((v1 - v0) << 7) + 2**14) >> 15)."""
    return v0 + ((w * (v1 - v0) + 128) >> 8)


@helper
def aos_level(texels, offs, widths, heights, level, s, t, linear, wrap_s, wrap_t, border, c):
    w = widths[level]
    h = heights[level]
    i0, i1, a = aos_axis(s, w, linear)
    j0, j1, b = aos_axis(t, h, linear)
    t00, _ = texel_at(texels, offs, widths, heights, level, i0, j0, wrap_s, wrap_t, border, c)
    if not linear:
        return t00
    t10, _ = texel_at(texels, offs, widths, heights, level, i1, j0, wrap_s, wrap_t, border, c)
    t01, _ = texel_at(texels, offs, widths, heights, level, i0, j1, wrap_s, wrap_t, border, c)
    t11, _ = texel_at(texels, offs, widths, heights, level, i1, j1, wrap_s, wrap_t, border, c)
    return lerp8(b, lerp8(a, t00, t10), lerp8(a, t01, t11))


@helper
def unorm8_f32(c):
    """An 8-bit unorm as llvmpipe's float: f32(c) * f32(1/255) (lp_build_unsigned_norm_to_float)."""
    return np.float32(np.float32(c) * UNORM8_SCALE)


@helper
def soa_pair(x, size, wrap, linear):
    """soa_axis's texels from the unnormalized float32 coordinate x (after its half-texel offset): i0 =
    floor(x), i1 = i0 + 1, wrapped; the weight x - floor(x) (0 for nearest)."""
    fl = np.floor(x)
    i0 = f32_to_i32(fl)
    wgt = np.float32(x - fl) * np.float32(linear)
    if wrap == 0:
        return i0 & (size - 1), (i0 + 1) & (size - 1), wgt
    if wrap == 2 or not linear:
        return min(max(i0, 0), size - 1), min(i0 + 1, size - 1), wgt
    return i0, i0 + 1, wgt


@helper
def soa_axis(s, size, linear, wrap):
    """SoA float texel coordinate (lp_build_sample_wrap_linear/_nearest): (i0, i1, weight float32); i0
    and i1 already wrapped for repeat and clamp_to_edge, raw for clamp (texel_at puts the border there).
    Nearest: floor(u), repeat & (size - 1), clamp and clamp_to_edge clamped to [0, size - 1]."""
    u = np.float32(s * np.float32(size))
    fsize = np.float32(size)
    zero = np.float32(0)
    half = np.float32(0.5)
    if not linear:
        return soa_pair(u, size, wrap, 0)
    if wrap == 0:
        return soa_pair(np.float32(u - half), size, wrap, 1)
    if wrap == 2:
        return soa_pair(max(np.float32(min(u, fsize) - half), zero), size, wrap, 1)
    return soa_pair(np.float32(min(max(u, zero), fsize) - half), size, wrap, 1)


@helper
def lerp_f32(w, v0, v1):
    """lp_build_lerp on floats: fmuladd(w, v1 - v0, v0), fused."""
    return fma_f32(w, np.float32(v1 - v0), v0)


@helper
def soa_texel(texels, offs, widths, heights, level, i, j, wrap_s, wrap_t, border, border_f, c):
    """A texel as the SoA path's float (unorm8_f32), or the border colour as GL's float border colour
    rounded to float32 (border_f = border_float32: not quantized to 8 bits)."""
    t, nb = texel_at(texels, offs, widths, heights, level, i, j, wrap_s, wrap_t, border, c)
    if nb:
        return border_f[c], nb
    return unorm8_f32(t), nb


@helper
def soa_level(texels, offs, widths, heights, level, s, t, linear, wrap_s, wrap_t, border, border_f, c):
    w = widths[level]
    h = heights[level]
    i0, i1, a = soa_axis(s, w, linear, wrap_s)
    j0, j1, b = soa_axis(t, h, linear, wrap_t)
    t00, n00 = soa_texel(texels, offs, widths, heights, level, i0, j0, wrap_s, wrap_t, border, border_f, c)
    if not linear:
        return t00, n00
    t10, n10 = soa_texel(texels, offs, widths, heights, level, i1, j0, wrap_s, wrap_t, border, border_f, c)
    t01, n01 = soa_texel(texels, offs, widths, heights, level, i0, j1, wrap_s, wrap_t, border, border_f, c)
    t11, n11 = soa_texel(texels, offs, widths, heights, level, i1, j1, wrap_s, wrap_t, border, border_f, c)
    return lerp_f32(b, lerp_f32(a, t00, t10), lerp_f32(a, t01, t11)), n00 + n10 + n01 + n11


@kernel
def _sample_llvmpipe_kernel(s, t, lod, texels, offs, widths, heights, codes, border, border_f, soa, out, outf,
                            fetches, kinds):
    """Every fragment's texel as llvmpipe samples it: the AoS 8-bit path, or (soa) the float path;
    out: 8 bits, outf: the float32 value the fragment shader sees. Fragments are independent (jit.run_split)."""
    texels, offs, widths, heights = borrow(texels), borrow(offs), borrow(widths), borrow(heights)
    border, border_f = borrow(border), borrow(border_f)
    last = widths.shape[0] - 1
    min_img, min_mip, mag_img, wrap_s, wrap_t = codes[0], codes[1], codes[2], codes[3], codes[4]
    for k in range(s.shape[0]):
        img, d0, d1, fpart, minified = lp_levels(lod[k], min_img, min_mip, mag_img, last)
        sk = s[k]
        tk = t[k]
        nb = 0
        w8 = f32_to_i32(np.trunc(np.float32(fpart * np.float32(256))))  # AoS: FPToSI, truncation
        two = (fpart > 0) if soa else (w8 > 0)
        for c in range(4):
            vf = np.float32(0)
            vi = 0
            for li in range(2 if two else 1):  # one call site per helper: each is inlined once
                level = d1 if li else d0
                if soa:
                    x, bl = soa_level(texels, offs, widths, heights, level, sk, tk, img, wrap_s, wrap_t, border,
                                      border_f, c)
                    vf = lerp_f32(fpart, vf, x) if li else x
                    nb += bl * (c == 0)
                else:
                    y = aos_level(texels, offs, widths, heights, level, sk, tk, img, wrap_s, wrap_t, border, c)
                    vi = lerp8(w8, vi, y) if li else y
            if soa:
                outf[k, c] = vf
                q, _ = unorm_f32(vf, 255)
                out[k, c] = q
            else:
                out[k, c] = vi
                outf[k, c] = unorm8_f32(vi)
        per_level = 4 if img else 1
        fetches[k] = per_level * (2 if two else 1)
        kinds[k] = minified + 2 * img + 4 * two + 8 * nb


def llvmpipe_uses_soa(sampler: Sampler) -> bool:
    """llvmpipe samples an 8-bit unorm texture on its AoS path unless a wrap mode is not a simple one
    (lp_is_simple_wrap_mode: repeat, clamp_to_edge): GL_CLAMP takes the float SoA path."""
    return sampler.wrap_s == "clamp" or sampler.wrap_t == "clamp"


def sample_llvmpipe_full(tex: Texture, sampler: Sampler, s, t, lod):
    """(colours (n, 4) int64 8-bit, texels as float32 (n, 4) as llvmpipe's fragment shader sees them,
    work, per-fragment texel fetches (n,) int64). On the SoA path the float texel is not an 8-bit
    value: give it to environment_llvmpipe for the exact result."""
    _check_sampling(tex, sampler, (s, t, lod))
    s, t, lod = (np.ascontiguousarray(a, dtype=np.float32) for a in (s, t, lod))
    texels, offs, widths, heights = tex.packed
    n = s.shape[0]
    out = np.empty((n, 4), np.int64)
    outf = np.empty((n, 4), np.float32)
    fetches = np.empty(n, np.int64)
    kinds = np.empty(n, np.int64)
    border = border_texel(sampler.border, tex.format)
    shared = (texels, offs, widths, heights, sampler.codes(), border, border_float32(sampler, tex.format),
              llvmpipe_uses_soa(sampler))
    with np.errstate(all="ignore"):
        jit.run_split(lambda a, b: _sample_llvmpipe_kernel(s[a:b], t[a:b], lod[a:b], *shared, out[a:b], outf[a:b],
                                                           fetches[a:b], kinds[a:b]), n)
    # the SoA path reads texels with the border colour in the same count as the fixed path (kinds >> 3)
    return out, outf, _work(n, fetches, kinds), fetches


def sample_llvmpipe(tex: Texture, sampler: Sampler, s, t, lod) -> tuple[np.ndarray, TextureWork]:
    """llvmpipe's filtered texels (n, 4) int64 8-bit and the work: s, t float32 normalized coordinates,
    lod float32 lambda per fragment (lod_llvmpipe). On the SoA path (GL_CLAMP) the 8-bit value is the
    float texel rounded as a colour output is; sample_llvmpipe_full gives the float texel itself."""
    out, _, work, _ = sample_llvmpipe_full(tex, sampler, s, t, lod)
    return out, work


@helper
def env_lerp_f32(w, v0, v1):
    """The texture environment's interpolation v0 (1 - w) + v1 w as llvmpipe runs it: nir_lower_flrp's
    strict form, every operation rounded to float32, nothing fused; found by experiment (the fast form
    v0 + w (v1 - v0), fused or not, and the strict form with either product fused each miss some of
    Mesa's pixels on the SoA path's float texels)."""
    return np.float32(np.float32(v0 * np.float32(np.float32(1) - w)) + np.float32(v1 * w))


@helper
def env_f32_one(mode, fmt, cf, ct, cc, c):
    """Component c of the texture environment (env_op) as llvmpipe runs Mesa's program, in float32."""
    op = env_op(mode, fmt, c)
    if op == ENV_FRAGMENT:
        return cf[c]
    if op == ENV_TEXEL:
        return ct[c]
    if op == ENV_PRODUCT:
        return np.float32(cf[c] * ct[c])
    if op == ENV_DECAL_MIX:
        return env_lerp_f32(ct[3], cf[c], ct[c])
    return env_lerp_f32(ct[c], cf[c], cc[c])


@kernel
def _env_llvmpipe_kernel(mode, fmt, colour, texel, env, out):
    for k in range(out.shape[0]):
        for c in range(4):
            v, _ = unorm_f32(env_f32_one(mode, fmt, colour[k], texel[k], env, c), 255)
            out[k, c] = v


def environment_llvmpipe(mode: str, fmt_base: str, colour32, texel, env_colour32) -> np.ndarray:
    """The textured fragment colours (n, 4) int64 8-bit as llvmpipe computes them: colour32 the
    fragments' interpolated float32 colours; texel (n, 4) either 8-bit integers (the AoS path's
    result, made float as llvmpipe does: c * f32(1/255)) or float32 (sample_llvmpipe_full's float
    texels, used as they are); env_colour32 the environment colour as float32 (GL's floats)."""
    _check_env(mode, fmt_base, colour32, texel)
    colour32 = np.ascontiguousarray(colour32, dtype=np.float32)
    texel = np.asarray(texel)
    if texel.dtype == np.float32:
        tf = np.ascontiguousarray(texel)
    else:
        ti = texel.astype(np.int64)
        if ti.size and (ti.min() < 0 or ti.max() > 255):
            raise ValueError("integer texels must hold 8-bit values")
        tf = (ti.astype(np.float32) * UNORM8_SCALE).astype(np.float32)
    env = np.ascontiguousarray(env_colour32, dtype=np.float32)
    if env.shape != (4,):
        raise ValueError(f"env_colour32 must be 4 values, got shape {env.shape}")
    out = np.empty(colour32.shape, np.int64)
    with np.errstate(all="ignore"):
        _env_llvmpipe_kernel(ENV_CODE[mode], FORMAT_CODE[fmt_base], colour32, tf, env, out)
    return out


