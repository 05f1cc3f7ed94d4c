"""Two checkouts of archsim side by side: the same workloads in alternating processes, a before/after table.

    git worktree add /tmp/base <commit>
    .venv/bin/python tests/bench_ab.py /tmp/base [--rounds 5] [--only NAME]

The other checkout (BASE) and this one run in turns, a new process each (BASE, this, BASE, this, ...), so
that a slow spell of the machine hits both: on a shared machine the same run can take twice as long an
hour later, and only figures measured side by side compare. Each process imports its own checkout's
archsim (PYTHONPATH) and reads its own configs/vgx.toml; per workload it makes a warm-up run of each mode
(functional, then with the timing model: numba loads its cache, the pools start), then two timed runs of
`Machine.run` of each, the modes in turns, keeping the better. The table has the best over the rounds,
per mode and side, their ratio (after over before) and the timing model's cost over the functional time
on each side; then, round by round, the after/before ratio's median and range and in how many rounds the
after side was the faster (rounds_table).

Workloads (tests/bench_mesa.py's): the raster benchmark (archsim.tools.bench: about 10,000 lit
triangles, 64 passes, 512x512), traces/lit-mesh.jsonl, traces/fig11-all-at-once-66.jsonl and many small
draws (2,000 draw calls of 4 lit triangles, 4 passes, 256x256); the generated traces are written once,
by this checkout, and both sides read the same files. BASE must be a checkout whose archsim reads them.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
MODES = ("functional", "timing")


def workloads(tmp: Path) -> dict[str, Path]:
    """The workloads' traces by name, the generated ones written into tmp (tests/bench_mesa.py's too)."""
    from archsim.tools.bench import write_bench_trace, write_small_draws_trace

    bench, small, states = tmp / "bench.jsonl", tmp / "small-draws.jsonl", tmp / "small-draws-states.jsonl"
    write_bench_trace(bench, passes=64, triangles=10_000, size=512)
    write_small_draws_trace(small, passes=4, draws=2000, size=256)
    write_small_draws_trace(states, passes=4, draws=2000, size=256, fragment_states=True)
    return {"many small draws": small, "many small draws, a state each": states, "bench": bench,
            "lit-mesh": ROOT / "traces" / "lit-mesh.jsonl", "Figure 11": ROOT / "traces" / "fig11-all-at-once-66.jsonl"}


def child(tree: Path, traces: dict[str, str]) -> dict[str, dict[str, float]]:
    """In a process of its own: each workload's best of two timed runs per mode, with `tree`'s archsim."""
    from archsim.core.config import load_config
    from archsim.core.trace import read_trace
    from archsim.machine import Machine

    config = load_config(tree / "configs" / "vgx.toml")
    out = {}
    for name, path in traces.items():
        trace = read_trace(Path(path))
        out[name] = {mode: float("inf") for mode in MODES}
        for mode in MODES:  # warm-up
            Machine(config, trace, timing=mode == "timing").run(lambda i, rgba: None)
        for _ in range(2):  # the modes in turns: a process's later runs are faster (its memory reused)
            for mode in MODES:
                machine = Machine(config, trace, timing=mode == "timing")
                start = time.perf_counter()
                machine.run(lambda i, rgba: None)
                out[name][mode] = min(out[name][mode], time.perf_counter() - start)
    return out


def table(results: dict[str, dict[str, dict[str, float]]]) -> str:
    """The before/after table (Markdown) from each side's best times: results[side][workload][mode],
    side "before" (BASE) and "after" (this checkout)."""
    before, after = results["before"], results["after"]
    lines = ["| workload | functional before | after | ratio | with timing before | after | ratio | "
             "timing cost before | after |", "|---|---|---|---|---|---|---|---|---|"]
    for name in before:
        b, a = before[name], after[name]
        cost = lambda side: f"{100 * (side['timing'] / side['functional'] - 1):.0f}%"  # noqa: E731
        lines.append(f"| {name} | {b['functional']:.3f} | {a['functional']:.3f} | "
                     f"{a['functional'] / b['functional']:.2f} | {b['timing']:.3f} | {a['timing']:.3f} | "
                     f"{a['timing'] / b['timing']:.2f} | {cost(b)} | {cost(a)} |")
    return "\n".join(lines)


def rounds_table(runs: dict[str, dict[str, dict[str, list[float]]]]) -> str:
    """Round by round (Markdown): each round's after/before ratio (both sides' processes of that round,
    run one after the other), per workload and mode, their median, their range and in how many rounds
    the after side was the faster. runs[side][workload][mode] is the list of the rounds' times. On a
    machine whose spells swing, a direction that holds in most rounds says more than one best figure."""
    lines = ["| workload | mode | median ratio | range | rounds after faster |", "|---|---|---|---|---|"]
    for name in runs["before"]:
        for mode in MODES:
            ratios = sorted(a / b for a, b in zip(runs["after"][name][mode], runs["before"][name][mode]))
            k = len(ratios)
            median = ratios[k // 2] if k % 2 else (ratios[k // 2 - 1] + ratios[k // 2]) / 2
            faster = sum(r < 1 for r in ratios)
            lines.append(f"| {name} | {mode} | {median:.2f} | {ratios[0]:.2f}-{ratios[-1]:.2f} | {faster} of {k} |")
    return "\n".join(lines)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("base", nargs="?", help="the other checkout (the 'before' side)")
    p.add_argument("--rounds", type=int, default=5, help="processes of each side, in turns (default 5)")
    p.add_argument("--only", default=None, help="only the workloads whose name contains this")
    p.add_argument("--child", nargs=2, metavar=("TREE", "TRACES_JSON"), help=argparse.SUPPRESS)
    args = p.parse_args(argv)
    if args.child:
        print(json.dumps(child(Path(args.child[0]), json.loads(args.child[1]))))
        return 0
    base = Path(args.base or "").resolve()
    if not args.base or not (base / "archsim" / "machine.py").is_file():
        print(f"bench_ab: error: {args.base!r} is not an archsim checkout (no archsim/machine.py there)",
              file=sys.stderr)
        return 2
    sides = {"before": base, "after": ROOT}
    with tempfile.TemporaryDirectory() as tmp:
        traces = {k: str(v) for k, v in workloads(Path(tmp)).items() if not args.only or args.only in k}
        runs: dict = {side: {} for side in sides}  # runs[side][workload][mode]: each round's seconds
        for r in range(args.rounds):
            for side, tree in sides.items():
                env = {**os.environ, "PYTHONPATH": str(tree)}
                done = subprocess.run([sys.executable, __file__, "--child", str(tree), json.dumps(traces)],
                                      capture_output=True, text=True, env=env, cwd=tree)
                if done.returncode != 0:
                    print(f"bench_ab: error: the {side} side ({tree}) failed:\n{done.stderr}", file=sys.stderr)
                    return 1
                for name, modes in json.loads(done.stdout.splitlines()[-1]).items():
                    for mode, seconds in modes.items():
                        runs[side].setdefault(name, {}).setdefault(mode, []).append(seconds)
            print(f"bench_ab: round {r + 1} of {args.rounds} done", file=sys.stderr, flush=True)
    print(f"Seconds a run, best of {args.rounds} rounds alternated in processes (before: {base}; after: {ROOT}); "
          f"load average {os.getloadavg()[0]:.1f} at the end.\n")
    best = {side: {name: {mode: min(times) for mode, times in modes.items()} for name, modes in by_name.items()}
            for side, by_name in runs.items()}
    print(table(best))
    print(f"\nRound by round (each round's after over before):\n\n{rounds_table(runs)}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
