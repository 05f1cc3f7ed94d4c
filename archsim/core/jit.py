"""Hot loops: numba kernels that run the same code unjitted when asked.

    @kernel
    def clip_polygons(...): ...

A kernel call runs the numba-compiled function (nopython, cache=True: compiled once per machine and
kept in __pycache__). Inside `with jit.disabled():` (or with ARCHSIM_JIT=0 in the environment) the
same Python function runs as plain Python, so the tests can require both to give identical images
and work records. A parallel kernel, @kernel(parallel=True, work="name"), names the argument whose
size decides between its parallel and serial builds. Kernels use numpy and math only, and prange,
fixed_tuple and borrow from here, and call no other kernel; they may call helpers (@helper): plain
functions written with operators only, so that one body serves Python ints, int64 numpy arrays and
numba scalars. Numba compiles a helper into the kernels that call it; everywhere else it is plain
Python, so the unjitted kernels run exactly the code that numba compiles.

Processes that share numba's cache compile each build once: a build is locked while one compiles it
(_BuildLocks), and the others wait for it and load it. kernel_builds compiles the builds archsim lists
side by side on that footing (warmup, the suite, and a first run's background process).
"""

from __future__ import annotations

import builtins
import contextlib
import dis
import functools
import os
import re
import sys
import threading
import time
import types

import numpy as np

_enabled = os.environ.get("ARCHSIM_JIT", "1") != "0"


# Three names a kernel imports from here stand for numba's own when it is compiled; plain Python runs
# these definitions. Numba is imported only when the first kernel compiles (it takes half a second),
# and each build compiles a copy of the kernel whose globals bind them to numba's (_compile): the
# kernel's module is left alone. (A helper is compiled from its own globals: it takes what the
# stand-ins give, and calls neither.)
def prange(*args):
    """A parallel kernel's outer loop, `for i in prange(n)`: numba.prange, which a parallel build runs
    on every core and a serial build as range; plain Python runs it as range."""
    return range(*args)


def fixed_tuple(array, n: int) -> tuple:
    """The first n elements of a 1-D array as a tuple (n a constant: numba's to_fixed_tuple, which
    does not check n against the array's size). A kernel unpacks a small array of codes so at its top:
    its helpers then read the codes as values held in registers, where reading the array in a
    per-fragment loop costs a load each time (7% of the fragment path)."""
    return tuple(array[:n].tolist())


def borrow(array):
    """A kernel's argument array as its per-element helpers should take it: without its owner.

    Numba counts the references to an array that an inlined helper takes, an atomic increment and
    decrement a call (NRT_incref, NRT_decref), and where the helper branches its pruning of the
    counts leaves them in: a fragment's depth and stencil test so spent two thirds of the fragment
    path's time in them, and more with two threads counting on one array. A borrowed array (numba's
    array with no meminfo) makes those calls do nothing. Only for the kernel's arguments, which its
    caller holds for the whole call: an array the kernel makes is freed after its variable's last
    use, which a borrowed view of it would outlive. Never returned. Plain Python: the array itself."""
    return array


def _numba_borrow():
    """jit.borrow for numba: the array's fields copied but its meminfo and parent, which are null."""
    global _borrow_intrinsic
    if _borrow_intrinsic is None:
        from numba.core import cgutils
        from numba.extending import intrinsic

        @intrinsic
        def borrow_array(typingctx, array):
            def codegen(context, builder, sig, args):
                src = context.make_array(sig.args[0])(context, builder, value=args[0])
                out = context.make_array(sig.return_type)(context, builder)
                for field in ("nitems", "itemsize", "data", "shape", "strides"):
                    setattr(out, field, getattr(src, field))
                out.meminfo = cgutils.get_null_value(out.meminfo.type)
                out.parent = cgutils.get_null_value(out.parent.type)
                return out._getvalue()
            return array(array), codegen

        _borrow_intrinsic = borrow_array
    return _borrow_intrinsic


_borrow_intrinsic = None


def _numba_globals(fn) -> dict:
    """fn's globals with the stand-ins above bound to numba's own, under whatever names fn imported them."""
    from numba import prange as numba_prange
    from numba.np.unsafe.ndarray import to_fixed_tuple

    standins = ((prange, numba_prange), (fixed_tuple, to_fixed_tuple), (borrow, _numba_borrow()))
    bound = {name: numba_fn for name, value in fn.__globals__.items() for standin, numba_fn in standins
             if value is standin}
    return {**fn.__globals__, **bound}


