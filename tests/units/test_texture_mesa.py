"""The texture unit's llvmpipe mode against Mesa 22.3.6 llvmpipe (OSMesa), pixel for pixel.

Each case draws one screen-aligned textured quad over a window of P x Q pixels under
glOrtho(0, P, 0, Q), with texture coordinates (s0, t0) .. (s1, t1) at its corners, so llvmpipe's
interpolated coordinates at pixel centres are s = s0 + (s1 - s0) (x + 1/2) / P (and t alike): dyadic
rationals of few bits, exact in float32 (all the quads here are chosen so), with w = 1 (the
perspective division by 1/w = 1 is exact) and per-quad differences ds/dx = (s1 - s0) / P, dt/dy =
(t1 - t0) / Q exactly. The fragment colour is a constant glColor4f, so its interpolated float32 value
is the float32 colour. archsim's side is texture.lod_llvmpipe, sample_llvmpipe_full and
environment_llvmpipe on those exact values; the bound is 0 differing pixels wherever the coordinates
are exact (every case here), with the differences measured (and printed on failure) per mode.

Mesa is driven through tests/mesa_oracle.py's worker (the same subprocess and call list format);
the module skips with mesa_available()'s reason where Mesa is absent.
"""

from __future__ import annotations

import zlib

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from archsim.units import texture as T
from tests.mesa_oracle import _worker, mesa_available

ok, why = mesa_available("llvmpipe")
pytestmark = pytest.mark.skipif(not ok, reason=why)

_GL_FILTER = {f: "GL_" + f.upper() for f in T.FILTERS}
_GL_WRAP = {"repeat": "GL_REPEAT", "clamp": "GL_CLAMP", "clamp_to_edge": "GL_CLAMP_TO_EDGE"}
_GL_ENV = {m: "GL_" + m.upper() for m in T.ENV_MODES}
_GL_FORMAT = {"rgba8": ("GL_RGBA8", "GL_RGBA", [0, 1, 2, 3]), "rgb8": ("GL_RGB8", "GL_RGB", [0, 1, 2]),
              "l8": ("GL_LUMINANCE8", "GL_LUMINANCE", [0]), "la8": ("GL_LUMINANCE8_ALPHA8", "GL_LUMINANCE_ALPHA", [0, 3])}


def f32_unit(c8) -> list[float]:
    """8-bit values as the float32 colours glColor4f / glTexEnvfv receive (c / 255 rounded to float32)."""
    return [float(np.float32(c / 255.0)) for c in c8]


def mesa_quad(tex: T.Texture, sampler: T.Sampler, window, coords, env="replace", colour=(255, 255, 255, 255),
              env_colour=(0, 0, 0, 0)) -> np.ndarray:
    """Mesa llvmpipe's image (Q, P, 4) uint8 (row 0 at the bottom) of the quad described above."""
    P, Q = window
    st_at = affine(coords)
    calls = []

    def gl(fn, *args):
        calls.append((len(calls) + 2, "texture", fn, args))

    gl("glMatrixMode", "GL_PROJECTION")
    gl("glLoadIdentity")
    gl("glOrtho", 0.0, float(P), 0.0, float(Q), -1.0, 1.0)
    gl("glMatrixMode", "GL_MODELVIEW")
    gl("glLoadIdentity")
    gl("glEnable", "GL_TEXTURE_2D")
    internal, fmt, chans = _GL_FORMAT[tex.format]
    for level, img in enumerate(tex.levels):
        h, w = img.shape[:2]
        gl("glTexImage2D", "GL_TEXTURE_2D", level, internal, w, h, 0, fmt, "GL_UNSIGNED_BYTE",
           np.ascontiguousarray(img[:, :, chans]))
    gl("glTexParameteri", "GL_TEXTURE_2D", "GL_TEXTURE_MIN_FILTER", _GL_FILTER[sampler.min_filter])
    gl("glTexParameteri", "GL_TEXTURE_2D", "GL_TEXTURE_MAG_FILTER", _GL_FILTER[sampler.mag_filter])
    gl("glTexParameteri", "GL_TEXTURE_2D", "GL_TEXTURE_WRAP_S", _GL_WRAP[sampler.wrap_s])
    gl("glTexParameteri", "GL_TEXTURE_2D", "GL_TEXTURE_WRAP_T", _GL_WRAP[sampler.wrap_t])
    gl("glTexParameterfv", "GL_TEXTURE_2D", "GL_TEXTURE_BORDER_COLOR", f32_unit(sampler.border))
    gl("glTexEnvi", "GL_TEXTURE_ENV", "GL_TEXTURE_ENV_MODE", _GL_ENV[env])
    gl("glTexEnvfv", "GL_TEXTURE_ENV", "GL_TEXTURE_ENV_COLOR", f32_unit(env_colour))
    gl("glColor4f", *f32_unit(colour))
    gl("glBegin", "GL_QUADS")
    for x, y in ((0, 0), (P, 0), (P, Q), (0, Q)):
        s, t = st_at(x / P, y / Q)
        gl("glTexCoord2f", float(s), float(t))
        gl("glVertex2f", float(x), float(y))
    gl("glEnd")
    gl("@frame")
    frames, _, _ = _worker("llvmpipe").request(("run", (P, Q), "<texture test>", calls, False))
    return frames[0]


