"""`archsim report DIR`: one page on a finished (or part-finished) sweep, in HTML and in Markdown.

Reads what archsim sweep wrote (DIR/sweep.json, DIR/points/<key>/result.json and frames) and makes,
with matplotlib:
- frame time and frames/s against samples per pixel, per config and scene: bars of the busy time of
  each unit group (the host; geometry engine; setup = vertex reorganizer + poly engine; spans = area
  engine + the busiest span processor; the busiest image engine; and the time the accumulation ops add
  to the end of the work), with the frame time drawn over them. The groups run concurrently in the
  pipeline, so their bars may add up to more than the frame: where they do, that is the overlap;
- error against samples per pattern and filter on log-log axes, with each series' fitted slope beside
  the theoretical one (about -0.5 for random samples, -0.75 for jittered and relaxed ones at edges:
  the edge-pixel RMSE is what the theory is about, so that is what is fitted);
- speed against error: every point, frame time against RMSE, with the Pareto front;
- utilization of every unit and bandwidth per memory, for the largest sample count of each config;
- image strips: the same scene at each sample count beside its reference and the error map;
- where the points antialias by more than one method (a sweep that crosses raster.samples, a
  multisample framebuffer, with passes): each point's method and effective samples per pixel come
  from its resolved config (config.resolved.toml's raster.samples) and its options (the pass count;
  single_pass = true is one pass): point sampling (1 sample, 1 pass), multisample (raster.samples > 1,
  1 pass), accumulation (1 sample, passes > 1) and both (more of each); effective samples =
  raster.samples x passes are the samples axis of every plot (for a sweep without a multisample
  framebuffer they are the passes, as before). Then, per scene: frame time and RMSE against effective
  samples, one series per method and config; per scene and config the Pareto front over the methods;
  a table of where each method wins (fastest and least error at each sample count, the front), memory
  per pixel (bytes of colour, z, stencil, sample memory and accumulation buffer, from the resolved
  config and stats.json's run.sample_memory) and bandwidth per frame (stats.json's bytes moved per
  memory); and the headline counts each method's wins.
Every figure's caption names the config and the trace (technique and options) that made it. Several
sweep folders make one page over all their points (report(), `archsim report DIR DIR ...`).
index.html embeds its images (one self-contained file); report.md links the PNGs beside it.
"""

from __future__ import annotations

import base64
import html
import io
import json
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from archsim.core.errors import OutputError
from archsim.core.outputs import atomic_write, read_png, write_text

VARIED = ("pattern", "filter", "shutter", "subpixel_pattern", "lens_pattern", "light_pattern", "seed")  # options a Pareto plot compares
THEORY = {"random": -0.5, "gaussian": -0.5, "jittered": -0.75, "relaxation": -0.75, "regular": -0.5}
THEORY_NOTE = ("theory at edges: random (and Gaussian-distributed) samples -0.5; jittered and relaxation "
               "-0.75 (Mitchell's stratification bound); a regular grid's worst case -0.5 (one row of a "
               "sqrt(n) grid flips)")
GROUPS = ("host", "geometry", "setup", "spans", "image engines", "accumulation")
# A point's antialiasing method, from (raster.samples > 1, passes > 1): samples stored per pixel in one
# pass (a multisample framebuffer), passes integrated in the accumulation buffer, or both at once.
METHODS = {(False, False): "point sampling", (True, False): "multisample", (False, True): "accumulation",
           (True, True): "both"}
METHOD_OPTIONS = ("single_pass", "interleave")  # options that say how a method places its samples, not the scene


@dataclass
class Point:
    key: str
    config: str
    overrides: list
    technique: str
    options: dict
    timing: dict
    totals: dict
    error: dict | None
    frames: list[Path]
    meta: dict
    machine: dict = field(default_factory=dict)  # the resolved config as run (config.resolved.toml), {} if absent
    folder: Path | None = None  # the sweep folder the point's results are in (DIR/points/<key>/)

    @property
    def passes(self) -> int:
        """Passes accumulated into the displayed frame: the technique's pass count (samples, frames for
        motion blur, window for the moving average), 1 for a single pass (single_pass = true)."""
        if self.options.get("single_pass"):
            return 1
        for k in ("samples", "frames", "window"):
            if k in self.options:
                return int(self.options[k])
        return int(self.meta.get("samples", 1))

    @property
    def raster_samples(self) -> int:
        """The machine's samples per pixel (raster.samples of the resolved config; 1: point sampling)."""
        return int(self.machine.get("raster", {}).get("samples", 1))

    @property
    def samples(self) -> int:
        """Effective samples per pixel: raster.samples x passes (the passes alone on a point-sampled
        machine, as every sweep without a multisample framebuffer has it)."""
        return self.raster_samples * self.passes

    @property
    def method(self) -> str:
        """How the point antialiases, from raster.samples and passes (METHODS)."""
        return METHODS[(self.raster_samples > 1, self.passes > 1)]

    @property
    def seconds(self) -> float:
        """Modelled seconds per displayed frame."""
        n = max(1, len(self.frames))
        return self.timing["timing.seconds"] / n

    def rest(self, *leave_out: str) -> str:
        """The options but those named, as canonical JSON (a grouping key); leaving out "samples" leaves
        out every technique's pass count (frames for motion blur, window for the moving average, and
        single_pass, the one pass of a multisample framebuffer)."""
        leave = set(leave_out) | ({"frames", "window", "single_pass"} if "samples" in leave_out else set())
        return json.dumps({k: v for k, v in self.options.items() if k not in leave}, sort_keys=True)

    def series_key(self, *leave_out: str) -> tuple:
        """Config, technique, overrides and the options but those named: the points of one series."""
        return (self.config, self.technique, tuple(self.overrides), self.rest(*leave_out))

    def label(self, *leave_out: str) -> str:
        opts = json.loads(self.rest(*leave_out))
        parts = [f"{k}={v}" for k, v in sorted(opts.items())]
        parts += [f"--set {o}" for o in self.overrides]
        return ", ".join(parts)

    def trace_text(self, *leave_out: str) -> str:
        """What the point ran: the technique and its options, or the given trace's path."""
        if self.technique == "trace":
            return self.options["trace"]
        return f"{self.technique} {self.label(*leave_out)}".rstrip()

    def busy_seconds(self) -> dict[str, float]:
        """Busy seconds per unit group (see the module docstring), per displayed frame: each unit's busy
        share of the run times the run's seconds (every unit counts in its own clock)."""
        t, n = self.timing, max(1, len(self.frames))
        seconds = t["timing.seconds"]

        def busy(prefix):
            vals = [v for k, v in t.items() if k.startswith(prefix) and k.endswith(".utilization")]
            return max(vals) * seconds if vals else 0.0

        groups = {"host": busy("host."), "geometry": busy("geometry_engine."),
                  "setup": busy("vertex_reorganizer.") + busy("poly_engine."),
                  "spans": busy("area_engine.") + busy("span_processor["),
                  "image engines": busy("image_engine["),
                  "accumulation": t.get("timing.accum_seconds", 0.0)}
        return {g: s / n for g, s in groups.items()}


def _read_json(path: Path, what: str) -> dict:
    """A JSON object archsim wrote (sweep.json, result.json); ReportError naming the file if it is
    unreadable, not JSON or not an object."""
    from archsim.core.errors import ReportError, read_user_file

    try:
        doc = json.loads(read_user_file(path, str(path), what, ReportError))
    except ValueError as e:
        raise ReportError(f"{path}: not valid JSON ({e}); the {what} file is damaged") from None
    if not isinstance(doc, dict):
        raise ReportError(f"{path}: expected a JSON object, the {what} file is damaged")
    return doc


def _field(doc: dict, path: Path, key: str, kind: type, what: str):
    value = doc.get(key)
    if not isinstance(value, kind):
        from archsim.core.errors import ReportError

        raise ReportError(f"{path}: \"{key}\": expected {'an object' if kind is dict else 'a list' if kind is list else 'a string'}"
                          f", got {json.dumps(value)[:40]}; the {what} file is damaged")
    return value


def _resolved_config(path: Path) -> dict:
    """The machine a point ran (config.resolved.toml, as run_point writes it); {} if it is not there
    (results of an older archsim), which reads as point sampling (raster.samples 1)."""
    import tomllib

    from archsim.core.errors import ReportError

    if not path.exists():
        return {}
    try:
        return tomllib.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError) as e:
        raise ReportError(f"{path}: cannot read the point's resolved config ({e}); the result is damaged") from None


