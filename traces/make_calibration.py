"""Make the calibration traces: python traces/make_calibration.py

The workloads behind the published VGX rates (archsim/tools/calibration.py measures them, tests/tools/test_calibration.py
checks them):
- calib-mesh-lit.jsonl: 103,632 lit (one infinite light), Gouraud-shaded, z-buffered meshed triangles:
  triangle strips of 254 triangles (256 vertices, so 1.008 vertices per triangle), each triangle a
  right triangle with legs of 4 and 5 pixels (10 pixels of area), 102 strips filling a 508x510 area,
  4 layers each nearer than the last so every fragment passes the depth test and writes z and colour.
  The paper (section 2.1) does not give the triangles' size; 10-pixel triangles are small enough that
  the geometry engine, not fill, sets the rate, as a triangle-rate figure intends.
- calib-mesh-flat.jsonl: the same mesh unlit and flat-shaded (the 1,000,000 triangles/s figure).
- calib-quads-lit.jsonl: 25,908 independent lit quads of 4x5 pixels (the GT/GTX's figure is in lit
  4-sided polygons per second).
- calib-clear.jsonl: 16 clears of colour and z of a 1280x1024 window (the fast-clear rate).
- calib-pixels.jsonl: a 256x256 RGBA image written 20 times, tiling a 1280x1024 window, by draw_pixels
  (the pixel write rate).
- calib-readback.jsonl: 4 ACCUMULATE ops of a 1280x1024 window (in software accumulation, the pixel
  read rate).
- calib-texture-fill.jsonl: 4 layers of a 512x512 quad, textured with a 256x256 RGB texture repeated 4
  times across it (2:1 minification: level 1, bilinear), "bilinear mipmapped" as the source's fill rate
  says (min filter linear_mipmap_nearest); no depth test, no blending: the textured fill rate. The
  source does not say what the fill drew; this is an estimate of it.
Deterministic; each strip's vertex array is stored once (it is redrawn translated).
"""

from pathlib import Path

import numpy as np

from archsim.core.trace import TraceWriter

HERE = Path(__file__).parent
CELL_W, CELL_H = 4, 5  # pixels: two triangles of 10 pixels each per cell
CELLS, ROWS, LAYERS = 127, 102, 4  # 508x510 pixels: inside the 512x512 window, no clipping
FULL = (1280, 1024)


def strip() -> np.ndarray:
    """One strip of 2 * CELLS triangles along x at y in [0, CELL_H], window units, z = 0."""
    x = np.repeat(np.arange(CELLS + 1) * CELL_W, 2).astype(float)
    y = np.tile([0.0, CELL_H], CELLS + 1)
    # offset by a quarter pixel so that no edge passes exactly through pixel centres
    return np.stack([x + 0.25, y + 0.25, np.zeros_like(x)], axis=1)


def _pixel_space(w: TraceWriter, width: int, height: int) -> None:
    w.cmd("viewport", 0, 0, width, height)
    w.cmd("matrix_mode", "projection")
    w.cmd("load_identity")
    w.cmd("ortho", 0.0, float(width), 0.0, float(height), -1.0, 1.0)
    w.cmd("matrix_mode", "modelview")
    w.cmd("load_identity")


def mesh(path: Path, lit: bool) -> int:
    pos = strip()
    nrm = np.tile([0.0, 0.0, 1.0], (len(pos), 1))
    kind = "lit Gouraud" if lit else "unlit flat-shaded"
    n = ROWS * LAYERS * 2 * CELLS
    with TraceWriter(path, (512, 512), description=f"calibration: {n} {kind} z-buffered meshed 10-pixel triangles "
                     f"(strips of {2 * CELLS})") as w:
        _pixel_space(w, 512, 512)
        w.cmd("clear", ["color", "depth"])
        w.cmd("enable", "depth_test")
        if lit:
            w.cmd("light", 0, "position", [0.3, 0.4, 1.0, 0.0])
            w.cmd("material", "front_and_back", "ambient_and_diffuse", [0.8, 0.5, 0.3, 1.0])
            w.cmd("enable", "lighting")
            w.cmd("enable", "light0")
            w.cmd("shade_model", "smooth")
        else:
            w.cmd("shade_model", "flat")
            w.cmd("color", 0.3, 0.6, 0.9, 1.0)
        arrays = {"vertex": pos, "normal": nrm} if lit else {"vertex": pos}
        for layer in range(LAYERS):
            for row in range(ROWS):
                w.cmd("load_identity")
                # each layer nearer than the last (glOrtho maps eye z to -z), so every fragment passes
                w.cmd("translate", 0.0, float(row * CELL_H), 0.1 * (layer + 1))
                w.cmd("draw_arrays", "triangle_strip", arrays)
        w.cmd("swap")
    return n


