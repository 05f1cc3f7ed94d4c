"""Import speed: a capture of 100,000 GL calls through `archsim import` (the goal: under 10 s).

    python tests/capture/bench_import.py [CALLS]

The capture is made here with tests/capture/apitrace_writer.py (apitrace's format, snappy container):
frames of immediate-mode triangles in several suffix forms with matrix and state calls, client-array
draws with their blobs, a display list called every frame, glGetError after each primitive as
programs do, and a swap per frame. Prints the seconds to read and decompress, and to import and
write the trace. A benchmark, not a test: its time depends on the machine.
"""

from __future__ import annotations

import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(0, str(Path(__file__).resolve().parents[2]))

from apitrace_writer import F32, Bitmask, Enum, Writer  # noqa: E402


def make_capture(calls: int) -> bytes:
    rng = np.random.default_rng(0)
    w = Writer(6)
    w.call("glViewport", 0, 0, 256, 256, fake=True)
    w.call("glNewList", 1, Enum(0x1300))
    w.call("glTranslatef", F32(0.5), F32(0.5), F32(0))
    w.call("glEndList")
    xy = rng.uniform(0, 256, (64, 2)).astype(np.float32).tobytes()
    while w.calls < calls:
        w.call("glClear", Bitmask(0x4100))
        w.call("glMatrixMode", Enum(0x1701))
        w.call("glLoadIdentity")
        w.call("glOrtho", 0.0, 256.0, 0.0, 256.0, -1.0, 1.0)
        w.call("glMatrixMode", Enum(0x1700))
        w.call("glCallList", 1)
        for _ in range(100):
            w.call("glBegin", Enum(4))
            for k in range(3):
                w.call("glColor3ub", *map(int, rng.integers(0, 256, 3)))
                x, y = rng.uniform(0, 256, 2)
                w.call("glVertex3fv" if k else "glVertex2f", *([[F32(x), F32(y), F32(0)]] if k else [F32(x), F32(y)]))
            w.call("glEnd")
            w.call("glGetError", ret=0)
        w.call("glEnableClientState", Enum(0x8074))
        w.call("glVertexPointer", 2, Enum(0x1406), 0, xy, fake=True)
        w.call("glDrawArrays", Enum(4), 0, 63)
        w.call("glAccum", Enum(0x0100), F32(0.25))
        w.call("glXSwapBuffers", 0, 0)
    return w.snappy()


def main() -> int:
    from archsim.capture.apitrace import read_capture
    from archsim.capture.importer import import_capture

    calls = int(sys.argv[1]) if len(sys.argv) > 1 else 100_000
    with tempfile.TemporaryDirectory() as tmp:
        capture = Path(tmp) / "bench.trace"
        capture.write_bytes(make_capture(calls))
        size = capture.stat().st_size
        t0 = time.perf_counter()
        read_capture(capture)
        t1 = time.perf_counter()
        summary = import_capture(capture, Path(tmp) / "bench.jsonl")
        t2 = time.perf_counter()
    print(f"{summary.calls} calls ({size} bytes): read {t1 - t0:.2f} s; "
          f"import and write {summary.commands} commands, {summary.frames} frames: {t2 - t1:.2f} s "
          f"(goal: under 10 s)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
