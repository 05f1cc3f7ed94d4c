"""Antialiasing by accumulation (sections 3.3 and 3.4, appendix A) as a trace generator.

write_antialias() writes one trace that renders a scene once per sample, each pass through
subpixmap() (appendix A) with that sample's sub-pixel offset and the scene's own perspective frustum,
adds each pass to the accumulation buffer with its filter weight, returns the sum and swaps: one
displayed image.

Offsets. The pattern's point p (pixels, from the pixel centre) is the pass's subpixmap offset
(pixdx, pixdy) = p: the image moves by +p, so each pixel samples the scene at -p from its centre.
Every filter here is symmetric about the centre, so the sign does not change the filter; it is the
sign filters.convolution_kernel documents.

Weights and the return scale. The accumulation hardware holds weights in fixed point (the vgx preset:
16 fraction bits, clamped to +-256) and counts colour LSBs (vgx: full white is 255 in signed 16 bits,
so 128 frames of white at weight 1 fit, 129 overflow).
- box (equal weights; also the importance filter): section 3.3's recipe, weight 1 per pass and
  RETURN with scale 1/n, whenever n frames of full white fit the buffer (n <= 128 for vgx): the sums
  are exact integers and the one rounding is RETURN's (exact for a static image: see motion.py).
  Beyond that a weight less than 1 (section 6: "a weight less than 1.0 can be used to avoid
  overflow"): the largest that cannot overflow, fit / n (vgx: 128 / n), and RETURN 1 / fit. The
  obvious weight 1/n with RETURN 1 is much worse on vgx, whose buffer keeps no bits below the colour
  LSB: each pass's operand c / n is rounded to whole LSBs (at n = 129 every c below 65 adds 0).
- gaussian (section 3.4's first way): the pattern is spread over the filter's support (2 * radius
  pixels across, "distribute samples with an even density around each pixel center"), each sample
  weighted by the Gaussian of its offset. The weights are scaled to sum to `fit`, the frames of full
  white the buffer holds at weight 1 (vgx 128) less what the roundings could add (safe_total), and
  written as the hardware holds them: multiples of
  2**-weight_frac_bits whose sum is exactly fit (nearest rounding, then the few LSBs the rounding
  lost or gained given to or taken from the weights whose rounding moved them least towards that
  side: largest remainder); RETURN with 1/fit. Weights summing to 1 would lose most of the colour's
  bits on vgx, whose buffer keeps none below the colour LSB (each pass's c * w rounded to whole LSBs),
  for the reason equal_weights gives.
- importance (the second way): Gaussian-distributed samples (pattern "gaussian"), equal weights,
  treated as the box.
- convolution (the third way): the pattern's offsets stay in the pixel; each pass is added through
  accum_convolve with its 3x3 kernel (filters.convolution_kernels: the Gaussian at tap - offset,
  normalised over all passes together), the 9 n weights scaled and made hardware-exact as the
  Gaussian's, RETURN with 1/fit.

write_point_sampled() is the same scene drawn once, with no accumulation (Figure 2).
"""

from __future__ import annotations

from dataclasses import dataclass
from fractions import Fraction
from pathlib import Path

import numpy as np

from archsim.memory.accumulation_buffer import FixedArithmetic
from archsim.core.config import ACCUM_PRESETS, AccumConfig
from archsim.core.fixedpoint import Rounding
from archsim.generators import GeneratorError, lookup
from archsim.generators import filters as F
from archsim.generators import options as O
from archsim.generators import patterns as P
from archsim.generators import scenes as S
from archsim.core.trace import TraceWriter

FILTER_NAMES = ("box", "gaussian", "importance", "convolution")
DEFAULT_PATTERN = "jittered"  # the sub-pixel pattern when none is given (gaussian for the importance filter)


