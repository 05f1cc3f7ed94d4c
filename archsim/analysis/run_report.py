"""`archsim report RUN_DIR`: where one run's cycles go, from its stats.json (and the sweep report's per point).

Figures, each from figures stats.json already holds (core/stats.py, timing/segments.py):
- a timeline per unit: the run's passes (each accumulation op that takes the colour buffer in ends
  one; the rest of a frame after its passes is a segment of its own) laid end to end in modelled
  time, each one's bar split into the unit's states: every `<unit>.<state>_cycles` name the schema
  has (busy, stalled, starved and idle; a state the timing model adds shows up as it is), each a
  share of the unit's cycles (its own clock's) in the interval. Replicated units (span processors,
  image engines) are summed;
- the draw calls that cost most: each frame's draw_calls rows (the ticks of the common time base a
  draw call added to the end of the work before it, timing/segments.py DRAW_COLUMNS), the costliest of the run with their
  trace lines, and the trace's command at that line when the trace file is at hand;
- bandwidth per memory: the run's bytes moved per memory over its modelled time.
"""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np

from archsim.core.errors import OutputError

TOP_DRAWS = 10
_STATE = re.compile(r"^(?P<unit>[a-z_]+)(?:\[\d+\])?\.(?P<state>[a-z_]+)_cycles$")


def unit_states(schema: dict) -> tuple[list[str], list[str]]:
    """The unit kinds (span_processor for span_processor[0..n]) and the per-unit states of a schema: a
    state is any X with `<unit>.X_cycles`, for the units that have busy_cycles."""
    kinds, states = [], []
    found = [m for m in map(_STATE.match, schema) if m]
    units = {m["unit"] for m in found if m["state"] == "busy"}
    for m in found:
        if m["unit"] in units:
            if m["unit"] not in kinds:
                kinds.append(m["unit"])
            if m["state"] not in states:
                states.append(m["state"])
    return kinds, states


def state_cycles(figures: dict, kind: str, state: str) -> int:
    """The cycles of every replica of one unit kind in one state."""
    pattern = re.compile(rf"^{kind}(\[\d+\])?\.{state}_cycles$")
    return sum(v for k, v in figures.items() if pattern.match(k))


def segments(doc: dict) -> list[tuple[str, dict]]:
    """(label, timing figures) of each pass and of the rest of each frame after its passes, in order."""
    out = []
    for f, frame in enumerate(doc.get("frames", [])):
        timing = frame.get("timing")
        if not timing:
            continue
        rest = dict(timing)
        for p, entry in enumerate(frame.get("passes", [])):
            out.append((f"frame {f} pass {p}", entry["stats"]))
            for k, v in entry["stats"].items():
                if isinstance(v, (int, float)) and k.endswith("_cycles") or k in ("timing.ticks", "timing.seconds"):
                    rest[k] = rest.get(k, 0) - v
        if rest.get("timing.ticks", 0) > 0:
            out.append((f"frame {f} end", rest))
    return out


def timeline_data(doc: dict):
    """What the timeline plots: (unit kinds, states, each segment's width in ms, each segment's share of
    every kind's cycles in every state as an array [kind, state, segment]); None if the run has none.
    Two runs with equal data draw the same picture (the sweep report shows such a timeline once)."""
    kinds, states = unit_states(doc.get("schema", {}))
    segs = segments(doc)
    if not segs or not kinds:
        return None
    widths = np.array([s["timing.seconds"] * 1e3 for _, s in segs])
    shares = np.zeros((len(kinds), len(states), len(segs)))
    for i, kind in enumerate(kinds):
        # a unit's states add up to the interval in its own clock's cycles: the share of each
        cycles = np.array([[state_cycles(s, kind, state) for _, s in segs] for state in states], dtype=float)
        shares[i] = cycles / np.maximum(1e-12, cycles.sum(axis=0))
    return kinds, states, widths, shares


def same_timeline(a, b) -> bool:
    """Whether two timeline_data draw the same picture, exactly."""
    return (a is not None and b is not None and a[:2] == b[:2] and np.array_equal(a[2], b[2])
            and np.array_equal(a[3], b[3]))


