"""`archsim sweep SWEEP.toml -o DIR`: run a grid of (machine config, technique options) points.

Every point is one machine config (with its overrides) running one generated trace; its results go in
DIR/points/<key>/, where key is a hash of everything the point's results depend on, so a sweep that
is interrupted, extended or re-run computes only the points it has not finished. The points run on
local processes (concurrent.futures) or, with --scheduler ADDRESS, on a Dask distributed cluster;
either way the worker (run_point) is pure, it takes the point and returns its files, and this
process writes them, so remote workers need no shared disk. archsim (and its dependencies) must be
installed on the cluster's workers.

The sweep file
==============

A TOML file:

    name = "aa-tiny"                  # optional (default: the file's name); shown in sweep.json, reports
    description = "..."               # optional
    configs = ["../vgx.toml"]         # machine configs, paths relative to this file (at least one)
    technique = "antialias"           # an `archsim generate` technique: antialias, motion-blur,
                                      # moving-average, depth-of-field, soft-shadows, all-at-once;
                                      # or, instead of a technique, traces of your own:
    # trace = "../../traces/lit-mesh.jsonl"   # one trace (path relative to this file), or a grid:
    # [grid]                                  # trace = ["a.jsonl", "b.jsonl"] (with no other option)

    [overrides]                       # optional: config keys -> lists of values, crossed, as --set
    "accum.bits" = [16, 24]           # (accum.bits = [...] or an [overrides.accum] table work too)

    [options]                         # optional: generator options that every point uses
    scene = "polygons"
    size = 32

    [grid]                            # optional: generator options -> lists of values, crossed
    samples = [1, 4, 16, 64]

    [[parts]]                         # optional: sub-grids that are not crossed with each other;
    filter = ["box", "gaussian"]      # the points are the union over the parts of
    pattern = ["jittered", "relaxation"]  # configs x overrides x [grid] x the part's own grid
    [[parts]]                         # (filter importance draws its samples from the Gaussian:
    filter = ["importance"]           # its part gives no pattern, so the generator uses gaussian)

    [[exclude]]                       # optional: drop every point that matches all keys given; a
    pattern = "relaxation"            # value or a list of values (any of them); keys are generator
    samples = [1]                     # options, "section.key" overrides, or config (as in configs)

Generator options are the technique's options by name (traces/README.md lists every technique's, with
their types, defaults and allowed values; `archsim generate TECHNIQUE --help` gives them as flags:
focal_distance is --focal-distance, subpixel = false is --no-subpixel), as TOML values of the option's
type. A key may be in one of [options], [grid] and the parts only.

A sweep of traces (trace = "path", or trace = [...] in [grid]) crosses each trace (an `archsim import`
of a capture, a generated or hand-written trace: any trace `archsim run` takes) with the configs and
overrides; it has no generator options and no parts, and [[exclude]] entries may name a trace. Each
trace (and its .npz) is read and checked before anything runs, and its point is keyed by the sha256
of the files' contents, so renaming or moving a trace keeps its points and editing it makes new ones.

Checked before anything runs (one line naming file:line and the dotted key, exit status 2): the
file's structure and value types; every config file, every override on its own and every
combination of overrides with every config (loaded as `archsim run --set` would); the technique;
every option's name (it must apply to the technique) and every value (its type, choices and range,
as the technique declares them); duplicate values and duplicate points; exclude entries that match no
point. What only the generator itself can refuse (a combination of options, such as filter
"importance" with a pattern other than gaussian, or squares without scene "checkerboard") is found
when that point runs: the point fails, its error goes to DIR/points/<key>/error.txt, the other
points go on, and the sweep exits non-zero naming the failed points. Give such combinations their
own [[parts]] or drop them with [[exclude]].

The results folder
==================

DIR/sweep.json (written first, on every run): the sweep's name, description, file and spec, and
every point: {"key", "config", "overrides", "technique", "options"}, in sweep order (for a trace:
technique "trace", options {"trace": path as written} and "trace_sha256").
DIR/points/<key>/: frame-NNNN.png, stats.json (as `archsim run` writes it), config.resolved.toml
(the machine as run), and result.json, written last: {"key", "point": {"config", "overrides",
"technique", "options"}, "trace": {"description", "meta"}, "frames": [names], "timing":
<the timing totals>, "totals": <the work totals>, "error": <evaluate(point, frames)>}. Each file is
written atomically; a point folder without result.json is unfinished and is redone, and a point
whose result.json holds its key is never recomputed. A point that failed has error.txt instead.

The key (point_key) is the first 16 hex digits of the sha256 of the canonical JSON of the resolved
config TOML (after the overrides: editing a config file changes the keys of its points, editing
only its comments does not), the overrides, the technique, the options (a trace's: the sha256 of its
contents) and archsim's version.
"""

from __future__ import annotations

import hashlib
import itertools
import json
import os
import re
import sys
import tomllib
import traceback
import time
from dataclasses import dataclass, field
from pathlib import Path

from archsim import __version__
from archsim.core.config import did_you_mean, toml_value
from archsim.core.errors import ArchsimError, OutputError, read_user_file

SWEEP_FORMAT = "archsim-sweep"
SWEEP_VERSION = 1
KEY_DIGITS = 16
_TOP_KEYS = ("name", "description", "configs", "technique", "trace", "overrides", "options", "grid", "parts",
             "exclude")
