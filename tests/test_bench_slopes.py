"""tests/bench_slopes.py: its table is the measured slopes, and its probes count the calls they delay."""

from __future__ import annotations

import pytest

import bench_slopes as S


def test_the_table_is_the_added_wall_time_over_the_busy_time_added():
    rows = [("bench", "timing", "back end", {"calls": 200, "added": 0.02, "plain": 0.4, "probed": 0.43,
                                             "spread": 0.005})]
    lines = S.table(rows).splitlines()
    assert lines[0].startswith("| workload | mode | probe |") and len(lines) == 3
    assert lines[2] == "| bench | timing | back end | 200 | 20.0 | 400.0 | 5.0 | 430.0 | 1.50 |"


def test_each_probe_counts_and_delays_its_calls_on_a_small_trace(tmp_path, capsys):
    """Every probe point of a timed run of a small generated trace is called (a batch, the back end's
    jobs, the timing records), and the busy time added is the calls times the wait."""
    from archsim.tools.bench import write_small_draws_trace

    path = tmp_path / "small.jsonl"
    write_small_draws_trace(path, passes=1, draws=4, size=32)
    for point in S.POINTS:
        m = S.measure(path, True, point, 50.0, 1)
        assert m["calls"] > 0 and m["added"] == pytest.approx(m["calls"] * 50e-6) and m["plain"] > 0 and m["probed"] > 0
        assert m["spread"] == 0  # (one round)
    assert S.main(["--rounds", "1", "--us", "20"], traces={"small": path}) == 0
    out = capsys.readouterr().out.splitlines()
    assert len(out) == 2 + 5 and out[2].startswith("| small | functional | loop |")  # 2 functional + 3 timed probes
    assert S.main(["--rounds", "0"], traces={"small": path}) == 2
