"""`archsim generate TECHNIQUE [options] -o TRACE`: the trace generators on the command line.

archsim/tools/cli.py calls add_parser(subparsers) in build_parser and run(args) in main; run raises
GeneratorError (an ArchsimError) for bad options, which archsim's main prints as one line with exit
status 2. The Python API is antialias.write_antialias, motion.write_motion_blur,
motion.write_moving_average, depth_of_field.write_depth_of_field, soft_shadows.write_soft_shadows and
all_at_once.write_all_at_once;
every option here is one of their parameters.
"""

from __future__ import annotations

import argparse

from archsim.generators import GeneratorError, did_you_mean, lookup

TECHNIQUES = ("antialias", "motion-blur", "moving-average", "depth-of-field", "soft-shadows", "all-at-once")

# option -> techniques it applies to (a given option that does not apply is an error, not ignored)
APPLIES = {
    "scene": ("antialias",), "samples": ("antialias", "depth-of-field", "soft-shadows", "all-at-once"),
    "pattern": ("antialias", "depth-of-field", "soft-shadows"), "filter": ("antialias",),
    "sigma": ("antialias",), "radius": ("antialias",), "squares": ("antialias",), "iterations": ("antialias", "depth-of-field", "soft-shadows"),
    "frames": ("motion-blur",), "travel": ("motion-blur", "all-at-once"), "shutter": ("motion-blur",),
    "window": ("moving-average",), "steps": ("moving-average",), "speed": ("moving-average",),
    "start": ("moving-average",), "square": ("motion-blur", "moving-average"),
    "seed": ("antialias", "motion-blur", "depth-of-field", "soft-shadows", "all-at-once"),
    "aperture": ("depth-of-field", "all-at-once"), "focal_distance": ("depth-of-field", "all-at-once"),
    "lens": ("depth-of-field", "all-at-once"),
    "subpixel": ("depth-of-field",), "subpixel_pattern": ("depth-of-field", "all-at-once"),
    "lens_pattern": ("all-at-once",), "light_pattern": ("all-at-once",),
    "light_size": ("soft-shadows", "all-at-once"), "light_shape": ("soft-shadows",), "occluder": ("soft-shadows",),
    "shadow": ("soft-shadows",), "normal_spread": ("all-at-once",),
}


