"""The kernel builds compiled side by side (archsim.core.kernel_builds): the list holds what warmup's
workload makes, argument types survive the list, the split between a run and its background process
keeps the list's order and balances compile time, and a build another process holds is left to it."""

from __future__ import annotations

import importlib
import json
import subprocess
import sys

import numpy as np
import pytest
from hypothesis import given, strategies as st

from archsim.core import jit, kernel_builds

needs_numba = pytest.mark.skipif(not jit.enabled(), reason="the builds are numba's (ARCHSIM_JIT=0 runs none)")


@needs_numba
def test_the_list_holds_every_build_warmups_workload_makes():
    code = ("import json; from archsim.tools.warmup import run_workload; from archsim.core import kernel_builds as kb; "
            "run_workload(log=lambda line: None); print(json.dumps(kb.made()))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    made = {(e["kernel"], e["parallel"], json.dumps(e["signatures"])) for e in json.loads(out.stdout.splitlines()[-1])}
    listed = {(e["kernel"], e["parallel"], json.dumps(e["signatures"])) for e in kernel_builds.listed()}
    assert made == listed, ("archsim/core/kernel_builds.json is out of date: run "
                            "`python -m archsim.core.kernel_builds --record`", made ^ listed)


def test_each_listed_step_names_listed_builds_and_a_shipped_configs_family():
    from archsim.core.config import load_config
    from archsim.tools.warmup import shipped_configs

    builds, runs = kernel_builds.listed(), kernel_builds.listed_runs()
    families = {p.name: kernel_builds.family(load_config(p)) for p in shipped_configs()}
    assert [r["config"] for r in runs] == [*families, "references"]
    for r in runs:
        assert r["family"] == families.get(r["config"])
        assert len(set(r["builds"])) == len(r["builds"]) and all(0 <= i < len(builds) for i in r["builds"])
    assert sorted({i for r in runs for i in r["builds"]}) == list(range(len(builds)))  # each build made by a step
    # a run's background process goes through its family's builds; an unknown family, all of them
    vgx = next(r for r in runs if r["config"] == "vgx.toml")
    assert sorted(map(builds.index, kernel_builds.background_order(vgx["family"]))) == sorted(vgx["builds"])
    assert len(kernel_builds.background_order("no such family")) == len(builds)


@needs_numba
@pytest.mark.parametrize("dtype", ["bool", "int8", "uint8", "int32", "uint32", "int64", "float32", "float64"])
def test_argument_types_survive_the_list(dtype):
    import numba
    from numba.core import types

    for ndim in (1, 2, 3, 4):
        a = np.zeros((1,) * ndim, dtype)
        frozen = a.view()
        frozen.setflags(write=False)
        for array in (numba.typeof(a), numba.typeof(frozen)):  # writable and read-only: two builds
            assert kernel_builds._decode(json.loads(json.dumps(kernel_builds._encode(array)))) == array
        assert numba.typeof(a) != numba.typeof(frozen)
    scalar = numba.from_dtype(np.dtype(dtype))
    assert kernel_builds._decode(kernel_builds._encode(scalar)) == scalar
    assert kernel_builds._decode(kernel_builds._encode(numba.typeof(3))) == types.int64
    with pytest.raises(ValueError, match="cannot be listed"):
        kernel_builds._encode(numba.typeof(np.zeros((2, 2), dtype)[:, ::2]))


@given(st.lists(st.floats(0, 30, allow_nan=False), max_size=40), st.floats(0, 5))
def test_the_split_keeps_the_lists_order_and_balances_compile_time(seconds, head_start):
    builds = [{"kernel": f"m:k{i}", "seconds": s} for i, s in enumerate(seconds)]
    run, background = kernel_builds.shares(builds, head_start)
    assert sorted(run + background, key=lambda e: int(e["kernel"][3:])) == builds
    for share in (run, background):
        assert [int(e["kernel"][3:]) for e in share] == sorted(int(e["kernel"][3:]) for e in share)
    # each build goes to the share that is behind, so the two never differ by more than the head start
    # or the longest build
    gap = sum(e["seconds"] for e in run) - sum(e["seconds"] for e in background) - head_start
    assert abs(gap) <= max([head_start, *seconds]) + 1e-9


KERNEL_MODULE = '''
import numpy as np
from archsim.core.jit import kernel


@kernel
def total(values):
    s = 0
    for i in range(values.shape[0]):
        s += values[i]
    return s


@kernel
def untypable(values):
    return values.no_such_attribute
'''


@pytest.fixture
def tmp_kernels(tmp_path, monkeypatch):
    """A module of kernels of the test's own, cached beside it in tmp_path."""
    name = f"builds_kernels_{tmp_path.name.replace('-', '_')}"
    (tmp_path / f"{name}.py").write_text(KERNEL_MODULE)
    monkeypatch.syspath_prepend(str(tmp_path))
    return name, importlib.import_module(name)


@needs_numba
def test_a_build_another_process_holds_is_left_to_it(tmp_kernels):
    name, module = tmp_kernels
    entry = {"kernel": f"{name}:total", "parallel": False, "signatures": [[["int64", 1]]]}
    lock = jit.index_path(module.total.jit) + ".lock"
    holder = subprocess.Popen([sys.executable, "-c", "import fcntl, sys; f = open(sys.argv[1], 'a'); "
                               "fcntl.flock(f, fcntl.LOCK_EX); print('held', flush=True); sys.stdin.read()", lock],
                              stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True)
    try:
        assert holder.stdout.readline().strip() == "held"
        assert kernel_builds.compile_build(entry, wait=False) is None
        assert kernel_builds.uncached([entry]) == [entry]
    finally:
        holder.communicate("")  # the holder exits, and its lock goes with it
    assert kernel_builds.compile_build(entry, wait=False) >= 0
    assert kernel_builds.uncached([entry]) == []
    assert module.total(np.arange(5, dtype=np.int64)) == 10 and not jit._locks.held


@needs_numba
def test_a_failed_compile_lets_go_of_its_builds_lock(tmp_kernels):
    _, module = tmp_kernels
    with pytest.raises(Exception, match="no_such_attribute"):
        module.untypable(np.arange(3))
    assert not jit._locks.held


@needs_numba
def test_waiting_for_another_process_lets_this_processs_other_threads_compile():
    import threading

    from numba.core.compiler_lock import global_compiler_lock

    got = []
    with global_compiler_lock, global_compiler_lock:  # numba's compile holds it, maybe more than once
        with jit._compiler_lock_let_go():
            other = threading.Thread(target=lambda: got.append(global_compiler_lock._lock.acquire(timeout=5)
                                                               and global_compiler_lock._lock.release() is None))
            other.start()
            other.join()
        assert global_compiler_lock.is_locked()  # taken back at its depth: two releases to go
    assert got == [True] and not global_compiler_lock.is_locked()