TRACE = "trace"  # the technique of a sweep over given traces (trace = "path", or [grid] trace = [...])


class SweepError(ArchsimError):
    """A sweep file is wrong, or the sweep cannot run; the message names file:line and the key."""


def help_text() -> str:
    """The sweep file and results folder sections of this docstring (archsim sweep --help)."""
    doc = __doc__ or ""
    return doc[doc.index("The sweep file"):].rstrip() + "\n"


# ------------------------------------------------------------------------------------------- points


@dataclass(frozen=True)
class Point:
    """One point of a sweep: everything run_point needs, with no reference to any file."""

    key: str
    config: str  # the config's path as written in the sweep file
    config_toml: str  # the config fully resolved after the overrides (to_toml): the machine as run
    overrides: tuple[str, ...]  # "section.key=value", as --set, in the sweep file's order
    technique: str  # a technique of the registry, or TRACE
    options: dict  # generator option -> value, as `archsim generate` reads it; {"trace": path} for TRACE
    trace_files: tuple = ()  # TRACE: the trace's files, (name, bytes): the .jsonl first, then its .npz
    trace_sha256: str = ""  # TRACE: the hash of those files' contents, which keys the point

    def spec(self) -> dict:
        """What result.json and sweep.json record of the point."""
        return {"config": self.config, "overrides": list(self.overrides), "technique": self.technique,
                "options": dict(self.options), **({"trace_sha256": self.trace_sha256} if self.trace_files else {})}


def point_key(config_toml: str, overrides, technique: str, options: dict, version: str = __version__) -> str:
    """The point's folder name: a hash of the canonical JSON of everything its results depend on."""
    doc = {"archsim": version, "config": config_toml, "overrides": sorted(overrides), "technique": technique,
           "options": options}
    text = json.dumps(doc, sort_keys=True, separators=(",", ":"), ensure_ascii=True, allow_nan=False)
    return hashlib.sha256(text.encode("utf-8")).hexdigest()[:KEY_DIGITS]


@dataclass
class Sweep:
    path: Path
    name: str
    description: str
    technique: str
    spec: dict
    points: list[Point]

    def to_json(self) -> str:
        doc = {"format": SWEEP_FORMAT, "version": SWEEP_VERSION, "archsim": __version__, "name": self.name,
               "description": self.description, "file": str(self.path), "technique": self.technique,
               "spec": self.spec, "points": [{"key": p.key, **p.spec()} for p in self.points]}
        return json.dumps(doc, indent=1, default=_json_default) + "\n"


def evaluate(point: Point, frames_rgba: list) -> dict | None:
    """result.json's "error": the last displayed frame against its technique's ground truth
    (reference.reference_of: the antialias technique's exact or 64x64-sampled float64 image through
    the filter its weights estimate; the other techniques' integrals over time, lens and light,
    archsim.analysis.integrals), as metrics.errors gives it, with the reference's method, sample
    count and key (and error_bound, the integral's own rms error); None for a point with no
    reference (a given trace, or a motion of no extent) or that displayed nothing.

    run_point calls it once per point, in the worker, with the displayed frames (RGBA uint8 arrays,
    row 0 at the bottom, as the machine produced them). References are computed once per process."""
    from archsim.analysis.metrics import errors
    from archsim.analysis.reference import reference_of

    ref = reference_of(point.technique, point.options)
    if ref is None or not frames_rgba:
        return None
    about = {"method": ref.method, "samples": ref.samples, "key": ref.key}
    if getattr(ref, "error_bound", None) is not None:
        about["error_bound"] = ref.error_bound  # integrals: the reference's own rms error, 8-bit levels
    return {**errors(frames_rgba[-1], ref), "reference": about}


# ------------------------------------------------------------------------------------- the sweep file


_ARRAY_TABLE = re.compile(r"^\s*\[\[\s*([^\[\]#]+?)\s*\]\]\s*(#.*)?$")
_TABLE = re.compile(r"^\s*\[\s*([^\[\]#]+?)\s*\]\s*(#.*)?$")
_BARE_OR_QUOTED = r"""(?:"[^"]*"|'[^']*'|[A-Za-z0-9_-]+)"""
_KEY_LINE = re.compile(rf"^\s*({_BARE_OR_QUOTED}(?:\s*\.\s*{_BARE_OR_QUOTED})*)\s*=")
_PART = re.compile(r"""\s*("[^"]*"|'[^']*'|[A-Za-z0-9_-]+)\s*""")


def _dotted(text: str) -> str:
    """A TOML key (bare, quoted or dotted) as one dotted string: "accum.bits" and accum.bits alike."""
    return ".".join(m.group(1).strip("\"'") for m in _PART.finditer(text) if m.group(1))


def _locate(text: str, shown: str) -> dict[str, str]:
    """Dotted key -> 'file:line' for the sweep file ([table]s, [[array]]s as name[i], key lines)."""
    out: dict[str, str] = {}
    counts: dict[str, int] = {}
    prefix = ""
    for n, line in enumerate(text.splitlines(), 1):
        m = _ARRAY_TABLE.match(line)
        if m:
            name = _dotted(m.group(1))
            i = counts[name] = counts.get(name, -1) + 1
            prefix = f"{name}[{i}]"
            out.setdefault(name, f"{shown}:{n}")
            out[prefix] = f"{shown}:{n}"
            continue
        m = _TABLE.match(line)
        if m:
            prefix = _dotted(m.group(1))
            out.setdefault(prefix, f"{shown}:{n}")
            continue
        m = _KEY_LINE.match(line)
        if m:
            key = _dotted(m.group(1))
            out.setdefault(f"{prefix}.{key}" if prefix else key, f"{shown}:{n}")
    return out


