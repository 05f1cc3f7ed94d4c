"""The kernels' runtime (archsim.core.jit): numba stays unimported until a kernel compiles, a build binds
the stand-ins (prange, fixed_tuple, borrow) to numba's own without touching the kernel's module, a parallel
kernel's build is chosen by the work its named argument measures, and a compile (never a cache load)
says so once on stderr; a borrowed argument is the caller's array, its owner untouched."""

from __future__ import annotations

import contextlib
import os
import subprocess
import sys

import numpy as np
import pytest

from archsim.core import jit
from archsim.core.jit import Kernel, borrow, fixed_tuple, helper, prange
from hypothesis import given, settings, strategies as st


def test_importing_the_kernels_does_not_import_numba():
    code = "import sys, archsim.core.jit, archsim.units.fragment_path; print('numba' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"


def test_the_stand_ins_run_as_plain_python():
    assert list(prange(2, 9, 3)) == [2, 5, 8]
    assert fixed_tuple(np.array([4, 5, 6, 7], np.int64), 3) == (4, 5, 6)


def _sum_of_firsts(codes, rows):
    state = fixed_tuple(codes, 3)
    total = 0
    for i in prange(rows.shape[0]):
        total += rows[i] * state[0] + state[2]
    return total


def test_a_build_binds_the_stand_ins_and_leaves_the_module_alone():
    k = Kernel(_sum_of_firsts, parallel=True, work="rows")
    codes, rows = np.array([2, 0, 1], np.int64), np.arange(10, dtype=np.int64)
    want = sum(2 * r + 1 for r in range(10))
    with jit.disabled():
        assert k(codes, rows) == want
    if jit.enabled():
        assert k.run(False, codes, rows) == k.run(True, codes, rows) == want
    assert globals()["prange"] is jit.prange and globals()["fixed_tuple"] is jit.fixed_tuple


@helper
def _mark(buffer, i, limit):
    """A per-element helper that branches and writes into the array it takes (what borrow is for)."""
    if buffer[i] > limit:
        buffer[i] = limit
        return 1
    buffer[i] += 1
    return 0


def _clamp_all(buffer, limit, rounds):
    buffer = borrow(buffer)
    clamped = 0
    for _ in range(rounds):
        for i in range(buffer.shape[0]):
            clamped += _mark(buffer, i, limit)
    return clamped


_clamp_kernel = Kernel(_clamp_all)


@settings(max_examples=30, deadline=None)
@given(st.lists(st.integers(-50, 50), min_size=0, max_size=40), st.integers(-20, 20), st.integers(0, 4))
def test_a_borrowed_argument_is_the_array_itself_and_keeps_its_owner(values, limit, rounds):
    # The borrowed view writes the caller's array (the same values as the plain-Python run), and the
    # array's owner is untouched by the calls: its reference count stays, and it stays usable.
    want = np.array(values, np.int64)
    with jit.disabled():
        want_clamped = _clamp_kernel(want, limit, rounds)
    assert borrow(want) is want
    got = np.array(values, np.int64)
    refs = sys.getrefcount(got)
    assert _clamp_kernel(got, limit, rounds) == want_clamped
    assert sys.getrefcount(got) == refs
    np.testing.assert_array_equal(got, want)
    got += 1  # still the caller's own array
    np.testing.assert_array_equal(got, want + 1)


def _squares(values, out):
    for i in range(values.shape[0]):
        out[i] = values[i] * values[i]


_squares_kernel = Kernel(_squares)


def test_a_plain_python_kernel_overflows_to_infinity_as_a_compiled_one_does():
    # numpy's error mode raises (a run's, Machine.run); a compiled kernel's float32 arithmetic is IEEE's, and
    # the plain-Python run of it must give the same infinities and NaNs, not a FloatingPointError
    values = np.array([3e38, np.inf, 2.0], np.float32)
    runs = []
    for plain in (True, False):
        out = np.zeros(3, np.float32)
        with np.errstate(over="raise", invalid="raise"), (jit.disabled() if plain else contextlib.nullcontext()):
            _squares_kernel(values, out)
            with pytest.raises(FloatingPointError):  # the caller's error mode is back after the call
                np.float32(3e38) * np.float32(3e38)
        runs.append(out)
    np.testing.assert_array_equal(runs[0], [np.inf, np.inf, 4.0])
    np.testing.assert_array_equal(runs[0], runs[1])


