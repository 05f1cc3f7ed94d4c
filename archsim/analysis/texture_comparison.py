"""The texture-antialiasing sweep's own findings: mipmapping in one pass against supersampling by accumulation.

reports/make_reports.py gives report() (archsim/analysis/report.py) lead_blocks as `lead`: a table of
findings computed from the sweep's points and one figure of frame time and error against passes for
each method, placed right after the report's generic headline. A point's method follows from its
options (the texture-antialias technique, archsim/generators/texture_antialias.py):
- "mipmapping": filter linear_mipmap_linear (or any mipmap filter), 1 pass;
- "supersampling": filter nearest, N passes at jittered sub-pixel offsets, accumulated;
- "both": a mipmap filter with N > 1 passes.
The crossing (how many supersampling passes match mipmapping's error, and what they cost) is read off
the supersampling points by interpolating log error against log passes, and frame time linearly in
passes, between the two points that bracket mipmapping's error; none when no point reaches it.
"""

from __future__ import annotations

import math
from pathlib import Path

from archsim.analysis.report import Point, _figure, _ms, plain_log_axis, series_style

TECHNIQUE = "texture-antialias"
METHODS = ("mipmapping", "supersampling", "both")
LABELS = {"mipmapping": "mipmapping (linear_mipmap_linear), one pass",
          "supersampling": "supersampling: nearest texels, N jittered passes accumulated",
          "both": "both: mipmapped passes, N jittered passes accumulated"}


def method_of(p: Point) -> str | None:
    if p.technique != TECHNIQUE or not p.error:
        return None
    mip = "mipmap" in p.options.get("filter", "nearest")
    if not mip:
        return "supersampling" if p.options.get("filter", "nearest") == "nearest" else None
    return "mipmapping" if p.samples == 1 else "both"


def by_method(points: list[Point]) -> dict[str, list[Point]]:
    out: dict[str, list[Point]] = {m: [] for m in METHODS}
    for p in points:
        m = method_of(p)
        if m is not None:
            out[m].append(p)
    for v in out.values():
        v.sort(key=lambda p: p.samples)
    return out


def crossing(series: list[Point], target: float) -> tuple[float, float] | None:
    """(passes, frame seconds) at which the series' rmse falls to target, interpolated (module docstring)."""
    for a, b in zip(series, series[1:]):
        ea, eb = a.error["rmse"], b.error["rmse"]
        if ea >= target >= eb and ea > eb:
            f = (math.log(ea) - math.log(target)) / (math.log(ea) - math.log(eb))
            n = math.exp(math.log(a.samples) + f * (math.log(b.samples) - math.log(a.samples)))
            secs = a.seconds + (n - a.samples) / (b.samples - a.samples) * (b.seconds - a.seconds)
            return n, secs
    return None


def findings(points: list[Point]) -> list[list[str]]:
    """The table's rows (finding, measured)."""
    m = by_method(points)
    rows = []
    if m["mipmapping"]:
        p = m["mipmapping"][0]
        rows.append(["mipmapping, one pass", f"{_ms(p.seconds)} ms a frame; {p.error['rmse']:.2f} levels rms "
                     f"({p.error['edge_rmse']:.2f} at the {p.error['edge_pixels']} pixels that mix colours), "
                     f"max {p.error['max_error']:.0f}"])
    for name in ("supersampling", "both"):
        if m[name]:
            rows.append([LABELS[name].split(":")[0], "; ".join(
                f"{p.samples} pass{'es' if p.samples > 1 else ''}: {_ms(p.seconds)} ms, {p.error['rmse']:.2f} rms"
                for p in m[name])])
    if m["mipmapping"] and m["supersampling"]:
        mip = m["mipmapping"][0]
        cross = crossing(m["supersampling"], mip.error["rmse"])
        last = m["supersampling"][-1]
        if cross:
            n, secs = cross
            rows.append(["supersampling passes for mipmapping's error",
                         f"about {n:.1f} passes ({_ms(secs)} ms a frame, {secs / mip.seconds:.1f}x mipmapping's)"])
        else:
            rows.append(["supersampling passes for mipmapping's error",
                         f"not reached by {last.samples} passes ({last.error['rmse']:.2f} rms)"])
        lower = [p for p in m["supersampling"] if p.error["rmse"] < mip.error["rmse"]]
        if lower:
            best = lower[-1]
            rows.append(["error at the most passes", f"{best.samples} nearest passes: {best.error['rmse']:.2f} rms, "
                         f"{mip.error['rmse'] / best.error['rmse']:.1f}x under mipmapping's for "
                         f"{best.seconds / mip.seconds:.1f}x its frame time"])
    if m["mipmapping"] and m["both"]:
        mip, top = m["mipmapping"][0], m["both"][-1]
        rows.append(["mipmapped passes accumulated", f"{top.samples} passes: {top.error['rmse']:.2f} rms, "
                     f"{'above' if top.error['rmse'] > mip.error['rmse'] else 'below'} the one mipmapped pass's "
                     f"{mip.error['rmse']:.2f}"])
    bounds = [p.error.get("reference", {}).get("error_bound") for ps in m.values() for p in ps]
    bounds = [b for b in bounds if b is not None]
    if bounds:
        rows.append(["the reference's own error", f"{max(bounds):.2f} levels rms (two independent sampled halves of "
                     "the float64 box-filtered floor, archsim/analysis/texture_reference.py)"])
    return rows