def archsim_quad(tex: T.Texture, sampler: T.Sampler, window, coords, env="replace", colour=(255, 255, 255, 255),
                 env_colour=(0, 0, 0, 0)) -> np.ndarray:
    """The same quad through texture.lod_llvmpipe, sample_llvmpipe_full and environment_llvmpipe."""
    P, Q = window
    st_at = affine(coords)
    x, y = np.meshgrid(np.arange(P), np.arange(Q))
    s, t = st_at((x.ravel() + 0.5) / P, (y.ravel() + 0.5) / Q)
    assert np.array_equal(s.astype(np.float32), s) and np.array_equal(t.astype(np.float32), t), "inexact coordinates"
    n = s.size
    # per-quad differences: one pixel right, and one row down (llvmpipe's rows run down: the sign
    # squares away)
    (sx, tx), (sy, ty) = (np.subtract(st_at(1 / P, 0), st_at(0, 0)), np.subtract(st_at(0, 0), st_at(0, 1 / Q)))
    d = [np.full(n, v, np.float32) for v in (sx, sy, tx, ty)]
    lod = T.lod_llvmpipe(*d, tex.width, tex.height)
    _, texel32, _, _ = T.sample_llvmpipe_full(tex, sampler, s.astype(np.float32), t.astype(np.float32), lod)
    colour32 = np.tile(np.array(f32_unit(colour), np.float32), (n, 1))
    out = T.environment_llvmpipe(env, tex.format, colour32, texel32, np.array(f32_unit(env_colour), np.float32))
    return out.reshape(Q, P, 4).astype(np.uint8)


def affine(coords):
    """The quad's texture coordinates as a function of (X, Y) in [0, 1]**2 across it: coords is
    (s0, t0, s1, t1), s running along x and t along y, or (s0, sX, sY, t0, tX, tY), s = s0 + sX X + sY Y
    and t alike (an affine map: the quad's two triangles share one plane, so llvmpipe's values are
    exact too)."""
    if len(coords) == 4:
        s0, t0, s1, t1 = coords
        coords = (s0, s1 - s0, 0.0, t0, 0.0, t1 - t0)
    s0, sX, sY, t0, tX, tY = coords
    return lambda X, Y: (s0 + sX * np.asarray(X) + sY * np.asarray(Y), t0 + tX * np.asarray(X) + tY * np.asarray(Y))


def compare(tex, sampler, window, coords, **kw):
    """(pixels, differing pixels, largest component difference) of one case."""
    a = archsim_quad(tex, sampler, window, coords, **kw)
    m = mesa_quad(tex, sampler, window, coords, **kw)
    d = np.abs(a.astype(np.int64) - m.astype(np.int64))
    return a.shape[0] * a.shape[1], int(np.count_nonzero(d.max(axis=2))), int(d.max())


