"""How much the headline figures depend on the timing model's estimates.

    python -m archsim.tools.sensitivity [-o reports/sensitivity] [--only PARAM ...]

No clock or cycle count of the VGX is published (configs/SOURCES.md), so nearly every timing figure in
configs/vgx.toml is an estimate, and the config says so in the key's comment. This study moves each of
those keys of the timed sections (the timing topology's units: archsim/timing/topology.py), one at a
time, to half and to twice its value, and reports how the headline figures change:
- the lit and the flat-shaded meshed triangle rates of the VGX (the calibration traces);
- the time per pass of Figure 6 (the 16-sample checkerboard) and of Figure 11 (66 passes, everything
  varied at once) on the VGX with the MultiBuffer option (hardware accumulation) and on the base VGX
  (software accumulation on the host);
- what the hardware accumulation buys on Figure 11: the base VGX's time per pass over the VGX's.
The timing model never changes an image or a work count (its only input is the units' work records),
so each workload's functional models run once and their records are replayed through the timing
model for every setting: the study costs a timing run per setting, not a simulation.

Writes OUT/README.md (the headline findings, the table, each figure's range, the method), one tornado plot per headline
figure (the parameters that move it most, the change at x0.5 and x2 as bars) and OUT/results.json
(every figure of every setting; --replot redraws the report from it).
"""

from __future__ import annotations

import argparse
import json
import re
import sys
from dataclasses import dataclass, fields
from pathlib import Path

from archsim.core.config import Config, load_config
from archsim.core.outputs import write_text
from archsim.core.trace import read_trace
from archsim.machine import Machine
from archsim.timing.pipeline import NoTiming, PipelineTiming
from archsim.timing.topology import TOPOLOGY

ROOT = Path(__file__).resolve().parents[2]
FACTORS = (0.5, 2.0)


@dataclass(frozen=True)
class Workload:
    name: str
    config: str  # under configs/
    trace: str  # under traces/
    figure: str  # "triangles/s" (the rate of triangles set up) or "per pass" (seconds per pass of its frames)


WORKLOADS = (
    Workload("lit triangles/s", "vgx.toml", "calib-mesh-lit.jsonl", "triangles/s"),
    Workload("flat triangles/s", "vgx.toml", "calib-mesh-flat.jsonl", "triangles/s"),
    Workload("Figure 6 per pass, vgx", "vgx.toml", "fig6-checkerboard-16-box.jsonl", "per pass"),
    Workload("Figure 6 per pass, vgx-base", "vgx-base.toml", "fig6-checkerboard-16-box.jsonl", "per pass"),
    Workload("Figure 11 per pass, vgx", "vgx.toml", "fig11-all-at-once-66.jsonl", "per pass"),
    Workload("Figure 11 per pass, vgx-base", "vgx-base.toml", "fig11-all-at-once-66.jsonl", "per pass"),
)
RATIO = "hardware accumulation speed-up, Figure 11"  # vgx-base's time per pass over vgx's


def estimated_keys(path: Path = ROOT / "configs" / "vgx.toml") -> list[str]:
    """The keys of the timed sections whose comment in the config says "estimate", as section.key."""
    timed = {s.name for s in TOPOLOGY}
    out, section = [], None
    for line in path.read_text().splitlines():
        head = re.match(r"^\s*\[([a-z_]+)\]", line)
        if head:
            section = head.group(1)
            continue
        key = re.match(r"^\s*([a-z_]+)\s*=\s*[-0-9.]+\s*#\s*estimate", line)
        if key and section in timed:
            out.append(f"{section}.{key.group(1)}")
    return out


class _Recorder(NoTiming):
    """The machine without its timing model, keeping every work record it is handed."""

    def __init__(self):
        super().__init__()
        self.records = []

    def consume(self, record) -> None:
        self.records.append(record)
        super().consume(record)


def recorded(config: Config, trace_path: Path) -> tuple[list, int, dict]:
    """The work records of one run of the trace (the functional models only), its last line and the
    run's work totals."""
    trace = read_trace(trace_path)
    machine = Machine(config, trace, timing=False)
    machine.timing = _Recorder()
    stats = machine.run(lambda i, rgba: None)
    return machine.timing.records, trace.commands[-1].line if trace.commands else 1, stats.totals()


def replay(records: list, last_line: int, config: Config) -> tuple[list, dict]:
    """The timing of recorded work on a config: (per frame figures, totals), as a run would give."""
    timing = PipelineTiming(config)
    for record in records:
        timing.consume(record)
    timing.finish(last_line)
    return timing.report()


