"""What the timing model costs, record by record: a run's work records replayed into a fresh timing model.

    .venv/bin/python tests/bench_timing.py [--rounds 5] [--only NAME]

Per workload, one run with timing keeps every work record its timing thread consumes
(machine._BackEnd._time: the state commands' record first, then the command's own), and each round
replays them all, in order, into a new PipelineTiming on the measuring thread alone, with nothing else
running. Per record type: how many a run, and their Python time (each record's consume, less the
`items.draw_chunk` kernel calls inside it) in all and for each; then the kernel's time, the run's finish
and report, and the total. The replay gives the run's own timing report (tests/test_bench_timing.py
holds it to that), so this is the timing thread's work without the GIL and the cores it shares with the
loop and the back end in a run (tests/bench_threads.py measures those). The table gives each figure's
best over the rounds (the replay is deterministic: the quietest round is its cost), ms a run and us a
record. The clock read around each kernel call adds about half a microsecond to a draw record's Python.
Workloads: tests/bench_ab.py's (the same traces as tests/bench_mesa.py).
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from collections import Counter, defaultdict
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "tests"))

from bench_ab import workloads  # noqa: E402

from archsim import machine as machine_module  # noqa: E402
from archsim.core.config import load_config  # noqa: E402
from archsim.core.trace import read_trace  # noqa: E402
from archsim.timing import pipeline  # noqa: E402


def recorded(trace, config) -> list:
    """Every work record a run's timing thread consumes, in its order."""
    records: list = []
    original = machine_module._BackEnd._time

    def keep(back, cmd, record, before=None):
        if before is not None:
            records.append(before)
        records.append(record)
        return original(back, cmd, record, before)

    machine_module._BackEnd._time = keep
    try:
        machine_module.Machine(config, trace, timing=True).run(lambda i, rgba: None)
    finally:
        machine_module._BackEnd._time = original
    return records


def replay(records: list, config) -> tuple[dict[str, float], Counter, tuple]:
    """The records consumed by a new timing model: (seconds by figure, records by type, the report)."""
    kernel = [0.0]
    walk = pipeline.draw_chunk

    def timed_walk(*args):
        start = time.perf_counter()
        out = walk(*args)
        kernel[0] += time.perf_counter() - start
        return out

    seconds: dict[str, float] = defaultdict(float)
    counts: Counter = Counter()
    pipeline.draw_chunk = timed_walk
    try:
        timing = pipeline.PipelineTiming(config)
        start_all = time.perf_counter()
        for record in records:
            kernel[0] = 0.0
            start = time.perf_counter()
            timing.consume(record)
            spent = time.perf_counter() - start
            name = type(record).__name__
            counts[name] += 1
            seconds[f"{name} python"] += spent - kernel[0]
            seconds["draw_chunk"] += kernel[0]
        start = time.perf_counter()
        timing.finish(records[-1].line if records else 1)
        report = timing.report()
        seconds["finish and report"] = time.perf_counter() - start
        seconds["total"] = time.perf_counter() - start_all
    finally:
        pipeline.draw_chunk = walk
    seconds["python"] = seconds["total"] - seconds["draw_chunk"]
    return dict(seconds), counts, report


def table(results: dict[str, tuple[list[dict[str, float]], Counter]]) -> str:
    """A markdown table: per figure (rows), per workload (columns), the best over the rounds; a record
    type's Python in ms a run and us a record."""
    names = list(results)
    kinds = sorted({kind for _, counts in results.values() for kind in counts})
    lines = ["| best of the rounds | " + " | ".join(names) + " |", "|---|" + "---|" * len(names)]

    def best(name: str, key: str) -> float | None:
        values = [run[key] for run in results[name][0] if key in run]
        return min(values) if values else None

    for kind in kinds:
        cells = []
        for name in names:
            n, spent = results[name][1].get(kind, 0), best(name, f"{kind} python")
            cells.append(f"{n}: {spent * 1e3:.2f} ms, {spent * 1e6 / n:.1f} us each" if n and spent is not None
                         else "")
        lines.append(f"| {kind} records: their Python | " + " | ".join(cells) + " |")
    for key, label in (("python", "Python, all"), ("draw_chunk", "draw_chunk"), ("finish and report", "finish and report"),
                       ("total", "total")):
        cells = [f"{value * 1e3:.1f} ms" if (value := best(name, key)) is not None else "" for name in names]
        lines.append(f"| {label} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--rounds", type=int, default=5, help="replays of each workload's records (default 5)")
    p.add_argument("--only", default=None, help="only the workloads whose name contains this")
    args = p.parse_args(argv)
    config = load_config(ROOT / "configs" / "vgx.toml")
    results: dict[str, tuple[list[dict[str, float]], Counter]] = {}
    with tempfile.TemporaryDirectory() as tmp:
        for name, path in workloads(Path(tmp)).items():
            if args.only and args.only not in name:
                continue
            records = recorded(read_trace(path), config)
            replay(records, config)  # warm-up
            rounds = [replay(records, config) for _ in range(args.rounds)]
            results[name] = ([seconds for seconds, _, _ in rounds], rounds[0][1])
            print(f"{name}: done", file=sys.stderr)
    print(table(results))
    return 0


if __name__ == "__main__":
    sys.exit(main())
