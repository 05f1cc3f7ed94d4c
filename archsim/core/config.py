"""Machine configs: TOML files read into frozen dataclasses, checked field by field.

Every field is declared once, with its default, unit, one-line doc and allowed values (param()); the
loader, the error messages, the resolved config written beside every run (gem5's config.ini habit)
and the generated reference in configs/README.md all read those declarations, so none of them can
drift from the code. Where the numbers of a machine come from is said in the machine's .toml file.

Resolution order for one section: field defaults, then the section's named preset (`preset = "vgx"`),
then the keys written in the file (after its `inherits = "other.toml"` chain, nearest file last), then
`--set section.key=value` overrides. Unknown keys are errors that name the dotted key, the file and
line, and the closest valid key.
"""

from __future__ import annotations

import dataclasses
import difflib
import re
import tomllib
import typing
from dataclasses import dataclass
from pathlib import Path

from archsim.core.errors import ConfigError
from archsim.core.fixedpoint import Overflow, Rounding


def param(default, unit: str, doc: str, *, choices=None, min=None, max=None):
    """A config field: its default, unit ("-" for none), one-line doc and allowed values."""
    meta = {"unit": unit, "doc": doc, "choices": tuple(choices) if choices else None, "min": min, "max": max}
    return dataclasses.field(default=default, metadata=meta)


ROUNDINGS = tuple(r.value for r in Rounding)
OVERFLOWS = tuple(o.value for o in Overflow)


@dataclass(frozen=True)
class MachineConfig:
    """Which machine this config models."""

    name: str = param("vgx", "-", "short name of the modelled machine, shown in summaries and reports")
    description: str = param("", "-", "one line on what is modelled and from which sources")


@dataclass(frozen=True)
class FramebufferConfig:
    """The framebuffer memory: screen size and the planes per pixel (pstech/7, pstech/22)."""

    width: int = param(1280, "pixels", "screen width; every trace's window must fit", min=1, max=8192)
    height: int = param(1024, "pixels", "screen height; every trace's window must fit", min=1, max=8192)
    double_buffered: bool = param(True, "-", "colour (RGB and alpha) planes are double-buffered; swap flips them")
    depth_bits: int = param(24, "bits", "z-buffer planes per pixel (at most 24: the parameter arithmetic's "
                            "headroom is proven for 24-bit z)", choices=(16, 24))
    stencil_bits: int = param(8, "bits", "stencil planes per pixel", min=0, max=8)


@dataclass(frozen=True)
class GeometryConfig:
    """The Geometry Engine: transform, lighting, clipping and snapping (pstech/11, pstech/13, pstech/20)."""

    max_lights: int = param(8, "lights", "lights the geometry engine evaluates; a trace enabling more is an error",
                            min=1, max=8)
    subpixel_bits: int = param(3, "bits", "fraction bits of snapped window x and y (3: an 8x8 subpixel grid); "
                               "viewports must stay below 2**17 / 2**bits pixels (512 with 8 bits)", min=0, max=8)
    window_transform: str = param("multiply-add", "-", "window coordinates in float32 from clip coordinates: "
                                  "multiply-add: xd = x / w, then xd * (w / 2) + centre (product, then sum), y up; "
                                  "llvmpipe: Mesa llvmpipe's arithmetic, rw = 1 / w, xd = x * rw, one fused "
                                  "multiply-add, y measured down from the window's top and turned up exactly after "
                                  "snapping", choices=("multiply-add", "llvmpipe"))
    clipping: str = param("archsim", "-", "the clipper's rules: archsim: the planes in a fixed order, the clipped "
                          "coordinate set to exactly -w or w, a fan from the first vertex (geometry_engine/clipping.py); "
                          "llvmpipe: Mesa's draw module (draw_pipe_clip.c), its plane order, its fan, its window "
                          "arithmetic for the vertices it makes (with window_transform llvmpipe)", choices=("archsim", "llvmpipe"))
    colour_frac_bits: int = param(0, "bits", "fraction bits below the 8-bit colour LSB of the colours the geometry "
                                  "engine hands to setup: a colour c in [0, 1] leaves as round(c * 255 * 2**bits), "
                                  "unsigned, and each fragment's colour is rounded to 8 bits once, at iteration",
                                  min=0, max=16)


MAX_SAMPLES = 16  # samples per pixel (RealityEngine's most, Akeley 1993); the timing's per-fragment counts are int8
# The built-in sample positions per sample count, on the 8x8 subpixel grid, (x, y) from the pixel's lower left
# corner. RealityEngine's own patterns are not in this project's sources (configs/SOURCES.md), so these are
# estimates: for 2, 4 and 8 samples each column and each row of the grid's used lines holds one sample (an
# n-rooks pattern, which resolves near-vertical and near-horizontal edges into n levels), and 16 samples are
# the regular 4x4 grid of odd subpixels, the only 16 with equal spacing on an 8x8 grid.
DEFAULT_SAMPLE_POSITIONS: dict[int, tuple[tuple[int, int], ...]] = {
    2: ((2, 6), (6, 2)),
    4: ((1, 5), (3, 1), (5, 7), (7, 3)),
    8: ((0, 1), (1, 4), (2, 7), (3, 2), (4, 5), (5, 0), (6, 3), (7, 6)),
    16: tuple((x, y) for y in (1, 3, 5, 7) for x in (1, 3, 5, 7)),
}


def parse_sample_positions(text: str) -> tuple[tuple[int, int], ...]:
    """raster.sample_positions' "x,y x,y ..." as integer pairs (ValueError saying what is wrong)."""
    out = []
    for k, item in enumerate(text.split()):
        parts = item.split(",")
        if len(parts) != 2 or not all(re.fullmatch(r"[0-9]+", p) for p in parts):
            raise ValueError(f"position {k + 1} is {item!r}: expected \"x,y\" with non-negative integers "
                             "(subpixels from the pixel's lower left corner)")
        out.append((int(parts[0]), int(parts[1])))
    if len(set(out)) != len(out):
        raise ValueError("positions must be distinct")
    return tuple(out)


