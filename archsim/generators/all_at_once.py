"""Everything at once (section 4.4, Figure 11: 66 images) as a trace generator.

write_all_at_once() writes one trace that renders a scene once per sample and, in every pass, varies
TOGETHER the four quantities the other generators vary one at a time:

- the sub-pixel offset (antialiasing, antialias.py / appendix A),
- the time in the shutter interval: the occluder moves along x (motion blur, motion.py),
- the position on the lens (depth of field, depth_of_field.py / appendix B),
- the point on the area light (soft shadows, soft_shadows.py).

The sub-pixel and the lens offsets go into ONE projection matrix, genwindow(frustum, pixdx, pixdy,
lensdx, lensdy, focal_distance) (appendix B), as the paper says ("the projection matrix used to draw
the images was modified"). Every pass is accumulated with antialias.equal_weights (weight 1 and
RETURN 1/N while N frames of white fit the buffer: N = 66 for Figure 11), then RETURN and SWAP: one
displayed image.

The scene: soft_shadows.py's, with more in it. The camera looks down -z (frustum +-0.4 at near 1,
soft_shadows.FRUSTUM) onto the ground square at z = -10 (soft_shadows.ground_mesh, light grey);
the area light is soft_shadows.py's, a square of side `light_size` centred on (2, 0, -1). Three
lit, flat, parallel squares cast planar projected shadows on the ground:
- the red occluder (soft_shadows.occluder_quads("square"), 1.2 across) at z = -6, which MOVES: it
  is translated along x by time * travel * (window width at its depth);
- a blue square (0.5 across) at z = -4, the nearest object, static;
- a green square (0.8 across) at z = -8.5, just above the ground, static.
So objects stand at eye distances 4, 6, 8.5 and 10 (the ground); the default focal distance 6 is the
moving occluder's plane: the blue square and the ground blur by depth of field (circle of confusion
about 5.3 and 4.3 pixels across at the default aperture 0.1 and 256 pixels), the green one a
little; the red one is sharp in depth but blurred by its motion; its shadow (and the others') has
a penumbra light_size * (z_object - z_ground) / (z_light - z_object) wide.
Shadows are soft_shadows.py's method, per pass: the ground lit with the stencil "always 1, replace";
every object flattened onto the ground by the planar shadow matrix of the pass's light point, drawn
with depth test off and stencil "equal 1, zero" in the ground's ambient-only colour (a ground pixel
is darkened at most once however many shadows overlap it); then the objects themselves, lit and
depth-tested. Objects do not shadow one another (the planar method's limit, soft_shadows.py).

Patterns and independence. Each varied quantity has its own pattern, drawn from its own seed:
sub-pixel `subpixel_pattern` with seed, lens `lens_pattern` with seed + 1, light `light_pattern`
with seed + 2 (relaxation by default for all three: Figure 4's 66 is one of the paper's counts).
Times are the paper's "equal steps": motion.shutter_times(N, "regular"), (k + 1/2) / N - 1/2, in
drawing order. A pattern's point order can carry structure (jittered and regular points come in
cell order, rows bottom to top, which would tie each pass's sub-pixel y to its time), so every 2-D
pattern is then put in an order of its own (patterns.in_own_order), a permutation drawn from numpy's
default Generator seeded with [seed, k] (k = 1 sub-pixel, 2 lens, 3 light). So no two quantities of a pass are
correlated through the pattern's order or its seed. The meta records, per pass, the unit-square
pattern point of each quantity (`subpixel_unit`, `lens_unit`, `light_unit`), the times, and what
they become (`subpixel_offsets` pixels, `lens_offsets` and `light_positions` eye units,
`occluder_x` eye units).

Mappings (as the single-technique generators): sub-pixel offset = the pattern point, pixels (the
image moves by +p); lens = aperture * depth_of_field.concentric_disc(point) (lens="disc") or
2 * aperture * point (square); light = LIGHT_CENTRE + light_size * point in the light's plane.
travel, aperture and light_size may be 0 (that quantity does not vary): with all three 0 and one
sample (whose relaxation point is the pixel centre) the trace is exactly write_single_pass's image.

Anisotropic reflection (section 5: "surface normals are distributed as images are accumulated",
[Kajiya 85]), the option normal_spread (degrees; None, the default, leaves it out): the ground
becomes glossy (soft_shadows.GLOSS, white specular light) and each pass draws it with its normal
tilted about the y axis by normal_spread * t_k, t_k the equal steps (k + 1/2)/N - 1/2 in an order of
their own (stream [seed, 4]). A tilt about y moves the specular highlight along x only, so the
accumulated highlight is a streak along x, as a surface brushed along y reflects; its extent across
(y) stays the single highlight's. normal_spread 0 is the glossy ground with an untilted normal.

write_single_pass() is the same scene drawn once through window(), the occluder at time 0 and the
light at its centre, with no accumulation: the plain one-pass render.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from archsim.generators import GeneratorError, check_int, lookup
from archsim.generators import options as O
from archsim.generators import patterns as P
from archsim.generators import soft_shadows as SS
from archsim.generators.antialias import accum_config, check_size, equal_weights, write_passes
from archsim.generators.depth_of_field import circle_of_confusion, lens_map, lens_option, lens_pass
from archsim.generators.motion import shutter_times
from archsim.core.trace import TraceWriter

MOVING_Z = SS.OCCLUDER_Z  # -6: the moving occluder's plane
# (name, centre x, centre y, z, half width, colour) of the static objects
STATIC = (("near", 0.9, -0.9, -4.0, 0.25, (0.25, 0.45, 1.0)),
          ("far", -2.0, 2.2, -8.5, 0.4, (0.2, 0.85, 0.25)))
DEPTHS = {"near": 4.0, "occluder": -MOVING_Z, "far": 8.5, "ground": -SS.GROUND_Z}


def own_pattern(what: str, seed: str):
    return O.pattern("relaxation", f"pattern of the {what}, drawn with {seed} and put in an order of its own")


@dataclass(frozen=True)
class AllAtOnceOptions(O.Common):
    """The options of write_all_at_once and `archsim generate all-at-once`."""

    samples: int = O.passes(66, "passes, each with its own sub-pixel offset, time, lens point and light point "
                            "(Figure 11: 66)")
    seed: int = O.seed("seed of the sub-pixel pattern; the lens pattern's is seed + 1, the light's seed + 2")
    travel: float = O.option(0.2, "window widths", "how far the occluder moves while the shutter is open, "
                             "window widths at its depth; 0: static")
    aperture: float = O.option(0.1, "eye units", "lens radius (disc) or half width (square); 0: a pinhole", min=0)
    focal_distance: float = O.option(6.0, "eye units", "eye distance of the plane in focus; objects stand at 4, "
                                     "6 (the moving occluder), 8.5 and the ground at 10", above=0)
    light_size: float = O.option(1.0, "eye units", "the square light's side; 0: a point light", min=0)
    lens: str = lens_option()
    subpixel_pattern: str = own_pattern("sub-pixel offsets", "seed")
    interleave: int | None = O.interleave("subpixel_pattern")
    lens_pattern: str = own_pattern("lens points", "seed + 1")
    light_pattern: str = own_pattern("points on the area light", "seed + 2")
    normal_spread: float | None = O.option(None, "degrees", "anisotropic reflection (section 5): a glossy ground "
                                           "whose normal is tilted about the y axis by a different angle in each "
                                           "pass, spread over this many degrees, so the accumulated highlight "
                                           "streaks along x; not given: a matte ground", min=0, max=90)


def _window_width_at(depth: float) -> float:
    left, right, _, _, near, _ = SS.FRUSTUM
    return (right - left) * depth / near


def scene_meshes() -> tuple[dict, dict, list]:
    """(ground, moving occluder at x = 0, [(static mesh, colour), ...]) as soft_shadows meshes."""
    ground = SS.ground_mesh()
    moving = SS._mesh(SS.occluder_quads("square"), SS.OCCLUDER_COLOUR)
    static = [(SS._mesh([SS._quad(x - h, y - h, x + h, y + h, z)], colour), colour)
              for _, x, y, z, h, colour in STATIC]
    return ground, moving, static


def _check_lights(lights) -> None:
    """Every light point beyond every object from the ground (P.L > P.X > 0), else anti-shadows."""
    p = np.asarray(SS.GROUND_PLANE)
    heights = [float(p @ np.array([0.0, 0.0, z, 1.0])) for z in (MOVING_Z, *(s[3] for s in STATIC))]
    top = max(heights)
    for L in lights:
        if not float(p @ np.append(L, 1.0)) > top > 0.0:
            raise GeneratorError(f"light position {tuple(float(c) for c in L)} must lie beyond every object "
                                 f"from the ground plane")


def _begin(w: TraceWriter, size: int) -> None:
    SS._begin(w, size)


def _pass(w: TraceWriter, light, x: float, ground: dict, moving: dict, static: list, normal=None) -> None:
    """One pass: ground (stencil 1; glossy with one tilted normal if normal is given), every object's
    projected shadow (stencil equal 1, then zero), the objects lit. The moving occluder is translated by
    x eye units along x (modelview)."""
    SS.draw_receiver(w, light, ground, normal)
    # shadows: flattened from this light point onto the ground, each ground pixel darkened once
    w.cmd("disable", "lighting")
    w.cmd("disable", "depth_test")
    w.cmd("stencil_func", "equal", 1, 0xFF)
    w.cmd("stencil_op", "keep", "keep", "zero")
    shade = np.array((*SS.ambient_colour(SS.GROUND_COLOUR), 1.0), np.float64)
    w.cmd("push_matrix")
    w.cmd("mult_matrix", [float(v) for v in SS.shadow_matrix(light).T.reshape(-1)])  # column-major
    for mesh, _ in static:
        SS._draw(w, {**mesh, "color": np.tile(shade, (len(mesh["vertex"]), 1))}, lit=False)
    w.cmd("translate", float(x), 0.0, 0.0)
    SS._draw(w, {**moving, "color": np.tile(shade, (len(moving["vertex"]), 1))}, lit=False)
    w.cmd("pop_matrix")
    w.cmd("disable", "stencil_test")
    # the objects themselves, lit and depth-tested
    w.cmd("enable", "lighting")
    w.cmd("enable", "depth_test")
    for mesh, colour in static:
        SS._material(w, colour)
        SS._draw(w, mesh, lit=True)
    w.cmd("push_matrix")
    w.cmd("translate", float(x), 0.0, 0.0)
    SS._material(w, SS.OCCLUDER_COLOUR)
    SS._draw(w, moving, lit=True)
    w.cmd("pop_matrix")


def pass_samples(samples: int, seed: int, subpixel_pattern: str, lens_pattern: str, light_pattern: str | None,
                 interleave: int | None = None) -> dict:
    """The per-pass unit samples: {"subpixel", "lens", "light": (n, 2) in [-0.5, 0.5)^2, "times": (n,)}
    (module docstring: own pattern, own seed, own order for each); interleave goes to the sub-pixel
    pattern (multisample's, for a multisample framebuffer). light_pattern None: no "light" (a technique
    without an area light; the other quantities' seeds and orders are unchanged)."""
    samples = check_int("samples", samples, 1, O.MAX_PASSES)
    seed = check_int("seed", seed, 0)
    out = {}
    for k, (what, name) in enumerate((("subpixel", subpixel_pattern), ("lens", lens_pattern),
                                      ("light", light_pattern))):
        if name is None and what == "light":
            continue
        lookup(P.PATTERNS, f"{what} pattern", name)
        options = {"interleave": interleave} if what == "subpixel" and interleave is not None else {}
        out[what] = P.in_own_order(P.make(name, samples, seed + k, **options), seed, k + 1)
    out["times"] = shutter_times(samples, "regular")
    return out


def write_all_at_once(path, **options) -> dict:
    """Write the all-at-once trace (see the module docstring); returns the header's meta.

    options: AllAtOnceOptions by name (samples, seed, travel, aperture, focal_distance, light_size,
    lens, subpixel_pattern, lens_pattern, light_pattern, normal_spread, size, accum), whose
    declarations give each one's default and range.
    """
    o = AllAtOnceOptions(**options)
    samples, seed, aperture, light_size = o.samples, o.seed, o.aperture, o.light_size
    cfg = accum_config(o.accum)
    s = pass_samples(samples, seed, o.subpixel_pattern, o.lens_pattern, o.light_pattern, o.interleave)
    pix = s["subpixel"]
    lensd = lens_map(s["lens"], aperture, o.lens)
    cx, cy, cz = SS.LIGHT_CENTRE
    lights = np.column_stack([cx + light_size * s["light"][:, 0], cy + light_size * s["light"][:, 1],
                              np.full(samples, cz)])
    xs = s["times"] * o.travel * _window_width_at(-MOVING_Z)
    _check_lights(lights)
    weights, scale, rule = equal_weights(samples, cfg)
    ground, moving, static = scene_meshes()
    normals = None
    if o.normal_spread is not None:
        tilts = np.radians(o.normal_spread) * P.in_own_order(shutter_times(samples, "regular"), seed, 4)
        normals = np.column_stack([np.sin(tilts), np.zeros(samples), np.cos(tilts)])

    def pts(a):
        return [[float(v) for v in row] for row in a]

    meta = {"technique": "all-at-once", "samples": samples, "seed": seed, "size": o.size, "accum_preset": o.accum,
            "travel": o.travel, "aperture": aperture, "focal_distance": o.focal_distance, "light_size": light_size,
            "lens": o.lens, "subpixel_pattern": o.subpixel_pattern, "lens_pattern": o.lens_pattern,
            "light_pattern": o.light_pattern,
            **({"interleave": o.interleave} if o.interleave is not None else {}),
            "seeds": {"subpixel": seed, "lens": seed + 1, "light": seed + 2},
            "order_streams": {"subpixel": [seed, 1], "lens": [seed, 2], "light": [seed, 3]},
            "subpixel_unit": pts(s["subpixel"]), "lens_unit": pts(s["lens"]), "light_unit": pts(s["light"]),
            "times": [float(t) for t in s["times"]],
            "subpixel_offsets": pts(pix), "lens_offsets": pts(lensd), "light_positions": pts(lights),
            "occluder_x": [float(x) for x in xs], "depths": dict(DEPTHS),
            "circle_of_confusion_px": {k: circle_of_confusion(SS.FRUSTUM, o.size, d, o.focal_distance, aperture)
                                       if aperture > 0 else 0.0 for k, d in DEPTHS.items()},
            "penumbra_width": {"occluder": light_size * (MOVING_Z - SS.GROUND_Z) / (SS.LIGHT_CENTRE[2] - MOVING_Z),
                               **{n: light_size * (z - SS.GROUND_Z) / (SS.LIGHT_CENTRE[2] - z)
                                  for n, _, _, z, _, _ in STATIC}},
            "weights": [float(x) for x in weights], "return_scale": scale, "weight_rule": rule,
            "frustum": list(SS.FRUSTUM), "normal_spread": o.normal_spread,
            "ground_normals": None if normals is None else pts(normals)}
    desc = (f"all at once: {samples} passes, each with its own sub-pixel offset, time, lens point and light "
            f"point (travel {o.travel}, aperture {aperture}, focal distance {o.focal_distance}, light {light_size}), "
            f"seed {seed}")

    def one_pass(w, k):
        lens_pass(w, SS.FRUSTUM, pix[k], lensd[k], o.focal_distance)
        _pass(w, lights[k], xs[k], ground, moving, static, None if normals is None else normals[k])

    return write_passes(path, o.size, desc, meta, lambda w: _begin(w, o.size), weights, scale, one_pass)


def summary(meta: dict) -> str:
    """What an all-at-once trace holds, for `archsim generate`'s one line."""
    return (f"{meta['samples']} passes, each with its own sub-pixel offset, time (travel {meta['travel']}), "
            f"lens point (aperture {meta['aperture']}, focal distance {meta['focal_distance']}) and light "
            f"point (light {meta['light_size']})")


def write_single_pass(path, size: int = O.Common.size) -> dict:
    """The scene drawn once through window(): occluder at time 0, light at its centre, no accumulation."""
    size = check_size(size)
    ground, moving, static = scene_meshes()
    meta = {"technique": "all-at-once-single-pass", "size": size}
    with TraceWriter(Path(path), (size, size), description="all at once: one plain pass", meta=meta) as w:
        _begin(w, size)
        _pass(w, SS.LIGHT_CENTRE, 0.0, ground, moving, static)
        w.cmd("swap")
    return meta