def random_texture(rng, w, h, fmt, mipmaps) -> T.Texture:
    raw = rng.integers(0, 256, (h, w, T.CHANNELS[fmt]), dtype=np.uint8)
    level0 = T.expand(raw, fmt)
    if not mipmaps:
        return T.Texture((level0,), fmt)
    levels = [level0]  # every level random, uploaded per level (not a box filter of the one above)
    for i in range(1, max(w, h).bit_length()):
        lw, lh = max(1, w >> i), max(1, h >> i)
        levels.append(T.expand(rng.integers(0, 256, (lh, lw, T.CHANNELS[fmt]), dtype=np.uint8), fmt))
    return T.Texture(tuple(levels), fmt)


# Texture coordinates over a 32 x 32 quad of a 16 x 8 texture: scale = texels per pixel along s.
SCALES = {"mag 4x": (0.125, 0.25), "mag 2x": (0.25, 0.5), "1:1": (0.5, 1.0), "min 2x": (1.0, 2.0),
          "min 4x": (2.0, 4.0), "min 1.5x": (0.75, 1.5), "min 3x x 5x": (1.5, 5.0), "min 8x": (4.0, 8.0)}
SCALES["mag 256x (rounding ties)"] = (1 / 128, 1 / 64)  # s * 16 * 256 = x + 1/2: iround's ties (half to even)

RESULTS: dict[str, list[int]] = {}  # per mode: pixels compared, differing, largest difference (printed at the end)


def record(key: str, n: int, d: int, mx: int) -> None:
    r = RESULTS.setdefault(key, [0, 0, 0])
    r[0] += n
    r[1] += d
    r[2] = max(r[2], mx)


@pytest.mark.parametrize("wrap", T.WRAPS)
@pytest.mark.parametrize("min_filter", T.FILTERS)
def test_every_filter_and_wrap_at_every_scale(min_filter, wrap):
    """Each minification filter with both magnification filters, magnified 256x to minified 8x (1.5x
    and 3x-by-5x too), the quad's coordinates running from below 0 to past 1 (wrap and border), on a
    16 x 8 texture whose levels are uploaded one by one with unrelated random texels: 0 pixels differ
    (llvmpipe's AoS path for repeat and clamp_to_edge, its float SoA path for GL_CLAMP)."""
    rng = np.random.default_rng(zlib.crc32(f"{min_filter} {wrap}".encode()))
    tex = random_texture(rng, 16, 8, "rgba8", mipmaps=True)
    bad = []
    for mag in ("nearest", "linear"):
        sampler = T.Sampler(min_filter=min_filter, mag_filter=mag, wrap_s=wrap, wrap_t=wrap, border=(10, 200, 30, 128))
        for name, (ks, kt) in SCALES.items():
            n, d, mx = compare(tex, sampler, (32, 32), (-0.25, -0.5, -0.25 + ks, -0.5 + kt))
            record(f"{min_filter} / {wrap}", n, d, mx)
            if d:
                bad.append(f"mag {mag}, {name}: {d} of {n} pixels differ, by up to {mx}")
    assert not bad, "; ".join(bad)


@pytest.mark.parametrize("fmt", T.FORMATS)
@pytest.mark.parametrize("mode", T.ENV_MODES)
def test_every_environment_and_format(mode, fmt):
    """Every texture environment on every base format, on the AoS path (repeat: 8-bit texels) and the
    SoA path (clamp: float texels, the border colour), fragment colours white, opaque-ish and
    transparent: 0 pixels differ."""
    rng = np.random.default_rng(zlib.crc32(f"{mode} {fmt}".encode()))
    tex = random_texture(rng, 16, 8, fmt, mipmaps=False)
    bad = []
    for wrap in ("repeat", "clamp"):
        sampler = T.Sampler(min_filter="linear", mag_filter="linear", wrap_s=wrap, wrap_t=wrap, border=(10, 200, 30, 128))
        for colour in ((200, 100, 50, 180), (255, 255, 255, 255), (3, 129, 77, 0)):
            n, d, mx = compare(tex, sampler, (32, 32), (-0.25, -0.5, 0.75, 0.5), env=mode, colour=colour,
                               env_colour=(90, 17, 240, 66))
            record(f"env {mode} / {fmt}", n, d, mx)
            if d:
                bad.append(f"{wrap}, colour {colour}: {d} of {n} pixels differ, by up to {mx}")
    assert not bad, "; ".join(bad)


