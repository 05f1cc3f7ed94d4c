"""A fuzz of the trace reader: valid traces mutated line by line and token by token, and their .npz
mutated byte by byte. Whatever the mutation, read_trace returns a Trace or raises archsim's own
TraceError; anything else (an escape: OverflowError, RecursionError, MemoryError, a numpy or zipfile
error...) is a failure. This runs a CI-sized number of examples; tests/core/bench_fuzz_trace.py runs
20,000 and counts them."""

from __future__ import annotations

import atexit
import re
import shutil
import tempfile
from pathlib import Path

import numpy as np
from hypothesis import given, settings, strategies as st

from archsim.core.errors import ArchsimError
from archsim.core.trace import TraceWriter, read_trace

CI_EXAMPLES = 300


def _base_traces() -> dict[str, tuple[list[str], bytes | None]]:
    """Valid traces (their lines, their .npz bytes or None): one with every kind of argument inline,
    one with its arrays in an .npz."""
    with tempfile.TemporaryDirectory(prefix="archsim-fuzz-base-") as name:
        return _written(Path(name))


def _written(folder: Path) -> dict[str, tuple[list[str], bytes | None]]:
    v = np.array([[0, 0, 0], [4, 0, 0], [0, 4, 0], [4, 4, 0.5]], np.float64)
    col = np.full((4, 4), 0.5)
    idx = np.array([0, 1, 2, 2, 1, 3])
    img = np.arange(2 * 3 * 4, dtype=np.uint8).reshape(2, 3, 4)

    def build(w):
        w.cmd("viewport", 0, 0, 8, 8)
        w.cmd("matrix_mode", "projection")
        w.cmd("ortho", 0.0, 8.0, 0.0, 8.0, -1.0, 1.0)
        w.cmd("matrix_mode", "modelview")
        w.cmd("load_matrix", [1.0, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1])
        w.cmd("rotate", 10.0, 0.0, 0.0, 1.0)
        w.cmd("enable", "lighting")
        w.cmd("enable", "light0")
        w.cmd("light", 0, "position", [1.0, 1.0, 1.0, 0.0])
        w.cmd("material", "front", "shininess", [8.0])
        w.cmd("clear_color", 0.0, 0.0, 0.0, 1.0)
        w.cmd("clear", ["color", "depth"])
        w.cmd("color", 1.0, 0.5, 0.25)
        w.cmd("normal", 0.0, 0.0, 1.0)
        w.cmd("begin", "triangle_strip")
        for x, y in ((0, 0), (4, 0), (0, 4), (4, 4)):
            w.cmd("vertex", float(x), float(y), 0.0)
        w.cmd("end")
        w.cmd("draw_arrays", "triangles", {"vertex": v[:3], "color": col[:3]})
        w.cmd("draw_elements", "triangles", idx, {"vertex": v, "color": col})
        w.cmd("draw_pixels", 1, 1, img)
        w.cmd("stencil_func", "always", 1, 255)
        w.cmd("accum", "accumulate", 0.5)
        w.cmd("accum_convolve", [0.0625] * 9)
        w.cmd("accum", "return", 1.0)
        w.cmd("swap")

    out = {}
    for name, inline in (("inline", 10**6), ("npz", 0)):
        path = folder / f"{name}.jsonl"
        with TraceWriter(path, (8, 8), description="fuzz base", meta={"k": [1, {"a": 2}]}, inline_limit=inline) as w:
            build(w)
        npz = folder / f"{name}.npz"
        out[name] = (path.read_text(encoding="utf-8").splitlines(), npz.read_bytes() if npz.exists() else None)
    return out


BASE = _base_traces()
ALL_LINES = [line for lines, _ in BASE.values() for line in lines]
TOKEN = re.compile(r'"(?:[^"\\]|\\.)*"|-?\d+(?:\.\d+)?(?:[eE][-+]?\d+)?|true|false|null|[\[\]{},:]|\s+|.')
NASTY = ["0", "-1", "1e400", "-1e400", "1" + "0" * 401, "1e31", "2147483648", "9223372036854775808",
         "18446744073709551616", "0.5", "-0.0", "NaN", "Infinity", "true", "false", "null", '"x"', '""',
         '"vertex"', '"npz"', '"a0"', '{"npz":"a0"}', '{"npz":"a9"}', '{"data":[]}', '{"data":[[[300]]]}',
         "[", "]", "{", "}", ",", ":", "[" * 70, "[" * 3000 + "]" * 3000, "\\u0000", '"\\ud800"', "\x00", "\xff",
         '"triangles"', '"accumulate"', '{"vertex":{"data":[[1e30,1e30]]}}', "[]", "{}"]