def figure(points: list[Point]):
    """(fig, caption): frame time and error against passes, one line per method, mipmapping's one pass
    a marker with its error drawn across as a dashed line."""
    m = by_method(points)
    fig = _figure(11.0, 4.5)
    ax_t, ax_e = fig.add_subplot(1, 2, 1), fig.add_subplot(1, 2, 2)
    for i, name in enumerate(METHODS):
        ps = m[name]
        if not ps:
            continue
        style = {**series_style(i), "label": LABELS[name]}
        ns = [p.samples for p in ps]
        ax_t.plot(ns, [1e3 * p.seconds for p in ps], **style)
        ax_e.plot(ns, [p.error["rmse"] for p in ps], **style)
        if name == "mipmapping":
            ax_e.axhline(ps[0].error["rmse"], color=style["color"], linestyle=":", linewidth=1)
    for ax, what in ((ax_t, "modelled frame time, ms"), (ax_e, "RMS error against the reference, 8-bit levels")):
        ax.set_xscale("log")
        ax.set_yscale("log")
        plain_log_axis(ax.xaxis)
        plain_log_axis(ax.yaxis)
        ax.set_xlabel("passes accumulated (samples per pixel)")
        ax.set_ylabel(what)
        ax.grid(True, which="major", alpha=0.3)
    ax_t.set_title("Frame time against passes", fontsize=10)
    ax_e.set_title("Error against passes (dotted: mipmapping's one pass)", fontsize=10)
    ax_e.legend(fontsize=8, loc="upper right")
    fig.tight_layout()
    configs = sorted({Path(p.config).name for ps in m.values() for p in ps})
    size = next((p.options.get("size") for ps in m.values() for p in ps), "?")
    return fig, (f"Texture antialiasing two ways on {', '.join(configs)} at {size}x{size}: the checker floor "
                 "(texture-antialias) mipmapped in one pass, against supersampled by accumulating nearest-sampled "
                 "passes at jittered sub-pixel offsets (and both together). Left: modelled frame time; right: "
                 "RMS error over every pixel and RGB component against the float64 box-filtered floor.")


NOTE = ("Computed from the sweep's points (archsim/analysis/texture_comparison.py). Supersampling's error falls "
        "with the passes toward the box-filtered floor that the reference is; mipmapping's is mostly bias, which "
        "more passes do not remove: its level of detail takes the larger of the texture's derivatives "
        "(archsim/units/texture.py, the bound OpenGL allows), so the floor, minified far more along its depth "
        "than across, is blurred across as much as along, and magnified checks near the eye are softened by "
        "the linear filter. Accumulating jittered mipmapped passes adds a pixel-wide box filter on top of that "
        "blur (the 'mipmapped passes accumulated' row). Frame times are the model's, with the image engines' "
        "texture costs of configs/vgx.toml.")


def lead_blocks(points: list[Point]) -> list:
    """The blocks report() puts after its headline: the findings table and the figure."""
    rows = findings(points)
    if not rows:
        return []
    return [("table", "Mipmapping against supersampling", ["finding", "measured"], rows, NOTE),
            ("figures", "Mipmapping against supersampling: frame time and error against passes", [figure(points)])]