_helpers: list = []
_registered: set = set()


def helper(fn):
    """Mark fn callable from kernels (numba's register_jitable, applied before the first compile).
    Helpers are inlined into their kernels at numba's IR level: in a per-fragment loop the calls cost
    more than LLVM's own inlining saves (the span processors' fused kernel runs 10-25% faster so)."""
    _helpers.append(fn)
    return fn


def helper_copies(fn, *names: str) -> tuple:
    """Helpers with fn's code under each of names, for a kernel that inlines fn at several call sites,
    one copy a site: numba's IR inlining of one function at more than one site of a kernel fails its
    own checks of the kernel's variables (NumbaIRAssumptionWarning, printed at compile time), where
    distinct functions do not. fn must be a helper, so that it is registered too (a copy holds the
    same globals, defaults and closure)."""
    if fn not in _helpers:
        raise TypeError(f"{fn.__qualname__} is not a helper")
    out = []
    for name in names:
        copy = types.FunctionType(fn.__code__, fn.__globals__, name, fn.__defaults__, fn.__closure__)
        copy.__qualname__, copy.__module__, copy.__doc__ = name, fn.__module__, fn.__doc__
        out.append(helper(copy))
    return tuple(out)


def _register_helpers() -> None:
    from numba.extending import register_jitable

    for fn in _helpers:
        if fn not in _registered:
            register_jitable(inline="always")(fn)
            if os.environ.get("ARCHSIM_TYPING_MEMO", "1") != "0":
                _memoize_typing(fn)
            _registered.add(fn)


def _memoize_typing(fn) -> None:
    """Type each call of helper fn once per argument types, not once per look.

    Numba types an inlined helper's call by running its front end and type inference on the helper
    (and, inside, on each helper it calls) every time type inference looks at the call, which it
    does on every pass over the kernel until the types settle: in the fragment kernel about ten times
    per call site, most of its compile time. The typing depends only on the argument types, and
    numba keeps one inlining record per argument types (the template's _inline_overloads) whatever
    the number of looks, so the first answer serves every later look: the kernels are the same code,
    only typed once (the fragment kernel's serial build: the same machine code, compiled in half the
    time). ARCHSIM_TYPING_MEMO=0 in the environment types as numba does, to compare. Where numba's
    registry is not as expected this does nothing."""
    try:
        from numba.core.typing.templates import builtin_registry
    except ImportError:
        return
    for func, ty in getattr(builtin_registry, "globals", ()):
        if func is fn:
            for template in getattr(ty, "templates", ()):
                if "generic" in vars(template) or hasattr(template, "_archsim_memo"):
                    continue
                template._archsim_memo = {}
                template.generic = _memoized_generic(template.generic)


def _memoized_generic(generic):
    def memoized(self, args, kws):
        key = (self.context, tuple(args), tuple(sorted(kws.items())) if kws else ())
        memo = type(self)._archsim_memo
        if key not in memo:
            sig = generic(self, args, kws)
            if sig is None:
                return None
            memo[key] = sig
        return memo[key]

    return memoized


_builds: dict[int, str] = {}  # id of each build's numba dispatcher -> the build's name
_made: list[tuple] = []  # (kernel, parallel, dispatcher) of each build, in the order made (builds)
_making = threading.Lock()


def _use_light_cache(dispatcher) -> None:
    """Give the dispatcher numba's own on-disk cache minus its first-use set-up on a cache hit.

    Numba's cache refreshes its target context before loading a compiled kernel: it imports and
    registers every implementation numba has (and SciPy's BLAS, and any extension's entry points),
    what type inference and lowering need, 1.3-2.6 s in a process, spent even when every kernel comes
    from the cache. Loading machine code needs only numba's runtime (NRT: what compiled code calls to
    allocate arrays), which is what this cache initialises; a kernel that does compile goes through
    numba's compiler, which refreshes the context itself. Where numba's internals are not as expected
    (another numba version) the dispatcher keeps numba's own cache."""
    light = _light_cache_class()
    if light is not None and type(getattr(dispatcher, "_cache", None)) is light.__base__:
        dispatcher._cache = light(dispatcher.py_func)


def _code_names(code) -> set[str]:
    """The global and attribute names code reads, its nested functions' too."""
    names = set(code.co_names)
    for const in code.co_consts:
        if isinstance(const, types.CodeType):
            names |= _code_names(const)
    return names


