"""Staging and temporary files: named after the process that made them, removed by the next write
beside them once that process is gone; writes that fail are one OutputError naming the path."""

import os

import pytest

from archsim.core.errors import OutputError
from archsim.core.outputs import _HOST, ResultDir, atomic_write, remove_stale, write_together


def _dead_pid() -> int:
    pid = 2**22 - 1  # above the usual pid_max: no such process
    with pytest.raises(ProcessLookupError):
        os.kill(pid, 0)
    return pid


def test_stale_staging_of_a_dead_process_is_removed_by_the_next_run(tmp_path):
    dead = tmp_path / f".archsim-staging-{_dead_pid()}-{_HOST}-0123abcd-xyz"
    (dead / "frame-0000.png").parent.mkdir()
    (dead / "frame-0000.png").write_bytes(b"png")
    tmp = tmp_path / f".archsim-tmp-{_dead_pid()}-{_HOST}-0123abcd-xyz.tmp"
    tmp.write_bytes(b"half")
    alive = tmp_path / f".archsim-staging-{os.getppid()}-{_HOST}-0123abcd-xyz"  # our parent made it, and still runs
    alive.mkdir()
    foreign = tmp_path / ".staging-not-ours"
    foreign.mkdir()
    elsewhere = tmp_path / f".archsim-staging-{_dead_pid()}-ffffff-0123abcd-xyz"  # another machine's (NFS)
    elsewhere.mkdir()
    results = ResultDir(tmp_path / "out")
    assert not dead.exists() and not tmp.exists()
    assert alive.exists() and foreign.exists() and elsewhere.exists()
    results.discard()
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted([alive.name, foreign.name, elsewhere.name])


def test_staging_of_a_reused_process_id_is_removed(tmp_path):
    # pid 1 runs, but it started after this folder was (back-dated to 1970) made: a reused id
    old = tmp_path / f".archsim-staging-1-{_HOST}-0123abcd-xyz"
    old.mkdir()
    os.utime(old, (0, 0))
    remove_stale(tmp_path)
    assert not old.exists()


def test_any_name_length_gets_a_short_staging_name_and_too_long_is_one_error(tmp_path):
    name = "r" * 250  # a legal name; the staging name beside it must not be longer than 255
    results = ResultDir(tmp_path / name)
    (results.path("stats.json")).write_text("{}")
    results.commit()
    assert (tmp_path / name / "stats.json").exists()
    with pytest.raises(OutputError, match="File name too long"):
        ResultDir(tmp_path / ("r" * 300))
    with pytest.raises(OutputError, match=r"x\.txt: cannot write the file: .* is not a folder"):
        atomic_write(tmp_path / name / "stats.json" / "x.txt", lambda f: f.write(b"x"))
    assert sorted(p.name for p in tmp_path.iterdir()) == [name]


def test_files_written_together_are_all_there_or_none(tmp_path):
    (tmp_path / "t.npz").mkdir()
    with pytest.raises(OutputError, match=r"t\.npz: output path exists and is a folder"):
        write_together([(tmp_path / "t.jsonl", lambda f: f.write(b"x")), (tmp_path / "t.npz", lambda f: f.write(b"y"))])
    assert sorted(p.name for p in tmp_path.iterdir()) == ["t.npz"]

    def fail(f):
        raise RuntimeError("the generator failed")

    with pytest.raises(RuntimeError):
        write_together([(tmp_path / "u.jsonl", lambda f: f.write(b"x")), (tmp_path / "u.npz", fail)])
    assert sorted(p.name for p in tmp_path.iterdir()) == ["t.npz"]
    write_together([(tmp_path / "u.jsonl", lambda f: f.write(b"x")), (tmp_path / "u.npz", lambda f: f.write(b"y"))])
    assert (tmp_path / "u.jsonl").read_bytes() == b"x" and (tmp_path / "u.npz").read_bytes() == b"y"
