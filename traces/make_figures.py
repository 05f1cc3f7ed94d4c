"""Make the traces of the paper's Figures 2, 3, 4, 6, 7, 9, 10, 11 and 12 and the images archsim makes of them:

    python traces/make_figures.py

writes traces/fig*.jsonl (+ .npz), the Figure 4 relaxation patterns (traces/fig4-relaxation-N.npz,
read with archsim.generators.patterns.load), then runs every trace on configs/vgx.toml with
archsim.tools.run.run in a temporary folder, copies each frame to reports/figures/<trace name>.png, plots
the Figure 4 patterns to reports/figures/fig4-relaxation-N.png (and a contact sheet) and writes
reports/figures/README.md with the table of figure, trace, image and each run's summary.

Deterministic: every pattern has a fixed seed (SEED), and the traces are 256x256. The .jsonl files
are reproducible byte for byte; so are the .npz files on one numpy and zlib build (their compressed
bytes may differ on another), so tests/test_figures.py compares the .jsonl bytes and the .npz arrays.

write_traces(folder) writes only the traces and patterns (what the tests regenerate); render(folder)
runs them and writes the images and the README.
"""

from __future__ import annotations

import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
if str(ROOT) not in sys.path:  # run as a script from a checkout without installing
    sys.path.insert(0, str(ROOT))

from archsim.generators import all_at_once as ALL  # noqa: E402
from archsim.generators import antialias as AA  # noqa: E402
from archsim.generators import depth_of_field as DOF  # noqa: E402
from archsim.generators import environment as ENV  # noqa: E402
from archsim.generators import motion as MB  # noqa: E402
from archsim.generators import patterns as P  # noqa: E402
from archsim.generators import soft_shadows as SS  # noqa: E402

SEED = 0
SIZE = 256
CONFIG = "configs/vgx.toml"
FIG4_COUNTS = (1, 2, 3, 4, 5, 8, 16, 23, 33, 60, 66)
FIG6_COUNTS = (1, 4, 16, 64)
FIG6_FILTERS = ("box", "gaussian", "convolution")
FIG6_ROW = {"box": "top row", "gaussian": "bottom row", "convolution": "bottom row, the third way"}
FIG6_WHAT = {"box": "box filter",
             "gaussian": "Gaussian filter (samples spread over 3x3 pixels, Gaussian weights)",
             "convolution": "Gaussian filter, section 3.4's third way (each pass through its 3x3 kernel)"}
COMMAND = "python traces/make_figures.py"


def _fig6(n: int, filt: str):
    return lambda p: AA.write_antialias(p, "checkerboard", samples=n, pattern="relaxation", filter=filt,
                                        seed=SEED, size=SIZE)


