"""The sensitivity study (archsim/tools/sensitivity.py): replaying a run's work records through the timing
model gives exactly the run's timing, and the estimates it moves are config keys marked estimate."""

from pathlib import Path

from archsim.core.config import load_config
from archsim.core.trace import read_trace
from archsim.machine import Machine
from archsim.tools.sensitivity import estimated_keys, recorded, replay

ROOT = Path(__file__).resolve().parents[2]


def test_replayed_records_time_exactly_as_the_run_did():
    cfg = load_config(ROOT / "configs" / "vgx-base.toml")
    path = ROOT / "traces" / "fig3-3x3.jsonl"
    stats = Machine(cfg, read_trace(path)).run(lambda i, rgba: None)
    records, line, work = recorded(cfg, path)
    frames, totals = replay(records, line, cfg)
    assert totals == stats.timing_totals
    assert [f for f, _, _ in frames] == [f["timing"] for f in stats.frames]
    assert work == stats.totals()
    # and another config's costs change the timing, not the work
    faster = load_config(ROOT / "configs" / "vgx-base.toml", ["host.clock_mhz=66.0"])
    assert replay(records, line, faster)[1]["timing.seconds"] < totals["timing.seconds"]


def test_the_estimates_are_keys_of_the_timed_sections_marked_estimate():
    keys = estimated_keys()
    cfg = load_config(ROOT / "configs" / "vgx.toml")
    assert "host.accumulate_alu" in keys and "geometry_engine.vertex_cycles" in keys
    assert "host.load_cycles" not in keys  # sourced (Kane & Heinrich), not an estimate
    assert "raster.span_processors" not in keys  # not a timed section
    for key in keys:
        section, name = key.split(".")
        assert hasattr(getattr(cfg, section), name), key


def test_the_readme_headline_is_the_studys_recorded_result():
    """README.md states the hardware/software speed-up and its range as reports/sensitivity/results.json
    has them (rerun the study, then update the README, when the timing model changes)."""
    import json

    doc = json.loads((ROOT / "reports" / "sensitivity" / "results.json").read_text())
    name = "hardware accumulation speed-up, Figure 11"
    values = [figures[name] for by_factor in doc["moved"].values() for figures in by_factor.values()]
    readme = " ".join((ROOT / "README.md").read_text().split())
    assert f"**{doc['baseline'][name]:.1f}x**" in readme
    assert f"**{min(values):.1f}x to {max(values):.1f}x**" in readme
    base = doc["baseline"]
    assert f"{base['Figure 11 per pass, vgx'] * 1e3:.2f} ms" in readme
    assert f"{base['Figure 11 per pass, vgx-base'] * 1e3:.1f} ms" in readme


def test_the_report_headline_is_computed_from_the_figures():
    """The opening table names the estimate that moves each time per pass most and counts the ones that
    move nothing, from the figures it is given."""
    from archsim.tools.sensitivity import RATIO, headline_rows

    base = {"Figure 11 per pass, vgx": 2.0, "Figure 11 per pass, vgx-base": 80.0, RATIO: 40.0}
    moved = {"host.clock_mhz": {0.5: {"Figure 11 per pass, vgx": 2.0, "Figure 11 per pass, vgx-base": 160.0, RATIO: 80.0},
                                2.0: {"Figure 11 per pass, vgx": 2.0, "Figure 11 per pass, vgx-base": 40.0, RATIO: 20.0}},
             "image_engine.clock_mhz": {0.5: {"Figure 11 per pass, vgx": 3.0, "Figure 11 per pass, vgx-base": 80.0, RATIO: 26.7},
                                        2.0: {"Figure 11 per pass, vgx": 1.5, "Figure 11 per pass, vgx-base": 80.0, RATIO: 53.3}},
             "host.add_alu": {f: dict(base) for f in (0.5, 2.0)}}
    rows = dict(headline_rows(base, moved))
    assert rows["what moves Figure 11 per pass, vgx most"].startswith("`image_engine.clock_mhz`: +50.0% at x0.5")
    assert rows["what moves Figure 11 per pass, vgx-base most"].startswith("`host.clock_mhz`: +100.0% at x0.5")
    assert rows[RATIO].startswith("40.0x, from 20.0x to 80.0x")
    assert rows["estimates that move no figure by 1% or more"].startswith("1 of 3")