def headline(w: Workload, frames: list, totals: dict, triangles: int) -> float:
    if w.figure == "triangles/s":
        return triangles / totals["timing.seconds"]
    seconds = [p["stats"]["timing.seconds"] for figures, passes, _ in frames for p in passes]
    return sum(seconds) / len(seconds)


def study(keys: list[str]) -> tuple[dict, dict]:
    """(the baseline figures, {key: {factor: figures}}), figures by name (the workloads and RATIO)."""
    runs = []
    for w in WORKLOADS:
        base = load_config(ROOT / "configs" / w.config)
        records, line, work = recorded(base, ROOT / "traces" / w.trace)
        runs.append((w, records, line, work["poly_engine.triangles_set_up"]))

    def figures(overrides=()) -> dict:
        out = {}
        for w, records, line, triangles in runs:
            frames, totals = replay(records, line, load_config(ROOT / "configs" / w.config, overrides))
            out[w.name] = headline(w, frames, totals, triangles)
        out[RATIO] = out["Figure 11 per pass, vgx-base"] / out["Figure 11 per pass, vgx"]
        return out

    baseline = figures()
    moved = {}
    config = load_config(ROOT / "configs" / "vgx.toml")
    for key in keys:
        section, name = key.split(".")
        value = getattr(getattr(config, section), name)
        if value == 0:  # half and twice nothing are nothing
            continue
        lowest = next(f for f in fields(getattr(config, section)) if f.name == name).metadata["min"] or 0
        moved[key] = {}
        for f in FACTORS:  # an integer (a count, a FIFO depth) rounded, and kept in its declared range
            new = max(lowest, round(value * f)) if isinstance(value, int) else value * f
            moved[key][f] = figures([f"{key}={new!r}"])
        print(f"  {key}: done", file=sys.stderr, flush=True)
    return baseline, moved


def _change(base: float, new: float) -> float:
    return (new / base - 1) * 100


def tornado(name: str, baseline: dict, moved: dict, path: Path, top: int = 15) -> None:
    """A tornado plot of one headline figure: the parameters that move it most, x0.5 and x2 as bars."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows = sorted(moved, key=lambda k: max(abs(_change(baseline[name], moved[k][f][name])) for f in FACTORS))[-top:]
    fig, ax = plt.subplots(figsize=(8, 0.35 * len(rows) + 1.6))
    for i, key in enumerate(rows):
        for f, colour in zip(FACTORS, ("tab:blue", "tab:orange")):
            ax.barh(i, _change(baseline[name], moved[key][f][name]), color=colour,
                    label=f"parameter x{f:g}" if i == 0 else None)
    ax.set_yticks(range(len(rows)), rows, fontsize=8)
    ax.axvline(0, color="black", linewidth=0.8)
    ax.set_xlabel(f"change of {name} (%)")
    ax.set_title(f"{name}\n(baseline {_shown(name, baseline[name])}; the {len(rows)} estimates that move it most)",
                 fontsize=10)
    ax.legend(loc="lower right", fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _shown(name: str, value: float) -> str:
    """A headline figure with its unit: a rate, a time per pass in ms, or a ratio."""
    if name.endswith("triangles/s"):
        return f"{value:,.0f}/s"
    if "per pass" in name:
        return f"{1e3 * value:.3f} ms"
    return f"{value:.1f}x"


def _slug(name: str) -> str:
    return re.sub(r"[^a-z0-9]+", "-", name.lower()).strip("-")


def _most(name: str, baseline: dict, moved: dict) -> str:
    """The estimate that moves one figure most, with the change at each factor."""
    key = max(moved, key=lambda k: max(abs(_change(baseline[name], moved[k][f][name])) for f in FACTORS))
    return f"`{key}`: " + ", ".join(f"{_change(baseline[name], moved[key][f][name]):+.1f}% at x{f:g}" for f in FACTORS)


def headline_rows(baseline: dict, moved: dict, small: float = 1.0) -> list[list[str]]:
    """The report's opening table, from the study's figures: what was moved, the estimate that moves each
    time per pass most, the speed-up's range, and how many estimates move no figure by `small`% or more."""
    rows = [["what was moved", f"{len(moved)} timing estimates of configs/vgx.toml, one at a time, to "
             + " and ".join(f"x{f:g}" for f in FACTORS) + f" ({len(FACTORS) * len(moved)} settings), "
             f"{len(baseline)} figures each"]]
    for name in baseline:
        if "per pass" in name:
            rows.append([f"what moves {name} most", f"{_most(name, baseline, moved)} (baseline {_shown(name, baseline[name])})"])
    if RATIO in baseline:
        values = [moved[k][f][RATIO] for k in moved for f in FACTORS]
        rows.append([RATIO, f"{_shown(RATIO, baseline[RATIO])}, from {_shown(RATIO, min(values))} to "
                     f"{_shown(RATIO, max(values))}; moved most by {_most(RATIO, baseline, moved)}"])
    rates = [n for n in baseline if n.endswith("triangles/s")]
    if rates:
        rows.append(["the triangle rates", "; ".join(f"{n} moved most by {_most(n, baseline, moved)}" for n in rates)
                     + " (both calibrated to the published rates: reports/calibration.md)"])
    idle = [k for k in moved if all(abs(_change(baseline[n], moved[k][f][n])) < small for n in baseline for f in FACTORS)]
    rows.append([f"estimates that move no figure by {small:g}% or more", f"{len(idle)} of {len(moved)}: their values "
                 "barely matter on these workloads"])
    return rows


