"""Calibration: the shipped configs against the published rates, and frame time against passes.

    python -m archsim.tools.calibration [-o reports/calibration.md]

Each check runs one calibration trace (traces/make_calibration.py says what each draws) on one
config and turns the modelled time into the rate the source quotes; tests/tools/test_calibration.py
requires each within its tolerance and prints the deviation, as Ramulator's throughput checks do.
The size study draws the lit meshed triangles of the first check at triangle areas from 2 to 1,000
pixels on each config: the published triangle rates hold only at the size the calibration assumes
(10 pixels; the paper states none), and the curve shows where fill, not geometry, sets the rate. The
passes study renders the same scene with 1 to 16 accumulation passes and fits frame time = fixed +
passes * per_pass, on the hardware (vgx) and software (vgx-base) accumulation buffer.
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
from archsim.core.trace import TraceWriter, read_trace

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
    per: str = "timing.seconds"  # the time it is divided by: the run's seconds, or "<unit>" for its busy seconds
    scale: float = 1.0  # items per counted item (e.g. 0.5 quads per triangle)
    overrides: tuple[str, ...] = ()
    tolerance: float = 0.05


CHECKS = (
    Check("lit Gouraud z-buffered meshed triangles", "vgx.toml", "calib-mesh-lit.jsonl", 750_000, "triangles/s",
          "paper section 2.1", "poly_engine.triangles_set_up"),
    Check("flat-shaded z-buffered meshed triangles", "vgx.toml", "calib-mesh-flat.jsonl", 1_000_000, "triangles/s",
          "paper section 2.1", "poly_engine.triangles_set_up"),
    Check("fast clear, 5 span processors", "vgx-base.toml", "calib-clear.jsonl", 800e6, "pixels/s",
          "pstech (configs/SOURCES.md)", f"pixels:{16 * FULL_SCREEN}"),
    Check("fast clear, 10 span processors (MultiBuffer)", "vgx.toml", "calib-clear.jsonl", 1.6e9, "pixels/s",
          "pstech (configs/SOURCES.md)", f"pixels:{16 * FULL_SCREEN}"),
    Check("pixel write (draw_pixels)", "vgx.toml", "calib-pixels.jsonl", 20e6, "pixels/s", "pstech (configs/SOURCES.md)",
          f"pixels:{FULL_SCREEN}"),
    # the read alone: the host's accumulation arithmetic set to zero, its busy time is the readback
    Check("pixel read (software accumulation's readback)", "vgx-base.toml", "calib-readback.jsonl", 20e6,
          "pixels/s", "pstech (configs/SOURCES.md)", f"pixels:{4 * FULL_SCREEN}", per="host",
          overrides=("host.accumulate_loads=0", "host.accumulate_stores=0", "host.accumulate_alu=0",
                     "host.memory_bytes_per_cycle=1e9")),
    # the bilinear mipmapped texture fill of a VGX without the MultiBuffer option (20 image engines) and of
    # the VGXT (40); vgx.toml (40 engines, the VGX's texture costs) is then a prediction: twice vgx-base's
    Check("bilinear mipmapped texture fill (VGX, 20 image engines)", "vgx-base.toml", "calib-texture-fill.jsonl",
          17e6, "pixels/s", "pstech/26 (configs/SOURCES.md)", "texture.fragments"),
    Check("bilinear mipmapped texture fill (VGXT, 40 image engines)", "vgxt.toml", "calib-texture-fill.jsonl",
          50e6, "pixels/s", "pstech/26 (configs/SOURCES.md)", "texture.fragments"),
    Check("GT/GTX lit 4-sided polygons", "gt.toml", "calib-quads-lit.jsonl", 100_000, "polygons/s",
          "Akeley & Jermoluk 1988 (configs/SOURCES.md)", "poly_engine.triangles_set_up", scale=0.5),
    # RealityEngine's antialiased rates, with its multisample framebuffer (4 samples per pixel: the sample
    # count behind the published rates is not given, configs/reality-engine.toml); each frame's resolve
    # is in the time
    Check("RealityEngine flat-shaded z-buffered antialiased meshed triangles", "reality-engine.toml",
          "calib-mesh-flat.jsonl", 1_100_000, "triangles/s", "pstech/33 (configs/SOURCES.md)",
          "poly_engine.triangles_set_up"),
    Check("RealityEngine lit Gouraud z-buffered antialiased meshed triangles (textured in the source; archsim "
          "has no texture)", "reality-engine.toml", "calib-mesh-lit.jsonl", 600_000, "triangles/s",
          "pstech/33 (configs/SOURCES.md)", "poly_engine.triangles_set_up"),
)


def simulate(config: str, trace: str, overrides=()) -> dict:
    """The run's totals."""
    cfg = load_config(ROOT / "configs" / config, overrides)
    machine = Machine(cfg, read_trace(ROOT / "traces" / trace if not Path(trace).is_absolute() else trace))
    stats = machine.run(lambda i, rgba: None)
    return stats.totals() | stats.timing_totals


