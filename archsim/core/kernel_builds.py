"""Kernel builds compiled side by side: the list of builds (kernel_builds.json, beside this module)
and the processes that compile them.

Numba compiles a build on one core, and a process compiles one build at a time. A first run on an
empty cache compiles some twenty builds one after another (fig12, textured and lit: about 75 s on
this project's 2-core machine); the builds do not depend on each other, so they can be compiled in
separate processes that share numba's on-disk cache, each build once (jit's build locks).

A build is a kernel (module:name), serial or parallel, and the argument types of each signature it
is called with. The list holds every build warmup's workload makes (archsim.tools.warmup: the run
path on every shipped machine config, textured or not, and the references), with the time each took
to compile, and for each of those steps the builds it makes in the order it first calls them, and
its config's family (family: the config values that choose among the builds).
`python -m archsim.core.kernel_builds --record` remakes it, each step in a process of its own on an
empty cache, after a kernel or its arguments change; tests/core/test_kernel_builds.py checks that
it still lists what the workload makes. Only array, integer, float and boolean arguments are listed
(what the kernels take); an array is C-contiguous, writable or read-only (a kernel called with both
makes two builds: a caller that gets either hands it a read-only view, geometry_engine._rows32).

- compile_builds: every listed build, longest first, over a pool of processes (warmup, the suite).
- start_background: a second process that compiles its share (shares) of the builds of the listed
  step whose config has the run's family (expect; all the builds when none has), then the run's
  share, each unless another process holds it, while this one runs (a command-line run's first
  compile starts it); it stops when this process exits.
"""

from __future__ import annotations

import atexit
import importlib
import json
import os
import subprocess
import sys
import time
from pathlib import Path

LIST = Path(__file__).with_name("kernel_builds.json")


def _encode(ty):
    """A numba argument type as JSON: a scalar by its name, an array as [dtype, ndim], a read-only one
    as [dtype, ndim, "readonly"]."""
    from numba.core import types

    if isinstance(ty, types.Array) and ty.layout == "C":
        return [str(ty.dtype), ty.ndim] if ty.mutable else [str(ty.dtype), ty.ndim, "readonly"]
    if isinstance(ty, (types.Integer, types.Float, types.Boolean)):
        return str(ty)
    raise ValueError(f"a kernel argument of type {ty} cannot be listed (arrays must be C-contiguous)")


def _decode(value):
    import numpy as np
    from numba import from_dtype
    from numba.core import types

    if isinstance(value, list):
        dtype, ndim = value[:2]
        return types.Array(from_dtype(np.dtype(dtype)), int(ndim), "C", readonly=value[2:] == ["readonly"])
    return from_dtype(np.dtype(value))


def made() -> list[dict]:
    """The builds this process has made, as list entries, in the order made (jit.builds)."""
    from archsim.core import jit

    return [{"kernel": f"{k.py.__module__}:{k.py.__qualname__}", "parallel": parallel,
             "seconds": round(jit.compile_seconds(d), 2),
             "signatures": [[_encode(t) for t in sig] for sig in d.signatures]}
            for k, parallel, d in jit.builds() if d.signatures]


def _read(path: Path, key: str) -> list[dict]:
    """One part of the list (none when the list is missing or unreadable: the builds then compile as
    each run needs them)."""
    try:
        return json.loads(path.read_text())[key]
    except (OSError, ValueError, KeyError, TypeError):
        return []


def listed(path: Path = LIST) -> list[dict]:
    """The list's builds."""
    return _read(path, "builds")


def listed_runs(path: Path = LIST) -> list[dict]:
    """The list's runs: for each shipped config's run path (and the references), its config, its
    family and the builds it makes, as indices into listed(), in the order it first calls them."""
    return _read(path, "runs")


def family(cfg) -> str:
    """The config values that choose among the kernel builds: the window transform, the clipping, the
    interpolation, the accumulation arithmetic, multisampling. A first run's background process
    compiles the builds of the listed run of the same family (a hint only: a run compiles whatever
    it needs)."""
    g, r = cfg.geometry, cfg.raster
    return "/".join(str(v) for v in (g.window_transform, g.clipping, r.interpolation, cfg.accum.arithmetic,
                                     r.samples > 1))


_expected: str | None = None  # the family of the run this process is about to make (expect)


def expect(cfg) -> None:
    """Say which machine config this process is about to run, so that its background process (if its
    first compile starts one) compiles that config's builds first."""
    global _expected
    _expected = family(cfg)