def _label_builds(kernel: Kernel) -> Kernel:
    """The kernel with stand-in builds that say which one ran."""
    kernel._jit, kernel._jit_parallel = (lambda *a: "serial"), (lambda *a: "parallel")
    return kernel


def _scaled(n, values, out):
    return n


@pytest.mark.skipif(not jit.enabled(), reason="with the kernels disabled every call runs the plain function")
def test_a_parallel_kernel_chooses_its_build_by_its_named_work():
    by_array = _label_builds(Kernel(_scaled, parallel=True, work="values", min_work=100))
    assert by_array(10**6, np.zeros(99), None) == "serial"  # 99 elements, whatever n says
    assert by_array(0, np.zeros((10, 10)), None) == "parallel"  # 100 elements
    by_count = _label_builds(Kernel(_scaled, parallel=True, work="n", min_work=2))
    assert by_count(1, np.zeros(10**5), None) == "serial" and by_count(2, np.zeros(1), None) == "parallel"
    assert by_count.run(False, 2, np.zeros(1), None) == "serial"  # a caller may choose itself
    serial = _label_builds(Kernel(_scaled))
    assert serial(10**9, np.zeros(10**5), None) == "serial" and serial.run(True, 0, None, None) == "serial"


def test_the_work_must_be_one_of_the_arguments():
    with pytest.raises(TypeError, match="work='count'"):
        Kernel(_scaled, parallel=True, work="count")
    assert Kernel(_scaled, parallel=True).work == "n"  # undeclared: the first argument


KERNEL_MODULE = '''
import numpy as np
from archsim.core.jit import helper, kernel

@helper
def twice(x):
    return 2 * x

@kernel
def total(a):
    s = 0
    for i in range(a.shape[0]):
        s += twice(a[i])
    return s
'''


def test_the_compile_notice_is_one_line_when_numba_compiles_and_none_when_it_loads(tmp_path):
    (tmp_path / "notice_kernels.py").write_text(KERNEL_MODULE)
    code = ("import numpy as np, notice_kernels as k; from archsim.core import jit; "
            "print(k.total(np.arange(5)), k.total(np.arange(5.0)), jit.compiled())")
    env = {**os.environ, "NUMBA_CACHE_DIR": str(tmp_path / "cache"),
           "PYTHONPATH": os.pathsep.join(filter(None, [str(tmp_path), os.environ.get("PYTHONPATH")]))}
    runs = [subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True, env=env)
            for _ in range(2)]
    assert runs[0].stdout.split() == ["20", "20.0", "2"]  # two signatures compiled, one notice
    assert runs[0].stderr.splitlines() == [jit.NOTICE]
    assert runs[1].stdout.split() == ["20", "20.0", "0"]  # both loaded from numba's cache: nothing said
    assert runs[1].stderr == ""