class _Where:
    def __init__(self, shown: str, locations: dict[str, str]):
        self.shown, self.locations = shown, locations

    def __call__(self, dotted: str) -> str:
        """'file:line: dotted' for the key, or for the nearest enclosing key that has a line."""
        probe = dotted
        while probe:
            if probe in self.locations:
                return f"{self.locations[probe]}: {dotted}"
            shorter = re.sub(r"(\[\d+\]|\.[^.\[\]]*)$", "", probe)
            probe = shorter if shorter != probe else ""
        return f"{self.shown}: {dotted}"


def _display(path: Path) -> str:
    try:
        return str(path.resolve().relative_to(Path.cwd()))
    except ValueError:
        return str(path)


def _describe(value) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, str):
        return json.dumps(value)
    if isinstance(value, list):
        return "a list"
    if isinstance(value, dict):
        return "a table"
    if isinstance(value, (int, float)):
        return repr(value)
    return f"a {type(value).__name__}"


def _is_scalar(value) -> bool:
    return isinstance(value, (str, int, float, bool))


def _same(a, b) -> bool:
    return json.dumps(a, sort_keys=True) == json.dumps(b, sort_keys=True)


def _toml_literal(value) -> str:
    return toml_value(value)


def _check_option(technique: str, key: str, value, where: str):
    """One generator option value checked against the technique's declaration of it (type, choices,
    range: archsim/generators/options.py) and returned as the declared type; SweepError if wrong."""
    from archsim.generators import GeneratorError
    from archsim.generators.options import check_value
    from archsim.generators.techniques import TECHNIQUES, owners

    if technique == TRACE:
        if key != "trace":
            raise SweepError(f"{where}: a sweep of traces has no generator options; '{key}' applies to a technique")
        if not isinstance(value, str) or not value:
            raise SweepError(f"{where}: expected the path of a trace (a string), got {_describe(value)}")
        return value
    mine = TECHNIQUES[technique].declarations()
    if key not in mine:
        others = owners(key)
        if not others:
            raise SweepError(f"{where}: unknown generator option '{key}'{did_you_mean(key, mine)}; "
                             f"the options of {technique}: {', '.join(sorted(mine))}")
        raise SweepError(f"{where}: option '{key}' does not apply to {technique} (only to {', '.join(others)})")
    if not _is_scalar(value):
        raise SweepError(f"{where}: expected a string, number or boolean, got {_describe(value)}")
    if isinstance(value, str) and mine[key].type in (int, float):
        raise SweepError(f"{where}: expected a number, not the string {_describe(value)}")
    try:
        return check_value(mine[key], value)
    except GeneratorError as e:
        raise SweepError(f"{where}: {e}") from None


def _read(path: Path) -> tuple[dict, str]:
    shown = _display(path)
    text = read_user_file(path, shown, "sweep", SweepError)
    try:
        return tomllib.loads(text), text
    except tomllib.TOMLDecodeError as e:
        from archsim.core.config import _toml_error

        raise SweepError(str(_toml_error(e, shown, text))) from None


def _list_of_values(value, where, what: str = "a non-empty list of values") -> list:
    if not isinstance(value, list) or not value:
        raise SweepError(f"{where}: expected {what}, got {_describe(value)}")
    for v in value:
        if not _is_scalar(v):
            raise SweepError(f"{where}: expected {what} (strings, numbers or booleans), got {_describe(v)} in it")
    return value


def _table(data: dict, key: str, where: _Where) -> dict:
    value = data.get(key, {})
    if not isinstance(value, dict):
        raise SweepError(f"{where(key)}: expected a [{key}] table, got {_describe(value)}")
    return value


def _array_of_tables(data: dict, key: str, where: _Where) -> list[dict]:
    value = data.get(key, [])
    if not isinstance(value, list) or not all(isinstance(v, dict) for v in value):
        raise SweepError(f"{where(key)}: expected tables ([[{key}]] or {key} = [{{...}}, ...]), "
                         f"got {_describe(value)}")
    return value


def _grid(technique: str, table: dict, name: str, where: _Where) -> dict[str, list]:
    """A table of option -> list of values, every value checked and converted, no duplicates."""
    out = {}
    for key, values in table.items():
        dotted = f"{name}.{key}"
        _list_of_values(values, where(dotted), "a non-empty list of values (a fixed option goes in [options])")
        converted = []
        for i, v in enumerate(values):
            c = _check_option(technique, key, v, where(dotted) + f"[{i}]")
            if any(_same(c, d) for d in converted):
                raise SweepError(f"{where(dotted)}: the value {_describe(v)} is listed twice")
            converted.append(c)
        out[key] = converted
    return out


