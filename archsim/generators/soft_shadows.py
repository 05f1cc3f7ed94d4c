"""Soft shadows by accumulation (section 4.3, Figure 10) as a trace generator.

write_soft_shadows() writes one trace that renders the scene once per sample point on an area
light, each pass lit by ONE point light at that sample with an exact hard shadow, accumulates every
pass with equal weight (antialias.equal_weights), returns the sum and swaps: one displayed image in
which the hard shadows of the N point lights average into a penumbra ("we assume that the rendering
hardware can render the scene illuminated by one light source with correct shadows ... the series
of images are integrated to create correct penumbra").

Light samples. The pattern (patterns.make: relaxation by default, Figure 10's 23 passes) lies in
the unit square [-0.5, 0.5)^2. light_shape="square" (default) scales it to a square of side
`light_size` eye units, light_shape="disc" maps it with depth_of_field.concentric_disc onto a disc of
diameter `light_size`; either lies in the plane z = LIGHT_CENTRE z (parallel to the ground), centred
on LIGHT_CENTRE. The meta records every pass's light position (eye coordinates). `light_positions`
gives explicit (n, 3) positions instead (n passes; the tests' single point light).

The scene (eye coordinates; the modelview is the identity, the camera looks down -z onto the floor):
frustum +-0.4 at near 1 (far 30). The ground is the square |x|, |y| <= 3.6 in the plane z = -10
(P = (0, 0, 1, 10), 8 x 8 quads, smooth-shaded, light grey, facing the camera and the light),
inside a black border so the stencil's confinement of the shadow to the receiver is visible. The
occluder floats parallel to it at z = -6: "square" (default) a red square 1.2 across centred on the
view axis, or "quads" a cross of two bars and a square that overlap one another (so its projected
triangles overlap: the stencil test's case), or "none" (the lit ground alone: the reference the
tests measure the penumbra against). The light's centre is (2, 0, -1): 5 eye units above the
occluder and 9 above the ground, off to the right, so the shadow falls to the left of the occluder
with its left edge in plain view. Every plane (light, occluder, ground) is parallel, so similar
triangles are exact: a straight occluder edge casts a penumbra

    width_on_ground = light_size * d_occluder_to_ground / d_light_to_occluder  (= light_size * 4/5)

and the hard shadow of a point light is the occluder scaled by 9/5 about the light's foot.
penumbra_width() gives it; the tests measure it on the machine's image.

Lighting: light 0 positional, white diffuse, no ambient or specular of its own; the light model's
ambient 0.2; material ambient = diffuse = the object's colour, so a point the light does not reach
has the ambient-only colour 0.2 x its colour (ambient_colour()).

Shadow method: planar projected shadows with the stencil planes. Per pass:
1. clear colour, depth and stencil; draw the ground lit, depth-tested, with the stencil test
   "always 1" and op (keep, keep, replace): stencil = 1 exactly on the visible ground pixels.
2. draw the occluder once more through the planar shadow matrix for this light position,
   M = (P . L) I - L P^T (loaded with mult_matrix onto the modelview: it flattens every vertex onto
   the ground along the ray from the light), with lighting off and
   - the depth test disabled: the flattened polygons lie IN the receiver plane, so their z equals
     the ground's up to rounding and a less/lequal test would z-fight; the model has no polygon
     offset (the VGX had none), and the stencil already confines the shadow to visible ground, so
     the depth test has nothing left to decide;
   - the stencil test "equal 1" with op (keep, keep, zero): the first shadow fragment on a ground
     pixel darkens it and clears its stencil, so a pixel is darkened at most once however many of
     the projected triangles overlap it (the occluder's own overlapping parts, or a mesh's front and
     back faces), and nothing is drawn off the receiver (where the plane extends beyond the ground);
   - shadow="ambient" (default): colour = the ground's ambient-only colour, exactly what the point
     light's absence leaves (the ground is one colour, so one colour serves); shadow="blend": a
     darkening blend, blend_func(zero, src_alpha) with alpha BLEND_DARKEN, the stored colour times
     BLEND_DARKEN; here double darkening would show, and the stencil is what prevents it.
3. draw the occluder itself, lit, depth-tested (it covers its shadow where it stands in front).
Then ACCUMULATE with the pass's weight.

Why this method: the VGX has stencil planes (the model has 8 bits, OpenGL 1.1 tests and ops), and
for a planar receiver the projected shadow is exact: the point light's hard shadow is precisely the
central projection of the occluder onto the plane, drawn with ordinary polygons at the cost of one
extra pass over the occluder, with no per-pixel depth comparison against a light's view (shadow
maps, which the VGX cannot do) and no shadow volumes (their extra front/back passes and capping are
needed only for curved or multiple receivers). Limits: the receiver must be a plane (one shadow
matrix per receiving plane, each with its own stencil pass); occluders do not shadow each other or
themselves; the light must lie on the occluder's far side from the plane (P . L > P . X > 0, else
the projection produces "anti-shadows"); shadow="ambient" assumes a single-coloured receiver.
stencil=False (for the tests only) draws the projected shadow without the stencil test.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from archsim.generators import GeneratorError, check_positive, lookup
from archsim.generators import options as O
from archsim.generators import patterns as P
from archsim.generators.antialias import accum_config, begin_view, equal_weights, with_option, write_passes
from archsim.generators.depth_of_field import concentric_disc
from archsim.core.trace import TraceWriter

LIGHT_SHAPES = ("square", "disc")
OCCLUDERS = ("square", "quads", "none")
SHADOW_MODES = ("ambient", "blend")


@dataclass(frozen=True)
class SoftShadowsOptions(O.Common):
    """The options of write_soft_shadows and `archsim generate soft-shadows`."""

    samples: int = O.passes(23, "point lights on the area light, one pass each (Figure 10: 23)")
    pattern: str = O.pattern("relaxation", "the pattern of the points on the light")
    light_size: float = O.option(1.0, "eye units", "the area light's side (square) or diameter (disc); it lies 5 "
                                 "units above the occluder, which is 4 above the ground, so the penumbra is 4/5 x "
                                 "light size wide", above=0)
    light_shape: str = O.option("square", "-", "the area light: a square (the pattern scaled to it) or a disc "
                                "(the pattern mapped onto it concentrically)", choices=LIGHT_SHAPES)
    occluder: str = O.option("square", "-", "square: one square; quads: a cross of overlapping quads (the stencil "
                             "keeps their overlapping shadows from darkening a pixel twice); none: the lit ground "
                             "alone", choices=OCCLUDERS)
    shadow: str = O.option("ambient", "-", "how a shadowed ground pixel is drawn: ambient, the ground's "
                           "ambient-only colour; blend, the stored colour darkened by a blend", choices=SHADOW_MODES)
    iterations: int | None = O.iterations("the light's pattern")
    seed: int = O.seed("seed of the light's pattern")
FRUSTUM = (-0.4, 0.4, -0.4, 0.4, 1.0, 30.0)
GROUND_Z = -10.0  # the receiver plane z = GROUND_Z
GROUND_HALF = 3.6  # the ground square's half width
GROUND_CELLS = 8
GROUND_PLANE = (0.0, 0.0, 1.0, -GROUND_Z)  # (a, b, c, d): a x + b y + c z + d = 0
OCCLUDER_Z = -6.0
OCCLUDER_HALF = 0.6
LIGHT_CENTRE = (2.0, 0.0, -1.0)
GROUND_COLOUR = (0.8, 0.8, 0.75)
OCCLUDER_COLOUR = (0.9, 0.25, 0.2)
MODEL_AMBIENT = 0.2
BLEND_DARKEN = 0.3
CLEAR_COLOUR = (0.0, 0.0, 0.0, 1.0)


# ------------------------------------------------------------------------------ geometry


def shadow_matrix(light, plane=GROUND_PLANE) -> np.ndarray:
    """The planar projected-shadow matrix M = (P . L) I - L P^T (4 x 4, acting on column vectors):
    M X is the point where the ray from the point light L (x, y, z, w) through X meets the plane P."""
    L = np.asarray(light, np.float64)
    if L.shape == (3,):
        L = np.append(L, 1.0)
    p = np.asarray(plane, np.float64)
    return float(p @ L) * np.eye(4) - np.outer(L, p)


def project_to_plane(points, light, plane=GROUND_PLANE) -> np.ndarray:
    """(n, 3) points projected from the point light onto the plane (the shadow matrix, divided by w)."""
    X = np.concatenate([np.asarray(points, np.float64), np.ones((len(points), 1))], axis=1)
    Y = X @ shadow_matrix(light, plane).T
    return Y[:, :3] / Y[:, 3:]


def penumbra_width(light_size: float) -> float:
    """Similar triangles: the penumbra of a straight occluder edge on the ground, eye units."""
    return light_size * (OCCLUDER_Z - GROUND_Z) / (LIGHT_CENTRE[2] - OCCLUDER_Z)


def ambient_colour(colour) -> tuple:
    """What the lighting gives a point the light does not reach: the model's ambient times the colour."""
    return tuple(MODEL_AMBIENT * c for c in colour)


