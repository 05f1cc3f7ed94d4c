"""apitrace's binary trace format, read directly: the compressed container and the call/value grammar.

What is read (apitrace's docs/FORMAT.markdown, and lib/trace/trace_parser.cpp and
trace_file_snappy.cpp for what the document leaves out):

- The container. A snappy file starts with the bytes "at", then chunks: a 4-byte little-endian length
  and that many bytes of raw snappy-compressed data (apitrace compresses 1 MB at a time). Older
  captures are gzip files (0x1f 0x8b); both are read. Brotli and zstd containers (newer apitrace
  builds, by option) are named and refused.
- The stream. `version` (a uint); from version 6 on, a `semantic version` (uint) and properties
  (pairs of strings, ended by an empty name). Then events: 0x00 enter (a thread number from version 4
  on, the function's signature, call details), 0x01 leave (the call number, call details). Call
  numbers count the enter events from 0. A call's details end with 0x00: 0x01 an argument (its index,
  its value), 0x02 the return value, 0x03 a thread number (before version 4), 0x04 a backtrace (its
  frames), 0x05 flags (a uint; bit 0: a "fake" call apitrace made up, e.g. glVertexPointer repeated
  with the user memory a draw call read, as a blob).
- Values: 0x00 null, 0x01 false, 0x02 true, 0x03 a negative integer (-uint), 0x04 a uint, 0x05 a
  float32, 0x06 a float64, 0x07 a string, 0x08 a blob (length and bytes), 0x09 an enum (its
  signature, then a signed value), 0x0a a bitmask (signature, uint), 0x0b an array (count, values),
  0x0c a struct (signature, one value per member), 0x0d an opaque pointer (uint), 0x0e a
  human/machine pair of values, 0x0f a wide string (count, uints). A signature (function, enum,
  bitmask, struct) is written in full the first time its id appears and by id alone afterwards.
  uints are little-endian base-128, 7 bits a byte, high bit set while more bytes follow. Before
  version 3 an enum's signature holds one name and its value and no value follows it (so
  trace_parser.cpp reads it, where FORMAT.markdown's grammar says `0x09 string value`).

Read values as Python values: None, bool, int, float, str, bytes (a blob), list (an array), dict (a
struct, member name -> value), Pointer (an opaque pointer: an address, never data) and, for enums and
bitmasks, their integer values (the GL importer has its own table of the GL names it knows). Versions
0 to 6 are read; apitrace 11.1 (Debian 12) writes 6. A file that does not parse is one CaptureError
naming the byte where it stopped.
"""

from __future__ import annotations

import gzip
import struct
import zlib
from dataclasses import dataclass, field
from pathlib import Path

from archsim.core.errors import CaptureError

MAX_VERSION = 6
FLAG_FAKE = 1
_F32 = struct.Struct("<f")
_F64 = struct.Struct("<d")


@dataclass(frozen=True)
class Pointer:
    """An opaque pointer argument: an address in the traced process (or a buffer offset), not data."""

    address: int


@dataclass
class Call:
    """One call: its number (counting from 0, as apitrace numbers calls), its function name, its
    arguments by index (None where none was recorded), its return value and whether apitrace made
    it up (a fake call)."""

    no: int
    name: str
    args: list
    ret: object = None
    fake: bool = False


@dataclass
class Capture:
    version: int
    semantic_version: int
    properties: dict = field(default_factory=dict)
    calls: list[Call] = field(default_factory=list)