# (trace name, figure, what it shows, writer(path) -> meta)
TRACES = [
    ("fig2-point-sampled", "2", "the polygons, point sampled (one pass, no accumulation)",
     lambda p: AA.write_point_sampled(p, "polygons", size=SIZE)),
    ("fig3-3x3", "3 (left)", "the polygons, 3x3 regular grid, box filter (9 passes)",
     lambda p: AA.write_antialias(p, "polygons", samples=9, pattern="regular", filter="box", seed=SEED,
                                  size=SIZE, pattern_options={"nx": 3, "ny": 3})),
    ("fig3-23-relaxation", "3 (right)", "the polygons, 23 relaxation samples, box filter (23 passes)",
     lambda p: AA.write_antialias(p, "polygons", samples=23, pattern="relaxation", filter="box", seed=SEED,
                                  size=SIZE)),
    *[(f"fig6-checkerboard-{n}-{f}", f"6 ({FIG6_ROW[f]}, {n})",
       f"perspective checkerboard, {n} relaxation sample{'s' if n > 1 else ''}, {FIG6_WHAT[f]}",
       _fig6(n, f)) for f in FIG6_FILTERS for n in FIG6_COUNTS],
    ("fig7-motion-23", "7", "motion blur: a square moving a quarter window width, 23 frames",
     lambda p: MB.write_motion_blur(p, frames=23, size=SIZE, seed=SEED)),
    ("fig9-dof-23", "9", "depth of field: 23 relaxation lens samples, focal distance 5 (the green square)",
     lambda p: DOF.write_depth_of_field(p, samples=23, pattern="relaxation", size=SIZE, seed=SEED)),
    ("fig10-soft-shadows-23", "10", "soft shadows: a square area light sampled at 23 relaxation points, planar "
     "projected shadows through the stencil planes",
     lambda p: SS.write_soft_shadows(p, samples=23, pattern="relaxation", size=SIZE, seed=SEED)),
    ("fig11-all-at-once-66", "11", "all at once: 66 passes, each with its own sub-pixel offset, time (the red "
     "occluder moves), lens point (focus on the occluder) and point on the square area light",
     lambda p: ALL.write_all_at_once(p, samples=66, size=SIZE, seed=SEED)),
    ("fig12-environment-24", "12", "an environment-mapped image with motion blur and depth of field: 24 passes, each "
     "with its own time (the near mirrored sphere moves), lens point (focus on it) and sub-pixel offset",
     lambda p: ENV.write_environment(p, samples=24, size=SIZE, seed=SEED)),
]


def fig4_pattern(n: int):
    return P.make("relaxation", n, SEED)


def write_traces(folder) -> list[Path]:
    """Write every figure trace (+ .npz) and the Figure 4 patterns into folder; returns the traces."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    paths = []
    for name, _, _, writer in TRACES:
        path = folder / f"{name}.jsonl"
        writer(path)
        paths.append(path)
    for n in FIG4_COUNTS:
        P.save(fig4_pattern(n), folder / f"fig4-relaxation-{n}.npz")
    return paths


def _contact_sheet(patterns: dict, path: Path) -> None:
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure
    from matplotlib.patches import Rectangle

    from archsim.core.outputs import atomic_write

    fig = Figure(figsize=(12, 9), dpi=80)
    FigureCanvasAgg(fig)
    for k, (n, p) in enumerate(patterns.items()):
        ax = fig.add_subplot(3, 4, k + 1)
        ax.add_patch(Rectangle((-0.5, -0.5), 1.0, 1.0, fill=False, lw=1.2, color="black"))
        ax.plot(p[:, 0], p[:, 1], "o", ms=max(2.0, 6.0 - n / 20), color="tab:red")
        ax.set_xlim(-0.55, 0.55)
        ax.set_ylim(-0.55, 0.55)
        ax.set_aspect("equal")
        ax.set_xticks([])
        ax.set_yticks([])
        ax.set_title(f"n = {n}, min dist {P.min_distance(p):.3f}", fontsize=10)
    fig.suptitle(f"Figure 4: relaxation sample patterns (seed {SEED})")
    fig.tight_layout()
    atomic_write(path, lambda f: fig.savefig(f, format="png"))


def _summary_cell(summary: str) -> str:
    """The summary's geometry and fragments lines, for a table cell."""
    keep = []
    for line in summary.splitlines():
        s = line.strip()
        if s.startswith(("geometry", "fragments", "accum ops", "time")):
            keep.append(" ".join(s.split()))
    return "<br>".join(keep).replace("|", "\\|")


