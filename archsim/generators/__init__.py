"""Trace generators: the paper's techniques (sections 3 and 4) as ordinary archsim traces.

The hardware model knows nothing of techniques. Antialiasing, motion blur, depth of field and soft
shadows are what a host program does with matrices, geometry, stencil state and accumulation ops,
and that is all a generator writes: a trace in the format of archsim.core.trace, which the machine runs
as the VGX ran the paper's programs. The numerics every generator shares are plain functions in
these modules (they write no traces):

- patterns: sub-pixel sample patterns (regular grids, the paper's relaxation patterns of Figure 4,
  jittered, uniform random, Gaussian), their metrics (minimum distance, star discrepancy), saving
  and plotting.
- filters: the weight of every sample (box, and the three Gaussians of section 3.4), and the weights
  as the accumulation hardware's fixed point holds them.

Both keep a registry of names and a make() that builds one by name; a parameter a function does not
take is an error that names it (pbrt's habit), never silently ignored. The helpers below are that
one mechanism, shared.

Each technique's options are declared once, as a frozen dataclass in its module (options.py says
how), and the techniques are registered in techniques.py: `archsim generate`'s flags and help (cli.py),
the sweep's checks (archsim/analysis/sweep.py) and the options reference in traces/README.md are
read from there. Every technique writes its passes through one skeleton, antialias.accumulate_passes.
"""

from __future__ import annotations

import inspect
import math
import numbers

import numpy as np

from archsim.core.config import did_you_mean  # noqa: F401 - the one "did you mean" hint, also for generators
from archsim.core.errors import ArchsimError


class GeneratorError(ArchsimError, ValueError):
    """A generator was asked for something it does not have: an unknown name or option, a bad value.

    A ValueError for Python callers, and an ArchsimError so that the command line reports it as one
    line like every other user error.
    """


def lookup(registry: dict, kind: str, name: str):
    """registry[name], or a GeneratorError naming the unknown `kind` and the known names."""
    if name not in registry:
        raise GeneratorError(f"unknown {kind} {name!r}{did_you_mean(str(name), registry)}; "
                             f"known: {', '.join(sorted(registry))}")
    return registry[name]


def call_with_options(kind: str, name: str, fn, args: tuple, options: dict):
    """fn(*args, **options) after checking that every option is a keyword parameter of fn.

    The options a function takes are read from its signature (every named parameter after those
    that args fill), so the check cannot drift from the code.
    """
    named = (inspect.Parameter.POSITIONAL_OR_KEYWORD, inspect.Parameter.KEYWORD_ONLY)
    params = list(inspect.signature(fn).parameters.values())[len(args):]
    allowed = [p.name for p in params if p.kind in named]
    unknown = [key for key in options if key not in allowed]
    if unknown:
        hint = did_you_mean(unknown[0], allowed) if len(unknown) == 1 else ""
        raise GeneratorError(f"{kind} {name!r} has no option{'s' if len(unknown) > 1 else ''} "
                             f"{', '.join(repr(k) for k in unknown)}{hint}; "
                             f"its options: {', '.join(allowed) if allowed else 'none'}")
    try:
        return fn(*args, **options)
    except GeneratorError as e:
        raise GeneratorError(f"{kind} {name!r}: {e}") from None


def check_int(what: str, value, lo: int, hi: int | None = None) -> int:
    """value as an int in [lo, hi] (bools and integral floats are refused: a count is written as one)."""
    if (isinstance(value, bool) or not isinstance(value, numbers.Integral) or value < lo
            or (hi is not None and value > hi)):
        bound = f">= {lo}" if hi is None else f"in {lo}..{hi}"
        raise GeneratorError(f"{what} must be an integer {bound}, got {value!r}")
    return int(value)


def check_positive(what: str, value) -> float:
    """value as a finite float > 0."""
    if isinstance(value, bool) or not isinstance(value, numbers.Real) or not math.isfinite(value) or value <= 0:
        raise GeneratorError(f"{what} must be a finite number > 0, got {value!r}")
    return float(value)


def check_points(points, what: str = "points"):
    """points as a finite float64 (n, 2) array with n >= 1: offsets in pixels, x then y."""
    try:
        a = np.asarray(points, dtype=np.float64)
    except (TypeError, ValueError):
        raise GeneratorError(f"{what} must be an (n, 2) array of numbers") from None
    if a.ndim != 2 or a.shape[1] != 2 or a.shape[0] < 1:
        raise GeneratorError(f"{what} must be an (n, 2) array with n >= 1, got shape {a.shape}")
    if not np.all(np.isfinite(a)):
        raise GeneratorError(f"{what} must be finite")
    return a