def decompress(data: bytes, shown: str) -> bytes:
    """The uncompressed stream of a capture file's bytes (snappy or gzip container)."""
    if data[:2] == b"at":
        import cramjam

        out, pos = [], 2
        while pos < len(data):
            if pos + 4 > len(data):
                raise CaptureError(f"{shown}: damaged snappy container: a chunk length is cut off at byte {pos}")
            n = int.from_bytes(data[pos:pos + 4], "little")
            chunk = data[pos + 4:pos + 4 + n]
            if len(chunk) != n:
                raise CaptureError(f"{shown}: damaged snappy container: the chunk at byte {pos} holds "
                                   f"{len(chunk)} of its {n} bytes (the file is truncated)")
            try:
                out.append(bytes(cramjam.snappy.decompress_raw(chunk)))
            except Exception as e:  # cramjam raises its own DecompressionError
                raise CaptureError(f"{shown}: damaged snappy container: the chunk at byte {pos} does not "
                                   f"decompress ({e})") from None
            pos += 4 + n
        return b"".join(out)
    if data[:2] == b"\x1f\x8b":
        try:
            return gzip.decompress(data)
        except (OSError, EOFError, zlib.error) as e:
            raise CaptureError(f"{shown}: damaged gzip container: {e}") from None
    if data[:4] == b"\x28\xb5\x2f\xfd":
        raise CaptureError(f"{shown}: a zstd-compressed apitrace capture; archsim reads the snappy (apitrace's "
                           f"default) and gzip containers: recompress it with `apitrace repack`")
    raise CaptureError(f"{shown}: not an apitrace capture (it starts with neither the snappy container's "
                       f"\"at\" nor gzip's bytes)")


class _Stream:
    """The uncompressed bytes and a position; every read past the end is a CaptureError."""

    def __init__(self, data: bytes, shown: str):
        self.data, self.pos, self.shown = data, 0, shown
        self.functions: dict[int, tuple[str, tuple]] = {}
        self.enums: dict[int, int] = {}
        self.bitmasks: dict[int, int] = {}
        self.structs: dict[int, tuple] = {}
        self.frames: dict[int, bool] = {}

    def fail(self, what: str):
        raise CaptureError(f"{self.shown}: damaged capture at byte {self.pos} of the uncompressed stream: {what}")

    # Reads index the bytes directly; reading past the end raises IndexError, which parse() turns
    # into one CaptureError (one check for the whole stream instead of one per byte).
    def byte(self) -> int:
        pos = self.pos
        self.pos = pos + 1
        return self.data[pos]

    def uint(self) -> int:
        data, pos = self.data, self.pos
        c = data[pos]
        if c < 0x80:  # the common one-byte case, without the loop
            self.pos = pos + 1
            return c
        value, shift = 0, 0
        while True:
            c = data[pos]
            pos += 1
            value |= (c & 0x7F) << shift
            shift += 7
            if c < 0x80:
                self.pos = pos
                return value

    def raw(self, n: int) -> bytes:
        pos = self.pos
        if pos + n > len(self.data):
            raise IndexError(n)
        self.pos = pos + n
        return self.data[pos:pos + n]

    def string(self) -> str:
        return self.raw(self.uint()).decode("utf-8", "replace")

    def sint(self) -> int:
        kind = self.byte()
        if kind == 3:
            return -self.uint()
        if kind == 4:
            return self.uint()
        self.fail(f"expected a signed integer (type 3 or 4), got type {kind}")

    def named_sig(self, table: dict, what: str):
        """A signature of (name, value) pairs (enum, bitmask) given in full on first use: its id."""
        sid = self.uint()
        if sid not in table:
            for _ in range(self.uint()):
                self.string()
                self.sint() if what == "enum" else self.uint()
            table[sid] = True
        return sid

    def value(self):
        kind = self.byte()
        if kind == 4:
            return self.uint()
        if kind == 5:
            pos = self.pos
            self.pos = pos + 4
            if self.pos > len(self.data):
                raise IndexError(4)
            return _F32.unpack_from(self.data, pos)[0]
        if kind == 0:
            return None
        if kind == 1:
            return False
        if kind == 2:
            return True
        if kind == 3:
            return -self.uint()
        if kind == 6:
            return _F64.unpack(self.raw(8))[0]
        if kind == 7:
            return self.string()
        if kind == 8:
            return self.raw(self.uint())
        if kind == 9:
            if self.version >= 3:
                self.named_sig(self.enums, "enum")
                return self.sint()
            sid = self.uint()  # before version 3: one name and value per signature
            if sid not in self.enums:
                self.string()
                self.enums[sid] = self.value()
            return self.enums[sid]
        if kind == 10:
            self.named_sig(self.bitmasks, "bitmask")
            return self.uint()
        if kind == 11:
            return [self.value() for _ in range(self.uint())]
        if kind == 12:
            sid = self.uint()
            if sid not in self.structs:
                self.string()  # the struct's name
                self.structs[sid] = tuple(self.string() for _ in range(self.uint()))
            return {m: self.value() for m in self.structs[sid]}
        if kind == 13:
            return Pointer(self.uint())
        if kind == 14:
            self.value()  # the human-readable half
            return self.value()
        if kind == 15:
            return "".join(chr(self.uint()) for _ in range(self.uint()))
        self.fail(f"unknown value type {kind}")

    def function(self) -> tuple[str, tuple]:
        fid = self.uint()
        sig = self.functions.get(fid)
        if sig is None:
            name = self.string()
            sig = self.functions[fid] = (name, tuple(self.string() for _ in range(self.uint())))
        return sig

    def backtrace(self) -> None:
        for _ in range(self.uint()):
            fid = self.uint()
            if fid in self.frames:
                continue
            self.frames[fid] = True
            while (detail := self.byte()) != 0:
                if detail in (1, 2, 3):
                    self.string()
                elif detail in (4, 5):
                    self.uint()
                else:
                    self.fail(f"unknown backtrace detail {detail}")

    def details(self, call: Call) -> None:
        data, args, value = self.data, call.args, self.value
        while True:
            detail = data[self.pos]
            self.pos += 1
            if detail == 0:
                return
            if detail == 1:
                index = self.uint()
                if index == len(args):  # arguments come in order: append
                    args.append(value())
                    continue
                v = value()
                if index > len(args):
                    args.extend([None] * (index - len(args)))
                    args.append(v)
                else:
                    args[index] = v
            elif detail == 2:
                call.ret = self.value()
            elif detail == 3:
                self.uint()  # the thread (before version 4)
            elif detail == 4:
                self.backtrace()
            elif detail == 5:
                call.fake = bool(self.uint() & FLAG_FAKE)
            else:
                self.fail(f"unknown call detail {detail} in {call.name} (call {call.no})")