SIDES = st.sampled_from([1, 2, 4, 8, 16, 32])
EIGHTHS = st.integers(-16, 16).map(lambda k: k / 8)  # quad corners' coordinates: exact dyadic values
SPANS = st.integers(1, 96).map(lambda k: k / 16)  # coordinate range over the quad: 1/16 .. 6


@settings(max_examples=25, deadline=None)
@given(w=SIDES, h=SIDES, fmt=st.sampled_from(T.FORMATS), min_filter=st.sampled_from(T.FILTERS),
       mag_filter=st.sampled_from(("nearest", "linear")), wrap_s=st.sampled_from(T.WRAPS),
       wrap_t=st.sampled_from(T.WRAPS), mode=st.sampled_from(T.ENV_MODES), s0=EIGHTHS, t0=EIGHTHS, ks=SPANS,
       kt=SPANS, seed=st.integers(0, 2**32 - 1))
def test_random_textures_and_scales(w, h, fmt, min_filter, mag_filter, wrap_s, wrap_t, mode, s0, t0, ks, kt, seed):
    """Random textures (every side 1..32, every format, random mipmaps), filters, wraps (s and t
    apart: one GL_CLAMP axis sends both to the SoA path), environments and coordinate ranges (a
    texture side of 32 over 32 pixels at span 1/16 is 16x magnified, 32 at span 6 is 6x minified, the
    two axes apart): 0 pixels differ."""
    rng = np.random.default_rng(seed)
    tex = random_texture(rng, w, h, fmt, mipmaps=True)
    colour = tuple(int(c) for c in rng.integers(0, 256, 4))
    env_colour = tuple(int(c) for c in rng.integers(0, 256, 4))
    border = tuple(int(c) for c in rng.integers(0, 256, 4))
    sampler = T.Sampler(min_filter=min_filter, mag_filter=mag_filter, wrap_s=wrap_s, wrap_t=wrap_t, border=border)
    n, d, mx = compare(tex, sampler, (32, 32), (s0, t0, s0 + ks, t0 + kt), env=mode, colour=colour,
                       env_colour=env_colour)
    record("random (hypothesis)", n, d, mx)
    assert d == 0, f"{d} of {n} pixels differ, by up to {mx}"


SHEARS = st.integers(-48, 48).map(lambda k: k / 8)


@settings(max_examples=15, deadline=None)
@given(min_filter=st.sampled_from(T.FILTERS), wrap=st.sampled_from(T.WRAPS), sX=SHEARS, sY=SHEARS, tX=SHEARS,
       tY=SHEARS, seed=st.integers(0, 2**32 - 1))
def test_sheared_and_anisotropic_coordinates(min_filter, wrap, sX, sY, tX, tY, seed):
    """Texture coordinates that vary along both screen axes (rotated, sheared, mirrored, anisotropic):
    rho**2 is the larger of two sums of squares, not a single derivative; 0 pixels differ."""
    rng = np.random.default_rng(seed)
    tex = random_texture(rng, 16, 8, "rgba8", mipmaps=True)
    sampler = T.Sampler(min_filter=min_filter, mag_filter="linear", wrap_s=wrap, wrap_t=wrap, border=(1, 2, 3, 4))
    n, d, mx = compare(tex, sampler, (32, 32), (-0.5, sX, sY, 0.25, tX, tY))
    record("sheared (hypothesis)", n, d, mx)
    assert d == 0, f"{d} of {n} pixels differ, by up to {mx}"


def test_zz_summary(capsys):
    """The per-mode counts of the tests above (pytest -s shows them): pixels, differing, largest difference."""
    with capsys.disabled():
        for key, (n, d, mx) in sorted(RESULTS.items()):
            print(f"\n  {key}: {n} pixels, {d} differ, max difference {mx}", end="")
    assert all(d == 0 for _, d, _ in RESULTS.values())
