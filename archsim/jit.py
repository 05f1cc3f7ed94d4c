"""Hot loops: numba kernels that run the same code unjitted when asked.

    @kernel
    def clip_polygons(...): ...

A kernel call runs the numba-compiled function (nopython, cache=True: compiled once per machine and
kept in __pycache__). Inside `with jit.disabled():` (or with ARCHSIM_JIT=0 in the environment) the
same Python function runs as plain Python, so the tests can require both to give identical images
and work records. Kernels use numpy and math only and call no other kernel; they may call helpers (@helper): plain
functions written with operators only, so that one body serves Python ints, int64 numpy arrays and
numba scalars. Numba compiles a helper into the kernels that call it; everywhere else it is plain
Python, so the unjitted kernels run exactly the code that numba compiles.
"""

from __future__ import annotations

import contextlib
import functools
import os

_enabled = os.environ.get("ARCHSIM_JIT", "1") != "0"

# A parallel kernel's outer loop is `for i in prange(n)`. Outside numba prange is range; numba itself
# is imported only when the first kernel compiles (it takes half a second), and then the kernel
# module's `prange` is rebound to numba.prange, which numba parallelises and plain Python runs as range.
prange = range
_helpers: list = []
_registered: set = set()


def helper(fn):
    """Mark fn callable from kernels (numba's register_jitable, applied before the first compile)."""
    _helpers.append(fn)
    return fn


def _register_helpers() -> None:
    from numba.extending import register_jitable

    for fn in _helpers:
        if fn not in _registered:
            register_jitable(fn)
            _registered.add(fn)


class Kernel:
    def __init__(self, fn, parallel: bool = False):
        self.py = fn
        self.parallel = parallel
        self._jit = None
        functools.update_wrapper(self, fn)

    @property
    def jit(self):
        if self._jit is None:
            import numba

            _register_helpers()
            if self.parallel:
                self.py.__globals__["prange"] = numba.prange
            self._jit = numba.njit(cache=True, nogil=True, parallel=self.parallel)(self.py)
        return self._jit

    def __call__(self, *args):
        return (self.jit if _enabled else self.py)(*args)


def kernel(fn=None, *, parallel: bool = False):
    """@kernel, or @kernel(parallel=True) for a kernel whose outer loop is a prange over independent
    iterations (each writes only its own outputs; sums are prange reductions), run on every core.
    Unjitted, prange is range, so the plain-Python run is the same loop in order."""
    if fn is None:
        return lambda f: Kernel(f, parallel)
    return Kernel(fn, parallel)


def enabled() -> bool:
    return _enabled


@contextlib.contextmanager
def disabled():
    """Run every kernel as plain Python inside the block."""
    global _enabled
    old, _enabled = _enabled, False
    try:
        yield
    finally:
        _enabled = old
