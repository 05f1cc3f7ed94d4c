"""Kernel builds compiled side by side: the list of builds (kernel_builds.json, beside this module)
and the processes that compile them.

Numba compiles a build on one core, and a process compiles one build at a time. A first run on an
empty cache compiles some twenty builds one after another (fig12, textured and lit: about 75 s on
this project's 2-core machine); the builds do not depend on each other, so they can be compiled in
separate processes that share numba's on-disk cache, each build once (jit's build locks).

A build is a kernel (module:name), serial or parallel, and the argument types of each signature it
is called with. The list holds every build warmup's workload makes (archsim.tools.warmup: every
machine config, textured or not, and the references), in the order that workload first calls them,
with the time each took to compile; `python -m archsim.core.kernel_builds --record` remakes it on an
empty cache after a kernel or its arguments change, and tests/core/test_kernel_builds.py checks
that it still lists what the workload makes. Only array, integer, float and boolean arguments are
listed (what the kernels take); an array is C-contiguous and writable (jit: a read-only one would be
a second build).

- compile_builds: every listed build, longest first, over a pool of processes (warmup, the suite).
- start_background: a second process that compiles its share of the listed builds (shares) while
  this one runs (a command-line run's first compile starts it), then the rest no other process
  holds; it stops when this process exits.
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
    """A numba argument type as JSON: a scalar by its name, an array as [dtype, ndim]."""
    from numba.core import types

    if isinstance(ty, types.Array) and ty.layout == "C" and ty.mutable:
        return [str(ty.dtype), ty.ndim]
    if isinstance(ty, (types.Integer, types.Float, types.Boolean)):
        return str(ty)
    raise ValueError(f"a kernel argument of type {ty} cannot be listed (arrays must be C-contiguous and writable)")


def _decode(value):
    import numpy as np
    from numba import from_dtype
    from numba.core import types

    if isinstance(value, list):
        dtype, ndim = value
        return types.Array(from_dtype(np.dtype(dtype)), int(ndim), "C")
    return from_dtype(np.dtype(value))


def made() -> list[dict]:
    """The builds this process has made, as list entries, in the order made (jit.builds)."""
    from archsim.core import jit

    return [{"kernel": f"{k.py.__module__}:{k.py.__qualname__}", "parallel": parallel,
             "seconds": round(jit.compile_seconds(d), 2),
             "signatures": [[_encode(t) for t in sig] for sig in d.signatures]}
            for k, parallel, d in jit.builds() if d.signatures]


def listed(path: Path = LIST) -> list[dict]:
    """The list's builds (none when the list is missing or unreadable: the builds then compile as
    each run needs them)."""
    try:
        return json.loads(path.read_text())["builds"]
    except (OSError, ValueError, KeyError, TypeError):
        return []


def _dispatcher(entry: dict):
    from archsim.core import jit

    module, _, name = entry["kernel"].partition(":")
    k = getattr(importlib.import_module(module), name)
    if not isinstance(k, jit.Kernel):
        raise TypeError(f"{entry['kernel']} is not a kernel")
    return k.jit_parallel if entry["parallel"] else k.jit


def _index_path(dispatcher) -> str | None:
    return getattr(getattr(getattr(dispatcher, "_cache", None), "_cache_file", None), "_index_path", None)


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
    path = _index_path(d)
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


def compile_builds(builds: list[dict] | None = None, processes: int | None = None, log=None) -> int:
    """Compile every build (the list's by default), longest first, over `processes` worker processes
    (one per core by default): each takes the next build when it is done with one, so the builds end
    within about one build of each other. Returns how many builds were compiled or loaded."""
    from concurrent.futures import ProcessPoolExecutor
    from multiprocessing import get_context

    builds = listed() if builds is None else builds
    if not builds:
        return 0
    processes = max(1, min(processes or os.cpu_count() or 1, len(builds)))
    order = sorted(builds, key=lambda e: -float(e.get("seconds", 0)))
    # spawn, not fork: a forked child of a process that has started numba's threads can hang
    with ProcessPoolExecutor(processes, mp_context=get_context("spawn"), initializer=_pool_worker) as pool:
        for entry, took in zip(order, pool.map(compile_build, order)):
            if log is not None:
                log(f"  {entry['kernel']}{' (parallel)' if entry['parallel'] else ''}: {took:.1f} s")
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
        _background = subprocess.Popen([sys.executable, "-m", "archsim.core.kernel_builds", "--background"],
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


def _run_background() -> None:
    """The second process: its share of the listed builds (shares), then the run's share, each build
    unless another process holds it; quietly, and with the build locks taken without waiting."""
    from archsim.core import jit

    jit._notice.said = True
    run, background = shares(listed())
    for entry in background + run:
        try:
            compile_build(entry, wait=False)
        except Exception:  # a build that no longer matches its kernel: the run compiles what it needs
            continue


def _record(path: Path) -> None:
    """Run warmup's workload on an empty cache of its own and write what it made to `path`."""
    import tempfile

    with tempfile.TemporaryDirectory(prefix="archsim-record-") as tmp:
        os.environ["NUMBA_CACHE_DIR"] = tmp  # read by numba at its import, which comes later
        from archsim.tools.warmup import run_workload

        run_workload(log=print)
        builds = made()
    tmp_path = path.with_suffix(".json.tmp")  # written whole, then renamed: never half a list
    tmp_path.write_text(json.dumps({"about": "the kernel builds of archsim warmup's workload, in the order it makes "
                                "them, with each one's compile time in seconds on the machine that listed "
                                "them (python -m archsim.core.kernel_builds --record); archsim/core/"
                                "kernel_builds.py says how they are used", "builds": builds}, indent=1) + "\n")
    tmp_path.replace(path)
    print(f"{len(builds)} builds listed in {path}")


if __name__ == "__main__":
    if sys.argv[1:] == ["--background"]:
        _run_background()
    elif sys.argv[1:] == ["--record"]:
        _record(LIST)
    else:
        sys.exit("usage: python -m archsim.core.kernel_builds --record | --background")
