"""Make the test captures: each C program of programs/ built, run under apitrace in an Xvfb display on
Mesa's llvmpipe, its capture and its own image of its last frame written into data/.

    python tests/capture/make_captures.py [NAME ...]

Needs gcc, freeglut (Debian: freeglut3-dev), apitrace and xvfb (apt-get install apitrace xvfb). Each
program reads its last frame back with glReadPixels before the swap and writes it as a PPM, which
becomes data/NAME.png (archsim's write_png: the RGB planes, top row first). data/captures.json records
for each capture the renderer and GL version the program saw and the tools' versions.

The Mesa overrides follow issue 13's note: with Debian 12's Mesa under GLX the default visual is
sRGB-capable and glAccum is then not linear, so GL_EXT_framebuffer_sRGB is switched off
(MESA_EXTENSION_OVERRIDE) and the compatibility profile asked for (MESA_GL_VERSION_OVERRIDE=4.5COMPAT);
LIBGL_ALWAYS_SOFTWARE and GALLIUM_DRIVER make it llvmpipe, the renderer configs/gl-mesa.toml models.
"""

from __future__ import annotations

import json
import os
import re
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent.parent
PROGRAMS = HERE / "programs"
DATA = HERE / "data"
MESA_ENV = {"LIBGL_ALWAYS_SOFTWARE": "1", "GALLIUM_DRIVER": "llvmpipe",
            "MESA_EXTENSION_OVERRIDE": "-GL_EXT_framebuffer_sRGB", "MESA_GL_VERSION_OVERRIDE": "4.5COMPAT"}


def read_ppm(path: Path):
    """A binary PPM (P6, 8 bits) as uint8 RGBA rows bottom to top (write_png's input)."""
    import numpy as np

    data = path.read_bytes()
    header = re.match(rb"P6\s+(\d+)\s+(\d+)\s+255\s", data)  # one whitespace byte ends the header
    if header is None:
        raise ValueError(f"{path}: not an 8-bit binary PPM")
    w, h = int(header.group(1)), int(header.group(2))
    rgb = np.frombuffer(data, np.uint8, w * h * 3, header.end()).reshape(h, w, 3)[::-1]
    return np.concatenate([rgb, np.full((h, w, 1), 255, np.uint8)], axis=2)


def start_xvfb() -> tuple[subprocess.Popen, str]:
    """An Xvfb server on a display number it picks itself (-displayfd)."""
    read, write = os.pipe()
    server = subprocess.Popen(["Xvfb", "-displayfd", str(write), "-screen", "0", "320x240x24", "-nolisten", "tcp"],
                              pass_fds=(write,), stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    os.close(write)
    with os.fdopen(read) as f:
        number = f.readline().strip()
    if not number:
        server.kill()
        raise SystemExit("Xvfb did not start")
    return server, f":{number}"


def version(*command: str) -> str:
    out = subprocess.run(command, capture_output=True, text=True)
    return (out.stdout or out.stderr).strip().splitlines()[0] if (out.stdout or out.stderr) else ""


def capture(name: str, display: str, work: Path) -> dict:
    source = PROGRAMS / f"{name}.c"
    binary = work / name
    subprocess.run(["gcc", "-std=c99", "-O1", "-Wall", "-o", str(binary), str(source), "-lglut", "-lGL", "-lm"],
                   check=True)
    env = {**os.environ, **MESA_ENV, "DISPLAY": display}
    ppm = work / f"{name}.ppm"
    trace = DATA / f"{name}.trace"
    trace.unlink(missing_ok=True)  # apitrace would write NAME.1.trace beside an existing one
    run = subprocess.run(["apitrace", "trace", "-o", str(trace), str(binary), str(ppm)], env=env,
                         capture_output=True, text=True, timeout=120)
    if run.returncode != 0 or not ppm.exists():
        raise SystemExit(f"{name}: the program failed under apitrace:\n{run.stderr}")
    sys.path.insert(0, str(ROOT))
    from archsim.core.outputs import write_png

    write_png(DATA / f"{name}.png", read_ppm(ppm))
    said = dict(line.split(" ", 1) for line in run.stderr.splitlines() if line.startswith("GL_"))
    return {"program": f"programs/{name}.c", "capture": trace.name, "image": f"{name}.png",
            "renderer": said.get("GL_RENDERER", ""), "gl_version": said.get("GL_VERSION", ""),
            "capture_bytes": trace.stat().st_size}


def main(names: list[str]) -> int:
    for tool in ("gcc", "apitrace", "Xvfb"):
        if shutil.which(tool) is None:
            raise SystemExit(f"{tool} not found (apt-get install gcc freeglut3-dev apitrace xvfb)")
    names = names or sorted(p.stem for p in PROGRAMS.glob("*.c"))
    DATA.mkdir(exist_ok=True)
    manifest_path = DATA / "captures.json"
    manifest = json.loads(manifest_path.read_text()) if manifest_path.exists() else {}
    server, display = start_xvfb()
    try:
        with tempfile.TemporaryDirectory() as work:
            for name in names:
                manifest[name] = capture(name, display, Path(work))
                print(f"{name}: {manifest[name]['capture_bytes']} bytes, {manifest[name]['renderer']}")
    finally:
        server.terminate()
        server.wait()
    manifest["_tools"] = {"apitrace": version("apitrace", "version") or version("dpkg-query", "-W", "apitrace"),
                          "mesa": version("dpkg-query", "-W", "libgl1-mesa-dri"),
                          "freeglut": version("dpkg-query", "-W", "libglut3.12"), "environment": MESA_ENV}
    manifest_path.write_text(json.dumps(dict(sorted(manifest.items())), indent=1) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
