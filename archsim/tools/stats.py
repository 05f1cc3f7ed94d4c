"""`archsim stats diff A B`: every figure that differs between two runs' stats.json, with the ratio.

A and B are stats.json files or the results folders holding them (archsim run's, or a sweep point's).
The figures are compared under the flat names stats.txt uses (core/stats.figures: the totals, then
frame[i].NAME and frame[i].pass[j].NAME): numbers that differ with B / A, other values (the bottleneck)
that differ, and figures only one run has.
"""

from __future__ import annotations

import json
from pathlib import Path

from archsim.core.errors import ArchsimError, read_user_file
from archsim.core.stats import STATS_FORMAT, _base_name, figures


class StatsError(ArchsimError):
    """A stats file cannot be read."""


def load_stats(path: str | Path) -> dict:
    """A stats.json document (the file, or the folder holding it); StatsError if it is not one."""
    path = Path(path)
    if path.is_dir():
        path = path / "stats.json"
    try:
        doc = json.loads(read_user_file(path, str(path), "stats", StatsError))
    except ValueError as e:
        raise StatsError(f"{path}: not valid JSON: {e}") from None
    if not isinstance(doc, dict) or doc.get("format") != STATS_FORMAT:
        raise StatsError(f"{path}: not an archsim stats.json (\"format\" is not \"{STATS_FORMAT}\")")
    for key, kind in (("totals", dict), ("frames", list), ("run", dict), ("schema", dict)):
        if not isinstance(doc.get(key, kind()), kind):
            raise StatsError(f"{path}: \"{key}\": expected {'an object' if kind is dict else 'a list'}; "
                             f"the stats file is damaged")
    return doc


def diff(a: dict, b: dict) -> list[tuple[str, object, object, float | None, str]]:
    """(name, value in A, value in B, B / A or None, unit) of every figure that differs."""
    fa, fb = figures(a), figures(b)
    schema = {**a.get("schema", {}), **b.get("schema", {})}
    out = []
    for name in [*fa, *(k for k in fb if k not in fa)]:
        va, vb = fa.get(name), fb.get(name)
        if va == vb:
            continue
        numbers = all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in (va, vb))
        ratio = vb / va if numbers and va else None
        out.append((name, va, vb, ratio, schema.get(_base_name(name), {}).get("unit", "")))
    return out


def _shown(v) -> str:
    if v is None:
        return "(none)"
    return f"{v:.6g}" if isinstance(v, float) else str(v)


def diff_text(path_a: str, path_b: str) -> str:
    rows = diff(load_stats(path_a), load_stats(path_b))
    if not rows:
        return f"archsim stats diff: {path_a} and {path_b} have the same figures"
    width = max(len(r[0]) for r in rows)
    lines = [f"archsim stats diff: {len(rows)} figures differ (A = {path_a}, B = {path_b})",
             f"{'name':<{width}} {'A':>14} {'B':>14} {'B/A':>10}  unit"]
    for name, va, vb, ratio, unit in rows:
        lines.append(f"{name:<{width}} {_shown(va):>14} {_shown(vb):>14} "
                     f"{'' if ratio is None else f'{ratio:.4g}':>10}  {unit}")
    return "\n".join(lines)