def load(folder: Path) -> tuple[dict, list[Point]]:
    """The sweep's spec and its finished points (those with a result.json), in sweep order."""
    folder = Path(folder)
    spec_path = folder / "sweep.json"
    if not spec_path.exists():
        raise OutputError(f"{folder}: not an archsim sweep folder (no sweep.json; run `archsim sweep` first)")
    spec = _read_json(spec_path, "sweep")
    points = []
    for i, entry in enumerate(_field(spec, spec_path, "points", list, "sweep")):
        key = entry.get("key") if isinstance(entry, dict) else entry
        if not isinstance(key, str) or not key or "/" in key or key.startswith("."):
            from archsim.core.errors import ReportError

            raise ReportError(f"{spec_path}: points[{i}]: expected a point's key, got {json.dumps(entry)[:40]}; "
                              f"the sweep file is damaged")
        res = folder / "points" / key / "result.json"
        if not res.exists():
            continue
        r = _read_json(res, "result")
        p = _field(r, res, "point", dict, "result")
        for name in ("config", "technique"):
            _field(p, res, name, str, "result")
        frames = r.get("frames", [])
        if not isinstance(frames, list) or not all(isinstance(f, str) for f in frames):
            frames = _field({}, res, "frames", list, "result")
        points.append(Point(key=_field(r, res, "key", str, "result"), config=p["config"],
                            machine=_resolved_config(res.parent / "config.resolved.toml"), folder=folder,
                            overrides=list(p.get("overrides", [])), technique=p["technique"],
                            options=dict(p.get("options", {})), timing=_field(r, res, "timing", dict, "result"),
                            totals=_field(r, res, "totals", dict, "result"), error=r.get("error"),
                            meta=r.get("trace", {}).get("meta", {}) if isinstance(r.get("trace"), dict) else {},
                            frames=[res.parent / f for f in frames]))
    return spec, points


# ---------------------------------------------------------------------------------------- figures

def _figure(width=8.0, height=4.5):
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(width, height), dpi=90)
    FigureCanvasAgg(fig)
    return fig


def plain_log_axis(axis) -> None:
    """Plain numbers (1, 2, 5, 10, 0.5) as a log axis's major tick labels, no minor labels: matplotlib's
    default 10^k labels leave most log axes of a few decades with one or two labels."""
    from matplotlib.ticker import FuncFormatter, LogLocator, NullFormatter

    axis.set_major_locator(LogLocator(base=10.0, subs=(1.0, 2.0, 5.0)))  # 1, 2, 5, 10, 20, ...: a label
    axis.set_major_formatter(FuncFormatter(lambda v, _: f"{v:g}"))    # even on an axis under a decade
    axis.set_minor_formatter(NullFormatter())


COLOURS = ("tab:blue", "tab:orange", "tab:green", "tab:red", "tab:purple", "tab:brown", "tab:pink", "tab:gray",
           "tab:olive", "tab:cyan")
MARKERS = ("o", "s", "^", "v", "D", "P", "X", "<", ">", "*", "h", "p", "d")
LINES = ("-", "--", "-.", ":", (0, (5, 1, 1, 1)))


