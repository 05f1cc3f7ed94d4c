"""The precision study (archsim.analysis.precision) on a small window: its curves are the buffer's,
its overflow marks fall where the formats' ranges say, and its answer to the paper's claim follows
from what it measures."""

from __future__ import annotations

import pytest

from archsim.analysis import precision as P
from archsim.generators.antialias import frames_that_fit

SIZE = 8


def test_points_that_share_a_weight_share_an_accumulation_and_give_the_same_results():
    shared = P.curve("vgx", "1, return 1/n", "white", (3, 7), SIZE)
    alone = [P.curve("vgx", "1, return 1/n", "white", (n,), SIZE)[0] for n in (3, 7)]
    assert shared == alone


@pytest.mark.parametrize("fmt", ["vgx", "paper", "re-12"])
def test_weight_one_overflows_exactly_past_the_frames_of_white_that_fit(fmt):
    fit = frames_that_fit(P.accum_config(fmt))
    before, after = P.curve(fmt, "1, return 1/n", "white", (fit, fit + 1), SIZE)
    assert not before.overflowed and after.overflowed
    assert before.max_error < 64 < after.max_error  # a wrapped full-white sum returns far from white


def test_the_paper_s_remedy_avoids_overflow_but_loses_dim_colours():
    """Past 256 passes the weight below 1 keeps white in range, but each product is rounded to one
    colour level, so the dark scene's error grows while a 24-bit sum at weight 1 keeps the ideal's."""
    passes = (64, 1024)
    dark = P.curve("paper", "paper's remedy", "dark", passes, SIZE)
    white = P.curve("paper", "paper's remedy", "white", passes, SIZE)
    wide = P.curve("re-24", "1, return 1/n", "dark", passes, SIZE)
    ideal = P.ideal("dark", 1024, SIZE)
    assert not any(r.overflowed for r in white + dark)
    assert dark[1].rmse > 2 * ideal and dark[1].rmse > dark[0].rmse
    assert wide[1].rmse == pytest.approx(ideal, abs=1e-12)
    doc = P.study(formats=("paper", "re-24"), passes=passes, size=SIZE)
    found = P.findings(doc)
    assert "does not hold" in P.claim(doc, found)
    assert found["paper|paper's remedy|dark"]["best_n"] == 64


def test_weight_one_over_n_loses_every_colour_below_half_of_n_on_the_integer_formats():
    """round(c / n) is 0 for c < n / 2: at 1024 passes white's 255 adds nothing, the image is black."""
    r = P.curve("vgx", "1/n", "white", (1024,), SIZE)[0]
    v = P.scene("white", SIZE)[0]
    assert r.rmse == pytest.approx(float((v ** 2).mean()) ** 0.5)
