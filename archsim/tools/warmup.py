"""`archsim warmup`: compile archsim's numba kernels ahead of time, so that no later run waits for them.

Numba compiles a kernel the first time it is called with a new signature and keeps the machine code
in __pycache__ beside the source (cache=True); every later process loads it in milliseconds. A first
run on an empty cache compiles what that run needs (the fragment path's builds are the bulk of it).
Warmup compiles every build the runs, sweeps and reports use. First the builds listed in
archsim/core/kernel_builds.json, side by side, one process per core (kernel_builds.compile_builds);
then, in this process, a small workload made for it, which loads them and compiles any the list
lacks: the run path on each machine config (the project's configs/, the multisample
reality-engine.toml among them, when they are there, else the built-in defaults), on a large window
and a small one (the parallel and serial builds), and the ground truth of the antialias scenes (box
and Gaussian filters, exact and sampled). That workload is also what lists the builds
(`python -m archsim.core.kernel_builds --record`). A second warmup finds everything cached and takes
seconds. It byte-compiles archsim's modules too (byte_compile), for environments that tell Python
not to write bytecode.
"""

from __future__ import annotations

import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[2]
CONFIGS = ("vgx.toml", "vgx-base.toml", "gl-mesa.toml", "reality-engine.toml")


def _write_trace(path: Path, size: int, mesh: int, convolve: bool, texture: bool = True) -> None:
    """A frame of a lit, z-buffered mesh (mesh triangles, some clipped by the near plane), a large
    flat triangle and a small one (and the small one again with the stencil test), accumulated,
    loaded, added to, scaled, convolved (if `convolve`: the fixed arithmetic has it, Mesa's has not)
    and returned; and (if `texture`: not with a multisample framebuffer) the mesh again,
    environment-mapped with a mipmapped texture."""
    from archsim.core.trace import TraceWriter
    from archsim.tools.bench import wavy_mesh

    pos, nrm, idx = wavy_mesh(mesh)
    big = np.array([[-1.0, -1.0, 0.0], [1.0, -1.0, 0.0], [0.0, 1.0, 0.0]], np.float32)
    small = np.array([[0.0, 0.0, 0.0], [0.02, 0.0, 0.0], [0.0, 0.02, 0.0]], np.float32)
    with TraceWriter(path, (size, size), description="archsim warmup") as w:
        w.cmd("viewport", 0, 0, size, size)
        w.cmd("clear_accum", 0.0, 0.0, 0.0, 0.0)
        w.cmd("clear", ["color", "depth", "accum"])
        w.cmd("enable", "depth_test")
        w.cmd("draw_arrays", "triangles", {"vertex": big})
        w.cmd("draw_arrays", "triangles", {"vertex": small})
        w.cmd("enable", "stencil_test")  # (the stencil test's builds: the shadow scenes, Figures 10 and 11)
        w.cmd("stencil_func", "always", 1, 255)
        w.cmd("stencil_op", "keep", "keep", "replace")
        w.cmd("draw_arrays", "triangles", {"vertex": small})
        w.cmd("disable", "stencil_test")
        w.cmd("accum", "accumulate", 0.5)
        w.cmd("matrix_mode", "projection")
        w.cmd("frustum", -0.6, 0.6, -0.6, 0.6, 1.0, 10.0)
        w.cmd("matrix_mode", "modelview")
        w.cmd("light", 0, "position", [0.5, 1.0, 1.0, 0.0])
        for cap in ("lighting", "light0"):
            w.cmd("enable", cap)
        w.cmd("shade_model", "smooth")
        w.cmd("translate", 0.0, 0.0, -1.5)
        w.cmd("rotate", -60.0, 1.0, 0.0, 0.0)
        w.cmd("clear", ["color", "depth"])
        w.cmd("draw_elements", "triangles", idx, {"vertex": pos, "normal": nrm})
        w.cmd("accum", "accumulate", 0.5)
        w.cmd("accum", "add", 0.1)
        w.cmd("accum", "mult", 0.9)
        if convolve:
            w.cmd("accum_convolve", [0.0, 0.125, 0.0, 0.125, 0.5, 0.125, 0.0, 0.125, 0.0])
        w.cmd("accum", "load", 1.0)
        w.cmd("accum", "return", 1.0)
        if texture:  # the texture path's kernels: coordinates, level of detail, sampling, environment
            w.cmd("tex_image_2d", 0, "rgba8", (np.indices((16, 16, 4)).sum(axis=0) * 37 % 256).astype(np.uint8))
            w.cmd("generate_mipmap")
            w.cmd("tex_parameter", "min_filter", "linear_mipmap_linear")
            for c in ("s", "t"):
                w.cmd("tex_gen", c, "sphere_map")
                w.cmd("enable", f"texture_gen_{c}")
            w.cmd("enable", "texture_2d")
            w.cmd("draw_elements", "triangles", idx, {"vertex": pos, "normal": nrm})
        w.cmd("swap")


