"""The command decoder and the run loop: every command is a setter or a unit's action, and every command
outside begin/end hands exactly one work record to the timing model, of the kind its command is."""

from __future__ import annotations

import numpy as np
import pytest

from archsim.core.config import load_config
from archsim.core.errors import TraceError
from archsim.core.records import AccumOp, Clear, DrawItems, PixelWrite, StateChange, Swap
from archsim.core.stats import MemoryTraffic
from archsim.core.trace import COMMANDS, TraceWriter, read_trace
from archsim.decoder import SETTERS
from archsim.machine import ACTIONS, MERGED, Machine
from hypothesis import given, strategies as st
from tests.tools.test_cli import VGX


class Recorder:
    """A timing model that keeps the records it is handed."""

    clock_khz = 0

    def __init__(self):
        self.records = []

    def consume(self, record):
        self.records.append(record)

    def finish(self, line):
        pass

    def report(self):
        return [({}, [], []) for r in self.records if isinstance(r, Swap)], {}

    def schema(self):
        return {}


def test_every_command_is_a_setter_or_an_action_of_one_unit():
    assert set(SETTERS) | set(ACTIONS) | set(MERGED) == set(COMMANDS)
    assert not set(SETTERS) & set(ACTIONS) and not (set(SETTERS) | set(ACTIONS)) & set(MERGED)


def _recorded(tmp_path, build):
    path = tmp_path / "t.jsonl"
    with TraceWriter(path, (8, 8)) as w:
        build(w)
    machine = Machine(load_config(VGX), read_trace(path))
    machine.timing = Recorder()
    machine.run(lambda i, rgba: None)
    return machine, machine.timing.records


def test_each_command_outside_begin_end_gives_one_record_of_its_kind(tmp_path):
    def build(w):
        w.cmd("viewport", 0, 0, 8, 8)  # state
        w.cmd("clear", ["color", "depth"])
        w.cmd("color", 1.0, 0.0, 0.0)  # state
        w.cmd("begin", "triangles")  # vertex data: none of its own
        for x, y in ((-1, -1), (1, -1), (-1, 1)):
            w.cmd("vertex", float(x), float(y))
        w.cmd("color", 0.0, 1.0, 0.0)  # inside begin/end: vertex data
        w.cmd("end")
        w.cmd("draw_arrays", "triangles", {"vertex": np.array([[-1, -1, 0], [1, -1, 0], [1, 1, 0]], float)})
        w.cmd("accum", "load", 1.0)
        w.cmd("accum", "return", 1.0)
        w.cmd("draw_pixels", 2, 2, np.full((2, 3, 4), 7, np.uint8))
        w.cmd("swap")

    machine, records = _recorded(tmp_path, build)
    kinds = [type(r) for r in records]
    assert kinds == [StateChange, Clear, StateChange, DrawItems, DrawItems, AccumOp, AccumOp, PixelWrite, Swap]
    draw = records[3]
    assert draw.vertices == 3 and draw.triangle_vertex.tolist() == [2]
    # each record carries the bytes its own command moved, and together they are the run's traffic
    assert records[-2].traffic.moved("colour") == 6 * 4  # 2 x 3 pixels of RGBA written
    assert records[0].traffic.total() == 0
    totals = sum(r.traffic.bytes for r in records)
    assert totals.tolist() == [[b.bytes_read, b.bytes_written] for b in machine.traffic.buffers.values()]
    # the owners of a box: every pixel of the 8x8 window once, for the clear
    assert records[1].owners.pixels == 64 and records[1].owners.per_engine().sum() == 64


