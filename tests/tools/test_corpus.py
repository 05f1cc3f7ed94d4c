"""The bad-input corpus (tests/tools/corpus/cases.toml): every case through archsim's command line,
in this process (main(), stderr captured), checked the same way: exit status 2, exactly one stderr
line and it begins `archsim: error:` and holds the case's expected text (where: file:line or the
dotted key; and what), no traceback, nothing created or changed where the command could write, and
under 10 s."""

from __future__ import annotations

import os
import time
import tomllib
import zipfile
from pathlib import Path

import numpy as np
import pytest

from archsim.core import jit
from archsim.tools.cli import main

ROOT = Path(__file__).resolve().parents[2]
CORPUS = Path(__file__).resolve().parent / "corpus"
CASES = tomllib.loads((CORPUS / "cases.toml").read_text(encoding="utf-8"))["case"]
SECONDS = 10.0


def _npz_inflates(tmp: Path) -> None:
    """The trace's .npz: a 1 MB file whose one member inflates to 300 MB, past MAX_NPZ_MEMBER_BYTES."""
    src = CORPUS / "traces" / "npz-inflates-300mb.jsonl"
    (tmp / src.name).write_bytes(src.read_bytes())
    header = np.lib.format.header_data_from_array_1_0(np.zeros((10000, 10000, 3), np.uint8))
    with zipfile.ZipFile(tmp / "npz-inflates-300mb.npz", "w", zipfile.ZIP_DEFLATED, compresslevel=1) as z:
        with z.open("a0.npy", "w", force_zip64=True) as f:
            np.lib.format.write_array_header_1_0(f, header)
            chunk = bytes(2**24)
            for _ in range(300_000_000 // len(chunk)):
                f.write(chunk)
            f.write(bytes(300_000_000 % len(chunk)))


def _npz_folder(tmp: Path) -> None:
    """A folder where the generated trace's .npz would go."""
    (tmp / "t.npz").mkdir()
    (tmp / "t.npz" / "keep").write_text("x")


def _run_folder(tmp: Path) -> None:
    """A finished run's results folder, to report on."""
    assert main(["run", str(ROOT / "configs" / "vgx.toml"), str(ROOT / "traces" / "calib-clear.jsonl"),
                 "-o", str(tmp / "run")]) == 0


MAKERS = {"npz_inflates": _npz_inflates, "npz_folder": _npz_folder, "run_folder": _run_folder}


def _snapshot(folder: Path) -> dict[str, tuple[int, int]]:
    out = {}
    for dirpath, dirnames, filenames in os.walk(folder):
        for name in dirnames + filenames:
            p = Path(dirpath) / name
            st = p.lstat()
            out[str(p.relative_to(folder))] = (st.st_size if p.is_file() else -1, st.st_mtime_ns)
    return out


@pytest.fixture(scope="module")
def compiled(tmp_path_factory):
    """The numba kernels compiled (or loaded from their cache) before any case is timed."""
    out = tmp_path_factory.mktemp("warm") / "out"
    assert main(["run", str(ROOT / "configs" / "vgx.toml"), str(ROOT / "traces" / "calib-clear.jsonl"),
                 "-o", str(out), "--no-timing"]) == 0


def test_the_corpus_has_at_least_150_cases():
    assert len(CASES) >= 150, len(CASES)
    assert len({c["id"] for c in CASES}) == len(CASES)


@pytest.mark.parametrize("case", CASES, ids=[c["id"] for c in CASES])
def test_bad_input_is_one_line_naming_where_exit_2_nothing_written(case, tmp_path, capsys, compiled):
    tmp = tmp_path / "work"
    tmp.mkdir()
    if "make" in case:
        MAKERS[case["make"]](tmp)
    subs = {"{corpus}": str(CORPUS), "{root}": str(ROOT), "{tmp}": str(tmp), "{out}": str(tmp / "out"),
            "{long}": "n" * 300}
    args = []
    for a in case["args"]:
        for k, v in subs.items():
            a = a.replace(k, v)
        args.append(a)
    before, corpus_before = _snapshot(tmp), _snapshot(CORPUS)
    capsys.readouterr()
    start, compiling = time.perf_counter(), jit.compile_seconds()
    code = main(args)
    # what the command took, less numba compiling a kernel this process had not needed yet (which
    # depends on the tests run before in the process, and says so once with jit.NOTICE)
    elapsed = time.perf_counter() - start - (jit.compile_seconds() - compiling)
    err = capsys.readouterr().err
    lines = [line for line in err.splitlines() if line != jit.NOTICE]
    assert code == 2, (code, err)
    assert len(lines) == 1 and lines[0].startswith("archsim: error: "), err
    assert "Traceback" not in err and "Warning" not in err
    for want in case["expect"]:
        assert want.replace("{long}", "n" * 300) in lines[0], (want, lines[0])
    assert not (tmp / "out").exists()
    assert _snapshot(tmp) == before, "the command left something behind"
    assert _snapshot(CORPUS) == corpus_before, "the command changed the corpus"
    assert elapsed < SECONDS, f"{elapsed:.1f} s"
