"""`archsim run`: one trace on one machine config, results staged and then moved into place."""

from __future__ import annotations

from pathlib import Path

from archsim import __version__
from archsim.core import kernel_builds
from archsim.core.config import load_config, to_toml
from archsim.machine import Machine
from archsim.core.outputs import ResultDir, write_png, write_text
from archsim.core.stats import to_text
from archsim.core.trace import read_trace


def run(config_path: str, trace_path: str, out: str, overrides=(), timing: bool = True) -> str:
    """Run the trace, write DIR/frame-NNNN.png, stats.json and config.resolved.toml; return a summary.
    timing False: the functional models only (no cycles in the stats)."""
    cfg = load_config(config_path, overrides)
    kernel_builds.expect(cfg)  # a first run's background compiles start with this config's builds
    trace = read_trace(trace_path)
    machine = Machine(cfg, trace, timing=timing)
    results = ResultDir(out)
    try:
        frames = []

        def on_frame(index, rgba):
            name = f"frame-{index:04d}.png"
            write_png(results.path(name), rgba)
            frames.append(name)

        stats = machine.run(on_frame)
        for frame, name in zip(stats.frames, frames):
            frame["image"] = name
        run_info = {"archsim": __version__, "config": str(config_path), "overrides": list(overrides),
                    "machine": cfg.machine.name, "trace": str(trace_path), "window": list(trace.window),
                    "commands": len(trace.commands)}
        write_text(results.path("stats.json"), stats.to_json(run_info))
        write_text(results.path("stats.txt"), to_text(stats.document(run_info)))
        header = (f"archsim {__version__}: resolved config of {config_path}"
                  + "".join(f"\n--set {o}" for o in overrides))
        write_text(results.path("config.resolved.toml"), to_toml(cfg, header))
        results.commit()
    except BaseException:
        results.discard()
        raise
    return summary(cfg, trace, stats, Path(out), frames)


def _bytes(n: int) -> str:
    for unit, size in (("GB", 1e9), ("MB", 1e6), ("kB", 1e3)):
        if n >= size:
            return f"{n / size:.2f} {unit}"
    return f"{n} B"


def summary(cfg, trace, stats, out: Path, frames: list[str]) -> str:
    totals = stats.totals()
    w, h = trace.window
    lines = [f"archsim: {trace.path} on {cfg.machine.name} ({w}x{h} window, {len(trace.commands)} commands)",
             f"  frames      {len(frames)} written to {out}/"
             + (f" ({frames[0]} .. {frames[-1]})" if len(frames) > 1 else f" ({frames[0]})" if frames
                else " (the trace never swaps)")]
    if "poly_engine.triangles_set_up" in totals:
        frags = [totals[f"span_processor[{i}].fragments"] for i in range(cfg.raster.span_processors)]
        passed = sum(v for k, v in totals.items() if k.startswith("image_engine[") and k.endswith(".passed"))
        lines.append(f"  geometry    {totals['geometry_engine.vertices']} vertices, "
                     f"{totals['poly_engine.triangles_set_up']} triangles set up "
                     f"({totals['geometry_engine.clipped']} clipped, {totals['vertex_reorganizer.culled']} culled)")
        if "multisample.samples_covered" in totals:  # the image engines' counts are of samples
            lines.append(f"  fragments   {sum(frags)} ({totals['multisample.samples_covered']} samples covered at "
                         f"{cfg.raster.samples} per pixel, {passed} passed), per span processor "
                         + " ".join(str(f) for f in frags))
        else:
            lines.append(f"  fragments   {sum(frags)} ({passed} passed), per span processor "
                         + " ".join(str(f) for f in frags))
    if "accumulation_buffer.accumulate_ops" in totals:
        ops = [(op, totals[f"accumulation_buffer.{op}_ops"], totals[f"accumulation_buffer.{op}_pixels"])
               for op in ("clear", "accumulate", "clear_accumulate", "load", "add", "mult", "return", "convolve")]
        lines.append("  accum ops   " + ", ".join(f"{op} {n}" for op, n, _ in ops if n)
                     + f"  ({cfg.accum.preset}: {cfg.accum.bits}-bit {'signed' if cfg.accum.signed else 'unsigned'}, "
                       f"{cfg.accum.arithmetic})")
        over = totals["accumulation_buffer.overflow_components"]
        if over:
            lines.append(f"  overflow    {over} component results wrapped or saturated ({cfg.accum.overflow})")
        clamped = totals["accumulation_buffer.values_clamped"]
        if clamped:
            lines.append(f"  clamped     {clamped} weights or scales clamped to the configured range")
        notice = precision_notice(cfg, trace)
        if notice:
            lines.append(f"  notice      {notice}")
    if "multisample.resolves" in totals:
        lines.append(f"  multisample {cfg.raster.samples} samples per pixel, {totals['multisample.resolves']} resolves of "
                     f"{totals['multisample.resolve_pixels']} pixels; sample memory read "
                     f"{_bytes(totals['multisample.sample_bytes_read'])}, written "
                     f"{_bytes(totals['multisample.sample_bytes_written'])}")
    lines.append(f"  {'memory':<10}  {'read':>10}  {'written':>10}")
    for mem in ("colour", "depth", "stencil", "accum"):
        r, wr = totals[f"memory.{mem}.bytes_read"], totals[f"memory.{mem}.bytes_written"]
        if r or wr:
            lines.append(f"  {mem:<10}  {_bytes(r):>10}  {_bytes(wr):>10}")
    lines += timing_summary(stats)
    lines.append(f"  stats       {out}/stats.json (and stats.txt), config {out}/config.resolved.toml")
    return "\n".join(lines)


