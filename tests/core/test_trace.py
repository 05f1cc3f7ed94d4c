"""Trace format v1: the writer and reader agree on every command; every error names file:line:command."""

import json

import numpy as np
import pytest
from hypothesis import given, strategies as st

from archsim.core.errors import TraceError
from archsim.core.trace import COMMANDS, MAX_MAGNITUDE, TraceWriter, read_trace


def sample_args(spec, optional=True):
    """A valid argument list for any command, built from its declaration."""
    out = []
    for a in spec.args:
        if a.optional and not optional:
            break
        if a.kind == "int":
            out.append(a.min if a.min is not None else 3)
        elif a.kind == "float":
            out.append(a.min + 0.25 if a.min is not None else -1.5)
        elif a.kind == "bool":
            out.append(False)
        elif a.kind == "enum":
            out.append(a.choices[-1])
        elif a.kind == "floats":
            count = a.count if a.count is not None else spec.table[out[-1]]
            out.append([0.125 * i for i in range(count)])
        elif a.kind == "enums":
            out.append(list(a.choices[:2]))
        elif a.kind == "image":
            out.append(np.arange(24, dtype=np.uint8).reshape(2, 3, 4))
        elif a.kind == "texture":  # the format argument before it is the last choice, l8: one component
            out.append(np.arange(8, dtype=np.uint8).reshape(2, 4, 1))
        elif a.kind == "indices":
            out.append(np.array([0, 2, 1]))
        elif a.kind == "arrays":
            out.append({"vertex": np.arange(9.0).reshape(3, 3), "color": np.full((3, 4), 0.5)})
        else:
            raise AssertionError(a.kind)
    return out


def same(a, b):
    if isinstance(a, dict):
        return a.keys() == b.keys() and all(same(a[k], b[k]) for k in a)
    if isinstance(a, np.ndarray):
        return np.array_equal(a, b)
    if isinstance(a, (list, tuple)):
        return len(a) == len(b) and all(same(x, y) for x, y in zip(a, b))
    return a == b and type(a) is type(b)


@pytest.mark.parametrize("inline", [0, 1000])
def test_every_command_round_trips_through_writer_and_reader(tmp_path, inline):
    path = tmp_path / "all.jsonl"
    written = []
    with TraceWriter(path, (64, 32), description="every command", meta={"seed": 1}, inline_limit=inline) as w:
        for spec in COMMANDS.values():
            for optional in (False, True):
                args = sample_args(spec, optional)
                w.cmd(spec.name, *args)
                written.append((spec.name, args))
    trace = read_trace(path)
    assert trace.window == (64, 32) and trace.description == "every command" and trace.meta == {"seed": 1}
    assert len(trace.commands) == len(written)
    for cmd, (name, args) in zip(trace.commands, written):
        assert cmd.name == name
        got = [cmd.args[a.name] for a in COMMANDS[name].args][:len(args)]
        want = [tuple(v) if isinstance(v, list) else (float(v) if COMMANDS[name].args[i].kind == "float" else v)
                for i, v in enumerate(args)]
        assert same(got, want), (name, got, want)
    assert (tmp_path / "all.npz").exists() == (inline == 0)


@given(st.lists(st.floats(-MAX_MAGNITUDE, MAX_MAGNITUDE), min_size=4, max_size=4))
def test_floats_round_trip_exactly(tmp_path_factory, values):
    path = tmp_path_factory.mktemp("f") / "f.jsonl"
    with TraceWriter(path, (8, 8)) as w:
        w.cmd("clear_color", *values)
    cmd = read_trace(path).commands[0]
    assert [cmd[k] for k in "rgba"] == values


def test_repeated_arrays_are_stored_once(tmp_path):
    img = np.zeros((4, 4, 4), np.uint8)
    with TraceWriter(tmp_path / "t.jsonl", (8, 8)) as w:
        for _ in range(5):
            w.cmd("draw_pixels", 0, 0, img.copy())
    assert len(np.load(tmp_path / "t.npz").files) == 1