def render(folder, figures=ROOT / "reports" / "figures", config=CONFIG) -> dict:
    """Run every trace in folder on config, copy its frame to figures/<name>.png, plot the Figure 4
    patterns, write figures/README.md; returns {trace name: (summary, host seconds, the run's totals,
    its accumulation passes)}."""
    import shutil

    from archsim.tools.run import run
    from archsim.tools.stats import load_stats

    folder, figures = Path(folder), Path(figures)
    figures.mkdir(parents=True, exist_ok=True)
    results = {}
    with tempfile.TemporaryDirectory() as tmp:
        for name, *_ in TRACES:
            t = time.perf_counter()
            out = Path(tmp) / name
            summary = run(str(ROOT / config) if not Path(config).is_absolute() else config,
                          str(folder / f"{name}.jsonl"), str(out))
            shutil.copyfile(out / "frame-0000.png", figures / f"{name}.png")
            doc = load_stats(out)
            results[name] = (summary, time.perf_counter() - t, doc["totals"],
                             sum(len(f.get("passes", [])) for f in doc.get("frames", [])))
            print(summary.splitlines()[0], f"({results[name][1]:.1f} s)", flush=True)
    patterns = {n: P.load(folder / f"fig4-relaxation-{n}.npz") for n in FIG4_COUNTS}
    for n, p in patterns.items():
        P.plot(p, figures / f"fig4-relaxation-{n}.png", name=f"relaxation (seed {SEED})")
    _contact_sheet(patterns, figures / "fig4-relaxation-all.png")
    (figures / "README.md").write_text(readme(results, patterns), encoding="utf-8")
    return results


def headline(results: dict, patterns: dict) -> list[list[str]]:
    """The README's opening table, from the runs' totals and the patterns: the range of modelled frame
    times, where the bottleneck lies, what the Figure 6 filters cost against the box, Figure 11's pass and
    the accumulation's largest share, and the patterns' spacing."""
    secs = {name: r[2]["timing.seconds"] for name, r in results.items()}
    figure = {name: fig for name, fig, _, _ in TRACES}
    fast, slow = min(secs, key=secs.get), max(secs, key=secs.get)
    ms = lambda v: f"{1e3 * v:,.1f} ms" if v >= 0.01 else f"{1e3 * v:.3f} ms"  # noqa: E731
    rows = [["what was made", f"{len(results)} traces for Figures {', '.join(sorted({f.split()[0] for f in figure.values()}, key=int))} "
             f"run on {CONFIG}; {len(patterns)} relaxation patterns for Figure 4"],
            ["modelled frame time", f"{ms(secs[fast])} ({fast}) to {ms(secs[slow])} ({slow}, bottleneck "
             f"{results[slow][2]['timing.bottleneck']})"]]
    kinds = {}
    for name, r in results.items():
        kinds.setdefault(r[2]["timing.bottleneck"].split("[")[0], []).append(name)
    rows.append(["bottleneck", "; ".join(f"{k} in {len(v)} of {len(results)}" for k, v in
                                         sorted(kinds.items(), key=lambda kv: -len(kv[1])))])
    n = max(FIG6_COUNTS)
    box = secs.get(f"fig6-checkerboard-{n}-box")
    if box:
        rows.append([f"Figure 6's filters at {n} samples", f"box {ms(box)}; " + "; ".join(
            f"{f} {ms(secs[k])} ({100 * (secs[k] / box - 1):+.1f}%)" for f in FIG6_FILTERS if f != "box"
            for k in [f"fig6-checkerboard-{n}-{f}"] if k in secs)])
    passed = {name: r for name, r in results.items() if r[3] > 1}
    if "fig11-all-at-once-66" in passed:
        r = passed["fig11-all-at-once-66"]
        rows.append(["Figure 11 (all at once)", f"{ms(r[2]['timing.seconds'] / r[3])} a pass over {r[3]} passes, "
                     f"the accumulation ops {100 * r[2]['timing.accum_share']:.1f}% of the frame's time; bottleneck "
                     f"{r[2]['timing.bottleneck']}"])
    if passed:
        top = max(passed, key=lambda k: passed[k][2]["timing.accum_share"])
        rows.append(["accumulation's largest share of a frame", f"{100 * passed[top][2]['timing.accum_share']:.1f}% "
                     f"({top}, {passed[top][3]} passes)"])
    if patterns:
        lo, hi = min(n for n in patterns if n > 1), max(patterns)  # one point has no spacing
        rows.append(["Figure 4 patterns", f"least distance {P.min_distance(patterns[lo]):.3f} pixel at n = {lo} to "
                     f"{P.min_distance(patterns[hi]):.3f} at n = {hi}; star discrepancy {P.discrepancy(patterns[lo]):.3f} "
                     f"to {P.discrepancy(patterns[hi]):.3f}"])
    return rows