def _flatten_overrides(table: dict, where: _Where) -> dict[str, list]:
    out = {}
    for key, value in table.items():
        if isinstance(value, dict):
            for sub, v in value.items():
                if isinstance(v, dict):
                    raise SweepError(f"{where(f'overrides.{key}.{sub}')}: expected a list of values for the "
                                     f"config key {key}.{sub}, got a table")
                out[f"{key}.{sub}"] = v
        else:
            out[key] = value
    for dotted, values in out.items():
        w = where(f"overrides.{dotted}")
        if dotted.count(".") != 1 or not all(dotted.split(".")):
            raise SweepError(f"{w}: expected a config key \"section.key\", e.g. \"accum.bits\" = [16, 24]")
        _list_of_values(values, w, "a non-empty list of values, one per point, e.g. [16, 24]")
        for i, v in enumerate(values):
            if any(_same(v, u) for u in values[:i]):
                raise SweepError(f"{w}: the value {_describe(v)} is listed twice")
    return out


def load_sweep(path: str | Path) -> Sweep:
    """Read and check a sweep file and expand its points; SweepError (one line) if anything is wrong."""
    path = Path(path)
    data, text = _read(path)
    shown = _display(path)
    where = _Where(shown, _locate(text, shown))
    name, description, configs, technique = _header(data, path, shown, where)
    if technique == TRACE and "trace" in data:
        data = {**data, "options": {**_table(data, "options", where), "trace": data["trace"]}}
    fixed, grid, parts = _option_tables(data, technique, where)
    if technique == TRACE and len(parts) > 1:
        raise SweepError(f"{where('parts')}: a sweep of traces has no parts; list the traces in [grid] trace")
    traces = _load_traces(path, fixed, grid, where) if technique == TRACE else {}
    overrides = _flatten_overrides(_table(data, "overrides", where), where)

    def product(table: dict) -> list[dict]:
        keys = list(table)
        return [dict(zip(keys, combo)) for combo in itertools.product(*(table[k] for k in keys))]

    candidates = []  # every candidate point, in sweep order: (config, overrides {key: value}, options, part index)
    for config in configs:
        for ov in product(overrides):
            for index, part in enumerate(parts):
                for values in product({**grid, **part}):
                    candidates.append((config, ov, {**fixed, **values}, index))
    option_keys = set(fixed) | set(grid) | {k for p in parts for k in p}
    excludes = _excludes(data, technique, list(overrides), option_keys, where)
    kept = _apply_excludes(candidates, excludes, shown, where)
    points = _points(kept, path, configs, overrides, technique, where, traces)
    return Sweep(path, name, description, technique, data, points)


def _header(data: dict, path: Path, shown: str, where: _Where) -> tuple[str, str, list[str], str]:
    """The sweep's top-level keys checked: its name, description, configs and technique."""
    from archsim.generators import GeneratorError, lookup
    from archsim.generators.techniques import TECHNIQUES

    for key in data:
        if key not in _TOP_KEYS:
            raise SweepError(f"{where(key)}: unknown key{did_you_mean(key, _TOP_KEYS)}; "
                             f"expected {', '.join(_TOP_KEYS)}")
    name = data.get("name", path.stem)
    description = data.get("description", "")
    for key, value in (("name", name), ("description", description)):
        if not isinstance(value, str):
            raise SweepError(f"{where(key)}: expected a string, got {_describe(value)}")
    if "configs" not in data:
        raise SweepError(f"{shown}: configs: missing; expected configs = [\"path/to/config.toml\", ...] "
                         f"(paths relative to the sweep file)")
    configs = data["configs"]
    if (not isinstance(configs, list) or not configs or not all(isinstance(c, str) and c for c in configs)):
        raise SweepError(f"{where('configs')}: expected a non-empty list of config paths (strings), "
                         f"got {_describe(configs)}")
    for i, c in enumerate(configs):
        if c in configs[:i]:
            raise SweepError(f"{where('configs')}: the config {c!r} is listed twice")
    if "technique" in data and ("trace" in data or "trace" in _table(data, "grid", where)):
        raise SweepError(f"{where('technique')}: give either a technique (generated traces) or trace (given "
                         f"traces), not both")
    if "trace" in data or "trace" in _table(data, "grid", where):
        return name, description, configs, TRACE
    if "technique" not in data:
        raise SweepError(f"{shown}: technique: missing; expected one of {', '.join(TECHNIQUES)}, or "
                         f"trace = \"path\" (or a [grid] of traces)")
    technique = data["technique"]
    if not isinstance(technique, str):
        raise SweepError(f"{where('technique')}: expected one of {', '.join(TECHNIQUES)}, "
                         f"got {_describe(technique)}")
    try:
        lookup({t: None for t in TECHNIQUES}, "technique", technique)
    except GeneratorError as e:
        raise SweepError(f"{where('technique')}: {e}") from None
    return name, description, configs, technique


def _option_tables(data: dict, technique: str, where: _Where) -> tuple[dict, dict, list[dict]]:
    """The generator options: fixed ([options]), crossed ([grid]) and the parts ([[parts]]), each
    option in one place only."""
    fixed = {k: _check_option(technique, k, v, where(f"options.{k}"))
             for k, v in _table(data, "options", where).items()}
    grid = _grid(technique, _table(data, "grid", where), "grid", where)
    for key in grid:
        if key in fixed:
            raise SweepError(f"{where(f'grid.{key}')}: '{key}' is also in [options]; give it in one place")
    parts = []
    for i, part in enumerate(_array_of_tables(data, "parts", where)):
        if not part:
            raise SweepError(f"{where(f'parts[{i}]')}: an empty part; give it options -> lists of values")
        p = _grid(technique, part, f"parts[{i}]", where)
        for key in p:
            if key in fixed or key in grid:
                other = "[options]" if key in fixed else "[grid]"
                raise SweepError(f"{where(f'parts[{i}].{key}')}: '{key}' is also in {other}; "
                                 f"give it in one place")
        parts.append(p)
    return fixed, grid, parts or [{}]


