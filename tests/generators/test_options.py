"""Technique options: one declaration per option, read alike by `archsim generate`, the sweep and the docs.

The properties: every declared option of every technique round-trips through the command line and
through the sweep file's validator to the same value of the declared type; a value outside the
declared range is refused by both, naming the option; conditions (squares only with scene
checkerboard) hold wherever the options are checked; help and docs show each declaration's default.
"""

import argparse
import math
import tomllib

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from archsim.analysis.sweep import SweepError, _check_option
from archsim.core.config import toml_value
from archsim.generators import GeneratorError
from archsim.generators import cli as GC
from archsim.generators import options as O
from archsim.generators.techniques import TECHNIQUES, all_options, reference_markdown

PARSER = argparse.ArgumentParser(prog="archsim")
GC.add_parser(PARSER.add_subparsers(dest="command"))
DECLARED = [(t.name, key) for t in TECHNIQUES.values() for key in t.declarations()]
BOUNDED = [(name, key) for name, key in DECLARED
           if (d := TECHNIQUES[name].declarations()[key]).type in (int, float)
           and (d.min is not None or d.max is not None or d.above is not None)]


def cli(technique: str, *flags: str) -> dict:
    """The options `archsim generate` reads from these flags (checked; nothing written)."""
    args, unknown = PARSER.parse_known_args(["generate", technique, "-o", "x.jsonl", *flags])
    t, values = GC.options_of(args, unknown)
    assert t.name == technique
    return values


def sweep(technique: str, key: str, value):
    """The value a sweep file's `key = value` becomes, written as TOML and read back."""
    return _check_option(technique, key, tomllib.loads(f"v = {toml_value(value)}")["v"], f"s.toml:3: options.{key}")


def condition(d: O.Declaration) -> list[str]:
    """The flags that give an option's `when` (--scene checkerboard for --squares)."""
    return [f"--{d.when[0].replace('_', '-')}", str(d.when[1])] if d.when else []


def valid(d: O.Declaration):
    if d.choices:
        return st.sampled_from(d.choices)
    if d.type is bool:
        return st.just(not d.default)  # the command line's switch turns the default over
    lo = d.above if d.above is not None else d.min
    if d.type is int:
        lo = -10**6 if lo is None else lo + (d.above is not None)
        return st.integers(lo, d.max if d.max is not None else lo + 10**6)
    return st.floats(-1e6 if lo is None else lo, d.max if d.max is not None else 1e6,
                     exclude_min=d.above is not None, allow_nan=False, allow_infinity=False)


def outside(d: O.Declaration):
    """A value of the option's type just outside its declared range, on either side."""
    sides = []
    if d.above is not None:
        sides.append(st.just(d.type(d.above)))
    elif d.min is not None:
        sides.append(st.integers(d.min - 100, d.min - 1) if d.type is int else
                     st.floats(d.min - 100, d.min, exclude_max=True))
    if d.max is not None:
        sides.append(st.integers(d.max + 1, d.max + 100) if d.type is int else
                     st.floats(d.max, d.max + 100, exclude_min=True))
    return st.one_of(sides)


@st.composite
def option_and_value(draw, among, values):
    """(technique, option, its declaration, a value drawn from values(declaration)), one of among."""
    name, key = draw(st.sampled_from(among))
    d = TECHNIQUES[name].declarations()[key]
    return name, key, d, draw(values(d))


@settings(max_examples=300, deadline=None)
@given(option_and_value(DECLARED, valid))
def test_every_option_round_trips_through_the_command_line_and_the_sweep(case):
    name, key, d, value = case
    flags = [O.flag(d)] if d.type is bool else [f"{O.flag(d)}={toml_value(value).strip(chr(34))}"]
    read = cli(name, *flags, *condition(d))[key]
    swept = sweep(name, key, value)
    assert read == swept == value and type(read) is type(swept) is d.type, (name, key, value, read, swept)


@settings(max_examples=200, deadline=None)
@given(option_and_value(BOUNDED, outside))
def test_a_value_outside_the_declared_range_is_refused_by_both_naming_the_option(case):
    name, key, d, value = case
    with pytest.raises(GeneratorError) as e:
        cli(name, f"{O.flag(d)}={value!r}", *condition(d))
    message = str(e.value)
    assert message.startswith(f"generate {name}: {O.flag(d)} must be ") and "\n" not in message, message
    with pytest.raises(SweepError) as e:
        sweep(name, key, value)
    message = str(e.value)
    assert message.startswith(f"s.toml:3: options.{key}: {key} must be ") and "\n" not in message, message
    with pytest.raises(GeneratorError, match=f"^{key} must be "):  # and by the options type itself
        TECHNIQUES[name].options(**{key: value})


