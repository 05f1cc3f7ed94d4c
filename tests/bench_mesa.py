"""archsim beside Mesa's llvmpipe and softpipe, on the same traces, in one run:

    .venv/bin/python tests/bench_mesa.py [--rounds 3] [-o reports/mesa-speed.md]

Workloads: the raster issue's benchmark (archsim.tools.bench: about 10,000 lit Gouraud z-buffered triangles,
64 jittered passes accumulated, 512x512), the shipped lit-mesh trace, the paper's Figure 11 scene
(traces/fig11-all-at-once-66.jsonl: motion, depth of field, soft shadows with stencil, 66 passes) and many
small draws (archsim.tools.bench.write_small_draws_trace: 2,000 draw calls of 4 lit triangles a pass, placed
with push/translate/pop as imported programs do, 4 passes, 256x256), and the same with a depth_func command
before each draw call (a program that sets its per-fragment state at every call). The engines run in turns
(archsim, llvmpipe, softpipe, archsim, ...) so that a slow spell of the machine hits all of them; each
figure is the best of the rounds, after one warm-up run of each (numba compiles or loads its cache,
Mesa JIT-compiles its shaders). archsim's time is Machine.run (the trace already read); Mesa's is the
execution of the trace's OpenGL calls in the OSMesa worker, read-backs included (tests/mesa_oracle.py).
Both draw the same images to within the differences the oracle tests bound. Needs libosmesa6 and
PyOpenGL.

Startup (after the timed rounds, once per workload and engine): for archsim, the wall time of
`archsim run --no-timing CONFIG TRACE` in a new process with numba's cache warm (interpreter, imports,
kernel loading, reading the trace, the PNGs and stats) less its best in-process time; for Mesa, a new
OSMesa worker's first run of the trace (process, PyOpenGL, context, transfer of the calls) less its time.

The measured times are stored beside the report (reports/mesa-speed.json); the report, with its opening
table of headline findings computed from them, can be rewritten from that file without timing anything
again: `tests/bench_mesa.py --from-results`.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(Path(__file__).resolve().parent))

import mesa_oracle as mo  # noqa: E402
from bench_ab import workloads as workload_traces  # noqa: E402
import numba  # noqa: E402
import numpy as np  # noqa: E402

from archsim.core.config import load_config  # noqa: E402
from archsim.machine import Machine  # noqa: E402
from archsim.core.outputs import write_text  # noqa: E402
from archsim.core.trace import read_trace  # noqa: E402

# archsim: the functional models (images and work records: what Mesa computes); archsim+timing: the
# same with the cycle-level timing model as well (what archsim is for; Mesa has nothing like it)
ENGINES = ("archsim", "archsim+timing", "llvmpipe", "softpipe")


def time_archsim(trace, config, timing: bool) -> float:
    machine = Machine(config, trace, timing=timing)
    start = time.perf_counter()
    machine.run(lambda i, rgba: None)
    return time.perf_counter() - start


def draw_calls(trace) -> int:
    return sum(cmd.name in ("draw_arrays", "draw_elements", "end") for cmd in trace.commands)


def startup_archsim(trace, best: float) -> float:
    """A new process's `archsim run --no-timing` of the trace, wall, less the best in-process time."""
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(filter(None, [str(ROOT), os.environ.get("PYTHONPATH")]))}
    with tempfile.TemporaryDirectory() as tmp:
        start = time.perf_counter()
        subprocess.run([sys.executable, "-m", "archsim", "run", str(ROOT / "configs" / "vgx.toml"), str(trace.path),
                        "-o", tmp, "--no-timing"], check=True, capture_output=True, env=env, cwd=ROOT)
        return time.perf_counter() - start - best


def startup_mesa(trace, driver: str) -> float:
    """A new OSMesa worker's first run of the trace, wall, less the run's own time."""
    calls = mo.translate(trace)
    start = time.perf_counter()
    worker = mo._Worker(driver)
    try:
        seconds = worker.request(("run", tuple(trace.window), str(trace.path), calls, False))[2]
    finally:
        worker.close()
    return time.perf_counter() - start - seconds


