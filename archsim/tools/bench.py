"""The raster benchmark: python -m archsim.tools.bench [--passes N] [--triangles N] [--repeat N]

Renders a 512x512 scene of about 10,000 small lit Gouraud triangles (a wavy mesh in perspective, two
lights, z-buffered), 64 times with sub-pixel jitter (subpixmap), adding every pass with weight 1 and
returning with scale 1/64 (section 3.3 of the paper), then swaps: the workload of the raster issue. Reports host
seconds per pass and fragments per second of the functional models alone (`archsim run --no-timing`) and with the
timing model, the two in turns in one run after a warm-up of each (numba compiles its kernels once and caches them).
Mesa's software OpenGL renders this kind of workload at about 7-10 ms a pass (llvmpipe) and 30-130 ms
(softpipe) on this class of machine; the side-by-side comparison with Mesa is a separate script.

The start-up benchmark: python -m archsim.tools.bench --startup [--trace T] [--config C] [--repeat N] [--cold]
times `archsim run CONFIG TRACE` as a user does, a new process each time, with numba's cache warm, and splits
its time: the interpreter, the imports (archsim, numpy), numba's import, loading the kernels from numba's
cache, the work, and the output (PNGs, stats). --cold runs it on an empty numba cache (a new folder given
as NUMBA_CACHE_DIR, the project's own cache untouched): the first run's time, compiles included.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from archsim.core.config import load_config
from archsim.machine import Machine
from archsim.core.trace import TraceWriter, read_trace

ROOT = Path(__file__).resolve().parents[2]


def wavy_mesh(triangles: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Vertices, normals and triangle indices of a height field with about `triangles` triangles."""
    n = max(2, int(round(np.sqrt(triangles / 2)))) + 1  # (n-1)^2 quads, 2 triangles each
    u, v = np.meshgrid(np.linspace(-1, 1, n), np.linspace(-1, 1, n))
    h = 0.08 * np.sin(6 * u) * np.cos(5 * v)
    dhdu = 0.08 * 6 * np.cos(6 * u) * np.cos(5 * v)
    dhdv = -0.08 * 5 * np.sin(6 * u) * np.sin(5 * v)
    pos = np.stack([u, v, h], axis=-1).reshape(-1, 3)
    nrm = np.stack([-dhdu, -dhdv, np.ones_like(u)], axis=-1).reshape(-1, 3)
    nrm /= np.linalg.norm(nrm, axis=1, keepdims=True)
    i = np.arange(n - 1)
    a = (i[None, :] + n * i[:, None]).ravel()
    quads = np.stack([a, a + 1, a + n + 1, a + n], axis=1)
    tris = np.concatenate([quads[:, [0, 1, 2]], quads[:, [0, 2, 3]]], axis=1).reshape(-1, 3)
    return pos, nrm, tris.ravel()


def jitter(passes: int, seed: int = 1) -> np.ndarray:
    """Stratified sub-pixel offsets in [-0.5, 0.5)^2, one per pass."""
    k = int(np.ceil(np.sqrt(passes)))
    rng = np.random.default_rng(seed)
    cells = np.array([(i, j) for j in range(k) for i in range(k)][:passes], float)
    return (cells + rng.random((passes, 2))) / k - 0.5


def write_bench_trace(path: Path, passes: int = 64, triangles: int = 10_000, size: int = 512) -> int:
    pos, nrm, idx = wavy_mesh(triangles)
    with TraceWriter(path, (size, size), description=f"bench: {len(idx) // 3} lit Gouraud triangles, "
                     f"{passes} jittered passes accumulated") as w:
        w.cmd("viewport", 0, 0, size, size)
        w.cmd("matrix_mode", "modelview")
        w.cmd("load_identity")
        w.cmd("light", 0, "position", [0.5, 1.0, 1.0, 0.0])
        w.cmd("light", 1, "position", [-1.0, -0.5, 0.5, 1.0])
        w.cmd("light", 1, "diffuse", [0.4, 0.4, 0.8, 1.0])
        w.cmd("material", "front_and_back", "ambient_and_diffuse", [0.8, 0.5, 0.3, 1.0])
        w.cmd("material", "front_and_back", "specular", [0.6, 0.6, 0.6, 1.0])
        w.cmd("material", "front_and_back", "shininess", [20.0])
        for cap in ("lighting", "light0", "light1", "depth_test"):
            w.cmd("enable", cap)
        w.cmd("shade_model", "smooth")
        w.cmd("translate", 0.0, 0.0, -3.0)
        w.cmd("rotate", -50.0, 1.0, 0.0, 0.0)
        w.cmd("rotate", 20.0, 0.0, 0.0, 1.0)
        jittered_passes(w, passes, lambda: w.cmd("draw_elements", "triangles", idx, {"vertex": pos, "normal": nrm}))
    return len(idx) // 3


