"""Technique options: each technique's options declared once, and everything read from the declarations.

A technique's options are one frozen dataclass (antialias.AntialiasOptions, ...) whose fields are
declared with option(): archsim.core.config.param()'s default, unit, one-line doc, choices, min and
max, plus two keys the config has no use for:
- above: an exclusive lower bound (a lens radius must be > 0, where 0 is no lens at all);
- when: (other option, value): the option is given only with that value of the other (squares only
  with scene checkerboard, iterations only with pattern relaxation).
A field whose default is None is not given unless asked for (squares, iterations, normal_spread):
leaving it out is a choice of its own, which its doc states.

From the declarations, and nothing else:
- check(): values checked for their declared type, choices, range and condition, with messages that
  name the option as the caller wrote it (samples, or --samples); every options type runs it on
  construction, so a writer's Python callers, `archsim generate` and the sweep refuse the same values;
- flag(): the command-line flag of an option (--focal-distance; a bool whose default is true is
  turned off: --no-subpixel);
- allowed() and literal(): a declaration's values and default as text, for `archsim generate --help`
  and the docs.

Options that techniques share are declared once: Common's size and accum (the same in every
technique), and the functions passes(), seed(), pattern(), iterations() and interleave(), which each technique calls
with its own default and doc where those differ (16 samples for antialias, 66 for all-at-once).
"""

from __future__ import annotations

import dataclasses
import functools
import math
import numbers
import types
import typing
from dataclasses import dataclass

from archsim.core.config import ACCUM_PRESETS, MAX_SAMPLES, did_you_mean, param, toml_value
from archsim.generators import GeneratorError
from archsim.generators.patterns import ITERATIONS, PATTERNS

MAX_PASSES = 4096  # passes of one trace: a bound on trace size, far above the paper's 66
MAX_SIZE = 1024  # the VGX framebuffer's height; the window is size x size


def option(default, unit: str, doc: str, *, choices=None, min=None, max=None, above=None, when=None):
    """A technique option: config.param()'s declaration plus `above` and `when` (module docstring)."""
    declared = param(default, unit, doc, choices=choices, min=min, max=max)
    return dataclasses.field(default=declared.default, metadata={**declared.metadata, "above": above,
                                                                  "when": when})


# ------------------------------------------------------------------------------ shared declarations


def passes(default: int, doc: str):
    """A count of passes (samples, frames, the moving window): 1 .. MAX_PASSES."""
    return option(default, "passes", doc, min=1, max=MAX_PASSES)


def seed(doc: str):
    return option(0, "-", doc, min=0)


def pattern(default: str | None, doc: str):
    """A sample pattern by name (patterns.PATTERNS)."""
    return option(default, "-", doc, choices=tuple(PATTERNS))


def iterations(of: str):
    """The relaxation's steps, given only with pattern relaxation (patterns.relaxation)."""
    return option(None, "steps", f"relaxation steps of {of}; not given: {ITERATIONS}", min=0,
                  when=("pattern", "relaxation"))


def interleave(pattern_option: str):
    """Both methods at once: the multisample pattern's passes interleaved with the machine's m samples
    per pixel (patterns.multisample's interleave), given only with that pattern."""
    return option(None, "samples", "pattern multisample on a multisample framebuffer of this many samples "
                  "(the machine's raster.samples, its built-in table): the pass offsets are the table scaled to "
                  "interleave with the framebuffer's samples, so that samples x passes distinct positions are "
                  "sampled; not given: the table itself (for a point-sampled machine)", min=2,
                  max=MAX_SAMPLES, when=(pattern_option, "multisample"))


@dataclass(frozen=True)
class Common:
    """The options of every technique."""

    size: int = option(256, "pixels", "window width and height", min=8, max=MAX_SIZE)
    accum: str = option("vgx", "-", "accumulation-buffer preset whose format the weights are chosen for: "
                        "weight 1 and return 1/N while N frames of white fit (vgx: N <= 128), else the "
                        "largest weight that fits (vgx: about 128/N) and the return scale that gives full "
                        "white back",
                        choices=tuple(ACCUM_PRESETS))

    def __post_init__(self):
        for key, value in check(type(self), vars(self)).items():
            object.__setattr__(self, key, value)


# ------------------------------------------------------------------------------ reading the declarations