def test_a_builds_stamp_names_the_files_of_its_helpers_and_constants_and_follows_their_edits(tmp_path, monkeypatch):
    """Numba's cache checks only a kernel's own file; jit.dependency_stamp adds the files of the helpers
    it calls (by name, as a module's attribute, and through another helper) and of the modules its
    constants come from (numba freezes them into the build), so that an edit of one of those alone
    makes the build stale, and never depends on what else a process imported. A real kernel:
    draw_chunk's build holds fast.visit (and network.edge inside it) and chunks.carry_back."""
    from archsim.timing import items

    names = {os.path.basename(p) for p, _, _ in jit.dependency_stamp(items.draw_chunk.py)}
    assert names == {"fast.py", "network.py", "chunks.py"}
    (tmp_path / "archsim_stamp_low.py").write_text(
        "from archsim.core.jit import helper\nSTEP = 7\n\n@helper\ndef low(x):\n    return x + STEP\n")
    (tmp_path / "archsim_stamp_mid.py").write_text(
        "from archsim.core.jit import helper\nfrom archsim_stamp_low import low\n\n@helper\ndef mid(x):\n"
        "    return low(x) * 2\n")
    (tmp_path / "archsim_stamp_limit.py").write_text("import numpy as np\nLIMIT = (3, 4)\n")
    (tmp_path / "archsim_stamp_kernel.py").write_text(
        "import archsim_stamp_mid\nfrom archsim.core.jit import kernel\nfrom archsim_stamp_limit import LIMIT as CAP\n\n"
        "@kernel\ndef k(x):\n    return archsim_stamp_mid.mid(x) + CAP[0]\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    import archsim_stamp_kernel

    stamp = jit.dependency_stamp(archsim_stamp_kernel.k.py)
    assert {os.path.basename(p) for p, _, _ in stamp} == {"archsim_stamp_low.py", "archsim_stamp_mid.py",
                                                         "archsim_stamp_limit.py"}
    # another module binding the same constant (imported here, not in every process) changes nothing
    (tmp_path / "archsim_stamp_other.py").write_text("from archsim_stamp_limit import LIMIT\n")
    import archsim_stamp_other  # noqa: F401

    assert jit.dependency_stamp(archsim_stamp_kernel.k.py) == stamp
    low = tmp_path / "archsim_stamp_low.py"
    st = low.stat()
    os.utime(low, ns=(st.st_atime_ns, st.st_mtime_ns + 10**9))  # the helper two calls down edited
    assert jit.dependency_stamp(archsim_stamp_kernel.k.py) != stamp
    for name in ("archsim_stamp_kernel", "archsim_stamp_mid", "archsim_stamp_low", "archsim_stamp_limit",
                 "archsim_stamp_other"):
        sys.modules.pop(name, None)


def test_helper_copies_are_distinct_helpers_of_the_same_code():
    """jit.helper_copies: one helper per call site of a kernel (numba's IR inlining of one function at
    several sites fails its checks), each the same code and globals under its own name; a function
    that is not a helper is refused."""
    from archsim.timing.fast import visit

    a, b = jit.helper_copies(visit, "visit_a", "visit_b")
    assert a is not b and a is not visit and a.__code__ is visit.__code__ is b.__code__
    assert (a.__name__, b.__name__) == ("visit_a", "visit_b") and a.__globals__ is visit.__globals__
    assert a in jit._helpers and b in jit._helpers
    with pytest.raises(TypeError, match="not a helper"):
        jit.helper_copies(lambda x: x, "copy")


_STEP = 1  # _stepped's constant (each kernel_copy its own)


def _stepped(a):
    total = 0
    for i in range(a.shape[0]):
        total += a[i] * _STEP
    return total


_stepped_kernel = Kernel(_stepped)
_tripled_kernel = jit.kernel_copy(_stepped_kernel, "_tripled", _STEP=3)


def test_a_kernel_copy_runs_its_own_constants_compiled_and_as_plain_python():
    """jit.kernel_copy: the kernel's code under its own name with a constant of its own (numba freezes it
    into the copy's build), compiled and as plain Python; the module and the original keep theirs."""
    a = np.arange(5, dtype=np.int64)
    with jit.disabled():
        assert (_stepped_kernel(a), _tripled_kernel(a)) == (10, 30)
    assert (_stepped_kernel(a), _tripled_kernel(a)) == (10, 30)
    copy = _tripled_kernel.py
    assert copy.__code__ is _stepped.__code__ and copy.__qualname__ == "_tripled" and _STEP == 1


def test_a_kernel_copy_refuses_a_constant_it_does_not_read_and_names_not_yet_defined():
    with pytest.raises(TypeError, match="reads no global _NOT_READ"):
        jit.kernel_copy(_stepped_kernel, "_other", _NOT_READ=1)

    def reads_later(a):
        return a * _DEFINED_LATER  # noqa: F821 - what the copy must refuse

    with pytest.raises(TypeError, match="before its module defines _DEFINED_LATER"):
        jit.kernel_copy(Kernel(reads_later), "_early")