def _quad(x0, y0, x1, y1, z):
    return [(x0, y0, z), (x1, y0, z), (x1, y1, z), (x0, y1, z)]


def _mesh(quads, colour) -> dict:
    """Quads (counter-clockwise seen from +z) as draw_elements triangles with +z normals."""
    v, idx = [], []
    for q in quads:
        base = len(v)
        v.extend(q)
        idx.extend((base, base + 1, base + 2, base, base + 2, base + 3))
    n = len(v)
    return {"vertex": np.array(v, np.float64), "normal": np.tile([0.0, 0.0, 1.0], (n, 1)),
            "color": np.tile(np.array(colour, np.float64), (n, 1)), "indices": np.array(idx, np.int32)}


def ground_mesh() -> dict:
    edges = np.linspace(-GROUND_HALF, GROUND_HALF, GROUND_CELLS + 1)
    quads = [_quad(edges[i], edges[j], edges[i + 1], edges[j + 1], GROUND_Z)
             for j in range(GROUND_CELLS) for i in range(GROUND_CELLS)]
    return _mesh(quads, GROUND_COLOUR)


def occluder_quads(occluder: str = "square") -> list:
    """The occluder's quads at z = OCCLUDER_Z (module docstring)."""
    lookup({k: None for k in OCCLUDERS}, "occluder", occluder)
    h, z = OCCLUDER_HALF, OCCLUDER_Z
    if occluder == "square":
        return [_quad(-h, -h, h, h, z)]
    if occluder == "quads":  # a cross of two bars and a centre square, overlapping one another
        return [_quad(-h, -0.25 * h, h, 0.25 * h, z), _quad(-0.25 * h, -h, 0.25 * h, h, z),
                _quad(-0.5 * h, -0.5 * h, 0.5 * h, 0.5 * h, z)]
    return []