def test_writer_checks_commands_as_the_reader_does(tmp_path):
    w = TraceWriter(tmp_path / "t.jsonl", (8, 8))
    with pytest.raises(TraceError, match=r"t.jsonl:2: viewport: expected 4 arguments \(x y width height\), got 3"):
        w.cmd("viewport", 0, 0, 8)
    with pytest.raises(TraceError, match="finite"):
        w.cmd("clear_depth", float("nan"))


def test_writer_leaves_nothing_when_a_generator_fails(tmp_path):
    with pytest.raises(RuntimeError):
        with TraceWriter(tmp_path / "t.jsonl", (8, 8)) as w:
            w.cmd("draw_pixels", 0, 0, np.zeros((2, 2, 4), np.uint8))
            raise RuntimeError("generator bug")
    assert list(tmp_path.iterdir()) == []


HEADER = '{"format": "archsim-trace", "version": 1, "window": [8, 8]}'


def read_text(tmp_path, text, name="t.jsonl"):
    p = tmp_path / name
    p.write_text(text)
    return read_trace(p)


@pytest.mark.parametrize("text,match", [
    ("", r"t.jsonl:1: header: the trace is empty"),
    ("{bad json\n", r"t.jsonl:1: header: not valid JSON"),
    ('["viewport"]\n', r"t.jsonl:1: header: expected a JSON object"),
    ('{"format": "other", "version": 1, "window": [8, 8]}\n', r"t.jsonl:1: header: \"format\" must be"),
    ('{"format": "archsim-trace", "version": 2, "window": [8, 8]}\n', r"unsupported version 2; this archsim reads version 1"),
    ('{"format": "archsim-trace", "version": 1}\n', r"\"window\" must be \[width, height\]"),
    ('{"format": "archsim-trace", "version": 1, "window": [8, 0]}\n', r"\"window\" must be"),
    ('{"format": "archsim-trace", "version": 1, "window": [8, 8], "colour": 1}\n', r"unknown key 'colour'"),
    ('{"format": "archsim-trace", "version": 1, "window": [8, 8], "arrays": "../x.npz"}\n', r"beside the trace"),
    (HEADER + '\n["veiwport", 0, 0, 8, 8]\n', r"t.jsonl:2: unknown command 'veiwport' \(did you mean 'viewport'\?\)"),
    (HEADER + '\n\n["viewport", 0, 0, 8]\n', r"t.jsonl:3: viewport: expected 4 arguments \(x y width height\), got 3"),
    (HEADER + '\n["vertex"]\n', r"t.jsonl:2: vertex: expected 2 to 4 arguments \(x y \[z\] \[w\]\), got 0"),
    (HEADER + '\n["viewport", 0, 0, 8.0, 8]\n', r"t.jsonl:2: viewport: argument 3 \(width\): expected an integer, got 8.0"),
    (HEADER + '\n["viewport", 0, 0, -1, 8]\n', r"argument 3 \(width\): expected a value >= 0, got -1"),
    (HEADER + '\n["clear_depth", NaN]\n', r"t.jsonl:2: not valid JSON: NaN is not a number archsim accepts"),
    (HEADER + '\n["clear_depth", Infinity]\n', r"t.jsonl:2: not valid JSON: Infinity is not a number"),
    (HEADER + '\n["clear_depth", 1e999]\n', r"t.jsonl:2: clear_depth: argument 1 \(depth\): expected a finite number"),
    (HEADER + '\n["depth_mask", 1]\n', r"argument 1 \(write\): expected true or false, got 1"),
    (HEADER + '\n["accum", "acumulate", 1]\n', r"t.jsonl:2: accum: argument 1 \(op\): expected one of clear, accumulate"),
    (HEADER + '\n["clear", []]\n', r"clear: argument 1 \(buffers\): expected a non-empty list"),
    (HEADER + '\n["clear", ["color", "color"]]\n', r"expected a non-empty list of distinct values"),
    (HEADER + '\n["light", 0, "position", [1, 2, 3]]\n', r"light: argument 3 \(values\): expected a list of 4 numbers"),
    (HEADER + '\n["light", 8, "position", [1, 2, 3, 4]]\n', r"light: argument 1 \(index\): expected a value in \[0, 7\]"),
    (HEADER + '\n["draw_pixels", 0, 0, {"data": [[1, 2]]}]\n', r"draw_pixels: argument 3 \(image\): expected an image"),
    (HEADER + '\n["draw_pixels", 0, 0, {"data": [[[1, 2, 300]]]}]\n', r"expected an array of integers 0..255"),
    (HEADER + '\n["draw_pixels", 0, 0, {"npz": "a0"}]\n', r"t.jsonl:2: draw_pixels: argument 3 \(image\): refers to "
     r"npz array 'a0' but the header names no \"arrays\" file"),
    (HEADER + '\n["draw_pixels", 0, 0, [1]]\n', r"expected an array, \{\"data\": \[...\]\} or \{\"npz\": \"name\"\}"),
    (HEADER + '\n{"cmd": "swap"}\n', r"t.jsonl:2: expected a command \[\"name\", args...\]"),
    (HEADER + '\n["draw_arrays", "triangles", {"vertex": {"data": [[0, 0, 0]]}, "colour": {"data": [[1, 1, 1]]}}]\n',
     r"unknown vertex array 'colour'; expected vertex, color, normal"),
    (HEADER + '\n["draw_arrays", "triangles", {"vertex": {"data": [[0, 0, 0]]}, "color": {"data": [[1, 1, 1], '
     '[1, 1, 1]]}}]\n', r"color: has 2 rows but vertex has 1"),
    (HEADER + '\n["draw_elements", "triangles", {"data": [0, 5]}, {"vertex": {"data": [[0, 0, 0]]}}]\n',
     r"t.jsonl:2: draw_elements: index 5 is past the last of 1 vertices"),
])
def test_bad_traces_name_file_line_and_command(tmp_path, text, match):
    with pytest.raises(TraceError, match=match):
        read_text(tmp_path, text)