_FROM_IMPORT = re.compile(r"^from\s+(archsim[\w.]*)\s+import\s+(\([^)]*\)|[^\n]*)", re.MULTILINE)


@functools.cache
def _imported_names(path: str) -> dict[str, tuple[str, str]]:
    """name -> (the archsim module, its name there) of each module-level `from archsim... import name`
    (or `original as name`) in the file at path (the file's text, read once a process: its imports,
    not what happens to be imported)."""
    try:
        with open(path, encoding="utf-8") as f:
            text = f.read()
    except OSError:
        return {}
    out = {}
    for module, names in _FROM_IMPORT.findall(text):
        for item in names.strip("()").replace("\n", " ").split(","):
            parts = item.split("#")[0].split()
            if parts:
                out[parts[-1]] = (module, parts[0])  # (name, or "original as name")
    return out


def _constant_source(path: str, name: str) -> str | None:
    """The file of the archsim module that defines the module-level name the file at path imports, its
    imports followed (a name one module imports from another that imports it too); None for a name the
    file itself defines or takes from outside archsim."""
    seen = set()
    source = None
    while name in _imported_names(path) and path not in seen:
        seen.add(path)
        module_name, name = _imported_names(path)[name]
        module = sys.modules.get(module_name)
        if module is None or not getattr(module, "__file__", None):
            break
        path = source = module.__file__
    return source


def dependency_stamp(fn) -> tuple:
    """(path, mtime, size) of each source file besides fn's own whose code or values numba compiles
    into fn's build: the helpers fn calls (by name or as a module's attribute) and, recursively, the
    ones they call; and the archsim module each constant they read (numba freezes a global's value into
    the build) comes from, by the modules' own `from archsim... import` lines. Numba's cache checks
    only fn's own file, so an edit of one of these alone (a git pull into an editable install) would
    load a build compiled from the old code. The stamp depends on the sources only (never on which
    modules a process has imported), so processes that share the cache agree on it."""
    helpers = set(map(id, _helpers))
    files, seen, todo = set(), {id(fn)}, [fn]
    while todo:
        f = todo.pop()
        space, path = f.__globals__, f.__code__.co_filename
        names = _code_names(f.__code__)
        for name in names:
            value = space.get(name)
            if isinstance(value, types.ModuleType):  # module.attribute: the attributes the code names
                if not value.__name__.startswith("archsim") or not getattr(value, "__file__", None):
                    continue  # (numpy's and math's constants change with their packages, not with archsim)
                values = [(attr, getattr(value, attr), value.__file__) for attr in names if hasattr(value, attr)]
            else:
                values = [(name, value, path)] if name in space else []
            for attr, v, where in values:
                if id(v) in helpers:
                    if id(v) not in seen:
                        seen.add(id(v))
                        files.add(v.__code__.co_filename)
                        todo.append(v)
                elif isinstance(v, (int, float, bool, tuple, np.ndarray)):
                    if where != path:  # a module's attribute: that module defines it, or imports it
                        files.add(where)
                    source = _constant_source(where, attr)
                    if source is not None:
                        files.add(source)
    files.discard(fn.__code__.co_filename)
    stamps = []
    for path in sorted(files):
        st = os.stat(path)
        stamps.append((path, st.st_mtime, st.st_size))
    return tuple(stamps)


@functools.cache
def _light_cache_class():
    try:
        from numba.core.caching import FunctionCache
        from numba.core.runtime import rtsys
    except ImportError:
        return None
    if not all(hasattr(FunctionCache, name) for name in ("_load_overload", "_guard_against_spurious_io_errors")):
        return None

    class LightCache(FunctionCache):
        def __init__(self, py_func):
            super().__init__(py_func)
            # numba's staleness check reads the kernel's own file only; the files its build also holds
            # (dependency_stamp) go into the index's stamp with it
            self._cache_file._source_stamp = (self._cache_file._source_stamp, dependency_stamp(py_func))

        def load_overload(self, sig, target_context):
            rtsys.initialize(target_context)
            with self._guard_against_spurious_io_errors():
                cres = self._load_overload(sig, target_context)
                # a miss: wait while another process compiles this build, then look again; holding the
                # lock, this process compiles it (save_overload lets go)
                if cres is None and _locks.hold(self._cache_file._index_path):
                    cres = self._load_overload(sig, target_context)
                    if cres is not None:
                        _locks.let_go(self._cache_file._index_path)
                return cres

        def save_overload(self, sig, data):
            try:
                super().save_overload(sig, data)
            finally:
                _locks.let_go(self._cache_file._index_path)

    return LightCache