def series_style(i: int) -> dict:
    """Line and marker keywords of the i-th series of a plot: colour, marker and line style each from
    its own cycle (10, 13 and 5 long: no two of the first 130 series look alike, and series that share
    a colour differ in marker and line)."""
    return {"color": COLOURS[i % len(COLOURS)], "marker": MARKERS[i % len(MARKERS)],
            "linestyle": LINES[(i // len(COLOURS)) % len(LINES)] if i >= len(COLOURS) else LINES[i % len(LINES)]}


def _series(points: list[Point], *by: str) -> dict[tuple, list[Point]]:
    """Points grouped by config, technique, overrides and every option except those in `by` (the
    ones that vary along a series), each group sorted by samples."""
    out: dict[tuple, list[Point]] = {}
    for p in points:
        out.setdefault(p.series_key(*by), []).append(p)
    for v in out.values():
        v.sort(key=lambda p: p.samples)
    return out


def one_pattern(points: list[Point], preferred: str = "jittered") -> list[Point]:
    """The points of one sample pattern per config, trace and filter (the preferred one where the sweep
    has it): the timing hardly depends on where the samples lie, and one image strip per filter is
    enough to see it; the error plots and the table keep every pattern."""
    groups: dict[tuple, set] = {}
    for p in points:
        groups.setdefault(p.series_key("samples", "pattern"), set()).add(p.options.get("pattern"))
    keep = []
    for p in points:
        have = groups[p.series_key("samples", "pattern")]
        chosen = preferred if preferred in have else sorted(have, key=str)[0]
        if p.options.get("pattern") == chosen:
            keep.append(p)
    return keep


def _caption_of(ps: list[Point]) -> str:
    p = ps[0]
    return f"config {p.config}; trace: {p.trace_text('samples')}"


def throughput_figures(points: list[Point]):
    """(fig, caption) per series over samples: busy time per unit group, frame time and frames/s."""
    out = []
    for ps in _series(points, "samples").values():
        if len(ps) < 2:
            continue
        fig = _figure()
        ax = fig.add_subplot(1, 1, 1)
        x = np.arange(len(ps))
        width = 0.8 / len(GROUPS)
        for g, name in enumerate(GROUPS):
            ax.bar(x + (g - (len(GROUPS) - 1) / 2) * width, [1e3 * p.busy_seconds()[name] for p in ps], width,
                   label="accumulation ops (time added)" if name == "accumulation" else f"{name} busy")
        ax.plot(x, [1e3 * p.seconds for p in ps], "k-o", label="frame time")
        ax.set_xticks(x, [str(p.samples) for p in ps])
        ax.set_xlabel(samples_axis(ps))
        ax.set_ylabel("modelled ms per frame")
        fps = ax.twinx()
        fps.plot(x, [1 / p.seconds if p.seconds else 0 for p in ps], "r--s", label="frames/s")
        fps.set_ylabel("frames/s", color="tab:red")
        fps.set_yscale("log")
        plain_log_axis(fps.yaxis)
        ax.legend(loc="upper left", fontsize=8)
        ax.set_title(f"Frame time against samples: {Path(ps[0].config).name}", fontsize=10)
        fig.tight_layout()
        out.append((fig, "Frame time (line) and the busy time of each unit group (bars; they overlap in the "
                    f"pipeline) against samples. {_caption_of(ps)}"))
    return out


def comparison_figures(points: list[Point]):
    """Where the sweep has several configs: frame time against samples, one line per config, per
    trace (e.g. hardware against software accumulation: vgx against vgx-base)."""
    configs = sorted({p.config for p in points})
    if len(configs) < 2:
        return []
    traces: dict[tuple, dict[str, list[Point]]] = {}
    for p in points:
        key = (p.technique, tuple(p.overrides), p.rest("samples"))
        traces.setdefault(key, {}).setdefault(p.config, []).append(p)
    out = []
    for (technique, _, opts), by_config in traces.items():
        if sum(len(v) > 1 for v in by_config.values()) < 2:
            continue
        fig = _figure(7, 4)
        ax = fig.add_subplot(1, 1, 1)
        for i, (config, ps) in enumerate(sorted(by_config.items())):
            ps.sort(key=lambda p: p.samples)
            ax.plot([p.samples for p in ps], [1e3 * p.seconds for p in ps], label=Path(config).name, **series_style(i))
        ax.set_xscale("log", base=2)
        ax.set_yscale("log")
        plain_log_axis(ax.xaxis)
        plain_log_axis(ax.yaxis)
        ax.set_xlabel(samples_axis(points))
        ax.set_ylabel("modelled ms per frame")
        ax.legend(fontsize=8)
        ax.set_title("Frame time against samples, per architecture", fontsize=10)
        fig.tight_layout()
        ratios = []
        for config, ps in sorted(by_config.items()):
            ratios.append(f"{Path(config).name} {1e3 * ps[-1].seconds:.1f} ms at {ps[-1].samples}")
        out.append((fig, f"Frame time against samples for each config ({'; '.join(ratios)}). configs "
                    f"{', '.join(sorted(by_config))}; trace: {technique} {opts}"))
    return out


def trace_figures(points: list[Point]):
    """A sweep of given traces: each trace's modelled time per frame on each config, side by side."""
    given = [p for p in points if p.technique == "trace"]
    traces = sorted({p.options["trace"] for p in given})
    configs = sorted({p.config for p in given})
    if not given:
        return []
    fig = _figure(7, 4)
    ax = fig.add_subplot(1, 1, 1)
    width = 0.8 / len(configs)
    seconds = {(p.options["trace"], p.config): p.seconds for p in given if not p.overrides}
    x = np.arange(len(traces))
    for i, config in enumerate(configs):
        ax.bar(x + (i - (len(configs) - 1) / 2) * width, [1e3 * seconds.get((t, config), 0) for t in traces], width,
               label=Path(config).name)
    ax.set_xticks(x, [Path(t).stem for t in traces])
    ax.set_xlabel("trace")
    ax.set_ylabel("modelled ms per frame")
    ax.set_yscale("log")
    plain_log_axis(ax.yaxis)
    ax.legend(fontsize=8, title="config")
    ax.set_title("Frame time of each trace, per architecture", fontsize=10)
    fig.tight_layout()
    each = "; ".join(f"{Path(t).stem}: " + ", ".join(f"{1e3 * seconds[t, c]:.3f} ms on {Path(c).name}"
                                                     for c in configs if (t, c) in seconds) for t in traces)
    return [(fig, f"Modelled time per displayed frame of each given trace on each config, without overrides "
             f"({each}). configs {', '.join(configs)}; traces {', '.join(traces)}")]


MIN_FIT_POINTS = 4  # a slope through fewer points says little (and through 2, nothing about its spread)
# two-sided 95% points of Student's t for 1..30 degrees of freedom (then 1.96)
_T95 = (12.706, 4.303, 3.182, 2.776, 2.571, 2.447, 2.365, 2.306, 2.262, 2.228, 2.201, 2.179, 2.160, 2.145, 2.131,
        2.120, 2.110, 2.101, 2.093, 2.086, 2.080, 2.074, 2.069, 2.064, 2.060, 2.056, 2.052, 2.048, 2.045, 2.042)


@dataclass(frozen=True)
class SlopeFit:
    slope: float
    ci95: float  # half-width of the slope's 95% confidence interval (Student's t, n - 2 degrees of freedom)
    points: int

    def text(self) -> str:
        return f"{self.slope:.2f} ± {self.ci95:.2f}"

    def agrees(self, theory: float) -> bool:
        return abs(self.slope - theory) <= self.ci95


def fit_slope(samples, errors) -> SlopeFit | None:
    """Least-squares slope of log(error) against log(samples) over the points with error > 0, with its
    95% confidence interval; None with fewer than MIN_FIT_POINTS such points."""
    pts = [(math.log(s), math.log(e)) for s, e in zip(samples, errors) if e and e > 0 and s > 0]
    if len(pts) < MIN_FIT_POINTS:
        return None
    x, y = np.array(pts).T
    slope, icpt = np.polyfit(x, y, 1)
    resid = y - (slope * x + icpt)
    dof = len(x) - 2
    se = math.sqrt(float(resid @ resid) / dof / float(((x - x.mean()) ** 2).sum()))
    t = _T95[dof - 1] if dof <= len(_T95) else 1.96
    return SlopeFit(float(slope), t * se, len(x))


def why_not(fit: SlopeFit | None, theory: float | None, config_path: str) -> str:
    """Why a fit disagrees with its theory, where this machine says why: a slope flatter than theory on a
    machine that snaps vertices to a sub-pixel grid (the sample offsets that grid can tell apart run out:
    past grid**2 samples a pixel more samples no longer move the edges); else that it disagrees."""
    if fit is None or theory is None or fit.agrees(theory):
        return ""
    if fit.slope > theory:
        try:
            from archsim.core.config import load_config

            bits = load_config(config_path).geometry.subpixel_bits
        except Exception:  # a config that no longer loads: say only that it disagrees
            bits = None
        if bits is not None:
            grid = 1 << bits
            return (f"flatter than theory: the machine snaps vertices to a 1/{grid}-pixel grid "
                    f"(geometry.subpixel_bits = {bits}), so an edge can sit in only {grid} places per pixel on each "
                    f"axis and the error stops falling as samples approach {grid * grid}")
    return "steeper than theory" if fit.slope < theory else "flatter than theory"


def _ms(seconds: float) -> str:
    """Milliseconds to three figures, in plain digits however large."""
    ms = 1e3 * seconds
    return f"{ms:.3g}" if ms < 1000 else f"{ms:,.0f}"


def error_figures(points: list[Point], base: Path | None = None):
    """One log-log plot per config and scene: edge RMSE against samples per pattern and filter."""
    with_err = [p for p in points if p.error and p.error.get("edge_rmse") is not None]
    out = []
    groups: dict[tuple, list[Point]] = {}
    for p in with_err:
        scene = p.rest("samples", *VARIED)
        groups.setdefault((p.config, p.technique, tuple(p.overrides), scene), []).append(p)
    slopes = []
    for (config, technique, overrides, scene), ps in groups.items():
        fig = _figure(8.5, 5.0)
        ax = fig.add_subplot(1, 1, 1)
        for i, (key, series) in enumerate(_series(ps, "samples").items()):
            if len(series) < 2:
                continue
            s = [p.samples for p in series]
            e = [p.error["edge_rmse"] for p in series]
            pattern = series[0].meta.get("pattern", series[0].options.get("pattern", series[0].options.get("shutter", "")))
            filt = series[0].meta.get("filter", "")  # as the trace used them (antialias); the other techniques have none
            fit = fit_slope(s, e)
            theory = THEORY.get(pattern) if technique == "antialias" else None
            note = why_not(fit, theory, str(Path(config) if base is None or Path(config).is_absolute()
                                            else Path(base) / config))
            label = (", ".join(f"{k}={series[0].options[k]}" for k in VARIED if k in series[0].options and k != "seed")
                     or "its default patterns") if technique != "antialias" else f"{pattern}, {filt}"
            slopes.append({"config": config, "trace": f"{technique} {_brief(scene)}",
                           "pattern": pattern if technique == "antialias" else label,
                           "filter": filt, "slope": None if fit is None else fit.slope,
                           "ci95": None if fit is None else fit.ci95, "theory": theory, "samples": s, "edge_rmse": e,
                           "why": note})
            ax.plot(s, e, ms=4, lw=1.2, **series_style(i),
                    label=f"{label}: slope " + ("(fewer than 4 points)" if fit is None else fit.text())
                    + (f" (theory {theory})" if theory is not None else ""))
        if not ax.lines:  # no series of two points or more: an empty plot would say nothing
            continue
        ax.set_xscale("log")
        ax.set_yscale("log")
        plain_log_axis(ax.xaxis)
        plain_log_axis(ax.yaxis)
        ax.set_xlabel(samples_axis(ps))
        ax.set_ylabel("edge-pixel RMSE (8-bit levels)")
        ax.legend(fontsize=6.5, ncol=2 if len(ax.lines) > 7 else 1)
        ax.set_title(f"Error against samples: {Path(config).name}, {_brief(scene)}", fontsize=9)
        fig.tight_layout()
        out.append((fig, f"Edge-pixel RMSE against samples, log-log, per series, with the least-squares slope and its "
                    f"95% confidence interval (fitted through {MIN_FIT_POINTS} points or more)"
                    + (f" ({THEORY_NOTE})" if technique == "antialias" else "")
                    + f". config {config}; trace: {technique} {_brief(scene)}"))
    return out, slopes


def _brief(options_json: str) -> str:
    """A JSON object of options as k=v text."""
    return ", ".join(f"{k}={v}" for k, v in sorted(json.loads(options_json).items()))


def pareto_front(xs, ys) -> list[int]:
    """Indices of the points no other point beats in both (smaller is better), by x."""
    order = sorted(range(len(xs)), key=lambda i: (xs[i], ys[i]))
    front, best = [], math.inf
    for i in order:
        if ys[i] < best:
            front.append(i)
            best = ys[i]
    return front


def pareto_plot(ps: list[Point], kind, title: str, order=None):
    """One speed-against-error plot: every point's frame time against its RMSE, one marker per kind(p)
    (a tuple of strings, joined for the legend; styled in the order of `order`, a list of kinds, else
    sorted), its effective sample count beside it, and the dashed Pareto front. Returns (fig, the
    front's indices into ps)."""
    fig = _figure()
    ax = fig.add_subplot(1, 1, 1)
    xs = [1e3 * p.seconds for p in ps]
    ys = [p.error["rmse"] for p in ps]
    kinds = {kind(p) for p in ps}
    for i, k in enumerate(sorted(kinds) if order is None else [k for k in order if k in kinds]):
        sel = [i for i, p in enumerate(ps) if kind(p) == k]
        style = series_style(i)
        ax.scatter([xs[i] for i in sel], [ys[i] for i in sel], s=22, color=style["color"], marker=style["marker"],
                   label=" ".join(v for v in k if v))
    for i, p in enumerate(ps):  # the sample count beside every point
        ax.annotate(str(p.samples), (xs[i], ys[i]), textcoords="offset points", xytext=(4, 3), fontsize=6)
    front = pareto_front(xs, ys)
    ax.plot([xs[i] for i in front], [ys[i] for i in front], "k--", lw=1, label="Pareto front")
    ax.set_xscale("log")
    ax.set_yscale("log")
    plain_log_axis(ax.xaxis)
    plain_log_axis(ax.yaxis)
    ax.set_xlabel("modelled ms per frame")
    ax.set_ylabel("RMSE (8-bit levels)")
    ax.legend(fontsize=6, ncol=2)
    ax.set_title(title, fontsize=10)
    fig.tight_layout()
    return fig, front


def pareto_figures(points: list[Point]):
    """Per trace (technique and the options other than samples, pattern, filter and seed): every
    point's frame time against its RMSE, with the Pareto front."""
    with_err = [p for p in points if p.error and p.error.get("rmse") is not None]
    traces: dict[tuple, list[Point]] = {}
    for p in with_err:
        rest = p.rest("samples", "frames", "window", *VARIED)
        traces.setdefault((p.technique, rest), []).append(p)
    out = []
    for (technique, rest), ps in traces.items():
        kind = lambda p: (Path(p.config).name, *(str(p.options.get(k, "")) for k in VARIED))  # noqa: E731
        fig, front = pareto_plot(ps, kind, f"Speed against error: {_brief(rest)}")
        best = ", ".join("/".join(str(ps[i].options[k]) for k in VARIED if k in ps[i].options) + f"@{ps[i].samples}"
                         for i in front)
        configs = ", ".join(sorted({p.config for p in ps}))
        out.append((fig, f"Every point's frame time against its RMSE (each against its technique's reference: for "
                    f"antialiasing that of its own filter, the box or the Gaussian the other three estimate; else the "
                    f"integral over what the technique varies), its sample count beside it; the dashed line joins the "
                    f"points no other point beats in both ({best}). configs {configs}; trace: {technique} {_brief(rest)} over "
                    f"the sweep's patterns, filters and samples"))
    return out


def utilization_figures(points: list[Point]):
    """Per config (and given trace): the point with the most samples: every unit's utilization and each
    memory's bandwidth."""
    out = []
    by_config: dict[tuple, Point] = {}
    for p in points:
        key = (p.config, p.options.get("trace") if p.technique == "trace" else None)
        if key not in by_config or p.samples > by_config[key].samples:
            by_config[key] = p
    for (config, _), p in by_config.items():
        util = {k[:-len(".utilization")]: v for k, v in p.timing.items() if k.endswith(".utilization")}
        groups = unit_groups(util)
        bw = {k.split(".")[1]: v for k, v in p.timing.items() if k.startswith("memory.") and k.endswith(".bandwidth")}
        fig = _figure(10, 4)
        ax = fig.add_subplot(1, 2, 1)
        x = np.arange(len(groups))
        mean = [100 * float(np.mean(v)) for v in groups.values()]
        lo = [m - 100 * min(v) for m, v in zip(mean, groups.values())]
        hi = [100 * max(v) - m for m, v in zip(mean, groups.values())]
        ax.bar(x, mean, yerr=[lo, hi], capsize=3, color="tab:blue", ecolor="k")
        ax.set_xticks(x, [name if len(v) == 1 else f"{name} x{len(v)}" for name, v in groups.items()], rotation=30,
                      ha="right", fontsize=7)
        ax.set_ylabel("utilization %")
        ax.set_ylim(0, 100)
        ax.set_title(f"Busy share per kind of unit: mean, bar from least to most busy (bottleneck "
                     f"{p.timing.get('timing.bottleneck', '')})", fontsize=8)
        ax2 = fig.add_subplot(1, 2, 2)
        ax2.bar(list(bw), [v / 1e6 for v in bw.values()])
        ax2.set_ylabel("MB/s")
        ax2.set_title("Bandwidth per memory", fontsize=9)
        fig.tight_layout()
        at = "" if p.technique == "trace" else f" at {p.samples} samples"
        out.append((fig, f"Utilization of every unit and bandwidth per memory{at}. config "
                    f"{config}; trace: {p.trace_text()}"))
    return out


def unit_groups(util: dict[str, float]) -> dict[str, list[float]]:
    """Units by kind, in their order: "image_engine[3]" and its 59 siblings become one "image_engine"
    entry of 60 values (the plot shows their mean and range), a unit of its own kind stays alone."""
    out: dict[str, list[float]] = {}
    for name, v in util.items():
        out.setdefault(name.split("[", 1)[0], []).append(v)
    return out


def strip_figures(points: list[Point], references) -> list:
    """Per series, its frames at every sample count, the reference and the error map."""
    out = []
    for ps in _series(points, "samples").values():
        if len(ps) < 2 or not ps[0].frames:
            continue
        ref = references(ps[0]) if references else None
        images: list[tuple[str, np.ndarray]] = []
        for p in ps:  # identical frames (a pattern whose samples the sub-pixel grid merges) once, titled together
            img = read_png(p.frames[-1])
            if images and np.array_equal(images[-1][1], img):
                images[-1] = (images[-1][0].replace(" samples", "").replace(" sample", "") + f" = {p.samples} samples",
                              img)
            else:
                images.append((f"{p.samples} sample{'s' if p.samples > 1 else ''}", img))
        panels = list(images)
        if ref is not None:
            from archsim.analysis.metrics import error_map

            panels.append(("reference", np.clip(np.rint(ref.image * 255), 0, 255).astype(np.uint8)))
            panels.append((f"|error| at {ps[-1].samples}", error_map(images[-1][1], ref)))
        n = len(panels)
        fig = _figure(2.0 * n + (0.6 if ref is not None else 0), 2.5)
        for i, (title, img) in enumerate(panels):
            ax = fig.add_subplot(1, n, i + 1)
            if img.ndim == 2:
                shown = ax.imshow(img[::-1], cmap="magma", vmin=0, vmax=max(1.0, float(img.max())))
                bar = fig.colorbar(shown, ax=ax, fraction=0.046, pad=0.04)
                bar.set_label("levels", fontsize=7)
                bar.ax.tick_params(labelsize=6)
            else:
                ax.imshow(img[::-1, :, :3])
            ax.set_title(title, fontsize=8)
            ax.set_xticks([])
            ax.set_yticks([])
        fig.tight_layout()
        out.append((fig, f"The same scene at each sample count{', its reference and the error map' if ref is not None else ''}. "
                    f"{_caption_of(ps)}"))
    return out


# ------------------------------------------------------------------------------ methods compared
#
# A sweep that crosses raster.samples (a multisample framebuffer) with passes compares antialiasing
# methods on the same scene: each point's method (Point.method) and effective samples per pixel
# (Point.samples = raster.samples x passes) come from its resolved config and its options, so any
# sweep that varies either gets these figures and tables; one that varies neither has one method and
# none of them.


def samples_axis(points: list[Point]) -> str:
    """The samples axis' label: passes on a point-sampled machine, else effective samples."""
    if all(p.raster_samples == 1 for p in points):
        return "samples per pixel (passes)"
    return "effective samples per pixel (raster.samples x passes)"


def compares_methods(points: list[Point]) -> bool:
    """The points antialias by more than one method, one of them with a multisample framebuffer."""
    methods = {p.method for p in points}
    return len(methods) > 1 and bool(methods & {"multisample", "both"})


def scene_of(p: Point) -> tuple[str, str]:
    """(technique, options as JSON) of what a point draws: its options but the pass count, the sample
    patterns (VARIED) and the options that say how its method places samples (METHOD_OPTIONS)."""
    return p.technique, p.rest("samples", *VARIED, *METHOD_OPTIONS)


def scene_text(scene: tuple[str, str]) -> str:
    return f"{scene[0]} {_brief(scene[1])}".rstrip()


def _method_key(p: Point) -> tuple:
    """What one method's series shares: the method, the overrides but raster.samples (which the
    method and the effective samples say), and the options but the pass count."""
    return p.method, tuple(o for o in p.overrides if not o.startswith("raster.samples=")), p.rest("samples")


def method_series(points: list[Point]) -> dict[str, list[Point]]:
    """Points of one scene and config as one series per method, sorted by effective samples, in METHODS'
    order, each named by its method and, where two series share a method, by what tells them apart
    (an option, "without interleave", or an override)."""
    groups: dict[tuple, list[Point]] = {}
    for p in sorted(points, key=lambda p: p.samples):
        groups.setdefault(_method_key(p), []).append(p)
    order = list(METHODS.values())
    out = {}
    for key in sorted(groups, key=lambda k: (order.index(k[0]), k[1], k[2])):
        method, overrides, rest = key
        opts, differ = json.loads(rest), set()
        for other in (k for k in groups if k[0] == method and k != key):
            theirs = json.loads(other[2])
            differ |= {k for k in set(opts) | set(theirs) if opts.get(k) != theirs.get(k)}
            differ |= {f"--set {o}" for o in set(overrides) ^ set(other[1]) if o in overrides}
        words = [k if k.startswith("--set") else f"{k}={opts[k]}" if k in opts else f"without {k}"
                 for k in sorted(differ)]
        out[method + (f" ({', '.join(words)})" if words else "")] = groups[key]
    return out


def _by_scene_and_config(points: list[Point]) -> dict[tuple, dict[str, list[Point]]]:
    """{scene: {config: points}} in the points' order."""
    out: dict[tuple, dict[str, list[Point]]] = {}
    for p in points:
        out.setdefault(scene_of(p), {}).setdefault(p.config, []).append(p)
    return out


def _rmse(p: Point) -> float | None:
    return (p.error or {}).get("rmse")


def method_names(points: list[Point]) -> list[str]:
    """Every method series' name over the points' configs (method_series), in METHODS' order: one
    colour per method in every plot of a scene."""
    order = list(METHODS.values())
    by_config: dict[str, list[Point]] = {}
    for p in points:
        by_config.setdefault(p.config, []).append(p)
    names = {name: series[0].method for ps in by_config.values() for name, series in method_series(ps).items()}
    return sorted(names, key=lambda n: (order.index(names[n]), n))


def method_figures(points: list[Point]):
    """Per scene: frame time and RMSE against effective samples, one line per method and config
    (colour: method; marker and line: config)."""
    from matplotlib.ticker import NullLocator

    out = []
    for scene, by_config in _by_scene_and_config(points).items():
        fig = _figure(11, 4.6)
        axes = [fig.add_subplot(1, 2, i + 1) for i in range(2)]
        colours = {name: i for i, name in enumerate(method_names(sum(by_config.values(), [])))}
        for c, (config, ps) in enumerate(by_config.items()):
            for name, series in method_series(ps).items():
                i = colours[name]
                style = {"color": COLOURS[i % len(COLOURS)], "marker": MARKERS[c % len(MARKERS)],
                         "linestyle": LINES[c % len(LINES)]}
                label = f"{name}, {Path(config).stem}"
                axes[0].plot([p.samples for p in series], [1e3 * p.seconds for p in series], label=label, **style)
                scored = [p for p in series if _rmse(p) is not None]
                if scored:
                    axes[1].plot([p.samples for p in scored], [_rmse(p) for p in scored], label=label, **style)
        counts = sorted({p.samples for ps in by_config.values() for p in ps})
        for ax, what in zip(axes, ("modelled ms per frame", "RMSE against the reference (8-bit levels)")):
            ax.set_xscale("log", base=2)
            ax.set_yscale("log")
            plain_log_axis(ax.yaxis)
            ax.set_xticks(counts, [str(n) for n in counts])  # the sample counts the sweep ran, and only those
            ax.xaxis.set_minor_locator(NullLocator())
            ax.set_xlabel(samples_axis(points))
            ax.set_ylabel(what)
        axes[0].set_title("Frame time against samples, per method", fontsize=9)
        axes[1].set_title("Error against samples, per method", fontsize=9)
        axes[1].legend(fontsize=6.5, title="method, config", title_fontsize=7)
        fig.suptitle(f"Methods compared: {scene_text(scene)}", fontsize=10)
        fig.tight_layout()
        out.append((fig, f"Frame time (left) and RMSE against the scene's reference (right) against effective samples "
                    f"per pixel (raster.samples x passes), one line per method and config: point sampling (one "
                    f"sample, one pass), multisample (raster.samples in one pass, resolved at the swap), "
                    f"accumulation (passes at one sample each) and both (raster.samples in each of several passes); "
                    f"where two configs take the same samples their errors are the same and one line hides the other. "
                    f"configs {', '.join(by_config)}; trace: {scene_text(scene)}"))
    return out


def method_pareto_figures(points: list[Point]):
    """Per scene and config: speed against error over every method (pareto_plot), the front named."""
    out = []
    for scene, by_config in _by_scene_and_config(points).items():
        for config, ps in by_config.items():
            scored = [p for p in ps if _rmse(p) is not None]
            if len(scored) < 2:
                continue
            names = {p.key: name for name, series in method_series(scored).items() for p in series}
            order = [(n,) for n in method_names(sum(by_config.values(), []))]
            fig, front = pareto_plot(scored, lambda p: (names[p.key],),
                                     f"Speed against error, every method: {Path(config).stem}, {scene_text(scene)}",
                                     order)
            best = ", ".join(f"{names[scored[i].key]} at {scored[i].samples}" for i in front)
            out.append((fig, f"Every point's frame time against its RMSE, its effective samples per pixel beside it; the "
                        f"dashed line joins the points no other method beats in both ({best}). config {config}; "
                        f"trace: {scene_text(scene)}"))
    return out


def memory_per_pixel(p: Point, doc: dict) -> dict[str, int]:
    """Bytes per pixel of each memory the point used, from its resolved config and stats.json: colour
    (4 bytes, twice if double-buffered: the displayed buffers), z and stencil (a point-sampled pixel's;
    with raster.samples > 1 they are per sample, in the sample memory), the sample memory (stats.json's
    run.sample_memory: samples x (colour + z + stencil)) and the accumulation buffer (4 components of
    accum.bits, where the trace uses it: a single pass has none)."""
    fb, accum = p.machine.get("framebuffer", {}), p.machine.get("accum", {})
    point_sampled = p.raster_samples == 1
    used_accum = any(k.startswith("accumulation_buffer.") for k in doc.get("totals", {}))
    return {"colour": 4 * (2 if fb.get("double_buffered", True) else 1),
            "z": (int(fb.get("depth_bits", 0)) + 7) // 8 if point_sampled else 0,
            "stencil": (1 if fb.get("stencil_bits", 0) else 0) if point_sampled else 0,
            "sample memory": int(doc.get("run", {}).get("sample_memory", {}).get("bytes_per_pixel", 0)),
            "accumulation buffer": 4 * int(accum.get("bits", 0)) // 8 if used_accum else 0}


def traffic_per_frame(p: Point, doc: dict) -> dict[str, float]:
    """Bytes moved per displayed frame in each memory (stats.json's memory.<name>.bytes_moved), and
    the sample memory's share of them (multisample.sample_bytes_read + written)."""
    totals, n = doc.get("totals", {}), max(1, len(p.frames))
    out = {k.split(".")[1]: v / n for k, v in totals.items() if k.startswith("memory.") and k.endswith(".bytes_moved")}
    out["of which samples"] = (totals.get("multisample.sample_bytes_read", 0)
                               + totals.get("multisample.sample_bytes_written", 0)) / n
    return out


def _same(a: float, b: float) -> bool:
    return abs(a - b) <= 1e-9 * max(abs(a), abs(b))


def method_wins(points: list[Point]) -> list[dict]:
    """Where each method wins, per scene, config and effective sample count that more than one method
    reached: the fastest and the least error (each a list: the method and every method that ties it
    to 1e-9, relative), the next best (its list too, None if every method ties) and its value, and per
    scene and config the Pareto front's (method, effective samples). Each entry: {"scene", "config",
    "samples" (None for the front), "fastest", "fastest_s", "next", "next_s", "least", "least_rmse",
    "next_least", "next_rmse"} or {"scene", "config", "samples": None, "front"}, methods named as
    method_series names them."""
    out = []
    for scene, by_config in _by_scene_and_config(points).items():
        for config, ps in by_config.items():
            names = {p.key: name for name, series in method_series(ps).items() for p in series}
            for n in sorted({p.samples for p in ps}):
                here = [p for p in ps if p.samples == n]
                if len({names[p.key] for p in here}) < 2:
                    continue
                entry = {"scene": scene, "config": config, "samples": n}
                for what, value, first, second in (("time", lambda p: p.seconds, "fastest", "next"),
                                                   ("error", _rmse, "least", "next_least")):
                    ranked = sorted((p for p in here if value(p) is not None), key=value)
                    if not ranked:
                        continue
                    best = [names[p.key] for p in ranked if _same(value(p), value(ranked[0]))]
                    rest = [p for p in ranked if not _same(value(p), value(ranked[0]))]
                    entry[first], entry[f"{first}_{'s' if what == 'time' else 'rmse'}"] = best, value(ranked[0])
                    entry[second] = [names[p.key] for p in rest if _same(value(p), value(rest[0]))] if rest else None
                    entry[f"{'next_s' if what == 'time' else 'next_rmse'}"] = value(rest[0]) if rest else None
                out.append(entry)
            scored = [p for p in ps if _rmse(p) is not None]
            if len(scored) >= 2:
                front = pareto_front([p.seconds for p in scored], [_rmse(p) for p in scored])
                out.append({"scene": scene, "config": config, "samples": None,
                            "front": [(names[scored[i].key], scored[i].samples) for i in front]})
    return out


def _margin(ratio: float) -> str:
    """How much more one value is than another: "4.0x", or under 1.1x as a percentage ("0.3%")."""
    return f"{ratio:.1f}x" if ratio >= 1.095 else f"{100 * (ratio - 1):.1f}%"


def _wins_text(e: dict) -> tuple[str, str]:
    """(fastest, least error) of one method_wins entry, in words and figures."""
    fast = " = ".join(e["fastest"]) + f" {_ms(e['fastest_s'])} ms"
    if e.get("next"):
        fast += f", {_margin(e['next_s'] / e['fastest_s'])} faster than {' = '.join(e['next'])}"
    least = ""
    if "least" in e:
        least = " = ".join(e["least"]) + f" {e['least_rmse']:.2f} levels"
        if e.get("next_least"):
            least += f", {_margin(e['next_rmse'] / e['least_rmse'])} less than {' = '.join(e['next_least'])}"
    return fast, least


def wins_table(wins: list[dict]) -> tuple[list[str], list[list[str]]]:
    head = ["scene", "config", "effective samples", "fastest", "least error (RMSE)"]
    rows = []
    for e in wins:
        where = [scene_text(e["scene"]), Path(e["config"]).stem]
        if e["samples"] is None:
            rows.append(where + ["Pareto front", "; ".join(f"{m} at {n}" for m, n in e["front"]), ""])
        else:
            rows.append(where + [str(e["samples"]), *_wins_text(e)])
    return head, rows


def method_headline_rows(wins: list[dict], memory: dict[tuple, list[str]]) -> list[list[str]]:
    """The headline's rows on methods: how often each wins (fastest, least error, on the front) over the
    comparisons method_wins made, the largest speed-up at equal samples, and memory per pixel (memory:
    (config, method, effective samples, bytes of each memory) -> the scenes that took them)."""
    compared = [e for e in wins if e["samples"] is not None]
    fronts = [e for e in wins if e["samples"] is None]
    rows = []
    names = sorted({m for e in compared for m in e["fastest"] + e.get("least", [])}
                   | {m for e in fronts for m, _ in e["front"]}
                   | {m for e in compared for k in ("next", "next_least") for m in e.get(k) or []})
    for name in names:
        fast = sum(name in e["fastest"] for e in compared)
        least = sum(name in e.get("least", []) for e in compared)
        on = sum(any(m == name for m, _ in e["front"]) for e in fronts)
        rows.append([f"where {name} wins", f"fastest in {fast} and least error in {least} of {len(compared)} "
                     f"comparisons at equal samples (scene, config, effective samples; a tie counts for each); on the "
                     f"Pareto front of {on} of {len(fronts)} (scene, config)"])
    sped = [e for e in compared if e.get("next")]
    if sped:
        top = max(sped, key=lambda e: e["next_s"] / e["fastest_s"])
        rows.append(["largest speed-up at equal samples", f"{' = '.join(top['fastest'])} "
                     f"{_margin(top['next_s'] / top['fastest_s'])} faster than {' = '.join(top['next'])} at {top['samples']} samples "
                     f"({scene_text(top['scene'])}, {Path(top['config']).stem}: {_ms(top['fastest_s'])} against "
                     f"{_ms(top['next_s'])} ms)"])
    least: dict[tuple, int] = {}  # (config, method, samples) -> its least total over the scenes
    for config, name, n, m in memory:
        least[(config, name, n)] = min(least.get((config, name, n), sum(m)), sum(m))
    for config in dict.fromkeys(c for c, _, _ in least):
        rows.append([f"memory per pixel on {Path(config).stem} (bytes; the least over the scenes: a scene that "
                     "accumulates a single pass adds the accumulation buffer)",
                     "; ".join(f"{name} at {n}: {b}" for (c, name, n), b in least.items() if c == config)])
    return rows


def method_blocks(points: list[Point], stats: dict[str, dict]) -> tuple[list[list[str]], list]:
    """(headline rows, page blocks) of the methods compared; stats: point key -> its stats.json."""
    memory: dict[tuple, list[str]] = {}  # (config, method, samples, bytes of each memory) -> its scenes
    traffic_rows = []
    for scene, by_config in _by_scene_and_config(points).items():
        for config, ps in by_config.items():
            for name, series in method_series(ps).items():
                for p in series:
                    m = memory_per_pixel(p, stats[p.key])
                    memory.setdefault((config, name, p.samples, tuple(m.values())), []).append(scene_text(scene))
                    tr = traffic_per_frame(p, stats[p.key])
                    traffic_rows.append([scene_text(scene), Path(config).stem, name, str(p.samples),
                                         *(f"{tr.get(k, 0) / 1e3:.1f}" for k in TRAFFIC_COLUMNS),
                                         f"{sum(v for k, v in tr.items() if k != 'of which samples') / 1e3:.1f}"])
    wins = method_wins(points)
    head, rows = wins_table(wins)
    blocks = [("figures", "Methods compared: frame time and error against samples", method_figures(points)),
              ("figures", "Methods compared: speed against error", method_pareto_figures(points)),
              ("table", "Where each method wins", head, rows,
               "Computed from the points: at each effective sample count that two or more methods reached, the "
               "fastest (modelled time per frame) and the least error (RMSE against the scene's reference), each "
               "with the methods that tie it and its margin over the next; and each scene and config's Pareto front "
               "(error against frame time)."),
              ("table", "Memory per pixel", ["config", "method", "effective samples", *MEMORY_COLUMNS, "total",
                                             "scenes"],
               [[Path(c).stem, name, str(n), *map(str, m), str(sum(m)), "; ".join(scenes)]
                for (c, name, n, m), scenes in memory.items()], "Bytes per pixel: the displayed colour buffers (4 bytes each, two if double-buffered), "
               "a point-sampled pixel's z and stencil, the sample memory (stats.json's run.sample_memory: each sample's "
               "colour, z and stencil, which replace the pixel's z and stencil), and the accumulation buffer "
               "(4 components of accum.bits) where the trace uses it."),
              ("table", "Bandwidth per frame", ["scene", "config", "method", "effective samples",
                                                *(f"{k} kB" for k in TRAFFIC_COLUMNS), "total kB"], traffic_rows,
               "Kilobytes (1000 bytes) moved per displayed frame in each memory (stats.json's memory.<name>.bytes_moved "
               "over the frames); the sample memory's accesses are counted in the colour, depth and stencil memories it "
               "lives in, and 'of which samples' gives their sum.")]
    return method_headline_rows(wins, memory), blocks


MEMORY_COLUMNS = ("colour", "z", "stencil", "sample memory", "accumulation buffer")
TRAFFIC_COLUMNS = ("colour", "depth", "stencil", "accum", "of which samples")


# ---------------------------------------------------------------------------------------- the page

def _png_bytes(fig) -> bytes:
    buf = io.BytesIO()
    fig.savefig(buf, format="png")
    return buf.getvalue()


def headline_rows(points: list[Point], slopes: list[dict]) -> list[list[str]]:
    """The report's opening table: what the sweep found, in words and figures, computed from its points."""
    rows = []
    configs = sorted({p.config for p in points})
    counts = sorted({p.samples for p in points})
    span = f"{counts[0]} to {counts[-1]} samples (passes)" if counts[-1] > counts[0] else \
        f"{counts[0]} sample{'s' if counts[0] > 1 else ''} (pass{'es' if counts[0] > 1 else ''})"
    if any(p.raster_samples > 1 for p in points):
        span = f"{counts[0]} to {counts[-1]} effective samples per pixel (raster.samples x passes)"
    rows.append(["what was run", f"{len(points)} points on {', '.join(Path(c).name for c in configs)}, {span} a frame"])
    for c in configs:
        mine = sorted((p for p in points if p.config == c), key=lambda p: (p.samples, p.seconds))
        lo, hi = mine[0], mine[-1]
        if hi.samples > lo.samples:
            rows.append([f"frame time on {Path(c).name}",
                         f"{_ms(lo.seconds)} ms at {lo.samples} to {_ms(hi.seconds)} ms at {hi.samples} "
                         f"samples; bottleneck at {hi.samples}: {hi.timing.get('timing.bottleneck', '?')}"])
        else:
            rows.append([f"frame time on {Path(c).name}",
                         f"{_ms(lo.seconds)} ms ({lo.trace_text()}) to {_ms(hi.seconds)} ms "
                         f"({hi.trace_text()}); bottleneck of the slowest: {hi.timing.get('timing.bottleneck', '?')}"])
    if len(configs) >= 2:  # the same trace on two configs: how much faster the faster one is
        by = {}
        for p in points:
            by.setdefault((p.technique, p.rest(), tuple(p.overrides)), {})[p.config] = p
        pairs = [v for v in by.values() if len(v) >= 2]
        if pairs:
            top = max(pairs, key=lambda v: min(q.samples for q in v.values()))
            fast = min(top.values(), key=lambda q: q.seconds)
            slow = max(top.values(), key=lambda q: q.seconds)
            ratios = sorted(max(v.values(), key=lambda q: q.seconds).seconds / min(v.values(), key=lambda q: q.seconds).seconds
                            for v in pairs)
            rows.append([f"{Path(fast.config).stem} against {Path(slow.config).stem}",
                         f"{Path(fast.config).stem} is {slow.seconds / fast.seconds:.1f}x faster at {fast.samples} "
                         f"samples; {ratios[0]:.1f}x to {ratios[-1]:.1f}x over the {len(pairs)} traces both ran"])
    scored = [p for p in points if p.error and p.error.get("rmse") is not None]
    if scored:
        best = min(scored, key=lambda p: p.error["rmse"])
        rows.append(["lowest error", f"{best.error['rmse']:.2f} levels rms (PSNR {best.error['psnr'] or 0:.1f} dB) at "
                     f"{best.samples} samples, {best.label('samples')} on {Path(best.config).name}, "
                     f"{_ms(best.seconds)} ms a frame"])
        one = [p for p in scored if p.samples == counts[0]]
        if one and counts[-1] > counts[0]:
            first = min(one, key=lambda p: p.error["rmse"])
            rows.append(["error bought by samples", f"{first.error['rmse']:.2f} levels rms at {counts[0]} sample(s) to "
                         f"{best.error['rmse']:.2f} at {best.samples}: {first.error['rmse'] / best.error['rmse']:.1f}x less "
                         f"for {best.seconds / first.seconds:.1f}x the frame time"])
        bounds = [p.error.get("reference", {}).get("error_bound") for p in scored]
        bounds = [b for b in bounds if b is not None]
        if bounds:
            rows.append(["the reference's own error", f"at most {max(bounds):.3g} levels rms, "
                         + (f"{best.error['rmse'] / max(bounds):.0f}x under the lowest error measured"
                            if max(bounds) > 0 else "exact")])
    fitted = [s for s in slopes if s["slope"] is not None]
    if fitted:
        agree = [s for s in fitted if s["theory"] is not None and abs(s["slope"] - s["theory"]) <= s["ci95"]]
        theory = [s for s in fitted if s["theory"] is not None]
        steep = min(fitted, key=lambda s: s["slope"])
        rows.append(["error slopes (log-log, 95% CI)", f"{len(fitted)} fitted, from {steep['slope']:.2f} ± "
                     f"{steep['ci95']:.2f} ({steep['pattern']}, {steep['filter'] or steep['trace']}) to "
                     f"{max(s['slope'] for s in fitted):.2f}"
                     + (f"; {len(agree)} of {len(theory)} agree with theory" if theory else "")])
        why = sorted({s["why"] for s in fitted if s["why"]})
        if why:
            rows.append(["why some slopes disagree", "; ".join(why)])
    elif slopes:
        rows.append(["error slopes", f"none fitted: every series has fewer than {MIN_FIT_POINTS} sample counts"])
    return rows


def _table(points: list[Point]) -> tuple[list[str], list[list[str]]]:
    head = ["point", "config", "trace options", "samples", "ms/frame", "frames/s", "bottleneck", "accum share",
            "RMSE", "edge RMSE", "PSNR dB"]
    methods = any(p.raster_samples > 1 for p in points)  # the method and what its samples are, beside them
    if methods:
        head[4:4] = ["method", "raster.samples x passes"]
    rows = []
    for p in points:
        e = p.error or {}
        fmt = lambda v, f="{:.3f}": "" if v is None else f.format(v)  # noqa: E731
        rows.append([p.key[:10], Path(p.config).name, p.label("samples"), str(p.samples),
                     *([p.method, f"{p.raster_samples} x {p.passes}"] if methods else []), f"{1e3 * p.seconds:.3f}",
                     f"{1 / p.seconds:.2f}" if p.seconds else "", p.timing.get("timing.bottleneck", ""),
                     f"{100 * p.timing.get('timing.accum_share', 0):.1f}%", fmt(e.get("rmse")),
                     fmt(e.get("edge_rmse")), fmt(e.get("psnr"), "{:.2f}")])
    return head, rows


def report(folder, out=None, references=None, name: str | None = None, lead=None) -> Path:
    """Write OUT (default DIR/report)/index.html, report.md and the PNGs; returns OUT.

    folder: a sweep's results folder, or several (a list): one page over all their points (sweeps of
    different techniques compared, as the methods of reports/multisample-vs-accumulation/ are on three
    scenes), named `name` (default the sweeps' names joined), OUT defaulting to the first's report.
    references: a function Point -> Reference or None (the ground truth of its scene), for the error
    maps of the image strips; None leaves them out. lead: a function of the points giving blocks (as
    write_page takes them) of a sweep's own findings, put right after the headline."""
    from archsim.analysis.run_report import bandwidth_row, run_sections, same_timeline, timeline_data
    from archsim.tools.stats import load_stats

    folders = [Path(f) for f in (folder if isinstance(folder, (list, tuple)) else [folder])]
    specs, points, seen = [], [], set()
    for f in folders:
        s, ps = load(f)
        specs.append(s)
        points += [p for p in ps if p.key not in seen]  # a point two sweeps share, once
        seen |= {p.key for p in ps}
    spec, folder = specs[0], folders[0]
    if not points:
        raise OutputError(f"{', '.join(map(str, folders))}: no finished points to report on")
    out = Path(out) if out is not None else folder / "report"
    from archsim.core.outputs import check_destination

    check_destination(out, "index.html", "archsim report")
    shown = one_pattern(points)
    # given traces' paths (and the configs' in the sweep files) start at the (first) sweep file's folder
    trace_base = Path(spec["file"]).parent if spec.get("file") else folder
    stats = {p.key: load_stats(p.folder / "points" / p.key) for p in points}
    blocks = [("figures", "Frame time against samples", throughput_figures(shown)),
              ("figures", "Architectures compared", comparison_figures(points) + trace_figures(points))]
    err_figs, slopes = error_figures(points, trace_base)
    blocks += [("figures", "Error against samples", err_figs), ("figures", "Speed against error", pareto_figures(points)),
               ("figures", "Utilization and bandwidth", utilization_figures(points)),
               ("figures", "Images", strip_figures(shown, references))]
    if slopes:
        rows = [[Path(s["config"]).name, s["trace"], s["pattern"], s["filter"], ", ".join(map(str, s["samples"])),
                 f"fewer than {MIN_FIT_POINTS} points" if s["slope"] is None else f"{s['slope']:.3f} ± {s['ci95']:.3f}",
                 "" if s["theory"] is None else str(s["theory"]), s["why"]]
                for s in slopes]
        blocks.append(("table", "Fitted error slopes", ["config", "trace", "pattern", "filter", "samples",
                                                       "slope (95% CI)", "theory", "where it disagrees"], rows,
                       f"Edge-pixel RMSE against samples, least squares in log-log through {MIN_FIT_POINTS} or more "
                       f"points, with the 95% confidence interval of the slope; {THEORY_NOTE}."))
    headline = headline_rows(points, slopes)
    if compares_methods(points):
        method_rows, method_section = method_blocks(points, stats)
        headline += method_rows
        blocks = blocks[:2] + method_section + blocks[2:]
    blocks[:0] = [headline_block(headline), *(lead(points) if lead else [])]
    head, rows = _table(points)
    blocks.append(("table", "Points", head, rows, ""))
    bandwidth = []
    label = {p.key: f"point {p.key[:10]} ({Path(p.config).name}; {p.trace_text()})" for p in points}
    # identical timelines (points whose passes cost the same cycles in every unit) once, named together
    groups: list[tuple[object, list[Point]]] = []
    for p in points:
        data = timeline_data(stats[p.key])
        group = next((g for d, g in groups if same_timeline(d, data)), None)
        if group is None:
            groups.append((data, [p]))
        else:
            group.append(p)
    shown_by = {p.key: g for _, g in groups for p in g}
    for p in points:  # each point as `archsim report` shows one run (bandwidth: one table of them all)
        doc = stats[p.key]
        group = shown_by[p.key]
        first = group[0] is p
        figs, tables = run_sections(doc, trace_base, label[p.key], bandwidth_plot=False, timeline=first,
                                    same_as=[label[q.key] for q in group[1:]] if first else ())
        if not first:
            shown = label[group[0].key].split(" (")[0]
            tables = [(f"{h} (its timeline is {shown}'s)" if h.startswith("Costliest") else h, hd, r)
                      for h, hd, r in tables]
        blocks += [("figures", f"{heading}: {label[p.key]}", f) for heading, f in figs]
        blocks += [("table", heading, h, r, "") for heading, h, r in tables]
        memories, row = bandwidth_row(doc)
        bandwidth.append([p.key[:10], Path(p.config).name, p.trace_text(), *row])
    if bandwidth:
        blocks.append(("table", "Bandwidth per memory, per point", ["point", "config", "trace",
                                                                    *(f"{m} MB/s" for m in memories)], bandwidth, ""))
    name = name or " + ".join(s.get("name", f.name) for s, f in zip(specs, folders))

    def made_by(s):
        made = s.get("file")
        if made and Path(made).is_absolute() and Path(made).is_relative_to(Path.cwd()):
            made = str(Path(made).relative_to(Path.cwd()))
        return made

    files = [made_by(s) for s in specs]
    if len(specs) == 1:
        made = (f"Made by `archsim sweep {files[0]} -o DIR && archsim report DIR`." if files[0]
                else "Made by `archsim report DIR`.")
    else:
        made = ("Made by " + " && ".join(f"`archsim sweep {f} -o DIR{i + 1}`" for i, f in enumerate(files) if f)
                + f" && `archsim report {' '.join(f'DIR{i + 1}' for i in range(len(specs)))}`.")
    described = "\n\n".join(s["description"] for s in specs if s.get("description"))
    intro = (described + "\n\n" if described else "") + \
        f"{len(points)} of {sum(len(s.get('points', [])) for s in specs)} points finished. {made}"
    return write_page(out, f"archsim sweep report: {name}", intro, blocks)


HEADLINE = ("Headline findings", ["finding", "measured"])  # every report's opening table: its heading and columns


def headline_block(rows: list[list[str]], note: str = "") -> tuple:
    """A page's opening table of findings in words and figures, as a write_page block."""
    return ("table", *HEADLINE, rows, note)


def table_markdown(heading: str, head: list[str], rows: list[list[str]], note: str = "") -> list[str]:
    """One table in Markdown, as lines: its heading, the note, the table (a | in a cell escaped)."""
    return ([f"## {heading}", ""] + ([note, ""] if note else [])
            + ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
            + ["| " + " | ".join(c.replace("|", "\\|") for c in r) + " |" for r in rows] + [""])


def headline_markdown(rows: list[list[str]], note: str = "") -> list[str]:
    """The opening table of findings for a report written as Markdown alone (calibration, sensitivity,
    the Mesa comparison, the figures' README): the same table write_page gives its headline_block."""
    return table_markdown(*headline_block(rows, note)[1:])


def write_page(out: Path, title: str, intro: str, blocks: list, tables: list = ()) -> Path:
    """OUT/index.html (self-contained: the plots embedded), OUT/report.md and the plots as PNGs, from
    blocks in order: ("figures", heading, [(fig, caption)]) and ("table", heading, head, rows, note);
    `tables` (heading, head, rows) go after them."""
    from archsim.core.outputs import ResultDir

    final = ResultDir(out, marker="index.html", what="archsim report")
    try:
        _write_page_into(final.stage, title, intro, blocks, tables)
        final.commit()
    except BaseException:
        final.discard()
        raise
    return Path(out)


def _write_page_into(out: Path, title: str, intro: str, blocks: list, tables: list) -> None:
    blocks = list(blocks) + [("table", h, head, rows, "") for h, head, rows in tables]
    md = [f"# {title}", "", intro, ""]
    body = [f"<h1>{html.escape(title)}</h1>"] + [f"<p>{html.escape(par)}</p>" for par in intro.split("\n\n")]
    n = 0
    for block in blocks:
        if block[0] == "figures":
            _, heading, figs = block
            if not figs:
                continue
            md += [f"## {heading}", ""]
            body.append(f"<h2>{html.escape(heading)}</h2>")
            for fig, caption in figs:
                n += 1
                png = _png_bytes(fig)
                fname = f"figure-{n:02d}.png"
                atomic_write(out / fname, lambda f, b=png: f.write(b))
                md += [f"![{caption}]({fname})", "", f"*Figure {n}.* {caption}", ""]
                body.append(f'<figure><img alt="figure {n}" src="data:image/png;base64,'
                            f'{base64.b64encode(png).decode()}"><figcaption>Figure {n}. {html.escape(caption)}'
                            f"</figcaption></figure>")
            continue
        _, heading, head, rows, note = block
        md += table_markdown(heading, head, rows, note)
        body.append(f"<h2>{html.escape(heading)}</h2>" + (f"<p>{html.escape(note)}</p>" if note else "")
                    + "<table><tr>" + "".join(f"<th>{html.escape(h)}</th>" for h in head) + "</tr>")
        body += ["<tr>" + "".join(f"<td>{html.escape(c)}</td>" for c in r) + "</tr>" for r in rows]
        body.append("</table>")
    style = ("body{font-family:sans-serif;max-width:1100px;margin:2em auto;padding:0 1em}img{max-width:100%}"
             "table{border-collapse:collapse;font-size:12px}td,th{border:1px solid #ccc;padding:2px 6px}"
             "figcaption{font-size:13px;color:#333;margin-bottom:1.5em}")
    page = (f"<!DOCTYPE html><html><head><meta charset=\"utf-8\"><title>{html.escape(title)}</title>"
            f"<style>{style}</style></head><body>" + "\n".join(body) + "</body></html>\n")
    write_text(out / "index.html", page)
    write_text(out / "report.md", "\n".join(md) + "\n")
