"""tests/bench_ab.py: its table is the measured times' ratios and timing costs, and it refuses a folder that
is not a checkout (nothing is timed here)."""

from __future__ import annotations

import bench_ab as A


def test_the_table_is_the_measured_ratios_and_costs():
    results = {"before": {"bench": {"functional": 2.0, "timing": 3.0}},
               "after": {"bench": {"functional": 1.0, "timing": 1.2}}}
    rows = A.table(results).splitlines()
    assert rows[0].startswith("| workload | functional before |") and len(rows) == 3
    assert rows[2] == "| bench | 2.000 | 1.000 | 0.50 | 3.000 | 1.200 | 0.40 | 50% | 20% |"


def test_the_rounds_table_is_each_rounds_ratio_its_median_range_and_count():
    runs = {"before": {"bench": {"functional": [2.0, 2.0, 1.0, 2.0], "timing": [3.0, 3.0, 3.0]}},
            "after": {"bench": {"functional": [1.0, 3.0, 0.5, 1.5], "timing": [3.0, 1.5, 6.0]}}}
    rows = A.rounds_table(runs).splitlines()
    assert rows[0] == "| workload | mode | median ratio | range | rounds after faster |" and len(rows) == 4
    # functional ratios 0.5, 1.5, 0.5, 0.75: sorted 0.5, 0.5, 0.75, 1.5, median (0.5 + 0.75) / 2
    assert rows[2] == "| bench | functional | 0.62 | 0.50-1.50 | 3 of 4 |"
    # timing ratios 1.0, 0.5, 2.0: a tie is not faster
    assert rows[3] == "| bench | timing | 1.00 | 0.50-2.00 | 1 of 3 |"


def test_a_folder_that_is_not_a_checkout_is_a_clear_error(tmp_path, capsys):
    assert A.main([str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert err.startswith("bench_ab: error: ") and "not an archsim checkout" in err and "\n" == err[-1]
    assert err.count("\n") == 1
