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
import types

_enabled = os.environ.get("ARCHSIM_JIT", "1") != "0"

# A parallel kernel's outer loop is `for i in prange(n)`. Outside numba prange is range; numba itself
# is imported only when the first kernel compiles (it takes half a second), and then the kernel
# module's `prange` is rebound to numba.prange, which numba parallelises and plain Python runs as range.
prange = range
_helpers: list = []
_registered: set = set()


def helper(fn):
    """Mark fn callable from kernels (numba's register_jitable, applied before the first compile).
    Helpers are inlined into their kernels at numba's IR level: in a per-fragment loop the calls cost
    more than LLVM's own inlining saves (the span processors' fused kernel runs 10-25% faster so)."""
    _helpers.append(fn)
    return fn


def _register_helpers() -> None:
    from numba.extending import register_jitable

    for fn in _helpers:
        if fn not in _registered:
            register_jitable(inline="always")(fn)
            _registered.add(fn)


# A parallel kernel whose first argument has fewer elements than this runs its serial build (unless
# its caller judges the work otherwise, Kernel.run): a parallel launch costs tens of microseconds,
# more than a small draw call's whole loop.
PARALLEL_MIN = 4096


class Kernel:
    def __init__(self, fn, parallel: bool = False):
        self.py = fn
        self.parallel = parallel
        self._jit = None
        self._jit_parallel = None
        functools.update_wrapper(self, fn)

    def _compile(self, parallel: bool):
        import numba

        _register_helpers()
        fn = self.py
        if self.parallel:
            fn.__globals__["prange"] = numba.prange
        if self.parallel and not parallel:
            # the serial build of a parallel kernel: the same code under its own name, so that numba's
            # on-disk cache (named by the function's qualified name) keeps the two builds apart
            fn = types.FunctionType(fn.__code__, fn.__globals__, f"{fn.__name__}_serial", fn.__defaults__,
                                    fn.__closure__)
            fn.__qualname__ = f"{self.py.__qualname__}_serial"
            fn.__module__ = self.py.__module__
        return numba.njit(cache=True, nogil=True, parallel=parallel)(fn)

    @property
    def jit(self):
        """The serial build (every kernel has one)."""
        if self._jit is None:
            self._jit = self._compile(False)
        return self._jit

    @property
    def jit_parallel(self):
        if self._jit_parallel is None:
            self._jit_parallel = self._compile(True)
        return self._jit_parallel

    def __call__(self, *args):
        return self.run(self.parallel and getattr(args[0], "size", 0) >= PARALLEL_MIN, *args)

    def run(self, parallel: bool, *args):
        """Call the kernel's parallel build if `parallel` (a kernel whose work is not the size of its
        first argument says so itself), else its serial build."""
        if not _enabled:
            return self.py(*args)
        if parallel and self.parallel:
            return self.jit_parallel(*args)
        return self.jit(*args)


def kernel(fn=None, *, parallel: bool = False):
    """@kernel, or @kernel(parallel=True) for a kernel whose outer loop is a prange over independent
    iterations (each writes only its own outputs; sums are prange reductions), run on every core.
    Unjitted, prange is range, so the plain-Python run is the same loop in order."""
    if fn is None:
        return lambda f: Kernel(f, parallel)
    return Kernel(fn, parallel)


def threads() -> int:
    """How many threads a parallel kernel runs on (1 when kernels run as plain Python)."""
    if not _enabled:
        return 1
    import numba

    return numba.get_num_threads()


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
