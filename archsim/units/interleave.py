"""The pixel interleave: which Image Engine owns a pixel, and how many pixels of a box each owns.

What is modelled (pstech/13): span processor i of n owns the screen columns x with x mod n == i;
how the engines behind one span processor share its pixels is not published, so it is the config's
raster.image_engine_interleave. The functional models use it to hand each fragment to its engine, and
it decides the per-engine pixel counts the work records of clears, pixel writes and accumulation ops
carry (records.Owners), so the timing model never recomputes who owns what.
"""

from __future__ import annotations

import functools

import numpy as np

from archsim.core.jit import helper
from archsim.core.records import Owners


@helper
def engine_code(x, y, n_sp, n_ie, row_mod):
    """Global image engine number of pixel (x, y): span processor x mod n_sp, then its engine, y mod
    n_ie (row_mod) or (x div n_sp) mod n_ie. Operators only: scalars or int64 arrays."""
    local = (y % n_ie) * row_mod + ((x // n_sp) % n_ie) * (1 - row_mod)
    return (x % n_sp) * n_ie + local


def engine_of(x: np.ndarray, y: np.ndarray, n_sp: int, n_ie: int, interleave: str) -> np.ndarray:
    """Global image engine number of each pixel: span processor x mod n_sp, then its engine."""
    return engine_code(x, y, n_sp, n_ie, int(interleave == "row-mod"))


@functools.lru_cache(maxsize=16)
def engine_tables(width: int, height: int, n_sp: int, n_ie: int, interleave: str) -> tuple[np.ndarray, np.ndarray]:
    """(column part (width,), row part (height,)) of engine_of: engine_of(x, y) = column[x] + row[y],
    since engine_code is a sum of a term in x and a term in y. Cached (a window's tables serve every
    draw call), so the arrays are shared: read them only."""
    xs, ys = np.arange(width, dtype=np.int64), np.arange(height, dtype=np.int64)
    return (engine_of(xs, np.zeros_like(xs), n_sp, n_ie, interleave),
            engine_of(np.zeros_like(ys), ys, n_sp, n_ie, interleave))


@functools.lru_cache(maxsize=64)
def engine_pixel_counts(x0: int, y0: int, x1: int, y1: int, n_sp: int, n_ie: int, interleave: str) -> np.ndarray:
    """Pixels of the box [x0, x1) x [y0, y1) that each image engine owns: (n_residues, n_sp * n_ie) counts
    for the rows of each residue y mod n_ie (row r of the box has residue (y0 + r) mod n_ie, stored at
    index (y0 + r) mod n_ie), from the box's columns, so the cost is O(width * n_ie), not O(area).
    Cached (every pass clears and accumulates the same boxes), so read-only."""
    n_eng = n_sp * n_ie
    xs = np.arange(x0, x1, dtype=np.int64)
    out = np.zeros((n_ie, n_eng), np.int64)
    for k in range(n_ie):
        out[k] = np.bincount(engine_of(xs, np.full_like(xs, k), n_sp, n_ie, interleave), minlength=n_eng)
    out.flags.writeable = False
    return out


def owners(box, n_sp: int, n_ie: int, interleave: str) -> Owners:
    """Which engine owns how many pixels of the box (a framebuffer.Box; empty boxes own none)."""
    return Owners(box.x0, box.y0, box.x1, box.y1,
                  engine_pixel_counts(box.x0, box.y0, box.x1, box.y1, n_sp, n_ie, interleave))


def neighbour_owners(box, window, n_sp: int, n_ie: int, interleave: str) -> np.ndarray:
    """(engines, engines) bool: [e, e'] when a pixel of the box that engine e owns has a neighbour (its
    3x3 neighbourhood, clamped to the window as accum_convolve's replicated border is) that engine e'
    owns: the engines whose pixels e reads. Nine lookups per pixel of the box."""
    n_eng = n_sp * n_ie
    ys, xs = np.mgrid[box.y0:box.y1, box.x0:box.x1]
    row_mod = int(interleave == "row-mod")
    own = engine_code(xs, ys, n_sp, n_ie, row_mod).ravel()
    out = np.zeros((n_eng, n_eng), np.bool_)
    for dy in (-1, 0, 1):
        for dx in (-1, 0, 1):
            nx = np.clip(xs + dx, window.x0, window.x1 - 1)
            ny = np.clip(ys + dy, window.y0, window.y1 - 1)
            out[own, engine_code(nx, ny, n_sp, n_ie, row_mod).ravel()] = True
    return out
