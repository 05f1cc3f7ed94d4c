"""tests/bench_threads.py: its table is each figure's median and range over the rounds, per workload and
mode, and its instruments split a run's time as the threads spent it (one small run is measured)."""

from __future__ import annotations

import bench_threads as T
import pytest

from archsim.core.config import load_config
from archsim.core.trace import read_trace


def test_the_table_is_each_figures_median_and_range_per_workload_and_mode():
    results = {("bench", "functional"): [{"wall": 3.0, "loop cpu": 2.0}, {"wall": 1.0, "loop cpu": 4.0},
                                         {"wall": 2.0, "loop cpu": 3.0}],
               ("bench", "timing"): [{"wall": 5.0, "timing thread cpu": 1.5}, {"wall": 7.0, "timing thread cpu": 2.5}]}
    rows = T.table(results).splitlines()
    assert rows[0] == "| ms a run | bench, functional | bench, timing |"
    assert rows[2] == "| wall | 2.0 (1-3) | 6.0 (5-7) |"
    assert rows[3] == "| loop cpu | 3.0 (2-4) |  |"
    assert rows[4] == "| timing thread cpu |  | 2.0 (2-2) |"
    assert len(rows) == 5  # the figures no run measured have no row


def test_a_runs_figures_add_up_as_the_threads_spent_the_time(monkeypatch):
    instruments = T.Instruments()
    monkeypatch.setattr(T.machine_module._Stage, "_run", T.machine_module._Stage._run)
    monkeypatch.setattr(T.machine_module._BackEnd, "_do", T.machine_module._BackEnd._do)
    monkeypatch.setattr(T.jit.Kernel, "__call__", T.jit.Kernel.__call__)
    instruments.install()  # (undone by monkeypatch after the test)
    config = load_config(T.ROOT / "configs" / "vgx.toml")
    trace = read_trace(T.ROOT / "traces" / "fig2-point-sampled.jsonl")
    run = T.measure(trace, config, True, instruments)
    assert run["wall"] > 0 and run["back end cpu"] > 0 and run["timing thread cpu"] > 0
    assert run["loop python"] == pytest.approx(run["loop cpu"] - run.get("loop kernels cpu", 0.0))
    jobs = sum(v for k, v in run.items() if k.startswith("back end ") and k.endswith(" cpu") and k != "back end cpu")
    assert 0 < jobs <= run["back end cpu"] + 1.0  # the jobs' CPU is the back end's (clock granularity aside)
    assert run["back end draw calls cpu"] > 0 and run["back end clears cpu"] > 0
    assert all(v >= -1.0 for k, v in run.items() if k.endswith(" wait"))
    threads = run["loop cpu"] + run["back end cpu"] + run["timing thread cpu"]
    assert run["three threads cpu"] == pytest.approx(threads)
    assert run["wall floor"] == pytest.approx(max(threads / T.CORES, run["loop cpu"], run["back end cpu"],
                                                  run["timing thread cpu"]))
