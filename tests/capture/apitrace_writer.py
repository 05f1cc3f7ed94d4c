"""A small writer of apitrace's binary format, for tests: the grammar of docs/FORMAT.markdown, written
from the document (not from apitrace's code), so that the reader is checked against the document."""

from __future__ import annotations

import gzip
import struct

from archsim.capture.apitrace import Pointer


class Enum(int):
    """An enum argument: written as type 0x09 with a one-name signature."""


class Bitmask(int):
    """A bitmask argument: written as type 0x0a."""


class Repr:
    def __init__(self, human, machine):
        self.human, self.machine = human, machine


class WString(str):
    """A wide string (type 0x0f)."""


def uint(n: int) -> bytes:
    out = bytearray()
    while True:
        byte, n = n & 0x7F, n >> 7
        out.append(byte | (0x80 if n else 0))
        if not n:
            return bytes(out)


def string(s: str | bytes) -> bytes:
    b = s.encode() if isinstance(s, str) else s
    return uint(len(b)) + b


class Writer:
    """Calls in, the bytes of an uncompressed stream out (versions 1 to 6)."""

    def __init__(self, version: int = 6, properties: dict | None = None):
        self.version = version
        self.out = bytearray(uint(version))
        if version >= 6:
            self.out += uint(version)
            for k, v in (properties or {"process.name": "/test"}).items():
                self.out += string(k) + string(v)
            self.out += string("")
        self.functions: dict[str, int] = {}
        self.sigs = 0
        self.calls = 0

    def value(self, v) -> bytes:
        if v is None:
            return b"\x00"
        if v is False:
            return b"\x01"
        if v is True:
            return b"\x02"
        if isinstance(v, Enum):
            self.sigs += 1
            if self.version < 3:  # one name and value per signature, and no value after it (trace_parser.cpp)
                return b"\x09" + uint(self.sigs) + string(f"E{int(v)}") + self.value(int(v))
            return b"\x09" + uint(self.sigs) + uint(1) + string(f"E{int(v)}") + self.value(int(v)) + self.value(int(v))
        if isinstance(v, Bitmask):
            self.sigs += 1
            return b"\x0a" + uint(self.sigs) + uint(1) + string("BIT") + uint(1) + uint(int(v))
        if isinstance(v, int):
            return (b"\x03" + uint(-v)) if v < 0 else (b"\x04" + uint(v))
        if isinstance(v, float):
            return b"\x06" + struct.pack("<d", v)
        if isinstance(v, WString):
            return b"\x0f" + uint(len(v)) + b"".join(uint(ord(c)) for c in v)
        if isinstance(v, str):
            return b"\x07" + string(v)
        if isinstance(v, bytes):
            return b"\x08" + string(v)
        if isinstance(v, list):
            return b"\x0b" + uint(len(v)) + b"".join(self.value(x) for x in v)
        if isinstance(v, dict):
            self.sigs += 1
            return (b"\x0c" + uint(self.sigs) + string("S") + uint(len(v)) + b"".join(string(k) for k in v)
                    + b"".join(self.value(x) for x in v.values()))
        if isinstance(v, Pointer):
            return b"\x0d" + uint(v.address)
        if isinstance(v, Repr):
            return b"\x0e" + self.value(v.human) + self.value(v.machine)
        if isinstance(v, F32):
            return b"\x05" + struct.pack("<f", v.value)
        raise TypeError(type(v))

    def call(self, name: str, *args, ret=None, fake: bool = False) -> int:
        """One call, its enter and leave events; its number."""
        if name not in self.functions:
            self.functions[name] = len(self.functions)
            sig = uint(self.functions[name]) + string(name) + uint(len(args)) + b"".join(string(f"a{i}") for i in range(len(args)))
        else:
            sig = uint(self.functions[name])
        self.out += b"\x00" + (uint(0) if self.version >= 4 else b"") + sig
        for i, a in enumerate(args):
            self.out += b"\x01" + uint(i) + self.value(a)
        self.out += (b"\x03" + uint(0) if self.version < 4 else b"") + b"\x00"  # the thread, before version 4
        no = self.calls
        self.calls += 1
        self.out += b"\x01" + uint(no)
        if ret is not None:
            self.out += b"\x02" + self.value(ret)
        if fake:
            self.out += b"\x05" + uint(1)
        self.out += b"\x00"
        return no

    def snappy(self, chunk: int = 1 << 20) -> bytes:
        import cramjam

        data = bytes(self.out)
        out = bytearray(b"at")
        for i in range(0, max(len(data), 1), chunk):
            c = bytes(cramjam.snappy.compress_raw(data[i:i + chunk]))
            out += len(c).to_bytes(4, "little") + c
        return bytes(out)

    def gzip(self) -> bytes:
        return gzip.compress(bytes(self.out))


class F32:
    """A float argument written as float32 (type 0x05)."""

    def __init__(self, value: float):
        self.value = value
