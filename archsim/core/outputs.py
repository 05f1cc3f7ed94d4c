"""Results on disk: every file written under a temporary name and renamed, a run staged as a whole.

A run writes into a staging folder beside its destination; only when the run has finished are the
files moved into the destination folder, so a failed or interrupted run leaves no truncated file and
no half-finished results folder.
"""

from __future__ import annotations

import functools
import os
import shutil
import tempfile
from pathlib import Path

import numpy as np

from archsim.core.errors import OutputError

RESULT_MARKER = "stats.json"  # a folder holding this file is an archsim result and may be replaced


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def atomic_write(path: Path, write) -> None:
    """Write a file under a temporary name in its folder, then rename it into place."""
    path = Path(path)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as f:
            write(f)
        os.chmod(tmp, 0o666 & ~_umask())  # mkstemp makes 0600; give the file the usual permissions
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def write_text(path: Path, text: str) -> None:
    atomic_write(path, lambda f: f.write(text.encode("utf-8")))


# The PNG chunks matplotlib's imsave wrote (archsim wrote its PNGs so until it used Pillow directly): an RGBA
# image, opaque, 100 dpi, and its Software text. Writing the same chunks keeps every PNG byte for byte what
# it was, without the second of importing matplotlib.
_PNG_DPI = 100


@functools.cache
def _png_software() -> str:
    from importlib.metadata import PackageNotFoundError, version

    try:
        return f"Matplotlib version{version('matplotlib')}, https://matplotlib.org/"
    except PackageNotFoundError:
        return "archsim"


def write_png(path: Path, rgba: np.ndarray) -> None:
    """An RGBA8 framebuffer image (row 0 at the bottom, as OpenGL stores it) as a PNG.

    The PNG shows what the display shows: the colour planes, top row first, fully opaque. Alpha is kept
    in the framebuffer but not displayed, so it is not written (every pixel's alpha is 255).
    """
    from PIL import Image, PngImagePlugin  # Pillow, matplotlib's own dependency: a tenth of its import time

    h, w = rgba.shape[:2]
    out = np.empty((h, w, 4), np.uint8)
    out[..., :3] = rgba[::-1, :, :3]
    out[..., 3] = 255
    image = Image.frombuffer("RGBA", (w, h), out, "raw", "RGBA", 0, 1)
    info = PngImagePlugin.PngInfo()
    info.add_text("Software", _png_software())
    atomic_write(path, lambda f: image.save(f, format="png", pnginfo=info, dpi=(_PNG_DPI, _PNG_DPI)))


def read_png(path: Path) -> np.ndarray:
    """A PNG (as write_png writes them, or any 8-bit one) back to uint8 RGB rows bottom to top (for
    tests and reports)."""
    from PIL import Image

    with Image.open(path) as img:
        rgb = np.asarray(img.convert("RGB"))
    return np.ascontiguousarray(rgb[::-1])


class ResultDir:
    """Stage a run's results and move them into `dest` only when the run succeeds."""

    def __init__(self, dest: str | Path):
        self.dest = Path(dest)
        if self.dest.exists() and not self.dest.is_dir():
            raise OutputError(f"{self.dest}: output path exists and is not a folder")
        if self.dest.is_dir() and any(self.dest.iterdir()) and not (self.dest / RESULT_MARKER).exists():
            raise OutputError(f"{self.dest}: output folder is not empty and holds no archsim results; "
                              f"choose a new or empty folder")
        parent = self.dest.absolute().parent
        try:
            parent.mkdir(parents=True, exist_ok=True)
            self.stage = Path(tempfile.mkdtemp(dir=parent, prefix=f".{self.dest.name}.staging-"))
        except OSError as e:
            raise OutputError(f"{self.dest}: cannot write the output folder: {e.strerror or e}") from None

    def path(self, name: str) -> Path:
        return self.stage / name

    def commit(self) -> None:
        """Replace dest by the staged results (the old results, if any, are removed)."""
        try:
            if self.dest.exists():
                old = Path(tempfile.mkdtemp(dir=self.stage.parent, prefix=f".{self.dest.name}.old-"))
                os.replace(self.dest, old / "results")
                os.replace(self.stage, self.dest)
                shutil.rmtree(old, ignore_errors=True)
            else:
                os.replace(self.stage, self.dest)
        except OSError as e:
            self.discard()
            raise OutputError(f"{self.dest}: cannot write the output folder: {e.strerror or e}") from None

    def discard(self) -> None:
        shutil.rmtree(self.stage, ignore_errors=True)