class _BuildLocks:
    """A lock per build (an advisory file lock beside numba's cache index of the build), held while
    a process compiles the build: processes that share the cache (a run and the compiles it started
    in the background, the suite's workers) then compile each build once, where each would compile
    it alone, and they never write one index at once (numba's index update is a read, then a write:
    two writers lose an entry). A thread holds at most one lock (a kernel calls no other kernel), let
    go when the build is saved or its compile fails. Without fcntl (not POSIX) there is no lock."""

    def __init__(self):
        self.held: dict[str, int] = {}  # index path -> the open lock file's descriptor

    def hold(self, index_path: str, wait: bool = True) -> bool:
        """Take the build's lock, waiting for another process to let go if `wait`; False if it could
        not be taken (the lock file cannot be made, or another process holds it and not `wait`)."""
        if index_path in self.held:
            return True
        try:
            import fcntl

            fd = os.open(index_path + ".lock", os.O_RDWR | os.O_CREAT, 0o666)
        except (ImportError, OSError):
            return False
        try:
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                if not wait:
                    raise
                with _compiler_lock_let_go():
                    fcntl.flock(fd, fcntl.LOCK_EX)
        except OSError:
            os.close(fd)
            return False
        self.held[index_path] = fd
        return True

    def let_go(self, index_path: str) -> None:
        fd = self.held.pop(index_path, None)
        if fd is not None:
            os.close(fd)  # closing the descriptor lets go of its lock



_locks = _BuildLocks()


def index_path(dispatcher) -> str | None:
    """The path of a build's index in numba's cache, which names its lock (None where the
    dispatcher's cache is not numba's file cache as expected: then the build has no lock)."""
    return getattr(getattr(getattr(dispatcher, "_cache", None), "_cache_file", None), "_index_path", None)


@contextlib.contextmanager
def _compiler_lock_let_go():
    """numba's compiler lock let go by this thread while it waits for another process's compile: the
    wait comes inside numba's compile of the build, under that lock, and holding it would stop this
    process's other threads compiling or loading any build meanwhile (a run's timing thread waited
    12 s so for a build its background process was compiling, and the main thread with it). The
    lock is an RLock: let go and taken back at its depth, as threading.Condition does. Where numba's
    lock is not as expected, it is kept."""
    try:
        from numba.core.compiler_lock import global_compiler_lock

        rlock = global_compiler_lock._lock
        state = rlock._release_save() if rlock._is_owned() else None
    except (ImportError, AttributeError, RuntimeError):
        rlock, state = None, None
    try:
        yield
    finally:
        if state is not None:
            rlock._acquire_restore(state)


NOTICE = ("archsim: compiling numba kernels for the first time (up to a minute; they are cached for later "
          "runs, and `archsim warmup` compiles them all ahead)")


class _CompileNotice:
    """Listens to numba's compile events, which numba raises only when it compiles (a kernel loaded
    from its cache raises none): the first compile of one of our builds prints NOTICE on stderr, once
    per process; on a terminal each build's compile then shows its name and time so far on one line,
    which it clears when done (tqdm)."""

    def __init__(self):
        self.said = False
        self.depth = 0  # numba compiles a kernel's helpers and numpy functions inside its own compile
        self.compiled = 0
        self.seconds = 0.0  # spent compiling our builds
        self.build_seconds: dict[int, float] = {}  # id of a build's dispatcher -> its compile time
        self.progress = True  # show_compile_progress
        self.background = False  # compile_in_background
        self.bar = None
        self.stop = None

    def on_start(self, name: str, key: int = 0) -> None:
        self.depth += 1
        if self.depth > 1:
            return
        if not self.said:
            self.said = True
            print(NOTICE, file=sys.stderr, flush=True)
            if self.background:
                from archsim.core import kernel_builds

                kernel_builds.start_background()
        self.compiled += 1
        self.started, self.key = time.perf_counter(), key
        if self.progress and sys.stderr.isatty():
            self._show(name)

    def on_end(self) -> None:
        self.depth -= 1
        if self.depth == 0:
            took = time.perf_counter() - self.started
            self.seconds += took
            self.build_seconds[self.key] = self.build_seconds.get(self.key, 0.0) + took
        if self.depth == 0 and self.bar is not None:
            self.stop.set()
            self.ticker.join()
            self.bar.close()
            self.bar = None

    def _show(self, name: str) -> None:
        from tqdm import tqdm

        self.bar = tqdm(desc=f"  compiling {name} (kernel {self.compiled})", bar_format="{desc}: {elapsed}",
                        leave=False, file=sys.stderr)
        self.stop = threading.Event()

        def tick(bar=self.bar, stop=self.stop):
            while not stop.wait(0.5):
                bar.refresh()

        self.ticker = threading.Thread(target=tick, daemon=True)
        self.ticker.start()