def machine_line() -> str:
    cpu = next((line.split(":", 1)[1].strip() for line in open("/proc/cpuinfo") if line.startswith("model name")),
               platform.processor())
    return (f"{cpu}, {os.cpu_count()} cores, {platform.system()} {platform.release()}; Python "
            f"{platform.python_version()}, numpy {np.__version__}, numba {numba.__version__}")


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--rounds", type=int, default=3, help="timed runs of each engine, in turns (default 3)")
    p.add_argument("-o", "--out", default=str(ROOT / "reports" / "mesa-speed.md"), help="the report (Markdown)")
    p.add_argument("--only", default=None, help="only the workloads whose title contains this")
    p.add_argument("--no-startup", action="store_true", help="skip the startup column")
    p.add_argument("--from-results", action="store_true",
                   help="rewrite OUT from OUT's .json (the measured results a run stores beside it), timing nothing")
    args = p.parse_args(argv)
    if args.from_results:
        text = markdown(json.loads(Path(args.out).with_suffix(".json").read_text()))
        write_text(Path(args.out), text)
        print(text)
        return 0
    for driver in ("llvmpipe", "softpipe"):
        ok, why = mo.mesa_available(driver)
        if not ok:
            print(f"bench_mesa: error: Mesa {driver} is not available: {why}", file=sys.stderr)
            return 2
    config = load_config(ROOT / "configs" / "vgx.toml")
    with tempfile.TemporaryDirectory() as tmp:
        paths = workload_traces(Path(tmp))  # (the traces bench_ab compares checkouts on: one definition)
        workloads = [("10,000 lit triangles, 64 passes, 512x512 (archsim.tools.bench)", read_trace(paths["bench"]), 64),
                     ("lit-mesh (traces/lit-mesh.jsonl), 16 passes, 256x256", read_trace(paths["lit-mesh"]), 16),
                     ("Figure 11 (traces/fig11-all-at-once-66.jsonl), 66 passes, 256x256",
                      read_trace(paths["Figure 11"]), 66),
                     ("many small draws: 2,000 draw calls of 4 lit triangles, 4 passes, 256x256 "
                      "(archsim.tools.bench.write_small_draws_trace)", read_trace(paths["many small draws"]), 4),
                     ("many small draws, each after a depth_func command (write_small_draws_trace, "
                      "fragment_states)", read_trace(paths["many small draws, a state each"]), 4)]
        workloads = [w for w in workloads if not args.only or args.only in w[0]]
        rows = []
        load_before = os.getloadavg()[0]
        for title, trace, passes in workloads:
            runs = {e: [] for e in ENGINES}
            for r in range(args.rounds + 1):  # round 0 warms up
                for engine in ENGINES:
                    if engine.startswith("archsim"):
                        seconds = time_archsim(trace, config, timing=engine == "archsim+timing")
                    else:
                        seconds = mo.time_with_mesa(trace, engine)[1]
                    if r:
                        runs[engine].append(seconds)
                print(f"{title}: round {r} done", file=sys.stderr)
            best = {e: min(t) for e, t in runs.items()}
            startup = {}
            if not args.no_startup:
                startup = {e: (startup_archsim(trace, best[e]) if e == "archsim" else
                               startup_mesa(trace, e) if not e.startswith("archsim") else None) for e in ENGINES}
            rows.append({"workload": title, "passes": passes, "draw_calls": draw_calls(trace), "best": best,
                         "runs": runs, "startup": startup})
    info = mo.mesa_info("llvmpipe")
    results = {"date": time.strftime("%Y-%m-%d"), "rounds": args.rounds, "machine": machine_line(),
               "mesa": f"{info['GL_VERSION']} ({info['GL_RENDERER']})", "load_before": load_before,
               "load_after": os.getloadavg()[0], "rows": rows}
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    write_text(out.with_suffix(".json"), json.dumps(results, indent=1) + "\n")
    text = markdown(results)
    write_text(out, text)
    print(text)
    return 0