@dataclass(frozen=True)
class RasterConfig:
    """The Poly Engine, Area Engine, Span Processors and Image Engines: coverage, iteration, interleave.

    Coverage is decided by exact integer edge functions at pixel centres. A sample exactly on an edge
    belongs to the triangle on one side only, by tie_rule, decided by the edge's inward normal (A, B)
    in window coordinates with y up: "bottom-left": B > 0, or B == 0 and A > 0 (edges that bound a
    column's span from below own their samples, then vertical edges with the triangle to their right:
    the rule that fits vertical spans); "top-left": A > 0, or A == 0 and B < 0 (edges with the
    triangle to their right, then horizontal edges with the triangle below); "left-bottom": A > 0, or
    A == 0 and B > 0 (the same with horizontal edges with the triangle above: llvmpipe's rule, found
    by experiment and in Mesa's lp_setup_tri.c, tests/test_mesa_oracle.py).

    Parameters (z, r, g, b, a) are iterated along each span from an exactly computed start value by a
    per-pixel slope, both carried with iter_frac_bits below the output LSB, and clamped to the
    triangle's vertex range.

    With samples > 1 the framebuffer is a multisample one (archsim/memory/sample_memory.py): each
    sample's coverage is decided by the same edge functions and tie rule as a pixel centre, at its
    position in sample_positions; a fragment (a pixel with a covered sample) has one colour, each
    parameter's exact plane value at its first covered sample in the table's order rounded once by
    iter_rounding; each covered sample has its own z (the exact plane value at the sample, rounded once
    by iter_rounding), its own stencil and depth tests and its own colour (blended with its own stored
    colour). A resolve writes each pixel's colour as the sum of its sample colours over the sample
    count, rounded by resolve_rounding: every swap resolves the window first, and the trace's resolve
    command resolves the scissor box into the draw buffer.
    """

    span_direction: str = param("vertical", "-", "spans are columns (the VGX's Area Engine, SkyWriter tech report 9) "
                                "or rows (most other rasterisers)", choices=("vertical", "horizontal"))
    tie_rule: str = param("bottom-left", "-", "which triangle owns a sample exactly on a shared edge (see above)",
                          choices=("bottom-left", "top-left", "left-bottom"))
    iter_frac_bits: int = param(12, "bits", "fraction bits below the output LSB carried by iterated parameters "
                                "and their slopes", min=0, max=16)
    iter_rounding: str = param("nearest-up", "-", "rounding of start values, slopes and the iterated value's output",
                               choices=ROUNDINGS)
    span_processors: int = param(5, "units", "span processors; pixel column x goes to span processor x mod this",
                                 min=1, max=64)
    image_engines_per_span_processor: int = param(4, "units", "image engines behind each span processor",
                                                  min=1, max=16)
    interpolation: str = param("fixed", "-", "how parameters are computed per fragment: fixed: the Span Processors' "
                               "exact start value plus a fixed-point slope per pixel, iter_frac_bits below the LSB "
                               "(the VGX's iterators); llvmpipe: Mesa llvmpipe's float32 plane equations set up "
                               "from the unsnapped float window coordinates and evaluated at each pixel centre "
                               "(needs geometry.window_transform = \"llvmpipe\")", choices=("fixed", "llvmpipe"))
    perspective_correct: bool = param(False, "-", "colours are interpolated perspective-correctly (a/w and 1/w "
                                      "interpolated, divided per fragment), as OpenGL implementations do; false: "
                                      "linearly in window space, as the VGX's Gouraud iterators did. Needs "
                                      "interpolation = \"llvmpipe\"")
    image_engine_interleave: str = param("row-mod", "-", "which of a span processor's engines owns pixel (x, y): "
                                         "row-mod: y mod engines; column-mod: (x div span_processors) mod engines",
                                         choices=("row-mod", "column-mod"))
    samples: int = param(1, "samples", "samples per pixel: 1 is point sampling at the pixel centre (the VGX); "
                         "more is a multisample framebuffer (RealityEngine's, Akeley 1993): coverage, z and stencil "
                         "per sample at sample_positions, one colour per fragment, the samples box-filtered into the "
                         "colour buffer by a resolve (at swap, or the trace's resolve command)",
                         min=1, max=MAX_SAMPLES)
    sample_positions: str = param("", "subpixels", "samples > 1: each sample's position in its pixel as \"x,y\" "
                                  "pairs separated by spaces, in subpixel units from the pixel's lower left corner "
                                  "(0 <= x, y < 2**geometry.subpixel_bits, all distinct); \"\": the built-in "
                                  "table for the sample count (DEFAULT_SAMPLE_POSITIONS, on the 8x8 grid, scaled to "
                                  "finer grids)")
    resolve_rounding: str = param("nearest-away", "-", "samples > 1: rounding of the resolve's box filter, the sum of "
                                  "a pixel's sample colours over the sample count, per component", choices=ROUNDINGS)

    def problems(self) -> list[tuple[str, str]]:
        """Cross-field checks: (field, what is wrong)."""
        try:
            positions = parse_sample_positions(self.sample_positions)
        except ValueError as e:
            return [("sample_positions", str(e))]
        if self.samples == 1 and positions:
            return [("sample_positions", "needs samples > 1 (one sample is the pixel centre: point sampling)")]
        if positions and len(positions) != self.samples:
            return [("sample_positions", f"has {len(positions)} positions for samples = {self.samples}")]
        if not positions and self.samples > 1 and self.samples not in DEFAULT_SAMPLE_POSITIONS:
            counts = ", ".join(str(n) for n in DEFAULT_SAMPLE_POSITIONS)
            return [("samples", f"no built-in table of sample_positions for {self.samples} samples (there are for "
                     f"{counts}); give the positions")]
        return []

    def sample_table(self, subpixel_bits: int) -> tuple[tuple[int, int], ...]:
        """The samples' positions in subpixel units from the pixel's lower left corner ((S/2, S/2), the
        centre, for one sample)."""
        S = 1 << subpixel_bits
        if self.samples == 1:
            return ((S // 2, S // 2),)
        positions = parse_sample_positions(self.sample_positions)
        if positions:
            return positions
        scale = S // 8  # the built-in tables are on the 8x8 grid; finer grids scale them exactly
        return tuple((x * scale, y * scale) for x, y in DEFAULT_SAMPLE_POSITIONS[self.samples])


@dataclass(frozen=True)
class AccumConfig:
    """The accumulation buffer: where it lives and the arithmetic of its operations.

    In "fixed" arithmetic an 8-bit colour c enters as c * 2**colour_frac_bits (input_scale "shift":
    the buffer counts colour LSBs) or as c/255 of the largest positive value (input_scale "unorm": the
    OpenGL normalised mapping). ACCUMULATE adds round(c * W * one / (255 * 2**weight_frac_bits)),
    where W is the weight in weight_frac_bits fixed point and one is full white's raw value: one
    rounding per operation, then the overflow rule. RETURN writes clamp(round(a * S * 255 /
    (one * 2**scale_frac_bits)), 0, 255). "mesa-float32" is Mesa's float32 code path, step for step; Mesa clamps no
    weight or scale, so the weight and scale fields apply to "fixed" only.
    """

    implementation: str = param(
        "hardware", "-",
        "hardware: accumulation memory and image-engine ops (the VGX MultiBuffer option, pstech/17); "
        "software: the host emulates the buffer in its memory (the base VGX, pstech/17): same arithmetic, "
        "host timing; none: the machine has no accumulation buffer and accumulation ops are errors",
        choices=("hardware", "software", "none"))
    preset: str = param("vgx", "-", "named set of the values below that the file's own keys then override",
                        choices=("vgx", "paper", "gl-mesa", "re-12", "re-24"))
    arithmetic: str = param("fixed", "-",
                            "fixed: integer datapath as described above; mesa-float32: Mesa's float32 code, "
                            "step for step (requires bits 16, signed, unorm, truncate, wrap)",
                            choices=("fixed", "mesa-float32"))
    bits: int = param(16, "bits", "bits per component (R, G, B, A each)", choices=(12, 16, 24, 32))
    signed: bool = param(True, "-", "components are two's-complement signed")
    input_scale: str = param("shift", "-", "how the 8-bit colour enters the buffer (see above)",
                             choices=("shift", "unorm"))
    colour_frac_bits: int = param(0, "bits", "with input_scale shift: bits kept below the colour LSB",
                                  min=0, max=24)
    weight_frac_bits: int = param(16, "bits", "fixed arithmetic: fraction bits of the weight of ACCUMULATE, "
                                  "LOAD and MULT", min=0, max=20)
    weight_min: float = param(-256.0, "-", "fixed arithmetic: weights below this are clamped to it",
                              min=-256.0, max=0.0)
    weight_max: float = param(256.0, "-", "fixed arithmetic: weights above this are clamped to it",
                              min=0.0, max=256.0)
    scale_frac_bits: int = param(16, "bits", "fixed arithmetic: fraction bits of the scale of RETURN",
                                 min=0, max=20)
    scale_min: float = param(0.0, "-", "fixed arithmetic: RETURN scales below this are clamped to it",
                             min=-65536.0, max=0.0)
    scale_max: float = param(256.0, "-", "fixed arithmetic: RETURN scales above this are clamped to it",
                             min=0.0, max=65536.0)
    rounding: str = param("nearest-away", "-", "rounding of every fixed-point product and conversion",
                          choices=ROUNDINGS)
    overflow: str = param("wrap", "-", "what a sum outside the component range becomes", choices=OVERFLOWS)

    def problems(self) -> list[tuple[str, str]]:
        """Cross-field checks: (field, what is wrong)."""
        out = []
        if self.input_scale == "shift" and self.colour_frac_bits + 8 > self.bits - (1 if self.signed else 0):
            out.append(("colour_frac_bits", f"must leave room for 8-bit colour in {self.bits} "
                        f"{'signed' if self.signed else 'unsigned'} bits (at most "
                        f"{self.bits - 8 - (1 if self.signed else 0)}), got {self.colour_frac_bits}"))
        if self.arithmetic == "mesa-float32":
            want = {"bits": 16, "signed": True, "input_scale": "unorm", "rounding": "truncate", "overflow": "wrap"}
            for key, value in want.items():
                if getattr(self, key) != value:
                    out.append((key, f"must be {toml_value(value)} with arithmetic = \"mesa-float32\" "
                                f"(Mesa's RGBA_SNORM16 buffer), got {toml_value(getattr(self, key))}"))
        return out


MAX_TEXTURE_SIZE = 4096  # the largest texture side any config may declare (texture.py's int64 headroom is proven for it)


@dataclass(frozen=True)
class TextureConfig:
    """The texture lookup in the Image Engines (archsim/units/texture.py): texel addressing, level of
    detail, filter weights and the texture environment.

    With sampling "fixed" a texture coordinate reaches the texture unit as u = s * width * 2**coord_frac_bits
    (level-0 texels with coord_frac_bits fraction bits), the level of detail as lambda with lod_frac_bits
    fraction bits; each bilinear weight is the coordinate's fraction rounded to weight_bits by
    weight_rounding, the filtered colour (bilinear, and trilinear across two levels weighted by lambda's
    fraction) is one exact weighted sum rounded once by filter_rounding, and each product of the texture
    environment (colour times texel over 255) is rounded by env_rounding. The VGX's texture precision is
    not published: every format is an estimate (configs/vgx.toml says why). "llvmpipe" is Mesa 22.3.6
    llvmpipe's sampling (configs/gl-mesa.toml), which has no free parameters: the fields below other than
    max_size are then unused.
    """

    sampling: str = param("fixed", "-", "fixed: the fixed-point formats below (a model of the VGX's image engines); "
                          "llvmpipe: Mesa 22.3.6 llvmpipe's sampling (8-bit AoS filtering, or float32 where "
                          "llvmpipe takes its SoA path) and its float32 texture environment",
                          choices=("fixed", "llvmpipe"))
    coord_frac_bits: int = param(8, "bits", "fraction bits of a texture coordinate in texels (u = s * width * 2**bits)",
                                 min=1, max=16)
    lod_frac_bits: int = param(8, "bits", "fraction bits of the level of detail lambda (trilinear blends in steps of "
                               "2**-bits; at most 8: lod_fixed's exact log2 tables have 2**(bits + 2) entries)",
                               min=1, max=8)
    weight_bits: int = param(8, "bits", "bits of each bilinear weight (a weight of 2**bits is a whole texel)",
                             min=1, max=12)
    weight_rounding: str = param("nearest-up", "-", "rounding of a coordinate's fraction to weight_bits",
                                 choices=ROUNDINGS)
    filter_rounding: str = param("nearest-up", "-", "rounding of the filtered colour (the exact weighted sum of "
                                 "the texels read) to 8 bits", choices=ROUNDINGS)
    env_rounding: str = param("nearest-up", "-", "rounding of each texture-environment product (colour times "
                              "texel over 255) to 8 bits", choices=ROUNDINGS)
    max_size: int = param(1024, "texels", "the largest texture width or height", min=1, max=MAX_TEXTURE_SIZE)

    def problems(self) -> list[tuple[str, str]]:
        """Cross-field checks: (field, what is wrong)."""
        if self.max_size & (self.max_size - 1):
            return [("max_size", f"must be a power of two (texture images are), got {self.max_size}")]
        return []


# ------------------------------------------------------------------------------- timing (cost tables)
# One section per timed unit: its clock, its input FIFO and its cost table (cycles of its own clock per
# item of each kind, Ramulator's habit of timing as data). archsim/timing/pipeline.py turns the units'
# work items into service times with these tables; no cost lives in code.

# Every figure of a timed section's cost table (cycles, bytes, instructions; not rates, `*_per_cycle`,
# which divide) is at most this, so that an item's cost in exact fractions of a cycle stays far inside
# the timing model's int64 ticks.
MAX_COST = 10_000


@dataclass(frozen=True)
class ClockedConfig:
    """What every timed unit has: its clock and the latency of a clock-domain crossing into it (each
    section restates the clock with its own default)."""

    clock_mhz: float = param(10.0, "MHz", "clock", min=1.0, max=10000.0)
    crossing_cycles: int = param(2, "cycles", "cycles of this unit's clock before an item from a unit with "
                                 "another clock can start here (a synchroniser on the FIFO between clock "
                                 "domains; not used when the upstream unit has the same clock)", min=0, max=64)

    def problems(self) -> list[tuple[str, str]]:
        khz = self.clock_mhz * 1000
        if abs(khz - round(khz)) > 1e-6:
            return [("clock_mhz", f"must be a whole number of kHz (the common time base is the least common "
                     f"multiple of the unit clocks), got {self.clock_mhz}")]
        for f in dataclasses.fields(self):
            if f.name in ("clock_mhz", "crossing_cycles", "fifo_depth") or f.name.endswith("_per_cycle"):
                continue  # not costs; a rate (items per cycle) divides, so a large one is a small cost
            if getattr(self, f.name) > MAX_COST:
                return [(f.name, f"must be at most MAX_COST = {MAX_COST:g} (every figure of a cost table: "
                         f"cycles, bytes or instructions), got {toml_value(getattr(self, f.name))}")]
        return []


@dataclass(frozen=True)
class HostConfig(ClockedConfig):
    """Timing of the host: the bus that carries commands, vertices and pixels to the Geometry Engine,
    pixel reads, and software accumulation (the base VGX).

    The host is the timing network's first unit: every command, vertex and pixel row goes down the
    pipeline as a host item that moves its bytes over the bus at bus_bytes_per_cycle. A pixel read
    (software accumulation reading the colour buffer back) waits until the pipeline has drained, as
    glReadPixels does, and moves its pixels at read_cycles_per_pixel. A software accumulation op costs,
    per pixel, its instructions (loads, stores, multiplies and other ALU instructions, each at its
    latency below) plus its bytes of host memory (the accumulation buffer lives there) over
    memory_bytes_per_cycle; the instruction counts are those of a lookup-table implementation (one
    256-entry table of weighted colours per op, as archsim's own fixed-point datapath builds: no
    multiply per component), for the 4 components of a pixel. Nothing after an op leaves the host
    before it is done; RETURN's pixels then go down the pipeline as a pixel write. Every figure is in
    cycles of the host clock.
    """

    clock_mhz: float = param(33.0, "MHz", "host CPU clock", min=1.0, max=10000.0)
    bus_bytes_per_cycle: float = param(4.0, "bytes", "bytes the host writes to the graphics pipeline per host cycle",
                                       min=0.001)
    command_bytes: int = param(8, "bytes", "bytes of a command that is not vertex data (a token and its arguments)",
                               min=1)
    vertex_bytes: int = param(16, "bytes", "bytes of a vertex: a token and x, y, z", min=1)
    normal_bytes: int = param(12, "bytes", "bytes of a vertex's normal, sent with each vertex of a lit draw call",
                              min=0)
    texcoord_bytes: int = param(8, "bytes", "bytes of a vertex's texture coordinates, sent with each vertex of a "
                                "textured draw call", min=0)
    pixel_bytes: int = param(4, "bytes", "bytes of a pixel the host sends (RGBA8: draw_pixels, software RETURN)",
                             min=1)
    read_cycles_per_pixel: float = param(1.65, "cycles", "framebuffer-to-host pixel read, per pixel", min=0.0)
    memory_bytes_per_cycle: float = param(2.0, "bytes", "host memory bandwidth for software accumulation, bytes per "
                                          "host cycle", min=0.001)
    load_cycles: float = param(1.0, "cycles", "a load instruction (the delay slot filled)", min=0.0)
    store_cycles: float = param(1.0, "cycles", "a store instruction", min=0.0)
    multiply_cycles: float = param(12.0, "cycles", "an integer multiply, to its result", min=0.0)
    alu_cycles: float = param(1.0, "cycles", "any other instruction (shifts, masks, adds, compares, branches)",
                              min=0.0)
    clear_loads: int = param(0, "instructions", "software CLEAR: loads per pixel", min=0)
    clear_stores: int = param(2, "instructions", "software CLEAR: stores per pixel", min=0)
    clear_multiplies: int = param(0, "instructions", "software CLEAR: multiplies per pixel", min=0)
    clear_alu: int = param(2, "instructions", "software CLEAR: alu per pixel", min=0)
    accumulate_loads: int = param(9, "instructions", "software ACCUMULATE: loads per pixel", min=0)
    accumulate_stores: int = param(4, "instructions", "software ACCUMULATE: stores per pixel", min=0)
    accumulate_multiplies: int = param(0, "instructions", "software ACCUMULATE: multiplies per pixel", min=0)
    accumulate_alu: int = param(18, "instructions", "software ACCUMULATE: alu per pixel", min=0)
    clear_accumulate_loads: int = param(5, "instructions", "software CLEAR_ACCUMULATE: loads per pixel", min=0)
    clear_accumulate_stores: int = param(4, "instructions", "software CLEAR_ACCUMULATE: stores per pixel", min=0)
    clear_accumulate_multiplies: int = param(0, "instructions", "software CLEAR_ACCUMULATE: multiplies per pixel", min=0)
    clear_accumulate_alu: int = param(14, "instructions", "software CLEAR_ACCUMULATE: alu per pixel", min=0)
    load_loads: int = param(5, "instructions", "software LOAD: loads per pixel", min=0)
    load_stores: int = param(4, "instructions", "software LOAD: stores per pixel", min=0)
    load_multiplies: int = param(0, "instructions", "software LOAD: multiplies per pixel", min=0)
    load_alu: int = param(14, "instructions", "software LOAD: alu per pixel", min=0)
    add_loads: int = param(4, "instructions", "software ADD: loads per pixel", min=0)
    add_stores: int = param(4, "instructions", "software ADD: stores per pixel", min=0)
    add_multiplies: int = param(0, "instructions", "software ADD: multiplies per pixel", min=0)
    add_alu: int = param(6, "instructions", "software ADD: alu per pixel", min=0)
    mult_loads: int = param(4, "instructions", "software MULT: loads per pixel", min=0)
    mult_stores: int = param(4, "instructions", "software MULT: stores per pixel", min=0)
    mult_multiplies: int = param(4, "instructions", "software MULT: multiplies per pixel", min=0)
    mult_alu: int = param(6, "instructions", "software MULT: alu per pixel", min=0)
    return_loads: int = param(4, "instructions", "software RETURN (before its pixels are sent): loads per pixel", min=0)
    return_stores: int = param(1, "instructions", "software RETURN (before its pixels are sent): stores per pixel", min=0)
    return_multiplies: int = param(4, "instructions", "software RETURN (before its pixels are sent): multiplies per pixel", min=0)
    return_alu: int = param(24, "instructions", "software RETURN (before its pixels are sent): alu per pixel", min=0)
    convolve_loads: int = param(49, "instructions", "software accum_convolve (3x3): loads per pixel", min=0)
    convolve_stores: int = param(4, "instructions", "software accum_convolve (3x3): stores per pixel", min=0)
    convolve_multiplies: int = param(0, "instructions", "software accum_convolve (3x3): multiplies per pixel", min=0)
    convolve_alu: int = param(120, "instructions", "software accum_convolve (3x3): alu per pixel", min=0)


@dataclass(frozen=True)
class GeometryEngineConfig(ClockedConfig):
    """Timing of the Geometry Engine: fed by the host over the bus, through its input FIFO.

    One server at the vertex rate of its 4 SIMD datapaths (pstech/11: up to 4 vertices at once), so
    a cost here is the datapaths' time for a group divided by the group's vertices. A vertex costs
    vertex_cycles, plus light_cycles per light evaluated, plus clip_cycles for every triangle it
    completes that needs clipping (not trivially accepted or rejected). Pixel writes (draw_pixels,
    RETURN) pass its pixel path, one row per item; commands (state changes, clears, accumulation ops)
    cost command_cycles each.
    """

    clock_mhz: float = param(16.0, "MHz", "clock", min=1.0, max=10000.0)
    fifo_depth: int = param(64, "items", "input FIFO from the host, in vertices, commands or pixel rows", min=1,
                            max=4096)
    vertex_cycles: float = param(16.0, "cycles", "per vertex: transform, window transform, snapping", min=0.0)
    light_cycles: float = param(5.0, "cycles", "per light evaluated for one lit vertex", min=0.0)
    clip_cycles: float = param(48.0, "cycles", "per triangle that is clipped (split against the planes)", min=0.0)
    pixel_cycles: float = param(0.8, "cycles", "per pixel written through the pixel path (draw_pixels, RETURN)",
                                min=0.0)
    command_cycles: float = param(4.0, "cycles", "per command that is not vertex data", min=0.0)


@dataclass(frozen=True)
class VertexReorganizerConfig(ClockedConfig):
    """Timing of the Vertex Reorganizer: one item per vertex; emits the triangles a vertex completes."""

    clock_mhz: float = param(16.0, "MHz", "clock", min=1.0, max=10000.0)
    fifo_depth: int = param(16, "items", "input FIFO, in vertices or commands", min=1, max=4096)
    vertex_cycles: float = param(4.0, "cycles", "per vertex: grouping, sorting by x, culling", min=0.0)
    command_cycles: float = param(1.0, "cycles", "per command passed on", min=0.0)


@dataclass(frozen=True)
class PolyEngineConfig(ClockedConfig):
    """Timing of the Poly Engine: one item per triangle set up (edge and parameter equations)."""

    clock_mhz: float = param(16.0, "MHz", "clock", min=1.0, max=10000.0)
    fifo_depth: int = param(8, "items", "input FIFO, in triangles or commands", min=1, max=4096)
    triangle_cycles: float = param(12.0, "cycles", "per triangle set up", min=0.0)
    command_cycles: float = param(1.0, "cycles", "per command passed on", min=0.0)


@dataclass(frozen=True)
class AreaEngineConfig(ClockedConfig):
    """Timing of the Area Engine: one item per span (column) a triangle covers."""

    clock_mhz: float = param(10.0, "MHz", "clock", min=1.0, max=10000.0)
    fifo_depth: int = param(4, "items", "input FIFO, in triangles or commands", min=1, max=4096)
    span_cycles: float = param(2.0, "cycles", "per span: step both edges, exact start values", min=0.0)
    command_cycles: float = param(1.0, "cycles", "per command passed to one span processor", min=0.0)


@dataclass(frozen=True)
class SpanProcessorConfig(ClockedConfig):
    """Timing of each Span Processor: one item per fragment; the first of a span also pays the span's setup."""

    clock_mhz: float = param(10.0, "MHz", "clock", min=1.0, max=10000.0)
    fifo_depth: int = param(8, "items", "input FIFO, in spans or commands", min=1, max=4096)
    span_cycles: float = param(2.0, "cycles", "per span, before its first fragment", min=0.0)
    fragment_cycles: float = param(1.0, "cycles", "per fragment iterated", min=0.0)
    command_cycles: float = param(1.0, "cycles", "per command passed to one image engine", min=0.0)


@dataclass(frozen=True)
class ImageEngineConfig(ClockedConfig):
    """Timing of each Image Engine: fragments, pixel writes, clears and accumulation ops on its pixels.

    An item's cycles are its operation's cycles (the table below) plus the time of its accesses to
    the engine's memory: each read or write of a pixel's colour, z, stencil or accumulation value at
    that buffer's access cost, and a read-modify-write turnaround for every buffer the item both reads
    and writes (the engine waits for its memory; page and bank effects are not modelled). A fragment's
    accesses are the ones the functional model counts for its outcome: stencil read and write, z read
    and write, colour read (blending) and write, per draw buffer. Clears of colour, z and stencil use
    the fast clear (VRAM block writes) at fast_clear_pixels_per_cycle and the accumulation buffer's
    clear accum_clear_pixels_per_cycle; an accumulation op costs its cycles per pixel plus its accesses
    (ACCUMULATE: a colour read, an accumulation read and write). The item's sum is rounded up once to
    whole cycles.
    """

    clock_mhz: float = param(10.0, "MHz", "clock", min=1.0, max=10000.0)
    fifo_depth: int = param(8, "items", "input FIFO, in fragments or commands", min=1, max=4096)
    colour_access_cycles: float = param(1.0, "cycles", "one read or write of a pixel's colour (32 bits)", min=0.0)
    depth_access_cycles: float = param(0.75, "cycles", "one read or write of a pixel's z", min=0.0)
    stencil_access_cycles: float = param(0.25, "cycles", "one read or write of a pixel's stencil", min=0.0)
    accum_access_cycles: float = param(2.0, "cycles", "one read or write of a pixel's accumulation value", min=0.0)
    rmw_turnaround_cycles: float = param(0.0, "cycles", "extra per buffer an item reads and then writes (the "
                                         "memory's turnaround from read to write)", min=0.0)
    fragment_cycles: float = param(1.0, "cycles", "per fragment received, before its memory accesses", min=0.0)
    blend_cycles: float = param(2.0, "cycles", "extra per blended colour write", min=0.0)
    pixel_write_cycles: float = param(1.0, "cycles", "per pixel of a pixel write, before its memory access",
                                      min=0.0)
    fast_clear_pixels_per_cycle: float = param(4.0, "pixels", "fast clear of colour, z and stencil", min=0.001)
    accum_clear_pixels_per_cycle: float = param(2.0, "pixels", "clear of the accumulation buffer (block writes)",
                                                min=0.001)
    accumulate_cycles: float = param(2.0, "cycles", "ACCUMULATE, per pixel, before memory", min=0.0)
    clear_accumulate_cycles: float = param(2.0, "cycles", "CLEAR_ACCUMULATE, per pixel, before memory", min=0.0)
    load_cycles: float = param(2.0, "cycles", "LOAD, per pixel, before memory", min=0.0)
    add_cycles: float = param(1.0, "cycles", "ADD, per pixel, before memory", min=0.0)
    mult_cycles: float = param(2.0, "cycles", "MULT, per pixel, before memory", min=0.0)
    return_cycles: float = param(2.0, "cycles", "RETURN, per pixel, before memory", min=0.0)
    convolve_cycles: float = param(18.0, "cycles", "accum_convolve (9 taps), per pixel, before memory", min=0.0)
    sample_cycles: float = param(1.0, "cycles", "raster.samples > 1: per covered sample of a fragment, before its "
                                 "memory accesses (its z from the plane at the sample and the tests)", min=0.0)
    resolve_cycles: float = param(1.0, "cycles", "raster.samples > 1: a resolve, per pixel, before memory (its "
                                  "samples' colours read, summed and divided, the colour written)", min=0.0)
    command_cycles: float = param(1.0, "cycles", "per command (every clear and op costs at least this)", min=0.0)
    texture_cycles: float = param(2.0, "cycles", "extra per textured fragment, before its texel reads (its texture "
                                  "coordinates' level of detail, the filter's weights, the texture environment)",
                                  min=0.0)
    texture_access_cycles: float = param(2.0, "cycles", "one texel read from texture memory (32 bits)", min=0.0)



# Presets of [accum]: every value with its source, or "estimate" and why. The generated reference
# (configs/README.md) prints these notes beside the values.
_IRIX = "source: IRIX acbuf(3G)"
_UNUSED = "not used by mesa-float32 (Mesa has no fixed-point weight or scale)"
ACCUM_PRESET_NOTES: dict[str, dict[str, tuple[object, str]]] = {
    "vgx": {
        "arithmetic": ("fixed", "source: the VGX image engines are fixed-point ASICs (pstech/13)"),
        "bits": (16, "source: IRIX acsize(3G), 16 planes per component; paper section 3.2"),
        "signed": (True, "source: IRIX acsize(3G): on VGX the 16 bits are signed (-32768..32767)"),
        "input_scale": ("shift", f"{_IRIX}: the read buffer is rescaled to [0, 255]"),
        "colour_frac_bits": (0, f"{_IRIX}: the buffer counts colour LSBs"),
        "weight_frac_bits": (16, "estimate: not published; 16 bits resolve 1/N weights past N = 1024"),
        "weight_min": (-256.0, f"{_IRIX}: weight clamped to [-256, 256]"),
        "weight_max": (256.0, f"{_IRIX}: weight clamped to [-256, 256]"),
        "scale_frac_bits": (16, "estimate: not published; as weight_frac_bits"),
        "scale_min": (0.0, "source: paper section 3.2, RETURN scales by a positive constant"),
        "scale_max": (256.0, "estimate: not published; the weight's range"),
        "rounding": ("nearest-away", "estimate: not published; symmetric, so that +w then -w cancels exactly "
                     "(the moving box average of section 4.1)"),
        "overflow": ("wrap", f"{_IRIX}: sums are not clamped"),
    },
    "paper": {
        "arithmetic": ("fixed", "source: paper section 3.2 (integer components)"),
        "bits": (16, "source: paper section 3.2, 16 bits per R, G, B, A"),
        "signed": (False, "source: paper section 6, 256 frames of full white at weight 1 fit, which needs "
                   "unsigned components (256 * 255 = 65280 <= 65535)"),
        "input_scale": ("shift", "estimate: the paper does not say; as the VGX"),
        "colour_frac_bits": (0, "estimate: 8-bit colour in 16 bits, as the VGX"),
        "weight_frac_bits": (16, "estimate: not published (\"a floating-point weight\", section 3.2)"),
        "weight_min": (-256.0, "estimate: as the VGX; section 3.2 allows negative weights"),
        "weight_max": (256.0, "estimate: as the VGX"),
        "scale_frac_bits": (16, "estimate: not published"),
        "scale_min": (0.0, "source: paper section 3.2, a positive scale"),
        "scale_max": (256.0, "estimate: as the VGX"),
        "rounding": ("nearest-away", "estimate: symmetric, as the VGX"),
        "overflow": ("wrap", "estimate: the paper does not say; an adder that drops its carry"),
    },
    "gl-mesa": {
        "arithmetic": ("mesa-float32", "source: Mesa 22.3.6 src/mesa/main/accum.c, float32 code path"),
        "bits": (16, "source: Mesa's accumulation renderbuffer is RGBA_SNORM16 (OSMesa, accumBits 16)"),
        "signed": (True, "source: RGBA_SNORM16"),
        "input_scale": ("unorm", "source: accum.c scales colour in [0, 1] by 32767"),
        "colour_frac_bits": (0, _UNUSED),
        "weight_frac_bits": (16, _UNUSED),
        "weight_min": (-256.0, _UNUSED),
        "weight_max": (256.0, _UNUSED),
        "scale_frac_bits": (16, _UNUSED),
        "scale_min": (0.0, _UNUSED),
        "scale_max": (256.0, _UNUSED),
        "rounding": ("truncate", "source: accum.c converts with (GLshort) casts, which truncate"),
        "overflow": ("wrap", "source: accum.c adds into GLshort, which wraps"),
    },
}
# Two widths in the spirit of SGI's next machine, RealityEngine (Akeley, SIGGRAPH 1993), whose colour and
# accumulation components were wider than the VGX's; its accumulation format is not in this project's
# sources, so these are the VGX's conventions at 12 and 24 bits per component: estimates throughout,
# for the precision study (reports/precision/) and for `accum.preset` in configs.
_RE = "estimate: in the spirit of RealityEngine (Akeley 1993), its format not published here; as the VGX"
for _name, _bits in (("re-12", 12), ("re-24", 24)):
    ACCUM_PRESET_NOTES[_name] = {key: (value, _RE) for key, (value, _) in ACCUM_PRESET_NOTES["vgx"].items()}
    ACCUM_PRESET_NOTES[_name]["bits"] = (_bits, f"estimate: {_bits} bits per component, the width this preset studies")
# The scale's fraction bits at the configured maximum for re-24: at 1/n the nearest scale code is off by up
# to n * 2**-(scale_frac_bits + 1) of the sum, half a colour level for white once n > 2**scale_frac_bits / 255
# (n = 257 at 16 bits, where re-24 holds 32896 frames at weight 1 and returned white as 253 at n = 857).
ACCUM_PRESET_NOTES["re-24"]["scale_frac_bits"] = (20, "estimate: the most the model allows, so RETURN at 1/n "
                                                  "keeps white as white up to n = 4112 (16 bits: n = 256)")
ACCUM_PRESETS: dict[str, dict[str, object]] = {
    name: {key: value for key, (value, _) in notes.items()} for name, notes in ACCUM_PRESET_NOTES.items()}


@dataclass(frozen=True)
class Config:
    """A whole machine: one frozen dataclass per [section]."""

    machine: MachineConfig = dataclasses.field(default_factory=MachineConfig)
    framebuffer: FramebufferConfig = dataclasses.field(default_factory=FramebufferConfig)
    geometry: GeometryConfig = dataclasses.field(default_factory=GeometryConfig)
    raster: RasterConfig = dataclasses.field(default_factory=RasterConfig)
    accum: AccumConfig = dataclasses.field(default_factory=AccumConfig)
    texture: TextureConfig = dataclasses.field(default_factory=TextureConfig)
    host: HostConfig = dataclasses.field(default_factory=HostConfig)
    geometry_engine: GeometryEngineConfig = dataclasses.field(default_factory=GeometryEngineConfig)
    vertex_reorganizer: VertexReorganizerConfig = dataclasses.field(default_factory=VertexReorganizerConfig)
    poly_engine: PolyEngineConfig = dataclasses.field(default_factory=PolyEngineConfig)
    area_engine: AreaEngineConfig = dataclasses.field(default_factory=AreaEngineConfig)
    span_processor: SpanProcessorConfig = dataclasses.field(default_factory=SpanProcessorConfig)
    image_engine: ImageEngineConfig = dataclasses.field(default_factory=ImageEngineConfig)


SECTION_PRESETS = {"accum": ACCUM_PRESETS}
SECTION_PRESET_NOTES = {"accum": ACCUM_PRESET_NOTES}
TOP_LEVEL_KEYS = ("inherits",)


def sections() -> dict[str, type]:
    """Section name -> section dataclass, in file order."""
    hints = typing.get_type_hints(Config)
    return {f.name: hints[f.name] for f in dataclasses.fields(Config)}


def section_fields(cls) -> list[tuple[dataclasses.Field, type]]:
    hints = typing.get_type_hints(cls)
    return [(f, hints[f.name]) for f in dataclasses.fields(cls)]


# ---------------------------------------------------------------------------------------- loading


class _Sources:
    """Where each dotted key was last set: 'file:line' or '--set a.b=v'."""

    def __init__(self):
        self.where: dict[str, str] = {}

    def of(self, dotted: str, fallback: str) -> str:
        return self.where.get(dotted, fallback)


_BARE_OR_QUOTED = r'(?:[A-Za-z0-9_-]+|"(?:[^"\\]|\\.)*"|\'[^\']*\')'
_DOTTED = rf"{_BARE_OR_QUOTED}(?:\s*\.\s*{_BARE_OR_QUOTED})*"
_HEADER = re.compile(rf"^\s*\[\[?\s*({_DOTTED})\s*\]\]?\s*(#.*)?$")  # [table] and [[array of tables]]
_KEY = re.compile(rf"^\s*({_DOTTED})\s*=")
_PART = re.compile(_BARE_OR_QUOTED)


def _key_path(dotted: str) -> list[str]:
    return [p.strip("\"'") for p in _PART.findall(dotted)]


def _locate_keys(text: str, path: str) -> dict[str, str]:
    """dotted key -> 'path:line' of the line that sets it: [table] and [[array]] headers, bare, quoted
    and dotted keys (a.b = 1 also locates a); a key inside an inline table is located by the nearest
    enclosing key that is (_Sources.of looks its ancestors up)."""
    out, table = {}, []
    for n, line in enumerate(text.splitlines(), 1):
        h = _HEADER.match(line)
        if h:
            table = _key_path(h.group(1))
            for k in range(1, len(table) + 1):
                out.setdefault(".".join(table[:k]), f"{path}:{n}")
            continue
        k = _KEY.match(line)
        if k:
            full = table + _key_path(k.group(1))
            for j in range(len(table) + 1, len(full)):
                out.setdefault(".".join(full[:j]), f"{path}:{n}")
            out[".".join(full)] = f"{path}:{n}"
    return out


def _toml_error(e: tomllib.TOMLDecodeError, shown: str, text: str) -> ConfigError:
    """A TOML syntax error as file:line:column: what is wrong."""
    msg = str(e)
    m = re.search(r"\s*\(at line (\d+), column (\d+)\)$", msg)
    if m:
        return ConfigError(f"{shown}:{m.group(1)}:{m.group(2)}: not valid TOML: {msg[:m.start()]}")
    m = re.search(r"\s*\(at end of document\)$", msg)
    if m:
        return ConfigError(f"{shown}:{max(1, len(text.splitlines()))}: not valid TOML: {msg[:m.start()]} "
                           f"(at the end of the file)")
    return ConfigError(f"{shown}:1: not valid TOML: {msg}")  # pragma: no cover - tomllib always says where


def _read_toml(path: Path, sources: _Sources, chain: tuple[Path, ...] = (), where: str = "") -> dict:
    """One config file and its inherits chain; `where` is the file:line of the inherits naming it."""
    path = path.resolve()
    shown = _display_path(path)
    if path in chain:
        raise ConfigError(f"{where}: inherits: {shown} inherits itself through "
                          f"{' -> '.join(_display_path(p) for p in chain + (path,))}")
    into = f"{where}: inherits: " if where else f"{shown}: "
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise ConfigError(f"{into}no such config file: {shown}") from None
    except IsADirectoryError:
        raise ConfigError(f"{into}{shown} is a folder, not a config file") from None
    except (OSError, UnicodeDecodeError) as e:
        raise ConfigError(f"{into}cannot read config {shown}: {e}") from None
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        raise _toml_error(e, shown, text) from None
    locations = _locate_keys(text, shown)
    merged: dict = {}
    parent = data.pop("inherits", None)
    if parent is not None:
        if not isinstance(parent, str):
            raise ConfigError(f"{locations.get('inherits', shown)}: inherits: expected a file name (string)")
        merged = _read_toml(path.parent / parent, sources, chain + (path,), locations.get("inherits", shown))
    for key, value in data.items():
        if isinstance(value, dict):
            merged.setdefault(key, {})
            if not isinstance(merged[key], dict):
                merged[key] = {}
            merged[key].update(value)
            for sub in value:
                sources.where[f"{key}.{sub}"] = locations.get(f"{key}.{sub}", locations.get(key, shown))
        else:
            merged[key] = value
        sources.where[key] = locations.get(key, shown)
    return merged


def _display_path(path: Path) -> str:
    try:
        return str(path.relative_to(Path.cwd()))
    except ValueError:
        return str(path)


def parse_override(text: str) -> tuple[str, str, object]:
    """'accum.bits=24' -> ('accum', 'bits', 24). The value is read as TOML, else as a bare string."""
    where = f"--set {text}"
    if "=" not in text:
        raise ConfigError(f"{where}: expected SECTION.KEY=VALUE")
    dotted, rhs = text.split("=", 1)
    parts = dotted.strip().split(".")
    if len(parts) != 2 or not all(parts):
        raise ConfigError(f"{where}: expected SECTION.KEY=VALUE with one dot, e.g. accum.bits=24")
    try:
        value = tomllib.loads(f"v = {rhs.strip()}")["v"]
    except tomllib.TOMLDecodeError:
        value = rhs.strip()
    return parts[0], parts[1], value


def did_you_mean(name: str, options) -> str:
    close = difflib.get_close_matches(name, list(options), n=1, cutoff=0.5)
    return f" (did you mean '{close[0]}'?)" if close else ""


def _check_value(dotted: str, where: str, value, ftype: type, meta: dict):
    """Type and range check of one field; returns the value converted to the field's type."""
    tname = {int: "an integer", float: "a number", bool: "true or false", str: "a string"}[ftype]
    ok = isinstance(value, ftype) and not (ftype is int and isinstance(value, bool))
    if ftype is float and isinstance(value, int) and not isinstance(value, bool):
        value, ok = float(value), True
    if not ok:
        raise ConfigError(f"{where}: {dotted}: expected {tname}, got {toml_value(value)}")
    if ftype is float and (value != value or value in (float("inf"), float("-inf"))):
        raise ConfigError(f"{where}: {dotted}: expected a finite number, got {toml_value(value)}")
    if meta["choices"] is not None and value not in meta["choices"]:
        choices = ", ".join(toml_value(c) for c in meta["choices"])
        textual = isinstance(value, str) and all(isinstance(c, str) for c in meta["choices"])
        hint = did_you_mean(value, meta["choices"]) if textual else ""
        raise ConfigError(f"{where}: {dotted}: expected one of {choices}, got {toml_value(value)}{hint}")
    lo, hi = meta["min"], meta["max"]
    if (lo is not None and value < lo) or (hi is not None and value > hi):
        unit = "" if meta["unit"] == "-" else f" {meta['unit']}"
        raise ConfigError(f"{where}: {dotted}: expected a value {_range_text(lo, hi)}{unit}, "
                          f"got {toml_value(value)}")
    return value


def _range_text(lo, hi) -> str:
    if hi is None:
        return f">= {toml_value(lo)}"
    if lo is None:
        return f"<= {toml_value(hi)}"
    return f"in [{toml_value(lo)}, {toml_value(hi)}]"


def _build_section(name: str, cls, raw: dict, sources: _Sources, origin: str):
    fields = {f.name: (f, t) for f, t in section_fields(cls)}
    for key in raw:
        if key not in fields:
            where = sources.of(f"{name}.{key}", origin)
            raise ConfigError(f"{where}: unknown key {name}.{key}{did_you_mean(key, fields)}")
    values = {f.name: f.default for f, _ in fields.values()}
    presets = SECTION_PRESETS.get(name)
    if presets is not None:
        f, t = fields["preset"]
        chosen = raw.get("preset", f.default)
        chosen = _check_value(f"{name}.preset", sources.of(f"{name}.preset", origin), chosen, t, f.metadata)
        values.update(presets[chosen])
    for key, value in raw.items():
        f, t = fields[key]
        values[key] = _check_value(f"{name}.{key}", sources.of(f"{name}.{key}", origin), value, t, f.metadata)
    section = cls(**values)
    if hasattr(section, "problems"):
        for key, message in section.problems():
            where = sources.of(f"{name}.{key}", sources.of(f"{name}.preset", origin))
            raise ConfigError(f"{where}: {name}.{key}: {message}")
    return section


def load_config(path: str | Path, overrides: typing.Sequence[str] = ()) -> Config:
    """Read a config file (and its inherits chain), apply --set overrides, check every field."""
    sources = _Sources()
    path = Path(path)
    raw = _read_toml(path, sources)
    origin = _display_path(path.resolve())
    for text in overrides:
        sec, key, value = parse_override(text)
        raw.setdefault(sec, {})
        if not isinstance(raw[sec], dict):
            raise ConfigError(f"--set {text}: {sec} is not a section")
        raw[sec][key] = value
        sources.where[f"{sec}.{key}"] = f"--set {text}"
        sources.where.setdefault(sec, f"--set {text}")
    return build_config(raw, sources, origin)


def build_config(raw: dict, sources: _Sources | None = None, origin: str = "config") -> Config:
    sources = sources or _Sources()
    known = sections()
    for key, value in raw.items():
        if key not in known:
            raise ConfigError(f"{sources.of(key, origin)}: unknown section or key '{key}'"
                              f"{did_you_mean(key, list(known) + list(TOP_LEVEL_KEYS))}")
        if not isinstance(value, dict):
            raise ConfigError(f"{sources.of(key, origin)}: {key}: expected a [{key}] table")
    config = Config(**{name: _build_section(name, cls, raw.get(name, {}), sources, origin)
                       for name, cls in known.items()})
    _check_across_sections(config, sources, origin)
    return config


def _check_across_sections(config: Config, sources: _Sources, origin: str) -> None:
    """Checks that involve fields of two sections."""
    raster = config.raster
    if raster.interpolation == "llvmpipe" and config.geometry.window_transform != "llvmpipe":
        where = sources.of("raster.interpolation", origin)
        raise ConfigError(f"{where}: raster.interpolation = \"llvmpipe\" sets its planes in llvmpipe's y-down "
                          f"window frame, so it needs geometry.window_transform = \"llvmpipe\", got "
                          f"{config.geometry.window_transform!r}")
    if raster.perspective_correct and raster.interpolation != "llvmpipe":
        where = sources.of("raster.perspective_correct", origin)
        raise ConfigError(f"{where}: raster.perspective_correct = true needs raster.interpolation = \"llvmpipe\" "
                          "(the fixed-point iterators model the VGX's, which interpolate linearly in window space)")
    s, g = config.geometry.subpixel_bits, config.raster.iter_frac_bits
    if raster.samples > 1:
        where = sources.of("raster.sample_positions", sources.of("raster.samples", origin))
        if raster.interpolation != "fixed":
            raise ConfigError(f"{sources.of('raster.samples', origin)}: raster.samples > 1 needs raster.interpolation "
                              f"= \"fixed\" (the multisample path evaluates the exact plane equations at each sample)")
        if not raster.sample_positions and s < 3:
            raise ConfigError(f"{where}: raster.sample_positions: the built-in tables are on the 8x8 grid, which "
                              f"needs geometry.subpixel_bits >= 3, got {s}; give the positions")
        if s < 1:
            raise ConfigError(f"{where}: raster.samples > 1 needs geometry.subpixel_bits >= 1 (sample offsets from "
                              f"the pixel centre are whole subpixels only when the centre is on the grid)")
        S = 1 << s
        for x, y in raster.sample_table(s):
            if x >= S or y >= S:
                raise ConfigError(f"{where}: raster.sample_positions: ({x}, {y}) is outside the pixel's "
                                  f"{S}x{S} subpixel grid (geometry.subpixel_bits = {s}): expected 0 <= x, y < {S}")
    if s + g > 20:
        where = sources.of("raster.iter_frac_bits", sources.of("geometry.subpixel_bits", origin))
        raise ConfigError(f"{where}: geometry.subpixel_bits + raster.iter_frac_bits must be at most 20 "
                          f"(the slopes' int64 headroom, archsim/units/poly_engine.py), got {s} + {g}")


def config_from_dict(raw: dict) -> Config:
    """A Config from a nested dict, checked as a file would be (for tests and generators)."""
    return build_config(raw, None, "config")


# ---------------------------------------------------------------------------------------- writing


def toml_value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, str):
        return '"' + v.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(v, float):
        return repr(v) if v == v and v not in (float("inf"), float("-inf")) else str(v)
    return str(v)


def to_toml(config: Config, header: str = "") -> str:
    """The fully resolved config as TOML, every field written and commented with its unit and doc."""
    lines = [f"# {line}" for line in header.splitlines()]
    for name, cls in sections().items():
        section = getattr(config, name)
        lines += ["", f"[{name}]"]
        for f, _ in section_fields(cls):
            unit = f.metadata["unit"]
            lines.append(f"# {f.metadata['doc']}" + (f" [{unit}]" if unit != "-" else ""))
            lines.append(f"{f.name} = {toml_value(getattr(section, f.name))}")
    return "\n".join(lines).lstrip("\n") + "\n"


def as_dict(config: Config) -> dict:
    return dataclasses.asdict(config)


def reference_markdown() -> str:
    """configs/README.md: the config reference, generated from the field declarations."""
    out = ["# Config reference", "",
           "Generated by `archsim docs` from the field declarations in `archsim/core/config.py`;",
           "do not edit by hand (a test checks that this file matches the code).", "",
           "A config is a TOML file of the sections below. `inherits = \"other.toml\"` at the top reads",
           "another config first (its path relative to this file); the file's own keys override it. A",
           "section with presets takes `preset = \"name\"`: the preset's values replace the defaults and",
           "the file's keys override the preset. `archsim run ... --set section.key=value` overrides last.",
           "Each run writes the fully resolved config to `config.resolved.toml` beside its results.", "",
           "The sources cited here and in the shipped configs (pstech/N, the paper's sections, IRIX man",
           "pages, Mesa's files) are listed in [SOURCES.md](SOURCES.md), with what is not published and",
           "so is marked `estimate`.", ""]
    for name, cls in sections().items():
        doc = (cls.__doc__ or "").strip().split("\n\n")
        out += [f"## [{name}]", "", doc[0].strip(), ""]
        out += [" ".join(p.split()) + "\n" for p in doc[1:]]
        out += ["| key | type | unit | default | allowed | meaning |", "|---|---|---|---|---|---|"]
        for f, t in section_fields(cls):
            m = f.metadata
            if m["choices"]:
                allowed = ", ".join(f"`{toml_value(c)}`" for c in m["choices"])
            elif m["min"] is not None or m["max"] is not None:
                allowed = (f"{toml_value(m['min'])} .. {toml_value(m['max'])}"
                           if m["min"] is not None and m["max"] is not None else _range_text(m["min"], m["max"]))
            else:
                allowed = "any"
            out.append(f"| `{f.name}` | {t.__name__} | {m['unit']} | `{toml_value(f.default)}` | {allowed} | "
                       f"{m['doc']} |")
        if name == "raster":
            out += ["", "Built-in `sample_positions` (`sample_positions = \"\"`), (x, y) in subpixels of the 8x8 grid "
                    "from the pixel's lower left corner, scaled by 2**subpixel_bits / 8 on finer grids; estimates "
                    "(RealityEngine's patterns are not in this project's sources): n-rooks patterns for 2, 4 and 8 "
                    "samples, the regular 4x4 grid of odd subpixels for 16:", "",
                    "| samples | positions |", "|---|---|"]
            out += [f"| {n} | " + " ".join(f"({x}, {y})" for x, y in table) + " |"
                    for n, table in DEFAULT_SAMPLE_POSITIONS.items()]
        notes = SECTION_PRESET_NOTES.get(name)
        if notes:
            out += ["", f"Presets of [{name}], each value with its source:"]
            for preset, values in notes.items():
                out += ["", f"`preset = \"{preset}\"`", "", "| key | value | source |", "|---|---|---|"]
                out += [f"| `{k}` | `{toml_value(v)}` | {note} |" for k, (v, note) in values.items()]
        out.append("")
    return "\n".join(out)