def readme(results: dict, patterns: dict) -> str:
    from archsim.analysis.report import headline_markdown

    rows = ["| figure | trace | image | what | command | archsim summary |", "|---|---|---|---|---|---|"]
    for name, fig, what, _ in TRACES:
        summary = results[name][0]
        rows.append(f"| {fig} | [`traces/{name}.jsonl`](../../traces/{name}.jsonl) | "
                    f"[`{name}.png`]({name}.png) | {what} | "
                    f"`archsim run {CONFIG} traces/{name}.jsonl -o out/{name}` | {_summary_cell(summary)} |")
    prow = ["| n | pattern | plot | min distance (torus, pixels) | discrepancy |", "|---|---|---|---|---|"]
    for n, p in patterns.items():
        prow.append(f"| {n} | [`traces/fig4-relaxation-{n}.npz`](../../traces/fig4-relaxation-{n}.npz) | "
                    f"[`fig4-relaxation-{n}.png`](fig4-relaxation-{n}.png) | {P.min_distance(p):.4f} | "
                    f"{P.discrepancy(p):.4f} |")
    return "\n".join([
        "# The paper's figures, as archsim makes them",
        "",
        "Generated by `python traces/make_figures.py` (do not edit by hand): it writes the traces",
        "`traces/fig*.jsonl` (+ `.npz`) with the generators of `archsim/generators/`, runs each on",
        f"`{CONFIG}` (`archsim.tools.run.run`, the same as `archsim run {CONFIG} TRACE -o DIR`) and copies",
        "`frame-0000.png` here as `<trace name>.png`. Every trace is 256x256 and deterministic",
        f"(seed {SEED}); put the images beside Figures 2, 3, 4, 6, 7, 9, 10, 11 and 12 of Haeberli and Akeley (1990).",
        "To run one trace yourself: `archsim run configs/vgx.toml traces/fig9-dof-23.jsonl -o out/fig9`.",
        "",
        *headline_markdown(headline(results, patterns)),
        "## Traces and images",
        "",
        *rows,
        "",
        "## Figure 4: relaxation sample patterns",
        "",
        "No trace: the patterns themselves (`archsim.generators.patterns.relaxation`, seed "
        f"{SEED}), saved as `.npz` (read with `patterns.load`) and plotted with `patterns.plot`. "
        "The paper's Figure 4 shows 1, 2, 3, 4, 5, 8, 16, 33 and 60; 23 (Figures 3, 8) and 66 "
        "(Figure 11) are the other counts the paper uses. All of them on one sheet: "
        "[`fig4-relaxation-all.png`](fig4-relaxation-all.png).",
        "",
        *prow,
        "",
        "## What differs from the paper",
        "",
        "- The scenes are reconstructions: the paper shows only images. The polygons of Figures 2 and 3",
        "  (`scenes.polygons`), the checkerboard of Figure 6 (`scenes.checkerboard`: 128 unit squares deep,",
        "  a finite board that ends about a pixel below the horizon), the moving square of Figure 7",
        "  (`scenes.motion_square`: a two-coloured square passing over a static post, above a grey bar) and the depth-of-field",
        "  scene of Figure 9 (`depth_of_field.dof_scene`: five squares at distances 2 to 13 over a",
        "  checkerboard floor, focus on the green one at 5) are archsim's, chosen to show each effect;",
        "  flat-shaded, unlit, 256x256 instead of the paper's photographed screens.",
        "- Figure 6 uses the relaxation patterns of Figure 4 at 1, 4, 16 and 64 samples. The box row weights",
        "  every pass 1 and returns 1/n; the Gaussian row is section 3.4's first way: the same pattern spread",
        "  evenly over 3x3 pixels (radius 1.5) and weighted by a Gaussian of sigma 0.5 pixel (pbrt's",
        "  default: the paper gives no sigma), the weights rounded to the VGX's 16 weight fraction bits and",
        "  summing to exactly 1. At n = 1 the one relaxation sample is the pixel centre and both rows are",
        "  the point-sampled image. The VGX buffer keeps no bits below the colour LSB, so each pass's",
        "  c * w is rounded to whole LSBs: with the unequal Gaussian weights the inside of a white square",
        "  can come back a few LSBs short of 255 (253 at 16 samples, 255 at 64); the box row is exact.",
        "- The VGX snaps vertices to a 1/8-pixel grid (`geometry.subpixel_bits = 3`), so sub-pixel offsets",
        "  are resolved only to about 1/8 pixel: at 64 samples some of the pattern's points land on the",
        "  same snapped positions. That is the modelled hardware, not a bug.",
        "- Every image is the trace's one displayed frame (`frame-0000.png`, top row first), the",
        "  framebuffer's RGB; the numbers in the summaries are archsim's unit counters for the whole run.",
        "- Figure 7 is regular shutter times (the paper does not say how its 23 were chosen); Figure 9",
        "  uses 23 relaxation points mapped onto a circular lens (Figure 8's count; the paper's pattern",
        "  for the lens is not given) plus a jittered sub-pixel offset per pass, the two patterns each in",
        "  an order of its own (`patterns.in_own_order`) so that a pass's lens and sub-pixel offsets are",
        "  not paired in the patterns' cell order.",
        "- Figure 10 is a reconstruction too: one square occluder over a plane, the light a square",
        "  sampled at 23 relaxation points; shadows are planar projections through the stencil planes.",
        "- Figure 11 is a reconstruction: Figure 10's ground and square light, with the red occluder at",
        "  distance 6 moving 0.2 window widths along x over the shutter, a blue square at 4 and a green",
        "  one at 8.5, all casting planar projected shadows (`all_at_once.write_all_at_once`). Each of",
        "  the 66 passes takes its sub-pixel offset, time, lens point and light point from its own",
        "  pattern: relaxation with seeds 0, 1 and 2 for the sub-pixel, lens (disc, radius 0.1, focus",
        "  at 6) and light points, each put in an order of its own, and the paper's equal time steps;",
        "  sub-pixel and lens offsets go into one genwindow matrix. Weight 1, return 1/66.",
        "- Figure 12 is a reconstruction: the paper's environment-mapped image is a photograph of an",
        "  unnamed scene. Here two mirrored spheres stand on a checker floor (`environment.write_environment`):",
        "  the near one (distance 6, in focus) moves 0.15 window widths along x over the shutter, the far one",
        "  (distance 10) is static and out of focus. Both are environment-mapped by sphere-map texture",
        "  generation with a procedural sphere map (`textures.sphere_environment`: a sky gradient over a",
        "  brown ground, a sun, a red and a cyan lamp; no image data is read), modulated by their lit",
        "  colour; the floor's procedural checker texture is mipmapped (linear_mipmap_linear). Each of the",
        "  24 passes has its own time (equal steps), lens point (relaxation, seed 1, disc of radius 0.06)",
        "  and sub-pixel offset (relaxation, seed 0), each pattern in an order of its own, as Figure 11's;",
        "  weight 1, return 1/24. Texture timing is configs/vgx.toml's image-engine texture costs.",
        "",
    ])


def main() -> None:
    t = time.perf_counter()
    folder = ROOT / "traces"
    write_traces(folder)
    print(f"traces written in {time.perf_counter() - t:.1f} s", flush=True)
    render(folder)
    print(f"{COMMAND}: done in {time.perf_counter() - t:.1f} s")


if __name__ == "__main__":
    main()