def measure(check: Check) -> float:
    totals = simulate(check.config, check.trace, check.overrides)
    if check.items.startswith("pixels:"):
        items = int(check.items.split(":")[1])
    else:
        items = totals[check.items] * check.scale
    seconds = totals["timing.seconds"]
    if check.per != "timing.seconds":  # a unit's busy seconds: its busy share of the run
        seconds *= totals[f"{check.per}.utilization"]
    return items / seconds


SIZES = (2, 5, 10, 20, 50, 100, 200, 500, 1000)  # triangle areas of the size study, pixels
CALIBRATED_SIZE = 10  # the triangle area the calibration traces use (traces/make_calibration.py)


def write_sized_mesh(path: Path, area: float, triangles: int = 2000) -> int:
    """A lit, Gouraud-shaded, z-buffered mesh of right triangles of the given area (cells of legs in the
    ratio 4:5, two triangles each, in triangle strips across a 512x512 window, layers each nearer than
    the last until at least `triangles` are drawn); returns the number of triangles."""
    cw = float(np.sqrt(2 * area * 4 / 5))
    ch = 2 * area / cw
    across, rows = max(1, int(500 // cw)), max(1, int(500 // ch))
    layers = max(1, -(-triangles // (2 * across * rows)))
    x = np.repeat(np.arange(across + 1) * cw, 2) + 0.25
    y = np.tile([0.0, ch], across + 1) + 0.25
    pos = np.stack([x, y, np.zeros_like(x)], axis=1)
    nrm = np.tile([0.0, 0.0, 1.0], (len(pos), 1))
    with TraceWriter(path, (512, 512), description=f"calibration: lit meshed {area:g}-pixel triangles") as w:
        w.cmd("viewport", 0, 0, 512, 512)
        w.cmd("matrix_mode", "projection")
        w.cmd("ortho", 0.0, 512.0, 0.0, 512.0, -1.0, 1.0)
        w.cmd("matrix_mode", "modelview")
        w.cmd("clear", ["color", "depth"])
        w.cmd("enable", "depth_test")
        w.cmd("light", 0, "position", [0.3, 0.4, 1.0, 0.0])
        w.cmd("enable", "lighting")
        w.cmd("enable", "light0")
        for layer in range(layers):
            for row in range(rows):
                w.cmd("load_identity")
                w.cmd("translate", 0.0, float(row * ch), 0.01 * (layer + 1))
                w.cmd("draw_arrays", "triangle_strip", {"vertex": pos, "normal": nrm})
        w.cmd("swap")
    return 2 * across * rows * layers


def size_curve(config: str, sizes=SIZES) -> list[tuple[float, float, str]]:
    """(triangle area, triangles set up per second, the bottleneck) for lit meshed triangles on the config."""
    out = []
    with tempfile.TemporaryDirectory() as tmp:
        for area in sizes:
            path = Path(tmp) / f"mesh-{area}.jsonl"
            write_sized_mesh(path, area)
            totals = simulate(config, str(path))
            out.append((area, totals["poly_engine.triangles_set_up"] / totals["timing.seconds"],
                        totals["timing.bottleneck"]))
    return out


def plot_size_curves(curves: dict[str, list], path: Path) -> None:
    """Triangle rate against triangle area, one line per config, the published rates marked where the
    calibration applies them."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 4.5))
    for config, points in curves.items():
        ax.plot([a for a, _, _ in points], [r for _, r, _ in points], marker="o", label=config)
    for c in CHECKS:
        if c.unit == "triangles/s" and c.name.startswith("lit"):
            ax.scatter([CALIBRATED_SIZE], [c.target], marker="*", s=160, color="black", zorder=5,
                       label=f"published: {c.target:,.0f} lit triangles/s ({c.source})")
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel("triangle area (pixels)")
    ax.set_ylabel("lit Gouraud z-buffered meshed triangles per second")
    ax.set_title("Triangle rate against triangle size (the star: the published rate, at the calibrated size)",
                 fontsize=9)
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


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
            totals = simulate(config, str(path))
            seconds.append(totals["timing.seconds"])
    slope, intercept = np.polyfit(np.array(passes, float), np.array(seconds), 1)
    residual = float(np.max(np.abs(np.array(seconds) - (intercept + slope * np.array(passes, float)))))
    return PassFit(config, tuple(passes), tuple(seconds), float(slope), float(intercept), residual)


def headline(measured: list[tuple[Check, float]], curves: dict[str, list], fits: list[PassFit]) -> list[list[str]]:
    """The report's opening table, from what it measured: how many published rates are matched within
    their tolerance and the worst of them, how far the lit triangle rate holds as triangles grow, and
    what a pass costs with hardware and with software accumulation."""
    deviation = lambda c, got: got / c.target - 1  # noqa: E731
    within = [c for c, got in measured if abs(deviation(c, got)) <= c.tolerance]
    worst, got = max(measured, key=lambda cg: abs(deviation(*cg)))
    tolerances = sorted({f"{100 * c.tolerance:g}%" for c, _ in measured})
    rows = [["published rates matched", f"{len(within)} of {len(measured)} within their tolerance "
             f"({', '.join(tolerances)}); within 1%: {sum(abs(deviation(c, g)) <= 0.01 for c, g in measured)}"],
            ["worst match", f"{worst.name} on {worst.config}: {got:,.0f} {worst.unit} against the published "
             f"{worst.target:,.0f} ({100 * deviation(worst, got):+.2f}%)"]]
    lit = next(c for c in CHECKS if c.unit == "triangles/s" and c.name.startswith("lit"))
    for config, points in curves.items():
        if config != lit.config:
            continue
        held = [a for a, r, _ in points if r >= (1 - lit.tolerance) * lit.target]
        beyond = [(a, r, b) for a, r, b in points if a > max(held, default=0)]
        text = (f"holds the published {lit.target:,.0f}/s (within {100 * lit.tolerance:g}%) up to {max(held):g}-pixel "
                f"triangles on {config}"
                if held else f"below {lit.target:,.0f}/s at every size on {config}")
        if beyond:
            a, r, b = beyond[0]
            text += f"; {r:,.0f}/s at {a:g} pixels, limited by {b}; {beyond[-1][1]:,.0f}/s at {beyond[-1][0]:g}"
        rows.append(["lit triangle rate against size", text])
    by = {f.config: f for f in fits}
    if "vgx.toml" in by and "vgx-base.toml" in by:
        hw, sw = by["vgx.toml"], by["vgx-base.toml"]
        rows.append(["a pass of the raster benchmark's scene", f"{1e3 * hw.per_pass:.2f} ms with hardware accumulation "
                     f"(vgx.toml) against {1e3 * sw.per_pass:.2f} ms with the host's (vgx-base.toml): "
                     f"{sw.per_pass / hw.per_pass:.1f}x"])
    rows.append(["frame time linear in passes", "largest residual " + ", ".join(
        f"{100 * f.max_residual / f.per_pass:.2g}% of a pass ({f.config})" for f in fits)])
    return rows


def report(plot: Path | None = None) -> str:
    from archsim.analysis.report import headline_markdown

    measured = [(c, measure(c)) for c in CHECKS]
    curves = {config: size_curve(config) for config in ("vgx.toml", "vgx-base.toml", "gt.toml", "reality-engine.toml")}
    fits = [passes_study(config) for config in ("vgx.toml", "vgx-base.toml", "reality-engine.toml")]
    lines = ["# Calibration of the shipped configs", "",
             "Made by `python -m archsim.tools.calibration -o reports/calibration.md`; checked by "
             "tests/tools/test_calibration.py. The traces are made by `python traces/make_calibration.py`, which "
             "says what each draws (the meshes: 10-pixel triangles in strips of 254).", "",
             *headline_markdown(headline(measured, curves, fits)),
             "## Published rates", "",
             "| figure | config | trace | modelled | published | deviation | source |", "|---|---|---|---|---|---|---|"]
    for c, got in measured:
        lines.append(f"| {c.name} | {c.config} | {c.trace} | {got:,.0f} {c.unit} | {c.target:,.0f} | "
                     f"{100 * (got / c.target - 1):+.2f}% | {c.source} |")
    lines += ["", "## Triangle rate against triangle size", "",
              "Lit Gouraud z-buffered meshed triangles (`write_sized_mesh`), triangles set up per second and the "
              f"unit that limits them; the published rates are calibrated at {CALIBRATED_SIZE}-pixel triangles "
              "(marked *), the paper gives no size.", "",
              "| area (pixels) | " + " | ".join(curves) + " |", "|---" * (len(curves) + 1) + "|"]
    for k, area in enumerate(SIZES):
        mark = " *" if area == CALIBRATED_SIZE else ""
        lines.append(f"| {area}{mark} | " + " | ".join(f"{curves[c][k][1]:,.0f} ({curves[c][k][2]})" for c in curves)
                     + " |")
    if plot is not None:
        plot_size_curves(curves, plot)
        lines += ["", f"![triangle rate against size]({plot.name})"]
    lines += ["", "## Frame time against accumulation passes", "",
              "The raster benchmark's scene (archsim/tools/bench.py) with 2,000 triangles at 256x256, jittered and "
              "accumulated; a least-squares line through the frame times.", "",
              "| config | passes | frame ms | per pass ms | fixed ms | largest residual ms |", "|---|---|---|---|---|---|"]
    for f in fits:
        lines.append(f"| {f.config} | {', '.join(map(str, f.passes))} | {', '.join(f'{1e3 * s:.3f}' for s in f.seconds)} "
                     f"| {1e3 * f.per_pass:.4f} | {1e3 * f.fixed:.4f} | {1e3 * f.max_residual:.5f} |")
    return "\n".join(lines) + "\n"


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="python -m archsim.tools.calibration", description=__doc__.split("\n\n")[0])
    p.add_argument("-o", "--output", help="write the Markdown report here (default: print it)")
    args = p.parse_args(argv)
    text = report(Path(args.output).with_name("calibration-size.png") if args.output else None)
    if args.output:
        write_text(Path(args.output), text)
    print(text, end="")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
