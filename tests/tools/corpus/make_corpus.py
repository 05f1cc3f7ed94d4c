"""Writes the bad-input corpus of tests/tools/test_corpus.py: the small bad files under this folder
and cases.toml, the table of every case (its id, the command line, the text its one error line must
hold: where and what). Run it after changing a case (python tests/tools/corpus/make_corpus.py); the
files are checked in, and the test reads only them.

Placeholders in the arguments: {corpus} this folder, {root} the project, {tmp} the test's temporary
folder, {out} an output path inside it that must not exist afterwards, {long} a 300-character name.
A case with `make` names a file the test builds in {tmp} first (too large, or a mutation best made
by code: tests/tools/test_corpus.py MAKERS).
"""

from __future__ import annotations

import io
import json
import shutil
import struct
import zipfile
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
H = {"format": "archsim-trace", "version": 1, "window": [16, 16]}
TRI = [["begin", "triangles"], ["vertex", 0, 0], ["vertex", 1, 0], ["vertex", 0, 1], ["end"]]
CASES: list[dict] = []
VGX = "{root}/configs/vgx.toml"


def case(id_: str, args: list[str], expect: list[str], make: str | None = None) -> None:
    c = {"id": id_, "args": args, "expect": expect}
    if make:
        c["make"] = make
    CASES.append(c)


def text(rel: str, body: str | bytes) -> str:
    p = HERE / rel
    p.parent.mkdir(parents=True, exist_ok=True)
    if isinstance(body, bytes):
        p.write_bytes(body)
    else:
        p.write_text(body, encoding="utf-8")
    return "{corpus}/" + rel


def trace(name: str, lines: list, header: dict | str | None = None, npz: dict | None = None) -> str:
    """A trace of header and command lines (objects are JSON-encoded, strings written as they are)."""
    head = header if isinstance(header, str) else json.dumps(header if header is not None else H)
    body = [head] + [x if isinstance(x, str) else json.dumps(x) for x in lines]
    return text(f"traces/{name}.jsonl", "\n".join(body) + "\n")


def run_trace(id_: str, lines: list, expect: list[str], header=None, config: str = VGX) -> None:
    path = trace(id_, lines, header)
    case(f"trace-{id_}", ["run", config, path, "-o", "{out}"], [f"{id_}.jsonl:"] + expect)