@dataclass(frozen=True)
class AntialiasOptions(O.Common):
    """The options of write_antialias and `archsim generate antialias`."""

    scene: str = O.option("checkerboard", "-", "checkerboard: Figure 6's infinite perspective checkerboard; "
                          "polygons: Figures 2 and 3's overlapping polygons with slivers",
                          choices=("checkerboard", "polygons"))
    samples: int = O.passes(16, "passes (samples per pixel)")
    pattern: str | None = O.pattern(None, "sub-pixel sample pattern: regular grid, relaxation (Figure 4), "
                                    "jittered (stratified), uniform random, gaussian-distributed; not given: "
                                    f"{DEFAULT_PATTERN}, or gaussian for filter importance")
    filter: str = O.option("box", "-", "box: equal weights (section 3.3); gaussian: even samples over the "
                           "filter's support weighted by the Gaussian (section 3.4, first way); importance: "
                           "Gaussian-distributed samples weighted equally (second way); convolution: each pass "
                           "added through a 3x3 kernel computed from its sub-pixel offset (third way, "
                           "accum_convolve)", choices=FILTER_NAMES)
    sigma: float = O.option(F.SIGMA, "pixels", "the Gaussian's sigma", above=0)
    radius: float = O.option(F.RADIUS, "pixels", "the Gaussian's support radius: samples spread over 2 x radius",
                             above=0)
    squares: int | None = O.option(None, "squares", "checkerboard: squares from the viewer to the far edge; not "
                                   f"given: {S.CHECKERBOARD_SQUARES}, the far edge about a pixel below the "
                                   "horizon at 256 pixels", min=1, max=S.MAX_SQUARES, when=("scene", "checkerboard"))
    iterations: int | None = O.iterations("the relaxation pattern")
    interleave: int | None = O.interleave("pattern")
    seed: int = O.seed("seed of the random sample pattern")
    single_pass: bool | None = O.option(None, "-", "true: the one pass drawn straight into the colour buffer and "
                                        "swapped, with no accumulation op: a multisample framebuffer's pass (the "
                                        "machine's raster.samples gives its samples), at the pattern's one point (the "
                                        "pixel centre for multisample, regular and relaxation); not given: every pass "
                                        "accumulated, as for any number of passes", when=("samples", 1))


# ------------------------------------------------------------------------------ accumulation format


def accum_config(preset: str = "vgx") -> AccumConfig:
    """The accumulation buffer of a named preset (archsim.core.config.ACCUM_PRESETS)."""
    values = lookup(ACCUM_PRESETS, "accumulation preset", preset)
    return AccumConfig(preset=preset, **values)


def frames_that_fit(cfg: AccumConfig) -> int:
    """How many frames of full white at weight 1 the buffer holds without overflow (vgx: 128)."""
    if cfg.arithmetic == "fixed":
        one, hi = _white(cfg)
        return hi // one
    return 1  # mesa-float32: RGBA_SNORM16 holds one frame of white at weight 1


def accumulate_passes(w, weights, scale: float, draw_pass, clear: bool = True) -> None:
    """The multi-pass skeleton every technique shares (section 3.3): clear the accumulation buffer,
    then for each pass k draw_pass(k) followed by accumulate with weights[k] (a number; or 9 numbers,
    a 3x3 kernel for accum_convolve), then return with scale and swap, displaying the one accumulated
    image. clear=False adds the passes to what the buffer holds (the moving average's steps)."""
    if clear:
        w.cmd("clear_accum", 0.0, 0.0, 0.0, 0.0)
        w.cmd("clear", ["accum"])
    for k, weight in enumerate(weights):
        draw_pass(k)
        if np.ndim(weight):
            w.cmd("accum_convolve", [float(v) for v in np.ravel(weight)])
        else:
            w.cmd("accum", "accumulate", float(weight))
    w.cmd("accum", "return", float(scale))
    w.cmd("swap")


def write_passes(path, size: int, description: str, meta: dict, begin, weights, scale: float, draw_pass) -> dict:
    """The trace of one accumulated image, as every technique but the moving average writes it: begin(w)
    sets the state the passes share, then accumulate_passes with draw_pass(w, k); returns meta."""
    with TraceWriter(Path(path), (size, size), description=description, meta=meta) as w:
        begin(w)
        accumulate_passes(w, weights, scale, lambda k: draw_pass(w, k))
    return meta


def _white(cfg: AccumConfig) -> tuple[int, int]:
    """(raw value of full white at weight 1, largest raw value) of a fixed-point buffer."""
    arith = FixedArithmetic(cfg)
    return arith.one, arith.fmt.hi


def white_operand(cfg: AccumConfig, w: float) -> int:
    """The raw amount ACCUMULATE adds for a full-white component at weight w (the buffer's own rounding)."""
    return int(FixedArithmetic(cfg).operands(np.array([255]), w)[0][0])


