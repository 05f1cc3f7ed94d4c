"""Results on disk: every file written under a temporary name and renamed, a run staged as a whole.

A run writes into a staging folder beside its destination; only when the run has finished are the
files moved into the destination folder, so a failed or interrupted run leaves no truncated file and
no half-finished results folder. A run killed outright (SIGKILL) cannot clean up after itself, so
every staging folder and temporary file is named `.archsim-<kind>-<pid>-<host>-...` after the process
and machine that made it: the next run on that machine writing beside it removes those whose process
is gone (or is a later process that reuses the id: it started after the folder was made).
"""

from __future__ import annotations

import functools
import hashlib
import os
import re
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


_TEMP = re.compile(r"^\.archsim-(?:staging|old|tmp)-(\d+)-([0-9a-f]{6})-")
# The host's digest is in every temporary name: a folder shared between machines (NFS) holds other
# machines' temporaries, whose process ids mean nothing here.
_HOST = hashlib.sha1(os.uname().nodename.encode("utf-8", "surrogateescape")).hexdigest()[:6]


def _temp_prefix(kind: str, dest: Path) -> str:
    """The prefix of a temporary file or folder for dest: its kind, this process and host, a digest of
    dest's name (so that any name, however long, gives a short temporary name)."""
    digest = hashlib.sha1(dest.name.encode("utf-8", "surrogateescape")).hexdigest()[:8]
    return f".archsim-{kind}-{os.getpid()}-{_HOST}-{digest}-"


def _process_started(pid: int) -> float | None:
    """When process pid started (seconds since the epoch), None if there is no such process."""
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return None
    except PermissionError:  # someone else's process: alive
        pass
    try:  # Linux: field 22 of /proc/PID/stat is the start in clock ticks after boot
        with open(f"/proc/{pid}/stat", "rb") as f:
            ticks = int(f.read().rsplit(b")", 1)[1].split()[19])
        with open("/proc/stat", "rb") as f:
            boot = next(int(line.split()[1]) for line in f if line.startswith(b"btime"))
        return boot + ticks / os.sysconf("SC_CLK_TCK")
    except (OSError, ValueError, IndexError, StopIteration):
        return 0.0  # alive, start unknown: never taken for stale


def remove_stale(folder: Path) -> None:
    """Remove the temporary files and staging folders in folder left by archsim processes that are gone
    (killed with SIGKILL, or by a power cut): their process id no longer runs, or runs a process that
    started after the temporary was made."""
    try:
        entries = list(os.scandir(folder))
    except OSError:
        return
    for entry in entries:
        m = _TEMP.match(entry.name)
        if not m or int(m.group(1)) == os.getpid() or m.group(2) != _HOST:
            continue
        started = _process_started(int(m.group(1)))
        try:
            made = entry.stat(follow_symlinks=False).st_mtime
        except OSError:
            continue
        if started is None or started > made + 1.0:
            if entry.is_dir(follow_symlinks=False):
                shutil.rmtree(entry.path, ignore_errors=True)
            else:
                try:
                    os.unlink(entry.path)
                except OSError:
                    pass


def _why(e: OSError) -> str:
    if isinstance(e, (FileExistsError, NotADirectoryError)) and e.filename is not None:
        return f"{e.filename} is not a folder"
    return e.strerror or str(e)


def atomic_write(path: Path, write) -> None:
    """Write a file under a temporary name in its folder, then rename it into place; OutputError
    naming the file if it cannot be written."""
    path = Path(path)
    try:
        fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=_temp_prefix("tmp", path), suffix=".tmp")
    except OSError as e:
        raise OutputError(f"{path}: cannot write the file: {_why(e)}") from None
    try:
        with os.fdopen(fd, "wb") as f:
            write(f)
        os.chmod(tmp, 0o666 & ~_umask())  # mkstemp makes 0600; give the file the usual permissions
        os.replace(tmp, path)
    except BaseException as e:
        if os.path.exists(tmp):
            os.unlink(tmp)
        if isinstance(e, OSError):
            raise OutputError(f"{path}: cannot write the file: {_why(e)}") from None
        raise


