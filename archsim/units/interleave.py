"""The pixel interleave: which Image Engine owns a pixel, and how many pixels of a box each owns.

What is modelled (pstech/13): span processor i of n owns the screen columns x with x mod n == i;
how the engines behind one span processor share its pixels is not published, so it is the config's
raster.image_engine_interleave. The functional models use it to hand each fragment to its engine, and
it decides the per-engine pixel counts the work records of clears, pixel writes and accumulation ops
carry (records.Owners), so the timing model never recomputes who owns what.
"""

from __future__ import annotations

from archsim.core.records import Owners
from archsim.units.image_engine import engine_pixel_counts


def owners(box, n_sp: int, n_ie: int, interleave: str) -> Owners:
    """Which engine owns how many pixels of the box (a framebuffer.Box; empty boxes own none)."""
    return Owners(box.x0, box.y0, box.x1, box.y1,
                  engine_pixel_counts(box.x0, box.y0, box.x1, box.y1, n_sp, n_ie, interleave))
