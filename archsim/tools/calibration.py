"""Calibration: the shipped configs against the published rates, and frame time against passes.

    python -m archsim.tools.calibration [-o reports/calibration.md]

Each check runs one calibration trace (traces/make_calibration.py says what each draws) on one
config and turns the modelled time into the rate the source quotes; tests/tools/test_calibration.py
requires each within its tolerance and prints the deviation, as Ramulator's throughput checks do.
The passes study renders the same scene with 1 to 16 accumulation passes and fits frame time =
fixed + passes * per_pass, on the hardware (vgx) and software (vgx-base) accumulation buffer.
"""

from __future__ import annotations

import argparse
import tempfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from archsim.core.config import load_config
from archsim.machine import Machine
from archsim.core.outputs import write_text
from archsim.core.trace import read_trace

ROOT = Path(__file__).resolve().parents[2]
FULL_SCREEN = 1280 * 1024


@dataclass(frozen=True)
class Check:
    name: str
    config: str  # under configs/
    trace: str  # under traces/
    target: float
    unit: str
    source: str
    items: str  # what is counted, from the totals: a stats name, or "pixels:<count>"
    per: str = "timing.seconds"  # the time it is divided by (a stats name in seconds or cycles)
    scale: float = 1.0  # items per counted item (e.g. 0.5 quads per triangle)
    overrides: tuple[str, ...] = ()
    tolerance: float = 0.05


CHECKS = (
    Check("lit Gouraud z-buffered meshed triangles", "vgx.toml", "calib-mesh-lit.jsonl", 750_000, "triangles/s",
          "paper section 2.1", "poly_engine.triangles_set_up"),
    Check("flat-shaded z-buffered meshed triangles", "vgx.toml", "calib-mesh-flat.jsonl", 1_000_000, "triangles/s",
          "paper section 2.1", "poly_engine.triangles_set_up"),
    Check("fast clear, 5 span processors", "vgx-base.toml", "calib-clear.jsonl", 800e6, "pixels/s",
          "pstech (vgx-facts.md)", f"pixels:{16 * FULL_SCREEN}"),
    Check("fast clear, 10 span processors (MultiBuffer)", "vgx.toml", "calib-clear.jsonl", 1.6e9, "pixels/s",
          "pstech (vgx-facts.md)", f"pixels:{16 * FULL_SCREEN}"),
    Check("pixel write (draw_pixels)", "vgx.toml", "calib-pixels.jsonl", 20e6, "pixels/s", "pstech (vgx-facts.md)",
          f"pixels:{FULL_SCREEN}"),
    # the read alone: the host's accumulation arithmetic set to zero, its busy time is the readback
    Check("pixel read (software accumulation's readback)", "vgx-base.toml", "calib-readback.jsonl", 20e6,
          "pixels/s", "pstech (vgx-facts.md)", f"pixels:{4 * FULL_SCREEN}", per="host.busy_cycles",
          overrides=("host.accumulate_cycles_per_pixel=0",)),
    Check("GT/GTX lit 4-sided polygons", "gt.toml", "calib-quads-lit.jsonl", 100_000, "polygons/s",
          "Akeley & Jermoluk 1988 (vgx-facts.md)", "poly_engine.triangles_set_up", scale=0.5),
)


def simulate(config: str, trace: str, overrides=()) -> tuple[dict, float]:
    """The run's totals and its model clock in MHz."""
    cfg = load_config(ROOT / "configs" / config, overrides)
    machine = Machine(cfg, read_trace(ROOT / "traces" / trace if not Path(trace).is_absolute() else trace))
    stats = machine.run(lambda i, rgba: None)
    return stats.totals() | stats.timing_totals, stats.clock_mhz


def measure(check: Check) -> float:
    totals, clock_mhz = simulate(check.config, check.trace, check.overrides)
    if check.items.startswith("pixels:"):
        items = int(check.items.split(":")[1])
    else:
        items = totals[check.items] * check.scale
    seconds = totals[check.per] if check.per == "timing.seconds" else totals[check.per] / (clock_mhz * 1e6)
    return items / seconds


@dataclass
class PassFit:
    config: str
    passes: tuple[int, ...]
    seconds: tuple[float, ...]
    per_pass: float
    fixed: float
    max_residual: float  # seconds, the largest distance of a point from the fitted line


def passes_study(config: str, passes=(1, 2, 4, 8, 16), triangles: int = 2000, size: int = 256) -> PassFit:
    """Frame time of the bench scene (archsim/tools/bench.py) with each number of passes, and its line fit."""
    from archsim.tools.bench import write_bench_trace

    seconds = []
    with tempfile.TemporaryDirectory() as tmp:
        for n in passes:
            path = Path(tmp) / f"passes-{n}.jsonl"
            write_bench_trace(path, passes=n, triangles=triangles, size=size)
            totals, _ = simulate(config, str(path))
            seconds.append(totals["timing.seconds"])
    slope, intercept = np.polyfit(np.array(passes, float), np.array(seconds), 1)
    residual = float(np.max(np.abs(np.array(seconds) - (intercept + slope * np.array(passes, float)))))
    return PassFit(config, tuple(passes), tuple(seconds), float(slope), float(intercept), residual)


def report() -> str:
    lines = ["# Calibration of the shipped configs", "",
             "Made by `python -m archsim.tools.calibration -o reports/calibration.md`; checked by "
             "tests/tools/test_calibration.py. The traces are made by `python traces/make_calibration.py`, which "
             "says what each draws (the meshes: 10-pixel triangles in strips of 254).", "",
             "| figure | config | trace | modelled | published | deviation | source |", "|---|---|---|---|---|---|---|"]
    for c in CHECKS:
        got = measure(c)
        lines.append(f"| {c.name} | {c.config} | {c.trace} | {got:,.0f} {c.unit} | {c.target:,.0f} | "
                     f"{100 * (got / c.target - 1):+.2f}% | {c.source} |")
    lines += ["", "## Frame time against accumulation passes", "",
              "The raster benchmark's scene (archsim/tools/bench.py) with 2,000 triangles at 256x256, jittered and "
              "accumulated; a least-squares line through the frame times.", "",
              "| config | passes | frame ms | per pass ms | fixed ms | largest residual ms |", "|---|---|---|---|---|---|"]
    for config in ("vgx.toml", "vgx-base.toml"):
        f = passes_study(config)
        lines.append(f"| {config} | {', '.join(map(str, f.passes))} | {', '.join(f'{1e3 * s:.3f}' for s in f.seconds)} "
                     f"| {1e3 * f.per_pass:.4f} | {1e3 * f.fixed:.4f} | {1e3 * f.max_residual:.5f} |")
    return "\n".join(lines) + "\n"


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="python -m archsim.tools.calibration", description=__doc__.split("\n\n")[0])
    p.add_argument("-o", "--output", help="write the Markdown report here (default: print it)")
    args = p.parse_args(argv)
    text = report()
    if args.output:
        write_text(Path(args.output), text)
    print(text, end="")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