def _ms(seconds: float) -> str:
    return f"{seconds * 1e3:.3f} ms"


def timing_summary(stats) -> list[str]:
    """The timing model's figures at a glance: time, frame rate, passes, bottleneck, utilization."""
    t = stats.timing_totals
    if not t:
        return []
    frames = [f["timing"] for f in stats.frames]
    line = f"  time        {_ms(t['timing.seconds'])}"
    if frames:
        per = sum(f["timing.seconds"] for f in frames) / len(frames)
        line += f"; {_ms(per)} per frame ({1 / per:.1f} frames/s)" if per else ""
    lines = [line]
    passes = [p["stats"]["timing.seconds"] for f in stats.frames for p in f["passes"]]
    if passes:
        lines.append(f"  passes      {len(passes)}, {_ms(sum(passes) / len(passes))} each on average; "
                     f"accumulation ops {100 * t['timing.accum_share']:.1f}% of the time")
    groups: dict[str, list[float]] = {}
    for key, value in t.items():
        if key.endswith(".utilization"):
            groups.setdefault(key.split("[")[0].split(".")[0], []).append(value)
    shown = ", ".join(f"{name.replace('_', ' ')} {100 * max(v):.0f}%" if len(v) == 1 else
                      f"{name.replace('_', ' ')}s {100 * min(v):.0f}-{100 * max(v):.0f}%" for name, v in groups.items())
    lines.append(f"  busy        {shown}")
    lines.append(f"  bottleneck  {t['timing.bottleneck']} (busy {100 * t['timing.bottleneck_busy_share']:.0f}% "
                 f"of the time); each unit counts its own clock's cycles in stats.json")
    return lines


def precision_notice(cfg, trace) -> str | None:
    """One line when the trace accumulates at weights below 1 (the 1/n idiom), which rounds every pass
    to the accumulation buffer's step; None otherwise. traces/README.md explains the idiom."""
    from archsim.core.stats import MemoryTraffic
    from archsim.memory.accumulation_buffer import AccumulationBuffer

    weights = [c["value"] for c in trace.commands
               if c.name == "accum" and c["op"] in ("accumulate", "load", "clear_accumulate") and 0 < abs(c["value"]) < 1]
    if not weights:
        return None
    acc = AccumulationBuffer(cfg.accum, 1, 1, MemoryTraffic())
    one = getattr(acc.arith, "one", acc.fmt.hi)  # full white, raw (Mesa's SNORM16: its largest value)
    fits = acc.fmt.hi // one
    return (f"{len(weights)} accumulation ops at weights below 1 (first {weights[0]:g}) round each pass to the "
            f"accumulation buffer's step (1/{one} of full white on {cfg.accum.preset}); accumulating at weight 1 "
            f"and returning 1/n keeps every bit while the n passes fit ({fits} of full white here; traces/README.md)")