def _excludes(data: dict, technique: str, override_keys: list[str], option_keys: set, where: _Where) -> list:
    """The [[exclude]] entries checked: (index, {key: values}) with option values converted."""
    excludes = []
    for i, entry in enumerate(_array_of_tables(data, "exclude", where)):
        if not entry:
            raise SweepError(f"{where(f'exclude[{i}]')}: an empty exclude entry would drop every point")
        flat = {}
        for key, value in entry.items():
            if isinstance(value, dict):  # "accum.bits" written as a dotted key
                for sub, v in value.items():
                    flat[f"{key}.{sub}"] = v
            else:
                flat[key] = value
        checked = {}
        for key, value in flat.items():
            w = where(f"exclude[{i}].{key}")
            values = value if isinstance(value, list) else [value]
            _list_of_values(values, w, "a value or a non-empty list of values")
            if key == "config" or key in override_keys:
                checked[key] = values
            elif key in option_keys:
                checked[key] = [_check_option(technique, key, v, w) for v in values]
            else:
                known = ["config", *override_keys, *sorted(option_keys)]
                raise SweepError(f"{w}: '{key}' is not a key of this sweep{did_you_mean(key, known)}; "
                                 f"expected one of {', '.join(known)}")
        excludes.append((i, checked))
    return excludes


def _apply_excludes(candidates: list, excludes: list, shown: str, where: _Where) -> list:
    """The candidates no exclude entry matches; every entry must match some point."""
    def matches(candidate, key, values) -> bool:
        config, ov, options, _ = candidate
        if key == "config":
            value = config
        elif key in ov:
            value = ov[key]
        elif key in options:
            value = options[key]
        else:  # a point without the option (another part) never matches it
            return False
        return any(_same(value, v) for v in values)

    kept = []
    used = set()
    for cand in candidates:
        hit = [i for i, rule in excludes if all(matches(cand, k, vs) for k, vs in rule.items())]
        used.update(hit)
        if not hit:
            kept.append(cand)
    for i, _ in excludes:
        if i not in used:
            raise SweepError(f"{where(f'exclude[{i}]')}: matches no point of the sweep")
    if not kept:
        raise SweepError(f"{shown}: the sweep has no points (every point is excluded)")
    return kept


def _load_traces(path: Path, fixed: dict, grid: dict, where: _Where) -> dict[str, tuple[tuple, str]]:
    """Each trace of a sweep of traces, read and checked now: path as written -> (its files, the sha256
    of their contents)."""
    from archsim.core.errors import TraceError
    from archsim.core.trace import read_trace

    written = [fixed["trace"]] if "trace" in fixed else grid["trace"]
    dotted = "trace" if "trace" in fixed else "grid.trace"
    out = {}
    for i, rel in enumerate(written):
        file = path.parent / rel
        try:
            trace = read_trace(file)
            names = [file.name] + ([trace.arrays_file] if trace.arrays_file else [])
            files = tuple((n, (file.parent / n).read_bytes()) for n in names)
        except (TraceError, OSError) as e:
            at = where(dotted) + (f"[{i}]" if dotted == "grid.trace" else "")
            raise SweepError(f"{at} ({rel}): {e}") from None
        digest = hashlib.sha256()
        for n, data in files:
            digest.update(n.rsplit(".", 1)[-1].encode() + b"\0" + data)
        out[rel] = (files, digest.hexdigest())
    return out


def _points(kept: list, path: Path, configs: list[str], overrides: dict, technique: str,
            where: _Where, traces: dict) -> list[Point]:
    """The points: the configs checked each on its own, each override on its own, then every
    combination in use resolved; two candidates that are the same point are an error."""
    from archsim.core.config import load_config, to_toml
    from archsim.core.errors import ConfigError

    paths = {}
    for i, config in enumerate(configs):
        p = path.parent / config
        try:
            load_config(p)
        except ConfigError as e:
            raise SweepError(f"{where('configs')}[{i}] ({config}): {e}") from None
        paths[config] = p
    for key, values in overrides.items():
        for v in values:
            try:
                load_config(paths[configs[0]], [f"{key}={_toml_literal(v)}"])
            except ConfigError as e:
                raise SweepError(f"{where(f'overrides.{key}')}: {e}") from None
    resolved: dict[tuple, str] = {}
    points: list[Point] = []
    seen: dict[str, tuple[Point, int]] = {}
    for config, ov, options, index in kept:
        sets = tuple(f"{k}={_toml_literal(v)}" for k, v in ov.items())
        if (config, sets) not in resolved:
            try:
                resolved[config, sets] = to_toml(load_config(paths[config], sets))
            except ConfigError as e:
                raise SweepError(f"{where('overrides')}: config {config} with "
                                 f"{' '.join('--set ' + s for s in sets)}: {e}") from None
        files, sha = traces.get(options.get("trace"), ((), "")) if technique == TRACE else ((), "")
        key = point_key(resolved[config, sets], sets, technique, {"trace_sha256": sha} if sha else options)
        point = Point(key, config, resolved[config, sets], sets, technique, options, files, sha)
        if key in seen:
            first, first_index = seen[key]
            if first.config != config:
                at, why = where("configs"), f"configs {first.config!r} and {config!r} resolve to the same machine"
            else:
                at, why = where(f"parts[{index}]"), f"both parts[{first_index}] and parts[{index}] give it"
            raise SweepError(f"{at}: the point {json.dumps(point.spec(), sort_keys=True)} appears twice ({why})")
        seen[key] = (point, index)
        points.append(point)
    return points


