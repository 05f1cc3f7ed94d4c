"""tests/bench_mesa.py's report: its headline table is computed from the measured rows, and the report is
rebuilt from the stored results alone (no engine is timed here)."""

from __future__ import annotations

import json

import bench_mesa as B


def results(archsim: float, llvmpipe: float, softpipe: float) -> dict:
    best = {"archsim": archsim, "archsim+timing": 1.5 * archsim, "llvmpipe": llvmpipe, "softpipe": softpipe}
    row = {"workload": "many small draws: 2,000 draw calls (archsim.tools.bench)", "passes": 4, "draw_calls": 8000,
           "best": best, "runs": {e: [t, 1.1 * t] for e, t in best.items()},
           "startup": {"archsim": 0.2, "archsim+timing": None, "llvmpipe": 0.9, "softpipe": 1.4}}
    return {"date": "2026-12-17", "rounds": 2, "machine": "test", "mesa": "Mesa", "load_before": 1.0,
            "load_after": 1.0, "rows": [row]}


def test_the_headline_is_the_measured_ratios():
    rows = dict(B.headline(results(3.0, 1.0, 6.0)["rows"]))
    assert rows["archsim on many small draws"].startswith("takes 3.0x llvmpipe's time, 0.50x softpipe's")
    assert rows["faster than softpipe on"] == "1 of 1 workloads: many small draws"
    assert rows["the timing model's cost"].startswith("50% (many small draws)")
    assert dict(B.headline(results(3.0, 1.0, 2.0)["rows"]))["faster than softpipe on"] == "0 of 1 workloads"


def test_the_report_is_rebuilt_from_the_stored_results(tmp_path):
    doc = results(3.0, 1.0, 6.0)
    (tmp_path / "speed.json").write_text(json.dumps(doc))
    assert B.main(["--from-results", "-o", str(tmp_path / "speed.md")]) == 0
    text = (tmp_path / "speed.md").read_text()
    assert text == B.markdown(doc) and "## Headline findings" in text
    assert text.index("## Headline findings") < text.index("| workload | engine |")
    assert "| many small draws: 2,000 draw calls (archsim.tools.bench) | llvmpipe | 1.000 | 250.00 | 1.00 | 0.33 |" in text
