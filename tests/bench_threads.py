"""Where a run's time goes, thread by thread: the profile behind reports/speed-note.md's tables.

    .venv/bin/python tests/bench_threads.py [--rounds 5] [--only NAME]

archsim runs a trace on three threads (archsim/machine.py): the loop (the decoder and the draw chain down
to the spans), the back end (each draw call's fragment path, the clears and the accumulation ops) and,
with timing, the timing model. They share the cores and the GIL. Per workload and mode (functional, with
timing), after a warm-up run, each timed run of `Machine.run` gives:

- wall: the run's time;
- each thread's CPU time (time.thread_time);
- the threads' CPU time summed, and the wall floor it sets: that sum over the cores, or the busiest
  thread's CPU time if more (no sharing of the cores or of the GIL runs faster; the run's own
  kernels' split over more threads aside);
- the loop's kernels' CPU time, and so its Python (its CPU less its kernels': the GIL held);
- the back end's work by command (draw calls, clears, accumulation ops): its CPU time and its wait, the
  wall less the CPU time of each job, summed: the time the back end's thread spent not running inside
  its jobs (waiting to take the GIL back, on this machine: reports/speed-note.md, twelfth and fourteenth
  sessions).

The table gives each figure's median over the rounds and its range. The instruments (a clock read
around each of the loop's kernel calls and each of the back end's jobs) add about 1-2 us a call, a few
ms a run of Figure 11. Workloads: tests/bench_ab.py's (the same traces as tests/bench_mesa.py).
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import tempfile
import threading
import time
from collections import defaultdict
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "tests"))

from bench_ab import MODES, workloads  # noqa: E402

from archsim import machine as machine_module  # noqa: E402
from archsim.core import jit  # noqa: E402
from archsim.core.config import load_config  # noqa: E402
from archsim.core.trace import read_trace  # noqa: E402

JOB_KINDS = {"clear": "clears", "accum": "accumulation ops"}  # any other job is a draw call's (or batch's)
CORES = len(os.sched_getaffinity(0))  # the cores the threads share


class Instruments:
    """Clocks around the threads, the loop's kernel calls and the back end's jobs, installed for the
    measuring process's runs (install), read and reset per run (take)."""

    def __init__(self):
        self.figures: dict[str, float] = defaultdict(float)
        self.lock = threading.Lock()

    def install(self) -> None:
        figures, lock = self.figures, self.lock
        run, do, call = machine_module._Stage._run, machine_module._BackEnd._do, jit.Kernel.__call__

        def timed_run(stage):
            start = time.thread_time()
            try:
                run(stage)
            finally:
                with lock:
                    figures[f"cpu {stage.thread.name}"] += time.thread_time() - start

        def timed_do(back, cmd, job, before):
            wall, cpu = time.perf_counter(), time.thread_time()
            try:
                do(back, cmd, job, before)
            finally:
                kind = JOB_KINDS.get(cmd.name, "draw calls")
                cpu = time.thread_time() - cpu
                with lock:
                    figures[f"back end {kind} cpu"] += cpu
                    figures[f"back end {kind} wait"] += time.perf_counter() - wall - cpu

        def timed_call(kernel, *args):
            if threading.current_thread() is not threading.main_thread():
                return call(kernel, *args)
            cpu = time.thread_time()
            try:
                return call(kernel, *args)
            finally:
                figures["loop kernels cpu"] += time.thread_time() - cpu

        machine_module._Stage._run, machine_module._BackEnd._do, jit.Kernel.__call__ = timed_run, timed_do, timed_call

    def take(self) -> dict[str, float]:
        with self.lock:
            out = dict(self.figures)
            self.figures.clear()
        return out


def measure(trace, config, timing: bool, instruments: Instruments) -> dict[str, float]:
    """One timed run's figures, in ms."""
    machine = machine_module.Machine(config, trace, timing=timing)
    instruments.take()
    wall, cpu = time.perf_counter(), time.thread_time()
    machine.run(lambda i, rgba: None)
    wall, cpu = time.perf_counter() - wall, time.thread_time() - cpu
    figures = instruments.take()
    out = {"wall": wall, "loop cpu": cpu, "loop python": cpu - figures.get("loop kernels cpu", 0.0)}
    out.update(figures)
    out["back end cpu"] = out.pop("cpu archsim-back-end", 0.0)
    if "cpu archsim-timing" in out:
        out["timing thread cpu"] = out.pop("cpu archsim-timing")
    threads = [out[k] for k in ("loop cpu", "back end cpu", "timing thread cpu") if k in out]
    out["three threads cpu"] = sum(threads)
    out["wall floor"] = max(sum(threads) / CORES, max(threads))
    return {k: v * 1000 for k, v in out.items()}


ORDER = ("wall", "wall floor", "three threads cpu", "loop cpu", "loop kernels cpu", "loop python", "back end cpu", "timing thread cpu",
         "back end draw calls cpu", "back end draw calls wait", "back end clears cpu", "back end clears wait",
         "back end accumulation ops cpu", "back end accumulation ops wait")


def table(results: dict[tuple[str, str], list[dict[str, float]]]) -> str:
    """A markdown table: per figure (rows), per workload and mode (columns), the median over the
    rounds and the range, ms a run."""
    columns = list(results)
    head = "| ms a run | " + " | ".join(f"{name}, {mode}" for name, mode in columns) + " |"
    lines = [head, "|---|" + "---|" * len(columns)]
    for key in ORDER:
        cells = []
        for column in columns:
            values = [run[key] for run in results[column] if key in run]
            cells.append(f"{statistics.median(values):.1f} ({min(values):.0f}-{max(values):.0f})" if values else "")
        if any(cells):
            lines.append(f"| {key} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--rounds", type=int, default=5, help="timed runs of each workload and mode (default 5)")
    p.add_argument("--only", default=None, help="only the workloads whose name contains this")
    args = p.parse_args(argv)
    config = load_config(ROOT / "configs" / "vgx.toml")
    instruments = Instruments()
    instruments.install()
    results: dict[tuple[str, str], list[dict[str, float]]] = {}
    with tempfile.TemporaryDirectory() as tmp:
        for name, path in workloads(Path(tmp)).items():
            if args.only and args.only not in name:
                continue
            trace = read_trace(path)
            for mode in MODES:
                measure(trace, config, mode == "timing", instruments)  # warm-up
                results[(name, mode)] = [measure(trace, config, mode == "timing", instruments)
                                         for _ in range(args.rounds)]
                print(f"{name}, {mode}: done", file=sys.stderr)
    print(table(results))
    return 0


if __name__ == "__main__":
    sys.exit(main())
