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


def test_a_lone_triangle_takes_its_services_on_each_units_clock_edges(tmp_path):
    """One triangle covering one pixel, by hand: the host sends its 3 vertices over the bus, each waits
    for the geometry engine's next clock edge after the clock crossing, and its pixel's items then go
    down one unit after another, each starting on its own unit's edge (a crossing's latency where the
    clock changes) and taking whole cycles of its clock."""
    cfg = load_config(VGX)
    stats, _ = run(cfg, one_pixel_trace(tmp_path / "t.jsonl"))
    t = stats.timing_totals
    assert stats.totals()["image_engine[0].fragments"] == 1
    names = ("host", "geometry_engine", "vertex_reorganizer", "poly_engine", "area_engine", "span_processor",
             "image_engine")
    khz = {k: round(getattr(cfg, k).clock_mhz * 1000) for k in names}
    base = math.lcm(*khz.values())
    assert stats.clock_mhz == base / 1000  # the common time base
    period = {k: base // v for k, v in khz.items()}
    edge = lambda tick, unit: -(-tick // period[unit]) * period[unit]  # noqa: E731 - the unit's next clock edge
    cycles = lambda unit, c: math.ceil(c) * period[unit]  # noqa: E731 - whole cycles of the unit's clock
    cross = lambda unit, up: getattr(cfg, unit).crossing_cycles * period[unit] if khz[unit] != khz[up] else 0  # noqa: E731
    host = cfg.host
    send = cycles("host", host.vertex_bytes / host.bus_bytes_per_cycle)
    g = cycles("geometry_engine", cfg.geometry_engine.vertex_cycles)
    free = 0  # the geometry engine's last leave
    for k in range(3):  # the host sends vertex k from k * send; the geometry engine takes it at its edge
        start = edge(max((k + 1) * send + cross("geometry_engine", "host"), free), "geometry_engine")
        free = start + g
    tick = free
    for unit, up, c in (("vertex_reorganizer", "geometry_engine", cfg.vertex_reorganizer.vertex_cycles),
                        ("poly_engine", "vertex_reorganizer", cfg.poly_engine.triangle_cycles),
                        ("area_engine", "poly_engine", cfg.area_engine.span_cycles),
                        ("span_processor", "area_engine", cfg.span_processor.span_cycles
                         + cfg.span_processor.fragment_cycles),
                        # the image engine: the fragment and its colour write (no depth test)
                        ("image_engine", "span_processor", cfg.image_engine.fragment_cycles
                         + cfg.image_engine.colour_access_cycles)):
        tick = edge(tick + cross(unit, up), unit) + cycles(unit, c)
    assert t["timing.ticks"] == tick
    assert t["timing.seconds"] == pytest.approx(tick / (base * 1e3))
    assert t["image_engine[0].busy_cycles"] == math.ceil(cfg.image_engine.fragment_cycles
                                                         + cfg.image_engine.colour_access_cycles)
    # the swap is a command: the geometry engine's fourth item, done long before the pixel is
    assert t["geometry_engine.busy_cycles"] == 3 * cfg.geometry_engine.vertex_cycles + cfg.geometry_engine.command_cycles
    assert t["host.busy_cycles"] == 3 * send // period["host"] + math.ceil(host.command_bytes / host.bus_bytes_per_cycle)
    # in its own cycles every unit's four states add up to the run
    for unit in ("host", "geometry_engine", "image_engine[3]"):
        parts = [t[f"{unit}.{s}_cycles"] for s in ("busy", "stalled", "starved", "idle")]
        assert sum(parts) * period[unit.split("[")[0]] == pytest.approx(tick)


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
        cycles[d] = stats.timing_totals["timing.ticks"]
    # deeper FIFOs never delay anything, and depth 1 does cost cycles here
    assert cycles[64] <= cycles[8] <= cycles[2] <= cycles[1]
    assert cycles[1] > cycles[64]


STATES = ("busy", "stalled", "starved", "idle")


def test_every_pass_and_frame_accounts_for_every_tick():
    cfg = load_config(VGX)
    stats, _ = run(cfg, ROOT / "traces" / "accum-demo.jsonl")
    totals = stats.timing_totals
    lay = layout(cfg)
    period = dict(zip(lay.unit_names, lay.period.tolist()))
    units = [k[:-len(".busy_cycles")] for k in totals if k.endswith(".busy_cycles")]
    assert set(units) == set(lay.unit_names)
    frame_ticks = 0
    for frame in stats.frames:
        intervals = [p["stats"] for p in frame["passes"]] + [frame["timing"]]
        for figs in intervals:
            for u in units:  # the four states in the unit's own cycles add up to the interval
                parts = [figs[f"{u}.{s}_cycles"] for s in STATES]
                assert min(parts) >= -1e-9 and sum(parts) * period[u] == pytest.approx(figs["timing.ticks"]), (u, parts)
        frame_ticks += frame["timing"]["timing.ticks"]
    assert frame_ticks == totals["timing.ticks"]  # the demo ends with a swap
    for u in units:  # attribution to intervals conserves every state
        for s in STATES:
            assert sum(f["timing"][f"{u}.{s}_cycles"] for f in stats.frames) == pytest.approx(
                totals[f"{u}.{s}_cycles"], abs=1e-6), (u, s)
    # one pass per ACCUMULATE
    assert sum(len(f["passes"]) for f in stats.frames) == stats.totals()["accumulation_buffer.accumulate_ops"]


def test_software_accumulation_gives_the_same_images_more_slowly():
    trace = ROOT / "traces" / "lit-mesh.jsonl"
    hw, hw_frames = run(load_config(VGX), trace)
    sw, sw_frames = run(load_config(ROOT / "configs" / "vgx-base.toml"), trace)
    assert all(np.array_equal(a, b) for a, b in zip(hw_frames, sw_frames))
    h, s = hw.timing_totals, sw.timing_totals
    assert s["timing.seconds"] > h["timing.seconds"]
    assert s["timing.accum_share"] > h["timing.accum_share"] > 0
    assert s["host.busy_cycles"] > 10 * h["host.busy_cycles"] > 0  # the host accumulates, not just sends
    assert s["timing.bottleneck"] == "host"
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
        kind = draw(st.sampled_from(["tris", "tris", "clear", "accum", "pixels", "state", "resolve"]))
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
        elif kind == "resolve":  # a multisample framebuffer's (a command's time without one)
            cmds.append(("resolve",))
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
@given(small_traces(), st.lists(st.integers(1, 4), min_size=5, max_size=5), st.sampled_from(["hardware", "software"]),
       st.sampled_from([1, 4]))
def test_random_traces_chunked_timing_equals_the_stepped_reference(tmp_path, cmds, depths, accum, samples):
    overrides = SLOW_CLOCKS + [f"{u}.fifo_depth={d}" for u, d in zip(FIFOS, depths)]
    overrides += ["accum.implementation=software"] if accum == "software" else []
    overrides += [f"raster.samples={samples}"]  # 4: each fragment's image engine time from its covered samples
    note(repr(cmds))
    machine, stats = recorded_run(tmp_path, cmds, overrides)
    net = machine.timing.recorded_network()
    net.validate()
    ref = simulate_stepped(net, max_cycles=2_000_000)
    t = stats.timing_totals
    assert machine.timing.chunks.drain_cycle == ref.total_cycles == t["timing.ticks"]
    for u, name in enumerate(net.unit_names):  # every state of every unit, in its own cycles
        p = int(net.period[u])
        for state in STATES:
            assert t[f"{name}.{state}_cycles"] * p == pytest.approx(getattr(ref, state)[u], abs=1e-6), (name, state)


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
    assert table["columns"] == ["line", "ticks", "busiest_unit", "busiest_busy_cycles"]
    rows = table["rows"]
    assert [r[0] for r in rows] == [2, 3, 4]
    cycles = [r[1] for r in rows]
    # the first pays the empty pipeline's latency; the small one after the big one hides behind it
    assert all(c >= 0 for c in cycles) and cycles[1] > 5 * cycles[0] and cycles[1] > 10 * max(cycles[2], 1)
    assert rows[1][2].startswith("image_engine[") or rows[1][2].startswith("span_processor[")
    assert sum(cycles) <= frame["timing"]["timing.ticks"]
    lay = layout(load_config(VGX))
    host, ge = lay.costs["host"], lay.costs["geometry_engine"]
    swap = (host.ticks(host.q["command"]) + lay.latency[lay.first["geometry_engine"]] + ge.period
            + ge.ticks(ge.q["command"]))  # the swap's trip: sent, crossed to the next edge, executed
    assert frame["timing"]["timing.ticks"] - sum(cycles) <= swap


def _bottleneck(tmp_path, config, build, window):
    path = tmp_path / "b.jsonl"
    with TraceWriter(path, window) as w:
        build(w)
        w.cmd("swap")
    stats, _ = run(load_config(ROOT / "configs" / config), path)
    return stats.timing_totals["timing.bottleneck"]


def test_the_bottleneck_names_the_host_the_geometry_engine_or_the_image_engines(tmp_path):
    # a mesh of small lit triangles on the VGX: the geometry engine (the calibration's own workload)
    stats, _ = run(load_config(VGX), ROOT / "traces" / "calib-mesh-lit.jsonl")
    assert stats.timing_totals["timing.bottleneck"] == "geometry_engine"
    # a multi-pass trace with software accumulation: the host
    stats, _ = run(load_config(ROOT / "configs" / "vgx-base.toml"), ROOT / "traces" / "fig3-3x3.jsonl")
    assert stats.timing_totals["timing.bottleneck"] == "host"
    # full-window accumulation ops on the VGX's accumulation hardware: an image engine
    busiest = _bottleneck(tmp_path, "vgx.toml", lambda w: [w.cmd("accum", "accumulate", 0.25) for _ in range(8)],
                          (640, 512))
    assert busiest.startswith("image_engine[")


def test_a_convolution_waits_for_the_pixels_it_reads(tmp_path):
    """Column 10 (span processor 0's, with 10 of them) is written by a long draw call just before an
    accum_convolve: span processor 1's engines, whose pixels at column 11 read column 10, start their
    convolution only after span processor 0's engines have written it."""
    ndc = lambda v: v / 16 - 1  # noqa: E731 - window pixels of the 32-wide window
    sliver = np.array([[ndc(x), ndc(y), 0.0] for x, y in ((10.1, 0.0), (10.9, 0.0), (10.9, 8.0), (10.1, 8.0))])
    path = tmp_path / "c.jsonl"
    with TraceWriter(path, (32, 8)) as w:
        for _ in range(30):
            w.cmd("draw_arrays", "quads", {"vertex": sliver})
        w.cmd("accum_convolve", [0.0, 0.0, 0.0, 0.5, 0.5, 0.0, 0.0, 0.0, 0.0])
        w.cmd("swap")
    machine = Machine(load_config(VGX), read_trace(path))
    machine.timing.recorded = []
    machine.run(lambda i, rgba: None)
    from archsim.timing.fast import simulate

    net = machine.timing.recorded_network()
    timing = simulate(net)
    lay, n_ie = machine.timing.layout, 4
    ie0 = lay.first["image_engine"]
    sp0_engines = set(range(ie0, ie0 + n_ie))
    sp1_engines = set(range(ie0 + n_ie, ie0 + 2 * n_ie))
    last = len(machine.timing.recorded[-1][0])  # the convolve is the last chunk but the swap's
    conv = machine.timing.recorded[-2]
    first_conv = net.n_items - last - len(conv[0])
    written = max(timing.leave[j] for j in range(first_conv) if net.item_unit[j] in sp0_engines)
    conv_sp1 = [timing.start[j] for j in range(first_conv, first_conv + len(conv[0])) if net.item_unit[j] in sp1_engines]
    assert conv_sp1 and min(conv_sp1) >= written


def test_a_chunk_that_would_pass_max_ticks_is_refused_and_one_that_fits_is_solved():
    """The timing model's time is int64 up to MAX_TICKS: a chunk whose services, one after another from
    the run's end, would pass it is a ValueError before its solve (PipelineTiming._solve), decided by
    the exact sum where the quick bound (the largest service times the items) cannot decide."""
    from archsim.timing.pipeline import PipelineTiming
    from archsim.timing.topology import MAX_TICKS

    timing = PipelineTiming(load_config(VGX))
    host, period = timing.ids[0], timing.costs["host"].period
    timing.chunks._drain = MAX_TICKS - 100 * period  # the run so far ends 100 host cycles before the limit
    units, parents = np.array([host, host]), np.array([-1, -1])
    timing._solve(units, np.array([60, 30]) * period, parents)  # 90 cycles fit; 2 x 60 would not
    timing.chunks._drain = MAX_TICKS - 100 * period
    with pytest.raises(ValueError, match="overflows the timing model's int64 time"):
        timing._solve(units, np.array([60, 50]) * period, parents)


def test_a_draw_call_that_would_pass_max_ticks_is_refused_and_one_that_fits_is_solved():
    """A draw call's items are never made as arrays (items.draw_chunk solves them as it makes them), so
    its bound on the run's time is taken from its parts: the largest service times the items, then the
    exact sum of its services where that cannot decide (PipelineTiming.draw, _check_room)."""
    from archsim.core.records import DrawItems
    from archsim.timing.pipeline import PipelineTiming
    from archsim.timing.topology import MAX_TICKS

    def draw(room_ticks: int):
        timing = PipelineTiming(load_config(VGX))
        timing.chunks._drain = MAX_TICKS - room_ticks
        none = np.zeros(0, np.int64)
        # three unlit vertices and no triangle: their host, geometry engine and reorganizer items
        timing.consume(DrawItems(vertices=3, lights=0, clipped_at_vertex=np.zeros(3, np.int64),
                                 triangle_vertex=none, span_triangle=none, span_length=none, engine=none,
                                 outcomes=None))
        return timing

    timing = PipelineTiming(load_config(VGX))
    host, ge, vr = (timing.costs[k] for k in ("host", "geometry_engine", "vertex_reorganizer"))
    services = [int(host.ticks(host.q["vertex"])), int(ge.ticks(ge.q["vertex"])), int(vr.ticks(vr.q["vertex"]))]
    total = 3 * sum(services)
    assert 9 * max(services) > total  # so the quick bound alone cannot decide the next two
    solved = draw(total)  # fits exactly: the exact sum decides
    assert solved.chunks.busy[solved.ids[0]] == 3 * services[0]
    with pytest.raises(ValueError, match="overflows the timing model's int64 time"):
        draw(total - 1)


def test_a_state_change_of_n_commands_times_as_n_state_changes():
    """StateChange.commands (the machine's state commands in a row as one record) costs what as many
    single records cost: the pending commands go ahead of the next chunk either way."""
    from archsim.core.records import StateChange, Swap
    from archsim.timing.pipeline import PipelineTiming

    def run(records):
        timing = PipelineTiming(load_config(VGX))
        for r in records:
            timing.consume(r)
        timing.finish(1)
        return timing.end, timing.report()

    singles, counted = run([StateChange() for _ in range(5)] + [Swap()]), run([StateChange(commands=5), Swap()])
    assert singles == counted and singles[0] > run([StateChange(commands=4), Swap()])[0]


def test_a_batchs_command_ticks_are_the_costs_own_kept_and_refused_past_max_ticks(monkeypatch):
    """PipelineTiming._command_table, the ticks items.batch_calls looks a batch's command counts up in:
    each count's the costs' _command_ticks, kept until a larger count comes, and a count whose ticks
    would pass MAX_TICKS the costs' own ValueError."""
    from archsim.timing import topology
    from archsim.timing.pipeline import PipelineTiming

    timing = PipelineTiming(load_config(VGX))
    host, ge = timing._command_table(3)
    for k in range(1, 4):
        assert (host[k], ge[k]) == tuple(int(t) for t in timing._command_ticks(k))
    assert timing._command_table(2)[0] is host  # kept
    assert len(timing._command_table(9)[0]) == 10
    grown = timing._command_table(10)  # grown to twice its size: counts that creep up make it a few times
    assert len(grown[0]) == 20
    assert [(int(h), int(g)) for h, g in zip(*grown)] == [tuple(int(t) for t in timing._command_ticks(k))
                                                          for k in range(20)]
    fits = max(int(host[1]), int(ge[1]))  # one command's ticks fit, three commands' do not
    assert max(int(host[3]), int(ge[3])) > fits
    monkeypatch.setattr(topology, "MAX_TICKS", fits)
    timing = PipelineTiming(load_config(VGX))
    timing._command_table(1)
    with pytest.raises(ValueError, match="overflows the timing model's int64 time"):
        timing._command_table(3)
    # two commands fit and three do not: the doubled table (to 3) would pass MAX_TICKS, the counts asked do not
    two = max(int(host[2]), int(ge[2]))
    assert max(int(host[3]), int(ge[3])) > two
    monkeypatch.setattr(topology, "MAX_TICKS", two)
    timing = PipelineTiming(load_config(VGX))
    timing._command_table(1)
    assert len(timing._command_table(2)[0]) == 3