_notice = _CompileNotice()


@functools.cache
def _listen_to_compiles() -> None:
    from numba.core import event

    class Listener(event.Listener):
        def on_start(self, ev):
            name = _builds.get(id(ev.data["dispatcher"]))
            if name is not None:
                _notice.on_start(name, id(ev.data["dispatcher"]))

        def on_end(self, ev):
            if id(ev.data["dispatcher"]) in _builds:
                _notice.on_end()
                # a failed compile saves nothing: its lock must not outlive it (numba's Event.is_failed
                # reads the other way round in 0.68, so the exception itself is looked at)
                if getattr(ev, "_exc_details", None) is not None:
                    _locks.let_go(index_path(ev.data["dispatcher"]))

    event.register("numba:compile", Listener())


# A parallel kernel whose work (see Kernel) is below this runs its serial build, unless it names its
# own threshold: a parallel launch costs tens of microseconds, more than a small draw call's whole loop.
PARALLEL_MIN = 4096


def _work_count(value) -> int:
    """The work an argument measures: an array's element count, or an integer's value."""
    return value.size if isinstance(value, np.ndarray) else int(value)


class Kernel:
    """A kernel and its builds. A parallel kernel names the argument that measures its work (work: an
    array, by its element count, or an integer) and the work from which a call runs the parallel
    build (min_work); a caller that judges the work otherwise chooses the build itself (run)."""

    def __init__(self, fn, parallel: bool = False, work: str | None = None, min_work: int = PARALLEL_MIN,
                 holds_gil: bool = False):
        self.py = fn
        self.parallel = parallel
        self.holds_gil = holds_gil
        params = fn.__code__.co_varnames[:fn.__code__.co_argcount]
        self.work = params[0] if work is None else work  # the default: the first argument
        if parallel and self.work not in params:
            raise TypeError(f"{fn.__qualname__}: work={self.work!r} is not one of its arguments {params}")
        self._work_index = params.index(self.work) if parallel else None
        self.min_work = min_work
        self._jit = None
        self._jit_parallel = None
        functools.update_wrapper(self, fn)

    def _compile(self, parallel: bool):
        import numba

        _register_helpers()
        fn = self.py
        # the serial build of a parallel kernel: the same code under its own name, so that numba's
        # on-disk cache (named by the function's qualified name) keeps the two builds apart
        suffix = "_serial" if self.parallel and not parallel else ""
        build = types.FunctionType(fn.__code__, _numba_globals(fn), fn.__name__ + suffix,
                                   fn.__defaults__, fn.__closure__)
        build.__qualname__ = fn.__qualname__ + suffix
        build.__module__ = fn.__module__
        dispatcher = numba.njit(cache=True, nogil=not self.holds_gil, parallel=parallel)(build)
        _use_light_cache(dispatcher)
        _builds[id(dispatcher)] = fn.__qualname__ + (" (parallel)" if parallel else "")
        _made.append((self, parallel, dispatcher))
        _listen_to_compiles()
        return dispatcher

    @property
    def jit(self):
        """The serial build (every kernel has one)."""
        if self._jit is None:
            with _making:  # a split kernel's first call comes from every thread at once: one build
                if self._jit is None:
                    self._jit = self._compile(False)
        return self._jit

    @property
    def jit_parallel(self):
        if self._jit_parallel is None:
            with _making:
                if self._jit_parallel is None:
                    self._jit_parallel = self._compile(True)
        return self._jit_parallel

    def __call__(self, *args):
        if not self.parallel and _enabled and self._jit is not None:  # (a per-draw-call path: one frame)
            return self._jit(*args)
        parallel = self.parallel and _work_count(args[self._work_index]) >= self.min_work
        return self.run(parallel, *args)

    def run(self, parallel: bool, *args):
        """Call the kernel's parallel build if `parallel`, else its serial build (or the plain Python
        function, with the kernels disabled: with a compiled kernel's IEEE arithmetic, so that a float
        overflow or invalid operation gives an infinity or a NaN there too, whatever numpy's error mode)."""
        if not _enabled:
            with np.errstate(over="ignore", invalid="ignore"):
                return self.py(*args)
        if parallel and self.parallel:
            return self.jit_parallel(*args)
        return self.jit(*args)


