"""The timing model fed by the units (archsim/timing/pipeline.py): hand-computed cycles, interleave
imbalance, FIFO depths that change timing only, exact per-pass accounting, hardware against software
accumulation."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest

from archsim.core.config import load_config
from archsim.machine import Machine
from archsim.core.trace import TraceWriter, read_trace
from archsim.timing.topology import layout

ROOT = Path(__file__).resolve().parents[2]
VGX = ROOT / "configs" / "vgx.toml"
FIFOS = ("vertex_reorganizer", "poly_engine", "area_engine", "span_processor", "image_engine")


def run(config, trace_path):
    frames = []
    stats = Machine(config, read_trace(trace_path)).run(lambda i, rgba: frames.append(rgba.copy()))
    return stats, frames


def one_pixel_trace(path: Path) -> Path:
    """One unlit triangle covering exactly the pixel (0, 0) of a 4x4 window, then swap."""
    ndc = lambda v: v / 2 - 1  # noqa: E731 - window x or y of a 4-pixel window in normalised coordinates
    pos = np.array([[ndc(0.1), ndc(0.1), 0.0], [ndc(1.4), ndc(0.1), 0.0], [ndc(0.1), ndc(1.4), 0.0]])
    with TraceWriter(path, (4, 4)) as w:
        w.cmd("draw_arrays", "triangles", {"vertex": pos})
        w.cmd("swap")
    return path


def test_a_lone_triangle_takes_the_sum_of_its_services(tmp_path):
    cfg = load_config(VGX)
    stats, _ = run(cfg, one_pixel_trace(tmp_path / "t.jsonl"))
    t = stats.timing_totals
    assert stats.totals()["image_engine[0].fragments"] == 1
    clocks = [getattr(cfg, k).clock_mhz for k in ("host", "geometry_engine", "vertex_reorganizer", "poly_engine",
                                                  "area_engine", "span_processor", "image_engine")]
    tick_mhz = math.lcm(*(int(c * 1000) for c in clocks)) / 1000
    assert stats.clock_mhz == tick_mhz

    def ticks(section, cycles):
        return round(cycles * tick_mhz / getattr(cfg, section).clock_mhz)

    ge = ticks("geometry_engine", cfg.geometry_engine.vertex_cycles)
    # the third vertex leaves the geometry engine after 3 vertex times, then one item per unit on the
    # pixel's path: reorganizer (the vertex), poly engine (the triangle), area engine (its one span),
    # span processor (the span's setup and its fragment), image engine (a colour write of 4 bytes)
    ie = cfg.image_engine
    expected = (3 * ge + ticks("vertex_reorganizer", cfg.vertex_reorganizer.vertex_cycles)
                + ticks("poly_engine", cfg.poly_engine.triangle_cycles)
                + ticks("area_engine", cfg.area_engine.span_cycles)
                + ticks("span_processor", cfg.span_processor.span_cycles + cfg.span_processor.fragment_cycles)
                + ticks("image_engine", ie.fragment_cycles + 4 / ie.memory_bytes_per_cycle))
    assert t["timing.cycles"] == expected
    assert t["image_engine[0].busy_cycles"] == ticks("image_engine", ie.fragment_cycles + 4 / ie.memory_bytes_per_cycle)
    # the swap is a command: the geometry engine's fourth item, done long before the pixel is
    assert t["geometry_engine.busy_cycles"] == 3 * ge + ticks("geometry_engine", cfg.geometry_engine.command_cycles)
    assert t["timing.seconds"] == pytest.approx(expected / (tick_mhz * 1e6))


def sliver_trace(path: Path, column: int) -> Path:
    """A quad one pixel wide and 40 tall in column `column` of a 64x64 window."""
    ndc = lambda v: v / 32 - 1  # noqa: E731
    x0 = column + 0.1
    pos = np.array([[ndc(x), ndc(y), 0.0] for x, y in ((x0, 2.0), (x0 + 0.8, 2.0), (x0 + 0.8, 42.0), (x0, 42.0))])
    with TraceWriter(path, (64, 64)) as w:
        w.cmd("draw_arrays", "quads", {"vertex": pos})
        w.cmd("swap")
    return path


@pytest.mark.parametrize("column", [7, 12])
def test_a_vertical_sliver_keeps_one_span_processor_busy(tmp_path, column):
    cfg = load_config(VGX)
    n_sp, n_ie = cfg.raster.span_processors, cfg.raster.image_engines_per_span_processor
    stats, _ = run(cfg, sliver_trace(tmp_path / "s.jsonl", column))
    t = stats.timing_totals
    assert stats.totals()[f"span_processor[{column % n_sp}].fragments"] == 40
    busy = [t[f"span_processor[{i}].busy_cycles"] for i in range(n_sp)]
    assert busy[column % n_sp] > 0 and sum(busy) == busy[column % n_sp]
    engines = [t[f"image_engine[{j}].busy_cycles"] for j in range(n_sp * n_ie)]
    mine = range((column % n_sp) * n_ie, (column % n_sp + 1) * n_ie)
    assert all(engines[j] > 0 for j in mine) and all(engines[j] == 0 for j in range(len(engines)) if j not in mine)
    # the 40 fragments are served one after the other by one span processor: the busiest unit but for
    # the geometry engine's four vertices
    sp_busy = busy[column % n_sp]
    assert all(t[f"{u}.busy_cycles"] < sp_busy for u in ("vertex_reorganizer", "poly_engine", "area_engine"))
    assert max(engines) < sp_busy


def with_fifos(cfg, depth: int):
    return dataclasses.replace(cfg, **{k: dataclasses.replace(getattr(cfg, k), fifo_depth=depth) for k in FIFOS})


def test_fifo_depths_change_timing_only():
    cfg = load_config(VGX)
    trace = ROOT / "traces" / "lit-mesh.jsonl"
    results = {d: run(with_fifos(cfg, d), trace) for d in (1, 2, 8, 64)}
    base_stats, base_frames = results[8]
    base_work = base_stats.totals()
    cycles = {}
    for d, (stats, frames) in results.items():
        assert len(frames) == len(base_frames) and all(np.array_equal(a, b) for a, b in zip(frames, base_frames))
        assert stats.totals() == base_work  # every work record and byte count
        cycles[d] = stats.timing_totals["timing.cycles"]
    # deeper FIFOs never delay anything, and depth 1 does cost cycles here
    assert cycles[64] <= cycles[8] <= cycles[2] <= cycles[1]
    assert cycles[1] > cycles[64]


def test_every_pass_and_frame_accounts_for_every_cycle():
    cfg = load_config(VGX)
    stats, _ = run(cfg, ROOT / "traces" / "accum-demo.jsonl")
    totals = stats.timing_totals
    units = [k[:-len(".busy_cycles")] for k in totals if k.endswith(".busy_cycles")]
    frame_cycles = 0
    for frame in stats.frames:
        intervals = [p["stats"] for p in frame["passes"]] + [frame["timing"]]
        for figs in intervals:
            for u in units:
                parts = (figs[f"{u}.busy_cycles"], figs[f"{u}.stalled_cycles"], figs[f"{u}.starved_cycles"])
                assert min(parts) >= 0 and sum(parts) == figs["timing.cycles"], (u, parts)
        frame_cycles += frame["timing"]["timing.cycles"]
    assert frame_cycles == totals["timing.cycles"]  # the demo ends with a swap
    for u in units:  # attribution to intervals conserves the busy and stalled cycles
        assert sum(f["timing"][f"{u}.busy_cycles"] for f in stats.frames) == totals[f"{u}.busy_cycles"]
        assert sum(f["timing"][f"{u}.stalled_cycles"] for f in stats.frames) == totals[f"{u}.stalled_cycles"]
    # one pass per ACCUMULATE
    assert sum(len(f["passes"]) for f in stats.frames) == stats.totals()["accumulation_buffer.accumulate_ops"]


def test_software_accumulation_gives_the_same_images_more_slowly():
    trace = ROOT / "traces" / "lit-mesh.jsonl"
    hw, hw_frames = run(load_config(VGX), trace)
    sw, sw_frames = run(load_config(ROOT / "configs" / "vgx-base.toml"), trace)
    assert all(np.array_equal(a, b) for a, b in zip(hw_frames, sw_frames))
    h, s = hw.timing_totals, sw.timing_totals
    assert s["timing.cycles"] > h["timing.cycles"]
    assert s["timing.accum_share"] > h["timing.accum_share"] > 0
    assert s["host.busy_cycles"] > 0 and "host.busy_cycles" not in h
    # software accumulation moves no accumulation bytes through the image engines' memory timing,
    # but the functional traffic (now host memory) is the same
    assert sw.totals()["memory.accum.bytes_read"] == hw.totals()["memory.accum.bytes_read"]


# ------------------------------------------------------------------- random traces: chunks == stepped

from hypothesis import HealthCheck, given, note, settings, strategies as st  # noqa: E402

from archsim.timing.stepped import simulate_stepped  # noqa: E402

SLOW_CLOCKS = [f"{k}.clock_mhz=10" for k in ("host", "geometry_engine", "vertex_reorganizer", "poly_engine",
                                              "area_engine", "span_processor", "image_engine")]
coords = st.floats(-1.2, 1.2, allow_nan=False).map(lambda v: round(v, 3))


@st.composite
def small_traces(draw):
    """Commands of a random 12x12 trace: triangles, clears, accumulation ops, pixel writes, state."""
    cmds = []
    for _ in range(draw(st.integers(1, 5))):
        kind = draw(st.sampled_from(["tris", "tris", "clear", "accum", "pixels", "state"]))
        if kind == "tris":
            n = 3 * draw(st.integers(1, 2))
            pos = np.array([[draw(coords), draw(coords), draw(st.sampled_from([0.0, 0.5]))] for _ in range(n)])
            cmds.append(("draw_arrays", "triangles", {"vertex": pos}))
        elif kind == "clear":
            cmds.append(("clear", draw(st.sampled_from([["color"], ["color", "depth"], ["accum"], ["depth"]]))))
        elif kind == "accum":
            cmds.append(("accum", draw(st.sampled_from(["accumulate", "load", "return", "mult"])), 0.5))
        elif kind == "pixels":
            img = np.full((draw(st.integers(1, 3)), draw(st.integers(1, 5)), 4), 200, np.uint8)
            cmds.append(("disable", "depth_test"))  # pixel rectangles take no per-fragment operations
            cmds.append(("draw_pixels", draw(st.integers(0, 10)), draw(st.integers(0, 10)), img))
        else:
            cmds.append(draw(st.sampled_from([("enable", "depth_test"), ("disable", "depth_test"),
                                              ("shade_model", "flat")])))
    return cmds


def recorded_run(tmp_path, cmds, overrides):
    path = tmp_path / "r.jsonl"
    with TraceWriter(path, (12, 12)) as w:
        for c in cmds:
            w.cmd(*c)
        w.cmd("swap")
    machine = Machine(load_config(VGX, overrides), read_trace(path))
    machine.timing.recorded = []
    stats = machine.run(lambda i, rgba: None)
    return machine, stats


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(small_traces(), st.lists(st.integers(1, 4), min_size=5, max_size=5), st.sampled_from(["hardware", "software"]))
def test_random_traces_chunked_timing_equals_the_stepped_reference(tmp_path, cmds, depths, accum):
    overrides = SLOW_CLOCKS + [f"{u}.fifo_depth={d}" for u, d in zip(FIFOS, depths)]
    overrides += ["accum.implementation=software"] if accum == "software" else []
    note(repr(cmds))
    machine, stats = recorded_run(tmp_path, cmds, overrides)
    net = machine.timing.recorded_network()
    net.validate()
    ref = simulate_stepped(net, max_cycles=2_000_000)
    t = stats.timing_totals
    assert machine.timing.chunks.drain_cycle == ref.total_cycles
    for u, name in enumerate(net.unit_names):
        assert t[f"{name}.busy_cycles"] == ref.busy[u], name
        assert t[f"{name}.stalled_cycles"] == ref.stalled[u], name
        if accum == "hardware":  # the run ends when the network drains (no host work after it)
            assert t[f"{name}.starved_cycles"] == ref.starved[u], name
    if accum == "hardware":
        assert t["timing.cycles"] == ref.total_cycles


def test_each_draw_call_is_charged_the_cycles_it_adds_with_its_busiest_unit(tmp_path):
    """A frame's draw calls, in trace order, each with the cycles it added to the end of the work before
    it: together they are the frame's cycles but for the swap's own command, and a draw call whose
    triangles cover the window costs more than one that covers a pixel, on the units that do its pixels."""
    small = np.array([[-1.0, -1.0, 0.0], [-0.9, -1.0, 0.0], [-1.0, -0.9, 0.0]])
    big = np.array([[-1.0, -1.0, 0.0], [3.0, -1.0, 0.0], [-1.0, 3.0, 0.0]])
    path = tmp_path / "t.jsonl"
    with TraceWriter(path, (64, 64)) as w:
        w.cmd("draw_arrays", "triangles", {"vertex": small})
        w.cmd("draw_arrays", "triangles", {"vertex": big})
        w.cmd("draw_arrays", "triangles", {"vertex": small})
        w.cmd("swap")
    stats, _ = run(load_config(VGX), path)
    frame = stats.frames[0]
    table = frame["draw_calls"]
    assert table["columns"] == ["line", "cycles", "busiest_unit", "busiest_busy_cycles"]
    rows = table["rows"]
    assert [r[0] for r in rows] == [2, 3, 4]
    cycles = [r[1] for r in rows]
    assert all(c >= 0 for c in cycles) and cycles[1] > 10 * max(cycles[0], cycles[2], 1)
    assert rows[1][2].startswith("image_engine[") or rows[1][2].startswith("span_processor[")
    assert sum(cycles) <= frame["timing"]["timing.cycles"]
    swap = layout(load_config(VGX)).costs["geometry_engine"].ticks(
        layout(load_config(VGX)).costs["geometry_engine"].q["command"])  # the swap's geometry engine ticks
    assert frame["timing"]["timing.cycles"] - sum(cycles) <= swap