def light_samples(samples: int, pattern: str, light_size: float, seed: int, light_shape: str,
                  pattern_options: dict | None = None) -> np.ndarray:
    """(n, 3) point-light positions on the area light, eye coordinates (module docstring)."""
    light_size = check_positive("light_size", light_size)
    lookup({k: None for k in LIGHT_SHAPES}, "light shape", light_shape)
    points = P.make(pattern, samples, seed, **(pattern_options or {}))
    flat = light_size * (points if light_shape == "square" else 0.5 * concentric_disc(points))
    cx, cy, cz = LIGHT_CENTRE
    return np.column_stack([cx + flat[:, 0], cy + flat[:, 1], np.full(len(flat), cz)])


# ------------------------------------------------------------------------------ the trace


def _draw(w: TraceWriter, mesh: dict, lit: bool) -> None:
    arrays = {"vertex": mesh["vertex"], "normal": mesh["normal"]} if lit else {"vertex": mesh["vertex"],
                                                                               "color": mesh["color"]}
    w.cmd("draw_elements", "triangles", mesh["indices"], arrays)


def _material(w: TraceWriter, colour) -> None:
    w.cmd("material", "front", "ambient_and_diffuse", [*colour, 1.0])


def _begin(w: TraceWriter, size: int) -> None:
    begin_view(w, FRUSTUM, size, "smooth")
    w.cmd("clear_color", *CLEAR_COLOUR)
    w.cmd("clear_depth", 1.0)
    w.cmd("clear_stencil", 0)
    w.cmd("light_model", "ambient", [MODEL_AMBIENT, MODEL_AMBIENT, MODEL_AMBIENT, 1.0])
    w.cmd("light", 0, "ambient", [0.0, 0.0, 0.0, 1.0])
    w.cmd("light", 0, "diffuse", [1.0, 1.0, 1.0, 1.0])
    w.cmd("light", 0, "specular", [0.0, 0.0, 0.0, 1.0])
    w.cmd("material", "front", "specular", [0.0, 0.0, 0.0, 1.0])
    w.cmd("enable", "light0")