def _dispatcher(entry: dict):
    from archsim.core import jit

    module, _, name = entry["kernel"].partition(":")
    k = getattr(importlib.import_module(module), name)
    if not isinstance(k, jit.Kernel):
        raise TypeError(f"{entry['kernel']} is not a kernel")
    return k.jit_parallel if entry["parallel"] else k.jit


def uncached(builds: list[dict]) -> list[dict]:
    """The builds that numba's cache lacks: no index of the build, an index made for other sources
    (numba's own staleness check), or one without a signature of the build. Reads each index (its
    keys start with the argument types); compiles nothing."""
    out = []
    for entry in builds:
        try:
            have = {key[0] for key in _dispatcher(entry)._cache._cache_file._load_index()}
            sigs = {tuple(_decode(t) for t in sig) for sig in entry["signatures"]}
        except Exception:  # not numba's cache as expected, or a listed kernel gone: the pool will say
            have, sigs = set(), {None}
        if not sigs <= have:
            out.append(entry)
    return out


def compile_build(entry: dict, wait: bool = True) -> float | None:
    """Compile (or load from the cache) each signature of one listed build; the seconds it took, or
    None when another process holds the build (it is compiling it) and not `wait`."""
    from archsim.core import jit

    t0 = time.perf_counter()
    d = _dispatcher(entry)
    path = jit.index_path(d)
    if not wait and path is not None and not jit._locks.hold(path, wait=False):
        return None
    try:
        for sig in entry["signatures"]:
            d.compile(tuple(_decode(t) for t in sig))
    finally:
        if path is not None:
            jit._locks.let_go(path)
    return time.perf_counter() - t0


def _pool_worker() -> None:
    """A worker of compile_builds: holds NOTICE back (the parent speaks for the pool)."""
    from archsim.core import jit

    jit._notice.said = True


def pool_size(builds: list[dict], processes: int | None = None) -> int:
    """The processes compile_builds runs: `processes` (one per core by default), at most one a build."""
    return max(1, min(processes or os.cpu_count() or 1, len(builds)))


def compile_builds(builds: list[dict] | None = None, processes: int | None = None, on_done=None) -> int:
    """Compile every build (the list's by default), longest first, over pool_size worker processes:
    each takes the next build when it is done with one, so the builds end within about one build of
    each other; on_done() after each. Returns how many builds were compiled or loaded."""
    from concurrent.futures import ProcessPoolExecutor
    from multiprocessing import get_context

    builds = listed() if builds is None else builds
    if not builds:
        return 0
    order = sorted(builds, key=lambda e: -float(e.get("seconds", 0)))
    # spawn, not fork: a forked child of a process that has started numba's threads can hang
    with ProcessPoolExecutor(pool_size(builds, processes), mp_context=get_context("spawn"),
                             initializer=_pool_worker) as pool:
        for _ in pool.map(compile_build, order):
            if on_done is not None:
                on_done()
    return len(order)


_background: subprocess.Popen | None = None


def start_background() -> None:
    """Start the second process (`python -m archsim.core.kernel_builds --background`) unless there is
    one core only, no list, or one is running; it is ended when this process exits (a build it is
    compiling then is lost, never half-written: numba writes its cache by renaming whole files)."""
    global _background
    if _background is not None or (os.cpu_count() or 1) < 2 or not listed():
        return
    try:
        args = ["--background"] + ([_expected] if _expected is not None else [])
        _background = subprocess.Popen([sys.executable, "-m", "archsim.core.kernel_builds", *args],
                                       stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL,
                                       stderr=subprocess.DEVNULL)
    except OSError:
        return
    atexit.register(_stop_background)


def _stop_background() -> None:
    if _background is not None and _background.poll() is None:
        _background.terminate()
        try:
            _background.wait(5)
        except subprocess.TimeoutExpired:
            _background.kill()


# A background process is ready to compile about this long after it starts (numba's import and first
# set-up, on this project's 2-core machine).
BACKGROUND_START = 2.0


def shares(builds: list[dict], head_start: float = BACKGROUND_START) -> tuple[list[dict], list[dict]]:
    """The builds split in the list's order between a run and its background process: each to the one
    whose share so far is smaller in compile time (the run starting head_start seconds ahead). The
    run needs its builds in about the list's order; the background process, taking the next build of
    its own share, works ahead of the run, where taking the next build not cached would keep it one
    build ahead and the run waiting on it every time."""
    run, background, t_run, t_background = [], [], 0.0, head_start
    for entry in builds:
        seconds = float(entry.get("seconds", 0))
        if t_background < t_run:
            background.append(entry)
            t_background += seconds
        else:
            run.append(entry)
            t_run += seconds
    return run, background