def timeline_figure(doc: dict, title: str, data=None):
    """One row per unit kind: each segment a bar as wide as its modelled time, split by the unit's states.
    The title goes above the rows and the legend of states to the right of the first ones, apart from
    each other, so neither hides the other however long the title (it is wrapped)."""
    import textwrap

    from archsim.analysis.report import _figure

    data = timeline_data(doc) if data is None else data
    if data is None:
        return None
    kinds, states, widths, shares = data
    starts = np.concatenate([[0.0], np.cumsum(widths)[:-1]])
    fig = _figure(10, 1.3 + 0.75 * len(kinds))
    colours = {"busy": "tab:green", "stalled": "tab:red", "starved": "tab:orange", "idle": "tab:gray"}
    axes = fig.subplots(len(kinds), 1, sharex=True, squeeze=False)[:, 0]
    for i, (ax, kind) in enumerate(zip(axes, kinds)):
        bottom = np.zeros(len(widths))
        for j, state in enumerate(states):
            ax.bar(starts, 100 * shares[i, j], widths, bottom=100 * bottom, align="edge", label=state,
                   color=colours.get(state), edgecolor="white", linewidth=0.5)
            bottom += shares[i, j]
        ax.set_ylim(0, 100)
        ax.set_yticks([0, 50, 100])
        ax.set_ylabel(kind.replace("_", " "), rotation=0, ha="right", va="center", fontsize=8)
    fig.suptitle("\n".join(textwrap.wrap(title, 110)), fontsize=10)
    axes[0].legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=8, title="% of cycles", borderaxespad=0)
    axes[-1].set_xlabel("modelled time (ms); each bar one pass (or a frame's rest after its passes)")
    fig.tight_layout()
    return fig


def replicas(figures: dict, kind: str) -> int:
    pattern = re.compile(rf"^{kind}(\[\d+\])?\.busy_cycles$")
    return sum(1 for k in figures if pattern.match(k))


def costliest_draws(doc: dict, n: int = TOP_DRAWS, trace_lines: list[str] | None = None) -> list[list[str]]:
    """Rows of the n draw calls that added the most cycles: frame, trace line, command, cycles, share of
    the run, ms, busiest unit."""
    rows = []
    for f, frame in enumerate(doc.get("frames", [])):
        table = frame.get("draw_calls")
        if table:
            cols = table["columns"]
            rows += [(f, dict(zip(cols, r))) for r in table["rows"]]
    total = doc.get("totals", {}).get("timing.ticks", 0) or 1
    ticks_hz = doc["run"].get("time_base_mhz", 1.0) * 1e6
    out = []
    for f, r in sorted(rows, key=lambda fr: -fr[1]["ticks"])[:n]:
        line = r["line"]
        command = describe_draw(trace_lines, line) if trace_lines and 0 < line <= len(trace_lines) else ""
        out.append([str(f), str(line), command, str(r["ticks"]), f"{100 * r['ticks'] / total:.1f}%",
                    f"{r['ticks'] / ticks_hz * 1e3:.4f}", str(r.get("busiest_unit", ""))])
    return out


def describe_draw(trace_lines: list[str], line: int) -> str:
    """A draw call as the trace has it: its command, or for an end the begin it closes and its vertices."""
    text = trace_lines[line - 1]
    if not text.startswith('["end"'):
        return text[:60]
    begin = line - 1
    while begin > 1 and not trace_lines[begin - 1].startswith('["begin"'):
        begin -= 1
    vertices = sum(t.startswith('["vertex"') for t in trace_lines[begin:line - 1])
    return f"{trace_lines[begin - 1][:40]} ... end ({vertices} vertices, lines {begin}-{line})"


DRAW_HEAD = ["frame", "trace line", "command", "ticks added", "share of run", "ms", "busiest unit"]


def bandwidth_figure(doc: dict, title: str):
    from archsim.analysis.report import _figure

    names, values = bandwidth_row(doc)
    if not names:
        return None
    bw = dict(zip(names, (float(v) * 1e6 for v in values)))
    fig = _figure(6, 3.2)
    ax = fig.add_subplot(1, 1, 1)
    ax.bar(list(bw), [v / 1e6 for v in bw.values()], color="tab:blue")
    ax.set_ylabel("bandwidth (MB/s of modelled time)")
    ax.set_xlabel("memory")
    ax.set_title(title, fontsize=10)
    fig.tight_layout()
    return fig


def read_trace_lines(doc: dict, folder: Path) -> list[str] | None:
    """The run's trace as text lines, if the path stats.json names is still there (as it is, or from
    `folder`)."""
    path = Path(doc.get("run", {}).get("trace", ""))
    for candidate in (path, folder / path):
        if candidate.is_file():
            return candidate.read_text(encoding="utf-8", errors="replace").splitlines()
    return None


def bandwidth_row(doc: dict) -> tuple[list[str], list[str]]:
    """(memory names, MB/s of each) of a run: the sweep report's table of every point's bandwidth."""
    totals = doc.get("totals", {})
    bw = {k.split(".")[1]: v for k, v in totals.items() if k.startswith("memory.") and k.endswith(".bandwidth")}
    return list(bw), [f"{v / 1e6:.1f}" for v in bw.values()]


