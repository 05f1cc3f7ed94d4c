"""Killed and terminated runs, in real processes (what is checked is the process): SIGTERM is handled
as Ctrl-C (the staged results removed, exit 130); what a SIGKILL leaves is removed by the next run;
sweep workers, the forkserver and the resource tracker exit when the sweep is killed."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from archsim.core.trace import TraceWriter
from archsim.tools.cli import main

ROOT = Path(__file__).resolve().parents[2]
VGX = str(ROOT / "configs" / "vgx.toml")
pytestmark = pytest.mark.skipif(sys.platform != "linux", reason="signals and /proc as on Linux")


def _slow_trace(path: Path) -> str:
    """A trace of many frames (a PNG each), so that a signal arrives mid-run."""
    with TraceWriter(path, (256, 256)) as w:
        w.cmd("viewport", 0, 0, 256, 256)
        for i in range(600):
            w.cmd("clear_color", (i % 7) / 7, 0.5, 0.25, 1.0)
            w.cmd("clear", ["color"])
            w.cmd("accum", "accumulate", 0.5)
            w.cmd("accum", "return", 1.0)
            w.cmd("swap")
    return str(path)


def _default_signals() -> None:
    """In the child: SIGINT and SIGTERM as a terminal gives them. A suite started in the background by
    a non-interactive shell inherits SIGINT ignored, which Python then leaves ignored (no
    KeyboardInterrupt): archsim rightly respects that, but these tests are about the default."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)


def _start(args, **kw) -> subprocess.Popen:
    env = {**os.environ, "PYTHONPATH": str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", "")}
    return subprocess.Popen([sys.executable, "-m", "archsim", *args], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, env=env, preexec_fn=_default_signals, **kw)


def _wait_for(predicate, seconds=120.0):
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        if predicate():
            return True
        time.sleep(0.05)
    return False


def _staging(folder: Path) -> list[Path]:
    return [p for p in folder.iterdir() if p.name.startswith(".archsim-staging-")]


def _mid_run(folder: Path) -> bool:
    return any(any(s.glob("frame-*.png")) for s in _staging(folder))


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT])
def test_sigterm_is_handled_as_ctrl_c(tmp_path, sig):
    trace = _slow_trace(tmp_path / "slow.jsonl")
    p = _start(["run", VGX, trace, "-o", str(tmp_path / "out"), "--no-timing"])
    assert _wait_for(lambda: _mid_run(tmp_path)), p.communicate()
    p.send_signal(sig)
    out, err = p.communicate(timeout=60)
    assert p.returncode == 130, err
    assert err.strip() in ("archsim: terminated; nothing was written", "archsim: interrupted; nothing was written")
    assert "Traceback" not in err
    assert sorted(x.name for x in tmp_path.iterdir()) == ["slow.jsonl"]


def test_what_a_sigkill_leaves_the_next_run_removes(tmp_path):
    trace = _slow_trace(tmp_path / "slow.jsonl")
    p = _start(["run", VGX, trace, "-o", str(tmp_path / "out"), "--no-timing"])
    assert _wait_for(lambda: _mid_run(tmp_path)), p.communicate()
    p.kill()
    p.communicate(timeout=60)
    left = _staging(tmp_path)
    assert left and any(left[0].glob("frame-*.png"))  # what SIGKILL leaves: nothing can run at a SIGKILL
    small = tmp_path / "small.jsonl"
    with TraceWriter(small, (8, 8)) as w:
        w.cmd("swap")
    assert main(["run", VGX, str(small), "-o", str(tmp_path / "other"), "--no-timing"]) == 0
    assert not _staging(tmp_path)
    assert sorted(x.name for x in tmp_path.iterdir()) == ["other", "slow.jsonl", "small.jsonl"]


def _descendants(pid: int) -> set[int]:
    children: dict[int, list[int]] = {}
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            try:
                ppid = int((entry / "stat").read_bytes().rsplit(b")", 1)[1].split()[1])
            except (OSError, IndexError, ValueError):
                continue
            children.setdefault(ppid, []).append(int(entry.name))
    out, todo = set(), [pid]
    while todo:
        for c in children.get(todo.pop(), []):
            out.add(c)
            todo.append(c)
    return out


def _alive(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_bytes().rsplit(b")", 1)[1].split()[0]
    except (OSError, IndexError):
        return False
    return state != b"Z"


def test_sweep_workers_forkserver_and_tracker_exit_when_the_sweep_is_killed(tmp_path):
    sweep = tmp_path / "s.toml"
    sweep.write_text(f'configs = ["{VGX}"]\ntechnique = "antialias"\n[options]\nscene = "polygons"\nsize = 64\n'
                     '[grid]\nsamples = [1, 4, 8, 16, 23, 32]\npattern = ["regular", "jittered"]\n')
    p = _start(["sweep", str(sweep), "-o", str(tmp_path / "out"), "--workers", "2", "--no-progress"],
               start_new_session=True)
    family: set[int] = set()
    try:
        assert _wait_for(lambda: len(_descendants(p.pid)) >= 4), p.communicate()  # tracker, forkserver, 2 workers
        family = _descendants(p.pid)
        p.kill()
        p.communicate(timeout=60)
        assert _wait_for(lambda: not any(_alive(q) for q in family), 30), [q for q in family if _alive(q)]
    finally:  # whatever this test started and is still there
        for q in {q for q in family if _alive(q)} | ({p.pid} if p.poll() is None else set()):
            try:
                os.kill(q, signal.SIGKILL)
            except ProcessLookupError:
                pass