token_text = st.one_of(st.sampled_from(NASTY), st.integers().map(str), st.floats().map(repr),
                       st.text(max_size=8).map(lambda s: '"' + s.replace("\\", "").replace('"', "") + '"'),
                       st.text(max_size=6))


@st.composite
def mutated_trace(draw):
    """(trace text, .npz bytes or None): a base trace with 1 to 4 mutations of its lines, tokens or
    .npz bytes."""
    lines, npz = BASE[draw(st.sampled_from(sorted(BASE)))]
    lines = list(lines)
    data = bytearray(npz) if npz is not None else None
    for _ in range(draw(st.integers(1, 4))):
        kind = draw(st.sampled_from(["line", "token", "token", "token", "bytes"] if data else ["line", "token", "token"]))
        if kind == "line" and lines:
            i = draw(st.integers(0, len(lines) - 1))
            op = draw(st.sampled_from(["delete", "duplicate", "replace", "swap", "truncate", "insert"]))
            if op == "delete":
                del lines[i]
            elif op == "duplicate":
                lines.insert(i, lines[i])
            elif op == "replace":
                lines[i] = draw(st.sampled_from(ALL_LINES))
            elif op == "swap":
                j = draw(st.integers(0, len(lines) - 1))
                lines[i], lines[j] = lines[j], lines[i]
            elif op == "truncate":
                lines[i] = lines[i][:draw(st.integers(0, len(lines[i])))]
            else:
                lines.insert(i, draw(token_text))
        elif kind == "token" and lines:
            i = draw(st.integers(0, len(lines) - 1))
            tokens = TOKEN.findall(lines[i])
            if tokens:
                j = draw(st.integers(0, len(tokens) - 1))
                if draw(st.booleans()):
                    tokens[j] = draw(token_text)
                else:
                    tokens.insert(j, draw(token_text))
                lines[i] = "".join(tokens)
        elif kind == "bytes" and data:
            # most damage near the start, where the zip and .npy headers are
            hi = len(data) - 1 if draw(st.booleans()) else min(len(data) - 1, 160)
            op = draw(st.sampled_from(["flip", "flip", "set", "truncate", "insert", "delete"]))
            k = draw(st.integers(0, hi))
            if op == "flip":
                data[k] ^= 1 << draw(st.integers(0, 7))
            elif op == "set":
                data[k] = draw(st.integers(0, 255))
            elif op == "truncate":
                del data[k:]
            elif op == "insert":
                data[k:k] = draw(st.binary(min_size=1, max_size=8))
            elif len(data) > 1:
                del data[k]
    return "\n".join(lines) + "\n", bytes(data) if data is not None else None


_FOLDER = Path(tempfile.mkdtemp(prefix="archsim-fuzz-"))
atexit.register(shutil.rmtree, _FOLDER, ignore_errors=True)  # (module-level: hypothesis's examples share it)


def outcome(example):
    """Read the mutated trace: "read", "refused" (archsim's own one-line error) or the exception that
    escaped."""
    text, npz = example
    path = _FOLDER / "npz.jsonl" if npz is not None else _FOLDER / "inline.jsonl"
    path.write_text(text, encoding="utf-8", errors="surrogateescape")
    if npz is not None:
        (_FOLDER / "npz.npz").write_bytes(npz)
    try:
        read_trace(path)
    except ArchsimError as e:
        if "\n" in str(e):
            return AssertionError(f"a TraceError of more than one line: {e!r}")
        return "refused"
    except Exception as e:  # noqa: BLE001 - every other exception is what this fuzz looks for
        return e
    return "read"


def escape(example) -> BaseException | None:
    """None if archsim read the mutated trace or refused it with its own error, else what escaped."""
    o = outcome(example)
    return None if isinstance(o, str) else o


@settings(max_examples=CI_EXAMPLES, database=None)
@given(mutated_trace())
def test_mutated_traces_are_read_or_refused_with_a_trace_error(example):
    e = escape(example)
    assert e is None, f"{type(e).__name__}: {e}"


def test_the_base_traces_are_valid_and_use_the_npz():
    for name, (lines, npz) in BASE.items():
        path = _FOLDER / f"base-{name}.jsonl"
        path.write_text("\n".join(lines) + "\n", encoding="utf-8")
        if npz is not None:
            (_FOLDER / f"base-{name}.npz").write_bytes(npz)
            lines[0] = lines[0].replace(f"{name}.npz", f"base-{name}.npz")
            path.write_text("\n".join(lines) + "\n", encoding="utf-8")
        assert len(read_trace(path).commands) == len(lines) - 1
    assert BASE["npz"][1] is not None and '"npz"' in "".join(BASE["npz"][0])