def kernel(fn=None, *, parallel: bool = False, work: str | None = None, min_work: int = PARALLEL_MIN,
           holds_gil: bool = False):
    """@kernel, or @kernel(parallel=True, work="name") for a kernel whose outer loop is a prange over
    independent iterations (each writes only its own outputs; sums are prange reductions), run on
    every core when its argument `name` holds at least min_work elements (or is an integer at least
    min_work). Unjitted, prange is range, so the plain-Python run is the same loop in order.

    A kernel releases the GIL while it runs, unless holds_gil: for a kernel of tens of microseconds
    on the machine's back end, whose thread waits to take the GIL back after each release while the
    loop's thread runs its draw chain (the loop's short releases are taken back before the waiting
    thread wakes: reports/speed-note.md, the twelfth and fourteenth sessions), and for which the loop
    loses less by waiting than the back end does."""
    if fn is None:
        return lambda f: Kernel(f, parallel, work, min_work, holds_gil)
    return Kernel(fn, parallel, work, min_work, holds_gil)


def kernel_copy(of: Kernel, name: str, **constants) -> Kernel:
    """A kernel with of's code under its own name and some of its module's constants set otherwise
    (constants: name=value). Numba freezes a global's value into the build, so the branches a constant
    decides are compiled out: one source for kernels that differ by a step (fragment_path's
    stencil_kernel). The copy's globals are the module's as they are when it is made, with the
    constants over them (TypeError for a name the code reads that the module has not defined yet, or a
    constant it does not read); its build and cache entry are its own (its name)."""
    fn = of.py
    reads = {i.argval for i in dis.get_instructions(fn.__code__) if i.opname == "LOAD_GLOBAL"}
    unknown = sorted(set(constants) - reads)
    if unknown:
        raise TypeError(f"{fn.__qualname__} reads no global {', '.join(unknown)}")
    space = {**fn.__globals__, **constants}
    missing = sorted(n for n in reads - set(space) if not hasattr(builtins, n))
    if missing:
        raise TypeError(f"kernel_copy of {fn.__qualname__} made before its module defines {', '.join(missing)}")
    copy = types.FunctionType(fn.__code__, space, name, fn.__defaults__, fn.__closure__)
    copy.__qualname__, copy.__module__, copy.__doc__ = name, fn.__module__, fn.__doc__
    return Kernel(copy, of.parallel, of.work, of.min_work, of.holds_gil)


def builds() -> list[tuple]:
    """(kernel, parallel, numba dispatcher) for each build this process has made (a kernel's build is
    made at its first call, then compiled or loaded from the cache), in the order they were made."""
    return list(_made)


def threads() -> int:
    """How many threads a parallel kernel runs on (1 when kernels run as plain Python)."""
    if not _enabled:
        return 1
    import numba

    return numba.get_num_threads()


@contextlib.contextmanager
def fewer_threads(n: int):
    """Inside the block, kernels called from this thread (its splits and parallel builds: threads())
    use n threads fewer than before, at least one, where another thread of the process needs
    cores of its own (the machine's loop and its back end share them). A split waits for its slowest
    chunk, and on 2 cores a chunk that shares its core with another busy thread was that chunk (runs
    with timing, best of 11 alternated: the bench 1.005 s split in two against 0.823 s unsplit,
    lit-mesh 0.114 against 0.094; reports/speed-note.md). Numba's thread count is per thread, so other
    threads keep theirs."""
    if not _enabled or n <= 0:
        yield
        return
    import numba

    old = numba.get_num_threads()
    numba.set_num_threads(max(1, old - n))
    try:
        yield
    finally:
        numba.set_num_threads(old)


