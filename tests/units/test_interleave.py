"""The pixel interleave (archsim/units/interleave.py): the per-engine pixel counts of a box that the work
records carry, against counting the box's pixels one by one, and span processor x mod n."""

from __future__ import annotations

import numpy as np
from hypothesis import given, strategies as st

from archsim.memory.framebuffer import Box
from archsim.units.interleave import engine_of
from archsim.units.interleave import owners

INTERLEAVES = ("row-mod", "column-mod")


@st.composite
def boxes(draw):
    x0, y0 = draw(st.integers(0, 40)), draw(st.integers(0, 40))
    return Box(x0, y0, x0 + draw(st.integers(0, 23)), y0 + draw(st.integers(0, 19)))


@given(boxes(), st.integers(1, 7), st.integers(1, 5), st.sampled_from(INTERLEAVES))
def test_owners_count_every_pixel_of_the_box_once_at_its_engine(box, n_sp, n_ie, interleave):
    o = owners(box, n_sp, n_ie, interleave)
    ys, xs = np.mgrid[box.y0:box.y1, box.x0:box.x1]
    engine = engine_of(xs.ravel(), ys.ravel(), n_sp, n_ie, interleave).reshape(xs.shape)
    n_eng = n_sp * n_ie
    per_row = np.array([np.bincount(row, minlength=n_eng) for row in engine]).reshape(-1, n_eng)
    assert np.array_equal(o.per_row(), per_row)
    assert np.array_equal(o.per_engine(), per_row.sum(axis=0))
    assert o.pixels == box.pixels == int(o.per_engine().sum())
    # span processor i owns the columns x mod n_sp == i (pstech/13), whatever the engines' split
    sp = o.per_engine().reshape(n_sp, n_ie).sum(axis=1)
    columns = np.bincount(np.arange(box.x0, box.x1) % n_sp, minlength=n_sp) * (box.y1 - box.y0)
    assert np.array_equal(sp, columns)
