"""The command decoder and the run loop: every command is a setter or a unit's action, and every command
outside begin/end hands exactly one work record to the timing model, of the kind its command is (state
commands in a row: one record of their count)."""

from __future__ import annotations

import numpy as np
import pytest

from archsim.core.config import load_config
from archsim.core.errors import TraceError
from archsim.core.records import AccumOp, Clear, DrawBatch, PixelWrite, StateChange, Swap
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


def test_each_command_outside_begin_end_gives_one_record_of_its_kind_and_a_batch_of_calls_one(tmp_path):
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
    # the two draw calls (begin ... end, then vertex arrays) under one state: one record of both
    assert kinds == [StateChange, Clear, StateChange, DrawBatch, AccumOp, AccumOp, PixelWrite, Swap]
    batch = records[3]
    assert batch.sent == [3, 3] and batch.lines == [10, 11] and batch.commands == [0, 0]
    assert batch.items.vertices == 6 and batch.items.triangle_vertex.tolist() == [2, 5]
    # each record carries the bytes its own command moved, and together they are the run's traffic
    assert records[-2].traffic.moved("colour") == 6 * 4  # 2 x 3 pixels of RGBA written
    assert records[0].traffic.total() == 0
    totals = sum(r.traffic.bytes for r in records)
    assert totals.tolist() == [[b.bytes_read, b.bytes_written] for b in machine.traffic.buffers.values()]
    # the owners of a box: every pixel of the 8x8 window once, for the clear
    assert records[1].owners.pixels == 64 and records[1].owners.per_engine().sum() == 64


def test_state_commands_in_a_row_are_one_record_of_their_count(tmp_path):
    """The back end hands state commands in a row on as one StateChange (the timing model's rule is
    per command: its pending count); the record's line is the last one's."""
    def build(w):
        w.cmd("viewport", 0, 0, 8, 8)
        w.cmd("matrix_mode", "projection")
        w.cmd("load_identity")
        w.cmd("clear", ["color"])
        w.cmd("color", 1.0, 0.0, 0.0)
        w.cmd("shade_model", "flat")
        w.cmd("swap")
        w.cmd("color", 0.0, 1.0, 0.0)  # the trace's last command: the run's end hands it on

    _, records = _recorded(tmp_path, build)
    assert [type(r) for r in records] == [StateChange, Clear, StateChange, Swap, StateChange]
    assert [r.commands for r in records if isinstance(r, StateChange)] == [3, 2, 1]
    assert [r.line for r in records] == [4, 5, 7, 8, 9]


def test_a_draw_call_reads_a_snapshot_kept_until_the_state_changes_and_a_batch_carries_modelviews(tmp_path):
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
    machine.chain.draw_many = lambda batches, mvs, snap, *rest: (seen.append((len(batches), mvs, snap)),
                                                                 draw(batches, mvs, snap, *rest))[1]
    machine.run(lambda i, rgba: None)
    # one batch (Machine._flush): the first two calls under one snapshot, the third under a new
    # modelview only, which it carries with it
    assert [n for n, _, _ in seen] == [3]
    mvs = seen[0][1]
    assert mvs[0] is mvs[1] and not np.array_equal(mvs[2], mvs[1])
    assert np.array_equal(seen[0][2].geometry.modelview, mvs[0])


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


def test_a_material_keeps_the_sign_of_a_zero_and_makes_one_state_of_equal_values(tmp_path):
    """Materials are kept per (state, change) (decoder._replaced): the same state changed to -0.0
    after a change to 0.0 still gives -0.0 (the sign is kept through the float32 rounding, so the two
    make different materials), and to 1 after 1.0 the material 1.0 gives."""
    import math

    path = tmp_path / "m.jsonl"
    with TraceWriter(path, (8, 8)) as t:
        for face, first, then in (("front", [0.0, 0.5, 1.0, 1.0], [-0.0, 0.5, 1.0, 1.0]),
                                  ("back", [1.0, 0.5, 0.25, 1.0], [1, 0.5, 0.25, 1])):
            t.cmd("material", face, "diffuse", first)
            t.cmd("material", face, "diffuse", [0.8, 0.8, 0.8, 1.0])  # the default material again
            t.cmd("material", face, "diffuse", then)
    m = Machine(load_config(VGX), read_trace(path), timing=False)
    m.run(lambda i, rgba: None)
    front, back = m.decoder.state.materials["front"], m.decoder.state.materials["back"]
    assert front.diffuse == (0.0, 0.5, 1.0, 1.0) and math.copysign(1.0, front.diffuse[0]) == -1.0
    assert back.diffuse == (1.0, 0.5, 0.25, 1.0) and all(type(v) is float for v in back.diffuse)


def test_array_batch_shares_the_padding_of_a_shared_array_and_the_fill_of_a_state():
    """array_batch pads a trace's shared (read-only) arrays and fills missing ones from the current
    state once, handing out read-only arrays; a change of the state's colour gives a new fill, and a
    writable array (not the trace's) is padded anew each time."""
    from archsim.core.trace import Command
    from archsim.decoder import Decoder
    from archsim.memory.framebuffer import Box

    def draw(arr):
        return Command("draw_arrays", {"primitive": "triangles", "arrays": {"vertex": arr}}, 1)

    dec = Decoder(load_config(VGX), Box(0, 0, 8, 8))
    shared = np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])
    shared.setflags(write=False)
    one, two = dec.array_batch(draw(shared)), dec.array_batch(draw(shared))
    assert one.position is two.position and one.colour is two.colour
    assert not one.position.flags.writeable and not one.colour.flags.writeable
    assert one.position[:, 3].tolist() == [1.0] * 3 and one.colour[0].tolist() == list(dec.state.colour)
    dec.state.colour = (0.5, 0.25, 0.0, 1.0)
    three = dec.array_batch(draw(shared))
    assert three.position is one.position and three.colour[0].tolist() == [0.5, 0.25, 0.0, 1.0]
    own = shared.copy()
    assert dec.array_batch(draw(own)).position is not dec.array_batch(draw(own)).position