def test_missing_npz_file_and_array(tmp_path):
    header = HEADER[:-1] + ', "arrays": "t.npz"}'
    with pytest.raises(TraceError, match=r"t.jsonl:2: draw_pixels: argument 3 \(image\): arrays file .*t.npz does not exist"):
        read_text(tmp_path, header + '\n["draw_pixels", 0, 0, {"npz": "img"}]\n')
    np.savez(tmp_path / "t.npz", other=np.zeros((1, 1, 4), np.uint8))
    with pytest.raises(TraceError, match=r"array 'img' is not in .*t.npz"):
        read_text(tmp_path, header + '\n["draw_pixels", 0, 0, {"npz": "img"}]\n')


def test_npz_object_arrays_are_refused_without_unpickling(tmp_path):
    np.savez(tmp_path / "t.npz", img=np.array([{"x": 1}], dtype=object), allow_pickle=True)
    header = HEADER[:-1] + ', "arrays": "t.npz"}'
    with pytest.raises(TraceError, match=r"array 'img' .* cannot be read without pickle"):
        read_text(tmp_path, header + '\n["draw_pixels", 0, 0, {"npz": "img"}]\n')


def test_npz_that_is_not_a_zip_is_refused(tmp_path):
    (tmp_path / "t.npz").write_bytes(b"not a zip file at all")
    header = HEADER[:-1] + ', "arrays": "t.npz"}'
    with pytest.raises(TraceError, match=r"is not a readable .npz"):
        read_text(tmp_path, header + '\n["draw_pixels", 0, 0, {"npz": "img"}]\n')


def test_missing_trace_file(tmp_path):
    with pytest.raises(TraceError, match="no such trace file"):
        read_trace(tmp_path / "missing.jsonl")


def test_inline_arrays_and_optional_arguments(tmp_path):
    text = HEADER + '\n["vertex", 1, 2]\n["color", 0.5, 0.5, 0.5]\n' + json.dumps(
        ["draw_pixels", 1, 2, {"data": [[[1, 2, 3]]]}]) + "\n"
    cmds = read_text(tmp_path, text).commands
    assert (cmds[0]["z"], cmds[0]["w"], cmds[1]["a"]) == (0.0, 1.0, 1.0)
    assert cmds[2]["image"].dtype == np.uint8 and cmds[2]["image"].shape == (1, 1, 3)
    assert [c.line for c in cmds] == [2, 3, 4]


