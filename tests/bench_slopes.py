"""Which thread's Python is on a run's critical path: a known busy-wait added at one place, the run timed again.

    .venv/bin/python tests/bench_slopes.py [--rounds 4] [--us 100] [--only NAME]

archsim runs on three threads (the loop, the back end, the timing model) whose Python the GIL runs one at a
time, beside kernels that run in parallel; which thread's Python a workload waits for is not visible in a
profile. Here, per workload and mode, runs alternate without and with a busy-wait of US microseconds (pure
Python, holding the GIL as the units' own Python does) at one probe point:

- loop: the start of each Geometry Engine batch (geometry_engine.process, in the loop's thread);
- back end: the start of each back-end job (machine._BackEnd._do: a draw call's fragment path, a clear,
  an accumulation op);
- timing: the start of each record the timing model consumes (PipelineTiming.consume; timed runs only).

The table gives the calls a run, the busy time added (calls x US), the median wall time without and with it
and their difference over the time added: a slope near 1 (or above: the other threads wait too) says the
Python at that point is on the critical path, so that removing some of it speeds the run; near 0, that it is
hidden behind another thread's work. A slope means something only where the time added is well above
the spread of the runs without it (its column: the largest less the smallest): raise --us for a workload
of few calls (many small draws makes four batches a run). Workloads: tests/bench_ab.py's.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "tests"))
POINTS = ("loop", "back end", "timing")


def _busy(us: float) -> None:
    end = time.perf_counter() + us * 1e-6
    while time.perf_counter() < end:
        pass


def _probe(point: str, us: float, calls: list[int]):
    """(object, attribute, wrapper) that puts the busy-wait at the point and counts its calls."""
    from archsim import machine
    from archsim.timing import pipeline
    from archsim.units import geometry_engine

    target = {"loop": (geometry_engine, "process"), "back end": (machine._BackEnd, "_do"),
              "timing": (pipeline.PipelineTiming, "consume")}[point]
    original = getattr(*target)

    def wrapper(*args, **kwargs):
        calls[0] += 1
        _busy(us)
        return original(*args, **kwargs)

    return target[0], target[1], original, wrapper


def measure(trace_path: Path, timing: bool, point: str, us: float, rounds: int) -> dict:
    """The probe point's calls a run and the median wall times of runs without and with the busy-wait."""
    from archsim.core.config import load_config
    from archsim.core.trace import read_trace
    from archsim.machine import Machine

    config, trace = load_config(ROOT / "configs" / "vgx.toml"), read_trace(trace_path)
    owner, name, original, wrapper = _probe(point, us, calls := [0])

    def run(probed: bool) -> float:
        setattr(owner, name, wrapper if probed else original)
        try:
            machine = Machine(config, trace, timing=timing)
            start = time.perf_counter()
            machine.run(lambda i, rgba: None)
            return time.perf_counter() - start
        finally:
            setattr(owner, name, original)

    run(False), run(True)  # warm-up: numba's cache loaded, the pools started
    plain, probed, counted = [], [], []
    for _ in range(rounds):
        plain.append(run(False))
        calls[0] = 0
        probed.append(run(True))
        counted.append(calls[0])
    return {"calls": max(counted), "added": max(counted) * us * 1e-6, "plain": statistics.median(plain),
            "probed": statistics.median(probed), "spread": max(plain) - min(plain)}


def table(rows: list[tuple[str, str, str, dict]]) -> str:
    out = ["| workload | mode | probe | calls a run | added (ms) | wall (ms) | spread (ms) | with it (ms) | slope |",
           "|---|---|---|---|---|---|---|---|---|"]
    for workload, mode, point, m in rows:
        slope = (m["probed"] - m["plain"]) / m["added"] if m["added"] else float("nan")
        out.append(f"| {workload} | {mode} | {point} | {m['calls']} | {m['added'] * 1e3:.1f} | {m['plain'] * 1e3:.1f} "
                   f"| {m['spread'] * 1e3:.1f} | {m['probed'] * 1e3:.1f} | {slope:.2f} |")
    return "\n".join(out)


def main(argv: list[str] | None = None, traces: dict[str, Path] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--rounds", type=int, default=4, help="alternated pairs of runs per probe (default 4)")
    p.add_argument("--us", type=float, default=100.0, help="the busy-wait at each call, microseconds (default 100)")
    p.add_argument("--only", default=None, help="only the workloads whose name contains this")
    a = p.parse_args(argv)
    if a.rounds < 1 or not a.us > 0:
        print("bench_slopes: error: --rounds must be at least 1 and --us above 0", file=sys.stderr)
        return 2
    with tempfile.TemporaryDirectory() as tmp:
        if traces is None:
            from bench_ab import workloads

            traces = workloads(Path(tmp))
        rows = []
        for workload, path in traces.items():
            if a.only and a.only not in workload:
                continue
            for mode in ("functional", "timing"):
                for point in POINTS:
                    if point == "timing" and mode == "functional":
                        continue  # (no timing thread)
                    rows.append((workload, mode, point, measure(path, mode == "timing", point, a.us, a.rounds)))
                    print(f"bench_slopes: {workload}, {mode}, {point} done", file=sys.stderr, flush=True)
    print(table(rows))
    return 0


if __name__ == "__main__":
    sys.exit(main())