def run_sections(doc: dict, folder: Path, label: str, bandwidth_plot: bool = True, timeline: bool = True,
                 same_as: list[str] = ()) -> tuple[list, list]:
    """(figure sections, tables) of one run: [(heading, [(fig, caption)])] and [(heading, head, rows)];
    a relative trace path in stats.json is looked up from `folder` too. bandwidth_plot False leaves the
    bandwidth figure out (the sweep report tabulates every point's instead); timeline False the timeline
    (the sweep report's point whose timeline another point's shows); same_as names the other runs whose
    timeline is this one's, exactly, in its title and caption."""
    run = doc.get("run", {})
    what = f"config {run.get('config', '?')}; trace {run.get('trace', '?')}"
    if same_as:
        what += (f". The same timeline, cycle for cycle, as {len(same_as)} other point"
                 f"{'s' if len(same_as) > 1 else ''}, shown once: " + "; ".join(same_as))
    t = doc.get("totals", {})
    also = f" (and {len(same_as)} more point{'s' if len(same_as) > 1 else ''} with this timeline)" if same_as else ""
    timeline = timeline_figure(doc, f"Where the cycles go, per pass and unit: {label}{also}") if timeline else None
    bandwidth = bandwidth_figure(doc, f"Bandwidth per memory: {label}") if bandwidth_plot else None
    figs = []
    if timeline is not None:
        figs.append(("Where the cycles go", [(timeline, f"Each unit's share of its cycles in each state, pass by pass "
                     f"(bars as wide as the pass's modelled time; {t.get('timing.seconds', 0) * 1e3:.3f} ms in all, "
                     f"bottleneck {t.get('timing.bottleneck', '')}). Replicated units are summed over their "
                     f"replicas. {what}")]))
    if bandwidth is not None:
        figs.append(("Bandwidth per memory", [(bandwidth, f"Bytes moved per memory over the modelled time. {what}")]))
    rows = costliest_draws(doc, trace_lines=read_trace_lines(doc, folder))
    tables = [(f"Costliest draw calls: {label}", DRAW_HEAD, rows)] if rows else []
    return figs, tables


def run_headline(doc: dict) -> list[list[str]]:
    """A run report's opening table, from stats.json's totals: time, bottleneck, what accumulation
    costs, how much of the geometry reached the screen, and the costliest draw call."""
    t = doc.get("totals", {})
    frames = max(1, len(doc.get("frames", [])))
    seconds = t.get("timing.seconds", 0.0)
    rows = [["modelled time", f"{1e3 * seconds:.3f} ms for {frames} frame{'s' if frames != 1 else ''} "
             f"({1e3 * seconds / frames:.3f} ms a frame, {frames / seconds if seconds else 0:.1f} frames/s)"],
            ["bottleneck", f"{t.get('timing.bottleneck', '?')}, busy {100 * t.get('timing.bottleneck_busy_share', 0):.0f}% "
             "of the time"],
            ["accumulation", f"{100 * t.get('timing.accum_share', 0):.1f}% of the time "
             f"({1e3 * t.get('timing.accum_seconds', 0):.3f} ms)"]]
    tin, tup = t.get("poly_engine.triangles_in", 0), t.get("poly_engine.triangles_set_up", 0)
    if tin:
        rows.append(["triangles drawn", f"{tup:,} of the {tin:,} that reached setup ({100 * tup / tin:.0f}%; the rest "
                     "had zero area once snapped)"])
    draws = costliest_draws(doc, n=1)
    if draws:
        rows.append(["costliest draw call", ", ".join(f"{h} {v}" for h, v in zip(DRAW_HEAD, draws[0]) if v)])
    return rows


def run_report(folder, out=None) -> Path:
    """Write OUT (default RUN_DIR/report)/index.html, report.md and the PNGs of one run; returns OUT."""
    from archsim.analysis.report import headline_block, write_page
    from archsim.tools.stats import load_stats

    folder = Path(folder)
    doc = load_stats(folder)
    if not doc.get("totals", {}).get("timing.ticks"):
        raise OutputError(f"{folder}: the run has no timing figures (run without --no-timing to report on it)")
    out = Path(out) if out is not None else folder / "report"
    from archsim.core.outputs import check_destination

    check_destination(out, "index.html", "archsim report")
    label = Path(doc.get("run", {}).get("trace", folder.name)).name
    figs, tables = run_sections(doc, folder, label)
    run = doc.get("run", {})
    frames = len(doc.get("frames", []))
    sets = "".join(f" --set {o}" for o in run.get("overrides", []))
    intro = (f"{run.get('trace', '?')} on {run.get('machine', '?')} ({run.get('config', '?')}), {frames} "
             f"frame{'s' if frames != 1 else ''}. Made by `archsim run {run.get('config', 'CONFIG')} "
             f"{run.get('trace', 'TRACE')}{sets} -o DIR && archsim report DIR`.")
    blocks = [headline_block(run_headline(doc))]
    blocks += [("figures", heading, f) for heading, f in figs]
    return write_page(out, f"archsim run report: {label}", intro, blocks, tables)