def headline(rows: list[dict]) -> list[list[str]]:
    """The report's opening table, from the measured rows: archsim's time against llvmpipe's and softpipe's
    on each workload, and what the timing model adds."""
    short = lambda r: r["workload"].split(" (")[0].split(":")[0]  # noqa: E731
    out = []
    for r in rows:
        best = r["best"]
        out.append([f"archsim on {short(r)}", f"takes {best['archsim'] / best['llvmpipe']:.1f}x llvmpipe's time, "
                    f"{best['archsim'] / best['softpipe']:.2f}x softpipe's ({1000 * best['archsim'] / r['passes']:.1f} ms "
                    f"a pass against {1000 * best['llvmpipe'] / r['passes']:.1f} and {1000 * best['softpipe'] / r['passes']:.1f})"])
    if rows:
        faster = [short(r) for r in rows if r["best"]["archsim"] < r["best"]["softpipe"]]
        out.append(["faster than softpipe on", f"{len(faster)} of {len(rows)} workloads" + (f": {', '.join(faster)}" if faster else "")])
        cost = sorted((r["best"]["archsim+timing"] / r["best"]["archsim"] - 1, short(r)) for r in rows)
        out.append(["the timing model's cost", f"{100 * cost[0][0]:.0f}% ({cost[0][1]}) to {100 * cost[-1][0]:.0f}% "
                    f"({cost[-1][1]}) over the functional models' time"])
    return out


def markdown(results: dict) -> str:
    """The report, from the measured results (what main writes to OUT.json; --from-results reads it)."""
    from archsim.analysis.report import headline_markdown

    rows = results["rows"]
    lines = ["# archsim beside Mesa: host time on the same traces", "",
             f"Made by `.venv/bin/python tests/bench_mesa.py --rounds {results['rounds']}` on {results['date']}.", "",
             f"Machine: {results['machine']}. Mesa: {results['mesa']}, and softpipe. "
             f"archsim config: configs/vgx.toml. Load average (1 minute) {results['load_before']:.1f} when the runs "
             f"began and {results['load_after']:.1f} when they ended: the machine may be shared, and a busy one slows "
             f"the engines that run on threads (archsim's fragment path and parallel kernels, llvmpipe) the most.", "",
             *headline_markdown(headline(rows)),
             "## Every engine on every workload", "",
             "Best of the timed rounds (engines in turns, after a warm-up run of each); per pass is the time "
             "divided by the trace's accumulation passes; the ratio is the engine's time over archsim's. "
             "archsim is the functional models alone (`archsim run --no-timing`: the images and work records, "
             "what Mesa computes); archsim+timing adds the cycle-level timing model.", "",
             "Per draw call is the time divided by the trace's draw calls (everything else of the pass "
             "included). Startup: see below the table.", "",
             "| workload | engine | seconds | per pass (ms) | vs llvmpipe | vs archsim | per draw call (us) | "
             "startup (s) | all rounds (s) |",
             "|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        best, passes, draws = r["best"], r["passes"], r["draw_calls"]
        for engine in ENGINES:
            up = r["startup"].get(engine)
            lines.append(f"| {r['workload']} | {engine} | {best[engine]:.3f} | {1000 * best[engine] / passes:.2f} | "
                         f"{best[engine] / best['llvmpipe']:.2f} | {best[engine] / best['archsim']:.2f} | "
                         f"{1e6 * best[engine] / draws:.1f} | {'' if up is None else f'{up:.2f}'} | "
                         f"{', '.join(f'{t:.3f}' for t in r['runs'][engine])} |")
    lines += ["", "The timing model's cost over the functional models' time: "
              + "; ".join(f"{r['workload'].split(' (')[0]} {100 * (r['best']['archsim+timing'] / r['best']['archsim'] - 1):.0f}%"
                          for r in rows) + ".", "",
              "Startup: for archsim, the wall time of `archsim run --no-timing configs/vgx.toml TRACE` in a new "
              "process with numba's cache warm (interpreter, imports, kernel loading, reading the trace, PNGs and "
              "stats), less its best in-process time; for Mesa, a new OSMesa worker's first run of the trace "
              "(process, PyOpenGL, context, the calls' transfer), less the run's own time.", ""]
    return "\n".join(lines)


if __name__ == "__main__":
    raise SystemExit(main())