def equal_weights(n: int, cfg: AccumConfig) -> tuple[list[float], float, str]:
    """(per-pass weights, return scale, the rule used) for n equally weighted passes."""
    fit = frames_that_fit(cfg)
    if n <= fit:
        return [1.0] * n, 1.0 / n, f"weight 1, return 1/{n} (n <= {fit} frames of white fit the buffer)"
    if cfg.arithmetic != "fixed":
        return [fit / n] * n, 1.0 / fit, f"weight {fit}/{n}, return 1/{fit}"
    # n > fit: the largest weight w <= fit / n whose n rounded white operands still fit (fit / n itself
    # can round up: at n = 256 on vgx, 255 * 0.5 = 127.5 rounds to 128 and 256 * 128 overflows), and
    # RETURN with one / (n * white operand), so that full white returns as full white. Not 1/n and
    # return 1: with no fraction bits below the colour LSB (vgx) every operand c * w is rounded to
    # whole LSBs, so w = 1/n would lose every colour below n / 2 (c = 50 at n = 129 adds 0 each pass).
    one, hi = _white(cfg)
    lsb = 1 << cfg.weight_frac_bits
    top = int(Fraction(fit, n) * lsb)  # rounded down
    raw, bad = 0, top + 1  # n * white operand is monotone in the weight: bisect for the largest that fits
    while bad - raw > 1:
        mid = (raw + bad) // 2
        raw, bad = (mid, bad) if n * white_operand(cfg, mid / lsb) <= hi else (raw, mid)
    if raw == 0:
        raise GeneratorError(f"{n} passes of full white cannot fit the {cfg.bits}-bit accumulation buffer")
    w = raw / lsb  # exact: a multiple of 2**-weight_frac_bits
    white = n * white_operand(cfg, w)
    if white == 0:  # the weight's product with white rounds to nothing (re-12 holds 8 frames: n = 4112)
        raise GeneratorError(f"{n} passes: the weight that fits the {cfg.bits}-bit accumulation buffer, "
                             f"{raw}/2**{cfg.weight_frac_bits}, adds nothing for full white")
    return [w] * n, one / white, (f"weight {raw}/2**{cfg.weight_frac_bits} (about {fit}/{n}: n > {fit} frames "
                                  f"of white at weight 1 would overflow), return {one}/{white}")


