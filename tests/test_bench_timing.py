"""tests/bench_timing.py: its replay is the run's own timing (the records it keeps are every record the
timing thread consumes), its figures add up, and its table is each figure's best over the rounds."""

from __future__ import annotations

from collections import Counter

import bench_timing as B
import pytest

from archsim.core.config import load_config
from archsim.core.trace import read_trace
from archsim.machine import Machine
from archsim.timing.pipeline import PipelineTiming


def test_the_replay_is_the_runs_own_timing_and_its_figures_add_up():
    config = load_config(B.ROOT / "configs" / "vgx.toml")
    trace = read_trace(B.ROOT / "traces" / "fig11-all-at-once-66.jsonl")
    records = B.recorded(trace, config)
    live = PipelineTiming(config)
    machine = Machine(config, trace)
    machine.timing = live
    machine.run(lambda i, rgba: None)
    seconds, counts, report = B.replay(records, config)
    assert report == live.report()  # every record kept, in the order the run consumed them
    assert counts["DrawBatch"] == 66 and sum(counts.values()) == len(records)
    assert sum(r.commands for r in records if type(r).__name__ == "StateChange") > 0
    parts = sum(v for k, v in seconds.items() if k.endswith(" python")) + seconds["draw_chunk"]
    assert parts + seconds["finish and report"] == pytest.approx(seconds["total"], rel=0.05)
    assert seconds["python"] == pytest.approx(seconds["total"] - seconds["draw_chunk"])


def test_the_table_is_each_figures_best_over_the_rounds():
    rounds = [{"DrawBatch python": 0.004, "python": 0.010, "draw_chunk": 0.050, "finish and report": 0.002,
               "total": 0.060},
              {"DrawBatch python": 0.003, "python": 0.012, "draw_chunk": 0.040, "finish and report": 0.003,
               "total": 0.055}]
    rows = B.table({"Figure 11": (rounds, Counter({"DrawBatch": 60}))}).splitlines()
    assert rows[0] == "| best of the rounds | Figure 11 |"
    assert rows[2] == "| DrawBatch records: their Python | 60: 3.00 ms, 50.0 us each |"
    assert rows[3:] == ["| Python, all | 10.0 ms |", "| draw_chunk | 40.0 ms |", "| finish and report | 2.0 ms |",
                        "| total | 55.0 ms |"]
