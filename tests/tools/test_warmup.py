"""`archsim warmup`'s byte-compiling: what lets a run's imports skip compiling archsim's sources when
the environment says not to write bytecode (PYTHONDONTWRITEBYTECODE)."""

import importlib.util
from pathlib import Path

import archsim
from archsim.tools.warmup import byte_compile


def test_byte_compile_writes_every_modules_bytecode():
    package = Path(archsim.__file__).parent
    sources = sorted(package.rglob("*.py"))
    caches = [Path(importlib.util.cache_from_source(str(src))) for src in sources]
    caches[0].unlink(missing_ok=True)  # at least one module to compile
    assert byte_compile()
    for src, pyc in zip(sources, caches):
        assert pyc.exists() and pyc.stat().st_mtime >= src.stat().st_mtime, src