# ------------------------------------------------------------------------------------------ worker


def _generate(technique: str, options: dict, out: Path) -> dict:
    """Write the technique's trace with these options through the registry; returns its meta."""
    from archsim.generators.techniques import TECHNIQUES

    return TECHNIQUES[technique].write_checked(out, options)


def run_point(point: Point) -> dict:
    """Generate the point's trace in a temporary folder, run the machine, and return the results.

    Pure: reads and writes nothing outside its temporary folder. Returns {"key", "files": [(name,
    bytes), ...], "result": dict} with the files in the order they are to be written (result.json
    goes last, by the caller), or {"key", "error": text} if the generator, the config or the trace
    refused the point (first line: the one-line message).
    """
    import tempfile

    with tempfile.TemporaryDirectory(prefix="archsim-point-") as tmp:
        tmp = Path(tmp)
        try:
            return _run_point_in(point, tmp)
        except ArchsimError as e:
            return {"key": point.key, "error": str(e).replace(str(tmp) + os.sep, "") + "\n"}
        except Exception as e:  # a bug in archsim: keep the sweep going, keep the traceback
            return {"key": point.key, "error": f"internal error: {type(e).__name__}: {e}\n\n"
                                               + traceback.format_exc()}


def _run_point_in(point: Point, tmp: Path) -> dict:
    from archsim.core.config import load_config
    from archsim.machine import Machine
    from archsim.core.outputs import write_png
    from archsim.core.stats import to_text
    from archsim.core.trace import read_trace

    if point.trace_files:
        for name, data in point.trace_files:
            (tmp / name).write_bytes(data)
        trace_path = tmp / point.trace_files[0][0]
    else:
        trace_path = tmp / "trace.jsonl"
        _generate(point.technique, point.options, trace_path)
    (tmp / "config.toml").write_text(point.config_toml, encoding="utf-8")
    cfg = load_config(tmp / "config.toml")
    trace = read_trace(trace_path)
    machine = Machine(cfg, trace)
    names, frames = [], []
    shots = tmp / "frames"
    shots.mkdir()

    def on_frame(index, rgba):
        name = f"frame-{index:04d}.png"
        write_png(shots / name, rgba)
        names.append(name)
        frames.append(rgba.copy())

    stats = machine.run(on_frame)
    for frame, name in zip(stats.frames, names):
        frame["image"] = name
    run_info = {"archsim": __version__, "config": point.config, "overrides": list(point.overrides),
                "machine": cfg.machine.name,
                "trace": point.options["trace"] if point.trace_files else
                f"{point.technique} (generated for sweep point {point.key})",
                "window": list(trace.window), "commands": len(trace.commands), "sweep_point": point.key}
    header = (f"archsim {__version__}: resolved config of {point.config}"
              + "".join(f"\n--set {o}" for o in point.overrides))
    files = [(name, (shots / name).read_bytes()) for name in names]
    files.append(("config.resolved.toml", (f"# {header.replace(chr(10), chr(10) + '# ')}\n"
                                           + point.config_toml).encode("utf-8")))
    files.append(("stats.txt", to_text(stats.document(run_info)).encode("utf-8")))
    files.append(("stats.json", stats.to_json(run_info).encode("utf-8")))
    result = {"key": point.key, "point": point.spec(),
              "trace": {"description": trace.description, "meta": trace.meta},
              "frames": names, "timing": stats.timing_totals, "totals": stats.totals(),
              "error": evaluate(point, frames)}
    return {"key": point.key, "files": files, "result": result}


# ----------------------------------------------------------------------------------- the results


def _json_default(o):
    if hasattr(o, "item") and callable(o.item):  # numpy scalars
        return o.item()
    if hasattr(o, "tolist"):
        return o.tolist()
    raise TypeError(f"{type(o).__name__} is not JSON serialisable")


def point_folder(out: Path, key: str) -> Path:
    return Path(out) / "points" / key


def is_finished(out: Path, key: str) -> bool:
    """The point's result.json is there and holds its key (so it is never recomputed)."""
    try:
        return json.loads((point_folder(out, key) / "result.json").read_text(encoding="utf-8")).get("key") == key
    except (OSError, ValueError, AttributeError):
        return False


def write_point(out: Path, outcome: dict) -> None:
    """Write what run_point returned into DIR/points/<key>/: every file atomically, result.json last."""
    from archsim.core.outputs import atomic_write, write_text

    folder = point_folder(out, outcome["key"])
    try:
        folder.mkdir(parents=True, exist_ok=True)
        if "error" in outcome:
            write_text(folder / "error.txt", outcome["error"])
            return
        (folder / "error.txt").unlink(missing_ok=True)
        for name, data in outcome["files"]:
            atomic_write(folder / name, lambda f, data=data: f.write(data))
        write_text(folder / "result.json", json.dumps(outcome["result"], indent=1, default=_json_default) + "\n")
    except OSError as e:
        raise OutputError(f"{folder}: cannot write the point's results: {e.strerror or e}") from None