def traces() -> None:
    # --- the header
    run_trace("empty", [], ["1: header: the trace is empty"], header="")
    run_trace("header-not-json", [], ["1: header: not valid JSON"], header="{format")
    run_trace("header-list", [], ["1: header: expected a JSON object"], header="[1]")
    run_trace("header-format", [], ["1: header: \"format\" must be"], header={**H, "format": "x"})
    run_trace("header-version-2", [], ["1: header: unsupported version 2"], header={**H, "version": 2})
    run_trace("header-version-true", [], ["1: header: unsupported version true"], header={**H, "version": True})
    run_trace("header-version-float", [], ["1: header: unsupported version 1.0"], header={**H, "version": 1.0})
    run_trace("header-version-string", [], ["1: header: unsupported version \"1\""], header={**H, "version": "1"})
    run_trace("header-unknown-key", [], ["1: header: unknown key 'colour'"], header={**H, "colour": 1})
    for n, w in enumerate(([0, 16], [16, 8193], [16.0, 16], [True, 16], [16], [16, 16, 1], "16x16", None)):
        run_trace(f"header-window-{n}", [], ["1: header: \"window\" must be [width, height]"], header={**H, "window": w})
    run_trace("header-arrays-slash", [], ["1: header: \"arrays\" must be the name"], header={**H, "arrays": "../x.npz"})
    run_trace("header-arrays-empty", [], ["1: header: \"arrays\" must be the name"], header={**H, "arrays": ""})
    run_trace("header-description", [], ["1: header: \"description\" must be a string"],
              header={**H, "description": 3})
    run_trace("header-meta", [], ["1: header: \"meta\" must be an object"], header={**H, "meta": []})
    run_trace("header-nan", [], ["1: header: not valid JSON"], header='{"format": NaN}')
    run_trace("window-past-framebuffer", [], ["1: header: window 2000x16 does not fit"],
              header={**H, "window": [2000, 16]})
    # --- lines
    run_trace("line-not-json", ['["viewport", 0,'], ["2: not valid JSON"])
    run_trace("line-object", ['{"viewport": 1}'], ["2: expected a command"])
    run_trace("line-empty-list", ["[]"], ["2: expected a command"])
    run_trace("line-number", ["3"], ["2: expected a command"])
    run_trace("line-name-number", [[3, 1]], ["2: expected a command name"])
    run_trace("unknown-command", [["viewprot", 0, 0, 1, 1]], ["2: unknown command 'viewprot' (did you mean 'viewport'?)"])
    run_trace("resolve-argument", [["resolve", 1]], ["2: resolve: expected 0 arguments (none), got 1"])
    run_trace("convolve-multisample", [["clear", ["accum"]], ["accum_convolve", [0, 0, 0, 0, 1, 0, 0, 0, 0]]],
              ["3: accum_convolve: accum_convolve reads its pixels' neighbours", "(raster.samples = 4)"],
              config="{root}/configs/reality-engine.toml")
    run_trace("nan-constant", ['["translate", NaN, 0, 0]'], ["2: not valid JSON: NaN is not a number"])
    run_trace("infinity-constant", ['["translate", Infinity, 0, 0]'], ["2: not valid JSON: Infinity"])
    run_trace("overflowing-float-literal", ['["translate", 1e400, 0, 0]'], ["2: translate: argument 1 (x): expected a finite number"])
    run_trace("nested-200000", ["[" * 200000 + "]" * 200000], ["2: not valid JSON: nested 200000 deep"])
    run_trace("nested-65", ["[" * 65 + "]" * 65], ["2: not valid JSON: nested 65 deep"])
    run_trace("nested-unclosed", ["[" * 100000], ["2: not valid JSON"])
    run_trace("not-utf8-line", [], ["cannot read the trace file"])  # its text, replaced by bytes:
    (HERE / "traces/not-utf8-line.jsonl").write_bytes(json.dumps(H).encode() + b'\n["swap"]\xff\xfe\n')
    # --- arguments
    big = "1" + "0" * 400
    run_trace("int-401-digits", [f'["viewport", {big}, 0, 16, 16]'], ["2: viewport: argument 1 (x): expected an integer of magnitude"])
    run_trace("coordinate-401-digits", [["begin", "triangles"], f'["vertex", {big}, 0]', ["end"]],
              ["3: vertex: argument 1 (x): expected a number of magnitude at most"])
    run_trace("matrix-401-digits", ['["load_matrix", [' + ", ".join([big] + ["0"] * 15) + "]]"],
              ["2: load_matrix: argument 1 (m): expected finite numbers of magnitude"])
    run_trace("matrix-4301-digits", ['["load_matrix", [' + ", ".join(["1" * 4301] + ["0"] * 15) + "]]"],
              ["2: not valid JSON"])
    run_trace("float-past-magnitude", [["translate", 1e31, 0, 0]], ["2: translate: argument 1 (x): expected a number of magnitude at most MAX_MAGNITUDE"])
    run_trace("light-past-magnitude", [["light", 0, "position", [1e31, 0, 0, 1]]], ["2: light: argument 3 (values): expected finite numbers"])
    run_trace("int-as-float", [["viewport", 0.5, 0, 16, 16]], ["2: viewport: argument 1 (x): expected an integer, got 0.5"])
    run_trace("int-as-bool", [["viewport", True, 0, 16, 16]], ["2: viewport: argument 1 (x): expected an integer, got true"])
    run_trace("float-as-string", [["translate", "1", 0, 0]], ["2: translate: argument 1 (x): expected a number"])
    run_trace("float-as-bool", [["translate", False, 0, 0]], ["2: translate: argument 1 (x): expected a number"])
    run_trace("too-few-args", [["viewport", 0, 0]], ["2: viewport: expected 4 arguments"])
    run_trace("too-many-args", [["swap", 1]], ["2: swap: expected 0 arguments"])
    run_trace("viewport-negative", [["viewport", 0, 0, -1, 16]],
              ["2: viewport: argument 3 (width): expected a value >= 0, got -1"])
    run_trace("viewport-past-arithmetic", [["viewport", 0, 0, 9000, 16]],
              ["2: viewport: a 9000x16 viewport is larger than this config's raster arithmetic allows: 8192 pixels"])
    run_trace("light-index", [["light", 8, "ambient", [0, 0, 0, 1]]], ["2: light: argument 1 (index): expected a value in [0, 7]"])
    run_trace("light-param", [["light", 0, "colour", [0, 0, 0, 1]]], ["2: light: argument 2 (param): expected one of"])
    run_trace("light-count", [["light", 0, "ambient", [0, 0, 0]]], ["2: light: argument 3 (values): expected a list of 4 numbers"])
    run_trace("material-face", [["material", "top", "ambient", [0, 0, 0, 1]]], ["2: material: argument 1 (face): expected one of"])
    run_trace("matrix-count", [["load_matrix", [1, 0, 0]]], ["2: load_matrix: argument 1 (m): expected a list of 16 numbers"])
    run_trace("matrix-nan-string", [["load_matrix", ["NaN"] * 16]], ["2: load_matrix: argument 1 (m): expected a list of 16 numbers"])
    run_trace("enum-number", [["matrix_mode", 1]], ["2: matrix_mode: argument 1 (mode): expected one of modelview, projection"])
    run_trace("enum-list", [["matrix_mode", ["modelview"]]], ["2: matrix_mode: argument 1 (mode): expected one of"])
    run_trace("clear-empty", [["clear", []]], ["2: clear: argument 1 (buffers): expected a non-empty list"])
    run_trace("clear-duplicate", [["clear", ["color", "color"]]], ["2: clear: argument 1 (buffers): expected a non-empty list of distinct"])
    run_trace("clear-unknown", [["clear", ["colour"]]], ["2: clear: argument 1 (buffers)"])
    run_trace("bool-as-int", [["depth_mask", 1]], ["2: depth_mask: argument 1 (write): expected true or false"])
    run_trace("stencil-ref", [["stencil_func", "always", 256, 255]], ["2: stencil_func: argument 2 (ref): expected a value in [0, 255]"])
    run_trace("accum-op", [["accum", "divide", 1.0]], ["2: accum: argument 1 (op): expected one of"])
    run_trace("enable-unknown", [["enable", "fog"]], ["2: enable: argument 1 (cap): expected one of"])
    # --- arrays
    arr = lambda d: {"data": d}  # noqa: E731
    run_trace("image-ragged", [["draw_pixels", 0, 0, arr([[[1, 2, 3]], [[1, 2]]])]], ["2: draw_pixels: argument 3 (image): inline array data is ragged"])
    run_trace("image-strings", [["draw_pixels", 0, 0, arr([[["a", "b", "c"]]])]], ["2: draw_pixels: argument 3 (image): expected an array of integers 0..255"])
    run_trace("image-300", [["draw_pixels", 0, 0, arr([[[300, 0, 0]]])]], ["2: draw_pixels: argument 3 (image): expected an array of integers 0..255"])
    run_trace("image-float", [["draw_pixels", 0, 0, arr([[[0.5, 0, 0]]])]], ["2: draw_pixels: argument 3 (image): expected an array of integers 0..255"])
    run_trace("image-shape", [["draw_pixels", 0, 0, arr([[1, 2, 3]])]], ["2: draw_pixels: argument 3 (image): expected an image of shape"])
    run_trace("image-huge-ints", [["draw_pixels", 0, 0, arr([[[int(big), 0, 0]]])]], ["2: draw_pixels: argument 3 (image): expected an array of integers 0..255"])
    run_trace("image-not-array", [["draw_pixels", 0, 0, [[[1, 2, 3]]]]], ["2: draw_pixels: argument 3 (image): expected an array"])
    run_trace("image-extra-key", [["draw_pixels", 0, 0, {"data": [[[1, 2, 3]]], "dtype": "u1"}]], ["2: draw_pixels: argument 3 (image): expected an array"])
    v3 = [[0, 0, 0], [1, 0, 0], [0, 1, 0]]
    run_trace("arrays-no-vertex", [["draw_arrays", "triangles", {"color": arr(v3)}]], ["2: draw_arrays: argument 2 (arrays): the \"vertex\" array is required"])
    run_trace("arrays-unknown", [["draw_arrays", "triangles", {"vertex": arr(v3), "uv": arr(v3)}]], ["2: draw_arrays: argument 2 (arrays): unknown vertex array 'uv'"])
    run_trace("arrays-not-object", [["draw_arrays", "triangles", [1, 2]]], ["2: draw_arrays: argument 2 (arrays): expected object of vertex arrays"])
    run_trace("arrays-rows", [["draw_arrays", "triangles", {"vertex": arr(v3), "color": arr([[1, 1, 1]])}]], ["2: draw_arrays: argument 2 (arrays): color: has 1 rows but vertex has 3"])
    run_trace("arrays-columns", [["draw_arrays", "triangles", {"vertex": arr([[0, 0, 0, 0, 0]])}]], ["2: draw_arrays: argument 2 (arrays): vertex: expected shape (n, 2..4)"])
    run_trace("arrays-nan", ['["draw_arrays", "triangles", {"vertex": {"data": [[0, 0], [1, 0], [0, 1e400]]}}]'], ["2: draw_arrays: argument 2 (arrays): vertex: array holds NaN or infinite values"])
    run_trace("arrays-magnitude", [["draw_arrays", "triangles", {"vertex": arr([[0, 0], [1, 0], [0, 1e31]])}]], ["2: draw_arrays: argument 2 (arrays): vertex: array holds a value of magnitude"])
    run_trace("arrays-bool", [["draw_arrays", "triangles", {"vertex": arr([[True, False]])}]], ["2: draw_arrays: argument 2 (arrays): vertex: expected a numeric array"])
    run_trace("indices-negative", [["draw_elements", "triangles", arr([0, -1, 2]), {"vertex": arr(v3)}]], ["2: draw_elements: argument 2 (indices): expected an array of non-negative integers"])
    run_trace("indices-float", [["draw_elements", "triangles", arr([0, 1.5, 2]), {"vertex": arr(v3)}]], ["2: draw_elements: argument 2 (indices): expected an array of non-negative integers"])
    run_trace("indices-2d", [["draw_elements", "triangles", arr([[0, 1, 2]]), {"vertex": arr(v3)}]], ["2: draw_elements: argument 2 (indices): expected a 1-D index array"])
    run_trace("indices-past-end", [["draw_elements", "triangles", arr([0, 1, 3]), {"vertex": arr(v3)}]], ["2: draw_elements: index 3 is past the last of 3 vertices"])
    run_trace("indices-2-63", [["draw_elements", "triangles", arr([0, 1, 2**63]), {"vertex": arr(v3)}]], ["2: draw_elements: argument 2 (indices): expected an array of non-negative integers"])
    run_trace("npz-without-arrays", [["draw_pixels", 0, 0, {"npz": "a0"}]], ["2: draw_pixels: argument 3 (image): refers to npz array 'a0' but the header names no \"arrays\" file"])
    # --- what the machine refuses
    run_trace("end-without-begin", [["end"]], ["2: end: end without begin"])
    run_trace("ends-inside-begin", [["begin", "triangles"], ["vertex", 0, 0]], ["the trace ends inside begin/end"])
    run_trace("viewport-between-begin-end", [["begin", "triangles"], ["viewport", 0, 0, 4, 4]], ["3: viewport: not allowed between begin and end"])
    run_trace("rotate-overflow", [["rotate", 30, 1e30, 1e30, 1e30]], ["2: rotate: the command's values overflow the geometry engine's float32"])
    run_trace("normalize-overflow", [["enable", "lighting"], ["enable", "normalize"], ["enable", "light0"],
                                     ["normal", 1e20, 1e20, 1e20], *TRI], ["10: end: the command's values overflow"])
    run_trace("scale-overflow", [["scale", 1e25, 1e25, 1], ["scale", 1e25, 1e25, 1], *TRI], ["8: end: vertex 0 transforms to non-finite"])
    run_trace("lighting-sum-overflow", [["enable", "lighting"], ["enable", "light0"], ["enable", "light1"],
                                        ["light", 1, "specular", [1, 1, 1, 1]],
                                        ["material", "front", "shininess", [128]],
                                        ["material", "front", "specular", [1, 1, 1, 1]],
                                        ["normal", 0, 0, 1e30], *TRI], ["13: end: lighting: a lit colour overflows float32"])
    text("configs/absurd-costs.toml", 'inherits = "../../../../configs/vgx-base.toml"\n[host]\n'
         "accumulate_loads = 10000\nload_cycles = 9999.000001\n")
    run_trace("timing-overflow", [["viewport", 0, 0, 256, 256], ["clear", ["color"]], ["accum", "accumulate", 0.5]],
              ["4: accum: its timing", "overflows the timing model's int64 time (MAX_TICKS = 2**60)"],
              header={**H, "window": [256, 256]}, config="{corpus}/configs/absurd-costs.toml")
    run_trace("accum-on-gt", [["accum", "accumulate", 0.5]], ["2: accum: the config has no accumulation buffer"],
              config="{root}/configs/gt.toml")
    run_trace("light5-on-gl-mesa", [["enable", "light7"]], ["2: enable: light7"], config="{corpus}/configs/four-lights.toml")
    text("configs/four-lights.toml", 'inherits = "../../../../configs/vgx.toml"\n[geometry]\nmax_lights = 4\n')
    # --- files
    case("trace-missing", ["run", VGX, "{corpus}/traces/no-such.jsonl", "-o", "{out}"], ["no-such.jsonl: no such trace file"])
    case("trace-is-folder", ["run", VGX, "{corpus}/traces", "-o", "{out}"], ["traces: cannot read the trace file"])