def background_order(family_of_run: str | None) -> list[dict]:
    """The builds the background process goes through, in order: its share of the builds of the
    listed run of that family (shares), then the run's share; all the listed builds when no listed
    run has that family."""
    builds = listed()
    runs = [r for r in listed_runs() if r["family"] == family_of_run]
    if runs:
        builds = [builds[i] for i in runs[0]["builds"]]
    run, background = shares(builds)
    return background + run


def _run_background(family_of_run: str | None) -> None:
    """The second process: each build of background_order unless another process holds it; quietly,
    and with the build locks taken without waiting."""
    from archsim.core import jit

    jit._notice.said = True
    for entry in background_order(family_of_run):
        try:
            compile_build(entry, wait=False)
        except Exception:  # a build that no longer matches its kernel: the run compiles what it needs
            continue


def _record_step(step: str) -> None:
    """One step of _record, in a process of its own on an empty cache (the caller's NUMBA_CACHE_DIR):
    a config's run path, or the references; prints its builds (made) and family as JSON."""
    from archsim.tools.warmup import run_workload

    if step == "references":
        run_workload([], log=lambda line: None)
        fam = None
    else:
        from archsim.core.config import load_config

        run_workload([step], log=lambda line: None, references=False)
        fam = family(load_config(step))
    print(json.dumps({"family": fam, "builds": made()}))


def _record(path: Path, processes: int = 2) -> None:
    """Run each step of warmup's workload (each shipped config's run path, the references) in a
    process of its own on an empty cache, `processes` at a time, and write the list to `path`: every
    build once, in the order the steps first make them, and each step's builds in its own order."""
    import tempfile
    from concurrent.futures import ThreadPoolExecutor

    from archsim.tools.warmup import shipped_configs

    steps = [str(p) for p in shipped_configs()] + ["references"]

    def record(step: str) -> dict:
        with tempfile.TemporaryDirectory(prefix="archsim-record-") as tmp:
            out = subprocess.run([sys.executable, "-m", "archsim.core.kernel_builds", "--record-step", step],
                                 capture_output=True, text=True, env={**os.environ, "NUMBA_CACHE_DIR": tmp})
        if out.returncode != 0:
            raise SystemExit(f"kernel_builds --record: the step {step} failed:\n{out.stderr}")
        print(f"  {step}: recorded", flush=True)
        return json.loads(out.stdout.splitlines()[-1])

    with ThreadPoolExecutor(processes) as pool:
        results = list(pool.map(record, steps))
    builds, where, runs = [], {}, []
    for step, result in zip(steps, results):
        indices = []
        for entry in result["builds"]:
            key = (entry["kernel"], entry["parallel"])
            if key not in where:
                where[key] = len(builds)
                builds.append(entry)
            else:  # made by an earlier step too: every signature once, the longer compile time
                kept = builds[where[key]]
                kept["signatures"] += [sig for sig in entry["signatures"] if sig not in kept["signatures"]]
                kept["seconds"] = max(kept["seconds"], entry["seconds"])
            indices.append(where[key])
        runs.append({"config": Path(step).name, "family": result["family"], "builds": indices})
    tmp_path = path.with_suffix(".json.tmp")  # written whole, then renamed: never half a list
    tmp_path.write_text(json.dumps({
        "about": "the kernel builds of archsim warmup's workload, in the order its steps make them, with each "
                 "one's compile time in seconds on the machine that listed them (the longest of the steps', "
                 f"{processes} steps at a time), and each step's builds (python -m archsim.core.kernel_builds "
                 "--record); archsim/core/kernel_builds.py says how they are used",
        "builds": builds, "runs": runs}, indent=1) + "\n")
    tmp_path.replace(path)
    print(f"{len(builds)} builds of {len(runs)} steps listed in {path}")


if __name__ == "__main__":
    args = sys.argv[1:]
    if args[:1] == ["--background"] and len(args) <= 2:
        _run_background(args[1] if len(args) == 2 else None)
    elif args == ["--record"]:
        _record(LIST)
    elif args[:1] == ["--record-step"] and len(args) == 2:
        _record_step(args[1])
    else:
        sys.exit("usage: python -m archsim.core.kernel_builds --record | --record-step STEP | --background [FAMILY]")