def _prepare(out: Path, sweep: Sweep) -> None:
    from archsim.core.outputs import write_text

    from archsim.core.outputs import check_destination

    check_destination(out, "sweep.json", "archsim sweep")
    try:
        (out / "points").mkdir(parents=True, exist_ok=True)
        write_text(out / "sweep.json", sweep.to_json())
    except OSError as e:
        raise OutputError(f"{out}: cannot write the sweep folder: {e.strerror or e}") from None


# --------------------------------------------------------------------------------------- execution


@dataclass
class SweepSummary:
    name: str
    out: Path
    total: int
    done_before: int
    computed: int = 0
    failed: list[tuple[str, str]] = field(default_factory=list)  # (key, first line of its error)
    interrupted: bool = False

    @property
    def done(self) -> int:
        return self.done_before + self.computed

    def line(self) -> str:
        return (f"sweep {self.name}: {self.done} of {self.total} points done in {self.out} "
                f"({self.computed} computed now, {self.done_before} already done"
                + (f", {len(self.failed)} failed" if self.failed else "") + ")")

    def failure_line(self) -> str:
        keys = ", ".join(k for k, _ in self.failed)
        return (f"sweep {self.name}: {len(self.failed)} of {self.total} points failed: {keys} "
                f"(first: {self.failed[0][1]}); see {self.out}/points/<key>/error.txt")


class SweepInterrupted(KeyboardInterrupt):
    def __init__(self, summary: SweepSummary):
        super().__init__(summary.line())
        self.summary = summary


def _failure(point: Point, exc: BaseException) -> dict:
    return {"key": point.key, "error": f"the worker failed: {type(exc).__name__}: {exc}\n"}


def _process_context():
    """The processes' start method: not fork, which is unsafe once this process has used OpenMP
    threads (numba, BLAS) and aborts the child; forkserver where there is one (started once, then
    cheap), else spawn. Either way the worker must be importable by name (run_point is)."""
    import multiprocessing

    method = "forkserver" if "forkserver" in multiprocessing.get_all_start_methods() else "spawn"
    ctx = multiprocessing.get_context(method)
    if method == "forkserver":
        ctx.set_forkserver_preload(["archsim.analysis.sweep"])
    return ctx


def _watch_parent(parent: int, stop) -> None:
    """Call stop() when process `parent` (the sweep) has exited, even by SIGKILL: a worker's own
    parent is the forkserver, and its queues never see end-of-file (the worker holds both ends), so
    without this a worker would wait for work forever. Linux: a pidfd that becomes readable when
    the process exits; elsewhere: polled once a second."""
    import select

    try:
        fd = os.pidfd_open(parent)
    except (AttributeError, OSError):
        fd = None
    while True:
        if fd is not None:
            select.select([fd], [], [])
            break
        try:
            os.kill(parent, 0)
        except ProcessLookupError:
            break
        except PermissionError:
            pass
        time.sleep(1.0)
    stop()


def _init_process(parent: int | None = None) -> None:
    """In each local process: Ctrl-C (sent to the whole process group) is the parent's to handle;
    it stops the processes with SIGTERM, on which a process runs its exit finalizers (numba's
    threading layer registers a semaphore with multiprocessing's resource tracker, which would
    otherwise warn of it as leaked) and exits. When the parent (the sweep) dies, the process exits
    too (_watch_parent)."""
    import signal
    import threading

    def stop(signum, frame):
        try:
            from multiprocessing import util

            util._exit_function()
        finally:
            os._exit(128 + signum)

    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, stop)
    if parent is not None:
        threading.Thread(target=_watch_parent, args=(parent, lambda: os._exit(128 + signal.SIGTERM)),
                         daemon=True, name="archsim-parent-watch").start()
    from archsim.core import jit

    jit.show_compile_progress(False)  # the sweep's own bar is on the terminal; the compile notice stays


def _run_local(pending: list[Point], workers: int, worker, on_done) -> None:
    from concurrent.futures import ProcessPoolExecutor, as_completed

    executor = ProcessPoolExecutor(max_workers=min(workers, len(pending)), mp_context=_process_context(),
                                   initializer=_init_process, initargs=(os.getpid(),))
    try:
        # The first point runs alone: on an empty numba cache it compiles the kernels that the points
        # share, which the other processes then load from the cache rather than all compiling them at
        # once (on 2 cores the tiny sweep took 259 s so); with the cache warm it costs one point's time.
        for batch in (pending[:1], pending[1:]):
            futures = {executor.submit(worker, p): p for p in batch}
            for f in as_completed(futures):
                point = futures.pop(f)
                try:
                    outcome = f.result()
                except KeyboardInterrupt:
                    raise
                except BaseException as e:  # the worker process died, or the worker raised
                    outcome = _failure(point, e)
                on_done(point, outcome)
    except BaseException:
        # Stop the points still running (their results would be dropped anyway) before shutdown,
        # which forgets the processes; without this the interpreter's exit waits for every point
        # already handed to a process. _processes is private, hence the care.
        for proc in list((getattr(executor, "_processes", None) or {}).values()):
            proc.terminate()
        executor.shutdown(wait=True, cancel_futures=True)  # quick once the processes are gone
        raise
    executor.shutdown()