def _npz_bytes(**arrays) -> bytes:
    b = io.BytesIO()
    np.savez_compressed(b, **arrays)
    return b.getvalue()


def npz_cases() -> None:
    img = np.zeros((2, 2, 3), np.uint8)
    good = _npz_bytes(a0=img)
    header = {**H, "arrays": None}
    lines = [["draw_pixels", 0, 0, {"npz": "a0"}], ["swap"]]

    def npz_case(id_: str, data: bytes | None, expect: list[str], lines=lines) -> None:
        name = f"npz-{id_}"
        trace(name, lines, {**header, "arrays": f"{name}.npz"})
        if data is not None:
            text(f"traces/{name}.npz", data)
        case(f"npz-{id_}", ["run", VGX, "{corpus}/traces/" + name + ".jsonl", "-o", "{out}"],
             [f"{name}.jsonl:2: draw_pixels: argument 3 (image)"] + expect)

    npz_case("missing", None, ["npz-missing.npz does not exist"])
    npz_case("empty-file", b"", ["is not a readable .npz"])
    npz_case("truncated", good[: len(good) // 2], ["is not a readable .npz"])
    npz_case("text", b"hello, not a zip\n", ["is not a readable .npz"])
    # a bad CRC: flip a byte of the stored CRC in the local header and the central directory
    crc = bytearray(good)
    for sig in (b"PK\x03\x04", b"PK\x01\x02"):
        at = crc.find(sig)
        off = at + (14 if sig == b"PK\x03\x04" else 16)
        crc[off] ^= 0xFF
    npz_case("bad-crc", bytes(crc), ["is not a readable .npy array"])
    # bad deflate data: garble the compressed bytes of the member
    at = good.find(b"PK\x03\x04")
    # the local header's own name and extra lengths (its extra field is not the directory's)
    name_len, extra_len = struct.unpack("<HH", good[at + 26:at + 30])
    start = at + 30 + name_len + extra_len
    bad = bytearray(good)
    for k in range(start, start + 40):
        bad[k] ^= 0x55
    npz_case("bad-deflate", bytes(bad), ["is not a readable .npy array"])
    # a member whose .npy header claims 1 TiB
    hdr = b"{'descr': '|u1', 'fortran_order': False, 'shape': (1048576, 1048576, 1), }"
    hdr += b" " * (63 - (len(hdr) + 10) % 64) + b"\n"
    npy = b"\x93NUMPY\x01\x00" + struct.pack("<H", len(hdr)) + hdr + b"\x00" * 16
    npz_case("claims-1tib", _zip({"a0.npy": npy}), ["claims shape (1048576, 1048576, 1)"])
    # a zip whose directory claims a member of 1 TiB inflated
    z = bytearray(_zip({"a0.npy": _npy(img)}))
    cd = z.find(b"PK\x01\x02")
    z[cd + 24:cd + 28] = struct.pack("<I", 0xFFFFFFFE)
    npz_case("directory-claims-4gib", bytes(z), ["inflates to 4294967294 bytes"])
    npz_case("member-not-npy", _zip({"a0.npy": b"raw bytes, no npy magic"}), ["is not a readable .npy array"])
    npz_case("member-empty", _zip({"a0.npy": b""}), ["is not a readable .npy array"])
    npz_case("member-bad-header", _zip({"a0.npy": b"\x93NUMPY\x01\x00\x10\x00{'descr': 3}    \n"}), ["is not a readable .npy array"])
    npz_case("plain-npy", _npy(img), ["is not a readable .npz"])
    npz_case("object-array", _zip({"a0.npy": _npy(np.array([1, "a"], dtype=object))}), ["cannot be read without pickle"])
    npz_case("missing-member", _npz_bytes(b0=img), ["array 'a0' is not in"])
    v = np.zeros((3, 3))
    idx_lines = [["draw_elements", "triangles", {"npz": "i"}, {"vertex": {"npz": "v"}}]]
    name = "npz-index-2-63"
    trace(name, idx_lines, {**header, "arrays": f"{name}.npz"})
    text(f"traces/{name}.npz", _npz_bytes(i=np.array([0, 1, 2**63], np.uint64), v=v))
    case(name, ["run", VGX, "{corpus}/traces/" + name + ".jsonl", "-o", "{out}"],
         [f"{name}.jsonl:2: draw_elements: argument 2 (indices): index 9223372036854775808 is past the largest"])
    # zip version 24.1 needed to extract: zipfile refuses it
    z = bytearray(good)
    for sig, off in ((b"PK\x03\x04", 4), (b"PK\x01\x02", 6)):
        at = z.find(sig)
        z[at + off:at + off + 2] = struct.pack("<H", 241)
    npz_case("zip-version-24-1", bytes(z), ["is not a readable .npz: zip file version 24.1"])
    # the .npz named is a folder
    name = "npz-folder"
    trace(name, lines, {**header, "arrays": f"{name}.npz"})
    (HERE / f"traces/{name}.npz").mkdir(exist_ok=True)
    (HERE / f"traces/{name}.npz/keep").write_text("a folder named as the .npz\n")
    case(name, ["run", VGX, "{corpus}/traces/" + name + ".jsonl", "-o", "{out}"], [f"{name}.jsonl:2: draw_pixels", "is a folder"])
    # made by the test: a member that inflates past MAX_NPZ_MEMBER_BYTES (too large to keep here)
    name = "npz-inflates-300mb"
    trace(name, lines, {**header, "arrays": f"{name}.npz"})
    case(name, ["run", VGX, "{tmp}/" + name + ".jsonl", "-o", "{out}"],
         [f"{name}.jsonl:2: draw_pixels: argument 3 (image): array 'a0'", "more than MAX_NPZ_MEMBER_BYTES"], make="npz_inflates")


def _npy(a: np.ndarray) -> bytes:
    b = io.BytesIO()
    np.lib.format.write_array(b, a, allow_pickle=True)
    return b.getvalue()


def _zip(members: dict[str, bytes]) -> bytes:
    b = io.BytesIO()
    with zipfile.ZipFile(b, "w", zipfile.ZIP_DEFLATED) as z:
        for name, data in members.items():  # dated 1980: the same bytes every time the corpus is made
            z.writestr(zipfile.ZipInfo(name, date_time=(1980, 1, 1, 0, 0, 0)), data, zipfile.ZIP_DEFLATED)
    return b.getvalue()


def config_cases() -> None:
    base = 'inherits = "../../../../configs/vgx.toml"\n'

    def cfg(id_: str, body: str, expect: list[str], prefix: str = base) -> None:
        path = text(f"configs/{id_}.toml", prefix + body)
        case(f"config-{id_}", ["run", path, "{root}/traces/calib-clear.jsonl", "-o", "{out}"], expect)

    cfg("syntax", "[accum]\nbits = = 3\n", ["syntax.toml:3:8: not valid TOML"])
    cfg("syntax-eof", "[accum\n", ["syntax-eof.toml:2:7: not valid TOML"])
    cfg("duplicate-key", "[accum]\nbits = 16\nbits = 24\n", ["duplicate-key.toml:4:", "not valid TOML"])
    cfg("unknown-key", "[accum]\nbitz = 16\n", ["unknown-key.toml:3: unknown key accum.bitz (did you mean 'bits'?)"])
    cfg("unknown-section", "[acum]\nbits = 16\n", ["unknown-section.toml:2: unknown section or key 'acum'"])
    cfg("top-level-key", "bits = 16\n", ["top-level-key.toml:2: unknown section or key 'bits'"])
    cfg("wrong-type", "[accum]\nbits = \"16\"\n", ["wrong-type.toml:3: accum.bits: expected an integer"])
    cfg("bool-as-int", "[accum]\nbits = true\n", ["bool-as-int.toml:3: accum.bits: expected an integer"])
    cfg("float-as-int", "[raster]\nspan_processors = 2.5\n", ["float-as-int.toml:3: raster.span_processors: expected an integer"])
    cfg("out-of-range", "[raster]\nspan_processors = 0\n", ["out-of-range.toml:3: raster.span_processors: expected a value in [1, 64]"])
    cfg("choice", "[accum]\nbits = 20\n", ["choice.toml:3: accum.bits: expected one of 12, 16, 24, 32"])
    cfg("choice-string", "[raster]\ntie_rule = \"top_left\"\n", ["choice-string.toml:3: raster.tie_rule: expected one of", "did you mean 'top-left'"])
    cfg("cost-inf", "[geometry_engine]\nvertex_cycles = inf\n", ["cost-inf.toml:3: geometry_engine.vertex_cycles: expected a finite number, got inf"])
    cfg("cost-minus-inf", "[geometry_engine]\nvertex_cycles = -inf\n", ["cost-minus-inf.toml:3: geometry_engine.vertex_cycles: expected a finite number"])
    cfg("cost-nan", "[geometry_engine]\nvertex_cycles = nan\n", ["cost-nan.toml:3: geometry_engine.vertex_cycles: expected a finite number, got nan"])
    cfg("cost-1e300", "[image_engine]\nfragment_cycles = 1e300\n", ["cost-1e300.toml:3: image_engine.fragment_cycles: must be at most MAX_COST"])
    cfg("cost-negative", "[image_engine]\nfragment_cycles = -1.0\n", ["cost-negative.toml:3: image_engine.fragment_cycles: expected a value >= 0"])
    cfg("count-huge", "[host]\naccumulate_loads = 100000000000000000000\n", ["count-huge.toml:3: host.accumulate_loads: must be at most MAX_COST"])
    cfg("weight-inf", "[accum]\nweight_max = inf\n", ["weight-inf.toml:3: accum.weight_max: expected a finite number"])
    cfg("clock-khz", "[host]\nclock_mhz = 33.0001\n", ["clock-khz.toml:3: host.clock_mhz: must be a whole number of kHz"])
    cfg("clock-lcm", "[host]\nclock_mhz = 9999.999\n[geometry_engine]\nclock_mhz = 9999.998\n",
        ["host.clock_mhz: the unit clocks' least common multiple"])
    cfg("dotted-unknown", "accum.bitz = 3\n", ["dotted-unknown.toml:2: unknown key accum.bitz"])
    cfg("dotted-wrong-type", "accum.bits = \"x\"\n", ["dotted-wrong-type.toml:2: accum.bits: expected an integer"])
    cfg("dotted-in-table", "[raster]\nspan.processors = 3\n", ["dotted-in-table.toml:3: unknown key raster.span"])
    cfg("quoted-key", "[accum]\n\"bitz\" = 3\n", ["quoted-key.toml:3: unknown key accum.bitz"])
    cfg("inline-table", "accum = { bitz = 3 }\n", ["inline-table.toml:2: unknown key accum.bitz"])
    cfg("array-of-tables", "[[accum]]\nbits = 16\n", ["array-of-tables.toml:2: accum: expected a [accum] table"])
    cfg("section-scalar", "accum = 3\n", ["section-scalar.toml:2: accum: expected a [accum] table"])
    cfg("inherits-missing", "", ["inherits-missing.toml:1: inherits: no such config file"], prefix='inherits = "no-such.toml"\n')
    cfg("inherits-folder", "", ["inherits-folder.toml:1: inherits:", "is a folder, not a config file"], prefix='inherits = "."\n')
    cfg("inherits-number", "", ["inherits-number.toml:1: inherits: expected a file name"], prefix="inherits = 3\n")
    cfg("inherits-self", "", ["inherits-self.toml:1: inherits:", "inherits itself"], prefix='inherits = "inherits-self.toml"\n')
    cfg("inherits-bad-parent", "", ["syntax.toml:3:8: not valid TOML"], prefix='inherits = "syntax.toml"\n')
    cfg("colour-frac-bits", "[accum]\ncolour_frac_bits = 9\n", ["colour-frac-bits.toml:3: accum.colour_frac_bits: must leave room"])
    cfg("mesa-bits", "[accum]\narithmetic = \"mesa-float32\"\nbits = 24\n", ["mesa-bits.toml:4: accum.bits: must be 16"])
    cfg("samples-positions-count", "[raster]\nsamples = 4\nsample_positions = \"1,1 2,2\"\n",
        ["samples-positions-count.toml:4: raster.sample_positions: has 2 positions for samples = 4"])
    cfg("samples-positions-grid", "[raster]\nsamples = 2\nsample_positions = \"1,1 8,0\"\n",
        ["samples-positions-grid.toml:4: raster.sample_positions: (8, 0) is outside the pixel's 8x8 subpixel grid"])
    cfg("samples-positions-text", "[raster]\nsamples = 2\nsample_positions = \"1;1 2,2\"\n",
        ["samples-positions-text.toml:4: raster.sample_positions: position 1 is '1;1'"])
    cfg("samples-no-table", "[raster]\nsamples = 3\n", ["samples-no-table.toml:3: raster.samples: no built-in table"])
    cfg("slope-headroom", "[geometry]\nsubpixel_bits = 8\n[raster]\niter_frac_bits = 16\n", ["slope-headroom.toml:5: geometry.subpixel_bits + raster.iter_frac_bits"])
    text("configs/not-utf8.toml", b"[accum]\nbits = 16 # \xff\xfe\n")
    case("config-not-utf8", ["run", "{corpus}/configs/not-utf8.toml", "{root}/traces/calib-clear.jsonl", "-o", "{out}"], ["not-utf8.toml: cannot read config"])
    case("config-missing", ["run", "{corpus}/configs/no-such.toml", "{root}/traces/calib-clear.jsonl", "-o", "{out}"], ["no-such.toml: no such config file"])
    case("config-folder", ["config", "{corpus}/configs"], ["configs is a folder, not a config file"])
    for n, (s, want) in enumerate((("accum.bits", "--set accum.bits: expected SECTION.KEY=VALUE"),
                                   ("bits=16", "--set bits=16: expected SECTION.KEY=VALUE with one dot"),
                                   ("a.b.c=1", "--set a.b.c=1: expected SECTION.KEY=VALUE with one dot"),
                                   ("acum.bits=16", "--set acum.bits=16: unknown section or key 'acum'"),
                                   ("accum.bits=abc", "--set accum.bits=abc: accum.bits: expected an integer"),
                                   ("accum.bitz=16", "--set accum.bitz=16: unknown key accum.bitz"),
                                   ("host.clock_mhz=inf", "--set host.clock_mhz=inf: host.clock_mhz: expected a finite number"),
                                   ("image_engine.fragment_cycles=1e300", "--set image_engine.fragment_cycles=1e300: image_engine.fragment_cycles: must be at most"))):
        case(f"set-{n}", ["config", VGX, "--set", s], [want])


def sweep_cases() -> None:
    def sweep(id_: str, body: str, expect: list[str], extra=()) -> None:
        path = text(f"sweeps/{id_}.toml", body)
        case(f"sweep-{id_}", ["sweep", path, "-o", "{out}", "--no-progress", *extra], [f"{id_}.toml"] + expect)

    ok = 'configs = ["../../../../configs/vgx.toml"]\ntechnique = "antialias"\n[options]\nscene = "polygons"\nsize = 16\n'
    sweep("syntax", "configs = [\n", [":1: not valid TOML", "(at the end of the file)"])
    sweep("no-configs", 'technique = "antialias"\n', ["configs"])
    sweep("unknown-key", ok + "[grdi]\nsamples = [1]\n", ["grdi"])
    sweep("bad-technique", ok.replace("antialias", "antialas"), ["technique"])
    sweep("bad-option", ok + "[grid]\nsampels = [1, 4]\n", ["sampels"])
    sweep("bad-option-value", ok + "[grid]\nsamples = [0]\n", ["samples"])
    sweep("missing-config", ok.replace("vgx.toml", "no-such.toml"), ["configs", "no such config file"])
    sweep("bad-config", ok.replace("../../../../configs/vgx.toml", "../configs/cost-inf.toml"), ["configs", "expected a finite number"])
    sweep("bad-override", ok + "[overrides]\n\"accum.bits\" = [20]\n", ["overrides.accum.bits", "expected one of"])
    sweep("grid-not-list", ok + "[grid]\nsamples = 4\n", ["grid.samples"])
    sweep("missing-trace", 'configs = ["../../../../configs/vgx.toml"]\ntrace = "no-such.jsonl"\n', ["no-such.jsonl"])
    sweep("bad-trace", 'configs = ["../../../../configs/vgx.toml"]\ntrace = "../traces/header-version-true.jsonl"\n', ["unsupported version true"])
    case("sweep-scheduler-timeout", ["sweep", "{root}/configs/sweeps/tiny.toml", "-o", "{out}", "--scheduler", "tcp://127.0.0.1:9", "--scheduler-timeout", "0.5"],
         ["--scheduler tcp://127.0.0.1:9: cannot connect to the Dask scheduler within 0.5 s"])
    case("sweep-scheduler-timeout-zero", ["sweep", "{root}/configs/sweeps/tiny.toml", "-o", "{out}", "--scheduler", "tcp://127.0.0.1:9", "--scheduler-timeout", "0"], ["--scheduler-timeout: expected seconds in (0, 3600]"])
    case("sweep-workers-zero", ["sweep", "{root}/configs/sweeps/tiny.toml", "-o", "{out}", "--workers", "0"], ["--workers: expected a number of processes >= 1"])
    case("sweep-workers-word", ["sweep", "{root}/configs/sweeps/tiny.toml", "-o", "{out}", "--workers", "two"], ["archsim sweep: argument --workers: invalid int value: 'two'"])
    case("sweep-workers-and-scheduler", ["sweep", "{root}/configs/sweeps/tiny.toml", "-o", "{out}", "--workers", "2", "--scheduler", "tcp://127.0.0.1:9"], ["--workers applies to local runs"])
    case("sweep-missing", ["sweep", "{corpus}/sweeps/no-such.toml", "-o", "{out}"], ["no-such.toml: no such sweep file"])
    case("sweep-out-is-file", ["sweep", "{root}/configs/sweeps/tiny.toml", "-o", "{corpus}/README.md"], ["README.md: output path exists and is not a folder"])
    case("sweep-out-foreign", ["sweep", "{root}/configs/sweeps/tiny.toml", "-o", "{corpus}/configs"], ["configs: output folder is not empty and holds no archsim sweep"])
    case("sweep-out-under-file", ["sweep", "{root}/configs/sweeps/tiny.toml", "-o", "{corpus}/README.md/out"], ["README.md/out: cannot write the output folder", "README.md is not a folder"])
    case("sweep-out-long-name", ["sweep", "{root}/configs/sweeps/tiny.toml", "-o", "{tmp}/{long}"], ["cannot write the output folder: File name too long"])


def generate_cases() -> None:
    g = lambda id_, args, expect, make=None: case(f"generate-{id_}", ["generate", *args], expect, make)  # noqa: E731
    g("unknown-technique", ["antialas", "-o", "{out}/t.jsonl"], ["unknown technique 'antialas' (did you mean 'antialias'?)"])
    g("no-technique", ["-o", "{out}/t.jsonl"], ["give a TECHNIQUE"])
    g("no-out", ["antialias"], ["give the trace to write with -o TRACE"])
    g("unknown-option", ["antialias", "--sampels", "4", "-o", "{out}/t.jsonl"], ["--sampels"])
    g("bad-value", ["antialias", "--samples", "four", "-o", "{out}/t.jsonl"], ["--samples"])
    g("out-of-range", ["antialias", "--samples", "0", "-o", "{out}/t.jsonl"], ["--samples"])
    g("bad-choice", ["antialias", "--pattern", "hexagonal", "-o", "{out}/t.jsonl"], ["--pattern"])
    g("interleave-without-multisample", ["antialias", "--pattern", "jittered", "--interleave", "4", "-o", "{out}/t.jsonl"],
      ["--interleave applies to --pattern multisample only"])
    g("interleave-no-table", ["antialias", "--pattern", "multisample", "--samples", "4", "--interleave", "3", "-o",
                              "{out}/t.jsonl"], ["interleave: the multisample tables are for 2, 4, 8, 16 samples, not 3"])
    g("under-a-file", ["antialias", "--samples", "1", "-o", "{corpus}/README.md/t.jsonl"], ["README.md/t.jsonl: cannot write the file: ", "README.md is not a folder"])
    g("onto-a-folder", ["antialias", "--samples", "1", "-o", "{corpus}/traces"], ["traces: output path exists and is a folder"])
    g("long-name", ["antialias", "--samples", "1", "-o", "{tmp}/{long}.jsonl"], ["cannot write the file: File name too long"])
    g("npz-onto-a-folder", ["antialias", "--samples", "1", "-o", "{tmp}/t.jsonl"], ["t.npz: output path exists and is a folder"],
      make="npz_folder")


def output_cases() -> None:
    r = lambda id_, out, expect: case(f"output-{id_}", ["run", VGX, "{root}/traces/calib-clear.jsonl", "-o", out], expect)  # noqa: E731
    r("is-a-file", "{corpus}/README.md", ["README.md: output path exists and is not a folder"])
    r("under-a-file", "{corpus}/README.md/out", ["README.md/out: cannot write the output folder:", "is not a folder"])
    r("foreign-folder", "{corpus}/configs", ["configs: output folder is not empty and holds no archsim results"])
    r("long-name", "{tmp}/{long}", ["cannot write the output folder: File name too long"])
    case("docs-root-missing", ["docs", "--root", "{tmp}/no-such"], ["--root", "no-such: not an archsim project folder"])
    case("docs-root-file", ["docs", "--root", "{corpus}/README.md"], ["--root", "README.md: not an archsim project folder"])
    case("docs-root-foreign", ["docs", "--root", "{corpus}/configs"], ["--root", "configs: not an archsim project folder"])
    case("import-missing", ["import", "{corpus}/no-such.trace", "-o", "{out}/t.jsonl"], ["no-such.trace"])
    case("import-not-a-capture", ["import", "{corpus}/README.md", "-o", "{out}/t.jsonl"], ["README.md"])
    case("import-bad-frames", ["import", "{corpus}/README.md", "-o", "{out}/t.jsonl", "--frames", "x:y"], ["--frames"])
    case("stats-missing", ["stats", "diff", "{corpus}/no-such.json", "{corpus}/no-such.json"], ["no-such.json: no such stats file"])
    case("stats-not-json", ["stats", "diff", "{corpus}/reports/bad-stats/stats.json", "{corpus}/reports/bad-stats/stats.json"], ["stats.json: not valid JSON"])


def report_cases() -> None:
    def folder(name: str, files: dict[str, str]) -> str:
        d = HERE / "reports" / name
        shutil.rmtree(d, ignore_errors=True)
        for rel, body in files.items():
            text(f"reports/{name}/{rel}", body)
        return "{corpus}/reports/" + name

    ok_point = {"key": "k1", "point": {"config": "c.toml", "technique": "antialias", "options": {}},
                "timing": {}, "totals": {}, "frames": []}
    rep = lambda id_, d, expect, extra=(): case(f"report-{id_}", ["report", d, "-o", "{out}", *extra], expect)  # noqa: E731
    rep("sweep-not-json", folder("sweep-not-json", {"sweep.json": "{\"points\": [", "points/.keep": ""}), ["sweep.json: not valid JSON"])
    rep("sweep-a-list", folder("sweep-a-list", {"sweep.json": "[1, 2]"}), ["sweep.json: expected a JSON object"])
    rep("sweep-points-object", folder("sweep-points-object", {"sweep.json": '{"points": {"a": 1}}'}), ["sweep.json: \"points\": expected a list"])
    rep("sweep-bad-key", folder("sweep-bad-key", {"sweep.json": '{"points": ["../../etc"]}'}), ["sweep.json: points[0]: expected a point's key"])
    rep("sweep-no-points", folder("sweep-no-points", {"sweep.json": '{"points": []}'}), ["sweep-no-points: no finished points to report on"])
    rep("result-not-json", folder("result-not-json", {"sweep.json": '{"points": ["k1"]}', "points/k1/result.json": "{"}),
        ["k1/result.json: not valid JSON"])
    rep("result-no-timing", folder("result-no-timing", {"sweep.json": '{"points": ["k1"]}',
                                                        "points/k1/result.json": json.dumps({k: v for k, v in ok_point.items() if k != "timing"})}),
        ["k1/result.json: \"timing\": expected an object"])
    rep("result-point-list", folder("result-point-list", {"sweep.json": '{"points": ["k1"]}',
                                                          "points/k1/result.json": json.dumps({**ok_point, "point": []})}),
        ["k1/result.json: \"point\": expected an object"])
    rep("result-no-technique", folder("result-no-technique", {"sweep.json": '{"points": ["k1"]}',
                                                              "points/k1/result.json": json.dumps({**ok_point, "point": {"config": "c"}})}),
        ["k1/result.json: \"technique\": expected a string"])
    rep("result-frames-number", folder("result-frames-number", {"sweep.json": '{"points": ["k1"]}',
                                                                "points/k1/result.json": json.dumps({**ok_point, "frames": 3})}),
        ["k1/result.json: \"frames\": expected a list"])
    rep("result-a-list", folder("result-a-list", {"sweep.json": '{"points": ["k1"]}', "points/k1/result.json": "[]"}),
        ["k1/result.json: expected a JSON object"])
    folder("bad-stats", {"stats.json": "{\"format\": \"archsim-stats\", "})
    rep("run-stats-not-json", "{corpus}/reports/bad-stats", ["bad-stats/stats.json: not valid JSON"])
    rep("run-stats-totals-list", folder("run-stats-totals-list", {"stats.json": '{"format": "archsim-stats", "totals": []}'}),
        ["stats.json: \"totals\": expected an object"])
    rep("not-a-results-folder", "{corpus}/configs", ["configs: not an archsim sweep folder"])
    # a good run's folder (made by the test) reported into bad places
    for id_, out, expect in (("out-is-a-file", "{corpus}/README.md", ["README.md: output path exists and is not a folder"]),
                             ("out-under-a-file", "{corpus}/README.md/report", ["README.md/report: cannot write the output folder", "README.md is not a folder"]),
                             ("out-foreign-folder", "{corpus}/configs", ["configs: output folder is not empty and holds no archsim report"]),
                             ("out-long-name", "{tmp}/{long}", ["cannot write the output folder: File name too long"])):
        case(f"report-{id_}", ["report", "{tmp}/run", "-o", out], expect, make="run_folder")
    case("report-run-with-another", ["report", "{tmp}/run", "{corpus}/configs", "-o", "{out}"],
         ["run: a run's folder is reported alone (several folders: sweeps only)"], make="run_folder")
    rep("missing-folder", "{corpus}/no-such", ["no-such: not an archsim sweep folder"])


def cli_cases() -> None:
    case("cli-unknown-command", ["rnu"], ["archsim: argument COMMAND: invalid choice: 'rnu'"])
    case("cli-run-no-args", ["run"], ["archsim run: the following arguments are required: config, trace, -o/--out"])
    case("cli-run-no-out", ["run", VGX, "{root}/traces/calib-clear.jsonl"], ["archsim run: the following arguments are required: -o/--out"])
    case("cli-run-unknown-option", ["run", VGX, "{root}/traces/calib-clear.jsonl", "-o", "{out}", "--timing"], ["archsim: unrecognized arguments: --timing"])
    case("cli-unknown-global", ["--verbose", "config", VGX], ["archsim: unrecognized arguments: --verbose"])
    case("cli-stats-no-diff", ["stats"], ["archsim stats: the following arguments are required: diff"])
    case("cli-stats-extra", ["stats", "diff", "a"], ["archsim stats diff: the following arguments are required: B"])
    case("cli-config-no-file", ["config"], ["archsim config: the following arguments are required: config"])
    case("cli-report-no-dir", ["report"], ["archsim report: the following arguments are required: DIR"])
    case("cli-sweep-timeout-word", ["sweep", "x.toml", "-o", "{out}", "--scheduler-timeout", "soon"], ["argument --scheduler-timeout: invalid float value"])
    case("cli-import-no-out", ["import", "x.trace"], ["archsim import: the following arguments are required: -o/--out"])


def main() -> None:
    for sub in ("traces", "configs", "sweeps", "reports"):
        shutil.rmtree(HERE / sub, ignore_errors=True)
    traces()
    npz_cases()
    config_cases()
    sweep_cases()
    generate_cases()
    output_cases()
    report_cases()
    cli_cases()
    ids = [c["id"] for c in CASES]
    assert len(ids) == len(set(ids)), [i for i in ids if ids.count(i) > 1]
    out = ["# The bad-input corpus: every case's command line and the text its one `archsim: error:` line must",
           "# hold (where: file:line or the dotted key; and what). Written by make_corpus.py; read by",
           "# tests/tools/test_corpus.py.", ""]
    for c in CASES:
        out.append("[[case]]")
        out.append(f"id = {json.dumps(c['id'])}")
        out.append("args = [" + ", ".join(json.dumps(a) for a in c["args"]) + "]")
        out.append("expect = [" + ", ".join(json.dumps(e) for e in c["expect"]) + "]")
        if "make" in c:
            out.append(f"make = {json.dumps(c['make'])}")
        out.append("")
    (HERE / "cases.toml").write_text("\n".join(out), encoding="utf-8")
    print(f"{len(CASES)} cases")


if __name__ == "__main__":
    main()