def byte_compile() -> bool:
    """Write the bytecode of archsim's modules beside them (compileall), so that no later run compiles
    a module's source on import: 0.35 s of an 8-triangle run's start here. Python writes it on first
    import anyway, unless PYTHONDONTWRITEBYTECODE is set (then it still reads what is there). False
    when the package's folder is not writable (a system install, compiled by pip already)."""
    import compileall

    try:
        return bool(compileall.compile_dir(str(Path(__file__).resolve().parents[1]), quiet=2))
    except OSError:
        return False


def warmup(configs: list[str] | None = None, log=print, processes: int | None = None) -> int:
    """Compile (or load) every kernel build: first the listed builds side by side, one process per
    core (kernel_builds.compile_builds), then the workload in this process, which loads them and
    compiles what the list lacks (a config of the user's may need a build no shipped config does).
    Logs one line per step; returns the builds this process compiled."""
    from archsim.core import kernel_builds

    if byte_compile():
        log("archsim warmup: archsim's modules byte-compiled (a run's imports read them, never the sources)")
    builds = kernel_builds.uncached(kernel_builds.listed())  # a second warmup: none
    if builds:
        log(f"archsim warmup: compiling {len(builds)} kernel builds, "
            f"{kernel_builds.pool_size(builds, processes)} at a time")
        t0 = time.perf_counter()
        kernel_builds.compile_builds(builds, processes, _progress(len(builds)))
        log(f"archsim warmup: the kernel builds ready ({time.perf_counter() - t0:.0f} s)")
    return run_workload(configs, log)


def _progress(total: int):
    """A callback per build done: a bar on a terminal (tqdm), nothing elsewhere."""
    import sys

    if not sys.stderr.isatty():
        return None
    from tqdm import tqdm

    bar = tqdm(total=total, desc="  kernel builds", unit="build", leave=False, file=sys.stderr)

    def done() -> None:
        bar.update()
        if bar.n == total:
            bar.close()

    return done


def shipped_configs() -> list[Path]:
    """The project's machine configs that warmup runs (CONFIGS, those present)."""
    return [ROOT / "configs" / name for name in CONFIGS if (ROOT / "configs" / name).exists()]


def run_workload(configs: list[str] | None = None, log=print, references: bool = True) -> int:
    """Run warmup's workload in this process, which makes every build a run, sweep or report uses
    (compiled, or loaded from the cache): the run path on each config (shipped_configs by default;
    [] for none), then the references unless not `references`; log one line per step; return the
    builds numba compiled."""
    from archsim.analysis.reference import reference_of
    from archsim.core import jit
    from archsim.core.config import build_config, load_config
    from archsim.core.trace import read_trace
    from archsim.machine import Machine

    if configs is None:
        machines = [(str(p), load_config(p)) for p in shipped_configs()] or [("the built-in defaults",
                                                                               build_config({}))]
    else:
        machines = [(c, load_config(c)) for c in configs]
    before, t0 = jit.compiled(), time.perf_counter()
    with tempfile.TemporaryDirectory() as tmp:
        traces = {}
        for convolve, texture in ((True, True), (False, True), (False, False)):
            for size, mesh in ((256, 3000), (16, 8)):  # parallel builds on the large window, serial on the small
                path = Path(tmp) / f"warmup-{size}-{convolve}-{texture}.jsonl"
                _write_trace(path, size, mesh, convolve, texture)
                traces.setdefault((convolve, texture), []).append(read_trace(path))
        for name, cfg in machines:
            # accum_convolve: the fixed arithmetic has it, Mesa's has not, a multisample framebuffer not yet;
            # texturing: not with a multisample framebuffer yet
            point = cfg.raster.samples == 1
            for trace in traces[(cfg.accum.arithmetic == "fixed" and point, point)]:
                Machine(cfg, trace).run(lambda index, rgba: None)
            log(f"archsim warmup: {name}: the run path ready ({time.perf_counter() - t0:.0f} s)")
    if references:
        for scene in ("checkerboard", "polygons"):  # exact and sampled ground truth
            for filter in ("box", "gaussian"):
                reference_of("antialias", {"scene": scene, "size": 8, "filter": filter})
        from archsim.analysis import integrals  # the other techniques' integrals: one kernel

        integrals.sampled(integrals.setup_of("all-at-once", {"size": 8}), 8, 1)
    compiled = jit.compiled() - before
    log(f"archsim warmup: the references ready; {compiled} kernel builds compiled "
        f"({jit.compile_seconds():.0f} s of compiling), the rest were cached ({time.perf_counter() - t0:.0f} s)")
    return compiled