SCHEDULER_TIMEOUT = 5.0  # seconds to wait for a Dask scheduler to answer (Dask's own default is 30)


def _dask_client(address: str, timeout: float = SCHEDULER_TIMEOUT):
    """A dask.distributed Client of the scheduler at address; SweepError if there is none within
    timeout seconds."""
    try:
        from dask.distributed import Client
    except ImportError:
        raise SweepError("--scheduler: running on a Dask cluster needs dask.distributed "
                         "(pip install 'dask[distributed]'); without --scheduler the sweep runs locally") from None
    try:
        return Client(address, timeout=timeout)
    except (OSError, TimeoutError, ValueError, TypeError) as e:
        why = str(e).splitlines()[0] if str(e) else type(e).__name__
        raise SweepError(f"--scheduler {address}: cannot connect to the Dask scheduler within {timeout:g} s "
                         f"(--scheduler-timeout): {why}") from None


def _run_dask(pending: list[Point], client, worker, on_done) -> None:
    from dask.distributed import as_completed

    futures = []
    try:
        futures = [client.submit(worker, p, key=f"archsim-sweep-point-{p.key}", pure=False) for p in pending]
        by_key = {f.key: p for f, p in zip(futures, pending)}
        for f in as_completed(futures):
            point = by_key[f.key]
            try:
                outcome = f.result()
            except KeyboardInterrupt:
                raise
            except BaseException as e:  # the worker raised, or died
                outcome = _failure(point, e)
            on_done(point, outcome)
            f.release()
    except BaseException:
        try:
            client.cancel(futures)
        except Exception:
            pass
        raise


def run_sweep(sweep: Sweep | str | Path, out: str | Path, *, scheduler: str | None = None,
              workers: int | None = None, progress: bool = True, worker=None,
              scheduler_timeout: float = SCHEDULER_TIMEOUT) -> SweepSummary:
    """Run every unfinished point of the sweep into out; returns what was done.

    scheduler: a Dask scheduler address (then the cluster runs the points), else local processes,
    `workers` of them (default os.cpu_count()). worker: the function that runs a point (run_point;
    tests pass a wrapper; it must be picklable). Failed points are in the summary, not raised; an
    interruption raises SweepInterrupted after the finished points are written.
    """
    if not isinstance(sweep, Sweep):
        sweep = load_sweep(sweep)
    if workers is not None and scheduler is not None:
        raise SweepError("--workers applies to local runs; with --scheduler the cluster's workers run the points")
    if workers is None:
        workers = os.cpu_count() or 1
    if workers < 1:
        raise SweepError(f"--workers: expected a number of processes >= 1, got {workers}")
    worker = worker or run_point
    out = Path(out)
    if not 0 < scheduler_timeout <= 3600:
        raise SweepError(f"--scheduler-timeout: expected seconds in (0, 3600], got {scheduler_timeout:g}")
    client = _dask_client(scheduler, scheduler_timeout) if scheduler is not None else None
    try:
        return _run(sweep, out, client, workers, progress, worker)
    finally:
        if client is not None:
            client.close()


def _run(sweep: Sweep, out: Path, client, workers: int, progress: bool, worker) -> SweepSummary:
    _prepare(out, sweep)
    pending = [p for p in sweep.points if not is_finished(out, p.key)]
    summary = SweepSummary(sweep.name, out, len(sweep.points), len(sweep.points) - len(pending))
    from tqdm import tqdm

    bar = tqdm(total=summary.total, initial=summary.done_before, desc=sweep.name, unit="point",
               disable=not progress, file=sys.stderr, dynamic_ncols=True)

    def on_done(point: Point, outcome: dict) -> None:
        write_point(out, outcome)
        if "error" in outcome:
            summary.failed.append((point.key, outcome["error"].splitlines()[0] if outcome["error"] else "?"))
            bar.set_postfix_str(f"{len(summary.failed)} failed")
        else:
            summary.computed += 1
        bar.update(1)

    try:
        if pending:
            if client is not None:
                _run_dask(pending, client, worker, on_done)
            else:
                _run_local(pending, workers, worker, on_done)
    except KeyboardInterrupt:
        summary.interrupted = True
        raise SweepInterrupted(summary) from None
    finally:
        bar.close()
    order = {p.key: i for i, p in enumerate(sweep.points)}
    summary.failed.sort(key=lambda f: order[f[0]])
    return summary


def main(args) -> int:
    """`archsim sweep` (archsim/tools/cli.py parses the arguments; ArchsimErrors go back to it)."""
    try:
        summary = run_sweep(args.sweep, args.out, scheduler=args.scheduler, workers=args.workers,
                            progress=not args.no_progress,
                            scheduler_timeout=getattr(args, "scheduler_timeout", SCHEDULER_TIMEOUT))
    except SweepInterrupted as e:
        s = e.summary
        print(f"archsim: interrupted; {s.done} of {s.total} points done in {s.out} "
              f"(run the same command again to resume)", file=sys.stderr)
        return 130
    if summary.failed:
        print(summary.line())
        print(f"archsim: error: {summary.failure_line()}", file=sys.stderr)
        return 1
    print(summary.line())
    return 0