def safe_total(cfg: AccumConfig, products: int) -> int:
    """The largest whole total weight T <= frames_that_fit for which `products` rounded products of
    full white with weights summing to T cannot overflow: each rounding adds at most one raw LSB, so
    T * one + products <= the largest raw value (vgx, 64 passes: 128 for the Gaussian's 64 weights,
    126 for the convolution's 576)."""
    fit = frames_that_fit(cfg)
    if cfg.arithmetic != "fixed":
        return fit
    one, hi = _white(cfg)
    total = min(fit, (hi - products) // one)
    if total < 1:
        raise GeneratorError(f"{products} weighted products of full white cannot fit the {cfg.bits}-bit "
                             f"accumulation buffer")
    return total


def exact_sum_weights(weights, cfg: AccumConfig, total: int = 1) -> np.ndarray:
    """Weights as the hardware holds them (multiples of 2**-weight_frac_bits) that sum to exactly
    total (the weights given should sum to it).

    Nearest rounding first; the LSBs by which the sum misses 1 are then added to (or taken from) the
    weights whose exact value lies nearest above (below) their rounded code: largest remainder. Each
    weight stays within one LSB of its exact value. mesa-float32 has no fixed-point weights: the
    float64 weights are returned unchanged.
    """
    w = np.asarray(weights, dtype=np.float64)
    if cfg.arithmetic != "fixed":
        return w
    bits = cfg.weight_frac_bits
    q = F.quantise(w, bits, Rounding(cfg.rounding))
    raw = q.raw.copy()
    scaled = [Fraction(float(x)) * (1 << bits) for x in w]
    missing = (total << bits) - int(raw.sum())
    if missing:
        remainder = np.array([float(s - r) for s, r in zip(scaled, raw.tolist())])  # in (-1, 1)
        order = np.argsort(-remainder if missing > 0 else remainder, kind="stable")
        step = 1 if missing > 0 else -1
        for k in range(abs(missing)):
            raw[order[k % len(raw)]] += step
    if np.any(raw < 0) or np.any(raw > cfg.weight_max * (1 << bits)):
        raise GeneratorError("weights do not fit the accumulation format")
    return np.ldexp(raw.astype(np.float64), -bits)


# ------------------------------------------------------------------------------ trace pieces


def resolve_scene(scene, scene_options: dict | None) -> S.Scene:
    if isinstance(scene, S.Scene):
        if scene_options:
            raise GeneratorError("scene options apply to a scene given by name")
        return scene
    return S.make(scene, **(scene_options or {}))


def check_size(size) -> int:
    """A window size as every technique's options declare it (options.Common)."""
    return O.check_value(O.declarations(O.Common)["size"], size)


def with_option(options: dict | None, key: str, value) -> dict:
    """options (for scenes.make or patterns.make) with key = value added, unless value is None (not given)."""
    return dict(options or {}) if value is None else {**(options or {}), key: value}


def begin_view(w: TraceWriter, frustum, size: int, shade: str = "flat") -> None:
    """The view every technique starts with: viewport size x size, projection window(frustum), identity
    modelview (the current matrix mode), shade model."""
    w.cmd("viewport", 0, 0, size, size)
    w.cmd("matrix_mode", "projection")
    w.cmd("window", *frustum)
    w.cmd("matrix_mode", "modelview")
    w.cmd("load_identity")
    w.cmd("shade_model", shade)


def begin_trace(w: TraceWriter, scene: S.Scene, size: int) -> None:
    """State common to every pass: viewport, identity modelview, flat shading, depth test, clears."""
    begin_view(w, scene.frustum, size)
    w.cmd("enable" if scene.depth_test else "disable", "depth_test")
    w.cmd("clear_color", *scene.clear_color)
    w.cmd("clear_depth", 1.0)


def draw(w: TraceWriter, scene: S.Scene) -> None:
    w.cmd("draw_elements", "triangles", scene.indices, scene.arrays)


def subpixel(w: TraceWriter, scene: S.Scene, dx: float, dy: float) -> None:
    """Appendix A: the projection becomes subpixmap(frustum, dx, dy)."""
    w.cmd("matrix_mode", "projection")
    w.cmd("subpixmap", *scene.frustum, float(dx), float(dy))
    w.cmd("matrix_mode", "modelview")


# ------------------------------------------------------------------------------ the generators


def sample_offsets(samples: int, pattern: str | None, filter: str, seed: int, sigma: float, radius: float,
                   pattern_options: dict | None = None) -> tuple[str, np.ndarray]:
    """(pattern name, (n, 2) sub-pixel offsets) for a filter, as write_antialias uses them."""
    options = dict(pattern_options or {})
    if filter == "importance":
        if pattern not in (None, "gaussian"):
            raise GeneratorError(f"filter 'importance' draws its samples from the Gaussian: use pattern "
                                 f"'gaussian' (or none), not {pattern!r}")
        pattern = "gaussian"
        options.setdefault("sigma", sigma)
        options.setdefault("radius", radius)
    pattern = pattern or DEFAULT_PATTERN
    points = P.make(pattern, samples, seed, **options)
    if filter == "gaussian" and pattern != "gaussian":
        points = points * (2.0 * radius)  # evenly over the support, the 2 radius x 2 radius square
    return pattern, points


def write_antialias(path, scene: str | S.Scene | None = None, *, scene_options: dict | None = None,
                    pattern_options: dict | None = None, **options) -> dict:
    """Write an antialiasing trace (see the module docstring); returns the header's meta.

    options: AntialiasOptions by name (samples, pattern, filter, sigma, radius, squares, iterations,
    seed, size, accum), whose declarations give each one's default and range. scene: a scene by name
    (default the options' checkerboard; from Python any name of scenes.SCENES) or a scenes.Scene.
    scene_options (e.g. {"eye_height": 2.0}) and pattern_options (e.g. {"nx": 3, "ny": 3}) go to
    scenes.make / patterns.make, with squares and iterations when those are given.
    """
    o = AntialiasOptions(**options)
    cfg = accum_config(o.accum)
    if o.filter == "convolution" and cfg.arithmetic != "fixed":
        raise GeneratorError(f"filter 'convolution' needs accum_convolve, which the {o.accum!r} accumulation "
                             "preset's arithmetic does not have; use a fixed preset such as vgx")
    scene_options = with_option(scene_options, "squares", o.squares)
    pattern_options = with_option(with_option(pattern_options, "iterations", o.iterations), "interleave", o.interleave)
    sc = resolve_scene(o.scene if scene is None else scene, scene_options)
    pattern, points = sample_offsets(o.samples, o.pattern, o.filter, o.seed, o.sigma, o.radius, pattern_options)
    if o.filter == "gaussian":
        fit = safe_total(cfg, len(points))
        weights = list(exact_sum_weights(F.gaussian_weights(points, o.sigma) * fit, cfg, fit))
        scale, rule = 1.0 / fit, (f"Gaussian weights times {fit} as multiples of 2**-{cfg.weight_frac_bits} "
                                  f"summing to exactly {fit}, return 1/{fit}")
    elif o.filter == "convolution":
        fit = safe_total(cfg, 9 * len(points))
        kernels = F.convolution_kernels(points, o.sigma)
        flat = exact_sum_weights(kernels.ravel() * fit, cfg, fit)
        weights = list(flat.reshape(len(points), 9))
        scale, rule = 1.0 / fit, (f"3x3 Gaussian kernels (all passes together) times {fit} as multiples of "
                                  f"2**-{cfg.weight_frac_bits} summing to exactly {fit}, return 1/{fit}")
    else:
        weights, scale, rule = equal_weights(o.samples, cfg)
    offsets = [[float(x), float(y)] for x, y in points]
    meta = {"technique": "antialias", "scene": sc.name, "scene_options": scene_options,
            "pattern": pattern, "pattern_options": pattern_options, "filter": o.filter,
            "samples": o.samples, "seed": o.seed, "size": o.size, "accum_preset": o.accum,
            "sigma": o.sigma if o.filter in ("gaussian", "importance", "convolution") else None,
            "radius": o.radius if o.filter in ("gaussian", "importance") else None,
            "offsets": offsets, "weights": [np.ravel(x).tolist() if np.ndim(x) else float(x) for x in weights],
            "return_scale": scale,
            "weight_rule": rule, "triangles_per_pass": sc.triangles}
    desc = (f"antialias: {sc.name}, {o.samples} {pattern} samples, {o.filter} filter, seed {o.seed} "
            f"({sc.triangles} triangles a pass)")

    def one_pass(w, k):
        subpixel(w, sc, *offsets[k])
        w.cmd("clear", ["color", "depth"])
        draw(w, sc)

    if o.single_pass:  # one pass, no accumulation (a multisample framebuffer resolves it at the swap)
        meta.update(weights=[], return_scale=None, weight_rule="none: the pass is not accumulated", single_pass=True)
        with TraceWriter(Path(path), (o.size, o.size), description=desc + ", not accumulated", meta=meta) as w:
            begin_trace(w, sc, o.size)
            one_pass(w, 0)
            w.cmd("swap")
        return meta

    return write_passes(path, o.size, desc, meta, lambda w: begin_trace(w, sc, o.size), weights, scale, one_pass)


def summary(meta: dict) -> str:
    """What an antialias trace holds, for `archsim generate`'s one line."""
    return f"{meta['scene']}, {meta['samples']} {meta['pattern']} samples, {meta['filter']} filter"


def write_point_sampled(path, scene="polygons", size: int = O.Common.size, offset=(0.0, 0.0),
                        scene_options: dict | None = None) -> dict:
    """The scene drawn once (Figure 2), through subpixmap with `offset`, no accumulation; returns meta."""
    size = check_size(size)
    sc = resolve_scene(scene, scene_options)
    dx, dy = (float(v) for v in offset)
    meta = {"technique": "point-sampled", "scene": sc.name, "scene_options": dict(scene_options or {}),
            "size": size, "offset": [dx, dy]}
    with TraceWriter(Path(path), (size, size), description=f"point sampled: {sc.name}", meta=meta) as w:
        begin_trace(w, sc, size)
        subpixel(w, sc, dx, dy)
        w.cmd("clear", ["color", "depth"])
        draw(w, sc)
        w.cmd("swap")
    return meta