def quads(path: Path) -> int:
    x0 = np.arange(CELLS) * CELL_W + 0.25
    corners = np.array([[0, 0], [CELL_W, 0], [CELL_W, CELL_H], [0, CELL_H]], float)
    pos = np.concatenate([np.stack([x0 + cx, np.full(CELLS, cy + 0.25), np.zeros(CELLS)], 1)[:, None, :]
                          for cx, cy in corners], axis=1).reshape(-1, 3)
    nrm = np.tile([0.0, 0.0, 1.0], (len(pos), 1))
    n = 2 * ROWS * CELLS  # 2 layers
    with TraceWriter(path, (512, 512), description=f"calibration: {n} lit Gouraud z-buffered independent "
                     "4x5-pixel quads") as w:
        _pixel_space(w, 512, 512)
        w.cmd("clear", ["color", "depth"])
        w.cmd("enable", "depth_test")
        w.cmd("light", 0, "position", [0.3, 0.4, 1.0, 0.0])
        w.cmd("enable", "lighting")
        w.cmd("enable", "light0")
        for layer in range(2):
            for row in range(ROWS):
                w.cmd("load_identity")
                w.cmd("translate", 0.0, float(row * CELL_H), 0.1 * (layer + 1))
                w.cmd("draw_arrays", "quads", {"vertex": pos, "normal": nrm})
        w.cmd("swap")
    return n


def clears(path: Path) -> None:
    with TraceWriter(path, FULL, description="calibration: 16 fast clears of colour and z, 1280x1024") as w:
        for _ in range(16):
            w.cmd("clear", ["color", "depth"])
        w.cmd("swap")


def pixels(path: Path) -> None:
    yy, xx = np.mgrid[0:256, 0:256]
    image = np.stack([xx, yy, (xx ^ yy) & 255, np.full_like(xx, 255)], axis=2).astype(np.uint8)
    with TraceWriter(path, FULL, description="calibration: a 256x256 image written 20 times, 1280x1024") as w:
        for ty in range(4):
            for tx in range(5):
                w.cmd("draw_pixels", tx * 256, ty * 256, image)
        w.cmd("swap")


def readback(path: Path) -> None:
    with TraceWriter(path, FULL, description="calibration: 4 ACCUMULATE ops of a 1280x1024 window") as w:
        w.cmd("clear", ["color"])
        for _ in range(4):
            w.cmd("accum", "accumulate", 0.25)
        w.cmd("swap")


def texture_fill(path: Path) -> None:
    yy, xx = np.mgrid[0:256, 0:256]
    image = np.stack([xx, yy, ((xx >> 4) ^ (yy >> 4)) * 255 & 255], axis=2).astype(np.uint8)
    quad = np.array([[0.0, 0.0], [512.0, 0.0], [512.0, 512.0], [0.0, 512.0]])
    tc = np.array([[0.0, 0.0], [4.0, 0.0], [4.0, 4.0], [0.0, 4.0]])
    with TraceWriter(path, (512, 512), description="calibration: 4 layers of 512x512 pixels of bilinear mipmapped "
                     "texture fill (a 256x256 RGB texture, 2:1 minified)") as w:
        _pixel_space(w, 512, 512)
        w.cmd("tex_image_2d", 0, "rgb8", image)
        w.cmd("generate_mipmap")
        w.cmd("tex_parameter", "min_filter", "linear_mipmap_nearest")
        w.cmd("tex_env", "replace")
        w.cmd("enable", "texture_2d")
        w.cmd("clear", ["color"])
        for _ in range(4):
            w.cmd("draw_arrays", "quads", {"vertex": quad, "texcoord": tc})
        w.cmd("swap")


def main(out: Path = HERE) -> None:
    mesh(out / "calib-mesh-lit.jsonl", lit=True)
    mesh(out / "calib-mesh-flat.jsonl", lit=False)
    quads(out / "calib-quads-lit.jsonl")
    clears(out / "calib-clear.jsonl")
    pixels(out / "calib-pixels.jsonl")
    readback(out / "calib-readback.jsonl")
    texture_fill(out / "calib-texture-fill.jsonl")


if __name__ == "__main__":
    main()