# a glossy ground, for all_at_once's normal spread: darker than the matte one so that the highlight
# does not saturate on top of the diffuse light
GLOSS = {"colour": (0.4, 0.4, 0.375), "specular": [0.5, 0.5, 0.5, 1.0], "shininess": 128.0}


def draw_receiver(w: TraceWriter, light, ground: dict, normal=None) -> None:
    """Start a pass lit by the point light: clear, then draw the ground lit, with stencil 1 wherever it is.

    normal: None for the ground's own (+z) normals; else one normal for the whole ground and a glossy
    material (GLOSS, with a white specular light), reset to no specular after the ground."""
    w.cmd("clear", ["color", "depth", "stencil"])
    w.cmd("light", 0, "position", [float(light[0]), float(light[1]), float(light[2]), 1.0])
    w.cmd("enable", "lighting")
    w.cmd("enable", "depth_test")
    w.cmd("depth_func", "less")
    w.cmd("enable", "stencil_test")
    w.cmd("stencil_func", "always", 1, 0xFF)
    w.cmd("stencil_op", "keep", "keep", "replace")
    if normal is None:
        _material(w, GROUND_COLOUR)
        _draw(w, ground, lit=True)
        return
    _material(w, GLOSS["colour"])
    w.cmd("light", 0, "specular", [1.0, 1.0, 1.0, 1.0])
    w.cmd("material", "front", "specular", GLOSS["specular"])
    w.cmd("material", "front", "shininess", [GLOSS["shininess"]])
    w.cmd("normal", *(float(v) for v in normal))
    w.cmd("draw_elements", "triangles", ground["indices"], {"vertex": ground["vertex"]})
    w.cmd("material", "front", "specular", [0.0, 0.0, 0.0, 1.0])


def _pass(w: TraceWriter, light, ground: dict, occ: dict | None, shadow: str, stencil: bool) -> None:
    """One pass: ground (stencil 1), projected shadow (stencil equal 1, then zero), occluder."""
    # 1. the receiver, lit, marking its pixels in the stencil planes
    draw_receiver(w, light, ground)
    if occ is None:
        w.cmd("disable", "stencil_test")
        return
    # 2. the occluder flattened onto the receiver from the light: each ground pixel darkened once
    w.cmd("disable", "lighting")
    w.cmd("disable", "depth_test")  # coplanar with the ground: no z test (no polygon offset)
    if stencil:
        w.cmd("stencil_func", "equal", 1, 0xFF)
        w.cmd("stencil_op", "keep", "keep", "zero")
    else:
        w.cmd("disable", "stencil_test")
    if shadow == "blend":
        w.cmd("enable", "blend")
        w.cmd("blend_func", "zero", "src_alpha")
        colour = (0.0, 0.0, 0.0, BLEND_DARKEN)
    else:
        colour = (*ambient_colour(GROUND_COLOUR), 1.0)
    flat = {**occ, "color": np.tile(np.array(colour, np.float64), (len(occ["vertex"]), 1))}
    w.cmd("push_matrix")
    w.cmd("mult_matrix", [float(v) for v in shadow_matrix(light).T.reshape(-1)])  # column-major
    _draw(w, flat, lit=False)
    w.cmd("pop_matrix")
    if shadow == "blend":
        w.cmd("disable", "blend")
    w.cmd("disable", "stencil_test")
    # 3. the occluder itself, lit and depth-tested
    w.cmd("enable", "lighting")
    w.cmd("enable", "depth_test")
    _material(w, OCCLUDER_COLOUR)
    _draw(w, occ, lit=True)