def report(baseline: dict, moved: dict, out: Path) -> None:
    """OUT/README.md with the headline findings, the ranges, the tornado plots and every estimate's effect;
    OUT/results.json."""
    from archsim.analysis.report import headline_markdown

    out.mkdir(parents=True, exist_ok=True)
    write_text(out / "results.json", json.dumps({"baseline": baseline, "moved": {
        k: {str(f): v for f, v in fv.items()} for k, fv in moved.items()}}, indent=1) + "\n")
    lines = ["# Sensitivity of the headline figures to the timing estimates", "",
             "Made by `python -m archsim.tools.sensitivity -o reports/sensitivity` (its docstring says how). "
             f"Each of the {len(moved)} keys of configs/vgx.toml's timed sections marked `estimate` (and not 0) "
             "is moved to half and to twice its value, one at a time; every figure is recomputed.", "",
             *headline_markdown(headline_rows(baseline, moved)),
             "## Ranges", "", "| figure | baseline | lowest | highest | moved most by |", "|---|---|---|---|---|"]
    for name in baseline:
        values = [(moved[k][f][name], k, f) for k in moved for f in FACTORS]
        lo, hi = min(values), max(values)
        most = max(moved, key=lambda k: max(abs(_change(baseline[name], moved[k][f][name])) for f in FACTORS))
        lines.append(f"| {name} | {_shown(name, baseline[name])} | {_shown(name, lo[0])} (`{lo[1]}` x{lo[2]:g}) | "
                     f"{_shown(name, hi[0])} (`{hi[1]}` x{hi[2]:g}) | `{most}` |")
    lines += ["", "## The estimates that move each figure most", ""]
    for name in baseline:
        tornado(name, baseline, moved, out / f"{_slug(name)}.png")
        lines += [f"![{name}]({_slug(name)}.png)", ""]
    lines += ["## Every estimate", "", "Change of each figure, in %, at x0.5 / x2.", "",
              "| parameter | " + " | ".join(baseline) + " |", "|---" * (len(baseline) + 1) + "|"]
    for k in moved:
        cells = [" / ".join(f"{_change(baseline[n], moved[k][f][n]):+.1f}" for f in FACTORS) for n in baseline]
        lines.append(f"| `{k}` | " + " | ".join(cells) + " |")
    write_text(out / "README.md", "\n".join(lines) + "\n")


def from_results(out: Path) -> tuple[dict, dict]:
    """The baseline and moved figures of an earlier study, from OUT/results.json."""
    doc = json.loads((out / "results.json").read_text())
    return doc["baseline"], {k: {float(f): v for f, v in fv.items()} for k, fv in doc["moved"].items()}


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="python -m archsim.tools.sensitivity", description=__doc__.split("\n\n")[0])
    p.add_argument("-o", "--out", default="reports/sensitivity", help="report folder (default: reports/sensitivity)")
    p.add_argument("--only", nargs="*", default=None, metavar="PARAM", help="only these section.key parameters")
    p.add_argument("--replot", action="store_true", help="redraw the report from OUT/results.json, running nothing")
    args = p.parse_args(argv)
    if args.replot:
        baseline, moved = from_results(Path(args.out))
    else:
        keys = args.only or estimated_keys()
        print(f"sensitivity: {len(keys)} estimates x {len(FACTORS)} settings on {len(WORKLOADS)} workloads",
              file=sys.stderr)
        baseline, moved = study(keys)
    report(baseline, moved, Path(args.out))
    print(f"sensitivity: {Path(args.out) / 'README.md'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