def parse(data: bytes, shown: str = "capture") -> Capture:
    """Every call of an uncompressed apitrace stream, in the order they were entered."""
    s = _Stream(data, shown)
    if not data:
        raise CaptureError(f"{shown}: an empty apitrace capture (no version number)")
    try:
        s.version = s.uint()
        if s.version > MAX_VERSION:
            raise CaptureError(f"{shown}: apitrace format version {s.version}; archsim reads versions 0 to "
                               f"{MAX_VERSION}")
        capture = Capture(s.version, s.version)
        if s.version >= 6:
            capture.semantic_version = s.uint()
            while name := s.string():
                capture.properties[name] = s.string()
        _events(s, capture)
    except IndexError:
        s.pos = len(data)
        s.fail("it ends in the middle of a call")
    return capture


def _events(s: _Stream, capture: Capture) -> None:
    calls, open_calls = capture.calls, {}
    data = s.data
    end = len(data)
    threads = s.version >= 4
    while s.pos < end:
        event = data[s.pos]
        s.pos += 1
        if event == 0:
            if threads:
                s.uint()  # the thread
            name, _ = s.function()
            call = Call(len(calls), name, [])
            calls.append(call)
            s.details(call)
            open_calls[call.no] = call
        elif event == 1:
            no = s.uint()
            call = open_calls.pop(no, None)
            if call is None:
                s.fail(f"a leave event for call {no}, which was never entered or has already left")
            s.details(call)
        else:
            s.fail(f"unknown event {event} (expected 0, enter, or 1, leave)")


def read_capture(path: str | Path) -> Capture:
    """Read an apitrace capture file; CaptureError (one line) if it cannot be read or is damaged."""
    path = Path(path)
    try:
        data = path.read_bytes()
    except FileNotFoundError:
        raise CaptureError(f"{path}: no such capture file") from None
    except OSError as e:
        raise CaptureError(f"{path}: cannot read the capture file: {e.strerror or e}") from None
    return parse(decompress(data, str(path)), str(path))