def test_a_draw_call_reads_a_snapshot_kept_until_the_state_changes(tmp_path):
    tri = np.array([[-1, -1, 0], [1, -1, 0], [-1, 1, 0]], float)

    def build(w):
        w.cmd("draw_arrays", "triangles", {"vertex": tri})
        w.cmd("draw_arrays", "triangles", {"vertex": tri})
        w.cmd("translate", 0.5, 0.0, 0.0)
        w.cmd("draw_arrays", "triangles", {"vertex": tri})

    seen = []
    path = tmp_path / "t.jsonl"
    with TraceWriter(path, (8, 8)) as w:
        build(w)
    machine = Machine(load_config(VGX), read_trace(path))
    draw = machine.chain.draw_many
    machine.chain.draw_many = lambda batches, snap: (seen.append((len(batches), snap)), draw(batches, snap))[1]
    machine.run(lambda i, rgba: None)
    # the two calls under one snapshot run as one batch (Machine._flush); the translate makes a new one
    assert [n for n, _ in seen] == [2, 1] and seen[1][1] is not seen[0][1]
    assert not np.array_equal(seen[1][1].geometry.modelview, seen[0][1].geometry.modelview)


def test_a_refused_value_names_the_trace_line_and_command(tmp_path):
    path = tmp_path / "t.jsonl"
    with TraceWriter(path, (8, 8)) as w:
        w.cmd("pop_matrix")
    with pytest.raises(TraceError, match=r"t\.jsonl:2: pop_matrix: the modelview stack holds one matrix"):
        Machine(load_config(VGX), read_trace(path)).run(lambda i, rgba: None)


@given(st.lists(st.tuples(st.sampled_from(["colour", "depth", "stencil", "accum"]), st.booleans(),
                          st.integers(0, 10**12)), max_size=30), st.integers(0, 30))
def test_traffic_taken_command_by_command_adds_up_to_the_totals(moves, cut):
    traffic = MemoryTraffic()
    taken = []
    for i, (memory, write, n) in enumerate(moves):
        (traffic.write if write else traffic.read)(memory, n)
        if i == cut:
            taken.append(traffic.take())
    taken.append(traffic.take())
    assert traffic.take().total() == 0  # nothing since the last take
    total = sum(t.bytes for t in taken)
    assert total.tolist() == [[b.bytes_read, b.bytes_written] for b in traffic.buffers.values()]


def test_raster_pixels_land_at_the_raster_position_and_not_when_it_is_invalid(tmp_path):
    img = np.arange(2 * 3 * 3, dtype=np.uint8).reshape(2, 3, 3) * 10
    path = tmp_path / "r.jsonl"
    with TraceWriter(path, (16, 8)) as t:
        t.cmd("matrix_mode", "projection")
        t.cmd("ortho", 0, 16, 0, 8, -1, 1)
        t.cmd("raster_pos", 5, 2)
        t.cmd("draw_raster_pixels", img)
        t.cmd("swap")
        t.cmd("clear", ["color"])
        t.cmd("raster_pos", 20, 2)  # outside the view volume: invalid
        t.cmd("draw_raster_pixels", img)
        t.cmd("swap")
    frames = []
    Machine(load_config(VGX), read_trace(path), timing=False).run(lambda i, rgba: frames.append(rgba.copy()))
    want = np.zeros((8, 16, 4), np.uint8)
    want[2:4, 5:8, :3], want[2:4, 5:8, 3] = img, 255
    assert np.array_equal(frames[0], want)
    assert not frames[1].any()


def test_colour_material_follows_the_current_colour_and_stays_after_disable(tmp_path):
    path = tmp_path / "c.jsonl"
    with TraceWriter(path, (8, 8)) as t:
        t.cmd("color_material", "front", "diffuse")
        t.cmd("color", 0.25, 0.5, 0.75, 1.0)
        t.cmd("enable", "color_material")
        t.cmd("color", 1.0, 0.0, 0.5, 1.0)
        t.cmd("disable", "color_material")
        t.cmd("color", 0.0, 0.0, 0.0, 1.0)
    m = Machine(load_config(VGX), read_trace(path), timing=False)
    m.run(lambda i, rgba: None)
    st_ = m.decoder.state
    assert st_.materials["front"].diffuse == (1.0, 0.0, 0.5, 1.0)
    assert st_.materials["back"] == type(st_.materials["back"])()  # the back face untouched
