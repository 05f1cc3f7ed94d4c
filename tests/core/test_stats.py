"""Work records: copies, values and the work since a copy, as the collector's frames take them."""

from __future__ import annotations

from dataclasses import dataclass

from hypothesis import given, strategies as st

from archsim.core.stats import StatsCollector, WorkRecord, counter


@dataclass
class _Work(WorkRecord):
    calls: int = counter("calls", "calls")
    pixels: int = counter("pixels", "pixels")
    bytes_moved: int = counter("bytes", "bytes")


counts = st.lists(st.tuples(st.integers(0, 2**40), st.integers(0, 2**40), st.integers(0, 2**40)), max_size=6)


@given(counts, counts)
def test_the_work_since_a_copy_is_the_difference_of_the_values(before, after):
    """since(copy) gives every counter's growth under its stats name, in the schema's order; the copy
    keeps its values while the record goes on counting."""
    work = _Work()
    for c, p, b in before:
        work.add(_Work(c, p, b))
    snapshot = work.copy()
    old = work.values("unit")
    for c, p, b in after:
        work.add(_Work(c, p, b))
    assert snapshot.values("unit") == old
    new = work.values("unit")
    assert list(new) == list(_Work.schema("unit"))
    assert work.since(snapshot, "unit") == {k: new[k] - old[k] for k in new}
    assert type(snapshot) is _Work and snapshot is not work


def test_frames_hold_each_frame_s_own_work():
    """The collector's frames: the work of each frame alone, the totals all of it."""
    work = _Work()
    stats = StatsCollector({"unit": work})
    work.add(_Work(1, 10, 100))
    assert stats.end_frame({"frame": 0}) == {"unit.calls": 1, "unit.pixels": 10, "unit.bytes_moved": 100}
    work.add(_Work(2, 5, 0))
    assert stats.end_frame({"frame": 1}) == {"unit.calls": 2, "unit.pixels": 5, "unit.bytes_moved": 0}
    assert stats.totals() == {"unit.calls": 3, "unit.pixels": 15, "unit.bytes_moved": 100}
    assert [f["frame"] for f in stats.frames] == [0, 1]