def add_parser(subparsers) -> argparse.ArgumentParser:
    """Add the `generate` subcommand to archsim's subparsers; returns its parser."""
    g = subparsers.add_parser(
        "generate", help="write the trace of one of the paper's techniques (antialias, motion-blur, moving-average, "
             "depth-of-field, soft-shadows, all-at-once)",
        description="Write an archsim trace (and its .npz) for one of the paper's accumulation-buffer techniques. "
                    "The trace is deterministic for its options and seed; its header's meta records the "
                    "technique, the options, the sample offsets or times and the weights used. Options that "
                    "do not apply to the chosen technique are errors. Run the result with "
                    "`archsim run configs/vgx.toml TRACE -o DIR`.",
        formatter_class=argparse.RawDescriptionHelpFormatter)
    g.add_argument("technique", nargs="?", metavar="TECHNIQUE",
                   help="antialias: a scene rendered once per sub-pixel sample (subpixmap, appendix A), each "
                        "pass accumulated with its filter weight (sections 3.3, 3.4); motion-blur: a square "
                        "moving during the shutter interval, FRAMES passes accumulated (section 4.1, Figure 7); "
                        "moving-average: section 4.1's moving box average, one displayed image per two "
                        "frames drawn; depth-of-field: squares at five depths over a checkerboard floor, "
                        "rendered once per lens sample across the aperture (genwindow, appendix B; section "
                        "4.2, Figures 8 and 9: 23 samples) and accumulated; soft-shadows: a floating occluder over a "
                        "ground plane, rendered once per point on an area light, each pass with the exact hard "
                        "shadow of that point light (planar projected shadows with the stencil planes), and "
                        "accumulated into a penumbra (section 4.3, Figure 10: 23 samples); all-at-once: a moving "
                        "occluder and squares at several depths over a ground plane, each pass with its own "
                        "sub-pixel offset, time, lens point (one genwindow matrix) and point on the area light, "
                        "each from its own pattern and seed (section 4.4, Figure 11: 66 samples)")
    g.add_argument("-o", "--out", metavar="TRACE",
                   help="(required) trace file to write (.jsonl); its arrays go to the .npz of the same name beside it")
    g.add_argument("--size", default=None, help="window width and height, pixels (all techniques; default 256)")
    g.add_argument("--accum", default=None, metavar="{vgx,paper,gl-mesa}",
                   help="accumulation-buffer preset whose format the weights are chosen for: weight 1 and "
                        "return 1/N while N frames of white fit (vgx: N <= 128), else the largest weight "
                        "that fits, 128/N for vgx, and return 1/128 (all techniques; default vgx)")
    g.add_argument("--seed", default=None,
                   help="seed of the random sample pattern or shutter jitter (antialias, motion-blur, depth-of-field, "
                        "soft-shadows; all-at-once: sub-pixel pattern seed, lens seed + 1, light seed + 2; "
                        "default 0)")
    a = g.add_argument_group("antialias")
    a.add_argument("--scene", default=None, metavar="{checkerboard,polygons}",
                   help="checkerboard: Figure 6's infinite perspective checkerboard; polygons: Figures 2 and "
                        "3's overlapping polygons with slivers (default checkerboard)")
    a.add_argument("--samples", default=None,
                   help="passes (samples per pixel) (default 16); depth-of-field: lens samples (default 23); "
                        "soft-shadows: light samples (default 23); all-at-once: passes (default 66)")
    a.add_argument("--pattern", default=None, metavar="{regular,relaxation,jittered,random,gaussian}",
                   help="sub-pixel sample pattern: regular grid, relaxation (Figure 4), jittered (stratified), "
                        "uniform random, gaussian-distributed (default jittered; gaussian for --filter "
                        "importance); depth-of-field: the lens pattern (default relaxation, Figure 8); soft-shadows: the "
                        "pattern of points on the light (default relaxation)")
    a.add_argument("--filter", default=None, metavar="{box,gaussian,importance,convolution}",
                   help="box: equal weights (section 3.3); gaussian: even samples over the filter's support "
                        "weighted by the Gaussian (section 3.4, first way); importance: Gaussian-distributed "
                        "samples weighted equally (second way); convolution: each pass added through a 3x3 "
                        "kernel computed from its sub-pixel offset (third way, accum_convolve) (default box)")
    a.add_argument("--sigma", default=None, help="the Gaussian's sigma, pixels (default 0.5)")
    a.add_argument("--radius", default=None,
                   help="the Gaussian's support radius, pixels: samples spread over 2 x radius (default 1.5)")
    a.add_argument("--squares", default=None,
                   help="checkerboard: squares from the viewer to the far edge (default 128: the far edge "
                        "about a pixel below the horizon at 256 pixels)")
    a.add_argument("--iterations", default=None, help="relaxation pattern: relaxation steps (antialias, depth-of-field, soft-shadows; default 400)")
    m = g.add_argument_group("motion-blur")
    m.add_argument("--frames", default=None, help="passes accumulated over the shutter (default 23, Figure 7)")
    m.add_argument("--travel", default=None,
                   help="distance the square moves while the shutter is open, window widths; 0: static (default 0.25); "
                        "all-at-once: the occluder's travel, window widths at its depth (default 0.2)")
    m.add_argument("--shutter", default=None, metavar="{regular,jittered}",
                   help="pass times: evenly spaced, or one random time in each of FRAMES equal slices (default regular)")
    v = g.add_argument_group("moving-average")
    v.add_argument("--window", default=None, help="N, frames in the moving box average (default 8)")
    v.add_argument("--steps", default=None,
                   help="K, advances of the window after the first N frames; K + 1 images are displayed (default 4)")
    v.add_argument("--speed", default=None, help="window widths the square moves per frame (default 0.02)")
    v.add_argument("--start", default=None, help="x of the square in frame 0, window widths (default -0.25)")
    d = g.add_argument_group("depth-of-field")
    d.add_argument("--aperture", default=None,
                   help="lens radius (disc) or half width (square), eye units; the scene's nearest square "
                        "(distance 2) blurs over 2 x aperture x (1/2 - 1/focal) x size/2 pixels (default 0.15); all-at-once: "
                        "0 allowed (no lens), default 0.1")
    d.add_argument("--focal-distance", dest="focal_distance", default=None,
                   help="eye distance of the plane in focus; the squares stand at 2, 3, 5, 8, 13 (default 5); "
                        "all-at-once: objects at 4, 6 (the moving occluder), 8.5 and the ground at 10 (default 6)")
    d.add_argument("--lens", default=None, metavar="{disc,square}",
                   help="aperture shape: disc (the pattern mapped onto it concentrically) or square (default disc)")
    d.add_argument("--subpixel-pattern", dest="subpixel_pattern", default=None,
                   metavar="{regular,relaxation,jittered,random,gaussian}",
                   help="pattern of each pass's sub-pixel offset, drawn with seed + 1 (default jittered); all-at-once: "
                        "drawn with seed (default relaxation)")
    d.add_argument("--no-subpixel", dest="subpixel", action="store_const", const="false", default=None,
                   help="no sub-pixel jitter: every pass at the pixel centre (default: jittered)")
    s = g.add_argument_group("soft-shadows")
    s.add_argument("--light-size", dest="light_size", default=None,
                   help="the area light's side (square) or diameter (disc), eye units; it lies 5 units above "
                        "the occluder, which is 4 above the ground, so the penumbra is 4/5 x light size wide "
                        "(default 1); all-at-once: the square light's side, 0 allowed (a point light), default 1")
    s.add_argument("--light-shape", dest="light_shape", default=None, metavar="{square,disc}",
                   help="the area light: a square (the pattern scaled to it) or a disc (the pattern mapped onto "
                        "it concentrically) (default square)")
    s.add_argument("--occluder", default=None, metavar="{square,quads,none}",
                   help="square: one square; quads: a cross of overlapping quads (the stencil keeps their "
                        "overlapping shadows from darkening a pixel twice); none: the lit ground alone "
                        "(default square)")
    s.add_argument("--shadow", default=None, metavar="{ambient,blend}",
                   help="how a shadowed ground pixel is drawn: ambient: the ground's ambient-only colour; "
                        "blend: the stored colour darkened by a blend (default ambient)")
    x = g.add_argument_group("all-at-once")
    x.add_argument("--lens-pattern", dest="lens_pattern", default=None,
                   metavar="{regular,relaxation,jittered,random,gaussian}",
                   help="pattern of the lens points, drawn with seed + 1 and put in an order of its own "
                        "(default relaxation)")
    x.add_argument("--light-pattern", dest="light_pattern", default=None,
                   metavar="{regular,relaxation,jittered,random,gaussian}",
                   help="pattern of the points on the area light, drawn with seed + 2 and put in an order of its "
                        "own (default relaxation)")
    x.add_argument("--normal-spread", dest="normal_spread", default=None,
                   help="anisotropic reflection (section 5): a glossy ground whose normal is tilted about the y "
                        "axis by a different angle in each pass, spread over this many degrees, so the "
                        "accumulated highlight streaks along x (default: off)")
    g.add_argument("--square", default=None,
                   help="motion-blur, moving-average: the moving square's size, window widths (default 0.25)")
    return g


