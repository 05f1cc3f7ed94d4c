"""The raster benchmark: python -m archsim.tools.bench [--passes N] [--triangles N] [--repeat N]

Renders a 512x512 scene of about 10,000 small lit Gouraud triangles (a wavy mesh in perspective, two
lights, z-buffered), 64 times with sub-pixel jitter (subpixmap), adding every pass with weight 1 and
returning with scale 1/64 (section 3.3 of the paper), then swaps: the workload of the raster issue. Reports host
seconds per pass and fragments per second of the functional models alone (`archsim run --no-timing`) and with the
timing model, the two in turns in one run after a warm-up of each (numba compiles its kernels once and caches them).
Mesa's software OpenGL renders this kind of workload at about 7-10 ms a pass (llvmpipe) and 30-130 ms
(softpipe) on this class of machine; the side-by-side comparison with Mesa is a separate script.
"""

from __future__ import annotations

import argparse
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
        w.cmd("clear_accum", 0.0, 0.0, 0.0, 0.0)
        w.cmd("clear", ["accum"])
        for dx, dy in jitter(passes):
            w.cmd("matrix_mode", "projection")
            w.cmd("subpixmap", -0.55, 0.55, -0.55, 0.55, 1.0, 10.0, float(dx), float(dy))
            w.cmd("matrix_mode", "modelview")
            w.cmd("clear", ["color", "depth"])
            w.cmd("draw_elements", "triangles", idx, {"vertex": pos, "normal": nrm})
            w.cmd("accum", "accumulate", 1.0)  # section 3.3: add with weight 1, return with 1/n
        w.cmd("accum", "return", 1.0 / passes)
        w.cmd("swap")
    return len(idx) // 3


def run_once(trace, config, timing: bool = True) -> tuple[float, dict]:
    machine = Machine(config, trace, timing=timing)
    t0 = time.perf_counter()
    stats = machine.run(lambda i, rgba: None)
    return time.perf_counter() - t0, stats.totals()


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="python -m archsim.tools.bench", description=__doc__.split("\n\n")[0])
    p.add_argument("--passes", type=int, default=64, help="accumulation passes (default 64)")
    p.add_argument("--triangles", type=int, default=10_000, help="triangles in the scene (default 10000)")
    p.add_argument("--repeat", type=int, default=3, help="timed runs after the warm-up; the best is reported")
    p.add_argument("--config", default=str(ROOT / "configs" / "vgx.toml"), help="machine config")
    args = p.parse_args(argv)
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
