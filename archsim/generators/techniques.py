"""The paper's techniques, one registry: name -> options type, writer, what it is, what a trace holds.

`archsim generate` (archsim/generators/cli.py) builds its flags, help and value parsing from it; the
sweep (archsim/analysis/sweep.py) checks a sweep file's options against it and writes each point's
trace through it; `archsim docs` writes traces/README.md's reference of every technique's options
from it. A technique's options are declared once, in its options type (archsim/generators/options.py
says how); nothing here restates one.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

from archsim.generators import all_at_once, antialias, depth_of_field, environment, motion, soft_shadows, texture_antialias
from archsim.generators import options as O


@dataclass(frozen=True)
class Technique:
    name: str
    options: type  # the frozen options dataclass
    write: Callable[..., dict]  # write(path, **options) -> the trace header's meta
    about: str  # what the technique is, one line (help and docs)
    summary: Callable[[dict], str]  # the trace's meta -> what it holds, one line

    def declarations(self) -> dict[str, O.Declaration]:
        return O.declarations(self.options)

    def write_checked(self, path, values: dict) -> dict:
        """Write the trace of these options (by name, some or all) after checking them together (a
        writer whose scene is its own parameter sees a condition on it only so); returns its meta."""
        return self.write(path, **O.check(self.options, values))


TECHNIQUES: dict[str, Technique] = {t.name: t for t in (
    Technique("antialias", antialias.AntialiasOptions, antialias.write_antialias,
              "a scene rendered once per sub-pixel sample (subpixmap, appendix A), each pass accumulated with its "
              "filter weight (sections 3.3, 3.4)", antialias.summary),
    Technique("motion-blur", motion.MotionBlurOptions, motion.write_motion_blur,
              "a square moving during the shutter interval, one pass per time accumulated (section 4.1, Figure 7)",
              motion.blur_summary),
    Technique("moving-average", motion.MovingAverageOptions, motion.write_moving_average,
              "section 4.1's moving box average: one displayed image per two frames drawn", motion.average_summary),
    Technique("depth-of-field", depth_of_field.DepthOfFieldOptions, depth_of_field.write_depth_of_field,
              "squares at five depths over a checkerboard floor, rendered once per lens sample across the aperture "
              "(genwindow, appendix B) and accumulated (section 4.2, Figures 8 and 9)", depth_of_field.summary),
    Technique("soft-shadows", soft_shadows.SoftShadowsOptions, soft_shadows.write_soft_shadows,
              "a floating occluder over a ground plane, rendered once per point on an area light, each pass with "
              "the exact hard shadow of that point (planar projected shadows with the stencil planes), "
              "accumulated into a penumbra (section 4.3, Figure 10)", soft_shadows.summary),
    Technique("all-at-once", all_at_once.AllAtOnceOptions, all_at_once.write_all_at_once,
              "a moving occluder and squares at several depths over a ground plane, each pass with its own "
              "sub-pixel offset, time, lens point (one genwindow matrix) and point on the area light, each from "
              "its own pattern and seed (section 4.4, Figure 11)", all_at_once.summary),
    Technique("environment", environment.EnvironmentOptions, environment.write_environment,
              "two environment-mapped mirrored spheres (sphere-map texgen) over a mipmapped checker floor, the near "
              "one moving, each pass with its own time, lens point (genwindow) and sub-pixel offset (Figure 12: "
              "24 passes)", environment.summary),
    Technique("texture-antialias", texture_antialias.TextureAntialiasOptions, texture_antialias.write_texture_antialias,
              "a checker-textured floor receding to the horizon, its texture antialiased by mipmapping (one pass, "
              "linear_mipmap_linear) or by supersampling a nearest-sampled texture (passes at sub-pixel offsets, "
              "accumulated)", texture_antialias.summary),
)}


def owners(key: str) -> list[str]:
    """The techniques that have the option, in registry order."""
    return [t.name for t in TECHNIQUES.values() if key in t.declarations()]


def all_options() -> dict[str, list[tuple[Technique, O.Declaration]]]:
    """Option name -> (technique, its declaration) for every technique that has it; options in the order
    they are first declared (Common's, then each technique's in registry order)."""
    out: dict[str, list] = {}
    for t in TECHNIQUES.values():
        for key, d in t.declarations().items():
            out.setdefault(key, []).append((t, d))
    return out


def reference_markdown() -> str:
    """traces/README.md's section on every technique's options (archsim docs writes it)."""
    out = ["## Techniques (`archsim generate`, `archsim sweep`)", "",
           "Generated from the options declared in `archsim/generators/` (`archsim/generators/techniques.py`",
           "is the registry). `archsim generate TECHNIQUE --flag VALUE -o TRACE` gives an option on the command",
           "line; a sweep file gives it by name as a TOML value (`focal_distance = 3.0`, `subpixel = false`).",
           "An option that does not apply to the technique is an error; a value outside `allowed` is refused",
           "by both, naming the option. An option with no default is not given unless asked for (its meaning",
           "says what leaving it out does); one with `only with` is given only with that value of the other.",
           "", "### Options of every technique", ""]
    common = O.declarations(O.Common)
    out += _table(common.values())
    for t in TECHNIQUES.values():
        out += [f"### {t.name}", "", t.about[0].upper() + t.about[1:] + ".", ""]
        out += _table(d for key, d in t.declarations().items() if key not in common)
    return "\n".join(out)


def _table(declarations) -> list[str]:
    out = ["| option | flag | type | unit | default | allowed | only with | meaning |",
           "|---|---|---|---|---|---|---|---|"]
    for d in declarations:
        default = "" if d.default is None else f"`{O.literal(d.default)}`"
        when = f"`{d.when[0]} = {d.when[1]}`" if d.when else ""
        out.append(f"| `{d.name}` | `{O.flag(d)}` | {d.type.__name__} | {d.unit} | {default} | {O.allowed(d)} | "
                   f"{when} | {d.doc} |")
    return out + [""]