# option -> how its string is read
_INTS = ("size", "seed", "samples", "squares", "iterations", "frames", "window", "steps")
_FLOATS = ("sigma", "radius", "travel", "speed", "start", "square", "aperture", "focal_distance", "light_size",
           "normal_spread")
_CHOICES = {"scene": ("checkerboard", "polygons"), "pattern": ("regular", "relaxation", "jittered", "random", "gaussian"),
            "filter": ("box", "gaussian", "importance", "convolution"), "shutter": ("regular", "jittered"),
            "accum": ("vgx", "paper", "gl-mesa"), "lens": ("disc", "square"),
            "subpixel_pattern": ("regular", "relaxation", "jittered", "random", "gaussian"),
            "lens_pattern": ("regular", "relaxation", "jittered", "random", "gaussian"),
            "light_pattern": ("regular", "relaxation", "jittered", "random", "gaussian"),
            "light_shape": ("square", "disc"), "occluder": ("square", "quads", "none"),
            "shadow": ("ambient", "blend")}


def _flag(key: str) -> str:
    """The command-line spelling of an option key."""
    return "--no-subpixel" if key == "subpixel" else "--" + key.replace("_", "-")


def option_value(key: str, text: str):
    opt = _flag(key)
    if key == "subpixel":
        return text == "true"
    if key in _INTS:
        try:
            return int(text)
        except ValueError:
            raise GeneratorError(f"generate: {opt} must be an integer, got {text!r}") from None
    if key in _FLOATS:
        try:
            return float(text)
        except ValueError:
            raise GeneratorError(f"generate: {opt} must be a number, got {text!r}") from None
    if key in _CHOICES:
        lookup({c: None for c in _CHOICES[key]}, f"{opt} value", text)
    return text


def _given(args) -> dict:
    keys = (*APPLIES, "size", "accum")
    return {k: option_value(k, getattr(args, k)) for k in keys if getattr(args, k, None) is not None}