def write_soft_shadows(path, *, stencil: bool = True, light_positions=None, pattern_options: dict | None = None,
                       **options) -> dict:
    """Write a soft-shadow trace (see the module docstring); returns the header's meta.

    options: SoftShadowsOptions by name (samples, pattern, light_size, light_shape, occluder, shadow,
    iterations, seed, size, accum), whose declarations give each one's default and range. stencil:
    False draws the projected shadow without the stencil test (to show what the test prevents).
    light_positions: explicit (n, 3) eye-space light positions instead of the pattern (n passes).
    pattern_options go to patterns.make, with iterations when it is given.
    """
    o = SoftShadowsOptions(**options)
    pattern_options = with_option(pattern_options, "iterations", o.iterations)
    if not isinstance(stencil, bool):
        raise GeneratorError(f"stencil must be true or false, got {stencil!r}")
    if light_positions is None:
        samples = o.samples
        lights = light_samples(samples, o.pattern, o.light_size, o.seed, o.light_shape, pattern_options)
    else:
        lights = np.asarray(light_positions, np.float64)
        if lights.ndim != 2 or lights.shape[1] != 3 or len(lights) < 1 or not np.all(np.isfinite(lights)):
            raise GeneratorError("light_positions must be a finite (n, 3) array with n >= 1")
        samples = len(lights)
    p = np.asarray(GROUND_PLANE)
    quads = occluder_quads(o.occluder)
    for L in lights:
        pl = float(p @ np.append(L, 1.0))
        if not all(pl > float(p @ np.append(v, 1.0)) > 0.0 for q in quads for v in q):
            raise GeneratorError(f"light position {tuple(float(c) for c in L)} must lie beyond the occluder "
                                 f"from the ground plane (P.L > P.X > 0)")
    weights, scale, rule = equal_weights(samples, accum_config(o.accum))
    ground = ground_mesh()
    occ = _mesh(quads, OCCLUDER_COLOUR) if quads else None
    meta = {"technique": "soft-shadows", "samples": samples, "pattern": o.pattern if light_positions is None else None,
            "pattern_options": pattern_options, "seed": o.seed, "size": o.size, "accum_preset": o.accum,
            "light_size": o.light_size, "light_shape": o.light_shape, "light_centre": list(LIGHT_CENTRE),
            "occluder": o.occluder, "shadow": o.shadow, "stencil": stencil,
            "light_positions": [[float(c) for c in L] for L in lights],
            "ground_plane": list(GROUND_PLANE), "occluder_z": OCCLUDER_Z, "frustum": list(FRUSTUM),
            "penumbra_width": penumbra_width(o.light_size), "weights": [float(x) for x in weights],
            "return_scale": scale, "weight_rule": rule,
            "method": "planar projected shadows, stencil equal 1 then zero (each ground pixel darkened once)"}
    desc = (f"soft shadows: {samples} point lights on a {o.light_size} {o.light_shape} light, {o.occluder} occluder, "
            f"planar projected shadows with the stencil, seed {o.seed}")
    return write_passes(path, o.size, desc, meta, lambda w: _begin(w, o.size), weights, scale,
                        lambda w, k: _pass(w, lights[k], ground, occ, o.shadow, stencil))


def summary(meta: dict) -> str:
    """What a soft-shadow trace holds, for `archsim generate`'s one line."""
    return (f"{meta['samples']} point lights on a {meta['light_size']} {meta['light_shape']} light, "
            f"{meta['occluder']} occluder, penumbra {meta['penumbra_width']:.3g} eye units")