@dataclass(frozen=True)
class Declaration:
    """One option of one technique: its name, type (int, float, str or bool), and whether None is a
    value (an option that is not given by default)."""

    name: str
    type: type
    optional: bool
    default: object
    unit: str
    doc: str
    choices: tuple | None
    min: object
    max: object
    above: object
    when: tuple | None


@functools.cache
def declarations(cls) -> dict[str, Declaration]:
    """Option name -> its Declaration, in declaration order (Common's first)."""
    hints = typing.get_type_hints(cls)
    out = {}
    for f in dataclasses.fields(cls):
        t = hints[f.name]
        args = typing.get_args(t) if isinstance(t, types.UnionType) else ()
        base = next(a for a in args if a is not type(None)) if args else t
        m = f.metadata
        out[f.name] = Declaration(f.name, base, type(None) in args, f.default, m["unit"], m["doc"], m["choices"],
                                  m["min"], m["max"], m["above"], m["when"])
    return out


def flag(d: Declaration) -> str:
    """The command-line flag of an option: --name with "_" written "-"; --no-name for a bool that is
    on by default."""
    name = d.name.replace("_", "-")
    return f"--no-{name}" if d.type is bool and d.default is True else f"--{name}"


def _range(d: Declaration) -> str:
    """' in 1..4096', ' >= 0', ' > 0', or ''."""
    lo, strict = (d.above, True) if d.above is not None else (d.min, False)
    if lo is not None and d.max is not None:
        return f" in {lo}..{d.max}" if not strict else f" in ({lo}, {d.max}]"
    if lo is not None:
        return f" {'>' if strict else '>='} {lo}"
    return f" <= {d.max}" if d.max is not None else ""


def check_value(d: Declaration, value, name: str | None = None):
    """value checked against the declaration, as the declared type (an int for a float option becomes
    a float); GeneratorError naming the option as `name` (default: its own name)."""
    name = name or d.name
    if value is None and d.optional:
        return None
    if d.type is bool:
        if not isinstance(value, bool):
            raise GeneratorError(f"{name} must be true or false, got {value!r}")
        return value
    if d.type is str:
        if d.choices is not None and value not in d.choices:
            hint = did_you_mean(value, d.choices) if isinstance(value, str) else ""
            raise GeneratorError(f"unknown {name} value {value!r}{hint}; known: {', '.join(sorted(d.choices))}")
        if not isinstance(value, str):
            raise GeneratorError(f"{name} must be a string, got {value!r}")
        return value
    number = isinstance(value, numbers.Real) and not isinstance(value, bool)
    if d.type is int:
        ok = number and isinstance(value, numbers.Integral)
        what = "an integer"
    else:
        ok = number and math.isfinite(value)
        what = "a finite number"
    if ok:
        lo = d.above if d.above is not None else d.min
        ok = not ((lo is not None and (value <= lo if d.above is not None else value < lo))
                  or (d.max is not None and value > d.max))
    if not ok:
        raise GeneratorError(f"{name} must be {what}{_range(d)}, got {value!r}")
    return d.type(value)


def check(cls, values: dict, spell=None) -> dict:
    """values (some or all of cls's options, by name) checked against cls's declarations: each value's
    type, choices and range, then the `when` condition of each given (not None) value, with cls's
    defaults for the options values leave out. Returns the values as their declared types.
    spell(name) is how the messages name an option (default: by its name)."""
    spell = spell or (lambda key: key)
    decl = declarations(cls)
    out = {key: check_value(decl[key], value, spell(key)) for key, value in values.items()}
    for key, value in out.items():
        when = decl[key].when
        if when is None or value is None:
            continue
        other, wanted = when
        if out.get(other, decl[other].default) != wanted:
            raise GeneratorError(f"{spell(key)} applies to {spell(other)} {wanted} only")
    return out


def literal(value) -> str:
    """A default as the docs show it: TOML's spelling without quotes, none for None."""
    return "none" if value is None else toml_value(value).strip('"')


def allowed(d: Declaration) -> str:
    """The values an option takes, as text: 'box, gaussian', '1..4096', '> 0', 'true, false', 'finite'."""
    if d.choices:
        return ", ".join(d.choices)
    if d.type is bool:
        return "true, false"
    return _range(d).strip().removeprefix("in ") or ("finite" if d.type is float else "any")
