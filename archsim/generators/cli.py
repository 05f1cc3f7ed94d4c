"""`archsim generate TECHNIQUE [options] -o TRACE`: the trace generators on the command line.

archsim/tools/cli.py calls add_parser(subparsers) in build_parser and run(args) in main; run raises
GeneratorError (an ArchsimError) for bad options, which archsim's main prints as one line with exit
status 2. Every flag, its help and how its text is read come from the technique registry
(archsim/generators/techniques.py) and the options declared there: one flag per option name, for
every technique that has it (--samples is antialias's passes and all-at-once's, each with its own
default). Flags are read as text (argparse keeps them all, default None: not given) and checked here,
so that every mistake is one line: an option the technique does not have, a value that is not of
the declared type, outside its choices or range, or given without the option it goes with.
"""

from __future__ import annotations

import argparse

from archsim.generators import GeneratorError, did_you_mean, lookup
from archsim.generators import options as O
from archsim.generators.techniques import TECHNIQUES, all_options, owners

EVERY = "options of every technique"


def _help(entries) -> str:
    """An option's help: its declaration's text; where several techniques have it, each text prefixed
    by the techniques that declare it so (unless every technique does)."""
    texts: dict[str, list[str]] = {}
    for t, d in entries:
        texts.setdefault(_describe(d, t.declarations()), []).append(t.name)
    if len(entries) == 1 or (len(texts) == 1 and len(entries) == len(TECHNIQUES)):
        return next(iter(texts))
    return " | ".join(f"{', '.join(names)}: {text}" for text, names in texts.items())


def _describe(d: O.Declaration, mine: dict[str, O.Declaration]) -> str:
    """The doc, then unit, range, condition and default in brackets (no default for an option that is
    not given by default: its doc says what leaving it out does). mine: the technique's declarations."""
    parts = [] if d.unit == "-" else [d.unit]
    if not d.choices and d.type in (int, float) and O.allowed(d) not in ("any", "finite"):
        parts.append(O.allowed(d))
    if d.when:
        parts.append(f"only with {O.flag(mine[d.when[0]])} {d.when[1]}")
    if d.default is not None and d.type is not bool:
        parts.append(f"default {O.literal(d.default)}")
    return (d.doc + (f" [{'; '.join(parts)}]" if parts else "")).replace("%", "%%")


def add_parser(subparsers) -> argparse.ArgumentParser:
    """Add the `generate` subcommand to archsim's subparsers; returns its parser."""
    g = subparsers.add_parser(
        "generate", help=f"write the trace of one of the paper's techniques ({', '.join(TECHNIQUES)})",
        description="Write an archsim trace (and its .npz) for one of the paper's accumulation-buffer techniques. "
                    "The trace is deterministic for its options and seed; its header's meta records the "
                    "technique, the options, the sample offsets or times and the weights used. Options that "
                    "do not apply to the chosen technique are errors. Run the result with "
                    "`archsim run configs/vgx.toml TRACE -o DIR`. traces/README.md lists every technique's "
                    "options.",
        formatter_class=argparse.RawDescriptionHelpFormatter)
    g.add_argument("technique", nargs="?", metavar="TECHNIQUE",
                   help="; ".join(f"{t.name}: {t.about}" for t in TECHNIQUES.values()))
    g.add_argument("-o", "--out", metavar="TRACE",
                   help="(required) trace file to write (.jsonl); its arrays go to the .npz of the same name beside it")
    groups = {}
    for key, entries in all_options().items():
        group = EVERY if len(entries) == len(TECHNIQUES) else entries[0][0].name
        if group not in groups:
            groups[group] = g.add_argument_group(group)
        d = entries[0][1]
        if d.type is bool:  # a switch: the flag turns the default over
            groups[group].add_argument(O.flag(d), dest=key, action="store_const", const=not d.default, default=None,
                                       help=_help(entries))
        else:
            choices = {e.choices for _, e in entries}
            metavar = "{" + ",".join(d.choices) + "}" if d.choices and len(choices) == 1 else None
            groups[group].add_argument(O.flag(d), dest=key, default=None, metavar=metavar, help=_help(entries))
    return g


def _value(d: O.Declaration, technique: str, text):
    """A flag's text as the declared type (a switch's value is already a bool)."""
    if not isinstance(text, str) or d.type is str:
        return text
    try:
        return d.type(text)
    except ValueError:
        what = "an integer" if d.type is int else "a number"
        raise GeneratorError(f"generate {technique}: {O.flag(d)} must be {what}, got {text!r}") from None


def run(args, unknown=()) -> dict:
    """Write the trace that args (from add_parser's parser) ask for; returns its meta. Prints nothing.

    unknown: arguments the parser did not recognise (parse_known_args), refused here as one line.
    Every mistake is a GeneratorError with a one-line message.
    """
    t, values = options_of(args, unknown)
    return t.write(args.out, **values)


def options_of(args, unknown=()):
    """(the technique, its options given: name -> value as declared) that args ask for, every option
    checked; GeneratorError (one line) for any mistake, or if -o is missing."""
    technique = args.technique
    if technique is None:
        raise GeneratorError(f"generate: give a TECHNIQUE: {', '.join(TECHNIQUES)}")
    t = lookup(TECHNIQUES, "technique", technique)
    everything = all_options()
    if unknown:
        known = sorted([O.flag(e[0][1]) for e in everything.values()] + ["--out"])
        first = str(unknown[0])
        hint = did_you_mean(first, known) if first.startswith("--") else ""
        raise GeneratorError(f"generate {technique}: unrecognized argument{'s' if len(unknown) > 1 else ''} "
                             f"{' '.join(map(str, unknown))}{hint}")
    if not args.out:
        raise GeneratorError(f"generate {technique}: give the trace to write with -o TRACE")
    given = {k: getattr(args, k) for k in everything if getattr(args, k, None) is not None}
    mine = t.declarations()
    wrong = [k for k in given if k not in mine]
    if wrong:
        others = sorted({name for k in wrong for name in owners(k)})
        raise GeneratorError(f"generate {technique}: {', '.join(O.flag(everything[k][0][1]) for k in wrong)} "
                             f"{'does' if len(wrong) == 1 else 'do'} not apply (only to {', '.join(others)})")
    typed = {k: _value(mine[k], technique, text) for k, text in given.items()}
    try:
        return t, O.check(t.options, typed, spell=lambda k: O.flag(mine[k]))
    except GeneratorError as e:
        raise GeneratorError(f"generate {technique}: {e}") from None


def summary(meta: dict, out) -> str:
    """One line saying what was written."""
    t = TECHNIQUES[meta["technique"]]
    return f"wrote {out} ({t.name}: {t.summary(meta)}; {meta['weight_rule']})"