@pytest.mark.parametrize("technique,given,flags,message", [
    ("antialias", {"scene": "polygons", "squares": 4}, ["--scene", "polygons", "--squares", "4"],
     "{squares} applies to {scene} checkerboard only"),
    ("antialias", {"iterations": 4}, ["--iterations", "4"], "{iterations} applies to {pattern} relaxation only"),
    ("depth-of-field", {"pattern": "jittered", "iterations": 4}, ["--pattern", "jittered", "--iterations", "4"],
     "{iterations} applies to {pattern} relaxation only"),
    ("soft-shadows", {"pattern": "random", "iterations": 4}, ["--pattern", "random", "--iterations", "4"],
     "{iterations} applies to {pattern} relaxation only"),
])
def test_conditions_are_refused_by_the_registry_and_the_command_line(technique, given, flags, message, tmp_path):
    names = {k: k for k in ("squares", "scene", "iterations", "pattern")}
    t = TECHNIQUES[technique]
    with pytest.raises(GeneratorError, match=f"^{message.format(**names)}$"):
        t.write_checked(tmp_path / "t.jsonl", given)  # how the sweep writes a point
    assert not list(tmp_path.iterdir())
    with pytest.raises(GeneratorError, match=f"^generate {technique}: "
                       + message.format(**{k: f"--{k}" for k in names}) + "$"):
        cli(technique, *flags)
    d = t.declarations()["squares" if "squares" in given else "iterations"]
    met = {**given, d.when[0]: d.when[1]}
    assert O.check(t.options, met) == met  # the condition met: accepted


def test_one_flag_has_one_type_and_every_technique_its_own_default():
    for key, entries in all_options().items():
        assert len({(d.type, O.flag(d)) for _, d in entries}) == 1, key
    samples = {t.name: d.default for t, d in all_options()["samples"]}
    assert samples == {"antialias": 16, "depth-of-field": 23, "soft-shadows": 23, "all-at-once": 66, "environment": 24,
                       "texture-antialias": 16}
    patterns = {t.name: d.default for t, d in all_options()["pattern"]}
    assert patterns == {"antialias": None, "depth-of-field": "relaxation", "soft-shadows": "relaxation",
                        "texture-antialias": "jittered"}
    # Common's options are the same declaration in every technique
    for key in O.declarations(O.Common):
        assert len({d for _, d in all_options()[key]}) == 1 and len(all_options()[key]) == len(TECHNIQUES)


def test_help_and_docs_show_every_declared_default_and_doc():
    docs = reference_markdown()
    for key, entries in all_options().items():
        text = GC._help(entries)
        for t, d in entries:
            assert d.doc.replace("%", "%%") in text and f"`{O.flag(d)}`" in docs, (t.name, key)
            if d.default is not None and d.type is not bool:
                assert f"default {O.literal(d.default)}" in text, (t.name, key, text)
                assert f"| `{O.literal(d.default)}` |" in docs, (t.name, key)


def test_the_options_types_are_frozen_and_check_what_python_gives_them():
    o = TECHNIQUES["all-at-once"].options(travel=1, seed=3)
    assert o.travel == 1.0 and type(o.travel) is float and o.seed == 3  # an int for a float option
    with pytest.raises(AttributeError):
        o.seed = 4
    for bad, match in (({"samples": True}, "samples must be an integer in 1..4096, got True"),
                       ({"travel": "far"}, "travel must be a finite number, got 'far'"),
                       ({"travel": math.inf}, "travel must be a finite number, got inf"),
                       ({"lens": "hexagon"}, "unknown lens value 'hexagon'; known: disc, square"),
                       ({"normal_spread": 91.0}, r"normal_spread must be a finite number in 0\.\.90, got 91\.0")):
        with pytest.raises(GeneratorError, match=f"^{match}$"):
            TECHNIQUES["all-at-once"].options(**bad)
    assert TECHNIQUES["all-at-once"].options(normal_spread=None).normal_spread is None  # not given: off
