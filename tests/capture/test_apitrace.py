"""apitrace's binary format (archsim/capture/apitrace.py): random values written by a writer made from
FORMAT.markdown (apitrace_writer.py) read back as written, in versions 1 to 6, snappy and gzip; damaged
input is one CaptureError; the checked-in captures (made by make_captures.py) parse."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from apitrace_writer import F32, Bitmask, Enum, Repr, Writer, WString
from hypothesis import given, settings
from hypothesis import strategies as st

from archsim.capture.apitrace import Pointer, decompress, parse, read_capture
from archsim.core.errors import CaptureError

DATA = Path(__file__).parent / "data"

scalars = st.one_of(
    st.none(), st.booleans(), st.integers(-(2 ** 63), 2 ** 64 - 1),
    st.floats(allow_nan=False), st.floats(width=32, allow_nan=False).map(F32), st.text(max_size=20),
    st.binary(max_size=64), st.integers(0, 2 ** 32).map(Enum), st.integers(0, 2 ** 32).map(Bitmask),
    st.integers(0, 2 ** 64 - 1).map(Pointer), st.text(max_size=8).map(WString))
values = st.recursive(scalars, lambda inner: st.one_of(
    st.lists(inner, max_size=5),
    st.dictionaries(st.text("abcxyz", min_size=1, max_size=4), inner, max_size=4),
    st.tuples(inner, inner).map(lambda t: Repr(*t))), max_leaves=12)


def decoded(v):
    """What the reader gives for a value the writer wrote."""
    if isinstance(v, F32):
        return float(np.float32(v.value))
    if isinstance(v, (Enum, Bitmask)):
        return int(v)
    if isinstance(v, WString):
        return str(v)
    if isinstance(v, Repr):
        return decoded(v.machine)
    if isinstance(v, list):
        return [decoded(x) for x in v]
    if isinstance(v, dict):
        return {k: decoded(x) for k, x in v.items()}
    return v


calls = st.lists(st.tuples(st.sampled_from(["glA", "glB", "glXSwapBuffers"]), st.lists(values, max_size=4),
                           st.booleans()), max_size=8)


@settings(max_examples=150)
@given(version=st.integers(1, 6), calls=calls, container=st.sampled_from(["snappy", "gzip"]),
       chunk=st.integers(1, 64))
def test_values_and_calls_read_back_as_written(version, calls, container, chunk):
    w = Writer(version)
    for name, args, fake in calls:
        w.call(name, *args, ret=args[0] if args else None, fake=fake)
    data = w.snappy(chunk) if container == "snappy" else w.gzip()
    capture = parse(decompress(data, "x"), "x")
    assert capture.version == version
    assert capture.properties == ({"process.name": "/test"} if version >= 6 else {})
    assert [c.name for c in capture.calls] == [name for name, _, _ in calls]
    for call, (_, args, fake) in zip(capture.calls, calls):
        assert call.args == [decoded(a) for a in args]
        assert call.fake == fake
        assert call.ret == (decoded(args[0]) if args else None)


def test_a_signature_is_read_once_and_reused_by_id():
    w = Writer(5)
    first, second = w.call("glVertex2f", F32(1.5), F32(2.0)), w.call("glVertex2f", F32(3.0), F32(-4.0))
    c = parse(bytes(w.out))
    assert [(k.no, k.name, k.args) for k in c.calls] == [(first, "glVertex2f", [1.5, 2.0]),
                                                          (second, "glVertex2f", [3.0, -4.0])]


@settings(max_examples=100)
@given(calls=calls.filter(bool), cut=st.floats(0, 1, exclude_max=True))
def test_a_truncated_stream_is_one_capture_error(calls, cut):
    w = Writer(6)
    for name, args, _ in calls:
        w.call(name, *args)
    data = bytes(w.out)
    n = int(cut * len(data))
    if n == 0:
        with pytest.raises(CaptureError, match="empty"):
            parse(data[:n], "x")
        return
    try:
        parse(data[:n], "x")
    except CaptureError as e:
        assert "\n" not in str(e) and str(e).startswith("x: ")
    else:  # a cut between two events is a shorter, whole stream
        assert n == len(data) or data[n] in (0, 1)


@settings(max_examples=200)
@given(data=st.binary(max_size=200))
def test_random_bytes_never_escape_as_anything_but_a_capture_error(data):
    for blob in (data, b"at" + data, b"\x1f\x8b" + data):
        try:
            parse(decompress(blob, "x"), "x")
        except CaptureError as e:
            assert "\n" not in str(e)


def test_unknown_containers_and_versions_are_named():
    with pytest.raises(CaptureError, match="not an apitrace capture"):
        decompress(b'{"format": "archsim-trace"}', "t.jsonl")
    with pytest.raises(CaptureError, match="zstd"):
        decompress(b"\x28\xb5\x2f\xfd....", "z.trace")
    with pytest.raises(CaptureError, match="version 9; archsim reads versions 0 to 6"):
        parse(b"\x09", "v.trace")
    with pytest.raises(CaptureError, match="chunk at byte 2 holds 3 of its 100 bytes"):
        decompress(b"at" + (100).to_bytes(4, "little") + b"abc", "cut.trace")


def test_no_such_file(tmp_path):
    with pytest.raises(CaptureError, match="no such capture file"):
        read_capture(tmp_path / "missing.trace")


@pytest.mark.parametrize("path", sorted(DATA.glob("*.trace")), ids=lambda p: p.stem)
def test_checked_in_captures_parse(path):
    c = read_capture(path)
    assert c.version == 6 and c.semantic_version == 6 and c.properties["process.name"]
    names = [k.name for k in c.calls]
    assert "glXSwapBuffers" in names and names.count("glViewport") >= 1
    fakes = [k for k in c.calls if k.fake]
    assert fakes and all(k.name in ("glViewport", "glScissor") or k.name.endswith("Pointer") for k in fakes)