def write_together(files: list[tuple[Path, object]]) -> None:
    """Write several files (path, write) that belong together (a trace and its .npz): each under a
    temporary name first, then all renamed into place, so that a failure leaves none of them. The
    folder is made if need be; OutputError naming the path that cannot be written."""
    made: list[tuple[str, Path]] = []
    try:
        for path, _ in files:
            try:
                if Path(path).is_dir():
                    raise OutputError(f"{path}: output path exists and is a folder")
            except OSError as e:
                raise OutputError(f"{path}: cannot write the file: {_why(e)}") from None
        for path, write in files:
            path = Path(path)
            try:
                path.parent.mkdir(parents=True, exist_ok=True)
                remove_stale(path.parent)
                fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=_temp_prefix("tmp", path), suffix=".tmp")
            except OSError as e:
                raise OutputError(f"{path}: cannot write the file: {_why(e)}") from None
            made.append((tmp, path))
            with os.fdopen(fd, "wb") as f:
                write(f)
            os.chmod(tmp, 0o666 & ~_umask())
        for tmp, path in made:
            try:
                os.replace(tmp, path)
            except OSError as e:
                raise OutputError(f"{path}: cannot write the file: {_why(e)}") from None
    finally:
        for tmp, _ in made:
            if os.path.exists(tmp):
                os.unlink(tmp)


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


def check_destination(dest: Path, marker: str = RESULT_MARKER, what: str = "archsim results") -> None:
    """OutputError unless dest can become a results folder: it does not exist, or is an empty folder,
    or holds earlier results (marker); and no part of its path is a file (checked before the work, so
    that a long run is not lost to a bad -o)."""
    dest = Path(dest)
    try:
        if dest.exists() and not dest.is_dir():
            raise OutputError(f"{dest}: output path exists and is not a folder")
        if dest.is_dir() and any(dest.iterdir()) and not (dest / marker).exists():
            raise OutputError(f"{dest}: output folder is not empty and holds no {what}; choose a new or empty folder")
        for up in dest.absolute().parents:
            if up.exists():
                if not up.is_dir():
                    raise OutputError(f"{dest}: cannot write the output folder: {up} is not a folder")
                break
    except OSError as e:
        raise OutputError(f"{dest}: cannot write the output folder: {_why(e)}") from None


class ResultDir:
    """Stage a folder of results and move it into `dest` only when it is complete.

    marker: a file whose presence says dest holds earlier results of the same kind, which may be
    replaced (stats.json for a run, index.html for a report)."""

    def __init__(self, dest: str | Path, marker: str = RESULT_MARKER, what: str = "archsim results"):
        self.dest = Path(dest)
        check_destination(self.dest, marker, what)
        try:
            parent = self.dest.absolute().parent
            parent.mkdir(parents=True, exist_ok=True)
            remove_stale(parent)
            self.stage = Path(tempfile.mkdtemp(dir=parent, prefix=_temp_prefix("staging", self.dest)))
        except OSError as e:
            raise OutputError(f"{self.dest}: cannot write the output folder: {_why(e)}") from None

    def path(self, name: str) -> Path:
        return self.stage / name

    def commit(self) -> None:
        """Replace dest by the staged results (the old results, if any, are removed)."""
        try:
            if self.dest.exists():
                old = Path(tempfile.mkdtemp(dir=self.stage.parent, prefix=_temp_prefix("old", self.dest)))
                os.replace(self.dest, old / "results")
                os.replace(self.stage, self.dest)
                shutil.rmtree(old, ignore_errors=True)
            else:
                os.replace(self.stage, self.dest)
        except OSError as e:
            self.discard()
            raise OutputError(f"{self.dest}: cannot write the output folder: {_why(e)}") from None

    def discard(self) -> None:
        shutil.rmtree(self.stage, ignore_errors=True)

