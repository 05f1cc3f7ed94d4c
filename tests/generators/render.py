"""Running a generated trace in the generator tests: its one displayed frame on configs/vgx.toml."""

from pathlib import Path

from archsim.core.config import load_config
from archsim.core.trace import read_trace
from archsim.machine import Machine

ROOT = Path(__file__).resolve().parents[2]
VGX = load_config(ROOT / "configs" / "vgx.toml")


def one_frame(path, config=VGX):
    """The RGBA frame (row 0 at the bottom) of a trace that displays exactly one."""
    frames = []
    Machine(config, read_trace(path)).run(lambda i, rgba: frames.append(rgba.copy()))
    assert len(frames) == 1
    return frames[0]