@pytest.mark.parametrize("name, build, match", [
    ("MAX_VERTICES", lambda w: w.cmd("draw_arrays", "triangles", {"vertex": np.zeros((6, 2))}),
     r"t\.jsonl:2: draw_arrays: argument 2 \(arrays\): vertex: 6 vertices, more than MAX_VERTICES = 5"),
    ("MAX_INDICES", lambda w: w.cmd("draw_elements", "triangles", np.zeros(6, np.int64), {"vertex": np.zeros((3, 2))}),
     r"t\.jsonl:2: draw_elements: argument 2 \(indices\): 6 indices, more than MAX_INDICES = 5"),
    ("MAX_NPZ_MEMBER_BYTES", lambda w: w.cmd("draw_pixels", 0, 0, np.zeros((2, 2, 3), np.uint8)),
     r"t\.jsonl:2: draw_pixels: argument 3 \(image\): array 'a0' in .*t\.npz inflates to \d+ bytes, more than "
     r"MAX_NPZ_MEMBER_BYTES = 5"),
    ("MAX_NPZ_TOTAL_BYTES", lambda w: w.cmd("draw_pixels", 0, 0, np.zeros((2, 2, 3), np.uint8)),
     r"t\.jsonl:2: draw_pixels: argument 3 \(image\): arrays file .*t\.npz inflates to \d+ bytes, more than "
     r"MAX_NPZ_TOTAL_BYTES = 5"),
])
def test_every_size_limit_is_an_error_naming_the_line_and_the_limit(tmp_path, monkeypatch, name, build, match):
    from archsim.core import trace

    with TraceWriter(tmp_path / "t.jsonl", (8, 8)) as w:
        build(w)
    monkeypatch.setattr(trace, name, 5)
    with pytest.raises(TraceError, match=match):
        read_trace(tmp_path / "t.jsonl")


def test_number_limits_and_nesting_name_the_line(tmp_path):
    head = json.dumps({"format": "archsim-trace", "version": 1, "window": [8, 8]})
    cases = [('["viewport", ' + "9" * 401 + ", 0, 8, 8]", r":2: viewport: argument 1 \(x\): expected an integer of magnitude"),
             ('["load_matrix", [' + ", ".join(["1" + "0" * 400] * 16) + "]]", r":2: load_matrix: argument 1 \(m\): expected finite"),
             ("[" * 200_000 + "]" * 200_000, r":2: not valid JSON: nested 200000 deep, more than the 64 levels"),
             ('["swap"]', None)]
    for line, match in cases:
        path = tmp_path / "n.jsonl"
        path.write_text(head + "\n" + line + "\n")
        if match is None:
            assert [c.name for c in read_trace(path).commands] == ["swap"]
        else:
            with pytest.raises(TraceError, match=match):
                read_trace(path)
    path.write_text(head.replace('"version": 1', '"version": true') + "\n")
    with pytest.raises(TraceError, match="unsupported version true"):
        read_trace(path)


def test_commands_naming_one_npz_member_share_one_read_only_array(tmp_path):
    """An .npz member is checked once for each way it is read and shared by the commands that name it,
    read-only (a writer of one command's array would change the others')."""
    pos = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0]], np.float32)
    np.savez(tmp_path / "t.npz", pos=pos, img=np.zeros((1, 1, 4), np.uint8))
    header = HEADER[:-1] + ', "arrays": "t.npz"}'
    draw = '["draw_arrays", "triangles", {"vertex": {"npz": "pos"}}]'
    trace = read_text(tmp_path, "\n".join([header, draw, draw, '["draw_pixels", 0, 0, {"npz": "img"}]']) + "\n")
    a, b = (cmd["arrays"]["vertex"] for cmd in trace.commands[:2])
    assert a is b and a.dtype == np.float64 and np.array_equal(a, pos)
    assert not a.flags.writeable and not trace.commands[2]["image"].flags.writeable
    with pytest.raises(ValueError, match="read-only"):
        a[0, 0] = 1