def run(args, unknown=()) -> dict:
    """Write the trace that args (from add_parser's parser) ask for; returns its meta. Prints nothing.

    unknown: arguments the parser did not recognise (parse_known_args), refused here as one line.
    Every mistake is a GeneratorError with a one-line message.
    """
    technique = args.technique
    if technique is None:
        raise GeneratorError(f"generate: give a TECHNIQUE: {', '.join(TECHNIQUES)}")
    lookup({t: None for t in TECHNIQUES}, "technique", technique)
    if unknown:
        known = sorted(_flag(k) for k in (*APPLIES, "size", "accum", "out"))
        first = str(unknown[0])
        hint = did_you_mean(first, known) if first.startswith("--") else ""
        raise GeneratorError(f"generate {technique}: unrecognized argument{'s' if len(unknown) > 1 else ''} "
                             f"{' '.join(map(str, unknown))}{hint}")
    if not args.out:
        raise GeneratorError(f"generate {technique}: give the trace to write with -o TRACE")
    given = _given(args)
    wrong = [k for k in given if k in APPLIES and technique not in APPLIES[k]]
    if wrong:
        owners = sorted({t for k in wrong for t in APPLIES[k]})
        raise GeneratorError(f"generate {technique}: {', '.join(_flag(k) for k in wrong)} "
                             f"{'does' if len(wrong) == 1 else 'do'} not apply (only to {', '.join(owners)})")
    common = {k: given[k] for k in ("size", "accum") if k in given}
    if technique == "antialias":
        from archsim.generators.antialias import write_antialias

        kw = {k: given[k] for k in ("scene", "samples", "pattern", "filter", "sigma", "radius", "seed") if k in given}
        if "squares" in given:
            if given.get("scene", "checkerboard") != "checkerboard":
                raise GeneratorError("generate antialias: --squares applies to --scene checkerboard only")
            kw["scene_options"] = {"squares": given["squares"]}
        if "iterations" in given:
            if given.get("pattern") != "relaxation":
                raise GeneratorError("generate antialias: --iterations applies to --pattern relaxation only")
            kw["pattern_options"] = {"iterations": given["iterations"]}
        return write_antialias(args.out, **kw, **common)
    if technique == "depth-of-field":
        from archsim.generators.depth_of_field import write_depth_of_field

        kw = {k: given[k] for k in ("samples", "pattern", "aperture", "focal_distance", "lens", "subpixel",
                                    "subpixel_pattern", "seed") if k in given}
        if "iterations" in given:
            if given.get("pattern", "relaxation") != "relaxation":
                raise GeneratorError("generate depth-of-field: --iterations applies to --pattern relaxation only")
            kw["pattern_options"] = {"iterations": given["iterations"]}
        return write_depth_of_field(args.out, **kw, **common)
    if technique == "soft-shadows":
        from archsim.generators.soft_shadows import write_soft_shadows

        kw = {k: given[k] for k in ("samples", "pattern", "light_size", "light_shape", "occluder", "shadow",
                                    "seed") if k in given}
        if "iterations" in given:
            if given.get("pattern", "relaxation") != "relaxation":
                raise GeneratorError("generate soft-shadows: --iterations applies to --pattern relaxation only")
            kw["pattern_options"] = {"iterations": given["iterations"]}
        return write_soft_shadows(args.out, **kw, **common)
    if technique == "all-at-once":
        from archsim.generators.all_at_once import write_all_at_once

        kw = {k: given[k] for k in ("samples", "seed", "travel", "aperture", "focal_distance", "light_size", "lens",
                                    "subpixel_pattern", "lens_pattern", "light_pattern") if k in given}
        return write_all_at_once(args.out, **kw, **common)
    if technique == "motion-blur":
        from archsim.generators.motion import write_motion_blur

        kw = {k: given[k] for k in ("frames", "travel", "square", "shutter", "seed") if k in given}
        return write_motion_blur(args.out, **kw, **common)
    from archsim.generators.motion import write_moving_average

    kw = {k: given[k] for k in ("window", "steps", "speed", "start", "square") if k in given}
    return write_moving_average(args.out, **kw, **common)


def summary(meta: dict, out) -> str:
    """One line saying what was written."""
    t = meta["technique"]
    if t == "antialias":
        what = f"{meta['scene']}, {meta['samples']} {meta['pattern']} samples, {meta['filter']} filter"
    elif t == "depth-of-field":
        what = (f"{meta['samples']} {meta['pattern']} lens samples, aperture {meta['aperture']}, "
                f"focal distance {meta['focal_distance']}")
    elif t == "soft-shadows":
        what = (f"{meta['samples']} point lights on a {meta['light_size']} {meta['light_shape']} light, "
                f"{meta['occluder']} occluder, penumbra {meta['penumbra_width']:.3g} eye units")
    elif t == "all-at-once":
        what = (f"{meta['samples']} passes, each with its own sub-pixel offset, time (travel {meta['travel']}), "
                f"lens point (aperture {meta['aperture']}, focal distance {meta['focal_distance']}) and light "
                f"point (light {meta['light_size']})")
    elif t == "motion-blur":
        what = f"{meta['frames']} passes, travel {meta['travel']}"
    else:
        what = f"window {meta['window']}, {meta['steps']} steps, {meta['displayed']} images"
    return f"wrote {out} ({t}: {what}; {meta['weight_rule']})"