@contextlib.contextmanager
def every_thread():
    """Inside the block, kernels called from this thread use every thread the machine allows (numba's
    NUMBA_NUM_THREADS), whatever fewer_threads set: for a thread that has the cores to itself a while
    (the machine's back end while the loop waits for it)."""
    if not _enabled:
        yield
        return
    import numba

    old = numba.get_num_threads()
    numba.set_num_threads(numba.config.NUMBA_NUM_THREADS)
    try:
        yield
    finally:
        numba.set_num_threads(old)


_pool = None  # the threads that run a split kernel's chunks side by side (run_chunks)


def chunks(n: int, weights: np.ndarray | None = None, item_work: int = 1,
           min_work: int = PARALLEL_MIN) -> list[tuple[int, int]]:
    """[a, b) ranges that cover range(n) in order: one per thread (threads()) when the work, n times
    item_work (a row's pixels, say) or the sum of the items' weights, is at least min_work, else the
    one range. Split evenly by the weights (each item's work: a span's fragments) when given."""
    work = n * item_work if weights is None else int(weights.sum())
    k = min(threads(), n) if work >= min_work else 1
    if k <= 1:
        return [(0, n)]
    if weights is None:
        cut = [n * i // k for i in range(k + 1)]
    else:
        cum = np.cumsum(weights)
        cut = [0, *np.searchsorted(cum, [work * i // k for i in range(1, k)], side="right").tolist(), n]
    return [(a, b) for a, b in zip(cut, cut[1:]) if b > a] or [(0, n)]


def run_chunks(fn, ranges: list[tuple[int, int]]) -> list:
    """fn(a, b) for each range, side by side when there is more than one: the first on the calling
    thread, the others on a pool of threads() - 1 (a kernel releases the GIL); the results in the
    ranges' order. A kernel split so over independent items needs one serial build for every call,
    where numba's parallel build (prange) is a second compile of the kernel: a minute on 2 cores for
    the textured span walk, which the first run of a textured trace waited for."""
    global _pool
    if len(ranges) == 1:
        return [fn(*ranges[0])]
    if _pool is None:
        from concurrent.futures import ThreadPoolExecutor

        import numba

        # (as many as the machine's threads allow, whatever this thread's count now: fewer_threads)
        _pool = ThreadPoolExecutor(max_workers=numba.config.NUMBA_NUM_THREADS - 1 or 1,
                                   thread_name_prefix="archsim-chunks")
    calls = [_pool.submit(fn, a, b) for a, b in ranges[1:]]
    first = fn(*ranges[0])  # the calling thread takes the first chunk (one hand-off fewer)
    return [first, *(call.result() for call in calls)]


def run_split(fn, n: int, weights: np.ndarray | None = None, item_work: int = 1) -> list:
    """fn(a, b) over the ranges of chunks(n, weights, item_work), side by side (run_chunks): a kernel
    over n independent items split for the threads; the results in the ranges' order."""
    return run_chunks(fn, chunks(n, weights, item_work))


def show_compile_progress(show: bool) -> None:
    """Whether a compile shows its progress line on a terminal (the one-line notice is always printed)."""
    _notice.progress = show


def compile_in_background(on: bool) -> None:
    """Whether this process's first compile starts compiling the other builds warmup knows of in a
    second process (kernel_builds.start_background), so that a first run on an empty cache compiles
    on two cores: a command-line run turns it on."""
    _notice.background = on


def compiled() -> int:
    """How many kernel builds numba has compiled in this process (not counting those loaded from its cache)."""
    return _notice.compiled


def compile_seconds(dispatcher=None) -> float:
    """The time numba has spent compiling kernel builds in this process (or one build: its dispatcher)."""
    return _notice.seconds if dispatcher is None else _notice.build_seconds.get(id(dispatcher), 0.0)


def enabled() -> bool:
    return _enabled


_NOTHING = contextlib.nullcontext()


def python_floats(**errstate):
    """np.errstate(**errstate) around kernel calls whose plain-Python run computes with numpy's float
    scalars (which would warn or raise where the compiled arithmetic gives an infinity or a NaN);
    nothing when the kernels are compiled, whose arithmetic sets no numpy error state. Entering
    np.errstate costs about 2 us, and a draw call entered it several times."""
    return _NOTHING if _enabled else np.errstate(**errstate)


@contextlib.contextmanager
def disabled():
    """Run every kernel as plain Python inside the block."""
    global _enabled
    old, _enabled = _enabled, False
    try:
        yield
    finally:
        _enabled = old