def jittered_passes(w: TraceWriter, passes: int, draw) -> None:
    """The accumulated passes of section 3.3: each pass the scene (draw() writes it) drawn with the
    pass's sub-pixel jitter (subpixmap) and added with weight 1, then returned with 1/passes and swapped."""
    w.cmd("clear_accum", 0.0, 0.0, 0.0, 0.0)
    w.cmd("clear", ["accum"])
    for dx, dy in jitter(passes):
        w.cmd("matrix_mode", "projection")
        w.cmd("subpixmap", -0.55, 0.55, -0.55, 0.55, 1.0, 10.0, float(dx), float(dy))
        w.cmd("matrix_mode", "modelview")
        w.cmd("clear", ["color", "depth"])
        draw()
        w.cmd("accum", "accumulate", 1.0)  # section 3.3: add with weight 1, return with 1/n
    w.cmd("accum", "return", 1.0 / passes)
    w.cmd("swap")


def write_small_draws_trace(path: Path, passes: int = 4, draws: int = 2000, size: int = 256,
                            fragment_states: bool = False) -> int:
    """The many-small-draws workload: what imported OpenGL programs look like (traces/captured/lighting.jsonl's
    pattern): objects of 8 lit triangle strips of 4 triangles each (draw_elements, 6 vertices), each object
    placed with push_matrix, translate, pop_matrix, `draws` draw calls a pass over a size x size window,
    z-buffered, `passes` jittered passes accumulated. fragment_states: each draw call after a depth_func
    command, less and lequal in turn (a program that sets its per-fragment state at every draw call;
    the two give the same image but where two fragments' z tie). Returns the draw calls per pass."""
    rng = np.random.default_rng(7)
    strips = 8
    objects = max(1, draws // strips)
    idx = np.arange(6, dtype=np.int64)
    # one object: 8 strips of 2 quads each, a bumpy patch of about 25x25 pixels, each strip its own arrays
    shapes = []
    for k in range(strips):
        u = np.array([0, 0, 1, 1, 2, 2], float) / 2 - 0.5
        v = (k + np.array([0, 1, 0, 1, 0, 1], float)) / strips - 0.5
        h = 0.05 * np.sin(3 * u + 2 * v)
        pos = np.stack([0.2 * u, 0.2 * v, 0.04 * h], axis=1)
        nrm = np.stack([-0.15 * np.cos(3 * u + 2 * v), -0.1 * np.cos(3 * u + 2 * v), np.ones_like(u)], axis=1)
        nrm /= np.linalg.norm(nrm, axis=1, keepdims=True)
        shapes.append((pos, nrm))
    places = np.column_stack([rng.uniform(-0.95, 0.95, (objects, 2)), rng.uniform(-0.5, 0.5, objects)])
    between = ", each after a depth_func command" if fragment_states else ""
    with TraceWriter(path, (size, size), description=f"many small draws: {objects * strips} draw calls of 4 lit "
                     f"triangles a pass{between}, {passes} jittered passes accumulated") as w:
        w.cmd("viewport", 0, 0, size, size)
        w.cmd("matrix_mode", "modelview")
        w.cmd("load_identity")
        w.cmd("light", 0, "position", [0.4, 0.7, 1.0, 0.0])
        w.cmd("material", "front_and_back", "ambient_and_diffuse", [0.3, 0.6, 0.8, 1.0])
        for cap in ("lighting", "light0", "depth_test"):
            w.cmd("enable", cap)
        w.cmd("translate", 0.0, 0.0, -2.0)

        def draw():
            for x, y, z in places:
                w.cmd("push_matrix")
                w.cmd("translate", float(x), float(y), float(z))
                for k, (pos, nrm) in enumerate(shapes):
                    if fragment_states:
                        w.cmd("depth_func", ("less", "lequal")[k % 2])
                    w.cmd("draw_elements", "triangle_strip", idx, {"vertex": pos, "normal": nrm})
                w.cmd("pop_matrix")

        jittered_passes(w, passes, draw)
    return objects * strips


def run_once(trace, config, timing: bool = True) -> tuple[float, dict]:
    machine = Machine(config, trace, timing=timing)
    t0 = time.perf_counter()
    stats = machine.run(lambda i, rgba: None)
    return time.perf_counter() - t0, stats.totals()


# Run in a new process by startup(): `archsim run` (archsim.tools.cli.main) with clocks around its parts. Kernel
# loading is the time numba spends loading the kernels from its cache (each build's load_overload), output the
# time writing files; the work is the rest of the run.
_STARTUP_DRIVER = r"""
import json, sys, time
t0 = time.perf_counter()
from archsim.tools import cli, run as run_mod
from archsim.core import outputs
t_imports = time.perf_counter()
import numba.core.dispatcher
t_numba = time.perf_counter()
spent = {"load": 0.0, "output": 0.0}
def clocked(fn, key):
    def wrapped(*a, **k):
        t = time.perf_counter()
        try:
            return fn(*a, **k)
        finally:
            spent[key] += time.perf_counter() - t
    return wrapped
from archsim.core import jit
jit.compile_in_background(True)  # as the archsim command does (cli.entry)
light = jit._light_cache_class()  # the cache archsim's kernels load from (numba's own if None)
cache = light if light is not None else __import__("numba.core.caching").core.caching.FunctionCache
cache.load_overload = clocked(cache.load_overload, "load")
run_mod.write_png = clocked(outputs.write_png, "output")
run_mod.write_text = clocked(outputs.write_text, "output")
status = cli.main(sys.argv[1:])
t_end = time.perf_counter()
print(json.dumps({"status": status, "imports": t_imports - t0, "numba": t_numba - t_imports, "load": spent["load"],
                  "output": spent["output"], "work": t_end - t_numba - spent["load"] - spent["output"],
                  "in_process": t_end - t0, "compiled": jit.compiled(), "compile_seconds": jit.compile_seconds()}))
"""


def _python(code_or_args: list[str], env=None) -> tuple[float, str]:
    t = time.perf_counter()
    done = subprocess.run([sys.executable, *code_or_args], capture_output=True, text=True, env=env, cwd=ROOT)
    wall = time.perf_counter() - t
    if done.returncode != 0:
        raise SystemExit(f"bench: {' '.join(code_or_args[:3])} failed:\n{done.stderr}")
    return wall, done.stdout


def _bytecode() -> str:
    """Whether the runs' imports read archsim's modules as bytecode or compile their sources."""
    import importlib.util

    src = ROOT / "archsim" / "machine.py"
    pyc = Path(importlib.util.cache_from_source(str(src)))
    if pyc.exists() and pyc.stat().st_mtime >= src.stat().st_mtime:
        return "archsim's modules byte-compiled"
    why = " (PYTHONDONTWRITEBYTECODE is set; `archsim warmup` byte-compiles them)" if sys.dont_write_bytecode else ""
    return f"archsim's modules not byte-compiled: every import compiles its source{why}"


def startup(config: str, trace: str, repeat: int, cold: bool) -> None:
    """Time `archsim run CONFIG TRACE` in new processes; print the split (module docstring)."""
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(filter(None, [str(ROOT), os.environ.get("PYTHONPATH")]))}
    with tempfile.TemporaryDirectory() as tmp:
        run_args = ["run", config, trace, "-o", str(Path(tmp) / "out")]
        if cold:
            walls, splits = [], []
            for i in range(repeat):
                cold_env = {**env, "NUMBA_CACHE_DIR": str(Path(tmp) / f"numba-cache-{i}")}
                wall, out = _python(["-c", _STARTUP_DRIVER, *run_args], cold_env)
                walls.append(wall)
                splits.append(json.loads(out.strip().splitlines()[-1]))
            print(f"archsim bench --startup --cold: archsim run {config} {trace}, an empty numba cache each time")
            for wall, split in zip(walls, splits):
                print(f"  {wall:7.1f} s wall, {split['compiled']} kernel builds compiled in "
                      f"{split['compile_seconds']:.1f} s by the run (the others by its background process)")
            return
        _python(["-m", "archsim", *run_args], env)  # warm numba's cache (compiles what is missing)
        rows: dict[str, list[float]] = {}
        for _ in range(repeat):  # the bare interpreter, the command as a user runs it and the split, in turns
            rows.setdefault("interpreter (python -c pass)", []).append(_python(["-c", "pass"], env)[0])
            rows.setdefault("archsim run, wall", []).append(_python(["-m", "archsim", *run_args], env)[0])
            wall, out = _python(["-c", _STARTUP_DRIVER, *run_args], env)
            split = json.loads(out.strip().splitlines()[-1])
            split["rest"] = wall - split["in_process"] - rows["interpreter (python -c pass)"][-1]
            for key, name in (("imports", "imports (archsim, numpy)"), ("numba", "numba's import"),
                              ("load", "kernels loaded from the cache"), ("work", "work"),
                              ("output", "output (PNGs, stats)"), ("rest", "the rest (exit, site, ...)")):
                rows.setdefault(name, []).append(split[key])
    print(f"archsim bench --startup: archsim run {config} {trace}, numba's cache warm, {repeat} runs of each "
          f"(median, min-max); {_bytecode()}; {os.cpu_count()} CPUs, load average {os.getloadavg()[0]:.1f}")
    for name, values in rows.items():
        print(f"  {name:<32} {statistics.median(values):6.3f} s  ({min(values):.3f}-{max(values):.3f})")


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="python -m archsim.tools.bench", description=__doc__.split("\n\n")[0])
    p.add_argument("--startup", action="store_true", help="the start-up benchmark instead (module docstring)")
    p.add_argument("--trace", default="traces/fig2-point-sampled.jsonl", help="--startup: the trace (default: fig2)")
    p.add_argument("--cold", action="store_true", help="--startup: on an empty numba cache (compiles included)")
    p.add_argument("--passes", type=int, default=64, help="accumulation passes (default 64)")
    p.add_argument("--triangles", type=int, default=10_000, help="triangles in the scene (default 10000)")
    p.add_argument("--repeat", type=int, default=3, help="timed runs after the warm-up; the best is reported")
    p.add_argument("--config", default=str(ROOT / "configs" / "vgx.toml"), help="machine config")
    args = p.parse_args(argv)
    if args.startup:
        startup(args.config, args.trace, args.repeat, args.cold)
        return 0
    config = load_config(args.config)
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "bench.jsonl"
        ntri = write_bench_trace(path, args.passes, args.triangles)
        trace = read_trace(path)
        for timing in (False, True):
            run_once(trace, config, timing)  # warm-up: numba compiles (or loads its cache)
        times = {False: [], True: []}
        for _ in range(args.repeat):  # the two modes in turns, so that a slow spell hits both
            for timing in (False, True):
                seconds, totals = run_once(trace, config, timing)
                times[timing].append(seconds)
    best = {k: min(v) for k, v in times.items()}
    frags = sum(v for k, v in totals.items() if k.startswith("image_engine[") and k.endswith(".fragments"))
    print(f"archsim bench: {ntri} triangles, {args.passes} passes, 512x512, config {args.config}")
    for timing, name in ((False, "functional"), (True, "with timing")):
        print(f"  {name:<12} {best[timing]:.3f} s best of {args.repeat} "
              f"({', '.join(f'{t:.3f}' for t in times[timing])}), {1000 * best[timing] / args.passes:.2f} ms per pass, "
              f"{frags / best[timing] / 1e6:.2f} M fragments/s")
    print(f"  fragments    {frags} ({frags // args.passes} per pass); the timing model costs "
          f"{best[True] / best[False]:.2f}x the functional models' time")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
